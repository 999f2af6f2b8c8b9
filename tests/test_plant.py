"""RabbitPlant in Drake's Simulator: energy in swing, the heel-strike witness, falls."""

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorStatus

from rabbit_drake.plant import RabbitPlant, StepRecord, WalkStatus
from rabbit_drake.simulation import make_simulator


def passive(plant, q, v, accuracy=1e-4):
    context = plant.CreateDefaultContext()
    plant.get_u_input_port().FixValue(context, np.zeros(4))
    plant.set_state(context, q, v)
    return context, make_simulator(plant, context, accuracy=accuracy)


def plant_ending(plant, context):
    """The status the plant recorded when it ended the run (its `walking.Endings` record)."""
    ending = plant.endings.read(context)
    assert ending is not None and ending.system == plant.get_name() and ending.time == context.get_time()
    return ending.status


def total_energy(plant, context):
    x = context.get_continuous_state_vector().CopyToVector()
    return plant.model.kinetic_energy(x[:5], x[5:]) + plant.model.potential_energy(x[:5])


def test_energy_conserved_in_swing():
    # No impacts and no terminations: this swing leaves the friction cone at t = 0.339 s, which
    # is not what this test is about (the pinned model's physics).
    plant = RabbitPlant(min_step_length=10.0, fall_detection=False, stance_checks=False)
    # A tight integrator: this checks the model's physics, not the integrator (at the default
    # accuracy of 1e-4 the drift is 8e-7).
    context, simulator = passive(
        plant, np.array([-0.2, 0.3, -0.1, -0.6, 0.05]), np.array([0.5, -0.8, 0.3, 1.0, -0.6]), accuracy=1e-7
    )
    E0 = total_energy(plant, context)
    energies = []
    for t in np.linspace(0.05, 0.5, 10):
        assert simulator.AdvanceTo(t).reason() == SimulatorStatus.ReturnReason.kReachedBoundaryTime
        energies.append(total_energy(plant, context))
    assert context.get_time() == pytest.approx(0.5)
    assert max(abs(E - E0) for E in energies) <= 1e-6 * abs(E0)


def test_hip_force_does_work():
    plant = RabbitPlant(min_step_length=10.0, fall_detection=False)
    context, simulator = passive(plant, np.array([-0.2, 0.3, -0.1, -0.6, 0.05]), np.zeros(5))
    plant.get_hip_force_input_port().FixValue(context, np.array([-50.0, 0.0]))
    simulator.AdvanceTo(0.2)
    x = context.get_continuous_state_vector().CopyToVector()
    # A backward push on the hip moves the hip backwards relative to the free fall.
    free_plant = RabbitPlant(min_step_length=10.0, fall_detection=False)
    free_context, free_sim = passive(free_plant, np.array([-0.2, 0.3, -0.1, -0.6, 0.05]), np.zeros(5))
    free_sim.AdvanceTo(0.2)
    xf = free_context.get_continuous_state_vector().CopyToVector()
    assert plant.model.hip_position(x[:5])[0] < free_plant.model.hip_position(xf[:5])[0] - 1e-3


def test_a_stance_force_that_jumps_out_of_the_cone_ends_the_run_where_it_jumps():
    """A force that jumps (a digital controller's new torque, a push starting) crosses no zero
    that a witness could see: the check where each integrator step starts ends the run there."""
    plant = RabbitPlant(min_step_length=10.0)
    context, simulator = passive(plant, np.array([-0.2, 0.3, -0.1, -0.6, 0.05]), np.zeros(5))
    assert simulator.AdvanceTo(0.05).reason() == SimulatorStatus.ReturnReason.kReachedBoundaryTime
    assert min(plant._stance_margins(context)) > 0.1
    plant.get_hip_force_input_port().FixValue(context, np.array([400.0, 0.0]))
    assert min(plant._stance_margins(context)) < -0.1  # out of the cone at once: no crossing
    status = simulator.AdvanceTo(0.2)
    assert status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    assert plant_ending(plant, context) == WalkStatus.FOOT_SLIPPED
    assert context.get_time() == 0.05


def test_passive_fall_triggers_heel_strike_at_the_guard():
    plant = RabbitPlant()
    q0 = np.array([-0.3, 0.35, 0.0, -0.1, 0.0])  # swing foot 1 mm above the ground, ahead
    context, simulator = passive(plant, q0, np.zeros(5))
    status = simulator.AdvanceTo(2.0)
    record = context.get_discrete_state(0).CopyToVector()
    assert record[StepRecord.STEP_COUNT] == 1
    assert abs(record[StepRecord.GUARD]) < 1e-8
    assert record[StepRecord.STEP_LENGTH] == pytest.approx(plant.model.swing_foot_position(q0)[0], abs=1e-3)
    assert record[StepRecord.IMPULSE_N] > 0
    # After the impact the robot cannot go on: the run ends with a reason, not an exception.
    assert status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    assert plant_ending(plant, context) in (WalkStatus.STOPPED, WalkStatus.FELL)


