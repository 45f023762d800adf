"""isp_ros_common.wire's CDR writers and readers against rclpy's serialisation (fast).

Each writer's bytes must equal ``rclpy.serialization.serialize_message`` of the
equivalent message on every byte except alignment padding (rmw leaves padding
uninitialised and sizes its buffer from an upper estimate, so the reference may
carry trailing slack), and must deserialise with rclpy to exactly that message.
Each reader must invert ``serialize_message``. Random values and random string
lengths (frame ids, joint names, layout labels) exercise every alignment case.
"""

from __future__ import annotations

import math
import string
import struct
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist
from isp_ros_common.topics import BASE_FRAME, GYRO_FRAME, WORLD_FRAME
from rclpy import serialization as rclpy_ser
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import (
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from isp_ros_common import wire

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.ros

serialize = rclpy_ser.serialize_message
deserialize = rclpy_ser.deserialize_message
CASES = 150


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def _text(rng: np.random.Generator, max_len: int = 23) -> str:
    n = int(rng.integers(0, max_len + 1))
    alphabet = string.ascii_letters + string.digits + "_/"
    return "".join(alphabet[int(i)] for i in rng.integers(0, len(alphabet), n))


def _floats(rng: np.random.Generator, n: int) -> list[float]:
    # wide dynamic range, signs, and the odd special value
    v = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    out = v.tolist()
    if n and rng.random() < 0.2:
        out[int(rng.integers(0, n))] = float(rng.choice([0.0, -0.0, math.inf, -math.inf]))
    return out


def _stamp_ns(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1)) * 1_000_000_000 + int(rng.integers(0, 999_999_999))


def _set_stamp(stamp: object, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)  # type: ignore[attr-defined]


def _assert_wire_equal(mine: bytes, ref: bytes, padding: list[tuple[int, int]]) -> None:
    """``mine`` equals ``ref`` except on the padding ranges; ref may have slack at the end."""
    assert isinstance(mine, bytes)
    assert mine[:4] == b"\x00\x01\x00\x00"
    assert len(ref) >= len(mine), (len(ref), len(mine))
    mask = np.ones(len(mine), dtype=bool)
    for off, n in padding:
        assert 0 < n < 8 and off + n <= len(mine)
        assert mine[off : off + n] == bytes(n), "padding must be zero"
        mask[off : off + n] = False
    a = np.frombuffer(mine, dtype=np.uint8)
    b = np.frombuffer(ref[: len(mine)], dtype=np.uint8)
    bad = np.flatnonzero((a != b) & mask)
    assert bad.size == 0, f"bytes differ at {bad[:10].tolist()}:\n{mine.hex()}\n{ref.hex()}"


