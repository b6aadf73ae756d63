"""Compiled core of the long-term layer: the Poincare map at the surface period.

`settle` follows the motion one surface period at a time
(`reference._poincare_kernel.follow`), records the sections (xi, xi') at tau0 + n T_b and
asks `find_orbit` after each period whether they have settled: sections repeating to a
tolerance, or contracting geometrically onto an orbit with a small extrapolated tail.
Once the transient has shaped up it also *shoots* (`reference._shooting_kernel.shoot`):
Newton's method from the current section for a periodic orbit, which the motion has
settled onto when the orbit is stable by its multipliers and the motion approaches it
with the orbit's events. Dimensionless throughout, as the phase kernel.
"""

from __future__ import annotations

import math

import numpy as np

from ._phase_kernel import _TWO_PI, STICK, _jit
from ._poincare_kernel import REVERSALS, SLIPS, STICKS, follow, state_at
from ._shooting_kernel import FOUND, shoot

#: How `settle` found the orbit: not at all, sections repeating to ``tol``, or sections
#: contracting geometrically onto it with the extrapolated remaining distance below
#: ``tol_extrap``.
NOT_SETTLED = 0
REPEATED = 1
CONTRACTING = 2
SHOT = 3

#: Why `settle` did not settle (its ``reason``): it did (or has not tried), shooting from
#: the sections found no periodic orbit, only unstable ones, a stable one the motion does
#: not approach with the orbit's events, or the events per period never fell into a
#: pattern of at most ``max_multiple`` periods (chaos-like).
SETTLED = 0
NO_ORBIT = 1
UNSTABLE = 2
NOT_APPROACHING = 3
NO_PATTERN = 4
#: The first period at which `settle` shoots, and the factor between attempts: the events
#: of a transient take a few periods to fall into their pattern, and each attempt costs
#: ~20-30 maps of p periods, so later ones are spaced out.
FIRST_SHOT = 3
SHOT_SPACING = 1.5


@_jit
def _dist(sections, i, j):
    return abs(sections[i, 0] - sections[j, 0]) + abs(sections[i, 1] - sections[j, 1])


@_jit
def _repeats(sections, n, q, tol):
    """The last q sections 0..n each lie within ``tol`` of the one q periods earlier."""
    for j in range(q):
        if _dist(sections, n - j, n - j - q) > tol:
            return False
    return True


@_jit
def find_orbit(sections, stick_starts, n, max_multiple, tol, tol_extrap):
    """Smallest period multiple p of an orbit the sections 0..n have settled onto.

    Sections repeat when the last p each lie within ``tol`` of the one p periods earlier.
    They contract when, at the orbit's phase, three successive distances d0 < d1 < d2
    (d_j = |s_(n - jp) - s_(n - (j+1)p)|) shrink by steady ratios (within 25 % of each
    other) and the geometric tail d0 r / (1 - r) -- how far the sections still have to
    go -- is within ``tol_extrap``; the number of sticks begun in each of the last p
    periods must then equal that of the p before (the regime is no longer changing), and
    the period reported is the smallest divisor of p the last sections already fit (to
    twice their distance from the orbit, d0 / (1 - r) each).

    Returns
    -------
    (p, start, how)
        ``how`` is ``REPEATED`` (``start``: first period of the periodic tail),
        ``CONTRACTING`` (``start = n``) or ``NOT_SETTLED`` (p = 0, start = -1).
    """
    for p in range(1, max_multiple + 1):
        if n - 2 * p + 1 < 0:
            break
        if _repeats(sections, n, p, tol):
            start = n - p
            while start - p >= 0 and _dist(sections, start, start - p) <= tol:
                start -= 1
            return p, max(start - p + 1, 0), REPEATED
    for p in range(1, max_multiple + 1):
        if n - 3 * p < 0 or n - 2 * p < 0:
            break
        d0 = _dist(sections, n, n - p)
        d1 = _dist(sections, n - p, n - 2 * p)
        d2 = _dist(sections, n - 2 * p, n - 3 * p)
        if not (d0 < d1 < d2):
            continue
        r0, r1 = d0 / d1, d1 / d2
        r = max(r0, r1)
        if abs(r0 - r1) > 0.25 * r or d0 * r / (1.0 - r) > tol_extrap:
            continue
        same = True
        for j in range(p):
            if stick_starts[n - 1 - j] != stick_starts[n - 1 - j - p]:
                same = False
                break
        if same:
            # each of the last p sections is within tail / r of its orbit point
            return _smallest_period(sections, n, p, 2.0 * d0 / (1.0 - r)), n, CONTRACTING
    return 0, -1, NOT_SETTLED


@_jit
def _smallest_period(sections, n, p, tol):
    """The smallest divisor q of p for which the last q sections each lie within ``tol``
    of the one q periods earlier: a spiral onto a period-1 orbit may show its steady
    contraction only at a stride p > 1."""
    for q in range(1, p):
        if p % q == 0 and _repeats(sections, n, q, tol):
            return q
    return p


@_jit
def _pattern(stick_starts, reversals, slips, n, p):
    """The events of the last 2p periods before section n repeat at stride p."""
    if n < 2 * p:
        return False
    for j in range(p):
        a, b = n - 1 - j, n - 1 - j - p
        if (
            stick_starts[a] != stick_starts[b]
            or reversals[a] != reversals[b]
            or slips[a] != slips[b]
        ):
            return False
    return True


