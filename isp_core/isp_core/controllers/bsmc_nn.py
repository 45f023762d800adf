"""BSMC-NN: backstepping SMC with an adaptive RBF network and anti-windup (Eqs. 30-51).

The law (Eq. 46) replaces Eq. 42's switching term with the network estimate of the
lumped uncertainty ``F`` (Eq. 45):

``T_c = -(1/b) [f + c1 z1_dot + z1 + h (s - zeta) - alpha1_dot + W_hat^T Theta(z) + eps_hat]``

with ``W_hat_dot = gamma1 s Theta(z)`` (Eq. 48) and ``eps_hat_dot = gamma2 s`` (Eq. 49)
(:mod:`.rbf`), one network per axis and batch member.

Network input (the paper writes ``Theta(z)`` without saying what ``z`` is):
``z = [z1 / scale_z1, s / scale_s]`` (``bsmc_nn.input_scale``). ``(z1, s)`` is a full
set of coordinates of the error state (``z2 = s - c1 z1``), it is what the
Lyapunov function ``V2`` is written in, and ``s`` is the signal the update law is
driven by; the scales map the expected error range onto the centres' range
``[-1, 1]``.

Adaptation under real sampling (``docs/CONTROLLERS.md``): no update over an interval
longer than ``max_adapt_step_s`` (a gap, a late start), while
:meth:`~isp_core.controllers.controller.ControllerBase.hold_adaptation` holds it, or
over an interval whose torque was not the law's (the safety supervisor's fallback, hold
or ramp: :meth:`~isp_core.controllers.controller.ControllerBase.note_applied`); with
``saturation_freeze`` none on an axis whose drive saturated at the last step where the
update would push ``T_c`` further beyond the limit (``s delta_tau b > 0``); with
``robust: projection`` the estimates stay in ``||W_hat|| <= max_weight_norm``,
``|eps_hat| <= max_eps_hat``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._jit import jit
from ..config import ParamSpec
from . import bsmc, rbf
from .bsmc import BacksteppingGains
from .law import (
    BIG,
    O_DIST,
    O_EPS,
    O_WN,
    X_OVERRIDE,
    array2_spec,
    choice_spec,
    double_spec,
    gain_refused,
)

__all__ = [
    "PARAM_SPECS",
    "BsmcNnGains",
    "bsmc_nn_axis",
    "init_state",
    "pack",
    "set_hold",
    "state_fields",
    "state_size",
]

FloatArray = NDArray[np.float64]

#: Parameters ``bsmc_nn.*`` (Eqs. 30, 46, 48-49 and the sampling rules).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "bsmc_nn.n_neurons",
        "integer",
        "number of RBF neurons (Sec. IV-A: 50)",
        2,
        10000,
        read_only=True,
    ),
    array2_spec(
        "bsmc_nn.centre_range",
        "[lo, hi] over which the RBF centres are evenly spread (Sec. IV-A: [-1, 1]) [-]",
        -BIG,
    ),
    double_spec("bsmc_nn.width", "eta, Gaussian width of Eq. 30 (Sec. IV-A: 8) [-]", 1e-9),
    double_spec(
        "bsmc_nn.initial_weight", "initial value of every W_hat entry (Sec. IV-A: 0.1)", -BIG
    ),
    double_spec("bsmc_nn.initial_eps_hat", "initial eps_hat of Eq. 49 [rad/s^2]", -BIG),
    array2_spec(
        "bsmc_nn.input_scale",
        "network input z = [z1 / scale[0], s / scale[1]], scales [rad, rad/s]",
        1e-12,
    ),
    double_spec("bsmc_nn.gamma1", "gamma1, weight adaptation rate of Eq. 48", -BIG),
    double_spec("bsmc_nn.gamma2", "gamma2, eps_hat adaptation rate of Eq. 49", -BIG),
    choice_spec(
        "bsmc_nn.robust",
        "robust modification of Eqs. 48-49 (beyond the paper): none, sigma, e, projection",
        ("none", "sigma", "e", "projection"),
    ),
    double_spec("bsmc_nn.sigma", "leakage gain for robust = sigma [1/s] or e [s/rad]"),
    double_spec("bsmc_nn.max_weight_norm", "||W_hat|| bound for robust = projection", 1e-12),
    double_spec("bsmc_nn.max_eps_hat", "|eps_hat| bound for robust = projection [rad/s^2]", 1e-12),
    double_spec(
        "bsmc_nn.max_adapt_step_s",
        "longest interval one adaptation step integrates over; a longer one (a gap in the"
        " samples, a late start) skips the update [s]",
        1e-6,
    ),
    ParamSpec(
        "bsmc_nn.saturation_freeze",
        "bool",
        "hold the adaptation of an axis while its drive saturates and the update would"
        " drive it further into saturation (s * delta_tau * b > 0)",
    ),
)

# ---- par: the backstepping part (bsmc.P_K1 ..), the sampling rules, the update law,
# then the network with its factors (3 M)
P_MAXDT = bsmc.P_BACKSTEPPING_END  # longest interval an adaptation step integrates [s]
P_FREEZE = P_MAXDT + 1  # 1: hold the adaptation while saturated (s dtau b > 0)
P_LEARN = P_MAXDT + 2  # rbf.L_* slots
P_NET = P_LEARN + rbf.L_SIZE  # rbf.N_* slots, then the factors

# ---- state: the backstepping part, eps_hat (2), then W_hat (2 M, axis-major), Theta (2 M)
X_EPS = bsmc.X_SIZE
X_W = X_EPS + 2


@dataclass(frozen=True)
class BsmcNnGains:
    """RBF network and its update laws (Eqs. 30, 48-49), with the sampling rules.

    Attributes
    ----------
    n_neurons : int
        ``M`` (read-only on a running controller).
    centre_range : tuple of float
        ``[lo, hi]`` of the centres [-].
    width : float
        ``eta`` of Eq. 30 [-].
    initial_weight, initial_eps_hat : float
        ``W_hat(0)`` entries, ``eps_hat(0)`` [rad/s^2].
    input_scale : tuple of float
        ``[scale_z1 (rad), scale_s (rad/s)]``.
    gamma1, gamma2 : float
        Adaptation rates of Eqs. 48-49.
    robust : {"none", "sigma", "e", "projection"}
    sigma : float
        Leakage gain (``sigma`` [1/s], ``e`` [s/rad]).
    max_weight_norm, max_eps_hat : float
        Projection bounds (``||W_hat||``, ``|eps_hat|`` [rad/s^2]).
    max_adapt_step_s : float
        Longest interval an update integrates over [s].
    saturation_freeze : bool
        Hold the update on an axis pushing further into saturation.
    """

    n_neurons: int
    centre_range: tuple[float, float]
    width: float
    initial_weight: float
    initial_eps_hat: float
    input_scale: tuple[float, float]
    gamma1: float
    gamma2: float
    robust: str
    sigma: float
    max_weight_norm: float
    max_eps_hat: float
    max_adapt_step_s: float
    saturation_freeze: bool

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> BsmcNnGains:
        """From the validated ``bsmc_nn.*`` values, keys without the prefix."""
        v = dict(values)
        v["centre_range"] = tuple(v["centre_range"])
        v["input_scale"] = tuple(v["input_scale"])
        return cls(**v)

    def check(self) -> None:
        """``gamma1, gamma2 > 0`` (Eqs. 48-49) and ``hi > lo`` (``ConfigError`` otherwise)."""
        if not self.gamma1 > 0.0:
            raise gain_refused("gamma1 > 0 (bsmc_nn.gamma1)", f"gamma1 = {self.gamma1!r}")
        if not self.gamma2 > 0.0:
            raise gain_refused("gamma2 > 0 (bsmc_nn.gamma2)", f"gamma2 = {self.gamma2!r}")
        lo, hi = self.centre_range
        if not hi > lo:
            raise gain_refused(
                "centre_range hi > lo (bsmc_nn.centre_range)", f"{self.centre_range!r}"
            )


def pack(g: BacksteppingGains, nn: BsmcNnGains) -> FloatArray:
    """The kernel's ``par`` with the BSMC-NN slots filled (header zero)."""
    m = nn.n_neurons
    par = np.zeros(P_NET + rbf.N_SIZE + 3 * m)
    bsmc.pack_backstepping(par, g)
    par[P_MAXDT] = nn.max_adapt_step_s
    par[P_FREEZE] = float(nn.saturation_freeze)
    rbf.pack_learning(
        par,
        P_LEARN,
        nn.gamma1,
        nn.gamma2,
        nn.robust,
        nn.sigma,
        nn.max_weight_norm,
        nn.max_eps_hat,
    )
    rbf.pack_network(par, P_NET, m, nn.centre_range, nn.width, nn.input_scale)
    return par


