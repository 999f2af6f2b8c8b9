"""RABBIT on compliant ground with dynamic friction: no rigid impacts (issue 6; reference notes, section 8).

The robot is the floating 7-DOF MultibodyPlant of `build_rabbit_plant(params, floating=True)`,
its root at the foot of the leg named "stance" in the plant (called leg 0 here; the other is
leg 1). Each foot touches the ground through the Hunt-Crossley / LuGre law of `contact`.

`CompliantRabbit` is a drop-in replacement for `RabbitPlant` in
`build_closed_loop(gait, plant=CompliantRabbit(params))` and `walk(...)`: a stance-leg estimator
detects touchdown of the swing foot with a witness, switches the stance leg, relabels the measured
state into the coordinates of the reference notes relative to the current stance foot, and keeps a
step record in the layout of `StepRecord`.

All simulation state and scratch live in the Drake Context (state, and cache entries whose
values own per-Context scratch plant contexts), so one diagram simulates any number of
Contexts, interleaved or in threads, each as if alone.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    EventStatus,
    InputPortIndex,
    LeafSystem,
    UnrestrictedUpdateEvent,
    ValueProducer,
    WitnessFunctionDirection,
)
from pydrake.systems.primitives import MatrixGain, PortSwitch

from .contact import ContactSample, GroundContact, GroundContactParams
from .lifetimes import weak
from .model import NQ, B, R, RabbitModel, build_rabbit_plant, coordinate_map
from .params import RabbitParams
from .walking import (
    EndingKind,
    Endings,
    LimitsAsAttributes,
    StepRecord,
    WalkerPorts,
    WalkLimits,
    WalkStatus,
    declare_scratch,
    positive,
    time_to_zero,
    vector,
)

__all__ = [
    "CompliantDynamics",
    "CompliantRabbit",
    "GroundContact",
    "GroundContactParams",
    "JointTorques",
    "LegSwitch",
    "StanceEstimator",
]


class _Scratch:
    """A context of the floating MultibodyPlant for one Drake Context (cache value), its applied
    generalized force input fixed (and settable), with the plant state it holds. Copying a Context
    (Clone) gives the copy fresh scratch: it holds no state, only room to compute in."""

    __slots__ = ("plant", "context", "force", "force_vector", "key")

    def __init__(self, plant: MultibodyPlant):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.force = plant.get_applied_generalized_force_input_port().FixValue(
            self.context, np.zeros(plant.num_velocities())
        )
        # The fixed value's vector, fetched once: `set_force` still calls GetMutableData, which is
        # what tells the plant that its input changed.
        self.force_vector = self.force.GetMutableData().get_mutable_value()
        # The bytes of the continuous state (plant state, then bristles) whose plant state the
        # context holds, or None: the contact's key, so holding it is a comparison of bytes.
        self.key = None

    def __deepcopy__(self, memo):
        return _Scratch(self.plant)

    def hold(self, key: bytes, state: np.ndarray) -> None:
        """Puts the plant state of the finite continuous state `state` (`key` its bytes) in the
        context, unless it already holds it: the contact's kinematics and the forward dynamics of
        one state share one plant update (and the plant's position kinematics)."""
        if key != self.key:
            plant = self.plant
            plant.SetPositionsAndVelocities(self.context, state[: plant.num_multibody_states()])
            self.key = key

    def set_force(self, tau: np.ndarray) -> None:
        """Sets the plant's applied generalized force to tau."""
        self.force.GetMutableData()  # marks the input changed (its vector is force_vector)
        self.force_vector.SetFromVector(tau)


class _Accelerations:
    """The time derivatives (q', v', s') at one state and input, with the state and input they were
    computed at; v' is ``derivatives[nq : nq + nv]``."""

    __slots__ = ("derivatives", "key")

    def __init__(self, nq: int, nv: int):
        self.derivatives = np.zeros(nq + nv + 2)
        self.key = None


class _Contact(ContactSample):
    """The contact at one state (cache value of `CompliantDynamics`) with the Context's scratch: the
    plant context the contact and the forward dynamics compute in (copied as fresh scratch when a
    Context is cloned) and the time derivatives last computed in it (`_Accelerations`, keyed by
    the state and input they belong to)."""

    __slots__ = ("scratch", "accelerations")

    def __init__(self, plant: MultibodyPlant):
        super().__init__(plant.num_velocities())
        self.scratch = _Scratch(plant)
        self.accelerations = _Accelerations(plant.num_positions(), plant.num_velocities())


class _Witnesses:
    """The estimator's witness values at one plant state, time, stance leg and stance-switch time
    (cache value of `StanceEstimator`): the touchdown guard, the load-transfer margin and the
    `WalkLimits` margins, with the key they were computed at. Drake evaluates the witnesses at
    the start and at the end of each integrator step, the start at the state the last step ended
    at; the feet and the normal forces are functions of the plant state."""

    __slots__ = ("guard", "load", "margins", "falls", "key")

    def __init__(self):
        self.guard = self.load = math.inf
        self.margins = (math.inf, math.inf, math.inf)
        self.falls = None  # (values, limits) of the margins (`WalkLimits.fall_values`)
        self.key = None


class CompliantDynamics(LeafSystem):
    """The floating 7-DOF MultibodyPlant of RABBIT on compliant ground, as one continuous system.

    .. pydrake_system::

        name: CompliantDynamics
        input_ports:
        - applied_generalized_force
        - hip_force
        output_ports:
        - state
        - contact_forces
        - feet
        - generalized_acceleration

    Input ports:
      - ``applied_generalized_force`` (7): the joint torques as generalized forces on the plant's
        velocities (`JointTorques`).
      - ``hip_force`` (2): external force (F_x, F_z) on the hips (the torso frame's origin), N;
        zero when unconnected. It enters as J_hip' F with the plant's own hip Jacobian.

    State (continuous): the plant's 7 positions and 7 velocities (q' = v: its joints are
    prismatic and revolute), and the bristle friction s = sigma0 z_b of leg 0's and leg 1's
    foot (`contact`; leg 0 is the plant's "stance" chain, leg 1 its "swing" chain).

    Output ports:
      - ``state`` (14): the plant's positions and velocities.
      - ``contact_forces`` (4): (F_T0, F_N0, F_T1, F_N1), the tangential (world x) and normal
        (world z) ground force on the foot of leg 0 and of leg 1, N.
      - ``feet`` (8): world (x, z, x', z') of the foot of leg 0, then of leg 1.
      - ``generalized_acceleration`` (7): v'.

    The accelerations are MultibodyPlant's own forward dynamics (articulated-body algorithm)
    under the input plus the ground's generalized forces (`GroundContact`), evaluated on a
    scratch plant context that each Drake Context owns (in the contact's cache value; the
    contact's kinematics and the forward dynamics of a state share it). The MultibodyPlant is
    not itself a subsystem: measured on drake 1.51.1, after a step that runge_kutta5 or
    bogacki_shampine3 rejects, Drake restores the continuous state without notifying
    state-only cache entries, so a plant's kinematics and accelerations still belong to the
    rejected trial state and the retried step starts from the wrong derivative. Here the
    contact is a cache entry that lists the time among its prerequisites (Drake does reset the
    time; so do Drake's own cache of the time derivatives and the ``generalized_acceleration``
    port), and the contact and the derivatives each keep the state (and input) they were
    computed at: Drake marks every state-dependent value out of date at the start of each
    integrator step, and a value whose state is unchanged (the state at which the last step
    ended and the witnesses and loggers evaluated it) is then not computed again.
    """

    def __init__(self, plant: MultibodyPlant, contact: GroundContactParams | None = None):
        super().__init__()
        self.plant = plant
        self.contact = GroundContact(plant, contact)
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._nq, self._nx = nq, nq + nv
        self.DeclareContinuousState(nq, nv, 2)
        self._force = self.DeclareVectorInputPort("applied_generalized_force", nv)
        self._hip_force = self.DeclareVectorInputPort("hip_force", 2)
        self._torso = plant.GetBodyByName("torso").body_frame()  # its origin is the hip
        self._hip_point, self._world = np.zeros((3, 1)), plant.world_frame()
        self._plant_acceleration = plant.get_generalized_acceleration_output_port()
        state = {self.time_ticket(), self.xc_ticket()}
        self._sample = self.DeclareCacheEntry(
            "contact",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Contact(plant)), calc=weak(self._calc_contact)
            ),
            prerequisites_of_calc=state,
        )
        self.DeclareVectorOutputPort(
            "state",
            self._nx,
            weak(lambda c, o: o.SetFromVector(c.get_continuous_state_vector().CopyToVector()[: self._nx])),
            prerequisites_of_calc=state,
        )
        contact = {self._sample.ticket()}
        self.DeclareVectorOutputPort(
            "contact_forces",
            4,
            weak(lambda c, o: o.SetFromVector(self._sample.Eval(c).values[8:])),
            prerequisites_of_calc=contact,
        )
        self.DeclareVectorOutputPort(
            "feet",
            8,
            weak(lambda c, o: o.SetFromVector(self._sample.Eval(c).values[:8])),
            prerequisites_of_calc=contact,
        )
        self.DeclareVectorOutputPort(
            "generalized_acceleration",
            nv,
            weak(lambda c, o: o.SetFromVector(self._derivatives(c)[self._nq : self._nx])),
            prerequisites_of_calc=state | {self._force.ticket()},
        )

    @property
    def params(self) -> GroundContactParams:
        return self.contact.params

    def get_applied_generalized_force_input_port(self):
        return self._force

    def get_hip_force_input_port(self):
        return self._hip_force

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def get_contact_forces_output_port(self):
        return self.GetOutputPort("contact_forces")

    def get_feet_output_port(self):
        return self.GetOutputPort("feet")

    def get_generalized_acceleration_output_port(self):
        return self.GetOutputPort("generalized_acceleration")

    def sample(self, context) -> ContactSample:
        """Feet, ground forces, bristle rates and the ground's generalized force in this context (cached)."""
        return self._sample.Eval(context)

    def bristles(self, context) -> np.ndarray:
        """The bristle frictions s = sigma0 z_b of leg 0's and leg 1's foot."""
        return context.get_continuous_state_vector().CopyToVector()[self._nx :]

    def _calc_contact(self, context, value: AbstractValue) -> None:
        sample = value.get_mutable_value()
        xc = context.get_continuous_state_vector().CopyToVector()
        key = xc.tobytes()
        if key == sample.key:
            return  # out of date by Drake's bookkeeping only: the state is the one it was computed at
        scratch = sample.scratch
        # The contact puts a finite state's plant state in the scratch context (the forward
        # dynamics then reuse it).
        held = self.contact.evaluate(scratch.context, xc, xc.tolist(), sample)
        scratch.key = key if held else None
        sample.key = key

    def _derivatives(self, context) -> np.ndarray:
        """(q', v', s') in this context: those last computed in it when its state and input are the
        ones they were computed at (not a cache entry of their own: DoCalcTimeDerivatives reads
        them straight from the contact's value, one Eval and one Python callback fewer per
        evaluation; the ``generalized_acceleration`` port, Drake-cached on the state and the
        input, reads them here as well)."""
        sample = self._sample.Eval(context)
        acceleration = sample.accelerations
        applied = self._force.Eval(context)
        values = applied.tolist()
        hip = None
        if self._hip_force.HasValue(context):
            hip = self._hip_force.Eval(context)
            force = hip.tolist()
            if any(force):
                values += force
            else:  # a zero force is no force (no Jacobian)
                hip = None
        key = sample.key + applied.tobytes() + (b"" if hip is None else hip.tobytes())
        if key == acceleration.key:
            return acceleration.derivatives
        nq, nx = self._nq, self._nx
        xc, derivatives = sample.state, acceleration.derivatives
        derivatives[:nq] = xc[nq:nx]
        derivatives[nx:] = sample.bristle_rates
        tau = None
        if math.isfinite(sum(values, sample.state_sum)):
            tau = applied + sample.generalized_force
            if not math.isfinite(sum(tau.tolist())):
                tau = None  # an overflowing ground force
        if tau is None:
            # MultibodyPlant throws on NaN; NaN accelerations make an error-controlled integrator
            # reject the trial step and retry a shorter one.
            derivatives[nq:nx] = np.nan
        else:
            scratch = sample.scratch
            scratch.hold(sample.key, xc)
            if hip is not None:
                world = self._world
                J_hip = self.plant.CalcJacobianTranslationalVelocity(
                    scratch.context, JacobianWrtVariable.kV, self._torso, self._hip_point, world, world
                )
                tau = tau + J_hip[0:3:2].T.dot(hip)
            scratch.set_force(tau)
            derivatives[nq:nx] = self._plant_acceleration.Eval(scratch.context)
        acceleration.key = key
        return derivatives

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(self._derivatives(context))


