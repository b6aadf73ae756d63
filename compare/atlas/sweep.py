"""Run a regime atlas on Dask distributed and store it cell by cell.

The work is cut into tasks: the reference in strips of cells (one Omega value, every
alpha: a fraction of a second each), an engine configuration one cell per task (seconds).
Tasks run on a Dask cluster -- an embedded `distributed.LocalCluster` with one
single-threaded worker process per core by default, or a running scheduler at an address.
As each task finishes, the client writes its rows as one Parquet file of a hive-partitioned
dataset,

    OUT/cells/source=<source>/<task>.parquet

atomically (a temporary file renamed), so a sweep that is killed loses only the tasks in
flight and ``resume=True`` recomputes nothing that is on disk. ``OUT/sweep.json`` holds the
sweep's definition; a resumed sweep must match it. A task that raises on the cluster (a
worker lost, an engine that takes the process down) becomes rows with regime ``"failed"``
and the error, and the sweep goes on.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from reference import REFERENCE, Scenario
from reference.maps import region

from ..cluster import Call, as_finished, check_workers, dask_client
from ..engine_runs import EngineRun
from ..files import InputError, OutputError, atomic_write, prepare_outputs
from .cells import (
    INITIAL_STATES,
    REFERENCE_CONFIG,
    Axis,
    engine_rows,
    reference_rows,
    result_columns,
)

__all__ = [
    "CELLS_DIR",
    "SPEC_NAME",
    "Sweep",
    "SweepProgress",
    "Task",
    "dask_client",
    "load_rows",
    "run_sweep",
    "submit_tasks",
]

SPEC_NAME = "sweep.json"
CELLS_DIR = "cells"


@dataclass(frozen=True)
class Sweep:
    """What an atlas computes: the grid, the engines, the horizon and the initial states."""

    eta: float
    omega: Axis
    alpha: Axis
    engines: tuple[EngineRun, ...] = ()
    periods: int = 50
    states: tuple[str, ...] = tuple(INITIAL_STATES)
    max_multiple: int = 8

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
        unknown = [s for s in self.states if s not in INITIAL_STATES]
        if unknown or not self.states:
            raise InputError(
                f"states must name some of {list(INITIAL_STATES)}, got {list(self.states)}",
                field="states",
            )
        if not 1 <= self.max_multiple <= 64:
            raise InputError(
                f"max_multiple must be in [1, 64], got {self.max_multiple!r}", field="max_multiple"
            )

    def cells(self) -> list[tuple[int, int, float, float]]:
        """Every cell as (i_omega, i_alpha, Omega, alpha)."""
        om, al = self.omega.values(), self.alpha.values()
        return [(i, j, float(o), float(a)) for i, o in enumerate(om) for j, a in enumerate(al)]

    def tasks(self) -> list[Task]:
        """The tasks: the reference in strips of one Omega value (a 200-cell strip is ~0.05 s
        of work, so the scheduler's ~1 ms a task is negligible), then the engine cells,
        slowest (low Omega: long surface periods) first."""
        al = self.alpha.values()
        tasks = [
            Task(
                REFERENCE,
                f"omega-{i:04d}",
                [(i, j, float(o), float(a)) for j, a in enumerate(al)],
            )
            for i, o in enumerate(self.omega.values())
        ]
        tasks += [
            Task(run.slug, f"cell-{i:04d}-{j:04d}", [(i, j, o, a)], run)
            for i, j, o, a in self.cells()
            for run in self.engines
        ]
        return tasks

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

    @property
    def key(self) -> str:
        """The Dask key (unique in a sweep)."""
        return f"stickslip-{self.source}-{self.name}"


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
    rows: list[dict[str, Any]] = []
    for cell in task.cells:
        rows += engine_rows(
            task.engine,
            sweep.eta,
            cell,
            periods=sweep.periods,
            states=sweep.states,
            max_multiple=sweep.max_multiple,
        )
    return rows


def failed_rows(task: Task, sweep: Sweep, error: str) -> list[dict[str, Any]]:
    """Rows for a task that raised on the cluster: one per cell and state, regime
    ``"failed"`` with the error (initial states are not computed: they are NaN)."""
    config = REFERENCE_CONFIG if task.engine is None else asdict(task.engine)
    return [
        {
            "source": task.source,
            "i_omega": i,
            "i_alpha": j,
            "Omega": o,
            "alpha": a,
            "eta": sweep.eta,
            "region": int(region(alpha=a, Omega=o, eta=sweep.eta)),
            "state": state,
            "x0": np.nan,
            "v0": np.nan,
            **config,
            **result_columns(None, error, np.nan),
        }
        for i, j, o, a in task.cells
        for state in sweep.states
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


def prepare(sweep: Sweep, out: Path, *, resume: bool) -> None:
    """Create ``out`` and write or check ``sweep.json``.

    Raises
    ------
    OutputError
        ``out`` is not writable, or already holds a sweep and ``resume`` is False.
    InputError
        ``resume`` is True and ``out`` holds a different sweep.
    """
    spec_path = out / SPEC_NAME
    if resume and spec_path.exists():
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
        return
    if not resume and (spec_path.exists() or (out / CELLS_DIR).exists()):
        raise OutputError(
            f"{out} already holds a sweep; resume it, or choose another output directory",
            field="resume",
        )
    prepare_outputs(out, ())
    atomic_write(spec_path, lambda tmp: tmp.write_text(json.dumps(sweep.to_json(), indent=2)))


def _canonical(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` as it reads back from JSON (tuples become lists, NaN stays NaN)."""
    loaded: dict[str, Any] = json.loads(json.dumps(data))
    return loaded


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write one task's rows atomically (the ``source`` is the partition, not a column)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    frame = pd.DataFrame(rows).drop(columns=["source"])
    table = pa.Table.from_pandas(frame, preserve_index=False)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def load_rows(out: Path) -> pd.DataFrame:
    """Every row of the sweep stored in ``out``, sorted by source, cell and state."""
    cells = out / CELLS_DIR
    if not cells.is_dir():
        raise InputError(f"{out} holds no atlas rows (no {CELLS_DIR}/ directory)")
    frame = pd.read_parquet(cells)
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
) -> pd.DataFrame:
    """Run ``sweep`` on Dask, storing each task's rows as it finishes; return every row.

    Parameters
    ----------
    sweep : Sweep
    out : Path
        Output directory (``sweep.json`` and ``cells/``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``); by default an embedded
        `LocalCluster` with ``workers`` single-threaded processes.
    resume : bool
        Continue the sweep stored in ``out``: only the tasks not on disk run.
    workers : int, optional
        LocalCluster size (default: the machine's cores).
    progress : SweepProgress, optional

    Raises
    ------
    InputError, OutputError
        Bad arguments, an unreachable scheduler, an output directory in the way.
    """
    sweep.validate()
    check_workers(workers)
    out = Path(out)
    prepare(sweep, out, resume=resume)
    tasks = sweep.tasks()
    pending = [t for t in tasks if not t.path(out).exists()]
    bar = progress if progress is not None else _Silent()
    bar.start(len(tasks), len(tasks) - len(pending))
    if pending:
        with dask_client(scheduler, workers) as client:
            for task, rows in submit_tasks(client, pending, sweep):
                write_rows(task.path(out), rows)
                bar.finished(task, rows)
    return load_rows(out)


def submit_tasks(
    client: Any, tasks: list[Task], sweep: Sweep
) -> Iterator[tuple[Task, list[dict[str, Any]]]]:
    """Submit ``tasks`` and yield (task, rows) as each finishes, failed ones included."""
    calls = [Call(task, run_task, (task, sweep), task.key) for task in tasks]
    for task, rows, error in as_finished(client, calls):
        yield task, rows if error is None else failed_rows(task, sweep, error)
