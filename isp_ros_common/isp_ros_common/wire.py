"""Per-step topic I/O of the ISP nodes: fast CDR bytes, or rclpy messages for debugging.

By default the nodes publish bytes built by :mod:`isp_ros_common.cdr` and
subscribe with ``raw=True`` (the wire format is the standard messages', so any
other publisher / subscriber interoperates). Setting the environment variable
:data:`CODEC_ENV` (``ISP_ROS_CODEC``) to ``messages`` switches every node back to
ordinary message objects (convert's writers, deserialised callbacks), e.g. to
compare the two paths; ``cdr`` (or unset) is the fast path.

Writers: ``*_writer(...)`` factories return an object whose ``fill(...)`` has the
signature of the matching :mod:`isp_ros_common.convert` writer and returns what
``Publisher.publish`` takes (bytes or a message). Readers: ``read_*(x)`` accept
either the raw bytes or a message and return the same :mod:`cdr` NamedTuple.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from isp_core.config import ConfigError
from isp_ros_common import cdr
from isp_ros_common import convert as _cv
from isp_ros_common.topics import BASE_FRAME, GYRO_FRAME

__all__ = [
    "CODEC_ENV",
    "base_imu_arrays",
    "base_imu_writer",
    "clock_writer",
    "gyro_writer",
    "joint_state_writer",
    "multiarray_writer",
    "read_clock",
    "read_imu",
    "read_joint_state",
    "read_joint_trajectory",
    "read_multiarray",
    "reference_arrays",
    "reference_writer",
    "stamp_ns",
    "use_fast",
]

FloatArray = NDArray[np.float64]

#: Environment variable selecting the codec: "cdr" (default) or "messages".
CODEC_ENV = "ISP_ROS_CODEC"


def use_fast() -> bool:
    """True for the CDR byte path (the default); ConfigError for an unknown codec name."""
    value = os.environ.get(CODEC_ENV, "cdr").strip().lower() or "cdr"
    if value not in ("cdr", "messages"):
        raise ConfigError(f"{CODEC_ENV}={value!r}: expected 'cdr' (default) or 'messages'")
    return value == "cdr"


def _fast(fast: bool | None) -> bool:
    return use_fast() if fast is None else fast


# ----------------------------------------------------------------------------- writers
class CdrClockWriter:
    def __init__(self) -> None:
        self._enc = cdr.ClockEncoder()

    def fill(self, t_ns: int) -> bytes:
        return self._enc.encode(t_ns)


class CdrGyroWriter:
    """Bytes of :class:`convert.GyroWriter`'s message."""

    def __init__(self, variance_rad2_s2: Sequence[float], frame_id: str = GYRO_FRAME) -> None:
        cov = [0.0] * 9
        for i in range(3):
            cov[4 * i] = float(variance_rad2_s2[i])
        unknown = [-1.0] + [0.0] * 8
        self._enc = cdr.ImuEncoder(frame_id, unknown, cov, unknown)

    def fill(self, t_ns: int, omega_rad_s: FloatArray) -> bytes:
        w = omega_rad_s.reshape(-1)
        return self._enc.encode_angular_velocity(t_ns, w[0], w[1], w[2])


class CdrBaseImuWriter:
    """Bytes of :class:`convert.BaseImuWriter`'s message."""

    def __init__(self, frame_id: str = BASE_FRAME) -> None:
        self._enc = cdr.ImuEncoder(frame_id)

    def fill(self, t_ns: int, sample: Any) -> bytes:
        return self._enc.encode(
            t_ns,
            sample.quat_gb_xyzw.reshape(-1),
            sample.omega_b_rad_s.reshape(-1),
            sample.specific_force_b_m_s2.reshape(-1),
        )


class CdrJointStateWriter:
    """Bytes of :class:`convert.JointStateWriter`'s message."""

    def __init__(self, names: Sequence[str], field: str, frame_id: str = "") -> None:
        self._enc = cdr.JointStateEncoder(names, field, frame_id)

    def fill(self, t_ns: int, values: FloatArray) -> bytes:
        return self._enc.encode(t_ns, values.reshape(-1))


class CdrReferenceWriter:
    """Bytes of :class:`convert.ReferenceWriter`'s message."""

    def __init__(self, names: Sequence[str]) -> None:
        self._enc = cdr.JointTrajectoryEncoder(names)

    def fill(self, t_ns: int, angle: FloatArray, rate: FloatArray, accel: FloatArray) -> bytes:
        return self._enc.encode(t_ns, angle.reshape(-1), rate.reshape(-1), accel.reshape(-1))


class CdrMultiArrayWriter:
    """Bytes of :class:`convert.MultiArrayWriter`'s message (same layout and labels)."""

    def __init__(self, quantities: Sequence[str], axes: Sequence[str]) -> None:
        nq, na = len(quantities), len(axes)
        dims = [
            ("quantity:" + "|".join(quantities), nq, nq * na),
            ("axis:" + "|".join(axes), na, na),
        ]
        self.quantities = tuple(quantities)
        self.n_axes = na
        self._enc = cdr.MultiArrayEncoder(dims, 1, 1 + nq * na)
        # (quantity, axis) view of the data block in the message buffer
        self._rows = self._enc.data[1:].reshape(nq, na)

    def fill(self, t_s: float, rows: Sequence[FloatArray]) -> bytes:
        data = self._enc.data
        data[0] = t_s
        out = self._rows
        for i, row in enumerate(rows):
            out[i] = row.reshape(-1)
        return self._enc.encode()


