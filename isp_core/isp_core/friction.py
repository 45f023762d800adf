"""Joint friction: Stribeck curve (paper Eq. 24) with a Karnopp stiction treatment.

Sign convention: :func:`stribeck_torque` returns Eq. 24 as written (positive for
positive rate, a *resistive* magnitude); the torque friction exerts on the joint
is its negative. Friction acts on the *relative* joint rate ``theta_dot`` (the
bearing's sliding speed), never on an inertial rate.

Stiction (Karnopp): inside the velocity band ``|theta_dot| < stick_band_rad_s``
friction is whatever torque keeps the joint at rest (the holding torque), up to
``M_s``; beyond ``M_s`` the joint breaks away with friction ``M_s`` opposing the
net driving torque. Outside the band the Stribeck curve applies. The plant
decides stick/slip once per integration sub-step (``docs/MODEL.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import ConfigError, ParamSpec, validate_params

__all__ = [
    "PARAM_SPECS",
    "FrictionBatch",
    "FrictionParams",
    "karnopp_friction",
    "stribeck_torque",
]

FloatArray = NDArray[np.float64]

#: Friction parameters (``config/gimbal.yaml``, section ``/**``), Table 1; both joints.
PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "friction.coulomb_nm", "double", "Coulomb friction torque M_c (Eq. 24) [N m]", 0.0, 10.0
    ),
    ParamSpec(
        "friction.static_nm",
        "double",
        "maximum static (breakaway) friction torque M_s (Eq. 24), >= M_c [N m]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "friction.viscous_nm_s_rad",
        "double",
        "viscous friction coefficient sigma (Eq. 24) [N m s/rad]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "friction.stribeck_velocity_rad_s",
        "double",
        "Stribeck velocity omega_s (Eq. 24) [rad/s]",
        1e-6,
        10.0,
    ),
    ParamSpec(
        "friction.stick_band_rad_s",
        "double",
        "Karnopp dead band: below this |joint rate| a joint may stick [rad/s]",
        1e-9,
        1.0,
    ),
)


@dataclass(frozen=True)
class FrictionParams:
    """Nominal friction of each joint (the same values at both joints, Table 1).

    Attributes
    ----------
    coulomb_nm : float
        ``M_c`` [N m].
    static_nm : float
        ``M_s`` [N m].
    viscous_nm_s_rad : float
        ``sigma`` [N m s/rad].
    stribeck_velocity_rad_s : float
        ``omega_s`` [rad/s].
    stick_band_rad_s : float
        Karnopp velocity dead band [rad/s].
    """

    coulomb_nm: float
    static_nm: float
    viscous_nm_s_rad: float
    stribeck_velocity_rad_s: float
    stick_band_rad_s: float

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> FrictionParams:
        """Build from flat parameters ``friction.*``.

        Raises
        ------
        ConfigError
            Missing/unknown/out-of-range parameter or ``M_s < M_c``.
        """
        own = {k: v for k, v in flat.items() if k.startswith("friction.")}
        p = validate_params(own, PARAM_SPECS)
        out = cls(
            coulomb_nm=p["friction.coulomb_nm"],
            static_nm=p["friction.static_nm"],
            viscous_nm_s_rad=p["friction.viscous_nm_s_rad"],
            stribeck_velocity_rad_s=p["friction.stribeck_velocity_rad_s"],
            stick_band_rad_s=p["friction.stick_band_rad_s"],
        )
        if out.static_nm < out.coulomb_nm:
            raise ConfigError(
                f"friction.static_nm: {out.static_nm} is below friction.coulomb_nm "
                f"{out.coulomb_nm} (the Stribeck curve must fall from M_s to M_c)"
            )
        return out

    def batch(self, n_batch: int, factor: ArrayLike = 1.0) -> FrictionBatch:
        """Per-member friction with ``M_c, M_s, sigma`` scaled by ``factor`` (N,) (>= 0)."""
        f = np.broadcast_to(np.asarray(factor, dtype=np.float64), (n_batch,))
        if not np.all(np.isfinite(f)) or np.any(f < 0.0):
            raise ValueError("friction factor must be finite and >= 0")
        col = f[:, None]
        return FrictionBatch(
            coulomb_nm=col * self.coulomb_nm,
            static_nm=col * self.static_nm,
            viscous_nm_s_rad=col * self.viscous_nm_s_rad,
            stribeck_velocity_rad_s=np.full((n_batch, 1), self.stribeck_velocity_rad_s),
            stick_band_rad_s=self.stick_band_rad_s,
        )


class FrictionBatch(NamedTuple):
    """Per-member friction parameters, each (N, 1) so they broadcast over both joints."""

    coulomb_nm: FloatArray
    static_nm: FloatArray
    viscous_nm_s_rad: FloatArray
    stribeck_velocity_rad_s: FloatArray
    stick_band_rad_s: float


def stribeck_torque(params: FrictionParams | FrictionBatch, rate_rad_s: ArrayLike) -> FloatArray:
    """Eq. 24: ``[M_c + (M_s - M_c) exp(-(w/w_s)^2)] sgn(w) + sigma w``.

    Parameters
    ----------
    params : FrictionParams or FrictionBatch
    rate_rad_s : array_like, shape (N, 2)
        Relative joint rates [rad/s].

    Returns
    -------
    ndarray, shape (N, 2)
        Resistive friction magnitude with the sign of the rate [N m] (0 at rest);
        the joint sees minus this.
    """
    w = np.asarray(rate_rad_s, dtype=np.float64)
    x = w / params.stribeck_velocity_rad_s
    level = params.coulomb_nm + (params.static_nm - params.coulomb_nm) * np.exp(-(x * x))
    out: FloatArray = level * np.sign(w) + params.viscous_nm_s_rad * w
    return out


def karnopp_friction(
    params: FrictionParams | FrictionBatch,
    rate_rad_s: ArrayLike,
    holding_torque_nm: ArrayLike,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Friction torque on the joint with the Karnopp stick/slip rule.

    Parameters
    ----------
    params : FrictionParams or FrictionBatch
    rate_rad_s : array_like, shape (N, 2)
        Relative joint rates [rad/s].
    holding_torque_nm : array_like, shape (N, 2)
        Friction torque that would keep each joint at zero acceleration
        (``M qdd + c = tau`` with that joint's ``qdd = 0``) [N m].

    Returns
    -------
    torque_nm : ndarray, shape (N, 2)
        Friction torque acting on the joint [N m]: ``-stribeck_torque`` outside the
        band, the holding torque clipped to ``+-M_s`` inside it.
    stuck : ndarray of bool, shape (N, 2)
        Inside the band and the holding torque within ``M_s``.
    """
    w = np.asarray(rate_rad_s, dtype=np.float64)
    h = np.asarray(holding_torque_nm, dtype=np.float64)
    band = np.abs(w) < params.stick_band_rad_s
    ms = params.static_nm
    stuck = band & (np.abs(h) <= ms)
    torque = np.where(band, np.clip(h, -ms, ms), -stribeck_torque(params, w))
    return torque, stuck
