"""`rabbit-drake reproduce`: the paper's experiments with and without PI, figures and report."""

from __future__ import annotations

from .common import check_output_dir, keeps_on_interrupt, workers_pool


def add_parser(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="run the paper's experiments with and without PI; figures and report"
    )
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument(
        "--ideal-only",
        action="store_true",
        help="skip the digital-controller (realistic) run of each experiment",
    )
    p.add_argument(
        "--beyond",
        action="store_true",
        help="add the four robustness envelopes of wgk2003-0.50 (speed range, hip force, mismatch, push)",
    )
    p.add_argument(
        "--scheduler",
        default="processes",
        help="where the walks and the envelopes' runs go (see `sweep --help`)",
    )
    p.add_argument("--workers", type=int, help="number of worker processes (default: all cores)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..reproduce import reproduce

    workers = workers_pool(args)
    out = check_output_dir("--out", args.out)
    stopped = f"the experiments were stopped; {out / 'report.json'} and report.md not written"
    with keeps_on_interrupt(f"{stopped}; run the same command again"), workers:
        report = reproduce(
            out,
            progress=lambda m: print(m, flush=True),
            realistic=not args.ideal_only,
            beyond=args.beyond,
            workers=workers,
        )
    print(f"report: {out / 'report.md'}")
    return 0 if report.experiments else 1
