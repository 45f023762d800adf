"""isp_core.recorded_motion: base motion from a bag (the graph's blocks or an Imu stream)
and from a CSV of rates."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from isp_core.bag import BagWriter, make_qos
from isp_core.disturbances import BaseSeries, make_profile
from isp_core.recorded_motion import BagMotionProfile, CsvRatesProfile
from isp_core.simulation import Scenario, simulate
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation, Slerp

from isp_core.config import ConfigError, default_files, load_node_params

TS = get_typestore(Stores.ROS2_JAZZY)
DT = 1e-3
TOPIC = "/isp/base/motion"  # the graph's: MultiDOFJointTrajectory blocks
IMU_TOPIC = "/isp/base/imu"  # a vehicle IMU: one sensor_msgs/Imu per sample
BLOCK = 10


def _flat(**over: Any) -> dict[str, Any]:
    flat = load_node_params("isp_swing_table", [p for p in default_files() if p.exists()])
    flat.pop("scenario.duration_s", None)
    for k, v in over.items():
        flat["profile." + k.replace("__", ".")] = v
    return flat


def _source(kind: str = "swing_table") -> Any:
    return make_profile(_flat(type=kind))


def _imu(t_ns: int, q: np.ndarray, w: np.ndarray, f: np.ndarray) -> bytes:
    t = TS.types
    v3 = t["geometry_msgs/msg/Vector3"]
    msg = t["sensor_msgs/msg/Imu"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9),
            frame_id="base_link",
        ),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        orientation_covariance=np.zeros(9),
        angular_velocity=v3(x=w[0], y=w[1], z=w[2]),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=v3(x=f[0], y=f[1], z=f[2]),
        linear_acceleration_covariance=np.zeros(9),
    )
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/Imu"))


def _block(items: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]) -> bytes:
    """The graph's base-motion message: points at header stamp + time_from_start."""
    t = TS.types
    v3, twist = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Twist"]
    zero = v3(x=0.0, y=0.0, z=0.0)
    t0 = items[0][0]
    points = []
    for t_ns, q, w, f in items:
        dt = t_ns - t0
        points.append(
            t["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
                transforms=[
                    t["geometry_msgs/msg/Transform"](
                        translation=zero,
                        rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                    )
                ],
                velocities=[twist(linear=zero, angular=v3(x=w[0], y=w[1], z=w[2]))],
                accelerations=[twist(linear=v3(x=f[0], y=f[1], z=f[2]), angular=zero)],
                time_from_start=t["builtin_interfaces/msg/Duration"](
                    sec=dt // 10**9, nanosec=dt % 10**9
                ),
            )
        )
    msg = t["trajectory_msgs/msg/MultiDOFJointTrajectory"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=t0 // 10**9, nanosec=t0 % 10**9),
            frame_id="world",
        ),
        joint_names=["base_link"],
        points=points,
    )
    return bytes(TS.serialize_cdr(msg, "trajectory_msgs/msg/MultiDOFJointTrajectory"))


def _write_bag(
    path: Path, series: BaseSeries, t0_ns: int = 0, keep: Any = None, kind: str = "blocks"
) -> Path:
    """The series as the graph records it (``blocks`` of BLOCK on TOPIC) or as a vehicle
    IMU (``imu``: one Imu per sample on IMU_TOPIC)."""
    topic = TOPIC if kind == "blocks" else IMU_TOPIC
    typ = (
        "trajectory_msgs/msg/MultiDOFJointTrajectory" if kind == "blocks" else "sensor_msgs/msg/Imu"
    )
    pending: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
    with BagWriter(path, compression="none") as w:
        w.add_topic(topic, typ, [make_qos(100)])
        for k in range(len(series)):
            if keep is not None and not keep(k):
                continue
            s = series[k]
            t_ns = t0_ns + round(float(series.t_s[k]) * 1e9)
            item = (t_ns, s.quat_gb_xyzw[0], s.omega_b_rad_s[0], s.specific_force_b_m_s2[0])
            if kind == "imu":
                w.write(topic, _imu(*item), t_ns)
                continue
            pending.append(item)
            if len(pending) == BLOCK:
                w.write(topic, _block(pending), pending[0][0])
                pending = []
        if pending:
            w.write(topic, _block(pending), pending[0][0])
    return path


