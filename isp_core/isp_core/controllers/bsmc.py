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

The corrected derivation is in ``docs/CONTROLLERS.md``. This module owns the
backstepping gains shared with BSMC-NN (``backstepping.*``: the part of the law both
use, :func:`advance_aux`, :func:`errors`, :func:`law`) and BSMC's own switching term
(``bsmc.*``), their packing and the compiled step :func:`bsmc_axis`.

Discretisation of Eq. 37 (:func:`aux_step`): ``K_lambda dt`` is large (explicit Euler
would diverge) and the right-hand side is singular in ``1/zeta``, so the step is split:
the linear part ``-K_lambda zeta + delta_tau`` solved exactly, the part ``-X / zeta``
(``X = |b s delta_tau| + delta_tau^2 / 2``) exactly in ``w = zeta^2``. If ``|zeta|``
would fall below ``mu`` (or change sign) the state stops just inside the dead zone, at
``sign(zeta) nextafter(mu, 0)``, where it stays. No division by ``zeta`` happens.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._jit import jit
from ..config import ParamSpec
from .law import (
    BIG,
    O_B,
    O_S,
    O_TC,
    O_TU,
    O_Z1,
    O_Z2,
    O_ZETA,
    P_LAW,
    SWITCHING,
    X_LAW,
    choice_spec,
    double_spec,
    gain_refused,
    switch,
)

__all__ = [
    "BACKSTEPPING_PARAM_SPECS",
    "PARAM_SPECS",
    "BacksteppingGains",
    "BsmcGains",
    "advance_aux",
    "after",
    "aux_decay",
    "aux_step",
    "bsmc_axis",
    "errors",
    "init_state",
    "law",
    "pack",
    "pack_backstepping",
]

FloatArray = NDArray[np.float64]

#: Parameters ``backstepping.*``, shared by BSMC and BSMC-NN (fairness).
BACKSTEPPING_PARAM_SPECS: tuple[ParamSpec, ...] = (
    double_spec("backstepping.k1", "K1, virtual-control gain of Eq. 31 [1/s]", -BIG),
    double_spec("backstepping.c1", "c1, sliding-surface slope of Eq. 35 [1/s]", -BIG),
    double_spec("backstepping.h", "h, reaching gain of Eqs. 42/46 [1/s]", -BIG),
    double_spec(
        "backstepping.k_lambda", "K_lambda, auxiliary-system decay rate of Eq. 37 [1/s]", -BIG
    ),
    double_spec("backstepping.mu", "mu, dead zone |zeta| < mu of Eq. 37 [rad/s]", 1e-12, BIG),
    double_spec(
        "backstepping.zeta0", "initial auxiliary state zeta(0) (Sec. IV-A: 0.01) [rad/s]", -BIG
    ),
)

#: Parameters ``bsmc.*`` (Eq. 42's switching part).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    double_spec("bsmc.f_bar", "F_bar, bound of the lumped disturbance F (Assumption 1) [rad/s^2]"),
    double_spec("bsmc.phi", "phi, extra switching margin in h*phi*sgn(s) of Eq. 42 [rad/s]", -BIG),
    choice_spec(
        "bsmc.switching", "switching function: sign (paper) or saturation s/Phi", SWITCHING
    ),
    double_spec("bsmc.boundary_layer", "Phi, boundary-layer width for 'saturation' [rad/s]", 1e-9),
)

# ---- par (from P_LAW): the backstepping part, then BSMC's switching term
P_K1 = P_LAW
P_C1 = P_LAW + 1
P_H = P_LAW + 2
P_KLAM = P_LAW + 3
P_MU = P_LAW + 4
P_INSIDE = P_LAW + 5  # nextafter(mu, 0): where zeta stops inside the dead zone
P_BACKSTEPPING_END = P_LAW + 6
P_SW_GAIN = P_BACKSTEPPING_END  # F_bar + h phi
P_SW_SAT = P_BACKSTEPPING_END + 1  # 1: sat(s / Phi), 0: sgn(s)
P_SW_BL = P_BACKSTEPPING_END + 2
P_SIZE = P_BACKSTEPPING_END + 3

# ---- state (from X_LAW), per axis pairs
X_ZETA = X_LAW
X_S = X_LAW + 2
X_B = X_LAW + 4
X_DTAU = X_LAW + 6
X_SIZE = X_LAW + 8

