"""What the command line draws: progress bars on stderr, result tables on stdout.

The runners report progress through small protocols (`compare.suite.run.Progress`,
`compare.atlas.sweep.SweepProgress`); the classes here draw them with rich. Tables print
what a finished run returned; nothing here computes a result.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import Any

import pandas as pd
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as RichBar
from rich.table import Table
from rich.text import Text

from engines import Engine
from reference import REFERENCE, Event
from reference.maps import REGION_NAMES, region

from ..atlas.sweep import Task
from ..engine_runs import EngineRun, seconds
from ..settings_file import toml_value
from ..suite import decision
from ..suite.suite_file import SuiteScenario
from ..tune.study import Trial

__all__ = [
    "SuiteBar",
    "SweepBar",
    "TuneBar",
    "err_console",
    "failure_line",
    "out_console",
    "print_atlas",
    "print_decision",
    "print_events",
    "print_settings",
    "print_tune",
]

out_console = Console()
err_console = Console(stderr=True)


def _progress_bar(label: str) -> RichBar:
    """A progress bar on stderr: label, bar, done/total, elapsed, remaining."""
    return RichBar(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
    )


class SuiteBar:
    """The suite runner's `Progress`, drawn as a rich progress bar on stderr.

    The bar appears only once the runner has checked its input and starts the runs, so a
    bad-input message stays alone on stderr. A failed run is one line under the bar (its
    title and the first line of its message, cut to the terminal's width); the whole
    message is in the results' ``message`` column. ``note`` (e.g. the estimated time) is
    printed as the bar starts, after the input checks.
    """

    def __init__(self, note: str = "") -> None:
        self.bar = _progress_bar("{task.description}")
        self.task = self.bar.add_task("starting", total=None)
        self.started = False
        self.note = note

    def start(self, total: int) -> None:
        if self.note:
            err_console.print(self.note, markup=False, highlight=False, soft_wrap=True)
        self.bar.update(self.task, total=total)
        self.bar.start()
        self.started = True

    def running(self, label: str) -> None:
        self.bar.update(self.task, description=label)

    def finished(self, row: dict[str, Any]) -> None:
        self.bar.advance(self.task)
        if row["status"] != "ok":
            line = Text.assemble(("failed", "yellow"), " ", failure_line(row))
            self.bar.console.print(line, no_wrap=True, overflow="ellipsis", crop=True)

    def stop(self) -> None:
        if self.started:  # a bar never started would still print an empty line
            self.bar.stop()


def failure_line(row: dict[str, Any]) -> str:
    """A failed run's row in one line: scenario, the run's title, its message's first line
    (the SuiteBar prints it after ``failed``).

    >>> failure_line({"scenario": "wiper", "variant": "drake-discrete", "friction": "kinetic",
    ...               "profile": "tuned", "dt": 1e-4, "message": "RuntimeError: diverged.\\n"
    ...               "Possible solutions include:\\n  1. reduce the step"})
    'wiper: drake-discrete · kinetic · tuned · 1e-4 s: RuntimeError: diverged.'
    """
    run = EngineRun(row["variant"], row["friction"], row["profile"], row["dt"])
    message = str(row["message"]).strip().splitlines() or [""]
    return f"{row['scenario']}: {run.title}: {message[0]}"


class SweepBar:
    """The sweep's `SweepProgress` as a rich progress bar on stderr."""

    def __init__(self) -> None:
        self.bar = _progress_bar("atlas tasks")
        self.task = self.bar.add_task("atlas", total=None)
        self.started = False

    def start(self, total: int, done: int) -> None:
        self.bar.update(self.task, total=total, completed=done)
        self.bar.start()
        self.started = True

    def stop(self) -> None:
        if self.started:  # a bar never started would still print an empty line
            self.bar.stop()

    def finished(self, task: Task, rows: list[dict[str, Any]]) -> None:
        self.bar.advance(self.task)
        errors = [r["error"] for r in rows if r["regime"] == "failed"]
        if errors:
            self.bar.console.print(
                f"[yellow]failed[/] {task.source} {task.name}: {escape(str(errors[0]))}"
            )


def print_decision(results: pd.DataFrame, tolerance: float | None = None) -> None:
    """Per scenario and engine, whether the paper's law meets the tolerance and with the
    cheapest passing step (`compare.suite.decision`; the report's first screen, short)."""
    tol = decision.DEFAULT_TOLERANCE if tolerance is None else tolerance
    judged = decision.judge(results, tol)
    cheapest = decision.cheapest_passing(judged[judged["paper_law"]])
    variants = list(dict.fromkeys(judged["variant"]))
    table = Table(
        title=Text(f"max |x - x_ref| <= {tol:g} x_s with the paper's law?"),
        caption=Text("✓: the cheapest passing dt [s]; ✗: the best error [x_s]"),
        box=box.SIMPLE_HEAD,
    )
    table.add_column("scenario", no_wrap=True)
    for variant in variants:
        table.add_column(variant, justify="right", min_width=len(variant))
    cells = {(r.scenario, r.variant): r for r in cheapest.itertuples()}
    for scenario in dict.fromkeys(judged["scenario"]):
        row = [str(scenario)]
        for variant in variants:
            r = cells.get((scenario, variant))
            if r is None:
                row.append("")
            elif r.passed:
                row.append(f"[green]✓ {seconds(r.dt).removesuffix(' s')}[/]")
            else:
                row.append(f"[red]✗ {'failed' if r.status != 'ok' else f'{r.error:.2g}'}[/]")
        table.add_row(*row)
    out_console.print(table)


def print_events(spec: SuiteScenario, events: Sequence[Event], limit: int) -> None:
    """The first ``limit`` events of an exact solution, with the scenario's region."""
    s = spec.scenario
    code = int(region(alpha=s.alpha, Omega=s.Omega, eta=s.eta))
    kinds = [e.kind for e in events]
    counts = ", ".join(f"{kinds.count(k)} {k}" for k in ("slip", "stick", "reversal"))
    table = Table(title=f"events of the exact solution ({counts})")
    for col in ("#", "t (s)", "t / T_n", "kind", "x (x_s)", "v (x_s omega)"):
        table.add_column(col, justify="left" if col == "kind" else "right")
    for i, e in enumerate(events[:limit]):
        table.add_row(
            str(i + 1),
            f"{e.t:.6g}",
            f"{e.t / s.period_n:.4f}",
            e.kind,
            f"{e.x / s.x_s:.5g}",
            f"{e.v / (s.x_s * s.omega_n):.5g}",
        )
    out_console.print(
        f"alpha = {s.alpha:g}, Omega = {s.Omega:g}, eta = {s.eta:g}: region {code} "
        f"({REGION_NAMES[code]}); {spec.periods:g} plate periods = {spec.t_end:.6g} s"
    )
    out_console.print(table)
    if len(events) > limit:
        out_console.print(f"... {len(events) - limit} more events (--max-events)")


def print_atlas(summary: dict[str, Any]) -> None:
    """The per-source table of an atlas summary (`compare.atlas.analysis.summarize_atlas`)."""
    table = Table(
        title="regime atlas: cells that agree with, contradict or leave undecided the "
        "analytic regions of Fig. 4 (bist: bistable cells); states in the reference's "
        "regime (all; of those both settled)",
        box=box.SIMPLE_HEAD,
        collapse_padding=True,
    )
    table.add_column("source", overflow="fold", min_width=18)  # wraps after the variant
    for name in ("cells", "settled", "agree", "contra", "undec", "bist", "vs ref"):
        table.add_column(name, justify="right", no_wrap=True)
    for source, e in summary["sources"].items():
        v = e["verdicts"]
        agreement = e.get("agreement")
        table.add_row(
            source.replace("_", " ", 1), str(e["cells"]), f"{100 * e['settled_share']:.0f} %",
            str(v.get("agrees", 0)), str(v.get("contradicts", 0)), str(v.get("undecided", 0)),
            str(sum(e["bistable_cells_by_region"].values())),
            "" if agreement is None else f"{100 * agreement:.0f}; "
            f"{100 * e['agreement_when_both_settled']:.0f} %",
        )  # fmt: skip
    out_console.print(table)
    seconds = ", ".join(
        f"{source} {e['median_seconds_per_cell']:.2g} s" for source, e in summary["sources"].items()
    )
    out_console.print(f"compute per cell (median): {seconds}")
    reference = summary["sources"].get(REFERENCE)
    if reference is not None:
        out_console.print(
            f"exact partition ({REFERENCE}): the closed-form cycle is no possible motion in "
            f"{reference['cycle_not_a_motion']} cells; {reference['contradicts_paper']} cells "
            f"contradict the paper ({reference['contradicts_paper_no_sliding']} of them region "
            f"2 or 4 without a sliding orbit); {reference['continued_slide_cells']} slide "
            "stably where no start did (continued from a neighbour); "
            f"{reference['contradicts_exact']} contradict the exact partition"
        )
    for source, e in summary["sources"].items():
        for f in e["sliding_families"]:
            below = f["below_g0_inverse_omega"]
            out_console.print(
                f"{source}: period-1 slides with {f['reversals']} reversals next to 1/Omega = "
                f"{f['near_inverse_omega']} in {f['cells']} cells, 1/Omega "
                f"{_span(f['inverse_omega'])} ("
                + ("none below g0" if below is None else f"below g0 {_span(below)}")
                + f"), lower edge alpha/eta {_span(f['lower_edge_alpha_over_eta'], '.0f')}"
            )


def _span(values: list[float], spec: str = ".3f") -> str:
    """``[low, high]`` as ``low-high`` (one number when they are equal)."""
    low, high = (format(v, spec) for v in values)
    return low if low == high else f"{low}-{high}"


def print_settings(engine: Engine) -> None:
    """The declared settings of ``engine`` as a settings file to start from: its table
    with every setting at its default, each under a comment of what it takes, means and
    the tuned profile's value where that differs (plain text: ``> mine.toml`` keeps it)."""
    tuned = engine.profile_settings("tuned")
    lines = [
        f"# {engine.name}'s settings: what a new user gets (change what you need, delete",
        "# the rest); the tuned profile's value where it differs. Run it with",
        f"# stickslip compare ... --engines {engine.name} --settings FILE.toml",
        f"[{engine.name}]",
        "# dt: optional, this profile's step [s] (else the run's --dt)",
    ]
    for name, setting in engine.settings_space.items():
        note = f"{name}: {setting.takes}. {setting.meaning[:1].upper()}{setting.meaning[1:]}."
        if tuned[name] != setting.default:
            note += f" Tuned: {toml_value(tuned[name])}."
        lines += textwrap.wrap(note, width=88, initial_indent="# ", subsequent_indent="#   ")
        lines.append(f"{name} = {toml_value(setting.default)}")
    out_console.print("\n".join(lines), markup=False, highlight=False, soft_wrap=True)


class TuneBar:
    """A tune's trials as a rich progress bar on stderr, with the best error so far; a
    failed trial is one line under it."""

    def __init__(self, metric: str) -> None:
        self.bar = _progress_bar("{task.description}")
        self.task = self.bar.add_task("tune trials", total=None)
        self.metric, self.best = metric, float("inf")

    def __enter__(self) -> TuneBar:
        self.bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.stop()

    def told(self, trial: Trial, done: int, budget: int) -> None:
        if trial.status == "ok":
            self.best = min(self.best, trial.error)
        else:
            line = f"[yellow]failed[/] trial {trial.number}: {escape(trial.message)}"
            self.bar.console.print(line, no_wrap=True, overflow="ellipsis", crop=True)
        best = f" (best {self.metric} {self.best:.3g})" if self.best < float("inf") else ""
        self.bar.update(self.task, total=budget, completed=done,
                        description=f"tune trials{best}")  # fmt: skip


def print_tune(summary: dict[str, Any], defaults: dict[str, Any], files: Sequence[str]) -> None:
    """A finished tune: the chosen trial against the tuned profile, and the front (each
    trial's settings as its changes to the engine's ``defaults``)."""
    best, metric = summary["best"], summary["metric"]
    met = "within" if summary["met"] else "none of the trials met"
    out_console.print(
        f"{summary['trials']} trials ({summary['failed']} failed) of {summary['variant']} · "
        f"{summary['friction']}; best.toml: trial {best['number']}, {metric} "
        f"{best['error']:.4g} at {best['cost']:.4g} s per simulated second, dt "
        f"{best['dt']:.4g} s ({met} the tolerance {summary['tolerance']:g})",
        markup=False, highlight=False, soft_wrap=True,
    )  # fmt: skip
    tuned = summary["tuned_error_at_best_dt"]
    line = f"the built-in tuned profile at the same dt: {metric} {tuned:.4g}; best.toml is "
    if summary["best_beats_tuned"]:
        line += "at most its error"
    else:
        line += (
            f"ABOVE its error: {summary['trials']} trials found no settings as good at this "
            "step (the tuned profile there is as cheap and more accurate); --trials more, "
            "and --resume, search further"
        )
    out_console.print(line, markup=False, highlight=False, soft_wrap=True)
    table = Table(title="the front: no trial is both cheaper and more accurate",
                  box=box.SIMPLE_HEAD)  # fmt: skip
    for column in ("trial", "dt [s]", metric, "cost [s/s]"):
        table.add_column(column, justify="right", no_wrap=True)
    table.add_column("settings changed from the defaults", overflow="fold")
    for row in summary["front"]:
        changed = [f"{k} = {_short(row[k])}" for k in defaults if row[k] != defaults[k]]
        label = f"{row['number']} ({row['profile']})" if row["profile"] else str(row["number"])
        table.add_row(label, f"{row['dt']:.3g}", f"{row['error']:.3g}", f"{row['cost']:.3g}",
                      ", ".join(changed) or "none")  # fmt: skip
    out_console.print(table)
    out_console.print("\n".join(files), markup=False, highlight=False)


def _short(value: Any) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)
