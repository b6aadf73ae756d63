"""A hostile user's inputs, through the real command line on real engines and real files:
each is one line on stderr naming the flag (or file, scenario, field), what it expects and
what it got, with exit status 2 -- never a traceback, never another status -- or, for what
the user could not have known (an engine that goes unstable, a reference that fails), a
failed row while the rest goes on."""

from __future__ import annotations

import functools
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from compare.atlas.cells import Axis, reference_rows
from compare.atlas.sweep import Sweep
from compare.cli import app
from compare.cost import LIMIT_SECONDS, REFERENCE_CELL_SECONDS, sweep_cost
from compare.event_located import integrate
from compare.suite.suite_file import MAX_MAGNITUDE, MAX_NAME_LENGTH, load_suite
from engines import REGISTRY
from reference import Scenario, solve

GROUPS = {"--alpha": "3", "--omega": "0.4", "--eta": repr(2 / 3)}
#: A cheap compare: pymunk (the fastest engine) for 4.8 ms at dt = 1e-4, 6 runs of 48 steps.
CHEAP = ["--engines", "pymunk", "--periods", "0.2", "--dt", "1e-4", "--workers", "1"]


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def one_line(code: int, stderr: str) -> str:
    """The single stderr line of a bad-input exit (status 2)."""
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, stderr)
    assert lines[0].startswith("stickslip: error: ")
    return lines[0]


def flags(base: dict[str, str], **changes: str | None) -> list[str]:
    """``base`` as command-line flags, with ``changes`` (flag names without ``--``,
    underscores for dashes; None drops one)."""
    merged = {**base, **{f"--{k.replace('_', '-')}": v for k, v in changes.items()}}
    return [part for flag, value in merged.items() if value is not None
            for part in (flag, value)]  # fmt: skip


def suite_text(**scenario: object) -> str:
    """A one-scenario suite on pymunk (switch, tuned, dt = 1e-4, 1 surface period)."""
    fields = {"name": "s", "alpha": 3.0, "Omega": 0.4, "eta": 2 / 3, "periods": 1, **scenario}
    body = "\n".join(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"'
                     for k, v in fields.items())  # fmt: skip
    return (
        textwrap.dedent(
            """\
        [defaults]
        dt = [1e-4]
        engines = ["pymunk"]
        frictions = ["switch"]
        profiles = ["tuned"]

        [[scenario]]
        """
        )
        + body
        + "\n"
    )


# --- 1. magnitudes where the numbers stop meaning anything ---------------------------------


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        # before: the solver's RuntimeError "slide end not found after 200000 certified steps"
        ({"alpha": "1e308"}, "--alpha must give alpha = A / x_s <= 1e+06"),
        ({"x0": "1e308"}, "--x0 must be within +-1e+06 [x_s]"),
        ({"v0": "-1e7"}, "--v0 must be within +-1e+06 [x_s omega]"),
        ({"alpha": None, "amplitude": "1e4"}, "--amplitude must give alpha = A / x_s <= 1e+06"),
        # before: ValueError "t_end must be > t0" (a plate period of 1e-302 s)
        ({"omega": "1e300"}, "--omega must give Omega in [0.0001, 10000]"),
        ({"omega": "1e-5"}, "--omega must give Omega in [0.0001, 10000]"),
        ({"omega": None, "frequency": "1e9"}, "--frequency must give Omega in [0.0001, 10000]"),
        # before: OverflowError in horizon; ValueError "t_end must be > t0"
        ({"periods": "1e308"}, "--periods must be > 0 and <= 1e+06"),
        ({"periods": "1e-12"}, "--periods must give t_end = periods x T_b >= dt"),
        ({"periods": "3e4"}, "--periods must give at most 1e+07 steps of dt"),
        # before: "--amplitude must be finite, got inf" (the user gave --alpha)
        ({"mass": "1e308"}, "the normal force N = m g + P must be a finite number > 0 N"),
    ],
)
def test_solve_refuses_magnitudes_past_the_bounds(changes: dict[str, str], expected: str) -> None:
    code, _, stderr = invoke("solve", *flags(GROUPS, **changes))
    line = one_line(code, stderr)
    assert expected in line and "got" in line, line


