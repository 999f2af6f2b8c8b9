"""No data lost: a write that stops half-way leaves the old file whole."""

import numpy as np
import pytest

from rabbit_drake.files import replacing, write_text
from rabbit_drake.scenario import Scenario
from rabbit_drake.sweep import write_table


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
