"""isp_core.cli.report: a bag of the graph's topics gives the offline tool's metrics.

The bag is built here from an offline simulation, message by message in the layout of
docs/INTERFACES.md (serialized by the independent rosbags library), so the report's
topic table and its sample alignment are checked against the simulation itself.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from isp_core.bag import BagError, BagWriter, make_qos
from isp_core.cli import report
from isp_core.disturbances import isolation_specs
from isp_core.simulation import Scenario, SimResult, simulate
from rosbags.typesys import Stores, get_typestore

from isp_core import metrics
from isp_core.config import default_files, load_node_params

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DURATION_S = 1.2
JOINTS = ["elevation_joint", "azimuth_joint"]


@pytest.fixture(scope="module")
def offline() -> SimResult:
    scen = Scenario.load([SCENARIO]).with_overrides("/**", {"scenario.duration_s": DURATION_S})
    return simulate(scen)


def _stamp(t_ns: int) -> object:
    sec, nsec = divmod(t_ns, 1_000_000_000)
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _header(t_ns: int, frame_id: str = "base_link") -> object:
    return T["std_msgs/msg/Header"](stamp=_stamp(t_ns), frame_id=frame_id)


def _multi(t_s: float, rows: dict[str, np.ndarray]) -> object:
    """The single-sample layout (no sample dimension), as older bags carry it."""
    dim = T["std_msgs/msg/MultiArrayDimension"]
    names = list(rows)
    return T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](
            dim=[
                dim(label="quantity:" + "|".join(names), size=len(names), stride=2 * len(names)),
                dim(label="axis:" + "|".join(JOINTS), size=2, stride=2),
            ],
            data_offset=1,
        ),
        data=np.concatenate([[t_s], *[np.asarray(rows[n]).reshape(2) for n in names]]),
    )


def _multi_block(samples: list[tuple[float, dict[str, np.ndarray]]]) -> object:
    """A block of samples: dims [sample, quantity, axis], the times first."""
    dim = T["std_msgs/msg/MultiArrayDimension"]
    names = list(samples[0][1])
    n, nq = len(samples), len(names)
    values = [np.asarray(rows[m]).reshape(2) for _, rows in samples for m in names]
    return T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](
            dim=[
                dim(label="sample", size=n, stride=n * nq * 2),
                dim(label="quantity:" + "|".join(names), size=nq, stride=2 * nq),
                dim(label="axis:" + "|".join(JOINTS), size=2, stride=2),
            ],
            data_offset=n,
        ),
        data=np.concatenate([[t for t, _ in samples], *values]),
    )


def _imu(t_ns: int, w: np.ndarray) -> object:
    v3 = T["geometry_msgs/msg/Vector3"]
    return T["sensor_msgs/msg/Imu"](
        header=_header(t_ns),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9),
        angular_velocity=v3(x=w[0], y=w[1], z=w[2]),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=v3(x=0.0, y=0.0, z=9.8),
        linear_acceleration_covariance=np.zeros(9),
    )


def write_graph_bag(
    path: Path,
    res: SimResult,
    params: dict[str, object],
    skip: tuple[str, ...] = (),
    block: int = 0,
    signals_missing: frozenset[int] | None = None,
) -> Path:
    """The topics the graph would publish for ``res`` (truth k = 0 .. n, torque of the
    period that ended at t_k, as the plant node stamps it). ``block > 0``: truth and
    reference and base motion in blocks of that many samples (``ros.block_steps``), else
    one sample per message in the single-sample layout of older bags (the base motion
    then as ``/isp/base/imu`` Imu messages, as older bags have it). ``signals_missing``: also the
    controller's signals (commanded and sent torque, z1), without those samples."""
    dt_ns = 1_000_000
    n = res.t_s.shape[0]
    topics = {
        "/isp/truth": "std_msgs/msg/Float64MultiArray",
        "/isp/reference": "trajectory_msgs/msg/JointTrajectory",
        "/isp/torque_command": "sensor_msgs/msg/JointState",
        "/isp/gyro": "sensor_msgs/msg/Imu",
    }
    if block:
        topics["/isp/base/motion"] = "trajectory_msgs/msg/MultiDOFJointTrajectory"
    else:
        topics["/isp/base/imu"] = "sensor_msgs/msg/Imu"
    if signals_missing is not None:
        topics["/isp/controller/signals"] = "std_msgs/msg/Float64MultiArray"
    with BagWriter(path, compression="zstd") as w:
        w.add_metadata("isp_params", {k: json.dumps(v) for k, v in params.items()})
        for name, typ in topics.items():
            if name not in skip:
                w.add_topic(name, typ, [make_qos(10)])

        def put(topic: str, msg: object, t_ns: int) -> None:
            if topic in skip:
                return
            w.write(topic, bytes(TS.serialize_cdr(msg, topics[topic])), t_ns)

        zero = np.zeros(2)
        truth_block: list[tuple[float, dict[str, np.ndarray]]] = []
        ref_block: list[object] = []
        ref_t0 = [0]
        base_block: list[object] = []
        base_t0 = [0]

        def put_base(k: int, t_ns: int, last: bool) -> None:
            w = res.base_rate_rad_s[0, k]
            if not block:
                put("/isp/base/imu", _imu(t_ns, w), t_ns)
                return
            if not base_block:
                base_t0[0] = t_ns
            dt = t_ns - base_t0[0]
            v3 = T["geometry_msgs/msg/Vector3"]
            twist = T["geometry_msgs/msg/Twist"]
            base_block.append(
                T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
                    transforms=[
                        T["geometry_msgs/msg/Transform"](
                            translation=v3(x=0.0, y=0.0, z=0.0),
                            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                        )
                    ],
                    velocities=[
                        twist(linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=w[0], y=w[1], z=w[2]))
                    ],
                    accelerations=[
                        twist(linear=v3(x=0.0, y=0.0, z=9.8), angular=v3(x=0.0, y=0.0, z=0.0))
                    ],
                    time_from_start=T["builtin_interfaces/msg/Duration"](
                        sec=dt // 1_000_000_000, nanosec=dt % 1_000_000_000
                    ),
                )
            )
            if len(base_block) == block or last:
                msg = T["trajectory_msgs/msg/MultiDOFJointTrajectory"](
                    header=_header(base_t0[0], "world"),
                    joint_names=["base_link"],
                    points=list(base_block),
                )
                put("/isp/base/motion", msg, t_ns)
                base_block.clear()

        def put_truth(t_s: float, rows: dict[str, np.ndarray], t_ns: int, last: bool) -> None:
            if not block:
                put("/isp/truth", _multi(t_s, rows), t_ns)
                return
            truth_block.append((t_s, rows))
            if len(truth_block) == block or last:
                put("/isp/truth", _multi_block(truth_block), t_ns)
                truth_block.clear()

        def put_reference(k: int, t_ns: int, last: bool) -> None:
            n_block = block or 1
            if not ref_block:
                ref_t0[0] = t_ns
            dt = t_ns - ref_t0[0]
            ref_block.append(
                T["trajectory_msgs/msg/JointTrajectoryPoint"](
                    positions=res.reference_rad[0, k],
                    velocities=res.reference_rate_rad_s[0, k],
                    accelerations=np.zeros(2),
                    effort=np.zeros(0),
                    time_from_start=T["builtin_interfaces/msg/Duration"](
                        sec=dt // 1_000_000_000, nanosec=dt % 1_000_000_000
                    ),
                )
            )
            if len(ref_block) == n_block or last:
                msg = T["trajectory_msgs/msg/JointTrajectory"](
                    header=_header(ref_t0[0]), joint_names=JOINTS, points=list(ref_block)
                )
                put("/isp/reference", msg, t_ns)
                ref_block.clear()

        for k in range(n + 1):
            t_ns = k * dt_ns
            j = min(k, n - 1)
            prev = res.torque_applied_nm[0, k - 1] if k > 0 else zero
            prevf = res.friction_torque_nm[0, k - 1] if k > 0 else zero
            rows = {
                "los_rad": res.los_angle_rad[0, j],
                "los_rate_rad_s": res.los_rate_rad_s[0, j],
                "joint_position_rad": res.joint_angle_rad[0, j],
                "joint_velocity_rad_s": res.joint_rate_rad_s[0, j],
                "torque_applied_nm": prev,
                "torque_friction_nm": prevf,
            }
            put_truth(k * 1e-3, rows, t_ns, k == n)
            if k == n:
                break
            put_reference(k, t_ns, k == n - 1)
            put(
                "/isp/torque_command",
                T["sensor_msgs/msg/JointState"](
                    header=_header(t_ns),
                    name=JOINTS,
                    position=np.zeros(0),
                    velocity=np.zeros(0),
                    effort=res.torque_sent_nm[0, k],
                ),
                t_ns,
            )
            put_base(k, t_ns, k == n - 1)
            put("/isp/gyro", _imu(t_ns, res.gyro_rad_s[0, k]), t_ns)
            if signals_missing is not None and k not in signals_missing:
                sig = {
                    "torque_cmd_nm": res.torque_cmd_nm[0, k],
                    "torque_sat_nm": res.torque_sent_nm[0, k],
                    "z1": res.reference_rad[0, k] - res.los_angle_rad[0, k],
                }
                put("/isp/controller/signals", _multi(k * 1e-3, sig), t_ns)
    return path


