"""Base-motion samples and the profile interface every base-motion source implements.

A profile (:class:`BaseMotionProfile`) gives the base Euler angles ``[roll, pitch, yaw]``
(Z-Y-X: ``R_B^G = Rz(yaw) Ry(pitch) Rx(roll)``), their rates and the vertical acceleration
as functions of time; :meth:`BaseMotionProfile.samples` turns them into what a vehicle IMU
reports (:class:`BaseSeries`, one :class:`BaseSample` per control step). The analytic
profiles are in :mod:`isp_core.disturbances`, the recorded ones in
:mod:`isp_core.recorded_motion`; both build on this module, which depends on numpy only.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GRAVITY_M_S2",
    "BaseGapFiller",
    "BaseMotionProfile",
    "BaseSample",
    "BaseSeries",
    "attitude_error_rad",
    "dead_reckon",
    "euler_rates_to_body",
    "euler_to_quat",
    "quat_multiply",
    "read_csv_columns",
    "rotvec_to_quat",
]

FloatArray = NDArray[np.float64]

#: Standard gravity [m/s^2] (a physical constant, not configuration).
GRAVITY_M_S2 = 9.80665


# ----------------------------------------------------------------------------- samples


@dataclass(frozen=True)
class BaseSample:
    """Base motion at one time ``t_s``, as a vehicle IMU would report it.

    Attributes
    ----------
    t_s : float
        Time [s].
    quat_gb_xyzw : ndarray, shape (N, 4)
        Attitude of B in G (rotates B coordinates into G), ROS order.
    omega_b_rad_s : ndarray, shape (N, 3)
        Inertial angular rate of B, in B [rad/s].
    specific_force_b_m_s2 : ndarray, shape (N, 3)
        Acceleration minus gravity, in B [m/s^2] (``+9.80665 z`` at rest, level).
    """

    t_s: float
    quat_gb_xyzw: FloatArray
    omega_b_rad_s: FloatArray
    specific_force_b_m_s2: FloatArray

    @property
    def batch_size(self) -> int:
        """Number of batch members N."""
        return int(self.quat_gb_xyzw.shape[0])

    @staticmethod
    def concat(samples: Sequence[BaseSample]) -> BaseSample:
        """Join samples of the same time along the batch dimension."""
        if not samples:
            raise ValueError("concat needs at least one BaseSample")
        t = samples[0].t_s
        if any(s.t_s != t for s in samples):
            raise ValueError("concat: samples must share the same t_s")
        return BaseSample(
            t,
            np.concatenate([s.quat_gb_xyzw for s in samples]),
            np.concatenate([s.omega_b_rad_s for s in samples]),
            np.concatenate([s.specific_force_b_m_s2 for s in samples]),
        )


@dataclass(frozen=True)
class BaseSeries:
    """Base motion at K times: fields (K,), (K, N, 4), (K, N, 3), (K, N, 3)."""

    t_s: FloatArray
    quat_gb_xyzw: FloatArray
    omega_b_rad_s: FloatArray
    specific_force_b_m_s2: FloatArray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def batch_size(self) -> int:
        """Number of batch members N."""
        return int(self.quat_gb_xyzw.shape[1])

    def __getitem__(self, k: int) -> BaseSample:
        return BaseSample(
            float(self.t_s[k]),
            self.quat_gb_xyzw[k],
            self.omega_b_rad_s[k],
            self.specific_force_b_m_s2[k],
        )

    @staticmethod
    def stack(samples: Sequence[BaseSample]) -> BaseSeries:
        """Stack samples (same N) along a new leading time axis."""
        if not samples:
            raise ValueError("stack needs at least one BaseSample")
        return BaseSeries(
            np.array([s.t_s for s in samples], dtype=np.float64),
            np.stack([s.quat_gb_xyzw for s in samples]),
            np.stack([s.omega_b_rad_s for s in samples]),
            np.stack([s.specific_force_b_m_s2 for s in samples]),
        )


# ----------------------------------------------------------------------------- Euler helpers


def euler_to_quat(angles_rad: ArrayLike) -> FloatArray:
    """Quaternion (x, y, z, w) of ``Rz(yaw) Ry(pitch) Rx(roll)``.

    ``angles_rad`` has shape (..., 3), ``[roll, pitch, yaw]``; the result (..., 4).
    """
    a = np.asarray(angles_rad, dtype=np.float64)
    cr, sr = np.cos(a[..., 0] / 2), np.sin(a[..., 0] / 2)
    cp, sp = np.cos(a[..., 1] / 2), np.sin(a[..., 1] / 2)
    cy, sy = np.cos(a[..., 2] / 2), np.sin(a[..., 2] / 2)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def euler_rates_to_body(angles_rad: ArrayLike, rates_rad_s: ArrayLike) -> FloatArray:
    """Body rate ``omega_B = E(angles) @ rates`` for the Z-Y-X sequence, shapes (..., 3)."""
    a = np.asarray(angles_rad, dtype=np.float64)
    d = np.asarray(rates_rad_s, dtype=np.float64)
    sr, cr = np.sin(a[..., 0]), np.cos(a[..., 0])
    sp, cp = np.sin(a[..., 1]), np.cos(a[..., 1])
    return np.stack(
        [
            d[..., 0] - d[..., 2] * sp,
            d[..., 1] * cr + d[..., 2] * sr * cp,
            -d[..., 1] * sr + d[..., 2] * cr * cp,
        ],
        axis=-1,
    )


def _specific_force(angles: FloatArray, accel_z: FloatArray) -> FloatArray:
    """``R_G^B [0, 0, a_z + g]``: the third row of ``R_B^G`` times ``a_z + g``."""
    sr, cr = np.sin(angles[..., 0]), np.cos(angles[..., 0])
    sp, cp = np.sin(angles[..., 1]), np.cos(angles[..., 1])
    fz = accel_z + GRAVITY_M_S2
    return np.stack([-sp * fz, sr * cp * fz, cr * cp * fz], axis=-1)


# ----------------------------------------------------------------------------- quaternions
def quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a (x) b`` of (..., 4) quaternions in ROS order (x, y, z, w)."""
    ax, ay, az, aw = (a[..., i] for i in range(4))
    bx, by, bz, bw = (b[..., i] for i in range(4))
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def rotvec_to_quat(theta: FloatArray) -> FloatArray:
    """Quaternion (..., 4) of rotation vectors (..., 3) [rad] (``exp(theta / 2)``)."""
    angle = np.linalg.norm(theta, axis=-1)
    half = 0.5 * angle
    # sin(a/2)/a, with its series below 1e-4 rad (error < 1e-18 there)
    small = angle < 1e-4
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([theta * k[..., None], np.cos(half)[..., None]], axis=-1)


