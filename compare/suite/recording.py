"""A rerun recording (rerun-sdk 0.41) of one scenario: the reference and every engine run.

Everything lies on one ``sim_time`` timeline (a duration, seconds of simulated time), in
the paper's units: positions in x_s, velocities in x_s omega, forces in F_s. Per source
(``reference`` and one label per run, `source_label`) the entity tree is::

    /<source>/x, /x_b, /x_rel, /v_rel, /friction   time series (Scalars)
    /<source>/err_x                                x - x_ref, runs only
    /<source>/phase                                stick / slide+ / slide- (StateChange)
    /<source>/events/slip, /stick, /reversal       event markers on x (SeriesPoints)
    /<source>/log                                  one line per event (TextLog)
    /<source>/scene/plate, /block, /spring, /wall  the 2D animation (Boxes2D, LineStrips2D)
    /scenario                                      the parameters (TextDocument)

Long series go in with one `send_columns` call each; the relative velocity and the
friction, which chatter in an engine's stick, plot with ``aggregation_policy="MinMax"``
so a zoomed-out view keeps their envelope instead of averaging it to zero. A series longer
than MAX_CURVE_POINTS keeps, in each of MAX_CURVE_POINTS / 2 consecutive buckets of
samples, its smallest and its largest sample (`envelope`): every excursion's extreme
stays, and a suite's recordings stay a few hundred MB instead of gigabytes. Phases and
events always come from every sample. The 2D scene is downsampled to at most MAX_FRAMES
frames. The default blueprint puts the sources side
by side, one column each, with the reference overlaid on every run's plots.
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray
from rerun.components import MarkerShape

from reference import PHASE_NAMES, Trajectory

from ..engine_runs import EngineRun
from ..events import EventLike, default_match_window, extract_events, match_events, segment

__all__ = [
    "MAX_CURVE_POINTS",
    "MAX_FRAMES",
    "REFERENCE",
    "TIMELINE",
    "envelope",
    "source_label",
    "write_recording",
]

TIMELINE = "sim_time"
REFERENCE = "reference"
#: Most frames of the 2D scene: enough to follow a slide, small next to the series.
MAX_FRAMES = 2000
#: Points per time series at most: a plot is a few thousand pixels wide, and 20,000 give the
#: wiper case's ~126 stick-slip cycles per surface period ~160 points each.
MAX_CURVE_POINTS = 20_000
#: Points of the drawn spring's zigzag.
SPRING_POINTS = 24

_REF_COLOR = (40, 40, 40)
_PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
    (188, 189, 34),
]
_PHASE_COLORS = {"stick": 0x2E7D32FF, "slide+": 0x1565C0FF, "slide-": 0xC62828FF}
_EVENT_STYLE = {
    "slip": (MarkerShape.Up, (214, 39, 40)),
    "stick": (MarkerShape.Circle, (46, 125, 50)),
    "reversal": (MarkerShape.Diamond, (106, 27, 154)),
}
#: The series of every source: entity name, legend, whether it chatters (MinMax).
_SERIES = (
    ("x", "x [x_s]", False),
    ("x_b", "x_b [x_s]", False),
    ("x_rel", "x - x_b [x_s]", False),
    ("v_rel", "v - v_b [x_s omega]", True),
    ("friction", "friction [F_s]", True),
)


def source_label(traj: Trajectory) -> str:
    """A run's source name in the entity tree: its `EngineRun.slug`, path-safe.

    >>> from reference import RunInfo, Scenario
    >>> info = RunInfo(variant="mujoco-joint", friction="switch", profile="tuned", dt=1e-4)
    >>> source_label(Trajectory.failed(Scenario.wiper(), "x", run=info))
    'mujoco-joint_switch_tuned_0_0001'
    """
    return re.sub(r"[^A-Za-z0-9_\-]", "_", EngineRun.of(traj.run).slug)


def write_recording(
    path: str | Path,
    scenario_name: str,
    reference: Trajectory,
    reference_events: Sequence[EventLike],
    runs: Sequence[Trajectory],
) -> Path:
    """Write the recording of one scenario to ``path`` (a new ``.rrd`` file).

    Parameters
    ----------
    path : str or Path
        Where to write; must not exist (the file appears whole, via a temporary file in
        the same folder, or not at all).
    scenario_name : str
        Shown in the recording's name and the parameters document.
    reference : Trajectory
        The exact solution, sampled.
    reference_events : sequence of EventLike
        Its exact events (``solution.events``).
    runs : sequence of Trajectory
        Engine runs of the same scenario; failed ones appear as a line in their log.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``path`` exists, or ``reference`` is not an ok run with samples.
    """
    path = Path(path)
    if path.exists():
        raise ValueError(f"path must not exist (recordings are never overwritten), got {path}")
    if not reference.ok or len(reference) < 2:
        raise ValueError(
            f"reference must be an ok trajectory with >= 2 samples, got status "
            f"{reference.status!r} with {len(reference)} samples"
        )
    labels = _unique([source_label(r) for r in runs])
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.partial")
    rec = rr.RecordingStream("stickslip", recording_id=uuid.uuid4())
    try:
        rec.save(tmp, default_blueprint=_blueprint(labels))
        rec.send_recording_name(scenario_name)
        _log_scenario(rec, scenario_name, reference)
        _log_source(rec, REFERENCE, reference, _REF_COLOR)
        _log_events(rec, REFERENCE, reference, reference_events, None)
        for i, (label, run) in enumerate(zip(labels, runs, strict=True)):
            color = _PALETTE[i % len(_PALETTE)]
            if not run.ok or len(run) < 2:
                _text(
                    rec,
                    f"{label}/log",
                    [float(reference.t[0])],
                    [f"run failed: {run.message}"],
                    "ERROR",
                )
                continue
            _log_source(rec, label, run, color)
            _log_error(rec, label, run, reference, color)
            _log_events(rec, label, run, extract_events(run), reference_events)
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


# --- pieces -------------------------------------------------------------------------------


def _unique(labels: list[str]) -> list[str]:
    seen: dict[str, int] = {REFERENCE: 1}
    out = []
    for label in labels:
        n = seen.get(label, 0)
        seen[label] = n + 1
        out.append(label if n == 0 else f"{label}_{n + 1}")
    return out


def envelope(
    t: NDArray[np.float64], values: NDArray[np.float64], max_points: int = MAX_CURVE_POINTS
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most ``max_points`` samples of a series, its min-max envelope: the first and the
    last sample, and the series cut into ``(max_points - 2) // 2`` runs of consecutive
    samples, each keeping its smallest and its largest sample, in time order. A series
    that short already comes back whole.

    Examples
    --------
    >>> t = np.arange(8.0)
    >>> envelope(t, np.array([0.0, 5, 1, 2, -3, 4, 0, 1]), max_points=6)[1]
    array([ 0.,  5., -3.,  4.,  1.])
    """
    n = len(t)
    if n <= max_points:
        return t, values
    buckets = max((max_points - 2) // 2, 1)
    size = -(-n // buckets)  # ceil: every bucket but the last holds `size` samples
    padded = np.concatenate([values, np.full(buckets * size - n, values[-1])])
    rows = padded.reshape(buckets, size)
    base = np.arange(buckets) * size
    keep = np.concatenate([[0, n - 1], base + rows.argmin(axis=1), base + rows.argmax(axis=1)])
    keep = np.unique(np.minimum(keep, n - 1))
    return t[keep], values[keep]


def _series(
    rec: rr.RecordingStream,
    entity: str,
    t: NDArray[np.float64],
    values: NDArray[np.float64],
    name: str,
    color: tuple[int, int, int],
    *,
    minmax: bool = False,
) -> None:
    style = rr.SeriesLines(
        colors=[color], names=[name], widths=[1.5], aggregation_policy="MinMax" if minmax else None
    )
    rec.log(entity, style, static=True)
    t, values = envelope(t, values)
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.Scalars.columns(scalars=values),
    )


def _text(
    rec: rr.RecordingStream, entity: str, t: Sequence[float], lines: Sequence[str], level: str
) -> None:
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t))],
        columns=rr.TextLog.columns(text=lines, level=[level] * len(lines)),
    )


