"""Wall time of `rabbit-drake analyze`: the full-order Jacobian exact against finite differences, in one run.

For every stable shipped gait, in one process and one run, interleaved (medians of --repeats):

- linearise and sensitivities: the reduced-order analysis both paths share;
- analyze with --jacobian fd: central differences of 18 one-step runs on all cores (the reduced-order
  analysis in this process while they compute), what `analyze` did before the exact Jacobian;
- analyze with the exact Jacobian (the default): one variational step (`floquet`), in this process;
- their ratio, and how far each Jacobian's multiplier is from delta_zero^2 and the two Jacobians apart.

Then `analyze --parameter-sensitivity` for wgk2003-0.50 (on all cores). The command adds Python's
imports, about 0.6 s, to each.

python benchmarks/analyze_time.py [--repeats 3] [--gaits wgk2003-0.50,as_built-0.50]
"""

import argparse
import os
import statistics
import time

import numpy as np

from rabbit_drake.gaits import STABLE, load_gait
from rabbit_drake.step_map import analyze, linearise, sensitivities


def timed(f, *args, **kwargs):
    started = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gaits", default=",".join(STABLE), help="comma-separated gait names")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    print(
        f"{'gait':<16}{'linearise s':>12}{'sensitivity s':>14}{f'fd on {cores} cores s':>18}{'exact s':>9}"
        f"{'exact/fd':>10}{'|mult-d0^2| fd':>16}{'exact':>10}{'max|J_ex-J_fd|':>16}"
    )
    for name in args.gaits.split(","):
        gait = load_gait(name)
        times = {"lin": [], "sens": [], "fd": [], "exact": []}
        for _ in range(args.repeats):
            times["lin"].append(timed(linearise, gait)[1])
            times["sens"].append(timed(sensitivities, gait)[1])
            fd, t = timed(analyze, gait, jacobian="fd", workers=cores)
            times["fd"].append(t)
            exact, t = timed(analyze, gait, jacobian="exact", workers=cores)
            times["exact"].append(t)
        med = {k: statistics.median(v) for k, v in times.items()}
        apart = {
            k: abs(r.floquet.zero_dynamics_multiplier - r.floquet.delta_zero_sq)
            for k, r in (("fd", fd), ("exact", exact))
        }
        J = {"fd": fd.floquet.jacobian, "exact": exact.floquet.jacobian}
        print(
            f"{name:<16}{med['lin']:>12.3f}{med['sens']:>14.3f}{med['fd']:>18.2f}{med['exact']:>9.2f}"
            f"{med['exact'] / med['fd']:>10.2f}{apart['fd']:>16.1e}{apart['exact']:>10.1e}"
            f"{np.abs(J['exact'] - J['fd']).max():>16.1e}"
        )
    gait = load_gait("wgk2003-0.50")
    _, t = timed(analyze, gait, parameter_sensitivity=True, workers=cores)
    print(f"\nanalyze --parameter-sensitivity, wgk2003-0.50, on {cores} cores: {t:.2f} s")


if __name__ == "__main__":
    main()
