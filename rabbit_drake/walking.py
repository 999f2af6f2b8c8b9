"""What every simulated walker shares: how a run ends, the step record, the ports, the fall limits.

`RabbitPlant` (rigid impacts) and `CompliantRabbit` (compliant ground) both use these, so a
run on either ground ends with the same statuses, keeps the same step record and offers the
closed loop the same ports.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, ValueProducer

from .lifetimes import weak
from .model import NQ
from .params import RabbitParams


class WalkStatus(enum.StrEnum):
    """How a run ended (the `status` of an `Ending`)."""

    WALKING = "walking"  # the requested number of steps or time was reached
    FELL = "fell"
    STOPPED = "stopped"
    INVALID_IMPACT = "invalid_impact"
    FOOT_LIFTED = "foot_lifted"  # the stance foot's normal force would have to pull
    FOOT_SLIPPED = "foot_slipped"  # the stance force left the friction cone
    TIMEOUT = "timeout"
    NUMERICAL_FAILURE = "numerical_failure"  # Drake's integrator failed: not a result


@dataclass(frozen=True)
class Ending:
    """How and where a run ended, as a record made where it happened (never parsed from text).

    ``step`` is the step in progress (1 for the first), ``time`` in s, ``quantity`` what crossed its
    limit ("" when nothing did) with its ``value`` and ``limit`` (NaN where they do not apply),
    ``system`` the name of the system that ended the run and ``text`` what happened in words.
    """

    status: WalkStatus
    step: int
    time: float
    quantity: str = ""
    value: float = math.nan
    limit: float = math.nan
    system: str = ""
    text: str = ""

    @property
    def reason(self) -> str:
        """'status: text at t = T s': the one line a person reads."""
        return f"{self.status.value}: {self.text} at t = {self.time:.4f} s"

    def to_dict(self) -> dict:
        def number(x: float) -> float | None:
            return None if math.isnan(x) else float(x)

        return {
            "status": self.status.value,
            "step": self.step,
            "time": self.time,
            "quantity": self.quantity,
            "value": number(self.value),
            "limit": number(self.limit),
            "system": self.system,
            "text": self.text,
        }


@dataclass(frozen=True)
class EndingKind:
    """One way a walker ends a run: its status, the quantity that crossed its limit, and the sentence
    that says so (`str.format` over step, value, limit and the detail numbers d0, d1, d2)."""

    status: WalkStatus
    quantity: str
    template: str


class Endings:
    """A walker's endings, as a discrete state group of `SIZE` numbers: the kind (its index in `kinds`
    plus one; 0 while the run goes on), the step, the time, the quantity's value and limit, and three
    detail numbers. Written by the event that ends the run (`end`), read back as an `Ending` (`read`,
    `decode`), exported as the system's ``ending`` output port."""

    SIZE = 8

    def __init__(self, system, kinds):
        self.system, self.kinds = system, tuple(kinds)
        index = system.DeclareDiscreteState(self.SIZE)
        self.group = int(index)
        self.port = system.DeclareStateOutputPort("ending", index)

    def end(
        self, target, context, kind: int, step: int, value=math.nan, limit=math.nan, *detail
    ) -> EventStatus:
        """Record the ending `kind` (an index of `kinds`) in `target` (the State of an unrestricted
        update or the DiscreteValues of a discrete one) and end the simulation."""
        numbers = [kind + 1, step, context.get_time(), value, limit, *detail]
        numbers += [math.nan] * (self.SIZE - len(numbers))
        discrete = (
            target.get_mutable_discrete_state() if hasattr(target, "get_mutable_discrete_state") else target
        )
        discrete.get_mutable_vector(self.group).SetFromVector(numbers)
        return EventStatus.ReachedTermination(self.system, self.decode(numbers).reason)

    def decode(self, numbers) -> Ending | None:
        code, step, time, value, limit, *detail = (float(x) for x in numbers)
        if code == 0:
            return None
        kind = self.kinds[int(code) - 1]
        d0, d1, d2 = detail
        text = kind.template.format(step=int(step), value=value, limit=limit, d0=d0, d1=d1, d2=d2)
        return Ending(kind.status, int(step), time, kind.quantity, value, limit, self.system.get_name(), text)

    def read(self, context) -> Ending | None:
        """The ending recorded in the system's `context` (None while the run goes on)."""
        return self.decode(context.get_discrete_state(self.group).get_value())


