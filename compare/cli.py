"""The ``stickslip`` command line: run the suite, compare one scenario, solve, view.

Exit status: 0 when the run completed, 1 when a ``--fail-on`` threshold is exceeded,
2 for bad input (one line on stderr, nothing overwritten), 130 when interrupted (the rows
finished so far stay in ``results.parquet``).
"""

from __future__ import annotations

import base64
import subprocess
import sys
from pathlib import Path
from typing import Annotated, Any, NoReturn

import pandas as pd
import typer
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

from engines import REGISTRY
from reference import solve
from reference.maps import REGION_NAMES, region

from . import report
from .atlas import INITIAL_STATES, Axis, EngineConfig
from .recording import write_recording
from .runner import (
    InputError,
    OutputError,
    Outputs,
    horizon,
    prepare_outputs,
    run_suite,
    time_grid,
)
from .suite import Suite, SuiteError, SuiteScenario, default_suite_path, load_suite, parse_suite
from .sweep import CELLS_DIR, Sweep, Task, run_sweep
from .sweep_outputs import write_outputs
from .thresholds import Check, ThresholdError, load_thresholds, violations

__all__ = ["app", "bench_app"]

app = typer.Typer(
    name="stickslip",
    help="How faithfully physics engines reproduce stick-slip friction, against an exact "
    "reference (the wiper-blade model).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks of the reference and the engines.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")

out_console = Console()
err_console = Console(stderr=True)

