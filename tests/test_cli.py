"""The ``stickslip`` command line end to end: real engines, real files read back."""

from __future__ import annotations

import contextlib
import html
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner
from viewer import vulkan_env

from compare.cli import app
from compare.suite.report import ERROR_METRIC
from engines import REGISTRY

#: The two fastest engine variants (both run a 20 ms scenario in well under a second).
ENGINES = [n for n in ("pymunk", "mujoco-joint") if n in REGISTRY and REGISTRY[n].available()]

#: Two short scenarios (stick-slip over 2 surface periods = 48 ms, resonant locking over
#: 3 = 29 ms), one profile, two modes and two steps: 2 x 2 x 2 runs per engine.
SUITE = """
name = "cli-test"
[defaults]
dt = [1e-4, 5e-5]
frictions = ["switch", "kinetic"]
profiles = ["tuned"]

[[scenario]]
name = "stick-slip"
alpha = 3.0
Omega = 0.4
eta = 0.6666666666666666
periods = 2

[[scenario]]
name = "locking"
alpha = 5.0
Omega = 1.0
eta = 0.6666666666666666
periods = 3
"""
RUNS = 2 * 2 * 2 * len(ENGINES)
PAPER_FIGURES = ("Fig. 3", "Fig. 4", "Fig. 6", "Fig. 7", "Fig. 8")


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("suite") / "suite.toml"
    path.write_text(SUITE)
    return path


