"""RABBIT on compliant ground: contact law, standing, pushing, walking with the HZD controller, endings,
robustness to wild trial states, and Contexts that share one diagram."""

import copy
import math
import sys
import threading

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from rabbit_drake.closed_loop import HipForce, build_closed_loop, fixed_point_state, walk
from rabbit_drake.compliant import CompliantRabbit, GroundContactParams, StanceEstimator
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import NQ, R
from rabbit_drake.simulation import make_simulator
from rabbit_drake.walking import StepRecord, WalkLimits, WalkStatus


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.30")


class JointHold(LeafSystem):
    """Joint-space PD holding the four relative angles (a robot standing still); a pure function."""

    def __init__(self, q_ref, kp=2000.0, kd=100.0):
        super().__init__()
        self.q_ref, self.kp, self.kd = np.asarray(q_ref)[:4].copy(), kp, kd
        self.DeclareVectorInputPort("state", 2 * NQ)
        self.DeclareVectorOutputPort("u", 4, self._calc)

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        output.SetFromVector(-self.kp * (x[:4] - self.q_ref) - self.kd * x[NQ : NQ + 4])


def standing_diagram(plant, q0, hold=True, push=None):
    """The plant with its joints held (or limp) and an optional hip push (a TrajectorySource)."""
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    if hold:
        controller = builder.AddSystem(JointHold(q0))
        builder.Connect(plant.get_state_output_port(), controller.get_input_port(0))
        builder.Connect(controller.get_output_port(0), plant.get_u_input_port())
    if push is not None:
        source = builder.AddSystem(TrajectorySource(push))
        builder.Connect(source.get_output_port(), plant.get_hip_force_input_port())
    return builder.Build()


def compliant_simulator(diagram, context):
    """A Simulator with the compliant plant's default integrator and accuracy (what `walk` uses)."""
    return make_simulator(
        diagram,
        context,
        integrator=CompliantRabbit.default_integrator,
        accuracy=CompliantRabbit.default_accuracy,
    )


def start_standing(diagram, plant, q0, hold=True):
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if not hold:
        plant.get_u_input_port().FixValue(plant_context, np.zeros(4))
    plant.set_state(plant_context, q0, np.zeros(NQ))
    return context, plant_context, compliant_simulator(diagram, context)


def standing(plant, q0, hold=True):
    return start_standing(standing_diagram(plant, q0, hold), plant, q0, hold)


def world_feet(plant, plant_context):
    """World (x, z) of the feet of leg 0 and leg 1."""
    return np.array(plant.estimator.feet(plant.get_feet_output_port().Eval(plant_context), 0))


def bristles(plant, plant_context) -> np.ndarray:
    """The bristle frictions s = sigma0 z_b of both feet."""
    return plant.bristles(plant_context)


# ------------------------------------------------------------------ contact law
def test_contact_law():
    p = GroundContactParams()
    weight = 40.0 * 9.81
    assert 1e-3 < p.static_sink(weight) < 3e-3  # a few millimetres on one foot
    assert p.normal_force(0.0, 1.0) == 0.0
    assert p.normal_force(p.static_sink(weight), 0.0) == pytest.approx(weight)
    assert p.normal_force(1e-3, -1.0) == 0.0  # a foot pulled out fast is not held back
    # Steady sliding: the bristles settle at g(v) / sigma0 and friction is -(g(v) + sigma2 v) F_N.
    v = 0.2
    z = p.stribeck(v) / p.sigma0
    assert p.bristle_rate(z, v, True) == pytest.approx(0.0, abs=1e-12)
    assert p.friction_force(z, 0.0, v, 100.0) == pytest.approx(
        -(p.mu_coulomb + p.sigma2 * v) * 100.0, rel=1e-6
    )
    assert p.stribeck(0.0) == p.mu_static
    # Out of contact the bristles relax.
    assert p.bristle_rate(1e-4, 1.0, False) == pytest.approx(-1e-4 / p.release_time)
    # Sliding onset at the gait's touchdown speed stays inside the friction cone.
    assert abs(p.friction_force(0.0, 1.0, 1.0, 1.0)) < p.mu_static


