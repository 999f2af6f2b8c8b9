"""No data lost: a write that stops half-way leaves the old file whole, and a sweep never writes over
another sweep's rows."""

import json

import numpy as np
import pytest

from rabbit_drake.cli import main
from rabbit_drake.files import replacing, write_text
from rabbit_drake.scenario import Scenario
from rabbit_drake.sweep import (
    ROW_COLUMNS,
    SweepSpec,
    journal_path,
    read_table,
    run_one,
    steps_path,
    sweep_hash,
    sweep_to_file,
    write_table,
)


class DiskFull(OSError):
    pass


def _left_behind(directory):
    """Files other than the ones named: temporary files a write left."""
    return sorted(p.name for p in directory.iterdir() if p.name.startswith("."))


def test_replacing_keeps_the_old_file_when_the_block_raises(tmp_path):
    path = tmp_path / "report.json"
    path.write_text("old\n")
    with pytest.raises(DiskFull), replacing(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".json" and tmp != path
        tmp.write_text("half of the n")
        raise DiskFull("no space left on device")
    assert path.read_text() == "old\n" and _left_behind(tmp_path) == []
    with pytest.raises(KeyboardInterrupt), replacing(path) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert path.read_text() == "old\n" and _left_behind(tmp_path) == []
    path.chmod(0o640)
    assert write_text(path, "new\n") == path
    assert path.read_text() == "new\n" and _left_behind(tmp_path) == []
    assert path.stat().st_mode & 0o777 == 0o640  # the file's permissions are kept


def _truncating(write, where: int = 0):
    """`write` replaced by one that leaves half of what it wrote into its argument `where` (a path or
    an open file), then fails (a full disk)."""

    def failing(*args, **kwargs):
        write(*args, **kwargs)
        target = args[where]
        if hasattr(target, "truncate"):  # an open file (numpy.savez)
            target.flush()
            target.truncate(target.tell() // 2)
        else:
            data = open(target, "rb").read()
            with open(target, "wb") as f:
                f.write(data[: len(data) // 2])
        raise DiskFull("no space left on device")

    return failing


def _fail_after(calls: int, function):
    """`function` that raises DiskFull from its `calls`-th call on: a writer stopping part-way."""
    count = [0]

    def failing(*args, **kwargs):
        count[0] += 1
        if count[0] >= calls:
            raise DiskFull("no space left on device")
        return function(*args, **kwargs)

    return failing


WRITERS = ["table-csv", "table-parquet", "gait", "scenario", "trajectory-csv", "trajectory-npz", "report-csv"]


def _writer(kind, tmp_path):
    """(path, write(n): a write of the package, break_it(monkeypatch): the same write failing half-way)."""
    import csv
    from pathlib import Path

    import pyarrow.parquet as pq

    from rabbit_drake import trajectory
    from rabbit_drake.gaits import load_gait
    from rabbit_drake.reproduce import write_csv
    from rabbit_drake.scenario import run_scenario

    def text_half_written(m):
        write = Path.write_text
        m.setattr(Path, "write_text", lambda self, text, *a, **k: _truncating(write)(self, text, *a, **k))

    if kind.startswith("table"):
        path = tmp_path / f"runs.{kind.split('-')[1]}"
        rows = [{"run_id": f"{i:016x}", "status": "walking", "peak_torque": 10.0 + i} for i in range(4)]

        def write(n):
            write_table(path, rows[:n], ["run_id", "status", "peak_torque"])

        if kind == "table-csv":
            return (
                path,
                write,
                lambda m: m.setattr(csv.DictWriter, "writerow", _fail_after(2, csv.DictWriter.writerow)),
            )
        return path, write, lambda m: m.setattr(pq, "write_table", _truncating(pq.write_table, 1))
    if kind == "gait":
        path, gait = tmp_path / "g.json", load_gait("wgk2003-0.50")
        return path, lambda n: gait.with_report({"n": n}).save(path), text_half_written
    if kind == "scenario":
        path = tmp_path / "s.json"
        return path, lambda n: Scenario(steps=n).save(path), text_half_written
    walks = {n: run_scenario(Scenario(steps=n), trajectory=True).walk for n in (1, 2)}
    if kind == "report-csv":
        path = tmp_path / "steps-A-with_pi.csv"
        return (
            path,
            lambda n: write_csv(path, walks[n]),
            lambda m: m.setattr(csv.DictWriter, "writerow", _fail_after(2, csv.DictWriter.writerow)),
        )
    path = tmp_path / f"walk.{kind.split('-')[1]}"
    series = {n: trajectory.trajectory(walk) for n, walk in walks.items()}

    def write(n):
        trajectory.write_trajectory(path, series[n], {"n": n})

    if kind == "trajectory-npz":
        return path, write, lambda m: m.setattr(np, "savez", _truncating(np.savez))
    # The CSV writer formats each row's step with int(): fail at the 50th row.
    return path, write, lambda m: m.setattr(trajectory, "int", _fail_after(50, int), raising=False)


@pytest.mark.parametrize("kind", WRITERS)
def test_a_write_failing_half_way_leaves_the_previous_file_intact(tmp_path, monkeypatch, kind):
    path, write, break_it = _writer(kind, tmp_path)
    write(1)
    before = path.read_bytes()
    with monkeypatch.context() as m:
        break_it(m)
        with pytest.raises(DiskFull):
            write(2)
    assert path.read_bytes() == before, "the previous file changed"
    assert _left_behind(tmp_path) == []
    write(2)  # and it does write when nothing fails
    assert path.read_bytes() != before and _left_behind(tmp_path) == []


def _counting(monkeypatch):
    """The runs `sweep.run_one` does from now on (scenario dicts), in a list."""
    import rabbit_drake.sweep as sweep

    calls = []

    def counted(data):
        calls.append(data)
        return run_one(data)

    monkeypatch.setattr(sweep, "run_one", counted)
    return calls


def test_a_sweep_refuses_another_sweeps_file_and_leaves_it_unchanged(tmp_path, monkeypatch, capsys):
    a = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0, -1.0]})
    # Another sweep, though every run of `a` is one of its runs.
    b = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0, -1.0, -2.0]})
    for name in ("runs.csv", "runs.parquet"):
        out = tmp_path / name
        sweep_to_file(a, out, scheduler="serial", progress=False)
        assert [r["sweep_hash"] for r in read_table(out)] == [sweep_hash(a)] * 2
        before = out.read_bytes(), steps_path(out).read_bytes()
        calls = _counting(monkeypatch)
        with pytest.raises(ValueError) as refused:
            sweep_to_file(b, out, scheduler="serial", progress=False)
        monkeypatch.undo()
        message = str(refused.value)
        assert sweep_hash(a) in message and sweep_hash(b) in message and "another --out" in message
        assert "\n" not in message and calls == []
        assert (out.read_bytes(), steps_path(out).read_bytes()) == before
        # The same sweep again runs nothing and keeps its rows.
        calls = _counting(monkeypatch)
        assert sweep_to_file(a, out, scheduler="serial", progress=False).rows == read_table(out)
        monkeypatch.undo()
        assert calls == []
    spec = tmp_path / "b.json"
    spec.write_text(json.dumps(b.to_json()))
    before = out.read_bytes()
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", "serial", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rabbit-drake sweep: error: ") and err.count("\n") == 1
    assert sweep_hash(a) in err and sweep_hash(b) in err and out.read_bytes() == before