def _same_floats(a: object, b: object) -> bool:
    """Bit-exact float equality (NaN-free inputs; -0.0 distinct from 0.0)."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    return x.shape == y.shape and x.tobytes() == y.tobytes()


# ----------------------------------------------------------------------------- Clock
def test_clock_writer_and_reader() -> None:
    rng = _rng(1)
    w = wire.ClockWriter()
    for _ in range(CASES):
        t_ns = _stamp_ns(rng)
        msg = Clock()
        _set_stamp(msg.clock, t_ns)
        ref = serialize(msg)
        mine = w.fill(t_ns)
        _assert_wire_equal(mine, ref, w.padding)
        assert deserialize(mine, Clock) == msg
        assert wire.read_clock(ref) == t_ns


# ----------------------------------------------------------------------------- Imu
def test_gyro_writer_matches_rclpy() -> None:
    rng = _rng(2)
    for i in range(CASES):
        frame = GYRO_FRAME if i == 0 else _text(rng)
        var = [abs(v) for v in _floats(rng, 3)]
        w = wire.GyroWriter(var) if i == 0 else wire.GyroWriter(var, frame)
        msg = Imu()
        msg.header.frame_id = frame
        msg.orientation_covariance = [-1.0] + [0.0] * 8
        msg.angular_velocity_covariance = [var[0], 0, 0, 0, var[1], 0, 0, 0, var[2]]
        msg.linear_acceleration_covariance = [-1.0] + [0.0] * 8
        for _ in range(3):  # refilling the same buffer
            t_ns = _stamp_ns(rng)
            omega = _floats(rng, 3)
            _set_stamp(msg.header.stamp, t_ns)
            av = msg.angular_velocity
            av.x, av.y, av.z = omega
            shape = (1, 3) if rng.random() < 0.5 else (3,)
            mine = w.fill(t_ns, np.array(omega).reshape(shape))
            _assert_wire_equal(mine, serialize(msg), w.padding)
            assert deserialize(mine, Imu) == msg


def _base_motion_msg(
    rng: np.random.Generator, frame: str, joint: str, n: int
) -> tuple[MultiDOFJointTrajectory, list[tuple[int, list[float], list[float], list[float]]]]:
    """A MultiDOFJointTrajectory of ``n`` base samples as the writer lays them out."""
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame
    msg.joint_names = [joint]
    t0 = _stamp_ns(rng)
    _set_stamp(msg.header.stamp, t0)
    samples = []
    for i in range(n):
        t_ns = t0 + i * int(rng.integers(1, 10_000_000))
        q, om, f = _floats(rng, 4), _floats(rng, 3), _floats(rng, 3)
        pt = MultiDOFJointTrajectoryPoint()
        tf, vel, acc = Transform(), Twist(), Twist()
        r = tf.rotation
        r.x, r.y, r.z, r.w = q
        vel.angular.x, vel.angular.y, vel.angular.z = om
        acc.linear.x, acc.linear.y, acc.linear.z = f
        pt.transforms, pt.velocities, pt.accelerations = [tf], [vel], [acc]
        pt.time_from_start = Duration(sec=(t_ns - t0) // 10**9, nanosec=(t_ns - t0) % 10**9)
        msg.points.append(pt)
        samples.append((t_ns, q, om, f))
    return msg, samples


def test_base_motion_writer_matches_rclpy() -> None:
    from isp_core.disturbances import BaseSample

    rng = _rng(12)
    for i in range(CASES):
        frame = WORLD_FRAME if i == 0 else _text(rng)
        joint = BASE_FRAME if i == 0 else _text(rng)
        block = int(rng.integers(1, 12))
        w = (
            wire.BaseMotionWriter(block)
            if i == 0
            else wire.BaseMotionWriter(block, frame_id=frame, joint_name=joint)
        )
        n = block if rng.random() < 0.7 else int(rng.integers(1, block + 1))  # a short last one
        msg, samples = _base_motion_msg(rng, frame, joint, n)
        out = None
        for t_ns, q, om, f in samples:
            sample = BaseSample(0.0, np.array([q]), np.array([om]), np.array([f]))
            assert out is None
            out = w.add(t_ns, sample)
        if n < block:
            assert out is None
            out = w.flush()
        assert out is not None and w.flush() is None
        _assert_wire_equal(out, serialize(msg), w.padding)
        assert deserialize(out, MultiDOFJointTrajectory) == msg
        one = w.fill(*samples[0][:1], BaseSample(0.0, *(np.array([v]) for v in samples[0][1:])))
        first = deserialize(one, MultiDOFJointTrajectory)
        assert first.points == msg.points[:1] and first.header == msg.header


def test_base_motion_reader_inverts_rclpy() -> None:
    rng = _rng(13)
    for _ in range(CASES):
        msg, samples = _base_motion_msg(rng, _text(rng), _text(rng), int(rng.integers(1, 12)))
        pt = msg.points[0]
        pt.transforms[0].translation.x = 1.5  # every field read, not only the writer's
        pt.velocities[0].linear.y = -2.0
        d = wire.read_base_motion(serialize(msg))
        assert d.stamp_ns == samples[0][0] and d.frame_id == msg.header.frame_id
        assert d.joint_names == tuple(msg.joint_names) and len(d.points) == len(samples)
        assert d.points[0][1][0][0] == 1.5 and d.points[0][2][0][1] == -2.0
        for (dt, tfs, vel, acc), (t_ns, q, om, f) in zip(d.points, samples, strict=True):
            assert d.stamp_ns + dt == t_ns
            assert _same_floats(tfs[0][3:7], q) and _same_floats(vel[0][3:6], om)
            assert _same_floats(acc[0][0:3], f)
        # the plant's reader (by index) gives what the generic one does, or the same reason
        fast = wire.read_base_block(serialize(msg))
        slow = wire.base_motion_samples(d)
        if isinstance(slow, str):  # a random inf or nan among the values
            assert fast == slow
            continue
        assert isinstance(fast, wire.BaseBlock) and fast.stamps_ns == slow.stamps_ns
        for got, want in zip(fast[1:], slow[1:], strict=True):
            assert _same_floats(got.reshape(-1), want.reshape(-1))


def test_base_motion_samples_refuse_malformed_blocks() -> None:
    msg = MultiDOFJointTrajectory()
    msg.joint_names = [BASE_FRAME]
    for k in range(3):
        pt = MultiDOFJointTrajectoryPoint()
        tf, vel, acc = Transform(), Twist(), Twist()
        acc.linear.z = 9.80665
        vel.angular.y = 0.1 * k
        pt.transforms, pt.velocities, pt.accelerations = [tf], [vel], [acc]
        pt.time_from_start = Duration(nanosec=k * 1_000_000)
        msg.points.append(pt)

    def check(raw: bytes) -> wire.BaseBlock | str:
        got = wire.base_motion_samples(wire.read_base_motion(raw))
        fast = wire.read_base_block(raw)
        assert type(fast) is type(got) and str(fast) == str(got)
        return got

    b = check(serialize(msg))
    assert isinstance(b, wire.BaseBlock)
    assert b.stamps_ns == (0, 1_000_000, 2_000_000)
    assert b.quat_gb_xyzw.shape == (3, 4) and b.quat_gb_xyzw[1, 3] == 1.0
    assert b.omega_b_rad_s[2, 1] == 0.2 and b.specific_force_b_m_s2[0, 2] == 9.80665
    msg.points[1].velocities[0].angular.y = math.nan
    assert check(serialize(msg)) == "sample at 0.001000 s is not finite"
    msg.points[1].velocities[0].angular.y = 0.0
    msg.points[2].transforms = []
    why = check(serialize(msg))
    assert isinstance(why, str) and "0 transforms" in why
    msg.joint_names = [BASE_FRAME, "other"]
    assert "need one" in str(check(serialize(msg)))
    msg.joint_names, msg.points = [BASE_FRAME], []
    assert check(serialize(msg)) == "no point"
    with pytest.raises(wire.CdrError, match="truncated"):
        wire.read_base_block(serialize(msg)[:10])


def test_imu_reader_inverts_rclpy() -> None:
    rng = _rng(3)
    for _ in range(CASES):
        msg = Imu()
        msg.header.frame_id = _text(rng)
        msg.orientation_covariance = _floats(rng, 9)
        msg.angular_velocity_covariance = _floats(rng, 9)
        msg.linear_acceleration_covariance = _floats(rng, 9)
        t_ns = _stamp_ns(rng)
        _set_stamp(msg.header.stamp, t_ns)
        o, av, la = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        o.x, o.y, o.z, o.w = _floats(rng, 4)
        av.x, av.y, av.z = _floats(rng, 3)
        la.x, la.y, la.z = _floats(rng, 3)
        d = wire.read_imu(serialize(msg))
        assert d.stamp_ns == t_ns and d.frame_id == msg.header.frame_id
        assert _same_floats(d.orientation, [o.x, o.y, o.z, o.w])
        assert _same_floats(d.angular_velocity, [av.x, av.y, av.z])
        assert _same_floats(d.linear_acceleration, [la.x, la.y, la.z])
        assert _same_floats(d.orientation_covariance, msg.orientation_covariance)
        assert _same_floats(d.angular_velocity_covariance, msg.angular_velocity_covariance)
        assert _same_floats(d.linear_acceleration_covariance, msg.linear_acceleration_covariance)
        assert wire.stamp_ns(serialize(msg)) == t_ns


# ----------------------------------------------------------------------------- JointState
@pytest.mark.parametrize("field", ["position", "velocity", "effort"])
def test_joint_state_writer_matches_rclpy(field: str) -> None:
    rng = _rng(4 + len(field))
    for _ in range(CASES):
        names = [_text(rng, 19) for _ in range(int(rng.integers(0, 5)))]
        frame = _text(rng)
        w = wire.JointStateWriter(names, field, frame)
        msg = JointState()
        msg.header.frame_id = frame
        msg.name = names
        for _ in range(2):
            t_ns = _stamp_ns(rng)
            values = _floats(rng, len(names))
            _set_stamp(msg.header.stamp, t_ns)
            setattr(msg, field, values)
            shape = (1, len(names)) if rng.random() < 0.5 else (len(names),)
            mine = w.fill(t_ns, np.array(values, dtype=np.float64).reshape(shape))
            _assert_wire_equal(mine, serialize(msg), w.padding)
            assert deserialize(mine, JointState) == msg


@pytest.mark.parametrize(
    "fields", [("position", "effort"), ("position", "velocity"), ("position", "velocity", "effort")]
)
def test_joint_state_writer_with_several_fields_matches_rclpy(fields: tuple[str, ...]) -> None:
    """The plant's encoder message: positions and the effort it applied."""
    rng = _rng(40 + len(fields))
    for _ in range(CASES):
        names = [_text(rng, 19) for _ in range(int(rng.integers(0, 5)))]
        w = wire.JointStateWriter(names, fields)
        msg = JointState()
        msg.name = names
        t_ns = _stamp_ns(rng)
        _set_stamp(msg.header.stamp, t_ns)
        arrays = []
        for f in fields:
            values = _floats(rng, len(names))
            setattr(msg, f, values)
            arrays.append(np.array(values, dtype=np.float64))
        mine = w.fill(t_ns, *arrays)
        _assert_wire_equal(mine, serialize(msg), w.padding)
        assert deserialize(mine, JointState) == msg
    with pytest.raises(ValueError, match="value arrays"):
        w.fill(0, np.zeros(len(names)))


