"""The rerun recording, read back from the file with rerun's own reader."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from blueprint_reading import Blueprint
from rerun.chunk import RrdReader
from rerun.components import MarkerShape
from viewer import is_blank, screenshot

import engines
from compare.engine_runs import EngineRun
from compare.events import extract_events
from compare.suite.recording import (
    HEADLINE_FRAMES,
    HEADLINE_POINTS,
    OTHER_POINTS,
    REFERENCE,
    REFERENCE_TITLE,
    Recording,
    entity_root,
    write_recording,
)
from reference import PHASE_NAMES, RunInfo, Scenario, Trajectory, solve

SCENARIO = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)  # stick-slip with reversals
DT = SCENARIO.period_n / 2000
T_END = 2 * SCENARIO.period_b
#: sim_time is a duration in integer nanoseconds: rerun truncates float seconds to them.
TIME_TOL = 1e-9
#: The runs of the fixture: pymunk's headline run (its tuned switch), a run that is not
#: headline (kinetic), and a failed run of another variant.
HEADLINE = EngineRun("pymunk", "switch", "tuned", DT)
OTHER = EngineRun("pymunk", "kinetic", "tuned", DT)
BROKEN = EngineRun("broken", "switch", "tuned", DT)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Trajectory, list[Trajectory]]:
    sol = solve(SCENARIO, T_END)
    reference = sol.sample(np.linspace(0.0, T_END, 2 * round(T_END / DT) + 1))
    pymunk = engines.get("pymunk")
    runs = [
        pymunk.simulate(SCENARIO, t_end=T_END, dt=DT, friction=f) for f in ("switch", "kinetic")
    ]
    info = RunInfo(variant="broken", friction="switch", profile="tuned", dt=DT)
    failed = Trajectory.failed(SCENARIO, "diverged", run=info)
    path = tmp_path_factory.mktemp("rec") / "case.rrd"
    assert write_recording(path, "case", reference, sol.events, [*runs, failed]) == path
    return path, reference, [*runs, failed]


def _columns(path: Path) -> dict[str, list[pa.RecordBatch]]:
    out: dict[str, list[pa.RecordBatch]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def _temporal(batches: list[pa.RecordBatch], component: str) -> tuple[np.ndarray, list]:
    """(sim_time [s], values) of ``component`` over an entity's temporal chunks."""
    times, values = [], []
    for b in batches:
        if "sim_time" in b.schema.names and component in b.schema.names:
            times.append(b.column("sim_time").cast(pa.int64()).to_numpy() * 1e-9)
            values += b.column(component).to_pylist()
    t = np.concatenate(times) if times else np.empty(0)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def _values(batches: list[pa.RecordBatch]) -> tuple[np.ndarray, np.ndarray]:
    t, vals = _temporal(batches, "Scalars:scalars")
    return t, np.array([v[0] for v in vals])


def _static(batches: list[pa.RecordBatch], component: str) -> list:
    return [v for b in batches if component in b.schema.names and "sim_time" not in
            b.schema.names for v in b.column(component).to_pylist()]  # fmt: skip


def _assert_envelope(t, values, t_all, all_values, budget) -> None:
    """``(t, values)`` is at most ``budget`` samples of the series, each at its own time,
    with its first and last sample and its global extremes."""
    assert len(t) <= budget
    idx = np.searchsorted(t_all, t - TIME_TOL)
    np.testing.assert_allclose(t, t_all[idx], rtol=0, atol=TIME_TOL)
    # Written as float64 after scaling by x_s (or F_s, x_s omega): back to rounding.
    np.testing.assert_allclose(values, all_values[idx], rtol=1e-12, atol=1e-15)
    assert idx[0] == 0 and idx[-1] == len(t_all) - 1
    assert values.max() == pytest.approx(all_values.max(), rel=1e-12)
    assert values.min() == pytest.approx(all_values.min(), rel=1e-12)


