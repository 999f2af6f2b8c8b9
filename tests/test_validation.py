"""Validation up front: the mistakes a new user makes, each refused before any run in one line on
stderr (`rabbit-drake CMD: error: ...`, exit 2) that names the option or field, what is wrong and
what is valid."""

import json

import pytest

from rabbit_drake import scenario as scenario_module
from rabbit_drake import sweep as sweep_module
from rabbit_drake.cli import _duration, main, scenario_error_text
from rabbit_drake.gaits import SHIPPED
from rabbit_drake.scenario import Scenario, ScenarioError, field_bound
from rabbit_drake.sweep import MAX_RUNS, SECONDS_PER_STEP, SECONDS_PER_STEP_MEASURED, SweepResult, SweepSpec


@pytest.fixture
def no_runs(monkeypatch):
    """Fail the test if a run or a sweep starts."""

    def never(*args, **kwargs):
        raise AssertionError("a run started before the input was checked")

    monkeypatch.setattr(scenario_module, "run_scenario", never)
    monkeypatch.setattr(sweep_module.Workers, "run", never)
    monkeypatch.setattr(sweep_module, "sweep_to_file", never)


def refused(capsys, *argv):
    """The one line of error `main(argv)` wrote (exit status 2, nothing on stdout)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 2 and out == "", (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"rabbit-drake {argv[0]}: error: "), err
    return lines[0]


def sweep_file(tmp_path, **body):
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps({"format": "rabbit-drake-sweep", "version": 1, **body}))
    return str(path)


# ------------------------------------------------------------------ unknown gaits in a sweep
@pytest.mark.parametrize(
    "body, where",
    [
        ({"base": {"gait": "wgk2003-0.5"}}, "base: scenario gait: "),
        ({"base": {}, "grid": {"gait": ["wgk2003-0.50", "wgk2003-0.5"]}}, "grid gait[1]: "),
    ],
)
def test_an_unknown_gait_in_a_sweep_is_refused_with_the_shipped_gaits(capsys, tmp_path, no_runs, body, where):
    line = refused(capsys, "sweep", sweep_file(tmp_path, **body), "--out", str(tmp_path / "runs.csv"))
    assert where + "unknown gait 'wgk2003-0.5'" in line
    assert all(name in line for name in SHIPPED) and "path of a gait JSON file" in line
    assert not (tmp_path / "runs.csv").exists()


# ------------------------------------------------------------------ push options without a push
@pytest.mark.parametrize(
    "option, value", [("--push-phase", "0.3"), ("--push-step", "3"), ("--push-duration", "0.1")]
)
@pytest.mark.parametrize("command", ["simulate", "animate"])
def test_push_options_need_a_push(capsys, tmp_path, no_runs, command, option, value):
    extra = (
        ["--gif", str(tmp_path / "w.gif"), "--html", str(tmp_path / "w.html")] if command == "animate" else []
    )
    for push in ([], ["--push", "0"]):
        line = refused(capsys, command, "--gait", "wgk2003-0.50", *push, option, value, *extra)
        assert line.endswith(
            f"error: {option} needs --push P (a push of P != 0 N s): without one it has nothing to place"
        )


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"push_phase": 0.3}, "push_phase: does nothing without a push_impulse"),
        (
            {"push_step": 3, "push_duration": 0.1},
            "push_step/push_duration: do nothing without a push_impulse",
        ),
        ({"force_from_step": 2}, "force_from_step: does nothing without a hip force force_x or force_z"),
        ({"pi_from_step": 2}, "pi_from_step: does nothing without the PI gains kp and ki"),
    ],
)
def test_a_scenario_file_that_sets_what_does_nothing_is_refused(capsys, tmp_path, no_runs, fields, message):
    path = tmp_path / "run.json"
    path.write_text(json.dumps({"format": "rabbit-drake-scenario", "version": 1, "steps": 2, **fields}))
    line = refused(capsys, "simulate", "--scenario", str(path))
    assert f"{path}: scenario {message}" in line and "leave" in line
    # In a sweep's base, likewise, unless the grid gives what it needs.
    out = str(tmp_path / "runs.csv")
    line = refused(capsys, "sweep", sweep_file(tmp_path, base=fields), "--out", out)
    assert f"base {message.split(':')[0].replace('/', ', base ')}: " in line
    needed = {"push": "push_impulse", "forc": "force_x", "pi_f": "kp"}[next(iter(fields))[:4]]
    grid = {needed: [0.0, 1.0]} if needed != "kp" else {"kp": [5.0], "ki": [2.0]}
    assert SweepSpec.load(sweep_file(tmp_path, base=fields, grid=grid)).size() == len(grid[needed])


def test_scenario_files_the_cli_writes_load_again(capsys, tmp_path):
    path = tmp_path / "run.json"
    argv = ["simulate", "--gait", "wgk2003-0.50", "--steps", "1", "--push", "4", "--push-phase", "0.3"]
    assert (
        main(
            [
                *argv,
                "--pi",
                "5,2",
                "--pi-from-step",
                "2",
                "--force",
                "-3",
                "--force-from-step",
                "2",
                "--save-scenario",
                str(path),
            ]
        )
        == 0
    )
    capsys.readouterr()
    saved = Scenario.load(path)
    assert (saved.push_phase, saved.pi_from_step, saved.force_from_step) == (0.3, 2, 2)
    # A file without a push, saved with every default, loads too (the defaults do not count as set).
    Scenario(steps=3).save(path)
    assert Scenario.load(path) == Scenario(steps=3)


# ------------------------------------------------------------------ absurd numbers
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--pi", "1e308,2"], "--pi KP must be in [-1500, 1500] rad per m/s, got 1e+308"),
        (["--pi", "5,-1e308"], "--pi KI must be in [-1500, 1500] rad per m/s, got -1e+308"),
        (["--pi", "5,2,1e308"], "--pi K3 must be in [-1.18243, 1.18243] rad per (kg m^2/s)^2, got 1e+308"),
        (
            ["--force", "1e308"],
            "--force FX must be in [-392.4, 392.4] N, got 1e+308 (the weight m g = 392.4 N",
        ),
        (["--force", "0,-400"], "--force FZ must be in [-392.4, 392.4] N, got -400.0"),
        (["--push", "1e308"], "--push must be in [-112.057, 112.057] N s, got 1e+308 (m sqrt(g L)"),
        (["--torque-limit", "1e308"], "--torque-limit must be in (0, 313.92] N m, got 1e+308 (m g L"),
        (
            ["--pi", "5,2", "--setpoint", "1e308"],
            "--setpoint each value must be in [0, 2.80142] m/s, got 1e+308",
        ),
        (
            ["--pi", "5,2", "--setpoint", "6:0.4,10:3"],
            "--setpoint each value must be in [0, 2.80142] m/s, got 3.0 from step 10",
        ),
        (["--start-zeta", "1e308"], "--start-zeta must be in (0, 31.3919], got 1e+308"),
        (["--mismatch", "torso=1e308"], "--mismatch torso must be in [0.1, 10], got 1e+308"),
        (["--seed", str(2**64)], f"--seed must be in [0, {2**63 - 1}], got {2**64}"),
        (["--steps", "1000000"], "--steps must be in [1, 100000], got 1000000"),
        (["--pi", "5,2", "--pi-from-step", "1000000"], "--pi-from-step must be in [1, 100000], got 1000000"),
    ],
)
def test_absurd_numbers_name_the_option_and_the_valid_range(capsys, no_runs, argv, message):
    line = refused(capsys, "simulate", "--gait", "wgk2003-0.50", *argv)
    assert message in line, line


def test_the_physical_bounds_scale_with_the_robot(capsys, no_runs):
    # as_built weighs 32 kg against wgk2003's 40: its force and torque bounds are lower.
    line = refused(capsys, "simulate", "--gait", "as_built-0.50", "--force", "-350")
    assert "--force FX must be in [-313.92, 313.92] N, got -350.0" in line and "as_built-0.50" in line
    assert Scenario(gait="wgk2003-0.50", force_x=-350.0).force_x == -350.0
    line = refused(capsys, "simulate", "--gait", "as_built-0.50", "--torque-limit", "300")
    assert "--torque-limit must be in (0, 251.136] N m" in line
    assert field_bound("torque_limit", "wgk2003-0.50").high == pytest.approx(40 * 9.81 * 0.8)


def test_one_place_for_the_bounds_the_cli_and_the_sweeps_say_what_scenario_says(capsys, tmp_path, no_runs):
    with pytest.raises(ScenarioError) as caught:
        Scenario(kp=1e308, ki=2.0)
    assert caught.value.fields == ("kp",) and scenario_error_text(caught.value).startswith("--pi KP must be")
    why = caught.value.why
    assert refused(capsys, "simulate", "--gait", "wgk2003-0.50", "--pi", "1e308,2").endswith(f"--pi KP {why}")
    out = str(tmp_path / "runs.csv")
    line = refused(capsys, "sweep", sweep_file(tmp_path, base={"kp": 1e308, "ki": 2}), "--out", out)
    assert line.endswith(f"base: scenario kp: {why}")


@pytest.mark.parametrize(
    "body, where",
    [
        (
            {"base": {"kp": 5, "ki": 2}, "grid": {"ki": [1, 2, 1e9]}},
            "grid ki[2]: must be in [-1500, 1500] rad per m/s",
        ),
        (
            {"base": {"kp": 5, "ki": 2}, "random": {"kp": [0, 1e6]}, "samples": 3},
            "random kp high: must be in [-1500, 1500]",
        ),
        (
            {"base": {"kp": 5, "ki": 2}, "grid": {"k3": [0.5, 30]}},
            "grid k3[1]: must be in [-1.18243, 1.18243]",
        ),
        (
            {"base": {}, "grid": {"gait": ["wgk2003-0.50", "as_built-0.50"], "force_x": [-3, -350]}},
            "grid force_x[1]: must be in [-313.92, 313.92] N, got -350 (the weight m g = 313.9 N of the "
            "robot of as_built-0.50",
        ),
    ],
)
def test_gains_and_forces_in_a_sweep_are_refused_before_any_run(capsys, tmp_path, no_runs, body, where):
    line = refused(capsys, "sweep", sweep_file(tmp_path, **body), "--out", str(tmp_path / "runs.csv"))
    assert where in line, line


# ------------------------------------------------------------------ sweeps too large
def test_a_sweep_of_more_than_1000_runs_needs_yes(capsys, tmp_path, monkeypatch):
    path = sweep_file(tmp_path, base={"steps": 1}, grid={"seed": list(range(1001))})
    monkeypatch.setattr(sweep_module, "sweep_to_file", lambda *a, **k: pytest.fail("the sweep started"))
    line = refused(capsys, "sweep", path, "--out", str(tmp_path / "runs.csv"), "--workers", "2")
    assert (
        "1,001 runs (1001 seed), about 6 s on 2 worker processes (an estimate, from the CPU seconds" in line
    )
    assert SECONDS_PER_STEP_MEASURED in line and "load average" in line
    assert line.endswith("give --yes to run more than 1,000 runs or 10 min")
    ran = []
    monkeypatch.setattr(
        sweep_module, "sweep_to_file", lambda spec, *a, **k: ran.append(spec) or SweepResult([], [])
    )
    assert main(["sweep", path, "--out", str(tmp_path / "runs.csv"), "--yes", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 0 and ran[0].size() == 1001


def test_a_sweep_estimated_above_10_minutes_needs_yes(capsys, tmp_path, no_runs):
    path = sweep_file(tmp_path, base={"steps": 100000}, grid={"stabiliser": ["pd", "finite-time"]})
    line = refused(capsys, "sweep", path, "--out", str(tmp_path / "runs.csv"), "--scheduler", "serial")
    cpu = 100000 * (SECONDS_PER_STEP["rigid pd"] + SECONDS_PER_STEP["rigid finite-time"])
    assert f"2 runs (2 stabiliser), about {_duration(cpu)} in one process (an estimate" in line
    assert (
        _duration(cpu) == f"{cpu / 60:.0f} min" and _duration(3 * 3600) == "3 h" and _duration(40) == "40 s"
    )


def test_a_grid_of_a_billion_runs_is_refused_without_building_it(capsys, tmp_path, no_runs, monkeypatch):
    monkeypatch.setattr(SweepSpec, "scenarios", lambda self: pytest.fail("the runs were built"))
    grid = {field: list(range(1, 11)) for field in ("seed", "push_step", "steps")}
    grid.update(
        {f"mismatch_{link}": [1.0 + i / 100 for i in range(10)] for link in ("torso", "femur", "tibia")}
    )
    grid.update({"start_zeta": [1.0 + i / 100 for i in range(10)], "push_impulse": list(range(1, 11))})
    grid["push_phase"] = [0.1 * i for i in range(1, 10)] + [0.95]
    path = sweep_file(tmp_path, base={}, grid=grid)
    line = refused(capsys, "sweep", path, "--out", str(tmp_path / "runs.csv"), "--yes")
    assert "1,000,000,000 runs (10 seed x 10 push_step x 10 steps x" in line
    assert line.endswith(f"takes at most {MAX_RUNS:,}; split it into smaller sweeps")


def test_the_library_refuses_to_build_a_sweep_it_cannot_hold():
    spec = SweepSpec(Scenario(steps=1), {"seed": list(range(1000)), "steps": list(range(1, 1001))})
    assert spec.size() == 10**6
    with pytest.raises(ValueError, match=f"sweep of 1000000 runs: .* at most {MAX_RUNS}"):
        spec.scenarios()


def test_the_estimate_is_steps_times_the_seconds_per_step_of_each_kind():
    spec = SweepSpec(
        Scenario(steps=3),
        {
            "ground": ["rigid", "compliant"],
            "control_period": [None, 2e-3],
            "steps": [2, 4],
            "seed": [0, 1, 2],
        },
    )
    expected = 0.0
    for s in spec.scenarios():
        compliant = s.ground == "compliant"
        continuous = SECONDS_PER_STEP["compliant" if compliant else "rigid pd"]
        digital = SECONDS_PER_STEP["compliant digital 1 ms" if compliant else "rigid digital 1 ms"] / 2
        expected += s.steps * (continuous if s.control_period is None else max(continuous, digital))
    assert spec.estimated_cpu_seconds() == pytest.approx(expected, rel=1e-12)
