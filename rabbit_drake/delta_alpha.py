"""Choosing delta_alpha by optimisation (paper section III, eq. 12, Remark 3), and what each choice gives.

The supervisor walks on alpha + w delta_alpha. With delta_alpha in the
interior columns 2..M-2 (eq. 12), b1 = sum delta_alpha_k^i d rho / d alpha_k^i
and b2 = sum delta_alpha_k^i d vbar / d alpha_k^i (the sums of eq. 22), so the
DC gain of the step map (eq. 17),

    G(delta_alpha) = a21 b1 + (1 - a11) b2 = g . delta_alpha,

is linear in delta_alpha, and so is the change of the feed-forward torque on
the periodic orbit per unit w, tau(delta_alpha) = T delta_alpha (u at the
shifted fixed point zeta*(w), differentiated with AutoDiffXd). The most DC
gain per unit of peak-torque change is therefore a linear programme:

    maximise g . d   subject to   |T d|_inf <= tau_ref,  |d|_inf <= 1,
                                   b1(d) >= m1 > 0, b2(d) >= m2 > 0   (Remark 3, eq. 22),

over the unit directions |d|_inf <= 1 (no coefficient moves more than 1 rad
per unit w), with tau_ref the peak torque change of the paper's
delta_alpha_3^2 = 1. The paper's direction is a feasible point of this
programme, so the optimum has at least its DC gain for the same torque per
unit w. m1, m2 are 5 % of the largest b1, b2 that the same budget allows.
Coefficients resting on a design bound (the straight stance knee of the
shipped gaits) are not moved: either sign of w would push them through it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.solvers import MathematicalProgram, Solve

from .autodiff import split
from .gait_design import coefficient_bounds
from .model import NU, RabbitModel
from .parallel import Workers, check_workers, workers_for
from .speed_band import SpeedBand, speed_band  # noqa: F401 - importable from here as before
from .step_map import linearise, recommend_gains, seeded_zero_dynamics
from .virtual_constraints import Gait, default_delta_alpha, validate_delta_alpha
from .zero_dynamics import ZeroDynamics

BOUND_TOLERANCE = 1e-6  # rad: a coefficient this near a design bound stays where it is
MARGIN_FRACTION = 0.05  # b1, b2 >= this times the largest the torque budget allows (eq. 22 with margin)
NODES = 32


def interior_entries(gait: Gait) -> list[tuple[int, int]]:
    """The (i, k) that delta_alpha may move: columns 2..M-2 (eq. 12; i from 0), except coefficients
    resting on a design bound (a straight knee, say), which either sign of w would push through it."""
    lower, upper = coefficient_bounds(gait.order)
    free = (gait.alpha > lower + BOUND_TOLERANCE) & (gait.alpha < upper - BOUND_TOLERANCE)
    return [(i, k) for i in range(NU) for k in range(2, gait.order - 1) if free[i, k]]


@dataclass(frozen=True)
class StepMapGradients:
    """At the fixed point: d rho / d alpha, d vbar / d alpha over the interior entries (eq. 23), a11, a21,
    and T = d u / d alpha of the feed-forward torque on the periodic orbit (4 x nodes rows)."""

    entries: tuple[tuple[int, int], ...]
    drho: np.ndarray
    dvbar: np.ndarray
    a11: float
    a21: float
    torque: np.ndarray  # (4 * nodes, entries)

    @property
    def dc_gain_gradient(self) -> np.ndarray:
        """g of G = g . delta_alpha: a21 d rho/d alpha + (1 - a11) d vbar/d alpha (eq. 17)."""
        return self.a21 * self.drho + (1 - self.a11) * self.dvbar

    def flat(self, delta_alpha: np.ndarray) -> np.ndarray:
        return np.array([delta_alpha[i, k] for i, k in self.entries])


def step_map_gradients(gait: Gait, model: RabbitModel | None = None) -> StepMapGradients:
    """One AutoDiffXd pass over the interior Bezier coefficients and zeta-."""
    model = model if model is not None else RabbitModel(gait.params)
    zd0 = ZeroDynamics.of(gait, model, nodes=NODES).require_fixed_point(gait.name, "no step map to linearise")
    zeta_star = float(zd0.zeta_star)
    entries = tuple(interior_entries(gait))
    zd, (z,) = seeded_zero_dynamics(gait, model, entries, extra=[zeta_star], nodes=NODES)
    # u on the periodic orbit of alpha: zeta+ = delta^2 zeta*(alpha); no dependence on the seed z.
    u = zd.along_step(zd.delta_zero_sq * zd.zeta_star).u
    _, grad = split(np.concatenate([[zd.rho(z), zd.rate(z)], u.reshape(-1)]))
    n = len(entries)
    return StepMapGradients(
        entries=entries,
        drho=grad[0, :n],
        dvbar=grad[1, :n],
        a11=float(zd0.delta_zero_sq),
        a21=float(grad[1, n]),
        torque=grad[2:, :n],
    )


@dataclass(frozen=True)
class DeltaAlphaFigures:
    """What one delta_alpha gives at a gait's fixed point (all per unit w)."""

    b1: float
    b2: float
    dc_gain: float  # a21 b1 + b2 (1 - a11), eq. (17)
    peak_torque_change: float  # max over the step and the joints of |d u / d w| on the orbit, N m
    satisfies_remark3: bool  # b1 > 0 and b2 > 0 (eq. 22)

    @property
    def dc_gain_per_torque(self) -> float:
        return self.dc_gain / self.peak_torque_change if self.peak_torque_change > 0 else float("inf")


