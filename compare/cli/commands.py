"""The ``stickslip`` command line: run the suite, compare one scenario, solve, view.

Exit status: 0 when the run completed, 1 when a ``--fail-on`` threshold is exceeded,
2 for bad input -- a usage error (a missing or unknown option, a value of the wrong type),
a value out of range, a run above the time limit without ``--no-limit``, or an output that
cannot be written (a full disk; what was written stays whole): one line on stderr,
nothing overwritten --, 130 when interrupted (the rows finished so far stay in
``results.parquet``).
"""

from __future__ import annotations

import base64
import os
import socket
import subprocess
import sys
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import Annotated, Any, NoReturn

import pandas as pd
import typer
from typer._click.exceptions import NoArgsIsHelpError, UsageError
from typer.core import TyperGroup

from engines import get
from reference import REFERENCE, Solution, solve
from reference.scenario import WIPER

from ..atlas.cells import INITIAL_STATES, Axis
from ..atlas.engine_states import (
    CHUNK_PERIODS,
    FIRST_LOOKS,
    FIRST_SHOT,
    REACH_MARGIN,
    REACH_SPEEDUP,
    REACH_WINDOW,
)
from ..atlas.outputs import write_outputs
from ..atlas.sweep import (
    BATCH_CELLS,
    CELLS_DIR,
    SPEC_NAME,
    Sweep,
    check_resumable,
    run_sweep,
)
from ..cluster import ClusterInterrupted, check_workers
from ..cost import (
    LIMIT_SECONDS,
    SECONDS_PER_SIMULATED_SECOND,
    STEPS_PER_SECOND,
    check_limit,
    describe,
    estimate_seconds,
    suite_runs,
    suite_seconds,
    sweep_cost,
)
from ..engine_runs import EngineRun, SettingsProfile, expand, installed_engines, no_repeats
from ..files import (
    InputError,
    atomic_write,
    check_free_to_record,
    claim_output,
    prepare_outputs,
    remove_outputs,
    writing,
)
from ..settings_file import load_settings
from ..suite import figures, report
from ..suite.decision import check_tolerance
from ..suite.recording import write_recording
from ..suite.run import Outputs, horizon, plan, run_suite, time_grid
from ..suite.suite_file import (
    DEFAULTS,
    Suite,
    SuiteScenario,
    default_suite_path,
    load_suite,
    scenario_suite,
)
from ..suite.thresholds import Check, check_plan, load_thresholds, violations
from .render import (
    SuiteBar,
    SweepBar,
    err_console,
    out_console,
    print_atlas,
    print_decision,
    print_events,
    print_settings,
)

__all__ = ["app", "bench_app"]


