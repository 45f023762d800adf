"""Rate gyro and encoder models: statistics, seeding, switches, parameter loading."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from isp_core.sensors import (
    Encoder,
    EncoderParams,
    GyroParams,
    RateGyro,
    member_rng,
)

from isp_core.config import ConfigError, default_config_dir, default_files, load_node_params

DT = 1e-3


def _plant_params() -> dict[str, object]:
    files = [p for p in default_files() if p.exists()]
    return load_node_params("isp_plant", files)


def _gyro(**kw: object) -> GyroParams:
    base = GyroParams(
        ideal=False,
        noise_density_rad_s_sqrt_hz=0.0,
        bias_rad_s=(0.0, 0.0, 0.0),
        turn_on_bias_sigma_rad_s=0.0,
        bias_random_walk_rad_s2_sqrt_hz=0.0,
        scale_factor_error_ppm=(0.0, 0.0, 0.0),
        resolution_rad_s=0.0,
        range_rad_s=0.0,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


def _run(gyro: RateGyro, omega: np.ndarray, steps: int) -> np.ndarray:
    return np.stack([gyro.sample(omega) for _ in range(steps)], axis=1)  # (N, K, 3)


def test_default_files_build_both_models() -> None:
    flat = _plant_params()
    g = GyroParams.from_params(flat)
    e = EncoderParams.from_params(flat)
    assert e.lsb_rad == pytest.approx(2 * np.pi / 2**e.bits_per_rev)
    assert not g.ideal and g.noise_density_rad_s_sqrt_hz > 0
    assert (default_config_dir() / "sensors.yaml").is_file()


def test_from_params_refuses_typos_and_bad_values() -> None:
    flat = dict(_plant_params())
    flat["sensors.gyro.noise_densty"] = 1.0
    with pytest.raises(ConfigError, match="noise_densty"):
        GyroParams.from_params(flat)
    flat = dict(_plant_params())
    flat["sensors.encoder.bits_per_rev"] = 0
    with pytest.raises(ConfigError, match="bits_per_rev"):
        EncoderParams.from_params(flat)
    flat = dict(_plant_params())
    del flat["sensors.gyro.range_rad_s"]
    with pytest.raises(ConfigError, match="range_rad_s: missing"):
        GyroParams.from_params(flat)


def test_ideal_gyro_is_exact() -> None:
    g = RateGyro(_gyro(ideal=True, noise_density_rad_s_sqrt_hz=1.0), 2, DT, seed=3)
    w = np.array([[0.1, -0.2, 0.3], [1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(g.sample(w), w)
    np.testing.assert_array_equal(g.angular_velocity_variance(), np.zeros(3))


def test_white_noise_sigma_follows_density() -> None:
    density = 3.0e-4
    g = RateGyro(_gyro(noise_density_rad_s_sqrt_hz=density), 4, DT, seed=11)
    y = _run(g, np.zeros((4, 3)), 5000)
    sigma = density / np.sqrt(DT)
    assert g.white_noise_sigma_rad_s == pytest.approx(sigma)
    # 60000 samples: the std estimate is within ~0.6 % (1 sigma); allow 3 %.
    assert np.std(y) == pytest.approx(sigma, rel=0.03)
    assert abs(np.mean(y)) < 4 * sigma / np.sqrt(y.size)
    np.testing.assert_allclose(g.angular_velocity_variance(), sigma**2)
    # Successive samples are uncorrelated (white).
    r = np.corrcoef(y[:, :-1, 0].ravel(), y[:, 1:, 0].ravel())[0, 1]
    assert abs(r) < 0.03


def test_batch_equals_single_runs_and_block_size_is_irrelevant() -> None:
    p = _gyro(
        noise_density_rad_s_sqrt_hz=1e-4,
        turn_on_bias_sigma_rad_s=1e-3,
        bias_random_walk_rad_s2_sqrt_hz=1e-3,
    )
    w = np.tile([0.1, 0.2, -0.3], (3, 1))
    batch = _run(RateGyro(p, 3, DT, seed=5, block_steps=64), w, 150)
    for i in range(3):
        single = _run(RateGyro(p, 1, DT, seed=5, members=[i], block_steps=7), w[:1], 150)
        np.testing.assert_array_equal(batch[i], single[0])
    assert not np.allclose(batch[0], batch[1])
    other_seed = _run(RateGyro(p, 1, DT, seed=6, block_steps=64), w[:1], 150)
    assert not np.allclose(batch[0], other_seed[0])


def test_turn_on_bias_statistics_and_fixed_bias() -> None:
    sigma = 2e-3
    g = RateGyro(_gyro(turn_on_bias_sigma_rad_s=sigma, bias_rad_s=(1.0, 0.0, -1.0)), 2000, DT, 1)
    b = g.sample(np.zeros((2000, 3))) - np.array([1.0, 0.0, -1.0])
    np.testing.assert_allclose(np.std(b, axis=0), sigma, rtol=0.08)
    np.testing.assert_allclose(np.mean(b, axis=0), 0.0, atol=4 * sigma / np.sqrt(2000))
    # Constant in time.
    np.testing.assert_array_equal(g.sample(np.zeros((2000, 3))) - np.array([1.0, 0.0, -1.0]), b)


def test_bias_random_walk_variance_grows_linearly() -> None:
    k = 0.01
    n = 600
    g = RateGyro(_gyro(bias_random_walk_rad_s2_sqrt_hz=k), n, DT, seed=2)
    y = _run(g, np.zeros((n, 3)), 1001)
    assert np.all(y[:, 0] == 0.0)  # r_0 = 0
    # After 1000 steps (1 s): var = k^2 t; estimate from 1800 values within ~3.3 %.
    assert np.var(y[:, 1000]) == pytest.approx(k**2 * 1.0, rel=0.12)
    assert np.var(y[:, 250]) == pytest.approx(k**2 * 0.25, rel=0.12)


def test_scale_factor_range_and_quantisation() -> None:
    g = RateGyro(
        _gyro(
            scale_factor_error_ppm=(1000.0, -2000.0, 0.0), range_rad_s=2.0, resolution_rad_s=0.01
        ),
        1,
        DT,
        0,
    )
    y = g.sample(np.array([[1.0, 1.0, 5.0]]))
    # 1.001 -> 1.00, 0.998 -> 1.00, 5 -> clipped to 2.0
    np.testing.assert_allclose(y, [[1.0, 1.0, 2.0]])
    y = g.sample(np.array([[0.123, -0.0549, -3.0]]))
    np.testing.assert_allclose(y, [[0.12, -0.05, -2.0]])
    g2 = RateGyro(_gyro(scale_factor_error_ppm=(1000.0, -2000.0, 0.0)), 1, DT, 0)
    np.testing.assert_allclose(g2.sample(np.array([[1.0, 1.0, 1.0]])), [[1.001, 0.998, 1.0]])


def test_bad_inputs_raise() -> None:
    g = RateGyro(_gyro(), 2, DT, 0)
    with pytest.raises(ValueError, match="shape"):
        g.sample(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        g.sample(np.array([[np.nan, 0, 0], [0, 0, 0]]))
    with pytest.raises(ValueError, match="dt_s"):
        RateGyro(_gyro(), 2, 0.0, 0)
    with pytest.raises(ValueError, match="members"):
        RateGyro(_gyro(), 2, DT, 0, members=[1])
    with pytest.raises(ValueError):
        member_rng(-1, 0, 0)


def test_encoder_quantisation_noise_and_seeding() -> None:
    p = EncoderParams(ideal=False, bits_per_rev=12, noise_sigma_rad=0.0, offset_rad=(0.01, 0.0))
    e = Encoder(p, 1, seed=0)
    lsb = 2 * np.pi / 4096
    q = np.array([[0.3, -1.234]])
    y = e.sample(q)
    np.testing.assert_allclose(y / lsb, np.round(y / lsb), atol=1e-9)
    assert np.all(np.abs(y - (q + np.array([0.01, 0.0]))) <= lsb / 2 + 1e-15)
    np.testing.assert_allclose(e.angle_variance(), lsb**2 / 12)
    # Quantisation error is uniform on +-LSB/2: its RMS over a fine sweep is LSB/sqrt(12).
    sweep = np.linspace(0.0, 1.0, 20001)
    errs = np.array([Encoder(p, 1, 0).sample([[a, 0.0]])[0, 0] - a - 0.01 for a in sweep[::20]])
    assert np.sqrt(np.mean(errs**2)) == pytest.approx(lsb / np.sqrt(12), rel=0.1)

    pn = replace(p, bits_per_rev=24, noise_sigma_rad=1e-3)
    batch = Encoder(pn, 3, seed=9)
    yb = np.stack([batch.sample(np.zeros((3, 2))) for _ in range(2000)], axis=1)
    assert np.std(yb - [0.01, 0.0]) == pytest.approx(1e-3, rel=0.05)
    single = Encoder(pn, 1, seed=9, members=[2])
    ys = np.stack([single.sample(np.zeros((1, 2))) for _ in range(2000)], axis=1)
    np.testing.assert_array_equal(yb[2], ys[0])
    ideal = Encoder(replace(pn, ideal=True), 1, seed=9)
    np.testing.assert_array_equal(ideal.sample(q), q)
    with pytest.raises(ValueError, match="shape"):
        ideal.sample(np.zeros((1, 3)))
