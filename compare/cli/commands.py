"""The ``stickslip`` command line: run the suite, compare one scenario, solve, view.

Exit status: 0 when the run completed, 1 when a ``--fail-on`` threshold is exceeded,
2 for bad input (one line on stderr, nothing overwritten), 130 when interrupted (the rows
finished so far stay in ``results.parquet``).
"""

from __future__ import annotations

import base64
import socket
import subprocess
import sys
from pathlib import Path
from typing import Annotated, Any, NoReturn

import pandas as pd
import typer

from reference import solve

from ..atlas.cells import INITIAL_STATES, Axis
from ..atlas.outputs import write_outputs
from ..atlas.sweep import CELLS_DIR, Sweep, run_sweep
from ..engine_runs import EngineRun, expand, installed_engines
from ..files import InputError, prepare_outputs
from ..suite import report
from ..suite.recording import write_recording
from ..suite.run import Outputs, horizon, run_suite, time_grid
from ..suite.suite_file import Suite, default_suite_path, load_suite, parse_suite
from ..suite.thresholds import Check, load_thresholds, violations
from .render import (
    SuiteBar,
    SweepBar,
    err_console,
    out_console,
    print_atlas,
    print_events,
    print_ranking,
)

__all__ = ["app", "bench_app"]

app = typer.Typer(
    name="stickslip",
    help="How faithfully physics engines reproduce stick-slip friction, against an exact "
    "reference (the wiper-blade model).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain: "[s]" and "[x_s]" are units, not markup
)
bench_app = typer.Typer(help="Benchmarks of the reference and the engines.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")

EXIT_THRESHOLD = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


#: The flag of each argument the library names in an `InputError` (its ``field``).
FLAGS = {
    "alpha": "--alpha",
    "Omega": "--omega",
    "eta": "--eta",
    "periods": "--periods",
    "dt": "--dt",
    "engines": "--engines",
    "friction": "--friction",
    "profile": "--profile",
    "states": "--states",
    "workers": "--workers",
    "scheduler": "--scheduler",
    "resume": "--resume",
    "out": "--out",
}


