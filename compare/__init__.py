"""Comparing engines with the exact reference: numbers, pictures, and the command line.

Features, one subpackage each:

- `compare.suite`: the comparison suite (suite files, the runner, ``results.parquet``,
  the fidelity thresholds, ``report.html``, the rerun recordings).
- `compare.atlas`: the regime atlas over (Omega, alpha), on Dask.
- `compare.bench`: the benchmarks.
- `compare.cli`: the ``stickslip`` command line (commands, and what it draws).

Shared by them, at this level:

- `compare.engine_runs`: `EngineRun`, the one engine-run configuration (variant, friction
  mode, profile, dt) and its one validation path.
- `compare.events`: stick/slide segmentation of sampled runs, event extraction, matching.
- `compare.metrics`: the fidelity metrics, pure functions of two trajectories.
- `compare.classic_law`: where the paper's friction law and the classic Coulomb law part.
- `compare.cost`: estimated run times, from measured steps per second.
- `compare.cluster`: the Dask client the suite and the sweep share.
- `compare.event_located`: an independent event-located integrator (scipy's solve_ivp)
  that the tests and the reference benchmark check the exact solver against.
- `compare.files`: `InputError`, TOML input, output directories, atomic writes.

Imports flow ``reference <- engines <- compare``; nothing here is imported by the others.
"""
