"""Trajectories out: a walk's whole time series as arrays, and as CSV, NPZ or Parquet files with units.

`trajectory(result)` turns a `closed_loop.WalkResult` into a `Trajectory`: one
sample per logged time (the end of every integrator step, so the spacing is
not uniform; impacts are sample times) with the state (q, q'), the torques u,
the outputs y = h(q, alpha + w delta_alpha) of eq. (3) and y', the event-based
parameter w of eqs. (13)/(18), the stance foot's position in the world, the
ground force on it and the index of the step in progress. `write_trajectory`
writes it as CSV, NPZ or Parquet, chosen by the file's extension;
`read_trajectory` reads any of them back. `COLUMNS` lists every column with its
unit. A CSV file is plain: its header of column names on the first line, then
one row per sample, no comment lines, so that any CSV reader takes it with its
defaults (``pandas.read_csv(path)``); its units, column descriptions and
metadata are in a JSON file beside it, the CSV's name plus ``.json``
(``walk.csv`` -> ``walk.csv.json``, `sidecar_path`). NPZ and Parquet files hold
their units and metadata themselves.

Sample k belongs to step ``step[k]`` = (steps completed at its time) + 1: the
sample at an impact time t_k is the last of step k (the state just before heel
strike, q-), the next sample is the first of step k + 1 (just after the impact
map; the stance foot has moved by the step length and q = R q-).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .files import replacing, write_text
from .model import NQ, NU
from .walking import StepRecord

JOINTS = ("q31", "q32", "q41", "q42", "q1")
_JOINT_TEXT = (
    "stance hip: stance femur relative to torso",
    "swing hip: swing femur relative to torso",
    "stance knee: stance tibia relative to stance femur",
    "swing knee: swing tibia relative to swing femur",
    "torso: absolute, from the upward vertical",
)
_TORQUE_TEXT = ("stance hip (q31)", "swing hip (q32)", "stance knee (q41)", "swing knee (q42)")

# (name, unit, description) of every column, in file order.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    (("t", "s", "time"),)
    + tuple((n, "rad", f"{d}, counter-clockwise positive") for n, d in zip(JOINTS, _JOINT_TEXT))
    + tuple((f"d{n}", "rad/s", f"time derivative of {n}") for n in JOINTS)
    + tuple((f"u{i + 1}", "N m", f"torque on {d}") for i, d in enumerate(_TORQUE_TEXT))
    + tuple(
        (f"y{i + 1}", "rad", f"output y = H0 q - hd of eq. (3) on {d}") for i, d in enumerate(_TORQUE_TEXT)
    )
    + tuple((f"dy{i + 1}", "rad/s", f"time derivative of y{i + 1}") for i, d in enumerate(_TORQUE_TEXT))
    + (
        ("w", "rad", "event-based parameter of eq. (13): alpha + w delta_alpha"),
        ("stance_foot_x", "m", "stance foot position in the world, horizontal"),
        ("stance_foot_z", "m", "stance foot position in the world, vertical"),
        ("F_T", "N", "ground force on the stance foot, tangential"),
        ("F_N", "N", "ground force on the stance foot, normal"),
        ("step", "1", "index of the step in progress (1 = the first step); an impact ends its step"),
    )
)
UNITS: dict[str, str] = {name: unit for name, unit, _ in COLUMNS}
FORMATS = {".csv": "csv", ".npz": "npz", ".parquet": "parquet"}
SIDECAR_FORMAT = "rabbit-drake-trajectory"
SIDECAR_VERSION = 1
PARQUET_HINT = "pip install 'rabbit-drake[parquet]' (pyarrow)"


class TrajectoryFormatError(ValueError):
    """A trajectory file name or file that cannot be written or read."""


@dataclass(frozen=True)
class Trajectory:
    """A walk's time series; arrays are (rows x samples) as the package's logs are, SI units.

    t (n,) s; q, qdot (5, n) rad, rad/s in the order q31, q32, q41, q42, q1; u (4, n) N m;
    y, ydot (4, n) rad, rad/s; w (n,) rad; stance_foot (2, n) m, (x, z) in the world;
    ground_force (2, n) N, (F_T, F_N) on the stance foot; step (n,) int. `metadata` says
    where it came from (the run's status and reason, and what the writer added).
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    u: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    w: np.ndarray
    stance_foot: np.ndarray
    ground_force: np.ndarray
    step: np.ndarray
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.t)
        shapes = {
            "q": (NQ, n),
            "qdot": (NQ, n),
            "u": (NU, n),
            "y": (NU, n),
            "ydot": (NU, n),
            "w": (n,),
            "stance_foot": (2, n),
            "ground_force": (2, n),
            "step": (n,),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        return len(self.t)

    def columns(self) -> dict[str, np.ndarray]:
        """Column name -> 1-D array, in `COLUMNS` order (what the files hold)."""
        rows = np.vstack(
            [
                self.t[None, :],
                self.q,
                self.qdot,
                self.u,
                self.y,
                self.ydot,
                self.w[None, :],
                self.stance_foot,
                self.ground_force,
            ]
        )
        out = {name: rows[i] for i, (name, _, _) in enumerate(COLUMNS[:-1])}
        out["step"] = np.asarray(self.step, dtype=np.int64)
        return out

    @classmethod
    def from_columns(cls, columns: dict, metadata: dict | None = None) -> Trajectory:
        """The inverse of `columns`; every name of `COLUMNS` must be there."""
        missing = [name for name, _, _ in COLUMNS if name not in columns]
        if missing:
            raise TrajectoryFormatError(f"trajectory columns missing: {', '.join(missing)}")

        def rows(names):
            return np.vstack([np.asarray(columns[n], dtype=float) for n in names])

        names = [name for name, _, _ in COLUMNS]
        return cls(
            t=np.asarray(columns["t"], dtype=float),
            q=rows(names[1:6]),
            qdot=rows(names[6:11]),
            u=rows(names[11:15]),
            y=rows(names[15:19]),
            ydot=rows(names[19:23]),
            w=np.asarray(columns["w"], dtype=float),
            stance_foot=rows(["stance_foot_x", "stance_foot_z"]),
            ground_force=rows(["F_T", "F_N"]),
            step=np.asarray(columns["step"], dtype=np.int64),
            metadata=dict(metadata or {}),
        )


def trajectory(result, *, w: float | None = None) -> Trajectory:
    """The time series of a `WalkResult` of `closed_loop.walk`, one sample per logged time.

    The loop must have been built with ``build_closed_loop(..., trajectory=True)`` (for y).
    w comes from the PI supervisor's log when there is one; without a supervisor the
    controller's w is constant, 0 unless the loop was walked with ``walk(..., w=...)``,
    which the result does not record: pass the same `w` here.
    """
    logs = getattr(result, "logs", None)
    needed = ("state", "u", "stance_force", "step_record", "outputs")
    if not isinstance(logs, dict) or not set(needed) <= set(logs):
        raise ValueError(
            "result must be a WalkResult of closed_loop.walk on a loop built with trajectory=True "
            f"(it needs the logs {', '.join(needed)})"
        )
    t = np.asarray(logs["state"][0], dtype=float)
    for name in needed + (("pi_state",) if "pi_state" in logs else ()):
        if not np.array_equal(logs[name][0], t):
            raise ValueError(f"the {name} log is not sampled at the state's times")
    record = logs["step_record"][1]
    outputs = logs["outputs"][1]
    if "pi_state" in logs:
        if w is not None:
            raise ValueError("w comes from the PI supervisor's log in a loop with PI; do not give it")
        w_samples = logs["pi_state"][1][1].astype(float)
    else:
        w = 0.0 if w is None else w
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
            raise ValueError(f"w must be a finite number of rad, got {w!r}")
        w_samples = np.full(len(t), float(w))
    x = logs["state"][1]
    metadata = {
        "status": result.status,
        "reason": result.reason,
        "steps": len(result.steps),
        "duration_s": float(result.duration),
        "samples": "one per logged time of closed_loop.walk: the end of every integrator step",
    }
    return Trajectory(
        t=t.copy(),
        q=x[:NQ].astype(float),
        qdot=x[NQ:].astype(float),
        u=logs["u"][1].astype(float),
        y=outputs[:NU].astype(float),
        ydot=outputs[NU:].astype(float),
        w=w_samples,
        stance_foot=record[[StepRecord.FOOT_X, StepRecord.FOOT_Z]].astype(float),
        ground_force=logs["stance_force"][1].astype(float),
        step=np.rint(record[StepRecord.STEP_COUNT]).astype(np.int64) + 1,
        metadata=metadata,
    )


def trajectory_format(path) -> str:
    """'csv', 'npz' or 'parquet' from the file's extension; TrajectoryFormatError otherwise.

    Parquet needs pyarrow (the ``parquet`` extra); its absence is reported here, before any work.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise TrajectoryFormatError(
            f"{path}: unknown trajectory format {suffix or '(no extension)'!r}; "
            f"use a file name ending in {', '.join(FORMATS)}"
        )
    kind = FORMATS[suffix]
    if kind == "parquet":
        _pyarrow(path)
    return kind


def _pyarrow(path):
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise TrajectoryFormatError(
            f"{path}: Parquet needs pyarrow, which is not installed: {PARQUET_HINT}, or write .csv or .npz"
        ) from None
    return pyarrow, pyarrow.parquet


def write_trajectory(
    path, result, metadata: dict | None = None, *, w: float | None = None, seed: int | None = None
) -> Trajectory:
    """Writes the time series of `result` (a WalkResult or a Trajectory) to `path`; returns it.

    The format follows the extension (`FORMATS`): CSV with a header row of column names and one
    row per sample, and beside it (`sidecar_path`) a JSON file of its columns in order with their
    units and descriptions, the units by name and the metadata; NPZ with one array per column
    and ``_columns``, ``_units`` and ``_metadata`` (JSON) arrays;
    Parquet with each column's unit and description in its field metadata and the units and
    metadata (JSON) in the schema's ``rabbit_drake`` entry. `metadata` (JSON-serialisable) is
    added to the run's, and ``provenance`` (`provenance.provenance` of `seed`, the run's noise seed)
    unless it gives one; `w` as in `trajectory`.
    """
    from .provenance import provenance

    kind = trajectory_format(path)
    traj = result if isinstance(result, Trajectory) else trajectory(result, w=w)
    meta = {**traj.metadata, "provenance": provenance(seed), **(metadata or {})}
    columns = traj.columns()
    with replacing(path) as tmp:  # a file of the whole run or none (the old one stays)
        if kind == "csv":
            _write_csv(tmp, columns, meta, Path(path))
        elif kind == "npz":
            names = [name for name, _, _ in COLUMNS]
            with tmp.open("wb") as f:
                np.savez(
                    f,
                    **columns,
                    _columns=np.array(names),
                    _units=np.array([UNITS[n] for n in names]),
                    _metadata=np.array(json.dumps(meta)),
                )
        else:
            _write_parquet(tmp, columns, meta)
    return Trajectory.from_columns(columns, meta)


def sidecar_path(path) -> Path:
    """The JSON file of a CSV trajectory's units and metadata: walk.csv -> walk.csv.json."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _write_csv(tmp: Path, columns: dict, meta: dict, path: Path) -> None:
    """The table into `tmp` (renamed onto `path` afterwards) and, whole, the sidecar of `path`."""
    names = [name for name, _, _ in COLUMNS]
    floats = np.column_stack([columns[n] for n in names[:-1]])
    with tmp.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(names) + "\n")
        for row, step in zip(floats, columns["step"]):
            f.write(",".join(repr(float(v)) for v in row) + f",{int(step)}\n")
    sidecar = {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "file": path.name,
        "rows": "one per sample, after the header row of column names",
        "columns": [{"name": name, "unit": unit, "description": text} for name, unit, text in COLUMNS],
        "units": UNITS,
        "metadata": meta,
    }
    write_text(sidecar_path(path), json.dumps(sidecar, indent=2) + "\n")