def test_joint_state_writer_refuses_fields_out_of_order() -> None:
    with pytest.raises(ValueError, match="order"):
        wire.JointStateWriter(["a"], ("effort", "position"))
    with pytest.raises(ValueError, match="distinct"):
        wire.JointStateWriter(["a"], ("position", "position"))


def test_joint_state_reader_inverts_rclpy() -> None:
    rng = _rng(5)
    for _ in range(CASES):
        msg = JointState()
        t_ns = _stamp_ns(rng)
        _set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = _text(rng)
        msg.name = [_text(rng, 19) for _ in range(int(rng.integers(0, 5)))]
        # independent lengths, as any publisher may send
        msg.position = _floats(rng, int(rng.integers(0, 4)))
        msg.velocity = _floats(rng, int(rng.integers(0, 4)))
        msg.effort = _floats(rng, int(rng.integers(0, 4)))
        d = wire.read_joint_state(serialize(msg))
        assert d.stamp_ns == t_ns and d.frame_id == msg.header.frame_id
        assert list(d.name) == list(msg.name)
        for f in ("position", "velocity", "effort"):
            assert _same_floats(getattr(d, f), getattr(msg, f)), f


# ----------------------------------------------------------------------------- JointTrajectory
def _duration(t_ns: int) -> Duration:
    sec, nsec = divmod(t_ns, 1_000_000_000)
    return Duration(sec=sec, nanosec=nsec)


