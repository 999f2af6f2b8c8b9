"""Gait design with SNOPT: from the documented initial guess, by warm start and continuation, its costs."""

import numpy as np
import pytest
from pydrake.autodiffutils import InitializeAutoDiff

from rabbit_drake.autodiff import split
from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gait_design import (
    COST_SCALE,
    COSTS,
    FEASIBILITY_TOLERANCE,
    OPTIMALITY_TOLERANCE,
    POWER_SMOOTHING,
    DesignSpec,
    GaitDesignError,
    InitialGuess,
    WarmStart,
    _Evaluator,
    design_family,
    design_gait,
    design_one,
    design_speed,
    gait_report,
    parse_speeds,
)
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import RabbitModel, c
from rabbit_drake.params import RabbitParams
from rabbit_drake.zero_dynamics import ZeroDynamics, chebyshev_rule


def test_constraint_gradients_match_finite_differences():
    spec = DesignSpec(speed=0.5, nodes=12)
    model = RabbitModel(spec.params)
    x0 = InitialGuess.for_speed(0.5).alpha_free(model, spec.order).reshape(-1)
    ev = _Evaluator(spec, model, None)
    cost, cons = ev._compute(InitializeAutoDiff(x0).flatten())
    values, grad = split(np.concatenate([[cost], cons]))
    h = 1e-6
    fd = np.column_stack(
        [
            (np.concatenate([[a], b]) - np.concatenate([[c], d])) / (2 * h)
            for (a, b), (c, d) in (
                (ev._compute(x0 + h * e), ev._compute(x0 - h * e)) for e in np.eye(len(x0))
            )
        ]
    )
    scale = np.abs(fd).max(axis=1, keepdims=True) + 1e-6
    assert np.abs((grad - fd) / scale).max() < 1e-5


def test_design_from_initial_guess_meets_constraints():
    spec = DesignSpec(speed=0.45, params=RabbitParams.as_built(), nodes=16)
    result = design_speed(spec, seeds=[])  # a robot without known gaits: the documented cold start
    assert result.report["design"]["route"] == "cold start from the documented posture guess"
    report = gait_report(result.gait, spec)  # at 64 nodes, independent of the optimiser's 16
    assert report["violations"] == []
    assert report["rate"] == pytest.approx(0.45, abs=2e-4)
    lo, hi = spec.delta_zero_sq_bounds
    assert lo <= report["delta_zero_sq"] <= hi
    assert report["peak_torque"] <= 150 and report["min_normal_force"] > 0
    assert report["max_friction_ratio"] <= 0.6 + 1e-6
    result.gait.check_impact_invariance()


def test_unreachable_speed_is_a_clear_error():
    with pytest.raises(GaitDesignError, match="no gait found at 2.5 m/s"):
        design_gait(DesignSpec(speed=2.5, nodes=12, max_iterations=25))
    with pytest.raises(ValueError, match="speed must be a positive number"):
        DesignSpec(speed=-0.5)
    with pytest.raises(ValueError, match="beyond what"):
        DesignSpec(speed=10.0)


# ------------------------------------------------------------------ reach, costs, families
def test_design_at_0_2_reaches_from_the_original_shipped_gaits():
    """A cold start fails at 0.2 m/s (SNOPT info 41) though gaits exist there; the warm start does not."""
    seeds = [load_gait("wgk2003-0.50"), load_gait("wgk2003-0.30")]
    result = design_speed(DesignSpec(speed=0.2), seeds)
    r = result.report
    assert r["violations"] == [] and r["has_stable_orbit"]
    assert r["rate"] == pytest.approx(0.2, abs=1e-7)  # at 64 nodes, independent of the optimiser's 24
    assert 0.05 <= r["delta_zero_sq"] <= 0.85
    assert r["peak_torque"] <= 150 and r["max_friction_ratio"] <= 0.595 + 1e-6
    assert "wgk2003-0.30" in r["design"]["route"]
    result.gait.check_impact_invariance()
    # Reproducible: the route gaits.SHIPPED documents for wgk2003-0.20 gives that file, to SNOPT's
    # tolerances (other numpy, scipy or drake releases move the last bits of every evaluation).
    shipped = load_gait("wgk2003-0.20")
    np.testing.assert_allclose(result.gait.alpha, shipped.alpha, rtol=0, atol=FEASIBILITY_TOLERANCE)
    cost = r["design"]["cost_value"]
    assert cost == pytest.approx(shipped.report["design"]["cost_value"], rel=OPTIMALITY_TOLERANCE)


