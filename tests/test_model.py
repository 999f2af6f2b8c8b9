"""The model against computations that do not use Drake's multibody code."""

import numpy as np
import pytest

from rabbit_drake.model import R, RabbitModel
from rabbit_drake.params import RabbitParams

PARAMS = [RabbitParams.wgk2003(), RabbitParams.as_built()]


def link_frames(p: RabbitParams, q):
    """Analytic CoM positions and absolute angles of the five links (reference notes, section 1)."""
    q31, q32, q41, q42, q1 = q
    down = lambda a: np.array([np.sin(a), -np.cos(a)])  # noqa: E731
    a_f1, a_t1, a_f2, a_t2 = q31 + q1, q31 + q41 + q1, q32 + q1, q32 + q42 + q1
    lf, lt = p.femur_length, p.tibia_length
    hip = -(lf * down(a_f1) + lt * down(a_t1))
    knee1 = hip + lf * down(a_f1)
    knee2 = hip + lf * down(a_f2)
    links = [
        (p.torso_mass, p.torso_inertia, hip - p.torso_com * down(q1), q1),
        (p.femur_mass, p.femur_inertia, hip + p.femur_com * down(a_f1), a_f1),
        (p.tibia_mass, p.tibia_inertia, knee1 + p.tibia_com * down(a_t1), a_t1),
        (p.femur_mass, p.femur_inertia, hip + p.femur_com * down(a_f2), a_f2),
        (p.tibia_mass, p.tibia_inertia, knee2 + p.tibia_com * down(a_t2), a_t2),
    ]
    swing_foot = knee2 + lt * down(a_t2)
    return links, hip, swing_foot


def analytic_kinetic_energy(p, q, v, h=1e-6):
    """0.5 sum(m |v_com|^2 + I w^2) with CoM velocities from central differences."""
    plus, _, _ = link_frames(p, q + h * v)
    minus, _, _ = link_frames(p, q - h * v)
    energy = 0.0
    for (m, inertia, c1, a1), (_, _, c0, a0) in zip(plus, minus):
        vel = (c1 - c0) / (2 * h)
        omega = (a1 - a0) / (2 * h)
        energy += 0.5 * m * vel @ vel + 0.5 * inertia * omega**2
    return energy


def analytic_potential(p, q):
    links, _, _ = link_frames(p, q)
    return sum(m * p.gravity * c[1] for m, _, c, _ in links)


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: p.name)
def test_mass_matrix_against_kinetic_energy_of_links(params):
    model = RabbitModel(params)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 5)
        D = model.mass_matrix(q)
        assert np.allclose(D, D.T, atol=1e-12)
        # Polarisation: D_ij = T(e_i + e_j) - T(e_i) - T(e_j) for T = 0.5 v' D v.
        E = np.eye(5)
        D_fd = np.zeros((5, 5))
        for i in range(5):
            for j in range(5):
                D_fd[i, j] = (
                    analytic_kinetic_energy(params, q, E[i] + E[j])
                    - analytic_kinetic_energy(params, q, E[i])
                    - analytic_kinetic_energy(params, q, E[j])
                )
        assert np.allclose(D, D_fd, rtol=1e-6, atol=1e-6 * np.abs(D).max())
        v = rng.normal(size=5)
        assert model.kinetic_energy(q, v) == pytest.approx(0.5 * v @ D @ v, rel=1e-12)


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: p.name)
def test_gravity_is_gradient_of_potential(params):
    model = RabbitModel(params)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 5)
        # The potential differs from the analytic one by a constant only.
        V0 = model.potential_energy(np.zeros(5)) - analytic_potential(params, np.zeros(5))
        assert model.potential_energy(q) - V0 == pytest.approx(analytic_potential(params, q), abs=1e-9)
        G_fd = np.array(
            [
                (analytic_potential(params, q + h * e) - analytic_potential(params, q - h * e)) / (2 * h)
                for e in np.eye(5)
            ]
        )
        assert np.allclose(model.gravity(q), G_fd, atol=1e-6)


def test_coriolis_from_lagrangian(wgk_model):
    """C(q, v) v = (dD/dq . v) v - 0.5 d(v' D v)/dq, with dD/dq by central differences."""
    rng = np.random.default_rng(3)
    q, v = rng.uniform(-1, 1, 5), rng.normal(size=5)
    h = 1e-6
    dD = [(wgk_model.mass_matrix(q + h * e) - wgk_model.mass_matrix(q - h * e)) / (2 * h) for e in np.eye(5)]
    Ddot = sum(v[k] * dD[k] for k in range(5))
    expected = Ddot @ v - 0.5 * np.array([v @ dD[k] @ v for k in range(5)])
    assert np.allclose(wgk_model.bias(q, v), expected, atol=1e-6)


def test_kinematics_and_jacobians(wgk_model):
    p = wgk_model.params
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(3):
        q = rng.uniform(-1, 1, 5)
        _, hip, foot = link_frames(p, q)
        assert np.allclose(wgk_model.hip_position(q), hip, atol=1e-12)
        assert np.allclose(wgk_model.swing_foot_position(q), foot, atol=1e-12)
        J_fd = np.column_stack(
            [(link_frames(p, q + h * e)[2] - link_frames(p, q - h * e)[2]) / (2 * h) for e in np.eye(5)]
        )
        assert np.allclose(wgk_model.swing_foot_jacobian(q), J_fd, atol=1e-8)
        J_fd = np.column_stack(
            [(link_frames(p, q + h * e)[1] - link_frames(p, q - h * e)[1]) / (2 * h) for e in np.eye(5)]
        )
        assert np.allclose(wgk_model.hip_jacobian(q), J_fd, atol=1e-8)


def test_theta_is_angle_of_stance_leg_line(wgk_model):
    from rabbit_drake.model import c

    q = np.array([-0.3, 0.5, -0.4, -0.2, 0.1])
    hip = wgk_model.hip_position(q)
    # theta is minus the angle from the downward vertical of the hip -> stance foot line.
    angle = np.arctan2(-hip[0], hip[1])
    assert c @ q == pytest.approx(-angle, abs=1e-12)


def test_relabelling_swaps_the_legs(wgk_model):
    """R q describes the same posture seen from the other foot: at heel strike (both feet on the
    ground) the hip is where it was, now measured from the new stance foot, and the old stance
    foot is where the swing foot is measured from."""
    rng = np.random.default_rng(8)
    for _ in range(3):
        q = np.r_[rng.uniform(-0.6, 0.6, 4), 0.0]
        p2 = wgk_model.swing_foot_position(q)
        q[4] = -np.arctan2(p2[1], p2[0])  # rotate about the stance foot until both feet touch
        p2 = wgk_model.swing_foot_position(q)
        q_new = R @ q
        assert np.allclose(wgk_model.hip_position(q_new), wgk_model.hip_position(q) - p2, atol=1e-12)
        assert np.allclose(wgk_model.swing_foot_position(q_new), -p2, atol=1e-12)
        assert np.allclose(R @ q_new, q, atol=0)  # and swapping twice is the identity


def test_bad_shapes_are_clear(wgk_model):
    with pytest.raises(ValueError, match=r"q must have shape \(5,\)"):
        wgk_model.mass_matrix(np.zeros(4))
