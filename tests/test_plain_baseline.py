"""The plain scipy baseline of benchmarks/closed_loop_speed.py models the same robot as the package.

Skipped without sympy (a benchmark-only dependency: pip install '.[bench]').
"""

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("sympy")


@pytest.fixture(scope="module")
def baseline():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "plain_baseline.py"
    spec = importlib.util.spec_from_file_location("plain_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_model_and_impact_agree_with_the_package(baseline):
    # D(q), G(q), C(q, q') q' + G(q) from sympy's Lagrange equations against MultibodyPlant, the
    # swing foot, and the impact map of the extended model against rigid_impact: measured <= 2e-13.
    worst = baseline.check_against_package(samples=20, seed=1)
    assert set(worst) == {"D", "G", "C q' + G", "swing foot", "impact q'+"}
    assert all(err < 1e-11 for err in worst.values()), worst


def test_walks_at_the_hzd_rate_from_the_fixed_point(baseline):
    # Started on the periodic orbit, the HZD controller keeps the state on Z, so every step's
    # rate is that of the restricted Poincare map at zeta*; measured 1.5e-10 m/s at rtol 1e-8.
    q0, qd0, hzd = baseline.start_state()
    run = baseline.walk(q0, qd0, 2, 1e-8)
    assert len(run["rates"]) == 2 and run["nfev"] > 0
    assert max(abs(r - hzd) for r in run["rates"]) < 1e-9, run["rates"]
    ft = baseline.walk(q0, qd0, 1, 1e-8, baseline.finite_time)
    assert abs(ft["rates"][0] - hzd) < 1e-9, ft["rates"]