def test_falling_torso_ends_the_run():
    q0, v0 = np.array([0.0, 0.0, 0.0, -0.3, 0.3]), np.zeros(5)
    # Without torques the stance foot slips long before the robot is down: the physics check says so.
    plant = RabbitPlant()
    context, simulator = passive(plant, q0, v0)
    status = simulator.AdvanceTo(3.0)
    assert plant_ending(plant, context) == WalkStatus.FOOT_SLIPPED
    t_slip = context.get_time()
    # With the stance foot assumed to hold, the fall witness ends the run later.
    plant = RabbitPlant(stance_checks=False)
    context, simulator = passive(plant, q0, v0)
    status = simulator.AdvanceTo(3.0)
    assert status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    assert plant_ending(plant, context) == WalkStatus.FELL
    assert t_slip < context.get_time() < 3.0


def test_bad_state_and_options_are_clear():
    plant = RabbitPlant()
    context = plant.CreateDefaultContext()
    with pytest.raises(ValueError, match="q must have shape"):
        plant.set_state(context, np.zeros(3), np.zeros(5))
    with pytest.raises(ValueError, match="v must be finite"):
        plant.set_state(context, np.zeros(5), [np.nan] * 5)
    with pytest.raises(ValueError, match="max_step_time"):
        RabbitPlant(max_step_time=-1)


def test_invalid_impact_and_timeout_are_statuses():
    q0 = np.array([-0.3, 0.35, 0.0, -0.1, 0.0])
    # No impulse fits in so narrow a cone (the stance foot is assumed to hold until then).
    plant = RabbitPlant(friction_coefficient=1e-6, stance_checks=False)
    context, simulator = passive(plant, q0, np.zeros(5))
    simulator.AdvanceTo(2.0)
    assert plant_ending(plant, context) == WalkStatus.INVALID_IMPACT
    # With the stance foot watched, it slips at once: the check at the start of the run sees it.
    plant = RabbitPlant(friction_coefficient=1e-6)
    context, simulator = passive(plant, q0, np.zeros(5))
    simulator.AdvanceTo(2.0)
    assert plant_ending(plant, context) == WalkStatus.FOOT_SLIPPED
    assert context.get_time() == 0.0
    assert context.get_discrete_state(0).GetAtIndex(StepRecord.STEP_COUNT) == 0
    plant = RabbitPlant(max_step_time=0.01)
    context, simulator = passive(plant, q0, np.zeros(5))
    simulator.AdvanceTo(2.0)
    assert plant_ending(plant, context) == WalkStatus.TIMEOUT
    assert context.get_time() == pytest.approx(0.01, abs=1e-6)
    # The record says what crossed its limit, with its value: no text to parse.
    ending = plant.endings.read(context)
    assert (ending.quantity, ending.limit, ending.step) == ("time in step", 0.01, 1)
    assert ending.value == pytest.approx(0.01, abs=1e-6) and ending.reason.startswith(
        "timeout: no heel strike"
    )


def test_floating_positions_follow_the_physical_legs():
    """The visualisation output puts both feet and the hip where the pinned model says, across a step."""
    from rabbit_drake.model import build_rabbit_plant

    plant = RabbitPlant()
    floating = build_rabbit_plant(plant.model.params, floating=True)
    fctx = floating.CreateDefaultContext()
    context = plant.CreateDefaultContext()
    q = np.array([-0.3, 0.35, 0.0, -0.1, 0.05])
    for count, foot in ((0, (1.0, 0.0)), (1, (1.4, 0.0))):
        plant.set_state(context, q, np.zeros(5), foot=foot, step_count=count)
        floating.SetPositions(fctx, plant.get_floating_positions_output_port().Eval(context))
        world = floating.world_frame()
        hip = floating.CalcPointsPositions(
            fctx, floating.GetBodyByName("torso").body_frame(), np.zeros((3, 1)), world
        )[[0, 2], 0]
        assert np.allclose(hip, np.array(foot) + plant.model.hip_position(q), atol=1e-12)
        # On odd steps the stance foot belongs to the other physical leg.
        leg = "stance_tibia" if count % 2 == 0 else "swing_tibia"
        tip = floating.CalcPointsPositions(
            fctx, floating.GetBodyByName(leg).body_frame(), np.array([[0.0], [0.0], [-0.4]]), world
        )[[0, 2], 0]
        assert np.allclose(tip, foot, atol=1e-12)