def set_hold(par: FloatArray, hold: bool, nn: BsmcNnGains) -> None:
    """Hold the adaptation (a negative gap bound: no interval qualifies) or release it."""
    par[P_MAXDT] = -1.0 if hold else nn.max_adapt_step_s


def state_size(nn: BsmcNnGains) -> int:
    """Columns of the state (estimator, backstepping, ``eps_hat``, ``W_hat``, ``Theta``)."""
    return X_W + 4 * nn.n_neurons


def state_fields(nn: BsmcNnGains) -> tuple[tuple[str, int, int], ...]:
    """``(name, first column, columns)`` of the state, for inspection."""
    m = nn.n_neurons
    return (
        *bsmc.STATE_FIELDS,
        ("eps_hat", X_EPS, 2),
        ("w_hat", X_W, 2 * m),
        ("theta", X_W + 2 * m, 2 * m),
    )


def init_state(state: FloatArray, g: BacksteppingGains, nn: BsmcNnGains) -> None:
    """The state after a reset: backstepping's, ``W_hat(0)``, ``eps_hat(0)``, ``Theta = 0``."""
    m = nn.n_neurons
    bsmc.init_state(state, g)
    state[:, X_EPS : X_EPS + 2] = float(nn.initial_eps_hat)
    state[:, X_W : X_W + 2 * m] = float(nn.initial_weight)
    state[:, X_W + 2 * m : X_W + 4 * m] = 0.0


