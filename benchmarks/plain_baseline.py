"""What a user writes WITHOUT rabbit-drake: RABBIT's HZD walking as one plain scipy script.

The five-link model from the reference notes (sections 1-3, parameter set wgk2003) derived with
sympy by Lagrange's equations and lambdified; the rigid impact on the extended 7-DOF model; the
same HZD controller as the package (computed torque on Bezier virtual constraints, PD or
finite-time stabiliser, section 4); `solve_ivp` DOP853 with heel strike as a terminal event. The
model and simulation code use numpy, scipy and sympy only; the gait (alpha, theta+, theta-) is
read from the package's shipped JSON file. The driver at the end takes the start state from the
package's zero dynamics and checks D and G against the package (the only uses of rabbit_drake).

python benchmarks/plain_baseline.py --rtol 1e-6 --steps 10 --stabiliser pd
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from math import comb
from pathlib import Path

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

GAIT_FILE = Path(__file__).resolve().parents[1] / "rabbit_drake" / "data" / "gaits" / "wgk2003-0.50.json"
# wgk2003 (reference notes, section 2): torso, femur, tibia; CoM from hip, hip, knee.
M_T, M_F, M_TIB = 20.0, 6.8, 3.2
I_T, I_F, I_TIB = 2.22, 1.08, 0.93
L_F, L_TIB = 0.4, 0.4
C_T, C_F, C_TIB = 0.2, 0.163, 0.128
GRAVITY = 9.81
B = np.vstack([np.eye(4), np.zeros((1, 4))])  # torques on q31, q32, q41, q42
c = np.array([-1.0, 0.0, -0.5, 0.0, -1.0])  # theta = c q
R = np.eye(5)[[1, 0, 3, 2, 4]]  # relabelling at impact: swap the legs


@functools.lru_cache(maxsize=1)
def derive():
    """Lambdified (D, C q', G)(q, q'), swing foot (p2h, p2v)(q) and (D_e, E2)(q) of the 7-DOF model."""
    q = sp.Matrix(sp.symbols("q31 q32 q41 q42 q1"))
    qd = sp.Matrix(sp.symbols("dq31 dq32 dq41 dq42 dq1"))
    p = sp.Matrix(sp.symbols("px pz"))  # stance-foot position (extended model)
    q31, q32, q41, q42, q1 = q
    leg = lambda a: sp.Matrix([sp.sin(a), -sp.cos(a)])  # noqa: E731 - a leg link points down
    a1, a2, a3, a4 = q31 + q1, q32 + q1, q31 + q41 + q1, q32 + q42 + q1  # absolute link angles
    knee1 = p - L_TIB * leg(a3)
    hip = knee1 - L_F * leg(a1)
    knee2 = hip + L_F * leg(a2)
    foot2 = knee2 + L_TIB * leg(a4)
    links = [  # (mass, inertia, CoM, absolute angle)
        (M_TIB, I_TIB, knee1 + C_TIB * leg(a3), a3),
        (M_F, I_F, hip + C_F * leg(a1), a1),
        (M_T, I_T, hip + C_T * sp.Matrix([-sp.sin(q1), sp.cos(q1)]), q1),
        (M_F, I_F, hip + C_F * leg(a2), a2),
        (M_TIB, I_TIB, knee2 + C_TIB * leg(a4), a4),
    ]

    def mass_matrix(coords):
        D = sp.zeros(len(coords), len(coords))
        for m, inertia, com, angle in links:
            Jv, Jw = com.jacobian(coords), sp.Matrix([angle]).jacobian(coords)
            D += m * Jv.T * Jv + inertia * Jw.T * Jw
        return D

    at_origin = {p[0]: 0, p[1]: 0}
    D = mass_matrix(q).subs(at_origin)
    V = sum(m * GRAVITY * com[1] for m, _, com, _ in links)
    G = sp.Matrix([V]).jacobian(q).T.subs(at_origin)
    # Lagrange: d/dt dT/dq' - dT/dq = D q'' + (dD/dt) q' - 1/2 d(q'^T D q')/dq, T = 1/2 q'^T D q'.
    Ddot = sum((D.diff(qi) * dqi for qi, dqi in zip(q, qd)), sp.zeros(5, 5))
    Cqd = Ddot * qd - (qd.T * D * qd).jacobian(q).T / 2
    qe = sp.Matrix([*q, *p])
    De, E2 = mass_matrix(qe), foot2.jacobian(qe)
    f = functools.partial(sp.lambdify, modules="numpy", cse=True)
    return {
        "dynamics": f([q, qd], [D, Cqd, G]),
        "swing_foot": f([q], foot2.subs(at_origin)),
        "extended": f([q], [De, E2]),
    }


def load_gait(path: Path = GAIT_FILE):
    data = json.loads(Path(path).read_text())
    return np.array(data["alpha"]), float(data["theta_plus"]), float(data["theta_minus"])


def bezier(alpha: np.ndarray):
    """s -> (hd(s), dhd/ds, d2hd/ds2) of the Bezier polynomials with coefficients alpha (4 x M+1)."""
    M = alpha.shape[1] - 1
    coeffs = [(n, np.array([comb(n, k) for k in range(n + 1)]), np.arange(n + 1)) for n in (M, M - 1, M - 2)]
    rows = (alpha, M * np.diff(alpha, 1, axis=1), M * (M - 1) * np.diff(alpha, 2, axis=1))

    def curves(s: float):
        return tuple(a @ (binom * s**k * (1 - s) ** (n - k)) for a, (n, binom, k) in zip(rows, coeffs))

    return curves


def pd(y, ydot, kp=400.0, kd=40.0):
    return -kp * y - kd * ydot


def finite_time(y, ydot, a=0.9, eps=0.1):
    """Bhat-Bernstein: v = psi(y, eps y') / eps^2."""
    x1, x2 = y, eps * ydot
    phi = x1 + np.sign(x2) * np.abs(x2) ** (2 - a) / (2 - a)
    return (-np.sign(x2) * np.abs(x2) ** a - np.sign(phi) * np.abs(phi) ** (a / (2 - a))) / eps**2


def closed_loop(gait, stabiliser):
    """x' = f(t, x) of single support under u = (J_y D^-1 B)^-1 (v - Lf2h)."""
    alpha, theta_plus, theta_minus = gait
    dth = theta_minus - theta_plus
    dynamics, hd = derive()["dynamics"], bezier(alpha)

    def f(t, x):
        q, qd = x[:5], x[5:]
        D, Cqd, G = dynamics(q, qd)
        X = np.linalg.solve(D, np.column_stack([B, (Cqd + G)[:, 0]]))  # D^-1 [B, C q' + G]
        b, db, d2b = hd((c @ q - theta_plus) / dth)
        dhd, theta_dot = db / dth, c @ qd
        JyX = X[:4] - np.outer(dhd, c @ X)  # J_y D^-1 [B, C q' + G], J_y = H0 - dhd/dtheta c
        v = stabiliser(q[:4] - b, qd[:4] - dhd * theta_dot)
        u = np.linalg.solve(JyX[:, :4], v + JyX[:, 4] + d2b * (theta_dot / dth) ** 2)
        return np.concatenate([qd, X[:, :4] @ u - X[:, 4]])

    return f


def heel_strike(t, x):
    """p2v, once the swing foot is ahead of the stance foot (1 before)."""
    p2h, p2v = derive()["swing_foot"](x[:5])[:, 0]
    return p2v if p2h > 0 else 1.0


heel_strike.terminal, heel_strike.direction = True, -1


def impact(q, qd):
    """[D_e -E2'; E2 0] [qe'+; F] = [D_e qe'-; 0], then relabel: (R q-, R qe'+[:5])."""
    De, E2 = derive()["extended"](q)
    A = np.block([[De, -E2.T], [E2, np.zeros((2, 2))]])
    sol = np.linalg.solve(A, np.concatenate([De @ np.concatenate([qd, [0.0, 0.0]]), [0.0, 0.0]]))
    return R @ q, R @ sol[:5]


def walk(q0, qd0, steps: int, rtol: float, stabiliser=pd, gait=None, max_step_time: float = 2.0) -> dict:
    """Walk `steps` steps from (q0, q0') just after an impact: per-step rates, nfev, wall and CPU s."""
    f = closed_loop(gait if gait is not None else load_gait(), stabiliser)
    wall, cpu = time.perf_counter(), time.process_time()
    x, t, rates, nfev = np.concatenate([q0, qd0]), 0.0, [], 0
    for k in range(steps):
        sol = solve_ivp(f, (t, t + max_step_time), x, "DOP853", rtol=rtol, atol=rtol, events=heel_strike)
        nfev += sol.nfev
        if sol.status != 1:
            raise RuntimeError(f"step {k + 1}: no heel strike within {max_step_time} s ({sol.message})")
        te, xe = sol.t_events[0][0], sol.y_events[0][0]
        rates.append(derive()["swing_foot"](xe[:5])[0, 0] / (te - t))  # step length / step time
        x, t = np.concatenate(impact(xe[:5], xe[5:])), te
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"rates": rates, "nfev": nfev, "sim_time": t, "wall": wall, "cpu": cpu}


