"""The full-order step map's exact Jacobian, its Floquet multipliers (Theorem 2) and the robot's
parameters' sensitivities (issue 30), each against the simulation or finite differences."""

import json

import numpy as np
import pytest

from rabbit_drake import floquet
from rabbit_drake.cli import main
from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.controller import PD, FiniteTime
from rabbit_drake.gaits import STABLE, load_gait
from rabbit_drake.impact import rigid_impact
from rabbit_drake.model import NQ, NU, RabbitModel
from rabbit_drake.orbit import converged_zero_dynamics
from rabbit_drake.parameter_sensitivity import ParameterSensitivities, parameter_sensitivities
from rabbit_drake.params import MODEL_PARAMETERS
from rabbit_drake.step_map import FullModelSettings, analyze, full_order_jacobian, linearise
from rabbit_drake.virtual_constraints import Gait, pre_impact_configuration


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


@pytest.fixture(scope="module")
def star(gait):
    return floquet.fixed_point(gait)[0]


def post_impact(model: RabbitModel, xi: np.ndarray):
    impact = rigid_impact(model, pre_impact_configuration(model, xi[:NU]), xi[NU:])
    return impact.q_plus, impact.v_plus


def test_the_field_is_the_simulations_and_its_tangent_its_derivative(gait, star):
    loop = build_closed_loop(gait, stabiliser=PD())
    context = loop.diagram.CreateDefaultContext()
    plant_context = loop.plant.GetMyMutableContextFromRoot(context)
    field = floquet.ClosedLoopField(gait)
    rng = np.random.default_rng(1)
    q, v = post_impact(field.plant_model, star)
    for x in (np.concatenate([q, v]), np.concatenate([q, v]) + 0.01 * rng.standard_normal(2 * NQ)):
        loop.plant.set_state(plant_context, x[:NQ], x[NQ:])
        simulated = loop.plant.EvalTimeDerivatives(plant_context).CopyToVector()
        assert np.abs(field.value(x) - simulated).max() < 1e-10
        S = rng.standard_normal((2 * NQ, 3))
        f, fS = field.tangent(x, S)
        assert np.abs(f - field.value(x)).max() < 1e-12  # another solve's rounding
        h = 1e-6
        central = np.column_stack([(field.value(x + h * s) - field.value(x - h * s)) / (2 * h) for s in S.T])
        assert np.abs(fS - central).max() < 1e-6 * np.abs(fS).max()


def test_one_step_reaches_the_simulations_pre_impact_state(gait, star):
    # The variational flow integrates the closed loop of `build_closed_loop`: one step from the same
    # post-impact state ends at the same pre-impact state, to the integration accuracy (the simulation's
    # state is where Drake isolated the witness, 1e-8 s; it is carried to p2v = 0 along f here).
    step = floquet.step_derivatives(gait, star, accuracy=1e-10)
    loop = build_closed_loop(gait, stabiliser=PD())
    run = walk(loop, 1, initial_state=post_impact(RabbitModel(gait.params), star), accuracy=1e-10)
    x = run.pre_impact[0]
    model = RabbitModel(gait.params)
    foot, foot_rate, _, _ = model.walking_kinematics(x)
    x = x - floquet.ClosedLoopField(gait).value(x) * foot[1] / foot_rate[1]
    assert np.abs(x - step.x_minus).max() < 1e-8
    assert step.rate == pytest.approx(run.steps[0].rate, abs=1e-8)  # the simulation's event time to 1e-8 s
    assert np.abs(step.xi_next - star).max() < 1e-9  # the fixed point, to the integration accuracy


def test_exact_jacobian_agrees_with_finite_differences(gait):
    # Central differences (h = 1e-3, accuracy 1e-8) are good to about 2e-4 (README): measured 2.2e-5 here,
    # and 4e-7 with h = 1e-4 at accuracy 1e-11.
    exact = floquet.floquet_multipliers(gait)
    fd = full_order_jacobian(gait, workers=2)
    assert np.abs(exact.jacobian - fd).max() < 1e-4
    assert np.abs(exact.jacobian).max() > 1  # the comparison is not of zeros
    tight = floquet.floquet_multipliers(gait, accuracy=1e-10)
    assert np.abs(exact.jacobian - tight.jacobian).max() < 1e-6  # measured 4e-8 at the default 1e-7


