"""Beyond the paper: how the orbit's rate and dominant Floquet multiplier move with each robot parameter
(`parameter_sensitivity`), and one entry confirmed by simulation: the parameter 1 % larger, on the robot
alone (mismatch: the controller keeps the design model) and on robot and model alike (the gait
re-completed for it), walked until the rate settles.

python analysis/parameter_sensitivity.py [GAIT] [PARAMETER]
"""

import sys

from rabbit_drake import load_gait
from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.controller import PD
from rabbit_drake.parameter_sensitivity import parameter_sensitivities
from rabbit_drake.virtual_constraints import Gait

name = sys.argv[1] if len(sys.argv) > 1 else "wgk2003-0.50"
parameter = sys.argv[2] if len(sys.argv) > 2 else "tibia_com"
gait = load_gait(name)
table = parameter_sensitivities(gait, workers=2)
print(table.table())
print(
    f"\nexact b1 = {table.b1:.10g} (zero dynamics {table.b1_zero_dynamics:.10g}), "
    f"b2 = {table.b2:.10g} ({table.b2_zero_dynamics:.10g})"
)

entry = table.entry(parameter)
predicted = entry.per_percent()


def settled_rates(factor: float) -> tuple[float, float]:
    """The rate after the parameter is scaled by `factor`: on the plant alone (40 steps from the nominal
    orbit, until it settles), and on robot and model alike (the gait re-completed, on its orbit at once)."""
    params = gait.params.with_parameter(parameter, factor * entry.value)
    mismatch = walk(build_closed_loop(gait, plant_params=params, stabiliser=PD()), 40, accuracy=1e-9)
    modelled_gait = Gait.from_free(gait.alpha[:, 2:], params, delta_alpha=gait.delta_alpha)
    modelled = walk(build_closed_loop(modelled_gait, stabiliser=PD()), 3, accuracy=1e-9)
    assert abs(mismatch.steps[-1].rate - mismatch.steps[-2].rate) < 1e-8  # settled
    return mismatch.steps[-1].rate, modelled.steps[-1].rate


up, down = settled_rates(1.01), settled_rates(0.99)
print(f"\n{parameter} +-1 % around {entry.value:g}, simulated (PD, accuracy 1e-9) against the table:")
for j, (label, key) in enumerate((("plant alone", "mismatch_rate"), ("modelled", "modelled_rate"))):
    moved, central, expected = up[j] - table.rate, (up[j] - down[j]) / 2, predicted[key]
    print(
        f"  {label:<12} +1 %: rate {moved:+.6e} m/s, predicted {expected:+.6e} "
        f"({abs(moved / expected - 1):.2%} "
        f"apart, second order); (+1 % - -1 %) / 2: {central:+.6e} ({abs(central / expected - 1):.1e} apart)"
    )
