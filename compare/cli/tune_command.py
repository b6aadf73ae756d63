"""``stickslip tune ENGINE``: search an engine's declared settings and dt for the
cost/accuracy front on one scenario (`compare.tune`), on the Dask cluster the sweep uses.

Exit status as the other commands: 0 done, 2 bad input (one line), 130 interrupted --
the finished trials stay in the study (``study.log``) and ``--resume`` goes on from them.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Annotated

import typer

from engines import get

from ..cluster import ClusterInterrupted, check_workers, dask_client
from ..cost import check_limit, run_seconds
from ..files import InputError, claim_output
from ..suite.suite_file import scenario_system
from ..tune.outputs import BEST_NAME, PARETO_NAME, SUMMARY_NAME, Chosen, choose, write_outputs
from ..tune.study import (
    METRICS,
    SPEC_NAME,
    Trial,
    Tune,
    run_study,
    scan,
    scan_size,
    solve_reference,
)
from .commands import (
    EXIT_INTERRUPTED,
    FLAGS,
    AlphaOpt,
    AmplitudeOpt,
    EtaOpt,
    FrequencyOpt,
    LoadOpt,
    MassOpt,
    MuKOpt,
    MuSOpt,
    NoLimitOpt,
    OmegaOpt,
    PeriodsOpt,
    SchedulerOpt,
    StiffnessOpt,
    ToleranceOpt,
    V0Opt,
    WorkersOpt,
    X0Opt,
    _estimate,
    _fail,
    _fail_input,
    _fields,
    _number,
    _one_scenario,
    _tolerance,
    app,
)
from .render import TuneBar, print_tune

#: The coarsest step over the finest the default dt range spans.
DEFAULT_DT_DECADES = 2
#: Seconds a tune spends on each run besides the engine's steps, one run after another (the
#: sampler's ask, the metrics, the round trip to a worker): measured 11-12 s beyond the
#: engines' own time for 95-122 runs of pymunk, mujoco-joint and pybullet on 2 workers,
#: ~5 s of it the start-up.
SECONDS_PER_RUN = 0.06


@app.command("tune", short_help="Search an engine's settings for the cost/accuracy front.")
def tune_command(
    engine: Annotated[str, typer.Argument(help="Engine variant, e.g. mujoco-joint.")],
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
    periods: PeriodsOpt = 2.0,
    x0: X0Opt = None,
    v0: V0Opt = None,
    dt: Annotated[
        str | None,
        typer.Option(
            "--dt",
            metavar="LOW:HIGH",
            help="Steps searched [s], log-uniformly, or one step (default: the engine's "
            f"coarsest step for the scenario over 10^{DEFAULT_DT_DECADES} up to it).",
        ),
    ] = None,
    friction: Annotated[
        str | None,
        typer.Option(
            "--friction",
            help="Friction mode (default: the engine's closest to the "
            "paper's law: native, else switch).",
        ),
    ] = None,
    trials: Annotated[
        int, typer.Option("--trials", help="Trials in all (the default and tuned profiles first).")
    ] = 60,
    metric: Annotated[
        str, typer.Option("--metric", help=f"Error minimised, one of {', '.join(METRICS)}.")
    ] = METRICS[0],
    tolerance: ToleranceOpt = None,
    seed: Annotated[int, typer.Option("--seed", help="The sampler's seed.")] = 0,
    resume: Annotated[
        bool, typer.Option("--resume", help="Go on with the study in --out (same arguments).")
    ] = False,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    no_limit: NoLimitOpt = False,
) -> None:
    """Search ENGINE's declared settings ('stickslip settings ENGINE') and dt for the
    cost/accuracy trade-off on one scenario (given as for 'compare'): a two-objective
    Optuna study (error against wall time per simulated second) whose trials run on Dask.
    Writes trials.parquet, pareto.png, one sensitivity-SETTING.png per setting (and dt),
    summary.json and best.toml -- the least cost within --tolerance, which
    'stickslip compare ... --settings best.toml' reproduces."""
    tol = _tolerance(tolerance)
    try:
        variant = get(engine)
    except ValueError as exc:
        _fail(f"ENGINE: {exc}")
    if not variant.available():
        _fail(f"ENGINE: engine {engine!r} is not installed (pip install {variant.distribution})")
    fields = _fields(
        amplitude=amplitude, alpha=alpha, frequency=frequency, omega=omega, mu_k=mu_k,
        eta=eta, mass=mass, stiffness=stiffness, mu_s=mu_s, load=load, periods=periods,
        x0=x0, v0=v0,
    )  # fmt: skip
    given = {k: v for k, v in fields.items() if v is not None}
    try:
        check_workers(workers)
        system = scenario_system(given, spell=lambda field: FLAGS.get(field, field))
        dt_range = _dt_range(dt, variant.max_dt(system))
    except InputError as exc:
        _fail_input(exc)
    suite = _one_scenario("tune", {**fields, "dt": sorted(set(dt_range)), "engines": [engine]})
    mode = friction or variant.default_friction
    if mode not in variant.capabilities.friction_modes:
        _fail(f"--friction must be one of {list(variant.capabilities.friction_modes)} for "
              f"{engine}, got {mode!r}")  # fmt: skip
    study = Tune(engine, mode, suite.scenarios[0], metric, dt_range, trials, tol, seed)
    try:
        study.validate()
        runs = trials + scan_size(study)
        each = run_seconds(study.run("estimate", {}, study.dt_middle), study.scenario.t_end)
        n = None if scheduler is not None else workers or os.cpu_count() or 1
        seconds = runs * each / (n or 1) + runs * SECONDS_PER_RUN
        if not no_limit:
            check_limit(seconds, workers=n)
        typer.echo(_estimate(runs, seconds, n).replace(
            "engine runs", f"engine runs ({trials} trials, the rest the sensitivity scan)"
        ), err=True)  # fmt: skip
        with claim_output(out), dask_client(scheduler, workers) as client:
            sol = solve_reference(study)
            with TuneBar(metric) as bar:
                done = run_study(study, out, client, sol, resume=resume, progress=bar.told)
            best, met = _choose(done, tol)
            scans = scan(study, best, client, sol)
            tuned = next(r for r in scans if r.name == "tuned")
            summary = write_outputs(study, done, scans, Chosen(best, met, tol, tuned.error), out)
    except InputError as exc:
        _fail_input(exc)
    except (KeyboardInterrupt, ClusterInterrupted) as exc:
        why = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"interrupted: {exc}"
        typer.echo(f"stickslip: {why}; the finished trials are kept in {out}: run the same "
                   "command with --resume to go on", err=True)  # fmt: skip
        raise typer.Exit(EXIT_INTERRUPTED) from None
    files = [f"{name}: {out / name}" for name in (BEST_NAME, PARETO_NAME, SUMMARY_NAME)]
    files += [f"trials: {out / 'trials.parquet'}", f"request: {out / SPEC_NAME}"]
    print_tune(summary, variant.settings_space.defaults(), files)


def _choose(trials: list[Trial], tolerance: float) -> tuple[Trial, bool]:
    """The trial best.toml holds (`compare.tune.outputs.choose`); exit 2 if none succeeded."""
    try:
        return choose(trials, tolerance)
    except ValueError as exc:
        messages = sorted({t.message for t in trials})
        _fail(f"{exc} (they say: {'; '.join(messages)[:300]})")


def _dt_range(text: str | None, dt_max: float) -> tuple[float, float]:
    """``--dt`` as (low, high): ``LOW:HIGH`` or one step; by default `DEFAULT_DT_DECADES`
    decades up to the engine's coarsest step ``dt_max``."""
    if text is None:
        return dt_max / 10**DEFAULT_DT_DECADES, dt_max
    parts = [_number(p) for p in text.split(":")]
    ok = len(parts) in (1, 2) and all(isinstance(p, float) and math.isfinite(p) for p in parts)
    if not ok:
        raise InputError(f"dt must be LOW:HIGH or one step [s], got {text!r}", field="dt")
    low, high = (parts[0], parts[-1])
    assert isinstance(low, float) and isinstance(high, float)
    return low, high
