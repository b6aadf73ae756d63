"""The suite runner: solve each scenario exactly, run the engines, keep every row on disk.

For each scenario the reference is solved once (`reference.solve`) and sampled on each
engine run's own time grid; every engine variant x friction mode x profile x dt is run,
summarised by `compare.metrics.summarize`, and appended to ``results.parquet`` as soon as
it finishes (temporary file + atomic rename), so an interrupted suite leaves the finished
rows readable. A failed engine run is a row with its message, never a crash. One rerun
recording per scenario and, at the end, the HTML report complete the output directory.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from engines import PROFILES
from reference import Solution, Trajectory, solve
from reference.maps import region

from ..engine_runs import EngineRun, expand, installed_engines
from ..files import atomic_write, prepare_outputs
from ..metrics import summarize
from . import report
from .recording import Recording
from .suite_file import Suite, SuiteScenario

__all__ = [
    "Outputs",
    "Progress",
    "ResultsFile",
    "horizon",
    "plan",
    "run_suite",
    "time_grid",
]

RESULTS_NAME = "results.parquet"
REPORT_NAME = "report.html"


class Progress(Protocol):
    """What the runner tells its caller (the CLI draws progress bars from it)."""

    def start(self, total: int) -> None:
        """``total`` engine runs are planned."""

    def running(self, label: str) -> None:
        """A step (a reference solve, an engine run, a recording) begins."""

    def finished(self, row: dict[str, Any]) -> None:
        """An engine run's row is on disk."""


class _Silent:
    def start(self, total: int) -> None:
        pass

    def running(self, label: str) -> None:
        pass

    def finished(self, row: dict[str, Any]) -> None:
        pass


@dataclass(frozen=True)
class Outputs:
    """Where a suite's files go."""

    directory: Path
    results: Path
    report: Path
    recordings: dict[str, Path]

    @classmethod
    def for_suite(cls, suite: Suite, directory: str | Path) -> Outputs:
        """The paths of ``suite``'s outputs under ``directory`` (one recording per scenario)."""
        d = Path(directory)
        recordings = {sc.name: d / f"{sc.name}.rrd" for sc in suite.scenarios}
        return cls(d, d / RESULTS_NAME, d / REPORT_NAME, recordings)

    def prepare(self, *, force: bool = False) -> None:
        """Create the directory; check it is writable and holds none of the outputs -- or,
        with ``force``, remove those it holds (and only those: `prepare_outputs`)."""
        paths = (self.results, self.report, *self.recordings.values())
        prepare_outputs(self.directory, paths, force=force)


class ResultsFile:
    """``results.parquet``, rewritten atomically after every appended row."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows: list[dict[str, Any]] = []

    def append(self, row: dict[str, Any]) -> None:
        """Add ``row`` and replace the file with one holding every row so far."""
        self.rows.append(row)
        atomic_write(self.path, lambda tmp: self.frame().to_parquet(tmp, index=False))

    def frame(self) -> pd.DataFrame:
        """The rows as a table (metrics missing from failed rows are NaN)."""
        return pd.DataFrame(self.rows)


def plan(spec: SuiteScenario, engines: Sequence[str]) -> list[EngineRun]:
    """Every run of ``spec`` on ``engines``, after the scenario's own filters."""
    variants = [v for v in engines if spec.engines is None or v in spec.engines]
    runs, _ = expand(
        variants,
        frictions="all" if spec.frictions is None else spec.frictions,
        profiles=spec.profiles or PROFILES,
        dts=spec.dts,
    )
    return runs


@dataclass
class SuiteRun:
    """What a finished suite left: the rows and the files written."""

    outputs: Outputs
    results: pd.DataFrame
    figures: dict[str, list[report.Figure]] = field(default_factory=dict)


