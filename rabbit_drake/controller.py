"""The within-stride HZD controller: computed torque on the virtual constraints (paper section II)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer
from scipy.linalg import lapack

from . import autodiff
from .impact import rigid_impact
from .lifetimes import weak
from .model import H0, NQ, NU, B, H_inv, R, RabbitModel, c
from .params import RabbitParams
from .plant import SupportSolve
from .virtual_constraints import Bezier, Gait, validate_delta_alpha
from .walking import StepRecord, declare_scratch


@dataclass(frozen=True)
class FiniteTime:
    """Bhat-Bernstein finite-time stabiliser v = psi(y, eps y') / eps^2, 0 < a < 1 (WGK sec. III.C)."""

    a: float = 0.9
    epsilon: float = 0.1

    def __post_init__(self):
        if not (0 < self.a < 1):
            raise ValueError(f"FiniteTime.a must be in (0, 1), got {self.a!r}")
        if not (np.isfinite(self.epsilon) and self.epsilon > 0):
            raise ValueError(f"FiniteTime.epsilon must be positive, got {self.epsilon!r}")

    def __call__(self, y, ydot) -> np.ndarray:
        """v for outputs y and their rates y', elementwise (numpy broadcasting): with x1 = y, x2 = eps y',
        phi = x1 + sign(x2) |x2|^(2-a) / (2-a), psi = -sign(x2) |x2|^a - sign(phi) |phi|^(a/(2-a))."""
        try:
            y, ydot = np.broadcast_arrays(np.asarray(y, dtype=float), np.asarray(ydot, dtype=float))
        except ValueError:
            raise ValueError(
                f"FiniteTime: y and ydot must have one shape (or broadcast to one), got "
                f"{np.shape(y)} and {np.shape(ydot)}"
            ) from None
        return np.reshape(self.values(y.ravel().tolist(), ydot.ravel().tolist()), y.shape)

    def values(self, y: list[float], ydot: list[float]) -> list[float]:
        """v as Python floats, element by element.

        The law calls this at every derivative evaluation: on its four outputs, Python floats cost a
        quarter of numpy's ufuncs on 4-vectors. |x2| from 1e154 on (a wild trial state of the
        integrator) counts as infinite: |x2|^(2-a) would overflow, where Python raises.
        """
        a, eps = self.a, self.epsilon
        b, e2, copysign = 2 - a, eps**2, math.copysign
        v = []
        for x1, rate in zip(y, ydot):
            x2 = eps * rate
            m = abs(x2)
            m_b = math.inf if m >= 1e154 else m**b
            phi = x1 + copysign(m_b, x2) / b
            v.append((-copysign(m**a, x2) - copysign(abs(phi) ** (a / b), phi)) / e2)
        return v


@dataclass(frozen=True)
class PD:
    """v = -kp y - kd y'."""

    kp: float = 400.0
    kd: float = 40.0

    def __post_init__(self):
        for name in ("kp", "kd"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"PD.{name} must be positive, got {v!r}")

    def __call__(self, y, ydot):
        return -self.kp * y - self.kd * ydot


@dataclass(frozen=True)
class SampledData:
    """A digital controller, as on the robot: sampling, delay and measurement.

    - ``period`` (s): the controller samples the joint angles and updates the torques every
      period; the torques are held in between (zero-order hold).
    - ``delay`` (samples): torques computed at sample k are applied from sample k + delay
      (computation and communication latency); 0 applies them at once.
    - ``encoder_resolution`` (rad): measured angles are rounded to multiples of it.
    - ``sensor_noise`` (rad): standard deviation of Gaussian noise added to the measured angles
      before rounding; the noise of sample k (k = 1, 2, ...; 0: the reading before the run) comes
      from ``numpy.random.default_rng((seed, k))``, so a run is the same whatever runs beside it.
    - Velocities are backward differences of the measured angles, as on the real robot, except
      across an impact: the first sample after one maps the last estimate through the
      controller's impact model (a difference spanning the jump in velocity would be meaningless).
    """

    period: float
    delay: int = 0
    encoder_resolution: float | None = None
    sensor_noise: float | None = None
    seed: int = 0

    def __post_init__(self):
        p = self.period
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (math.isfinite(p) and 0 < p <= 0.1):
            raise ValueError(f"control period must be in (0, 0.1] s, got {p!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or not 0 <= self.delay <= 100:
            raise ValueError(
                f"control delay must be an integer number of samples in 0..100, got {self.delay!r}"
            )
        for name in ("encoder_resolution", "sensor_noise"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0)):
                raise ValueError(
                    f"{name.replace('_', ' ')} must be a positive number of rad or None, got {v!r}"
                )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")

    def measure(self, q: np.ndarray, k: int) -> np.ndarray:
        """The joint angles the controller reads at sample k."""
        if self.sensor_noise is not None:
            q = q + np.random.default_rng((self.seed, k)).normal(0.0, self.sensor_noise, q.shape)
        if self.encoder_resolution is not None:
            q = np.rint(q / self.encoder_resolution) * self.encoder_resolution  # np.round, as a ufunc
        return q


class LawCurves:
    """The virtual constraints at one alpha as the law evaluates them (`HzdController.curves_at`).

    hd, dhd/dtheta and d2hd/dtheta2 = ``power`` @ s^k (k = 0..M): the Bezier polynomials' power
    basis with the rows of the derivatives scaled by ds/dtheta. As the controller's cache value it
    also keeps the torques last computed on it with the state they belong to: Drake re-evaluates
    the torques whenever the time changes, also at the same state (the first stage of an
    integrator step is the last stage of the previous one), so the state is the key.
    """

    __slots__ = ("w", "bezier", "power", "exponents", "key", "u", "shared")

    def __init__(self, bezier: Bezier, rate: float, w: float = float("nan")):
        self.w = w  # the w they are at (NaN: curves given directly)
        self.bezier = bezier
        n = bezier.alpha.shape[0]
        power, exponents = bezier.power_basis
        self.power = power * np.repeat([1.0, rate, rate * rate], n)[:, None]
        self.exponents = exponents.astype(float)  # s ** float: no cast at every call
        self.key = self.u = None
        self.shared = False  # the dynamics input has a value (once it has, it always has)


class HzdController(LeafSystem):
    """Drives y = H0 q - hd(s(q), alpha + w delta_alpha) to zero by computed torque.

    u = (LgLfh)^-1 (v(y, y') - Lf2h), with LgLfh = J_y D^-1 B and
    Lf2h = -J_y D^-1 (C q' + G) - d2hd/dtheta2 (c q')^2 computed on the
    controller's own model (which may differ from the plant: experiment B).

    Input ports:
      - ``state`` (10): (q, q') of the plant.
      - ``w`` (1): the event-based parameter of eq. (13); zero when unconnected.
      - ``step_record`` (19, with `sampled` only): the walker's step record, whose step count
        tells the digital controller when the legs were relabelled.
      - ``dynamics`` (abstract `SupportSolve`, optional): D^-1 [B, C q' + G] of the
        controller's model at some state. Connect it to the plant's ``dynamics`` output only
        when the plant's model is the controller's: the controller uses it when it was computed
        at the state on its ``state`` input (so a sensor model between plant and controller still
        counts), and computes its own from its model otherwise, or when unconnected.

    State:
      - continuous (with `torque_limit`, continuous mode): the time spent with a torque
        saturated, s;
      - discrete (with `sampled`): group 0, the torques waiting in the delay line (delay rows of 4,
        oldest first), the previous measured angles and velocity estimate, the sample count, the
        walker's step count it is labelled for and an after-impact flag; group 1, the torques
        applied now (the ``u`` output, relabelled from an impact on); group 2, the saturated time
        (a state output port).

    Output ports:
      - ``u`` (4): joint torques, N m (clipped to +-torque_limit when given).
      - ``outputs`` (8): (y, y') at the plant's true state.
      - ``saturated_time`` (1): time so far during which at least one torque was clipped, s.

    Continuous by default (u at every integrator stage); with `sampled` a periodic unrestricted
    update at `sampled.period` (see `SampledData`). A derivative evaluation never raises: where
    the decoupling matrix is singular (a wild trial state of the integrator) the torques are NaN,
    so an error-controlled integrator rejects the step and retries with a smaller one.
    The default stabiliser is PD (smooth, so error-controlled integrators take long steps);
    `FiniteTime()` is the paper's choice.
    """

    def __new__(cls, gait=None, *, torque_limit=None, sampled=None, **options):
        # Only a continuous controller with a torque limit has a continuous state (the saturated
        # time), so only it overrides DoCalcTimeDerivatives: Drake calls a Python override at every
        # derivative evaluation, even for a system without continuous state.
        if cls is HzdController and torque_limit is not None and sampled is None:
            cls = _SaturatingHzdController
        return super().__new__(cls)

    def __init__(
        self,
        gait: Gait,
        *,
        model_params: RabbitParams | None = None,
        stabiliser: FiniteTime | PD | None = None,
        delta_alpha=None,
        torque_limit: float | None = None,
        sampled: SampledData | None = None,
    ):
        super().__init__()
        if not isinstance(gait, Gait):
            raise ValueError(f"gait must be a Gait, got {type(gait).__name__}")
        self.gait = gait
        self.model = RabbitModel(model_params if model_params is not None else gait.params)
        self.stabiliser = stabiliser if stabiliser is not None else PD()
        if not isinstance(self.stabiliser, (FiniteTime, PD)):
            raise ValueError("stabiliser must be FiniteTime(...) or PD(...)")
        M = gait.order
        self.delta_alpha = validate_delta_alpha(gait.delta_alpha if delta_alpha is None else delta_alpha, M)
        if torque_limit is not None and (
            isinstance(torque_limit, bool) or not (np.isfinite(torque_limit) and torque_limit > 0)
        ):
            raise ValueError(f"torque_limit must be a positive number of N m or None, got {torque_limit!r}")
        self.torque_limit = None if torque_limit is None else float(torque_limit)
        if sampled is not None and not isinstance(sampled, SampledData):
            raise ValueError(f"sampled must be a SampledData or None, got {type(sampled).__name__}")
        self.sampled = sampled
        self._dtheta = gait.theta_minus - gait.theta_plus
        self._rate = 1.0 / self._dtheta
        self.check_regular()
        # (theta, theta') = (c q, c q') from x = (q, q').
        self._phase = np.zeros((2, 2 * NQ))
        self._phase[0, :NQ] = self._phase[1, NQ:] = c
        if isinstance(self.stabiliser, PD):
            # -kp q[:4] - kd q'[:4]: the stabiliser's part that does not depend on the curves.
            self._pd_gain = np.zeros((NU, 2 * NQ))
            self._pd_gain[:, :NU] = -self.stabiliser.kp * np.eye(NU)
            self._pd_gain[:, NQ : NQ + NU] = -self.stabiliser.kd * np.eye(NU)

        self._state = self.DeclareVectorInputPort("state", 2 * NQ)
        self._w = self.DeclareVectorInputPort("w", 1)
        self._dynamics = self.DeclareAbstractInputPort("dynamics", AbstractValue.Make(SupportSolve()))
        state = {self.time_ticket(), self._state.ticket()}
        self._workspace = declare_scratch(self, "workspace (per-context scratch model)", self.model.fork)
        # The Bezier curves at alpha + w delta_alpha: w changes once per step.
        self._curves = self.DeclareCacheEntry(
            "virtual constraints at w",
            ValueProducer(
                allocate=weak(lambda: AbstractValue.Make(self.curves_at(0.0))), calc=weak(self._calc_curves)
            ),
            prerequisites_of_calc={self._w.ticket()},
        )
        # The support solve on the controller's own model (when it does not share the plant's): a
        # per-Context SupportSolve, which keeps the solve of the last state it was filled at, so
        # the torques' own cache entry is all Drake needs to track (one Python call fewer).
        self._own_support = declare_scratch(
            self, "support solve of the controller's model", lambda: SupportSolve(self.model.fork())
        )
        if sampled is None:
            deps = state | {self._w.ticket(), self._dynamics.ticket()}
            if self.torque_limit is None:
                self.DeclareVectorOutputPort(
                    "u",
                    NU,
                    weak(lambda c, o: o.SetFromVector(self._demand_now(c))),
                    prerequisites_of_calc=deps,
                )
            else:
                self._demand = self.DeclareCacheEntry(
                    "torques before the limit",
                    ValueProducer(
                        allocate=lambda: AbstractValue.Make(np.zeros(NU)), calc=weak(self._calc_demand)
                    ),
                    prerequisites_of_calc=deps,
                )
                self.DeclareVectorOutputPort(
                    "u",
                    NU,
                    weak(lambda c, o: o.SetFromVector(self.clip(self._demand.Eval(c)))),
                    prerequisites_of_calc={self._demand.ticket()},
                )
            if self.torque_limit is not None:
                self._saturation = self.DeclareContinuousState(1)
                self.DeclareStateOutputPort("saturated_time", self._saturation)
            else:
                self.DeclareVectorOutputPort(
                    "saturated_time",
                    1,
                    lambda c, o: o.SetAtIndex(0, 0.0),
                    prerequisites_of_calc={self.nothing_ticket()},
                )
        else:
            # Group 0: delay line (delay x 4, oldest first), previous measured q (5) and velocity
            # estimate (5), sample count, the walker's step count the state is labelled for.
            n = NU * sampled.delay
            self._layout = {
                "line": slice(0, n),
                "q_prev": slice(n, n + NQ),
                "v_prev": slice(n + NQ, n + 2 * NQ),
                "count": n + 2 * NQ,
                "steps": n + 2 * NQ + 1,
                "impact": n + 2 * NQ + 2,  # 1 after an impact, until the next sample
            }
            self._digital = self.DeclareDiscreteState(n + 2 * NQ + 3)
            self._applied = self.DeclareDiscreteState(NU)
            self._saturated_time = self.DeclareDiscreteState(1)
            self._record = self.DeclareVectorInputPort("step_record", StepRecord.SIZE)
            self.DeclareInitializationDiscreteUpdateEvent(self._initialise_sampling)
            # An unrestricted update, so that the new torques are in the context before the
            # discrete updates of the same instant: the plant's check where the integrator step
            # starts then sees the force they produce (all discrete updates of one instant are
            # computed from one context, which would hold the torques of the previous sample).
            self.DeclarePeriodicUnrestrictedUpdateEvent(sampled.period, 0.0, self._sample)
            # At an impact the legs are relabelled (q+ = R q-): the held torques stay on the same
            # physical motors, and the previous reading is relabelled for the next difference. The
            # port and the next sample read the state relabelled for the walker's step now
            # (`_relabelled`), and the sample stores it so: the torques are relabelled from the
            # impact on (the plant's check at that instant reads them). Cached on the discrete
            # state and the step record, so computed once per sample and per impact.
            self.DeclareVectorOutputPort(
                "u",
                NU,
                weak(
                    lambda context, output: output.SetFromVector(
                        self._relabelled(context, self._step_count(context))[1]
                    )
                ),
                prerequisites_of_calc={self.xd_ticket(), self._record.ticket()},
            )
            self.DeclareStateOutputPort("saturated_time", self._saturated_time)
        self.DeclareVectorOutputPort(
            "outputs", 2 * NU, weak(self._calc_outputs), prerequisites_of_calc=state | {self._w.ticket()}
        )

    # ------------------------------------------------------------------ ports
    def get_state_input_port(self):
        return self._state

    def get_w_input_port(self):
        return self._w

    def get_dynamics_input_port(self):
        return self._dynamics

    def get_u_output_port(self):
        return self.GetOutputPort("u")

    def get_outputs_output_port(self):
        return self.GetOutputPort("outputs")

    def get_saturated_time_output_port(self):
        return self.GetOutputPort("saturated_time")

    def check_regular(self, samples: int = 41, max_condition: float = 1e8) -> float:
        """Largest condition number of LgLfh on Z over the step; ValueError if singular."""
        curves = Bezier(self.gait.alpha)
        phases = np.linspace(-0.05, 1.05, samples)
        LgLfh = []
        for s in phases:
            b, db, _ = curves(float(s))
            theta = self.gait.theta_plus + s * self._dtheta
            q = H_inv @ np.concatenate([b, [theta]])
            J_y = H0 - np.outer(db / self._dtheta, c)
            LgLfh.append((J_y, self.model.mass_matrix(q)))
        # The solves and condition numbers of all samples at once (numpy's stacked linear algebra).
        J_y, D = (np.array(m) for m in zip(*LgLfh))
        conds = np.linalg.cond(J_y @ np.linalg.solve(D, B))
        bad = ~np.isfinite(conds) | (conds > max_condition)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"alpha of gait {self.gait.name!r} is not regular: the decoupling matrix LgLfh is "
                f"singular (condition number {conds[k]:.3g}) at s = {phases[k]:.2f}"
            )
        return float(conds.max())

    # ------------------------------------------------------------ cache entries
    def _w_value(self, context) -> float:
        return float(self._w.Eval(context)[0]) if self._w.HasValue(context) else 0.0

    def _calc_curves(self, context, value):
        # Drake invalidates w with every discrete update of the diagram (each sample of a digital
        # controller), though w itself changes only at impacts: rebuild only for a new w.
        w = self._w_value(context)
        if value.get_value().w != w:
            value.set_value(self.curves_at(w))

    # ---------------------------------------------------------------- the law
    def terms(self, q, qdot, w: float = 0.0, curves: Bezier | None = None):
        """y, y', dhd/dtheta and d2hd/dtheta2 (c q')^2 at alpha + w delta_alpha (or on `curves`).

        With H0 = [I 0], y = q[:4] - hd and J_y = H0 - (dhd/dtheta) c.
        """
        if curves is None:
            curves = Bezier(self.gait.alpha + w * self.delta_alpha)
        s = float((c @ q - self.gait.theta_plus) / self._dtheta)
        b, db, d2b = curves(s)
        dhd = db / self._dtheta
        theta_dot = c @ qdot
        return q[:NU] - b, qdot[:NU] - dhd * theta_dot, dhd, d2b * (theta_dot / self._dtheta) ** 2

    def curves_at(self, w: float) -> LawCurves:
        """The virtual constraints at alpha + w delta_alpha, ready for `law`."""
        return LawCurves(Bezier(self.gait.alpha + w * self.delta_alpha), self._rate, w)

    def law(self, x: np.ndarray, X: np.ndarray, curves: Bezier | LawCurves) -> np.ndarray:
        """u = (J_y D^-1 B)^-1 (v + J_y D^-1 (C q' + G) + d2hd/dtheta2 (c q')^2), unclipped.

        `X` = D^-1 [B, C q' + G] at the state x = (q, q'); J_y = H0 - (dhd/dtheta) c. NaN where
        LgLfh = J_y D^-1 B is singular. With PD, v = -kp (q[:4] - hd) - kd (q'[:4] - dhd/dtheta c q')
        enters as -kp q[:4] - kd q'[:4] + (kp, kd c q', (c q')^2) applied to (hd, dhd, d2hd).
        """
        if not isinstance(curves, LawCurves):
            curves = LawCurves(curves, self._rate)
        # On AutoDiffXd (`floquet`) the products with constant matrices go through the value and gradient
        # arrays (`autodiff.matmul`), not an object operation per scalar.
        ad = x.dtype == object
        dot = autodiff.matmul if ad else np.ndarray.dot
        theta, theta_dot = dot(self._phase, x).tolist()
        s = (theta - self.gait.theta_plus) * self._rate
        powers = autodiff.powers(s, curves.exponents.size) if ad else s**curves.exponents
        terms = dot(curves.power, powers)
        dhd = terms[NU : 2 * NU]
        J_y_X = X[:NU] - dhd[:, None] * dot(c, X)
        if isinstance(self.stabiliser, PD):
            weights = np.array((self.stabiliser.kp, self.stabiliser.kd * theta_dot, theta_dot * theta_dot))
            rhs = dot(self._pd_gain, x) + weights.dot(terms.reshape(3, NU))
        else:  # FiniteTime, in Python floats: y = q[:4] - hd, y' = q'[:4] - dhd/dtheta theta'
            xs, hd = x.tolist(), terms.tolist()
            y = [xs[i] - hd[i] for i in range(NU)]
            ydot = [xs[NQ + i] - hd[NU + i] * theta_dot for i in range(NU)]
            v = self.stabiliser.values(y, ydot)
            w2 = theta_dot * theta_dot
            rhs = np.array([v[i] + w2 * hd[2 * NU + i] for i in range(NU)])
        if J_y_X.dtype == object:  # AutoDiffXd (the variational equations, `floquet`)
            try:
                return autodiff.solve(J_y_X[:, :NU], rhs + J_y_X[:, NU])
            except np.linalg.LinAlgError:
                return np.full(NU, np.nan)
        _, _, u, info = lapack.dgesv(J_y_X[:, :NU], rhs + J_y_X[:, NU])
        return u if info == 0 else np.full(NU, np.nan)

    def torques(self, q, qdot, w: float = 0.0) -> np.ndarray:
        """The torques at a state, on the controller's own model (for analysis; clipped like `u`)."""
        x = np.concatenate([np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)])
        u = self.law(x, self.model.support_solve(x), self.curves_at(w))
        return self.clip(u)

    def clip(self, u: np.ndarray) -> np.ndarray:
        """u saturated to +-torque_limit (unchanged without a limit)."""
        if self.torque_limit is None:
            return u
        # Two ufuncs: np.clip's Python layer costs more than the clipping (a digital controller
        # clips at every sample).
        return np.minimum(np.maximum(u, -self.torque_limit), self.torque_limit)

    def _saturated(self, u: np.ndarray) -> bool:
        return self.torque_limit is not None and bool(np.abs(u).max() > self.torque_limit)

    # ------------------------------------------------------- continuous mode
    def _demand_now(self, context) -> np.ndarray:
        """The law at the state input's value; D^-1 [B, C q' + G] from the ``dynamics`` input when that
        was computed at this very state (the plant's, with the controller on the plant's model), else
        from the controller's own model (a sensor between plant and controller, say)."""
        curves = self._curves.Eval(context)
        x = self._state.Eval(context)
        key = x.tobytes()
        if key != curves.key:
            support = None
            if curves.shared or self._dynamics.HasValue(context):
                # A connected (or fixed) input port keeps its value: ask Drake only until it has one.
                curves.shared = True
                shared = self._dynamics.Eval(context)
                if shared.key == key:
                    support = shared
            if support is None:
                support = self._own_support.Eval(context).fill(x)
            curves.u = self.law(x, support.solve, curves)
            curves.key = key
        return curves.u

    def _calc_demand(self, context, value):
        value.set_value(self._demand_now(context))

    def _calc_outputs(self, context, output: BasicVector):
        x = self._state.Eval(context)
        y, ydot, _, _ = self.terms(x[:NQ], x[NQ:], curves=self._curves.Eval(context).bezier)
        output.SetFromVector(np.concatenate([y, ydot]))

    # ---------------------------------------------------------- sampled mode
    def _initialise_sampling(self, context, discrete_state):
        # As if the controller had already sampled one period earlier along the initial velocity.
        x = self._state.Eval(context)
        xd = discrete_state.get_mutable_vector(0).get_mutable_value()
        xd[self._layout["q_prev"]] = self.sampled.measure(x[:NQ] - self.sampled.period * x[NQ:], 0)
        xd[self._layout["v_prev"]] = x[NQ:]
        xd[self._layout["count"]] = 0
        xd[self._layout["line"]] = 0.0
        xd[self._layout["steps"]] = self._step_count(context)
        xd[self._layout["impact"]] = 0.0
        discrete_state.get_mutable_vector(1).SetZero()
        discrete_state.get_mutable_vector(2).SetZero()
        return EventStatus.Succeeded()

    def _step_count(self, context) -> int:
        return int(self._record.Eval(context)[StepRecord.STEP_COUNT]) if self._record.HasValue(context) else 0

    def _relabelled(self, context, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Discrete groups 0 and 1 (the applied torques) of the context, relabelled for `steps`
        impacts (R once per impact since they were labelled); the context's own values, not
        copies, when they are labelled for `steps` already."""
        L = self._layout
        xd, applied = context.get_discrete_state(0).get_value(), context.get_discrete_state(1).get_value()
        labelled = int(xd[L["steps"]])
        if steps == labelled:
            return xd, applied
        xd = xd.copy()
        xd[L["impact"]] = 1.0
        if (steps - labelled) % 2:
            legs = [1, 0, 3, 2]  # (q31, q32, q41, q42) -> (q32, q31, q42, q41)
            xd[L["line"]] = xd[L["line"]].reshape(-1, NU)[:, legs].reshape(-1)
            xd[L["q_prev"]] = R @ xd[L["q_prev"]]
            applied = applied[legs]
        xd[L["steps"]] = steps
        return xd, applied

    def _sample(self, context, state):
        discrete_state = state.get_mutable_discrete_state()
        L = self._layout
        old, _ = self._relabelled(context, self._step_count(context))  # the applied torques are new
        k = int(old[L["count"]])
        q = self.sampled.measure(self._state.Eval(context)[:NQ], k + 1)
        model = self._workspace.Eval(context)
        if old[L["impact"]]:
            # The difference would span an impact: map the last estimate through the controller's
            # impact model instead (pre-impact labels are R q), as a model-based controller would.
            v = rigid_impact(model, R @ q, old[L["v_prev"]]).v_plus
        else:
            v = (q - old[L["q_prev"]]) / self.sampled.period
        x = np.concatenate([q, v])
        u = self.law(x, model.support_solve(x), self._curves.Eval(context))
        if not math.isfinite(u.sum()):
            u = np.zeros(NU)  # a singular measurement: the digital controller applies no torque
        new = discrete_state.get_mutable_vector(0).get_mutable_value()
        held = self.clip(u)
        if self.sampled.delay:  # the oldest waiting torques are applied now; these wait
            line = old[L["line"]]
            held, new[L["line"]] = line[:NU], np.concatenate([line[NU:], held])
        discrete_state.get_mutable_vector(1).SetFromVector(held)
        new[L["q_prev"]] = q
        new[L["v_prev"]] = v
        new[L["count"]] = k + 1
        new[L["steps"]] = old[L["steps"]]
        new[L["impact"]] = 0.0
        if self._saturated(u):
            discrete_state.get_mutable_vector(2).SetAtIndex(
                0, context.get_discrete_state(2).GetAtIndex(0) + self.sampled.period
            )
        return EventStatus.Succeeded()


class _SaturatingHzdController(HzdController):
    """An `HzdController` with a torque limit in continuous mode (what `HzdController(...)` makes)."""

    def DoCalcTimeDerivatives(self, context, derivatives):
        # The saturated time integrates the indicator of a clipped torque.
        saturated = self._saturated(self._demand.Eval(context))
        derivatives.get_mutable_vector().SetAtIndex(0, 1.0 if saturated else 0.0)