def test_contact_law_never_raises():
    # Python floats raise OverflowError on d ** n; a wild trial state gets infinity or NaN instead.
    p = GroundContactParams()
    assert p.normal_force(1e250, 1.0) == math.inf  # (1e250) ** 1.5 overflows
    assert math.isnan(p.normal_force(math.nan, 0.0))
    assert p.stribeck(1e200) == p.mu_coulomb and p.bristle_damping(-1e200) == 0.0
    assert math.isnan(p.bristle_rate(1.0, math.nan, True))
    assert math.isnan(p.friction_force(math.inf, 0.0, 0.0, 0.0))  # inf * 0


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("stiffness", -1.0, "stiffness must be positive"),
        ("stiffness", float("nan"), "stiffness must be a finite"),
        ("exponent", 0.5, "exponent must be >= 1"),
        ("damping", -1.0, "damping must be >= 0"),
        ("mu_static", 0.5, "mu_static must be >= mu_coulomb"),
        ("mu_coulomb", 0.0, "mu_coulomb must be positive"),
        ("stribeck_velocity", 0.0, "stribeck_velocity must be positive"),
        ("sigma0", True, "sigma0 must be a finite real number"),
        ("sigma1", -0.1, "sigma1 must be >= 0"),
        ("sigma2", "x", "sigma2 must be a finite real number"),
        ("release_time", 0.0, "release_time must be positive"),
    ],
)
def test_bad_contact_parameters(field, value, match):
    with pytest.raises(ValueError, match=f"GroundContactParams.{match}"):
        GroundContactParams(**{field: value})


def test_bad_plant_options(gait):
    with pytest.raises(ValueError, match="contact must be a GroundContactParams"):
        CompliantRabbit(gait.params, contact={"stiffness": 1e6})
    with pytest.raises(ValueError, match="switch must be one of"):
        CompliantRabbit(gait.params, switch="sometimes")
    with pytest.raises(ValueError, match="rest_time must be a positive"):
        CompliantRabbit(gait.params, rest_time=0.0)
    with pytest.raises(ValueError, match="slip_tolerance must be a positive"):
        CompliantRabbit(gait.params, slip_tolerance=-0.01)
    with pytest.raises(ValueError, match="give either limits"):
        CompliantRabbit(gait.params, limits=WalkLimits(), max_step_time=2.0)
    plant = CompliantRabbit(gait.params)
    with pytest.raises(ValueError, match="q must have shape"):
        plant.set_state(plant.CreateDefaultContext(), np.zeros(4), np.zeros(5))


# --------------------------------------------------------------------- standing
def test_standing_still_neither_sinks_nor_slides(gait):
    # Both feet on the ground in the gait's post-impact posture, joints held: 2 s of standing.
    q0, _ = fixed_point_state(gait)
    plant = CompliantRabbit(gait.params, rest_time=10.0)  # no "at rest" ending within the 2 s
    context, plant_context, simulator = standing(plant, q0)
    before = world_feet(plant, plant_context)
    simulator.AdvanceTo(2.0)
    assert context.get_time() == pytest.approx(2.0)
    after = world_feet(plant, plant_context)
    F = plant.get_contact_forces_output_port().Eval(plant_context)
    F_T, F_N = F[[0, 2]], F[[1, 3]]
    assert F_N.sum() == pytest.approx(gait.params.total_mass * gait.params.gravity, rel=1e-4)
    # At rest each foot sinks to the static sink of its load (measured 1.44 and 1.24 mm) ...
    p = plant.contact_params
    np.testing.assert_allclose(-after[:, 1], [p.static_sink(f) for f in F_N], rtol=1e-4)
    # ... and its bristles alone hold the friction: F_T = -sigma0 z_b F_N (z_b' = 0, v = 0).
    np.testing.assert_allclose(F_T, -bristles(plant, plant_context) * F_N, rtol=1e-3)
    assert np.all(np.abs(F_T) < p.mu_static * F_N)
    slip = np.abs(after[:, 0] - before[:, 0])
    assert np.all(slip < 1.5e-4), slip  # measured 0.07 and 0.11 mm: pre-sliding while settling
    assert plant.get_step_record_output_port().Eval(plant_context)[StepRecord.STEP_COUNT] == 0