class LegSwitch(Diagram):
    """y = M[leg] x for the current stance leg: two MatrixGains and Drake's PortSwitch, selected by
    the stance estimator's ``stance_selector`` output (`LegSwitch.selector`).

    Input ports:
      - the input (size of M[0]'s columns), named by `input_name`;
      - ``stance_selector`` (abstract InputPortIndex): which leg's gain passes.

    Output port: the output (size of M[0]'s rows), named by `output_name`.

    Everything here is Drake's C++: the closed loop evaluates it at every derivative evaluation,
    and the selector, a function of the estimator's discrete state, is not recomputed in between.
    """

    LEGS = ("leg0", "leg1")

    def __init__(self, maps: tuple[np.ndarray, np.ndarray], input_name: str, output_name: str):
        super().__init__()
        shapes = [np.shape(M) for M in maps]
        if len(shapes) != 2 or len(shapes[0]) != 2 or shapes[0] != shapes[1]:
            raise ValueError(f"maps must be two matrices of one shape (one per leg), got shapes {shapes}")
        builder = DiagramBuilder()
        switch = builder.AddNamedSystem("switch", PortSwitch(maps[0].shape[0]))
        for leg, (name, M) in enumerate(zip(self.LEGS, maps)):
            port = switch.DeclareInputPort(name)
            if port.get_index() != self.selector(leg):
                raise AssertionError(f"PortSwitch numbered {name} {port.get_index()}")
            gain = builder.AddNamedSystem(f"gain_{name}", MatrixGain(np.asarray(M, dtype=float)))
            builder.Connect(gain.get_output_port(), port)
            if leg == 0:
                builder.ExportInput(gain.get_input_port(), input_name)
            else:
                builder.ConnectInput(input_name, gain.get_input_port())
        builder.ExportInput(switch.get_port_selector_input_port(), "stance_selector")
        builder.ExportOutput(switch.get_output_port(), output_name)
        builder.BuildInto(self)

    @staticmethod
    def selector(leg: int) -> InputPortIndex:
        """The ``stance_selector`` value that passes leg `leg`'s gain (the switch's port 0 is the
        selector itself)."""
        return InputPortIndex(1 + leg)


