"""What the controller estimates: LOS angles, joint state, nominal f(t) and b; input checks."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from estimator_oracle import JointEstimator, base_rate_from_gyro, nominal_dynamics
from isp_core.controllers import ControllerParams, make_controller
from isp_core.controllers.estimator import los_axis_rates
from isp_core.dynamics import dynamics_terms, mass_matrix
from isp_core.kinematics import azimuth_rate_from_gyro, inner_gimbal_rate

from isp_core.config import load_node_params


def _p(**over: Any) -> dict[str, Any]:
    p = load_node_params("isp_controller")
    p.update(over)
    return p


def test_los_axis_rates_match_kinematics() -> None:
    rng = np.random.default_rng(1)
    w = rng.normal(size=(6, 3))
    tp = rng.uniform(-1.2, 1.2, size=6)
    x = los_axis_rates(w, tp)
    assert np.array_equal(x[:, 0], w[:, 0])
    assert np.allclose(x[:, 1], azimuth_rate_from_gyro(w, tp), rtol=1e-14, atol=0)


def test_base_rate_reconstruction_inverts_eqs_4_5() -> None:
    rng = np.random.default_rng(2)
    wb, q, qd = rng.normal(size=(5, 3)), rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    gyro = inner_gimbal_rate(wb, q, qd)
    assert np.allclose(base_rate_from_gyro(gyro, q, qd), wb, atol=1e-14)


def test_nominal_model_equals_plant_rigid_body_model() -> None:
    """f, b from the gyro equal the plant's M, c at zero base acceleration (N=1 and N>1)."""
    cp = ControllerParams.from_params(_p(**{"nominal.azimuth_gain": "rigid_body"}))
    rng = np.random.default_rng(3)
    n = 7
    wb, q, qd = rng.normal(size=(n, 3)), rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    t = dynamics_terms(cp.nominal.inertia, q, qd, wb, np.zeros((n, 3)))
    f, b = nominal_dynamics(cp.nominal, t.omega_p, q, qd)
    # x2 = omega_Px = omega_Ax + qd_p  ->  x2_dot = qd_a omega_Ay + qdd_p (zero base accel)
    assert np.allclose(f[:, 0], qd[:, 1] * t.omega_a[:, 1] - t.c0 / t.m00, atol=1e-12)
    assert np.allclose(f[:, 1], -t.c1 / t.m11, atol=1e-12)
    assert np.allclose(b, np.stack([1 / t.m00, 1 / t.m11], axis=1), rtol=1e-14)
    for i in range(n):
        f1, b1 = nominal_dynamics(cp.nominal, t.omega_p[i : i + 1], q[i : i + 1], qd[i : i + 1])
        assert np.allclose(f1, f[i], rtol=1e-13, atol=1e-15)
        assert np.allclose(b1, b[i], rtol=1e-14)


def test_azimuth_gain_paper_and_clamp_near_90_deg() -> None:
    cp = ControllerParams.from_params(_p())
    cmin = cp.nominal.min_cos_elevation
    tp = np.array([0.0, 0.5, math.pi / 2, -1.55, 2.0])
    q = np.stack([tp, np.zeros(5)], axis=1)
    _, b = nominal_dynamics(cp.nominal, np.zeros((5, 3)), q, np.zeros((5, 2)))
    m11 = mass_matrix(cp.nominal.inertia, q)[:, 1, 1]
    g = np.cos(tp)
    g = np.where(np.abs(g) < cmin, np.where(g < 0, -cmin, cmin), g)
    assert np.allclose(b[:, 1], g / m11, rtol=1e-14)
    assert np.all(np.abs(b[:, 1]) >= cmin / m11 - 1e-12)  # never 0 at 90 deg
    assert b[3, 1] > 0 and b[4, 1] < 0
    assert b[0, 1] == pytest.approx(1.0 / m11[0])
    _, b1 = nominal_dynamics(cp.nominal, np.zeros((1, 3)), q[2:3], np.zeros((1, 2)))
    assert b1[0, 1] == pytest.approx(b[2, 1])


