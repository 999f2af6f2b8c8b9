"""Where independent work goes: this process, a local process pool or a Dask cluster. The one parallel
map of the package: the sweeps and envelopes (`sweep.run_sweep`), reproduce's walks, the step map's
finite differences (`step_map.full_order_jacobian`, `verify_linearisation`), delta_alpha's walks and a
family of designs all run on `Workers`.

A work item is plain data (a Scenario as a dict, a gait and numbers) and its function a module-level
one: the worker builds what it needs (pydrake Diagrams do not pickle, and a System is never shared
between threads) and returns plain data. Each item is a computation of its own, from a fresh
context, so where it runs changes no number. Local workers are spawned, never forked (fork() in a
multi-threaded process may deadlock).

Schedulers:
- ``"serial"``: in this process;
- ``"processes"`` (default): a local process pool over `workers` processes (default: all cores);
- ``"dask-local"``: a Dask ``LocalCluster`` of `workers` single-threaded processes (the
  ``cluster`` extra: dask and distributed);
- ``"tcp://HOST:PORT"``: a running Dask distributed scheduler. Start its workers with one
  thread each (``dask worker tcp://HOST:PORT --nthreads 1``) and this package installed.

A Ctrl-C interrupts this process only: the local workers ignore SIGINT (a terminal sends it to
every process of its group), and the pool is stopped at once, running items killed.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator

from .errors import ArgumentError
from .files import sigint_held

SCHEDULERS = ("serial", "processes", "dask-local")


def check_workers(workers) -> None:
    """ArgumentError ("workers must be an integer >= 1, got 0") unless `workers` (a number of
    processes) is an integer >= 1."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ArgumentError("workers", f"must be an integer >= 1, got {workers!r}")


def check_scheduler(scheduler) -> str:
    """`scheduler` if it is one of SCHEDULERS or tcp://HOST:PORT, else ArgumentError."""
    if scheduler in SCHEDULERS or (isinstance(scheduler, str) and scheduler.startswith("tcp://")):
        return scheduler
    raise ArgumentError(
        "scheduler", f"must be one of {', '.join(SCHEDULERS)} or tcp://HOST:PORT, got {scheduler!r}"
    )


def _worker_init() -> None:
    # One BLAS thread per worker: the machine's cores are the pool's, and sums stay in one order.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


def _ignore_sigint() -> None:
    """A worker's initializer: a Ctrl-C is for the process that started it, which then stops it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _stop_process_pool(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Shut `pool` down now: items not started are cancelled and running ones killed (an item takes up
    to seconds; an interrupted caller waits for none)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(1.0)


def _kill_dask_workers(cluster) -> None:
    """The worker processes of a Dask LocalCluster killed, not restarted: a worker in a run answers
    no request to close, and its nanny waits 4 s before killing it."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        with contextlib.suppress(Exception):
            nanny.close_gracefully()  # the nanny restarts no worker that exits after this
            os.kill(nanny.pid, signal.SIGKILL)


