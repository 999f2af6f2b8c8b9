"""A gait, pictured: its periodic orbit on the zero-dynamics surface Z, before it is walked.

Everything comes from the hybrid zero dynamics (reference notes, section 5):
`ZeroDynamics.of(gait, nodes=...)` and `along_step(zeta+*)` at zeta+* =
delta_zero^2 zeta* give q, q', the feed-forward torques u and the ground
reaction along the orbit at Chebyshev nodes; the impact map gives the jump
back to the start. `gait_curves` collects them, one `*_figure` function draws
each picture from them, and `plot_gait` writes them all as PNG files
(`FILES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .canvas import subplots
from .errors import ArgumentError
from .figures import TORQUE_LABELS
from .model import NQ, H_inv, RabbitModel, c
from .params import RABBIT_FRICTION, RABBIT_TORQUE_LIMIT, RabbitParams
from .virtual_constraints import Bezier, Gait
from .zero_dynamics import ZeroDynamics

TORQUE_LIMIT = RABBIT_TORQUE_LIMIT  # N m
FRICTION_COEFFICIENT = RABBIT_FRICTION  # the design's stance-foot friction cone
PLOT_NODES = 96  # Chebyshev nodes along the step: smooth curves, spectrally accurate quadrature
STICK_POSES = 7
# What `plot_gait` writes, and what each file shows.
FILES = {
    "joints": "joint angles and velocities along the orbit",
    "torques": "feed-forward torques on Z with the torque limit",
    "ground_reaction": "ground reaction (F_T, F_N) and friction ratio |F_T|/F_N with the friction cone",
    "swing_foot": "swing-foot height over time and the foot's path",
    "zero_dynamics": "V_zero(theta) and the phase portrait (theta, theta') on Z with the impact jump",
    "stick_figures": "a strip of stick figures over one step",
}
JOINT_LABELS = ("q31: stance hip", "q32: swing hip", "q41: stance knee", "q42: swing knee", "q1: torso")
STANCE_COLOUR, SWING_COLOUR, TORSO_COLOUR = "#cc4033", "#3359cc", "0.35"


@dataclass(frozen=True)
class GaitCurves:
    """The gait's periodic orbit on Z at the quadrature nodes (what the figures show).

    Arrays over the step's nodes, time since the impact; angles in rad, torques
    in N m, forces in N, positions in m, V_zero and zeta in (kg m^2)^2/s^2.
    """

    name: str
    params: RabbitParams
    time: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    q: np.ndarray  # 5 x n
    qdot: np.ndarray  # 5 x n
    u: np.ndarray  # 4 x n
    stance_force: np.ndarray  # 2 x n, (F_T, F_N)
    swing_foot: np.ndarray  # 2 x n, (p2h, p2v)
    V_zero: np.ndarray
    V_max: float
    zeta_plus: float  # zeta+* = delta_zero^2 zeta*, at the start of the step
    zeta_minus: float  # zeta*, just before impact
    delta_zero_sq: float
    theta_dot_plus: float  # c q'+ after the impact (the start of the next step)
    impact_friction_ratio: float  # |I_T| / I_N of the impact impulse
    step_time: float
    step_length: float
    torque_limit: float
    friction_coefficient: float
    zd: ZeroDynamics

    @property
    def friction_ratio(self) -> np.ndarray:
        """|F_T| / F_N along the step."""
        return np.abs(self.stance_force[0]) / self.stance_force[1]

    @property
    def rate(self) -> float:
        return self.step_length / self.step_time

    def pose(self, s) -> np.ndarray:
        """q = Phi(theta) = H^-1 [hd(s); theta] on Z at step fractions s in [0, 1] (5 x len(s))."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        theta = self.zd.theta_plus + self.zd.dtheta * s
        return H_inv @ np.vstack([Bezier(self.zd.alpha)(s)[0], theta[None, :]])

    def theta_dot_at(self, zeta_plus: float) -> np.ndarray:
        """theta' on Z over the step's nodes for a step started at zeta+ (xi2 = theta' / kappa1).

        The zero dynamics' own formula: a ValueError if zeta+ is too small to complete the step.
        """
        return self.zd.theta_dot(zeta_plus)