def test_compare_refuses_them_before_writing(tmp_path: Path) -> None:
    out = tmp_path / "o"
    for changes in ({"periods": "1e308"}, {"x0": "1e300"}, {"omega": "1e300"}):
        code, _, stderr = invoke("compare", *flags(GROUPS, **changes), *CHEAP[:2], "--out",
                                 str(out))  # fmt: skip
        one_line(code, stderr)
    assert not out.exists()


@pytest.mark.parametrize(
    "changes",
    [
        {"alpha": "1e6"},
        {"x0": "-1e6"},
        {"v0": "1e6"},
        {"omega": "1e-4", "periods": "1e-3"},
        {"omega": "1e4", "periods": "20"},
    ],
)
def test_solve_accepts_the_bounds_themselves(changes: dict[str, str]) -> None:
    code, stdout, stderr = invoke("solve", *flags(GROUPS, **changes), "--max-events", "3")
    assert code == 0, stderr
    assert "t / T_n" in stdout


def test_the_reference_at_the_magnitude_bound_agrees_with_an_independent_integrator() -> None:
    """The bound's measured reason: at alpha, |x0|, |v0| = 1e6 the reference still agrees
    with `compare.event_located` (scipy DOP853, no closed form shared) to ~1.5e-13 times
    the magnitude (1.5e-7 x_s); 1e-6 x_s leaves a factor ~7."""
    cases = [(MAX_MAGNITUDE, 0.4, None, None), (3.0, 0.4, MAX_MAGNITUDE, None),
             (3.0, 0.4, 0.0, MAX_MAGNITUDE), (MAX_MAGNITUDE, 3.0, None, None)]  # fmt: skip
    for alpha, omega, x0, v0 in cases:
        s = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=2 / 3)
        x0_si = None if x0 is None else x0 * s.x_s
        v0_si = None if v0 is None else v0 * s.x_s * s.omega_n
        ind = integrate(s, 3 * s.period_n, x0=x0_si, v0=v0_si, max_events=40)
        sol = solve(s, ind.t_end, x0=x0_si, v0=v0_si)
        assert [e.kind for e in sol.events] == [e.kind for e in ind.events]
        t = np.linspace(0.0, ind.t_end, 200)[1:-1]
        x, _, _ = ind.evaluate(t)
        error = float(np.max(np.abs(sol.sample(t).x - x))) / s.x_s
        assert error < 1e-6, (alpha, omega, x0, v0, error)


def test_a_suite_file_past_a_bound_names_file_scenario_and_field(tmp_path: Path) -> None:
    """The issue's x0 = 1e300: the solver's RuntimeError stopped every later scenario."""
    path = tmp_path / "mine.toml"
    path.write_text(suite_text(x0=1e300))
    code, _, stderr = invoke("suite", "--suite", str(path), "--out", str(tmp_path / "o"))
    line = one_line(code, stderr)
    assert f"{path}: scenario #1 's': field 'x0' must be within +-1e+06" in line
    assert not (tmp_path / "o").exists()


# --- 2. one line where one line was promised ------------------------------------------------


def test_a_suite_file_that_is_not_utf8_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(suite_text(description="café").encode("latin-1"))
    code, _, stderr = invoke("suite", "--suite", str(path), "--out", str(tmp_path / "o"))
    line = one_line(code, stderr)
    assert f"{path}: not valid TOML: the suite file must be UTF-8 text, got byte 0xe9" in line


