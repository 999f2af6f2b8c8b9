"""A run's diagram and its Python systems are freed with its result (rabbit_drake.lifetimes): without
that, every run_scenario kept ~1.7 MB for good (benchmarks/memory_growth.py)."""

import gc
import weakref

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem, ValueProducer

from rabbit_drake.closed_loop import walk
from rabbit_drake.lifetimes import release, weak
from rabbit_drake.scenario import Scenario, build, run_scenario

KINDS = [
    dict(steps=2),
    dict(steps=2, stabiliser="finite-time", torque_limit=60.0),
    dict(steps=2, kp=1.0, ki=0.5, k3=0.01, setpoint="0.45"),
    dict(steps=2, force_x=-5.0, push_impulse=3.0, push_step=2),
    dict(steps=2, control_period=0.002, control_delay=1, sensor_noise=0.0005, seed=3),
    dict(steps=1, ground="compliant", force_x=-3.0),
]


def _systems(loop):
    parts = [loop.diagram, loop.plant, loop.controller, loop.monitor, loop.supervisor, loop.hip_force]
    return [weakref.ref(p) for p in parts if p is not None]


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: ",".join(f"{a}={b}" for a, b in k.items()))
def test_a_run_frees_its_diagram_and_systems_with_its_result(kind):
    run = run_scenario(Scenario(**kind))
    alive = _systems(run.loop)
    assert run.loop.plant.GetOutputPort("state") is not None  # the result's loop is whole
    del run
    gc.collect()
    assert [r() for r in alive] == [None] * len(alive)


def test_the_loop_of_a_result_runs_again_with_the_same_numbers():
    """While the result lives its loop is usable, and a fresh Context of it repeats the run."""
    s = Scenario(steps=3, kp=1.0, ki=0.5, setpoint="0.45")
    loop, x0, _ = build(s)
    first = walk(loop, s.steps, initial_state=x0)
    gc.collect()
    again = walk(loop, s.steps, initial_state=x0)
    for name, (t, x) in first.logs.items():
        assert np.array_equal(t, again.logs[name][0]) and np.array_equal(
            x, again.logs[name][1], equal_nan=True
        ), name
    assert run_scenario(s).walk.to_dict() == first.to_dict()


class _Counter(LeafSystem):
    def __init__(self):
        super().__init__()
        self.calls = 0
        self._entry = self.DeclareCacheEntry(
            "count",
            ValueProducer(allocate=weak(lambda: AbstractValue.Make(self.calls)), calc=weak(self._count)),
            prerequisites_of_calc={self.time_ticket()},
        )
        self.DeclareVectorOutputPort("y", 1, weak(lambda c, o: o.SetAtIndex(0, self._entry.Eval(c))))

    def _count(self, context, value):
        self.calls += 1
        value.set_value(self.calls)


def test_weak_callbacks_reach_the_system_and_do_not_keep_it():
    builder = DiagramBuilder()
    counter = builder.AddSystem(_Counter())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    assert counter.GetOutputPort("y").Eval(counter.GetMyContextFromRoot(context))[0] == 1.0
    assert counter.calls == 1
    alive = weakref.ref(counter)
    del counter, context, builder
    gc.collect()
    assert alive() is not None  # the diagram keeps its system
    release(diagram)
    del diagram
    gc.collect()
    assert alive() is None


def test_weak_leaves_other_callables_alone():
    def free(context, output):
        return None

    assert weak(free) is free
    x = BasicVector(1)
    closure = lambda: x  # noqa: E731 - a closure over no system
    assert weak(closure) is closure
    with pytest.raises(TypeError):
        weak(3)
