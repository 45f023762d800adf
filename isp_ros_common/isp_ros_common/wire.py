"""Per-step topic I/O of the ISP nodes: CDR bytes written and read by hand, one layer.

rclpy spends tens of microseconds converting and serialising a sensor_msgs/Imu (its
covariance arrays) on ``publish`` and as much again deserialising it on ``take``; the
graph moves ~4 messages per 1 ms control step. The writers here refill a template of
the bytes rmw_fastrtps puts on the wire (plain CDR, XCDR1, little endian,
encapsulation header ``00 01 00 00``) with precompiled :class:`struct.Struct` objects,
and ``Publisher.publish(bytes)`` sends them as they are; the nodes subscribe with
``raw=True`` and the readers decode the bytes into small NamedTuples. Types, QoS and
contents are exactly those of the standard messages, so any other publisher or
subscriber interoperates (``tests/ros/test_cdr.py`` holds every writer and reader to
``rclpy.serialization``; ``bench/bench_wire.py`` measures the gain against rclpy's own
path in the same run).

CDR rules used (OMG CDR 1.0, as Fast-CDR writes them): primitives are aligned to their
size, counted from the first byte after the 4-byte encapsulation header; a string is
``uint32 length`` (including the terminating NUL), the bytes and the NUL; a sequence is
``uint32 count`` then its elements (a double sequence aligns to 8 only when it has
elements). Padding bytes are written as zeros (rmw leaves them uninitialised, readers
ignore them).

Writers are built for one fixed layout (frame id, joint names, lengths) and refill only
the varying fields per call; ``fill(...)`` returns the bytes of one message, and the
block writers (:class:`ReferenceWriter`, :class:`MultiArrayWriter`) also ``add`` samples
and return a message when ``block`` of them are in (``flush`` sends the rest). Readers
take the raw bytes; a malformed payload raises :class:`CdrError` (a ValueError) naming
what is wrong. Layouts and time conventions: :mod:`isp_ros_common.convert`.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from isp_core.layout import SAMPLE_LABEL
from numpy.typing import NDArray

from isp_ros_common import convert as _cv
from isp_ros_common.topics import BASE_FRAME, GYRO_FRAME, WORLD_FRAME

__all__ = [
    "ENCAPSULATION_LE",
    "BaseBlock",
    "BaseMotionData",
    "BaseMotionWriter",
    "CdrError",
    "ClockWriter",
    "GyroWriter",
    "ImuData",
    "JointStateData",
    "JointStateWriter",
    "JointTrajectoryData",
    "MultiArrayWriter",
    "ReferenceWriter",
    "TrajectoryPointData",
    "base_motion_samples",
    "read_base_block",
    "read_base_motion",
    "read_clock",
    "read_imu",
    "read_joint_state",
    "read_joint_trajectory",
    "read_multiarray",
    "reference_samples",
    "stamp_ns",
]

FloatArray = NDArray[np.float64]

#: Encapsulation header of little-endian plain CDR (what rmw_fastrtps writes).
ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_HDR = len(ENCAPSULATION_LE)
_NS = 1_000_000_000

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time and Duration (int32, uint32)
_D3 = struct.Struct("<3d")
_D4 = struct.Struct("<4d")
_D37 = struct.Struct("<37d")  # the doubles of sensor_msgs/Imu, orientation .. covariance
_DIM_TAIL = struct.Struct("<II")  # MultiArrayDimension size, stride
_UNKNOWN_COV = (-1.0,) + (0.0,) * 8  # REP 145 / Imu docs: this field is not provided


class CdrError(ValueError):
    """A payload that is not the expected little-endian CDR message."""


# ----------------------------------------------------------------------------- writing
class _Template:
    """A message's bytes built field by field; the writers refill it in place.

    Every ``put_*`` returns the buffer offset of the field's first byte (of its first
    element for sequences). ``padding`` lists the (offset, length) of the alignment
    gaps (zero bytes).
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

    def put_stamp(self) -> int:
        """A zero builtin_interfaces/Time or Duration."""
        self.align(4)
        off = len(self.buf)
        self.buf += bytes(_STAMP.size)
        return off

    def put_f64s(self, values: Sequence[float]) -> int:
        """A fixed-size double array (no count)."""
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

    def put_f64_seq(self, n: int) -> int:
        """A sequence of ``n`` zero doubles; the offset of its first element (or the end)."""
        self.put_u32(n)
        if not n:
            return len(self.buf)
        return self.put_f64s((0.0,) * n)

    def put_header(self, frame_id: str) -> int:
        """std_msgs/Header; the offset of its stamp."""
        off = self.put_stamp()
        self.put_string(frame_id)
        return off


def _pack_stamp(buf: bytearray, off: int, t_ns: int) -> None:
    _STAMP.pack_into(buf, off, *divmod(int(t_ns), _NS))


class ClockWriter:
    """rosgraph_msgs/Clock."""

    def __init__(self) -> None:
        t = _Template()
        self._stamp = t.put_stamp()
        self.buf, self.padding = t.buf, t.padding

    def fill(self, t_ns: int) -> bytes:
        _pack_stamp(self.buf, self._stamp, t_ns)
        return bytes(self.buf)