@pytest.mark.parametrize("length", [250, 300])
def test_a_name_too_long_for_a_file_name_is_refused_before_any_run(
    tmp_path: Path, length: int
) -> None:
    """250 characters: every run finished, then "File name too long" on the recording's
    temporary file (46 characters more); 300: the recording itself, before any run."""
    path = tmp_path / "long.toml"
    path.write_text(suite_text(name="n" * length))
    code, _, stderr = invoke("suite", "--suite", str(path), "--out", str(tmp_path / "o"))
    line = one_line(code, stderr)
    assert f"field 'name' must be at most {MAX_NAME_LENGTH} characters" in line
    assert f"got {length}" in line
    assert not (tmp_path / "o").exists()


def test_the_longest_name_runs_and_names_its_recording(tmp_path: Path) -> None:
    name = "n" * MAX_NAME_LENGTH
    path = tmp_path / "long.toml"
    path.write_text(suite_text(name=name))
    code, _, stderr = invoke("suite", "--suite", str(path), "--out", str(tmp_path / "o"),
                             "--workers", "1")  # fmt: skip
    assert code == 0, stderr
    assert (tmp_path / "o" / f"{name}.rrd").is_file()


SWEEP_ARGS = ["sweep", "--eta", "0.5", "--omega", "1:2:3", "--alpha", "1:2:3", "--out", "o"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["compare"], "Missing option '--out' (see stickslip compare --help)"),
        (["solve", "--periods", "abc"], "'--periods': Input should be a valid number"),
        (["solve", "--periods=abc"], "got 'abc'"),
        ([*SWEEP_ARGS, "--periods", "1.5"], "'--periods': Input should be a valid integer"),
        (["view", "x.rrd", "--web-port", "0"], "greater than or equal to 1, got '0'"),
        (["solve", "--bogus"], "No such option: --bogus"),
        (["nope"], "No such command 'nope' (see stickslip --help)"),
        (["bench", "nope"], "No such command 'nope' (see stickslip bench --help)"),
    ],
)
def test_usage_errors_are_one_line(args: list[str], expected: str) -> None:
    """Typer printed a usage block of 4-6 lines for these."""
    code, stdout, stderr = invoke(*args)
    assert expected in one_line(code, stderr)
    assert stdout == ""


def test_help_is_still_the_help() -> None:
    code, stdout, _ = invoke("solve", "--help")
    assert code == 0 and "--periods" in stdout


def test_view_refuses_a_file_that_is_not_a_recording(tmp_path: Path) -> None:
    path = tmp_path / "notes.rrd"
    path.write_text(suite_text())
    code, _, stderr = invoke("view", str(path))
    line = one_line(code, stderr)
    assert f"recording {path} must be a rerun recording (.rrd)" in line
    assert 'expected FourCC header "RRF2"' in line


# --- a full disk: a small tmpfs where one can be mounted, else an OSError at the write -----

SUITE_ON = "stickslip suite --suite {suite} --engines pymunk --workers 1 --out {out}"


@functools.cache
def _mountable() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=4k tmpfs /mnt"],
                           capture_output=True)  # fmt: skip
    return probe.returncode == 0