def attitude_error_rad(quat_a_xyzw: ArrayLike, quat_b_xyzw: ArrayLike) -> FloatArray:
    """Angle of the rotation between two attitudes [rad], shapes (..., 4) -> (...).

    ``q`` and ``-q`` are the same attitude (the result is in [0, pi]); the inputs need
    not be normalised.
    """
    a = np.asarray(quat_a_xyzw, dtype=np.float64)
    b = np.asarray(quat_b_xyzw, dtype=np.float64)
    a_conj = a * np.array([-1.0, -1.0, -1.0, 1.0])
    d = quat_multiply(a_conj, b)
    # atan2 of the vector part's norm over |w|: accurate at small angles, unlike acos
    angle: FloatArray = 2.0 * np.arctan2(np.linalg.norm(d[..., :3], axis=-1), np.abs(d[..., 3]))
    return angle


def dead_reckon(
    sample: BaseSample, t_s: float, omega_end_rad_s: ArrayLike | None = None
) -> BaseSample:
    """The base at ``t_s`` extrapolated from ``sample``: rate and specific force held,
    the attitude turned at that rate.

    For a step whose base sample has not come (a real-time plant with a late base
    source). Holding the attitude as well would make the base turn in the dynamics (its
    rate) but not in the LOS angle (its attitude): the truth's LOS angle would drift
    away from the integral of its LOS rate, then jump when the samples resume.

    ``q(t) = q_k (x) exp(omega_b (t - t_k) / 2)``: ``q`` rotates B into G and
    ``omega_b`` is in B, so ``dq/dt = q (x) (omega_b, 0) / 2``, exact at a constant rate.

    Parameters
    ----------
    sample : BaseSample
        The newest base sample, batch N.
    t_s : float
        Time to extrapolate to [s] (``>= sample.t_s`` in use; any value is integrated).
    omega_end_rad_s : array_like, shape (N, 3), optional
        The rate at ``t_s`` when known: the attitude then turns at the mean of the two
        rates (the plant ramps the base rate linearly over a step; to second order).

    Returns
    -------
    BaseSample
        At ``t_s``, the same arrays for the rate and the specific force.
    """
    w = np.asarray(sample.omega_b_rad_s, dtype=np.float64)
    if omega_end_rad_s is not None:
        w = 0.5 * (w + np.asarray(omega_end_rad_s, dtype=np.float64))
    turn = rotvec_to_quat(w * (t_s - sample.t_s))
    quat = quat_multiply(np.asarray(sample.quat_gb_xyzw, dtype=np.float64), turn)
    return BaseSample(t_s, quat, sample.omega_b_rad_s, sample.specific_force_b_m_s2)


