"""Scenario (one description of a run) and the sweep engine (many runs, same rows wherever they run)."""

import json

import numpy as np
import pytest

from rabbit_drake.cli import main
from rabbit_drake.closed_loop import HipForce, PiSettings, build_closed_loop, walk
from rabbit_drake.controller import FiniteTime
from rabbit_drake.gaits import load_gait
from rabbit_drake.plant import RabbitPlant
from rabbit_drake.scenario import Scenario, run_scenario
from rabbit_drake.supervisor import PiGains, SetpointSchedule
from rabbit_drake.sweep import SweepSpec, read_table, run_sweep, steps_path, sweep_to_file
from rabbit_drake.virtual_constraints import Gait


def test_scenario_json_round_trip_and_validation(tmp_path):
    s = Scenario(gait="wgk2003-0.50", steps=7, kp=5, ki=2, setpoint="6:0.45,10:0.5", force_x=-3, seed=4)
    assert Scenario.from_json(json.loads(json.dumps(s.to_json()))) == s
    assert Scenario.load(s.save(tmp_path / "s.json")) == s
    assert s.key() == Scenario.load(tmp_path / "s.json").key() != s.replace(seed=5).key()
    for changes, message in (
        ({"steps": 0}, r"scenario steps: must be in \[1, 100000\], got 0"),
        ({"kp": 5.0}, "give both PI gains or neither"),
        ({"setpoint": "0.5"}, "scenario setpoint: needs the PI gains kp and ki"),
        ({"ground": "ice"}, "scenario ground: must be one of rigid, compliant"),
        ({"control_delay": 2}, "need a control_period"),
        ({"push_phase": 1.0}, r"must be in \(0, 1\), got 1.0 \(a phase inside the step\)"),
        ({"mismatch_femur": -1.0}, r"scenario mismatch_femur: must be in \[0.1, 10\], got -1.0"),
        ({"integrator": "euler"}, "scenario integrator"),
    ):
        with pytest.raises(ValueError, match=message):
            Scenario(**changes)
    with pytest.raises(ValueError, match="unknown scenario fields"):
        Scenario.from_json({"format": "rabbit-drake-scenario", "version": 1, "gaits": "x"})
    with pytest.raises(ValueError, match="unsupported scenario version"):
        Scenario.from_json({"format": "rabbit-drake-scenario", "version": 9})


def test_run_scenario_is_the_closed_loop_it_describes():
    """The one path from a description to a result gives what the parts give when wired by hand."""
    s = Scenario(steps=4, kp=5.0, ki=2.0, setpoint="0.52", pi_from_step=2, force_x=-3.0, force_from_step=2)
    s = s.replace(stabiliser="finite-time")
    gait = load_gait("wgk2003-0.50")
    loop = build_closed_loop(
        gait,
        pi=PiSettings(PiGains(5.0, 2.0), SetpointSchedule.constant(0.52), 2),
        hip_force=HipForce((-3.0, 0.0), 2),
        stabiliser=FiniteTime(),
    )
    by_hand = walk(loop, 4)
    assert [st.to_dict() for st in run_scenario(s).walk.steps] == [st.to_dict() for st in by_hand.steps]