class StepRecord:
    """Layout of a walker's step record (discrete state, exported as the ``step_record`` port)."""

    FOOT_X, FOOT_Z, STEP_COUNT, T_IMPACT, STEP_LENGTH, STEP_TIME, IMPULSE_T, IMPULSE_N, GUARD = range(9)
    PRE_IMPACT_STATE = slice(9, 9 + 2 * NQ)  # (q-, q'-) of the last impact
    SIZE = 9 + 2 * NQ
    NAMES = (
        (
            "foot_x",
            "foot_z",
            "step_count",
            "t_impact",
            "step_length",
            "step_time",
            "impulse_t",
            "impulse_n",
            "guard_at_impact",
        )
        + tuple(f"pre_impact_{n}" for n in ("q31", "q32", "q41", "q42", "q1"))
        + tuple(f"pre_impact_d{n}" for n in ("q31", "q32", "q41", "q42", "q1"))
    )

    @classmethod
    def initial(cls, foot=(0.0, 0.0), step_count: int = 0, t_impact: float = 0.0) -> np.ndarray:
        """The record of a run that starts at `t_impact` with the stance foot at `foot`."""
        record = np.zeros(cls.SIZE)
        record[[cls.FOOT_X, cls.FOOT_Z]] = foot
        record[cls.STEP_COUNT] = step_count
        record[cls.T_IMPACT] = t_impact
        return record


class WalkerPorts:
    """The ports every simulated robot offers the closed loop, by name (RabbitPlant, CompliantRabbit).

    Inputs ``u`` and ``hip_force``; outputs ``state``, ``guard``, ``swing_foot``, ``step_record``,
    ``stance_force``, ``floating_positions``, ``time_to_impact`` and ``ending`` (`Endings`: decode
    it with the walker's ``endings.decode``).
    """

    def get_u_input_port(self):
        return self.GetInputPort("u")

    def get_hip_force_input_port(self):
        return self.GetInputPort("hip_force")

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def get_guard_output_port(self):
        return self.GetOutputPort("guard")

    def get_swing_foot_output_port(self):
        return self.GetOutputPort("swing_foot")

    def get_step_record_output_port(self):
        return self.GetOutputPort("step_record")

    def get_stance_force_output_port(self):
        return self.GetOutputPort("stance_force")

    def get_floating_positions_output_port(self):
        return self.GetOutputPort("floating_positions")

    def get_time_to_impact_output_port(self):
        return self.GetOutputPort("time_to_impact")

    def get_ending_output_port(self):
        return self.GetOutputPort("ending")


@dataclass(frozen=True)
class WalkLimits:
    """Thresholds of heel strike and of falling, shared by every walker.

    - ``min_step_length`` (m): heel strike counts only once the swing foot is this far ahead;
    - ``min_hip_height`` (m): below it the robot fell (None: half the leg length);
    - ``max_torso_tilt`` (rad): beyond it the robot fell;
    - ``max_step_time`` (s): a step that takes longer is a time-out.
    """

    min_step_length: float = 0.05
    min_hip_height: float | None = None
    max_torso_tilt: float = 1.2
    max_step_time: float = 3.0

    def __post_init__(self):
        for name in ("min_step_length", "min_hip_height", "max_torso_tilt", "max_step_time"):
            value = getattr(self, name)
            if value is None and name == "min_hip_height":
                continue
            positive(name, value)

    def hip_height_floor(self, params: RabbitParams) -> float:
        return 0.5 * params.leg_length if self.min_hip_height is None else float(self.min_hip_height)

    # Ways a run ends through the fall witness, each with a relative margin that is positive while walking.
    FALLS = (
        EndingKind(
            WalkStatus.FELL,
            "hip height",
            "hip below min_hip_height ({value:.4g} m < {limit:.4g} m) in step {step}",
        ),
        EndingKind(
            WalkStatus.FELL,
            "torso tilt",
            "torso tilted beyond max_torso_tilt ({value:.4g} rad, limit {limit:g}) in step {step}",
        ),
        EndingKind(
            WalkStatus.TIMEOUT,
            "time in step",
            "no heel strike within max_step_time ({limit:g} s) in step {step}",
        ),
    )

    def fall_values(self, params: RabbitParams, hip_height: float, torso_angle: float, time_in_step: float):
        """((hip height, |torso angle|, time in step), their limits), in `FALLS` order."""
        values = (hip_height, abs(torso_angle), time_in_step)
        return values, (self.hip_height_floor(params), self.max_torso_tilt, self.max_step_time)

    def margins(self, params: RabbitParams, hip_height: float, torso_angle: float, time_in_step: float):
        """Relative margins of hip height, torso tilt and the time left for the step (`FALLS` order)."""
        (hip, tilt, time), (floor, max_tilt, max_time) = self.fall_values(
            params, hip_height, torso_angle, time_in_step
        )
        return ((hip - floor) / floor, (max_tilt - tilt) / max_tilt, (max_time - time) / max_time)

    @staticmethod
    def fall(margins) -> int:
        """The index in `FALLS` of the smallest margin."""
        return int(np.argmin(margins))