def check_options(nodes, torque_limit, friction_coefficient) -> tuple[int, float, float]:
    """The options of `gait_curves` and `plot_gait` as they are used, or ArgumentError naming the one
    that is wrong: `nodes` an integer in [16, 512], the limits positive numbers."""
    if isinstance(nodes, bool) or not isinstance(nodes, int) or not 16 <= nodes <= 512:
        raise ArgumentError("nodes", f"must be an integer in [16, 512], got {nodes!r}")
    limits = []
    for name, value in (("torque_limit", torque_limit), ("friction_coefficient", friction_coefficient)):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not (math.isfinite(value) and value > 0)
        ):
            raise ArgumentError(name, f"must be a positive number, got {value!r}")
        limits.append(float(value))
    return nodes, limits[0], limits[1]


def gait_curves(
    gait: Gait,
    nodes: int = PLOT_NODES,
    torque_limit: float = TORQUE_LIMIT,
    friction_coefficient: float = FRICTION_COEFFICIENT,
) -> GaitCurves:
    """The periodic orbit of `gait` on Z and what it needs (torques, ground reaction), at `nodes` nodes."""
    if not isinstance(gait, Gait):
        raise ValueError(f"gait must be a Gait, got {type(gait).__name__}")
    nodes, torque_limit, friction_coefficient = check_options(nodes, torque_limit, friction_coefficient)
    model = RabbitModel(gait.params)
    zd = ZeroDynamics.of(gait, model, nodes=nodes).require_fixed_point(gait.name, "nothing to plot")
    zeta_minus = float(zd.zeta_star)
    zeta_plus = float(zd.delta_zero_sq) * zeta_minus
    prof = zd.along_step(zeta_plus)
    _, qdot_plus = zd.post_impact_state(zeta_minus)
    I_T, I_N = zd.impact_unit[NQ + 2 :]
    return GaitCurves(
        name=gait.name,
        params=gait.params,
        time=np.asarray(prof.time, dtype=float),
        theta=np.asarray(prof.theta, dtype=float),
        theta_dot=c @ prof.qdot,
        q=prof.q,
        qdot=prof.qdot,
        u=prof.u,
        stance_force=prof.stance_force,
        swing_foot=prof.swing_foot,
        V_zero=np.asarray(zd.V_zero, dtype=float),
        V_max=float(zd.V_max),
        zeta_plus=zeta_plus,
        zeta_minus=zeta_minus,
        delta_zero_sq=float(zd.delta_zero_sq),
        theta_dot_plus=float(c @ qdot_plus),
        impact_friction_ratio=float(abs(I_T) / I_N),
        step_time=float(prof.step_time),
        step_length=float(zd.step_length),
        torque_limit=torque_limit,
        friction_coefficient=friction_coefficient,
        zd=zd,
    )


def link_points(params: RabbitParams, q) -> dict[str, np.ndarray]:
    """(x, z) of the joints and link ends for q (5 or 5 x n), stance foot at the origin (notes, section 1).

    Absolute angles: stance femur q31 + q1, stance tibia q31 + q41 + q1, swing
    femur q32 + q1, swing tibia q32 + q42 + q1; a leg link of angle phi points
    along (sin phi, -cos phi) from its upper joint, the torso along (-sin q1, cos q1).
    """
    q = np.asarray(q, dtype=float)
    q31, q32, q41, q42, q1 = q
    lf, lt, lT = params.femur_length, params.tibia_length, params.torso_length

    def down(phi):
        return np.array([np.sin(phi), -np.cos(phi)])

    stance_foot = np.zeros_like(down(q1))
    stance_knee = stance_foot - lt * down(q31 + q41 + q1)
    hip = stance_knee - lf * down(q31 + q1)
    swing_knee = hip + lf * down(q32 + q1)
    return {
        "stance_foot": stance_foot,
        "stance_knee": stance_knee,
        "hip": hip,
        "torso_top": hip + lT * np.array([-np.sin(q1), np.cos(q1)]),
        "swing_knee": swing_knee,
        "swing_foot": swing_knee + lt * down(q32 + q42 + q1),
    }


