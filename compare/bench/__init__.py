"""Benchmarks (``stickslip bench ...``): timings that compare ratios within one run.

- `reference_speed`: the exact solver against the event-located integrator, per event.
- `engine_speed`: each adapter's steps per second beside its bare engine's.
- `atlas_speed`: the 200 x 200 reference atlas end to end.
"""
