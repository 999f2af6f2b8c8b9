"""Sweeps: many Scenarios on a laptop's cores or a Dask cluster, giving the same rows whichever.

A worker receives plain data (a Scenario as a dict), builds its own diagram and returns plain
data (one row of figures and the run's per-step table). Every number of a run comes from its
Scenario (noise from its `seed`), so rows do not depend on where or in which order they ran. The
runs go to `parallel.Workers` (its schedulers: serial, processes, dask-local, tcp://HOST:PORT).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .files import Interrupted, read_json, replacing
from .parallel import SCHEDULERS, Workers, check_scheduler, check_workers  # noqa: F401 - as before
from .progress import ProgressBar
from .provenance import FIELDS as PROVENANCE_FIELDS
from .provenance import provenance
from .scenario import (
    Scenario,
    ScenarioError,
    check_field,
    check_needs,
    field_names,
    gait_data,
    run_scenario,
    scenario_gait,
)

SWEEP_FORMAT = "rabbit-drake-sweep"
SWEEP_VERSION = 1
# The most runs a sweep takes: it keeps every run's Scenario, row and steps in memory (about 1.2 kB
# and 13 kB for a run of 10 steps), so 100000 runs of 10 steps hold some 1.4 GB. Split larger sweeps.
MAX_RUNS = 100_000
# Above these the CLI asks for --yes: more runs than one would start by mistake, or an estimated
# wall time (`SweepSpec.estimated_cpu_seconds` over the workers) above 10 minutes.
ASK_ABOVE_RUNS = 1000
ASK_ABOVE_SECONDS = 600.0
# CPU seconds per simulated step of each kind of run, the best of 3 runs of 10 steps measured by
# benchmarks/step_seconds.py (which prints this line); a digital controller's cost scales with its
# sampling rate. A busy machine takes longer.
SECONDS_PER_STEP = {
    "rigid pd": 0.0113,
    "rigid finite-time": 0.0561,
    "rigid digital 1 ms": 0.1105,
    "compliant": 0.0769,
    "compliant digital 1 ms": 0.1603,
}
SECONDS_PER_STEP_MEASURED = (
    "benchmarks/step_seconds.py on a 2-core x86_64 machine shared with other work (load 1.5), 2026-12-24"
)
COST_FIELDS = ("steps", "ground", "stabiliser", "control_period")  # what decides a run's cost
ROW_FIGURES = (
    "status",
    "reason",
    "steps_walked",
    "steady_rate",
    "final_rate",
    "last_rate_min",
    "last_rate_max",
    "peak_torque",
    "min_normal_force",
    "max_friction_ratio",
    "saturated_time",
    "duration",
    "integrator_used",
    "accuracy_used",
)
STEP_COLUMNS = (
    "step",
    "t_impact",
    "step_length",
    "step_time",
    "rate",
    "peak_torque",
    "min_normal_force",
    "max_friction_ratio",
    "saturated_time",
    "setpoint",
    "w",
    "e",
)


@dataclass(frozen=True)
class SweepSpec:
    """A base Scenario and its variations: a grid (every combination of the listed values), and
    `samples` random draws of fields uniformly in [low, high], seeded by `seed` (draw i uses
    ``numpy.random.default_rng((seed, i))``). With both, every grid point gets every draw. A random
    integer field (such as ``seed``, the noise seed) is drawn as an integer in [low, high].

    :raises ValueError: a base that is not a Scenario, an unknown field in ``grid`` or ``random``, an
        empty grid, a random range that is not finite low <= high, or bad ``samples`` / ``seed``.
    """

    base: Scenario
    grid: tuple[tuple[str, tuple], ...] = ()
    random: tuple[tuple[str, float, float], ...] = ()
    samples: int = 0
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.base, Scenario):
            raise ValueError(f"sweep base must be a Scenario, got {type(self.base).__name__}")
        names = set(field_names())
        grid = self.grid.items() if isinstance(self.grid, dict) else self.grid
        object.__setattr__(self, "grid", tuple((str(k), tuple(v)) for k, v in grid))
        random = (
            self.random.items() if isinstance(self.random, dict) else ((r[0], r[1:]) for r in self.random)
        )
        try:
            random = tuple((str(k), float(lo), float(hi)) for k, (lo, hi) in random)
        except (TypeError, ValueError):
            raise ValueError("sweep random fields need [low, high] pairs of numbers") from None
        object.__setattr__(self, "random", random)
        for name, values in self.grid:
            if name not in names:
                raise ValueError(f"sweep grid: unknown scenario field {name!r}; valid: {sorted(names)}")
            if not values:
                raise ValueError(f"sweep grid: {name} has no values")
        for name, lo, hi in self.random:
            if name not in names:
                raise ValueError(f"sweep random: unknown scenario field {name!r}; valid: {sorted(names)}")
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"sweep random: {name} needs finite low <= high, got [{lo}, {hi}]")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise ValueError(f"sweep samples must be an integer >= 0, got {self.samples!r}")
        if self.random and self.samples == 0:
            raise ValueError("sweep random fields need samples >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"sweep seed must be an integer >= 0, got {self.seed!r}")
        self._check_values()

    def _check_values(self) -> None:
        """Every value of the grid and both ends of every random range, each as a Scenario checks its
        field (`scenario.check_field`), for every gait of the sweep: the sweep's mistakes before any
        run, with where they are. (Fields that conflict, such as kp without ki, are found when the
        runs are built, also before any run.)"""
        grid = dict(self.grid)
        gaits = []
        for i, gait in enumerate(grid.get("gait", ())):
            try:
                gaits.append(scenario_gait(gait))  # a Gait's JSON object read once, as a Gait
            except ScenarioError as err:
                raise ValueError(f"sweep grid gait[{i}]: {err.why}") from None
        if "gait" in grid:
            object.__setattr__(
                self, "grid", tuple((k, tuple(gaits) if k == "gait" else v) for k, v in self.grid)
            )
        gaits = gaits or (self.base.gait,)
        integer = {f.name for f in dataclasses.fields(Scenario) if f.type in ("int", int)}

        def check(where, name, value):
            for gait in gaits:
                try:
                    check_field(name, value, gait)
                except ScenarioError as err:
                    raise ValueError(f"sweep {where}: {err.why}") from None

        for name, values in self.grid:
            if name != "gait":
                for i, value in enumerate(values):
                    check(f"grid {name}[{i}]", name, value)
        for name, lo, hi in self.random:
            for end, value in (("low", lo), ("high", hi)):
                check(f"random {name} {end}", name, int(value) if name in integer else value)

    def size(self) -> int:
        """The number of runs, counted without building them (a grid's combinations times the draws)."""
        return math.prod(len(values) for _, values in self.grid) * (self.samples if self.random else 1)

    def estimated_cpu_seconds(self, seconds_per_step: dict | None = None) -> float:
        """An estimate of the CPU time of all the runs: steps times the seconds per step of each run's
        kind (`SECONDS_PER_STEP`: rigid or compliant ground, stabiliser, digital controller), from the
        fields that decide the cost (`COST_FIELDS`) without building the runs. A random range counts
        as five points across it. Only an estimate: gaits walk different steps, and a busy machine
        takes longer."""
        per_step = SECONDS_PER_STEP if seconds_per_step is None else seconds_per_step
        grid, random = dict(self.grid), {name: (lo, hi) for name, lo, hi in self.random}
        choices = []
        for name in COST_FIELDS:
            if name in grid:
                choices.append(grid[name])
            elif name in random:
                choices.append(list(np.linspace(*random[name], 5)))
            else:
                choices.append([getattr(self.base, name)])
        costs = [
            steps * _step_seconds(ground, stabiliser, period, per_step)
            for steps, ground, stabiliser, period in itertools.product(*choices)
        ]
        return self.size() * sum(costs) / len(costs)

    def estimate(self, scheduler: str = "processes", workers: int | None = None) -> SweepEstimate:
        """How large the sweep is and how long it would take where it would run (`SweepEstimate`),
        without building its runs."""
        scheduler = check_scheduler(scheduler)
        if workers is not None:
            check_workers(workers)
        runs = self.size()
        shape = " x ".join(
            [f"{len(v)} {k}" for k, v in self.grid] + ([f"{self.samples} draws"] if self.random else [])
        )
        cpu = self.estimated_cpu_seconds() if runs <= MAX_RUNS else float("nan")
        if scheduler == "serial" or workers == 1:
            parallel, where = 1, "in one process"
        elif scheduler.startswith("tcp://"):
            parallel, where = 1, "of CPU (divided among the cluster's workers)"
        else:
            parallel = min(workers or os.cpu_count() or 1, max(runs, 1))
            where = f"on {parallel} worker processes"
        return SweepEstimate(runs, shape, cpu, parallel, where)

    def scenarios(self) -> list[Scenario]:
        """Every run of the sweep, in a fixed order (grid in the order given, then the draws)."""
        if self.size() > MAX_RUNS:
            raise ValueError(
                f"sweep of {self.size()} runs: a sweep keeps every run in memory and takes at most "
                f"{MAX_RUNS}; split it into smaller sweeps"
            )
        points = [
            dict(zip([k for k, _ in self.grid], combo))
            for combo in itertools.product(*[v for _, v in self.grid])
        ]
        integer = {f.name for f in dataclasses.fields(Scenario) if f.type in ("int", int)}
        draws = [{}]
        if self.random:
            draws = []
            for i in range(self.samples):
                rng = np.random.default_rng((self.seed, i))
                draw = {}
                for name, lo, hi in self.random:
                    draw[name] = (
                        int(rng.integers(int(lo), int(hi) + 1))
                        if name in integer
                        else float(rng.uniform(lo, hi))
                    )
                draws.append(draw)
        return [self.base.replace(**point, **draw) for point in points for draw in draws]

    def to_json(self) -> dict:
        return {
            "format": SWEEP_FORMAT,
            "version": SWEEP_VERSION,
            "base": self.base.to_dict(),
            "grid": {k: [gait_data(g) for g in v] if k == "gait" else list(v) for k, v in self.grid},
            "random": {k: [lo, hi] for k, lo, hi in self.random},
            "samples": self.samples,
            "seed": self.seed,
        }

    @classmethod
    def from_json(cls, data, source: str = "sweep") -> SweepSpec:
        if not isinstance(data, dict) or data.get("format") != SWEEP_FORMAT:
            raise ValueError(f"{source}: not a rabbit-drake sweep (format {SWEEP_FORMAT!r} expected)")
        if data.get("version") != SWEEP_VERSION:
            raise ValueError(
                f"{source}: unsupported sweep version {data.get('version')!r}; this package reads 1"
            )
        unknown = set(data) - {"format", "version", "base", "grid", "random", "samples", "seed"}
        if unknown:
            raise ValueError(f"{source}: unknown sweep fields {sorted(unknown)}")
        base = data.get("base", {})
        if not isinstance(base, dict):
            raise ValueError(f"{source}: base must be an object of scenario fields")
        try:
            scenario = Scenario.from_json(
                {"format": "rabbit-drake-scenario", "version": 1, **base}, "base", needs=False
            )
            grid = data.get("grid", {})
            random = data.get("random", {})
            if not isinstance(grid, dict) or not all(isinstance(v, list) for v in grid.values()):
                raise ValueError("grid must map scenario fields to lists of values")
            if not isinstance(random, dict) or not all(
                isinstance(v, list) and len(v) == 2 for v in random.values()
            ):
                raise ValueError("random must map scenario fields to [low, high]")
            try:  # a field of the base or one varied that does nothing without another
                check_needs(base, set(grid) | set(random))
            except ScenarioError as err:
                where = ", ".join(
                    f"{'grid' if f in grid else 'random' if f in random else 'base'} {f}" for f in err.fields
                )
                raise ValueError(f"{where}: {err.why}") from None
            return cls(scenario, grid, random, data.get("samples", 0), data.get("seed", 0))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{source}: {err}") from None

    @classmethod
    def load(cls, path) -> SweepSpec:
        return cls.from_json(read_json(path, "sweep"), str(path))


@dataclass(frozen=True)
class SweepEstimate:
    """A sweep's size and its estimated time (`SweepSpec.estimate`): `runs`, the `shape` of its grid
    and draws ("10 seed x 2 stabiliser"), its CPU seconds (`SweepSpec.estimated_cpu_seconds`; NaN
    for a sweep too large to hold), the `workers` sharing them and `where` they run, in words."""

    runs: int
    shape: str
    cpu_seconds: float
    workers: int
    where: str

    @property
    def seconds(self) -> float:
        """The estimated wall time: the CPU seconds over the workers."""
        return self.cpu_seconds / self.workers

    @property
    def too_large(self) -> bool:
        """More runs than a sweep holds (`MAX_RUNS`)."""
        return self.runs > MAX_RUNS

    @property
    def needs_confirmation(self) -> bool:
        """More than ASK_ABOVE_RUNS runs or ASK_ABOVE_SECONDS estimated: one to confirm first."""
        return self.runs > ASK_ABOVE_RUNS or self.seconds > ASK_ABOVE_SECONDS


def _step_seconds(ground, stabiliser, control_period, per_step: dict) -> float:
    """CPU seconds per step of a run of this kind (`SECONDS_PER_STEP`)."""
    compliant = ground == "compliant"
    continuous = per_step["compliant" if compliant else f"rigid {stabiliser}"]
    if control_period is None:
        return continuous
    digital = per_step["compliant digital 1 ms" if compliant else "rigid digital 1 ms"]
    return max(continuous, digital * 1e-3 / control_period)


def run_one(scenario: dict) -> tuple[dict, list[dict]]:
    """One run, plain data in and out (what a worker does): its row and its per-step rows."""
    s = Scenario(**scenario)
    try:
        run = run_scenario(s)
        summary = run.summary()
        steps = [{k: getattr(step, k) for k in STEP_COLUMNS} for step in run.walk.steps]
    except ValueError as err:  # a scenario the package refuses (e.g. no periodic orbit)
        summary = {k: None for k in ROW_FIGURES}
        summary.update(status="invalid_scenario", reason=str(err), steps_walked=0)
        steps = []
    key = s.key()
    row = {"run_id": key, **s.to_row(), **{k: summary[k] for k in ROW_FIGURES}}
    row.update(provenance(s.seed))  # the versions of the process that ran it; its seed is the row's
    return row, [{"run_id": key, **step} for step in steps]


@dataclass(frozen=True)
class SweepResult:
    """A sweep's runs: one row per Scenario (its fields, its figures `ROW_FIGURES` and its provenance)
    and the per-step table (`STEP_COLUMNS`); `out` and `steps_out`, the tables `sweep_to_file` wrote."""

    rows: list[dict]
    steps: list[dict]
    out: Path | None = None
    steps_out: Path | None = None

    def by_id(self) -> dict:
        return {r["run_id"]: r for r in self.rows}

    @property
    def statuses(self) -> dict[str, int]:
        """How many runs ended with each status, by status."""
        counts: dict[str, int] = {}
        for row in self.rows:
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        return counts

    def to_json(self) -> dict:
        """{"runs", "statuses"} and, when written, the tables' files {"out", "steps"}
        (`rabbit-drake sweep --json`)."""
        out = {"runs": len(self.rows), "statuses": self.statuses}
        if self.out is not None:
            out.update(out=str(self.out), steps=str(self.steps_out))
        return out


def run_sweep(
    scenarios: Iterable[Scenario],
    *,
    scheduler: str = "processes",
    workers: int | None = None,
    progress: bool = True,
    done: dict | None = None,
    on_result: Callable[[dict, list[dict]], None] | None = None,
    pool: Workers | None = None,
) -> SweepResult:
    """Run every Scenario; one row per Scenario in the order given (identical whichever scheduler
    ran them; a Scenario given twice runs once).

    `done` maps run ids already computed to (row, steps): those are not run again (a rerun of a
    sweep into an existing output skips what it has). `on_result(row, steps)` is called as each
    run finishes (in completion order), e.g. to save partial results. `pool`: `Workers` to use
    (and keep) instead of starting `scheduler` with `workers` for this sweep alone.

    :raises ValueError: an item of `scenarios` is not a Scenario.
    :raises ArgumentError: `scheduler` or `workers` is not valid (`parallel.Workers`).
    """
    scenarios = list(scenarios)
    for s in scenarios:
        if not isinstance(s, Scenario):
            raise ValueError(f"run_sweep takes Scenarios, got {type(s).__name__}")
    own = pool is None
    pool = Workers(scheduler, workers) if own else pool
    done = dict(done or {})
    keys = [s.key() for s in scenarios]
    todo = {}
    for s, key in zip(scenarios, keys):
        if key not in done and key not in todo:
            todo[key] = s.to_dict()
    results = dict(done)
    bar = ProgressBar(len(todo), "runs", enabled=progress and bool(todo))

    def finished(key, value):
        results[key] = value
        bar.update(bar.done + 1)
        if on_result is not None:
            on_result(*value)

    try:
        pool.run(run_one, todo, finished)
    finally:
        bar.close()
        if own:
            pool.close()
    # One row per scenario given (a scenario given twice ran once and has its row twice); the
    # per-step table has each run once.
    rows, steps, seen = [], [], set()
    for key in keys:
        row, run_steps = results[key]
        rows.append(row)
        if key not in seen:
            seen.add(key)
            steps.extend(run_steps)
    return SweepResult(rows, steps)


# ------------------------------------------------------------------ tables on disk
def steps_path(path) -> Path:
    """The per-step table beside a runs table: runs.parquet -> runs.steps.parquet."""
    path = Path(path)
    return path.with_name(f"{path.stem}.steps{path.suffix}")


def journal_path(path) -> Path:
    """Where a sweep into `path` keeps each run as it finishes: runs.parquet -> runs.parquet.journal.jsonl."""
    path = Path(path)
    return path.with_name(f"{path.name}.journal.jsonl")


def sweep_hash(sweep) -> str:
    """The identity of a sweep, kept in its table's `sweep_hash` column: the hash of a SweepSpec's
    canonical JSON, or of the set of run ids of a list of Scenarios."""
    if isinstance(sweep, SweepSpec):
        data = sweep.to_json()
    else:
        data = {"runs": sorted({s.key() for s in sweep})}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def check_table_path(path) -> Path:
    """`path` as a Path if a sweep's table can be written there (.parquet, with pyarrow, or .csv), else
    ArgumentError (argument ``out``)."""
    path = Path(path)
    if path.suffix not in (".parquet", ".csv"):
        raise ArgumentError("out", f"{path}: give a .parquet or .csv file")
    if path.suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ArgumentError(
                "out", f"{path}: Parquet needs pyarrow: pip install 'rabbit-drake[parquet]', or use .csv"
            ) from None
    return path


def write_table(path, records: list[dict], columns: list[str]) -> Path:
    """Records as a Parquet or CSV table (by the file's extension), columns in the given order; the
    file is whole or as it was (`files.replacing`)."""
    path = check_table_path(path)
    with replacing(path) as tmp:
        if path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            data = {c: [r.get(c) for r in records] for c in columns}
            pq.write_table(pa.table(data), tmp)
        else:
            import csv

            with tmp.open("w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=columns)
                writer.writeheader()
                for r in records:
                    writer.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})
    return path