def test_family_of_three_speeds_designs_and_walks():
    rows = design_family([0.15, 0.5, 0.65], DesignSpec(speed=0.5))
    assert [row.speed for row in rows] == [0.15, 0.5, 0.65]
    for row in rows:
        assert row.designed, row.reason
        r = row.gait.report
        assert r["violations"] == [] and r["has_stable_orbit"]
        assert r["rate"] == pytest.approx(row.speed, abs=1e-7)
        run = walk(build_closed_loop(row.gait), 10)
        assert run.status == "walking", run.reason
        assert max(abs(s.rate - row.speed) for s in run.steps) < 1e-4
    # 0.65 m/s lies between the shipped 0.50 and 0.80 gaits (interpolated), 0.15 between 0.10 and 0.20.
    assert "interpolated" in rows[2].gait.report["design"]["route"]
    assert "wgk2003-0.20" in rows[0].gait.report["design"]["route"]


def test_a_speed_without_a_gait_is_a_row_with_its_reason():
    # The torque-optimal 0.5 m/s gait needs 18.5 N m; 10 N m is out of reach.
    spec = DesignSpec(speed=0.5, torque_limit=10.0, max_iterations=100)
    row = design_one(spec, [load_gait("wgk2003-0.50")])
    assert not row.designed and row.gait is None
    assert row.reason.startswith("no gait found at 0.5 m/s for wgk2003") and "peak torque" in row.reason
    d = row.to_dict()
    assert d["designed"] is False and d["delta_zero_sq"] is None and d["reason"] == row.reason


def test_an_infeasible_design_names_the_constraint_that_binds():
    seed = load_gait("wgk2003-0.50")
    with pytest.raises(GaitDesignError) as caught:
        design_gait(DesignSpec(speed=0.5, torque_limit=10.0, max_iterations=100), WarmStart.from_gait(seed))
    assert caught.value.binding.startswith("peak torque") and "(the torque limit)" in caught.value.binding
    assert "\n" not in str(caught.value)


def test_a_tight_torque_limit_holds_between_the_nodes():
    # 20 N m binds at 0.7 m/s (the torque-optimal gait there peaks at 32 N m): the 64-node check must hold.
    seeds = [load_gait("wgk2003-0.50")]
    r = design_speed(DesignSpec(speed=0.7, torque_limit=20.0), seeds).report
    assert r["violations"] == []
    assert r["peak_torque"] == pytest.approx(20.0, rel=2e-3) and r["peak_torque"] <= 20.0 * (1 + 1e-6)
    assert any(a["constraint"].startswith("torque limit") for a in r["design"]["active"])


def test_cost_formulas_on_a_shipped_gait():
    """Each objective is its documented integral on the periodic orbit."""
    gait = load_gait("wgk2003-0.50")
    x = gait.alpha[:, 2:].reshape(-1)
    report = gait_report(gait)
    values = {}
    for cost in COSTS:
        spec = DesignSpec(speed=0.5, nodes=48, cost=cost)
        ev = _Evaluator(spec, RabbitModel(spec.params), None)
        values[cost] = float(ev._compute(x)[0]) * COST_SCALE[cost]
    assert values["torque"] == pytest.approx(report["torque_integral_per_m"], rel=1e-9)
    assert values["robust"] == pytest.approx(
        report["delta_zero_sq"] * report["torque_integral_per_m"], rel=1e-9
    )
    # The smoothed positive part exceeds max(p, 0) by at most eps/2 per joint, 4 eps/2 T / L in all;
    # max(p, 0) has kinks, so the quadratures agree to about 1e-3 only.
    bias = 2 * POWER_SMOOTHING * report["step_time"] / report["step_length"]
    work = report["positive_work_per_m"]
    assert work * (1 - 1e-3) < values["energy"] < work * (1 + 1e-3) + bias


