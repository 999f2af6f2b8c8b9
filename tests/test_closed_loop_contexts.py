"""One diagram, two threads: all simulation state and scratch live in the Context (see also
test_hot_path.py for contexts interleaved in one thread)."""

import threading

import numpy as np

from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gaits import load_gait
from rabbit_drake.zero_dynamics import ZeroDynamics


def _start(loop, zeta_factor):
    zd = ZeroDynamics.of(loop.gait)
    context = loop.diagram.CreateDefaultContext()
    loop.plant.set_state(
        loop.plant.GetMyMutableContextFromRoot(context), *zd.post_impact_state(zeta_factor * zd.zeta_star)
    )
    return context


def _final(loop, context):
    plant_context = loop.plant.GetMyContextFromRoot(context)
    return np.concatenate(
        [
            plant_context.get_continuous_state_vector().CopyToVector(),
            plant_context.get_discrete_state(0).CopyToVector(),
        ]
    )


def test_two_threads_on_one_diagram_give_the_serial_results():
    loop = build_closed_loop(load_gait("wgk2003-0.50"))
    serial = [walk(loop, 3, initial_state=None).rates() for _ in range(2)]
    out = [None, None]

    def run(i):
        out[i] = walk(loop, 3).rates()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(o, serial[0]) for o in out) and np.array_equal(serial[0], serial[1])
