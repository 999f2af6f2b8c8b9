"""Compliant ground: the Hunt-Crossley and LuGre contact law of RABBIT's feet (reference notes, section 8).

Each foot, a point at the lower end of a tibia, touches the ground z = 0 through

- a Hunt-Crossley normal force from the penetration d = max(0, -z_foot):
  F_N = max(0, k d^n + lambda d^n d'),
- LuGre friction with one bristle deflection z_b per foot (Canudas de Wit et al. 1995):
  z_b' = v_t - sigma0 |v_t| z_b / g(v_t),  g(v) = mu_c + (mu_s - mu_c) exp(-(v / v_s)^2),
  F_T = -(sigma0 z_b + sigma1(v_t) z_b' + sigma2 v_t) F_N,  sigma1(v) = sigma1 exp(-(v / v_d)^2)
  (the velocity-faded bristle damping of Olsson et al. 1998).

`GroundContactParams` holds the numbers and the law; `GroundContact` applies it to the feet of
the floating RABBIT plant (the System that integrates it is `compliant.CompliantDynamics`). The
contact's state is the bristle friction s = sigma0 z_b of each foot (dimensionless: the part of
the friction coefficient the bristles hold, |s| <= mu_s) rather than z_b itself. z_b is at most
mu_s / sigma0 = 0.35 mm (3.5 um at mu_s = 0.07), far below what an error-controlled integrator
resolves at accuracy 1e-4 in metres: in metres the bristles escape error control and the
integrator, not the physics, breaks the friction cone (sigma0 |z_b| reached 1.85 mu_s under a
push at mu_s = 0.07). In s the integrator's accuracy is an accuracy of the friction coefficient
itself, whatever mu.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

# Legs of the floating plant: leg 0 is the plant's "stance" chain (its foot is the floating base),
# leg 1 the "swing" chain. Which of them is the current stance leg is the estimator's business.
TIBIAS = ("stance_tibia", "swing_tibia")


def _power(d: float, n: float) -> float:
    """d^n for d >= 0, infinity instead of Python's OverflowError (wild trial states must not raise)."""
    try:
        return d**n
    except OverflowError:
        return math.inf


def _gauss(v: float, scale: float) -> float:
    """exp(-(v / scale)^2), written so that no finite or infinite v raises."""
    r = v / scale
    return math.exp(-(r * r))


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
      RABBIT example uses 0.6); the gait needs at most |F_T| / F_N = 0.19 in single support.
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
      In steady sliding the friction ratio is g(v) + sigma2 v, so a foot sliding faster than
      (mu_s - mu_c) / sigma2 = 1 m/s (a landing foot does, for a few milliseconds) sees more
      than mu_s: that is this viscous term, not a broken friction cone.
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
        """Hunt-Crossley F_N = max(0, k d^n + lambda d^n d') for penetration d and its rate d' (N).

        Zero out of contact (d <= 0); NaN stays NaN, so an integrator rejects such a trial step.
        """
        if d <= 0.0:
            return 0.0
        F = _power(d, self.exponent) * (self.stiffness + self.damping * d_dot)
        return 0.0 if F < 0.0 else F

    def stribeck(self, v: float) -> float:
        """g(v) = mu_c + (mu_s - mu_c) exp(-(v / v_s)^2)."""
        return self.mu_coulomb + (self.mu_static - self.mu_coulomb) * _gauss(v, self.stribeck_velocity)

    def bristle_rate(self, z: float, v: float, in_contact: bool) -> float:
        """z_b' (m/s): LuGre z_b' = v - sigma0 |v| z_b / g(v) in contact, -z_b / release_time out of it."""
        if not in_contact:
            return -z / self.release_time
        return v - self.sigma0 * abs(v) * z / self.stribeck(v)

    def bristle_damping(self, v: float) -> float:
        """sigma1(v) = sigma1 exp(-(v / v_d)^2), s/m."""
        return self.sigma1 * _gauss(v, self.sigma1_velocity)

    def friction_force(self, z: float, z_dot: float, v: float, F_N: float) -> float:
        """F_T = -(sigma0 z_b + sigma1(v_t) z_b' + sigma2 v_t) F_N (N)."""
        return -(self.sigma0 * z + self.bristle_damping(v) * z_dot + self.sigma2 * v) * F_N


