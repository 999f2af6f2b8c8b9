"""What the CLI prints comes from the API in one call, and each input is checked once, by the library."""

import json

import pytest

from rabbit_drake.cli import main
from rabbit_drake.envelopes import envelope
from rabbit_drake.errors import ArgumentError
from rabbit_drake.gait_figures import check_options
from rabbit_drake.gaits import gait_table, load_gait
from rabbit_drake.parallel import Workers, check_workers
from rabbit_drake.scenario import Scenario, run_warnings
from rabbit_drake.step_map import analyze
from rabbit_drake.supervisor import PiGains
from rabbit_drake.sweep import SECONDS_PER_STEP, SweepSpec


def test_the_gait_table_and_analyze_are_what_the_cli_prints(capsys):
    assert main(["gaits", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == gait_table()
    assert main(["analyze", "--gait", "wgk2003-0.50", "--no-full-order", "--gains", "-1,2", "--json"]) == 0
    out, err = capsys.readouterr()
    result = analyze(load_gait("wgk2003-0.50"), PiGains(-1.0, 2.0), full_order=False)
    assert json.loads(out) == json.loads(json.dumps(result.to_json()))
    assert result.spectral_radius >= 1 and f"(spectral radius {result.spectral_radius:.3f})" in err


def test_run_warnings_say_what_the_cli_warns_about():
    assert run_warnings(Scenario(steps=1)) == []
    assert run_warnings(Scenario(steps=1, kp=5.0, ki=2.0)) == []
    (far,) = run_warnings(Scenario(steps=1, kp=5.0, ki=2.0, setpoint="1:0.5,3:2.5"))
    assert far.startswith("set-point 2.5 m/s (from step 3) is out of reach") and "0.120 to 0.791 m/s" in far
    (gains,) = run_warnings(Scenario(steps=1, kp=5.0, ki=2.0, k3=1.0))
    assert "Kp = 5, KI = 2, K3 = 1 do not stabilise" in gains


def test_the_sweep_estimate_is_the_one_the_cli_refuses_with():
    spec = SweepSpec(Scenario(steps=4), grid={"seed": list(range(1001))})
    estimate = spec.estimate("processes", 2)
    assert (estimate.runs, estimate.shape, estimate.workers) == (1001, "1001 seed", 2)
    assert estimate.cpu_seconds == pytest.approx(1001 * 4 * SECONDS_PER_STEP["rigid pd"])
    assert estimate.seconds == estimate.cpu_seconds / 2 and estimate.needs_confirmation
    assert not estimate.too_large and estimate.where == "on 2 worker processes"
    assert spec.estimate("serial").where == "in one process"
    assert SweepSpec(Scenario(steps=1), grid={"seed": [0, 1]}).estimate("processes", 8).workers == 2
    with pytest.raises(ArgumentError, match="scheduler must be one of"):
        spec.estimate("moon")


def test_each_input_is_checked_by_the_library_and_named_by_the_cli(capsys):
    for call, argument, why in (
        (lambda: envelope("push", samples=3), "samples", "is for the mismatch envelope"),
        (lambda: envelope("mismatch", samples=0), "samples", "must be an integer >= 1, got 0"),
        (
            lambda: envelope("hip-force", gains=PiGains(5.0, 2.0, 1.0)),
            "gains",
            "takes KP,KI for the envelopes",
        ),
        (lambda: check_options(5, 150.0, 0.6), "nodes", "must be an integer in [16, 512], got 5"),
        (
            lambda: check_options(96, 150.0, -1.0),
            "friction_coefficient",
            "must be a positive number, got -1.0",
        ),
        (lambda: check_workers(0), "workers", "must be an integer >= 1, got 0"),
        (lambda: Workers("moon"), "scheduler", "must be one of serial, processes, dask-local or tcp://"),
    ):
        with pytest.raises(ArgumentError) as caught:
            call()
        assert caught.value.argument == argument and caught.value.why.startswith(why)
        assert str(caught.value) == f"{argument} {caught.value.why}"
    for argv, line in (
        (["envelope", "push", "--samples", "3"], "--samples is for the mismatch envelope"),
        (["plot", "wgk2003-0.50", "--out", "x", "--mu", "-1"], "--mu must be a positive number, got -1.0"),
        (["reproduce", "--scheduler", "moon"], "--scheduler must be one of serial, processes"),
        (
            ["design", "--speed", "0.5", "--out", "x.json", "--workers", "0"],
            "--workers must be an integer >= 1",
        ),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"rabbit-drake {argv[0]}: error: {line}") and len(err.splitlines()) == 1
