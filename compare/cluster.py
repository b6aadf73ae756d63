"""The Dask cluster that the suite and the atlas sweep run their tasks on.

`dask_client` connects to a running scheduler (``tcp://host:port``) or starts an embedded
`distributed.LocalCluster` with one single-threaded worker process per core, closed on
exit. The embedded workers are quiet: their standard output and error go to
``/dev/null`` (an engine's own prints and the workers' logging would otherwise draw over
the progress bar) and they ignore SIGINT, so that Ctrl-C in a terminal, which reaches the
whole process group, interrupts only the runner, which then closes the cluster. A
scheduler is used only once a worker has joined it (`WORKERS_TIMEOUT`).

`as_finished` submits calls, most important first, a bounded window of them at a time
(the client's memory does not grow with their number), and yields each result as it
comes. A call that fails is an error beside its tag; a cluster that stops running the
calls -- a lost scheduler or connection to it, no worker left, calls cancelled from
elsewhere -- is `ClusterInterrupted`: the calls in flight have no result, neither a
value nor an error of their own.
"""

from __future__ import annotations

import itertools
import logging
import os
import signal
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import CancelledError
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from .files import InputError

__all__ = [
    "WORKERS_TIMEOUT",
    "Call",
    "ClusterInterrupted",
    "as_finished",
    "check_workers",
    "dask_client",
    "dask_setup",
]

T = TypeVar("T")

#: Seconds a scheduler may go without a worker: before the first joins, or mid-run.
WORKERS_TIMEOUT = 30.0
#: Calls in flight per worker thread, and at least: enough to keep every worker busy
#: while results travel back, and a bound on the client's memory however many calls.
IN_FLIGHT_PER_THREAD = 4
MIN_IN_FLIGHT = 64
#: Seconds between looks at the cluster while no result comes.
POLL = 0.02
#: Seconds a result may take to arrive before the cluster is looked at again (it was
#: lost with its worker and waits for one, or it is a large one on a slow network).
FETCH_WAIT = 10.0


class ClusterInterrupted(RuntimeError):
    """The cluster stopped running a run's calls through no fault of theirs: the
    scheduler, or the connection to it, was lost; no worker was left for
    `WORKERS_TIMEOUT`; or the calls were cancelled from elsewhere. The calls in flight
    have no results; a run that keeps its finished results can be taken up again."""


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
        On entering, when the scheduler cannot be reached or no worker joins it within
        `WORKERS_TIMEOUT` (``field = "scheduler"``).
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
            try:
                self.client.wait_for_workers(1, timeout=WORKERS_TIMEOUT)
            except TimeoutError:
                self.client.close()
                raise InputError(
                    f"scheduler {self.scheduler} has no workers: none joined within "
                    f"{WORKERS_TIMEOUT:g} s (start some: dask worker {self.scheduler})",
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

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        # Quiet when leaving on an exception (Ctrl-C, a lost scheduler): the calls given up
        # are logged by Dask as it closes ("Couldn't gather keys", a cut-short reconnection's
        # traceback), and the caller reports the interruption itself, in one line.
        lost = self.client is not None and self.client.status != "running"
        if kind is not None or lost:
            logging.disable(logging.ERROR)
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            logging.disable(logging.NOTSET)


@dataclass(frozen=True)
class Call(Generic[T]):
    """One task: ``function(*args)`` under the Dask key ``key``, known to the caller as
    ``tag``."""

    tag: T
    function: Callable[..., Any]
    args: tuple[Any, ...]
    key: str


def as_finished(
    client: Any, calls: Iterable[Call[T]], *, window: int | None = None
) -> Iterator[tuple[T, Any, str | None]]:
    """Submit ``calls`` in their order of importance (the first ones first: they get the
    highest priorities) and yield ``(tag, result, error)`` as each finishes.

    ``error`` is None, or for a call that failed on the cluster (it raised, or its worker
    died under it: a crash in an engine's C code) ``"Type: message"`` with ``result``
    None. At most ``window`` calls are in flight (default: `IN_FLIGHT_PER_THREAD` per
    worker thread, at least `MIN_IN_FLIGHT`); the next ones are taken from ``calls`` as
    results come, so ``calls`` may be a generator of any length. On exit, early or not,
    the calls still in flight are cancelled.

    Raises
    ------
    ClusterInterrupted
        When the cluster stops running the calls: the calls in flight are not yielded.
    """
    from distributed import as_completed

    if window is None:
        threads = sum(client.nthreads().values())
        window = max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * threads)
    queue = enumerate(calls)
    tags: dict[Any, T] = {}
    done = as_completed(loop=client.loop)

    def top_up() -> None:
        for i, call in itertools.islice(queue, max(window - len(tags), 0)):
            future = client.submit(
                call.function, *call.args, key=call.key, pure=False, retries=0, priority=-i
            )
            tags[future] = call.tag
            done.add(future)

    watch = _Watch(client)
    try:
        top_up()
        while tags:
            batch = done.next_batch(block=False)
            if not batch:
                watch.idle()
                time.sleep(POLL)
                continue
            watch.busy()
            for future in batch:
                result, error = _outcome(future, watch)
                yield tags.pop(future), result, error
                future.release()
            top_up()
    finally:
        if tags and client.status == "running":
            client.cancel(list(tags))


