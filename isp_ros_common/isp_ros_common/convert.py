"""Conversion between isp_core objects (numpy, N = 1) and standard ROS messages.

Time: sample ``k`` of a run is stamped ``k * dt_ns`` nanoseconds (``dt_ns`` the
control period in integer ns), so every node recovers ``k`` exactly from a stamp
(:func:`step_of`) and computes its float time as ``k * dt_s``, bit-identical to the
offline loop. Writers keep one pre-built message each and refill it (rclpy
serialises on ``publish``, so reusing the object is safe).

Layouts of the Float64MultiArray topics are fixed here and documented in
``docs/INTERFACES.md``: ``data[0]`` is the sample time [s] (``layout.data_offset
= 1``), then a row-major ``(quantity, axis)`` block with axis ``[elevation,
azimuth]``; ``layout.dim[0].label`` lists the quantity names.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from numpy.typing import NDArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from isp_ros_common.topics import BASE_FRAME, GYRO_FRAME

__all__ = [
    "SIGNALS_LAYOUT",
    "TRUTH_LAYOUT",
    "BaseImuWriter",
    "ClockWriter",
    "GyroWriter",
    "JointStateWriter",
    "MultiArrayWriter",
    "ReferenceWriter",
    "dt_ns_of",
    "joint_vector",
    "ns_of",
    "read_base_imu",
    "read_multiarray",
    "read_reference",
    "set_stamp",
    "step_of",
]

FloatArray = NDArray[np.float64]

#: Quantities of the ground-truth topic, each a 2-vector [elevation, azimuth].
TRUTH_LAYOUT: tuple[str, ...] = (
    "los_rad",
    "los_rate_rad_s",
    "joint_position_rad",
    "joint_velocity_rad_s",
    "torque_applied_nm",
    "torque_friction_nm",
    # appended (docs/INTERFACES.md): mechanical stops
    "at_stop",
    "travel_min_rad",
    "travel_max_rad",
)

#: Quantities of the controller-signal topic, each a 2-vector [elevation, azimuth].
SIGNALS_LAYOUT: tuple[str, ...] = (
    "s",
    "zeta",
    "nn_weight_norm",
    "torque_cmd_nm",
    "torque_sat_nm",
    "z1",
    "z2",
    "eps_hat",
    "disturbance_est",
    "los_est_rad",
    # appended (docs/INTERFACES.md): isp_core.safety.SafetyState code, -1 without supervisor
    "safety_state",
)


def dt_ns_of(rate_hz: float) -> int:
    """Control period in integer nanoseconds; ValueError unless it is exact to 1 ns."""
    dt_ns = round(1e9 / rate_hz)
    if dt_ns <= 0 or abs(dt_ns - 1e9 / rate_hz) > 1e-6:
        raise ValueError(f"control rate {rate_hz} Hz has no integer-nanosecond period")
    return int(dt_ns)


def set_stamp(stamp: Time, t_ns: int) -> None:
    """Write ``t_ns`` [ns] into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(t_ns), 1_000_000_000)


