"""Mass-imbalance torques: CG offsets of both gimbals under gravity and base acceleration.

Both joint axes meet at one pivot. A gimbal of mass ``m`` whose CG sits at ``r``
from the pivot (in its own frame) feels, about the pivot, ``r x (m (g - a_pivot))
= r x (-m f_pivot)`` where ``f_pivot = a_pivot - g`` is the specific force at the
pivot (Euler's equation about an accelerating point). The pivot sits at
``rho`` from the base frame's origin (where :class:`BaseSample` gives the specific
force), so ``f_pivot = f_B + domega_B x rho + omega_B x (omega_B x rho)``; the last
term is the centripetal ``r0 theta_b_dot^2`` term of paper Eq. 23.

Projected on the joint axes: elevation gets the ``x_P`` component of the inner
gimbal's torque; azimuth the ``z_A`` component of the outer gimbal's torque plus
the inner gimbal's (expressed in A), as in the dynamics (``docs/MODEL.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import ParamSpec, validate_params

__all__ = [
    "PARAM_SPECS",
    "ImbalanceParams",
    "imbalance_torque",
    "pivot_specific_force",
]

FloatArray = NDArray[np.float64]

#: Imbalance parameters (``config/plant.yaml``, section ``isp_plant``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "plant.imbalance.enabled", "bool", "mass-imbalance torques on (false: ideal balance)"
    ),
    ParamSpec(
        "plant.imbalance.inner_mass_kg",
        "double",
        "mass of inner gimbal with payload (paper: 3.5 kg payload) [kg]",
        0.0,
        100.0,
    ),
    ParamSpec(
        "plant.imbalance.inner_cg_offset_m",
        "double_array",
        "inner-gimbal CG relative to the pivot, in P [m] (paper: < 3 mm)",
        -0.1,
        0.1,
        length=3,
    ),
    ParamSpec(
        "plant.imbalance.outer_mass_kg", "double", "mass of the outer gimbal [kg]", 0.0, 100.0
    ),
    ParamSpec(
        "plant.imbalance.outer_cg_offset_m",
        "double_array",
        "outer-gimbal CG relative to the pivot, in A [m]",
        -0.1,
        0.1,
        length=3,
    ),
    ParamSpec(
        "plant.imbalance.pivot_offset_b_m",
        "double_array",
        "gimbal pivot relative to the base-frame origin (base-motion reference), in B [m]",
        -10.0,
        10.0,
        length=3,
    ),
)


@dataclass(frozen=True)
class ImbalanceParams:
    """Masses and CG offsets of both gimbals, and where the pivot sits on the base.

    Attributes
    ----------
    enabled : bool
        False turns every imbalance torque off.
    inner_mass_kg : float
        ``m_P`` (inner gimbal with payload) [kg].
    inner_cg_offset_m : ndarray, shape (3,)
        CG of the inner gimbal relative to the pivot, in P [m].
    outer_mass_kg : float
        ``m_A`` [kg].
    outer_cg_offset_m : ndarray, shape (3,)
        CG of the outer gimbal relative to the pivot, in A [m].
    pivot_offset_b_m : ndarray, shape (3,)
        Pivot relative to the base-frame origin, in B [m].
    """

    enabled: bool
    inner_mass_kg: float
    inner_cg_offset_m: FloatArray
    outer_mass_kg: float
    outer_cg_offset_m: FloatArray
    pivot_offset_b_m: FloatArray

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> ImbalanceParams:
        """Build from flat parameters ``plant.imbalance.*``.

        Raises
        ------
        ConfigError
            Missing, unknown or out-of-range parameter.
        """
        own = {k: v for k, v in flat.items() if k.startswith("plant.imbalance.")}
        p = validate_params(own, PARAM_SPECS)
        pre = "plant.imbalance."
        return cls(
            enabled=p[pre + "enabled"],
            inner_mass_kg=p[pre + "inner_mass_kg"],
            inner_cg_offset_m=np.array(p[pre + "inner_cg_offset_m"]),
            outer_mass_kg=p[pre + "outer_mass_kg"],
            outer_cg_offset_m=np.array(p[pre + "outer_cg_offset_m"]),
            pivot_offset_b_m=np.array(p[pre + "pivot_offset_b_m"]),
        )


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def pivot_specific_force(
    specific_force_b_m_s2: ArrayLike,
    omega_b_rad_s: ArrayLike,
    domega_b_rad_s2: ArrayLike,
    pivot_offset_b_m: ArrayLike,
) -> FloatArray:
    """Specific force at the pivot, in B: ``f + domega x rho + omega x (omega x rho)``.

    Parameters
    ----------
    specific_force_b_m_s2 : array_like, shape (N, 3)
        Specific force at the base-frame origin, in B [m/s^2] (``+9.81 z`` at rest).
    omega_b_rad_s, domega_b_rad_s2 : array_like, shape (N, 3)
        Base inertial rate [rad/s] and its derivative [rad/s^2], in B.
    pivot_offset_b_m : array_like, shape (3,) or (N, 3)
        ``rho`` [m].

    Returns
    -------
    ndarray, shape (N, 3)
    """
    f = np.asarray(specific_force_b_m_s2, dtype=np.float64)
    w = np.asarray(omega_b_rad_s, dtype=np.float64)
    dw = np.asarray(domega_b_rad_s2, dtype=np.float64)
    rho = np.broadcast_to(np.asarray(pivot_offset_b_m, dtype=np.float64), f.shape)
    return f + _cross(dw, rho) + _cross(w, _cross(w, rho))


def imbalance_torque(
    params: ImbalanceParams,
    joint_angles_rad: ArrayLike,
    pivot_force_b_m_s2: ArrayLike,
    factor: ArrayLike = 1.0,
) -> FloatArray:
    """Imbalance torque on each joint axis, shape (N, 2) [N m].

    Parameters
    ----------
    params : ImbalanceParams
    joint_angles_rad : array_like, shape (N, 2)
        ``[theta_p, theta_a]`` [rad].
    pivot_force_b_m_s2 : array_like, shape (N, 3)
        Specific force at the pivot, in B (:func:`pivot_specific_force`) [m/s^2].
    factor : float or array_like, shape (N,)
        Scale on both CG offsets per member (``plant.perturbation.imbalance_factor``).

    Returns
    -------
    ndarray, shape (N, 2)
        ``[elevation, azimuth]`` torque about ``x_P`` and ``z_A`` [N m]; zeros if
        ``params.enabled`` is false.
    """
    q = np.asarray(joint_angles_rad, dtype=np.float64)
    f = np.asarray(pivot_force_b_m_s2, dtype=np.float64)
    if not params.enabled:
        return np.zeros_like(q)
    s, c = np.sin(q), np.cos(q)
    return _imbalance(params, s, c, f, np.asarray(factor, dtype=np.float64))


def _imbalance(
    params: ImbalanceParams,
    s: FloatArray,
    c: FloatArray,
    f: FloatArray,
    factor: FloatArray,
) -> FloatArray:
    """Core of :func:`imbalance_torque` from ``sin``/``cos`` of the joint angles (N, 2)."""
    sp, sa = s[:, 0], s[:, 1]
    cp, ca = c[:, 0], c[:, 1]
    fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
    # f in A (R_B^A = rot_z(theta_a)) and in P (R_A^P = rot_x(theta_p))
    fax = ca * fx + sa * fy
    fay = ca * fy - sa * fx
    faz = fz
    fpy = cp * fay + sp * faz
    fpz = cp * faz - sp * fay
    mp = -params.inner_mass_kg * factor
    ma = -params.outer_mass_kg * factor
    rp = params.inner_cg_offset_m
    ra = params.outer_cg_offset_m
    # tau_P = r_P x (-m_P f_P), in P
    tpx = mp * (rp[1] * fpz - rp[2] * fpy)
    tpy = mp * (rp[2] * fax - rp[0] * fpz)
    tpz = mp * (rp[0] * fpy - rp[1] * fax)
    # azimuth: z_A of r_A x (-m_A f_A) plus z_A . R_P^A tau_P = [0, sp, cp] . tau_P
    taz = ma * (ra[0] * fay - ra[1] * fax) + sp * tpy + cp * tpz
    out = np.empty((s.shape[0], 2))
    out[:, 0] = tpx
    out[:, 1] = taz
    return out
