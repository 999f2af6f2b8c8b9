"""`rabbit-drake diagram`: Graphviz pictures of the closed loop and its subsystems (`diagrams`)."""

from __future__ import annotations

from .common import check_output_dir, keeps_on_interrupt


def add_parser(sub) -> None:
    p = sub.add_parser("diagram", help="write Graphviz pictures of the closed loop and its subsystems")
    p.add_argument("--out", default="diagrams", help="output directory (default diagrams)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..diagrams import write_diagrams

    out = check_output_dir("--out", args.out)
    with keeps_on_interrupt(f"the diagrams drawn so far are in {out}"):
        files = write_diagrams(out)
    for path in files.dot + files.svg:
        print(f"wrote {path}")
    print(files.message)
    return 0