class _ImuTemplate:
    """sensor_msgs/Imu with a fixed frame id and covariances (row-major 3x3 each)."""

    def __init__(
        self,
        frame_id: str,
        orientation_covariance: Sequence[float],
        angular_velocity_covariance: Sequence[float],
        linear_acceleration_covariance: Sequence[float],
    ) -> None:
        t = _Template()
        self._stamp = t.put_header(frame_id)
        self._q = t.put_f64s((0.0, 0.0, 0.0, 1.0))
        t.put_f64s(orientation_covariance)
        self._w = t.put_f64s((0.0, 0.0, 0.0))
        t.put_f64s(angular_velocity_covariance)
        self._a = t.put_f64s((0.0, 0.0, 0.0))
        t.put_f64s(linear_acceleration_covariance)
        self.buf, self.padding = t.buf, t.padding


class GyroWriter(_ImuTemplate):
    """sensor_msgs/Imu carrying only the angular rate (gyro), per REP 145 / Imu docs.

    Orientation and linear acceleration are not provided: element 0 of their
    covariances is -1 (orientation stays the identity). The angular-velocity
    covariance is the gyro noise model's per-sample variance on the diagonal.
    """

    def __init__(self, variance_rad2_s2: Sequence[float], frame_id: str = GYRO_FRAME) -> None:
        cov = [0.0] * 9
        for i in range(3):
            cov[4 * i] = float(variance_rad2_s2[i])
        super().__init__(frame_id, _UNKNOWN_COV, cov, _UNKNOWN_COV)

    def fill(self, t_ns: int, omega_rad_s: FloatArray) -> bytes:
        """``omega_rad_s`` (1, 3) or (3,) in the gyro frame [rad/s]."""
        w = omega_rad_s.reshape(-1)
        _pack_stamp(self.buf, self._stamp, t_ns)
        _D3.pack_into(self.buf, self._w, w[0], w[1], w[2])
        return bytes(self.buf)


class _MultiDofLayout(NamedTuple):
    """Where the fields of ``n`` one-joint MultiDOFJointTrajectory points lie.

    ``ints``: (n, 5) indices into the message's ``<i4`` view from byte 0: the transform,
    velocity and acceleration counts, time_from_start sec and nanosec. ``doubles``:
    (n, 10) indices into its ``<f8`` view from byte 4 (CDR aligns from after the
    header): rotation x y z w, the velocity's angular x y z, the acceleration's linear
    x y z (the fields of one ``BaseSample``).
    """

    ints: NDArray[np.intp]
    doubles: NDArray[np.intp]
    end: int  # byte offset after the last point


_LAYOUTS: dict[tuple[int, int], _MultiDofLayout] = {}


