"""A gait pictured: the plotted data are the zero dynamics' and the figures are readable."""

import numpy as np
import pytest

from rabbit_drake import gait_figures
from rabbit_drake.cli import main
from rabbit_drake.gait_figures import FIGURES, FILES, gait_curves, link_points
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import c
from rabbit_drake.params import RabbitParams


@pytest.fixture(scope="module")
def curves():
    return gait_curves(load_gait("wgk2003-0.50"))


def test_link_points_agree_with_the_plant(wgk_model):
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.6, 0.6, (5, 4))
    pts = link_points(wgk_model.params, q)
    for j in range(q.shape[1]):
        assert np.allclose(pts["hip"][:, j], wgk_model.hip_position(q[:, j]), rtol=0, atol=1e-14)
        assert np.allclose(
            pts["swing_foot"][:, j], wgk_model.swing_foot_position(q[:, j]), rtol=0, atol=1e-14
        )
    top = pts["torso_top"] - pts["hip"]
    assert np.allclose(np.hypot(*top), wgk_model.params.torso_length)


def test_curves_agree_with_the_gait_report(curves):
    """The gait file's report was computed at 64 nodes; the figures use 96: the same orbit."""
    r = load_gait("wgk2003-0.50").report
    assert np.abs(curves.u).max() == pytest.approx(r["peak_torque"], rel=1e-3)
    assert curves.friction_ratio.max() == pytest.approx(r["max_friction_ratio"], rel=1e-3)
    assert curves.stance_force[1].min() == pytest.approx(r["min_normal_force"], rel=1e-3)
    assert curves.impact_friction_ratio == pytest.approx(r["impact_friction_ratio"], rel=1e-9)
    assert curves.step_time == pytest.approx(r["step_time"], rel=1e-9)
    assert curves.step_length == pytest.approx(r["step_length"], rel=1e-12)
    assert curves.V_max == pytest.approx(r["V_max"], rel=1e-6)


def test_orbit_is_closed_by_the_impact(curves):
    """theta' after the impact map is the zero dynamics' theta' at the step's start; the feet are on S."""
    assert curves.theta_dot_plus == pytest.approx(curves.theta_dot[0], rel=1e-10)
    assert curves.theta_dot == pytest.approx(curves.theta_dot_at(curves.zeta_plus), rel=1e-12)
    assert curves.swing_foot[1, [0, -1]] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert c @ curves.pose([0.0, 1.0]) == pytest.approx(curves.theta[[0, -1]], abs=1e-14)
    assert curves.pose(curves.zd.s) == pytest.approx(curves.q, abs=1e-12)
    # zeta = xi2^2 / 2 with xi2 = theta' / kappa1 (angular momentum about the stance foot).
    zeta = 0.5 * (curves.theta_dot / curves.zd.kappa1) ** 2
    assert zeta == pytest.approx(curves.zeta_plus - curves.V_zero, rel=1e-10)


def _plotted(ax):
    """(label, x, y, line) of every line drawn on ax."""
    return [
        (line.get_label(), np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float), line)
        for line in ax.lines
    ]


def test_torque_panel_shows_the_gaits_peak_and_the_labelled_limit(curves):
    fig = gait_figures.torques_figure(curves)
    ax_u, ax_f = fig.axes
    torque_lines = [y for label, _, y, _ in _plotted(ax_u) if label.startswith("u")]
    assert len(torque_lines) == 4
    peak = max(np.abs(y).max() for y in torque_lines)
    assert peak == pytest.approx(load_gait("wgk2003-0.50").report["peak_torque"], rel=1e-3)
    labels = [t.get_text() for t in ax_f.get_legend().get_texts()]
    assert "torque limit 150 N m" in labels
    (limit,) = [y for label, _, y, _ in _plotted(ax_f) if label.startswith("torque limit")]
    assert np.all(limit == 100.0)  # the limit is 100 % of itself


def test_friction_cone_is_configurable(tmp_path):
    curves = gait_curves(load_gait("as_built-0.50"), nodes=32, friction_coefficient=0.7)
    fig = gait_figures.ground_reaction_figure(curves)
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert "friction cone, mu = 0.7" in labels
    with pytest.raises(ValueError, match="friction_coefficient must be a positive number"):
        gait_curves(load_gait("as_built-0.50"), friction_coefficient=0)


def test_legends_cover_no_data_and_axes_are_labelled(curves):
    for name, draw in FIGURES.items():
        fig = draw(curves)
        fig.canvas.draw()
        for ax in fig.axes:
            assert ax.get_xlabel() or ax is not fig.axes[-1], name
            assert ax.get_ylabel() or name == "stick_figures", name
            legend = ax.get_legend()
            if legend is None:
                continue
            box = legend.get_window_extent()
            for label, x, y, line in _plotted(ax):
                if len(x) < 2:
                    continue
                pts = line.get_transform().transform(np.column_stack([x, y]))
                inside = (
                    (box.x0 < pts[:, 0]) & (pts[:, 0] < box.x1) & (box.y0 < pts[:, 1]) & (pts[:, 1] < box.y1)
                )
                assert not inside.any(), f"{name}: legend covers {label!r}"


def test_no_periodic_orbit_is_a_clear_error():
    """The 0.50 m/s constraints on a robot with a light torso: rho has no fixed point to walk."""
    from rabbit_drake.virtual_constraints import Gait

    light = RabbitParams.wgk2003().scaled(torso=0.3)
    gait = Gait.from_free(load_gait("wgk2003-0.50").alpha[:, 2:], light, name="light")
    with pytest.raises(ValueError, match="gait 'light' has no periodic orbit"):
        gait_curves(gait)


def test_cli_plot_writes_the_documented_files(tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["plot", "wgk2003-0.30", "--out", str(out), "--nodes", "48"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{name}.png" for name in FILES)
    assert len(lines) == len(FILES) and all(line.startswith(f"wrote {out}/") for line in lines)
    for name in FILES:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plot", "nope", "--out", "{tmp}/x"], "unknown gait 'nope'"),
        (["plot", "wgk2003-0.50", "--out", "{tmp}/file"], "--out {tmp}/file exists and is not a directory"),
        (["plot", "wgk2003-0.50", "--out", "{tmp}/file/sub"], "--out {tmp}/file/sub: cannot write there"),
        (["plot", "wgk2003-0.50", "--out", "{tmp}/x", "--mu", "-1"], "--mu must be a positive number"),
        (["plot", "{tmp}/missing.json", "--out", "{tmp}/x"], "cannot read gait file"),
    ],
)
def test_cli_plot_errors_come_before_the_work(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.setattr(gait_figures, "gait_curves", lambda *a, **k: pytest.fail("work started"))
    (tmp_path / "file").write_text("")
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"rabbit-drake plot: error: {err.split('error: ', 1)[1]}"
    assert message.format(tmp=tmp_path) in err and err.count("\n") == 1
