"""Command-line interface: `rabbit-drake gaits|design|simulate|...`."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import re
import sys
import tempfile
import warnings
from pathlib import Path

from .files import Interrupted, sigint_held
from .params import RABBIT_FRICTION, RabbitParams

# Only the standard library and these light modules load before `main` runs: the rest (numpy, pydrake)
# is imported by the commands, inside main's handling of Ctrl-C.


class CliError(Exception):
    """A user mistake, reported as one line without a traceback."""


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


def _parse_from_step(option: str, value: int | None, needs: str, given: bool) -> int:
    """A `--X-from-step` value: an integer >= 1, and only together with the option it qualifies."""
    if value is None:
        return 1
    if not given:
        raise CliError(f"{option} needs {needs}: without it there is nothing to start")
    if value < 1:
        raise CliError(f"{option} must be >= 1 (steps count from 1), got {value}")
    return value


# A value such as -3,0 or -5,2 or -.5: argparse takes a word starting with "-" for an option
# unless it is a plain negative number, so `--force -3,0` would fail with "expected one argument".
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


def join_negative_values(argv: list[str]) -> list[str]:
    """`--opt -3,0` -> `--opt=-3,0` for every long option followed by a negative value.

    No option of rabbit-drake starts with "-" followed by a digit, so such a word is always a value.
    Words after a lone `--` are left alone.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        word = argv[i]
        if word == "--":
            out += argv[i:]
            break
        if (
            word.startswith("--")
            and "=" not in word
            and i + 1 < len(argv)
            and _NEGATIVE_VALUE.match(argv[i + 1])
        ):
            out.append(f"{word}={argv[i + 1]}")
            i += 2
            continue
        out.append(word)
        i += 1
    return out


def check_output_file(option: str, path) -> Path:
    """Fail now, naming `option`, if `path` cannot be written as a file (before any long work)."""
    p = Path(path)
    if p.is_dir():
        raise CliError(f"{option} {p} is a directory; give a file name")
    parent = p.parent
    if parent.exists() and not parent.is_dir():
        raise CliError(f"{option} {p}: {parent} is not a directory")
    if not parent.is_dir():
        raise CliError(f"{option} {p}: directory {parent} does not exist")
    try:
        if p.exists():
            with p.open("a"):
                pass
        else:
            fd, probe = tempfile.mkstemp(dir=parent, prefix=".rabbit-drake-")
            os.close(fd)
            os.unlink(probe)
    except OSError as err:
        raise CliError(f"{option} {p}: cannot write there ({err.strerror})") from None
    return p


def check_output_dir(option: str, path) -> Path:
    """Create `path` if needed and fail now, naming `option`, if files cannot be written in it."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CliError(f"{option} {p} exists and is not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".rabbit-drake-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise CliError(f"{option} {p}: cannot write there ({err.strerror})") from None
    return p


def _parsed(option: str, parse, text: str | None):
    """parse(text), with a ValueError reported as an error of `option`; None stays None."""
    if text is None:
        return None
    try:
        return parse(text)
    except ValueError as err:
        raise CliError(f"{option}: {err}") from None


@contextlib.contextmanager
def keeps_on_interrupt(kept: str):
    """A Ctrl-C in the block ends the command saying `kept` (what it leaves written, in words),
    unless a deeper part already said (`files.Interrupted`)."""
    try:
        yield
    except Interrupted:
        raise
    except KeyboardInterrupt:
        raise Interrupted(kept) from None


def warn(message: str) -> None:
    print(f"rabbit-drake: warning: {message}", file=sys.stderr)


@contextlib.contextmanager
def _relay_warnings():
    """Python warnings raised in the block, each passed to `warn` (stderr) in order when it ends."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        warn(str(w.message))


JSON_HELP = "print the result as JSON on stdout instead of a table"


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options that define a closed-loop run, a `Scenario` (shared by simulate and animate).

    Every default is None here, so that options given on the command line can override the
    fields of a `--scenario FILE`; the Scenario's own defaults apply otherwise.
    """
    from .compliant import CompliantRabbit
    from .plant import RabbitPlant
    from .scenario import MAX_STEPS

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


def scenario_from_args(args):
    """The Scenario the run options describe (a --scenario file, overridden by options given)."""
    from .scenario import Scenario, ScenarioError, check_needs
    from .supervisor import PiGains, SetpointSchedule

    base = Scenario.load(args.scenario) if args.scenario else None
    if base is None and args.gait is None:
        raise CliError("give --gait NAME (a shipped gait or a gait JSON file) or --scenario FILE")
    changes = {}
    # The options named after their Scenario field (--start-zeta sets start_zeta).
    for field in (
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
    ):
        value = getattr(args, field)
        if value is not None:
            changes[field] = value
    if args.push is not None:
        changes["push_impulse"] = args.push
    force = _parse_force(args.force) if args.force is not None else None
    # What the run will have: the options', else the --scenario file's (a zero force or push is none).
    pi_given = args.pi is not None or (base is not None and base.has_pi)
    if force is None:
        force = (base.force_x, base.force_z) if base is not None else (0.0, 0.0)
    force_given = any(force)
    push_given = bool(args.push if args.push is not None else base.push_impulse if base is not None else 0)
    for option, value in (
        ("--push-phase", args.push_phase),
        ("--push-step", args.push_step),
        ("--push-duration", args.push_duration),
    ):
        if value is not None and not push_given:
            raise CliError(
                f"{option} needs --push P (a push of P != 0 N s): without one it has nothing to place"
            )
    if args.pi_from_step is not None:
        changes["pi_from_step"] = _parse_from_step(
            "--pi-from-step", args.pi_from_step, "--pi KP,KI", pi_given
        )
    if args.force_from_step is not None:
        changes["force_from_step"] = _parse_from_step(
            "--force-from-step", args.force_from_step, "--force FX[,FZ]", force_given
        )
    if args.setpoint is not None:
        if not pi_given:
            raise CliError("--setpoint needs --pi KP,KI")
        _parsed("--setpoint", SetpointSchedule.parse, args.setpoint)
        changes["setpoint"] = args.setpoint
    if args.pi is not None:
        gains = _parsed("--pi", PiGains.parse, args.pi)
        changes.update(kp=gains.Kp, ki=gains.KI, k3=gains.K3)
    if args.force is not None:
        changes["force_x"], changes["force_z"] = force
    if args.mismatch is not None:
        factors = _parse_mismatch(args.mismatch)
        changes.update({f"mismatch_{link}": factor for link, factor in factors.items()})
    try:
        scenario = (base or Scenario(gait=args.gait)).replace(**changes)
        check_needs(scenario.to_dict())  # what --save-scenario writes must load again
        return scenario
    except ScenarioError as err:
        raise CliError(scenario_error_text(err)) from None


def scenario_error_text(err) -> str:
    """A ScenarioError in the words of the run options: "scenario steps: must be in [1, 100000], got 0"
    -> "--steps must be in [1, 100000], got 0"; "scenario kp: ..." -> "--pi KP ..."."""
    options = "/".join(
        dict.fromkeys(_SCENARIO_OPTIONS.get(f, "--" + f.replace("_", "-")) for f in err.fields)
    )
    if len(err.fields) == 1 and err.fields[0] in _OPTION_PARTS:
        options += " " + _OPTION_PARTS[err.fields[0]]
    return f"{options} {err.why}"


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


def build_run(args):
    """The Scenario of the run options, written if asked, with the CLI's warnings on stderr."""
    from .step_map import check_gains, linearise
    from .supervisor import PiGains, SetpointSchedule

    scenario = scenario_from_args(args)
    if args.save_scenario:
        scenario.save(check_output_file("--save-scenario", args.save_scenario))
    from .gaits import load_gait

    gait = load_gait(scenario.gait)
    if scenario.has_pi:
        if scenario.setpoint is not None:
            _warn_unreachable_setpoints(gait, SetpointSchedule.parse(scenario.setpoint))
        with _relay_warnings():
            check_gains(linearise(gait), PiGains(scenario.kp, scenario.ki, scenario.k3))
    return scenario


