"""The command-line tool as a user meets it."""

import argparse
import json
import logging
import subprocess
import sys

import numpy as np
import pytest

from rabbit_drake.cli import SIGPIPE_EXIT, join_negative_values, main, make_parser
from rabbit_drake.gaits import load_gait
from rabbit_drake.plant import RabbitPlant
from rabbit_drake.step_map import linearise, reachable_rates, spectral_radius
from rabbit_drake.virtual_constraints import default_delta_alpha
from rabbit_drake.zero_dynamics import ZeroDynamics


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_gaits_lists_shipped(capsys):
    code, out, _ = run(capsys, "gaits", "--json")
    assert code == 0
    names = [g["name"] for g in json.loads(out)]
    assert names == [
        "wgk2003-0.50",
        "wgk2003-0.30",
        "as_built-0.50",
        "wgk2003-0.50-unstable",
        "wgk2003-0.20",
        "wgk2003-0.10",
        "wgk2003-0.80",
        "as_built-0.20",
        "as_built-0.10",
        "as_built-0.80",
    ]


def test_simulate_json(capsys):
    code, out, _ = run(capsys, "simulate", "--gait", "wgk2003-0.50", "--steps", "2", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["status"] == "walking" and len(data["steps"]) == 2
    for key in (
        "step",
        "t_impact",
        "step_length",
        "step_time",
        "rate",
        "peak_torque",
        "min_normal_force",
        "max_friction_ratio",
    ):
        assert key in data["steps"][0]
    assert abs(data["steps"][1]["rate"] - 0.5) < 1e-4
    # What integrated it: the plant's defaults (PD), and the work they took.
    integration = data["integration"]
    assert (integration["integrator"], integration["accuracy"]) == ("rk5", RabbitPlant.default_accuracy)
    assert integration["derivative_evaluations"] > integration["steps_taken"] > 0


def test_simulate_table(capsys):
    code, out, _ = run(capsys, "simulate", "--gait", "as_built-0.50", "--steps", "1")
    assert code == 0 and "rate m/s" in out and "status: walking" in out
    assert "integrated with rk5 at accuracy 1e-05, " in out


def test_simulate_reports_the_finite_time_stabilisers_own_accuracy(capsys):
    args = ("simulate", "--gait", "wgk2003-0.50", "--steps", "1", "--stabiliser", "finite-time", "--json")
    code, out, _ = run(capsys, *args)
    assert code == 0
    assert json.loads(out)["integration"]["accuracy"] == RabbitPlant.finite_time_accuracy
    code, out, _ = run(capsys, *args, "--accuracy", "1e-5")
    assert code == 0 and json.loads(out)["integration"]["accuracy"] == 1e-5


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--gait", "nope", "--steps", "1"], "unknown gait 'nope'"),
        (["simulate", "--gait", "wgk2003-0.50", "--steps", "0"], "--steps must be in [1, 100000], got 0"),
        (
            ["simulate", "--gait", "wgk2003-0.50", "--push", "3", "--push-phase", "1.5"],
            "--push-phase must be",
        ),
        (
            ["simulate", "--gait", "wgk2003-0.50", "--control-delay", "2"],
            "--control-delay/--encoder-resolution/--sensor-noise need a control_period",
        ),
        (["simulate", "--gait", "wgk2003-0.50", "--start-zeta", "0.1"], "domain of attraction"),
        (["simulate", "--gait", "wgk2003-0.50", "--setpoint", "0.4"], "--setpoint needs --pi"),
        (["design", "--speed", "-1", "--out", "x.json"], "speed must be a positive number"),
    ],
)
def test_bad_input_is_one_clear_line(capsys, argv, message):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert message in err and "Traceback" not in err


def test_corrupt_gait_file(capsys, tmp_path):
    path = tmp_path / "g.json"
    path.write_text('{"format": "rabbit-drake-gait", "version": 1}')
    code, _, err = run(capsys, "simulate", "--gait", str(path))
    assert code == 2 and "missing field" in err


def test_design_writes_no_file_when_it_fails(capsys, tmp_path):
    out = tmp_path / "fast.json"
    code, _, err = run(capsys, "design", "--speed", "5", "--out", str(out))
    assert code == 2 and not out.exists()
    assert "speed" in err


