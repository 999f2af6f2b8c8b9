"""Event-based PI control (paper section III): the supervisor, the linearised step map, the gains."""

import dataclasses
import json
import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from rabbit_drake.cli import main
from rabbit_drake.closed_loop import HipForce, PiSettings, build_closed_loop, walk
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import RabbitModel
from rabbit_drake.step_map import (
    check_gains,
    closed_loop_matrix,
    full_order_jacobian,
    linearise,
    recommend_gains,
    sensitivities,
    sorted_eigenvalues,
    spectral_radius,
    verify_linearisation,
)
from rabbit_drake.supervisor import EventPiSupervisor, PiGains, SetpointSchedule
from rabbit_drake.virtual_constraints import Gait
from rabbit_drake.walking import StepRecord
from rabbit_drake.zero_dynamics import ZeroDynamics

PAPER = PiGains(5.0, 2.0)


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


@pytest.fixture(scope="module")
def lin(gait):
    return linearise(gait)


def test_autodiff_linearisation_matches_full_simulations(gait, lin):
    # Central differences (h = 1e-3) of one-step simulations at accuracy 1e-8 agree with AutoDiffXd
    # to 9e-6 (a11), 2.2e-5 (b1), 3.7e-6 (a21) and 1.6e-5 (b2) relative.
    fd = verify_linearisation(gait, table=False)
    for name in ("a11", "b1", "a21", "b2"):
        assert getattr(lin, name) == pytest.approx(fd[name], rel=5e-5), name
    assert lin.a11 == pytest.approx(lin.delta_zero_sq, rel=1e-12)
    assert lin.dc_gain == pytest.approx(lin.a21 * lin.b1 + lin.b2 * (1 - lin.a11))
    assert lin.dc_gain != 0


def test_sensitivity_table(gait, lin):
    table = sensitivities(gait)
    assert [(s.i, s.k) for s in table] == [(i, k) for i in range(1, 5) for k in range(2, 5)]
    # Every entry against central differences of the restricted Poincare map and the rate (eq. 23)
    # in alpha_k^i (3e-10 relative here; 1e-7 leaves room for the differences' rounding).
    model = RabbitModel(gait.params)
    zeta_star = float(ZeroDynamics.of(gait, model).zeta_star)
    h = 1e-5
    for s in table:
        e = np.zeros_like(gait.alpha)
        e[s.i - 1, s.k] = 1.0
        plus, minus = (ZeroDynamics.of(gait, model, w=w, delta_alpha=e) for w in (h, -h))
        assert s.drho == pytest.approx((plus.rho(zeta_star) - minus.rho(zeta_star)) / (2 * h), rel=1e-7)
        assert s.dvbar == pytest.approx((plus.rate(zeta_star) - minus.rate(zeta_star)) / (2 * h), rel=1e-7)
    paper_choice = next(s for s in table if (s.i, s.k) == (2, 3))
    # delta_alpha = e_{2,3} makes b1 and b2 exactly these two entries.
    assert paper_choice.drho == pytest.approx(lin.b1, rel=1e-10)
    assert paper_choice.dvbar == pytest.approx(lin.b2, rel=1e-10)
    assert paper_choice.satisfies_condition


def test_full_order_poincare_map_theorem_2(gait, lin):
    # Theorem 2: one eigenvalue is delta_zero^2 (measured 2.5e-6 from it with the PD stabiliser's
    # finite gains), the transversal ones are near zero (measured 1.2e-5 and below).
    eig = np.abs(sorted_eigenvalues(full_order_jacobian(gait)))
    assert eig[0] == pytest.approx(lin.delta_zero_sq, rel=1e-4)
    assert np.all(eig[1:] < 1e-3)


