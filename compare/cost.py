"""What engine runs will cost in wall time, said before they start.

A fixed-step engine costs per step: ``ceil(t_end / dt)`` steps at the rate measured for
its variant, friction mode and profile, plus the start of a run (building the model).
``drake-continuous`` is different: its error-controlled integrator picks its own steps
from the dynamics (short ones in the stiff Stribeck regime of a stick), so the number of
steps is not ``t_end / dt`` and its cost is measured per *simulated second* instead, on a
stick-slip motion over one whole surface period. The figures are medians on this
machine; a loaded or faster machine scales them all, and a motion with longer sticks than
the measured case costs ``drake-continuous`` more (see `SECONDS_PER_SIMULATED_SECOND`).

The constants below were measured by ``python -m compare.cost`` (`measure`), which prints
them in this module's format; rerun it after changing an adapter or the machine. A suite
also costs its runner's own process `SCENARIO_SECONDS` a scenario, and a sweep's exact
reference `REFERENCE_CELL_SECONDS` a cell (`sweep_cost`).

A command whose estimate exceeds `LIMIT_SECONDS` (a day) on its workers is refused before
it starts (`check_limit`), unless asked to go on (the command line's ``--no-limit``).

Examples
--------
>>> from compare.engine_runs import EngineRun
>>> seconds = estimate_seconds([(EngineRun("pymunk", "switch"), 0.1)])
>>> 0 < seconds < 1
True
>>> describe(190.0, workers=2)
'about 3 min on 2 workers'
"""

from __future__ import annotations

import functools
import math
import statistics
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engines import PROFILES, REGISTRY
from reference import Scenario
from reference.maps import g0

from .atlas.cells import INITIAL_STATES
from .atlas.sweep import Sweep, Task
from .engine_runs import EngineRun, installed_engines
from .files import InputError
from .suite.run import plan
from .suite.suite_file import Suite, default_suite_path, load_suite

__all__ = [
    "ADAPTIVE",
    "LIMIT_SECONDS",
    "MEASURED",
    "REFERENCE_CELL_SECONDS",
    "SCENARIO_SECONDS",
    "SECONDS_PER_SIMULATED_SECOND",
    "START_SECONDS",
    "STEPS_PER_SECOND",
    "SweepCost",
    "check_limit",
    "describe",
    "estimate_seconds",
    "measure",
    "run_seconds",
    "suite_runs",
    "suite_seconds",
    "sweep_cost",
]

#: When, where and how the constants were measured.
MEASURED = (
    "2026-12-15, `python -m compare.cost` on the project's shared 2-core machine "
    "(median of 3 repeats; dt = 1e-5 s; the default suite's stick-slip scenario, "
    "alpha = 3, Omega = 0.4, eta = 2/3)"
)

#: A key of the measured tables: (variant, friction mode, profile).
Key = tuple[str, str, str]

#: Variants whose integrator chooses its own steps: their cost is per simulated second.
ADAPTIVE = frozenset({"drake-continuous"})

