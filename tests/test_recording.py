"""The rerun recording, read back from the file with rerun's own reader."""

from __future__ import annotations

import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

import engines
from compare.events import extract_events
from compare.suite.recording import MAX_FRAMES, REFERENCE, source_label, write_recording
from reference import PHASE_NAMES, RunInfo, Scenario, Trajectory, solve

SCENARIO = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)  # stick-slip with reversals
DT = SCENARIO.period_n / 2000
T_END = 2 * SCENARIO.period_b
#: sim_time is a duration in integer nanoseconds: rerun truncates float seconds to them.
TIME_TOL = 1e-9


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Trajectory, list[Trajectory]]:
    sol = solve(SCENARIO, T_END)
    reference = sol.sample(np.linspace(0.0, T_END, 2 * round(T_END / DT) + 1))
    run = engines.get("pymunk").simulate(SCENARIO, t_end=T_END, dt=DT)
    failed = Trajectory.failed(SCENARIO, "diverged", run=RunInfo(variant="broken", dt=DT))
    path = tmp_path_factory.mktemp("rec") / "case.rrd"
    assert write_recording(path, "case", reference, sol.events, [run, failed]) == path
    return path, reference, [run, failed]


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


def test_series_come_back_sample_for_sample(scene) -> None:
    path, reference, (run, _) = scene
    data = _columns(path)
    label = source_label(run)
    s = SCENARIO
    for source, traj in ((REFERENCE, reference), (label, run)):
        t, vals = _temporal(data[f"/{source}/x"], "Scalars:scalars")
        assert len(t) == len(traj)
        np.testing.assert_allclose(t, traj.t, rtol=0, atol=TIME_TOL)
        # Written as float64 and scaled by x_s: back to rounding.
        np.testing.assert_allclose([v[0] for v in vals], traj.x / s.x_s, rtol=1e-15)
        for key in ("x_b", "x_rel", "v_rel", "friction"):
            assert len(_temporal(data[f"/{source}/{key}"], "Scalars:scalars")[0]) == len(traj)
    t, err = _temporal(data[f"/{label}/err_x"], "Scalars:scalars")
    expected = (run.x - np.interp(run.t, reference.t, reference.x)) / s.x_s
    np.testing.assert_allclose([v[0] for v in err], expected, rtol=1e-12, atol=1e-15)


def test_phases_events_and_log(scene) -> None:
    path, reference, (run, broken) = scene
    data = _columns(path)
    label = source_label(run)
    events = solve(SCENARIO, T_END).events  # the exact events mark the reference
    t, states = _temporal(data[f"/{REFERENCE}/phase"], "StateChange:state")
    assert reference.phase is not None
    codes = reference.phase[np.r_[0, np.flatnonzero(np.diff(reference.phase)) + 1]]
    assert len(states) == len(events) + 1  # one lane entry per phase
    assert [s[0] for s in states] == [PHASE_NAMES[int(c)] for c in codes]
    for kind in ("slip", "stick", "reversal"):
        t, _ = _temporal(data[f"/{REFERENCE}/events/{kind}"], "Scalars:scalars")
        np.testing.assert_allclose(t, [e.t for e in events if e.kind == kind], atol=TIME_TOL)
    _, lines = _temporal(data[f"/{label}/log"], "TextLog:text")
    assert len(lines) >= len(extract_events(run))
    assert source_label(broken) == f"broken_{DT:g}".replace(".", "_")  # no empty fields
    _, failed = _temporal(data[f"/{source_label(broken)}/log"], "TextLog:text")
    assert failed == [["run failed: diverged"]]


def test_scene_is_downsampled_and_blueprint_present(scene) -> None:
    path, reference, _ = scene
    data = _columns(path)
    t, centers = _temporal(data[f"/{REFERENCE}/scene/block"], "Boxes2D:centers")
    assert len(t) == min(MAX_FRAMES, len(reference))
    k = np.unique(np.linspace(0, len(reference) - 1, len(t)).astype(int))
    np.testing.assert_allclose([c[0][0] for c in centers], reference.x[k] / SCENARIO.x_s)
    _, strips = _temporal(data[f"/{REFERENCE}/scene/spring"], "LineStrips2D:strips")
    assert len(strips) == len(t)
    assert len(RrdReader(path).blueprints()) == 1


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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: Chunks keep streaming into the viewer after `open` returns; 4 s drew every plot of this
#: recording under Mesa's llvmpipe on the 2-core machine (1.5 s did not).
SETTLE_S = 4.0


@pytest.mark.slow
@pytest.mark.skipif(
    not list(Path("/usr/share/vulkan/icd.d").glob("lvp_icd*.json")),
    reason="no Vulkan driver: install Debian's mesa-vulkan-drivers (lavapipe)",
)
def test_headless_viewer_renders_every_view(scene, tmp_path: Path) -> None:
    from rerun.experimental import ViewerClient

    path = scene[0]
    viewer = ViewerClient.spawn(headless=True, port=_free_port(), hide_welcome_screen=True)
    try:
        viewer.open(str(path))
        deadline = time.monotonic() + 60
        while viewer.get_state().loading and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(SETTLE_S)
        png = viewer.take_screenshot(max_size=1600)
        state = viewer.get_state()
    finally:
        viewer.quit()
    (tmp_path / "viewer.png").write_bytes(png)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    # 3 columns (reference, the run, the failed run's log-only column) + the scenario.
    assert len(state.views) == 7 + 8 + 8 + 1
    assert [(v.name, v.reports) for v in state.views if v.reports] == []


def test_long_series_keep_their_envelope(tmp_path: Path) -> None:
    """A series longer than MAX_CURVE_POINTS is written as its min-max envelope: at most
    that many points, its first and last sample, and the extreme of every stretch of
    samples -- the global extremes in particular -- at their own times."""
    from compare.suite.recording import MAX_CURVE_POINTS

    s = Scenario.wiper()
    sol = solve(s, s.period_b)
    t = np.linspace(0.0, s.period_b, 3 * MAX_CURVE_POINTS + 7)
    reference = sol.sample(t)
    path = write_recording(tmp_path / "long.rrd", "long", reference, sol.events, [])
    got_t, vals = _temporal(_columns(path)[f"/{REFERENCE}/x"], "Scalars:scalars")
    x = np.array([v[0] for v in vals])
    assert len(got_t) <= MAX_CURVE_POINTS
    assert got_t[0] == 0.0 and abs(got_t[-1] - t[-1]) <= TIME_TOL
    assert np.all(np.diff(got_t) > 0)
    xs = reference.x / s.x_s
    assert x.max() == xs.max() and x.min() == xs.min()
    # every recorded point is a sample of the series, at its own time (to rerun's 1 ns)
    idx = np.searchsorted(t, got_t - TIME_TOL)
    np.testing.assert_allclose(got_t, t[idx], rtol=0, atol=TIME_TOL)
    np.testing.assert_array_equal(x, xs[idx])
    # the extremes of every stretch of consecutive samples the docstring names are kept
    size = -(-len(t) // ((MAX_CURVE_POINTS - 2) // 2))
    stretches = [xs[k : k + size] for k in range(0, len(t), size)]
    assert np.all(np.isin([seg.max() for seg in stretches], x))
    assert np.all(np.isin([seg.min() for seg in stretches], x))
    # phases come from every sample: one lane entry per phase of the exact solution
    states = _temporal(_columns(path)[f"/{REFERENCE}/phase"], "StateChange:state")[0]
    assert len(states) == len(sol.phases)
