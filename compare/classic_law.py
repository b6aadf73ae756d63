"""Where the paper's friction law and the classic Coulomb law part.

The paper's law (eq. 15) begins a stick at the end of a slide only when the friction the
stick needs is within the *kinetic* bound F_k; where it lies between F_k and F_s the block
slides on, reversed (a ``reversal`` event). The classic Coulomb law grants the static
bound F_s at every stop, so it sticks there. An engine whose friction depends on the slip
speed alone (Drake's Stribeck curve, a velocity test that grants mu_s at rest) follows the
classic law: at those reversals it departs from the exact reference by the laws'
difference, whatever its accuracy.
"""

from __future__ import annotations

from reference import Event, Scenario, Solution

__all__ = ["classic_law_stops", "force_to_stick"]


def force_to_stick(scenario: Scenario, event: Event) -> float:
    """The friction a stick beginning at ``event`` needs, over F_s: (m x_b'' + k x) / F_s.

    Holding the block on the plate (x'' = x_b'') against the spring takes the friction
    m x_b''(t) + k x; over F_s this is eq. 7's alpha (1 - Omega^2) sin(omega_b t) + lambda.
    """
    s = scenario
    plate_acceleration = -(s.omega_b**2) * float(s.plate_position(event.t))
    return (s.mass * plate_acceleration + s.stiffness * event.x) / s.F_s


def classic_law_stops(solution: Solution) -> list[Event]:
    """The reference's reversals at which the classic Coulomb law would stick instead.

    A reversal's force to stick exceeds F_k (else the paper's law would have stuck); those
    within F_s are where the two laws part.
    """
    s = solution.scenario
    return [e for e in solution.events if e.kind == "reversal" and abs(force_to_stick(s, e)) <= 1.0]
