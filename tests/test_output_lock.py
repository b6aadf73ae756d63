"""One run at a time in an output directory, and writers that never share a temporary file:
real processes racing for one --out (two suites, a sweep and its --resume, solve), the
claim given up on every exit, and atomic writes of one path from two processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
from test_sweep import _cli, _wait_for_cells

from compare.cli.commands import EXIT_INTERRUPTED
from compare.files import (
    LOCK_NAME,
    OutputError,
    claim_output,
    prepare_outputs,
    temporaries,
)

BIN = Path(sys.executable).parent
GROUPS = ("--alpha", "2", "--omega", "0.8", "--eta", "0.5")


def _suite_file(path: Path, name: str) -> Path:
    path.write_text(textwrap.dedent(f"""
        name = "{name}"
        [defaults]
        dt = [1e-4]
        engines = ["pymunk"]
        frictions = ["switch"]
        profiles = ["tuned"]
        [[scenario]]
        name = "{name}"
        alpha = 2.0
        Omega = 0.8
        eta = 0.5
        periods = 2
    """))  # fmt: skip
    return path


def _python(code: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def test_two_suites_started_together_into_one_out(tmp_path):
    """``suite --suite a.toml --out D &`` and ``--suite b.toml --out D &``: one runs, the
    other is refused at once in one line naming the holder's pid, exit 2 (before: one
    died with FileNotFoundError on their shared temporary name, and the file held the
    other's rows)."""
    out = tmp_path / "D"
    procs = {
        name: subprocess.Popen(
            [str(BIN / "stickslip"), "suite", "--suite", str(_suite_file(tmp_path / f"{name}.toml",
             name)), "--out", str(out), "--workers", "1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        for name in ("a", "b")
    }  # fmt: skip
    done = {name: (proc.wait(timeout=300), proc.stderr.read()) for name, proc in procs.items()}
    codes = sorted(code for code, _ in done.values())
    assert codes == [0, 2], done
    (winner, _), (_, (_, stderr)) = sorted(done.items(), key=lambda kv: kv[1][0])
    assert stderr.count("\n") == 1, stderr
    assert f"--out {out} is in use by another stickslip run (pid {procs[winner].pid})" in stderr
    assert set(pd.read_parquet(out / "results.parquet")["scenario"]) == {winner}
    assert not (out / LOCK_NAME).exists()


def test_a_sweep_and_its_resume_at_the_same_time(tmp_path):
    """A --resume of a sweep that is still running is refused while it runs (before: both
    ran, writing the same tasks). The first sweep is made long (36 cells of 600 periods
    without early stop, minutes of work) and Ctrl-C'd once the refusal is seen: a short one
    could finish between its first cell and the --resume (seen in CI: the --resume then
    found all 12 tasks done; with the early stop's shooting these cells settle in a few
    periods)."""
    out = tmp_path / "atlas"
    args = ("--eta", "0.85", "--omega", "0.5:1.5:6", "--alpha", "0.5:4:6", "--engines",
            "pymunk", "--periods", "600", "--no-early-stop", "--states", "rest,still",
            "--workers", "1")  # fmt: skip
    first = subprocess.Popen(_cli(*args, "--out", str(out)), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    try:
        _wait_for_cells(first, out, 1)
        second = subprocess.run(_cli(*args, "--out", str(out), "--resume"), capture_output=True,
                                text=True, timeout=120)  # fmt: skip
        assert first.poll() is None, "the first sweep ended before the --resume was refused"
        assert second.returncode == 2
        errors = [line for line in second.stderr.splitlines() if not line.startswith("note: ")]
        assert errors == [f"stickslip: error: --out {out} is in use by another stickslip run "
                          f"(pid {first.pid})"]  # fmt: skip
        os.killpg(first.pid, signal.SIGINT)
        assert first.wait(timeout=120) == EXIT_INTERRUPTED
        assert not (out / LOCK_NAME).exists()
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)


def test_solve_out_is_refused_while_another_process_holds_it(tmp_path):
    """solve --out waits for no one: refused at once while this test process holds the
    directory, and written once it is let go (no lock file left behind)."""
    out = tmp_path / "ref"
    solve = [str(BIN / "stickslip"), "solve", *GROUPS, "--out", str(out)]
    with claim_output(out):
        start = time.monotonic()
        held = subprocess.run(solve, capture_output=True, text=True)
        assert time.monotonic() - start < 30
    assert held.returncode == 2
    assert held.stderr.strip() == (
        f"stickslip: error: --out {out} is in use by another stickslip run (pid {os.getpid()})"
    )
    assert not (out / "reference.png").exists()
    free = subprocess.run(solve, capture_output=True, text=True)
    assert free.returncode == 0, free.stderr
    assert sorted(p.name for p in out.iterdir()) == ["reference.png", "reference.rrd"]


def test_the_claim_is_let_go_on_every_exit(tmp_path):
    """An exception inside the claim, or a process killed while it holds it: the next claim
    succeeds. Claims nest in one thread; another thread is refused."""
    out = tmp_path / "D"
    with pytest.raises(RuntimeError), claim_output(out):
        raise RuntimeError("a run that fails")
    holder = _python(f"""
        import time
        from compare.files import claim_output
        with claim_output({str(out)!r}):
            print("held", flush=True)
            time.sleep(60)
    """)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(OutputError, match=rf"in use by another stickslip run \(pid {holder.pid}\)"):
        with claim_output(out):
            pass
    holder.kill()
    holder.wait()
    with claim_output(out), claim_output(out):  # nested: the same run
        refused: list[BaseException] = []

        def other() -> None:
            try:
                with claim_output(out):
                    pass
            except OutputError as exc:
                refused.append(exc)

        thread = threading.Thread(target=other)
        thread.start()
        thread.join()
        assert len(refused) == 1 and "in use by another stickslip run" in str(refused[0])
    assert not (out / LOCK_NAME).exists()


def test_two_processes_writing_one_path_never_share_a_temporary(tmp_path):
    """Two processes replacing one file over and over for the same second and a half:
    neither fails (before: one's rename took the other's temporary, FileNotFoundError),
    and the file is always one of the complete versions."""
    path = tmp_path / "results.parquet"
    code = f"""
        import sys, time
        from pathlib import Path
        from compare.files import atomic_write
        path, me, start = Path({str(path)!r}), sys.argv[1], float(sys.argv[2])
        time.sleep(max(start - time.time(), 0))
        while time.time() < start + 1.5:
            atomic_write(path, lambda tmp: tmp.write_text(me * 10000))
            assert path.read_text() in ("a" * 10000, "b" * 10000)
    """
    start = str(time.time() + 5)  # both are running by then
    procs = [subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), name, start],
                              stderr=subprocess.PIPE, text=True) for name in "ab"]  # fmt: skip
    for proc in procs:
        assert proc.wait(timeout=120) == 0, proc.stderr.read()
    assert path.read_text() in ("a" * 10000, "b" * 10000)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_force_finds_a_killed_writers_temporary(tmp_path):
    """A writer killed between writing and renaming leaves its own temporary file;
    `temporaries` finds it, so --force removes it with the output (and nothing else)."""
    path = tmp_path / "results.parquet"
    writer = _python(f"""
        import os, signal
        from pathlib import Path
        from compare.files import atomic_write

        def die(tmp):
            tmp.write_text("half")
            os.kill(os.getpid(), signal.SIGKILL)

        atomic_write(Path({str(path)!r}), die)
    """)
    writer.wait()
    left = [p for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].name.startswith(f".{path.name}.{writer.pid}-")
    assert left[0] in temporaries(path)
    (tmp_path / "notes.txt").write_text("mine")
    prepare_outputs(tmp_path, [path], force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_sweep_force_removes_a_row_files_temporary(tmp_path):
    """A sweep's task file that was never renamed into place: --force clears it too."""
    out = tmp_path / "atlas"
    args = ("--eta", "0.5", "--omega", "0.5:1.5:2", "--alpha", "0.5:2:2", "--workers", "1")
    assert subprocess.run(_cli(*args, "--out", str(out)), capture_output=True).returncode == 0
    stray = out / "cells" / "source=reference" / ".omega-0007.parquet.12345-0a1b2c3d.tmp"
    stray.write_bytes(b"half")
    again = subprocess.run(_cli(*args, "--out", str(out), "--force"), capture_output=True,
                           text=True)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert not stray.exists()