def clock_writer(*, fast: bool | None = None) -> Any:
    return CdrClockWriter() if _fast(fast) else _cv.ClockWriter()


def gyro_writer(
    variance_rad2_s2: Sequence[float], frame_id: str = GYRO_FRAME, *, fast: bool | None = None
) -> Any:
    if _fast(fast):
        return CdrGyroWriter(variance_rad2_s2, frame_id)
    return _cv.GyroWriter(variance_rad2_s2, frame_id)


def base_imu_writer(frame_id: str = BASE_FRAME, *, fast: bool | None = None) -> Any:
    return CdrBaseImuWriter(frame_id) if _fast(fast) else _cv.BaseImuWriter(frame_id)


def joint_state_writer(
    names: Sequence[str], field: str, frame_id: str = "", *, fast: bool | None = None
) -> Any:
    if _fast(fast):
        return CdrJointStateWriter(names, field, frame_id)
    return _cv.JointStateWriter(names, field, frame_id)


def reference_writer(names: Sequence[str], *, fast: bool | None = None) -> Any:
    return CdrReferenceWriter(names) if _fast(fast) else _cv.ReferenceWriter(names)


def multiarray_writer(
    quantities: Sequence[str], axes: Sequence[str], *, fast: bool | None = None
) -> Any:
    if _fast(fast):
        return CdrMultiArrayWriter(quantities, axes)
    return _cv.MultiArrayWriter(quantities, axes)


# ----------------------------------------------------------------------------- readers
def stamp_ns(x: Any) -> int:
    """Header stamp [ns] of a raw payload or a message with a header."""
    if isinstance(x, bytes):
        return cdr.header_stamp_ns(x)
    return _cv.ns_of(x.header.stamp)


def read_clock(x: Any) -> int:
    """rosgraph_msgs/Clock (bytes or message) -> time [ns]."""
    if isinstance(x, bytes):
        return cdr.decode_clock(x)
    return _cv.ns_of(x.clock)


def read_imu(x: Any) -> cdr.ImuData:
    if isinstance(x, bytes):
        return cdr.decode_imu(x)
    o, w, a = x.orientation, x.angular_velocity, x.linear_acceleration
    return cdr.ImuData(
        _cv.ns_of(x.header.stamp),
        x.header.frame_id,
        (o.x, o.y, o.z, o.w),
        tuple(float(v) for v in x.orientation_covariance),
        (w.x, w.y, w.z),
        tuple(float(v) for v in x.angular_velocity_covariance),
        (a.x, a.y, a.z),
        tuple(float(v) for v in x.linear_acceleration_covariance),
    )


def read_joint_state(x: Any) -> cdr.JointStateData:
    """Works with :func:`convert.joint_vector` (same field names as the message)."""
    if isinstance(x, bytes):
        return cdr.decode_joint_state(x)
    return cdr.JointStateData(
        _cv.ns_of(x.header.stamp),
        x.header.frame_id,
        tuple(x.name),
        tuple(x.position),
        tuple(x.velocity),
        tuple(x.effort),
    )


def read_joint_trajectory(x: Any) -> cdr.JointTrajectoryData:
    if isinstance(x, bytes):
        return cdr.decode_joint_trajectory(x)
    points = tuple(
        cdr.TrajectoryPointData(
            tuple(p.positions),
            tuple(p.velocities),
            tuple(p.accelerations),
            tuple(p.effort),
            _cv.ns_of(p.time_from_start),
        )
        for p in x.points
    )
    return cdr.JointTrajectoryData(
        _cv.ns_of(x.header.stamp), x.header.frame_id, tuple(x.joint_names), points
    )


def read_multiarray(x: Any) -> tuple[float, dict[str, FloatArray]]:
    """As :func:`convert.read_multiarray`, from bytes or a message."""
    if not isinstance(x, bytes):
        return _cv.read_multiarray(x)
    d = cdr.decode_float64_multiarray(x)
    if len(d.dims) < 2:
        raise cdr.CdrError("Float64MultiArray without the (quantity, axis) layout")
    names = d.dims[0][0].split(":", 1)[1].split("|")
    na = d.dims[1][1]
    off = d.data_offset
    t_s = float(d.data[0]) if off >= 1 else float("nan")
    block = d.data[off:].reshape(len(names), na)
    return t_s, {n: block[i] for i, n in enumerate(names)}


def base_imu_arrays(d: cdr.ImuData) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(quat (1,4), omega (1,3), specific force (1,3)) of a base Imu, None if not finite."""
    q = np.array([d.orientation])
    om = np.array([d.angular_velocity])
    sf = np.array([d.linear_acceleration])
    if not (np.isfinite(q).all() and np.isfinite(om).all() and np.isfinite(sf).all()):
        return None
    return q, om, sf


def reference_arrays(
    d: cdr.JointTrajectoryData, names: Sequence[str]
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """As :func:`convert.read_reference`: (angle, rate, accel), each (1, n); None if malformed."""
    if len(d.points) != 1 or list(d.joint_names) != list(names):
        return None
    p = d.points[0]
    n = len(names)
    if len(p.positions) != n or len(p.velocities) != n or len(p.accelerations) != n:
        return None
    out = np.array((p.positions, p.velocities, p.accelerations), dtype=np.float64)
    if not np.isfinite(out).all():
        return None
    return out[0:1], out[1:2], out[2:3]
