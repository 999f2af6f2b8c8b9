"""Every shipped gait walks 50 steps from its fixed point at its designed rate, constraints met."""

import pytest

from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gaits import SHIPPED, STABLE, load_gait
from rabbit_drake.zero_dynamics import ZeroDynamics


@pytest.mark.parametrize("name", STABLE)
def test_shipped_gait_walks_50_steps(name):
    gait = load_gait(name)
    params, speed = SHIPPED[name]["params"], SHIPPED[name]["speed"]
    assert gait.params.name == params
    # The orbit's rate from the zero dynamics (not the file's report) is the designed speed.
    zd = ZeroDynamics.of(gait)
    assert zd.has_stable_orbit and float(zd.rate(zd.zeta_star)) == pytest.approx(speed, abs=1e-6)
    assert gait.report["delta_zero_sq"] == pytest.approx(float(zd.delta_zero_sq), rel=1e-9)
    result = walk(build_closed_loop(gait), 50)
    assert result.status == "walking", result.reason
    assert len(result.steps) == 50
    for step in result.steps:
        assert step.rate == pytest.approx(speed, abs=1e-4)
        assert step.peak_torque <= 150.0
        assert step.min_normal_force > 0
        assert step.max_friction_ratio <= 0.6
        assert step.impulse_normal > 0 and abs(step.impulse_tangential) <= 0.6 * step.impulse_normal


def test_shipped_gaits_document_how_they_were_designed():
    """benchmarks/design_gaits.py regenerates them in order: every seed comes before the gait it seeds."""
    names = list(SHIPPED)
    for name, entry in SHIPPED.items():
        for seed in entry.get("seeds", ()):
            assert names.index(seed) < names.index(name) and SHIPPED[seed]["params"] == entry["params"]
        gait = load_gait(name)
        design = gait.report["design"]
        assert design["speed_target"] == entry["speed"]
        if "seeds" in entry:  # designed by design_speed: the route names one of its seeds
            assert any(seed in design["route"] for seed in entry["seeds"])
            assert gait.has_default_delta_alpha