def _log_scenario(rec: rr.RecordingStream, name: str, reference: Trajectory) -> None:
    s = reference.scenario
    rows = [
        f"| {k} | {v:.6g} |"
        for k, v in (
            ("alpha", s.alpha),
            ("Omega", s.Omega),
            ("eta", s.eta),
            ("mass [kg]", s.mass),
            ("stiffness [N/m]", s.stiffness),
            ("mu_s", s.mu_s),
            ("mu_k", s.mu_k),
            ("load [N]", s.load),
            ("x_s [m]", s.x_s),
            ("natural period [s]", s.period_n),
        )
    ]
    text = f"# {name}\n\nUnits: x_s, x_s omega, F_s.\n\n| quantity | value |\n|---|---|\n"
    rec.log(
        "scenario", rr.TextDocument(text + "\n".join(rows), media_type="text/markdown"), static=True
    )


def _log_source(
    rec: rr.RecordingStream, label: str, traj: Trajectory, color: tuple[int, int, int]
) -> None:
    s = traj.scenario
    scaled = {
        "x": traj.x / s.x_s,
        "x_b": traj.x_b / s.x_s,
        "x_rel": traj.x_rel / s.x_s,
        "v_rel": traj.v_rel / (s.x_s * s.omega_n),
        "friction": traj.friction / s.F_s,
    }
    for key, name, minmax in _SERIES:
        _series(rec, f"{label}/{key}", traj.t, scaled[key], name, color, minmax=minmax)
    _log_phases(rec, label, traj)
    _log_scene(rec, label, traj, color)


