"""Classic sliding-mode control (the paper's "traditional SMC" comparison).

Per axis, with ``e = x1 - x_d``, ``e_dot = x2 - x_d_dot``: ``s = c e + e_dot`` and
the exponential reaching law ``s_dot = -k s - eta sw(s)`` give (nominal model
``x2_dot = f + b T``)

``T_c = (1/b) [-f + x_d_ddot - c e_dot - k s - eta sw(s)]``

with ``sw = sgn`` or the boundary-layer saturation ``sat(s / Phi)``. This module owns
the gains (``smc.*``), their packing into the kernel's ``par`` and the compiled step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._jit import jit
from ..config import ParamSpec
from .law import (
    O_B,
    O_S,
    O_Z1,
    O_Z2,
    P_LAW,
    SWITCHING,
    X_LAW,
    choice_spec,
    double_spec,
    gain_refused,
    switch,
)

__all__ = ["PARAM_SPECS", "SmcGains", "pack", "smc_axis"]

FloatArray = NDArray[np.float64]

#: Parameters ``smc.*`` (``config/controller.yaml``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    double_spec("smc.c", "sliding-surface slope, s = c e + e_dot [1/s]"),
    double_spec("smc.k", "proportional reaching gain, s_dot = -k s - eta sw(s) [1/s]"),
    double_spec("smc.eta", "switching gain [rad/s^2]"),
    choice_spec("smc.switching", "switching function: sign or saturation s/Phi", SWITCHING),
    double_spec("smc.boundary_layer", "Phi, boundary-layer width for 'saturation' [rad/s]", 1e-9),
)

# ---- par (from P_LAW)
P_C = P_LAW
P_K = P_LAW + 1
P_ETA = P_LAW + 2
P_SAT = P_LAW + 3  # 1: sat(s / Phi), 0: sgn(s)
P_BL = P_LAW + 4
P_SIZE = P_LAW + 5

#: State columns: none beyond the estimator's.
X_SIZE = X_LAW


@dataclass(frozen=True)
class SmcGains:
    """Classic SMC: ``s = c e + e_dot``, ``s_dot = -k s - eta sw(s)``.

    Attributes
    ----------
    c : float
        Sliding-surface slope [1/s].
    k : float
        Proportional reaching gain [1/s].
    eta : float
        Switching gain [rad/s^2].
    switching : {"sign", "saturation"}
    boundary_layer : float
        ``Phi`` of ``sat(s / Phi)`` [rad/s].
    """

    c: float
    k: float
    eta: float
    switching: str
    boundary_layer: float

    def check(self) -> None:
        """Refuse gains that cannot work (``ConfigError`` naming the condition)."""
        if not self.c > 0.0:
            raise gain_refused("c > 0 (smc.c)", f"c = {self.c!r}")


def pack(g: SmcGains) -> FloatArray:
    """The kernel's ``par`` with the SMC slots filled (header zero), shape ``(P_SIZE,)``."""
    par = np.zeros(P_SIZE)
    par[P_C] = g.c
    par[P_K] = g.k
    par[P_ETA] = g.eta
    par[P_SAT] = float(g.switching == "saturation")
    par[P_BL] = g.boundary_layer
    return par


@jit
def smc_axis(par, out, i, a, x1, x2, xd, xd_d, xd_dd, f, b):  # type: ignore[no-untyped-def]
    """``T_c`` [N m] of member ``i``, axis ``a``; writes its signals into ``out``.

    ``x1, x2``: LOS angle [rad] and rate [rad/s] estimates; ``xd, xd_d, xd_dd``: the
    reference; ``f`` [rad/s^2], ``b`` [rad/s^2 per N m]: the nominal model.
    """
    c = par[P_C]
    e = x1 - xd
    e_dot = x2 - xd_d
    s = c * e + e_dot
    sw = switch(s, par[P_SAT], par[P_BL])
    out[O_Z1, i, a] = e
    out[O_Z2, i, a] = e_dot
    out[O_S, i, a] = s
    out[O_B, i, a] = b
    return (-f + xd_dd - c * e_dot - par[P_K] * s - par[P_ETA] * sw) / b
