"""`rabbit-drake plot`: a gait's periodic orbit on Z pictured (`gait_figures.plot_gait`)."""

from __future__ import annotations

from ..params import RABBIT_FRICTION
from .common import check_output_dir, keeps_on_interrupt

OPTIONS = {"friction_coefficient": "--mu"}  # the options of plot_gait's arguments of other names


def add_parser(sub) -> None:
    p = sub.add_parser("plot", help="picture a gait's periodic orbit on Z (PNG files in a directory)")
    p.add_argument("gait", help="a shipped gait name (see `rabbit-drake gaits`) or a gait JSON file")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument(
        "--mu", type=float, help=f"friction coefficient of the cone shown (default {RABBIT_FRICTION:g})"
    )
    p.add_argument("--torque-limit", type=float, help="actuator limit shown, N m (default 150)")
    p.add_argument("--nodes", type=int, help="Chebyshev nodes along the step (default 96)")
    p.set_defaults(func=run, options=OPTIONS)


def run(args) -> int:
    from .. import gait_figures
    from ..gaits import load_gait

    gait = load_gait(args.gait)
    nodes, torque_limit, friction = gait_figures.check_options(  # before the directory is made
        gait_figures.PLOT_NODES if args.nodes is None else args.nodes,
        gait_figures.TORQUE_LIMIT if args.torque_limit is None else args.torque_limit,
        gait_figures.FRICTION_COEFFICIENT if args.mu is None else args.mu,
    )
    out = check_output_dir("--out", args.out)
    with keeps_on_interrupt(f"the figures drawn so far are in {out}"):
        paths = gait_figures.plot_gait(
            gait, out, nodes=nodes, torque_limit=torque_limit, friction_coefficient=friction
        )
    for name, path in paths.items():
        print(f"wrote {path}: {gait_figures.FILES[name]}")
    return 0
