"""Where a result came from: the versions that computed it and the seed of its random numbers.

Every result file and report records `provenance(seed)`: report.json, a sweep's tables (as columns of
each row, since a resumed sweep may hold rows computed by different versions), the envelopes' JSON,
the gait files that design writes (in the report's design record), a trajectory's metadata and
`analyze --json`.
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata

# The packages whose versions decide a result's numbers, by the record's keys.
PACKAGES = (
    ("rabbit_drake_version", "rabbit-drake"),
    ("drake_version", "drake"),
    ("numpy_version", "numpy"),
    ("scipy_version", "scipy"),
)
FIELDS = ("rabbit_drake_version", "python_version", "drake_version", "numpy_version", "scipy_version", "seed")


@functools.cache
def _versions() -> tuple[tuple[str, str | None], ...]:
    def version(distribution: str) -> str | None:
        try:
            return metadata.version(distribution)
        except metadata.PackageNotFoundError:  # run from a source tree that was never installed
            return None

    found = dict((key, version(name)) for key, name in PACKAGES)
    found["python_version"] = platform.python_version()
    return tuple((key, found[key]) for key in FIELDS[:-1])


def provenance(seed: int | None = None) -> dict:
    """{"rabbit_drake_version", "python_version", "drake_version", "numpy_version", "scipy_version",
    "seed"}: the versions of this process (None for a package not installed) and `seed`, the seed of
    the result's random numbers (None when it draws none)."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise ValueError(f"provenance seed must be an integer or None, got {seed!r}")
    return {**dict(_versions()), "seed": seed}


__all__ = ["FIELDS", "provenance"]
