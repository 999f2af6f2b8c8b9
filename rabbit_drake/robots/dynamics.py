"""A Biped's dynamics in its HZD coordinates, from its MultibodyPlant (reference notes, section 3).

Single support, stance foot pinned at the origin:

    D(q) q'' + C(q, q') q' + G(q) = B u                                      (WGK eq. 2)

The plant is not re-rooted at the stance foot: its base floats in the plane and the pinned foot is a
holonomic constraint. With the plant's velocities v_p = E_a a' + E_t t' (angles a, base translations
t), the foot's Jacobian J_f (x, z rows) and R_t = J_f E_t (constant, invertible), the constraint
J_f v_p = 0 gives v_p = J a' with J = (I - E_t R_t^-1 J_f) E_a, and J_f v_p' + J_f' v_p = 0 gives
v_p' = J a'' - E_t R_t^-1 (J_f' v_p). Projecting M v_p' + C_p(v_p) = tau_g + B_p u + J_f' F with J'
(which annihilates the contact force) and changing to q = T a + offset (a' = T^-1 q'):

    D = Jq' M Jq,   C q' = Jq' (C_p(v_p) - M E_t R_t^-1 J_f' v_p),   G = -Jq' tau_g,   Jq = J T^-1

The impact uses the extended coordinates q_e = (q, stance foot x, z), v_p = [Jq, E_t R_t^-1] q_e'
(reference notes, section 3; WGK eq. 4): D_e from the same congruence, E2 the swing foot's Jacobian.

Every method takes float arrays or object arrays of AutoDiffXd and returns the same kind.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from ..autodiff import as_autodiff, is_autodiff, matmul
from ..impact import ImpactResult, impact_is_valid, impact_map_of
from .structure import PlanarStructure, planar_structure

if TYPE_CHECKING:
    from .biped import Biped


def _rows_xz(x):
    return x[[0, 2]]


class _Scratch:
    """A plant of one scalar type, a context of it and the feet's frames."""

    def __init__(self, plant: MultibodyPlant, biped: Biped):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.world = plant.world_frame()
        self.feet = [
            (plant.GetBodyByName(f.link).body_frame(), np.asarray(f.offset, dtype=float).reshape(3, 1))
            for f in biped.feet
        ]

    def point(self, foot: int) -> np.ndarray:
        frame, p = self.feet[foot]
        return _rows_xz(self.plant.CalcPointsPositions(self.context, frame, p, self.world)[:, 0])

    def jacobian(self, foot: int) -> np.ndarray:
        frame, p = self.feet[foot]
        J = self.plant.CalcJacobianTranslationalVelocity(
            self.context, JacobianWrtVariable.kV, frame, p, self.world, self.world
        )
        return _rows_xz(J)

    def bias_acceleration(self, foot: int) -> np.ndarray:
        frame, p = self.feet[foot]
        a = self.plant.CalcBiasTranslationalAcceleration(
            self.context, JacobianWrtVariable.kV, frame, p, self.world, self.world
        )
        return _rows_xz(a[:, 0])


