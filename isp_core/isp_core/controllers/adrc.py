"""Linear ADRC with a third-order extended state observer (bandwidth parametrisation).

Per axis the LOS angle is modelled as ``y_ddot = F + b0 u`` with ``F`` the total
disturbance. The linear ESO (Gao 2003; the ISP application of the paper's ref. [22])

``z1_dot = z2 + 3 w_o (y - z1)``, ``z2_dot = z3 + b0 u + 3 w_o^2 (y - z1)``,
``z3_dot = w_o^3 (y - z1)``

(all observer poles at ``-w_o``, explicit Euler, stable for ``w_o dt < 1``) runs on
``y = x1_hat`` (the gyro-integrated LOS angle) and the applied torque ``u = T_u`` (so
the observer sees the saturation), and the control
``u = [x_d_ddot + w_c^2 (x_d - z1) + 2 w_c (x_d_dot - z2) - z3] / b0`` places the
tracking poles at ``-w_c``. ``b0 = adrc.b0_scale * b`` with ``b`` the nominal ``1/J``
(azimuth: the same ``b2`` as the other controllers). This module owns the gains
(``adrc.*``), their packing and the compiled step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._jit import jit
from ..config import ParamSpec
from .law import O_B, O_DIST, O_TU, O_Z1, O_Z2, P_LAW, X_LAW, double_spec, gain_refused

__all__ = ["PARAM_SPECS", "AdrcGains", "adrc_axis", "after", "init_state", "pack"]

FloatArray = NDArray[np.float64]

#: Parameters ``adrc.*`` (``config/controller.yaml``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    double_spec("adrc.omega_o", "ESO bandwidth omega_o (poles at -omega_o) [rad/s]", 1e-6),
    double_spec("adrc.omega_c", "controller bandwidth w_c (kp = w_c^2, kd = 2 w_c) [rad/s]", 1e-6),
    double_spec("adrc.b0_scale", "b0 = b0_scale * nominal b (1/J) [-]", 1e-3, 1e3),
)

# ---- par (from P_LAW)
P_L1 = P_LAW  # 3 omega_o
P_L2 = P_LAW + 1  # 3 omega_o^2
P_L3 = P_LAW + 2  # omega_o^3
P_KP = P_LAW + 3  # omega_c^2
P_KD = P_LAW + 4  # 2 omega_c
P_B0S = P_LAW + 5
P_SIZE = P_LAW + 6

# ---- state (from X_LAW)
X_Z = X_LAW  # (6) ESO [axis0 z1 z2 z3, axis1 z1 z2 z3]
X_B0U = X_LAW + 6  # (2) b0 T_u of the last step
X_B0 = X_LAW + 8  # (2) b0 of the last step
X_SIZE = X_LAW + 10

#: ``(name, first column, columns)`` of the state, for inspection.
STATE_FIELDS: tuple[tuple[str, int, int], ...] = (
    ("z", X_Z, 6),
    ("b0u", X_B0U, 2),
    ("b0", X_B0, 2),
)


@dataclass(frozen=True)
class AdrcGains:
    """Linear ADRC, bandwidth parametrisation.

    Attributes
    ----------
    omega_o : float
        ESO bandwidth [rad/s].
    omega_c : float
        Controller bandwidth [rad/s].
    b0_scale : float
        ``b0 / b`` [-].
    """

    omega_o: float
    omega_c: float
    b0_scale: float

    def check(self, dt_s: float) -> None:
        """``omega_o dt < 1`` (stable explicit ESO) and ``omega_c < omega_o``.

        Parameters
        ----------
        dt_s : float
            Nominal control period [s].
        """
        if not self.omega_o * dt_s < 1.0:
            raise gain_refused(
                "omega_o * dt < 1 (adrc.omega_o; explicit ESO update stays stable)",
                f"omega_o = {self.omega_o!r}, dt = {dt_s!r}",
            )
        if not self.omega_c < self.omega_o:
            raise gain_refused(
                "omega_c < omega_o (adrc.omega_c: the observer must be faster)",
                f"omega_c = {self.omega_c!r}, omega_o = {self.omega_o!r}",
            )


def pack(g: AdrcGains) -> FloatArray:
    """The kernel's ``par`` with the ADRC slots filled (header zero), shape ``(P_SIZE,)``."""
    par = np.zeros(P_SIZE)
    par[P_L1] = 3.0 * g.omega_o
    par[P_L2] = 3.0 * g.omega_o**2
    par[P_L3] = g.omega_o**3
    par[P_KP] = g.omega_c**2
    par[P_KD] = 2.0 * g.omega_c
    par[P_B0S] = g.b0_scale
    return par


def init_state(state: FloatArray, los_rad: FloatArray) -> None:
    """The state after a reset: ``z1 = y = los_rad`` (N, 2), ``z2 = z3 = 0``, no input."""
    state[:, X_Z : X_Z + 6] = 0.0
    state[:, X_Z] = los_rad[:, 0]
    state[:, X_Z + 3] = los_rad[:, 1]
    state[:, X_B0U : X_B0U + 2] = 0.0
    state[:, X_B0 : X_B0 + 2] = 0.0


@jit
def adrc_axis(par, state, out, i, a, dt, y, xd, xd_d, xd_dd, b):  # type: ignore[no-untyped-def]
    """``T_c`` [N m] of member ``i``, axis ``a`` (ESO advanced over ``dt`` first)."""
    j = X_Z + 3 * a
    z0 = state[i, j]
    z1 = state[i, j + 1]
    z2 = state[i, j + 2]
    if dt > 0.0:
        err = y - z0
        n0 = z0 + dt * (z1 + par[P_L1] * err)
        n1 = z1 + dt * (z2 + state[i, X_B0U + a] + par[P_L2] * err)
        n2 = z2 + dt * (par[P_L3] * err)
        z0 = n0
        z1 = n1
        z2 = n2
    else:
        z0 = y
    state[i, j] = z0
    state[i, j + 1] = z1
    state[i, j + 2] = z2
    b0 = par[P_B0S] * b
    state[i, X_B0 + a] = b0
    u0 = xd_dd + par[P_KP] * (xd - z0) + par[P_KD] * (xd_d - z1)
    out[O_Z1, i, a] = z0 - xd
    out[O_Z2, i, a] = z1 - xd_d
    out[O_DIST, i, a] = z2
    out[O_B, i, a] = b
    return (u0 - z2) / b0


@jit
def after(state, out, i, a):  # type: ignore[no-untyped-def]
    """``b0 T_u``, the input the next step's ESO integrates."""
    state[i, X_B0U + a] = state[i, X_B0 + a] * out[O_TU, i, a]
