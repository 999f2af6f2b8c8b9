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
from .lifetimes import bind_release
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
    wrong and what is valid. The message is "scenario FIELD: WHY". ``needs``: for fields that do
    nothing without others, those others (as `NEEDS` names them), else ()."""

    def __init__(self, fields: str, why: str, needs: tuple[str, ...] = ()):
        super().__init__(f"scenario {fields}: {why}")
        self.fields = tuple(fields.split("/"))
        self.why = why
        self.needs = tuple(needs)


@dataclass(frozen=True, eq=False)
class Scenario:
    """One closed-loop run of RABBIT (units: m/s, N, N s, N m, s, rad).

    - ``gait``: a shipped gait name, a gait JSON file, or a `Gait` (say one just designed, or
      `Gait.at(w)`; a gait's JSON object, as `to_json` writes it, is read as that Gait);
      ``steps`` to walk.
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

    A Scenario with a Gait serialises it inline: `to_json` and `save` write the gait's JSON object in
    the ``gait`` field (the file runs again as it is, wherever it goes), a sweep's row its JSON text
    (`to_row`); it runs on a process pool and on Dask as any other. Two Scenarios are equal when
    their JSON is (`key`).

    Every field is checked when a Scenario is made (`check_field`): the gait must exist, and each
    number must be within `field_bound`, the one place the valid values of a run are set (the
    physical ones from the gait's robot: a hip force within its weight, a set-point below its
    Froude speed sqrt(g L), ...); the CLI and the sweeps report these errors in their own words.

    :raises ScenarioError: (a ValueError) a field that is not valid, named by the error's ``fields``:
        an unknown gait, a number outside `field_bound`, fields that need others (``kp``/``ki``).
    """

    gait: str | Gait = "wgk2003-0.50"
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

        object.__setattr__(self, "gait", scenario_gait(self.gait))
        for f in fields(self):
            if f.name != "gait":
                object.__setattr__(self, f.name, check_field(f.name, getattr(self, f.name), self.gait))
        if (self.kp is None) != (self.ki is None):
            fail("kp/ki", "give both PI gains or neither")
        pi_only = [
            name for name, given in (("k3", self.k3), ("setpoint", self.setpoint is not None)) if given
        ]
        if self.kp is None and pi_only:
            verb = "needs" if len(pi_only) == 1 else "need"
            raise ScenarioError("/".join(pi_only), f"{verb} the PI gains kp and ki", needs=("kp", "ki"))
        if self.control_period is None and (
            self.control_delay or self.encoder_resolution is not None or self.sensor_noise is not None
        ):
            fail(
                "control_delay/encoder_resolution/sensor_noise",
                "need a control_period (a digital controller)",
            )

    # ------------------------------------------------------------------ data
    @property
    def has_pi(self) -> bool:
        return self.kp is not None

    def replace(self, **changes) -> Scenario:
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown scenario fields {sorted(unknown)}; valid: {field_names()}")
        return dataclasses.replace(self, **changes)

    def load_gait(self) -> Gait:
        """The Gait of the run: the shipped one, the file's, or the one given."""
        return _gait(self.gait)

    @property
    def gait_name(self) -> str:
        """The gait's name: as given for a shipped gait or a file, else the Gait's own."""
        return self.gait if isinstance(self.gait, str) else self.gait.name

    def to_dict(self) -> dict:
        """The fields as JSON-ready data (a Gait as its JSON object)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["gait"] = gait_data(self.gait)
        return out

    def to_row(self) -> dict:
        """The fields as the flat values of one row of a sweep's table (a Gait as its JSON text)."""
        out = self.to_dict()
        if not isinstance(self.gait, str):
            out["gait"] = json.dumps(out["gait"], sort_keys=True, separators=(",", ":"))
        return out

    @classmethod
    def from_row(cls, row: dict) -> Scenario:
        """The Scenario of a sweep table's row (`to_row`; the other columns are ignored)."""
        body = {name: row[name] for name in field_names() if name in row}
        gait = body.get("gait")
        if isinstance(gait, str) and gait.startswith("{"):
            try:
                body["gait"] = json.loads(gait)
            except json.JSONDecodeError as err:
                raise ScenarioError("gait", f"not a gait's JSON text ({err.msg})") from None
        return cls(**body)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return self._identity() == other._identity()

    def __hash__(self) -> int:
        return hash(self._identity())

    def _identity(self) -> tuple:
        return tuple(
            getattr(self, f.name) if f.name != "gait" or isinstance(self.gait, str) else self.gait.key()
            for f in fields(self)
        )

    def to_json(self) -> dict:
        return {"format": SCENARIO_FORMAT, "version": SCENARIO_VERSION, **self.to_dict()}

    @classmethod
    def from_json(cls, data, source: str = "scenario", needs: bool = True) -> Scenario:
        """The Scenario of a JSON object (a scenario file's). A field set to a value that does nothing
        without another one (push_phase without push_impulse, say) is an error (`check_needs`): the
        file says one thing and the run would do another. `needs` False leaves that check to the
        caller (a sweep's base, whose grid may give the other field)."""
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
            scenario = cls(**body)
            if needs:
                check_needs(body)
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from None
        return scenario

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


def _per_gait(function):
    """`function(gait)` cached per gait, like functools.lru_cache(64), keyed on a name or file as given
    and on a Gait's content (`Gait.key`): the copies of one Gait that a sweep's runs unpickle share
    an entry."""
    cache: dict = {}

    @functools.wraps(function)
    def cached(gait):
        key = gait if gait is None or isinstance(gait, str) else ("Gait", gait.key())
        if key not in cache:
            if len(cache) >= 64:
                cache.pop(next(iter(cache)))
            cache[key] = function(gait)
        return cache[key]

    return cached


# ------------------------------------------------------------------ the valid values of each field
RATE_RESOLUTION = 1e-3  # m/s: the rate error within which a set-point counts as reached (envelopes)
GAIN_UNIT = "rad per m/s"
K3_UNIT = "rad per (kg m^2/s)^2"
SEED_MAX = 2**63 - 1  # the largest seed an int64 column (Parquet, numpy) holds
MISMATCH_RANGE = (0.1, 10.0)


@dataclass(frozen=True)
class Bound:
    """The valid values of a numeric field: from `low` to `high` (None: no limit; `open_low`,
    `open_high`: the end itself excluded), in `unit`, and `why` the limits are where they are."""

    low: float | None = None
    high: float | None = None
    unit: str = ""
    why: str = ""
    open_low: bool = False
    open_high: bool = False

    def __contains__(self, v) -> bool:
        if self.low is not None and (v <= self.low if self.open_low else v < self.low):
            return False
        return self.high is None or (v < self.high if self.open_high else v <= self.high)

    def text(self) -> str:
        """'in [1, 100000]', 'in (0, 313.92] N m', '>= 0': the ends to 6 digits, rounded inwards (a
        value written as shown is valid)."""
        unit = f" {self.unit}" if self.unit else ""
        low, high = _shown(self.low, up=True), _shown(self.high, up=False)
        if self.low is not None and self.high is not None:
            left, right = "(" if self.open_low else "[", ")" if self.open_high else "]"
            return f"in {left}{low}, {high}{right}{unit}"
        if self.low is not None:
            return f"{'>' if self.open_low else '>='} {low}{unit}"
        if self.high is not None:
            return f"{'<' if self.open_high else '<='} {high}{unit}"
        return "finite"


def _shown(v, up: bool) -> str:
    """An end of a Bound as text: an integer exactly, a float to 6 significant digits rounded towards
    the inside of the bound (up for a low end, down for a high one)."""
    if v is None or isinstance(v, int) or float(v).is_integer():
        return "" if v is None else f"{int(v)}"
    shown = float(f"{v:.6g}")
    if (shown < v) if up else (shown > v):  # rounded outwards: one unit of the 6th digit back in
        unit = 10.0 ** (math.floor(math.log10(abs(v))) - 5)
        shown = float(f"{shown + unit if up else shown - unit:.6g}")
    return f"{shown:.6g}"


# Integer fields, and those that may be None (then unset: no PI, no limit, a continuous controller ...).
INTEGER_FIELDS = ("steps", "pi_from_step", "force_from_step", "push_step", "control_delay", "seed")
OPTIONAL_FIELDS = ("kp", "ki", "setpoint", "torque_limit", "control_period", "encoder_resolution")
OPTIONAL_FIELDS += ("sensor_noise", "accuracy", "integrator")


def _step_bound(what: str) -> Bound:
    return Bound(1, MAX_STEPS, why=f"{what}; steps count from 1, and a run walks at most {MAX_STEPS}")


def _robot(gait: Gait) -> dict:
    """The robot's scales the physical bounds come from: weight m g (N), leg length L (m) and the
    Froude speed sqrt(g L) (m/s), above which a walker's stance foot leaves the ground (its hip,
    vaulting over the stance leg, would need more centripetal acceleration than gravity gives)."""
    p = gait.params
    weight = p.total_mass * p.gravity
    froude = math.sqrt(p.gravity * p.leg_length)
    return {"m": p.total_mass, "weight": weight, "L": p.leg_length, "froude": froude}


def _orbit(gait: Gait) -> tuple[float, float] | None:
    """(zeta*, rate*) of the gait's periodic orbit: its report's, or its zero dynamics'; None without."""
    r = gait.report
    if isinstance(r.get("zeta_star"), (int, float)) and isinstance(r.get("rate"), (int, float)):
        if r["zeta_star"] > 0 and r["rate"] > 0:
            return float(r["zeta_star"]), float(r["rate"])
    from .zero_dynamics import ZeroDynamics

    try:
        zd = ZeroDynamics.of(gait)
    except ValueError:
        return None
    return (float(zd.zeta_star), float(zd.rate(zd.zeta_star))) if zd.has_fixed_point else None


def field_bound(name: str, gait: str | Gait | None = None) -> Bound | None:
    """The valid values of numeric field `name` (None for the others), with why: the one place the
    bounds of a run are set. The physical ones scale with the robot of `gait` (a Scenario's gait: a
    shipped name or a gait file), its weight, leg length and orbit; without a gait they are not
    checked."""
    return _bounds(gait).get(name)


@_per_gait
def _bounds(gait: str | Gait | None) -> dict[str, Bound]:
    from .speed_band import REACH_W_MAX

    gain_max = REACH_W_MAX / RATE_RESOLUTION
    mismatch = Bound(
        *MISMATCH_RANGE,
        why="a link more than ten times lighter or heavier than the controller's model is another robot, "
        "not a mismatch",
    )
    out = {
        "steps": Bound(1, MAX_STEPS, why=f"a run walks at most {MAX_STEPS} steps"),
        "kp": Bound(
            -gain_max,
            gain_max,
            GAIN_UNIT,
            f"a larger gain turns a rate error of {RATE_RESOLUTION:g} m/s (the tolerance of a set-point "
            f"reached) into |w| > {REACH_W_MAX:g} rad, beyond what the gait's delta_alpha takes",
        ),
        "k3": Bound(),
        "setpoint": Bound(0, None, "m/s", "walking forward"),
        "pi_from_step": _step_bound("the first step the PI supervisor acts on"),
        "force_x": Bound(),
        "force_z": Bound(),
        "force_from_step": _step_bound("the first step with the hip force"),
        "push_impulse": Bound(),
        "push_phase": Bound(0, 1, why="a phase inside the step", open_low=True, open_high=True),
        "push_step": _step_bound("the step with the push"),
        "push_duration": Bound(0, 1, "s", "a force pulse shorter than a step", open_low=True),
        "mismatch_torso": mismatch,
        "mismatch_femur": mismatch,
        "mismatch_tibia": mismatch,
        "torque_limit": Bound(0, None, "N m", open_low=True),
        "control_period": Bound(0, 0.1, "s", "a digital controller samples several times a step", True),
        "control_delay": Bound(0, 100, why="samples of delay"),
        "encoder_resolution": Bound(
            0, 2 * math.pi, "rad", "an encoder coarser than one count per turn measures nothing", True
        ),
        "sensor_noise": Bound(0, math.pi, "rad", "a standard deviation above half a turn is all noise", True),
        "seed": Bound(0, SEED_MAX, why="the noise seed is stored as a 64-bit integer"),
        "start_zeta": Bound(0, None, why="a multiple of zeta*", open_low=True),
        "accuracy": Bound(0, 0.1, why="an integrator accuracy (relative)", open_low=True),
    }
    out["ki"] = out["kp"]
    if gait is None:
        return out
    g = _gait(gait)
    r = _robot(g)
    robot = f"of the robot of {g.name}"
    w = r["weight"]
    out["force_x"] = out["force_z"] = Bound(
        -w,
        w,
        "N",
        f"the weight m g = {w:.4g} N {robot}: a larger hip force lifts it off or outweighs all the "
        "friction its stance foot can have; it is no longer a disturbance of walking",
    )
    p = r["m"] * r["froude"]
    out["push_impulse"] = Bound(
        -p,
        p,
        "N s",
        f"m sqrt(g L) = {p:.4g} N s {robot}: a larger push changes its speed by more than sqrt(g L) = "
        f"{r['froude']:.3g} m/s, the Froude speed at which a walker's stance foot leaves the ground",
    )
    out["setpoint"] = Bound(
        0,
        r["froude"],
        "m/s",
        f"sqrt(g L) = {r['froude']:.3g} m/s {robot} (L = {r['L']:g} m, its leg): the Froude speed, at "
        "which a walker's stance foot leaves the ground",
    )
    t = w * r["L"]
    out["torque_limit"] = Bound(
        0,
        t,
        "N m",
        f"m g L = {t:.4g} N m {robot}, the torque that holds its whole weight at a leg's length; for no "
        "limit, leave it unset",
        open_low=True,
    )
    orbit = _orbit(g)
    if orbit is not None:
        zeta_star, rate = orbit
        # zeta is quadratic in the velocities: a rate error d eta is d zeta = 2 zeta* d eta / eta*.
        k3 = REACH_W_MAX * rate / (2 * zeta_star * RATE_RESOLUTION)
        out["k3"] = Bound(
            -k3,
            k3,
            K3_UNIT,
            f"a larger K3 turns the zeta- error of a rate error of {RATE_RESOLUTION:g} m/s "
            f"(2 zeta* {RATE_RESOLUTION:g} / eta*, zeta* = {zeta_star:.4g} and eta* = {rate:.3g} m/s on "
            f"{g.name}) into |w| > {REACH_W_MAX:g} rad, beyond what the gait's delta_alpha takes",
        )
        most = (r["froude"] / rate) ** 2
        out["start_zeta"] = Bound(
            0,
            most,
            why=f"zeta grows with the square of the speed: a start above (sqrt(g L) / eta*)^2 = {most:.4g} "
            f"times zeta* (eta* = {rate:.3g} m/s on {g.name}) is faster than the Froude speed sqrt(g L) = "
            f"{r['froude']:.3g} m/s, at which the stance foot leaves the ground",
            open_low=True,
        )
    return out


def scenario_gait(value) -> str | Gait:
    """The ``gait`` field as a Scenario keeps it: a shipped name or a file (checked: it loads), or a
    Gait (one given, or read from its JSON object; checked: impact invariant, eqs. 9-10); else
    ScenarioError saying why not."""
    name = "gait"
    try:
        if isinstance(value, dict):
            return Gait.from_json(value, "the gait given inline")  # which checks eqs. (9)-(10)
        if isinstance(value, Gait):
            _check_invariant(value)
            return value
    except ValueError as err:  # GaitFileError, or the invariance violated
        raise ScenarioError(name, str(err)) from None
    if not isinstance(value, str) or not value:
        raise ScenarioError(name, f"must be a shipped gait name, a gait file or a Gait, got {value!r}")
    try:
        _gait(value)
    except ValueError as err:  # GaitFileError: unknown, missing or corrupt
        raise ScenarioError(name, str(err)) from None
    except OSError as err:
        raise ScenarioError(name, f"cannot read gait file {value!r} ({err.strerror})") from None
    return value


@_per_gait
def _check_invariant(gait: Gait) -> None:
    """Once per gait (a Scenario is remade by every `replace`)."""
    gait.check_impact_invariance()


def gait_data(gait: str | Gait) -> str | dict:
    """A ``gait`` field as JSON-ready data: the name or file as given, a Gait as its JSON object."""
    return gait if isinstance(gait, str) else gait.to_json()


def check_field(name: str, value, gait: str | Gait | None = None):
    """`value` for field `name` as the Scenario keeps it (a float for a number, the set-point as text),
    or ScenarioError saying what is wrong and what is valid. For ``gait`` the Gait (the file loaded,
    the shipped one or the one given, `scenario_gait`); the physical bounds of the other fields are
    those of the robot of `gait`, a gait that passed this check (`field_bound`)."""
    if name == "gait":
        return _gait(scenario_gait(value))
    if name not in _FIELD_NAMES:
        raise ScenarioError(name, f"unknown scenario field; valid: {field_names()}")
    if value is None:
        if name in OPTIONAL_FIELDS:
            return None
        raise ScenarioError(name, "must be given")
    if name == "ground":
        if value not in GROUNDS:
            raise ScenarioError(name, f"must be one of {', '.join(GROUNDS)}, got {value!r}")
        return value
    if name == "stabiliser":
        if value not in STABILISERS:
            raise ScenarioError(name, f"must be one of {', '.join(STABILISERS)}, got {value!r}")
        return value
    if name == "integrator":
        if value not in INTEGRATORS:
            raise ScenarioError(name, f"must be one of {', '.join(INTEGRATORS)} or None, got {value!r}")
        return value
    if name == "setpoint":
        try:
            text = value if isinstance(value, str) else _schedule_text(value)
            schedule = SetpointSchedule.parse(text)
        except ValueError as err:
            raise ScenarioError(name, str(err)) from None
        bound = field_bound(name, gait)
        for step, v in schedule.changes:
            if v not in bound:
                raise ScenarioError(
                    name, f"each value must be {bound.text()}, got {v!r} from step {step} ({bound.why})"
                )
        return text
    integer = name in INTEGER_FIELDS
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value):
        raise ScenarioError(name, f"must be a finite {'integer' if integer else 'number'}, got {value!r}")
    bound = field_bound(name, gait)
    if value not in bound:
        why = f" ({bound.why})" if bound.why else ""
        raise ScenarioError(name, f"must be {bound.text()}, got {value!r}{why}")
    return int(value) if integer else float(value)