def test_animate_and_diagram_commands(capfd, caplog, tmp_path):
    """capfd: Drake's C++ log can reach file descriptor 2; caplog: pydrake sends it to logging."""
    capsys = capfd
    caplog.set_level(logging.INFO, logger="drake")
    gif, html = tmp_path / "w.gif", tmp_path / "w.html"
    code, out, err = run(
        capsys,
        "animate",
        "--gait",
        "wgk2003-0.50",
        "--steps",
        "1",
        "--gif",
        str(gif),
        "--html",
        str(html),
        "--fps",
        "10",
    )
    assert code == 0 and gif.stat().st_size > 1000 and html.stat().st_size > 1000
    assert "Meshcat listening" not in err and err == ""
    assert not [r for r in caplog.records if "Meshcat listening" in r.getMessage()]
    code, out, _ = run(capsys, "diagram", "--out", str(tmp_path / "d"))
    assert code == 0 and (tmp_path / "d" / "closed_loop.dot").exists()
    code, _, err = run(capsys, "animate", "--gait", "wgk2003-0.50", "--fps", "0")
    assert code == 2 and "--fps" in err


def test_simulate_on_compliant_ground(capsys):
    code, out, _ = run(
        capsys,
        "simulate",
        "--gait",
        "wgk2003-0.30",
        "--steps",
        "2",
        "--ground",
        "compliant",
        "--stabiliser",
        "finite-time",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["status"] == "walking" and len(data["steps"]) == 2
    # Compliant ground has no impulses; the rate is that of the step record, as on rigid ground.
    assert data["steps"][1]["impulse_normal"] == 0.0
    # From the rigid orbit (0.30 m/s) the compliant ground speeds the robot up towards its 0.35 m/s
    # (paper; 0.3465 here): 0.3076 in step 2, the same to 1e-5 at accuracy 1e-6.
    assert 0.30 < data["steps"][1]["rate"] < 0.33
    with pytest.raises(SystemExit) as exit_info:  # argparse: "invalid choice: 'ice'"
        main(["simulate", "--gait", "wgk2003-0.30", "--ground", "ice"])
    assert exit_info.value.code == 2 and "invalid choice" in capsys.readouterr().err


# ------------------------------------------------------------------ issue 12: the command line
@pytest.mark.parametrize(
    "argv, option, value",
    [
        (["--force", "-3,0"], "force", "-3,0"),
        (["--force=-3,0"], "force", "-3,0"),
        (["--force", "-3"], "force", "-3"),
        (["--pi", "-5,2"], "pi", "-5,2"),
        (["--pi=-5,2"], "pi", "-5,2"),
        (["--pi", "-.5,-2,1e-3"], "pi", "-.5,-2,1e-3"),
    ],
)
def test_negative_values_parse_as_the_help_shows(argv, option, value):
    args = make_parser().parse_args(join_negative_values(["simulate", "--gait", "g", *argv, "--steps", "2"]))
    assert getattr(args, option) == value and args.steps == 2 and args.gait == "g"


def test_negative_analyze_gains_and_words_after_double_dash():
    assert make_parser().parse_args(
        join_negative_values(["analyze", "--gait", "g", "--gains", "-1,2"])
    ).gains == ("-1,2")
    assert join_negative_values(["--", "--pi", "-5,2"]) == ["--", "--pi", "-5,2"]
    assert join_negative_values(["--pi", "5,2", "--json"]) == ["--pi", "5,2", "--json"]


def test_negative_force_acts_from_its_step(capsys):
    code, out, _ = run(
        capsys,
        "simulate",
        "--gait",
        "wgk2003-0.50",
        "--steps",
        "2",
        "--force",
        "-3,0",
        "--force-from-step",
        "2",
        "--json",
    )
    rates = [s["rate"] for s in json.loads(out)["steps"]]
    assert code == 0
    assert rates[0] == pytest.approx(0.5, abs=1e-5)  # no force in step 1
    assert rates[1] < 0.5 - 0.01  # a backward push slows step 2


def test_k3_is_named_and_counted_in_the_warning(capsys):
    lin = linearise(load_gait("wgk2003-0.50"))
    code, _, err = run(capsys, "simulate", "--gait", "wgk2003-0.50", "--steps", "1", "--pi", "5,2,1")
    assert code == 0
    radius = spectral_radius(lin, 5.0, 2.0, 1.0)
    assert radius > 1 > spectral_radius(lin, 5.0, 2.0)
    assert "Kp = 5, KI = 2, K3 = 1 do not stabilise" in err and f"{radius:.3f}" in err
    code, _, err = run(capsys, "simulate", "--gait", "wgk2003-0.50", "--steps", "1", "--pi", "5,2")
    assert code == 0 and "warning" not in err
    subcommands = next(a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert "KP,KI[,K3]" in subcommands["simulate"].format_help()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--pi", "5,2", "--pi-from-step", "0"], "--pi-from-step must be >= 1"),
        (["--force", "-3", "--force-from-step", "-2"], "--force-from-step must be >= 1"),
        (["--pi-from-step", "5"], "--pi-from-step needs --pi"),
        (["--force-from-step", "2"], "--force-from-step needs --force"),
        (["--mismatch", "torso=-1"], "--mismatch torso=-1: the factor must be a positive finite number"),
        (["--mismatch", "torso=1.1,torso=1.2"], "--mismatch: torso given twice"),
        (["--pi", "5;2"], "--pi: malformed gains"),
        (["--pi", "5,2", "--setpoint", "6-0.4"], "--setpoint: malformed set-point"),
        (["--force", "-3,x"], "malformed --force '-3,x'"),
    ],
)
def test_bad_run_options_are_one_clear_line(capsys, argv, message):
    code, _, err = run(capsys, "simulate", "--gait", "wgk2003-0.50", *argv)
    assert code == 2 and message in err, err
    assert "Traceback" not in err and "scaled(" not in err and len(err.strip().splitlines()) == 1


