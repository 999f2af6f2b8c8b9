"""Trajectories out: the documented columns and units, and agreement with the step records and physics."""

import json

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from rabbit_drake.cli import main
from rabbit_drake.closed_loop import PiSettings, build_closed_loop, walk
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import R, RabbitModel
from rabbit_drake.supervisor import PiGains, SetpointSchedule
from rabbit_drake.trajectory import (
    COLUMNS,
    UNITS,
    TrajectoryFormatError,
    read_trajectory,
    sidecar_path,
    trajectory,
    trajectory_format,
    write_trajectory,
)

NAMES = (
    ["t", "q31", "q32", "q41", "q42", "q1", "dq31", "dq32", "dq41", "dq42", "dq1"]
    + ["u1", "u2", "u3", "u4", "y1", "y2", "y3", "y4", "dy1", "dy2", "dy3", "dy4"]
    + ["w", "stance_foot_x", "stance_foot_z", "F_T", "F_N", "step"]
)
EXPECTED_UNITS = (
    ["s"]
    + ["rad"] * 5
    + ["rad/s"] * 5
    + ["N m"] * 4
    + ["rad"] * 4
    + ["rad/s"] * 4
    + ["rad", "m", "m", "N", "N", "1"]
)


@pytest.fixture(scope="module")
def run():
    """Three steps with PI towards 0.45 m/s from the 0.50 m/s gait: w changes at every impact."""
    gait = load_gait("wgk2003-0.50")
    pi = PiSettings(PiGains(5.0, 2.0), SetpointSchedule.constant(0.45))
    result = walk(build_closed_loop(gait, pi=pi, trajectory=True), 3)
    assert result.status == "walking" and len(result.steps) == 3
    return gait, result, trajectory(result)


def test_columns_and_units_are_the_documented_ones():
    assert [name for name, _, _ in COLUMNS] == NAMES
    assert [UNITS[n] for n in NAMES] == EXPECTED_UNITS


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".parquet"])
def test_each_format_holds_the_columns_with_their_units_exactly(run, tmp_path, suffix):
    _, result, traj = run
    path = tmp_path / f"walk{suffix}"
    write_trajectory(path, result, {"gait": "wgk2003-0.50"})
    if suffix == ".csv":
        lines = path.read_text().splitlines()
        assert lines[0].split(",") == NAMES and len(lines) == len(traj) + 1
        assert not [line for line in lines if line.startswith("#")]
        sidecar = json.loads(sidecar_path(path).read_text())
        assert sidecar_path(path).name == "walk.csv.json" and sidecar["file"] == "walk.csv"
        assert [c["name"] for c in sidecar["columns"]] == NAMES and sidecar["metadata"][
            "gait"
        ] == "wgk2003-0.50"
        assert [c["unit"] for c in sidecar["columns"]] == EXPECTED_UNITS
        units = sidecar["units"]
    elif suffix == ".npz":
        with np.load(path, allow_pickle=False) as f:
            assert list(f["_columns"]) == NAMES
            units = dict(zip(f["_columns"], f["_units"]))
            assert json.loads(str(f["_metadata"]))["gait"] == "wgk2003-0.50"
    else:
        import pyarrow.parquet as pq

        schema = pq.read_schema(path)
        assert schema.names == NAMES
        units = {f.name: f.metadata[b"unit"].decode() for f in schema}
        assert json.loads(schema.metadata[b"rabbit_drake"])["units"] == UNITS
    assert units == dict(zip(NAMES, EXPECTED_UNITS))
    back = read_trajectory(path)
    for name, values in traj.columns().items():
        assert np.array_equal(back.columns()[name], values), name  # bit for bit, CSV included
    assert back.metadata["status"] == "walking" and back.metadata["gait"] == "wgk2003-0.50"


def test_the_csv_reads_with_any_csv_reader_at_its_defaults(run, tmp_path):
    """Header on the first line, then the samples: the csv module, numpy and pandas take it as it is."""
    import csv

    _, result, traj = run
    path = tmp_path / "walk.csv"
    write_trajectory(path, result)
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == NAMES and len(rows) == len(traj)
    assert [float(r["t"]) for r in rows] == list(traj.t) and [int(r["step"]) for r in rows] == list(traj.step)
    table = np.genfromtxt(path, delimiter=",", names=True)
    assert table.dtype.names == tuple(NAMES) and len(table) == len(traj)
    np.testing.assert_array_equal(table["F_N"], traj.ground_force[1])
    try:
        import pandas
    except ImportError:
        pytest.skip("pandas is not installed (the csv module and numpy read the file above)")
    frame = pandas.read_csv(path)
    assert list(frame.columns) == NAMES and len(frame) == len(traj)
    np.testing.assert_array_equal(frame["q1"].to_numpy(), traj.q[4])
    assert frame["step"].dtype.kind == "i"


