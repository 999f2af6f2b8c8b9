"""The periodic orbit converged: extrema against dense sampling, the step time against refined node
rules, and a speed band whose edges no longer move when the quadrature is refined."""

import numpy as np
import pytest

from rabbit_drake import orbit
from rabbit_drake.gait_design import gait_report
from rabbit_drake.gaits import SHIPPED, design_spec, load_gait
from rabbit_drake.model import RabbitModel
from rabbit_drake.orbit import converged_orbit, orbit_figures
from rabbit_drake.speed_band import speed_band
from rabbit_drake.zero_dynamics import ZeroDynamics, chebyshev_coefficients, chebyshev_rule


def dense(zd, zeta_plus, points=20001):
    s = np.linspace(0.0, 1.0, points)
    return s, zd.motion(s, zeta_plus)


@pytest.mark.parametrize("name", ["wgk2003-0.50", "as_built-0.80"])
def test_extrema_match_dense_sampling_of_the_model(name):
    gait = load_gait(name)
    zd, fig = converged_orbit(gait, swing_clearance=0.03)
    s, m = dense(zd, fig.zeta_plus)
    F_T, F_N = m.stance_force
    inside = (s > 0) & (s < 1)
    # p2v / (s (1 - s)) has its infimum at an end on some gaits: sample the limits there too.
    h = 1e-8
    ends = zd.motion([h, 1 - h], fig.zeta_plus).swing_foot[1] / (h * (1 - h))
    sampled = {
        "peak_torque": np.abs(m.u).max(),
        "min_normal_force": F_N.min(),
        "max_friction_ratio": np.max(np.abs(F_T) / F_N),
        "min_swing_height_ratio": min(np.min(m.swing_foot[1][inside] / (s * (1 - s))[inside]), ends.min()),
        "min_swing_clearance_margin": np.min(m.swing_foot[1] - 0.12 * s * (1 - s)),
    }
    for key, value in sampled.items():
        found = getattr(fig, key)
        # Dense sampling can only miss the extremum (by ~1e-9 here; the ends' limits by ~1e-8), never beat it.
        assert found.value == pytest.approx(value, abs=1e-6), key
        better = found.value >= value if key.startswith(("peak", "max")) else found.value <= value
        assert better or abs(found.value - value) < 1e-7, key
        assert found.error < 1e-9 * max(1.0, abs(found.value)), key
    # The torque's joint and phase are where the model has it.
    j, at = fig.peak_torque.row, fig.peak_torque.s
    assert abs(zd.motion([at], fig.zeta_plus).u[j, 0]) == pytest.approx(fig.peak_torque.value, rel=1e-14)