def test_reachable_rates_come_from_the_zero_dynamics():
    gait = load_gait("wgk2003-0.50")
    reach = reachable_rates(gait)
    assert reach.low < 0.4 and 0.6 < reach.high < 0.9  # the designed 0.5 m/s well inside
    da = default_delta_alpha(gait.order)
    for w, rate in ((reach.w_low, reach.low), (reach.w_high, reach.high)):
        zd = ZeroDynamics.of(gait, w=w, delta_alpha=da, nodes=64)
        assert zd.has_fixed_point and zd.converged_rate(float(zd.zeta_star)) == pytest.approx(rate, rel=1e-9)
    # Just beyond the fastest orbit kept, the stance foot needs friction above 0.6 (dense sampling).
    for w, beyond in ((reach.w_high, False), (reach.w_high + 1e-6, True)):
        zd = ZeroDynamics.of(gait, w=w, delta_alpha=da, nodes=64)
        F_T, F_N = zd.motion(np.linspace(0, 1, 4001), float(zd.delta_zero_sq * zd.zeta_star)).stance_force
        assert (np.max(np.abs(F_T) / F_N) > 0.6) == beyond


def test_unreachable_setpoint_warns_and_a_failed_integration_says_so(capsys):
    code, _, err = run(
        capsys, "simulate", "--gait", "wgk2003-0.50", "--steps", "1", "--pi", "5,2", "--setpoint", "0.55"
    )
    assert code == 0 and "warning" not in err
    code, out, err = run(
        capsys,
        "simulate",
        "--gait",
        "wgk2003-0.50",
        "--steps",
        "3",
        "--pi",
        "5,2",
        "--setpoint",
        "2.5",
        "--json",
    )
    assert code == 0
    assert "set-point 2.5 m/s (from step 1) is out of reach" in err
    data = json.loads(out)
    if "could not continue" in data["reason"]:
        assert f"the simulation failed in step {len(data['steps']) + 1}" in err


