"""Plant input handling: refused commands (lock-step) and the real-time watchdog."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, write_params

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"


@pytest.fixture
def ros_node(ros_env: dict[str, str]) -> object:
    import rclpy
    from rclpy.node import Node

    rclpy.init()
    node = Node("plant_io_test")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture
def isp_node(ros_env: dict[str, str]) -> object:
    """A bare IspNode (the swing table's name), at normal scheduling."""
    import rclpy
    from isp_ros_common.node_base import IspNode

    rclpy.init(args=["exe", "--ros-args", "-p", "ros.realtime_priority:=0"])
    try:
        node = IspNode("isp_swing_table", ())
        yield node
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def _capture_log(node: object) -> list[tuple[str, str]]:
    """Replace the node's logger by one that records (level, text) of warnings, errors."""
    lines: list[tuple[str, str]] = []

    class _Logger:
        def warning(self, text: str) -> None:
            lines.append(("warning", text))

        def error(self, text: str) -> None:
            lines.append(("error", text))

    node.get_logger = lambda: _Logger()  # type: ignore[attr-defined]
    return lines


def _spin_until(node: object, cond: object, timeout_s: float, what: str) -> None:
    import rclpy

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)  # type: ignore[arg-type]
        if cond():  # type: ignore[operator]
            return
    pytest.fail(f"{what} within {timeout_s} s")


def test_nan_command_refused_and_lockstep_goes_on(
    launch: object, ros_node: object, tmp_path: Path
) -> None:
    """A fake controller answers sample 0 with NaN, then with finite torques."""
    from isp_ros_common.qos import reliable_qos
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from isp_ros_common import wire

    over = write_params(tmp_path / "o.yaml", {"scenario.duration_s": 1.0})
    plant = launch("isp_plant", SCENARIO, over)  # type: ignore[operator]
    launch("isp_swing_table", SCENARIO, over)  # type: ignore[operator]
    node = ros_node
    qos = reliable_qos(10)
    truth_k: list[float] = []
    cmd_pub = node.create_publisher(JointState, "isp/torque_command", qos)  # type: ignore[attr-defined]

    def answer(msg: Imu) -> None:
        cmd = JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.name = ["elevation_joint", "azimuth_joint"]
        first = msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0
        cmd.effort = [math.nan, 0.0] if first else [0.0, 0.0]
        cmd_pub.publish(cmd)

    node.create_subscription(Imu, "isp/gyro", answer, qos)  # type: ignore[attr-defined]
    node.create_subscription(JointState, "isp/joint_states", lambda m: None, qos)  # type: ignore[attr-defined]
    node.create_subscription(  # type: ignore[attr-defined]
        JointTrajectory, "isp/reference", lambda m: None, reliable_qos(100)
    )
    node.create_subscription(  # type: ignore[attr-defined]
        Float64MultiArray,
        "isp/truth",
        lambda m: truth_k.extend(t for t, _ in wire.read_multiarray(m)),
        reliable_qos(100),
    )
    _spin_until(node, lambda: len(truth_k) >= 5, 60.0, "five truth samples not received")
    plant.wait_for(r"command for sample 0 refused", timeout_s=10.0)
    assert plant.proc.poll() is None


