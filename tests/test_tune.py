"""``stickslip tune``: a real Optuna study of a real engine on a real Dask cluster, its
files read back, its best.toml run through ``compare``, and a study resumed after Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pandas as pd
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.settings_file import load_settings
from compare.tune.study import JOURNAL_NAME, STUDY_NAME
from engines import REGISTRY

BIN = Path(sys.executable).parent
#: A scenario unlike the paper's (the issue's: a 50 g block on a 500 N/m spring, mu_s 0.8,
#: eta 0.5, no load, alpha 3, Omega 0.4, 2 surface periods): pymunk runs it in ~20 ms at
#: the middle of the default dt range.
SCENARIO = ("--mass", "0.05", "--stiffness", "500", "--mu-s", "0.8", "--eta", "0.5",
            "--load", "0", "--alpha", "3", "--omega", "0.4", "--periods", "2")  # fmt: skip


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One real tune of pymunk, 10 trials on one worker, shared by the read-back tests."""
    out = tmp_path_factory.mktemp("tune") / "out"
    code, stdout, stderr = invoke("tune", "pymunk", *SCENARIO, "--trials", "10", "--workers",
                                  "1", "--out", str(out))  # fmt: skip
    assert code == 0, stderr
    return out, stdout


def test_tune_writes_every_trial_and_the_figures(tuned: tuple[Path, str]) -> None:
    """Ten trials, numbered once each; the first two are the default and tuned profiles at
    the middle of the dt range; every setting and dt a column; the front marked; one
    sensitivity figure per setting and for dt."""
    out, stdout = tuned
    trials = pd.read_parquet(out / "trials.parquet")
    assert trials["number"].tolist() == list(range(10))
    engine = REGISTRY["pymunk"]
    for row, profile in zip(trials.itertuples(), ("default", "tuned"), strict=False):
        assert row.profile == profile
        assert {k: getattr(row, k) for k in engine.settings_space} == engine.profile_settings(
            profile
        )
    assert trials.loc[0, "dt"] == trials.loc[1, "dt"]
    assert set(trials["status"]) == {"ok"}
    assert (trials["error"] > 0).all() and (trials["cost"] > 0).all()
    assert trials["on_front"].any()
    front = trials[trials["on_front"]].sort_values("cost")
    assert front["error"].is_monotonic_decreasing  # cheaper points on the front err more
    for name in (*engine.settings_space, "dt"):
        assert (out / f"sensitivity-{name}.png").stat().st_size > 10_000, name
    assert (out / "pareto.png").stat().st_size > 20_000
    assert "best.toml: trial" in stdout and "the built-in tuned profile at the same dt" in stdout


def test_best_toml_reproduces_its_trial_through_compare(tuned: tuple[Path, str]) -> None:
    """``compare --settings best.toml`` on the same scenario: the "best" profile's row in
    the tuned mode has the best trial's error to 1e-9 (the issue's bar; the engine is
    deterministic, so it is the same run)."""
    out, _ = tuned
    summary = json.loads((out / "summary.json").read_text())
    best = summary["best"]
    profile = load_settings(out / "best.toml")
    assert profile.dts["pymunk"] == best["dt"]
    for name, value in profile.settings["pymunk"].items():
        assert best[name] == value, name
    again = out.parent / "again"
    code, _, stderr = invoke("compare", *SCENARIO, "--engines", "pymunk", "--workers", "1",
                             "--settings", str(out / "best.toml"), "--out", str(again))  # fmt: skip
    assert code == 0, stderr
    rows = pd.read_parquet(again / "results.parquet")
    row = rows[(rows["profile"] == "best") & (rows["friction"] == summary["friction"])]
    assert len(row) == 1
    assert abs(row["max_abs_err_xs"].iloc[0] - best["error"]) <= 1e-9


