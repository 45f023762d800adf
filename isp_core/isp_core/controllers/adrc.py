"""Linear ADRC with a third-order extended state observer (bandwidth parametrisation).

Per axis the LOS angle is modelled as ``y_ddot = F + b0 u`` with ``F`` the total
disturbance. The linear ESO (Gao 2003; the ISP application of the paper's ref. [22])

``z1_dot = z2 + 3 w_o (y - z1)``, ``z2_dot = z3 + b0 u + 3 w_o^2 (y - z1)``,
``z3_dot = w_o^3 (y - z1)``

(all observer poles at ``-w_o``) runs on ``y = x1_hat`` (the gyro-integrated LOS
angle) and the applied torque ``u = T_u`` (so the observer sees the saturation),
and the control ``u = [x_d_ddot + w_c^2 (x_d - z1) + 2 w_c (x_d_dot - z2) - z3] / b0``
places the tracking poles at ``-w_c``. ``b0 = adrc.b0_scale * b`` with ``b`` the
nominal ``1/J`` (azimuth: the same ``b2`` as the other controllers).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .. import _controller_kernels as _kern
from .base import ControllerBase

__all__ = ["AdrcController", "eso_step"]

FloatArray = NDArray[np.float64]


def eso_step(
    z: FloatArray, y: FloatArray, b0_u: FloatArray, omega_o: float, dt: float
) -> FloatArray:
    """One explicit Euler step of the linear ESO, ``z`` shape (..., 3), returns new ``z``."""
    err = y - z[..., 0]
    out = np.empty_like(z)
    out[..., 0] = z[..., 0] + dt * (z[..., 1] + 3.0 * omega_o * err)
    out[..., 1] = z[..., 1] + dt * (z[..., 2] + b0_u + 3.0 * omega_o**2 * err)
    out[..., 2] = z[..., 2] + dt * (omega_o**3 * err)
    return out


class AdrcController(ControllerBase):
    """Linear ADRC on both axes."""

    kind = "adrc"

    def _kernel_fields(self) -> tuple[tuple[str, int], ...]:
        return (("_z", _kern.X_Z), ("_b0u", _kern.X_B0U), ("_b0", _kern.X_B0))

    def _reset_state(self) -> None:
        n = self._n
        self._z = np.zeros((n, 2, 3))
        self._z[:, :, 0] = self._est.los_rad
        self._b0u = np.zeros((n, 2))

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.adrc
        y = self._est.los_rad
        if dt > 0.0:
            self._z = eso_step(self._z, y, self._b0u, g.omega_o, dt)
        else:
            self._z[:, :, 0] = y
        _, b = self._nominal(gyro)
        b0 = g.b0_scale * b
        self._b0 = b0
        z = self._z
        u0 = xd_dd + g.omega_c**2 * (xd - z[:, :, 0]) + 2.0 * g.omega_c * (xd_d - z[:, :, 1])
        t_c: FloatArray = (u0 - z[:, :, 2]) / b0
        return t_c, {
            "z1": z[:, :, 0] - xd,
            "z2": z[:, :, 1] - xd_d,
            "disturbance_est": z[:, :, 2].copy(),
            "b_nominal": b,
        }

    def _after(self, t_c: FloatArray, t_u: FloatArray) -> None:
        self._b0u = self._b0 * t_u
