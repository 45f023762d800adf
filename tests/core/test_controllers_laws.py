"""Control laws against hand-computed steps from the paper's formulas (Eqs. 31-49)."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from controller_oracle import backstepping_errors, bsmc_law
from isp_core.controllers import make_controller
from isp_core.dynamics import GimbalInertia, mass_matrix

from isp_core.config import load_node_params

DT = 1e-3


def _params(**over: Any) -> dict[str, Any]:
    p = load_node_params("isp_controller")
    p["nominal.coupling_terms"] = False  # f = 0: the hand calculation needs only b
    p.update(over)
    return p


def _ref(angle: list[float], rate: list[float], accel: list[float]) -> SimpleNamespace:
    return SimpleNamespace(
        angle_rad=np.array([angle]), rate_rad_s=np.array([rate]), accel_rad_s2=np.array([accel])
    )


def _b(p: dict[str, Any], theta_p: float) -> tuple[float, float]:
    """b1 = 1/Ixx, b2 = cos(theta_p) / I_A with I_A from the plant's mass matrix."""
    m = mass_matrix(GimbalInertia.from_params(p), np.array([[theta_p, 0.0]]))[0]
    return 1.0 / p["gimbal.inner.ixx_kg_m2"], math.cos(theta_p) / m[1, 1]


# Simple numbers for one step: LOS starts at x0, gyro gives the LOS-axis rates.
X0 = [0.05, -0.02]
Q0 = [0.3, 0.1]  # joint angles (theta_p = 0.3 rad so b2 carries cos(0.3))
W_P = [0.2, 0.1, -0.3]  # gyro omega_P
REF = ([0.04, -0.01], [0.5, -0.2], [2.0, 1.0])


def _x2() -> list[float]:
    tp = Q0[0]
    return [W_P[0], math.sin(tp) * W_P[1] + math.cos(tp) * W_P[2]]


def _first_step(p: dict[str, Any]) -> Any:
    c = make_controller(p, 1)
    c.reset(np.array([X0]), np.array([Q0]))
    return c, c.step(0.0, np.array([W_P]), np.array([Q0]), _ref(*REF))


def test_bsmc_matches_eq42_by_hand() -> None:
    p = _params(type="bsmc")
    _, out = _first_step(p)
    k1, c1, h = p["backstepping.k1"], p["backstepping.c1"], p["backstepping.h"]
    f_bar, phi, zeta = p["bsmc.f_bar"], p["bsmc.phi"], p["backstepping.zeta0"]
    b = _b(p, Q0[0])
    x2 = _x2()
    for ax in range(2):
        xd, xd_d, xd_dd = REF[0][ax], REF[1][ax], REF[2][ax]
        z1 = X0[ax] - xd
        alpha1 = -k1 * z1 + xd_d  # Eq. 31
        z2 = x2[ax] - alpha1
        s = c1 * z1 + z2  # Eq. 35
        z1_dot = z2 - k1 * z1  # Eq. 32
        alpha1_dot = -k1 * z1_dot + xd_dd
        sgn = math.copysign(1.0, s)
        t_c = -(1 / b[ax]) * (
            c1 * z1_dot + z1 + f_bar * sgn - alpha1_dot + h * (s - zeta + phi * sgn)
        )  # Eq. 42, first form, f = 0
        assert out.torque_cmd_nm[0, ax] == pytest.approx(t_c, rel=1e-12)
        assert out.signals["s"][0, ax] == pytest.approx(s, rel=1e-12)
        assert out.signals["z1"][0, ax] == pytest.approx(z1, rel=1e-12)
        assert out.signals["z2"][0, ax] == pytest.approx(z2, rel=1e-12)
        lim = p["motor.torque_limit_nm"]
        assert out.torque_sat_nm[0, ax] == pytest.approx(min(max(t_c, -lim), lim))


def _theta(z: np.ndarray, m: int, lo: float, hi: float, eta: float) -> np.ndarray:
    """Eq. 30 written out: Theta_i = exp(-(z - mu_i)^T (z - mu_i) / eta^2)."""
    out = np.empty(m)
    for i in range(m):
        mu = np.full(2, lo + (hi - lo) * i / (m - 1))
        out[i] = math.exp(-float((z - mu) @ (z - mu)) / eta**2)
    return out


