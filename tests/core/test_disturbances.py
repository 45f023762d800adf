"""Base-motion profiles: attitude/rate consistency, paper cases, road model, CSV, factory."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from isp_core.base_motion import quat_multiply as _qmul  # checked against scipy in test_base_gaps
from isp_core.disturbances import (
    GRAVITY_M_S2,
    ISO8608_GD_N0_M3,
    BaseSample,
    BaseSeries,
    CsvProfile,
    RoadProfile,
    SweepProfile,
    euler_to_quat,
    make_profile,
)
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from isp_core.config import ConfigError, default_files, load_node_params

TYPES = ["still", "case1", "case2", "swing_table", "sweep", "road"]
DEG = math.pi / 180


def _params(**over: object) -> dict[str, object]:
    flat = load_node_params("isp_swing_table", [p for p in default_files() if p.exists()])
    flat.update({f"profile.{k.replace('__', '.')}": v for k, v in over.items()})
    return flat


def _omega_from_quat_fd(profile, t: np.ndarray, n: int, h: float = 1e-6) -> np.ndarray:
    """omega_B = 2 vec(q^* dq/dt) with dq/dt by central differences (q rotates B into G)."""
    out = []
    for tk in t:
        qp, qm, q0 = (profile.sample(tk + d, n).quat_gb_xyzw for d in (h, -h, 0.0))
        qp = np.where(np.sum(qp * q0, -1, keepdims=True) < 0, -qp, qp)
        qm = np.where(np.sum(qm * q0, -1, keepdims=True) < 0, -qm, qm)
        conj = q0 * np.array([-1, -1, -1, 1])
        out.append(2 * _qmul(conj, (qp - qm) / (2 * h))[..., :3])
    return np.stack(out)


@pytest.mark.parametrize("kind", TYPES)
def test_rate_is_consistent_with_attitude(kind: str) -> None:
    over: dict[str, object] = {"type": kind}
    if kind == "sweep":
        over["sweep__kind"] = "log"  # chirp: frequency and amplitude vary
    p = make_profile(_params(**over))
    t = np.array([0.013, 0.31, 0.77, 1.41, 1.6, 2.27, 3.9])
    n = 2
    fd = _omega_from_quat_fd(p, t, n)
    omega = np.stack([p.sample(tk, n).omega_b_rad_s for tk in t])
    scale = max(1e-3, float(np.max(np.abs(omega))))
    np.testing.assert_allclose(omega, fd, atol=2e-6 * scale)
    if kind != "still":
        assert np.max(np.abs(omega)) > 1e-3


def test_quaternion_and_specific_force_match_scipy() -> None:
    rng = np.random.default_rng(0)
    ang = rng.uniform(-0.6, 0.6, size=(20, 3))
    q = euler_to_quat(ang)
    ref = Rotation.from_euler("ZYX", ang[:, ::-1]).as_quat()  # scipy: x, y, z, w
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)
    # A tilted, heaving base: f_B = R_G^B [0, 0, a_z + g].
    p = make_profile(_params(type="swing_table", heave__amplitude_m_s2=2.0))
    s = p.sample(0.2, 1)
    R = Rotation.from_quat(s.quat_gb_xyzw).as_matrix()[0]
    az = 2.0 * math.sin(2 * math.pi * 1.0 * 0.2)
    np.testing.assert_allclose(
        s.specific_force_b_m_s2[0], R.T @ [0, 0, az + GRAVITY_M_S2], atol=1e-12
    )
    still = make_profile(_params(type="still")).sample(1.0, 3)
    np.testing.assert_allclose(still.specific_force_b_m_s2, [[0, 0, GRAVITY_M_S2]] * 3)
    np.testing.assert_allclose(still.quat_gb_xyzw, [[0, 0, 0, 1]] * 3)


@pytest.mark.parametrize(
    ("interp", "angle_amp", "rate_amp"),
    [
        ("angle_deg", 1.5 * DEG, 1.5 * DEG * 2 * math.pi),
        ("rate_deg_s", 1.5 * DEG / (2 * math.pi), 1.5 * DEG),
        ("rate_rad_s", 1.5 / (2 * math.pi), 1.5),
    ],
)
def test_case1_interpretations(interp: str, angle_amp: float, rate_amp: float) -> None:
    p = make_profile(_params(type="case1", case1__interpretation=interp))
    s = p.samples(2000, 1e-3, 1)
    rot = Rotation.from_quat(s.quat_gb_xyzw[:, 0])
    rx = rot.as_rotvec()
    # Rotation about base x only (profile.axis = x).
    np.testing.assert_allclose(rx[:, 1:], 0.0, atol=1e-15)
    np.testing.assert_allclose(s.omega_b_rad_s[:, 0, 1:], 0.0, atol=1e-15)
    assert np.ptp(rx[:, 0]) == pytest.approx(2 * angle_amp, rel=1e-5)
    assert np.ptp(s.omega_b_rad_s[:, 0, 0]) == pytest.approx(2 * rate_amp, rel=1e-5)
    if interp != "angle_deg":  # starts level and at rest
        np.testing.assert_allclose(rx[0], 0.0, atol=1e-15)
        t = s.t_s
        np.testing.assert_allclose(
            s.omega_b_rad_s[:, 0, 0], rate_amp * np.sin(2 * np.pi * t), atol=1e-12
        )


@pytest.mark.parametrize(("axis", "index"), [("x", 0), ("y", 1), ("z", 2)])
def test_axis_parameter_selects_the_base_axis(axis: str, index: int) -> None:
    s = make_profile(_params(type="case1", axis=axis)).sample(0.1, 1)
    w = s.omega_b_rad_s[0]
    assert abs(w[index]) > 0 and np.count_nonzero(w) == 1


def test_case2_bump_continuous_and_as_written() -> None:
    t = np.arange(0, 4000) * 1e-3
    h = 1.22 * DEG
    cont = make_profile(_params(type="case2")).samples(4000, 1e-3, 1)
    lit = make_profile(_params(type="case2", case2__phase="as_written")).samples(4000, 1e-3, 1)
    a_cont = Rotation.from_quat(cont.quat_gb_xyzw[:, 0]).as_rotvec()[:, 0]
    a_lit = Rotation.from_quat(lit.quat_gb_xyzw[:, 0]).as_rotvec()[:, 0]
    # t_l = 1.375 s is a sine trough: both forms agree and follow Eq. 53.
    np.testing.assert_allclose(a_cont, a_lit, atol=1e-12)
    inside = (t >= 1.375) & (t <= 1.875)
    np.testing.assert_allclose(a_cont[inside], h * (1 + np.sin(4 * np.pi * t[inside])), atol=1e-12)
    np.testing.assert_array_equal(a_cont[~inside], 0.0)
    assert np.max(a_cont) == pytest.approx(2 * h, rel=1e-6)
    assert np.max(np.abs(np.diff(a_cont))) < 2 * h * 2 * np.pi / 0.5 * 1e-3
    # Off-trough start: the literal formula jumps, the continuous one does not.
    off = {"type": "case2", "case2__start_time_s": 1.5}
    jump = make_profile(_params(**off, case2__phase="as_written")).samples(4000, 1e-3, 1)
    smooth = make_profile(_params(**off)).samples(4000, 1e-3, 1)
    aj = Rotation.from_quat(jump.quat_gb_xyzw[:, 0]).as_rotvec()[:, 0]
    asm = Rotation.from_quat(smooth.quat_gb_xyzw[:, 0]).as_rotvec()[:, 0]
    assert np.max(np.abs(np.diff(aj))) > 0.5 * h
    assert np.max(np.abs(np.diff(asm))) < 0.05 * h
    # mrad interpretation scales by 1e-3 rad / 1 deg.
    mr = make_profile(_params(type="case2", case2__interpretation="angle_mrad")).sample(1.625, 1)
    assert Rotation.from_quat(mr.quat_gb_xyzw).as_rotvec()[0, 0] == pytest.approx(2 * 1.22e-3)


def test_stepped_sweep_segments_and_amplitudes() -> None:
    p = make_profile(_params(type="sweep"))
    assert isinstance(p, SweepProfile)
    segs = p.segments()
    freqs = [s.frequency_hz for s in segs]
    assert freqs == _params()["profile.sweep.step_frequencies_hz"]
    dt = 1e-3
    n = int(p.total_duration_s / dt) + 10
    s = p.samples(n, dt, 1)
    w = s.omega_b_rad_s[:, 0, 0]
    rate_amp = 1.0 * DEG * 2 * np.pi * freqs[0]  # constant_rate law
    for seg in segs:
        m = (s.t_s >= seg.t_start_s) & (s.t_s <= seg.t_end_s)
        assert np.max(np.abs(w[m])) == pytest.approx(rate_amp, rel=2e-3)
    # Zero outside the sweep and at the step boundaries (fade to zero).
    assert np.all(w[s.t_s < 1.0] == 0.0) and np.all(w[s.t_s > p.total_duration_s] == 0.0)
    with pytest.raises(ValueError, match="stepped"):
        make_profile(_params(type="sweep", sweep__kind="linear")).segments()  # type: ignore[attr-defined]


def test_chirp_frequency_law() -> None:
    for kind in ("log", "linear"):
        p = make_profile(
            _params(type="sweep", sweep__kind=kind, sweep__amplitude_law="constant_angle")
        )
        assert isinstance(p, SweepProfile)
        # Instantaneous frequency = phase rate / 2 pi: count zero crossings in a window.
        t0, t1 = 10.0, 12.0
        t = np.arange(t0, t1, 1e-4)
        a = np.array([p.euler(np.array([tk]), 1)[0][0, 0, 0] for tk in t[::1]])
        crossings = np.count_nonzero(np.diff(np.signbit(a)))
        # integral of f over [t0, t1], two crossings per cycle
        tt = np.linspace(t0, t1, 2001)
        cycles = np.trapezoid(p.instantaneous_frequency_hz(tt), tt)
        assert crossings == pytest.approx(2 * cycles, abs=2)


def test_road_seeding_and_iso8608_variance() -> None:
    flat = _params(type="road")
    p = make_profile(flat)
    assert isinstance(p, RoadProfile)
    batch = p.samples(50, 0.01, 3)
    for i in range(3):
        single = make_profile(flat, first_member=i).samples(50, 0.01, 1)
        np.testing.assert_allclose(
            single.omega_b_rad_s[:, 0], batch.omega_b_rad_s[:, i], rtol=1e-12
        )
    assert not np.allclose(batch.omega_b_rad_s[:, 0], batch.omega_b_rad_s[:, 1])
    other = make_profile({**flat, "scenario.seed": 99}).samples(50, 0.01, 1)
    assert not np.allclose(other.omega_b_rad_s[:, 0], batch.omega_b_rad_s[:, 0])
    # Road elevation variance = integral of Gd(n) = Gd0 (n/n0)^-2 over the band.
    nmin, nmax = (
        flat["profile.road.spatial_frequency_min_cyc_m"],
        flat["profile.road.spatial_frequency_max_cyc_m"],
    )
    expected = ISO8608_GD_N0_M3["C"] * 0.01 * (1 / nmin - 1 / nmax)
    assert np.sum(p.wave_amplitude_m**2 / 2) == pytest.approx(expected, rel=0.05)
    assert ISO8608_GD_N0_M3["A"] == pytest.approx(16e-6) and ISO8608_GD_N0_M3["H"] == pytest.approx(
        262144e-6
    )


def test_half_car_matches_time_domain_simulation() -> None:
    flat = _params(type="road")
    p = make_profile(flat)
    assert isinstance(p, RoadProfile)
    v = p.vehicle
    speed = p.speed_m_s
    w = 2 * np.pi * 1.3
    tau = (v.cg_to_front_axle_m + v.cg_to_rear_axle_m) / speed
    a, b = v.cg_to_front_axle_m, v.cg_to_rear_axle_m

    def u(t: float) -> tuple[float, float]:
        return math.cos(w * t), -w * math.sin(w * t)

    def rhs(t: float, x: np.ndarray) -> list[float]:
        z, th, dz, dth, phi, dphi = x
        uf, duf = u(t)
        ur, dur = u(t - tau)
        ff = v.front_stiffness_n_m * (z + a * th - uf) + v.front_damping_n_s_m * (
            dz + a * dth - duf
        )
        fr = v.rear_stiffness_n_m * (z - b * th - ur) + v.rear_damping_n_s_m * (dz - b * dth - dur)
        # roll driven by left-right difference = the same cosine (left) minus zero (right)
        tw = v.track_width_m
        mf = (tw / 2) * (
            v.front_stiffness_n_m / 2 * (tw * phi - uf)
            + v.front_damping_n_s_m / 2 * (tw * dphi - duf)
        )
        mr = (tw / 2) * (
            v.rear_stiffness_n_m / 2 * (tw * phi - ur)
            + v.rear_damping_n_s_m / 2 * (tw * dphi - dur)
        )
        return [
            dz,
            dth,
            -(ff + fr) / v.mass_kg,
            (-a * ff + b * fr) / v.pitch_inertia_kg_m2,
            dphi,
            -(mf + mr) / v.roll_inertia_kg_m2,
        ]

    sol = solve_ivp(rhs, (0, 25), np.zeros(6), rtol=1e-10, atol=1e-12, dense_output=True)
    tt = np.linspace(22, 25, 31)
    x = sol.sol(tt)
    hz, hth, hphi = v.responses(np.array([w]), speed)
    e = np.exp(1j * w * tt)
    np.testing.assert_allclose(x[0], np.real(hz[0] * e), atol=1e-6)
    np.testing.assert_allclose(x[1], np.real(hth[0] * e), atol=1e-6)
    np.testing.assert_allclose(x[4], np.real(hphi[0] * e), atol=1e-6)
    # Quasi-static limit: heave follows the road, no pitch for long waves.
    hz0, hth0, _ = v.responses(np.array([1e-4]), speed)
    assert abs(hz0[0] - 1) < 1e-3 and abs(hth0[0]) < 1e-3


def test_series_and_sample_helpers() -> None:
    p = make_profile(_params(type="swing_table"))
    series = p.samples(100, 1e-3, 2)
    assert len(series) == 100 and series.batch_size == 2
    k = 37
    one = p.sample(k * 1e-3, 2)
    np.testing.assert_allclose(one.omega_b_rad_s, series[k].omega_b_rad_s, rtol=1e-14, atol=1e-16)
    assert one.batch_size == 2 and series[k].t_s == pytest.approx(k * 1e-3)
    both = BaseSample.concat([one, one])
    assert both.batch_size == 4
    st = BaseSeries.stack([series[0], series[1], series[2]])
    np.testing.assert_array_equal(st.quat_gb_xyzw, series.quat_gb_xyzw[:3])
    with pytest.raises(ValueError, match="same t_s"):
        BaseSample.concat([series[0], series[1]])


def _write_csv(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_csv_profile_and_errors(tmp_path: Path) -> None:
    t = np.linspace(0, 2, 401)
    rows = "\n".join(f"{a},{0.01 * np.sin(3 * a)},{0.02 * a},0,0.5" for a in t)
    good = _write_csv(
        tmp_path / "good.csv",
        "# swing table log\nt_s,roll_rad,pitch_rad,yaw_deg,accel_z_m_s2\n" + rows,
    )
    p = make_profile(_params(type="csv", csv__path=str(good)))
    assert isinstance(p, CsvProfile) and p.end_time_s == pytest.approx(2.0)
    s = p.sample(1.0, 1)
    np.testing.assert_allclose(s.omega_b_rad_s[0, 0], 0.03 * np.cos(3.0), atol=1e-7)
    fd = _omega_from_quat_fd(p, np.array([0.5, 1.2]), 1)
    np.testing.assert_allclose(
        np.stack([p.sample(x, 1).omega_b_rad_s for x in (0.5, 1.2)]), fd, atol=1e-8
    )
    with pytest.raises(ValueError, match="outside"):
        p.sample(2.5, 1)
    bad = {
        "missing.csv": "t_s,roll_rad,pitch_rad\n0,0,0\n1,0,0\n2,0,0\n3,0,0\n",
        "order.csv": "t_s,roll_rad,pitch_rad,yaw_rad\n0,0,0,0\n1,0,0,0\n1,0,0,0\n3,0,0,0\n",
        "text.csv": "t_s,roll_rad,pitch_rad,yaw_rad\n0,0,0,0\n1,x,0,0\n2,0,0,0\n3,0,0,0\n",
        "short.csv": "t_s,roll_rad,pitch_rad,yaw_rad\n0,0,0,0\n1,0,0,0\n",
        "fields.csv": "t_s,roll_rad,pitch_rad,yaw_rad\n0,0,0,0\n1,0,0\n2,0,0,0\n3,0,0,0\n",
        "notime.csv": "time,roll_rad,pitch_rad,yaw_rad\n0,0,0,0\n",
        "nan.csv": "t_s,roll_rad,pitch_rad,yaw_rad\n0,0,0,0\n1,nan,0,0\n2,0,0,0\n3,0,0,0\n",
    }
    for name, text in bad.items():
        path = _write_csv(tmp_path / name, text)
        with pytest.raises(ConfigError, match=name):
            make_profile(_params(type="csv", csv__path=str(path)))
    with pytest.raises(ConfigError, match="cannot read"):
        make_profile(_params(type="csv", csv__path=str(tmp_path / "absent.csv")))


def test_factory_refusals() -> None:
    with pytest.raises(ConfigError, match=r"profile\.axis"):
        make_profile(_params(type="swing_table", axis="z"))
    with pytest.raises(ConfigError, match=r"profile\.type"):
        make_profile(_params(type="wobble"))
    with pytest.raises(ConfigError, match=r"profile\.case1\.amplitud"):
        make_profile({**_params(), "profile.case1.amplitud": 1.0})
    with pytest.raises(ConfigError, match="step_cycles"):
        make_profile(_params(type="sweep", sweep__step_cycles=4))
    with pytest.raises(ValueError, match="n_batch"):
        make_profile(_params()).sample(0.0, 0)


def test_scenario_overlays_load() -> None:
    scen = Path(str(default_files()[0])).parent / "scenarios"
    for name, kind in [
        ("case1", "case1"),
        ("case2", "case2"),
        ("swing_table", "swing_table"),
        ("sweep", "sweep"),
        ("road", "road"),
    ]:
        files = [p for p in default_files() if p.exists()]
        flat = load_node_params("isp_swing_table", files, overlays=[scen / f"{name}.yaml"])
        assert flat["profile.type"] == kind and flat["scenario.name"] == name
        p = make_profile(flat)
        p.sample(float(flat["scenario.duration_s"]), 1)
        if kind == "sweep":
            assert isinstance(p, SweepProfile) and p.total_duration_s <= flat["scenario.duration_s"]