class OneLineErrors(TyperGroup):
    """The command group: a usage error -- a missing or unknown option or command, a value
    of the wrong type or out of its range -- is one line on stderr naming the option, what
    it expects and what it got, with exit status 2 (click's own report is a usage block of
    five or six lines). Called with no command at all, it shows the help, as click does."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        """Run the command line (``args``, default ``sys.argv[1:]``) as click does, but
        report a usage error in one line; without ``standalone_mode`` as click does."""
        if not standalone_mode:  # the caller handles the errors itself
            return super().main(args, prog_name, complete_var, False, windows_expand_args, **extra)
        argv = list(sys.argv[1:] if args is None else args)
        try:
            code = super().main(argv, prog_name, complete_var, False, windows_expand_args, **extra)
        except NoArgsIsHelpError as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except UsageError as exc:
            typer.echo(f"stickslip: error: {_usage_line(exc, argv)}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        sys.exit(code if isinstance(code, int) else 0)


def _usage_line(exc: UsageError, argv: list[str]) -> str:
    """A usage error in one line: click's message (which names the option and what it
    expects), the value given where click leaves it out, and where the help is."""
    message = " ".join(exc.format_message().split()).rstrip(".")
    param = getattr(exc, "param", None)
    given = _given(argv, param.opts) if param is not None else None
    if given is not None:
        message = f"{message}, got {given!r}"
    where = exc.ctx.command_path if exc.ctx is not None else "stickslip"
    return f"{message} (see {where} --help)"


def _given(argv: list[str], opts: Sequence[str]) -> str | None:
    """The last value ``argv`` gives the option ``opts`` (``--x V`` or ``--x=V``), if any."""
    value = None
    for i, arg in enumerate(argv):
        name, eq, rest = arg.partition("=")
        if name in opts and eq:
            value = rest
        elif arg in opts and i + 1 < len(argv):
            value = argv[i + 1]
    return value


app = typer.Typer(
    cls=OneLineErrors,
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
    "amplitude": "--amplitude",
    "frequency": "--frequency",
    "mu_k": "--mu-k",
    "mass": "--mass",
    "stiffness": "--stiffness",
    "mu_s": "--mu-s",
    "load": "--load",
    "x0": "--x0",
    "v0": "--v0",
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
    "tolerance": "--tolerance",
    "settings": "--settings",
    "metric": "--metric",
    "trials": "--trials",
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
            flag + message[len(field) :]
            if message.startswith(f"{field} ")
            else f"{flag}: {message}"
        )
    _fail(message)


def _engines(value: str | None) -> list[str] | None:
    return None if value is None else [n.strip() for n in value.split(",") if n.strip()]


def _run(
    suite: Suite,
    engines: str | None,
    out: Path,
    fail_on: Path | None,
    *,
    workers: int | None,
    scheduler: str | None,
    tolerance: str | None,
    force: bool,
    no_limit: bool,
    settings: list[Path] | None = None,
) -> None:
    """Run ``suite`` into ``out`` on Dask (``workers`` local processes, or the cluster of
    ``scheduler``), print the ranking, and exit with the right status. ``settings`` are
    settings files whose profiles join the suite's (`compare.settings_file`).

    Refused before anything is written (exit 2, one line): ``--engines`` that names no
    engine or one twice, a plan of no engine run, and -- unless ``no_limit`` -- an estimated
    time above `compare.cost.LIMIT_SECONDS` on the workers.
    """
    tol = _tolerance(tolerance)
    try:
        checks: tuple[Check, ...] = () if fail_on is None else load_thresholds(fail_on)
        names = _engines(engines)
        if names is not None and not names:
            _fail(f"--engines must name at least one engine variant, got {engines!r}")
        no_repeats(names or (), "engines")
        chosen = installed_engines(names)
        suite = suite.with_settings([load_settings(path) for path in settings or ()])
        _note_settings_not_run(suite, chosen)
        planned = [
            (spec, job) for spec in suite.scenarios for job in plan(spec, chosen, suite.settings)
        ]
        if not planned:
            _fail(f"--engines: no scenario of {suite.source} runs any of {list(chosen)} "
                  "(its engines, frictions and profiles filters leave no run)")  # fmt: skip
        check_plan(checks, [(spec.name, job) for spec, job in planned])
        runs = [(job, spec.t_end) for spec, job in planned]
        n = None if scheduler is not None else workers or os.cpu_count() or 1
        seconds = suite_seconds(runs, len(suite.scenarios), workers=n or 1)
        if not no_limit:
            check_limit(seconds, workers=n)
        bar = SuiteBar(_estimate(len(runs), seconds, n))
        try:
            done = run_suite(suite, out, engines=names, progress=bar, force=force,
                             workers=workers, scheduler=scheduler, tolerance=tol)  # fmt: skip
        finally:
            bar.stop()
    except InputError as exc:
        _fail_input(exc)
    except (KeyboardInterrupt, ClusterInterrupted) as exc:
        why = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"interrupted: {exc}"
        results = Outputs.for_suite(suite, out).results
        rows = len(pd.read_parquet(results)) if results.exists() else 0
        typer.echo(f"stickslip: {why}; {rows} finished rows kept in {results}", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    print_decision(done.results, tol)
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


def _note_settings_not_run(suite: Suite, chosen: Sequence[str]) -> None:
    """One note per settings profile's variant that is not among the engines run."""
    for profile in suite.settings:
        for variant in profile.settings:
            if variant not in chosen:
                _note(f"settings {profile.source}: [{variant}] is not run (not among the "
                      f"engines: name it in --engines)")  # fmt: skip


def _estimate(runs: int, seconds: float, workers: int | None) -> str:
    """The line a suite prints as it starts: its ``runs`` and their estimated ``seconds``
    on ``workers`` local processes (None: the workers of a scheduler, not counted here)."""
    if workers is None:
        cost = f"{describe(seconds)} of compute, shared by the scheduler's workers"
    else:
        cost = describe(seconds, workers=workers)
    # the fixed start-up (imports, the cluster) measured with `compare.cost.SCENARIO_SECONDS`
    return f"note: {runs} engine runs, {cost} (start-up adds ~5 s)"


