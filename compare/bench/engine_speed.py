"""Engine benchmark: steps per second of each adapter next to its bare engine, one run.

``python -m compare.bench.engine_speed`` times every registered adapter that can time its
bare engine (`engines.Engine.has_bare_benchmark`: the same model stepped the leanest way;
the Drake variants have none: their cost is the integrator's, not the adapter's) in each
of the given modes it has, on the stick-slip case (alpha = 3, Omega = 0.5, eta = 2/3) over
20 plate periods at dt = 1e-5 s, and prints the overhead ratio bare / adapter. Bars
(issue 3): at most 1.3 for constant friction, at most 2 for ``"switch"``.
"""

from __future__ import annotations

import time

from engines import REGISTRY
from reference import Scenario

__all__ = ["bench_engines"]

#: Best of this many timings of each number (the machine is shared).
REPEATS = 3


def bench_engines(
    *, periods: float = 20.0, dt: float = 1e-5, modes: tuple[str, ...] = ("kinetic", "switch")
) -> list[tuple[str, str, str, float, float]]:
    """(engine, profile, mode, adapter steps/s, bare steps/s) per combination."""
    s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
    t_end = periods * s.period_b
    rows = []
    for name, engine in REGISTRY.items():
        if not engine.has_bare_benchmark:
            continue
        for profile in ("tuned", "default"):
            for mode in (m for m in modes if m in engine.capabilities.friction_modes):
                bare = max(
                    engine.bare_steps_per_second(
                        s, t_end=t_end, dt=dt, friction=mode, profile=profile
                    )
                    for _ in range(REPEATS)
                )
                adapter = 0.0
                for _ in range(REPEATS):
                    start = time.perf_counter()
                    traj = engine.simulate(s, t_end=t_end, dt=dt, friction=mode, profile=profile)
                    adapter = max(adapter, traj.run.steps / (time.perf_counter() - start))
                rows.append((name, profile, mode, adapter, bare))
    return rows


def main() -> None:
    """Print the benchmark table."""
    print(f"{'engine':16} {'profile':8} {'mode':8} {'adapter/s':>10} {'bare/s':>10} {'ratio':>6}")
    for name, profile, mode, adapter, bare in bench_engines():
        print(f"{name:16} {profile:8} {mode:8} {adapter:10.3g} {bare:10.3g} {bare / adapter:6.2f}")


if __name__ == "__main__":
    main()
