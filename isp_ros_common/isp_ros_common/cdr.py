"""Hand-written CDR codecs of the per-step ISP messages (no rclpy message objects).

rclpy spends ~100 us building / converting a sensor_msgs/Imu (its covariance
arrays) and as much again in (de)serialisation; the graph moves ~9 messages per
control step. These codecs produce and read the bytes rmw_fastrtps puts on the
wire (plain CDR, XCDR1, little endian, encapsulation header ``00 01 00 00``) with
precompiled :class:`struct.Struct` objects and a preallocated buffer per writer:
publish the bytes (``Publisher.publish(bytes)``) and subscribe with ``raw=True``.
The wire format, QoS and contents are exactly those of the standard messages,
so any standard publisher or subscriber interoperates.

CDR rules used (OMG CDR 1.0, as Fast-CDR writes them): primitives are aligned to
their size, counted from the first byte after the 4-byte encapsulation header;
a string is ``uint32 length`` (including the terminating NUL), the bytes and the
NUL; a sequence is ``uint32 count`` then its elements (a double sequence aligns
to 8 only when it has elements). Padding bytes are written as zeros (rmw leaves
them uninitialised, readers ignore them).

Writers are built for one fixed layout (frame id, joint names, lengths) and
refill only the varying fields per call; readers decode a whole message into a
small NamedTuple (:class:`ImuData`, :class:`JointStateData`, ...). A malformed
payload raises :class:`CdrError` (a ValueError) naming what is wrong.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ENCAPSULATION_LE",
    "CdrError",
    "CdrWriter",
    "ClockEncoder",
    "ImuData",
    "ImuEncoder",
    "JointStateData",
    "JointStateEncoder",
    "JointTrajectoryData",
    "JointTrajectoryEncoder",
    "MultiArrayData",
    "MultiArrayEncoder",
    "TrajectoryPointData",
    "decode_clock",
    "decode_float64_multiarray",
    "decode_imu",
    "decode_joint_state",
    "decode_joint_trajectory",
    "header_stamp_ns",
]

#: Encapsulation header of little-endian plain CDR (what rmw_fastrtps writes).
ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_HDR = len(ENCAPSULATION_LE)
_NS = 1_000_000_000

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time (sec int32, nanosec uint32)
_D3 = struct.Struct("<3d")
_D4 = struct.Struct("<4d")
_D37 = struct.Struct("<37d")  # the doubles of sensor_msgs/Imu, orientation .. covariance
_DIM_TAIL = struct.Struct("<II")  # MultiArrayDimension size, stride


class CdrError(ValueError):
    """A payload that is not the expected little-endian CDR message."""


def _split_ns(t_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(t_ns), _NS)
    return sec, nsec


# ----------------------------------------------------------------------------- writing
class CdrWriter:
    """Appends CDR fields to a buffer; used to build the writers' templates.

    Every ``put_*`` returns the buffer offset of the field's first byte (of its
    first element for sequences), so a writer can later overwrite it in place.
    ``padding`` lists the (offset, length) of the alignment gaps (zero bytes).
    """

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION_LE)
        self.padding: list[tuple[int, int]] = []

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - _HDR) % n
        if pad:
            self.padding.append((len(self.buf), pad))
            self.buf += bytes(pad)

    def put_u32(self, value: int) -> int:
        self.align(4)
        off = len(self.buf)
        self.buf += _U32.pack(value)
        return off

    def put_stamp(self, t_ns: int) -> int:
        self.align(4)
        off = len(self.buf)
        self.buf += _STAMP.pack(*_split_ns(t_ns))
        return off

    def put_f64s(self, values: Sequence[float]) -> int:
        """A fixed-size double array (no count); returns its offset."""
        self.align(8)
        off = len(self.buf)
        self.buf += struct.pack(f"<{len(values)}d", *values)
        return off

    def put_string(self, text: str) -> int:
        raw = text.encode("utf-8")
        if b"\x00" in raw:
            raise ValueError(f"a CDR string cannot hold NUL: {text!r}")
        off = self.put_u32(len(raw) + 1)
        self.buf += raw + b"\x00"
        return off

    def put_strings(self, texts: Sequence[str]) -> int:
        off = self.put_u32(len(texts))
        for text in texts:
            self.put_string(text)
        return off

    def put_f64_seq(self, values: Sequence[float]) -> int:
        """A double sequence; returns the offset of its first element (or the end)."""
        self.put_u32(len(values))
        if not len(values):
            return len(self.buf)
        return self.put_f64s(values)


class ClockEncoder:
    """rosgraph_msgs/Clock."""

    def __init__(self) -> None:
        w = CdrWriter()
        self._stamp_off = w.put_stamp(0)
        self.buf = w.buf
        self.padding = w.padding

    def encode(self, t_ns: int) -> bytes:
        _STAMP.pack_into(self.buf, self._stamp_off, *_split_ns(t_ns))
        return bytes(self.buf)


class ImuEncoder:
    """sensor_msgs/Imu with a fixed frame id and covariances.

    Parameters
    ----------
    frame_id : str
    orientation_covariance, angular_velocity_covariance, linear_acceleration_covariance :
        sequence of 9 float
        Constant for the writer's life (row-major 3x3).
    orientation : sequence of 4 float
        Initial orientation (x, y, z, w); the message default is (0, 0, 0, 1).
    """

    def __init__(
        self,
        frame_id: str,
        orientation_covariance: Sequence[float] = (0.0,) * 9,
        angular_velocity_covariance: Sequence[float] = (0.0,) * 9,
        linear_acceleration_covariance: Sequence[float] = (0.0,) * 9,
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        for name, cov in (
            ("orientation_covariance", orientation_covariance),
            ("angular_velocity_covariance", angular_velocity_covariance),
            ("linear_acceleration_covariance", linear_acceleration_covariance),
        ):
            if len(cov) != 9:
                raise ValueError(f"{name} needs 9 values, got {len(cov)}")
        if len(orientation) != 4:
            raise ValueError(f"orientation needs 4 values, got {len(orientation)}")
        w = CdrWriter()
        self._stamp_off = w.put_stamp(0)
        w.put_string(frame_id)
        self._q_off = w.put_f64s(orientation)
        w.put_f64s(orientation_covariance)
        self._w_off = w.put_f64s((0.0, 0.0, 0.0))
        w.put_f64s(angular_velocity_covariance)
        self._a_off = w.put_f64s((0.0, 0.0, 0.0))
        w.put_f64s(linear_acceleration_covariance)
        self.buf = w.buf
        self.padding = w.padding

    def encode(
        self,
        t_ns: int,
        orientation_xyzw: Sequence[float],
        angular_velocity: Sequence[float],
        linear_acceleration: Sequence[float],
    ) -> bytes:
        """Stamp, orientation (4), angular velocity (3), linear acceleration (3)."""
        buf = self.buf
        _STAMP.pack_into(buf, self._stamp_off, *_split_ns(t_ns))
        _D4.pack_into(buf, self._q_off, *orientation_xyzw)
        _D3.pack_into(buf, self._w_off, *angular_velocity)
        _D3.pack_into(buf, self._a_off, *linear_acceleration)
        return bytes(buf)

    def encode_angular_velocity(self, t_ns: int, wx: float, wy: float, wz: float) -> bytes:
        """Stamp and angular velocity only (a gyro); the other fields keep their values."""
        buf = self.buf
        _STAMP.pack_into(buf, self._stamp_off, *_split_ns(t_ns))
        _D3.pack_into(buf, self._w_off, wx, wy, wz)
        return bytes(buf)


class JointStateEncoder:
    """sensor_msgs/JointState with fixed names and one of position/velocity/effort filled.

    The filled field has ``len(names)`` values, the other two are empty.
    """

    def __init__(self, names: Sequence[str], field: str, frame_id: str = "") -> None:
        if field not in ("position", "velocity", "effort"):
            raise ValueError(f"unknown JointState field {field!r}")
        n = len(names)
        w = CdrWriter()
        self._stamp_off = w.put_stamp(0)
        w.put_string(frame_id)
        w.put_strings(names)
        self._off = 0
        for f in ("position", "velocity", "effort"):
            off = w.put_f64_seq((0.0,) * n if f == field else ())
            if f == field:
                self._off = off
        self._vals = struct.Struct(f"<{n}d")
        self.n = n
        self.buf = w.buf
        self.padding = w.padding

    def encode(self, t_ns: int, values: Sequence[float]) -> bytes:
        """``values``: ``len(names)`` floats (a 1-D float64 array or a sequence)."""
        buf = self.buf
        _STAMP.pack_into(buf, self._stamp_off, *_split_ns(t_ns))
        self._vals.pack_into(buf, self._off, *values)
        return bytes(buf)


class JointTrajectoryEncoder:
    """trajectory_msgs/JointTrajectory with ``n_points`` points: positions, velocities, accels.

    ``effort`` is empty, as the ISP reference carries; point ``i``'s ``time_from_start``
    is its offset from the header stamp.
    """

    def __init__(self, joint_names: Sequence[str], frame_id: str = "", n_points: int = 1) -> None:
        if n_points < 1:
            raise ValueError(f"n_points = {n_points} must be >= 1")
        n = len(joint_names)
        w = CdrWriter()
        self._stamp_off = w.put_stamp(0)
        w.put_string(frame_id)
        w.put_strings(joint_names)
        w.put_u32(n_points)
        zeros = (0.0,) * n
        self._offs: list[tuple[int, int, int, int]] = []
        for _ in range(n_points):
            p, v, a = w.put_f64_seq(zeros), w.put_f64_seq(zeros), w.put_f64_seq(zeros)
            w.put_f64_seq(())  # effort
            # time_from_start (builtin_interfaces/Duration: int32, uint32)
            self._offs.append((p, v, a, w.put_stamp(0)))
        self._vals = struct.Struct(f"<{n}d")
        self.n = n
        self.n_points = n_points
        self.buf = w.buf
        self.padding = w.padding

    def encode(
        self,
        t_ns: int,
        positions: Sequence[float],
        velocities: Sequence[float],
        accelerations: Sequence[float],
    ) -> bytes:
        """One point (``n_points == 1``), ``time_from_start`` zero."""
        return self.encode_points(t_ns, [(0, positions, velocities, accelerations)])

    def encode_points(
        self,
        t_ns: int,
        points: Sequence[tuple[int, Sequence[float], Sequence[float], Sequence[float]]],
    ) -> bytes:
        """``points``: ``n_points`` of (time from ``t_ns`` [ns], positions, velocities, accels)."""
        if len(points) != self.n_points:
            raise ValueError(f"{len(points)} points for an encoder of {self.n_points}")
        buf = self.buf
        _STAMP.pack_into(buf, self._stamp_off, *_split_ns(t_ns))
        pack = self._vals.pack_into
        for (p, v, a, d), (dt_ns, pos, vel, acc) in zip(self._offs, points, strict=True):
            pack(buf, p, *pos)
            pack(buf, v, *vel)
            pack(buf, a, *acc)
            _STAMP.pack_into(buf, d, *_split_ns(dt_ns))
        return bytes(buf)


class MultiArrayEncoder:
    """std_msgs/Float64MultiArray with a fixed layout and data length.

    ``data`` is a writable float64 view into the message buffer: fill it, then
    call :meth:`encode` (or pass the values to it).
    """

    def __init__(self, dims: Sequence[tuple[str, int, int]], data_offset: int, n_data: int) -> None:
        w = CdrWriter()
        w.put_u32(len(dims))
        for label, size, stride in dims:
            w.put_string(label)
            w.put_u32(size)
            w.put_u32(stride)
        w.put_u32(data_offset)
        off = w.put_f64_seq((0.0,) * n_data)
        self.buf = w.buf
        self.padding = w.padding
        self.n = n_data
        self.data: NDArray[np.float64] = np.frombuffer(
            self.buf, dtype="<f8", count=n_data, offset=off
        )

    def encode(self, values: Sequence[float] | NDArray[np.float64] | None = None) -> bytes:
        if values is not None:
            self.data[:] = values
        return bytes(self.buf)


# ----------------------------------------------------------------------------- reading
class ImuData(NamedTuple):
    """A decoded sensor_msgs/Imu (stamp in integer ns, vectors as float tuples)."""

    stamp_ns: int
    frame_id: str
    orientation: tuple[float, float, float, float]  # x, y, z, w
    orientation_covariance: tuple[float, ...]
    angular_velocity: tuple[float, float, float]
    angular_velocity_covariance: tuple[float, ...]
    linear_acceleration: tuple[float, float, float]
    linear_acceleration_covariance: tuple[float, ...]


class JointStateData(NamedTuple):
    """A decoded sensor_msgs/JointState (field names as in the message)."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class TrajectoryPointData(NamedTuple):
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]
    time_from_start_ns: int


