"""The run options of `simulate` and `animate`: the command line of a `Scenario`, and its run."""

from __future__ import annotations

import argparse
import math
import sys

from .common import CliError, check_output_file, keeps_on_interrupt, parsed, warn

MESHCAT_HELP = (
    "draw the run in Meshcat while it simulates (localhost only; the URL is printed on stderr; "
    "no real-time pacing, and the server closes when the command ends)"
)


def _parse_mismatch(text: str) -> dict:
    """'torso=1.1,femur=0.9,tibia=1.1' -> {link: factor}; each factor positive and finite."""
    usage = "use LINK=FACTOR pairs such as torso=1.1,femur=0.9,tibia=1.1"
    if not isinstance(text, str) or not text.strip():
        raise CliError(f"--mismatch is empty: {usage}")
    out = {}
    for item in text.split(","):
        if "=" not in item:
            raise CliError(f"malformed --mismatch {text!r}: {usage}")
        key, value = item.split("=", 1)
        key = key.strip()
        if key not in ("torso", "femur", "tibia"):
            raise CliError(f"--mismatch: unknown link {key!r}; valid: torso, femur, tibia")
        if key in out:
            raise CliError(f"--mismatch: {key} given twice")
        try:
            factor = float(value)
        except ValueError:
            raise CliError(f"--mismatch: {key}={value!r} is not a number") from None
        if not (math.isfinite(factor) and factor > 0):
            raise CliError(f"--mismatch {key}={value.strip()}: the factor must be a positive finite number")
        out[key] = factor
    return out


