"""The step-to-step map of eq. (14), linearised (eqs. 15-17), its sensitivities (22-23), and PI gains.

Derivatives come from Drake's AutoDiffXd through the zero-dynamics code;
`verify_linearisation` and `full_order_jacobian` obtain the same objects
from central finite differences of full-model simulations instead.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff

from .autodiff import split
from .closed_loop import build_closed_loop, pre_impact_states, walk
from .controller import PD, FiniteTime
from .model import NQ, NU, RabbitModel
from .supervisor import PiGains
from .virtual_constraints import Gait, pre_impact_configuration, validate_delta_alpha
from .zero_dynamics import ZeroDynamics


@dataclass(frozen=True)
class StepMapLinearisation:
    """Eq. (15): dz+ = a11 dz + b1 dw, deta+ = a21 dz + b2 dw, at the fixed point, z = zeta-."""

    zeta_star: float
    rate_star: float
    delta_zero_sq: float
    a11: float
    b1: float
    a21: float
    b2: float

    @property
    def dc_gain(self) -> float:
        """a21 b1 + b2 (1 - a11), non-zero iff the DC gain of (15) is (eq. 17)."""
        return self.a21 * self.b1 + self.b2 * (1 - self.a11)

    def to_dict(self) -> dict:
        return {**asdict(self), "dc_gain": self.dc_gain}


def _zero_dynamics_with_fixed_point(gait: Gait, model: RabbitModel) -> ZeroDynamics:
    zd = ZeroDynamics.of(gait, model)
    if not zd.has_fixed_point:
        raise ValueError(
            f"gait {gait.name!r} has no fixed point of the restricted Poincare map "
            f"(delta_zero^2 = {float(zd.delta_zero_sq):.4f}, zeta* = {float(zd.zeta_star):.4g}): "
            "nothing to linearise"
        )
    return zd


def linearise(gait: Gait, delta_alpha=None, model: RabbitModel | None = None) -> StepMapLinearisation:
    """a11, b1, a21, b2 of eq. (16) by AutoDiffXd with respect to (zeta-, w); delta_alpha: the gait's."""
    model = model if model is not None else RabbitModel(gait.params)
    delta_alpha = validate_delta_alpha(gait.delta_alpha if delta_alpha is None else delta_alpha, gait.order)
    zd0 = _zero_dynamics_with_fixed_point(gait, model)
    zeta_star = float(zd0.zeta_star)
    z, w = InitializeAutoDiff(np.array([zeta_star, 0.0])).flatten()
    zd = ZeroDynamics(model, gait.alpha + w * delta_alpha, gait.theta_plus, gait.theta_minus)
    (rho_value, eta_value), grad = split(np.array([zd.rho(z), zd.rate(z)]))
    return StepMapLinearisation(
        zeta_star=zeta_star,
        rate_star=float(eta_value),
        delta_zero_sq=float(zd0.delta_zero_sq),
        a11=float(grad[0, 0]),
        b1=float(grad[0, 1]),
        a21=float(grad[1, 0]),
        b2=float(grad[1, 1]),
    )


@dataclass(frozen=True)
class Sensitivity:
    """d rho / d alpha_k^i and d vbar / d alpha_k^i at the fixed point (eq. 23) (i from 1)."""

    i: int
    k: int
    drho: float
    dvbar: float

    @property
    def satisfies_condition(self) -> bool:
        """Both non-zero with the same sign: delta_alpha = +-e_ik gives b1, b2 > 0 (Remark 3)."""
        return self.drho * self.dvbar > 0

    def to_dict(self) -> dict:
        return {**asdict(self), "satisfies_condition": self.satisfies_condition}


def sensitivities(gait: Gait, model: RabbitModel | None = None) -> list[Sensitivity]:
    """The table of eqs. (22)-(23) for i = 1..4, k = 2..M-2, in one AutoDiffXd pass."""
    model = model if model is not None else RabbitModel(gait.params)
    zd0 = _zero_dynamics_with_fixed_point(gait, model)
    zeta_star = float(zd0.zeta_star)
    M = gait.order
    entries = [(i, k) for i in range(NU) for k in range(2, M - 1)]
    seeds = InitializeAutoDiff(np.array([gait.alpha[i, k] for i, k in entries])).flatten()
    alpha = np.array([[AutoDiffXd(float(a)) for a in row] for row in gait.alpha])
    for (i, k), seed in zip(entries, seeds):
        alpha[i, k] = seed
    zd = ZeroDynamics(model, alpha, gait.theta_plus, gait.theta_minus)
    _, grad = split(np.array([zd.rho(zeta_star), zd.rate(zeta_star)]))
    return [Sensitivity(i + 1, k, float(grad[0, j]), float(grad[1, j])) for j, (i, k) in enumerate(entries)]