# Fields that do something only with another: (the fields, the fields they need, what those are, and
# whether a value of those is there: the PI gains may be 0, a force or a push may not).
NEEDS = (
    (("pi_from_step",), ("kp", "ki"), "the PI gains kp and ki", lambda v: v is not None),
    (("force_from_step",), ("force_x", "force_z"), "a hip force force_x or force_z", bool),
    (("push_phase", "push_step", "push_duration"), ("push_impulse",), "a push_impulse", bool),
)


def check_needs(values: dict, varied=()) -> None:
    """ScenarioError if `values` (a scenario file's fields) set a field to something other than its
    default where it does nothing: without the field it qualifies (`NEEDS`). A field in `varied`
    (which a sweep varies) counts as set."""
    defaults = {f.name: f.default for f in fields(Scenario)}
    for qualifiers, needed, what, present in NEEDS:
        set_ = [q for q in qualifiers if q in varied or values.get(q, defaults[q]) != defaults[q]]
        if set_ and not any(n in varied or present(values.get(n, defaults[n])) for n in needed):
            verb = "does" if len(set_) == 1 else "do"
            raise ScenarioError(
                "/".join(set_),
                f"{verb} nothing without {what}: give {what}, or leave {'/'.join(set_)} out",
                needs=needed,
            )