def test_gait_report_peak_torque_was_low_at_64_nodes_and_now_is_not():
    gait = load_gait("wgk2003-0.50")
    report = gait_report(gait)
    zd = ZeroDynamics.of(gait, nodes=64)
    zeta_plus = float(zd.delta_zero_sq * zd.zeta_star)
    at_nodes = np.abs(zd.along_step(zeta_plus).u).max()  # what the report said: 18.48725 N m
    assert report["peak_torque"] - at_nodes == pytest.approx(7.4e-3, abs=2e-4)
    _, m = dense(zd, zeta_plus)
    assert report["peak_torque"] == pytest.approx(np.abs(m.u).max(), abs=1e-6)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_reports_are_the_converged_reports(name):
    gait = load_gait(name)
    report = gait_report(gait, design_spec(name))
    for key, value in gait.report.items():
        if key == "design":
            continue
        if isinstance(value, float):
            assert report[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert report[key] == value, key


def test_interpolants_reproduce_the_nodes_and_converge():
    s, _ = chebyshev_rule(16)
    f = np.exp(np.sin(3 * s))
    coefficients = chebyshev_coefficients(f)
    assert np.polynomial.chebyshev.chebval(2 * s - 1, coefficients) == pytest.approx(f, abs=1e-14)
    x = np.linspace(0, 1, 101)
    fine = chebyshev_coefficients(np.exp(np.sin(3 * chebyshev_rule(64)[0])))
    assert np.polynomial.chebyshev.chebval(2 * x - 1, fine) == pytest.approx(np.exp(np.sin(3 * x)), abs=1e-14)
    gait = load_gait("wgk2003-0.50")
    coarse, refined = ZeroDynamics.of(gait, nodes=64), ZeroDynamics.of(gait, nodes=128)
    assert coarse.interpolation_error < orbit.INTERPOLATION_TOLERANCE
    assert coarse.V_zero_at(x) == pytest.approx(refined.V_zero_at(x), rel=1e-12)
    assert coarse.kappa1_at(x) == pytest.approx(refined.kappa1_at(x), rel=1e-12)
    # V_max is the interpolant's maximum: no node above it, and no dense sample either.
    assert coarse.V_max >= np.max(coarse.V_zero) and coarse.V_max >= np.max(coarse.V_zero_at(x))
    assert coarse.V_max == pytest.approx(refined.V_max, rel=1e-13)


def test_step_time_near_the_existence_boundary_is_converged():
    """At w = -0.322 on wgk2003-0.50, zeta+ is 1e-4 relative above max V_zero: 32 nodes give a rate of
    0.1561 m/s; the converged step time agrees with node rules of 1024 and 2048 nodes."""
    gait = load_gait("wgk2003-0.50")
    model = RabbitModel(gait.params)

    def zd(nodes):
        return ZeroDynamics.of(gait, model, w=-0.322, delta_alpha=gait.delta_alpha, nodes=nodes)

    node_rule = {n: float(zd(n).rate(zd(n).zeta_star)) for n in (32, 1024, 2048)}
    assert node_rule[32] == pytest.approx(0.1561, abs=1e-4)
    assert node_rule[1024] == pytest.approx(node_rule[2048], rel=1e-8)
    for n in (64, 128):
        z = zd(n)
        assert z.converged_rate(float(z.zeta_star)) == pytest.approx(node_rule[2048], rel=1e-8)
    # Where the orbit is well inside its existence, the node rule and the quadrature agree.
    z = ZeroDynamics.of(gait, model, nodes=64)
    zeta_plus = float(z.delta_zero_sq * z.zeta_star)
    assert z.converged_step_time(zeta_plus) == pytest.approx(float(z.step_time(zeta_plus)), rel=1e-11)


def test_speed_band_edges_do_not_move_when_the_quadrature_is_refined(monkeypatch):
    gait = load_gait("wgk2003-0.50")
    band = speed_band(gait)
    monkeypatch.setattr(orbit, "START_NODES", 128)
    refined = speed_band(gait)
    assert refined.rate_low == pytest.approx(band.rate_low, abs=1e-6)
    assert refined.rate_high == pytest.approx(band.rate_high, abs=1e-6)
    assert (refined.limit_low, refined.limit_high) == (band.limit_low, band.limit_high)
    # The 32-node band of the node rule was off at both edges (0.155 and 0.7919 m/s).
    assert band.rate_low < 0.155 - 0.03 and band.rate_high < 0.7919 - 4e-4
    # At the upper edge the friction ratio reaches mu = 0.6 between nodes: dense sampling agrees.
    z = ZeroDynamics.of(gait, w=band.w_high, delta_alpha=gait.delta_alpha, nodes=64)
    F_T, F_N = dense(z, float(z.delta_zero_sq * z.zeta_star))[1].stance_force
    assert np.max(np.abs(F_T) / F_N) == pytest.approx(0.6, abs=1e-6)


def test_orbit_figures_need_a_float_orbit():
    gait = load_gait("wgk2003-0.50-unstable")
    zd = ZeroDynamics.of(gait, nodes=64)
    fig = orbit_figures(zd)  # unstable but periodic: figures exist
    assert fig.peak_torque.value > 100
    with pytest.raises(ValueError, match="s must be phases in"):
        zd.motion([1.5], fig.zeta_plus)
    with pytest.raises(ValueError, match="too small"):
        zd.motion([0.5], 0.0)
    with pytest.raises(ValueError, match="kind must be"):
        orbit.extremum(zd, zd.V_zero, zd.V_zero_at, "largest")