def test_bsmc_nn_matches_eq46_by_hand_over_two_steps() -> None:
    # h small so that K_lambda dt is small and zeta stays outside the dead zone.
    p = _params(type="bsmc_nn", **{"backstepping.h": 2.0, "backstepping.k_lambda": 3.0})
    c, out0 = _first_step(p)
    k1, c1, h = p["backstepping.k1"], p["backstepping.c1"], p["backstepping.h"]
    g1, g2 = p["bsmc_nn.gamma1"], p["bsmc_nn.gamma2"]
    m, (lo, hi), eta = p["bsmc_nn.n_neurons"], p["bsmc_nn.centre_range"], p["bsmc_nn.width"]
    sc = p["bsmc_nn.input_scale"]
    w0, eps0, zeta0 = (
        p["bsmc_nn.initial_weight"],
        p["bsmc_nn.initial_eps_hat"],
        p["backstepping.zeta0"],
    )
    b = _b(p, Q0[0])
    x2 = _x2()
    lim = p["motor.torque_limit_nm"]
    state = []
    for ax in range(2):
        xd, xd_d, xd_dd = REF[0][ax], REF[1][ax], REF[2][ax]
        z1 = X0[ax] - xd
        z1_dot = x2[ax] - xd_d
        s = c1 * z1 + z1_dot + k1 * z1
        alpha1_dot = -k1 * z1_dot + xd_dd
        theta = _theta(np.array([z1 / sc[0], s / sc[1]]), m, lo, hi, eta)
        nn = w0 * theta.sum() + eps0
        t_c = -(1 / b[ax]) * (c1 * z1_dot + z1 + h * (s - zeta0) - alpha1_dot + nn)  # Eq. 46
        assert out0.torque_cmd_nm[0, ax] == pytest.approx(t_c, rel=1e-12)
        assert out0.signals["disturbance_est"][0, ax] == pytest.approx(nn, rel=1e-12)
        assert out0.signals["nn_weight_norm"][0, ax] == pytest.approx(w0 * math.sqrt(m))
        state.append((s, theta, t_c, float(np.clip(t_c, -lim, lim))))
    # Second step: same sensors, t = dt. The LOS estimate moved by dt * x2 (trapezoid of
    # equal rates); weights moved by one Euler step of Eqs. 48-49; zeta by Eq. 37.
    out1 = c.step(DT, np.array([W_P]), None, _ref(*REF))
    k_l, mu = p["backstepping.k_lambda"], p["backstepping.mu"]
    for ax in range(2):
        s0, theta0, tc0, tu0 = state[ax]
        w1 = w0 + DT * g1 * s0 * theta0  # Eq. 48
        eps1 = eps0 + DT * g2 * s0  # Eq. 49
        dtau = tu0 - tc0
        # Eq. 37 with zeta0 > mu; for dtau = 0 the exact solution is zeta0 exp(-K dt),
        # otherwise one Euler step is within O(dt^2) of the controller's exact split.
        zdot = -k_l * zeta0 - (abs(b[ax] * s0 * dtau) + 0.5 * dtau**2) / zeta0 + dtau
        zeta1 = zeta0 + DT * zdot
        assert abs(zeta1) >= mu
        assert out1.signals["zeta"][0, ax] == pytest.approx(zeta1, rel=1e-2, abs=1e-6)
        zeta1 = float(out1.signals["zeta"][0, ax])  # exact value of the split for the law
        xd, xd_d, xd_dd = REF[0][ax], REF[1][ax], REF[2][ax]
        x1 = X0[ax] + DT * x2[ax]
        z1 = x1 - xd
        z1_dot = x2[ax] - xd_d
        s = (c1 + k1) * z1 + z1_dot
        alpha1_dot = -k1 * z1_dot + xd_dd
        theta = _theta(np.array([z1 / sc[0], s / sc[1]]), m, lo, hi, eta)
        nn = float(w1 @ theta) + eps1
        t_c = -(1 / b[ax]) * (c1 * z1_dot + z1 + h * (s - zeta1) - alpha1_dot + nn)
        assert out1.torque_cmd_nm[0, ax] == pytest.approx(t_c, rel=1e-10)
        assert out1.signals["eps_hat"][0, ax] == pytest.approx(eps1, rel=1e-12)
        assert out1.signals["nn_weight_norm"][0, ax] == pytest.approx(np.linalg.norm(w1))


def test_smc_matches_by_hand_sign_and_boundary_layer() -> None:
    for sw in ("sign", "saturation"):
        p = _params(type="smc", **{"smc.switching": sw})
        _, out = _first_step(p)
        c, k, eta, phi = p["smc.c"], p["smc.k"], p["smc.eta"], p["smc.boundary_layer"]
        b = _b(p, Q0[0])
        x2 = _x2()
        for ax in range(2):
            e = X0[ax] - REF[0][ax]
            e_dot = x2[ax] - REF[1][ax]
            s = c * e + e_dot
            sw_v = math.copysign(1.0, s) if sw == "sign" else max(-1.0, min(1.0, s / phi))
            t_c = (REF[2][ax] - c * e_dot - k * s - eta * sw_v) / b[ax]
            assert out.torque_cmd_nm[0, ax] == pytest.approx(t_c, rel=1e-12)


