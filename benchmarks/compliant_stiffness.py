"""What holds the compliant ground's integrator steps short: the closed loop's stiffest mode, the bound
it puts on the step of each of Drake's explicit integrators, and what looser accuracy and Drake's
implicit integrators give instead (issue 9: the profile behind the compliant target).

The loop is experiment C's without PI (`wgk2003-0.30`, compliant ground, FiniteTime stabiliser).

1. Modes. At states of the first single support (from the rigid fixed point), the Jacobian of the
   whole diagram's time derivatives (central differences of `EvalTimeDerivatives`, 16 states: the
   floating plant's 7 positions and 7 velocities and the two feet's bristle frictions) and its
   eigenvalues of largest magnitude, with the state components of the stiffest mode.
2. Stability bound. For rk3, bs3 and rk5 (Drake's Butcher tableaux, the stage weights they propagate),
   the stability function R(z) = 1 + z b' (I - z A)^-1 1 and the largest h with |R(h lambda)| <= 1 on
   the ray of the stiffest eigenvalue: no step longer than that stays stable, whatever the accuracy.
3. Explicit integrators by accuracy. `walk` for --steps steps at accuracies 1e-4 to 1e-2: derivative
   evaluations per simulated second, the median integrator step, CPU speed, and the largest
   |rate - reference| over the steps, the reference being rk5 at 1e-7. Stability-limited steps do
   not grow with the accuracy, so the evaluations do not fall.
4. Drake's implicit integrators (not offered by `walk`: its error-controlled explicit ones are what it
   supports) on the same diagram from the same state for --seconds of simulated time, through one
   touchdown, with a bare Simulator: CPU speed, evaluations (their Jacobians by forward differences,
   the default for a System without AutoDiffXd), and the hip's forward position at the end against
   rk5 at 1e-7 run the same way.

5. With --bristles: softer bristles, sigma0 halved (with sigma1 scaled by 1/sqrt(2), so the mode
   keeps its damping ratio and |lambda| falls by sqrt(2)), and sigma0 alone halved, against the
   default, on 25-step walks: evaluations per simulated second, CPU speed and the steady rate (mean
   of the last 5 steps): what the contact parameters would give (they are the model's, see
   `contact.GroundContactParams`; the issue asks for the same rate within 1e-3).

CPU time (time.process_time); this machine is shared, so compare the lines of one run.

python benchmarks/compliant_stiffness.py [--steps 3] [--seconds 1.2] [--bristles] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.compliant import CompliantRabbit
from rabbit_drake.contact import GroundContactParams
from rabbit_drake.controller import FiniteTime
from rabbit_drake.gaits import load_gait
from rabbit_drake.simulation import make_simulator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluation_floor import fixed_point_context  # noqa: E402

GAIT = "wgk2003-0.30"
STANCE_TIMES = (0.3, 0.5)  # s from the fixed point: single support (the first touchdown is at 0.86 s)
REFERENCE = ("rk5", 1e-7)
EXPLICIT = (("rk5", 1e-4), ("rk5", 1e-3), ("rk5", 1e-2), ("bs3", 1e-4), ("bs3", 1e-3), ("bs3", 1e-2))
IMPLICIT = (
    ("implicit_euler", 1e-3),
    ("velocity_implicit_euler", 1e-3),
    ("radau1", 1e-3),
    ("radau3", 1e-3),
    ("radau3", 1e-4),
)

# Butcher tableaux (A, b) of Drake's explicit integrators, b the weights of the solution they
# propagate (drake/systems/analysis/*_integrator.cc).
TABLEAUX = {
    "rk3": ([[0, 0, 0], [1 / 2, 0, 0], [-1, 2, 0]], [1 / 6, 2 / 3, 1 / 6]),
    "bs3": ([[0, 0, 0], [1 / 2, 0, 0], [0, 3 / 4, 0]], [2 / 9, 1 / 3, 4 / 9]),
    "rk5": (
        [
            [0, 0, 0, 0, 0, 0],
            [1 / 5, 0, 0, 0, 0, 0],
            [3 / 40, 9 / 40, 0, 0, 0, 0],
            [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
            [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
            [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
        ],
        [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
    ),
}


def loop(contact: GroundContactParams | None = None):
    gait = load_gait(GAIT)
    plant = None if contact is None else CompliantRabbit(gait.params, contact)
    return build_closed_loop(gait, ground="compliant", stabiliser=FiniteTime(), plant=plant)


def state_names(closed) -> list[str]:
    plant = closed.plant.dynamics.plant
    joints = [plant.get_joint(j) for j in plant.GetJointIndices() if plant.get_joint(j).num_positions()]
    positions = [j.name() for j in sorted(joints, key=lambda j: j.position_start())]
    return positions + [f"{n}'" for n in positions] + ["bristle leg 0", "bristle leg 1"]


def jacobian(closed, context) -> np.ndarray:
    """d xdot / d x of the whole diagram at the context's state, by central differences."""
    probe = context.Clone()
    x0 = probe.get_continuous_state_vector().CopyToVector()

    def f(x):
        probe.SetContinuousState(x)  # notifies the state's dependents (a kept mutable reference would not)
        return closed.diagram.EvalTimeDerivatives(probe).CopyToVector()

    J = np.zeros((x0.size, x0.size))
    for i in range(x0.size):
        h = 1e-7 * max(1.0, abs(x0[i]))
        e = np.zeros(x0.size)
        e[i] = h
        J[:, i] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    return J