def _log_error(
    rec: rr.RecordingStream,
    label: str,
    run: Trajectory,
    reference: Trajectory,
    color: tuple[int, int, int],
) -> None:
    inside = (run.t >= reference.t[0]) & (run.t <= reference.t[-1])
    t = run.t[inside]
    err = (run.x[inside] - np.interp(t, reference.t, reference.x)) / run.scenario.x_s
    _series(rec, f"{label}/err_x", t, err, "x - x_ref [x_s]", color, minmax=True)


def _log_phases(rec: rr.RecordingStream, label: str, traj: Trajectory) -> None:
    seg = segment(traj)
    names = [PHASE_NAMES[int(c)] for c in seg.run_codes]
    entity = f"{label}/phase"
    rec.log(
        entity,
        rr.StateConfiguration(
            values=list(_PHASE_COLORS),
            colors=np.array(list(_PHASE_COLORS.values()), dtype=np.uint32),
        ),
        static=True,
    )
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn(TIMELINE, duration=traj.t[seg.starts])],
        columns=rr.StateChange.columns(state=names),
    )


def _log_events(
    rec: rr.RecordingStream,
    label: str,
    traj: Trajectory,
    events: Sequence[EventLike],
    reference_events: Sequence[EventLike] | None,
) -> None:
    """Event markers on x, and one log line per event (matched / spurious / missed for runs)."""
    s = traj.scenario
    for kind, (marker, color) in _EVENT_STYLE.items():
        times = np.array([e.t for e in events if e.kind == kind])
        entity = f"{label}/events/{kind}"
        rec.log(
            entity,
            rr.SeriesPoints(colors=[color], markers=[marker], names=[kind], marker_sizes=[4.0]),
            static=True,
        )
        if len(times):
            rec.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                columns=rr.Scalars.columns(scalars=np.interp(times, traj.t, traj.x) / s.x_s),
            )
    lines: list[tuple[float, str, str]] = []
    if reference_events is None:
        lines = [(e.t, f"{e.kind} at t = {e.t:.6g} s", "INFO") for e in events]
    else:
        t0, t1 = traj.t[0], traj.t[-1]
        ref = [e for e in reference_events if t0 <= e.t <= t1]
        m = match_events(ref, events, max_distance=default_match_window(s))
        lines = [
            (
                b.t,
                f"{b.kind} at t = {b.t:.6g} s, {(b.t - a.t) / s.period_n:+.3g} T_n "
                "from the reference",
                "INFO",
            )
            for a, b in m.pairs
        ]
        lines += [(e.t, f"spurious {e.kind} at t = {e.t:.6g} s", "WARN") for e in m.spurious]
        lines += [(e.t, f"missed {e.kind} (reference t = {e.t:.6g} s)", "WARN") for e in m.missed]
    if lines:
        lines.sort(key=lambda x: x[0])
        rec.send_columns(
            f"{label}/log",
            indexes=[rr.TimeColumn(TIMELINE, duration=[x[0] for x in lines])],
            columns=rr.TextLog.columns(text=[x[1] for x in lines], level=[x[2] for x in lines]),
        )