def test_reference_writer_matches_rclpy() -> None:
    rng = _rng(6)
    for _ in range(CASES):
        names = [_text(rng, 19) for _ in range(int(rng.integers(0, 4)))]
        frame = _text(rng)
        block = int(rng.integers(1, 5))
        w = wire.ReferenceWriter(names, block, frame)
        n = len(names)
        msg = JointTrajectory()
        msg.header.frame_id = frame
        msg.joint_names = names
        for _ in range(2):
            t0 = _stamp_ns(rng) // 2
            # increasing stamps, offsets past a second too
            times = [t0 + int(v) for v in np.cumsum(rng.integers(0, 3 * 10**9, block))]
            pts = [(t, *(np.array(_floats(rng, n)) for _ in range(3))) for t in times]
            _set_stamp(msg.header.stamp, times[0])
            msg.points = [
                JointTrajectoryPoint(
                    positions=p.tolist(),
                    velocities=v.tolist(),
                    accelerations=a.tolist(),
                    time_from_start=_duration(t - times[0]),
                )
                for t, p, v, a in pts
            ]
            if block == 1 and rng.random() < 0.5:
                mine = w.fill(*pts[0])
            else:
                outs = [w.add(*pt) for pt in pts]
                assert outs[:-1] == [None] * (block - 1) and outs[-1] is not None
                mine = outs[-1]
            _assert_wire_equal(mine, serialize(msg), w.padding)
            assert deserialize(mine, JointTrajectory) == msg


