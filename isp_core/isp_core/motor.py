"""Torque motor and drive of each joint (paper Eqs. 20-22, Table 1).

The controller commands a torque; the drive turns it into a current command
``i_c = T_c / K_T`` limited to the drive's torque limit, and can apply at most the
supply voltage ``+-V`` across the winding: ``L di/dt + R i + K_b w = u`` (Eq. 22)
with ``w`` the *relative* joint rate (rotor against stator). With ``L = 0`` the
current is algebraic and the applied torque is the command clipped to

``max(-T_lim, K_T (-V - K_b w) / R) <= T <= min(T_lim, K_T (V - K_b w) / R)``

(sign-aware: back-EMF takes voltage headroom in the direction of motion and gives
it in the other). If the back-EMF alone exceeds the headroom (``lo > hi``) the
upper/lower voltage bound wins, which is what a saturated H-bridge does.

Mechanical stops (``plant.travel_limits.*``): the drive has a limit switch per stop
and refuses any torque that pushes further into an engaged stop
(:func:`cut_at_stop`); torque away from the stop passes unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import ParamSpec, validate_params

__all__ = [
    "PARAM_SPECS",
    "DriveOutput",
    "MotorParams",
    "current_step",
    "cut_at_stop",
    "drive_torque",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Motor and drive parameters (``config/gimbal.yaml``, section ``/**``), Table 1; both axes.
PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("motor.torque_constant_nm_a", "double", "torque constant K_T [N m/A]", 1e-6, 100.0),
    ParamSpec("motor.back_emf_v_s_rad", "double", "back-EMF constant K_b [V s/rad]", 0.0, 100.0),
    ParamSpec("motor.peak_voltage_v", "double", "drive supply (peak) voltage V [V]", 1e-3, 1000.0),
    ParamSpec("motor.resistance_ohm", "double", "armature resistance R_a [ohm]", 1e-6, 1e4),
    ParamSpec(
        "motor.inductance_h",
        "double",
        "armature inductance L_a; 0 = algebraic current (Eq. 22 without L) [H]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "motor.torque_limit_nm",
        "double",
        "drive torque (current) limit |T| <= T_max (Eq. 28) [N m]",
        1e-6,
        100.0,
    ),
)


@dataclass(frozen=True)
class MotorParams:
    """Motor and drive constants, the same for both axes.

    Attributes
    ----------
    torque_constant_nm_a : float
        ``K_T`` [N m/A].
    back_emf_v_s_rad : float
        ``K_b`` [V s/rad].
    peak_voltage_v : float
        Supply voltage ``V`` [V].
    resistance_ohm : float
        ``R_a`` [ohm].
    inductance_h : float
        ``L_a`` [H]; 0 means algebraic current.
    torque_limit_nm : float
        ``T_max`` [N m].
    """

    torque_constant_nm_a: float
    back_emf_v_s_rad: float
    peak_voltage_v: float
    resistance_ohm: float
    inductance_h: float
    torque_limit_nm: float

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> MotorParams:
        """Build from flat parameters ``motor.*``.

        Raises
        ------
        ConfigError
            Missing, unknown or out-of-range parameter.
        """
        own = {k: v for k, v in flat.items() if k.startswith("motor.")}
        p = validate_params(own, PARAM_SPECS)
        return cls(**{s.name.split(".", 1)[1]: p[s.name] for s in PARAM_SPECS})

    @property
    def voltage_torque_nm(self) -> float:
        """Stall torque the supply can push, ``K_T V / R`` [N m]."""
        return self.torque_constant_nm_a * self.peak_voltage_v / self.resistance_ohm


class DriveOutput(NamedTuple):
    """Result of :func:`drive_torque`, every field (N, 2).

    Attributes
    ----------
    torque_nm : ndarray
        Applied motor torque [N m].
    current_a : ndarray
        Winding current [A].
    voltage_v : ndarray
        Drive output voltage [V].
    torque_limited : ndarray of bool
        The drive's torque (current) limit is the active bound.
    voltage_limited : ndarray of bool
        The supply voltage (against the back-EMF) is the active bound.
    """

    torque_nm: FloatArray
    current_a: FloatArray
    voltage_v: FloatArray
    torque_limited: BoolArray
    voltage_limited: BoolArray


def _bounds(
    params: MotorParams, rate: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    k = params.torque_constant_nm_a / params.resistance_ohm
    emf = params.back_emf_v_s_rad * rate
    hi_v = k * (params.peak_voltage_v - emf)
    lo_v = k * (-params.peak_voltage_v - emf)
    t_lim = params.torque_limit_nm
    return np.maximum(lo_v, -t_lim), np.minimum(hi_v, t_lim), lo_v, hi_v


def drive_torque(
    params: MotorParams, torque_cmd_nm: ArrayLike, joint_rate_rad_s: ArrayLike
) -> DriveOutput:
    """Torque the drive applies for a command at a joint rate (algebraic current, L = 0).

    Parameters
    ----------
    params : MotorParams
    torque_cmd_nm : array_like, shape (N, 2)
        Commanded torque [N m] (finite).
    joint_rate_rad_s : array_like, shape (N, 2)
        Relative joint rates [rad/s] (back-EMF).

    Returns
    -------
    DriveOutput
    """
    cmd = np.asarray(torque_cmd_nm, dtype=np.float64)
    rate = np.asarray(joint_rate_rad_s, dtype=np.float64)
    if cmd.shape != rate.shape:
        raise ValueError(f"torque_cmd_nm {cmd.shape} and joint_rate_rad_s {rate.shape} differ")
    if not np.all(np.isfinite(cmd)):
        raise ValueError("torque_cmd_nm: must be finite")
    lo, hi, lo_v, hi_v = _bounds(params, rate)
    torque = np.minimum(np.maximum(cmd, lo), hi)
    above = cmd > hi
    below = cmd < lo
    t_lim = params.torque_limit_nm
    voltage_limited = (above & (hi_v < t_lim)) | (below & (lo_v > -t_lim))
    torque_limited = (above | below) & ~voltage_limited
    current = torque / params.torque_constant_nm_a
    voltage = params.resistance_ohm * current + params.back_emf_v_s_rad * rate
    return DriveOutput(torque, current, voltage, torque_limited, voltage_limited)


def current_step(
    params: MotorParams,
    current_a: ArrayLike,
    torque_cmd_nm: ArrayLike,
    joint_rate_rad_s: ArrayLike,
    dt_s: float,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Advance the winding current over ``dt_s`` when ``L > 0`` (exact for held inputs).

    The drive applies the voltage that would give the (torque-limited) current
    command in steady state, ``u = clip(R i_c + K_b w, -V, V)``; with ``u`` and ``w``
    held, Eq. 22 is linear with time constant ``L / R`` and is integrated exactly
    (stable at any step, unlike RK4 on a fast electrical pole).

    Parameters
    ----------
    params : MotorParams
        ``inductance_h`` must be > 0.
    current_a, torque_cmd_nm, joint_rate_rad_s : array_like, shape (N, 2)
    dt_s : float

    Returns
    -------
    current_end_a : ndarray, shape (N, 2)
        Current at the end of the interval [A].
    current_mean_a : ndarray, shape (N, 2)
        Mean current over the interval [A] (gives the mean torque).
    voltage_limited : ndarray of bool, shape (N, 2)
    """
    if params.inductance_h <= 0.0:
        raise ValueError("current_step needs motor.inductance_h > 0")
    i0 = np.asarray(current_a, dtype=np.float64)
    cmd = np.asarray(torque_cmd_nm, dtype=np.float64)
    rate = np.asarray(joint_rate_rad_s, dtype=np.float64)
    t_lim = params.torque_limit_nm
    i_cmd = np.clip(cmd, -t_lim, t_lim) / params.torque_constant_nm_a
    emf = params.back_emf_v_s_rad * rate
    u_wanted = params.resistance_ohm * i_cmd + emf
    v = params.peak_voltage_v
    u = np.clip(u_wanted, -v, v)
    i_ss = (u - emf) / params.resistance_ohm
    tau_e = params.inductance_h / params.resistance_ohm
    decay = np.exp(-dt_s / tau_e)
    i_end = i_ss + (i0 - i_ss) * decay
    i_mean = i_ss + (i0 - i_ss) * (tau_e / dt_s) * (1.0 - decay)
    return i_end, i_mean, np.abs(u_wanted) > v


def cut_at_stop(torque_cmd_nm: ArrayLike, at_upper: ArrayLike, at_lower: ArrayLike) -> FloatArray:
    """Command after the limit switches: zero where it pushes into an engaged stop.

    Parameters
    ----------
    torque_cmd_nm : array_like, shape (N, 2)
        Commanded torque [N m].
    at_upper, at_lower : array_like of bool, shape (N, 2)
        The joint is at (or beyond) its upper / lower stop.

    Returns
    -------
    ndarray, shape (N, 2)
        ``0`` where ``at_upper and cmd > 0`` or ``at_lower and cmd < 0``, else ``cmd`` [N m].
    """
    cmd = np.asarray(torque_cmd_nm, dtype=np.float64)
    up = np.asarray(at_upper, dtype=bool)
    lo = np.asarray(at_lower, dtype=bool)
    if up.shape != cmd.shape or lo.shape != cmd.shape:
        raise ValueError(
            f"torque_cmd_nm {cmd.shape}, at_upper {up.shape} and at_lower {lo.shape} differ"
        )
    into = (up & (cmd > 0.0)) | (lo & (cmd < 0.0))
    return np.where(into, 0.0, cmd)
