"""The Dask cluster that the suite and the atlas sweep run their tasks on.

`dask_client` connects to a running scheduler (``tcp://host:port``) or starts an embedded
`distributed.LocalCluster` with one single-threaded worker process per core, closed on
exit. The embedded workers are quiet: their standard output and error go to
``/dev/null`` (an engine's own prints and the workers' logging would otherwise draw over
the progress bar) and they ignore SIGINT, so that Ctrl-C in a terminal, which reaches the
whole process group, interrupts only the runner, which then closes the cluster.
`as_finished` submits calls, most important first, and yields each result as it comes.
"""

from __future__ import annotations

import logging
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from .files import InputError

__all__ = ["Call", "as_finished", "check_workers", "dask_client", "dask_setup"]

T = TypeVar("T")


def check_workers(workers: int | None) -> None:
    """Check a LocalCluster size: None (the machine's cores) or an integer >= 1.

    Raises
    ------
    InputError
        ``field = "workers"``.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):  # fmt: skip
        raise InputError(f"workers must be an integer >= 1, got {workers!r}", field="workers")


def dask_setup(worker: Any) -> None:
    """Quiet an embedded worker as it starts (this module is its Dask preload): stdout and
    stderr to /dev/null, SIGINT ignored. Dask calls it in the worker process's main thread,
    where signal handlers are set."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    null = os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):
        os.dup2(null, fd)
    os.close(null)


class dask_client:
    """A Dask client on ``scheduler``, or on an embedded LocalCluster (closed on exit).

    Parameters
    ----------
    scheduler : str or None
        Address of a running scheduler (``tcp://host:port``); None starts a LocalCluster.
    workers : int or None
        LocalCluster size (default: the machine's cores); ignored with ``scheduler``.

    Raises
    ------
    InputError
        On entering, when the scheduler cannot be reached (``field = "scheduler"``).
    """

    def __init__(self, scheduler: str | None, workers: int | None) -> None:
        self.scheduler, self.workers = scheduler, workers
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            try:
                self.client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(
                    f"cannot connect to the scheduler {self.scheduler!r} ({exc})",
                    field="scheduler",
                ) from None
            return self.client
        n = self.workers if self.workers is not None else (os.cpu_count() or 1)
        self.cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            # no dashboard, and its HTTP server (health checks) on a free loopback port
            # instead of 8787, which another cluster may hold
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            host="127.0.0.1",
            silence_logs=logging.ERROR,
            preload=[__name__],  # dask_setup, in each worker process
        )
        self.client = Client(self.cluster)
        return self.client

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@dataclass(frozen=True)
class Call(Generic[T]):
    """One task: ``function(*args)`` under the Dask key ``key``, known to the caller as
    ``tag``."""

    tag: T
    function: Callable[..., Any]
    args: tuple[Any, ...]
    key: str


def as_finished(client: Any, calls: Sequence[Call[T]]) -> Iterator[tuple[T, Any, str | None]]:
    """Submit ``calls`` (the first ones first: they get the highest priorities) and yield
    ``(tag, result, error)`` as each finishes: ``error`` is None, or for a call that raised
    on the cluster (a lost worker, a crash in an engine's C code) ``"Type: message"`` with
    ``result`` None. On exit, early or not, the calls still pending are cancelled.
    """
    from distributed import as_completed

    futures = {
        client.submit(
            call.function, *call.args, key=call.key, pure=False, retries=0,
            priority=len(calls) - i,
        ): call.tag
        for i, call in enumerate(calls)
    }  # fmt: skip
    try:
        for future in as_completed(futures):
            tag = futures[future]
            try:
                result, error = future.result(), None
            except Exception as exc:
                result, error = None, f"{type(exc).__name__}: {exc}"
            yield tag, result, error
            future.release()
    finally:
        client.cancel(list(futures))