def _outcome(future: Any, watch: _Watch) -> tuple[Any, str | None]:
    """A finished call's (result, None), or (None, "Type: message") when it failed.

    A result lost with its worker before it was fetched is computed again once a worker
    is back: it is waited for while the cluster is watched (`_Watch.idle`).

    Raises
    ------
    ClusterInterrupted
        The call was cancelled (not by this run), or its result cannot be fetched.
    """
    while True:
        try:
            return future.result(timeout=FETCH_WAIT), None
        except CancelledError as exc:  # not the call's doing
            raise ClusterInterrupted(_cancelled(exc)) from None
        except Exception as exc:
            if future.status == "error":  # raised by the call, or its worker died under it
                return None, f"{type(exc).__name__}: {exc}"
            if isinstance(exc, TimeoutError):  # not finished yet (TimeoutError is an OSError)
                watch.idle()
                continue
            if isinstance(exc, OSError):  # distributed's CommClosedError among them
                raise ClusterInterrupted("lost the connection to the Dask scheduler") from None
            raise ClusterInterrupted(f"cannot fetch a result ({exc})") from None


def _cancelled(exc: CancelledError) -> str:
    """Why a call was cancelled, in words."""
    if getattr(exc, "reason", "") == "scheduler-connection-lost":
        return "lost the connection to the Dask scheduler"
    return f"a task was cancelled on the cluster, not by this run ({exc})"


class _Watch:
    """Whether the cluster still runs the calls while no result comes: the client is
    connected, and some worker has been there in the last `WORKERS_TIMEOUT` seconds
    (looked at once a second)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.next_look = time.monotonic()
        self.no_workers_since: float | None = None

    def busy(self) -> None:
        self.no_workers_since = None

    def idle(self) -> None:
        if self.client.status != "running":
            raise ClusterInterrupted("lost the connection to the Dask scheduler")
        now = time.monotonic()
        if now < self.next_look:
            return
        self.next_look = now + 1.0
        try:
            workers = len(self.client.nthreads())
        except OSError as exc:
            raise ClusterInterrupted(f"lost the connection to the Dask scheduler ({exc})") from None
        if workers:
            self.no_workers_since = None
            return
        if self.no_workers_since is None:
            self.no_workers_since = now
        if now - self.no_workers_since >= WORKERS_TIMEOUT:
            raise ClusterInterrupted(
                f"the Dask scheduler has had no workers for {WORKERS_TIMEOUT:g} s"
            )