@jit
def bsmc_nn_axis(par, state, out, i, a, dt, e_aux, x1, x2, xd, xd_d, xd_dd, f, b):  # type: ignore[no-untyped-def]
    """BSMC-NN (Eq. 46) on member ``i``, axis ``a``: ``T_c`` [N m]; ``e_aux = exp(-K_lambda dt)``.

    First the adaptation over the last interval (with ``s``, ``Theta`` of the last step
    and the sampling rules), then the network at this step's ``(z1, s)``.
    """
    zeta = bsmc.advance_aux(par, state, i, a, dt, e_aux)
    z1, z1_dot, z2, s, alpha1_dot = bsmc.errors(par, x1, x2, xd, xd_d, xd_dd)
    m = int(par[P_NET + rbf.N_M])
    w0 = X_W + a * m
    t0 = X_W + 2 * m + a * m
    xe = X_EPS + a
    s_prev = state[i, bsmc.X_S + a]
    # nothing learnt over an interval whose torque was not this law's (the supervisor's
    # fallback, hold or ramp): the error then says nothing about the network's estimate
    learning = dt > 0.0 and dt <= par[P_MAXDT] and state[i, X_OVERRIDE] == 0.0
    if (
        learning
        and par[P_FREEZE] != 0.0
        and s_prev * state[i, bsmc.X_DTAU + a] * state[i, bsmc.X_B + a] > 0.0
    ):
        learning = False  # the last step saturated where the update would push further
    cw = 0.0
    gs = 0.0
    if learning:
        if par[P_LEARN + rbf.L_ROBUST] == rbf.ROBUST_PROJECTION:
            # the projection needs the norm after the step: a pass of its own
            rbf.learn(par, P_LEARN, state, i, w0, t0, m, xe, s_prev, dt)
            learning = False
        else:
            eps, cw, gs = rbf.learning_step(par, P_LEARN, s_prev, state[i, xe], dt)
            state[i, xe] = eps
    acc, wnorm = rbf.evaluate(par, P_NET, state, i, w0, t0, z1, s, learning, cw, gs)
    eps = state[i, xe]
    nn = acc + eps
    out[O_WN, i, a] = wnorm
    out[O_EPS, i, a] = eps
    out[O_DIST, i, a] = nn
    return bsmc.law(par, state, out, i, a, f, b, zeta, z1, z1_dot, z2, s, alpha1_dot, nn)
