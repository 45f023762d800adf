"""The independent oracle of the controllers: every law vectorised in numpy over the batch.

The production path is the compiled step (:mod:`isp_core.controllers.kernel` and the
laws' modules); this module is what ``docs/CONTROLLERS.md`` derives, written a second
time in the plainest numpy (no shared code with the kernels beyond the parameters, the
estimator and the nominal model), so that ``test_controller_kernels.py`` can hold the
kernels to it (1e-12) and the law tests can check the laws here (Eqs. 30-51, 37's split
step against ``solve_ivp``, the ESO, ...). :func:`make_oracle` is ``make_controller``'s
twin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from estimator_oracle import JointEstimator, nominal_dynamics
from isp_core.controllers import SIGNAL_NAMES, ControllerParams, ControlOutput, Reference
from isp_core.controllers.base import check_finite, check_inputs, check_shape, shaped_inputs
from isp_core.controllers.gains import PARAM_SPECS
from numpy.typing import NDArray

from isp_core.config import ConfigError

FloatArray = NDArray[np.float64]


def switching(s: FloatArray, kind: str, boundary_layer: float) -> FloatArray:
    """``sgn(s)`` (``kind="sign"``, with sgn(0) = 0) or ``sat(s / Phi)`` (``"saturation"``)."""
    if kind == "sign":
        return np.sign(s)
    return np.clip(s / boundary_layer, -1.0, 1.0)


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


class OracleController:
    """Shared machinery: input checks, estimator, nominal model, saturation, gains.

    Subclasses implement :meth:`_reset_state`, :meth:`_control` and
    :meth:`_apply_gains`. Internal integrators are advanced at the start of step
    ``k`` over ``[t_{k-1}, t_k]`` with the quantities of step ``k-1`` (the torque
    ``T_u`` applied over that interval), then the law is evaluated at ``t_k``.

    Parameters
    ----------
    params : ControllerParams
    n_batch : int
        Batch size N.
    """

    #: ``type`` value of the subclass.
    kind: str = ""

    def __init__(self, params: ControllerParams, n_batch: int) -> None:
        if not isinstance(n_batch, int) or n_batch < 1:
            raise ValueError(f"n_batch must be a positive integer, got {n_batch!r}")
        self._n = n_batch
        self.params = params
        self._est = JointEstimator(n_batch, params.extrapolate_joints)
        self._zeros = np.zeros((n_batch, 2))
        self._zeros.flags.writeable = False
        self._lim = float(params.torque_limit_nm)
        self._hold = False
        self._over = np.zeros(n_batch, dtype=bool)
        self._reset_state()

    @property
    def n_batch(self) -> int:
        """Batch size N."""
        return self._n

    def reset(self, initial_los_rad: FloatArray, initial_joint_angles_rad: FloatArray) -> None:
        """Forget all state; start the LOS estimate at ``initial_los_rad``.

        Parameters
        ----------
        initial_los_rad : ndarray, shape (N, 2)
            Known initial LOS angles ``[x1(0), x3(0)]`` [rad] (``scenario.initial_los_rad``).
        initial_joint_angles_rad : ndarray, shape (N, 2)
            Joint angles used until the first encoder sample [rad].
        """
        los = check_shape(initial_los_rad, self._n, 2, "initial_los_rad")
        q0 = check_shape(initial_joint_angles_rad, self._n, 2, "initial_joint_angles_rad")
        check_finite(los, "initial_los_rad")
        check_finite(q0, "initial_joint_angles_rad")
        self._est.reset(los, q0)
        self._over = np.zeros(self._n, dtype=bool)
        self._reset_state()

    def step(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """``ControllerBase.step`` in numpy: the subclasses' vectorised ``_control``."""
        n = self._n
        gyro, enc, xd, xd_d, xd_dd = shaped_inputs(n, gyro_rad_s, encoder_rad, reference)
        add = np.add.reduce  # the ufunc directly: .sum() costs a Python-level wrapper
        total = float(add(gyro, None) + add(xd, None) + add(xd_d, None) + add(xd_dd, None))
        if enc is not None:
            total += float(add(enc, None))
        if not math.isfinite(total):
            # Some input is NaN/Inf (or the sum overflowed): name the culprit.
            check_inputs(gyro, enc, xd, xd_d, xd_dd)
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        dt = self._est.update(float(t_s), gyro, enc)
        t_c, sig = self._control(dt, gyro, xd, xd_d, xd_dd)
        self._over = np.zeros(n, dtype=bool)  # read by this step's integrators
        if not math.isfinite(float(np.add.reduce(t_c, None))):
            # Guard: finite inputs and validated gains should never get here.
            raise ValueError(f"{self.kind}: non-finite torque from finite inputs: {t_c!r}")
        t_u = np.minimum(np.maximum(t_c, -self._lim), self._lim)
        self._after(t_c, t_u)
        signals = dict.fromkeys(SIGNAL_NAMES, self._zeros)
        signals["los_est_rad"] = self._est.los_rad.copy()
        signals["los_rate_est_rad_s"] = self._est.los_rate_rad_s.copy()
        signals.update(sig)
        return ControlOutput(torque_cmd_nm=t_c, torque_sat_nm=t_u, signals=signals)

    def set_gains(self, flat_params: Mapping[str, Any]) -> None:
        """As ``ControllerBase.set_gains``: validated, read-only names kept, state kept."""
        new = ControllerParams.from_params(flat_params, check_stability=False)
        if new.type != self.kind:
            raise ConfigError(f"type: read-only, cannot change '{self.kind}' to '{new.type}'")
        for spec in PARAM_SPECS:
            if spec.read_only and new.values[spec.name] != self.params.values[spec.name]:
                raise ConfigError(f"{spec.name}: read-only on a running controller")
        ControllerParams.from_params(flat_params, check_stability=True)
        self.params = new
        self._lim = float(new.torque_limit_nm)
        self._est.extrapolate = new.extrapolate_joints
        self._apply_gains()

    def hold_adaptation(self, hold: bool) -> None:
        """As ``ControllerBase.hold_adaptation`` (BSMC-NN's ``_learn`` reads it)."""
        self._hold = bool(hold)

    def note_applied(self, torque_nm: FloatArray, overridden: NDArray[np.bool_]) -> None:
        """As ``ControllerBase.note_applied``: the next step's integrators hold on the
        ``overridden`` members (N,); :meth:`_note_law` gets their applied torque (N, 2)."""
        over = np.asarray(overridden, dtype=bool).reshape(self._n)
        self._over = over.copy()
        if over.any():
            self._note_law(over, np.asarray(torque_nm, dtype=np.float64).reshape(self._n, 2))

    def _note_law(self, over: NDArray[np.bool_], torque_nm: FloatArray) -> None:
        """A law that models its input takes the torque applied where ``over``."""

    # -- subclass hooks -------------------------------------------------------------
    def _reset_state(self) -> None:
        raise NotImplementedError

    def _apply_gains(self) -> None:
        """Adopt ``self.params`` (already validated) without losing learned state."""

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        raise NotImplementedError

    def _after(self, t_c: FloatArray, t_u: FloatArray) -> None:
        """Remember what the next step's integrator update needs."""

    def _nominal(self, gyro: FloatArray) -> tuple[FloatArray, FloatArray]:
        return nominal_dynamics(
            self.params.nominal, gyro, self._est.joint_rad, self._est.joint_rate_rad_s
        )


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


