"""Compiled shooting: Newton's method on the Poincare map, P^p(s) = s.

The unknown is the section state s at tau0 (see `reference._poincare_kernel`): (xi, xi')
when sliding there, and lam alone when stuck -- a stick forgets the velocity (the block
rides the plate, eq. 5), so a stuck section is one-dimensional and Newton runs on lam.
A sliding section of an orbit that sticks somewhere is two-dimensional, but its map has
rank one (everything passes through a stick's lam): its Jacobian's determinant is zero
and the multipliers are its trace and 0.

The Jacobian of P^p is taken by central differences on the exact map (step
``FD_STEP (1 + alpha)``): between events the map is the closed form of eq. 14 and the
events are located to ~1e-15 (`reference._phase_kernel`), so the differences are
accurate to ~1e-9 relative, and the test suite checks them against the closed-form
monodromy of the symmetric sliding cycle. Where the two sides of a difference do not have
the same events (the step straddles a switch of the event sequence), the one-sided
difference on the side that keeps the base point's events is used.
"""

from __future__ import annotations

import math

import numpy as np

from ._phase_kernel import _jit
from ._poincare_kernel import STICKS, poincare

#: Outcomes of `shoot` (its own codes, not the phase kernel's statuses).
FOUND = 0
ROOT_FAILED = 1
NO_CONVERGENCE = 2
NONSMOOTH = 3
SINGULAR = 4
#: Newton iterations at most (from a shaped-up transient it converges in 3-9; a start
#: that needs more is not near an orbit, and a later section is tried instead).
MAX_ITERATIONS = 15
#: After this many iterations a residual still above ``STALL (1 + alpha)`` is no quadratic
#: convergence onto an orbit: Newton's method stops (the further iterations cost ~5 maps
#: of p periods each, and a later section is tried instead).
STALL_ITERATIONS = 8
STALL = 1e-6
#: Halvings of a Newton step that does not decrease the residual, at most.
BACKTRACKS = 8
#: Finite-difference step in units of (1 + alpha): central differences err by ~step^2
#: times the map's third derivative (O(1) here) and by ~1e-15 / step from the event
#: location, both ~1e-12..1e-9 of the Jacobian.
FD_STEP = 1e-6
#: Newton stops once the residual |P^p(s) - s| is this small, in units of (1 + alpha) (a
#: few ulps of the state), or once a step no longer moves s.
NEWTON_TOL = 1e-13
#: A Newton step longer than this (units of 1 + alpha) is cut to it: it keeps the
#: iterates on the sheet of the map where they started.
MAX_STEP = 0.5
#: Slots of the ``out`` array `shoot` fills.
OUT_SIZE = 16


@_jit
def _map(alpha, Om, eta, tau0, p, stuck, xi, v, counts):
    """P^p of (stuck, xi, v) at tau0 (`poincare`), with ``counts`` reset to its events."""
    counts[:] = 0
    return poincare(alpha, Om, eta, tau0, p, stuck, xi, v, counts)


@_jit
def _same(a, b):
    """The two event counters hold the same counts."""
    return a[0] == b[0] and a[1] == b[1] and a[2] == b[2]


@_jit
def _jacobian(alpha, Om, eta, tau0, p, stuck, xi, v, base, h, jac):
    """Central differences of the end state of P^p with respect to (xi, v) (v not when
    stuck: then column 0 is d(end)/d(lam)); a side whose events differ from ``base``
    falls back to the one-sided difference. Returns False where neither side keeps them."""
    counts = np.zeros(3, np.int64)
    plate_v = alpha * Om * math.cos(Om * tau0)
    for j in range(1 if stuck else 2):
        ends = np.empty((2, 2))
        ok = np.zeros(2, np.bool_)
        for k in range(2):
            sgn = 1.0 if k == 0 else -1.0
            x1 = xi + sgn * h if j == 0 else xi
            v1 = v + sgn * h if j == 1 else v
            if stuck:
                v1 = plate_v
            status, st, xe, ve, _, _ = _map(alpha, Om, eta, tau0, p, stuck, x1, v1, counts)
            ok[k] = status == 0 and st == stuck and _same(counts, base)
            ends[k, 0], ends[k, 1] = xe, ve
        if ok[0] and ok[1]:
            jac[0, j] = (ends[0, 0] - ends[1, 0]) / (2.0 * h)
            jac[1, j] = (ends[0, 1] - ends[1, 1]) / (2.0 * h)
        else:
            status, _, x0, v0, _, _ = _map(alpha, Om, eta, tau0, p, stuck, xi, v, counts)
            if ok[0]:
                jac[0, j] = (ends[0, 0] - x0) / h
                jac[1, j] = (ends[0, 1] - v0) / h
            elif ok[1]:
                jac[0, j] = (x0 - ends[1, 0]) / h
                jac[1, j] = (v0 - ends[1, 1]) / h
            else:
                return False
    return True