#: Steps per second through the adapter (state sampled every step), per (variant,
#: friction mode, profile): 1800 steps, the time of a 2000-step run less that of a
#: 200-step run (so the model's build is not in it). The mode matters: MuJoCo's switch
#: redoes the step in which a transition falls (~2x its single-coefficient modes).
STEPS_PER_SECOND: dict[Key, float] = {
    ("mujoco-joint", "kinetic", "default"): 4.24e5,
    ("mujoco-joint", "kinetic", "tuned"): 3.89e5,
    ("mujoco-joint", "static", "default"): 4.32e5,
    ("mujoco-joint", "static", "tuned"): 3.91e5,
    ("mujoco-joint", "switch", "default"): 1.94e5,
    ("mujoco-joint", "switch", "tuned"): 1.82e5,
    ("mujoco-contact", "kinetic", "default"): 2.61e5,
    ("mujoco-contact", "kinetic", "tuned"): 3.33e5,
    ("mujoco-contact", "static", "default"): 2.87e5,
    ("mujoco-contact", "static", "tuned"): 3.33e5,
    ("mujoco-contact", "switch", "default"): 1.55e5,
    ("mujoco-contact", "switch", "tuned"): 1.67e5,
    ("pymunk", "kinetic", "default"): 3.52e5,
    ("pymunk", "kinetic", "tuned"): 3.45e5,
    ("pymunk", "static", "default"): 3.55e5,
    ("pymunk", "static", "tuned"): 3.56e5,
    ("pymunk", "switch", "default"): 3.19e5,
    ("pymunk", "switch", "tuned"): 1.94e5,
    ("pybullet", "kinetic", "default"): 2.53e4,
    ("pybullet", "kinetic", "tuned"): 2.59e4,
    ("pybullet", "static", "default"): 2.66e4,
    ("pybullet", "static", "tuned"): 2.7e4,
    ("pybullet", "switch", "default"): 2.36e4,
    ("pybullet", "switch", "tuned"): 1.55e4,
    ("dart", "kinetic", "default"): 8.39e4,
    ("dart", "kinetic", "tuned"): 8.18e4,
    ("dart", "static", "default"): 8.47e4,
    ("dart", "static", "tuned"): 8.29e4,
    ("dart", "switch", "default"): 7.78e4,
    ("dart", "switch", "tuned"): 7.84e4,
    ("drake-discrete", "kinetic", "default"): 1.19e4,
    ("drake-discrete", "kinetic", "tuned"): 2.71e4,
    ("drake-discrete", "static", "default"): 9.38e3,
    ("drake-discrete", "static", "tuned"): 1.76e4,
    # Measured later the same day on the loaded machine, medians of three
    # `measure(["physx", "box2d", "pymunk"])` (each itself a median of 3), where pymunk ran
    # at ~0.5x its figures above: these are on the slow side.
    ("box2d", "kinetic", "default"): 7.14e4,
    ("box2d", "kinetic", "tuned"): 8.2e4,
    ("box2d", "static", "default"): 7.13e4,
    ("box2d", "static", "tuned"): 6.06e4,
    ("box2d", "switch", "default"): 8.82e4,
    ("box2d", "switch", "tuned"): 5.1e4,
    ("physx", "native", "default"): 2.67e4,
    ("physx", "native", "tuned"): 2.63e4,
    ("physx", "kinetic", "default"): 2.38e4,
    ("physx", "kinetic", "tuned"): 2.93e4,
    ("physx", "static", "default"): 2.38e4,
    ("physx", "static", "tuned"): 2.41e4,
    ("physx", "switch", "default"): 2.64e4,
    ("physx", "switch", "tuned"): 2.07e4,
    # `measure(["mjx", "pymunk"])` (pymunk at ~0.5x its figures above). Not counted: the
    # one-time compilation of each scan (~30-60 s per process and friction kind), which a
    # suite's or a sweep's worker pays on its first mjx run of each kind.
    ("mjx", "kinetic", "default"): 1.95e4,
    ("mjx", "kinetic", "tuned"): 2.24e4,
    ("mjx", "static", "default"): 2.04e4,
    ("mjx", "static", "tuned"): 2.04e4,
    ("mjx", "switch", "default"): 7.62e3,
    ("mjx", "switch", "tuned"): 8.95e3,
    # `measure(["simbody-hc", "simbody-ecf", "pymunk"])` on the loaded machine (pymunk at
    # 0.25-0.6x its figures above, ~0.45x the median). OpenSim's integrator is error-
    # controlled inside each step of dt: a HuntCrossley stick costs more than these
    # 2000 steps (mostly a slide) show, ~6x in the tuned profile (its stiff friction slope
    # at v_t = 1e-3 m/s; `engines.simbody_adapter.HC_TUNED`).
    ("simbody-hc", "native", "default"): 3.5e3,
    ("simbody-hc", "native", "tuned"): 1.95e3,
    ("simbody-hc", "kinetic", "default"): 3.43e3,
    ("simbody-hc", "kinetic", "tuned"): 2.52e3,
    ("simbody-hc", "static", "default"): 3.11e3,
    ("simbody-hc", "static", "tuned"): 3.14e3,
    ("simbody-ecf", "native", "default"): 2.79e3,
    ("simbody-ecf", "native", "tuned"): 5.53e3,
    ("simbody-ecf", "kinetic", "default"): 4.84e3,
    ("simbody-ecf", "kinetic", "tuned"): 2.79e3,
    ("simbody-ecf", "static", "default"): 2.82e3,
    ("simbody-ecf", "static", "tuned"): 5.8e3,
    # Medians of three `measure(["newton"])` (each itself a median of 3) on the loaded
    # machine, with `measure(["pymunk"])` between them at 0.7-1x pymunk's figures above;
    # the three spread by 2-4x (load from other sessions). The mode costs nothing of its
    # own: a step is a dozen Warp kernel launches whatever the coefficient. Not counted:
    # loading the compiled kernels, ~4.6 s in each new process (30 s on an empty cache).
    ("newton", "kinetic", "default"): 885,
    ("newton", "kinetic", "tuned"): 608,
    ("newton", "static", "default"): 615,
    ("newton", "static", "tuned"): 474,
    ("newton", "switch", "default"): 586,
    ("newton", "switch", "tuned"): 787,
    # `measure(["mujoco-warp"])` between two `measure(["pymunk"])`, pymunk at ~1.0x its
    # figures above both times. Not counted: the first run on a machine, which compiles
    # Warp's kernels (~45-85 s) into Warp's cache; a later process loads them (~3 s).
    ("mujoco-warp", "kinetic", "default"): 215.0,
    ("mujoco-warp", "kinetic", "tuned"): 67.5,
    ("mujoco-warp", "static", "default"): 203.0,
    ("mujoco-warp", "static", "tuned"): 134.0,
    ("mujoco-warp", "switch", "default"): 175.0,
    ("mujoco-warp", "switch", "tuned"): 131.0,
}

