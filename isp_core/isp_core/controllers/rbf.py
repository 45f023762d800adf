"""Gaussian radial-basis-function network and its update laws (paper Eqs. 29-30, 45, 48-49).

``Theta_i(z) = exp(-||z - mu_i||^2 / eta^2)`` (Eq. 30); the network output is
``W_hat^T Theta(z) + eps_hat`` (Eqs. 45-46); ``W_hat_dot = gamma1 s Theta``,
``eps_hat_dot = gamma2 s`` (Eqs. 48-49). The centres ``mu_i`` are evenly spread over
``[lo, hi]`` along the diagonal of the input space (every input component of centre ``i``
is ``c_i = linspace(lo, hi, M)[i]``), as Sec. IV-A states them, so
``||z - mu_i||^2 = ||z||^2 - 2 c_i (z_a + z_b) + 2 c_i^2`` and Eq. 30 factorises:
``Theta_i = exp(zs c2_i - r2 + lk2_i)`` with ``zs = z_a + z_b``, ``r2 = ||z||^2 / eta^2``,
``c2_i = 2 c_i / eta^2``, ``lk2_i = -2 c_i^2 / eta^2`` (:func:`basis_factors`).

The compiled functions work on one member's network in the kernel arrays: its gains in
``par`` from index ``pn`` (network, :data:`N_SIZE` + 3 M slots, :func:`pack_network`) and
``pl`` (update law, :data:`L_SIZE` slots, :func:`pack_learning`); its weights ``W_hat``
(M) at ``state[i, w0:]``, the last ``Theta`` (M) at ``state[i, t0:]``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import jit

__all__ = [
    "EXP_BLOCK",
    "L_SIZE",
    "N_SIZE",
    "ROBUST_CODES",
    "ROBUST_PROJECTION",
    "basis_factors",
    "evaluate",
    "learn",
    "learned_weight",
    "learning_step",
    "pack_learning",
    "pack_network",
    "project",
    "rbf_centres",
]

FloatArray = NDArray[np.float64]

#: Robust modification codes of the update law (``bsmc_nn.robust``).
ROBUST_CODES: dict[str, int] = {"none": 0, "sigma": 1, "e": 2, "projection": 3}
_SIGMA = 1.0
_E = 2.0
#: ``ROBUST_CODES["projection"]`` as stored in ``par``.
ROBUST_PROJECTION = 3.0

#: Neurons per exactly evaluated exponential in :func:`evaluate`.
EXP_BLOCK = 8

# ---- network slots (from pn)
N_M = 0  # neurons
N_INV_S0 = 1  # 1 / input scale of z1
N_INV_S1 = 2  # 1 / input scale of s
N_INV_W2 = 3  # 1 / eta^2
N_D2 = 4  # mean spacing of c2 (the basis recurrence)
N_SIZE = 5  # then c2 (M), lk2 (M), exp(lk2_k - lk2_b) (M), b the first neuron of k's block

# ---- update-law slots (from pl)
L_G1 = 0
L_G2 = 1
L_ROBUST = 2
L_SIGMA = 3
L_MAXN = 4  # ||W_hat|| bound (projection)
L_MAXEPS = 5  # |eps_hat| bound (projection)
L_SIZE = 6


def rbf_centres(n_neurons: int, lo: float, hi: float) -> FloatArray:
    """The diagonal centre values ``c_i``, shape ``(n_neurons,)``, evenly over ``[lo, hi]``."""
    if n_neurons < 2 or not hi > lo:
        raise ValueError("need n_neurons >= 2 and hi > lo")
    return np.linspace(lo, hi, n_neurons)


def basis_factors(
    n_neurons: int, lo: float, hi: float, width: float
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """The factors of Eq. 30 for diagonal centres (module docstring).

    Returns
    -------
    c2, lk2 : ndarray, shape (M,)
        ``2 c_i / eta^2`` and ``-2 c_i^2 / eta^2``.
    ratio : ndarray, shape (M,)
        ``exp(lk2_i - lk2_b)``, ``b`` the first neuron of ``i``'s block of :data:`EXP_BLOCK`.
    d2 : float
        Mean spacing of ``c2`` (``c2`` is linear in ``i``).
    """
    c = rbf_centres(n_neurons, lo, hi)
    inv_w2 = 1.0 / (width * width)
    c2 = 2.0 * c * inv_w2
    lk2 = -2.0 * c * c * inv_w2
    first = (np.arange(n_neurons) // EXP_BLOCK) * EXP_BLOCK
    ratio = np.exp(lk2 - lk2[first])
    return c2, lk2, ratio, float((c2[-1] - c2[0]) / (n_neurons - 1))


def pack_network(
    par: FloatArray,
    pn: int,
    n_neurons: int,
    centre_range: tuple[float, float],
    width: float,
    input_scale: tuple[float, float],
) -> None:
    """Write the network's slots of ``par`` from ``pn`` (``N_SIZE + 3 M`` of them).

    ``input_scale`` [rad, rad/s]: the input is ``z = [z1 / scale_0, s / scale_1]``.
    """
    m = n_neurons
    c2, lk2, ratio, d2 = basis_factors(m, centre_range[0], centre_range[1], width)
    inv_scale = 1.0 / np.asarray(input_scale, dtype=np.float64)
    par[pn + N_M] = m
    par[pn + N_INV_S0] = inv_scale[0]
    par[pn + N_INV_S1] = inv_scale[1]
    par[pn + N_INV_W2] = 1.0 / (width * width)
    par[pn + N_D2] = d2
    par[pn + N_SIZE : pn + N_SIZE + m] = c2
    par[pn + N_SIZE + m : pn + N_SIZE + 2 * m] = lk2
    par[pn + N_SIZE + 2 * m : pn + N_SIZE + 3 * m] = ratio


def pack_learning(
    par: FloatArray,
    pl: int,
    gamma1: float,
    gamma2: float,
    robust: str,
    sigma: float,
    max_weight_norm: float,
    max_eps_hat: float,
) -> None:
    """Write the update law's slots of ``par`` from ``pl`` (``L_SIZE`` of them)."""
    par[pl + L_G1] = gamma1
    par[pl + L_G2] = gamma2
    par[pl + L_ROBUST] = ROBUST_CODES[robust]
    par[pl + L_SIGMA] = sigma
    par[pl + L_MAXN] = max_weight_norm
    par[pl + L_MAXEPS] = max_eps_hat


