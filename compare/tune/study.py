"""The tuning study: an engine's declared settings and dt searched for the cost/accuracy
trade-off on one scenario, by Optuna, with the trials run on the Dask cluster.

A `Tune` is the request (engine variant, friction mode, scenario, metric, dt range, trial
budget, tolerance, seed). `run_study` runs it in an output directory: an Optuna study of two
objectives -- the chosen error metric against the reference (`compare.metrics`) and the
wall time per simulated second -- stored as a journal file (``study.log``), so that an
interrupted study resumes (`run_study` with ``resume``): the trials finished are kept,
the ones cut short are run again under their own numbers with their own settings, and new
ones are asked until the budget is reached -- no trial lost or repeated. Its first trials
are the engine's built-in profiles (`Tune.first_trials`: the default at the middle of the
dt range, the tuned one there and across the range), so the front is seen against them
and the search starts from them. The sampler (multivariate TPE) treats a trial
above the user's tolerance as infeasible, so that the search crowds where the cheapest
acceptable settings are. A trial whose run fails (a crash, a NaN, a
solver failure: a failed `reference.Trajectory`) or whose metric is not a number is a
trial of state FAIL with its message, not a dead study.

Costs are measured wall times, so they vary from run to run (and with the machine's
load) and the settings TPE proposes after the first trials depend on them; the error of
given settings and dt is deterministic (the engines are: contract rule 11).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from engines import PROFILES, Engine, Setting, SettingValue, get
from reference import Solution, solve

from ..cluster import Call, as_finished
from ..engine_runs import EngineRun
from ..files import InputError, OutputError, atomic_write
from ..suite.run import run_task
from ..suite.suite_file import SuiteScenario

__all__ = [
    "DT_PARAM",
    "METRICS",
    "STUDY_NAME",
    "Trial",
    "Tune",
    "run_study",
    "scan",
    "scan_size",
    "solve_reference",
]

#: The metrics a study may minimise: errors against the reference, lower is better.
METRICS = (
    "max_abs_err_xs",
    "rms_err_xs",
    "peak_amp_err_max_xs",
    "timing_err_max_periods",
    "creep_max_xs",
    "spectrum_rel_err",
)
#: The search parameter that is the step, beside the declared settings.
DT_PARAM = "dt"
#: Steps across the dt range the tuned profile is a first trial at (odd: one is the middle).
TUNED_STEPS = 5
#: The study's name in its storage, and the files of a study's directory.
STUDY_NAME = "stickslip-tune"
JOURNAL_NAME = "study.log"
SPEC_NAME = "tune.json"


@dataclass(frozen=True)
class Tune:
    """What a study searches: the engine's settings and dt on one scenario.

    Attributes
    ----------
    variant, friction : str
        The engine variant and its friction mode.
    scenario : SuiteScenario
        The scenario (its ``dts`` are not used: dt is searched in ``dt_range``).
    metric : str
        The error minimised, one of `METRICS`.
    dt_range : (float, float)
        The steps searched [s], log-uniformly, low to high.
    trials : int
        The budget: trials in all, the ones of an interrupted study included.
    tolerance : float
        The error the user accepts: the sampler treats a trial above it as infeasible
        (TPE's constraints), so the search crowds where the cheapest acceptable settings
        are, not along the whole front.
    seed : int
        The sampler's seed.
    """

    variant: str
    friction: str
    scenario: SuiteScenario
    metric: str
    dt_range: tuple[float, float]
    trials: int
    tolerance: float
    seed: int = 0

    @property
    def engine(self) -> Engine:
        return get(self.variant)

    @property
    def dt_middle(self) -> float:
        """The geometric middle of the dt range: the step of the default profile's trial."""
        low, high = self.dt_range
        return math.sqrt(low * high)

    def first_trials(self) -> list[tuple[str, float]]:
        """The built-in profiles the study starts from, (profile, dt): the default at the
        middle of the dt range, then the tuned profile there and at `TUNED_STEPS` - 1
        more steps log-spaced across the range (coarsest first) -- the front a user has
        without tuning, for the search to beat; as many as the budget leaves room for
        beside one search."""
        steps = np.geomspace(*self.dt_range, TUNED_STEPS)[::-1]
        middle = TUNED_STEPS // 2
        steps[middle] = self.dt_middle  # the default's step exactly (geomspace rounds it)
        order = [middle, *(i for i in range(TUNED_STEPS) if i != middle)]
        firsts = [("default", self.dt_middle), *(("tuned", float(steps[i])) for i in order)]
        return firsts[: self.trials - 1]

    def validate(self) -> None:
        """Check the request as a whole.

        Raises
        ------
        InputError
            Naming the field: an engine without declared settings, a metric not in
            `METRICS`, a dt range not 0 < low <= high <= the engine's `max_dt`, or a
            budget under 3 trials (the two profiles and one search).
        """
        engine = self.engine
        if not engine.settings_space:
            raise InputError(f"engine {self.variant} declares no settings to tune",
                             field="engines")  # fmt: skip
        if self.metric not in METRICS:
            raise InputError(f"metric must be one of {list(METRICS)}, got {self.metric!r}",
                             field="metric")  # fmt: skip
        low, high = self.dt_range
        dt_max = engine.max_dt(self.scenario.scenario)
        if not (0 < low <= high <= dt_max):
            raise InputError(
                f"dt must be a range LOW:HIGH with 0 < LOW <= HIGH <= {dt_max:.3g} s (the "
                f"engine's coarsest step on this scenario), got {low:g}:{high:g}",
                field="dt",
            )
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 3:
            raise InputError(
                f"trials must be an integer >= 3 (the default and tuned profiles, and at "
                f"least one search), got {self.trials!r}",
                field="trials",
            )
        for profile in PROFILES:
            self.run(f"check-{profile}", engine.profile_settings(profile), low).validate(
                self.scenario.scenario
            )

    def run(self, name: str, settings: Mapping[str, SettingValue], dt: float) -> EngineRun:
        """The engine run of ``settings`` at ``dt``, under profile ``name``."""
        return EngineRun(self.variant, self.friction, name, dt, settings=tuple(settings.items()))

    def distributions(self) -> dict[str, Any]:
        """The Optuna distribution of each declared setting and of dt."""
        from optuna.distributions import FloatDistribution

        space = {name: _distribution(s) for name, s in self.engine.settings_space.items()}
        return {**space, DT_PARAM: FloatDistribution(*self.dt_range, log=True)}

    def to_json(self) -> dict[str, Any]:
        """The request as JSON values (``tune.json``): what a resumed study must repeat."""
        s = self.scenario
        return {
            "variant": self.variant,
            "friction": self.friction,
            "scenario": {**s.parameters(), "name": s.name},
            "metric": self.metric,
            "dt_range": list(self.dt_range),
            "trials": self.trials,
            "tolerance": self.tolerance,
            "seed": self.seed,
        }


def _distribution(setting: Setting) -> Any:
    """The Optuna distribution of a declared setting (its range, on a log scale where it
    spans decades; its choices)."""
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    if setting.kind is bool:
        return CategoricalDistribution([False, True])
    if setting.kind is str:
        return CategoricalDistribution(list(setting.choices))
    assert setting.low is not None and setting.high is not None
    if setting.kind is int:
        return IntDistribution(int(setting.low), int(setting.high), log=setting.log)
    return FloatDistribution(setting.low, setting.high, log=setting.log)


@dataclass(frozen=True)
class Trial:
    """One finished trial: its settings and dt, and what the run gave.

    ``error`` is the study's metric, ``cost`` the wall time per simulated second; both
    NaN for a failed trial (``status`` ``"failed"``, ``message`` says why). ``profile``
    names the built-in profile a trial is (``"default"``, ``"tuned"``), else is empty.
    """

    number: int
    profile: str
    settings: dict[str, SettingValue]
    dt: float
    status: str
    message: str
    error: float
    cost: float
    creep: float
    wall_time: float
    steps: int

    def row(self) -> dict[str, Any]:
        """The trial as a row of ``trials.parquet`` (settings flat, by name)."""
        fields = asdict(self)
        settings = fields.pop("settings")
        return {"number": fields.pop("number"), "profile": fields.pop("profile"),
                **settings, **fields}  # fmt: skip


def solve_reference(tune: Tune) -> Solution:
    """The exact reference of the tune's scenario, past the latest time a trial reaches
    (a run's last step may end up to one step, at most the coarsest dt, past t_end)."""
    spec = tune.scenario
    return solve(spec.scenario, spec.t_end + tune.dt_range[1], x0=spec.x0_si, v0=spec.v0_si)


def warm_up(job: EngineRun, spec: SuiteScenario) -> None:
    """Run the engine for a few steps (on every Dask worker, before the first trial): its
    import, and any compilation, is then not counted in a trial's wall time -- measured
    without it, the first trial on each worker cost mujoco-joint 8x its step's due."""
    job.simulate(spec.scenario, t_end=10 * job.dt)


def evaluate(spec: SuiteScenario, sol: Solution, job: EngineRun, metric: str) -> dict[str, Any]:
    """One trial's run (on a Dask worker): the engine on the scenario, summarised against
    the exact solution; the metric, creep, wall time and steps."""
    _, row = run_task(spec, sol, job)
    return {
        "status": row["status"],
        "message": row["message"],
        "error": float(row.get(metric, math.nan)),
        "creep": float(row.get("creep_max_xs", math.nan)),
        "wall_time": float(row["wall_time"]),
        "steps": int(row["steps"]),
    }


def run_study(
    tune: Tune,
    out: Path,
    client: Any,
    sol: Solution,
    *,
    resume: bool = False,
    progress: Callable[[Trial, int, int], None] | None = None,
) -> list[Trial]:
    """Run (or resume) the study of ``tune`` in ``out`` on the Dask ``client`` (one trial
    in flight per worker thread), against the exact solution ``sol`` (`solve_reference`);
    every trial, by number.

    ``progress(trial, done, budget)`` is called as each trial is told to the study.
    ``out/trials.parquet`` is not written here (`compare.tune.outputs`).

    Raises
    ------
    InputError
        With ``resume``: no study in ``out``, or one of another request (``field`` =
        ``"resume"``, naming what differs; a new budget is no other request: the study
        goes on to it).
    OutputError
        Without ``resume``: ``out`` holds a study already.
    """
    import optuna
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = _storage(tune, out, resume)
    sampler = optuna.samplers.TPESampler(seed=tune.seed, multivariate=True, constant_liar=True)
    study = optuna.create_study(
        study_name=STUDY_NAME,
        storage=storage,
        sampler=sampler,
        directions=["minimize", "minimize"],
        load_if_exists=resume,
    )
    engine = tune.engine
    if not study.trials:
        for profile, dt in tune.first_trials():
            study.enqueue_trial({**engine.profile_settings(profile), DT_PARAM: dt},
                                user_attrs={"profile": profile})  # fmt: skip
    distributions = tune.distributions()
    done = [t for t in study.trials if t.state.is_finished()]
    cut_short = [t for t in study.trials if t.state == TrialState.RUNNING]

    asked: dict[int, Any] = {}  # the optuna.Trial of each trial in flight, by number

    def calls() -> Iterator[Call[int]]:
        # The trials cut short first, under their numbers; then new ones, asked as slots
        # free up (each ask sees every result told so far).
        for frozen in cut_short:
            trial = asked[frozen.number] = optuna.trial.Trial(study, frozen._trial_id)
            yield _call(tune, frozen.number, _suggested(trial, distributions), sol)
        while len(study.trials) < tune.trials:
            trial = study.ask(distributions)
            asked[trial.number] = trial
            yield _call(tune, trial.number, trial.params, sol)

    trials = {t.number: _from_frozen(t) for t in done}
    client.run(warm_up, tune.run("warm-up", {}, tune.dt_range[1]), tune.scenario)
    threads = max(sum(client.nthreads().values()), 1)
    for number, result, error in as_finished(client, calls(), window=threads):
        outcome = result or {"status": "failed", "message": error or "no result"}
        trials[number] = _told(study, asked.pop(number), outcome, tune)
        if progress is not None:
            progress(trials[number], len(trials), tune.trials)
    return [trials[n] for n in sorted(trials)]


def _storage(tune: Tune, out: Path, resume: bool) -> Any:
    """The study's journal storage in ``out``, after checking ``tune.json`` there."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    spec_path, journal = out / SPEC_NAME, out / JOURNAL_NAME
    current = json.loads(json.dumps(tune.to_json()))
    if resume:
        if not spec_path.exists() or not journal.exists():
            raise InputError(f"{out} holds no study to resume (no {SPEC_NAME} and "
                             f"{JOURNAL_NAME}); run without --resume", field="resume")  # fmt: skip
        try:
            stored = json.loads(spec_path.read_text())
        except (OSError, ValueError) as exc:
            raise OutputError(f"{spec_path}: cannot read the study to resume ({exc})") from None
        diff = sorted(k for k in stored.keys() | current.keys()
                      if k != "trials" and stored.get(k) != current.get(k))  # fmt: skip
        if diff:
            raise InputError(
                f"{out} holds a different study (differs in {', '.join(diff)}); give the "
                "same arguments (--trials may grow: the study goes on to the new budget), "
                "or choose another output directory",
                field="resume",
            )
        atomic_write(spec_path, lambda tmp: tmp.write_text(json.dumps(current, indent=1)))
    else:
        if spec_path.exists() or journal.exists():
            raise OutputError(
                f"{out} holds a study already: --resume it, or choose another output directory"
            )
        atomic_write(spec_path, lambda tmp: tmp.write_text(json.dumps(current, indent=1)))
    return JournalStorage(JournalFileBackend(str(journal)))


def _suggested(trial: Any, distributions: Mapping[str, Any]) -> dict[str, Any]:
    """Every parameter of a trial cut short: those it has, and those a Ctrl-C in the
    middle of its ask left out, sampled now (a suggestion it has returns its value)."""
    from optuna.distributions import FloatDistribution, IntDistribution

    for name, d in distributions.items():
        if isinstance(d, FloatDistribution):
            trial.suggest_float(name, d.low, d.high, log=d.log)
        elif isinstance(d, IntDistribution):
            trial.suggest_int(name, d.low, d.high, log=d.log)
        else:
            trial.suggest_categorical(name, d.choices)
    return dict(trial.params)


def _call(tune: Tune, number: int, params: Mapping[str, Any], sol: Solution) -> Call[int]:
    """Trial ``number``'s run as a Dask call (its key unique to this process's run)."""
    settings = {k: v for k, v in params.items() if k != DT_PARAM}
    job = tune.run(f"trial-{number}", settings, float(params[DT_PARAM]))
    key = f"stickslip-tune-{number}-{time.monotonic_ns()}"
    return Call(number, evaluate, (tune.scenario, sol, job, tune.metric), key)


def _told(study: Any, trial: Any, outcome: Mapping[str, Any], tune: Tune) -> Trial:
    """Tell the study ``trial``'s outcome (FAIL for a failed run or a metric that is not a
    number; feasible where the error is within the tolerance) and return it as a `Trial`.
    What the run gave is kept in the trial's user attributes first: a study cut short
    between the two runs the trial again."""
    metric, t_end = tune.metric, tune.scenario.t_end
    from optuna.trial import TrialState

    error, wall = float(outcome.get("error", math.nan)), float(outcome.get("wall_time", math.nan))
    status, message = str(outcome["status"]), str(outcome.get("message", ""))
    if status == "ok" and not math.isfinite(error):
        status, message = "failed", f"the run gave no {metric} (not a number)"
    attrs = {"status": status, "message": message, "error": error,
             "creep": outcome.get("creep", math.nan), "wall_time": wall,
             "steps": outcome.get("steps", 0)}  # fmt: skip
    for key, value in attrs.items():
        trial.set_user_attr(key, value)
    if status == "ok":
        trial.set_constraint("tolerance", error - tune.tolerance)
        frozen = study.tell(trial, [error, wall / t_end])
    else:
        frozen = study.tell(trial, state=TrialState.FAIL)
    return _from_frozen(frozen)


def _from_frozen(frozen: Any) -> Trial:
    """A finished trial of the storage as a `Trial`."""
    attrs, params = frozen.user_attrs, dict(frozen.params)
    dt = float(params.pop(DT_PARAM))
    ok = attrs.get("status") == "ok" and frozen.values is not None
    error, cost = (float(v) for v in frozen.values) if ok else (math.nan, math.nan)
    return Trial(
        number=frozen.number,
        profile=str(attrs.get("profile", "")),
        settings=params,
        dt=dt,
        status="ok" if ok else "failed",
        message=str(attrs.get("message", "")),
        error=error,
        cost=cost,
        creep=float(attrs.get("creep", np.nan)),
        wall_time=float(attrs.get("wall_time", np.nan)),
        steps=int(attrs.get("steps", 0)),
    )


#: Values of a number scanned by `scan` across its range (its best value besides).
SCAN_POINTS = 7


@dataclass(frozen=True)
class ScanRun:
    """One run of the sensitivity scan around the best trial: ``name`` (a setting, or
    ``"dt"``) at ``value``, every other setting at the best trial's; or, with ``name``
    ``"tuned"``, the engine's tuned profile at the best trial's dt."""

    name: str
    value: SettingValue
    status: str
    message: str
    error: float
    creep: float
    cost: float


def scan_values(
    setting: Setting | None, best: SettingValue, dt_range: tuple[float, float]
) -> list[SettingValue]:
    """The values `scan` runs of a setting (None: dt over ``dt_range``): every choice of
    a text or boolean setting, else `SCAN_POINTS` across its range (log-spaced where it is
    searched on a log scale, whole numbers for an integer) with ``best`` among them."""
    if setting is not None and setting.kind in (bool, str):
        return list(setting.choices) if setting.kind is str else [False, True]
    low, high = dt_range if setting is None else (setting.low, setting.high)
    assert low is not None and high is not None
    log = setting is None or setting.log
    grid = np.geomspace(low, high, SCAN_POINTS) if log else np.linspace(low, high, SCAN_POINTS)
    values: list[SettingValue] = [float(v) for v in grid]
    if setting is not None and setting.kind is int:
        values = [round(float(v)) for v in grid]
    return sorted(set(values) | {best})


def scan_size(tune: Tune) -> int:
    """How many runs `scan` makes at most: every setting's and dt's `scan_values` (the
    best value one more), and the tuned profile's run."""
    space = tune.engine.settings_space
    sizes = [len(scan_values(space[name], space[name].default, tune.dt_range)) + 1
             for name in space]  # fmt: skip
    return sum(sizes) + SCAN_POINTS + 1 + 1