def run_suite(
    suite: Suite,
    out_dir: str | Path,
    *,
    engines: Sequence[str] | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> SuiteRun:
    """Run ``suite`` and write ``results.parquet``, one ``.rrd`` per scenario, ``report.html``.

    Every run is a row of ``results.parquet`` and a source of its scenario's recording
    (written as the runs come); the overlay figures of a scenario hold its runs at the
    finest dt (the coarser ones are the error-vs-dt points).

    Parameters
    ----------
    suite : Suite
        The scenarios.
    out_dir : str or Path
        Output directory; created if needed; must hold none of the outputs yet.
    engines : sequence of str, optional
        Engine variants (`engines.REGISTRY` names); default every installed one.
    progress : Progress, optional
        Receives the plan size, each step as it starts and each row once it is on disk.
        An exception it raises (e.g. KeyboardInterrupt) stops the suite; the rows
        finished so far stay in ``results.parquet``.
    force : bool
        Reuse an output directory that holds a previous run's outputs: remove them (only
        the files this suite writes, and their temporaries) before starting.

    Raises
    ------
    InputError
        For an unknown or uninstalled engine (``field = "engines"``), or a scenario's dt
        above an engine's bound (``field = "dt"``).
    OutputError
        When the output directory cannot be written or (without ``force``) already holds
        an output.
    """
    progress = progress or _Silent()
    chosen = installed_engines(engines)
    outputs = Outputs.for_suite(suite, out_dir)
    plans = [(spec, plan(spec, chosen)) for spec in suite.scenarios]
    for spec, jobs in plans:
        for job in jobs:
            job.validate(spec.scenario)
    outputs.prepare(force=force)  # after every check: bad input leaves earlier outputs
    progress.start(sum(len(jobs) for _, jobs in plans))
    table = ResultsFile(outputs.results)
    figures: dict[str, list[report.Figure]] = {}
    for spec, jobs in plans:
        progress.running(f"{spec.name}: exact reference")
        start = time.perf_counter()
        sol = solve(spec.scenario, horizon(spec), x0=spec.x0_si, v0=spec.v0_si)
        base = _scenario_columns(suite, spec, time.perf_counter() - start)
        reference = sol.sample(time_grid(spec))
        path = outputs.recordings[spec.name]
        runs = []  # the finest-dt runs: the coarser ones only add points to error vs dt
        with Recording(path, spec.name, reference, sol.events, jobs) as recording:
            for job in jobs:
                progress.running(f"{spec.name}: {job.label}")
                run, row = _run_job(spec, sol, job)
                recording.add(job, run)
                if job.dt == spec.dts[0]:
                    runs.append(run)
                table.append({**base, **row})
                progress.finished(table.rows[-1])
            progress.running(f"{spec.name}: recording")
        figures[spec.name] = report.scenario_figures(spec, sol, runs)
    progress.running("report")
    results = table.frame()
    report.write_report(outputs.report, suite, results, figures)
    return SuiteRun(outputs, results, figures)


def horizon(spec: SuiteScenario) -> float:
    """The latest time an engine run of ``spec`` reaches: its last step may end past t_end."""
    return max(math.ceil(spec.t_end / dt - 1e-9) * dt for dt in spec.dts)


def time_grid(spec: SuiteScenario) -> np.ndarray:
    """The finest engine time grid of ``spec``: 0, dt, 2 dt, ... up to t_end."""
    dt = spec.dts[0]
    return np.arange(math.ceil(spec.t_end / dt - 1e-9) + 1) * dt


def _scenario_columns(suite: Suite, spec: SuiteScenario, solve_time: float) -> dict[str, Any]:
    s = spec.scenario
    return {
        "suite": suite.name,
        "scenario": spec.name,
        "region": int(region(alpha=s.alpha, Omega=s.Omega, eta=s.eta)),
        **spec.parameters(),
        "t_end": spec.t_end,
        "reference_wall_time": solve_time,
    }


def _run_job(
    spec: SuiteScenario, sol: Solution, job: EngineRun
) -> tuple[Trajectory, dict[str, Any]]:
    run = job.simulate(spec.scenario, t_end=spec.t_end, x0=spec.x0_si, v0=spec.v0_si)
    row: dict[str, Any] = {
        "engine": run.run.engine,
        "variant": job.variant,
        "friction": job.friction,
        "profile": job.profile,
        "dt": job.dt,
        "steps": run.run.steps,
        "version": run.run.version,
        "wall_time": run.run.wall_time,
        "status": run.status,
        "message": run.message,
    }
    try:
        metrics = dict(summarize(run, sol.sample(run.t), sol.events))
    except Exception as exc:  # a metric that breaks on one run must not end the suite
        metrics = {"status": "failed", "message": f"metrics: {type(exc).__name__}: {exc}"}
    status, message = metrics.pop("status"), metrics.pop("message")
    if run.ok and status != "ok":
        row.update(status=status, message=str(message))
    clash = sorted(set(metrics) & set(row))
    if clash:
        raise RuntimeError(f"metric names clash with result columns: {clash}")
    row.update(metrics)
    return run, row
