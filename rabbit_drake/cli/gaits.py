"""`rabbit-drake gaits`: the table of the shipped gaits (`gaits.gait_table`)."""

from __future__ import annotations

import json

from .common import JSON_HELP


def add_parser(sub) -> None:
    p = sub.add_parser("gaits", help="list the shipped gaits")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..gaits import gait_table

    rows = gait_table()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        f"{'name':<23}{'params':<10}{'stable':>7}{'rate m/s':>10}{'step m':>9}{'time s':>9}{'delta^2':>9}"
        f"{'peak Nm':>9}{'min FN N':>10}{'max FT/FN':>11}"
    )
    for r in rows:
        stable = {True: "yes", False: "no"}.get(r["stable"], "-")
        print(
            f"{r['name']:<23}{r['params']:<10}{stable:>7}{r['rate']:>10.4f}{r['step_length']:>9.4f}"
            f"{r['step_time']:>9.4f}{r['delta_zero_sq']:>9.4f}{r['peak_torque']:>9.2f}"
            f"{r['min_normal_force']:>10.1f}{r['max_friction_ratio']:>11.3f}"
        )
    return 0
