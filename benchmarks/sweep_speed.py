"""Sweep speed: the same sweep serially, on a local process pool and on a Dask LocalCluster, in one run.

python benchmarks/sweep_speed.py [--runs 16] [--steps 20] [--workers 2] [--json]

Prints the wall time of each, the speed-up over serial (pool start-up included), and whether the
rows are identical (they must be).
"""

import argparse
import json
import os
import time

from rabbit_drake.scenario import Scenario
from rabbit_drake.sweep import SweepSpec, run_sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.runs < 1 or args.steps < 1 or args.workers < 1:
        parser.error("--runs, --steps and --workers must be >= 1")
    spec = SweepSpec(
        Scenario(steps=args.steps, kp=5.0, ki=2.0),
        random={"mismatch_torso": (0.9, 1.1), "mismatch_tibia": (0.9, 1.1)},
        samples=args.runs,
        seed=1,
    )
    scenarios = spec.scenarios()
    out = {
        "load": os.getloadavg(),
        "cpus": os.cpu_count(),
        "runs": args.runs,
        "steps": args.steps,
        "workers": args.workers,
    }
    rows = {}
    for scheduler in ("serial", "processes", "dask-local"):
        started = time.perf_counter()
        result = run_sweep(scenarios, scheduler=scheduler, workers=args.workers, progress=False)
        out[scheduler] = round(time.perf_counter() - started, 2)
        rows[scheduler] = result.rows
    out["identical_rows"] = rows["serial"] == rows["processes"] == rows["dask-local"]
    out["speedup_processes"] = round(out["serial"] / out["processes"], 2)
    out["speedup_dask"] = round(out["serial"] / out["dask-local"], 2)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    where = f"{args.workers} workers on {out['cpus']} CPUs (load {out['load'][0]:.2f})"
    print(f"{args.runs} runs of {args.steps} steps, {where}")
    for scheduler in ("serial", "processes", "dask-local"):
        ratio = "" if scheduler == "serial" else f"  x{out['serial'] / out[scheduler]:.2f} over serial"
        print(f"  {scheduler:<11}{out[scheduler]:>8.2f} s{ratio}")
    print(f"  rows identical: {out['identical_rows']}")


if __name__ == "__main__":
    main()
