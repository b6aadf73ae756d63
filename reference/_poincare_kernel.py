"""Compiled Poincare map at the surface period: follow the phases from one section to the next.

A *section state* is the motion at tau0 + n T_b (T_b = 2 pi / Omega): stuck, with the
block riding the plate (xi = alpha sin(Omega tau) + lam, eq. 5 -- one number, lam), or
sliding with (xi, xi'). `follow` advances the phase kernel
(`reference._phase_kernel.next_transition`) to a time and counts the events by kind;
`poincare` is the map P^p from one section state to the one p surface periods later.
Dimensionless throughout, as the phase kernel.
"""

from __future__ import annotations

import math

from ._phase_kernel import STICK, _jit, next_transition, slide_state

#: Indices of the event counters `follow` adds to.
SLIPS = 0
STICKS = 1
REVERSALS = 2


@_jit
def follow(alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, from_rest, t_from, t_next, counts):
    """Follow the phases from ``t_from`` (inside the current one, begun at ``tau_s``) up to
    ``t_next``.

    Adds the events before ``t_next`` to ``counts`` (``SLIPS``: stick -> slide, ``STICKS``:
    slide -> stick, ``REVERSALS``: slide -> opposite slide).

    Returns
    -------
    (status, kind, tau_s, xi_s, v_s, lam, from_rest, stuck, margin)
        The phase in progress at ``t_next``; ``stuck`` the time spent sticking in
        [t_from, t_next]; ``margin``
        the smallest | |f| - eta | at a zero of the relative velocity (f the friction
        needed to stick there, eq. 15: how far each stick-or-reverse decision is from
        going the other way; inf without one). ``status`` is the kernel's.
    """
    stuck = 0.0
    margin = math.inf
    while True:
        status, tau_e, k, xi, v, lm = next_transition(
            alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, from_rest, t_next
        )
        if status != 0:
            return status, kind, tau_s, xi_s, v_s, lam, from_rest, stuck, margin
        end = min(tau_e, t_next)
        if kind == STICK:
            stuck += end - max(t_from, tau_s)  # the first phase counts from t_from
        if tau_e >= t_next:
            return 0, kind, tau_s, xi_s, v_s, lam, from_rest, stuck, margin
        if kind == STICK:
            counts[SLIPS] += 1
        else:
            f = xi - alpha * Om * Om * math.sin(Om * tau_e)  # friction needed to stick
            margin = min(margin, abs(abs(f) - eta))
            counts[STICKS if k == STICK else REVERSALS] += 1
        from_rest = kind == STICK or k != STICK
        kind, tau_s, xi_s, v_s, lam = k, tau_e, xi, v, lm


@_jit
def state_at(alpha, Om, eta, kind, tau_s, xi_s, v_s, lam, tau):
    """(xi, xi') at ``tau`` in the phase (kind, tau_s, xi_s, v_s, lam) (eqs. 5 and 14)."""
    if kind == STICK:
        ob = Om * tau
        return alpha * math.sin(ob) + lam, alpha * Om * math.cos(ob)
    return slide_state(eta, -float(kind), tau_s, xi_s, v_s, tau)


@_jit
def poincare(alpha, Om, eta, tau0, p, stuck, xi, v, counts):
    """The section state p surface periods after (stuck, xi, xi') at ``tau0``: P^p.

    A stuck state restarts the stick with lam = xi - alpha sin(Omega tau0) (xi' is the
    plate's); a sliding one the slide against its relative velocity. ``counts`` receives
    the events by kind.

    Returns
    -------
    (status, stuck, xi, v, stuck_time, margin)
        As `follow`; ``stuck_time`` the time spent sticking in the p periods.
    """
    ob = Om * tau0
    if stuck:
        kind, lam = STICK, xi - alpha * math.sin(ob)
    else:
        kind, lam = (1 if v - alpha * Om * math.cos(ob) > 0.0 else -1), 0.0
    t_end = tau0 + p * (2.0 * math.pi / Om)
    status, k, ts, xs, vs, lm, _, stuck_time, margin = follow(
        alpha, Om, eta, kind, tau0, xi, v, lam, False, tau0, t_end, counts
    )
    xe, ve = state_at(alpha, Om, eta, k, ts, xs, vs, lm, t_end)
    return status, k == STICK, xe, ve, stuck_time, margin
