"""The step-to-step map of eq. (14), linearised (eqs. 15-17), its sensitivities (22-23), and PI gains.

Derivatives come from Drake's AutoDiffXd through the zero-dynamics code;
`verify_linearisation` and `full_order_jacobian` obtain the same objects
from central finite differences of full-model simulations instead.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff

from .autodiff import split
from .closed_loop import build_closed_loop, pre_impact_states, walk
from .controller import PD, FiniteTime
from .errors import ArgumentError
from .floquet import (  # noqa: F401 - sorted_eigenvalues' home is floquet; importable from here as before
    JACOBIANS,
    FloquetMultipliers,
    complex_list,
    floquet_multipliers,
    multipliers_of,
    require_differentiable,
    sorted_eigenvalues,
)
from .impact import rigid_impact
from .model import NQ, NU, RabbitModel
from .parallel import Workers, workers_for
from .provenance import provenance
from .speed_band import (  # noqa: F401 - their home is speed_band; importable from here as before
    REACH_FRICTION,
    REACH_TORQUE_LIMIT,
    REACH_W_MAX,
    ReachableRates,
    admissible_orbit,
    reachable_rates,
)
from .supervisor import PiGains
from .virtual_constraints import Gait, pre_impact_configuration, validate_delta_alpha
from .zero_dynamics import DEFAULT_NODES, ZeroDynamics


@dataclass(frozen=True)
class StepMapLinearisation:
    """Eq. (15): dz+ = a11 dz + b1 dw, deta+ = a21 dz + b2 dw, at the fixed point, z = zeta-."""

    zeta_star: float
    rate_star: float
    delta_zero_sq: float
    a11: float
    b1: float
    a21: float
    b2: float

    @property
    def dc_gain(self) -> float:
        """a21 b1 + b2 (1 - a11), non-zero iff the DC gain of (15) is (eq. 17)."""
        return self.a21 * self.b1 + self.b2 * (1 - self.a11)

    def to_dict(self) -> dict:
        return {**asdict(self), "dc_gain": self.dc_gain}


def _zero_dynamics_with_fixed_point(gait: Gait, model: RabbitModel) -> ZeroDynamics:
    return ZeroDynamics.of(gait, model).require_fixed_point(gait.name, "nothing to linearise")


def linearise(
    gait: Gait, delta_alpha=None, model: RabbitModel | None = None, nodes: int = DEFAULT_NODES
) -> StepMapLinearisation:
    """a11, b1, a21, b2 of eq. (16) by AutoDiffXd with respect to (zeta-, w); delta_alpha: the gait's.
    `nodes`: of the quadrature (32 hold the shipped gaits' rates to 1e-10; near the existence boundary
    of an orbit more are needed, see `orbit`)."""
    model = model if model is not None else RabbitModel(gait.params)
    delta_alpha = validate_delta_alpha(gait.delta_alpha if delta_alpha is None else delta_alpha, gait.order)
    zd0 = _zero_dynamics_with_fixed_point(gait, model)
    zeta_star = float(zd0.zeta_star)
    z, w = InitializeAutoDiff(np.array([zeta_star, 0.0])).flatten()
    zd = ZeroDynamics(model, gait.alpha + w * delta_alpha, gait.theta_plus, gait.theta_minus, nodes)
    (rho_value, eta_value), grad = split(np.array([zd.rho(z), zd.rate(z)]))
    return StepMapLinearisation(
        zeta_star=zeta_star,
        rate_star=float(eta_value),
        delta_zero_sq=float(zd0.delta_zero_sq),
        a11=float(grad[0, 0]),
        b1=float(grad[0, 1]),
        a21=float(grad[1, 0]),
        b2=float(grad[1, 1]),
    )


@dataclass(frozen=True)
class Sensitivity:
    """d rho / d alpha_k^i and d vbar / d alpha_k^i at the fixed point (eq. 23) (i from 1)."""

    i: int
    k: int
    drho: float
    dvbar: float

    @property
    def satisfies_condition(self) -> bool:
        """Both non-zero with the same sign: delta_alpha = +-e_ik gives b1, b2 > 0 (Remark 3)."""
        return self.drho * self.dvbar > 0

    def to_dict(self) -> dict:
        return {**asdict(self), "satisfies_condition": self.satisfies_condition}


def seeded_zero_dynamics(
    gait: Gait, model: RabbitModel, entries, extra=(), nodes: int = DEFAULT_NODES
) -> tuple[ZeroDynamics, np.ndarray]:
    """The zero dynamics of the gait with alpha[i, k], (i, k) in `entries`, as AutoDiffXd seeds.

    The derivative vector is d / d (alpha[entries], extra): entry j of the
    gradient is alpha[entries[j]], the floats `extra` follow. Returns the
    zero dynamics and the seeds of `extra` (AutoDiffXd, in order).
    """
    seeds = InitializeAutoDiff(np.array([gait.alpha[i, k] for i, k in entries] + list(extra))).flatten()
    alpha = np.array([[AutoDiffXd(float(a)) for a in row] for row in gait.alpha])
    for (i, k), seed in zip(entries, seeds):
        alpha[i, k] = seed
    zd = ZeroDynamics(model, alpha, gait.theta_plus, gait.theta_minus, nodes)
    return zd, seeds[len(entries) :]


def sensitivities(gait: Gait, model: RabbitModel | None = None) -> list[Sensitivity]:
    """The table of eqs. (22)-(23) for i = 1..4, k = 2..M-2, in one AutoDiffXd pass."""
    model = model if model is not None else RabbitModel(gait.params)
    zd0 = _zero_dynamics_with_fixed_point(gait, model)
    zeta_star = float(zd0.zeta_star)
    M = gait.order
    entries = [(i, k) for i in range(NU) for k in range(2, M - 1)]
    zd, _ = seeded_zero_dynamics(gait, model, entries)
    _, grad = split(np.array([zd.rho(zeta_star), zd.rate(zeta_star)]))
    return [Sensitivity(i + 1, k, float(grad[0, j]), float(grad[1, j])) for j, (i, k) in enumerate(entries)]


# ------------------------------------------------------------------------ gains
def closed_loop_matrix(lin: StepMapLinearisation, Kp: float, KI: float, K3: float = 0.0) -> np.ndarray:
    """(15) with (19) (and Remark 5's K3 dz) in the state (dz, deta, de).

    w(k) = -Kp deta(k) + KI de(k) + K3 dz(k); de(k+1) = de(k) - deta(k).
    """
    feedback = np.array([K3, -Kp, KI])
    A = np.array([[lin.a11, 0.0, 0.0], [lin.a21, 0.0, 0.0], [0.0, -1.0, 1.0]])
    return A + np.outer([lin.b1, lin.b2, 0.0], feedback)


def spectral_radius(lin: StepMapLinearisation, Kp: float, KI: float, K3: float = 0.0) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(lin, Kp, KI, K3)))))


def gain_grid(lin: StepMapLinearisation, kp: np.ndarray, ki: np.ndarray, K3: float = 0.0) -> np.ndarray:
    """Spectral radius of the closed loop over a (KI x Kp) grid: entry [i, j] is for (kp[j], ki[i])."""
    KP, KI = np.meshgrid(np.asarray(kp, dtype=float), np.asarray(ki, dtype=float))
    A = np.broadcast_to(closed_loop_matrix(lin, 0.0, 0.0, K3), KP.shape + (3, 3)).copy()
    b = np.array([lin.b1, lin.b2, 0.0])
    A[..., :, 1] -= b * KP[..., None]  # the -Kp deta column of (19)
    A[..., :, 2] += b * KI[..., None]  # the KI de column
    return np.abs(np.linalg.eigvals(A)).max(axis=-1)


def gain_scale(lin: StepMapLinearisation) -> float:
    """A natural unit for Kp and KI: the gain that moves the rate by its own error in one step."""
    return 1.0 / max(abs(lin.b2), abs(lin.a21 * lin.b1) / max(1 - abs(lin.a11), 0.05), 1e-9)


def recommend_gains(lin: StepMapLinearisation, use_K3: bool = False) -> dict:
    """Gains minimising the closed-loop spectral radius (grid search, then Nelder-Mead)."""
    from scipy.optimize import minimize

    scale = gain_scale(lin)
    axis = np.linspace(-1.0, 4.0, 41) * scale
    # The grid's first smallest radius, Kp major (gain_grid's rows are KI).
    j, i = np.unravel_index(int(np.argmin(gain_grid(lin, axis, axis).T)), (axis.size, axis.size))
    x0 = [float(axis[j]), float(axis[i])] + ([0.0] if use_K3 else [])

    def objective(x):
        return spectral_radius(lin, x[0], x[1], x[2] if use_K3 else 0.0)

    result = minimize(
        objective, x0, method="Nelder-Mead", options={"xatol": 1e-6 * scale, "fatol": 1e-9, "maxiter": 2000}
    )
    out = {"Kp": float(result.x[0]), "KI": float(result.x[1]), "spectral_radius": float(result.fun)}
    if use_K3:
        out["K3"] = float(result.x[2])
    return out


def describe_gains(gains: PiGains) -> str:
    """'Kp = 5, KI = 2' or, with Remark 5's gain, 'Kp = 5, KI = 2, K3 = 1'."""
    text = f"Kp = {gains.Kp:g}, KI = {gains.KI:g}"
    return text + (f", K3 = {gains.K3:g}" if gains.K3 else "")


def check_gains(lin: StepMapLinearisation, gains: PiGains) -> float:
    """Spectral radius of (15) with (19) for these gains, K3 included (Remark 5, eq. 26).

    A RuntimeWarning naming every gain when they do not stabilise the linearised step map.
    """
    radius = spectral_radius(lin, gains.Kp, gains.KI, gains.K3)
    if radius >= 1:
        warnings.warn(
            f"PI gains {describe_gains(gains)} do not stabilise this gait's linearised step map "
            f"(closed-loop spectral radius {radius:.3f} >= 1)",
            RuntimeWarning,
            stacklevel=2,
        )
    return radius


# ------------------------------------------------------------ full-model checks
@dataclass(frozen=True)
class FullModelSettings:
    """Simulation settings of the finite-difference checks (tight, because differences divide by h)."""

    accuracy: float = 1e-8
    integrator: str = "rk5"
    stabiliser: object = PD()


def _zeta(model: RabbitModel, x: np.ndarray) -> float:
    return 0.5 * float(model.mass_matrix(x[:NQ])[NQ - 1] @ x[NQ:]) ** 2


def _one_step(loop, initial_state, settings, w=0.0):
    """The pre-impact state and the rate of one simulated step of `loop` (a fresh context each call)."""
    result = walk(
        loop, 1, initial_state=initial_state, accuracy=settings.accuracy, integrator=settings.integrator, w=w
    )
    if result.status != "walking":
        raise RuntimeError(f"finite-difference step did not complete: {result.reason}")
    return pre_impact_states(result)[0], result.steps[0].rate


# What a worker built for the last gait it was given: its model, zero dynamics and closed loops (one
# per delta_alpha direction), reused by the items of one check (each walk from a fresh context).
_BUILT: dict = {}


def _built(gait: Gait, settings: FullModelSettings, direction: tuple[int, int] | None = None):
    """(model, zero dynamics with its fixed point, closed loop) of `gait` under `settings`; with
    `direction` (i, k), the loop walks on delta_alpha = e_ik."""
    key = (gait.key(), settings)
    if _BUILT.get("key") != key:
        _BUILT.clear()
        model = RabbitModel(gait.params)
        _BUILT.update(key=key, model=model, zd=_zero_dynamics_with_fixed_point(gait, model), loops={})
    loops = _BUILT["loops"]
    if direction not in loops:
        delta_alpha = None
        if direction is not None:
            delta_alpha = np.zeros((NU, gait.order + 1))
            delta_alpha[direction] = 1.0
        loops[direction] = build_closed_loop(gait, delta_alpha=delta_alpha, stabiliser=settings.stabiliser)
    return _BUILT["model"], _BUILT["zd"], loops[direction]


@dataclass(frozen=True)
class _StepRun:
    """One one-step run of `verify_linearisation`, as data a worker takes: from the impact at zeta- =
    `zeta_minus` on the closed loop of `gait` (along delta_alpha = e_ik of `direction`, or the gait's
    own), with the supervisor's parameter at `w`."""

    gait: Gait
    settings: FullModelSettings
    zeta_minus: float
    direction: tuple[int, int] | None
    w: float


def _step_run(run: _StepRun) -> tuple[float, float]:
    """zeta- and the rate at the end of the step of `run` (for `parallel.Workers`)."""
    model, zd, loop = _built(run.gait, run.settings, run.direction)
    x, rate = _one_step(loop, zd.post_impact_state(run.zeta_minus), run.settings, run.w)
    return _zeta(model, x), rate


def verify_linearisation(
    gait: Gait,
    settings: FullModelSettings | None = None,
    h_zeta: float = 1e-3,
    h_w: float = 1e-3,
    table: bool = True,
    workers: int | Workers = 1,
) -> dict:
    """a11, b1, a21, b2 and every sensitivity from central differences of one-step full-model simulations
    (`workers`: see `full_order_jacobian`)."""
    settings = settings or FullModelSettings()
    with workers_for(workers) as pool:
        zd = _zero_dynamics_with_fixed_point(gait, RabbitModel(gait.params))
        zeta_star = float(zd.zeta_star)
        dz = h_zeta * zeta_star
        # The one-step runs, as (zeta-, the delta_alpha direction (i, k) or None, w), in +/- pairs.
        runs = [(zeta_star + dz, None, 0.0), (zeta_star - dz, None, 0.0)]
        runs += [(zeta_star, None, h_w), (zeta_star, None, -h_w)]
        directions = [(i, k) for i in range(NU if table else 0) for k in range(2, gait.order - 1)]
        runs += [(zeta_star, d, w) for d in directions for w in (h_w, -h_w)]
        items = [_StepRun(gait, settings, *run) for run in runs]
        try:
            (zp, rp), (zm, rm), (zwp, rwp), (zwm, rwm), *rest = pool.map(_step_run, items)
        finally:
            _BUILT.clear()  # what this process built (when the runs ran here) goes with the check
    out = {"a11": (zp - zm) / (2 * dz), "a21": (rp - rm) / (2 * dz)}
    out["b1"], out["b2"] = (zwp - zwm) / (2 * h_w), (rwp - rwm) / (2 * h_w)
    out["sensitivity"] = [
        {"i": i + 1, "k": k, "drho": (zp - zm) / (2 * h_w), "dvbar": (rp - rm) / (2 * h_w)}
        for (i, k), (zp, rp), (zm, rm) in zip(directions, rest[0::2], rest[1::2])
    ]
    return out


@dataclass(frozen=True)
class _Column:
    """Column `j` of `full_order_jacobian` with step `h`, as data a worker takes."""

    gait: Gait
    settings: FullModelSettings
    h: float
    j: int


def _column(column: _Column) -> np.ndarray:
    """The central difference of the full-order Poincare map along coordinate j (two one-step runs)."""
    model, zd, loop = _built(column.gait, column.settings)
    q_star, v_star = zd.pre_impact_state(zd.zeta_star)
    x_star = np.concatenate([q_star[:NU], v_star])

    def poincare(coords):
        q = pre_impact_configuration(model, coords[:NU])
        impact = rigid_impact(model, q, coords[NU:])
        x, _ = _one_step(loop, (impact.q_plus, impact.v_plus), column.settings)
        return np.concatenate([x[:NU], x[NQ:]])

    e = np.zeros(2 * NQ - 1)
    e[column.j] = column.h
    return (poincare(x_star + e) - poincare(x_star - e)) / (2 * column.h)


def full_order_jacobian(
    gait: Gait,
    settings: FullModelSettings | None = None,
    h: float = 1e-3,
    workers: int | Workers = 1,
    meanwhile: Callable[[], None] | None = None,
) -> np.ndarray:
    """Jacobian of the full-order Poincare map on S at the fixed point, by central differences.

    Coordinates on S: (q31, q32, q41, q42, q') of the pre-impact state; q1
    follows from the guard. Each evaluation applies the impact map and
    simulates one step (of one closed-loop diagram, a fresh context each), so
    the impact-time sensitivity is included. h = 1e-3 (rad, rad/s): against
    a reference at accuracy 1e-10, max |J - J_ref| over the shipped gaits is
    2e-4 with h = 1e-3 and up to 6e-3 with h = 1e-4, where the integration
    error divided by h dominates.

    `workers`: `parallel.Workers` to compute the columns on, or a number of local processes (1: this
    process). Each column is two independent runs from fresh contexts, so J is bit for bit the serial
    one. `meanwhile()` runs here as they compute (`Workers.map`).
    """
    settings = settings or FullModelSettings()
    with workers_for(workers) as pool:
        _zero_dynamics_with_fixed_point(gait, RabbitModel(gait.params))  # before any work: an orbit
        columns = [_Column(gait, settings, h, j) for j in range(2 * NQ - 1)]
        try:
            return np.column_stack(pool.map(_column, columns, meanwhile))
        finally:
            _BUILT.clear()


@dataclass(frozen=True)
class Analysis:
    """What `analyze` found for one gait (`rabbit-drake analyze`; its --json is `to_json`): the step map
    linearised (eqs. 15-17), the sensitivity table (22-23), the closed loop of `gains` (19) and the
    gains that minimise its spectral radius; optionally the full-order Poincare map's eigenvalues
    (Theorem 2), the finite-difference check of every derivative, and delta_alpha's comparison
    (`delta_alpha.compare`). `figure`: the gain-region figure's file, when drawn."""

    gait: str
    linearisation: StepMapLinearisation
    sensitivity: tuple[Sensitivity, ...]
    gains: PiGains
    eigenvalues: tuple[complex, ...]  # of the closed loop with `gains`, largest first
    recommended_gains: dict  # `recommend_gains`: Kp, KI, spectral_radius
    floquet: FloquetMultipliers | None = None  # of the full-order Poincare map on S
    parameter_sensitivities: object | None = None  # `parameter_sensitivity.ParameterSensitivities`
    finite_difference_check: dict | None = None
    delta_alpha_comparison: dict | None = None
    figure: str | None = None
    provenance: dict = field(default_factory=dict)

    @property
    def full_order_eigenvalues(self) -> tuple[complex, ...] | None:
        """The Floquet multipliers, largest first (None without the full-order map)."""
        return None if self.floquet is None else tuple(complex(v) for v in self.floquet.multipliers)

    @property
    def spectral_radius(self) -> float:
        """Of the closed loop with `gains`."""
        return float(np.abs(np.asarray(self.eigenvalues)).max())

    def to_json(self) -> dict:
        lin = self.linearisation
        out = {
            "gait": self.gait,
            **lin.to_dict(),
            "dc_gain_nonzero": abs(lin.dc_gain) > 1e-12,
            "sensitivity": [s.to_dict() for s in self.sensitivity],
            "closed_loop": {
                "Kp": self.gains.Kp,
                "KI": self.gains.KI,
                "eigenvalues": complex_list(self.eigenvalues),
                "spectral_radius": self.spectral_radius,
            },
            "recommended_gains": self.recommended_gains,
        }
        if self.floquet is not None:
            out.update(self.floquet.to_dict())
            out["full_order_eigenvalues"] = out["floquet_multipliers"]  # its name before 0.2, for one release
        optional = {
            "parameter_sensitivities": None
            if self.parameter_sensitivities is None
            else self.parameter_sensitivities.to_dict(),
            "finite_difference_check": self.finite_difference_check,
            "delta_alpha_comparison": self.delta_alpha_comparison,
            "figure": self.figure,
        }
        out.update({k: v for k, v in optional.items() if v is not None})
        out["provenance"] = self.provenance
        return out


def analyze(
    gait: Gait,
    gains: PiGains | None = None,
    *,
    full_order: bool = True,
    jacobian: str = "exact",
    parameter_sensitivity: bool = False,
    verify: bool = False,
    delta_alpha: bool = False,
    experiment: bool = True,
    settings: FullModelSettings | None = None,
    workers: int | Workers = 1,
) -> Analysis:
    """Everything `rabbit-drake analyze` reports.

    `full_order`: the full-order Poincare map's Floquet multipliers on S (`Analysis.floquet`), its
    Jacobian `jacobian` "exact" (`floquet`: variational equations, the PD stabiliser only) or "fd"
    (`full_order_jacobian`, central differences on `workers`, the reduced-order analysis here while
    they compute); `parameter_sensitivity`: the robot's parameters' table (`parameter_sensitivity`,
    its second-derivative steps on `workers`). `delta_alpha`: also compare the paper's delta_alpha
    with the optimised one (`delta_alpha.compare`, with experiment A when `experiment`, its walks on
    the same workers).
    """
    gains = gains if gains is not None else PiGains(5.0, 2.0)
    if gains.K3:
        raise ArgumentError(
            "gains", "takes KP,KI here; Remark 5's K3 is reported by analysis/remark5_unstable_gait.py"
        )
    if jacobian not in JACOBIANS:
        raise ArgumentError("jacobian", f"must be one of {', '.join(JACOBIANS)}, got {jacobian!r}")
    settings = settings or FullModelSettings()
    if (full_order and jacobian == "exact") or parameter_sensitivity:
        require_differentiable(settings.stabiliser)
    zd = _zero_dynamics_with_fixed_point(gait, RabbitModel(gait.params))  # no orbit: one line, no work
    reduced = {}  # filled by reduced_order, here, while the workers compute the full-order map

    def reduced_order() -> None:
        model = RabbitModel(gait.params)
        lin = linearise(gait, model=model)
        table = sensitivities(gait, model)
        eig = sorted_eigenvalues(closed_loop_matrix(lin, gains.Kp, gains.KI))
        reduced.update(lin=lin, table=table, gains=recommend_gains(lin), eig=eig)

    parameters = floquet = fd = comparison = None
    with workers_for(workers) as pool:
        if parameter_sensitivity:
            from .parameter_sensitivity import parameter_sensitivities

            parameters = parameter_sensitivities(gait, workers=pool)
            floquet = parameters.floquet if jacobian == "exact" else None
        if full_order and floquet is None:
            if jacobian == "exact":
                floquet = floquet_multipliers(gait, settings.stabiliser)
            else:
                J = full_order_jacobian(gait, settings, workers=pool, meanwhile=reduced_order)
                floquet = multipliers_of(
                    gait.name, "fd", J, float(zd.delta_zero_sq), accuracy=settings.accuracy
                )
        if not reduced:
            reduced_order()
        if verify:
            fd = verify_linearisation(gait, settings, workers=pool)
        if delta_alpha:
            from .delta_alpha import compare

            comparison = compare(gait, experiment=experiment, workers=pool)
    lin, table = reduced["lin"], reduced["table"]
    check = None
    if fd is not None:
        check = {
            **{
                k: {
                    "autodiff": getattr(lin, k),
                    "simulation": fd[k],
                    "relative_error": abs(getattr(lin, k) - fd[k]) / max(abs(fd[k]), 1e-300),
                }
                for k in ("a11", "b1", "a21", "b2")
            },
            "sensitivity_max_relative_error": max(
                max(abs(s.drho - f["drho"]) / abs(f["drho"]), abs(s.dvbar - f["dvbar"]) / abs(f["dvbar"]))
                for s, f in zip(table, fd["sensitivity"])
            ),
        }
    return Analysis(
        gait=gait.name,
        linearisation=lin,
        sensitivity=tuple(table),
        gains=gains,
        eigenvalues=tuple(complex(v) for v in reduced["eig"]),
        recommended_gains=reduced["gains"],
        floquet=floquet,
        parameter_sensitivities=parameters,
        finite_difference_check=check,
        delta_alpha_comparison=comparison,
        provenance=provenance(),
    )


__all__ = [
    "Analysis",
    "analyze",
    "FiniteTime",
    "FloquetMultipliers",
    "FullModelSettings",
    "JACOBIANS",
    "Sensitivity",
    "StepMapLinearisation",
    "ReachableRates",
    "check_gains",
    "closed_loop_matrix",
    "describe_gains",
    "full_order_jacobian",
    "gain_grid",
    "linearise",
    "reachable_rates",
    "recommend_gains",
    "sensitivities",
    "sorted_eigenvalues",
    "spectral_radius",
    "verify_linearisation",
]