class BsmcOracle(OracleController):
    """Backstepping SMC of Eq. 42 on both axes, with the auxiliary system of Eq. 37."""

    kind = "bsmc"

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


def smc_law(
    f: FloatArray,
    b: FloatArray,
    e: FloatArray,
    e_dot: FloatArray,
    xd_ddot: FloatArray,
    c: float,
    k: float,
    eta: float,
    kind: str,
    boundary_layer: float,
) -> tuple[FloatArray, FloatArray]:
    """Classic SMC torque [N m] and its sliding variable ``s`` [rad/s]."""
    s = c * e + e_dot
    sw = switching(s, kind, boundary_layer)
    t_c: FloatArray = (-f + xd_ddot - c * e_dot - k * s - eta * sw) / b
    return t_c, s


class SmcOracle(OracleController):
    """Classic SMC on both axes (own tuning, same torque limit)."""

    kind = "smc"

    def _reset_state(self) -> None:
        """Stateless apart from the estimator."""

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.smc
        f, b = self._nominal(gyro)
        e = self._est.los_rad - xd
        e_dot = self._est.los_rate_rad_s - xd_d
        t_c, s = smc_law(f, b, e, e_dot, xd_dd, g.c, g.k, g.eta, g.switching, g.boundary_layer)
        return t_c, {"z1": e, "z2": e_dot, "s": s, "b_nominal": b}


class BsmcNnOracle(BsmcOracle):
    """BSMC-NN of Eq. 46 on both axes (one network per axis and batch member).

    State: ``W_hat`` (N, 2, M), ``eps_hat`` (N, 2), ``zeta`` (N, 2).
    """

    kind = "bsmc_nn"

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
        if self._over.any():
            keep = np.broadcast_to(~self._over[:, None], (self._n, 2))
            active = keep if active is None else active & keep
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