def ns_of(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def step_of(stamp: Time, dt_ns: int) -> int:
    """Sample index ``k`` of a stamp; ValueError if it is not on the sample grid."""
    t_ns = ns_of(stamp)
    k, rem = divmod(t_ns, dt_ns)
    if rem:
        raise ValueError(f"stamp {t_ns} ns is not a multiple of the period {dt_ns} ns")
    return k


def joint_vector(msg: JointState, field: str, names: Sequence[str]) -> FloatArray | None:
    """``msg.<field>`` as a (1, 2) array in ``names`` order, or None if unusable.

    None when the field has the wrong length, the names do not match (an empty
    ``name`` list means axis order), or a value is not finite.
    """
    values = getattr(msg, field)
    if len(values) != len(names):
        return None
    if msg.name and list(msg.name) != list(names):
        if sorted(msg.name) != sorted(names) or len(msg.name) != len(names):
            return None
        order = [list(msg.name).index(n) for n in names]
        arr = np.asarray([values[i] for i in order], dtype=np.float64)
    else:
        arr = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        return None
    return arr.reshape(1, len(names))


class ClockWriter:
    """rosgraph_msgs/Clock, refilled per step."""

    def __init__(self) -> None:
        self.msg = Clock()

    def fill(self, t_ns: int) -> Clock:
        set_stamp(self.msg.clock, t_ns)
        return self.msg


class GyroWriter:
    """sensor_msgs/Imu carrying only the angular rate (gyro), per REP 145 / Imu docs.

    Orientation and linear acceleration are not provided: element 0 of their
    covariances is -1. The angular-velocity covariance is the gyro noise model's
    per-sample variance on the diagonal.
    """

    def __init__(self, variance_rad2_s2: Sequence[float], frame_id: str = GYRO_FRAME) -> None:
        msg = Imu()
        msg.header.frame_id = frame_id
        msg.orientation_covariance = [-1.0] + [0.0] * 8
        msg.linear_acceleration_covariance = [-1.0] + [0.0] * 8
        cov = [0.0] * 9
        for i in range(3):
            cov[4 * i] = float(variance_rad2_s2[i])
        msg.angular_velocity_covariance = cov
        self.msg = msg

    def fill(self, t_ns: int, omega_rad_s: FloatArray) -> Imu:
        """``omega_rad_s`` (1, 3) or (3,) in the gyro frame [rad/s]."""
        w = omega_rad_s.reshape(-1)
        set_stamp(self.msg.header.stamp, t_ns)
        av = self.msg.angular_velocity
        av.x, av.y, av.z = float(w[0]), float(w[1]), float(w[2])
        return self.msg


class JointStateWriter:
    """sensor_msgs/JointState with one of position / velocity / effort filled."""

    def __init__(self, names: Sequence[str], field: str, frame_id: str = "") -> None:
        if field not in ("position", "velocity", "effort"):
            raise ValueError(f"unknown JointState field {field!r}")
        self.msg = JointState()
        self.msg.header.frame_id = frame_id
        self.msg.name = list(names)
        self._field = field

    def fill(self, t_ns: int, values: FloatArray) -> JointState:
        set_stamp(self.msg.header.stamp, t_ns)
        setattr(self.msg, self._field, values.reshape(-1).tolist())
        return self.msg


class BaseImuWriter:
    """Base motion as sensor_msgs/Imu: exactly the fields of ``BaseSample``.

    ``orientation`` = attitude of B in G (x, y, z, w); ``angular_velocity`` = inertial
    rate of B in B; ``linear_acceleration`` = specific force in B (reads +9.81 z at
    rest, as an accelerometer). Covariances zero: the swing table's motion is exact.
    """

    def __init__(self, frame_id: str = BASE_FRAME) -> None:
        self.msg = Imu()
        self.msg.header.frame_id = frame_id

    def fill(self, t_ns: int, sample: Any) -> Imu:
        """``sample`` is an ``isp_core.disturbances.BaseSample`` with N = 1."""
        m = self.msg
        set_stamp(m.header.stamp, t_ns)
        q = sample.quat_gb_xyzw.reshape(-1)
        w = sample.omega_b_rad_s.reshape(-1)
        f = sample.specific_force_b_m_s2.reshape(-1)
        o = m.orientation
        o.x, o.y, o.z, o.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        av = m.angular_velocity
        av.x, av.y, av.z = float(w[0]), float(w[1]), float(w[2])
        la = m.linear_acceleration
        la.x, la.y, la.z = float(f[0]), float(f[1]), float(f[2])
        return m


def read_base_imu(msg: Imu) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(quat (1,4), omega (1,3), specific force (1,3)) of a base Imu, None if not finite."""
    o, w, f = msg.orientation, msg.angular_velocity, msg.linear_acceleration
    q = np.array([[o.x, o.y, o.z, o.w]])
    om = np.array([[w.x, w.y, w.z]])
    sf = np.array([[f.x, f.y, f.z]])
    if not (np.isfinite(q).all() and np.isfinite(om).all() and np.isfinite(sf).all()):
        return None
    return q, om, sf


class ReferenceWriter:
    """trajectory_msgs/JointTrajectory with one point: the reference at its stamp."""

    def __init__(self, names: Sequence[str]) -> None:
        self.msg = JointTrajectory()
        self.msg.joint_names = list(names)
        self._point = JointTrajectoryPoint()
        self._point.time_from_start = Duration(sec=0, nanosec=0)
        self.msg.points = [self._point]

    def fill(self, t_ns: int, angle: FloatArray, rate: FloatArray, accel: FloatArray) -> Any:
        set_stamp(self.msg.header.stamp, t_ns)
        p = self._point
        p.positions = angle.reshape(-1).tolist()
        p.velocities = rate.reshape(-1).tolist()
        p.accelerations = accel.reshape(-1).tolist()
        self.msg.points = [p]
        return self.msg


def read_reference(
    msg: JointTrajectory, names: Sequence[str]
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(angle, rate, accel), each (1, 2) in ``names`` order; None if malformed."""
    if len(msg.points) != 1 or list(msg.joint_names) != list(names):
        return None
    p = msg.points[0]
    n = len(names)
    if len(p.positions) != n or len(p.velocities) != n or len(p.accelerations) != n:
        return None
    out = tuple(
        np.asarray(v, dtype=np.float64).reshape(1, n)
        for v in (p.positions, p.velocities, p.accelerations)
    )
    if not all(np.isfinite(a).all() for a in out):
        return None
    return out[0], out[1], out[2]


class MultiArrayWriter:
    """std_msgs/Float64MultiArray: ``[t_s, rows...]`` with a labelled (quantity, axis) layout."""

    def __init__(self, quantities: Sequence[str], axes: Sequence[str]) -> None:
        self.quantities = tuple(quantities)
        self.n_axes = len(axes)
        msg = Float64MultiArray()
        nq, na = len(quantities), len(axes)
        msg.layout.dim = [
            MultiArrayDimension(label="quantity:" + "|".join(quantities), size=nq, stride=nq * na),
            MultiArrayDimension(label="axis:" + "|".join(axes), size=na, stride=na),
        ]
        msg.layout.data_offset = 1
        self.msg = msg
        self._buf = np.zeros(1 + nq * na)

    def fill(self, t_s: float, rows: Sequence[FloatArray]) -> Float64MultiArray:
        """``rows``: one (1, n_axes) or (n_axes,) array per quantity, in layout order."""
        buf = self._buf
        buf[0] = t_s
        na = self.n_axes
        for i, row in enumerate(rows):
            buf[1 + i * na : 1 + (i + 1) * na] = row.reshape(-1)
        self.msg.data = buf.tolist()
        return self.msg


def read_multiarray(msg: Float64MultiArray) -> tuple[float, dict[str, FloatArray]]:
    """Inverse of :class:`MultiArrayWriter`: (t_s, {quantity: (n_axes,)})."""
    dims = msg.layout.dim
    names = dims[0].label.split(":", 1)[1].split("|")
    na = int(dims[1].size)
    data = np.asarray(msg.data, dtype=np.float64)
    off = int(msg.layout.data_offset)
    t_s = float(data[0]) if off >= 1 else float("nan")
    block = data[off:].reshape(len(names), na)
    return t_s, {n: block[i] for i, n in enumerate(names)}
