"""The physics watched through the whole step: the stance foot, torque limits, a digital controller."""

import numpy as np
import pytest
from numpy.polynomial import chebyshev
from pydrake.multibody.tree import MultibodyForces

from rabbit_drake.closed_loop import HipForce, build_closed_loop, fixed_point_state, walk
from rabbit_drake.controller import FiniteTime
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import NQ, RabbitModel, build_rabbit_plant, coordinate_map
from rabbit_drake.plant import RabbitPlant
from rabbit_drake.scenario import Scenario, run_scenario
from rabbit_drake.simulation import make_simulator
from rabbit_drake.zero_dynamics import ZeroDynamics


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


@pytest.fixture(scope="module")
def digital_1khz():
    """Four steps of the shipped gait with a 1 kHz digital controller (the Scenario defaults otherwise)."""
    return run_scenario(Scenario(steps=4, control_period=1e-3))


def test_upward_hip_force_above_the_weight_lifts_the_stance_foot(gait):
    weight = gait.params.total_mass * gait.params.gravity
    run = walk(build_closed_loop(gait, hip_force=HipForce((0.0, 1.5 * weight), 1)), 2)
    assert run.status == "foot_lifted" and len(run.steps) == 0
    assert "step 1" in run.reason and "t = 0.0000 s" in run.reason
    # Which is why a Scenario takes no hip force above the weight (`scenario.field_bound`).
    with pytest.raises(ValueError, match=r"scenario force_z: must be in \[-392.4, 392.4\] N"):
        Scenario(steps=2, force_z=1.5 * weight)
    # Just below the weight the foot stays down for the start of the step.
    assert run_scenario(Scenario(steps=1, force_z=0.5 * weight)).walk.duration > 0


def ground_force_by_inverse_dynamics(params, x, qdd, u, hip_force):
    """(F_T, F_N) on the stance foot from the floating 7-DOF plant: an independent computation.

    M v' + C v = tau_g + B u + J_hip' F_hip + J_foot' F_ground; the two prismatic joints move the
    whole robot, so their rows give F_ground = ID(q, v, v')[prismatic] - F_hip, with ID the inverse
    dynamics with gravity and u (which act on the revolute joints only).
    """
    plant = build_rabbit_plant(params, floating=True)
    T = coordinate_map(plant)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, T @ np.concatenate([x[:NQ], [0.0, 0.0]]))
    plant.SetVelocities(ctx, T @ np.concatenate([x[NQ:], [0.0, 0.0]]))
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, forces)
    tau = plant.CalcInverseDynamics(ctx, T @ np.concatenate([qdd, [0.0, 0.0]]), forces)
    rows = [plant.GetJointByName(n).velocity_start() for n in ("foot_x", "foot_z")]
    return tau[rows] - hip_force


def test_hip_force_that_leaves_the_friction_cone_ends_with_foot_slipped(gait):
    """The slip time of the witness, against the stance force of an unchecked run, recomputed by
    floating-base inverse dynamics just before and just after it."""
    force = HipForce((200.0, 0.0), from_step=1)
    result = walk(build_closed_loop(gait, hip_force=force), 2)
    assert result.status == "foot_slipped" and "step 1" in result.reason
    t_slip = result.ending.time
    assert 0.1 < t_slip < 0.6  # in the middle of the first step, not at its start

    unchecked = build_closed_loop(gait, hip_force=force, plant=RabbitPlant(gait.params, stance_checks=False))
    context = unchecked.diagram.CreateDefaultContext()
    plant_context = unchecked.plant.GetMyMutableContextFromRoot(context)
    unchecked.plant.set_state(plant_context, *fixed_point_state(gait))
    simulator = make_simulator(unchecked.diagram, context)
    ratios = []
    for t in (t_slip - 2e-4, t_slip + 2e-4):
        simulator.AdvanceTo(t)
        x = plant_context.get_continuous_state_vector().CopyToVector()
        qdd = unchecked.plant.GetOutputPort("accelerations").Eval(plant_context)
        u = unchecked.plant.get_u_input_port().Eval(plant_context)
        F_T, F_N = ground_force_by_inverse_dynamics(gait.params, x, qdd, u, np.array(force.force))
        # The plant's own stance force agrees with the independent computation.
        assert np.allclose(
            unchecked.plant.get_stance_force_output_port().Eval(plant_context), (F_T, F_N), atol=1e-6
        )
        ratios.append(abs(F_T) / F_N)
    assert ratios[0] < 0.6 < ratios[1]


