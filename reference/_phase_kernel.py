"""Compiled core of the exact solver: one phase transition at a time.

Everything is dimensionless (paper, section 3): time tau = omega t, position
xi = x / x_s, velocity xi' = dxi/dtau, forces in units of F_s. The plate moves as
xi_b = alpha sin(Omega tau).

A phase is described by its start (tau_s, xi_s, v_s), its kind (``STICK``, or the sign of
the relative velocity while sliding) and, for a stick, the offset lam = xi - xi_b.
`next_transition` returns where the phase ends and which phase follows; the callers only
loop over it. Every function is a closed form of the paper except the slide end, which is
a root of a two-frequency function found by certified stepping (see `_slide_end`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

STICK = 0
#: Status codes returned by the kernels.
REACHED_END = 0
CAPACITY_FULL = 1
ROOT_FAILED = 2

_TWO_PI = 2.0 * math.pi
#: Safety cap on certified steps in one slide; a slide needs ~10 steps (quadratic
#: convergence near a simple root), a near-grazing one a few hundred.
_MAX_STEPS = 200_000
#: A zero of the relative velocity is accepted once |u| <= _ROOT_TOL * scale (a few ulps
#: of the terms of u) or when the next certified step no longer moves tau: the time error
#: is then ~1e-15 of the natural period at a simple root.
_ROOT_TOL = 1e-15
#: Below this certified step (in tau) a slide end near Omega = 1 also tries the beat bound
#: of u (see `_slide_end`): it only helps where the steps crawl.
_BEAT_STEP = 1e-3
#: The beat bound is tried only where it is this much below M2 (|Omega - 1| <~ 1e-6): there
#: the M2 steps would grow by a factor of only 1 + sqrt(beat / M2) a step and need more than
#: ~30,000 to cross a slide that starts from a 1e-12 departure; elsewhere they converge
#: unaided, and the steps (so the event times, to the last bit) are the M2 ones.
_BEAT_REGIME = 1e-6
#: A stick whose required friction is this close to a bound (in units of F_s) starts on it.
BOUND_TOL = 1e-12

_jit = numba.njit(cache=True, nogil=True)


@_jit
def stick_exit(alpha, Om, lam, tau_s, tau_limit):
    """End of a stick that began at ``tau_s`` with offset ``lam`` (eqs. 7, 11, 12a/b).

    During a stick the friction needed is f(tau) = alpha (1 - Omega^2) sin(Omega tau)
    + lam (eq. 7, in units of F_s). The stick ends at the first tau >= tau_s where f
    leaves [-1, 1] *outward*: f = +1 with f' > 0 (eq. 12a) or f = -1 with f' < 0 (eq. 12b);
    a tangential touch (|sin| = 1 exactly) does not end it. This is the paper's
    sticking end-time criterion (section 3.1, appendix) written for any lam and sign of
    1 - Omega^2.

    Returns
    -------
    (tau_e, bound) : (float, float)
        Exit time and the bound reached (+1.0 or -1.0); (inf, 0.0) when the stick lasts
        beyond ``tau_limit`` (e.g. resonant locking, Omega = 1, where f = lam).
    """
    a = alpha * (1.0 - Om * Om)
    best = math.inf
    bound = 0.0
    if a == 0.0:
        return best, bound
    phase_s = Om * tau_s
    f_s = a * math.sin(phase_s) + lam
    for b in (1.0, -1.0):
        q = (b - lam) / a
        if not (-1.0 < q < 1.0):
            continue
        root = math.asin(q)
        # outward crossing: f' = a Omega cos(Omega tau) has the sign of b
        theta = root if b * a > 0.0 else math.pi - root
        delta = (theta - phase_s) % _TWO_PI
        # a stick that starts exactly on the bound and moving outward ends at once
        if delta > _TWO_PI - 1e-9 and abs(f_s - b) <= BOUND_TOL:
            delta = 0.0
        tau_e = tau_s + delta / Om
        if tau_e < best:
            best = tau_e
            bound = b
    if best > tau_limit:
        return math.inf, 0.0
    return best, bound


@_jit
def slide_state(eta, sf, tau_s, xi_s, v_s, tau):
    """Position and velocity in a slide with friction ``sf * eta`` (eq. 14).

    xi'' + xi = sf eta gives xi = sf eta + c1 cos(theta) + c2 sin(theta),
    theta = tau - tau_s, with c1 = xi_s - sf eta and c2 = v_s.
    """
    c1 = xi_s - sf * eta
    th = tau - tau_s
    c = math.cos(th)
    s = math.sin(th)
    return sf * eta + c1 * c + v_s * s, -c1 * s + v_s * c


@_jit
def _slide_end(alpha, Om, eta, sf, tau_s, xi_s, v_s, from_rest, tau_limit):
    """First zero of the relative velocity strictly after the start of a slide.

    u(tau) = xi'(tau) - alpha Omega cos(Omega tau) is a sum of two sinusoids (frequencies
    1 and Omega). While sliding, u has the sign sigma = -sf (friction opposes it). Each
    step is *certified*: with M2 >= |u''| everywhere, sigma u(tau + h) >=
    sigma u + sigma u' h - M2 h^2 / 2, so stepping to the first root of that bound cannot
    jump over a zero, however close to grazing. Near a simple zero the steps converge
    quadratically (like Newton's method, but always from the inside).

    A slide that starts at relative rest (``from_rest``; u = 0 at tau_s) must not re-find
    the zero it starts from: the first step uses the known direction of departure from the
    Taylor expansion of u at tau_s, to first order (u') or, when u' vanishes (eta = 1 at
    breakaway), to second order (u''), each with a certified remainder bound.

    Returns
    -------
    (tau_e, status) : (float, int)
        The zero (status 0), or (inf, 0) if none before ``tau_limit``, or status
        ``ROOT_FAILED`` if the step cap was hit.
    """
    sigma = -sf
    c1 = xi_s - sf * eta
    c2 = v_s
    r = math.sqrt(c1 * c1 + c2 * c2)
    m2 = r + alpha * Om**3
    scale = r + alpha * Om + 1.0
    tol = _ROOT_TOL * scale
    beat = abs(Om * Om - 1.0) * alpha * Om  # bound of u'' + u
    tau = tau_s
    if from_rest:
        # u'(tau_s) and u''(tau_s) of the new slide
        du0 = sigma * (-c1 + alpha * Om * Om * math.sin(Om * tau_s))
        ddu0 = sigma * (-c2 + alpha * Om**3 * math.cos(Om * tau_s))
        m3 = r + alpha * Om**4
        h = 0.0
        if du0 > 0.0 and m2 > 0.0:
            h = du0 / m2  # sign certain on (0, 2 u'/M2)
        if ddu0 > 0.0 and m3 > 0.0 and du0 > -tol:
            h = max(h, ddu0 / m3)  # sign certain on (0, 3 u''/M3) when u' ~ 0
        if h == 0.0:
            h = 1e-12  # degenerate departure (both derivatives vanish): creep off
        tau = tau_s + h
    for _ in range(_MAX_STEPS):
        if tau > tau_limit:
            return math.inf, 0
        th = tau - tau_s
        c = math.cos(th)
        s = math.sin(th)
        ob = Om * tau
        su = sigma * (-c1 * s + c2 * c - alpha * Om * math.cos(ob))
        du = sigma * (-(c1 * c + c2 * s) + alpha * Om * Om * math.sin(ob))
        # a zero is reached only while u is heading to it (du <= 0): right after a start
        # at relative rest u is tiny but leaving zero, and that zero is the start itself
        if su <= tol and du <= 0.0:
            return tau, 0
        disc = math.sqrt(du * du + 2.0 * m2 * max(su, 0.0))
        step = (du + disc) / m2 if du >= 0.0 else 2.0 * su / (disc - du)
        if step < _BEAT_STEP and beat < _BEAT_REGIME * m2:
            # Near Omega = 1 the two sinusoids of u nearly cancel and |u''| << M2, so the
            # step above crawls (to one ulp a step, where u is below rounding). w = sigma u
            # obeys w'' = -w + g, |g| <= beat (the frequency-Omega part times Omega^2 - 1),
            # hence for 0 <= s <= pi w(s) >= (w + beat) cos s + w' sin s - beat, w >= 0
            # while sliding: certified up to the first root of that bound.
            big = max(su, 0.0) + beat
            reach = math.atan2(du, big) + math.acos(beat / math.hypot(big, du))
            step = max(step, min(reach, math.pi))
        if tau + step == tau:  # the next certified step is below one ulp of tau
            if du <= 0.0:
                return tau, 0
            tau = np.nextafter(tau, math.inf)
        else:
            tau += step
    return tau, ROOT_FAILED


@_jit
def next_transition(alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, from_rest, tau_limit):
    """The end of the current phase and the phase that follows it.

    Parameters
    ----------
    kind : int
        ``STICK`` (0), or +1 / -1: the sign of the relative velocity in a slide.
    tau_s, xi_s, v_s, lam : float
        Start of the phase; ``lam`` (stick offset) is used by a stick only.
    from_rest : bool
        The slide starts at relative rest (after a slip or a reversal).

    Returns
    -------
    (status, tau_e, kind_new, xi_e, v_e, lam_new)
        ``status`` 0 with ``tau_e = inf`` when the phase outlasts ``tau_limit``.
        After a slide the next phase is a stick if the friction needed to stick at the
        zero of the relative velocity is within the kinetic bound, |f| <= eta (eq. 15,
        the paper's modified Coulomb law, eq. 1); otherwise the slide reverses. After a
        stick comes a slide whose friction keeps the sign of the bound reached
        (relative velocity sign criterion, section 3.2).
    """
    if kind == STICK:
        tau_e, bound = stick_exit(alpha, Om, lam, tau_s, tau_limit)
        if tau_e == math.inf:
            return 0, tau_e, kind, xi_s, v_s, lam
        ob = Om * tau_e
        return 0, tau_e, int(-bound), alpha * math.sin(ob) + lam, alpha * Om * math.cos(ob), 0.0
    sf = -float(kind)
    tau_e, status = _slide_end(alpha, Om, eta, sf, tau_s, xi_s, v_s, from_rest, tau_limit)
    if status != 0 or tau_e == math.inf:
        return status, tau_e, kind, xi_s, v_s, lam
    xi_e, v_e = slide_state(eta, sf, tau_s, xi_s, v_s, tau_e)
    ob = Om * tau_e
    f = xi_e - alpha * Om * Om * math.sin(ob)  # friction needed to stick (eq. 15)
    if abs(f) <= eta:
        return 0, tau_e, STICK, xi_e, alpha * Om * math.cos(ob), xi_e - alpha * math.sin(ob)
    return 0, tau_e, -1 if f > 0.0 else 1, xi_e, v_e, 0.0


@_jit
def run_phases(alpha, Om, eta, tau_end, kind, tau_s, xi_s, v_s, lam, from_rest, out):
    """Follow the motion to ``tau_end``, writing each *new* phase into ``out``.

    ``out`` is a (capacity, 6) array of rows (tau_s, kind, xi_s, v_s, lam, from_rest).
    Returns (status, rows written); with ``CAPACITY_FULL`` the caller resumes from the
    last row written.
    """
    n = 0
    cap = out.shape[0]
    while n < cap:
        status, tau_e, k, xi, v, lm = next_transition(
            alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, from_rest, tau_end
        )
        if status != 0:
            return status, n
        if tau_e >= tau_end:  # beyond the horizon (inf), or exactly on it: not inside it
            return REACHED_END, n
        from_rest = kind == STICK or k != STICK
        kind, tau_s, xi_s, v_s, lam = k, tau_e, xi, v, lm
        out[n, 0] = tau_s
        out[n, 1] = kind
        out[n, 2] = xi_s
        out[n, 3] = v_s
        out[n, 4] = lam
        out[n, 5] = from_rest
        n += 1
    return CAPACITY_FULL, n


def empty_rows(capacity: int) -> np.ndarray:
    """A phase table of ``capacity`` rows for `run_phases`."""
    return np.empty((capacity, 6))