def test_standing_still_ends_at_rest_and_a_limp_robot_falls(gait):
    q0, _ = fixed_point_state(gait)
    plant = CompliantRabbit(gait.params)
    _, plant_context, simulator = standing(plant, q0)
    status = simulator.AdvanceTo(3.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    ending = plant.endings.decode(plant.get_ending_output_port().Eval(plant_context))
    assert ending.status == WalkStatus.STOPPED and ending.quantity == "hip forward speed"
    assert "at rest" in status.message() and ending.value < ending.limit == plant.estimator.rest_speed

    plant = CompliantRabbit(gait.params)
    _, plant_context, simulator = standing(plant, q0, hold=False)
    status = simulator.AdvanceTo(3.0)
    ending = plant.endings.decode(plant.get_ending_output_port().Eval(plant_context))
    assert ending.status == WalkStatus.FELL, status.message()


def test_ramped_push_stays_in_the_cone_then_slips_at_the_friction_limit(gait):
    # Issue 14: at mu 0.07 / 0.06 the bristles (0.35 um per 0.001 of friction) used to escape the
    # integrator's error control at the default accuracy (sigma0 |z_b| reached 1.85 mu_s). A
    # standing robot, pushed at the hips with a force ramped from 0 to 1.5 mu_s W over 2 s, must
    # keep sigma0 |z_b| <= mu_s and |F_T| <= mu_s F_N until its feet slide, and slide once the push
    # reaches the friction limit mu_s W.
    mu_s, mu_c, t0, ramp = 0.07, 0.06, 0.5, 2.0
    contact = GroundContactParams(mu_static=mu_s, mu_coulomb=mu_c)
    plant = CompliantRabbit(gait.params, contact, rest_time=100.0)
    W = gait.params.total_mass * gait.params.gravity
    push = PiecewisePolynomial.FirstOrderHold(
        [0.0, t0, t0 + ramp], np.array([[0, 0, 1.5 * mu_s * W], [0, 0, 0]])
    )
    q0, _ = fixed_point_state(gait)
    diagram = standing_diagram(plant, q0, push=push)
    context, plant_context, simulator = start_standing(diagram, plant, q0)
    rows = []

    def monitor(root_context):
        c = plant.GetMyContextFromRoot(root_context)
        sample = plant.dynamics.sample(plant.GetSubsystemContext(plant.dynamics, c))
        rows.append((root_context.get_time(), sample.feet.copy(), sample.forces.copy(), bristles(plant, c)))

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(t0 + ramp)
    t = np.array([r[0] for r in rows])
    feet, forces, s = (np.array([r[k] for r in rows]) for k in (1, 2, 3))
    sliding = np.flatnonzero((t > t0) & (np.abs(feet[:, :, 2]).min(axis=1) > contact.stribeck_velocity))
    assert sliding.size, "the feet never slid"
    held = slice(0, sliding[0])
    # Inside the cone while the feet hold: measured max sigma0 |z_b| = 0.993 mu_s, max |F_T| / F_N =
    # 0.996 mu_s (the same at accuracy 1e-6; 1.85 and 2.5 mu_s before the bristles were scaled).
    assert np.abs(s[held]).max() <= mu_s
    assert (np.abs(forces[held, :, 0]) / forces[held, :, 1]).max() <= mu_s
    # Break-away: the total friction peaks at 0.983 mu_s W, within 5 % of mu_s W.
    total = np.abs(forces[held, :, 0].sum(axis=1))
    assert total.max() == pytest.approx(mu_s * W, rel=0.05)
    assert total.max() < mu_s * W


# ------------------------------------------------------------------ coordinates
def by_hand(plant, plant_context):
    """(q, q') of the reference notes with leg 0 in stance, from the floating plant's joints."""
    mbp = plant.dynamics.plant
    mbp_context = mbp.CreateDefaultContext()
    mbp.SetPositionsAndVelocities(mbp_context, plant.plant_state(plant_context))
    angle = {n: mbp.GetJointByName(n).get_angle(mbp_context) for n in _JOINTS}
    rate = {n: mbp.GetJointByName(n).get_angular_rate(mbp_context) for n in _JOINTS}

    def q_of(a):
        q31, q41 = -a["stance_hip"], -a["stance_knee"]
        return np.array([q31, a["swing_hip"], q41, a["swing_knee"], a["stance_ankle"] - q31 - q41])

    return q_of(angle), q_of(rate)


_JOINTS = ("stance_ankle", "stance_knee", "stance_hip", "swing_hip", "swing_knee")


def test_state_output_is_the_rigid_coordinates_for_both_stance_legs(gait):
    plant = CompliantRabbit(gait.params)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    plant.set_plant_state(context, np.concatenate([rng.uniform(-0.6, 0.6, 7), rng.uniform(-2.0, 2.0, 7)]))
    q_hand, v_hand = by_hand(plant, context)
    x = plant.get_state_output_port().Eval(context)
    np.testing.assert_allclose(x[:NQ], q_hand, atol=1e-12)
    np.testing.assert_allclose(x[NQ:], v_hand, atol=1e-12)
    # Leg 1 in stance: the same robot, relabelled.
    estimator_context = plant.GetMutableSubsystemContext(plant.estimator, context)
    estimator_context.SetDiscreteState(1, StanceEstimator.initial_aux(stance_leg=1))
    assert plant.stance_leg(context) == 1
    x = plant.get_state_output_port().Eval(context)
    np.testing.assert_allclose(x[:NQ], R @ q_hand, atol=1e-12)
    np.testing.assert_allclose(x[NQ:], R @ v_hand, atol=1e-12)
    # The stance foot, swing-foot height and stance force follow the stance leg.
    feet_port = plant.get_feet_output_port().Eval(context)
    feet = plant.estimator.feet(feet_port, 1)
    assert plant.get_guard_output_port().Eval(context)[0] == pytest.approx(
        plant.estimator.guard_value(feet_port, 1)
    )
    rel = feet[1] - feet[0]
    np.testing.assert_allclose(rel, plant.model.swing_foot_position(x[:NQ]), atol=1e-12)
    F = plant.get_contact_forces_output_port().Eval(context)
    np.testing.assert_allclose(plant.get_stance_force_output_port().Eval(context), F[2:])


def test_leg_switch_needs_two_matrices_of_one_shape():
    from rabbit_drake.compliant import LegSwitch

    for maps in ((np.zeros((2, 3)), np.zeros((3, 3))), (np.zeros((2, 3)),), (np.zeros(3), np.zeros(3))):
        with pytest.raises(ValueError, match="maps must be two matrices of one shape"):
            LegSwitch(maps, "x", "y")


@pytest.mark.parametrize("leg", [0, 1])
def test_torques_and_hip_force_do_the_work_of_the_rigid_model(gait, leg):
    # u acts on the current stance leg's q31..q42: the generalized force does work u . q'[:4];
    # the hip force does work F . v_hip.
    plant = CompliantRabbit(gait.params)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(leg)
    v_plant = rng.uniform(-1.0, 1.0, 7)
    plant.set_plant_state(context, np.concatenate([rng.uniform(-0.5, 0.5, 7), v_plant]))
    plant.GetMutableSubsystemContext(plant.estimator, context).SetDiscreteState(
        1, StanceEstimator.initial_aux(stance_leg=leg)
    )
    u = rng.uniform(-20.0, 20.0, 4)
    F_hip = np.array([-3.0, 5.0])
    plant.get_u_input_port().FixValue(context, u)
    torques_context = plant.GetSubsystemContext(plant.torques, context)
    tau = plant.torques.GetOutputPort("generalized_force").Eval(torques_context)
    x = plant.get_state_output_port().Eval(context)
    assert tau @ v_plant == pytest.approx(u @ x[NQ : NQ + 4], rel=1e-12)
    # The hip force, applied by the dynamics: M (v'_F - v'_0) is its generalized force.
    accelerations = plant.EvalTimeDerivatives(context).CopyToVector()[7:14]
    plant.get_hip_force_input_port().FixValue(context, F_hip)
    pushed = plant.EvalTimeDerivatives(context).CopyToVector()[7:14]
    mbp = plant.dynamics.plant
    mbp_context = mbp.CreateDefaultContext()
    mbp.SetPositionsAndVelocities(mbp_context, plant.plant_state(context))
    tau_f = mbp.CalcMassMatrix(mbp_context) @ (pushed - accelerations)
    _, v_hip = plant.estimator.hip(plant.plant_state(context))
    assert tau_f @ v_plant == pytest.approx(F_hip @ v_hip, rel=1e-10)


def test_ground_forces_do_the_work_of_the_feet(gait):
    # The contact's generalized force on the floating plant is J' F: its power is F . v_foot summed.
    plant = CompliantRabbit(gait.params)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    q, v = fixed_point_state(gait)
    plant.set_state(context, q, v, foot=(0.3, -2e-3))
    x = plant.plant_state(context) + np.concatenate([np.zeros(7), rng.uniform(-0.2, 0.2, 7)])
    x[1], x[8] = -1e-3, 0.0  # leg 0's foot 1 mm in the ground, not moving vertically
    plant.set_plant_state(context, x, bristles=[0.3, -0.2])
    plant.get_u_input_port().FixValue(context, np.zeros(4))
    tau = plant.dynamics.sample(plant.GetSubsystemContext(plant.dynamics, context)).generalized_force
    feet = plant.get_feet_output_port().Eval(context).reshape(2, 4)
    F = plant.get_contact_forces_output_port().Eval(context).reshape(2, 2)
    assert feet[0, 1] < 0 and F[0, 1] > 0  # leg 0's foot is in contact
    assert tau @ x[7:] == pytest.approx(np.sum(F * feet[:, 2:]), rel=1e-12)
    # The friction law in the system: F_T = -(s + sigma1(v) z_b' + sigma2 v) F_N with z_b = s / sigma0.
    p = plant.contact_params
    z_b = 0.3 / p.sigma0
    z_dot = p.bristle_rate(z_b, feet[0, 2], True)
    assert F[0, 0] == pytest.approx(p.friction_force(z_b, z_dot, feet[0, 2], F[0, 1]), rel=1e-12)
    rates = plant.EvalTimeDerivatives(context).CopyToVector()[-2:]
    assert rates[0] == pytest.approx(p.sigma0 * z_dot, rel=1e-12)


def wild_states(rng):
    """Plant states and bristles of diverged integrator stages (issue 14: z_b = 2445 m, F_T = -3.6e16 N)."""
    finite = np.concatenate([rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)])
    yield finite, [2445.0 * 2000.0, -1e16]
    deep = np.concatenate([[0.0, -1e3], rng.uniform(-1e3, 1e3, 5), rng.uniform(-1e8, 1e8, 7)])
    yield deep, [1e300, -1e300]
    yield (
        np.concatenate([[0.0, -1e200], rng.uniform(-1, 1, 5), [1e300, -1e300], rng.uniform(-1, 1, 5)]),
        [0, 0],
    )
    for value in (np.nan, np.inf, -np.inf):
        yield np.full(14, value), [value, 0.0]