@pytest.mark.parametrize("name", STABLE)
def test_theorem_2_delta_zero_sq_is_a_floquet_multiplier(name):
    # Measured 3e-10 to 1.0e-9 on every stable shipped gait at the default accuracy 1e-7 (3e-11 to 1e-10 at
    # 1e-8; central differences of the Poincare map: 4.7e-8 on wgk2003-0.50, 5.1e-4 on as_built-0.20); the
    # transverse multipliers 6e-8 to 4.4e-4 under PD.
    gait = load_gait(name)
    result = floquet.floquet_multipliers(gait)
    assert result.zero_dynamics_index == 0 and result.multipliers.size == 2 * NQ - 1
    assert abs(result.zero_dynamics_multiplier - result.delta_zero_sq) < 1e-8
    assert np.abs(result.transverse).max() < 1e-3
    assert result.fixed_point_residual < 1e-8  # measured 5e-11 to 9e-10
    data = result.to_dict()
    assert data["zero_dynamics_multiplier"]["difference"] == abs(
        result.zero_dynamics_multiplier - result.delta_zero_sq
    )
    assert [e["abs"] for e in data["floquet_multipliers"]] == sorted(
        (abs(m) for m in result.multipliers), reverse=True
    )


def test_the_finite_time_stabiliser_has_no_exact_jacobian(gait):
    settings = FullModelSettings(stabiliser=FiniteTime())
    with pytest.raises(ValueError, match=r"not differentiable on Z.*jacobian='fd'"):
        analyze(gait, settings=settings)
    with pytest.raises(ValueError, match="not differentiable on Z"):
        floquet.floquet_multipliers(gait, FiniteTime())
    with pytest.raises(ValueError, match="not differentiable on Z"):
        analyze(gait, full_order=False, parameter_sensitivity=True, settings=settings)
    with pytest.raises(ValueError, match="jacobian must be one of exact, fd, got 'ad'"):
        analyze(gait, jacobian="ad")


@pytest.fixture(scope="module")
def table(gait) -> ParameterSensitivities:
    return parameter_sensitivities(gait)


def test_exact_b1_b2_are_the_zero_dynamics(gait, table):
    lin = linearise(gait)
    assert table.b1 == pytest.approx(lin.b1, rel=1e-8)  # measured 1.1e-10
    assert table.b2 == pytest.approx(lin.b2, rel=1e-8)
    assert table.floquet.zero_dynamics_multiplier.real == pytest.approx(table.delta_zero_sq, abs=1e-8)
    assert [e.parameter for e in table.entries] == list(MODEL_PARAMETERS)


def modelled(gait: Gait, params) -> np.ndarray:
    """(rate*, delta_zero^2) of the gait re-completed for `params` (the robot changed, correctly modelled)."""
    zd = converged_zero_dynamics(Gait.from_free(gait.alpha[:, 2:], params, delta_alpha=gait.delta_alpha))
    return np.array([zd.converged_rate(zd.zeta_star), zd.delta_zero_sq])


def mismatched_fixed_point(gait: Gait, params, start: np.ndarray, J: np.ndarray):
    """The fixed point of the full-order map with the plant on `params` and the controller on the gait's
    model, by Newton steps (the nominal Jacobian) on one-step simulations: xi*, its rate, the iterations."""
    model = RabbitModel(params)
    loop = build_closed_loop(gait, plant_params=params, stabiliser=PD())
    xi = start
    for iteration in range(8):
        run = walk(loop, 1, initial_state=post_impact(model, xi), accuracy=1e-9)
        residual = floquet.section_point(run.pre_impact[0]) - xi
        if np.abs(residual).max() < 1e-10:
            return xi, run.steps[0].rate, iteration
        xi = xi + np.linalg.solve(np.eye(2 * NQ - 1) - J, residual)
    raise AssertionError(f"no fixed point for {params.name}")


