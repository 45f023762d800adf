"""Quartic reference of paper Eq. 54: boundary conditions, continuity, derivatives."""

from __future__ import annotations

import numpy as np
import pytest
from isp_core.trajectory import QuarticReference, ReferenceParams, make_reference

from isp_core.config import ConfigError, default_files, load_node_params


def _swing_params() -> dict[str, object]:
    return load_node_params("isp_swing_table", [p for p in default_files() if p.exists()])


def _ref(th0: tuple[float, float], w0: tuple[float, float], thf: tuple[float, float], T: float):
    return QuarticReference(ReferenceParams("quartic", T, th0, thf, w0))


CASES = [
    ((0.10471975511965977, 0.0), (0.0, 0.0), (0.0, 0.0), 1.0),
    ((0.2, -0.1), (0.3, -0.5), (0.05, 0.4), 1.7),
]


@pytest.mark.parametrize(("th0", "w0", "thf", "T"), CASES)
def test_five_boundary_conditions(th0, w0, thf, T) -> None:
    r = _ref(th0, w0, thf, T)
    a = r.coefficients
    # Evaluate the raw polynomial (not clipped) at 0 and T.
    poly = [np.polynomial.Polynomial(a[:, j]) for j in range(2)]
    for j in range(2):
        p = poly[j]
        assert p(0.0) == pytest.approx(th0[j], abs=1e-14)
        assert p.deriv()(0.0) == pytest.approx(w0[j], abs=1e-14)
        assert p(T) == pytest.approx(thf[j], abs=1e-12)
        assert p.deriv()(T) == pytest.approx(0.0, abs=1e-12)
        assert p.deriv(2)(T) == pytest.approx(0.0, abs=1e-11)
        # Independent: solve the three conditions for a2..a4 numerically.
        m = np.array([[T**2, T**3, T**4], [2 * T, 3 * T**2, 4 * T**3], [2, 6 * T, 12 * T**2]])
        rhs = np.array([thf[j] - th0[j] - w0[j] * T, -w0[j], 0.0])
        np.testing.assert_allclose(a[2:, j], np.linalg.solve(m, rhs), rtol=1e-12, atol=1e-12)
    s = r.evaluate([0.0, T])
    np.testing.assert_allclose(s.angle_rad, [th0, thf], atol=1e-12)
    np.testing.assert_allclose(s.rate_rad_s, [w0, (0.0, 0.0)], atol=1e-12)


def test_closed_form_for_rest_start() -> None:
    r = _ref((0.3, -0.2), (0.0, 0.0), (0.0, 0.1), 2.0)
    t = np.linspace(0.0, 2.0, 17)
    s = t / 2.0
    expected = np.array([0.3, -0.2]) + np.outer(6 * s**2 - 8 * s**3 + 3 * s**4, [-0.3, 0.3])
    np.testing.assert_allclose(r.evaluate(t).angle_rad, expected, atol=1e-14)


@pytest.mark.parametrize(("th0", "w0", "thf", "T"), CASES)
def test_continuity_and_hold_after_rise(th0, w0, thf, T) -> None:
    r = _ref(th0, w0, thf, T)
    eps = 1e-7
    a, b = r.evaluate(T - eps), r.evaluate(T + eps)
    np.testing.assert_allclose(a.angle_rad, b.angle_rad, atol=1e-12)
    np.testing.assert_allclose(a.rate_rad_s, b.rate_rad_s, atol=1e-8)
    np.testing.assert_allclose(a.accel_rad_s2, b.accel_rad_s2, atol=1e-5)
    late = r.evaluate(np.array([T + 0.5, T + 10.0]))
    np.testing.assert_array_equal(late.angle_rad, [thf, thf])
    np.testing.assert_array_equal(late.rate_rad_s, np.zeros((2, 2)))


@pytest.mark.parametrize(("th0", "w0", "thf", "T"), CASES)
def test_derivatives_match_finite_differences(th0, w0, thf, T) -> None:
    r = _ref(th0, w0, thf, T)
    t = np.linspace(0.05, T - 0.05, 41)
    h = 1e-6
    up, dn, mid = r.evaluate(t + h), r.evaluate(t - h), r.evaluate(t)
    np.testing.assert_allclose((up.angle_rad - dn.angle_rad) / (2 * h), mid.rate_rad_s, atol=1e-7)
    np.testing.assert_allclose(
        (up.rate_rad_s - dn.rate_rad_s) / (2 * h), mid.accel_rad_s2, atol=1e-6
    )


def test_shapes_hold_type_and_defaults() -> None:
    flat = _swing_params()
    r = make_reference(flat)
    assert r.evaluate(0.5).angle_rad.shape == (1, 2)
    assert r.evaluate(0.5, n_batch=4).rate_rad_s.shape == (4, 2)
    np.testing.assert_allclose(r.evaluate(0.0).angle_rad[0], flat["scenario.initial_los_rad"])
    np.testing.assert_allclose(r.evaluate(5.0).angle_rad[0], flat["reference.final_rad"])
    flat = dict(flat)
    flat["reference.type"] = "hold"
    h = make_reference(flat).evaluate(np.array([0.0, 3.0]))
    np.testing.assert_array_equal(h.angle_rad, np.tile(flat["reference.final_rad"], (2, 1)))
    with pytest.raises(ValueError, match="n_batch"):
        r.evaluate(np.zeros(3), n_batch=2)
    with pytest.raises(ValueError, match="non-finite"):
        r.evaluate(np.nan)


def test_bad_parameters_raise() -> None:
    flat = dict(_swing_params())
    flat["reference.rise_time_s"] = 0.0
    with pytest.raises(ConfigError, match="rise_time_s"):
        make_reference(flat)
    flat = dict(_swing_params())
    flat["reference.final_rad"] = [0.0]
    with pytest.raises(ConfigError, match="final_rad"):
        make_reference(flat)
    flat = dict(_swing_params())
    flat["reference.typo"] = 1
    with pytest.raises(ConfigError, match=r"reference\.typo"):
        make_reference(flat)