@pytest.mark.parametrize("u", [np.array([10.0, -5.0, 3.0, 1.0]), np.array([1e300, -1e300, np.nan, 3.0])])
def test_wild_trial_states_do_not_raise(gait, u):
    # Issue 14: an error-controlled integrator must get finite values or NaN from a diverged trial
    # stage, so that it rejects the step and retries; an exception ends the run.
    plant = CompliantRabbit(gait.params)
    context = plant.CreateDefaultContext()
    plant.get_u_input_port().FixValue(context, u)
    plant.get_hip_force_input_port().FixValue(context, np.array([1e30, 5.0]))
    outputs = [plant.get_output_port(i) for i in range(plant.num_output_ports())]
    for x, s in wild_states(np.random.default_rng(0)):
        plant.GetMutableSubsystemContext(plant.dynamics, context).SetContinuousState(np.concatenate([x, s]))
        with np.errstate(all="raise"):  # no numpy warning either
            derivatives = plant.EvalTimeDerivatives(context).CopyToVector()
            values = [port.Eval(context) for port in outputs]
        assert derivatives.shape == (16,)
        if not np.all(np.isfinite(x)):
            assert np.isnan(derivatives[7:14]).all()  # the accelerations: the integrator rejects
        assert all(np.asarray(v).shape for v in values)


