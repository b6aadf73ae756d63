"""Event extraction, matching and metrics on trajectories with known answers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from compare.events import (
    TimedEvent,
    default_match_window,
    extract_events,
    match_events,
    segment,
    velocity_thresholds,
)
from compare.metrics import (
    SUMMARY_KEYS,
    amplitude_metrics,
    classify_sampled_regime,
    dominant_peaks,
    friction_metrics,
    spectrum,
    summarize,
)
from reference import SLIDE_NEG, SLIDE_POS, STICK, RunInfo, Scenario, Trajectory, solve

SCENARIO = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
TN = SCENARIO.period_n
#: 2000 samples per natural period: fine enough that a slide (~T_n / 2) has ~1000.
DT = TN / 2000
#: A synthetic slide's peak relative speed: that of a free oscillation of amplitude x_s/2.
V_SLIDE = 0.5 * SCENARIO.x_s * SCENARIO.omega_n

#: stick, slide, stick, slide the other way, ..., durations in natural periods.
PATTERN = [("stick", 0.4), ("slide+", 0.5), ("stick", 0.6), ("slide-", 0.4),
           ("slide+", 0.5), ("stick", 0.7), ("slide-", 0.5), ("stick", 0.5)]  # fmt: skip


def synthetic(
    pattern: list[tuple[str, float]],
    *,
    t_shift: float = 0.0,
    creep: float = 0.0,
    chatter: float = 0.0,
    with_phase: bool = True,
) -> tuple[Trajectory, list[TimedEvent]]:
    """A stick-slip-like run with exactly known events.

    In a stick the block rests on the plate (x - x_b constant, plus a drift of ``creep``
    x_s over each stick, plus an alternating per-sample relative velocity of ``chatter``
    [m/s]); a slide's relative velocity is a half sine of peak V_SLIDE, signed by its
    direction, so it starts and ends at rest with a nonzero slope. Friction: the force
    needed to stick ramps from 0 to F_s over a stick; -F_k sign(v_rel) in a slide. The
    pattern starts at ``t_shift`` (< T_n / 2) [s]; before and after it the block sticks.
    """
    s = SCENARIO
    t = np.arange(0.0, sum(d for _, d in pattern) * TN + 0.5 * TN, DT)
    v_rel = np.zeros_like(t)
    friction = np.zeros_like(t)
    phase = np.full(len(t), STICK, dtype=np.int8)
    events: list[TimedEvent] = []
    start, previous = t_shift, "stick"
    for kind, periods in pattern:
        dur = periods * TN
        inside = (t >= start) & (t < start + dur)
        u = (t[inside] - start) / dur
        if kind == "stick":
            v_rel[inside] = creep * s.x_s / dur
            friction[inside] = s.F_s * u
        else:
            sign = 1 if kind == "slide+" else -1
            v_rel[inside] = sign * V_SLIDE * np.sin(np.pi * u)
            friction[inside] = -sign * s.F_k
            phase[inside] = SLIDE_POS if sign > 0 else SLIDE_NEG
        if kind != previous:
            name = "slip" if previous == "stick" else "stick" if kind == "stick" else "reversal"
            events.append(TimedEvent(start, name))
        start, previous = start + dur, kind
    if previous != "stick":
        events.append(TimedEvent(start, "stick"))
    x_rel = np.concatenate(([0.0], np.cumsum((v_rel[1:] + v_rel[:-1]) / 2 * DT)))
    stuck = phase == STICK
    x_rel = x_rel + np.where(stuck, chatter * DT / 2 * (-1.0) ** np.arange(len(t)), 0.0)
    v_rel = v_rel + np.where(stuck, chatter * (-1.0) ** np.arange(len(t)), 0.0)
    x_b, v_b = s.plate_position(t), s.plate_velocity(t)
    traj = Trajectory(s, t, x_b + x_rel, v_b + v_rel, x_b, v_b, friction,
                      phase=phase if with_phase else None, run=RunInfo(dt=DT))  # fmt: skip
    return traj, events


def _num(out: dict[str, float | int | str], key: str) -> float:
    value = out[key]
    assert isinstance(value, int | float), (key, value)
    return float(value)


def _kinds(events: list[TimedEvent]) -> list[str]:
    return [e.kind for e in events]


# --- events -------------------------------------------------------------------------------


@pytest.mark.parametrize("with_phase", [True, False], ids=["phase-codes", "velocity-rule"])
def test_events_found_where_they_are(with_phase: bool) -> None:
    traj, truth = synthetic(PATTERN, with_phase=with_phase)
    found = extract_events(traj)
    assert _kinds(found) == _kinds(truth)
    err = np.abs([f.t - e.t for f, e in zip(found, truth, strict=True)])
    # From phase codes the times are extrapolated from two sliding samples: exact for a
    # linear velocity, so the half sine's curvature leaves O(dt^2 / T_n) ~ 1e-3 dt. The
    # velocity rule segments on a smoothed velocity but refines the same way.
    assert err.max() < (1e-2 if with_phase else 0.1) * DT


def test_engine_stuck_flag_is_used_as_given() -> None:
    traj, truth = synthetic(PATTERN)
    flagged = replace(traj, phase=None, stuck=np.asarray(traj.phase == STICK))
    assert segment(flagged).rule == "stuck"
    assert _kinds(extract_events(flagged)) == _kinds(truth)


def test_chattering_stick_is_not_read_as_slips() -> None:
    # A relative velocity flipping sign every step, at twice the noise scale a*dt (a
    # Coulomb law stepped with a too coarse step), on top of a run without phase codes.
    v_enter, _ = velocity_thresholds(SCENARIO, DT)
    traj, truth = synthetic(PATTERN, chatter=2 * v_enter, with_phase=False)
    assert _kinds(extract_events(traj)) == _kinds(truth)


def test_noisy_velocity_near_rest_gives_no_spurious_events() -> None:
    traj, truth = synthetic(PATTERN, with_phase=False)
    rng = np.random.default_rng(0)
    _, v_leave = velocity_thresholds(SCENARIO, DT)
    # Random jitter of the position up to v_leave * dt per sample: a noisy engine whose
    # every step could read as a slip against a plain threshold.
    x = traj.x + rng.uniform(-1, 1, len(traj)) * v_leave * DT
    noisy = Trajectory(SCENARIO, traj.t, x, traj.v, traj.x_b, traj.v_b, traj.friction,
                       run=traj.run)  # fmt: skip
    m = match_events(truth, extract_events(noisy), max_distance=default_match_window(SCENARIO))
    assert (len(m.missed), len(m.spurious)) == (0, 0)


def test_match_events_one_to_one_nearest_same_kind() -> None:
    ref = [TimedEvent(1.0, "slip"), TimedEvent(2.0, "stick"), TimedEvent(3.0, "slip")]
    run = [TimedEvent(1.2, "slip"), TimedEvent(1.05, "slip"), TimedEvent(2.1, "reversal"),
           TimedEvent(3.4, "slip")]  # fmt: skip
    m = match_events(ref, run, max_distance=0.3)
    assert [(a.t, b.t) for a, b in m.pairs] == [(1.0, 1.05)]
    assert [e.t for e in m.missed] == [2.0, 3.0]
    assert sorted(e.t for e in m.spurious) == [1.2, 2.1, 3.4]
    np.testing.assert_allclose(m.errors, [0.05])


def test_match_events_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="max_distance"):
        match_events([], [], max_distance=-1.0)
    with pytest.raises(ValueError, match="kinds"):
        match_events([TimedEvent(0.0, "jump")], [], max_distance=1.0)


# --- metrics ------------------------------------------------------------------------------


def test_shifted_events_give_their_shift() -> None:
    ref, truth = synthetic(PATTERN, t_shift=0.0)
    shift = 37.3 * DT
    run, _ = synthetic(PATTERN, t_shift=shift)
    out = summarize(run, ref, truth)
    assert (out["matched_events"], out["missed_events"], out["spurious_events"]) == (7, 0, 0)
    # The synthetic events are exact and extraction is good to ~1e-3 dt (above).
    assert out["timing_err_median_dt"] == pytest.approx(37.3, abs=0.01)
    assert out["timing_bias_periods"] == pytest.approx(shift / TN, abs=0.01 * DT / TN)
    assert out["timing_err_max_periods"] == pytest.approx(shift / TN, abs=0.01 * DT / TN)


def test_missing_events_are_counted() -> None:
    _, truth = synthetic(PATTERN)
    merged = list(PATTERN)
    merged[1:3] = [("slide+", 1.1)]  # slides on where the reference slid, stuck 0.6 T_n
    run, _ = synthetic(merged, with_phase=False)
    m = match_events(truth, extract_events(run), max_distance=default_match_window(SCENARIO))
    # Reference: slip .4, stick .9, slip 1.5, reversal 1.9, stick 2.4, slip 3.1, stick 3.6
    # (T_n). The run loses the stick at .9 and the slip at 1.5, and reverses at 1.5 instead.
    assert [(e.kind, round(e.t / TN, 6)) for e in m.missed] == [("stick", 0.9), ("slip", 1.5)]
    assert [(e.kind, round(e.t / TN, 3)) for e in m.spurious] == [("reversal", 1.5)]
    assert len(m.pairs) == 5


def test_scaled_amplitude() -> None:
    ref, _ = synthetic(PATTERN)
    eps = 0.05
    run = Trajectory(SCENARIO, ref.t, (1 + eps) * ref.x, (1 + eps) * ref.v, ref.x_b, ref.v_b,
                     ref.friction)  # fmt: skip
    out = amplitude_metrics(run, ref)
    x_s = SCENARIO.x_s
    # Exact identities of a scaled signal, up to float rounding.
    assert out["max_abs_err_xs"] == pytest.approx(eps * np.max(np.abs(ref.x)) / x_s, rel=1e-12)
    assert out["rms_err_xs"] == pytest.approx(eps * np.sqrt(np.mean(ref.x**2)) / x_s, rel=1e-12)
    assert out["peak_amp_err_max_xs"] == pytest.approx(eps * np.ptp(ref.x) / 2 / x_s, rel=1e-9)
    assert out["fundamental_amp_ratio"] == pytest.approx(1 + eps, rel=1e-12)
    assert out["fundamental_lag_rad"] == pytest.approx(0.0, abs=1e-12)


def test_phase_lag_of_the_fundamental() -> None:
    s = SCENARIO
    t = np.linspace(0.0, 3 * s.period_b, 3001)
    lag = 0.3

    def traj(phi: float) -> Trajectory:
        x = s.x_s * np.sin(s.omega_b * t - phi)
        return Trajectory(s, t, x, x, x, x, x)

    # Trapezoid rule over whole periods of a sinusoid: exact to rounding.
    assert amplitude_metrics(traj(lag), traj(0.0))["fundamental_lag_rad"] == pytest.approx(lag)


def test_injected_creep_is_measured() -> None:
    drift = 1e-3  # x_s per stick: well below the velocity thresholds, so still a stick
    run, _ = synthetic(PATTERN, creep=drift, with_phase=False)
    out = friction_metrics(run)
    # Each stick drifts linearly by `drift`. 4 samples at each end are left out (3, and 1
    # for the stick band at this dt) of the shortest stick, 0.4 T_n = 800 samples: -1%;
    # slide samples left in the stick's ends add up to ~v_enter dt ~ 1e-5 x_s: +1%.
    assert out["creep_max_xs"] == pytest.approx(drift, rel=8 / 800)
    exact, _ = synthetic(PATTERN)
    assert _num(friction_metrics(exact), "creep_max_xs") < 1e-12  # constant x - x_b in a stick


def test_breakaway_and_sliding_friction() -> None:
    run, _ = synthetic(PATTERN)
    out = friction_metrics(run)
    # The synthetic stick force ramps to F_s in ~1000 samples: one sample short of F_s.
    assert out["breakaway_over_Fs"] == pytest.approx(1.0, abs=2e-3)
    assert out["sliding_over_Fk"] == out["sliding_over_Fk_p05"] == out["sliding_over_Fk_p95"]
    assert out["sliding_over_Fk"] == pytest.approx(1.0, rel=1e-12)


def test_spectrum_peaks_on_bins() -> None:
    s = SCENARIO
    n = 4096
    t = np.arange(n, dtype=float) * (8 * TN / n)
    f1, f2 = 3 / (8 * TN), 40 / (8 * TN)  # exactly on bins 3 and 40
    x = 2 * s.x_s * np.sin(2 * np.pi * f1 * t) + 0.5 * s.x_s * np.sin(2 * np.pi * f2 * t)
    freq, amp = spectrum(Trajectory(s, t, x, x, x, x, x))
    peaks = dominant_peaks(freq, amp, 2)
    assert [p[0] for p in peaks] == pytest.approx([f1, f2], rel=1e-12)  # bins k / (n dt)
    # The symmetric Hann window is one sample off periodic, which leaks O(1/n) of a tone
    # off its bin: amplitudes good to a few 1e-4 at n = 4096.
    assert [p[1] / s.x_s for p in peaks] == pytest.approx([2.0, 0.5], rel=1e-3)


def test_sampled_regime() -> None:
    stick, _ = synthetic([("stick", 3.0)])
    assert classify_sampled_regime(stick, 2 * TN) == "stick"
    slide, _ = synthetic([("slide+", 1.0), ("slide-", 1.0), ("slide+", 1.0)])
    keep = slide.t < 3 * TN  # leave out the stick that follows the pattern
    arrays = ("t", "x", "v", "x_b", "v_b", "friction", "phase")
    slide = replace(slide, **{k: getattr(slide, k)[keep] for k in arrays})
    assert classify_sampled_regime(slide, 2 * TN) == "slide"
    mixed, _ = synthetic(PATTERN)
    assert classify_sampled_regime(mixed, 2 * TN) == "stick-slip"
    with pytest.raises(ValueError, match="period"):
        classify_sampled_regime(mixed, 0.0)


def test_failed_run_gets_every_key() -> None:
    ref, truth = synthetic(PATTERN)
    out = summarize(Trajectory.failed(SCENARIO, "diverged"), ref, truth)
    assert out["status"] == "failed" and out["message"] == "diverged"
    assert set(out) == {"status", "message", "n_samples", *SUMMARY_KEYS}
    assert np.isnan(_num(out, "max_abs_err_xs"))


# --- the reference against itself -----------------------------------------------------------


@pytest.mark.parametrize(
    "dimensionless",
    [
        {"alpha": 3.0, "Omega": 0.5, "eta": 2 / 3},
        {"alpha": 111.4, "Omega": 0.007, "eta": 2 / 3},
        {"alpha": 2.0, "Omega": 0.5, "eta": 0.2},
    ],
    ids=["stick-slip-with-reversals", "wiper", "region-4"],
)
def test_reference_against_itself(dimensionless: dict[str, float]) -> None:
    s = Scenario.from_dimensionless(**dimensionless)
    t_end = min(3 * s.period_b, 20 * s.period_n)
    sol = solve(s, t_end)
    dt = s.period_n / 2000
    ref = sol.sample(np.arange(0.0, t_end, dt))
    out = summarize(ref, ref, sol.events)
    assert set(out) == {"status", "message", "n_samples", *SUMMARY_KEYS}
    assert _num(out, "ref_events") > 0
    assert (out["missed_events"], out["spurious_events"]) == (0, 0)
    # Same samples: every difference is exactly zero.
    for key in ("max_abs_err_xs", "rms_err_xs", "peak_amp_err_max_xs", "fundamental_lag_rad",
                "spectrum_rel_err"):  # fmt: skip
        assert out[key] == 0.0, key
    assert out["fundamental_amp_ratio"] == 1.0
    # Event times come from samples: extrapolated from two sliding samples, O(dt^2)
    # (measured <= 0.007 dt); a hundredth of a step is the resolution claimed.
    assert _num(out, "timing_err_max_dt") < 1e-2
    assert _num(out, "creep_max_xs") < 1e-12  # x - x_b is constant in an exact stick
    assert out["sliding_over_Fk"] == pytest.approx(1.0, rel=1e-12)
    # The last stick sample is within one sample's force rise of F_s.
    assert 0.99 < _num(out, "breakaway_over_Fs") <= 1.0 + 1e-12
    assert out["regime_run"] == out["regime_ref"]
