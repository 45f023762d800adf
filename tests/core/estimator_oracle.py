"""The controllers' estimator in plain numpy: the oracle the compiled step is held to.

LOS angles (trapezoid over the LOS-axis rates), joint angles held or extrapolated
between encoder samples, joint rates by finite difference, the base rate from the gyro
(Eqs. 4-5 inverted) and the nominal ``f(t)``, ``b`` of Eq. 25, exactly as
:mod:`isp_core.controllers.estimator` describes and :mod:`isp_core.controllers.kernel`
compiles; ``controller_oracle.py`` builds on it and ``test_controllers_estimator.py``
checks it against the plant's rigid-body model.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from isp_core.controllers.estimator import NominalModel, los_axis_rates
from numpy.typing import NDArray

__all__ = ["JointEstimator", "base_rate_from_gyro", "nominal_dynamics"]

FloatArray = NDArray[np.float64]


def base_rate_from_gyro(
    gyro_rad_s: FloatArray, joint_rad: FloatArray, joint_rate_rad_s: FloatArray
) -> FloatArray:
    """Base inertial rate in B reconstructed by inverting Eqs. 4-5.

    ``omega_A = R_P^A (omega_P - [qd_p, 0, 0])``,
    ``omega_B = R_A^B (omega_A - [0, 0, qd_a])``.

    Parameters
    ----------
    gyro_rad_s : ndarray, shape (N, 3)
    joint_rad, joint_rate_rad_s : ndarray, shape (N, 2)
        Estimated ``[theta_p, theta_a]`` [rad] and rates [rad/s].

    Returns
    -------
    ndarray, shape (N, 3)
        ``omega_B`` in B [rad/s].
    """
    sp, cp = np.sin(joint_rad[:, 0]), np.cos(joint_rad[:, 0])
    sa, ca = np.sin(joint_rad[:, 1]), np.cos(joint_rad[:, 1])
    wax = gyro_rad_s[:, 0] - joint_rate_rad_s[:, 0]
    way = cp * gyro_rad_s[:, 1] - sp * gyro_rad_s[:, 2]
    waz = sp * gyro_rad_s[:, 1] + cp * gyro_rad_s[:, 2]
    out = np.empty((gyro_rad_s.shape[0], 3))
    out[:, 0] = ca * wax - sa * way
    out[:, 1] = sa * wax + ca * way
    out[:, 2] = waz - joint_rate_rad_s[:, 1]
    return out


def _nominal_core(
    k: tuple[float, ...],
    sp: Any,
    cp: Any,
    wpx: Any,
    wpy: Any,
    wpz: Any,
    qdp: Any,
    qda: Any,
) -> tuple[Any, Any, Any]:
    """``f1, f2, m11`` from plain arithmetic (works on floats and on numpy arrays alike).

    ``k`` = ``(ixx, iyy, izz, ixy, ixz, iyz, oxx, oyy, ozz, oxy, oxz, oyz)``. Same
    equations as :func:`isp_core.dynamics.dynamics_terms` with zero base acceleration,
    written in the gyro's ``omega_P`` instead of the base rate.
    """
    ixx, iyy, izz, ixy, ixz, iyz, oxx, oyy, ozz, oxy, oxz, oyz = k
    # omega_A from the gyro (Eq. 5 inverted); its frame derivative with domega_B = 0.
    wax = wpx - qdp
    way = cp * wpy - sp * wpz
    waz = sp * wpy + cp * wpz
    aax = qda * way
    aay = -qda * wax
    apy = cp * aay + qdp * wpz
    apz = -sp * aay - qdp * wpy
    hx = ixx * wpx + ixy * wpy + ixz * wpz
    hy = ixy * wpx + iyy * wpy + iyz * wpz
    hz = ixz * wpx + iyz * wpy + izz * wpz
    epx = ixx * aax + ixy * apy + ixz * apz + (wpy * hz - wpz * hy)
    epy = ixy * aax + iyy * apy + iyz * apz + (wpz * hx - wpx * hz)
    epz = ixz * aax + iyz * apy + izz * apz + (wpx * hy - wpy * hx)
    gx = oxx * wax + oxy * way + oxz * waz
    gy = oxy * wax + oyy * way + oyz * waz
    c1 = oxz * aax + oyz * aay + (wax * gy - way * gx) + sp * epy + cp * epz
    m11 = ozz + sp * (iyy * sp + iyz * cp) + cp * (iyz * sp + izz * cp)
    return aax - epx / ixx, -c1 / m11, m11


def nominal_dynamics(
    model: NominalModel,
    gyro_rad_s: FloatArray,
    joint_rad: FloatArray,
    joint_rate_rad_s: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Nominal ``f(t)`` and ``b`` of Eq. 25 for both axes.

    With ``M qdd + c = tau`` (``isp_core.dynamics``), ``x2 = omega_Px = omega_Ax + qd_p``
    and ``x4 = omega_Az = omega_Bz + qd_a``, zero base acceleration gives
    ``x2_dot = qd_a omega_Ay + qdd_p`` and ``x4_dot = qdd_a``; the diagonal of ``M``
    is kept (products of inertia couple the axes only through ``m01``, which the
    network/switching term absorbs). Hence
    ``f = [qd_a omega_Ay - c0 / m00, -c1 / m11]``, ``b = [1 / m00, g / m11]`` with
    ``g = cos(theta_p)`` (paper) or 1 (rigid body), ``|g|`` clamped below by
    ``min_cos_elevation``. The bias torques ``c`` are those of the plant's rigid-body
    model evaluated at the gyro rate, the estimated joint rates and zero base
    acceleration (the base motion is not measured).

    Parameters
    ----------
    model : NominalModel
    gyro_rad_s : ndarray, shape (N, 3)
    joint_rad, joint_rate_rad_s : ndarray, shape (N, 2)

    Returns
    -------
    f : ndarray, shape (N, 2)
        [rad/s^2].
    b : ndarray, shape (N, 2)
        [rad/s^2 per N m], always nonzero.
    """
    n = gyro_rad_s.shape[0]
    k = model.components
    f = np.empty((n, 2))
    b = np.empty((n, 2))
    if n == 1:
        # Python floats: ~10x cheaper than numpy calls on length-1 arrays.
        tp = float(joint_rad[0, 0])
        sp, cp = math.sin(tp), math.cos(tp)
        w = gyro_rad_s[0].tolist()
        qd = joint_rate_rad_s[0].tolist()
        f1, f2, m11 = _nominal_core(k, sp, cp, w[0], w[1], w[2], qd[0], qd[1])
        if model.azimuth_gain == "paper":
            g = math.copysign(max(abs(cp), model.min_cos_elevation), cp)
        else:
            g = 1.0
        if model.coupling_terms:
            f[0, 0], f[0, 1] = f1, f2
        else:
            f[0] = 0.0
        b[0, 0], b[0, 1] = 1.0 / k[0], g / m11
        return f, b
    tpa = joint_rad[:, 0]
    spa, cpa = np.sin(tpa), np.cos(tpa)
    f1a, f2a, m11a = _nominal_core(
        k,
        spa,
        cpa,
        gyro_rad_s[:, 0],
        gyro_rad_s[:, 1],
        gyro_rad_s[:, 2],
        joint_rate_rad_s[:, 0],
        joint_rate_rad_s[:, 1],
    )
    if model.azimuth_gain == "paper":
        # b2 -> 0 at theta_p = 90 deg: keep the sign, bound the magnitude away from 0.
        ga = np.copysign(np.maximum(np.abs(cpa), model.min_cos_elevation), cpa)
        b[:, 1] = ga / m11a
    else:
        b[:, 1] = 1.0 / m11a
    b[:, 0] = 1.0 / k[0]
    if model.coupling_terms:
        f[:, 0] = f1a
        f[:, 1] = f2a
    else:
        f[...] = 0.0
    return f, b