#: Seconds a run of the variant takes besides its steps (building the model, the first
#: state): a 200-step run less 200 steps at its rate, the median over modes and profiles
#: (0 for the time-adaptive variants, whose start is in their per-second figure).
START_SECONDS: dict[str, float] = {
    "mujoco-joint": 0.0015,
    "mujoco-contact": 0.0043,
    "pymunk": 0.00022,
    "pybullet": 0.0035,
    "dart": 0.00062,
    "drake-continuous": 0.0,
    "drake-discrete": 0.021,
    "box2d": 0.0,
    "physx": 0.0012,
    "mjx": 0.012,
    "simbody-hc": 0.0088,
    "simbody-ecf": 0.027,
    "newton": 0.18,
    "mujoco-warp": 0.18,
}

#: Wall seconds per simulated second of the time-adaptive variants, per (variant,
#: friction mode, profile), over one surface period (24 ms) of the stick-slip scenario at
#: dt = 1e-5 s. A long stick costs more than a slide (the README reports ~600 s/s for
#: the tuned profile on the native-stick-slip case); a coarser dt costs less, fewer
#: samples and a softer plate servo (195 s/s there at dt = 3e-4 s), so at coarse steps
#: the estimate is an upper bound.
SECONDS_PER_SIMULATED_SECOND: dict[Key, float] = {
    ("drake-continuous", "native", "default"): 25.4,
    ("drake-continuous", "native", "tuned"): 416.0,
    ("drake-continuous", "kinetic", "default"): 18.3,
    ("drake-continuous", "kinetic", "tuned"): 223.0,
    ("drake-continuous", "static", "default"): 35.3,
    ("drake-continuous", "static", "tuned"): 528.0,
}


#: Seconds a suite's runner spends on each scenario in its own process, besides the engine
#: runs: the exact solve, the recording, the figures and the report's section. Measured
#: (2026-12-15, this machine): suites of 1, 9 and 17 scenarios of one 1-period pymunk run
#: each took 6.0, 11.3 and 17.3 s, 0.7 s a scenario over a fixed ~5.5 s.
SCENARIO_SECONDS = 0.7