def test_cli_saves_and_runs_scenarios(tmp_path, capsys):
    path = tmp_path / "a.json"
    args = [
        "simulate",
        "--gait",
        "wgk2003-0.50",
        "--steps",
        "3",
        "--pi",
        "5,2",
        "--setpoint",
        "0.52",
        "--json",
    ]
    assert main([*args, "--save-scenario", str(path)]) == 0
    first = json.loads(capsys.readouterr().out)
    assert Scenario.load(path).to_dict() == first["scenario"]
    assert main(["simulate", "--scenario", str(path), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again == first
    # Options override the file's fields.
    assert main(["simulate", "--scenario", str(path), "--steps", "2", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["steps"]) == 2


def test_sweep_spec_grid_and_seeded_draws():
    spec = SweepSpec(
        Scenario(steps=2),
        grid={"force_x": [-1.0, 0.0]},
        random={"mismatch_torso": (0.9, 1.1), "seed": (0, 1000)},
        samples=3,
        seed=7,
    )
    runs = spec.scenarios()
    assert len(runs) == 6 and [r.force_x for r in runs] == [-1.0] * 3 + [0.0] * 3
    torso = [r.mismatch_torso for r in runs[:3]]
    assert [r.mismatch_torso for r in runs[3:]] == torso  # the same draws at every grid point
    assert all(0.9 <= t <= 1.1 for t in torso) and len(set(torso)) == 3
    assert all(isinstance(r.seed, int) for r in runs)
    assert SweepSpec.from_json(spec.to_json()).scenarios() == runs
    other = SweepSpec(spec.base, spec.grid, spec.random, spec.samples, seed=8).scenarios()
    assert [r.mismatch_torso for r in other[:3]] != torso
    with pytest.raises(ValueError, match="unknown scenario field 'forcex'"):
        SweepSpec(Scenario(), grid={"forcex": [1.0]})


def test_sweep_rows_are_the_same_serially_on_a_pool_and_on_dask():
    scenarios = [
        Scenario(steps=2, kp=5.0, ki=2.0, setpoint="0.48"),
        Scenario(steps=2, mismatch_torso=1.1),
        # Seeded sensor noise (at 1e-4 rad this seed's torques jump out of the friction cone at t = 0.708 s).
        Scenario(steps=2, control_period=2e-3, sensor_noise=1e-5, seed=3),
    ]
    serial = run_sweep(scenarios, scheduler="serial", progress=False)
    pool = run_sweep(scenarios, scheduler="processes", workers=2, progress=False)
    dask = run_sweep(scenarios, scheduler="dask-local", workers=2, progress=False)
    assert serial.rows == pool.rows == dask.rows
    assert serial.steps == pool.steps == dask.steps
    assert [r["status"] for r in serial.rows] == ["walking"] * 3
    assert serial.rows[0]["run_id"] == scenarios[0].key()
    # Each row says what integrated it: the plant's defaults, continuous and digital.
    continuous = (RabbitPlant.default_integrator, RabbitPlant.default_accuracy)
    digital = (RabbitPlant.sampled_integrator, RabbitPlant.default_accuracy)
    assert [(r["integrator_used"], r["accuracy_used"]) for r in serial.rows] == [continuous] * 2 + [digital]


def test_a_scenario_given_twice_runs_once_and_has_its_row_twice(monkeypatch):
    import rabbit_drake.sweep as sweep

    calls = []
    monkeypatch.setattr(sweep, "run_one", _counting(calls))
    a, b = Scenario(steps=1), Scenario(steps=1, force_x=-1.0)
    result = run_sweep([a, b, a], scheduler="serial", progress=False)
    assert len(calls) == 2
    assert [r["run_id"] for r in result.rows] == [a.key(), b.key(), a.key()]
    assert len(result.steps) == 2


def test_sweep_to_file_writes_tables_and_skips_runs_done(tmp_path, monkeypatch):
    import rabbit_drake.sweep as sweep

    runs = [Scenario(steps=1), Scenario(steps=1, force_x=-2.0)]
    for name in ("runs.csv", "runs.parquet"):
        out = tmp_path / name
        first = sweep_to_file(runs, out, scheduler="serial", progress=False)
        rows = read_table(out)
        assert [r["run_id"] for r in rows] == [s.key() for s in runs]
        assert rows[1]["force_x"] == -2.0 and rows[0]["status"] == "walking"
        assert len(read_table(steps_path(out))) == 2
        calls = []
        monkeypatch.setattr(sweep, "run_one", _counting(calls))
        # The table of a sweep stopped after its first run: the rerun runs the other one only.
        sweep.write_table(out, rows[:1], sweep.ROW_COLUMNS)
        again = sweep_to_file(runs, out, scheduler="serial", progress=False)
        monkeypatch.undo()
        assert len(calls) == 1
        assert [r["run_id"] for r in again.rows] == [s.key() for s in runs]
        assert np.isclose(again.rows[0]["final_rate"], first.rows[0]["final_rate"])
        assert read_table(out) == again.rows and len(read_table(steps_path(out))) == 2


def _counting(calls):
    from rabbit_drake.sweep import run_one

    def counted(data):
        calls.append(data)
        return run_one(data)

    return counted


def test_sweep_cli(tmp_path, capsys):
    spec = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0, -1.0]})
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(spec.to_json()))
    out = tmp_path / "runs.csv"
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", "serial", "--quiet", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["runs"] == 2 and summary["statuses"] == {"walking": 2}
    code = main(["sweep", str(path), "--out", str(tmp_path / "runs.txt")])
    assert code == 2 and ".parquet or .csv" in capsys.readouterr().err
    path.write_text('{"format": "rabbit-drake-sweep", "version": 1, "grid": {"nope": [1]}}')
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert "unknown scenario field 'nope'" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", "moon"]) == 2


