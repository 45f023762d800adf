"""Controller protocol, result object and the shared input checks.

The implementation is :class:`isp_core.controllers.controller.ControllerBase`;
this module is what a consumer of controllers (the safety supervisor, the nodes) needs.

Every controller sees only what the real one sees (``docs/CONTROLLERS.md``):
the gyro (inner-gimbal inertial rate ``omega_P`` in P, ``(N, 3)``, every step),
the encoder (joint angles ``[theta_p, theta_a]``, ``(N, 2)``, every 8th step,
``None`` otherwise) and the reference (angle, rate, acceleration per axis,
``(N, 2)`` each). Axis order: index 0 = elevation, index 1 = azimuth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SIGNAL_NAMES",
    "ControlOutput",
    "Controller",
    "Reference",
    "all_finite",
    "check_finite",
    "check_inputs",
    "check_shape",
    "shaped_inputs",
]

FloatArray = NDArray[np.float64]


#: Keys of :attr:`ControlOutput.signals`, every value ``(N, 2)`` (zeros where a
#: controller has no such quantity):
#:
#: ``z1``: angle tracking error ``x1_hat - x_d`` [rad];
#: ``z2``: rate error w.r.t. the virtual control, ``x2 - alpha1`` [rad/s];
#: ``s``: sliding variable (BSMC/BSMC-NN Eq. 35, SMC ``c e + e_dot``) [rad/s];
#: ``zeta``: anti-windup auxiliary state (Eq. 37) [rad/s];
#: ``nn_weight_norm``: Euclidean norm of the RBF weights ``||W_hat||`` [rad/s^2];
#: ``eps_hat``: adaptive approximation-error estimate (Eq. 49) [rad/s^2];
#: ``disturbance_est``: lumped disturbance estimate (NN output + eps_hat, ESO z3,
#: PID integrator in acceleration units) [rad/s^2];
#: ``los_est_rad``: estimated LOS angles ``[x1_hat, x3_hat]`` [rad];
#: ``los_rate_est_rad_s``: LOS-axis inertial rates ``[x2, x4] = [omega_Px, omega_Az]``
#: [rad/s];
#: ``b_nominal``: nominal input gain ``[b1, b2]`` [rad/s^2 per N m].
SIGNAL_NAMES: tuple[str, ...] = (
    "z1",
    "z2",
    "s",
    "zeta",
    "nn_weight_norm",
    "eps_hat",
    "disturbance_est",
    "los_est_rad",
    "los_rate_est_rad_s",
    "b_nominal",
)


@runtime_checkable
class Reference(Protocol):
    """Reference sample at one instant (what ``isp_core.trajectory`` returns).

    Attributes
    ----------
    angle_rad, rate_rad_s, accel_rad_s2 : ndarray, shape (N, 2)
        Desired LOS angle ``x_d`` [rad], its rate [rad/s] and acceleration
        [rad/s^2] per axis ``[elevation, azimuth]``.
    """

    @property
    def angle_rad(self) -> FloatArray: ...

    @property
    def rate_rad_s(self) -> FloatArray: ...

    @property
    def accel_rad_s2(self) -> FloatArray: ...


@dataclass(frozen=True)
class ControlOutput:
    """One control step's result.

    Attributes
    ----------
    torque_cmd_nm : ndarray, shape (N, 2)
        The designed law ``T_c`` before saturation [N m].
    torque_sat_nm : ndarray, shape (N, 2)
        ``T_u``: ``T_c`` clipped to ``+-motor.torque_limit_nm`` (Eq. 28), what is sent.
    signals : dict of str to ndarray (N, 2)
        Internal quantities for logging, keys :data:`SIGNAL_NAMES`.
    """

    torque_cmd_nm: FloatArray
    torque_sat_nm: FloatArray
    signals: dict[str, FloatArray]


@runtime_checkable
class Controller(Protocol):
    """What the simulation loop and the controller node call."""

    @property
    def n_batch(self) -> int: ...

    def reset(self, initial_los_rad: FloatArray, initial_joint_angles_rad: FloatArray) -> None:
        """Forget all state; the LOS estimate starts at ``initial_los_rad`` (N, 2)."""
        ...

    def step(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """Compute the torque for time ``t_s`` from the sensor samples at ``t_s``."""
        ...

    def set_gains(self, flat_params: Mapping[str, Any]) -> None:
        """Validate a full parameter set and adopt it; unchanged on refusal."""
        ...


def check_shape(arr: Any, n: int, width: int, name: str) -> FloatArray:
    """``arr`` as a float64 ``(n, width)`` array, or ValueError naming it."""
    is_f64 = type(arr) is np.ndarray and arr.dtype == np.float64
    out = arr if is_f64 else np.asarray(arr, np.float64)
    if out.shape != (n, width):
        raise ValueError(f"{name}: expected shape ({n}, {width}), got {out.shape}")
    return out


def all_finite(arr: FloatArray) -> bool:
    """Whether every element of a small array is finite.

    Per step on an (N, 2) array with N = 1: a fifth of ``np.isfinite(a).all()``'s cost.
    """
    return all(map(math.isfinite, arr.ravel().tolist()))


def check_finite(arr: FloatArray, name: str) -> None:
    """ValueError if ``arr`` holds NaN or Inf (a controller never emits NaN)."""
    # sum() of a small array is one C call; NaN/Inf anywhere make it non-finite.
    if not math.isfinite(float(np.add.reduce(arr, None))) and not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or Inf: {arr!r}")


def shaped_inputs(
    n: int, gyro_rad_s: FloatArray, encoder_rad: FloatArray | None, reference: Reference
) -> tuple[FloatArray, FloatArray | None, FloatArray, FloatArray, FloatArray]:
    """The inputs of a control step as float64 arrays, checked for shape in this order.

    Returns ``(gyro (N, 3), encoder (N, 2) or None, x_d, x_d_dot, x_d_ddot (N, 2))``;
    ``ValueError`` naming the first input of the wrong shape.
    """
    gyro = check_shape(gyro_rad_s, n, 3, "gyro_rad_s")
    enc = None if encoder_rad is None else check_shape(encoder_rad, n, 2, "encoder_rad")
    xd = check_shape(reference.angle_rad, n, 2, "reference.angle_rad")
    xd_d = check_shape(reference.rate_rad_s, n, 2, "reference.rate_rad_s")
    xd_dd = check_shape(reference.accel_rad_s2, n, 2, "reference.accel_rad_s2")
    return gyro, enc, xd, xd_d, xd_dd


def check_inputs(
    gyro: FloatArray,
    enc: FloatArray | None,
    xd: FloatArray,
    xd_d: FloatArray,
    xd_dd: FloatArray,
) -> None:
    """``ValueError`` naming the first input (in this order) that holds NaN or Inf."""
    check_finite(gyro, "gyro_rad_s")
    if enc is not None:
        check_finite(enc, "encoder_rad")
    check_finite(xd, "reference.angle_rad")
    check_finite(xd_d, "reference.rate_rad_s")
    check_finite(xd_dd, "reference.accel_rad_s2")
