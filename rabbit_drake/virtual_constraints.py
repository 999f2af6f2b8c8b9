"""Virtual constraints y = H0 q - hd(s(q), alpha) with Bezier polynomials (paper eqs. 3-10)."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .autodiff import is_autodiff, matmul, value
from .files import read_json, write_text
from .impact import impact_velocity_map
from .model import H0, NQ, NU, H_inv, R, RabbitModel, c
from .params import RabbitParams

GAIT_FORMAT = "rabbit-drake-gait"
# Version 2 adds the gait's delta_alpha (eq. 12); version 1 files (without it) still load.
GAIT_VERSION = 2
READABLE_GAIT_VERSIONS = (1, 2)
DEFAULT_ORDER = 6


@functools.lru_cache(maxsize=32)
def _binomials(order: int) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(order + 1)
    return k, np.array([math.comb(order, j) for j in k], dtype=float)


def bernstein(order: int, s):
    """Bernstein polynomials M!/(k!(M-k)!) s^k (1-s)^(M-k), k = 0..M, as rows (s a scalar or an array)."""
    k, binomial = _binomials(order)
    if isinstance(s, float):
        return binomial * s**k * (1 - s) ** (order - k)
    if is_autodiff(s):
        return np.array([binomial[j] * s**j * (1 - s) ** (order - j) for j in k])
    s = np.asarray(s, dtype=float)
    if s.ndim == 0:
        return binomial * s**k * (1 - s) ** (order - k)
    return binomial[:, None] * np.power.outer(s, k).T * np.power.outer(1 - s, order - k).T


class Bezier:
    """The Bezier polynomials of eq. (5) with coefficients alpha (n x (M+1)) and their derivatives.

    Differences of alpha are formed once. For float alpha and s the
    polynomials are also kept in the power basis, so that b, db/ds and
    d2b/ds2 come from one matrix product in the control loop.
    """

    def __init__(self, alpha):
        self.alpha = np.asarray(alpha)
        self.order = M = self.alpha.shape[1] - 1
        self._d1 = M * np.diff(self.alpha, axis=1)
        self._d2 = M * (M - 1) * np.diff(self.alpha, n=2, axis=1)
        if self.alpha.dtype != object:
            self._power, self._exponents = self._to_power_basis()

    def _to_power_basis(self) -> tuple[np.ndarray, np.ndarray]:
        M = self.order
        k = np.arange(M + 1)
        # Bernstein -> power basis: B_k^M(s) = sum_j C(M,k) C(M-k, j-k) (-1)^(j-k) s^j.
        to_power = np.array(
            [
                [math.comb(M, i) * math.comb(M - i, j - i) * (-1) ** (j - i) if j >= i else 0 for j in k]
                for i in k
            ],
            dtype=float,
        )
        P = matmul(self.alpha, to_power)
        P1 = np.zeros_like(P)
        P2 = np.zeros_like(P)
        P1[:, :M] = P[:, 1:] * k[1:]
        P2[:, : M - 1] = P[:, 2:] * k[2:] * (k[2:] - 1)
        return np.vstack([P, P1, P2]), k

    @property
    def power_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, k) with [b; db/ds; d2b/ds2] = P @ s**k (for AutoDiffXd alpha computed at each call)."""
        if self.alpha.dtype == object:
            return self._to_power_basis()
        return self._power, self._exponents

    def __call__(self, s):
        """b(s), db/ds and d2b/ds2."""
        M = self.order
        if isinstance(s, float) and self.alpha.dtype != object:
            out = self._power @ s**self._exponents
            n = self.alpha.shape[0]
            return out[:n], out[n : 2 * n], out[2 * n :]
        return (
            matmul(self.alpha, bernstein(M, s)),
            matmul(self._d1, bernstein(M - 1, s)),
            matmul(self._d2, bernstein(M - 2, s)),
        )


def bezier(alpha, s):
    """b(s), db/ds and d2b/ds2 of the Bezier polynomials with coefficients alpha; eq. (5)."""
    return Bezier(alpha)(s)


def phase(q, theta_plus, theta_minus):
    """theta(q) = c q and s(q) = (theta - theta+) / (theta- - theta+); eq. (4)."""
    theta = c @ q
    return theta, (theta - theta_plus) / (theta_minus - theta_plus)


