"""`rabbit-drake envelope KIND`: a robustness envelope of one gait and one PI (`envelopes.envelope`)."""

from __future__ import annotations

import json

from .common import JSON_HELP, SCHEDULERS_HELP, check_figure_path, keeps_on_interrupt, parsed, workers_pool


def add_parser(sub) -> None:
    p = sub.add_parser("envelope", help="robustness envelopes: speed-range, hip-force, mismatch, push")
    p.add_argument("kind", choices=["speed-range", "hip-force", "mismatch", "push"], help="which envelope")
    p.add_argument("--gait", default="wgk2003-0.50", help="a shipped gait name or a gait JSON file")
    p.add_argument("--gains", metavar="KP,KI", help="PI gains (default: the paper's 5,2)")
    p.add_argument(
        "--samples", type=int, help="the most Monte Carlo draws of the mismatch envelope (default 200)"
    )
    p.add_argument(
        "--precision",
        type=float,
        help="the mismatch envelope draws in batches until the Wilson 95 %% interval of each walking "
        "fraction is within +-PRECISION (default 0.05; 0: every one of --samples)",
    )
    p.add_argument("--figure", help="write the envelope's figure to this image file")
    p.add_argument("--scheduler", default="processes", help=f"where the runs go: {SCHEDULERS_HELP}")
    p.add_argument("--workers", type=int, help="number of worker processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import figures
    from ..envelopes import Runner, envelope
    from ..gaits import load_gait
    from ..supervisor import PiGains

    load_gait(args.gait)
    if args.figure:
        check_figure_path("--figure", args.figure)
    options = {}
    if args.gains is not None:
        options["gains"] = parsed("--gains", PiGains.parse, args.gains)
    if args.samples is not None:
        options["samples"] = args.samples
    if args.precision is not None:
        options["precision"] = args.precision
    workers = workers_pool(args)
    with keeps_on_interrupt("the envelope's runs were stopped; nothing written"), workers:
        result = envelope(
            args.kind, args.gait, runner=Runner(pool=workers, progress=not args.quiet), **options
        )
    if args.figure:
        figures.envelope_figure(args.figure, result)
        result = result.with_figure(args.figure)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
        return 0
    print(result.summary())
    if args.figure:
        print(f"figure: {args.figure}")
    return 0
