"""isp_ros_common.cdr against rclpy's own serialisation (no processes, fast).

Each encoder's bytes must equal ``rclpy.serialization.serialize_message`` of the
equivalent message on every byte except alignment padding (rmw leaves padding
uninitialised and sizes its buffer from an upper estimate, so the reference may
carry trailing slack), and must deserialise with rclpy to exactly that message.
Each decoder must invert ``serialize_message``. Random values and random string
lengths exercise every alignment case.
"""

from __future__ import annotations

import math
import string
import struct
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]

rclpy_ser = pytest.importorskip("rclpy.serialization")

from builtin_interfaces.msg import Duration  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from isp_ros_common import cdr  # noqa: E402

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
def test_clock_encoder_and_decoder() -> None:
    rng = _rng(1)
    enc = cdr.ClockEncoder()
    for _ in range(CASES):
        t_ns = _stamp_ns(rng)
        msg = Clock()
        _set_stamp(msg.clock, t_ns)
        ref = serialize(msg)
        mine = enc.encode(t_ns)
        _assert_wire_equal(mine, ref, enc.padding)
        assert deserialize(mine, Clock) == msg
        assert cdr.decode_clock(ref) == t_ns


# ----------------------------------------------------------------------------- Imu
def _imu_case(rng: np.random.Generator) -> tuple[Imu, dict[str, object]]:
    frame = _text(rng)
    covs = [_floats(rng, 9) for _ in range(3)]
    q0 = _floats(rng, 4)
    msg = Imu()
    msg.header.frame_id = frame
    msg.orientation_covariance = covs[0]
    msg.angular_velocity_covariance = covs[1]
    msg.linear_acceleration_covariance = covs[2]
    o = msg.orientation
    o.x, o.y, o.z, o.w = q0
    return msg, {"frame_id": frame, "covs": covs, "q0": q0}


def test_imu_encoder_matches_rclpy() -> None:
    rng = _rng(2)
    for _ in range(CASES):
        msg, c = _imu_case(rng)
        covs = c["covs"]
        enc = cdr.ImuEncoder(c["frame_id"], covs[0], covs[1], covs[2], c["q0"])  # type: ignore[index, arg-type]
        for _ in range(3):  # refilling the same buffer
            t_ns = _stamp_ns(rng)
            q, w, a = _floats(rng, 4), _floats(rng, 3), _floats(rng, 3)
            _set_stamp(msg.header.stamp, t_ns)
            o, av, la = msg.orientation, msg.angular_velocity, msg.linear_acceleration
            o.x, o.y, o.z, o.w = q
            av.x, av.y, av.z = w
            la.x, la.y, la.z = a
            mine = enc.encode(t_ns, q, w, a)
            _assert_wire_equal(mine, serialize(msg), enc.padding)
            assert deserialize(mine, Imu) == msg
            # gyro path: only stamp and rate change
            t_ns = _stamp_ns(rng)
            w = _floats(rng, 3)
            _set_stamp(msg.header.stamp, t_ns)
            av.x, av.y, av.z = w
            mine = enc.encode_angular_velocity(t_ns, *w)
            _assert_wire_equal(mine, serialize(msg), enc.padding)
            assert deserialize(mine, Imu) == msg


def test_imu_decoder_inverts_rclpy() -> None:
    rng = _rng(3)
    for _ in range(CASES):
        msg, _ = _imu_case(rng)
        t_ns = _stamp_ns(rng)
        _set_stamp(msg.header.stamp, t_ns)
        av, la = msg.angular_velocity, msg.linear_acceleration
        av.x, av.y, av.z = _floats(rng, 3)
        la.x, la.y, la.z = _floats(rng, 3)
        d = cdr.decode_imu(serialize(msg))
        assert d.stamp_ns == t_ns and d.frame_id == msg.header.frame_id
        o = msg.orientation
        assert _same_floats(d.orientation, [o.x, o.y, o.z, o.w])
        assert _same_floats(d.angular_velocity, [av.x, av.y, av.z])
        assert _same_floats(d.linear_acceleration, [la.x, la.y, la.z])
        assert _same_floats(d.orientation_covariance, msg.orientation_covariance)
        assert _same_floats(d.angular_velocity_covariance, msg.angular_velocity_covariance)
        assert _same_floats(d.linear_acceleration_covariance, msg.linear_acceleration_covariance)
        assert cdr.header_stamp_ns(serialize(msg)) == t_ns