class JointTrajectoryData(NamedTuple):
    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPointData, ...]


class MultiArrayData(NamedTuple):
    """A decoded std_msgs/Float64MultiArray: dims as (label, size, stride)."""

    dims: tuple[tuple[str, int, int], ...]
    data_offset: int
    data: NDArray[np.float64]


class _Reader:
    """Cursor over one CDR payload (offsets counted from after the header)."""

    __slots__ = ("buf", "pos", "what")

    def __init__(self, buf: bytes, what: str) -> None:
        if len(buf) < _HDR or buf[0] != 0 or buf[1] != 1:
            raise CdrError(
                f"{what}: not little-endian plain CDR (header {bytes(buf[:_HDR]).hex() or 'empty'})"
            )
        self.buf = buf
        self.pos = _HDR
        self.what = what

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.buf):
            raise CdrError(
                f"{self.what}: payload ends at byte {len(self.buf)}, "
                f"needs {self.pos + n} (truncated or not this message type)"
            )

    def align(self, n: int) -> None:
        self.pos += -(self.pos - _HDR) % n

    def u32(self) -> int:
        self.align(4)
        self._need(4)
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def stamp_ns(self) -> int:
        self.align(4)
        self._need(8)
        sec, nsec = _STAMP.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(sec) * _NS + int(nsec)

    def string(self) -> str:
        n = self.u32()
        self._need(n)
        raw = self.buf[self.pos : self.pos + n]
        self.pos += n
        if n and raw[-1] != 0:
            raise CdrError(f"{self.what}: string not NUL-terminated")
        try:
            return bytes(raw[:-1]).decode("utf-8") if n else ""
        except UnicodeDecodeError as exc:
            raise CdrError(f"{self.what}: string is not UTF-8 ({exc})") from exc

    def strings(self) -> tuple[str, ...]:
        n = self.u32()
        if 4 * n > len(self.buf) - self.pos:  # each string takes at least its length word
            raise CdrError(f"{self.what}: string sequence of {n} does not fit the payload")
        return tuple(self.string() for _ in range(n))

    def f64s(self, n: int) -> tuple[float, ...]:
        self.align(8)
        self._need(8 * n)
        out = struct.unpack_from(f"<{n}d", self.buf, self.pos)
        self.pos += 8 * n
        return out

    def f64_seq(self) -> tuple[float, ...]:
        n = self.u32()
        if not n:
            return ()
        return self.f64s(n)


