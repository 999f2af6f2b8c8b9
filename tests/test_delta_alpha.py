"""delta_alpha chosen by optimisation (Remark 3), stored in gait files, and used by the closed loop."""

import json

import numpy as np
import pytest

from rabbit_drake.closed_loop import PiSettings, build_closed_loop, walk
from rabbit_drake.delta_alpha import (
    figures,
    interior_entries,
    optimise_delta_alpha,
    speed_band,
    step_map_gradients,
)
from rabbit_drake.gaits import gait_path, load_gait
from rabbit_drake.model import RabbitModel
from rabbit_drake.step_map import admissible_orbit, linearise, recommend_gains
from rabbit_drake.supervisor import PiGains, SetpointSchedule
from rabbit_drake.virtual_constraints import Gait, GaitFileError, default_delta_alpha
from rabbit_drake.zero_dynamics import ZeroDynamics


@pytest.fixture(scope="module")
def gait():
    return load_gait("wgk2003-0.50")


@pytest.fixture(scope="module")
def grads(gait):
    return step_map_gradients(gait)


@pytest.fixture(scope="module")
def optimised(gait, grads):
    return optimise_delta_alpha(gait, grads=grads)


def _orbit_torque(gait, delta_alpha, w):
    zd = ZeroDynamics.of(gait, w=w, delta_alpha=delta_alpha, nodes=32)
    return zd.along_step(zd.delta_zero_sq * zd.zeta_star).u


def test_torque_gradient_matches_finite_differences(gait, grads):
    """T d: the change of the feed-forward torque on the shifted periodic orbit, per unit w."""
    rng = np.random.default_rng(3)
    d = np.zeros_like(gait.alpha)
    for i, k in grads.entries:
        d[i, k] = rng.uniform(-1, 1)
    h = 1e-5
    fd = (_orbit_torque(gait, d, h) - _orbit_torque(gait, d, -h)) / (2 * h)
    assert np.abs(grads.torque @ grads.flat(d) - fd.reshape(-1)).max() < 1e-5 * np.abs(fd).max()


def test_optimised_delta_alpha_satisfies_remark_3_and_beats_the_paper(gait, grads, optimised):
    M = gait.order
    # Eq. (12): S and Z do not move with w.
    assert np.all(optimised[:, [0, 1, M - 1, M]] == 0)
    assert np.abs(optimised).max() <= 1 + 1e-9  # a unit direction
    # Coefficients on a design bound stay there: the straight stance knee of mid-stance.
    moved = {(i, k) for i in range(4) for k in range(M + 1) if optimised[i, k] != 0}
    assert moved <= set(interior_entries(gait)) and (2, 3) not in moved and gait.alpha[2, 3] == 0
    # (22) and the DC gain from the w-derivative of the step map (linearise), not from the LP's gradients.
    lin_opt, lin_paper = linearise(gait, optimised), linearise(gait, default_delta_alpha(M))
    assert lin_opt.b1 > 0 and lin_opt.b2 > 0
    assert lin_opt.dc_gain >= lin_paper.dc_gain
    # ... for the same peak-torque change per unit w as the paper's (checked by finite differences).
    h = 1e-5

    def torque_change(d):
        return np.abs(_orbit_torque(gait, d, h) - _orbit_torque(gait, d, -h)).max() / (2 * h)

    assert torque_change(optimised) == pytest.approx(torque_change(default_delta_alpha(M)), rel=1e-5)
    fig = figures(grads, optimised)
    assert fig.dc_gain == pytest.approx(lin_opt.dc_gain, rel=1e-9)
    assert fig.satisfies_remark3


def test_speed_band_edges_are_where_validity_ends(gait):
    band = speed_band(gait)
    assert band.rate_low < 0.5 < band.rate_high
    # The paper's delta_alpha at w = -0.315 still has a periodic orbit near 0.21 m/s (issue 15).
    assert band.w_low < -0.315 < 0 < band.w_high
    w, rate = np.array(band.samples).T
    assert np.all(np.diff(rate) > 0)  # the rate rises with w along this band
    zd = ZeroDynamics.of(gait, w=-0.315, delta_alpha=gait.delta_alpha)
    assert float(zd.rate(zd.zeta_star)) == pytest.approx(0.21, abs=0.01)
    # Below, the band ends where a step takes the walker's 3 s; orbits exist a little further out.
    assert band.limit_low.startswith("step time above 3 s")
    assert band.rate_low == pytest.approx(float(zd.step_length) / 3.0, abs=1e-6)
    assert band.w_exists_low < band.w_low
    for w, exists in ((band.w_exists_low + 1e-7, True), (band.w_exists_low - 1e-6, False)):
        assert ZeroDynamics.of(gait, w=w, delta_alpha=gait.delta_alpha).has_fixed_point == exists


