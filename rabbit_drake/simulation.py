"""One place that configures Drake's Simulator for hybrid walking and advances it (drake notes).

Heel strike is a witness function, and Drake isolates a witness's zero by bisection from
the start of the integrator step in which it changed sign: when the zero lies late in a long
step, every bisection that lands before it ends the isolation and a new step overshoots
again, so isolating to 1e-8 s costs hundreds of derivative evaluations. `advance` instead
approaches a predicted event: while the walker's ``time_to_impact`` output says the impact is
near, it advances the simulator to just before the predicted time (Newton-like, the
prediction sharpening quadratically as it gets close), then over the zero in one step a
little longer than the isolation window. Drake's witness still finds and handles the impact;
the approach only chooses where integrator steps end (limiting a step by the end time of
`AdvanceTo` keeps the integrator's own step-size choice intact). A wrong prediction costs
time, never accuracy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator, SimulatorStatus
from pydrake.systems.framework import EventStatus

# Error-controlled explicit integrators that Drake offers by name.
INTEGRATORS = {"rk3": "runge_kutta3", "rk5": "runge_kutta5", "bs3": "bogacki_shampine3"}
DEFAULT_INTEGRATOR = "rk5"
DEFAULT_ACCURACY = 1e-5
# Drake isolates witness zeros to 0.01 * (context accuracy) seconds.
_ISOLATION_PER_ACCURACY = 0.01


def make_simulator(
    system,
    context=None,
    *,
    accuracy: float = DEFAULT_ACCURACY,
    event_time_tolerance: float = 1e-8,
    max_step: float = 0.02,
    integrator: str = DEFAULT_INTEGRATOR,
) -> Simulator:
    """An initialised Simulator whose witnesses work, ready for AdvanceTo or `advance`.

    - The context gets an accuracy, without which the first witness trigger
      throws; Drake derives the witness isolation window from it, so it is
      set to give event times to `event_time_tolerance` seconds.
    - The integrator is error controlled with its own target `accuracy`,
      set after Initialize (Initialize copies the context accuracy into the
      integrator), so tight event isolation does not force tiny steps.
    - The maximum step is small enough that the guard cannot cross and
      re-cross zero inside one step.
    Set the context's state before calling this.
    """
    check_integration(accuracy, integrator)
    if not (0 < event_time_tolerance < 1e-2):
        raise ValueError(f"event_time_tolerance must be in (0, 0.01) s, got {event_time_tolerance!r}")
    if not (0 < max_step <= 0.1):
        raise ValueError(f"max_step must be in (0, 0.1] s, got {max_step!r}")
    simulator = Simulator(system, context) if context is not None else Simulator(system)
    simulator.get_mutable_context().SetAccuracy(event_time_tolerance / _ISOLATION_PER_ACCURACY)
    ResetIntegratorFromFlags(simulator, INTEGRATORS[integrator], max_step)
    simulator.Initialize()
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    return simulator


def check_integration(accuracy: float, integrator: str) -> None:
    """ValueError unless `integrator` is one of INTEGRATORS and `accuracy` a number in (0, 1)."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    if isinstance(accuracy, bool) or not isinstance(accuracy, (int, float)) or not (0 < accuracy < 1):
        raise ValueError(f"accuracy must be a number in (0, 1), got {accuracy!r}")


@dataclass(frozen=True)
class Advanced:
    """How `advance` ended: `terminated` by a system (named `system`) or by `stop` (`stopped`), with the
    termination's message as `reason`; else at `t_final`."""

    terminated: bool
    reason: str
    stopped: bool = False
    system: str = ""


_APPROACH = "approaching a predicted event"
_SAMPLE = "ending an integrator step where a sample is wanted"
_STOP_PREFIX = "stop: "


def _sure_within(predicted: tuple[float, float, float], now: float, tau: float, error: float) -> bool:
    """Whether the prediction `tau` made at `now` is good to `error` seconds, judged by how far the
    previous one, `predicted` = (made at, event time, time to it), was off: the prediction is a
    quadratic in time, so its error shrinks as the cube of the time to the event (10x margin)."""
    made_at, event_time, tau_before = predicted
    if not tau < tau_before:
        return False
    off = abs(event_time - (now + tau))
    return 10.0 * off * (tau / tau_before) ** 3 < error


