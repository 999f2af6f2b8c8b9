"""The closed loop of paper eq. (20)/(21) as a Drake Diagram, and walking it for N steps."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.systems.analysis import SimulatorStatus
from pydrake.systems.framework import BasicVector, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from .controller import PD, FiniteTime, HzdController
from .params import RabbitParams
from .plant import RabbitPlant, StepRecord, WalkStatus
from .simulation import make_simulator
from .supervisor import EventPiSupervisor, PiGains, SetpointSchedule
from .virtual_constraints import Gait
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


class HipForceSchedule(LeafSystem):
    """Outputs a constant hip force from a given step on, zero before.

    Input ports: ``step_record`` (19). Output ports: ``force`` (2), N.
    """

    def __init__(self, hip_force: HipForce):
        super().__init__()
        self.hip_force = hip_force
        self._record = self.DeclareVectorInputPort("step_record", StepRecord.SIZE)
        self.DeclareVectorOutputPort("force", 2, self._calc)

    def get_step_record_input_port(self):
        return self._record

    def get_force_output_port(self):
        return self.GetOutputPort("force")

    def _calc(self, context, output: BasicVector):
        step = int(self._record.Eval(context)[StepRecord.STEP_COUNT]) + 1
        output.SetFromVector(
            np.array(self.hip_force.force) if step >= self.hip_force.from_step else np.zeros(2)
        )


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
    stabiliser: FiniteTime | PD | None = None,
    delta_alpha=None,
    torque_limit: float | None = None,
    plant: RabbitPlant | None = None,
) -> ClosedLoop:
    """Plant, HZD controller (on the gait's design model), optional supervisor and hip force, loggers.

    `plant_params` makes the simulated robot differ from the design model
    (experiment B); the controller always keeps `gait.params`. `ground`
    chooses rigid impacts or compliant ground (experiment C); `plant`
    replaces the simulated robot altogether. `delta_alpha` defaults to the gait's.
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
            delta_alpha=gait.delta_alpha if delta_alpha is None else delta_alpha,
            torque_limit=torque_limit,
        ),
    )
    builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
    builder.Connect(controller.get_u_output_port(), plant.get_u_input_port())
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(), builder),
        "u": LogVectorOutput(controller.get_u_output_port(), builder),
        "stance_force": LogVectorOutput(plant.get_stance_force_output_port(), builder),
        "step_record": LogVectorOutput(plant.get_step_record_output_port(), builder),
        "floating_positions": LogVectorOutput(plant.get_floating_positions_output_port(), builder),
    }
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
    if hip_force is not None:
        force = builder.AddNamedSystem("hip_force", HipForceSchedule(hip_force))
        builder.Connect(plant.get_step_record_output_port(), force.get_step_record_input_port())
        builder.Connect(force.get_force_output_port(), plant.get_hip_force_input_port())
    for name, logger in loggers.items():
        logger.set_name(f"{name}_logger")
    diagram = builder.Build()
    diagram.set_name("rabbit_closed_loop")
    return ClosedLoop(diagram, plant, controller, supervisor, force, loggers, gait)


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

    def rates(self) -> np.ndarray:
        return np.array([s.rate for s in self.steps])

    def to_dict(self) -> dict:
        return {
            "status": self.status,
            "reason": self.reason,
            "duration": self.duration,
            "steps": [s.to_dict() for s in self.steps],
        }


def fixed_point_state(gait: Gait) -> tuple[np.ndarray, np.ndarray]:
    """The state just after an impact on the gait's periodic orbit (on Delta(S cap Z))."""
    zd = ZeroDynamics.of(gait)
    if not zd.has_fixed_point:
        raise ValueError(
            f"gait {gait.name!r} has no periodic orbit (delta_zero^2 = {float(zd.delta_zero_sq):.4f}, "
            f"zeta* = {float(zd.zeta_star):.4g}); give an initial state"
        )
    return zd.post_impact_state(zd.zeta_star)