#: ``(name, first column, columns)`` of the state, for inspection.
STATE_FIELDS: tuple[tuple[str, int, int], ...] = (
    ("zeta", X_ZETA, 2),
    ("s", X_S, 2),
    ("b", X_B, 2),
    ("dtau", X_DTAU, 2),
)


@dataclass(frozen=True)
class BacksteppingGains:
    """Shared by BSMC and BSMC-NN (fairness): Eqs. 31, 35, 37, 42/46.

    Attributes
    ----------
    k1, c1, h : float
        ``K1`` (Eq. 31), ``c1`` (Eq. 35), ``h`` (Eqs. 42/46) [1/s].
    k_lambda : float
        ``K_lambda`` of Eq. 37 [1/s].
    mu : float
        Dead zone ``|zeta| < mu`` of Eq. 37 [rad/s].
    zeta0 : float
        ``zeta(0)`` [rad/s].
    """

    k1: float
    c1: float
    h: float
    k_lambda: float
    mu: float
    zeta0: float

    def check(self) -> None:
        """The stability conditions after Eq. 51 (``ConfigError`` naming the one violated)."""
        if not self.k1 > 0.0:
            raise gain_refused("K1 > 0 (backstepping.k1)", f"K1 = {self.k1!r}")
        if not self.c1 >= 0.0:
            raise gain_refused("c1 >= 0 (backstepping.c1)", f"c1 = {self.c1!r}")
        if not self.h >= 0.5:
            raise gain_refused("h >= 0.5 (backstepping.h)", f"h = {self.h!r}")
        bound = 0.5 * self.h * self.h + 0.5
        if not self.k_lambda >= bound:
            raise gain_refused(
                "K_lambda >= 0.5 h^2 + 0.5 (backstepping.k_lambda)",
                f"K_lambda = {self.k_lambda!r} < {bound!r} for h = {self.h!r}",
            )


@dataclass(frozen=True)
class BsmcGains:
    """Eq. 42's switching part: ``(F_bar + h phi) sw(s)``.

    Attributes
    ----------
    f_bar : float
        ``F_bar`` [rad/s^2].
    phi : float
        Extra margin [rad/s].
    switching : {"sign", "saturation"}
    boundary_layer : float
        ``Phi`` [rad/s].
    """

    f_bar: float
    phi: float
    switching: str
    boundary_layer: float

    def check(self) -> None:
        """``phi >= 0`` (``ConfigError`` otherwise)."""
        if not self.phi >= 0.0:
            raise gain_refused("phi >= 0 (bsmc.phi)", f"phi = {self.phi!r}")


def pack_backstepping(par: FloatArray, g: BacksteppingGains) -> None:
    """Write the backstepping slots of ``par`` (BSMC and BSMC-NN)."""
    par[P_K1] = g.k1
    par[P_C1] = g.c1
    par[P_H] = g.h
    par[P_KLAM] = g.k_lambda
    par[P_MU] = g.mu
    par[P_INSIDE] = np.nextafter(g.mu, 0.0)


def pack(g: BacksteppingGains, sw: BsmcGains) -> FloatArray:
    """The kernel's ``par`` with the BSMC slots filled (header zero), shape ``(P_SIZE,)``."""
    par = np.zeros(P_SIZE)
    pack_backstepping(par, g)
    par[P_SW_GAIN] = sw.f_bar + g.h * sw.phi
    par[P_SW_SAT] = float(sw.switching == "saturation")
    par[P_SW_BL] = sw.boundary_layer
    return par


def init_state(state: FloatArray, g: BacksteppingGains) -> None:
    """The backstepping state after a reset: ``zeta = zeta0``, ``s = 0``, ``b = 1``, no deficit."""
    state[:, X_ZETA : X_ZETA + 2] = float(g.zeta0)
    state[:, X_S : X_S + 2] = 0.0
    state[:, X_B : X_B + 2] = 1.0
    state[:, X_DTAU : X_DTAU + 2] = 0.0


