"""Stick/slide segmentation of a sampled `Trajectory`, its events, and event matching.

A sampled run is cut into runs of samples that stick or slide, by the best rule its data
allow, in this order:

1. ``phase``: the exact phase codes (the reference has them);
2. ``stuck``: the engine's own stick flag, trusted as it is (a sliding sample takes the
   sign of its relative velocity);
3. ``velocity``: the relative velocity, smoothed and thresholded with hysteresis.

The velocity rule is the only one with free parameters; each is a module constant:

- The relative velocity is the centred difference of x - x_b over ``2 * SMOOTH_HALF_WIDTH``
  samples. A Coulomb law stepped with a step too coarse to stop the block flips the
  relative velocity's sign every step (chatter); its position barely moves, so the
  smoothed velocity reads it as rest, not as a reversal per step.
- Velocity scale V = max(A omega_b, x_s omega): the plate's peak speed, or the speed of a
  free oscillation of amplitude x_s (the relative speeds of a slide are of that size).
- Noise scale a dt with a = F_s / m = x_s omega^2, the largest friction acceleration: the
  velocity a stepping engine can be off by after one step of size dt.
- A stick begins where |v| < v_enter = max(ENTER_FRACTION V, a dt) and ends where
  |v| > v_leave = HYSTERESIS v_enter. The band between keeps a creeping or jittering
  engine in one stick instead of a slip and a stick per sample.
- A stick shorter than MIN_RUN_SAMPLES samples is a grazing pass through rest (or a
  reversal, if the direction changed), and a slide that short between two sticks is a
  spike: neither can be resolved from samples.
- A slow reversal spends many samples in the band. A candidate stick between slides of
  opposite directions is a reversal when its velocity follows the chord across it
  (within CHORD_FRACTION of the velocity change): a stick rests near zero instead.

Event times are refined inside the transition from the same velocity the segmentation
used: a slip or a stick at the zero of the straight line through the two sliding
samples next to it (exact for a velocity linear in time, so O(dt^2) for the reference),
a reversal at the interpolated zero crossing. Event kinds are the solver's: ``"slip"``
(stick -> slide), ``"stick"`` (slide -> stick), ``"reversal"`` (slide -> slide the other
way).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from reference import SLIDE_NEG, SLIDE_POS, STICK, Scenario, Trajectory

__all__ = [
    "EVENT_KINDS",
    "MATCH_WINDOW_PERIODS",
    "EventLike",
    "EventMatch",
    "Segmentation",
    "TimedEvent",
    "default_match_window",
    "extract_events",
    "match_events",
    "segment",
    "velocity_thresholds",
]

EVENT_KINDS = ("slip", "stick", "reversal")
#: Half-width (samples) of the centred difference that smooths the relative velocity.
SMOOTH_HALF_WIDTH = 2
#: v_enter as a fraction of the velocity scale V (when the step's noise is smaller).
ENTER_FRACTION = 2e-3
#: v_leave / v_enter.
HYSTERESIS = 3.0
#: Shortest stick (and shortest slide between two sticks) that counts, in samples.
MIN_RUN_SAMPLES = 3
#: A candidate stick between slides of opposite directions whose velocity stays within
#: this fraction of its change from the chord across it is a reversal, not a stick.
CHORD_FRACTION = 0.4
#: Default matching window, in natural periods: a stick-slip cycle lasts about one.
MATCH_WINDOW_PERIODS = 0.25


class EventLike(Protocol):
    """Anything with an event time ``t`` [s] and a ``kind`` (the solver's ``Event`` too)."""

    @property
    def t(self) -> float: ...

    @property
    def kind(self) -> str: ...


class TimedEvent(NamedTuple):
    """An event found in samples: time [s] and kind ("slip", "stick" or "reversal")."""

    t: float
    kind: str


@dataclass(frozen=True)
class Segmentation:
    """A trajectory cut into runs of sticking or sliding samples.

    Attributes
    ----------
    codes : ndarray of int8
        Per-sample phase code (``STICK``, ``SLIDE_POS``, ``SLIDE_NEG``).
    starts, ends : ndarray of int
        Start (inclusive) and end (exclusive) sample index of each run.
    run_codes : ndarray of int8
        Phase code of each run; consecutive runs differ.
    velocity : ndarray
        The relative velocity [m/s] the segmentation used (smoothed for ``"velocity"``).
    rule : {"phase", "stuck", "velocity", "empty"}
        Which rule made it (module docstring).
    v_enter, v_leave : float
        Thresholds [m/s] of the velocity rule; NaN for the other rules.
    """

    codes: NDArray[np.int8]
    starts: NDArray[np.intp]
    ends: NDArray[np.intp]
    run_codes: NDArray[np.int8]
    velocity: NDArray[np.float64]
    rule: str
    v_enter: float = float("nan")
    v_leave: float = float("nan")

    def runs(self, code: int) -> list[tuple[int, int]]:
        """(start, end) sample ranges of the runs with phase ``code``."""
        mask = self.run_codes == code
        return list(zip(self.starts[mask].tolist(), self.ends[mask].tolist(), strict=True))

    def slide_runs(self) -> list[tuple[int, int]]:
        """(start, end) sample ranges of every sliding run, either direction."""
        mask = self.run_codes != STICK
        return list(zip(self.starts[mask].tolist(), self.ends[mask].tolist(), strict=True))


def velocity_thresholds(scenario: Scenario, dt: float) -> tuple[float, float]:
    """The stick-entry and stick-exit relative speeds (v_enter, v_leave) [m/s].

    v_enter = max(ENTER_FRACTION * max(A omega_b, x_s omega), x_s omega^2 dt) and
    v_leave = HYSTERESIS * v_enter (module docstring).

    Parameters
    ----------
    scenario : Scenario
    dt : float
        The engine's step [s] (> 0): its velocity noise scales with it.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite step > 0 s, got {dt!r}")
    s = scenario
    scale = max(s.amplitude * s.omega_b, s.x_s * s.omega_n)
    v_enter = max(ENTER_FRACTION * scale, s.x_s * s.omega_n**2 * dt)
    return v_enter, HYSTERESIS * v_enter


def sample_step(traj: Trajectory) -> float:
    """The engine step ``run.dt`` [s] where recorded, else the median sample spacing."""
    dt = traj.run.dt
    if dt > 0:  # False for NaN (the reference, or a trajectory of unknown origin)
        return float(dt)
    if len(traj) < 2:
        raise ValueError(f"trajectory must have >= 2 samples to infer dt, got {len(traj)}")
    return float(np.median(np.diff(traj.t)))


def segment(traj: Trajectory) -> Segmentation:
    """Cut ``traj`` into stick and slide runs (module docstring for the rules)."""
    n = len(traj)
    if not traj.ok or n == 0:
        empty = np.empty(0, dtype=np.intp)
        return Segmentation(
            np.empty(0, np.int8), empty, empty, np.empty(0, np.int8), np.empty(0), "empty"
        )
    if traj.phase is not None:
        return _from_codes(np.asarray(traj.phase, dtype=np.int8), traj.v_rel, "phase")
    if traj.stuck is not None:
        vel = traj.v_rel
        return _from_codes(_slide_codes(np.asarray(traj.stuck, bool), vel), vel, "stuck")
    vel = _smoothed_velocity(traj.t, traj.x_rel)
    v_enter, v_leave = velocity_thresholds(traj.scenario, sample_step(traj))
    stuck = _hysteresis(np.abs(vel), v_enter, v_leave)
    stuck = _drop_short_runs(stuck, True)
    stuck = _drop_short_runs(stuck, False)
    stuck = _drop_crossings(traj.t, vel, stuck)
    seg = _from_codes(_slide_codes(stuck, vel), traj.v_rel, "velocity")
    return Segmentation(
        seg.codes, seg.starts, seg.ends, seg.run_codes, traj.v_rel, "velocity", v_enter, v_leave
    )


def extract_events(traj: Trajectory, segmentation: Segmentation | None = None) -> list[TimedEvent]:
    """The events of ``traj`` in time order, with refined times (module docstring).

    Parameters
    ----------
    traj : Trajectory
    segmentation : Segmentation, optional
        ``segment(traj)``, when the caller already has it.
    """
    seg = segment(traj) if segmentation is None else segmentation
    t, vel = traj.t, seg.velocity
    events = []
    for j in range(1, len(seg.starts)):
        before, after = int(seg.run_codes[j - 1]), int(seg.run_codes[j])
        s0, i, e1 = int(seg.starts[j - 1]), int(seg.starts[j]), int(seg.ends[j])
        if before == STICK:
            te = _line_zero(t, vel, i, min(i + 1, e1 - 1), lo=t[s0], hi=t[i])
            events.append(TimedEvent(te, "slip"))
        elif after == STICK:
            te = _line_zero(t, vel, i - 1, max(i - 2, s0), lo=t[i - 1], hi=t[e1 - 1])
            events.append(TimedEvent(te, "stick"))
        else:
            events.append(TimedEvent(_crossing(t, vel, s0, i, before), "reversal"))
    return events


@dataclass(frozen=True)
class EventMatch:
    """A one-to-one matching of run events to reference events.

    Attributes
    ----------
    pairs : tuple of (reference event, run event)
        Matched pairs, in reference time order.
    missed : tuple
        Reference events with no run event of their kind within the window.
    spurious : tuple
        Run events matched to no reference event.
    max_distance : float
        The window used [s].
    """

    pairs: tuple[tuple[EventLike, EventLike], ...]
    missed: tuple[EventLike, ...]
    spurious: tuple[EventLike, ...]
    max_distance: float

    @property
    def errors(self) -> NDArray[np.float64]:
        """Signed time errors t_run - t_ref [s] of the pairs (positive: the run is late)."""
        return np.array([run.t - ref.t for ref, run in self.pairs], dtype=float)


def default_match_window(scenario: Scenario) -> float:
    """MATCH_WINDOW_PERIODS natural periods [s]: farther apart, two events are not one."""
    return MATCH_WINDOW_PERIODS * scenario.period_n


def match_events(
    reference_events: Sequence[EventLike],
    run_events: Sequence[EventLike],
    *,
    max_distance: float,
) -> EventMatch:
    """Match run events to reference events: same kind, nearest in time, one to one.

    Every (reference, run) pair of one kind with |t_run - t_ref| <= ``max_distance`` is a
    candidate; candidates are accepted greedily, closest first, each event used once. For
    events on a line this is the matching that a human would draw; it is optimal whenever
    the window is shorter than half the spacing of same-kind events.

    Parameters
    ----------
    reference_events, run_events : sequence of EventLike
        Objects with ``t`` [s] and ``kind`` (one of EVENT_KINDS).
    max_distance : float
        Largest time error of a match [s], >= 0; `default_match_window` gives the usual one.

    Examples
    --------
    >>> ref = [TimedEvent(1.0, "slip"), TimedEvent(2.0, "stick")]
    >>> m = match_events(ref, [TimedEvent(1.1, "slip"), TimedEvent(5.0, "stick")],
    ...                  max_distance=0.5)
    >>> len(m.pairs), len(m.missed), len(m.spurious)
    (1, 1, 1)
    """
    if not (max_distance >= 0):
        raise ValueError(f"max_distance must be >= 0 s, got {max_distance!r}")
    for name, events in (("reference_events", reference_events), ("run_events", run_events)):
        for e in events:
            if e.kind not in EVENT_KINDS:
                raise ValueError(f"{name} kinds must be one of {EVENT_KINDS}, got {e.kind!r}")
    pairs: list[tuple[EventLike, EventLike]] = []
    used_ref: set[int] = set()
    used_run: set[int] = set()
    for kind in EVENT_KINDS:
        ref_idx = [i for i, e in enumerate(reference_events) if e.kind == kind]
        run_idx = [i for i, e in enumerate(run_events) if e.kind == kind]
        if not ref_idx or not run_idx:
            continue
        rt = np.array([reference_events[i].t for i in ref_idx])
        order = np.argsort(np.array([run_events[i].t for i in run_idx]), kind="stable")
        run_idx = [run_idx[k] for k in order]
        qt = np.array([run_events[i].t for i in run_idx])
        lo = np.searchsorted(qt, rt - max_distance, side="left")
        hi = np.searchsorted(qt, rt + max_distance, side="right")
        cand = [(abs(qt[k] - rt[a]), a, k) for a in range(len(rt)) for k in range(lo[a], hi[a])]
        cand.sort()
        for _, a, k in cand:
            ia, ik = ref_idx[a], run_idx[k]
            if ia not in used_ref and ik not in used_run:
                used_ref.add(ia)
                used_run.add(ik)
                pairs.append((reference_events[ia], run_events[ik]))
    pairs.sort(key=lambda p: p[0].t)
    missed = tuple(e for i, e in enumerate(reference_events) if i not in used_ref)
    spurious = tuple(e for i, e in enumerate(run_events) if i not in used_run)
    return EventMatch(tuple(pairs), missed, spurious, float(max_distance))


# --- helpers ------------------------------------------------------------------------------


def _smoothed_velocity(t: NDArray[np.float64], x_rel: NDArray[np.float64]) -> NDArray[np.float64]:
    """Centred difference of x_rel over +-SMOOTH_HALF_WIDTH samples (one-sided at the ends)."""
    n = len(t)
    if n < 2:
        return np.zeros(n)
    w = min(SMOOTH_HALF_WIDTH, (n - 1) // 2) or 1
    idx = np.arange(n)
    a = np.clip(idx - w, 0, n - 1)
    b = np.clip(idx + w, 0, n - 1)
    return (x_rel[b] - x_rel[a]) / (t[b] - t[a])


def _hysteresis(speed: NDArray[np.float64], v_enter: float, v_leave: float) -> NDArray[np.bool_]:
    """Stuck below v_enter, sliding above v_leave, unchanged in between (stuck at start)."""
    state = np.full(len(speed), -1, dtype=np.int8)
    state[speed < v_enter] = 1
    state[speed > v_leave] = 0
    if state[0] < 0:
        state[0] = 1
    last = np.maximum.accumulate(np.where(state >= 0, np.arange(len(state)), 0))
    return state[last] == 1


def _run_bounds(values: NDArray[np.generic]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    starts = np.concatenate(([0], change)).astype(np.intp)
    ends = np.concatenate((change, [len(values)])).astype(np.intp)
    return starts, ends


def _drop_short_runs(stuck: NDArray[np.bool_], value: bool) -> NDArray[np.bool_]:
    """Flip interior runs of ``value`` shorter than MIN_RUN_SAMPLES to the other state."""
    out = stuck.copy()
    starts, ends = _run_bounds(stuck)
    for a, b in zip(starts[1:-1], ends[1:-1], strict=True):
        if stuck[a] == value and b - a < MIN_RUN_SAMPLES:
            out[a:b] = not value
    return out


def _drop_crossings(
    t: NDArray[np.float64], vel: NDArray[np.float64], stuck: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Un-stick interior sticks that are a reversal's pass through the band.

    Between slides of opposite directions, a reversal's velocity runs straight (or with a
    kink where the friction flips) from one to the other, while a stick rests near zero.
    A candidate whose velocity stays within CHORD_FRACTION of its change from the chord
    between the neighbouring samples is a reversal.
    """
    out = stuck.copy()
    starts, ends = _run_bounds(stuck)
    for a, b in zip(starts[1:-1], ends[1:-1], strict=True):
        ua, ub = vel[a - 1], vel[b]
        if not stuck[a] or np.sign(ua) == np.sign(ub):
            continue
        chord = ua + (ub - ua) * (t[a:b] - t[a - 1]) / (t[b] - t[a - 1])
        if np.max(np.abs(vel[a:b] - chord)) < CHORD_FRACTION * abs(ub - ua):
            out[a:b] = False
    return out


def _slide_codes(stuck: NDArray[np.bool_], vel: NDArray[np.float64]) -> NDArray[np.int8]:
    """STICK where stuck; elsewhere the sign of vel, carried over samples where it is 0.

    A sliding sample at exact rest (the first of a slide) or a dropped grazing stick
    takes the direction of the slide's previous sample, or of its first moving sample at
    its start, so one slide has one direction change at most per sign change of vel.
    """
    n = len(stuck)
    idx = np.arange(n)
    sign = np.sign(vel).astype(np.int8)
    sign[stuck] = 0
    has = sign != 0
    run_start = np.maximum.accumulate(np.where(np.r_[True, stuck[1:] != stuck[:-1]], idx, 0))
    prev = np.maximum.accumulate(np.where(has, idx, -1))
    nxt = np.minimum.accumulate(np.where(has, idx, n)[::-1])[::-1]
    use_prev = prev >= run_start
    src = np.where(use_prev, prev, nxt)
    filled = np.where(src < n, sign[np.clip(src, 0, n - 1)], SLIDE_POS).astype(np.int8)
    return np.where(stuck, np.int8(STICK), filled).astype(np.int8)


def _from_codes(codes: NDArray[np.int8], vel: NDArray[np.float64], rule: str) -> Segmentation:
    if not np.isin(codes, (STICK, SLIDE_POS, SLIDE_NEG)).all():
        raise ValueError(f"phase codes must be in {{-1, 0, 1}}, got {np.unique(codes)!r}")
    starts, ends = _run_bounds(codes)
    return Segmentation(codes, starts, ends, codes[starts], vel, rule)


def _line_zero(
    t: NDArray[np.float64], vel: NDArray[np.float64], i: int, j: int, *, lo: float, hi: float
) -> float:
    """Zero of the line through samples i and j of vel, clipped to [lo, hi]."""
    if i == j or vel[i] == vel[j]:
        guess = float(t[i])
    else:
        guess = float(t[i] - vel[i] * (t[j] - t[i]) / (vel[j] - vel[i]))
    return float(min(max(guess, lo), hi))


def _crossing(
    t: NDArray[np.float64], vel: NDArray[np.float64], s0: int, i: int, before: int
) -> float:
    """Zero crossing of vel where the slide of sign ``before`` (run s0..i) ends.

    The friction flips at a reversal, so the relative velocity has a kink there: its zero
    is extrapolated from the two last samples of the old slide (smooth up to the kink),
    clipped to the interval between the last sample of that sign and the next one.
    """
    k = i - 1
    while k > s0 and np.sign(vel[k]) != before:
        k -= 1
    if np.sign(vel[k]) != before:
        return float(t[i])
    return _line_zero(t, vel, k, max(k - 1, s0), lo=t[k], hi=t[k + 1])
