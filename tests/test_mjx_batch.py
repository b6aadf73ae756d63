"""MJX's batched runs (`engines.Engine.start_batch`) against the same runs one at a time.

A batch steps its runs in one compiled scan, the model shared and the data stacked
(`engines.mjx_adapter._batch_scan`); each run's trajectory must be its own run's, bit for
bit. Every run is float32 at dt = 1e-5 over `STEPS` steps (a few chunks); the session
compiles the one-run scans and the batch's (a batch of `len(STATES)` runs) of each friction
kind once, ~15-40 s each on the shared machine.
"""

from __future__ import annotations

import pytest
from engine_cases import assert_same_samples, batch_states

from engines.mjx_adapter import MjxEngine
from reference import Scenario, Trajectory

DT = 1e-5
ENGINE = MjxEngine()
if not ENGINE.available():
    pytest.skip("mujoco-mjx is not installed (pip install -e '.[mjx]')", allow_module_level=True)
ETA = 0.85
#: Four states of four cells at one eta (one model): (Omega, alpha, x0 / x_s, v0 / (x_s
#: omega)), or None for relative rest. From rest in region 1 (a stick throughout), from
#: absolute rest under a fast plate (a slide that stops), the spring stretched and
#: compressed past the static bound (a slip at once).
CELLS = [
    (0.8, 1.2, None),
    (2.5, 15.0, (0.0, 0.0)),
    (0.6, 1.0, (2.0, 0.0)),
    (1.5, 5.0, (-2.0, 0.0)),
]
#: Five chunks of 200 steps: ~1 natural period (9.6 ms).
STEPS = 1000


STATES = batch_states(CELLS, ETA)


def _alone(
    state: tuple[Scenario, float | None, float | None], friction: str, record_every: int = 1
) -> Trajectory:
    s, x0, v0 = state
    return ENGINE.simulate(
        s, t_end=STEPS * DT, dt=DT, x0=x0, v0=v0, friction=friction, record_every=record_every
    )


@pytest.mark.parametrize(("friction", "record_every"), [("switch", 1), ("kinetic", 4)])
def test_a_batch_is_its_runs_one_at_a_time(friction: str, record_every: int) -> None:
    """Four states of four cells stepped as one batch, advanced in two calls (mid-chunk):
    each run's samples are those of its run alone in one call, bit for bit (the vectorized
    step computes each run's float32 arithmetic as the one-run step does), with its own
    switch decisions (the same coefficient switches, and some were made)."""
    with ENGINE.start_batch(STATES, dt=DT, friction=friction, record_every=record_every) as batch:
        batch.advance(0.3 * STEPS * DT)
        batched = batch.advance(STEPS * DT)
    switches = 0
    for state, traj in zip(STATES, batched, strict=True):
        alone = _alone(state, friction, record_every)
        assert traj.ok and alone.ok
        assert_same_samples(traj, alone)
        assert len(traj) == STEPS // record_every + 1
        assert traj.run.steps == alone.run.steps == STEPS
        assert traj.meta["batch"] == len(STATES)
        if friction == "switch":
            assert traj.meta["coefficient_switches"] == alone.meta["coefficient_switches"]
            switches += traj.meta["coefficient_switches"]
    assert switches > 0 or friction == "kinetic"


def test_a_run_that_diverges_fails_alone() -> None:
    """A state whose spring force overflows float32 (x0 = 1e36 m: k x0 = 2e38 N, and the
    step's acceleration is infinite) fails as its run alone does, "non-finite state";
    the other runs of the batch are their runs alone, bit for bit."""
    s, _, _ = STATES[0]
    states = [*STATES[:3], (s, 1e36, 0.0)]
    with ENGINE.start_batch(states, dt=DT, friction="switch") as batch:
        batched = batch.advance(STEPS * DT)
    assert [traj.ok for traj in batched] == [True, True, True, False]
    assert (
        batched[3].message == _alone(states[3], "switch").message == ("non-finite state (diverged)")
    )
    for state, traj in zip(states[:3], batched, strict=False):
        assert_same_samples(traj, _alone(state, "switch"))


def test_a_batch_needs_one_model() -> None:
    """Runs that differ in more than the plate's motion and the start cannot share a model."""
    other = Scenario.from_dimensionless(alpha=1.0, Omega=0.6, eta=0.5)
    with pytest.raises(ValueError, match=r"states\[1\] must differ from states\[0\] only"):
        ENGINE.start_batch([STATES[0], (other, None, None)], dt=DT)
    with pytest.raises(ValueError, match="states must hold at least one"):
        ENGINE.start_batch([], dt=DT)
