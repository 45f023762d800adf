"""Cascaded PID: angle loop outside, gyro rate loop inside (the industrial baseline).

Per axis:

* angle loop: ``w_cmd = x_d_dot + kp_a (x_d - x1_hat) + ki_a int(x_d - x1_hat)``;
* rate loop on the gyro's LOS-axis rate ``x2``: ``e_r = w_cmd - x2``,
  ``T_c = kp e_r + I + D (+ x_d_ddot / b)``, ``I_dot = ki e_r`` (+ anti-windup),
  ``D``: derivative *on the measurement* through a first-order filter,
  ``tau D_dot + D = -kd x2_dot`` (backward Euler, stable for any ``dt``).

Anti-windup of the rate integrator: ``clamping`` stops integrating while the
output is saturated and the error drives it further into saturation;
``back_calculation`` adds ``k_b (T_u - T_c)`` to ``I_dot``. This module owns the gains
(``pid.*``, per axis ``[elevation, azimuth]`` in torque units), their packing and the
compiled step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._jit import jit
from ..config import ParamSpec
from .law import (
    O_DIST,
    O_TC,
    O_TU,
    O_Z1,
    O_Z2,
    P_LAW,
    X_LAW,
    X_OVERRIDE,
    array2_spec,
    choice_spec,
    double_spec,
    gain_refused,
    sign,
)

__all__ = ["AW_CODES", "PARAM_SPECS", "PidGains", "after", "pack", "pid_axis"]

FloatArray = NDArray[np.float64]

#: Anti-windup codes (``pid.anti_windup``).
AW_CODES: dict[str, int] = {"none": 0, "clamping": 1, "back_calculation": 2}

#: Parameters ``pid.*`` (``config/controller.yaml``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    array2_spec("pid.angle_kp", "angle-loop gain per axis: rate command per angle error [1/s]"),
    array2_spec("pid.angle_ki", "angle-loop integral gain per axis [1/s^2]"),
    array2_spec("pid.rate_kp", "rate-loop proportional gain per axis [N m s/rad]"),
    array2_spec("pid.rate_ki", "rate-loop integral gain per axis [N m/rad]"),
    array2_spec("pid.rate_kd", "rate-loop derivative gain per axis (on the gyro) [N m s^2/rad]"),
    double_spec(
        "pid.derivative_filter_tau_s", "derivative first-order filter time constant [s]", 1e-6
    ),
    choice_spec(
        "pid.anti_windup",
        "rate-integrator anti-windup: none, clamping (conditional integration), back_calculation",
        ("none", "clamping", "back_calculation"),
    ),
    double_spec("pid.back_calculation_gain", "back-calculation tracking gain k_b [1/s]"),
    ParamSpec(
        "pid.accel_feedforward", "bool", "add J_nominal * reference acceleration to the torque"
    ),
)

# ---- par (from P_LAW)
P_KPA = P_LAW  # (2) angle kp
P_KIA = P_LAW + 2  # (2) angle ki
P_KP = P_LAW + 4  # (2) rate kp
P_KI = P_LAW + 6  # (2) rate ki
P_KD = P_LAW + 8  # (2) rate kd
P_TAU = P_LAW + 10
P_AW = P_LAW + 11
P_KB = P_LAW + 12
P_FF = P_LAW + 13
P_SIZE = P_LAW + 14

# ---- state (from X_LAW), per axis pairs
X_IR = X_LAW  # rate integrator [N m]
X_IA = X_LAW + 2  # angle integrator [rad s]
X_D = X_LAW + 4  # filtered derivative term [N m]
X_X2P = X_LAW + 6  # previous x2 [rad/s]
X_ER = X_LAW + 8  # last rate error
X_EA = X_LAW + 10  # last angle error
X_TC = X_LAW + 12  # last T_c
X_TU = X_LAW + 14  # last T_u
X_SIZE = X_LAW + 16

#: ``(name, first column, columns)`` of the state, for inspection.
STATE_FIELDS: tuple[tuple[str, int, int], ...] = (
    ("i_rate", X_IR, 2),
    ("i_angle", X_IA, 2),
    ("d", X_D, 2),
    ("x2_prev", X_X2P, 2),
    ("e_rate", X_ER, 2),
    ("e_angle", X_EA, 2),
    ("t_c", X_TC, 2),
    ("t_u", X_TU, 2),
)


@dataclass(frozen=True)
class PidGains:
    """Cascaded PID, per-axis arrays of shape (2,).

    Attributes
    ----------
    angle_kp [1/s], angle_ki [1/s^2], rate_kp [N m s/rad], rate_ki [N m/rad],
    rate_kd [N m s^2/rad] : ndarray, shape (2,)
    derivative_filter_tau_s : float
        [s].
    anti_windup : {"none", "clamping", "back_calculation"}
    back_calculation_gain : float
        ``k_b`` [1/s].
    accel_feedforward : bool
    """

    angle_kp: FloatArray
    angle_ki: FloatArray
    rate_kp: FloatArray
    rate_ki: FloatArray
    rate_kd: FloatArray
    derivative_filter_tau_s: float
    anti_windup: str
    back_calculation_gain: float
    accel_feedforward: bool

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> PidGains:
        """From the validated ``pid.*`` values, keys without the prefix."""
        v = dict(values)
        for key in ("angle_kp", "angle_ki", "rate_kp", "rate_ki", "rate_kd"):
            v[key] = np.asarray(v[key], dtype=np.float64)
        return cls(**v)

    def check(self) -> None:
        """Positive proportional gains of both loops (``ConfigError`` otherwise)."""
        if not np.all(self.rate_kp > 0.0):
            raise gain_refused("rate_kp > 0 (pid.rate_kp)", f"{self.rate_kp.tolist()!r}")
        if not np.all(self.angle_kp > 0.0):
            raise gain_refused("angle_kp > 0 (pid.angle_kp)", f"{self.angle_kp.tolist()!r}")


def pack(g: PidGains) -> FloatArray:
    """The kernel's ``par`` with the PID slots filled (header zero), shape ``(P_SIZE,)``."""
    par = np.zeros(P_SIZE)
    par[P_KPA : P_KPA + 2] = g.angle_kp
    par[P_KIA : P_KIA + 2] = g.angle_ki
    par[P_KP : P_KP + 2] = g.rate_kp
    par[P_KI : P_KI + 2] = g.rate_ki
    par[P_KD : P_KD + 2] = g.rate_kd
    par[P_TAU] = g.derivative_filter_tau_s
    par[P_AW] = AW_CODES[g.anti_windup]
    par[P_KB] = g.back_calculation_gain
    par[P_FF] = float(g.accel_feedforward)
    return par


