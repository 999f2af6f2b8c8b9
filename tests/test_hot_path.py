"""The simulation's hot path against plain formulas, and its cache values across contexts."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from rabbit_drake.closed_loop import build_closed_loop, fixed_point_state
from rabbit_drake.controller import PD, FiniteTime, HzdController
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import NQ, NU, B, RabbitModel
from rabbit_drake.plant import RabbitPlant, StepRecord, SupportSolve
from rabbit_drake.scenario import Scenario, run_scenario
from rabbit_drake.simulation import make_simulator
from rabbit_drake.zero_dynamics import ZeroDynamics


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


def states_near_the_orbit(gait, n=5):
    q0, v0 = fixed_point_state(gait)
    rng = np.random.default_rng(7)
    return [(q0 + 0.05 * rng.standard_normal(NQ), v0 + 0.3 * rng.standard_normal(NQ)) for _ in range(n)]


@pytest.mark.parametrize("stabiliser", [PD(), FiniteTime()], ids=["pd", "finite-time"])
def test_law_is_the_computed_torque_of_the_model(gait, stabiliser):
    """u = (J_y D^-1 B)^-1 (v + J_y D^-1 (C q' + G) + d2hd/dtheta2 (c q')^2), with D, C q' and G from
    the model's separate calls and y, y', dhd/dtheta from `terms`."""
    controller = HzdController(gait, stabiliser=stabiliser)
    model = RabbitModel(gait.params)
    for w in (0.0, 0.7):
        for q, v in states_near_the_orbit(gait):
            y, ydot, dhd, d2 = controller.terms(q, v, w)
            c = np.array([-1.0, 0.0, -0.5, 0.0, -1.0])
            J_y = np.hstack([np.eye(NU), np.zeros((NU, 1))]) - np.outer(dhd, c)
            D = model.mass_matrix(q)
            h = model.bias(q, v) + model.gravity(q)
            LgLfh = J_y @ np.linalg.solve(D, B)
            expected = np.linalg.solve(LgLfh, stabiliser(y, ydot) + J_y @ np.linalg.solve(D, h) + d2)
            assert controller.torques(q, v, w) == pytest.approx(expected, rel=1e-10, abs=1e-9)


def test_finite_time_stabiliser_is_bhat_bernsteins_psi():
    """v = psi(y, eps y') / eps^2 elementwise (the float loop against the formula in numpy): odd in
    (y, y'), zero at the origin, and inf (never an OverflowError) at a wild trial state."""
    ft = FiniteTime(a=0.8, epsilon=0.2)
    rng = np.random.default_rng(3)
    y, ydot = rng.normal(0, 0.05, (2, 200, NU))
    y[::7, 0], ydot[::5, 1] = 0.0, 0.0
    a, eps = ft.a, ft.epsilon
    x2 = eps * ydot
    phi = y + np.sign(x2) * np.abs(x2) ** (2 - a) / (2 - a)
    expected = (-np.sign(x2) * np.abs(x2) ** a - np.sign(phi) * np.abs(phi) ** (a / (2 - a))) / eps**2
    got = np.array([ft(yi, vi) for yi, vi in zip(y, ydot)])
    assert got == pytest.approx(expected, rel=1e-13, abs=1e-15)
    assert np.array([ft(-yi, -vi) for yi, vi in zip(y, ydot)]) == pytest.approx(-got, rel=1e-15)
    assert np.array_equal(ft([0.0] * NU, [0.0] * NU), np.zeros(NU))
    with np.errstate(all="raise"):  # no numpy warning either
        wild = ft(np.zeros(NU), np.array([1e307, -1e307, np.nan, 0.0]))
    assert wild[0] == -np.inf and wild[1] == np.inf and np.isnan(wild[2])
    # numpy's broadcasting, as before the float loop; shapes that do not broadcast are a clear error.
    assert ft(y[0, 0], ydot[0]) == pytest.approx(ft(np.full(NU, y[0, 0]), ydot[0]), rel=1e-15)
    with pytest.raises(ValueError, match=r"y and ydot must have one shape .* got \(4,\) and \(3,\)"):
        ft(y[0], ydot[0, :3])


def test_support_solve_is_kept_for_its_state_and_recomputed_for_another(gait):
    model = RabbitModel(gait.params)
    support = SupportSolve(model.fork())
    (q, v), (q2, v2) = states_near_the_orbit(gait, 2)
    x = np.concatenate([q, v])
    first = support.fill(x.copy()).solve
    assert support.fill(x.copy()).solve is first  # the same state: kept
    assert support.fill(x.copy(), hip_force=True).solve.shape == (NQ, NU + 3)  # asked for more: recomputed
    x2 = np.concatenate([q2, v2])
    assert support.fill(x2).solve == pytest.approx(model.support_solve(x2), rel=1e-12)
    D, h = model.dynamics_terms(q2, v2)
    assert support.solve == pytest.approx(np.linalg.solve(D, np.column_stack([B, h])), rel=1e-9, abs=1e-9)


def test_one_diagram_two_contexts_interleaved_as_each_alone(gait):
    """Every cache value lives in its Context: two runs of one diagram (different starts and
    parameters w), advanced in turn, end where each ends alone on a diagram of its own (bit for
    bit)."""
    zd = ZeroDynamics.of(gait)
    starts = [zd.post_impact_state(zd.zeta_star), zd.post_impact_state(0.9 * zd.zeta_star)]
    ws = [0.0, 0.5]

    def simulator(start, w, loop):
        context = loop.diagram.CreateDefaultContext()
        loop.plant.set_state(loop.plant.GetMyMutableContextFromRoot(context), *start)
        loop.controller.get_w_input_port().FixValue(loop.controller.GetMyMutableContextFromRoot(context), [w])
        return make_simulator(loop.diagram, context)

    times = np.linspace(0.05, 1.0, 20)
    alone = []
    for start, w in zip(starts, ws):
        sim = simulator(start, w, build_closed_loop(gait))
        for t in times:  # the same stops as below (each AdvanceTo ends an integrator step)
            sim.AdvanceTo(t)
        alone.append(sim.get_context().get_continuous_state_vector().CopyToVector())
    loop = build_closed_loop(gait)
    together = [simulator(start, w, loop) for start, w in zip(starts, ws)]
    for t in times:
        for sim in together:
            sim.AdvanceTo(t)
    for sim, x in zip(together, alone):
        assert np.array_equal(sim.get_context().get_continuous_state_vector().CopyToVector(), x)
    # The two runs are different runs (the second starts off the orbit and has not converged).
    assert not np.allclose(alone[0], alone[1], atol=1e-3)


@pytest.mark.parametrize("stabiliser", ["pd", "finite-time"])
def test_each_impact_is_approached_in_two_steps_and_isolated(stabiliser):
    """`simulation.advance` lands within Drake's isolation window from the step before the impact
    (once its quadratic prediction is good to a fraction of the window), so the millisecond before
    each impact holds two integrator step ends and the impact itself (and at times one where the
    step monitor samples an extremum); the guard at every impact is zero to the event tolerance
    (the swing foot's height, m). Both at accuracy 1e-5: at its own default, 5e-8, the finite-time
    loop's shorter steps (2.7 ms) sometimes leave one more first."""
    result = run_scenario(Scenario(steps=6, stabiliser=stabiliser, accuracy=1e-5)).walk
    assert result.status == "walking"
    t, _ = result.logs["state"]
    for step in result.steps:
        assert 3 <= np.count_nonzero((t > step.t_impact - 1e-3) & (t <= step.t_impact)) <= 4
    _, record = result.logs["step_record"]
    assert np.abs(record[StepRecord.GUARD]).max() < 1e-9


def test_a_running_context_clones_and_the_clone_runs_on(gait):
    """Cache values hold scratch models (with plant contexts); cloning a context copies them as
    forks, so a context cloned mid-run simulates on: two clones bit for bit alike, and like the
    original to the integration accuracy (its integrator, warm, steps differently)."""
    loop = build_closed_loop(gait)
    context = loop.diagram.CreateDefaultContext()
    loop.plant.set_state(loop.plant.GetMyMutableContextFromRoot(context), *fixed_point_state(gait))
    simulator = make_simulator(loop.diagram, context)
    simulator.AdvanceTo(0.3)
    clones = [make_simulator(loop.diagram, context.Clone()) for _ in range(2)]
    for sim in [simulator, *clones]:
        sim.AdvanceTo(0.9)  # through the first impact
    x, y, z = (s.get_context().get_continuous_state_vector().CopyToVector() for s in [simulator, *clones])
    assert np.array_equal(y, z)
    assert y == pytest.approx(x, abs=1e-5)
    record = loop.plant.get_step_record_output_port().Eval(
        loop.plant.GetMyContextFromRoot(clones[0].get_context())
    )
    assert record[StepRecord.STEP_COUNT] == 1


def test_a_non_finite_trial_state_gives_nan_not_an_abort():
    """MultibodyPlant aborts (SystemExit) on a NaN state; the hot path answers NaN instead, so an
    error-controlled integrator rejects the step and retries with a smaller one."""
    from rabbit_drake.model import RabbitModel

    model = RabbitModel()
    for bad in (np.full(10, np.nan), np.r_[np.zeros(9), np.inf]):
        assert np.isnan(model.support_solve(bad)).all()
        assert np.isnan(model.support_solve(bad, hip_force=True)).all()
        assert all(np.isnan(a).all() for a in model.walking_kinematics(bad))
        assert np.isnan(model.ground_reaction(bad, np.zeros(5))).all()
        assert np.isnan(model.swing_foot_acceleration(bad, np.zeros(5))).all()
    assert np.isfinite(model.support_solve(np.zeros(10))).all()  # and a good state after a bad one


class Quantiser(LeafSystem):
    """An encoder model between plant and controller: angles rounded to multiples of `resolution`."""

    def __init__(self, resolution: float):
        super().__init__()
        self.resolution = resolution
        self.DeclareVectorInputPort("x", 2 * NQ)
        self.DeclareVectorOutputPort("measured", 2 * NQ, self._measure)

    def _measure(self, context, output):
        x = self.get_input_port(0).Eval(context).copy()
        x[:NQ] = np.rint(x[:NQ] / self.resolution) * self.resolution
        output.SetFromVector(x)


def test_the_controller_reads_its_state_input_even_with_the_plants_dynamics_wired(gait):
    """With a sensor model between plant and controller, the plant's shared support solve is for
    another state: the controller computes the law at what it was given, on its own model."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(RabbitPlant(gait.params))
    controller = builder.AddSystem(HzdController(gait))
    sensor = builder.AddSystem(Quantiser(1e-3))
    builder.Connect(plant.get_state_output_port(), sensor.get_input_port(0))
    builder.Connect(sensor.get_output_port(0), controller.get_state_input_port())
    builder.Connect(plant.get_dynamics_output_port(), controller.get_dynamics_input_port())
    builder.Connect(controller.get_u_output_port(), plant.get_u_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    q, v = fixed_point_state(gait)
    q = q + np.array([3e-4, -2e-4, 1e-4, 4e-4, -1e-4])  # off the encoder's grid
    plant.set_state(plant.GetMyMutableContextFromRoot(context), q, v)
    u = controller.get_u_output_port().Eval(controller.GetMyContextFromRoot(context))
    measured = np.rint(q / 1e-3) * 1e-3
    np.testing.assert_allclose(u, controller.torques(measured, v), rtol=1e-12, atol=1e-9)
    assert np.abs(u - controller.torques(q, v)).max() > 0.1  # the quantisation moves the torques
    # Without the sensor the shared solve is used, at the plant's state.
    loop = build_closed_loop(gait)
    root = loop.diagram.CreateDefaultContext()
    loop.plant.set_state(loop.plant.GetMyMutableContextFromRoot(root), q, v)
    u_true = loop.controller.get_u_output_port().Eval(loop.controller.GetMyContextFromRoot(root))
    np.testing.assert_allclose(u_true, controller.torques(q, v), rtol=1e-12, atol=1e-9)
