"""Design time per speed over 0.1-1.0 m/s for both parameter sets, and a walk of each gait.

Each speed is designed as `rabbit-drake design --speed V` does (`design_speed` from the
shipped gaits), in one warm process (imports and the first model build not counted),
then walked 20 steps from its fixed point in the full model (rigid impacts, PD stabiliser);
"walk err" is the largest |rate - designed rate| over those steps.

python benchmarks/design_speeds.py                 # both parameter sets, 0.1:1.0:0.1
python benchmarks/design_speeds.py --params as_built --speeds 0.15,0.95 --steps 10
"""

import argparse
import time

from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gait_design import DesignSpec, GaitDesignError, design_speed, parse_speeds
from rabbit_drake.gaits import seed_gaits
from rabbit_drake.params import RabbitParams


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--params", default="wgk2003,as_built", help="comma-separated parameter sets")
    parser.add_argument("--speeds", default="0.1:1.0:0.1", help="A:B:STEP or V1,V2,... in m/s")
    parser.add_argument("--steps", type=int, default=20, help="steps to walk each gait (0: no walk)")
    parser.add_argument("--cost", default="torque")
    parser.add_argument(
        "--leave-one-out",
        action="store_true",
        help="never start from a shipped gait at the very speed being designed (how far the others reach)",
    )
    args = parser.parse_args()
    speeds = parse_speeds(args.speeds)
    seeds = seed_gaits()
    design_speed(DesignSpec(speed=0.5), seeds)  # warm the process: imports, first model build
    print(
        f"{'params':<10}{'speed':>7}{'wall s':>8}{'evals':>7}{'rate m/s':>10}{'delta^2':>9}{'step m':>8}"
        f"{'peak Nm':>9}{'walk err':>10}  route / reason"
    )
    times = []
    for name in args.params.split(","):
        for v in speeds:
            spec = DesignSpec(speed=v, params=RabbitParams.named(name), cost=args.cost)
            use = seeds
            if args.leave_one_out:
                use = [g for g in seeds if abs(g.report["rate"] - v) > 1e-6]
            started = time.perf_counter()
            try:
                result = design_speed(spec, use)
            except GaitDesignError as err:
                print(f"{name:<10}{v:>7.2f}{time.perf_counter() - started:>8.2f}  no gait: {err}", flush=True)
                continue
            wall = time.perf_counter() - started
            times.append(wall)
            r = result.report
            err = "-"
            if args.steps:
                run = walk(build_closed_loop(result.gait), args.steps)
                err = (
                    f"{max(abs(s.rate - r['rate']) for s in run.steps):.1e}"
                    if run.status == "walking"
                    else run.status
                )
            print(
                f"{name:<10}{v:>7.2f}{wall:>8.2f}{result.evaluations:>7d}{r['rate']:>10.4f}{r['delta_zero_sq']:>9.4f}"
                f"{r['step_length']:>8.4f}{r['peak_torque']:>9.2f}{err:>10}  {r['design']['route']}",
                flush=True,
            )
    if times:
        print(f"designed {len(times)}: median {sorted(times)[len(times) // 2]:.2f} s, max {max(times):.2f} s")


if __name__ == "__main__":
    main()