@pytest.fixture(scope="module")
def finished(suite_file: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One real suite run through the CLI, shared by the read-back tests."""
    out = tmp_path_factory.mktemp("run") / "out"
    result = CliRunner().invoke(
        app, ["suite", "--suite", str(suite_file), "--engines", ",".join(ENGINES), "--out",
              str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return out, result.stdout


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_suite_writes_the_results_table(finished: tuple[Path, str]) -> None:
    out, _ = finished
    rows = pd.read_parquet(out / "results.parquet")
    assert len(rows) == RUNS
    assert set(rows["variant"]) == set(ENGINES)
    assert set(rows["scenario"]) == {"stick-slip", "locking"}
    assert set(rows["status"]) == {"ok"}
    assert rows[ERROR_METRIC].notna().all()
    assert {"engine", "version", "wall_time", "friction", "profile", "dt", "message"} <= set(rows)


def test_suite_writes_report_and_recordings(finished: tuple[Path, str]) -> None:
    out, stdout = finished
    page = (out / "report.html").read_text()
    # 5 paper figures, cost against accuracy, per scenario (overlay, error vs dt)
    assert page.count("data:image/png;base64,") == len(PAPER_FIGURES) + 1 + 2 * 2
    for title in PAPER_FIGURES:
        assert title in page
    assert "stick-slip: error vs dt" in page
    assert "locking: each engine&#x27;s headline run on the reference" in page
    assert "<script src" not in page and 'src="http' not in page  # self-contained
    # what each engine can represent, from its Capabilities (emulations named as such)
    assert "Engines: what each can represent" in page
    for name in ENGINES:
        notes = REGISTRY[name].capabilities.notes
        assert html.escape(notes.split("'")[0]) in page  # up to the first quote (escaped)
    for name in ("stick-slip", "locking"):
        assert (out / f"{name}.rrd").stat().st_size > 0
    words = " ".join(stdout.split())  # the verdict table's title wraps at the terminal width
    assert "with the paper's law?" in words and all(e in stdout for e in ENGINES)


def test_compare_runs_one_scenario(tmp_path: Path) -> None:
    code, _, stderr = invoke(
        "compare", "--alpha", "3", "--omega", "0.4", "--eta", "0.6666666666666666",
        "--periods", "1", "--dt", "1e-4", "--engines", ENGINES[0], "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 0, stderr
    rows = pd.read_parquet(tmp_path / "results.parquet")
    n_modes = len(REGISTRY[ENGINES[0]].capabilities.friction_modes)
    assert len(rows) == n_modes * 2  # every mode x both profiles at the one dt
    assert (rows["alpha"] == 3.0).all() and (rows["scenario"] == "compare").all()
    assert (tmp_path / "compare.rrd").exists() and (tmp_path / "report.html").exists()


def test_solve_prints_events_and_writes_figure(tmp_path: Path) -> None:
    code, stdout, stderr = invoke(
        "solve", "--alpha", "3", "--omega", "0.4", "--eta", "0.6666666666666666", "--out",
        str(tmp_path),
    )  # fmt: skip
    assert code == 0, stderr
    assert "region 3" in stdout and "slip" in stdout and "stick" in stdout
    assert (tmp_path / "reference.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "reference.rrd").stat().st_size > 0


# --- bad input: one line on stderr, exit 2, nothing overwritten -------------------------------


def assert_bad_input(code: int, stderr: str, *parts: str) -> None:
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("stickslip: error: ")
    for part in parts:
        assert part in lines[0]


def test_malformed_suite(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SUITE.replace("alpha = 3.0", "alpha = -3.0"))
    code, _, stderr = invoke("suite", "--suite", str(bad), "--out", str(tmp_path / "o"))
    assert_bad_input(code, stderr, str(bad), "'stick-slip'", "alpha")
    assert not (tmp_path / "o").exists()


def test_unknown_engine(suite_file: Path, tmp_path: Path) -> None:
    code, _, stderr = invoke(
        "suite", "--suite", str(suite_file), "--engines", "bullet", "--out", str(tmp_path / "o")
    )
    assert_bad_input(code, stderr, "--engines: engine must be one of")


def test_unwritable_output_directory(suite_file: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code, _, stderr = invoke("suite", "--suite", str(suite_file), "--out", str(blocker / "o"))
    assert_bad_input(code, stderr, "not writable")


def test_existing_recording_is_not_overwritten(suite_file: Path, tmp_path: Path) -> None:
    (tmp_path / "locking.rrd").write_bytes(b"precious")
    code, _, stderr = invoke("suite", "--suite", str(suite_file), "--out", str(tmp_path))
    assert_bad_input(code, stderr, "locking.rrd already exists")
    assert (tmp_path / "locking.rrd").read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["locking.rrd"]


def test_bad_threshold_file(suite_file: Path, tmp_path: Path) -> None:
    bad = tmp_path / "t.toml"
    bad.write_text("[[check]]\nmetric = 3\n")
    code, _, stderr = invoke(
        "suite", "--suite", str(suite_file), "--fail-on", str(bad), "--out", str(tmp_path / "o")
    )
    assert_bad_input(code, stderr, str(bad), "'metric'")
    assert not (tmp_path / "o").exists()


def test_compare_rejects_out_of_range_parameters(tmp_path: Path) -> None:
    code, _, stderr = invoke(
        "compare", "--alpha", "3", "--omega", "0.4", "--eta", "1.5", "--out", str(tmp_path / "o")
    )
    assert_bad_input(code, stderr, "eta", "1.5")
    assert not (tmp_path / "o").exists()


def test_solve_does_not_overwrite(tmp_path: Path) -> None:
    (tmp_path / "reference.png").write_bytes(b"mine")
    code, _, stderr = invoke(
        "solve", "--alpha", "3", "--omega", "0.4", "--eta", "0.5", "--out", str(tmp_path)
    )
    assert_bad_input(code, stderr, "reference.png already exists")
    assert (tmp_path / "reference.png").read_bytes() == b"mine"


#: What each command's --help must say: every quantity with its unit, defaults explained.
HELP = {
    "compare": (
        "Plate amplitude A [m]", "alpha = A / x_s", "Plate frequency f [Hz]",
        "Omega = 2 pi f / omega", "Kinetic friction coefficient mu_k", "Block mass m [kg]",
        "(default: the paper's wiper blade, 4.7e-4 kg)", "Spring stiffness k [N/m]",
        "(default: the paper's wiper blade, 200 N/m)", "Normal load P besides the weight",
        "[N] (default: the paper's wiper blade, 0.7 N)", "Engine step [s]",
        "Initial position [x_s]", "Initial velocity [x_s omega", "[plate periods",
        "but drake-continuous", "--force",
    ),
    "solve": ("Plate amplitude A [m]", "Plate frequency f [Hz]", "Block mass m [kg]", "--force"),
    "sweep": (
        "Engine step [s]", "Grid of alpha = A / x_s [x_s]", "[surface periods]",
        "every cell is the paper's wiper blade", "(default: tuned)", "--force",
    ),
    "suite": ("Suite TOML file (default: the shipped suite)", "thresholds.example.toml"),
}  # fmt: skip


@pytest.mark.parametrize("command", sorted(HELP))
def test_help_gives_every_unit_and_default(command: str) -> None:
    """Units in brackets are text, not markup: "[s]" and "[x_s]" stay in --help."""
    code, out, _ = invoke(command, "--help")
    assert code == 0
    flat = " ".join(out.split())
    for text in HELP[command]:
        assert text in flat, (command, text)


def test_command_list_keeps_whole_sentences() -> None:
    """At 80 columns no command of the list is cut mid-sentence ("... on Dask: the...")."""
    result = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "80"})
    lines = {line.split()[0]: line for line in result.stdout.splitlines() if line[:2] == "  "}
    for command in ("compare", "solve", "sweep"):
        assert not lines[command].endswith("..."), lines[command]
        assert lines[command].endswith("."), lines[command]


def test_view_missing_recording(tmp_path: Path) -> None:
    code, _, stderr = invoke("view", str(tmp_path / "none.rrd"))
    assert_bad_input(code, stderr, "does not exist")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> set[str]:
    """The local addresses that listen on TCP ``port``, as the kernel writes them in
    /proc/net/tcp and tcp6 (hex: 127.0.0.1 is 0100007F, 0.0.0.0 is 00000000)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                found.add(address)
    return found


@contextlib.contextmanager
def x_display() -> Iterator[str]:
    """A private Xvfb display (Debian's xvfb; Composite on, for the viewer's window)."""
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", "1", "-nolisten", "tcp", "-extension",
                             "Composite"], stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert xvfb.stdout is not None
        yield f":{xvfb.stdout.readline().strip()}"
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=30)