def _log_scene(
    rec: rr.RecordingStream, label: str, traj: Trajectory, color: tuple[int, int, int]
) -> None:
    """Plate, block, spring and wall in x_s units; the spring's fixed end at x = -L."""
    s = traj.scenario
    idx = np.unique(np.linspace(0, len(traj) - 1, min(MAX_FRAMES, len(traj))).astype(int))
    t = traj.t[idx]
    x, x_b = traj.x[idx] / s.x_s, traj.x_b[idx] / s.x_s
    reach = float(np.max(np.abs(traj.x)) / s.x_s)
    anchor = -(reach + 3.0)  # the wall, left of the block's farthest excursion
    half = 0.5  # the block is one x_s wide
    plate_half = s.alpha + reach + 4.0
    time = [rr.TimeColumn(TIMELINE, duration=t)]
    base = f"{label}/scene"
    rec.log(
        f"{base}/wall",
        rr.LineStrips2D([[[anchor, -0.2], [anchor, 2.2]]], colors=[_REF_COLOR], radii=[0.08]),
        static=True,
    )
    rec.log(
        f"{base}/plate",
        rr.Boxes2D(half_sizes=[[plate_half, 0.25]], colors=[(120, 120, 120)]),
        static=True,
    )
    rec.send_columns(
        f"{base}/plate",
        indexes=time,
        columns=rr.Boxes2D.columns(centers=np.c_[x_b, np.full_like(x_b, -0.25)]),
    )
    rec.log(f"{base}/block", rr.Boxes2D(half_sizes=[[half, half]], colors=[color]), static=True)
    rec.send_columns(
        f"{base}/block",
        indexes=time,
        columns=rr.Boxes2D.columns(centers=np.c_[x, np.full_like(x, half)]),
    )
    u = np.linspace(0.0, 1.0, SPRING_POINTS)
    zig = np.where((np.arange(SPRING_POINTS) % 2 == 1) & (u > 0.1) & (u < 0.9), 0.25, -0.25)
    zig[[0, -1]] = 0.0
    ends = x - half
    xs = anchor + np.outer(ends - anchor, u)
    ys = half + np.broadcast_to(zig, xs.shape)
    strips = np.stack([xs, ys], axis=-1)
    rec.log(f"{base}/spring", rr.LineStrips2D([], colors=[_REF_COLOR], radii=[0.04]), static=True)
    rec.send_columns(
        f"{base}/spring",
        indexes=time,
        columns=rr.LineStrips2D.columns(strips=list(strips)).partition(np.ones(len(t), dtype=int)),
    )


def _blueprint(labels: Sequence[str]) -> rrb.Blueprint:
    """One column per source: plots with the reference overlaid, lanes, scene, log."""
    columns = [_column(REFERENCE, overlay=False)]
    columns += [_column(label, overlay=True) for label in labels]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(*columns),
            rrb.TextDocumentView(origin="/scenario", name="scenario"),
            row_shares=[6, 1],
        ),
        collapse_panels=True,
    )


def _column(label: str, *, overlay: bool) -> rrb.Vertical:
    ref = [f"/{REFERENCE}/x", f"/{REFERENCE}/events/**"] if overlay else []
    views: list[rrb.View] = [
        rrb.TimeSeriesView(
            name=f"{label}: x [x_s]", contents=[f"/{label}/x", f"/{label}/events/**", *ref]
        ),
        rrb.TimeSeriesView(
            name="x_b, x - x_b [x_s]", contents=[f"/{label}/x_b", f"/{label}/x_rel"]
        ),
        rrb.TimeSeriesView(
            name="v - v_b [x_s omega]",
            contents=[f"/{label}/v_rel"] + ([f"/{REFERENCE}/v_rel"] if overlay else []),
        ),
        rrb.TimeSeriesView(
            name="friction [F_s]",
            contents=[f"/{label}/friction"] + ([f"/{REFERENCE}/friction"] if overlay else []),
        ),
    ]
    if overlay:
        views.append(rrb.TimeSeriesView(name="x - x_ref [x_s]", contents=[f"/{label}/err_x"]))
    lanes = [f"/{label}/phase"] + ([f"/{REFERENCE}/phase"] if overlay else [])
    views += [
        rrb.StateTimelineView(name="stick / slide", contents=lanes),
        rrb.Spatial2DView(name="scene", origin=f"/{label}/scene"),
        rrb.TextLogView(name="events", origin=f"/{label}/log"),
    ]
    return rrb.Vertical(*views, name=label)
