"""A rerun recording (rerun-sdk 0.41) of one scenario: the reference and its engine runs.

Everything lies on one ``sim_time`` timeline (a duration, seconds of simulated time), in
the paper's units: positions in x_s, velocities in x_s omega, forces in F_s. Per source
(``reference``, or ``engines/<slug>`` for an engine run: `entity_root`) the entity tree is::

    /<source>/x                                    block position (Scalars)
    /reference/x_b                                 plate position (the engines drive theirs
                                                   on it: tracking errors ~1e-7 x_s)
    /<source>/err_x                                x - x_ref (the reference: its zero line)
    /<source>/v_rel, /friction                     relative velocity, friction
    /<source>/phase                                stick / slide+ / slide- (StateChange)
    /<source>/events                               event markers on x (SeriesPoints)
    /<source>/log                                  one line per event (TextLog)
    /reference/scene/plate, /wall, /spring, /block the 2D animation; a run's
    /<source>/scene/block                          block is a ghost over it
    /scenario                                      the parameters (TextDocument)

Each series is named for people in its legend (`EngineRun.title`, ``reference (exact)``).
How much of each series is kept is set by what a screen shows: a series longer than its
budget keeps, in each of budget / 2 consecutive stretches of samples, its smallest and its
largest sample (`envelope`), so every excursion's extreme stays at its own time. The
reference and each engine's headline run get `HEADLINE_POINTS` (a wide screen's pixel columns,
twice over), `HEADLINE_FRAMES` scene frames and a log line per event; every other run
`OTHER_POINTS`, no scene and one log line counting its events. Phases and events always
come from every sample. Every entity costs the file ~1.7 kB a chunk besides its data, so
a run has few: one per series, one for its events (each marker its kind's shape and
colour), one for its lanes (their colours are the blueprint's), one for its log. The
default blueprint is `compare.suite.viewer_layout`'s.

`Recording` writes one as the runs come (a suite keeps no run in memory for it);
`write_recording` writes one from runs at hand.
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import rerun as rr
from numpy.typing import NDArray
from rerun.components import MarkerShape

from reference import PHASE_NAMES, REFERENCE, Trajectory

from ..engine_runs import EngineRun, headline
from ..events import EventLike, default_match_window, extract_events, match_events, segment
from .viewer_layout import blueprint

__all__ = [
    "HEADLINE_FRAMES",
    "HEADLINE_POINTS",
    "OTHER_POINTS",
    "REFERENCE",
    "TIMELINE",
    "Recording",
    "entity_root",
    "envelope",
    "write_recording",
]

TIMELINE = "sim_time"
#: Points per series of the reference and the headline runs: a plot of the default layout
#: is ~1,100 px wide (its data ~800 px) on a 1920 px screen, and the min-max envelope of
#: 1,000 stretches draws every pixel column's extremes (the wiper's ~126 stick-slip cycles
#: per surface period: ~16 points each). A point costs ~36 bytes (time, value, row id).
HEADLINE_POINTS = 2_000
#: Points per series of every other run: its envelope at 100 stretches, enough to see where
#: and how far it departs from the reference; with the headline runs' 2,000 this keeps the
#: default suite's 782 runs within 60 MB of recordings (~87 runs a scenario).
OTHER_POINTS = 200
#: Scene frames of the reference and the headline runs: 4 per natural period of the
#: stick-slip cases (T_b = 2 T_n, 2 periods), about one per slip of the wiper.
HEADLINE_FRAMES = 500
#: Points of the drawn spring's zigzag.
SPRING_POINTS = 24
#: The name of the reference in every legend.
REFERENCE_TITLE = "reference (exact)"

_REF_COLOR = (240, 240, 240)  # near-white: the highest contrast on the viewer's dark theme
_PLATE_COLOR = (150, 150, 150)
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
_EVENT_STYLE = {
    "slip": (MarkerShape.Up, (214, 39, 40)),
    "stick": (MarkerShape.Circle, (46, 125, 50)),
    "reversal": (MarkerShape.Diamond, (106, 27, 154)),
}
#: The series every source has: entity name, whether it chatters (plotted MinMax, so a
#: zoomed-out view keeps the envelope of an engine's stick chatter instead of its mean).
_SERIES = (("x", False), ("v_rel", True), ("friction", True))


def entity_root(run: EngineRun) -> str:
    """A run's entity root: ``engines/`` and its `EngineRun.slug`, path-safe. The viewer
    draws a plot's series in the order of their paths, so ``engines/...`` before
    ``reference``: the reference is drawn last, on top.

    >>> entity_root(EngineRun("mujoco-joint", "switch", "tuned", 1e-4))
    'engines/mujoco-joint_switch_tuned_0_0001'
    """
    return "engines/" + re.sub(r"[^A-Za-z0-9_\-]", "_", run.slug)


class Recording:
    """A recording being written: the reference at once, each planned run as it comes.

    Use as a context manager; the file appears at ``path`` whole when the block ends
    without an exception (a temporary file beside it is renamed), or not at all.

    Parameters
    ----------
    path : str or Path
        Where to write; must not exist.
    scenario_name : str
        Shown in the recording's name and the parameters document.
    reference : Trajectory
        The exact solution, sampled.
    reference_events : sequence of EventLike
        Its exact events (``solution.events``).
    planned : sequence of EngineRun
        Every run that `add` will be given, each once (the blueprint names them all).

    Raises
    ------
    ValueError
        If ``path`` exists, ``reference`` is not an ok run with samples, or a run is
        planned twice.
    """

    def __init__(
        self,
        path: str | Path,
        scenario_name: str,
        reference: Trajectory,
        reference_events: Sequence[EventLike],
        planned: Sequence[EngineRun],
    ) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(
                f"path must not exist (recordings are never overwritten), got {self.path}"
            )
        if not reference.ok or len(reference) < 2:
            raise ValueError(
                f"reference must be an ok trajectory with >= 2 samples, got status "
                f"{reference.status!r} with {len(reference)} samples"
            )
        if len(set(planned)) != len(planned):
            raise ValueError(f"planned must name each run once, got {list(planned)}")
        self.name = scenario_name
        self.reference = reference
        self.reference_events = reference_events
        self.labels = {run: entity_root(run) for run in planned}
        first = headline(planned)
        self.headline = set(first)
        variants = list(dict.fromkeys(run.variant for run in planned))
        self.colors = _colors(planned, variants, self.headline)
        pages = [("reference and headline runs", [self.labels[r] for r in first])]
        pages += [
            (variant, [self.labels[r] for r in planned if r.variant == variant])
            for variant in variants
        ]
        self.blueprint = blueprint(
            REFERENCE, pages, float(reference.t[-1]), scene_bounds(reference)
        )
        self.tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex}.partial")
        self.rec = rr.RecordingStream("stickslip", recording_id=uuid.uuid4())

    def __enter__(self) -> Recording:
        rec, ref = self.rec, self.reference
        rec.save(self.tmp, default_blueprint=self.blueprint)
        rec.send_recording_name(self.name)
        _log_scenario(rec, self.name, ref)
        _log_source(rec, REFERENCE, REFERENCE_TITLE, ref, _REF_COLOR, HEADLINE_POINTS)
        _series(rec, f"{REFERENCE}/x_b", ref.t, ref.x_b / ref.scenario.x_s, "plate x_b",
                _PLATE_COLOR, HEADLINE_POINTS)  # fmt: skip
        _series(rec, f"{REFERENCE}/err_x", ref.t[[0, -1]], np.zeros(2), REFERENCE_TITLE,
                _REF_COLOR, HEADLINE_POINTS)  # fmt: skip
        _log_scene(rec, REFERENCE, ref, _REF_COLOR, HEADLINE_FRAMES, with_surroundings=True)
        _log_events(rec, REFERENCE, REFERENCE_TITLE, ref, self.reference_events, None)
        return self

    def add(self, run: EngineRun, traj: Trajectory) -> None:
        """Log one planned run's trajectory (a failed one as a line in its log)."""
        label, color = self.labels[run], self.colors[run]
        shown = run in self.headline
        if not traj.ok or len(traj) < 2:
            _text(self.rec, f"{label}/log", [float(self.reference.t[0])],
                  [f"{run.title}: run failed: {traj.message}"], "ERROR")  # fmt: skip
            return
        points = HEADLINE_POINTS if shown else OTHER_POINTS
        _log_source(self.rec, label, run.title, traj, color, points)
        _log_error(self.rec, label, run.title, traj, self.reference, color, points)
        if shown:
            _log_scene(self.rec, label, traj, color, HEADLINE_FRAMES)
        events = extract_events(traj)
        _log_events(
            self.rec, label, run.title, traj, events, self.reference_events, every_line=shown
        )

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            self.rec.flush()
            self.rec.disconnect()
            if exc_type is None:
                os.replace(self.tmp, self.path)
        finally:
            self.tmp.unlink(missing_ok=True)