# ---------------------------------------------------------------------- walking
RATES = [0.29821, 0.31739, 0.33273, 0.34420]  # measured, PD, accuracy 1e-4 (rk3 at 1e-6 agrees to 1e-6)


def test_hzd_controller_walks_on_compliant_ground(gait):
    steps = 4
    rigid = walk(build_closed_loop(gait), 1).steps[0]
    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params))
    result = walk(loop, steps)
    assert result.status == WalkStatus.WALKING.value, result.reason
    assert [s.step for s in result.steps] == list(range(1, steps + 1))
    rates = result.rates()
    # The first step starts on the rigid orbit; then the robot speeds up on compliant ground
    # (20 steps: 0.384 m/s with PD, 0.3465 with the paper's FiniteTime: the paper's compliant
    # model walked 0.35 for the designed 0.30).
    assert rates[0] == pytest.approx(rigid.rate, abs=0.002)
    np.testing.assert_allclose(rates, RATES, atol=1e-4)
    for s in result.steps:
        # The stance foot sinks about 2 mm, so the swing foot meets the ground 2.7 % earlier.
        assert s.step_length == pytest.approx(0.9732 * rigid.step_length, rel=1e-3)
        assert s.impulse_normal == 0.0 and s.impulse_tangential == 0.0
        # The landing foot slides for a few ms at up to 1 m/s: friction mu_c + sigma2 v, up to the
        # static limit (measured 0.693 - 0.696); the single-support steps need 0.184.
        assert s.min_normal_force >= 0.0 and s.max_friction_ratio <= GroundContactParams().mu_static
    assert result.steps[0].max_friction_ratio == pytest.approx(0.184, abs=1e-3)
    t_rec, rec = result.logs["step_record"]
    rows = [np.flatnonzero(rec[StepRecord.STEP_COUNT] == k)[0] for k in range(1, steps + 1)]
    record = rec[:, rows]
    # Touchdown at the guard: the swing foot enters the ground, about one step ahead.
    assert np.all(np.abs(record[StepRecord.GUARD]) < 1e-6)
    assert np.all(np.abs(record[StepRecord.FOOT_Z]) < 1e-6)
    np.testing.assert_allclose(
        np.diff(record[StepRecord.FOOT_X]), record[StepRecord.STEP_LENGTH][1:], atol=0.01
    )
    np.testing.assert_allclose(record[StepRecord.T_IMPACT], np.cumsum(record[StepRecord.STEP_TIME]))
    # The pre-touchdown state, in the old stance leg's coordinates, has the swing foot at the
    # ground (a little above the sunk stance foot) and moving down.
    model = loop.plant.model
    for pre in record[StepRecord.PRE_IMPACT_STATE].T:
        p2 = model.swing_foot_position(pre[:NQ])
        assert 0.0 < p2[1] < 5e-3
        assert (model.swing_foot_jacobian(pre[:NQ]) @ pre[NQ:])[1] < 0


