"""Command-line interface: `rabbit-drake gaits|design|simulate|...`."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from .params import RabbitParams


class CliError(Exception):
    """A user mistake, reported as one line without a traceback."""


def _parse_mismatch(text: str) -> dict:
    out = {}
    for item in text.split(","):
        if "=" not in item:
            raise CliError(f"malformed --mismatch {text!r}: use torso=1.1,femur=0.9,tibia=1.1")
        key, value = item.split("=", 1)
        key = key.strip()
        if key not in ("torso", "femur", "tibia"):
            raise CliError(f"--mismatch: unknown link {key!r}; valid: torso, femur, tibia")
        try:
            out[key] = float(value)
        except ValueError:
            raise CliError(f"--mismatch: {key}={value!r} is not a number") from None
    return out


def _parse_force(text: str) -> tuple[float, float]:
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise CliError(f"malformed --force {text!r}: use FX or FX,FZ in N, e.g. -3 or -3,0") from None
    if len(parts) == 1:
        parts.append(0.0)
    if len(parts) != 2 or not all(math.isfinite(p) for p in parts):
        raise CliError(f"malformed --force {text!r}: use FX or FX,FZ in N, e.g. -3 or -3,0")
    return parts[0], parts[1]


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options that define a closed-loop run (shared by simulate and animate)."""
    p.add_argument(
        "--gait", required=True, help="a shipped gait name (see `rabbit-drake gaits`) or a gait JSON file"
    )
    p.add_argument("--steps", type=int, default=10, help="number of steps to walk (default 10)")
    p.add_argument(
        "--stabiliser",
        choices=["pd", "finite-time"],
        default="pd",
        help="how the controller drives y to zero off Z (default pd)",
    )
    p.add_argument("--pi", metavar="KP,KI", help="event-based PI gains, e.g. 5,2")
    p.add_argument(
        "--setpoint", help="PI set-point in m/s, or a schedule STEP:VALUE,... (default: the gait's rate)"
    )
    p.add_argument("--pi-from-step", type=int, default=1, help="first step on which PI acts (default 1)")
    p.add_argument("--force", metavar="FX[,FZ]", help="constant external force on the hips, N (e.g. -3)")
    p.add_argument("--force-from-step", type=int, default=1, help="first step with the hip force (default 1)")
    p.add_argument(
        "--mismatch",
        metavar="torso=X,femur=Y,tibia=Z",
        help="scale mass and inertia of the simulated robot's links; the controller keeps the design model",
    )
    p.add_argument(
        "--start-zeta",
        type=float,
        default=1.0,
        help="start on S cap Z with zeta- = this times zeta* (default 1: the fixed point)",
    )
    p.add_argument("--accuracy", type=float, default=1e-4, help="integrator accuracy (default 1e-4)")
    p.add_argument(
        "--ground",
        choices=["rigid", "compliant"],
        default="rigid",
        help="rigid impacts (the design model) or compliant ground with LuGre friction",
    )


def build_run(args):
    """(ClosedLoop, initial state) from run options."""
    from .closed_loop import HipForce, PiSettings, build_closed_loop
    from .controller import PD, FiniteTime
    from .gaits import load_gait
    from .supervisor import PiGains, SetpointSchedule
    from .zero_dynamics import ZeroDynamics

    if args.steps < 1:
        raise CliError(f"--steps must be >= 1, got {args.steps}")
    gait = load_gait(args.gait)
    zd = ZeroDynamics.of(gait)
    if not zd.has_fixed_point:
        raise CliError(f"gait {gait.name!r} has no periodic orbit; nothing to start from")
    if not (math.isfinite(args.start_zeta) and args.start_zeta > 0):
        raise CliError(f"--start-zeta must be a positive number, got {args.start_zeta}")
    zeta_minus = args.start_zeta * float(zd.zeta_star)
    low, _ = zd.domain_of_attraction()
    if zeta_minus <= low:
        raise CliError(
            f"--start-zeta {args.start_zeta} is outside the domain of attraction on S cap Z "
            f"(needs > {low / float(zd.zeta_star):.3f})"
        )
    pi = None
    if args.pi is not None:
        gains = PiGains.parse(args.pi)
        setpoint = (
            SetpointSchedule.parse(args.setpoint)
            if args.setpoint is not None
            else SetpointSchedule.constant(float(zd.rate(zd.zeta_star)))
        )
        pi = PiSettings(gains, setpoint, args.pi_from_step)
        from .step_map import check_gains, linearise

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_gains(linearise(gait), gains, gains.K3)
        for w in caught:
            print(f"rabbit-drake: warning: {w.message}", file=sys.stderr)
    elif args.setpoint is not None:
        raise CliError("--setpoint needs --pi KP,KI")
    force = HipForce(_parse_force(args.force), args.force_from_step) if args.force is not None else None
    plant_params = None
    if args.mismatch:
        plant_params = gait.params.scaled(**_parse_mismatch(args.mismatch))
    stabiliser = PD() if args.stabiliser == "pd" else FiniteTime()
    loop = build_closed_loop(
        gait, plant_params=plant_params, ground=args.ground, pi=pi, hip_force=force, stabiliser=stabiliser
    )
    return loop, zd.post_impact_state(zeta_minus)


