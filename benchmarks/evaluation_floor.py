"""What one derivative evaluation of the rigid closed loop costs, and how much of it is pydrake's floor.

The integrator evaluates the closed loop's time derivatives at a new (t, x) six or seven times per
step. This measures that evaluation (set time and state, EvalTimeDerivatives on the diagram) for:

- the package's default closed loop (build_closed_loop on wgk2003-0.50, shared dynamics);
- a skeleton with the same wiring and trivial Python calculations: a plant whose derivative reads
  an abstract "dynamics" port of its own and the torques of a controller that reads that port;
  this is Drake's and pybind11's cost for the three Python callbacks an evaluation needs;
- the MultibodyPlant and LAPACK calls of one evaluation alone (set state, force elements,
  inverse dynamics, mass matrix, the Cholesky solve and the 4 x 4 solve of the law);
- the controller's law alone (numpy on a given support solve).

CPU time (time.process_time), the best of --repeats rounds of --states states each.

python benchmarks/evaluation_floor.py [--repeats 7] [--states 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from scipy.linalg import lapack

from rabbit_drake.closed_loop import build_closed_loop, fixed_point_state
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import NQ, NU, RabbitModel

GAIT = "wgk2003-0.50"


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


def per_evaluation(diagram, states, repeats: int) -> float:
    """CPU us per EvalTimeDerivatives at a new (t, x), as the integrator's stages do it."""
    context = diagram.CreateDefaultContext()
    xc = context.get_mutable_continuous_state_vector()
    best = float("inf")
    t = 0.0
    for _ in range(repeats):
        start = time.process_time()
        for x in states:
            t += 1e-4
            context.SetTime(t)
            xc.SetFromVector(x)
            diagram.EvalTimeDerivatives(context)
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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--states", type=int, default=400)
    args = parser.parse_args(argv)
    gait = load_gait(GAIT)
    q0, v0 = fixed_point_state(gait)
    rng = np.random.default_rng(0)
    states = [np.concatenate([q0, v0]) + 0.01 * rng.standard_normal(2 * NQ) for _ in range(args.states)]

    loop = build_closed_loop(gait)
    package = per_evaluation(loop.diagram, states, args.repeats)
    frame = per_evaluation(skeleton(), states, args.repeats)

    model = RabbitModel(gait.params)
    s = model.scratch("pinned")
    plant, ctx = s.plant, s.context
    rhs = np.asfortranarray(np.zeros((NQ, NU + 1)))
    A = np.eye(NU) + 0.1

    def mbp(x):
        plant.SetPositionsAndVelocities(ctx, x)
        plant.CalcForceElementsContribution(ctx, s.forces)
        rhs[:, NU] = plant.CalcInverseDynamics(ctx, s.zero_v, s.forces)
        lapack.dposv(plant.CalcMassMatrix(ctx), rhs)
        lapack.dgesv(A, rhs[:NU, NU])

    dynamics = per_call(mbp, states, args.repeats)
    controller = loop.controller
    curves = controller.curves_at(0.0)
    X = model.support_solve(states[0])
    law = per_call(lambda x: controller.law(x, X, curves), states, args.repeats)
    solve = per_call(model.support_solve, states, args.repeats)

    rows = [
        ("package closed loop, one derivative evaluation", package),
        ("  skeleton: same wiring, trivial Python calcs (Drake + pybind11)", frame),
        ("  MultibodyPlant + LAPACK calls of one evaluation", dynamics),
        ("  floor: skeleton + those calls", frame + dynamics),
        ("  RabbitModel.support_solve (MultibodyPlant + its numpy)", solve),
        ("  HzdController.law (numpy, one dgesv)", law),
        ("  the rest (ports' own numpy and bookkeeping)", package - frame - solve - law),
    ]
    print(f"CPU us per evaluation, best of {args.repeats} x {args.states} states (gait {GAIT})")
    for name, us in rows:
        print(f"{name:<68}{us:8.1f}")


if __name__ == "__main__":
    main()
