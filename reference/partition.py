"""The exact partition of the (Omega, alpha) plane, beside the paper's Fig. 4 (`maps.region`).

The paper's regions come from two conditions: steady sticking is possible below f0
(eq. 9), and the symmetric sliding cycle above g0 (eq. 22, i.e. eqs. 20-21). The first is
exact: a sticking cycle (eq. 16) is the motion itself. The second checks the cycle only
at its reversals; between them the relative velocity can vanish, and then the closed
form of eq. 19 is no solution -- the block would stick or reverse there. This module
certifies the cycle as a *possible motion*: eqs. 20-21 hold and the relative velocity has
no zero inside a half period, by the solver's own certified stepping
(`reference._phase_kernel._slide_end`, which cannot step over a zero).

Examples
--------
The paper's region-2 example is a possible motion; next to 1/Omega = 3 the closed-form
cycle above g0 often is not:

>>> symmetric_cycle_check(Scenario.from_dimensionless(alpha=8.0, Omega=0.6, eta=0.5)).possible
True
>>> check = symmetric_cycle_check(Scenario.from_dimensionless(alpha=4.277, Omega=1 / 3.15, eta=0.2))
>>> check.holds_eq21, check.possible
(True, False)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import _phase_kernel
from .cycles import SlidingCycle
from .maps import f0
from .scenario import Scenario

__all__ = ["CycleCheck", "cycle_check", "steady_sticking_possible", "symmetric_cycle_check"]


@dataclass(frozen=True)
class CycleCheck:
    """Whether the symmetric sliding cycle (eqs. 18-21) is a possible motion.

    Attributes
    ----------
    holds_eq21 : bool
        Eqs. 20 and 21 hold (alpha >= g0, 1/Omega not an odd integer): the paper's test.
    possible : bool
        Besides, the relative velocity has no zero inside a half period (certified).
    first_zero : float
        Cycle time tau' (from a reversal, tau' = 0) of the first zero of the relative
        velocity on the closed form of eq. 19: pi / Omega (the next reversal) when the
        cycle is possible, less where it is not; NaN without eqs. 20-21.
    """

    holds_eq21: bool
    possible: bool
    first_zero: float


def symmetric_cycle_check(scenario: Scenario) -> CycleCheck:
    """Certify the symmetric sliding cycle of ``scenario`` as a possible motion (or not):
    `cycle_check` of its dimensionless groups."""
    return cycle_check(alpha=scenario.alpha, Omega=scenario.Omega, eta=scenario.eta)


def cycle_check(*, alpha: float, Omega: float, eta: float) -> CycleCheck:
    """Certify the symmetric sliding cycle of (alpha, Omega, eta) as a possible motion.

    On the first half period (eq. 19, friction +F_k, relative velocity u < 0) the cycle
    starts at relative rest at tau' = 0 and ends at the next reversal, tau' = pi / Omega,
    where u' = eta + alpha Omega^2 |sin phi| > 0 (x = 0 there, eq. 18). The solver's
    certified stepping looks for a zero of u on (0, pi / Omega - delta], and none lies in
    the last delta = u'(pi / Omega) / (2 M2) (M2 the stepping's bound on |u''|, so u' > 0
    there: u rises monotonically to its zero at the reversal). The second half period is
    the mirror image (eq. 18), so one half suffices.
    """
    cycle = SlidingCycle.from_groups(alpha=alpha, Omega=Omega, eta=eta)
    if not cycle.exists:
        return CycleCheck(False, False, math.nan)
    Om = Omega
    _, v_start = cycle.state(0.0)
    half = cycle.half_period
    tau_s = cycle.phi / Om  # the plate's phase Omega tau = phi at the cycle's start
    m2 = math.hypot(eta, float(v_start)) + alpha * Om**3  # c1 = 0 - eta, c2 = v (the kernel's)
    rise = eta + alpha * Om**2 * abs(math.sin(cycle.phi))
    delta = 0.5 * rise / m2
    tau_e, status = _phase_kernel._slide_end(
        alpha, Om, eta, 1.0, tau_s, 0.0, float(v_start), True, tau_s + half - delta
    )
    if status != 0:
        raise RuntimeError(
            f"slide end not found on the symmetric cycle of alpha={alpha!r}, "
            f"Omega={Omega!r}, eta={eta!r}"
        )
    if tau_e == math.inf:
        return CycleCheck(True, True, half)
    return CycleCheck(True, False, tau_e - tau_s)


def steady_sticking_possible(scenario: Scenario) -> bool:
    """A sticking cycle exists, alpha < f0(Omega) (eq. 9): exact, the stick is the motion."""
    return bool(scenario.alpha < f0(scenario.Omega))