def time_to_zero(value: float, rate: float, acceleration: float) -> float:
    """First t > 0 with value + rate t + acceleration t^2 / 2 = 0 for value > 0, else infinity.

    The prediction of a ``time_to_impact`` port from a guard's value and first two time
    derivatives; infinity when the quadratic never reaches zero ahead or any input is not finite.
    """
    if not (value > 0.0 and math.isfinite(rate) and math.isfinite(acceleration) and math.isfinite(value)):
        return math.inf
    a, b, c = 0.5 * acceleration, rate, value
    if a == 0.0:
        return -c / b if b < 0.0 else math.inf
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return math.inf
    # Roots q / a and c / q with q = -(b + sign(b) sqrt(disc)) / 2 (no cancellation; q != 0 as a c != 0).
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    roots = [r for r in (q / a, c / q) if r > 0.0]
    return min(roots) if roots else math.inf


def time_to_heel_strike(swing_foot, swing_foot_rate, min_step_length: float, acceleration) -> float:
    """The predicted time until the swing foot (p2h, p2v), moving at `swing_foot_rate`, reaches the ground:
    infinity while heel strike is not armed (p2h below `min_step_length`) or the foot is not coming down;
    far from the ground (more than 0.1 s at the current speed) the linear estimate, else `time_to_zero`
    with the foot's vertical acceleration, `acceleration()` (computed only then)."""
    p2h, p2v = swing_foot
    rate = swing_foot_rate[1]
    if p2h < min_step_length or p2v <= 0 or rate >= 0:
        return math.inf
    linear = -p2v / rate
    if linear > 0.1:
        return float(linear)
    return time_to_zero(float(p2v), float(rate), float(acceleration()))


def declare_scratch(system, name: str, make):
    """A cache entry whose value `make()` allocates with each Context; it depends on nothing, so it is
    never recomputed: the per-Context, thread-safe place for a system's scratch (a value is
    deep-copied when Drake clones it, which forks a RabbitModel)."""
    make = weak(make)  # a `make` that uses the system must not keep it alive (lifetimes.weak)
    return system.DeclareCacheEntry(
        name,
        ValueProducer(allocate=lambda: AbstractValue.Make(make()), calc=lambda context, value: None),
        prerequisites_of_calc={system.nothing_ticket()},
    )


class LimitsAsAttributes:
    """`min_step_length`, `max_step_time`, `max_torso_tilt` and `min_hip_height` of a walker's
    `limits` (a WalkLimits) and `model` (a RabbitModel), read as attributes."""

    @property
    def min_step_length(self) -> float:
        return self.limits.min_step_length

    @property
    def max_step_time(self) -> float:
        return self.limits.max_step_time

    @property
    def max_torso_tilt(self) -> float:
        return self.limits.max_torso_tilt

    @property
    def min_hip_height(self) -> float:
        return self.limits.hip_height_floor(self.model.params)


def positive(name: str, value) -> float:
    """`value` as a float, or a ValueError naming `name` unless it is a positive finite number."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def vector(name: str, value, n: int) -> np.ndarray:
    """`value` as a finite float vector of length `n`, or a ValueError naming `name`."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} real numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr
