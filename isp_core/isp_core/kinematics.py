"""Frames, rotations and angular rates of the two-axis gimbal (paper Eqs. 1-5).

Frames (see ``docs/DESIGN.md``): inertial G (ENU), base B, outer/azimuth gimbal A
rotated from B by ``theta_a`` about ``z_B``, inner/elevation gimbal P rotated from
A by ``theta_p`` about ``x_A``. The boresight (line of sight) is ``+y_P``.

``R_X^Y`` maps the coordinates of a vector in X into Y (passive), so
``R_B^A = rot_z(theta_a)`` and ``R_A^P = rot_x(theta_p)`` exactly as Eqs. 1-2, and
``R_B^G = quat_to_matrix(quat_gb)`` rotates base coordinates into G.

Joint vectors are ``(N, 2)`` with index 0 = elevation (``theta_p``) and index 1 =
azimuth (``theta_a``); every function takes a leading batch dimension N.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "JOINT_NAMES",
    "azimuth_rate_from_gyro",
    "boresight_in_g",
    "inner_gimbal_rate",
    "joint_angles_for_los",
    "los_angles",
    "los_rates",
    "los_state",
    "matrix_to_quat",
    "outer_gimbal_rate",
    "payload_to_inertial",
    "quat_to_matrix",
    "rot_x",
    "rot_z",
]

#: Joint names in axis order (index 0 = elevation/inner, index 1 = azimuth/outer).
JOINT_NAMES: tuple[str, str] = ("elevation_joint", "azimuth_joint")

FloatArray = NDArray[np.float64]


def _batch(x: ArrayLike, width: int | None, name: str) -> FloatArray:
    """``x`` as float64 with shape ``(N,)`` (width None) or ``(N, width)``."""
    arr = np.asarray(x, dtype=np.float64)
    if width is None:
        if arr.ndim != 1:
            raise ValueError(f"{name}: expected shape (N,), got {arr.shape}")
    elif arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: expected shape (N, {width}), got {arr.shape}")
    return arr


def _same_n(*arrays: FloatArray) -> None:
    n = arrays[0].shape[0]
    if any(a.shape[0] != n for a in arrays):
        raise ValueError("batch sizes differ: " + ", ".join(str(a.shape[0]) for a in arrays))


def rot_x(angle_rad: ArrayLike) -> FloatArray:
    """Passive rotation about x, paper Eq. 2 (``R_A^P = rot_x(theta_p)``).

    Parameters
    ----------
    angle_rad : array_like, shape (N,)
        Rotation angle [rad].

    Returns
    -------
    ndarray, shape (N, 3, 3)
        ``[[1, 0, 0], [0, c, s], [0, -s, c]]``.
    """
    a = _batch(angle_rad, None, "angle_rad")
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((a.shape[0], 3, 3))
    out[:, 0, 0] = 1.0
    out[:, 1, 1] = c
    out[:, 1, 2] = s
    out[:, 2, 1] = -s
    out[:, 2, 2] = c
    return out


def rot_z(angle_rad: ArrayLike) -> FloatArray:
    """Passive rotation about z, paper Eq. 1 (``R_B^A = rot_z(theta_a)``).

    Parameters
    ----------
    angle_rad : array_like, shape (N,)
        Rotation angle [rad].

    Returns
    -------
    ndarray, shape (N, 3, 3)
        ``[[c, s, 0], [-s, c, 0], [0, 0, 1]]``.
    """
    a = _batch(angle_rad, None, "angle_rad")
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((a.shape[0], 3, 3))
    out[:, 0, 0] = c
    out[:, 0, 1] = s
    out[:, 1, 0] = -s
    out[:, 1, 1] = c
    out[:, 2, 2] = 1.0
    return out


def quat_to_matrix(quat_xyzw: ArrayLike) -> FloatArray:
    """Rotation matrix of a unit quaternion (ROS order x, y, z, w).

    For ``quat_gb`` (attitude of B in G) the result is ``R_B^G``: it rotates
    base coordinates into G (``v_G = R @ v_B``).

    Parameters
    ----------
    quat_xyzw : array_like, shape (N, 4)
        Quaternions; normalised here, a zero or non-finite one is an error.

    Returns
    -------
    ndarray, shape (N, 3, 3)
    """
    q = _batch(quat_xyzw, 4, "quat_xyzw")
    norm = np.linalg.norm(q, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise ValueError("quat_xyzw: every quaternion must be finite and nonzero")
    q = q / norm[:, None]
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((q.shape[0], 3, 3))
    out[:, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[:, 0, 1] = 2.0 * (x * y - z * w)
    out[:, 0, 2] = 2.0 * (x * z + y * w)
    out[:, 1, 0] = 2.0 * (x * y + z * w)
    out[:, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[:, 1, 2] = 2.0 * (y * z - x * w)
    out[:, 2, 0] = 2.0 * (x * z - y * w)
    out[:, 2, 1] = 2.0 * (y * z + x * w)
    out[:, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


def matrix_to_quat(matrix: ArrayLike) -> FloatArray:
    """Unit quaternion (x, y, z, w) of a rotation matrix, inverse of :func:`quat_to_matrix`.

    Uses the numerically stable branch per member (largest diagonal term) and
    returns ``w >= 0``.

    Parameters
    ----------
    matrix : array_like, shape (N, 3, 3)

    Returns
    -------
    ndarray, shape (N, 4)
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 3 or m.shape[1:] != (3, 3):
        raise ValueError(f"matrix: expected shape (N, 3, 3), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("matrix: must be finite")
    n = m.shape[0]
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    # Candidates 4*w^2, 4*x^2, 4*y^2, 4*z^2; the largest gives a well-conditioned branch.
    cand = np.stack(
        [
            1.0 + tr,
            1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2],
            1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2],
            1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2],
        ],
        axis=1,
    )
    k = np.argmax(cand, axis=1)
    s = 2.0 * np.sqrt(np.maximum(cand[np.arange(n), k], 1e-300))
    q = np.empty((n, 4))
    d21 = m[:, 2, 1] - m[:, 1, 2]
    d02 = m[:, 0, 2] - m[:, 2, 0]
    d10 = m[:, 1, 0] - m[:, 0, 1]
    s01 = m[:, 0, 1] + m[:, 1, 0]
    s02 = m[:, 0, 2] + m[:, 2, 0]
    s12 = m[:, 1, 2] + m[:, 2, 1]
    branches = [
        np.stack([d21 / s, d02 / s, d10 / s, 0.25 * s], axis=1),
        np.stack([0.25 * s, s01 / s, s02 / s, d21 / s], axis=1),
        np.stack([s01 / s, 0.25 * s, s12 / s, d02 / s], axis=1),
        np.stack([s02 / s, s12 / s, 0.25 * s, d10 / s], axis=1),
    ]
    for i, br in enumerate(branches):
        sel = k == i
        q[sel] = br[sel]
    q *= np.where(q[:, 3:4] < 0.0, -1.0, 1.0)
    out: FloatArray = q / np.linalg.norm(q, axis=1)[:, None]
    return out


def payload_to_inertial(quat_gb_xyzw: ArrayLike, joint_angles_rad: ArrayLike) -> FloatArray:
    """``R_P^G = R_B^G (R_B^A)^T (R_A^P)^T``: inner-gimbal coordinates into G.

    Parameters
    ----------
    quat_gb_xyzw : array_like, shape (N, 4)
        Base attitude in G.
    joint_angles_rad : array_like, shape (N, 2)
        ``[theta_p, theta_a]`` [rad].

    Returns
    -------
    ndarray, shape (N, 3, 3)
    """
    q = _batch(joint_angles_rad, 2, "joint_angles_rad")
    r_bg = quat_to_matrix(quat_gb_xyzw)
    _same_n(r_bg, q)
    r_ab = np.swapaxes(rot_z(q[:, 1]), 1, 2)
    r_pa = np.swapaxes(rot_x(q[:, 0]), 1, 2)
    return r_bg @ r_ab @ r_pa


def _direction_angles(b: FloatArray) -> FloatArray:
    """``[atan2(b_z, hypot(b_x, b_y)), atan2(-b_x, b_y)]`` of direction vectors (N, 3)."""
    el = np.arctan2(b[:, 2], np.hypot(b[:, 0], b[:, 1]))
    az = np.arctan2(-b[:, 0], b[:, 1])
    return np.stack([el, az], axis=1)


def boresight_in_g(quat_gb_xyzw: ArrayLike, joint_angles_rad: ArrayLike) -> FloatArray:
    """Boresight ``b = R_P^G e_y`` in G, shape (N, 3) (unit vectors)."""
    return payload_to_inertial(quat_gb_xyzw, joint_angles_rad)[:, :, 1]


def los_angles(quat_gb_xyzw: ArrayLike, joint_angles_rad: ArrayLike) -> FloatArray:
    """Line-of-sight angles in G, ``[elevation, azimuth]`` (paper ``x1``, ``x3``).

    With ``b = R_P^G e_y``: elevation ``atan2(b_z, hypot(b_x, b_y))``, azimuth
    ``atan2(-b_x, b_y)`` (DESIGN.md). Level base, joints ``[a, c]`` gives ``[a, c]``
    for ``|a| < pi/2``.

    Parameters
    ----------
    quat_gb_xyzw : array_like, shape (N, 4)
        Base attitude in G (rotates B coordinates into G).
    joint_angles_rad : array_like, shape (N, 2)
        ``[theta_p, theta_a]`` [rad].

    Returns
    -------
    ndarray, shape (N, 2)
        ``[elevation, azimuth]`` [rad], azimuth in ``(-pi, pi]``.
    """
    return _direction_angles(boresight_in_g(quat_gb_xyzw, joint_angles_rad))


def los_rates(
    quat_gb_xyzw: ArrayLike, joint_angles_rad: ArrayLike, omega_p_rad_s: ArrayLike
) -> FloatArray:
    """Time derivative of :func:`los_angles` from the inner gimbal's inertial rate.

    ``db/dt = omega_G x b`` with ``omega_G = R_P^G omega_P``; then
    ``d(el)/dt = db_z/dt / h`` and ``d(az)/dt = (b_x db_y/dt - b_y db_x/dt) / h^2``
    with ``h = hypot(b_x, b_y)`` (singular at the zenith, ``h = 0``).

    Parameters
    ----------
    quat_gb_xyzw : array_like, shape (N, 4)
    joint_angles_rad : array_like, shape (N, 2)
    omega_p_rad_s : array_like, shape (N, 3)
        Inertial angular rate of P, in P [rad/s].

    Returns
    -------
    ndarray, shape (N, 2)
        ``[d elevation/dt, d azimuth/dt]`` [rad/s].
    """
    w_p = _batch(omega_p_rad_s, 3, "omega_p_rad_s")
    r_pg = payload_to_inertial(quat_gb_xyzw, joint_angles_rad)
    _same_n(r_pg, w_p)
    b = r_pg[:, :, 1]
    w = (r_pg @ w_p[:, :, None])[:, :, 0]
    bd = np.cross(w, b)
    h2 = b[:, 0] ** 2 + b[:, 1] ** 2
    el_d = bd[:, 2] / np.sqrt(h2)
    az_d = (b[:, 0] * bd[:, 1] - b[:, 1] * bd[:, 0]) / h2
    return np.stack([el_d, az_d], axis=1)


def _rotate(quat: FloatArray, v: FloatArray) -> FloatArray:
    """``R(quat) v`` for unit quaternions (N, 4) and vectors (N, 3), without forming R."""
    u = quat[:, :3]
    w = quat[:, 3:4]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def los_state(
    quat_gb_xyzw: FloatArray, joint_angles_rad: FloatArray, omega_p_rad_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`los_angles` and :func:`los_rates` together, fast (no input checks).

    For the plant's per-step truth. Inputs as there; the quaternion must be
    normalised. Returns ``(angles (N, 2), rates (N, 2))``.
    """
    q = joint_angles_rad
    sp, cp = np.sin(q[:, 0]), np.cos(q[:, 0])
    sa, ca = np.sin(q[:, 1]), np.cos(q[:, 1])
    n = q.shape[0]
    b_b = np.empty((n, 3))
    b_b[:, 0] = -sa * cp
    b_b[:, 1] = ca * cp
    b_b[:, 2] = sp
    # omega_P in B: R_A^B R_P^A omega_P
    w = omega_p_rad_s
    way = cp * w[:, 1] - sp * w[:, 2]
    waz = sp * w[:, 1] + cp * w[:, 2]
    w_b = np.empty((n, 3))
    w_b[:, 0] = ca * w[:, 0] - sa * way
    w_b[:, 1] = sa * w[:, 0] + ca * way
    w_b[:, 2] = waz
    b = _rotate(quat_gb_xyzw, b_b)
    bd = _cross(_rotate(quat_gb_xyzw, w_b), b)
    h2 = b[:, 0] ** 2 + b[:, 1] ** 2
    rates = np.empty((n, 2))
    rates[:, 0] = bd[:, 2] / np.sqrt(h2)
    rates[:, 1] = (b[:, 0] * bd[:, 1] - b[:, 1] * bd[:, 0]) / h2
    return _direction_angles(b), rates


def joint_angles_for_los(quat_gb_xyzw: ArrayLike, los_angles_rad: ArrayLike) -> FloatArray:
    """Joint angles that point the boresight along given LOS angles in G.

    The desired boresight ``b_G = [-cos(el) sin(az), cos(el) cos(az), sin(el)]``
    is expressed in B; since ``b_B = rot_z(theta_a)^T rot_x(theta_p)^T e_y``, its
    direction angles in B are the joint angles (the principal solution,
    ``|theta_p| <= pi/2``). With a level base the joint angles equal the LOS angles.

    Parameters
    ----------
    quat_gb_xyzw : array_like, shape (N, 4)
        Base attitude in G.
    los_angles_rad : array_like, shape (N, 2)
        Desired ``[elevation, azimuth]`` in G [rad].

    Returns
    -------
    ndarray, shape (N, 2)
        ``[theta_p, theta_a]`` [rad].
    """
    los = _batch(los_angles_rad, 2, "los_angles_rad")
    r_bg = quat_to_matrix(quat_gb_xyzw)
    _same_n(r_bg, los)
    ce = np.cos(los[:, 0])
    b_g = np.stack([-ce * np.sin(los[:, 1]), ce * np.cos(los[:, 1]), np.sin(los[:, 0])], axis=1)
    b_b = np.einsum("nji,nj->ni", r_bg, b_g)  # R_G^B = (R_B^G)^T
    return _direction_angles(b_b)


def outer_gimbal_rate(
    omega_b_rad_s: ArrayLike, joint_angles_rad: ArrayLike, joint_rates_rad_s: ArrayLike
) -> FloatArray:
    """Inertial rate of the outer (azimuth) gimbal in A, Eq. 4.

    ``omega_A = R_B^A omega_B + [0, 0, theta_a_dot]``.

    Parameters
    ----------
    omega_b_rad_s : array_like, shape (N, 3)
        Base inertial rate in B [rad/s].
    joint_angles_rad, joint_rates_rad_s : array_like, shape (N, 2)
        ``[theta_p, theta_a]`` [rad] and their rates [rad/s].

    Returns
    -------
    ndarray, shape (N, 3)
    """
    w = _batch(omega_b_rad_s, 3, "omega_b_rad_s")
    q = _batch(joint_angles_rad, 2, "joint_angles_rad")
    qd = _batch(joint_rates_rad_s, 2, "joint_rates_rad_s")
    _same_n(w, q, qd)
    ca, sa = np.cos(q[:, 1]), np.sin(q[:, 1])
    return np.stack(
        [
            ca * w[:, 0] + sa * w[:, 1],
            -sa * w[:, 0] + ca * w[:, 1],
            w[:, 2] + qd[:, 1],
        ],
        axis=1,
    )


def inner_gimbal_rate(
    omega_b_rad_s: ArrayLike, joint_angles_rad: ArrayLike, joint_rates_rad_s: ArrayLike
) -> FloatArray:
    """Inertial rate of the inner (elevation) gimbal in P, Eq. 5 (what the gyro senses).

    ``omega_P = R_A^P omega_A + [theta_p_dot, 0, 0]``.

    Parameters
    ----------
    omega_b_rad_s : array_like, shape (N, 3)
        Base inertial rate in B [rad/s].
    joint_angles_rad, joint_rates_rad_s : array_like, shape (N, 2)

    Returns
    -------
    ndarray, shape (N, 3)
    """
    w_a = outer_gimbal_rate(omega_b_rad_s, joint_angles_rad, joint_rates_rad_s)
    q = np.asarray(joint_angles_rad, dtype=np.float64)
    qd = np.asarray(joint_rates_rad_s, dtype=np.float64)
    cp, sp = np.cos(q[:, 0]), np.sin(q[:, 0])
    return np.stack(
        [
            w_a[:, 0] + qd[:, 0],
            cp * w_a[:, 1] + sp * w_a[:, 2],
            -sp * w_a[:, 1] + cp * w_a[:, 2],
        ],
        axis=1,
    )


def azimuth_rate_from_gyro(omega_p_rad_s: ArrayLike, elevation_rad: ArrayLike) -> FloatArray:
    """Outer-gimbal inertial z rate ``omega_Az`` from the inner-gimbal gyro (paper ``x4``).

    Inverting Eq. 5 (``R_A^P`` is orthogonal and ``x_P = x_A``):
    ``omega_Az = sin(theta_p) omega_Py + cos(theta_p) omega_Pz``.

    Parameters
    ----------
    omega_p_rad_s : array_like, shape (N, 3)
        Inner-gimbal inertial rate in P [rad/s] (gyro reading).
    elevation_rad : array_like, shape (N,)
        Elevation joint angle ``theta_p`` [rad] (encoder).

    Returns
    -------
    ndarray, shape (N,)
        ``omega_Az`` [rad/s].
    """
    w = _batch(omega_p_rad_s, 3, "omega_p_rad_s")
    tp = _batch(elevation_rad, None, "elevation_rad")
    _same_n(w, tp)
    return np.sin(tp) * w[:, 1] + np.cos(tp) * w[:, 2]