# ------------------------------------------------------------------------ gains
def closed_loop_matrix(lin: StepMapLinearisation, Kp: float, KI: float, K3: float = 0.0) -> np.ndarray:
    """(15) with (19) (and Remark 5's K3 dz) in the state (dz, deta, de).

    w(k) = -Kp deta(k) + KI de(k) + K3 dz(k); de(k+1) = de(k) - deta(k).
    """
    feedback = np.array([K3, -Kp, KI])
    A = np.array([[lin.a11, 0.0, 0.0], [lin.a21, 0.0, 0.0], [0.0, -1.0, 1.0]])
    return A + np.outer([lin.b1, lin.b2, 0.0], feedback)


def spectral_radius(lin: StepMapLinearisation, Kp: float, KI: float, K3: float = 0.0) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(lin, Kp, KI, K3)))))


def gain_grid(lin: StepMapLinearisation, kp: np.ndarray, ki: np.ndarray, K3: float = 0.0) -> np.ndarray:
    """Spectral radius of the closed loop over a (KI x Kp) grid."""
    return np.array([[spectral_radius(lin, p, i, K3) for p in kp] for i in ki])


def gain_scale(lin: StepMapLinearisation) -> float:
    """A natural unit for Kp and KI: the gain that moves the rate by its own error in one step."""
    return 1.0 / max(abs(lin.b2), abs(lin.a21 * lin.b1) / max(1 - abs(lin.a11), 0.05), 1e-9)


def recommend_gains(lin: StepMapLinearisation, use_K3: bool = False) -> dict:
    """Gains minimising the closed-loop spectral radius (grid search, then Nelder-Mead)."""
    from scipy.optimize import minimize

    scale = gain_scale(lin)
    axis = np.linspace(-1.0, 4.0, 41) * scale
    best = min(((spectral_radius(lin, p, i), p, i) for p in axis for i in axis), key=lambda t: t[0])
    x0 = [best[1], best[2]] + ([0.0] if use_K3 else [])

    def objective(x):
        return spectral_radius(lin, x[0], x[1], x[2] if use_K3 else 0.0)

    result = minimize(
        objective, x0, method="Nelder-Mead", options={"xatol": 1e-6 * scale, "fatol": 1e-9, "maxiter": 2000}
    )
    out = {"Kp": float(result.x[0]), "KI": float(result.x[1]), "spectral_radius": float(result.fun)}
    if use_K3:
        out["K3"] = float(result.x[2])
    return out


def check_gains(lin: StepMapLinearisation, gains: PiGains, K3: float = 0.0) -> float:
    """Spectral radius for these gains; a RuntimeWarning when they do not stabilise the step map."""
    radius = spectral_radius(lin, gains.Kp, gains.KI, K3)
    if radius >= 1:
        warnings.warn(
            f"PI gains Kp = {gains.Kp:g}, KI = {gains.KI:g} do not stabilise this gait's linearised step map "
            f"(closed-loop spectral radius {radius:.3f} >= 1)",
            RuntimeWarning,
            stacklevel=2,
        )
    return radius


# ------------------------------------------------------------ full-model checks
@dataclass(frozen=True)
class FullModelSettings:
    """Simulation settings of the finite-difference checks (tight, because differences divide by h)."""

    accuracy: float = 1e-8
    integrator: str = "rk5"
    stabiliser: object = PD()


def _zeta(model: RabbitModel, x: np.ndarray) -> float:
    return 0.5 * float(model.mass_matrix(x[:NQ])[NQ - 1] @ x[NQ:]) ** 2


def _one_step(gait, initial_state, settings, delta_alpha=None, w=0.0):
    loop = build_closed_loop(gait, delta_alpha=delta_alpha, stabiliser=settings.stabiliser)
    result = walk(
        loop, 1, initial_state=initial_state, accuracy=settings.accuracy, integrator=settings.integrator, w=w
    )
    if result.status != "walking":
        raise RuntimeError(f"finite-difference step did not complete: {result.reason}")
    return pre_impact_states(result)[0], result.steps[0].rate


