"""An engine's own sliding orbits, found by shooting on its Poincare map.

The engine's map P advances a section -- its dimensionless (x / x_s, x' / (x_s omega)) at
t = k T_b, where the plate is at the phase it has at t = 0 -- by one surface period: a
fresh run of the engine from that state at t = 0 (`engine_map`). An orbit of q periods is
a fixed point of P^q, found as the reference finds its own (`reference.orbits`): by
Newton's method from a section of the motion. An engine's map has no derivative, and
differences would cost two more runs a step, so the Jacobian is the secant one of the
motion's own sections (`secant_jacobian`): near a sliding orbit s* they approach it
linearly, s_(k+q) - s* = J (s_k - s*), and J is fitted to their successive differences;
its eigenvalues are the orbit's Floquet multipliers as the motion measures them. The
orbit is then found by chord steps s <- s - (J - I)^-1 (P^q(s) - s) (`shoot_slide`).

Only slides are shot. A slide's map is smooth, and slides are what an engine approaches
slowly (multipliers 0.7-0.99 on the 24 x 24 atlas at eta 0.85, spiralling): a stick forgets
the velocity, so a motion that sticks repeats within a few periods and settles by repeat.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from reference import STICK, Scenario, Trajectory
from reference.orbits import Orbit

from ..engine_runs import EngineRun
from ..events import segment

__all__ = [
    "CHORD_GAIN",
    "FIT_PAIRS",
    "FIT_RESIDUAL",
    "NEWTON_STEPS",
    "ORBIT_RESIDUAL",
    "ORBIT_STEP",
    "PeriodEvents",
    "engine_map",
    "engine_sections",
    "map_jacobian",
    "period_events",
    "secant_jacobian",
    "shoot_slide",
]

#: The difference step of `map_jacobian`, in units of (1 + alpha): an engine's map does
#: not move for perturbations too small to shift a time-stepped reversal by a step (its
#: multipliers measured at modulus 1.000 below ~1e-4 (1 + alpha), at dt = 1e-5 s and
#: 1e-6 s alike). At this step they were those of the exact orbits to two digits on 9
#: slides of the 24 x 24 atlas at eta 0.85 (0.64-0.98, pymunk and mujoco-joint), but not
#: everywhere: at Omega 2.5, alpha 15 they read 0.970 at period 100 of a run from rest and
#: 0.99999 at period 250, the exact orbit's 0.982. Differences are the shot's fallback, and
#: their multipliers no evidence of stability.
ORBIT_STEP = 1e-2
#: Pairs of successive differences the secant Jacobian is fitted to (least squares; two
#: determine it, the third checks it): sections n, n - q, ..., n - (FIT_PAIRS + 1) q.
FIT_PAIRS = 3
#: The secant fit's largest miss, as a share of the differences it fits (sum of |.|):
#: a transient closing in on a slide is linear to ~0.2 % (pymunk and mujoco-joint from
#: rest at Omega 2.5, alpha 15, eta 0.85), the roughness of an engine's sections on
#: their orbit fits to 18-56 %.
FIT_RESIDUAL = 0.1
#: An orbit is found when P^q repeats its section to this share of the section
#: tolerance -- the classifier's own test of a repeat, and no tighter: an engine's map is
#: rough at that scale (a time-stepped reversal moves by whole steps; a fresh run from a
#: section lands ~1 tolerance from where the run it was taken from went on), and its long
#: runs wander about the orbit found by ~0.3-2 tolerances after 400 periods (16 slides of
#: the 24 x 24 atlas at eta 0.85, pymunk and mujoco-joint).
ORBIT_RESIDUAL = 1.0
#: A chord step must shrink the residual by this factor, or the shot gives up: from a
#: section where the motion is still far from linear, steps that do not converge cost
#: as much as running on (226 of 933 shots from well-fitted sections found no orbit,
#: on the 24 x 24 atlas's Omega columns 7, 15 and 20 at eta 0.85).
CHORD_GAIN = 0.5
#: Maps of q periods before giving up (1.7-1.9 needed on average for 120 slides of the
#: 24 x 24 atlas at eta 0.85 that ran its whole horizon without early stop or settled
#: after 15 periods).
NEWTON_STEPS = 4


def engine_sections(traj: Trajectory) -> NDArray[np.float64]:
    """The Poincare sections of an engine run: its dimensionless (x / x_s, x' / (x_s
    omega)) at t = k T_b for every whole surface period k = 0..n it spans, interpolated
    linearly between samples (O(dt^2) for x).

    Raises
    ------
    ValueError
        When the run spans less than one surface period.
    """
    s = traj.scenario
    period = s.period_b
    n = int(np.floor(traj.t[-1] / period + 1e-9))
    if n < 1:
        raise ValueError(f"traj must span at least one surface period, got {traj.t[-1]:.3g} s")
    times = period * np.arange(n + 1)
    return np.column_stack(
        [np.interp(times, traj.t, traj.x) / s.x_s,
         np.interp(times, traj.t, traj.v) / (s.x_s * s.omega_n)]
    )  # fmt: skip


class PeriodEvents(NamedTuple):
    """What an engine run did in each of its first n whole surface periods, as the
    reference's Poincare classifier counts it (`reference.longterm.classify_sections`)."""

    #: Time spent sticking [tau units, omega t], shape (n,): the share of the period's
    #: samples the segmentation (`compare.events.segment`) calls sticking, so a period
    #: stuck throughout counts exactly one period.
    stick_time: NDArray[np.float64]
    #: Sticks begun, shape (n,).
    stick_starts: NDArray[np.int64]
    #: Reversals (a slide sample followed by one of the opposite direction), shape (n,).
    reversals: NDArray[np.int64]


