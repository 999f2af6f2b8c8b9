"""Memory per run: RSS growth of run_scenario in one process, and each worker's peak in a sweep.

python benchmarks/memory_growth.py [--runs 100] [--steps 3] [--same] [--sweep 300] [--workers 2]
    [--scheduler processes|dask-local] [--before REF] [--json]

In one process: `--runs` calls of run_scenario, each on its own Scenario as in a sweep (PI on, the
set-point varied; `--same`: one Scenario every time). Printed: the RSS (VmRSS of /proc/self/status)
after the first run and after every tenth, the growth per run from the first run on, and what
Python's garbage collector finds alive after that run (after gc.collect): systems of this
package's classes (RabbitPlant, HzdController, ...), Diagrams, MultibodyPlants and Contexts (those
pydrake lets the collector see). A run's result is dropped before the next one starts.

On the pool (`--sweep` N > 0): N runs of `sweep.run_one` (what a sweep's worker does) through
`parallel.Workers` (spawned processes, or a Dask LocalCluster), each run reporting its worker's VmRSS
and peak VmHWM afterwards. Printed per worker: runs done, RSS after its first run, RSS after its
last and the peak.

`--before REF`: the same measurements, each in a fresh process, with the package as it is at git
ref REF (exported with git archive and put first on the path; the workers inherit it) and with
this checkout's, printed side by side.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SETPOINTS = (0.40, 0.60)  # m/s: the range the in-process runs and the sweep spread their set-points over


def status_kb(field: str, pid: str = "self") -> int:
    """A field of /proc/PID/status in kB (VmRSS: resident now, VmHWM: the peak)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"no {field} in /proc/{pid}/status")


def scenario(i: int, n: int, steps: int, same: bool) -> dict:
    """Run i of n: PI on the default gait with its own set-point (a diagram of its own each)."""
    low, high = SETPOINTS
    setpoint = 0.5 if same else low + (high - low) * i / max(n - 1, 1)
    return {"steps": steps, "kp": 1.0, "ki": 0.5, "setpoint": repr(round(setpoint, 6))}


def live_objects() -> dict:
    """What the collector finds alive: this package's systems, Diagrams, MultibodyPlants, Contexts."""
    import weakref

    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import Context, Diagram, System

    counts = Counter()
    for o in gc.get_objects():
        if type(o) in (weakref.ProxyType, weakref.CallableProxyType):  # proxies pass isinstance
            continue
        if isinstance(o, System):
            if type(o).__module__.startswith("rabbit_drake."):
                counts["package systems"] += 1
            if isinstance(o, Diagram):
                counts["Diagrams"] += 1
            elif isinstance(o, MultibodyPlant):
                counts["MultibodyPlants"] += 1
        elif isinstance(o, Context):
            counts["Contexts"] += 1
    return {k: counts[k] for k in ("package systems", "Diagrams", "MultibodyPlants", "Contexts")}


def in_process(runs: int, steps: int, same: bool) -> dict:
    from rabbit_drake.scenario import Scenario, run_scenario

    rows = []
    start = time.perf_counter()
    base = None
    for i in range(runs):
        result = run_scenario(Scenario(**scenario(i, runs, steps, same)))
        status = result.status
        del result
        gc.collect()
        rss = status_kb("VmRSS") / 1024
        if base is None:
            base = rss
        if i == 0 or (i + 1) % 10 == 0 or i == runs - 1:
            rows.append(
                {"run": i + 1, "rss_mb": rss, "growth_mb": rss - base, "status": status, **live_objects()}
            )
    return {
        "runs": runs,
        "steps": steps,
        "same": same,
        "rows": rows,
        "growth_mb": rows[-1]["growth_mb"],
        "per_run_mb": rows[-1]["growth_mb"] / max(runs - 1, 1),
        "seconds": time.perf_counter() - start,
    }


def sweep_task(data: dict) -> tuple[int, int, int, str]:
    """One run as a sweep's worker does it, and (pid, VmRSS, VmHWM in kB, status) after it."""
    from rabbit_drake.sweep import run_one

    row, _ = run_one(data)
    gc.collect()
    return os.getpid(), status_kb("VmRSS"), status_kb("VmHWM"), row["status"]


