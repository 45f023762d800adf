"""Does isp_record keep up with the whole graph at 1 kHz? Size and CPU per compression.

    .venv/bin/python bench/bench_record.py [--seconds 10] [--compression zstd lz4 none]

A load process publishes the graph's traffic on the real topic names and types at
the control rate, paced on the wall clock: gyro, torque command, base motion,
reference, truth, controller signals and /clock at 1 kHz (a harder load than the
graph's, which sends the last five in blocks of ``ros.block_steps``), encoder at 125 Hz.
isp_record records it (default topics). Printed per compression: messages published vs recorded, the
recorder's CPU time per wall second, bag bytes per simulated second, and the ratio
recorded / published (1.0 = kept up, nothing lost). Needs the built workspace.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

LOAD = textwrap.dedent(
    """
    import sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint,
                                     MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)
    from geometry_msgs.msg import Transform, Twist
    from rosgraph_msgs.msg import Clock
    seconds = float(sys.argv[1])
    rclpy.init()
    n = rclpy.create_node("bench_load")
    q = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {
        "gyro": (n.create_publisher(Imu, "isp/gyro", q), Imu()),
        "enc": (n.create_publisher(JointState, "isp/joint_states", q),
                JointState(name=["e", "a"], position=[0.0, 0.0])),
        "cmd": (n.create_publisher(JointState, "isp/torque_command", q),
                JointState(name=["e", "a"], effort=[0.0, 0.0])),
        "base": (n.create_publisher(MultiDOFJointTrajectory, "isp/base/motion", q),
                 MultiDOFJointTrajectory(joint_names=["base_link"], points=[
                     MultiDOFJointTrajectoryPoint(transforms=[Transform()],
                                                  velocities=[Twist()],
                                                  accelerations=[Twist()])])),
        "ref": (n.create_publisher(JointTrajectory, "isp/reference", q),
                JointTrajectory(joint_names=["e", "a"], points=[JointTrajectoryPoint(
                    positions=[0.0, 0.0], velocities=[0.0, 0.0], accelerations=[0.0, 0.0])])),
        "truth": (n.create_publisher(Float64MultiArray, "isp/truth", q),
                  Float64MultiArray(data=[0.0] * 13)),
        "sig": (n.create_publisher(Float64MultiArray, "isp/controller/signals", q),
                Float64MultiArray(data=[0.0] * 21)),
        "clock": (n.create_publisher(Clock, "/clock", q), Clock()),
    }
    t0 = time.monotonic()
    while n.count_publishers("isp/recorder/ready") == 0:
        rclpy.spin_once(n, timeout_sec=0.05)
        if time.monotonic() - t0 > 60:
            sys.exit("recorder never ready")
    sent = 0
    steps = int(seconds * 1000)
    t_start = time.monotonic()
    for k in range(steps):
        due = t_start + k * 1e-3
        while time.monotonic() < due:
            pass
        for key, (p, m) in pubs.items():
            if key == "enc" and k % 8:
                continue
            p.publish(m)
            sent += 1
    late = time.monotonic() - (t_start + steps * 1e-3)
    for p, _ in pubs.values():
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    print(sent, f"{late:.3f}", flush=True)
    """
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--compression", nargs="+", default=["zstd", "lz4", "none"])
    args = ap.parse_args()
    from isp_bringup.graph import cpu_seconds, find_executable, stop_process

    env = dict(os.environ)  # a sourced workspace or the activated .venv
    env["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 101)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    exe = find_executable("isp_recorder", "isp_record", env)
    print(
        f"{'compression':>11} {'published':>9} {'recorded':>8} {'ratio':>6} "
        f"{'rec CPU/s':>9} {'MB/s':>6} {'load late s':>11}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for comp in args.compression:
            bag = Path(tmp) / f"bag_{comp}"
            # /diagnostics never appears in this load: record the others only
            topics = [
                "isp/gyro",
                "isp/joint_states",
                "isp/torque_command",
                "isp/base/motion",
                "isp/reference",
                "isp/truth",
                "isp/controller/signals",
                "/clock",
            ]
            rec = subprocess.Popen(
                [str(exe), "-o", str(bag), "--compression", comp, "--topics", *topics],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                start_new_session=True,
            )
            load = subprocess.run(
                [sys.executable, "-c", LOAD, str(args.seconds)],
                env=env,
                capture_output=True,
                text=True,
                timeout=300,
            )
            cpu = cpu_seconds(rec.pid)
            os.killpg(rec.pid, signal.SIGINT)
            try:
                rec.wait(timeout=30)
            except subprocess.TimeoutExpired:
                stop_process(rec)
            if load.returncode != 0:
                print(load.stderr[-2000:])
                return 1
            sent_s, late = load.stdout.split()
            sent = int(sent_s)
            from isp_core.bag import BagReader

            with BagReader(bag) as r:
                got = r.message_count
                size = r.mcap_path.stat().st_size
            print(
                f"{comp:>11} {sent:>9} {got:>8} {got / sent:>6.3f} "
                f"{cpu / args.seconds:>9.2f} {size / 1e6 / args.seconds:>6.2f} {late:>11}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
