"""What the controller knows beyond its sensors: LOS angles, joint state, nominal model.

The controller measures only the gyro (``omega_P`` in P, 1 kHz) and the encoders
(joint angles, 125 Hz, quantised). Everything else is estimated here:

* LOS angles ``[x1, x3]``: the known initial LOS (``scenario.initial_los_rad``,
  where the reference starts too) plus the trapezoidal integral of the LOS-axis
  inertial rates ``[x2, x4] = [omega_Px, omega_Az]`` (paper Eq. 25:
  ``x1_dot = x2``, ``x3_dot = x4``);
* ``omega_Az = sin(theta_p) omega_Py + cos(theta_p) omega_Pz`` (Eq. 5 inverted);
* joint angles between encoder samples: held, or extrapolated with the rate of the
  last two encoder samples (``estimator.joint_propagation``); joint rates: that
  finite difference;
* the base rate (not measured) reconstructed from the gyro and the joint rates by
  inverting Eqs. 4-5; the base acceleration is taken as zero;
* the nominal model ``f(t)``, ``b`` of Eq. 25 from the same rigid-body equations as
  the plant (:func:`isp_core.dynamics.dynamics_terms`, re-written in terms of the
  gyro rate) evaluated at that estimate.

The compiled step (:mod:`isp_core.controllers.kernel`) does all of this; this module
holds what the rest of the core shares with it: the nominal model's parameters and the
LOS-axis rates (the safety supervisor's). The same estimator written in plain numpy is
the tests' oracle (``tests/core/estimator_oracle.py``). Derivations and the reasons:
``docs/CONTROLLERS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ..dynamics import GimbalInertia

__all__ = [
    "NominalModel",
    "los_axis_rates",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class NominalModel:
    """The controller's nominal plant model.

    Attributes
    ----------
    inertia : GimbalInertia
        Nominal inertia tensors (``gimbal.*``, the same numbers as the plant's).
    coupling_terms : bool
        If False, ``f(t) = 0`` (the network / switching term takes all of it).
    azimuth_gain : str
        ``"paper"``: ``b2 = cos(theta_p) / I_A`` (Eq. 25); ``"rigid_body"``:
        ``b2 = 1 / I_A`` (the azimuth motor acts about ``z_A`` directly).
    min_cos_elevation : float
        Lower bound of ``|cos(theta_p)|`` in ``b2`` (``b2 -> 0`` at 90 deg) [-].
    """

    inertia: GimbalInertia
    coupling_terms: bool
    azimuth_gain: str
    min_cos_elevation: float

    @cached_property
    def components(self) -> tuple[float, ...]:
        """``(ixx, iyy, izz, ixy, ixz, iyz, oxx, oyy, ozz, oxy, oxz, oyz)`` [kg m^2]."""
        idx = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
        jp, ja = self.inertia.inner, self.inertia.outer
        return tuple(float(jp[i, j]) for i, j in idx) + tuple(float(ja[i, j]) for i, j in idx)


def los_axis_rates(gyro_rad_s: FloatArray, theta_p_rad: FloatArray) -> FloatArray:
    """``[x2, x4] = [omega_Px, omega_Az]`` from the gyro and the elevation angle.

    Parameters
    ----------
    gyro_rad_s : ndarray, shape (N, 3)
        ``omega_P`` in P [rad/s].
    theta_p_rad : ndarray, shape (N,)
        Elevation joint angle [rad].

    Returns
    -------
    ndarray, shape (N, 2)
        [rad/s].
    """
    out = np.empty((gyro_rad_s.shape[0], 2))
    out[:, 0] = gyro_rad_s[:, 0]
    out[:, 1] = np.sin(theta_p_rad) * gyro_rad_s[:, 1] + np.cos(theta_p_rad) * gyro_rad_s[:, 2]
    return out