class JointTorques(LegSwitch):
    """Maps the controller's torques (in the current stance leg's coordinates) to the floating plant's
    generalized forces.

    Input ports:
      - ``u`` (4): torques on (q31, q32, q41, q42) of the reference notes, relative to the current
        stance leg, N m.
      - ``stance_selector`` (abstract): the current stance leg (`StanceEstimator`).

    Output ports:
      - ``generalized_force`` (7): for the plant's ``applied_generalized_force`` input.

    With plant velocities v = T_floating q_e' and q = P q_e[:5] (P = I for leg 0, R for leg 1),
    power balance u . q'[:4] = tau . v gives tau = T_floating^-T [I5; 0] P' B u. (The hip force
    is applied by `CompliantDynamics`, on the plant's own hip Jacobian.)
    """

    def __init__(self, plant: MultibodyPlant):
        T_inv_T = np.linalg.inv(coordinate_map(plant)).T
        E = np.vstack([np.eye(NQ), np.zeros((2, NQ))])
        self.maps = (T_inv_T @ E @ B, T_inv_T @ E @ R.T @ B)
        super().__init__(self.maps, "u", "generalized_force")


class StanceEstimator(LimitsAsAttributes, LeafSystem):
    """Tracks the stance leg of the floating robot and expresses its state as the reference notes' (q, q').

    .. pydrake_system::

        name: StanceEstimator
        input_ports:
        - plant_state
        - contact_forces
        - feet
        - plant_acceleration
        output_ports:
        - stance_selector
        - step_record
        - stance_force
        - guard
        - swing_foot
        - floating_positions
        - time_to_impact

    Input ports:
      - ``plant_state`` (14): the floating plant's state.
      - ``contact_forces`` (4): (F_T, F_N) on the foot of leg 0, then leg 1 (`CompliantDynamics`).
      - ``feet`` (8): world (x, z, x', z') of the foot of leg 0, then leg 1 (`CompliantDynamics`).
      - ``plant_acceleration`` (7): the floating plant's v' (for `time_to_impact` only).

    State (discrete, changed only by events):
      - group 0, the step record (`StepRecord`): stance-foot world position, step count,
        last step's touchdown time, its length (horizontal distance between the feet at
        touchdown) and duration, "impulse" (always zero: there are no impulses on compliant
        ground), the guard value at touchdown, and (q-, q'-) at touchdown in the old stance
        leg's coordinates;
      - group 1 (`Aux`): the current stance leg (0 or 1), the time since which the robot has
        been at rest (NaN while it is not), the time of the last stance switch, the world x of
        the foot the last step landed on, and the number of stance switches that were not steps.

    Output ports:
      - ``stance_selector`` (abstract InputPortIndex): the current stance leg, for the
        `LegSwitch` systems that give the state in its coordinates (`coordinates`: R applied to
        the plant's angles when leg 1 is in stance) and map the joint torques (`JointTorques`).
      - ``step_record`` (19): discrete state group 0.
      - ``stance_force`` (2): (F_T, F_N) on the current stance foot, N.
      - ``guard`` (1): the touchdown witness, max(z_swing, min_step_length - (x_swing -
        x_stance)): the swing foot's world height once it is `min_step_length` ahead.
      - ``floating_positions`` (7): the floating plant's positions (for animation).
      - ``time_to_impact`` (1): predicted time until the guard reaches zero, the first
        positive root of z + z' t + z'' t^2 / 2 of the swing foot's height; infinity while
        the touchdown is not armed (the swing foot less than `min_step_length` ahead) or
        the foot is not coming down.

    Stance switches, each an unrestricted update that swaps the stance leg (so the
    ``stance_selector`` changes, and with it the state `CompliantRabbit` outputs is relabelled):
      - ``touchdown`` (with `switch="touchdown"`, the default): the guard crosses zero from
        above, i.e. the swing foot enters the ground at least `min_step_length` ahead of the
        stance foot.
      - ``load_transfer``: the swing foot's normal force exceeds the stance foot's by
        `load_hysteresis` m g (0.5: it carries three quarters of the weight; the wide
        hysteresis keeps a robot standing on both feet from switching back and forth).
        With `switch="touchdown"` this fires only when the robot rocks back (or forward)
        onto the other foot without a touchdown: it keeps the controller's stance foot the
        loaded one, which its pinned model assumes. With `switch="load"` it is the only
        switch (the controller changes legs once the load has moved).
    A switch is a step, and writes the step record, when the new stance foot is at least
    `min_step_length` ahead of the foot the last step landed on; a robot rocking between
    its feet, re-landing the same foot, makes no steps (only the stance-foot position in
    the record follows the stance leg).

    Endings, with reasons starting with a `WalkStatus` value:
      - fell: a witness on the hip below the height floor or the torso tilted beyond
        `max_torso_tilt` (the `WalkLimits` margins shared with `RabbitPlant`);
      - timeout: the same witness, no stance switch within `max_step_time`;
      - stopped, walking backwards: a second switch backwards (onto a foot behind the stance
        foot, which is itself behind the last step's foot): the step could not be completed;
      - stopped, at rest standing: checked every `rest_check_period` seconds, the hip's
        forward speed below `rest_speed` for `rest_time` with the torso within `rest_tilt`
        of upright;
      - foot_slipped (when `slip_ratio` is given): a witness on the stance foot's friction
        ratio |F_T| / F_N exceeding `slip_ratio`. On LuGre ground the ratio exceeds mu_s
        only while the foot slides fast (the viscous sigma2 v; a landing foot does for a few
        milliseconds), so `slip_ratio` = mu_s + a small tolerance ends a run whose stance foot
        slides beyond the static friction limit.
    The first four are off with `fall_detection=False`.
    """

    class Aux:
        """Layout of discrete state group 1."""

        STANCE_LEG, REST_SINCE, T_SWITCH, STEP_FOOT_X, OTHER_SWITCHES = range(5)
        SIZE = 5

    SWITCH_MODES = ("touchdown", "load")

    # The ways the estimator ends a run (`walking.Endings`).
    SLIPPED, FALL = 0, 1  # the three of WalkLimits.FALLS from FALL on
    BACKWARDS, AT_REST = 4, 5
    ENDINGS = (
        EndingKind(
            WalkStatus.FOOT_SLIPPED,
            "friction ratio",
            "stance foot slides in step {step}: |F_T| / F_N = {value:.4f} > {limit:g} "
            "(F_N = {d0:.4g} N, F_T = {d1:.4g} N)",
        ),
        *WalkLimits.FALLS,
        EndingKind(
            WalkStatus.STOPPED,
            "stance foot position",
            "walking backwards: the step could not be completed (step {step})",
        ),
        EndingKind(
            WalkStatus.STOPPED,
            "hip forward speed",
            "at rest standing (hip forward speed below {limit:g} m/s for {d0:g} s, torso upright)",
        ),
    )

    def __init__(
        self,
        model: RabbitModel,
        plant: MultibodyPlant,
        *,
        switch: str = "touchdown",
        load_hysteresis: float = 0.5,
        limits: WalkLimits | None = None,
        rest_speed: float = 0.01,
        rest_time: float = 0.5,
        rest_tilt: float = 0.5,
        rest_check_period: float = 0.02,
        slip_ratio: float | None = None,
        fall_detection: bool = True,
        **limit_options,
    ):
        super().__init__()
        self.model = model
        p = model.params
        if switch not in self.SWITCH_MODES:
            raise ValueError(f"switch must be one of {self.SWITCH_MODES}, got {switch!r}")
        self.switch = switch
        self.load_hysteresis = positive("load_hysteresis", load_hysteresis)
        if limits is not None and limit_options:
            raise ValueError("give either limits=WalkLimits(...) or its fields as keywords, not both")
        self.limits = limits if limits is not None else WalkLimits(**limit_options)
        if not isinstance(self.limits, WalkLimits):
            raise ValueError(f"limits must be a WalkLimits, got {type(self.limits).__name__}")
        self.rest_speed = positive("rest_speed", rest_speed)
        self.rest_time = positive("rest_time", rest_time)
        self.rest_tilt = positive("rest_tilt", rest_tilt)
        self.rest_check_period = positive("rest_check_period", rest_check_period)
        self.slip_ratio = None if slip_ratio is None else positive("slip_ratio", slip_ratio)
        self._fall_detection = bool(fall_detection)
        self.weight = p.total_mass * p.gravity
        self.nq = plant.num_positions()
        self.T_inv = np.linalg.inv(coordinate_map(plant))
        self._P = (np.eye(NQ), R)
        # (q, q') in leg `leg`'s coordinates from the plant state: one matrix per stance leg.
        S = np.kron(np.eye(2), self.T_inv[:NQ])
        self._S = tuple(np.kron(np.eye(2), P) @ S for P in self._P)
        self._torso = self.T_inv[NQ - 1]  # q1, the torso's absolute angle, from the plant positions
        self._foot_z_v = plant.GetJointByName("foot_z").velocity_start()

        n = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", n)
        self._forces = self.DeclareVectorInputPort("contact_forces", 4)
        self._feet = self.DeclareVectorInputPort("feet", 8)
        self._acceleration = self.DeclareVectorInputPort("plant_acceleration", plant.num_velocities())
        self._record = self.DeclareDiscreteState(StepRecord.SIZE)
        self._aux = self.DeclareDiscreteState(self.initial_aux())
        self.endings = Endings(self, self.ENDINGS)
        self._scratch = declare_scratch(self, "scratch model", model.fork)
        xd = self.xd_ticket()
        self._witness_values = self.DeclareCacheEntry(
            "witness values",
            ValueProducer(allocate=lambda: AbstractValue.Make(_Witnesses()), calc=weak(self._calc_witnesses)),
            prerequisites_of_calc={
                self.time_ticket(),
                self._state.ticket(),
                self._feet.ticket(),
                self._forces.ticket(),
                xd,
            },
        )
        self.DeclareAbstractOutputPort(
            "stance_selector",
            lambda: AbstractValue.Make(LegSwitch.selector(0)),
            weak(lambda context, value: value.set_value(LegSwitch.selector(self.stance_leg(context)))),
            prerequisites_of_calc={xd},
        )
        self.DeclareStateOutputPort("step_record", self._record)
        self.DeclareVectorOutputPort(
            "stance_force",
            2,
            weak(self._calc_stance_force),
            prerequisites_of_calc={self._forces.ticket(), xd},
        )
        self.DeclareVectorOutputPort(
            "guard",
            1,
            weak(lambda c, o: o.SetAtIndex(0, self._guard(c))),
            prerequisites_of_calc={self._feet.ticket(), xd},
        )
        self.DeclareVectorOutputPort(
            "swing_foot",
            2,
            weak(lambda c, o: o.SetFromVector(self._swing_foot(c))),
            prerequisites_of_calc={self._feet.ticket(), xd},
        )
        self.DeclareVectorOutputPort(
            "floating_positions",
            self.nq,
            weak(lambda c, o: o.SetFromVector(self._state.Eval(c)[: self.nq])),
            prerequisites_of_calc={self._state.ticket()},
        )
        self.DeclareVectorOutputPort(
            "time_to_impact",
            1,
            weak(lambda c, o: o.SetAtIndex(0, self._time_to_impact(c))),
            prerequisites_of_calc={
                self._state.ticket(),
                self._feet.ticket(),
                self._acceleration.ticket(),
                xd,
            },
        )
        self._witnesses = [
            self.MakeWitnessFunction(
                "load_transfer",
                WitnessFunctionDirection.kPositiveThenNonPositive,
                lambda context: self._witness_values.Eval(context).load,
                UnrestrictedUpdateEvent(self._on_switch),
            )
        ]
        if switch == "touchdown":
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "touchdown",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    lambda context: self._witness_values.Eval(context).guard,
                    UnrestrictedUpdateEvent(self._on_switch),
                )
            )
        if self.slip_ratio is not None:
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "stance_slip",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    lambda context: self.slip_ratio - self.friction_ratio(context),
                    UnrestrictedUpdateEvent(lambda context, event, state: self._slipped(context, state)),
                )
            )
        if fall_detection:
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "fall_or_timeout",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    lambda context: float(min(self._fall_margins(context))),
                    UnrestrictedUpdateEvent(self._on_fall),
                )
            )
            self.DeclarePeriodicUnrestrictedUpdateEvent(rest_check_period, 0.0, self._check_rest)

    @classmethod
    def initial_aux(cls, stance_leg: int = 0, t_switch: float = 0.0, foot_x: float = 0.0) -> np.ndarray:
        aux = np.zeros(cls.Aux.SIZE)
        aux[cls.Aux.STANCE_LEG] = stance_leg
        aux[cls.Aux.REST_SINCE] = np.nan
        aux[cls.Aux.T_SWITCH] = t_switch
        aux[cls.Aux.STEP_FOOT_X] = foot_x
        return aux

    # ------------------------------------------------------------ kinematics
    def stance_leg(self, context) -> int:
        return int(context.get_discrete_state(1).GetAtIndex(self.Aux.STANCE_LEG))

    @property
    def coordinate_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """S[leg], 10 x 14: (q, q') in leg `leg`'s coordinates from the plant state."""
        return self._S

    def coordinates(self, x: np.ndarray, leg: int) -> np.ndarray:
        """(q, q') in leg `leg`'s coordinates (the reference notes' with that leg in stance)."""
        return self._S[leg].dot(x)

    def _model(self, context) -> RabbitModel:
        return self._scratch.Eval(context)

    @staticmethod
    def foot_values(feet: np.ndarray, leg: int) -> tuple[list[float], list[float]]:
        """World (x, z, x', z') of the stance and swing feet, as floats, from the ``feet`` input's 8
        values (leg 0's foot first)."""
        f = np.asarray(feet).ravel().tolist()
        return f[4 * leg : 4 * leg + 4], f[4 - 4 * leg : 8 - 4 * leg]

    @classmethod
    def feet(cls, feet: np.ndarray, leg: int) -> tuple[np.ndarray, np.ndarray]:
        """World (x, z) of the stance and swing feet from the ``feet`` input's 8 values."""
        stance, swing = cls.foot_values(feet, leg)
        return np.array(stance[:2]), np.array(swing[:2])

    def guard_value(self, feet: np.ndarray, leg: int) -> float:
        stance, swing = self.foot_values(feet, leg)
        return max(swing[1], self.min_step_length - (swing[0] - stance[0]))

    def hip(self, x: np.ndarray, model: RabbitModel | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World position and velocity of the hip for plant state x."""
        model = model if model is not None else self.model
        qe, ve = self.T_inv @ x[: self.nq], self.T_inv @ x[self.nq :]
        q_p = qe[:NQ]
        return qe[NQ:] + model.hip_position(q_p), ve[NQ:] + model.hip_jacobian(q_p) @ ve[:NQ]

    def load_margin(self, forces: np.ndarray, leg: int) -> float:
        """(F_N stance - F_N swing) / (m g) + load_hysteresis: the load-transfer witness."""
        f = np.asarray(forces).tolist()
        return (f[2 * leg + 1] - f[3 - 2 * leg]) / self.weight + self.load_hysteresis

    def friction_ratio(self, context) -> float:
        """|F_T| / F_N of the current stance foot (0 while it carries no load)."""
        leg = self.stance_leg(context)
        F = self._forces.Eval(context)
        F_T, F_N = F[2 * leg], F[2 * leg + 1]
        return abs(F_T) / F_N if F_N > 0.0 else 0.0

    # ------------------------------------------------------------------ ports
    def _calc_stance_force(self, context, output: BasicVector):
        leg = self.stance_leg(context)
        output.SetFromVector(self._forces.Eval(context)[2 * leg : 2 * leg + 2])

    def _guard(self, context) -> float:
        return self.guard_value(self._feet.Eval(context), self.stance_leg(context))

    def _swing_foot(self, context) -> np.ndarray:
        """The swing foot from the stance foot: ahead along x, and its height above the ground."""
        stance, swing = self.foot_values(self._feet.Eval(context), self.stance_leg(context))
        return np.array([swing[0] - stance[0], swing[1]])

    def _time_to_impact(self, context) -> float:
        leg = self.stance_leg(context)
        stance, swing = self.foot_values(self._feet.Eval(context), leg)
        if not (swing[0] - stance[0] >= self.min_step_length and swing[1] > 0.0):
            return math.inf
        a = self._acceleration.Eval(context)
        x = self._state.Eval(context)
        if not math.isfinite(sum(a.tolist()) + sum(x.tolist())):
            return math.inf
        if leg == 1:  # the swing foot is leg 0's, the floating base
            z_ddot = a[self._foot_z_v]
        else:
            q_p, v_p = (self.T_inv @ x[: self.nq])[:NQ], (self.T_inv @ x[self.nq :])[:NQ]
            a_e = self.T_inv @ a
            model = self._model(context)
            z_ddot = (
                a_e[NQ + 1]
                + model.swing_foot_jacobian(q_p)[1] @ a_e[:NQ]
                + model.swing_foot_bias_acceleration(q_p, v_p)[1]
            )
        return time_to_zero(swing[1], swing[3], float(z_ddot))

    # ----------------------------------------------------------------- events
    def _on_switch(self, context, event, state):
        """Swaps the stance leg; writes the step record for a step, else only the stance-foot position."""
        x = self._state.Eval(context)
        leg = self.stance_leg(context)
        t = context.get_time()
        feet = self._feet.Eval(context)
        stance, swing = self.feet(feet, leg)
        record = context.get_discrete_state(0).CopyToVector()
        new = record.copy()
        new[[StepRecord.FOOT_X, StepRecord.FOOT_Z]] = swing
        aux = context.get_discrete_state(1).CopyToVector()
        L = self.min_step_length
        if self._fall_detection:
            if stance[0] <= aux[self.Aux.STEP_FOOT_X] - L and swing[0] <= stance[0] - L:
                step = int(record[StepRecord.STEP_COUNT]) + 1
                return self.endings.end(state, context, self.BACKWARDS, step, swing[0], stance[0] - L)
        aux[self.Aux.STANCE_LEG] = 1 - leg
        aux[self.Aux.T_SWITCH] = t
        if swing[0] - aux[self.Aux.STEP_FOOT_X] >= L:
            aux[self.Aux.STEP_FOOT_X] = swing[0]
            new[StepRecord.STEP_COUNT] = record[StepRecord.STEP_COUNT] + 1
            new[StepRecord.T_IMPACT] = t
            new[StepRecord.STEP_LENGTH] = swing[0] - stance[0]
            new[StepRecord.STEP_TIME] = t - record[StepRecord.T_IMPACT]
            new[[StepRecord.IMPULSE_T, StepRecord.IMPULSE_N]] = 0.0
            new[StepRecord.GUARD] = self.guard_value(feet, leg)
            new[StepRecord.PRE_IMPACT_STATE] = self.coordinates(x, leg)
        else:
            aux[self.Aux.OTHER_SWITCHES] += 1
        discrete = state.get_mutable_discrete_state()
        discrete.get_mutable_vector(0).SetFromVector(new)
        discrete.get_mutable_vector(1).SetFromVector(aux)
        return EventStatus.Succeeded()

    def _fall_margins(self, context) -> tuple[float, float, float]:
        """The `WalkLimits` margins: hip height, torso tilt and the time left for the step."""
        return self._witness_values.Eval(context).margins

    def _calc_witnesses(self, context, value: AbstractValue) -> None:
        w = value.get_mutable_value()
        x = self._state.Eval(context)
        t = context.get_time()
        aux = context.get_discrete_state(1).get_value().tolist()
        leg, t_switch = int(aux[self.Aux.STANCE_LEG]), aux[self.Aux.T_SWITCH]
        key = (x.tobytes(), t, leg, t_switch)
        if key == w.key:
            return  # the witnesses at the start of a step: the state the last step ended at
        w.guard = self.guard_value(self._feet.Eval(context), leg)
        w.load = self.load_margin(self._forces.Eval(context), leg)
        q_e = self.T_inv @ x[: self.nq]
        hip_height = q_e[NQ + 1] + self._model(context).hip_position(q_e[:NQ])[1]
        w.margins = self.limits.margins(self.model.params, hip_height, q_e[NQ - 1], t - t_switch)
        w.falls = self.limits.fall_values(self.model.params, hip_height, q_e[NQ - 1], t - t_switch)
        w.key = key

    def _step(self, context) -> int:
        """The step in progress (1 for the first)."""
        return int(context.get_discrete_state(0).GetAtIndex(StepRecord.STEP_COUNT)) + 1

    def _on_fall(self, context, event, state):
        witnesses = self._witness_values.Eval(context)
        j = self.limits.fall(witnesses.margins)
        (values, limits) = witnesses.falls
        return self.endings.end(state, context, self.FALL + j, self._step(context), values[j], limits[j])

    def _slipped(self, context, state):
        leg = self.stance_leg(context)
        F_T, F_N = self._forces.Eval(context)[2 * leg : 2 * leg + 2]
        ratio = self.friction_ratio(context)
        return self.endings.end(
            state, context, self.SLIPPED, self._step(context), ratio, self.slip_ratio, F_N, F_T
        )

    def at_rest_now(self, x: np.ndarray, model: RabbitModel | None = None) -> bool:
        """Hip forward speed below rest_speed, torso within rest_tilt of upright, hip high enough."""
        hip, dhip = self.hip(x, model)
        torso = self._torso @ x[: self.nq]
        return bool(
            abs(dhip[0]) < self.rest_speed and abs(torso) < self.rest_tilt and hip[1] > self.min_hip_height
        )

    def _check_rest(self, context, state):
        t = context.get_time()
        since = context.get_discrete_state(1).GetAtIndex(self.Aux.REST_SINCE)
        aux = state.get_mutable_discrete_state().get_mutable_vector(1)
        if not self.at_rest_now(self._state.Eval(context), self._model(context)):
            if np.isnan(since):
                return EventStatus.DidNothing()
            aux.SetAtIndex(self.Aux.REST_SINCE, np.nan)
            return EventStatus.Succeeded()
        if np.isnan(since):
            aux.SetAtIndex(self.Aux.REST_SINCE, t)
            return EventStatus.Succeeded()
        if t - since >= self.rest_time - 1e-9:
            _, dhip = self.hip(self._state.Eval(context), self._model(context))
            return self.endings.end(
                state,
                context,
                self.AT_REST,
                self._step(context),
                abs(dhip[0]),
                self.rest_speed,
                self.rest_time,
            )
        return EventStatus.DidNothing()

    def DoGetWitnessFunctions(self, context):
        return self._witnesses


class CompliantRabbit(WalkerPorts, Diagram):
    """RABBIT's floating plant on compliant ground: a drop-in replacement for `RabbitPlant`.

    .. pydrake_system::

        name: CompliantRabbit
        input_ports:
        - u
        - hip_force
        output_ports:
        - state
        - step_record
        - stance_force
        - floating_positions
        - guard
        - time_to_impact
        - contact_forces
        - feet

    Inside: `CompliantDynamics` (the floating 7-DOF MultibodyPlant of
    `build_rabbit_plant(params, floating=True)` with the ground of `contact`, and the hip force),
    `StanceEstimator` (touchdown, stance leg, step record, falls, rest), and two `LegSwitch`
    systems on the estimator's stance leg: `JointTorques` (u in the current stance leg's
    coordinates to generalized forces) and ``stance_coordinates`` (the ``state`` output). The
    switches are Drake's C++ systems: of the loop's derivative evaluation, only the plant, the
    estimator's and the controller's own calculations are Python.

    Input ports:
      - ``u`` (4): joint torques on (q31, q32, q41, q42) relative to the current stance leg, N m.
      - ``hip_force`` (2): external force (F_x, F_z) on the hips, N; zero when unconnected.

    Output ports:
      - ``state`` (10): (q, q') of the reference notes relative to the current stance foot.
      - ``step_record`` (19): `StepRecord` layout (the impulse fields are zero).
      - ``stance_force`` (2): ground force (F_T, F_N) on the current stance foot, N.
      - ``floating_positions`` (7): the floating plant's positions (for animation).
      - ``guard`` (1): the touchdown witness value.
      - ``time_to_impact`` (1): predicted time until touchdown (`StanceEstimator`).
      - ``contact_forces`` (4): (F_T, F_N) on the foot of leg 0 and of leg 1 (plant's
        "stance" and "swing" chains), N.
      - ``feet`` (8): world (x, z, x', z') of the foot of leg 0, then leg 1.

    Continuous state: the plant's 14 positions and velocities and the two bristle frictions sigma0 z_b.
    Discrete state: the estimator's step record and `StanceEstimator.Aux` (stance leg, ...).

    A run ends like RabbitPlant's, through witnesses with reasons starting with a
    `WalkStatus` value (fell, timeout), or with `stopped` when the robot walks backwards or,
    new here, comes to rest standing, or with `foot_slipped` when `slip_tolerance` is given
    and the stance foot's friction ratio exceeds mu_s + slip_tolerance (see `StanceEstimator`).

    `estimator_options` go to `StanceEstimator`: switch ("touchdown" or "load"),
    load_hysteresis, limits (a `WalkLimits`) or its fields min_step_length, min_hip_height,
    max_torso_tilt, max_step_time; rest_speed, rest_time, rest_tilt, rest_check_period,
    fall_detection.
    """

    # How `closed_loop.walk` integrates this plant unless told otherwise. Measured on the 25 steps of
    # experiment C without PI (benchmarks/compliant_speed.py): at 1e-4, rk3, rk5 and bs3 all give the
    # steady rate within 4e-5 of accuracy 1e-6's (0.34649 m/s; rk5 within 2e-5); rk5 was the fastest
    # or level with bs3 (fewest integrator steps, each with its witnesses and loggers; its last stage
    # is the next step's first, which the plant's caches keep), rk3 the slowest.
    default_integrator = "rk5"
    default_accuracy = 1e-4
    # With a digital controller (torques held between samples, so at least one integrator step
    # per period). Measured on experiment C's digital run (1 kHz, encoders): bs3 takes 40k
    # integrator steps and 167k evaluations where rk3 takes 2.5 steps per sample, and runs about
    # 1.8x faster than rk3. Integrators and accuracies from 1e-4 to 1e-7 spread the per-segment
    # rates by 1.4e-3 m/s without a trend: where a touchdown falls on the sample grid changes
    # what the controller sees next, so that spread is the loop's own.
    sampled_integrator = "bs3"

    def __init__(
        self,
        params: RabbitParams | None = None,
        contact: GroundContactParams | None = None,
        *,
        slip_tolerance: float | None = None,
        **estimator_options,
    ):
        super().__init__()
        self.model = RabbitModel(params)
        self.contact_params = contact if contact is not None else GroundContactParams()
        if not isinstance(self.contact_params, GroundContactParams):
            raise ValueError(
                f"contact must be a GroundContactParams, got {type(self.contact_params).__name__}"
            )
        slip_ratio = None
        if slip_tolerance is not None:
            slip_ratio = self.contact_params.mu_static + positive("slip_tolerance", slip_tolerance)
        mbp = build_rabbit_plant(self.model.params, floating=True)
        builder = DiagramBuilder()
        dynamics = builder.AddNamedSystem("dynamics", CompliantDynamics(mbp, self.contact_params))
        torques = builder.AddNamedSystem("joint_torques", JointTorques(mbp))
        estimator = builder.AddNamedSystem(
            "stance_estimator", StanceEstimator(self.model, mbp, slip_ratio=slip_ratio, **estimator_options)
        )
        coordinates = builder.AddNamedSystem(
            "stance_coordinates", LegSwitch(estimator.coordinate_maps, "plant_state", "state")
        )
        state = dynamics.get_state_output_port()
        builder.Connect(state, coordinates.GetInputPort("plant_state"))
        builder.Connect(state, estimator.GetInputPort("plant_state"))
        builder.Connect(
            torques.GetOutputPort("generalized_force"), dynamics.get_applied_generalized_force_input_port()
        )
        builder.Connect(dynamics.get_contact_forces_output_port(), estimator.GetInputPort("contact_forces"))
        builder.Connect(dynamics.get_feet_output_port(), estimator.GetInputPort("feet"))
        builder.Connect(
            dynamics.get_generalized_acceleration_output_port(), estimator.GetInputPort("plant_acceleration")
        )
        selector = estimator.GetOutputPort("stance_selector")
        for switch in (torques, coordinates):
            builder.Connect(selector, switch.GetInputPort("stance_selector"))
        builder.ExportInput(torques.GetInputPort("u"), "u")
        builder.ExportInput(dynamics.get_hip_force_input_port(), "hip_force")
        builder.ExportOutput(coordinates.GetOutputPort("state"), "state")
        for name in (
            "step_record",
            "stance_force",
            "floating_positions",
            "guard",
            "swing_foot",
            "time_to_impact",
            "ending",
        ):
            builder.ExportOutput(estimator.GetOutputPort(name), name)
        self.endings = estimator.endings  # to decode the ``ending`` port
        builder.ExportOutput(dynamics.get_contact_forces_output_port(), "contact_forces")
        builder.ExportOutput(dynamics.get_feet_output_port(), "feet")
        builder.BuildInto(self)
        self.set_name("compliant_rabbit")
        self.dynamics = dynamics
        self.torques = torques
        self.estimator = estimator
        self.T_floating = coordinate_map(mbp)
        self.limits = estimator.limits
        self.max_step_time = estimator.max_step_time

    # ------------------------------------------------------------------ ports
    def get_contact_forces_output_port(self):
        return self.GetOutputPort("contact_forces")

    def get_feet_output_port(self):
        return self.GetOutputPort("feet")

    # ------------------------------------------------------------ state setup
    def set_state(self, context, q, v, foot=(0.0, 0.0), step_count: int = 0, t_impact: float = 0.0):
        """Sets (q, q') with the plant's leg 0 in stance, its foot at `foot` (world x, z; the ground
        surface is z = 0) and not moving; unloaded bristles; resets the step record.

        `context` is this diagram's own context (`GetMyMutableContextFromRoot` of a root context).
        """
        q = vector("q", q, NQ)
        v = vector("v", v, NQ)
        foot = vector("foot", foot, 2)
        self.set_plant_state(
            context,
            np.concatenate(
                [
                    self.T_floating @ np.concatenate([q, foot]),
                    self.T_floating @ np.concatenate([v, np.zeros(2)]),
                ]
            ),
        )
        estimator_context = self.GetMutableSubsystemContext(self.estimator, context)
        estimator_context.SetDiscreteState(0, StepRecord.initial(foot, step_count, t_impact))
        estimator_context.SetDiscreteState(1, StanceEstimator.initial_aux(0, t_impact, foot[0]))

    def set_plant_state(self, context, x, bristles=(0.0, 0.0)) -> None:
        """Sets the floating plant's 14 positions and velocities (in its own joint coordinates) and the
        bristle frictions sigma0 z_b of leg 0's and leg 1's foot."""
        x = vector("x", x, 14)
        bristles = vector("bristles", bristles, 2)
        self.GetMutableSubsystemContext(self.dynamics, context).SetContinuousState(
            np.concatenate([x, bristles])
        )

    def plant_state(self, context) -> np.ndarray:
        """The floating plant's 14 positions and velocities."""
        return (
            self.GetSubsystemContext(self.dynamics, context).get_continuous_state_vector().CopyToVector()[:14]
        )

    def bristles(self, context) -> np.ndarray:
        """The bristle frictions sigma0 z_b of leg 0's and leg 1's foot."""
        return self.dynamics.bristles(self.GetSubsystemContext(self.dynamics, context))

    def stance_leg(self, context) -> int:
        """The current stance leg in this diagram's context (0: the plant's "stance" chain, 1: "swing")."""
        return self.estimator.stance_leg(self.GetSubsystemContext(self.estimator, context))
