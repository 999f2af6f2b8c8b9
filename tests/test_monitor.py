"""The step monitor: per-step figures computed in the diagram from what the plant received."""

import numpy as np
import pytest

from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gaits import load_gait
from rabbit_drake.impact import rigid_impact
from rabbit_drake.monitor import StepMonitor
from rabbit_drake.scenario import Scenario, run_scenario
from rabbit_drake.walking import StepRecord


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


def test_a_torque_limit_of_30_gives_peaks_of_30_exactly():
    """The observation issue's command: the post-run re-evaluation reported 30.000315 N m."""
    run = run_scenario(
        Scenario(
            steps=6,
            kp=5.0,
            ki=2.0,
            setpoint="0.5",
            force_x=-3.0,
            force_from_step=2,
            stabiliser="finite-time",
            torque_limit=30.0,
        )
    )
    assert run.status == "walking"
    peaks = [s.peak_torque for s in run.walk.steps]
    assert max(peaks) == 30.0 and all(p <= 30.0 for p in peaks)
    assert all(p <= 30.0 for s in run.walk.steps for p in s.peak_torques)
    # The steps that reached the limit spent time there; the others none.
    for s in run.walk.steps:
        assert (s.saturated_time > 0) == (s.peak_torque == 30.0)


def test_every_figure_is_a_value_the_ports_had(gait):
    """Each step's figures against the loggers of the same ports: no logged value beyond them, and
    each figure is one the ports had (the loggers record the end of every integrator step; the
    monitor also the instant just after each impact, which they miss by the 7.5e-9 s step after it)."""
    result = walk(build_closed_loop(gait), 4)
    t, u = result.logs["u"]
    _, F = result.logs["stance_force"]
    start = 0.0
    for s in result.steps:
        # At `start` the loggers have the step before's end (but the run's first instant at 0).
        inside = ((t > start) | ((t == 0.0) & (s.step == 1))) & (t <= s.t_impact)
        logged = np.abs(u[:, inside]).max(axis=1)
        assert np.all(logged <= np.array(s.peak_torques) + 1e-12)
        np.testing.assert_allclose(s.peak_torques, logged, rtol=1e-6)
        F_T, F_N = F[:, inside]
        assert F_N.min() >= s.min_normal_force - 1e-9
        assert s.min_normal_force == pytest.approx(F_N.min(), rel=1e-6)
        assert np.max(np.abs(F_T) / F_N) <= s.max_friction_ratio + 1e-12
        assert s.max_friction_ratio == pytest.approx(np.max(np.abs(F_T) / F_N), rel=1e-6)
        assert s.peak_torque == max(s.peak_torques)
        start = s.t_impact
    # Rates and impulses are the walker's record of each impact.
    _, record = result.logs["step_record"]
    for s in result.steps:
        row = np.flatnonzero(record[StepRecord.STEP_COUNT] == s.step)[0]
        assert s.step_length == record[StepRecord.STEP_LENGTH, row]
        assert s.impulse_normal == record[StepRecord.IMPULSE_N, row]
        assert s.impulse_ratio == pytest.approx(abs(s.impulse_tangential) / s.impulse_normal, rel=1e-15)
        assert s.rate == s.step_length / s.step_time


def _refined_peak(t: np.ndarray, y: np.ndarray) -> float:
    """The largest sample, refined by the parabola through it and its neighbours where they are
    apart (not across an impact's isolation step)."""
    j = int(np.argmax(y))
    best = float(y[j])
    if 0 < j < len(y) - 1 and min(t[j] - t[j - 1], t[j + 1] - t[j]) > 1e-6:
        c = np.polyfit(t[j - 1 : j + 2] - t[j], y[j - 1 : j + 2], 2)
        vertex = -c[1] / (2 * c[0]) if c[0] < 0 else None
        if vertex is not None and t[j - 1] - t[j] < vertex < t[j + 1] - t[j]:
            best = max(best, float(np.polyval(c, vertex)))
    return best


def test_peak_torques_against_a_dense_sampled_reference(gait):
    """At an accuracy where the trajectories agree (1e-10), the monitor's peaks against the same run
    sampled every 0.2 ms (its largest samples refined by parabolas) and the torques at each impact's
    pre-impact state: within 1e-6 N m. Between its samples 20 ms apart the peak would be missed by
    up to 0.04 N m: the monitor ends integrator steps at the extrema it predicts."""
    monitored = walk(build_closed_loop(gait), 2, accuracy=1e-10)
    loop = build_closed_loop(gait)
    dense = walk(loop, 2, accuracy=1e-10, max_step=2e-4)
    t, u = dense.logs["u"]
    start, first = 0.0, np.abs(u[:, 0])  # the torques at the first instant of each step
    for s, d, pre in zip(monitored.steps, dense.steps, dense.pre_impact):
        inside = (t > start) & (t < d.t_impact)
        at_impact = np.abs(loop.controller.torques(pre[:5], pre[5:], d.w))
        interior = [_refined_peak(t[inside], np.abs(u[i, inside])) for i in range(4)]
        reference = np.maximum(np.maximum(interior, at_impact), first)
        np.testing.assert_allclose(s.peak_torques, reference, rtol=0, atol=1e-6)
        after = rigid_impact(loop.plant.model, pre[:5], pre[5:])
        first = np.abs(loop.controller.torques(after.q_plus, after.v_plus, d.w))
        start = d.t_impact
    # At the default accuracy (steps of some 15 ms), without ending integrator steps at the predicted
    # extrema the samples miss a peak by 0.04 N m.
    coarse = build_closed_loop(gait)
    coarse.monitor.predict = False
    missed = np.array(walk(coarse, 2).steps[1].peak_torques)
    found = np.array(walk(build_closed_loop(gait), 2).steps[1].peak_torques)
    assert max(found - missed) > 0.01 and max(found - reference) < 1e-3


def test_the_monitor_documents_its_ports():
    monitor = StepMonitor(4, 10, np.ones(5), -0.2, 0.2)
    names = [monitor.get_input_port(i).get_name() for i in range(monitor.num_input_ports())]
    assert names == [
        "u",
        "stance_force",
        "swing_foot",
        "state",
        "saturated_time",
        "step_record",
        "guard",
        "pi_state",
    ]
    assert [monitor.get_output_port(i).get_name() for i in range(monitor.num_output_ports())] == [
        "last_step",
        "time_to_extremum",
    ]
    with pytest.raises(ValueError, match="tolerance must be a number in"):
        monitor.set_tolerance(monitor.CreateDefaultContext(), 0.0)
