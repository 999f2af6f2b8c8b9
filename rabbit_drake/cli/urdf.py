"""`rabbit-drake urdf`: the robot as a planar URDF on standard output (`urdf.to_urdf`)."""

from __future__ import annotations

import sys

from .common import PARAMS_HELP, resolve_params


def add_parser(sub) -> None:
    p = sub.add_parser("urdf", help="write the robot as a planar URDF on standard output")
    p.add_argument("--params", default="wgk2003", help=PARAMS_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..urdf import to_urdf

    sys.stdout.write(to_urdf(resolve_params(args.params)))
    return 0
