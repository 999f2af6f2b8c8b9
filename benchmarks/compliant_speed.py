"""Speed of the closed loop on compliant ground: gait wgk2003-0.30, no PI, the paper's stabiliser.

The run of experiment C without PI (`rabbit-drake reproduce`): 25 steps from the rigid fixed
point, FiniteTime stabiliser, `walk(...)` with each error-controlled integrator. Prints, per
integrator: simulated seconds per wall second (and per CPU second: this machine is shared),
derivative evaluations per step, microseconds of wall time per evaluation (everything the
run does divided by the evaluations), and the steady rate (mean of the last 5 steps) with its
distance from the 0.3465 m/s that the package reported before this benchmark existed.

python benchmarks/compliant_speed.py [--steps 25] [--repeat 3] [--integrators rk3,rk5,bs3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.controller import FiniteTime
from rabbit_drake.gaits import load_gait

GAIT = "wgk2003-0.30"
REFERENCE_RATE = 0.3465  # steady rate without PI before issue 9 (README, experiment C)


def run(integrator: str, steps: int, accuracy: float | None) -> dict:
    gait = load_gait(GAIT)
    loop = build_closed_loop(gait, ground="compliant", stabiliser=FiniteTime())
    wall, cpu = time.perf_counter(), time.process_time()
    result = walk(loop, steps, integrator=integrator, accuracy=accuracy)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    evaluations = result.stats["derivative_evaluations"]
    rates = result.rates()
    steady = float(np.mean(rates[-5:])) if len(rates) >= 5 else float("nan")
    return {
        "integrator": integrator,
        "accuracy": result.stats["accuracy"],
        "status": result.status,
        "steps": len(result.steps),
        "sim_seconds": result.duration,
        "wall_seconds": wall,
        "cpu_seconds": cpu,
        "sim_per_wall": result.duration / wall,
        "sim_per_cpu": result.duration / cpu,
        "evaluations": evaluations,
        "integrator_steps": result.stats["steps_taken"],
        "evaluations_per_step": evaluations / max(len(result.steps), 1),
        "us_per_evaluation": 1e6 * wall / max(evaluations, 1),
        "steady_rate": steady,
        "rate_minus_reference": steady - REFERENCE_RATE,
        "max_friction_ratio": float(max(s.max_friction_ratio for s in result.steps)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=25)
    parser.add_argument("--repeat", type=int, default=1, help="best of N runs (wall time)")
    parser.add_argument("--integrators", default="rk3,rk5,bs3")
    parser.add_argument("--accuracy", type=float, default=None, help="default: walk()'s")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.steps < 5 or args.repeat < 1:
        parser.error("--steps must be >= 5 (the steady rate averages 5 steps) and --repeat >= 1")
    rows = []
    for integrator in args.integrators.split(","):
        runs = [run(integrator, args.steps, args.accuracy) for _ in range(args.repeat)]
        rows.append(min(runs, key=lambda r: r["wall_seconds"]))
    if args.json:
        print(json.dumps({"gait": GAIT, "reference_rate": REFERENCE_RATE, "runs": rows}, indent=2))
        return
    print(f"compliant ground, {GAIT}, {args.steps} steps, FiniteTime, no PI (best of {args.repeat})")
    print(
        f"{'integrator':<11}{'accuracy':>9} {'status':<10}{'sim/wall':>9}{'sim/cpu':>9}"
        f"{'evals/step':>11}{'us/eval':>9}{'steady m/s':>12}{'- 0.3465':>10}{'max F_T/F_N':>12}"
    )
    for r in rows:
        print(
            f"{r['integrator']:<11}{r['accuracy']:>9.0e} {r['status']:<10}"
            f"{r['sim_per_wall']:>9.2f}{r['sim_per_cpu']:>9.2f}{r['evaluations_per_step']:>11.0f}{r['us_per_evaluation']:>9.0f}{r['steady_rate']:>12.5f}"
            f"{r['rate_minus_reference']:>+10.1e}{r['max_friction_ratio']:>12.4f}"
        )


if __name__ == "__main__":
    main()
