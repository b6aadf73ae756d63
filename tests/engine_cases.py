"""The cases and measures every engine adapter's accuracy tests share.

Scenarios carry the wiper's block, spring, mu_s and load (section 5 of the paper).
"""

from __future__ import annotations

import numpy as np

from compare.events import extract_events
from reference import Scenario, Trajectory, solve

#: The issue's stick-slip case.
STICK_SLIP = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
#: Continuous sticking: alpha (1 - Omega^2) = 0.43 < eta, inside eq. (8)'s region.
CONTINUOUS_STICK = Scenario.from_dimensionless(alpha=1.2, Omega=0.8, eta=2 / 3)
#: Two reversals where the force needed to stick is 0.74 and 0.70 F_s, between eta = 0.5
#: and 1: the paper's law slides on (eq. 15); "mu_s at every stop" would stick there.
REVERSAL = Scenario.from_dimensionless(alpha=2.0, Omega=0.5, eta=0.5)


def reference_at(scenario: Scenario, traj: Trajectory) -> Trajectory:
    """The exact solution of ``scenario`` sampled at the run's times."""
    return solve(scenario, float(traj.t[-1])).sample(traj.t)


def max_error_xs(scenario: Scenario, traj: Trajectory) -> float:
    """max |x - x_ref| / x_s against the exact solution at the run's samples."""
    return float(np.max(np.abs(traj.x - reference_at(scenario, traj).x)) / scenario.x_s)


def event_kinds(traj: Trajectory) -> list[str]:
    """Event kinds of a run, from the harness's own event extraction."""
    return [e.kind for e in extract_events(traj)]
