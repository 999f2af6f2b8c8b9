"""RABBIT on compliant ground: contact law, standing, walking with the HZD controller, endings."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from rabbit_drake.closed_loop import build_closed_loop, fixed_point_state, walk
from rabbit_drake.compliant import CompliantRabbit, GroundContactParams, StanceEstimator
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import NQ, R
from rabbit_drake.plant import StepRecord, WalkStatus
from rabbit_drake.simulation import make_simulator


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.30")


class JointHold(LeafSystem):
    """Joint-space PD holding the four relative angles (a robot standing still)."""

    def __init__(self, q_ref, kp=2000.0, kd=100.0):
        super().__init__()
        self.q_ref, self.kp, self.kd = np.asarray(q_ref)[:4].copy(), kp, kd
        self.DeclareVectorInputPort("state", 2 * NQ)
        self.DeclareVectorOutputPort("u", 4, self._calc)

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        output.SetFromVector(-self.kp * (x[:4] - self.q_ref) - self.kd * x[NQ : NQ + 4])


def standing(plant, q0, hold=True):
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    if hold:
        controller = builder.AddSystem(JointHold(q0))
        builder.Connect(plant.get_state_output_port(), controller.get_input_port(0))
        builder.Connect(controller.get_output_port(0), plant.get_u_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if not hold:
        plant.get_u_input_port().FixValue(plant_context, np.zeros(4))
    plant.set_state(plant_context, q0, np.zeros(NQ))
    return context, plant_context, make_simulator(diagram, context)


def world_feet(plant, plant_context):
    """World (x, z) of the feet of leg 0 and leg 1."""
    return np.array(plant.estimator.feet(plant.get_feet_output_port().Eval(plant_context), 0))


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
    sink = -after[:, 1]
    slip = np.abs(after[:, 0] - before[:, 0])
    assert np.all(sink > 0) and np.all(sink < 5e-3), sink  # measured 1.44 and 1.24 mm
    assert np.all(slip < 1e-3), slip  # measured 0.07 and 0.11 mm
    F = plant.get_contact_forces_output_port().Eval(plant_context)
    assert F[1] + F[3] == pytest.approx(gait.params.total_mass * gait.params.gravity, rel=1e-3)
    assert plant.get_step_record_output_port().Eval(plant_context)[StepRecord.STEP_COUNT] == 0


def test_standing_still_ends_at_rest_and_a_limp_robot_falls(gait):
    q0, _ = fixed_point_state(gait)
    plant = CompliantRabbit(gait.params)
    _, _, simulator = standing(plant, q0)
    status = simulator.AdvanceTo(3.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert WalkStatus.from_reason(status.message()) == WalkStatus.STOPPED
    assert "at rest" in status.message()

    plant = CompliantRabbit(gait.params)
    _, _, simulator = standing(plant, q0, hold=False)
    status = simulator.AdvanceTo(3.0)
    assert WalkStatus.from_reason(status.message()) == WalkStatus.FELL, status.message()


# ------------------------------------------------------------------ coordinates
def by_hand(plant, plant_context):
    """(q, q') of the reference notes with leg 0 in stance, from the floating plant's joints."""
    mbp = plant.plant.plant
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
    plant.get_hip_force_input_port().FixValue(context, F_hip)
    tau_f = plant.torques.GetOutputPort("generalized_force").Eval(torques_context)
    _, v_hip = plant.estimator.hip(plant.plant_state(context))
    assert (tau_f - tau) @ v_plant == pytest.approx(F_hip @ v_hip, rel=1e-10)


# ---------------------------------------------------------------------- walking
def test_hzd_controller_walks_on_compliant_ground(gait):
    steps = 4
    rigid = walk(build_closed_loop(gait), 1).steps[0]
    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params))
    result = walk(loop, steps)
    assert result.status == WalkStatus.WALKING.value, result.reason
    assert [s.step for s in result.steps] == list(range(1, steps + 1))
    rates = result.rates()
    # The first step starts on the rigid orbit; then the robot speeds up on compliant ground
    # (20 steps: 0.384 m/s, where the paper's compliant model walked 0.35 for the designed 0.30).
    assert rates[0] == pytest.approx(rigid.rate, abs=0.01)
    assert np.all(np.diff(rates) > 0) and 0.32 < rates[-1] < 0.40, rates
    for s in result.steps:
        assert s.step_length == pytest.approx(rigid.step_length, rel=0.05)
        assert s.impulse_normal == 0.0 and s.impulse_tangential == 0.0
        assert s.min_normal_force >= 0.0 and s.max_friction_ratio <= GroundContactParams().mu_static + 1e-6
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


def test_walk_backwards_is_stopped_not_fallen(gait):
    from rabbit_drake.closed_loop import HipForce

    loop = build_closed_loop(gait, plant=CompliantRabbit(gait.params), hip_force=HipForce((-10.0, 0.0)))
    result = walk(loop, 3)
    assert result.status == WalkStatus.STOPPED.value, result.reason
    assert "walking backwards" in result.reason
