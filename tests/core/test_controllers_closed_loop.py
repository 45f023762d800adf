"""Closed loop on a double integrator, batch == singles, PID anti-windup, ADRC's ESO."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from controller_oracle import eso_step
from isp_core.controllers import CONTROLLER_TYPES, SIGNAL_NAMES, make_controller
from isp_core.dynamics import GimbalInertia, mass_matrix

from isp_core.config import load_node_params

DT = 1e-3


def _p(**over: Any) -> dict[str, Any]:
    p = load_node_params("isp_controller")
    p.update(over)
    return p


def _quartic(t: float, th0: np.ndarray, t_r: float = 1.0) -> SimpleNamespace:
    """Eq. 54 from th0 at rest to 0 at rest: th0 + (0 - th0)(6 u^2 - 8 u^3 + 3 u^4)."""
    u = min(max(t / t_r, 0.0), 1.0)
    d = -th0
    on = t < t_r
    return SimpleNamespace(
        angle_rad=(th0 + d * (6 * u**2 - 8 * u**3 + 3 * u**4))[None],
        rate_rad_s=(d * (12 * u - 24 * u**2 + 12 * u**3) / t_r * on)[None],
        accel_rad_s2=(d * (12 - 48 * u + 36 * u**2) / t_r**2 * on)[None],
    )


def _simulate(
    p: dict[str, Any], steps: int, dist_nm: np.ndarray, th0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, list[Any]]:
    """J theta_dd = u + d per axis; gyro and encoder ideal; omega_Az = theta_a_dot."""
    j = np.diag(mass_matrix(GimbalInertia.from_params(p), np.zeros((1, 2)))[0])
    c = make_controller(p, 1)
    x, v = th0.copy(), np.zeros(2)
    c.reset(x[None].copy(), x[None].copy())
    errs, outs = [], []
    for k in range(steps):
        t = k * DT
        ref = _quartic(t, th0)
        gyro = np.array([[v[0], np.sin(x[0]) * v[1], np.cos(x[0]) * v[1]]])
        out = c.step(t, gyro, x[None].copy() if k % 8 == 0 else None, ref)
        outs.append(out)
        u = out.torque_sat_nm[0] + dist_nm
        v = v + DT * u / j  # symplectic Euler
        x = x + DT * v
        errs.append(x - ref.angle_rad[0])
    return np.array(errs), x, outs


@pytest.mark.parametrize("kind", CONTROLLER_TYPES)
def test_tracks_quartic_reference_with_bounded_error(kind: str) -> None:
    # Exact nominal model for the double integrator: f = 0, b2 = 1 / I_A.
    p = _p(type=kind, **{"nominal.coupling_terms": False, "nominal.azimuth_gain": "rigid_body"})
    th0 = np.array([0.1047, 0.05])  # 6 deg elevation offset, as Sec. IV-A
    errs, _, outs = _simulate(p, 2000, np.array([0.02, -0.03]), th0)
    assert np.all(np.isfinite(errs))
    assert np.abs(errs).max() < 0.02  # never far from the reference
    assert np.abs(errs[300:]).max() < 2e-3  # after the transient: < 2 mrad with 0.03 N m bias
    assert set(outs[-1].signals) == set(SIGNAL_NAMES)
    for o in outs[::97]:
        assert np.all(np.abs(o.torque_sat_nm) <= p["motor.torque_limit_nm"])


def test_bsmc_nn_learns_a_constant_disturbance() -> None:
    p = _p(
        type="bsmc_nn", **{"nominal.coupling_terms": False, "nominal.azimuth_gain": "rigid_body"}
    )
    th0 = np.array([0.0, 0.0])
    d = np.array([0.05, -0.05])
    errs, _, outs = _simulate(p, 3000, d, th0)
    j = np.diag(mass_matrix(GimbalInertia.from_params(p), np.zeros((1, 2)))[0])
    # F = d / J in Eq. 25; the network output converges to it, the error to zero.
    assert outs[-1].signals["disturbance_est"][0] == pytest.approx(d / j, rel=0.02)
    assert np.abs(errs[-1]).max() < 1e-5


@pytest.mark.parametrize("kind", CONTROLLER_TYPES)
def test_batch_equals_singles(kind: str) -> None:
    p = _p(type=kind)
    n = 4
    rng = np.random.default_rng(5)
    los0, q0 = rng.normal(size=(n, 2)) * 0.1, rng.normal(size=(n, 2)) * 0.3
    gyro = rng.normal(size=(30, n, 3)) * 0.5
    enc = q0 + rng.normal(size=(30, n, 2)) * 0.01
    refs = rng.normal(size=(30, 3, n, 2))
    batch = make_controller(p, n)
    batch.reset(los0, q0)
    singles = [make_controller(p, 1) for _ in range(n)]
    for i, c in enumerate(singles):
        c.reset(los0[i : i + 1], q0[i : i + 1])
    for k in range(30):
        e = enc[k] if k % 8 == 0 else None
        r = SimpleNamespace(angle_rad=refs[k, 0], rate_rad_s=refs[k, 1], accel_rad_s2=refs[k, 2])
        ob = batch.step(k * DT, gyro[k], e, r)
        for i, c in enumerate(singles):
            ri = SimpleNamespace(
                angle_rad=refs[k, 0, i : i + 1],
                rate_rad_s=refs[k, 1, i : i + 1],
                accel_rad_s2=refs[k, 2, i : i + 1],
            )
            oi = c.step(k * DT, gyro[k, i : i + 1], None if e is None else e[i : i + 1], ri)
            assert np.allclose(
                oi.torque_cmd_nm, ob.torque_cmd_nm[i : i + 1], rtol=1e-11, atol=1e-13
            )
            assert np.array_equal(
                oi.torque_sat_nm == p["motor.torque_limit_nm"],
                ob.torque_sat_nm[i : i + 1] == p["motor.torque_limit_nm"],
            )
            for name in SIGNAL_NAMES:
                assert np.allclose(
                    oi.signals[name], ob.signals[name][i : i + 1], rtol=1e-10, atol=1e-12
                ), name


def _pid_windup_run(mode: str) -> tuple[float, float]:
    """Saturate for 0.3 s against a held angle error, release, measure the overshoot."""
    p = _p(type="pid", **{"pid.anti_windup": mode, "nominal.azimuth_gain": "rigid_body"})
    j = np.diag(mass_matrix(GimbalInertia.from_params(p), np.zeros((1, 2)))[0])
    c = make_controller(p, 1)
    x, v = np.array([0.3, 0.0]), np.zeros(2)
    c.reset(x[None].copy(), x[None].copy())
    ref = SimpleNamespace(
        angle_rad=np.zeros((1, 2)), rate_rad_s=np.zeros((1, 2)), accel_rad_s2=np.zeros((1, 2))
    )
    peak_i, overshoot = 0.0, 0.0
    for k in range(1500):
        gyro = np.array([[v[0], 0.0, v[1]]])
        out = c.step(k * DT, gyro, x[None].copy() if k % 8 == 0 else None, ref)
        held = k < 300  # a brake holds the gimbal: torque saturates, the integrator winds
        if held:
            v[:] = 0.0
        else:
            v = v + DT * out.torque_sat_nm[0] / j
            x = x + DT * v
            overshoot = max(overshoot, -x[0])
        peak_i = max(peak_i, abs(out.signals["disturbance_est"][0, 0]))
    return peak_i, overshoot


def test_pid_anti_windup_limits_integrator_and_overshoot() -> None:
    i_none, os_none = _pid_windup_run("none")
    for mode in ("clamping", "back_calculation"):
        i_aw, os_aw = _pid_windup_run(mode)
        assert i_aw < 0.25 * i_none, mode
        assert os_aw < 0.5 * os_none, mode
    lim = _p()["motor.torque_limit_nm"]
    assert i_none > 2 * lim  # without anti-windup the integrator runs far past the limit


def test_adrc_eso_converges_on_double_integrator_with_constant_disturbance() -> None:
    """y_dd = d + b0 u with constant u and d: z -> (y, y_dot, d)."""
    w_o, b0, d = 300.0, 250.0, -7.0
    y, yd = 0.1, 0.0
    z = np.array([[y, 0.0, 0.0]])
    for _ in range(200):  # 0.2 s = 60 / w_o
        u = 0.001  # some constant input too
        z = eso_step(z, np.array([y]), np.array([b0 * u]), w_o, DT)
        yd += DT * (d + b0 * u)
        y += DT * yd
    assert z[0, 2] == pytest.approx(d, rel=1e-3)
    # explicit Euler: the rate estimate lags by about one step of the acceleration
    acc = d + b0 * 0.001
    assert abs(z[0, 1] - yd) < 1.5 * DT * abs(acc)
    assert z[0, 0] == pytest.approx(y, abs=2 * DT * DT * abs(acc) + 1e-9)


def test_adrc_controller_estimates_the_disturbance_in_closed_loop() -> None:
    # With b0 equal to the true input gain the extended state is the disturbance itself;
    # the tuned b0_scale < 1 folds part of the control term into it.
    p = _p(
        type="adrc",
        **{
            "nominal.coupling_terms": False,
            "nominal.azimuth_gain": "rigid_body",
            "adrc.b0_scale": 1.0,
        },
    )
    d = np.array([0.04, -0.02])
    _, _, outs = _simulate(p, 1500, d, np.zeros(2))
    j = np.diag(mass_matrix(GimbalInertia.from_params(p), np.zeros((1, 2)))[0])
    assert outs[-1].signals["disturbance_est"][0] == pytest.approx(d / j, rel=0.02)