def test_slip_on_a_slippery_floor_at_the_time_the_zero_dynamics_predict(gait):
    """The gait's own orbit needs |F_T| / F_N up to 0.295: on a floor with mu = 0.25 the foot slips
    where the orbit's friction ratio (from the zero dynamics, no simulation) first reaches 0.25."""
    mu = 0.25
    zd = ZeroDynamics.of(gait, nodes=64)
    prof = zd.along_step(zd.delta_zero_sq * zd.zeta_star)
    ratio = np.abs(prof.stance_force[0]) / prof.stance_force[1]
    # The crossing, on the spectral interpolant of the ratio in the phase s.
    s = np.linspace(0, 1, 20001)
    fit = chebyshev.chebfit(2 * zd.s - 1, ratio, len(zd.s) - 1)
    first = s[np.argmax(chebyshev.chebval(2 * s - 1, fit) > mu)]
    t_fit = chebyshev.chebfit(2 * zd.s - 1, prof.time, len(zd.s) - 1)
    t_predicted = float(chebyshev.chebval(2 * first - 1, t_fit))
    result = walk(build_closed_loop(gait, plant=RabbitPlant(gait.params, friction_coefficient=mu)), 2)
    assert result.status == "foot_slipped" and "step 1" in result.reason
    t_slip = result.ending.time
    assert t_slip == pytest.approx(t_predicted, abs=2e-4)


def test_no_torque_exceeds_the_limit_and_saturation_is_timed(gait):
    # The finite-time stabiliser from off the surface Z asks for large torques at first.
    zd = ZeroDynamics.of(gait)
    q0, v0 = zd.post_impact_state(zd.zeta_star)
    # Joint rates off Z, with the angular momentum about the stance foot (zeta) kept.
    gamma0 = RabbitModel(gait.params).mass_matrix(q0)[NQ - 1]
    dv = np.array([0.6, -0.6, 0.4, 0.4, 0.0])
    dv[NQ - 1] = -(gamma0[: NQ - 1] @ dv[: NQ - 1]) / gamma0[NQ - 1]
    v0 = v0 + dv
    limit = 40.0
    loop = build_closed_loop(gait, stabiliser=FiniteTime(), torque_limit=limit, trajectory=True)
    free = walk(build_closed_loop(gait, stabiliser=FiniteTime()), 2, initial_state=(q0, v0))
    assert free.steps[0].peak_torque > 1.5 * limit  # the limit does bind
    result = walk(loop, 2, initial_state=(q0, v0))
    t, u = result.logs["u"]
    assert np.abs(u).max() <= limit + 1e-12
    assert result.steps[0].peak_torque == pytest.approx(limit, abs=1e-9)
    saturated = result.steps[0].saturated_time
    # Against the logged samples: the time between samples at which a torque sat at the limit.
    at_limit = np.abs(u).max(axis=0) >= limit - 1e-9
    in_step = t <= result.steps[0].t_impact
    dt = np.diff(t[in_step])
    sampled = float(np.sum(dt * at_limit[in_step][1:]))
    assert 0.005 < saturated < 0.5 * result.steps[0].step_time
    assert saturated == pytest.approx(sampled, abs=0.02)


