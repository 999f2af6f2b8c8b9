"""The rigid impact map: momentum, energy, and the constraint it enforces."""

import numpy as np
import pytest

from rabbit_drake.impact import impact_velocity_map, rigid_impact
from rabbit_drake.model import NQ, R, RabbitModel, build_rabbit_plant
from rabbit_drake.params import RabbitParams


def pre_impact_state(model, rng):
    """A configuration on the guard (feet level, swing foot ahead) with a random velocity."""
    rel = np.array([-0.25, 0.45, -0.15, -0.35]) + rng.uniform(-0.05, 0.05, 4)
    q = np.concatenate([rel, [0.0]])
    p2 = model.swing_foot_position(q)
    q[4] = -np.arctan2(p2[1], p2[0])  # rotate about the stance foot until both feet touch
    return q, rng.normal(scale=0.5, size=5)


@pytest.mark.parametrize("params", [RabbitParams.wgk2003(), RabbitParams.as_built()], ids=lambda p: p.name)
def test_impact_conserves_momentum_about_impacting_foot(params):
    model = RabbitModel(params)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v = pre_impact_state(model, rng)
        p2 = model.swing_foot_position(q)
        assert abs(p2[1]) < 1e-12 and p2[0] > 0
        result = rigid_impact(model, q, v)
        H_minus = model.angular_momentum_about(q, v, p2)
        H_plus = model.angular_momentum_about(result.q_plus, result.v_plus, (0.0, 0.0))
        assert abs(H_plus - H_minus) <= 1e-9 * max(1.0, abs(H_minus))
        assert model.kinetic_energy(result.q_plus, result.v_plus) <= model.kinetic_energy(q, v) + 1e-12


def test_new_stance_foot_stops_and_old_one_leaves(wgk_model):
    rng = np.random.default_rng(6)
    q, v = pre_impact_state(wgk_model, rng)
    ve_plus = (impact_velocity_map(wgk_model, q) @ v)[: NQ + 2]
    # Velocity of the impacting foot in the floating plant, straight from Drake.
    plant = build_rabbit_plant(wgk_model.params, floating=True)
    ctx = plant.CreateDefaultContext()
    T = wgk_model.T_floating
    plant.SetPositions(ctx, T @ np.concatenate([q, [0.0, 0.0]]))
    plant.SetVelocities(ctx, T @ ve_plus)
    tibia = plant.GetBodyByName("swing_tibia").body_frame()
    world = plant.world_frame()
    foot_v = plant.CalcPointsVelocities(ctx, tibia, np.array([[0.0], [0.0], [-0.4]]), world, world)
    assert np.allclose(np.ravel(foot_v), 0.0, atol=1e-10)
    # After relabelling, the old stance foot is the swing foot: its velocity
    # from the pinned model must equal the floating model's base velocity.
    result = rigid_impact(wgk_model, q, v)
    swing_v = wgk_model.swing_foot_jacobian(result.q_plus) @ result.v_plus
    assert np.allclose(swing_v, ve_plus[NQ:], atol=1e-10)
    assert result.liftoff_velocity == pytest.approx(ve_plus[NQ + 1])


def test_relabelling_and_validity(wgk_model):
    rng = np.random.default_rng(7)
    q, v = pre_impact_state(wgk_model, rng)
    result = rigid_impact(wgk_model, q, v)
    assert np.array_equal(R @ result.q_plus, q)
    # Reversing the approach velocity pulls on the ground: invalid.
    J = wgk_model.swing_foot_jacobian(q)
    v_down = np.linalg.lstsq(J, np.array([0.3, -0.5]), rcond=None)[0]
    assert rigid_impact(wgk_model, q, v_down).impulse[1] > 0
    assert not rigid_impact(wgk_model, q, -v_down).valid


def test_impact_that_does_not_lift_the_old_stance_foot_is_invalid(wgk_model):
    """Lift-off is a condition of its own: an impulse inside the friction cone can press the old
    stance foot into the ground.

    The old stance foot is at rest before the impact, so its velocity after it is linear in the
    impulse alone: liftoff = c . (F_T, F_N). For RABBIT c_N > 0 (a push down on the new foot lifts
    the old one), so a large enough backward (or forward) F_T makes liftoff negative; it fits in a
    wide friction cone. Everything but lift-off then holds.
    """
    q, _ = pre_impact_state(wgk_model, np.random.default_rng(9))
    M = impact_velocity_map(wgk_model, q)  # v- -> (q_e'+, F_T, F_N)
    lift, impulse = M[NQ + 1], M[NQ + 2 :]
    c = np.linalg.lstsq(impulse.T, lift, rcond=None)[0]
    assert np.allclose(impulse.T @ c, lift, atol=1e-9 * np.abs(lift).max())  # linear in the impulse
    assert c[1] > 0
    F = np.array([-np.sign(c[0]) * (c[1] / abs(c[0]) + 0.5), 1.0])
    mu = abs(F[0]) + 0.5
    v = np.linalg.lstsq(impulse, F, rcond=None)[0]
    result = rigid_impact(wgk_model, q, v, friction_coefficient=mu)
    F_T, F_N = result.impulse
    assert F_N == pytest.approx(1.0, rel=1e-9) and abs(F_T) < mu * F_N  # a valid impulse
    assert result.liftoff_velocity == pytest.approx(c @ F, rel=1e-9)
    assert result.liftoff_velocity < 0 and not result.valid
    # The same impulse without the tangential part lifts the old foot: valid.
    v = np.linalg.lstsq(impulse, np.array([0.0, 1.0]), rcond=None)[0]
    result = rigid_impact(wgk_model, q, v, friction_coefficient=mu)
    assert result.liftoff_velocity > 0 and result.valid
