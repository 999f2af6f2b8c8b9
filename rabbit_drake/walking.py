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
    """How a run ended. Termination reasons start with the status value and a colon."""

    WALKING = "walking"  # the requested number of steps or time was reached
    FELL = "fell"
    STOPPED = "stopped"
    INVALID_IMPACT = "invalid_impact"
    FOOT_LIFTED = "foot_lifted"  # the stance foot's normal force would have to pull
    FOOT_SLIPPED = "foot_slipped"  # the stance force left the friction cone
    TIMEOUT = "timeout"
    NUMERICAL_FAILURE = "numerical_failure"  # the integrator or the model failed: not a result

    @classmethod
    def from_reason(cls, reason: str) -> WalkStatus:
        head = reason.split(":", 1)[0].strip()
        try:
            return cls(head)
        except ValueError:
            return cls.NUMERICAL_FAILURE


def terminate(system, context, status: WalkStatus, text: str) -> EventStatus:
    """End the simulation with a reason that starts with `status` and gives the time."""
    return EventStatus.ReachedTermination(system, f"{status.value}: {text} at t = {context.get_time():.4f} s")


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

    Inputs ``u`` and ``hip_force``; outputs ``state``, ``guard``, ``step_record``,
    ``stance_force``, ``floating_positions`` and ``time_to_impact``.
    """

    def get_u_input_port(self):
        return self.GetInputPort("u")

    def get_hip_force_input_port(self):
        return self.GetInputPort("hip_force")

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def get_guard_output_port(self):
        return self.GetOutputPort("guard")

    def get_step_record_output_port(self):
        return self.GetOutputPort("step_record")

    def get_stance_force_output_port(self):
        return self.GetOutputPort("stance_force")

    def get_floating_positions_output_port(self):
        return self.GetOutputPort("floating_positions")

    def get_time_to_impact_output_port(self):
        return self.GetOutputPort("time_to_impact")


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
    ENDINGS = (
        (WalkStatus.FELL, "hip below min_hip_height"),
        (WalkStatus.FELL, "torso tilted beyond max_torso_tilt"),
        (WalkStatus.TIMEOUT, "no heel strike within max_step_time"),
    )

    def margins(self, params: RabbitParams, hip_height: float, torso_angle: float, time_in_step: float):
        """Relative margins of hip height, torso tilt and the time left for the step (`ENDINGS` order)."""
        floor = self.hip_height_floor(params)
        return (
            (hip_height - floor) / floor,
            (self.max_torso_tilt - abs(torso_angle)) / self.max_torso_tilt,
            (self.max_step_time - time_in_step) / self.max_step_time,
        )

    def ending(self, margins) -> tuple[WalkStatus, str]:
        """The status and reason of the smallest margin."""
        return self.ENDINGS[int(np.argmin(margins))]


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
