"""`rabbit-drake design` (one gait, a family) and `analyze --optimise-delta-alpha` as a user meets them."""

import csv
import json

import numpy as np
import pytest

import rabbit_drake.gait_design as gait_design
from rabbit_drake.cli import main
from rabbit_drake.gaits import load_gait
from rabbit_drake.provenance import provenance
from rabbit_drake.virtual_constraints import Gait


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_design_one_speed_starts_from_the_shipped_gaits(capsys, tmp_path):
    # 0.2 m/s is a shipped speed: the warm start from that gait converges at once.
    path = tmp_path / "slow.json"
    code, out, err = run(capsys, "design", "--speed", "0.2", "--out", str(path))
    assert code == 0, err
    assert "warm start from gait wgk2003-0.20" in out and "rate 0.2000 m/s" in out
    assert "designing a gait at 0.2 m/s for wgk2003 (torque cost, SNOPT)" in err
    gait = Gait.load(path)
    assert gait.name == "slow" and gait.report["rate"] == pytest.approx(0.2, abs=1e-7)
    assert np.abs(gait.alpha - load_gait("wgk2003-0.20").alpha).max() < 1e-6
    assert gait.report["design"]["provenance"] == provenance()  # what designed it


def test_design_family_writes_table_csv_json_and_figure(capsys, tmp_path, monkeypatch):
    original = gait_design.design_speed

    def no_gait_at_2(spec, seeds=None, name=None, progress=None):
        if spec.speed == 2.0:
            raise gait_design.GaitDesignError("no gait at 2 m/s for wgk2003: (a stand-in reason)", "stand-in")
        return original(spec, seeds, name, progress)

    monkeypatch.setattr(gait_design, "design_speed", no_gait_at_2)
    out_dir = tmp_path / "family"
    code, out, err = run(capsys, "design", "--speeds", "0.2,0.5,0.8,2.0", "--out-dir", str(out_dir))
    assert code == 1  # one speed without a gait: a row with its reason, and a non-zero exit
    assert "no gait: no gait at 2 m/s for wgk2003: (a stand-in reason)" in out
    assert "0.8 m/s: designed in" in err
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == [
        "family.png",
        "summary.csv",
        "summary.json",
        "summary.txt",
        "wgk2003-0.20.json",
        "wgk2003-0.50.json",
        "wgk2003-0.80.json",
    ]
    rows = list(csv.DictReader(open(out_dir / "summary.csv")))
    assert [r["speed"] for r in rows] == ["0.2", "0.5", "0.8", "2.0"]
    assert [r["designed"] for r in rows] == ["True", "True", "True", "False"]
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["format"] == "rabbit-drake-family" and summary["units"]["peak_torque"] == "N m"
    for row, shipped in zip(summary["rows"][:3], ("wgk2003-0.20", "wgk2003-0.50", "wgk2003-0.80")):
        r = load_gait(shipped).report
        assert row["delta_zero_sq"] == pytest.approx(r["delta_zero_sq"], abs=1e-6)
        assert row["step_length"] == pytest.approx(r["step_length"], abs=1e-6)
        assert row["stable"] is True and Gait.load(row["file"]).report["rate"] == pytest.approx(row["speed"])
    assert summary["rows"][3]["reason"].startswith("no gait at 2 m/s") and summary["rows"][3]["file"] is None
    assert (out_dir / "summary.txt").read_text().splitlines()[0].split()[:2] == ["speed", "m/s"]


def test_analyze_optimises_delta_alpha(capsys, tmp_path):
    saved = tmp_path / "optimised.json"
    code, out, err = run(
        capsys,
        *(
            "analyze",
            "--gait",
            "wgk2003-0.50",
            "--no-full-order",
            "--optimise-delta-alpha",
            "--no-experiment",
        ),
        *("--save-gait", str(saved), "--json"),
    )
    assert code == 0, err
    c = json.loads(out)["delta_alpha_comparison"]
    assert c["optimised"]["dc_gain"] >= c["paper"]["dc_gain"] > 0
    assert c["optimised"]["satisfies_remark3"] and c["paper"]["satisfies_remark3"]
    assert c["optimised"]["peak_torque_change_per_w"] == pytest.approx(c["paper"]["peak_torque_change_per_w"])
    gait = Gait.load(saved)
    assert np.allclose(gait.delta_alpha, c["optimised"]["delta_alpha"]) and not gait.has_default_delta_alpha
    # analyze on the saved gait linearises along its own delta_alpha.
    code, out, _ = run(capsys, "analyze", "--gait", str(saved), "--no-full-order", "--json")
    assert json.loads(out)["dc_gain"] == pytest.approx(c["optimised"]["dc_gain"], rel=1e-9)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["design", "--out", "x.json"], "give either --speed V"),
        (["design", "--speed", "0.5", "--speeds", "0.2:0.4:0.1", "--out", "x.json"], "give either --speed V"),
        (["design", "--speeds", "0.2:0.4:0.1", "--out", "x.json"], "give --out-dir DIR"),
        (["design", "--speed", "0.5", "--out-dir", "d"], "give --out FILE"),
        (["design", "--speeds", "0.2:0.45:0.1", "--out-dir", "d"], "malformed speeds '0.2:0.45:0.1'"),
        (
            ["design", "--speed", "0.5", "--out", "/nonexistent-dir/x.json"],
            "--out /nonexistent-dir/x.json: directory /nonexistent-dir does not exist",
        ),
        (["design", "--speed", "0.5", "--out", "x.json", "--cold", "--seed", "wgk2003-0.50"], "--cold"),
        (["design", "--speed", "0.5", "--out", "x.json", "--seed", "nope"], "unknown gait 'nope'"),
        (["analyze", "--gait", "wgk2003-0.50", "--save-gait", "x.json"], "--save-gait needs --optimise"),
        (
            ["analyze", "--gait", "wgk2003-0.50", "--figure", "/nonexistent-dir/g.png"],
            "--figure /nonexistent-dir/g.png: directory",
        ),
    ],
)
def test_bad_design_and_analyze_input_is_one_clear_line_before_any_work(capsys, argv, message, tmp_path):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
