"""RABBIT on compliant ground with dynamic friction: no rigid impacts (issue 6; reference notes, section 8).

The robot is the floating 7-DOF MultibodyPlant of `build_rabbit_plant(params, floating=True)`,
continuous, its root at the foot of the leg named "stance" in the plant (called leg 0 here; the
other is leg 1). Each foot touches the ground z = 0 through

- a Hunt-Crossley normal force from the penetration d = max(0, -z_foot):
  F_N = max(0, k d^n + lambda d^n d'),
- LuGre friction with one bristle state z_b per foot:
  z_b' = v_t - sigma0 |v_t| z_b / g(v_t),  g(v) = mu_c + (mu_s - mu_c) exp(-(v / v_s)^2),
  F_T = -(sigma0 z_b + sigma1(v_t) z_b' + sigma2 v_t) F_N,  sigma1(v) = sigma1 exp(-(v / v_d)^2),

applied through the plant's ``applied_spatial_force`` input at the foot point of each tibia.

`CompliantRabbit` is a drop-in replacement for `RabbitPlant` in
`build_closed_loop(gait, plant=CompliantRabbit(params))` and `walk(...)`: a stance-leg estimator
detects touchdown of the swing foot with a witness, switches the stance leg, relabels the measured
state into the coordinates of the reference notes relative to the current stance foot, and keeps a
step record in the layout of `StepRecord`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
    PublishEvent,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from .model import NQ, NU, B, R, RabbitModel, build_rabbit_plant, coordinate_map
from .params import RabbitParams
from .walking import StepRecord, WalkerPorts, WalkLimits, WalkStatus
from .walking import positive as _positive
from .walking import vector as _vector

# Legs of the floating plant: leg 0 is the plant's "stance" chain (its foot is the floating base),
# leg 1 the "swing" chain. Which of them is the current stance leg is the estimator's business.
TIBIAS = ("stance_tibia", "swing_tibia")


@dataclass(frozen=True)
class GroundContactParams:
    """Compliant ground: Hunt-Crossley normal force and LuGre friction per foot (reference notes, section 8).

    Units: stiffness N/m^n, damping N s/m^(n+1), velocities m/s, sigma0 1/m, sigma1 and
    sigma2 s/m (the LuGre coefficients are per newton of normal force, so friction scales
    with F_N).

    Why these numbers (the paper gives none; RABBIT weighs 40 kg, m g = 392 N):

    - ``stiffness`` k = 4e6 N/m^1.5 with the Hertz ``exponent`` n = 1.5: the whole weight on one
      foot sinks it (m g / k)^(1/n) = 2.1 mm, on two feet 1.3 mm each, "a few millimetres" of a
      stiff ground. The linearised stiffness at one-foot static sink, n m g / d = 2.8e5 N/m,
      gives about 13 Hz against the whole mass, slow enough for an explicit integrator.
    - ``damping`` lambda = 1.5 alpha k with alpha = 5 s/m (the Marhefka-Orin form, coefficient
      of restitution about 1 - alpha v): a foot landing at the gait's 0.28 m/s has
      alpha v > 1, so touchdown is practically plastic, like the rigid impact the gait was
      designed for; standing, the vertical mode is damped to about 0.4 of critical.
    - ``mu_static`` 0.7 and ``mu_coulomb`` 0.6: the usual 0.6-0.7 of the reference notes (FROST's
      RABBIT example uses 0.6); the gait needs at most |F_T| / F_N = 0.19.
    - ``stribeck_velocity`` v_s = 0.01 m/s: static friction fades within a centimetre per second
      of sliding (LuGre's typical 1e-3 to 1e-2 m/s).
    - ``sigma0`` = 2000 /m: bristle stiffness per newton; the bristles deflect at most
      mu_s / sigma0 = 0.35 mm before the foot slides (micro-slip well below the 1 mm allowed);
      tangentially a foot carrying m g is held by 7.8e5 N/m, of the order of the normal
      2.8e5 N/m, so neither direction sets the integrator's step alone.
    - ``sigma1`` = 10 s/m: bristle damping, about critical for the tangential spring
      sigma0 F_N against the few kilograms of leg behind a foot (2 sqrt(sigma0 m / F_N)
      for m = 5 kg, F_N = m g ~ 392 N gives 10).
    - ``sigma1_velocity`` v_d = 0.01 m/s: the bristle damping fades with the sliding speed,
      sigma1(v) = sigma1 exp(-(v / v_d)^2), the velocity-dependent damping discussed with
      LuGre (Olsson, Astrom, Canudas de Wit et al. 1998) to keep it dissipative. With a
      constant sigma1 a foot landing at the gait's 1 m/s forward speed gets |F_T| / F_N =
      sigma1 v = 10 for the 0.3 ms the bristles take to deflect, far outside the friction
      cone; with the fade it stays below mu_s. Pass a huge value (1e9) for the constant
      sigma1 of the reference notes.
    - ``sigma2`` = 0.1 s/m: a little viscous friction (1.7 % of mu_c at 0.1 m/s of sliding).
    - ``release_time`` 5 ms: out of contact the bristles relax, z_b' = -z_b / release_time,
      instead of following the flying foot's speed (which would be a needlessly stiff ODE);
      no force depends on them there.
    """

    stiffness: float = 4.0e6
    exponent: float = 1.5
    damping: float = 3.0e7  # 1.5 alpha k, alpha = 5 s/m
    mu_static: float = 0.7
    mu_coulomb: float = 0.6
    stribeck_velocity: float = 0.01
    sigma0: float = 2000.0
    sigma1: float = 10.0
    sigma1_velocity: float = 0.01
    sigma2: float = 0.1
    release_time: float = 0.005

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"GroundContactParams.{f.name} must be a finite real number, got {value!r}")
            if f.name in ("damping", "sigma1", "sigma2"):
                if value < 0:
                    raise ValueError(f"GroundContactParams.{f.name} must be >= 0, got {value!r}")
            elif value <= 0:
                raise ValueError(f"GroundContactParams.{f.name} must be positive, got {value!r}")
        if self.exponent < 1:
            raise ValueError(
                f"GroundContactParams.exponent must be >= 1 (the force must vanish smoothly at contact), "
                f"got {self.exponent!r}"
            )
        if self.mu_static < self.mu_coulomb:
            raise ValueError(
                "GroundContactParams.mu_static must be >= mu_coulomb, "
                f"got {self.mu_static} < {self.mu_coulomb}"
            )

    def static_sink(self, load: float) -> float:
        """Penetration (m) at which the spring alone carries `load` newtons."""
        return (max(load, 0.0) / self.stiffness) ** (1.0 / self.exponent)

    def normal_force(self, d: float, d_dot: float) -> float:
        """Hunt-Crossley F_N >= 0 for penetration d >= 0 and its rate d'."""
        if d <= 0.0:
            return 0.0
        dn = d**self.exponent
        return max(0.0, dn * (self.stiffness + self.damping * d_dot))

    def stribeck(self, v: float) -> float:
        """g(v) = mu_c + (mu_s - mu_c) exp(-(v / v_s)^2)."""
        return self.mu_coulomb + (self.mu_static - self.mu_coulomb) * math.exp(
            -((v / self.stribeck_velocity) ** 2)
        )

    def bristle_rate(self, z: float, v: float, in_contact: bool) -> float:
        """z_b' (m/s): LuGre in contact, relaxation out of contact."""
        if not in_contact:
            return -z / self.release_time
        return v - self.sigma0 * abs(v) * z / self.stribeck(v)

    def bristle_damping(self, v: float) -> float:
        """sigma1(v) = sigma1 exp(-(v / v_d)^2), s/m."""
        return self.sigma1 * math.exp(-((v / self.sigma1_velocity) ** 2))

    def friction_force(self, z: float, z_dot: float, v: float, F_N: float) -> float:
        """F_T = -(sigma0 z_b + sigma1(v_t) z_b' + sigma2 v_t) F_N."""
        return -(self.sigma0 * z + self.bristle_damping(v) * z_dot + self.sigma2 * v) * F_N


class GroundContact(LeafSystem):
    """Compliant ground contact of the two feet of the floating RABBIT plant.

    .. pydrake_system::

        name: GroundContact
        input_ports:
        - plant_state
        output_ports:
        - applied_spatial_force
        - contact_forces

    Input ports:
      - ``plant_state`` (14): positions and velocities of the floating plant.

    State:
      - continuous (2): the LuGre bristle deflections z_b of leg 0's and leg 1's foot, m
        (leg 0 is the plant's "stance" chain, leg 1 its "swing" chain).

    Output ports:
      - ``applied_spatial_force``: a list of two ExternallyAppliedSpatialForce, the ground force
        on each tibia at its foot point, for the plant's input of that name.
      - ``contact_forces`` (4): (F_T0, F_N0, F_T1, F_N1), the tangential (world x) and normal
        (world z) ground force on the foot of leg 0 and of leg 1, N.

    The ground is the plane z = 0; the feet are points at the tibias' lower ends.
    """

    def __init__(self, plant: MultibodyPlant, params: GroundContactParams | None = None):
        super().__init__()
        self.params = params if params is not None else GroundContactParams()
        if not isinstance(self.params, GroundContactParams):
            raise ValueError(f"params must be a GroundContactParams, got {type(self.params).__name__}")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._bodies = [plant.GetBodyByName(name) for name in TIBIAS]
        # The foot: the tibia's lower end, one tibia length below its frame at the knee (both tibias
        # are equally long; the stance chain's foot frame gives the length).
        foot_frame = plant.GetFrameByName("stance_tibia_foot_frame")
        p_foot = foot_frame.GetFixedPoseInBodyFrame().translation()
        self._p_foot = [p_foot.copy(), p_foot.copy()]
        self._memo = None

        n = plant.num_positions() + plant.num_velocities()
        self._z = self.DeclareContinuousState(2)
        self._state = self.DeclareVectorInputPort("plant_state", n)
        deps = {self.xc_ticket(), self._state.ticket()}
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces,
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            "contact_forces", 4, self._calc_contact_forces, prerequisites_of_calc=deps
        )

    def get_plant_state_input_port(self):
        return self._state

    def get_applied_spatial_force_output_port(self):
        return self.GetOutputPort("applied_spatial_force")

    def get_contact_forces_output_port(self):
        return self.GetOutputPort("contact_forces")

    # -------------------------------------------------------------- kinematics
    def foot_kinematics(self, x: np.ndarray) -> np.ndarray:
        """Rows (x, z, x', z') of each foot in the world for plant state x (2 x 4)."""
        plant, ctx = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(ctx, x)
        kin = np.empty((2, 4))
        for i, (body, p) in enumerate(zip(self._bodies, self._p_foot)):
            X = plant.EvalBodyPoseInWorld(ctx, body)
            V = plant.EvalBodySpatialVelocityInWorld(ctx, body)
            p_W = X.multiply(p)
            v_W = V.Shift(X.rotation().multiply(p)).translational()
            kin[i] = (p_W[0], p_W[2], v_W[0], v_W[2])
        return kin

    def forces(self, x: np.ndarray, z_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground forces (F_T, F_N) on each foot (2 x 2) and the bristle rates z_b' (2)."""
        key = np.concatenate([x, z_b])
        if self._memo is not None and np.array_equal(key, self._memo[0]):
            return self._memo[1]  # the derivative and both outputs ask at the same state
        p = self.params
        kin = self.foot_kinematics(x)
        F = np.zeros((2, 2))
        z_dot = np.empty(2)
        for i in range(2):
            _, z, vx, vz = kin[i]
            d = -z
            in_contact = d > 0.0
            z_dot[i] = p.bristle_rate(z_b[i], vx, in_contact)
            if in_contact:
                F_N = p.normal_force(d, -vz)
                F[i] = (p.friction_force(z_b[i], z_dot[i], vx, F_N), F_N)
        self._memo = (key, (F, z_dot))
        return F, z_dot

    def _eval(self, context):
        x = self._state.Eval(context)
        z_b = context.get_continuous_state_vector().CopyToVector()
        return self.forces(x, z_b)

    def DoCalcTimeDerivatives(self, context, derivatives):
        _, z_dot = self._eval(context)
        derivatives.get_mutable_vector().SetFromVector(z_dot)

    def _calc_contact_forces(self, context, output: BasicVector):
        F, _ = self._eval(context)
        output.SetFromVector(F.reshape(-1))

    def _calc_spatial_forces(self, context, output):
        F, _ = self._eval(context)
        forces = []
        for body, p, (F_T, F_N) in zip(self._bodies, self._p_foot, F):
            f = ExternallyAppliedSpatialForce()
            f.body_index = body.index()
            f.p_BoBq_B = p
            f.F_Bq_W = SpatialForce(np.zeros(3), np.array([F_T, 0.0, F_N]))
            forces.append(f)
        output.set_value(forces)


class JointTorques(LeafSystem):
    """Maps the controller's torques (in the current stance leg's coordinates) and a hip force to the
    floating plant's generalized forces.

    .. pydrake_system::

        name: JointTorques
        input_ports:
        - u
        - hip_force
        - stance_leg
        - plant_state
        output_ports:
        - generalized_force

    Input ports:
      - ``u`` (4): torques on (q31, q32, q41, q42) of the reference notes, relative to the current
        stance leg, N m.
      - ``hip_force`` (2): external force (F_x, F_z) on the hips, N; zero when unconnected.
      - ``stance_leg`` (1): 0 or 1, the current stance leg (leg 0 is the plant's "stance" chain).
      - ``plant_state`` (14): the floating plant's state (for the hip Jacobian).

    Output ports:
      - ``generalized_force`` (7): for the plant's ``applied_generalized_force`` input.

    With plant velocities v = T_floating q_e' and q = P q_e[:5] (P = I for leg 0, R for leg 1),
    power balance u . q'[:4] = tau . v gives tau = T_floating^-T [I5; 0] P' B u.
    """

    def __init__(self, plant: MultibodyPlant):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        T = coordinate_map(plant)
        E = np.vstack([np.eye(NQ), np.zeros((2, NQ))])
        T_inv_T = np.linalg.inv(T).T
        self.maps = (T_inv_T @ E @ B, T_inv_T @ E @ R.T @ B)
        self._torso = plant.GetBodyByName("torso").body_frame()
        n = plant.num_positions() + plant.num_velocities()
        self._u = self.DeclareVectorInputPort("u", NU)
        self._hip_force = self.DeclareVectorInputPort("hip_force", 2)
        self._stance = self.DeclareVectorInputPort("stance_leg", 1)
        self._state = self.DeclareVectorInputPort("plant_state", n)
        self.DeclareVectorOutputPort("generalized_force", plant.num_velocities(), self._calc)

    def generalized_force(self, u, stance_leg: int, x=None, hip_force=None) -> np.ndarray:
        tau = self.maps[stance_leg] @ u
        if hip_force is not None and np.any(hip_force):
            plant, ctx = self._plant, self._plant_context
            plant.SetPositions(ctx, x[: plant.num_positions()])
            J = plant.CalcJacobianTranslationalVelocity(
                ctx,
                JacobianWrtVariable.kV,
                self._torso,
                np.zeros(3),
                plant.world_frame(),
                plant.world_frame(),
            )
            tau = tau + J[[0, 2], :].T @ hip_force
        return tau

    def _calc(self, context, output: BasicVector):
        u = self._u.Eval(context)
        leg = int(self._stance.Eval(context)[0])
        if self._hip_force.HasValue(context):
            F = self._hip_force.Eval(context)
            x = self._state.Eval(context) if np.any(F) else None
        else:
            F, x = None, None
        output.SetFromVector(self.generalized_force(u, leg, x, F))


class StanceEstimator(LeafSystem):
    """Tracks the stance leg of the floating robot and expresses its state as the reference notes' (q, q').

    .. pydrake_system::

        name: StanceEstimator
        input_ports:
        - plant_state
        - contact_forces
        output_ports:
        - state
        - step_record
        - stance_force
        - guard
        - stance_leg
        - floating_positions

    Input ports:
      - ``plant_state`` (14): the floating plant's state.
      - ``contact_forces`` (4): (F_T, F_N) on the foot of leg 0, then leg 1 (GroundContact).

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
      - ``state`` (10): (q, q') in the reference notes' coordinates relative to the current
        stance leg (R applied to the plant's angles when leg 1 is in stance).
      - ``step_record`` (19): discrete state group 0.
      - ``stance_force`` (2): (F_T, F_N) on the current stance foot, N.
      - ``guard`` (1): the touchdown witness, max(z_swing, min_step_length - (x_swing -
        x_stance)): the swing foot's world height once it is `min_step_length` ahead.
      - ``stance_leg`` (1): 0 or 1.
      - ``floating_positions`` (7): the floating plant's positions (for animation).

    Stance switches, each an unrestricted update that swaps the stance leg (so the state
    output is relabelled):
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

    Endings (unless `fall_detection=False`), with reasons starting with a `WalkStatus` value:
      - fell: a witness on the hip below `min_hip_height` or the torso tilted beyond
        `max_torso_tilt`;
      - timeout: the same witness, no stance switch within `max_step_time`;
      - stopped, walking backwards: a second switch backwards (onto a foot behind the stance
        foot, which is itself behind the last step's foot): the step could not be completed;
      - stopped, at rest standing: checked every `rest_check_period` seconds, the hip's
        forward speed below `rest_speed` for `rest_time` with the torso within `rest_tilt`
        of upright.
    """

    class Aux:
        """Layout of discrete state group 1."""

        STANCE_LEG, REST_SINCE, T_SWITCH, STEP_FOOT_X, OTHER_SWITCHES = range(5)
        SIZE = 5

    SWITCH_MODES = ("touchdown", "load")

    def __init__(
        self,
        model: RabbitModel,
        plant: MultibodyPlant,
        *,
        switch: str = "touchdown",
        load_hysteresis: float = 0.5,
        min_step_length: float = 0.05,
        min_hip_height: float | None = None,
        max_torso_tilt: float = 1.2,
        max_step_time: float = 3.0,
        rest_speed: float = 0.01,
        rest_time: float = 0.5,
        rest_tilt: float = 0.5,
        rest_check_period: float = 0.02,
        fall_detection: bool = True,
    ):
        super().__init__()
        self.model = model
        p = model.params
        if switch not in self.SWITCH_MODES:
            raise ValueError(f"switch must be one of {self.SWITCH_MODES}, got {switch!r}")
        self.switch = switch
        self.load_hysteresis = _positive("load_hysteresis", load_hysteresis)
        self.limits = WalkLimits(min_step_length, min_hip_height, max_torso_tilt, max_step_time)
        self.min_step_length = self.limits.min_step_length
        self.min_hip_height = self.limits.hip_height_floor(p)
        self.max_torso_tilt = self.limits.max_torso_tilt
        self.max_step_time = self.limits.max_step_time
        self.rest_speed = _positive("rest_speed", rest_speed)
        self.rest_time = _positive("rest_time", rest_time)
        self.rest_tilt = _positive("rest_tilt", rest_tilt)
        self.rest_check_period = _positive("rest_check_period", rest_check_period)
        self._fall_detection = bool(fall_detection)
        self.weight = p.total_mass * p.gravity
        self.nq = plant.num_positions()
        self.T_inv = np.linalg.inv(coordinate_map(plant))
        self._P = (np.eye(NQ), R)

        n = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", n)
        self._forces = self.DeclareVectorInputPort("contact_forces", 4)
        self._record = self.DeclareDiscreteState(StepRecord.SIZE)
        self._aux = self.DeclareDiscreteState(self.initial_aux())
        xd = self.xd_ticket()
        state_deps = {self._state.ticket(), xd}
        self.DeclareVectorOutputPort("state", 2 * NQ, self._calc_state, prerequisites_of_calc=state_deps)
        self.DeclareStateOutputPort("step_record", self._record)
        self.DeclareVectorOutputPort(
            "stance_force", 2, self._calc_stance_force, prerequisites_of_calc={self._forces.ticket(), xd}
        )
        self._guard_port = self.DeclareVectorOutputPort(
            "guard", 1, self._calc_guard, prerequisites_of_calc=state_deps
        )
        self.DeclareVectorOutputPort(
            "stance_leg",
            1,
            lambda context, output: output.SetAtIndex(0, self.stance_leg(context)),
            prerequisites_of_calc={xd},
        )
        self.DeclareVectorOutputPort(
            "floating_positions",
            self.nq,
            self._calc_floating_positions,
            prerequisites_of_calc={self._state.ticket()},
        )
        self._witnesses = [
            self.MakeWitnessFunction(
                "load_transfer",
                WitnessFunctionDirection.kPositiveThenNonPositive,
                self._load_margin,
                UnrestrictedUpdateEvent(self._on_load_transfer),
            )
        ]
        if switch == "touchdown":
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "touchdown",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    self._guard,
                    UnrestrictedUpdateEvent(self._on_touchdown),
                )
            )
        if fall_detection:
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "fall_or_timeout",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    lambda context: float(np.min(self._margins(context))),
                    PublishEvent(self._on_fall),
                )
            )
            self.DeclarePeriodicUnrestrictedUpdateEvent(rest_check_period, 0.0, self._check_rest)

    # Ways a run ends through the fall witness, each with a relative margin that is positive while walking.
    _ENDINGS = (
        (WalkStatus.FELL, "hip below min_hip_height"),
        (WalkStatus.FELL, "torso tilted beyond max_torso_tilt"),
        (WalkStatus.TIMEOUT, "no touchdown or stance switch within max_step_time"),
    )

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

    def split(self, x: np.ndarray, leg: int):
        """(q, q') in leg `leg`'s coordinates, the plant's angles q_p, q_p' (leg 0 in stance), leg 0's foot
        position and velocity."""
        qe = self.T_inv @ x[: self.nq]
        ve = self.T_inv @ x[self.nq :]
        q_p, v_p = qe[:NQ], ve[:NQ]
        P = self._P[leg]
        return P @ q_p, P @ v_p, q_p, v_p, qe[NQ:], ve[NQ:]

    def feet(self, x: np.ndarray, leg: int):
        """World (x, z) of the current stance and swing feet."""
        _, _, q_p, _, foot0, _ = self.split(x, leg)
        foot1 = foot0 + self.model.swing_foot_position(q_p)
        return (foot0, foot1) if leg == 0 else (foot1, foot0)

    def hip(self, x: np.ndarray):
        """World position and velocity of the hip."""
        _, _, q_p, v_p, foot0, dfoot0 = self.split(x, 0)
        return foot0 + self.model.hip_position(q_p), dfoot0 + self.model.hip_jacobian(q_p) @ v_p

    def guard_value(self, x: np.ndarray, leg: int) -> float:
        stance, swing = self.feet(x, leg)
        return max(swing[1], self.min_step_length - (swing[0] - stance[0]))

    def load_margin(self, forces: np.ndarray, leg: int) -> float:
        """(F_N stance - F_N swing) / (m g) + load_hysteresis: the load-transfer witness."""
        F_N = forces[[1, 3]]
        return float((F_N[leg] - F_N[1 - leg]) / self.weight + self.load_hysteresis)

    # ------------------------------------------------------------------ ports
    def _calc_state(self, context, output: BasicVector):
        q, v, *_ = self.split(self._state.Eval(context), self.stance_leg(context))
        output.SetFromVector(np.concatenate([q, v]))

    def _calc_stance_force(self, context, output: BasicVector):
        F = self._forces.Eval(context)
        leg = self.stance_leg(context)
        output.SetFromVector(F[2 * leg : 2 * leg + 2])

    def _guard(self, context) -> float:
        return self.guard_value(self._state.Eval(context), self.stance_leg(context))

    def _calc_guard(self, context, output: BasicVector):
        output.SetAtIndex(0, self._guard(context))

    def _load_margin(self, context) -> float:
        return self.load_margin(self._forces.Eval(context), self.stance_leg(context))

    def _calc_floating_positions(self, context, output: BasicVector):
        output.SetFromVector(self._state.Eval(context)[: self.nq])

    # ----------------------------------------------------------------- events
    def _switch(self, context, state):
        """Swaps the stance leg; writes the step record for a step, else only the stance-foot position."""
        x = self._state.Eval(context)
        leg = self.stance_leg(context)
        t = context.get_time()
        stance, swing = self.feet(x, leg)
        record = context.get_discrete_state(0).CopyToVector()
        new = record.copy()
        new[[StepRecord.FOOT_X, StepRecord.FOOT_Z]] = swing
        aux = context.get_discrete_state(1).CopyToVector()
        L = self.min_step_length
        if self._fall_detection:
            if stance[0] <= aux[self.Aux.STEP_FOOT_X] - L and swing[0] <= stance[0] - L:
                return self._terminate(
                    context, WalkStatus.STOPPED, "walking backwards: the step could not be completed"
                )
        aux[self.Aux.STANCE_LEG] = 1 - leg
        aux[self.Aux.T_SWITCH] = t
        if swing[0] - aux[self.Aux.STEP_FOOT_X] >= L:
            aux[self.Aux.STEP_FOOT_X] = swing[0]
            q, v, *_ = self.split(x, leg)
            new[StepRecord.STEP_COUNT] = record[StepRecord.STEP_COUNT] + 1
            new[StepRecord.T_IMPACT] = t
            new[StepRecord.STEP_LENGTH] = swing[0] - stance[0]
            new[StepRecord.STEP_TIME] = t - record[StepRecord.T_IMPACT]
            new[[StepRecord.IMPULSE_T, StepRecord.IMPULSE_N]] = 0.0
            new[StepRecord.GUARD] = self.guard_value(x, leg)
            new[StepRecord.PRE_IMPACT_STATE] = np.concatenate([q, v])
        else:
            aux[self.Aux.OTHER_SWITCHES] += 1
        discrete = state.get_mutable_discrete_state()
        discrete.get_mutable_vector(0).SetFromVector(new)
        discrete.get_mutable_vector(1).SetFromVector(aux)
        return EventStatus.Succeeded()

    def _on_touchdown(self, context, event, state):
        return self._switch(context, state)

    def _on_load_transfer(self, context, event, state):
        return self._switch(context, state)

    def _margins(self, context) -> np.ndarray:
        """Relative margins of hip height, torso tilt and the time left for the step."""
        x = self._state.Eval(context)
        q, *_ = self.split(x, 0)
        hip, _ = self.hip(x)
        t_switch = context.get_discrete_state(1).GetAtIndex(self.Aux.T_SWITCH)
        return np.array(
            [
                (hip[1] - self.min_hip_height) / self.min_hip_height,
                (self.max_torso_tilt - abs(q[NQ - 1])) / self.max_torso_tilt,
                (t_switch + self.max_step_time - context.get_time()) / self.max_step_time,
            ]
        )

    def _terminate(self, context, status: WalkStatus, text: str):
        return EventStatus.ReachedTermination(
            self, f"{status.value}: {text} at t = {context.get_time():.4f} s"
        )

    def _on_fall(self, context, event):
        status, text = self._ENDINGS[int(np.argmin(self._margins(context)))]
        return self._terminate(context, status, text)

    def at_rest_now(self, x: np.ndarray) -> bool:
        """Hip forward speed below rest_speed, torso within rest_tilt of upright, hip high enough."""
        hip, dhip = self.hip(x)
        q, *_ = self.split(x, 0)
        return bool(
            abs(dhip[0]) < self.rest_speed
            and abs(q[NQ - 1]) < self.rest_tilt
            and hip[1] > self.min_hip_height
        )

    def _check_rest(self, context, state):
        t = context.get_time()
        since = context.get_discrete_state(1).GetAtIndex(self.Aux.REST_SINCE)
        aux = state.get_mutable_discrete_state().get_mutable_vector(1)
        if not self.at_rest_now(self._state.Eval(context)):
            if np.isnan(since):
                return EventStatus.DidNothing()
            aux.SetAtIndex(self.Aux.REST_SINCE, np.nan)
            return EventStatus.Succeeded()
        if np.isnan(since):
            aux.SetAtIndex(self.Aux.REST_SINCE, t)
            return EventStatus.Succeeded()
        if t - since >= self.rest_time - 1e-9:
            return self._terminate(
                context,
                WalkStatus.STOPPED,
                f"at rest standing (hip forward speed below {self.rest_speed:g} m/s "
                f"for {self.rest_time:g} s, torso upright)",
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
        - contact_forces

    Inside: the continuous floating 7-DOF MultibodyPlant (`build_rabbit_plant(params,
    floating=True)`), `GroundContact`, `JointTorques` (u in the current stance leg's
    coordinates and the hip force to generalized forces) and `StanceEstimator` (touchdown,
    stance leg, step record, falls, rest).

    Input ports:
      - ``u`` (4): joint torques on (q31, q32, q41, q42) relative to the current stance leg, N m.
      - ``hip_force`` (2): external force (F_x, F_z) on the hips, N; zero when unconnected.

    Output ports:
      - ``state`` (10): (q, q') of the reference notes relative to the current stance foot.
      - ``step_record`` (19): `StepRecord` layout (the impulse fields are zero).
      - ``stance_force`` (2): ground force (F_T, F_N) on the current stance foot, N.
      - ``floating_positions`` (7): the floating plant's positions (for animation).
      - ``guard`` (1): the touchdown witness value.
      - ``contact_forces`` (4): (F_T, F_N) on the foot of leg 0 and of leg 1 (plant's
        "stance" and "swing" chains), N.

    Continuous state: the plant's 14 positions and velocities and the two bristle states.
    Discrete state: the estimator's step record and `StanceEstimator.Aux` (stance leg, ...).

    A run ends like RabbitPlant's, through witnesses with reasons starting with a
    `WalkStatus` value (fell, timeout), or with `stopped` when the robot walks backwards or,
    new here, comes to rest standing (see `StanceEstimator`).

    `estimator_options` go to `StanceEstimator`: switch ("touchdown" or "load"),
    load_hysteresis, min_step_length, min_hip_height, max_torso_tilt, max_step_time,
    rest_speed, rest_time, rest_tilt, rest_check_period, fall_detection.
    """

    # How `closed_loop.walk` integrates this plant unless told otherwise.
    default_integrator = "rk3"
    default_accuracy = 1e-4

    def __init__(
        self,
        params: RabbitParams | None = None,
        contact: GroundContactParams | None = None,
        **estimator_options,
    ):
        super().__init__()
        self.model = RabbitModel(params)
        self.contact_params = contact if contact is not None else GroundContactParams()
        builder = DiagramBuilder()
        plant = builder.AddNamedSystem("floating_plant", build_rabbit_plant(self.model.params, floating=True))
        ground = builder.AddNamedSystem("ground_contact", GroundContact(plant, self.contact_params))
        torques = builder.AddNamedSystem("joint_torques", JointTorques(plant))
        estimator = builder.AddNamedSystem(
            "stance_estimator", StanceEstimator(self.model, plant, **estimator_options)
        )
        builder.Connect(plant.get_state_output_port(), ground.get_plant_state_input_port())
        builder.Connect(
            ground.get_applied_spatial_force_output_port(), plant.get_applied_spatial_force_input_port()
        )
        builder.Connect(plant.get_state_output_port(), estimator.GetInputPort("plant_state"))
        builder.Connect(ground.get_contact_forces_output_port(), estimator.GetInputPort("contact_forces"))
        builder.Connect(plant.get_state_output_port(), torques.GetInputPort("plant_state"))
        builder.Connect(estimator.GetOutputPort("stance_leg"), torques.GetInputPort("stance_leg"))
        builder.Connect(
            torques.GetOutputPort("generalized_force"), plant.get_applied_generalized_force_input_port()
        )
        builder.ExportInput(torques.GetInputPort("u"), "u")
        builder.ExportInput(torques.GetInputPort("hip_force"), "hip_force")
        for name in ("state", "step_record", "stance_force", "floating_positions", "guard"):
            builder.ExportOutput(estimator.GetOutputPort(name), name)
        builder.ExportOutput(ground.get_contact_forces_output_port(), "contact_forces")
        builder.BuildInto(self)
        self.set_name("compliant_rabbit")
        self.plant = plant
        self.ground = ground
        self.torques = torques
        self.estimator = estimator
        self.T_floating = coordinate_map(plant)
        self.max_step_time = estimator.max_step_time

    # ------------------------------------------------------------------ ports
    def get_contact_forces_output_port(self):
        return self.GetOutputPort("contact_forces")

    # ------------------------------------------------------------ state setup
    def set_state(self, context, q, v, foot=(0.0, 0.0), step_count: int = 0, t_impact: float = 0.0):
        """Sets (q, q') with the plant's leg 0 in stance, its foot at `foot` (world x, z; the ground
        surface is z = 0) and not moving; unloaded bristles; resets the step record.

        `context` is this diagram's own context (`GetMyMutableContextFromRoot` of a root context).
        """
        q = _vector("q", q, NQ)
        v = _vector("v", v, NQ)
        foot = _vector("foot", foot, 2)
        plant_context = self.GetMutableSubsystemContext(self.plant, context)
        self.plant.SetPositions(plant_context, self.T_floating @ np.concatenate([q, foot]))
        self.plant.SetVelocities(plant_context, self.T_floating @ np.concatenate([v, np.zeros(2)]))
        self.GetMutableSubsystemContext(self.ground, context).SetContinuousState(np.zeros(2))
        record = np.zeros(StepRecord.SIZE)
        record[[StepRecord.FOOT_X, StepRecord.FOOT_Z]] = foot
        record[StepRecord.STEP_COUNT] = step_count
        record[StepRecord.T_IMPACT] = t_impact
        estimator_context = self.GetMutableSubsystemContext(self.estimator, context)
        estimator_context.SetDiscreteState(0, record)
        estimator_context.SetDiscreteState(1, StanceEstimator.initial_aux(0, t_impact, foot[0]))

    def stance_leg(self, context) -> int:
        """The current stance leg in this diagram's context (0: the plant's "stance" chain, 1: "swing")."""
        return self.estimator.stance_leg(self.GetSubsystemContext(self.estimator, context))


__all__ = [
    "CompliantRabbit",
    "GroundContact",
    "GroundContactParams",
    "JointTorques",
    "StanceEstimator",
]
