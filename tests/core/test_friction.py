"""Friction: Eq. 24 at chosen velocities, Karnopp stick/slip rule, configuration checks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from isp_core.friction import FrictionParams, karnopp_friction, stribeck_torque

from isp_core.config import ConfigError, load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _params() -> FrictionParams:
    return FrictionParams.from_params(load_node_params("isp_plant", files=[CONFIG / "gimbal.yaml"]))


def test_table1_values() -> None:
    p = _params()
    assert (p.coulomb_nm, p.static_nm) == (0.03, 0.06)
    assert (p.viscous_nm_s_rad, p.stribeck_velocity_rad_s) == (0.057, 0.05)


@pytest.mark.parametrize("w", [-2.0, -0.05, -0.01, 0.001, 0.02, 0.05, 0.1, 1.0, 5.0])
def test_stribeck_curve_matches_eq24(w: float) -> None:
    p = _params()
    mc, ms, sig, ws = 0.03, 0.06, 0.057, 0.05
    expected = (mc + (ms - mc) * math.exp(-((w / ws) ** 2))) * math.copysign(1.0, w) + sig * w
    got = stribeck_torque(p, np.array([[w, -w]]))
    np.testing.assert_allclose(got, [[expected, -expected]], rtol=1e-14)


def test_stribeck_limits() -> None:
    p = _params()
    tiny = stribeck_torque(p, np.array([[1e-9, 0.0]]))
    assert tiny[0, 0] == pytest.approx(0.06, rel=1e-6) and tiny[0, 1] == 0.0
    big = stribeck_torque(p, np.array([[10.0, 0.0]]))[0, 0]
    assert big == pytest.approx(0.03 + 0.57, rel=1e-12)


def test_karnopp_sticks_below_ms_and_breaks_above() -> None:
    p = _params()
    rate = np.array([[0.0, 5e-4], [0.0, 0.3]])
    hold = np.array([[0.05, -0.059], [0.07, 0.01]])
    torque, stuck = karnopp_friction(p, rate, hold)
    np.testing.assert_array_equal(stuck, [[True, True], [False, False]])
    np.testing.assert_allclose(torque[0], [0.05, -0.059])
    assert torque[1, 0] == pytest.approx(0.06)  # breakaway: M_s towards the holding torque
    assert torque[1, 1] == pytest.approx(-stribeck_torque(p, np.array([[0.3]]))[0, 0])


def test_friction_batch_scales_and_bad_config() -> None:
    p = _params()
    b = p.batch(3, np.array([0.5, 1.0, 2.0]))
    np.testing.assert_allclose(b.static_nm[:, 0], [0.03, 0.06, 0.12])
    flat = load_node_params("isp_plant", files=[CONFIG / "gimbal.yaml"])
    flat["friction.static_nm"] = 0.01
    with pytest.raises(ConfigError, match="static_nm"):
        FrictionParams.from_params(flat)
    with pytest.raises(ValueError):
        p.batch(2, np.array([1.0, -1.0]))