def header_stamp_ns(buf: bytes) -> int:
    """Stamp [ns] of a message starting with std_msgs/Header (cheap: reads 8 bytes)."""
    if len(buf) < _HDR + 8 or buf[0] != 0 or buf[1] != 1:
        raise CdrError("not a little-endian CDR message with a header")
    sec, nsec = _STAMP.unpack_from(buf, _HDR)
    return int(sec) * _NS + int(nsec)


def decode_clock(buf: bytes) -> int:
    """rosgraph_msgs/Clock -> time [ns]."""
    return _Reader(buf, "rosgraph_msgs/Clock").stamp_ns()


def decode_imu(buf: bytes) -> ImuData:
    r = _Reader(buf, "sensor_msgs/Imu")
    stamp = r.stamp_ns()
    frame = r.string()
    r.align(8)
    r._need(_D37.size)
    d = _D37.unpack_from(r.buf, r.pos)
    return ImuData(
        stamp,
        frame,
        d[0:4],
        d[4:13],
        d[13:16],
        d[16:25],
        d[25:28],
        d[28:37],  # type: ignore[arg-type]
    )


def decode_joint_state(buf: bytes) -> JointStateData:
    r = _Reader(buf, "sensor_msgs/JointState")
    stamp = r.stamp_ns()
    frame = r.string()
    names = r.strings()
    return JointStateData(stamp, frame, names, r.f64_seq(), r.f64_seq(), r.f64_seq())


