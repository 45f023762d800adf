"""A fake hardware driver for the conformance tests (not a product: no physics).

    python fake_driver.py [--faults gyro_rate,covariance,nan,watchdog] [--watchdog-ms 10]
                          [--torque-limit-nm 0.5] [--duration-s 60]

Offers the hardware side of docs/INTERFACES.md as docs/HARDWARE.md describes it:
``isp/gyro`` (Imu, 1 kHz), ``isp/joint_states`` (125 Hz), takes
``isp/torque_command``, publishes the applied torque on ``isp/drive/joint_states``
(effort, the torque applied over the period that ended at the stamp) and a
``/diagnostics`` status at 1 Hz. The gimbal does not move (gyro and encoder read 0).

Each fault breaks one thing on purpose:

* ``gyro_rate``: the gyro is published on every fourth tick (250 Hz, stamps honest);
* ``covariance``: ``orientation_covariance[0] = 0`` (claims an orientation);
* ``nan``: commands are not checked: NaN / Inf / wrongly sized efforts are applied
  (clipped to the limit, NaN stays NaN, the first two values of a longer list), and
  no refusal is counted on /diagnostics;
* ``watchdog``: no watchdog: the last torque is held when commands stop;
* ``start``: starts at once instead of following the start rule (docs/INTERFACES.md
  "Start-up": first sample once the command publisher and the sample readers matched);
* ``best_effort``: the gyro is published BEST_EFFORT (the common sensor-data QoS);
* ``wall_stamps``: stamps from the wall clock (``time.time()``) instead of ``k * dt``.

Without faults the driver follows the start rule, refuses bad commands and keeps the
last safe torque, and its watchdog (counting only valid commands) zeroes the torque
and reports TRIPPED.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from typing import Any

FAULTS = ("gyro_rate", "covariance", "nan", "watchdog", "start", "best_effort", "wall_stamps")
JOINT_NAMES = ["elevation_joint", "azimuth_joint"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--faults", default="", help="comma list of " + ", ".join(FAULTS))
    ap.add_argument("--watchdog-ms", type=float, default=10.0)
    ap.add_argument("--torque-limit-nm", type=float, default=0.5)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--duration-s", type=float, default=60.0, help="stop after this [s]")
    args, ros_args = ap.parse_known_args(argv)
    faults = {f for f in args.faults.split(",") if f}
    unknown = faults - set(FAULTS)
    if unknown:
        ap.error(f"unknown faults {sorted(unknown)}; known: {FAULTS}")

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState

    rclpy.init(args=["fake_driver", *ros_args])
    node = Node("fake_driver")
    try:  # about 4x cheaper dispatch: this 1 kHz loop shares 2 cores with the checker
        from rclpy.experimental import EventsExecutor

        executor: Any = EventsExecutor()
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor()
    executor.add_node(node)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=2000,  # docs/HARDWARE.md QoS: a lagging reader loses nothing
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    gyro_qos = qos
    if "best_effort" in faults:
        gyro_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
            reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE,
        )
    gyro_pub = node.create_publisher(Imu, "isp/gyro", gyro_qos)
    enc_pub = node.create_publisher(JointState, "isp/joint_states", qos)
    eff_pub = node.create_publisher(JointState, "isp/drive/joint_states", qos)
    diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", qos)
    limit = args.torque_limit_nm
    state = {
        "held": [0.0, 0.0],
        "last_cmd": time.monotonic(),
        "refused": 0,
        "received": 0,
        "tripped": False,
        "trips": 0,
        "skipped": 0,
    }

    def clip(v: float) -> float:
        return v if math.isnan(v) else max(-limit, min(limit, v))

    def on_command(msg: JointState) -> None:
        state["received"] += 1
        eff = list(msg.effort)
        names = list(msg.name)
        if "nan" in faults:  # no checks at all
            eff = [*eff, 0.0, 0.0][:2]
            state["held"] = [clip(v) for v in eff]
            state["last_cmd"] = time.monotonic()
            return
        if names and sorted(names) == sorted(JOINT_NAMES) and len(eff) == 2:
            eff = [eff[names.index(j)] for j in JOINT_NAMES]
        if (
            len(eff) != 2
            or (names and sorted(names) != sorted(JOINT_NAMES))
            or not all(math.isfinite(v) for v in eff)
        ):
            state["refused"] += 1
            node.get_logger().warning("command refused", throttle_duration_sec=1.0)
            return
        state["held"] = [clip(v) for v in eff]
        state["last_cmd"] = time.monotonic()

    cmd_sub = node.create_subscription(JointState, "isp/torque_command", on_command, qos)

    imu = Imu()
    imu.header.frame_id = "elevation_link"
    imu.orientation_covariance = [0.0 if "covariance" in faults else -1.0] + [0.0] * 8
    imu.linear_acceleration_covariance = [-1.0] + [0.0] * 8
    imu.angular_velocity_covariance = [1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6]
    enc = JointState()
    enc.name = list(JOINT_NAMES)
    enc.position = [0.0, 0.0]
    eff_msg = JointState()
    eff_msg.name = list(JOINT_NAMES)

    def publish_diag() -> None:
        st = DiagnosticStatus()
        st.name = "fake_driver: /fake_driver"
        st.hardware_id = "fake"
        tripped = state["tripped"]
        st.level = DiagnosticStatus.ERROR if tripped else DiagnosticStatus.OK
        st.message = "watchdog tripped" if tripped else "running"
        st.values = [
            KeyValue(key="commands_received", value=str(state["received"])),
            KeyValue(key="commands_refused", value=str(state["refused"])),
            KeyValue(key="watchdog", value="TRIPPED" if tripped else "ok"),
            KeyValue(key="watchdog_trips", value=str(state["trips"])),
        ]
        arr = DiagnosticArray()
        arr.header.stamp = node.get_clock().now().to_msg()
        arr.status = [st]
        diag_pub.publish(arr)

    stop = {"sig": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(sig=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(sig=True))
    dt_ns = round(1e9 / args.rate_hz)
    dt = dt_ns * 1e-9
    wd = args.watchdog_ms * 1e-3
    t_begin = time.monotonic()
    # the start rule: the command publisher and the sample readers matched (bounded)
    while "start" not in faults and not stop["sig"] and rclpy.ok():
        if (
            cmd_sub.get_publisher_count() > 0
            and gyro_pub.get_subscription_count() > 0
            and enc_pub.get_subscription_count() > 0
        ):
            break
        if time.monotonic() - t_begin > args.duration_s:
            node.get_logger().error("no controller matched: giving up")
            return 3
        executor.spin_once(timeout_sec=0.01)
    state["last_cmd"] = time.monotonic()
    t0 = time.monotonic()
    next_diag = t0 + 1.0
    k = 0
    applied = [0.0, 0.0]  # over the period that ends at the next tick
    while not stop["sig"] and rclpy.ok():
        now = time.monotonic()
        due = t0 + k * dt
        if now < due:
            executor.spin_once(timeout_sec=min(due - now, 0.01))
            continue
        if now - t0 > args.duration_s:
            break
        if now - due > 0.02:
            # fell behind (a loaded machine): skip the missed ticks, as a device whose
            # stamps come from its clock would, rather than bursting to catch up
            k_now = int((now - t0) / dt)
            state["skipped"] += k_now - k
            k = k_now
            # the test reads this line: a fake that cannot keep its rate tests no checker
            node.get_logger().warning(
                f"fell behind: {state['skipped']} ticks skipped so far of {k}",
                throttle_duration_sec=1.0,
            )
        # act on every command that queued up (a loaded machine delays this process):
        # one callback per wait above would let a backlog persist and the applied
        # torque lag the commands by the backlog for the rest of the run
        for _ in range(500):
            seen = state["received"]
            executor.spin_once(timeout_sec=0.0)
            if state["received"] == seen:
                break
        # tick k: report the torque of [t_{k-1}, t_k), then choose the next one
        stamp_s, stamp_ns = divmod(k * dt_ns, 1_000_000_000)
        if "wall_stamps" in faults:
            stamp_s, stamp_ns = divmod(time.time_ns(), 1_000_000_000)
        if k > 0:
            eff_msg.header.stamp.sec, eff_msg.header.stamp.nanosec = stamp_s, stamp_ns
            eff_msg.effort = [float(v) for v in applied]
            eff_pub.publish(eff_msg)
        if k % 8 == 0:
            enc.header.stamp.sec, enc.header.stamp.nanosec = stamp_s, stamp_ns
            enc_pub.publish(enc)
        if "gyro_rate" not in faults or k % 4 == 0:
            imu.header.stamp.sec, imu.header.stamp.nanosec = stamp_s, stamp_ns
            gyro_pub.publish(imu)
        quiet = now - state["last_cmd"] > wd
        if quiet and "watchdog" not in faults:
            if not state["tripped"]:
                state["trips"] += 1
            state["tripped"] = True
            applied = [0.0, 0.0]
        else:
            state["tripped"] = False
            applied = list(state["held"])
        if now >= next_diag:
            next_diag += 1.0
            publish_diag()
        k += 1
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
