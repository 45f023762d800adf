"""Cascaded PID: angle loop outside, gyro rate loop inside (the industrial baseline).

Per axis:

* angle loop: ``w_cmd = x_d_dot + kp_a (x_d - x1_hat) + ki_a int(x_d - x1_hat)``;
* rate loop on the gyro's LOS-axis rate ``x2``: ``e_r = w_cmd - x2``,
  ``T_c = kp e_r + I + D (+ x_d_ddot / b)``, ``I_dot = ki e_r`` (+ anti-windup),
  ``D``: derivative *on the measurement* through a first-order filter,
  ``tau D_dot + D = -kd x2_dot`` (backward Euler, stable for any ``dt``).

Anti-windup of the rate integrator: ``clamping`` stops integrating while the
output is saturated and the error drives it further into saturation;
``back_calculation`` adds ``k_b (T_u - T_c)`` to ``I_dot``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .. import _controller_kernels as _kern
from .base import ControllerBase

__all__ = ["CascadedPidController"]

FloatArray = NDArray[np.float64]


class CascadedPidController(ControllerBase):
    """Cascaded PID with derivative filter and anti-windup, both axes."""

    kind = "pid"

    def _kernel_fields(self) -> tuple[tuple[str, int], ...]:
        return (
            ("_i_rate", _kern.X_IR),
            ("_i_angle", _kern.X_IA),
            ("_d", _kern.X_D),
            ("_x2_prev", _kern.X_X2P),
            ("_e_rate", _kern.X_ER),
            ("_e_angle", _kern.X_EA),
            ("_t_c", _kern.X_TC),
            ("_t_u", _kern.X_TU),
        )

    def _reset_state(self) -> None:
        n = self._n
        self._i_rate = np.zeros((n, 2))  # rate integrator [N m]
        self._i_angle = np.zeros((n, 2))  # angle integrator [rad s]
        self._d = np.zeros((n, 2))  # filtered derivative term [N m]
        self._x2_prev: FloatArray | None = None
        self._e_rate = np.zeros((n, 2))
        self._e_angle = np.zeros((n, 2))
        self._t_c = np.zeros((n, 2))
        self._t_u = np.zeros((n, 2))

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.pid
        x1 = self._est.los_rad
        x2 = self._est.los_rate_rad_s
        if dt > 0.0:
            self._i_angle += dt * self._e_angle
            inc = g.rate_ki * self._e_rate
            if g.anti_windup == "back_calculation":
                inc = inc + g.back_calculation_gain * (self._t_u - self._t_c)
            elif g.anti_windup == "clamping":
                saturated = self._t_u != self._t_c
                pushing = np.sign(self._e_rate) == np.sign(self._t_c)
                inc = np.where(saturated & pushing, 0.0, inc)
            self._i_rate += dt * inc
            if self._x2_prev is not None:
                tau = g.derivative_filter_tau_s
                self._d = (tau * self._d - g.rate_kd * (x2 - self._x2_prev)) / (tau + dt)
        self._x2_prev = x2.copy()
        e_a = xd - x1
        w_cmd = xd_d + g.angle_kp * e_a + g.angle_ki * self._i_angle
        e_r = w_cmd - x2
        t_c: FloatArray = g.rate_kp * e_r + self._i_rate + self._d
        if g.accel_feedforward:
            _, b = self._nominal(gyro)
            t_c = t_c + xd_dd / b
        self._e_angle = e_a
        self._e_rate = e_r
        return t_c, {"z1": -e_a, "z2": -e_r, "disturbance_est": self._i_rate.copy()}

    def _after(self, t_c: FloatArray, t_u: FloatArray) -> None:
        self._t_c = t_c
        self._t_u = t_u

    def sync_state(self) -> None:
        super().sync_state()
        if self.backend == "kernel" and self._est._t_prev is not None:
            self._x2_prev = self._state[:, _kern.X_X2P : _kern.X_X2P + 2].copy()
