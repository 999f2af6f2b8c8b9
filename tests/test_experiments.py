"""The paper's experiments A, B and C through `rabbit-drake reproduce`: the qualitative claims hold."""

import csv
import json

import numpy as np
import pytest

from rabbit_drake.cli import main
from rabbit_drake.compliant import CompliantRabbit
from rabbit_drake.plant import RabbitPlant
from rabbit_drake.provenance import provenance
from rabbit_drake.reproduce import REPORT_SCHEMA_VERSION, report_markdown


@pytest.fixture(scope="module")
def report(run_once):
    """`rabbit-drake reproduce --ideal-only`: its output directory and report.json (run once per session)."""

    def reproduce_into(out):
        assert main(["reproduce", "--out", str(out), "--ideal-only"]) == 0

    out = run_once("reproduce-ideal", reproduce_into)
    return out, json.loads((out / "report.json").read_text())


def test_report_follows_its_schema(report):
    out, data = report
    assert data["schema_version"] == REPORT_SCHEMA_VERSION == 1
    assert data["provenance"] == provenance()  # the versions that computed it; no run draws noise
    assert set(data["experiments"]) == {"A", "B", "C"}
    for key, entry in data["experiments"].items():
        paper = entry["paper"]
        for field in ("steady_rate_with_pi", "steady_rate_without_pi", "peak_torque"):
            assert paper[field] is None or isinstance(paper[field], float), (key, field)
        assert isinstance(paper["with_pi"], str) and isinstance(paper["without_pi"], str)
        assert {"with_pi", "without_pi"} <= set(entry["runs"])
        # The runs' own default accuracies: the finite-time stabiliser's on rigid ground (every
        # step's rate within 1e-6 of the zero dynamics'), the compliant ground's for C.
        accuracy = CompliantRabbit.default_accuracy if key == "C" else RabbitPlant.finite_time_accuracy
        for label, run in entry["runs"].items():
            assert (run["gains"] is None) == (label == "without_pi")
            assert (run["integration"]["integrator"], run["integration"]["accuracy"]) == ("rk5", accuracy)
            assert run["integration"]["derivative_evaluations"] > run["integration"]["steps_taken"] > 0
            assert (run["tracking"] == []) == (label == "without_pi")
            walked = {s["step"] for s in run["steps"]}
            assert run["steps_walked"] == len(walked)
            for segment in run["tracking"]:
                if segment["steps_averaged"] is None:
                    assert segment["steps_walked"] == 0 and segment["mean_rate"] is None
                    continue
                first, last = segment["steps_averaged"]
                assert {first, last} <= walked and first <= last  # never beyond the run
                rates = [s["rate"] for s in run["steps"] if first <= s["step"] <= last]
                assert segment["mean_rate"] == pytest.approx(np.mean(rates), rel=1e-12)
            rows = list(csv.DictReader((out / run["csv"]).open()))
            # The CSV holds the run: rate = step length / step time in every row.
            assert [int(r["step"]) for r in rows] == sorted(walked)
            for r in rows:
                assert float(r["rate"]) == pytest.approx(
                    float(r["step_length"]) / float(r["step_time"]), rel=1e-12
                )
        for name in (entry["rate_figure"], entry["torque_figure"]):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fig2.png").stat().st_size > 50000
    assert (out / "report.md").read_text() == report_markdown(data)


def test_report_text_says_what_happened(report):
    out, data = report
    text = (out / "report.md").read_text()
    assert "walking after" not in text and "(walking:" not in text  # no status repeated as its reason
    assert "kept walking for 40 steps" in text
    c = data["experiments"]["C"]["runs"]
    tracked = "; ".join(f"{t['setpoint']:g}: {t['mean_rate']:.4f}" for t in c["with_pi"]["tracking"])
    assert (
        f"| C | with PI (paper's gains) | stopped after {c['with_pi']['steps_walked']} steps | {tracked}"
        in text
    )
    assert "mean of steps 36-36" not in text and "= -" not in text


def test_experiment_a_disturbance(report):
    _, data = report
    a = data["experiments"]["A"]
    assert a["gains_check"]["paper_gains_stabilise"]
    without = a["runs"]["without_pi"]
    assert without["status"] in ("stopped", "fell") and without["steps_walked"] < 40
    rates = [s["rate"] for s in without["steps"]]
    assert all(later < earlier for earlier, later in zip(rates[1:], rates[2:]))  # decays once pushed
    with_pi = a["runs"]["with_pi"]
    assert with_pi["status"] == "walking" and with_pi["steps_walked"] == 40
    # The linear closed loop shrinks the error by its spectral radius (0.656) per step: from about
    # 0.08 m/s at step 4 it is below 1e-4 m/s by step 21 (the run holds 3e-5).
    errors = np.abs([s["rate"] - 0.5 for s in with_pi["steps"]])
    assert errors[-20:].max() < 1e-4
    assert errors[-10:].max() < 1e-5
    assert with_pi["peak_torque"] < 150