def stiffest_modes(count: int = 3) -> list[dict]:
    closed = loop()
    names = state_names(closed)
    simulator = make_simulator(closed.diagram, fixed_point_context(closed), accuracy=1e-6, integrator="rk5")
    rows = []
    for t in STANCE_TIMES:
        simulator.AdvanceTo(t)
        values, vectors = np.linalg.eig(jacobian(closed, simulator.get_context()))
        order = np.argsort(-np.abs(values))
        top = vectors[:, order[0]]
        weight = np.abs(top) / np.abs(top).max()
        rows.append(
            {
                "t": t,
                # One of each complex pair.
                "eigenvalues": [complex(values[k]) for k in order if values[k].imag >= 0][:count],
                "stiffest_components": {names[i]: float(weight[i]) for i in np.argsort(-weight)[:4]},
            }
        )
    return rows


def stability_function(name: str, z: complex) -> complex:
    """R(z) = 1 + z b' (I - z A)^-1 1 of the integrator's tableau."""
    A, b = (np.array(m, dtype=float) for m in TABLEAUX[name])
    return 1 + z * b @ np.linalg.solve(np.eye(len(b)) - z * A, np.ones(len(b)))


def stable_step(name: str, eigenvalue: complex) -> float:
    """The largest h (s) with |R(h lambda)| <= 1 from h = 0 on: the first crossing, bisected (infinity
    when there is none within 1 s)."""
    h, dh = 0.0, 1e-5
    while abs(stability_function(name, (h + dh) * eigenvalue)) <= 1:
        h += dh
        if h > 1.0:
            return float("inf")
    lo, hi = h, h + dh
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if abs(stability_function(name, mid * eigenvalue)) <= 1 else (lo, mid)
    return lo


def timed_walk(
    steps: int, integrator: str | None = None, accuracy: float | None = None, contact=None
) -> dict:
    """One `walk` of the loop (at walk's defaults where None), timed, with its rates."""
    closed = loop(contact)
    start = time.process_time()
    result = walk(closed, steps, integrator=integrator, accuracy=accuracy)
    cpu = time.process_time() - start
    contact = closed.plant.contact_params
    return {
        "integrator": result.stats["integrator"],
        "accuracy": result.stats["accuracy"],
        "sigma0": contact.sigma0,
        "sigma1": contact.sigma1,
        "status": result.status,
        "sim_per_cpu": result.duration / cpu,
        "evaluations_per_second": result.stats["derivative_evaluations"] / result.duration,
        "median_step_ms": 1e3 * float(np.median(np.diff(result.logs["state"][0]))),
        "rates": result.rates().tolist(),
        "steady_rate": result.steady_rate() if len(result.steps) >= 5 else None,  # mean of the last 5
    }


def hip_x(closed, context) -> float:
    """The hip's forward position in the world (the estimator's hip of the plant state)."""
    estimator = closed.plant.estimator
    x = closed.plant.plant_state(closed.plant.GetMyContextFromRoot(context))
    return float(estimator.hip(x)[0][0])