def test_pool_workers_give_the_serial_numbers(gait):
    # The full-order Jacobian's columns are data (a gait and numbers): each spawned worker builds its
    # own closed loop and walks from fresh contexts, so the columns are bit for bit the serial ones.
    import multiprocessing
    import os

    from rabbit_drake.parallel import Workers

    serial = full_order_jacobian(gait, workers=1)
    seen = []  # `meanwhile` runs once, in this process, while the workers compute
    meanwhile = lambda: seen.append((os.getpid(), len(multiprocessing.active_children())))  # noqa: E731
    with Workers("processes", 2) as pool:
        pooled = full_order_jacobian(gait, workers=pool, meanwhile=meanwhile)
        assert len(seen) == 1 and seen[0][0] == os.getpid() and seen[0][1] == 2
        again = verify_linearisation(gait, table=False, workers=pool)
    assert np.array_equal(serial, pooled)
    assert again == verify_linearisation(gait, table=False, workers=1)
    with Workers("dask-local", 2) as cluster:  # the same items on Dask
        assert np.array_equal(serial, full_order_jacobian(gait, workers=cluster))
    assert len(np.unique(serial)) > 10  # the columns differ, and so do their runs
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="workers must be an integer >= 1"):
            full_order_jacobian(gait, workers=bad)
        with pytest.raises(ValueError, match="workers must be an integer >= 1"):
            verify_linearisation(gait, workers=bad)


def test_workers_map_in_order_with_meanwhile_and_in_a_daemon():
    import math

    from rabbit_drake.parallel import Workers

    order = []
    with Workers("serial") as here:  # without workers, `meanwhile` before the items
        here.map(order.append, range(2), meanwhile=lambda: order.append("meanwhile"))
        assert order == ["meanwhile", 0, 1]
        with pytest.raises(ValueError, match="meanwhile must be a function of no arguments, got 5"):
            here.map(order.append, range(2), meanwhile=5)  # before any work
    assert order == ["meanwhile", 0, 1]
    # In a daemonic process (a Dask worker, say), which may not have children, the items stay in it.
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    answers = context.Queue()
    daemon = context.Process(target=_squares_in_a_pool, args=(answers,), daemon=True)
    daemon.start()
    assert answers.get(timeout=60) == [0.0, 1.0, 2.0, 3.0]
    daemon.join(timeout=60)
    assert daemon.exitcode == 0
    assert math.isclose(Workers("processes", 2).map(math.sqrt, [4.0])[0], 2.0)


def _squares_in_a_pool(answers):
    import math

    from rabbit_drake.parallel import Workers

    with Workers("processes", 2) as pool:
        assert pool.here
        answers.put(pool.map(math.sqrt, [0.0, 1.0, 4.0, 9.0]))


def estimated_spectral_radius(errors: np.ndarray) -> float:
    """Max |root| of the 3rd-order linear recurrence fitted to a sequence (the closed loop is 3-D)."""
    e = np.asarray(errors)
    A = np.column_stack([e[2:-1], e[1:-2], e[:-3]])
    coeffs = np.linalg.lstsq(A, e[3:], rcond=None)[0]
    return float(np.max(np.abs(np.roots(np.r_[1.0, -coeffs]))))


@pytest.mark.parametrize("setpoint", [0.55, 0.45])
def test_pi_regulates_the_rate(gait, lin, setpoint):
    radius = spectral_radius(lin, PAPER.Kp, PAPER.KI)
    assert radius < 1  # so the paper's gains are used
    pi = PiSettings(PAPER, SetpointSchedule.constant(setpoint))
    result = walk(build_closed_loop(gait, pi=pi), 30)
    assert result.status == "walking"
    rates = result.rates()
    assert abs(rates[-1] - setpoint) < 1e-3 and abs(rates[-5:] - setpoint).max() < 1e-3
    # The error decays at the predicted rate once it is small (the linear regime).
    observed = estimated_spectral_radius(rates[4:24] - setpoint)
    assert observed == pytest.approx(radius, rel=0.10)
    assert all(s.setpoint == setpoint for s in result.steps)


