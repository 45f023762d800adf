"""Controller protocol, result object and the shared input checks.

Every controller sees only what the real one sees (``docs/CONTROLLERS.md``):
the gyro (inner-gimbal inertial rate ``omega_P`` in P, ``(N, 3)``, every step),
the encoder (joint angles ``[theta_p, theta_a]``, ``(N, 2)``, every 8th step,
``None`` otherwise) and the reference (angle, rate, acceleration per axis,
``(N, 2)`` each). Axis order: index 0 = elevation, index 1 = azimuth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .. import _controller_kernels as _kern
from .estimator import JointEstimator, nominal_dynamics

if TYPE_CHECKING:
    from .gains import ControllerParams

__all__ = [
    "BACKENDS",
    "SIGNAL_NAMES",
    "Backend",
    "ControlOutput",
    "Controller",
    "ControllerBase",
    "Reference",
    "check_finite",
    "check_shape",
    "switching",
]

FloatArray = NDArray[np.float64]

#: ``"kernel"``: the compiled step (default); ``"numpy"``: the vectorised reference.
Backend = Literal["kernel", "numpy"]
BACKENDS: tuple[Backend, ...] = ("kernel", "numpy")

#: Keys of :attr:`ControlOutput.signals`, every value ``(N, 2)`` (zeros where a
#: controller has no such quantity):
#:
#: ``z1``: angle tracking error ``x1_hat - x_d`` [rad];
#: ``z2``: rate error w.r.t. the virtual control, ``x2 - alpha1`` [rad/s];
#: ``s``: sliding variable (BSMC/BSMC-NN Eq. 35, SMC ``c e + e_dot``) [rad/s];
#: ``zeta``: anti-windup auxiliary state (Eq. 37) [rad/s];
#: ``nn_weight_norm``: Euclidean norm of the RBF weights ``||W_hat||`` [rad/s^2];
#: ``eps_hat``: adaptive approximation-error estimate (Eq. 49) [rad/s^2];
#: ``disturbance_est``: lumped disturbance estimate (NN output + eps_hat, ESO z3,
#: PID integrator in acceleration units) [rad/s^2];
#: ``los_est_rad``: estimated LOS angles ``[x1_hat, x3_hat]`` [rad];
#: ``los_rate_est_rad_s``: LOS-axis inertial rates ``[x2, x4] = [omega_Px, omega_Az]``
#: [rad/s];
#: ``b_nominal``: nominal input gain ``[b1, b2]`` [rad/s^2 per N m].
SIGNAL_NAMES: tuple[str, ...] = (
    "z1",
    "z2",
    "s",
    "zeta",
    "nn_weight_norm",
    "eps_hat",
    "disturbance_est",
    "los_est_rad",
    "los_rate_est_rad_s",
    "b_nominal",
)


@runtime_checkable
class Reference(Protocol):
    """Reference sample at one instant (what ``isp_core.trajectory`` returns).

    Attributes
    ----------
    angle_rad, rate_rad_s, accel_rad_s2 : ndarray, shape (N, 2)
        Desired LOS angle ``x_d`` [rad], its rate [rad/s] and acceleration
        [rad/s^2] per axis ``[elevation, azimuth]``.
    """

    @property
    def angle_rad(self) -> FloatArray: ...

    @property
    def rate_rad_s(self) -> FloatArray: ...

    @property
    def accel_rad_s2(self) -> FloatArray: ...


@dataclass(frozen=True)
class ControlOutput:
    """One control step's result.

    Attributes
    ----------
    torque_cmd_nm : ndarray, shape (N, 2)
        The designed law ``T_c`` before saturation [N m].
    torque_sat_nm : ndarray, shape (N, 2)
        ``T_u``: ``T_c`` clipped to ``+-motor.torque_limit_nm`` (Eq. 28), what is sent.
    signals : dict of str to ndarray (N, 2)
        Internal quantities for logging, keys :data:`SIGNAL_NAMES`.
    """

    torque_cmd_nm: FloatArray
    torque_sat_nm: FloatArray
    signals: dict[str, FloatArray]


@runtime_checkable
class Controller(Protocol):
    """What the simulation loop and the controller node call."""

    @property
    def n_batch(self) -> int: ...

    def reset(self, initial_los_rad: FloatArray, initial_joint_angles_rad: FloatArray) -> None:
        """Forget all state; the LOS estimate starts at ``initial_los_rad`` (N, 2)."""
        ...

    def step(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """Compute the torque for time ``t_s`` from the sensor samples at ``t_s``."""
        ...

    def set_gains(self, flat_params: Mapping[str, Any]) -> None:
        """Validate a full parameter set and adopt it; unchanged on refusal."""
        ...


def check_shape(arr: Any, n: int, width: int, name: str) -> FloatArray:
    """``arr`` as a float64 ``(n, width)`` array, or ValueError naming it."""
    is_f64 = type(arr) is np.ndarray and arr.dtype == np.float64
    out = arr if is_f64 else np.asarray(arr, np.float64)
    if out.shape != (n, width):
        raise ValueError(f"{name}: expected shape ({n}, {width}), got {out.shape}")
    return out


def check_finite(arr: FloatArray, name: str) -> None:
    """ValueError if ``arr`` holds NaN or Inf (a controller never emits NaN)."""
    # sum() of a small array is one C call; NaN/Inf anywhere make it non-finite.
    if not math.isfinite(float(np.add.reduce(arr, None))) and not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or Inf: {arr!r}")


class ControllerBase:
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
    backend : {"kernel", "numpy"}, keyword-only
        ``"kernel"`` (default): the compiled step of :mod:`isp_core._controller_kernels`
        (one loop over the members, scalar math; the state lives in one array).
        ``"numpy"``: the vectorised reference implementation of this package (the
        subclasses' ``_control``); both give the same numbers to rounding.

    Notes
    -----
    With the kernel backend the arrays of a :class:`ControlOutput` are views into one
    fresh ``(12, N, 2)`` buffer per step (never overwritten later), and the numpy-side
    state attributes (``_est``, ``_zeta``, ``_w``, ...) are only brought up to date by
    :meth:`sync_state`.
    """

    #: ``type`` value of the subclass.
    kind: str = ""

    def __init__(
        self, params: ControllerParams, n_batch: int, *, backend: Backend = "kernel"
    ) -> None:
        if not isinstance(n_batch, int) or n_batch < 1:
            raise ValueError(f"n_batch must be a positive integer, got {n_batch!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self._n = n_batch
        self.params = params
        self.backend: Backend = backend
        self._est = JointEstimator(n_batch, params.extrapolate_joints)
        self._zeros = np.zeros((n_batch, 2))
        self._zeros.flags.writeable = False
        self._lim = float(params.torque_limit_nm)
        self._hold = False
        self._reset_state()
        if backend == "kernel":
            self._kernel = _kern.control_kernel()
            self._par = self._kernel_params()
            self._state = self._pack_state()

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
        self._reset_state()
        if self.backend == "kernel":
            self._state = self._pack_state()

    def step(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """One control step at ``t_s`` (see the class docstring and DESIGN.md).

        Parameters
        ----------
        t_s : float
            Sample time [s], strictly increasing between calls.
        gyro_rad_s : ndarray, shape (N, 3)
            ``omega_P`` in P [rad/s].
        encoder_rad : ndarray, shape (N, 2) or None
            ``[theta_p, theta_a]`` [rad] on encoder steps, else None.
        reference : Reference
            Desired LOS angle/rate/acceleration, each (N, 2).

        Returns
        -------
        ControlOutput

        Raises
        ------
        ValueError
            Wrong shapes, NaN/Inf in an input, or non-increasing time.
        """
        if self.backend == "kernel":
            return self._step_kernel(t_s, gyro_rad_s, encoder_rad, reference)
        return self._step_numpy(t_s, gyro_rad_s, encoder_rad, reference)

    def _step_numpy(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """The reference step: the subclasses' vectorised ``_control``."""
        n = self._n
        gyro, enc, xd, xd_d, xd_dd = _shaped_inputs(n, gyro_rad_s, encoder_rad, reference)
        add = np.add.reduce  # the ufunc directly: .sum() costs a Python-level wrapper
        total = float(add(gyro, None) + add(xd, None) + add(xd_d, None) + add(xd_dd, None))
        if enc is not None:
            total += float(add(enc, None))
        if not math.isfinite(total):
            # Some input is NaN/Inf (or the sum overflowed): name the culprit.
            _check_inputs(gyro, enc, xd, xd_d, xd_dd)
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        dt = self._est.update(float(t_s), gyro, enc)
        t_c, sig = self._control(dt, gyro, xd, xd_d, xd_dd)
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

    def _step_kernel(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """The compiled step: same checks, messages and numbers as :meth:`_step_numpy`."""
        n = self._n
        gyro, enc, xd, xd_d, xd_dd = _shaped_inputs(n, gyro_rad_s, encoder_rad, reference)
        est = self._est
        if not math.isfinite(t_s):
            _check_inputs(gyro, enc, xd, xd_d, xd_dd)  # an input's NaN is reported first
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        t = float(t_s)
        t_prev = est._t_prev
        if t_prev is None:
            dt = 0.0
        else:
            dt = t - t_prev
            if not dt > 0.0:
                _check_inputs(gyro, enc, xd, xd_d, xd_dd)
                raise ValueError(f"t_s must increase: got {t!r} after {t_prev!r}")
        mode, enc_dt = _encoder_timing(t, est._t_enc, enc is not None, est.extrapolate)
        enc_arr = self._zeros if enc is None else enc
        out = np.empty((_kern.O_SIZE, n, 2))
        status = self._kernel(
            self._par, self._state, gyro, enc_arr, xd, xd_d, xd_dd, out, dt, mode, enc_dt
        )
        if status:
            if status < 6:
                _check_inputs(gyro, enc, xd, xd_d, xd_dd)
                raise ValueError(f"{self.kind}: non-finite input (status {status})")
            est._t_prev = t  # the reference path has advanced the estimator too
            if enc is not None:
                est._t_enc = t
            # Guard: finite inputs and validated gains should never get here.
            raise ValueError(f"{self.kind}: non-finite torque from finite inputs: {out[0]!r}")
        est._t_prev = t
        if enc is not None:
            est._t_enc = t
        res: ControlOutput = object.__new__(ControlOutput)
        # Filling __dict__ directly skips the frozen dataclass's per-field
        # object.__setattr__; same object.
        signals = dict(zip(SIGNAL_NAMES, out[2:], strict=True))
        res.__dict__.update(torque_cmd_nm=out[0], torque_sat_nm=out[1], signals=signals)
        return res

    # -- kernel state -------------------------------------------------------------
    def kernel_arrays(self) -> tuple[FloatArray, FloatArray]:
        """``(par, state)`` of the compiled step (kernel backend; ``state`` is the live one).

        For a compiled loop that performs :meth:`step` itself (``isp_core._loop_kernel``),
        with the per-step timing of :meth:`kernel_schedule`.
        """
        if self.backend != "kernel":
            raise RuntimeError("kernel_arrays: the numpy backend has no kernel state")
        return self._par, self._state

    def kernel_schedule(
        self, t_s: FloatArray, has_encoder: NDArray[np.bool_]
    ) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
        """Timing of :meth:`step` calls at ``t_s`` (T,), with an encoder sample where
        ``has_encoder``: ``(dt, encoder mode, encoder dt)``, each (T,), as the calls
        would derive them (and the estimator clock advanced as they would).

        Raises
        ------
        ValueError
            Non-finite or non-increasing time (as :meth:`step`).
        """
        est = self._est
        n = t_s.shape[0]
        dt = np.zeros(n)
        mode = np.zeros(n, dtype=np.int64)
        enc_dt = np.zeros(n)
        t_prev, t_enc = est._t_prev, est._t_enc
        for k in range(n):
            t = float(t_s[k])
            if not math.isfinite(t):
                raise ValueError(f"t_s must be finite, got {t!r}")
            if t_prev is not None:
                dt[k] = t - t_prev
                if not dt[k] > 0.0:
                    raise ValueError(f"t_s must increase: got {t!r} after {t_prev!r}")
            has = bool(has_encoder[k])
            mode[k], enc_dt[k] = _encoder_timing(t, t_enc, has, est.extrapolate)
            t_prev = t
            if has:
                t_enc = t
        est._t_prev, est._t_enc = t_prev, t_enc
        return dt, mode, enc_dt

    def _kernel_fields(self) -> tuple[tuple[str, int], ...]:
        """``(attribute, state column)`` of the subclass's numpy state (see ``_kern``)."""
        return ()

    def _kernel_params(self) -> FloatArray:
        """The kernel's ``par`` from :attr:`params` (layout: ``isp_core._controller_kernels``)."""
        k = _kern
        p = self.params
        g, bs, nn, sm, pid, ad = p.backstepping, p.bsmc, p.bsmc_nn, p.smc, p.pid, p.adrc
        m = nn.n_neurons if self.kind == "bsmc_nn" else 0
        par = np.zeros(k.P_SIZE + 3 * m)
        par[k.P_KIND] = k.KIND_CODES[self.kind]
        par[k.P_TLIM] = self._lim
        par[k.P_NOM : k.P_NOM + 12] = p.nominal.components
        par[k.P_COUPLING] = float(p.nominal.coupling_terms)
        par[k.P_PAPER_GAIN] = float(p.nominal.azimuth_gain == "paper")
        par[k.P_MIN_COS] = p.nominal.min_cos_elevation
        par[k.P_K1] = g.k1
        par[k.P_C1] = g.c1
        par[k.P_H] = g.h
        par[k.P_KLAM] = g.k_lambda
        par[k.P_MU] = g.mu
        par[k.P_INSIDE] = np.nextafter(g.mu, 0.0)
        par[k.P_SW_GAIN] = bs.f_bar + g.h * bs.phi  # as BsmcController._robust_term
        par[k.P_SW_SAT] = float(bs.switching == "saturation")
        par[k.P_SW_BL] = bs.boundary_layer
        par[k.P_M] = m
        par[k.P_G1] = nn.gamma1
        par[k.P_G2] = nn.gamma2
        par[k.P_ROBUST] = _kern.ROBUST_CODES[nn.robust]
        par[k.P_SIGMA] = nn.sigma
        par[k.P_MAXN] = nn.max_weight_norm
        par[k.P_MAXEPS] = nn.max_eps_hat
        par[k.P_MAXDT] = nn.max_adapt_step_s
        par[k.P_FREEZE] = float(nn.saturation_freeze)
        if m:
            # exactly BsmcNnController._apply_gains (the factorised Eq. 30)
            from .rbf import rbf_centres

            lo, hi = nn.centre_range
            c = rbf_centres(m, lo, hi, 2)[:, 0]
            inv_scale = 1.0 / np.asarray(nn.input_scale, dtype=np.float64)
            inv_w2 = 1.0 / (nn.width * nn.width)
            par[k.P_INV_S0] = inv_scale[0]
            par[k.P_INV_S1] = inv_scale[1]
            par[k.P_INV_W2] = inv_w2
            c2 = 2.0 * c * inv_w2
            lk2 = -2.0 * c * c * inv_w2
            par[k.P_SIZE : k.P_SIZE + m] = c2
            par[k.P_SIZE + m : k.P_SIZE + 2 * m] = lk2
            first = (np.arange(m) // k.EXP_BLOCK) * k.EXP_BLOCK
            par[k.P_SIZE + 2 * m :] = np.exp(lk2 - lk2[first])
            par[k.P_D2] = (c2[-1] - c2[0]) / (m - 1)
        par[k.P_SMC_C] = sm.c
        par[k.P_SMC_K] = sm.k
        par[k.P_SMC_ETA] = sm.eta
        par[k.P_SMC_SAT] = float(sm.switching == "saturation")
        par[k.P_SMC_BL] = sm.boundary_layer
        par[k.P_PID_KPA : k.P_PID_KPA + 2] = pid.angle_kp
        par[k.P_PID_KIA : k.P_PID_KIA + 2] = pid.angle_ki
        par[k.P_PID_KP : k.P_PID_KP + 2] = pid.rate_kp
        par[k.P_PID_KI : k.P_PID_KI + 2] = pid.rate_ki
        par[k.P_PID_KD : k.P_PID_KD + 2] = pid.rate_kd
        par[k.P_PID_TAU] = pid.derivative_filter_tau_s
        par[k.P_PID_AW] = _kern.AW_CODES[pid.anti_windup]
        par[k.P_PID_KB] = pid.back_calculation_gain
        par[k.P_PID_FF] = float(pid.accel_feedforward)
        # as adrc.eso_step / AdrcController._control write them (same rounding)
        par[k.P_ADRC_L1] = 3.0 * ad.omega_o
        par[k.P_ADRC_L2] = 3.0 * ad.omega_o**2
        par[k.P_ADRC_L3] = ad.omega_o**3
        par[k.P_ADRC_KP] = ad.omega_c**2
        par[k.P_ADRC_KD] = 2.0 * ad.omega_c
        par[k.P_ADRC_B0S] = ad.b0_scale
        return par

    def _all_fields(self) -> tuple[tuple[Any, str, int], ...]:
        est = self._est
        own: tuple[tuple[Any, str, int], ...] = (
            (est, "los_rad", _kern.X_LOS),
            (est, "los_rate_rad_s", _kern.X_LOS_D),
            (est, "joint_rad", _kern.X_Q),
            (est, "joint_rate_rad_s", _kern.X_QD),
            (est, "_enc_last", _kern.X_ENC),
        )
        return own + tuple((self, name, col) for name, col in self._kernel_fields())

    def _pack_state(self) -> FloatArray:
        """The kernel's ``state`` from the numpy-side state (after a reset)."""
        n = self._n
        m = self.params.bsmc_nn.n_neurons if self.kind == "bsmc_nn" else 0
        state = np.zeros((n, _kern.X_SIZE + 4 * m))
        for obj, name, col in self._all_fields():
            arr = getattr(obj, name, None)
            if arr is not None:
                flat = np.asarray(arr, dtype=np.float64).reshape(n, -1)
                state[:, col : col + flat.shape[1]] = flat
        return state

    def sync_state(self) -> None:
        """Copy the kernel's state into the numpy-side attributes (kernel backend only).

        For inspection and tests; the kernel keeps running on its own copy.
        """
        if self.backend != "kernel":
            return
        for obj, name, col in self._all_fields():
            arr = getattr(obj, name, None)
            if arr is not None:
                shape = np.shape(arr)
                width = int(np.prod(shape[1:]))
                setattr(obj, name, self._state[:, col : col + width].reshape(shape).copy())

    def set_gains(self, flat_params: Mapping[str, Any]) -> None:
        """Validate a full parameter set and adopt its gains; unchanged on refusal.

        Raises
        ------
        ConfigError
            Violated stability/sanity condition, or a change to a read-only parameter
            (``type``, ``bsmc_nn.n_neurons``).
        """
        from ..config import ConfigError
        from .gains import PARAM_SPECS, ControllerParams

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
        if self.backend == "kernel":
            self._par = self._kernel_params()
            self.hold_adaptation(self._hold)

    @property
    def adaptation_held(self) -> bool:
        """Whether :meth:`hold_adaptation` holds the adaptive laws now."""
        return self._hold

    def hold_adaptation(self, hold: bool) -> None:
        """Hold the adaptive laws (BSMC-NN Eqs. 48-49) on the next steps, or release them.

        For a step on a *stale* sample (a real-time controller catching up on samples
        whose periods are over: the torque it computes for them was never applied), so
        that the estimator still integrates every gyro sample while the network learns
        nothing from them. Other controllers have nothing to hold.
        """
        self._hold = bool(hold)
        if self.backend == "kernel" and self.kind == "bsmc_nn":
            # the kernel's gap rule with a negative bound: no interval qualifies
            self._par[_kern.P_MAXDT] = -1.0 if hold else self.params.bsmc_nn.max_adapt_step_s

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


def _encoder_timing(
    t: float, t_enc: float | None, has_sample: bool, extrapolate: bool
) -> tuple[int, float]:
    """``(ENC_* mode, time since the last encoder sample)`` of a step at ``t`` [s]."""
    if has_sample:
        if t_enc is None:
            return _kern.ENC_FIRST, 0.0
        return _kern.ENC_SAMPLE, t - t_enc
    if extrapolate and t_enc is not None:
        return _kern.ENC_EXTRAPOLATE, t - t_enc
    return _kern.ENC_NONE, 0.0


def _shaped_inputs(
    n: int, gyro_rad_s: FloatArray, encoder_rad: FloatArray | None, reference: Reference
) -> tuple[FloatArray, FloatArray | None, FloatArray, FloatArray, FloatArray]:
    """The shape checks of :meth:`ControllerBase.step` (both backends), in its order."""
    gyro = check_shape(gyro_rad_s, n, 3, "gyro_rad_s")
    enc = None if encoder_rad is None else check_shape(encoder_rad, n, 2, "encoder_rad")
    xd = check_shape(reference.angle_rad, n, 2, "reference.angle_rad")
    xd_d = check_shape(reference.rate_rad_s, n, 2, "reference.rate_rad_s")
    xd_dd = check_shape(reference.accel_rad_s2, n, 2, "reference.accel_rad_s2")
    return gyro, enc, xd, xd_d, xd_dd


def _check_inputs(
    gyro: FloatArray,
    enc: FloatArray | None,
    xd: FloatArray,
    xd_d: FloatArray,
    xd_dd: FloatArray,
) -> None:
    """The finite checks of :meth:`ControllerBase.step`, in its order (same messages)."""
    check_finite(gyro, "gyro_rad_s")
    if enc is not None:
        check_finite(enc, "encoder_rad")
    check_finite(xd, "reference.angle_rad")
    check_finite(xd_d, "reference.rate_rad_s")
    check_finite(xd_dd, "reference.accel_rad_s2")


def switching(s: FloatArray, kind: str, boundary_layer: float) -> FloatArray:
    """``sgn(s)`` (``kind="sign"``, with sgn(0) = 0) or ``sat(s / Phi)`` (``"saturation"``)."""
    if kind == "sign":
        return np.sign(s)
    return np.clip(s / boundary_layer, -1.0, 1.0)