def period_events(traj: Trajectory, n: int) -> PeriodEvents:
    """The `PeriodEvents` of the first ``n`` whole surface periods of ``traj``."""
    s = traj.scenario
    period = s.period_b
    codes = segment(traj).codes.astype(np.int64)
    stuck = codes == STICK
    which = np.minimum((traj.t / period + 1e-9).astype(np.int64), n)  # period of each sample

    def per_period(at: NDArray[np.intp]) -> NDArray[np.int64]:
        return np.bincount(which[at], minlength=n + 1)[:n]

    samples = np.bincount(which, minlength=n + 1)[:n]
    stick_samples = np.bincount(which, weights=stuck, minlength=n + 1)[:n]
    return PeriodEvents(
        stick_time=stick_samples / np.maximum(samples, 1) * (2.0 * np.pi / s.Omega),
        stick_starts=per_period(np.flatnonzero(stuck[1:] & ~stuck[:-1]) + 1),
        reversals=per_period(np.flatnonzero(codes[1:] * codes[:-1] == -1) + 1),
    )


def engine_map(
    run: EngineRun, scenario: Scenario, section: NDArray[np.float64], q: int
) -> tuple[NDArray[np.float64], Trajectory] | None:
    """P^1 .. P^q of ``section``: the sections (shape (q + 1, 2), the first ``section``
    itself) of a fresh run of the engine for ``q`` surface periods from that state at
    t = 0, and the run; None where the run fails."""
    x0 = float(section[0]) * scenario.x_s
    v0 = float(section[1]) * scenario.x_s * scenario.omega_n
    with run.start(scenario, x0=x0, v0=v0) as started:
        traj = started.advance(q * scenario.period_b)
    if not traj.ok:
        return None
    sections = engine_sections(traj)
    if len(sections) != q + 1 or not np.all(np.isfinite(sections)):
        return None
    return sections, traj


