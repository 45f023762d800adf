"""Backstepping sliding-mode control (paper Eqs. 31-44) and the anti-windup system (Eq. 37).

Per axis (elevation: ``x1, x2 = theta_Px^G, omega_Px``; azimuth: ``x3, x4 =
theta_Pz^G, omega_Az``), with ``x_d`` the reference:

* ``z1 = x1 - x_d``, ``alpha1 = -K1 z1 + x_d_dot`` (Eq. 31), ``z2 = x2 - alpha1``,
* ``s = c1 z1 + z2`` (Eq. 35), ``z1_dot = x2 - x_d_dot``,
  ``alpha1_dot = -K1 z1_dot + x_d_ddot``,
* ``T_c = -(1/b) [f + c1 z1_dot + z1 + h (s - zeta) - alpha1_dot + (F_bar + h phi) sgn(s)]``
  (Eq. 42), ``T_u = sat(T_c)`` (Eq. 28), ``delta_tau = T_u - T_c``,
* ``zeta_dot = -K_lambda zeta - (|b s delta_tau| + delta_tau^2 / 2) / zeta + delta_tau``
  for ``|zeta| >= mu``, else 0 (Eq. 37).

The corrected derivation is in ``docs/CONTROLLERS.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .. import _controller_kernels as _kern
from .base import ControllerBase, switching

__all__ = [
    "BacksteppingErrors",
    "BsmcController",
    "aux_rate",
    "aux_step",
    "backstepping_errors",
    "bsmc_law",
]

FloatArray = NDArray[np.float64]


class BacksteppingErrors(NamedTuple):
    """Error coordinates of Eqs. 31-36, each shaped like the inputs.

    Attributes
    ----------
    z1 : angle error ``x1 - x_d`` [rad]
    z1_dot : ``x2 - x_d_dot = z2 - K1 z1`` (Eq. 32) [rad/s]
    z2 : ``x2 - alpha1`` [rad/s]
    s : ``c1 z1 + z2`` (Eq. 35) [rad/s]
    alpha1_dot : ``-K1 z1_dot + x_d_ddot`` [rad/s^2]
    """

    z1: FloatArray
    z1_dot: FloatArray
    z2: FloatArray
    s: FloatArray
    alpha1_dot: FloatArray


def backstepping_errors(
    x1: FloatArray,
    x2: FloatArray,
    xd: FloatArray,
    xd_dot: FloatArray,
    xd_ddot: FloatArray,
    k1: float,
    c1: float,
) -> BacksteppingErrors:
    """Eqs. 31-35 for arrays of any common shape (angles [rad], rates [rad/s])."""
    z1 = x1 - xd
    z1_dot = x2 - xd_dot
    z2 = z1_dot + k1 * z1  # x2 - alpha1 with alpha1 = -K1 z1 + xd_dot
    s = c1 * z1 + z2
    alpha1_dot = xd_ddot - k1 * z1_dot
    return BacksteppingErrors(z1, z1_dot, z2, s, alpha1_dot)


def bsmc_law(
    f: FloatArray,
    b: FloatArray,
    e: BacksteppingErrors,
    zeta: FloatArray,
    c1: float,
    h: float,
    robust_term: FloatArray,
) -> FloatArray:
    """Common body of Eqs. 42 and 46: ``T_c`` [N m].

    ``T_c = -(1/b) [f + c1 z1_dot + z1 + h (s - zeta) - alpha1_dot + robust_term]``
    with ``robust_term = (F_bar + h phi) sw(s)`` (BSMC, Eq. 42) or
    ``W_hat^T Theta + eps_hat`` (BSMC-NN, Eq. 46).
    """
    bracket = f + c1 * e.z1_dot + e.z1 + h * (e.s - zeta) - e.alpha1_dot + robust_term
    out: FloatArray = -bracket / b
    return out


def aux_rate(
    zeta: FloatArray,
    s: FloatArray,
    delta_tau: FloatArray,
    b: FloatArray,
    k_lambda: float,
    mu: float,
) -> FloatArray:
    """Right-hand side of Eq. 37, literally (used for checks; the controller uses :func:`aux_step`).

    Inside the dead zone ``|zeta| < mu`` the rate is 0, so the division by ``zeta``
    happens only where ``|zeta| >= mu > 0``.

    Returns
    -------
    ndarray
        ``zeta_dot`` [rad/s^2].
    """
    active = np.abs(zeta) >= mu
    safe = np.where(active, zeta, 1.0)
    rate = -k_lambda * zeta - (np.abs(b * s * delta_tau) + 0.5 * delta_tau**2) / safe + delta_tau
    out: FloatArray = np.where(active, rate, 0.0)
    return out


def aux_step(
    zeta: FloatArray,
    s: FloatArray,
    delta_tau: FloatArray,
    b: FloatArray,
    k_lambda: float,
    mu: float,
    dt: float,
) -> FloatArray:
    """Advance Eq. 37 by ``dt`` with ``s, delta_tau, b`` held (zero-order hold).

    ``K_lambda >= 0.5 h^2 + 0.5`` makes ``K_lambda dt`` large (5000 * 1e-3 = 5 for
    h = 100), so explicit Euler would diverge. The step is split (Lie splitting):

    1. linear part ``-K_lambda zeta + delta_tau`` solved exactly:
       ``zeta' = zeta e + delta_tau (1 - e) / K_lambda``, ``e = exp(-K_lambda dt)``;
    2. singular part ``zeta_dot = -X / zeta`` (``X = |b s delta_tau| + delta_tau^2/2 >= 0``)
       solved exactly in ``w = zeta^2``: ``w_dot = -2 X``.

    If ``|zeta|`` would fall below ``mu`` (or change sign, which the continuous
    trajectory can only do through the dead zone) the state enters the dead zone,
    where ``zeta_dot = 0`` holds it for good: it stays just inside, at
    ``sign(zeta) * nextafter(mu, 0)``. No division by ``zeta`` happens at all.

    Parameters
    ----------
    zeta, s, delta_tau, b : ndarray, same shape
        Auxiliary state [rad/s], sliding variable [rad/s], ``T_u - T_c`` [N m],
        input gain [rad/s^2 per N m].
    k_lambda : float
        > 0 [1/s].
    mu : float
        > 0 [rad/s].
    dt : float
        [s].

    Returns
    -------
    ndarray
        ``zeta(t + dt)``.
    """
    active = np.abs(zeta) >= mu
    if not active.any():
        return zeta  # all in the dead zone (the usual case once zeta has decayed)
    e = math.exp(-k_lambda * dt)
    z_lin = zeta * e + delta_tau * ((1.0 - e) / k_lambda)
    x = np.abs(b * s * delta_tau) + 0.5 * delta_tau * delta_tau
    w = z_lin * z_lin - (2.0 * dt) * x
    sgn = np.copysign(1.0, zeta)
    stays_out = (w >= mu * mu) & (z_lin * sgn > 0.0)
    inside = np.nextafter(mu, 0.0)
    moved = sgn * np.where(stays_out, np.sqrt(np.where(stays_out, w, 0.0)), inside)
    out: FloatArray = np.where(active, moved, zeta)
    return out


class BsmcController(ControllerBase):
    """Backstepping SMC of Eq. 42 on both axes, with the auxiliary system of Eq. 37."""

    kind = "bsmc"

    def _kernel_fields(self) -> tuple[tuple[str, int], ...]:
        return (
            ("_zeta", _kern.X_ZETA),
            ("_s", _kern.X_S),
            ("_b", _kern.X_B),
            ("_dtau", _kern.X_DTAU),
        )

    def _reset_state(self) -> None:
        n = self._n
        self._zeta = np.full((n, 2), float(self.params.backstepping.zeta0))
        self._s = np.zeros((n, 2))
        self._b = np.ones((n, 2))
        self._dtau = np.zeros((n, 2))

    def _advance_aux(self, dt: float) -> None:
        g = self.params.backstepping
        if dt > 0.0:
            self._zeta = aux_step(self._zeta, self._s, self._dtau, self._b, g.k_lambda, g.mu, dt)

    def _robust_term(self, e: BacksteppingErrors) -> FloatArray:
        p = self.params.bsmc
        h = self.params.backstepping.h
        gain = p.f_bar + h * p.phi
        out: FloatArray = gain * switching(e.s, p.switching, p.boundary_layer)
        return out

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.backstepping
        self._advance_aux(dt)
        self._learn(dt)
        f, b = self._nominal(gyro)
        e = backstepping_errors(
            self._est.los_rad, self._est.los_rate_rad_s, xd, xd_d, xd_dd, g.k1, g.c1
        )
        robust, extra = self._robust(e)
        t_c = bsmc_law(f, b, e, self._zeta, g.c1, g.h, robust)
        self._s = e.s
        self._b = b
        sig = {"z1": e.z1, "z2": e.z2, "s": e.s, "zeta": self._zeta.copy(), "b_nominal": b}
        sig.update(extra)
        return t_c, sig

    def _robust(self, e: BacksteppingErrors) -> tuple[FloatArray, dict[str, FloatArray]]:
        return self._robust_term(e), {}

    def _learn(self, dt: float) -> None:
        """Adaptation over the last interval (BSMC-NN); nothing for BSMC."""

    def _after(self, t_c: FloatArray, t_u: FloatArray) -> None:
        self._dtau = t_u - t_c