class JointEstimator:
    """LOS angles and joint state from gyro and encoder samples (batched).

    Parameters
    ----------
    n_batch : int
    extrapolate : bool
        Between encoder samples, extrapolate the joint angles with the last encoder
        rate (True) or hold the last sample (False).
    """

    def __init__(self, n_batch: int, extrapolate: bool) -> None:
        self.n_batch = n_batch
        self.extrapolate = extrapolate
        self.los_rad = np.zeros((n_batch, 2))
        self.los_rate_rad_s = np.zeros((n_batch, 2))
        self.joint_rad = np.zeros((n_batch, 2))
        self.joint_rate_rad_s = np.zeros((n_batch, 2))
        self._enc_last = np.zeros((n_batch, 2))
        self._t_enc: float | None = None
        self._t_prev: float | None = None

    def reset(self, initial_los_rad: FloatArray, initial_joint_angles_rad: FloatArray) -> None:
        """Start from the known initial LOS and joint angles, zero rates."""
        self.los_rad[...] = initial_los_rad
        self.los_rate_rad_s[...] = 0.0
        self.joint_rad[...] = initial_joint_angles_rad
        self.joint_rate_rad_s[...] = 0.0
        self._enc_last[...] = initial_joint_angles_rad
        self._t_enc = None
        self._t_prev = None

    def update(self, t_s: float, gyro_rad_s: FloatArray, encoder_rad: FloatArray | None) -> float:
        """Advance the estimate to ``t_s``; return the elapsed time since the last call [s].

        Raises
        ------
        ValueError
            If ``t_s`` does not increase.
        """
        if self._t_prev is None:
            dt = 0.0
        else:
            dt = t_s - self._t_prev
            if not dt > 0.0:
                raise ValueError(f"t_s must increase: got {t_s!r} after {self._t_prev!r}")
        if encoder_rad is not None:
            if self._t_enc is not None:
                self.joint_rate_rad_s[...] = (encoder_rad - self._enc_last) / (t_s - self._t_enc)
            self._enc_last[...] = encoder_rad
            self._t_enc = t_s
            self.joint_rad[...] = encoder_rad
        elif self.extrapolate and self._t_enc is not None:
            self.joint_rad[...] = self._enc_last + self.joint_rate_rad_s * (t_s - self._t_enc)
        rates = los_axis_rates(gyro_rad_s, self.joint_rad[:, 0])
        if dt > 0.0:
            # Trapezoid: x_hat(t_k) = x_hat(t_{k-1}) + dt (x2_{k-1} + x2_k) / 2.
            self.los_rad += (0.5 * dt) * (self.los_rate_rad_s + rates)
        self.los_rate_rad_s[...] = rates
        self._t_prev = t_s
        return dt
