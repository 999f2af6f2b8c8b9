"""The closed loop of paper eq. (20)/(21) as a Drake Diagram, and walking it for N steps."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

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
from .impact import rigid_impact
from .lifetimes import weak
from .model import NQ, c
from .params import RabbitParams
from .plant import RabbitPlant, SupportSolve
from .simulation import DEFAULT_ACCURACY, DEFAULT_INTEGRATOR, advance, check_integration, make_simulator
from .step_figures import StepSamples, step_figures
from .supervisor import EventPiSupervisor, PiGains, SetpointSchedule
from .virtual_constraints import Gait
from .walking import StepRecord, WalkStatus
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
    The step record, the state, its accelerations (rigid ground), the torques,
    the stance force and the supervisor's state are logged at the end of every
    integrator step (the per-step figures come from them); `trajectory=True`
    also logs the outputs y and the floating positions (for figures,
    animations and trajectory files). `meshcat` (a pydrake.geometry.Meshcat) draws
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
        "saturated_time": LogVectorOutput(controller.get_saturated_time_output_port(), builder),
    }
    if isinstance(plant, RabbitPlant):
        loggers["accelerations"] = LogVectorOutput(plant.GetOutputPort("accelerations"), builder)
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
    return ClosedLoop(diagram, plant, controller, supervisor, force, loggers, gait, live_view)


@dataclass(frozen=True)
class StepResult:
    """One step of a run: the per-step record of the CLI and of report.json."""

    step: int
    t_impact: float
    step_length: float
    step_time: float
    rate: float
    peak_torque: float
    min_normal_force: float
    max_friction_ratio: float
    impulse_normal: float
    impulse_tangential: float
    saturated_time: float = 0.0
    setpoint: float | None = None
    w: float = 0.0
    e: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class WalkResult:
    status: str
    reason: str
    steps: tuple[StepResult, ...]
    duration: float
    logs: dict = field(repr=False)
    # The integrator's work: derivative_evaluations, steps_taken, integrator, accuracy.
    stats: dict = field(default_factory=dict, repr=False)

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
) -> WalkResult:
    """Simulate `steps` steps from the gait's fixed point (or `initial_state`, just after an impact).

    `accuracy` None is `default_accuracy(loop)`, `integrator` None the plant's measured choice.
    `w` holds the controller's parameter fixed (a loop without supervisor); `progress(k)` is
    called after each step k. A robot that falls or stops is a result (its status and reason);
    an integrator failure or an exception inside the simulation ends the run with status
    ``numerical_failure`` and the error's message.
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
    seen = [0]

    def stop(root_context):
        # Read through the port, so any plant with a step record (rigid or compliant) works.
        count = int(record_port.Eval(plant_context)[StepRecord.STEP_COUNT])
        if progress is not None and count > seen[0]:
            seen[0] = count
            progress(count)
        return f"{WalkStatus.WALKING.value}: {_count(steps, 'step')}" if count >= steps else None

    time_to_event = None
    if loop.plant.HasOutputPort("time_to_impact"):
        impact_port = loop.plant.get_time_to_impact_output_port()
        time_to_event = lambda root_context: impact_port.Eval(plant_context)[0]  # noqa: E731
    t_final = steps * loop.plant.max_step_time + 1.0
    simulator = None
    try:
        # Initialize evaluates the systems too: a failure there is a numerical failure as well.
        simulator = make_simulator(loop.diagram, context, accuracy=accuracy, integrator=integrator)
        ended = advance(simulator, t_final, stop=stop, time_to_event=time_to_event)
        reason = (
            ended.reason
            if ended.terminated
            else f"{WalkStatus.TIMEOUT.value}: {ended.reason} before {_count(steps, 'step')}"
        )
    except Exception as err:  # noqa: BLE001 - any failure inside Drake or a system is a numerical failure
        text = " ".join(str(err).split())
        reason = (
            f"{WalkStatus.NUMERICAL_FAILURE.value}: {type(err).__name__}: {text} "
            f"(at t = {context.get_time():.4f} s)"
        )
    logs = {
        name: (logger.FindLog(context).sample_times().copy(), logger.FindLog(context).data().copy())
        for name, logger in loop.loggers.items()
    }
    stats = {"integrator": integrator, "accuracy": accuracy}
    if simulator is not None:
        stats["derivative_evaluations"] = simulator.get_integrator().get_num_derivative_evaluations()
        stats["steps_taken"] = simulator.get_integrator().get_num_steps_taken()
    push_start = float("nan")
    if loop.hip_force is not None:
        push_start = loop.hip_force.push_start(loop.hip_force.GetMyContextFromRoot(context))
    return WalkResult(
        WalkStatus.from_reason(reason).value,
        reason,
        tuple(_per_step(logs, loop, np.concatenate([q0, v0]), push_start)),
        context.get_time(),
        logs,
        stats,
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


def _evaluator(loop: ClosedLoop, curves, hip_force_at, models):
    """evaluate(x, t, u_held, force) -> (u, stance force, q'') during a step on `curves` (rigid plant).

    `hip_force_at(t)` gives the hip force in effect (None: there is none); `models` are the scratch
    (plant model, controller model) to evaluate on (`_scratch_models`)."""
    controller = loop.controller
    plant_model, controller_model = models
    same = plant_model is controller_model
    support = SupportSolve(plant_model)

    def evaluate(x, t, u_held=None, force=True):
        F = hip_force_at(t)
        if not force and u_held is not None:
            return u_held, None, None
        X = support.fill(x, F is not None).solve
        if u_held is None:
            u = controller.clip(controller.law(x, X if same else controller_model.support_solve(x), curves))
        else:
            u = u_held
        if not force:
            return u, None, None
        qdd = support.accelerations(u, F)
        return u, plant_model.ground_reaction(x, qdd, F), qdd

    return evaluate


def _scratch_models(loop: ClosedLoop):
    """(plant model, controller model) forks for the post-hoc evaluations of a run (one and the same
    when the controller's model is the plant's); None for a plant without the rigid model."""
    if not isinstance(loop.plant, RabbitPlant):
        return None
    plant_model = loop.plant.model.fork()
    same = plant_model.params == loop.controller.model.params
    return plant_model, plant_model if same else loop.controller.model.fork()


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _per_step(logs: dict, loop: ClosedLoop, x_start: np.ndarray, push_start: float) -> list[StepResult]:
    t_rec, rec = logs["step_record"]
    counts = rec[StepRecord.STEP_COUNT]
    t_x, x_log = logs["state"]
    _, u_log = logs["u"]
    _, f_log = logs["stance_force"]
    t_sat, sat = logs["saturated_time"]
    qdd_log = logs["accelerations"][1] if "accelerations" in logs else None
    held = loop.controller.sampled is not None
    pi = logs.get("pi_state")
    models = _scratch_models(loop)
    curves = {}  # w -> the controller's curves
    out = []
    last = 0.0
    seen = 0
    for j in range(len(t_rec)):
        if counts[j] <= seen:
            continue
        seen = int(counts[j])
        r = rec[:, j]
        t_imp = r[StepRecord.T_IMPACT]
        setpoint, w, e = None, 0.0, 0.0
        if pi is not None:
            # w and e in effect during the step; the set-point the schedule gives for it.
            t_pi, x_pi = pi
            k = min(np.searchsorted(t_pi, 0.5 * (last + t_imp)), len(t_pi) - 1)
            e, w = x_pi[:2, k]
            sup = loop.supervisor
            setpoint = sup.setpoint.at(seen) if seen >= sup.from_step else None
        schedule = loop.hip_force

        def hip_force_at(t, step=seen, schedule=schedule):
            return None if schedule is None else schedule.force_at(step, t, push_start)

        evaluate = None
        if models is not None:
            if float(w) not in curves:
                curves[float(w)] = loop.controller.curves_at(float(w))
            evaluate = _evaluator(loop, curves[float(w)], hip_force_at, models)
        inside = (t_x > last) & (t_x <= t_imp)
        samples = StepSamples(
            t_x[inside],
            x_log[:, inside],
            np.zeros((NQ, int(inside.sum()))),
            u_log[:, inside],
            f_log[:, inside],
        )
        if evaluate is not None:
            samples = StepSamples(samples.t, samples.x, qdd_log[:, inside], samples.u, samples.force)
            # The state the step starts from is not logged (the impact is applied after the log).
            # A logger records at the end of an integrator step, before that instant's sample: a
            # held torque is logged at the end of the integrator step it acted on, so the torque
            # held from the impact on (relabelled to the new stance leg) is the first one logged
            # inside the step.
            u_before = None
            if held:
                u_before = (
                    samples.u[:, 0]
                    if samples.u.shape[1]
                    else u_log[:, max(np.searchsorted(t_x, last, side="right") - 1, 0)]
                )
            u0, f0, qdd0 = evaluate(x_start, last, u_before)
            samples = StepSamples(
                np.concatenate([[last], samples.t]),
                np.column_stack([x_start, samples.x]),
                np.column_stack([qdd0, samples.qdd]),
                np.column_stack([u0, samples.u]),
                np.column_stack([f0, samples.force]),
            )
        figures = step_figures(samples, evaluate, held=held)
        saturated = np.interp(t_imp, t_sat, sat[0]) - np.interp(last, t_sat, sat[0])
        out.append(
            StepResult(
                step=seen,
                t_impact=float(t_imp),
                step_length=float(r[StepRecord.STEP_LENGTH]),
                step_time=float(r[StepRecord.STEP_TIME]),
                rate=float(r[StepRecord.STEP_LENGTH] / r[StepRecord.STEP_TIME]),
                peak_torque=figures.peak_torque,
                min_normal_force=figures.min_normal_force,
                max_friction_ratio=figures.max_friction_ratio,
                impulse_normal=float(r[StepRecord.IMPULSE_N]),
                impulse_tangential=float(r[StepRecord.IMPULSE_T]),
                saturated_time=float(saturated),
                setpoint=setpoint,
                w=float(w),
                e=float(e),
            )
        )
        last = t_imp
        if isinstance(loop.plant, RabbitPlant):
            pre = r[StepRecord.PRE_IMPACT_STATE]
            impact = rigid_impact(loop.plant.model, pre[:NQ], pre[NQ:], loop.plant.friction_coefficient)
            x_start = np.concatenate([impact.q_plus, impact.v_plus])
    return out


def pre_impact_states(result: WalkResult) -> np.ndarray:
    """The pre-impact state (q-, q'-) of every impact of a run (one row per step)."""
    t_rec, rec = result.logs["step_record"]
    counts = rec[StepRecord.STEP_COUNT]
    rows = [np.flatnonzero(counts == s.step)[0] for s in result.steps]
    return rec[StepRecord.PRE_IMPACT_STATE, :][:, rows].T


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