def test_joint_trajectory_reader_inverts_rclpy() -> None:
    rng = _rng(7)
    for _ in range(CASES):
        msg = JointTrajectory()
        t_ns = _stamp_ns(rng)
        _set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = _text(rng)
        msg.joint_names = [_text(rng, 19) for _ in range(int(rng.integers(0, 4)))]
        points = []
        for _ in range(int(rng.integers(0, 4))):
            points.append(
                JointTrajectoryPoint(
                    positions=_floats(rng, int(rng.integers(0, 4))),
                    velocities=_floats(rng, int(rng.integers(0, 4))),
                    accelerations=_floats(rng, int(rng.integers(0, 4))),
                    effort=_floats(rng, int(rng.integers(0, 4))),
                    time_from_start=Duration(
                        sec=int(rng.integers(-(2**31), 2**31 - 1)),
                        nanosec=int(rng.integers(0, 999_999_999)),
                    ),
                )
            )
        msg.points = points
        d = wire.read_joint_trajectory(serialize(msg))
        assert d.stamp_ns == t_ns and d.frame_id == msg.header.frame_id
        assert list(d.joint_names) == list(msg.joint_names)
        assert len(d.points) == len(points)
        for dp, mp in zip(d.points, points, strict=True):
            for f in ("positions", "velocities", "accelerations", "effort"):
                assert _same_floats(getattr(dp, f), getattr(mp, f)), f
            tfs = mp.time_from_start
            assert dp.time_from_start_ns == tfs.sec * 1_000_000_000 + tfs.nanosec


# ----------------------------------------------------------------------------- Float64MultiArray
def _multiarray(w: wire.MultiArrayWriter, t_s: list[float], rows: np.ndarray) -> Float64MultiArray:
    """The message :class:`wire.MultiArrayWriter` must send for these samples."""
    n = len(t_s)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in w.dims(n)]
    msg.layout.data_offset = n
    msg.data = [*t_s, *rows.reshape(-1).tolist()]
    return msg


def _layout(rng: np.random.Generator) -> tuple[list[str], list[str]]:
    # distinct names (the reader keys the rows by quantity), random label lengths
    quantities = [f"{_text(rng, 12)}{i}" for i in range(int(rng.integers(1, 6)))]
    axes = [f"{_text(rng, 12)}{i}" for i in range(int(rng.integers(1, 4)))]
    return quantities, axes


def test_multiarray_writer_matches_rclpy_and_reads_back() -> None:
    rng = _rng(8)
    for _ in range(CASES):
        quantities, axes = _layout(rng)
        block = int(rng.integers(1, 5))
        w = wire.MultiArrayWriter(quantities, axes, block)
        for _ in range(2):
            n = block if rng.random() < 0.7 else int(rng.integers(1, block + 1))
            t_s = _floats(rng, n)
            rows = np.array(_floats(rng, n * len(quantities) * len(axes))).reshape(
                n, len(quantities), len(axes)
            )
            if n == 1 and rng.random() < 0.5:
                mine = w.fill(t_s[0], list(rows[0]))
            else:
                outs = [w.add(t_s[j], [r.reshape(1, -1) for r in rows[j]]) for j in range(n)]
                mine = outs[-1] if n == block else w.flush()
            msg = _multiarray(w, t_s, rows)
            _assert_wire_equal(mine, serialize(msg), w.padding)
            assert deserialize(mine, Float64MultiArray) == msg
            # the reader gives every sample back, from the bytes and from the message
            for got in (wire.read_multiarray(mine), wire.read_multiarray(msg)):
                assert _same_floats([t for t, _ in got], t_s)
                for (_, have), want in zip(got, rows, strict=True):
                    for i, q in enumerate(quantities):
                        assert _same_floats(have[q], want[i])


