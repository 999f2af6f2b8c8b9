"""The closed loop on each Python line the package supports, side by side in one run.

Python 3.11 gets drake 1.51.1 (its last wheel), 3.12 and 3.13 the newest drake: the same package on
two Drakes. Each interpreter runs the same walks in a process of its own, the lines interleaved
(repeats in turn, so that a busy machine slows them alike): `wgk2003-0.50`, 10 steps from the fixed
point, with the PD stabiliser and the finite-time one at their default accuracies. Printed per line:
Python, drake, numpy and scipy; simulated seconds per CPU second (the best of the repeats, CPU time
of the walk alone); derivative evaluations; the last step's rate and peak torque (they must agree
across lines to the integrator's accuracy, and repeat exactly within a line).

python benchmarks/python_lines.py                    # .venv, .venv-3.12, .venv-3.13 where they exist
python benchmarks/python_lines.py --python /path/to/python --python /other/python [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
from importlib.metadata import version
from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.controller import FiniteTime
from rabbit_drake.gaits import load_gait

gait = load_gait("wgk2003-0.50")
out = {"python": sys.version.split()[0], **{p: version(p) for p in ("drake", "numpy", "scipy")}}
for name, options in (("pd", {}), ("finite-time", {"stabiliser": FiniteTime()})):
    loop = build_closed_loop(gait, **options)
    walk(loop, 1)  # imports and first-use costs
    started = time.process_time()
    result = walk(loop, 10)
    cpu = time.process_time() - started
    out[name] = {
        "cpu_s": cpu,
        "simulated_s": result.duration,
        "evaluations": result.stats["derivative_evaluations"],
        "rate": result.steps[-1].rate,
        "peak_torque": result.steps[-1].peak_torque,
    }
print(json.dumps(out))
"""


def default_pythons() -> list[str]:
    found = [ROOT / name / "bin" / "python" for name in (".venv", ".venv-3.12", ".venv-3.13")]
    found = [str(p) for p in found if p.exists()]
    return found or [sys.executable]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--python", action="append", help="an interpreter with the package installed; repeatable"
    )
    parser.add_argument("--repeats", type=int, default=3, help="repeats per line, interleaved (default 3)")
    parser.add_argument("--json", action="store_true", help="print the measurements as JSON")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    pythons = args.python or default_pythons()
    for python in pythons:
        if not Path(python).exists():
            parser.error(f"--python {python}: no such interpreter")
    runs: dict[str, list[dict]] = {p: [] for p in pythons}
    for _ in range(args.repeats):
        for python in pythons:
            done = subprocess.run([python, "-c", CHILD], capture_output=True, text=True, cwd="/")
            if done.returncode != 0:
                sys.exit(f"python_lines: {python} failed: {done.stderr.strip().splitlines()[-1:]}")
            runs[python].append(json.loads(done.stdout))
    table = []
    for samples in runs.values():
        first = samples[0]
        row = {k: first[k] for k in ("python", "drake", "numpy", "scipy")}
        for kind in ("pd", "finite-time"):
            best = min(samples, key=lambda s: s[kind]["cpu_s"])[kind]
            repeat = {
                json.dumps({k: s[kind][k] for k in ("evaluations", "rate", "peak_torque")}) for s in samples
            }
            row[kind] = {
                **best,
                "speed": best["simulated_s"] / best["cpu_s"],
                "repeats_exactly": len(repeat) == 1,
            }
        table.append(row)
    if args.json:
        print(json.dumps(table, indent=2))
        return
    print(
        f"{'python':<9}{'drake':<8}{'numpy':<8}{'scipy':<8}{'stabiliser':<13}{'sim s/CPU s':>12}{'evals':>7}"
        f"{'rate m/s':>16}{'peak N m':>13}  repeats"
    )
    for row in table:
        for kind in ("pd", "finite-time"):
            r = row[kind]
            print(
                f"{row['python']:<9}{row['drake']:<8}{row['numpy']:<8}{row['scipy']:<8}{kind:<13}{r['speed']:>12.1f}"
                f"{r['evaluations']:>7d}{r['rate']:>16.12f}{r['peak_torque']:>13.6f}  "
                f"{'exactly' if r['repeats_exactly'] else 'NOT exactly'}"
            )
    if len(table) > 1:
        for kind in ("pd", "finite-time"):
            rates = [row[kind]["rate"] for row in table]
            speeds = [row[kind]["speed"] for row in table]
            print(
                f"{kind}: rates agree to {max(rates) - min(rates):.1e} m/s across the lines; speed "
                + ", ".join(f"{row['python']} {s / speeds[0]:.2f}x" for row, s in zip(table, speeds))
                + f" of {table[0]['python']}'s"
            )


if __name__ == "__main__":
    main()
