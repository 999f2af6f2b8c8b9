"""The hybrid zero dynamics and its restricted Poincare map (reference notes, section 5; WGK sec. IV).

Everything here runs on floats and on Drake's AutoDiffXd, so that the step
map can be differentiated with respect to the state and to alpha (paper
eqs. 14-17, 22-23).

Integrals over theta use a Chebyshev (Clenshaw-Curtis) rule: the integrands
are smooth on [theta+, theta-], so a few dozen nodes are spectrally accurate
where a trapezoid rule needs hundreds.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.integrate
from numpy.polynomial import chebyshev

from .autodiff import as_autodiff, is_autodiff, matmul, value
from .impact import impact_velocity_map
from .model import NQ, NU, H_inv, R, RabbitModel
from .virtual_constraints import Bezier, Gait

DEFAULT_NODES = 32


@functools.lru_cache(maxsize=16)
def chebyshev_rule(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes s_0 = 0 < ... < s_n = 1 and Q with integral_0^{s_j} f ds ~ sum_k Q[j, k] f(s_k)."""
    if n < 4:
        raise ValueError(f"nodes must be >= 4, got {n}")
    t = -np.cos(np.pi * np.arange(n + 1) / n)  # Chebyshev-Lobatto points on [-1, 1], ascending
    to_coefficients = np.linalg.inv(chebyshev.chebvander(t, n))
    integrated = chebyshev.chebint(to_coefficients, lbnd=-1, axis=0)
    Q = 0.5 * chebyshev.chebval(t, integrated).T  # ds = dt / 2
    return (t + 1) / 2, Q