def test_series_are_the_samples_envelope_at_their_budget(scene) -> None:
    """The reference and the headline run keep HEADLINE_POINTS per series, another run
    OTHER_POINTS; every kept point is a sample at its own time, extremes included."""
    path, reference, (headline, other, _) = scene
    data = _columns(path)
    s = SCENARIO
    assert len(reference) > HEADLINE_POINTS and len(other) > OTHER_POINTS  # really thinned
    units = {"x": s.x_s, "v_rel": s.x_s * s.omega_n, "friction": s.F_s}
    for root, traj, budget in ((REFERENCE, reference, HEADLINE_POINTS),
                               (entity_root(HEADLINE), headline, HEADLINE_POINTS),
                               (entity_root(OTHER), other, OTHER_POINTS)):  # fmt: skip
        for key, unit in units.items():
            t, v = _values(data[f"/{root}/{key}"])
            _assert_envelope(t, v, traj.t, getattr(traj, key) / unit, budget)
            size = -(-len(traj) // ((budget - 2) // 2))  # samples per stretch (module doc)
            assert len(t) >= -(-len(traj) // size)  # at least one point per stretch
    t, v = _values(data[f"/{REFERENCE}/x_b"])
    _assert_envelope(t, v, reference.t, reference.x_b / s.x_s, HEADLINE_POINTS)
    for run, traj, budget in ((HEADLINE, headline, HEADLINE_POINTS),
                              (OTHER, other, OTHER_POINTS)):  # fmt: skip
        t, err = _values(data[f"/{entity_root(run)}/err_x"])
        expected = (traj.x - np.interp(traj.t, reference.t, reference.x)) / s.x_s
        _assert_envelope(t, err, traj.t, expected, budget)
    # the reference's own error is its zero line, so the error plot names it too
    assert np.array_equal(_values(data[f"/{REFERENCE}/err_x"])[1], [0.0, 0.0])


def test_every_series_is_named_for_people(scene) -> None:
    path, _, _ = scene
    data = _columns(path)
    names = {e: _static(b, "SeriesLines:names") for e, b in data.items() if e.endswith("/x")}
    assert names[f"/{REFERENCE}/x"] == [[REFERENCE_TITLE]]
    assert names[f"/{entity_root(HEADLINE)}/x"] == [["pymunk · switch · tuned · 4.82e-6 s"]]
    assert _static(data[f"/{REFERENCE}/x_b"], "SeriesLines:names") == [["plate x_b"]]


def test_phases_events_and_log(scene) -> None:
    path, reference, (run, _, _) = scene
    data = _columns(path)
    label = entity_root(HEADLINE)
    events = solve(SCENARIO, T_END).events  # the exact events mark the reference
    t, states = _temporal(data[f"/{REFERENCE}/phase"], "StateChange:state")
    assert reference.phase is not None
    codes = reference.phase[np.r_[0, np.flatnonzero(np.diff(reference.phase)) + 1]]
    assert len(states) == len(events) + 1  # one lane entry per phase
    assert [s[0] for s in states] == [PHASE_NAMES[int(c)] for c in codes]
    t, markers = _temporal(data[f"/{REFERENCE}/events"], "SeriesPoints:markers")
    np.testing.assert_allclose(t, [e.t for e in events], atol=TIME_TOL)
    shape = {"slip": MarkerShape.Up, "stick": MarkerShape.Circle, "reversal": MarkerShape.Diamond}
    assert [m[0] for m in markers] == [shape[e.kind].value for e in events]
    _, lines = _temporal(data[f"/{label}/log"], "TextLog:text")
    assert len(lines) >= len(extract_events(run))
    assert all(line[0].startswith(HEADLINE.title + ": ") for line in lines)
    # a run that is not headline: one line counting its matched, missed, spurious events
    _, counted = _temporal(data[f"/{entity_root(OTHER)}/log"], "TextLog:text")
    assert len(counted) == 1 and counted[0][0].startswith(f"{OTHER.title}: ")
    assert "events matched" in counted[0][0] and "missed" in counted[0][0]
    _, failed = _temporal(data[f"/{entity_root(BROKEN)}/log"], "TextLog:text")
    assert failed == [[f"{BROKEN.title}: run failed: diverged"]]


def test_scene_frames_and_ghosts(scene) -> None:
    """The reference's scene: HEADLINE_FRAMES frames of its block outline, spring and plate
    (moved by a transform); the headline run's ghost block as many; no scene for others."""
    path, reference, (headline, _, _) = scene
    data = _columns(path)
    s = SCENARIO
    f32 = 1e-6  # scene positions are float32 (rerun's Vec2D, Translation3D): ~1e-7 of ~4 x_s
    frames = min(HEADLINE_FRAMES, len(reference))
    k = np.unique(np.linspace(0, len(reference) - 1, frames).astype(int))
    t, strips = _temporal(data[f"/{REFERENCE}/scene/block"], "LineStrips2D:strips")
    assert len(t) == len(k)
    centres = [np.mean(np.array(strip[0])[:-1, 0]) for strip in strips]  # closed outline
    np.testing.assert_allclose(centres, reference.x[k] / s.x_s, rtol=0, atol=f32)
    t, moves = _temporal(data[f"/{REFERENCE}/scene/plate"], "Transform3D:translation")
    np.testing.assert_allclose([m[0][0] for m in moves], reference.x_b[k] / s.x_s, rtol=0, atol=f32)
    assert len(_temporal(data[f"/{REFERENCE}/scene/spring"], "LineStrips2D:strips")[0]) == len(k)
    t, centers = _temporal(data[f"/{entity_root(HEADLINE)}/scene/block"], "Boxes2D:centers")
    j = np.unique(
        np.linspace(0, len(headline) - 1, min(HEADLINE_FRAMES, len(headline))).astype(int)
    )
    np.testing.assert_allclose([c[0][0] for c in centers], headline.x[j] / s.x_s, rtol=0, atol=f32)
    assert not any(e.startswith(f"/{entity_root(OTHER)}/scene") for e in data)


def test_blueprint_opens_readable(scene) -> None:
    """On open: at most 12 views; every plot that shows an engine shows the reference; the
    first tab holds the reference and the headline run; every run is in some tab."""
    blueprint = Blueprint.read(scene[0])
    shown = blueprint.views(shown_only=True)
    assert len(shown) <= 12
    for view in shown:
        if view.kind in ("TimeSeries", "StateTimeline", "TextLog", "2D"):
            if any("/engines/" in q for q in view.contents):
                assert any(q.startswith(f"/{REFERENCE}/") for q in view.contents), view
    roots = {q.split("/")[2] for v in shown for q in v.contents if q.startswith("/engines/")}
    # each variant's headline run (the failed one is its variant's only run, so its headline)
    assert roots == {entity_root(run).split("/")[1] for run in (HEADLINE, BROKEN)}
    tabs = blueprint.tabs()
    assert [t.name for t in tabs] == ["reference and headline runs", "pymunk", "broken"]
    for run in (HEADLINE, OTHER, BROKEN):
        reached = [t.name for t in tabs for v in blueprint.views_of(t.path)
                   if f"/{entity_root(run)}/log" in v.contents]  # fmt: skip
        assert reached, run
    # each tab is the same readable page: 5 plots on the left, scene, log and scenario
    for tab in tabs:
        kinds = [v.kind for v in blueprint.views_of(tab.path)]
        assert kinds.count("TimeSeries") == 4 and len(kinds) == 8


def test_recording_streams_and_leaves_nothing_when_interrupted(tmp_path: Path) -> None:
    """`Recording` logs runs as they come; an exception inside leaves no file behind."""
    sol = solve(SCENARIO, T_END)
    reference = sol.sample(np.linspace(0.0, T_END, 500))
    path = tmp_path / "cut.rrd"
    with pytest.raises(KeyboardInterrupt), Recording(path, "cut", reference, sol.events,
                                                     [HEADLINE]):  # fmt: skip
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="planned must name each run once"):
        Recording(path, "twice", reference, sol.events, [HEADLINE, HEADLINE])


def test_rrd_verify_passes(scene) -> None:
    path = scene[0]
    rerun = shutil.which("rerun")
    assert rerun, "the rerun CLI ships with rerun-sdk"
    done = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stderr


def test_refuses_to_overwrite(scene) -> None:
    path, reference, _ = scene
    before = path.read_bytes()
    with pytest.raises(ValueError, match=str(path)):
        write_recording(path, "case", reference, [], [])
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no partial file


@pytest.mark.slow
def test_real_viewer_draws_the_default_layout(scene, tmp_path: Path) -> None:
    """The real rerun viewer (headless, on Mesa's software Vulkan) opens the recording: it
    lays out the first tab's eight views and all others' without a single error report,
    and the picture is drawn (not black). The PNG is kept in the test's tmp directory."""
    shot = screenshot(scene[0], tmp_path / "viewer.png")
    assert not is_blank(shot.png)
    assert shot.reports == []
    expected = Blueprint.read(scene[0]).views(shown_only=False)
    assert sorted(v.name for v in shot.views) == sorted(v.name for v in expected)


def test_long_series_keep_their_envelope(tmp_path: Path) -> None:
    """A reference series longer than HEADLINE_POINTS is written as its min-max envelope:
    at most that many points, its first and last sample, and the extreme of every stretch
    of samples -- the global extremes in particular -- at their own times."""
    s = Scenario.wiper()
    sol = solve(s, s.period_b)
    t = np.linspace(0.0, s.period_b, 3 * HEADLINE_POINTS + 7)
    reference = sol.sample(t)
    path = write_recording(tmp_path / "long.rrd", "long", reference, sol.events, [])
    got_t, vals = _temporal(_columns(path)[f"/{REFERENCE}/x"], "Scalars:scalars")
    x = np.array([v[0] for v in vals])
    assert len(got_t) <= HEADLINE_POINTS
    assert got_t[0] == 0.0 and abs(got_t[-1] - t[-1]) <= TIME_TOL
    assert np.all(np.diff(got_t) > 0)
    xs = reference.x / s.x_s
    assert x.max() == xs.max() and x.min() == xs.min()
    # every recorded point is a sample of the series, at its own time (to rerun's 1 ns)
    idx = np.searchsorted(t, got_t - TIME_TOL)
    np.testing.assert_allclose(got_t, t[idx], rtol=0, atol=TIME_TOL)
    np.testing.assert_array_equal(x, xs[idx])
    # the extremes of every stretch of consecutive samples the docstring names are kept
    size = -(-len(t) // ((HEADLINE_POINTS - 2) // 2))
    stretches = [xs[k : k + size] for k in range(0, len(t), size)]
    assert np.all(np.isin([seg.max() for seg in stretches], x))
    assert np.all(np.isin([seg.min() for seg in stretches], x))
    # phases come from every sample: one lane entry per phase of the exact solution
    states = _temporal(_columns(path)[f"/{REFERENCE}/phase"], "StateChange:state")[0]
    assert len(states) == len(sol.phases)