def test_a_command_for_a_sample_not_sent_yet_is_ignored(
    launch: object, ros_node: object, tmp_path: Path
) -> None:
    """A command stamped for a sample the plant has not sent (a controller's stand-in
    after a silence) answers nothing: ignored and said, not held as the newest command
    ahead of the real answers (a start-up once ran 326 ms on stand-in zeros so)."""
    from isp_ros_common.qos import reliable_qos
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from isp_ros_common import wire

    over = write_params(tmp_path / "o.yaml", {"scenario.duration_s": 1.0})
    plant = launch("isp_plant", SCENARIO, over)  # type: ignore[operator]
    launch("isp_swing_table", SCENARIO, over)  # type: ignore[operator]
    node = ros_node
    qos = reliable_qos(10)
    applied: dict[int, list[float]] = {}
    cmd_pub = node.create_publisher(JointState, "isp/torque_command", qos)  # type: ignore[attr-defined]

    def command(k: int, effort: list[float]) -> None:
        cmd = JointState()
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        cmd.name = ["elevation_joint", "azimuth_joint"]
        cmd.effort = effort
        cmd_pub.publish(cmd)

    def answer(msg: Imu) -> None:
        k = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000
        if k == 0:
            command(20, [0.3, 0.0])  # ahead of its sample
        command(k, [0.01, 0.0])

    def on_truth(m: Float64MultiArray) -> None:
        for t_s, rows in wire.read_multiarray(m):
            applied[round(t_s * 1e3)] = [float(x) for x in rows["torque_applied_nm"]]

    node.create_subscription(Imu, "isp/gyro", answer, qos)  # type: ignore[attr-defined]
    node.create_subscription(JointState, "isp/joint_states", lambda m: None, qos)  # type: ignore[attr-defined]
    node.create_subscription(  # type: ignore[attr-defined]
        JointTrajectory, "isp/reference", lambda m: None, reliable_qos(100)
    )
    node.create_subscription(Float64MultiArray, "isp/truth", on_truth, reliable_qos(100))  # type: ignore[attr-defined]
    _spin_until(node, lambda: len(applied) >= 40, 60.0, "40 truth samples not received")
    plant.wait_for(
        r"command for sample 20 ignored: that sample was not sent yet \(newest sent: 0",
        timeout_s=10.0,
    )
    # the applied torque over the period of sample k is the answer to k, 20 included
    assert all(applied[k] == [0.01, 0.0] for k in range(1, 40)), applied
    assert plant.proc.poll() is None


def test_realtime_watchdog_zeroes_torque_when_commands_stop(
    launch: object, ros_node: object, tmp_path: Path
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    over = write_params(
        tmp_path / "rt.yaml",
        {"scenario.duration_s": 300.0, "ros.time_mode": "realtime", "use_sim_time": False},
    )
    plant = launch("isp_plant", SCENARIO, over)  # type: ignore[operator]
    ctrl = launch("isp_controller", SCENARIO, over)  # type: ignore[operator]
    launch("isp_swing_table", SCENARIO, over)  # type: ignore[operator]
    plant.wait_for(r"peers present: running", timeout_s=60.0)
    status: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("isp_plant"):
                status.clear()
                status.update({kv.key: kv.value for kv in st.values})

    node = ros_node
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)  # type: ignore[attr-defined]
    _spin_until(node, lambda: status.get("watchdog") == "ok", 30.0, "no plant diagnostics")
    # ros.realtime_priority (50 in config/ros.yaml): in effect, or refused and said so
    sched = status["scheduling"]
    actual = os.sched_getscheduler(plant.proc.pid) & ~os.SCHED_RESET_ON_FORK  # type: ignore[attr-defined]
    if sched == "SCHED_FIFO 50":
        assert actual == os.SCHED_FIFO
        assert os.sched_getparam(plant.proc.pid).sched_priority == 50  # type: ignore[attr-defined]
    else:
        assert sched.startswith("normal (SCHED_FIFO 50 refused"), sched
        assert actual != os.SCHED_FIFO
    # its own counts of its inputs: base samples came (their losses are counted), and
    # the commands' gaps are named
    assert int(status["base_samples_received"]) > 0, status
    assert int(status["base_samples_missing"]) >= 0
    assert int(status["command_samples_unanswered"]) >= 0
    ctrl.signal(signal.SIGKILL)
    _spin_until(node, lambda: status.get("watchdog") == "TRIPPED", 30.0, "watchdog did not trip")
    assert int(status["watchdog_trips"]) >= 1
    plant.signal(signal.SIGINT)
    assert plant.wait_exit(timeout_s=10.0) == 0