# Identifiers (hex digits): text in a CSV table even when they read as a number ("1234e567...").
TEXT_COLUMNS = ("run_id", "sweep_hash")


def read_table(path) -> list[dict]:
    """A table written by `write_table`, as records (CSV values parsed back to numbers and None)."""
    path = check_table_path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    import csv

    def value(text: str):
        if text == "":
            return None
        for kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        return text

    with path.open(newline="") as f:
        return [
            {k: (v or None) if k in TEXT_COLUMNS else value(v) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


# The provenance of each row (`provenance.provenance`; its seed is the run's `seed` column).
PROVENANCE_COLUMNS = tuple(name for name in PROVENANCE_FIELDS if name != "seed")
ROW_COLUMNS = ["run_id", *field_names(), *ROW_FIGURES, *PROVENANCE_COLUMNS, "sweep_hash"]
STEP_TABLE_COLUMNS = ["run_id", *STEP_COLUMNS]


def _another_sweep(where: Path, what: str, out: Path) -> ValueError:
    return ValueError(f"{where} holds {what}: give another --out (nothing was run; {out.name} is unchanged)")


def _runs_kept(out: Path, tag: str, ids: set) -> dict:
    """run id -> (row, steps) of the runs of sweep `tag` (run ids `ids`) in `out`, its per-step table
    and its journal; ValueError if any of them holds a row of another sweep (rows without a hash,
    from an earlier version, are this sweep's if their run ids are among its runs)."""
    runs = {}
    table, steps = out, steps_path(out)
    rows = read_table(table) if table.exists() else []
    if rows and "run_id" not in rows[0]:
        raise ValueError(f"{table} is not a sweep's table (no run_id column): give another --out")
    for row in rows:
        other = row.get("sweep_hash")
        if other is not None and other != tag:
            what = f"the rows of another sweep (sweep_hash {other}; this one's is {tag})"
            raise _another_sweep(table, what, out)
    strangers = [row for row in rows if row["run_id"] not in ids]
    if strangers:
        raise _another_sweep(
            table,
            f"rows of another sweep (written without a sweep_hash; {len(strangers)} of its {len(rows)} runs "
            f"are not runs of this sweep, {tag})",
            out,
        )
    step_rows = read_table(steps) if steps.exists() else []
    if any(step.get("run_id") not in ids for step in step_rows):
        raise _another_sweep(steps, f"steps of runs that are not this sweep's ({tag})", out)
    by_run = {}
    for step in step_rows:
        by_run.setdefault(step["run_id"], []).append(step)
    for row in rows:
        runs[row["run_id"]] = (row, by_run.get(row["run_id"], []))
    journal = journal_path(out)
    if journal.exists():
        lines = journal.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            try:
                entry = json.loads(line)
                other, row, run_steps = entry["sweep_hash"], entry["row"], entry["steps"]
                if not (isinstance(row, dict) and isinstance(run_steps, list)):
                    raise TypeError
            except (ValueError, KeyError, TypeError):
                if i == len(lines) - 1:
                    break  # the line a killed sweep was writing: that run runs again
                raise ValueError(f"{journal}: line {i + 1} is not a run of a sweep; remove it") from None
            if other != tag or row.get("run_id") not in ids:
                raise _another_sweep(
                    journal, f"runs of another sweep (sweep_hash {other}; this one's is {tag})", out
                )
            runs[row["run_id"]] = (row, run_steps)
    return runs


def _write_sweep(out: Path, tag: str, order: list, runs: dict) -> None:
    """The runs done (run id -> (row, steps)), in the sweep's order, as `out` and its per-step table."""
    keys = [key for key in order if key in runs]
    write_table(out, [{**runs[key][0], "sweep_hash": tag} for key in keys], ROW_COLUMNS)
    write_table(steps_path(out), [step for key in keys for step in runs[key][1]], STEP_TABLE_COLUMNS)


def _merge_interrupted(out: Path, tag: str, order: list) -> str:
    """The journal of an interrupted sweep merged into its tables; what they now keep, in words."""
    journal = journal_path(out)
    again = "run the same command again to resume"
    try:
        runs = _runs_kept(out, tag, set(order))
        if journal.exists():
            _write_sweep(out, tag, order, runs)
            journal.unlink()
    except KeyboardInterrupt:  # a second Ctrl-C: the journal still has every finished run
        return f"the finished runs are kept in {journal}; {again}"
    kept = sum(key in runs for key in order)
    if not kept:
        return "no run had finished; nothing written"
    return f"{kept} of {len(order)} runs kept in {out}; {again}"


def sweep_to_file(
    spec_or_scenarios, out, *, scheduler="processes", workers=None, progress=True
) -> SweepResult:
    """Run a sweep into `out` (.parquet or .csv) and its per-step table; skip runs already there.

    Each run is appended to a journal beside `out` (`journal_path`, one JSON line of its row and
    steps) as it finishes, since Parquet cannot append; the journal is merged into the tables at
    the end, on a Ctrl-C (`files.Interrupted` then says how many runs were kept) and by the next
    call (after a kill), and removed once merged. Every row carries the sweep's `sweep_hash`: a
    table or journal of another sweep is refused with a ValueError and left as it is.
    """
    out = check_table_path(out)
    scenarios = (
        spec_or_scenarios.scenarios() if isinstance(spec_or_scenarios, SweepSpec) else list(spec_or_scenarios)
    )
    tag = sweep_hash(spec_or_scenarios if isinstance(spec_or_scenarios, SweepSpec) else scenarios)
    order = list(dict.fromkeys(s.key() for s in scenarios))
    ids = set(order)
    journal = journal_path(out)
    done = _runs_kept(out, tag, ids)

    def keep(row, steps):
        with journal.open("a", encoding="utf-8") as f:
            f.write(json.dumps({"sweep_hash": tag, "row": row, "steps": steps}) + "\n")

    try:
        if journal.exists():  # left by a sweep that was killed: its runs go into the tables first
            _write_sweep(out, tag, order, done)
            journal.unlink()
        result = run_sweep(
            scenarios, scheduler=scheduler, workers=workers, progress=progress, done=done, on_result=keep
        )
        rows = [{**row, "sweep_hash": tag} for row in {row["run_id"]: row for row in result.rows}.values()]
        result = SweepResult(rows, result.steps, out, steps_path(out))
        write_table(out, result.rows, ROW_COLUMNS)
        write_table(steps_path(out), result.steps, STEP_TABLE_COLUMNS)
        journal.unlink(missing_ok=True)
    except KeyboardInterrupt:
        raise Interrupted(_merge_interrupted(out, tag, order)) from None
    return result


__all__ = [
    "MAX_RUNS",
    "SECONDS_PER_STEP",
    "SweepEstimate",
    "SweepResult",
    "SweepSpec",
    "Workers",
    "check_table_path",
    "check_workers",
    "journal_path",
    "read_table",
    "run_one",
    "run_sweep",
    "steps_path",
    "sweep_hash",
    "sweep_to_file",
    "write_table",
]
