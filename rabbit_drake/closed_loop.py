"""The closed loop of paper eq. (20)/(21) as a Drake Diagram, and walking it for N steps."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)
from pydrake.systems.primitives import LogVectorOutput

from .controller import PD, FiniteTime, HzdController, SampledData
from .lifetimes import weak
from .model import NQ, NU, c
from .monitor import StepMonitor, StepResult
from .params import RabbitParams
from .plant import RabbitPlant
from .simulation import DEFAULT_ACCURACY, DEFAULT_INTEGRATOR, advance, check_integration, make_simulator
from .supervisor import EventPiSupervisor, PiGains, SetpointSchedule
from .virtual_constraints import Gait
from .walking import Ending, StepRecord, WalkStatus
from .zero_dynamics import ZeroDynamics


@dataclass(frozen=True)
class HipForce:
    """A constant external force (F_x, F_z) in N on the hips, from step `from_step` on."""

    force: tuple[float, float]
    from_step: int = 1

    def __post_init__(self):
        f = tuple(float(x) for x in self.force)
        if len(f) != 2 or not all(math.isfinite(x) for x in f):
            raise ValueError(f"hip force must be two finite numbers (F_x, F_z) in N, got {self.force!r}")
        object.__setattr__(self, "force", f)
        if isinstance(self.from_step, bool) or not isinstance(self.from_step, int) or self.from_step < 1:
            raise ValueError(f"force from_step must be an integer >= 1, got {self.from_step!r}")


@dataclass(frozen=True)
class PiSettings:
    """Event-based PI control: gains, set-point schedule and the first step it acts on."""

    gains: PiGains
    setpoint: SetpointSchedule
    from_step: int = 1


@dataclass(frozen=True)
class HipPush:
    """A push at the hips: `impulse` (P_x, P_z) in N s, delivered as the constant force
    impulse / `duration` for `duration` seconds from the moment the phase s = (theta - theta+) /
    (theta- - theta+) reaches `phase` in step `step`."""

    impulse: tuple[float, float]
    phase: float
    step: int = 2
    duration: float = 0.05

    def __post_init__(self):
        p = tuple(float(x) for x in self.impulse)
        if len(p) != 2 or not all(math.isfinite(x) for x in p):
            raise ValueError(
                f"push impulse must be two finite numbers (P_x, P_z) in N s, got {self.impulse!r}"
            )
        object.__setattr__(self, "impulse", p)
        if not (isinstance(self.phase, (int, float)) and 0 < self.phase < 1):
            raise ValueError(f"push phase must be strictly between 0 and 1, got {self.phase!r}")
        if isinstance(self.step, bool) or not isinstance(self.step, int) or self.step < 1:
            raise ValueError(f"push step must be an integer >= 1, got {self.step!r}")
        if not (isinstance(self.duration, (int, float)) and 0 < self.duration <= 1):
            raise ValueError(f"push duration must be in (0, 1] s, got {self.duration!r}")


class HipForceSchedule(LeafSystem):
    """The external force on the hips: a constant force from a given step on, and a push.

    Input ports: ``step_record`` (19), ``state`` (10, for the push's phase).
    State (discrete): the time the push started (NaN before).
    Output ports: ``force`` (2), N.

    The push starts at a witness on the phase variable (an unrestricted update records the
    time) and ends at a second witness on the time, so integrator steps end at both edges of
    the force pulse.
    """

    def __init__(self, hip_force: HipForce | None, push: HipPush | None = None, gait: Gait | None = None):
        super().__init__()
        if push is not None and gait is None:
            raise ValueError("a push needs the gait (its phase variable)")
        self.hip_force, self.push = hip_force, push
        self._record = self.DeclareVectorInputPort("step_record", StepRecord.SIZE)
        self._state = self.DeclareVectorInputPort("state", 2 * NQ)
        self._started = self.DeclareDiscreteState(np.array([np.nan]))
        # The force reads the step count and the push's start, and the time only for a push: a
        # constant force is then not recomputed at every derivative evaluation.
        depends = {self._record.ticket(), self.xd_ticket()}
        if push is not None:
            depends.add(self.time_ticket())
        self.DeclareVectorOutputPort("force", 2, weak(self._calc), prerequisites_of_calc=depends)
        self._witnesses = []
        if push is not None:
            self._theta_push = gait.theta_plus + push.phase * (gait.theta_minus - gait.theta_plus)
            self._witnesses = [
                self.MakeWitnessFunction(
                    "push_start",
                    WitnessFunctionDirection.kNegativeThenNonNegative,
                    self._push_phase,
                    UnrestrictedUpdateEvent(self._start_push),
                ),
                self.MakeWitnessFunction(
                    "push_end", WitnessFunctionDirection.kPositiveThenNonPositive, self._push_left
                ),
            ]

    def get_step_record_input_port(self):
        return self._record

    def get_state_input_port(self):
        return self._state

    def get_force_output_port(self):
        return self.GetOutputPort("force")

    def DoGetWitnessFunctions(self, context):
        return self._witnesses

    def push_start(self, context) -> float:
        """When the push started in this context (NaN: not yet)."""
        return float(context.get_discrete_state(0).GetAtIndex(0))

    def force_at(self, step: int, t: float, push_start: float) -> np.ndarray:
        """The force during step `step` at time t, for a push that started at `push_start`."""
        F = np.zeros(2)
        if self.hip_force is not None and step >= self.hip_force.from_step:
            F += self.hip_force.force
        if self.push is not None and push_start <= t < push_start + self.push.duration:
            F += np.array(self.push.impulse) / self.push.duration
        return F

    def _calc(self, context, output: BasicVector):
        step = int(self._record.Eval(context)[StepRecord.STEP_COUNT]) + 1
        output.SetFromVector(self.force_at(step, context.get_time(), self.push_start(context)))

    def _push_phase(self, context) -> float:
        step = int(self._record.Eval(context)[StepRecord.STEP_COUNT]) + 1
        if step != self.push.step or not np.isnan(self.push_start(context)):
            return -1.0
        return float(c @ self._state.Eval(context)[:NQ] - self._theta_push)

    def _push_left(self, context) -> float:
        started = self.push_start(context)
        return 1.0 if np.isnan(started) else started + self.push.duration - context.get_time()

    def _start_push(self, context, event, state):
        state.get_mutable_discrete_state().get_mutable_vector(0).SetAtIndex(0, context.get_time())
        return EventStatus.Succeeded()


@dataclass
class ClosedLoop:
    """The diagram of eq. (20) and handles on its parts."""

    diagram: object
    plant: RabbitPlant
    controller: HzdController
    supervisor: EventPiSupervisor | None
    hip_force: HipForceSchedule | None
    loggers: dict
    gait: Gait
    monitor: StepMonitor | None = None  # the per-step figures
    live_view: object | None = None  # the MeshcatVisualizer of `meshcat`, if any


GROUNDS = ("rigid", "compliant")


def make_plant(params: RabbitParams, ground: str = "rigid"):
    """The simulated robot: rigid impacts (`RabbitPlant`) or compliant ground (`CompliantRabbit`)."""
    if ground == "rigid":
        return RabbitPlant(params)
    if ground == "compliant":
        from .compliant import CompliantRabbit

        return CompliantRabbit(params)
    raise ValueError(f"ground must be one of {', '.join(GROUNDS)}, got {ground!r}")


def build_closed_loop(
    gait: Gait,
    *,
    plant_params: RabbitParams | None = None,
    ground: str = "rigid",
    pi: PiSettings | None = None,
    hip_force: HipForce | None = None,
    push: HipPush | None = None,
    stabiliser: FiniteTime | PD | None = None,
    delta_alpha=None,
    torque_limit: float | None = None,
    sampled: SampledData | None = None,
    plant: RabbitPlant | None = None,
    trajectory: bool = False,
    meshcat=None,
) -> ClosedLoop:
    """Plant, HZD controller (on the gait's design model), optional supervisor and hip force, loggers.

    `plant_params` makes the simulated robot differ from the design model
    (experiment B); the controller always keeps `gait.params`. `ground`
    chooses rigid impacts or compliant ground (experiment C); `plant`
    replaces the simulated robot altogether. `torque_limit` (N m) saturates
    every joint; `sampled` makes the controller digital (`SampledData`).
    `delta_alpha` defaults to the gait's.
    A `monitor.StepMonitor` computes every step's figures from the ports that drive the
    plant and that it outputs. The step record, the state, the torques, the stance force
    and the supervisor's state are logged at the end of every integrator step (for time
    series); `trajectory=True` also logs the outputs y and the floating positions (for
    figures, animations and trajectory files). `meshcat` (a pydrake.geometry.Meshcat) draws
    the robot there while it simulates (`rabbit_drake.animation.add_live_view`).
    """
    builder = DiagramBuilder()
    if plant is None:
        plant = make_plant(plant_params or gait.params, ground)
    plant = builder.AddNamedSystem("plant", plant)
    controller = builder.AddNamedSystem(
        "hzd_controller",
        HzdController(
            gait,
            stabiliser=stabiliser,
            delta_alpha=delta_alpha,
            torque_limit=torque_limit,
            sampled=sampled,
        ),
    )
    builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
    builder.Connect(controller.get_u_output_port(), plant.get_u_input_port())
    if sampled is not None:
        builder.Connect(plant.get_step_record_output_port(), controller.GetInputPort("step_record"))
    if isinstance(plant, RabbitPlant) and plant.model.params == controller.model.params and sampled is None:
        # The controller's model is the plant's: share its one plant update per evaluation.
        builder.Connect(plant.get_dynamics_output_port(), controller.get_dynamics_input_port())
    loggers = {
        "step_record": LogVectorOutput(plant.get_step_record_output_port(), builder),
        "state": LogVectorOutput(plant.get_state_output_port(), builder),
        "u": LogVectorOutput(controller.get_u_output_port(), builder),
        "stance_force": LogVectorOutput(plant.get_stance_force_output_port(), builder),
    }
    if trajectory:
        loggers["outputs"] = LogVectorOutput(controller.get_outputs_output_port(), builder)
        loggers["floating_positions"] = LogVectorOutput(plant.get_floating_positions_output_port(), builder)
    supervisor = None
    if pi is not None:
        extra = {}
        if pi.gains.K3:
            zd = ZeroDynamics.of(gait, controller.model)
            extra = {"design_model": controller.model, "zeta_star": float(zd.zeta_star)}
        supervisor = builder.AddNamedSystem(
            "pi_supervisor", EventPiSupervisor(pi.gains, pi.setpoint, pi.from_step, **extra)
        )
        builder.Connect(plant.get_step_record_output_port(), supervisor.get_step_record_input_port())
        builder.Connect(supervisor.get_w_output_port(), controller.get_w_input_port())
        loggers["pi_state"] = LogVectorOutput(supervisor.get_pi_state_output_port(), builder)
    # The per-step figures, from the values the plant receives and outputs; extrema between
    # integrator steps are sampled by ending steps there, on rigid ground in continuous time.
    monitor = builder.AddNamedSystem(
        "step_monitor",
        StepMonitor(
            NU,
            2 * NQ,
            c,
            gait.theta_plus,
            gait.theta_minus,
            predict=isinstance(plant, RabbitPlant) and sampled is None,
            held=sampled is not None,
            touchdown=not isinstance(plant, RabbitPlant),
        ),
    )
    for source, sink in (
        (controller.get_u_output_port(), monitor.get_u_input_port()),
        (plant.get_stance_force_output_port(), monitor.get_stance_force_input_port()),
        (plant.get_swing_foot_output_port(), monitor.get_swing_foot_input_port()),
        (plant.get_state_output_port(), monitor.get_state_input_port()),
        (controller.get_saturated_time_output_port(), monitor.get_saturated_time_input_port()),
        (plant.get_step_record_output_port(), monitor.get_step_record_input_port()),
        (plant.get_guard_output_port(), monitor.get_guard_input_port()),
    ):
        builder.Connect(source, sink)
    if supervisor is not None:
        builder.Connect(supervisor.get_pi_state_output_port(), monitor.get_pi_state_input_port())
    force = None
    if hip_force is not None or push is not None:
        force = builder.AddNamedSystem("hip_force", HipForceSchedule(hip_force, push, gait))
        builder.Connect(plant.get_step_record_output_port(), force.get_step_record_input_port())
        builder.Connect(plant.get_state_output_port(), force.get_state_input_port())
        builder.Connect(force.get_force_output_port(), plant.get_hip_force_input_port())
    live_view = None
    if meshcat is not None:
        from .animation import add_live_view

        live_view = add_live_view(
            builder, plant.get_floating_positions_output_port(), plant.model.params, meshcat
        )
    for name, logger in loggers.items():
        logger.set_name(f"{name}_logger")
    diagram = builder.Build()
    diagram.set_name("rabbit_closed_loop")
    return ClosedLoop(diagram, plant, controller, supervisor, force, loggers, gait, monitor, live_view)


class UnrecordedEnding(Exception):
    """A system ended a walk without recording how (`walking.Endings`): a defect, not a result."""


@dataclass(frozen=True)
class WalkResult:
    status: str
    reason: str
    steps: tuple[StepResult, ...]
    duration: float
    logs: dict = field(repr=False)
    # The integrator's work: derivative_evaluations, steps_taken, integrator, accuracy.
    stats: dict = field(default_factory=dict, repr=False)
    ending: Ending | None = None  # how the run ended, as recorded where it happened
    # (q-, q'-) of the impact that ended each step (one row per step), from the step monitor.
    pre_impact: np.ndarray = field(default_factory=lambda: np.zeros((0, 2 * NQ)), repr=False)

    def rates(self) -> np.ndarray:
        return np.array([s.rate for s in self.steps])

    def steady_rate(self, last: int = 5) -> float:
        """Mean rate of the last `last` steps of a run that walked all its steps; 0 otherwise."""
        if self.status != WalkStatus.WALKING.value or len(self.steps) < last:
            return 0.0
        return float(np.mean(self.rates()[-last:]))

    def peak_torque(self) -> float:
        """The largest joint torque over the run, N m (NaN before a first step)."""
        return float(max((s.peak_torque for s in self.steps), default=float("nan")))

    def to_dict(self) -> dict:
        return {
            "status": self.status,
            "reason": self.reason,
            "ending": None if self.ending is None else self.ending.to_dict(),
            "duration": self.duration,
            "integration": dict(self.stats),
            "steps": [s.to_dict() for s in self.steps],
        }


def fixed_point_state(gait: Gait) -> tuple[np.ndarray, np.ndarray]:
    """The state just after an impact on the gait's periodic orbit (on Delta(S cap Z))."""
    zd = ZeroDynamics.of(gait).require_fixed_point(gait.name, "give an initial state")
    return zd.post_impact_state(zd.zeta_star)


def walk(
    loop: ClosedLoop,
    steps: int,
    *,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    accuracy: float | None = None,
    integrator: str | None = None,
    w: float | None = None,
    progress: Callable[[int], None] | None = None,
    max_step: float | None = None,
) -> WalkResult:
    """Simulate `steps` steps from the gait's fixed point (or `initial_state`, just after an impact).

    `accuracy` None is `default_accuracy(loop)`, `integrator` None the plant's measured choice,
    `max_step` None the simulator's default (`simulation.make_simulator`).
    `w` holds the controller's parameter fixed (a loop without supervisor); `progress(k)` is
    called after each step k. A robot that falls or stops is a result: its `Ending`, recorded by the
    system that ended the run (`walking.Endings`). A failure of Drake's integrator (a RuntimeError)
    ends the run with status ``numerical_failure`` and its message; any other exception, from a
    system's Python code say, propagates.

    :raises ValueError: `steps` is not an integer >= 1, or `w` is given to a loop with a supervisor.
    :raises UnrecordedEnding: a system ended the walk without recording how (a defect).
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    q0, v0 = initial_state if initial_state is not None else fixed_point_state(loop.gait)
    context = loop.diagram.CreateDefaultContext()
    plant_context = loop.plant.GetMyMutableContextFromRoot(context)
    loop.plant.set_state(plant_context, q0, v0)
    if w is not None:
        if loop.supervisor is not None:
            raise ValueError("w cannot be fixed when the PI supervisor sets it")
        loop.controller.get_w_input_port().FixValue(loop.controller.GetMyMutableContextFromRoot(context), [w])
    accuracy = accuracy if accuracy is not None else default_accuracy(loop)
    if integrator is None and loop.controller.sampled is not None:
        integrator = getattr(loop.plant, "sampled_integrator", None)
    integrator = integrator or getattr(loop.plant, "default_integrator", DEFAULT_INTEGRATOR)
    check_integration(accuracy, integrator)

    record_port = loop.plant.get_step_record_output_port()
    monitor_context = loop.monitor.GetMyMutableContextFromRoot(context)
    # Extrema are sampled to the integrator's accuracy: below it a figure's digits are its error.
    loop.monitor.set_tolerance(monitor_context, accuracy)
    last_step = loop.monitor.get_last_step_output_port()
    steps_done, pre_impact = [], []

    def stop(root_context):
        # The steps the monitor completes, each as it completes (it keeps the last one).
        values = last_step.Eval(monitor_context)
        if values[0] > len(steps_done):
            steps_done.append(loop.monitor.step_result(values))
            pre_impact.append(loop.monitor.pre_impact_state(values))
            if progress is not None:
                progress(len(steps_done))
        return f"{WalkStatus.WALKING.value}: {_count(steps, 'step')}" if len(steps_done) >= steps else None

    time_to_event = None
    if loop.plant.HasOutputPort("time_to_impact"):
        impact_port = loop.plant.get_time_to_impact_output_port()
        time_to_event = lambda root_context: impact_port.Eval(plant_context)[0]  # noqa: E731
    extremum_port = loop.monitor.get_time_to_extremum_output_port()
    time_to_sample = lambda root_context: extremum_port.Eval(monitor_context)[0]  # noqa: E731
    t_final = steps * loop.plant.max_step_time + 1.0
    simulator = None
    try:
        # Initialize evaluates the systems too: a failure there is a numerical failure as well.
        options = {} if max_step is None else {"max_step": max_step}
        simulator = make_simulator(loop.diagram, context, accuracy=accuracy, integrator=integrator, **options)
        ended = advance(
            simulator, t_final, stop=stop, time_to_event=time_to_event, time_to_sample=time_to_sample
        )
        ending = loop.plant.endings.read(plant_context)
        if ending is None and ended.terminated and not ended.stopped:
            raise UnrecordedEnding(
                f"system {ended.system!r} ended the run without an Endings record: {ended.reason}"
            )
        if ending is None:
            count = len(steps_done)
            status = WalkStatus.WALKING if ended.terminated else WalkStatus.TIMEOUT
            text = _count(count, "step") if ended.terminated else f"{_count(count, 'step')} of {steps} walked"
            ending = Ending(
                status,
                count + (0 if ended.terminated else 1),
                context.get_time(),
                "steps",
                count,
                steps,
                "walk",
                text,
            )
    except RuntimeError as err:  # Drake's integrator failed (a Python error in a system propagates)
        text = " ".join(str(err).split())
        step = int(record_port.Eval(plant_context)[StepRecord.STEP_COUNT]) + 1
        ending = Ending(
            WalkStatus.NUMERICAL_FAILURE,
            step,
            context.get_time(),
            system="integrator",
            text=f"{type(err).__name__}: {text} (in step {step})",
        )
    logs = {
        name: (logger.FindLog(context).sample_times().copy(), logger.FindLog(context).data().copy())
        for name, logger in loop.loggers.items()
    }
    stats = {"integrator": integrator, "accuracy": accuracy}
    if simulator is not None:
        stats["derivative_evaluations"] = simulator.get_integrator().get_num_derivative_evaluations()
        stats["steps_taken"] = simulator.get_integrator().get_num_steps_taken()
    return WalkResult(
        ending.status.value,
        ending.reason,
        tuple(steps_done),
        context.get_time(),
        logs,
        stats,
        ending,
        np.array(pre_impact).reshape(-1, 2 * NQ),
    )


def default_accuracy(loop: ClosedLoop) -> float:
    """The integrator accuracy `walk` uses for `loop` unless told: the plant's measured default, or
    its ``finite_time_accuracy`` (where it has one) under the finite-time stabiliser in continuous time."""
    if not isinstance(loop, ClosedLoop):
        raise ValueError(f"loop must be a ClosedLoop (build_closed_loop), got {type(loop).__name__}")
    controller = loop.controller
    finite_time = isinstance(controller.stabiliser, FiniteTime) and controller.sampled is None
    if finite_time and hasattr(loop.plant, "finite_time_accuracy"):
        return loop.plant.finite_time_accuracy
    return getattr(loop.plant, "default_accuracy", DEFAULT_ACCURACY)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def pre_impact_states(result: WalkResult) -> np.ndarray:
    """The pre-impact state (q-, q'-) of every impact of a run (one row per step)."""
    return result.pre_impact


__all__ = [
    "ClosedLoop",
    "HipForce",
    "HipForceSchedule",
    "HipPush",
    "PiSettings",
    "StepResult",
    "WalkResult",
    "build_closed_loop",
    "default_accuracy",
    "fixed_point_state",
    "pre_impact_states",
    "walk",
]
