"""How a gait's periodic orbit moves with the robot's parameters: its rate and its dominant Floquet
multiplier, for every mass, inertia, centre of mass and the leg links' length (`params.MODEL_PARAMETERS`).

Two questions, two answers:

- **the robot changed and correctly modelled**: plant and controller's model alike, and the gait
  re-completed for the new model by impact invariance (eqs. 9-10: alpha_0, alpha_1, theta+ and
  theta- follow from the free coefficients alpha_2..alpha_M, which stay; `Gait.from_free`). Z stays
  invariant, so the orbit lies on it and its rate and its multiplier delta_zero^2 are functions of the
  zero dynamics alone: differentiated by AutoDiffXd through the MultibodyPlant's parameters
  (`RabbitModel.with_parameter_gradients`), `complete_alpha` and `ZeroDynamics` on the converged nodes.
- **the plant alone changed** (model mismatch, as in experiment B): the controller keeps the design
  model and the gait, Z is no longer invariant and the full-order fixed point xi* moves:
  dxi*/dp = (I - J)^-1 dP/dp, with J = dP/dxi and dP/dp from one variational step with parameter
  columns (`floquet.step_derivatives`: df/dp of the plant's dynamics, its impact and its guard), and
  d(rate)/dp = drate/dxi dxi*/dp + drate/dp. The dominant multiplier lambda moves by the eigenvalue
  perturbation formula dlambda/dp = w' (dJ/dp) v / (w' v), dJ/dp = sum_k dJ/dxi_k dxi*_k/dp + dJ/dp
  (v, w: right and left eigenvectors). Its second derivatives of P come from a central difference of
  exact first derivatives along v: w' [dP/dxi, dP/dp] at xi* + h v and xi* - h v is, over 2 h, the
  gradient of w' J v in (xi, p) (the Hessian of w' P is symmetric), so two variational steps give
  the whole row; its error is O(h^2) plus the integration's over h, about 2e-7 relative (`MISMATCH_STEP`).

The exact b1 and b2 of eqs. (15)-(16) come from the same variational step, with a column for the
controller's w: the full-order map's d zeta-/dw and d rate/dw at the fixed point (equal to the zero
dynamics' `step_map.linearise`, since delta_alpha leaves S cap Z alone, eq. 12).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg

from . import autodiff
from .floquet import ACCURACY, NXI, FloquetMultipliers, fixed_point, multipliers_of, step_derivatives
from .model import RabbitModel
from .parallel import Workers, workers_for
from .params import MODEL_PARAMETERS
from .virtual_constraints import Gait, complete_alpha
from .zero_dynamics import ZeroDynamics

# h along the unit right eigenvector v on S, for the mismatch multiplier. Measured on wgk2003-0.50 against
# h = 3e-4 at accuracy 1e-10: within 1.3e-7 relative at the default accuracy 1e-7 (1.1e-6 with h = 1e-3,
# 5.2e-6 with 3e-3: the O(h^2) term; the integration's error over h grows below 3e-4).
MISMATCH_STEP = 3e-4


@dataclass(frozen=True)
class ParameterSensitivity:
    """One robot parameter's derivatives (per kg, kg m^2 or m): of the fixed point's rate (m/s) and of
    the dominant Floquet multiplier, with the robot changed and correctly modelled (`modelled_*`) and
    with the plant alone changed (`mismatch_*`)."""

    parameter: str
    value: float
    modelled_rate: float
    modelled_multiplier: float
    mismatch_rate: float
    mismatch_multiplier: float

    def per_percent(self) -> dict:
        """The four changes for a +1 % change of the parameter (0.01 value d/dp)."""
        return {
            name: 0.01 * self.value * getattr(self, name)
            for name in ("modelled_rate", "modelled_multiplier", "mismatch_rate", "mismatch_multiplier")
        }

    def to_dict(self) -> dict:
        return {**asdict(self), "per_percent": self.per_percent()}


@dataclass(frozen=True)
class ParameterSensitivities:
    """The table for a gait, at its periodic orbit (rate in m/s, the zero dynamics' delta_zero^2), with
    the full-order map's exact b1, b2 beside the zero dynamics' (eqs. 15-16)."""

    gait: str
    rate: float
    delta_zero_sq: float
    entries: tuple[ParameterSensitivity, ...]
    b1: float
    b2: float
    b1_zero_dynamics: float
    b2_zero_dynamics: float
    floquet: FloquetMultipliers  # of the same variational step
    mismatch_step: float

    def entry(self, parameter: str) -> ParameterSensitivity:
        return next(e for e in self.entries if e.parameter == parameter)

    def table(self) -> str:
        """The table as Markdown (`table_text`)."""
        return table_text(self.to_dict())

    def to_dict(self) -> dict:
        return {
            "gait": self.gait,
            "rate": self.rate,
            "delta_zero_sq": self.delta_zero_sq,
            "entries": [e.to_dict() for e in self.entries],
            "b1": {"full_order": self.b1, "zero_dynamics": self.b1_zero_dynamics},
            "b2": {"full_order": self.b2, "zero_dynamics": self.b2_zero_dynamics},
            "methods": {
                "modelled": "AutoDiffXd through the zero dynamics on the re-completed gait (exact)",
                "mismatch_rate": "(I - J)^-1 dP/dp from the variational equations (exact)",
                "mismatch_multiplier": (
                    "eigenvalue perturbation w' dJ v / (w' v), dJ from a central difference of exact "
                    f"derivatives along v (h = {self.mismatch_step:g})"
                ),
            },
        }


def table_text(data: dict) -> str:
    """A table of `ParameterSensitivities.to_dict()` (what `analyze --json` prints) as Markdown: each
    parameter's value and the changes of the rate (m/s) and of the dominant multiplier for a +1 % change
    of it, modelled and plant alone."""
    lines = [
        f"{data['gait']}: rate {data['rate']:.6f} m/s, dominant multiplier delta_zero^2 = "
        f"{data['delta_zero_sq']:.7f}; the changes for +1 % of each parameter",
        "",
        "| parameter | value | rate, modelled (m/s) | delta_zero^2, modelled | rate, plant alone (m/s) "
        "| multiplier, plant alone |",
        "|---|---|---|---|---|---|",
    ]
    for e in data["entries"]:
        d = e["per_percent"]
        changes = (
            d[k] for k in ("modelled_rate", "modelled_multiplier", "mismatch_rate", "mismatch_multiplier")
        )
        lines.append(
            f"| {e['parameter']} | {e['value']:g} | " + " | ".join(f"{c:+.3e}" for c in changes) + " |"
        )
    return "\n".join(lines)


def modelled_sensitivities(
    gait: Gait, parameters: tuple[str, ...] = MODEL_PARAMETERS, nodes: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """d(rate*)/dp and d(delta_zero^2)/dp for the robot changed and correctly modelled (module docstring),
    one entry per parameter; `nodes` None: those of `orbit.converged_zero_dynamics`."""
    if nodes is None:
        _, zd = fixed_point(gait)
        nodes = len(zd.s) - 1
    seeds = np.eye(len(parameters))
    model = RabbitModel(gait.params).with_parameter_gradients(
        {name: seeds[j] for j, name in enumerate(parameters)}
    )
    alpha, theta_plus, theta_minus = complete_alpha(model, autodiff.as_autodiff(gait.alpha[:, 2:]))
    zd = ZeroDynamics(model, alpha, theta_plus, theta_minus, nodes)
    _, grad = autodiff.split(np.array([zd.rate(zd.zeta_star), zd.delta_zero_sq]))
    return grad[0], grad[1]


def _left_row(item) -> np.ndarray:
    """w' [dP/dxi, dP/dp] at a point xi of S: a work item of plain data, (gait, xi, parameters,
    accuracy, w), for a module-level function (what a pool's workers can be given)."""
    gait, xi, parameters, accuracy, w = item
    return w @ step_derivatives(gait, xi, parameters=parameters, accuracy=accuracy).dxi_next


def parameter_sensitivities(
    gait: Gait,
    *,
    parameters: tuple[str, ...] = MODEL_PARAMETERS,
    workers: int | Workers = 1,
    accuracy: float = ACCURACY,
    mismatch_step: float = MISMATCH_STEP,
) -> ParameterSensitivities:
    """The table of the module docstring at the gait's fixed point under the PD stabiliser. Three
    variational steps: one with the parameters' and w's columns, then two at xi* +- h v (on `workers`:
    `parallel.Workers`, or a number of local processes); a ValueError for a gait without a periodic
    orbit."""
    from .step_map import linearise

    xi_star, zd = fixed_point(gait)
    n = len(parameters)
    step = step_derivatives(gait, xi_star, parameters=parameters, w_column=True, accuracy=accuracy)
    J = step.jacobian
    p_columns = slice(NXI, NXI + n)
    dxi = np.linalg.solve(np.eye(NXI) - J, step.dxi_next[:, p_columns])  # dxi*/dp
    mismatch_rate = step.drate[:NXI] @ dxi + step.drate[p_columns]

    # The dominant multiplier and its eigenvectors (real: a simple real eigenvalue).
    values, left, right = scipy.linalg.eig(J, left=True, right=True)
    k = int(np.argmax(np.abs(values)))
    v = np.real(right[:, k])
    v /= np.linalg.norm(v)
    w = np.real(left[:, k])

    items = [(gait, xi_star + sign * mismatch_step * v, parameters, accuracy, w) for sign in (1.0, -1.0)]
    with workers_for(workers) as pool:
        plus, minus = pool.map(_left_row, items)
    g = (plus - minus) / (2 * mismatch_step)  # the gradient of w' J v in (xi, p)
    mismatch_multiplier = (g[:NXI] @ dxi + g[NXI:]) / (w @ v)

    modelled_rate, modelled_multiplier = modelled_sensitivities(gait, parameters, len(zd.s) - 1)
    lin = linearise(gait)
    w_column = step.column("w")
    return ParameterSensitivities(
        gait=gait.name,
        rate=float(zd.converged_rate(zd.zeta_star)),
        delta_zero_sq=float(zd.delta_zero_sq),
        entries=tuple(
            ParameterSensitivity(
                name,
                gait.params.parameter_value(name),
                float(modelled_rate[j]),
                float(modelled_multiplier[j]),
                float(mismatch_rate[j]),
                float(mismatch_multiplier[j]),
            )
            for j, name in enumerate(parameters)
        ),
        b1=float(step.dzeta[w_column]),
        b2=float(step.drate[w_column]),
        b1_zero_dynamics=lin.b1,
        b2_zero_dynamics=lin.b2,
        floquet=multipliers_of(
            gait.name,
            "exact",
            J,
            float(zd.delta_zero_sq),
            fixed_point_residual=float(np.abs(step.xi_next - xi_star).max()),
            accuracy=accuracy,
            derivative_evaluations=step.derivative_evaluations,
        ),
        mismatch_step=mismatch_step,
    )


__all__ = [
    "MISMATCH_STEP",
    "ParameterSensitivities",
    "ParameterSensitivity",
    "modelled_sensitivities",
    "parameter_sensitivities",
    "table_text",
]
