"""BSMC-NN: backstepping SMC with an adaptive RBF network and anti-windup (Eqs. 30-51).

The law (Eq. 46) replaces Eq. 42's switching term with the network estimate of the
lumped uncertainty ``F`` (Eq. 45):

``T_c = -(1/b) [f + c1 z1_dot + z1 + h (s - zeta) - alpha1_dot + W_hat^T Theta(z) + eps_hat]``

with ``W_hat_dot = gamma1 s Theta(z)`` (Eq. 48) and ``eps_hat_dot = gamma2 s`` (Eq. 49).

Network input (the paper writes ``Theta(z)`` without saying what ``z`` is):
``z = [z1 / scale_z1, s / scale_s]`` (``bsmc_nn.input_scale``). ``(z1, s)`` is a full
set of coordinates of the error state (``z2 = s - c1 z1``), it is what the
Lyapunov function ``V2`` is written in, and ``s`` is the signal the update law is
driven by; the scales map the expected error range onto the centres' range
``[-1, 1]`` (``scale_z1`` ~ the 6 deg initial offset, ``scale_s`` ~ the largest
``s`` during acquisition). See ``docs/CONTROLLERS.md``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .. import _controller_kernels as _kern
from .bsmc import BacksteppingErrors, BsmcController
from .rbf import rbf_centres, update_weights

__all__ = ["BsmcNnController"]

FloatArray = NDArray[np.float64]


class BsmcNnController(BsmcController):
    """BSMC-NN of Eq. 46 on both axes (one network per axis and batch member).

    State: ``W_hat`` (N, 2, M), ``eps_hat`` (N, 2), ``zeta`` (N, 2).
    """

    kind = "bsmc_nn"

    def _kernel_fields(self) -> tuple[tuple[str, int], ...]:
        m = self.params.bsmc_nn.n_neurons
        return (
            *super()._kernel_fields(),
            ("_eps", _kern.X_EPS),
            ("_w", _kern.X_SIZE),
            ("_theta", _kern.X_SIZE + 2 * m),
        )

    def _apply_gains(self) -> None:
        g = self.params.bsmc_nn
        lo, hi = g.centre_range
        self._centres = rbf_centres(g.n_neurons, lo, hi, 2)
        self._inv_scale = 1.0 / np.asarray(g.input_scale, dtype=np.float64)
        self._inv_w2 = 1.0 / (g.width * g.width)
        c = self._centres[:, 0]  # every input component of a centre is the same value
        self._c2 = 2.0 * c * self._inv_w2
        self._log_k2 = -2.0 * c * c * self._inv_w2

    def _reset_state(self) -> None:
        super()._reset_state()
        g = self.params.bsmc_nn
        self._apply_gains()
        n, m = self._n, g.n_neurons
        self._w = np.full((n, 2, m), float(g.initial_weight))
        self._eps = np.full((n, 2), float(g.initial_eps_hat))
        self._theta = np.zeros((n, 2, m))

    def basis(self, z1: FloatArray, s: FloatArray) -> FloatArray:
        """``Theta(z)`` (Eq. 30) for ``z = [z1, s] * inv_scale``, shape (N, 2, M).

        All centres lie on the diagonal, ``mu_i = c_i [1, 1]``, so
        ``||z - mu_i||^2 = ||z||^2 - 2 c_i (z_a + z_b) + 2 c_i^2`` and
        ``Theta_i = exp(2 c_i (z_a + z_b)/eta^2 - ||z||^2/eta^2 - 2 c_i^2/eta^2)``:
        one exponential per neuron and no (N, 2, M, 2) temporaries. Identical to Eq. 30
        up to rounding (checked in the tests against the direct form).
        """
        za = z1 * self._inv_scale[0]
        zb = s * self._inv_scale[1]
        out: FloatArray = np.multiply.outer(za + zb, self._c2)
        out -= ((za * za + zb * zb) * self._inv_w2)[..., None]
        out += self._log_k2
        np.exp(out, out=out)
        return out

    def _learn(self, dt: float) -> None:
        """Eqs. 48-49 over the last interval, with the sampling rules of CONTROLLERS.md.

        No update over an interval longer than ``max_adapt_step_s`` (a gap, a late
        start: ``s`` of the last step says nothing about the time in between), and,
        with ``saturation_freeze``, none on an axis whose drive saturated at the last
        step where the update would push ``T_c`` further beyond the limit
        (``s delta_tau b > 0``: the learned "disturbance" would be the torque deficit).
        """
        g = self.params.bsmc_nn
        if self._hold or not (dt > 0.0 and dt <= g.max_adapt_step_s):
            return
        active = None
        if g.saturation_freeze:
            active = ~(self._s * self._dtau * self._b > 0.0)
        update_weights(
            self._w,
            self._eps,
            self._s,
            self._theta,
            g.gamma1,
            g.gamma2,
            dt,
            g.robust,
            g.sigma,
            g.max_weight_norm,
            g.max_eps_hat,
            active,
        )

    def _robust(self, e: BacksteppingErrors) -> tuple[FloatArray, dict[str, FloatArray]]:
        theta = self.basis(e.z1, e.s)
        self._theta = theta
        nn = np.vecdot(self._w, theta) + self._eps
        sig = {
            "nn_weight_norm": np.sqrt(np.vecdot(self._w, self._w)),
            "eps_hat": self._eps.copy(),
            "disturbance_est": nn,
        }
        return nn, sig