def scan(tune: Tune, best: Trial, client: Any, sol: Solution) -> list[ScanRun]:
    """The sensitivity scan around ``best``, on the Dask ``client`` against the exact
    solution ``sol`` (`solve_reference`): each declared
    setting, and dt, over its `scan_values` with the others at the best trial's; and the
    tuned profile at the best trial's dt (is the best at most the tuned profile's error at
    the same step?)."""
    space = tune.engine.settings_space
    jobs: list[tuple[str, SettingValue, EngineRun]] = []
    for name in (*space, DT_PARAM):
        setting = space.get(name)
        current = best.dt if setting is None else best.settings[name]
        for value in scan_values(setting, current, tune.dt_range):
            settings = dict(best.settings) if setting is None else {**best.settings, name: value}
            dt = float(value) if setting is None else best.dt
            jobs.append((name, value, tune.run(f"scan-{len(jobs)}", settings, dt)))
    jobs.append(
        ("tuned", "", tune.run("tuned-here", tune.engine.profile_settings("tuned"), best.dt))
    )
    calls = (Call(i, evaluate, (tune.scenario, sol, job, tune.metric),
                  f"stickslip-scan-{i}-{time.monotonic_ns()}")
             for i, (_, _, job) in enumerate(jobs))  # fmt: skip
    runs: dict[int, ScanRun] = {}
    t_end = tune.scenario.t_end
    for i, result, error in as_finished(client, calls):
        name, value, _ = jobs[i]
        out = result or {"status": "failed", "message": error or "no result"}
        ok = out["status"] == "ok"
        runs[i] = ScanRun(
            name, value, str(out["status"]), str(out.get("message", "")),
            float(out["error"]) if ok else math.nan,
            float(out["creep"]) if ok else math.nan,
            float(out["wall_time"]) / t_end if ok else math.nan,
        )  # fmt: skip
    return [runs[i] for i in sorted(runs)]
