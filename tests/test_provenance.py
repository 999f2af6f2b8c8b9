"""Every result file and report says what computed it: the versions and the seed (`provenance`)."""

import json
import platform
from importlib import metadata

import numpy as np
import pytest

from rabbit_drake.cli import main
from rabbit_drake.provenance import FIELDS, provenance
from rabbit_drake.scenario import Scenario, run_scenario
from rabbit_drake.sweep import PROVENANCE_COLUMNS, ROW_COLUMNS, read_table, sweep_to_file
from rabbit_drake.trajectory import read_trajectory, sidecar_path


def test_the_record_names_the_versions_and_the_seed():
    record = provenance(7)
    assert tuple(record) == FIELDS and record["seed"] == 7 and provenance()["seed"] is None
    assert record["python_version"] == platform.python_version()
    assert record["drake_version"] == metadata.version("drake")
    assert record["numpy_version"] == np.__version__ == metadata.version("numpy")
    assert record["rabbit_drake_version"] == metadata.version("rabbit-drake")
    with pytest.raises(ValueError, match="provenance seed must be an integer or None, got 1.5"):
        provenance(1.5)


def test_a_sweep_row_records_where_it_was_computed(tmp_path):
    out = tmp_path / "runs.parquet"
    scenario = Scenario(steps=1, control_period=2e-3, sensor_noise=1e-5, seed=3)
    sweep_to_file([scenario], out, scheduler="serial", progress=False)
    (row,) = read_table(out)
    assert set(PROVENANCE_COLUMNS) <= set(ROW_COLUMNS) and "seed" not in PROVENANCE_COLUMNS
    assert {k: row[k] for k in FIELDS} == provenance(3)  # the row's seed column is the run's seed


def test_trajectory_metadata_and_analyze_json_record_it(tmp_path, capsys):
    run = run_scenario(Scenario(steps=1, control_period=2e-3, sensor_noise=1e-5, seed=5), trajectory=True)
    path = tmp_path / "walk.csv"
    run.write_trajectory(path)
    meta = json.loads(sidecar_path(path).read_text())["metadata"]
    assert meta["provenance"] == provenance(5) and meta["scenario"]["seed"] == 5
    assert read_trajectory(path).metadata["provenance"] == provenance(5)
    assert main(["analyze", "--gait", "wgk2003-0.50", "--no-full-order", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["provenance"] == provenance()