def pre_impact_configuration(model: RabbitModel, alpha_M):
    """q- of eq. (7): relative angles alpha_M, the torso turned until both feet touch the ground.

    Rotating the robot about the stance foot changes only q1, so the angle of
    the foot-to-foot line fixes q1 in closed form.
    """
    alpha_M = np.asarray(alpha_M)
    zero = alpha_M[0] * 0
    q = np.concatenate([alpha_M, [zero]])
    p2h, p2v = model.swing_foot_position(q)
    if not (float(value(p2h)) ** 2 + float(value(p2v)) ** 2 > 1e-6):
        raise ValueError("alpha_M puts both feet at one point: no step length")
    q1 = -np.arctan2(p2v, p2h)
    return np.concatenate([alpha_M, [q1]])


def complete_alpha(model: RabbitModel, alpha_free):
    """alpha, theta+, theta- from the free columns alpha_2..alpha_M, by eqs. (7)-(10).

    alpha_0 and theta+ follow from the relabelled pre-impact configuration
    (eq. 9), alpha_1 from the post-impact velocity direction (eq. 10), so
    that the zero-dynamics surface is invariant through impact.
    Works on floats and on AutoDiffXd.
    """
    alpha_free = np.asarray(alpha_free)
    if alpha_free.ndim != 2 or alpha_free.shape[0] != NU or alpha_free.shape[1] < 2:
        raise ValueError(f"alpha_free must have shape (4, M-1) with M >= 3, got {alpha_free.shape}")
    M = alpha_free.shape[1] + 1
    alpha_M, alpha_M1 = alpha_free[:, -1], alpha_free[:, -2]
    q_minus = pre_impact_configuration(model, alpha_M)
    q_plus = R @ q_minus
    theta_minus, theta_plus = c @ q_minus, c @ q_plus
    omega_minus = H_inv @ np.concatenate([M / (theta_minus - theta_plus) * (alpha_M - alpha_M1), [1.0]])
    qdot_plus = (impact_velocity_map(model, q_minus) @ omega_minus)[:NQ]
    qdot_plus = R @ qdot_plus
    alpha_0 = H0 @ q_plus
    alpha_1 = alpha_0 + (theta_minus - theta_plus) / (M * (c @ qdot_plus)) * (H0 @ qdot_plus)
    alpha = np.column_stack([alpha_0, alpha_1, alpha_free])
    return alpha, theta_plus, theta_minus


def default_delta_alpha(order: int = DEFAULT_ORDER) -> np.ndarray:
    """The paper's delta_alpha: all zero but delta_alpha_3^2 = 1 (swing hip, mid-step)."""
    d = np.zeros((NU, order + 1))
    d[1, 3] = 1.0
    return d