def test_gait_file_with_custom_delta_alpha_round_trips_and_drives_the_supervisor(gait, tmp_path):
    d = np.zeros_like(gait.alpha)
    d[1, 2], d[1, 4] = 0.6, 0.8  # swing hip, early and late in the step
    custom = gait.with_delta_alpha(d, name="custom")
    path = custom.save(tmp_path / "custom.json")
    data = json.loads(path.read_text())
    assert data["version"] == 2 and data["delta_alpha"] == d.tolist()
    loaded = Gait.load(path)
    assert np.array_equal(loaded.delta_alpha, d) and np.array_equal(loaded.alpha, gait.alpha)
    # The closed loop moves the constraints along the stored delta_alpha: started on the periodic orbit of
    # alpha + w delta_alpha (w fixed), the robot walks at that orbit's rate, not at the paper's.
    w = 0.1  # inside this delta_alpha's band (at 0.15 the stance foot would need friction above 0.6)
    assert admissible_orbit(loaded, w, d, RabbitModel(loaded.params))[0] is not None
    zd = ZeroDynamics.of(loaded, w=w, delta_alpha=d)
    predicted = float(zd.rate(zd.zeta_star))
    paper = ZeroDynamics.of(loaded, w=w, delta_alpha=default_delta_alpha(6))
    assert abs(predicted - float(paper.rate(paper.zeta_star))) > 0.01
    run = walk(build_closed_loop(loaded), 3, initial_state=zd.post_impact_state(zd.zeta_star), w=w)
    assert run.status == "walking"
    assert max(abs(s.rate - predicted) for s in run.steps) < 1e-4
    # PI with gains for this delta_alpha: the supervisor brings the rate to 0.45 m/s, with the w that the
    # zero dynamics of alpha + w delta_alpha predict for 0.45 m/s.
    rec = recommend_gains(linearise(loaded))
    pi = PiSettings(PiGains(rec["Kp"], rec["KI"]), SetpointSchedule.constant(0.45))
    run = walk(build_closed_loop(loaded, pi=pi), 20)
    assert run.status == "walking"
    assert abs(run.steps[-1].rate - 0.45) < 3e-5  # 0.05 m/s at step 1, shrinking by ~0.67 per step
    w_end = run.steps[-1].w
    zd = ZeroDynamics.of(loaded, w=w_end, delta_alpha=d)
    assert float(zd.rate(zd.zeta_star)) == pytest.approx(0.45, abs=5e-5)


def test_old_gait_files_load_with_the_paper_delta_alpha(tmp_path):
    data = json.loads(gait_path("wgk2003-0.50").read_text())
    assert data["version"] == 1 and "delta_alpha" not in data
    assert load_gait("wgk2003-0.50").has_default_delta_alpha
    data["delta_alpha"] = default_delta_alpha(6).tolist()
    (tmp_path / "v1.json").write_text(json.dumps(data))
    with pytest.raises(GaitFileError, match="needs gait file version 2"):
        Gait.load(tmp_path / "v1.json")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.__setitem__((0, 1), 1.0), "zero in columns 0, 1, M-1 and M"),
        (lambda d: d.fill(0.0), "must not be all zero"),
        (lambda d: d.__setitem__((0, 2), float("nan")), "finite"),
    ],
)
def test_invalid_delta_alpha_in_a_gait_file_is_a_clear_error(tmp_path, change, message):
    data = load_gait("wgk2003-0.50").to_json()
    d = np.array(data["delta_alpha"])
    change(d)
    data["delta_alpha"] = d.tolist()
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(GaitFileError, match=message):
        Gait.load(tmp_path / "bad.json")
    data["delta_alpha"] = [[0.0, 1.0]]
    (tmp_path / "shape.json").write_text(json.dumps(data))
    with pytest.raises(GaitFileError, match="shape"):
        Gait.load(tmp_path / "shape.json")


def test_compare_pairs_each_delta_alpha_with_its_gains(gait, monkeypatch):
    """`compare`'s four experiment A walks (faked here: each answers what it was given) go to the
    right delta_alpha and gains, back in order; each is a picklable item (a Gait and gains) that a
    pool's worker runs as it is."""
    import pickle

    from rabbit_drake import delta_alpha

    jobs = []

    def fake_run(job):
        jobs.append(pickle.loads(pickle.dumps(job)))
        walked, gains = job
        return {"delta_alpha": walked.delta_alpha.tolist(), "Kp": None if gains is None else gains.Kp}

    monkeypatch.setattr(delta_alpha, "_experiment_a_run", fake_run)
    with pytest.raises(ValueError, match="workers"):
        delta_alpha.compare(gait, workers=0)  # before any work
    result = delta_alpha.compare(gait, workers=1)  # in this process, where the fake is
    assert result["paper"]["delta_alpha"] != result["optimised"]["delta_alpha"]
    for label in ("paper", "optimised"):
        entry = result[label]
        runs = entry["experiment_A"]
        assert runs["paper_gains"] == {"delta_alpha": entry["delta_alpha"], "Kp": None}
        recommended = entry["recommended_gains"]["Kp"]
        assert runs["recommended_gains"] == {"delta_alpha": entry["delta_alpha"], "Kp": recommended}
    assert len(jobs) == 4 and all(np.array_equal(job[0].alpha, gait.alpha) for job in jobs)