def test_realtime_base_gap_keeps_the_truth_consistent_with_the_gyro(
    launch: object, ros_node: object, tmp_path: Path
) -> None:
    """The swing table stopped (SIGSTOP) for 0.3 s in a real-time run: the plant
    dead-reckons the base and, when the samples resume, keeps its attitude continuous,
    so the truth's LOS angle moves with the integral of its LOS rate throughout (the old
    plant, holding the base then jumping to the swing table's, left it off by the
    gap's dead-reckoning error, the `base_resync_error_max_mrad` checked here)."""
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from isp_ros_common.qos import reliable_qos
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from isp_ros_common import wire

    over = write_params(
        tmp_path / "rt.yaml",
        {
            "scenario.duration_s": 300.0,
            "ros.time_mode": "realtime",
            "use_sim_time": False,
            "ros.realtime_priority": 0,
        },
    )
    plant = launch("isp_plant", SCENARIO, over)  # type: ignore[operator]
    table = launch("isp_swing_table", SCENARIO, over)  # type: ignore[operator]
    node = ros_node
    qos = reliable_qos(10)
    cmd_pub = node.create_publisher(JointState, "isp/torque_command", qos)  # type: ignore[attr-defined]
    answered: list[bool] = []

    def answer(msg: Imu) -> None:  # sample 0 only: the clock starts, then zero torque
        if not answered:
            answered.append(True)
            cmd = JointState(name=["elevation_joint", "azimuth_joint"], effort=[0.0, 0.0])
            cmd.header.stamp = msg.header.stamp
            cmd_pub.publish(cmd)

    truth: dict[int, tuple[list[float], list[float]]] = {}
    status: dict[str, str] = {}

    def on_truth(m: Float64MultiArray) -> None:
        for t, rows in wire.read_multiarray(m):
            truth[round(t * 1000)] = (list(rows["los_rad"]), list(rows["los_rate_rad_s"]))

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("isp_plant"):
                status.clear()
                status.update({kv.key: kv.value for kv in st.values})

    node.create_subscription(Imu, "isp/gyro", answer, qos)  # type: ignore[attr-defined]
    node.create_subscription(JointState, "isp/joint_states", lambda m: None, qos)  # type: ignore[attr-defined]
    node.create_subscription(Float64MultiArray, "isp/truth", on_truth, reliable_qos(1000))  # type: ignore[attr-defined]
    # the swing table starts once its reference has a reader too (the controller's)
    node.create_subscription(JointTrajectory, "isp/reference", lambda m: None, reliable_qos(100))  # type: ignore[attr-defined]
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)  # type: ignore[attr-defined]
    plant.wait_for(r"peers present: running", timeout_s=60.0)
    _spin_until(node, lambda: len(truth) >= 500, 60.0, "500 truth samples not received")
    table.signal(signal.SIGSTOP)
    try:
        k_stop = max(truth)
        # the gap: 0.3 s of the plant's own time (far beyond the table's 50-sample lead)
        _spin_until(node, lambda: max(truth) >= k_stop + 300, 30.0, "the plant stopped")
    finally:
        table.signal(signal.SIGCONT)
    k_end = max(truth) + 700
    _spin_until(node, lambda: max(truth) >= k_end, 30.0, "the plant stopped after the gap")
    _spin_until(node, lambda: int(status.get("base_gaps_resumed", "0")) >= 1, 30.0, "no resync")
    plant.signal(signal.SIGINT)
    assert plant.wait_exit(timeout_s=10.0) == 0
    assert int(status["base_samples_late"]) >= 200, status
    err_mrad = float(status["base_resync_error_max_mrad"])
    assert err_mrad > 0.3, status  # what the old plant would have left in the truth
    assert float(status["base_attitude_offset_mrad"]) > 0.0
    ks = sorted(truth)
    lost = sorted(set(range(ks[0], ks[-1] + 1)) - set(ks))
    assert not lost, f"truth samples lost by this test's reader: {lost[:20]}"
    los = np.array([truth[k][0] for k in ks])
    rate = np.array([truth[k][1] for k in ks])
    integ = np.concatenate([[[0.0, 0.0]], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * 1e-3, axis=0)])
    drift_mrad = float(np.abs((los - los[0]) - integ).max()) * 1e3
    assert drift_mrad < 0.1 * err_mrad, (drift_mrad, err_mrad)
    assert any("dead-reckoned" in line for line in plant.output().splitlines()) or err_mrad < 1.0


