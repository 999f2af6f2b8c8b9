"""`rabbit-drake sweep`: many scenarios on this machine's cores or a Dask cluster (`sweep.sweep_to_file`)."""

from __future__ import annotations

import json
import os

from .common import JSON_HELP, SCHEDULERS_HELP, CliError, check_output_file


def add_parser(sub) -> None:
    from ..sweep import ASK_ABOVE_RUNS, ASK_ABOVE_SECONDS

    p = sub.add_parser("sweep", help="run a sweep of scenarios on this machine's cores or a Dask cluster")
    p.add_argument("spec", help="sweep JSON file: a base scenario plus grid and random variations")
    p.add_argument(
        "--out",
        required=True,
        help="table of runs to write, .parquet or .csv (runs already in it are skipped)",
    )
    p.add_argument("--scheduler", default="processes", help=f"where the runs go: {SCHEDULERS_HELP}")
    p.add_argument("--workers", type=int, help="number of worker processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--yes",
        action="store_true",
        help=f"run a sweep of more than {ASK_ABOVE_RUNS} runs or an estimated {ASK_ABOVE_SECONDS / 60:g} "
        "minutes (refused without it)",
    )
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=run)


def _duration(seconds: float) -> str:
    """'40 s', '12 min', '3.5 h', '2.1 days'."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.2g} {unit}" if seconds < 10 * size else f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def check_sweep_size(args, spec) -> None:
    """Refuse, before building its runs, a sweep too large to hold (`sweep.MAX_RUNS`), and without
    --yes one of more than ASK_ABOVE_RUNS runs or an estimated ASK_ABOVE_SECONDS (`SweepSpec.estimate`:
    the CPU seconds per step measured by benchmarks/step_seconds.py, over the workers)."""
    from ..sweep import ASK_ABOVE_RUNS, ASK_ABOVE_SECONDS, MAX_RUNS, SECONDS_PER_STEP_MEASURED

    estimate = spec.estimate(args.scheduler, args.workers)
    runs, shape = estimate.runs, estimate.shape
    if estimate.too_large:
        raise CliError(
            f"{args.spec}: {runs:,} runs ({shape}): a sweep keeps every run in memory and takes at most "
            f"{MAX_RUNS:,}; split it into smaller sweeps"
        )
    if estimate.needs_confirmation and not args.yes:
        about = f"about {_duration(estimate.seconds)} {estimate.where}"
        raise CliError(
            f"{args.spec}: {runs:,} runs ({shape}), {about} (an estimate, from the CPU seconds per step "
            f"measured by {SECONDS_PER_STEP_MEASURED}; this machine's load average is "
            f"{os.getloadavg()[0]:.2f} now, and a busy machine takes longer); give --yes to run more than "
            f"{ASK_ABOVE_RUNS:,} runs or {_duration(ASK_ABOVE_SECONDS)}"
        )


def run(args) -> int:
    from ..sweep import SweepSpec, check_table_path, steps_path, sweep_to_file

    spec = SweepSpec.load(args.spec)
    check_sweep_size(args, spec)
    out = check_output_file("--out", check_table_path(args.out))
    # Each finished run is kept at once; a Ctrl-C says how many (files.Interrupted).
    result = sweep_to_file(spec, out, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        counts = result.statuses
        print(f"{len(result.rows)} runs ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})")
        print(f"wrote {out} and {steps_path(out)}")
    return 0
