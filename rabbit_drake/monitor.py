"""Per-step figures of a walk, computed inside the diagram from the values the plant received.

`StepMonitor` is wired to the ports that drive the plant and to those the plant outputs: the torques
after the controller's limit, the stance foot's force, the swing foot's position, the saturated time,
the PI supervisor's state, the walker's step record and its state (for the phase s of the step). At
the start of every integrator step it samples each quantity, and at an impact it also samples the
instant before it (a per-step unrestricted update, computed from the context before the impact is
applied), so a step's figures are extrema over values the plant actually had: with a torque limit
L its peak torque is at most L, exactly.

Between the ends of integrator steps (some 20 ms apart) an extremum would be missed. So the monitor
predicts the time of each quantity's next extremum from its last two samples and its live value
(the vertex of the parabola through them: ``time_to_extremum``), and `simulation.advance` ends an
integrator step there, and again from the new samples, until the last sample is within the
quantity's tolerance of the predicted extremum (a parameter of the context, relative or absolute
below 1: `set_tolerance`; `closed_loop.walk` sets the integrator's accuracy, below which a figure's
last digits would be the integrator's error).
With a digital controller (the torques are held between samples and the forces jump at each) and on
compliant ground (stiff contact forces, integrator steps of a few ms) it only samples
(``predict=False``); with held torques it samples both sides of every sample instant (``held``), and
on compliant ground a step starts at the new stance foot's touchdown, where its force is not yet a
stance force (``touchdown``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from .lifetimes import weak
from .walking import StepRecord

DEFAULT_TOLERANCE = 1e-8  # relative (absolute below 1): how close a sample comes to a predicted extremum
MIN_LANDING = 1e-7  # s: a predicted extremum nearer than this is where the last sample is
SWING_EDGE = 1e-3  # the swing-foot height ratio p2v / (s (1 - s)) is sampled for s (1 - s) above this


def _parabola_peak(x1: float, x2: float, y1: float, y2: float, y3: float):
    """(tau, rise) of the maximum ahead of the parabola through (x1, y1), (x2, y2), (0, y3), x1 < x2 < 0;
    (inf, 0) without one."""
    d2 = (y2 - y3) / x2
    a = ((y1 - y2) / (x1 - x2) - d2) / x1  # half the second derivative
    slope = d2 - a * x2  # at 0
    if not (a < 0 < slope):  # NaN, a minimum, or a maximum passed
        return math.inf, 0.0
    return slope / (-2 * a), slope * slope / (-4 * a)


def _cubic_peak(x0: float, x1: float, x2: float, y0: float, y1: float, y2: float, y3: float):
    """(tau, rise) of the nearest maximum ahead of the cubic through (x_i, y_i) and (0, y3), x0 < x1 <
    x2 < 0: its distance tau > 0 and its height over y3; (inf, 0) without one (or with a NaN)."""
    # Newton's divided differences from the live point backwards, as a power series in x:
    # p(x) = y3 + B x + C x^2 + D x^3.
    f32 = (y2 - y3) / x2
    f21 = (y1 - y2) / (x1 - x2)
    f10 = (y0 - y1) / (x0 - x1)
    f321 = (f21 - f32) / x1
    f210 = (f10 - f21) / (x0 - x2)
    D = (f210 - f321) / x0
    C = f321 - D * (x2 + x1)
    B = f32 - f321 * x2 + D * x2 * x1
    if not B > 0:  # falling now (or NaN): no maximum ahead
        return math.inf, 0.0
    # p'(x) = B + 2 C x + 3 D x^2 = 0 at a maximum: p'' = 2 C + 6 D x < 0.
    if abs(3 * D * B) <= 1e-12 * C * C:
        roots = (-B / (2 * C),) if C < 0 else ()
    else:
        disc = C * C - 3 * D * B
        if disc < 0:
            return math.inf, 0.0
        q = -(C + math.copysign(math.sqrt(disc), C))
        roots = (q / (3 * D), B / q) if q != 0 else ()
    ahead = [x for x in roots if x > 0 and 2 * C + 6 * D * x < 0]
    if not ahead:
        return math.inf, 0.0
    x = min(ahead)
    return x, x * (B + x * (C + x * D))


@dataclass(frozen=True)
class StepResult:
    """One step of a run, as the step monitor recorded it (the CLI's rows, report.json's steps).

    Units: s, m, m/s, N m, N, N s. ``peak_torques`` per actuated joint, ``peak_torque`` their largest;
    ``min_swing_height_ratio`` is the smallest p2v / (s (1 - s)) of the swing foot (m; > 0: it kept
    clear of the ground, as the zero dynamics' figure); ``impulse_ratio`` |I_T| / I_N of the impact
    that ended the step; ``setpoint``, ``w`` and ``e`` the PI supervisor's for the step (None, 0, 0
    without one).
    """

    step: int
    t_impact: float
    step_length: float
    step_time: float
    rate: float
    peak_torque: float
    min_normal_force: float
    max_friction_ratio: float
    impulse_normal: float
    impulse_tangential: float
    saturated_time: float = 0.0
    setpoint: float | None = None
    w: float = 0.0
    e: float = 0.0
    peak_torques: tuple[float, ...] = ()
    min_swing_height_ratio: float = math.nan
    impulse_ratio: float = math.nan

    def to_dict(self) -> dict:
        out = asdict(self)
        out["peak_torques"] = list(self.peak_torques)
        return out


class _Current:
    """Layout of the monitor's discrete group 0: the step in progress."""

    ROWS = 7  # |u_i| (4), -F_N, |F_T| / F_N, -p2v / (s (1 - s)): each maximised
    T_FIRST, T_PREV, T_LAST, STEP, T_START, SAT_START, W, E, ETA_STAR = range(9)
    BEST = slice(9, 9 + ROWS)
    G_FIRST = slice(9 + ROWS, 9 + 2 * ROWS)  # the values at T_FIRST, T_PREV and T_LAST
    G_PREV = slice(9 + 2 * ROWS, 9 + 3 * ROWS)
    G_LAST = slice(9 + 3 * ROWS, 9 + 4 * ROWS)
    SIZE = 9 + 4 * ROWS


