"""rabbit-drake: hybrid zero dynamics and event-based PI control of the biped RABBIT, on Drake.

Westervelt, Grizzle, Canudas de Wit, "Event-based PI control of an
underactuated biped walker", CDC 2003.
"""

from .closed_loop import HipForce, HipPush, PiSettings, build_closed_loop, walk
from .compliant import CompliantRabbit, GroundContactParams
from .controller import PD, FiniteTime, HzdController, SampledData
from .experiments import EXPERIMENTS, run_experiment
from .gaits import load_gait, shipped_gaits
from .model import RabbitModel
from .params import RabbitParams
from .plant import RabbitPlant, WalkStatus
from .scenario import RunResult, Scenario, run_scenario
from .supervisor import EventPiSupervisor, PiGains, SetpointSchedule
from .sweep import SweepSpec, run_sweep
from .virtual_constraints import Gait
from .zero_dynamics import ZeroDynamics

__version__ = "0.1.0"

__all__ = [
    "RabbitParams",
    "RabbitModel",
    "RabbitPlant",
    "WalkStatus",
    "Gait",
    "ZeroDynamics",
    "PD",
    "FiniteTime",
    "HzdController",
    "SampledData",
    "EventPiSupervisor",
    "PiGains",
    "SetpointSchedule",
    "HipForce",
    "HipPush",
    "PiSettings",
    "build_closed_loop",
    "walk",
    "load_gait",
    "shipped_gaits",
    "CompliantRabbit",
    "GroundContactParams",
    "EXPERIMENTS",
    "run_experiment",
    "Scenario",
    "RunResult",
    "run_scenario",
    "SweepSpec",
    "run_sweep",
]
