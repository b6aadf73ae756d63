"""The cases and measures every engine adapter's accuracy tests share.

Scenarios carry the wiper's block, spring, mu_s and load (section 5 of the paper).
"""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from compare.events import extract_events
from engines import Engine
from reference import Scenario, Solution, Trajectory, solve

#: The issue's stick-slip case.
STICK_SLIP = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
#: Continuous sticking: alpha (1 - Omega^2) = 0.43 < eta, inside eq. (8)'s region.
CONTINUOUS_STICK = Scenario.from_dimensionless(alpha=1.2, Omega=0.8, eta=2 / 3)
#: Two reversals where the force needed to stick is 0.74 and 0.70 F_s, between eta = 0.5
#: and 1: the paper's law slides on (eq. 15); "mu_s at every stop" would stick there.
#: `test_engine_registry.test_reversal_case_tells_the_laws_apart` checks that it does.
REVERSAL = Scenario.from_dimensionless(alpha=2.0, Omega=0.5, eta=0.5)


@functools.lru_cache(maxsize=64)
def solution(scenario: Scenario, t_end: float) -> Solution:
    """The exact solution of ``scenario`` from relative rest to ``t_end``, solved once per
    test session (several tests compare runs of the same case)."""
    return solve(scenario, t_end)


def reference_at(scenario: Scenario, traj: Trajectory) -> Trajectory:
    """The exact solution of ``scenario`` sampled at the run's times."""
    return solution(scenario, float(traj.t[-1])).sample(traj.t)


def max_error_xs(scenario: Scenario, traj: Trajectory) -> float:
    """max |x - x_ref| against ``scenario``'s exact solution at the run's samples, in x_s
    of the run's own scenario (the problem's length scale, also where ``scenario`` is the
    one-coefficient system a friction mode simulates)."""
    ref = reference_at(scenario, traj)
    return float(np.max(np.abs(traj.x - ref.x)) / traj.scenario.x_s)


def event_kinds(traj: Trajectory) -> list[str]:
    """Event kinds of a run, from the harness's own event extraction."""
    return [e.kind for e in extract_events(traj)]


def reference_kinds(scenario: Scenario, traj: Trajectory) -> list[str]:
    """Event kinds of ``scenario``'s exact solution over the run's span."""
    return [e.kind for e in solution(scenario, float(traj.t[-1])).events]


def creep_xs(traj: Trajectory, *, prescribed: bool = False) -> float:
    """How far a held block drifts: max |x - x_plate| / x_s over the run, against the
    engine's own plate, or (``prescribed``) against x_b(t), which adds the plate's
    tracking error."""
    s = traj.scenario
    plate = s.plate_position(traj.t) if prescribed else traj.x_b
    return float(np.max(np.abs(traj.x - plate)) / s.x_s)


def reversal_needs(scenario: Scenario) -> NDArray[np.float64]:
    """|f| / F_s at the reversals of ``scenario``'s first surface period: the friction a
    stick would need where the relative velocity vanishes (m x_b'' + k x)."""
    s = scenario
    reversals = [e for e in solution(s, s.period_b).events if e.kind == "reversal"]
    t, x = np.array([e.t for e in reversals]), np.array([e.x for e in reversals])
    a_b = -s.amplitude * s.omega_b**2 * np.sin(s.omega_b * t)
    return np.asarray(np.abs(s.stiffness * x + s.mass * a_b) / s.F_s)


def sliding_samples(traj: Trajectory, rest_fraction: float) -> NDArray[np.bool_]:
    """The samples where the block slides: |v_rel| above ``rest_fraction`` of the speed
    scale max(A omega_b, x_s omega_n). The first sample counts as not sliding (it repeats
    the first step's forces)."""
    s = traj.scenario
    scale = max(s.amplitude * s.omega_b, s.x_s * s.omega_n)
    sliding = np.abs(traj.v_rel) > rest_fraction * scale
    sliding[0] = False
    return sliding