class BaseGapFiller:
    """The base samples a real-time plant integrates when its base source comes late.

    Over a gap each missing sample is dead-reckoned (:func:`dead_reckon`) from the one
    before. When the source's samples resume, their attitude is turned by the rotation
    the gap accumulated (``offset``, in G: ``q = offset (x) q_source``) so that the
    attitude the plant integrates stays continuous. A jump back to the source's
    attitude would move the truth's LOS angle by the dead-reckoning error, while the
    gimbal's inertial rate (the gyro) did not: a tracking error no controller could see
    or correct. A left (G-frame) offset keeps ``dq/dt = q (x) (omega_b, 0) / 2`` with
    the source's rate. With no gap the source's samples pass through unchanged (the
    same objects): a plant that never waits on a late sample integrates exactly the
    offline loop's base motion.

    Parameters
    ----------
    first : BaseSample
        The source's sample of the first step.
    """

    __slots__ = (
        "_reckoning",
        "current",
        "filled",
        "max_resync_rad",
        "offset",
        "resyncs",
    )

    def __init__(self, first: BaseSample) -> None:
        #: The sample integrated at the current step's start (its ``base_k``).
        self.current = first
        #: Samples dead-reckoned so far.
        self.filled = 0
        #: Gaps ended so far.
        self.resyncs = 0
        #: The largest attitude a gap accumulated [rad].
        self.max_resync_rad = 0.0
        #: The G-frame rotation applied to the source's attitude, (N, 4), or None.
        self.offset: FloatArray | None = None
        self._reckoning = False

    @property
    def offset_rad(self) -> float:
        """Angle of :attr:`offset` [rad] (the largest over the batch; 0 without one)."""
        if self.offset is None:
            return 0.0
        return float(np.max(attitude_error_rad(self.offset, np.array([0.0, 0.0, 0.0, 1.0]))))

    def next(self, sample: BaseSample | None, t_s: float) -> BaseSample:
        """The sample to integrate at the current step's end ``t_s``, from the source's
        ``sample`` there (None: it has not come); it becomes :attr:`current`."""
        if sample is None:
            self.filled += 1
            self._reckoning = True
            out = dead_reckon(self.current, t_s)
        else:
            if self._reckoning:
                self._reckoning = False
                self.resyncs += 1
                # the step ramps the rate from the held one to the source's: the
                # attitude turns at their mean (a jump at the held rate: 51 urad of
                # LOS drift after a 100 ms gap in Case 1)
                guess = dead_reckon(self.current, t_s, sample.omega_b_rad_s).quat_gb_xyzw
                src = np.asarray(sample.quat_gb_xyzw, dtype=np.float64)
                src = src / np.linalg.norm(src, axis=-1, keepdims=True)
                seen = src if self.offset is None else quat_multiply(self.offset, src)
                self.max_resync_rad = max(
                    self.max_resync_rad, float(np.max(attitude_error_rad(seen, guess)))
                )
                guess = guess / np.linalg.norm(guess, axis=-1, keepdims=True)
                self.offset = quat_multiply(guess, src * np.array([-1.0, -1.0, -1.0, 1.0]))
            out = sample
            if self.offset is not None:
                quat = quat_multiply(self.offset, np.asarray(sample.quat_gb_xyzw))
                out = BaseSample(
                    sample.t_s, quat, sample.omega_b_rad_s, sample.specific_force_b_m_s2
                )
        self.current = out
        return out


