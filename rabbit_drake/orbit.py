"""The periodic orbit on Z, converged: its step time, rate and extrema to a stated accuracy.

`ZeroDynamics` evaluates the motion on Z at its Chebyshev nodes, which is what the optimiser and
the AutoDiffXd linearisation differentiate. The figures of merit of an orbit need more:

- the peak torque, the smallest normal force, the largest friction ratio and the smallest
  swing-foot clearance lie between the nodes (64 nodes put wgk2003-0.50's peak torque 7e-3 N m
  low, 4e-4 relative);
- near the existence boundary (zeta+ just above max V_zero) 1/theta' peaks sharply where V_zero
  is largest, and a node rule's step time is far off (wgk2003-0.50 at w = -0.322 along its
  delta_alpha: a rate of 0.1561 m/s at 32 nodes, 0.12240 converged).

Every quantity of the motion on Z here is smooth in the phase s: it depends on
theta'^2 = 2 kappa1^2 (zeta+ - V_zero), never on theta' alone. So its Chebyshev interpolant through
the node values converges spectrally; an extremum is located on the interpolant (the roots of its
derivative, by bounded Brent steps), then evaluated on the model at that s (`ZeroDynamics.motion`),
and the two values' difference is the extremum's stated `error`. The step time integrates
1/theta' by adaptive quadrature over the interpolants of kappa1 and V_zero
(`ZeroDynamics.converged_step_time`). `converged_zero_dynamics` takes the fewest nodes (32, 64, ...)
at which both are accurate to `INTERPOLATION_TOLERANCE`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numpy.polynomial import chebyshev

from .model import NU, RabbitModel
from .virtual_constraints import Gait
from .zero_dynamics import ZeroDynamics, chebyshev_coefficients

START_NODES = 64  # 32 nodes leave the interpolants' tails at about 1e-9 on the shipped gaits
INTERPOLATION_TOLERANCE = 1e-12  # relative size of the interpolants' Chebyshev tails (V_zero, kappa1)
EXTREMUM_TOLERANCE = 1e-9  # relative: model against interpolant at a located extremum
MAX_NODES = 1024
_GRID_PER_NODE = 16  # the interpolant is scanned on this many points per node before refinement


@dataclass(frozen=True)
class Extremum:
    """An extremum over the step: its value on the model, where (phase s in [0, 1]), which row of the
    quantity (a joint, for torques), and |model - interpolant| at s (its error estimate)."""

    value: float
    s: float
    row: int
    error: float


@dataclass(frozen=True)
class OrbitFigures:
    """Figures of merit of one step on Z from zeta+, converged (`orbit_figures`). Units: N m, N, m, s."""

    zeta_plus: float
    nodes: int
    interpolation_error: float  # of V_zero and kappa1 (relative)
    step_time: float
    rate: float  # m/s, step length over step time (eq. 11)
    peak_torque: Extremum  # max |u_i|; row: the joint (0..3: q31, q32, q41, q42)
    min_normal_force: Extremum  # F_N
    max_friction_ratio: Extremum  # |F_T| / F_N
    min_swing_height_ratio: Extremum  # p2v / (s (1 - s)), m: > 0 iff the swing foot stays above ground
    min_swing_clearance_margin: Extremum | None  # p2v - 4 c s (1 - s), m, for a clearance c
    max_gamma0_dPhi: Extremum  # < 0 iff theta increases along the step (WGK HH5)
    max_knee_angle: Extremum  # q41, q42 <= 0: no hyperextension; row 0 stance, 1 swing

    def to_dict(self) -> dict:
        out = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            out[name] = v.__dict__.copy() if isinstance(v, Extremum) else v
        return out


def converged_zero_dynamics(
    gait: Gait,
    model: RabbitModel | None = None,
    w: float = 0.0,
    delta_alpha=None,
    nodes: int = START_NODES,
) -> ZeroDynamics:
    """The zero dynamics of alpha + w delta_alpha at the fewest nodes (`nodes`, doubled up to MAX_NODES)
    whose interpolants of V_zero and kappa1 are accurate to INTERPOLATION_TOLERANCE."""
    model = model if model is not None else RabbitModel(gait.params)
    while True:
        zd = ZeroDynamics.of(gait, model, w=w, delta_alpha=delta_alpha, nodes=nodes)
        if zd.interpolation_error <= INTERPOLATION_TOLERANCE or nodes >= MAX_NODES:
            return zd
        nodes *= 2


def _locate(coefficients: np.ndarray, sign: float) -> tuple[float, int, float]:
    """(s, row, interpolant value) of the largest sign * (interpolant) over rows and s in [0, 1]."""
    n = coefficients.shape[-1]
    grid = np.linspace(0.0, 1.0, _GRID_PER_NODE * n + 1)
    values = sign * chebyshev.chebval(2 * grid - 1, coefficients.T)  # rows x grid
    best = (-np.inf, 0, 0.0)
    for row, v in enumerate(np.atleast_2d(values)):
        # Refine the two largest local maxima of the scan (a near tie between two humps).
        padded = np.concatenate([[-np.inf], v, [-np.inf]])
        peaks = np.flatnonzero((v >= padded[:-2]) & (v >= padded[2:]))
        for i in peaks[np.argsort(v[peaks])[-2:]]:
            s, found = grid[i], v[i]
            if 0 < i < len(v) - 1:
                res = scipy.optimize.minimize_scalar(
                    lambda x, row=row: -sign * chebyshev.chebval(2 * x - 1, coefficients[row]),
                    bounds=(grid[i - 1], grid[i + 1]),
                    method="bounded",
                    options={"xatol": 1e-14},
                )
                if -res.fun >= found:
                    s, found = float(res.x), float(-res.fun)
            if found > best[0]:
                best = (found, row, float(s))
    found, row, s = best
    return s, row, sign * found


def extremum(zd: ZeroDynamics, node_values, evaluate, kind: str) -> Extremum:
    """The maximum (`kind` "max") or minimum ("min") over the step and over the rows of a quantity.

    `node_values` (rows x nodes) are its values at `zd.s`; `evaluate(s)` gives its rows on the model
    at one phase s. Located on the interpolant, valued on the model (see the module docstring)."""
    if kind not in ("max", "min"):
        raise ValueError(f"kind must be 'max' or 'min', got {kind!r}")
    coefficients = np.atleast_2d(chebyshev_coefficients(np.atleast_2d(node_values)))
    s, row, interpolated = _locate(coefficients, 1.0 if kind == "max" else -1.0)
    exact = float(np.atleast_1d(evaluate(s))[row])
    return Extremum(exact, s, row, float(abs(exact - interpolated)))


def _swing_height_ratio(zd: ZeroDynamics, motion) -> np.ndarray:
    """p2v / (s (1 - s)) along a `Motion`, with its limits d p2v/ds and -d p2v/ds at the ends."""
    s, p2v = np.atleast_1d(motion.s), np.asarray(motion.swing_foot[1], dtype=float)
    out = np.empty(len(s))
    inside = (s > 0) & (s < 1)
    out[inside] = p2v[inside] / (s[inside] * (1 - s[inside]))
    for j in np.flatnonzero(~inside):
        dPhi = np.asarray(motion.qdot[:, j] / motion.theta_dot[j], dtype=float)  # dq/dtheta
        slope = (
            zd.model.swing_foot_jacobian(np.asarray(motion.q[:, j], dtype=float))[1] @ dPhi * float(zd.dtheta)
        )
        out[j] = slope if s[j] == 0 else -slope
    return out


def orbit_figures(
    zd: ZeroDynamics,
    zeta_plus: float | None = None,
    swing_clearance: float | None = None,
) -> OrbitFigures:
    """The converged figures of merit of the step from zeta+ (default: the periodic orbit's) on Z.

    `swing_clearance` c adds the margin p2v - 4 c s (1 - s) of gait design's clearance constraint.
    A ValueError if the zero dynamics has no such step (no fixed point, or zeta+ too small)."""
    if zeta_plus is None:
        zd.require_fixed_point("(this gait)", "so no periodic orbit to describe")
        zeta_plus = float(zd.delta_zero_sq) * float(zd.zeta_star)
    zeta_plus = float(zeta_plus)
    nodes_profile = zd.along_step(zeta_plus)
    s_nodes = np.asarray(zd.s, dtype=float)

    def at(s):
        return zd.motion([s], zeta_plus)

    u = np.asarray(nodes_profile.u, dtype=float)
    F_T, F_N = np.asarray(nodes_profile.stance_force, dtype=float)
    p2v = np.asarray(nodes_profile.swing_foot[1], dtype=float)
    torque = extremum(
        zd, np.vstack([u, -u]), lambda s: np.concatenate([at(s).u[:, 0], -at(s).u[:, 0]]), "max"
    )
    torque = Extremum(torque.value, torque.s, torque.row % NU, torque.error)

    def friction(s):
        f_t, f_n = at(s).stance_force[:, 0]
        return np.array([f_t / f_n, -f_t / f_n])

    def height_ratio(s):
        return _swing_height_ratio(zd, at(s))

    ratio_nodes = _swing_height_ratio(zd, nodes_profile)
    margin = None
    if swing_clearance is not None:
        bump = 4 * swing_clearance * s_nodes * (1 - s_nodes)
        margin = extremum(
            zd, p2v - bump, lambda s: at(s).swing_foot[1] - 4 * swing_clearance * s * (1 - s), "min"
        )
    gamma0_dPhi = np.asarray(zd.gamma0_dPhi, dtype=float)
    knees = np.asarray(zd.Phi, dtype=float)[2:NU]
    step_time = zd.converged_step_time(zeta_plus)
    return OrbitFigures(
        zeta_plus=zeta_plus,
        nodes=len(s_nodes) - 1,
        interpolation_error=zd.interpolation_error,
        step_time=step_time,
        rate=float(zd.step_length) / step_time,
        peak_torque=torque,
        min_normal_force=extremum(zd, F_N, lambda s: at(s).stance_force[1], "min"),
        max_friction_ratio=extremum(zd, np.vstack([F_T / F_N, -F_T / F_N]), friction, "max"),
        min_swing_height_ratio=extremum(zd, ratio_nodes, height_ratio, "min"),
        min_swing_clearance_margin=margin,
        max_gamma0_dPhi=extremum(zd, gamma0_dPhi, lambda s: at(s).gamma0_dPhi, "max"),
        max_knee_angle=extremum(zd, knees, lambda s: at(s).q[2:NU, 0], "max"),
    )


def converged_orbit(
    gait: Gait,
    model: RabbitModel | None = None,
    w: float = 0.0,
    delta_alpha=None,
    swing_clearance: float | None = None,
) -> tuple[ZeroDynamics, OrbitFigures | None]:
    """The converged zero dynamics of alpha + w delta_alpha and its periodic orbit's figures (None
    without a fixed point): nodes are doubled until the interpolants meet INTERPOLATION_TOLERANCE and
    every extremum's model value meets its interpolant's to EXTREMUM_TOLERANCE (relative, or absolute
    below 1)."""
    model = model if model is not None else RabbitModel(gait.params)
    nodes = START_NODES
    while True:
        zd = converged_zero_dynamics(gait, model, w, delta_alpha, nodes)
        if not zd.has_fixed_point:
            return zd, None
        figures = orbit_figures(zd, swing_clearance=swing_clearance)
        extrema = [getattr(figures, f) for f in figures.__dataclass_fields__]
        worst = max(e.error / max(1.0, abs(e.value)) for e in extrema if isinstance(e, Extremum))
        nodes = len(zd.s) - 1
        if worst <= EXTREMUM_TOLERANCE or nodes >= MAX_NODES:
            return zd, figures
        nodes *= 2


__all__ = [
    "EXTREMUM_TOLERANCE",
    "INTERPOLATION_TOLERANCE",
    "Extremum",
    "OrbitFigures",
    "converged_orbit",
    "converged_zero_dynamics",
    "extremum",
    "orbit_figures",
]