def _schedule_text(value) -> str:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(float(value))
    if isinstance(value, SetpointSchedule):
        return ",".join(f"{step}:{v!r}" for step, v in value.changes)
    raise ValueError(f"give a number or a schedule text such as 6:0.40,21:0.30, got {value!r}")


def _gait(gait: str | Gait) -> Gait:
    """The Gait of a ``gait`` field (a name or file loaded once per process; a Gait is itself)."""
    return gait if isinstance(gait, Gait) else _load_gait(gait)


@functools.lru_cache(maxsize=64)
def _load_gait(name: str) -> Gait:
    from .gaits import load_gait

    return load_gait(name)


@_per_gait
def _zero_dynamics(gait: str | Gait):
    """The gait's zero dynamics, once per process (a sweep builds one diagram per run)."""
    from .zero_dynamics import ZeroDynamics

    return ZeroDynamics.of(_gait(gait))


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

    def write_trajectory(self, path):
        """The run's time series to `path` (`trajectory.write_trajectory`; the run needs
        ``trajectory=True``), its metadata the gait, the scenario and the provenance with its seed."""
        from .trajectory import write_trajectory

        meta = {"gait": self.loop.gait.name, "scenario": self.scenario.to_dict()}
        return write_trajectory(path, self.walk, meta, seed=self.scenario.seed)