def verify_linearisation(
    gait: Gait,
    settings: FullModelSettings | None = None,
    h_zeta: float = 1e-3,
    h_w: float = 1e-3,
    table: bool = True,
) -> dict:
    """a11, b1, a21, b2 and every sensitivity from central differences of one-step full-model simulations."""
    settings = settings or FullModelSettings()
    model = RabbitModel(gait.params)
    zd = _zero_dynamics_with_fixed_point(gait, model)
    zeta_star = float(zd.zeta_star)
    dz = h_zeta * zeta_star

    def step(zeta_minus, delta_alpha=None, w=0.0):
        x, rate = _one_step(gait, zd.post_impact_state(zeta_minus), settings, delta_alpha, w)
        return _zeta(model, x), rate

    (zp, rp), (zm, rm) = step(zeta_star + dz), step(zeta_star - dz)
    out = {"a11": (zp - zm) / (2 * dz), "a21": (rp - rm) / (2 * dz)}
    (zp, rp), (zm, rm) = step(zeta_star, w=h_w), step(zeta_star, w=-h_w)
    out["b1"], out["b2"] = (zp - zm) / (2 * h_w), (rp - rm) / (2 * h_w)
    rows = []
    for i in range(NU if table else 0):
        for k in range(2, gait.order - 1):
            e = np.zeros((NU, gait.order + 1))
            e[i, k] = 1.0
            (zp, rp), (zm, rm) = step(zeta_star, e, h_w), step(zeta_star, e, -h_w)
            rows.append({"i": i + 1, "k": k, "drho": (zp - zm) / (2 * h_w), "dvbar": (rp - rm) / (2 * h_w)})
    out["sensitivity"] = rows
    return out


def full_order_jacobian(gait: Gait, settings: FullModelSettings | None = None, h: float = 1e-4) -> np.ndarray:
    """Jacobian of the full-order Poincare map on S at the fixed point, by central differences.

    Coordinates on S: (q31, q32, q41, q42, q') of the pre-impact state; q1
    follows from the guard. Each evaluation applies the impact map and
    simulates one step, so the impact-time sensitivity is included.
    """
    settings = settings or FullModelSettings()
    model = RabbitModel(gait.params)
    zd = _zero_dynamics_with_fixed_point(gait, model)
    q_star, v_star = zd.pre_impact_state(zd.zeta_star)
    x_star = np.concatenate([q_star[:NU], v_star])

    def poincare(coords):
        q = pre_impact_configuration(model, coords[:NU])
        impact = model.impact(q, coords[NU:])
        x, _ = _one_step(gait, (impact.q_plus, impact.v_plus), settings)
        return np.concatenate([x[:NU], x[NQ:]])

    J = np.zeros((2 * NQ - 1, 2 * NQ - 1))
    for j in range(2 * NQ - 1):
        e = np.zeros(2 * NQ - 1)
        e[j] = h
        J[:, j] = (poincare(x_star + e) - poincare(x_star - e)) / (2 * h)
    return J


def sorted_eigenvalues(J: np.ndarray) -> np.ndarray:
    ev = np.linalg.eigvals(J)
    return ev[np.argsort(-np.abs(ev))]


def _complex_list(values) -> list[dict]:
    return [{"re": float(np.real(v)), "im": float(np.imag(v)), "abs": float(abs(v))} for v in values]


def analyze(
    gait: Gait,
    gains: PiGains | None = None,
    *,
    full_order: bool = True,
    verify: bool = False,
    settings: FullModelSettings | None = None,
) -> dict:
    """Everything `rabbit-drake analyze` reports, as a JSON-ready dict."""
    gains = gains if gains is not None else PiGains(5.0, 2.0)
    model = RabbitModel(gait.params)
    lin = linearise(gait, model=model)
    table = sensitivities(gait, model)
    A = closed_loop_matrix(lin, gains.Kp, gains.KI)
    eig = sorted_eigenvalues(A)
    out = {
        "gait": gait.name,
        **lin.to_dict(),
        "dc_gain_nonzero": abs(lin.dc_gain) > 1e-12,
        "sensitivity": [s.to_dict() for s in table],
        "closed_loop": {
            "Kp": gains.Kp,
            "KI": gains.KI,
            "eigenvalues": _complex_list(eig),
            "spectral_radius": float(np.abs(eig).max()),
        },
        "recommended_gains": recommend_gains(lin),
    }
    if full_order:
        J = full_order_jacobian(gait, settings)
        out["full_order_eigenvalues"] = _complex_list(sorted_eigenvalues(J))
    if verify:
        fd = verify_linearisation(gait, settings)
        out["finite_difference_check"] = {
            **{
                k: {
                    "autodiff": getattr(lin, k),
                    "simulation": fd[k],
                    "relative_error": abs(getattr(lin, k) - fd[k]) / max(abs(fd[k]), 1e-300),
                }
                for k in ("a11", "b1", "a21", "b2")
            },
            "sensitivity_max_relative_error": max(
                max(abs(s.drho - f["drho"]) / abs(f["drho"]), abs(s.dvbar - f["dvbar"]) / abs(f["dvbar"]))
                for s, f in zip(table, fd["sensitivity"])
            ),
        }
    return out


__all__ = [
    "analyze",
    "FiniteTime",
    "FullModelSettings",
    "Sensitivity",
    "StepMapLinearisation",
    "check_gains",
    "closed_loop_matrix",
    "full_order_jacobian",
    "gain_grid",
    "linearise",
    "recommend_gains",
    "sensitivities",
    "sorted_eigenvalues",
    "spectral_radius",
    "verify_linearisation",
]