@jit
def aux_step(zeta, s, dtau, b, k_lambda, mu, inside, dt, e):  # type: ignore[no-untyped-def]
    """Eq. 37 advanced by ``dt`` [s] (module docstring); ``e = exp(-k_lambda dt)``.

    ``zeta`` [rad/s], ``s`` [rad/s], ``dtau = T_u - T_c`` [N m], ``b`` [rad/s^2 per N m]
    held over the step; ``inside = nextafter(mu, 0)``. Returns the new ``zeta``.
    """
    if not abs(zeta) >= mu:
        return zeta
    z_lin = zeta * e + dtau * ((1.0 - e) / k_lambda)
    x = abs(b * s * dtau) + 0.5 * dtau * dtau
    w = z_lin * z_lin - (2.0 * dt) * x
    sgn = math.copysign(1.0, zeta)
    if w >= mu * mu and z_lin * sgn > 0.0:
        return sgn * math.sqrt(w)
    return sgn * inside


@jit
def aux_decay(par, dt):  # type: ignore[no-untyped-def]
    """``exp(-K_lambda dt)``: the same for every member, computed once per step."""
    return math.exp(-par[P_KLAM] * dt)


@jit
def advance_aux(par, state, i, a, dt, e_aux):  # type: ignore[no-untyped-def]
    """``zeta`` of member ``i``, axis ``a`` advanced over the last interval (stored)."""
    zeta = state[i, X_ZETA + a]
    if dt > 0.0:
        zeta = aux_step(
            zeta,
            state[i, X_S + a],
            state[i, X_DTAU + a],
            state[i, X_B + a],
            par[P_KLAM],
            par[P_MU],
            par[P_INSIDE],
            dt,
            e_aux,
        )
        state[i, X_ZETA + a] = zeta
    return zeta


@jit
def errors(par, x1, x2, xd, xd_d, xd_dd):  # type: ignore[no-untyped-def]
    """Eqs. 31-36: ``(z1, z1_dot, z2, s, alpha1_dot)`` of one axis."""
    k1 = par[P_K1]
    z1 = x1 - xd
    z1_dot = x2 - xd_d
    z2 = z1_dot + k1 * z1  # x2 - alpha1 with alpha1 = -K1 z1 + xd_dot
    s = par[P_C1] * z1 + z2
    alpha1_dot = xd_dd - k1 * z1_dot
    return z1, z1_dot, z2, s, alpha1_dot


@jit
def law(par, state, out, i, a, f, b, zeta, z1, z1_dot, z2, s, alpha1_dot, robust):  # type: ignore[no-untyped-def]
    """Common body of Eqs. 42 and 46: ``T_c`` [N m]; stores ``s``, ``b``, writes the signals.

    ``T_c = -(1/b) [f + c1 z1_dot + z1 + h (s - zeta) - alpha1_dot + robust]`` with
    ``robust = (F_bar + h phi) sw(s)`` (BSMC) or ``W_hat^T Theta + eps_hat`` (BSMC-NN).
    """
    bracket = f + par[P_C1] * z1_dot + z1 + par[P_H] * (s - zeta) - alpha1_dot + robust
    state[i, X_S + a] = s
    state[i, X_B + a] = b
    out[O_Z1, i, a] = z1
    out[O_Z2, i, a] = z2
    out[O_S, i, a] = s
    out[O_ZETA, i, a] = zeta
    out[O_B, i, a] = b
    return -bracket / b


@jit
def bsmc_axis(par, state, out, i, a, dt, e_aux, x1, x2, xd, xd_d, xd_dd, f, b):  # type: ignore[no-untyped-def]
    """BSMC (Eq. 42) on member ``i``, axis ``a``: ``T_c`` [N m]; ``e_aux = exp(-K_lambda dt)``."""
    zeta = advance_aux(par, state, i, a, dt, e_aux)
    z1, z1_dot, z2, s, alpha1_dot = errors(par, x1, x2, xd, xd_d, xd_dd)
    robust = par[P_SW_GAIN] * switch(s, par[P_SW_SAT], par[P_SW_BL])
    return law(par, state, out, i, a, f, b, zeta, z1, z1_dot, z2, s, alpha1_dot, robust)


@jit
def after(state, out, i, a):  # type: ignore[no-untyped-def]
    """The deficit ``delta_tau = T_u - T_c`` the next step's Eq. 37 needs."""
    state[i, X_DTAU + a] = out[O_TU, i, a] - out[O_TC, i, a]