EXIT_THRESHOLD = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _fail(message: str) -> NoReturn:
    """Report bad input on one line of stderr and exit with status 2."""
    typer.echo(f"stickslip: error: {message}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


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


class _Bars:
    """The runner's `Progress`, drawn as a rich progress bar on stderr.

    The bar appears only once the runner has checked its input and starts the runs, so a
    bad-input message stays alone on stderr.
    """

    def __init__(self) -> None:
        self.bar = _progress_bar("{task.description}")
        self.task = self.bar.add_task("starting", total=None)

    def start(self, total: int) -> None:
        self.bar.update(self.task, total=total)
        self.bar.start()

    def running(self, label: str) -> None:
        self.bar.update(self.task, description=label)

    def finished(self, row: dict[str, Any]) -> None:
        self.bar.advance(self.task)
        if row["status"] != "ok":
            self.bar.console.print(
                f"[yellow]failed[/] {row['scenario']} {row['variant']} {row['mode']}/"
                f"{row['profile']} dt={row['dt']:g}: {escape(str(row['message']))}"
            )

    def stop(self) -> None:
        self.bar.stop()


def _engines(value: str | None) -> list[str] | None:
    return None if value is None else [n.strip() for n in value.split(",") if n.strip()]


def _run(suite: Suite, engines: str | None, out: Path, fail_on: Path | None) -> None:
    """Run ``suite`` into ``out``, print the ranking, and exit with the right status."""
    try:
        checks: tuple[Check, ...] = () if fail_on is None else load_thresholds(fail_on)
        bars = _Bars()
        try:
            done = run_suite(suite, out, engines=_engines(engines), progress=bars)
        finally:
            bars.stop()
    except (InputError, ThresholdError) as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        results = Outputs.for_suite(suite, out).results
        rows = len(pd.read_parquet(results)) if results.exists() else 0
        typer.echo(f"stickslip: interrupted; {rows} finished rows kept in {results}", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    _print_ranking(done.results)
    o = done.outputs
    out_console.print(f"results: {o.results}\nreport: {o.report}\nrecordings: {o.directory}/*.rrd")
    if checks:
        try:
            broken = violations(checks, done.results)
        except ThresholdError as exc:
            _fail(str(exc))
        for line in broken:
            typer.echo(f"threshold exceeded: {line}", err=True)
        if broken:
            raise typer.Exit(EXIT_THRESHOLD)


def _print_ranking(results: pd.DataFrame) -> None:
    ranked = report.ranking(results)
    table = Table(
        title=f"engines ranked by median {report.ERROR_METRIC} (x_s), best first",
        box=box.SIMPLE_HEAD,
    )
    for name in ("variant", "mode", "profile"):
        table.add_column(name, no_wrap=True)
    for name in ("runs", "failed", "median", "max", "wall s"):
        table.add_column(name, justify="right", no_wrap=True)
    for _, r in ranked.iterrows():
        table.add_row(
            r["variant"], r["mode"], r["profile"], str(r["runs"]), str(r["failed"]),
            f"{r['err_median']:.2g}", f"{r['err_max']:.2g}", f"{r['wall_time']:.3g}",
        )  # fmt: skip
    out_console.print(table)


def _one_scenario(name: str, fields: dict[str, Any]) -> Suite:
    given = {k: v for k, v in fields.items() if v is not None}
    try:
        return parse_suite(
            {"name": name, "scenario": [{"name": name, **given}]}, source="command line"
        )
    except SuiteError as exc:
        _fail(str(exc))


# --- commands ------------------------------------------------------------------------------

SuiteOpt = Annotated[
    Path | None, typer.Option("--suite", help="Suite TOML file (default: the shipped suite).")
]
EnginesOpt = Annotated[
    str | None,
    typer.Option("--engines", help="Comma-separated engine variants (default: all installed)."),
]
FailOnOpt = Annotated[
    Path | None,
    typer.Option("--fail-on", help="Threshold TOML; exit 1 when a run exceeds a bound."),
]
AlphaOpt = Annotated[float, typer.Option("--alpha", help="Plate amplitude A / x_s.")]
OmegaOpt = Annotated[float, typer.Option("--omega", help="Frequency ratio omega_b / omega.")]
EtaOpt = Annotated[float, typer.Option("--eta", help="Friction ratio mu_k / mu_s, in [0, 1].")]
PeriodsOpt = Annotated[float, typer.Option("--periods", help="Duration in plate periods.")]
X0Opt = Annotated[float | None, typer.Option("--x0", help="Initial position [x_s].")]
V0Opt = Annotated[float | None, typer.Option("--v0", help="Initial velocity [x_s omega].")]


@app.command("suite")
def suite_command(
    suite: SuiteOpt = None,
    engines: EnginesOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("stickslip-out"),
    fail_on: FailOnOpt = None,
) -> None:
    """Run every scenario of a suite on the engines; write results, report, recordings."""
    try:
        chosen = load_suite(suite if suite is not None else default_suite_path())
    except SuiteError as exc:
        _fail(str(exc))
    _run(chosen, engines, out, fail_on)


@app.command("compare")
def compare_command(
    alpha: AlphaOpt,
    omega: OmegaOpt,
    eta: EtaOpt,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")],
    periods: PeriodsOpt = 10.0,
    dt: Annotated[
        list[float] | None, typer.Option("--dt", help="Engine step [s]; repeat for several.")
    ] = None,
    engines: EnginesOpt = None,
    x0: X0Opt = None,
    v0: V0Opt = None,
    mass: Annotated[float | None, typer.Option(help="Block mass [kg] (wiper).")] = None,
    stiffness: Annotated[float | None, typer.Option(help="Spring [N/m] (wiper).")] = None,
    mu_s: Annotated[float | None, typer.Option("--mu-s", help="Static mu (wiper).")] = None,
    load: Annotated[float | None, typer.Option(help="Normal load P [N] (wiper).")] = None,
    fail_on: FailOnOpt = None,
) -> None:
    """One scenario, every engine side by side: the same outputs as the suite."""
    fields = {
        "alpha": alpha,
        "Omega": omega,
        "eta": eta,
        "periods": periods,
        "dt": dt,
        "x0": x0,
        "v0": v0,
        "mass": mass,
        "stiffness": stiffness,
        "mu_s": mu_s,
        "load": load,
    }
    _run(_one_scenario("compare", fields), engines, out, fail_on)


@app.command("solve")
def solve_command(
    alpha: AlphaOpt,
    omega: OmegaOpt,
    eta: EtaOpt,
    periods: PeriodsOpt = 1.0,
    x0: X0Opt = None,
    v0: V0Opt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write reference.png and reference.rrd into this directory."),
    ] = None,
    max_events: Annotated[int, typer.Option(help="Event rows to print.")] = 40,
) -> None:
    """The exact reference alone: its events, and optionally a figure and a recording."""
    spec = _one_scenario(
        "reference",
        {"alpha": alpha, "Omega": omega, "eta": eta, "periods": periods, "x0": x0, "v0": v0},
    ).scenarios[0]
    png, rrd = (None, None) if out is None else _solve_outputs(out)
    sol = solve(spec.scenario, horizon(spec), x0=spec.x0_si, v0=spec.v0_si)
    _print_events(spec, sol.events, max_events)
    if png is not None and rrd is not None:
        fig = report.reference_figure(spec, sol)
        png.write_bytes(base64.b64decode(fig.png))
        grid = sol.sample(time_grid(spec))
        write_recording(rrd, spec.name, grid, sol.events, [])
        out_console.print(f"figure: {png}\nrecording: {rrd}")


def _solve_outputs(out: Path) -> tuple[Path, Path]:
    png, rrd = out / "reference.png", out / "reference.rrd"
    try:
        prepare_outputs(out, (png, rrd))
    except OutputError as exc:
        _fail(str(exc))
    return png, rrd


def _print_events(spec: SuiteScenario, events: Any, limit: int) -> None:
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


def _sweep_engines(
    engines: str | None, friction: list[str] | None, profile: list[str], dt: list[float]
) -> tuple[EngineConfig, ...]:
    """Every (variant, mode, profile, dt) combination the engine supports; a mode a
    variant lacks is skipped with a note. Without ``friction`` each variant runs its
    `default_friction` (native, else the emulated switch)."""
    names = _engines(engines) or []
    configs = []
    for name in names:
        if name not in REGISTRY:
            _fail(f"--engines: engine must be one of {sorted(REGISTRY)}, got {name!r}")
        if not REGISTRY[name].available():
            _fail(f"--engines: {name} is not installed ({REGISTRY[name].distribution})")
        modes = REGISTRY[name].capabilities.friction_modes
        for mode in friction or [REGISTRY[name].default_friction]:
            if mode not in modes:
                err_console.print(f"note: {name} has no friction mode {mode!r}; skipped")
                continue
            configs += [EngineConfig(name, mode, p, step) for p in profile for step in dt]
    if names and not configs:
        _fail(f"--friction: none of {friction} is a mode of {names}")
    return tuple(configs)


class _SweepBar:
    """`SweepProgress` as a rich progress bar on stderr."""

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


def _print_atlas(summary: dict[str, Any]) -> None:
    table = Table(
        title="regime atlas: cells that agree with, contradict or leave undecided the "
        "analytic regions of Fig. 4 (bist: bistable cells); states in the reference's "
        "regime (all; of those both settled)",
        box=box.SIMPLE_HEAD,
    )
    table.add_column("source", overflow="fold", min_width=14)
    for name in ("cells", "settled", "agree", "contra", "undec", "bist", "vs ref"):
        table.add_column(name, justify="right", no_wrap=True)
    for source, e in summary["sources"].items():
        v = e["verdicts"]
        agreement = e.get("agreement")
        table.add_row(
            source, str(e["cells"]), f"{100 * e['settled_share']:.0f} %",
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


@app.command("sweep")
def sweep_command(
    eta: EtaOpt,
    omega: Annotated[str, typer.Option("--omega", help="Omega grid START:STOP:COUNT.")],
    alpha: Annotated[str, typer.Option("--alpha", help="alpha grid START:STOP:COUNT.")],
    out: Annotated[Path, typer.Option("--out", help="Output directory.")],
    log_omega: Annotated[bool, typer.Option("--log-omega", help="Log-spaced Omega.")] = False,
    log_alpha: Annotated[bool, typer.Option("--log-alpha", help="Log-spaced alpha.")] = False,
    engines: Annotated[
        str | None,
        typer.Option(
            "--engines", help="Comma-separated engine variants (default: reference only)."
        ),
    ] = None,
    friction: Annotated[
        list[str] | None,
        typer.Option(
            "--friction", help="Engine friction mode; repeatable (default: native, else switch)."
        ),
    ] = None,
    profile: Annotated[
        list[str] | None, typer.Option("--profile", help="Engine profile; repeatable.")
    ] = None,
    dt: Annotated[
        list[float] | None, typer.Option("--dt", help="Engine step [s]; repeatable.")
    ] = None,
    periods: Annotated[int, typer.Option("--periods", help="Surface periods at most.")] = 50,
    states: Annotated[
        str | None,
        typer.Option("--states", help=f"Initial states (default all: {','.join(INITIAL_STATES)})."),
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler address tcp://host:port.")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="LocalCluster processes (default: cores).")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the sweep in --out; skip finished cells.")
    ] = False,
) -> None:
    """Regime atlas over (Omega, alpha) at one eta, on Dask: the exact reference, and the
    named engines against it; rows, summary.json and figures in --out."""
    try:
        sweep = Sweep(
            eta=eta,
            omega=Axis.parse("Omega", omega, log=log_omega),
            alpha=Axis.parse("alpha", alpha, log=log_alpha),
            engines=_sweep_engines(engines, friction, profile or ["tuned"], dt or [1e-5]),
            periods=periods,
            states=tuple(INITIAL_STATES) if states is None else tuple(_engines(states) or ()),
        )
        bar = _SweepBar()
        try:
            rows = run_sweep(sweep, out, scheduler=scheduler, resume=resume, workers=workers,
                             progress=bar)  # fmt: skip
        finally:
            bar.stop()
    except (ValueError, InputError) as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        kept = len(list((out / CELLS_DIR).glob("*/*.parquet")))
        typer.echo(f"stickslip: interrupted; {kept} finished tasks kept in {out / CELLS_DIR}; "
                   "rerun with --resume to continue", err=True)  # fmt: skip
        raise typer.Exit(EXIT_INTERRUPTED) from None
    written = write_outputs(sweep, rows, out)
    _print_atlas(written.summary)
    figures = "\n".join(f"figure: {f}" for f in written.figures)
    out_console.print(f"rows: {out / CELLS_DIR}/\nsummary: {written.summary_path}\n{figures}")


@app.command("view")
def view_command(
    recording: Annotated[Path, typer.Argument(help="A .rrd recording.")],
    web: Annotated[bool, typer.Option("--web", help="Serve the web viewer on localhost.")] = False,
) -> None:
    """Open a recording in the rerun viewer (native window, or --web for a headless host)."""
    if not recording.is_file():
        _fail(f"recording {recording} does not exist")
    args = ["--web-viewer", "--bind", "127.0.0.1"] if web else []
    code = subprocess.call([sys.executable, "-m", "rerun", *args, str(recording)])
    raise typer.Exit(code)


@bench_app.command("reference")
def bench_reference_cmd() -> None:
    """Time the exact solver against an event-located solve_ivp peer (per event)."""
    from . import bench_reference

    bench_reference.main()


@bench_app.command("engines")
def bench_engines_cmd() -> None:
    """Steps per second of each adapter next to the bare engine on the same model."""
    from . import bench_engines

    bench_engines.main()


@bench_app.command("atlas")
def bench_atlas_cmd(
    cells: Annotated[int, typer.Option("--cells", help="Cells per axis.", min=2)] = 200,
) -> None:
    """Time the reference atlas (cells x cells, 50 periods) on the default LocalCluster."""
    from . import bench_atlas

    bench_atlas.main(cells)