def run_with_progress(args, scenario, trajectory: bool = False, meshcat=None):
    """run_scenario with a progress bar on stderr when asked for or when stderr is a terminal."""
    from .progress import ProgressBar
    from .scenario import run_scenario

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


def _warn_unreachable_setpoints(gait, schedule) -> None:
    """A warning for each set-point outside the gait's predicted speed band (`speed_band.speed_band`)."""
    from .speed_band import speed_band

    try:
        band = speed_band(gait)
        span = (
            f"the periodic orbits that w can move this gait to walk at {band.rate_low:.3f} to "
            f"{band.rate_high:.3f} m/s (below: {band.limit_low}; above: {band.limit_high})"
        )
    except ValueError as err:
        band, span = None, str(err)
    for step, value in schedule.changes:
        if band is None or not (band.rate_low - 1e-9 <= value <= band.rate_high + 1e-9):
            warn(
                f"set-point {value:g} m/s (from step {step}) is out of reach: {span}; the robot cannot "
                "settle there and will slow to a stop, fall or the run will fail"
            )


def resolve_params(text: str) -> RabbitParams:
    """--params: a parameter-set name or a parameter file (.json or .urdf); file warnings go to stderr."""
    with _relay_warnings():
        params = RabbitParams.named_or_file(text)
    return params


def cmd_urdf(args) -> int:
    from .urdf import to_urdf

    sys.stdout.write(to_urdf(resolve_params(args.params)))
    return 0


def cmd_plot(args) -> int:
    from . import gait_figures
    from .gaits import load_gait

    gait = load_gait(args.gait)
    options = {
        "--mu": ("friction_coefficient", args.mu, gait_figures.FRICTION_COEFFICIENT),
        "--torque-limit": ("torque_limit", args.torque_limit, gait_figures.TORQUE_LIMIT),
    }
    settings = {}
    for option, (key, value, default) in options.items():
        value = default if value is None else value
        if not (math.isfinite(value) and value > 0):
            raise CliError(f"{option} must be a positive number, got {value}")
        settings[key] = value
    nodes = gait_figures.PLOT_NODES if args.nodes is None else args.nodes
    if not 16 <= nodes <= 512:
        raise CliError(f"--nodes must be in [16, 512], got {nodes}")
    out = check_output_dir("--out", args.out)
    with keeps_on_interrupt(f"the figures drawn so far are in {out}"):
        paths = gait_figures.plot_gait(gait, out, nodes=nodes, **settings)
    for name, path in paths.items():
        print(f"wrote {path}: {gait_figures.FILES[name]}")
    return 0


def cmd_gaits(args) -> int:
    from .gaits import SHIPPED, load_gait

    rows = []
    for name in SHIPPED:
        g = load_gait(name)
        r = g.report
        rows.append(
            {
                "name": name,
                "params": g.params.name,
                "stable": r.get("has_stable_orbit"),
                **{
                    k: r.get(k)
                    for k in (
                        "rate",
                        "step_length",
                        "step_time",
                        "delta_zero_sq",
                        "peak_torque",
                        "min_normal_force",
                        "max_friction_ratio",
                    )
                },
            }
        )
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        f"{'name':<23}{'params':<10}{'stable':>7}{'rate m/s':>10}{'step m':>9}{'time s':>9}{'delta^2':>9}"
        f"{'peak Nm':>9}{'min FN N':>10}{'max FT/FN':>11}"
    )
    for r in rows:
        stable = {True: "yes", False: "no"}.get(r["stable"], "-")
        print(
            f"{r['name']:<23}{r['params']:<10}{stable:>7}{r['rate']:>10.4f}{r['step_length']:>9.4f}"
            f"{r['step_time']:>9.4f}{r['delta_zero_sq']:>9.4f}{r['peak_torque']:>9.2f}"
            f"{r['min_normal_force']:>10.1f}{r['max_friction_ratio']:>11.3f}"
        )
    return 0


def _design_spec(args, speed: float):
    from .gait_design import DesignSpec

    return DesignSpec(speed=speed, params=resolve_params(args.params), order=args.order, cost=args.cost)


def _design_seeds(args):
    """None (the shipped gaits), [] for --cold, or the shipped gaits plus every --seed."""
    from .gaits import load_gait, seed_gaits

    if args.cold:
        if args.seed:
            raise CliError("--cold starts from the posture guess only; it cannot take --seed")
        return []
    if not args.seed:
        return None
    return seed_gaits() + [load_gait(g) for g in args.seed]


