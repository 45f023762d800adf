"""isp_record / isp_play as real processes: nothing lost, clean finalisation, recovery, replay.

Bags are checked with the independent ``rosbags`` reader as well as isp_core.bag.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import REPO, config_files, find_executable, stop_process, write_params
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.ros

TS = get_typestore(Stores.ROS2_JAZZY)
SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
WAIT_S = 60.0


def _tool(env: dict[str, str], exe: str, args: list[str], log: Path) -> subprocess.Popen[bytes]:
    path = find_executable("isp_recorder", exe, env)
    with open(log, "wb") as out:
        return subprocess.Popen(
            [str(path), *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


@pytest.fixture
def rclpy_node(ros_env: dict[str, str]) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bag_test", context=ctx)
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    node.ex = ex  # type: ignore[attr-defined]
    yield node
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _spin_until(node: Any, cond: Any, timeout_s: float, what: str, context: Any = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            more = f"\n{context()}" if context is not None else ""
            pytest.fail(f"timed out waiting for {what}{more}")
        node.ex.spin_once(timeout_sec=0.02)


def _publisher(node: Any, topic: str, depth: int) -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    return node.create_publisher(
        Float64MultiArray, topic, QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    )


def _ready(node: Any) -> bool:
    return node.count_publishers("/isp/recorder/ready") > 0


def _values(bag: Path, topic: str) -> list[float]:
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic == topic]
        return [TS.deserialize_cdr(raw, c.msgtype).data[0] for c, _, raw in r.messages(conns)]


def test_nothing_lost_counts_and_sequence(
    ros_env: dict[str, str], rclpy_node: Any, tmp_path: Path
) -> None:
    from std_msgs.msg import Float64MultiArray

    n = 3000
    bag = tmp_path / "seq"
    rec = _tool(
        ros_env,
        "isp_record",
        [
            "-o",
            str(bag),
            "--topics",
            "/test/seq",
            "--depth",
            "5000",
            "--stop-after",
            f"/test/seq:{n}",
            "--compression",
            "lz4",
        ],
        tmp_path / "rec.log",
    )
    try:
        pub = _publisher(rclpy_node, "/test/seq", n)
        _spin_until(rclpy_node, lambda: _ready(rclpy_node), WAIT_S, "recorder ready")
        for k in range(n):
            pub.publish(Float64MultiArray(data=[float(k)]))
        assert rec.wait(timeout=WAIT_S) == 0, (tmp_path / "rec.log").read_text()
    finally:
        stop_process(rec)
    assert _values(bag, "/test/seq") == [float(k) for k in range(n)]
    with Reader(bag) as r:
        (conn,) = r.connections
        assert conn.msgcount == n and r.message_count == n
        assert conn.ext.offered_qos_profiles[0].reliability.name == "RELIABLE"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_finalises_the_bag(
    ros_env: dict[str, str], rclpy_node: Any, tmp_path: Path, sig: int
) -> None:
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / "sig"
    rec = _tool(
        ros_env,
        "isp_record",
        ["-o", str(bag), "--topics", "/test/sig", "--depth", "1000"],
        tmp_path / "rec.log",
    )
    try:
        pub = _publisher(rclpy_node, "/test/sig", 1000)
        _spin_until(rclpy_node, lambda: _ready(rclpy_node), WAIT_S, "recorder ready")
        for k in range(500):
            pub.publish(Float64MultiArray(data=[float(k)]))
        pub.wait_for_all_acked()
        os.killpg(rec.pid, sig)
        assert rec.wait(timeout=WAIT_S) == 0, (tmp_path / "rec.log").read_text()
    finally:
        stop_process(rec)
    assert (bag / "metadata.yaml").is_file()
    got = _values(bag, "/test/sig")
    assert got == [float(k) for k in range(len(got))]  # what arrived, in order, no gap


def test_kill9_leaves_recoverable_chunks(
    ros_env: dict[str, str], rclpy_node: Any, tmp_path: Path
) -> None:
    from isp_core.bag import BagError, BagReader
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / "killed"
    rec = _tool(
        ros_env,
        "isp_record",
        [
            "-o",
            str(bag),
            "--topics",
            "/test/kill",
            "--depth",
            "5000",
            "--flush-period",
            "0.1",
            "--stop-after",
            "/test/kill:1000000",
        ],
        tmp_path / "rec.log",
    )
    mcap = bag / "killed_0.mcap"
    try:
        pub = _publisher(rclpy_node, "/test/kill", 5000)
        _spin_until(rclpy_node, lambda: _ready(rclpy_node), WAIT_S, "recorder ready")
        for k in range(2000):
            pub.publish(Float64MultiArray(data=[float(k)]))
        size0 = mcap.stat().st_size
        # a flushed chunk is on disk once the file grew past its header
        _spin_until(rclpy_node, lambda: mcap.stat().st_size > size0 + 1000, WAIT_S, "a chunk")
        os.killpg(rec.pid, signal.SIGKILL)
        rec.wait(timeout=WAIT_S)
    finally:
        stop_process(rec)
    digest = hashlib.sha256(mcap.read_bytes()).hexdigest()
    with pytest.raises(BagError, match="recover"):
        BagReader(bag)
    out = subprocess.run(
        [
            str(find_executable("isp_recorder", "isp_record", ros_env)),
            "recover",
            str(bag),
            str(tmp_path / "fixed"),
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert out.returncode == 0, out.stderr
    assert "recovered" in out.stdout
    assert hashlib.sha256(mcap.read_bytes()).hexdigest() == digest
    got = _values(tmp_path / "fixed", "/test/kill")
    assert got and got == [float(k) for k in range(len(got))]


def test_graph_lockstep_bag_equals_offline(
    ros_env: dict[str, str], launch: Any, tmp_path: Path
) -> None:
    """Whole graph in lock-step, recorded by isp_record: the report sees the offline run."""
    from isp_core.cli import report
    from isp_core.disturbances import isolation_specs
    from isp_core.simulation import Scenario, simulate

    from isp_core import metrics
    from isp_core.config import load_node_params

    duration = 1.2
    over = write_params(
        tmp_path / "over.yaml", {"scenario.duration_s": duration, "ros.wait_for_recorder": True}
    )
    for name in ("isp_plant", "isp_controller", "isp_swing_table"):
        launch(name, SCENARIO, over)
    bag = tmp_path / "graph"
    n = round(duration * 1000) + 1
    flat = load_node_params("isp_plant", config_files(ros_env))
    block = int(flat["ros.block_steps"])
    clock_every = int(flat["ros.clock_every_steps"])
    enc_every = round(flat["timing.control_rate_hz"] / flat["timing.encoder_rate_hz"])
    n_msgs = -(-n // block)  # truth in blocks of ros.block_steps samples
    assert n_msgs < n  # (blocks really in use)
    args = ["-o", str(bag), "--stop-after", f"/isp/truth:{n_msgs}"]
    for f in [*config_files(ros_env), SCENARIO, over]:
        args += ["--params-file", str(f)]
    rec = _tool(
        ros_env,
        "isp_record",
        [*args, "--ros-args", "-p", "use_sim_time:=true"],
        tmp_path / "rec.log",
    )
    try:
        assert rec.wait(timeout=240.0) == 0, (tmp_path / "rec.log").read_text()[-3000:]
    finally:
        stop_process(rec)
    with Reader(bag) as r:  # independent reader: every graph topic, rosbag2 metadata
        counts = {c.topic: c.msgcount for c in r.connections}
        types = {c.topic: c.msgtype for c in r.connections}
    assert counts["/isp/truth"] == n_msgs
    assert counts["/isp/gyro"] >= n - 1 and counts["/isp/torque_command"] >= n - 1
    # every per-step topic complete (a recorder below the nodes' priority once lost the
    # last encoder samples and some /clock)
    assert counts["/isp/joint_states"] == (n - 1) // enc_every + 1, counts
    assert counts["/isp/base/motion"] == n_msgs, counts  # blocks, as truth
    assert types["/isp/base/motion"] == "trajectory_msgs/msg/MultiDOFJointTrajectory"
    assert counts["/clock"] == (n - 1) // clock_every + 1, counts
    assert types["/isp/reference"] == "trajectory_msgs/msg/JointTrajectory"
    assert "/clock" in counts and "/diagnostics" in counts
    res, params = report.read_bag_result(bag)
    scen = Scenario.load([SCENARIO]).with_overrides("/**", {"scenario.duration_s": duration})
    off = simulate(scen)
    np.testing.assert_allclose(res.los_angle_rad, off.los_angle_rad, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.torque_applied_nm, off.torque_applied_nm, rtol=0, atol=1e-9)
    specs, _ = isolation_specs(params)
    for axis in (0, 1):
        a = metrics.axis_metrics(res, axis, 0.5, specs.get(axis))[0][0].to_dict()
        b = metrics.axis_metrics(off, axis, 0.5, specs.get(axis))[0][0].to_dict()
        for key, value in b.items():
            if value is not None:
                assert a[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def _write_test_bag(path: Path, n: int) -> None:
    from isp_core.bag import BagWriter, make_qos

    t = TS.types
    with BagWriter(path) as w:
        for topic in ("/a", "/b"):
            w.add_topic(topic, "std_msgs/msg/Float64MultiArray", [make_qos(100)])
        for k in range(n):
            msg = t["std_msgs/msg/Float64MultiArray"](
                layout=t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
                data=np.array([float(k)]),
            )
            raw = bytes(TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
            w.write("/a", raw, 5_000_000_000 + k * 2_000_000)
            w.write("/b", raw, 5_000_000_000 + k * 2_000_000 + 1)


def test_player_subset_remap_clock_and_order(
    ros_env: dict[str, str], rclpy_node: Any, tmp_path: Path
) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    n = 200
    _write_test_bag(tmp_path / "play", n)
    got: list[float] = []
    clock: list[int] = []
    other: list[float] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    sub_a = rclpy_node.create_subscription(
        Float64MultiArray, "/replayed/a", lambda m: got.append(m.data[0]), qos
    )
    rclpy_node.create_subscription(Float64MultiArray, "/b", lambda m: other.append(1.0), qos)
    sub_clock = rclpy_node.create_subscription(
        Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), qos
    )
    play = _tool(
        ros_env,
        "isp_play",
        [
            str(tmp_path / "play"),
            "--topics",
            "/a",
            "--remap",
            "/a=/replayed/a",
            "--clock",
            "--rate",
            "4",
            "--wait-for-subscribers",
            str(WAIT_S),
            "--wait-for-publisher",
            "/bag_test/ready",
        ],
        tmp_path / "play.log",
    )
    try:
        # the readers matched the player's writers on their side too, as the player's
        # docstring asks (CI, 2026-12-18: on a loaded machine the player saw its
        # subscribers and sent all 200 before these readers had matched it: none arrived)
        _spin_until(
            rclpy_node,
            lambda: sub_a.get_publisher_count() > 0 and sub_clock.get_publisher_count() > 0,
            WAIT_S,
            "the player's publishers",
        )
        rclpy_node.create_publisher(Float64MultiArray, "/bag_test/ready", 1)
        _spin_until(
            rclpy_node,
            lambda: len(got) >= n,
            WAIT_S,
            "the replayed messages",
            lambda: (
                f"got {len(got)} of {n} (missing: "
                f"{sorted(set(range(n)) - {round(x) for x in got})[:20]}); the player's log:\n"
                + (tmp_path / "play.log").read_text(errors="replace")[-2000:]
            ),
        )
        assert play.wait(timeout=WAIT_S) == 0, (tmp_path / "play.log").read_text()
    finally:
        stop_process(play)
    assert got == [float(k) for k in range(n)]
    assert other == []  # not in the subset
    assert clock[0] == 5_000_000_000 and clock == sorted(clock)
    assert set(clock) <= {5_000_000_000 + k * 2_000_000 for k in range(n)}


def test_player_loops_and_stops_on_sigint(
    ros_env: dict[str, str], rclpy_node: Any, tmp_path: Path
) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    _write_test_bag(tmp_path / "loop", 20)
    got: list[float] = []
    rclpy_node.create_subscription(
        Float64MultiArray,
        "/a",
        lambda m: got.append(m.data[0]),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    play = _tool(
        ros_env,
        "isp_play",
        [str(tmp_path / "loop"), "--loop", "--rate", "10", "--wait-for-subscribers", "20"],
        tmp_path / "loop.log",
    )
    try:
        _spin_until(rclpy_node, lambda: len(got) >= 50, WAIT_S, "two passes of the bag")
        os.killpg(play.pid, signal.SIGINT)
        assert play.wait(timeout=WAIT_S) == 0
    finally:
        stop_process(play)
    assert got[:40] == [float(k % 20) for k in range(40)]


def test_bad_bag_gives_one_line(ros_env: dict[str, str], tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all" * 8)
    exe = str(find_executable("isp_recorder", "isp_play", ros_env))
    out = subprocess.run(
        [exe, str(junk)], env=ros_env, capture_output=True, text=True, timeout=WAIT_S
    )
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "not an MCAP file" in lines[0], out.stderr
    assert junk.read_bytes() == b"not a bag at all" * 8
