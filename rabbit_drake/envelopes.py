"""Robustness envelopes of one gait and one event-based PI: how far they stretch (beyond the paper).

Each envelope is a set of Scenarios run on the sweep engine (`rabbit_drake.sweep.run_sweep`, on
this machine's cores or a Dask cluster), with bisection where an edge is wanted:

- `speed_range`: the set-points the PI reaches from the gait's fixed point, simulated, beside the
  band the zero dynamics predicts (the fixed-point rates over w under the orbit's constraints);
- `hip_force`: the largest constant horizontal hip force, backward and forward, that the walker
  survives without PI and holds its rate against with PI;
- `mismatch`: Monte Carlo over the link masses and inertias;
- `push`: short horizontal pushes on the hips over a grid of impulse and phase.

A run passes only if every physical check of the plant held (the stance foot stayed on the
ground inside the friction cone, every impact was valid: status ``walking``) and the peak torque
stayed within RABBIT's 150 N m.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from .errors import ArgumentError
from .gaits import load_gait
from .model import RabbitModel
from .parallel import Workers
from .params import RABBIT_TORQUE_LIMIT
from .provenance import provenance
from .scenario import Scenario
from .speed_band import admissible_orbit, speed_band
from .sweep import SweepSpec, run_sweep
from .zero_dynamics import ZeroDynamics

KINDS = ("speed-range", "hip-force", "mismatch", "push")
STEPS = 40  # steps of the speed-range, hip-force and mismatch runs
TORQUE_LIMIT = RABBIT_TORQUE_LIMIT  # N m
REACH_TOLERANCE = 1e-3  # m/s: a set-point is reached when the last steps are this close to it
HOLD_TOLERANCE = 0.01  # m/s: a rate held against a force, or recovered after a push
RECOVERY_STEPS = 15
PAPER_GAINS = (5.0, 2.0)
LINEARISATION_NODES = 64  # the shipped gaits' interpolants are converged to 1e-12 at 64 nodes


@dataclass(frozen=True, kw_only=True)
class Envelope:
    """What an envelope found, for one gait and one PI's gains (``kind`` names which; `KINDS`).
    `figure` and `wall_time_s` are set by whoever drew it and timed it (`with_figure`, reproduce's
    report); `provenance` records the versions and the seed (`provenance.provenance`)."""

    kind: str
    gait: str
    gains: tuple[float, float]
    figure: str | None = None
    wall_time_s: float | None = None
    provenance: dict = field(default_factory=dict)

    def with_figure(self, figure, wall_time_s: float | None = None) -> Envelope:
        """The same result with the file name of its figure (and the seconds it took)."""
        changes = {"figure": str(figure)}
        if wall_time_s is not None:
            changes["wall_time_s"] = wall_time_s
        return dataclasses.replace(self, **changes)

    def line(self) -> str:
        """One line of what it found (reproduce's progress and report.md: `envelope_line`)."""
        return envelope_line(self.to_json())

    def summary(self) -> str:
        """What `rabbit-drake envelope KIND` prints (`envelope_summary`)."""
        return envelope_summary(self.to_json())

    def to_json(self) -> dict:
        """The envelope as JSON (`rabbit-drake envelope --json`, and report.json's ``envelopes``)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("figure", "wall_time_s", "provenance"):
                continue
            out[f.name] = list(value) if isinstance(value, tuple) else value
        for name in ("figure", "wall_time_s"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        out["provenance"] = self.provenance
        return out


@dataclass(frozen=True, kw_only=True)
class SpeedRange(Envelope):
    """`speed_range`: the set-points reached in simulation (``simulated``, [low, high] m/s or None),
    each edge's last set-point reached, first missed and why (``edges``), the band the zero dynamics
    predict (``predicted``), what ends it (``predicted_limits``), the part of it where the gains
    stabilise the linearised step map (``predicted_gain_stable``), and every set-point run
    (``points``)."""

    stabiliser: str
    ramp_steps: int
    steps: int
    simulated: list | None
    edges: dict
    predicted: list | None
    predicted_limits: dict | None
    predicted_gain_stable: list | None
    points: list


@dataclass(frozen=True, kw_only=True)
class HipForceEnvelope(Envelope):
    """`hip_force`: the largest force, N, ``backward`` and ``forward``, that the walker survives
    without PI (``without_pi``), holds its rate against with PI (``with_pi``) and survives with PI
    (``with_pi_survived``); ``limit_tried``, the largest force of the doubling grid."""

    stabiliser: str
    from_step: int
    without_pi: dict
    with_pi: dict
    with_pi_survived: dict
    limit_tried: float


@dataclass(frozen=True, kw_only=True)
class MismatchEnvelope(Envelope):
    """`mismatch`: for ``without_pi`` and ``with_pi``, the draws run (``samples``), the
    ``walking_fraction`` of them that passed with its Wilson 95 % interval (``walking_interval``),
    the 95th percentile of their rate errors (``rate_error_p95``, m/s) and every draw (``runs``: its
    factors, whether it passed, its steady rate and why). ``samples`` here is the cap on the draws
    and ``precision`` the half-width at which each half stopped drawing (0: none, every half ran to
    the cap)."""

    samples: int
    precision: float
    seed: int
    spread: float
    without_pi: dict
    with_pi: dict


@dataclass(frozen=True, kw_only=True)
class PushEnvelope(Envelope):
    """`push`: for ``without_pi`` and ``with_pi``, every cell of the impulse x phase grid (``grid``:
    recovered, and why) and the largest impulse recovered at each phase, ``backward`` and ``forward``
    (``largest_recovered``, N s, by the phase's text)."""

    push_step: int
    duration: float
    impulses: list
    phases: list
    without_pi: dict
    with_pi: dict


def _walking_text(half: dict, digits: str) -> str:
    """ "73.5 % walk (95 % interval 67.0-79.2 %, 200 draws)" of one half of a mismatch envelope."""
    low, high = (100 * x for x in half["walking_interval"])
    return (
        f"{100 * half['walking_fraction']:{digits}} % walk (95 % interval "
        f"{low:{digits}}-{high:{digits}} %, {half['samples']} draws)"
    )


def envelope_line(data: dict) -> str:
    """One line of what an envelope found, from its JSON (`Envelope.to_json`, as report.json keeps it)."""
    kind = data["kind"]
    if kind == "speed-range":
        band = lambda b: "none" if b is None else f"{b[0]:.3f}-{b[1]:.3f} m/s"  # noqa: E731
        return f"set-points reached {band(data['simulated'])}, predicted {band(data['predicted'])}"
    if kind == "hip-force":
        w, p, s = data["without_pi"], data["with_pi"], data["with_pi_survived"]
        return (
            f"survived without PI {w['backward']:.1f} N back / {w['forward']:.1f} N forward; with PI "
            f"survived {s['backward']:.1f} / {s['forward']:.1f} N and held the rate against "
            f"{p['backward']:.1f} / {p['forward']:.1f} N"
        )
    parts = []
    for key in ("without_pi", "with_pi"):
        r, name = data[key], key.replace("_", " ")
        if kind == "mismatch":
            p95 = "-" if r["rate_error_p95"] is None else f"{r['rate_error_p95']:.2g} m/s"
            parts.append(f"{name}: {_walking_text(r, '.0f')}, p95 error {p95}")
        else:
            low = {d: min(v.values()) for d, v in r["largest_recovered"].items()}
            parts.append(
                f"{name}: every phase recovers {low['backward']:g} N s back, {low['forward']:g} forward"
            )
    return "; ".join(parts)


def envelope_summary(data: dict) -> str:
    """Two or three lines saying what an envelope found, from its JSON (`rabbit-drake envelope`)."""
    kind, gait = data["kind"], data["gait"]
    if kind == "speed-range":
        fmt = lambda band: "none" if band is None else f"{band[0]:.3f} to {band[1]:.3f} m/s"  # noqa: E731
        reached, predicted = fmt(data["simulated"]), fmt(data["predicted"])
        return f"{gait}: set-points reached {reached}; predicted by the zero dynamics {predicted}"
    if kind == "hip-force":
        return f"{gait}: {envelope_line(data)}"
    if kind == "mismatch":
        spread, precision = data["spread"], data["precision"]
        until = f"until the 95 % interval is within +-{precision:g}, " if precision else ""
        lines = [
            f"{gait}: draws of link factors in [{1 - spread:g}, {1 + spread:g}] "
            f"({until}at most {data['samples']})"
        ]
        for key in ("without_pi", "with_pi"):
            r = data[key]
            p95 = "-" if r["rate_error_p95"] is None else f"{r['rate_error_p95']:.3g} m/s"
            walking = _walking_text(r, ".1f").replace(" walk", f" walk {STEPS} steps")
            lines.append(f"  {key.replace('_', ' ')}: {walking}, rate error p95 {p95}")
        return "\n".join(lines)
    lines = [f"{gait}: largest push recovered at each phase (N s over {data['duration'] * 1000:g} ms)"]
    for key in ("without_pi", "with_pi"):
        largest = data[key]["largest_recovered"]
        for direction in ("backward", "forward"):
            cells = ", ".join(f"s={s}: {v:g}" for s, v in largest[direction].items())
            lines.append(f"  {key.replace('_', ' ')}, {direction}: {cells}")
    return "\n".join(lines)


class Runner:
    """Where an envelope's runs go: `parallel.Workers` (`pool`, kept open; or a pool of `scheduler` and
    `workers` of its own, started on first use and kept for every round of the envelope's searches,
    closed by `close()`), with a progress bar when `progress`. Use as a context manager."""

    def __init__(
        self,
        scheduler: str = "processes",
        workers: int | None = None,
        progress: bool = True,
        pool: Workers | None = None,
    ):
        self._own = pool is None
        self.pool = Workers(scheduler, workers) if pool is None else pool
        self.progress = progress

    def __call__(self, scenarios: list[Scenario]) -> list[dict]:
        if not scenarios:
            return []
        return run_sweep(scenarios, progress=self.progress, pool=self.pool).rows

    def close(self) -> None:
        if self._own:
            self.pool.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _with_runner(envelope_function):
    """Give the envelope a Runner of its own (closed afterwards) when the caller passes none."""

    @functools.wraps(envelope_function)
    def wrapper(*args, runner: Runner | None = None, **kwargs):
        if runner is not None:
            return envelope_function(*args, runner=runner, **kwargs)
        with Runner() as own:
            return envelope_function(*args, runner=own, **kwargs)

    return wrapper


def passed(row: dict) -> bool:
    """Walked every step with every physical check holding, and within RABBIT's torque limit."""
    return (
        row["status"] == "walking" and row["peak_torque"] is not None and row["peak_torque"] <= TORQUE_LIMIT
    )


def holds(row: dict, rate: float, tolerance: float) -> bool:
    """Passed, and the last steps' rates all within `tolerance` of `rate`."""
    return (
        passed(row)
        and abs(row["last_rate_min"] - rate) <= tolerance
        and abs(row["last_rate_max"] - rate) <= tolerance
    )


def why(row: dict) -> str:
    """Why a run did not pass, or its steady rate."""
    if row["status"] != "walking":
        return row["reason"]
    if row["peak_torque"] is None or row["peak_torque"] > TORQUE_LIMIT:
        return f"peak torque {row['peak_torque']:.1f} N m > {TORQUE_LIMIT:g} N m"
    return f"walking at {row['last_rate_min']:.4f}-{row['last_rate_max']:.4f} m/s over the last steps"


def orbit_rate(gait: str) -> float:
    """The rate of the shipped or saved gait's own periodic orbit (w = 0), m/s."""
    return ZeroDynamics.of(load_gait(gait)).orbit_rate(gait)


def bisect(runner: Runner, brackets: dict, make, passes, tolerance: float) -> dict:
    """Bisect each bracket (passing value, failing value) until it is narrower than `tolerance`.

    All brackets advance together, one sweep per round, so their runs share the workers.
    Returns key -> (last passing value, first failing value).
    """
    brackets = dict(brackets)
    while True:
        keys = [k for k, (a, b) in brackets.items() if abs(b - a) > tolerance]
        if not keys:
            return brackets
        mids = {k: 0.5 * (brackets[k][0] + brackets[k][1]) for k in keys}
        for k, row in zip(keys, runner([make(k, mids[k]) for k in keys])):
            a, b = brackets[k]
            brackets[k] = (mids[k], b) if passes(k, row) else (a, mids[k])


# ------------------------------------------------------------------ speed range
_COMPUTE = object()  # a band argument not given: compute it


def _speed_band(gait_name: str, delta_alpha=None):
    """`speed_band.speed_band` of the gait (None: the gait itself is not admissible)."""
    try:
        return speed_band(load_gait(gait_name), delta_alpha)
    except ValueError:
        return None


def predicted_speed_band(gait_name: str, delta_alpha=None, band=_COMPUTE) -> tuple[float, float] | None:
    """The fixed-point rates eta*(w) of the admissible orbits connected to w = 0
    (`speed_band.speed_band`, edges refined by bisection on w), along the gait's delta_alpha.
    `band`: that speed band when already computed."""
    band = _speed_band(gait_name, delta_alpha) if band is _COMPUTE else band
    return None if band is None else (band.rate_low, band.rate_high)


def gain_stable_band(
    gait_name: str, gains, delta_alpha=None, points: int = 31, tolerance: float = 1e-5, band=_COMPUTE
) -> tuple[float, float] | None:
    """The fixed-point rates eta*(w) at which the PI gains stabilise the linearised step map of
    alpha + w delta_alpha (closed-loop spectral radius of eqs. 15 and 19 below 1), within the
    admissible band of `predicted_speed_band` (`band`, when already computed): the PI cannot
    hold a speed outside it. The edges to `tolerance` in w (1e-5: the rates to 1e-5 m/s), the
    linearisation on LINEARISATION_NODES nodes (converged, `orbit.INTERPOLATION_TOLERANCE`)."""
    from .step_map import linearise, spectral_radius

    gait = load_gait(gait_name)
    model = RabbitModel(gait.params)
    delta_alpha = gait.delta_alpha if delta_alpha is None else np.asarray(delta_alpha)
    band = _speed_band(gait_name, delta_alpha) if band is _COMPUTE else band
    if band is None:
        return None
    along = gait.with_delta_alpha(delta_alpha)

    @functools.cache
    def rate_if_stable(w: float) -> float | None:
        rate, _ = admissible_orbit(gait, w, delta_alpha, model)
        if rate is None:
            return None
        lin = linearise(along.at(w), model=model, nodes=LINEARISATION_NODES)
        return rate if spectral_radius(lin, gains[0], gains[1]) < 1 else None

    if rate_if_stable(0.0) is None:
        return None
    ends = []
    for w_end in (band.w_low, band.w_high):
        w_in, w_out = 0.0, w_end * 1.001
        # Walk out from w = 0 on a grid to the first w that fails, then bisect that interval.
        grid = np.linspace(0.0, w_out, points)
        for w in grid[1:]:
            if rate_if_stable(float(w)) is None:
                w_out = float(w)
                break
            w_in = float(w)
        while abs(w_out - w_in) > tolerance:
            mid = 0.5 * (w_in + w_out)
            w_in, w_out = (mid, w_out) if rate_if_stable(mid) is not None else (w_in, mid)
        ends.append(rate_if_stable(w_in))
    return (min(ends), max(ends))


def ramp(start: float, end: float, steps: int) -> str:
    """A set-point schedule moving linearly from `start` to `end` over steps 1..`steps`, then held."""
    if steps <= 1:
        return repr(float(end))
    values = np.linspace(start, end, steps + 1)[1:]
    return ",".join(f"{k}:{v:.6f}" for k, v in enumerate(values, start=1))


def missed(row: dict, setpoint: float) -> str:
    """Why a speed-range run did not reach `setpoint`: the check that ended it, or how far its last
    steps stayed from the set-point."""
    if not passed(row):
        return why(row)
    off = max(abs(row["last_rate_min"] - setpoint), abs(row["last_rate_max"] - setpoint))
    return (
        f"walked every step with every check holding, but the last steps' rates "
        f"{row['last_rate_min']:.4f}-{row['last_rate_max']:.4f} m/s stay up to {off:.2g} m/s from the "
        f"set-point (more than {REACH_TOLERANCE:g})"
    )


@_with_runner
def speed_range(
    gait: str = "wgk2003-0.50",
    *,
    gains=PAPER_GAINS,
    stabiliser: str = "pd",
    points: int = 9,
    tolerance: float = 0.005,
    ramp_steps: int = 20,
    steps: int = STEPS,
    runner: Runner | None = None,
) -> SpeedRange:
    """The set-points event-based PI reaches from the gait's fixed point, simulated and predicted.

    The set-point moves linearly from the gait's rate to the target over the first `ramp_steps`
    steps (1: a step change), so that the question is where PI can hold the walk rather than
    how large a jump its first correction survives. A set-point is reached when the last steps
    of `steps` are within REACH_TOLERANCE of it and the run passed (`passed`). A grid of `points`
    set-points around the predicted band, then bisection at both edges to `tolerance` m/s.
    ``edges`` says, at each end, the last set-point reached, the first missed and why (`missed`).
    """
    if not 1 <= ramp_steps < steps:
        raise ValueError(f"ramp_steps must be in [1, steps), got {ramp_steps} with steps = {steps}")
    band = _speed_band(gait)
    predicted = predicted_speed_band(gait, band=band)
    stable = gain_stable_band(gait, gains, band=band)
    own = orbit_rate(gait)
    low, high = predicted if predicted is not None else (own, own)
    base = Scenario(gait=gait, steps=steps, kp=gains[0], ki=gains[1], stabiliser=stabiliser)
    tried = {}

    def scenario(v: float) -> Scenario:
        return base.replace(setpoint=ramp(own, v, ramp_steps))

    def run(values):
        rows = runner([scenario(v) for v in values])
        tried.update({float(v): row for v, row in zip(values, rows)})
        return rows

    def reached(v: float) -> bool:
        return holds(tried[v], v, REACH_TOLERANCE)

    run(sorted({*np.linspace(max(0.05, low - 0.1), high + 0.1, points).round(6), round(own, 6)}))
    inside = [v for v in sorted(tried) if reached(v)]
    simulated, edges = None, {}
    if inside:
        lo, hi = inside[0], inside[-1]
        brackets = {}
        below = [v for v in tried if v < lo]
        above = [v for v in tried if v > hi]
        if below:
            brackets["low"] = (lo, max(below))
        if above:
            brackets["high"] = (hi, min(above))

        def passes(_, row):
            v = float(row["setpoint"].rsplit(":", 1)[-1])  # the schedule's last value: the target
            tried[v] = row
            return reached(v)

        found = bisect(runner, brackets, lambda _, v: scenario(v), passes, tolerance)
        simulated = [found["low"][0] if "low" in found else lo, found["high"][0] if "high" in found else hi]
        for side, (last, first) in found.items():
            # The schedule carries the target to 6 decimals: that is the run's key in `tried`.
            row = tried[min(tried, key=lambda v, first=first: abs(v - first))]
            edges[side] = {"last_reached": last, "first_missed": first, "reason": missed(row, first)}
    return SpeedRange(
        kind="speed-range",
        gait=gait,
        gains=tuple(gains),
        stabiliser=stabiliser,
        ramp_steps=ramp_steps,
        steps=steps,
        simulated=simulated,
        edges=edges,
        predicted=None if predicted is None else [float(predicted[0]), float(predicted[1])],
        predicted_limits=None if band is None else {"low": band.limit_low, "high": band.limit_high},
        predicted_gain_stable=None if stable is None else [float(stable[0]), float(stable[1])],
        points=[
            {
                "setpoint": v,
                "reached": reached(v),
                "steady_rate": tried[v]["steady_rate"],
                "reason": missed(tried[v], v) if not reached(v) else why(tried[v]),
            }
            for v in sorted(tried)
        ],
        provenance=provenance(),
    )


# ------------------------------------------------------------------ hip force
@_with_runner
def hip_force(
    gait: str = "wgk2003-0.50",
    *,
    gains=PAPER_GAINS,
    stabiliser: str = "pd",
    from_step: int = 2,
    tolerance: float = 0.1,
    start: float = 2.0,
    limit: float = 200.0,
    runner: Runner | None = None,
) -> HipForceEnvelope:
    """The largest constant horizontal hip force (from step `from_step`), backward and forward, to
    `tolerance` N, that the walker survives for STEPS steps without PI (``without_pi``), holds its
    rate against within HOLD_TOLERANCE with PI (``with_pi``), and survives with PI whatever its
    rate (``with_pi_survived``): a doubling grid from `start` N to `limit` (the first failure
    brackets the edge; a force that passes beyond a failure is not looked for), then bisection."""
    own = orbit_rate(gait)
    criteria = (("without_pi", False), ("with_pi", True), ("with_pi_survived", True))
    cases = {(label, d): None for label, _ in criteria for d in ("backward", "forward")}
    base = Scenario(gait=gait, steps=STEPS, stabiliser=stabiliser, force_from_step=from_step)

    def make(case, magnitude):
        label, direction = case
        s = base.replace(force_x=(-1.0 if direction == "backward" else 1.0) * magnitude)
        return s.replace(kp=gains[0], ki=gains[1]) if label != "without_pi" else s

    def passes(case, row):
        return holds(row, own, HOLD_TOLERANCE) if case[0] == "with_pi" else passed(row)

    # A doubling grid start, 2 start, ... up to `limit` for every case in one sweep (so the runs
    # fill the workers), then bisection between the last force passed and the first that failed.
    grid = [start * 2**k for k in range(int(np.floor(np.log2(limit / start))) + 1)]
    keys = [(case, f) for case in cases for f in grid]
    outcome = dict(
        zip(keys, (passes(case, row) for (case, _), row in zip(keys, runner([make(c, f) for c, f in keys]))))
    )
    brackets = {}
    for case in cases:
        failed = [f for f in grid if not outcome[(case, f)]]
        first_fail = failed[0] if failed else None
        ok = [f for f in grid if outcome[(case, f)] and (first_fail is None or f < first_fail)]
        last_ok = ok[-1] if ok else 0.0
        brackets[case] = (last_ok, first_fail) if first_fail is not None else (grid[-1], grid[-1])
    edges = bisect(runner, brackets, make, passes, tolerance)
    found = {
        label: {d: float(edges[(label, d)][0]) for d in ("backward", "forward")} for label, _ in criteria
    }
    return HipForceEnvelope(
        kind="hip-force",
        gait=gait,
        gains=tuple(gains),
        stabiliser=stabiliser,
        from_step=from_step,
        **found,
        limit_tried=grid[-1],  # the largest force of the doubling grid, N
        provenance=provenance(),
    )


# ------------------------------------------------------------------ mismatch
# Draws per batch: fixed, so that where a Monte Carlo stops never depends on the workers.
MONTE_CARLO_BATCH = 20
CONFIDENCE = 0.95


def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion, `successes` of `n` (scipy's binomtest)."""
    from scipy.stats import binomtest

    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def _check_monte_carlo(samples, precision) -> None:
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ArgumentError("samples", f"must be an integer >= 1, got {samples!r}")
    if isinstance(precision, bool) or not isinstance(precision, (int, float)) or not 0 <= precision <= 0.5:
        raise ArgumentError(
            "precision", f"must be a half-width in [0, 0.5] (0: run every draw), got {precision!r}"
        )


def monte_carlo(runner, draws: list[Scenario], halves: dict, precision: float) -> dict:
    """Run the `draws` (in order) through each of the `halves` (label -> Scenario -> Scenario) in
    batches of MONTE_CARLO_BATCH draws, one sweep per batch for all halves still drawing. A half stops
    once the Wilson interval of its passing fraction is narrower than +-`precision` (checked after
    each batch; 0: never) or when the draws run out. Returns label -> the rows run."""
    rows = {label: [] for label in halves}
    drawing = list(halves)
    while drawing:
        batch = []
        for label in drawing:
            start = len(rows[label])
            batch += [(label, halves[label](s)) for s in draws[start : start + MONTE_CARLO_BATCH]]
        for (label, _), row in zip(batch, runner([s for _, s in batch])):
            rows[label].append(row)
        still = []
        for label in drawing:
            n = len(rows[label])
            low, high = wilson_interval(sum(passed(r) for r in rows[label]), n)
            if n < len(draws) and not (precision and 0.5 * (high - low) < precision):
                still.append(label)
        drawing = still
    return rows


@_with_runner
def mismatch(
    gait: str = "wgk2003-0.50",
    *,
    gains=PAPER_GAINS,
    stabiliser: str = "pd",
    samples: int = 200,
    precision: float = 0.05,
    seed: int = 0,
    spread: float = 0.2,
    runner: Runner | None = None,
) -> MismatchEnvelope:
    """Monte Carlo of independent factors on the torso's, femurs' and tibias' masses and inertias,
    uniform in [1 - spread, 1 + spread] (a `SweepSpec`'s seeded draws, the same first ones whatever
    the cap): the fraction of runs that pass STEPS steps, with its Wilson 95 % interval, and the
    95th percentile of |steady rate - gait rate| over them, with and without PI. Each half draws
    until its interval is within +-`precision` or `samples` draws are run (`monte_carlo`)."""
    _check_monte_carlo(samples, precision)
    own = orbit_rate(gait)
    links = ("mismatch_torso", "mismatch_femur", "mismatch_tibia")
    base = Scenario(gait=gait, steps=STEPS, stabiliser=stabiliser)
    spec = SweepSpec(base, random={k: (1 - spread, 1 + spread) for k in links}, samples=samples, seed=seed)
    draws = spec.scenarios()
    halves = {"without_pi": lambda s: s, "with_pi": lambda s: s.replace(kp=gains[0], ki=gains[1])}
    result = {}
    for label, part in monte_carlo(runner, draws, halves, precision).items():
        ok = [r for r in part if passed(r)]
        errors = np.array([abs(r["steady_rate"] - own) for r in ok])
        result[label] = {
            "samples": len(part),
            "walking_fraction": len(ok) / len(part),
            "walking_interval": list(wilson_interval(len(ok), len(part))),
            "rate_error_p95": float(np.percentile(errors, 95)) if errors.size else None,
            "runs": [
                {
                    **{k: getattr(s, k) for k in links},
                    "passed": passed(r),
                    "steady_rate": r["steady_rate"],
                    "reason": why(r),
                }
                for s, r in zip(draws, part)
            ],
        }
    return MismatchEnvelope(
        kind="mismatch",
        gait=gait,
        gains=tuple(gains),
        samples=samples,
        precision=float(precision),
        seed=seed,
        spread=spread,
        **result,
        provenance=provenance(seed),
    )


# ------------------------------------------------------------------ push
@_with_runner
def push(
    gait: str = "wgk2003-0.50",
    *,
    gains=PAPER_GAINS,
    stabiliser: str = "pd",
    impulses=(2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0),
    phases=(0.1, 0.3, 0.5, 0.7, 0.9),
    push_step: int = 2,
    duration: float = 0.05,
    runner: Runner | None = None,
) -> PushEnvelope:
    """Horizontal pushes on the hips (each impulse both ways, N s, as a `duration` s pulse) at
    phases of step `push_step`: recovered when the run passed and its last steps are within
    HOLD_TOLERANCE of the gait's rate RECOVERY_STEPS steps after the push, with and without PI."""
    own = orbit_rate(gait)
    base = Scenario(
        gait=gait,
        steps=push_step + RECOVERY_STEPS,
        stabiliser=stabiliser,
        push_step=push_step,
        push_duration=duration,
    )
    signed = [-p for p in sorted(impulses, reverse=True)] + sorted(impulses)
    grid = [(p, s) for p in signed for s in phases]
    result = {}
    for label, pi in (("without_pi", False), ("with_pi", True)):
        scenarios = [base.replace(push_impulse=p, push_phase=s) for p, s in grid]
        if pi:
            scenarios = [sc.replace(kp=gains[0], ki=gains[1]) for sc in scenarios]
        rows = runner(scenarios)
        cells = [
            {"impulse": p, "phase": s, "recovered": holds(r, own, HOLD_TOLERANCE), "reason": why(r)}
            for (p, s), r in zip(grid, rows)
        ]
        largest = {}
        for s in phases:
            for direction, sign in (("backward", -1.0), ("forward", 1.0)):
                best = 0.0
                for p in sorted(impulses):  # the largest impulse up to which every one is recovered
                    cell = next(c for c in cells if c["impulse"] == sign * p and c["phase"] == s)
                    if not cell["recovered"]:
                        break
                    best = p
                largest.setdefault(direction, {})[str(s)] = best
        result[label] = {"grid": cells, "largest_recovered": largest}
    return PushEnvelope(
        kind="push",
        gait=gait,
        gains=tuple(gains),
        push_step=push_step,
        duration=duration,
        impulses=signed,
        phases=list(phases),
        **result,
        provenance=provenance(),
    )


def envelope(kind: str, gait: str = "wgk2003-0.50", runner: Runner | None = None, **options) -> Envelope:
    """One envelope by name (`KINDS`), with the options of its function (`gains`: (Kp, KI) or PiGains
    without K3); ArgumentError naming an option that is not its kind's, before any run."""
    import inspect

    functions = {"speed-range": speed_range, "hip-force": hip_force, "mismatch": mismatch, "push": push}
    if kind not in functions:
        raise ArgumentError("kind", f"{kind!r} is not an envelope; valid: {', '.join(KINDS)}")
    takes = {k: set(inspect.signature(f).parameters) - {"gait", "runner"} for k, f in functions.items()}
    for name in options:
        if name not in takes[kind]:
            kinds = [k for k in KINDS if name in takes[k]]
            where = f"the {' and '.join(kinds)} envelope" if kinds else "no envelope"
            raise ArgumentError(name, f"is for {where}")
    if "gains" in options:
        options["gains"] = _pi_gains(options["gains"])
    load_gait(gait)  # a clear error for an unknown gait before any run
    return functions[kind](gait, runner=runner, **options)


def _pi_gains(gains) -> tuple[float, float]:
    """(Kp, KI) of PI gains given as a pair or as PiGains (Remark 5's K3 is not for the envelopes)."""
    from .supervisor import PiGains

    if isinstance(gains, PiGains):
        if gains.K3:
            raise ArgumentError("gains", "takes KP,KI for the envelopes")
        return (gains.Kp, gains.KI)
    try:
        kp, ki = (float(g) for g in gains)
    except (TypeError, ValueError):
        raise ArgumentError("gains", f"must be (Kp, KI), got {gains!r}") from None
    return (kp, ki)


__all__ = [
    "KINDS",
    "Envelope",
    "HipForceEnvelope",
    "MismatchEnvelope",
    "PushEnvelope",
    "Runner",
    "SpeedRange",
    "envelope",
    "envelope_line",
    "envelope_summary",
    "hip_force",
    "mismatch",
    "monte_carlo",
    "predicted_speed_band",
    "push",
    "speed_range",
    "wilson_interval",
]
