"""The Scenario: validation that names the field, the range and the value; the
dimensionless view of the paper (section 3) and its wiper example (section 5)."""

import math

import pytest

from reference import Scenario, solve

GOOD = dict(
    mass=4.7e-4, stiffness=200.0, mu_s=0.6, mu_k=0.4, load=0.7, amplitude=0.01, omega_b=10.0
)


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("mass", 0.0, "> 0 kg"),
        ("mass", -1.0, "> 0 kg"),
        ("stiffness", 0.0, "> 0 N/m"),
        ("mass", math.nan, "finite"),
        ("stiffness", math.inf, "finite"),
        ("mu_k", 0.7, "<= mu_s"),
        ("mu_k", -0.1, ">= 0"),
        ("mu_s", 0.0, "> 0"),
        ("amplitude", -1e-3, ">= 0 m"),
        ("omega_b", 0.0, "> 0 rad/s"),
        ("omega_b", -2.0, "> 0 rad/s"),
        ("mass", "heavy", "a real number"),
    ],
)
def test_bad_fields_are_named_with_range_and_value(field, value, expected):
    with pytest.raises(ValueError) as err:
        Scenario(**{**GOOD, field: value})
    msg = str(err.value)
    assert msg.startswith(field) and expected in msg and repr(value) in msg


def test_normal_force_must_be_positive():
    with pytest.raises(ValueError, match="normal_force"):
        Scenario(**{**GOOD, "load": -1.0})


def test_amplitude_zero_is_a_plate_at_rest():
    s = Scenario(**{**GOOD, "amplitude": 0.0})
    assert s.alpha == 0.0
    assert solve(s, 1.0).events == ()  # relative rest on a plate at rest: it stays


def test_derived_quantities_by_hand():
    s = Scenario(**GOOD)
    n = 4.7e-4 * 9.81 + 0.7
    assert s.normal_force == pytest.approx(n)
    assert s.F_s == pytest.approx(0.6 * n) and s.F_k == pytest.approx(0.4 * n)
    assert s.omega_n == pytest.approx(math.sqrt(200.0 / 4.7e-4))
    assert s.Omega == pytest.approx(10.0 / math.sqrt(200.0 / 4.7e-4))
    assert s.eta == pytest.approx(2 / 3)
    assert s.x_s == pytest.approx(0.6 * n / 200.0)
    assert s.x_k == pytest.approx(0.4 * n / 200.0)
    assert s.alpha == pytest.approx(0.01 / (0.6 * n / 200.0))
    assert s.period_b == pytest.approx(2 * math.pi / 10.0)


def test_from_dimensionless_round_trips_and_wiper_is_section_5():
    s = Scenario.from_dimensionless(
        alpha=3.0, Omega=0.5, eta=0.25, mass=1.0, stiffness=4.0, mu_s=0.5, load=0.0
    )
    assert (s.alpha, s.Omega, s.eta) == pytest.approx((3.0, 0.5, 0.25))
    w = Scenario.wiper()
    assert (w.mass, w.stiffness, w.mu_s, w.load) == (4.7e-4, 200.0, 0.6, 0.7)
    assert (w.alpha, w.Omega, w.eta) == pytest.approx((111.4, 0.007, 2 / 3))


@pytest.mark.parametrize(
    ("name", "args"),
    [
        ("alpha", (-1, 0.5, 0.5)),
        ("Omega", (1, 0, 0.5)),
        ("eta", (1, 0.5, 1.5)),
        ("Omega", (1, math.nan, 0.5)),
    ],
)
def test_from_dimensionless_rejects_bad_groups(name, args):
    with pytest.raises(ValueError, match=f"^{name} must be"):
        Scenario.from_dimensionless(**dict(zip(("alpha", "Omega", "eta"), args, strict=True)))


def test_frozen_and_replace_revalidates():
    s = Scenario(**GOOD)
    with pytest.raises(AttributeError):
        s.mass = 1.0  # type: ignore[misc]
    assert s.replace(load=1.0).load == 1.0
    with pytest.raises(ValueError, match="mu_k"):
        s.replace(mu_k=1.0)


def test_solve_rejects_bad_times():
    s = Scenario(**GOOD)
    with pytest.raises(ValueError, match="t_end must be > t0"):
        solve(s, 0.0)
    with pytest.raises(ValueError, match="t_end must be a finite"):
        solve(s, math.inf)
    with pytest.raises(ValueError, match="x0 must be finite"):
        solve(s, 1.0, x0=math.nan)
