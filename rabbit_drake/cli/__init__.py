"""Command-line interface: `rabbit-drake gaits|design|simulate|...`, one module per command.

Each command module adds its parser (`add_parser`) and runs its command (`run`): it parses its
arguments, calls the package's API and prints or writes what that returns. The mistakes it reports
are the library's (`errors.ArgumentError`, `scenario.ScenarioError`), said in the words of the
options, in one line, status 2; a numerical failure is status 1, a Ctrl-C 130, a closed pipe 141.

Only the standard library and light modules load with this package: the rest (numpy, pydrake) is
imported by the commands, inside main's handling of Ctrl-C (the parser is made with SIGINT held).
"""

from __future__ import annotations

import argparse
import os
import sys

from ..errors import ArgumentError
from ..files import Interrupted, sigint_held
from . import analyze, animate, design, diagram, envelope, gaits, plot, reproduce, simulate, sweep, urdf
from .common import CliError, check_output_dir, check_output_file, join_negative_values, option_text
from .run_options import _parse_force, _parse_mismatch, scenario_error_text
from .sweep import _duration

# The commands in the order `rabbit-drake --help` lists them.
COMMANDS = (gaits, design, urdf, plot, simulate, animate, sweep, envelope, diagram, reproduce, analyze)
SIGPIPE_EXIT = 141  # 128 + SIGPIPE: what the shell reports for a Unix tool whose reader went away
INTERRUPTED_EXIT = 130  # 128 + SIGINT: what the shell reports for a command stopped by Ctrl-C


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rabbit-drake",
        description="Hybrid zero dynamics and event-based PI control of the biped RABBIT, on Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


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
    from ..gait_design import GaitDesignError

    try:
        code = args.func(args)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # `rabbit-drake simulate --json | head`: the reader has gone. Stop quietly, as Unix tools do;
        # stdout goes to /dev/null so that Python's own flush at exit has nowhere to fail.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return SIGPIPE_EXIT
    except ArgumentError as err:  # the library's words, with the option's name
        return _error(args, f"{option_text(err.argument, getattr(args, 'options', None))} {err.why}")
    except (CliError, ValueError, GaitDesignError, OSError) as err:
        return _error(args, str(err))


def _error(args, message: str) -> int:
    print(f"rabbit-drake {args.command}: error: {message}", file=sys.stderr)
    return 2


__all__ = [
    "INTERRUPTED_EXIT",
    "SIGPIPE_EXIT",
    "CliError",
    "check_output_dir",
    "check_output_file",
    "join_negative_values",
    "main",
    "make_parser",
    "scenario_error_text",
    "_duration",
    "_parse_force",
    "_parse_mismatch",
]
