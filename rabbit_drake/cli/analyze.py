"""`rabbit-drake analyze`: the step map linearised, sensitivities, PI gains (`step_map.analyze`)."""

from __future__ import annotations

import dataclasses
import json
import os
import sys

from .common import JSON_HELP, CliError, check_figure_path, check_output_file, parsed


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="linearise the step map (AutoDiffXd), sensitivities, PI gains")
    p.add_argument("--gait", required=True, help="a shipped gait name or a gait JSON file")
    p.add_argument(
        "--gains", default="5,2", help="PI gains KP,KI to assess, e.g. -1,2 (default: the paper's 5,2)"
    )
    p.add_argument("--figure", help="write the stabilising-gain region to this PNG")
    p.add_argument(
        "--verify",
        action="store_true",
        help="also cross-check every derivative against finite differences of full simulations",
    )
    p.add_argument("--no-full-order", action="store_true", help="skip the full-order Poincare-map Jacobian")
    p.add_argument(
        "--jacobian",
        metavar="exact|fd",
        help="the full-order Jacobian: exact (variational equations, the default) or fd (central differences "
        "of 18 one-step runs, for comparison)",
    )
    p.add_argument(
        "--parameter-sensitivity",
        action="store_true",
        help="how the orbit's rate and dominant Floquet multiplier move with each mass, inertia, centre of "
        "mass and the leg links' length: robot changed and correctly modelled, and the plant alone "
        "(JSON key parameter_sensitivities; about 4 s on 2 cores)",
    )
    p.add_argument(
        "--workers",
        type=int,
        help="processes for the one-step runs of the full-order Jacobian and --verify, and for "
        "--optimise-delta-alpha's walks (default: all cores; 1: this process)",
    )
    p.add_argument(
        "--optimise-delta-alpha",
        action="store_true",
        help="find the delta_alpha with the most DC gain per unit of peak-torque change (Remark 3's "
        "eq. 22 held) and compare it with the paper's: DC gain, speed band, gains, experiment A "
        "(which walks 4 x 40 steps on the --workers: about 2.5 s on 2 cores, 5 s in one process)",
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
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..gaits import load_gait
    from ..parallel import Workers
    from ..step_map import analyze
    from ..supervisor import PiGains

    gains = parsed("--gains", PiGains.parse, args.gains)
    if args.jacobian is not None and args.no_full_order:
        raise CliError("--jacobian chooses how the full-order map is differentiated: drop --no-full-order")
    if args.delta_alpha_figure is not None:
        check_figure_path("--delta-alpha-figure", args.delta_alpha_figure)
    if args.save_gait is not None:
        check_output_file("--save-gait", args.save_gait)
    if not args.optimise_delta_alpha:
        for option, given in (
            ("--save-gait", args.save_gait),
            ("--delta-alpha-figure", args.delta_alpha_figure),
            ("--no-experiment", args.no_experiment or None),
        ):
            if given is not None:
                raise CliError(f"{option} needs --optimise-delta-alpha")
    if args.figure:
        check_figure_path("--figure", args.figure)
    # The one-step runs and walks on local processes (--workers checked here, before any work).
    workers = Workers("processes", args.workers if args.workers is not None else (os.cpu_count() or 1))
    gait = load_gait(args.gait)
    with workers:
        result = analyze(
            gait,
            gains,
            full_order=not args.no_full_order,
            jacobian=args.jacobian or "exact",
            parameter_sensitivity=args.parameter_sensitivity,
            verify=args.verify,
            delta_alpha=args.optimise_delta_alpha,
            experiment=not args.no_experiment,
            workers=workers,
        )
    comparison = result.delta_alpha_comparison
    if comparison is not None:
        comparison = dict(comparison)
        if args.save_gait:
            from ..delta_alpha import optimised_gait

            optimised_gait(gait, comparison).save(args.save_gait)
            comparison["saved_gait"] = str(args.save_gait)
        if args.delta_alpha_figure:
            from ..design_figures import delta_alpha_figure

            delta_alpha_figure(comparison, args.delta_alpha_figure)
            comparison["figure"] = str(args.delta_alpha_figure)
        result = dataclasses.replace(result, delta_alpha_comparison=comparison)
    if args.figure:
        from ..figures import gain_region_figure

        rec = result.recommended_gains
        gain_region_figure(
            result.linearisation,
            args.figure,
            {
                "given": (gains.Kp, gains.KI),
                "recommended": (rec["Kp"], rec["KI"]),
            },
            f"{gait.name}: stabilising event-based PI gains",
        )
        result = dataclasses.replace(result, figure=str(args.figure))
    data = result.to_json()
    radius = result.spectral_radius
    if radius >= 1:
        print(
            f"rabbit-drake: warning: gains Kp = {gains.Kp:g}, KI = {gains.KI:g} do not stabilise {gait.name} "
            f"(spectral radius {radius:.3f}); recommended: Kp = {result.recommended_gains['Kp']:.3g}, "
            f"KI = {result.recommended_gains['KI']:.3g}",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    print_analysis(data, gait)
    return 0


def print_analysis(result: dict, gait) -> None:
    """What `analyze` prints: `Analysis.to_json` as text."""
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
    if "floquet_multipliers" in result:
        how, zd = result["full_order_jacobian"], result["zero_dynamics_multiplier"]
        mags = ", ".join(f"{e['abs']:.3g}" for e in result["floquet_multipliers"])
        print(
            f"  full-order Poincare map on S ({how['method']} Jacobian): Floquet multipliers {mags}; "
            f"the zero dynamics' delta_zero^2 = {zd['delta_zero_sq']:.10f}, multiplier "
            f"{zd['multiplier']['re']:.10f} ({zd['difference']:.1e} apart)"
        )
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
    if "parameter_sensitivities" in result:
        from ..parameter_sensitivity import table_text

        table = result["parameter_sensitivities"]
        b1, b2 = table["b1"]["full_order"], table["b2"]["full_order"]
        print(f"  exact b1 = {b1:.10g}, b2 = {b2:.10g} (full-order map)")
        print("  " + table_text(table).replace("\n", "\n  "))
    if "figure" in result:
        print(f"  figure: {result['figure']}")
    if "delta_alpha_comparison" in result:
        print_delta_alpha_comparison(result["delta_alpha_comparison"])


def _matrix_text(m) -> str:
    """A delta_alpha as rows (outputs q31 q32 q41 q42) of its columns k = 0..M."""
    return " / ".join(" ".join(f"{float(v):+.3f}" for v in row) for row in m)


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