def test_a_metric_that_is_not_a_number_fails_trials_not_the_study(tmp_path: Path) -> None:
    """Creep on a motion without a stick is not a number: every trial is one of status
    failed saying so, and with none to choose the command says why in one line."""
    out = tmp_path / "slide"
    code, _, stderr = invoke("tune", "pymunk", "--alpha", "30", "--omega", "2", "--eta", "0.5",
                             "--periods", "3", "--metric", "creep_max_xs", "--trials", "4",
                             "--workers", "1", "--out", str(out))  # fmt: skip
    assert code == 2
    assert stderr.count("failed trial") == 4
    assert stderr.splitlines()[-1] == (
        "stickslip: error: every trial failed: no settings to choose (they say: the run "
        "gave no creep_max_xs (not a number))"
    )
    study = optuna.load_study(study_name=STUDY_NAME, storage=_storage(out))
    assert [t.state.name for t in study.trials] == ["FAIL"] * 4


def _storage(out: Path) -> optuna.storages.JournalStorage:
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(str(out / JOURNAL_NAME)))


def test_interrupted_study_resumes_with_no_trial_lost_or_repeated(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) once 4 trials are
    told: exit 130; ``--resume`` runs the rest. Every trial number once, the budget
    reached, and the trials finished before the interrupt kept as they were (their
    measured wall times unchanged: not run again)."""
    out = tmp_path / "study"
    # 60 periods: 0.03 to 3 s a trial (dt 3e-5 to 3e-3 s); 40 trials take longer than 4.
    args = ["tune", "pymunk", *SCENARIO[:-1], "60", "--trials", "40", "--workers", "1",
            "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen([str(BIN / "stickslip"), *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while _finished(out) < 4:
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline, "no 4 trials within 2 minutes"
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=120)
        stderr = proc.stderr.read() if proc.stderr else ""
        assert code == 130, stderr
        assert "the finished trials are kept in" in stderr and "--resume" in stderr
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    before = {t.number: t for t in _trials(out) if t.state.is_finished()}
    assert 4 <= len(before) < 40
    code, _, stderr = invoke(*args, "--resume")
    assert code == 0, stderr
    after = _trials(out)
    assert [t.number for t in after] == list(range(40))
    assert all(t.state.is_finished() for t in after)
    for number, trial in before.items():
        assert after[number].values == trial.values
        assert after[number].params == trial.params
        assert after[number].user_attrs["wall_time"] == trial.user_attrs["wall_time"]
    table = pd.read_parquet(out / "trials.parquet")
    assert table["number"].tolist() == list(range(40))
    code, _, stderr = invoke(*args)
    assert code == 2
    assert "holds a study already: --resume it" in stderr
    code, _, stderr = invoke(*args, "--resume", "--seed", "1")
    assert code == 2
    assert "holds a different study (differs in seed)" in stderr
    code, _, stderr = invoke(*args[:-6], "--trials", "42", *args[-4:], "--resume")
    assert code == 0, stderr  # a larger budget: the study goes on to it
    assert [t.number for t in _trials(out)] == list(range(42))


def _trials(out: Path) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=STUDY_NAME, storage=_storage(out)).trials


def _finished(out: Path) -> int:
    if not (out / JOURNAL_NAME).exists():
        return 0
    try:
        return sum(t.state.is_finished() for t in _trials(out))
    except (KeyError, ValueError):  # the journal's first lines, not the study yet
        return 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("nosuch",), "ENGINE: engine must be one of ["),
        (("pymunk", "--dt", "1e-6:1"), "--dt must be in (0, 0.000482] s (the coarsest step"),
        (("pymunk", "--dt", "fast"), "--dt must be LOW:HIGH or one step [s], got 'fast'"),
        (("pymunk", "--metric", "speed"), "--metric must be one of ['max_abs_err_xs'"),
        (("pymunk", "--trials", "2"), "--trials must be an integer >= 3"),
        (("pymunk", "--friction", "native"), "--friction must be one of ['kinetic', 'static'"),
        (("pymunk", "--eta", "2"), "--eta must be in [0, 1]"),
    ],
)  # fmt: skip
def test_bad_tune_input_is_one_line(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    defaults = {"--alpha": "3", "--omega": "0.5", "--eta": "0.5"}
    given = dict(zip(args[1::2], args[2::2], strict=False))
    scenario = [x for k, v in defaults.items() if k not in given for x in (k, v)]
    code, _, stderr = invoke("tune", *args, *scenario, "--out", str(tmp_path / "o"))
    assert code == 2
    assert stderr.count("\n") == 1 and message in stderr, stderr
