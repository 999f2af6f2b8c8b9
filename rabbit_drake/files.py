"""Reading the package's JSON files (gaits, parameters, scenarios, sweeps) with errors that name the file."""

from __future__ import annotations

import json
from pathlib import Path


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
