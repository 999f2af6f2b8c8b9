"""Wall time of `rabbit-drake analyze` (AutoDiffXd linearisation, sensitivities, gains, full-order Jacobian).

In one process, and with the full-order Jacobian's one-step runs on all cores (what the command
does by default; the command itself adds Python's imports, about 0.6 s).

python benchmarks/analyze_time.py
"""

import os
import time

from rabbit_drake.gaits import STABLE, load_gait
from rabbit_drake.step_map import analyze, linearise, sensitivities


def timed(f, *args, **kwargs):
    started = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - started


def main() -> None:
    cores = os.cpu_count() or 1
    print(
        f"{'gait':<16}{'linearise s':>12}{'sensitivity s':>14}{'analyze s':>11}"
        f"{f'on {cores} cores s':>16}{'with --verify s':>16}"
    )
    for name in STABLE:
        gait = load_gait(name)
        _, t_lin = timed(linearise, gait)
        _, t_sens = timed(sensitivities, gait)
        _, t_all = timed(analyze, gait)
        _, t_cores = timed(analyze, gait, workers=cores)
        _, t_verify = timed(analyze, gait, verify=True)
        print(f"{name:<16}{t_lin:>12.3f}{t_sens:>14.3f}{t_all:>11.2f}{t_cores:>16.2f}{t_verify:>16.2f}")


if __name__ == "__main__":
    main()
