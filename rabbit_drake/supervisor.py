"""The event-based PI supervisor of the average walking rate (paper section III, eqs. 18 and 21)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from .lifetimes import weak
from .walking import StepRecord


@dataclass(frozen=True)
class SetpointSchedule:
    """Set-point eta* by step index: `changes` maps the first step of each value to the value (m/s).

    The value in effect for step k is that of the largest key <= k;
    before the first key there is none.
    """

    changes: tuple[tuple[int, float], ...]

    def __post_init__(self):
        if not self.changes:
            raise ValueError("a set-point schedule needs at least one (step, value) pair")
        steps = []
        for pair in self.changes:
            if not (isinstance(pair, tuple) and len(pair) == 2):
                raise ValueError(f"set-point schedule entries must be (step, value) pairs, got {pair!r}")
            step, value = pair
            if isinstance(step, bool) or not isinstance(step, int) or step < 1:
                raise ValueError(f"set-point schedule steps must be integers >= 1, got {step!r}")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"set-point for step {step} must be a finite number of m/s, got {value!r}")
            if value < 0:
                raise ValueError(f"set-point for step {step} must be >= 0 m/s (walking forward), got {value}")
            steps.append(step)
        if steps != sorted(set(steps)):
            raise ValueError(f"set-point schedule steps must be strictly increasing, got {steps}")

    @classmethod
    def constant(cls, value: float, from_step: int = 1) -> SetpointSchedule:
        return cls(((from_step, value),))

    @classmethod
    def parse(cls, text: str) -> SetpointSchedule:
        """'0.5' (a constant) or 'STEP:VALUE,STEP:VALUE,...' such as '6:0.40,21:0.30,36:0'."""
        if not isinstance(text, str) or not text.strip():
            raise ValueError(
                "set-point must be a value such as 0.5 or a schedule such as 6:0.40,21:0.30,36:0"
            )
        text = text.strip()
        try:
            if ":" not in text:
                pairs = [(1, float(text))]
            else:
                pairs = []
                for item in text.split(","):
                    step, value = item.split(":")
                    pairs.append((int(step), float(value)))
        except ValueError:
            raise ValueError(
                f"malformed set-point {text!r}: use a value such as 0.5 or STEP:VALUE pairs such as "
                "6:0.40,21:0.30,36:0"
            ) from None
        return cls(tuple(pairs))

    def at(self, step: int) -> float | None:
        current = None
        for first, value in self.changes:
            if step >= first:
                current = float(value)
        return current


@dataclass(frozen=True)
class PiGains:
    """Gains of eq. (18); K3 is Remark 5's feedback of z - z* (eq. 26), zero for plain PI."""

    Kp: float
    KI: float
    K3: float = 0.0

    def __post_init__(self):
        for name in ("Kp", "KI", "K3"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"PI gain {name} must be a finite number, got {v!r}")

    @classmethod
    def parse(cls, text: str) -> PiGains:
        """'KP,KI' such as '5,2', or 'KP,KI,K3'."""
        try:
            values = [float(x) for x in text.split(",")]
        except (ValueError, AttributeError):
            values = []
        if len(values) not in (2, 3):
            raise ValueError(f"malformed gains {text!r}: expected KP,KI such as 5,2 (or KP,KI,K3)")
        return cls(*values)