def test_supervisor_disabled_reproduces_nominal_run(gait):
    nominal = walk(build_closed_loop(gait), 4)
    idle = PiSettings(PAPER, SetpointSchedule.constant(0.5), from_step=100)
    with_idle = walk(build_closed_loop(gait, pi=idle), 4)
    assert [s.t_impact for s in with_idle.steps] == [s.t_impact for s in nominal.steps]
    assert [s.rate for s in with_idle.steps] == [s.rate for s in nominal.steps]
    assert all(s.w == 0.0 and s.setpoint is None for s in with_idle.steps)


def test_supervisor_updates_once_per_step(gait):
    pi = PiSettings(PAPER, SetpointSchedule.constant(0.55), from_step=3)
    result = walk(build_closed_loop(gait, pi=pi), 5)
    steps = result.steps
    assert steps[0].w == 0.0 and steps[1].w == 0.0  # before the supervisor acts
    # The update at the end of step 2 sets w for step 3: Kp (eta* - eta_2) + KI * 0.
    assert steps[2].w == pytest.approx(PAPER.Kp * (0.55 - steps[1].rate), rel=1e-9)
    assert steps[2].e == pytest.approx(0.55 - steps[1].rate, rel=1e-9)
    expected_w = PAPER.Kp * (0.55 - steps[2].rate) + PAPER.KI * steps[2].e
    assert steps[3].w == pytest.approx(expected_w, rel=1e-9)


def test_w_is_piecewise_constant_and_changes_only_at_impacts(gait):
    """Eq. (21): w is held during a step; the supervisor's update at heel strike sets the next one."""
    pi = PiSettings(PAPER, SetpointSchedule.constant(0.55))
    loop = build_closed_loop(gait, pi=pi)
    result = walk(loop, 5)
    t, x = result.logs["pi_state"]
    w = x[1]
    impacts = np.array([s.t_impact for s in result.steps])
    changes = np.flatnonzero(np.diff(w) != 0) + 1
    # One change per impact (the rate error is never exactly zero), in the first sample after it.
    assert len(changes) == len(impacts)
    for j, t_imp in zip(changes, impacts):
        assert t[j - 1] <= t_imp < t[j] and t[j] - t_imp < 0.01
    # Between changes w is exactly the value the step record reports for that step.
    bounds = np.r_[0, changes, len(t)]
    for k, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        assert np.all(w[lo:hi] == w[lo])
        if k < len(result.steps):
            assert w[lo] == result.steps[k].w
    # The eta the supervisor saw at each impact is that step's rate.
    assert np.allclose(x[2, changes], result.rates(), rtol=1e-12)


def test_w_is_the_new_one_from_the_impact_on():
    """All discrete updates of one instant are computed from one context: a system reading w at the
    impact (the plant's check of the stance force where the next integrator step starts) must see
    the w that the update at that impact sets, not the old one."""
    supervisor = EventPiSupervisor(PAPER, SetpointSchedule.constant(0.55))
    context = supervisor.CreateDefaultContext()
    record = np.zeros(StepRecord.SIZE)
    record[[StepRecord.STEP_COUNT, StepRecord.STEP_LENGTH, StepRecord.STEP_TIME]] = 1, 0.36, 0.72
    supervisor.get_step_record_input_port().FixValue(context, record)
    expected = PAPER.Kp * (0.55 - 0.5)
    # Before the per-step update has run (its state still holds w = 0 for step 1).
    assert context.get_discrete_state(0).GetAtIndex(EventPiSupervisor.W) == 0.0
    assert supervisor.get_w_output_port().Eval(context)[0] == pytest.approx(expected, rel=1e-12)
    e, w, eta, eta_star = supervisor.get_pi_state_output_port().Eval(context)
    assert (e, w, eta, eta_star) == pytest.approx((0.55 - 0.5, expected, 0.5, 0.55), rel=1e-12)
    # The per-step update (one simulator step) stores exactly that, and the output stays. Until the
    # next impact it changes nothing (an applied update would invalidate every value that depends
    # on the discrete state, at every integrator step).
    simulator = Simulator(supervisor, context)
    simulator.AdvanceTo(1e-3)
    stored = context.get_discrete_state(0).GetAtIndex(EventPiSupervisor.W)
    assert stored == pytest.approx(expected, rel=1e-12)
    assert supervisor.get_w_output_port().Eval(context)[0] == stored
    simulator.AdvanceTo(5e-3)
    assert simulator.get_num_discrete_updates() == 1


