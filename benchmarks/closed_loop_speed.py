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

Floor: what pydrake allows at most. Each package run's derivative evaluations at the floor cost of
one (`evaluation_floor`: Drake's and pybind11's cost for the loop's three Python callbacks with
trivial calculations, plus the MultibodyPlant and LAPACK calls of one evaluation; the law's numpy
and every other line of the package's Python cost nothing) and its integrator steps at the floor
cost of one (`run_budget.stepping_floor`: three witnesses, the per-step update, the loggers and the
monitor, all trivial), with nothing else (no diagram building, no per-step figures): the speed no
implementation of this architecture in pydrake can pass, and, against each baseline run, the
largest ratio that leaves (issue 9: a target out of reach in pydrake is shown by its floor). A
second column adds the law's numpy alone (`HzdController.law` on a given support solve): the least
Python an implementation that computes the law in numpy runs.

`--before REF` also measures the package as it is at git ref REF (exported to a temporary
directory and run in a worker process, its runs interleaved with the others): a before/after
table in one run, with each package run's speed-up over its `before` twin.

python benchmarks/closed_loop_speed.py [--json] [--repeats 3] [--rtol 1e-4 1e-5 1e-6 1e-8]
    [--accuracy 1e-4 4e-6 2e-6 1e-6 1e-8] [--before main]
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
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import evaluation_floor  # noqa: E402
import numpy as np  # noqa: E402
import plain_baseline  # noqa: E402
import run_budget  # noqa: E402

from rabbit_drake.gaits import load_gait  # noqa: E402
from rabbit_drake.scenario import Scenario, run_scenario  # noqa: E402
from rabbit_drake.zero_dynamics import ZeroDynamics  # noqa: E402

GAIT = "wgk2003-0.50"
COMPLIANT_GAIT = "wgk2003-0.30"
CHECK_TOLERANCE = 1e-9  # baseline vs package: D, G, C q' + G, swing foot, impact
REPO = Path(__file__).resolve().parents[1]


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
            "integrator_steps": walk.stats.get("steps_taken"),
        }

    return run