class BipedModel:
    """D(q), C(q, q'), G(q), the impact map and kinematics of a `Biped` in its coordinates q.

    Built from the Biped's MultibodyPlant (float and AutoDiffXd); one BipedModel keeps scratch
    contexts, so it must not be used from two threads at once (make another with `biped.model()`).
    Conventions: q = T (plant angles) + offset; the stance foot (feet[0]) is at the origin; x forward,
    z up; G = dV/dq; C is the Christoffel-symbol matrix (see `coriolis`); angular momenta are about
    the world's +y axis (clockwise positive seen with x to the right and z up).
    """

    def __init__(
        self, biped: Biped, plant: MultibodyPlant | None = None, structure: PlanarStructure | None = None
    ):
        self.biped = biped
        self.plant = plant if plant is not None else biped.build_plant()
        self.structure = structure if structure is not None else planar_structure(self.plant, biped.name)
        st = self.structure
        if st.angles != biped.coordinates.angles:
            raise ValueError(f"the plant's angles {st.angles} are not the Biped's {biped.coordinates.angles}")
        self.n = biped.n
        self.m = biped.m
        self.T = biped.T
        self.offset = biped.offset
        self.T_inv = np.linalg.inv(self.T)
        self.S = biped.S
        self.B = biped.B
        nv = self.plant.num_velocities()
        self._nv = nv
        self._angle_idx = list(st.angle_indices)
        self._trans_idx = list(st.translations)
        E_a = np.zeros((nv, self.n))
        E_a[self._angle_idx, :] = np.eye(self.n)
        E_t = np.zeros((nv, 2))
        E_t[self._trans_idx, :] = np.eye(2)
        self._EaT = E_a @ self.T_inv  # plant velocities per q' with the base fixed
        self._scratch = {float: _Scratch(self.plant, biped)}
        s = self._scratch[float]
        R_t = s.jacobian(0) @ E_t  # the stance foot's velocity per base translation rate: constant
        if abs(np.linalg.det(R_t)) < 1e-9:
            raise ValueError("the base's translations do not move the stance foot in the plane")
        self._R_t_inv = np.linalg.inv(R_t)
        self._EtR = E_t @ self._R_t_inv

    def _s(self, ad: bool) -> _Scratch:
        key = object if ad else float
        if key not in self._scratch:
            self._scratch[key] = _Scratch(self.plant.ToAutoDiffXd(), self.biped)
        return self._scratch[key]

    # ------------------------------------------------------------- the pinned state
    def _pin(self, q: np.ndarray, v: np.ndarray | None = None) -> tuple[_Scratch, np.ndarray]:
        """Sets the plant to (q, q') with the stance foot at the origin; returns it and Jq (nv x n)."""
        q = np.asarray(q)
        if q.shape != (self.n,):
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        ad = is_autodiff(q) or (v is not None and is_autodiff(v))
        s = self._s(ad)
        a = matmul(self.T_inv, q - self.offset)
        x = np.zeros(self._nv, dtype=object if ad else float)
        x[self._angle_idx] = a

        def set_positions(y):
            s.plant.SetPositions(s.context, as_autodiff(y) if ad else y)

        set_positions(x)
        x[self._trans_idx] = -matmul(self._R_t_inv, s.point(0))  # the base moved so the foot is at 0
        set_positions(x)
        Jq = self._EaT - matmul(self._EtR, matmul(s.jacobian(0), self._EaT))
        if v is not None:
            v = np.asarray(v)
            if v.shape != (self.n,):
                raise ValueError(f"v must have shape ({self.n},), got {v.shape}")
            vp = matmul(Jq, v)
            s.plant.SetVelocities(s.context, as_autodiff(vp) if ad else vp)
        return s, Jq

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """D(q), n x n, symmetric positive definite."""
        s, Jq = self._pin(q)
        return matmul(matmul(Jq.T, s.plant.CalcMassMatrix(s.context)), Jq)

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q') q': the Coriolis and centrifugal terms (zero gravity, zero acceleration)."""
        s, Jq = self._pin(q, v)
        M = s.plant.CalcMassMatrix(s.context)
        Cp = s.plant.CalcBiasTerm(s.context)
        constraint = matmul(M, matmul(self._EtR, s.bias_acceleration(0)))
        return matmul(Jq.T, Cp - constraint)

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q'), n x n, the Christoffel-symbol matrix C_ij = sum_k Gamma_ijk q'_k with
        Gamma_ijk = (dD_ij/dq_k + dD_ik/dq_j - dD_jk/dq_i) / 2 (the book's eq. 3.8; Spong's form), so that
        C(q, q') q' = `bias(q, q')` and D' - 2 C is skew-symmetric.

        The bias b(q, q') = Gamma(q)(q', q') is quadratic in q', so C e_j = Gamma(e_j, q') =
        (b(q, q' + e_j) - b(q, q' - e_j)) / 4 exactly (up to rounding): 2n bias evaluations.
        """
        v = np.asarray(v)
        E = np.eye(self.n)
        return np.column_stack(
            [(self.bias(q, v + E[j]) - self.bias(q, v - E[j])) / 4.0 for j in range(self.n)]
        )

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) = dV/dq."""
        s, Jq = self._pin(q)
        return -matmul(Jq.T, s.plant.CalcGravityGeneralizedForces(s.context))

    def dynamics_terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """D(q) and C(q, q') q' + G(q) from one plant update."""
        s, Jq = self._pin(q, v)
        plant, ctx = s.plant, s.context
        M = plant.CalcMassMatrix(ctx)
        h = plant.CalcBiasTerm(ctx) - matmul(M, matmul(self._EtR, s.bias_acceleration(0)))
        h = h - plant.CalcGravityGeneralizedForces(ctx)
        return matmul(matmul(Jq.T, M), Jq), matmul(Jq.T, h)

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """q'' = D^-1 (B u - C q' - G) (u = 0 when None), float states."""
        D, h = self.dynamics_terms(q, v)
        rhs = -h if u is None else self.B @ np.asarray(u) - h
        return np.linalg.solve(D, rhs)

    # ------------------------------------------------------------------- impact
    def extended_terms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """D_e ((n+2) x (n+2)) and the swing foot's Jacobian E2 (2 x (n+2)) in q_e = (q, stance foot)."""
        s, Jq = self._pin(q)
        Je = np.hstack([Jq, self._EtR.astype(Jq.dtype)])
        De = matmul(matmul(Je.T, s.plant.CalcMassMatrix(s.context)), Je)
        return De, matmul(s.jacobian(1), Je)

    def swap(self, q: np.ndarray) -> np.ndarray:
        """q+ = S (q- - offset) + offset: the legs exchange their roles (the relabelling of WGK eq. 4)."""
        return matmul(self.S, np.asarray(q) - self.offset) + self.offset

    def impact(self, q: np.ndarray, v: np.ndarray) -> ImpactResult:
        """Rigid impact of the swing foot with the ground (WGK eq. 4, reference notes section 3).

        Returns q_plus = swap(q), v_plus = S (q'+ of the extended model), impulse = (F_T, F_N) on the
        new stance foot (N s), valid (F_N > 0, inside the Biped's friction cone, the old stance foot
        leaving the ground) and liftoff_velocity (the old stance foot's vertical velocity after).
        """
        q = np.asarray(q)
        v = np.asarray(v)
        De, E2 = self.extended_terms(q)
        sol = impact_map_of(De, E2, is_autodiff(q)) @ v
        n = self.n
        ve_plus, impulse, liftoff = sol[: n + 2], sol[n + 2 :], sol[n + 1]
        valid = impact_is_valid(impulse, liftoff, self.biped.friction)
        return ImpactResult(self.swap(q), matmul(self.S, ve_plus[:n]), impulse, valid, liftoff)

    # --------------------------------------------------------------- kinematics
    def swing_foot_position(self, q: np.ndarray) -> np.ndarray:
        """(p2h, p2v): the swing foot, stance foot at the origin."""
        s, _ = self._pin(q)
        return s.point(1)

    def swing_foot_jacobian(self, q: np.ndarray) -> np.ndarray:
        """d(p2h, p2v)/dq, 2 x n."""
        s, Jq = self._pin(q)
        return matmul(s.jacobian(1), Jq)

    def com_position(self, q: np.ndarray) -> np.ndarray:
        s, _ = self._pin(q)
        return _rows_xz(s.plant.CalcCenterOfMassPositionInWorld(s.context))

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        s, _ = self._pin(q, v)
        return s.plant.CalcKineticEnergy(s.context)

    def potential_energy(self, q: np.ndarray) -> float:
        """V(q), zero at the stance foot's height."""
        s, _ = self._pin(q)
        return s.plant.CalcPotentialEnergy(s.context)

    def angular_momentum_about(self, q: np.ndarray, v: np.ndarray, point: Sequence[float]) -> float:
        """The angular momentum about a world point (x, z), about +y; stance foot at the origin."""
        s, _ = self._pin(q, v)
        p = np.array([point[0], 0.0, point[1]])
        return s.plant.CalcSpatialMomentumInWorldAboutPoint(s.context, p).rotational()[1]

    def plant_state(
        self, q: np.ndarray, v: np.ndarray | None = None, stance_foot: Sequence[float] = (0.0, 0.0)
    ) -> np.ndarray:
        """The plant's positions (and velocities, if v is given) for q (float) with the stance foot at
        `stance_foot`: what a visualiser or a full-order plant is given."""
        s, Jq = self._pin(np.asarray(q, dtype=float), None if v is None else np.asarray(v, dtype=float))
        x = s.plant.GetPositions(s.context) + self._EtR @ np.asarray(stance_foot, dtype=float)
        return x if v is None else np.concatenate([x, Jq @ np.asarray(v, dtype=float)])