# ----------------------------------------------------------------------------- JointState
@pytest.mark.parametrize("field", ["position", "velocity", "effort"])
def test_joint_state_encoder_matches_rclpy(field: str) -> None:
    rng = _rng(4 + len(field))
    for _ in range(CASES):
        names = [_text(rng, 19) for _ in range(int(rng.integers(0, 5)))]
        frame = _text(rng)
        enc = cdr.JointStateEncoder(names, field, frame)
        msg = JointState()
        msg.header.frame_id = frame
        msg.name = names
        for _ in range(2):
            t_ns = _stamp_ns(rng)
            values = _floats(rng, len(names))
            _set_stamp(msg.header.stamp, t_ns)
            setattr(msg, field, values)
            arg = np.asarray(values) if rng.random() < 0.5 else values
            mine = enc.encode(t_ns, arg)
            _assert_wire_equal(mine, serialize(msg), enc.padding)
            assert deserialize(mine, JointState) == msg


def test_joint_state_decoder_inverts_rclpy() -> None:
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
        d = cdr.decode_joint_state(serialize(msg))
        assert d.stamp_ns == t_ns and d.frame_id == msg.header.frame_id
        assert list(d.name) == list(msg.name)
        for f in ("position", "velocity", "effort"):
            assert _same_floats(getattr(d, f), getattr(msg, f)), f


# ----------------------------------------------------------------------------- JointTrajectory
def test_joint_trajectory_encoder_matches_rclpy() -> None:
    rng = _rng(6)
    for _ in range(CASES):
        names = [_text(rng, 19) for _ in range(int(rng.integers(0, 4)))]
        frame = _text(rng)
        enc = cdr.JointTrajectoryEncoder(names, frame)
        n = len(names)
        msg = JointTrajectory()
        msg.header.frame_id = frame
        msg.joint_names = names
        for _ in range(2):
            t_ns = _stamp_ns(rng)
            p, v, a = _floats(rng, n), _floats(rng, n), _floats(rng, n)
            _set_stamp(msg.header.stamp, t_ns)
            msg.points = [
                JointTrajectoryPoint(
                    positions=p,
                    velocities=v,
                    accelerations=a,
                    time_from_start=Duration(sec=0, nanosec=0),
                )
            ]
            mine = enc.encode(t_ns, p, v, a)
            _assert_wire_equal(mine, serialize(msg), enc.padding)
            assert deserialize(mine, JointTrajectory) == msg


def test_joint_trajectory_decoder_inverts_rclpy() -> None:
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
        d = cdr.decode_joint_trajectory(serialize(msg))
        assert d.stamp_ns == t_ns and d.frame_id == msg.header.frame_id
        assert list(d.joint_names) == list(msg.joint_names)
        assert len(d.points) == len(points)
        for dp, mp in zip(d.points, points, strict=True):
            for f in ("positions", "velocities", "accelerations", "effort"):
                assert _same_floats(getattr(dp, f), getattr(mp, f)), f
            tfs = mp.time_from_start
            assert dp.time_from_start_ns == tfs.sec * 1_000_000_000 + tfs.nanosec


# ----------------------------------------------------------------------------- Float64MultiArray
def _dims(rng: np.random.Generator) -> list[tuple[str, int, int]]:
    return [
        (_text(rng, 40), int(rng.integers(0, 2**32)), int(rng.integers(0, 2**32)))
        for _ in range(int(rng.integers(0, 4)))
    ]


def _multiarray(dims: list[tuple[str, int, int]], offset: int, data: list[float]) -> object:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in dims]
    msg.layout.data_offset = offset
    msg.data = data
    return msg


def test_multiarray_encoder_matches_rclpy() -> None:
    rng = _rng(8)
    for _ in range(CASES):
        dims = _dims(rng)
        offset = int(rng.integers(0, 2**32))
        n = int(rng.integers(0, 30))
        enc = cdr.MultiArrayEncoder(dims, offset, n)
        for _ in range(2):
            data = _floats(rng, n)
            msg = _multiarray(dims, offset, data)
            if rng.random() < 0.5:
                mine = enc.encode(np.asarray(data))
            else:
                enc.data[:] = data  # fill the view, then encode
                mine = enc.encode()
            _assert_wire_equal(mine, serialize(msg), enc.padding)
            assert deserialize(mine, Float64MultiArray) == msg


