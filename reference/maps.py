"""Closed forms of the paper: where sticking and sliding limit cycles can exist.

All functions are vectorised over numpy arrays (scalars in, numpy scalars out). Their
dimensionless arguments are keyword-only, in the order alpha, Omega, eta (lam after them),
so that none can be swapped silently.

Examples
--------
>>> float(f0(0.5))
1.3333333333333333
>>> round(eta_bar(), 4)
0.8264
>>> region(alpha=[1.0, 0.1, 3.0], Omega=[0.5, 2.0, 0.5], eta=0.85).tolist()
[1, 1, 3]
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

__all__ = [
    "REGION_NAMES",
    "eta_bar",
    "f",
    "f0",
    "g0",
    "omega_c",
    "region",
]

#: The four regions of the (Omega, alpha) plane of Fig. 4.
REGION_NAMES = {
    1: "stick only",
    2: "slide only",
    3: "stick-slip only",
    4: "stick or slide",
}

FloatArray = NDArray[np.float64]


def f(*, Omega: ArrayLike, lam: ArrayLike) -> FloatArray:
    """Largest alpha for endless sticking with offset lam: (1 - |lam|) / |1 - Omega^2| (eq. 8).

    Infinite at Omega = 1 (resonant locking) and NaN where |lam| >= 1 (no stick at all).
    """
    Omega, lam = np.asarray(Omega, float), np.asarray(lam, float)
    with np.errstate(divide="ignore"):
        out = (1.0 - np.abs(lam)) / np.abs(1.0 - Omega**2)
    return np.where(np.abs(lam) < 1.0, out, np.nan)


def f0(Omega: ArrayLike) -> FloatArray:
    """The boundary of region 1, f0(Omega) = 1 / |1 - Omega^2| (eq. 9): endless sticking
    is possible from some initial state iff alpha < f0."""
    return f(Omega=Omega, lam=0.0)


def omega_c(*, alpha: ArrayLike, lam: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The band Omega_c1 <= Omega <= Omega_c2 of endless sticking for given alpha, lam (eq. 10).

    Omega_c1 = sqrt(1 - (1 - |lam|) / alpha) when alpha > 1 - |lam|, else 0;
    Omega_c2 = sqrt(1 + (1 - |lam|) / alpha).
    """
    alpha, lam = np.asarray(alpha, float), np.asarray(lam, float)
    with np.errstate(divide="ignore"):
        r = (1.0 - np.abs(lam)) / alpha
    c1 = np.sqrt(np.clip(1.0 - r, 0.0, None))
    c2 = np.sqrt(1.0 + r)
    bad = np.abs(lam) >= 1.0
    return np.where(bad, np.nan, c1), np.where(bad, np.nan, c2)


def g0(*, Omega: ArrayLike, eta: ArrayLike) -> FloatArray:
    """Smallest alpha of the symmetric sliding limit cycle (eq. 22).

    g0 = (eta / Omega^2) sqrt(1 + Omega^2 (1 - cos(pi/Omega)) / (1 + cos(pi/Omega))).
    Infinite where 1/Omega is an odd integer (eq. 20 has no solution there).
    """
    Omega, eta = np.asarray(Omega, float), np.asarray(eta, float)
    c = np.cos(np.pi / Omega)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (1.0 - c) / (1.0 + c)
    ratio = np.where(1.0 + c <= 0.0, np.inf, ratio)
    return eta / Omega**2 * np.sqrt(1.0 + Omega**2 * ratio)


@cache
def eta_bar() -> float:
    """The friction ratio below which regions 1 and 2 intersect (section 4.3).

    Regions 1 (alpha < f0) and 2 (alpha >= g0) overlap for some Omega iff
    eta < max_Omega f0(Omega) / g0(Omega, 1), since g0 is linear in eta. The maximum is at
    Omega ~ 0.849; the paper prints 0.8264.
    """

    def neg_ratio(om: float) -> float:
        return -float(f0(om) / g0(Omega=om, eta=1.0))

    grid = np.linspace(0.05, 0.999, 2000)
    start = grid[np.argmin([neg_ratio(o) for o in grid])]
    h = grid[1] - grid[0]
    res = minimize_scalar(
        neg_ratio, bounds=(start - h, start + h), method="bounded", options={"xatol": 1e-12}
    )
    return -float(res.fun)


def region(*, alpha: ArrayLike, Omega: ArrayLike, eta: ArrayLike) -> NDArray[np.int8]:
    """The region of Fig. 4 of each point: 1 stick only, 2 slide only, 3 neither, 4 both.

    Sticking limit cycles exist iff alpha < f0(Omega) (eq. 9); the symmetric sliding cycle
    iff alpha >= g0(Omega, eta) (eq. 22).
    """
    alpha = np.asarray(alpha, float)
    stick = alpha < f0(Omega)
    slide = alpha >= g0(Omega=Omega, eta=eta)
    out = np.full(np.broadcast(stick, slide).shape, 3, dtype=np.int8)
    out[stick & ~slide] = 1
    out[~stick & slide] = 2
    out[stick & slide] = 4
    return out
