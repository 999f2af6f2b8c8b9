"""Beyond the paper: which speeds event-based PI can hold from one gait, and what sets the edges.

For w along delta_alpha (eq. 12) the zero dynamics give the fixed point's rate eta*(w) while the
orbit stays admissible (torque, friction, normal force, swing foot, impact); the linearised step
map (eqs. 15-16) at each w then says whether the PI gains still stabilise it (eq. 19). Near the low
edge zeta+ is close to max V_zero and 1/theta' peaks sharply, so the linearisation takes a fine
quadrature there (NODES; 32 nodes put the rate at the edge at 0.156 m/s, 30 % high).
"""

import sys

import numpy as np

from rabbit_drake import load_gait
from rabbit_drake.speed_band import speed_band
from rabbit_drake.step_map import linearise, spectral_radius

NODES = 1024

name = sys.argv[1] if len(sys.argv) > 1 else "wgk2003-0.50"
kp, ki = (float(x) for x in (sys.argv[2].split(",") if len(sys.argv) > 2 else (5, 2)))
gait = load_gait(name)
band = speed_band(gait)
span = f"[{band.w_low:.4f}, {band.w_high:.4f}] rad"
print(f"{name}: orbits for w in {span} walk at {band.rate_low:.4f}-{band.rate_high:.4f} m/s")
print(f"  low edge: {band.limit_low}; high edge: {band.limit_high}")
print(f"{'w':>8}{'rate m/s':>10}{'b1':>10}{'a21':>10}{'b2':>9}{'radius':>9}  (Kp = {kp:g}, KI = {ki:g})")
for w in np.linspace(band.w_low, band.w_high, 12):
    lin = linearise(gait.at(float(w)), nodes=NODES)
    radius = spectral_radius(lin, kp, ki)
    print(
        f"{w:>8.3f}{lin.rate_star:>10.4f}{lin.b1:>10.3f}{lin.a21:>10.2e}{lin.b2:>9.4f}{radius:>9.3f}"
        + ("  the gains do not stabilise it" if radius >= 1 else "")
    )
