"""The paper's experiments (section IV) as data, and running them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .closed_loop import HipForce, PiSettings, WalkResult, build_closed_loop, walk
from .controller import PD, FiniteTime
from .gaits import load_gait
from .supervisor import PiGains, SetpointSchedule


@dataclass(frozen=True)
class Experiment:
    """One study of section IV: the run with event-based PI control and the same run without."""

    key: str
    title: str
    short: str  # panel title
    gait: str
    steps: int
    gains: PiGains
    setpoint: SetpointSchedule
    pi_from_step: int
    hip_force: HipForce | None = None
    mismatch: dict = field(default_factory=dict)  # link -> factor on mass and inertia of the simulated robot
    ground: str = "rigid"
    steps_without_pi: int | None = None  # default: steps
    # The paper's controller: finite-time stabilisation of the virtual constraints.
    stabiliser: FiniteTime | PD = field(default_factory=FiniteTime)
    paper: dict = field(default_factory=dict)  # the paper's figures, for the report

    def pi_settings(self, gains: PiGains | None = None) -> PiSettings:
        return PiSettings(gains or self.gains, self.setpoint, self.pi_from_step)

    def describe(self) -> str:
        parts = [f"gait {self.gait}"]
        if self.hip_force is not None:
            fx, fz = self.hip_force.force
            parts.append(f"hip force ({fx:g}, {fz:g}) N from step {self.hip_force.from_step}")
        if self.mismatch:
            parts.append("simulated robot " + ", ".join(f"{k} x{v:g}" for k, v in self.mismatch.items()))
        if self.ground != "rigid":
            parts.append(f"{self.ground} ground")
        parts.append(f"PI Kp = {self.gains.Kp:g}, KI = {self.gains.KI:g} from step {self.pi_from_step}")
        return "; ".join(parts)


PAPER_GAINS = PiGains(5.0, 2.0)

EXPERIMENTS = {
    "A": Experiment(
        key="A",
        title="Robustness to disturbances: 3 N at the hips against the walking direction",
        short="3 N hip force from step 2",
        gait="wgk2003-0.50",
        steps=40,
        gains=PAPER_GAINS,
        setpoint=SetpointSchedule.constant(0.50),
        pi_from_step=2,
        hip_force=HipForce((-3.0, 0.0), from_step=2),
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
        gait="wgk2003-0.50",
        steps=40,
        gains=PAPER_GAINS,
        setpoint=SetpointSchedule.constant(0.50),
        pi_from_step=1,
        mismatch={"torso": 1.10, "femur": 0.90, "tibia": 1.10},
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
        gait="wgk2003-0.30",
        steps=80,  # an upper bound: with eta* = 0 from step 36 the robot comes to rest
        steps_without_pi=25,
        gains=PiGains(0.3, 0.03),
        setpoint=SetpointSchedule(((6, 0.40), (21, 0.30), (36, 0.0))),
        pi_from_step=6,
        ground="compliant",
        paper={
            "steady_rate_with_pi": "0.40 m/s, then 0.30 m/s, then stops",
            "without_pi": "walks at 0.35 m/s instead of the designed 0.30",
            "steady_rate_without_pi": 0.35,
            "peak_torque": 52.0,
        },
    ),
}


def run_experiment(
    experiment: Experiment, with_pi: bool, gains: PiGains | None = None, accuracy: float | None = None
) -> WalkResult:
    """Walk the experiment from the gait's fixed point, with or without the PI supervisor."""
    gait = load_gait(experiment.gait)
    loop = build_closed_loop(
        gait,
        plant_params=gait.params.scaled(**experiment.mismatch) if experiment.mismatch else None,
        ground=experiment.ground,
        pi=experiment.pi_settings(gains) if with_pi else None,
        hip_force=experiment.hip_force,
        stabiliser=experiment.stabiliser,
        trajectory=True,  # the torque plots of reproduce
    )
    steps = experiment.steps if with_pi else (experiment.steps_without_pi or experiment.steps)
    return walk(loop, steps, accuracy=accuracy)


def steady_rate(result: WalkResult, last: int = 5) -> float:
    """Mean rate of the last `last` steps of a run that kept walking; 0 for a robot that stopped or fell."""
    if result.status != "walking" or len(result.steps) < last:
        return 0.0
    return float(np.mean(result.rates()[-last:]))


def peak_torque(result: WalkResult) -> float:
    return float(max((s.peak_torque for s in result.steps), default=float("nan")))