def on_pool(n: int, steps: int, workers: int, scheduler: str) -> dict:
    from rabbit_drake.parallel import Workers

    items = [scenario(i, n, steps, False) for i in range(n)]
    start = time.perf_counter()
    with Workers(scheduler, workers) as pool:
        results = pool.map(sweep_task, items)
    seconds = time.perf_counter() - start
    per = {}
    for pid, rss, hwm, status in results:  # in submission order: a worker's runs in the order it did them
        w = per.setdefault(pid, {"runs": 0, "first_rss_mb": rss / 1024, "statuses": Counter()})
        w["runs"] += 1
        w["last_rss_mb"] = rss / 1024
        w["peak_mb"] = max(w.get("peak_mb", 0.0), hwm / 1024)
        w["statuses"][status] += 1
    out = []
    for pid, w in sorted(per.items()):
        w["statuses"] = dict(w["statuses"])
        out.append({"pid": pid, **w})
    return {
        "runs": n,
        "steps": steps,
        "workers": workers,
        "scheduler": scheduler,
        "per_worker": out,
        "seconds": seconds,
    }


def measure(args) -> dict:
    import importlib.metadata

    import rabbit_drake

    out = {
        "package": str(Path(rabbit_drake.__file__).parent),
        "python": sys.version.split()[0],
        "drake": importlib.metadata.version("drake"),
        "load": os.getloadavg(),
    }
    out["in_process"] = in_process(args.runs, args.steps, args.same)
    if args.sweep:
        out["pool"] = on_pool(args.sweep, args.steps, args.workers, args.scheduler)
    return out


def child(args, pythonpath: str | None) -> dict:
    """`measure` in a fresh process (with `pythonpath` first on the path, if given)."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    command = [sys.executable, str(Path(__file__).resolve()), "--child", "--runs", str(args.runs)]
    command += ["--steps", str(args.steps), "--sweep", str(args.sweep), "--workers", str(args.workers)]
    command += ["--scheduler", args.scheduler] + (["--same"] if args.same else [])
    # Run from a directory without a rabbit_drake of its own, so that the path decides which is imported.
    done = subprocess.run(command, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"memory_growth: the measuring process failed:\n{done.stderr}")
    return json.loads(done.stdout)


def report(name: str, data: dict) -> None:
    p = data["in_process"]
    print(f"\n{name}: {data['package']} (Python {data['python']}, drake {data['drake']})")
    kind = "one Scenario" if p["same"] else "a Scenario each"
    print(f"  in one process: {p['runs']} runs of {p['steps']} steps ({kind}), {p['seconds']:.1f} s")
    live = "live: package systems, Diagrams, MultibodyPlants, Contexts"
    print(f"  {'run':>5} {'RSS MB':>8} {'growth':>8}  {live}")
    for r in p["rows"]:
        print(
            f"  {r['run']:>5} {r['rss_mb']:>8.1f} {r['growth_mb']:>+8.1f}  "
            f"{r['package systems']:>6} {r['Diagrams']:>6} {r['MultibodyPlants']:>6} {r['Contexts']:>6}"
        )
    print(
        f"  growth: {p['growth_mb']:+.1f} MB over runs 2-{p['runs']}, {p['per_run_mb'] * 1024:.0f} kB a run"
    )
    if "pool" in data:
        q = data["pool"]
        print(f"  sweep: {q['runs']} runs on {q['workers']} workers ({q['scheduler']}), {q['seconds']:.1f} s")
        for w in q["per_worker"]:
            print(
                f"    worker {w['pid']}: {w['runs']} runs, RSS {w['first_rss_mb']:.1f} MB after its first, "
                f"{w['last_rss_mb']:.1f} MB after its last, peak {w['peak_mb']:.1f} MB  {w['statuses']}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--same", action="store_true", help="one Scenario for every in-process run")
    parser.add_argument("--sweep", type=int, default=0, metavar="N", help="also N runs on the pool")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scheduler", default="processes", choices=("processes", "dask-local"))
    parser.add_argument("--before", metavar="REF", help="also measure the package at this git ref")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)  # a process of --before
    args = parser.parse_args()
    if args.runs < 2 or args.steps < 1 or args.sweep < 0 or args.workers < 1:
        parser.error("--runs must be >= 2, --steps and --workers >= 1, --sweep >= 0")
    if args.child:
        print(json.dumps(measure(args)))
        return
    if args.before is None:
        results = {"now": measure(args)}
    else:
        found = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--verify", f"{args.before}^{{commit}}"],
            capture_output=True,
            text=True,
        )
        if found.returncode != 0:
            parser.error(f"--before {args.before!r} is not a commit of {REPO}")
        commit = found.stdout.strip()
        with tempfile.TemporaryDirectory(prefix="memory_growth_before_") as where:
            archive = subprocess.run(
                ["git", "-C", str(REPO), "archive", commit, "rabbit_drake"], capture_output=True, check=True
            )
            subprocess.run(["tar", "-x", "-C", where], input=archive.stdout, check=True)
            results = {f"before ({args.before}, {commit[:10]})": child(args, where)}
        results["now"] = child(args, str(REPO))
    if args.json:
        print(json.dumps(results, indent=2))
        return
    for name, data in results.items():
        report(name, data)


if __name__ == "__main__":
    main()