# ----------------------------------------------------------------------------- the node writers
def test_block_writers_send_every_sample_in_order() -> None:
    """Blocks (ros.block_steps): a partly filled block goes out on flush, and the
    readers give every sample back."""
    from isp_ros_common.convert import TRUTH_LAYOUT

    rng = _rng(11)
    names = ("elevation_joint", "azimuth_joint")
    block, n = 4, 10  # 4 + 4 + a flushed 2
    dt_ns = 1_000_000
    w = wire.MultiArrayWriter(TRUTH_LAYOUT, names, block)
    sent = [(k * 1e-3, [rng.standard_normal((1, 2)) for _ in TRUTH_LAYOUT]) for k in range(n)]
    outs = [w.add(t_s, rows) for t_s, rows in sent] + [w.flush()]
    assert [m is not None for m in outs] == [k % block == block - 1 for k in range(n)] + [True]
    assert w.flush() is None
    got = []
    for raw in (m for m in outs if m is not None):
        got += wire.read_multiarray(raw)
    assert [t for t, _ in got] == [t for t, _ in sent]
    for (_, rows), (_, want) in zip(got, sent, strict=True):
        for i, q in enumerate(TRUTH_LAYOUT):
            assert _same_floats(rows[q], want[i].reshape(-1))

    ref = wire.ReferenceWriter(names, block)
    t0 = 123 * dt_ns
    samples = [(t0 + k * dt_ns, *(rng.standard_normal(2) for _ in range(3))) for k in range(n)]
    raws = [ref.add(*smp) for smp in samples] + [ref.flush()]
    got_ref = []
    for raw in (r for r in raws if r is not None):
        got_ref += wire.reference_samples(wire.read_joint_trajectory(raw), names) or []
    assert [g[0] for g in got_ref] == [smp[0] for smp in samples]
    for g, smp in zip(got_ref, samples, strict=True):
        for have, want in zip(g[1:], smp[1:], strict=True):
            assert _same_floats(have.reshape(-1), want)
    # the wrong joint names or a non-finite point: the whole message is refused
    d = wire.read_joint_trajectory(next(r for r in raws if r is not None))
    assert wire.reference_samples(d, names[::-1]) is None
    bad = wire.ReferenceWriter(names).fill(t0, np.array([np.nan, 0.0]), *samples[0][2:])
    assert wire.reference_samples(wire.read_joint_trajectory(bad), names) is None


def test_multiarray_reader_refuses_a_layout_that_does_not_fit() -> None:
    from isp_ros_common.convert import TRUTH_LAYOUT

    names = ("elevation_joint", "azimuth_joint")
    w = wire.MultiArrayWriter(TRUTH_LAYOUT, names)
    msg = deserialize(w.fill(0.0, [np.zeros((1, 2)) for _ in TRUTH_LAYOUT]), Float64MultiArray)
    msg.data = list(msg.data)[:-1]
    with pytest.raises(ValueError, match="does not fit"):
        wire.read_multiarray(msg)
    with pytest.raises(wire.CdrError, match="does not fit"):
        wire.read_multiarray(serialize(msg))


# ----------------------------------------------------------------------------- bad input
def test_readers_refuse_malformed_payloads() -> None:
    good = serialize(Imu())
    with pytest.raises(wire.CdrError, match="little-endian"):
        wire.read_imu(b"\x00\x00\x00\x00" + good[4:])  # big-endian header
    with pytest.raises(wire.CdrError, match="truncated"):
        wire.read_imu(good[:100])
    with pytest.raises(wire.CdrError):
        wire.read_clock(b"")
    js = JointState()
    js.name = ["a", "b"]
    raw = bytearray(serialize(js))
    struct.pack_into("<I", raw, 4 + 16, 10**6)  # absurd name count (after the frame id)
    with pytest.raises(wire.CdrError, match="does not fit"):
        wire.read_joint_state(bytes(raw))
    with pytest.raises(ValueError, match="unknown JointState field"):
        wire.JointStateWriter(["a"], "torque")
    with pytest.raises(ValueError, match="must be >= 1"):
        wire.ReferenceWriter(["a"], 0)
    with pytest.raises(ValueError, match="NUL"):
        wire.JointStateWriter(["a\x00b"], "effort")


# ----------------------------------------------------------------------------- fast path
def _unread_bytes(raw: bytes, msg: object) -> list[int]:
    """Offsets of the bytes rclpy's own deserializer ignores in ``raw`` (padding, the
    encapsulation options, slack at the end): flipping one leaves the message equal."""
    free = []
    for i in range(len(raw)):
        b = bytearray(raw)
        b[i] ^= 0xFF
        try:
            same = deserialize(bytes(b), type(msg)) == msg
        except Exception:  # any refusal means the byte is read
            same = False
        if same:
            free.append(i)
    return free


def _scribble(raw: bytes, free: list[int], rng: np.random.Generator) -> bytes:
    """``raw`` with random values in the bytes at ``free`` (as Fast CDR leaves stale
    buffer bytes in its padding)."""
    b = bytearray(raw)
    for i in free:
        b[i] = int(rng.integers(1, 256))
    return bytes(b)