def test_a_csv_of_the_earlier_format_still_reads_and_a_missing_sidecar_is_clear(run, tmp_path):
    """The files of earlier versions: a '# units:' row under the header and '#' lines of metadata."""
    _, result, traj = run
    columns = traj.columns()
    old = tmp_path / "old.csv"
    lines = [
        ",".join(NAMES),
        "# units: " + ",".join(EXPECTED_UNITS),
        "# rabbit-drake trajectory: one row per sample; the units row above is aligned with the header",
        *(f"# {name} ({unit}): {text}" for name, unit, text in COLUMNS),
        "# metadata: " + json.dumps({**traj.metadata, "gait": "wgk2003-0.50"}),
    ]
    rows = [
        ",".join(repr(float(columns[n][k])) for n in NAMES[:-1]) + f",{columns['step'][k]}"
        for k in range(len(traj))
    ]
    old.write_text("\n".join(lines + rows) + "\n")
    back = read_trajectory(old)
    for name, values in columns.items():
        assert np.array_equal(back.columns()[name], values), name
    assert back.metadata["gait"] == "wgk2003-0.50" and back.metadata["status"] == "walking"
    new = tmp_path / "new.csv"
    write_trajectory(new, result)
    sidecar_path(new).unlink()
    with pytest.raises(
        TrajectoryFormatError, match=r"new\.csv: its units and metadata file new\.csv\.json is missing"
    ):
        read_trajectory(new)


def test_step_index_changes_exactly_at_the_impact_times(run):
    _, result, traj = run
    assert np.all(np.diff(traj.t) > 0)
    assert np.all(np.diff(traj.step) >= 0) and set(np.diff(traj.step)) == {0, 1}
    assert traj.step[0] == 1
    for s in result.steps:
        last = np.flatnonzero(traj.step == s.step)[-1]
        assert traj.t[last] == s.t_impact  # the sample at heel strike is the last of its step
        assert traj.step[last + 1] == s.step + 1 and traj.t[last + 1] > s.t_impact


def test_stance_foot_jumps_by_the_step_length_to_where_the_swing_foot_struck(run):
    gait, result, traj = run
    model = RabbitModel(gait.params)
    np.testing.assert_array_equal(traj.stance_foot[:, traj.step == 1], 0.0)
    for s in result.steps:
        last = np.flatnonzero(traj.step == s.step)[-1]
        jump = traj.stance_foot[:, last + 1] - traj.stance_foot[:, last]
        assert jump[0] == pytest.approx(s.step_length, abs=1e-15)
        # To where the swing foot of q- is: on the ground (heel strike located to 3e-9 m), one step ahead.
        np.testing.assert_allclose(jump, model.swing_foot_position(traj.q[:, last]), atol=1e-14)
        assert abs(jump[1]) < 3e-9
        # Just after the impact (one 7.5e-9 s integrator step later) the legs are relabelled: q+ = R q-.
        np.testing.assert_allclose(traj.q[:, last + 1], R @ traj.q[:, last], atol=3e-8)
        # The rate of the step from the file alone.
        start = 0.0 if s.step == 1 else result.steps[s.step - 2].t_impact
        assert jump[0] / (traj.t[last] - start) == pytest.approx(s.rate, abs=1e-12)


def test_w_is_the_supervisors_for_each_step_and_y_is_eq_3_at_q_and_w(run):
    gait, result, traj = run
    assert gait.has_default_delta_alpha  # the loop walks on alpha + w delta_alpha: Gait.at(w)
    assert result.steps[1].w == pytest.approx(5.0 * (0.45 - result.steps[0].rate))
    for s in result.steps:
        inside = traj.step == s.step
        assert np.all(traj.w[inside] == s.w)
    for j in np.linspace(0, len(traj) - 1, 25).astype(int):
        y, ydot = gait.outputs(traj.q[:, j], traj.qdot[:, j], gait.at(traj.w[j]).alpha)
        np.testing.assert_allclose(traj.y[:, j], y, atol=1e-14)
        np.testing.assert_allclose(traj.ydot[:, j], ydot, atol=1e-13)