def test_parameter_sensitivities_against_finite_differences(gait, star, table):
    # Every entry: the modelled ones against central differences of the converged zero dynamics of the
    # re-completed gait (h = 1e-4 relative; they agree to 1e-8); the plant-alone ones against the fixed
    # points of the mismatched full-order map found in one-step simulations (rate) and the exact
    # multiplier there (h = 1e-3 relative; they agree to 2e-6 relative, or 1e-8 absolute).
    J = table.floquet.jacobian
    for e in table.entries:
        h = 1e-4 * e.value
        up, down = (gait.params.with_parameter(e.parameter, e.value + s * h) for s in (1, -1))
        d_rate, d_multiplier = (modelled(gait, up) - modelled(gait, down)) / (2 * h)
        assert e.modelled_rate == pytest.approx(d_rate, rel=1e-6, abs=1e-8), e.parameter
        assert e.modelled_multiplier == pytest.approx(d_multiplier, rel=1e-6, abs=1e-8), e.parameter
        h = 1e-3 * e.value
        rates, multipliers = [], []
        for sign in (1, -1):
            params = gait.params.with_parameter(e.parameter, e.value + sign * h)
            xi, rate, _ = mismatched_fixed_point(gait, params, star, J)
            rates.append(rate)
            step = floquet.step_derivatives(gait, xi, plant_params=params)
            multipliers.append(floquet.sorted_eigenvalues(step.jacobian)[0].real)
        assert e.mismatch_rate == pytest.approx((rates[0] - rates[1]) / (2 * h), rel=1e-4, abs=1e-6), (
            e.parameter
        )
        d_multiplier = (multipliers[0] - multipliers[1]) / (2 * h)
        assert e.mismatch_multiplier == pytest.approx(d_multiplier, rel=1e-4, abs=1e-6), e.parameter


def test_one_percent_in_simulation(gait, table):
    # The README's check: the tibias' centres of mass 1 % further from the knee on the simulated robot alone
    # (the controller keeps the design model), walked from
    # the nominal orbit until the rate settles; the rate moves as the table predicts (to second order).
    entry = table.entry("tibia_com")
    params = gait.params.with_parameter("tibia_com", 1.01 * entry.value)
    run = walk(build_closed_loop(gait, plant_params=params, stabiliser=PD()), 40, accuracy=1e-9)
    moved = run.steps[-1].rate - table.rate
    predicted = entry.per_percent()["mismatch_rate"]
    assert moved == pytest.approx(predicted, rel=0.01)  # measured 0.18 % apart: the second-order term
    assert abs(run.steps[-1].rate - run.steps[-2].rate) < 1e-8


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_analyze_reports_the_floquet_multipliers(capsys, gait, table, monkeypatch):
    code, out, _ = run(capsys, "analyze", "--gait", "wgk2003-0.50", "--json", "--workers", "1")
    assert code == 0
    data = json.loads(out)
    assert data["full_order_jacobian"]["method"] == "exact"
    assert data["full_order_eigenvalues"] == data["floquet_multipliers"]  # the old name, for one release
    assert len(data["floquet_multipliers"]) == 9
    assert data["zero_dynamics_multiplier"]["index"] == 0
    assert data["zero_dynamics_multiplier"]["difference"] < 1e-8
    assert "sensitivity" in data and "parameter_sensitivities" not in data
    # The table, from the API (computed once in this module) through the command.
    import rabbit_drake.parameter_sensitivity as module

    monkeypatch.setattr(module, "parameter_sensitivities", lambda gait, workers: table)
    code, out, _ = run(capsys, "analyze", "--gait", "wgk2003-0.50", "--parameter-sensitivity", "--json")
    data = json.loads(out)
    assert data["parameter_sensitivities"] == json.loads(json.dumps(table.to_dict()))
    assert data["floquet_multipliers"] == floquet.complex_list(table.floquet.multipliers)
    code, out, _ = run(
        capsys, "analyze", "--gait", "wgk2003-0.50", "--parameter-sensitivity", "--no-full-order"
    )
    assert code == 0 and "| tibia_com | 0.128 |" in out and "exact b1 = " in out


def test_cli_analyze_bad_input_is_one_line(capsys, tmp_path, gait):
    for argv, message in (
        (["--jacobian", "ad"], "--jacobian must be one of exact, fd, got 'ad'"),
        (
            ["--jacobian", "fd", "--no-full-order"],
            "--jacobian chooses how the full-order map is differentiated",
        ),
    ):
        code, out, err = run(capsys, "analyze", "--gait", "wgk2003-0.50", *argv)
        assert code == 2 and out == "" and err.startswith(f"rabbit-drake analyze: error: {message}"), err
        assert err.count("\n") == 1, err
    alpha = gait.alpha.copy()
    alpha[1, 2:5] -= 0.6  # the swing leg lags: no periodic orbit (test_pi)
    path = Gait(alpha, gait.theta_plus, gait.theta_minus, gait.params, "broken").save(
        tmp_path / "broken.json"
    )
    for extra in ([], ["--jacobian", "fd"], ["--parameter-sensitivity"]):
        code, out, err = run(capsys, "analyze", "--gait", str(path), *extra)
        assert code == 2 and out == "" and err.count("\n") == 1, err
        assert err.startswith("rabbit-drake analyze: error: gait 'broken' has no periodic orbit"), err