@pytest.mark.parametrize("kind", ["blocks", "imu"])
def test_bag_samples_on_grid_are_the_recorded_ones(tmp_path: Path, kind: str) -> None:
    src = _source().samples(401, DT, 1)  # 401: a short last block
    bag = _write_bag(tmp_path / "b", src, t0_ns=7 * 10**9, kind=kind)  # stamps need not start at 0
    over = {} if kind == "blocks" else {"bag__topic": IMU_TOPIC}
    p = make_profile(_flat(type="bag", bag__path=str(bag), **over))
    assert isinstance(p, BagMotionProfile) and p.n_samples == 401
    got = p.samples(401, DT, 3)
    for name in ("quat_gb_xyzw", "omega_b_rad_s", "specific_force_b_m_s2"):
        for m in range(3):
            np.testing.assert_array_equal(getattr(got, name)[:, m], getattr(src, name)[:, 0])
    with pytest.raises(ValueError, match="shorter than the run"):
        p.samples(402, DT, 1)


def test_offline_run_on_the_bag_equals_the_original_profile(tmp_path: Path) -> None:
    duration = 0.3
    n = round(duration / DT)
    scen = Scenario.load([]).with_overrides(
        "/**", {"scenario.duration_s": duration, "profile.type": "swing_table"}
    )
    bag = _write_bag(tmp_path / "b", make_profile(scen.swing_table).samples(n + 1, DT, 1))
    a = simulate(scen)
    b = simulate(
        scen.with_overrides(
            "isp_swing_table", {"profile.type": "bag", "profile.bag.path": str(bag)}
        )
    )
    np.testing.assert_array_equal(a.los_angle_rad, b.los_angle_rad)
    np.testing.assert_array_equal(a.base_rate_rad_s, b.base_rate_rad_s)
    assert np.ptp(a.base_rate_rad_s[0, :, 0]) > 1e-3  # the base actually moved


def test_bag_between_stamps_interpolates_linearly_and_by_slerp(tmp_path: Path) -> None:
    src = _source().samples(101, DT, 1)
    bag = _write_bag(tmp_path / "b", src, keep=lambda k: k % 2 == 0)  # a 500 Hz IMU
    p = BagMotionProfile(bag, TOPIC, 0.0, False, 1.5)
    got = p.samples(100, DT, 1)
    odd = np.arange(1, 99, 2)
    w_mid = 0.5 * (src.omega_b_rad_s[odd - 1, 0] + src.omega_b_rad_s[odd + 1, 0])
    np.testing.assert_allclose(got.omega_b_rad_s[odd, 0], w_mid, rtol=0, atol=1e-15)
    rot = Rotation.from_quat(src.quat_gb_xyzw[::2, 0])  # scipy: (x, y, z, w) too
    ref = Slerp(src.t_s[::2], rot)(src.t_s[odd])
    err = (Rotation.from_quat(got.quat_gb_xyzw[odd, 0]) * ref.inv()).magnitude()
    assert err.max() < 1e-12
    even = np.arange(0, 100, 2)
    np.testing.assert_array_equal(got.quat_gb_xyzw[even, 0], src.quat_gb_xyzw[even, 0])


def test_bag_start_offset_and_loop(tmp_path: Path) -> None:
    src = _source().samples(100, DT, 1)
    bag = _write_bag(tmp_path / "b", src)
    off = BagMotionProfile(bag, TOPIC, 0.025, False, 1.5).samples(50, DT, 1)
    np.testing.assert_array_equal(off.omega_b_rad_s[:, 0], src.omega_b_rad_s[25:75, 0])
    looped = BagMotionProfile(bag, TOPIC, 0.0, True, 1.5).samples(250, DT, 1)
    idx = np.arange(250) % 100  # the period is the 100 samples: the last, then the first
    np.testing.assert_array_equal(looped.quat_gb_xyzw[:, 0], src.quat_gb_xyzw[idx, 0])
    np.testing.assert_array_equal(looped.omega_b_rad_s[:, 0], src.omega_b_rad_s[idx, 0])