def _tolerance(value: str | None) -> float:
    """``--tolerance`` within `decision.TOLERANCE_RANGE` (default
    `report.DEFAULT_TOLERANCE`); else exit 2."""
    if value is None:
        return report.DEFAULT_TOLERANCE
    try:
        return check_tolerance(_number(value))
    except InputError as exc:
        _fail_input(exc)


def _number(text: str) -> float | str:
    """``text`` as a float, or as it is when it is no number (to be refused by name)."""
    try:
        return float(text)
    except ValueError:
        return text


def _one_scenario(name: str, fields: dict[str, Any], *, unflagged: str | None = None) -> Suite:
    """The scenario of a command's flags (those given; a suite file's field names), each
    quantity one way; bad input exits 2 with a line naming the flags. ``unflagged`` names
    ``dt`` in messages where the command has no ``--dt``."""
    given = {k: v for k, v in fields.items() if v is not None}
    flags = FLAGS if unflagged is None else {**FLAGS, "dt": unflagged}
    try:
        return scenario_suite(name, given, spell=lambda field: flags.get(field, field))
    except InputError as exc:
        _fail(str(exc))


# --- commands ------------------------------------------------------------------------------


def _wiper(key: str, unit: str = "") -> str:
    """The help's note on a default: the paper's wiper blade (section 5), ``4.7e-4 kg``."""
    value = WIPER[key]
    if value >= 1e-2:
        return f"(default: the paper's wiper blade, {value:g}{unit})"
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"(default: the paper's wiper blade, {mantissa.rstrip('0.')}e{int(exponent)}{unit})"


#: How `solve` names the step its recording is sampled at (it has no ``--dt``).
SAMPLING_STEP = f"the recording's sampling step dt ({DEFAULTS['dt'][0]:g} s)"
#: The engine variants `compare` leaves out unless named, with why: each costs far more
#: than the others on one scenario (`compare.cost` prices drake-continuous's, Simbody's,
#: newton's and mujoco-warp's runs; mjx's JAX compilation, not in the estimate, is timed in
#: `engines.mjx_adapter`).
LEFT_OUT_OF_COMPARE = {
    "drake-continuous": (
        f"~{SECONDS_PER_SIMULATED_SECOND['drake-continuous', 'native', 'tuned']:.0f} s of "
        "compute per simulated second, tuned"
    ),
    "mjx": "its JAX scans compile for 30-60 s before the first step",
    "newton": (
        f"~{STEPS_PER_SECOND['newton', 'switch', 'tuned']:.0f} steps/s, tuned: a dozen Warp "
        "kernel launches a step"
    ),
    **{
        name: (
            f"~{STEPS_PER_SECOND[name, 'native', 'tuned']:.2g} steps/s, tuned: OpenSim's "
            "error-controlled integrator"
        )
        for name in ("simbody-hc", "simbody-ecf")
    },
    "mujoco-warp": (
        f"~{STEPS_PER_SECOND['mujoco-warp', 'switch', 'tuned']:.0f} steps/s on Warp's CPU "
        "device, tuned"
    ),
}

