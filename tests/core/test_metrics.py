"""Metrics on synthetic signals with hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isp_core.metrics import (
    Metrics,
    compute_metrics,
    compute_metrics_batch,
    format_table,
    isolation_curve,
    percentiles,
    sine_amplitude,
)

DT = 1e-3
T = np.arange(0, 6000) * DT  # 6 s at 1 kHz


def test_pure_sine_rms_peak_ptp() -> None:
    A, f = 0.004, 2.0  # 4 mrad/s at 2 Hz, samples hit the peaks (1 kHz / 2 Hz / 4 = 125)
    rate = A * np.sin(2 * np.pi * f * T)
    ang = 0.002 * np.cos(2 * np.pi * f * T)
    m = compute_metrics(T, ang, np.zeros_like(T), rate)
    assert m.los_rate_rms_mrad_s == pytest.approx(1e3 * A / math.sqrt(2), rel=1e-12)
    assert m.los_rate_peak_mrad_s == pytest.approx(4.0, rel=1e-12)
    assert m.los_rate_ptp_mrad_s == pytest.approx(8.0, rel=1e-12)
    assert m.los_angle_rms_mrad == pytest.approx(2.0 / math.sqrt(2), rel=1e-12)
    assert m.los_angle_ptp_mrad == pytest.approx(4.0, rel=1e-12)
    assert m.tracking_error_rms_mrad == pytest.approx(m.los_angle_rms_mrad)
    assert m.window_start_s == pytest.approx(1.0) and m.duration_s == pytest.approx(6.0)
    assert m.saturation_time_s is None and m.isolation_db is None and m.torque_rms_nm is None


def test_tracking_error_window_excludes_transient() -> None:
    ref = np.where(T < 1.0, 0.1 * (1 - T), 0.0)
    ang = ref + np.where(T < 1.0, 0.05, 0.001 * np.sign(np.sin(2 * np.pi * T + 0.1)))
    m = compute_metrics(T, ang, ref, np.zeros_like(T))
    assert m.tracking_error_peak_total_mrad == pytest.approx(50.0)
    assert m.tracking_error_peak_mrad == pytest.approx(1.0)
    assert m.tracking_error_rms_mrad == pytest.approx(1.0)
    m0 = compute_metrics(T, ang, ref, np.zeros_like(T), transient_s=0.0)
    assert m0.tracking_error_peak_mrad == pytest.approx(50.0)


def test_saturation_time_of_square_wave_and_effort() -> None:
    # Command: +1 N m for the first 30 % of each 1 s period, 0.2 N m otherwise; limit 0.5.
    phase = (T % 1.0) < 0.3 - 1e-9
    cmd = np.where(phase, 1.0, 0.2)
    applied = np.clip(cmd, -0.5, 0.5)
    m = compute_metrics(
        T,
        np.zeros_like(T),
        np.zeros_like(T),
        np.zeros_like(T),
        torque_cmd_nm=cmd,
        torque_applied_nm=applied,
        torque_limit_nm=0.5,
    )
    assert m.saturation_time_s == pytest.approx(6 * 0.3, abs=1e-9)
    assert m.saturation_pct == pytest.approx(30.0, abs=1e-6)
    # Effort on the applied torque: 30 % at 0.5, 70 % at 0.2.
    msq = 0.3 * 0.25 + 0.7 * 0.04
    assert m.torque_rms_nm == pytest.approx(math.sqrt(msq), rel=1e-9)
    assert m.torque_sq_integral_nm2_s == pytest.approx(6 * msq, rel=1e-9)
    assert m.torque_abs_integral_nm_s == pytest.approx(6 * (0.3 * 0.5 + 0.7 * 0.2), rel=1e-9)
    assert m.torque_peak_nm == pytest.approx(0.5)
    # Without the command, saturation is read from the applied torque at the limit.
    m2 = compute_metrics(
        T,
        np.zeros_like(T),
        np.zeros_like(T),
        np.zeros_like(T),
        torque_applied_nm=applied,
        torque_limit_nm=0.5,
    )
    assert m2.saturation_time_s == pytest.approx(1.8, abs=1e-9)


def test_isolation_of_known_ratio() -> None:
    f = 1.0
    base = 0.1 * np.sin(2 * np.pi * f * T) + 0.02  # with an offset
    # LOS rate: 1/100 of the base rate, phase-shifted, plus a 7 Hz component and DC.
    los = 0.001 * np.sin(2 * np.pi * f * T + 0.7) + 0.0005 * np.sin(2 * np.pi * 7 * T) - 3e-4
    m = compute_metrics(
        T, np.zeros_like(T), np.zeros_like(T), los, base_rate_rad_s=base, disturbance_hz=f
    )
    assert m.isolation_db == pytest.approx(-40.0, abs=1e-9)
    assert m.los_rate_amplitude_mrad_s == pytest.approx(1.0, rel=1e-9)
    assert m.base_rate_amplitude_mrad_s == pytest.approx(100.0, rel=1e-9)
    # Non-integer frequency: fit over whole periods only (3.3 Hz, 5 s window).
    a = sine_amplitude(T, 0.3 * np.cos(2 * np.pi * 3.3 * T + 1.0), 3.3, 1.0, 6.0)
    assert a[0] == pytest.approx(0.3, rel=1e-9)
    # The span covers every whole period up to the end of the last sample's interval:
    # 5 periods in [1, 6); amplitude 1 for four of them and 3 in the last -> mean 1.4.
    x = np.sin(2 * np.pi * T) * np.where(T >= 5.0, 3.0, 1.0)
    assert sine_amplitude(T, x, 1.0, 1.0, 99.0)[0] == pytest.approx(1.4, rel=1e-9)
    assert sine_amplitude(T, x, 1.0, 1.0, 5.5)[0] == pytest.approx(1.0, rel=1e-9)
    with pytest.raises(ValueError, match="whole period"):
        sine_amplitude(T, np.sin(T), 0.1, 1.0, 6.0)


def test_batch_equals_single_runs_and_percentiles() -> None:
    rng = np.random.default_rng(4)
    n = 7
    amp = rng.uniform(0.001, 0.01, n)
    rate = amp[:, None] * np.sin(2 * np.pi * T)[None, :]
    ang = 0.5 * rate
    base = 0.2 * np.sin(2 * np.pi * T)
    runs = compute_metrics_batch(
        T, ang, np.zeros_like(T), rate, base_rate_rad_s=base, disturbance_hz=1.0
    )
    assert len(runs) == n
    for i in range(n):
        single = compute_metrics(
            T, ang[i], np.zeros_like(T), rate[i], base_rate_rad_s=base, disturbance_hz=1.0
        )
        for key, value in single.to_dict().items():
            other = runs[i].to_dict()[key]
            assert (value is None and other is None) or value == pytest.approx(other, rel=1e-12)
    np.testing.assert_allclose([r.los_rate_rms_mrad_s for r in runs], 1e3 * amp / math.sqrt(2))
    pc = percentiles(runs)
    vals = [r.isolation_db for r in runs]
    assert pc["isolation_db"]["p50"] == pytest.approx(float(np.median(vals)))
    assert pc["los_rate_peak_mrad_s"]["p95"] == pytest.approx(
        float(np.percentile([r.los_rate_peak_mrad_s for r in runs], 95))
    )
    assert "saturation_time_s" not in pc
    with pytest.raises(ValueError, match="compute_metrics_batch"):
        compute_metrics(T, ang, np.zeros_like(T), rate)


def test_isolation_curve_stepped_sine() -> None:
    gain = {0.5: 0.5, 2.0: 0.1, 5.0: 0.02}
    t = np.arange(0, 22000) * DT
    base = np.zeros_like(t)
    los = np.zeros_like(t)
    segs = []
    start = 0.0
    for f, g in gain.items():
        length = 8 / f
        m = (t >= start) & (t < start + length)
        base[m] = 0.05 * np.sin(2 * np.pi * f * (t[m] - start))
        los[m] = g * 0.05 * np.sin(2 * np.pi * f * (t[m] - start) - 1.0)
        segs.append((f, start + 1 / f, start + length - 1 / f))
        start += length
    curve = isolation_curve(t, np.stack([los, 2 * los]), base, segs)
    expected = 20 * np.log10(list(gain.values()))
    np.testing.assert_allclose(curve.isolation_db[0], expected, atol=1e-6)
    np.testing.assert_allclose(curve.isolation_db[1], expected + 20 * np.log10(2), atol=1e-6)
    np.testing.assert_allclose(curve.frequency_hz, list(gain))


def test_table_formats() -> None:
    def mk(v: float) -> Metrics:
        return compute_metrics(T, v * np.sin(T), np.zeros_like(T), v * np.cos(T))

    table = format_table({"BSMC-NN": mk(1e-4), "BSMC": mk(2e-4)})
    lines = table.strip().splitlines()
    assert lines[0] == "| Metric | BSMC-NN | BSMC |"
    assert "Tracking angle error, absolute maximum (mrad)" in lines[2]
    assert f"{1e3 * np.max(np.abs(1e-4 * np.sin(T[T >= 1]))):.3g}" in lines[2]
    assert lines[-1].endswith("| - | - |")  # isolation not computed
    text = format_table({"A": mk(1e-4)}, rows=["los_rate_rms_mrad_s"], style="text")
    assert "Angle velocity, RMS (mrad/s)" in text and len(text.strip().splitlines()) == 3
    with pytest.raises(ValueError, match="unknown metric"):
        format_table({"A": mk(1e-4)}, rows=["nope"])


def test_bad_inputs() -> None:
    z = np.zeros_like(T)
    with pytest.raises(ValueError, match="shape"):
        compute_metrics(T, z[:-1], z, z)
    with pytest.raises(ValueError, match="increasing"):
        compute_metrics(T[::-1], z, z, z)
    with pytest.raises(ValueError, match="transient"):
        compute_metrics(T, z, z, z, transient_s=10.0)
    with pytest.raises(ValueError, match="non-finite"):
        compute_metrics(T, np.full_like(T, np.nan), z, z)
    with pytest.raises(ValueError, match="no component"):
        compute_metrics(T, z, z, z, base_rate_rad_s=z, disturbance_hz=1.0)