@_jit
def _try_orbit(
    alpha, Om, eta, t_sec, p, stuck, sections, n, stick_starts, reversals, slips, tol, out
):
    """Shoot for an orbit of p periods from section n and decide whether the motion has
    settled onto it: the orbit is found and stable (every multiplier inside the unit circle,
    or on it only for a continuous stick, whose neighbours are sticking cycles too, eq. 16),
    its events per p periods are those of the motion's last p periods, and the motion's
    section n is closer to it than section n - p was. Returns a reason code."""
    if shoot(alpha, Om, eta, t_sec, p, stuck, sections[n, 0], sections[n, 1], tol, out) != FOUND:
        return NO_ORBIT
    rho = max(math.hypot(out[4], out[5]), math.hypot(out[6], out[7]))
    sticking = out[9] == 0.0 and out[10] == 0.0 and out[11] == 0.0 and out[0] == 1.0
    if not (rho < 1.0 or sticking):
        return UNSTABLE
    q = int(out[3])
    if n < q:
        return NOT_APPROACHING
    sticks = 0
    turns = 0
    slid = 0
    for j in range(q):
        sticks += stick_starts[n - 1 - j]
        turns += reversals[n - 1 - j]
        slid += slips[n - 1 - j]
    if sticks != out[10] or turns != out[11] or slid != out[9]:
        return NOT_APPROACHING
    d_now = abs(sections[n, 0] - out[1]) + abs(sections[n, 1] - out[2])
    d_before = abs(sections[n - q, 0] - out[1]) + abs(sections[n - q, 1] - out[2])
    if not (d_now < d_before or d_now <= tol):
        return NOT_APPROACHING
    return SETTLED


@_jit
def settle(
    alpha,
    Om,
    eta,
    tau0,
    kind,
    xi_s,
    v_s,
    lam,
    from_rest,
    max_multiple,
    tol,
    tol_extrap,
    tol_orbit,
    sections,
    stick_time,
    stick_starts,
    reversals,
    slips,
    orbit,
):
    """Follow the motion surface period by surface period until it settles (Poincare map).

    Writes the state (xi, xi') at tau0 + n T_b into ``sections[n]`` (shape (N + 1, 2)),
    the time spent sticking during period n into ``stick_time[n]``, the number of sticks
    begun in it into ``stick_starts[n]``, of reversals (a slide turning into the opposite
    slide) into ``reversals[n]`` and of slips into ``slips[n]``. After each period it asks
    `find_orbit` whether the sections repeat or contract; from period `FIRST_SHOT` on, at
    periods spaced by `SHOT_SPACING`, it shoots from the current section for an orbit of
    one period and of the stride at which the sections come back closest, and the motion
    has settled when `_try_orbit` accepts one (``orbit`` then holds `shoot`'s output, the
    orbit's residual to ``tol_orbit``). Stops at the first orbit or after N periods. Sections
    that settled by repeating or contracting are shot from too, so that ``orbit`` holds
    their orbit (its slot 3, the period, is 0 where Newton's method found none).
    Keeps O(1) memory whatever the number of events.

    Returns
    -------
    (status, n, p, start, how, reason)
        ``status`` 0 or ``ROOT_FAILED``; ``n`` the periods followed; ``p``, ``start``,
        ``how`` as `find_orbit` returns them for sections 0..n, or ``SHOT`` with
        ``start = n``; ``reason`` why it did not settle (``SETTLED`` when it did).
    """
    period = _TWO_PI / Om
    n_periods = stick_time.shape[0]
    counts = np.zeros(3, np.int64)
    next_shot = FIRST_SHOT
    reason = NO_PATTERN
    tau_s = tau0
    for n in range(n_periods + 1):
        t_sec = tau0 + n * period
        sections[n, 0], sections[n, 1] = state_at(
            alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, t_sec
        )
        p, start, how = find_orbit(sections, stick_starts, n, max_multiple, tol, tol_extrap)
        if how != NOT_SETTLED:
            # the orbit the sections settled onto, by shooting from the last: its
            # multipliers, and its smallest period (a contraction seen at a stride p > 1
            # may be a spiral onto an orbit of one period)
            if shoot(alpha, Om, eta, t_sec, p, kind == STICK, sections[n, 0], sections[n, 1],
                     tol_orbit, orbit) != FOUND:  # fmt: skip
                orbit[3] = 0.0
            return 0, n, p, start, how, SETTLED
        if n >= next_shot or (n == n_periods and n >= 2):
            next_shot = max(n + 1, int(SHOT_SPACING * n))
            best, best_d = 0, math.inf
            for q in range(2, max_multiple + 1):
                if _pattern(stick_starts, reversals, slips, n, q):
                    d = abs(sections[n, 0] - sections[n - q, 0]) + abs(
                        sections[n, 1] - sections[n - q, 1]
                    )
                    if d < best_d:
                        best, best_d = q, d
            for q in (1, best):
                if q == 0 or not _pattern(stick_starts, reversals, slips, n, q):
                    continue
                code = _try_orbit(
                    alpha,
                    Om,
                    eta,
                    t_sec,
                    q,
                    kind == STICK,
                    sections,
                    n,
                    stick_starts,
                    reversals,
                    slips,
                    tol_orbit,
                    orbit,
                )
                if code == SETTLED:
                    return 0, n, int(orbit[3]), n, SHOT, SETTLED
                if reason == NO_PATTERN or code > reason:
                    reason = code
        if n == n_periods:
            break
        counts[:] = 0
        status, kind, tau_s, xi_s, v_s, lam, from_rest, stuck, _ = follow(
            alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, from_rest, t_sec, t_sec + period, counts
        )
        if status != 0:
            return status, n, 0, -1, NOT_SETTLED, reason
        stick_time[n] = stuck
        stick_starts[n] = counts[STICKS]
        reversals[n] = counts[REVERSALS]
        slips[n] = counts[SLIPS]
    return 0, n_periods, 0, -1, NOT_SETTLED, reason