def test_sweep_on_a_running_dask_scheduler_by_address():
    from distributed import LocalCluster

    scenarios = [Scenario(steps=1), Scenario(steps=1, force_x=-1.0)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        remote = run_sweep(scenarios, scheduler=cluster.scheduler_address, progress=False)
    assert remote.rows == run_sweep(scenarios, scheduler="serial", progress=False).rows


def test_workers_map_keeps_the_order():
    import math

    from rabbit_drake.parallel import Workers

    items = [4.0, 9.0, 16.0, 25.0]
    for scheduler in ("serial", "processes"):
        with Workers(scheduler, 2) as workers:
            assert workers.map(math.sqrt, items) == [2.0, 3.0, 4.0, 5.0]


def test_a_scenario_with_a_gait_object_serialises_it_inline_and_runs_anywhere(tmp_path):
    """A Gait in memory (here the paper's gait at a PI offset): its Scenario's file holds the gait, runs
    again as it is, and gives the same rows serially, on the process pool and on Dask."""
    gait = load_gait("wgk2003-0.50").at(0.05)
    s = Scenario(gait=gait, steps=2)
    assert s.gait is gait and s.gait_name == "wgk2003-0.50 at w = +0.05"
    assert s.to_json()["gait"] == gait.to_json()  # inline, as its JSON object
    loaded = Scenario.load(s.save(tmp_path / "s.json"))
    assert loaded == s and loaded.key() == s.key() and loaded.gait is not gait
    assert np.array_equal(loaded.load_gait().alpha, gait.alpha)
    assert Scenario.from_row(s.to_row()) == s  # a sweep's row holds the gait's JSON text
    assert s != s.replace(gait="wgk2003-0.50") and s.replace(steps=3) != s
    named = Scenario(steps=2)
    assert named.to_dict()["gait"] == "wgk2003-0.50" and named.key() == Scenario(steps=2).key()
    with pytest.raises(ValueError, match="scenario gait: must be a shipped gait name, a gait file or a Gait"):
        Scenario(gait=3)
    with pytest.raises(ValueError, match="violates the impact-invariance"):
        Scenario(gait=Gait(gait.alpha + 1e-3, gait.theta_plus, gait.theta_minus, gait.params))
    scenarios = [s, s.replace(kp=5.0, ki=2.0, setpoint="0.5"), named]
    serial = run_sweep(scenarios, scheduler="serial", progress=False)
    pool = run_sweep(scenarios, scheduler="processes", workers=2, progress=False)
    dask = run_sweep(scenarios, scheduler="dask-local", workers=2, progress=False)
    assert serial.rows == pool.rows == dask.rows and serial.steps == pool.steps == dask.steps
    assert [r["status"] for r in serial.rows] == ["walking"] * 3
    # The gait moved by w = +0.05 walks faster than the gait; with PI back to 0.5 m/s from w = 0.05.
    assert serial.rows[0]["final_rate"] > 0.52 > 0.5 == pytest.approx(serial.rows[2]["final_rate"], abs=1e-4)
    # In a sweep's spec and table: the grid takes gaits too, the table keeps the gait as its JSON text.
    spec = SweepSpec(Scenario(steps=1), grid={"gait": [gait, "wgk2003-0.50"]})
    assert SweepSpec.from_json(json.loads(json.dumps(spec.to_json()))).scenarios() == spec.scenarios()
    out = tmp_path / "runs.parquet"
    sweep_to_file(spec, out, scheduler="serial", progress=False)
    rows = read_table(out)
    assert [Scenario.from_row(r) for r in rows] == spec.scenarios()
    assert json.loads(rows[0]["gait"])["name"] == gait.name and rows[1]["gait"] == "wgk2003-0.50"