def test_rows_without_a_sweep_hash_resume_when_their_runs_are_the_sweeps(tmp_path, monkeypatch):
    """Rows an earlier version wrote (no sweep_hash column) are the sweep's if their run ids are."""
    from rabbit_drake.sweep import STEP_TABLE_COLUMNS

    spec = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0, -1.0]})
    legacy = [c for c in ROW_COLUMNS if c != "sweep_hash"]
    out = tmp_path / "runs.csv"
    row, steps = run_one(spec.scenarios()[0].to_dict())
    write_table(out, [row], legacy)
    write_table(steps_path(out), steps, STEP_TABLE_COLUMNS)
    calls = _counting(monkeypatch)
    result = sweep_to_file(spec, out, scheduler="serial", progress=False)
    monkeypatch.undo()
    assert [c["force_x"] for c in calls] == [-1.0]  # the run already there is kept, not run again
    assert [r["run_id"] for r in read_table(out)] == [s.key() for s in spec.scenarios()]
    assert [r["sweep_hash"] for r in result.rows] == [sweep_hash(spec)] * 2
    # Rows of an earlier version that are not this sweep's runs: refused, and the file unchanged.
    stranger, _ = run_one(Scenario(steps=1, force_x=-3.0).to_dict())
    write_table(out, [row, stranger], legacy)
    before = out.read_bytes()
    with pytest.raises(ValueError, match="without a sweep_hash; 1 of its 2 runs are not runs of this sweep"):
        sweep_to_file(spec, out, scheduler="serial", progress=False)
    assert out.read_bytes() == before


def test_a_killed_sweeps_journal_is_merged_by_the_rerun(tmp_path, monkeypatch):
    spec = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0, -1.0, -2.0]})
    out = tmp_path / "runs.parquet"
    journal = journal_path(out)
    assert journal.name == "runs.parquet.journal.jsonl"
    lines = [
        json.dumps({"sweep_hash": sweep_hash(spec), "row": row, "steps": steps})
        for row, steps in (run_one(s.to_dict()) for s in spec.scenarios()[:2])
    ]
    # Killed while appending its second run: the first line whole, the second cut short; no table yet.
    journal.write_text(lines[0] + "\n" + lines[1][:50])
    calls = _counting(monkeypatch)
    result = sweep_to_file(spec, out, scheduler="serial", progress=False)
    monkeypatch.undo()
    assert [c["force_x"] for c in calls] == [-1.0, -2.0]
    assert not journal.exists()
    rows = read_table(out)
    assert [r["run_id"] for r in rows] == [s.key() for s in spec.scenarios()] and rows == result.rows
    assert {k: v for k, v in rows[0].items() if k != "sweep_hash"} == json.loads(lines[0])["row"]
    assert len(read_table(steps_path(out))) == 3
    # A journal of another sweep beside the table: refused, and nothing changed.
    other = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0]})
    journal.write_text(lines[0].replace(sweep_hash(spec), sweep_hash(other)) + "\n")
    before = out.read_bytes(), journal.read_bytes()
    with pytest.raises(ValueError, match=f"journal.jsonl holds runs of another sweep .*{sweep_hash(other)}"):
        sweep_to_file(spec, out, scheduler="serial", progress=False)
    assert (out.read_bytes(), journal.read_bytes()) == before
