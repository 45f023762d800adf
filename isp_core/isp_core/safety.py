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
gyro lost for good     ... for longer than ``gyro_lost_latch_s``,  zero torque, latched
                       once the gyro has streamed without a gap    (``FAULT``)
                       for ``gyro_timeout_s`` (the start rule)
gyro out of range      ``|w| > gyro_max_rad_s`` on any axis        zero torque, latched
                                                                   (``FAULT``)
encoder missing        no valid sample for ``encoder_timeout_s``   rate-only damping on the
                                                                   gyro (``FALLBACK``)
encoder frozen         identical value for ``encoder_stale_s``     same (``FALLBACK``)
                       while the gyro integrates more than
                       ``encoder_stale_motion_rad``
controller behind      a sample processed more than                the last torque held with
                       ``lag_limit_s`` after its on-time arrival   rate damping and an angle
                       inside a backlog, or the drive applying a   term (tapered with the
                       command more than that after its sample     delay) about it
                       (:meth:`set_lag`, real time)                (``FALLBACK``) until
                                                                   within ``lag_limit_s / 2``
encoder out of range   outside ``[encoder_min_rad, max_rad]``      zero torque, latched
                                                                   (``FAULT``)
time jump              ``t`` not increasing, or a step above       re-init the controller,
                       ``max_time_step_s``                         ramp in (``RECOVERING``)
lost gimbal            ``T_c`` saturated ``saturation_share`` of   zero torque, latched
                       ``saturation_window_s`` with ``|z1| >=``    (``FAULT``)
                       ``saturation_error_rad`` and growing; or
                       ``|z1| > tracking_error_max_rad`` for
                       ``tracking_error_time_s`` without a break;
                       or ``||W_hat|| > bsmc_nn.max_weight_norm``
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

