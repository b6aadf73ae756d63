"""Friction-fidelity metrics of a sampled run against the exact reference.

Pure functions of `Trajectory` samples and events; every result is a plain float or int
in the unit its name says:

- ``_xs``: lengths in units of x_s = F_s / k;
- ``_periods``: times in natural periods T_n = 2 pi sqrt(m / k); ``_dt``: in engine steps;
- ``_over_Fs`` / ``_over_Fk``: forces over F_s = mu_s N / F_k = mu_k N;
- ``_over_fn``: frequencies over the natural frequency f_n = 1 / T_n;
- ``_rad``: radians.

`summarize` gathers all of them in one flat dict (one row of the suite's table). Where a
metric is undefined (no event matched, no stick, F_k = 0, a failed run) it is NaN, so
every row has the same columns.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray
from scipy.signal import find_peaks

from reference import STICK, Trajectory

from .events import (
    EventLike,
    EventMatch,
    Segmentation,
    default_match_window,
    extract_events,
    match_events,
    sample_step,
    segment,
)

__all__ = [
    "N_PEAKS",
    "SUMMARY_KEYS",
    "align_reference",
    "amplitude_metrics",
    "classify_sampled_regime",
    "dominant_peaks",
    "friction_metrics",
    "fundamental",
    "spectrum",
    "spectrum_metrics",
    "summarize",
    "timing_metrics",
]

#: Samples left out at each end of a run before measuring creep or sliding friction:
#: the smoothing window (2) and the threshold band (1) of the segmentation overlap there.
TRIM_SAMPLES = 3
#: The breakaway force is the largest |friction| over the last BREAKAWAY_FRACTION of a
#: stick (at least BREAKAWAY_MIN_SAMPLES samples) and the first sample of the slide.
BREAKAWAY_FRACTION = 0.1
BREAKAWAY_MIN_SAMPLES = 5
#: Stick fractions below / above these read as continuous slide / continuous stick.
REGIME_SLIDE_BELOW = 0.01
REGIME_STICK_ABOVE = 0.99
#: Number of spectral peaks reported.
N_PEAKS = 3

#: The keys of `summarize` after status, message and n_samples, in order.
SUMMARY_KEYS = (
    "run_events", "ref_events",
    "matched_events", "missed_events", "spurious_events",
    "timing_err_median_periods", "timing_err_max_periods",
    "timing_err_median_dt", "timing_err_max_dt", "timing_bias_periods",
    "max_abs_err_xs", "rms_err_xs", "peak_amp_err_max_xs",
    "fundamental_lag_rad", "fundamental_amp_ratio",
    "stick_count", "creep_max_xs", "creep_median_xs",
    "breakaway_over_Fs", "breakaway_over_Fs_max",
    "sliding_over_Fk", "sliding_over_Fk_p05", "sliding_over_Fk_p95",
    *(f"spec_peak{i}_{q}" for i in range(1, N_PEAKS + 1) for q in ("freq_over_fn", "amp_xs")),
    "spectrum_rel_err",
    "regime_run", "regime_ref",
)  # fmt: skip
TEXT_KEYS = ("regime_run", "regime_ref")

Metrics = dict[str, float | int | str]
NAN = float("nan")


def _nan_stat(values: NDArray[np.float64], fn: str) -> float:
    return float(getattr(np, fn)(values)) if len(values) else NAN


# --- alignment --------------------------------------------------------------------------


def align_reference(reference: Trajectory, t: NDArray[np.float64]) -> Trajectory:
    """The reference at the times ``t`` [s], linear in between its samples.

    Returned as is when it is already sampled at ``t``; for exact errors sample the
    reference at the run's times (``solution.sample(run.t)``). The phase code of an
    interpolated sample is that of the reference sample at or before it.
    """
    if len(reference.t) == len(t) and np.array_equal(reference.t, t):
        return reference
    if len(reference.t) < 2:
        raise ValueError(f"reference must have >= 2 samples, got {len(reference.t)}")
    if t.size and (t[0] < reference.t[0] or t[-1] > reference.t[-1]):
        raise ValueError(
            f"t must lie within the reference's [{reference.t[0]!r}, {reference.t[-1]!r}] s, "
            f"got [{t[0]!r}, {t[-1]!r}]"
        )

    def at(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.interp(t, reference.t, a)

    phase = None
    if reference.phase is not None:
        k = np.clip(np.searchsorted(reference.t, t, side="right") - 1, 0, len(reference.t) - 1)
        phase = reference.phase[k]
    return Trajectory(
        reference.scenario, t, at(reference.x), at(reference.v), at(reference.x_b),
        at(reference.v_b), at(reference.friction), phase=phase, run=reference.run,
        meta=dict(reference.meta),
    )  # fmt: skip


# --- phase timing -----------------------------------------------------------------------


def timing_metrics(match: EventMatch, *, period_n: float, dt: float) -> Metrics:
    """Time errors of matched events, and counts of missed and spurious events.

    For each matched pair e = t_run - t_ref [s]:

    - ``timing_err_median_periods``, ``timing_err_max_periods``: median / max of |e| / T_n;
    - ``timing_err_median_dt``, ``timing_err_max_dt``: the same in steps, |e| / dt;
    - ``timing_bias_periods``: median of e / T_n (positive: the run's events are late);
    - ``matched_events``, ``missed_events``, ``spurious_events``: counts.
    """
    err = match.errors
    a = np.abs(err)
    return {
        "matched_events": len(match.pairs),
        "missed_events": len(match.missed),
        "spurious_events": len(match.spurious),
        "timing_err_median_periods": _nan_stat(a, "median") / period_n,
        "timing_err_max_periods": _nan_stat(a, "max") / period_n,
        "timing_err_median_dt": _nan_stat(a, "median") / dt,
        "timing_err_max_dt": _nan_stat(a, "max") / dt,
        "timing_bias_periods": _nan_stat(err, "median") / period_n,
    }


# --- amplitude --------------------------------------------------------------------------


def _cycle_windows(t: NDArray[np.float64], period: float) -> list[tuple[int, int]]:
    """Sample ranges of the whole periods in ``t`` from t[0]; the whole span if none."""
    n_cycles = int(np.floor((t[-1] - t[0]) / period * (1 + 1e-12)))
    if n_cycles < 1:
        return [(0, len(t))]
    edges = np.searchsorted(t, t[0] + period * np.arange(n_cycles + 1), side="left")
    return [(int(a), int(b)) for a, b in pairwise(edges) if b > a]


def fundamental(traj: Trajectory) -> complex:
    """Fourier coefficient of x at the plate frequency [m]: (2/T) int x e^{-i omega_b t} dt.

    Taken over the last whole number of plate periods in the samples (the whole span
    when it is shorter than one), by the trapezoid rule on the samples as they are. A
    signal a cos(omega_b t - phi) gives a e^{-i phi}.
    """
    t, x = traj.t, traj.x
    T = traj.scenario.period_b
    n_whole = int(np.floor((t[-1] - t[0]) / T * (1 + 1e-12)))
    if n_whole >= 1:
        start = int(np.searchsorted(t, t[-1] - n_whole * T * (1 + 1e-12), side="left"))
        t, x = t[start:], x[start:]
    span = t[-1] - t[0]
    if span <= 0:
        return complex(NAN, NAN)
    return complex(2.0 / span * np.trapezoid(x * np.exp(-1j * traj.scenario.omega_b * t), t))


def amplitude_metrics(run: Trajectory, reference: Trajectory) -> Metrics:
    """Position errors against the reference, which must be sampled at ``run.t``.

    - ``max_abs_err_xs`` = max |x - x_ref| / x_s and ``rms_err_xs`` = sqrt(mean (x -
      x_ref)^2) / x_s, over all samples;
    - ``peak_amp_err_max_xs``: per plate period T_b (whole periods from the start; the whole
      span if shorter), the peak amplitude (max x - min x) / 2; the largest |run - ref| / x_s;
    - ``fundamental_lag_rad``: phase lag of the run's component at the plate frequency
      behind the reference's, arg(c_ref conj(c_run)) in (-pi, pi] (`fundamental`);
    - ``fundamental_amp_ratio`` = |c_run| / |c_ref|.
    """
    x_s = run.scenario.x_s
    d = (run.x - reference.x) / x_s
    amp_err = [
        abs(np.ptp(run.x[a:b]) - np.ptp(reference.x[a:b])) / 2 / x_s
        for a, b in _cycle_windows(run.t, run.scenario.period_b)
    ]
    c_run, c_ref = fundamental(run), fundamental(reference)
    return {
        "max_abs_err_xs": float(np.max(np.abs(d))),
        "rms_err_xs": float(np.sqrt(np.mean(d**2))),
        "peak_amp_err_max_xs": float(max(amp_err)),
        "fundamental_lag_rad": float(np.angle(c_ref * np.conj(c_run))),
        "fundamental_amp_ratio": float(abs(c_run) / abs(c_ref)) if abs(c_ref) > 0 else NAN,
    }


# --- friction fidelity ------------------------------------------------------------------


def friction_metrics(run: Trajectory, segmentation: Segmentation | None = None) -> Metrics:
    """Creep, breakaway and sliding friction of a run, from its own stick/slide runs.

    - ``creep_max_xs``, ``creep_median_xs``: per stick, the drift max(x - x_b) - min(x - x_b)
      in x_s (an exact stick has none), leaving out TRIM_SAMPLES at each end, and for the
      velocity rule also the v_enter / (x_s omega^2 dt) samples a slide can spend in the
      stick band;
    - ``breakaway_over_Fs``, ``breakaway_over_Fs_max``: per stick that ends in a slip, the
      largest |friction| over its last BREAKAWAY_FRACTION (>= BREAKAWAY_MIN_SAMPLES samples)
      and the slide's first sample, over F_s; median / max (exact: 1 minus the force's rise
      in one sample);
    - ``sliding_over_Fk``, ``sliding_over_Fk_p05``, ``sliding_over_Fk_p95``: |friction| / F_k
      over sliding samples (TRIM_SAMPLES left out at each end of a slide): median, 5th and
      95th percentile (exact: 1). NaN when F_k = 0.
    - ``stick_count``: number of sticks measured.
    """
    seg = segment(run) if segmentation is None else segmentation
    s = run.scenario
    x_rel, f = run.x_rel, np.abs(run.friction)
    trim = TRIM_SAMPLES
    if seg.rule == "velocity":
        trim += int(np.ceil(seg.v_enter / (s.x_s * s.omega_n**2 * sample_step(run))))
    creep, breakaway = [], []
    for a, b in seg.runs(STICK):
        if b - a > 2 * trim:
            creep.append(np.ptp(x_rel[a + trim : b - trim]) / s.x_s)
        if b < len(run):
            w = max(BREAKAWAY_MIN_SAMPLES, int(BREAKAWAY_FRACTION * (b - a)))
            breakaway.append(np.max(f[max(a, b - w) : b + 1]) / s.F_s)
    sliding = [f[a + TRIM_SAMPLES : b - TRIM_SAMPLES] for a, b in seg.slide_runs()]
    slide_f = np.concatenate(sliding) if sliding else np.empty(0)
    ratio = slide_f / s.F_k if s.F_k > 0 else np.empty(0)
    c, br = np.array(creep), np.array(breakaway)
    return {
        "stick_count": len(creep),
        "creep_max_xs": _nan_stat(c, "max"),
        "creep_median_xs": _nan_stat(c, "median"),
        "breakaway_over_Fs": _nan_stat(br, "median"),
        "breakaway_over_Fs_max": _nan_stat(br, "max"),
        "sliding_over_Fk": _nan_stat(ratio, "median"),
        "sliding_over_Fk_p05": float(np.percentile(ratio, 5)) if len(ratio) else NAN,
        "sliding_over_Fk_p95": float(np.percentile(ratio, 95)) if len(ratio) else NAN,
    }


# --- spectrum ---------------------------------------------------------------------------


def spectrum(traj: Trajectory) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One-sided amplitude spectrum of x(t) (paper, Fig. 8): frequencies [Hz], amplitudes [m].

    The mean is removed and a Hann window applied; amplitudes are scaled by 2 / sum(window)
    so that a sinusoid of amplitude a on a bin peaks at a. Non-uniform samples are first
    interpolated onto a uniform grid of the same count.
    """
    t, x = traj.t, traj.x
    n = len(t)
    if n < 4:
        raise ValueError(f"trajectory must have >= 4 samples for a spectrum, got {n}")
    grid = np.linspace(t[0], t[-1], n)
    if not np.allclose(t, grid, rtol=0, atol=1e-6 * (t[-1] - t[0]) / n):
        x = np.interp(grid, t, x)
    window = np.hanning(n)
    amp = np.abs(np.fft.rfft((x - x.mean()) * window)) * 2 / window.sum()
    return np.fft.rfftfreq(n, d=(t[-1] - t[0]) / (n - 1)), amp