def test_digital_controller_converges_to_the_continuous_one_as_the_period_shrinks(gait, digital_1khz):
    """A zero-order hold and backward-difference velocities lag the state by about one period, which
    shifts the orbit by an amount proportional to the period: 4.1e-3 m/s at 1 kHz over 20 steps
    (1.1e-3 of it from the hold alone, measured with true velocities), half that at 2 kHz; 4 steps
    here (2.37e-3 at 1 kHz, 1.19e-3 at 2 kHz; 3.6e-3 and 1.8e-3 over 8 steps)."""
    continuous = run_scenario(Scenario(steps=8)).walk.rates()
    errors = {}
    for period, run in ((1e-3, digital_1khz), (5e-4, run_scenario(Scenario(steps=4, control_period=5e-4)))):
        assert run.status == "walking" and len(run.walk.steps) == 4
        errors[period] = np.abs(run.walk.rates() - continuous[:4]).max()
    assert errors[1e-3] < 3e-3
    assert errors[5e-4] == pytest.approx(errors[1e-3] / 2, rel=0.2)
    # A coarse sampling period no longer holds the gait's rate (or the robot falls): 6.1e-2 m/s off
    # within 8 steps (4.0e-2 within 4).
    coarse = run_scenario(Scenario(steps=8, control_period=0.02))
    assert coarse.status != "walking" or np.abs(coarse.walk.rates() - continuous).max() > 5e-2


def test_sensor_noise_same_seed_same_numbers(gait):
    base = Scenario(steps=3, control_period=2e-3, sensor_noise=1e-4, encoder_resolution=1e-5)
    a = run_scenario(base.replace(seed=1)).walk.rates()
    b = run_scenario(base.replace(seed=1)).walk.rates()
    c = run_scenario(base.replace(seed=2)).walk.rates()
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_delay_and_quantisation_act(gait, digital_1khz):
    ideal = digital_1khz.walk.rates()
    delayed = run_scenario(Scenario(steps=2, control_period=1e-3, control_delay=2)).walk.rates()
    quantised = run_scenario(Scenario(steps=2, control_period=1e-3, encoder_resolution=1e-4))
    # Each acts from the first step: measured, the rate moves by 5.9e-4 and -1.8e-4 m/s. (With 1e-3 rad
    # encoders the backward-difference velocities jump by 1 rad/s and the held torques take the stance
    # force out of the friction cone at t = 0.043 s: foot_slipped, tested below.)
    assert quantised.status == "walking"
    assert delayed[0] != ideal[0] and quantised.walk.rates()[0] != ideal[0]
    assert not np.array_equal(ideal[:2], delayed) and not np.array_equal(ideal[:2], quantised.walk.rates())
    coarse = run_scenario(Scenario(steps=2, control_period=1e-3, encoder_resolution=1e-3))
    assert coarse.status == "foot_slipped" and coarse.walk.duration < 0.05


def test_torques_that_jump_out_of_the_friction_cone_end_the_run_at_that_sample():
    # A digital controller's new torques take the stance force out of the cone at a sample, where no
    # witness sees a crossing: the check where the integrator step starts must see the new torques
    # (with those of the previous sample it ended the run one period late, at t = 0.710 s).
    period = 2e-3
    run = run_scenario(Scenario(steps=2, control_period=period, sensor_noise=1e-4, seed=3))
    assert run.status == "foot_slipped"
    t_end = run.walk.duration
    assert t_end == pytest.approx(0.708, abs=1e-9)
    assert t_end / period == pytest.approx(round(t_end / period), abs=1e-6)  # a sample instant
    ending = run.walk.ending
    assert (ending.quantity, ending.limit, ending.time) == (
        "friction ratio",
        0.6,
        t_end,
    ) and ending.value > 0.6
    # The torques held up to that sample kept the foot inside the cone at the same state.
    t, x = run.walk.logs["state"]
    _, u = run.walk.logs["u"]
    assert t[-1] == t_end
    plant = RabbitPlant()
    context = plant.CreateDefaultContext()
    plant.set_state(context, x[:NQ, -1], x[NQ:, -1])
    plant.get_u_input_port().FixValue(context, u[:, -1])
    F_T, F_N = plant.get_stance_force_output_port().Eval(context)
    assert abs(F_T) < 0.6 * F_N


