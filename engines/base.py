"""The one interface every engine adapter implements.

The base class does the bookkeeping once (argument checks, the initial state, timing,
turning a crash or a NaN into a failed `Trajectory`); an adapter only builds its model and
steps it in `_run`.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from reference import RunInfo, Scenario, Trajectory

__all__ = [
    "FRICTION_MODES",
    "PROFILES",
    "Capabilities",
    "Engine",
    "PaperLawSwitch",
    "RunSpec",
]

#: Friction modes: one coefficient (kinetic or static), the emulated switch of the paper's
#: law (eq. 1, 15), or the engine's own static/kinetic model.
FRICTION_MODES = ("kinetic", "static", "switch", "native")
#: Settings profiles: what a new user gets, and the best settings found.
PROFILES = ("default", "tuned")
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
    """Validated arguments of one `Engine.simulate` call, handed to `Engine._run`."""

    scenario: Scenario
    t_end: float
    dt: float
    x0: float
    v0: float
    friction: str
    profile: str
    record_every: int

    @property
    def steps(self) -> int:
        """Number of steps of size dt to reach t_end (the last one may end past it)."""
        return int(np.ceil(self.t_end / self.dt - 1e-9))

    @property
    def mu_start(self) -> float:
        """The single coefficient a constant-friction mode uses (or the switch starts with)."""
        s = self.scenario
        return s.mu_k if self.friction == "kinetic" else s.mu_s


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


class Engine(ABC):
    """Base class of the engine adapters.

    Subclasses set `name`, `package` (import name of the engine), `distribution` (its
    PyPI name, for the version) and `capabilities`, and implement `_run`.
    """

    name: ClassVar[str]
    package: ClassVar[str]
    distribution: ClassVar[str]
    capabilities: ClassVar[Capabilities]

    def available(self) -> bool:
        """True when the engine package is installed (it is not imported)."""
        return importlib.util.find_spec(self.package) is not None

    @property
    def version(self) -> str:
        """Installed version of the engine package, or ``"not installed"``."""
        try:
            return importlib.metadata.version(self.distribution)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    @property
    def default_friction(self) -> str:
        """The mode closest to the paper's law the adapter has: its own static/kinetic
        model (``"native"``), else the emulated ``"switch"``, else its first mode."""
        modes = self.capabilities.friction_modes
        return next((m for m in ("native", "switch") if m in modes), modes[0])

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
    ) -> Trajectory:
        """Run the engine on ``scenario`` from t = 0 to ``t_end`` with step ``dt``.

        Parameters
        ----------
        scenario : Scenario
            The system.
        t_end, dt : float
            End time and step [s]; dt must resolve the natural period (at least
            20 steps per period).
        x0, v0 : float, optional
            Initial block position and velocity; by default relative rest at x_b(0).
        friction : str, optional
            One of ``capabilities.friction_modes``; by default `default_friction`.
        profile : {"default", "tuned"}
            The engine's defaults, or the best settings found.
        record_every : int
            Keep every n-th step (>= 1).

        Returns
        -------
        Trajectory
            ``status == "failed"`` with a message when the engine diverged or crashed.

        Raises
        ------
        ValueError
            For arguments out of range (named, with the expected and actual value).
        """
        if friction is None:
            friction = self.default_friction
        spec = self._validate(scenario, t_end, dt, x0, v0, friction, profile, record_every)
        info = RunInfo(
            variant=self.name,
            engine=self.package,
            version=self.version,
            friction=friction,
            profile=profile,
            dt=spec.dt,
            steps=spec.steps,
            record_every=record_every,
        )
        meta: dict[str, Any] = {}
        start = time.perf_counter()
        try:
            traj = self._run(spec, meta)
        except Exception as exc:  # an engine crash is a finding, not a suite killer
            info = replace(info, wall_time=time.perf_counter() - start)
            return Trajectory.failed(scenario, f"{type(exc).__name__}: {exc}", run=info, meta=meta)
        info = replace(info, wall_time=time.perf_counter() - start, steps=_steps_taken(traj, spec))
        if traj.ok and not all(np.all(np.isfinite(a)) for a in (traj.x, traj.v, traj.friction)):
            return Trajectory.failed(
                scenario, "non-finite state (diverged)", run=info, meta=traj.meta
            )
        return replace(traj, run=info)

    def _validate(
        self,
        scenario: Scenario,
        t_end: float,
        dt: float,
        x0: float | None,
        v0: float | None,
        friction: str,
        profile: str,
        record_every: int,
    ) -> RunSpec:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        if not (np.isfinite(t_end) and t_end > 0):
            raise ValueError(f"t_end must be a finite time > 0 s, got {t_end!r}")
        dt_max = scenario.period_n / MIN_STEPS_PER_NATURAL_PERIOD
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
        if profile not in PROFILES:
            raise ValueError(f"profile must be one of {list(PROFILES)}, got {profile!r}")
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
        x, v = scenario.initial_state(x0, v0)
        return RunSpec(scenario, float(t_end), float(dt), x, v, friction, profile, record_every)

    @abstractmethod
    def _run(self, spec: RunSpec, meta: dict[str, Any]) -> Trajectory:
        """Build the model, step it, and return the recorded trajectory with ``meta``."""


def _steps_taken(traj: Trajectory, spec: RunSpec) -> int:
    """Engine steps a run took: its last sample's time over dt (an adapter may stop at a
    whole number of recorded samples), or the planned steps when it kept none."""
    if len(traj) == 0:
        return spec.steps
    return round(float(traj.t[-1]) / spec.dt)
