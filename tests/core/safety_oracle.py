"""The oracle of the safety supervisor: its per-step logic vectorised in numpy over the batch.

The production path (:class:`isp_core.safety.SafetySupervisor`) steps compiled kernels
(:mod:`isp_core._safety_kernel`); this is the numpy implementation it replaced, kept as
the reference that ``test_safety_kernel.py`` holds the kernels to (states, reasons,
counters and torques on random fault sequences). Same constructor and ``step``.
"""

from __future__ import annotations

import math

import numpy as np
from isp_core.controllers.base import SIGNAL_NAMES, Controller, ControlOutput, Reference
from isp_core.controllers.estimator import los_axis_rates
from isp_core.safety import (
    SafetyParams,
    SafetyState,
    SafetyStatus,
    bumpless_reset,
    ramp_factor,
)
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _rows(mask: NDArray[np.bool_]) -> BoolArray:
    return np.asarray(np.all(mask, axis=1), dtype=bool)


def _any_rows(mask: NDArray[np.bool_]) -> BoolArray:
    return np.asarray(np.any(mask, axis=1), dtype=bool)


class OracleSupervisor:
    """``SafetySupervisor`` in numpy (same constructor, ``reset``, ``step``, status)."""

    def __init__(
        self,
        controller: Controller,
        params: SafetyParams,
        torque_limit_nm: float,
        max_weight_norm: float = math.inf,
    ) -> None:
        if not (torque_limit_nm > 0.0 and math.isfinite(torque_limit_nm)):
            raise ValueError(f"torque_limit_nm must be positive and finite, got {torque_limit_nm}")
        self.inner = controller
        self.params = params
        self._lim = float(torque_limit_nm)
        self._max_wn = float(max_weight_norm)
        n = controller.n_batch
        self._n = n
        self._enc_lo = np.asarray(params.encoder_min_rad, dtype=np.float64)
        self._enc_hi = np.asarray(params.encoder_max_rad, dtype=np.float64)
        self._kd = np.asarray(params.fallback_damping_nm_s_rad, dtype=np.float64)
        self.time_jumps = 0
        self.faults_latched = 0
        self.gyro_dropouts = 0
        self.encoder_fallbacks = 0
        self.lag_fallbacks = 0
        self._clear_state(np.zeros((n, 2)))

    # ------------------------------------------------------------------ protocol
    @property
    def n_batch(self) -> int:
        """Batch size N."""
        return self._n

    def reset(self, initial_los_rad: FloatArray, initial_joint_angles_rad: FloatArray) -> None:
        """Reset the controller and the supervisor (faults cleared, no ramp: a clean start)."""
        self.inner.reset(initial_los_rad, initial_joint_angles_rad)
        self._clear_state(np.array(initial_joint_angles_rad, dtype=np.float64))

    def _clear_state(self, q0: FloatArray) -> None:
        n = self._n
        self._t_prev: float | None = None
        self._last_gyro = np.zeros((n, 3))
        self._last_enc = q0.reshape(n, 2).copy()
        self._last_los: FloatArray | None = None
        self._last_torque = np.zeros((n, 2))
        self._t_gyro = np.full(n, np.nan)
        self._t_enc = np.full(n, np.nan)
        self._t_enc_change = np.full(n, np.nan)
        self._motion = np.zeros(n)
        self._fault = np.zeros(n, dtype=bool)
        self._fault_reason = [""] * n
        self._ramp_start = np.full(n, -np.inf)
        self._ramp_pending = np.zeros(n, dtype=bool)
        self._ramp_from = np.zeros((n, 2))
        self._modes = np.zeros(n, dtype=np.int64)
        self._reasons = [""] * n
        self._pending_los: FloatArray | None = None
        self._reinit_pending = False
        self._sat_share = np.zeros(n)  # saturated-time share, exponential window
        self._err_avg = np.zeros(n)  # |z1| over the same window
        self._err_lags = np.zeros(n)  # lag fallbacks so far when it went beyond
        self._err_since = np.full(n, np.nan)  # |z1| beyond tracking_error_max_rad since
        self._err_within = np.full(n, np.nan)  # ... back within it (inside a dwell) since
        self._gyro_out = np.zeros(n, dtype=bool)  # lost beyond gyro_timeout_s, not latched
        self._gyro_since = np.full(n, np.nan)  # start of the gap-free gyro stream
        self._armed = np.zeros(n, dtype=bool)  # the gyro-lost latch (the start rule)
        self._lag = False  # behind its samples (set_lag), this step and the one before
        self._lag_was = False
        self._lag_s = 0.0
        self._command_age_s = 0.0
        self._bias = np.zeros((n, 2))  # the torque held under the lag fallback's damping

    # ------------------------------------------------------------------ commands
    def clear_fault(self) -> None:
        """Unlatch every fault; the controller is re-initialised at the next step and ramps in.

        The re-initialisation (:func:`bumpless_reset`) uses the last LOS estimate and
        the last valid encoder reading; the torque ramps from zero over
        ``safety.takeover_ramp_s``. A condition that is still present faults again.
        """
        self._fault[:] = False
        self._fault_reason = [""] * self._n
        self._sat_share[:] = 0.0
        self._err_avg[:] = 0.0
        self._takeover_next(np.ones(self._n, dtype=bool), np.zeros((self._n, 2)))

    def takeover(self) -> None:
        """Bumpless takeover of a restarted controller at the next :meth:`step`.

        The controller is re-initialised from the current measurements
        (:func:`bumpless_reset`) and its torque ramps in from zero.
        """
        self._takeover_next(np.ones(self._n, dtype=bool), np.zeros((self._n, 2)))

    def _takeover_next(self, members: BoolArray, start_torque: FloatArray) -> None:
        self._pending_los = self._last_los
        self._reinit_pending = True
        self._ramp_pending |= members
        self._ramp_from = np.where(members[:, None], start_torque, self._ramp_from)

    @property
    def status(self) -> SafetyStatus:
        """Current state and reason (worst member), counters (for ``/diagnostics``)."""
        counters = (
            self.time_jumps,
            self.faults_latched,
            self.gyro_dropouts,
            self.encoder_fallbacks,
            self.lag_fallbacks,
        )
        return SafetyStatus.of_members(self._modes, self._reasons, counters)

    @property
    def state(self) -> SafetyState:
        """Worst member state."""
        return SafetyState(int(self._modes.max()))

    @property
    def member_states(self) -> NDArray[np.int64]:
        """Per-member state codes (N,) (:class:`SafetyState` values)."""
        return self._modes.copy()

    # ------------------------------------------------------------------ step
    def set_lag(self, lag_s: float, backlog: bool, command_age_s: float = 0.0) -> None:
        """``SafetySupervisor.set_lag``: behind beyond lag_limit_s in a backlog, or the
        drive's command older than it, back when both are within half of it."""
        limit = self.params.lag_limit_s
        if self._lag:
            self._lag = max(lag_s, command_age_s) > 0.5 * limit
        else:
            self._lag = (backlog and lag_s > limit) or command_age_s > limit
        self._lag_s = float(lag_s)
        self._command_age_s = float(command_age_s)

    def _latch(self, members: BoolArray, reason: str) -> None:
        new = members & ~self._fault
        if new.any():
            self.faults_latched += int(new.sum())
            for i in np.flatnonzero(new):
                self._fault_reason[i] = reason
        self._fault |= members

    def step(
        self,
        t_s: float,
        gyro_rad_s: FloatArray | None,
        encoder_rad: FloatArray | None,
        reference: Reference,
    ) -> ControlOutput:
        """``SafetySupervisor.step`` (same contract)."""
        n = self._n
        p = self.params
        t = float(t_s)
        gyro = None if gyro_rad_s is None else np.asarray(gyro_rad_s, dtype=np.float64)
        if gyro is not None and gyro.shape != (n, 3):
            raise ValueError(f"gyro_rad_s: expected shape ({n}, 3), got {gyro.shape}")
        enc = None if encoder_rad is None else np.asarray(encoder_rad, dtype=np.float64)
        if enc is not None and enc.shape != (n, 2):
            raise ValueError(f"encoder_rad: expected shape ({n}, 2), got {enc.shape}")
        reasons = [""] * n

        # ---- time
        if not math.isfinite(t):
            self._latch(np.ones(n, dtype=bool), f"time: non-finite t = {t_s!r}")
            return self._output(t, None, reasons, np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
        dt = 0.0
        jump = ""
        if self._t_prev is not None:
            dt = t - self._t_prev
            if not dt > 0.0:
                jump = f"time jump back by {0.0 - dt:.6g} s (t {self._t_prev:.6g} -> {t:.6g})"
            elif dt > p.max_time_step_s:
                jump = f"time jump forward by {dt:.6g} s (t {self._t_prev:.6g} -> {t:.6g})"
        if jump:
            self.time_jumps += 1
            dt = 0.0
            for arr in (self._t_gyro, self._t_enc, self._t_enc_change):
                arr[:] = t
            self._motion[:] = 0.0
            self._takeover_next(~self._fault, self._last_torque)
        for arr in (self._t_gyro, self._t_enc, self._t_enc_change):
            np.copyto(arr, t, where=np.isnan(arr))
        self._t_prev = t

        # ---- gyro
        if gyro is None:
            g_ok = np.zeros(n, dtype=bool)
            g_use = self._last_gyro
        else:
            finite = _rows(np.isfinite(gyro))
            safe_g = np.where(np.isfinite(gyro), gyro, 0.0)
            over = finite & _any_rows(np.abs(safe_g) > p.gyro_max_rad_s)
            if over.any():
                self._latch(over, f"gyro out of range (|w| > {p.gyro_max_rad_s:g} rad/s)")
            g_ok = finite & ~over
            g_use = np.where(g_ok[:, None], gyro, self._last_gyro)
        restart = g_ok & (np.isnan(self._gyro_since) | (t - self._t_gyro > p.gyro_timeout_s))
        self._gyro_since[restart] = t
        self._armed |= g_ok & (t - self._gyro_since >= p.gyro_timeout_s)
        self._t_gyro[g_ok] = t
        self._last_gyro = g_use.copy()
        gap = t - self._t_gyro
        lost = ~g_ok & (gap > p.gyro_timeout_s)
        latch = lost & (gap > p.gyro_lost_latch_s) & self._armed
        if latch.any():
            self._latch(latch, f"gyro lost (no valid sample for {np.max(gap[latch]):.4g} s)")
        # back after a loss: re-initialise (the estimates integrated a held sample) and
        # ramp in from the zero torque of the loss
        back = g_ok & self._gyro_out & ~self._fault
        if back.any():
            self._takeover_next(back, np.zeros((n, 2)))
        self._gyro_out = lost & ~self._fault
        holding = ~g_ok & ~self._fault

        # ---- encoder
        e_use: FloatArray | None = None
        if enc is not None:
            finite = _rows(np.isfinite(enc))
            safe = np.where(np.isfinite(enc), enc, 0.0)
            out_of = finite & _any_rows((safe < self._enc_lo) | (safe > self._enc_hi))
            if out_of.any():
                self._latch(out_of, "encoder out of range (outside safety.encoder_min/max_rad)")
            valid = finite & ~out_of
            changed = valid & _any_rows(enc != self._last_enc)
            self._t_enc[valid] = t
            self._t_enc_change[changed] = t
            self._motion[changed] = 0.0
            self._last_enc = np.where(valid[:, None], enc, self._last_enc)
            e_use = self._last_enc.copy()
        self._motion += np.sqrt(np.sum(g_use * g_use, axis=1)) * dt * g_ok
        missing = t - self._t_enc > p.encoder_timeout_s
        frozen = (t - self._t_enc_change > p.encoder_stale_s) & (
            self._motion > p.encoder_stale_motion_rad
        )
        stale = missing | frozen

        # ---- the controller (re-initialised first after a jump / takeover / clear)
        out: ControlOutput | None = None
        try:
            if self._reinit_pending:
                self._reinit_pending = False
                bumpless_reset(self.inner, reference, self._last_enc, self._pending_los)
            out = self.inner.step(t, g_use, e_use, reference)
        except (ValueError, ArithmeticError) as exc:
            self._latch(np.ones(n, dtype=bool), f"controller error: {exc}")
        if out is not None:
            los = out.signals.get("los_est_rad")
            if los is not None and np.isfinite(los).all():
                self._last_los = np.array(los, dtype=np.float64)
            # only where the controller's own torque goes out this step
            in_loop = ~holding & ~stale & ~self._fault
            self._check_lost(out, dt, in_loop & (not self._lag), in_loop)

        # ---- per-member reasons
        for i in range(n):
            if self._fault[i]:
                reasons[i] = self._fault_reason[i]
            elif holding[i] and self._gyro_out[i] and not self._armed[i]:
                reasons[i] = (
                    f"gyro lost ({gap[i] * 1e3:.3g} ms) before its stream was steady: zero "
                    "torque until it returns (no fault: a source that starts late)"
                )
            elif holding[i] and self._gyro_out[i]:
                reasons[i] = (
                    f"gyro lost ({gap[i] * 1e3:.3g} ms): zero torque until it returns (a fault "
                    f"after {p.gyro_lost_latch_s:g} s)"
                )
            elif holding[i]:
                reasons[i] = f"gyro dropout ({gap[i] * 1e3:.3g} ms): holding last torque"
            elif self._lag:
                if self._command_age_s > self._lag_s:
                    what = (
                        f"commands applied {self._command_age_s * 1e3:.1f} ms after their "
                        "sample by the drive"
                    )
                else:
                    what = (
                        f"behind the gyro: a sample processed {self._lag_s * 1e3:.1f} ms after "
                        "its on-time arrival"
                    )
                reasons[i] = (
                    f"{what} (safety.lag_limit_s = {p.lag_limit_s * 1e3:g} ms): last torque "
                    "held with rate damping and the angle pulled back"
                )
            elif stale[i]:
                why = (
                    f"no encoder sample for {t - self._t_enc[i]:.4g} s"
                    if missing[i]
                    else f"encoder frozen for {t - self._t_enc_change[i]:.4g} s while moving"
                )
                reasons[i] = f"{why}: rate-damping fallback"
            elif jump:
                reasons[i] = f"{jump}: controller re-initialised"
        return self._output(t, out, reasons, holding, stale, g_use)

    def _check_lost(
        self, out: ControlOutput, dt: float, in_control: BoolArray, in_loop: BoolArray
    ) -> None:
        """Latch a lost gimbal: sustained saturation with an error, or NN weights too large.

        The saturated share is an exponential average of "some axis of ``T_c`` beyond the
        limit" with time constant ``saturation_window_s``; with ``saturation_share`` of
        it, ``|z1| >= saturation_error_rad`` on some axis and ``|z1|`` above its own
        average over the window (growing, not being brought back) the controller has lost
        the gimbal (a healthy loop saturates only in the first catch of a moving base).
        Members whose torque is not the controller's this step (``in_control`` False:
        holding, fallback, fault) start the share anew; the tracking-error rule counts
        through the lag fallback (``in_loop``: also the members in it).
        """
        p = self.params
        t_c = np.asarray(out.torque_cmd_nm, dtype=np.float64)
        saturated = _any_rows(np.abs(t_c) > self._lim)
        err = np.max(np.abs(np.asarray(out.signals["z1"], dtype=np.float64)), axis=1)
        if dt > 0.0:
            a = -math.expm1(-dt / p.saturation_window_s)
            self._sat_share += (saturated - self._sat_share) * a
            self._err_avg += (err - self._err_avg) * a
        self._sat_share[~in_control] = 0.0
        self._err_avg[~in_control] = err[~in_control]
        # growing: above its own recent average (a saturated loop that is bringing a
        # large error back, after a knock, is not lost)
        lost = (
            in_control
            & (self._sat_share >= p.saturation_share)
            & (err >= p.saturation_error_rad)
            & (err > self._err_avg)
        )
        if lost.any():
            i = int(np.flatnonzero(lost)[0])
            self._latch(
                lost,
                f"gimbal lost: drive saturated {self._sat_share[i] * 100:.0f} % of the last "
                f"{p.saturation_window_s:g} s with a tracking error of {err[i] * 1e3:.3g} mrad",
            )
        t = self._t_prev if self._t_prev is not None else 0.0
        beyond = in_loop & (err > p.tracking_error_max_rad)
        start = beyond & np.isnan(self._err_since)
        self._err_lags = np.where(start, float(self.lag_fallbacks), self._err_lags)
        self._err_since = np.where(start, t, self._err_since)
        held = beyond & (t - self._err_since >= p.tracking_error_time_s)
        # within the bound inside a dwell: a break only once it lasts tracking_error_break_s
        inside = in_loop & ~beyond & ~np.isnan(self._err_since)
        self._err_within = np.where(
            inside, np.where(np.isnan(self._err_within), t, self._err_within), np.nan
        )
        broken = inside & (t - self._err_within >= p.tracking_error_break_s)
        self._err_since = np.where(~in_loop | broken, np.nan, self._err_since)
        self._err_within[broken] = np.nan
        if held.any():
            i = int(np.flatnonzero(held)[0])
            self._latch(
                held,
                f"gimbal lost: tracking error {err[i] * 1e3:.3g} mrad beyond "
                f"safety.tracking_error_max_rad = {p.tracking_error_max_rad:g} rad for "
                f"{t - self._err_since[i]:.3g} s"
                + (
                    f", through {lags} lag fallbacks (the controller behind its samples)"
                    if (lags := self.lag_fallbacks - int(self._err_lags[i])) > 0
                    else ""
                ),
            )
        wn = np.max(np.asarray(out.signals["nn_weight_norm"], dtype=np.float64), axis=1)
        over = in_control & (wn > self._max_wn * (1.0 + 1e-9))
        if over.any():
            i = int(np.flatnonzero(over)[0])
            self._latch(
                over,
                f"NN weight norm {wn[i]:.4g} beyond its bound bsmc_nn.max_weight_norm = "
                f"{self._max_wn:g}",
            )

    def _output(
        self,
        t: float,
        out: ControlOutput | None,
        reasons: list[str],
        holding: BoolArray,
        stale: BoolArray,
        g_use: FloatArray | None = None,
    ) -> ControlOutput:
        n = self._n
        lim = self._lim
        prev = self._modes
        modes = np.full(n, int(SafetyState.NORMAL))
        enc_stale = stale
        if self._lag and not self._lag_was:
            # behind: the last torque stays, with damping about it
            self._bias = self._last_torque.copy()
            self.lag_fallbacks += int((~self._fault).sum())
        self._lag_was = self._lag
        stale = stale | self._lag
        # leaving FALLBACK blends back in; a pending takeover starts its ramp now
        back = (prev == SafetyState.FALLBACK) & ~stale & ~holding & ~self._fault
        if back.any():
            self._ramp_pending |= back
            self._ramp_from = np.where(back[:, None], self._last_torque, self._ramp_from)
        start = self._ramp_pending & ~self._fault
        self._ramp_start = np.where(start, t, self._ramp_start)
        self._ramp_pending &= self._fault  # a faulted member keeps its pending ramp
        r = ramp_factor(t, self._ramp_start, self.params.takeover_ramp_s)
        recovering = r < 1.0
        modes[recovering] = SafetyState.RECOVERING
        modes[stale] = SafetyState.FALLBACK
        modes[holding] = SafetyState.HOLDING
        modes[self._fault] = SafetyState.FAULT
        self.gyro_dropouts += int(
            ((modes == SafetyState.HOLDING) & (prev != SafetyState.HOLDING)).sum()
        )
        self.encoder_fallbacks += int(
            ((modes == SafetyState.FALLBACK) & (prev != SafetyState.FALLBACK) & enc_stale).sum()
        )
        for i in range(n):
            if self._fault[i]:
                reasons[i] = self._fault_reason[i]
            elif modes[i] == SafetyState.RECOVERING and not reasons[i]:
                reasons[i] = f"ramping in the controller torque ({r[i] * 100:.0f} %)"
        self._modes = modes
        self._reasons = reasons
        if out is not None and not modes.any():
            self._last_torque = np.asarray(out.torque_sat_nm, dtype=np.float64)
            return out  # untouched: bit-identical to the bare controller

        ctrl = np.zeros((n, 2)) if out is None else np.asarray(out.torque_sat_nm, dtype=np.float64)
        ctrl_cmd = ctrl if out is None else np.asarray(out.torque_cmd_nm, dtype=np.float64)
        torque = ctrl_cmd.copy()
        rec = modes == SafetyState.RECOVERING
        blend = self._ramp_from + r[:, None] * (ctrl - self._ramp_from)
        torque = np.where(rec[:, None], blend, torque)
        if g_use is not None and stale.any():
            rates = los_axis_rates(g_use, self._last_enc[:, 0])
            fallback = -self._kd * rates + (self._bias if self._lag else 0.0)
            if self._lag and out is not None:
                # the angle term, tapered with the loop's delay
                lo, hi = self.params.fallback_angle_delay_s
                delay = max(self._lag_s, self._command_age_s)
                w = self.params.fallback_angle_zero_rad_s * min(
                    max((hi - delay) / (hi - lo), 0.0), 1.0
                )
                z1 = np.asarray(out.signals["z1"], dtype=np.float64)
                fallback = fallback - np.where(np.isfinite(z1), w * self._kd * z1, 0.0)
            torque = np.where((modes == SafetyState.FALLBACK)[:, None], fallback, torque)
        torque = np.where((modes == SafetyState.HOLDING)[:, None], self._last_torque, torque)
        torque = np.where(self._gyro_out[:, None], 0.0, torque)
        torque = np.where((modes == SafetyState.FAULT)[:, None], 0.0, torque)
        bad = ~_rows(np.isfinite(torque))
        if bad.any():  # never expected: the last line of defence against a NaN torque
            self._latch(bad, "internal: non-finite torque replaced by zero")
            torque = np.where(bad[:, None], 0.0, torque)
            modes[bad] = int(SafetyState.FAULT)
            for j in np.flatnonzero(bad):
                reasons[j] = self._fault_reason[j]
        sat = np.minimum(np.maximum(torque, -lim), lim)
        self._last_torque = sat
        note = getattr(self.inner, "note_applied", None)
        if note is not None:  # the law learns nothing from the supervisor's torque
            note(sat, modes != SafetyState.NORMAL)
        if out is None:
            signals = {name: np.zeros((n, 2)) for name in SIGNAL_NAMES}
        else:
            signals = dict(out.signals)
        return ControlOutput(torque_cmd_nm=torque, torque_sat_nm=sat, signals=signals)