from . import _safety_kernel as _sk
from .config import ParamSpec, validate_params
from .controllers.base import SIGNAL_NAMES, Controller, ControlOutput, Reference, all_finite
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
        "safety.tracking_error_max_rad",
        "double",
        "lost gimbal: a tracking error |z1| on some axis above this ... [rad]",
        1e-6,
        10.0,
    ),
    ParamSpec(
        "safety.tracking_error_time_s",
        "double",
        "... held this long without a break, saturated or not, latches a fault [s]",
        1e-3,
        100.0,
    ),
    ParamSpec(
        "safety.tracking_error_break_s",
        "double",
        "... where a break counts only once |z1| stayed within the bound this long (an"
        " oscillation's |z1| passes through zero twice a cycle) [s]",
        0.0,
        100.0,
    ),
    ParamSpec(
        "safety.gyro_timeout_s",
        "double",
        "gyro dropout: hold the last torque this long, then zero torque; a gyro that has"
        " streamed this long without such a gap arms the gyro-lost latch [s]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "safety.gyro_lost_latch_s",
        "double",
        "gyro lost: beyond gyro_timeout_s the torque is zero and the controller resumes"
        " (re-initialised, ramped in) when samples return; beyond this it latches a fault,"
        " once the latch is armed (safety.gyro_timeout_s) [s]",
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
        "safety.fallback_angle_zero_rad_s",
        "double",
        "lag fallback: T = T_held - K (omega + w z1), the angle term's zero w at short delays"
        " (z1 the controller's tracking error; 0: rate damping only) [rad/s]",
        0.0,
        1e3,
    ),
    ParamSpec(
        "safety.fallback_angle_delay_s",
        "double_array",
        "lag fallback: the angle term is whole up to the first delay and tapers linearly to"
        " none at the second (its phase lead would eat the damping's delay margin) [s]",
        0.0,
        10.0,
        length=2,
    ),
    ParamSpec(
        "safety.lag_limit_s",
        "double",
        "real time: a sample the controller processes this long after its on-time arrival,"
        " inside a backlog, puts it in FALLBACK (last torque held, rate damping about it)"
        " until it is back within half of this [s]",
        1e-4,
        10.0,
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
    time_jumps, faults_latched, gyro_dropouts, encoder_fallbacks, lag_fallbacks : int
        Event counters since construction.
    """

    state: SafetyState
    reason: str
    member_states: tuple[SafetyState, ...]
    time_jumps: int
    faults_latched: int
    gyro_dropouts: int
    encoder_fallbacks: int
    lag_fallbacks: int

    @classmethod
    def of_members(
        cls, modes: Any, reasons: list[str], counters: tuple[int, int, int, int, int]
    ) -> SafetyStatus:
        """The status of per-member state codes ``modes`` (N,) and ``reasons`` (N), with
        the counters ``(time_jumps, faults_latched, gyro_dropouts, encoder_fallbacks,
        lag_fallbacks)``."""
        states = tuple(SafetyState(int(m)) for m in modes)
        worst = max(states)
        reason = ""
        if worst != SafetyState.NORMAL:
            i = states.index(worst)
            reason = reasons[i] if len(states) == 1 else f"member {i}: {reasons[i]}"
        return cls(worst, reason, states, *counters)


@dataclass(frozen=True)
class SafetyParams:
    """Thresholds and reactions of the supervisor (``safety.*``, units in the names)."""

    enabled: bool
    enabled_in_realtime: bool
    saturation_window_s: float
    saturation_share: float
    saturation_error_rad: float
    tracking_error_max_rad: float
    tracking_error_time_s: float
    tracking_error_break_s: float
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
    fallback_angle_zero_rad_s: float
    fallback_angle_delay_s: tuple[float, float]
    lag_limit_s: float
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
        for key in (
            "encoder_min_rad",
            "encoder_max_rad",
            "fallback_damping_nm_s_rad",
            "fallback_angle_delay_s",
        ):
            vals[key] = tuple(vals[key])
        out = cls(**vals)
        lo, hi = out.fallback_angle_delay_s
        if not lo < hi:
            raise ConfigError(
                f"safety.fallback_angle_delay_s: the first delay ({lo}) must be below the "
                f"second ({hi})"
            )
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


def _lag_reason(lag_s: float, command_age_s: float, limit_s: float) -> str:
    """Why the lag fallback holds (the larger of the two delays names it)."""
    if command_age_s > lag_s:
        what = f"commands applied {command_age_s * 1e3:.1f} ms after their sample by the drive"
    else:
        what = f"behind the gyro: a sample processed {lag_s * 1e3:.1f} ms after its on-time arrival"
    return (
        f"{what} (safety.lag_limit_s = {limit_s * 1e3:g} ms): last torque held with rate "
        "damping and the angle pulled back"
    )


class SafetySupervisor:
    """Safety wrapper with the :class:`~isp_core.controllers.Controller` interface.

    Parameters
    ----------
    controller : Controller
        The wrapped controller (any type).
    params : SafetyParams
    torque_limit_nm : float
        ``motor.torque_limit_nm``: the output is always within ``+-`` this.
    max_weight_norm : float, optional
        NN weight bound (``bsmc_nn.max_weight_norm``); none by default.

    Notes
    -----
    Call :meth:`reset` before the first :meth:`step` (as for a controller). When every
    member is ``NORMAL`` the controller's own :class:`ControlOutput` is returned
    unchanged, so a run without incidents is bit-identical to the bare controller.
    The checks run compiled (:mod:`isp_core._safety_kernel`, a few microseconds a step);
    the reasons are written in Python, only when a member is not ``NORMAL``.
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
        # a law that learns is told where its torque was not applied (ControllerBase)
        self._note_applied = getattr(controller, "note_applied", None)
        self.params = params
        self._lim = float(torque_limit_nm)
        self._max_wn = float(max_weight_norm)
        n = controller.n_batch
        self._n = n
        self._par = _sk.pack_params(
            params.gyro_max_rad_s,
            params.gyro_timeout_s,
            params.gyro_lost_latch_s,
            params.encoder_timeout_s,
            params.encoder_stale_s,
            params.encoder_stale_motion_rad,
            params.saturation_share,
            params.saturation_error_rad,
            params.takeover_ramp_s,
            self._lim,
            self._max_wn,
            params.encoder_min_rad,
            params.encoder_max_rad,
            params.fallback_damping_nm_s_rad,
            params.tracking_error_max_rad,
            params.tracking_error_time_s,
            params.fallback_angle_zero_rad_s,
            params.fallback_angle_delay_s,
            params.tracking_error_break_s,
        )
        _sk.load()
        self.time_jumps = 0
        self._cnt = np.zeros(_sk.NC, dtype=np.int64)
        self._no_gyro = np.zeros((n, 3))
        self._no_enc = np.zeros((n, 2))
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
        cnt = self._cnt.copy()  # the event counters run since construction
        self._fs, self._fl, self._cnt = _sk.new_state(q0.reshape(self._n, 2).astype(np.float64))
        self._cnt[:] = cnt
        self._t_prev: float | None = None
        self._last_los: FloatArray | None = None
        self._fault_reason = [""] * self._n
        self._reasons = [""] * self._n
        self._pending_los: FloatArray | None = None
        self._reinit_pending = False
        self._lag_s = 0.0
        self._command_age_s = 0.0

    # ------------------------------------------------------------------ counters
    @property
    def faults_latched(self) -> int:
        """Faults latched since construction (members counted one by one)."""
        return int(self._cnt[_sk.C_FAULTS])

    @property
    def gyro_dropouts(self) -> int:
        """Entries into ``HOLDING`` since construction."""
        return int(self._cnt[_sk.C_DROPOUTS])

    @property
    def encoder_fallbacks(self) -> int:
        """Entries into ``FALLBACK`` for a stale encoder since construction."""
        return int(self._cnt[_sk.C_FALLBACKS])

    @property
    def lag_fallbacks(self) -> int:
        """Entries into ``FALLBACK`` for a controller behind its samples since construction."""
        return int(self._cnt[_sk.C_LAGS])

    @property
    def _fault(self) -> BoolArray:
        """Latched fault per member (N,)."""
        return np.asarray(self._fl[:, _sk.L_FAULT] != 0)

    # ------------------------------------------------------------------ commands
    def clear_fault(self) -> None:
        """Unlatch every fault; the controller is re-initialised at the next step and ramps in.

        The re-initialisation (:func:`bumpless_reset`) uses the last LOS estimate and
        the last valid encoder reading; the torque ramps from zero over
        ``safety.takeover_ramp_s``. A condition that is still present faults again.
        """
        self._fl[:, _sk.L_FAULT] = 0
        self._fault_reason = [""] * self._n
        self._fs[:, _sk.F_SAT_SHARE] = 0.0
        self._fs[:, _sk.F_ERR_AVG] = 0.0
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
        self._fl[members, _sk.L_RAMP_PENDING] = 1
        cols = slice(_sk.F_RAMP_FROM, _sk.F_RAMP_FROM + 2)
        self._fs[:, cols] = np.where(members[:, None], start_torque, self._fs[:, cols])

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
        return SafetyStatus.of_members(self._fl[:, _sk.L_MODE], self._reasons, counters)

    @property
    def state(self) -> SafetyState:
        """Worst member state."""
        modes = self._fl[:, _sk.L_MODE]
        # (a node asks every step: one member needs no reduction)
        return _STATES[int(modes[0]) if modes.shape[0] == 1 else int(modes.max())]

    @property
    def member_states(self) -> NDArray[np.int64]:
        """Per-member state codes (N,) (:class:`SafetyState` values)."""
        return self._fl[:, _sk.L_MODE].copy()

    # ------------------------------------------------------------------ step
    def set_lag(self, lag_s: float, backlog: bool, command_age_s: float = 0.0) -> None:
        """How late the controller processes the next sample, and how old the command
        the drive applies is (real time), for its step.

        A controller that falls behind its samples (starved of CPU), or a drive whose
        commands come late, runs the loop with that much more delay than the gains were
        tuned for: beyond a few periods the high-bandwidth laws oscillate
        (docs/STATUS.md). From a sample processed more than ``safety.lag_limit_s``
        after its on-time arrival inside a ``backlog`` (samples waiting behind it: not a
        pause of the source, whose late samples come spaced), or a drive applying a
        command more than that after its sample (``command_age_s``, which the drive's
        echo measures whatever the cause), to the first step with both within half of
        that, every member is in ``FALLBACK``: the torque of the step before holds, with
        rate damping (``safety.fallback_damping_nm_s_rad``) about it, which keeps a delay
        margin of about ``pi / 2`` over the damping bandwidth, and an angle term on the
        controller's ``z1`` (``safety.fallback_angle_zero_rad_s``, tapered off with
        ``max(lag_s, command_age_s)`` over ``safety.fallback_angle_delay_s``); then the
        controller's torque ramps back in. Offline, ``simulate`` calls it for
        ``faults.command_link.in_controller``; the controller node calls it in real time.

        Parameters
        ----------
        lag_s : float
            Lateness of the sample against its on-time arrival [s] (0: on time).
        backlog : bool
            Whether it was taken inside a burst of queued samples.
        command_age_s : float, optional
            Age of the command the drive applied last, against the sample it answers,
            as its echo told (0: on time, or not known) [s].
        """
        limit = self.params.lag_limit_s
        was = bool(self._fl[0, _sk.L_LAG])
        worst = max(lag_s, command_age_s)
        lag = worst > 0.5 * limit if was else ((backlog and lag_s > limit) or command_age_s > limit)
        self._fl[:, _sk.L_LAG] = int(lag)
        self._fs[:, _sk.F_DELAY] = worst  # the fallback's angle term tapers with it
        self._lag_s = float(lag_s)
        self._command_age_s = float(command_age_s)

    def _latch(self, members: BoolArray, reason: str) -> None:
        """Latch ``members`` from Python (time, controller error) with ``reason``."""
        new = members & (self._fl[:, _sk.L_FAULT] == 0)
        self._cnt[_sk.C_FAULTS] += int(new.sum())
        for i in np.flatnonzero(new):
            self._fault_reason[i] = reason
        self._fl[members, _sk.L_FAULT] = 1

    def _name_new_faults(self) -> None:
        """The reasons of the faults a kernel latched in this step (``L_CAUSE``)."""
        p = self.params
        fs, fl = self._fs, self._fl
        ev = fl[:, _sk.L_EVENT]
        for i in np.flatnonzero(fl[:, _sk.L_CAUSE]):
            cause = int(fl[i, _sk.L_CAUSE])
            if self._fault_reason[i]:
                continue  # named already (a Python latch of the same step)
            if cause == _sk.CAUSE_GYRO_RANGE:
                why = f"gyro out of range (|w| > {p.gyro_max_rad_s:g} rad/s)"
            elif cause == _sk.CAUSE_GYRO_LOST:
                gap = np.max(fs[(ev & _sk.EV_GYRO_LATCH) != 0, _sk.F_GAP])
                why = f"gyro lost (no valid sample for {gap:.4g} s)"
            elif cause == _sk.CAUSE_ENC_RANGE:
                why = "encoder out of range (outside safety.encoder_min/max_rad)"
            elif cause == _sk.CAUSE_LOST:
                f = fs[int(np.flatnonzero(ev & _sk.EV_LOST)[0])]  # the first member's figures
                why = (
                    f"gimbal lost: drive saturated {f[_sk.F_LOST_SHARE] * 100:.0f} % of the "
                    f"last {p.saturation_window_s:g} s with a tracking error of "
                    f"{f[_sk.F_LOST_ERR] * 1e3:.3g} mrad"
                )
            elif cause == _sk.CAUSE_TRACKING:
                f = fs[int(np.flatnonzero(ev & _sk.EV_TRACK)[0])]
                why = (
                    f"gimbal lost: tracking error {f[_sk.F_TRACK_ERR] * 1e3:.3g} mrad beyond "
                    f"safety.tracking_error_max_rad = {p.tracking_error_max_rad:g} rad for "
                    f"{f[_sk.F_TRACK_FOR]:.3g} s" + _through_lags(int(f[_sk.F_TRACK_LAGS]))
                )
            elif cause == _sk.CAUSE_NN:
                f = fs[int(np.flatnonzero(ev & _sk.EV_NN)[0])]
                why = f"NN weight norm {f[_sk.F_WN]:.4g} beyond its bound "
                why += f"bsmc_nn.max_weight_norm = {self._max_wn:g}"
            else:
                why = "internal: non-finite torque replaced by zero"
            self._fault_reason[i] = why
        fl[:, _sk.L_CAUSE] = 0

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
        gyro = self._no_gyro if gyro_rad_s is None else _as_rows(gyro_rad_s, n, 3, "gyro_rad_s")
        enc = self._no_enc if encoder_rad is None else _as_rows(encoder_rad, n, 2, "encoder_rad")
        faults = self.faults_latched

        # ---- time
        if not math.isfinite(t):
            self._latch(np.ones(n, dtype=bool), f"time: non-finite t = {t_s!r}")
            self._fl[:, _sk.L_HOLDING] = 0
            self._fl[:, _sk.L_STALE] = 0
            return self._output(t, 0.0, None, "", faults)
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
            self._fs[:, _sk.F_T_GYRO : _sk.F_T_ENC_CHANGE + 1] = t
            self._fs[:, _sk.F_MOTION] = 0.0
            torque = self._fs[:, _sk.F_TORQUE : _sk.F_TORQUE + 2].copy()
            self._takeover_next(self._fl[:, _sk.L_FAULT] == 0, torque)
        self._t_prev = t

        # ---- inputs (compiled): the gyro and encoder the controller gets
        g_use = np.empty((n, 3))
        e_use = np.empty((n, 2)) if encoder_rad is not None else None
        back = _sk.pre_step(
            t,
            dt,
            gyro_rad_s is not None,
            gyro,
            encoder_rad is not None,
            enc,
            self._par,
            self._fs,
            self._fl,
            self._cnt,
            g_use,
            self._no_enc if e_use is None else e_use,
        )
        if back:
            self._pending_los = self._last_los
            self._reinit_pending = True

        # ---- the controller (re-initialised first after a jump / takeover / clear)
        out: ControlOutput | None = None
        try:
            if self._reinit_pending:
                self._reinit_pending = False
                bumpless_reset(
                    self.inner,
                    reference,
                    self._fs[:, _sk.F_ENC : _sk.F_ENC + 2].copy(),
                    self._pending_los,
                )
            out = self.inner.step(t, g_use, e_use, reference)
        except (ValueError, ArithmeticError) as exc:
            self._latch(np.ones(n, dtype=bool), f"controller error: {exc}")
        if out is not None:
            los = out.signals.get("los_est_rad")
            if los is not None and all_finite(los):
                self._last_los = np.array(los, dtype=np.float64)
        return self._output(t, dt, out, jump, faults)

    def _window_weight(self, dt: float) -> float:
        """Weight of a step of ``dt`` in the lost rule's exponential window."""
        return -math.expm1(-dt / self.params.saturation_window_s) if dt > 0.0 else 0.0

    def _check_lost(self, out: ControlOutput, dt: float, in_control: BoolArray) -> None:
        """Latch a lost gimbal: sustained saturation with an error, a tracking error held
        beyond its bound, or NN weights too large.

        The saturated share is an exponential average of "some axis of ``T_c`` beyond the
        limit" with time constant ``saturation_window_s``; with ``saturation_share`` of
        it, ``|z1| >= saturation_error_rad`` on some axis and ``|z1|`` above its own
        average over the window (growing, not being brought back) the controller has lost
        the gimbal (a healthy loop saturates only in the first catch of a moving base).
        A ``|z1|`` above ``tracking_error_max_rad`` for ``tracking_error_time_s`` without
        a break is lost too, saturated or not (a loop oscillating or stuck far off the
        reference within the limit). Members whose torque is not the controller's this
        step (``in_control`` False: holding, fallback, fault) start both anew. (The
        compiled step's tracking-error rule also counts through the lag fallback:
        ``_sk.post_step``.)
        """
        self._fl[:, _sk.L_CAUSE] = 0
        self._fl[:, _sk.L_EVENT] = 0
        t_cmd, _, z1, wn = self._output_arrays(out)
        mask = np.ascontiguousarray(in_control, dtype=np.bool_)  # in control = in the loop
        _sk.check_lost(
            self._t_prev if self._t_prev is not None else 0.0,
            self._window_weight(dt),
            t_cmd,
            z1,
            wn,
            mask,
            mask,
            self._par,
            self._fs,
            self._fl,
            self._cnt,
        )
        self._name_new_faults()

    def _output(
        self, t: float, dt: float, out: ControlOutput | None, jump: str, faults: int
    ) -> ControlOutput:
        n = self._n
        torque = np.empty((n, 2))
        sat = np.empty((n, 2))
        t_cmd, t_sat, z1, wn = self._output_arrays(out)
        untouched = _sk.post_step(
            t,
            self._window_weight(dt),
            out is not None,
            t_cmd,
            t_sat,
            z1,
            wn,
            self._par,
            self._fs,
            self._fl,
            self._cnt,
            torque,
            sat,
        )
        if self.faults_latched != faults:
            self._name_new_faults()
        if untouched:
            self._reasons = [""] * n
            assert out is not None
            return out  # untouched: bit-identical to the bare controller
        if self._note_applied is not None:
            # the law's next step must not learn from the supervisor's torque
            self._note_applied(sat, self._fl[:, _sk.L_MODE] != SafetyState.NORMAL)
        self._reasons = [self._reason(i, jump) for i in range(n)]
        signals = (
            {name: np.zeros((n, 2)) for name in SIGNAL_NAMES} if out is None else dict(out.signals)
        )
        return ControlOutput(torque_cmd_nm=torque, torque_sat_nm=sat, signals=signals)

    def _output_arrays(
        self, out: ControlOutput | None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """What the kernels read of the controller's output: ``T_c``, its saturated value,
        ``z1`` (N, 2) and the NN weight norms (N, k), C-contiguous (zeros without one)."""
        if out is None:
            z = self._no_enc
            return z, z, z, z
        n = self._n
        return (
            _as_rows(out.torque_cmd_nm, n, 2, "torque_cmd_nm"),
            _as_rows(out.torque_sat_nm, n, 2, "torque_sat_nm"),
            _as_rows(out.signals["z1"], n, 2, "z1"),
            _as_rows(out.signals["nn_weight_norm"], n, -1, "nn_weight_norm"),
        )

    def _reason(self, i: int, jump: str) -> str:
        """Why member ``i`` is in its state ("" when NORMAL)."""
        p = self.params
        fs, fl = self._fs, self._fl
        mode = int(fl[i, _sk.L_MODE])
        t = self._t_prev if self._t_prev is not None else math.nan
        if mode == SafetyState.FAULT:
            return self._fault_reason[i]
        if mode == SafetyState.HOLDING:
            gap = fs[i, _sk.F_GAP]
            if fl[i, _sk.L_GYRO_OUT] and not fl[i, _sk.L_ARMED]:
                return (
                    f"gyro lost ({gap * 1e3:.3g} ms) before its stream was steady: zero "
                    "torque until it returns (no fault: a source that starts late)"
                )
            if fl[i, _sk.L_GYRO_OUT]:
                return (
                    f"gyro lost ({gap * 1e3:.3g} ms): zero torque until it returns (a fault "
                    f"after {p.gyro_lost_latch_s:g} s)"
                )
            return f"gyro dropout ({gap * 1e3:.3g} ms): holding last torque"
        if mode == SafetyState.FALLBACK and fl[i, _sk.L_LAG]:
            return _lag_reason(self._lag_s, self._command_age_s, p.lag_limit_s)
        if mode == SafetyState.FALLBACK:
            why = (
                f"no encoder sample for {t - fs[i, _sk.F_T_ENC]:.4g} s"
                if fl[i, _sk.L_MISSING]
                else f"encoder frozen for {t - fs[i, _sk.F_T_ENC_CHANGE]:.4g} s while moving"
            )
            return f"{why}: rate-damping fallback"
        if mode == SafetyState.RECOVERING:
            if jump:
                return f"{jump}: controller re-initialised"
            return f"ramping in the controller torque ({fs[i, _sk.F_RAMP] * 100:.0f} %)"
        return ""


#: SafetyState by value (an enum call costs microseconds per step).
_STATES = tuple(SafetyState(v) for v in range(max(SafetyState) + 1))


def _through_lags(lags: int) -> str:
    """What the tracking-error reason adds when the loop fell behind in its dwell."""
    if lags <= 0:
        return ""
    return f", through {lags} lag fallbacks (the controller behind its samples)"


def _as_rows(a: Any, n: int, k: int, name: str) -> FloatArray:
    """``a`` as a C-contiguous float64 (n, k) array (``k = -1``: any width >= 1)."""
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] != n or (arr.shape[1] != k if k > 0 else arr.shape[1] < 1):
        want = f"({n}, {k})" if k > 0 else f"({n}, k)"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    return arr
