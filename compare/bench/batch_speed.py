"""Benchmark: an engine's state-steps per second in one batch against one state at a time.

``python -m compare.bench.batch_speed [--engine NAME] [--friction MODE] [--steps N]
[--sizes N ...]`` runs, for each batch size n, the n states of an atlas strip (one Omega,
alpha spread over 0.1..20, the initial states of `compare.atlas.cells.INITIAL_STATES` but
the sliding cycle in turn) for the same number of steps twice: as one batch
(`engines.Engine.start_batch`) and one state at a time (`engines.Engine.simulate`), and
prints the state-steps per second of both, medians of `REPEATS`. The compilations (MJX:
one per batch size and friction kind; MuJoCo Warp: its kernels' load, once) are made
before the timing. The default engine is MJX; ``mujoco-warp`` batches too (its worlds).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from engines import REGISTRY, Engine
from reference import Scenario

from ..atlas.cells import INITIAL_STATES, initial_state

__all__ = ["BatchTiming", "run"]

#: A batch's states: (scenario, x0, v0) each.
States = list[tuple[Scenario, float | None, float | None]]

#: Median of this many timings of each number (the machine is shared).
REPEATS = 3


@dataclass(frozen=True)
class BatchTiming:
    """One batch size: state-steps per second batched and one state at a time."""

    states: int
    steps: int
    batched: float
    alone: float


def strip_states(count: int, *, omega: float = 0.3, eta: float = 0.85) -> States:
    """``count`` states of a strip at ``omega``: alpha spread over 0.1..20, each from one
    of the four initial states that exist in every cell, in turn."""
    everywhere = [name for name in INITIAL_STATES if name != "cycle"]
    states: States = []
    for k, alpha in enumerate(np.linspace(0.1, 20.0, count)):
        s = Scenario.from_dimensionless(alpha=float(alpha), Omega=omega, eta=eta)
        start = initial_state(s, everywhere[k % len(everywhere)])
        assert start is not None  # every state but the sliding cycle exists everywhere
        states.append((s, *start))
    return states


def run(
    sizes: tuple[int, ...] = (8, 24),
    *,
    variant: str = "mjx",
    friction: str = "switch",
    steps: int = 10_000,
    dt: float = 1e-5,
) -> list[BatchTiming]:
    """Time a batch of each of ``sizes`` states against its states one at a time."""
    engine = REGISTRY[variant]
    timings = []
    for n in sizes:
        states = strip_states(n)
        _batched(engine, states, friction, steps, dt)  # the compilations, not timed
        _alone(engine, states[:1], friction, steps, dt)
        together = [_batched(engine, states, friction, steps, dt) for _ in range(REPEATS)]
        apart = [_alone(engine, states, friction, steps, dt) for _ in range(REPEATS)]
        rates = (n * steps / statistics.median(t) for t in (together, apart))
        timings.append(BatchTiming(n, steps, *rates))
    return timings


def _batched(engine: Engine, states: States, friction: str, steps: int, dt: float) -> float:
    """Seconds of ``steps`` steps of ``states`` as one batch (its build included)."""
    start = time.perf_counter()
    with engine.start_batch(states, dt=dt, friction=friction) as batch:
        batch.advance(steps * dt)
    return time.perf_counter() - start


def _alone(engine: Engine, states: States, friction: str, steps: int, dt: float) -> float:
    """Seconds of ``steps`` steps of each of ``states``, one run after the other."""
    start = time.perf_counter()
    for s, x0, v0 in states:
        engine.simulate(s, t_end=steps * dt, dt=dt, x0=x0, v0=v0, friction=friction)
    return time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> None:
    """Print the table of the engine, friction mode, steps and batch sizes given."""
    parser = argparse.ArgumentParser(prog="python -m compare.bench.batch_speed")
    parser.add_argument("--engine", default="mjx", help="a variant whose runs batch")
    parser.add_argument("--friction", default="switch")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 24])
    args = parser.parse_args(argv)
    timings = run(tuple(args.sizes), variant=args.engine, friction=args.friction, steps=args.steps)
    print(f"{'states':>6} {'steps':>6} {'batched/s':>10} {'alone/s':>10} {'ratio':>6}")
    for t in timings:
        print(
            f"{t.states:6d} {t.steps:6d} {t.batched:10.3g} {t.alone:10.3g} "
            f"{t.batched / t.alone:6.2f}"
        )


if __name__ == "__main__":
    main()
