"""The comparison suite: scenarios from a suite file, every engine run against the exact
reference, and what a person reads afterwards.

- `suite_file`: the TOML suite format, read and validated (`load_suite`).
- `run`: the runner (`run_suite`): reference solves, engine runs, ``results.parquet``.
- `thresholds`: the ``--fail-on`` fidelity checks on the results.
- `report`: ``report.html`` (ranking, the paper's figures, overlays, error vs dt).
- `recording`: one rerun recording per scenario.
- ``default.toml``: the suite `stickslip suite` runs by default.
"""
