"""Motor/drive: torque limit, voltage limit against back-EMF (sign-aware), inductance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from isp_core.motor import MotorParams, current_step, drive_torque

from isp_core.config import load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _params() -> MotorParams:
    return MotorParams.from_params(load_node_params("isp_plant", files=[CONFIG / "gimbal.yaml"]))


def test_unsaturated_command_passes() -> None:
    out = drive_torque(_params(), np.array([[0.2, -0.3]]), np.array([[1.0, -2.0]]))
    np.testing.assert_allclose(out.torque_nm, [[0.2, -0.3]])
    np.testing.assert_allclose(out.current_a, [[0.2 / 0.3, -1.0]])
    np.testing.assert_allclose(out.voltage_v, [[10 * 0.2 / 0.3 + 0.3, -10.0 - 0.6]])
    assert not out.torque_limited.any() and not out.voltage_limited.any()


def test_torque_limit() -> None:
    out = drive_torque(_params(), np.array([[2.0, -0.7]]), np.zeros((1, 2)))
    np.testing.assert_allclose(out.torque_nm, [[0.5, -0.5]])
    assert out.torque_limited.all() and not out.voltage_limited.any()


def test_voltage_limit_is_sign_aware() -> None:
    w = 50.0  # back-EMF 15 V: forward headroom 13 V -> 1.3 A -> 0.39 N m
    out = drive_torque(_params(), np.array([[0.5, -0.6]]), np.array([[w, w]]))
    hi = 0.3 * (28.0 - 0.3 * w) / 10.0
    np.testing.assert_allclose(out.torque_nm, [[hi, -0.5]])
    np.testing.assert_array_equal(out.voltage_limited, [[True, False]])
    np.testing.assert_array_equal(out.torque_limited, [[False, True]])
    np.testing.assert_allclose(out.voltage_v[0, 0], 28.0)
    # mirrored
    out = drive_torque(_params(), np.array([[-0.5]]), np.array([[-w]]))
    np.testing.assert_allclose(out.torque_nm, [[-hi]])
    # beyond the speed where even +V gives braking current, the +V bound wins
    out = drive_torque(_params(), np.array([[0.5]]), np.array([[200.0]]))
    np.testing.assert_allclose(out.torque_nm, [[0.3 * (28.0 - 60.0) / 10.0]])
    assert out.voltage_limited.all()


def test_nonfinite_command_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        drive_torque(_params(), np.array([[np.nan, 0.0]]), np.zeros((1, 2)))


def test_inductance_current_converges_to_algebraic() -> None:
    p = MotorParams(0.3, 0.3, 28.0, 10.0, 2e-3, 0.5)
    cmd, w = np.array([[0.3, 0.5]]), np.array([[10.0, 60.0]])
    i = np.zeros((1, 2))
    dt = 1e-4
    # Exact step vs a fine explicit Euler of L di/dt = u - R i - K_b w
    i_end, i_mean, _ = current_step(p, i, cmd, w, dt)
    ie = i.copy()
    u = np.clip(10.0 * np.clip(cmd, -0.5, 0.5) / 0.3 + 0.3 * w, -28.0, 28.0)
    acc = np.zeros((1, 2))
    m = 20000
    for _ in range(m):
        acc += ie / m
        ie = ie + (dt / m) * (u - 10.0 * ie - 0.3 * w) / 2e-3
    np.testing.assert_allclose(i_end, ie, rtol=1e-3)
    np.testing.assert_allclose(i_mean, acc, rtol=1e-3)
    for _ in range(200):
        i, _, vl = current_step(p, i, cmd, w, dt)
    alg = drive_torque(MotorParams(0.3, 0.3, 28.0, 10.0, 0.0, 0.5), cmd, w)
    np.testing.assert_allclose(0.3 * i, alg.torque_nm, rtol=1e-9)
    np.testing.assert_array_equal(vl, alg.voltage_limited)
