"""The package's files: reading its JSON files (gaits, parameters, scenarios, sweeps) with errors that
name the file, and writing every file of results whole or not at all (`replacing`)."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import threading
from collections.abc import Iterator
from pathlib import Path


class Interrupted(KeyboardInterrupt):
    """A Ctrl-C, with what the interrupted work kept (a sentence for its user: `kept`)."""

    def __init__(self, kept: str):
        super().__init__(kept)
        self.kept = kept


def read_json(path, kind: str, error: type[Exception] = ValueError):
    """The JSON content of the `kind` file at `path` ("gait", "scenario", ...), or `error` saying why not."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise error(f"{path}: cannot read {kind} file ({err.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a {kind} file (not UTF-8 text)") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise error(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None


@contextlib.contextmanager
def replacing(path) -> Iterator[Path]:
    """A temporary file beside `path` to write `path`'s new content into, renamed onto `path`
    (`os.replace`) when the block ends and removed if it raises (a Ctrl-C too): a write that stops
    half-way, or a process killed while writing, leaves the old file whole.

    The temporary file has `path`'s suffix (for writers that go by it, such as pyarrow or matplotlib),
    a name starting with "." and the permissions a new file gets (those of `path` when it exists).
    """
    path = Path(path)
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:
            continue
    try:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> Path:
    """`text` as the content of `path` (UTF-8), whole or not at all (`replacing`)."""
    path = Path(path)
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


@contextlib.contextmanager
def sigint_held(spawn: bool = True):
    """A Ctrl-C held back while the block runs, and raised when it ends: while this thread starts
    worker processes (a pool starts them as work is submitted), or while C extensions initialise
    (pybind11 turns a KeyboardInterrupt during a module's initialisation into an ImportError).

    SIGINT is blocked in this thread, so the workers inherit it blocked and `_ignore_sigint` (their
    initializer) ignores it before unblocking it: one that is booting gets no Ctrl-C. SIGINT still
    reaches this process through its other threads: its Python handler only notes it meanwhile,
    since a KeyboardInterrupt while a worker's start-up data is written leaves the worker without
    it, to print a traceback."""
    if not hasattr(signal, "pthread_sigmask"):  # Windows
        yield
        return
    if spawn:
        # Started by the first spawned process, multiprocessing's resource tracker unblocks SIGINT in
        # the thread that starts it (after blocking it for itself): start it before the block.
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
    noted, handler = [], None
    if threading.current_thread() is threading.main_thread():
        handler = signal.signal(signal.SIGINT, lambda signum, frame: noted.append(frame))
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
            if noted and callable(handler):
                handler(signal.SIGINT, noted[0])  # the Ctrl-C of the meantime (KeyboardInterrupt)
            elif noted and handler == signal.SIG_DFL:
                signal.raise_signal(signal.SIGINT)
