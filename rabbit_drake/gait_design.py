"""Gait design: choose alpha so that the hybrid zero dynamics walks well (WGK sec. V).

The decision variables are the free Bezier columns alpha_2..alpha_M; alpha_0,
alpha_1, theta+ and theta- follow by the impact-invariance conditions (9)-(10).
Every constraint is evaluated on the periodic orbit of the zero dynamics,
which is known in closed form once alpha is (reference notes, section 5), so
no simulation is needed inside the optimiser. Gradients come from Drake's
AutoDiffXd through the MultibodyPlant.

`design_gait` is one SNOPT solve from one starting point. `design_speed`
reaches a speed the way a user needs: a warm start from the nearest known
gaits (the shipped ones, or any given), then continuation in speed when the
warm start fails; an unreachable speed ends in a reason naming the
constraint that binds. `design_family` designs one gait per speed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.solvers import MathematicalProgram, SnoptSolver, SolverOptions

from .autodiff import matmul, value
from .model import H0, NQ, NU, R, RabbitModel, c
from .orbit import converged_orbit
from .params import RABBIT_FRICTION, RabbitParams
from .provenance import provenance
from .virtual_constraints import DEFAULT_ORDER, Gait, complete_alpha
from .zero_dynamics import ZeroDynamics, chebyshev_rule

MIN_PHASE_RANGE = 0.1  # rad: theta- - theta+ of any candidate

# The design objectives J (all per metre walked, on the periodic orbit; L step length, T step time):
COSTS = {
    # J = (1/L) integral_0^T |u|^2 dt   [N^2 m^2 s / m]: the paper-study's "torque" cost (WGK sec. V).
    "torque": "integral of squared torque per metre, (1/L) int_0^T |u|^2 dt (N^2 m^2 s/m)",
    # J = (1/L) integral_0^T sum_i max(u_i q_i', 0) dt   [J/m]: positive actuator work per metre.
    "energy": "positive actuator work per metre, (1/L) int_0^T sum_i max(u_i q_i', 0) dt (J/m)",
    # J = delta_zero^2 (1/L) integral_0^T |u|^2 dt: a smaller delta_zero^2 = drho/dzeta (faster
    # return to the orbit after a disturbance) at a bounded price in torque: minimising the product,
    # 1% less delta_zero^2 is worth 1% more torque cost. (Minimising delta_zero^2 alone, or the basin
    # ratio max V_zero / zeta+*, drives the gait onto the torque and friction limits.)
    "robust": "delta_zero^2 times the torque cost, delta_zero^2 (1/L) int_0^T |u|^2 dt (N^2 m^2 s/m)",
}
# Smoothing of max(p, 0) in the energy cost: (p + sqrt(p^2 + eps^2)) / 2 with eps in W.
POWER_SMOOTHING = 0.2

# Where the constraint names of the optimiser point, in words.
CONSTRAINT_MEANING = {
    "rate": "the walking rate equals the speed asked for",
    "delta_zero_sq": "delta_zero^2 within its bounds",
    "zeta_margin": "kinetic-energy margin zeta >= zeta_margin zeta+ along the step (the step completes)",
    "theta_monotone": "theta increases along the step",
    "normal_force": "stance normal force >= min_normal_force_fraction m g",
    "friction+": "stance friction cone",
    "friction-": "stance friction cone",
    "clearance": "swing-foot clearance",
    "torque": "torque limit",
    "impact_normal": "impact impulse pushes into the ground",
    "impact_friction+": "impact impulse in the friction cone",
    "impact_friction-": "impact impulse in the friction cone",
    "liftoff": "old stance foot lifts off at impact",
    "knee_alpha1_stance": "stance knee not hyperextended after impact",
    "knee_alpha1_swing": "swing knee not hyperextended after impact",
    "joint_range": "joint-angle range of the Bezier coefficients",
    "knee_straight": "knee at its straight limit (no hyperextension)",
    "phase_range": "legs in walking order (theta- - theta+ >= 0.1 rad)",
}
JOINT_NAMES = ("stance hip", "swing hip", "stance knee", "swing knee")


class GaitDesignError(RuntimeError):
    """The optimiser found no gait that meets the constraints; `binding` says which, in words."""

    def __init__(self, message: str, binding: str = ""):
        super().__init__(message)
        self.binding = binding


@dataclass(frozen=True)
class DesignSpec:
    """What a gait must satisfy (defaults: the constraints of the paper's RABBIT studies)."""

    speed: float  # average walking rate, m/s
    params: RabbitParams = field(default_factory=RabbitParams.wgk2003)
    order: int = DEFAULT_ORDER
    torque_limit: float = 150.0  # N m, the paper's actuator limit
    friction_coefficient: float = RABBIT_FRICTION  # stance foot and impact impulse, as in the full model
    # The cones are designed for mu - friction_margin: a gait on the very edge of the full model's cone
    # (the impact of fast gaits) would fail its impact check there at the first deviation of 1e-7.
    friction_margin: float = 0.005
    min_normal_force_fraction: float = 0.1  # F_N >= this * m g along the step
    delta_zero_sq_bounds: tuple[float, float] = (0.05, 0.85)  # exponential stability with margin
    zeta_margin: float = 0.1  # zeta(theta) >= this * zeta+ on the orbit: the step completes robustly
    swing_clearance: float = 0.03  # m; p2v >= 4 clearance s (1 - s) between lift-off and strike
    min_liftoff_velocity: float = 0.02  # m/s of the old stance foot per rad/s of theta'-
    nodes: int = 24  # Chebyshev nodes for the orbit inside the optimiser
    max_iterations: int = 400
    cost: str = "torque"  # a key of COSTS

    def __post_init__(self):
        if not (
            isinstance(self.speed, (int, float))
            and not isinstance(self.speed, bool)
            and np.isfinite(self.speed)
            and self.speed > 0
        ):
            raise ValueError(f"speed must be a positive number of m/s, got {self.speed!r}")
        if self.speed > 3.0:
            raise ValueError(f"speed {self.speed} m/s is beyond what a 0.8 m leg can walk (max 3 m/s)")
        if not isinstance(self.params, RabbitParams):
            raise ValueError("params must be RabbitParams")
        if not (isinstance(self.order, int) and 4 <= self.order <= 10):
            raise ValueError(f"order must be an integer in 4..10, got {self.order!r}")
        lo, hi = self.delta_zero_sq_bounds
        if not (0 < lo < hi and (hi < 1 or lo > 1)):
            raise ValueError(
                "delta_zero_sq_bounds must satisfy 0 < lo < hi < 1 (a stable orbit) or 1 < lo < hi "
                f"(an unstable one, for Remark 5), got {self.delta_zero_sq_bounds}"
            )
        for name in ("torque_limit", "friction_coefficient", "swing_clearance", "nodes", "max_iterations"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.friction_margin < self.friction_coefficient:
            raise ValueError(
                f"friction_margin must be in [0, friction_coefficient), got {self.friction_margin!r}"
            )
        if self.cost not in COSTS:
            raise ValueError(f"cost must be one of {', '.join(COSTS)}, got {self.cost!r}")

    @property
    def design_friction(self) -> float:
        """The friction coefficient the design's cones use: mu - friction_margin."""
        return self.friction_coefficient - self.friction_margin

    def at_speed(self, speed: float) -> DesignSpec:
        return dataclasses.replace(self, speed=speed)

    def describe(self) -> dict:
        """The spec as JSON-ready data (the parameter set by name)."""
        return {k: v for k, v in self.__dict__.items() if k != "params"}


@dataclass(frozen=True)
class InitialGuess:
    """A posture-based starting point, documented so every design is reproducible.

    Pre-impact posture: both hip-to-foot lines at +-beta from the vertical,
    with 2 l cos(knee/2) sin(beta) = step_length; knees bent by `knee`
    (stance) and `swing_knee`; torso leaning forward by `torso_lean` rad.
    Columns 2..M-2 interpolate linearly from the post-impact posture to the
    pre-impact one, with the swing knee bent further by `swing_knee_lift` at
    mid-step to clear the ground.
    """

    step_length: float
    torso_lean: float = 0.15
    knee: float = 0.25
    swing_knee: float = 0.25
    swing_knee_lift: float = 0.6

    @classmethod
    def for_speed(cls, speed: float) -> InitialGuess:
        return cls(step_length=float(np.clip(0.25 + 0.3 * speed, 0.25, 0.55)))

    def alpha_free(self, model: RabbitModel, order: int) -> np.ndarray:
        p = model.params
        reach = 2 * p.femur_length * np.cos(self.knee / 2)
        beta = np.arcsin(np.clip(self.step_length / (2 * reach), -0.99, 0.99))
        q1 = -self.torso_lean
        alpha_M = np.array(
            [
                -beta + self.knee / 2 - q1,  # stance femur behind
                beta + self.swing_knee / 2 - q1,  # swing femur ahead
                -self.knee,
                -self.swing_knee,
            ]
        )
        alpha_0 = H0 @ R @ np.concatenate([alpha_M, [q1]])
        s = np.linspace(0.0, 1.0, order + 1)[2:]
        free = alpha_0[:, None] + (alpha_M - alpha_0)[:, None] * s[None, :]
        free[3, :-2] -= self.swing_knee_lift * np.sin(np.pi * s[:-2])
        return free

    def describe(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class WarmStart:
    """A starting point taken from known gaits: their free columns alpha_2..alpha_M.

    `between` interpolates linearly in speed between two gaits that bracket
    the target: the optimal alpha varies smoothly with speed, so this lands
    much nearer the solution than either gait alone.
    """

    free: np.ndarray  # 4 x (M-1)
    source: str

    @classmethod
    def from_gait(cls, gait: Gait) -> WarmStart:
        return cls(np.array(gait.alpha[:, 2:]), f"gait {gait.name} ({gait_rate(gait):.4g} m/s)")

    @classmethod
    def between(cls, a: Gait, b: Gait, speed: float) -> WarmStart:
        va, vb = gait_rate(a), gait_rate(b)
        lam = (speed - va) / (vb - va)
        free = (1 - lam) * a.alpha[:, 2:] + lam * b.alpha[:, 2:]
        return cls(free, f"gaits {a.name} and {b.name} interpolated to {speed:.4g} m/s")

    @classmethod
    def extrapolated(cls, a: Gait, b: Gait, speed: float) -> WarmStart:
        """The secant through two solutions of a continuation, evaluated at `speed`."""
        start = cls.between(a, b, speed)
        return cls(start.free, f"secant through {a.name} and {b.name} at {speed:.4g} m/s")

    @classmethod
    def along_delta_alpha(
        cls, gait: Gait, speed: float, w_step: float = 0.01, w_max: float = 1.0
    ) -> WarmStart:
        """alpha + w delta_alpha of `gait` (eq. 13) with w chosen so that its periodic orbit walks at `speed`.

        This is what the PI supervisor would do to reach `speed`: a start with
        the rate constraint met (the others usually nearly so). When the orbit
        ceases to exist before `speed` is reached, the last w with an orbit.
        """
        model = RabbitModel(gait.params)
        d = gait.delta_alpha / np.abs(gait.delta_alpha).max()

        def rate(w: float) -> float | None:
            zd = ZeroDynamics.of(gait, model, w=w, delta_alpha=d, nodes=24)
            return float(zd.rate(zd.zeta_star)) if zd.has_fixed_point else None

        v0 = gait_rate(gait)
        up = rate(w_step)
        sign = 1.0 if (up is not None and (up - v0) * (speed - v0) > 0) else -1.0
        w_good = 0.0
        for j in range(1, int(round(w_max / w_step)) + 1):
            w = sign * j * w_step
            r = rate(w)
            if r is None:
                break
            if (r - speed) * (v0 - speed) <= 0:  # crossed
                lo, hi = w_good, w
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    r_mid = rate(mid)
                    if r_mid is not None and (r_mid - speed) * (v0 - speed) > 0:
                        lo = mid
                    else:
                        hi = mid
                w_good = lo
                break
            w_good = w
        free = gait.with_delta_alpha(d).at(w_good).alpha[:, 2:]
        return cls(free, f"gait {gait.name} ({v0:.4g} m/s) moved along its delta_alpha to {speed:.4g} m/s")

    def alpha_free(self, model: RabbitModel, order: int) -> np.ndarray:
        if self.free.shape != (NU, order - 1):
            raise ValueError(f"warm start from {self.source} has order {self.free.shape[1] + 1}, not {order}")
        return self.free

    def describe(self) -> dict:
        return {"warm_start": self.source}


@dataclass(frozen=True)
class DesignResult:
    gait: Gait
    report: dict
    wall_time: float
    evaluations: int


def gait_rate(gait: Gait) -> float:
    """The walking rate of a gait's periodic orbit (from its report, else computed)."""
    rate = gait.report.get("rate")
    if isinstance(rate, (int, float)) and math.isfinite(rate):
        return float(rate)
    return ZeroDynamics.of(gait).orbit_rate(gait.name)


class _Evaluator:
    """Cost and constraints of one candidate alpha, computed once per point and shared."""

    def __init__(self, spec: DesignSpec, model: RabbitModel, progress):
        self.spec = spec
        self.model = model
        self.progress = progress
        self._key = None
        self._out = None
        self.evaluations = 0
        self.started = time.perf_counter()
        self.n_nodes = spec.nodes + 1
        self.names = self._constraint_names()
        self.lb, self.ub = self.bounds()
        self.last = {}  # readable figures of the last point, for the progress display

    def _constraint_names(self):
        n = self.n_nodes
        names = ["rate", "delta_zero_sq"]
        names += [f"zeta_margin[{j}]" for j in range(n)]
        names += [f"theta_monotone[{j}]" for j in range(n)]
        names += [f"normal_force[{j}]" for j in range(n)]
        names += [f"friction+[{j}]" for j in range(n)]
        names += [f"friction-[{j}]" for j in range(n)]
        names += [f"clearance[{j}]" for j in range(1, n - 1)]
        names += [f"torque[{i},{j}]" for i in range(NU) for j in range(n)]
        names += [
            "impact_normal",
            "impact_friction+",
            "impact_friction-",
            "liftoff",
            "knee_alpha1_stance",
            "knee_alpha1_swing",
        ]
        return names

    def bounds(self):
        spec = self.spec
        n = self.n_nodes
        lo, hi = spec.delta_zero_sq_bounds
        lb = [0.0, lo] + [0.0] * (5 * n + (n - 2)) + [-1.0] * (NU * n) + [0.0] * 4 + [-np.inf] * 2
        ub = [0.0, hi] + [np.inf] * (5 * n + (n - 2)) + [1.0] * (NU * n) + [np.inf] * 4 + [0.0] * 2
        return np.array(lb), np.array(ub)

    def evaluate(self, x):
        key = (np.asarray(value(x)).tobytes(), np.asarray(x).dtype == object)
        if key == self._key:
            return self._out
        self._key = key
        self._out = self._compute(x)
        self.evaluations += 1
        if self.progress and self.evaluations % 10 == 0:
            self.progress(self.progress_line())
        return self._out

    def progress_line(self) -> str:
        """One line a user can read: where the candidate gait stands, not the optimiser's merit."""
        cost, cons = self._out
        violation, worst = self.worst_violation(value(cons))
        f = self.last
        elapsed = f"{time.perf_counter() - self.started:5.1f} s"
        head = f"  evaluation {self.evaluations:4d} ({elapsed})"
        if not f.get("orbit"):
            return (
                f"{head}: no periodic orbit yet (delta_zero^2 = {f['delta_zero_sq']:.3f}, "
                f"step length {f['step_length']:.3f} m); searching"
            )
        status = (
            "feasible" if violation <= 1e-6 else f"worst: {describe_constraint(worst)} off by {violation:.1e}"
        )
        return (
            f"{head}: rate {f['rate']:.4f} m/s (target {self.spec.speed:g}), step {f['step_length']:.3f} m, "
            f"delta_zero^2 {f['delta_zero_sq']:.3f}, {self.spec.cost} cost {f['cost']:.4g}; {status}"
        )

    def worst_violation(self, c) -> tuple[float, str]:
        excess = np.maximum(self.lb - c, c - self.ub)
        j = int(np.argmax(excess))
        return max(float(excess[j]), 0.0), self.names[j]

    def _compute(self, x):
        spec, model = self.spec, self.model
        p = model.params
        mg = p.total_mass * p.gravity
        alpha_free = np.asarray(x).reshape(NU, spec.order - 1)
        alpha, theta_plus, theta_minus = complete_alpha(model, alpha_free)
        zd = ZeroDynamics(model, alpha, theta_plus, theta_minus, nodes=spec.nodes)
        d2 = zd.delta_zero_sq
        # Guard the fixed point against delta^2 near 1 at infeasible iterates.
        one_minus = 1 - d2 if abs(value(1 - d2)) > 1e-3 else 1e-3
        zeta_star = -zd.V_minus / one_minus
        zeta_plus = d2 * zeta_star
        # A fixed scale (zeta for theta' = 1 rad/s), so that scaling never enters the gradients.
        zeta_scale = (p.total_mass * p.leg_length**2) ** 2
        prof = zd.along_step(zeta_plus, zeta_floor=1e-4 * zeta_scale)
        step_length = zd.step_length
        F_T, F_N = prof.stance_force
        mu = spec.design_friction
        s = zd.s
        clearance = (prof.swing_foot[1] - 4 * spec.swing_clearance * s * (1 - s))[1:-1]
        impact = zd.impact_unit  # for theta'- = 1
        I_T, I_N = impact[NQ + 2 :]
        liftoff = impact[NQ + 1]
        impulse_scale = p.total_mass  # N s per (rad/s)
        cons = np.concatenate(
            [
                [(step_length - spec.speed * prof.step_time) / spec.speed, d2],
                (zeta_plus - zd.V_zero - spec.zeta_margin * zeta_plus) / zeta_scale,
                # theta' = kappa1 xi2 > 0 needs kappa1 < 0, i.e. gamma0 dPhi/dtheta < 0 (WGK HH5).
                -zd.gamma0_dPhi / (p.total_mass * p.leg_length**2) - 0.05,
                F_N / mg - spec.min_normal_force_fraction,
                (mu * F_N - F_T) / mg,
                (mu * F_N + F_T) / mg,
                clearance / spec.swing_clearance,
                (prof.u / spec.torque_limit).reshape(-1),
                [
                    I_N / impulse_scale,
                    (mu * I_N - I_T) / impulse_scale,
                    (mu * I_N + I_T) / impulse_scale,
                    liftoff - spec.min_liftoff_velocity,
                    alpha[2, 1],
                    alpha[3, 1],
                ],
            ]
        )
        cost = self._cost(zd, prof, step_length, zeta_plus)
        self.last = {
            "delta_zero_sq": float(value(d2)),
            "step_length": float(value(step_length)),
            # A fixed point of rho (stable or not) from which the step completes.
            "orbit": bool(value(zeta_star) > 0 and value(zeta_plus) > float(np.max(value(zd.V_zero)))),
            "rate": float(value(step_length / prof.step_time)),
            "cost": float(value(cost)) * COST_SCALE[spec.cost],
        }
        return cost, cons

    def _cost(self, zd: ZeroDynamics, prof, step_length, zeta_plus):
        """The objective of `spec.cost` (see COSTS), divided by COST_SCALE so that it is of order one."""
        kind = self.spec.cost
        if kind == "torque":
            return prof.torque_integral / step_length / COST_SCALE[kind]
        if kind == "energy":
            work = _positive_work(zd, prof, smoothing=POWER_SMOOTHING)
            return work / step_length / COST_SCALE[kind]
        # robust: delta_zero^2 times the torque cost.
        return zd.delta_zero_sq * prof.torque_integral / step_length / COST_SCALE[kind]


def _positive_work(zd: ZeroDynamics, prof, smoothing: float | None = None):
    """The work of the positive joint power over the step, integral of sum_i max(u_i qdot_i, 0) dt.

    By the Chebyshev rule of `zd`'s nodes (dt = dtheta ds / theta_dot). With
    `smoothing`, max(p, 0) is the smooth (p + sqrt(p^2 + smoothing^2)) / 2 of
    the energy cost, whose gradient SNOPT needs.
    """
    _, Q = chebyshev_rule(len(zd.s) - 1)
    theta_dot = matmul(c, prof.qdot)
    power = prof.u * prof.qdot[:NU]
    if smoothing is None:
        positive = np.maximum(power, 0.0)
    else:
        positive = 0.5 * (power + np.sqrt(power * power + smoothing**2))
    return zd.dtheta * (Q[-1] @ (np.sum(positive, axis=0) / theta_dot))


# The objectives are divided by these inside the optimiser (order one near typical gaits).
COST_SCALE = {"torque": 100.0, "energy": 10.0, "robust": 100.0}


def describe_constraint(name: str) -> str:
    """A constraint name of the optimiser (such as torque[2,5]) in words."""
    group, _, index = name.partition("[")
    meaning = CONSTRAINT_MEANING.get(group, group)
    if group in ("torque", "joint_range", "knee_straight") and index:
        joint = int(index.split(",")[0])
        return f"{meaning} ({JOINT_NAMES[joint]})"
    return meaning


def active_constraints(
    names: Sequence[str], slack: np.ndarray, duals: np.ndarray, top: int = 3, tol: float = 1e-6
) -> list[dict]:
    """The constraint groups at their bounds at a solution (slack <= tol), by Lagrange multiplier.

    The walking-rate equality is always active and left out.
    """
    strength: dict[str, float] = {}
    for name, gap, dual in zip(names, np.asarray(slack, dtype=float), np.abs(np.asarray(duals, dtype=float))):
        if name == "rate" or not (gap <= tol and dual > 0):
            continue
        label = describe_constraint(name)
        strength[label] = max(strength.get(label, 0.0), float(dual))
    largest = max(strength.values(), default=0.0)
    ranked = sorted(((k, m) for k, m in strength.items() if m >= 1e-3 * largest), key=lambda kv: -kv[1])
    return [{"constraint": label, "multiplier": float(f"{m:.6g}")} for label, m in ranked[:top]]


def coefficient_bounds(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on every Bezier coefficient (4 x (M+1)): knees never hyperextend (q4 <= 0, by the
    convex-hull property of Bezier polynomials); hips within +-1.5 rad, knees bent at most 2 rad."""
    lower = np.tile(np.array([-1.5, -1.5, -2.0, -2.0])[:, None], (1, order + 1))
    upper = np.tile(np.array([1.5, 1.5, 0.0, 0.0])[:, None], (1, order + 1))
    return lower, upper


# SNOPT's stopping tolerances. A design is reproducible to these, not bit for bit: newer numpy,
# scipy or drake move the last bits of each evaluation, and SNOPT then stops at a point a little
# elsewhere inside them (2e-11 in alpha between the libraries of two days, measured 2026-12-24).
OPTIMALITY_TOLERANCE = 1e-5
FEASIBILITY_TOLERANCE = 1e-7


@contextlib.contextmanager
def _noting_interrupts(noted: list):
    """A Ctrl-C in the block appended to `noted` before it raises KeyboardInterrupt as ever.

    It is raised in a Python cost or constraint, where Drake's SNOPT interface catches it, stops the
    solve and raises RuntimeError("Exception while evaluating SNOPT costs and constraints:
    'KeyboardInterrupt ..."); `noted` tells that error from a point where the gait is undefined.
    The handler chains to the one in place; none is installed where SIGINT has no Python handler
    (ignored: a pool's worker) or cannot have one (a thread other than the main one)."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return

    def note(signum, frame):
        noted.append(signum)
        previous(signum, frame)

    signal.signal(signal.SIGINT, note)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Solve:
    """One SNOPT solve of the design programme; `torque_limit` is the limit enforced at the nodes."""

    def __init__(self, spec: DesignSpec, model: RabbitModel, x0: np.ndarray, progress):
        ev = self.ev = _Evaluator(spec, model, progress)
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(len(x0), "alpha")
        lower, upper = (b[:, 2:].reshape(-1) for b in coefficient_bounds(spec.order))
        box = prog.AddBoundingBoxConstraint(lower, upper, x)
        # theta- - theta+ = (c - c R) q- involves only alpha_M: keep the legs in walking order.
        phase_row = (c[:NU] - (c @ R)[:NU])[None, :]
        alpha_M = x.reshape(NU, spec.order - 1)[:, -1]
        phase = prog.AddLinearConstraint(phase_row, [MIN_PHASE_RANGE], [np.inf], alpha_M)
        gait_binding = prog.AddConstraint(lambda z: ev.evaluate(z)[1], ev.lb, ev.ub, x, description="gait")
        prog.AddCost(lambda z: ev.evaluate(z)[0], x)
        prog.SetInitialGuess(x, np.clip(x0, lower, upper))
        options = SolverOptions()
        solver = SnoptSolver()
        sid = solver.solver_id()
        options.SetOption(sid, "Major iterations limit", spec.max_iterations)
        options.SetOption(sid, "Major optimality tolerance", OPTIMALITY_TOLERANCE)
        options.SetOption(sid, "Major feasibility tolerance", FEASIBILITY_TOLERANCE)
        options.SetOption(sid, "Iterations limit", 100000)
        started = time.perf_counter()
        interrupts = []
        try:
            with _noting_interrupts(interrupts):
                result = solver.Solve(prog, None, options)
        except RuntimeError as err:
            if interrupts:
                raise KeyboardInterrupt from None  # the user's Ctrl-C, which SNOPT reported as an error
            raise GaitDesignError(
                f"no gait found at {spec.speed:g} m/s for {spec.params.name}: the optimiser stopped at a "
                f"point where the gait is undefined ({str(err).splitlines()[0][:200]})",
                "the gait is undefined where the optimiser went",
            ) from None
        self.wall = time.perf_counter() - started
        self.success = result.is_success()
        self.info = int(result.get_solver_details().info)
        self.x = result.GetSolution(x)
        cost, cons = ev.evaluate(self.x)
        self.cost_value = float(cost) * COST_SCALE[spec.cost]
        self.violation, self.worst = ev.worst_violation(cons)
        box_duals = result.GetDualSolution(box)
        # An upper bound (negative multiplier) on a knee coefficient is the straight knee.
        box_names = [
            f"{'knee_straight' if i >= 2 and box_duals[j] < 0 else 'joint_range'}[{i},{k}]"
            for j, (i, k) in enumerate((i, k) for i in range(NU) for k in range(2, spec.order + 1))
        ]
        slack = np.concatenate(
            [
                np.minimum(cons - ev.lb, ev.ub - cons),
                np.minimum(self.x - lower, upper - self.x),
                phase_row @ self.x.reshape(NU, -1)[:, -1] - MIN_PHASE_RANGE,
            ]
        )
        duals = np.concatenate(
            [result.GetDualSolution(gait_binding), box_duals, result.GetDualSolution(phase)]
        )
        self.active = active_constraints(list(ev.names) + box_names + ["phase_range"], slack, duals)


def design_gait(
    spec: DesignSpec,
    guess: InitialGuess | WarmStart | None = None,
    name: str | None = None,
    progress=None,
) -> DesignResult:
    """Solve for a gait meeting `spec` with SNOPT from one starting point; GaitDesignError when none.

    The torque limit is enforced at the quadrature nodes; when the peak
    between them (checked at 64 nodes) exceeds it, the solve is repeated from
    its solution with the node limit lowered by the excess (at most 3 times).
    """
    model = RabbitModel(spec.params)
    guess = guess if guess is not None else InitialGuess.for_speed(spec.speed)
    x0 = np.asarray(guess.alpha_free(model, spec.order), dtype=float).reshape(-1)
    if progress:
        how = guess.describe().get("warm_start", "the documented posture guess")
        progress(
            f"designing a gait at {spec.speed:g} m/s for {spec.params.name} ({spec.cost} cost, SNOPT) "
            f"from {how}"
        )
    node_limit = spec.torque_limit
    wall, evaluations = 0.0, 0
    resolves = 3
    for attempt in range(resolves + 1):
        inner = (
            spec if node_limit == spec.torque_limit else dataclasses.replace(spec, torque_limit=node_limit)
        )
        solve = _Solve(inner, model, x0, progress)
        wall, evaluations = wall + solve.wall, evaluations + solve.ev.evaluations
        gait = Gait.from_free(
            solve.x.reshape(NU, spec.order - 1),
            spec.params,
            name=name or f"{spec.params.name}-{spec.speed:.2f}",
            model=model,
        )
        report = gait_report(gait, spec, model)
        excess = report.get("peak_torque", 0.0) / spec.torque_limit
        torque_only = len(report["violations"]) == 1 and report["violations"][0].startswith("peak torque")
        if not (solve.success and torque_only and excess < 1.2) or attempt == resolves:
            break  # after the last allowed re-solve none follows: no lower limit to announce or record
        node_limit, x0 = node_limit / excess * (1 - 1e-4), solve.x
        if progress:
            progress(
                f"peak torque between the nodes is {excess:.4f} x the limit: again with {node_limit:.4g} N m"
            )
    report["design"] = {
        "speed_target": spec.speed,
        "cost": spec.cost,
        "cost_value": solve.cost_value,
        "snopt_info": solve.info,
        "wall_time_s": round(wall, 2),
        "evaluations": evaluations,
        "initial_guess": guess.describe(),
        "active": solve.active,
        "spec": spec.describe(),
        "provenance": provenance(),
    }
    if node_limit != spec.torque_limit:
        report["design"]["torque_limit_at_nodes"] = node_limit
    problems = report["violations"]
    if not solve.success or problems:
        binding = (
            problems[0] if problems else f"{describe_constraint(solve.worst)} (off by {solve.violation:.2g})"
        )
        raise GaitDesignError(
            f"no gait found at {spec.speed:g} m/s for {spec.params.name}: SNOPT info {solve.info} "
            f"({'converged' if solve.success else 'did not converge'}); "
            + ("violated: " + "; ".join(problems) if problems else f"worst: {binding}"),
            binding,
        )
    return DesignResult(gait.with_report(report), report, wall, evaluations)


def gait_report(gait: Gait, spec: DesignSpec | None = None, model: RabbitModel | None = None) -> dict:
    """Figures of merit of a gait on its periodic orbit, converged (`orbit.converged_orbit`): the
    extrema located between the quadrature nodes, the step time by adaptive quadrature."""
    model = model if model is not None else RabbitModel(gait.params)
    spec = spec if spec is not None else DesignSpec(speed=1.0, params=gait.params, order=gait.order)
    zd, orbit = converged_orbit(gait, model, swing_clearance=spec.swing_clearance)
    d2 = float(zd.delta_zero_sq)
    report = {
        "delta_zero_sq": d2,
        "has_stable_orbit": zd.has_stable_orbit,
        "violations": [],
    }
    if orbit is None:
        report["violations"].append(f"no periodic orbit (delta_zero^2 = {d2:.4f})")
        return report
    zeta_star = float(zd.zeta_star)
    prof = zd.along_step(d2 * zeta_star)
    I_T, I_N = zd.impact_unit[NQ + 2 :]
    positive_work = float(_positive_work(zd, prof))
    p = gait.params
    report.update(
        {
            "zeta_star": zeta_star,
            "V_max": float(zd.V_max),
            "step_length": float(zd.step_length),
            "step_time": orbit.step_time,
            "rate": orbit.rate,
            "peak_torque": orbit.peak_torque.value,
            "min_normal_force": orbit.min_normal_force.value,
            "max_friction_ratio": orbit.max_friction_ratio.value,
            "impact_friction_ratio": float(abs(I_T) / I_N),
            "min_swing_clearance_margin": orbit.min_swing_clearance_margin.value,
            "min_swing_height_ratio": orbit.min_swing_height_ratio.value,
            "torque_integral_per_m": float(prof.torque_integral / zd.step_length),
            "positive_work_per_m": positive_work / float(zd.step_length),
            "cost_of_transport": positive_work / float(zd.step_length) / (p.total_mass * p.gravity),
            "basin_ratio": float(zd.V_max) / (d2 * zeta_star),
            "torso_angle_at_impact": float(zd.q_minus[NQ - 1]),
            "quadrature_nodes": orbit.nodes,
        }
    )
    v = report["violations"]
    lo, hi = spec.delta_zero_sq_bounds
    tol = 1e-6
    if not lo - tol <= d2 <= hi + tol:
        v.append(f"delta_zero^2 = {d2:.4f} outside [{lo}, {hi}]")
    if report["peak_torque"] > spec.torque_limit * (1 + tol):
        v.append(f"peak torque {report['peak_torque']:.4g} N m > {spec.torque_limit:g} (the torque limit)")
    if report["min_normal_force"] <= 0:
        v.append(f"normal force {report['min_normal_force']:.1f} N <= 0")
    mu = spec.design_friction
    if report["max_friction_ratio"] > mu + tol:
        v.append(f"friction ratio {report['max_friction_ratio']:.4f} > {mu:g} (mu less the design margin)")
    if not (I_N > 0 and report["impact_friction_ratio"] <= mu + tol):
        v.append("impact impulse outside the friction cone")
    if report["min_swing_height_ratio"] <= 0:
        v.append("swing foot touches the ground between lift-off and strike")
    return report


# ------------------------------------------------------------------ reaching a speed
CONTINUATION_STEP = 0.05  # m/s: the largest step of a continuation in speed
CONTINUATION_MIN_STEP = 0.005  # m/s: below this a continuation gives up
ANCHOR_SPEEDS = (0.5, 0.4, 0.7, 0.3)  # m/s: cold starts tried for a robot without known gaits


def _same_robot(a: RabbitParams, b: RabbitParams) -> bool:
    da, db = a.to_dict(), b.to_dict()
    da.pop("name"), db.pop("name")
    return da == db


def usable_seeds(spec: DesignSpec, seeds: Sequence[Gait]) -> list[Gait]:
    """Seeds for `spec`: gaits of the same robot and Bezier order with a periodic orbit, by rate.

    Gaits whose delta_zero^2 lies within the spec's bounds are preferred; if
    none does, all are used.
    """
    usable = []
    for g in seeds:
        if g.order != spec.order or not _same_robot(g.params, spec.params):
            continue
        try:
            usable.append((gait_rate(g), g))
        except ValueError:
            continue
    lo, hi = spec.delta_zero_sq_bounds
    inside = [(v, g) for v, g in usable if lo <= g.report.get("delta_zero_sq", float("nan")) <= hi]
    chosen = inside or usable
    chosen.sort(key=lambda vg: (vg[0], vg[1].name))
    return [g for _, g in chosen]


def warm_start(seeds: Sequence[Gait], speed: float) -> tuple[WarmStart, Gait]:
    """The start from `seeds` (sorted by rate) for `speed`, and the nearest seed.

    Between two seeds: linear interpolation in speed; outside: the nearest
    seed moved along its delta_alpha to the speed (`WarmStart.along_delta_alpha`).
    """
    rates = [gait_rate(g) for g in seeds]
    nearest = min(range(len(seeds)), key=lambda j: (abs(rates[j] - speed), j))
    if abs(rates[nearest] - speed) <= 1e-6:
        return WarmStart.from_gait(seeds[nearest]), seeds[nearest]
    for j in range(len(seeds) - 1):
        if rates[j] < speed < rates[j + 1]:
            return WarmStart.between(seeds[j], seeds[j + 1], speed), seeds[nearest]
    return WarmStart.along_delta_alpha(seeds[nearest], speed), seeds[nearest]


def _frontier_reason(spec: DesignSpec, reached: DesignResult, seed: Gait, failure: GaitDesignError) -> str:
    reached_speed = reached.report["design"]["speed_target"]
    active = ", ".join(a["constraint"] for a in reached.report["design"].get("active", []))
    return (
        f"no gait at {spec.speed:g} m/s for {spec.params.name}: continuation in speed from {seed.name} "
        f"reached {reached_speed:.4g} m/s; beyond it the binding constraint fails: {failure.binding}"
        + (f" (active at {reached_speed:.4g} m/s: {active})" if active else "")
    )


def continue_in_speed(
    spec: DesignSpec, seed: Gait, name: str | None = None, progress=None
) -> tuple[DesignResult, int]:
    """Homotopy in speed: walk from `seed`'s rate to spec.speed in steps of at most CONTINUATION_STEP.

    Each step starts from the secant through the last two solutions (before
    there are two, from the last one moved along its delta_alpha). A failed
    step is halved; below CONTINUATION_MIN_STEP the continuation stops with
    GaitDesignError naming the constraint the last step could not meet (the
    binding one) and those active where it stopped. Returns the result and
    the number of solves.
    """
    v = v0 = gait_rate(seed)
    target = spec.speed
    n = max(1, math.ceil(abs(target - v0) / CONTINUATION_STEP - 1e-9))
    h = (target - v0) / n
    history: list[Gait] = []
    reached: DesignResult | None = None
    solves = 0
    while v != target:
        v_next = target if abs(target - v) <= abs(h) * (1 + 1e-9) else v + h
        if len(history) >= 2:
            start = WarmStart.extrapolated(history[-2], history[-1], v_next)
        else:
            start = WarmStart.along_delta_alpha(history[-1] if history else seed, v_next)
        if progress:
            progress(f"continuation: {v:.4g} -> {v_next:.4g} m/s")
        solves += 1
        try:
            result = design_gait(spec.at_speed(v_next), start, name=f"{spec.params.name}-{v_next:.4f}")
        except GaitDesignError as err:
            failure = err
            h /= 2
            if abs(h) >= CONTINUATION_MIN_STEP:
                continue
            if reached is None:  # stuck at the seed: what binds there, under this spec?
                solves += 1
                try:
                    reached = design_gait(spec.at_speed(v0), WarmStart.from_gait(seed), name=seed.name)
                except GaitDesignError as err:
                    raise GaitDesignError(
                        f"no gait at {spec.speed:g} m/s for {spec.params.name}: seed {seed.name} does not "
                        f"meet this spec at its own speed ({err})",
                        err.binding,
                    ) from None
            raise GaitDesignError(_frontier_reason(spec, reached, seed, failure), failure.binding) from None
        reached, v = result, v_next
        history.append(result.gait)
    if reached is None:  # the seed is at the target speed already
        reached, solves = design_gait(spec, WarmStart.from_gait(seed), name=name), 1
    gait = dataclasses.replace(reached.gait, name=name or f"{spec.params.name}-{target:.2f}")
    return DesignResult(gait, reached.report, reached.wall_time, reached.evaluations), solves


def design_speed(
    spec: DesignSpec,
    seeds: Sequence[Gait] | None = None,
    name: str | None = None,
    progress=None,
) -> DesignResult:
    """A gait at spec.speed wherever one exists in the design space.

    1. Warm start from `seeds` (default: the shipped gaits) of the same robot
       and order: interpolated between the two that bracket the speed, or
       the nearest one moved along its delta_alpha to the speed.
    2. If that fails, continuation in speed from the nearest seed
       (`continue_in_speed`).
    3. Without usable seeds: the documented cold start at the speed, and if
       that fails, a cold start at one of ANCHOR_SPEEDS followed by continuation.

    The result only depends on spec and seeds (not on earlier calls), so
    speeds can be designed in any order or in parallel. The route taken is
    recorded in report["design"]["route"].
    """
    started = time.perf_counter()
    if seeds is None:
        from .gaits import seed_gaits

        seeds = seed_gaits()
    usable = usable_seeds(spec, seeds)
    name = name or f"{spec.params.name}-{spec.speed:.2f}"
    if usable:
        start, nearest = warm_start(usable, spec.speed)
        try:
            result = design_gait(spec, start, name=name, progress=progress)
            return _with_route(result, f"warm start from {start.source}", started)
        except GaitDesignError as err:
            if abs(gait_rate(nearest) - spec.speed) < CONTINUATION_MIN_STEP:
                raise  # the nearest seed is at this very speed: no continuation can come nearer
            if progress:
                progress(f"warm start failed ({err}); continuation in speed from {nearest.name}")
        result, solves = continue_in_speed(spec, nearest, name, progress)
        return _with_route(result, f"continuation in speed from {nearest.name} ({solves} solves)", started)
    try:
        result = design_gait(spec, name=name, progress=progress)
        return _with_route(result, "cold start from the documented posture guess", started)
    except GaitDesignError as err:
        first_error = err
    for anchor_speed in ANCHOR_SPEEDS:
        if anchor_speed == spec.speed:
            continue
        try:
            anchor = design_gait(
                spec.at_speed(anchor_speed), name=f"{spec.params.name}-anchor", progress=progress
            )
        except GaitDesignError:
            continue
        result, solves = continue_in_speed(spec, anchor.gait, name, progress)
        route = f"cold start at {anchor_speed:g} m/s, then continuation in speed ({solves} solves)"
        return _with_route(result, route, started)
    raise GaitDesignError(
        f"{first_error}; no cold start at {', '.join(map(str, ANCHOR_SPEEDS))} m/s either",
        first_error.binding,
    )


def _with_route(result: DesignResult, route: str, started: float) -> DesignResult:
    report = dict(result.report)
    wall = time.perf_counter() - started
    report["design"] = {**report["design"], "route": route, "wall_time_s": round(wall, 2)}
    return DesignResult(result.gait.with_report(report), report, wall, result.evaluations)


# ------------------------------------------------------------------ families
@dataclass(frozen=True)
class FamilyRow:
    """One speed of a family: the gait, or why there is none."""

    speed: float
    gait: Gait | None
    reason: str = ""
    wall_time: float = 0.0

    @property
    def designed(self) -> bool:
        return self.gait is not None

    def to_dict(self) -> dict:
        r = self.gait.report if self.gait is not None else {}
        return {
            "speed": self.speed,
            "designed": self.designed,
            "name": self.gait.name if self.gait is not None else None,
            "rate": r.get("rate"),
            "delta_zero_sq": r.get("delta_zero_sq"),
            "step_length": r.get("step_length"),
            "step_time": r.get("step_time"),
            "peak_torque": r.get("peak_torque"),
            "stable": r.get("has_stable_orbit"),
            "cost": r.get("design", {}).get("cost"),
            "cost_value": r.get("design", {}).get("cost_value"),
            "route": r.get("design", {}).get("route"),
            "wall_time_s": round(self.wall_time, 2),
            "reason": self.reason,
        }


def design_one(spec: DesignSpec, seeds: Sequence[Gait] | None = None, progress=None) -> FamilyRow:
    """One row of a family: `design_speed`, a failure turned into a row with its reason.

    `progress` gets one line for the row when it is done (not the optimiser's).
    """
    started = time.perf_counter()
    try:
        result = design_speed(spec, seeds)
        row = FamilyRow(spec.speed, result.gait, "", time.perf_counter() - started)
    except (GaitDesignError, ValueError) as err:
        row = FamilyRow(spec.speed, None, str(err), time.perf_counter() - started)
    if progress:
        if row.designed:
            r = row.gait.report
            what = f"delta_zero^2 {r['delta_zero_sq']:.4f}, step {r['step_length']:.3f} m"
            progress(
                f"{spec.speed:g} m/s: designed in {row.wall_time:.1f} s ({r['design']['route']}): {what}"
            )
        else:
            progress(f"{spec.speed:g} m/s: {row.reason} ({row.wall_time:.1f} s)")
    return row


def design_family(
    speeds: Sequence[float],
    spec: DesignSpec,
    seeds: Sequence[Gait] | None = None,
    progress=None,
    map_rows: Callable | None = None,
) -> list[FamilyRow]:
    """One gait per speed (spec with its speed replaced), each designed independently by `design_speed`.

    Every speed starts from the same seeds, so the rows do not depend on one
    another: `map_rows(function, specs)` (default: the serial built-in
    `map`) may run them in parallel and gives the same numbers. A robot
    without usable seeds gets one anchor gait first (the cold start at the
    requested speed nearest 0.5 m/s, as `design_speed` would), shared by all rows.
    """
    speeds = [float(v) for v in speeds]
    if not speeds:
        raise ValueError("speeds must hold at least one speed")
    specs = [spec.at_speed(v) for v in speeds]  # validates every speed first
    if seeds is None:
        from .gaits import seed_gaits

        seeds = seed_gaits()
    seeds = list(seeds)
    if not usable_seeds(spec, seeds):
        if progress:
            progress(f"no known gait of {spec.params.name} (order {spec.order}): an anchor gait first")
        for v in sorted(speeds, key=lambda v: (abs(v - 0.5), v)):
            row = design_one(spec.at_speed(v), [], progress)
            if row.designed:
                seeds.append(row.gait)
                break
    run = map_rows or map
    return list(run(functools.partial(design_one, seeds=seeds, progress=progress), specs))


def parse_speeds(text: str) -> list[float]:
    """'A:B:STEP' (A to B inclusive) or 'V1,V2,...' in m/s."""
    text = text.strip()
    try:
        if ":" in text:
            a, b, step = (float(x) for x in text.split(":"))
            if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(step) and step > 0 and b >= a):
                raise ValueError
            n = (b - a) / step
            if abs(n - round(n)) > 1e-6 or round(n) > 200:
                raise ValueError
            speeds = [round(a + k * step, 10) for k in range(int(round(n)) + 1)]
        else:
            speeds = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(
            f"malformed speeds {text!r}: use A:B:STEP such as 0.2:0.8:0.1 (B - A a whole number of steps, "
            "at most 200) or a list such as 0.15,0.5,0.8"
        ) from None
    for v in speeds:
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"speeds must be positive m/s, got {v:g} in {text!r}")
    if len(set(speeds)) != len(speeds):
        raise ValueError(f"speeds must not repeat, got {text!r}")
    return speeds


def print_progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