def test_view_serves_the_recording_on_this_host_only(tmp_path: Path) -> None:
    """The native viewer's gRPC server listens on 127.0.0.1 only (before: rerun's default,
    0.0.0.0, open to the network), in a real window under Xvfb."""
    code, _, stderr = invoke("solve", "--alpha", "3", "--omega", "0.5", "--eta", "0.5",
                             "--out", str(tmp_path))  # fmt: skip
    assert code == 0, stderr
    grpc = _free_port()
    with x_display() as display:
        env = {**os.environ, **vulkan_env(), "DISPLAY": display, "WGPU_BACKEND": "vulkan"}
        window = subprocess.Popen(
            [sys.executable, "-c", "from compare.cli import app; app()", "view",
             str(tmp_path / "reference.rrd"), "--grpc-port", str(grpc)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
            start_new_session=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 60
            while not _listening(grpc) and time.monotonic() < deadline:
                assert window.poll() is None, "the viewer exited before it listened"
                time.sleep(0.2)
            assert _listening(grpc) == {"0100007F"}
        finally:
            os.killpg(window.pid, signal.SIGTERM)
            window.wait(timeout=30)


def test_view_web_serves_on_localhost_and_says_what_to_forward(tmp_path: Path) -> None:
    """``view --web`` serves the web viewer on 127.0.0.1 and prints the two ports a remote
    user forwards (the HTTP page, and the gRPC stream it reads the recording from)."""
    code, _, stderr = invoke("solve", "--alpha", "3", "--omega", "0.5", "--eta", "0.5",
                             "--out", str(tmp_path))  # fmt: skip
    assert code == 0, stderr
    web, grpc = _free_port(), _free_port()
    viewer = subprocess.Popen(
        [sys.executable, "-c", "from compare.cli import app; app()", "view",
         str(tmp_path / "reference.rrd"), "--web", "--web-port", str(web),
         "--grpc-port", str(grpc)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        deadline, status = time.monotonic() + 60, None
        while status is None and time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2) as page:
                    status = page.status
            except OSError:
                time.sleep(0.3)
        assert status == 200
    finally:
        os.killpg(viewer.pid, signal.SIGINT)
        out, _ = viewer.communicate(timeout=30)
    assert f"ssh -L {web}:127.0.0.1:{web} -L {grpc}:127.0.0.1:{grpc}" in out
    assert f"http://localhost:{web}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy" in out


# --- --fail-on ---------------------------------------------------------------------------


def test_fail_on_exceeded_threshold_exits_1(suite_file: Path, tmp_path: Path) -> None:
    # No engine follows a stick-slip cycle to 1e-12 x_s at dt >= 5e-5 s (event timing is
    # first order in dt), so that bound must break; 1e3 x_s is far beyond any run that
    # completes. (Holding a resonant stick, pymunk is exact to ~1e-15 x_s: hence the filter.)
    strict = tmp_path / "strict.toml"
    strict.write_text(
        f'[[check]]\nmetric = "{ERROR_METRIC}"\nmax = 1e-12\nscenarios = ["stick-slip"]\n'
        f'[[check]]\nmetric = "{ERROR_METRIC}"\nmax = 1e3\n'
    )
    code, _, stderr = invoke(
        "suite", "--suite", str(suite_file), "--engines", ENGINES[0], "--fail-on", str(strict),
        "--out", str(tmp_path / "o"),
    )  # fmt: skip
    assert code == 1
    exceeded = [line for line in stderr.splitlines() if line.startswith("threshold exceeded")]
    assert len(exceeded) == 2 * 2  # every stick-slip run of ENGINES[0] breaks the bound
    assert all("<= 1e-12" in line for line in exceeded)
    assert (tmp_path / "o" / "report.html").exists()  # the outputs are complete anyway


@pytest.mark.slow
def test_sigint_keeps_finished_rows(tmp_path: Path) -> None:
    """Ctrl-C on a real ``stickslip suite`` process: exit 130, finished rows readable."""
    # 40 surface periods make each run ~20x longer than in SUITE, so the remaining runs
    # take many seconds after the first row: the signal lands mid-suite.
    long_suite = tmp_path / "long.toml"
    long_suite.write_text(SUITE.replace("periods = 2", "periods = 40"))
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from compare.cli import app; app()", "suite", "--suite",
         str(long_suite), "--engines", ",".join(ENGINES), "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    results = out / "results.parquet"
    deadline = time.monotonic() + 120  # start-up (imports, JIT) takes seconds, not minutes
    while not results.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert results.exists(), "no row was written"
    os.kill(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    rows = pd.read_parquet(results)
    assert 1 <= len(rows) < RUNS
    assert f"interrupted; {len(rows)} finished rows kept" in stderr
    assert not (out / "report.html").exists()
    assert not list(out.glob(".*.tmp"))
