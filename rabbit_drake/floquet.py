"""Exact Floquet multipliers of the full-order step map and its sensitivities (paper Theorem 2).

Theorem 2 of the paper rests on its ref. [6] (Theorem 2, Remark 1): under the HZD controller
delta_zero^2, the derivative of the restricted Poincare map rho, is a Floquet multiplier of the
full-order map, beside transverse ones that the stabiliser makes small. Here the full-order map's
Jacobian is exact up to the integration accuracy (generic-biped notes, "Exact Jacobian of the step
map"), not a finite difference.

The step map P lives on the pre-impact section S with coordinates xi = (q31, q32, q41, q42, q'), as
`step_map.full_order_jacobian` uses: E(xi) = (q, q') with q1 from the guard p2v(q) = 0
(`virtual_constraints.pre_impact_configuration`), then the impact x+ = Delta(E(xi)) (eq. 1,
`impact.rigid_impact`), the closed-loop flow phi(t, x+) of x' = f(x) until heel strike h(x) = p2v(q)
= 0 at t = T, and xi' = Pi x- with x- = phi(T, x+). Its Jacobian is

    dP/dxi = Pi [I - f(x-) dh(x-) / (dh(x-) f(x-))] Phi(T) DDelta(E(xi)) DE(xi),

with Phi the state-transition matrix, Phi' = A(t) Phi, A = df/dx. The bracket is the saltation
term for the moving impact time; on the pre-impact section it is the projection along f onto the
guard's tangent. Its 9 eigenvalues are the Floquet multipliers on S (the tenth, the flow direction's,
is not on the section).

f is the rigid plant under the continuous HZD controller, q'' = X_B u - X_h with X = D^-1 [B, C q' +
G] and u = `HzdController.law` (the simulation's own code, run on AutoDiffXd). `VariationalStep`, a
Drake LeafSystem, integrates (x, S) with Drake's Simulator (`simulation.make_simulator`, `advance`):
S = dx/dsigma, S' = A S + df/dsigma, S(0) = d x+ / dsigma, for columns sigma: the section
coordinates xi, optionally the robot's parameters p (the plant's model only: `with_parameter_gradients`)
and the controller's w (alpha + w delta_alpha, eq. 13). AutoDiffXd gives A S + df/dsigma directly (the
state seeded with S, the parameters and w with their columns), DDelta DE as well; linear solves take
their values from LAPACK (`autodiff.solve`). At heel strike Drake's witness isolates the event; one
Newton step along the flow, (x, S) - (f, S') h / (dh f), corrects the last of it, and then

    dx-/dsigma = S - f (dh S + dh/dsigma) / (dh f),   dT/dsigma = -(dh S + dh/dsigma) / (dh f),

the guard's own dependence on the parameters (the leg's length) included.

The finite-time stabiliser's feedback (terms |y|^0.9) is not differentiable on Z, where the orbit lies:
the variational equations do not apply to it (`require_differentiable`), and
`step_map.full_order_jacobian` (finite differences) is the way there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import EventStatus, LeafSystem, PublishEvent, WitnessFunctionDirection

from . import autodiff
from .controller import PD, FiniteTime, HzdController
from .impact import rigid_impact
from .lifetimes import release, weak
from .model import NQ, NU, RabbitModel
from .orbit import converged_zero_dynamics
from .params import MODEL_PARAMETERS, RABBIT_FRICTION, RabbitParams
from .simulation import advance, make_simulator
from .virtual_constraints import Gait, pre_impact_configuration
from .walking import WalkLimits, time_to_heel_strike
from .zero_dynamics import ZeroDynamics

NXI = 2 * NQ - 1  # the section's dimension: (q31, q32, q41, q42, q')
SECTION = np.r_[0:NU, NQ : 2 * NQ]  # Pi: the rows of x = (q, q') that are the section's coordinates
ACCURACY = 1e-7  # of the variational integration (see `floquet_multipliers`)
JACOBIANS = ("exact", "fd")  # how `step_map.analyze` takes the full-order Jacobian


def require_differentiable(stabiliser) -> None:
    """ValueError unless the closed loop's vector field is differentiable on Z (the PD stabiliser)."""
    if isinstance(stabiliser, FiniteTime):
        raise ValueError(
            "the exact Jacobian needs a differentiable closed loop: the finite-time stabiliser's feedback "
            "(terms |y|^a, a < 1) is not differentiable on Z, where the orbit lies, so its variational "
            "equations do not exist there; use finite differences (jacobian='fd', `analyze --jacobian fd`)"
        )
    if not isinstance(stabiliser, PD):
        raise ValueError(f"stabiliser must be PD(...) for the exact Jacobian, got {stabiliser!r}")