SuiteOpt = Annotated[
    Path | None, typer.Option("--suite", help="Suite TOML file (default: the shipped suite).")
]
EnginesOpt = Annotated[
    str | None,
    typer.Option("--engines", help="Comma-separated engine variants (default: all installed)."),
]
CompareEnginesOpt = Annotated[
    str | None,
    typer.Option(
        "--engines",
        help="Comma-separated engine variants (default: every installed one but "
        + ", ".join(LEFT_OUT_OF_COMPARE)
        + ", the costliest by far; name one here to run it).",
    ),
]
SettingsOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--settings",
        help="Settings file (TOML, one [ENGINE] table of settings and an optional dt): "
        "its runs are one more profile, named after the file; repeatable. 'stickslip "
        "settings ENGINE' lists an engine's settings; 'stickslip tune' writes best.toml.",
    ),
]
FailOnOpt = Annotated[
    Path | None,
    typer.Option(
        "--fail-on",
        help="Threshold TOML of [[check]] bounds (example: the shipped "
        "compare/suite/thresholds.example.toml); exit 1 when a run exceeds one.",
    ),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option("--workers", help="Dask LocalCluster processes (default: one per core)."),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Run on the Dask scheduler at tcp://host:port instead (its workers "
        "must import stickslip and the engines).",
    ),
]
ToleranceOpt = Annotated[
    str | None,
    typer.Option(
        "--tolerance", metavar="FLOAT",
        help=f"Error a run may have and pass, in the report [x_s] (default: "
        f"{report.DEFAULT_TOLERANCE:g}).",
    ),
]  # fmt: skip
NoLimitOpt = Annotated[
    bool,
    typer.Option(
        "--no-limit",
        help=f"Start even when the estimated time exceeds {LIMIT_SECONDS / 3600:.0f} h on the "
        "workers (without it such a run is refused, with the estimate).",
    ),
]
ForceOpt = Annotated[
    bool,
    typer.Option(
        "--force",
        help="Reuse an output directory: replace the outputs an earlier run wrote there "
        "(only those; other files stay).",
    ),
]
AlphaOpt = Annotated[
    float | None,
    typer.Option(
        "--alpha",
        help="Plate amplitude in units of x_s: alpha = A / x_s with x_s = mu_s (m g + P) / k "
        "[x_s]; or --amplitude.",
    ),
]
AmplitudeOpt = Annotated[
    float | None, typer.Option("--amplitude", help="Plate amplitude A [m]; or --alpha.")
]
OmegaOpt = Annotated[
    float | None,
    typer.Option(
        "--omega",
        help="Plate frequency over the natural one, Omega = 2 pi f / omega with omega = "
        "sqrt(k/m) [dimensionless]; or --frequency.",
    ),
]
FrequencyOpt = Annotated[
    float | None, typer.Option("--frequency", help="Plate frequency f [Hz]; or --omega.")
]
EtaOpt = Annotated[
    float | None,
    typer.Option(
        "--eta", help="Friction ratio eta = mu_k / mu_s, in [0, 1] [dimensionless]; or --mu-k."
    ),
]
MuKOpt = Annotated[
    float | None,
    typer.Option(
        "--mu-k", help="Kinetic friction coefficient mu_k <= mu_s [dimensionless]; or --eta."
    ),
]
MassOpt = Annotated[
    float | None, typer.Option("--mass", help=f"Block mass m [kg] {_wiper('mass', ' kg')}.")
]
StiffnessOpt = Annotated[
    float | None,
    typer.Option("--stiffness", help=f"Spring stiffness k [N/m] {_wiper('stiffness', ' N/m')}."),
]
MuSOpt = Annotated[
    float | None,
    typer.Option(
        "--mu-s", help=f"Static friction coefficient mu_s [dimensionless] {_wiper('mu_s')}."
    ),
]
LoadOpt = Annotated[
    float | None,
    typer.Option(
        "--load",
        help=f"Normal load P besides the weight, N = m g + P [N] {_wiper('load', ' N')}.",
    ),
]
PeriodsOpt = Annotated[
    float, typer.Option("--periods", help="Duration [plate periods, 2 pi / omega_b].")
]
X0Opt = Annotated[
    float | None,
    typer.Option(
        "--x0", help="Initial position [x_s] (default: relative rest on the plate, x_b(0))."
    ),
]
V0Opt = Annotated[
    float | None,
    typer.Option(
        "--v0",
        help="Initial velocity [x_s omega, omega = sqrt(k/m)] (default: relative rest on "
        "the plate, x_b'(0)).",
    ),
]


@app.command("suite", short_help="Run a suite of scenarios on the engines.")
def suite_command(
    suite: SuiteOpt = None,
    engines: EnginesOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("stickslip-out"),
    fail_on: FailOnOpt = None,
    force: ForceOpt = False,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    tolerance: ToleranceOpt = None,
    no_limit: NoLimitOpt = False,
    settings: SettingsOpt = None,
) -> None:
    """Run every scenario of a suite on the engines; write results, report, recordings."""
    try:
        chosen = load_suite(suite if suite is not None else default_suite_path())
    except InputError as exc:
        _fail_input(exc)
    _run(chosen, engines, out, fail_on, workers=workers, scheduler=scheduler,
         tolerance=tolerance, force=force, no_limit=no_limit, settings=settings)  # fmt: skip