# ----------------------------------------------------------------- figures
def _legend_outside(ax, **kw) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0, **kw)


def _finish(ax, xlabel: str, ylabel: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


TIME_LABEL = "time since impact (s)"


def joints_figure(curves: GaitCurves):
    """Joint angles and velocities along the orbit."""
    fig, (ax_q, ax_v) = subplots(2, 1, figsize=(8.0, 6.0), dpi=110, sharex=True)
    for k, label in enumerate(JOINT_LABELS):
        ax_q.plot(curves.time, curves.q[k], lw=1.4, color=f"C{k}", label=label)
        ax_v.plot(curves.time, curves.qdot[k], lw=1.4, color=f"C{k}", label=label)
    _finish(ax_q, "", "joint angle (rad)")
    _finish(ax_v, TIME_LABEL, "joint velocity (rad/s)")
    _legend_outside(ax_q)
    ax_q.set_title(f"{curves.name}: joint angles and velocities over one step on Z", fontsize=10)
    fig.tight_layout()
    return fig


def torques_figure(curves: GaitCurves):
    """The feed-forward torques on Z (top, scaled to the data) and as a fraction of the actuator limit."""
    fig, (ax_u, ax_f) = subplots(
        2, 1, figsize=(8.0, 6.0), dpi=110, sharex=True, gridspec_kw={"height_ratios": [3, 2]}
    )
    limit = curves.torque_limit
    for k, label in enumerate(TORQUE_LABELS):
        ax_u.plot(curves.time, curves.u[k], lw=1.4, color=f"C{k}", label=label)
        ax_f.plot(curves.time, 100 * np.abs(curves.u[k]) / limit, lw=1.4, color=f"C{k}")
    ax_u.axhline(0, color="0.4", lw=0.7)
    _finish(ax_u, "", "joint torque (N m)")
    _legend_outside(ax_u)
    ax_f.axhline(100, color="k", ls="--", lw=1.1, label=f"torque limit {limit:g} N m")
    peak = float(np.abs(curves.u).max())
    ax_f.set_ylim(0, 105 * max(1.0, peak / limit))
    _finish(ax_f, TIME_LABEL, "|u| / limit (%)")
    _legend_outside(ax_f)
    ax_u.set_title(
        f"{curves.name}: feed-forward torques on Z "
        f"(peak {peak:.1f} N m, {100 * peak / limit:.0f} % of the limit)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def ground_reaction_figure(curves: GaitCurves):
    """Ground reaction on the stance foot and the friction ratio against the friction cone."""
    fig, (ax_f, ax_r) = subplots(2, 1, figsize=(8.0, 6.0), dpi=110, sharex=True)
    F_T, F_N = curves.stance_force
    ax_f.plot(curves.time, F_N, lw=1.4, color="C0", label="F_N (normal)")
    ax_f.plot(curves.time, F_T, lw=1.4, color="C1", label="F_T (tangential)")
    ax_f.axhline(0, color="0.4", lw=0.7)
    _finish(ax_f, "", "ground reaction (N)")
    _legend_outside(ax_f)
    mu = curves.friction_coefficient
    ratio = curves.friction_ratio
    ax_r.plot(curves.time, ratio, lw=1.4, color="C2", label="|F_T| / F_N")
    ax_r.axhline(mu, color="k", ls="--", lw=1.1, label=f"friction cone, mu = {mu:g}")
    ax_r.plot(
        [curves.step_time],
        [curves.impact_friction_ratio],
        "D",
        color="C3",
        ms=6,
        label=f"impact impulse |I_T| / I_N = {curves.impact_friction_ratio:.3f}",
    )
    top = max(mu, float(ratio.max()), curves.impact_friction_ratio)
    ax_r.set_ylim(0, 1.15 * top)
    _finish(ax_r, TIME_LABEL, "friction ratio (-)")
    _legend_outside(ax_r)
    ax_f.set_title(
        f"{curves.name}: stance-foot reaction (min F_N {F_N.min():.1f} N, max |F_T|/F_N {ratio.max():.3f})",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def swing_foot_figure(curves: GaitCurves):
    """Swing-foot height over time and the foot's path in the plane."""
    fig, (ax_h, ax_p) = subplots(1, 2, figsize=(10.0, 3.8), dpi=110)
    x, z = curves.swing_foot
    ax_h.plot(curves.time, z, lw=1.4, color=SWING_COLOUR)
    ax_h.axhline(0, color="0.4", lw=0.7)
    _finish(ax_h, TIME_LABEL, "swing-foot height p2v (m)")
    ax_h.set_title(f"height (max {z.max() * 100:.1f} cm)", fontsize=10)
    ax_p.plot(x, z, lw=1.4, color=SWING_COLOUR)
    ax_p.plot(x[[0, -1]], z[[0, -1]], "o", color=SWING_COLOUR, ms=4)
    ax_p.axhline(0, color="0.4", lw=0.7)
    _finish(ax_p, "swing-foot position p2h from the stance foot (m)", "swing-foot height p2v (m)")
    ax_p.set_title(f"path (step length {curves.step_length:.3f} m)", fontsize=10)
    fig.suptitle(f"{curves.name}: swing foot", fontsize=10)
    fig.tight_layout()
    return fig


def zero_dynamics_figure(curves: GaitCurves):
    """V_zero(theta) with the orbit's energy level, and the phase portrait on Z with the impact jump."""
    fig, (ax_v, ax_p) = subplots(1, 2, figsize=(11.0, 4.4), dpi=110)
    th = curves.theta
    ax_v.plot(th, curves.V_zero, lw=1.6, color="C0", label="V_zero(theta)")
    ax_v.axhline(curves.V_max, color="C0", ls=":", lw=1.0, label=f"max V_zero = {curves.V_max:.2f}")
    ax_v.axhline(
        curves.zeta_plus,
        color="C3",
        ls="--",
        lw=1.1,
        label=f"zeta+* = delta_zero^2 zeta* = {curves.zeta_plus:.2f}",
    )
    _finish(ax_v, "theta (rad)", "V_zero ((kg m^2)^2 / s^2)")
    ax_v.set_title(f"V_zero: zeta = zeta+ - V_zero (delta_zero^2 = {curves.delta_zero_sq:.3f})", fontsize=10)
    ax_v.legend(loc="best", fontsize=8)
    # Phase portrait: other solutions on Z in grey, the periodic orbit, the impact jump.
    others = [f * curves.zeta_plus for f in (0.55, 0.75, 1.35, 1.8)]
    others = [z for z in others if z > curves.V_max]  # solutions that complete the step
    for k, zeta in enumerate(others):
        label = "other solutions on Z (other zeta+)" if k == 0 else None
        ax_p.plot(th, curves.theta_dot_at(zeta), color="0.7", lw=0.9, label=label)
    ax_p.plot(th, curves.theta_dot, lw=2.0, color="C3", label="periodic orbit")
    mid = len(th) // 2
    ax_p.annotate(
        "",
        xy=(th[mid + 1], curves.theta_dot[mid + 1]),
        xytext=(th[mid - 1], curves.theta_dot[mid - 1]),
        arrowprops={"arrowstyle": "-|>", "color": "C3", "lw": 1.5},
    )
    ax_p.annotate(
        "",
        xy=(th[0], curves.theta_dot_plus),
        xytext=(th[-1], curves.theta_dot[-1]),
        arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.0, "ls": "--", "shrinkA": 0, "shrinkB": 0},
    )
    ax_p.plot([], [], "k--", lw=1.0, label="impact (theta-, theta'-) -> (theta+, theta'+)")
    ax_p.plot([th[-1], th[0]], [curves.theta_dot[-1], curves.theta_dot_plus], "ko", ms=4)
    _finish(ax_p, "theta (rad)", "theta' (rad/s)")
    ax_p.set_title("phase portrait on Z", fontsize=10)
    _legend_outside(ax_p)
    fig.suptitle(f"{curves.name}: zero dynamics", fontsize=10)
    fig.tight_layout()
    return fig


def stick_figures_figure(curves: GaitCurves, poses: int = STICK_POSES):
    """A strip of stick figures at equal steps of theta over one step (stance leg red, swing leg blue)."""
    s = np.linspace(0.0, 1.0, poses)
    q = curves.pose(s)
    s_nodes = curves.zd.s
    time_fit = np.polynomial.chebyshev.chebfit(2 * s_nodes - 1, curves.time, len(s_nodes) - 1)
    times = np.polynomial.chebyshev.chebval(2 * s - 1, time_fit)
    pts = link_points(curves.params, q)
    all_x = np.concatenate([v[0] for v in pts.values()])
    all_z = np.concatenate([v[1] for v in pts.values()])
    xlim = (all_x.min() - 0.1, all_x.max() + 0.1)
    zlim = (-0.08, all_z.max() + 0.08)
    width = (xlim[1] - xlim[0]) / (zlim[1] - zlim[0]) * 3.5
    fig, axes = subplots(
        1, poses, figsize=(width * poses + 1.0, 4.6), dpi=110, sharey=True, layout="constrained"
    )
    for j, ax in enumerate(axes):
        p = {k: v[:, j] for k, v in pts.items()}
        ax.axhline(0, color="0.45", lw=1.0)
        ax.plot(
            *np.column_stack([p["stance_foot"], p["stance_knee"], p["hip"]]),
            "-o",
            color=STANCE_COLOUR,
            lw=2.4,
            ms=3,
        )
        ax.plot(
            *np.column_stack([p["hip"], p["swing_knee"], p["swing_foot"]]),
            "-o",
            color=SWING_COLOUR,
            lw=2.4,
            ms=3,
        )
        ax.plot(*np.column_stack([p["hip"], p["torso_top"]]), "-", color=TORSO_COLOUR, lw=3.2)
        ax.set_xlim(*xlim)
        ax.set_ylim(*zlim)
        ax.set_aspect("equal")
        ax.set_title(f"t = {max(times[j], 0.0):.3f} s", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("z (m)")
    fig.suptitle(
        f"{curves.name}: one step, {curves.step_length:.3f} m in {curves.step_time:.3f} s "
        f"({curves.rate:.3f} m/s); stance leg red, swing leg blue",
        fontsize=10,
    )
    return fig


FIGURES = {
    "joints": joints_figure,
    "torques": torques_figure,
    "ground_reaction": ground_reaction_figure,
    "swing_foot": swing_foot_figure,
    "zero_dynamics": zero_dynamics_figure,
    "stick_figures": stick_figures_figure,
}


def plot_gait(
    gait: Gait,
    out_dir,
    nodes: int = PLOT_NODES,
    torque_limit: float = TORQUE_LIMIT,
    friction_coefficient: float = FRICTION_COEFFICIENT,
) -> dict[str, Path]:
    """Writes every figure of `FILES` as out_dir/NAME.png; returns name -> path. out_dir must exist."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise ValueError(f"out_dir {out_dir} is not a directory")
    curves = gait_curves(gait, nodes, torque_limit, friction_coefficient)
    paths = {}
    for name, draw in FIGURES.items():
        fig = draw(curves)
        path = out_dir / f"{name}.png"
        fig.savefig(path)
        paths[name] = path
    return paths