class ContactSample:
    """Everything the contact gives at one state (a cache value of `CompliantDynamics`).

    - ``feet`` (2 x 4): world (x, z, x', z') of the foot of leg 0 and of leg 1;
    - ``forces`` (2 x 2): ground force (F_T, F_N) on each foot, N;
    - ``bristle_rates`` (2): s' of each foot's bristle friction s = sigma0 z_b, 1/s;
    - ``generalized_force`` (nv): the ground forces as generalized forces of the floating plant;
    - ``state``: the continuous state it was computed at (plant state, then bristles), ``key``
      its bytes (None before the first), ``state_sum`` the sum of its values (in order).

    The contact keeps feet and forces as Python floats (``values``: the 8 foot values, then
    F_T0, F_N0, F_T1, F_N1) and makes the arrays only when asked: a derivative evaluation needs
    the generalized force and the bristle rates, the ports of the feet and forces are read once
    per integrator step.
    """

    __slots__ = ("values", "bristle_rates", "generalized_force", "state", "state_sum", "key")

    def __init__(self, nv: int):
        self.values = (0.0,) * 12
        self.bristle_rates = (0.0, 0.0)
        self.generalized_force = np.zeros(nv)
        self.state, self.state_sum, self.key = None, 0.0, None

    @property
    def feet(self) -> np.ndarray:
        return np.array(self.values[:8]).reshape(2, 4)

    @property
    def forces(self) -> np.ndarray:
        return np.array(self.values[8:]).reshape(2, 2)