class Before:
    """The package at a git ref, in a worker process: `run(scenario)` measures one run there.

    The ref's `rabbit_drake` is exported with `git archive` and put first on the worker's path;
    the worker (this script with --serve) warms up as the main process does, then measures each
    scenario it is sent (one JSON line in, one out).
    """

    def __init__(self, ref: str):
        self.ref = ref
        found = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet", f"{ref}^{{commit}}"],
            capture_output=True,
            text=True,
        )
        if found.returncode != 0:
            raise SystemExit(f"closed_loop_speed: error: --before {ref!r} is not a commit of {REPO}")
        self.commit = found.stdout.strip()
        self._dir = tempfile.TemporaryDirectory(prefix="closed_loop_speed_before_")
        archive = subprocess.run(
            ["git", "-C", str(REPO), "archive", self.commit, "rabbit_drake"], capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", self._dir.name], input=archive, check=True)
        env = {**os.environ, "PYTHONPATH": self._dir.name}
        self._worker = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--serve"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        ready = json.loads(self._worker.stdout.readline())
        if not Path(ready["package"]).resolve().is_relative_to(Path(self._dir.name).resolve()):
            raise SystemExit(f"closed_loop_speed: error: the worker imported {ready['package']}, not {ref}")

    def run(self, scenario: Scenario):
        fields = {"gait": scenario.gait, "steps": scenario.steps, "stabiliser": scenario.stabiliser}
        fields.update(ground=scenario.ground, accuracy=scenario.accuracy)

        def run():
            self._worker.stdin.write(json.dumps(fields) + "\n")
            self._worker.stdin.flush()
            reply = json.loads(self._worker.stdout.readline())
            if "error" in reply:
                raise RuntimeError(f"{self.ref}: {reply['error']}")
            return reply

        return run

    def close(self) -> None:
        self._worker.stdin.close()
        self._worker.wait()
        self._dir.cleanup()


def serve() -> None:
    """Worker of `Before`: measure the scenarios read from stdin, one JSON line each."""
    import rabbit_drake

    run_scenario(Scenario(gait=GAIT, steps=1))
    run_scenario(Scenario(gait=COMPLIANT_GAIT, ground="compliant", steps=1))
    print(json.dumps({"package": rabbit_drake.__file__}), flush=True)
    for line in sys.stdin:
        try:
            reply = package_run(Scenario(**json.loads(line)))()
        except Exception as err:  # noqa: BLE001 - reported to the main process
            reply = {"error": f"{type(err).__name__}: {err}"}
        print(json.dumps(reply), flush=True)


def baseline_run(start, rtol: float, stabiliser: str, steps: int):
    q0, qd0 = start
    law = plain_baseline.pd if stabiliser == "pd" else plain_baseline.finite_time

    def run():
        out = plain_baseline.walk(q0, qd0, steps, rtol, law)
        return {**out, "evaluations": out.pop("nfev"), "integrator": "DOP853", "accuracy": rtol}

    return run


def rows_to_measure(args, start, before: Before | None = None):
    """(name, kind, stabiliser, code, run) in the interleaved order package, [before,] baseline, ...

    `code` is "this" for this checkout's package and the baseline, "before" for `before`'s."""
    package, previous, baseline = [], [], []

    def add(name, kind, stabiliser, scenario):
        package.append((name, kind, stabiliser, "this", package_run(scenario)))
        if before is not None:
            previous.append((f"{name} [{before.ref}]", kind, stabiliser, "before", before.run(scenario)))

    for stabiliser in ("pd", "finite-time"):
        for accuracy in (None, *args.accuracy):
            scenario = Scenario(gait=GAIT, steps=args.steps, stabiliser=stabiliser, accuracy=accuracy)
            label = "defaults" if accuracy is None else f"accuracy {accuracy:g}"
            add(f"package {stabiliser}, {label}", "package", stabiliser, scenario)
        for rtol in args.rtol:
            run = baseline_run(start, rtol, stabiliser, args.steps)
            name = f"baseline {stabiliser}, DOP853 rtol {rtol:g}"
            baseline.append((name, "baseline", stabiliser, "this", run))
    compliant = Scenario(gait=COMPLIANT_GAIT, ground="compliant", steps=args.steps)
    add(f"package compliant {COMPLIANT_GAIT}, defaults", "compliant", "pd", compliant)
    order = []
    for i in range(max(len(package), len(baseline))):
        order += package[i : i + 1] + previous[i : i + 1] + baseline[i : i + 1]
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

    before = Before(args.before) if args.before else None
    try:
        rows = rows_to_measure(args, start, before)
        samples = {name: [] for name, *_ in rows}
        for _ in range(args.repeats):
            for name, *_, run in rows:
                samples[name].append(run())
    finally:
        if before is not None:
            before.close()
    table = []
    for name, kind, stabiliser, code, _ in rows:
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
            "code": code,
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
            "integrator_steps": first.get("integrator_steps"),
        }
        if kind == "compliant":
            row["steady_rate"] = statistics.fmean(first["rates"][-5:])
        else:
            row["max_rate_error"] = max(abs(r - hzd) for r in first["rates"])
        table.append(row)
    floor = measure_floor(args.repeats, table)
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
        "before": None if before is None else {"ref": before.ref, "commit": before.commit},
        "rows": table,
        "ratios": ratios(table),
        "floor": floor,
        "ratios_at_floor": ratios(table, cost="floor_cpu"),
        "ratios_before": ratios(table, "before") if before is not None else [],
        "speedups": speedups(table),
    }