def test_the_stance_check_at_an_impact_sees_the_torques_of_the_new_w(gait, stance_check_torques):
    """With delta_alpha on Bezier coefficient 2 (which `--optimise-delta-alpha` may choose), w moves
    d2hd/ds2 at s = 0, so the torques jump with w at the impact: the plant's check where the first
    integrator step of a step starts must see the torques that then act (81 N m apart before)."""
    checked, acting = stance_check_torques
    delta_alpha = np.array(gait.delta_alpha)
    delta_alpha[1, 2] = 0.5
    moved = dataclasses.replace(gait, delta_alpha=delta_alpha)
    result = walk(build_closed_loop(moved, pi=PiSettings(PAPER, SetpointSchedule.constant(0.6))), 4)
    assert result.status == "walking" and len({s.w for s in result.steps}) == 4
    assert sorted(checked) == sorted(acting) == [0, 1, 2, 3, 4]
    for step in checked:
        np.testing.assert_array_equal(checked[step], acting[step])


def test_supervisor_checks_its_arguments_first():
    with pytest.raises(ValueError, match=r"gains must be PiGains\(Kp, KI\)"):
        EventPiSupervisor((5, 2), SetpointSchedule.constant(0.5))
    with pytest.raises(ValueError, match="setpoint must be a SetpointSchedule"):
        EventPiSupervisor(PAPER, 0.5)


def test_hip_force_starts_at_its_step(gait):
    result = walk(build_closed_loop(gait, hip_force=HipForce((-3.0, 0.0), from_step=3)), 4)
    rates = result.rates()
    assert rates[0] == pytest.approx(0.5, abs=1e-4) and rates[1] == pytest.approx(0.5, abs=1e-4)
    assert rates[2] < 0.5 - 1e-3 and rates[3] < rates[2]


def test_parameter_mismatch_changes_the_rate_only_in_the_plant(gait):
    actual = gait.params.scaled(torso=1.1, femur=0.9, tibia=1.1)
    loop = build_closed_loop(gait, plant_params=actual)
    assert loop.controller.model.params == gait.params and loop.plant.model.params == actual
    result = walk(loop, 3)
    assert abs(result.rates()[-1] - 0.5) > 1e-3


def test_remark5_k3_stabilises_an_unstable_orbit():
    gait = load_gait("wgk2003-0.50-unstable")
    lin = linearise(gait)
    assert lin.a11 > 1
    rec = recommend_gains(lin, use_K3=True)
    assert rec["spectral_radius"] < 1
    assert spectral_radius(lin, 0.0, 0.0) > 1  # no control: unstable
    zd = ZeroDynamics.of(gait)
    start = zd.post_impact_state(1.02 * zd.zeta_star)
    drift = walk(build_closed_loop(gait), 12, initial_state=start).rates()
    assert drift[-1] - 0.5 > 1.5 * (drift[0] - 0.5)  # the error grows without control
    pi = PiSettings(PiGains(rec["Kp"], rec["KI"], rec["K3"]), SetpointSchedule.constant(0.5))
    held = walk(build_closed_loop(gait, pi=pi), 25, initial_state=start).rates()
    assert abs(held[-1] - 0.5) < 2e-3


def test_closed_loop_matrix_layout(lin):
    A = closed_loop_matrix(lin, 2.0, 1.0, 0.5)
    assert np.allclose(A[0], [lin.a11 + lin.b1 * 0.5, -lin.b1 * 2.0, lin.b1 * 1.0])
    assert np.allclose(A[2], [0.0, -1.0, 1.0])


