"""Bezier virtual constraints, impact invariance (eqs. 9-10) and gait files."""

import json

import numpy as np
import pytest

from rabbit_drake.gaits import load_gait
from rabbit_drake.impact import rigid_impact
from rabbit_drake.model import H0, RabbitModel
from rabbit_drake.virtual_constraints import Bezier, Gait, GaitFileError, bernstein, bezier


def test_bezier_derivatives_and_endpoints():
    rng = np.random.default_rng(0)
    alpha = rng.normal(size=(4, 7))
    b = Bezier(alpha)
    assert np.allclose(b(0.0)[0], alpha[:, 0]) and np.allclose(b(1.0)[0], alpha[:, -1])
    h = 1e-6
    for s in (0.1, 0.5, 0.93):
        val, d1, d2 = b(s)
        assert np.allclose(d1, (b(s + h)[0] - b(s - h)[0]) / (2 * h), atol=1e-6)
        assert np.allclose(d2, (b(s + h)[1] - b(s - h)[1]) / (2 * h), atol=1e-5)
        # The power-basis fast path agrees with the Bernstein form.
        generic = alpha @ bernstein(6, np.array([s]))[:, 0]
        assert np.allclose(val, generic, atol=1e-13)
    # End slopes: M (alpha_1 - alpha_0) and M (alpha_M - alpha_{M-1}).
    assert np.allclose(bezier(alpha, 0.0)[1], 6 * (alpha[:, 1] - alpha[:, 0]))
    assert np.allclose(bezier(alpha, 1.0)[1], 6 * (alpha[:, 6] - alpha[:, 5]))


@pytest.mark.parametrize("name", ["wgk2003-0.50", "as_built-0.50"])
def test_impact_invariance_of_shipped_gait(name):
    """y and y' vanish just after an impact from S cap Z: Delta(S cap Z) lies in Z."""
    gait = load_gait(name)
    model = RabbitModel(gait.params)
    q_minus = np.linalg.solve(
        np.vstack([H0, [-1, 0, -0.5, 0, -1]]), np.r_[gait.alpha[:, -1], gait.theta_minus]
    )
    assert abs(model.swing_foot_position(q_minus)[1]) < 1e-12  # on the guard
    _, ydot_dir = gait.outputs(q_minus, np.zeros(5))
    # A velocity on Z at the end of the step: q' = dPhi/dtheta * theta'.
    b, db, _ = Bezier(gait.alpha)(1.0)
    dtheta = gait.theta_minus - gait.theta_plus
    omega = np.linalg.solve(np.vstack([H0, [-1, 0, -0.5, 0, -1]]), np.r_[db / dtheta, 1.0])
    for theta_dot in (0.5, 1.3):
        y, ydot = gait.outputs(q_minus, omega * theta_dot)
        assert np.abs(y).max() < 1e-12 and np.abs(ydot).max() < 1e-12
        result = rigid_impact(model, q_minus, omega * theta_dot)
        y, ydot = gait.outputs(result.q_plus, result.v_plus)
        assert np.abs(y).max() < 1e-10 and np.abs(ydot).max() < 1e-10


def test_gait_file_round_trip(tmp_path):
    gait = load_gait("wgk2003-0.30")
    path = gait.save(tmp_path / "g.json")
    again = Gait.load(path)
    assert np.array_equal(again.alpha, gait.alpha) and again.params == gait.params
    assert again.report == gait.report


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(version=99), "unsupported gait file version"),
        (lambda d: d.update(format="other"), "not a rabbit-drake gait"),
        (lambda d: d.update(alpha=[[0.0] * 7] * 3), r"shape \(4, M\+1\)"),
        (lambda d: d.__setitem__("alpha", [[float("nan")] * 7] * 4), "finite"),
        (lambda d: d.pop("theta_minus"), "missing field 'theta_minus'"),
        (lambda d: d["alpha"][0].__setitem__(1, d["alpha"][0][1] + 0.01), "impact-invariance"),
        (lambda d: d["params"].__setitem__("torso_mass", 22.0), "impact-invariance"),
        (lambda d: d["params"].__setitem__("femur_mass", -1.0), "femur_mass"),
    ],
)
def test_bad_gait_files_are_clear(tmp_path, edit, message):
    data = load_gait("wgk2003-0.50").to_json()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(GaitFileError, match=message):
        Gait.load(path)


def test_unreadable_and_unknown_gaits(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{ not json")
    with pytest.raises(GaitFileError, match="not valid JSON"):
        Gait.load(path)
    with pytest.raises(GaitFileError, match="cannot read"):
        Gait.load(tmp_path / "missing.json")
    with pytest.raises(GaitFileError, match="unknown gait 'rabbit-9'"):
        load_gait("rabbit-9")


def test_gait_at_an_offset_is_alpha_plus_w_delta_alpha():
    from rabbit_drake.gaits import load_gait

    gait = load_gait("wgk2003-0.50")
    moved = gait.at(0.1)
    assert np.array_equal(moved.alpha, gait.alpha + 0.1 * gait.delta_alpha)
    assert np.array_equal(moved.delta_alpha, gait.delta_alpha) and moved.name == "wgk2003-0.50 at w = +0.1"
    assert (moved.theta_plus, moved.theta_minus) == (gait.theta_plus, gait.theta_minus)
    assert moved.report == {} and gait.report  # the report's figures are those of w = 0
    ends = [0, 1, gait.order - 1, gait.order]  # eq. (12): the offset leaves them, and impact invariance
    assert (
        np.array_equal(moved.alpha[:, ends], gait.alpha[:, ends]) and moved.check_impact_invariance() < 1e-12
    )
    assert gait.at(0.0).key() != gait.key() and gait.at(0.1).key() == moved.key()
    assert np.array_equal(gait.at(-0.25).alpha, gait.alpha - 0.25 * gait.delta_alpha)
    for bad in (float("nan"), "0.1", True):
        with pytest.raises(ValueError, match="Gait.at: w must be a finite number"):
            gait.at(bad)