@jit
def learning_step(par, pl, s, eps, dt):  # type: ignore[no-untyped-def]
    """One explicit Euler step of Eqs. 48-49 over ``dt`` [s] driven by ``s`` [rad/s].

    The scalar part of the law: returns ``(eps_hat after the step, cw, gs)``, where every
    weight moves as :func:`learned_weight` ``(w, theta, cw, gs)``. Robust modifications
    (beyond the paper; none is the paper): ``sigma``: leakage ``- gamma sigma W_hat``;
    ``e``: ``- gamma sigma |s| W_hat`` (Narendra); ``eps_hat`` gets the same leakage;
    ``projection``: ``|eps_hat| <= max_eps_hat`` here, ``||W_hat|| <= max_weight_norm``
    by :func:`project` after the weights' step.
    """
    g1 = par[pl + L_G1]
    g2 = par[pl + L_G2]
    robust = par[pl + L_ROBUST]
    sigma = par[pl + L_SIGMA]
    cw = 0.0
    if robust == _SIGMA:
        cw = dt * g1 * sigma
        eps -= (dt * g2 * sigma) * eps
    elif robust == _E:
        leak = (dt * sigma) * abs(s)
        cw = g1 * leak
        eps -= g2 * leak * eps
    gs = (dt * g1) * s
    eps += (dt * g2) * s
    if robust == ROBUST_PROJECTION:
        eps = min(max(eps, -par[pl + L_MAXEPS]), par[pl + L_MAXEPS])
    return eps, cw, gs


@jit
def learned_weight(w, theta, cw, gs):  # type: ignore[no-untyped-def]
    """One weight after the step of :func:`learning_step`: leakage ``cw``, then ``theta gs``."""
    if cw != 0.0:
        w -= cw * w
    return w + theta * gs


@jit
def project(par, pl, state, i, w0, m):  # type: ignore[no-untyped-def]
    """Scale ``W_hat`` back onto ``||W_hat|| <= max_weight_norm`` (projection)."""
    acc = 0.0
    for k in range(m):
        acc += state[i, w0 + k] * state[i, w0 + k]
    scale = min(1.0, par[pl + L_MAXN] / max(math.sqrt(acc), 1e-300))
    for k in range(m):
        state[i, w0 + k] *= scale


@jit
def learn(par, pl, state, i, w0, t0, m, xe, s, dt):  # type: ignore[no-untyped-def]
    """The whole update of one network (``eps_hat`` at ``state[i, xe]``), projection included.

    ``s`` and the stored ``Theta`` are those of the last step (explicit Euler).
    """
    eps, cw, gs = learning_step(par, pl, s, state[i, xe], dt)
    state[i, xe] = eps
    for k in range(m):
        state[i, w0 + k] = learned_weight(state[i, w0 + k], state[i, t0 + k], cw, gs)
    if par[pl + L_ROBUST] == ROBUST_PROJECTION:
        project(par, pl, state, i, w0, m)


@jit
def evaluate(par, pn, state, i, w0, t0, z1, s, learning, cw, gs):  # type: ignore[no-untyped-def]
    """``W_hat^T Theta(z)`` and ``||W_hat||`` for ``z = [z1, s] * inv_scale``; stores ``Theta``.

    ``learning``: first move every weight by :func:`learned_weight` ``(cw, gs)`` with the
    stored ``Theta`` (the update of a law without projection, fused into the same pass
    over the neurons). ``Theta_k`` is evaluated exactly at the first neuron ``b`` of each
    block of :data:`EXP_BLOCK` and inside it as ``Theta_b exp(zs d2)^(k - b) ratio_k``
    (``c2`` is linear in ``k``): at most a few ulp from the direct factorised form.
    """
    m = int(par[pn + N_M])
    za = z1 * par[pn + N_INV_S0]
    zb = s * par[pn + N_INV_S1]
    r2 = (za * za + zb * zb) * par[pn + N_INV_W2]
    zs = za + zb
    q = math.exp(zs * par[pn + N_D2])
    c2 = pn + N_SIZE
    lk2 = c2 + m
    rat = c2 + 2 * m
    acc = 0.0
    ww = 0.0
    th_b = 0.0
    for k in range(m):
        wk = state[i, w0 + k]
        if learning:
            wk = learned_weight(wk, state[i, t0 + k], cw, gs)
            state[i, w0 + k] = wk
        j = k % EXP_BLOCK
        if j == 0:
            th_b = math.exp((zs * par[c2 + k] - r2) + par[lk2 + k])
            th = th_b
        else:
            th_b = th_b * q
            th = th_b * par[rat + k]
        state[i, t0 + k] = th
        acc += wk * th
        ww += wk * wk
    return acc, math.sqrt(ww)
