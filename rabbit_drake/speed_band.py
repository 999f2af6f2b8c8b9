"""The band of walking rates that event-based PI can reach with one gait, from the zero dynamics.

The supervisor walks on alpha + w delta_alpha (paper section III). With delta_alpha in the interior
columns (eq. 12) S cap Z and the impact do not move with w, so each w has a fixed point
zeta*(w) = -V_zero(theta-; w) / (1 - delta_zero^2) and a rate eta*(w) (eq. 11) while the orbit
exists. The band is {eta*(w)} over the w connected to w = 0 whose periodic orbits the robot can
walk: every check that the full model's simulation makes holds on the orbit (`orbit_check`), each
figure converged (`orbit.converged_orbit`: extrema located between the quadrature nodes, the step
time by adaptive quadrature), so the edges are accurate to better than 1e-6 m/s.

What ends the band on wgk2003-0.50 with the paper's delta_alpha_3^2 = 1: above, the stance foot's
friction ratio reaching mu = 0.6 just before impact; below, the step time reaching the walker's
limit of 3 s (`WalkLimits.max_step_time`, a time-out in simulation). Slower orbits exist a little
further out, up to the w where zeta+ reaches max V_zero; there the robot only just clears the top
of its potential, the step time grows without bound and the rate tends to 0 (`SpeedBand.w_exists_low`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import NQ, RabbitModel
from .orbit import OrbitFigures, converged_orbit
from .params import RABBIT_FRICTION, RABBIT_TORQUE_LIMIT
from .virtual_constraints import Gait, validate_delta_alpha
from .walking import WalkLimits
from .zero_dynamics import ZeroDynamics

REACH_TORQUE_LIMIT = RABBIT_TORQUE_LIMIT  # N m
REACH_FRICTION = RABBIT_FRICTION  # the stance foot's friction coefficient in the full model
REACH_MAX_STEP_TIME = WalkLimits().max_step_time  # s: a longer step is a time-out in simulation
KNEE_TOLERANCE = 1e-6  # rad: a knee this far past straight is hyperextended
W_STEP = 0.01  # rad of the largest delta_alpha entry: the scan's step outwards from w = 0
W_MAX = 3.0  # rad of the largest delta_alpha entry: the scan's end
# rad: a |w| that PI gains may command (`scenario.field_bound`); beyond it a Bezier coefficient of a
# unit delta_alpha moves by more than 1.5 rad, and the band of the shipped gaits ends well inside.
REACH_W_MAX = 1.5
BISECTIONS = 30  # the edges to W_STEP / 2^30 = 1e-11 in w (the rate to 2e-9 m/s where the step time diverges)


def orbit_check(zd: ZeroDynamics, figures: OrbitFigures | None) -> str:
    """Why the periodic orbit of `zd` (with its converged `figures`) is not one the robot can walk,
    or "" if it is: the full model's checks, applied to the orbit."""
    if figures is None:
        return "no periodic orbit (zeta+ would not clear max V_zero)"
    f = figures
    I_T, I_N = zd.impact_unit[NQ + 2 :]
    liftoff = zd.impact_unit[NQ + 1]
    at = lambda e: f"at s = {e.s:.3f}"  # noqa: E731
    checks = (
        (
            f.max_gamma0_dPhi.value >= 0,
            f"theta stops increasing {at(f.max_gamma0_dPhi)} (singular zero dynamics)",
        ),
        (f.max_knee_angle.value > KNEE_TOLERANCE, f"a knee hyperextends {at(f.max_knee_angle)}"),
        (
            f.peak_torque.value > REACH_TORQUE_LIMIT,
            f"torque above {REACH_TORQUE_LIMIT:g} N m (joint {f.peak_torque.row + 1}, {at(f.peak_torque)})",
        ),
        (f.min_normal_force.value <= 0, f"normal force <= 0 {at(f.min_normal_force)}"),
        (
            f.max_friction_ratio.value > REACH_FRICTION,
            f"friction ratio above {REACH_FRICTION:g} {at(f.max_friction_ratio)}",
        ),
        (f.min_swing_height_ratio.value <= 0, f"swing foot below the ground {at(f.min_swing_height_ratio)}"),
        (
            not (I_N > 0 and abs(I_T) <= REACH_FRICTION * I_N and liftoff > 0),
            "invalid impact (impulse outside the friction cone, pulling, or no lift-off)",
        ),
        (
            f.step_time > REACH_MAX_STEP_TIME,
            f"step time above {REACH_MAX_STEP_TIME:g} s (a time-out of the walker, WalkLimits.max_step_time)",
        ),
    )
    return next((why for bad, why in checks if bad), "")


def admissible_orbit(gait: Gait, w: float, delta_alpha, model: RabbitModel) -> tuple[float | None, str]:
    """(eta*, "") if alpha + w delta_alpha has a periodic orbit that the robot can walk, else (None, why).

    The orbit must exist (a fixed point of the restricted Poincare map, eq. 14), theta must increase
    along the step (the zero dynamics stay regular), the knees must not hyperextend, its motion on Z
    must need torques within REACH_TORQUE_LIMIT, a positive normal force inside the friction cone
    REACH_FRICTION, keep the swing foot above ground, end in a valid impact (which does not move with
    w, eq. 13, but is checked all the same) and take no longer than REACH_MAX_STEP_TIME. Every figure
    is converged (`orbit.converged_orbit`).
    """
    zd, figures = converged_orbit(gait, model, w, delta_alpha)
    why = orbit_check(zd, figures)
    return (None, why) if why else (figures.rate, "")