def measure_floor(repeats: int, table: list[dict]) -> dict:
    """The floor costs (CPU us per evaluation, per integrator step; the best of `repeats` rounds), and
    each rigid package run's floor: ``floor_cpu`` (s), ``sim_per_cpu_at_floor`` and
    ``sim_per_cpu_at_floor_with_law`` added to its row."""
    measure = evaluation_floor.rigid_floor(evaluation_floor.rigid_states(400, np.random.default_rng(0)))
    frame, calls, law = (min(v) for v in zip(*(measure(1) for _ in range(repeats))))
    default = next(r for r in table if r["run"] == "package pd, defaults")
    per_step = run_budget.stepping_floor(default["sim_time"], default["integrator_steps"], repeats)
    for r in table:
        if r["kind"] == "package" and r["integrator_steps"] is not None:
            evaluations = r["evaluations_per_step"] * r["steps"]
            r["floor_cpu"] = 1e-6 * (evaluations * (frame + calls) + r["integrator_steps"] * per_step)
            r["sim_per_cpu_at_floor"] = r["sim_time"] / r["floor_cpu"]
            r["sim_per_cpu_at_floor_with_law"] = r["sim_time"] / (r["floor_cpu"] + 1e-6 * evaluations * law)
    return {
        "us_per_evaluation": frame + calls,
        "us_callbacks": frame,
        "us_plant_and_lapack": calls,
        "us_law": law,
        "us_per_integrator_step": per_step,
    }


def ratios(table: list[dict], code: str = "this", cost: str = "cpu") -> list[dict]:
    """Each baseline run against the fastest package run (same stabiliser) with rate error <= its own.

    speed = baseline time / package time (> 1: the package is faster), CPU and wall; evaluations per
    step and CPU us per evaluation are package / baseline. `code`: this checkout's package runs or
    the `before` ones. `cost` "floor_cpu": the package runs at their floor (`measure_floor`), CPU only.
    """
    out = []
    for b in (r for r in table if r["kind"] == "baseline"):
        peers = [
            p
            for p in table
            if p["kind"] == "package"
            and p["code"] == code
            and p["stabiliser"] == b["stabiliser"]
            and p["max_rate_error"] <= b["max_rate_error"]
            and cost in p
        ]
        entry = {"baseline": b["run"], "package": None}
        if peers:
            p = min(peers, key=lambda r: r[cost])
            entry.update(
                package=p["run"],
                speed_cpu=b["cpu"] / p[cost],
                speed_wall=b["wall"] / p["wall"] if cost == "cpu" else None,
                evaluations=p["evaluations_per_step"] / b["evaluations_per_step"],
                us_per_evaluation_cpu=p["us_per_evaluation_cpu"] / b["us_per_evaluation_cpu"],
            )
        out.append(entry)
    return out


def speedups(table: list[dict]) -> list[dict]:
    """Each package run against its `before` twin: CPU time before / now (> 1: faster now)."""
    now = {r["run"]: r for r in table if r["code"] == "this" and r["kind"] != "baseline"}
    out = []
    for b in (r for r in table if r["code"] == "before"):
        r = now[b["run"].rsplit(" [", 1)[0]]
        out.append(
            {
                "run": r["run"],
                "speed_cpu": b["cpu"] / r["cpu"],
                "evaluations": r["evaluations_per_step"] / b["evaluations_per_step"],
                "us_per_evaluation_cpu": r["us_per_evaluation_cpu"] / b["us_per_evaluation_cpu"],
            }
        )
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
    w = max([46] + [len(r["run"]) + 2 for r in data["rows"]])
    head = (
        f"{'run':<{w}}{'method':>13}{'sim s/wall s':>13}{'sim s/CPU s':>12}{'evals/step':>11}"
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
            f"{r['run']:<{w}}{method:>13}{r['sim_per_wall']:>13.1f}{r['sim_per_cpu']:>12.1f}"
            f"{r['evaluations_per_step']:>11.0f}{r['us_per_evaluation']:>9.0f}{r['us_per_evaluation_cpu']:>12.0f}"
            f"  {err}{flag}"
        )
    title = "package / baseline: each baseline run vs the fastest package run with rate error <= its own"
    titles = [("ratios", title)]
    if data.get("before"):
        b = data["before"]
        titles.append(("ratios_before", f"the same for the package at {b['ref']} ({b['commit'][:10]})"))
    for key, title in titles:
        print_ratios(title, "package run", data[key], w)
    print_floor(data, w)
    if data.get("speedups"):
        b = data["before"]
        print(f"\nthis checkout / {b['ref']} ({b['commit'][:10]}): CPU time before / now, and now / before")
        head = f"{'package run':<46}{'speed-up CPU':>13}{'evals':>7}{'CPU us/eval':>12}"
        print(head)
        print("-" * len(head))
        for r in data["speedups"]:
            print(
                f"{r['run']:<46}{r['speed_cpu']:>13.2f}{r['evaluations']:>7.2f}{r['us_per_evaluation_cpu']:>12.2f}"
            )


