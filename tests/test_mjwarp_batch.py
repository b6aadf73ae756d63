"""MuJoCo Warp's batched runs (`engines.Engine.start_batch`) against the same runs one at
a time.

A batch steps its runs as the worlds of one MuJoCo Warp data (`nworld`), each world with
its own plate controls and frictionloss (`engines.mjwarp_adapter._WarpBatchStepper`); each
run's trajectory must be its own run's, bit for bit. MuJoCo Warp on the CPU steps ~100-200
times a second whatever the number of worlds, so the runs are short (`STEPS`, dt = 1e-5)
and each state's run alone is made once for the module (`_alone`). The first run on a
machine compiles Warp's kernels (~45-85 s); later processes load them in a few seconds.
"""

from __future__ import annotations

import functools

import pandas as pd
import pytest
from engine_cases import assert_same_samples, batch_states

from compare.atlas.cells import EngineRun, engine_rows, engine_strip_rows
from engines.mjwarp_adapter import MujocoWarp
from reference import Trajectory

DT = 1e-5
ENGINE = MujocoWarp()
if not ENGINE.available():
    pytest.skip("mujoco-warp is not installed (pip install -e '.[warp]')", allow_module_level=True)
ETA = 0.85
#: Four states of four cells at one eta (one model): (Omega, alpha, (x0 / x_s,
#: v0 / (x_s omega_n))), or None for relative rest. Measured over `STEPS` (switch): from
#: rest at Omega 1.5, alpha 1, 13 coefficient switches and 7 redone steps; from the spring
#: stretched 2 x_s at Omega 0.6, 4 switches and 2 redone; from rest at Omega 2.5, one slip
#: (one redone step); stretched at Omega 1.5, alpha 0.5, a slide that sticks (no redo) --
#: so some steps are redone for some worlds and not the others.
CELLS = [
    (1.5, 1.0, None),
    (0.6, 1.0, (2.0, 0.0)),
    (2.5, 0.5, None),
    (1.5, 0.5, (2.0, 0.0)),
]
#: ~2 natural periods (9.6 ms each); ~10-20 s a run alone.
STEPS = 2000


STATES = batch_states(CELLS, ETA)


@functools.cache
def _alone(index: int, friction: str, steps: int, record_every: int = 1) -> Trajectory:
    """`STATES[index]` run alone in one call (made once: the runs are slow)."""
    s, x0, v0 = STATES[index]
    return ENGINE.simulate(
        s, t_end=steps * DT, dt=DT, x0=x0, v0=v0, friction=friction, record_every=record_every
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("friction", "steps", "record_every"), [("switch", STEPS, 1), ("kinetic", 400, 4)]
)
def test_a_batch_is_its_runs_one_at_a_time(friction: str, steps: int, record_every: int) -> None:
    """Four states of four cells stepped as one batch, advanced in two calls: each run's
    samples are those of its run alone in one call, bit for bit (each world's float32
    step is the one-world step: its kernels read its own rows only), with its own switch
    decisions and redone steps (the same counts; several worlds redo steps, at steps where
    the others do not, so a redo of every world from the saved state leaves theirs as
    they were)."""
    t_end = steps * DT
    with ENGINE.start_batch(STATES, dt=DT, friction=friction, record_every=record_every) as batch:
        batch.advance(0.3 * t_end)
        batched = batch.advance(t_end)
    redone = []
    for k, traj in enumerate(batched):
        alone = _alone(k, friction, steps, record_every)
        assert traj.ok and alone.ok
        assert_same_samples(traj, alone)
        assert len(traj) == steps // record_every + 1
        assert traj.run.steps == alone.run.steps == steps
        assert traj.meta["batch"] == len(STATES) and "batch" not in alone.meta
        if friction == "switch":
            for key in ("coefficient_switches", "redone_steps"):
                assert traj.meta[key] == alone.meta[key], key
            redone.append(traj.meta["redone_steps"])
    if friction == "switch":
        assert redone == [7, 2, 1, 0]  # measured (CELLS): the redos are per world


@pytest.mark.slow
# the diverging state's start is the one the model's data are built from (the first), and
# MuJoCo Warp's put_data casts its float64 kinematics to float32 with numpy's overflow warning
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_a_run_that_diverges_fails_alone() -> None:
    """A state whose spring force overflows float32 (x0 = 1e36 m: k x0 = 2e38 N, and the
    step's acceleration is infinite), the batch's first world, fails, "non-finite state";
    the other runs of the batch are their runs alone, bit for bit."""
    s, _, _ = STATES[2]
    states = [(s, 1e36, 0.0), *STATES[:2]]
    with ENGINE.start_batch(states, dt=DT, friction="switch") as batch:
        batched = batch.advance(STEPS * DT)
    assert [traj.ok for traj in batched] == [False, True, True]
    assert batched[0].message == "non-finite state (diverged)"
    for k, traj in enumerate(batched[1:]):
        assert_same_samples(traj, _alone(k, "switch", STEPS, 1))


@pytest.mark.slow
def test_a_batched_strip_has_the_rows_of_its_states_run_one_at_a_time() -> None:
    """An atlas strip of mujoco-warp (one Omega, 2 cells, from rest, 2 surface periods of
    ~640 steps) run as one batch has the rows of its cells run one state at a time, every
    column but the wall time."""
    run = EngineRun("mujoco-warp", "switch")
    assert run.batched
    strip = [(0, 0, 1.5, 1.0), (0, 1, 1.5, 2.0)]
    batched = pd.DataFrame(engine_strip_rows(run, ETA, strip, periods=2, states=("rest",)))
    alone = pd.DataFrame(
        [row for cell in strip for row in engine_rows(run, ETA, cell, periods=2, states=("rest",))]
    )
    assert len(batched) == 2 and (batched["regime"] != "failed").all()
    pd.testing.assert_frame_equal(
        batched.drop(columns="wall_time"), alone.drop(columns="wall_time")
    )
