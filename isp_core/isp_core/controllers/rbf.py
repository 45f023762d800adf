"""Gaussian radial-basis-function network (paper Eqs. 29-30, 45, 48-49).

``Theta_i(z) = exp(-||z - mu_i||^2 / eta_i^2)`` (Eq. 30); the network output is
``W_hat^T Theta(z) + eps_hat`` (Eq. 45-46). The centres ``mu_i`` are evenly spread
over ``[lo, hi]`` along the diagonal of the input space (every input component of
centre ``i`` is the same value ``linspace(lo, hi, M)[i]``), as Sec. IV-A states them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["rbf_basis", "rbf_centres", "update_weights"]

FloatArray = NDArray[np.float64]


def rbf_centres(n_neurons: int, lo: float, hi: float, n_inputs: int) -> FloatArray:
    """Centres ``mu_i``, shape ``(n_neurons, n_inputs)``, evenly spread over ``[lo, hi]``."""
    if n_neurons < 2 or not hi > lo or n_inputs < 1:
        raise ValueError("need n_neurons >= 2, hi > lo and n_inputs >= 1")
    line = np.linspace(lo, hi, n_neurons)
    return np.repeat(line[:, None], n_inputs, axis=1)


def rbf_basis(z: FloatArray, centres: FloatArray, width: float) -> FloatArray:
    """Eq. 30 for a batch of input vectors.

    Parameters
    ----------
    z : ndarray, shape (..., n)
        Network inputs.
    centres : ndarray, shape (M, n)
    width : float
        ``eta`` (the same for every neuron) [input units].

    Returns
    -------
    ndarray, shape (..., M)
        ``Theta``, each in ``(0, 1]``.
    """
    d = z[..., None, :] - centres
    out: FloatArray = np.exp(-np.vecdot(d, d) / (width * width))
    return out


def update_weights(
    w_hat: FloatArray,
    eps_hat: FloatArray,
    s: FloatArray,
    theta: FloatArray,
    gamma1: float,
    gamma2: float,
    dt: float,
    robust: str = "none",
    sigma: float = 0.0,
    max_norm: float = np.inf,
    max_eps: float = np.inf,
    active: NDArray[np.bool_] | None = None,
) -> None:
    """One explicit Euler step of the update laws Eqs. 48-49, in place.

    ``W_hat += dt gamma1 s Theta`` and ``eps_hat += dt gamma2 s``. Optional robust
    modifications (beyond the paper; ``robust="none"`` is the paper):
    ``"sigma"``: ``- gamma sigma W_hat`` leakage; ``"e"``: ``- gamma sigma |s| W_hat``
    (Narendra's e-modification); ``"projection"``: ``W_hat`` is projected back onto
    ``||W_hat|| <= max_norm`` and ``eps_hat`` onto ``|eps_hat| <= max_eps`` after the
    step. ``eps_hat`` gets the same leakage. Elements where ``active`` is False keep
    their values (the adaptation is held there: saturation, see ``docs/CONTROLLERS.md``).

    Parameters
    ----------
    w_hat : ndarray, shape (..., M)
    eps_hat, s : ndarray, shape (...)
    theta : ndarray, shape (..., M)
    gamma1, gamma2 : float
        Adaptation rates (> 0).
    dt : float
        Step [s].
    robust : {"none", "sigma", "e", "projection"}
    sigma : float
        Leakage gain for ``"sigma"`` [1/s] / ``"e"`` [1/rad].
    max_norm : float
        Radius of ``W_hat`` for ``"projection"``.
    max_eps : float
        Bound of ``|eps_hat|`` for ``"projection"`` [rad/s^2].
    active : ndarray of bool, shape (...), optional
        Where to adapt (default: everywhere).
    """
    w_old = None if active is None else w_hat.copy()
    e_old = None if active is None else eps_hat.copy()
    if robust == "sigma":
        w_hat -= (dt * gamma1 * sigma) * w_hat
        eps_hat -= (dt * gamma2 * sigma) * eps_hat
    elif robust == "e":
        leak = (dt * sigma) * np.abs(s)
        w_hat -= (gamma1 * leak)[..., None] * w_hat
        eps_hat -= gamma2 * leak * eps_hat
    w_hat += theta * ((dt * gamma1) * s)[..., None]
    eps_hat += (dt * gamma2) * s
    if robust == "projection":
        np.clip(eps_hat, -max_eps, max_eps, out=eps_hat)
        norm = np.sqrt(np.vecdot(w_hat, w_hat))
        scale = np.minimum(1.0, max_norm / np.maximum(norm, 1e-300))
        w_hat *= scale[..., None]
    if w_old is not None and e_old is not None and active is not None:
        w_hat[...] = np.where(active[..., None], w_hat, w_old)
        eps_hat[...] = np.where(active, eps_hat, e_old)