def test_output_paths_are_checked_before_the_work(capsys, tmp_path, monkeypatch):
    import rabbit_drake.gait_design as gait_design
    import rabbit_drake.reproduce as reproduce
    import rabbit_drake.step_map as step_map

    def never(*args, **kwargs):
        raise AssertionError("the work started before the output path was checked")

    for module, name in ((step_map, "analyze"), (gait_design, "design_gait"), (reproduce, "reproduce")):
        monkeypatch.setattr(module, name, never)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    cases = [
        (["analyze", "--gait", "wgk2003-0.50", "--figure", str(tmp_path / "missing" / "g.png")], "--figure"),
        (["analyze", "--gait", "wgk2003-0.50", "--figure", str(tmp_path / "g.xyz")], "--figure"),
        (["analyze", "--gait", "wgk2003-0.50", "--workers", "0"], "--workers"),
        (["design", "--speed", "0.4", "--out", str(a_file / "g.json")], "--out"),
        (["design", "--speed", "0.4", "--out", str(tmp_path)], "--out"),
        (["reproduce", "--out", str(a_file)], "--out"),
        (["reproduce", "--out", str(a_file / "sub")], "--out"),
        (["diagram", "--out", str(a_file / "sub")], "--out"),
        (["animate", "--gait", "wgk2003-0.50", "--gif", str(tmp_path / "no" / "w.gif")], "--gif"),
        (["animate", "--gait", "wgk2003-0.50", "--gif", str(tmp_path / "w.png")], "--gif"),
        (["animate", "--gait", "wgk2003-0.50", "--html", str(a_file / "w.html")], "--html"),
    ]
    for argv, option in cases:
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.startswith(f"rabbit-drake {argv[0]}: error: {option} "), err
        assert "Errno" not in err and "Traceback" not in err


@pytest.mark.parametrize("extra", [["--json"], []])
def test_closed_pipe_exits_quietly(extra):
    """`rabbit-drake simulate ... | head`: the reader has gone before the first line is written."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "rabbit_drake", "simulate", "--gait", "wgk2003-0.50", "--steps", "1", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == SIGPIPE_EXIT
    assert err == ""


def test_every_option_has_help():
    parser = make_parser()
    subcommands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name, sub in subcommands.items():
        for action in sub._actions:
            if not isinstance(action, argparse._HelpAction):
                assert action.help, f"{name} {action.option_strings} has no help text"


def test_gaits_table_has_the_stability_of_each_orbit(capsys):
    code, out, _ = run(capsys, "gaits")
    assert code == 0
    header, *rows = out.strip().splitlines()
    assert header.split()[:3] == ["name", "params", "stable"]
    for row in rows:
        name, _, stable = row.split()[:3]
        # Recomputed from the zero dynamics, not read back from the gait file.
        expected = ZeroDynamics.of(load_gait(name)).has_stable_orbit
        assert stable == ("yes" if expected else "no"), name


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--out", "unused", "--workers", "0"],
        ["analyze", "--gait", "wgk2003-0.50", "--workers", "-1"],
        ["envelope", "speed-range", "--gait", "wgk2003-0.50", "--workers", "0"],
        ["design", "--speeds", "0.2:0.3:0.1", "--out-dir", "unused", "--workers", "0"],
    ],
)
def test_workers_below_one_is_an_error_naming_the_option(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.startswith(f"rabbit-drake {argv[0]}: error: --workers must be an integer >= 1")


def test_the_cli_is_a_package_of_commands_that_loads_no_pydrake():
    """`import rabbit_drake.cli` loads the standard library and light modules only (a Ctrl-C while
    pydrake initialises would be an ImportError otherwise); each command has its module."""
    code = (
        "import sys, rabbit_drake.cli as cli;"
        "big = ('numpy', 'pydrake', 'scipy', 'matplotlib');"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in big);"
        "assert not heavy, heavy;"
        "print(' '.join(c.__name__.rsplit('.', 1)[1] for c in cli.COMMANDS))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    names = "gaits design urdf plot simulate animate sweep envelope diagram reproduce analyze".split()
    assert done.stdout.split() == names
    subcommands = next(a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert list(subcommands) == names
    for argv in (["-m", "rabbit_drake", "gaits", "--json"], ["-m", "rabbit_drake.cli", "gaits", "--json"]):
        ran = subprocess.run([sys.executable, *argv], capture_output=True, text=True)
        assert ran.returncode == 0 and json.loads(ran.stdout)[0]["name"] == "wgk2003-0.50", ran.stderr
