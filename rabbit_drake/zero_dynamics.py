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


@dataclass(frozen=True)
class StepProfile:
    """Quantities along one step of the periodic motion on Z, at the quadrature nodes."""

    theta: np.ndarray
    time: np.ndarray  # time since the impact
    q: np.ndarray  # 5 x nodes
    qdot: np.ndarray
    qddot: np.ndarray
    u: np.ndarray  # 4 x nodes, feed-forward torques on Z
    stance_force: np.ndarray  # 2 x nodes, (F_T, F_N)
    swing_foot: np.ndarray  # 2 x nodes, (p2h, p2v)
    step_time: object
    torque_integral: object  # integral of |u|^2 dt over the step


class ZeroDynamics:
    """The hybrid zero dynamics of virtual constraints (alpha, theta+, theta-) on a model.

    On Z, q = Phi(theta) = H^-1 [hd(theta); theta]; with xi1 = theta and
    xi2 = gamma0(q) q' (angular momentum about the stance foot),
    xi1' = kappa1 xi2 and xi2' = kappa2 (WGK eq. 56); zeta = xi2^2 / 2.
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
        """max of V_zero over the step (at the nodes; refined by interpolation for floats)."""
        j = int(np.argmax(value(self.V_zero)))
        if is_autodiff(self.V_zero):
            return self.V_zero[j]
        s_fine = np.linspace(0.0, 1.0, 2001)
        t_nodes = 2 * self.s - 1
        coeffs = chebyshev.chebfit(t_nodes, self.V_zero, len(self.s) - 1)
        return max(float(self.V_zero[j]), float(chebyshev.chebval(2 * s_fine - 1, coeffs).max()))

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
        """The motion on Z from zeta+, with the torques and ground reaction it needs."""
        theta_dot = self.theta_dot(zeta_plus, zeta_floor)
        m = self.model.params.total_mass
        g = np.array([0.0, -self.model.params.gravity])
        qdot, qddot, u, forces, feet = [], [], [], [], []
        for j, t in enumerate(self._terms):
            td2 = theta_dot[j] ** 2
            gamma0 = t.D[NQ - 1]
            # Unactuated row of D q'' + C q' + G = B u gives theta''.
            theta_ddot = (
                -(td2 * (gamma0 @ self.d2Phi[:, j] + t.Cv[NQ - 1]) + t.G[NQ - 1]) / self.gamma0_dPhi[j]
            )
            qdd = self.dPhi[:, j] * theta_ddot + self.d2Phi[:, j] * td2
            qdot.append(self.dPhi[:, j] * theta_dot[j])
            qddot.append(qdd)
            u.append((t.D @ qdd + td2 * t.Cv + t.G)[:NU])
            forces.append(m * (t.J_com @ qdd + td2 * t.com_bias) - m * g)
            feet.append(t.swing_foot)
        u = np.array(u).T
        time = self.dtheta * matmul(self._Q, 1.0 / theta_dot)
        torque_integral = self.dtheta * (self._Q[-1] @ (np.sum(u * u, axis=0) / theta_dot))
        return StepProfile(
            self.theta,
            time,
            self.Phi,
            np.array(qdot).T,
            np.array(qddot).T,
            u,
            np.array(forces).T,
            np.array(feet).T,
            time[-1],
            torque_integral,
        )