def _on_full_disk(tmp_path: Path, command: str, size: str) -> tuple[int, str, list[str], str]:
    """Run ``command`` (``{out}`` its output directory) on a tmpfs of ``size`` mounted in a
    mount namespace of its own; the exit status, stderr, the files it left, and the rows of
    ``results.parquet`` (or why it could not be read)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    out = disk / "out"
    check = (f"{sys.executable} -c \"import pandas as p; print(len(p.read_parquet("
             f"'{out}/results.parquet')))\"")  # fmt: skip
    script = (f"mount -t tmpfs -o size={size} tmpfs {disk} && {{ {command.format(out=out)}; "
              f"echo $? > {tmp_path}/rc; ls -A {out} > {tmp_path}/left; {check} > "
              f"{tmp_path}/rows 2>&1; }}")  # fmt: skip
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    done = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True,
                          text=True, env=env, timeout=300)  # fmt: skip
    read = (tmp_path / "rows").read_text().strip()
    left = (tmp_path / "left").read_text().split()
    return int((tmp_path / "rc").read_text()), done.stderr, left, read


def _error_lines(stderr: str) -> list[str]:
    """The lines that are not the note or the progress bar (``engine runs ... 1/2 0:00:03``)."""
    bar = re.compile(r"\d+/\d+ +\d+:\d\d:\d\d")
    return [ln for ln in stderr.splitlines()
            if ln.strip() and not ln.startswith("note: ") and not bar.search(ln)]  # fmt: skip


#: Two one-period scenarios (~1 MB of outputs), and one of six runs over 40 periods whose
#: recording (~1 MB) fits where its report then does not.
TWO = suite_text(name="a") + suite_text(name="b").split("\n\n", 1)[1]
SIX = suite_text(name="a", periods=40).replace('frictions = ["switch"]\nprofiles = ["tuned"]\n', "")


@pytest.mark.skipif(not _mountable(), reason="no tmpfs in a user namespace (see the next test)")
@pytest.mark.parametrize(
    ("suite", "size", "what", "kept"),
    [
        (TWO, "12k", "results", []),  # the first rows do not fit
        (TWO, "40k", "recording", ["results.parquet"]),  # the rows fit, no recording can start
        (SIX, "1040k", "report", ["a.rrd", "results.parquet"]),  # all but the report fit
    ],
    ids=["results", "recording", "report"],
)
def test_a_full_disk_is_one_line_and_keeps_what_was_written(
    tmp_path: Path, suite: str, size: str, what: str, kept: list[str]
) -> None:
    """Suites on a tmpfs too small for their outputs. Before: a traceback (Errno 28, or
    rerun's "File-writer thread shut down prematurely" with rerun's own ERROR lines),
    status 1, or a hang in rerun's save. Now one line naming the file, status 2; the files
    written before stay whole (results.parquet reads back); no temporary file is left."""
    path = tmp_path / "suite.toml"
    path.write_text(suite.replace("dt = [1e-4]", "dt = [1e-5]") if suite is SIX else suite)
    code, stderr, left, rows = _on_full_disk(
        tmp_path, SUITE_ON.format(suite=path, out="{out}"), size
    )
    lines = _error_lines(stderr)
    assert code == 2 and len(lines) == 1, stderr
    assert lines[0].startswith(f"stickslip: error: --out: cannot write the {what} "), lines
    assert " free there" in lines[0]
    assert sorted(left) == kept
    if kept:
        assert rows.isdigit() and int(rows) >= 1, rows  # whole rows, read back


@pytest.mark.skipif(not _mountable(), reason="no tmpfs in a user namespace")
def test_solve_on_a_full_disk_is_one_line(tmp_path: Path) -> None:
    command = "stickslip solve --alpha 3 --omega 0.4 --eta 0.5 --periods 3 --out {out}"
    code, stderr, left, _ = _on_full_disk(tmp_path, command, "24k")
    lines = _error_lines(stderr)
    assert code == 2 and len(lines) == 1, stderr
    assert "stickslip: error: --out: cannot write the " in lines[0]
    assert not [name for name in left if name.endswith((".tmp", ".partial"))], left


@pytest.mark.skipif(_mountable(), reason="the tmpfs tests above run the real thing")
def test_a_failed_write_is_one_line_where_no_tmpfs_can_be_mounted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same as the tmpfs tests with ENOSPC injected at the second write of the results
    (allowed where no small file system can be mounted)."""
    real = pd.DataFrame.to_parquet
    calls = []

    def full(self: pd.DataFrame, path: object, **kwargs: object) -> None:
        calls.append(path)
        if len(calls) > 1:
            raise OSError(28, "No space left on device")
        real(self, path, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    suite = tmp_path / "two.toml"
    suite.write_text(TWO)
    code, _, stderr = invoke("suite", "--suite", str(suite), "--engines", "pymunk",
                             "--workers", "1", "--out", str(tmp_path / "o"))  # fmt: skip
    lines = _error_lines(stderr)
    assert code == 2 and len(lines) == 1, stderr
    assert "cannot write the results" in lines[0] and "No space left on device" in lines[0]
    monkeypatch.undo()
    assert len(pd.read_parquet(tmp_path / "o" / "results.parquet")) == 1


# --- 3. a limit on work ---------------------------------------------------------------------


def test_ten_thousand_scenarios_are_refused_with_the_estimate(tmp_path: Path) -> None:
    blocks = [f'[[scenario]]\nname = "s{i}"\nalpha = 3.0\nOmega = {0.4 + 1e-5 * i!r}\n'
              f"eta = 0.5\n" for i in range(10_000)]  # fmt: skip
    path = tmp_path / "many.toml"
    path.write_text("[defaults]\ndt = [1e-5]\nperiods = 10\n" + "\n".join(blocks))
    code, _, stderr = invoke("suite", "--suite", str(path), "--out", str(tmp_path / "o"),
                             "--workers", "2")  # fmt: skip
    line = one_line(code, stderr)
    assert "the estimated time, about " in line and " h on 2 workers" in line
    assert f"above the limit of {LIMIT_SECONDS / 3600:.0f} h" in line and "--no-limit" in line
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not REGISTRY["drake-continuous"].available(), reason="drake not installed")
def test_compare_is_refused_above_the_limit(tmp_path: Path) -> None:
    """drake-continuous (~530 s of compute a simulated second, whatever the step) for 96 s
    at eight steps: ~110 h on the machine the rates were measured on, above the limit on
    one 4x faster (at two steps, ~28 h: a machine 1.5x faster estimated 19 h and started
    the job)."""
    dts = [part for k in range(1, 9) for part in ("--dt", f"{k}e-5")]
    code, _, stderr = invoke("compare", *flags(GROUPS, periods="4000"), "--engines",
                             "drake-continuous", *dts, "--workers", "2", "--out",
                             str(tmp_path / "o"))  # fmt: skip
    assert "above the limit of 24 h" in one_line(code, stderr)
    assert not (tmp_path / "o").exists()