def decode_joint_trajectory(buf: bytes) -> JointTrajectoryData:
    r = _Reader(buf, "trajectory_msgs/JointTrajectory")
    stamp = r.stamp_ns()
    frame = r.string()
    names = r.strings()
    n_points = r.u32()
    if 16 * n_points > len(buf) - r.pos:  # 4 counts + duration at least
        raise CdrError(f"trajectory_msgs/JointTrajectory: {n_points} points do not fit")
    points = []
    for _ in range(n_points):
        p, v, a, e = r.f64_seq(), r.f64_seq(), r.f64_seq(), r.f64_seq()
        points.append(TrajectoryPointData(p, v, a, e, r.stamp_ns()))
    return JointTrajectoryData(stamp, frame, names, tuple(points))


def decode_float64_multiarray(buf: bytes) -> MultiArrayData:
    r = _Reader(buf, "std_msgs/Float64MultiArray")
    n_dims = r.u32()
    if 12 * n_dims > len(buf) - r.pos:
        raise CdrError(f"std_msgs/Float64MultiArray: {n_dims} dimensions do not fit")
    dims = []
    for _ in range(n_dims):
        label = r.string()
        r.align(4)
        r._need(8)
        size, stride = _DIM_TAIL.unpack_from(r.buf, r.pos)
        r.pos += 8
        dims.append((label, int(size), int(stride)))
    offset = r.u32()
    n = r.u32()
    if n:
        r.align(8)
        r._need(8 * n)
        data = np.frombuffer(r.buf, dtype="<f8", count=n, offset=r.pos).astype(np.float64)
    else:
        data = np.zeros(0)
    return MultiArrayData(tuple(dims), offset, data)