@pytest.mark.parametrize(
    "text, message",
    [
        ("nan", "finite"),
        ("-0.1", ">= 0"),
        ("6:0.4,3:0.3", "strictly increasing"),
        ("6-0.4", "malformed"),
        ("0:0.4", "integers >= 1"),
        ("", "set-point must be"),
    ],
)
def test_bad_setpoints(text, message):
    with pytest.raises(ValueError, match=message):
        SetpointSchedule.parse(text)


def test_schedule_and_gains_parse():
    s = SetpointSchedule.parse("6:0.40,21:0.30,36:0")
    assert (s.at(5), s.at(6), s.at(20), s.at(21), s.at(40)) == (None, 0.4, 0.4, 0.3, 0.0)
    assert PiGains.parse("5,2") == PiGains(5.0, 2.0)
    for bad in ("5", "5,x", "1,2,3,4", "inf,2"):
        with pytest.raises(ValueError, match="gains|finite"):
            PiGains.parse(bad)
    with pytest.raises(ValueError, match="from_step"):
        EventPiSupervisor(PAPER, SetpointSchedule.constant(0.5), from_step=0)


def test_unstable_gains_warn(lin):
    with pytest.warns(RuntimeWarning, match="Kp = 100, KI = 50 do not stabilise"):
        check_gains(lin, PiGains(100.0, 50.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_gains(lin, PAPER) == pytest.approx(spectral_radius(lin, 5.0, 2.0))
    # Remark 5's K3 counts in the radius and is named.
    with_k3 = PiGains(5.0, 2.0, 1.0)
    with pytest.warns(RuntimeWarning, match=r"Kp = 5, KI = 2, K3 = 1 do not stabilise .* 64\.5"):
        assert check_gains(lin, with_k3) == pytest.approx(spectral_radius(lin, 5.0, 2.0, 1.0))


def test_gait_without_fixed_point_is_a_clear_error(gait):
    alpha = gait.alpha.copy()
    alpha[1, 2:5] -= 0.6  # the swing leg lags: the robot cannot gain the energy it loses
    broken = Gait(alpha, gait.theta_plus, gait.theta_minus, gait.params, "broken")
    zd = ZeroDynamics.of(broken)
    assert not zd.has_fixed_point and 0 < zd.delta_zero_sq < 1
    # No orbit, so no domain of attraction, although 0 < delta_zero^2 < 1.
    assert all(np.isnan(zd.domain_of_attraction()))
    with pytest.raises(ValueError, match="no fixed point"):
        linearise(broken)


def test_cli_analyze_and_pi_simulate(capsys, tmp_path):
    figure = tmp_path / "gains.png"
    assert (
        main(["analyze", "--gait", "wgk2003-0.50", "--json", "--no-full-order", "--figure", str(figure)]) == 0
    )
    data = json.loads(capsys.readouterr().out)
    for key in (
        "delta_zero_sq",
        "zeta_star",
        "a11",
        "b1",
        "a21",
        "b2",
        "dc_gain",
        "sensitivity",
        "closed_loop",
        "recommended_gains",
    ):
        assert key in data
    assert data["closed_loop"]["Kp"] == 5.0 and len(data["closed_loop"]["eigenvalues"]) == 3
    assert figure.stat().st_size > 10000
    code = main(
        [
            "simulate",
            "--gait",
            "wgk2003-0.50",
            "--steps",
            "3",
            "--pi",
            "100,50",
            "--setpoint",
            "0.55",
            "--json",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0 and "do not stabilise" in captured.err
    steps = json.loads(captured.out)["steps"]
    assert {"setpoint", "w", "e"} <= set(steps[0])
    assert main(["simulate", "--gait", "wgk2003-0.50", "--pi", "5;2"]) == 2
    assert "malformed gains" in capsys.readouterr().err
