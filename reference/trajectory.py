"""The sampled trajectory: what the exact solution and every engine adapter return.

One type for both sides makes every comparison symmetric: metrics never ask where a
trajectory came from, only what it holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario

__all__ = ["PHASE_NAMES", "SLIDE_NEG", "SLIDE_POS", "STICK", "RunInfo", "Trajectory"]

#: Phase codes. A slide is named by the sign of the relative velocity x' - x_b'.
STICK = 0
SLIDE_POS = 1
SLIDE_NEG = -1
PHASE_NAMES = {STICK: "stick", SLIDE_POS: "slide+", SLIDE_NEG: "slide-"}

FloatArray = NDArray[np.float64]
#: The `RunInfo.variant` of the exact solution.
REFERENCE = "reference"


@dataclass(frozen=True)
class RunInfo:
    """Where a trajectory came from: the provenance every consumer may rely on.

    Attributes
    ----------
    variant : str
        ``"reference"`` for the exact solution, else the engine variant (its registry name).
    engine : str
        The engine package (``"reference"`` for the exact solution).
    version : str
        The engine's version (``"exact"`` for the reference).
    friction : str
        The friction mode the run used (``"exact"`` for the reference: the paper's law).
    profile : str
        The settings profile (``"exact"`` for the reference).
    dt : float
        The engine step [s]; NaN for the reference.
    steps : int
        Engine steps taken (phases, for the reference).
    record_every : int
        One sample kept every this many steps.
    wall_time : float
        Compute time of the run [s].
    """

    variant: str = ""
    engine: str = ""
    version: str = ""
    friction: str = ""
    profile: str = ""
    dt: float = math.nan
    steps: int = 0
    record_every: int = 1
    wall_time: float = math.nan

    @property
    def is_reference(self) -> bool:
        """True for the exact solution."""
        return self.variant == REFERENCE


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of one run of the system, in SI units.

    Attributes
    ----------
    scenario : Scenario
        The system that was simulated.
    t, x, v : ndarray
        Sample times [s], block position [m] and velocity [m/s].
    x_b, v_b : ndarray
        Plate position and velocity [m, m/s] at the same times.
    friction : ndarray
        Friction force on the block [N] as the source reports it (exact for the
        reference; the engine's own constraint or contact force for an engine).
    phase : ndarray of int8 or None
        Phase code per sample (``STICK``, ``SLIDE_POS``, ``SLIDE_NEG``) where the source
        knows it exactly (the reference), else None.
    normal : ndarray or None
        Normal force [N] where the source has one (contact models).
    stuck : ndarray of bool or None
        The engine's own stick flag, where it exposes one.
    run : RunInfo
        Provenance: variant, engine, version, friction mode, profile, dt, steps, wall time.
    meta : dict
        Anything else the source measured (e.g. plate tracking error, settings used);
        free-form, for people and adapter tests, never relied on by the comparison.
    status : {"ok", "failed"}
        ``"failed"`` for a run that diverged or crashed; its arrays may be empty or
        truncated and ``message`` says why.
    message : str
        Human-readable reason for a failure (empty when ``status == "ok"``).
    """

    scenario: Scenario
    t: FloatArray
    x: FloatArray
    v: FloatArray
    x_b: FloatArray
    v_b: FloatArray
    friction: FloatArray
    phase: NDArray[np.int8] | None = None
    normal: FloatArray | None = None
    stuck: NDArray[np.bool_] | None = None
    run: RunInfo = field(default_factory=RunInfo)
    meta: dict[str, Any] = field(default_factory=dict)
    status: str = "ok"
    message: str = ""

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("x", "v", "x_b", "v_b", "friction", "phase", "normal", "stuck"):
            arr = getattr(self, name)
            if arr is not None and len(arr) != n:
                raise ValueError(
                    f"Trajectory.{name} must have len(t) = {n} samples, got {len(arr)}"
                )
        if self.status not in ("ok", "failed"):
            raise ValueError(f"Trajectory.status must be 'ok' or 'failed', got {self.status!r}")

    @classmethod
    def failed(
        cls,
        scenario: Scenario,
        message: str,
        *,
        run: RunInfo | None = None,
        meta: dict[str, Any] | None = None,
    ) -> Trajectory:
        """An empty trajectory that records why a run produced nothing usable."""
        empty = np.empty(0)
        return cls(
            scenario,
            empty,
            empty,
            empty,
            empty,
            empty,
            empty,
            run=RunInfo() if run is None else run,
            meta={} if meta is None else meta,
            status="failed",
            message=message,
        )

    @property
    def ok(self) -> bool:
        """True when the run completed."""
        return self.status == "ok"

    def __len__(self) -> int:
        return len(self.t)

    @property
    def x_rel(self) -> FloatArray:
        """Block position relative to the plate, x - x_b [m]."""
        return self.x - self.x_b

    @property
    def v_rel(self) -> FloatArray:
        """Relative velocity x' - x_b' [m/s]."""
        return self.v - self.v_b
