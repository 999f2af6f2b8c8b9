"""What one derivative evaluation of the closed loop costs, and how much of it is pydrake's floor.

The integrator evaluates the closed loop's time derivatives at a new (t, x) six or seven times per
step. This measures that evaluation (set time and state, EvalTimeDerivatives on the diagram) for:

- the package's default closed loop (build_closed_loop on wgk2003-0.50, shared dynamics);
- a skeleton with the same wiring and trivial Python calculations: a plant whose derivative reads
  an abstract "dynamics" port of its own and the torques of a controller that reads that port;
  this is Drake's and pybind11's cost for the three Python callbacks an evaluation needs;
- the MultibodyPlant and LAPACK calls of one evaluation alone (set state, force elements,
  inverse dynamics, mass matrix, the Cholesky solve and the 4 x 4 solve of the law);
- the controller's law alone (numpy on a given support solve), and what the support solve and
  the law cost inside the loop's evaluation (the evaluation without each: it answering a constant);

and the same for the compliant ground's closed loop (`wgk2003-0.30`), whose evaluation runs the
floating plant's forward dynamics and the controller's own support solve on the pinned model:

- the package's compliant closed loop at states of its first 0.6 s;
- a skeleton of its wiring (contact plant, stance estimator and controller with trivial Python
  calculations, and the package's C++ switches for the joint torques and the stance-leg
  coordinates);
- the MultibodyPlant and LAPACK calls it needs (floating plant: set state, swing-foot point and
  Jacobian, forward dynamics with the applied force; pinned model: the rigid loop's calls).

Each section ends with an upper bound on the speed of a default run: its derivative evaluations
per simulated second (measured on a short walk) at the floor's cost, with nothing else (no
witnesses, loggers or per-step work). Where that bound is below a target, the target is out of
reach in pydrake for this architecture. A second bound adds the laws the loop computes in Python
(the controller's law alone; for the compliant ground also the contact law, as in the loop).

CPU time (time.process_time), the best of --repeats rounds of --states states each.

python benchmarks/evaluation_floor.py [--repeats 7] [--states 400]
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem, ValueProducer
from scipy.linalg import lapack

from rabbit_drake.closed_loop import build_closed_loop, fixed_point_state, walk
from rabbit_drake.compliant import LegSwitch
from rabbit_drake.controller import HzdController
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import NQ, NU, RabbitModel
from rabbit_drake.simulation import make_simulator

GAIT = "wgk2003-0.50"
COMPLIANT_GAIT = "wgk2003-0.30"


class _Solve:
    """What the skeleton's dynamics port carries (a state and a matrix, as the package's does)."""

    def __init__(self):
        self.x = np.zeros(2 * NQ)
        self.solve = np.zeros((NQ, NU + 1))


class SkeletonPlant(LeafSystem):
    """The package plant's wiring with nothing computed: the floor of the framework."""

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(NQ, NQ, 0)
        state = {self.time_ticket(), self.xc_ticket()}
        self._u = self.DeclareVectorInputPort("u", NU)
        self._support = self.DeclareAbstractOutputPort(
            "dynamics", lambda: AbstractValue.Make(_Solve()), self._calc, prerequisites_of_calc=state
        )
        self.DeclareVectorOutputPort("state", 2 * NQ, lambda c, o: None, prerequisites_of_calc=state)

    def _calc(self, context, value):
        value.get_mutable_value().x = context.get_continuous_state_vector().CopyToVector()

    def DoCalcTimeDerivatives(self, context, derivatives):
        support = self._support.Eval(context)
        self._u.Eval(context)
        derivatives.SetFromVector(support.x)


class SkeletonController(LeafSystem):
    def __init__(self):
        super().__init__()
        self._dynamics = self.DeclareAbstractInputPort("dynamics", AbstractValue.Make(_Solve()))
        self._u = np.zeros(NU)
        # Drake's default prerequisites (all sources): recomputed at every stage, as the package's.
        self.DeclareVectorOutputPort("u", NU, lambda c, o: (self._dynamics.Eval(c), o.SetFromVector(self._u)))


