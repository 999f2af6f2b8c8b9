"""The package's files: reading its JSON files (gaits, parameters, scenarios, sweeps) with errors that
name the file, and writing every file of results whole or not at all (`replacing`)."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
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