def _params() -> dict[str, object]:
    merged: dict[str, object] = {}
    for node in ("isp_swing_table", "isp_controller", "isp_plant"):
        merged.update(load_node_params(node, default_files(), [SCENARIO]))
    merged["scenario.duration_s"] = DURATION_S
    return merged


@pytest.fixture(scope="module")
def graph_bag(offline: SimResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_graph_bag(tmp_path_factory.mktemp("bags") / "run", offline, _params())


@pytest.fixture(scope="module")
def block_bag(offline: SimResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    # 7 does not divide the run: the last blocks are short, as the nodes send them
    return write_graph_bag(tmp_path_factory.mktemp("bags") / "run", offline, _params(), block=7)


@pytest.mark.parametrize("which", ["single", "blocks"])
def test_bag_result_equals_offline(
    offline: SimResult, graph_bag: Path, block_bag: Path, which: str
) -> None:
    res, params = report.read_bag_result(graph_bag if which == "single" else block_bag)
    np.testing.assert_array_equal(res.t_s, offline.t_s)
    for field in (
        "los_angle_rad",
        "los_rate_rad_s",
        "reference_rad",
        "reference_rate_rad_s",
        "torque_sent_nm",
        "torque_applied_nm",
        "friction_torque_nm",
        "base_rate_rad_s",
        "gyro_rad_s",
    ):
        np.testing.assert_array_equal(getattr(res, field), getattr(offline, field), err_msg=field)
    assert res.torque_limit_nm == offline.torque_limit_nm
    specs, _ = isolation_specs(params)
    for axis in (0, 1):
        ours = metrics.axis_metrics(res, axis, 0.5, specs.get(axis))[0][0]
        ref = metrics.axis_metrics(offline, axis, 0.5, specs.get(axis))[0][0]
        # the designed law T_c is not in this bag: saturation counts the sent command
        for key, value in ref.to_dict().items():
            if key.startswith("saturation"):
                continue
            assert getattr(ours, key) == value, key


def test_report_cli_table_plots_and_side_by_side(
    graph_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rep"
    code = report.main(
        [
            str(graph_bag),
            str(graph_bag),
            "--label",
            "A",
            "B",
            "--transient",
            "0.5",
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert code == 0
    assert "Tracking angle error, RMS (mrad)" in text
    head = next(ln for ln in text.splitlines() if ln.startswith("Metric"))
    assert head.split()[1:] == ["A", "B"]
    rec = json.loads((out / "metrics.json").read_text())
    assert set(rec["metrics"]) == {"A", "B"}
    assert rec["metrics"]["A"] == rec["metrics"]["B"]
    assert (out / "elevation_angle.png").is_file()


def _sha(p: Path) -> str:
    return hashlib.sha256((p / f"{p.name}_0.mcap").read_bytes()).hexdigest()


def _run_bad(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    code = report.main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_missing_topic_is_one_line(
    offline: SimResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_graph_bag(tmp_path / "nobase", offline, _params(), skip=("/isp/base/imu",))
    before = _sha(path)
    err = _run_bad([str(path), "--no-plots"], capsys)
    assert "/isp/base/motion is not in the bag" in err
    assert _sha(path) == before


def test_wrong_type_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with BagWriter(tmp_path / "wrong") as w:
        w.add_topic("/isp/truth", "sensor_msgs/msg/Imu", [make_qos(1)])
    err = _run_bad([str(tmp_path / "wrong")], capsys)
    assert "has type sensor_msgs/msg/Imu, expected std_msgs/msg/Float64MultiArray" in err


def test_truncated_and_foreign_files_are_one_line(
    graph_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = (graph_bag / "run_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert "recover" in _run_bad([str(cut)], capsys)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("just: [text")
    assert "not valid rosbag2 metadata" in _run_bad([str(junk)], capsys)
    assert "no such file" in _run_bad([str(tmp_path / "absent")], capsys)
    assert cut.read_bytes() == data[: len(data) // 2]


def test_missing_commands_counted_once_per_sample(offline: SimResult, tmp_path: Path) -> None:
    """A sample without controller signals is one missing command, whatever the number
    of signals in a row (a 20 s real-time run reported 2871 = 11 x 261 before)."""
    gone = frozenset({3, 4, 50, 51, 52, 200})
    bag = write_graph_bag(tmp_path / "run", offline, _params(), signals_missing=gone)
    run = report.read_bag(bag, hold_gaps=True)
    assert run.missing["commands"] == len(gone)
    assert run.missing["samples"] == offline.t_s.shape[0]
    # the sample before is held in the designed torque (from the signals)
    cmd = run.result.torque_cmd_nm[0]
    np.testing.assert_array_equal(cmd[4], offline.torque_cmd_nm[0, 2])
    np.testing.assert_array_equal(cmd[5], offline.torque_cmd_nm[0, 5])
    with pytest.raises(BagError, match="controller signals has no sample"):
        report.read_bag(bag)


def test_a_recording_that_missed_the_start_says_how_to_avoid_it(
    offline: SimResult, tmp_path: Path
) -> None:
    """A recorder started beside a running graph (the nodes by hand, no
    ros.wait_for_recorder) misses sample 0: the error names the parameter that avoids
    it; a gap later in the run is named a gap."""
    start = write_graph_bag(tmp_path / "start", offline, _params(), signals_missing={0, 1})
    with pytest.raises(BagError, match=r"missed the run's start.*ros\.wait_for_recorder:=true"):
        report.read_bag(start, hold_gaps=True)
    gap = write_graph_bag(tmp_path / "gap", offline, _params(), signals_missing={7})
    with pytest.raises(BagError, match=r"has no sample at t = 0\.007000 s \(a gap\)"):
        report.read_bag(gap)
