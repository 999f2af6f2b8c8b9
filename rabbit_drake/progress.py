"""A progress bar on stderr: tqdm when installed (the `progress` extra), else a plain counter line."""

from __future__ import annotations

import sys


class ProgressBar:
    """`update(done)` with the number done so far; `close()` at the end (also as a context manager)."""

    def __init__(self, total: int, unit: str, enabled: bool = True):
        self.total, self.unit, self.done = total, unit, 0
        self.enabled = enabled
        self._tqdm = None
        if enabled:
            try:
                from tqdm import tqdm

                self._tqdm = tqdm(total=total, unit=unit, file=sys.stderr, leave=False)
            except ImportError:
                pass

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        if self._tqdm is not None:
            self._tqdm.update(done - self.done)
        else:
            print(f"\r{done}/{self.total} {self.unit}", end="", file=sys.stderr, flush=True)
        self.done = done

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
        elif self.enabled and self.done:
            print(file=sys.stderr)

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
