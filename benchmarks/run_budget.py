"""Where the CPU time of a default rigid run goes, and what 50x real time would leave for each part.

A default run of the rigid closed loop (`run_scenario(Scenario(steps=10))`: wgk2003-0.50 from its
fixed point, PD, rk5 at accuracy 1e-5), the best of --repeats, split into

- building the diagram (`scenario.build`);
- the simulation (`simulation.advance`), and within it the derivative evaluations (their count times
  the cost of one evaluation at the run's own logged states, `evaluation_floor.per_evaluation`) and
  the rest: the witnesses at both ends of every integrator step, the per-step checks, the step
  monitor (its samples, its predictions of extrema and the integrator steps it ends there), the
  loggers, the approach and Drake's own stepping;
- whatever else `walk` does (contexts, copying the logs).

Then the fewest derivative evaluations that keep |rate - HZD| <= 1e-6 on every step, over Drake's
error-controlled explicit integrators and a range of accuracies (counts: they do not depend on the
machine), and the budget: 50x real time allows duration / 50 of CPU. With one evaluation at its floor
(`evaluation_floor`: Drake's and pybind11's cost for the loop's Python callbacks, the MultibodyPlant
and LAPACK calls, and the law's numpy alone) and every other part as measured, the run would take
the time printed last.

CPU time (time.process_time); this machine is shared, so compare the lines of one run.

python benchmarks/run_budget.py [--repeats 7] [--states 400]
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import evaluation_floor as floor  # noqa: E402
from pydrake.systems.framework import (  # noqa: E402
    DiagramBuilder,
    EventStatus,
    PublishEvent,
    WitnessFunctionDirection,
)
from pydrake.systems.primitives import LogVectorOutput  # noqa: E402

from rabbit_drake import closed_loop, scenario  # noqa: E402
from rabbit_drake.gaits import load_gait  # noqa: E402
from rabbit_drake.model import NQ  # noqa: E402
from rabbit_drake.scenario import Scenario, run_scenario  # noqa: E402
from rabbit_drake.simulation import make_simulator  # noqa: E402
from rabbit_drake.walking import StepRecord  # noqa: E402
from rabbit_drake.zero_dynamics import ZeroDynamics  # noqa: E402

STEPS = 10
TARGET = 50.0
RATE_ERROR = 1e-6
SCAN = {
    "rk5": (5e-6, 1e-5, 1.3e-5, 1.6e-5, 2e-5, 1e-4),
    "rk3": (1e-5, 3e-5, 1e-4),
    "bs3": (5e-6, 1e-5, 1e-4),
}


class _Timed:
    """CPU seconds spent in module-level functions while timing (each wrapped in place)."""

    def __init__(self, *where):
        self.where = where  # (module, function name)
        self.seconds = dict.fromkeys((name for _, name in where), 0.0)

    @contextlib.contextmanager
    def timing(self):
        with contextlib.ExitStack() as stack:
            for module, name in self.where:
                timed = self._wrapped(getattr(module, name), name)
                stack.enter_context(floor._answering(module, name, timed))
            yield

    def _wrapped(self, function, name):
        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                self.seconds[name] += time.process_time() - start

        return timed


def run_split() -> tuple[dict, object]:
    """The CPU split of one default run, and its RunResult."""
    timed = _Timed((scenario, "build"), (closed_loop, "advance"))
    with timed.timing():
        start = time.process_time()
        run = run_scenario(Scenario(steps=STEPS))
        total = time.process_time() - start
    return {"total": total, **timed.seconds}, run


def evaluation_cost(run, states: int, repeats: int) -> float:
    """CPU us of one derivative evaluation of the run's closed loop at (up to `states` of) its logged
    states."""
    loop = run.loop
    context = loop.diagram.CreateDefaultContext()
    x0 = run.walk.logs["state"][1][:, 0]
    loop.plant.set_state(loop.plant.GetMyMutableContextFromRoot(context), x0[:NQ], x0[NQ:])
    logged = list(run.walk.logs["state"][1].T)
    if context.get_continuous_state_vector().size() != logged[0].size:
        raise SystemExit("run_budget: the loop's continuous state is not the plant state it logs")
    return floor.per_evaluation(loop.diagram, logged[:states], repeats, context)


class _SteppingPlant(floor.SkeletonPlant):
    """The skeleton plant with the package plant's per-step machinery, all of it trivial: three
    witnesses that never trigger, a per-step discrete update that does nothing, a step record
    (a state output port) and two more Python output ports for the loggers."""

    def __init__(self):
        super().__init__()
        state = {self.time_ticket(), self.xc_ticket()}
        self.DeclareVectorOutputPort("stance_force", 2, lambda c, o: None, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort("accelerations", NQ, lambda c, o: None, prerequisites_of_calc=state)
        self.DeclareStateOutputPort("step_record", self.DeclareDiscreteState(StepRecord.SIZE))
        self.DeclarePerStepDiscreteUpdateEvent(lambda context, discrete_state: EventStatus.DidNothing())
        self._witnesses = [
            self.MakeWitnessFunction(
                name,
                WitnessFunctionDirection.kPositiveThenNonPositive,
                lambda context: 1.0,
                PublishEvent(lambda context, event: None),
            )
            for name in ("heel_strike", "stance_and_falls", "hip_reversed")
        ]

    def DoGetWitnessFunctions(self, context):
        return self._witnesses


def stepping_floor(duration: float, integrator_steps: int, repeats: int) -> float:
    """CPU us per integrator step of Drake's and pybind11's per-step work with the package's machinery
    (three witnesses at both ends of each step, the per-step update, the loggers of the state, the
    torques, the stance force, the accelerations and the step record, a monitor), all trivial:
    the skeleton simulated with it minus without it (the fastest of `repeats` rounds of each), over as
    many steps as the default run takes."""

    def simulated(machinery: bool) -> tuple[float, int]:
        builder = DiagramBuilder()
        plant = builder.AddSystem(_SteppingPlant() if machinery else floor.SkeletonPlant())
        controller = builder.AddSystem(floor.SkeletonController())
        builder.Connect(plant.GetOutputPort("dynamics"), controller.GetInputPort("dynamics"))
        builder.Connect(controller.GetOutputPort("u"), plant.GetInputPort("u"))
        if machinery:
            for port in ("state", "stance_force", "accelerations", "step_record"):
                LogVectorOutput(plant.GetOutputPort(port), builder)
            LogVectorOutput(controller.GetOutputPort("u"), builder)
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        context.get_mutable_continuous_state_vector().SetFromVector(np.full(2 * NQ, 1e-3))
        # x' = x: smooth, so a loose accuracy leaves every step at the maximum, as many as the run's.
        simulator = make_simulator(diagram, context, accuracy=0.5, max_step=duration / integrator_steps)
        if machinery:
            simulator.set_monitor(lambda root_context: EventStatus.DidNothing())
        start = time.process_time()
        simulator.AdvanceTo(duration)
        return time.process_time() - start, simulator.get_integrator().get_num_steps_taken()

    # The fastest of each, then their difference: the fastest difference of pairs is biased low by
    # the noise of both, and can come out negative.
    with_it, without = float("inf"), float("inf")
    for _ in range(repeats):
        (seconds, steps), (bare, _) = simulated(True), simulated(False)
        with_it, without = min(with_it, seconds), min(without, bare)
    return 1e6 * (with_it - without) / steps


def scan_accuracy() -> list[tuple[str, float, int, float]]:
    """(integrator, accuracy, derivative evaluations, max |rate - HZD|) of default runs."""
    zd = ZeroDynamics.of(load_gait(floor.GAIT))
    hzd = float(zd.rate(zd.zeta_star))
    rows = []
    for integrator, accuracies in SCAN.items():
        for accuracy in accuracies:
            walk = run_scenario(Scenario(steps=STEPS, accuracy=accuracy, integrator=integrator)).walk
            error = max((abs(s.rate - hzd) for s in walk.steps), default=float("inf"))
            if walk.status != "walking":
                error = float("inf")
            rows.append((integrator, accuracy, walk.stats["derivative_evaluations"], error))
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--states", type=int, default=400)
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.states < 1:
        parser.error("--repeats and --states must be >= 1")

    # Rounds of every measurement in turn, each figure the best of its rounds: the machine's speed
    # drifts, and the lines are compared with each other.
    run_scenario(Scenario(steps=1))  # warm-up: imports, Drake's first diagram
    measure_floor = floor.rigid_floor(floor.rigid_states(args.states, np.random.default_rng(0)))
    parts = run = None
    per_evaluation, floor_us = float("inf"), (float("inf"),) * 3
    for _ in range(args.repeats):
        split, result = run_split()
        if parts is None or split["total"] < parts["total"]:
            parts, run = split, result
        per_evaluation = min(per_evaluation, evaluation_cost(result, args.states, 1))
        floor_us = tuple(map(min, floor_us, measure_floor(1)))
    walk = run.walk
    evaluations, integrator_steps = walk.stats["derivative_evaluations"], walk.stats["steps_taken"]
    ms = {k: 1e3 * v for k, v in parts.items()}
    evaluating = 1e-3 * evaluations * per_evaluation
    stepping = ms["advance"] - evaluating
    other = ms["total"] - ms["build"] - ms["advance"]
    print(
        f"a default run ({floor.GAIT}, PD, {walk.stats['integrator']} {walk.stats['accuracy']:g}, "
        f"{STEPS} steps): "
        f"{walk.duration:.2f} s simulated; CPU ms, the fastest of {args.repeats} rounds"
    )
    rows = [
        (f"whole run ({walk.duration / parts['total']:.1f}x real time)", ms["total"]),
        ("  building the diagram", ms["build"]),
        ("  simulation", ms["advance"]),
        (f"    derivative evaluations: {evaluations} x {per_evaluation:.1f} us", evaluating),
        (
            f"    the rest: witnesses, per-step checks, loggers, stepping ({integrator_steps} integrator "
            f"steps, {1e3 * stepping / integrator_steps:.0f} us each)",
            stepping,
        ),
        ("  the rest of walk (contexts, logs)", other),
    ]
    for name, value in rows:
        print(f"{name:<96}{value:8.1f}")

    print(f"\nderivative evaluations of the same run, and max |rate - HZD| over its {STEPS} steps")
    scan = scan_accuracy()
    for integrator, accuracy, count, error in scan:
        mark = "" if error <= RATE_ERROR else f"   (above {RATE_ERROR:g})"
        print(f"  {integrator} {accuracy:<8g}{count:8d}   {error:.2e}{mark}")
    within = [row for row in scan if row[3] <= RATE_ERROR]
    fewest = min(within, key=lambda row: row[2]) if within else None

    skeleton, calls, law = floor_us
    budget = 1e3 * walk.duration / TARGET
    print(f"\nbudget for {TARGET:g}x real time: {budget:.1f} CPU ms")
    if fewest is None:
        print(f"  no scanned setting keeps |rate - HZD| <= {RATE_ERROR:g}")
        return
    at_floor = skeleton + calls + law
    rest = ms["build"] + stepping + other
    total = 1e-3 * fewest[2] * at_floor + rest
    print(
        f"  fewest evaluations within {RATE_ERROR:g}: {fewest[2]} ({fewest[0]} {fewest[1]:g}); "
        f"one evaluation at its floor: {skeleton:.1f} (callbacks) + {calls:.1f} (plant and LAPACK) + "
        f"{law:.1f} (the law) = {at_floor:.1f} us"
    )
    print(
        f"  those evaluations at the floor {1e-3 * fewest[2] * at_floor:.1f} + everything else as measured "
        f"{rest:.1f} = {total:.1f} ms: {walk.duration / (1e-3 * total):.1f}x real time"
    )
    per_step = stepping_floor(walk.duration, integrator_steps, args.repeats)
    stepping_at_floor = 1e-3 * integrator_steps * per_step
    bound = 1e-3 * fewest[2] * at_floor + stepping_at_floor + ms["build"] + other
    print(
        f"  and the per-step work at its floor too ({integrator_steps} steps x {per_step:.1f} us: "
        f"trivial witnesses, update, loggers and monitor), building as measured: "
        f"{bound:.1f} ms, {walk.duration / (1e-3 * bound):.1f}x real time"
    )


if __name__ == "__main__":
    main()