def cmd_design(args) -> int:
    from .gait_design import design_gait, design_speed, print_progress

    if (args.speed is None) == (args.speeds is None):
        raise CliError(
            "give either --speed V (one gait, with --out) or --speeds A:B:STEP (a family, with --out-dir)"
        )
    if args.speeds is not None:
        return _design_family(args)
    if args.out is None or args.out_dir is not None:
        raise CliError("--speed designs one gait: give --out FILE (--out-dir is for --speeds)")
    out = check_output_file("--out", args.out)
    spec = _design_spec(args, args.speed)
    seeds = _design_seeds(args)
    progress = None if args.quiet else print_progress
    name = args.name or out.stem
    with keeps_on_interrupt(f"the SNOPT solve was stopped; {out} not written"):
        if seeds == []:
            result = design_gait(spec, name=name, progress=progress)
        else:
            result = design_speed(spec, seeds, name=name, progress=progress)
    result.gait.save(out)
    r = result.report
    if args.json:
        print(json.dumps({"file": str(out), "wall_time_s": result.wall_time, **r}, indent=2))
    else:
        print(
            f"wrote {out}: rate {r['rate']:.4f} m/s, "
            f"step {r['step_length']:.4f} m in {r['step_time']:.4f} s, "
            f"delta_zero^2 {r['delta_zero_sq']:.4f}, peak torque {r['peak_torque']:.1f} N m, "
            f"min F_N {r['min_normal_force']:.1f} N, max F_T/F_N {r['max_friction_ratio']:.3f}, "
            f"{spec.cost} cost {r['design']['cost_value']:.4g} "
            f"({result.wall_time:.1f} s, {r['design'].get('route', 'cold start from the posture guess')})"
        )
    return 0


FAMILY_COLUMNS = (  # key, header, width, format
    ("speed", "speed m/s", 10, "{:.3f}"),
    ("delta_zero_sq", "delta^2", 9, "{:.4f}"),
    ("step_length", "step m", 8, "{:.4f}"),
    ("step_time", "time s", 8, "{:.4f}"),
    ("peak_torque", "peak Nm", 9, "{:.2f}"),
    ("stable", "stable", 7, "{}"),
    ("wall_time_s", "wall s", 8, "{:.1f}"),
)


def family_table(rows: list[dict]) -> str:
    """The summary table of a family as text: one line per speed, the reason where there is no gait."""
    lines = ["".join(f"{h:>{w}}" for _, h, w, _ in FAMILY_COLUMNS) + "  gait file / reason"]
    for r in rows:
        cells = "".join(
            f"{fmt.format(r[k]):>{w}}" if r["designed"] or k in ("speed", "wall_time_s") else " " * w
            for k, _, w, fmt in FAMILY_COLUMNS
        )
        lines.append(f"{cells}  {r['file'] if r['designed'] else 'no gait: ' + r['reason']}")
    return "\n".join(lines)


def _family_names(params: str, speeds: list[float]) -> list[str]:
    for decimals in (2, 3, 4, 6):
        names = [f"{params}-{v:.{decimals}f}" for v in speeds]
        if len(set(names)) == len(names):
            return names
    return [f"{params}-{v!r}" for v in speeds]