# ----------------------------------------------------------------------------- base class


class BaseMotionProfile:
    """Base class: subclasses implement :meth:`euler` (angles, rates, vertical accel).

    Parameters
    ----------
    heave_amplitude_m_s2, heave_frequency_hz : float
        Optional sinusoidal vertical acceleration ``A sin(2 pi f t)`` (G ``z``).
    """

    #: First and last time [s] the profile is defined at (None: unbounded).
    start_time_s: float | None = None
    end_time_s: float | None = None

    def __init__(self, heave_amplitude_m_s2: float = 0.0, heave_frequency_hz: float = 0.0) -> None:
        self.heave_amplitude_m_s2 = heave_amplitude_m_s2
        self.heave_frequency_hz = heave_frequency_hz

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Euler angles (K, N, 3) [rad], their rates (K, N, 3) [rad/s], ``a_z`` (K, N) [m/s^2]."""
        raise NotImplementedError

    def _heave(self, t: FloatArray) -> FloatArray:
        w = 2.0 * math.pi * self.heave_frequency_hz
        return self.heave_amplitude_m_s2 * np.sin(w * t)

    def _series(self, t: FloatArray, n_batch: int) -> BaseSeries:
        if n_batch < 1:
            raise ValueError(f"n_batch must be >= 1, got {n_batch}")
        if not np.all(np.isfinite(t)):
            raise ValueError("base-motion time contains non-finite values")
        lo = -math.inf if self.start_time_s is None else self.start_time_s
        hi = math.inf if self.end_time_s is None else self.end_time_s
        if np.any(t < lo - 1e-12) or np.any(t > hi + 1e-12):
            raise ValueError(
                f"{type(self).__name__}: time outside the profile's range [{lo}, {hi}] s"
            )
        ang, rates, az = self.euler(t, n_batch)
        return BaseSeries(
            t.copy(),
            euler_to_quat(ang),
            euler_rates_to_body(ang, rates),
            _specific_force(ang, az),
        )

    def sample(self, t_s: float, n_batch: int) -> BaseSample:
        """Base motion at ``t_s`` for ``n_batch`` members."""
        return self._series(np.array([float(t_s)]), n_batch)[0]

    def samples(self, n_steps: int, dt_s: float, n_batch: int = 1) -> BaseSeries:
        """Samples at ``t_k = k * dt_s``, ``k = 0 .. n_steps - 1``."""
        if n_steps < 1 or not dt_s > 0.0:
            raise ValueError(f"need n_steps >= 1 and dt_s > 0, got {n_steps}, {dt_s}")
        return self._series(np.arange(n_steps, dtype=np.float64) * dt_s, n_batch)


def read_csv_columns(path: Path) -> dict[str, FloatArray]:
    """The columns of a base-motion CSV by header name, each (K,), ``t_s`` increasing.

    Lines starting with ``#`` are comments; at least 4 data rows, all finite.

    Raises
    ------
    ValueError
        Naming the file and what is wrong with it.
    """
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read base-motion CSV: {exc.strerror}") from exc
    rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: empty base-motion CSV")
    header = [h.strip() for h in rows[0]]
    if "t_s" not in header:
        raise ValueError(f"{path}: header must contain t_s, got {header}")
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: duplicate column names in {header}")
    data = rows[1:]
    if len(data) < 4:
        raise ValueError(f"{path}: need at least 4 data rows, got {len(data)}")
    values = np.empty((len(data), len(header)))
    for i, row in enumerate(data):
        if len(row) != len(header):
            raise ValueError(f"{path}: line {i + 2} has {len(row)} fields, expected {len(header)}")
        try:
            values[i] = [float(x) for x in row]
        except ValueError as exc:
            raise ValueError(f"{path}: line {i + 2}: not a number ({exc})") from exc
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{path}: non-finite values")
    cols = {h: values[:, j] for j, h in enumerate(header)}
    if np.any(np.diff(cols["t_s"]) <= 0.0):
        raise ValueError(f"{path}: t_s must be strictly increasing")
    return cols
