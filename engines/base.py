"""The one interface every engine adapter implements, and the law the switch emulates.

`Engine`'s docstring is the contract an adapter fulfils (what it sets, what its `Stepper`
does and may assume, the friction modes and profiles, the optional hooks). The base class
does the bookkeeping once (argument checks in `Engine.run_spec`, the initial state, timing,
the provenance, turning a crash or a NaN into a failed `Trajectory`, a run advanced chunk by
chunk: `Run`); an adapter only builds its model in `Engine._start` and steps it in
`Stepper.advance`. An adapter that steps several runs at once (`Engine.start_batch`) adds
`Engine._start_batch` and its `BatchStepper`; `BatchRun` does each run's bookkeeping as
`Run` does. `PaperLawSwitch` is the paper's friction law, the one place the ``"switch"``
mode's decisions are made.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from reference import RunInfo, Scenario, Trajectory

from .settings import SettingsSpace, SettingValue

__all__ = [
    "FRICTION_MODES",
    "PROFILES",
    "BatchRun",
    "BatchStepper",
    "Capabilities",
    "Engine",
    "PaperLawSwitch",
    "Run",
    "RunSpec",
    "Stepper",
    "check_profile_name",
    "explicit_spring_switch",
    "note_plate_tracking",
]

#: Friction modes: one coefficient (kinetic or static), the emulated switch of the paper's
#: law (eq. 1, 15), or the engine's own static/kinetic model.
FRICTION_MODES = ("kinetic", "static", "switch", "native")
#: Settings profiles: what a new user gets, and the best settings found.
PROFILES = ("default", "tuned")
#: Characters a profile's name may have (it becomes part of file names).
PROFILE_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-.")
#: The longest profile name accepted.
PROFILE_NAME_MAX = 40
#: The coarsest step accepted: the natural period must be resolved by this many steps.
MIN_STEPS_PER_NATURAL_PERIOD = 20


@dataclass(frozen=True)
class Capabilities:
    """What an adapter can represent.

    Attributes
    ----------
    native_static_kinetic : bool
        The engine models mu_s != mu_k itself (friction mode ``"native"``).
    friction_modes : tuple of str
        The modes `simulate` accepts.
    normal_force : bool
        The trajectory carries a normal force (contact models).
    stick_flag : bool
        The trajectory carries the engine's own stick flag.
    notes : str
        Anything the engine cannot model faithfully, in words.
    """

    native_static_kinetic: bool
    friction_modes: tuple[str, ...]
    normal_force: bool = False
    stick_flag: bool = False
    notes: str = ""


@dataclass(frozen=True)
class RunSpec:
    """Validated arguments of one run, handed to `Engine._start`.

    ``t_end`` is the horizon of a one-shot run (`Engine.simulate`); a run started with
    `Engine.start` has none (``inf``): its `Run.advance` calls say how far it goes.
    ``settings`` is the full point of the engine's `Engine.settings_space` the run takes
    (every declared setting, by name): its profile's, or the caller's.
    """

    scenario: Scenario
    t_end: float
    dt: float
    x0: float
    v0: float
    friction: str
    profile: str
    record_every: int
    settings: Mapping[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Number of steps of size dt to reach t_end (the last one may end past it)."""
        return _steps_to(self.t_end, self.dt)

    def records_to(self, t_end: float) -> int:
        """Recorded intervals after the start that reach ``t_end``: the steps to it,
        rounded up to whole intervals of ``record_every`` steps (the last sample may lie
        past it)."""
        return -(-_steps_to(t_end, self.dt) // self.record_every)

    @property
    def mu_start(self) -> float:
        """The single coefficient a constant-friction mode uses (or the switch starts with)."""
        s = self.scenario
        return s.mu_k if self.friction == "kinetic" else s.mu_s


def _steps_to(t_end: float, dt: float) -> int:
    """Number of steps of size ``dt`` from t = 0 to reach ``t_end`` (the last one may end
    past it)."""
    return int(np.ceil(t_end / dt - 1e-9))


class PaperLawSwitch:
    """The paper's friction law (eqs. 1, 15) as a switch of an engine's one coefficient.

    Two forces of a step decide it: ``need``, the friction that keeps the block on the
    plate through the step (the engine's solver sticks iff |need| <= mu N), and ``hold``,
    the friction needed to hold a stick that begins at the end of the step (eq. 15's
    m x_b'' + k x). The two decisions of the law:

    - `slips` -- stuck (bound mu_s N): |need| > F_s starts a slip in this step, with mu_k
      at once.
    - `sticks` -- sliding (bound mu_k N): |need| <= F_k means the engine ends this step at
      relative rest; the stick is granted (mu_s from the next step) only if |hold| <= F_k,
      else the block slides on reversed (a reversal) and mu_k stays.

    An adapter that predicts both forces before each step calls `coefficient`, which keeps
    the state (`stuck`) and applies both decisions. One that observes the step instead
    (MuJoCo's redo: take the step, read the friction the solver applied, undo it on a
    slip) calls `slips` and `sticks` itself with what it saw. Either way the law lives
    here only.

    From relative rest at t = 0 the static bound applies from the first instant.
    """

    __slots__ = ("F_k", "F_s", "mu_k", "mu_s", "stuck")

    def __init__(self, spec: RunSpec) -> None:
        sc = spec.scenario
        self.mu_s, self.mu_k, self.F_s, self.F_k = sc.mu_s, sc.mu_k, sc.F_s, sc.F_k
        #: True while the block is stuck (bound mu_s N), False while it slides (mu_k N).
        self.stuck = spec.v0 == float(sc.plate_velocity(0.0))

    def slips(self, need: float, normal: float | None = None) -> bool:
        """Does a stuck block slip in this step, given the force ``need`` [N] it needs?

        True when |need| exceeds the static bound mu_s N (``normal`` N: the engine's own
        normal force, by default the scenario's, i.e. F_s). A need that is not a number
        cannot be held: it slips.
        """
        bound = self.F_s if normal is None else self.mu_s * normal
        return not abs(need) <= bound

    def sticks(self, need: float, hold: float, normal: float | None = None) -> bool:
        """Is a stick granted to a sliding block at the end of this step (eq. 15)?

        True when the engine stops the block in this step (|need| within the kinetic bound
        mu_k N) and holding it from there needs no more (|hold| within mu_k N); a stop
        whose hold exceeds it is a reversal. ``normal`` as in `slips`.
        """
        bound = self.F_k if normal is None else self.mu_k * normal
        return abs(need) <= bound and abs(hold) <= bound

    def coefficient(self, need: float, hold: float) -> float:
        """The coefficient for the coming step, given its ``need`` and ``hold`` forces [N].

        Updates `stuck`: a slip begins in this step (mu_k at once), or a stick begins at
        its end (mu_s from the next step).
        """
        if self.stuck:
            if not self.slips(need):
                return self.mu_s
            self.stuck = False  # slip begins in this step
        elif self.sticks(need, hold):
            self.stuck = True  # the engine stops the block in this step; hold it from the next
        return self.mu_k


def note_plate_tracking(
    meta: dict[str, Any], scenario: Scenario, x_plate: np.ndarray, x_b: np.ndarray
) -> None:
    """Write rule 8's plate tracking error into ``meta``: max |x_plate - x_b| [m], the
    plate as the engine moved it against the prescribed x_b at the same samples, as
    ``plate_tracking_error``, and over x_s as ``plate_tracking_error_xs``."""
    worst = float(np.max(np.abs(x_plate - x_b)))
    meta["plate_tracking_error"] = worst
    meta["plate_tracking_error_xs"] = worst / scenario.x_s


def explicit_spring_switch(spec: RunSpec) -> Callable[[float, float, float, float], float]:
    """The switch rule (mode ``"switch"``) of an engine whose spring force is explicit and
    whose plate moves at a known velocity in each step: the coefficient before each step.

    The decision is `PaperLawSwitch`'s, on what the engine will do in the step: the
    spring force is k p at the position p before the step, the normal force is N and the
    plate's velocity in the step is s, so the friction that keeps the block on the plate
    through the step is F_need = m (s - v) / dt + k p, and the one that holds a stick from
    the end of the step is F_hold = k p + m (s - s_prev) / dt (eq. 15's k x + m x_b'' on
    the step). PyBullet (its motor target), Box2D and PhysX (their kinematic plates) use it.

    Returns
    -------
    callable
        ``rule(p, v, s, s_prev) -> mu``: the block's position and velocity before the
        step, the plate velocity of this step and of the last one.
    """
    sc = spec.scenario
    m_dt, k = sc.mass / spec.dt, sc.stiffness
    law = PaperLawSwitch(spec)

    def predictive(p: float, v: float, s: float, s_prev: float) -> float:
        kp = k * p
        return law.coefficient(m_dt * (s - v) + kp, kp + m_dt * (s - s_prev))

    return predictive


class Engine(ABC):
    """Base class of the engine adapters: the contract a new adapter fulfils.

    The base does the bookkeeping once -- argument checks (`run_spec`), timing, the
    provenance, turning a crash or a NaN into a failed `Trajectory` (`simulate`), timing a
    bare loop (`bare_steps_per_second`) -- and an adapter only builds its engine's model
    and steps it. The system is the paper's: a block of mass m on a spring of stiffness k
    to a fixed point (force -k x on the block's absolute position x, rest at x = 0),
    pressed by N = m g + P onto a plate that moves as x_b = A sin(omega_b t), with
    static and kinetic Coulomb friction F_s = mu_s N, F_k = mu_k N between them (all from
    the `Scenario`, SI units).

    **What a subclass sets** (class attributes):

    1. ``name`` -- the variant's registry name (e.g. ``"mujoco-joint"``); one engine may
       have several variants (several subclasses).
    2. ``package`` -- the import name of the engine (``"pydrake"``); `available` looks it
       up without importing it, so the module must import its engine lazily (rule 14).
    3. ``distribution`` -- its PyPI distribution name (``"drake"``), for `version`.
    4. ``capabilities`` -- a `Capabilities`: the friction modes `simulate` accepts (a
       subset of `FRICTION_MODES`; ``native_static_kinetic`` is True exactly when
       ``"native"`` is one of them), whether the trajectory carries ``normal`` and
       ``stuck`` (``normal_force``, ``stick_flag``: the trajectory has the array exactly
       when the flag is set), and in ``notes`` what the engine cannot model faithfully.
       The registry tests check every declaration against a run.

    **What `_start(spec, meta)` and its `Stepper` do and may assume** (a run is
    resumable: `start` gives a `Run` that the caller advances chunk by chunk, and
    `simulate` is that run advanced once, to t_end):

    5. They may assume ``spec`` is valid (`run_spec` made it): 0 < dt <= `max_dt`,
       ``spec.friction`` one of the declared modes, ``spec.settings`` a full, checked
       point of `settings_space` (rule 18), ``spec.record_every`` an int >= 1,
       ``spec.x0`` and ``spec.v0`` finite floats (relative rest on the plate, x_b(0) and
       x_b'(0), unless the caller gave them). They must not validate again, and must
       not use ``spec.t_end`` (``inf`` for a run of `start`). `_start` builds the
       model at the run's start and takes no step.
    6. `Stepper.advance` (``records``) steps on from where the engine is -- its own state,
       never rebuilt from (x, v) -- until ``records`` recorded intervals after the start
       are taken: records * record_every steps of dt from t = 0 in all, those of earlier
       calls included (the base asks only for more than it has). Samples are kept every
       ``record_every`` steps: t = 0, r dt, 2 r dt, ... (r = record_every; an index
       times dt, or the engine's own clock to rounding), the first sample is the start
       state itself (x[0] = x0, v[0] = v0 to rounding). Thinning is not physics: a run
       with r > 1 gives the samples of the r = 1 run. Nor is chunking: any sequence of
       calls that ends at the same ``records`` gives the same samples, bit for bit, as
       one call (the same steps in the same order; an adapter that reads a sample's
       forces from the step after it takes that step ahead and keeps it for the next
       call).
    7. `Stepper.trajectory` returns the `Trajectory` of ``spec.scenario`` of every sample
       so far (t = 0 to the last), with, per sample: ``t`` [s]; the
       block's absolute ``x`` [m] and ``v`` [m/s]; the plate's ``x_b``, ``v_b`` as the
       engine moved it (its plate body's state, so a tracking error shows; a kinematic
       plate that lands on x_b exactly may report x_b itself); ``friction`` [N],
       the friction force on the block along x as the engine reports it (its constraint
       or contact force; the first sample may repeat the first step's); ``normal`` [N],
       the normal force, where ``capabilities.normal_force``; ``stuck`` (bool), the
       engine's own stick flag, where ``capabilities.stick_flag``; ``phase`` None (an
       engine does not know its phases exactly; the harness segments the samples).
    8. The plate is prescribed: x_b(t) = A sin(omega_b t), x_b'(t) from
       ``scenario.plate_position`` / ``plate_velocity``. However the engine drives it
       (kinematic body, velocity motor, servo with feedforward), it follows that motion;
       where the plate can deviate the adapter reports max |x_plate - x_b| / x_s as
       ``meta["plate_tracking_error_xs"]``.
    9. ``meta`` is a fresh dict the base hands to `_start`; the stepper writes what it
       measured over the run so far that no other engine has (plate tracking error,
       settings in force, switch counts, integrator steps) and passes it on as
       ``Trajectory(..., meta=meta)``. The provenance is not the adapter's: the base
       sets ``Trajectory.run`` (a `reference.RunInfo`: variant, engine, version,
       friction, profile, dt, the steps the samples span, record_every, wall time) over
       whatever the adapter returned.
    10. On failure `_start`, `Stepper.advance` or `Stepper.trajectory` raises (any
        `Exception`), or `trajectory` returns ``Trajectory.failed(spec.scenario,
        message, meta=meta)`` for a failure the stepper detects itself (e.g. a contact
        lost). An engine's own report that the simulation went
        unstable is such a failure, with the engine's words as the message, even where
        the engine recovers and steps on (MuJoCo counts its "Nan, Inf or huge value"
        warnings in ``MjData.warning`` and resets the state): the samples are then not
        the system's, and an ``ok`` trajectory must never carry them. The base turns an
        exception into a failed trajectory with ``"ExcType: message"``, and a non-finite
        x, v or friction into one with ``"non-finite state (diverged)"``, and advances a
        failed run no further; `simulate` and `Run.advance` never raise for what the
        engine does, only for bad arguments.
    11. Deterministic: the same spec and the same advances give the same arrays, bit for
        bit, in any order of runs and in a fresh process.
    12. No state left behind: a run builds its own model (world, client, space) and
        `Stepper.close` releases it (e.g. disconnects a physics client; the base calls
        it once, when the run ends or fails); nothing module-level or engine-global is
        changed, so runs (and runs in progress side by side) are independent.
    13. Units are SI throughout, the scenario's; any engine-internal scaling is undone
        before the arrays are returned.
    14. An engine module imports only `reference`, its engine and `engines.base` (besides
        numpy and the standard library), and its engine only inside the functions that
        need it (``import engines`` works with no engine installed).

    **Friction modes** (``spec.friction``; ``spec.mu_start`` is the coefficient a
    constant mode uses and the one a switch starts with):

    15. ``"kinetic"`` -- the engine's one coefficient is mu_k throughout (the paper's
        system with mu_s = mu_k); ``"static"`` -- mu_s throughout (mu_k = mu_s). The
        engine's friction as it is, no emulation.
    16. ``"switch"`` -- the paper's law emulated around an engine with one coefficient:
        mu_s while stuck, mu_k while sliding, a stick granted only where the force needed
        to hold it is within F_k (eq. 15), decided by a `PaperLawSwitch` made from the
        spec -- its `~PaperLawSwitch.coefficient` before each step from predicted
        ``need``/``hold`` forces, or its `~PaperLawSwitch.slips` and
        `~PaperLawSwitch.sticks` on what a step showed. No adapter writes the law itself.
        From relative rest the block starts stuck (mu_s). The adapter may record its
        switch counts in ``meta``.
    17. ``"native"`` -- the engine's own static/kinetic model, given mu_s and mu_k as they
        are; only where the engine has one (``native_static_kinetic``). `default_friction`
        is ``"native"`` where declared, else ``"switch"``, else the first mode.

    **Settings and profiles** (``spec.settings``; ``spec.profile`` only names them):

    18. ``settings_space`` -- a `~engines.settings.SettingsSpace` of every setting a user
        of the engine may change on this model (integrator, solver, tolerances,
        iterations, contact softness, how a state is read out): its type, range or
        choices, unit, meaning, and as its default what a new user gets (the engine's own
        default, read back from the engine in the adapter's tests where it can be). The
        model (bodies, joints, plate drive, spring) is the same at every point. The
        adapter builds its engine from ``spec.settings`` alone, never from
        ``spec.profile`` (a user's profile of the tuned values is the tuned run, bit for
        bit), and reports the values in force in ``meta["settings"]``.
    19. ``tuned_settings`` -- the ``"tuned"`` profile, as its changes to the defaults
        (``"default"`` is the defaults): the best settings found. Each change is
        justified in the adapter's source by a measurement (a comment or a settings
        constant saying what was tried and what it gave, e.g. "1.3e-3 against 2.4e-2
        x_s at dt = 1e-5"); a setting measured to make no difference stays at its
        default, and that is said too.

    **Optional hooks**:

    20. `max_dt` -- the coarsest step the engine accepts for a scenario; by default the
        natural period over `MIN_STEPS_PER_NATURAL_PERIOD`. Override it only with a
        measured reason; `run_spec` validates dt against it.
    21. The bare benchmark -- override `_bare_loop` to give `bare_steps_per_second` the
        same model, start and plate drive as `simulate`, stepped ``spec.steps`` times by the
        leanest loop a user of the engine would write: nothing recorded, no coefficient
        switched (a ``"switch"`` run is timed as the plain Python stepping loop it needs,
        where the constant modes may use a faster batch call). It is a context manager:
        it builds the model (not timed), yields a no-argument callable that runs the
        loop (timed), and releases the model on exit. `has_bare_benchmark` says whether
        an adapter has one.
    22. Batched runs -- override `_start_batch` (``specs, metas -> BatchStepper``) to
        step several runs together (`start_batch`; `batched` says whether an adapter
        can). The specs share everything but the scenario's plate amplitude and
        frequency and the initial state (`start_batch` checks it: one dt, mode, profile,
        settings and record_every, one block, spring, friction and load), so they share
        the engine's model. `BatchStepper.advance` steps every run on as rule 6 does one,
        and ``trajectory(k)`` is run k's as rule 7 says, with ``metas[k]`` (rule 9): each
        run's samples are those of its spec run alone (`start`), bit for bit, or within a
        tolerance the adapter's tests state and justify. `BatchRun` does each run's
        bookkeeping as `Run` does: a NaN fails that run only, an exception of the batch's
        build or stepping fails every run of it; a failed run may go on being stepped
        with the others (its samples are not read again).
    """

    name: ClassVar[str]
    package: ClassVar[str]
    distribution: ClassVar[str]
    capabilities: ClassVar[Capabilities]
    settings_space: ClassVar[SettingsSpace] = SettingsSpace()
    tuned_settings: ClassVar[Mapping[str, SettingValue]] = {}

    def profile_settings(self, profile: str) -> dict[str, SettingValue]:
        """The full settings point of a built-in profile: ``"default"``, the declared
        defaults; ``"tuned"``, those with `tuned_settings` in their place.

        Raises
        ------
        ValueError
            For a profile that is not one of `PROFILES`.
        """
        if profile not in PROFILES:
            raise ValueError(f"profile must be one of {list(PROFILES)}, got {profile!r}")
        changes = self.tuned_settings if profile == "tuned" else {}
        return self.settings_space.point(changes, owner=self.name)

    def available(self) -> bool:
        """True when the engine package is installed (it is not imported)."""
        return importlib.util.find_spec(self.package) is not None

    @property
    def version(self) -> str:
        """Installed version of the engine package, or ``"not installed"``."""
        return _installed_version(self.distribution)

    @property
    def default_friction(self) -> str:
        """The mode closest to the paper's law the adapter has: its own static/kinetic
        model (``"native"``), else the emulated ``"switch"``, else its first mode."""
        modes = self.capabilities.friction_modes
        return next((m for m in ("native", "switch") if m in modes), modes[0])

    def max_dt(self, scenario: Scenario) -> float:
        """The coarsest step [s] this engine accepts for ``scenario``.

        By default the natural period 2 pi / omega_n over `MIN_STEPS_PER_NATURAL_PERIOD`
        (20): a coarser step does not resolve the spring's oscillation.
        """
        return scenario.period_n / MIN_STEPS_PER_NATURAL_PERIOD

    def run_spec(
        self,
        scenario: Scenario,
        *,
        t_end: float | None,
        dt: float,
        x0: float | None = None,
        v0: float | None = None,
        friction: str | None = None,
        profile: str = "tuned",
        record_every: int = 1,
        settings: Mapping[str, Any] | None = None,
    ) -> RunSpec:
        """The validated arguments of one run: what `simulate` and `start` hand to `_start`.

        Parameters are those of `simulate`; ``friction=None`` is `default_friction`, x0,
        v0 left out are relative rest on the plate at t = 0, and ``t_end=None`` is a run
        without a horizon (`start`: ``spec.t_end`` is ``inf``). ``spec.settings`` is the
        built-in profile's point (`profile_settings`) or, where ``settings`` is given, the
        defaults with ``settings`` in their place.

        Raises
        ------
        ValueError
            For arguments out of range (named, with the expected and actual value): a
            scenario that is not a `Scenario`, t_end not a finite time > 0, dt outside
            (0, `max_dt`], a friction mode the engine does not have, an unknown profile
            (or, with ``settings``, a built-in profile's name or a name that is not a
            file-safe word: `check_profile_name`), a setting the engine does not declare
            or a value out of its range, record_every not an integer >= 1, a non-finite
            x0 or v0.
        """
        if friction is None:
            friction = self.default_friction
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        if t_end is None:
            t_end = math.inf
        else:
            _check_t_end(t_end)
        dt_max = self.max_dt(scenario)
        if not (np.isfinite(dt) and 0 < dt <= dt_max):
            raise ValueError(
                f"dt must be in (0, {dt_max:.3g}] s (natural period / "
                f"{MIN_STEPS_PER_NATURAL_PERIOD}), got {dt!r}"
            )
        if friction not in self.capabilities.friction_modes:
            raise ValueError(
                f"friction must be one of {list(self.capabilities.friction_modes)} for "
                f"{self.name}, got {friction!r}"
            )
        if settings is None:
            point = self.profile_settings(profile)
        else:
            check_profile_name(profile)
            point = self.settings_space.point(settings, owner=self.name)
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
        x, v = scenario.initial_state(x0, v0)
        return RunSpec(
            scenario, float(t_end), float(dt), x, v, friction, profile, record_every, point
        )

    def start(
        self,
        scenario: Scenario,
        *,
        dt: float,
        x0: float | None = None,
        v0: float | None = None,
        friction: str | None = None,
        profile: str = "tuned",
        record_every: int = 1,
        settings: Mapping[str, Any] | None = None,
    ) -> Run:
        """Start a resumable run of the engine on ``scenario`` at t = 0 with step ``dt``.

        The model is built and no step taken; `Run.advance` steps it on to a time, as
        often as wanted, each call continuing from the engine's own state where the last
        one stopped (a run advanced in chunks is the one-shot run, bit for bit: rule 6 of
        the contract). Close the run (or use it as a context manager) to release the
        engine.

        Parameters are those of `simulate`, without t_end.

        Raises
        ------
        ValueError
            For arguments out of range, as `run_spec`.

        Examples
        --------
        >>> from engines import get
        >>> s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
        >>> with get("pymunk").start(s, dt=2e-5) as run:
        ...     first = run.advance(0.1 * s.period_b)
        ...     whole = run.advance(0.2 * s.period_b)
        >>> bool(whole.t[len(first) - 1] == first.t[-1]), len(whole) > len(first)
        (True, True)
        """
        spec = self.run_spec(
            scenario,
            t_end=None,
            dt=dt,
            x0=x0,
            v0=v0,
            friction=friction,
            profile=profile,
            record_every=record_every,
            settings=settings,
        )
        return Run(self, spec)

    def simulate(
        self,
        scenario: Scenario,
        *,
        t_end: float,
        dt: float,
        x0: float | None = None,
        v0: float | None = None,
        friction: str | None = None,
        profile: str = "tuned",
        record_every: int = 1,
        settings: Mapping[str, Any] | None = None,
    ) -> Trajectory:
        """Run the engine on ``scenario`` from t = 0 to ``t_end`` with step ``dt``.

        The run of `start`, advanced once to ``t_end`` and closed.

        Parameters
        ----------
        scenario : Scenario
            The system.
        t_end, dt : float
            End time and step [s]; dt at most `max_dt` (by default 20 steps per natural
            period).
        x0, v0 : float, optional
            Initial block position and velocity; by default relative rest at x_b(0).
        friction : str, optional
            One of ``capabilities.friction_modes``; by default `default_friction`.
        profile : str
            ``"default"`` (the engine's defaults) or ``"tuned"`` (the best settings
            found); with ``settings``, the name of the caller's settings.
        record_every : int
            Keep every n-th step (>= 1).
        settings : mapping, optional
            A point of `settings_space`: the settings named here, the defaults for the
            rest (unknown names and out-of-range values are a `ValueError`).

        Returns
        -------
        Trajectory
            ``status == "failed"`` with a message when the engine diverged or crashed;
            ``run`` says what ran (variant, engine, version, mode, profile, dt, steps,
            wall time).

        Raises
        ------
        ValueError
            For arguments out of range, as `run_spec`.
        """
        spec = self.run_spec(
            scenario,
            t_end=t_end,
            dt=dt,
            x0=x0,
            v0=v0,
            friction=friction,
            profile=profile,
            record_every=record_every,
            settings=settings,
        )
        with Run(self, spec) as run:
            return run.advance(spec.t_end)

    @property
    def batched(self) -> bool:
        """True when the adapter steps several runs together (it provides `_start_batch`)."""
        return type(self)._start_batch is not Engine._start_batch

    def start_batch(
        self,
        states: Sequence[tuple[Scenario, float | None, float | None]],
        *,
        dt: float,
        friction: str | None = None,
        profile: str = "tuned",
        record_every: int = 1,
        settings: Mapping[str, Any] | None = None,
    ) -> BatchRun:
        """Start resumable runs of the engine, one per (scenario, x0, v0) of ``states``,
        stepped together (rule 22 of the contract): `BatchRun.advance` steps them all on
        to a time and returns each run's trajectory, the one `start` would give its run.

        The scenarios may differ only in the plate's amplitude and frequency; the other
        parameters are those of `start`, one for every run.

        Raises
        ------
        NotImplementedError
            When the adapter does not batch (`batched` is False).
        ValueError
            For arguments out of range, as `run_spec` (for each state), for no states, or
            for scenarios that differ in more than the plate's amplitude and frequency.
        """
        if not self.batched:
            raise NotImplementedError(f"{self.name} has no batched runs")
        if len(states) == 0:
            raise ValueError("states must hold at least one (scenario, x0, v0), got none")
        specs = [
            self.run_spec(
                scenario,
                t_end=None,
                dt=dt,
                x0=x0,
                v0=v0,
                friction=friction,
                profile=profile,
                record_every=record_every,
                settings=settings,
            )
            for scenario, x0, v0 in states
        ]
        first = specs[0].scenario
        for k, spec in enumerate(specs):
            s = spec.scenario
            if replace(s, amplitude=first.amplitude, omega_b=first.omega_b) != first:
                raise ValueError(
                    f"states[{k}] must differ from states[0] only in the plate's amplitude and "
                    f"frequency (one model for the batch), got {s} against {first}"
                )
        return BatchRun(self, specs)

    def _start_batch(
        self, specs: Sequence[RunSpec], metas: Sequence[dict[str, Any]]
    ) -> BatchStepper:
        """Build the model of the runs ``specs`` (checked by `start_batch`) and return their
        batch stepper, no step taken (rule 22); ``metas[k]`` is run k's ``meta``."""
        raise NotImplementedError(f"{self.name} has no batched runs")

    @property
    def has_bare_benchmark(self) -> bool:
        """True when the adapter can time its bare engine (it provides `_bare_loop`)."""
        return type(self)._bare_loop is not Engine._bare_loop

    def bare_steps_per_second(
        self,
        scenario: Scenario,
        *,
        t_end: float,
        dt: float,
        friction: str | None = None,
        profile: str = "tuned",
        settings: Mapping[str, Any] | None = None,
    ) -> float:
        """Steps per second of the bare engine on this adapter's model, for the benchmark.

        The run of `simulate` with the same arguments (from relative rest), but stepped by
        the adapter's `_bare_loop`: only the stepping loop is timed, not the model's build.

        Raises
        ------
        NotImplementedError
            When the adapter has no bare loop (`has_bare_benchmark` is False).
        ValueError
            For arguments out of range, as `run_spec`.
        """
        if not self.has_bare_benchmark:
            raise NotImplementedError(f"{self.name} has no bare benchmark")
        spec = self.run_spec(
            scenario, t_end=t_end, dt=dt, friction=friction, profile=profile, settings=settings
        )
        with self._bare_loop(spec) as loop:
            start = time.perf_counter()
            loop()
            elapsed = time.perf_counter() - start
        return spec.steps / elapsed

    def _bare_loop(self, spec: RunSpec) -> AbstractContextManager[Callable[[], None]]:
        """The bare stepping loop of `bare_steps_per_second` (rule 21 of the contract).

        A context manager: entering builds the model of ``spec`` and yields a callable
        that steps it ``spec.steps`` times; leaving releases the model.
        """
        raise NotImplementedError(f"{self.name} has no bare benchmark")

    @abstractmethod
    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        """Build the model at the run's start and return its stepper, no step taken
        (rules 5-17 of the contract)."""


class Stepper(ABC):
    """An adapter's engine in the middle of a run (rules 6-12 of the `Engine` contract):
    the model `Engine._start` built, stepped so far, and the samples it recorded."""

    @abstractmethod
    def advance(self, records: int) -> None:
        """Step on until ``records`` recorded intervals after the start are taken
        (more than so far), continuing from the engine's own state (rule 6)."""

    @abstractmethod
    def trajectory(self) -> Trajectory:
        """Every sample so far, t = 0 to the last, with ``meta`` (rule 7)."""

    def close(self) -> None:  # noqa: B027 -- optional: for a model held outside Python
        """Release the model (rule 12); by default there is nothing to release."""


class BatchStepper(ABC):
    """An adapter's engine stepping several runs together (rule 22 of the `Engine`
    contract): the model `Engine._start_batch` built, every run stepped so far, and the
    samples of each."""

    @abstractmethod
    def advance(self, records: int) -> None:
        """Step every run on until ``records`` recorded intervals after the start are
        taken (more than so far), as `Stepper.advance` does one."""

    @abstractmethod
    def trajectory(self, index: int) -> Trajectory:
        """Every sample so far of run ``index`` (its place in the batch), with its ``meta``."""

    def close(self) -> None:  # noqa: B027 -- optional: for a model held outside Python
        """Release the model (rule 12); by default there is nothing to release."""


class Run:
    """A resumable engine run: `Engine.start` makes it, `advance` steps it on.

    The bookkeeping of the contract for a run in chunks: the wall time (the model's
    build and every advance), the provenance, a crash or a NaN turned into a failed
    `Trajectory` (a failed run is advanced no further), the engine released by `close`
    (or on leaving a ``with`` block; also when the run fails).
    """

    def __init__(
        self,
        engine: Engine,
        spec: RunSpec,
        *,
        stepper: Callable[[dict[str, Any]], Stepper] | None = None,
    ) -> None:
        """``stepper`` makes the run's stepper from its ``meta`` (by default
        ``engine._start(spec, meta)``; a `BatchRun` gives each run its place in the batch)."""
        self.engine, self.spec = engine, spec
        self.info = RunInfo(
            variant=engine.name,
            engine=engine.package,
            version=engine.version,
            friction=spec.friction,
            profile=spec.profile,
            dt=spec.dt,
            steps=0,
            record_every=spec.record_every,
        )
        self.meta: dict[str, Any] = {}
        #: Recorded intervals taken so far.
        self.records = 0
        self._failed: Trajectory | None = None
        self._wall = 0.0
        self._stepper: Stepper | None = None
        make = stepper if stepper is not None else functools.partial(engine._start, spec)
        start = time.perf_counter()
        try:
            self._stepper = make(self.meta)
        except Exception as exc:  # an engine crash is a finding, not a suite killer
            planned = spec.steps if math.isfinite(spec.t_end) else 0
            self._fail(f"{type(exc).__name__}: {exc}", planned)
        self._wall += time.perf_counter() - start

    def advance(self, t_end: float) -> Trajectory:
        """Step on to ``t_end`` [s] (no step where the run is there already) and return
        the whole run so far, t = 0 to its last sample (within ``record_every`` steps of
        ``t_end``, either side), as `Engine.simulate` would return it for ``t_end``.

        A failed run returns its failed trajectory, whatever ``t_end``.

        Raises
        ------
        ValueError
            For a t_end that is not a finite time > 0.
        RuntimeError
            When the run was closed before it failed.
        """
        _check_t_end(t_end)
        if self._failed is not None:
            return self._failed
        if self._stepper is None:
            raise RuntimeError(f"the {self.engine.name} run is closed: start another")
        records = self.spec.records_to(t_end)
        start = time.perf_counter()
        try:
            if records > self.records:
                self._stepper.advance(records)
                self.records = records
            traj = self._stepper.trajectory()
        except Exception as exc:  # an engine crash is a finding, not a suite killer
            self._wall += time.perf_counter() - start
            return self._fail(f"{type(exc).__name__}: {exc}", records * self.spec.record_every)
        self._wall += time.perf_counter() - start
        planned = records * self.spec.record_every
        info = replace(
            self.info, wall_time=self._wall, steps=_steps_taken(traj, self.spec.dt, planned)
        )
        if traj.ok and not all(np.all(np.isfinite(a)) for a in (traj.x, traj.v, traj.friction)):
            return self._fail("non-finite state (diverged)", info.steps, traj.meta)
        if not traj.ok:
            return self._fail(traj.message, info.steps, traj.meta)
        return replace(traj, run=info)

    def close(self) -> None:
        """Release the engine (once; a closed run is not advanced again)."""
        stepper, self._stepper = self._stepper, None
        if stepper is not None:
            stepper.close()

    def __enter__(self) -> Run:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _fail(self, message: str, steps: int, meta: dict[str, Any] | None = None) -> Trajectory:
        info = replace(self.info, wall_time=self._wall, steps=steps)
        meta = self.meta if meta is None else meta
        self._failed = Trajectory.failed(self.spec.scenario, message, run=info, meta=meta)
        self.close()
        return self._failed


class BatchRun:
    """Resumable engine runs stepped together: `Engine.start_batch` makes it, `advance`
    steps them all on (rule 22 of the `Engine` contract).

    Each run is a `Run` whose stepping is the batch's: its bookkeeping is `Run`'s (the
    provenance, a NaN turned into a failed `Trajectory` of that run alone), its wall time
    its own samples' reading and an equal share of the batch's build and steps. An
    exception of the batch's build or stepping fails every run. Close the batch (or use it
    as a context manager) to release the engine.
    """

    def __init__(self, engine: Engine, specs: Sequence[RunSpec]) -> None:
        self.engine, self.specs = engine, tuple(specs)
        #: Recorded intervals the batch has taken.
        self.records = 0
        self._metas: list[dict[str, Any]] = []
        self._error: Exception | None = None  # the exception of the batch's stepping
        self._stepper: BatchStepper | None = None

        def member(meta: dict[str, Any]) -> Stepper:
            self._metas.append(meta)
            return _BatchMember(self, len(self._metas) - 1)

        self._runs = [Run(engine, spec, stepper=member) for spec in self.specs]
        start = time.perf_counter()
        try:
            self._stepper = engine._start_batch(self.specs, self._metas)
        except Exception as exc:  # an engine crash is a finding, not a suite killer
            for run in self._runs:
                run._fail(f"{type(exc).__name__}: {exc}", 0)
        self._share(time.perf_counter() - start)

    def advance(self, t_end: float, *, read: Sequence[int] | None = None) -> list[Trajectory]:
        """Step every run on to ``t_end`` [s] and return the trajectory so far of each run
        of ``read`` (their places in the batch; default every run, in the order of the
        specs), as `Run.advance` returns one (a failed run's is its failed trajectory).
        A run not read is stepped all the same; reading it later gives its whole run.

        Raises
        ------
        ValueError
            For a t_end that is not a finite time > 0.
        RuntimeError
            When the batch was closed before its runs failed.
        """
        _check_t_end(t_end)
        records = self.specs[0].records_to(t_end)
        running, stepper = any(run._failed is None for run in self._runs), self._stepper
        if running and stepper is None:
            raise RuntimeError(f"the {self.engine.name} batch is closed: start another")
        if stepper is not None and running and self._error is None and records > self.records:
            start = time.perf_counter()
            try:
                stepper.advance(records)
                self.records = records
            except Exception as exc:  # every run fails with it (`_BatchMember.advance`)
                self._error = exc
            self._share(time.perf_counter() - start)
        chosen = range(len(self._runs)) if read is None else read
        return [self._runs[k].advance(t_end) for k in chosen]

    def close(self) -> None:
        """Release the engine (once; a closed batch is not advanced again)."""
        for run in self._runs:
            run.close()
        stepper, self._stepper = self._stepper, None
        if stepper is not None:
            stepper.close()

    def __enter__(self) -> BatchRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _share(self, seconds: float) -> None:
        """Count ``seconds`` of the batch's work to its runs, in equal shares."""
        for run in self._runs:
            run._wall += seconds / len(self._runs)


class _BatchMember(Stepper):
    """One run of a `BatchRun`, as its `Run` sees it: the batch has stepped it already
    (`BatchRun.advance`), or failed to; its samples are its own."""

    def __init__(self, batch: BatchRun, index: int) -> None:
        self.batch, self.index = batch, index

    def advance(self, records: int) -> None:
        if self.batch._error is not None:
            raise self.batch._error

    def trajectory(self) -> Trajectory:
        stepper = self.batch._stepper
        if stepper is None:
            raise RuntimeError("the batch is closed")
        return stepper.trajectory(self.index)


@functools.cache
def _installed_version(distribution: str) -> str:
    """The installed version of ``distribution`` (read once: reading the package metadata
    costs ~10 ms, more than a short engine run), or ``"not installed"``."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def check_profile_name(name: str) -> None:
    """Check the name of a caller's settings profile: a file-safe word (letters, digits,
    ``-`` and ``.``, at most `PROFILE_NAME_MAX` characters) that is not a built-in
    profile's (``"default"``, ``"tuned"``: those are the engine's own points).

    Raises
    ------
    ValueError
        Naming the profile, what it must be and the name.
    """
    if name in PROFILES:
        raise ValueError(
            f"profile must not be a built-in profile's name {list(PROFILES)} when settings "
            f"are given (they would be taken for the engine's own), got {name!r}"
        )
    if not (
        isinstance(name, str)
        and 0 < len(name) <= PROFILE_NAME_MAX
        and set(name) <= PROFILE_NAME_CHARS
    ):
        raise ValueError(
            f"profile must be 1 to {PROFILE_NAME_MAX} letters, digits, '-' or '.', got {name!r}"
        )


def _check_t_end(t_end: float) -> None:
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a finite time > 0 s, got {t_end!r}")


def _steps_taken(traj: Trajectory, dt: float, planned: int) -> int:
    """Engine steps a run took: its last sample's time over dt (an adapter may stop at a
    whole number of recorded samples), or the ``planned`` steps when it kept none."""
    if len(traj) == 0:
        return planned
    return round(float(traj.t[-1]) / dt)