def figures(grads: StepMapGradients, delta_alpha: np.ndarray) -> DeltaAlphaFigures:
    d = grads.flat(delta_alpha)
    b1, b2 = float(grads.drho @ d), float(grads.dvbar @ d)
    return DeltaAlphaFigures(
        b1=b1,
        b2=b2,
        dc_gain=float(grads.dc_gain_gradient @ d),
        peak_torque_change=float(np.abs(grads.torque @ d).max()),
        satisfies_remark3=b1 > 0 and b2 > 0,
    )


def _lp(objective: np.ndarray, grads: StepMapGradients, tau: float, margins=None) -> np.ndarray | None:
    """max objective . d with |T d| <= tau (and b1 >= m1, b2 >= m2); None if infeasible."""
    n = len(grads.entries)
    prog = MathematicalProgram()
    d = prog.NewContinuousVariables(n, "d")
    prog.AddLinearCost(-objective, 0.0, d)
    prog.AddLinearConstraint(
        grads.torque, -tau * np.ones(len(grads.torque)), tau * np.ones(len(grads.torque)), d
    )
    prog.AddBoundingBoxConstraint(-1.0, 1.0, d)  # unit directions: at most 1 rad per unit w
    if margins is not None:
        prog.AddLinearConstraint(grads.drho[None, :], [margins[0]], [np.inf], d)
        prog.AddLinearConstraint(grads.dvbar[None, :], [margins[1]], [np.inf], d)
    result = Solve(prog)
    return result.GetSolution(d) if result.is_success() else None


def optimise_delta_alpha(
    gait: Gait, model: RabbitModel | None = None, grads: StepMapGradients | None = None
) -> np.ndarray:
    """The delta_alpha (4 x (M+1), eq. 12) with the most DC gain per unit of peak-torque change.

    Subject to Remark 3's (22) with margins; scaled to the paper's peak
    torque change per unit w (module docstring). ValueError when no
    direction satisfies (22).
    """
    grads = grads if grads is not None else step_map_gradients(gait, model)
    tau = figures(grads, default_delta_alpha(gait.order)).peak_torque_change
    best_b1 = _lp(grads.drho, grads, tau)
    best_b2 = _lp(grads.dvbar, grads, tau)
    m1 = MARGIN_FRACTION * float(grads.drho @ best_b1) if best_b1 is not None else 0.0
    m2 = MARGIN_FRACTION * float(grads.dvbar @ best_b2) if best_b2 is not None else 0.0
    if not (m1 > 0 and m2 > 0):
        raise ValueError(
            f"gait {gait.name!r}: no delta_alpha in columns 2..M-2 makes both b1 and b2 positive"
        )
    d = _lp(grads.dc_gain_gradient, grads, tau, (m1, m2))
    if d is None:
        raise ValueError(
            f"gait {gait.name!r}: no delta_alpha makes b1 and b2 positive together (Remark 3, eq. 22)"
        )
    delta_alpha = np.zeros((NU, gait.order + 1))
    for (i, k), v in zip(grads.entries, d):
        delta_alpha[i, k] = 0.0 if abs(v) < 1e-12 else v
    return validate_delta_alpha(delta_alpha, gait.order)