def _write_parquet(path: Path, columns: dict, meta: dict) -> None:
    pa, pq = _pyarrow(path)
    fields = [
        pa.field(
            name,
            pa.int64() if name == "step" else pa.float64(),
            metadata={"unit": unit, "description": text},
        )
        for name, unit, text in COLUMNS
    ]
    schema = pa.schema(fields, metadata={"rabbit_drake": json.dumps({"units": UNITS, "metadata": meta})})
    table = pa.Table.from_arrays([pa.array(columns[f.name]) for f in fields], schema=schema)
    pq.write_table(table, path)


def read_trajectory(path) -> Trajectory:
    """Reads a file of `write_trajectory` back (any of its formats), checking every column's unit.

    A CSV file needs its sidecar JSON (`sidecar_path`); a CSV of an earlier version, with its units
    and metadata in ``#`` lines under the header, reads too."""
    kind = trajectory_format(path)
    path = Path(path)
    if kind == "csv":
        columns, units, meta = _read_csv(path)
    elif kind == "npz":
        with np.load(path, allow_pickle=False) as f:
            names = [str(n) for n in f["_columns"]]
            units = dict(zip(names, (str(u) for u in f["_units"])))
            columns = {n: f[n] for n in names}
            meta = json.loads(str(f["_metadata"]))
    else:
        _, pq = _pyarrow(path)
        table = pq.read_table(path)
        columns = {name: table.column(name).to_numpy() for name in table.column_names}
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
        meta = json.loads(table.schema.metadata[b"rabbit_drake"])["metadata"]
    wrong = [f"{n} in {units.get(n)!r}" for n in UNITS if n in units and units[n] != UNITS[n]]
    if wrong:
        raise TrajectoryFormatError(f"{path}: unexpected units: {', '.join(wrong)}")
    return Trajectory.from_columns(columns, meta)