def run_warnings(scenario: Scenario) -> list[str]:
    """What a user should be told before `scenario` runs: each set-point outside the rates of the
    periodic orbits that w can move its gait to (`speed_band.speed_band`), and PI gains that do not
    stabilise the gait's linearised step map (`step_map.check_gains`). Empty without PI."""
    if not scenario.has_pi:
        return []
    import warnings

    from .step_map import check_gains, linearise

    gait = scenario.load_gait()
    out = []
    if scenario.setpoint is not None:
        out += _unreachable_setpoints(gait, SetpointSchedule.parse(scenario.setpoint))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_gains(linearise(gait), PiGains(scenario.kp, scenario.ki, scenario.k3))
    return out + [str(w.message) for w in caught]


def _unreachable_setpoints(gait: Gait, schedule: SetpointSchedule) -> list[str]:
    """A warning for each set-point outside the gait's predicted speed band."""
    from .speed_band import speed_band

    try:
        band = speed_band(gait)
        span = (
            f"the periodic orbits that w can move this gait to walk at {band.rate_low:.3f} to "
            f"{band.rate_high:.3f} m/s (below: {band.limit_low}; above: {band.limit_high})"
        )
    except ValueError as err:
        band, span = None, str(err)
    return [
        f"set-point {value:g} m/s (from step {step}) is out of reach: {span}; the robot cannot "
        "settle there and will slow to a stop, fall or the run will fail"
        for step, value in schedule.changes
        if band is None or not (band.rate_low - 1e-9 <= value <= band.rate_high + 1e-9)
    ]


def build(scenario: Scenario, trajectory: bool = False, meshcat=None):
    """(ClosedLoop, initial state, set-point schedule) of a scenario; `meshcat` draws it live."""

    gait = scenario.load_gait()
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
    # Free the diagram and its Python systems with the loop (drake keeps them forever otherwise).
    bind_release(loop, loop.diagram)
    return loop, zd.post_impact_state(zeta_minus), schedule


def run_scenario(scenario: Scenario, *, trajectory: bool = False, progress=None, meshcat=None) -> RunResult:
    """Build the closed loop a Scenario describes and walk it: the one path from description to result.

    `meshcat` (a pydrake.geometry.Meshcat) draws the robot there while it walks.

    :raises ValueError: `scenario` is not a Scenario.
    :raises UnrecordedEnding: a system ended the walk without recording how (a defect). A fall or a
        failure of Drake's integrator is a result (`RunResult.status`), not an exception.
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


_FIELD_NAMES = frozenset(field_names())

__all__ = [
    "Bound",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "build",
    "check_field",
    "check_needs",
    "field_bound",
    "field_names",
    "gait_data",
    "run_scenario",
    "run_warnings",
    "scenario_gait",
]
