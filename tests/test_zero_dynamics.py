"""The hybrid zero dynamics and the restricted Poincare map against the full model."""

import numpy as np
import pytest
from numpy.polynomial import chebyshev

from rabbit_drake.closed_loop import build_closed_loop, pre_impact_states, walk
from rabbit_drake.controller import HzdController
from rabbit_drake.gaits import load_gait
from rabbit_drake.impact import rigid_impact
from rabbit_drake.model import NQ, RabbitModel, c
from rabbit_drake.virtual_constraints import Gait
from rabbit_drake.zero_dynamics import ZeroDynamics


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


def zeta_of(model, x):
    """zeta = xi2^2 / 2 with xi2 = gamma0(q) q' (angular momentum about the stance foot)."""
    q, v = x[:NQ], x[NQ:]
    return 0.5 * (model.mass_matrix(q)[NQ - 1] @ v) ** 2


def test_quadrature_converges(gait):
    fine = ZeroDynamics.of(gait, nodes=160)
    coarse = ZeroDynamics.of(gait, nodes=32)
    assert coarse.V_minus == pytest.approx(fine.V_minus, rel=1e-10)
    assert coarse.delta_zero_sq == pytest.approx(fine.delta_zero_sq, rel=1e-12)
    zp = fine.delta_zero_sq * fine.zeta_star
    assert coarse.step_time(zp) == pytest.approx(fine.step_time(zp), rel=1e-8)


def test_fixed_point_and_angular_momentum(gait):
    zd = ZeroDynamics.of(gait)
    assert zd.has_stable_orbit and 0 < zd.delta_zero_sq < 1
    assert zd.rho(zd.zeta_star) == pytest.approx(zd.zeta_star, rel=1e-12)
    model = RabbitModel(gait.params)
    q, v = zd.pre_impact_state(zd.zeta_star)
    # xi2 is the angular momentum about the stance foot, clockwise (negative) when walking forward.
    xi2 = model.mass_matrix(q)[NQ - 1] @ v
    assert xi2 == pytest.approx(model.angular_momentum_about(q, v, (0.0, 0.0)), rel=1e-12)
    assert xi2 < 0
    assert 0.5 * xi2**2 == pytest.approx(zd.zeta_star, rel=1e-12)


def test_restricted_map_matches_full_model(gait):
    """From S cap Z off the fixed point, zeta over 3 full-model steps follows rho."""
    zd = ZeroDynamics.of(gait)
    model = RabbitModel(gait.params)
    zeta0 = 1.3 * zd.zeta_star
    loop = build_closed_loop(gait)
    result = walk(loop, 3, initial_state=zd.post_impact_state(zeta0), accuracy=1e-7)
    assert result.status == "walking"
    simulated = [zeta_of(model, x) for x in pre_impact_states(result)]
    predicted, rates, z = [], [], zeta0
    for _ in range(3):
        rates.append(zd.rate(z))
        z = zd.rho(z)
        predicted.append(z)
    assert np.allclose(simulated, predicted, rtol=1e-4)
    assert np.allclose(result.rates(), rates, atol=1e-3)
    # Iterates approach zeta* at the rate delta_zero^2.
    assert (simulated[1] - zd.zeta_star) / (simulated[0] - zd.zeta_star) == pytest.approx(
        zd.delta_zero_sq, rel=1e-3
    )


def test_outputs_vanish_after_every_impact(gait):
    # At the default accuracy (1e-4) |y'| after impacts is about 1e-5; 1e-6 gives about 1e-7.
    loop = build_closed_loop(gait)
    result = walk(loop, 6, accuracy=1e-6)
    model = RabbitModel(gait.params)
    for x in pre_impact_states(result):
        r = rigid_impact(model, x[:NQ], x[NQ:])
        y, ydot, _, _ = loop.controller.terms(r.q_plus, r.v_plus)
        assert np.abs(y).max() < 1e-6 and np.abs(ydot).max() < 1e-6