def bare_run(integrator: str, accuracy: float, seconds: float) -> dict:
    """The diagram from the fixed point for `seconds`, on a Simulator with Drake's named integrator."""
    closed = loop()
    context = fixed_point_context(closed)
    simulator = Simulator(closed.diagram, context)
    context.SetAccuracy(1e-6)  # witnesses isolate to 1e-8 s, as in the package's runs
    ResetIntegratorFromFlags(simulator, {"rk5": "runge_kutta5"}.get(integrator, integrator), 0.02)
    simulator.Initialize()
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    start = time.process_time()
    simulator.AdvanceTo(seconds)
    cpu = time.process_time() - start
    integ = simulator.get_integrator()
    return {
        "integrator": integrator,
        "accuracy": accuracy,
        "sim_per_cpu": seconds / cpu,
        "evaluations": integ.get_num_derivative_evaluations(),
        "steps": integ.get_num_steps_taken(),
        "hip_x": hip_x(closed, simulator.get_context()),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3, help="steps of each explicit run (>= 1)")
    parser.add_argument(
        "--seconds", type=float, default=1.2, help="simulated time of each implicit run (s, > 0.9)"
    )
    parser.add_argument("--bristles", action="store_true", help="also the softer-bristle walks (25 steps)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    if not args.seconds > 0.9:
        parser.error(f"--seconds must exceed 0.9 (the first touchdown is at 0.86 s), got {args.seconds}")

    modes = stiffest_modes()
    stiffest = modes[0]["eigenvalues"][0]
    bounds = {name: stable_step(name, stiffest) for name in TABLEAUX}
    reference = timed_walk(args.steps, *REFERENCE)
    explicit = [timed_walk(args.steps, name, accuracy) for name, accuracy in EXPLICIT]
    for run in explicit:
        n = min(len(run["rates"]), len(reference["rates"]))
        run["max_rate_error"] = float(np.max(np.abs(np.subtract(run["rates"][:n], reference["rates"][:n]))))
    bare_reference = bare_run(*REFERENCE, args.seconds)
    implicit = [bare_run(name, accuracy, args.seconds) for name, accuracy in (EXPLICIT[0], *IMPLICIT)]
    for run in implicit:
        run["hip_x_error_mm"] = 1e3 * abs(run["hip_x"] - bare_reference["hip_x"])
    bristles = []
    if args.bristles:
        default = GroundContactParams()
        bristles = [
            timed_walk(25, contact=c)
            for c in (
                default,
                GroundContactParams(sigma0=default.sigma0 / 2, sigma1=default.sigma1 / np.sqrt(2)),
                GroundContactParams(sigma0=default.sigma0 / 2),
            )
        ]

    if args.json:
        print(
            json.dumps(
                {
                    "gait": GAIT,
                    "modes": [
                        {**m, "eigenvalues": [[e.real, e.imag] for e in m["eigenvalues"]]} for m in modes
                    ],
                    "stable_step_s": bounds,
                    "explicit": explicit,
                    "implicit": implicit,
                    "bristles": bristles,
                },
                indent=2,
            )
        )
        return

    print(f"compliant ground, {GAIT}, FiniteTime, no PI (experiment C's loop)")
    for m in modes:
        values = ", ".join(f"{e.real:.0f}{e.imag:+.0f}j" for e in m["eigenvalues"])
        parts = ", ".join(f"{k} {w:.2f}" for k, w in m["stiffest_components"].items())
        print(f"  t = {m['t']:.1f} s: largest eigenvalues {values} 1/s; stiffest mode: {parts}")
    print(
        f"stiffest |lambda| = {abs(stiffest):.0f} 1/s: stable steps at most "
        + ", ".join(f"{name} {1e3 * h:.2f} ms" for name, h in bounds.items())
    )
    print(f"\nwalk, {args.steps} steps; rate error against {REFERENCE[0]} at {REFERENCE[1]:g}")
    print(
        f"{'integrator':<11}{'accuracy':>9}{'sim/cpu':>9}{'evals/sim s':>12}{'median step ms':>15}"
        f"{'max |rate - ref|':>17}"
    )
    for r in explicit:
        print(
            f"{r['integrator']:<11}{r['accuracy']:>9.0e}{r['sim_per_cpu']:>9.2f}{r['evaluations_per_second']:>12.0f}"
            f"{r['median_step_ms']:>15.2f}{r['max_rate_error']:>17.1e}"
        )
    print(
        f"\nbare Simulator, {args.seconds:g} s from the fixed point; hip position against "
        f"{REFERENCE[0]} at {REFERENCE[1]:g}"
    )
    print(
        f"{'integrator':<25}{'accuracy':>9}{'sim/cpu':>9}{'evaluations':>12}{'steps':>7}"
        f"{'|hip x - ref| mm':>18}"
    )
    for r in implicit:
        print(
            f"{r['integrator']:<25}{r['accuracy']:>9.0e}{r['sim_per_cpu']:>9.2f}{r['evaluations']:>12d}"
            f"{r['steps']:>7d}{r['hip_x_error_mm']:>18.3f}"
        )
    if bristles:
        print("\nsofter bristles, walk of 25 steps at the defaults (rk5, 1e-4)")
        print(
            f"{'sigma0 /m':>10}{'sigma1 s/m':>11}{'sim/cpu':>9}{'evals/sim s':>12}{'steady m/s':>12}"
            f"{'- default':>11}"
        )
        for r in bristles:
            print(
                f"{r['sigma0']:>10.0f}{r['sigma1']:>11.2f}{r['sim_per_cpu']:>9.2f}{r['evaluations_per_second']:>12.0f}"
                f"{r['steady_rate']:>12.5f}{r['steady_rate'] - bristles[0]['steady_rate']:>+11.1e}"
            )


if __name__ == "__main__":
    sys.exit(main())
