"""Design every shipped gait the way its entry in `gaits.SHIPPED` documents, and report the wall time.

Gaits without seeds come from the documented posture guess (`design_gait`);
gaits with seeds from `design_speed` started at those shipped gaits.

python benchmarks/design_gaits.py            # report only
python benchmarks/design_gaits.py --write    # also refresh rabbit_drake/data/gaits/*.json
python benchmarks/design_gaits.py --only wgk2003-0.20,wgk2003-0.80 --write   # just these
python benchmarks/design_gaits.py --refresh-reports   # only recompute the files' reports (alpha untouched)
"""

import argparse
import json
import time

from rabbit_drake.gait_design import design_gait, design_speed, gait_report
from rabbit_drake.gaits import SHIPPED, design_spec, gait_path, load_gait


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--write", action="store_true", help="overwrite the shipped gait files")
    parser.add_argument("--only", help="comma-separated shipped gait names (default: all)")
    parser.add_argument(
        "--refresh-reports",
        action="store_true",
        help="recompute the shipped files' reports with gait_report, keeping alpha and each design record",
    )
    args = parser.parse_args()
    names = args.only.split(",") if args.only else list(SHIPPED)
    unknown = set(names) - set(SHIPPED)
    if unknown:
        parser.error(f"--only: unknown gaits {sorted(unknown)}; shipped: {', '.join(SHIPPED)}")
    if args.refresh_reports:
        for name in names:
            gait = load_gait(name)
            report = {**gait_report(gait, design_spec(name)), "design": gait.report["design"]}
            changed = {k: (gait.report.get(k), v) for k, v in report.items() if gait.report.get(k) != v}
            data = json.loads(gait_path(name).read_text())  # the file as it is (its format version too)
            data["report"] = report
            gait_path(name).write_text(json.dumps(data, indent=2) + "\n")
            print(f"{name}: " + ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in changed.items()))
        return
    print(
        f"{'gait':<23}{'wall s':>8}{'evals':>7}{'rate m/s':>10}{'delta^2':>9}{'peak Nm':>9}"
        f"{'same as shipped':>17}  route"
    )
    for name in names:
        entry = SHIPPED[name]
        started = time.perf_counter()
        if "seeds" in entry:
            seeds = [load_gait(seed) for seed in entry["seeds"]]
            result = design_speed(design_spec(name), seeds, name=name)
        else:
            result = design_gait(design_spec(name), name=name)
        wall = time.perf_counter() - started
        same = "-"
        if gait_path(name).exists():
            shipped = load_gait(name)
            same = f"{abs(shipped.alpha - result.gait.alpha).max():.1e}"
        r = result.report
        print(
            f"{name:<23}{wall:>8.2f}{result.evaluations:>7d}{r['rate']:>10.4f}{r['delta_zero_sq']:>9.4f}"
            f"{r['peak_torque']:>9.2f}{same:>17}  {r['design'].get('route', 'cold start')}",
            flush=True,
        )
        if args.write:
            result.gait.save(gait_path(name))


if __name__ == "__main__":
    main()