def test_feedforward_matches_simulated_torque_and_forces(gait):
    """Torques and ground reaction on Z (from the zero dynamics) against the closed-loop plant."""
    zd = ZeroDynamics.of(gait)
    prof = zd.along_step(zd.delta_zero_sq * zd.zeta_star)
    result = walk(build_closed_loop(gait, trajectory=True), 1)
    t_x, x = result.logs["state"]
    _, u = result.logs["u"]
    _, F = result.logs["stance_force"]
    in_step = t_x < result.steps[0].t_impact
    # The feed-forward along Z as a function of the phase s, interpolated spectrally from the nodes.
    s_sim = (c @ x[:NQ, in_step] - gait.theta_plus) / (gait.theta_minus - gait.theta_plus)
    assert s_sim.min() >= -1e-12 and s_sim.max() <= 1 + 1e-6

    def on_z(values):
        return np.array(
            [
                chebyshev.chebval(2 * s_sim - 1, chebyshev.chebfit(2 * zd.s - 1, row, len(zd.s) - 1))
                for row in values
            ]
        )

    assert np.abs(u[:, in_step] - on_z(prof.u)).max() < 1e-3  # N m, at every logged sample
    assert np.abs(F[:, in_step] - on_z(prof.stance_force)).max() < 1e-2  # N
    assert result.steps[0].step_time == pytest.approx(prof.step_time, rel=1e-6)
    # The per-step extrema are those of the orbit, not of the samples.
    fine = np.linspace(0, 1, 4001)
    dense = [
        chebyshev.chebval(2 * fine - 1, chebyshev.chebfit(2 * zd.s - 1, row, len(zd.s) - 1))
        for row in (*prof.u, *prof.stance_force)
    ]
    step = result.steps[0]
    assert step.peak_torque == pytest.approx(np.abs(dense[:4]).max(), rel=1e-4)
    assert step.min_normal_force == pytest.approx(dense[5].min(), rel=1e-5)
    assert step.max_friction_ratio == pytest.approx((np.abs(dense[4]) / dense[5]).max(), rel=1e-4)


def test_domain_of_attraction_on_full_model(gait):
    zd = ZeroDynamics.of(gait)
    low, high = zd.domain_of_attraction()
    assert low > 0 and high == np.inf
    inside = walk(build_closed_loop(gait), 2, initial_state=zd.post_impact_state(1.15 * low))
    assert inside.status == "walking"
    outside = walk(build_closed_loop(gait), 2, initial_state=zd.post_impact_state(0.85 * low))
    assert outside.status == "stopped" and len(outside.steps) == 0


def test_no_domain_of_attraction_without_a_stable_orbit():
    """delta_zero^2 > 1: the orbit exists but repels, so no zeta- converges to it."""
    zd = ZeroDynamics.of(load_gait("wgk2003-0.50-unstable"))
    assert zd.has_fixed_point and zd.delta_zero_sq > 1 and not zd.has_stable_orbit
    assert all(np.isnan(zd.domain_of_attraction()))


def test_non_regular_alpha_is_a_clear_error(gait):
    """Tilt the Bezier slope at s = 0.5 until the decoupling matrix is singular there."""
    model = RabbitModel(gait.params)
    zd = ZeroDynamics.of(gait)
    from rabbit_drake.model import B, H_inv, c
    from rabbit_drake.virtual_constraints import Bezier

    s = 0.5
    b, db, _ = Bezier(gait.alpha)(s)
    dtheta = gait.theta_minus - gait.theta_plus
    q = H_inv @ np.r_[b, gait.theta_plus + s * dtheta]
    A = np.linalg.solve(model.mass_matrix(q), B)
    g = np.linalg.solve(A[:4].T, (c @ A))  # det(A4 - d cA) = 0 iff g . d = 1
    d_target = g / (g @ g)
    # alpha_4 += delta, alpha_2 -= delta keeps b(0.5) and changes db/ds(0.5) by delta * (B4' - B2').
    h = 1e-6
    basis_slope = (Bezier(np.eye(7))(s + h)[0] - Bezier(np.eye(7))(s - h)[0]) / (2 * h)
    delta = (d_target * dtheta - db) / (basis_slope[4] - basis_slope[2])
    alpha = gait.alpha.copy()
    alpha[:, 4] += delta
    alpha[:, 2] -= delta
    bad = Gait(alpha, gait.theta_plus, gait.theta_minus, gait.params, "singular")
    assert zd.has_stable_orbit
    with pytest.raises(ValueError, match="not regular"):
        HzdController(bad)


