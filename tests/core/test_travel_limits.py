"""Mechanical stops: kernel == numpy reference, the stop holds, the drive cuts into-stop torque."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from isp_core.motor import cut_at_stop
from isp_core.plant import GimbalPlant, PlantParams, PlantTruth, level_base, stop_torque
from isp_core.simulation import Scenario, simulate

from isp_core.config import ConfigError, load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"
FILES = [CONFIG / "gimbal.yaml", CONFIG / "scenario.yaml", CONFIG / "plant.yaml"]
FIELDS = [f.name for f in dataclasses.fields(PlantTruth)][1:]
ON = {
    "plant.travel_limits.enabled": True,
    "plant.travel_limits.azimuth_continuous": False,
    "plant.travel_limits.min_rad": [-0.2, -0.3],
    "plant.travel_limits.max_rad": [0.25, 0.3],
}


def _params(**over: object) -> PlantParams:
    flat = load_node_params("isp_plant", files=FILES)
    flat.update(ON)
    flat.update(over)
    return PlantParams.from_params(flat)


def test_stop_torque_and_cut_by_hand() -> None:
    tl = _params().travel_limits  # k = 200 N m/rad, c = 1 N m s/rad
    q = np.array([[0.26, -0.31], [0.26, 0.0], [0.1, 0.0]])
    qd = np.array([[0.5, -0.5], [-5.0, 0.0], [3.0, 0.0]])
    want = np.array([[-200 * 0.01 - 0.5, 200 * 0.01 + 0.5], [0.0, 0.0], [0.0, 0.0]])
    # row 1: leaving the stop at 5 rad/s, the damper would pull it back: clamped to 0
    np.testing.assert_allclose(stop_torque(tl, q, qd), want, rtol=1e-12, atol=1e-12)
    cmd = np.array([[0.3, -0.3], [-0.3, 0.3]])
    up = np.array([[True, False], [True, False]])
    lo = np.array([[False, True], [False, True]])
    np.testing.assert_array_equal(cut_at_stop(cmd, up, lo), [[0.0, 0.0], [-0.3, 0.3]])


def test_limits_config_checked() -> None:
    with pytest.raises(ConfigError, match="must be below"):
        _params(**{"plant.travel_limits.min_rad": [0.3, -0.3]})
    # azimuth continuous: its min/max are not checked and not used
    p = _params(
        **{
            "plant.travel_limits.azimuth_continuous": True,
            "plant.travel_limits.min_rad": [-0.2, 1.0],
        }
    )
    assert list(p.travel_limits.active) == [True, False]


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"plant.integration.drive_limit_per_stage": False},
        {"motor.inductance_h": 2.0e-3, "timing.substeps": 2},
        {"plant.friction.enabled": False, "plant.imbalance.enabled": False},
    ],
)
def test_kernel_equals_numpy_through_stop_impacts(over: dict[str, object]) -> None:
    p = _params(**over)
    n = 3
    fast, ref = GimbalPlant(p, n), GimbalPlant(p, n, backend="numpy")
    q0 = np.array([[0.15, 0.0], [0.2, -0.25], [-0.15, 0.29]])
    qd0 = np.array([[0.0, 0.0], [2.0, -1.0], [-1.0, 3.0]])
    base = level_base(n)
    for pl in (fast, ref):
        pl.reset(q0, qd0, base)
    hits = np.zeros((n, 2), dtype=bool)
    for k in range(400):
        sgn = np.sign(np.sin(2 * np.pi * k / 150.0) + 0.2)
        cmd = np.array([[0.4, 0.8], [0.1, -0.5], [-0.3, 0.0]]) * sgn
        a, b = fast.step(cmd, base, base), ref.step(cmd, base, base)
        for name in FIELDS:
            np.testing.assert_allclose(
                getattr(a, name), getattr(b, name), rtol=1e-11, atol=1e-11, err_msg=f"{name} at {k}"
            )
        hits |= a.at_stop
    assert hits.all()  # every joint of every member really reached a stop


def test_stop_holds_and_drive_cuts_torque_into_it() -> None:
    p = _params(**{"plant.imbalance.enabled": False})
    plant = GimbalPlant(p, 1)
    base = level_base(1)
    plant.reset(np.zeros((1, 2)), np.zeros((1, 2)), base)
    cmd = np.array([[0.3, -0.3]])  # both joints driven into a stop, held there
    qs, torques, at = [], [], []
    for _ in range(1500):
        tr = plant.step(cmd, base, base)
        qs.append(tr.joint_angles_rad[0].copy())
        torques.append(tr.applied_torque_nm[0].copy())
        at.append(tr.at_stop[0].copy())
    q, tm, at_a = np.array(qs), np.array(torques), np.array(at)
    tl = p.travel_limits
    # penetration bounded by the impact (v ~ 1.8 rad/s on k = 200: a few 10 mrad at most)
    assert q[:, 0].max() < tl.max_rad[0] + 0.05 and q[:, 1].min() > tl.min_rad[1] - 0.05
    # at rest on the stop: the motor torque is cut, the joint sits within 1 mrad of it
    assert at_a[-100:].all()
    np.testing.assert_allclose(tm[-100:], 0.0, atol=1e-12)
    np.testing.assert_allclose(q[-1], [tl.max_rad[0], tl.min_rad[1]], atol=1e-3)
    # torque away from the stop passes
    tr = plant.step(-cmd, base, base)
    np.testing.assert_allclose(tr.applied_torque_nm, -cmd, rtol=1e-9)


def test_continuous_azimuth_spins_through() -> None:
    p = _params(
        **{
            "plant.travel_limits.azimuth_continuous": True,
            "plant.friction.enabled": False,
            "plant.imbalance.enabled": False,
        }
    )
    plant = GimbalPlant(p, 1)
    base = level_base(1)
    plant.reset(np.zeros((1, 2)), np.array([[0.0, 5.0]]), base)
    for _ in range(1000):
        tr = plant.step(np.zeros((1, 2)), base, base)
    assert tr.joint_angles_rad[0, 1] > 4.0 and not tr.at_stop.any()


def test_default_stops_leave_case1_bit_identical() -> None:
    sc = Scenario.load([CONFIG / "scenarios" / "case1.yaml"]).with_overrides(
        "/**", {"scenario.duration_s": 0.4}
    )
    a = simulate(sc.with_overrides("isp_plant", {"plant.travel_limits.enabled": False}))
    b = simulate(sc.with_overrides("isp_plant", {"plant.travel_limits.enabled": True}))
    np.testing.assert_array_equal(a.los_angle_rad, b.los_angle_rad)
    np.testing.assert_array_equal(a.torque_applied_nm, b.torque_applied_nm)