def test_readers_reuse_a_layout_only_where_every_other_byte_matches() -> None:
    """The readers' fast path (a message of a parsed one's length, equal to it apart from
    its numbers) reads what the full parse reads, whatever the bytes no reader reads
    hold (padding: Fast CDR does not clear it; CI, 2026-12-18, the fast path missed on a
    JointState whose padding changed); a change of any other byte (another name of the
    same length, a broken string) takes the full parse, with its errors."""
    rng = _rng(11)
    for _ in range(40):
        names = [_text(rng, 9) + "j" for _ in range(int(rng.integers(1, 4)))]
        frame = _text(rng)
        seen = []
        for rep in range(3):  # the first parse records the layout, the others reuse it
            js = JointState(name=names, effort=_floats(rng, len(names)))
            js.position = _floats(rng, len(names))
            js.header.frame_id = frame
            t_ns = _stamp_ns(rng)
            _set_stamp(js.header.stamp, t_ns)
            raw_js = serialize(js)
            if rep == 0:
                free_js = _unread_bytes(raw_js, js)
                assert free_js, "a JointState with strings has padding"
            else:
                raw_js = _scribble(raw_js, free_js, rng)
            # from the second on, the fast path answers (white box: the layout cache)
            assert (wire._JOINT_STATE_LAYOUTS.get(raw_js) is not None) == (rep > 0)
            d = wire.read_joint_state(raw_js)
            assert d.stamp_ns == t_ns and list(d.name) == names and d.frame_id == frame
            assert _same_floats(d.effort, js.effort) and _same_floats(d.position, js.position)
            seen.append(d)
        # the same length, another name: not the cached names
        other = JointState(name=[("x" if n[0] != "x" else "y") + n[1:] for n in names])
        other.effort = list(js.effort)
        other.position = list(js.position)
        other.header.frame_id = frame
        d = wire.read_joint_state(serialize(other))
        assert list(d.name) == list(other.name) != names
        # the same length with a string no longer NUL-terminated: refused as before
        raw = bytearray(serialize(js))
        name_end = 4 + 8 + 4 + len(frame) + 1
        name_end += -(name_end - 4) % 4 + 4 + 4 + len(names[0])  # count, length, bytes
        raw[name_end] = ord("z")  # the first name's NUL
        with pytest.raises(wire.CdrError, match="NUL"):
            wire.read_joint_state(bytes(raw))
        # Imu and JointTrajectory: numbers changed, layout kept
        for rep in range(3):
            imu = Imu()
            imu.header.frame_id = frame
            av = imu.angular_velocity
            av.x, av.y, av.z = _floats(rng, 3)
            t_ns = _stamp_ns(rng)
            _set_stamp(imu.header.stamp, t_ns)
            raw_imu = serialize(imu)
            if rep == 0:
                free_imu = _unread_bytes(raw_imu, imu)
            else:
                raw_imu = _scribble(raw_imu, free_imu, rng)
                assert wire._IMU_LAYOUTS.get(raw_imu) is not None
            di = wire.read_imu(raw_imu)
            assert di.stamp_ns == t_ns and di.frame_id == frame
            assert _same_floats(di.angular_velocity, [av.x, av.y, av.z])
            tr = JointTrajectory(joint_names=names)
            tr.header.frame_id = frame
            t_ns = _stamp_ns(rng)
            _set_stamp(tr.header.stamp, t_ns)
            tr.points = [
                JointTrajectoryPoint(
                    positions=_floats(rng, len(names)),
                    velocities=_floats(rng, len(names)),
                    accelerations=[],
                    time_from_start=_duration(int(rng.integers(0, 10**9)) * j),
                )
                for j in range(4)
            ]
            raw_tr = serialize(tr)
            if rep == 0:
                free_tr = _unread_bytes(raw_tr, tr)
            else:
                raw_tr = _scribble(raw_tr, free_tr, rng)
                assert wire._TRAJECTORY_LAYOUTS.get(raw_tr) is not None
            dt = wire.read_joint_trajectory(raw_tr)
            assert dt.stamp_ns == t_ns and list(dt.joint_names) == names
            for dp, mp in zip(dt.points, tr.points, strict=True):
                assert _same_floats(dp.positions, mp.positions)
                assert _same_floats(dp.velocities, mp.velocities)
                assert dp.accelerations == () and dp.effort == ()
                tfs = mp.time_from_start
                assert dp.time_from_start_ns == tfs.sec * 1_000_000_000 + tfs.nanosec