def skeleton():
    builder = DiagramBuilder()
    plant = builder.AddSystem(SkeletonPlant())
    controller = builder.AddSystem(SkeletonController())
    builder.Connect(plant.GetOutputPort("dynamics"), controller.GetInputPort("dynamics"))
    builder.Connect(controller.GetOutputPort("u"), plant.GetInputPort("u"))
    return builder.Build()


def per_evaluation(diagram, states, repeats: int, context=None) -> float:
    """CPU us per EvalTimeDerivatives at a new (t, x), as the integrator's stages do it (in a copy of
    `context`, discrete state and all, when given)."""
    context = diagram.CreateDefaultContext() if context is None else context.Clone()
    xc = context.get_mutable_continuous_state_vector()
    best = float("inf")
    t = context.get_time()
    for round_ in range(repeats + 1):  # round 0 warms the context's caches up, untimed
        start = time.process_time()
        for x in states:
            t += 1e-4
            context.SetTime(t)
            xc.SetFromVector(x)
            diagram.EvalTimeDerivatives(context)
        if round_:
            best = min(best, time.process_time() - start)
    return 1e6 * best / len(states)


def per_call(f, states, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        for x in states:
            f(x)
        best = min(best, time.process_time() - start)
    return 1e6 * best / len(states)


class _SkeletonContactPlant(LeafSystem):
    """The compliant plant's wiring: 14 plant states and 2 bristles, a contact cache, an acceleration
    cache on the applied force (and the hip force's HasValue), and its four output ports."""

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(16)
        state = {self.time_ticket(), self.xc_ticket()}
        self._force = self.DeclareVectorInputPort("generalized_force", 7)
        self._hip = self.DeclareVectorInputPort("hip_force", 2)
        self._contact = self.DeclareCacheEntry(
            "contact",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Solve()),
                calc=lambda c, v: setattr(
                    v.get_mutable_value(), "x", c.get_continuous_state_vector().CopyToVector()
                ),
            ),
            prerequisites_of_calc=state,
        )
        self._acceleration = self.DeclareCacheEntry(
            "acceleration",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Solve()),
                calc=lambda c, v: (self._contact.Eval(c), self._force.Eval(c), self._hip.HasValue(c)),
            ),
            prerequisites_of_calc=state | {self._force.ticket()},
        )
        self._zeros = np.zeros(16)
        contact = {self._contact.ticket()}
        self.DeclareVectorOutputPort(
            "state",
            14,
            lambda c, o: o.SetFromVector(c.get_continuous_state_vector().CopyToVector()[:14]),
            prerequisites_of_calc=state,
        )
        for name, n in (("contact_forces", 4), ("feet", 8)):
            self.DeclareVectorOutputPort(
                name, n, lambda c, o: (self._contact.Eval(c), None)[1], prerequisites_of_calc=contact
            )
        self.DeclareVectorOutputPort(
            "generalized_acceleration",
            7,
            lambda c, o: (self._acceleration.Eval(c), None)[1],
            prerequisites_of_calc={self._acceleration.ticket()},
        )

    def DoCalcTimeDerivatives(self, context, derivatives):
        self._acceleration.Eval(context)
        derivatives.SetFromVector(self._zeros)