def test_experiment_b_mismatch(report):
    _, data = report
    b = data["experiments"]["B"]["runs"]
    assert b["without_pi"]["status"] == "walking"
    assert b["without_pi"]["steady_rate"] > 0.52  # the heavier torso and tibiae speed the robot up
    with_pi = b["with_pi"]
    assert with_pi["status"] == "walking"
    # Integral action removes the constant error of the mismatch (the run holds 1e-5).
    assert all(abs(s["rate"] - 0.5) <= 1e-4 for s in with_pi["steps"][-20:])
    assert with_pi["peak_torque"] < 150


def test_experiment_c_compliant_ground(report):
    _, data = report
    c = data["experiments"]["C"]
    # On compliant ground the rigid-model gait walks faster than designed (paper: 0.35 for 0.30).
    without = c["runs"]["without_pi"]
    assert without["status"] == "walking" and without["steady_rate"] > 0.33
    # The paper's gains are slow on our gait, so the analysis' gains are run as well.
    assert c["gains_check"]["paper_gains_too_slow"]
    run = c["runs"]["with_pi_analysis"]
    segments = {t["setpoint"]: t for t in run["tracking"]}
    # Within 15 steps of each change the rate settles to within 5e-3 of the set-point (2.5e-3 here:
    # the gains are tuned on the rigid model).
    assert segments[0.4]["mean_rate"] == pytest.approx(0.40, abs=5e-3)
    assert segments[0.3]["mean_rate"] == pytest.approx(0.30, abs=5e-3)
    # With eta* = 0 from step 36 the robot slows, cannot make a step and comes to rest standing.
    assert run["status"] == "stopped" and "at rest standing" in run["reason"]
    assert 35 <= run["steps_walked"] <= 40
    assert run["peak_torque"] < 150


def test_realistic_runs_sit_beside_the_ideal_ones(tmp_path):
    """The digital controller as on RABBIT (1 kHz, one sample late, 150 N m, encoders), short runs."""
    import dataclasses

    from rabbit_drake.experiments import EXPERIMENTS, REALISTIC
    from rabbit_drake.reproduce import reproduce

    short = {"A": dataclasses.replace(EXPERIMENTS["A"], scenario=EXPERIMENTS["A"].scenario.replace(steps=4))}
    report = reproduce(tmp_path, progress=lambda m: None, experiments=short)
    runs = report.experiments["A"]["runs"]
    assert set(runs) == {"with_pi", "without_pi", "realistic"}
    real, ideal = runs["realistic"], runs["with_pi"]
    assert real["status"] == "walking" and real["peak_torque"] <= REALISTIC["torque_limit"] + 1e-9
    assert real["within_rabbit_torque_limit"] and ideal["within_rabbit_torque_limit"]
    # Digital control costs accuracy, not the gait: the rates stay within 1e-2 m/s of the ideal run.
    rates = np.array([[s["rate"] for s in run["steps"]] for run in (real, ideal)])
    assert np.abs(rates[0] - rates[1]).max() < 1e-2
    # In report.md the digital run is a PI run: it stands beside the paper's figures with PI.
    rows = [row for row in (tmp_path / "report.md").read_text().splitlines() if row.startswith("| A |")]
    digital = [row for row in rows if "digital" in row]
    assert len(digital) == 1 and digital[0].endswith("| 0.50 m/s, peak 70.1 N m |")


def test_reproduce_gives_the_same_report_serially_and_on_a_process_pool(tmp_path):
    import dataclasses

    from rabbit_drake.experiments import EXPERIMENTS
    from rabbit_drake.parallel import Workers
    from rabbit_drake.reproduce import reproduce

    short = {
        key: dataclasses.replace(EXPERIMENTS[key], scenario=EXPERIMENTS[key].scenario.replace(steps=3))
        for key in ("A", "B")
    }
    serial = reproduce(tmp_path / "serial", progress=lambda m: None, experiments=short, realistic=False)
    with Workers("processes", 2) as workers:
        pooled = reproduce(
            tmp_path / "pool", progress=lambda m: None, experiments=short, realistic=False, workers=workers
        )
    assert serial.experiments == pooled.experiments
    assert len(pooled.experiments["B"]["runs"]["with_pi"]["steps"]) == 3