def _read_csv(path: Path):
    """(columns, units, metadata) of a CSV trajectory: units and metadata from its sidecar JSON, or
    from the ``#`` lines of the files of earlier versions (a ``# units:`` row under the header)."""
    with path.open(encoding="utf-8") as f:
        names = f.readline().strip().split(",")
        second = f.readline()
    if second.startswith("#"):  # an earlier version's file: units and metadata in comment lines
        units, meta = _csv_comments(path, names)
    else:
        units, meta = _read_sidecar(path, names)
    data = np.loadtxt(path, delimiter=",", comments="#", skiprows=1, ndmin=2)
    columns = {n: data[:, j] for j, n in enumerate(names)}
    if "step" in columns:
        columns["step"] = np.rint(columns["step"]).astype(np.int64)
    return columns, units, meta


def _read_sidecar(path: Path, names: list[str]):
    sidecar = sidecar_path(path)
    if not sidecar.exists():
        raise TrajectoryFormatError(
            f"{path}: its units and metadata file {sidecar.name} is missing (it is written beside the CSV); "
            "the CSV alone reads with any CSV reader, the columns in rabbit_drake.trajectory.COLUMNS"
        )
    try:
        data = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise TrajectoryFormatError(
            f"{sidecar}: not a trajectory's units and metadata file ({err})"
        ) from None
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
        raise TrajectoryFormatError(f"{sidecar}: not a trajectory's units and metadata file")
    if data.get("version") != SIDECAR_VERSION:
        raise TrajectoryFormatError(
            f"{sidecar}: unsupported version {data.get('version')!r}; this package reads {SIDECAR_VERSION}"
        )
    order = [c.get("name") for c in data.get("columns", [])]
    if order != names:
        raise TrajectoryFormatError(f"{path}: the header's columns are not those of {sidecar.name}")
    return dict(data.get("units", {})), dict(data.get("metadata", {}))


def _csv_comments(path: Path, names: list[str]):
    with path.open(encoding="utf-8") as f:
        f.readline()
        units_line = f.readline().strip()
        if not units_line.startswith("# units: "):
            raise TrajectoryFormatError(f"{path}: the second line must be the '# units: ...' row")
        units = dict(zip(names, units_line[len("# units: ") :].split(",")))
        meta = {}
        for line in f:
            if line.startswith("# metadata: "):
                meta = json.loads(line[len("# metadata: ") :])
            if not line.startswith("#"):
                break
    return units, meta


__all__ = [
    "COLUMNS",
    "FORMATS",
    "Trajectory",
    "TrajectoryFormatError",
    "UNITS",
    "read_trajectory",
    "sidecar_path",
    "trajectory",
    "trajectory_format",
    "write_trajectory",
]