@app.command("compare", short_help="Every engine on one scenario, side by side.")
def compare_command(
    out: Annotated[Path, typer.Option("--out", help="Output directory.")],
    amplitude: AmplitudeOpt = None,
    alpha: AlphaOpt = None,
    frequency: FrequencyOpt = None,
    omega: OmegaOpt = None,
    mu_k: MuKOpt = None,
    eta: EtaOpt = None,
    mass: MassOpt = None,
    stiffness: StiffnessOpt = None,
    mu_s: MuSOpt = None,
    load: LoadOpt = None,
    periods: PeriodsOpt = 10.0,
    dt: Annotated[
        list[float] | None,
        typer.Option("--dt", help="Engine step [s]; repeat for several (default: 1e-5 s)."),
    ] = None,
    x0: X0Opt = None,
    v0: V0Opt = None,
    engines: CompareEnginesOpt = None,
    fail_on: FailOnOpt = None,
    force: ForceOpt = False,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    tolerance: ToleranceOpt = None,
    no_limit: NoLimitOpt = False,
    settings: SettingsOpt = None,
) -> None:
    """Every engine on one scenario, side by side: the same outputs as the suite.

    The system is given in SI units (--amplitude, --frequency, --mu-k) or by the paper's
    groups (--alpha, --omega, --eta), one way per quantity; block, spring, mu_s and load
    default to the paper's wiper blade.
    """
    fields = _fields(
        amplitude=amplitude, alpha=alpha, frequency=frequency, omega=omega, mu_k=mu_k,
        eta=eta, mass=mass, stiffness=stiffness, mu_s=mu_s, load=load, periods=periods,
        dt=dt, x0=x0, v0=v0,
    )  # fmt: skip
    suite = _one_scenario("compare", fields)
    engines = _compare_engines(engines, suite)
    _run(suite, engines, out, fail_on, workers=workers, scheduler=scheduler,
         tolerance=tolerance, force=force, no_limit=no_limit, settings=settings)  # fmt: skip


def _fields(**values: Any) -> dict[str, Any]:
    """The command's values under the suite file's field names (``--omega`` is Omega)."""
    return {("Omega" if key == "omega" else key): value for key, value in values.items()}


def _compare_engines(engines: str | None, suite: Suite) -> str | None:
    """``--engines`` as given; by default every installed variant but those of
    `LEFT_OUT_OF_COMPARE`, with one note per variant left out: why, and what its runs
    here would have cost by `compare.cost`."""
    if engines is not None:
        return engines
    chosen = installed_engines()
    left_out = [name for name in chosen if name in LEFT_OUT_OF_COMPARE]
    if not left_out:
        return None
    for name in left_out:
        cost = estimate_seconds(suite_runs(suite, [name]))
        typer.echo(
            f"note: {name} left out ({LEFT_OUT_OF_COMPARE[name]}; {describe(cost)} for its "
            "runs here); name it in --engines to run it",
            err=True,
        )
    return ",".join(name for name in chosen if name not in LEFT_OUT_OF_COMPARE)


@app.command("solve", short_help="The exact reference of one scenario.")
def solve_command(
    amplitude: AmplitudeOpt = None,
    alpha: AlphaOpt = None,
    frequency: FrequencyOpt = None,
    omega: OmegaOpt = None,
    mu_k: MuKOpt = None,
    eta: EtaOpt = None,
    mass: MassOpt = None,
    stiffness: StiffnessOpt = None,
    mu_s: MuSOpt = None,
    load: LoadOpt = None,
    periods: PeriodsOpt = 1.0,
    x0: X0Opt = None,
    v0: V0Opt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write reference.png and reference.rrd into this directory."),
    ] = None,
    force: ForceOpt = False,
    max_events: Annotated[int, typer.Option(help="Event rows to print.")] = 40,
) -> None:
    """The exact reference of one scenario: its events, and optionally a figure and a
    recording. The system is given as for compare (SI units or the paper's groups)."""
    fields = _fields(
        amplitude=amplitude, alpha=alpha, frequency=frequency, omega=omega, mu_k=mu_k,
        eta=eta, mass=mass, stiffness=stiffness, mu_s=mu_s, load=load, periods=periods,
        x0=x0, v0=v0,
    )  # fmt: skip
    spec = _one_scenario("reference", fields, unflagged=SAMPLING_STEP).scenarios[0]
    with ExitStack() as claim:
        if out is not None:  # one run at a time in --out, from its check to its last file
            try:
                claim.enter_context(claim_output(out))
            except InputError as exc:
                _fail_input(exc)
        png, rrd = (None, None) if out is None else _solve_outputs(out, force=force)
        sol = solve(spec.scenario, horizon(spec), x0=spec.x0_si, v0=spec.v0_si)
        print_events(spec, sol.events, max_events)
        if png is not None and rrd is not None:
            try:
                _write_reference(spec, sol, png, rrd)
            except InputError as exc:
                _fail_input(exc)
            out_console.print(f"figure: {png}\nrecording: {rrd}")


