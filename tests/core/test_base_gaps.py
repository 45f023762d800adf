"""Late base samples: dead reckoning, the gap filler, and the truth it keeps consistent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isp_core.base_motion import (
    BaseGapFiller,
    BaseSample,
    attitude_error_rad,
    dead_reckon,
    euler_to_quat,
)
from isp_core.disturbances import make_profile
from isp_core.plant import GimbalPlant, PlantParams
from scipy.spatial.transform import Rotation

from isp_core.config import default_files, load_node_params


def _files() -> list:
    return [p for p in default_files() if p.exists()]


def _case1():  # type: ignore[no-untyped-def]
    flat = load_node_params("isp_swing_table", _files())
    flat["profile.type"] = "case1"
    return make_profile(flat)


def test_dead_reckoning_turns_the_attitude_at_the_body_rate() -> None:
    rng = np.random.default_rng(3)
    q0 = euler_to_quat(rng.uniform(-0.5, 0.5, (4, 3)))
    w = rng.uniform(-2.0, 2.0, (4, 3))
    f = rng.normal(size=(4, 3))
    s = BaseSample(0.25, q0, w, f)
    out = dead_reckon(s, 0.25 + 0.07)
    # body rate: the turn composes on the right (q rotates B into G)
    ref = (Rotation.from_quat(q0) * Rotation.from_rotvec(w * 0.07)).as_quat()
    np.testing.assert_allclose(attitude_error_rad(out.quat_gb_xyzw, ref), 0.0, atol=1e-12)
    assert out.t_s == pytest.approx(0.32)
    assert out.omega_b_rad_s is w and out.specific_force_b_m_s2 is f
    np.testing.assert_allclose(np.linalg.norm(out.quat_gb_xyzw, axis=1), 1.0, atol=1e-12)


def test_the_hamilton_product_composes_rotations() -> None:
    from isp_core.base_motion import quat_multiply

    rng = np.random.default_rng(5)
    a, b = Rotation.random(6, random_state=1), Rotation.random(6, random_state=2)
    np.testing.assert_allclose(
        attitude_error_rad(quat_multiply(a.as_quat(), b.as_quat()), (a * b).as_quat()),
        0.0,
        atol=1e-12,
    )
    x, y = rng.normal(size=(3, 4)), rng.normal(size=(3, 4))  # bilinear, not only on units
    np.testing.assert_allclose(quat_multiply(2.0 * x, y), 2.0 * quat_multiply(x, y))


def test_attitude_error_is_the_rotation_angle() -> None:
    q = euler_to_quat(np.array([[0.1, -0.2, 0.3]]))
    turned = (Rotation.from_quat(q) * Rotation.from_rotvec([0.0, 0.3, 0.0])).as_quat()
    assert attitude_error_rad(q, turned)[0] == pytest.approx(0.3, abs=1e-12)
    assert attitude_error_rad(q, -q)[0] == pytest.approx(0.0, abs=1e-12)  # same attitude
    tiny = (Rotation.from_quat(q) * Rotation.from_rotvec([1e-9, 0.0, 0.0])).as_quat()
    assert attitude_error_rad(q, 3.0 * tiny)[0] == pytest.approx(1e-9, rel=1e-6)


def test_the_filler_passes_the_source_through_when_nothing_is_late() -> None:
    prof = _case1()
    first = prof.sample(0.0, 1)
    filler = BaseGapFiller(first)
    for k in range(1, 50):
        s = prof.sample(k * 1e-3, 1)
        assert filler.next(s, k * 1e-3) is s and filler.current is s
    assert (filler.filled, filler.resyncs, filler.offset) == (0, 0, None)


def _run(gaps: list[range], mode: str, steps: int = 700):  # type: ignore[no-untyped-def]
    """Case 1 base, zero torque, the source silent over ``gaps``: the truth's LOS angles
    and rates (steps + 1, 2) and the attitudes integrated (steps + 1, 4)."""
    flat = load_node_params("isp_plant", _files())
    params = PlantParams.from_params(flat)
    dt = params.timing.dt_s
    prof = _case1()
    plant = GimbalPlant(params, 1)
    first = prof.sample(0.0, 1)
    plant.reset(np.zeros((1, 2)), None, first)
    filler = BaseGapFiller(first)
    los, rate, att = [plant.truth.los_angles_rad[0]], [plant.truth.los_rates_rad_s[0]], []
    att.append(first.quat_gb_xyzw[0])
    for k in range(steps):
        base_k = filler.current
        t1 = (k + 1) * dt
        silent = any(k in g for g in gaps)
        if mode == "filler":
            base_k1 = filler.next(None if silent else prof.sample(t1, 1), t1)
        else:  # the old plant: hold the newest sample, then jump to the source's
            src = prof.sample(t1, 1)
            held = (base_k.quat_gb_xyzw, base_k.omega_b_rad_s, base_k.specific_force_b_m_s2)
            base_k1 = BaseSample(t1, *held) if silent else src
            filler.current = base_k1
        plant.step(np.zeros((1, 2)), base_k, base_k1)
        los.append(plant.truth.los_angles_rad[0])
        rate.append(plant.truth.los_rates_rad_s[0])
        att.append(base_k1.quat_gb_xyzw[0])
    return np.array(los), np.array(rate), np.array(att), filler, dt


def _drift(los: np.ndarray, rate: np.ndarray, dt: float) -> np.ndarray:
    """LOS angle moved minus the integral of the LOS rate (trapezoid) [rad]."""
    integ = np.concatenate([[[0.0, 0.0]], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt, axis=0)])
    return (los - los[0]) - integ


def test_the_truth_los_angle_follows_its_rate_through_base_gaps() -> None:
    """Case 1 base, the source silent for 100 ms at the swing's largest acceleration and
    for 60 ms later: the LOS angle keeps moving with the integral of the LOS rate (what
    a gyro on the platform sees), within the integration's own error; the old plant
    (hold the newest sample, then jump to the source's) lets it drift 5 mrad."""
    gaps = [range(200, 300), range(480, 540)]
    los, rate, att, filler, dt = _run(gaps, "filler")
    drift = np.abs(_drift(los, rate, dt))
    assert drift.max() < 2e-6, drift.max()
    # continuous attitude: no step larger than the rate times the period, anywhere
    w_max = 1.5 * math.pi / 180 * 2 * math.pi * 1.01  # Case 1: 1.5 deg at 1 Hz
    steps = attitude_error_rad(att[1:], att[:-1])
    assert steps.max() <= w_max * dt + 1e-9
    assert (filler.filled, filler.resyncs) == (160, 2)
    # the gaps' dead-reckoning error ends up in the offset, not in the truth
    assert 1e-3 < filler.max_resync_rad < 1e-2
    assert 1e-3 < filler.offset_rad < 2e-2
    old_los, old_rate, _, _, _ = _run(gaps, "hold")
    assert np.abs(_drift(old_los, old_rate, dt)).max() > 1e-3  # what the filler removes


def test_after_a_gap_the_attitude_turns_with_the_source() -> None:
    """Once the samples resume, the integrated attitude is the source's turned by a fixed
    offset: its motion is the source's, sample by sample."""
    _, _, att, filler, _ = _run([range(100, 180)], "filler", steps=400)
    prof = _case1()
    src = np.array([prof.sample(k * 1e-3, 1).quat_gb_xyzw[0] for k in range(401)])
    rel_src = attitude_error_rad(src[200:], src[181:-19])
    rel_att = attitude_error_rad(att[200:], att[181:-19])
    np.testing.assert_allclose(rel_att, rel_src, atol=1e-12)
    assert filler.offset is not None