def write_recording(
    path: str | Path,
    scenario_name: str,
    reference: Trajectory,
    reference_events: Sequence[EventLike],
    runs: Sequence[Trajectory],
) -> Path:
    """Write the recording of ``runs`` of one scenario to ``path`` (a new ``.rrd`` file).

    The runs are named by their provenance (`EngineRun.of`); see `Recording` for the
    parameters and errors.
    """
    planned = [EngineRun.of(traj.run) for traj in runs]
    with Recording(path, scenario_name, reference, reference_events, planned) as recording:
        for run, traj in zip(planned, runs, strict=True):
            recording.add(run, traj)
    return Path(path)


# --- pieces -------------------------------------------------------------------------------


def _colors(
    planned: Sequence[EngineRun], variants: Sequence[str], headline: set[EngineRun]
) -> dict[EngineRun, tuple[int, int, int]]:
    """One colour per run: each variant's headline run its own palette colour (distinct on
    the first page), the variant's other runs the colours after it (distinct on its tab)."""
    colors = {}
    for v, variant in enumerate(variants):
        mine = sorted((r for r in planned if r.variant == variant), key=lambda r: r not in headline)
        for k, run in enumerate(mine):
            colors[run] = _PALETTE[(v + k) % len(_PALETTE)]
    return colors


