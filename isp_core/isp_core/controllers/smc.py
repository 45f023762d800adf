"""Classic sliding-mode control (the paper's "traditional SMC" comparison).

Per axis, with ``e = x1 - x_d``, ``e_dot = x2 - x_d_dot``: ``s = c e + e_dot`` and
the exponential reaching law ``s_dot = -k s - eta sw(s)`` give (nominal model
``x2_dot = f + b T``)

``T_c = (1/b) [-f + x_d_ddot - c e_dot - k s - eta sw(s)]``

with ``sw = sgn`` or the boundary-layer saturation ``sat(s / Phi)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .base import ControllerBase, switching

__all__ = ["SmcController", "smc_law"]

FloatArray = NDArray[np.float64]


def smc_law(
    f: FloatArray,
    b: FloatArray,
    e: FloatArray,
    e_dot: FloatArray,
    xd_ddot: FloatArray,
    c: float,
    k: float,
    eta: float,
    kind: str,
    boundary_layer: float,
) -> tuple[FloatArray, FloatArray]:
    """Classic SMC torque [N m] and its sliding variable ``s`` [rad/s]."""
    s = c * e + e_dot
    sw = switching(s, kind, boundary_layer)
    t_c: FloatArray = (-f + xd_ddot - c * e_dot - k * s - eta * sw) / b
    return t_c, s


class SmcController(ControllerBase):
    """Classic SMC on both axes (own tuning, same torque limit)."""

    kind = "smc"

    def _reset_state(self) -> None:
        """Stateless apart from the estimator."""

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.smc
        f, b = self._nominal(gyro)
        e = self._est.los_rad - xd
        e_dot = self._est.los_rate_rad_s - xd_d
        t_c, s = smc_law(f, b, e, e_dot, xd_dd, g.c, g.k, g.eta, g.switching, g.boundary_layer)
        return t_c, {"z1": e, "z2": e_dot, "s": s, "b_nominal": b}