# --------------------------------------------------------------------------------------------
# Driver: the package gives the start state (its fixed point) and the reference for the check.
def start_state():
    """(q+, q'+) on the gait's periodic orbit and the HZD rate, from the package's zero dynamics."""
    from rabbit_drake.gaits import load_gait as package_gait
    from rabbit_drake.zero_dynamics import ZeroDynamics

    zd = ZeroDynamics.of(package_gait("wgk2003-0.50"))
    return *zd.post_impact_state(zd.zeta_star), float(zd.rate(zd.zeta_star))


def check_against_package(samples: int = 20, seed: int = 0) -> dict:
    """Largest differences to the package's model at random q, q': D, G, C q' + G and the impact."""
    from rabbit_drake.impact import rigid_impact
    from rabbit_drake.model import RabbitModel
    from rabbit_drake.params import RabbitParams

    model, rng, worst = RabbitModel(RabbitParams.wgk2003()), np.random.default_rng(seed), {}
    for _ in range(samples):
        q, qd = rng.uniform(-1, 1, 5), rng.uniform(-3, 3, 5)
        D, Cqd, G = derive()["dynamics"](q, qd)
        D_pkg, h_pkg = model.dynamics_terms(q, qd)
        ours, theirs = impact(q, qd), rigid_impact(model, q, qd)
        for name, err in (
            ("D", D - model.mass_matrix(q)),
            ("G", G[:, 0] - model.gravity(q)),
            ("C q' + G", (Cqd + G)[:, 0] - h_pkg),
            ("swing foot", derive()["swing_foot"](q)[:, 0] - model.swing_foot_position(q)),
            ("impact q'+", ours[1] - theirs.v_plus),
        ):
            worst[name] = max(worst.get(name, 0.0), float(np.abs(err).max()))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtol", type=float, default=1e-6, help="solve_ivp rtol (and atol)")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--stabiliser", choices=("pd", "finite-time"), default="pd")
    args = parser.parse_args()
    started = time.perf_counter()
    derive()
    print(f"sympy derivation and lambdify: {time.perf_counter() - started:.1f} s")
    print("max |baseline - package|:", {k: f"{v:.1e}" for k, v in check_against_package().items()})
    q0, qd0, hzd = start_state()
    run = walk(q0, qd0, args.steps, args.rtol, pd if args.stabiliser == "pd" else finite_time)
    print(
        f"{args.steps} steps, {run['sim_time']:.3f} s simulated in {run['wall']:.3f} s wall "
        f"({run['sim_time'] / run['wall']:.1f}x), {run['nfev'] / args.steps:.0f} evaluations per step, "
        f"max |rate - HZD| = {max(abs(r - hzd) for r in run['rates']):.1e} m/s"
    )


if __name__ == "__main__":
    main()
