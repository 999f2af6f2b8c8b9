"""Per-step figures of a run: peak torque, smallest normal force and largest friction ratio over each step.

The closed loop logs the state, the accelerations, the torques and the stance force at the end
of every integrator step. Those samples are some 20 ms apart, so a peak between them would be
missed. Between two samples the state is, to the integrator's accuracy, the cubic Hermite
interpolant of the samples and their time derivatives; each extremum is refined on it around
the best sample by evaluating the closed loop's own functions (the controller's law and the
plant's ground reaction) at `REFINE_POINTS` interior times of both neighbouring intervals, then
at the vertex of the parabola through the best three of those evenly spaced values.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .model import NQ

REFINE_POINTS = 7

# evaluate(x, t, u_held, force=True) -> (u, stance force (F_T, F_N), q''), at state x at time t during
# the step; u_held is the torque held by a sampled-data controller over the interval (None: the law
# decides); with force=False only u is needed (the force and q'' may be None).
Evaluate = Callable[..., tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]


@dataclass(frozen=True)
class StepSamples:
    """The samples of one step: times, states (q, q'), accelerations q'', torques and stance forces.

    Columns are samples in time order; the first is the state the step starts from.
    """

    t: np.ndarray
    x: np.ndarray  # 10 x n
    qdd: np.ndarray  # 5 x n
    u: np.ndarray  # 4 x n
    force: np.ndarray  # 2 x n


@dataclass(frozen=True)
class StepFigures:
    peak_torque: float
    min_normal_force: float
    max_friction_ratio: float


def hermite(t0: float, t1: float, x0, d0, x1, d1, tau: np.ndarray) -> np.ndarray:
    """The cubic Hermite interpolant of (x0, x0') and (x1, x1') at fractions tau of [t0, t1] (columns)."""
    h = t1 - t0
    tau = np.asarray(tau)[None, :]
    h00 = 2 * tau**3 - 3 * tau**2 + 1
    h10 = tau**3 - 2 * tau**2 + tau
    h01 = -2 * tau**3 + 3 * tau**2
    h11 = tau**3 - tau**2
    return h00 * x0[:, None] + h10 * h * d0[:, None] + h01 * x1[:, None] + h11 * h * d1[:, None]


def _quantities(u: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Rows: max |u_i|, -F_N and the friction ratio (-inf where F_N <= 0): each to be maximised."""
    F_T, F_N = force
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(F_N > 0, np.abs(F_T) / F_N, -np.inf)
    return np.vstack([np.abs(u).max(axis=0), -F_N, ratio])


def _vertex(values: np.ndarray) -> float:
    """The best of evenly spaced values, refined by the parabola through it and its neighbours."""
    j = int(np.argmax(values))
    best = float(values[j])
    if 0 < j < len(values) - 1 and np.all(np.isfinite(values[j - 1 : j + 2])):
        f0, f1, f2 = values[j - 1 : j + 2]
        curvature = f0 - 2 * f1 + f2
        if curvature < 0:
            best = max(best, float(f1 - (f2 - f0) ** 2 / (8 * curvature)))
    return best


def step_figures(samples: StepSamples, evaluate: Evaluate | None = None, held: bool = False) -> StepFigures:
    """The extrema over one step; refined on the interpolated state when `evaluate` is given.

    `held`: the torques are held between samples (a sampled-data controller); the interval's
    torque is then the one logged at its right end (a logger records the torque of the
    integrator step that ends there), and the peak torque is the largest sample.
    """
    q = _quantities(samples.u, samples.force)
    n = samples.t.size
    best = np.max(q, axis=1)
    if evaluate is not None and n >= 2:
        xdot = np.vstack([samples.x[NQ:], samples.qdd])
        tau = np.linspace(0.0, 1.0, REFINE_POINTS + 2)
        # The intervals each row refines, around its best sample; one evaluation per interval, shared
        # by the rows, and the stance force only where a force row needs it.
        refine = []
        for row in range(3):
            if (held and row == 0) or not np.isfinite(best[row]):
                continue
            j = int(np.argmax(q[row]))
            for a in (j - 1, j):
                if 0 <= a and a + 1 < n and samples.t[a + 1] > samples.t[a]:
                    refine.append((row, a))
        needs_force = {}
        for row, a in refine:
            needs_force[a] = needs_force.get(a, False) or row > 0
        interior = {}  # interval -> the rows' quantities at its interior points
        for a, force in needs_force.items():
            xs = hermite(
                samples.t[a],
                samples.t[a + 1],
                samples.x[:, a],
                xdot[:, a],
                samples.x[:, a + 1],
                xdot[:, a + 1],
                tau[1:-1],
            )
            times = samples.t[a] + tau[1:-1] * (samples.t[a + 1] - samples.t[a])
            inner = [
                evaluate(xs[:, m], times[m], samples.u[:, a + 1] if held else None, force=force)
                for m in range(xs.shape[1])
            ]
            u_in = np.column_stack([r[0] for r in inner])
            f_in = np.column_stack([r[1] for r in inner]) if force else np.zeros((2, len(inner)))
            interior[a] = _quantities(u_in, f_in)  # without the force, only the torque row is meant
        for row, a in refine:
            segment = np.concatenate([[q[row, a]], interior[a][row], [q[row, a + 1]]])
            best[row] = max(best[row], _vertex(segment))
    ratio = best[2]
    return StepFigures(float(best[0]), float(-best[1]), float(ratio) if np.isfinite(ratio) else float("nan"))


__all__ = ["StepFigures", "StepSamples", "hermite", "step_figures"]
