"""Engine shooting: an engine's sliding orbits found on its own Poincare map, and the
early stop that settles a slide by them (`compare.atlas.engine_orbits`,
`compare.atlas.engine_states.engine_shot`)."""

from __future__ import annotations

import numpy as np
import pytest

from compare.atlas.cells import Axis, initial_state
from compare.atlas.engine_orbits import (
    FIT_PAIRS,
    engine_map,
    engine_sections,
    secant_jacobian,
    shoot_slide,
)
from compare.atlas.engine_states import ENGINE_TOL, FIRST_SHOT, engine_shot, engine_state
from compare.engine_runs import EngineRun
from reference import Scenario
from reference.longterm import long_term

#: The slide of tests/test_atlas.py that no engine settles by repeat within 50 periods
#: (region 2, from rest; its exact orbit has |mu| = 0.982).
SLIDE = Scenario.from_dimensionless(alpha=15.0, Omega=2.5, eta=0.85)
TOL = ENGINE_TOL * (1 + SLIDE.alpha)


def _linear_approach(jac: np.ndarray, fixed: np.ndarray, n: int) -> np.ndarray:
    """Sections 0..n of s_(k+1) - s* = J (s_k - s*) from s* + (1, -0.5)."""
    sections = [fixed + np.array([1.0, -0.5])]
    for _ in range(n):
        sections.append(fixed + jac @ (sections[-1] - fixed))
    return np.array(sections)


def test_secant_jacobian_recovers_a_linear_approach():
    """On sections of a linear spiral (a non-normal J, complex multipliers of modulus 0.8)
    the fit is J and the extrapolated point s*, to rounding; at stride 2 it is J^2, with the
    same s*. Too few sections, or sections that do not approach linearly, give None."""
    jac = np.array([[0.5, -0.6], [0.3, 0.7]])
    fixed = np.array([0.3, -0.2])
    sections = _linear_approach(jac, fixed, 12)
    fit = secant_jacobian(sections, 6, 1)
    assert fit is not None
    np.testing.assert_allclose(fit[0], jac, atol=1e-12)
    np.testing.assert_allclose(fit[1], fixed, atol=1e-12)
    fit = secant_jacobian(sections, 12, 2)
    assert fit is not None
    np.testing.assert_allclose(fit[0], jac @ jac, atol=1e-12)
    np.testing.assert_allclose(fit[1], fixed, atol=1e-12)
    assert secant_jacobian(sections, FIT_PAIRS, 1) is None
    rough = sections + np.random.default_rng(0).normal(0.0, 0.3, sections.shape)
    assert secant_jacobian(rough, 12, 1) is None


@pytest.mark.parametrize("engine", ["pymunk", "mujoco-joint"])
def test_engines_shoot_the_slide_the_reference_settles_onto(engine):
    """The engine state stops at the first shooting look, settled by shooting on the
    reference's regime and period; the orbit lies within one engine tolerance of the
    exact one (measured: 0.16 and 0.13 tolerances) and its multipliers, as the motion
    measures them, are the exact orbit's to 1e-3 (measured: 0.98190 against 0.98203). It
    is the orbit the motion settles into: run on to 300 periods, the engine closes in on
    it at that multiplier (from ~890 tolerances at period 50 to ~10 at 300)."""
    run = EngineRun(engine, "switch")
    x0, v0 = initial_state(SLIDE, "rest")  # type: ignore[misc]
    lt, error, ran = engine_state(run, SLIDE, x0, v0, periods=50)
    exact = long_term(SLIDE, x0=x0, v0=v0)
    assert error == "" and lt is not None and exact.orbit is not None
    assert (lt.regime, lt.period_multiple, lt.settled_by, ran) == (
        "slide",
        1,
        "shooting",
        FIRST_SHOT,
    )
    assert (exact.regime, exact.period_multiple) == ("slide", 1)
    orbit = lt.orbit
    assert orbit is not None and orbit.stable and orbit.events == exact.orbit.events
    assert abs(orbit.xi - exact.orbit.xi) + abs(orbit.v - exact.orbit.v) < TOL
    mu = np.abs(orbit.multipliers[0])
    assert mu == pytest.approx(np.abs(exact.orbit.multipliers[0]), abs=1e-3)
    sections = engine_sections(run.simulate(SLIDE, t_end=300 * SLIDE.period_b, x0=x0, v0=v0))
    off = np.abs(sections - [orbit.xi, orbit.v]).sum(axis=1) / TOL
    assert off[300] < off[50] < off[5]
    # closing in at the orbit's multiplier, to a factor 2 (the engine's roughness)
    assert off[300] / off[50] == pytest.approx(mu**250, rel=1.0)


def test_a_shot_from_on_the_orbit_takes_the_jacobian_from_the_map():
    """Sections already on the orbit (a run from its section) differ by the engine's
    roughness only, so no secant fits them; the shot differences the map instead and
    finds the same orbit. Measured finding: differences at the map's step (1e-2 (1 + alpha))
    read the free flow there (Jacobian determinant 1 - 9e-6, multipliers of modulus ~1,
    for pymunk and mujoco-joint alike), because a perturbation that moves no reversal by a
    time step leaves the engine's friction history unchanged; the exact orbit is a focus
    (|mu| = 0.982), and an engine's saltation shows only at steps of ~1 x_s. So these
    multipliers are the map's, not evidence of the orbit's stability."""
    run = EngineRun("pymunk", "switch")
    x0, v0 = initial_state(SLIDE, "rest")  # type: ignore[misc]
    lt, _, _ = engine_state(run, SLIDE, x0, v0, periods=50)
    assert lt is not None and lt.orbit is not None
    on = np.array([lt.orbit.xi, lt.orbit.v])
    mapped = engine_map(run, SLIDE, on, 6)
    assert mapped is not None
    sections = mapped[0]
    assert secant_jacobian(sections, 6, 1) is None
    again = shoot_slide(run, SLIDE, sections, 6, 1, TOL)
    assert again is not None and again.period_multiple == 1
    assert np.abs(np.array([again.xi, again.v]) - on).sum() < TOL
    assert np.abs(again.multipliers) == pytest.approx(1.0, abs=1e-3)


def test_a_shot_at_a_longer_stride_reports_the_smallest_period():
    """Shooting the slide at a stride of 2 periods finds its orbit of one (within one
    tolerance of the one-period shot; measured: 0.42)."""
    run = EngineRun("pymunk", "switch")
    x0, v0 = initial_state(SLIDE, "rest")  # type: ignore[misc]
    sections = engine_sections(run.simulate(SLIDE, t_end=12 * SLIDE.period_b, x0=x0, v0=v0))
    one, two = (shoot_slide(run, SLIDE, sections, 12, q, TOL) for q in (1, 2))
    assert one is not None and two is not None
    assert (one.period_multiple, two.period_multiple) == (1, 1)
    assert abs(one.xi - two.xi) + abs(one.v - two.v) < TOL


def test_a_motion_that_sticks_is_not_shot():
    """A stick-slip transient (the 24 x 24 atlas at eta 0.85, Omega 1.08, alpha 7.0,
    ``stretched``) is never shot: a stick forgets the velocity, such motions settle by
    repeat."""
    omega = Axis("Omega", 0.05, 3.0, 24).values()[8]
    alpha = Axis("alpha", 0.1, 20.0, 24).values()[8]
    s = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=0.85)
    x0, v0 = initial_state(s, "stretched")  # type: ignore[misc]
    run = EngineRun("pymunk", "switch")
    assert engine_shot(run, run.simulate(s, t_end=15 * s.period_b, x0=x0, v0=v0)) is None