def test_no_coupling_terms_option() -> None:
    cp = ControllerParams.from_params(_p(**{"nominal.coupling_terms": False}))
    f, _ = nominal_dynamics(cp.nominal, np.ones((3, 3)), np.ones((3, 2)), np.ones((3, 2)))
    assert np.array_equal(f, np.zeros((3, 2)))


def test_los_estimate_is_trapezoidal_gyro_integral() -> None:
    est = JointEstimator(1, extrapolate=False)
    est.reset(np.array([[0.1, 0.2]]), np.zeros((1, 2)))
    dt = 1e-3
    t = np.arange(200) * dt
    rate = np.sin(7 * t)
    for k in range(200):
        gyro = np.array([[rate[k], 0.0, 2 * rate[k]]])  # theta_p = 0: omega_Az = omega_Pz
        est.update(t[k], gyro, np.zeros((1, 2)) if k % 8 == 0 else None)
    trap = float(np.trapezoid(rate, t))
    assert est.los_rad[0, 0] == pytest.approx(0.1 + trap, rel=1e-12)
    assert est.los_rad[0, 1] == pytest.approx(0.2 + 2 * trap, rel=1e-12)
    # and the trapezoid is within its error bound T dt^2 max|f''| / 12 of the integral
    exact = (1 - math.cos(7 * t[-1])) / 7
    assert abs(trap - exact) <= t[-1] * dt**2 * 49 / 12
    with pytest.raises(ValueError, match="increase"):
        est.update(t[-1], np.zeros((1, 3)), None)


def test_joint_hold_and_extrapolate_between_encoder_samples() -> None:
    for extrapolate in (False, True):
        est = JointEstimator(1, extrapolate)
        est.reset(np.zeros((1, 2)), np.array([[0.0, 0.0]]))
        est.update(0.0, np.zeros((1, 3)), np.array([[0.0, 0.0]]))
        for k in range(1, 8):
            est.update(k * 1e-3, np.zeros((1, 3)), None)
        est.update(8e-3, np.zeros((1, 3)), np.array([[0.008, -0.016]]))  # 1 and -2 rad/s
        assert est.joint_rate_rad_s[0].tolist() == pytest.approx([1.0, -2.0])
        est.update(11e-3, np.zeros((1, 3)), None)
        want = [0.011, -0.022] if extrapolate else [0.008, -0.016]
        assert est.joint_rad[0].tolist() == pytest.approx(want)


def _ref(n: int) -> SimpleNamespace:
    z = np.zeros((n, 2))
    return SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=z)


@pytest.mark.parametrize("kind", ["smc", "bsmc", "bsmc_nn", "pid", "adrc"])
def test_nan_or_bad_shape_input_raises(kind: str) -> None:
    c = make_controller(_p(type=kind), 2)
    c.reset(np.zeros((2, 2)), np.zeros((2, 2)))
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="gyro_rad_s"):
        c.step(0.0, bad, None, _ref(2))
    enc = np.zeros((2, 2))
    enc[0, 0] = np.inf
    with pytest.raises(ValueError, match="encoder_rad"):
        c.step(0.0, np.zeros((2, 3)), enc, _ref(2))
    with pytest.raises(ValueError, match="shape"):
        c.step(0.0, np.zeros((1, 3)), None, _ref(2))
    r = _ref(2)
    r.rate_rad_s = np.full((2, 2), np.nan)
    with pytest.raises(ValueError, match=re.escape("reference.rate_rad_s")):
        c.step(0.0, np.zeros((2, 3)), None, r)
    with pytest.raises(ValueError, match="initial_los_rad"):
        c.reset(np.full((2, 2), np.nan), np.zeros((2, 2)))
    out = c.step(0.0, np.zeros((2, 3)), None, _ref(2))  # still usable after refusals
    assert np.all(np.isfinite(out.torque_cmd_nm))