@_jit
def _multipliers(jac, stuck, sticks, out):
    """Eigenvalues of the monodromy into out[4:8] (re, im, re, im), largest first."""
    if stuck:
        tr, det = jac[0, 0], 0.0  # d lam_end / d lam; the velocity is forgotten
    else:
        tr = jac[0, 0] + jac[1, 1]
        det = 0.0 if sticks > 0 else jac[0, 0] * jac[1, 1] - jac[0, 1] * jac[1, 0]
    disc = 0.25 * tr * tr - det
    if disc >= 0.0:
        r = math.sqrt(disc)
        a, b = 0.5 * tr + r, 0.5 * tr - r
        if abs(b) > abs(a):
            a, b = b, a
        out[4], out[5], out[6], out[7] = a, 0.0, b, 0.0
    else:
        r = math.sqrt(-disc)
        out[4], out[5], out[6], out[7] = 0.5 * tr, r, 0.5 * tr, -r


@_jit
def shoot(alpha, Om, eta, tau0, p, stuck, xi, v, tol, out):
    """Newton's method for a periodic orbit of p surface periods through a section at tau0.

    Starts from the section state (stuck, xi, xi'); a start whose image lands in the other
    kind of state (stuck / sliding) moves to that image, at most twice. Converges when the
    residual |P^p(s) - s| (|dxi| + |dxi'|) is below ``NEWTON_TOL (1 + alpha)``; the orbit is
    *found* when the residual is within ``tol``. The orbit's smallest period is then
    looked for among the divisors of p.

    ``out`` (`OUT_SIZE` floats) receives: 0 stuck, 1 xi, 2 xi', 3 p, 4-7 the multipliers
    (re, im of the largest, then of the other), 8 residual, 9-11 slips, sticks and
    reversals per orbit, 12 time stuck per orbit, 13 the smallest decision margin
    | |f| - eta | of the orbit (see `reference._poincare_kernel.follow`), 14 iterations.

    Returns
    -------
    int
        ``FOUND``, ``ROOT_FAILED``, ``NO_CONVERGENCE`` (the residual stopped decreasing or
        the start kept changing kind), ``NONSMOOTH`` (no difference keeps the events) or
        ``SINGULAR`` (a multiplier at 1: a family of orbits, no isolated one).
    """
    scale = 1.0 + alpha
    h = FD_STEP * scale
    plate_v = alpha * Om * math.cos(Om * tau0)
    counts = np.zeros(3, np.int64)
    trial = np.zeros(3, np.int64)
    jac = np.zeros((2, 2))
    flips = 0
    it = 0
    while True:
        status, st, xe, ve, stuck_time, margin = _map(alpha, Om, eta, tau0, p, stuck, xi, v, counts)
        if status != 0:
            return ROOT_FAILED
        if st == stuck:
            break
        flips += 1
        if flips > 2:
            return NO_CONVERGENCE
        stuck, xi, v = st, xe, ve
    if stuck:
        v = plate_v
    res = abs(xe - xi) + abs(ve - v)
    while res > NEWTON_TOL * scale and it < MAX_ITERATIONS:
        if it >= STALL_ITERATIONS and res > STALL * scale:
            break
        it += 1
        if not _jacobian(alpha, Om, eta, tau0, p, stuck, xi, v, counts, h, jac):
            return NONSMOOTH
        r0, r1 = xe - xi, ve - v
        if stuck:
            slope = jac[0, 0] - 1.0
            if slope == 0.0:
                return SINGULAR
            d0, d1 = -r0 / slope, 0.0
        else:
            a, b = jac[0, 0] - 1.0, jac[0, 1]
            c, d = jac[1, 0], jac[1, 1] - 1.0
            det = a * d - b * c
            if det == 0.0:
                return SINGULAR
            d0, d1 = (-d * r0 + b * r1) / det, (c * r0 - a * r1) / det
        size = abs(d0) + abs(d1)
        if size > MAX_STEP * scale:
            d0, d1 = d0 * MAX_STEP * scale / size, d1 * MAX_STEP * scale / size
        if abs(d0) + abs(d1) <= 1e-16 * scale:
            break
        # backtracking: halve the step until the residual decreases
        accepted = False
        for _ in range(BACKTRACKS):
            x1, v1 = xi + d0, (plate_v if stuck else v + d1)
            status, st, xt, vt, stt, mt = _map(alpha, Om, eta, tau0, p, stuck, x1, v1, trial)
            if status != 0:
                return ROOT_FAILED
            if st == stuck:
                rt = abs(xt - x1) + abs(vt - v1)
                if rt < res:
                    accepted = True
                    break
            d0, d1 = 0.5 * d0, 0.5 * d1
        if not accepted:
            break
        xi, v, xe, ve, res, stuck_time, margin = x1, v1, xt, vt, rt, stt, mt
        counts[:] = trial
    out[14] = it
    if not res <= tol:
        return NO_CONVERGENCE
    # the smallest period: the first divisor q of p the orbit already repeats at
    for q in range(1, p + 1):
        if p % q == 0:
            status, st, xq, vq, stuck_time, margin = _map(
                alpha, Om, eta, tau0, q, stuck, xi, v, counts
            )
            if status == 0 and st == stuck and abs(xq - xi) + abs(vq - v) <= tol:
                p = q
                out[8] = abs(xq - xi) + abs(vq - v)
                break
    if not _jacobian(alpha, Om, eta, tau0, p, stuck, xi, v, counts, h, jac):
        return NONSMOOTH
    out[0] = 1.0 if stuck else 0.0
    out[1], out[2], out[3] = xi, v, p
    _multipliers(jac, stuck, counts[STICKS], out)
    out[9], out[10], out[11] = counts[0], counts[1], counts[2]
    out[12], out[13] = stuck_time, margin
    return FOUND
