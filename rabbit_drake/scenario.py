"""A run as data: `Scenario` describes everything that decides a run's numbers, and `run_scenario`
is the one code path from that description to a result (the CLI, the experiments, reproduce and
the sweeps all go through it).

A Scenario is flat (one value per field), so that it serialises to JSON and to one row of a
sweep's table, and so that a sweep can vary any field by name.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

from .closed_loop import HipForce, HipPush, PiSettings, WalkResult, build_closed_loop, walk
from .controller import PD, FiniteTime, SampledData
from .files import read_json, write_text
from .simulation import INTEGRATORS
from .supervisor import PiGains, SetpointSchedule
from .virtual_constraints import Gait

SCENARIO_FORMAT = "rabbit-drake-scenario"
SCENARIO_VERSION = 1
STABILISERS = ("pd", "finite-time")
GROUNDS = ("rigid", "compliant")
STEADY_WINDOW = 5  # steps averaged for the steady rate
MAX_STEPS = 100_000


class ScenarioError(ValueError):
    """A bad Scenario field: ``fields`` names it (or the fields that conflict), ``why`` says what is
    wrong and what is valid. The message is "scenario FIELD: WHY"."""

    def __init__(self, fields: str, why: str):
        super().__init__(f"scenario {fields}: {why}")
        self.fields = tuple(fields.split("/"))
        self.why = why


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run of RABBIT (units: m/s, N, N s, N m, s, rad).

    - ``gait``: a shipped gait name or a gait JSON file; ``steps`` to walk.
    - Event-based PI (eqs. 18, 21, 26): ``kp``, ``ki`` (both or neither), ``k3`` (Remark 5);
      ``setpoint``: "0.5" or a schedule "6:0.40,21:0.30,36:0" (None: the gait's own rate);
      ``pi_from_step``: the first step the supervisor acts on.
    - A constant hip force (``force_x``, ``force_z``) from ``force_from_step``.
    - A horizontal hip push of ``push_impulse`` N s at phase ``push_phase`` (0-1) of step
      ``push_step``, delivered over ``push_duration`` s (a short force pulse).
    - ``mismatch_torso``, ``mismatch_femur``, ``mismatch_tibia``: factors on the simulated
      robot's link masses and inertias (the controller keeps the design model).
    - ``ground``: "rigid" or "compliant"; ``stabiliser``: "pd" or "finite-time";
      ``torque_limit`` per joint (None: unlimited).
    - A digital controller with ``control_period`` (None: continuous), ``control_delay`` samples,
      ``encoder_resolution`` and Gaussian ``sensor_noise`` (rad), seeded by ``seed``.
    - ``start_zeta``: start just after an impact on Delta(S cap Z) with zeta- = start_zeta zeta*.
    - ``accuracy``, ``integrator``: None uses the plant's measured defaults.
    """

    gait: str = "wgk2003-0.50"
    steps: int = 10
    kp: float | None = None
    ki: float | None = None
    k3: float = 0.0
    setpoint: str | None = None
    pi_from_step: int = 1
    force_x: float = 0.0
    force_z: float = 0.0
    force_from_step: int = 1
    push_impulse: float = 0.0
    push_phase: float = 0.5
    push_step: int = 2
    push_duration: float = 0.05
    mismatch_torso: float = 1.0
    mismatch_femur: float = 1.0
    mismatch_tibia: float = 1.0
    ground: str = "rigid"
    stabiliser: str = "pd"
    torque_limit: float | None = None
    control_period: float | None = None
    control_delay: int = 0
    encoder_resolution: float | None = None
    sensor_noise: float | None = None
    seed: int = 0
    start_zeta: float = 1.0
    accuracy: float | None = None
    integrator: str | None = None

    def __post_init__(self):
        def fail(name, why):
            raise ScenarioError(name, why)

        def number(name, *, optional=False, positive=False, low=None, high=None, integer=False):
            v = getattr(self, name)
            if v is None:
                if optional:
                    return
                fail(name, "must be given")
            kinds = (int,) if integer else (int, float)
            if isinstance(v, bool) or not isinstance(v, kinds) or not math.isfinite(v):
                fail(name, f"must be a finite {'integer' if integer else 'number'}, got {v!r}")
            if positive and v <= 0:
                fail(name, f"must be positive, got {v!r}")
            if low is not None and v < low:
                fail(name, f"must be >= {low}, got {v!r}")
            if high is not None and v > high:
                fail(name, f"must be <= {high}, got {v!r}")
            if not integer:
                object.__setattr__(self, name, float(v))

        if not isinstance(self.gait, str) or not self.gait:
            fail("gait", f"must be a shipped gait name or a gait file, got {self.gait!r}")
        number("steps", integer=True, low=1, high=MAX_STEPS)
        number("kp", optional=True)
        number("ki", optional=True)
        number("k3")
        if (self.kp is None) != (self.ki is None):
            fail("kp/ki", "give both PI gains or neither")
        if self.kp is None and (self.k3 or self.setpoint is not None):
            fail("k3/setpoint", "need the PI gains kp and ki")
        if self.setpoint is not None:
            if not isinstance(self.setpoint, str):
                object.__setattr__(self, "setpoint", _schedule_text(self.setpoint))
            SetpointSchedule.parse(self.setpoint)  # raises with the reason
        for name in ("pi_from_step", "force_from_step", "push_step"):
            number(name, integer=True, low=1)
        for name in ("force_x", "force_z", "push_impulse"):
            number(name)
        number("push_phase")
        if not 0 < self.push_phase < 1:
            fail(
                "push_phase",
                f"must be strictly between 0 and 1 (a phase inside the step), got {self.push_phase!r}",
            )
        for name in ("mismatch_torso", "mismatch_femur", "mismatch_tibia"):
            number(name, positive=True)
        if self.ground not in GROUNDS:
            fail("ground", f"must be one of {', '.join(GROUNDS)}, got {self.ground!r}")
        if self.stabiliser not in STABILISERS:
            fail("stabiliser", f"must be one of {', '.join(STABILISERS)}, got {self.stabiliser!r}")
        number("torque_limit", optional=True, positive=True)
        number("control_period", optional=True, positive=True, high=0.1)
        number("control_delay", integer=True, low=0, high=100)
        number("encoder_resolution", optional=True, positive=True)
        number("sensor_noise", optional=True, positive=True)
        number("seed", integer=True, low=0)
        if self.control_period is None and (
            self.control_delay or self.encoder_resolution is not None or self.sensor_noise is not None
        ):
            fail(
                "control_delay/encoder_resolution/sensor_noise",
                "need a control_period (a digital controller)",
            )
        number("start_zeta", positive=True)
        number("accuracy", optional=True, positive=True, high=0.1)
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            fail("integrator", f"must be one of {', '.join(INTEGRATORS)} or None, got {self.integrator!r}")
        number("push_duration", positive=True, high=1.0)

    # ------------------------------------------------------------------ data
    @property
    def has_pi(self) -> bool:
        return self.kp is not None

    def replace(self, **changes) -> Scenario:
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown scenario fields {sorted(unknown)}; valid: {field_names()}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> dict:
        return {"format": SCENARIO_FORMAT, "version": SCENARIO_VERSION, **self.to_dict()}

    @classmethod
    def from_json(cls, data, source: str = "scenario") -> Scenario:
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a scenario must be a JSON object")
        if data.get("format") != SCENARIO_FORMAT:
            raise ValueError(f"{source}: not a rabbit-drake scenario (format {data.get('format')!r})")
        if data.get("version") != SCENARIO_VERSION:
            raise ValueError(
                f"{source}: unsupported scenario version {data.get('version')!r}; this package reads "
                f"{SCENARIO_VERSION}"
            )
        body = {k: v for k, v in data.items() if k not in ("format", "version")}
        unknown = set(body) - set(field_names())
        if unknown:
            raise ValueError(f"{source}: unknown scenario fields {sorted(unknown)}; valid: {field_names()}")
        try:
            return cls(**body)
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from None

    def save(self, path) -> Path:
        return write_text(path, json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def load(cls, path) -> Scenario:
        return cls.from_json(read_json(path, "scenario"), str(path))

    def key(self) -> str:
        """A stable identifier of the run (the hash of its fields), to skip runs already done."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def field_names() -> list[str]:
    return [f.name for f in fields(Scenario)]


def _schedule_text(value) -> str:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(float(value))
    if isinstance(value, SetpointSchedule):
        return ",".join(f"{step}:{v!r}" for step, v in value.changes)
    raise ValueError(
        f"scenario setpoint: give a number or a schedule text such as 6:0.40,21:0.30, got {value!r}"
    )


@functools.lru_cache(maxsize=64)
def _gait(name: str) -> Gait:
    from .gaits import load_gait

    return load_gait(name)


@functools.lru_cache(maxsize=64)
def _zero_dynamics(name: str):
    """The gait's zero dynamics, once per process (a sweep builds one diagram per run)."""
    from .zero_dynamics import ZeroDynamics

    return ZeroDynamics.of(_gait(name))


@dataclass(frozen=True)
class RunResult:
    """What a Scenario gave: the walk, and the figures a sweep keeps of it."""

    scenario: Scenario
    walk: WalkResult
    setpoint: SetpointSchedule | None
    loop: object = dataclasses.field(default=None, repr=False, compare=False)  # the ClosedLoop it ran

    @property
    def status(self) -> str:
        return self.walk.status

    @property
    def steps_walked(self) -> int:
        return len(self.walk.steps)

    def steady_rate(self, last: int = STEADY_WINDOW) -> float:
        return self.walk.steady_rate(last)

    def summary(self) -> dict:
        steps = self.walk.steps

        def extreme(values, f):
            values = [v for v in values if math.isfinite(v)]
            return f(values) if values else None

        last = self.walk.rates()[-STEADY_WINDOW:]
        return {
            "status": self.walk.status,
            "reason": self.walk.reason,
            "steps_walked": self.steps_walked,
            "steady_rate": self.steady_rate(),
            "final_rate": steps[-1].rate if steps else None,
            # The spread of the last steps' rates (all of them when fewer were walked).
            "last_rate_min": float(last.min()) if last.size else None,
            "last_rate_max": float(last.max()) if last.size else None,
            "peak_torque": extreme([s.peak_torque for s in steps], max),
            "min_normal_force": extreme([s.min_normal_force for s in steps], min),
            "max_friction_ratio": extreme([s.max_friction_ratio for s in steps], max),
            "saturated_time": float(sum(s.saturated_time for s in steps)),
            "duration": self.walk.duration,
            # What integrated the run (`accuracy` None in the scenario: the default for its stabiliser).
            "integrator_used": self.walk.stats.get("integrator"),
            "accuracy_used": self.walk.stats.get("accuracy"),
        }


def build(scenario: Scenario, trajectory: bool = False, meshcat=None):
    """(ClosedLoop, initial state, set-point schedule) of a scenario; `meshcat` draws it live."""

    gait = _gait(scenario.gait)
    zd = _zero_dynamics(scenario.gait).require_fixed_point(gait.name, "nothing to start from")
    zeta_minus = scenario.start_zeta * float(zd.zeta_star)
    low, _ = zd.domain_of_attraction()
    if math.isfinite(low) and zeta_minus <= low:
        raise ValueError(
            f"scenario start_zeta {scenario.start_zeta:g} is outside the domain of attraction on S cap Z "
            f"(needs > {low / float(zd.zeta_star):.3f})"
        )
    pi = None
    schedule = None
    if scenario.has_pi:
        schedule = (
            SetpointSchedule.parse(scenario.setpoint)
            if scenario.setpoint is not None
            else SetpointSchedule.constant(float(zd.rate(zd.zeta_star)))
        )
        pi = PiSettings(PiGains(scenario.kp, scenario.ki, scenario.k3), schedule, scenario.pi_from_step)
    force = None
    if scenario.force_x or scenario.force_z:
        force = HipForce((scenario.force_x, scenario.force_z), scenario.force_from_step)
    mismatch = (scenario.mismatch_torso, scenario.mismatch_femur, scenario.mismatch_tibia)
    plant_params = None
    if mismatch != (1.0, 1.0, 1.0):
        plant_params = gait.params.scaled(*mismatch)
    sampled = None
    if scenario.control_period is not None:
        sampled = SampledData(
            scenario.control_period,
            scenario.control_delay,
            scenario.encoder_resolution,
            scenario.sensor_noise,
            scenario.seed,
        )
    push = None
    if scenario.push_impulse:
        push = HipPush(
            (scenario.push_impulse, 0.0), scenario.push_phase, scenario.push_step, scenario.push_duration
        )
    loop = build_closed_loop(
        gait,
        plant_params=plant_params,
        ground=scenario.ground,
        pi=pi,
        hip_force=force,
        push=push,
        stabiliser=PD() if scenario.stabiliser == "pd" else FiniteTime(),
        torque_limit=scenario.torque_limit,
        sampled=sampled,
        trajectory=trajectory,
        meshcat=meshcat,
    )
    return loop, zd.post_impact_state(zeta_minus), schedule


def run_scenario(scenario: Scenario, *, trajectory: bool = False, progress=None, meshcat=None) -> RunResult:
    """Build the closed loop a Scenario describes and walk it: the one path from description to result.

    `meshcat` (a pydrake.geometry.Meshcat) draws the robot there while it walks.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    loop, x0, schedule = build(scenario, trajectory=trajectory, meshcat=meshcat)
    result = walk(
        loop,
        scenario.steps,
        initial_state=x0,
        accuracy=scenario.accuracy,
        integrator=scenario.integrator,
        progress=progress,
    )
    return RunResult(scenario, result, schedule, loop)


__all__ = ["RunResult", "Scenario", "ScenarioError", "build", "field_names", "run_scenario"]