def test_finite_time_controller_converges_to_z(gait):
    """Off Z (perturbed joint velocities), the finite-time stabiliser returns to Z within a step."""
    from rabbit_drake.controller import FiniteTime

    zd = ZeroDynamics.of(gait)
    q0, v0 = zd.post_impact_state(zd.zeta_star)
    # Perturb the joint rates but keep the angular momentum about the stance foot (zeta).
    gamma0 = RabbitModel(gait.params).mass_matrix(q0)[NQ - 1]
    dv = np.array([0.3, -0.3, 0.2, 0.2, 0.0])
    dv[NQ - 1] = -(gamma0[: NQ - 1] @ dv[: NQ - 1]) / gamma0[NQ - 1]
    v_off = v0 + dv
    loop = build_closed_loop(gait, stabiliser=FiniteTime())
    y0, ydot0, _, _ = loop.controller.terms(q0, v_off)
    assert np.abs(ydot0).max() > 0.1
    result = walk(loop, 3, initial_state=(q0, v_off), accuracy=1e-6)
    assert result.status == "walking"
    x = pre_impact_states(result)[0]
    y, ydot, _, _ = loop.controller.terms(x[:NQ], x[NQ:])
    assert np.abs(y).max() < 1e-5 and np.abs(ydot).max() < 1e-4
    assert result.steps[-1].rate == pytest.approx(zd.rate(zd.zeta_star), abs=5e-3)


@pytest.mark.parametrize(
    ("name", "stabiliser", "steps"),
    [("wgk2003-0.30", "pd", 20), ("wgk2003-0.50", "pd", 10), ("wgk2003-0.50", "finite-time", 10)],
)
def test_the_default_accuracy_holds_every_steps_rate_to_1e6(name, stabiliser, steps):
    """From the fixed point the closed loop stays on its periodic orbit, so each step's rate is the
    zero dynamics' but for the integration error, which builds up over the steps (the orbit
    attracts at delta_zero^2 per step). At `walk`'s default accuracy, 1e-5 with PD and the plant's
    finite_time_accuracy with the finite-time stabiliser, every step is within 1e-6 m/s (measured
    at most 9.8e-7 over 40 steps of the shipped gaits; the finite-time stabiliser at 1e-5 drifts
    by 3.6e-5 in these 10 steps)."""
    from rabbit_drake.plant import RabbitPlant
    from rabbit_drake.scenario import Scenario, run_scenario

    zd = ZeroDynamics.of(load_gait(name))
    walked = run_scenario(Scenario(gait=name, steps=steps, stabiliser=stabiliser)).walk
    assert walked.status == "walking" and len(walked.steps) == steps
    expected = RabbitPlant.default_accuracy if stabiliser == "pd" else RabbitPlant.finite_time_accuracy
    assert walked.stats["accuracy"] == expected
    assert max(abs(step.rate - float(zd.rate(zd.zeta_star))) for step in walked.steps) < 1e-6


def test_default_accuracy_is_the_finite_time_one_only_for_continuous_control_on_rigid_ground(gait):
    """A digital controller holds its torques between samples (a smooth vector field in each
    integrator step) and the compliant ground has its own measured default: both keep the
    plant's default accuracy with the finite-time stabiliser too."""
    from rabbit_drake.closed_loop import default_accuracy
    from rabbit_drake.compliant import CompliantRabbit
    from rabbit_drake.controller import PD, FiniteTime, SampledData
    from rabbit_drake.plant import RabbitPlant

    pd, finite_time = (build_closed_loop(gait, stabiliser=s) for s in (PD(), FiniteTime()))
    assert default_accuracy(pd) == RabbitPlant.default_accuracy
    assert default_accuracy(finite_time) == RabbitPlant.finite_time_accuracy
    digital = build_closed_loop(gait, stabiliser=FiniteTime(), sampled=SampledData(1e-3))
    assert default_accuracy(digital) == RabbitPlant.default_accuracy
    compliant = build_closed_loop(load_gait("wgk2003-0.30"), stabiliser=FiniteTime(), ground="compliant")
    assert default_accuracy(compliant) == CompliantRabbit.default_accuracy
    assert RabbitPlant.finite_time_accuracy < RabbitPlant.default_accuracy
    with pytest.raises(ValueError, match="loop must be a ClosedLoop"):
        default_accuracy(gait)