def dominant_peaks(
    freq: NDArray[np.float64], amp: NDArray[np.float64], n: int = N_PEAKS
) -> list[tuple[float, float]]:
    """The ``n`` largest local maxima of a spectrum, largest first, as (frequency, amplitude).

    Peaks closer than 3 bins (the Hann window's main lobe) count as one; the zero
    frequency is never a peak.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n!r}")
    idx, _ = find_peaks(amp, distance=3)
    idx = idx[freq[idx] > 0]
    top = idx[np.argsort(amp[idx])[::-1][:n]]
    return [(float(freq[i]), float(amp[i])) for i in top]


def spectrum_metrics(run: Trajectory, reference: Trajectory) -> Metrics:
    """Dominant peaks of the run's spectrum of x and its distance to the reference's.

    - ``spec_peak{i}_freq_over_fn``, ``spec_peak{i}_amp_xs`` for i = 1..N_PEAKS: the run's
      i-th largest peak, frequency over f_n and amplitude in x_s (NaN if fewer peaks);
    - ``spectrum_rel_err`` = ||A_run - A_ref||_2 / ||A_ref||_2 over all bins (the reference
      must be sampled at ``run.t``).
    """
    s = run.scenario
    f_n = 1.0 / s.period_n
    freq, amp = spectrum(run)
    _, amp_ref = spectrum(reference)
    out: Metrics = {}
    peaks = dominant_peaks(freq, amp)
    for i in range(N_PEAKS):
        fi, ai = peaks[i] if i < len(peaks) else (NAN, NAN)
        out[f"spec_peak{i + 1}_freq_over_fn"] = fi / f_n
        out[f"spec_peak{i + 1}_amp_xs"] = ai / s.x_s
    norm = float(np.linalg.norm(amp_ref))
    out["spectrum_rel_err"] = float(np.linalg.norm(amp - amp_ref)) / norm if norm > 0 else NAN
    return out


# --- regime -----------------------------------------------------------------------------


def classify_sampled_regime(
    traj: Trajectory, period: float, *, segmentation: Segmentation | None = None
) -> str:
    """The long-term response over the last ``period`` of the samples, from its stick time.

    The fraction of that window spent sticking (time-weighted by the sample spacing) below
    REGIME_SLIDE_BELOW reads as ``"slide"``, above REGIME_STICK_ABOVE as ``"stick"``, else
    ``"stick-slip"``. The whole span is used when it is shorter than ``period``.

    Parameters
    ----------
    traj : Trajectory
    period : float
        Window length [s], > 0 (usually the plate period).
    """
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period must be a finite time > 0 s, got {period!r}")
    if not traj.ok or len(traj) < 2:
        raise ValueError(f"traj must be an ok run with >= 2 samples, got {traj.status!r}, "
                         f"{len(traj)} samples")  # fmt: skip
    seg = segment(traj) if segmentation is None else segmentation
    t = traj.t
    start = int(np.searchsorted(t, t[-1] - period, side="left"))
    start = min(start, len(t) - 2)
    dt = np.diff(t[start:])
    stick = (seg.codes[start:-1] == STICK).astype(float)
    frac = float(np.sum(stick * dt) / np.sum(dt))
    if frac < REGIME_SLIDE_BELOW:
        return "slide"
    return "stick" if frac > REGIME_STICK_ABOVE else "stick-slip"


# --- everything -------------------------------------------------------------------------


def summarize(
    run: Trajectory,
    reference: Trajectory,
    reference_events: Sequence[EventLike],
    *,
    max_distance: float | None = None,
) -> Metrics:
    """Every metric of ``run`` against the reference, as one flat dict (one table row).

    Parameters
    ----------
    run : Trajectory
        The engine's samples.
    reference : Trajectory
        The exact solution, ideally sampled at ``run.t`` (else interpolated there,
        `align_reference`), covering the run's time span.
    reference_events : sequence of EventLike
        The exact events (``solution.events``) within the run's span.
    max_distance : float, optional
        Event matching window [s]; `default_match_window` (a quarter natural period).

    Returns
    -------
    dict
        ``status`` ("ok" / "failed"), ``message``, ``n_samples``, ``run_events``,
        ``ref_events``, the keys of `timing_metrics`, `amplitude_metrics`,
        `friction_metrics` and `spectrum_metrics`, and ``regime_run`` / ``regime_ref``
        (`classify_sampled_regime` over the last plate period). A failed or too short
        run gets the same keys with NaN values.
    """
    s = reference.scenario
    window = default_match_window(s) if max_distance is None else max_distance
    head: Metrics = {"status": run.status, "message": run.message, "n_samples": len(run)}
    if not run.ok or len(run) < 4:
        if run.ok:
            head.update(status="failed", message=f"only {len(run)} samples")
        return head | {k: "" if k in TEXT_KEYS else NAN for k in SUMMARY_KEYS}
    ref = align_reference(reference, run.t)
    seg, ref_seg = segment(run), segment(ref)
    run_events = extract_events(run, seg)
    t0, t1 = run.t[0], run.t[-1]
    ref_events = [e for e in reference_events if t0 <= e.t <= t1]
    match = match_events(ref_events, run_events, max_distance=window)
    out = head | {"run_events": len(run_events), "ref_events": len(ref_events)}
    out |= timing_metrics(match, period_n=s.period_n, dt=sample_step(run))
    out |= amplitude_metrics(run, ref)
    out |= friction_metrics(run, seg)
    out |= spectrum_metrics(run, ref)
    out["regime_run"] = classify_sampled_regime(run, s.period_b, segmentation=seg)
    out["regime_ref"] = classify_sampled_regime(ref, s.period_b, segmentation=ref_seg)
    return out