def test_actuator_work_over_a_step_replaces_the_impact_loss():
    """On a periodic orbit the net work of the joint torques equals the kinetic energy the impact takes."""
    gait = load_gait("wgk2003-0.50")
    model = RabbitModel(gait.params)
    zd = ZeroDynamics.of(gait, model, nodes=64)
    zeta_star = float(zd.zeta_star)
    prof = zd.along_step(zd.delta_zero_sq * zeta_star)
    _, Q = chebyshev_rule(64)
    power = np.sum(prof.u * prof.qdot[:4], axis=0)
    net_work = zd.dtheta * (Q[-1] @ (power / (c @ prof.qdot)))
    (q_minus, v_minus), (q_plus, v_plus) = zd.pre_impact_state(zeta_star), zd.post_impact_state(zeta_star)
    loss = model.kinetic_energy(q_minus, v_minus) - model.kinetic_energy(q_plus, v_plus)
    assert loss > 0
    assert net_work == pytest.approx(loss, rel=1e-8)
    assert gait_report(gait)["positive_work_per_m"] * zd.step_length >= net_work


def test_energy_cost_spends_less_work_than_torque_cost():
    seeds = [load_gait("wgk2003-0.50")]
    torque = load_gait("wgk2003-0.50").report
    energy = design_speed(DesignSpec(speed=0.5, cost="energy", nodes=16), seeds).report
    assert energy["violations"] == []
    assert energy["positive_work_per_m"] < 0.8 * gait_report(load_gait("wgk2003-0.50"))["positive_work_per_m"]
    assert energy["torque_integral_per_m"] > torque["torque_integral_per_m"]


def test_robust_cost_lowers_delta_zero_sq():
    seeds = [load_gait("wgk2003-0.50")]
    torque = load_gait("wgk2003-0.50").report
    robust = design_speed(DesignSpec(speed=0.5, cost="robust", nodes=16), seeds).report
    assert robust["violations"] == [] and robust["has_stable_orbit"]
    assert robust["delta_zero_sq"] < torque["delta_zero_sq"] - 0.05
    product = robust["delta_zero_sq"] * robust["torque_integral_per_m"]
    assert product < torque["delta_zero_sq"] * torque["torque_integral_per_m"]


def test_progress_says_where_the_gait_stands():
    spec = DesignSpec(speed=0.5)
    ev = _Evaluator(spec, RabbitModel(spec.params), None)
    gait = load_gait("wgk2003-0.50")

    def line(alpha):
        ev._out = ev._compute(alpha[:, 2:].reshape(-1))
        return ev.progress_line()

    assert "rate 0.5000 m/s (target 0.5)" in line(gait.alpha) and "feasible" in line(gait.alpha)
    unstable = load_gait("wgk2003-0.50-unstable").alpha
    assert "delta_zero^2 1.050" in line(unstable) and "worst: delta_zero^2 within its bounds" in line(
        unstable
    )
    # Beyond the speed band's lower edge (w = -0.32) the orbit is gone: said so, no merit-function values.
    gone = line(gait.at(-0.5).alpha)
    assert "no periodic orbit yet" in gone and "cost" not in gone


def test_parse_speeds():
    assert parse_speeds("0.2:0.8:0.1") == [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
    assert parse_speeds("0.15, 0.5,0.8") == [0.15, 0.5, 0.8]
    for bad in ("0.2:0.8:0.25", "0.8:0.2:0.1", "a,b", "0.2:0.8", "0.1:0.1:0", "0.5,0.5", "-0.1,0.2"):
        with pytest.raises(ValueError, match="speeds"):
            parse_speeds(bad)