@pytest.mark.parametrize("integrator", ["rk3", "rk5", "bs3"])
def test_integrators_agree(gait, integrator):
    # Issue 14: rk5 used to abort (a diverged stage raised before the step could be rejected) and bs3
    # walked 2.6e-3 m/s too fast (the floating MultibodyPlant's caches kept rejected trial states);
    # every integrator gives the same rates (measured within 1e-5; the issue asks 1e-3).
    result = walk(
        build_closed_loop(gait, plant=CompliantRabbit(gait.params)), 4, integrator=integrator, accuracy=1e-4
    )
    assert result.status == WalkStatus.WALKING.value, result.reason
    np.testing.assert_allclose(result.rates(), RATES, atol=1e-4)


def test_time_to_impact_predicts_touchdown(gait):
    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params))
    plant = loop.plant
    context = loop.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q0, v0 = fixed_point_state(gait)
    plant.set_state(plant_context, q0, v0)
    simulator = compliant_simulator(loop.diagram, context)
    port = plant.get_time_to_impact_output_port()
    assert port.Eval(plant_context)[0] == math.inf  # the swing foot is behind: not armed
    predictions = []

    def monitor(root_context):
        c = plant.GetMyContextFromRoot(root_context)
        predictions.append((root_context.get_time(), port.Eval(c)[0]))
        if plant.get_step_record_output_port().Eval(c)[StepRecord.STEP_COUNT] >= 1:
            return EventStatus.ReachedTermination(loop.diagram, "touchdown")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(2.0)
    t_touchdown = plant.get_step_record_output_port().Eval(plant_context)[StepRecord.T_IMPACT]
    t, prediction = np.array(predictions).T
    ahead = t_touchdown - t
    near = (ahead > 0) & (ahead < 0.03)
    assert near.sum() >= 5 and np.all(np.isfinite(prediction[near]))
    # A quadratic through the guard and its first two derivatives: the error shrinks like the lead
    # time squared (measured 197 us at 29 ms, 10 us at 8.6 ms, 0.02 us below 1 ms).
    error = np.abs(t[near] + prediction[near] - t_touchdown)
    assert np.all(error <= 0.3 * ahead[near] ** 2 + 1e-6), np.column_stack([ahead[near], error])