class _Done:
    """Layout of the monitor's discrete group 1: the last step it completed (step 0: none yet)."""

    STEP, T_IMPACT, LENGTH, TIME, MIN_FN, MAX_RATIO, MIN_HEIGHT = range(7)
    IMPULSE_T, IMPULSE_N, SATURATED, SETPOINT, W, E = range(7, 13)
    PEAKS = slice(13, 17)
    PRE_IMPACT = slice(17, 17 + StepRecord.PRE_IMPACT_STATE.stop - StepRecord.PRE_IMPACT_STATE.start)
    SIZE = PRE_IMPACT.stop


class StepMonitor(LeafSystem):
    """Samples what the plant receives and outputs, and keeps each step's extrema (see the module).

    Input ports:
      - ``u`` (nu): the torques the plant receives (the controller's output, after its limit), N m.
      - ``stance_force`` (2): (F_T, F_N) on the stance foot, N.
      - ``swing_foot`` (2): (p2h, p2v) of the swing foot from the stance foot, m.
      - ``state`` (2 nq): the walker's (q, q'), for the phase s = (c q - theta+) / (theta- - theta+).
      - ``saturated_time`` (1): the controller's time with a torque at its limit so far, s.
      - ``step_record``: the walker's step record (`walking.StepRecord`).
      - ``guard`` (1): the walker's heel-strike witness value (<= 0 where an impact is applied).
      - ``pi_state`` (4, optional): the supervisor's (e, w, eta, eta*).

    State (discrete): group 0, the step in progress (its last two samples of every quantity, the
    best so far, the predictions followed); group 1, the last step completed (``last_step``).

    Output ports:
      - ``last_step`` (`_Done.SIZE`): the figures of the last step completed (`step_result`).
      - ``time_to_extremum`` (1): the time to the next extremum worth a sample (infinity: none).
    """

    def __init__(
        self,
        nu: int,
        nx: int,
        phase_row,
        theta_plus: float,
        theta_minus: float,
        *,
        predict: bool = True,
        held: bool = False,
        touchdown: bool = False,
    ):
        super().__init__()
        if nu != 4:
            raise ValueError(f"the step monitor's layout has 4 torques, got {nu}")
        self.nu, self.predict, self.held, self.touchdown = nu, bool(predict), bool(held), bool(touchdown)
        self._phase = np.asarray(phase_row, dtype=float)
        self._theta_plus, self._dtheta = float(theta_plus), float(theta_minus - theta_plus)
        self._u = self.DeclareVectorInputPort("u", nu)
        self._force = self.DeclareVectorInputPort("stance_force", 2)
        self._swing = self.DeclareVectorInputPort("swing_foot", 2)
        self._state = self.DeclareVectorInputPort("state", nx)
        self._saturated = self.DeclareVectorInputPort("saturated_time", 1)
        self._record = self.DeclareVectorInputPort("step_record", StepRecord.SIZE)
        self._guard = self.DeclareVectorInputPort("guard", 1)
        self._pi = self.DeclareVectorInputPort("pi_state", 4)
        self._quantities = self.DeclareCacheEntry(
            "quantities",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros(_Current.ROWS)), calc=weak(self._calc_quantities)
            ),
            prerequisites_of_calc={p.ticket() for p in (self._u, self._force, self._swing, self._state)},
        )
        initial = np.full(_Current.SIZE, np.nan)
        self._current = self.DeclareDiscreteState(initial)
        self._current_group = int(self._current)
        self._done = self.DeclareDiscreteState(np.zeros(_Done.SIZE))
        self._tolerance = self.DeclareNumericParameter(BasicVector([DEFAULT_TOLERANCE]))
        self.DeclareInitializationDiscreteUpdateEvent(self._start)
        self.DeclarePerStepUnrestrictedUpdateEvent(self._before_impact)
        self.DeclarePerStepDiscreteUpdateEvent(self._sample)
        self.DeclareStateOutputPort("last_step", self._done)
        self.DeclareVectorOutputPort(
            "time_to_extremum",
            1,
            weak(lambda context, output: output.SetAtIndex(0, self._time_to_extremum(context))),
            prerequisites_of_calc={self.all_sources_ticket()},
        )

    # ------------------------------------------------------------------ ports
    def get_u_input_port(self):
        return self._u

    def get_stance_force_input_port(self):
        return self._force

    def get_swing_foot_input_port(self):
        return self._swing

    def get_state_input_port(self):
        return self._state

    def get_saturated_time_input_port(self):
        return self._saturated

    def get_step_record_input_port(self):
        return self._record

    def get_guard_input_port(self):
        return self._guard

    def get_pi_state_input_port(self):
        return self._pi

    def get_last_step_output_port(self):
        return self.GetOutputPort("last_step")

    def get_time_to_extremum_output_port(self):
        return self.GetOutputPort("time_to_extremum")

    def set_tolerance(self, context, tolerance: float) -> None:
        """How close (relative, or absolute below 1) a sample must come to a predicted extremum."""
        if not (isinstance(tolerance, (int, float)) and 0 < tolerance < 1):
            raise ValueError(f"tolerance must be a number in (0, 1), got {tolerance!r}")
        context.get_mutable_numeric_parameter(self._tolerance).SetAtIndex(0, float(tolerance))

    # ------------------------------------------------------------ quantities
    def quantities(self, context) -> np.ndarray:
        """The rows the monitor maximises at this context: |u_i|, -F_N, |F_T| / F_N and
        -p2v / (s (1 - s)) (NaN near the ends of the step, where s (1 - s) < SWING_EDGE)."""
        return self._quantities.Eval(context)

    def _calc_quantities(self, context, value) -> None:
        # Cached: the prediction at the end of an integrator step and the sample where the next one
        # starts are of the same context values.
        u = self._u.Eval(context).tolist()
        F_T, F_N = self._force.Eval(context).tolist()
        p2v = float(self._swing.Eval(context)[1])
        x = self._state.Eval(context)
        n = len(self._phase)
        s = (float(self._phase.dot(x[:n])) - self._theta_plus) / self._dtheta
        edge = s * (1 - s)
        out = value.get_mutable_value()
        out[: self.nu] = [abs(x) for x in u]
        out[self.nu] = -F_N
        out[self.nu + 1] = abs(F_T) / F_N if F_N > 0 else math.inf
        out[self.nu + 2] = -p2v / edge if edge >= SWING_EDGE else math.nan

    def _pi_values(self, context) -> tuple[float, float, float]:
        """(w, e, eta*) of the supervisor now (0, 0, NaN without one)."""
        if not self._pi.HasValue(context):
            return 0.0, 0.0, math.nan
        e, w, _, eta_star = self._pi.Eval(context)
        return float(w), float(e), float(eta_star)

    # --------------------------------------------------------------- events
    def _begin(self, context, current: np.ndarray) -> None:
        """Start the step in progress at this context (the run's start, or just after an impact)."""
        C = _Current
        current[:] = np.nan
        current[C.STEP] = int(self._record.Eval(context)[StepRecord.STEP_COUNT]) + 1
        current[C.T_START] = context.get_time()
        current[C.SAT_START] = self._saturated.Eval(context)[0]
        current[C.W], current[C.E], current[C.ETA_STAR] = self._pi_values(context)
        current[C.BEST] = -np.inf

    @staticmethod
    def _take(current: np.ndarray, t: float, sample: np.ndarray) -> None:
        """Add the sample of the rows at time t to the step in progress."""
        C = _Current
        g = sample[: C.ROWS]
        best = current[C.BEST]
        better = g > best  # NaN (no value) never is
        best[better] = g[better]
        current[C.BEST] = best
        if t == current[C.T_LAST]:
            current[C.G_LAST] = np.fmax(current[C.G_LAST], g)  # the same instant seen twice
            return
        current[C.T_FIRST], current[C.G_FIRST] = current[C.T_PREV], current[C.G_PREV]
        current[C.T_PREV], current[C.G_PREV] = current[C.T_LAST], current[C.G_LAST]
        current[C.T_LAST], current[C.G_LAST] = t, g  # copied into the state

    def _start(self, context, discrete_state):
        current = discrete_state.get_mutable_vector(int(self._current)).get_mutable_value()
        self._begin(context, current)
        self._take_first(context, current)
        return EventStatus.Succeeded()

    def _take_first(self, context, current: np.ndarray) -> None:
        """The first sample of a step (the run's start, or just after an impact or a touchdown)."""
        sample = self.quantities(context)
        if self.touchdown:
            # The new stance foot has just touched down: its force, zero, is no stance force yet.
            sample = sample.copy()
            sample[self.nu : self.nu + 2] = np.nan
        self._take(current, context.get_time(), sample)

    def _before_impact(self, context, state):
        # An unrestricted update is computed from the context before the instant's other unrestricted
        # updates: at an impact (the plant's witness has put the guard just past zero) the step's last
        # values; with torques held between samples (`held`), their values up to this sample.
        if not self.held and self._guard.Eval(context)[0] > 0:
            return EventStatus.DidNothing()
        current = (
            state.get_mutable_discrete_state().get_mutable_vector(int(self._current)).get_mutable_value()
        )
        self._take(current, context.get_time(), self.quantities(context))
        return EventStatus.Succeeded()

    def _sample(self, context, discrete_state):
        current = discrete_state.get_mutable_vector(int(self._current)).get_mutable_value()
        record = self._record.Eval(context)
        if int(record[StepRecord.STEP_COUNT]) + 1 != int(current[_Current.STEP]):
            done = discrete_state.get_mutable_vector(int(self._done)).get_mutable_value()
            self._complete(context, current, record, done)
            self._begin(context, current)
        if context.get_time() == current[_Current.T_START]:
            self._take_first(context, current)  # the step's first instant (seen again at the run's start)
        else:
            self._take(current, context.get_time(), self.quantities(context))
        return EventStatus.Succeeded()

    def _complete(self, context, current: np.ndarray, record: np.ndarray, done: np.ndarray) -> None:
        """The figures of the step just ended (its samples, and the walker's record of the impact)."""
        C, D = _Current, _Done
        best = current[C.BEST]
        done[D.STEP] = current[C.STEP]
        done[D.T_IMPACT] = record[StepRecord.T_IMPACT]
        done[D.LENGTH] = record[StepRecord.STEP_LENGTH]
        done[D.TIME] = record[StepRecord.STEP_TIME]
        done[D.PEAKS] = best[: self.nu]
        done[D.MIN_FN] = -best[self.nu]
        done[D.MAX_RATIO] = best[self.nu + 1]
        done[D.MIN_HEIGHT] = -best[self.nu + 2] if np.isfinite(best[self.nu + 2]) else np.nan
        done[D.IMPULSE_T] = record[StepRecord.IMPULSE_T]
        done[D.IMPULSE_N] = record[StepRecord.IMPULSE_N]
        done[D.SATURATED] = self._saturated.Eval(context)[0] - current[C.SAT_START]
        done[D.SETPOINT], done[D.W], done[D.E] = current[C.ETA_STAR], current[C.W], current[C.E]
        done[D.PRE_IMPACT] = record[StepRecord.PRE_IMPACT_STATE]

    # ------------------------------------------------------------ prediction
    def _time_to_extremum(self, context) -> float:
        """The time to the nearest sample wanted: before a maximum ahead of the parabola and the cubic
        through the last samples and the live value, where its sample would improve a figure by
        more than the tolerance (infinity: none, or `predict` off)."""
        if not self.predict:
            return math.inf
        C = _Current
        current = context.get_discrete_state(self._current_group).get_value()
        t3 = context.get_time()
        x0, x1, x2 = (float(current[i]) - t3 for i in (C.T_FIRST, C.T_PREV, C.T_LAST))
        if not (x0 < x1 < x2 < 0):
            return math.inf
        # Python floats: seven rows, called after every integrator step.
        live = self._quantities.Eval(context).tolist()
        rows = zip(
            current[C.G_FIRST].tolist(),
            current[C.G_PREV].tolist(),
            current[C.G_LAST].tolist(),
            live[: C.ROWS],
            current[C.BEST].tolist(),
        )
        tol = context.get_numeric_parameter(self._tolerance).GetAtIndex(0)
        nearest = math.inf
        for y0, y1, y2, y3, best in rows:
            if not (y3 > y2 and (y3 - y2) * (x2 - x1) < (y2 - y1) * -x2):
                continue  # not rising ever more slowly (or NaN): no maximum ahead of these samples yet
            # A maximum passed between two samples is lost for the step, so it is approached from
            # before: the nearer of the parabola's and the cubic's maxima, less their difference (an
            # estimate of the prediction's error), and at most half way while that is large.
            tau_p, rise_p = _parabola_peak(x1, x2, y1, y2, y3)
            tau_c, rise_c = _cubic_peak(x0, x1, x2, y0, y1, y2, y3)
            tau, rise = min((tau_p, rise_p), (tau_c, rise_c))
            if not (
                MIN_LANDING < tau < math.inf
                and rise > tol * max(1.0, abs(y3))
                and y3 + rise > best + tol * max(1.0, abs(best))
            ):
                continue
            error = abs(tau_p - tau_c) if max(tau_p, tau_c) < math.inf else math.inf
            nearest = min(nearest, max(tau - error, 0.5 * tau))
        return nearest

    # ---------------------------------------------------------------- results
    def step_result(self, values: np.ndarray) -> StepResult:
        """The StepResult of a ``last_step`` value."""
        D = _Done
        peaks = tuple(float(x) for x in values[D.PEAKS])
        setpoint = float(values[D.SETPOINT])
        impulse_n, impulse_t = float(values[D.IMPULSE_N]), float(values[D.IMPULSE_T])
        return StepResult(
            step=int(values[D.STEP]),
            t_impact=float(values[D.T_IMPACT]),
            step_length=float(values[D.LENGTH]),
            step_time=float(values[D.TIME]),
            rate=float(values[D.LENGTH] / values[D.TIME]),
            peak_torque=max(peaks),
            min_normal_force=float(values[D.MIN_FN]),
            max_friction_ratio=float(values[D.MAX_RATIO]),
            impulse_normal=impulse_n,
            impulse_tangential=impulse_t,
            saturated_time=float(values[D.SATURATED]),
            setpoint=None if math.isnan(setpoint) else setpoint,
            w=float(values[D.W]),
            e=float(values[D.E]),
            peak_torques=peaks,
            min_swing_height_ratio=float(values[D.MIN_HEIGHT]),
            impulse_ratio=abs(impulse_t) / impulse_n if impulse_n > 0 else math.nan,
        )

    @staticmethod
    def pre_impact_state(values: np.ndarray) -> np.ndarray:
        """(q-, q'-) of the impact that ended the step of a ``last_step`` value."""
        return np.array(values[_Done.PRE_IMPACT])


__all__ = ["DEFAULT_TOLERANCE", "StepMonitor", "StepResult"]