def _write_reference(spec: SuiteScenario, sol: Solution, png: Path, rrd: Path) -> None:
    """Write the reference's figure and recording, each whole or not at all.

    Raises
    ------
    OutputError
        When one cannot be written (a full disk), naming it.
    """
    fig = figures.reference_figure(spec, sol)
    with writing(png, "figure"):
        atomic_write(png, lambda tmp: tmp.write_bytes(base64.b64decode(fig.png)))
    check_free_to_record(rrd)
    with writing(rrd, "recording", errors=(OSError, RuntimeError)):  # rerun: RuntimeError
        write_recording(rrd, spec.name, sol.sample(time_grid(spec)), sol.events, [])


def _solve_outputs(out: Path, *, force: bool) -> tuple[Path, Path]:
    """The figure and recording paths in ``out``, checked (or, with ``force``, cleared)."""
    png, rrd = out / "reference.png", out / "reference.rrd"
    try:
        prepare_outputs(out, (png, rrd), force=force)
    except InputError as exc:
        _fail_input(exc)
    return png, rrd


def _sweep_engines(
    engines: str | None,
    friction: list[str] | None,
    profile: list[str] | None,
    dt: list[float],
    settings: Sequence[SettingsProfile],
) -> tuple[EngineRun, ...]:
    """Every (variant, friction, profile, dt) run the named engines support; a mode a
    variant lacks is skipped with a note. Without ``friction`` each variant runs its
    `default_friction` (native, else the emulated switch). The profiles are those of
    ``profile`` (default: tuned, or none beside settings files) and every settings file's,
    on the variants it names (a note for each variant it names that is not run). A value
    given twice is refused (`no_repeats`: an `InputError` naming the flag's field)."""
    for field, values in (("engines", _engines(engines)), ("friction", friction),
                          ("profile", profile), ("dt", dt)):  # fmt: skip
        no_repeats(values or (), field)
    names = installed_engines(_engines(engines) or [])
    built_in = profile if profile is not None else ([] if settings else ["tuned"])
    profiles = [*built_in, *(p.name for p in settings if p.name not in built_in)]
    runs, skipped = expand(names, frictions=friction or "default", profiles=profiles, dts=dt,
                           settings=settings)  # fmt: skip
    for name, absent in skipped:
        err_console.print(f"note: {name} has no friction mode {absent!r}; skipped")
    for mine in settings:
        for variant in (v for v in mine.settings if v not in names):
            _note(f"settings {mine.source}: [{variant}] is not run (not among --engines)")
    if names and not runs:
        _fail(f"--friction: none of {friction} is a mode of {list(names)}")
    return tuple(runs)


def _earlier_sweep(out: Path) -> list[Path]:
    """What an earlier sweep wrote in ``out``: its rows (and their temporaries),
    ``sweep.json``, ``summary.json``, ``agreement.png`` and one ``atlas-<source>.png``
    per source of its rows."""
    cells = out / CELLS_DIR
    sources = {REFERENCE, *(d.name.removeprefix("source=") for d in cells.glob("source=*"))}
    rows = [*cells.glob("source=*/*.parquet"), *cells.glob("source=*/.*.parquet.*.tmp")]
    named = [SPEC_NAME, "summary.json", "agreement.png", *(f"atlas-{s}.png" for s in sources)]
    return [*rows, *(out / name for name in sorted(named))]


def _note_sweep_cost(
    sweep: Sweep,
    out: Path,
    *,
    workers: int | None,
    scheduler: str | None,
    force: bool,
    no_limit: bool,
) -> None:
    """Print the estimated time of the sweep's tasks still to compute in ``out`` -- all of
    them with ``force`` or where ``out`` holds no rows, else those not on disk --
    (`compare.cost.sweep_cost`: the engine runs and the exact reference), shared by
    ``workers`` local processes (default: one per core) or by the workers of an external
    ``scheduler``, whose number is not known here; unless ``no_limit``, refuse it above
    `compare.cost.LIMIT_SECONDS` (`check_limit`)."""
    on_disk = not force and any((out / CELLS_DIR).glob("source=*/*.parquet"))
    pending = [t for t in sweep.tasks() if not t.path(out).exists()] if on_disk else None
    cost = sweep_cost(sweep, pending)
    n = None if scheduler is not None else workers or os.cpu_count() or 1
    if not no_limit:
        check_limit(cost.seconds / (n or 1), workers=n)
    if n is None:
        time = f"{describe(cost.seconds)}, shared by the scheduler's workers"
    else:
        time = describe(cost.seconds / n, workers=n)
    why = [
        *(["engine states stop once settled"] if sweep.early_stop else []),
        *(["batched states step faster"] if any(map(sweep.batches, sweep.engines)) else []),
    ]
    bound = f", at most: {' and '.join(why)}" if why and cost.runs else ""
    typer.echo(f"note: {cost.runs} engine runs, {time} (with the exact reference of "
               f"{cost.cells} cells){bound}", err=True)  # fmt: skip