def test_low_friction_walk_ends_when_the_stance_foot_slips(gait):
    # Issue 14: at mu_s 0.35 / mu_c 0.30 each landing foot slides at about 1 m/s for a few ms, where
    # the friction ratio is mu_c + sigma2 v = 0.40 > mu_s. With a slip tolerance the run ends there,
    # with a status that says so; every step before it stays within mu_s + 0.005.
    contact = GroundContactParams(mu_static=0.35, mu_coulomb=0.30)
    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params, contact, slip_tolerance=0.005))
    result = walk(loop, 4)
    assert result.status == WalkStatus.FOOT_SLIPPED.value, result.reason
    assert "stance foot slides in step 2" in result.reason
    assert all(s.max_friction_ratio <= 0.355 for s in result.steps)
    t, F = result.logs["stance_force"]
    assert (np.abs(F[0]) / np.maximum(F[1], 1e-9)).max() == pytest.approx(
        0.355, abs=1e-4
    )  # ends at the limit
    # Without the tolerance the robot walks on, each landing slide above mu_s.
    free = walk(build_closed_loop(gait, plant=CompliantRabbit(gait.params, contact)), 3)
    assert free.status == WalkStatus.WALKING.value
    assert all(s.max_friction_ratio > 0.39 for s in free.steps[1:])


def test_walk_backwards_is_stopped_not_fallen(gait):
    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params), hip_force=HipForce((-10.0, 0.0)))
    result = walk(loop, 3)
    assert result.status == WalkStatus.STOPPED.value, result.reason
    assert "walking backwards" in result.reason


