"""The controllers: one generic kernel-driven step, and each law's class tying it to its module.

:class:`ControllerBase` does what every controller shares: the input checks, the
estimator's clock (``dt``, encoder intervals), the kernel arrays, saturation, live gains.
The numbers come from the compiled step (:mod:`.kernel`, one loop over the members with
scalar math; the state lives in one array). A subclass names its law and says how its
module packs the gains (:meth:`~ControllerBase._pack_law`), how large its state is and
what it holds after a reset; it fills nothing of another law.

Internal integrators are advanced at the start of step ``k`` over ``[t_{k-1}, t_k]``
with the quantities of step ``k-1`` (the torque ``T_u`` applied over that interval),
then the law is evaluated at ``t_k``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import ConfigError
from . import adrc, bsmc, bsmc_nn, kernel, pid, smc
from .base import (
    SIGNAL_NAMES,
    ControlOutput,
    Reference,
    check_finite,
    check_inputs,
    check_shape,
    shaped_inputs,
)
from .gains import PARAM_SPECS, ControllerParams
from .law import (
    ENC_EXTRAPOLATE,
    ENC_FIRST,
    ENC_NONE,
    ENC_SAMPLE,
    O_SIZE,
    P_COUPLING,
    P_KIND,
    P_MIN_COS,
    P_NOM,
    P_PAPER_GAIN,
    P_TLIM,
    X_ENC,
    X_LAW,
    X_LOS,
    X_OVERRIDE,
    X_Q,
)

__all__ = [
    "AdrcController",
    "BsmcController",
    "BsmcNnController",
    "CascadedPidController",
    "ControllerBase",
    "SmcController",
]

FloatArray = NDArray[np.float64]

#: The estimator's part of the state, ``(name, first column, columns)``.
_ESTIMATOR_FIELDS: tuple[tuple[str, int, int], ...] = (
    ("los_rad", X_LOS, 2),
    ("los_rate_rad_s", X_LOS + 2, 2),
    ("joint_rad", X_Q, 2),
    ("joint_rate_rad_s", X_Q + 2, 2),
    ("encoder_last_rad", X_ENC, 2),
)


class ControllerBase:
    """Shared machinery: input checks, estimator clock, kernel arrays, saturation, gains.

    Parameters
    ----------
    params : ControllerParams
    n_batch : int
        Batch size N.

    Notes
    -----
    The arrays of a :class:`ControlOutput` are views into one fresh ``(12, N, 2)`` buffer
    per step (never overwritten later). :meth:`state` copies a part of the live state.
    """

    #: ``type`` value of the subclass.
    kind: str = ""

    def __init__(self, params: ControllerParams, n_batch: int) -> None:
        if not isinstance(n_batch, int) or n_batch < 1:
            raise ValueError(f"n_batch must be a positive integer, got {n_batch!r}")
        self._n = n_batch
        self.params = params
        self._extrapolate = params.extrapolate_joints
        self._t_prev: float | None = None
        self._t_enc: float | None = None
        self._zeros = np.zeros((n_batch, 2))
        self._zeros.flags.writeable = False
        self._hold = False
        self._kernel = kernel.control_kernel()
        self._par = self._pack()
        self._state = np.zeros((n_batch, self._state_size()))
        self._reset_state(self._zeros)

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
        self._t_prev = None
        self._t_enc = None
        self._reset_state(los, q0)

    def _reset_state(self, los: FloatArray, q0: FloatArray | None = None) -> None:
        """Estimator at ``los``, joints at ``q0`` (zeros if None), the law's initial state."""
        st = self._state
        st[...] = 0.0
        st[:, X_LOS : X_LOS + 2] = los
        if q0 is not None:
            st[:, X_Q : X_Q + 2] = q0
            st[:, X_ENC : X_ENC + 2] = q0
        self._init_law_state(st, los)

    def step(
        self,
        t_s: float,
        gyro_rad_s: FloatArray,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """One control step at ``t_s`` (see the module docstring and DESIGN.md).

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
        n = self._n
        gyro, enc, xd, xd_d, xd_dd = shaped_inputs(n, gyro_rad_s, encoder_rad, reference)
        if not math.isfinite(t_s):
            check_inputs(gyro, enc, xd, xd_d, xd_dd)  # an input's NaN is reported first
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        t = float(t_s)
        t_prev = self._t_prev
        if t_prev is None:
            dt = 0.0
        else:
            dt = t - t_prev
            if not dt > 0.0:
                check_inputs(gyro, enc, xd, xd_d, xd_dd)
                raise ValueError(f"t_s must increase: got {t!r} after {t_prev!r}")
        mode, enc_dt = _encoder_timing(t, self._t_enc, enc is not None, self._extrapolate)
        enc_arr = self._zeros if enc is None else enc
        out = np.empty((O_SIZE, n, 2))
        status = self._kernel(
            self._par, self._state, gyro, enc_arr, xd, xd_d, xd_dd, out, dt, mode, enc_dt
        )
        if status:
            if status < 6:
                check_inputs(gyro, enc, xd, xd_d, xd_dd)
                raise ValueError(f"{self.kind}: non-finite input (status {status})")
            self._t_prev = t  # the state has advanced
            if enc is not None:
                self._t_enc = t
            # Guard: finite inputs and validated gains should never get here.
            raise ValueError(f"{self.kind}: non-finite torque from finite inputs: {out[0]!r}")
        self._t_prev = t
        if enc is not None:
            self._t_enc = t
        res: ControlOutput = object.__new__(ControlOutput)
        # Filling __dict__ directly skips the frozen dataclass's per-field
        # object.__setattr__; same object.
        signals = dict(zip(SIGNAL_NAMES, out[2:], strict=True))
        res.__dict__.update(torque_cmd_nm=out[0], torque_sat_nm=out[1], signals=signals)
        return res

    # -- kernel state -------------------------------------------------------------
    def kernel_arrays(self) -> tuple[FloatArray, FloatArray]:
        """``(par, state)`` of the compiled step (``state`` is the live one).

        For a compiled loop that performs :meth:`step` itself (``isp_core._loop_kernel``),
        with the per-step timing of :meth:`kernel_schedule`.
        """
        return self._par, self._state

    def kernel_schedule(
        self, t_s: FloatArray, has_encoder: NDArray[np.bool_]
    ) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
        """Timing of :meth:`step` calls at ``t_s`` (T,), with an encoder sample where
        ``has_encoder``: ``(dt, encoder mode, encoder dt)``, each (T,), as the calls
        would derive them (and the clock advanced as they would).

        Raises
        ------
        ValueError
            Non-finite or non-increasing time (as :meth:`step`).
        """
        n = t_s.shape[0]
        dt = np.zeros(n)
        mode = np.zeros(n, dtype=np.int64)
        enc_dt = np.zeros(n)
        t_prev, t_enc = self._t_prev, self._t_enc
        for k in range(n):
            t = float(t_s[k])
            if not math.isfinite(t):
                raise ValueError(f"t_s must be finite, got {t!r}")
            if t_prev is not None:
                dt[k] = t - t_prev
                if not dt[k] > 0.0:
                    raise ValueError(f"t_s must increase: got {t!r} after {t_prev!r}")
            has = bool(has_encoder[k])
            mode[k], enc_dt[k] = _encoder_timing(t, t_enc, has, self._extrapolate)
            t_prev = t
            if has:
                t_enc = t
        self._t_prev, self._t_enc = t_prev, t_enc
        return dt, mode, enc_dt

    def state(self, name: str) -> FloatArray:
        """A copy of part ``name`` of the live state, shape (N, columns).

        Names: the estimator's ``los_rad``, ``los_rate_rad_s``, ``joint_rad``,
        ``joint_rate_rad_s``, ``encoder_last_rad``, and the law's (:meth:`state_names`).
        """
        for field, col, width in (*_ESTIMATOR_FIELDS, *self._state_fields()):
            if field == name:
                return self._state[:, col : col + width].copy()
        raise KeyError(f"{self.kind}: no state {name!r} (one of {', '.join(self.state_names())})")

    def state_names(self) -> tuple[str, ...]:
        """Names :meth:`state` knows."""
        return tuple(f for f, _, _ in (*_ESTIMATOR_FIELDS, *self._state_fields()))

    def _pack(self) -> FloatArray:
        """The kernel's ``par``: the law's slots (:meth:`_pack_law`), then the header."""
        p = self.params
        par = self._pack_law()
        par[P_KIND] = kernel.KIND_CODES[self.kind]
        par[P_TLIM] = float(p.torque_limit_nm)
        par[P_NOM : P_NOM + 12] = p.nominal.components
        par[P_COUPLING] = float(p.nominal.coupling_terms)
        par[P_PAPER_GAIN] = float(p.nominal.azimuth_gain == "paper")
        par[P_MIN_COS] = p.nominal.min_cos_elevation
        return par

    def set_gains(self, flat_params: Mapping[str, Any]) -> None:
        """Validate a full parameter set and adopt its gains; unchanged on refusal.

        :meth:`check_gains` then :meth:`adopt_gains`. The learned state (weights,
        ``zeta``, integrators) is kept.

        Raises
        ------
        ConfigError
            As :meth:`check_gains`.
        """
        self.adopt_gains(self.check_gains(flat_params))

    def check_gains(self, flat_params: Mapping[str, Any]) -> ControllerParams:
        """Judge a full parameter set for this running controller; change nothing.

        For a ROS node's on-set-parameters callback (the one judgement of a change);
        the post-set callback then hands the result to :meth:`adopt_gains`.

        Returns
        -------
        ControllerParams
            The checked gains.

        Raises
        ------
        ConfigError
            A missing, unknown or out-of-range parameter, a violated stability/sanity
            condition, or a change to a read-only parameter (``type``,
            ``bsmc_nn.n_neurons``).
        """
        new = ControllerParams.from_params(flat_params, check_stability=False)
        if new.type != self.kind:
            raise ConfigError(f"type: read-only, cannot change '{self.kind}' to '{new.type}'")
        for spec in PARAM_SPECS:
            if spec.read_only and new.values[spec.name] != self.params.values[spec.name]:
                raise ConfigError(f"{spec.name}: read-only on a running controller")
        new.check_conditions()
        return new

    def adopt_gains(self, checked: ControllerParams) -> None:
        """Adopt gains that :meth:`check_gains` returned (not judged again).

        The learned state (weights, ``zeta``, integrators) is kept.
        """
        self.params = checked
        self._extrapolate = checked.extrapolate_joints
        self._par = self._pack()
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

    def note_applied(self, torque_nm: FloatArray, overridden: NDArray[np.bool_]) -> None:
        """Tell the law which members' drives got another torque than its own at the last
        step (the safety supervisor's fallback, hold, ramp or zero), and that torque.

        Over the interval that follows, those members learn nothing: BSMC-NN's adaptive
        laws (Eqs. 48-49) and the PID's integrators hold, since the error then answers
        the supervisor's torque, not the law's (a network that kept learning through a
        0.1 s lag fallback came back with a "disturbance" many times the real one). The
        ADRC's observer integrates the torque applied, as its model says. Call it after
        :meth:`step`; the next :meth:`step` reads it and clears it.

        Parameters
        ----------
        torque_nm : ndarray, shape (N, 2)
            The torque sent to each member's drive at the last step [N m].
        overridden : ndarray of bool, shape (N,)
            Members whose torque was not the law's ``T_u``.
        """
        rows = np.flatnonzero(overridden)
        if rows.size == 0:
            return
        self._state[rows, X_OVERRIDE] = 1.0
        self._note_applied_law(rows, check_shape(torque_nm, self._n, 2, "torque_nm")[rows])

    # -- what a law's class says ------------------------------------------------------
    def _note_applied_law(self, rows: NDArray[np.intp], torque_nm: FloatArray) -> None:
        """The law's part of :meth:`note_applied` for members ``rows`` (M,), their
        applied torque (M, 2): nothing, unless the law models its input."""

    def _pack_law(self) -> FloatArray:
        """The kernel's ``par`` with the law's slots filled (its module's ``pack``)."""
        raise NotImplementedError

    def _state_size(self) -> int:
        """Columns of the kernel's state."""
        return X_LAW

    def _state_fields(self) -> tuple[tuple[str, int, int], ...]:
        """``(name, first column, columns)`` of the law's state."""
        return ()

    def _init_law_state(self, state: FloatArray, los: FloatArray) -> None:
        """Write the law's part of ``state`` after a reset (estimator at ``los`` (N, 2))."""


class SmcController(ControllerBase):
    """Classic SMC on both axes (:mod:`.smc`; own tuning, same torque limit)."""

    kind = "smc"

    def _pack_law(self) -> FloatArray:
        return smc.pack(self.params.smc)


class BsmcController(ControllerBase):
    """Backstepping SMC of Eq. 42 with the auxiliary system of Eq. 37, both axes (:mod:`.bsmc`)."""

    kind = "bsmc"

    def _pack_law(self) -> FloatArray:
        return bsmc.pack(self.params.backstepping, self.params.bsmc)

    def _state_size(self) -> int:
        return bsmc.X_SIZE

    def _state_fields(self) -> tuple[tuple[str, int, int], ...]:
        return bsmc.STATE_FIELDS

    def _init_law_state(self, state: FloatArray, los: FloatArray) -> None:
        bsmc.init_state(state, self.params.backstepping)


class BsmcNnController(ControllerBase):
    """BSMC-NN of Eq. 46 on both axes, one network per axis and member (:mod:`.bsmc_nn`)."""

    kind = "bsmc_nn"

    def _pack_law(self) -> FloatArray:
        return bsmc_nn.pack(self.params.backstepping, self.params.bsmc_nn)

    def _state_size(self) -> int:
        return bsmc_nn.state_size(self.params.bsmc_nn)

    def _state_fields(self) -> tuple[tuple[str, int, int], ...]:
        return bsmc_nn.state_fields(self.params.bsmc_nn)

    def _init_law_state(self, state: FloatArray, los: FloatArray) -> None:
        bsmc_nn.init_state(state, self.params.backstepping, self.params.bsmc_nn)

    def hold_adaptation(self, hold: bool) -> None:
        super().hold_adaptation(hold)
        bsmc_nn.set_hold(self._par, self._hold, self.params.bsmc_nn)


class CascadedPidController(ControllerBase):
    """Cascaded PID with derivative filter and anti-windup, both axes (:mod:`.pid`)."""

    kind = "pid"

    def _pack_law(self) -> FloatArray:
        return pid.pack(self.params.pid)

    def _state_size(self) -> int:
        return pid.X_SIZE

    def _state_fields(self) -> tuple[tuple[str, int, int], ...]:
        return pid.STATE_FIELDS


class AdrcController(ControllerBase):
    """Linear ADRC on both axes (:mod:`.adrc`)."""

    kind = "adrc"

    def _pack_law(self) -> FloatArray:
        return adrc.pack(self.params.adrc)

    def _state_size(self) -> int:
        return adrc.X_SIZE

    def _state_fields(self) -> tuple[tuple[str, int, int], ...]:
        return adrc.STATE_FIELDS

    def _init_law_state(self, state: FloatArray, los: FloatArray) -> None:
        adrc.init_state(state, los)

    def _note_applied_law(self, rows: NDArray[np.intp], torque_nm: FloatArray) -> None:
        # the ESO's input over the next interval is the torque the drive got (adrc.after)
        b0 = self._state[rows, adrc.X_B0 : adrc.X_B0 + 2]
        self._state[rows, adrc.X_B0U : adrc.X_B0U + 2] = b0 * torque_nm


def _encoder_timing(
    t: float, t_enc: float | None, has_sample: bool, extrapolate: bool
) -> tuple[int, float]:
    """``(ENC_* mode, time since the last encoder sample)`` of a step at ``t`` [s]."""
    if has_sample:
        if t_enc is None:
            return ENC_FIRST, 0.0
        return ENC_SAMPLE, t - t_enc
    if extrapolate and t_enc is not None:
        return ENC_EXTRAPOLATE, t - t_enc
    return ENC_NONE, 0.0
