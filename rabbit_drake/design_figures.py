"""Figures of gait design: a family of gaits against speed, and two choices of delta_alpha compared."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .canvas import subplots

FAMILY_PANELS = (
    ("delta_zero_sq", r"$\delta_{\rm zero}^2$ (step-to-step contraction)", r"(a) $\delta_{\rm zero}^2$"),
    ("step_length", "step length (m)", "(b) step length"),
    ("step_time", "step time (s)", "(c) step time"),
    ("peak_torque", "peak feed-forward torque (N m)", "(d) peak torque"),
)


def family_figure(rows: list[dict], path, title: str = "") -> Path:
    """How delta_zero^2, step length, step time and peak torque vary with speed.

    rows: `FamilyRow.to_dict()` of each speed; speeds without a gait are dotted lines.
    """
    designed = [r for r in rows if r["designed"]]
    failed = [r for r in rows if not r["designed"]]
    speeds = np.array([r["speed"] for r in designed])
    fig, axes = subplots(2, 2, figsize=(9.0, 6.6), dpi=110, sharex=True)
    all_speeds = [r["speed"] for r in rows]
    pad = 0.05 * max(max(all_speeds) - min(all_speeds), 0.1)
    for ax, (key, label, panel) in zip(axes.flat, FAMILY_PANELS):
        if designed:
            values = np.array([r[key] for r in designed], dtype=float)
            stable = np.array([bool(r["stable"]) for r in designed])
            ax.plot(speeds, values, "-", color="C0", lw=1.2)
            ax.plot(speeds[stable], values[stable], "o", color="C0", label="designed gait (stable orbit)")
            if (~stable).any():
                unstable = dict(mfc="none", color="C3", label="designed, unstable")
                ax.plot(speeds[~stable], values[~stable], "s", **unstable)
        for r in failed:
            ax.axvline(r["speed"], color="C3", ls=":", lw=1.2)
        if failed:
            ax.plot([], [], ":", color="C3", label="no gait at this speed")
        if key == "delta_zero_sq":
            ax.set_ylim(0, 1)
            ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set_ylabel(label)
        ax.set_title(panel, loc="left", fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xlim(min(all_speeds) - pad, max(all_speeds) + pad)
    for ax in axes[1]:
        ax.set_xlabel("designed walking rate (m/s)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.suptitle(title or "A family of gaits against speed", fontsize=11)
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    path = Path(path)
    fig.savefig(path)
    return path


def delta_alpha_figure(comparison: dict, path) -> Path:
    """The paper's and the optimised delta_alpha: predicted rate against w, and experiment A's rates."""
    fig, (ax_band, ax_walk) = subplots(1, 2, figsize=(11.0, 4.6), dpi=110)
    styles = {"paper": ("C0", "paper's delta_alpha_3^2 = 1"), "optimised": ("C2", "optimised delta_alpha")}
    for key, (colour, label) in styles.items():
        entry = comparison[key]
        band = entry["speed_band"]
        w, rate = np.array(band["samples"]).T
        ax_band.plot(
            w,
            rate,
            "-",
            color=colour,
            label=(
                f"{label}: {band['rate_low']:.3f}-{band['rate_high']:.3f} m/s, DC gain {entry['dc_gain']:.3g}"
            ),
        )
        ax_band.plot([w[0], w[-1]], [rate[0], rate[-1]], "|", color=colour, markersize=12)
        runs = entry.get("experiment_A", {})
        for kind, marker, ls in (("paper_gains", "o", "-"), ("recommended_gains", "^", "--")):
            run = runs.get(kind)
            if run is None:
                continue
            steps = np.arange(1, len(run["rates"]) + 1)
            ax_walk.plot(
                steps,
                run["rates"],
                ls,
                marker=marker,
                markersize=3.5,
                color=colour,
                label=(
                    f"{label}, Kp = {run['Kp']:.3g}, KI = {run['KI']:.3g} (peak {run['peak_torque']:.1f} N m)"
                ),
            )
    ax_band.axvline(0, color="0.5", lw=0.8)
    ax_band.set_xlabel("w (the supervisor's parameter, rad per unit delta_alpha)")
    ax_band.set_ylabel("predicted walking rate on the periodic orbit (m/s)")
    ax_band.set_title(f"(a) speed band of {comparison['gait']} (zero dynamics)", loc="left", fontsize=10)
    ax_band.legend(loc="lower right", fontsize=8)
    ax_band.grid(alpha=0.3)
    setpoints = [
        comparison[k]["experiment_A"]["paper_gains"]["setpoint"]
        for k in styles
        if "experiment_A" in comparison[k]
    ]
    if setpoints:
        ax_walk.axhline(setpoints[0], color="k", ls=":", lw=1.0, label=f"set-point {setpoints[0]:.2f} m/s")
    ax_walk.set_xlabel("step")
    ax_walk.set_ylabel("walking rate of the step (m/s)")
    ax_walk.set_title("(b) experiment A: 3 N backward hip force and PI from step 2", loc="left", fontsize=10)
    ax_walk.legend(loc="lower right", fontsize=7.5)
    ax_walk.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path
