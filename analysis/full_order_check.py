"""Theorem 2: delta_zero^2 is a Floquet multiplier of the full-order Poincare map on S, the rest near 0.

PD: the exact Jacobian (variational equations, `floquet`) beside central differences; the finite-time
stabiliser has no exact one (its feedback is not differentiable on Z), so central differences only.
"""

import sys

import numpy as np

from rabbit_drake import FiniteTime, load_gait
from rabbit_drake.floquet import floquet_multipliers
from rabbit_drake.step_map import FullModelSettings, full_order_jacobian, linearise, sorted_eigenvalues

name = sys.argv[1] if len(sys.argv) > 1 else "wgk2003-0.50"
gait = load_gait(name)
d2 = linearise(gait).delta_zero_sq
print(f"{name}: delta_zero^2 = {d2:.10f}")
exact = floquet_multipliers(gait)
rows = [("PD, exact", exact.multipliers)]
rows.append(("PD, fd", sorted_eigenvalues(full_order_jacobian(gait))))
rows.append(
    ("finite-time, fd", sorted_eigenvalues(full_order_jacobian(gait, FullModelSettings(FiniteTime()))))
)
for label, eig in rows:
    print(f"  {label:<16} |multipliers| " + " ".join(f"{abs(e):.2e}" for e in eig))
    print(f"  {'':<16} largest {np.abs(eig[0]):.10f}, {abs(eig[0] - d2):.1e} from delta_zero^2")