def print_floor(data: dict, w: int) -> None:
    f = data["floor"]
    print(
        f"\nat pydrake's floor: {f['us_per_evaluation']:.1f} CPU us per evaluation ({f['us_callbacks']:.1f} "
        f"callbacks + {f['us_plant_and_lapack']:.1f} MultibodyPlant and LAPACK), "
        f"{f['us_per_integrator_step']:.1f} per integrator step, nothing else; the law's numpy alone "
        f"{f['us_law']:.1f} per evaluation"
    )
    head = (
        f"{'package run':<{w}}{'evaluations':>12}{'int. steps':>11}{'sim s/CPU s':>12}{'at floor':>10}"
        f"{'at floor with the law':>23}"
    )
    print(head)
    print("-" * len(head))
    for r in data["rows"]:
        if "floor_cpu" in r:
            evaluations = round(r["evaluations_per_step"] * r["steps"])
            print(
                f"{r['run']:<{w}}{evaluations:>12}{r['integrator_steps']:>11}{r['sim_per_cpu']:>12.1f}"
                f"{r['sim_per_cpu_at_floor']:>10.1f}{r['sim_per_cpu_at_floor_with_law']:>23.1f}"
            )
    title = (
        "the package at its floor / baseline (CPU): the most any implementation of this architecture gives"
    )
    print_ratios(title, "package run at its floor", data["ratios_at_floor"], w, cpu_only=True)


def print_ratios(
    title: str, package_column: str, entries: list[dict], w: int, cpu_only: bool = False
) -> None:
    """A table of `ratios` entries; `cpu_only` for those of the package at its floor (CPU speed only)."""
    print(f"\n{title}")
    head = f"{'baseline run':<46}{package_column:<{w}}{'speed CPU':>10}"
    if not cpu_only:
        head += f"{'speed wall':>11}{'evals':>7}{'CPU us/eval':>12}"
    print(head)
    print("-" * len(head))
    for r in entries:
        if r["package"] is None:
            print(f"{r['baseline']:<46}{'(no package run is as accurate)':<{w}}")
            continue
        line = f"{r['baseline']:<46}{r['package']:<{w}}{r['speed_cpu']:>10.2f}"
        if not cpu_only:
            line += f"{r['speed_wall']:>11.2f}{r['evaluations']:>7.2f}{r['us_per_evaluation_cpu']:>12.2f}"
        print(line)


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
    # Between 1e-5 (the default) and 1e-6 the package's rate error falls from 8e-7 to 8e-8: the steps in
    # between find the cheapest package run as accurate as the baseline at rtol 1e-5 and 1e-6.
    parser.add_argument(
        "--accuracy", type=float, nargs="+", default=[1e-4, 4e-6, 2e-6, 1e-6, 1e-8], help="package"
    )
    parser.add_argument("--profile", action="store_true", help="profile the package's default rigid run")
    parser.add_argument("--before", metavar="REF", help="also measure the package at this git ref")
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)  # worker of --before
    args = parser.parse_args(argv)
    if args.serve:
        serve()
        return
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