#: Compute seconds of the exact reference per cell of a sweep, its four initial states
#: (`compare.atlas.cells.INITIAL_STATES`) up to 50 surface periods each. Measured
#: (2026-12-15, this machine, one process, CPU time, best of two; with `long_term`
#: settling by shooting): 60 x 60 cells over the atlas benchmark's grid (Omega 0.05..3,
#: alpha 0.1..20) took 0.41 ms a cell at eta = 0.85 and 0.47 ms at 0.2.
#: A cell that settles stops early, so more periods cost at most proportionally; cells at
#: low Omega cost more (3.8 ms at Omega = 1e-4, many events a surface period).
REFERENCE_CELL_SECONDS = 4.7e-4

#: The most estimated time, on the workers at hand, that a command starts without being
#: told to (`check_limit`): a day.
LIMIT_SECONDS = 24 * 3600.0


#: What a run of a configuration never measured here (an engine plug-in's) is counted at:
#: below the fixed-step rates of the tables above (the slowest, 7.6e3, MJX's switch) but
#: those of the GPU engines run on the CPU, so that its estimate errs long.
UNMEASURED_STEPS_PER_SECOND = 1e3


#: The run that calibrates the rates to this machine (`machine_scale`): pymunk's tuned
#: switch, `CALIBRATION_STEPS` steps of the stick-slip case after 200 (the model's build
#: and the first steps' caches cancel out), best of two.
CALIBRATION = ("pymunk", "switch", "tuned")
CALIBRATION_STEPS = 2000


@functools.cache
def machine_scale() -> float:
    """How many times longer this machine takes for the engines' steps than the machine
    the rates were measured on: pymunk's `CALIBRATION` run's time here over its
    tabulated rate's (measured once a process, ~0.05 s; 1.0 where pymunk's run fails).
    The engines step in Python loops, so their rates scale together with the machine's
    speed, if not all by the same factor (2026-12-22, a slower 2-core machine: a plan of
    five engines took 3.2x its uncalibrated estimate, pymunk's calibration run 1.8x).
    """
    variant, friction, profile = CALIBRATION
    spec = next(s for s in load_suite(default_suite_path()).scenarios if s.name == "stick-slip")
    run = EngineRun(variant, friction, profile, 1e-5)

    def wall(steps: int) -> float:
        return run.simulate(spec.scenario, t_end=steps * 1e-5).run.wall_time

    wall(200)  # imports, caches
    seconds = min(wall(200 + CALIBRATION_STEPS) - wall(200) for _ in range(2))
    if not seconds > 0:
        return 1.0
    return seconds * STEPS_PER_SECOND[CALIBRATION] / CALIBRATION_STEPS


def run_seconds(run: EngineRun, t_end: float) -> float:
    """Estimated wall seconds of one engine run from t = 0 to ``t_end`` [s] on this
    machine (the tabulated rates scaled by `machine_scale`); a configuration never
    measured (`measure`) at `UNMEASURED_STEPS_PER_SECOND`."""
    return float(_run_seconds(run, np.asarray(t_end, dtype=float)))


def _run_seconds(run: EngineRun, t_end: NDArray[np.float64]) -> NDArray[np.float64]:
    """`run_seconds` of ``run`` for each of the horizons ``t_end``."""
    # a user's profile is costed as the tuned one (its settings were never measured)
    profile = run.profile if run.profile in PROFILES else "tuned"
    start, key = START_SECONDS.get(run.variant, 0.0), (run.variant, run.friction, profile)
    if run.variant in ADAPTIVE:
        seconds = start + t_end * SECONDS_PER_SIMULATED_SECOND[key]
    else:
        rate = STEPS_PER_SECOND.get(key, UNMEASURED_STEPS_PER_SECOND)
        seconds = start + np.ceil(t_end / run.dt - 1e-9) / rate
    return seconds * machine_scale()


def estimate_seconds(runs: Iterable[tuple[EngineRun, float]], *, workers: int = 1) -> float:
    """Estimated wall seconds of the engine runs ``runs``, each an (EngineRun, t_end [s])
    pair, shared evenly by ``workers`` parallel processes.

    Only the engines' time: the metrics, recordings and report of a suite add a few
    seconds, the reference solves less (they are exact and fast).
    """
    return sum(run_seconds(run, t_end) for run, t_end in runs) / max(workers, 1)