SWEEP = ["sweep", "--eta", "0.5", "--omega", "0.1:3:2000", "--alpha", "0.1:20:2000",
         "--engines", "pymunk", "--workers", "2"]  # fmt: skip


def test_a_2000_by_2000_engine_sweep_is_refused_at_once(tmp_path: Path) -> None:
    start = time.perf_counter()
    code, _, stderr = invoke(*SWEEP, "--out", str(tmp_path / "o"))
    assert "above the limit of 24 h" in one_line(code, stderr)
    assert time.perf_counter() - start < 30  # the estimate counts the grid, not 4e6 tasks
    assert not (tmp_path / "o").exists()


def test_no_limit_starts_it_and_ctrl_c_stops_it_quietly(tmp_path: Path) -> None:
    """--no-limit (not --force, which reuses an output directory) starts the sweep; a
    Ctrl-C ends it with one line and status 130."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    proc = subprocess.Popen(["stickslip", *SWEEP, "--no-limit", "--out", str(tmp_path / "o")],
                            stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)  # fmt: skip
    assert proc.stderr is not None
    note = proc.stderr.readline()
    assert note.startswith("note: ") and " h on 2 workers" in note, note
    rows = tmp_path / "o" / "cells"
    deadline = time.monotonic() + 120
    while not any(rows.glob("source=*/*.parquet")):  # the cluster runs: tasks are done
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # a terminal sends it to the whole process group
    rest = proc.stderr.read()
    assert proc.wait(timeout=120) == 130
    assert "Traceback" not in rest
    (line,) = _error_lines(rest)  # one line: no Dask log of the keys it could not gather
    assert line.startswith("stickslip: interrupted; "), rest
    assert line.endswith("rerun with --resume to continue")


def test_the_reference_sweep_estimate_is_within_a_factor_of_a_real_one() -> None:
    """`REFERENCE_CELL_SECONDS`, measured over the atlas benchmark's grid, against a fresh
    20 x 20 reference of that grid in this process (factor 3: a shared 2-core machine)."""
    sweep = Sweep(eta=0.85, omega=Axis("Omega", 0.05, 3.0, 20), alpha=Axis("alpha", 0.1, 20, 20))
    cells = list(sweep.cells())
    reference_rows(sweep.eta, cells[:1], periods=sweep.periods)  # compiled, cached
    measured = min(_seconds(lambda: reference_rows(sweep.eta, cells, periods=sweep.periods))
                   for _ in range(2))  # best of two: a burst of load  # fmt: skip
    estimate = sweep_cost(sweep).seconds
    assert estimate == pytest.approx(len(cells) * REFERENCE_CELL_SECONDS)
    assert estimate / 3 < measured < estimate * 3, (estimate, measured)


def _seconds(work: Callable[[], object]) -> float:
    """Wall seconds ``work()`` takes."""
    start = time.perf_counter()
    work()
    return time.perf_counter() - start


# --- 4. repeats and labels --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "extra", "expected"),
    [
        ("suite", ["--engines", "pymunk,pymunk"], "--engines lists 'pymunk' twice"),
        ("compare", ["--engines", "pymunk,pymunk"], "--engines lists 'pymunk' twice"),
        ("compare", ["--engines", "pymunk", *["--dt", "1e-4"] * 2], "--dt lists a step twice"),
        ("suite", ["--engines", ","], "--engines must name at least one engine variant, got ','"),
        ("compare", ["--engines", ","], "--engines must name at least one engine variant"),
    ],
)
def test_repeats_and_empty_engine_lists_are_refused(
    tmp_path: Path, command: str, extra: list[str], expected: str
) -> None:
    """``--engines ,`` exited 0 and named a results file it never wrote."""
    out = tmp_path / "o"
    scenario = ["--suite", str(_tiny_suite(tmp_path))] if command == "suite" else flags(GROUPS)
    code, _, stderr = invoke(command, *scenario, *extra, "--out", str(out))
    assert expected in one_line(code, stderr)
    assert not out.exists()


def _tiny_suite(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(suite_text())
    assert load_suite(path).scenarios[0].name == "s"
    return path


# --- 6. every numeric option, any number -------------------------------------------------------

#: Floats of every kind as a user may type them: ordinary, finite, infinite, NaN, huge,
#: tiny, subnormal, negative zero, beyond float range, and some that are not numbers.
NUMBERS = st.one_of(
    st.floats(min_value=1e-3, max_value=1e3).map(repr),  # mostly valid: the runs go through
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=-1e-300, max_value=1e-300).map(repr),
    st.sampled_from(
        ["1e400", "-1e400", "1e-400", "NaN", "-inf", "+inf", "0", "-0", "0x10", "", "abc", "--"]
    ),
    st.integers(min_value=-400, max_value=400).map(lambda e: f"1e{e}"),
    st.integers(min_value=-400, max_value=400).map(lambda e: f"-3.7e{e}"),
)
SOLVE_OPTIONS = ["--alpha", "--amplitude", "--omega", "--frequency", "--eta", "--mu-k",
                 "--mass", "--stiffness", "--mu-s", "--load", "--periods", "--x0", "--v0",
                 "--max-events"]  # fmt: skip
#: The compare options that leave the run's length alone (it stays 48 steps of pymunk):
#: the duration's own options are the solve test's.
COMPARE_OPTIONS = ["--alpha", "--amplitude", "--eta", "--mu-k", "--mu-s", "--load", "--x0",
                   "--v0", "--tolerance", "--workers"]  # fmt: skip


def _drawn(data: st.DataObject, options: list[str]) -> dict[str, str]:
    """Up to four of ``options``, each with a drawn value."""
    chosen = data.draw(st.lists(st.sampled_from(options), min_size=1, max_size=4, unique=True))
    return {option: data.draw(NUMBERS) for option in chosen}


def _assert_one_outcome(code: int, stderr: str, ok: bool) -> None:
    """Exit 0 with a result, or exit 2 with exactly one stderr line."""
    assert code in (0, 2), (code, stderr)
    if code == 2:
        one_line(code, stderr)
    else:
        assert ok, stderr


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_solve_takes_any_numbers_on_its_options(data: st.DataObject) -> None:
    drawn = _drawn(data, SOLVE_OPTIONS)
    base = {"--alpha": "3", "--omega": "0.4", "--eta": "0.5", "--max-events": "2"}
    for option in drawn:  # the other way of the same quantity, if drawn, replaces the base's
        base.pop({"--amplitude": "--alpha", "--frequency": "--omega",
                  "--mu-k": "--eta"}.get(option, option), None)  # fmt: skip
    args = [f"{option}={value}" for option, value in {**base, **drawn}.items()]
    code, stdout, stderr = invoke("solve", *args)
    _assert_one_outcome(code, stderr, "t / T_n" in stdout)


@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_compare_takes_any_numbers_on_its_options(data: st.DataObject, tmp_path: Path) -> None:
    drawn = _drawn(data, COMPARE_OPTIONS)
    base = {"--alpha": "3", "--omega": "0.4", "--eta": "0.5"}
    for option in drawn:
        base.pop({"--amplitude": "--alpha", "--mu-k": "--eta"}.get(option, option), None)
    out = tmp_path / f"o{len(list(tmp_path.iterdir()))}"
    cheap = CHEAP[:-2] if "--workers" in drawn else CHEAP
    args = [f"{option}={value}" for option, value in {**base, **drawn}.items()]
    code, _, stderr = invoke("compare", *args, *cheap, "--out", str(out))
    _assert_one_outcome(code, stderr, (out / "results.parquet").is_file())
    if code == 2:
        assert not (out / "results.parquet").exists()


#: A valid 2 x 2 reference sweep, field by field (the grids' ends and counts apart): each
#: example replaces some of these fields by drawn text.
SWEEP_FIELDS = {
    "eta": "0.5", "periods": "2",
    "omega_start": "0.5", "omega_stop": "1", "omega_count": "2",
    "alpha_start": "1", "alpha_stop": "2", "alpha_count": "2",
}  # fmt: skip


@settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_sweep_takes_any_numbers_on_its_options(data: st.DataObject, tmp_path: Path) -> None:
    """The exact reference on a 2 x 2 grid from rest, some of its numbers drawn (none: the
    valid sweep itself). Counts and periods are drawn as numbers of every kind too, so a
    run that goes through may be long: those drawn are capped at 3 by `assume`."""
    chosen = data.draw(st.lists(st.sampled_from(list(SWEEP_FIELDS)), max_size=3, unique=True))
    f = {**SWEEP_FIELDS, **{name: data.draw(NUMBERS) for name in chosen}}
    for name in ("omega_count", "alpha_count", "periods"):
        try:
            assume(float(f[name]) <= 3 or not math.isfinite(float(f[name])))
        except ValueError:
            pass  # not a number at all: refused at once
    out = tmp_path / f"o{len(list(tmp_path.iterdir()))}"
    code, _, stderr = invoke(
        "sweep", f"--eta={f['eta']}", f"--periods={f['periods']}",
        f"--omega={f['omega_start']}:{f['omega_stop']}:{f['omega_count']}",
        f"--alpha={f['alpha_start']}:{f['alpha_stop']}:{f['alpha_count']}",
        "--states", "rest", "--workers", "1", "--out", str(out),
    )  # fmt: skip
    _assert_one_outcome(code, stderr, (out / "summary.json").is_file())
