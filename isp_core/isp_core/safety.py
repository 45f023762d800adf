"""Controller-side safety supervisor: sensor/time watchdogs around any controller.

:class:`SafetySupervisor` wraps a :class:`~isp_core.controllers.Controller` with the
same ``step(t_s, gyro, encoder, reference)`` call and checks every input before the
controller sees it (``docs/SAFETY.md`` lists every condition, threshold and reaction):

=====================  ==========================================  =========================
condition              detection (``safety.*``)                    reaction (state)
=====================  ==========================================  =========================
gyro dropout           sample ``None`` or non-finite row           hold last torque
                       for <= ``gyro_timeout_s``                   (``HOLDING``)
gyro lost              ... for longer than ``gyro_timeout_s``      zero torque; re-init and
                                                                   ramp when it returns
                                                                   (``HOLDING``)
gyro lost for good     ... for longer than ``gyro_lost_latch_s``   zero torque, latched
                                                                   (``FAULT``)
gyro out of range      ``|w| > gyro_max_rad_s`` on any axis        zero torque, latched
                                                                   (``FAULT``)
encoder missing        no valid sample for ``encoder_timeout_s``   rate-only damping on the
                                                                   gyro (``FALLBACK``)
encoder frozen         identical value for ``encoder_stale_s``     same (``FALLBACK``)
                       while the gyro integrates more than
                       ``encoder_stale_motion_rad``
encoder out of range   outside ``[encoder_min_rad, max_rad]``      zero torque, latched
                                                                   (``FAULT``)
time jump              ``t`` not increasing, or a step above       re-init the controller,
                       ``max_time_step_s``                         ramp in (``RECOVERING``)
lost gimbal            ``T_c`` saturated ``saturation_share`` of   zero torque, latched
                       ``saturation_window_s`` with ``|z1| >=``    (``FAULT``)
                       ``saturation_error_rad`` and growing; or
                       ``||W_hat|| > bsmc_nn.max_weight_norm``
non-finite ``t``       ``t`` NaN / Inf                             zero torque, latched
controller error       the wrapped controller raises ValueError    zero torque, latched
=====================  ==========================================  =========================

Leaving ``FALLBACK`` (the encoder is back), a takeover (:meth:`SafetySupervisor.takeover`)
and a time jump blend from the torque of that moment to the controller's over
``takeover_ramp_s`` (``RECOVERING``, bumpless). A latched fault stays until
:meth:`SafetySupervisor.clear_fault`, which re-initialises the controller from the
current measurements (:func:`bumpless_reset`) and ramps in from zero torque.

Per batch member: every member has its own state (so a batch of N equals N single
runs); a time jump concerns the whole batch (``t`` is shared). The output torque is
always finite and within ``+-motor.torque_limit_nm``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import ParamSpec, validate_params
from .controllers.base import SIGNAL_NAMES, Controller, ControlOutput, Reference
from .controllers.estimator import los_axis_rates
from .motor import MotorParams

__all__ = [
    "PARAM_SPECS",
    "SafetyParams",
    "SafetyState",
    "SafetyStatus",
    "SafetySupervisor",
    "bumpless_reset",
    "ramp_factor",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_P = "safety."

#: ``safety.*`` (``config/controller.yaml``, section ``isp_controller``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "safety.enabled",
        "bool",
        "wrap the controller in the safety supervisor (offline loop and controller node)",
        read_only=True,
    ),
    ParamSpec(
        "safety.enabled_in_realtime",
        "bool",
        "also wrap the controller whenever ros.time_mode is realtime (a real driver, the"
        " real-time graph), whatever safety.enabled says",
        read_only=True,
    ),
    ParamSpec(
        "safety.saturation_window_s",
        "double",
        "lost gimbal: time constant of the saturated-time share [s]",
        1e-3,
        100.0,
    ),
    ParamSpec(
        "safety.saturation_share",
        "double",
        "lost gimbal: the drive saturated this share of the window (with the error below) [-]",
        0.0,
        1.0,
    ),
    ParamSpec(
        "safety.saturation_error_rad",
        "double",
        "lost gimbal: ... while the tracking error |z1| on some axis is at least this [rad]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "safety.gyro_timeout_s",
        "double",
        "gyro dropout: hold the last torque this long, then latch a fault [s]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "safety.gyro_lost_latch_s",
        "double",
        "gyro lost: beyond gyro_timeout_s the torque is zero and the controller resumes"
        " (re-initialised, ramped in) when samples return; beyond this it latches a fault [s]",
        0.0,
        100.0,
    ),
    ParamSpec(
        "safety.gyro_max_rad_s",
        "double",
        "gyro reading above this on any axis is out of range (fault) [rad/s]",
        1e-3,
        1e4,
    ),
    ParamSpec(
        "safety.encoder_timeout_s",
        "double",
        "no valid encoder sample for this long: encoder stale (fallback) [s]",
        1e-4,
        100.0,
    ),
    ParamSpec(
        "safety.encoder_stale_s",
        "double",
        "encoder value unchanged for this long while the gyro moves: frozen (fallback) [s]",
        1e-4,
        100.0,
    ),
    ParamSpec(
        "safety.encoder_stale_motion_rad",
        "double",
        "gyro angle |w| dt integrated since the last encoder change that makes it frozen [rad]",
        0.0,
        100.0,
    ),
    ParamSpec(
        "safety.encoder_min_rad",
        "double_array",
        "lowest plausible encoder reading [elevation, azimuth] (stops minus a margin) [rad]",
        -1e6,
        1e6,
        length=2,
    ),
    ParamSpec(
        "safety.encoder_max_rad",
        "double_array",
        "highest plausible encoder reading [elevation, azimuth] (stops plus a margin) [rad]",
        -1e6,
        1e6,
        length=2,
    ),
    ParamSpec(
        "safety.max_time_step_s",
        "double",
        "a step t_k - t_{k-1} above this is a forward time jump (controller re-init) [s]",
        1e-5,
        100.0,
    ),
    ParamSpec(
        "safety.fallback_damping_nm_s_rad",
        "double_array",
        "fallback law T = -K [omega_Px, omega_Az] on the gyro, K per axis [N m s/rad]",
        0.0,
        1e3,
        length=2,
    ),
    ParamSpec(
        "safety.takeover_ramp_s",
        "double",
        "bumpless blend from the current torque to the controller's after a takeover [s]",
        0.0,
        10.0,
    ),
)


class SafetyState(enum.IntEnum):
    """Supervisor state, ordered by severity (the batch reports its worst member)."""

    NORMAL = 0  #: controller torque passed through unchanged
    RECOVERING = 1  #: blending into the controller's torque (after a takeover / fallback)
    FALLBACK = 2  #: encoder stale: rate-only damping on the gyro
    HOLDING = 3  #: gyro sample missing: last torque held (short grace)
    FAULT = 4  #: latched: zero torque until clear_fault()

    @property
    def level(self) -> int:
        """``diagnostic_msgs/DiagnosticStatus`` level: 0 OK, 1 WARN, 2 ERROR."""
        return (0, 0, 1, 1, 2)[int(self)]


class SafetyStatus(NamedTuple):
    """What ``/diagnostics`` shows (see ``docs/SAFETY.md``).

    Attributes
    ----------
    state : SafetyState
        Worst member state.
    reason : str
        Why (empty when NORMAL); ``"member i: ..."`` prefixed when N > 1.
    member_states : tuple of SafetyState
        Per member.
    time_jumps, faults_latched, gyro_dropouts, encoder_fallbacks : int
        Event counters since construction.
    """

    state: SafetyState
    reason: str
    member_states: tuple[SafetyState, ...]
    time_jumps: int
    faults_latched: int
    gyro_dropouts: int
    encoder_fallbacks: int


@dataclass(frozen=True)
class SafetyParams:
    """Thresholds and reactions of the supervisor (``safety.*``, units in the names)."""

    enabled: bool
    enabled_in_realtime: bool
    saturation_window_s: float
    saturation_share: float
    saturation_error_rad: float
    gyro_timeout_s: float
    gyro_lost_latch_s: float
    gyro_max_rad_s: float
    encoder_timeout_s: float
    encoder_stale_s: float
    encoder_stale_motion_rad: float
    encoder_min_rad: tuple[float, float]
    encoder_max_rad: tuple[float, float]
    max_time_step_s: float
    fallback_damping_nm_s_rad: tuple[float, float]
    takeover_ramp_s: float

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> SafetyParams:
        """Build from flat ``safety.*`` (other names ignored).

        Raises
        ------
        ConfigError
            Missing, unknown or invalid parameter, or ``encoder_min_rad >= encoder_max_rad``.
        """
        from .config import ConfigError

        p = validate_params({k: v for k, v in flat.items() if k.startswith(_P)}, PARAM_SPECS)
        vals = {s.name[len(_P) :]: p[s.name] for s in PARAM_SPECS}
        for key in ("encoder_min_rad", "encoder_max_rad", "fallback_damping_nm_s_rad"):
            vals[key] = tuple(vals[key])
        out = cls(**vals)
        for j in range(2):
            if not out.encoder_min_rad[j] < out.encoder_max_rad[j]:
                raise ConfigError(
                    f"safety.encoder_min_rad: element {j} ({out.encoder_min_rad[j]}) must be "
                    f"below safety.encoder_max_rad ({out.encoder_max_rad[j]})"
                )
        return out


def ramp_factor(t_s: float, t_start_s: FloatArray, ramp_s: float) -> FloatArray:
    """Blend factor ``clip((t - t_start) / ramp_s, 0, 1)`` per member (1 if ``ramp_s == 0``)."""
    if ramp_s <= 0.0:
        return np.ones_like(t_start_s)
    return np.clip((t_s - t_start_s) / ramp_s, 0.0, 1.0)


def bumpless_reset(
    controller: Controller,
    reference: Reference,
    encoder_rad: FloatArray,
    los_rad: FloatArray | None = None,
) -> None:
    """Re-initialise a (restarted) controller from what is measured now.

    The controller forgets its integrators: NN weights back to their initial values,
    anti-windup state and eps_hat to their initial values, PID integrators and ESO
    states to zero; its LOS estimate starts at ``los_rad`` (the last estimate of the
    previous instance, when known) or else at the reference angle (so ``z1 = 0`` and
    the first torque is the nominal feed-forward, not a step); its joint angles start at
    the current encoder reading. Ramp its torque in afterwards (the supervisor does,
    over ``safety.takeover_ramp_s``).

    Parameters
    ----------
    controller : Controller
    reference : Reference
        Reference at the takeover instant (angle (N, 2) used when ``los_rad`` is None).
    encoder_rad : ndarray, shape (N, 2)
        Latest valid encoder reading [rad].
    los_rad : ndarray, shape (N, 2), optional
        Best current LOS estimate [rad].
    """
    los = np.asarray(reference.angle_rad if los_rad is None else los_rad, dtype=np.float64)
    los = np.where(np.isfinite(los), los, np.asarray(reference.angle_rad, dtype=np.float64))
    controller.reset(np.array(los, dtype=np.float64), np.array(encoder_rad, dtype=np.float64))


def _rows(mask: NDArray[np.bool_]) -> BoolArray:
    """Row-wise all() of an (N, k) mask as an (N,) bool array."""
    return np.asarray(np.all(mask, axis=1), dtype=bool)


def _any_rows(mask: NDArray[np.bool_]) -> BoolArray:
    return np.asarray(np.any(mask, axis=1), dtype=bool)


class SafetySupervisor:
    """Safety wrapper with the :class:`~isp_core.controllers.Controller` interface.

    Parameters
    ----------
    controller : Controller
        The wrapped controller (any type).
    params : SafetyParams
    torque_limit_nm : float
        ``motor.torque_limit_nm``: the output is always within ``+-`` this.

    Notes
    -----
    Call :meth:`reset` before the first :meth:`step` (as for a controller). When every
    member is ``NORMAL`` the controller's own :class:`ControlOutput` is returned
    unchanged, so a run without incidents is bit-identical to the bare controller.
    """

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
        self._clear_state(np.zeros((n, 2)))

    @classmethod
    def from_params(cls, controller: Controller, flat: Mapping[str, Any]) -> SafetySupervisor:
        """Wrap ``controller`` with ``safety.*``, ``motor.torque_limit_nm`` and, when
        present, ``bsmc_nn.max_weight_norm`` (the NN weight bound) from ``flat``."""
        return cls(
            controller,
            SafetyParams.from_params(flat),
            MotorParams.from_params(flat).torque_limit_nm,
            float(flat.get("bsmc_nn.max_weight_norm", math.inf)),
        )

    @staticmethod
    def enabled_in(flat: Mapping[str, Any], realtime: bool = False) -> bool:
        """Whether a parameter set runs the supervisor (validated with the rest of ``safety.*``).

        ``safety.enabled``, or ``safety.enabled_in_realtime`` when ``realtime``.
        """
        p = SafetyParams.from_params(flat)
        return p.enabled or (realtime and p.enabled_in_realtime)

    # ------------------------------------------------------------------ protocol
    @property
    def n_batch(self) -> int:
        """Batch size N."""
        return self._n

    def set_gains(self, flat_params: Mapping[str, Any]) -> None:
        """Forwarded to the wrapped controller (the supervisor's own params are fixed)."""
        self.inner.set_gains(flat_params)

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
        self._gyro_out = np.zeros(n, dtype=bool)  # lost beyond gyro_timeout_s, not latched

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
        states = tuple(SafetyState(int(m)) for m in self._modes)
        worst = max(states)
        reason = ""
        if worst != SafetyState.NORMAL:
            i = states.index(worst)
            reason = self._reasons[i] if self._n == 1 else f"member {i}: {self._reasons[i]}"
        return SafetyStatus(
            worst,
            reason,
            states,
            self.time_jumps,
            self.faults_latched,
            self.gyro_dropouts,
            self.encoder_fallbacks,
        )

    @property
    def state(self) -> SafetyState:
        """Worst member state."""
        return SafetyState(int(self._modes.max()))

    @property
    def member_states(self) -> NDArray[np.int64]:
        """Per-member state codes (N,) (:class:`SafetyState` values)."""
        return self._modes.copy()

    # ------------------------------------------------------------------ step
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
        """One supervised control step (same contract as ``Controller.step``).

        Parameters
        ----------
        t_s : float
            Sample time [s] (a non-increasing or jumping time is handled, not raised).
        gyro_rad_s : ndarray, shape (N, 3), or None
            Gyro sample; None or a non-finite row = no sample for that member.
        encoder_rad : ndarray, shape (N, 2), or None
            Encoder sample on encoder steps; a non-finite row = no sample.
        reference : Reference

        Returns
        -------
        ControlOutput
            Finite torques within the limit, always.

        Raises
        ------
        ValueError
            Only for mis-shaped arrays (a programming error, not a sensor fault).
        """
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
                jump = f"time jump back by {-dt:.6g} s (t {self._t_prev:.6g} -> {t:.6g})"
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
        self._t_gyro[g_ok] = t
        self._last_gyro = g_use.copy()
        gap = t - self._t_gyro
        lost = ~g_ok & (gap > p.gyro_timeout_s)
        latch = lost & (gap > p.gyro_lost_latch_s)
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
            self._check_lost(out, dt, ~holding & ~stale & ~self._fault)

        # ---- per-member reasons
        for i in range(n):
            if self._fault[i]:
                reasons[i] = self._fault_reason[i]
            elif holding[i] and self._gyro_out[i]:
                reasons[i] = (
                    f"gyro lost ({gap[i] * 1e3:.3g} ms): zero torque until it returns (a fault "
                    f"after {p.gyro_lost_latch_s:g} s)"
                )
            elif holding[i]:
                reasons[i] = f"gyro dropout ({gap[i] * 1e3:.3g} ms): holding last torque"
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

    def _check_lost(self, out: ControlOutput, dt: float, in_control: BoolArray) -> None:
        """Latch a lost gimbal: sustained saturation with an error, or NN weights too large.

        The saturated share is an exponential average of "some axis of ``T_c`` beyond the
        limit" with time constant ``saturation_window_s``; with ``saturation_share`` of
        it, ``|z1| >= saturation_error_rad`` on some axis and ``|z1|`` above its own
        average over the window (growing, not being brought back) the controller has lost
        the gimbal (a healthy loop saturates only in the first catch of a moving base).
        Members whose torque is not the controller's this step (``in_control`` False:
        holding, fallback, fault) start the share anew.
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
            ((modes == SafetyState.FALLBACK) & (prev != SafetyState.FALLBACK)).sum()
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
            fallback = -self._kd * rates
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
        if out is None:
            signals = {name: np.zeros((n, 2)) for name in SIGNAL_NAMES}
        else:
            signals = dict(out.signals)
        return ControlOutput(torque_cmd_nm=torque, torque_sat_nm=sat, signals=signals)