def _design_family(args) -> int:
    from .design_figures import family_figure
    from .files import write_text
    from .gait_design import design_family, parse_speeds, print_progress

    if args.out_dir is None or args.out is not None:
        raise CliError("--speeds designs a family: give --out-dir DIR (--out is for --speed)")
    if args.name is not None:
        raise CliError("--name names one gait; a family's gaits are named PARAMS-SPEED")
    speeds = parse_speeds(args.speeds)
    spec = _design_spec(args, speeds[0])
    seeds = _design_seeds(args)
    out = check_output_dir("--out-dir", args.out_dir)
    from .sweep import Workers, write_table

    progress = None if args.quiet else print_progress
    with keeps_on_interrupt(f"the designs were stopped; nothing written in {out}"):
        with Workers(args.scheduler, args.workers) as workers:
            rows = design_family(speeds, spec, seeds, progress=progress, map_rows=workers.map)
    table = []
    for row, name in zip(rows, _family_names(spec.params.name, speeds)):
        entry = row.to_dict()
        entry["file"] = None
        if row.designed:
            path = out / f"{name}.json"
            dataclasses.replace(row.gait, name=name).save(path)
            entry["name"], entry["file"] = name, str(path)
        table.append(entry)
    text = family_table(table)
    write_text(out / "summary.txt", text + "\n")
    keys = ["speed", "designed", "name", "rate", "delta_zero_sq", "step_length", "step_time", "peak_torque"]
    keys += ["stable", "cost", "cost_value", "route", "wall_time_s", "file", "reason"]
    write_table(out / "summary.csv", table, keys)
    summary = {
        "format": "rabbit-drake-family",
        "version": 1,
        "params": spec.params.name,
        "order": spec.order,
        "cost": spec.cost,
        "units": {
            "speed": "m/s",
            "rate": "m/s",
            "step_length": "m",
            "step_time": "s",
            "peak_torque": "N m",
            "wall_time_s": "s",
        },
        "rows": [{k: r[k] for k in keys} for r in table],
    }
    write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    figure = family_figure(
        table, out / "family.png", f"{spec.params.name}: gaits designed for {spec.cost} cost, against speed"
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(text)
        print(f"wrote {out / 'summary.txt'}, summary.csv, summary.json and {figure.name} in {out}")
    return 0 if all(r["designed"] for r in table) else 1


STEP_COLUMNS = (
    ("step", "{:>5d}", "step"),
    ("t_impact", "{:>9.4f}", "t_imp s"),
    ("step_length", "{:>9.4f}", "length m"),
    ("step_time", "{:>9.4f}", "time s"),
    ("rate", "{:>9.4f}", "rate m/s"),
    ("peak_torque", "{:>9.2f}", "peak Nm"),
    ("min_normal_force", "{:>9.1f}", "min FN N"),
    ("max_friction_ratio", "{:>9.3f}", "FT/FN"),
)


def status_line(result) -> str:
    """'walking (10 steps)' or 'stopped (hip moving backwards: ...)': the status, then why."""
    from .reproduce import reason_detail

    return f"{result.status} ({reason_detail(result.status, result.reason)})"


def print_steps(result, pi: bool) -> None:
    cols = list(STEP_COLUMNS)
    header = "".join(f"{h:>9}" if i else f"{h:>5}" for i, (_, _, h) in enumerate(cols))
    if pi:
        header += f"{'eta* m/s':>10}{'w':>9}{'e':>9}"
    print(header)
    for s in result.steps:
        d = s.to_dict()
        line = "".join(fmt.format(d[k]) for k, fmt, _ in cols)
        if pi:
            sp = "-" if d["setpoint"] is None else f"{d['setpoint']:.4f}"
            line += f"{sp:>10}{d['w']:>9.4f}{d['e']:>9.4f}"
        print(line)
    print(f"status: {status_line(result)}")
    stats = result.stats
    evaluations = stats.get("derivative_evaluations")
    work = "" if evaluations is None else f", {evaluations} derivative evaluations"
    print(f"integrated with {stats['integrator']} at accuracy {stats['accuracy']:g}{work}")


MESHCAT_HELP = (
    "draw the run in Meshcat while it simulates (localhost only; the URL is printed on stderr; "
    "no real-time pacing, and the server closes when the command ends)"
)


def check_trajectory_file(path) -> Path:
    """--trajectory: a writable file of a known format (pyarrow present for Parquet), and for CSV its
    sidecar JSON of units and metadata, before the work."""
    from .trajectory import TrajectoryFormatError, sidecar_path, trajectory_format

    try:
        kind = trajectory_format(path)
    except TrajectoryFormatError as err:
        raise CliError(f"--trajectory {err}") from None
    if kind == "csv":
        check_output_file("--trajectory", sidecar_path(path))
    return check_output_file("--trajectory", path)


def live_view(args, command: str):
    """With --meshcat, a Meshcat server on localhost for the run, its URL in one line on stderr."""
    if not args.meshcat:
        return None
    from .animation import start_meshcat

    meshcat = start_meshcat()
    print(f"rabbit-drake {command}: Meshcat live view at {meshcat.web_url()}", file=sys.stderr, flush=True)
    return meshcat


def cmd_simulate(args) -> int:
    if args.trajectory is not None:
        check_trajectory_file(args.trajectory)
    scenario = build_run(args)
    run = run_with_progress(
        args, scenario, trajectory=args.trajectory is not None, meshcat=live_view(args, "simulate")
    )
    written = None
    if args.trajectory is not None:
        from .trajectory import write_trajectory

        meta = {"gait": run.loop.gait.name, "scenario": scenario.to_dict()}
        written = write_trajectory(args.trajectory, run.walk, meta)
    if args.json:
        data = {"scenario": scenario.to_dict(), **run.walk.to_dict()}
        if written is not None:
            data["trajectory"] = {"file": str(args.trajectory), "samples": len(written)}
            if Path(args.trajectory).suffix.lower() == ".csv":
                from .trajectory import sidecar_path

                data["trajectory"]["units_and_metadata"] = str(sidecar_path(args.trajectory))
        print(json.dumps(data, indent=2))
    else:
        print_steps(run.walk, scenario.has_pi)
        if written is not None:
            from .trajectory import sidecar_path

            if Path(args.trajectory).suffix.lower() == ".csv":
                where = f"units and metadata in {sidecar_path(args.trajectory)} beside it"
            else:
                where = "columns, units and metadata in the file"
            print(f"wrote {args.trajectory}: {len(written)} samples ({where})")
    return failed(run.walk)


def failed(result) -> int:
    """0 for a run that is a result (walking, or a fall), 1 with the message for a numerical failure."""
    if result.status != "numerical_failure":
        return 0
    print(f"rabbit-drake: error: {' '.join(result.reason.split())}", file=sys.stderr)
    return 1


def cmd_analyze(args) -> int:
    from .gaits import load_gait
    from .step_map import JACOBIANS, analyze, linearise
    from .supervisor import PiGains

    gains = _parsed("--gains", PiGains.parse, args.gains)
    if args.jacobian is not None and args.jacobian not in JACOBIANS:
        raise CliError(f"--jacobian must be one of {', '.join(JACOBIANS)}, got {args.jacobian!r}")
    if args.jacobian is not None and args.no_full_order:
        raise CliError("--jacobian chooses how the full-order map is differentiated: drop --no-full-order")
    if args.delta_alpha_figure is not None:
        check_figure_path("--delta-alpha-figure", args.delta_alpha_figure)
    if args.save_gait is not None:
        check_output_file("--save-gait", args.save_gait)
    if not args.optimise_delta_alpha:
        for option, given in (
            ("--save-gait", args.save_gait),
            ("--delta-alpha-figure", args.delta_alpha_figure),
            ("--no-experiment", args.no_experiment or None),
        ):
            if given is not None:
                raise CliError(f"{option} needs --optimise-delta-alpha")
    if gains.K3:
        raise CliError(
            "--gains takes KP,KI here; Remark 5's K3 is reported by analysis/remark5_unstable_gait.py"
        )
    if args.figure:
        check_figure_path("--figure", args.figure)
    gait = load_gait(args.gait)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    result = analyze(
        gait,
        gains,
        full_order=not args.no_full_order,
        jacobian=args.jacobian or "exact",
        parameter_sensitivity=args.parameter_sensitivity,
        verify=args.verify,
        workers=workers,
    )
    if args.optimise_delta_alpha:
        from .delta_alpha import compare

        comparison = compare(gait, experiment=not args.no_experiment, workers=workers)
        result["delta_alpha_comparison"] = comparison
        if args.save_gait:
            optimised = [list(row) for row in comparison["optimised"]["delta_alpha"]]
            name = f"{gait.name}-optimised-delta-alpha"
            gait.with_delta_alpha(optimised, name=name).save(args.save_gait)
            comparison["saved_gait"] = str(args.save_gait)
        if args.delta_alpha_figure:
            from .design_figures import delta_alpha_figure

            delta_alpha_figure(comparison, args.delta_alpha_figure)
            comparison["figure"] = str(args.delta_alpha_figure)
    if args.figure:
        from .figures import gain_region_figure

        rec = result["recommended_gains"]
        gain_region_figure(
            linearise(gait),
            args.figure,
            {
                "given": (gains.Kp, gains.KI),
                "recommended": (rec["Kp"], rec["KI"]),
            },
            f"{gait.name}: stabilising event-based PI gains",
        )
        result["figure"] = str(args.figure)
    radius = result["closed_loop"]["spectral_radius"]
    if radius >= 1:
        print(
            f"rabbit-drake: warning: gains Kp = {gains.Kp:g}, KI = {gains.KI:g} do not stabilise {gait.name} "
            f"(spectral radius {radius:.3f}); recommended: Kp = {result['recommended_gains']['Kp']:.3g}, "
            f"KI = {result['recommended_gains']['KI']:.3g}",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"gait {gait.name}: zeta* = {result['zeta_star']:.4f}, rate = {result['rate_star']:.4f} m/s")
    print(
        "  delta_alpha: "
        + (
            "the paper's delta_alpha_3^2 = 1 (swing hip, mid-step)"
            if gait.has_default_delta_alpha
            else "the gait's own: " + _matrix_text(gait.delta_alpha)
        )
    )
    print(
        f"  delta_zero^2 = a11 = {result['a11']:.6f}   b1 = {result['b1']:.6g}   a21 = {result['a21']:.6g}"
        f"   b2 = {result['b2']:.6g}"
    )
    print(
        f"  DC gain a21 b1 + b2 (1 - a11) = {result['dc_gain']:.6g} "
        f"({'non-zero' if result['dc_gain_nonzero'] else 'ZERO'})"
    )
    print("  sensitivities (eq. 23):   i  k     d rho/d alpha    d vbar/d alpha   same sign")
    for s in result["sensitivity"]:
        print(
            f"                           {s['i']}  {s['k']}  {s['drho']:>15.6g}  {s['dvbar']:>15.6g}   "
            f"{'yes' if s['satisfies_condition'] else 'no'}"
        )
    if "floquet_multipliers" in result:
        how, zd = result["full_order_jacobian"], result["zero_dynamics_multiplier"]
        mags = ", ".join(f"{e['abs']:.3g}" for e in result["floquet_multipliers"])
        print(
            f"  full-order Poincare map on S ({how['method']} Jacobian): Floquet multipliers {mags}; "
            f"the zero dynamics' delta_zero^2 = {zd['delta_zero_sq']:.10f}, multiplier "
            f"{zd['multiplier']['re']:.10f} ({zd['difference']:.1e} apart)"
        )
    cl = result["closed_loop"]
    print(
        f"  PI Kp = {cl['Kp']:g}, KI = {cl['KI']:g}: closed-loop eigenvalues "
        + ", ".join(f"{e['re']:.4f}{e['im']:+.4f}j" for e in cl["eigenvalues"])
        + f", spectral radius {cl['spectral_radius']:.4f}"
    )
    rec = result["recommended_gains"]
    print(
        f"  recommended: Kp = {rec['Kp']:.4g}, KI = {rec['KI']:.4g} "
        f"(spectral radius {rec['spectral_radius']:.4f})"
    )
    if "finite_difference_check" in result:
        fd = result["finite_difference_check"]
        print(
            "  AutoDiff against finite differences of full simulations (relative error): "
            + ", ".join(f"{k} {fd[k]['relative_error']:.1e}" for k in ("a11", "b1", "a21", "b2"))
            + f", sensitivities max {fd['sensitivity_max_relative_error']:.1e}"
        )
    if "parameter_sensitivities" in result:
        from .parameter_sensitivity import table_text

        table = result["parameter_sensitivities"]
        b1, b2 = table["b1"]["full_order"], table["b2"]["full_order"]
        print(f"  exact b1 = {b1:.10g}, b2 = {b2:.10g} (full-order map)")
        print("  " + table_text(table).replace("\n", "\n  "))
    if args.figure:
        print(f"  figure: {args.figure}")
    if "delta_alpha_comparison" in result:
        print_delta_alpha_comparison(result["delta_alpha_comparison"])
    return 0


def _matrix_text(m) -> str:
    """A delta_alpha as rows (outputs q31 q32 q41 q42) of its columns k = 0..M."""
    return " / ".join(" ".join(f"{float(v):+.3f}" for v in row) for row in m)


def print_delta_alpha_comparison(c: dict) -> None:
    """The paper's delta_alpha beside the optimised one, as `analyze --optimise-delta-alpha` prints it."""
    p, o = c["paper"], c["optimised"]

    def band(e):
        b = e["speed_band"]
        return f"{b['rate_low']:.3f}-{b['rate_high']:.3f}"

    def gains(e):
        g = e["recommended_gains"]
        return f"{g['Kp']:.3g}, {g['KI']:.3g} ({g['spectral_radius']:.3f})"

    rows = [
        ("b1 = d rho/d w", f"{p['b1']:.5g}", f"{o['b1']:.5g}"),
        ("b2 = d vbar/d w, m/s", f"{p['b2']:.5g}", f"{o['b2']:.5g}"),
        ("DC gain a21 b1 + b2 (1 - a11)", f"{p['dc_gain']:.5g}", f"{o['dc_gain']:.5g}"),
        (
            "peak torque change per w, N m",
            f"{p['peak_torque_change_per_w']:.4g}",
            f"{o['peak_torque_change_per_w']:.4g}",
        ),
        ("Remark 3: b1 > 0 and b2 > 0", str(p["satisfies_remark3"]), str(o["satisfies_remark3"])),
        ("predicted speed band, m/s", band(p), band(o)),
        ("recommended Kp, KI (radius)", gains(p), gains(o)),
    ]
    for label, key in (
        ("experiment A, Kp = 5, KI = 2", "paper_gains"),
        ("experiment A, recommended", "recommended_gains"),
    ):
        if "experiment_A" in p:
            a, b = p["experiment_A"][key], o["experiment_A"][key]
            rows.append((label, f"{a['status']}, {a['steps']} steps", f"{b['status']}, {b['steps']} steps"))
            rows.append(("  min rate, m/s", f"{a['min_rate']:.4f}", f"{b['min_rate']:.4f}"))
            rows.append(("  steady rate (last 5), m/s", f"{a['steady_rate']:.5f}", f"{b['steady_rate']:.5f}"))
            rows.append(("  peak torque, N m", f"{a['peak_torque']:.1f}", f"{b['peak_torque']:.1f}"))
    print("  delta_alpha by optimisation (most DC gain per unit of peak-torque change, |delta_alpha| <= 1):")
    print(f"    {'':<44}{'paper (alpha_3^2)':>22}{'optimised':>22}")
    for label, a, b in rows:
        print(f"    {label:<44}{a:>22}{b:>22}")
    for key, e in (("paper", p), ("optimised", o)):
        b = e["speed_band"]
        ends = f"{b['limit_low']} (w = {b['w_low']:.3f}); {b['limit_high']} (w = {b['w_high']:.3f})"
        print(f"    {key} band ends: {ends}")
    print(f"    optimised delta_alpha (rows q31 q32 q41 q42, columns 0..M): {_matrix_text(o['delta_alpha'])}")
    if "saved_gait" in c:
        print(f"    wrote the gait with the optimised delta_alpha to {c['saved_gait']}")
    if "figure" in c:
        print(f"    figure: {c['figure']}")


def use_file_backend() -> None:
    """Matplotlib's Agg backend, for a command that goes through pyplot (animate: Drake's planar
    visualiser draws with it) and writes files: no window, whatever screen there is. A backend the
    user chose with MPLBACKEND stays. The package's figure modules need none (see `canvas`)."""
    if not os.environ.get("MPLBACKEND"):
        import matplotlib

        matplotlib.use("Agg")


def cmd_animate(args) -> int:
    from .animation import animate

    use_file_backend()
    if not (args.fps > 0 and args.fps <= 60):
        raise CliError(f"--fps must be in (0, 60], got {args.fps}")
    if Path(args.gif).suffix.lower() != ".gif":
        raise CliError(f"--gif {args.gif}: give a file name ending in .gif")
    check_output_file("--gif", args.gif)
    check_output_file("--html", args.html)
    scenario = build_run(args)
    run = run_with_progress(args, scenario, trajectory=True, meshcat=live_view(args, "animate"))
    result, loop = run.walk, run.loop
    if failed(result):
        return 1
    if not result.steps:
        raise CliError(f"nothing to animate: the run ended before its first step ({result.reason})")
    files = animate(result, loop.plant.model.params, gif_path=args.gif, html_path=args.html, fps=args.fps)
    print(
        f"status: {status_line(result)}; {len(result.steps)} steps, {files.frames} frames at "
        f"{files.fps:g} fps"
    )
    for path in (files.gif, files.html):
        if path is not None:
            print(f"wrote {path}")
    return 0


def cmd_diagram(args) -> int:
    from .diagrams import write_diagrams

    out = check_output_dir("--out", args.out)
    with keeps_on_interrupt(f"the diagrams drawn so far are in {out}"):
        files = write_diagrams(out)
    for path in files.dot + files.svg:
        print(f"wrote {path}")
    print(files.message)
    return 0


def cmd_reproduce(args) -> int:
    from .envelopes import Runner
    from .reproduce import reproduce

    out = check_output_dir("--out", args.out)
    stopped = f"the experiments were stopped; {out / 'report.json'} and report.md not written"
    with (
        keeps_on_interrupt(f"{stopped}; run the same command again"),
        Runner(args.scheduler, args.workers, progress=False) as runner,
    ):
        report = reproduce(
            out,
            progress=lambda m: print(m, flush=True),
            realistic=not args.ideal_only,
            beyond=args.beyond,
            runner=runner,
        )
    print(f"report: {out / 'report.md'}")
    return 0 if report["experiments"] else 1


def _duration(seconds: float) -> str:
    """'40 s', '12 min', '3.5 h', '2.1 days'."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.2g} {unit}" if seconds < 10 * size else f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def check_sweep_size(args, spec) -> None:
    """Refuse, before building its runs, a sweep too large to hold (`sweep.MAX_RUNS`), and without
    --yes one of more than ASK_ABOVE_RUNS runs or an estimated ASK_ABOVE_SECONDS: the count, and the
    time estimated from the seconds per step measured by benchmarks/step_seconds.py."""
    from .sweep import ASK_ABOVE_RUNS, ASK_ABOVE_SECONDS, MAX_RUNS, SECONDS_PER_STEP_MEASURED

    runs = spec.size()
    shape = " x ".join(
        [f"{len(v)} {k}" for k, v in spec.grid] + ([f"{spec.samples} draws"] if spec.random else [])
    )
    if runs > MAX_RUNS:
        raise CliError(
            f"{args.spec}: {runs:,} runs ({shape}): a sweep keeps every run in memory and takes at most "
            f"{MAX_RUNS:,}; split it into smaller sweeps"
        )
    cpu = spec.estimated_cpu_seconds()
    if args.scheduler == "serial" or args.workers == 1:
        parallel, where = 1, "in one process"
    elif args.scheduler.startswith("tcp://"):
        parallel, where = 1, "of CPU (divided among the cluster's workers)"
    else:
        parallel = min(args.workers or os.cpu_count() or 1, max(runs, 1))
        where = f"on {parallel} worker processes"
    seconds = cpu / parallel
    if (runs > ASK_ABOVE_RUNS or seconds > ASK_ABOVE_SECONDS) and not args.yes:
        raise CliError(
            f"{args.spec}: {runs:,} runs ({shape}), about {_duration(seconds)} {where} (an estimate, from "
            f"the CPU seconds per step measured by {SECONDS_PER_STEP_MEASURED}; this machine's load "
            f"average is {os.getloadavg()[0]:.2f} now, and a busy machine takes longer); give --yes to run "
            f"more than {ASK_ABOVE_RUNS:,} runs or {_duration(ASK_ABOVE_SECONDS)}"
        )


def cmd_sweep(args) -> int:
    from .sweep import SweepSpec, steps_path, sweep_to_file

    spec = SweepSpec.load(args.spec)
    check_sweep_size(args, spec)
    out = check_output_file("--out", args.out)
    if out.suffix not in (".parquet", ".csv"):
        raise CliError(f"--out {out}: give a .parquet or .csv file")
    # Each finished run is kept at once; a Ctrl-C says how many (files.Interrupted).
    result = sweep_to_file(spec, out, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet)
    counts = {}
    for row in result.rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    summary = {"runs": len(result.rows), "statuses": counts, "out": str(out), "steps": str(steps_path(out))}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{len(result.rows)} runs ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})")
        print(f"wrote {out} and {steps_path(out)}")
    return 0


def cmd_envelope(args) -> int:
    from . import figures
    from .envelopes import Runner, envelope, orbit_rate
    from .gaits import load_gait
    from .supervisor import PiGains

    load_gait(args.gait)
    if args.figure:
        check_figure_path("--figure", args.figure)
    options = {}
    if args.gains is not None:
        gains = _parsed("--gains", PiGains.parse, args.gains)
        if gains.K3:
            raise CliError("--gains takes KP,KI for the envelopes")
        options["gains"] = (gains.Kp, gains.KI)
    if args.samples is not None:
        if args.kind != "mismatch":
            raise CliError("--samples is for the mismatch envelope")
        if args.samples < 1:
            raise CliError(f"--samples must be >= 1, got {args.samples}")
        options["samples"] = args.samples
    with keeps_on_interrupt("the envelope's runs were stopped; nothing written"):
        with Runner(args.scheduler, args.workers, progress=not args.quiet) as runner:
            result = envelope(args.kind, args.gait, runner=runner, **options)
    if args.figure:
        draw = {
            "speed-range": lambda: figures.speed_range_figure(args.figure, result),
            "hip-force": lambda: figures.hip_force_figure(args.figure, result),
            "mismatch": lambda: figures.mismatch_figure(args.figure, result, orbit_rate(args.gait)),
            "push": lambda: figures.push_figure(args.figure, result),
        }
        draw[args.kind]()
        result["figure"] = str(args.figure)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(envelope_summary(result))
    if args.figure:
        print(f"figure: {args.figure}")
    return 0


def envelope_summary(result: dict) -> str:
    """Two or three lines saying what an envelope found."""
    kind = result["kind"]
    if kind == "speed-range":
        sim, pred = result["simulated"], result["predicted"]
        fmt = lambda band: "none" if band is None else f"{band[0]:.3f} to {band[1]:.3f} m/s"  # noqa: E731
        return f"{result['gait']}: set-points reached {fmt(sim)}; predicted by the zero dynamics {fmt(pred)}"
    if kind == "hip-force":
        from .reproduce import envelope_line

        return f"{result['gait']}: {envelope_line(result)}"
    if kind == "mismatch":
        spread = result["spread"]
        lines = [
            f"{result['gait']}: {result['samples']} draws of link factors in [{1 - spread:g}, {1 + spread:g}]"
        ]
        for key in ("without_pi", "with_pi"):
            r = result[key]
            p95 = "-" if r["rate_error_p95"] is None else f"{r['rate_error_p95']:.3g} m/s"
            walking = f"{100 * r['walking_fraction']:.1f} % walk 40 steps"
            lines.append(f"  {key.replace('_', ' ')}: {walking}, rate error p95 {p95}")
        return "\n".join(lines)
    lines = [
        f"{result['gait']}: largest push recovered at each phase (N s over {result['duration'] * 1000:g} ms)"
    ]
    for key in ("without_pi", "with_pi"):
        largest = result[key]["largest_recovered"]
        for direction in ("backward", "forward"):
            cells = ", ".join(f"s={s}: {v:g}" for s, v in largest[direction].items())
            lines.append(f"  {key.replace('_', ' ')}, {direction}: {cells}")
    return "\n".join(lines)


PARAMS_HELP = (
    "parameter set: wgk2003 (default) or as_built, or a parameter file: .json (RabbitParams.save) or .urdf"
)


def check_figure_path(option: str, path) -> Path:
    """A writable file whose suffix is an image format matplotlib can write."""
    from matplotlib.figure import Figure

    p = Path(path)
    if p.suffix.lower().lstrip(".") not in Figure().canvas.get_supported_filetypes():
        raise CliError(f"{option} {p}: give an image file name such as gains.png (or .pdf, .svg)")
    return check_output_file(option, p)


def make_parser() -> argparse.ArgumentParser:
    from .gait_design import COSTS
    from .sweep import ASK_ABOVE_RUNS, ASK_ABOVE_SECONDS

    parser = argparse.ArgumentParser(
        prog="rabbit-drake",
        description="Hybrid zero dynamics and event-based PI control of the biped RABBIT, on Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("gaits", help="list the shipped gaits")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=cmd_gaits)

    p = sub.add_parser(
        "design",
        help="design a gait (or a family of gaits) by optimisation (SNOPT)",
        description=(
            "Design a gait by optimisation. By default the optimiser starts from the shipped gaits of "
            "the same robot (interpolated between the two that bracket the speed, or the nearest one "
            "moved along its delta_alpha) and continues in speed from the nearest one when that fails; "
            "a speed without a feasible gait ends with the constraint that binds."
        ),
    )
    p.add_argument("--speed", type=float, help="average walking rate of one gait, m/s (with --out)")
    p.add_argument(
        "--speeds",
        metavar="A:B:STEP",
        help="a family: one gait per speed, A to B m/s in steps of STEP, or V1,V2,... (with --out-dir)",
    )
    p.add_argument("--params", default="wgk2003", help=PARAMS_HELP)
    p.add_argument(
        "--scheduler",
        default="serial",
        help="where a family's speeds are designed: serial (default), processes, dask-local or tcp://HOST:PORT",
    )
    p.add_argument("--workers", type=int, help="worker processes for a family (default: all cores)")
    p.add_argument("--order", type=int, default=6, help="Bezier order M (default 6)")
    p.add_argument(
        "--cost",
        choices=list(COSTS),
        default="torque",
        help="; ".join(f"{k}: {v}" for k, v in COSTS.items()) + " (default torque)",
    )
    p.add_argument(
        "--seed",
        action="append",
        metavar="GAIT",
        help="also start from this gait (a shipped name or a gait file, e.g. designed before); repeatable",
    )
    p.add_argument(
        "--cold", action="store_true", help="start from the documented posture guess only (no warm start)"
    )
    p.add_argument("--out", help="gait JSON file to write (with --speed)")
    p.add_argument(
        "--out-dir",
        help="directory for a family: one gait file per speed, summary.txt/.csv/.json and family.png",
    )
    p.add_argument("--name", help="gait name (default: the file name)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--json", action="store_true", help="print the report (or the family's summary) as JSON")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("urdf", help="write the robot as a planar URDF on standard output")
    p.add_argument("--params", default="wgk2003", help=PARAMS_HELP)
    p.set_defaults(func=cmd_urdf)

    p = sub.add_parser("plot", help="picture a gait's periodic orbit on Z (PNG files in a directory)")
    p.add_argument("gait", help="a shipped gait name (see `rabbit-drake gaits`) or a gait JSON file")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument(
        "--mu", type=float, help=f"friction coefficient of the cone shown (default {RABBIT_FRICTION:g})"
    )
    p.add_argument("--torque-limit", type=float, help="actuator limit shown, N m (default 150)")
    p.add_argument("--nodes", type=int, help="Chebyshev nodes along the step (default 96)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("simulate", help="walk a gait in closed loop and print one row per step")
    add_run_options(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument(
        "--trajectory",
        metavar="FILE",
        help="write the whole time series (t, q, q', u, y, y', w, stance foot, ground force, step) to "
        "FILE: .csv (a plain table; units and metadata in FILE.json beside it), .npz or .parquet (units "
        "and metadata in the file; Parquet needs pyarrow)",
    )
    p.add_argument("--meshcat", action="store_true", help=MESHCAT_HELP)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("animate", help="walk as `simulate` does and write a GIF and a Meshcat HTML animation")
    add_run_options(p)
    p.add_argument("--gif", default="walk.gif", help="GIF file to write (default walk.gif)")
    p.add_argument("--html", default="walk.html", help="self-contained Meshcat HTML file (default walk.html)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    p.add_argument("--meshcat", action="store_true", help=MESHCAT_HELP)
    p.set_defaults(func=cmd_animate)

    schedulers = "processes (default: a local process pool), serial, dask-local, or tcp://HOST:PORT"
    p = sub.add_parser("sweep", help="run a sweep of scenarios on this machine's cores or a Dask cluster")
    p.add_argument("spec", help="sweep JSON file: a base scenario plus grid and random variations")
    p.add_argument(
        "--out",
        required=True,
        help="table of runs to write, .parquet or .csv (runs already in it are skipped)",
    )
    p.add_argument("--scheduler", default="processes", help=f"where the runs go: {schedulers}")
    p.add_argument("--workers", type=int, help="number of worker processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--yes",
        action="store_true",
        help=f"run a sweep of more than {ASK_ABOVE_RUNS} runs or an estimated {ASK_ABOVE_SECONDS / 60:g} "
        "minutes (refused without it)",
    )
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("envelope", help="robustness envelopes: speed-range, hip-force, mismatch, push")
    p.add_argument("kind", choices=["speed-range", "hip-force", "mismatch", "push"], help="which envelope")
    p.add_argument("--gait", default="wgk2003-0.50", help="a shipped gait name or a gait JSON file")
    p.add_argument("--gains", metavar="KP,KI", help="PI gains (default: the paper's 5,2)")
    p.add_argument("--samples", type=int, help="Monte Carlo draws of the mismatch envelope (default 200)")
    p.add_argument("--figure", help="write the envelope's figure to this image file")
    p.add_argument("--scheduler", default="processes", help=f"where the runs go: {schedulers}")
    p.add_argument("--workers", type=int, help="number of worker processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=cmd_envelope)

    p = sub.add_parser("diagram", help="write Graphviz pictures of the closed loop and its subsystems")
    p.add_argument("--out", default="diagrams", help="output directory (default diagrams)")
    p.set_defaults(func=cmd_diagram)

    p = sub.add_parser(
        "reproduce", help="run the paper's experiments with and without PI; figures and report"
    )
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument(
        "--ideal-only",
        action="store_true",
        help="skip the digital-controller (realistic) run of each experiment",
    )
    p.add_argument(
        "--beyond",
        action="store_true",
        help="add the four robustness envelopes of wgk2003-0.50 (speed range, hip force, mismatch, push)",
    )
    p.add_argument(
        "--scheduler",
        default="processes",
        help="where the walks and the envelopes' runs go (see `sweep --help`)",
    )
    p.add_argument("--workers", type=int, help="number of worker processes (default: all cores)")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("analyze", help="linearise the step map (AutoDiffXd), sensitivities, PI gains")
    p.add_argument("--gait", required=True, help="a shipped gait name or a gait JSON file")
    p.add_argument(
        "--gains", default="5,2", help="PI gains KP,KI to assess, e.g. -1,2 (default: the paper's 5,2)"
    )
    p.add_argument("--figure", help="write the stabilising-gain region to this PNG")
    p.add_argument(
        "--verify",
        action="store_true",
        help="also cross-check every derivative against finite differences of full simulations",
    )
    p.add_argument("--no-full-order", action="store_true", help="skip the full-order Poincare-map Jacobian")
    p.add_argument(
        "--jacobian",
        metavar="exact|fd",
        help="the full-order Jacobian: exact (variational equations, the default) or fd (central differences "
        "of 18 one-step runs, for comparison)",
    )
    p.add_argument(
        "--parameter-sensitivity",
        action="store_true",
        help="how the orbit's rate and dominant Floquet multiplier move with each mass, inertia, centre of "
        "mass and the leg links' length: robot changed and correctly modelled, and the plant alone "
        "(JSON key parameter_sensitivities; about 4 s on 2 cores)",
    )
    p.add_argument(
        "--workers",
        type=int,
        help="processes for the one-step runs of the full-order Jacobian and --verify, and for "
        "--optimise-delta-alpha's walks (default: all cores; 1: this process)",
    )
    p.add_argument(
        "--optimise-delta-alpha",
        action="store_true",
        help="find the delta_alpha with the most DC gain per unit of peak-torque change (Remark 3's "
        "eq. 22 held) and compare it with the paper's: DC gain, speed band, gains, experiment A "
        "(which walks 4 x 40 steps on the --workers: about 2.5 s on 2 cores, 5 s in one process)",
    )
    p.add_argument(
        "--no-experiment", action="store_true", help="with --optimise-delta-alpha: skip experiment A"
    )
    p.add_argument("--save-gait", metavar="FILE", help="with --optimise-delta-alpha: write the gait with it")
    p.add_argument(
        "--delta-alpha-figure",
        metavar="PNG",
        help="with --optimise-delta-alpha: speed bands and experiment A",
    )
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=cmd_analyze)
    return parser


SIGPIPE_EXIT = 141  # 128 + SIGPIPE: what the shell reports for a Unix tool whose reader went away
INTERRUPTED_EXIT = 130  # 128 + SIGINT: what the shell reports for a command stopped by Ctrl-C


def main(argv: list[str] | None = None) -> int:
    """Run a command: its exit status; a Ctrl-C ends any command in one line on stderr, status 130."""
    command = None
    try:
        with sigint_held(spawn=False):  # making the parser imports pydrake (see files.sigint_held)
            parser = make_parser()
        args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else list(argv)))
        command = args.command
        return _run(args)
    except KeyboardInterrupt as err:
        # What it kept is said by the command (keeps_on_interrupt) or the sweep (files.Interrupted).
        kept = err.kept if isinstance(err, Interrupted) else "nothing written"
        print(f"rabbit-drake{' ' + command if command else ''}: interrupted: {kept}", file=sys.stderr)
        return INTERRUPTED_EXIT


def _run(args) -> int:
    from .gait_design import GaitDesignError

    try:
        if getattr(args, "workers", None) is not None:
            from .sweep import check_workers

            try:
                check_workers(args.workers)
            except ValueError as err:
                raise CliError(f"--{err}") from None  # "--workers must be an integer >= 1, got 0"
        code = args.func(args)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # `rabbit-drake simulate --json | head`: the reader has gone. Stop quietly, as Unix tools do;
        # stdout goes to /dev/null so that Python's own flush at exit has nowhere to fail.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return SIGPIPE_EXIT
    except (CliError, ValueError, GaitDesignError, OSError) as err:
        print(f"rabbit-drake {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