class GroundContact:
    """The contact law at the two feet of the floating RABBIT plant: kinematics, forces, bristle rates.

    The ground is the plane z = 0; the feet are points at the tibias' lower ends. Leg 0 is the
    plant's "stance" chain, whose foot is the floating base, leg 1 its "swing" chain.

    The state of the contact is the bristle friction s = sigma0 z_b of each foot (see the module
    notes); a System that owns it (`compliant.CompliantDynamics`) calls `evaluate` with a scratch
    context of the plant that belongs to its Drake Context, so nothing here is shared between
    Contexts or threads.
    """

    def __init__(self, plant: MultibodyPlant, params: GroundContactParams | None = None):
        self.params = params if params is not None else GroundContactParams()
        if not isinstance(self.params, GroundContactParams):
            raise ValueError(f"params must be a GroundContactParams, got {type(self.params).__name__}")
        self.plant = plant
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._nx = self._nq + self._nv
        # Leg 0's foot is the floating base: its world position and velocity are the prismatic joints'
        # coordinates, and a force there does work only through them.
        foot_x, foot_z = plant.GetJointByName("foot_x"), plant.GetJointByName("foot_z")
        self._base_v = (foot_x.velocity_start(), foot_z.velocity_start())
        # Where leg 0's foot's (x, z, x', z') are in the plant state.
        self._base = (
            foot_x.position_start(),
            foot_z.position_start(),
            self._nq + self._base_v[0],
            self._nq + self._base_v[1],
        )
        # Leg 1's foot: the swing tibia's lower end, one tibia length below its frame at the knee (both
        # tibias are equally long; the stance chain's foot frame gives the length).
        p_foot = plant.GetFrameByName("stance_tibia_foot_frame").GetFixedPoseInBodyFrame().translation()
        self._p_foot = p_foot.reshape(3, 1)
        self._swing_tibia = plant.GetBodyByName(TIBIAS[1]).body_frame()
        self._world = plant.world_frame()

    def evaluate(self, scratch, state: np.ndarray, values: list, out: ContactSample) -> bool:
        """Fills `out` for the continuous state `state` of `compliant.CompliantDynamics` (the plant
        state x, then the bristle frictions s0, s1; `values` is ``state.tolist()``), computing in
        the plant context `scratch`, which it leaves holding x (positions and velocities: the
        forward dynamics of the same state can reuse its kinematics); True. ``out.state`` and
        ``out.state_sum`` become `state` and the sum of its values (``out.key`` is the caller's).

        A non-finite state (a diverged integrator stage; MultibodyPlant refuses non-finite
        positions) gives NaN everywhere, so an error-controlled integrator rejects the step; the
        context is then left alone, and the answer is False.
        """
        nq, nx = self._nq, self._nx
        # One pass over the values for both sums: the finiteness test (plant state, then the
        # bristles' sum) and state_sum, sum(values) by the same left fold.
        x_sum, s0, s1 = sum(values[:nx]), values[nx], values[nx + 1]
        out.state, out.state_sum = state, x_sum + s0 + s1
        if not math.isfinite(x_sum + (s0 + s1)):
            out.values, out.bristle_rates = (math.nan,) * 12, (math.nan, math.nan)
            out.generalized_force = np.full(self._nv, np.nan)
            return False
        plant = self.plant
        plant.SetPositionsAndVelocities(scratch, state[:nx])
        p1 = plant.CalcPointsPositions(scratch, self._swing_tibia, self._p_foot, self._world).tolist()
        J1 = plant.CalcJacobianTranslationalVelocity(
            scratch, JacobianWrtVariable.kV, self._swing_tibia, self._p_foot, self._world, self._world
        )[::2]  # rows x and z
        v1 = (J1 @ state[nq:nx]).tolist()
        ix, iz, ivx, ivz = self._base
        foot0 = (values[ix], values[iz], values[ivx], values[ivz])
        foot1 = (p1[0][0], p1[2][0], v1[0], v1[1])
        F_T0, F_N0, rate0 = self.foot(foot0, s0)
        F_T1, F_N1, rate1 = self.foot(foot1, s1)
        out.values = foot0 + foot1 + (F_T0, F_N0, F_T1, F_N1)
        out.bristle_rates = (rate0, rate1)
        if math.isfinite(F_T0 + F_N0 + F_T1 + F_N1):
            out.generalized_force = self._generalized_force(J1, F_T0, F_N0, F_T1, F_N1)
        else:  # an overflowing force: inf * 0 and inf - inf are NaN, no warning wanted
            with np.errstate(invalid="ignore", over="ignore"):
                out.generalized_force = self._generalized_force(J1, F_T0, F_N0, F_T1, F_N1)
        return True

    def _generalized_force(self, J1: np.ndarray, F_T0: float, F_N0: float, F_T1: float, F_N1: float):
        """J0' F0 + J1' F1: leg 0's foot is the floating base (J0 selects its prismatic joints)."""
        # A foot in the air exerts nothing: no product for it (one of the feet is, most of the time).
        tau = J1.T @ np.array((F_T1, F_N1)) if F_N1 or F_T1 else np.zeros(self._nv)
        jx, jz = self._base_v
        tau[jx] += F_T0
        tau[jz] += F_N0
        return tau

    def foot(self, foot, s: float) -> tuple[float, float, float]:
        """(F_T, F_N, s') of one foot at world (x, z, x', z') with bristle friction s = sigma0 z_b."""
        p = self.params
        _, z, vx, vz = foot
        in_contact = z < 0.0
        z_b = s / p.sigma0
        z_dot = p.bristle_rate(z_b, vx, in_contact)
        if not in_contact:
            return 0.0, 0.0, p.sigma0 * z_dot
        F_N = p.normal_force(-z, -vz)
        return p.friction_force(z_b, z_dot, vx, F_N), F_N, p.sigma0 * z_dot


__all__ = ["ContactSample", "GroundContact", "GroundContactParams", "TIBIAS"]
