"""`rabbit-drake design`: a gait, or a family of gaits, by optimisation (`gait_design`, `family`)."""

from __future__ import annotations

import json

from .common import (
    PARAMS_HELP,
    CliError,
    check_output_dir,
    check_output_file,
    keeps_on_interrupt,
    resolve_params,
    workers_pool,
)


def add_parser(sub) -> None:
    from ..gait_design import COSTS

    p = sub.add_parser(
        "design",
        help="design a gait (or a family of gaits) by optimisation (SNOPT)",
        description=(
            "Design a gait by optimisation. By default the optimiser starts from the shipped gaits of "
            "the same robot (interpolated between the two that bracket the speed, or the nearest one "
            "moved along its delta_alpha) and continues in speed from the nearest one when that fails; "
            "a speed without a feasible gait ends with the constraint that binds."
        ),
    )
    p.add_argument("--speed", type=float, help="average walking rate of one gait, m/s (with --out)")
    p.add_argument(
        "--speeds",
        metavar="A:B:STEP",
        help="a family: one gait per speed, A to B m/s in steps of STEP, or V1,V2,... (with --out-dir)",
    )
    p.add_argument("--params", default="wgk2003", help=PARAMS_HELP)
    p.add_argument(
        "--scheduler",
        default="serial",
        help="where a family's speeds are designed: serial (default), processes, dask-local or tcp://HOST:PORT",
    )
    p.add_argument("--workers", type=int, help="worker processes for a family (default: all cores)")
    p.add_argument("--order", type=int, default=6, help="Bezier order M (default 6)")
    p.add_argument(
        "--cost",
        choices=list(COSTS),
        default="torque",
        help="; ".join(f"{k}: {v}" for k, v in COSTS.items()) + " (default torque)",
    )
    p.add_argument(
        "--seed",
        action="append",
        metavar="GAIT",
        help="also start from this gait (a shipped name or a gait file, e.g. designed before); repeatable",
    )
    p.add_argument(
        "--cold", action="store_true", help="start from the documented posture guess only (no warm start)"
    )
    p.add_argument("--out", help="gait JSON file to write (with --speed)")
    p.add_argument(
        "--out-dir",
        help="directory for a family: one gait file per speed, summary.txt/.csv/.json and family.png",
    )
    p.add_argument("--name", help="gait name (default: the file name)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--json", action="store_true", help="print the report (or the family's summary) as JSON")
    p.set_defaults(func=run)


def _design_spec(args, speed: float):
    from ..gait_design import DesignSpec

    return DesignSpec(speed=speed, params=resolve_params(args.params), order=args.order, cost=args.cost)


def _design_seeds(args):
    """None (the shipped gaits), [] for --cold, or the shipped gaits plus every --seed."""
    from ..gaits import load_gait, seed_gaits

    if args.cold:
        if args.seed:
            raise CliError("--cold starts from the posture guess only; it cannot take --seed")
        return []
    if not args.seed:
        return None
    return seed_gaits() + [load_gait(g) for g in args.seed]


def run(args) -> int:
    from ..gait_design import design_gait, design_speed, print_progress

    if (args.speed is None) == (args.speeds is None):
        raise CliError(
            "give either --speed V (one gait, with --out) or --speeds A:B:STEP (a family, with --out-dir)"
        )
    workers = workers_pool(args)  # --scheduler and --workers checked before any work
    if args.speeds is not None:
        return _design_family(args, workers)
    if args.out is None or args.out_dir is not None:
        raise CliError("--speed designs one gait: give --out FILE (--out-dir is for --speeds)")
    out = check_output_file("--out", args.out)
    spec = _design_spec(args, args.speed)
    seeds = _design_seeds(args)
    progress = None if args.quiet else print_progress
    name = args.name or out.stem
    with keeps_on_interrupt(f"the SNOPT solve was stopped; {out} not written"):
        if seeds == []:
            result = design_gait(spec, name=name, progress=progress)
        else:
            result = design_speed(spec, seeds, name=name, progress=progress)
    result.gait.save(out)
    r = result.report
    if args.json:
        print(json.dumps({"file": str(out), "wall_time_s": result.wall_time, **r}, indent=2))
    else:
        print(
            f"wrote {out}: rate {r['rate']:.4f} m/s, "
            f"step {r['step_length']:.4f} m in {r['step_time']:.4f} s, "
            f"delta_zero^2 {r['delta_zero_sq']:.4f}, peak torque {r['peak_torque']:.1f} N m, "
            f"min F_N {r['min_normal_force']:.1f} N, max F_T/F_N {r['max_friction_ratio']:.3f}, "
            f"{spec.cost} cost {r['design']['cost_value']:.4g} "
            f"({result.wall_time:.1f} s, {r['design'].get('route', 'cold start from the posture guess')})"
        )
    return 0


def _design_family(args, workers) -> int:
    from ..family import design_family_into
    from ..gait_design import parse_speeds, print_progress

    if args.out_dir is None or args.out is not None:
        raise CliError("--speeds designs a family: give --out-dir DIR (--out is for --speed)")
    if args.name is not None:
        raise CliError("--name names one gait; a family's gaits are named PARAMS-SPEED")
    speeds = parse_speeds(args.speeds)
    spec = _design_spec(args, speeds[0])
    seeds = _design_seeds(args)
    out = check_output_dir("--out-dir", args.out_dir)
    progress = None if args.quiet else print_progress
    with keeps_on_interrupt(f"the designs were stopped; nothing written in {out}"), workers:
        family = design_family_into(out, speeds, spec, seeds, progress=progress, workers=workers)
    if args.json:
        print(json.dumps(family.to_json(), indent=2))
    else:
        print(family.table())
        print(f"wrote {out / 'summary.txt'}, summary.csv, summary.json and {family.figure.name} in {out}")
    return 0 if family.designed_all else 1
