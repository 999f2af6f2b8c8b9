"""A family of gaits: one designed per speed (`gait_design.design_family`), written into a directory
with its summary (`rabbit-drake design --speeds A:B:STEP --out-dir DIR`).

The directory holds one gait file per speed designed (named PARAMS-SPEED), summary.txt (the table as
text), summary.csv, summary.json (`Family.to_json`: format rabbit-drake-family, version 1, the units,
one row per speed and the provenance) and family.png (`design_figures.family_figure`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .files import write_text
from .gait_design import DesignSpec, design_family
from .parallel import Workers, workers_for
from .provenance import provenance
from .virtual_constraints import Gait

FAMILY_FORMAT = "rabbit-drake-family"
FAMILY_VERSION = 1
# The columns of summary.csv and of each row of summary.json, in order.
KEYS = ("speed", "designed", "name", "rate", "delta_zero_sq", "step_length", "step_time", "peak_torque")
KEYS += ("stable", "cost", "cost_value", "route", "wall_time_s", "file", "reason")
UNITS = {
    "speed": "m/s",
    "rate": "m/s",
    "step_length": "m",
    "step_time": "s",
    "peak_torque": "N m",
    "wall_time_s": "s",
}
TABLE_COLUMNS = (  # key, header, width, format
    ("speed", "speed m/s", 10, "{:.3f}"),
    ("delta_zero_sq", "delta^2", 9, "{:.4f}"),
    ("step_length", "step m", 8, "{:.4f}"),
    ("step_time", "time s", 8, "{:.4f}"),
    ("peak_torque", "peak Nm", 9, "{:.2f}"),
    ("stable", "stable", 7, "{}"),
    ("wall_time_s", "wall s", 8, "{:.1f}"),
)


@dataclass(frozen=True)
class Family:
    """What a family's design gave: one row per speed (`KEYS`: the gait's figures and file, or the
    reason there is none), the spec's parameter set, order and cost, the files written."""

    params: str
    order: int
    cost: str
    rows: tuple[dict, ...]
    out_dir: Path
    figure: Path
    provenance: dict = field(default_factory=dict)

    @property
    def designed_all(self) -> bool:
        return all(r["designed"] for r in self.rows)

    def table(self) -> str:
        """The summary table as text (summary.txt): one line per speed, the reason where there is no gait."""
        lines = ["".join(f"{h:>{w}}" for _, h, w, _ in TABLE_COLUMNS) + "  gait file / reason"]
        for r in self.rows:
            cells = "".join(
                f"{fmt.format(r[k]):>{w}}" if r["designed"] or k in ("speed", "wall_time_s") else " " * w
                for k, _, w, fmt in TABLE_COLUMNS
            )
            lines.append(f"{cells}  {r['file'] if r['designed'] else 'no gait: ' + r['reason']}")
        return "\n".join(lines)

    def to_json(self) -> dict:
        """summary.json."""
        return {
            "format": FAMILY_FORMAT,
            "version": FAMILY_VERSION,
            "params": self.params,
            "order": self.order,
            "cost": self.cost,
            "units": UNITS,
            "rows": [dict(r) for r in self.rows],
            "provenance": self.provenance,
        }


def family_names(params: str, speeds: Sequence[float]) -> list[str]:
    """PARAMS-SPEED for each speed, with the fewest decimals (2, 3, 4 or 6) that keep them apart."""
    for decimals in (2, 3, 4, 6):
        names = [f"{params}-{v:.{decimals}f}" for v in speeds]
        if len(set(names)) == len(names):
            return names
    return [f"{params}-{v!r}" for v in speeds]


def design_family_into(
    out_dir,
    speeds: Sequence[float],
    spec: DesignSpec,
    seeds: Sequence[Gait] | None = None,
    progress=None,
    workers: Workers | None = None,
) -> Family:
    """Design one gait per speed (`gait_design.design_family`, its speeds on `workers`; None: in this
    process) and write them and the summary into `out_dir` (created if missing)."""
    from .design_figures import family_figure
    from .sweep import write_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with workers_for(workers) as pool:
        designed = design_family(speeds, spec, seeds, progress=progress, map_rows=pool.map)
    rows = []
    for row, name in zip(designed, family_names(spec.params.name, [r.speed for r in designed])):
        entry = row.to_dict()
        entry["file"] = None
        if row.designed:
            path = out / f"{name}.json"
            dataclasses.replace(row.gait, name=name).save(path)
            entry["name"], entry["file"] = name, str(path)
        rows.append({k: entry[k] for k in KEYS})
    figure = family_figure(
        rows, out / "family.png", f"{spec.params.name}: gaits designed for {spec.cost} cost, against speed"
    )
    family = Family(spec.params.name, spec.order, spec.cost, tuple(rows), out, figure, provenance())
    write_text(out / "summary.txt", family.table() + "\n")
    write_table(out / "summary.csv", rows, list(KEYS))
    write_text(out / "summary.json", json.dumps(family.to_json(), indent=2) + "\n")
    return family


__all__ = ["FAMILY_FORMAT", "Family", "design_family_into", "family_names"]
