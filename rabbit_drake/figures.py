"""Figures: the stabilising PI-gain region, the paper's Fig. 2, torques (matplotlib, outside pyplot)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from .canvas import subplots
from .step_map import StepMapLinearisation, gain_grid, gain_scale

GRID = 401  # points per axis of the gain plot: smooth contours of the spectral radius


def _stable_box(lin: StepMapLinearisation, marks) -> tuple[np.ndarray, np.ndarray]:
    """A (Kp, KI) window around the whole stabilising region and the marked gains."""
    scale = gain_scale(lin)
    wide = np.linspace(-20 * scale, 60 * scale, 321)
    stable = gain_grid(lin, wide, wide) < 1
    points = [v for pair in marks.values() for v in pair]
    if stable.any():
        ki_idx, kp_idx = np.nonzero(stable)
        kp_lo, kp_hi = wide[kp_idx.min()], wide[kp_idx.max()]
        ki_lo, ki_hi = wide[ki_idx.min()], wide[ki_idx.max()]
    else:
        kp_lo = kp_hi = ki_lo = ki_hi = 0.0
    kp_lo, kp_hi = min([kp_lo] + points[0::2]), max([kp_hi] + points[0::2])
    ki_lo, ki_hi = min([ki_lo] + points[1::2]), max([ki_hi] + points[1::2])
    pad_p, pad_i = 0.1 * (kp_hi - kp_lo) + 0.1 * scale, 0.1 * (ki_hi - ki_lo) + 0.1 * scale
    return (
        np.linspace(kp_lo - pad_p, kp_hi + pad_p, GRID),
        np.linspace(ki_lo - pad_i, ki_hi + pad_i, GRID),
    )


def gain_region_figure(
    lin: StepMapLinearisation, path, marks: dict[str, tuple[float, float]], title: str = ""
) -> Path:
    """Closed-loop spectral radius over (Kp, KI): the stabilising region coloured, the rest grey.

    The colour scale runs from the smallest radius in the window (rounded down to 0.05) to 1,
    in steps of 0.05; the legend sits below the axes, off the region and its boundary.
    """
    kp, ki = _stable_box(lin, marks)
    radius = gain_grid(lin, kp, ki)
    lowest = float(radius.min())
    bottom = min(np.floor(lowest * 20) / 20, 0.95)
    levels = np.arange(bottom, 1.0 + 1e-9, 0.05)
    fig, ax = subplots(figsize=(6.6, 6.2), dpi=110)
    ax.set_facecolor("0.85")
    cs = ax.contourf(kp, ki, np.where(radius < 1, radius, np.nan), levels=levels, cmap="viridis")
    ax.contour(kp, ki, radius, levels=levels[1:-1], colors="k", linewidths=0.3, alpha=0.5)
    ax.contour(kp, ki, radius, levels=[1.0], colors="k", linewidths=1.5)
    fig.colorbar(cs, ax=ax, label="closed-loop spectral radius (grey: >= 1, unstable)", ticks=levels[::2])
    handles = [Line2D([], [], color="k", lw=1.5, label="stability boundary (spectral radius 1)")]
    for (label, (p, i)), marker in zip(marks.items(), ["o", "*", "s", "^"]):
        (h,) = ax.plot(
            p,
            i,
            marker,
            color="red" if marker == "o" else "white",
            markeredgecolor="k",
            markersize=11,
            linestyle="none",
            label=f"{label}: Kp = {p:.3g}, KI = {i:.3g} (radius {_radius_at(lin, p, i):.3f})",
        )
        handles.append(h)
    ax.axhline(0, color="0.4", lw=0.6)
    ax.axvline(0, color="0.4", lw=0.6)
    ax.set_xlabel("Kp (rad per m/s)")
    ax.set_ylabel("KI (rad per m/s)")
    ax.set_title(title or "Stabilising event-based PI gains")
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=9, frameon=False)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def _radius_at(lin: StepMapLinearisation, kp: float, ki: float) -> float:
    return float(gain_grid(lin, [kp], [ki])[0, 0])


TORQUE_LABELS = ("u1: stance hip", "u2: swing hip", "u3: stance knee", "u4: swing knee")


# One look per kind of run in every panel; other labels take the remaining styles in turn.
RUN_STYLES = {
    "without PI": ("-s", "C3"),
    "with PI (paper's gains)": ("-o", "C0"),
    "with PI (analysis' gains)": ("-^", "C2"),
}
OTHER_STYLES = (("-D", "C1"), ("-v", "C4"), ("-x", "C5"))


def commanded_rates(runs: list[tuple[str, object]]) -> tuple[list[int], list[float]]:
    """The set-point of each step walked by any of the runs (they share one schedule), in step order."""
    setpoints: dict[int, float] = {}
    for _, result in runs:
        for s in result.steps:
            if s.setpoint is not None:
                setpoints.setdefault(s.step, s.setpoint)
    steps = sorted(setpoints)
    return steps, [setpoints[k] for k in steps]


def rate_panel(ax, runs: list[tuple[str, object]], title: str) -> None:
    """One panel of the paper's Fig. 2: commanded (dashed) against actual (solid) rate per step.

    `runs` are (label, WalkResult). The commanded rate is a staircase: the set-point
    of step k holds from k to k + 1 and changes at the impact that starts a new value;
    it is drawn over the steps the runs walked, no further.
    """
    steps, commanded = commanded_rates(runs)
    if steps:
        ax.plot(steps, commanded, "--", drawstyle="steps-post", color="k", lw=1.4, label="commanded")
    others = iter(OTHER_STYLES)
    for label, result in runs:
        style, colour = RUN_STYLES.get(label) or next(others)
        if not result.steps:
            continue
        end = "" if result.status == "walking" else f", then {result.status}"
        ax.plot(
            [s.step for s in result.steps],
            [s.rate for s in result.steps],
            style,
            color=colour,
            ms=3,
            lw=1.4,
            alpha=0.9,
            label=f"actual, {label}{end}",
        )
    ax.set_xlabel("step")
    ax.set_ylabel("average walking rate (m/s)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    # Below the axes: inside, it covers the converged rates of one run or another.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)


def rate_figure(path, runs, title: str) -> Path:
    fig, ax = subplots(figsize=(6.8, 4.8), dpi=110)
    rate_panel(ax, runs, title)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def fig2(path, panels: list[tuple[list, str]]) -> Path:
    """The paper's Fig. 2 with one panel per experiment."""
    fig, axes = subplots(len(panels), 1, figsize=(6.8, 4.4 * len(panels)), dpi=110, squeeze=False)
    for ax, (runs, title) in zip(axes[:, 0], panels):
        rate_panel(ax, runs, title)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def representative_step(result):
    """The step shown zoomed in the torque figure: the middle step of the run (k = n // 2 + 1)."""
    return result.steps[len(result.steps) // 2] if result.steps else None


def torque_figure(path, result, title: str, limit: float = 150.0) -> Path:
    """Joint torques over a run (the controller's output) with the impacts, and one step zoomed.

    Top: the whole run, a thin grey line at every impact. Bottom: the representative step
    (`representative_step`) against time since its start. The actuator limit +-`limit` is drawn
    (dotted, in the legend) when the peak exceeds half of it.
    """
    t, u = result.logs["u"]
    fig, (ax, zoom) = subplots(2, 1, figsize=(7.5, 6.6), dpi=110, gridspec_kw={"height_ratios": [1, 1]})
    impacts = [s.t_impact for s in result.steps]
    for t_imp in impacts:
        ax.axvline(t_imp, color="0.6", lw=0.4, zorder=0)
    for row in u:
        ax.plot(t, row, lw=0.8)
    peak = float(np.abs(u).max()) if u.size else 0.0
    show_limit = peak > 0.5 * limit
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint torque (N m)")
    ax.set_title(f"{title}: peak {peak:.1f} N m over {len(impacts)} steps (grey: impacts)", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    step = representative_step(result)
    if step is not None:
        start = step.t_impact - step.step_time
        ax.axvspan(start, step.t_impact, color="C1", alpha=0.12, lw=0)
        inside = (t >= start - 1e-9) & (t <= step.t_impact + 1e-9)
        for row, label in zip(u, TORQUE_LABELS):
            zoom.plot(t[inside] - start, row[inside], lw=1.4, label=label)
        zoom.set_xlim(0.0, step.step_time)
        zoom.set_title(
            f"step {step.step} of {len(result.steps)} (shaded above; t = {start:.2f} to "
            f"{step.t_impact:.2f} s), peak {step.peak_torque:.1f} N m",
            fontsize=10,
        )
    zoom.set_xlabel("time since the step's impact (s)")
    zoom.set_ylabel("joint torque (N m)")
    zoom.grid(alpha=0.3)
    for a in (ax, zoom):
        if show_limit:
            for sign in (1, -1):
                a.axhline(sign * limit, color="k", ls=":", lw=1)
    handles, labels = zoom.get_legend_handles_labels()
    if show_limit:
        handles.append(Line2D([], [], color="k", ls=":", lw=1))
        labels.append(f"actuator limit +-{limit:g} N m")
    zoom.legend(handles, labels, fontsize=8, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    fig.text(
        0.01, 0.005, "legs are relabelled at each impact: u1, u3 always act on the stance leg", fontsize=7
    )
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


# ------------------------------------------------------------------ envelopes
def _envelope_data(result) -> dict:
    """An envelope's JSON: of an `envelopes.Envelope`, or the JSON itself (as report.json keeps it)."""
    return result.to_json() if hasattr(result, "to_json") else result


def envelope_figure(path, result, gait_rate: float | None = None) -> Path:
    """The figure of an envelope (an `envelopes.Envelope` or its JSON), by its kind."""
    kind = _envelope_data(result)["kind"]
    if kind == "mismatch":
        return mismatch_figure(path, result, gait_rate)
    draw = {"speed-range": speed_range_figure, "hip-force": hip_force_figure, "push": push_figure}
    return draw[kind](path, result)


def speed_range_figure(path, result) -> Path:
    """Set-point against the steady rate reached; the simulated and predicted bands."""
    result = _envelope_data(result)
    fig, ax = subplots(figsize=(7, 4.5))
    pts = result["points"]
    x = np.array([p["setpoint"] for p in pts])
    y = np.array([p["steady_rate"] or 0.0 for p in pts])
    ok = np.array([p["reached"] for p in pts])
    lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
    ax.plot([lo, hi], [lo, hi], color="0.7", lw=1, label="rate = set-point")
    if result["predicted"] is not None:
        a, b = result["predicted"]
        ax.axvspan(
            a, b, color="tab:blue", alpha=0.1, label=f"orbits of the zero dynamics {a:.3f}-{b:.3f} m/s"
        )
    if result.get("predicted_gain_stable") is not None:
        a, b = result["predicted_gain_stable"]
        text = f"... on which the gains stabilise the step map {a:.3f}-{b:.3f} m/s"
        ax.axvspan(a, b, color="tab:blue", alpha=0.15, label=text)
    if result["simulated"] is not None:
        a, b = result["simulated"]
        for v in (a, b):
            ax.axvline(v, color="tab:green", ls="--", lw=1.2)
        ax.plot([], [], color="tab:green", ls="--", label=f"reached in simulation {a:.3f}-{b:.3f} m/s")
    ax.scatter(x[ok], y[ok], color="tab:green", zorder=3, label="reached (last steps within 1e-3 m/s)")
    ax.scatter(
        x[~ok], y[~ok], color="tab:red", marker="x", zorder=3, label="not reached (0: fell or stopped)"
    )
    ax.set_xlabel("set-point eta* (m/s)")
    ax.set_ylabel("mean rate of the last 5 of 40 steps (m/s)")
    kp, ki = result["gains"]
    ax.set_title(f"{result['gait']}: speeds event-based PI reaches (Kp = {kp:g}, KI = {ki:g})")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def hip_force_figure(path, result) -> Path:
    """The largest hip forces survived without PI, survived with PI, and held against with PI."""
    result = _envelope_data(result)
    fig, ax = subplots(figsize=(7, 4.2))
    labels = ["backward", "forward"]
    x = np.arange(2)
    bars = (
        ("without_pi", "no PI: survived 40 steps", "tab:gray"),
        ("with_pi_survived", "PI: survived 40 steps", "tab:cyan"),
        ("with_pi", "PI: rate held within 0.01 m/s", "tab:blue"),
    )
    width = 0.27
    top = 1.0
    for k, (key, text, colour) in enumerate(bars):
        if key not in result:
            continue
        values = [result[key][d] for d in labels]
        top = max(top, *values)
        drawn = ax.bar(x + (k - 1) * width, values, width, color=colour, label=text)
        ax.bar_label(drawn, fmt="%.1f N", padding=2, fontsize=8)
    ax.set_xticks(x, [f"{d} force" for d in labels])
    ax.set_ylabel("largest constant hip force (N)")
    ax.set_title(f"{result['gait']}: a constant hip force from step {result['from_step']}")
    ax.set_ylim(0, 1.25 * top)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def mismatch_figure(path, result, gait_rate: float | None = None) -> Path:
    """Histograms of the steady rate error with and without PI over the Monte Carlo draws (from
    `gait_rate`, default the rate of the gait's own orbit)."""
    result = _envelope_data(result)
    if gait_rate is None:
        from .envelopes import orbit_rate

        gait_rate = orbit_rate(result["gait"])
    fig, ax = subplots(figsize=(7, 4.2))
    errors = {}
    for key in ("without_pi", "with_pi"):
        errors[key] = [abs(r["steady_rate"] - gait_rate) for r in result[key]["runs"] if r["passed"]]
    top = max([max(v) for v in errors.values() if v] + [1e-6])
    bins = np.logspace(-7, np.log10(top) + 0.1, 40)
    for key, text, colour in (("without_pi", "without PI", "tab:gray"), ("with_pi", "with PI", "tab:blue")):
        r = result[key]
        low, high = (100 * x for x in r["walking_interval"])
        label = (
            f"{text}: {100 * r['walking_fraction']:.0f} % walk ({low:.0f}-{high:.0f} %, "
            f"{r['samples']} draws), p95 error {r['rate_error_p95'] or 0:.2g} m/s"
        )
        ax.hist(np.maximum(errors[key], 1e-7), bins=bins, color=colour, alpha=0.6, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("|steady rate - gait rate| (m/s), runs that passed")
    ax.set_ylabel("runs")
    f = result["spread"]
    ax.set_title(
        f"{result['gait']}: link masses and inertias x U[{1 - f:g}, {1 + f:g}] (Wilson 95 % intervals)"
    )
    ax.legend(loc="upper center", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def push_figure(path, result) -> Path:
    """Recovered or not over impulse x phase, without and with PI."""
    result = _envelope_data(result)
    fig, axes = subplots(1, 2, figsize=(10, 4.2), sharey=True)
    impulses, phases = result["impulses"], result["phases"]
    for ax, (key, text) in zip(axes, (("without_pi", "without PI"), ("with_pi", "with PI"))):
        grid = np.zeros((len(impulses), len(phases)))
        for cell in result[key]["grid"]:
            grid[impulses.index(cell["impulse"]), phases.index(cell["phase"])] = cell["recovered"]
        ax.imshow(
            grid,
            origin="lower",
            aspect="auto",
            cmap="RdYlGn",
            vmin=0,
            vmax=1,
            extent=(-0.5, len(phases) - 0.5, -0.5, len(impulses) - 0.5),
        )
        ax.set_xticks(range(len(phases)), [f"{p:g}" for p in phases])
        ax.set_yticks(range(len(impulses)), [f"{p:+g}" for p in impulses])
        ax.set_xlabel(f"phase s of step {result['push_step']} at the push")
        ax.set_title(f"{text}: green = back within 0.01 m/s in 15 steps")
    axes[0].set_ylabel(f"impulse (N s) over {result['duration'] * 1000:g} ms (+ forward)")
    fig.suptitle(f"{result['gait']}: horizontal pushes on the hips")
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path