def envelope(
    t: NDArray[np.float64], values: NDArray[np.float64], max_points: int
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
    points: int,
    *,
    minmax: bool = False,
) -> None:
    width = 1.5 if color == _REF_COLOR else 2.5  # the reference on top, the runs a halo
    style = rr.SeriesLines(
        colors=[color], names=[name], widths=[width],
        aggregation_policy="MinMax" if minmax else None,
    )  # fmt: skip
    rec.log(entity, style, static=True)
    t, values = envelope(t, values, points)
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
    rec: rr.RecordingStream,
    label: str,
    title: str,
    traj: Trajectory,
    color: tuple[int, int, int],
    points: int,
) -> None:
    s = traj.scenario
    scaled = {
        "x": traj.x / s.x_s,
        "v_rel": traj.v_rel / (s.x_s * s.omega_n),
        "friction": traj.friction / s.F_s,
    }
    for key, minmax in _SERIES:
        _series(rec, f"{label}/{key}", traj.t, scaled[key], title, color, points, minmax=minmax)
    _log_phases(rec, label, traj)


def _log_error(
    rec: rr.RecordingStream,
    label: str,
    title: str,
    run: Trajectory,
    reference: Trajectory,
    color: tuple[int, int, int],
    points: int,
) -> None:
    inside = (run.t >= reference.t[0]) & (run.t <= reference.t[-1])
    t = run.t[inside]
    err = (run.x[inside] - np.interp(t, reference.t, reference.x)) / run.scenario.x_s
    _series(rec, f"{label}/err_x", t, err, title, color, points, minmax=True)


def _log_phases(rec: rr.RecordingStream, label: str, traj: Trajectory) -> None:
    seg = segment(traj)
    names = [PHASE_NAMES[int(c)] for c in seg.run_codes]
    rec.send_columns(
        f"{label}/phase",
        indexes=[rr.TimeColumn(TIMELINE, duration=traj.t[seg.starts])],
        columns=rr.StateChange.columns(state=names),
    )


def _log_events(
    rec: rr.RecordingStream,
    label: str,
    title: str,
    traj: Trajectory,
    events: Sequence[EventLike],
    reference_events: Sequence[EventLike] | None,
    *,
    every_line: bool = True,
) -> None:
    """Event markers on x (one entity, the marker and colour of each event's kind), and
    log lines: one per event of the reference; for a run, one
    per matched, spurious or missed event -- or, without ``every_line``, one line at the
    start that counts them."""
    s = traj.scenario
    if events:
        times = np.array([e.t for e in events])
        styles = [_EVENT_STYLE[e.kind] for e in events]
        rec.send_columns(
            f"{label}/events",
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=[
                *rr.Scalars.columns(scalars=np.interp(times, traj.t, traj.x) / s.x_s),
                *rr.SeriesPoints.columns(
                    markers=[m for m, _ in styles],
                    colors=[c for _, c in styles],
                    marker_sizes=np.full(len(events), 4.0),
                ),
            ],
        )
    lines: list[tuple[float, str, str]] = []
    if reference_events is None:
        lines = [(e.t, f"{title}: {e.kind} at {e.t:.6g} s", "INFO") for e in events]
    else:
        t0, t1 = traj.t[0], traj.t[-1]
        ref = [e for e in reference_events if t0 <= e.t <= t1]
        m = match_events(ref, events, max_distance=default_match_window(s))
        lines = [
            (b.t, f"{title}: {b.kind} at {b.t:.6g} s ({(b.t - a.t) / s.period_n:+.2g} T_n)", "INFO")
            for a, b in m.pairs
        ]
        lines += [(e.t, f"{title}: spurious {e.kind} at {e.t:.6g} s", "WARN") for e in m.spurious]
        lines += [
            (e.t, f"{title}: missed {e.kind} (reference at {e.t:.6g} s)", "WARN") for e in m.missed
        ]
        if not every_line:
            level = "WARN" if m.missed or m.spurious else "INFO"
            counts = f"{len(m.pairs)} events matched, {len(m.missed)} missed, {len(m.spurious)}"
            lines = [(float(t0), f"{title}: {counts} spurious", level)]
    if lines:
        lines.sort(key=lambda x: x[0])
        rec.send_columns(
            f"{label}/log",
            indexes=[rr.TimeColumn(TIMELINE, duration=[x[0] for x in lines])],
            columns=rr.TextLog.columns(text=[x[1] for x in lines], level=[x[2] for x in lines]),
        )