class PidOracle(OracleController):
    """Cascaded PID with derivative filter and anti-windup, both axes."""

    kind = "pid"

    def _reset_state(self) -> None:
        n = self._n
        self._i_rate = np.zeros((n, 2))  # rate integrator [N m]
        self._i_angle = np.zeros((n, 2))  # angle integrator [rad s]
        self._d = np.zeros((n, 2))  # filtered derivative term [N m]
        self._x2_prev: FloatArray | None = None
        self._e_rate = np.zeros((n, 2))
        self._e_angle = np.zeros((n, 2))
        self._t_c = np.zeros((n, 2))
        self._t_u = np.zeros((n, 2))

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.pid
        x1 = self._est.los_rad
        x2 = self._est.los_rate_rad_s
        if dt > 0.0:
            # the integrators hold where the last torque was not the law's
            run = ~self._over[:, None]
            self._i_angle += np.where(run, dt * self._e_angle, 0.0)
            inc = g.rate_ki * self._e_rate
            if g.anti_windup == "back_calculation":
                inc = inc + g.back_calculation_gain * (self._t_u - self._t_c)
            elif g.anti_windup == "clamping":
                saturated = self._t_u != self._t_c
                pushing = np.sign(self._e_rate) == np.sign(self._t_c)
                inc = np.where(saturated & pushing, 0.0, inc)
            self._i_rate += np.where(run, dt * inc, 0.0)
            if self._x2_prev is not None:
                tau = g.derivative_filter_tau_s
                self._d = (tau * self._d - g.rate_kd * (x2 - self._x2_prev)) / (tau + dt)
        self._x2_prev = x2.copy()
        e_a = xd - x1
        w_cmd = xd_d + g.angle_kp * e_a + g.angle_ki * self._i_angle
        e_r = w_cmd - x2
        t_c: FloatArray = g.rate_kp * e_r + self._i_rate + self._d
        if g.accel_feedforward:
            _, b = self._nominal(gyro)
            t_c = t_c + xd_dd / b
        self._e_angle = e_a
        self._e_rate = e_r
        return t_c, {"z1": -e_a, "z2": -e_r, "disturbance_est": self._i_rate.copy()}

    def _after(self, t_c: FloatArray, t_u: FloatArray) -> None:
        self._t_c = t_c
        self._t_u = t_u


def eso_step(
    z: FloatArray, y: FloatArray, b0_u: FloatArray, omega_o: float, dt: float
) -> FloatArray:
    """One explicit Euler step of the linear ESO, ``z`` shape (..., 3), returns new ``z``."""
    err = y - z[..., 0]
    out = np.empty_like(z)
    out[..., 0] = z[..., 0] + dt * (z[..., 1] + 3.0 * omega_o * err)
    out[..., 1] = z[..., 1] + dt * (z[..., 2] + b0_u + 3.0 * omega_o**2 * err)
    out[..., 2] = z[..., 2] + dt * (omega_o**3 * err)
    return out


class AdrcOracle(OracleController):
    """Linear ADRC on both axes."""

    kind = "adrc"

    def _reset_state(self) -> None:
        n = self._n
        self._z = np.zeros((n, 2, 3))
        self._z[:, :, 0] = self._est.los_rad
        self._b0u = np.zeros((n, 2))

    def _control(
        self,
        dt: float,
        gyro: FloatArray,
        xd: FloatArray,
        xd_d: FloatArray,
        xd_dd: FloatArray,
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        g = self.params.adrc
        y = self._est.los_rad
        if dt > 0.0:
            self._z = eso_step(self._z, y, self._b0u, g.omega_o, dt)
        else:
            self._z[:, :, 0] = y
        _, b = self._nominal(gyro)
        b0 = g.b0_scale * b
        self._b0 = b0
        z = self._z
        u0 = xd_dd + g.omega_c**2 * (xd - z[:, :, 0]) + 2.0 * g.omega_c * (xd_d - z[:, :, 1])
        t_c: FloatArray = (u0 - z[:, :, 2]) / b0
        return t_c, {
            "z1": z[:, :, 0] - xd,
            "z2": z[:, :, 1] - xd_d,
            "disturbance_est": z[:, :, 2].copy(),
            "b_nominal": b,
        }

    def _after(self, t_c: FloatArray, t_u: FloatArray) -> None:
        self._b0u = self._b0 * t_u

    def _note_law(self, over: NDArray[np.bool_], torque_nm: FloatArray) -> None:
        self._b0u = np.where(over[:, None], self._b0 * torque_nm, self._b0u)


_CLASSES: dict[str, type[OracleController]] = {
    "smc": SmcOracle,
    "bsmc": BsmcOracle,
    "bsmc_nn": BsmcNnOracle,
    "pid": PidOracle,
    "adrc": AdrcOracle,
}


def make_oracle(flat_params: Mapping[str, Any], n_batch: int) -> OracleController:
    """The numpy twin of ``make_controller(flat_params, n_batch)``."""
    params = ControllerParams.from_params(flat_params, check_stability=True)
    return _CLASSES[params.type](params, n_batch)
