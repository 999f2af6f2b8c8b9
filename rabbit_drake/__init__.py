"""rabbit-drake: hybrid zero dynamics and event-based PI control of the biped RABBIT, on Drake.

Westervelt, Grizzle, Canudas de Wit, "Event-based PI control of an
underactuated biped walker", CDC 2003.
"""

import importlib

# The public names and their modules. They are imported on first use (PEP 562), so that
# `import rabbit_drake` (and the command line's start-up) loads no pydrake until it is needed.
_EXPORTS = {
    "HipForce": "closed_loop",
    "HipPush": "closed_loop",
    "PiSettings": "closed_loop",
    "build_closed_loop": "closed_loop",
    "walk": "closed_loop",
    "CompliantRabbit": "compliant",
    "GroundContactParams": "compliant",
    "PD": "controller",
    "FiniteTime": "controller",
    "HzdController": "controller",
    "SampledData": "controller",
    "EXPERIMENTS": "experiments",
    "floquet_multipliers": "floquet",
    "run_experiment": "experiments",
    "load_gait": "gaits",
    "shipped_gaits": "gaits",
    "RabbitModel": "model",
    "parameter_sensitivities": "parameter_sensitivity",
    "RabbitParams": "params",
    "RabbitPlant": "plant",
    "Biped": "robots",
    "WalkStatus": "plant",
    "RunResult": "scenario",
    "Scenario": "scenario",
    "run_scenario": "scenario",
    "EventPiSupervisor": "supervisor",
    "PiGains": "supervisor",
    "SetpointSchedule": "supervisor",
    "SweepSpec": "sweep",
    "run_sweep": "sweep",
    "Gait": "virtual_constraints",
    "ZeroDynamics": "zero_dynamics",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rabbit_drake' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__version__ = "0.1.0"

__all__ = [
    "Biped",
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
    "floquet_multipliers",
    "parameter_sensitivities",
    "Scenario",
    "RunResult",
    "run_scenario",
    "SweepSpec",
    "run_sweep",
]
