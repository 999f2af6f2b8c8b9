"""RABBIT as a hybrid system: single support plus the heel-strike impact (paper eq. 1)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    ValueProducer,
    WitnessFunctionDirection,
)

from .impact import rigid_impact
from .lifetimes import weak
from .model import NQ, NU, R, RabbitModel
from .params import RABBIT_FRICTION, RabbitParams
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
    time_to_heel_strike,
    vector,
)

__all__ = ["RabbitPlant", "SupportSolve", "StepRecord", "WalkStatus", "WalkerPorts", "WalkLimits"]


class SupportSolve:
    """D^-1 [B, C q' + G (, J_hip')] at one state x = (q, q') of a pinned model: what both the plant's
    dynamics and the computed-torque controller need, from one plant update (the ``dynamics`` port).

    With ``X = solve``: q'' = X[:, :4] u - X[:, 4] (+ X[:, 5:7] F_hip when the hip force is applied).
    `fill` at the state it was last filled at returns at once: Drake re-evaluates a cache entry
    whenever the time changes, also at the same state (the first stage of an integrator step is the
    last stage of the previous one), and the state itself is the key, whatever the tickets say.
    """

    __slots__ = ("x", "solve", "has_hip_jacobian", "model", "_key", "_B", "_h", "_xdot")

    def __init__(self, model: RabbitModel | None = None):
        self.x = np.zeros(2 * NQ)
        self.solve = np.zeros((NQ, NU + 1))
        self.has_hip_jacobian = False
        self.model = model  # the scratch model that fills it (one per Context)
        self._key = None
        self._B, self._h = self.solve[:, :NU], self.solve[:, NU]
        self._xdot = np.zeros(2 * NQ)  # (q', q'') at x, for `time_derivatives`

    @property
    def key(self) -> bytes | None:
        """The bytes of the state it holds the solve of (None: none yet)."""
        return self._key

    def fill(self, x: np.ndarray, hip_force: bool = False) -> SupportSolve:
        """The solve at x (kept, not copied), unless it already holds the one at x."""
        key = x.tobytes()
        if key == self._key and hip_force == self.has_hip_jacobian:
            return self
        self.x = x
        self.solve = X = self.model.support_solve(x, hip_force)
        self.has_hip_jacobian = hip_force
        self._key = key
        self._B, self._h = X[:, :NU], X[:, NU]
        self._xdot[:NQ] = x[NQ:]
        return self

    def accelerations(self, u: np.ndarray, hip_force: np.ndarray | None = None) -> np.ndarray:
        """q'' for torques u (and the hip force, when the solve includes J_hip)."""
        qdd = self._B.dot(u) - self._h
        if self.has_hip_jacobian and hip_force is not None:
            qdd += self.solve[:, NU + 1 :].dot(hip_force)
        return qdd

    def time_derivatives(self, u: np.ndarray, hip_force: np.ndarray | None = None) -> np.ndarray:
        """(q', q'') for torques u, in a buffer of this value that the next call overwrites."""
        qdd = self._xdot[NQ:]
        np.subtract(self._B.dot(u), self._h, out=qdd)
        if self.has_hip_jacobian and hip_force is not None:
            qdd += self.solve[:, NU + 1 :].dot(hip_force)
        return self._xdot


class _Kinematics:
    """Swing foot, hip and their velocities, and the CoM terms of the stance force, at one state (cache
    value of RabbitPlant), kept with the state they belong to (see `SupportSolve`)."""

    __slots__ = ("swing_foot", "swing_foot_rate", "hip", "hip_velocity", "com", "torso", "key")

    def __init__(self):
        self.key = None


class _StanceForce:
    """The ground reaction (F_T, F_N) at one state, torque and hip force (cache value of RabbitPlant)."""

    __slots__ = ("force", "key")

    def __init__(self):
        self.force = np.zeros(2)
        self.key = None


class RabbitPlant(WalkerPorts, LimitsAsAttributes, LeafSystem):
    """Pinned single-support dynamics of RABBIT with heel strike as a witness and impact reset.

    Input ports:
      - ``u`` (4): joint torques on (q31, q32, q41, q42), N m.
      - ``hip_force`` (2): external force (F_x, F_z) on the hips, N; zero when unconnected.

    State:
      - continuous (q, q') of the reference notes, stance foot at the origin;
      - discrete: the step record (`StepRecord`): stance-foot position in the
        world, step count, last impact time, last step's length and duration,
        last impulse, the guard value at which the last impact was applied,
        and the pre-impact state of the last impact.

    Output ports:
      - ``state`` (10): (q, q').
      - ``accelerations`` (5): q'' of the constrained single-support dynamics.
      - ``dynamics`` (abstract `SupportSolve`): D^-1 [B, C q' + G] at the current state, for a
        controller whose model is this plant's (it then needs no plant update of its own).
      - ``guard`` (1): max(p2v, min_step_length - p2h), the heel-strike witness value.
      - ``swing_foot`` (2): (p2h, p2v), the swing foot from the stance foot, m.
      - ``step_record`` (19): the discrete state.
      - ``stance_force`` (2): ground reaction (F_T, F_N) on the stance foot, N, from the
        constrained dynamics (Newton's law for the whole robot with the current q'').
      - ``floating_positions`` (7): positions of the floating plant with the
        legs kept in physical order (for visualisation).
      - ``time_to_impact`` (1): predicted time until the swing foot reaches the ground
        (a quadratic in time through p2v and its first two derivatives); infinity while
        heel strike is not armed or the foot is not coming down. Simulation code uses it
        to approach the impact in few integrator steps (`simulation.advance`).

    Heel strike: p2v crosses zero from above while the swing foot is at least
    `limits.min_step_length` ahead; the impact map is applied as an unrestricted
    update, and an impact outside the friction cone, with F_N <= 0 or without
    lift-off of the old stance foot ends the run (``invalid_impact``). During single
    support a witness watches the stance foot (with `stance_checks`): F_N > 0 and
    |F_T| <= mu F_N, ending the run with ``foot_lifted`` or ``foot_slipped`` at the time
    of the violation; the same is checked where every integrator step starts, because the
    force jumps with the torques of a digital controller, with a new w at an impact and with a
    push (a margin that is already negative is no crossing). That check is a discrete update, so
    it sees what the unrestricted updates of its instant wrote (the impact, a digital
    controller's sample) but not the other discrete updates' (each is computed from the context
    as it was): the systems whose outputs change the torques at that instant keep them current.
    A fall ends the simulation through a witness (the stance foot's, on the smallest margin),
    with a reason starting with a `WalkStatus` value: the hip below the height floor, the torso
    tilted too far, no heel strike within `limits.max_step_time`; the hip moving backwards
    (stopped) has its own witness. Falls are also checked at the start of each step.
    `fall_detection=False` drops the fall and stop checks, and with `stance_checks=False`
    only the heel-strike witness is left (for studying the passive dynamics).

    Every cache entry and output port that depends on the continuous state lists the
    time among its prerequisites: after a rejected integrator step Drake restores the
    state without notifying state-only dependents, but it does reset the time.
    """

    # The ways this plant ends a run (`walking.Endings`): the stance foot, the falls, a stop, an impact.
    LIFTED, SLIPPED = 0, 1
    FALL = 2  # the three of WalkLimits.FALLS follow
    STOPPED, IMPACT_PULLS, IMPACT_SLIPS, NO_LIFTOFF = range(5, 9)
    ENDINGS = (
        EndingKind(
            WalkStatus.FOOT_LIFTED,
            "normal force",
            "stance foot lifts off in step {step} (F_N = {value:.4g} N, F_T = {d0:.4g} N)",
        ),
        EndingKind(
            WalkStatus.FOOT_SLIPPED,
            "friction ratio",
            "stance foot slips in step {step}: |F_T| / F_N = {value:.4f} > mu = {limit:g} "
            "(F_N = {d0:.4g} N, F_T = {d1:.4g} N)",
        ),
        *WalkLimits.FALLS,
        EndingKind(
            WalkStatus.STOPPED,
            "hip velocity",
            "hip moving backwards: the step could not be completed (step {step})",
        ),
        EndingKind(
            WalkStatus.INVALID_IMPACT,
            "impact normal impulse",
            "impact ending step {step}: the ground would have to pull (impulse F_N = {value:.3g} N s, "
            "F_T = {d0:.3g} N s; old stance foot vertical velocity {d1:.3g} m/s)",
        ),
        EndingKind(
            WalkStatus.INVALID_IMPACT,
            "impact friction ratio",
            "impact ending step {step}: |F_T| / F_N = {value:.3f} > mu = {limit:g} (impulse F_N = "
            "{d0:.3g} N s, F_T = {d1:.3g} N s; old stance foot vertical velocity {d2:.3g} m/s)",
        ),
        EndingKind(
            WalkStatus.INVALID_IMPACT,
            "lift-off velocity",
            "impact ending step {step}: the old stance foot does not lift off (vertical velocity "
            "{value:.3g} m/s; impulse F_N = {d0:.3g} N s, F_T = {d1:.3g} N s)",
        ),
    )

    # How `closed_loop.walk` integrates this plant unless told otherwise (chosen by measurement:
    # benchmarks/closed_loop_speed.py): the rate error stays below 1e-6 m/s on every step (9.8e-7
    # at most over 40 steps of the shipped gaits, with PD).
    default_integrator = "rk5"
    default_accuracy = 1e-5
    # The finite-time stabiliser in continuous time: its feedback is not Lipschitz on Z (fractional
    # powers of y and y'), and there the same accuracy leaves a larger error: at 1e-5 the rate drifts
    # from the zero dynamics' by up to 6.8e-5 m/s over 20 steps of the shipped gaits (experiment B's
    # rate without PI by 1.3e-4); 5e-8 keeps every step within 1e-6 (9.2e-7 at most over 40 steps),
    # at 2.6-3.9x the evaluations (the most from the fixed point, the least in experiments A and B).
    finite_time_accuracy = 5e-8
    # With a digital controller the integrator steps at most one period at a time: a third-order
    # method is then accurate to far below the default accuracy, at half the cost.
    sampled_integrator = "rk3"

    def __init__(
        self,
        params: RabbitParams | None = None,
        *,
        limits: WalkLimits | None = None,
        friction_coefficient: float = RABBIT_FRICTION,
        fall_detection: bool = True,
        stance_checks: bool = True,
        **limit_options,
    ):
        super().__init__()
        self.model = RabbitModel(params)
        if limits is not None and limit_options:
            raise ValueError("give either limits=WalkLimits(...) or its fields as keywords, not both")
        self.limits = limits if limits is not None else WalkLimits(**limit_options)
        if not isinstance(self.limits, WalkLimits):
            raise ValueError(f"limits must be a WalkLimits, got {type(self.limits).__name__}")
        self.friction_coefficient = positive("friction_coefficient", friction_coefficient)
        p = self.model.params
        self.weight = p.total_mass * p.gravity

        self._x = self.DeclareContinuousState(NQ, NQ, 0)
        self._record = self.DeclareDiscreteState(StepRecord.SIZE)
        self.endings = Endings(self, self.ENDINGS)
        self._u = self.DeclareVectorInputPort("u", NU)
        self._hip_force = self.DeclareVectorInputPort("hip_force", 2)

        state = {self.time_ticket(), self.xc_ticket()}
        dynamic = state | {self._u.ticket(), self._hip_force.ticket()}
        # Each cache value owns a scratch copy of the model, so every Context computes on its own.
        self._workspace = declare_scratch(self, "workspace (per-context scratch model)", self.model.fork)
        # The support solve is an output port (cached like any port), so that a controller on the same
        # model reads the very value the plant's dynamics use.
        self._support = self.DeclareAbstractOutputPort(
            "dynamics",
            weak(lambda: AbstractValue.Make(SupportSolve(self.model.fork()))),
            weak(self._calc_support),
            prerequisites_of_calc=state,
        )
        self._kinematics = self.DeclareCacheEntry(
            "kinematics",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Kinematics()), calc=weak(self._calc_kinematics)
            ),
            prerequisites_of_calc=state,
        )
        self._stance = self.DeclareCacheEntry(
            "stance force",
            ValueProducer(allocate=lambda: AbstractValue.Make(_StanceForce()), calc=weak(self._calc_stance)),
            prerequisites_of_calc=dynamic,
        )

        self.DeclareVectorOutputPort("state", 2 * NQ, weak(self._calc_state), prerequisites_of_calc=state)
        self._qdd_port = self.DeclareVectorOutputPort(
            "accelerations",
            NQ,
            weak(lambda context, output: output.SetFromVector(self._qdd(context))),
            prerequisites_of_calc=dynamic,
        )
        self.DeclareVectorOutputPort(
            "guard", 1, weak(lambda c, o: o.SetAtIndex(0, self._guard(c))), prerequisites_of_calc=state
        )
        self.DeclareVectorOutputPort(
            "swing_foot",
            2,
            weak(lambda c, o: o.SetFromVector(self._kinematics.Eval(c).swing_foot)),
            prerequisites_of_calc=state,
        )
        self.DeclareStateOutputPort("step_record", self._record)
        self.DeclareVectorOutputPort(
            "stance_force",
            2,
            weak(lambda context, output: output.SetFromVector(self._stance.Eval(context).force)),
            prerequisites_of_calc=dynamic,
        )
        self.DeclareVectorOutputPort(
            "floating_positions",
            NQ + 2,
            weak(self._calc_floating_positions),
            prerequisites_of_calc=state | {self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "time_to_impact",
            1,
            weak(lambda c, o: o.SetAtIndex(0, self._time_to_impact(c))),
            prerequisites_of_calc=dynamic,
        )

        self._witnesses = [
            self.MakeWitnessFunction(
                "heel_strike",
                WitnessFunctionDirection.kPositiveThenNonPositive,
                self._guard,
                UnrestrictedUpdateEvent(self._on_heel_strike),
            ),
        ]
        self._stance_checks, self._fall_detection = stance_checks, fall_detection
        if stance_checks or fall_detection:
            # The stance foot, falls and time-outs share one witness on their smallest margin: a
            # Python witness costs a callback at both ends of every integrator step.
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "stance_foot_or_fall",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    lambda context: float(min(self._check_margins(context))),
                    UnrestrictedUpdateEvent(lambda context, event, state: self._check_failed(context, state)),
                )
            )
        if fall_detection:
            self._witnesses.append(self._stop_witness())
        if stance_checks or fall_detection:
            # A margin that is already negative when an integrator step starts is no crossing, so
            # no witness sees it: right after an impact, and for the stance foot whenever the
            # torques or the hip force jumped (a digital controller's sample, a push starting).
            self.DeclarePerStepDiscreteUpdateEvent(self._check_start)

    def get_dynamics_output_port(self):
        return self.GetOutputPort("dynamics")

    # ------------------------------------------------------------ state setup
    def set_state(self, context, q, v, foot=(0.0, 0.0), step_count: int = 0, t_impact: float = 0.0):
        """Sets (q, q') and resets the step record (stance foot at `foot`)."""
        q = vector("q", q, NQ)
        v = vector("v", v, NQ)
        context.SetContinuousState(np.concatenate([q, v]))
        context.SetDiscreteState(0, StepRecord.initial(foot, step_count, t_impact))

    # ------------------------------------------------------------ cache entries
    def _calc_support(self, context, value):
        value.get_mutable_value().fill(
            context.get_continuous_state_vector().CopyToVector(), self._hip_force.HasValue(context)
        )

    def _hip(self, context) -> np.ndarray | None:
        return self._hip_force.Eval(context) if self._hip_force.HasValue(context) else None

    def _qdd(self, context) -> np.ndarray:
        support = self._support.Eval(context)
        return support.accelerations(
            self._u.Eval(context), self._hip(context) if support.has_hip_jacobian else None
        )

    def _calc_stance(self, context, value):
        stance = value.get_mutable_value()
        support = self._support.Eval(context)
        u = self._u.Eval(context)
        hip = self._hip(context)
        key = (support.x.tobytes(), u.tobytes(), None if hip is None else hip.tobytes())
        if key != stance.key:
            qdd = support.accelerations(u, hip if support.has_hip_jacobian else None)
            # The CoM terms depend on the state only: new torques at a state (a digital controller's
            # sample, a push starting) cost no plant call.
            stance.force = support.model.reaction(self._kinematics.Eval(context).com, qdd, hip)
            stance.key = key

    def _calc_kinematics(self, context, value):
        kin = value.get_mutable_value()
        # On the support solve's scratch model, which holds this state already (one plant update).
        support = self._support.Eval(context)
        key = support.x.tobytes()
        if key != kin.key:
            kin.swing_foot, kin.swing_foot_rate, kin.hip, kin.hip_velocity = support.model.walking_kinematics(
                support.x
            )
            kin.com = support.model.com_terms(support.x)
            kin.torso = float(support.x[NQ - 1])
            kin.key = key

    def DoCalcTimeDerivatives(self, context, derivatives):
        support = self._support.Eval(context)
        derivatives.SetFromVector(
            support.time_derivatives(
                self._u.Eval(context), self._hip_force.Eval(context) if support.has_hip_jacobian else None
            )
        )

    def accelerations(self, q, v, u, hip_force=None) -> np.ndarray:
        """q'' from D q'' + C q' + G = B u + J_hip' F (for analysis; the simulation uses the cache)."""
        support = SupportSolve(self.model).fill(np.concatenate([q, v]), hip_force is not None)
        return support.accelerations(
            np.asarray(u, dtype=float), None if hip_force is None else np.asarray(hip_force, dtype=float)
        )

    # --------------------------------------------------------------- outputs
    def _calc_state(self, context, output: BasicVector):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def _calc_floating_positions(self, context, output: BasicVector):
        x = context.get_continuous_state_vector().CopyToVector()
        record = context.get_discrete_state(0).CopyToVector()
        q = x[:NQ]
        foot = record[[StepRecord.FOOT_X, StepRecord.FOOT_Z]]
        model = self._workspace.Eval(context)
        if int(record[StepRecord.STEP_COUNT]) % 2 == 1:
            # Keep the floating plant rooted at the same physical leg.
            foot = foot + model.swing_foot_position(q)
            q = R @ q
        output.SetFromVector(model.floating_positions(q, foot))

    def _time_to_impact(self, context) -> float:
        """First positive root of p2v + p2v' t + p2v'' t^2 / 2 once heel strike is armed, else inf
        (`walking.time_to_heel_strike`)."""
        kin = self._kinematics.Eval(context)

        def acceleration():
            support = self._support.Eval(context)
            return support.model.swing_foot_acceleration(support.x, self._qdd_port.Eval(context))[1]

        return time_to_heel_strike(
            kin.swing_foot, kin.swing_foot_rate, self.limits.min_step_length, acceleration
        )

    # --------------------------------------------------------------- witnesses
    def DoGetWitnessFunctions(self, context):
        return self._witnesses

    def guard_value(self, q) -> float:
        p2h, p2v = self.model.swing_foot_position(q)
        return max(p2v, self.limits.min_step_length - p2h)

    def _guard(self, context) -> float:
        p2h, p2v = self._kinematics.Eval(context).swing_foot
        return max(p2v, self.limits.min_step_length - p2h)

    def _stance_margins(self, context) -> tuple[float, float]:
        """F_N / (m g) and (mu F_N - |F_T|) / (m g): both positive while the stance foot holds."""
        F_T, F_N = self._stance.Eval(context).force
        return F_N / self.weight, (self.friction_coefficient * F_N - abs(F_T)) / self.weight

    def _step(self, context) -> int:
        """The step in progress (1 for the first)."""
        return int(context.get_discrete_state(0).GetAtIndex(StepRecord.STEP_COUNT)) + 1

    def _stance_violation(self, context, target):
        F_T, F_N = self._stance.Eval(context).force
        step = self._step(context)
        if F_N <= 0:
            return self.endings.end(target, context, self.LIFTED, step, F_N, 0.0, F_T)
        mu = self.friction_coefficient
        return self.endings.end(target, context, self.SLIPPED, step, abs(F_T) / F_N, mu, F_N, F_T)

    def _fall(self, context, target, margins):
        kin = self._kinematics.Eval(context)
        t_impact = context.get_discrete_state(0).GetAtIndex(StepRecord.T_IMPACT)
        values, limits = self.limits.fall_values(
            self.model.params, kin.hip[1], kin.torso, context.get_time() - t_impact
        )
        j = self.limits.fall(margins)
        return self.endings.end(target, context, self.FALL + j, self._step(context), values[j], limits[j])

    def _fall_margins(self, context) -> tuple[float, float, float]:
        kin = self._kinematics.Eval(context)
        t_impact = context.get_discrete_state(0).GetAtIndex(StepRecord.T_IMPACT)
        return self.limits.margins(self.model.params, kin.hip[1], kin.torso, context.get_time() - t_impact)

    def _check_margins(self, context) -> tuple[float, ...]:
        """The stance foot's margins (with `stance_checks`) and the fall margins (with `fall_detection`)."""
        margins = self._stance_margins(context) if self._stance_checks else ()
        return margins + self._fall_margins(context) if self._fall_detection else margins

    def _check_failed(self, context, state):
        """The run's end when the shared witness triggers: the stance foot or a fall, whichever
        margin is the smaller."""
        stance = min(self._stance_margins(context)) if self._stance_checks else float("inf")
        falls = self._fall_margins(context) if self._fall_detection else (float("inf"),)
        if stance <= min(falls):
            return self._stance_violation(context, state)
        return self._fall(context, state, falls)

    def _stop_witness(self):
        # Stopping has its own witness: the hip speed may start at or below zero (a robot released
        # at rest), and in the shared witness that would mask the other margins.
        return self.MakeWitnessFunction(
            "hip_reversed",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            lambda context: float(self._kinematics.Eval(context).hip_velocity[0]),
            UnrestrictedUpdateEvent(
                lambda context, event, state: self.endings.end(
                    state,
                    context,
                    self.STOPPED,
                    self._step(context),
                    self._kinematics.Eval(context).hip_velocity[0],
                )
            ),
        )

    def _check_start(self, context, discrete_state):
        """End the run if a check already fails where an integrator step starts: the stance foot at
        every step (its force jumps with the inputs), the falls at the first step of each step (and
        of the run)."""
        if self._stance_checks and min(self._stance_margins(context)) <= 0:
            return self._stance_violation(context, discrete_state)
        t_impact = context.get_discrete_state(0).GetAtIndex(StepRecord.T_IMPACT)
        if context.get_time() != t_impact:
            return EventStatus.DidNothing()
        if self._fall_detection:
            margins = self._fall_margins(context)
            if min(margins) <= 0:
                return self._fall(context, discrete_state, margins)
        return EventStatus.DidNothing()

    def _on_heel_strike(self, context, event, state):
        x = context.get_continuous_state_vector().CopyToVector()
        q, v = x[:NQ], x[NQ:]
        t = context.get_time()
        model = self._workspace.Eval(context)
        result = rigid_impact(model, q, v, self.friction_coefficient)
        if not result.valid:
            F_T, F_N = (float(f) for f in result.impulse)
            mu, liftoff, step = self.friction_coefficient, float(result.liftoff_velocity), self._step(context)
            if F_N <= 0:
                return self.endings.end(state, context, self.IMPACT_PULLS, step, F_N, 0.0, F_T, liftoff)
            if abs(F_T) > mu * F_N:
                return self.endings.end(
                    state, context, self.IMPACT_SLIPS, step, abs(F_T) / F_N, mu, F_N, F_T, liftoff
                )
            return self.endings.end(state, context, self.NO_LIFTOFF, step, liftoff, 0.0, F_N, F_T)
        record = context.get_discrete_state(0).CopyToVector()
        p2 = model.swing_foot_position(q)
        new = record.copy()
        new[[StepRecord.FOOT_X, StepRecord.FOOT_Z]] = record[[StepRecord.FOOT_X, StepRecord.FOOT_Z]] + p2
        new[StepRecord.STEP_COUNT] = record[StepRecord.STEP_COUNT] + 1
        new[StepRecord.T_IMPACT] = t
        new[StepRecord.STEP_LENGTH] = p2[0]
        new[StepRecord.STEP_TIME] = t - record[StepRecord.T_IMPACT]
        new[[StepRecord.IMPULSE_T, StepRecord.IMPULSE_N]] = result.impulse
        new[StepRecord.GUARD] = p2[1]
        new[StepRecord.PRE_IMPACT_STATE] = x
        state.get_mutable_continuous_state().SetFromVector(np.concatenate([result.q_plus, result.v_plus]))
        state.get_mutable_discrete_state().get_mutable_vector(0).SetFromVector(new)
        return EventStatus.Succeeded()