@app.command("sweep", short_help="Regime atlas over (Omega, alpha) at one eta.")
def sweep_command(
    eta: Annotated[
        float,
        typer.Option(
            "--eta",
            help="Friction ratio eta = mu_k / mu_s, in [0, 1] [dimensionless]; every cell is "
            "the paper's wiper blade (m = 4.7e-4 kg, k = 200 N/m, mu_s = 0.6, P = 0.7 N).",
        ),
    ],
    omega: Annotated[
        str,
        typer.Option(
            "--omega",
            help="Grid of Omega = omega_b / omega [dimensionless], START:STOP:COUNT.",
        ),
    ],
    alpha: Annotated[
        str,
        typer.Option("--alpha", help="Grid of alpha = A / x_s [x_s], START:STOP:COUNT."),
    ],
    out: Annotated[Path, typer.Option("--out", help="Output directory.")],
    log_omega: Annotated[
        bool, typer.Option("--log-omega", help="Space the Omega grid logarithmically.")
    ] = False,
    log_alpha: Annotated[
        bool, typer.Option("--log-alpha", help="Space the alpha grid logarithmically.")
    ] = False,
    engines: Annotated[
        str | None,
        typer.Option(
            "--engines",
            help="Comma-separated engine variants (default: the exact reference only); the "
            "estimated engine time is printed before the sweep starts.",
        ),
    ] = None,
    friction: Annotated[
        list[str] | None,
        typer.Option(
            "--friction",
            help="Engine friction mode; repeatable (default: the engine's own mu_s != mu_k "
            "where it has one, else the switch emulation).",
        ),
    ] = None,
    profile: Annotated[
        list[str] | None,
        typer.Option("--profile", help="Engine profile; repeatable (default: tuned)."),
    ] = None,
    dt: Annotated[
        list[float] | None,
        typer.Option("--dt", help="Engine step [s]; repeatable (default: 1e-5 s)."),
    ] = None,
    settings: Annotated[
        list[Path] | None,
        typer.Option(
            "--settings",
            help="Settings file (TOML, one [ENGINE] table of settings and an optional dt): "
            "its runs are one more profile, named after the file, on the engines it names; "
            "repeatable. With it the built-in profiles run only where --profile names them. "
            "'stickslip settings ENGINE' lists an engine's settings; 'stickslip tune' writes "
            "best.toml.",
        ),
    ] = None,
    periods: Annotated[
        int, typer.Option("--periods", help="Duration at most [surface periods].")
    ] = 50,
    states: Annotated[
        str | None,
        typer.Option(
            "--states",
            help=f"Initial states, comma-separated (default: all of {', '.join(INITIAL_STATES)}).",
        ),
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler address tcp://host:port.")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="LocalCluster processes (default: one per core)."),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the sweep in --out; skip finished cells.")
    ] = False,
    no_early_stop: Annotated[
        bool,
        typer.Option(
            "--no-early-stop",
            help="Run every engine state all --periods (default: looked at every period up "
            f"to {FIRST_LOOKS}, then every {CHUNK_PERIODS}, a state stops once its sections "
            "settle on the same regime at two looks in a row, once shooting on the engine's "
            f"own map (from period {FIRST_SHOT}) finds the sliding orbit it closes in on, "
            "or, not settled, once they are out of reach of settling within --periods: "
            f"still shrinking at every period multiple, but {REACH_MARGIN:g} tolerances off "
            f"at the horizon even at {REACH_SPEEDUP:g}x the rate of their last "
            f"{REACH_WINDOW} periods).",
        ),
    ] = False,
    no_batch: Annotated[
        bool,
        typer.Option(
            "--no-batch",
            help="Run every engine state on its own (default: an engine whose runs batch, "
            f"mjx or mujoco-warp, runs the states of up to {BATCH_CELLS} cells of one Omega "
            "together, each "
            "stopping as it would alone, the same rows). Measured: --omega 0.3:3:2 --alpha "
            "0.1:20:8 --periods 10 --engines mjx, 64 s batched against 75 s without, on 2 "
            "workers (each compiles its batch size's scan, ~17 s).",
        ),
    ] = False,
    scaled_axes: Annotated[
        bool,
        typer.Option(
            "--scaled-axes",
            help="Draw the figures against 1/Omega and alpha/eta, where never-sticking "
            "motions do not depend on eta (default: against Omega and alpha).",
        ),
    ] = False,
    force: ForceOpt = False,
    no_limit: NoLimitOpt = False,
) -> None:
    """Regime atlas over (Omega, alpha) at one eta, on Dask: the exact reference, and the
    named engines against it; rows, summary.json and figures in --out."""
    if force and resume:
        _fail("--force replaces the sweep in --out and --resume continues it; give one")
    claim = ExitStack()  # --out, one run at a time: from --force's clearing to the figures
    try:
        sweep = Sweep(
            eta=eta,
            omega=Axis.parse("Omega", omega, log=log_omega),
            alpha=Axis.parse("alpha", alpha, log=log_alpha),
            engines=_sweep_engines(
                engines, friction, profile, dt or [1e-5], [load_settings(p) for p in settings or ()]
            ),
            periods=periods,
            states=tuple(INITIAL_STATES) if states is None else tuple(_engines(states) or ()),
            early_stop=not no_early_stop,
            batch=not no_batch,
        )
        sweep.validate()
        check_workers(workers)
        if resume:
            check_resumable(out)  # every check before the claim creates --out
        _note_sweep_cost(sweep, out, workers=workers, scheduler=scheduler, force=force,
                         no_limit=no_limit)  # fmt: skip
        claim.enter_context(claim_output(out))
        if force:
            remove_outputs(_earlier_sweep(out), within=out)
        bar = SweepBar()
        try:
            rows = run_sweep(sweep, out, scheduler=scheduler, resume=resume, workers=workers,
                             progress=bar, note=_note)  # fmt: skip
        finally:
            bar.stop()
        written = write_outputs(sweep, rows, out, scaled=scaled_axes)
    except InputError as exc:
        _fail_input(exc)
    except (KeyboardInterrupt, ClusterInterrupted) as exc:
        why = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"interrupted: {exc}"
        kept = len(list((out / CELLS_DIR).glob("*/*.parquet")))
        typer.echo(f"stickslip: {why}; {kept} finished tasks kept in {out / CELLS_DIR}; "
                   "rerun with --resume to continue", err=True)  # fmt: skip
        raise typer.Exit(EXIT_INTERRUPTED) from None
    finally:
        claim.close()
    print_atlas(written.summary)
    figures = "\n".join(f"figure: {f}" for f in written.figures)
    out_console.print(f"rows: {out / CELLS_DIR}/\nsummary: {written.summary_path}\n{figures}")