def test_the_stance_check_at_an_impact_sees_the_relabelled_digital_torques(stance_check_torques):
    # At an impact the held torques follow the motors to the new labels (q+ = R q-): the plant's
    # check where the next integrator step starts must use them so (it used them unrelabelled,
    # the two legs' torques swapped: a margin of 0.43 where 0.38 acted).
    checked, acting = stance_check_torques
    run = run_scenario(Scenario(steps=3, control_period=1e-3, control_delay=1))
    assert run.status == "walking"
    assert sorted(checked) == sorted(acting) == [0, 1, 2, 3]
    for step in checked:
        np.testing.assert_array_equal(checked[step], acting[step])


def test_integrator_failure_is_a_numerical_failure_not_a_fall(gait, monkeypatch):
    """Drake's failures come as RuntimeError (C++ exceptions through pybind11): a numerical failure,
    a result with its message; an error of our own Python code is a defect and propagates."""
    from rabbit_drake import controller

    def drake_failed(self, context):
        raise RuntimeError("Error control wants to select step smaller than minimum allowed (1e-14)")

    monkeypatch.setattr(controller.HzdController, "_demand_now", drake_failed)
    result = walk(build_closed_loop(gait), 1)
    assert result.status == "numerical_failure" and result.ending.system == "integrator"
    assert "minimum allowed" in result.reason and "\n" not in result.reason

    def our_bug(self, context):
        raise TypeError("unsupported operand type(s)")

    monkeypatch.setattr(controller.HzdController, "_demand_now", our_bug)
    with pytest.raises(TypeError, match="unsupported operand"):
        walk(build_closed_loop(gait), 1)


def test_digital_controller_follows_w_from_the_supervisor(gait):
    # The curves at alpha + w delta_alpha are rebuilt only when w changes (at impacts), not at every
    # sample: with the PI moving w every step, the digital loop tracks a new set-point as the
    # continuous one does (within the hold's lag, 5e-3 m/s).
    base = Scenario(steps=8, kp=5.0, ki=2.0, setpoint="0.55")
    continuous = run_scenario(base)
    digital = run_scenario(base.replace(control_period=1e-3))
    w = [s.w for s in continuous.walk.steps]
    assert max(w) - min(w) > 0.05  # w does move
    assert np.abs(digital.walk.rates() - continuous.walk.rates()).max() < 5e-3
    assert digital.walk.rates()[-1] > 0.54


def test_digital_controller_integrates_with_each_plants_measured_method(digital_1khz):
    # The torques are held between samples; each plant names the method measured for that case.
    rigid = digital_1khz.walk
    compliant = run_scenario(
        Scenario(gait="wgk2003-0.30", ground="compliant", steps=1, control_period=1e-3)
    ).walk
    assert rigid.status == compliant.status == "walking"
    assert (rigid.stats["integrator"], compliant.stats["integrator"]) == ("rk3", "bs3")
    # At least one integrator step per sample.
    assert rigid.stats["steps_taken"] >= rigid.duration / 1e-3
    assert compliant.stats["steps_taken"] >= compliant.duration / 1e-3


def test_digital_controller_step_figures_match_dense_samples(monkeypatch):
    """The per-step extrema of a digital run, refined between integrator steps with the torque that
    was held there, against the plain minimum over a run logged every 0.2 ms (measured: equal to
    the printed 1e-3 N; 0.35 N off when the refinement used the torque of the previous period)."""
    from rabbit_drake import closed_loop

    base = Scenario(steps=2, control_period=1e-3, kp=5.0, ki=2.0)
    coarse = run_scenario(base).walk
    monkeypatch.setattr(
        closed_loop, "make_simulator", lambda *a, **k: make_simulator(*a, **{**k, "max_step": 2e-4})
    )
    dense = run_scenario(base, trajectory=True).walk
    t, (F_T, F_N) = dense.logs["stance_force"]
    last = 0.0
    for step, reference in zip(coarse.steps, dense.steps):
        inside = (t > last) & (t <= reference.t_impact)
        assert step.rate == pytest.approx(reference.rate, abs=1e-8)
        assert step.min_normal_force == pytest.approx(F_N[inside].min(), abs=0.02)
        assert step.max_friction_ratio == pytest.approx((np.abs(F_T) / F_N)[inside].max(), abs=1e-4)
        last = reference.t_impact