def walk(
    loop: ClosedLoop,
    steps: int,
    *,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    accuracy: float | None = None,
    integrator: str | None = None,
    w: float | None = None,
) -> WalkResult:
    """Simulate `steps` steps from the gait's fixed point (or `initial_state`, just after an impact).

    `w` holds the controller's parameter fixed (a loop without supervisor).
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
    kwargs = {k: v for k, v in (("accuracy", accuracy), ("integrator", integrator)) if v is not None}
    simulator = make_simulator(loop.diagram, context, **kwargs)

    record_port = loop.plant.get_step_record_output_port()

    def monitor(root_context):
        # Read through the port, so any plant with a step record (rigid or compliant) works.
        count = record_port.Eval(loop.plant.GetMyContextFromRoot(root_context))[StepRecord.STEP_COUNT]
        if count >= steps:
            return EventStatus.ReachedTermination(loop.diagram, f"{WalkStatus.WALKING.value}: {steps} steps")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    t_final = steps * loop.plant.max_step_time + 1.0
    try:
        status = simulator.AdvanceTo(t_final)
        if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            reason = status.message()
        else:
            reason = f"{WalkStatus.TIMEOUT.value}: reached t = {t_final} s before {steps} steps"
    except (RuntimeError, np.linalg.LinAlgError) as err:
        reason = f"{WalkStatus.FELL.value}: the simulation could not continue ({err})"
    logs = {
        name: (logger.FindLog(context).sample_times().copy(), logger.FindLog(context).data().copy())
        for name, logger in loop.loggers.items()
    }
    return WalkResult(
        WalkStatus.from_reason(reason).value, reason, tuple(_per_step(logs, loop)), context.get_time(), logs
    )


def _per_step(logs: dict, loop: ClosedLoop) -> list[StepResult]:
    t_rec, rec = logs["step_record"]
    counts = rec[StepRecord.STEP_COUNT]
    t_u, u = logs["u"]
    t_f, forces = logs["stance_force"]
    pi = logs.get("pi_state")
    out = []
    last = 0.0
    seen = 0
    for j in range(len(t_rec)):
        if counts[j] <= seen:
            continue
        seen = int(counts[j])
        r = rec[:, j]
        t_imp = r[StepRecord.T_IMPACT]
        in_step = (t_u > last) & (t_u <= t_imp + 1e-12)
        in_step_f = (t_f > last) & (t_f <= t_imp + 1e-12)
        F_T, F_N = forces[:, in_step_f]
        setpoint, w, e = None, 0.0, 0.0
        if pi is not None:
            # w and e in effect during the step; the set-point the schedule gives for it.
            t_pi, x_pi = pi
            k = min(np.searchsorted(t_pi, 0.5 * (last + t_imp)), len(t_pi) - 1)
            e, w = x_pi[:2, k]
            sup = loop.supervisor
            setpoint = sup.setpoint.at(seen) if seen >= sup.from_step else None
        out.append(
            StepResult(
                step=seen,
                t_impact=float(t_imp),
                step_length=float(r[StepRecord.STEP_LENGTH]),
                step_time=float(r[StepRecord.STEP_TIME]),
                rate=float(r[StepRecord.STEP_LENGTH] / r[StepRecord.STEP_TIME]),
                peak_torque=float(np.abs(u[:, in_step]).max()) if in_step.any() else float("nan"),
                min_normal_force=float(F_N.min()) if F_N.size else float("nan"),
                max_friction_ratio=float(np.max(np.abs(F_T) / np.maximum(F_N, 1e-9)))
                if F_N.size
                else float("nan"),
                impulse_normal=float(r[StepRecord.IMPULSE_N]),
                impulse_tangential=float(r[StepRecord.IMPULSE_T]),
                setpoint=setpoint,
                w=float(w),
                e=float(e),
            )
        )
        last = t_imp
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
    "PiSettings",
    "StepResult",
    "WalkResult",
    "build_closed_loop",
    "fixed_point_state",
    "pre_impact_states",
    "walk",
]
