"""Run a regime atlas on Dask distributed and store it cell by cell.

The work is cut into tasks: the reference in strips of cells (one Omega value, every
alpha: a fraction of a second each), an engine configuration one cell per task (seconds)
-- or, for an engine whose runs batch (`engines.Engine.batched`, where ``Sweep.batch``),
in strips of up to `BATCH_CELLS` cells of one Omega, every state of the strip one batch.
Tasks run on a Dask cluster -- an embedded `distributed.LocalCluster` with one
single-threaded worker process per core by default, or a running scheduler at an address.
As each task finishes, the client writes its rows as one Parquet file of a hive-partitioned
dataset,

    OUT/cells/source=<source>/<task>.parquet

atomically (a temporary file renamed; a task with no rows is a file with none), so a sweep
that is killed loses only the tasks in flight and ``resume=True`` recomputes nothing that
is on disk but a file that cannot be read. ``OUT/sweep.json`` holds the sweep's definition,
written once the cluster is reached; a resumed sweep must match it. One run at a time
holds ``OUT`` (`compare.files.claim_output`). Tasks are submitted a bounded window at a
time (`compare.cluster.as_finished`), under Dask keys of their own run.

A task that fails on the cluster (it raises, or an engine takes its worker process down)
becomes rows with regime ``"failed"`` and the error, one per initial state of its cells,
and the sweep goes on. A cluster that stops running the tasks -- a lost scheduler or
connection -- is an interruption (`compare.cluster.ClusterInterrupted`): the tasks in
flight are not written, and ``resume=True`` computes them.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable, Iterable, Iterator
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from reference import REFERENCE, Scenario
from reference.cycles import SlidingCycle
from reference.maps import g0

from ..cluster import Call, as_finished, check_workers, dask_client
from ..engine_runs import EngineRun, no_repeats
from ..files import InputError, OutputError, atomic_write, claim_output, prepare_outputs
from .cells import (
    INITIAL_STATES,
    REFERENCE_CONFIG,
    ROW_COLUMNS,
    Axis,
    engine_rows,
    engine_strip_rows,
    failed_rows,
    reference_rows,
)

__all__ = [
    "BATCH_CELLS",
    "CELLS_DIR",
    "ROW_SCHEMA",
    "SPEC_NAME",
    "Sweep",
    "SweepProgress",
    "Task",
    "check_resumable",
    "dask_client",
    "load_rows",
    "run_sweep",
    "submit_tasks",
]

SPEC_NAME = "sweep.json"
CELLS_DIR = "cells"
#: The most cells of one Omega a batched engine task runs together (every state of each,
#: up to 5 a cell: batches of 32-40 states). Measured (`python -m compare.bench.batch_speed`,
#: mjx switch, 2026-12-15 on the shared 2-core machine, medians of 3): a batch of 24 states
#: steps 3.0x the state-steps per second of its states one at a time (4.2e4 against 1.4e4),
#: one of 8 only 1.35x. Not more: a batch goes on until its last state stops, and it holds
#: every state's outputs (21 B a state-step: 40 states of 50 periods at Omega 0.05, ~1e6
#: steps each, hold 0.8 GB).
BATCH_CELLS = 8
#: The schema of a task's file: every row column but ``source``, the partition.
ROW_SCHEMA = pa.schema(
    [(name, {int: pa.int64(), float: pa.float64(), str: pa.string()}[kind])
     for name, kind in ROW_COLUMNS.items() if name != "source"]
)  # fmt: skip


@dataclass(frozen=True)
class Sweep:
    """What an atlas computes: the grid, the engines, the horizon and the initial states.

    ``early_stop``: an engine state stops once its sections settle (`engine_state`),
    else it runs all ``periods``. ``batch``: an engine whose runs batch runs the states of
    a strip of cells together (`engine_strip_rows`; the same rows, given the same
    trajectories), else each cell is a task of its own and each state a run.
    """

    eta: float
    omega: Axis
    alpha: Axis
    engines: tuple[EngineRun, ...] = ()
    periods: int = 50
    states: tuple[str, ...] = tuple(INITIAL_STATES)
    max_multiple: int = 8
    early_stop: bool = True
    batch: bool = True

    def validate(self) -> None:
        """Check every field.

        Raises
        ------
        InputError
            Naming the field (``field``), the expected and the actual value.
        """
        if not (np.isfinite(self.eta) and 0.0 <= self.eta <= 1.0):
            raise InputError(f"eta must be in [0, 1], got {self.eta!r}", field="eta")
        self.omega.validate()
        self.alpha.validate()
        # every cell has the wiper's block and spring: one natural period, one dt bound
        cell = Scenario.from_dimensionless(alpha=1.0, Omega=1.0, eta=self.eta)
        for run in self.engines:
            run.validate(cell)
        if not 1 <= self.periods <= 100_000:
            raise InputError(
                f"periods must be in [1, 100000], got {self.periods!r}", field="periods"
            )
        no_repeats([run.slug for run in self.engines], "engines")
        unknown = [s for s in self.states if s not in INITIAL_STATES]
        if unknown or not self.states:
            raise InputError(
                f"states must name some of {list(INITIAL_STATES)}, got {list(self.states)}",
                field="states",
            )
        no_repeats(self.states, "states")
        if not self._has_rows():
            raise InputError(
                f"states {list(self.states)} exist in no cell of this grid: the sliding cycle "
                "(eqs. 18-21) needs alpha >= g0(Omega, eta) (eq. 22); add another state or "
                "larger alpha",
                field="states",
            )
        if not 1 <= self.max_multiple <= 64:
            raise InputError(
                f"max_multiple must be in [1, 64], got {self.max_multiple!r}", field="max_multiple"
            )

    def _has_rows(self) -> bool:
        """Whether some cell has one of the states: every state exists everywhere but the
        sliding cycle, which needs alpha >= g0 (eq. 22) and eqs. 20-21."""
        if any(state != "cycle" for state in self.states):
            return True
        al = self.alpha.values()
        for omega in self.omega.values():
            for alpha in al[al >= g0(Omega=omega, eta=self.eta)]:
                cell = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=self.eta)
                if SlidingCycle.of(cell).exists:
                    return True
        return False

    def cells(self) -> Iterator[tuple[int, int, float, float]]:
        """Every cell as (i_omega, i_alpha, Omega, alpha), Omega by Omega."""
        al = self.alpha.values()
        for i, o in enumerate(self.omega.values()):
            for j, a in enumerate(al):
                yield i, j, float(o), float(a)

    def tasks(self) -> Iterator[Task]:
        """The tasks, one at a time (a grid's may be millions): the reference in strips of
        one Omega value (a 200-cell strip is ~0.05 s of work, so the scheduler's ~1 ms a
        task is negligible), then the engine cells, slowest (low Omega: long surface
        periods) first -- one cell a task, or for a run that batches (`batches`) a strip
        of `BATCH_CELLS` cells at most a task."""
        al = self.alpha.values()

        def strip(i: int, omega: float) -> list[tuple[int, int, float, float]]:
            return [(i, j, float(omega), float(a)) for j, a in enumerate(al)]

        for i, o in enumerate(self.omega.values()):
            yield Task(REFERENCE, f"omega-{i:04d}", strip(i, o))
        for i, o in enumerate(self.omega.values()):
            cells = strip(i, o)
            for j, cell in enumerate(cells):
                for run in self.engines:
                    if not self.batches(run):
                        yield Task(run.slug, f"cell-{i:04d}-{j:04d}", [cell], run)
                    elif j % BATCH_CELLS == 0:
                        part = cells[j : j + BATCH_CELLS]
                        yield Task(run.slug, f"strip-{i:04d}-{j:04d}", part, run)

    def batches(self, run: EngineRun) -> bool:
        """Whether ``run``'s tasks are strips of cells run as one batch: the sweep's
        ``batch``, and an engine whose runs batch."""
        return self.batch and run.batched

    def task_count(self) -> int:
        """How many tasks `tasks` yields."""
        batched = sum(self.batches(run) for run in self.engines)
        per_strip = self.alpha.count * (len(self.engines) - batched)
        per_strip += batched * -(-self.alpha.count // BATCH_CELLS)
        return self.omega.count * (1 + per_strip)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready description (the content of ``sweep.json``)."""
        data = asdict(self)
        data["engines"] = [asdict(c) for c in self.engines]
        data["states"] = list(self.states)
        return data


@dataclass(frozen=True)
class Task:
    """One unit of work: the cells of one source, stored as one Parquet file."""

    source: str
    name: str
    cells: list[tuple[int, int, float, float]] = field(hash=False)
    engine: EngineRun | None = None

    def path(self, out: Path) -> Path:
        """Where the task's rows are stored."""
        return out / CELLS_DIR / f"source={self.source}" / f"{self.name}.parquet"

    def key(self, token: str) -> str:
        """The Dask key in the run ``token``: unique on a scheduler that other sweeps, or
        other runs of this one, share (the same key would be taken for the same task)."""
        return f"stickslip-{token}-{self.source}-{self.name}"


def run_task(task: Task, sweep: Sweep) -> list[dict[str, Any]]:
    """Compute one task's rows (on a worker)."""
    if task.engine is None:
        return reference_rows(
            sweep.eta,
            task.cells,
            periods=sweep.periods,
            states=sweep.states,
            max_multiple=sweep.max_multiple,
        )
    if sweep.batches(task.engine):
        return engine_strip_rows(
            task.engine,
            sweep.eta,
            task.cells,
            periods=sweep.periods,
            states=sweep.states,
            max_multiple=sweep.max_multiple,
            early_stop=sweep.early_stop,
        )
    rows: list[dict[str, Any]] = []
    for cell in task.cells:
        rows += engine_rows(
            task.engine,
            sweep.eta,
            cell,
            periods=sweep.periods,
            states=sweep.states,
            max_multiple=sweep.max_multiple,
            early_stop=sweep.early_stop,
        )
    return rows


def task_failed_rows(task: Task, sweep: Sweep, error: str) -> list[dict[str, Any]]:
    """The rows of a task that failed on the cluster: its cells' `failed_rows`, one per
    initial state that exists in each cell."""
    config = REFERENCE_CONFIG if task.engine is None else task.engine.columns
    return [
        row
        for cell in task.cells
        for row in failed_rows(task.source, config, sweep.eta, cell, sweep.states, error)
    ]


class SweepProgress(Protocol):
    """What `run_sweep` tells its caller (the CLI draws a progress bar from it)."""

    def start(self, total: int, done: int) -> None:
        """``total`` tasks, ``done`` of them already on disk (resumed)."""

    def finished(self, task: Task, rows: list[dict[str, Any]]) -> None:
        """A task's rows are on disk."""


class _Silent:
    def start(self, total: int, done: int) -> None:
        pass

    def finished(self, task: Task, rows: list[dict[str, Any]]) -> None:
        pass


def prepare(sweep: Sweep, out: Path, *, resume: bool) -> bool:
    """Check ``out`` for ``sweep``: create it for a new sweep, or check the stored
    ``sweep.json`` of one to resume. Whether the sweep is new (its ``sweep.json`` is
    still to be written: `run_sweep` writes it once the cluster is reached, so that a
    sweep that never started leaves nothing in the way of a retry).

    Raises
    ------
    OutputError
        ``out`` is not writable, or already holds a sweep and ``resume`` is False.
    InputError
        ``resume`` is True and ``out`` holds no sweep, or a different one.
    """
    spec_path = out / SPEC_NAME
    if resume:
        check_resumable(out)
        try:
            stored = json.loads(spec_path.read_text())
        except (OSError, ValueError) as exc:
            raise OutputError(f"{spec_path}: cannot read the sweep to resume ({exc})") from None
        current = _canonical(sweep.to_json())
        if stored != current:
            diff = sorted(
                k for k in stored.keys() | current.keys() if stored.get(k) != current.get(k)
            )
            raise InputError(
                f"{out} holds a different sweep (differs in {', '.join(diff)}); "
                "give the same arguments, or choose another output directory",
                field="resume",
            )
        return False
    if spec_path.exists() or (out / CELLS_DIR).exists():
        raise OutputError(
            f"{out} already holds a sweep; resume it, or choose another output directory",
            field="resume",
        )
    prepare_outputs(out, ())
    return True


def check_resumable(out: Path) -> None:
    """Refuse to resume a directory without ``sweep.json``: its rows, if any, could be of
    any sweep.

    Raises
    ------
    InputError
        ``field = "resume"``.
    """
    if (out / SPEC_NAME).is_file():
        return
    there = (
        "replace its rows with --force"
        if (out / CELLS_DIR).exists()
        else "start the sweep without --resume"
    )
    raise InputError(
        f"resume needs {out / SPEC_NAME}, the definition of the sweep to continue, and "
        f"there is none; {there}",
        field="resume",
    )


def _canonical(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` as it reads back from JSON (tuples become lists, NaN stays NaN)."""
    loaded: dict[str, Any] = json.loads(json.dumps(data))
    return loaded


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write one task's rows atomically with `ROW_SCHEMA` (the ``source`` is the
    partition, not a column); a task without rows is a file without rows."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pylist(rows, schema=ROW_SCHEMA)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def _stored(out: Path) -> Iterator[Path]:
    """The task files in ``out``, one at a time (a directory may hold millions)."""
    cells = out / CELLS_DIR
    if not cells.is_dir():
        return
    with os.scandir(cells) as sources:
        for source in sources:
            if not (source.is_dir() and source.name.startswith("source=")):
                continue
            with os.scandir(source.path) as files:
                for file in files:
                    if file.name.endswith(".parquet") and not file.name.startswith("."):
                        yield Path(file.path)


def _drop_unreadable(out: Path, note: Callable[[str], None]) -> int:
    """Check every stored task file of ``out``; remove those that cannot be read as a
    task's rows (truncated, damaged) so that they are computed again, and say so in one
    line. The number of readable ones."""
    good, bad, example = 0, 0, ""
    for path in _stored(out):
        try:
            readable = pq.read_schema(path).names == ROW_SCHEMA.names
            why = "not a table of atlas rows"
        except (OSError, pa.ArrowException) as exc:
            readable, why = False, str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if readable:
            good += 1
            continue
        bad += 1
        example = example or f"{path.relative_to(out)}: {why}"
        path.unlink()
    if bad:
        files = "file" if bad == 1 else "files"
        note(f"{bad} unreadable task {files} in {out / CELLS_DIR} ({example}); recomputing")
    return good


def load_rows(out: Path) -> pd.DataFrame:
    """Every row of the sweep stored in ``out``, sorted by source, cell and state.

    Raises
    ------
    InputError
        ``out`` holds no rows.
    OutputError
        A task file cannot be read (``resume`` recomputes it).
    """
    cells = out / CELLS_DIR
    if not cells.is_dir():
        raise InputError(f"{out} holds no atlas rows (no {CELLS_DIR}/ directory)")
    try:
        frame = pd.read_parquet(cells)
    except (OSError, pa.ArrowException) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise OutputError(
            f"cannot read the atlas rows in {cells} ({why}); resume the sweep to recompute "
            "the task files that cannot be read"
        ) from None
    frame["source"] = frame["source"].astype(str)
    order = {s: k for k, s in enumerate(INITIAL_STATES)}
    frame["_state"] = frame["state"].map(order)
    frame = frame.sort_values(["source", "i_omega", "i_alpha", "_state"], kind="stable")
    return frame.drop(columns=["_state"]).reset_index(drop=True)


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    scheduler: str | None = None,
    resume: bool = False,
    workers: int | None = None,
    progress: SweepProgress | None = None,
    note: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Run ``sweep`` on Dask, storing each task's rows as it finishes; return every row.

    ``out`` is claimed for the length of the run (`compare.files.claim_output`).

    Parameters
    ----------
    sweep : Sweep
    out : Path
        Output directory (``sweep.json`` and ``cells/``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``); by default an embedded
        `LocalCluster` with ``workers`` single-threaded processes.
    resume : bool
        Continue the sweep stored in ``out``: only the tasks not on disk run, and those
        whose files cannot be read.
    workers : int, optional
        LocalCluster size (default: the machine's cores).
    progress : SweepProgress, optional
    note : callable, optional
        Receives a line to show a person: the unreadable task files a resumed sweep
        recomputes.

    Raises
    ------
    InputError, OutputError
        Bad arguments, an unreachable scheduler or one without workers, an output
        directory in the way or in use by another run.
    ClusterInterrupted
        The cluster stopped running the tasks (a lost scheduler): the finished ones are
        on disk, and ``resume`` continues.
    """
    sweep.validate()
    check_workers(workers)
    out = Path(out)
    if resume:
        check_resumable(out)  # before the claim creates the directory
    bar = progress if progress is not None else _Silent()
    with claim_output(out):
        new = prepare(sweep, out, resume=resume)
        done = 0 if new else _drop_unreadable(out, note or (lambda line: None))
        total = sweep.task_count()
        # the cluster only for tasks left to run; the spec and the bar once it is reached
        with dask_client(scheduler, workers) if done < total else nullcontext() as client:
            if new:
                atomic_write(
                    out / SPEC_NAME,
                    lambda tmp: tmp.write_text(json.dumps(sweep.to_json(), indent=2)),
                )
            bar.start(total, done)
            if client is not None:
                pending = (task for task in sweep.tasks() if not task.path(out).exists())
                for task, rows in submit_tasks(client, pending, sweep):
                    write_rows(task.path(out), rows)
                    bar.finished(task, rows)
        return load_rows(out)


def submit_tasks(
    client: Any, tasks: Iterable[Task], sweep: Sweep, *, token: str | None = None
) -> Iterator[tuple[Task, list[dict[str, Any]]]]:
    """Submit ``tasks`` (a bounded window at a time: `as_finished`) under the Dask keys of
    the run ``token`` (default: a new one) and yield (task, rows) as each finishes, failed
    ones included (`task_failed_rows`).

    Raises
    ------
    ClusterInterrupted
        The cluster stopped running them (`as_finished`).
    """
    token = token if token is not None else uuid.uuid4().hex[:12]
    calls = (Call(task, run_task, (task, sweep), task.key(token)) for task in tasks)
    for task, rows, error in as_finished(client, calls):
        yield task, rows if error is None else task_failed_rows(task, sweep, error)