@dataclass(frozen=True)
class SpeedBand:
    """The rates of the periodic orbits of alpha + w delta_alpha over the w, from w = 0 out, at which
    they stay gaits the robot can walk (`admissible_orbit`): the band the PI supervisor can reach.
    The limits say which check ends the band on each side; `w_exists_*` is where the orbits stop
    existing when that lies beyond the edge (None otherwise, or beyond the scan)."""

    w_low: float
    w_high: float
    rate_low: float
    rate_high: float
    limit_low: str
    limit_high: str
    samples: tuple[tuple[float, float], ...] = ()  # (w, rate) of the valid w visited, by w
    w_exists_low: float | None = None
    w_exists_high: float | None = None

    @property
    def width(self) -> float:
        return self.rate_high - self.rate_low

    def to_dict(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "samples"}
        return {**out, "width": self.width, "samples": [list(p) for p in self.samples]}


def _existence_edge(
    gait: Gait, d, model: RabbitModel, w_from: float, step: float, w_max: float
) -> float | None:
    """The w beyond `w_from` (outwards by `step`) where the periodic orbit stops existing, to 1e-8."""
    exists = lambda w: ZeroDynamics.of(gait, model, w=w, delta_alpha=d).has_fixed_point  # noqa: E731
    good = w_from
    while exists(good + step):
        good += step
        if abs(good) > w_max:
            return None
    bad = good + step
    for _ in range(BISECTIONS):
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if exists(mid) else (good, mid)
    return float(good)


def speed_band(
    gait: Gait,
    delta_alpha=None,
    model: RabbitModel | None = None,
    w_step: float = W_STEP,
    w_max: float = W_MAX,
) -> SpeedBand:
    """The predicted speed band of `delta_alpha` (default: the gait's), from the zero dynamics alone.

    w steps by `w_step / max|delta_alpha|` from 0 each way until the orbit is no longer admissible
    (or |w| max|delta_alpha| reaches w_max); each edge is then refined by BISECTIONS bisections.
    The band is the stretch connected to w = 0, which the supervisor can move through step by step.
    A ValueError if the gait itself (w = 0) is not admissible.
    """
    model = model if model is not None else RabbitModel(gait.params)
    d = validate_delta_alpha(gait.delta_alpha if delta_alpha is None else delta_alpha, gait.order)
    rate0, why = admissible_orbit(gait, 0.0, d, model)
    if rate0 is None:
        raise ValueError(f"gait {gait.name!r} is not a gait the robot can walk itself: {why}")
    h = w_step / np.abs(d).max()
    samples = {0.0: rate0}
    edges = []
    for sign in (-1.0, 1.0):
        good, bad, reason = 0.0, None, f"|w| max|delta_alpha| reached {w_max:g} rad"
        for j in range(1, int(round(w_max / w_step)) + 1):
            rate, why = admissible_orbit(gait, sign * j * h, d, model)
            if rate is None:
                bad, reason = sign * j * h, why
                break
            good = sign * j * h
            samples[good] = rate
        exists_beyond = None
        if bad is not None:
            for _ in range(BISECTIONS):
                mid = 0.5 * (good + bad)
                rate, why = admissible_orbit(gait, mid, d, model)
                if rate is None:
                    bad, reason = mid, why
                else:
                    good = mid
                    samples[good] = rate
            if not reason.startswith("no periodic orbit"):
                exists_beyond = _existence_edge(gait, d, model, bad, sign * h, w_max / np.abs(d).max())
        edges.append((float(good), reason, exists_beyond))
    (w_lo, why_lo, exists_lo), (w_hi, why_hi, exists_hi) = edges
    rates = list(samples.values())
    return SpeedBand(
        w_low=w_lo,
        w_high=w_hi,
        rate_low=float(min(rates)),
        rate_high=float(max(rates)),
        limit_low=why_lo,
        limit_high=why_hi,
        samples=tuple((float(w), float(samples[w])) for w in sorted(samples)),
        w_exists_low=exists_lo,
        w_exists_high=exists_hi,
    )


@dataclass(frozen=True)
class ReachableRates:
    """The span of fixed-point rates eta*(w) of alpha + w delta_alpha, and the w that give its ends."""

    low: float
    high: float
    w_low: float
    w_high: float


def reachable_rates(gait: Gait, delta_alpha=None, model: RabbitModel | None = None) -> ReachableRates | None:
    """The rates of the periodic orbits the PI supervisor can move the gait to: `speed_band`'s ends,
    or None if the gait itself is not one the robot can walk."""
    try:
        band = speed_band(gait, delta_alpha, model)
    except ValueError:
        return None
    low = min(band.samples, key=lambda p: p[1])
    high = max(band.samples, key=lambda p: p[1])
    return ReachableRates(low[1], high[1], low[0], high[0])


__all__ = [
    "REACH_FRICTION",
    "REACH_MAX_STEP_TIME",
    "REACH_TORQUE_LIMIT",
    "REACH_W_MAX",
    "ReachableRates",
    "SpeedBand",
    "admissible_orbit",
    "orbit_check",
    "reachable_rates",
    "speed_band",
]