def scene_bounds(reference: Trajectory) -> tuple[float, float]:
    """The x range [x_s] the scene shows: from the wall to the block's farthest excursion,
    with a block's width of margin (the plate runs past both ends)."""
    reach = float(np.max(np.abs(reference.x)) / reference.scenario.x_s)
    return _wall(reach) - 1.0, reach + 1.5


def _wall(reach: float) -> float:
    """Where the spring's fixed end is drawn: 3 x_s left of the block's farthest reach."""
    return -(reach + 3.0)


def _log_scene(
    rec: rr.RecordingStream,
    label: str,
    traj: Trajectory,
    color: tuple[int, int, int],
    frames: int,
    *,
    with_surroundings: bool = False,
) -> None:
    """The block in x_s units -- for the reference an outline, with the plate, the wall
    and the spring (its fixed end at x = -L) around it; for a run a ghost box."""
    s = traj.scenario
    idx = np.unique(np.linspace(0, len(traj) - 1, min(frames, len(traj))).astype(int))
    t = traj.t[idx]
    x, x_b = traj.x[idx] / s.x_s, traj.x_b[idx] / s.x_s
    time = [rr.TimeColumn(TIMELINE, duration=t)]
    base = f"{label}/scene"
    half = 0.5  # the block is one x_s wide
    if not with_surroundings:
        rec.log(
            f"{base}/block",
            rr.Boxes2D(half_sizes=[[half, half]], colors=[(*color, 170)], draw_order=10.0),
            static=True,
        )
        rec.send_columns(
            f"{base}/block",
            indexes=time,
            columns=rr.Boxes2D.columns(centers=np.c_[x, np.full_like(x, half)]),
        )
        return
    reach = float(np.max(np.abs(traj.x)) / s.x_s)
    anchor = _wall(reach)
    plate_half = s.alpha + reach + 4.0  # its ends never come into view
    rec.log(
        f"{base}/wall",
        rr.LineStrips2D([[[anchor, -0.2], [anchor, 2.2]]], colors=[color], radii=[0.08]),
        static=True,
    )
    rec.log(
        f"{base}/plate",
        rr.Boxes2D(half_sizes=[[plate_half, 0.25]], centers=[[0.0, -0.25]], colors=[_PLATE_COLOR]),
        static=True,
    )
    marks = np.arange(-np.floor(plate_half), np.floor(plate_half) + 1.0)  # one per x_s
    rec.log(
        f"{base}/plate/marks",
        rr.LineStrips2D([[[m, -0.5], [m, 0.0]] for m in marks], colors=[(90, 90, 90)],
                        radii=[0.03], draw_order=5.0),
        static=True,
    )  # fmt: skip
    rec.send_columns(
        f"{base}/plate",
        indexes=time,
        columns=rr.Transform3D.columns(translation=np.c_[x_b, np.zeros((len(t), 2))]),
    )
    outer = half + 0.12  # a frame around the runs' ghost blocks, which lie inside it
    corners = np.array([[-outer, -0.12], [outer, -0.12], [outer, 2 * outer - 0.12],
                        [-outer, 2 * outer - 0.12]])  # fmt: skip
    outline = np.concatenate([corners, corners[:1]])  # closed
    rec.log(
        f"{base}/block",
        rr.LineStrips2D.from_fields(colors=[color], radii=[0.05], draw_order=20.0),
        static=True,
    )
    rec.send_columns(
        f"{base}/block",
        indexes=time,
        columns=rr.LineStrips2D.columns(
            strips=list(outline[None, :, :] + np.c_[x, np.zeros_like(x)][:, None, :])
        ).partition(np.ones(len(t), dtype=int)),
    )
    u = np.linspace(0.0, 1.0, SPRING_POINTS)
    zig = np.where((np.arange(SPRING_POINTS) % 2 == 1) & (u > 0.1) & (u < 0.9), 0.25, -0.25)
    zig[[0, -1]] = 0.0
    ends = x - half
    xs = anchor + np.outer(ends - anchor, u)
    ys = half + np.broadcast_to(zig, xs.shape)
    strips = np.stack([xs, ys], axis=-1)
    rec.log(
        f"{base}/spring", rr.LineStrips2D.from_fields(colors=[color], radii=[0.04]), static=True
    )
    rec.send_columns(
        f"{base}/spring",
        indexes=time,
        columns=rr.LineStrips2D.columns(strips=list(strips)).partition(np.ones(len(t), dtype=int)),
    )
