"""The comparison suite: scenarios from a suite file, every engine run against the exact
reference, and what a person reads afterwards.

- `suite_file`: the TOML suite format, read and validated (`load_suite`).
- `run`: the runner (`run_suite`): reference solves, engine runs, ``results.parquet``.
- `thresholds`: the ``--fail-on`` fidelity checks on the results
  (``thresholds.example.toml`` ships beside it).
- `decision`: what the results decide -- verdicts against a tolerance, the cheapest
  passing run, fair rankings, where tied errors come from, the Pareto front.
- `figures`: the report's figures (the paper's, overlays, error vs dt, cost vs accuracy).
- `report`: ``report.html``, opening on the decision.
- `recording`: one rerun recording per scenario.
- ``default.toml``: the suite `stickslip suite` runs by default.
"""
