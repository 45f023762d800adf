"""Per-step message codecs: hand-written CDR vs rclpy's own serialisation (prints only).

The graph moves ~2.5 messages per control step at 1 kHz (gyro and torque command each
step; encoder every 8th; /clock, base motion, reference, truth and controller signals
in blocks of ``ros.block_steps``). For each of them, side by side in one run, microseconds per
message of:

* **write**: turning a sample into what ``publish`` takes -- ``cdr``: the
  :mod:`isp_ros_common.wire` writer refilling its bytes; ``msg``: a pre-built rclpy
  message refilled; ``new``: a message constructed anew (plain rclpy style); ``ser``:
  ``msg`` plus ``rclpy.serialization.serialize_message`` of it. The block topics go
  through the same ``add`` staging on every path.
* **publish**: ``Publisher.publish`` (one matched reader in the process) of the
  ``cdr`` bytes, or of the refilled message (rclpy converts and serialises it inside).
* **read**: what a subscriber does with one message -- ``cdr``: a raw subscription's
  bytes decoded by :mod:`isp_ros_common.wire` into the fields the node uses; ``msg``:
  a plain subscription's cost, ``rclpy.serialization.deserialize_message`` and the same
  fields read from the message.

Then per control step, weighted by how often each message goes, the cost of each path
(write + publish + read) and its ratio against the rclpy path with refilled messages,
measured in the same run (``> 1``: that many times cheaper). The switch between the
paths is the codec each case is timed with; every round times every column in turn,
so the machine's load hits all alike, and the best of ``--repeat`` rounds counts. Both
paths are checked first to read each other's bytes to the same values.

    .venv/bin/python bench/bench_wire.py [--quick] [--repeat 20] [--n 300]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Samples per message of the block topics and /clock (config/ros.yaml defaults).
BLOCK = 10
CLOCK_EVERY = 10
ENCODER_EVERY = 8
DT_NS = 1_000_000


@dataclass
class Case:
    """One per-step message: its writers and readers on both paths."""

    name: str
    per_step: float  # messages per control step
    msg_type: Any
    cdr_write: Callable[[int], bytes]  # sample k -> bytes
    msg_write: Callable[[int], Any]  # sample k -> the refilled message
    new_write: Callable[[int], Any]  # sample k -> a new message
    cdr_read: Callable[[bytes], Any]
    msg_read: Callable[[Any], Any]  # message -> the fields the node uses


def _cases() -> list[Case]:
    from builtin_interfaces.msg import Duration, Time
    from geometry_msgs.msg import Quaternion, Transform, Twist, Vector3
    from isp_core.kinematics import JOINT_NAMES
    from isp_ros_common.convert import (
        SIGNALS_LAYOUT,
        TRUTH_LAYOUT,
        joint_vector,
        ns_of,
        reference_samples,
    )
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout
    from trajectory_msgs.msg import (
        JointTrajectory,
        JointTrajectoryPoint,
        MultiDOFJointTrajectory,
        MultiDOFJointTrajectoryPoint,
    )

    from isp_ros_common import wire

    names = list(JOINT_NAMES)
    rng = np.random.default_rng(0)
    vec3 = rng.normal(size=(64, 1, 3))
    vec2 = rng.normal(size=(64, 1, 2))
    quat = rng.normal(size=(64, 1, 4))
    var = [1e-6, 2e-6, 3e-6]
    unknown = [-1.0] + [0.0] * 8
    gyro_cov = [var[0], 0.0, 0.0, 0.0, var[1], 0.0, 0.0, 0.0, var[2]]

    def stamp(t_ns: int) -> Time:
        sec, nsec = divmod(t_ns, 1_000_000_000)
        return Time(sec=sec, nanosec=nsec)

    def set_stamp(msg_stamp: Any, t_ns: int) -> None:
        msg_stamp.sec, msg_stamp.nanosec = divmod(t_ns, 1_000_000_000)

    def set3(v: Any, a: Any) -> None:
        v.x, v.y, v.z = float(a[0]), float(a[1]), float(a[2])

    class Base:  # the BaseSample fields the writer reads
        def __init__(self, k: int) -> None:
            self.quat_gb_xyzw = quat[k % 64]
            self.omega_b_rad_s = vec3[k % 64]
            self.specific_force_b_m_s2 = vec3[(k + 7) % 64]

    bases = [Base(k) for k in range(64)]

    # ---------------------------------------------------------------- gyro (Imu)
    gyro_c = wire.GyroWriter(var)
    gyro_msg = Imu(
        header=Header(frame_id="elevation_link"),
        orientation_covariance=unknown,
        angular_velocity_covariance=gyro_cov,
        linear_acceleration_covariance=unknown,
    )

    def gyro_refill(k: int) -> Imu:
        set_stamp(gyro_msg.header.stamp, k * DT_NS)
        set3(gyro_msg.angular_velocity, vec3[k % 64].reshape(-1))
        return gyro_msg

    def gyro_new(k: int) -> Imu:
        w = vec3[k % 64].reshape(-1)
        return Imu(
            header=Header(stamp=stamp(k * DT_NS), frame_id="elevation_link"),
            orientation_covariance=unknown,
            angular_velocity=Vector3(x=float(w[0]), y=float(w[1]), z=float(w[2])),
            angular_velocity_covariance=gyro_cov,
            linear_acceleration_covariance=unknown,
        )

    def gyro_read_c(raw: bytes) -> Any:
        d = wire.read_imu(raw)
        return d.stamp_ns, d.angular_velocity

    def gyro_read_m(msg: Imu) -> Any:
        w = msg.angular_velocity
        return ns_of(msg.header.stamp), (w.x, w.y, w.z)

    # ---------------------------------------------------------------- JointState
    def joint_case(name: str, field: str, per_step: float) -> Case:
        wc = wire.JointStateWriter(names, field)
        msg = JointState(name=names)

        def refill(k: int) -> JointState:
            set_stamp(msg.header.stamp, k * DT_NS)
            setattr(msg, field, vec2[k % 64].reshape(-1).tolist())
            return msg

        def new(k: int) -> JointState:
            out = JointState(header=Header(stamp=stamp(k * DT_NS)), name=names)
            setattr(out, field, vec2[k % 64].reshape(-1).tolist())
            return out

        def read_c(raw: bytes) -> Any:
            d = wire.read_joint_state(raw)
            return d.stamp_ns, joint_vector(d, field, names)

        def read_m(m: JointState) -> Any:
            return ns_of(m.header.stamp), joint_vector(m, field, names)

        return Case(
            name,
            per_step,
            JointState,
            lambda k: wc.fill(k * DT_NS, vec2[k % 64]),
            refill,
            new,
            read_c,
            read_m,
        )

    # ---------------------------------------------------------------- /clock
    clock_c, clock_msg = wire.ClockWriter(), Clock()

    def clock_refill(k: int) -> Clock:
        set_stamp(clock_msg.clock, k * DT_NS)
        return clock_msg

    # ------------------------------------------------- base motion (MultiDOF blocks)
    def base_point(k: int, j: int) -> MultiDOFJointTrajectoryPoint:
        s = bases[(k + j) % 64]
        q = s.quat_gb_xyzw.reshape(-1)
        w = s.omega_b_rad_s.reshape(-1)
        f = s.specific_force_b_m_s2.reshape(-1)
        return MultiDOFJointTrajectoryPoint(
            transforms=[
                Transform(
                    rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))
                )
            ],
            velocities=[Twist(angular=Vector3(x=float(w[0]), y=float(w[1]), z=float(w[2])))],
            accelerations=[Twist(linear=Vector3(x=float(f[0]), y=float(f[1]), z=float(f[2])))],
            time_from_start=Duration(sec=0, nanosec=j * DT_NS),
        )

    base_refill_msg = MultiDOFJointTrajectory(
        header=Header(frame_id="world"),
        joint_names=["base_link"],
        points=[base_point(0, j) for j in range(BLOCK)],
    )

    def base_refill(k: int) -> MultiDOFJointTrajectory:
        msg = base_refill_msg
        set_stamp(msg.header.stamp, k * DT_NS)
        for j, p in enumerate(msg.points):
            s = bases[(k + j) % 64]
            q = s.quat_gb_xyzw.reshape(-1)
            o = p.transforms[0].rotation
            o.x, o.y, o.z, o.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
            set3(p.velocities[0].angular, s.omega_b_rad_s.reshape(-1))
            set3(p.accelerations[0].linear, s.specific_force_b_m_s2.reshape(-1))
        return msg

    def base_new(k: int) -> MultiDOFJointTrajectory:
        return MultiDOFJointTrajectory(
            header=Header(stamp=stamp(k * DT_NS), frame_id="world"),
            joint_names=["base_link"],
            points=[base_point(k, j) for j in range(BLOCK)],
        )

    def base_read_c(raw: bytes) -> Any:
        return wire.read_base_block(raw)  # the plant's reader

    def base_read_m(msg: MultiDOFJointTrajectory) -> Any:
        t0 = ns_of(msg.header.stamp)
        points = tuple(
            (
                ns_of(p.time_from_start),
                tuple((0.0, 0.0, 0.0, t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w)
                      for t in p.transforms),
                tuple((0.0, 0.0, 0.0, v.angular.x, v.angular.y, v.angular.z)
                      for v in p.velocities),
                tuple((a.linear.x, a.linear.y, a.linear.z, 0.0, 0.0, 0.0)
                      for a in p.accelerations),
            )
            for p in msg.points
        )  # fmt: skip
        return wire.base_motion_samples(wire.BaseMotionData(t0, "", tuple(msg.joint_names), points))

    def base_sample(k: int) -> tuple[Any, ...]:
        return k * DT_NS, bases[k % 64]

    # ------------------------------------------------- block writers: the same staging,
    # the message built (refilled where rclpy allows) instead of the bytes
    class RefMsgWriter(wire.ReferenceWriter):
        def __init__(self) -> None:
            super().__init__(names, BLOCK)
            pts = [JointTrajectoryPoint() for _ in range(BLOCK)]
            self.msg = JointTrajectory(joint_names=names, points=pts)

        def _message(self, items: Any) -> Any:
            msg = self.msg
            t0 = items[0][0]
            set_stamp(msg.header.stamp, t0)
            for p, (t_ns, angle, rate, accel) in zip(msg.points, items, strict=True):
                p.positions = angle.reshape(-1).tolist()
                p.velocities = rate.reshape(-1).tolist()
                p.accelerations = accel.reshape(-1).tolist()
                p.time_from_start.sec, p.time_from_start.nanosec = divmod(t_ns - t0, 10**9)
            return msg

    class ArrayMsgWriter(wire.MultiArrayWriter):
        def __init__(self, layout: tuple[str, ...], refill: bool) -> None:
            super().__init__(layout, names, BLOCK)
            self.refill = refill
            self.msgs: dict[int, Float64MultiArray] = {}

        def _message(self, t_s: Any, rows: Any) -> Any:
            n = t_s.shape[0]
            msg = self.msgs.get(n) if self.refill else None
            if msg is None:
                dims = [MultiArrayDimension(label=lb, size=sz, stride=st)
                        for lb, sz, st in self.dims(n)]  # fmt: skip
                msg = Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=n))
                self.msgs[n] = msg
            msg.data = np.concatenate((t_s, rows.reshape(-1))).tolist()
            return msg

    def blocks(writer: Any, sample: Callable[[int], tuple[Any, ...]]) -> Callable[[int], Any]:
        """k -> the message of samples k .. k + BLOCK - 1 through ``writer.add``."""

        def write(k: int) -> Any:
            out = None
            for j in range(BLOCK):
                out = writer.add(*sample(k + j))
            return out

        return write

    def ref_sample(k: int) -> tuple[Any, ...]:
        i = k % 64
        return k * DT_NS, vec2[i], vec2[(i + 1) % 64], vec2[(i + 2) % 64]

    def ref_new(k: int) -> JointTrajectory:
        points = []
        for j in range(BLOCK):
            _, a, r, c = ref_sample(k + j)
            points.append(
                JointTrajectoryPoint(
                    positions=a.reshape(-1).tolist(),
                    velocities=r.reshape(-1).tolist(),
                    accelerations=c.reshape(-1).tolist(),
                    time_from_start=Duration(sec=0, nanosec=j * DT_NS),
                )
            )
        return JointTrajectory(
            header=Header(stamp=stamp(k * DT_NS)), joint_names=names, points=points
        )

    def ref_read_c(raw: bytes) -> Any:
        return wire.reference_samples(wire.read_joint_trajectory(raw), names)

    def ref_read_m(msg: JointTrajectory) -> Any:
        return reference_samples(ns_of(msg.header.stamp), msg.joint_names, msg.points, names)

    def multiarray_case(name: str, layout: tuple[str, ...]) -> Case:
        rows = [[vec2[(i + q) % 64] for q in range(len(layout))] for i in range(64)]

        def sample(k: int) -> tuple[Any, ...]:
            return k * 1e-3, rows[k % 64]

        return Case(
            name,
            1.0 / BLOCK,
            Float64MultiArray,
            blocks(wire.MultiArrayWriter(layout, names, BLOCK), sample),
            blocks(ArrayMsgWriter(layout, refill=True), sample),
            blocks(ArrayMsgWriter(layout, refill=False), sample),
            wire.read_multiarray,
            wire.read_multiarray,
        )

    return [
        Case("gyro Imu", 1.0, Imu, lambda k: gyro_c.fill(k * DT_NS, vec3[k % 64]),
             gyro_refill, gyro_new, gyro_read_c, gyro_read_m),
        joint_case("torque_command JointState", "effort", 1.0),
        Case(f"base/motion MultiDOFJointTrajectory x{BLOCK}", 1.0 / BLOCK,
             MultiDOFJointTrajectory, blocks(wire.BaseMotionWriter(BLOCK), base_sample),
             base_refill, base_new, base_read_c, base_read_m),
        joint_case("joint_states JointState", "position", 1.0 / ENCODER_EVERY),
        Case("/clock Clock", 1.0 / CLOCK_EVERY, Clock, lambda k: clock_c.fill(k * DT_NS),
             clock_refill, lambda k: Clock(clock=stamp(k * DT_NS)),
             wire.read_clock, lambda m: ns_of(m.clock)),
        Case(f"reference JointTrajectory x{BLOCK}", 1.0 / BLOCK, JointTrajectory,
             blocks(wire.ReferenceWriter(names, BLOCK), ref_sample),
             blocks(RefMsgWriter(), ref_sample), ref_new, ref_read_c, ref_read_m),
        multiarray_case(f"truth MultiArray x{BLOCK}", TRUTH_LAYOUT),
        multiarray_case(f"signals MultiArray x{BLOCK}", SIGNALS_LAYOUT),
    ]  # fmt: skip


def _check_interop(case: Case) -> None:
    """Each path reads what the other wrote, to the same values (else no figures)."""
    from rclpy.serialization import deserialize_message, serialize_message

    raw = case.cdr_write(3)
    ser = serialize_message(case.msg_write(3))
    mine = repr(case.cdr_read(raw))
    if repr(case.msg_read(deserialize_message(raw, case.msg_type))) != mine:
        raise SystemExit(f"{case.name}: rclpy reads the CDR bytes differently")
    if repr(case.cdr_read(ser)) != mine:
        raise SystemExit(f"{case.name}: the CDR reader reads rclpy's bytes differently")


def _time_case(case: Case, pub: Any, n: int, repeat: int) -> dict[str, float]:
    """Seconds per message of every column (see the module docstring).

    Best of ``repeat`` rounds of ``n`` calls; each round times every column in turn, so
    a busy spell of the machine hits all of them alike.
    """
    from rclpy.serialization import deserialize_message, serialize_message

    raws = [case.cdr_write(k) for k in range(64)]
    sers = [serialize_message(case.msg_write(k)) for k in range(64)]
    msg = case.msg_write(0)
    columns: dict[str, Callable[[int], Any]] = {
        "w_cdr": case.cdr_write,
        "w_msg": case.msg_write,
        "w_new": case.new_write,
        "w_ser": lambda k: serialize_message(case.msg_write(k)),
        "p_cdr": lambda k: pub.publish(raws[k % 64]),
        "p_msg": lambda _k: pub.publish(msg),
        "r_cdr": lambda k: case.cdr_read(raws[k % 64]),
        "r_msg": lambda k: case.msg_read(deserialize_message(sers[k % 64], case.msg_type)),
    }
    best = dict.fromkeys(columns, np.inf)
    for _ in range(repeat):
        for key, fn in columns.items():
            t0 = time.perf_counter()
            for k in range(n):
                fn(k)
            best[key] = min(best[key], (time.perf_counter() - t0) / n)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer calls (make bench)")
    ap.add_argument("--repeat", type=int, default=20, help="rounds (the best counts)")
    ap.add_argument("--n", type=int, default=300, help="calls per column and round")
    args = ap.parse_args()
    n, repeat = (100, 10) if args.quick else (args.n, args.repeat)

    import rclpy
    from isp_ros_common.qos import reliable_qos

    rclpy.init()
    node = rclpy.create_node("bench_wire")
    cases = _cases()
    pubs: dict[str, Any] = {}
    for i, case in enumerate(cases):
        topic = f"bench_wire/t{i}"
        pubs[case.name] = node.create_publisher(case.msg_type, topic, reliable_qos(100))
        node.create_subscription(case.msg_type, topic, lambda _m: None, reliable_qos(10), raw=True)
    deadline = time.monotonic() + 10.0
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            raise SystemExit("bench_wire: publishers did not match their readers in 10 s")
        time.sleep(0.02)

    print(f"per message [us], best of {repeat} rounds of {n} calls")
    head = (
        f"{'message':33s} {'write: cdr':>10} {'msg':>7} {'new':>7} {'ser':>7}"
        f" {'publish: cdr':>12} {'msg':>7} {'read: cdr':>9} {'msg':>7}"
    )
    print(head)
    totals = {"cdr": 0.0, "msg": 0.0, "new": 0.0}
    for case in cases:
        _check_interop(case)
        us = {key: s * 1e6 for key, s in _time_case(case, pubs[case.name], n, repeat).items()}
        print(
            f"{case.name:33s} {us['w_cdr']:10.1f} {us['w_msg']:7.1f} {us['w_new']:7.1f}"
            f" {us['w_ser']:7.1f} {us['p_cdr']:12.1f} {us['p_msg']:7.1f}"
            f" {us['r_cdr']:9.1f} {us['r_msg']:7.1f}"
        )
        w = case.per_step
        totals["cdr"] += w * (us["w_cdr"] + us["p_cdr"] + us["r_cdr"])
        totals["msg"] += w * (us["w_msg"] + us["p_msg"] + us["r_msg"])
        totals["new"] += w * (us["w_new"] + us["p_msg"] + us["r_msg"])
    print(
        f"\nper control step (write + publish + read of every message, weighted: "
        f"encoder 1/{ENCODER_EVERY}, /clock 1/{CLOCK_EVERY}, blocks 1/{BLOCK}), 1 ms period:"
    )
    base = totals["msg"]
    for key, label in (
        ("msg", "rclpy, refilled messages (baseline)"),
        ("new", "rclpy, messages built anew"),
        ("cdr", "hand-written CDR bytes"),
    ):
        print(f"  {label:38s} {totals[key]:7.1f} us  ratio {base / totals[key]:5.2f}")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