def assert_coulomb_forces(
    traj: Trajectory, *, rtol: float, rest_fraction: float
) -> NDArray[np.bool_]:
    """The engine's contact forces obey Coulomb's law with one coefficient per phase:
    N = m g + P throughout, |f| within F_s, and F_k against the relative velocity in every
    sliding sample (see `sliding_samples`), all to ``rtol`` relative. Returns the sliding
    mask for further checks."""
    s = traj.scenario
    assert traj.normal is not None
    np.testing.assert_allclose(traj.normal, s.normal_force, rtol=rtol)
    assert np.all(np.abs(traj.friction) <= s.F_s * (1 + rtol))
    sliding = sliding_samples(traj, rest_fraction)
    np.testing.assert_allclose(
        traj.friction[sliding], -np.sign(traj.v_rel[sliding]) * s.F_k, rtol=rtol
    )
    return sliding


def first_breakaway(traj: Trajectory, rest_fraction: float) -> tuple[float, float]:
    """Where a run started at relative rest first slips: the time of its first sliding
    sample (see `sliding_samples`) and the largest |friction| / F_s of the samples held
    before it -- the static friction the engine gave before it let go (1 for an exact
    Coulomb stick, to within one step's growth of the force needed)."""
    sliding = sliding_samples(traj, rest_fraction)
    first = int(np.argmax(sliding))
    assert sliding[first], "the block never slips"
    held = np.max(np.abs(traj.friction[1:first])) if first > 1 else 0.0
    return float(traj.t[first]), float(held / traj.scenario.F_s)


def run_in_fresh_process(variant: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Both profiles of ``variant`` on a short stick-slip run in a new Python process
    started in ``cwd``, with every warning shown (``-W default``): what the process printed
    (an engine's import banner or warnings would land in a CLI's output) and, in ``cwd``,
    whatever it wrote there."""
    code = (
        "from engines import REGISTRY; from reference import Scenario\n"
        "s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)\n"
        "for profile in ('default', 'tuned'):\n"
        f"    assert REGISTRY[{variant!r}].simulate(s, t_end=1e-4, dt=1e-5, profile=profile).ok\n"
    )
    return subprocess.run(
        [sys.executable, "-W", "default", "-c", code],
        capture_output=True,
        text=True,
        cwd=cwd,
        check=False,
    )


def assert_float32_settings_reach(
    engine: Engine, changed: dict[str, float | int], *, steps: int, dt: float
) -> None:
    """Changed settings of a float32 port of MuJoCo (MJX, MuJoCo Warp) are what its model
    holds -- read back into ``meta["settings"]``, each float in float32 -- and change the
    run (``steps`` steps of `STICK_SLIP` at ``dt``, kinetic); a friction time constant of
    3 steps is 3 dt."""

    def run(profile: str, settings: dict[str, float | int] | None = None) -> Trajectory:
        return engine.simulate(STICK_SLIP, t_end=steps * dt, dt=dt, friction="kinetic",
                               profile=profile, settings=settings)  # fmt: skip

    default, changed_run = run("default"), run("changed", changed)
    scaled = run("scaled", {"solreffriction_timeconst_steps": 3.0})
    point = engine.settings_space.point(changed)
    assert changed_run.ok and changed_run.meta["settings"] == {
        k: float(np.float32(v)) if isinstance(v, float) and k in changed else v
        for k, v in point.items()
    }
    assert scaled.meta["settings"]["solreffriction_timeconst"] == float(np.float32(3.0 * dt))
    assert not np.array_equal(changed_run.x, default.x)
    assert not np.array_equal(scaled.x, default.x)


def batch_states(
    cells: list[tuple[float, float, tuple[float, float] | None]], eta: float
) -> list[tuple[Scenario, float | None, float | None]]:
    """The (scenario, x0, v0) of each (Omega, alpha, start) of ``cells`` at ``eta``: start
    (x0 / x_s, v0 / (x_s omega_n)), or None for relative rest -- a batch test's states."""
    states: list[tuple[Scenario, float | None, float | None]] = []
    for omega, alpha, start in cells:
        s = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=eta)
        if start is None:
            states.append((s, None, None))
        else:
            states.append((s, start[0] * s.x_s, start[1] * s.x_s * s.omega_n))
    return states


def assert_same_samples(batched: Trajectory, alone: Trajectory) -> None:
    """A batched run's samples are its run alone's, bit for bit."""
    for name in ("t", "x", "v", "x_b", "v_b", "friction"):
        np.testing.assert_array_equal(getattr(batched, name), getattr(alone, name), err_msg=name)