def validate_delta_alpha(delta_alpha, order: int) -> np.ndarray:
    """delta_alpha must vanish in columns 0, 1, M-1, M (eq. 12) so S and Z do not move with w."""
    d = np.asarray(delta_alpha, dtype=float)
    if d.shape != (NU, order + 1):
        raise ValueError(f"delta_alpha must have shape (4, {order + 1}), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("delta_alpha must be finite")
    if np.any(d[:, [0, 1, order - 1, order]] != 0):
        raise ValueError("delta_alpha must be zero in columns 0, 1, M-1 and M (paper eq. 12)")
    if not np.any(d):
        raise ValueError("delta_alpha must not be all zero")
    return d


class GaitFileError(ValueError):
    """A gait file that cannot be used, with the reason."""


@dataclass(frozen=True, eq=False)
class Gait:
    """A set of virtual constraints for one walking gait and the model it was designed for.

    alpha is 4 x (M+1); alpha_0, alpha_1, theta+ and theta- follow from the
    last columns by the impact-invariance conditions (9)-(10): build gaits
    with `Gait.from_free`, and the constructor checks them. ``alpha[i, k]`` is the
    Bezier coefficient alpha_k^i of eq. (5): row i the actuated joint i of H0 q
    (q31, q32, q41, q42), column k = 0..M along the step (rad).

    delta_alpha is the direction alpha + w delta_alpha along which the
    event-based PI supervisor moves the constraints (eq. 13); it must vanish
    in columns 0, 1, M-1 and M (eq. 12). None gives the paper's
    delta_alpha_3^2 = 1.

    :raises ValueError: alpha is not a finite 4 x (M+1) array with M >= 3, theta+ >= theta-, params
        are not RabbitParams, or delta_alpha does not vanish where eq. (12) says.
    """

    alpha: np.ndarray
    theta_plus: float
    theta_minus: float
    params: RabbitParams
    name: str = "gait"
    report: dict = field(default_factory=dict)
    delta_alpha: np.ndarray | None = None

    def __post_init__(self):
        alpha = np.array(self.alpha, dtype=float)
        if alpha.ndim != 2 or alpha.shape[0] != NU or alpha.shape[1] < 4:
            raise ValueError(f"Gait.alpha must have shape (4, M+1) with M >= 3, got {alpha.shape}")
        if not np.all(np.isfinite(alpha)):
            raise ValueError("Gait.alpha must be finite")
        for name in ("theta_plus", "theta_minus"):
            if not math.isfinite(float(getattr(self, name))):
                raise ValueError(f"Gait.{name} must be finite")
        if not isinstance(self.params, RabbitParams):
            raise ValueError(f"Gait.params must be RabbitParams, got {type(self.params).__name__}")
        alpha.setflags(write=False)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "theta_plus", float(self.theta_plus))
        object.__setattr__(self, "theta_minus", float(self.theta_minus))
        if not self.theta_plus < self.theta_minus:
            raise ValueError(f"Gait needs theta+ < theta-, got {self.theta_plus} and {self.theta_minus}")
        M = alpha.shape[1] - 1
        try:
            d = default_delta_alpha(M) if self.delta_alpha is None else self.delta_alpha
            d = validate_delta_alpha(d, M)
        except ValueError as err:
            raise ValueError(f"Gait.{err}") from None
        d = d.copy()  # never freeze the caller's array
        d.setflags(write=False)
        object.__setattr__(self, "delta_alpha", d)

    @property
    def has_default_delta_alpha(self) -> bool:
        """True when delta_alpha is the paper's delta_alpha_3^2 = 1."""
        return bool(np.array_equal(self.delta_alpha, default_delta_alpha(self.order)))

    @property
    def order(self) -> int:
        return self.alpha.shape[1] - 1

    @classmethod
    def from_free(
        cls,
        alpha_free,
        params: RabbitParams,
        name: str = "gait",
        report: dict | None = None,
        model: RabbitModel | None = None,
        delta_alpha=None,
    ) -> Gait:
        model = model if model is not None else RabbitModel(params)
        alpha, theta_plus, theta_minus = complete_alpha(model, np.asarray(alpha_free, dtype=float))
        return cls(alpha, theta_plus, theta_minus, params, name, dict(report or {}), delta_alpha)

    def check_impact_invariance(self, model: RabbitModel | None = None, tol: float = 1e-8) -> float:
        """Largest deviation from eqs. (9)-(10); raises ValueError when above `tol`."""
        model = model if model is not None else RabbitModel(self.params)
        alpha, tp, tm = complete_alpha(model, self.alpha[:, 2:])
        err = max(np.abs(alpha - self.alpha).max(), abs(tp - self.theta_plus), abs(tm - self.theta_minus))
        if err > tol:
            raise ValueError(
                f"gait {self.name!r} violates the impact-invariance conditions (9)-(10) by {err:.3g} "
                "(alpha_0, alpha_1, theta+ or theta- do not follow from alpha_M-1, alpha_M for its model)"
            )
        return err

    def with_report(self, report: dict) -> Gait:
        return dataclasses.replace(self, report=dict(report))

    def with_delta_alpha(self, delta_alpha, name: str | None = None) -> Gait:
        """The same gait with another delta_alpha (validated: eq. 12)."""
        return dataclasses.replace(self, delta_alpha=delta_alpha, name=self.name if name is None else name)

    def at(self, w: float) -> Gait:
        """The gait the PI supervisor walks at offset `w`: alpha + w delta_alpha (eq. 13), with the same
        delta_alpha, named for the offset ("wgk2003-0.50 at w = +0.1"). delta_alpha vanishes in
        columns 0, 1, M-1 and M (eq. 12), so the shifted gait keeps theta+, theta- and impact
        invariance. Its report is empty: the figures of this gait's report are those of w = 0."""
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
            raise ValueError(f"Gait.at: w must be a finite number, got {w!r}")
        return dataclasses.replace(
            self,
            alpha=self.alpha + w * self.delta_alpha,
            name=f"{self.name} at w = {w:+g}",
            report={},
        )

    def key(self) -> str:
        """A stable identifier of the gait (the hash of its JSON, `to_json`), equal for equal gaits
        wherever they were made or loaded."""
        return self._key

    @functools.cached_property
    def _key(self) -> str:
        text = json.dumps(self.to_json(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    # --------------------------------------------------------------- outputs
    def outputs(self, q, qdot, alpha=None):
        """y = h(q, alpha) and y' = J_y q' (eq. 3)."""
        alpha = self.alpha if alpha is None else alpha
        _, s = phase(q, self.theta_plus, self.theta_minus)
        b, db, _ = bezier(alpha, s)
        J_y = H0 - np.outer(db / (self.theta_minus - self.theta_plus), c)
        return H0 @ q - b, J_y @ qdot

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict:
        return {
            "format": GAIT_FORMAT,
            "version": GAIT_VERSION,
            "name": self.name,
            "order": self.order,
            "params": self.params.to_dict(),
            "alpha": self.alpha.tolist(),
            "theta_plus": self.theta_plus,
            "theta_minus": self.theta_minus,
            "delta_alpha": self.delta_alpha.tolist(),
            "report": self.report,
        }

    def save(self, path) -> Path:
        return write_text(path, json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def from_json(cls, data, source: str = "gait") -> Gait:
        def fail(why):
            raise GaitFileError(f"{source}: {why}")

        if not isinstance(data, dict):
            fail("not a JSON object")
        if data.get("format") != GAIT_FORMAT:
            fail(f"not a rabbit-drake gait (format {data.get('format')!r}, expected {GAIT_FORMAT!r})")
        version = data.get("version")
        if isinstance(version, bool) or version not in READABLE_GAIT_VERSIONS:
            fail(
                f"unsupported gait file version {version!r}; this package reads versions "
                + ", ".join(map(str, READABLE_GAIT_VERSIONS))
            )
        if version == 1 and "delta_alpha" in data:
            fail("field 'delta_alpha' needs gait file version 2 (version 1 files use the paper's)")
        for key in ("alpha", "theta_plus", "theta_minus", "params"):
            if key not in data:
                fail(f"missing field {key!r}")
        try:
            alpha = np.array(data["alpha"], dtype=float)
        except (TypeError, ValueError, OverflowError):
            fail("alpha must be a 4 x (M+1) array of finite numbers")
        if alpha.ndim != 2 or alpha.shape[0] != NU or alpha.shape[1] < 4:
            fail(f"alpha must have shape (4, M+1) with M >= 3, got {alpha.shape}")
        if "order" in data and data["order"] != alpha.shape[1] - 1:
            fail(f"order {data['order']} does not match alpha with {alpha.shape[1]} columns")
        delta_alpha = None
        if data.get("delta_alpha") is not None:
            try:
                delta_alpha = np.array(data["delta_alpha"], dtype=float)
            except (TypeError, ValueError):
                fail(f"delta_alpha must be a 4 x {alpha.shape[1]} array of numbers")
        try:
            params = RabbitParams.from_dict(data["params"])
            gait = cls(
                alpha,
                float(data["theta_plus"]),
                float(data["theta_minus"]),
                params,
                str(data.get("name", source)),
                dict(data.get("report") or {}),
                delta_alpha,
            )
            gait.check_impact_invariance()
        except (TypeError, ValueError, OverflowError) as err:
            fail(str(err))
        except RuntimeError as err:  # Drake refuses the model (e.g. a mass of 5e-324 kg)
            fail(f"Drake cannot build the robot from these parameters: {str(err).splitlines()[0]}")
        return gait

    @classmethod
    def load(cls, path) -> Gait:
        return cls.from_json(read_json(path, "gait", GaitFileError), str(path))
