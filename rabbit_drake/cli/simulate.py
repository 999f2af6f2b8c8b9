"""`rabbit-drake simulate`: walk a gait in closed loop (`scenario.run_scenario`), one row per step."""

from __future__ import annotations

import json
from pathlib import Path

from .common import JSON_HELP, CliError, check_output_file
from .run_options import (
    MESHCAT_HELP,
    add_run_options,
    build_run,
    failed,
    live_view,
    run_with_progress,
    status_line,
)

STEP_COLUMNS = (
    ("step", "{:>5d}", "step"),
    ("t_impact", "{:>9.4f}", "t_imp s"),
    ("step_length", "{:>9.4f}", "length m"),
    ("step_time", "{:>9.4f}", "time s"),
    ("rate", "{:>9.4f}", "rate m/s"),
    ("peak_torque", "{:>9.2f}", "peak Nm"),
    ("min_normal_force", "{:>9.1f}", "min FN N"),
    ("max_friction_ratio", "{:>9.3f}", "FT/FN"),
)


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="walk a gait in closed loop and print one row per step")
    add_run_options(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument(
        "--trajectory",
        metavar="FILE",
        help="write the whole time series (t, q, q', u, y, y', w, stance foot, ground force, step) to "
        "FILE: .csv (a plain table; units and metadata in FILE.json beside it), .npz or .parquet (units "
        "and metadata in the file; Parquet needs pyarrow)",
    )
    p.add_argument("--meshcat", action="store_true", help=MESHCAT_HELP)
    p.set_defaults(func=run)


def check_trajectory_file(path) -> Path:
    """--trajectory: a writable file of a known format (pyarrow present for Parquet), and for CSV its
    sidecar JSON of units and metadata, before the work."""
    from ..trajectory import TrajectoryFormatError, sidecar_path, trajectory_format

    try:
        kind = trajectory_format(path)
    except TrajectoryFormatError as err:
        raise CliError(f"--trajectory {err}") from None
    if kind == "csv":
        check_output_file("--trajectory", sidecar_path(path))
    return check_output_file("--trajectory", path)


def print_steps(result, pi: bool) -> None:
    cols = list(STEP_COLUMNS)
    header = "".join(f"{h:>9}" if i else f"{h:>5}" for i, (_, _, h) in enumerate(cols))
    if pi:
        header += f"{'eta* m/s':>10}{'w':>9}{'e':>9}"
    print(header)
    for s in result.steps:
        d = s.to_dict()
        line = "".join(fmt.format(d[k]) for k, fmt, _ in cols)
        if pi:
            sp = "-" if d["setpoint"] is None else f"{d['setpoint']:.4f}"
            line += f"{sp:>10}{d['w']:>9.4f}{d['e']:>9.4f}"
        print(line)
    print(f"status: {status_line(result)}")
    stats = result.stats
    evaluations = stats.get("derivative_evaluations")
    work = "" if evaluations is None else f", {evaluations} derivative evaluations"
    print(f"integrated with {stats['integrator']} at accuracy {stats['accuracy']:g}{work}")


def run(args) -> int:
    if args.trajectory is not None:
        check_trajectory_file(args.trajectory)
    scenario = build_run(args)
    run = run_with_progress(
        args, scenario, trajectory=args.trajectory is not None, meshcat=live_view(args, "simulate")
    )
    written = run.write_trajectory(args.trajectory) if args.trajectory is not None else None
    csv = args.trajectory is not None and Path(args.trajectory).suffix.lower() == ".csv"
    if args.json:
        data = {"scenario": scenario.to_dict(), **run.walk.to_dict()}
        if written is not None:
            data["trajectory"] = {"file": str(args.trajectory), "samples": len(written)}
            if csv:
                from ..trajectory import sidecar_path

                data["trajectory"]["units_and_metadata"] = str(sidecar_path(args.trajectory))
        print(json.dumps(data, indent=2))
    else:
        print_steps(run.walk, scenario.has_pi)
        if written is not None:
            from ..trajectory import sidecar_path

            if csv:
                where = f"units and metadata in {sidecar_path(args.trajectory)} beside it"
            else:
                where = "columns, units and metadata in the file"
            print(f"wrote {args.trajectory}: {len(written)} samples ({where})")
    return failed(run.walk)
