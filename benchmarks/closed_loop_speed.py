"""The package and a plain scipy script side by side, in one run, on the same gait (issue 9, item 1).

Package: `run_scenario(Scenario(gait="wgk2003-0.50", steps=10, stabiliser=...))` at its defaults
and at a few accuracies, and the compliant plant on wgk2003-0.30. Baseline: benchmarks/
plain_baseline.py (sympy model, the same HZD controller, solve_ivp DOP853, heel strike as a
terminal event) at a few rtol. Each run is repeated (interleaved, package and baseline in turn)
and the medians of wall and CPU time are reported; evaluations and rates must repeat exactly.

Columns: simulated seconds per wall (and CPU) second, derivative evaluations per step, wall (and
CPU) microseconds per evaluation, and max over the steps of |rate - HZD| (the rate of the restricted
Poincare map at its fixed point, zd.rate(zd.zeta_star)); for the compliant plant, which has no
HZD rate, the steady rate (mean of the last 5 steps). Ratios: each baseline run against the
fastest package run of the same stabiliser at equal or smaller rate error (speed = baseline time /
package time, from the medians; > 1 means the package is faster).

python benchmarks/closed_loop_speed.py [--json] [--repeats 3] [--rtol 1e-4 1e-5 1e-6 1e-8]
python benchmarks/closed_loop_speed.py --profile   # cProfile of the package's default rigid run
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import plain_baseline  # noqa: E402

from rabbit_drake.gaits import load_gait  # noqa: E402
from rabbit_drake.scenario import Scenario, run_scenario  # noqa: E402
from rabbit_drake.zero_dynamics import ZeroDynamics  # noqa: E402

GAIT = "wgk2003-0.50"
COMPLIANT_GAIT = "wgk2003-0.30"
CHECK_TOLERANCE = 1e-9  # baseline vs package: D, G, C q' + G, swing foot, impact


def package_run(scenario: Scenario):
    def run():
        wall, cpu = time.perf_counter(), time.process_time()
        result = run_scenario(scenario)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        walk = result.walk
        if walk.status != "walking":
            raise RuntimeError(f"{scenario}: {walk.reason}")
        rates = [s.rate for s in walk.steps]
        return {
            "rates": rates,
            "evaluations": walk.stats["derivative_evaluations"],
            "sim_time": walk.duration,
            "wall": wall,
            "cpu": cpu,
            "integrator": walk.stats["integrator"],
            "accuracy": walk.stats["accuracy"],
        }

    return run


def baseline_run(start, rtol: float, stabiliser: str, steps: int):
    q0, qd0 = start
    law = plain_baseline.pd if stabiliser == "pd" else plain_baseline.finite_time

    def run():
        out = plain_baseline.walk(q0, qd0, steps, rtol, law)
        return {**out, "evaluations": out.pop("nfev"), "integrator": "DOP853", "accuracy": rtol}

    return run


def rows_to_measure(args, start):
    """(name, kind, stabiliser, run) in the interleaved order package, baseline, package, ..."""
    package, baseline = [], []
    for stabiliser in ("pd", "finite-time"):
        for accuracy in (None, *args.accuracy):
            scenario = Scenario(gait=GAIT, steps=args.steps, stabiliser=stabiliser, accuracy=accuracy)
            label = "defaults" if accuracy is None else f"accuracy {accuracy:g}"
            package.append((f"package {stabiliser}, {label}", "package", stabiliser, package_run(scenario)))
        for rtol in args.rtol:
            run = baseline_run(start, rtol, stabiliser, args.steps)
            baseline.append((f"baseline {stabiliser}, DOP853 rtol {rtol:g}", "baseline", stabiliser, run))
    compliant = Scenario(gait=COMPLIANT_GAIT, ground="compliant", steps=args.steps)
    name = f"package compliant {COMPLIANT_GAIT}, defaults"
    package.append((name, "compliant", "pd", package_run(compliant)))
    order = []
    for i in range(max(len(package), len(baseline))):
        order += package[i : i + 1] + baseline[i : i + 1]
    return order


def measure(args) -> dict:
    load = os.getloadavg()
    started = time.perf_counter()
    plain_baseline.derive()
    derivation = time.perf_counter() - started
    check = plain_baseline.check_against_package()
    bad = {k: v for k, v in check.items() if not v <= CHECK_TOLERANCE}
    if bad:
        raise SystemExit(f"closed_loop_speed: error: the baseline disagrees with the package: {bad}")
    zd = ZeroDynamics.of(load_gait(GAIT))
    hzd = float(zd.rate(zd.zeta_star))
    start = zd.post_impact_state(zd.zeta_star)
    # Warm-up (imports, Drake's first diagram, numpy's first solves); not measured.
    run_scenario(Scenario(gait=GAIT, steps=1))
    run_scenario(Scenario(gait=COMPLIANT_GAIT, ground="compliant", steps=1))
    plain_baseline.walk(*start, 1, 1e-6)

    rows = rows_to_measure(args, start)
    samples = {name: [] for name, *_ in rows}
    for _ in range(args.repeats):
        for name, _, _, run in rows:
            samples[name].append(run())
    table = []
    for name, kind, stabiliser, _ in rows:
        runs = samples[name]
        first = runs[0]
        repeatable = all(
            (r["rates"], r["evaluations"]) == (first["rates"], first["evaluations"]) for r in runs
        )
        wall = statistics.median(r["wall"] for r in runs)
        cpu = statistics.median(r["cpu"] for r in runs)
        steps = len(first["rates"])
        row = {
            "run": name,
            "kind": kind,
            "stabiliser": stabiliser,
            "integrator": first["integrator"],
            "accuracy": first["accuracy"],
            "steps": steps,
            "sim_time": first["sim_time"],
            "wall": wall,
            "cpu": cpu,
            "walls": [r["wall"] for r in runs],
            "cpus": [r["cpu"] for r in runs],
            "sim_per_wall": first["sim_time"] / wall,
            "sim_per_cpu": first["sim_time"] / cpu,
            "evaluations_per_step": first["evaluations"] / steps,
            "us_per_evaluation": 1e6 * wall / first["evaluations"],
            "us_per_evaluation_cpu": 1e6 * cpu / first["evaluations"],
            "repeatable": repeatable,
            "rates": first["rates"],
        }
        if kind == "compliant":
            row["steady_rate"] = statistics.fmean(first["rates"][-5:])
        else:
            row["max_rate_error"] = max(abs(r - hzd) for r in first["rates"])
        table.append(row)
    return {
        "machine": {
            "loadavg_at_start": load,
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "gait": GAIT,
        "hzd_rate": hzd,
        "repeats": args.repeats,
        "baseline_derivation_s": derivation,
        "baseline_check_max_abs": check,
        "rows": table,
        "ratios": ratios(table),
    }


def ratios(table: list[dict]) -> list[dict]:
    """Each baseline run against the fastest package run (same stabiliser) with rate error <= its own.

    speed = baseline time / package time (> 1: the package is faster), CPU and wall; evaluations per
    step and CPU us per evaluation are package / baseline.
    """
    out = []
    for b in (r for r in table if r["kind"] == "baseline"):
        peers = [
            p
            for p in table
            if p["kind"] == "package"
            and p["stabiliser"] == b["stabiliser"]
            and p["max_rate_error"] <= b["max_rate_error"]
        ]
        entry = {"baseline": b["run"], "package": None}
        if peers:
            p = min(peers, key=lambda r: r["cpu"])
            entry.update(
                package=p["run"],
                speed_cpu=b["cpu"] / p["cpu"],
                speed_wall=b["wall"] / p["wall"],
                evaluations=p["evaluations_per_step"] / b["evaluations_per_step"],
                us_per_evaluation_cpu=p["us_per_evaluation_cpu"] / b["us_per_evaluation_cpu"],
            )
        out.append(entry)
    return out


def print_report(data: dict) -> None:
    m = data["machine"]
    print(
        f"load average at start {', '.join(f'{x:.2f}' for x in m['loadavg_at_start'])} on {m['cpus']} CPUs; "
        f"Python {m['python']}; median of {data['repeats']} interleaved repeats"
    )
    check = ", ".join(f"{k} {v:.0e}" for k, v in data["baseline_check_max_abs"].items())
    print(
        f"baseline: sympy derivation {data['baseline_derivation_s']:.1f} s (not timed); "
        f"max |baseline - package| at random states: {check}"
    )
    print(f"gait {data['gait']}, HZD rate {data['hzd_rate']:.6f} m/s\n")
    head = (
        f"{'run':<46}{'method':>13}{'sim s/wall s':>13}{'sim s/CPU s':>12}{'evals/step':>11}"
        f"{'us/eval':>9}{'CPU us/eval':>12}  max |rate - HZD| m/s"
    )
    print(head)
    print("-" * len(head))
    for r in data["rows"]:
        method = f"{r['integrator']} {r['accuracy']:g}"
        if "steady_rate" in r:
            err = f"steady rate {r['steady_rate']:.4f} m/s"
        else:
            err = f"{r['max_rate_error']:.1e}"
        flag = "" if r["repeatable"] else "  (NOT repeatable)"
        print(
            f"{r['run']:<46}{method:>13}{r['sim_per_wall']:>13.1f}{r['sim_per_cpu']:>12.1f}"
            f"{r['evaluations_per_step']:>11.0f}{r['us_per_evaluation']:>9.0f}{r['us_per_evaluation_cpu']:>12.0f}"
            f"  {err}{flag}"
        )
    print("\npackage / baseline: each baseline run vs the fastest package run with rate error <= its own")
    head = f"{'baseline run':<46}{'package run':<38}{'speed CPU':>10}{'speed wall':>11}"
    head += f"{'evals':>7}{'CPU us/eval':>12}"
    print(head)
    print("-" * len(head))
    for r in data["ratios"]:
        if r["package"] is None:
            print(f"{r['baseline']:<46}{'(no package run is as accurate)':<38}")
            continue
        print(
            f"{r['baseline']:<46}{r['package']:<38}{r['speed_cpu']:>10.2f}{r['speed_wall']:>11.2f}"
            f"{r['evaluations']:>7.2f}{r['us_per_evaluation_cpu']:>12.2f}"
        )


def profile(steps: int, top: int = 15) -> None:
    run_scenario(Scenario(gait=GAIT, steps=1))  # warm-up
    profiler = cProfile.Profile()
    profiler.enable()
    result = run_scenario(Scenario(gait=GAIT, steps=steps))
    profiler.disable()
    stream = io.StringIO()
    pstats.Stats(profiler, stream=stream).sort_stats("tottime").print_stats(top)
    evals = result.walk.stats["derivative_evaluations"]
    print(f"cProfile of run_scenario(Scenario(gait={GAIT!r}, steps={steps})): {evals} derivative evaluations")
    print(stream.getvalue())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rtol", type=float, nargs="+", default=[1e-4, 1e-5, 1e-6, 1e-8], help="baseline")
    parser.add_argument("--accuracy", type=float, nargs="+", default=[1e-4, 1e-6, 1e-8], help="package")
    parser.add_argument("--profile", action="store_true", help="profile the package's default rigid run")
    args = parser.parse_args(argv)
    if args.steps < 6 or args.repeats < 1:
        parser.error("--steps must be >= 6 (the steady rate averages 5 steps) and --repeats >= 1")
    if args.profile:
        profile(args.steps)
        return
    data = measure(args)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print_report(data)


if __name__ == "__main__":
    main()
