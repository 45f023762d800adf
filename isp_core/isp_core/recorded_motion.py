"""Recorded base motion: a rosbag2 base-motion stream or a CSV of base rates as a profile.

Two :class:`~isp_core.disturbances.BaseMotionProfile` subclasses that give the
recorded samples themselves instead of analytic Euler angles, so the swing-table node
(``profile.type: bag`` / ``csv_rates``) and the offline ``isp-sim`` replay the same
motion:

* :class:`BagMotionProfile` reads a bag's base motion (``profile.bag.topic``, default
  the graph's ``/isp/base/motion``) with :class:`isp_core.bag.BagReader` (pure Python,
  no rclpy): the graph's ``trajectory_msgs/msg/MultiDOFJointTrajectory`` blocks, or
  one ``sensor_msgs/msg/Imu`` per sample (a vehicle IMU, bags of this graph before
  the base motion went in blocks). A sample at a recorded stamp is that sample
  **exactly** (attitude, inertial rate, specific force); between stamps rate and
  specific force are interpolated linearly and the attitude by slerp. Run time ``t``
  reads the bag at
  ``t_first + profile.bag.start_time_s + t`` (``t_first``: first stamp of the topic).
* :class:`CsvRatesProfile` reads ``t_s, omega_{x,y,z}_rad_s`` (base inertial rate in
  B; or ``_deg_s``) and optional ``accel_z_m_s2``. The rate is linear between rows
  (exactly the file's value at a row) and the attitude is integrated from
  ``profile.csv_rates.initial_rpy_rad`` (Z-Y-X Euler, at the first row) with the
  fourth-order Magnus step for a linear rate, per interval of length ``h``::

      theta = h (w_i + w_{i+1}) / 2 + h^2 / 12 (w_i x w_{i+1}),   q_{i+1} = q_i (x) exp(theta)

  (``exp(theta)`` the quaternion of the rotation vector ``theta``, right-multiplied
  since the rate is in B). A time inside an interval uses the same step over
  ``[t_i, t]`` with the interpolated rate at ``t``, so row times give the row
  attitudes exactly. Specific force ``f_B = R_G^B [0, 0, a_z + g]``.

:func:`bag_run_params` reads the merged parameters of a run from the ``isp_params``
record ``isp_record --params-file`` stores (``isp_core.simulation.scenario_from_bag``
rebuilds the run from them, ``isp-sim --from-bag``). Workflows and commands:
``docs/BAGS.md`` ("Replay workflows"), parameters: ``docs/DISTURBANCES.md``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .bag import BagError, BagReader
from .base_motion import (
    GRAVITY_M_S2,
    BaseMotionProfile,
    BaseSeries,
    euler_to_quat,
    quat_multiply,
    read_csv_columns,
    rotvec_to_quat,
)
from .config import ParamSpec

__all__ = [
    "BASE_IMU_TYPE",
    "BASE_MOTION_TYPE",
    "PARAM_SPECS",
    "BagMotionProfile",
    "CsvRatesProfile",
    "bag_run_params",
    "make_recorded_profile",
    "slerp",
]

FloatArray = NDArray[np.float64]

#: The two message types a recorded base-motion topic may have: one IMU sample per
#: message, or the graph's blocks (docs/INTERFACES.md "Base motion").
BASE_IMU_TYPE = "sensor_msgs/msg/Imu"
BASE_MOTION_TYPE = "trajectory_msgs/msg/MultiDOFJointTrajectory"

#: The parameters of the two recorded profiles (``profile.type`` and the others'
#: parameters: :data:`isp_core.disturbances.PARAM_SPECS`, which includes these).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "profile.bag.path",
        "string",
        "rosbag2 MCAP directory (or .mcap file) whose base motion is replayed; relative to cwd",
        read_only=True,
    ),
    ParamSpec(
        "profile.bag.topic",
        "string",
        "fully qualified topic of the base motion in the bag (the graph's "
        "MultiDOFJointTrajectory blocks, or sensor_msgs/Imu)",
        read_only=True,
    ),
    ParamSpec(
        "profile.bag.start_time_s",
        "double",
        "bag time after the topic's first stamp that is played at run time 0 [s]",
        min_value=0.0,
        read_only=True,
    ),
    ParamSpec(
        "profile.bag.loop",
        "bool",
        "start over at the first sample after the last (else a bag shorter than the run "
        "is an error)",
        read_only=True,
    ),
    ParamSpec(
        "profile.bag.max_gap_factor",
        "double",
        "stamp spacing above this times the median spacing is a gap, refused [-]",
        min_value=1.0,
        read_only=True,
    ),
    ParamSpec(
        "profile.csv_rates.path",
        "string",
        "CSV file (t_s, omega_x/y/z in _rad_s or _deg_s, optional accel_z_m_s2); relative to cwd",
        read_only=True,
    ),
    ParamSpec(
        "profile.csv_rates.initial_rpy_rad",
        "double_array",
        "Z-Y-X Euler angles [roll, pitch, yaw] of the base at the first row [rad]",
        length=3,
        read_only=True,
    ),
)

# A recorded orientation farther than this from unit norm is not an attitude (an Imu
# without orientation has all zeros and orientation_covariance[0] = -1).
_UNIT_TOL = 1e-6
_DEG = math.pi / 180.0


# ----------------------------------------------------------------------------- quaternions
def slerp(q0: FloatArray, q1: FloatArray, w: FloatArray) -> FloatArray:
    """Spherical interpolation (K, 4) between unit quaternions (K, 4), weights (K,) in [0, 1].

    Takes the shorter arc (``q`` and ``-q`` are the same attitude); ``w = 0`` returns
    ``q0`` exactly.
    """
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where((dot < 0.0)[:, None], -q1, q1)
    dot = np.abs(dot)
    omega = np.arccos(np.clip(dot, -1.0, 1.0))
    so = np.sin(omega)
    near = so < 1e-9
    so_safe = np.where(near, 1.0, so)
    c0 = np.where(near, 1.0 - w, np.sin((1.0 - w) * omega) / so_safe)
    c1 = np.where(near, w, np.sin(w * omega) / so_safe)
    out = c0[:, None] * q0 + c1[:, None] * q1
    out = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where((w == 0.0)[:, None], q0, out)


def _specific_force_from_quat(quat: FloatArray, accel_z: FloatArray) -> FloatArray:
    """``R_G^B [0, 0, a_z + g]`` = ``(a_z + g)`` times the third row of ``R_B^G``."""
    x, y, z, w = (quat[..., i] for i in range(4))
    row = np.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], -1)
    return row * (accel_z + GRAVITY_M_S2)[..., None]


def _broadcast(series: tuple[FloatArray, ...], t: FloatArray, n_batch: int) -> BaseSeries:
    q, w, f = (np.ascontiguousarray(np.repeat(a[:, None, :], n_batch, axis=1)) for a in series)
    return BaseSeries(t.copy(), q, w, f)


# ----------------------------------------------------------------------------- bag
class BagMotionProfile(BaseMotionProfile):
    """Base motion replayed from a rosbag2 (MCAP) bag's base-motion or IMU stream.

    Parameters
    ----------
    path : path
        Bag directory (or ``.mcap`` file).
    topic : str
        Fully qualified topic of the base motion (``/isp/base/motion``), of type
        ``BASE_MOTION_TYPE`` or ``BASE_IMU_TYPE``.
    start_time_s : float
        Bag time, after the topic's first stamp, played at run time 0 [s].
    loop : bool
        Past the last sample start over at the first, one median sample spacing
        after the last (for periodic recordings); otherwise sampling beyond the
        recording is an error.
    max_gap_factor : float
        A stamp spacing larger than this times the median spacing is a gap (a lost
        sample): refused.

    Raises
    ------
    ValueError (BagError)
        Unusable bag, missing topic or wrong type, fewer than 2 samples, duplicate
        stamps, non-finite or non-unit orientation, a gap.

    Notes
    -----
    Samples are given at the **header stamps** (the time the sample is valid at, as
    every node of the graph stamps it), not at the log times.
    """

    def __init__(
        self,
        path: str | Path,
        topic: str,
        start_time_s: float,
        loop: bool,
        max_gap_factor: float,
    ) -> None:
        super().__init__()
        self.path = Path(path)
        if not str(path):
            raise ValueError("profile.bag.path is empty: name the bag to replay")
        if not topic.startswith("/"):
            raise ValueError(f"topic must be fully qualified (start with /), got {topic!r}")
        if not (math.isfinite(start_time_s) and start_time_s >= 0.0):
            raise ValueError(f"start_time_s must be finite and >= 0, got {start_time_s}")
        if not max_gap_factor > 1.0:
            raise ValueError(f"max_gap_factor must exceed 1, got {max_gap_factor}")
        self.topic = topic
        self.loop = loop
        stamps: list[int] = []
        rows: list[list[float]] = []
        with BagReader(self.path) as reader:
            kind = reader.require(topic).type
            if kind not in (BASE_IMU_TYPE, BASE_MOTION_TYPE):
                raise BagError(
                    f"{self.path}: topic {topic} has type {kind}, expected "
                    f"{BASE_MOTION_TYPE} or {BASE_IMU_TYPE}"
                )
            try:
                for _t, _log, msg in reader.decoded([topic]):
                    st = msg.header.stamp
                    t0 = int(st.sec) * 1_000_000_000 + int(st.nanosec)
                    if kind == BASE_IMU_TYPE:
                        o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
                        stamps.append(t0)
                        rows.append([o.x, o.y, o.z, o.w, w.x, w.y, w.z, a.x, a.y, a.z])
                        continue
                    for p in msg.points:
                        o = p.transforms[0].rotation
                        w = p.velocities[0].angular
                        a = p.accelerations[0].linear
                        d = p.time_from_start
                        stamps.append(t0 + int(d.sec) * 1_000_000_000 + int(d.nanosec))
                        rows.append([o.x, o.y, o.z, o.w, w.x, w.y, w.z, a.x, a.y, a.z])
            except (AttributeError, TypeError, IndexError) as exc:
                what = kind.rsplit("/", 1)[-1]
                raise BagError(f"{self.path}: {topic}: malformed {what} message ({exc})") from None
        where = f"{self.path}: {topic}"
        if len(stamps) < 2:
            raise ValueError(f"{where}: {len(stamps)} base samples, need at least 2")
        t_ns = np.asarray(stamps, dtype=np.int64)
        data = np.asarray(rows, dtype=np.float64)
        order = np.argsort(t_ns, kind="stable")
        t_ns, data = t_ns[order], data[order]
        dt = np.diff(t_ns)
        if np.any(dt == 0):
            i = int(np.argmax(dt == 0))
            raise ValueError(f"{where}: two samples stamped {t_ns[i] * 1e-9:.9f} s")
        if not np.all(np.isfinite(data)):
            i = int(np.argmax(~np.isfinite(data).all(axis=1)))
            raise ValueError(f"{where}: non-finite values at stamp {t_ns[i] * 1e-9:.9f} s")
        norm = np.linalg.norm(data[:, :4], axis=1)
        if np.any(np.abs(norm - 1.0) > _UNIT_TOL):
            i = int(np.argmax(np.abs(norm - 1.0) > _UNIT_TOL))
            raise ValueError(
                f"{where}: orientation at {t_ns[i] * 1e-9:.9f} s has norm {norm[i]:.6g}, not a "
                "unit quaternion (an Imu without attitude cannot drive the plant)"
            )
        median = float(np.median(dt))
        big = dt > max_gap_factor * median
        if np.any(big):
            i = int(np.argmax(big))
            raise ValueError(
                f"{where}: gap of {dt[i] * 1e-9:.6f} s after {t_ns[i] * 1e-9:.9f} s (median "
                f"spacing {median * 1e-9:.6f} s, profile.bag.max_gap_factor = {max_gap_factor:g})"
            )
        self.first_stamp_ns = int(t_ns[0])
        self.offset_ns = round(start_time_s * 1e9)
        self._rel_ns = t_ns - t_ns[0]
        self._quat = data[:, :4]
        self._omega = data[:, 4:7]
        self._force = data[:, 7:10]
        self.sample_spacing_s = median * 1e-9
        self._period_ns = int(self._rel_ns[-1]) + round(median)
        last_s = (int(self._rel_ns[-1]) - self.offset_ns) * 1e-9
        if not loop and last_s < 0.0:
            raise ValueError(
                f"{where}: start_time_s = {start_time_s:g} s is past the recording "
                f"({self._rel_ns[-1] * 1e-9:.6f} s long)"
            )
        self.start_time_s = 0.0
        self.end_time_s = None if loop else last_s

    @property
    def n_samples(self) -> int:
        """Number of recorded samples."""
        return int(self._rel_ns.shape[0])

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        raise ValueError("a recorded profile gives samples, not Euler angles")

    def _series(self, t: FloatArray, n_batch: int) -> BaseSeries:
        if n_batch < 1:
            raise ValueError(f"n_batch must be >= 1, got {n_batch}")
        if not np.all(np.isfinite(t)) or np.any(t < 0.0):
            raise ValueError("base-motion time must be finite and >= 0")
        q_ns = np.rint(t * 1e9).astype(np.int64) + self.offset_ns
        rel, quat, omega, force = self._rel_ns, self._quat, self._omega, self._force
        if self.loop:
            q_ns = np.mod(q_ns, self._period_ns)
            # the first sample again one spacing after the last (shortest-arc sign)
            q_first = quat[:1] if np.dot(quat[0], quat[-1]) >= 0.0 else -quat[:1]
            rel = np.append(rel, self._period_ns)
            quat = np.concatenate([quat, q_first])
            omega = np.concatenate([omega, omega[:1]])
            force = np.concatenate([force, force[:1]])
        elif np.any(q_ns > rel[-1]):
            need = (int(q_ns.max()) - self.offset_ns) * 1e-9
            raise ValueError(
                f"{self.path}: {self.topic} covers {self.end_time_s:.6f} s of run time "
                f"(profile.bag.start_time_s = {self.offset_ns * 1e-9:g} s) but the run needs "
                f"{need:.6f} s: the bag is shorter than the run (shorten scenario.duration_s "
                "or set profile.bag.loop)"
            )
        i1 = np.searchsorted(rel, q_ns, side="left")
        exact = rel[np.minimum(i1, rel.shape[0] - 1)] == q_ns
        i1 = np.clip(i1, 1, rel.shape[0] - 1)
        i0 = i1 - 1
        w = (q_ns - rel[i0]).astype(np.float64) / (rel[i1] - rel[i0]).astype(np.float64)
        # a stamp on a recorded sample returns that sample bit for bit
        idx = np.where(exact, np.where(rel[i1] == q_ns, i1, i0), i0)
        w = np.where(exact, 0.0, w)
        j = np.where(exact, idx, i1)
        q = slerp(quat[idx], quat[j], w)
        om = np.where(exact[:, None], omega[idx], omega[i0] + w[:, None] * (omega[i1] - omega[i0]))
        f = np.where(exact[:, None], force[idx], force[i0] + w[:, None] * (force[i1] - force[i0]))
        return _broadcast((q, om, f), t, n_batch)


# ----------------------------------------------------------------------------- CSV of rates
class CsvRatesProfile(BaseMotionProfile):
    """Base motion from a CSV of base inertial rates in B, attitude integrated (Magnus 4).

    Columns (header row, comma separated, ``#`` comments): ``t_s``; ``omega_x_rad_s``,
    ``omega_y_rad_s``, ``omega_z_rad_s`` (or ``_deg_s``); optional ``accel_z_m_s2``
    (vertical acceleration in G, linear). At least 4 rows, strictly increasing times,
    first time <= 0; sampling beyond the last row is an error.

    Parameters
    ----------
    path : path
    initial_rpy_rad : sequence of 3 float
        Z-Y-X Euler angles ``[roll, pitch, yaw]`` of the base at the first row [rad].
    """

    def __init__(self, path: str | Path, initial_rpy_rad: Sequence[float]) -> None:
        super().__init__()
        self.path = Path(path)
        if not str(path):
            raise ValueError("profile.csv_rates.path is empty: name the rate file")
        cols = read_csv_columns(self.path)
        t = cols["t_s"]
        rates = []
        for ax in "xyz":
            if f"omega_{ax}_rad_s" in cols:
                rates.append(cols[f"omega_{ax}_rad_s"])
            elif f"omega_{ax}_deg_s" in cols:
                rates.append(cols[f"omega_{ax}_deg_s"] * _DEG)
            else:
                raise ValueError(f"{self.path}: missing column omega_{ax}_rad_s (or _deg_s)")
        if t[0] > 0.0:
            raise ValueError(f"{self.path}: first time {t[0]} s must be <= 0")
        rpy = np.asarray(initial_rpy_rad, dtype=np.float64)
        if rpy.shape != (3,) or not np.all(np.isfinite(rpy)):
            raise ValueError(f"initial_rpy_rad must be 3 finite angles, got {initial_rpy_rad}")
        self._t = t
        self._omega = np.stack(rates, axis=1)
        self._az = cols.get("accel_z_m_s2", np.zeros_like(t))
        quat = np.empty((t.shape[0], 4))
        quat[0] = euler_to_quat(rpy)
        h = np.diff(t)
        steps = rotvec_to_quat(_magnus(self._omega[:-1], self._omega[1:], h))
        for i in range(h.shape[0]):
            q = quat_multiply(quat[i], steps[i])
            quat[i + 1] = q / np.linalg.norm(q)
        self._quat = quat
        self.start_time_s = float(t[0])
        self.end_time_s = float(t[-1])

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        raise ValueError("a recorded profile gives samples, not Euler angles")

    def _series(self, t: FloatArray, n_batch: int) -> BaseSeries:
        if n_batch < 1:
            raise ValueError(f"n_batch must be >= 1, got {n_batch}")
        if not np.all(np.isfinite(t)):
            raise ValueError("base-motion time contains non-finite values")
        if np.any(t < self._t[0]) or np.any(t > self._t[-1]):
            raise ValueError(
                f"{self.path}: the rate file covers [{self._t[0]:g}, {self._t[-1]:g}] s, "
                f"sampled at [{t.min():g}, {t.max():g}] s (shorter than the run)"
            )
        n = self._t.shape[0]
        i = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, n - 2)
        tau = t - self._t[i]
        h = self._t[i + 1] - self._t[i]
        w0, w1 = self._omega[i], self._omega[i + 1]
        om = w0 + (tau / h)[:, None] * (w1 - w0)
        q = quat_multiply(self._quat[i], rotvec_to_quat(_magnus(w0, om, tau)))
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        # at a row's time: that row's rate and attitude exactly (the last row included)
        row = np.minimum(np.searchsorted(self._t, t, side="left"), n - 1)
        on_row = (self._t[row] == t)[:, None]
        om = np.where(on_row, self._omega[row], om)
        q = np.where(on_row, self._quat[row], q)
        az = np.interp(t, self._t, self._az)
        return _broadcast((q, om, _specific_force_from_quat(q, az)), t, n_batch)


def _magnus(w0: FloatArray, w1: FloatArray, h: FloatArray) -> FloatArray:
    """Rotation vector (K, 3) over an interval ``h`` (K,) with a rate linear from w0 to w1."""
    hh = h[:, None]
    return hh * 0.5 * (w0 + w1) + (hh * hh / 12.0) * np.cross(w0, w1)


# ----------------------------------------------------------------------------- factory, scenario
def make_recorded_profile(
    kind: str, p: Mapping[str, Any], duration_s: float | None = None
) -> BaseMotionProfile:
    """The ``bag`` or ``csv_rates`` profile from validated ``profile.*`` parameters.

    Called by :func:`isp_core.disturbances.make_profile` (which turns a ValueError into
    a ConfigError naming the profile). With ``duration_s`` (``scenario.duration_s``) a
    recording that ends before the run does is refused here, before any sample is used.
    """
    profile: BaseMotionProfile
    if kind == "bag":
        profile = BagMotionProfile(
            p["profile.bag.path"],
            p["profile.bag.topic"],
            p["profile.bag.start_time_s"],
            p["profile.bag.loop"],
            p["profile.bag.max_gap_factor"],
        )
    elif kind == "csv_rates":
        profile = CsvRatesProfile(
            p["profile.csv_rates.path"], p["profile.csv_rates.initial_rpy_rad"]
        )
    else:
        raise ValueError(f"not a recorded profile type: {kind!r}")
    end = profile.end_time_s
    if duration_s is not None and end is not None and end < float(duration_s) - 1e-9:
        raise ValueError(
            f"{p[f'profile.{kind}.path']}: the recording covers {end:.6f} s of run time, "
            f"shorter than the run (scenario.duration_s = {float(duration_s):g} s)"
        )
    return profile


def bag_run_params(path: str | Path) -> dict[str, Any]:
    """The merged parameters a bag's ``isp_params`` record holds (``isp_record --params-file``).

    Raises
    ------
    BagError
        Unusable bag, or no / malformed ``isp_params`` record.
    """
    with BagReader(path) as reader:
        record = reader.metadata_record("isp_params")
    if record is None:
        raise BagError(
            f"{path}: no isp_params metadata (record with `isp_record --params-file ...`, "
            "or run_graph(..., bag_dir=...))"
        )
    try:
        return {k: json.loads(v) for k, v in record.items()}
    except ValueError:
        raise BagError(f"{path}: isp_params metadata is not JSON") from None