def test_multiarray_decoder_inverts_rclpy() -> None:
    rng = _rng(9)
    for _ in range(CASES):
        dims = _dims(rng)
        offset = int(rng.integers(0, 2**32))
        data = _floats(rng, int(rng.integers(0, 30)))
        d = cdr.decode_float64_multiarray(serialize(_multiarray(dims, offset, data)))
        assert list(d.dims) == dims and d.data_offset == offset
        assert _same_floats(d.data, data)


# ----------------------------------------------------------------------------- the node writers
def test_isp_writers_match_the_message_writers() -> None:
    """wire's fast writers send the bytes of convert's message writers (the contract)."""
    from isp_ros_common import convert, wire

    rng = _rng(10)
    names = ("elevation_joint", "azimuth_joint")
    pairs = [
        (convert.GyroWriter([1e-6, 2e-6, 3e-6]), wire.gyro_writer([1e-6, 2e-6, 3e-6], fast=True)),
        (
            convert.JointStateWriter(names, "effort"),
            wire.joint_state_writer(names, "effort", fast=True),
        ),
        (
            convert.JointStateWriter(names, "position"),
            wire.joint_state_writer(names, "position", fast=True),
        ),
        (convert.ClockWriter(), wire.clock_writer(fast=True)),
        (convert.BaseImuWriter(), wire.base_imu_writer(fast=True)),
        (convert.ReferenceWriter(names), wire.reference_writer(names, fast=True)),
        (
            convert.MultiArrayWriter(convert.TRUTH_LAYOUT, names),
            wire.multiarray_writer(convert.TRUTH_LAYOUT, names, fast=True),
        ),
    ]
    from isp_core.disturbances import BaseSample

    for _ in range(40):
        t_ns = _stamp_ns(rng) // 1_000_000 * 1_000_000
        base = BaseSample(
            t_ns * 1e-9,
            rng.standard_normal((1, 4)),
            rng.standard_normal((1, 3)),
            rng.standard_normal((1, 3)),
        )
        rows = [rng.standard_normal((1, 2)) for _ in convert.TRUTH_LAYOUT]
        args = {
            "GyroWriter": (t_ns, rng.standard_normal((1, 3))),
            "JointStateWriter": (t_ns, rng.standard_normal((1, 2))),
            "ClockWriter": (t_ns,),
            "BaseImuWriter": (t_ns, base),
            "ReferenceWriter": (t_ns, *(rng.standard_normal(2) for _ in range(3))),
            "MultiArrayWriter": (t_ns * 1e-9, rows),
        }
        for slow, fast in pairs:
            a = args[type(slow).__name__]
            msg = slow.fill(*a)
            raw = fast.fill(*a)
            assert isinstance(raw, bytes)
            assert deserialize(raw, type(msg)) == msg, type(slow).__name__
            # and wire's readers give the same values from either form
            _check_readers(msg, raw)


def _check_readers(msg: object, raw: bytes) -> None:
    from isp_ros_common import wire

    if isinstance(msg, Imu):
        a, b = wire.read_imu(msg), wire.read_imu(raw)
        assert a == b
    elif isinstance(msg, JointState):
        assert wire.read_joint_state(msg) == wire.read_joint_state(raw)
    elif isinstance(msg, JointTrajectory):
        assert wire.read_joint_trajectory(msg) == wire.read_joint_trajectory(raw)
    elif isinstance(msg, Float64MultiArray):
        a, b = wire.read_multiarray(msg), wire.read_multiarray(raw)
        assert len(a) == len(b)
        for (ta, ra), (tb, rb) in zip(a, b, strict=True):
            assert ta == tb and ra.keys() == rb.keys()
            assert all(_same_floats(ra[k], rb[k]) for k in ra)
    elif isinstance(msg, Clock):
        assert wire.read_clock(msg) == wire.read_clock(raw)