def suite_seconds(
    runs: Iterable[tuple[EngineRun, float]], scenarios: int, *, workers: int = 1
) -> float:
    """Estimated wall seconds of a suite: its engine ``runs`` (`estimate_seconds`) shared
    by ``workers``, and `SCENARIO_SECONDS` for each of its ``scenarios`` in the runner's
    own process.

    >>> suite_seconds([], 100)
    70.0
    """
    return estimate_seconds(runs, workers=workers) + scenarios * SCENARIO_SECONDS


def check_limit(seconds: float, *, workers: int | None) -> None:
    """Refuse an estimate above `LIMIT_SECONDS`.

    Parameters
    ----------
    seconds : float
        The estimated wall time on ``workers`` processes [s].
    workers : int or None
        How many share the work; None for the workers of an external scheduler, which
        are not counted here (``seconds`` is then the whole compute).

    Raises
    ------
    InputError
        ``field = "no_limit"``: the estimate, the limit and how to go on regardless.

    Examples
    --------
    >>> check_limit(3600.0, workers=2)
    >>> check_limit(2e5, workers=2)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    compare.files.InputError: the estimated time, about 56 h on 2 workers, is above the ...
    """
    if seconds <= LIMIT_SECONDS:
        return
    on = describe(seconds, workers=workers or 1)
    if workers is None:
        on += " (the scheduler's workers are not counted)"
    raise InputError(
        f"the estimated time, {on}, is above the limit of {LIMIT_SECONDS / 3600:.0f} h; make "
        "the run smaller, or give --no-limit to start it anyway",
        field="no_limit",
    )


def suite_runs(suite: Suite, engines: Sequence[str] | None = None) -> list[tuple[EngineRun, float]]:
    """Every engine run of ``suite`` on ``engines`` (default: every installed variant) with
    its t_end, as the suite runner plans them (`compare.suite.run.plan`).

    Raises
    ------
    InputError
        For an unknown or uninstalled engine (``field = "engines"``).
    """
    chosen = installed_engines(engines)
    return [
        (job, spec.t_end) for spec in suite.scenarios for job in plan(spec, chosen, suite.settings)
    ]


@dataclass(frozen=True)
class SweepCost:
    """What a sweep's tasks cost: their engine runs, their reference cells, and the
    estimated compute seconds of both (on one worker)."""

    runs: int
    cells: int
    seconds: float


def sweep_cost(sweep: Sweep, tasks: Iterable[Task] | None = None) -> SweepCost:
    """The estimated cost of ``sweep``'s ``tasks`` (default: all of them, counted from the
    grid, so a grid of millions of cells is estimated in a moment).

    An engine task runs every initial state that exists in its cell (the sliding cycle's
    where alpha >= g0, eq. 22), ``periods`` surface periods each (`run_seconds`: an
    upper bound where ``sweep.early_stop`` stops a state once it has settled, and for the
    states of a batched strip, `Sweep.batches`, which step faster together than alone --
    mjx: 3.0x at 24 states, 1.35x at 8 (`compare.atlas.sweep.BATCH_CELLS`) -- though a
    batch goes on until its last state stops); a
    reference cell costs `REFERENCE_CELL_SECONDS`, scaled by its states and by ``periods``
    over 50 where more (an upper bound: a cell that settles stops early).
    """
    engine_cells: dict[EngineRun, NDArray[np.float64]] = {}  # (Omega, alpha) rows
    if tasks is None:
        grid = np.meshgrid(sweep.omega.values(), sweep.alpha.values(), indexing="ij")
        pairs = np.column_stack([grid[0].ravel(), grid[1].ravel()])
        cells = len(pairs)
        engine_cells = {run: pairs for run in sweep.engines}
    else:
        cells = 0
        gathered: dict[EngineRun, list[tuple[float, float]]] = {}
        for task in tasks:
            if task.engine is None:
                cells += len(task.cells)
            else:
                gathered.setdefault(task.engine, []).extend((o, a) for _, _, o, a in task.cells)
        engine_cells = {run: np.array(c, dtype=float) for run, c in gathered.items()}
    per_cell = REFERENCE_CELL_SECONDS * len(sweep.states) / len(INITIAL_STATES)
    seconds = cells * per_cell * max(sweep.periods / 50.0, 1.0)
    omega_n = Scenario.from_dimensionless(alpha=1.0, Omega=1.0, eta=sweep.eta).omega_n
    runs = 0
    for run, at in engine_cells.items():
        omega, alpha = at[:, 0], at[:, 1]
        states = np.full(len(at), len(sweep.states))
        if "cycle" in sweep.states:
            states -= alpha < g0(Omega=omega, eta=sweep.eta)
        t_end = sweep.periods * 2.0 * math.pi / (omega * omega_n)
        runs += int(states.sum())
        seconds += float(np.sum(states * _run_seconds(run, t_end)))
    return SweepCost(runs, cells, seconds)


