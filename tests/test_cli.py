"""The command-line tool as a user meets it."""

import json

import pytest

from rabbit_drake.cli import main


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


def test_simulate_table(capsys):
    code, out, _ = run(capsys, "simulate", "--gait", "as_built-0.50", "--steps", "1")
    assert code == 0 and "rate m/s" in out and "status: walking" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--gait", "nope", "--steps", "1"], "unknown gait 'nope'"),
        (["simulate", "--gait", "wgk2003-0.50", "--steps", "0"], "--steps must be >= 1"),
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


def test_animate_and_diagram_commands(capsys, tmp_path):
    gif, html = tmp_path / "w.gif", tmp_path / "w.html"
    code, out, _ = run(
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
    assert 0.28 < data["steps"][1]["rate"] < 0.40
    with pytest.raises(SystemExit) as exit_info:  # argparse: "invalid choice: 'ice'"
        main(["simulate", "--gait", "wgk2003-0.30", "--ground", "ice"])
    assert exit_info.value.code == 2 and "invalid choice" in capsys.readouterr().err