def cmd_gaits(args) -> int:
    from .gaits import SHIPPED, load_gait

    rows = []
    for name in SHIPPED:
        g = load_gait(name)
        r = g.report
        rows.append(
            {
                "name": name,
                "params": g.params.name,
                "stable": r.get("has_stable_orbit"),
                **{
                    k: r.get(k)
                    for k in (
                        "rate",
                        "step_length",
                        "step_time",
                        "delta_zero_sq",
                        "peak_torque",
                        "min_normal_force",
                        "max_friction_ratio",
                    )
                },
            }
        )
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        f"{'name':<23}{'params':<10}{'rate m/s':>10}{'step m':>9}{'time s':>9}{'delta^2':>9}"
        f"{'peak Nm':>9}{'min FN N':>10}{'max FT/FN':>11}"
    )
    for r in rows:
        print(
            f"{r['name']:<23}{r['params']:<10}{r['rate']:>10.4f}{r['step_length']:>9.4f}{r['step_time']:>9.4f}"
            f"{r['delta_zero_sq']:>9.4f}{r['peak_torque']:>9.2f}{r['min_normal_force']:>10.1f}"
            f"{r['max_friction_ratio']:>11.3f}"
        )
    return 0


def _check_output_file(option: str, path: Path) -> None:
    """Fail before any work when `path` cannot be written."""
    if path.exists() and path.is_dir():
        raise CliError(f"{option} {path} is a directory; give a file name")
    parent = path.resolve().parent
    if not parent.is_dir():
        raise CliError(f"{option}: directory {path.parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise CliError(f"{option}: directory {path.parent} is not writable")


def _design_spec(args, speed: float):
    from .gait_design import DesignSpec

    return DesignSpec(speed=speed, params=RabbitParams.named(args.params), order=args.order, cost=args.cost)


def _design_seeds(args):
    """None (the shipped gaits), [] for --cold, or the shipped gaits plus every --seed."""
    from .gaits import load_gait, seed_gaits

    if args.cold:
        if args.seed:
            raise CliError("--cold starts from the posture guess only; it cannot take --seed")
        return []
    if not args.seed:
        return None
    return seed_gaits() + [load_gait(g) for g in args.seed]


def cmd_design(args) -> int:
    from .gait_design import design_gait, design_speed, print_progress

    if (args.speed is None) == (args.speeds is None):
        raise CliError(
            "give either --speed V (one gait, with --out) or --speeds A:B:STEP (a family, with --out-dir)"
        )
    if args.speeds is not None:
        return _design_family(args)
    if args.out is None or args.out_dir is not None:
        raise CliError("--speed designs one gait: give --out FILE (--out-dir is for --speeds)")
    out = Path(args.out)
    _check_output_file("--out", out)
    spec = _design_spec(args, args.speed)
    seeds = _design_seeds(args)
    progress = None if args.quiet else print_progress
    name = args.name or out.stem
    if seeds == []:
        result = design_gait(spec, name=name, progress=progress)
    else:
        result = design_speed(spec, seeds, name=name, progress=progress)
    result.gait.save(out)
    r = result.report
    if args.json:
        print(json.dumps({"file": str(out), "wall_time_s": result.wall_time, **r}, indent=2))
    else:
        print(
            f"wrote {out}: rate {r['rate']:.4f} m/s, "
            f"step {r['step_length']:.4f} m in {r['step_time']:.4f} s, "
            f"delta_zero^2 {r['delta_zero_sq']:.4f}, peak torque {r['peak_torque']:.1f} N m, "
            f"min F_N {r['min_normal_force']:.1f} N, max F_T/F_N {r['max_friction_ratio']:.3f}, "
            f"{spec.cost} cost {r['design']['cost_value']:.4g} "
            f"({result.wall_time:.1f} s, {r['design'].get('route', 'cold start from the posture guess')})"
        )
    return 0


FAMILY_COLUMNS = (  # key, header, width, format
    ("speed", "speed m/s", 10, "{:.3f}"),
    ("delta_zero_sq", "delta^2", 9, "{:.4f}"),
    ("step_length", "step m", 8, "{:.4f}"),
    ("step_time", "time s", 8, "{:.4f}"),
    ("peak_torque", "peak Nm", 9, "{:.2f}"),
    ("stable", "stable", 7, "{}"),
    ("wall_time_s", "wall s", 8, "{:.1f}"),
)


def family_table(rows: list[dict]) -> str:
    """The summary table of a family as text: one line per speed, the reason where there is no gait."""
    lines = ["".join(f"{h:>{w}}" for _, h, w, _ in FAMILY_COLUMNS) + "  gait file / reason"]
    for r in rows:
        cells = "".join(
            f"{fmt.format(r[k]):>{w}}" if r["designed"] or k in ("speed", "wall_time_s") else " " * w
            for k, _, w, fmt in FAMILY_COLUMNS
        )
        lines.append(f"{cells}  {r['file'] if r['designed'] else 'no gait: ' + r['reason']}")
    return "\n".join(lines)


def _family_names(params: str, speeds: list[float]) -> list[str]:
    for decimals in (2, 3, 4, 6):
        names = [f"{params}-{v:.{decimals}f}" for v in speeds]
        if len(set(names)) == len(names):
            return names
    return [f"{params}-{v!r}" for v in speeds]


def _design_family(args) -> int:
    import csv

    from .design_figures import family_figure
    from .gait_design import design_family, parse_speeds, print_progress

    if args.out_dir is None or args.out is not None:
        raise CliError("--speeds designs a family: give --out-dir DIR (--out is for --speed)")
    if args.name is not None:
        raise CliError("--name names one gait; a family's gaits are named PARAMS-SPEED")
    speeds = parse_speeds(args.speeds)
    out = Path(args.out_dir)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out-dir {out} exists and is not a directory")
    if not out.resolve().parent.is_dir():
        raise CliError(f"--out-dir: directory {out.parent} does not exist")
    spec = _design_spec(args, speeds[0])
    seeds = _design_seeds(args)
    out.mkdir(exist_ok=True)
    if not os.access(out, os.W_OK):
        raise CliError(f"--out-dir {out} is not writable")
    progress = None if args.quiet else print_progress
    rows = design_family(speeds, spec, seeds, progress=progress)
    table = []
    for row, name in zip(rows, _family_names(spec.params.name, speeds)):
        entry = row.to_dict()
        entry["file"] = None
        if row.designed:
            path = out / f"{name}.json"
            dataclasses.replace(row.gait, name=name).save(path)
            entry["name"], entry["file"] = name, str(path)
        table.append(entry)
    text = family_table(table)
    (out / "summary.txt").write_text(text + "\n")
    keys = ["speed", "designed", "name", "rate", "delta_zero_sq", "step_length", "step_time", "peak_torque"]
    keys += ["stable", "cost", "cost_value", "route", "wall_time_s", "file", "reason"]
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows({k: r[k] for k in keys} for r in table)
    summary = {
        "format": "rabbit-drake-family",
        "version": 1,
        "params": spec.params.name,
        "order": spec.order,
        "cost": spec.cost,
        "units": {
            "speed": "m/s",
            "rate": "m/s",
            "step_length": "m",
            "step_time": "s",
            "peak_torque": "N m",
            "wall_time_s": "s",
        },
        "rows": [{k: r[k] for k in keys} for r in table],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    figure = family_figure(
        table, out / "family.png", f"{spec.params.name}: gaits designed for {spec.cost} cost, against speed"
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(text)
        print(f"wrote {out / 'summary.txt'}, summary.csv, summary.json and {figure.name} in {out}")
    return 0 if all(r["designed"] for r in table) else 1


STEP_COLUMNS = (
    ("step", "{:>5d}", "step"),
    ("t_impact", "{:>9.4f}", "t_imp s"),
    ("step_length", "{:>9.4f}", "length m"),
    ("step_time", "{:>9.4f}", "time s"),
    ("rate", "{:>9.4f}", "rate m/s"),
    ("peak_torque", "{:>9.2f}", "peak Nm"),
    ("min_normal_force", "{:>9.1f}", "min FN N"),
    ("max_friction_ratio", "{:>9.3f}", "FT/FN"),
)


def print_steps(result, pi: bool) -> None:
    cols = list(STEP_COLUMNS)
    header = "".join(f"{h:>9}" if i else f"{h:>5}" for i, (_, _, h) in enumerate(cols))
    if pi:
        header += f"{'eta* m/s':>10}{'w':>9}{'e':>9}"
    print(header)
    for s in result.steps:
        d = s.to_dict()
        line = "".join(fmt.format(d[k]) for k, fmt, _ in cols)
        if pi:
            sp = "-" if d["setpoint"] is None else f"{d['setpoint']:.4f}"
            line += f"{sp:>10}{d['w']:>9.4f}{d['e']:>9.4f}"
        print(line)
    print(f"status: {result.status} ({result.reason})")


def cmd_simulate(args) -> int:
    from .closed_loop import walk

    loop, x0 = build_run(args)
    result = walk(loop, args.steps, initial_state=x0, accuracy=args.accuracy)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print_steps(result, loop.supervisor is not None)
    return 0


def cmd_analyze(args) -> int:
    from .gaits import load_gait
    from .step_map import analyze, linearise
    from .supervisor import PiGains

    for option, path in (("--figure", args.figure), ("--delta-alpha-figure", args.delta_alpha_figure)):
        if path is not None:
            _check_output_file(option, Path(path))
    if args.save_gait is not None:
        _check_output_file("--save-gait", Path(args.save_gait))
    if not args.optimise_delta_alpha:
        for option, given in (
            ("--save-gait", args.save_gait),
            ("--delta-alpha-figure", args.delta_alpha_figure),
            ("--no-experiment", args.no_experiment or None),
        ):
            if given is not None:
                raise CliError(f"{option} needs --optimise-delta-alpha")
    gait = load_gait(args.gait)
    gains = PiGains.parse(args.gains)
    if gains.K3:
        raise CliError(
            "--gains takes KP,KI here; Remark 5's K3 is reported by analysis/remark5_unstable_gait.py"
        )
    result = analyze(gait, gains, full_order=not args.no_full_order, verify=args.verify)
    if args.optimise_delta_alpha:
        from .delta_alpha import compare

        comparison = compare(gait, experiment=not args.no_experiment)
        result["delta_alpha_comparison"] = comparison
        if args.save_gait:
            optimised = np.array(comparison["optimised"]["delta_alpha"])
            name = f"{gait.name}-optimised-delta-alpha"
            gait.with_delta_alpha(optimised, name=name).save(args.save_gait)
            comparison["saved_gait"] = str(args.save_gait)
        if args.delta_alpha_figure:
            from .design_figures import delta_alpha_figure

            delta_alpha_figure(comparison, args.delta_alpha_figure)
            comparison["figure"] = str(args.delta_alpha_figure)
    if args.figure:
        from .figures import gain_region_figure

        rec = result["recommended_gains"]
        gain_region_figure(
            linearise(gait),
            args.figure,
            {
                f"given ({gains.Kp:g}, {gains.KI:g})": (gains.Kp, gains.KI),
                "recommended": (rec["Kp"], rec["KI"]),
            },
            f"{gait.name}: stabilising event-based PI gains",
        )
        result["figure"] = str(args.figure)
    radius = result["closed_loop"]["spectral_radius"]
    if radius >= 1:
        print(
            f"rabbit-drake: warning: gains Kp = {gains.Kp:g}, KI = {gains.KI:g} do not stabilise {gait.name} "
            f"(spectral radius {radius:.3f}); recommended: Kp = {result['recommended_gains']['Kp']:.3g}, "
            f"KI = {result['recommended_gains']['KI']:.3g}",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"gait {gait.name}: zeta* = {result['zeta_star']:.4f}, rate = {result['rate_star']:.4f} m/s")
    print(
        "  delta_alpha: "
        + (
            "the paper's delta_alpha_3^2 = 1 (swing hip, mid-step)"
            if gait.has_default_delta_alpha
            else "the gait's own: " + _matrix_text(gait.delta_alpha)
        )
    )
    print(
        f"  delta_zero^2 = a11 = {result['a11']:.6f}   b1 = {result['b1']:.6g}   a21 = {result['a21']:.6g}"
        f"   b2 = {result['b2']:.6g}"
    )
    print(
        f"  DC gain a21 b1 + b2 (1 - a11) = {result['dc_gain']:.6g} "
        f"({'non-zero' if result['dc_gain_nonzero'] else 'ZERO'})"
    )
    print("  sensitivities (eq. 23):   i  k     d rho/d alpha    d vbar/d alpha   same sign")
    for s in result["sensitivity"]:
        print(
            f"                           {s['i']}  {s['k']}  {s['drho']:>15.6g}  {s['dvbar']:>15.6g}   "
            f"{'yes' if s['satisfies_condition'] else 'no'}"
        )
    if "full_order_eigenvalues" in result:
        mags = ", ".join(f"{e['abs']:.3g}" for e in result["full_order_eigenvalues"])
        print(f"  full-order Poincare map eigenvalue magnitudes: {mags}")
    cl = result["closed_loop"]
    print(
        f"  PI Kp = {cl['Kp']:g}, KI = {cl['KI']:g}: closed-loop eigenvalues "
        + ", ".join(f"{e['re']:.4f}{e['im']:+.4f}j" for e in cl["eigenvalues"])
        + f", spectral radius {cl['spectral_radius']:.4f}"
    )
    rec = result["recommended_gains"]
    print(
        f"  recommended: Kp = {rec['Kp']:.4g}, KI = {rec['KI']:.4g} "
        f"(spectral radius {rec['spectral_radius']:.4f})"
    )
    if "finite_difference_check" in result:
        fd = result["finite_difference_check"]
        print(
            "  AutoDiff against finite differences of full simulations (relative error): "
            + ", ".join(f"{k} {fd[k]['relative_error']:.1e}" for k in ("a11", "b1", "a21", "b2"))
            + f", sensitivities max {fd['sensitivity_max_relative_error']:.1e}"
        )
    if args.figure:
        print(f"  figure: {args.figure}")
    if "delta_alpha_comparison" in result:
        print_delta_alpha_comparison(result["delta_alpha_comparison"])
    return 0


def _matrix_text(m) -> str:
    """A delta_alpha as rows (outputs q31 q32 q41 q42) of its columns k = 0..M."""
    return " / ".join(" ".join(f"{v:+.3f}" for v in row) for row in np.asarray(m))


def print_delta_alpha_comparison(c: dict) -> None:
    """The paper's delta_alpha beside the optimised one, as `analyze --optimise-delta-alpha` prints it."""
    p, o = c["paper"], c["optimised"]

    def band(e):
        b = e["speed_band"]
        return f"{b['rate_low']:.3f}-{b['rate_high']:.3f}"

    def gains(e):
        g = e["recommended_gains"]
        return f"{g['Kp']:.3g}, {g['KI']:.3g} ({g['spectral_radius']:.3f})"

    rows = [
        ("b1 = d rho/d w", f"{p['b1']:.5g}", f"{o['b1']:.5g}"),
        ("b2 = d vbar/d w, m/s", f"{p['b2']:.5g}", f"{o['b2']:.5g}"),
        ("DC gain a21 b1 + b2 (1 - a11)", f"{p['dc_gain']:.5g}", f"{o['dc_gain']:.5g}"),
        (
            "peak torque change per w, N m",
            f"{p['peak_torque_change_per_w']:.4g}",
            f"{o['peak_torque_change_per_w']:.4g}",
        ),
        ("Remark 3: b1 > 0 and b2 > 0", str(p["satisfies_remark3"]), str(o["satisfies_remark3"])),
        ("predicted speed band, m/s", band(p), band(o)),
        ("recommended Kp, KI (radius)", gains(p), gains(o)),
    ]
    for label, key in (
        ("experiment A, Kp = 5, KI = 2", "paper_gains"),
        ("experiment A, recommended", "recommended_gains"),
    ):
        if "experiment_A" in p:
            a, b = p["experiment_A"][key], o["experiment_A"][key]
            rows.append((label, f"{a['status']}, {a['steps']} steps", f"{b['status']}, {b['steps']} steps"))
            rows.append(("  min rate, m/s", f"{a['min_rate']:.4f}", f"{b['min_rate']:.4f}"))
            rows.append(("  steady rate (last 5), m/s", f"{a['steady_rate']:.5f}", f"{b['steady_rate']:.5f}"))
            rows.append(("  peak torque, N m", f"{a['peak_torque']:.1f}", f"{b['peak_torque']:.1f}"))
    print("  delta_alpha by optimisation (most DC gain per unit of peak-torque change, |delta_alpha| <= 1):")
    print(f"    {'':<44}{'paper (alpha_3^2)':>22}{'optimised':>22}")
    for label, a, b in rows:
        print(f"    {label:<44}{a:>22}{b:>22}")
    for key, e in (("paper", p), ("optimised", o)):
        b = e["speed_band"]
        ends = f"{b['limit_low']} (w = {b['w_low']:.3f}); {b['limit_high']} (w = {b['w_high']:.3f})"
        print(f"    {key} band ends: {ends}")
    print(f"    optimised delta_alpha (rows q31 q32 q41 q42, columns 0..M): {_matrix_text(o['delta_alpha'])}")
    if "saved_gait" in c:
        print(f"    wrote the gait with the optimised delta_alpha to {c['saved_gait']}")
    if "figure" in c:
        print(f"    figure: {c['figure']}")


def cmd_animate(args) -> int:
    from .animation import animate
    from .closed_loop import walk

    if args.fps <= 0 or args.fps > 60:
        raise CliError(f"--fps must be in (0, 60], got {args.fps}")
    for option, path in (("--gif", args.gif), ("--html", args.html)):
        if not Path(path).resolve().parent.is_dir():
            raise CliError(f"{option}: directory {Path(path).parent} does not exist")
    loop, x0 = build_run(args)
    result = walk(loop, args.steps, initial_state=x0, accuracy=args.accuracy)
    if not result.steps:
        raise CliError(f"nothing to animate: the run ended before its first step ({result.reason})")
    files = animate(result, loop.plant.model.params, gif_path=args.gif, html_path=args.html, fps=args.fps)
    print(
        f"status: {result.status} ({result.reason}); {len(result.steps)} steps, {files.frames} frames at "
        f"{files.fps:g} fps"
    )
    for path in (files.gif, files.html):
        if path is not None:
            print(f"wrote {path}")
    return 0


def cmd_diagram(args) -> int:
    from .diagrams import write_diagrams

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    files = write_diagrams(out)
    for path in files.dot + files.svg:
        print(f"wrote {path}")
    print(files.message)
    return 0


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a directory")
    report = reproduce(out, progress=lambda m: print(m, flush=True))
    print(f"report: {out / 'report.md'}")
    return 0 if report["experiments"] else 1


def make_parser() -> argparse.ArgumentParser:
    from .gait_design import COSTS

    parser = argparse.ArgumentParser(
        prog="rabbit-drake",
        description="Hybrid zero dynamics and event-based PI control of the biped RABBIT, on Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("gaits", help="list the shipped gaits")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_gaits)

    p = sub.add_parser(
        "design",
        help="design a gait (or a family of gaits) by optimisation (SNOPT)",
        description=(
            "Design a gait by optimisation. By default the optimiser starts from the shipped gaits of "
            "the same robot (interpolated between the two that bracket the speed) and continues in speed "
            "from the nearest one when that fails; a speed without a feasible gait ends with the "
            "constraint that binds."
        ),
    )
    p.add_argument("--speed", type=float, help="average walking rate of one gait, m/s (with --out)")
    p.add_argument(
        "--speeds",
        metavar="A:B:STEP",
        help="a family: one gait per speed, A to B m/s in steps of STEP, or V1,V2,... (with --out-dir)",
    )
    p.add_argument("--params", choices=["wgk2003", "as_built"], default="wgk2003")
    p.add_argument("--order", type=int, default=6, help="Bezier order M (default 6)")
    p.add_argument(
        "--cost",
        choices=list(COSTS),
        default="torque",
        help="; ".join(f"{k}: {v}" for k, v in COSTS.items()) + " (default torque)",
    )
    p.add_argument(
        "--seed",
        action="append",
        metavar="GAIT",
        help="also start from this gait (a shipped name or a gait file, e.g. designed before); repeatable",
    )
    p.add_argument(
        "--cold", action="store_true", help="start from the documented posture guess only (no warm start)"
    )
    p.add_argument("--out", help="gait JSON file to write (with --speed)")
    p.add_argument(
        "--out-dir",
        help="directory for a family: one gait file per speed, summary.txt/.csv/.json and family.png",
    )
    p.add_argument("--name", help="gait name (default: the file name)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--json", action="store_true", help="print the report (or the family's summary) as JSON")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("simulate", help="walk a gait in closed loop and print one row per step")
    add_run_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("animate", help="walk as `simulate` does and write a GIF and a Meshcat HTML animation")
    add_run_options(p)
    p.add_argument("--gif", default="walk.gif", help="GIF file to write (default walk.gif)")
    p.add_argument("--html", default="walk.html", help="self-contained Meshcat HTML file (default walk.html)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("diagram", help="write Graphviz pictures of the closed loop and its subsystems")
    p.add_argument("--out", default="diagrams", help="output directory (default diagrams)")
    p.set_defaults(func=cmd_diagram)

    p = sub.add_parser(
        "reproduce", help="run the paper's experiments with and without PI; figures and report"
    )
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("analyze", help="linearise the step map (AutoDiffXd), sensitivities, PI gains")
    p.add_argument("--gait", required=True, help="a shipped gait name or a gait JSON file")
    p.add_argument("--gains", default="5,2", help="PI gains KP,KI to assess (default: the paper's 5,2)")
    p.add_argument("--figure", help="write the stabilising-gain region to this PNG")
    p.add_argument(
        "--verify",
        action="store_true",
        help="also cross-check every derivative against finite differences of full simulations",
    )
    p.add_argument("--no-full-order", action="store_true", help="skip the full-order Poincare-map Jacobian")
    p.add_argument(
        "--optimise-delta-alpha",
        action="store_true",
        help="find the delta_alpha with the most DC gain per unit of peak-torque change (Remark 3's "
        "eq. 22 held) and compare it with the paper's: DC gain, speed band, gains, experiment A "
        "(which walks 4 x 40 steps: about half a minute)",
    )
    p.add_argument(
        "--no-experiment", action="store_true", help="with --optimise-delta-alpha: skip experiment A"
    )
    p.add_argument("--save-gait", metavar="FILE", help="with --optimise-delta-alpha: write the gait with it")
    p.add_argument(
        "--delta-alpha-figure",
        metavar="PNG",
        help="with --optimise-delta-alpha: speed bands and experiment A",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_analyze)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    from .gait_design import GaitDesignError

    try:
        return args.func(args)
    except (CliError, ValueError, GaitDesignError, OSError) as err:
        print(f"rabbit-drake {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