def describe(seconds: float, *, workers: int = 1) -> str:
    """An estimate in words: ``about 40 s on 1 worker``, ``about 3 min on 2 workers``.

    >>> describe(0.2), describe(44.0), describe(9000.0, workers=16)
    ('under a second on 1 worker', 'about 44 s on 1 worker', 'about 2.5 h on 16 workers')
    >>> describe(1.4e6)
    'about 389 h on 1 worker'
    """
    on = f"on {workers} worker" + ("s" if workers != 1 else "")
    if seconds < 1:
        return f"under a second {on}"
    if seconds < 100:
        return f"about {seconds:.0f} s {on}"
    if seconds < 100 * 60:
        return f"about {seconds / 60:.0f} min {on}"
    hours = seconds / 3600
    return f"about {hours:.2g} h {on}" if hours < 100 else f"about {hours:.0f} h {on}"


# --- measuring the constants ----------------------------------------------------------------


def measure(
    variants: Sequence[str] | None = None, *, repeats: int = 3, dt: float = 1e-5
) -> tuple[dict[Key, float], dict[str, float], dict[Key, float]]:
    """Measure `STEPS_PER_SECOND`, `START_SECONDS` and `SECONDS_PER_SIMULATED_SECOND` on
    this machine for the installed ``variants`` (default: all), medians of ``repeats``.

    Returns
    -------
    steps_per_second, start_seconds, seconds_per_simulated_second : dict
        In the format of the constants.
    """
    spec = next(s for s in load_suite(default_suite_path()).scenarios if s.name == "stick-slip")
    scenario = spec.scenario
    rates: dict[Key, float] = {}
    starts: dict[str, float] = {}
    per_second: dict[Key, float] = {}

    def wall(run: EngineRun, steps: int) -> float:
        """The median wall time of ``steps`` steps of ``run`` (the engine's own clock)."""
        times = [run.simulate(scenario, t_end=steps * dt).run.wall_time for _ in range(repeats)]
        return statistics.median(times)

    for variant in installed_engines(variants):
        modes = REGISTRY[variant].capabilities.friction_modes
        wall(EngineRun(variant, modes[0], PROFILES[0], dt), 10)  # imports, JIT, caches
        start = []
        for run in (EngineRun(variant, m, p, dt) for m in modes for p in PROFILES):
            key = (variant, run.friction, run.profile)
            if variant in ADAPTIVE:
                period = math.ceil(scenario.period_b / dt)
                per_second[key] = wall(run, period) / (period * dt)
                continue
            short, long = wall(run, 200), wall(run, 2000)
            rates[key] = 1800 / max(long - short, 1e-9)
            start.append(short - 200 / rates[key])
        starts[variant] = max(statistics.median(start), 0.0) if start else 0.0
    return rates, starts, per_second


def main() -> None:
    """Print freshly measured constants in this module's format."""
    rates, starts, per_second = measure()
    print(f"# measured {time.strftime('%Y-%m-%d')}")
    print("STEPS_PER_SECOND = {")
    for key, value in rates.items():
        print(f"    {key!r}: {value:.3g},")
    print("}\nSTART_SECONDS = {")
    for variant, value in starts.items():
        print(f"    {variant!r}: {value:.2g},")
    print("}\nSECONDS_PER_SIMULATED_SECOND = {")
    for key, value in per_second.items():
        print(f"    {key!r}: {value:.3g},")
    print("}")


if __name__ == "__main__":
    main()