class EventPiSupervisor(LeafSystem):
    """Updates w once per step, at heel strike (eq. 21): the rate is step length / step time.

    e+ = e + (eta* - eta),  w+ = Kp (eta* - eta) + KI e  (+ K3 (zeta- - zeta*), Remark 5).

    The update is a per-step discrete update that acts when the plant's step
    counter changes: it runs at the impact time and sees the post-impact
    record. The outputs are those of the updated state from the impact on: all
    discrete updates of one instant are computed from one context, so the plant's
    check of the stance force where that integrator step starts would otherwise
    see the torques of the old w. The supervisor acts from step `from_step` on
    (the update at the end of step from_step - 1 sets w for step from_step);
    before, w = 0.

    Input ports:
      - ``step_record`` (19): the plant's step record.

    State (discrete): (e, w, eta, eta*, step count seen).

    With gains.K3 != 0, zeta- = (gamma0(q-) q'-)^2 / 2 of the pre-impact state
    is computed on `design_model` and compared with `zeta_star`.

    Output ports:
      - ``w`` (1): the parameter for the current step.
      - ``pi_state`` (4): (e, w, eta, eta*); eta* is NaN before the supervisor acts (in step 1, the
        set-point of step 1 when it acts from step 1).
    """

    E, W, ETA, ETA_STAR, COUNT = range(5)

    def __init__(
        self,
        gains: PiGains,
        setpoint: SetpointSchedule,
        from_step: int = 1,
        design_model=None,
        zeta_star: float | None = None,
    ):
        super().__init__()
        if not isinstance(gains, PiGains):
            raise ValueError(f"gains must be PiGains(Kp, KI) or PiGains(Kp, KI, K3), got {gains!r}")
        if not isinstance(setpoint, SetpointSchedule):
            raise ValueError(f"setpoint must be a SetpointSchedule, got {setpoint!r}")
        if gains.K3 and (design_model is None or zeta_star is None):
            raise ValueError("PI with K3 (Remark 5) needs the design model and zeta*")
        self.design_model, self.zeta_star = design_model, zeta_star
        if isinstance(from_step, bool) or not isinstance(from_step, int) or from_step < 1:
            raise ValueError(f"from_step must be an integer >= 1, got {from_step!r}")
        if setpoint.at(max(from_step, setpoint.changes[0][0])) is None:
            raise ValueError("the set-point schedule defines no value for the steps the supervisor acts on")
        self.gains, self.setpoint, self.from_step = gains, setpoint, from_step
        self._record = self.DeclareVectorInputPort("step_record", StepRecord.SIZE)
        # eta* of the first step when the supervisor acts from it (w is still 0 there: no rate yet).
        first = setpoint.at(1) if from_step <= 1 else None
        initial = np.array([0.0, 0.0, np.nan, np.nan if first is None else first, 0.0])
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePerStepDiscreteUpdateEvent(self._update)
        # The state for the step record now, computed once per impact for the update and both outputs.
        self._now = self.DeclareCacheEntry(
            "state now",
            ValueProducer(allocate=lambda: AbstractValue.Make(initial.copy()), calc=weak(self._calc_now)),
            prerequisites_of_calc={self.xd_ticket(), self._record.ticket()},
        )
        now = {self._now.ticket()}
        self.DeclareVectorOutputPort("w", 1, weak(self._calc_w), prerequisites_of_calc=now)
        self.DeclareVectorOutputPort("pi_state", 4, weak(self._calc_pi_state), prerequisites_of_calc=now)

    def get_step_record_input_port(self):
        return self._record

    def get_w_output_port(self):
        return self.GetOutputPort("w")

    def get_pi_state_output_port(self):
        return self.GetOutputPort("pi_state")

    def _current(self, context) -> np.ndarray:
        """The state (e, w, eta, eta*, count) for the plant's step record now: the stored one, or from
        an impact until the per-step update stores it, the one that update stores."""
        stored = context.get_discrete_state(0).get_value()
        record = self._record.Eval(context)
        count = int(record[StepRecord.STEP_COUNT])
        if count == int(stored[self.COUNT]):
            return stored
        x = stored.copy()
        x[self.COUNT] = count
        eta = record[StepRecord.STEP_LENGTH] / record[StepRecord.STEP_TIME]
        x[self.ETA] = eta
        next_step = count + 1
        eta_star = self.setpoint.at(next_step) if next_step >= self.from_step else None
        if eta_star is not None:
            error = eta_star - eta
            x[self.W] = self.gains.Kp * error + self.gains.KI * x[self.E]
            if self.gains.K3:
                pre = record[StepRecord.PRE_IMPACT_STATE]
                xi2 = self.design_model.mass_matrix(pre[:5])[4] @ pre[5:]
                x[self.W] += self.gains.K3 * (0.5 * xi2**2 - self.zeta_star)
            x[self.E] = x[self.E] + error
            x[self.ETA_STAR] = eta_star
        return x

    def _calc_now(self, context, value) -> None:
        value.get_mutable_value()[:] = self._current(context)

    def _update(self, context, discrete_state):
        x = self._now.Eval(context)
        if x[self.COUNT] == context.get_discrete_state(0).GetAtIndex(self.COUNT):
            return EventStatus.DidNothing()  # no impact since the last update
        discrete_state.get_mutable_vector(0).SetFromVector(x)
        return EventStatus.Succeeded()

    def _calc_w(self, context, output: BasicVector):
        output.SetAtIndex(0, self._now.Eval(context)[self.W])

    def _calc_pi_state(self, context, output: BasicVector):
        output.SetFromVector(self._now.Eval(context)[:4])
