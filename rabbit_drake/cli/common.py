"""What every command of the CLI shares: its one-line errors, output checks, warnings and Ctrl-C words.

Only the standard library and light modules here (see `rabbit_drake.cli`).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import warnings
from pathlib import Path

from ..files import Interrupted

JSON_HELP = "print the result as JSON on stdout instead of a table"
PARAMS_HELP = (
    "parameter set: wgk2003 (default) or as_built, or a parameter file: .json (RabbitParams.save) or .urdf"
)
SCHEDULERS_HELP = "processes (default: a local process pool), serial, dask-local, or tcp://HOST:PORT"


class CliError(Exception):
    """A user mistake, reported as one line without a traceback."""


def option_text(argument: str, options: dict | None = None) -> str:
    """The option of a library argument: `options`' entry ({"friction_coefficient": "--mu"}), else
    "--" and the argument with dashes ("torque_limit" -> "--torque-limit")."""
    return (options or {}).get(argument, "--" + argument.replace("_", "-"))


def parsed(option: str, parse, text: str | None):
    """parse(text), with a ValueError reported as an error of `option`; None stays None."""
    if text is None:
        return None
    try:
        return parse(text)
    except ValueError as err:
        raise CliError(f"{option}: {err}") from None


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
    if p.exists():
        _probe(option, p, lambda: p.open("a").close())
    else:
        _probe(option, p, lambda: _write_probe(parent))
    return p


def check_output_dir(option: str, path) -> Path:
    """Create `path` if needed and fail now, naming `option`, if files cannot be written in it."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CliError(f"{option} {p} exists and is not a directory")
    _probe(option, p, lambda: (p.mkdir(parents=True, exist_ok=True), _write_probe(p)))
    return p


def _write_probe(directory: Path) -> None:
    """Create and remove a scratch file in `directory` (OSError if files cannot be written there)."""
    fd, probe = tempfile.mkstemp(dir=directory, prefix=".rabbit-drake-")
    os.close(fd)
    os.unlink(probe)


def _probe(option: str, p: Path, attempt) -> None:
    """`attempt()`, its OSError as a CliError naming `option` and `p`."""
    try:
        attempt()
    except OSError as err:
        raise CliError(f"{option} {p}: cannot write there ({err.strerror})") from None


def check_figure_path(option: str, path) -> Path:
    """A writable file whose suffix is an image format matplotlib can write."""
    from matplotlib.figure import Figure

    p = Path(path)
    if p.suffix.lower().lstrip(".") not in Figure().canvas.get_supported_filetypes():
        raise CliError(f"{option} {p}: give an image file name such as gains.png (or .pdf, .svg)")
    return check_output_file(option, p)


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
def relay_warnings():
    """Python warnings raised in the block, each passed to `warn` (stderr) in order when it ends."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        warn(str(w.message))


def resolve_params(text: str):
    """--params: a parameter-set name or a parameter file (.json or .urdf); file warnings go to stderr."""
    from ..params import RabbitParams

    with relay_warnings():
        return RabbitParams.named_or_file(text)


def workers_pool(args):
    """`parallel.Workers` of --scheduler and --workers (their mistakes are the library's, named by
    their options); nothing starts until work is given to it."""
    from ..parallel import Workers

    return Workers(args.scheduler, args.workers)


def use_file_backend() -> None:
    """Matplotlib's Agg backend, for a command that goes through pyplot (animate: Drake's planar
    visualiser draws with it) and writes files: no window, whatever screen there is. A backend the
    user chose with MPLBACKEND stays. The package's figure modules need none (see `canvas`)."""
    if not os.environ.get("MPLBACKEND"):
        import matplotlib

        matplotlib.use("Agg")