class Workers:
    """Where work items go: this process, a local process pool or a Dask cluster, started on first use
    and reused (an envelope's bisection rounds share one pool). Use as a context manager, or `close()`.

    `map` gives the results in the order of the items, `run` as they complete. When either raises (a
    Ctrl-C in this process, an item that failed), the items still queued are cancelled and the local
    processes stopped at once; the next call starts new ones. In a daemonic process (a Dask worker,
    which may not have children) a local pool runs its items in this process."""

    def __init__(self, scheduler: str = "processes", workers: int | None = None):
        self.scheduler = check_scheduler(scheduler)
        if workers is not None:
            check_workers(workers)
        self.workers = workers
        self._pool = None
        self._client = None
        self._cluster = None

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def here(self) -> bool:
        """True when the items run in this process."""
        return self.scheduler == "serial" or (
            self.scheduler == "processes" and (self.workers == 1 or multiprocessing.current_process().daemon)
        )

    def close(self, now: bool = False) -> None:
        """Stop the workers; `now`: without waiting for running items (killed: local processes)."""
        if self._pool is not None:
            if now:
                _stop_process_pool(self._pool)
            else:
                self._pool.shutdown()
            self._pool = None
        if self._client is None and self._cluster is None:
            return
        import logging

        log = logging.getLogger("distributed")
        level = log.level
        if now:  # the connections a kill breaks are logged with tracebacks; the user stopped it all
            log.setLevel(logging.CRITICAL)
        try:
            if now and self._cluster is not None:
                _kill_dask_workers(self._cluster)
            if self._client is not None:
                self._client.close()
                self._client = None
            if self._cluster is not None:
                self._cluster.close()
                self._cluster = None
        finally:
            log.setLevel(level)

    def describe(self) -> str:
        """'2 worker processes', 'this process' or the Dask scheduler, for progress lines."""
        if self.here:
            return "this process"
        if self.scheduler == "processes":
            return f"{self.workers or os.cpu_count() or 1} worker processes"
        return f"Dask ({self.scheduler})"

    def map(self, function: Callable, items: Iterable, meanwhile: Callable[[], None] | None = None) -> list:
        """[function(item) for item in items] on these workers, in order (`function` a module-level
        function, the items picklable).

        `meanwhile()`, if given, runs in this process while the workers compute (before the items
        when they run here): work of the caller's that does not need their results.
        """
        if meanwhile is not None and not callable(meanwhile):
            raise ArgumentError("meanwhile", f"must be a function of no arguments, got {meanwhile!r}")
        items = list(items)
        if self.here or len(items) < 2:
            if meanwhile is not None:
                meanwhile()
            return [function(item) for item in items]
        try:
            if self.scheduler == "processes":
                pool = self._process_pool()
                with sigint_held():
                    futures = [pool.submit(function, item) for item in items]
            else:
                client = self._dask()
                futures = client.map(function, items, pure=False)
            if meanwhile is not None:
                meanwhile()
            if self.scheduler == "processes":
                return [future.result() for future in futures]
            return client.gather(futures)
        except BaseException:
            self.close(now=True)
            raise

    def run(self, function: Callable, todo: dict, finished: Callable) -> None:
        """function(item) for each (key -> item) of `todo`; finished(key, result) as they complete."""
        if not todo:
            return
        if self.here:
            for key, item in todo.items():
                finished(key, function(item))
            return
        try:
            if self.scheduler == "processes":
                pool = self._process_pool()
                with sigint_held():
                    futures = {pool.submit(function, item): key for key, item in todo.items()}
                for future in concurrent.futures.as_completed(futures):
                    finished(futures[future], future.result())
            else:
                from distributed import as_completed

                client = self._dask()
                futures = {
                    client.submit(function, item, key=f"rabbit-drake-{key}", pure=False): key
                    for key, item in todo.items()
                }
                for future in as_completed(futures):
                    finished(futures[future], future.result())
        except BaseException:
            self.close(now=True)
            raise

    def _process_pool(self):
        if self._pool is None:
            _worker_init()  # spawned workers inherit this process's environment (before numpy loads)
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self.workers or os.cpu_count() or 1,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_ignore_sigint,
            )
        return self._pool

    def _dask(self):
        if self._client is None:
            try:
                from distributed import Client, LocalCluster
            except ImportError:
                raise ArgumentError(
                    "scheduler",
                    f"{self.scheduler!r} needs dask and distributed: pip install 'rabbit-drake[cluster]'",
                ) from None
            if self.scheduler == "dask-local":
                _worker_init()
                # The cluster's thread starts its processes: with SIGINT blocked, as they inherit.
                with sigint_held():
                    self._cluster = LocalCluster(
                        n_workers=self.workers or os.cpu_count() or 1,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                    )
                self._client = Client(self._cluster)
            else:
                self._client = Client(self.scheduler)
        return self._client


@contextlib.contextmanager
def workers_for(workers: int | Workers | None) -> Iterator[Workers]:
    """`workers` itself when it is `Workers` (left open), else a local pool of that many processes for
    the block (None or 1: this process); ArgumentError, before any work, for a bad number."""
    if isinstance(workers, Workers):
        yield workers
        return
    if workers is not None:
        check_workers(workers)
    with Workers("processes", 1 if workers is None else workers) as own:
        yield own


__all__ = ["SCHEDULERS", "Workers", "check_scheduler", "check_workers", "workers_for"]