def chebyshev_coefficients(values) -> np.ndarray:
    """Chebyshev coefficients (in t = 2 s - 1) of the interpolant through values at `chebyshev_rule`'s nodes.

    `values` has the nodes along its last axis; `chebyshev.chebval(2 s - 1, coefficients.T)` then
    evaluates the interpolant anywhere in [0, 1] (a discrete cosine transform, exact at the nodes).
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[-1] - 1
    # The nodes ascend in t = -cos(pi k / n); the transform wants them at cos(pi k / n).
    coefficients = scipy.fft.dct(values[..., ::-1], type=1, axis=-1) / n
    coefficients[..., [0, n]] /= 2
    return coefficients


def chebyshev_tail(coefficients) -> float:
    """The size of a Chebyshev series' last quarter of coefficients relative to its largest: an estimate
    of the interpolant's relative error (the coefficients of a smooth function fall geometrically)."""
    coefficients = np.atleast_2d(np.abs(coefficients))
    n = coefficients.shape[-1]
    scale = coefficients.max(axis=-1)
    tail = coefficients[:, n - max(2, n // 4) :].max(axis=-1)
    return float(np.max(tail / np.where(scale > 0, scale, 1.0)))


@dataclass(frozen=True)
class Motion:
    """The motion on Z at given phases s of a step started at zeta+ (floats; `ZeroDynamics.motion`)."""

    s: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    q: np.ndarray  # 5 x points
    qdot: np.ndarray
    qddot: np.ndarray
    u: np.ndarray  # 4 x points, feed-forward torques on Z
    stance_force: np.ndarray  # 2 x points, (F_T, F_N)
    swing_foot: np.ndarray  # 2 x points, (p2h, p2v)
    gamma0_dPhi: np.ndarray  # gamma0(q) dPhi/dtheta = 1 / kappa1 (negative while theta increases)


@dataclass(frozen=True)
class StepProfile(Motion):
    """The motion on Z at the quadrature nodes (`ZeroDynamics.along_step`), with the time along it."""

    time: np.ndarray = None  # time since the impact, at the nodes
    step_time: object = None
    torque_integral: object = None  # integral of |u|^2 dt over the step


class ZeroDynamics:
    """The hybrid zero dynamics of virtual constraints (alpha, theta+, theta-) on a model.

    On Z, q = Phi(theta) = H^-1 [hd(theta); theta]; with xi1 = theta and
    xi2 = gamma0(q) q' (angular momentum about the stance foot),
    xi1' = kappa1 xi2 and xi2' = kappa2 (WGK eq. 56); zeta = xi2^2 / 2.

    :raises ValueError: alpha is not of shape (4, M+1).
    """

    def __init__(self, model: RabbitModel, alpha, theta_plus, theta_minus, nodes: int = DEFAULT_NODES):
        self.model = model
        self.alpha = np.asarray(alpha)
        if self.alpha.ndim != 2 or self.alpha.shape[0] != NU:
            raise ValueError(f"alpha must have shape (4, M+1), got {self.alpha.shape}")
        self.theta_plus, self.theta_minus = theta_plus, theta_minus
        dtheta = theta_minus - theta_plus
        if not value(dtheta) > 0:
            raise ValueError(f"need theta+ < theta-, got {value(theta_plus)} and {value(theta_minus)}")
        self.dtheta = dtheta
        s, self._Q = chebyshev_rule(nodes)
        self.s = s
        self.theta = theta_plus + dtheta * s
        hd, dhd, d2hd = Bezier(self.alpha)(s)
        n = len(s)
        # q = Phi(theta) = H^-1 [hd; theta] and its theta-derivatives (reference notes, section 5).
        self.Phi = matmul(H_inv, np.vstack([hd, self.theta[None, :]]))
        self.dPhi = matmul(H_inv, np.vstack([dhd / dtheta, np.ones((1, n))]))
        self.d2Phi = matmul(H_inv, np.vstack([d2hd / dtheta**2, np.zeros((1, n))]))
        # Model terms at each node with q' = Phi'(theta) (theta' = 1); C q' and the
        # CoM bias acceleration are quadratic in q', so they scale with theta'^2.
        self._terms = [model.support_terms(self.Phi[:, j], self.dPhi[:, j]) for j in range(n)]
        self.gamma0_dPhi = np.array([t.D[NQ - 1] @ self.dPhi[:, j] for j, t in enumerate(self._terms)])
        self.kappa1 = 1.0 / self.gamma0_dPhi
        self.kappa2 = np.array([-t.G[NQ - 1] for t in self._terms])
        # V_zero(theta) = -integral_{theta+}^{theta} kappa2 / kappa1 (WGK eq. 72).
        self.V_zero = -dtheta * matmul(self._Q, self.kappa2 * self.gamma0_dPhi)

        # Impact: S cap Z and Delta(S cap Z) (eqs. 7-8 and WGK eq. 69).
        self.q_minus = self.Phi[:, -1]
        self.omega_minus = self.dPhi[:, -1]
        self.q_plus = R @ self.q_minus
        impact = impact_velocity_map(model, self.q_minus)
        # The impact of S cap Z for theta'- = 1 (it scales with theta'-): (q_e'+, F_T, F_N) before
        # relabelling; q_e'+[NQ + 1] is the old stance foot's vertical velocity (lift-off).
        self.impact_unit = matmul(impact, self.omega_minus)
        self.qdot_plus_unit = R @ self.impact_unit[:NQ]
        gamma0_plus = model.mass_matrix(self.q_plus)[NQ - 1]
        self.delta_zero = (gamma0_plus @ self.qdot_plus_unit) / self.gamma0_dPhi[-1]
        self.delta_zero_sq = self.delta_zero**2
        self.step_length = self._terms[-1].swing_foot[0]

    @classmethod
    def of(
        cls, gait: Gait, model: RabbitModel | None = None, w=0.0, delta_alpha=None, nodes: int = DEFAULT_NODES
    ) -> ZeroDynamics:
        """The zero dynamics of a gait, optionally with alpha + w delta_alpha (paper section III)."""
        model = model if model is not None else RabbitModel(gait.params)
        alpha = gait.alpha
        if delta_alpha is not None:
            alpha = alpha + w * np.asarray(delta_alpha)
        return cls(model, alpha, gait.theta_plus, gait.theta_minus, nodes)

    # ------------------------------------------------------------ Poincare map
    @property
    def V_minus(self):
        return self.V_zero[-1]

    @property
    def V_max(self):
        """max of V_zero over the step: for floats exact on its interpolant (roots of its derivative),
        for AutoDiffXd the largest node value."""
        j = int(np.argmax(value(self.V_zero)))
        if is_autodiff(self.V_zero):
            return self.V_zero[j]
        return self._V_peak[1]

    @functools.cached_property
    def _V_peak(self) -> tuple[float, float]:
        """(s, V_zero) at the maximum of V_zero's interpolant over [0, 1]."""
        coefficients = self._V_zero_series
        roots = chebyshev.chebroots(chebyshev.chebder(coefficients))
        t = [-1.0, 1.0] + [r.real for r in roots if abs(r.imag) < 1e-9 and -1 <= r.real <= 1]
        t = np.array(t)
        values = chebyshev.chebval(t, coefficients)
        j = int(np.argmax(values))
        return (float(t[j] + 1) / 2, float(max(values[j], np.max(self.V_zero))))

    # ------------------------------------------------ anywhere along the step (floats)
    @functools.cached_property
    def _V_zero_series(self) -> np.ndarray:
        """Chebyshev coefficients of V_zero's interpolant through the nodes (floats)."""
        return chebyshev_coefficients(self._floats(self.V_zero))

    @functools.cached_property
    def _kappa1_series(self) -> np.ndarray:
        return chebyshev_coefficients(self._floats(self.kappa1))

    @staticmethod
    def _floats(x) -> np.ndarray:
        if is_autodiff(x):
            raise TypeError("the zero dynamics anywhere along the step is for floats, not AutoDiffXd")
        return np.asarray(x, dtype=float)

    @property
    def interpolation_error(self) -> float:
        """Estimated relative error of the interpolants of V_zero and kappa1 between the nodes
        (`chebyshev_tail`); below 1e-12 they, and everything computed from them, are converged."""
        return max(chebyshev_tail(self._V_zero_series), chebyshev_tail(self._kappa1_series))

    def V_zero_at(self, s) -> np.ndarray:
        """V_zero at phases s in [0, 1] (its interpolant through the nodes)."""
        return chebyshev.chebval(2 * np.asarray(s, dtype=float) - 1, self._V_zero_series)

    def kappa1_at(self, s) -> np.ndarray:
        """kappa1 at phases s in [0, 1] (its interpolant through the nodes)."""
        return chebyshev.chebval(2 * np.asarray(s, dtype=float) - 1, self._kappa1_series)

    def converged_step_time(self, zeta_plus: float) -> float:
        """T(zeta+) = integral dtheta / theta' by adaptive quadrature over the interpolants of kappa1
        and V_zero (floats). Where zeta+ is just above max V_zero, 1/theta' peaks sharply at the
        maximum and a node rule is far off (wgk2003-0.50 at w = -0.322: 32 nodes give a rate of
        0.1561 m/s, 1024 nodes 0.12240); this is converged to about 1e-12 relative."""
        zeta_plus = float(zeta_plus)
        s_peak, V_peak = self._V_peak
        if not zeta_plus > V_peak:
            raise ValueError(
                f"zeta+ = {zeta_plus:.6g} is too small: the robot stops before the end of the step "
                f"(max V_zero = {V_peak:.6g})"
            )

        def inverse_theta_dot(s):
            return 1.0 / (-self.kappa1_at(s) * np.sqrt(2 * (zeta_plus - self.V_zero_at(s))))

        points = [s_peak] if 0 < s_peak < 1 else None
        integral, _ = scipy.integrate.quad(
            inverse_theta_dot, 0.0, 1.0, points=points, epsabs=0.0, epsrel=1e-13, limit=400
        )
        return float(self.dtheta) * integral

    def converged_rate(self, zeta_minus: float) -> float:
        """The rate of the step after zeta- with `converged_step_time` (paper eq. 11)."""
        return float(self.step_length) / self.converged_step_time(float(self.delta_zero_sq) * zeta_minus)

    @property
    def zeta_star(self):
        """Fixed point of rho: zeta* = -V_zero(theta-) / (1 - delta_zero^2) (WGK eq. 77)."""
        return -self.V_minus / (1 - self.delta_zero_sq)

    def rho(self, zeta_minus):
        """Restricted Poincare map on S cap Z: zeta- -> delta_zero^2 zeta- - V_zero(theta-)."""
        return self.delta_zero_sq * zeta_minus - self.V_minus

    @property
    def existence_margin(self):
        """-(delta^2/(1-delta^2) V_zero(theta-) + max V_zero); positive iff the orbit exists (WGK thm 4)."""
        d2 = self.delta_zero_sq
        return -(d2 / (1 - d2) * self.V_minus + self.V_max)

    @property
    def has_fixed_point(self) -> bool:
        """rho has a fixed point zeta* > 0 from which the step completes (stable or not)."""
        d2 = float(value(self.delta_zero_sq))
        if not (d2 > 0 and abs(1 - d2) > 1e-12):
            return False
        zeta_star = float(value(self.zeta_star))
        return zeta_star > 0 and d2 * zeta_star > float(value(self.V_max))

    def require_fixed_point(self, name: str, purpose: str) -> ZeroDynamics:
        """This zero dynamics, or a ValueError saying that gait `name` has no periodic orbit for `purpose`."""
        if not self.has_fixed_point:
            d2, zeta = float(value(self.delta_zero_sq)), float(value(self.zeta_star))
            raise ValueError(
                f"gait {name!r} has no periodic orbit (no fixed point of the restricted Poincare map: "
                f"delta_zero^2 = {d2:.4f}, zeta* = {zeta:.4g}); {purpose}"
            )
        return self

    @property
    def has_stable_orbit(self) -> bool:
        d2 = float(value(self.delta_zero_sq))
        return 0 < d2 < 1 and float(value(self.existence_margin)) > 0

    def domain_of_attraction(self) -> tuple[float, float]:
        """Interval of zeta- on S cap Z from which every step completes and the iterates converge.

        A step completes iff zeta+ = delta^2 zeta- exceeds max V_zero; for
        0 < delta^2 < 1 the iterates of rho then converge to zeta* (WGK thm 4).
        Without an exponentially stable periodic orbit (`has_stable_orbit`
        false: delta^2 outside (0, 1), or no fixed point zeta* from which
        the step completes) there is nothing to converge to and the interval
        is (nan, nan); this never raises.
        """
        if not self.has_stable_orbit:
            return (float("nan"), float("nan"))
        d2 = float(value(self.delta_zero_sq))
        return (max(float(value(self.V_max)), 0.0) / d2, float("inf"))

    def theta_dot(self, zeta_plus, zeta_floor: float | None = None):
        """theta' on Z at the nodes for a step started at zeta+ (xi2 = theta' / kappa1); a ValueError
        if zeta+ is too small to complete the step."""
        zeta = zeta_plus - self.V_zero
        if zeta_floor is not None:
            # For optimisers visiting infeasible points: hold zeta at the floor, constant.
            zeta = np.array([z if value(z) > zeta_floor else zeta_floor for z in zeta])
            if is_autodiff(zeta):
                zeta = as_autodiff(zeta)
        if not np.all(value(zeta) > 0):
            raise ValueError(
                f"zeta+ = {float(value(zeta_plus)):.6g} is too small: the robot stops before the end "
                f"of the step (max V_zero = {float(value(np.max(value(self.V_zero)))):.6g})"
            )
        return -self.kappa1 * np.sqrt(2 * zeta)  # kappa1 < 0 < theta'

    def step_time(self, zeta_plus):
        """T(zeta+) = integral dtheta / theta'(theta) over the step."""
        return self.dtheta * (self._Q[-1] @ (1.0 / self.theta_dot(zeta_plus)))

    def rate(self, zeta_minus):
        """Average walking rate of the step after a pre-impact zeta- (paper eq. 11)."""
        return self.step_length / self.step_time(self.delta_zero_sq * zeta_minus)

    def orbit_rate(self, name: str) -> float:
        """The walking rate on the periodic orbit, m/s (a ValueError naming gait `name` without one)."""
        self.require_fixed_point(name, "hence no rate")
        return float(value(self.rate(self.zeta_star)))

    # ------------------------------------------------------------------ states
    def pre_impact_state(self, zeta_minus) -> tuple[np.ndarray, np.ndarray]:
        """(q-, q'-) on S cap Z with the given zeta-."""
        theta_dot = self.kappa1[-1] * -np.sqrt(2 * zeta_minus)
        return self.q_minus, self.omega_minus * theta_dot

    def post_impact_state(self, zeta_minus) -> tuple[np.ndarray, np.ndarray]:
        """Delta(q-, q'-): the state where a step starts, on Delta(S cap Z)."""
        theta_dot = self.kappa1[-1] * -np.sqrt(2 * zeta_minus)
        return self.q_plus, self.qdot_plus_unit * theta_dot

    def along_step(self, zeta_plus, zeta_floor: float | None = None) -> StepProfile:
        """The motion on Z from zeta+ at the nodes, with the torques and ground reaction it needs."""
        theta_dot = self.theta_dot(zeta_plus, zeta_floor)
        qdot, qddot, u, forces = zip(
            *(
                self._dynamics_on_Z(t, self.dPhi[:, j], self.d2Phi[:, j], self.gamma0_dPhi[j], theta_dot[j])
                for j, t in enumerate(self._terms)
            )
        )
        u = np.array(u).T
        time = self.dtheta * matmul(self._Q, 1.0 / theta_dot)
        torque_integral = self.dtheta * (self._Q[-1] @ (np.sum(u * u, axis=0) / theta_dot))
        return StepProfile(
            s=self.s,
            theta=self.theta,
            theta_dot=theta_dot,
            q=self.Phi,
            qdot=np.array(qdot).T,
            qddot=np.array(qddot).T,
            u=u,
            stance_force=np.array(forces).T,
            swing_foot=np.array([t.swing_foot for t in self._terms]).T,
            gamma0_dPhi=self.gamma0_dPhi,
            time=time,
            step_time=time[-1],
            torque_integral=torque_integral,
        )

    def _dynamics_on_Z(self, terms, dPhi, d2Phi, gamma0_dPhi, theta_dot):
        """(q', q'', u, (F_T, F_N)) at one point of Z where the model's `terms` were evaluated."""
        m = self.model.params.total_mass
        g = np.array([0.0, -self.model.params.gravity])
        td2 = theta_dot**2
        # Unactuated row of D q'' + C q' + G = B u gives theta''.
        theta_ddot = -(td2 * (terms.D[NQ - 1] @ d2Phi + terms.Cv[NQ - 1]) + terms.G[NQ - 1]) / gamma0_dPhi
        qdd = dPhi * theta_ddot + d2Phi * td2
        u = (terms.D @ qdd + td2 * terms.Cv + terms.G)[:NU]
        force = m * (terms.J_com @ qdd + td2 * terms.com_bias) - m * g
        return dPhi * theta_dot, qdd, u, force

    def motion(self, s, zeta_plus: float) -> Motion:
        """The motion on Z at any phases s in [0, 1] of the step from zeta+ (floats): the model at
        q = Phi(theta(s)), theta' from the interpolant of V_zero (`V_zero_at`)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if s.ndim != 1 or not np.all((s >= 0) & (s <= 1)):
            raise ValueError(f"s must be phases in [0, 1], got {s}")
        zeta = float(zeta_plus) - self.V_zero_at(s)
        if not np.all(zeta > 0):
            raise ValueError(
                f"zeta+ = {float(zeta_plus):.6g} is too small: the robot stops before the end of the step"
            )
        dtheta = float(self.dtheta)
        theta = float(self.theta_plus) + dtheta * s
        hd, dhd, d2hd = Bezier(self._floats(self.alpha))(s)
        Phi = H_inv @ np.vstack([hd, theta[None, :]])
        dPhi = H_inv @ np.vstack([dhd / dtheta, np.ones((1, len(s)))])
        d2Phi = H_inv @ np.vstack([d2hd / dtheta**2, np.zeros((1, len(s)))])
        terms = [self.model.support_terms(Phi[:, j], dPhi[:, j]) for j in range(len(s))]
        gamma0_dPhi = np.array([t.D[NQ - 1] @ dPhi[:, j] for j, t in enumerate(terms)])
        theta_dot = -np.sqrt(2 * zeta) / gamma0_dPhi  # theta' = kappa1 xi2 with xi2 = -sqrt(2 zeta)
        qdot, qddot, u, forces = zip(
            *(
                self._dynamics_on_Z(t, dPhi[:, j], d2Phi[:, j], gamma0_dPhi[j], theta_dot[j])
                for j, t in enumerate(terms)
            )
        )
        return Motion(
            s=s,
            theta=theta,
            theta_dot=theta_dot,
            q=Phi,
            qdot=np.array(qdot).T,
            qddot=np.array(qddot).T,
            u=np.array(u).T,
            stance_force=np.array(forces).T,
            swing_foot=np.array([t.swing_foot for t in terms]).T,
            gamma0_dPhi=gamma0_dPhi,
        )
