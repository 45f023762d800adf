"""Plant: energy conservation, stiction, saturation, determinism, batching, errors."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from isp_core.dynamics import kinetic_energy
from isp_core.plant import GimbalPlant, Perturbation, PlantParams, level_base

from isp_core import kinematics as kin
from isp_core.config import ConfigError, load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"
FILES = [CONFIG / "gimbal.yaml", CONFIG / "scenario.yaml", CONFIG / "plant.yaml"]


@dataclass(frozen=True)
class Sample:
    t_s: float
    quat_gb_xyzw: np.ndarray
    omega_b_rad_s: np.ndarray
    specific_force_b_m_s2: np.ndarray


def _flat(**over: object) -> dict[str, object]:
    flat = load_node_params("isp_plant", files=FILES)
    flat.update(over)
    return flat


def _params(**over: object) -> PlantParams:
    return PlantParams.from_params(_flat(**over))


IDEAL = {"plant.friction.enabled": False, "plant.imbalance.enabled": False}


def test_from_params_defaults_and_errors() -> None:
    p = _params()
    assert p.timing.dt_s == pytest.approx(1e-3) and p.timing.encoder_decimation == 8
    with pytest.raises(ConfigError, match="unknown"):
        _params(**{"plant.imbalance.enabeld": True})
    with pytest.raises(ConfigError, match="missing"):
        flat = _flat()
        del flat["motor.resistance_ohm"]
        PlantParams.from_params(flat)
    with pytest.raises(ConfigError, match="divide"):
        _params(**{"timing.encoder_rate_hz": 300.0})


def test_energy_conserved_free_gimbals() -> None:
    p = _params(**IDEAL)
    plant = GimbalPlant(p, 1)
    q0, qd0 = np.array([[0.3, -0.4]]), np.array([[1.2, -0.8]])
    plant.reset(q0, qd0)
    base = level_base(1)
    z = np.zeros((1, 2))
    e0 = kinetic_energy(plant.inertia, q0, qd0, np.zeros((1, 3)))[0]
    steps = round(10.0 / p.timing.dt_s)
    for _ in range(steps):
        tr = plant.step(z, base, base)
    e1 = kinetic_energy(plant.inertia, tr.joint_angles_rad, tr.joint_rates_rad_s, np.zeros((1, 3)))
    assert abs(e1[0] - e0) / e0 < 1e-9
    assert np.abs(tr.joint_angles_rad - q0).max() > 1.0  # it really moved


def test_stiction_holds_below_ms_and_breaks_above() -> None:
    p = _params(**{"plant.imbalance.enabled": False})
    plant = GimbalPlant(p, 2)
    plant.reset(np.zeros((2, 2)), np.zeros((2, 2)))
    base = level_base(2)
    cmd = np.array([[0.055, -0.055], [0.065, -0.065]])  # M_s = 0.06
    for _ in range(300):
        tr = plant.step(cmd, base, base)
    np.testing.assert_array_equal(tr.joint_rates_rad_s[0], 0.0)
    np.testing.assert_array_equal(tr.joint_angles_rad[0], 0.0)
    assert tr.stuck[0].all()
    np.testing.assert_allclose(tr.friction_torque_nm[0], [-0.055, 0.055], atol=1e-12)
    assert tr.joint_rates_rad_s[1, 0] > 0.01 and tr.joint_rates_rad_s[1, 1] < -0.01
    assert not tr.stuck[1].any()


def test_joint_stops_and_sticks_without_chatter() -> None:
    p = _params(**{"plant.imbalance.enabled": False})
    plant = GimbalPlant(p, 1)
    plant.reset(np.zeros((1, 2)), np.array([[0.4, -0.3]]))
    base = level_base(1)
    rates = []
    for _ in range(600):
        rates.append(plant.step(np.array([[0.02, 0.0]]), base, base).joint_rates_rad_s.copy())
    r = np.array(rates)[:, 0, :]
    # decelerates monotonically (no sign reversal), then rests exactly
    assert np.all(np.diff(np.abs(r), axis=0) <= 1e-15)
    np.testing.assert_array_equal(r[-100:], 0.0)


def test_stuck_elevation_does_not_block_azimuth() -> None:
    p = _params(**{"plant.imbalance.enabled": False})
    plant = GimbalPlant(p, 1)
    plant.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    base = level_base(1)
    for _ in range(100):
        tr = plant.step(np.array([[0.0, 0.3]]), base, base)
    assert tr.stuck[0, 0] and tr.joint_rates_rad_s[0, 1] > 0.5


def test_saturation_flags_and_applied_torque() -> None:
    p = _params(**IDEAL)
    plant = GimbalPlant(p, 1)
    plant.reset(np.zeros((1, 2)), np.array([[0.0, 50.0]]))
    base = level_base(1)
    tr = plant.step(np.array([[0.9, 0.5]]), base, base)
    assert tr.applied_torque_nm[0, 0] == pytest.approx(0.5)
    assert tr.saturated.all()
    assert tr.voltage_limited[0, 1] and not tr.voltage_limited[0, 0]
    assert tr.applied_torque_nm[0, 1] < 0.3 * (28 - 0.3 * 50) / 10 + 1e-3


def test_nonfinite_command_raises() -> None:
    plant = GimbalPlant(_params(), 1)
    plant.reset(np.zeros((1, 2)))
    base = level_base(1)
    with pytest.raises(ValueError, match="NaN"):
        plant.step(np.array([[np.nan, 0.0]]), base, base)
    with pytest.raises(ValueError, match="NaN"):
        plant.step(np.array([[0.0, np.inf]]), base, base)


def _moving_base(n: int, k: int, dt: float) -> Sample:
    t = k * dt
    ang = 0.05 * np.sin(2 * np.pi * t)
    rate = 0.05 * 2 * np.pi * np.cos(2 * np.pi * t)
    quat = np.tile([0.0, np.sin(ang / 2), 0.0, np.cos(ang / 2)], (n, 1))
    w = np.tile([0.0, rate, 0.0], (n, 1))
    f = np.tile([-9.80665 * np.sin(ang), 0.0, 9.80665 * np.cos(ang)], (n, 1))
    return Sample(t, quat, w, f)


def _run(plant: GimbalPlant, cmd_fn, steps: int) -> list[np.ndarray]:
    dt = plant.params.timing.dt_s
    out = []
    for k in range(steps):
        tr = plant.step(
            cmd_fn(k), _moving_base(plant.n_batch, k, dt), _moving_base(plant.n_batch, k + 1, dt)
        )
        out.append(
            np.concatenate(
                [tr.joint_angles_rad, tr.joint_rates_rad_s, tr.friction_torque_nm], axis=1
            )
        )
    return out


def test_deterministic_and_batch_equals_single_runs() -> None:
    p = _params()
    n = 3
    q0 = np.array([[0.1, 0.0], [0.0, 0.2], [-0.2, 0.1]])
    cmds = np.array([[0.04, -0.1], [0.2, 0.05], [-0.3, 0.0]])
    pert = Perturbation(
        np.array([1.0, 1.2, 0.8]), np.array([1.0, 0.5, 2.0]), np.array([1.0, 0.0, 1.5])
    )

    def cmd(k: int) -> np.ndarray:
        return cmds * np.cos(0.01 * k)

    batch = GimbalPlant(p, n, pert)
    batch.reset(q0)
    res_b = np.array(_run(batch, cmd, 400))
    again = GimbalPlant(p, n, pert)
    again.reset(q0)
    np.testing.assert_array_equal(np.array(_run(again, cmd, 400)), res_b)
    for i in range(n):
        single = GimbalPlant(p, 1, Perturbation(*(np.array([f[i]]) for f in pert)))
        single.reset(q0[i : i + 1])
        res_s = np.array(_run(single, lambda k, i=i: cmd(k)[i : i + 1], 400))
        np.testing.assert_allclose(res_s[:, 0], res_b[:, i], rtol=0, atol=1e-13)


def test_truth_los_matches_kinematics() -> None:
    p = _params()
    plant = GimbalPlant(p, 1)
    dt = p.timing.dt_s
    b0 = _moving_base(1, 0, dt)
    q0 = kin.joint_angles_for_los(b0.quat_gb_xyzw, np.array([[0.1047, 0.0]]))
    tr = plant.reset(q0, base=b0)
    np.testing.assert_allclose(tr.los_angles_rad, [[0.1047, 0.0]], atol=1e-12)
    for k in range(50):
        tr = plant.step(np.array([[0.1, 0.0]]), _moving_base(1, k, dt), _moving_base(1, k + 1, dt))
    b = _moving_base(1, 50, dt)
    np.testing.assert_allclose(
        tr.los_angles_rad, kin.los_angles(b.quat_gb_xyzw, tr.joint_angles_rad)
    )
    np.testing.assert_allclose(
        tr.omega_p_rad_s,
        kin.inner_gimbal_rate(b.omega_b_rad_s, tr.joint_angles_rad, tr.joint_rates_rad_s),
    )
    with pytest.raises(ValueError):
        tr.joint_angles_rad[0, 0] = 1.0  # frozen truth


def test_rk4_converges_against_finer_substeps() -> None:
    """Default step vs 8 sub-steps on a smooth (frictionless) case: 4th-order small error."""
    coarse = GimbalPlant(_params(**IDEAL), 1)
    fine = GimbalPlant(_params(**IDEAL, **{"timing.substeps": 8}), 1)
    for pl in (coarse, fine):
        pl.reset(np.array([[0.2, 0.1]]), np.array([[0.5, -1.0]]))
    a = np.array(_run(coarse, lambda k: np.array([[0.1 * np.sin(0.01 * k), 0.05]]), 300))
    b = np.array(_run(fine, lambda k: np.array([[0.1 * np.sin(0.01 * k), 0.05]]), 300))
    np.testing.assert_allclose(a[:, :, :4], b[:, :, :4], atol=1e-9)
    assert replace(coarse.params.timing, substeps=2).substeps == 2
