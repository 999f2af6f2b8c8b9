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


def impact_velocity_map(model: RabbitModel, q_minus):
    """The linear map q'- -> (q_e'+, F) of the impact, as a (9 x 5) matrix.

    Solves [D_e -E2'; E2 0] [q_e'+; F] = [D_e q_e'-; 0] with q_e'- = (q'-, 0, 0):
    the swing foot stops and the rest of the robot conserves momentum.
    """
    De, E2 = model.floating_terms(q_minus)
    ad = is_autodiff(q_minus)
    A = np.zeros((NQ + 4, NQ + 4), dtype=object if ad else float)
    A[: NQ + 2, : NQ + 2] = De
    A[: NQ + 2, NQ + 2 :] = -E2.T
    A[NQ + 2 :, : NQ + 2] = E2
    rhs = np.zeros((NQ + 4, NQ), dtype=A.dtype)
    rhs[: NQ + 2, :] = De[:, :NQ]
    if ad:
        return inv(A) @ rhs
    return np.linalg.solve(A, rhs)


def rigid_impact(model: RabbitModel, q, v, friction_coefficient: float = RABBIT_FRICTION) -> ImpactResult:
    """Delta(q-, q'-): relabelled post-impact state, impulse and validity."""
    q = np.asarray(q)
    v = np.asarray(v)
    sol = impact_velocity_map(model, q) @ v
    ve_plus = sol[: NQ + 2]
    impulse = sol[NQ + 2 :]
    liftoff = ve_plus[NQ + 1]  # vertical velocity of the old stance foot
    F_T, F_N = impulse
    fn, ft, lo = float(value(F_N)), float(value(F_T)), float(value(liftoff))
    valid = bool(fn > 0 and abs(ft) <= friction_coefficient * fn and lo > 0)
    return ImpactResult(R @ q, R @ ve_plus[:NQ], impulse, valid, liftoff)
