"""Robustness envelopes: their search logic on synthetic runs, and short real ones."""

import json

import numpy as np
import pytest

from rabbit_drake import envelopes
from rabbit_drake.cli import main
from rabbit_drake.envelopes import Runner, hip_force, mismatch, predicted_speed_band, push, speed_range
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import RabbitModel
from rabbit_drake.step_map import admissible_orbit
from rabbit_drake.sweep import run_one
from rabbit_drake.virtual_constraints import default_delta_alpha


def row(scenario, status="walking", rate=None, peak=20.0):
    rate = 0.5 if rate is None else rate
    return {
        **scenario.to_dict(),
        "status": status,
        "reason": f"{status}: synthetic",
        "steady_rate": rate if status == "walking" else 0.0,
        "final_rate": rate,
        "last_rate_min": rate,
        "last_rate_max": rate,
        "peak_torque": peak,
    }


class Fake:
    """A runner whose runs follow a rule instead of a simulation (and counts them)."""

    def __init__(self, rule):
        self.rule, self.runs = rule, 0

    def __call__(self, scenarios):
        self.runs += len(scenarios)
        return [self.rule(s) for s in scenarios]


def test_hip_force_edges_are_found_to_the_tolerance():
    own = envelopes.orbit_rate("wgk2003-0.50")
    survive = {(False, -1): 2.3, (False, 1): 7.9, (True, -1): 31.4, (True, 1): 55.55}
    hold = {-1: 20.2, 1: 12.0}  # with PI the rate is held up to here, then only survived

    def rule(s):
        direction = -1 if s.force_x < 0 else 1
        if abs(s.force_x) > survive[(s.has_pi, direction)]:
            return row(s, "stopped", rate=0.2)
        held = s.has_pi and abs(s.force_x) <= hold[direction]
        return row(s, rate=own if held else own + 0.05)

    runner = Fake(rule)
    result = hip_force("wgk2003-0.50", runner=runner, tolerance=0.1)
    for key, pi in (("without_pi", False), ("with_pi_survived", True)):
        for direction, name in ((-1, "backward"), (1, "forward")):
            assert survive[(pi, direction)] - 0.1 <= getattr(result, key)[name] <= survive[(pi, direction)]
    for direction, name in ((-1, "backward"), (1, "forward")):
        assert hold[direction] - 0.1 <= result.with_pi[name] <= hold[direction]
    assert runner.runs < 150
    # Its JSON, as `envelope --json` and report.json have it: the same keys as ever, and its provenance.
    assert list(result.to_json()) == [
        "kind",
        "gait",
        "gains",
        "stabiliser",
        "from_step",
        "without_pi",
        "with_pi",
        "with_pi_survived",
        "limit_tried",
        "provenance",
    ]
    assert (
        result.to_json()["gains"] == [5.0, 2.0] and result.with_figure("f.png").to_json()["figure"] == "f.png"
    )


def test_speed_range_edges_and_prediction():
    band = predicted_speed_band("wgk2003-0.50")
    gait = load_gait("wgk2003-0.50")
    model, delta = RabbitModel(gait.params), default_delta_alpha(gait.order)
    # The predicted lower edge sits on the existence boundary, refined far below the scan's 0.05 rad.
    assert 0.1 < band[0] < 0.25 < 0.7 < band[1] < 0.85
    rates = [admissible_orbit(gait, w, delta, model)[0] for w in np.linspace(-0.35, 0.9, 26)]
    kept = [r for r in rates if r is not None]
    assert band[0] <= min(kept) + 1e-9 and max(kept) <= band[1] + 1e-9

    def rule(s):  # reaches set-points in [0.33, 0.77]; slips above, settles too slowly below
        target = float(s.setpoint.rsplit(":", 1)[-1])
        if target > 0.77:
            return row(s, "foot_slipped", rate=0.0)
        return row(s, "walking", rate=target if target >= 0.33 else 0.5 * (target + 0.5))

    result = speed_range("wgk2003-0.50", runner=Fake(rule), tolerance=0.005)
    # Below about 0.29 m/s the paper's gains no longer stabilise the linearised step map.
    stable = result.predicted_gain_stable
    assert band[0] < stable[0] < 0.3 and stable[1] == pytest.approx(band[1], abs=1e-3)
    low, high = result.simulated
    assert 0.33 <= low <= 0.335 and 0.765 <= high <= 0.77
    assert result.predicted == pytest.approx(list(band))
    assert {p["reached"] for p in result.points} == {True, False}
    # Each edge says what ended it: the check that failed, or how far the rate stayed from the target.
    edges = result.edges
    assert edges["high"]["last_reached"] <= 0.77 < edges["high"]["first_missed"]
    assert edges["high"]["reason"] == "foot_slipped: synthetic"
    assert edges["low"]["first_missed"] < 0.33 <= edges["low"]["last_reached"]
    assert "stay up to" in edges["low"]["reason"] and "more than 0.001" in edges["low"]["reason"]
    assert result.predicted_limits["high"].startswith("friction ratio above 0.6")
    with pytest.raises(ValueError, match="ramp_steps must be in"):
        speed_range("wgk2003-0.50", runner=Fake(rule), ramp_steps=40, steps=40)


