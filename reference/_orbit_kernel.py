"""Compiled core of the long-term layer: the Poincare map at the surface period.

`settle` follows the motion one surface period at a time with the phase kernel
(`reference._phase_kernel.next_transition`), records the sections (xi, xi') at
tau0 + n T_b and asks `find_orbit` after each period whether they have settled: sections
repeating to a tolerance, or contracting geometrically onto an orbit with a small
extrapolated tail. Dimensionless throughout, as the phase kernel.
"""

from __future__ import annotations

import math

from ._phase_kernel import _TWO_PI, STICK, _jit, next_transition, slide_state

#: How `settle` found the orbit: not at all, sections repeating to ``tol``, or sections
#: contracting geometrically onto it with the extrapolated remaining distance below
#: ``tol_extrap``.
NOT_SETTLED = 0
REPEATED = 1
CONTRACTING = 2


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
    sections,
    stick_time,
    stick_starts,
    reversals,
):
    """Follow the motion surface period by surface period until it settles (Poincare map).

    Writes the state (xi, xi') at tau0 + n T_b into ``sections[n]`` (shape (N + 1, 2)),
    the time spent sticking during period n into ``stick_time[n]``, the number of
    sticks begun in it into ``stick_starts[n]`` and of reversals (a slide turning into the
    opposite slide) into ``reversals[n]``, and after each period asks `find_orbit`
    whether the sections have settled; stops at the first orbit or after N periods.
    Keeps O(1) memory whatever the number of events.

    Returns
    -------
    (status, n, p, start, how)
        ``status`` 0 or ``ROOT_FAILED``; ``n`` the periods followed; the rest as
        `find_orbit` returns them for sections 0..n.
    """
    period = _TWO_PI / Om
    n_periods = stick_time.shape[0]
    tau_s = tau0
    for n in range(n_periods + 1):
        t_sec = tau0 + n * period
        # state at the section, from the current phase
        if kind == STICK:
            ob = Om * t_sec
            sections[n, 0] = alpha * math.sin(ob) + lam
            sections[n, 1] = alpha * Om * math.cos(ob)
        else:
            sections[n, 0], sections[n, 1] = slide_state(eta, -float(kind), tau_s, xi_s, v_s, t_sec)
        p, start, how = find_orbit(sections, stick_starts, n, max_multiple, tol, tol_extrap)
        if how != NOT_SETTLED or n == n_periods:
            return 0, n, p, start, how
        t_next = t_sec + period
        stuck = 0.0
        starts = 0
        turns = 0
        t_from = t_sec
        while True:
            status, tau_e, k, xi, v, lm = next_transition(
                alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, from_rest, t_next
            )
            if status != 0:
                return status, n, 0, -1, NOT_SETTLED
            end = min(tau_e, t_next)
            if kind == STICK:
                stuck += end - t_from
            if tau_e == math.inf:
                break
            from_rest = kind == STICK or k != STICK
            if kind != STICK and k != STICK:
                turns += 1
            kind, tau_s, xi_s, v_s, lam = k, tau_e, xi, v, lm
            if kind == STICK:
                starts += 1
            t_from = tau_e
        stick_time[n] = stuck
        stick_starts[n] = starts
        reversals[n] = turns
    return 0, n_periods, 0, -1, NOT_SETTLED
