"""The rigid impact map Delta with leg relabelling (reference notes, section 3; paper eq. 1)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.math import inv

from .autodiff import is_autodiff, value
from .model import NQ, R, RabbitModel
from .params import RABBIT_FRICTION


class ImpactResult(NamedTuple):
    """Rigid heel strike (reference notes, section 3).

    q_plus, v_plus: relabelled post-impact state; impulse: (F_T, F_N) on the
    new stance foot (N s); valid: F_N > 0, inside the friction cone, and the
    old stance foot lifts off (liftoff_velocity, its vertical velocity after
    the impact, > 0).
    """

    q_plus: np.ndarray
    v_plus: np.ndarray
    impulse: np.ndarray
    valid: bool
    liftoff_velocity: float

    def violations(self, friction_coefficient: float) -> list[str]:
        """Which of the conditions of a valid impact fail, in words (empty when valid)."""
        F_T, F_N = (float(value(f)) for f in self.impulse)
        lo = float(value(self.liftoff_velocity))
        mu = friction_coefficient
        return [
            text
            for bad, text in (
                (F_N <= 0, "the ground would have to pull (F_N <= 0)"),
                (
                    F_N > 0 and abs(F_T) > mu * F_N,
                    f"|F_T| / F_N = {abs(F_T) / max(F_N, 1e-12):.3f} > mu = {mu:g}",
                ),
                (lo <= 0, "the old stance foot does not lift off"),
            )
            if bad
        ]


def impact_map_of(De, E2, ad: bool):
    """The linear map q'- -> (q_e'+, F) of the impact from D_e ((n+2) x (n+2), q_e = (q, stance foot x,
    z)) and the swing foot's Jacobian E2 (2 x (n+2)), as an ((n+4) x n) matrix, for any n.

    Solves [D_e -E2'; E2 0] [q_e'+; F] = [D_e q_e'-; 0] with q_e'- = (q'-, 0, 0):
    the swing foot stops and the rest of the robot conserves momentum.
    """
    n = De.shape[0] - 2
    A = np.zeros((n + 4, n + 4), dtype=object if ad else float)
    A[: n + 2, : n + 2] = De
    A[: n + 2, n + 2 :] = -E2.T
    A[n + 2 :, : n + 2] = E2
    rhs = np.zeros((n + 4, n), dtype=A.dtype)
    rhs[: n + 2, :] = De[:, :n]
    if ad:
        return inv(A) @ rhs
    return np.linalg.solve(A, rhs)


def impact_velocity_map(model: RabbitModel, q_minus):
    """The linear map q'- -> (q_e'+, F) of RABBIT's impact, as a (9 x 5) matrix (`impact_map_of`)."""
    De, E2 = model.floating_terms(q_minus)
    return impact_map_of(De, E2, is_autodiff(q_minus))


def impact_is_valid(impulse, liftoff, friction_coefficient: float) -> bool:
    """F_N > 0, |F_T| <= mu F_N and the old stance foot lifts off (liftoff velocity > 0)."""
    F_T, F_N = impulse
    fn, ft, lo = float(value(F_N)), float(value(F_T)), float(value(liftoff))
    return bool(fn > 0 and abs(ft) <= friction_coefficient * fn and lo > 0)


def rigid_impact(model: RabbitModel, q, v, friction_coefficient: float = RABBIT_FRICTION) -> ImpactResult:
    """Delta(q-, q'-): relabelled post-impact state, impulse and validity."""
    q = np.asarray(q)
    v = np.asarray(v)
    sol = impact_velocity_map(model, q) @ v
    ve_plus = sol[: NQ + 2]
    impulse = sol[NQ + 2 :]
    liftoff = ve_plus[NQ + 1]  # vertical velocity of the old stance foot
    valid = impact_is_valid(impulse, liftoff, friction_coefficient)
    return ImpactResult(R @ q, R @ ve_plus[:NQ], impulse, valid, liftoff)