def _float_bag(path: Path) -> Path:
    t = TS.types
    with BagWriter(path) as w:
        w.add_topic(TOPIC, "std_msgs/msg/Float64MultiArray", [make_qos(10)])  # no base motion
        msg = t["std_msgs/msg/Float64MultiArray"](
            layout=t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0), data=np.zeros(1)
        )
        w.write(TOPIC, bytes(TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray")), 1)
    return path


def test_bad_bags_are_refused_with_a_reason(tmp_path: Path) -> None:
    src = _source().samples(50, DT, 1)
    good = _write_bag(tmp_path / "good", src)
    gap = _write_bag(tmp_path / "gap", src, keep=lambda k: k != 20)
    bad_q = tmp_path / "badq"
    with BagWriter(bad_q) as w:
        w.add_topic(TOPIC, "sensor_msgs/msg/Imu", [make_qos(10)])
        for k in range(5):
            w.write(TOPIC, _imu(k * 10**6, np.zeros(4), np.zeros(3), np.zeros(3)), k)
    cases = [
        ({"bag__path": str(tmp_path / "absent")}, "no such file"),
        ({"bag__path": ""}, "profile.bag.path is empty"),
        (
            {"bag__path": str(_float_bag(tmp_path / "f"))},
            "expected trajectory_msgs/msg/MultiDOFJointTrajectory or sensor_msgs/msg/Imu",
        ),
        ({"bag__path": str(good), "bag__topic": "/other/imu"}, "not in the bag"),
        ({"bag__path": str(gap)}, "gap of 0.002000 s after 0.019"),
        ({"bag__path": str(bad_q)}, "not a unit quaternion"),
    ]
    for over, reason in cases:
        with pytest.raises(ConfigError, match=reason):
            make_profile(_flat(type="bag", **over))
    # shorter than the run: refused when the profile is made, naming the duration
    flat = {**_flat(type="bag", bag__path=str(good)), "scenario.duration_s": 0.2}
    with pytest.raises(ConfigError, match=r"shorter than the run \(scenario.duration_s = 0.2"):
        make_profile(flat)


# ----------------------------------------------------------------------------- CSV of rates
def _rates_csv(path: Path, t: np.ndarray, w: np.ndarray, extra: str = "") -> Path:
    lines = ["# base rates", "t_s,omega_x_rad_s,omega_y_rad_s,omega_z_rad_s" + extra]
    lines += [",".join(repr(float(v)) for v in (tk, *wk)) for tk, wk in zip(t, w, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_rates_constant_rate_gives_the_exact_rotation(tmp_path: Path) -> None:
    t = np.arange(0, 501) * DT
    w = np.tile([0.3, -0.2, 0.5], (t.shape[0], 1))
    rpy0 = [0.01, -0.02, 0.3]
    f = _rates_csv(tmp_path / "r.csv", t, w)
    p = make_profile(
        _flat(type="csv_rates", csv_rates__path=str(f), csv_rates__initial_rpy_rad=rpy0)
    )
    assert isinstance(p, CsvRatesProfile)
    tq = np.linspace(0.0, 0.5, 37)  # off the rows too
    got = p._series(tq, 1)
    r0 = Rotation.from_euler("ZYX", rpy0[::-1])  # R = Rz(yaw) Ry(pitch) Rx(roll)
    ref = r0 * Rotation.from_rotvec(tq[:, None] * w[0])  # body rate: right-multiplied
    err = (Rotation.from_quat(got.quat_gb_xyzw[:, 0]) * ref.inv()).magnitude()
    assert err.max() < 1e-12
    g = ref.inv().apply([0.0, 0.0, 9.80665])
    np.testing.assert_allclose(got.specific_force_b_m_s2[:, 0], g, rtol=0, atol=1e-11)


def test_csv_rates_rows_exact_and_second_order_on_a_coning_motion(tmp_path: Path) -> None:
    src_p = _source("swing_table")  # pitch + yaw: non-commuting rotations
    ref = src_p.samples(1001, DT, 1)
    errs = []
    for step in (2, 1):
        idx = np.arange(0, 1001, step)
        f = _rates_csv(tmp_path / f"r{step}.csv", ref.t_s[idx], ref.omega_b_rad_s[idx, 0])
        q0 = Rotation.from_quat(ref.quat_gb_xyzw[0, 0]).as_euler("ZYX")[::-1]
        p = CsvRatesProfile(f, q0.tolist())
        got = p.samples(1001, DT, 1)
        if step == 1:  # on the rows: the file's rates bit for bit
            np.testing.assert_array_equal(got.omega_b_rad_s[:, 0], ref.omega_b_rad_s[:, 0])
        e = (
            Rotation.from_quat(got.quat_gb_xyzw[:, 0])
            * Rotation.from_quat(ref.quat_gb_xyzw[:, 0]).inv()
        )
        errs.append(e.magnitude().max())
    assert errs[1] < 1e-6
    assert 3.0 < errs[0] / errs[1] < 5.0, errs  # O(h^2): linear rate between rows


def test_csv_rates_refuses_bad_files(tmp_path: Path) -> None:
    t = np.arange(0, 10) * DT
    f = tmp_path / "bad.csv"
    f.write_text("t_s,omega_x_rad_s,omega_y_rad_s\n" + "\n".join(f"{x},0,0" for x in t) + "\n")
    with pytest.raises(ConfigError, match="missing column omega_z_rad_s"):
        make_profile(_flat(type="csv_rates", csv_rates__path=str(f)))
    late = _rates_csv(tmp_path / "late.csv", t + 0.5, np.zeros((10, 3)))
    with pytest.raises(ConfigError, match=r"first time 0\.5 s must be <= 0"):
        make_profile(_flat(type="csv_rates", csv_rates__path=str(late)))
    ok = _rates_csv(tmp_path / "ok.csv", t, np.zeros((10, 3)))
    with pytest.raises(ConfigError, match="shorter than the run"):
        make_profile({**_flat(type="csv_rates", csv_rates__path=str(ok)), "scenario.duration_s": 1})
    with pytest.raises(ValueError, match="shorter than the run"):
        make_profile(_flat(type="csv_rates", csv_rates__path=str(ok))).samples(20, DT, 1)
    assert math.isfinite(make_profile(_flat(type="csv_rates", csv_rates__path=str(ok))).end_time_s)


# ----------------------------------------------------------------------------- isp-sim --from-bag
def test_isp_sim_from_bag_reruns_the_stored_parameters(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from isp_core.cli.sim import main

    from isp_core.config import NODE_NAMES

    case = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "case2.yaml"
    merged: dict[str, Any] = {}
    for node in reversed(NODE_NAMES):  # as isp_record --params-file stores them
        merged.update(load_node_params(node, None, [case]))
    merged.update({"scenario.duration_s": 0.25, "type": "smc"})
    bag = tmp_path / "run"
    with BagWriter(bag) as w:
        w.add_topic(TOPIC, "trajectory_msgs/msg/MultiDOFJointTrajectory", [make_qos(10)])
        w.add_metadata("isp_params", {k: json.dumps(v) for k, v in merged.items()})
    out = tmp_path / "out"
    argv = [
        "--from-bag",
        str(bag),
        "--out",
        str(out),
        "--no-plots",
        "--quiet",
        "--transient",
        "0.1",
    ]
    assert main(argv) == 0
    scen = Scenario.load([case]).with_overrides("/**", {"scenario.duration_s": 0.25})
    off = simulate(scen.with_controller("smc"))
    got = np.load(out / "timeseries_smc.npz")  # the bag's controller by default
    np.testing.assert_array_equal(got["los_angle_rad"], off.los_angle_rad[0])
    capsys.readouterr()
    with BagWriter(tmp_path / "bare") as w:
        w.add_topic(TOPIC, "trajectory_msgs/msg/MultiDOFJointTrajectory", [make_qos(10)])
    assert main(["--from-bag", str(tmp_path / "bare"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no isp_params metadata" in err[0]