def advance(
    simulator: Simulator,
    t_final: float,
    *,
    stop: Callable[[object], str | None] | None = None,
    time_to_event: Callable[[object], float] | None = None,
    time_to_sample: Callable[[object], float] | None = None,
    horizon: float | None = None,
) -> Advanced:
    """Advance to `t_final`, approaching each predicted event (see the module docstring).

    `stop(root_context)` is checked after every integrator step; a string ends the run with
    that reason. `time_to_event(root_context)` predicts the time to the next witnessed event
    (infinity: none near); within `horizon` (default: the integrator's maximum step) the
    approach takes over. `time_to_sample(root_context)` is the time to an instant where an
    integrator step should end (a predicted extremum of the step monitor's): within `horizon`,
    the next step ends there. Drake exceptions propagate.
    """
    context = simulator.get_mutable_context()
    integrator = simulator.get_integrator()
    # A monitor's termination names the system it ends (drake >= 1.5x refuses None).
    system = simulator.get_system()
    horizon = integrator.get_maximum_step_size() if horizon is None else horizon
    tolerance = _ISOLATION_PER_ACCURACY * context.get_accuracy()
    approaching = False
    predicted = None  # (time, predicted event time, time to it) of the last approach step
    tiny_steps = 0  # consecutive steps over a predicted zero that was not there
    quiet_until = -1.0  # after a false alarm, no approach before this time

    def monitor(root_context):
        if stop is not None:
            reason = stop(root_context)
            if reason is not None:
                return EventStatus.ReachedTermination(system, _STOP_PREFIX + reason)
        if (
            time_to_event is not None
            and not approaching
            and root_context.get_time() > quiet_until
            and time_to_event(root_context) < horizon
        ):
            return EventStatus.ReachedTermination(system, _APPROACH)
        # While approaching, each integrator step is an AdvanceTo of its own, which consults it.
        if time_to_sample is not None and not approaching and sample_wanted(root_context) < horizon:
            return EventStatus.ReachedTermination(system, _SAMPLE)
        return EventStatus.DidNothing()

    asked = [None, math.inf]  # (time, answer) of the last question: a step's end is asked about twice

    def sample_wanted(root_context) -> float:
        """`time_to_sample`, unless the predicted event comes first (its instant is sampled anyway)."""
        now = root_context.get_time()
        if asked[0] == now:
            return asked[1]
        tau = time_to_sample(root_context)
        if tau < horizon and time_to_event is not None and tau >= time_to_event(root_context):
            tau = math.inf
        asked[:] = now, tau
        return tau

    simulator.set_monitor(monitor)
    try:
        while context.get_time() < t_final:
            target = t_final
            if approaching:
                tau = time_to_event(context)
                now = context.get_time()
                if not tau < 2 * horizon:
                    approaching, predicted = False, None  # the event happened, or is no longer near
                    continue
                # Land just short of the predicted zero; once within the isolation window, step over it.
                tiny_steps = tiny_steps + 1 if tau <= tolerance else 0
                if tiny_steps > 3:  # the zero is not where predicted (a grazing foot): let Drake find it
                    approaching, tiny_steps = False, 0
                    quiet_until = context.get_time() + horizon
                    continue
                if tau <= tolerance:
                    step = 1.5 * tolerance
                elif predicted is not None and _sure_within(predicted, now, tau, 0.25 * tolerance):
                    step = tau - 0.5 * tolerance  # into the isolation window at once
                else:
                    step = tau * (1 - 1e-3)
                predicted = (now, now + tau, tau)
                target = min(t_final, now + step)
            if time_to_sample is not None:
                tau = sample_wanted(context)
                if tau < horizon:
                    target = min(target, context.get_time() + tau)
            status = simulator.AdvanceTo(target)
            if status.reason() != SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                continue
            message = status.message()
            if message == _APPROACH:
                approaching, predicted = True, None
                continue
            if message == _SAMPLE:
                continue
            if message.startswith(_STOP_PREFIX):
                return Advanced(True, message[len(_STOP_PREFIX) :], stopped=True)
            return Advanced(True, message, system=status.system().get_name())
    finally:
        simulator.clear_monitor()
    return Advanced(False, f"reached t = {t_final:g} s")