@pytest.mark.parametrize("sim_time", [True, False])
def test_a_node_driving_its_own_clock_has_no_clock_subscription(
    ros_env: dict[str, str], sim_time: bool
) -> None:
    """IspNode.drive_own_clock (plant, swing table): rclpy's /clock take dropped, time set."""
    import rclpy
    from isp_ros_common.node_base import IspNode

    args = ["exe", "--ros-args", "-p", f"use_sim_time:={str(sim_time).lower()}"]
    rclpy.init(args=[*args, "-p", "ros.realtime_priority:=0"])
    try:
        node = IspNode("isp_swing_table", ())
        assert node.drive_own_clock() is sim_time
        assert not node.drive_own_clock()  # nothing left to drop
        clock_subs = [s for s in node.subscriptions if s.topic_name == "/clock"]
        assert clock_subs == []
        if sim_time:
            node.set_sim_time_ns(1_234_000_000)
            assert node.get_clock().now().nanoseconds == 1_234_000_000
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_log_throttled_says_each_key_once_a_second(isp_node: Any) -> None:
    """IspNode.log_throttled: the first line of a key at once, the next ones after THROTTLE_S."""
    from isp_ros_common.node_base import THROTTLE_S

    node = isp_node
    lines = _capture_log(node)
    node.log_throttled("a", "first")
    node.log_throttled("a", "again at once")
    node.log_throttled("b", "another key", "error")
    # as if THROTTLE_S had passed since key a's line
    node._throttled_logged["a"] -= THROTTLE_S
    node.log_throttled("a", "a second later")
    assert lines == [
        ("warning", "first"),
        ("error", "another key"),
        ("warning", "a second later"),
    ]


def test_a_node_stalled_itself_does_not_blame_its_peer(isp_node: Any) -> None:
    """IspNode.note_loop: a gap in the node's own loop is not the peer's silence.

    Soak 21: the swing table (SCHED_FIFO 40) was held off both cores by the nodes above
    it for seconds, then quit "peer lost: /clock ... did not arrive within 5 s".
    """
    from isp_ros_common.node_base import OWN_STALL_S
    from isp_ros_common.spin import PeerLostError

    node = isp_node
    timeout = node.peer_timeout_s

    def turn(t0: float, t1: float) -> None:  # the loop turning every 50 ms
        for i in range(int((t1 - t0) / 0.05) + 1):
            node.note_loop(t0 + i * 0.05)

    node._last_progress = 100.0
    turn(100.0, 101.0)
    node.note_loop(101.0 + timeout)  # the node itself did not run for the timeout
    node.check_peer(101.0 + timeout, "/clock")  # 1 s of its own time: no verdict
    assert node.own_stalls == 1 and abs(node.own_stall_s - timeout) < 1e-9
    # awake: 1 s before the stall and the time since it
    turn(101.0 + timeout, 99.9 + 2 * timeout)
    node.check_peer(99.9 + 2 * timeout, "/clock")  # 0.1 s short of the timeout
    turn(99.9 + 2 * timeout, 100.2 + 2 * timeout)
    with pytest.raises(PeerLostError, match="did not arrive within"):
        node.check_peer(100.2 + 2 * timeout, "/clock")
    # a gap within OWN_STALL_S counts against the peer
    node.note_loop(200.0)  # (a stall: 90 s since the last turn)
    node._last_progress = 200.0
    node.note_loop(200.0 + OWN_STALL_S)
    assert node.own_stalls == 2 and node._last_progress == 200.0


def test_freezes_at_one_phase_of_the_second_are_named_throttling(isp_node: Any) -> None:
    """IspNode.note_freeze: one warning, and the diagnostics key rt_throttling."""
    node = isp_node
    node.start_diagnostics()
    lines = _capture_log(node)
    assert node.diagnostics is not None
    values = dict(node.diagnostics._status()[2])
    assert values["rt_throttling"] == "not seen"
    for s in range(10):
        node.note_freeze(0.045, wall_s=5000.0 + s + 0.796)
    assert len(lines) == 1 and lines[0][0] == "warning", lines
    assert "real-time throttling" in lines[0][1], lines
    values = dict(node.diagnostics._status()[2])
    assert values["rt_throttling"].startswith("suspected (freezes end at 0.79")