@jit
def pid_axis(par, state, out, i, a, dt, x1, x2, xd, xd_d, xd_dd, b):  # type: ignore[no-untyped-def]
    """``T_c`` [N m] of member ``i``, axis ``a`` (integrators advanced over ``dt`` first)."""
    if dt > 0.0:
        # the integrators hold over an interval whose torque was not this law's (the
        # supervisor's fallback, hold or ramp): they would wind up against it
        if state[i, X_OVERRIDE] == 0.0:
            state[i, X_IA + a] += dt * state[i, X_EA + a]
            e_rate = state[i, X_ER + a]
            inc = par[P_KI + a] * e_rate
            aw = par[P_AW]
            if aw == 2.0:
                inc = inc + par[P_KB] * (state[i, X_TU + a] - state[i, X_TC + a])
            elif aw == 1.0:
                t_c_prev = state[i, X_TC + a]
                if state[i, X_TU + a] != t_c_prev and sign(e_rate) == sign(t_c_prev):
                    inc = 0.0
            state[i, X_IR + a] += dt * inc
        # dt > 0 means a step happened since reset, so x2_prev exists
        tau = par[P_TAU]
        state[i, X_D + a] = (
            tau * state[i, X_D + a] - par[P_KD + a] * (x2 - state[i, X_X2P + a])
        ) / (tau + dt)
    state[i, X_X2P + a] = x2
    e_a = xd - x1
    w_cmd = xd_d + par[P_KPA + a] * e_a + par[P_KIA + a] * state[i, X_IA + a]
    e_r = w_cmd - x2
    t_c = par[P_KP + a] * e_r + state[i, X_IR + a] + state[i, X_D + a]
    if par[P_FF] != 0.0:
        t_c = t_c + xd_dd / b
    state[i, X_EA + a] = e_a
    state[i, X_ER + a] = e_r
    out[O_Z1, i, a] = -e_a
    out[O_Z2, i, a] = -e_r
    out[O_DIST, i, a] = state[i, X_IR + a]
    return t_c


@jit
def after(state, out, i, a):  # type: ignore[no-untyped-def]
    """``T_c``, ``T_u`` the next step's anti-windup needs."""
    state[i, X_TC + a] = out[O_TC, i, a]
    state[i, X_TU + a] = out[O_TU, i, a]