def _multidof_layout(pos: int, n: int) -> _MultiDofLayout:
    """The layout of ``n`` points whose sequence starts at byte ``pos`` (after its count)."""
    key = (pos, n)
    got = _LAYOUTS.get(key)
    if got is not None:
        return got

    def aligned(p: int, a: int) -> int:
        return p + (-(p - _HDR) % a)

    ints, doubles = [], []
    for _ in range(n):
        counts, vals = [], []
        p = pos
        for first, size in ((3, 4), (3, 3), (0, 3)):  # rotation; angular; linear
            p = aligned(p, 4)
            counts.append(p // 4)
            p = aligned(p + 4, 8)
            vals += [(p - _HDR) // 8 + first + i for i in range(size)]
            p += 56 if size == 4 else 48  # Transform 7 doubles, Twist 6
        p = aligned(p, 4)
        ints.append([*counts, p // 4, p // 4 + 1])
        doubles.append(vals)
        pos = p + 8
    out = _MultiDofLayout(
        np.array(ints, dtype=np.intp).reshape(n, 5),
        np.array(doubles, dtype=np.intp).reshape(n, 10),
        pos,
    )
    if len(_LAYOUTS) < 64:  # a block length or two per stream
        _LAYOUTS[key] = out
    return out


class _MultiDofTemplate:
    """trajectory_msgs/MultiDOFJointTrajectory of ``n_points`` points with one joint:
    one transform, one velocity twist and one acceleration twist per point."""

    def __init__(self, joint_name: str, n_points: int, frame_id: str) -> None:
        t = _Template()
        self._stamp = t.put_header(frame_id)
        t.put_strings([joint_name])
        t.put_u32(n_points)
        self.layout = _multidof_layout(len(t.buf), n_points)
        for _ in range(n_points):
            t.put_u32(1)
            t.put_f64s((0.0,) * 6 + (1.0,))
            t.put_u32(1)
            t.put_f64s((0.0,) * 6)
            t.put_u32(1)
            t.put_f64s((0.0,) * 6)
            t.put_stamp()
        assert len(t.buf) == self.layout.end
        self.buf, self.padding = t.buf, t.padding
        self._f8 = np.frombuffer(self.buf, dtype="<f8", offset=_HDR, count=(len(t.buf) - _HDR) // 8)
        self._i4 = np.frombuffer(self.buf, dtype="<i4", count=len(t.buf) // 4)

    def fill(
        self, t_ns: NDArray[np.int64], quat: FloatArray, omega: FloatArray, force: FloatArray
    ) -> bytes:
        """Samples ``(n,)`` stamps [ns], ``(n, 4)``, ``(n, 3)``, ``(n, 3)``."""
        lay = self.layout
        t0 = int(t_ns[0])
        _pack_stamp(self.buf, self._stamp, t0)
        d = lay.doubles
        self._f8[d[:, 0:4]] = quat
        self._f8[d[:, 4:7]] = omega
        self._f8[d[:, 7:10]] = force
        sec, nsec = np.divmod(t_ns - t0, _NS)
        self._i4[lay.ints[:, 3]] = sec
        self._i4[lay.ints[:, 4]] = nsec
        return bytes(self.buf)


class BaseMotionWriter:
    """Base motion as trajectory_msgs/MultiDOFJointTrajectory: a block of samples.

    The swing table's motion is known ahead (a profile), so it travels as a trajectory
    of ``block`` points, each exactly the fields of one ``BaseSample``:
    ``transforms[0].rotation`` = attitude of B in G (x, y, z, w; translation zero),
    ``velocities[0].angular`` = inertial rate of B, **in B** [rad/s],
    ``accelerations[0].linear`` = specific force in B [m/s^2] (+9.81 z at rest, as an
    accelerometer reads); the other halves of the twists are zero. Header frame
    ``world`` (G), joint name ``base_link`` (B); point ``i`` at header stamp + its
    ``time_from_start``. ``add`` collects samples and returns a message when ``block``
    are in (else None); ``flush`` returns the rest.
    """

    def __init__(
        self, block: int = 1, frame_id: str = WORLD_FRAME, joint_name: str = BASE_FRAME
    ) -> None:
        if block < 1:
            raise ValueError(f"block = {block} samples must be >= 1")
        self.block = int(block)
        self.frame_id = frame_id
        self.joint_name = joint_name
        # samples collect here (copied: the caller's arrays may be live state)
        self._t = np.zeros(self.block, dtype=np.int64)
        self._q = np.zeros((self.block, 4))
        self._w = np.zeros((self.block, 3))
        self._f = np.zeros((self.block, 3))
        self._n = 0
        self._templates: dict[int, _MultiDofTemplate] = {}
        #: (offset, length) of the alignment gaps of the last message written.
        self.padding: list[tuple[int, int]] = []

    def add(self, t_ns: int, sample: Any) -> bytes | None:
        """``sample``: an ``isp_core.disturbances.BaseSample`` with N = 1."""
        j = self._n
        self._t[j] = t_ns
        self._q[j] = sample.quat_gb_xyzw.reshape(-1)
        self._w[j] = sample.omega_b_rad_s.reshape(-1)
        self._f[j] = sample.specific_force_b_m_s2.reshape(-1)
        self._n = j + 1
        return self.flush() if self._n == self.block else None

    def fill(self, t_ns: int, sample: Any) -> bytes:
        """One sample as a message of one point (samples added before stay pending)."""
        return self._template(1).fill(
            np.array([t_ns], dtype=np.int64),
            sample.quat_gb_xyzw.reshape(1, 4),
            sample.omega_b_rad_s.reshape(1, 3),
            sample.specific_force_b_m_s2.reshape(1, 3),
        )

    def flush(self) -> bytes | None:
        n, self._n = self._n, 0
        if n == 0:
            return None
        return self._template(n).fill(self._t[:n], self._q[:n], self._w[:n], self._f[:n])

    def _template(self, n: int) -> _MultiDofTemplate:
        tpl = self._templates.get(n)
        if tpl is None:  # one template per block length (the last block may be short)
            tpl = self._templates[n] = _MultiDofTemplate(self.joint_name, n, self.frame_id)
        self.padding = tpl.padding
        return tpl


class JointStateWriter:
    """sensor_msgs/JointState with fixed names and some of position / velocity / effort.

    ``field`` names one field (``"position"``) or several (``("position", "effort")``,
    in message order); each has ``len(names)`` values, the others are empty.
    """

    def __init__(
        self, names: Sequence[str], field: str | Sequence[str], frame_id: str = ""
    ) -> None:
        fields = (field,) if isinstance(field, str) else tuple(field)
        order = ("position", "velocity", "effort")
        for f in fields:
            if f not in order:
                raise ValueError(f"unknown JointState field {f!r}")
        if len(set(fields)) != len(fields) or list(fields) != sorted(fields, key=order.index):
            raise ValueError(
                f"JointState fields {fields} must be distinct and in the order {order}"
            )
        n = len(names)
        t = _Template()
        self._stamp = t.put_header(frame_id)
        t.put_strings(names)
        self._offs: list[int] = []
        for f in order:
            off = t.put_f64_seq(n if f in fields else 0)
            if f in fields:
                self._offs.append(off)
        self._vals = struct.Struct(f"<{n}d")
        self.buf, self.padding = t.buf, t.padding

    def fill(self, t_ns: int, values: FloatArray, *more: FloatArray) -> bytes:
        """``values`` (and one array in ``more`` per further field): ``len(names)``
        floats each, (1, n) or (n,)."""
        if len(more) != len(self._offs) - 1:
            raise ValueError(f"expected {len(self._offs)} value arrays, got {1 + len(more)}")
        _pack_stamp(self.buf, self._stamp, t_ns)
        for off, vals in zip(self._offs, (values, *more), strict=True):
            self._vals.pack_into(self.buf, off, *vals.reshape(-1))
        return bytes(self.buf)


#: One reference sample: (stamp [ns], angle, rate, accel), each (1, n_joints).
_Sample = tuple[int, FloatArray, FloatArray, FloatArray]


class _TrajectoryTemplate:
    """trajectory_msgs/JointTrajectory of ``n_points`` points (positions, velocities,
    accelerations; effort empty), each ``time_from_start`` after the header stamp."""

    def __init__(self, joint_names: Sequence[str], n_points: int, frame_id: str) -> None:
        n = len(joint_names)
        t = _Template()
        self._stamp = t.put_header(frame_id)
        t.put_strings(joint_names)
        t.put_u32(n_points)
        self._points = []
        for _ in range(n_points):
            p, v, a = t.put_f64_seq(n), t.put_f64_seq(n), t.put_f64_seq(n)
            t.put_f64_seq(0)  # effort
            self._points.append((p, v, a, t.put_stamp()))
        self._vals = struct.Struct(f"<{n}d")
        self.buf, self.padding = t.buf, t.padding

    def fill(self, items: Sequence[_Sample]) -> bytes:
        buf = self.buf
        t0 = items[0][0]
        _pack_stamp(buf, self._stamp, t0)
        pack = self._vals.pack_into
        for (p, v, a, d), (t_ns, angle, rate, accel) in zip(self._points, items, strict=True):
            pack(buf, p, *angle.reshape(-1))
            pack(buf, v, *rate.reshape(-1))
            pack(buf, a, *accel.reshape(-1))
            _pack_stamp(buf, d, t_ns - t0)
        return bytes(buf)


class ReferenceWriter:
    """trajectory_msgs/JointTrajectory: a block of reference samples as points.

    ``fill`` writes one sample (one point); ``add`` collects ``block`` samples and
    returns their message when full (else None); ``flush`` returns the rest. Point
    ``i`` is at header stamp + its ``time_from_start``.
    """

    def __init__(self, names: Sequence[str], block: int = 1, frame_id: str = "") -> None:
        if block < 1:
            raise ValueError(f"block = {block} samples must be >= 1")
        self.block = int(block)
        self.names = list(names)
        self.frame_id = frame_id
        self.pending: list[_Sample] = []
        self._templates: dict[int, _TrajectoryTemplate] = {}
        #: (offset, length) of the alignment gaps of the last message written.
        self.padding: list[tuple[int, int]] = []

    def fill(self, t_ns: int, angle: FloatArray, rate: FloatArray, accel: FloatArray) -> bytes:
        return self._message([(int(t_ns), angle, rate, accel)])

    def add(
        self, t_ns: int, angle: FloatArray, rate: FloatArray, accel: FloatArray
    ) -> bytes | None:
        self.pending.append((int(t_ns), angle, rate, accel))
        return self.flush() if len(self.pending) == self.block else None

    def flush(self) -> bytes | None:
        items, self.pending = self.pending, []
        return self._message(items) if items else None

    def _message(self, items: Sequence[_Sample]) -> bytes:
        n = len(items)
        tpl = self._templates.get(n)
        if tpl is None:  # one template per block length (the last block may be short)
            tpl = self._templates[n] = _TrajectoryTemplate(self.names, n, self.frame_id)
        self.padding = tpl.padding
        return tpl.fill(items)


class MultiArrayWriter:
    """std_msgs/Float64MultiArray: a block of samples with the (sample, quantity, axis) layout.

    ``layout.dim = [sample (n), quantity (Q), axis (A)]``, ``data[0:n]`` the sample
    times [s] (``layout.data_offset = n``), then the row-major (sample, quantity, axis)
    values (:mod:`isp_ros_common.convert`). ``fill(t_s, rows)`` writes one sample;
    ``add`` collects ``block`` samples and returns their message when full (else
    None); ``flush`` returns the rest.
    """

    def __init__(self, quantities: Sequence[str], axes: Sequence[str], block: int = 1) -> None:
        if block < 1:
            raise ValueError(f"block = {block} samples must be >= 1")
        self.block = int(block)
        self.quantities = tuple(quantities)
        self.axes = tuple(axes)
        self.n_axes = len(axes)
        # samples collect here (copied: the caller's arrays are live state)
        self._t = np.zeros(self.block)
        self._rows = np.zeros((self.block, len(self.quantities), self.n_axes))
        self._n = 0
        # per block length n: (template bytes, float64 view of its data, its padding)
        self._templates: dict[int, tuple[bytearray, FloatArray, list[tuple[int, int]]]] = {}
        #: (offset, length) of the alignment gaps of the last message written.
        self.padding: list[tuple[int, int]] = []

    def dims(self, n: int) -> list[tuple[str, int, int]]:
        """(label, size, stride) of the three dimensions for ``n`` samples."""
        nq, na = len(self.quantities), self.n_axes
        return [
            (SAMPLE_LABEL, n, n * nq * na),
            ("quantity:" + "|".join(self.quantities), nq, nq * na),
            ("axis:" + "|".join(self.axes), na, na),
        ]

    def fill(self, t_s: float, rows: Sequence[FloatArray]) -> bytes:
        """``rows``: one (1, n_axes) or (n_axes,) array per quantity, in layout order."""
        block = np.empty((1, len(self.quantities), self.n_axes))
        for i, row in enumerate(rows):
            block[0, i] = row.reshape(-1)
        return self._message(np.array([t_s], dtype=np.float64), block)

    def add(self, t_s: float, rows: Sequence[FloatArray]) -> bytes | None:
        j = self._n
        self._t[j] = t_s
        out = self._rows[j]
        for i, row in enumerate(rows):
            out[i] = row.reshape(-1)
        self._n = j + 1
        return self.flush() if self._n == self.block else None

    @property
    def pending(self) -> int:
        """Samples added since the last message (0: the next ``add`` starts a block)."""
        return self._n

    def flush(self) -> bytes | None:
        n, self._n = self._n, 0
        if n == 0:
            return None
        return self._message(self._t[:n], self._rows[:n])

    def _message(self, t_s: FloatArray, rows: FloatArray) -> bytes:
        n = t_s.shape[0]
        tpl = self._templates.get(n)
        if tpl is None:
            t = _Template()
            dims = self.dims(n)
            t.put_u32(len(dims))
            for label, size, stride in dims:
                t.put_string(label)
                t.put_u32(size)
                t.put_u32(stride)
            t.put_u32(n)  # data_offset: the times come first
            n_data = n + rows.size
            off = t.put_f64_seq(n_data)
            view = np.frombuffer(t.buf, dtype="<f8", count=n_data, offset=off)
            tpl = self._templates[n] = (t.buf, view, t.padding)
        buf, data, self.padding = tpl
        data[:n] = t_s
        data[n:] = rows.reshape(-1)
        return bytes(buf)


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
    """A decoded trajectory_msgs/JointTrajectoryPoint (``time_from_start`` in ns)."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]
    time_from_start_ns: int


class JointTrajectoryData(NamedTuple):
    """A decoded trajectory_msgs/JointTrajectory."""

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPointData, ...]


_Rows = tuple[tuple[float, ...], ...]
#: (time_from_start [ns], transforms, velocities, accelerations) of one point.
_MultiDofPoint = tuple[int, _Rows, _Rows, _Rows]


class BaseMotionData(NamedTuple):
    """A decoded trajectory_msgs/MultiDOFJointTrajectory of base motion.

    ``points``: per point ``(time_from_start [ns], transforms, velocities,
    accelerations)``, each a tuple of 7-double transforms (translation, rotation x y z
    w) or 6-double twists (linear, angular).
    """

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    points: tuple[_MultiDofPoint, ...]


class _Reader:
    """Cursor over one CDR payload (offsets counted from after the header)."""

    __slots__ = ("buf", "pads", "pos", "what")

    def __init__(self, buf: bytes, what: str) -> None:
        if len(buf) < _HDR or buf[0] != 0 or buf[1] != 1:
            raise CdrError(
                f"{what}: not little-endian plain CDR (header {bytes(buf[:_HDR]).hex() or 'empty'})"
            )
        self.buf = buf
        self.pos = _HDR
        self.what = what
        # (offset, size) of alignment padding: its bytes carry no value and a writer
        # need not clear them (Fast CDR leaves whatever its buffer held)
        self.pads: list[tuple[int, int]] = []

    def need(self, n: int) -> None:
        if self.pos + n > len(self.buf):
            raise CdrError(
                f"{self.what}: payload ends at byte {len(self.buf)}, "
                f"needs {self.pos + n} (truncated or not this message type)"
            )

    def align(self, n: int) -> None:
        pad = -(self.pos - _HDR) % n
        if pad:
            self.pads.append((self.pos, pad))
            self.pos += pad

    def free_spans(self) -> list[tuple[int, int]]:
        """Spans whose bytes the parse never read: the encapsulation options, padding,
        and whatever follows the last field (a layout match ignores them)."""
        tail = [(self.pos, len(self.buf) - self.pos)] if self.pos < len(self.buf) else []
        return [(2, _HDR - 2), *self.pads, *tail]

    def fits(self, count: int, min_size: int, what: str) -> None:
        """Refuse a count whose elements (``min_size`` bytes at least) cannot fit."""
        if count * min_size > len(self.buf) - self.pos:
            raise CdrError(f"{self.what}: {what} of {count} does not fit the payload")

    def u32(self) -> int:
        self.align(4)
        self.need(4)
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def stamp_ns(self) -> int:
        self.align(4)
        self.need(8)
        sec, nsec = _STAMP.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(sec) * _NS + int(nsec)

    def string(self) -> str:
        n = self.u32()
        self.need(n)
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
        self.fits(n, 4, "string sequence")  # each string takes at least its length word
        return tuple(self.string() for _ in range(n))

    def f64s(self, n: int) -> tuple[float, ...]:
        self.align(8)
        self.need(8 * n)
        out = struct.unpack_from(f"<{n}d", self.buf, self.pos)
        self.pos += 8 * n
        return out

    def f64_seq_at(self) -> tuple[tuple[float, ...], int]:
        """A double sequence and the offset of its first element (its count's end when
        empty: a zero-length span)."""
        n = self.u32()
        if not n:
            return (), self.pos
        vals = self.f64s(n)
        return vals, self.pos - 8 * n

    def f64_seq(self) -> tuple[float, ...]:
        n = self.u32()
        return self.f64s(n) if n else ()


class _Layout:
    """The bytes of one message apart from its numbers, for the readers' fast path.

    A per-step message differs from the one before only in its numbers (stamp, values):
    when a message has the length of one already parsed and the same bytes everywhere
    else (encapsulation, strings, counts), its layout is the same, so the numbers are
    read at the recorded offsets with precompiled structs, and all the checks of the
    full parse hold (they depend on those bytes and the length only). Alignment padding
    and bytes after the last field are not compared: the full parse never reads them,
    and Fast CDR leaves stale buffer bytes in the padding, so one source's messages of
    one layout differ there. ``spans``: (offset, size) of every number field and of
    every such unread span; ``extra``: what the reader keeps of the full parse (frame
    id, names, offsets).
    """

    __slots__ = ("extra", "fixed")

    def __init__(self, raw: bytes, spans: Sequence[tuple[int, int]], extra: Any) -> None:
        fixed: list[tuple[int, int, bytes]] = []
        pos = 0
        for off, size in sorted(spans):
            if off > pos:
                fixed.append((pos, off, bytes(raw[pos:off])))
            pos = max(pos, off + size)
        if pos < len(raw):
            fixed.append((pos, len(raw), bytes(raw[pos:])))
        self.fixed = tuple(fixed)
        self.extra = extra

    def matches(self, raw: bytes) -> bool:
        for a, b, seg in self.fixed:
            if raw[a:b] != seg:
                return False
        return True


class _Layouts:
    """Recent layouts of one message type, by message length (a few at most)."""

    __slots__ = ("_by_len",)
    LIMIT = 8

    def __init__(self) -> None:
        self._by_len: dict[int, _Layout] = {}

    def get(self, raw: bytes) -> Any:
        """The ``extra`` of a layout ``raw`` matches, else None."""
        lay = self._by_len.get(len(raw))
        return lay.extra if lay is not None and lay.matches(raw) else None

    def put(self, raw: bytes, spans: Sequence[tuple[int, int]], extra: Any) -> None:
        if len(self._by_len) >= self.LIMIT and len(raw) not in self._by_len:
            self._by_len.clear()  # a source that keeps changing its layout: start anew
        self._by_len[len(raw)] = _Layout(raw, spans, extra)


def _f64_struct(n: int) -> struct.Struct | None:
    return struct.Struct(f"<{n}d") if n else None


def _unpack(st: struct.Struct | None, raw: bytes, off: int) -> tuple[float, ...]:
    return st.unpack_from(raw, off) if st is not None else ()


_IMU_LAYOUTS = _Layouts()
_JOINT_STATE_LAYOUTS = _Layouts()
_TRAJECTORY_LAYOUTS = _Layouts()


def stamp_ns(raw: bytes) -> int:
    """Stamp [ns] of a message starting with std_msgs/Header (cheap: reads 8 bytes)."""
    if len(raw) < _HDR + 8 or raw[0] != 0 or raw[1] != 1:
        raise CdrError("not a little-endian CDR message with a header")
    sec, nsec = _STAMP.unpack_from(raw, _HDR)
    return int(sec) * _NS + int(nsec)


def read_clock(raw: bytes) -> int:
    """rosgraph_msgs/Clock -> time [ns]."""
    return _Reader(raw, "rosgraph_msgs/Clock").stamp_ns()


def read_imu(raw: bytes) -> ImuData:
    """sensor_msgs/Imu, every field."""
    lay = _IMU_LAYOUTS.get(raw)
    if lay is not None:
        frame, off = lay
        sec, nsec = _STAMP.unpack_from(raw, _HDR)
        stamp = sec * _NS + nsec
    else:
        r = _Reader(raw, "sensor_msgs/Imu")
        stamp = r.stamp_ns()
        frame = r.string()
        r.align(8)
        r.need(_D37.size)
        off = r.pos
        r.pos += _D37.size
        _IMU_LAYOUTS.put(raw, [(_HDR, 8), (off, _D37.size), *r.free_spans()], (frame, off))
    d = _D37.unpack_from(raw, off)
    return ImuData(stamp, frame, d[0:4], d[4:13], d[13:16], d[16:25], d[25:28], d[28:37])


def read_joint_state(raw: bytes) -> JointStateData:
    """sensor_msgs/JointState; works with :func:`convert.joint_vector` (same field names)."""
    lay = _JOINT_STATE_LAYOUTS.get(raw)
    if lay is not None:
        frame, names, (p_st, p_off), (v_st, v_off), (e_st, e_off) = lay
        sec, nsec = _STAMP.unpack_from(raw, _HDR)
        return JointStateData(
            sec * _NS + nsec,
            frame,
            names,
            _unpack(p_st, raw, p_off),
            _unpack(v_st, raw, v_off),
            _unpack(e_st, raw, e_off),
        )
    r = _Reader(raw, "sensor_msgs/JointState")
    stamp = r.stamp_ns()
    frame = r.string()
    names = r.strings()
    seqs = [r.f64_seq_at() for _ in range(3)]
    spans = [(_HDR, 8)] + [(off, 8 * len(vals)) for vals, off in seqs] + r.free_spans()
    extra = (frame, names, *((_f64_struct(len(vals)), off) for vals, off in seqs))
    _JOINT_STATE_LAYOUTS.put(raw, spans, extra)
    return JointStateData(stamp, frame, names, seqs[0][0], seqs[1][0], seqs[2][0])


def _trajectory_head(r: _Reader, min_point: int) -> tuple[int, str, tuple[str, ...], int]:
    """Header stamp, frame id, joint names and point count of a trajectory message
    (a point takes ``min_point`` bytes at least)."""
    stamp = r.stamp_ns()
    frame = r.string()
    names = r.strings()
    n_points = r.u32()
    r.fits(n_points, min_point, "point sequence")
    return stamp, frame, names, n_points


def read_joint_trajectory(raw: bytes) -> JointTrajectoryData:
    """trajectory_msgs/JointTrajectory, every point."""
    lay = _TRAJECTORY_LAYOUTS.get(raw)
    if lay is not None:
        frame, names, layout = lay
        sec, nsec = _STAMP.unpack_from(raw, _HDR)
        fast = []
        for seqs, t_off in layout:
            fields = [_unpack(st, raw, off) for st, off in seqs]
            t_sec, t_nsec = _STAMP.unpack_from(raw, t_off)
            fast.append(TrajectoryPointData(*fields, t_sec * _NS + t_nsec))
        return JointTrajectoryData(sec * _NS + nsec, frame, names, tuple(fast))
    r = _Reader(raw, "trajectory_msgs/JointTrajectory")
    stamp, frame, names, n_points = _trajectory_head(r, 16)  # 4 counts + duration
    points = []
    spans = [(_HDR, 8)]
    point_layout = []
    for _ in range(n_points):
        seqs = [r.f64_seq_at() for _ in range(4)]
        r.align(4)
        t_off = r.pos
        points.append(TrajectoryPointData(*(vals for vals, _ in seqs), r.stamp_ns()))
        spans += [(off, 8 * len(vals)) for vals, off in seqs] + [(t_off, 8)]
        point_layout.append((tuple((_f64_struct(len(vals)), off) for vals, off in seqs), t_off))
    _TRAJECTORY_LAYOUTS.put(raw, spans + r.free_spans(), (frame, names, tuple(point_layout)))
    return JointTrajectoryData(stamp, frame, names, tuple(points))


def read_base_motion(raw: bytes) -> BaseMotionData:
    """trajectory_msgs/MultiDOFJointTrajectory, every point (any number of joints)."""
    r = _Reader(raw, "trajectory_msgs/MultiDOFJointTrajectory")
    stamp, frame, names, n_points = _trajectory_head(r, 20)  # 3 counts + duration
    points = []
    for _ in range(n_points):
        n = r.u32()
        r.fits(n, 56, "transform sequence")
        tfs = tuple(r.f64s(7) for _ in range(n))
        n = r.u32()
        r.fits(n, 48, "velocity sequence")
        vel = tuple(r.f64s(6) for _ in range(n))
        n = r.u32()
        r.fits(n, 48, "acceleration sequence")
        acc = tuple(r.f64s(6) for _ in range(n))
        points.append((r.stamp_ns(), tfs, vel, acc))
    return BaseMotionData(stamp, frame, names, tuple(points))


def read_multiarray(x: Any) -> list[tuple[float, dict[str, FloatArray]]]:
    """Samples of a Float64MultiArray block: [(t_s, {quantity: row})].

    ``x`` is the raw bytes, or (for tools and tests that subscribe with message
    objects) a std_msgs/Float64MultiArray. ValueError (:class:`CdrError` for bytes)
    if the layout does not fit.
    """
    if not isinstance(x, bytes):
        dims = [(str(m.label), int(m.size), int(m.stride)) for m in x.layout.dim]
        data = np.asarray(x.data, dtype=np.float64)
        return _cv.multiarray_samples(dims, int(x.layout.data_offset), data)
    r = _Reader(x, "std_msgs/Float64MultiArray")
    n_dims = r.u32()
    r.fits(n_dims, 12, "dimension sequence")
    dims = []
    for _ in range(n_dims):
        label = r.string()
        r.align(4)
        r.need(8)
        size, stride = _DIM_TAIL.unpack_from(r.buf, r.pos)
        r.pos += 8
        dims.append((label, int(size), int(stride)))
    offset = r.u32()
    n = r.u32()
    if n:
        r.align(8)
        r.need(8 * n)
        values = np.frombuffer(r.buf, dtype="<f8", count=n, offset=r.pos).astype(np.float64)
    else:
        values = np.zeros(0)
    try:
        return _cv.multiarray_samples(dims, offset, values)
    except ValueError as exc:
        raise CdrError(str(exc)) from None


class BaseBlock(NamedTuple):
    """The samples of a base-motion block: ``n`` stamps and (n, ...) arrays."""

    stamps_ns: tuple[int, ...]
    quat_gb_xyzw: FloatArray  # (n, 4), attitude of B in G
    omega_b_rad_s: FloatArray  # (n, 3), inertial rate of B in B
    specific_force_b_m_s2: FloatArray  # (n, 3)


def read_base_block(raw: bytes) -> BaseBlock | str:
    """A base-motion block's samples straight from its bytes, or what is wrong (a str).

    The layout :class:`BaseMotionWriter` writes (one joint; one transform, velocity and
    acceleration per point) is read by index; anything else goes through
    :func:`read_base_motion` and :func:`base_motion_samples`, which accept the same
    messages and name what is wrong. CdrError if the bytes are not the message at all.
    """
    block = _base_block_by_index(raw)
    return block if block is not None else base_motion_samples(read_base_motion(raw))


def _base_block_by_index(raw: bytes) -> BaseBlock | None:
    """:func:`read_base_block`'s fast path; None when the bytes are not that layout with
    valid values (the generic readers then say why)."""
    r = _Reader(raw, "trajectory_msgs/MultiDOFJointTrajectory")
    stamp = r.stamp_ns()
    r.string()
    if r.u32() != 1:
        return None
    r.string()
    n = r.u32()
    if not 0 < n <= (len(raw) - r.pos) // 180:  # a point takes 180 bytes at least
        return None
    lay = _multidof_layout(r.pos, n)
    if lay.end > len(raw):  # (a serializer may leave slack after the end, not less)
        return None
    ints = np.frombuffer(raw, dtype="<i4", count=lay.end // 4)[lay.ints]
    nsec = ints[:, 4]
    if not ((ints[:, 0:3] == 1).all() and 0 <= nsec.min() and nsec.max() < _NS):
        return None
    vals = np.frombuffer(raw, dtype="<f8", offset=_HDR, count=(lay.end - _HDR) // 8)[lay.doubles]
    if not np.isfinite(vals).all():
        return None
    dt = ints[:, 3].astype(np.int64) * _NS + nsec
    return BaseBlock(tuple((stamp + dt).tolist()), vals[:, 0:4], vals[:, 4:7], vals[:, 7:10])


def base_motion_samples(d: BaseMotionData) -> BaseBlock | str:
    """The samples of a decoded base-motion block, or what is wrong with it (a str).

    Wrong: no point, other than one joint, a point without exactly one transform,
    velocity and acceleration, or a value that is not finite.
    """
    if len(d.joint_names) != 1:
        return f"{len(d.joint_names)} joints {list(d.joint_names)}, need one (the base)"
    if not d.points:
        return "no point"
    rows = []
    for _dt, tfs, vel, acc in d.points:
        if len(tfs) != 1 or len(vel) != 1 or len(acc) != 1:
            return (
                f"a point with {len(tfs)} transforms, {len(vel)} velocities, "
                f"{len(acc)} accelerations (need one each)"
            )
        rows.append(tfs[0][3:7] + vel[0][3:6] + acc[0][0:3])
    data = np.array(rows, dtype=np.float64)
    stamps = tuple(d.stamp_ns + p[0] for p in d.points)
    if not np.isfinite(data).all():
        i = int(np.argmax(~np.isfinite(data).all(axis=1)))
        return f"sample at {stamps[i] * 1e-9:.6f} s is not finite"
    return BaseBlock(stamps, data[:, 0:4], data[:, 4:7], data[:, 7:10])


def reference_samples(
    d: JointTrajectoryData, names: Sequence[str]
) -> list[_cv.ReferenceSampleT] | None:
    """Reference samples [(stamp [ns], angle, rate, accel (1, n))] of a decoded message.

    Point ``i`` is stamped header stamp + its ``time_from_start``. None if malformed.
    """
    return _cv.reference_samples(d.stamp_ns, d.joint_names, d.points, names)