def test_mismatch_statistics():
    own = envelopes.orbit_rate("wgk2003-0.50")

    def rule(s):
        heavy = s.mismatch_torso > 1.1
        if not s.has_pi and heavy:
            return row(s, "fell", rate=0.0)
        return row(s, rate=own + (0.0 if s.has_pi else 0.1 * (s.mismatch_femur - 1)))

    result = mismatch("wgk2003-0.50", samples=40, precision=0, seed=3, runner=Fake(rule))
    assert result.without_pi["samples"] == result.with_pi["samples"] == 40
    draws = [r["mismatch_torso"] for r in result.without_pi["runs"]]
    assert result.without_pi["walking_fraction"] == pytest.approx(np.mean(np.array(draws) <= 1.1))
    assert result.with_pi["walking_fraction"] == 1.0 and result.with_pi["rate_error_p95"] == 0.0
    errors = [abs(0.1 * (r["mismatch_femur"] - 1)) for r in result.without_pi["runs"] if r["passed"]]
    assert result.without_pi["rate_error_p95"] == pytest.approx(np.percentile(errors, 95))
    again = mismatch("wgk2003-0.50", samples=40, precision=0, seed=3, runner=Fake(rule))
    assert again == result and result.provenance["seed"] == 3  # seeded


def wilson_closed_form(k, n, z=1.959963984540054):
    """Wilson (1927): (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)."""
    p = k / n
    centre, half = p + z * z / (2 * n), z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return ((centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n))


@pytest.mark.parametrize("k, n", [(0, 20), (20, 20), (147, 200), (1, 7), (60, 120)])
def test_wilson_interval_is_the_closed_form(k, n):
    assert envelopes.wilson_interval(k, n) == pytest.approx(wilson_closed_form(k, n), abs=1e-12)


