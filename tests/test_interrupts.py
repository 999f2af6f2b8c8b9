"""Ctrl-C: the real command line in a subprocess, SIGINT sent to its process group as a terminal does
(the pool's workers get it too), once it has started work. It ends within 2 s (a bound, not a
benchmark) in one line on stderr, status 130, keeping what it says it kept."""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from rabbit_drake.scenario import Scenario
from rabbit_drake.sweep import SweepSpec, journal_path, read_table, steps_path, sweep_to_file

BOUND = 2.0  # s from SIGINT to exit


class Command:
    """`python -m rabbit_drake ARGS` in a session of its own, its stderr read as it comes (`err`)."""

    def __init__(self, *args, cwd):
        self.process = subprocess.Popen(
            [sys.executable, "-m", "rabbit_drake", *map(str, args)],
            cwd=cwd,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        self.chunks = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        while chunk := os.read(self.process.stderr.fileno(), 65536):
            self.chunks.append(chunk)

    @property
    def err(self) -> str:
        return b"".join(self.chunks).decode()

    def wait_for(self, ready, timeout=60.0):
        deadline = time.monotonic() + timeout
        while not ready():
            assert self.process.poll() is None, f"ended before the signal: {self.err}"
            assert time.monotonic() < deadline, "never started work"
            time.sleep(0.02)

    def interrupt(self) -> tuple[int, float]:
        """SIGINT to the whole group as a terminal's Ctrl-C: (exit status, seconds to exit)."""
        sent = time.monotonic()
        os.killpg(self.process.pid, signal.SIGINT)
        try:
            code = self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            raise
        elapsed = time.monotonic() - sent
        self._reader.join(5)
        self.process.stderr.close()
        return code, elapsed


def _same(a: list[dict], b: list[dict]) -> bool:
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))

    return len(a) == len(b) and all(
        r.keys() == s.keys() and all(same(r[k], s[k]) for k in r) for r, s in zip(a, b)
    )


def test_an_interrupted_pool_sweep_keeps_its_runs_and_the_rerun_completes_it(tmp_path):
    # 8 runs of 5 finite-time steps (about 0.3 s each) on 2 workers: the first run is in the journal
    # about a second before the last would be.
    spec = SweepSpec(
        Scenario(steps=5, kp=5.0, ki=2.0, stabiliser="finite-time"),
        grid={"setpoint": [f"{v:.2f}" for v in (0.46, 0.48, 0.50, 0.52, 0.54, 0.56, 0.58, 0.60)]},
    )
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(spec.to_json()))
    out = tmp_path / "runs.parquet"
    journal = journal_path(out)
    sweep = Command("sweep", path, "--out", out, "--workers", 2, "--quiet", cwd=tmp_path)
    sweep.wait_for(lambda: journal.exists() and journal.read_text().count("\n") >= 1)
    code, elapsed = sweep.interrupt()
    assert code == 130, sweep.err
    assert elapsed < BOUND
    kept = read_table(out)  # the journal, merged into the table and removed
    assert not journal.exists()
    assert sweep.err == (  # all of stderr (--quiet): no worker said anything
        f"rabbit-drake sweep: interrupted: {len(kept)} of 8 runs kept in {out}; "
        "run the same command again to resume\n"
    )
    assert 1 <= len(kept) < 8 and len({r["run_id"] for r in kept}) == len(kept)

    reference = tmp_path / "reference.parquet"
    sweep_to_file(spec, reference, scheduler="serial", progress=False)
    expected = read_table(reference)
    by_id = {r["run_id"]: r for r in expected}
    assert _same(kept, [by_id[r["run_id"]] for r in kept])  # the rows kept are the runs' rows

    again = subprocess.run(
        [
            sys.executable,
            "-m",
            "rabbit_drake",
            "sweep",
            path,
            "--out",
            out,
            "--workers",
            "2",
            "--quiet",
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["runs"] == 8 and not journal.exists()
    rows = read_table(out)
    assert [r["run_id"] for r in rows] == [s.key() for s in spec.scenarios()]  # every run exactly once
    assert _same(rows, expected)
    assert _same(read_table(steps_path(out)), read_table(steps_path(reference)))


def test_an_interrupted_design_stops_snopt_and_writes_no_gait(tmp_path):
    out = tmp_path / "g.json"
    design = Command("design", "--speed", 0.45, "--params", "as_built", "--cold", "--out", out, cwd=tmp_path)
    design.wait_for(lambda: "evaluation" in design.err)
    code, elapsed = design.interrupt()
    assert code == 130, design.err
    *progress, last, end = design.err.split("\n")
    assert all(line.startswith(("designing a gait", "  evaluation")) for line in progress), design.err
    assert last == f"rabbit-drake design: interrupted: the SNOPT solve was stopped; {out} not written"
    assert end == ""
    assert elapsed < BOUND
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command",
    [
        ["simulate", "--gait", "wgk2003-0.50", "--steps", "100000", "--progress"],
        ["envelope", "hip-force", "--workers", "2"],
    ],
    ids=["simulate", "envelope"],
)
def test_other_commands_end_in_one_line_and_status_130(tmp_path, command):
    run = Command(*command, cwd=tmp_path)
    run.wait_for(lambda: run.err)  # the progress bar has started
    code, elapsed = run.interrupt()
    text = run.err
    assert code == 130 and "Traceback" not in text, text
    # The progress bar's lines end in carriage returns; then the one line.
    lines = [line for line in text.replace("\r", "\n").split("\n") if line.strip()]
    assert (
        lines[-1].startswith(f"rabbit-drake {command[0]}: interrupted: ") and text.count("interrupted") == 1
    )
    assert text.endswith("\n") and elapsed < BOUND


@pytest.mark.parametrize("after", [0.1, 0.25])
def test_a_ctrl_c_while_the_package_loads_is_one_line_too(tmp_path, after):
    """Sent while pydrake's extensions initialise (pybind11 would turn it into an ImportError)."""
    run = Command("simulate", "--gait", "wgk2003-0.50", "--steps", "100000", cwd=tmp_path)
    time.sleep(after)
    code, elapsed = run.interrupt()
    text = run.err
    assert code == 130 and "Traceback" not in text and "Error" not in text, text
    assert len(text.strip().splitlines()) == 1 and "interrupted" in text and elapsed < BOUND


def test_an_interrupted_sweep_says_what_it_kept(tmp_path, monkeypatch):
    """In this process: a Ctrl-C during the third run merges the journal's two runs into the table."""
    import rabbit_drake.sweep as sweep
    from rabbit_drake.files import Interrupted

    spec = SweepSpec(Scenario(steps=1), grid={"force_x": [0.0, -1.0, -2.0]})
    out = tmp_path / "runs.csv"
    run_one = sweep.run_one

    def interrupted_at_the_third(data):
        if data["force_x"] == -2.0:
            raise KeyboardInterrupt
        return run_one(data)

    monkeypatch.setattr(sweep, "run_one", interrupted_at_the_third)
    with pytest.raises(Interrupted) as stopped:
        sweep_to_file(spec, out, scheduler="serial", progress=False)
    assert stopped.value.kept == f"2 of 3 runs kept in {out}; run the same command again to resume"
    assert [r["force_x"] for r in read_table(out)] == [0.0, -1.0] and not journal_path(out).exists()
    monkeypatch.undo()
    calls = []
    monkeypatch.setattr(sweep, "run_one", lambda data: calls.append(data) or run_one(data))
    assert len(sweep_to_file(spec, out, scheduler="serial", progress=False).rows) == 3
    assert [c["force_x"] for c in calls] == [-2.0]