# ------------------------------------------------------------------- contexts
def run_state(diagram, context):
    """What a run leaves behind: time, continuous and discrete state."""
    return (
        context.get_time(),
        context.get_continuous_state_vector().CopyToVector(),
        np.concatenate(
            [context.get_discrete_state(i).CopyToVector() for i in range(context.num_discrete_state_groups())]
        ),
    )


def assert_same(a, b):
    assert a[0] == b[0]
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])


def test_one_diagram_two_contexts_interleaved(gait):
    # Issue 9: all state and scratch live in the Context. Two walks of one closed-loop diagram from
    # different states, advanced alternately, end exactly where each ends alone.
    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params))
    q0, v0 = fixed_point_state(gait)
    starts = [(q0, v0), (q0, 1.05 * v0)]  # first touchdowns at 0.86 and 0.75 s
    times = np.arange(0.1, 1.05, 0.1)  # through the first touchdown

    def start(q, v):
        context = loop.diagram.CreateDefaultContext()
        loop.plant.set_state(loop.plant.GetMyMutableContextFromRoot(context), q, v)
        return context, compliant_simulator(loop.diagram, context)

    alone = []
    for q, v in starts:
        context, simulator = start(q, v)
        for t in times:
            simulator.AdvanceTo(t)
        alone.append(run_state(loop.diagram, context))
    runs = [start(q, v) for q, v in starts]
    for t in times:
        for _, simulator in runs:
            simulator.AdvanceTo(t)
    for (context, _), expected in zip(runs, alone):
        assert_same(run_state(loop.diagram, context), expected)
        assert (
            loop.plant.get_step_record_output_port().Eval(loop.plant.GetMyContextFromRoot(context))[
                StepRecord.STEP_COUNT
            ]
            == 1
        )
    assert not np.array_equal(alone[0][1], alone[1][1])


def test_two_threads_give_the_serial_results(gait):
    # Two Contexts of one diagram (the compliant plant with a pure-function joint hold and a push),
    # simulated in two threads with the interpreter switching threads as often as it can: each
    # gives exactly its serial result. (A scratch plant context on a System would be shared.)
    q0, _ = fixed_point_state(gait)
    plant = CompliantRabbit(gait.params, rest_time=100.0)
    push = PiecewisePolynomial.FirstOrderHold([0.0, 0.4], np.array([[0.0, 60.0], [0.0, 0.0]]))
    diagram = standing_diagram(plant, q0, push=push)
    starts = [q0, q0 + np.array([0.05, -0.05, 0.02, 0.0, 0.03])]

    def simulate(q):
        context, _, simulator = start_standing(diagram, plant, q)
        simulator.AdvanceTo(0.4)
        return run_state(diagram, context)

    serial = [simulate(q) for q in starts]
    results = [None, None]

    def worker(i):
        results[i] = simulate(starts[i])

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
    for result, expected in zip(results, serial):
        assert_same(result, expected)
    assert not np.array_equal(serial[0][1], serial[1][1])


def test_a_cloned_context_continues_alike(gait):
    # Scratch values copy as fresh scratch: Context.Clone works mid-run and the clone runs on
    # identically (the compliant plant with a pure-function joint hold and a push).
    q0, _ = fixed_point_state(gait)
    plant = CompliantRabbit(gait.params, rest_time=100.0)
    push = PiecewisePolynomial.FirstOrderHold([0.0, 0.6], np.array([[0.0, 60.0], [0.0, 0.0]]))
    diagram = standing_diagram(plant, q0, push=push)
    context, _, simulator = start_standing(diagram, plant, q0)
    simulator.AdvanceTo(0.3)
    clone = context.Clone()
    assert copy.deepcopy(context) is not None  # deep copies too
    for c in (context, clone):  # the same fresh simulator on each
        compliant_simulator(diagram, c).AdvanceTo(0.6)
    assert_same(run_state(diagram, clone), run_state(diagram, context))