def _parse_force(text: str) -> tuple[float, float]:
    """'FX' or 'FX,FZ' in N -> (FX, FZ), both finite."""
    usage = f"malformed --force {text!r}: use FX or FX,FZ in N, e.g. -3 or -3,0"
    try:
        parts = [float(x) for x in text.split(",")]
    except (ValueError, AttributeError):
        raise CliError(usage) from None
    if len(parts) == 1:
        parts.append(0.0)
    if len(parts) != 2 or not all(math.isfinite(p) for p in parts):
        raise CliError(usage)
    return parts[0], parts[1]


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options that define a closed-loop run, a `Scenario` (shared by simulate and animate).

    Every default is None here, so that options given on the command line can override the
    fields of a `--scenario FILE`; the Scenario's own defaults apply otherwise.
    """
    from ..compliant import CompliantRabbit
    from ..plant import RabbitPlant
    from ..scenario import MAX_STEPS

    p.add_argument(
        "--scenario", metavar="FILE", help="run the scenario in this JSON file (options override it)"
    )
    p.add_argument("--save-scenario", metavar="FILE", help="write the run's scenario as JSON (then run it)")
    p.add_argument("--gait", help="a shipped gait name (see `rabbit-drake gaits`) or a gait JSON file")
    p.add_argument("--steps", type=int, help=f"number of steps to walk, 1 to {MAX_STEPS} (default 10)")
    p.add_argument(
        "--stabiliser",
        choices=["pd", "finite-time"],
        help="how the controller drives y to zero off Z: pd, or the paper's finite-time stabiliser "
        "(default pd; `reproduce` uses finite-time)",
    )
    p.add_argument(
        "--pi",
        metavar="KP,KI[,K3]",
        help="event-based PI gains of eq. (18), e.g. 5,2 (negative values as -5,2); an optional third "
        "gain K3 adds Remark 5's feedback K3 (zeta- - zeta*) of eq. (26), for unstable orbits",
    )
    p.add_argument(
        "--setpoint", help="PI set-point in m/s, or a schedule STEP:VALUE,... (default: the gait's rate)"
    )
    p.add_argument(
        "--pi-from-step", type=int, help="first step on which PI acts, >= 1 (default 1; needs --pi)"
    )
    p.add_argument(
        "--force", metavar="FX[,FZ]", help="constant external force on the hips, N (e.g. -3 or -3,0)"
    )
    p.add_argument(
        "--force-from-step", type=int, help="first step with the hip force, >= 1 (default 1; needs --force)"
    )
    p.add_argument(
        "--push",
        type=float,
        metavar="P",
        help="a horizontal push on the hips of P N s (negative: backwards), as a short force pulse",
    )
    p.add_argument(
        "--push-phase", type=float, help="phase s in (0, 1) of the step where the push starts (default 0.5)"
    )
    p.add_argument("--push-step", type=int, help="the step with the push, >= 1 (default 2)")
    p.add_argument("--push-duration", type=float, help="duration of the force pulse, s (default 0.05)")
    p.add_argument(
        "--mismatch",
        metavar="torso=X,femur=Y,tibia=Z",
        help="scale mass and inertia of the simulated robot's links; the controller keeps the design model",
    )
    p.add_argument(
        "--ground",
        choices=["rigid", "compliant"],
        help="rigid impacts (the design model, default) or compliant ground with LuGre friction",
    )
    p.add_argument(
        "--torque-limit",
        type=float,
        metavar="NM",
        help="saturate every joint torque at +-NM N m (default: none)",
    )
    p.add_argument(
        "--control-period",
        type=float,
        metavar="S",
        help="run the controller digitally every S seconds with a zero-order hold (default: continuous)",
    )
    p.add_argument(
        "--control-delay", type=int, metavar="N", help="torques applied N samples late (default 0)"
    )
    p.add_argument(
        "--encoder-resolution", type=float, metavar="RAD", help="round measured angles to multiples of RAD"
    )
    p.add_argument(
        "--sensor-noise", type=float, metavar="RAD", help="std of Gaussian noise on measured angles"
    )
    p.add_argument("--seed", type=int, help="seed of the sensor noise (default 0): same seed, same numbers")
    p.add_argument(
        "--start-zeta",
        type=float,
        help="start on S cap Z with zeta- = this times zeta* (default 1: the fixed point)",
    )
    p.add_argument(
        "--accuracy",
        type=float,
        help=f"integrator accuracy (default: on rigid ground {RabbitPlant.default_accuracy:g}, and "
        f"{RabbitPlant.finite_time_accuracy:g} with the finite-time stabiliser in continuous time, which "
        f"hold the rate to 1e-6 m/s; {CompliantRabbit.default_accuracy:g} on compliant ground)",
    )
    p.add_argument(
        "--integrator",
        choices=["rk3", "rk5", "bs3"],
        help="error-controlled integrator (default: the plant's)",
    )
    p.add_argument(
        "--progress",
        action="store_true",
        help="show a progress bar on stderr (default: when stderr is a terminal)",
    )


# The run options named after their Scenario field (--start-zeta sets start_zeta).
_SAME_NAME = (
    "gait",
    "steps",
    "stabiliser",
    "ground",
    "torque_limit",
    "control_period",
    "control_delay",
    "encoder_resolution",
    "sensor_noise",
    "seed",
    "start_zeta",
    "accuracy",
    "integrator",
    "push_phase",
    "push_step",
    "push_duration",
    "pi_from_step",
    "force_from_step",
)


def scenario_from_args(args):
    """The Scenario the run options describe (a --scenario file, overridden by options given). Every
    field is checked once, by the Scenario (`scenario.check_field`, `check_needs`), its errors in the
    words of the options (`scenario_error_text`)."""
    from ..scenario import NEEDS, Scenario, ScenarioError, check_needs
    from ..supervisor import PiGains

    base = Scenario.load(args.scenario) if args.scenario else None
    if base is None and args.gait is None:
        raise CliError("give --gait NAME (a shipped gait or a gait JSON file) or --scenario FILE")
    changes = {field: getattr(args, field) for field in _SAME_NAME if getattr(args, field) is not None}
    for option in ("--pi-from-step", "--force-from-step"):
        value = changes.get(option[2:].replace("-", "_"))
        if value is not None and value < 1:
            raise CliError(f"{option} must be >= 1 (steps count from 1), got {value}")
    if args.push is not None:
        changes["push_impulse"] = args.push
    if args.setpoint is not None:
        changes["setpoint"] = args.setpoint  # parsed by the Scenario
    if args.pi is not None:
        gains = parsed("--pi", PiGains.parse, args.pi)
        changes.update(kp=gains.Kp, ki=gains.KI, k3=gains.K3)
    if args.force is not None:
        changes["force_x"], changes["force_z"] = _parse_force(args.force)
    if args.mismatch is not None:
        factors = _parse_mismatch(args.mismatch)
        changes.update({f"mismatch_{link}": factor for link, factor in factors.items()})
    # An option given that qualifies another (--push-phase, --pi-from-step, ...) counts as set even at
    # its default: it does nothing without the other.
    qualifiers = {q for fields, *_ in NEEDS for q in fields}
    try:
        scenario = (base or Scenario(gait=args.gait)).replace(**changes)
        check_needs(scenario.to_dict(), varied=set(changes) & qualifiers)  # what --save-scenario writes loads
        return scenario
    except ScenarioError as err:
        raise CliError(scenario_error_text(err)) from None


def scenario_error_text(err) -> str:
    """A ScenarioError in the words of the run options: "scenario steps: must be in [1, 100000], got 0"
    -> "--steps must be in [1, 100000], got 0"; "scenario kp: ..." -> "--pi KP ..."; a field that does
    nothing without another -> "--push-phase needs --push P (...): without one it has nothing to place"."""
    names = list(dict.fromkeys(_SCENARIO_OPTIONS.get(f, "--" + f.replace("_", "-")) for f in err.fields))
    options = "/".join(names)
    if err.needs:
        verb = "needs" if len(names) == 1 else "need"
        without = _WITHOUT.get(err.fields[0])
        return f"{options} {verb} {_NEEDED_OPTIONS[err.needs]}" + (f": {without}" if without else "")
    if len(err.fields) == 1 and err.fields[0] in _OPTION_PARTS:
        options += " " + _OPTION_PARTS[err.fields[0]]
    # A value that does not parse reads "--setpoint: malformed set-point ...".
    return f"{options}{': ' if err.why.startswith('malformed') else ' '}{err.why}"


# The run options that set Scenario fields of another name, and the part of the option each is.
_OPTION_PARTS = {
    "kp": "KP",
    "ki": "KI",
    "k3": "K3",
    "force_x": "FX",
    "force_z": "FZ",
    "mismatch_torso": "torso",
    "mismatch_femur": "femur",
    "mismatch_tibia": "tibia",
}
_SCENARIO_OPTIONS = {
    "push_impulse": "--push",
    "kp": "--pi",
    "ki": "--pi",
    "k3": "--pi",
    "force_x": "--force",
    "force_z": "--force",
    "mismatch_torso": "--mismatch",
    "mismatch_femur": "--mismatch",
    "mismatch_tibia": "--mismatch",
}
# What the fields that do nothing without others need (`scenario.NEEDS`), as options, and what they
# lack without them.
_NEEDED_OPTIONS = {
    ("kp", "ki"): "--pi KP,KI",
    ("force_x", "force_z"): "--force FX[,FZ]",
    ("push_impulse",): "--push P (a push of P != 0 N s)",
}
_WITHOUT = {
    "pi_from_step": "without it there is nothing to start",
    "force_from_step": "without it there is nothing to start",
    "push_phase": "without one it has nothing to place",
    "push_step": "without one it has nothing to place",
    "push_duration": "without one it has nothing to place",
}


def build_run(args):
    """The Scenario of the run options, written if asked, with what to be told about it on stderr
    (`scenario.run_warnings`: set-points out of reach, gains that do not stabilise)."""
    from ..scenario import run_warnings

    scenario = scenario_from_args(args)
    if args.save_scenario:
        scenario.save(check_output_file("--save-scenario", args.save_scenario))
    for message in run_warnings(scenario):
        warn(message)
    return scenario


def run_with_progress(args, scenario, trajectory: bool = False, meshcat=None):
    """run_scenario with a progress bar on stderr when asked for or when stderr is a terminal."""
    from ..progress import ProgressBar
    from ..scenario import run_scenario

    bar = ProgressBar(scenario.steps, "steps") if args.progress or sys.stderr.isatty() else None
    saved = f"; {args.save_scenario} (the scenario) was written" if args.save_scenario else ""
    try:
        with keeps_on_interrupt(f"the run was stopped, no results written{saved}"):
            return run_scenario(
                scenario, trajectory=trajectory, progress=bar.update if bar else None, meshcat=meshcat
            )
    finally:
        if bar is not None:
            bar.close()


def live_view(args, command: str):
    """With --meshcat, a Meshcat server on localhost for the run, its URL in one line on stderr."""
    if not args.meshcat:
        return None
    from ..animation import start_meshcat

    meshcat = start_meshcat()
    print(f"rabbit-drake {command}: Meshcat live view at {meshcat.web_url()}", file=sys.stderr, flush=True)
    return meshcat


def status_line(result) -> str:
    """'walking (10 steps)' or 'stopped (hip moving backwards: ...)': the status, then why."""
    from ..reproduce import reason_detail

    return f"{result.status} ({reason_detail(result.status, result.reason)})"


def failed(result) -> int:
    """0 for a run that is a result (walking, or a fall), 1 with the message for a numerical failure."""
    if result.status != "numerical_failure":
        return 0
    print(f"rabbit-drake: error: {' '.join(result.reason.split())}", file=sys.stderr)
    return 1
