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
    "reference_samples",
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


class CdrReferenceWriter(_cv.ReferenceWriter):
    """Bytes of :class:`convert.ReferenceWriter`'s messages (same ``fill/add/flush``)."""

    def __init__(self, names: Sequence[str], block: int = 1) -> None:
        super().__init__(names, block)
        self._encs: dict[int, cdr.JointTrajectoryEncoder] = {}

    def _message(self, items: Sequence[tuple[int, FloatArray, FloatArray, FloatArray]]) -> Any:
        n = len(items)
        enc = self._encs.get(n)
        if enc is None:  # one template per block length (the last block may be short)
            enc = self._encs[n] = cdr.JointTrajectoryEncoder(self.names, n_points=n)
        t0 = items[0][0]
        return enc.encode_points(
            t0,
            [(t - t0, a.reshape(-1), r.reshape(-1), c.reshape(-1)) for t, a, r, c in items],
        )


class CdrMultiArrayWriter(_cv.MultiArrayWriter):
    """Bytes of :class:`convert.MultiArrayWriter`'s messages (same layout and labels)."""

    def __init__(self, quantities: Sequence[str], axes: Sequence[str], block: int = 1) -> None:
        super().__init__(quantities, axes, block)
        self._encs: dict[int, cdr.MultiArrayEncoder] = {}

    def _message(self, t_s: FloatArray, rows: FloatArray) -> Any:
        n = t_s.shape[0]
        enc = self._encs.get(n)
        if enc is None:
            nq, na = len(self.quantities), self.n_axes
            enc = self._encs[n] = cdr.MultiArrayEncoder(self.dims(n), n, n + n * nq * na)
        data = enc.data
        data[:n] = t_s
        data[n:] = rows.reshape(-1)
        return enc.encode()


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


def reference_writer(names: Sequence[str], block: int = 1, *, fast: bool | None = None) -> Any:
    """Reference writer: ``fill`` one sample, or ``add`` / ``flush`` blocks of ``block``."""
    if _fast(fast):
        return CdrReferenceWriter(names, block)
    return _cv.ReferenceWriter(names, block)


def multiarray_writer(
    quantities: Sequence[str], axes: Sequence[str], block: int = 1, *, fast: bool | None = None
) -> Any:
    """Float64MultiArray writer: ``fill`` one sample, or ``add`` / ``flush`` blocks."""
    if _fast(fast):
        return CdrMultiArrayWriter(quantities, axes, block)
    return _cv.MultiArrayWriter(quantities, axes, block)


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


def read_multiarray(x: Any) -> list[tuple[float, dict[str, FloatArray]]]:
    """Samples of a Float64MultiArray block (bytes or message): [(t_s, {quantity: row})].

    ValueError (:class:`cdr.CdrError` for bytes) if the layout does not fit.
    """
    if isinstance(x, bytes):
        d = cdr.decode_float64_multiarray(x)
        try:
            return _cv.multiarray_samples(d.dims, d.data_offset, d.data)
        except ValueError as exc:
            raise cdr.CdrError(str(exc)) from None
    dims = [(str(m.label), int(m.size), int(m.stride)) for m in x.layout.dim]
    data = np.asarray(x.data, dtype=np.float64)
    return _cv.multiarray_samples(dims, int(x.layout.data_offset), data)


def base_imu_arrays(d: cdr.ImuData) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(quat (1,4), omega (1,3), specific force (1,3)) of a base Imu, None if not finite."""
    q = np.array([d.orientation])
    om = np.array([d.angular_velocity])
    sf = np.array([d.linear_acceleration])
    if not (np.isfinite(q).all() and np.isfinite(om).all() and np.isfinite(sf).all()):
        return None
    return q, om, sf


def reference_samples(
    d: cdr.JointTrajectoryData, names: Sequence[str]
) -> list[_cv.ReferenceSampleT] | None:
    """Reference samples [(stamp [ns], angle, rate, accel (1, n))] of a decoded message.

    Point ``i`` is stamped header stamp + its ``time_from_start``. None if malformed.
    """
    return _cv.reference_samples(d.stamp_ns, d.joint_names, d.points, names)