class _SkeletonEstimator(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("plant_state", 14)
        for name, n in (("contact_forces", 4), ("feet", 8), ("plant_acceleration", 7)):
            self.DeclareVectorInputPort(name, n)
        self.DeclareDiscreteState(1)
        self.DeclareAbstractOutputPort(
            "stance_selector",
            lambda: AbstractValue.Make(LegSwitch.selector(0)),
            lambda c, v: v.set_value(LegSwitch.selector(int(c.get_discrete_state(0).GetAtIndex(0)))),
            prerequisites_of_calc={self.xd_ticket()},
        )


class _SkeletonStateController(LeafSystem):
    def __init__(self):
        super().__init__()
        self._x = self.DeclareVectorInputPort("state", 2 * NQ)
        self._u = np.zeros(NU)
        self.DeclareVectorOutputPort("u", NU, lambda c, o: (self._x.Eval(c), o.SetFromVector(self._u)))


def compliant_skeleton():
    """The compliant loop's wiring with trivial Python: its three Python systems and, as in the
    package, Drake's C++ LegSwitch systems for the joint torques and the stance-leg coordinates."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(_SkeletonContactPlant())
    torques = builder.AddSystem(LegSwitch((np.zeros((7, NU)),) * 2, "u", "generalized_force"))
    estimator = builder.AddSystem(_SkeletonEstimator())
    coordinates = builder.AddSystem(LegSwitch((np.zeros((2 * NQ, 14)),) * 2, "plant_state", "state"))
    controller = builder.AddSystem(_SkeletonStateController())
    for name in ("contact_forces", "feet"):
        builder.Connect(plant.GetOutputPort(name), estimator.GetInputPort(name))
    builder.Connect(
        plant.GetOutputPort("generalized_acceleration"), estimator.GetInputPort("plant_acceleration")
    )
    builder.Connect(plant.GetOutputPort("state"), estimator.GetInputPort("plant_state"))
    builder.Connect(plant.GetOutputPort("state"), coordinates.GetInputPort("plant_state"))
    for switch in (torques, coordinates):
        builder.Connect(estimator.GetOutputPort("stance_selector"), switch.GetInputPort("stance_selector"))
    builder.Connect(coordinates.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("u"), torques.GetInputPort("u"))
    builder.Connect(torques.GetOutputPort("generalized_force"), plant.GetInputPort("generalized_force"))
    return builder.Build()


def evaluations_per_second(loop, steps: int) -> float:
    """Derivative evaluations per simulated second of a default walk of `steps` steps."""
    result = walk(loop, steps)
    return result.stats["derivative_evaluations"] / result.duration


def pinned_calls(model: RabbitModel):
    """The pinned model's MultibodyPlant and LAPACK calls of one evaluation (support solve, law)."""
    s = model.scratch("pinned")
    plant, ctx = s.plant, s.context
    rhs = np.asfortranarray(np.zeros((NQ, NU + 1)))
    A = np.eye(NU) + 0.1

    def calls(x):
        plant.SetPositionsAndVelocities(ctx, x)
        plant.CalcForceElementsContribution(ctx, s.forces)
        rhs[:, NU] = plant.CalcInverseDynamics(ctx, s.zero_v, s.forces)
        lapack.dposv(plant.CalcMassMatrix(ctx), rhs)
        lapack.dgesv(A, rhs[:NU, NU])

    return calls


@contextlib.contextmanager
def _answering(cls, name: str, function):
    """`cls.name` replaced by `function` inside the block (to weigh a part by its absence)."""
    original = getattr(cls, name)
    setattr(cls, name, function)
    try:
        yield
    finally:
        setattr(cls, name, original)


def without_parts(measure, parts) -> list[float]:
    """measure() with the first of `parts` ((cls, name, function): `_answering`) answering, then the
    first two, and so on: [one part gone, two gone, ...]. Differences of successive figures weigh
    the parts in the loop."""
    figures = []
    with contextlib.ExitStack() as stack:
        for cls, name, function in parts:
            stack.enter_context(_answering(cls, name, function))
            figures.append(measure())
    return figures


def rigid_states(count: int, rng) -> list:
    """`count` states of the rigid loop near the fixed point of GAIT."""
    q0, v0 = fixed_point_state(load_gait(GAIT))
    return [np.concatenate([q0, v0]) + 0.01 * rng.standard_normal(2 * NQ) for _ in range(count)]


def rigid_floor(states):
    """measure(repeats) -> CPU us at `states` of the rigid loop's floor parts: the skeleton, the
    MultibodyPlant and LAPACK calls of one evaluation, and the law alone (numpy on a given solve)."""
    gait = load_gait(GAIT)
    frame, model, controller = skeleton(), RabbitModel(gait.params), build_closed_loop(gait).controller
    calls, curves, X = pinned_calls(model), controller.curves_at(0.0), model.support_solve(states[0])

    def measure(repeats: int) -> tuple[float, float, float]:
        return (
            per_evaluation(frame, states, repeats),
            per_call(calls, states, repeats),
            per_call(lambda x: controller.law(x, X, curves), states, repeats),
        )

    return measure


def rigid_rows(args, rng) -> tuple[list, float, float, tuple]:
    gait = load_gait(GAIT)
    states = rigid_states(args.states, rng)
    loop = build_closed_loop(gait)
    package = per_evaluation(loop.diagram, states, args.repeats)
    frame, dynamics, law = rigid_floor(states)(args.repeats)
    model = RabbitModel(gait.params)
    X = model.support_solve(states[0])
    solve = per_call(model.support_solve, states, args.repeats)
    # The same two in the loop, where they cost more than alone (caches): the loop's evaluation
    # with the support solve, then also the law, answering a constant.
    U = np.ones(NU)
    no_solve, neither = without_parts(
        lambda: per_evaluation(build_closed_loop(gait).diagram, states, args.repeats),
        [
            (RabbitModel, "support_solve", lambda self, x, hip_force=False: X),
            (HzdController, "law", lambda self, x, X, curves: U),
        ],
    )
    rows = [
        (f"rigid closed loop ({GAIT}), one derivative evaluation", package),
        ("  skeleton: same wiring, trivial Python calcs (Drake + pybind11)", frame),
        ("  MultibodyPlant + LAPACK calls of one evaluation", dynamics),
        ("  floor: skeleton + those calls", frame + dynamics),
        ("  RabbitModel.support_solve alone (MultibodyPlant + its numpy)", solve),
        ("  HzdController.law alone (numpy, one dgesv)", law),
        ("  in the loop: RabbitModel.support_solve", package - no_solve),
        ("  in the loop: HzdController.law", no_solve - neither),
        ("  in the loop: the rest beyond the skeleton (ports' numpy, bookkeeping)", neither - frame),
    ]
    laws = (("the law's numpy alone", law),)
    return rows, frame + dynamics, evaluations_per_second(build_closed_loop(gait), 10), laws


def fixed_point_context(loop):
    """A new context of the loop's diagram with the plant at its gait's fixed point."""
    context = loop.diagram.CreateDefaultContext()
    loop.plant.set_state(loop.plant.GetMyMutableContextFromRoot(context), *fixed_point_state(loop.gait))
    return context


def compliant_states(loop, gait, seconds: float = 0.6) -> list:
    """The compliant loop's continuous states at the end of its integrator steps over `seconds`."""
    context = fixed_point_context(loop)
    simulator = make_simulator(
        loop.diagram, context, accuracy=loop.plant.default_accuracy, integrator=loop.plant.default_integrator
    )
    states = []

    def keep(root_context):
        states.append(root_context.get_continuous_state_vector().CopyToVector())
        return EventStatus.DidNothing()

    simulator.set_monitor(keep)
    simulator.AdvanceTo(seconds)
    return states


def compliant_rows(args) -> tuple[list, float, float, tuple]:
    gait = load_gait(COMPLIANT_GAIT)
    loop = build_closed_loop(gait, ground="compliant")
    states = compliant_states(loop, gait)
    states = (states * (1 + args.states // max(len(states), 1)))[: args.states]
    context = fixed_point_context(loop)
    package = per_evaluation(loop.diagram, states, args.repeats, context)
    frame = per_evaluation(compliant_skeleton(), states, args.repeats)

    contact = loop.plant.dynamics.contact
    mbp = contact.plant
    floating = mbp.CreateDefaultContext()
    force = mbp.get_applied_generalized_force_input_port().FixValue(floating, np.zeros(mbp.num_velocities()))
    acceleration = mbp.get_generalized_acceleration_output_port()
    # The contact's own frames: leg 1's foot, the lower end of the swing tibia.
    tibia, foot, world = contact._swing_tibia, contact._p_foot, contact._world
    tau = np.zeros(mbp.num_velocities())
    nx = mbp.num_positions() + mbp.num_velocities()
    pinned = pinned_calls(RabbitModel(gait.params))
    S = loop.plant.estimator.coordinates

    def calls(x):
        mbp.SetPositionsAndVelocities(floating, x[:nx])
        mbp.CalcPointsPositions(floating, tibia, foot, world)
        mbp.CalcJacobianTranslationalVelocity(floating, JacobianWrtVariable.kV, tibia, foot, world, world)
        force.GetMutableData().get_mutable_value().SetFromVector(tau)
        acceleration.Eval(floating)
        pinned(S(x[:nx], 0))

    calls_us = per_call(calls, states, args.repeats)
    pinned_us = per_call(lambda x: pinned(S(x[:nx], 0)), states, args.repeats)
    controller = loop.controller
    curves = controller.curves_at(0.0)
    x0 = S(states[0][:nx], 0)
    X = controller.model.support_solve(x0)
    law = per_call(lambda x: controller.law(x0, X, curves), states[:50], args.repeats)
    # In the loop, as for the rigid loop: the contact law's Python (its plant calls kept), then also
    # the controller's support solve, then also the law, answering constants.
    sample = loop.plant.dynamics.sample(loop.plant.dynamics.GetMyContextFromRoot(context))
    kept = (sample.values, sample.bristle_rates, sample.generalized_force)

    def plant_calls_only(self, scratch, state, values, out):
        plant, frame, point, w = self.plant, self._swing_tibia, self._p_foot, self._world
        plant.SetPositionsAndVelocities(scratch, state[:nx])
        plant.CalcPointsPositions(scratch, frame, point, w)
        plant.CalcJacobianTranslationalVelocity(scratch, JacobianWrtVariable.kV, frame, point, w, w)
        out.values, out.bristle_rates, out.generalized_force = kept
        out.state, out.state_sum = state, sum(values)
        return True

    def loop_evaluation():
        c = build_closed_loop(gait, ground="compliant")
        return per_evaluation(c.diagram, states, args.repeats, fixed_point_context(c))

    U = np.ones(NU)
    no_contact, no_solve, neither = without_parts(
        loop_evaluation,
        [
            (type(contact), "evaluate", plant_calls_only),
            (RabbitModel, "support_solve", lambda self, x, hip_force=False: X),
            (HzdController, "law", lambda self, x, X, curves: U),
        ],
    )
    rest = neither - frame - (calls_us - pinned_us)  # `neither` still makes the floating plant's calls
    rows = [
        (f"compliant closed loop ({COMPLIANT_GAIT}), one derivative evaluation", package),
        ("  skeleton: same wiring, trivial Python calcs (Drake + pybind11)", frame),
        ("  MultibodyPlant + LAPACK calls (floating dynamics, pinned solve)", calls_us),
        ("  floor: skeleton + those calls", frame + calls_us),
        ("  HzdController.law alone (numpy, one dgesv)", law),
        ("  in the loop: the contact law's Python (GroundContact.evaluate)", package - no_contact),
        ("  in the loop: the controller's RabbitModel.support_solve", no_contact - no_solve),
        ("  in the loop: HzdController.law", no_solve - neither),
        ("  in the loop: the rest beyond the skeleton and the plant calls", rest),
    ]
    laws = (("the contact law's Python in the loop", package - no_contact), ("the law's numpy alone", law))
    return (
        rows,
        frame + calls_us,
        evaluations_per_second(build_closed_loop(gait, ground="compliant"), 2),
        laws,
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--states", type=int, default=400)
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.states < 1:
        parser.error("--repeats and --states must be >= 1")
    rng = np.random.default_rng(0)
    print(f"CPU us per evaluation, best of {args.repeats} x {args.states} states")
    for section, target in ((rigid_rows(args, rng), 50), (compliant_rows(args), 10)):
        rows, floor, per_second, laws = section
        for name, us in rows:
            print(f"{name:<72}{us:8.1f}")
        bound = 1e6 / (per_second * floor)
        print(
            f"  a default run: {per_second:.0f} evaluations per simulated second; at the floor, the "
            f"evaluations alone run at {bound:.1f}x real time (target {target}x)"
        )
        # The laws are computation the loop cannot do without: with them at their cost as measured.
        with_laws = 1e6 / (per_second * (floor + sum(us for _, us in laws)))
        print(f"  and with {' and '.join(name for name, _ in laws)} added: {with_laws:.1f}x real time")


if __name__ == "__main__":
    main()