def test_bsmc_boundary_layer_option() -> None:
    p = _params(type="bsmc", **{"bsmc.switching": "saturation", "bsmc.boundary_layer": 1e3})
    p_sign = _params(type="bsmc")
    _, out = _first_step(p)
    _, out_sign = _first_step(p_sign)
    b = np.array(_b(p, Q0[0]))
    s = out.signals["s"][0]
    gain = p["bsmc.f_bar"] + p["backstepping.h"] * p["bsmc.phi"]
    # The two laws differ only by gain * (sat(s/Phi) - sgn(s)) / b.
    diff = -(gain * (np.clip(s / 1e3, -1, 1) - np.sign(s))) / b
    assert out.torque_cmd_nm[0] - out_sign.torque_cmd_nm[0] == pytest.approx(diff, rel=1e-9)


def test_eq46_cancels_the_lyapunov_cross_terms() -> None:
    """With T_u = T_c and F = W^T Theta + eps exact, s_dot = -z1 - h (s - zeta) (derivation).

    Then V_dot = z1 z1_dot + s s_dot = -(K1 + c1) z1^2 - h s^2 + h zeta s, the first
    line of Eq. 43 without the switching terms: checks the "+ z1" term and the sign of
    ``h zeta`` in Eq. 46 against a finite-difference derivative of the closed loop.
    """
    rng = np.random.default_rng(3)
    k1, c1, h = 20.0, 15.0, 80.0
    for _ in range(20):
        x1, x2, xd, xd_d, xd_dd, f, zeta, F = rng.normal(size=8)
        bb = 200.0 + 50 * rng.random()
        e = backstepping_errors(
            np.array(x1), np.array(x2), np.array(xd), np.array(xd_d), np.array(xd_dd), k1, c1
        )
        t_c = bsmc_law(np.array(f), np.array(bb), e, np.array(zeta), c1, h, np.array(F))
        x2_dot = f + bb * t_c + F  # Eq. 25 with the lumped uncertainty F
        # s = (c1 + K1)(x1 - xd) + (x2 - xd_d): its exact time derivative
        s_dot = (c1 + k1) * (x2 - xd_d) + (x2_dot - xd_dd)
        z1, s = float(e.z1), float(e.s)
        assert s_dot == pytest.approx(-z1 - h * (s - zeta), rel=1e-9, abs=1e-9)
        z1_dot = float(e.z1_dot)
        v_dot = z1 * z1_dot + s * s_dot
        assert v_dot == pytest.approx(
            -(k1 + c1) * z1**2 - h * s**2 + h * zeta * s, rel=1e-9, abs=1e-9
        )
        # Eq. 44 bound (Young): h zeta s <= s^2 / 2 + h^2 zeta^2 / 2
        assert v_dot <= -(k1 + c1) * z1**2 - (h - 0.5) * s**2 + 0.5 * h**2 * zeta**2 + 1e-9


def test_backstepping_errors_signs() -> None:
    """Eq. 32: z1_dot = z2 - K1 z1, and alpha1_dot is the derivative of alpha1."""
    k1, c1 = 7.0, 3.0
    e = backstepping_errors(
        np.array(0.3), np.array(0.5), np.array(0.1), np.array(0.2), np.array(-1.0), k1, c1
    )
    assert float(e.z1) == pytest.approx(0.2)
    assert float(e.z2) == pytest.approx(0.5 - (-k1 * 0.2 + 0.2))
    assert float(e.z1_dot) == pytest.approx(float(e.z2) - k1 * float(e.z1))
    assert float(e.s) == pytest.approx(c1 * 0.2 + float(e.z2))
    assert float(e.alpha1_dot) == pytest.approx(-k1 * (0.5 - 0.2) + (-1.0))


def test_positive_error_gives_restoring_torque() -> None:
    """LOS above the reference and at rest: every controller pushes it down."""
    for kind in ("smc", "bsmc", "bsmc_nn", "pid", "adrc"):
        p = _params(type=kind, **{"nominal.coupling_terms": True})
        c = make_controller(p, 1)
        c.reset(np.array([[0.01, 0.01]]), np.zeros((1, 2)))
        out = c.step(0.0, np.zeros((1, 3)), np.zeros((1, 2)), _ref([0, 0], [0, 0], [0, 0]))
        assert np.all(out.torque_cmd_nm < 0.0), kind


def test_all_finite_names_any_nan_or_inf() -> None:
    from isp_core.controllers.base import all_finite

    assert all_finite(np.zeros((1, 2)))
    for bad in (math.nan, math.inf, -math.inf):
        a = np.zeros((3, 2))
        a[2, 1] = bad
        assert not all_finite(a)
