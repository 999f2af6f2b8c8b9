"""The paper's experiments (section IV) as Scenarios, and running them."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .closed_loop import WalkResult
from .params import RABBIT_TORQUE_LIMIT
from .scenario import Scenario, run_scenario
from .supervisor import PiGains, SetpointSchedule

# A digital controller as on RABBIT: 1 kHz, one sample of computation delay, the actuators'
# 150 N m, and joint angles from encoders. The resolution is an assumption (the paper gives none):
# a 4096-count encoder on each motor behind the 50:1 gearing, 2 pi / (4096 * 50) rad.
REALISTIC = {
    "control_period": 1e-3,
    "control_delay": 1,
    "torque_limit": RABBIT_TORQUE_LIMIT,
    "encoder_resolution": 2 * math.pi / (4096 * 50),
}


@dataclass(frozen=True)
class Experiment:
    """One study of section IV: its run with event-based PI control, and the same run without."""

    key: str
    title: str
    short: str  # panel title
    scenario: Scenario  # the run with PI (the paper's gains and set-points)
    steps_without_pi: int | None = None  # default: the scenario's steps
    paper: dict = field(default_factory=dict)  # the paper's figures, for the report

    @property
    def gait(self) -> str:
        """The gait's name (its scenario's gait may be a name, a file or a Gait)."""
        return self.scenario.gait_name

    @property
    def gains(self) -> PiGains:
        return PiGains(self.scenario.kp, self.scenario.ki, self.scenario.k3)

    @property
    def setpoint(self) -> SetpointSchedule:
        return SetpointSchedule.parse(self.scenario.setpoint)

    @property
    def pi_from_step(self) -> int:
        return self.scenario.pi_from_step

    def run_scenario(self, with_pi: bool, gains: PiGains | None = None, realistic: bool = False) -> Scenario:
        """The Scenario of the run with PI (the paper's gains or `gains`) or without, ideal or realistic."""
        s = self.scenario
        if with_pi and gains is not None:
            s = s.replace(kp=gains.Kp, ki=gains.KI, k3=gains.K3)
        if not with_pi:
            s = s.replace(
                kp=None,
                ki=None,
                k3=0.0,
                setpoint=None,
                pi_from_step=1,
                steps=self.steps_without_pi or s.steps,
            )
        if realistic:
            s = s.replace(**REALISTIC)
        return s

    def describe(self) -> str:
        s = self.scenario
        parts = [f"gait {s.gait_name}"]
        if s.force_x or s.force_z:
            parts.append(f"hip force ({s.force_x:g}, {s.force_z:g}) N from step {s.force_from_step}")
        factors = {"torso": s.mismatch_torso, "femur": s.mismatch_femur, "tibia": s.mismatch_tibia}
        if any(v != 1.0 for v in factors.values()):
            parts.append(
                "simulated robot " + ", ".join(f"{k} x{v:g}" for k, v in factors.items() if v != 1.0)
            )
        if s.ground != "rigid":
            parts.append(f"{s.ground} ground")
        parts.append(f"PI Kp = {s.kp:g}, KI = {s.ki:g} from step {s.pi_from_step}")
        parts.append(f"{s.stabiliser} stabiliser")
        return "; ".join(parts)


# The paper's controller: finite-time stabilisation of the virtual constraints.
_PAPER = {"stabiliser": "finite-time", "kp": 5.0, "ki": 2.0}

EXPERIMENTS = {
    "A": Experiment(
        key="A",
        title="Robustness to disturbances: 3 N at the hips against the walking direction",
        short="3 N hip force from step 2",
        scenario=Scenario(
            gait="wgk2003-0.50",
            steps=40,
            setpoint="0.5",
            pi_from_step=2,
            force_x=-3.0,
            force_from_step=2,
            **_PAPER,
        ),
        paper={
            "steady_rate_with_pi": 0.50,
            "without_pi": "slows from 0.50 m/s to a stop (0 m/s)",
            "steady_rate_without_pi": 0.0,
            "peak_torque": 70.1,
        },
    ),
    "B": Experiment(
        key="B",
        title="Robustness to parameter mismatch: torso and tibia x1.10, femur x0.90 (mass and inertia)",
        short="parameter mismatch: torso, tibia x1.1; femur x0.9",
        scenario=Scenario(
            gait="wgk2003-0.50",
            steps=40,
            setpoint="0.5",
            mismatch_torso=1.10,
            mismatch_femur=0.90,
            mismatch_tibia=1.10,
            **_PAPER,
        ),
        paper={
            "steady_rate_with_pi": 0.50,
            "without_pi": "drifts from 0.50 m/s to 0.54 m/s",
            "steady_rate_without_pi": 0.54,
            "peak_torque": 53.8,
        },
    ),
    "C": Experiment(
        key="C",
        title="Robustness to structural mismatch: compliant ground with dynamic friction; track, then stop",
        short="compliant ground: eta* 0.40 (step 6), 0.30 (step 21), 0 (step 36)",
        # 80 steps is an upper bound: with eta* = 0 from step 36 the robot comes to rest.
        scenario=Scenario(
            gait="wgk2003-0.30",
            steps=80,
            kp=0.3,
            ki=0.03,
            setpoint="6:0.40,21:0.30,36:0",
            pi_from_step=6,
            ground="compliant",
            stabiliser="finite-time",
        ),
        steps_without_pi=25,
        paper={
            "steady_rate_with_pi": None,
            "with_pi": "0.40 m/s, then 0.30 m/s, then stops",
            "without_pi": "walks at 0.35 m/s instead of the designed 0.30",
            "steady_rate_without_pi": 0.35,
            "peak_torque": 52.0,
        },
    ),
}


def run_experiment(
    experiment: Experiment,
    with_pi: bool,
    gains: PiGains | None = None,
    accuracy: float | None = None,
    realistic: bool = False,
) -> WalkResult:
    """Walk the experiment from the gait's fixed point, with or without the PI supervisor."""
    scenario = experiment.run_scenario(with_pi, gains, realistic)
    if accuracy is not None:
        scenario = scenario.replace(accuracy=accuracy)
    return run_scenario(scenario).walk


def steady_rate(result: WalkResult, last: int = 5) -> float:
    return result.steady_rate(last)


def peak_torque(result: WalkResult) -> float:
    return result.peak_torque()
