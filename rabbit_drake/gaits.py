"""Gaits shipped with the package, designed by `rabbit_drake.gait_design`.

`benchmarks/design_gaits.py --write` regenerates them as `SHIPPED` documents (the same files, bit
for bit).
"""

from __future__ import annotations

from pathlib import Path

from .virtual_constraints import Gait, GaitFileError

# name -> how it was designed: parameter set, speed (m/s), bounds on delta_zero^2, the friction
# margin where it is not DesignSpec's default (the first four predate it), and for gaits designed by
# warm start / continuation (`gait_design.design_speed`) the shipped gaits it started from; the others
# come from the documented posture guess (`gait_design.InitialGuess`).
SHIPPED = {
    "wgk2003-0.50": {
        "params": "wgk2003",
        "speed": 0.50,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "friction_margin": 0.0,
    },
    "wgk2003-0.30": {
        "params": "wgk2003",
        "speed": 0.30,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "friction_margin": 0.0,
    },
    "as_built-0.50": {
        "params": "as_built",
        "speed": 0.50,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "friction_margin": 0.0,
    },
    # An exponentially unstable orbit (delta_zero^2 > 1), for Remark 5's PI + K3 extension.
    "wgk2003-0.50-unstable": {
        "params": "wgk2003",
        "speed": 0.50,
        "delta_zero_sq_bounds": (1.05, 1.3),
        "friction_margin": 0.0,
    },
    # Slow and fast members for each robot, reached from the gaits above (the optimiser needs seeds
    # closer together at low speed, where steps are short and delta_zero^2 nears its bound).
    "wgk2003-0.20": {
        "params": "wgk2003",
        "speed": 0.20,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "seeds": ("wgk2003-0.50", "wgk2003-0.30"),
    },
    "wgk2003-0.10": {
        "params": "wgk2003",
        "speed": 0.10,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "seeds": ("wgk2003-0.50", "wgk2003-0.30", "wgk2003-0.20"),
    },
    "wgk2003-0.80": {
        "params": "wgk2003",
        "speed": 0.80,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "seeds": ("wgk2003-0.50", "wgk2003-0.30"),
    },
    "as_built-0.20": {
        "params": "as_built",
        "speed": 0.20,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "seeds": ("as_built-0.50",),
    },
    "as_built-0.10": {
        "params": "as_built",
        "speed": 0.10,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "seeds": ("as_built-0.50", "as_built-0.20"),
    },
    "as_built-0.80": {
        "params": "as_built",
        "speed": 0.80,
        "delta_zero_sq_bounds": (0.05, 0.85),
        "seeds": ("as_built-0.50",),
    },
}
# The gaits designed with a stable periodic orbit (delta_zero^2 < 1), in SHIPPED's order.
STABLE = tuple(name for name, entry in SHIPPED.items() if entry["delta_zero_sq_bounds"][1] < 1)


def design_spec(name: str):
    """The DesignSpec a shipped gait was designed with."""
    from .gait_design import DesignSpec
    from .params import RabbitParams

    entry = SHIPPED[name]
    extra = {"friction_margin": entry["friction_margin"]} if "friction_margin" in entry else {}
    return DesignSpec(
        speed=entry["speed"],
        params=RabbitParams.named(entry["params"]),
        delta_zero_sq_bounds=entry["delta_zero_sq_bounds"],
        **extra,
    )


def gait_path(name: str) -> Path:
    return Path(__file__).resolve().parent / "data" / "gaits" / f"{name}.json"


def shipped_gaits() -> list[str]:
    return list(SHIPPED)


def seed_gaits() -> list[Gait]:
    """The shipped gaits (those whose file exists), as starting points for `gait_design.design_speed`."""
    return [Gait.load(gait_path(name)) for name in SHIPPED if gait_path(name).exists()]


TABLE_FIGURES = (
    "rate",
    "step_length",
    "step_time",
    "delta_zero_sq",
    "peak_torque",
    "min_normal_force",
    "max_friction_ratio",
)


def gait_table() -> list[dict]:
    """One row per shipped gait (`rabbit-drake gaits`): its name, parameter set, whether its periodic
    orbit is stable, and the figures of its report (`TABLE_FIGURES`: m/s, m, s, N m, N)."""
    rows = []
    for name in SHIPPED:
        gait = load_gait(name)
        r = gait.report
        rows.append(
            {
                "name": name,
                "params": gait.params.name,
                "stable": r.get("has_stable_orbit"),
                **{k: r.get(k) for k in TABLE_FIGURES},
            }
        )
    return rows


def load_gait(name_or_path: str | Path) -> Gait:
    """A shipped gait by name, or a gait file by path; GaitFileError says what is wrong.

    :raises GaitFileError: (a ValueError) an unknown name, or a file that is not a valid gait.
    """
    text = str(name_or_path)
    if text in SHIPPED:
        return Gait.load(gait_path(text))
    path = Path(text)
    if path.suffix == ".json" or path.exists():
        return Gait.load(path)
    raise GaitFileError(
        f"unknown gait {text!r}: give a shipped gait ({', '.join(SHIPPED)}) or the path of a gait JSON file"
    )