def secant_jacobian(
    sections: NDArray[np.float64], n: int, q: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The secant Jacobian J of P^q fitted to the sections n, n - q, ..., n - (`FIT_PAIRS`
    + 1) q, and the fixed point the fit extrapolates to, s* = (I - J)^-1 (s_n - J s_(n-q));
    None where there are too few sections, the fit is degenerate, or the sections do not
    approach linearly (the fit misses their differences by more than `FIT_RESIDUAL`).

    Successive differences D_j = s_(n-jq) - s_(n-(j+1)q) of a linear approach satisfy
    D_j = J D_(j+1); J is their least-squares solution.
    """
    if n < (FIT_PAIRS + 1) * q:
        return None
    picked = sections[n - q * np.arange(FIT_PAIRS + 2)]
    diffs = picked[:-1] - picked[1:]
    later, earlier = diffs[:-1].T, diffs[1:].T
    if np.linalg.matrix_rank(earlier) < 2:
        return None
    jac = later @ np.linalg.pinv(earlier)
    if np.abs(later - jac @ earlier).sum() > FIT_RESIDUAL * np.abs(later).sum():
        return None
    try:
        fixed = np.linalg.solve(np.eye(2) - jac, picked[0] - jac @ picked[1])
    except np.linalg.LinAlgError:
        return None
    return jac, fixed


def map_jacobian(
    run: EngineRun,
    scenario: Scenario,
    section: NDArray[np.float64],
    image: NDArray[np.float64],
    q: int,
) -> NDArray[np.float64] | None:
    """The Jacobian of P^q at ``section`` (whose image is ``image``) by forward differences
    of `ORBIT_STEP` (1 + alpha); None where a run fails."""
    h = ORBIT_STEP * (1.0 + scenario.alpha)
    jac = np.empty((2, 2))
    for j in range(2):
        nudged = engine_map(run, scenario, section + h * np.eye(2)[j], q)
        if nudged is None:
            return None
        jac[:, j] = (nudged[0][-1] - image) / h
    return jac


def shoot_slide(
    run: EngineRun,
    scenario: Scenario,
    sections: NDArray[np.float64],
    n: int,
    q: int,
    tol: float,
) -> Orbit | None:
    """The engine's orbit of ``q`` surface periods that the sections 0..n close in on, by
    chord steps s <- s - (J - I)^-1 (P^q(s) - s); None where `NEWTON_STEPS` maps do not
    repeat a section to `ORBIT_RESIDUAL` ``tol`` (an absolute section distance, |dxi| +
    |dxi'|), a step fails to shrink the residual by `CHORD_GAIN`, or a run fails.

    J and the first s are the `secant_jacobian` of the sections and its fixed point where
    there is one and it contracts (every eigenvalue inside the unit circle); elsewhere --
    the sections are too close to their orbit for the fit to see past the engine's
    roughness -- the `map_jacobian` at the last section, and that section. The orbit's
    multipliers are J's eigenvalues, its period the smallest divisor p of ``q`` at which
    its run already repeats (to ``tol``: a spiral seen at a stride q > 1 may close on an
    orbit of fewer periods; then the multipliers are those of the `map_jacobian` of P^p
    at it), its events and stick fraction those of its run's first p periods (on a
    periodic orbit every stick begun ends in a slip); ``margin`` is NaN: an engine has no
    friction bound to compare with (eq. 15).
    """
    fit = secant_jacobian(sections, n, q)
    start_mapped = None  # the map of the first s, where the differences already ran it
    if fit is not None and np.abs(np.linalg.eigvals(fit[0])).max() < 1.0:
        jac, s = fit
    else:
        s = sections[n]
        start_mapped = engine_map(run, scenario, s, q)
        if start_mapped is None:
            return None
        found = map_jacobian(run, scenario, s, start_mapped[0][-1], q)
        if found is None:
            return None
        jac = found
    try:
        chord = np.linalg.inv(jac - np.eye(2))
    except np.linalg.LinAlgError:
        return None
    previous = math.inf
    for _ in range(NEWTON_STEPS):
        mapped = start_mapped if start_mapped is not None else engine_map(run, scenario, s, q)
        start_mapped = None
        if mapped is None:
            return None
        images, traj = mapped
        residual = float(np.abs(images[-1] - s).sum())
        if residual <= ORBIT_RESIDUAL * tol:
            p = min(k for k in range(1, q + 1) if q % k == 0 and np.abs(images[k] - s).sum() <= tol)
            if p < q:
                at = map_jacobian(run, scenario, s, images[p], p)
                if at is None:
                    return None
                jac = at
            return _orbit(scenario, s, p, period_events(traj, q), jac, residual)
        if residual > CHORD_GAIN * previous:
            return None
        previous = residual
        s = s - chord @ (images[-1] - s)
    return None


def _orbit(
    scenario: Scenario,
    section: NDArray[np.float64],
    p: int,
    events: PeriodEvents,
    jac: NDArray[np.float64],
    residual: float,
) -> Orbit:
    """The `Orbit` of p periods through ``section`` at t = 0, with the events of its run's
    first p periods and the multipliers of ``jac``."""
    mu = np.linalg.eigvals(jac).astype(np.complex128)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    sticks = int(events.stick_starts[:p].sum())
    counts = {"slip": sticks, "stick": sticks, "reversal": int(events.reversals[:p].sum())}
    frac = float(events.stick_time[:p].sum() / (p * 2.0 * math.pi / scenario.Omega))
    stable = bool(np.abs(mu).max() < 1.0)
    return Orbit(scenario, 0.0, False, float(section[0]), float(section[1]), p, counts, mu,
                 stable, residual, frac, math.nan)  # fmt: skip