def test_ground_force_is_the_change_of_momentum_newton(run):
    """Over each step: integral (F - m g) dt = m (v_com(end) - v_com(start)), within the spline's accuracy."""
    gait, result, traj = run
    model = RabbitModel(gait.params)
    m, g = gait.params.total_mass, gait.params.gravity

    def momentum(j):
        return m * model.com_jacobian(traj.q[:, j]) @ traj.qdot[:, j]

    for s in result.steps:
        idx = np.flatnonzero(traj.step == s.step)
        t = traj.t[idx]
        impulse = CubicSpline(t, traj.ground_force[:, idx], axis=1).integrate(t[0], t[-1])
        change = momentum(idx[-1]) - momentum(idx[0])
        np.testing.assert_allclose(impulse - [0.0, m * g * (t[-1] - t[0])], change, atol=1e-3)  # of ~9 N s
        assert np.all(traj.ground_force[1, idx] > 0)
        assert np.all(np.abs(traj.ground_force[0, idx]) < 0.6 * traj.ground_force[1, idx])


def test_without_pi_w_is_the_fixed_one_and_a_loop_without_outputs_is_refused():
    gait = load_gait("wgk2003-0.50")
    result = walk(build_closed_loop(gait, trajectory=True), 1, w=0.1)
    traj = trajectory(result, w=0.1)
    np.testing.assert_array_equal(traj.w, 0.1)
    assert gait.has_default_delta_alpha
    y, _ = gait.outputs(traj.q[:, -1], traj.qdot[:, -1], gait.at(0.1).alpha)
    np.testing.assert_allclose(traj.y[:, -1], y, atol=1e-14)
    with pytest.raises(ValueError, match="trajectory=True"):
        trajectory(walk(build_closed_loop(gait), 1))
    with pytest.raises(ValueError, match="w must be a finite number"):
        trajectory(result, w=float("nan"))


def test_file_names_and_a_missing_pyarrow_are_clear(monkeypatch, tmp_path):
    for name in ("walk.txt", "walk"):
        with pytest.raises(
            TrajectoryFormatError, match=r"unknown trajectory format .*\.csv, \.npz, \.parquet"
        ):
            trajectory_format(name)
    assert trajectory_format("a/WALK.CSV") == "csv"
    monkeypatch.setitem(__import__("sys").modules, "pyarrow", None)  # as if not installed
    with pytest.raises(TrajectoryFormatError, match=r"rabbit-drake\[parquet\]"):
        trajectory_format(tmp_path / "walk.parquet")


def test_cli_writes_the_trajectory_of_the_run_it_prints(capsys, tmp_path):
    path = tmp_path / "walk.npz"
    code = main(["simulate", "--gait", "wgk2003-0.50", "--steps", "2", "--json", "--trajectory", str(path)])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["status"] == "walking"
    traj = read_trajectory(path)
    assert data["trajectory"] == {"file": str(path), "samples": len(traj)}
    assert traj.metadata["gait"] == "wgk2003-0.50" and traj.metadata["scenario"] == data["scenario"]
    for step in data["steps"]:
        last = np.flatnonzero(traj.step == step["step"])[-1]
        assert traj.t[last] == step["t_impact"]
    code = main(
        ["simulate", "--gait", "wgk2003-0.50", "--steps", "1", "--trajectory", str(tmp_path / "w.csv")]
    )
    out = capsys.readouterr().out
    assert code == 0 and f"(units and metadata in {tmp_path / 'w.csv.json'} beside it)" in out
    assert read_trajectory(tmp_path / "w.csv").metadata["gait"] == "wgk2003-0.50"


def test_cli_checks_the_trajectory_file_before_the_run(capsys, tmp_path, monkeypatch):
    import rabbit_drake.closed_loop as closed_loop

    monkeypatch.setattr(closed_loop, "walk", lambda *a, **k: pytest.fail("the run started"))
    for path, message in (
        (tmp_path / "walk.txt", "unknown trajectory format '.txt'"),
        (tmp_path / "missing" / "walk.csv", "does not exist"),
    ):
        code = main(["simulate", "--gait", "wgk2003-0.50", "--trajectory", str(path)])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith(f"rabbit-drake simulate: error: --trajectory {path}"), err
        assert message in err and "Traceback" not in err