def test_block_writers_match_and_read_back_in_order() -> None:
    """Blocks (ros.block_steps): fast and message writers agree sample for sample, a
    partly filled block goes out on flush, and the readers give every sample back."""
    from isp_ros_common import convert, wire

    rng = _rng(11)
    names = ("elevation_joint", "azimuth_joint")
    block, n = 4, 10  # 4 + 4 + a flushed 2
    dt_ns = 1_000_000
    for fast_w, slow_w in (
        (wire.multiarray_writer(convert.TRUTH_LAYOUT, names, block, fast=True),
         wire.multiarray_writer(convert.TRUTH_LAYOUT, names, block, fast=False)),
    ):  # fmt: skip
        sent = [
            (k * 1e-3, [rng.standard_normal((1, 2)) for _ in convert.TRUTH_LAYOUT])
            for k in range(n)
        ]
        out_fast, out_slow = [], []
        for t_s, rows in sent:
            out_fast.append(fast_w.add(t_s, rows))
            out_slow.append(slow_w.add(t_s, rows))
        out_fast.append(fast_w.flush())
        out_slow.append(slow_w.flush())
        assert [m is None for m in out_fast] == [m is None for m in out_slow]
        raws = [m for m in out_fast if m is not None]
        msgs = [m for m in out_slow if m is not None]
        assert len(raws) == 3 and fast_w.flush() is None
        got = []
        for raw, msg in zip(raws, msgs, strict=True):
            assert deserialize(raw, Float64MultiArray) == msg
            _check_readers(msg, raw)
            got += wire.read_multiarray(raw)
        assert [t for t, _ in got] == [t for t, _ in sent]
        for (_, rows), (_, want) in zip(got, sent, strict=True):
            for i, q in enumerate(convert.TRUTH_LAYOUT):
                assert _same_floats(rows[q], want[i].reshape(-1))

    fast_r = wire.reference_writer(names, block, fast=True)
    slow_r = wire.reference_writer(names, block, fast=False)
    t0 = 123 * dt_ns
    samples = [(t0 + k * dt_ns, *(rng.standard_normal(2) for _ in range(3))) for k in range(n)]
    raws, msgs = [], []
    for smp in samples:
        raws.append(fast_r.add(*smp))
        msgs.append(slow_r.add(*smp))
    raws.append(fast_r.flush())
    msgs.append(slow_r.flush())
    got_ref = []
    for raw, msg in zip(raws, msgs, strict=True):
        assert (raw is None) == (msg is None)
        if raw is None:
            continue
        assert deserialize(raw, JointTrajectory) == msg
        d = wire.read_joint_trajectory(raw)
        assert d == wire.read_joint_trajectory(msg)
        got_ref += wire.reference_samples(d, names) or []
    assert [g[0] for g in got_ref] == [smp[0] for smp in samples]
    for g, smp in zip(got_ref, samples, strict=True):
        for have, want in zip(g[1:], smp[1:], strict=True):
            assert _same_floats(have.reshape(-1), want)
    # the wrong joint names or a non-finite point: the whole message is refused
    d = wire.read_joint_trajectory(next(r for r in raws if r is not None))
    assert wire.reference_samples(d, names[::-1]) is None
    bad = wire.reference_writer(names, fast=True).fill(t0, np.array([np.nan, 0.0]), *samples[0][2:])
    assert wire.reference_samples(wire.read_joint_trajectory(bad), names) is None


def test_multiarray_reader_refuses_a_layout_that_does_not_fit() -> None:
    from isp_ros_common import convert, wire

    names = ("elevation_joint", "azimuth_joint")
    w = wire.multiarray_writer(convert.TRUTH_LAYOUT, names, fast=False)
    msg = w.fill(0.0, [np.zeros((1, 2)) for _ in convert.TRUTH_LAYOUT])
    msg.data = list(msg.data)[:-1]
    with pytest.raises(ValueError, match="does not fit"):
        wire.read_multiarray(msg)
    with pytest.raises(cdr.CdrError, match="does not fit"):
        wire.read_multiarray(serialize(msg))


# ----------------------------------------------------------------------------- bad input
def test_decoders_refuse_malformed_payloads() -> None:
    good = serialize(Imu())
    with pytest.raises(cdr.CdrError, match="little-endian"):
        cdr.decode_imu(b"\x00\x00\x00\x00" + good[4:])  # big-endian header
    with pytest.raises(cdr.CdrError, match="truncated"):
        cdr.decode_imu(good[:100])
    with pytest.raises(cdr.CdrError):
        cdr.decode_clock(b"")
    js = JointState()
    js.name = ["a", "b"]
    raw = bytearray(serialize(js))
    struct.pack_into("<I", raw, 4 + 16, 10**6)  # absurd name count (after the frame id)
    with pytest.raises(cdr.CdrError, match="does not fit"):
        cdr.decode_joint_state(bytes(raw))
    with pytest.raises(ValueError, match="9 values"):
        cdr.ImuEncoder("f", orientation_covariance=(0.0,) * 8)
    with pytest.raises(ValueError, match="unknown JointState field"):
        cdr.JointStateEncoder(["a"], "torque")