def test_monte_carlo_stops_when_the_interval_is_narrow_enough():
    """All draws walk with PI: its interval is within +-0.05 after 40 draws (z^2 / 2 (n + z^2) < 0.05
    from n = 35 on, checked per batch of 20); without PI a torso over 1.0 falls, about half of the
    draws: that half runs to the cap. A cap that the precision is not reached by ends the run there."""
    z2 = 1.959963984540054**2
    assert z2 / (2 * (34 + z2)) > 0.05 > z2 / (2 * (35 + z2))

    def rule(s):
        return row(s, "fell", rate=0.0) if not s.has_pi and s.mismatch_torso > 1.0 else row(s)

    runner = Fake(rule)
    result = mismatch("wgk2003-0.50", samples=200, seed=5, runner=runner)
    assert result.with_pi["samples"] == 40 and result.with_pi["walking_fraction"] == 1.0
    assert result.without_pi["samples"] == 200 and runner.runs == 240
    for half in (result.with_pi, result.without_pi):
        n, k = half["samples"], sum(r["passed"] for r in half["runs"])
        assert half["walking_interval"] == pytest.approx(wilson_closed_form(k, n), abs=1e-12)
    assert 0.5 * np.diff(result.with_pi["walking_interval"])[0] < 0.05
    assert 0.5 * np.diff(result.without_pi["walking_interval"])[0] > 0.05  # 200 draws are not enough
    # The draws are the same, in order, whatever the cap and the precision: the first 40 of the
    # without-PI half are the with-PI half's draws.
    keys = ("mismatch_torso", "mismatch_femur", "mismatch_tibia")
    first = [tuple(r[k] for k in keys) for r in result.with_pi["runs"]]
    assert first == [tuple(r[k] for k in keys) for r in result.without_pi["runs"][:40]]
    short = mismatch("wgk2003-0.50", samples=30, seed=5, runner=Fake(rule))
    assert short.with_pi["samples"] == short.without_pi["samples"] == 30  # the cap within a batch
    assert [tuple(r[k] for k in keys) for r in short.with_pi["runs"]] == first[:30]
    text = envelopes.envelope_summary(result.to_json())
    assert "100.0 % walk 40 steps (95 % interval 91.2-100.0 %, 40 draws)" in text
    assert "at most 200" in text and "+-0.05" in text


@pytest.mark.parametrize(
    "options, message",
    [
        ({"samples": 0}, "samples must be an integer >= 1, got 0"),
        ({"samples": 2.5}, "samples must be an integer >= 1, got 2.5"),
        ({"precision": 0.7}, "precision must be a half-width in [0, 0.5]"),
        ({"precision": -0.1}, "precision must be a half-width in [0, 0.5]"),
    ],
)
def test_monte_carlo_options_are_checked_before_any_run(options, message):
    runner = Fake(row)
    with pytest.raises(ValueError) as error:
        mismatch("wgk2003-0.50", runner=runner, **options)
    assert message in str(error.value) and runner.runs == 0


def test_push_envelope_on_real_runs():
    result = push(
        "wgk2003-0.50", impulses=(2.0, 30.0), phases=(0.5,), runner=Runner("serial", progress=False)
    )
    cells = {(c["impulse"], c["phase"]): c for c in result.with_pi["grid"]}
    assert cells[(2.0, 0.5)]["recovered"] and cells[(-2.0, 0.5)]["recovered"]
    assert not cells[(30.0, 0.5)]["recovered"] and not cells[(-30.0, 0.5)]["recovered"]
    assert result.with_pi["largest_recovered"] == {"backward": {"0.5": 2.0}, "forward": {"0.5": 2.0}}
    assert json.loads(json.dumps(result.to_json()))["provenance"]["seed"] is None


def test_push_is_a_force_pulse_of_the_given_impulse():
    """The push acts in its step only, and forward pushes speed the step up."""
    from rabbit_drake.scenario import Scenario, run_scenario

    s = Scenario(steps=3, push_impulse=6.0, push_phase=0.4, push_step=2, push_duration=0.05)
    run = run_scenario(s)
    pushed, schedule = run.walk, run.loop.hip_force
    assert schedule.push.impulse == (6.0, 0.0)
    # The pulse raised the step's speed relative to the unpushed walk.
    plain = run_scenario(s.replace(push_impulse=0.0)).walk
    assert pushed.steps[1].rate > plain.steps[1].rate + 0.01
    assert pushed.steps[0].rate == pytest.approx(plain.steps[0].rate, abs=1e-12)
    assert run_one(s.to_dict())[0]["status"] == "walking"


def test_envelope_cli(tmp_path, capsys):
    with pytest.raises(SystemExit):  # argparse: invalid choice
        main(["envelope", "lift-off"])
    capsys.readouterr()
    code = main(["envelope", "push", "--gait", "nope"])
    assert code == 2 and "unknown gait" in capsys.readouterr().err
    code = main(["envelope", "push", "--samples", "3"])
    assert code == 2 and "--samples is for the mismatch envelope" in capsys.readouterr().err
    code = main(["envelope", "mismatch", "--figure", str(tmp_path / "missing" / "x.png")])
    assert code == 2 and "--figure" in capsys.readouterr().err
