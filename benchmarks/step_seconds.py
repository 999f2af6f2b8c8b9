"""CPU seconds per simulated step of each kind of run: the figures `rabbit-drake sweep` estimates a
sweep's time from (`rabbit_drake.sweep.SECONDS_PER_STEP`).

python benchmarks/step_seconds.py [--steps 10] [--repeats 3] [--json]

Each kind is one `run_scenario` of --steps steps (the diagram built, then walked; the gait's zero
dynamics computed before the clock starts, as a sweep's worker does once), the best of --repeats in
CPU time (time.process_time), and the median. The best is what the machine does when nothing else
runs; a busy machine (other processes on the same cores) takes longer in wall time, and some longer
in CPU time too. Prints the table, the machine and its load, and the line to paste into sweep.py.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

from rabbit_drake.scenario import Scenario, build, run_scenario

# kind -> the Scenario measured (PI on, as in most sweeps; its cost per step is negligible)
KINDS = {
    "rigid pd": Scenario(steps=1, kp=5.0, ki=2.0),
    "rigid finite-time": Scenario(steps=1, kp=5.0, ki=2.0, stabiliser="finite-time"),
    "rigid digital 1 ms": Scenario(steps=1, kp=5.0, ki=2.0, control_period=1e-3),
    "compliant": Scenario(gait="wgk2003-0.30", steps=1, ground="compliant"),
    "compliant digital 1 ms": Scenario(gait="wgk2003-0.30", steps=1, ground="compliant", control_period=1e-3),
}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=10, help="steps per run (default 10)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each kind (default 3)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    for option in ("steps", "repeats"):
        if getattr(args, option) < 1:
            parser.error(f"--{option} must be >= 1, got {getattr(args, option)}")
    load_before = os.getloadavg()
    out = {}
    for kind, scenario in KINDS.items():
        scenario = scenario.replace(steps=args.steps)
        build(scenario)  # the gait's zero dynamics, cached as in a sweep's worker
        times = []
        for _ in range(args.repeats):
            started = time.process_time()
            run = run_scenario(scenario)
            times.append((time.process_time() - started) / len(run.walk.steps))
            if run.status != "walking":
                raise SystemExit(f"{kind}: the run did not walk ({run.walk.reason})")
        out[kind] = {"best": min(times), "median": statistics.median(times)}
    machine = {
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "load_before": load_before,
        "load_after": os.getloadavg(),
        "date": time.strftime("%Y-%m-%d"),
        "steps": args.steps,
        "repeats": args.repeats,
    }
    if args.json:
        print(json.dumps({"machine": machine, "seconds_per_step": out}, indent=2))
        return
    load = f"load {machine['load_before'][0]:.2f} before, {machine['load_after'][0]:.2f} after"
    print(
        f"CPU s per step, {args.steps} steps, best and median of {args.repeats}; "
        f"{machine['cpus']} CPUs, {load}"
    )
    for kind, t in out.items():
        print(f"  {kind:<24}{t['best']:>9.4f}{t['median']:>9.4f}")
    best = {kind: round(t["best"], 4) for kind, t in out.items()}
    print(f"SECONDS_PER_STEP = {best}  # {machine['date']}")


if __name__ == "__main__":
    main()