def _fail(message: str) -> NoReturn:
    """Report bad input on one line of stderr and exit with status 2."""
    typer.echo(f"stickslip: error: {message}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _fail_input(exc: InputError) -> NoReturn:
    """Report ``exc`` naming the command line's flag for its field (``--eta must be ...``)."""
    message, field = str(exc), exc.field
    flag = FLAGS.get(field or "")
    if field is not None and flag is not None:
        message = (
            flag + message[len(field) :] if message.startswith(field) else f"{flag}: {message}"
        )
    _fail(message)


def _engines(value: str | None) -> list[str] | None:
    return None if value is None else [n.strip() for n in value.split(",") if n.strip()]


def _run(suite: Suite, engines: str | None, out: Path, fail_on: Path | None) -> None:
    """Run ``suite`` into ``out``, print the ranking, and exit with the right status."""
    try:
        checks: tuple[Check, ...] = () if fail_on is None else load_thresholds(fail_on)
        bar = SuiteBar()
        try:
            done = run_suite(suite, out, engines=_engines(engines), progress=bar)
        finally:
            bar.stop()
    except InputError as exc:
        _fail_input(exc)
    except KeyboardInterrupt:
        results = Outputs.for_suite(suite, out).results
        rows = len(pd.read_parquet(results)) if results.exists() else 0
        typer.echo(f"stickslip: interrupted; {rows} finished rows kept in {results}", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    print_ranking(done.results)
    o = done.outputs
    out_console.print(f"results: {o.results}\nreport: {o.report}\nrecordings: {o.directory}/*.rrd")
    if checks:
        try:
            broken = violations(checks, done.results)
        except InputError as exc:
            _fail_input(exc)
        for line in broken:
            typer.echo(f"threshold exceeded: {line}", err=True)
        if broken:
            raise typer.Exit(EXIT_THRESHOLD)


def _one_scenario(name: str, fields: dict[str, Any]) -> Suite:
    given = {k: v for k, v in fields.items() if v is not None}
    try:
        return parse_suite(
            {"name": name, "scenario": [{"name": name, **given}]}, source="command line"
        )
    except InputError as exc:
        _fail_input(exc)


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
    except InputError as exc:
        _fail_input(exc)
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
    print_events(spec, sol.events, max_events)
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
    except InputError as exc:
        _fail_input(exc)
    return png, rrd


def _sweep_engines(
    engines: str | None, friction: list[str] | None, profile: list[str], dt: list[float]
) -> tuple[EngineRun, ...]:
    """Every (variant, friction, profile, dt) run the named engines support; a mode a
    variant lacks is skipped with a note. Without ``friction`` each variant runs its
    `default_friction` (native, else the emulated switch)."""
    names = installed_engines(_engines(engines) or [])
    runs, skipped = expand(names, frictions=friction or "default", profiles=profile, dts=dt)
    for name, absent in skipped:
        err_console.print(f"note: {name} has no friction mode {absent!r}; skipped")
    if names and not runs:
        _fail(f"--friction: none of {friction} is a mode of {list(names)}")
    return tuple(runs)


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
        bar = SweepBar()
        try:
            rows = run_sweep(sweep, out, scheduler=scheduler, resume=resume, workers=workers,
                             progress=bar)  # fmt: skip
        finally:
            bar.stop()
    except InputError as exc:
        _fail_input(exc)
    except KeyboardInterrupt:
        kept = len(list((out / CELLS_DIR).glob("*/*.parquet")))
        typer.echo(f"stickslip: interrupted; {kept} finished tasks kept in {out / CELLS_DIR}; "
                   "rerun with --resume to continue", err=True)  # fmt: skip
        raise typer.Exit(EXIT_INTERRUPTED) from None
    written = write_outputs(sweep, rows, out)
    print_atlas(written.summary)
    figures = "\n".join(f"figure: {f}" for f in written.figures)
    out_console.print(f"rows: {out / CELLS_DIR}/\nsummary: {written.summary_path}\n{figures}")


@app.command("view")
def view_command(
    recording: Annotated[Path, typer.Argument(help="A .rrd recording.")],
    web: Annotated[
        bool, typer.Option("--web", help="Serve the web viewer on localhost (remote hosts).")
    ] = False,
    web_port: Annotated[
        int, typer.Option("--web-port", help="HTTP port of the web viewer.", min=1, max=65535)
    ] = 9090,
    grpc_port: Annotated[
        int,
        typer.Option(
            "--grpc-port", help="Port the viewer's server streams from.", min=1, max=65535
        ),
    ] = 9876,
) -> None:
    """Open a recording in the rerun viewer: a native window, or with --web the web viewer
    served on 127.0.0.1 (forward both ports to view it from another machine)."""
    if not recording.is_file():
        _fail(f"recording {recording} does not exist")
    args = ["--bind", "127.0.0.1", "--port", str(grpc_port)]  # its server: this host only
    if web:
        args += ["--web-viewer", "--web-viewer-port", str(web_port)]
        url = (
            f"http://localhost:{web_port}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc_port}%2Fproxy"
        )
        out_console.print(
            f"serving the web viewer on 127.0.0.1:{web_port}; it streams the recording from "
            f"127.0.0.1:{grpc_port}. From another machine forward both ports,\n"
            f"  ssh -L {web_port}:127.0.0.1:{web_port} -L {grpc_port}:127.0.0.1:{grpc_port} "
            f"{socket.gethostname()}\nthen open {url}\nCtrl-C stops the viewer.",
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
    code = subprocess.call([sys.executable, "-m", "rerun", *args, str(recording)])
    raise typer.Exit(code)


@bench_app.command("reference")
def bench_reference_cmd() -> None:
    """Time the exact solver against an event-located solve_ivp peer (per event)."""
    from ..bench import reference_speed

    reference_speed.main()


@bench_app.command("engines")
def bench_engines_cmd() -> None:
    """Steps per second of each adapter next to the bare engine on the same model."""
    from ..bench import engine_speed

    engine_speed.main()


@bench_app.command("atlas")
def bench_atlas_cmd(
    cells: Annotated[int, typer.Option("--cells", help="Cells per axis.", min=2)] = 200,
) -> None:
    """Time the reference atlas (cells x cells, 50 periods) on the default LocalCluster."""
    from ..bench import atlas_speed

    atlas_speed.main(cells)