def _note(line: str) -> None:
    """A line for the person running the sweep (`run_sweep`'s ``note``)."""
    typer.echo(f"note: {line}", err=True)


@app.command("settings", short_help="An engine's settings, as a settings file to edit.")
def settings_command(
    engine: Annotated[str, typer.Argument(help="Engine variant, e.g. mujoco-joint.")],
) -> None:
    """The settings of ENGINE a settings file (--settings) may set, printed as a settings
    file at the defaults (what a new user of the engine gets): each under a comment of its
    type and range, meaning and tuned value. 'stickslip settings pymunk > mine.toml', edit,
    then 'stickslip compare ... --settings mine.toml'."""
    try:
        chosen = get(engine)
    except ValueError as exc:
        _fail(f"ENGINE: {exc}")
    print_settings(chosen)


@app.command("view", short_help="Open a recording in the rerun viewer.")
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
    _check_recording(recording)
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


def _check_recording(path: Path) -> None:
    """Exit 2 with one line unless ``path`` is a rerun recording (rerun's reader checks its
    header, the FourCC ``RRF2``, without reading the rest)."""
    from rerun.chunk import RrdReader

    try:
        RrdReader(path)
    except (RuntimeError, OSError) as exc:  # rerun says why in one line: what it found
        reason = " ".join(str(exc).split()).removeprefix(f"Failed to read RRD file at {path}: ")
        _fail(f"recording {path} must be a rerun recording (.rrd), got a file it cannot read "
              f"({reason})")  # fmt: skip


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