# ----------------------------------------------------------------------- speed band
# ----------------------------------------------------------------------- comparison
def experiment_a_response(gait: Gait, gains=None) -> dict:
    """Experiment A (3 N backward hip force and PI from step 2, finite-time stabiliser) on this gait.

    The paper's scenario (`experiments.EXPERIMENTS["A"]`) with the gait (its
    delta_alpha included) and the set-point at the gait's own rate (0.5 m/s
    on experiment A's gait); gains default to the paper's Kp = 5, KI = 2.
    """
    from .experiments import EXPERIMENTS
    from .scenario import run_scenario

    zd = ZeroDynamics.of(gait)
    eta = float(zd.rate(zd.zeta_star))
    scenario = EXPERIMENTS["A"].run_scenario(True, gains).replace(gait=gait, setpoint=repr(eta))
    result = run_scenario(scenario).walk
    rates = result.rates()
    return {
        "Kp": scenario.kp,
        "KI": scenario.ki,
        "setpoint": eta,
        "status": result.status,
        "steps": len(result.steps),
        "steady_rate": result.steady_rate(5),
        "min_rate": float(rates.min()) if len(rates) else float("nan"),
        "max_rate_error_last_10": float(np.abs(rates[-10:] - eta).max()) if len(rates) >= 10 else None,
        "peak_torque": result.peak_torque(),
        "w_range": [float(min(s.w for s in result.steps)), float(max(s.w for s in result.steps))],
        "rates": [float(r) for r in rates],
    }


def describe(gait: Gait, delta_alpha: np.ndarray, grads: StepMapGradients, experiment: bool = True) -> dict:
    """DC gain, speed band, recommended gains and (optionally) experiment A for one delta_alpha."""
    fig = figures(grads, delta_alpha)
    lin = linearise(gait, delta_alpha)
    out = {
        "delta_alpha": delta_alpha.tolist(),
        "b1": fig.b1,
        "b2": fig.b2,
        "dc_gain": fig.dc_gain,
        "peak_torque_change_per_w": fig.peak_torque_change,
        "dc_gain_per_torque": fig.dc_gain_per_torque,
        "satisfies_remark3": fig.satisfies_remark3,
        "speed_band": speed_band(gait, delta_alpha).to_dict(),
        "recommended_gains": recommend_gains(lin),
    }
    if experiment:
        add_experiment_a(gait, [out])
    return out


def _experiment_a_run(job: tuple) -> dict:
    """`experiment_a_response` of one (gait, gains) (a work item for `parallel.Workers`)."""
    gait, gains = job
    return experiment_a_response(gait, gains)


def add_experiment_a(gait: Gait, entries: list[dict], workers: int | Workers = 1) -> None:
    """Adds ``experiment_A`` to each `describe` entry: the gait on the entry's delta_alpha with the
    paper's and with the entry's recommended gains. The walks run on `workers` (`parallel.Workers`,
    or a number of local processes); each is a run of its own, so where it runs changes no number.
    """
    from .supervisor import PiGains

    jobs = []
    for entry in entries:
        rec = entry["recommended_gains"]
        walked = gait.with_delta_alpha(np.array(entry["delta_alpha"]))
        jobs += [(walked, None), (walked, PiGains(rec["Kp"], rec["KI"]))]
    with workers_for(workers) as pool:
        runs = pool.map(_experiment_a_run, jobs)
    for entry, paper, recommended in zip(entries, runs[0::2], runs[1::2]):
        entry["experiment_A"] = {"paper_gains": paper, "recommended_gains": recommended}


def optimised_gait(gait: Gait, comparison: dict) -> Gait:
    """`gait` with the optimised delta_alpha of `comparison` (`compare`), named for it."""
    optimised = [list(row) for row in comparison["optimised"]["delta_alpha"]]
    return gait.with_delta_alpha(optimised, name=f"{gait.name}-optimised-delta-alpha")


def compare(gait: Gait, experiment: bool = True, workers: int | Workers = 1) -> dict:
    """The paper's delta_alpha_3^2 = 1 beside the optimised one, for `analyze --optimise-delta-alpha`
    (its four experiment A walks on `workers`: `add_experiment_a`)."""
    if not isinstance(workers, Workers):
        check_workers(workers)  # before the work
    grads = step_map_gradients(gait)
    optimised = optimise_delta_alpha(gait, grads=grads)
    out = {
        "gait": gait.name,
        "paper": describe(gait, default_delta_alpha(gait.order), grads, experiment=False),
        "optimised": describe(gait, optimised, grads, experiment=False),
    }
    if experiment:
        add_experiment_a(gait, [out["paper"], out["optimised"]], workers)
    return out