class ClosedLoopField:
    """x' = f(x) of the rigid plant (pinned single support) under the continuous HZD controller, and its
    derivative along columns: the plant's q'' = X_B u - X_h, X = D^-1 [B, C q' + G] of the plant's model,
    u = `HzdController.law` on the controller's (the gait's design model, eq. 20 without supervisor).

    `plant_model` None is the controller's own model (one support solve serves both, as in the
    simulation); give one to simulate a robot that differs from the design (experiment B), or one with
    parameter gradients (`RabbitModel.with_parameter_gradients`). `w` is the controller's parameter
    (an AutoDiffXd for its column).
    """

    def __init__(
        self, gait: Gait, stabiliser: PD | None = None, plant_model: RabbitModel | None = None, w=0.0
    ):
        stabiliser = stabiliser if stabiliser is not None else PD()
        require_differentiable(stabiliser)
        self.controller = HzdController(gait, stabiliser=stabiliser)
        self.plant_model = plant_model if plant_model is not None else self.controller.model
        self._shared = plant_model is None
        self._curves = self.controller.curves_at(w)
        self._curves_value = self.controller.curves_at(float(autodiff.value(w)))

    def value(self, x: np.ndarray) -> np.ndarray:
        """f(x) (floats)."""
        X = self.controller.model.support_solve(x)
        u = self.controller.law(x, X, self._curves_value)
        Xp = X if self._shared else self.plant_model.support_solve(x)
        return np.concatenate([x[NQ:], Xp[:, :NU].dot(u) - Xp[:, NU]])

    def tangent(self, x: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f(x) and df/dx S + df/dsigma (10 x columns) by AutoDiffXd, x seeded with S; NaN where either
        is not finite (an integrator's wild trial state: the step is rejected)."""
        if not (np.isfinite(x).all() and np.isfinite(S).all()):
            return np.full(x.shape, np.nan), np.full(S.shape, np.nan)
        xa = autodiff.join(x, S)
        X = self.controller.model.support_solve(xa)
        u = self.controller.law(xa, X, self._curves)
        if u.dtype != object:  # NaN: LgLfh singular
            return np.full(x.shape, np.nan), np.full(S.shape, np.nan)
        Xp, dXp = autodiff.split(X if self._shared else self.plant_model.support_solve(xa))
        u, du = autodiff.split(u)
        # q'' = X_B u - X_h and its derivative, on the value and gradient arrays.
        qdd = Xp[:, :NU].dot(u) - Xp[:, NU]
        dqdd = np.einsum("ijd,j->id", dXp[:, :NU], u) + Xp[:, :NU].dot(du) - dXp[:, NU]
        return np.concatenate([x[NQ:], qdd]), np.vstack([S[NQ:], dqdd])


class VariationalStep(LeafSystem):
    """One step of the closed loop with its variational equations (see the module docstring).

    Continuous state: x = (q, q') (as a second-order system) and S (10 x `columns`, row-major);
    S' = df/dx S + df/dsigma. A witness on the guard max(p2v, min_step_length - p2h) (the plant's,
    `RabbitPlant`) ends the simulation at heel strike; `time_to_impact` predicts it for
    `simulation.advance`.
    """

    def __init__(self, field: ClosedLoopField, columns: int, limits: WalkLimits | None = None):
        super().__init__()
        self.field, self.columns = field, columns
        self.limits = limits if limits is not None else WalkLimits()
        self.DeclareContinuousState(NQ, NQ, 2 * NQ * columns)
        self._witness = self.MakeWitnessFunction(
            "heel_strike",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            weak(self._guard),
            PublishEvent(weak(self._on_heel_strike)),
        )

    def DoGetWitnessFunctions(self, context):
        return [self._witness]

    def DoCalcTimeDerivatives(self, context, derivatives):
        z = context.get_continuous_state_vector().CopyToVector()
        f, fS = self.field.tangent(z[: 2 * NQ], z[2 * NQ :].reshape(2 * NQ, self.columns))
        derivatives.SetFromVector(np.concatenate([f, fS.reshape(-1)]))

    def state(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(x, S) of a context."""
        z = context.get_continuous_state_vector().CopyToVector()
        return z[: 2 * NQ], z[2 * NQ :].reshape(2 * NQ, self.columns)

    def _guard(self, context) -> float:
        p2h, p2v = self.field.plant_model.walking_kinematics(self.state(context)[0])[0]
        return float(max(p2v, self.limits.min_step_length - p2h))

    def time_to_impact(self, context) -> float:
        x = self.state(context)[0]
        model = self.field.plant_model
        foot, foot_rate, _, _ = model.walking_kinematics(x)
        return time_to_heel_strike(
            foot,
            foot_rate,
            self.limits.min_step_length,
            lambda: model.swing_foot_acceleration(x, self.field.value(x)[NQ:])[1],
        )

    def _on_heel_strike(self, context, event):
        return EventStatus.ReachedTermination(self, "heel strike")


@dataclass(frozen=True)
class StepDerivatives:
    """One step of the full-order map from a point xi of the section S, with derivatives with respect to
    `columns` sigma (`step_derivatives`): the section coordinates "xi0".."xi8", then the named robot
    parameters (the plant's), then "w" if asked for. Times in s, rates in m/s."""

    columns: tuple[str, ...]
    xi: np.ndarray  # the starting point on S (9)
    xi_next: np.ndarray  # P(xi): the next pre-impact point (9)
    dxi_next: np.ndarray  # dP/dsigma (9 x columns), the impact time's variation included
    x_minus: np.ndarray  # the pre-impact state (q, q') reached (10)
    step_time: float
    dstep_time: np.ndarray
    rate: float  # step length over step time (paper eq. 11)
    drate: np.ndarray
    zeta: float  # zeta- = (gamma0(q-) q'-)^2 / 2 of the design model (for b1)
    dzeta: np.ndarray
    accuracy: float
    derivative_evaluations: int

    @property
    def jacobian(self) -> np.ndarray:
        """dP/dxi, 9 x 9: the full-order Poincare map's Jacobian on S."""
        return self.dxi_next[:, :NXI]

    def column(self, name: str) -> int:
        return self.columns.index(name)


def section_point(x: np.ndarray) -> np.ndarray:
    """xi = Pi x: the section's coordinates (q31, q32, q41, q42, q') of a pre-impact state x = (q, q')."""
    return np.asarray(x)[SECTION]


def step_derivatives(
    gait: Gait,
    xi: np.ndarray,
    *,
    stabiliser: PD | None = None,
    plant_params: RabbitParams | None = None,
    parameters: tuple[str, ...] = (),
    w_column: bool = False,
    accuracy: float = ACCURACY,
    integrator: str = "rk5",
    limits: WalkLimits | None = None,
) -> StepDerivatives:
    """One step of the full-order map P from xi on S with its exact derivatives (module docstring).

    The simulated robot has `plant_params` (default the gait's; the controller keeps the gait's design
    model, as `closed_loop.build_closed_loop` does), and the derivatives are with respect to xi, the
    plant's `parameters` (`params.MODEL_PARAMETERS`: its impact, flow and guard) and, with `w_column`,
    the controller's w at 0 (alpha + w delta_alpha). A ValueError for an invalid impact at xi, a
    non-differentiable stabiliser, or no heel strike within `limits.max_step_time`.
    """
    xi = np.asarray(xi, dtype=float)
    if xi.shape != (NXI,) or not np.isfinite(xi).all():
        raise ValueError(f"xi must be 9 finite section coordinates (q31, q32, q41, q42, q'), got {xi!r}")
    parameters = tuple(parameters)
    unknown = sorted(set(parameters) - set(MODEL_PARAMETERS))
    if unknown or len(set(parameters)) != len(parameters):
        raise ValueError(
            f"parameters must be distinct names of {', '.join(MODEL_PARAMETERS)}, got {parameters}"
        )
    limits = limits if limits is not None else WalkLimits()
    m = NXI + len(parameters) + int(w_column)
    columns = tuple(f"xi{j}" for j in range(NXI)) + parameters + (("w",) if w_column else ())
    seeds = np.eye(m)
    plant_params = plant_params if plant_params is not None else gait.params
    plant_model = None
    if parameters or plant_params != gait.params:
        plant_model = RabbitModel(plant_params)
        if parameters:
            plant_model = plant_model.with_parameter_gradients(
                {name: seeds[NXI + j] for j, name in enumerate(parameters)}
            )
    w = AutoDiffXd(0.0, seeds[-1]) if w_column else 0.0
    field = ClosedLoopField(gait, stabiliser, plant_model, w)
    model = field.plant_model

    # S(0) = d x+ / dsigma: the impact of E(xi) by AutoDiffXd (xi seeded, the parameters in the model).
    xi_seeded = autodiff.join(xi, seeds[:NXI])
    impact = rigid_impact(model, pre_impact_configuration(model, xi_seeded[:NU]), xi_seeded[NU:])
    if not impact.valid:
        raise ValueError(
            f"the impact at xi = {xi.round(6).tolist()} is not valid: "
            + "; ".join(impact.violations(RABBIT_FRICTION))
        )
    x0, S0 = autodiff.split(np.concatenate([impact.q_plus, impact.v_plus]))

    system = VariationalStep(field, m, limits)
    try:
        context = system.CreateDefaultContext()
        context.SetContinuousState(np.concatenate([x0, S0.reshape(-1)]))
        simulator = make_simulator(system, context, accuracy=accuracy, integrator=integrator)
        ended = advance(simulator, limits.max_step_time, time_to_event=system.time_to_impact)
        if not ended.terminated:
            raise ValueError(
                f"no heel strike within {limits.max_step_time:g} s from xi = {xi.round(6).tolist()}"
            )
        T = context.get_time()
        x, S = system.state(context)
        evaluations = simulator.get_integrator().get_num_derivative_evaluations()

        # The last of the event isolation: one Newton step along the flow to p2v = 0.
        foot, foot_rate, _, _ = model.walking_kinematics(x)
        f, fS = field.tangent(x, S)
        dt = -foot[1] / foot_rate[1]
        x, S, T = x + f * dt, S + fS * dt, T + dt
        foot, foot_rate, _, _ = model.walking_kinematics(x)
        f = field.value(x)
    finally:
        # Python systems outside a diagram keep themselves alive through what they declared (`lifetimes`).
        release(system)
        release(field.controller)
    dh_f = foot_rate[1]  # dh f: the swing foot's vertical velocity
    # dh S + dh/dsigma and dp2h S + dp2h/dsigma: the swing foot by AutoDiffXd, x seeded with S.
    _, dfoot = autodiff.split(model.swing_foot_position(autodiff.join(x[:NQ], S[:NQ])))
    dT = -dfoot[1] / dh_f
    dx = S + np.outer(f, dT)
    step_length = float(foot[0])
    dlength = dfoot[0] + foot_rate[0] * dT
    design = RabbitModel(gait.params) if plant_model is not None else model
    zeta_value, dzeta = autodiff.split(zeta_minus(design, autodiff.join(x, dx)))
    return StepDerivatives(
        columns=columns,
        xi=xi,
        xi_next=section_point(x),
        dxi_next=dx[SECTION],
        x_minus=x,
        step_time=float(T),
        dstep_time=dT,
        rate=step_length / T,
        drate=dlength / T - step_length * dT / T**2,
        zeta=float(zeta_value),
        dzeta=dzeta,
        accuracy=accuracy,
        derivative_evaluations=int(evaluations),
    )


def zeta_minus(model: RabbitModel, x):
    """zeta = (gamma0(q) q')^2 / 2 at x = (q, q'), gamma0 the last row of D: the restricted map's
    coordinate (reference notes, section 5), on floats or AutoDiffXd."""
    momentum = model.mass_matrix(x[:NQ])[NQ - 1] @ x[NQ:]
    return 0.5 * momentum * momentum


def fixed_point(gait: Gait, model: RabbitModel | None = None) -> tuple[np.ndarray, ZeroDynamics]:
    """xi* on S of the gait's periodic orbit (on S cap Z, from the converged zero dynamics: `orbit`) and
    those zero dynamics; a ValueError naming the gait when it has no periodic orbit."""
    zd = converged_zero_dynamics(gait, model)
    zd.require_fixed_point(gait.name, "no full-order fixed point to linearise about")
    q, v = zd.pre_impact_state(zd.zeta_star)
    return section_point(np.concatenate([q, v])), zd


@dataclass(frozen=True)
class FloquetMultipliers:
    """The full-order Poincare map's Jacobian on S at the gait's fixed point and its eigenvalues, the
    Floquet multipliers (largest first), with the one the zero dynamics predict (Theorem 2)."""

    gait: str
    method: str  # "exact" (variational equations) or "fd" (central differences, `step_map`)
    jacobian: np.ndarray
    multipliers: np.ndarray  # complex, by decreasing modulus
    delta_zero_sq: float  # the zero dynamics' multiplier
    zero_dynamics_index: int  # the multiplier nearest delta_zero^2
    accuracy: float  # of the integration (the variational step's, or each finite difference's runs)
    fixed_point_residual: float | None = None  # max |P(xi*) - xi*| of the variational step (exact only)
    derivative_evaluations: int = 0  # of the variational integration (exact only)

    @property
    def zero_dynamics_multiplier(self) -> complex:
        return complex(self.multipliers[self.zero_dynamics_index])

    @property
    def transverse(self) -> np.ndarray:
        """The other multipliers (those the stabiliser sets)."""
        return np.delete(self.multipliers, self.zero_dynamics_index)

    def to_dict(self) -> dict:
        """JSON-ready (`analyze --json`): ``floquet_multipliers`` (re, im, abs), ``zero_dynamics_multiplier``
        (which of them, its value, delta_zero^2 and their distance) and ``full_order_jacobian`` (how)."""
        predicted = self.zero_dynamics_multiplier
        return {
            "floquet_multipliers": complex_list(self.multipliers),
            "zero_dynamics_multiplier": {
                "index": self.zero_dynamics_index,
                "multiplier": complex_list([predicted])[0],
                "delta_zero_sq": self.delta_zero_sq,
                "difference": abs(predicted - self.delta_zero_sq),
            },
            "full_order_jacobian": {
                "method": self.method,
                "accuracy": self.accuracy,
                "largest_transverse_abs": float(np.abs(self.transverse).max()),
                "fixed_point_residual": self.fixed_point_residual,
                "derivative_evaluations": self.derivative_evaluations,
            },
        }


def complex_list(values) -> list[dict]:
    return [{"re": float(np.real(v)), "im": float(np.imag(v)), "abs": float(abs(v))} for v in values]


def sorted_eigenvalues(J: np.ndarray) -> np.ndarray:
    """Eigenvalues by decreasing modulus."""
    ev = np.linalg.eigvals(J)
    return ev[np.argsort(-np.abs(ev), kind="stable")]


def multipliers_of(
    gait: str, method: str, J: np.ndarray, delta_zero_sq: float, accuracy: float, **extra
) -> FloquetMultipliers:
    """The Floquet multipliers of a Jacobian J on S, the one nearest delta_zero^2 identified (`extra`: the
    variational step's residual and evaluations)."""
    ev = sorted_eigenvalues(J)
    nearest = int(np.argmin(np.abs(ev - delta_zero_sq)))
    return FloquetMultipliers(gait, method, J, ev, float(delta_zero_sq), nearest, float(accuracy), **extra)


def floquet_multipliers(
    gait: Gait, stabiliser: PD | None = None, accuracy: float = ACCURACY
) -> FloquetMultipliers:
    """The exact Floquet multipliers of the gait's periodic orbit under the PD stabiliser (module docstring);
    a ValueError for the finite-time stabiliser (use `step_map.full_order_jacobian`) or without an orbit.

    At the default accuracy 1e-7 the multiplier on Z is 3e-10 to 1.0e-9 from delta_zero^2 on the stable
    shipped gaits (3e-11 to 1e-10 at 1e-8), the Jacobian within 1.4e-7 of accuracy 1e-10's, in 1300-3100
    derivative evaluations (0.6-1.4 s); the errors scale with the accuracy, the cost by about 1.4x a
    decade.
    """
    require_differentiable(stabiliser if stabiliser is not None else PD())
    xi_star, zd = fixed_point(gait)
    step = step_derivatives(gait, xi_star, stabiliser=stabiliser, accuracy=accuracy)
    return multipliers_of(
        gait.name,
        "exact",
        step.jacobian,
        float(zd.delta_zero_sq),
        fixed_point_residual=float(np.abs(step.xi_next - xi_star).max()),
        accuracy=accuracy,
        derivative_evaluations=step.derivative_evaluations,
    )


__all__ = [
    "ACCURACY",
    "ClosedLoopField",
    "FloquetMultipliers",
    "JACOBIANS",
    "StepDerivatives",
    "VariationalStep",
    "complex_list",
    "fixed_point",
    "floquet_multipliers",
    "multipliers_of",
    "require_differentiable",
    "section_point",
    "sorted_eigenvalues",
    "step_derivatives",
    "zeta_minus",
]
