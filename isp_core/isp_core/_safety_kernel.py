"""Compiled (numba) steps of the safety supervisor (:class:`isp_core.safety.SafetySupervisor`).

The supervisor checks every input of every control step; written as numpy over the
batch it cost about 0.3 ms a step at N = 1 (a hundred small array operations), a third
of a core at 1 kHz beside a controller step of 10-20 us, and the real-time graph ran
both cores into throttling. These kernels do the same per member in one loop:

* :func:`pre_step`: the gyro and encoder checks before the controller step (dropout,
  loss, range, staleness), the held inputs the controller gets;
* :func:`post_step`: the lost-gimbal rule on the controller's output
  (:func:`check_lost`), the state machine and the output torque.

Strings stay in Python: a kernel reports *why* a member latched a fault as a cause
code (``CAUSE_*``) in ``cause`` and the figures of the message in the state, and the
supervisor writes the reason only then. The numpy implementation these replace is the
tests' oracle (``tests/core/safety_oracle.py``, ``tests/core/test_safety_kernel.py``).

State layout (every array C-contiguous, one row per member): ``fs`` float64 (N, NF)
with the ``F_*`` columns, ``fl`` int64 (N, NL) with the ``L_*`` columns, ``cnt`` int64
(NC,) with the ``C_*`` counters; the parameters are the float64 vector ``par``
(``P_*``, :func:`pack_params`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ._jit import jit

__all__ = [
    "CAUSE_ENC_RANGE",
    "CAUSE_GYRO_LOST",
    "CAUSE_GYRO_RANGE",
    "CAUSE_INTERNAL",
    "CAUSE_LOST",
    "CAUSE_NN",
    "CAUSE_TRACKING",
    "NC",
    "NF",
    "NL",
    "check_lost",
    "load",
    "new_state",
    "pack_params",
    "post_step",
    "pre_step",
]

# ---- float state columns
F_T_GYRO = 0  # time of the last valid gyro sample [s]
F_T_ENC = 1  # ... of the last valid encoder sample [s]
F_T_ENC_CHANGE = 2  # ... of the last encoder change [s]
F_MOTION = 3  # gyro angle integrated since that change [rad]
F_RAMP_START = 4  # start of the takeover ramp [s] (-inf: none)
F_SAT_SHARE = 5  # saturated-time share, exponential window [-]
F_ERR_AVG = 6  # |z1| over the same window [rad]
F_GYRO = 7  # last valid gyro sample, 3 columns [rad/s]
F_ENC = 10  # last valid encoder reading, 2 columns [rad]
F_TORQUE = 12  # last output torque, 2 columns [N m]
F_RAMP_FROM = 14  # torque the ramp starts from, 2 columns [N m]
F_GAP = 16  # gyro gap of this step [s] (for the reasons)
F_LOST_SHARE = 17  # the saturated share when the lost rule fired [-]
F_LOST_ERR = 18  # ... and the error [rad]
F_WN = 19  # NN weight norm of this step
F_RAMP = 20  # ramp factor of this step [-]
F_ERR_SINCE = 21  # since when |z1| is beyond tracking_error_max_rad [s] (NaN: it is not)
F_TRACK_ERR = 22  # |z1| when the tracking-error rule fired [rad]
F_TRACK_FOR = 23  # ... and how long it had been beyond the bound [s]
F_BIAS = 24  # lag fallback: the torque held under the damping, 2 columns [N m]
F_GYRO_SINCE = 26  # start of the gyro stream without a gap beyond gyro_timeout_s [s]
F_DELAY = 27  # the loop's delay as set_lag told it, max(lag, command age) [s]
F_ERR_LAGS = 28  # lag-fallback entries (C_LAGS) when |z1| went beyond its bound
F_TRACK_LAGS = 29  # ... entries within the dwell when the tracking-error rule fired
F_ERR_WITHIN = 30  # since when |z1| is back within the bound inside a dwell [s] (NaN: not)
NF = 31

# ---- int state columns (0/1 flags, the mode)
L_FAULT = 0  # latched fault
L_RAMP_PENDING = 1  # a ramp starts at the next output
L_GYRO_OUT = 2  # gyro lost beyond gyro_timeout_s (zero torque), not latched
L_MODE = 3  # SafetyState value
L_HOLDING = 4  # this step: gyro missing, last torque held
L_STALE = 5  # this step: encoder stale (fallback)
L_MISSING = 6  # this step: no encoder sample for encoder_timeout_s
L_CAUSE = 7  # this step: cause of a newly latched fault (CAUSE_*), 0 none
L_EVENT = 8  # this step: EV_* bits (conditions met, latched or not)
L_LAG = 9  # this step: the controller is behind its samples (set by the supervisor)
L_LAG_WAS = 10  # ... the step before
L_ARMED = 11  # the gyro-lost latch is armed: the gyro has been steady for gyro_timeout_s
NL = 12

# ---- counters
C_FAULTS = 0
C_DROPOUTS = 1
C_FALLBACKS = 2
C_LAGS = 3  # entries into the lag fallback
NC = 4

# ---- causes of a latched fault (L_CAUSE)
CAUSE_GYRO_RANGE = 1
CAUSE_GYRO_LOST = 2
CAUSE_ENC_RANGE = 3
CAUSE_LOST = 4
CAUSE_NN = 5
CAUSE_INTERNAL = 6
CAUSE_TRACKING = 7

# ---- event bits (L_EVENT)
EV_GYRO_LATCH = 1  # gyro lost beyond gyro_lost_latch_s
EV_LOST = 2  # the lost-gimbal rule fired
EV_NN = 4  # the weight norm beyond its bound
EV_TRACK = 8  # the tracking error beyond its bound for too long

# ---- parameters
P_GYRO_MAX = 0
P_GYRO_TIMEOUT = 1
P_GYRO_LATCH = 2
P_ENC_TIMEOUT = 3
P_ENC_STALE = 4
P_ENC_STALE_MOTION = 5
P_SAT_SHARE = 6
P_SAT_ERR = 7
P_RAMP_S = 8
P_LIMIT = 9
P_MAX_WN = 10
P_ENC_LO = 11  # 2
P_ENC_HI = 13  # 2
P_KD = 15  # 2
P_TRACK_MAX = 17
P_TRACK_TIME = 18
P_ANGLE_ZERO = 19
P_ANGLE_DELAY = 20  # 2
P_TRACK_BREAK = 22
NP = 23

# ---- modes (SafetyState values)
NORMAL = 0
RECOVERING = 1
FALLBACK = 2
HOLDING = 3
FAULT = 4

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def pack_params(
    gyro_max_rad_s: float,
    gyro_timeout_s: float,
    gyro_lost_latch_s: float,
    encoder_timeout_s: float,
    encoder_stale_s: float,
    encoder_stale_motion_rad: float,
    saturation_share: float,
    saturation_error_rad: float,
    takeover_ramp_s: float,
    torque_limit_nm: float,
    max_weight_norm: float,
    encoder_min_rad: tuple[float, float],
    encoder_max_rad: tuple[float, float],
    fallback_damping_nm_s_rad: tuple[float, float],
    tracking_error_max_rad: float,
    tracking_error_time_s: float,
    fallback_angle_zero_rad_s: float,
    fallback_angle_delay_s: tuple[float, float],
    tracking_error_break_s: float,
) -> FloatArray:
    """The parameter vector ``par`` of the kernels (``P_*`` order)."""
    par = np.empty(NP)
    par[P_GYRO_MAX] = gyro_max_rad_s
    par[P_GYRO_TIMEOUT] = gyro_timeout_s
    par[P_GYRO_LATCH] = gyro_lost_latch_s
    par[P_ENC_TIMEOUT] = encoder_timeout_s
    par[P_ENC_STALE] = encoder_stale_s
    par[P_ENC_STALE_MOTION] = encoder_stale_motion_rad
    par[P_SAT_SHARE] = saturation_share
    par[P_SAT_ERR] = saturation_error_rad
    par[P_RAMP_S] = takeover_ramp_s
    par[P_LIMIT] = torque_limit_nm
    par[P_MAX_WN] = max_weight_norm
    par[P_ENC_LO : P_ENC_LO + 2] = encoder_min_rad
    par[P_ENC_HI : P_ENC_HI + 2] = encoder_max_rad
    par[P_KD : P_KD + 2] = fallback_damping_nm_s_rad
    par[P_TRACK_MAX] = tracking_error_max_rad
    par[P_TRACK_TIME] = tracking_error_time_s
    par[P_ANGLE_ZERO] = fallback_angle_zero_rad_s
    par[P_ANGLE_DELAY : P_ANGLE_DELAY + 2] = fallback_angle_delay_s
    par[P_TRACK_BREAK] = tracking_error_break_s
    return par


def new_state(encoder_rad: FloatArray) -> tuple[FloatArray, IntArray, IntArray]:
    """Clean ``(fs, fl, cnt)`` for ``encoder_rad`` (N, 2): no sample seen, no fault."""
    n = encoder_rad.shape[0]
    fs = np.zeros((n, NF))
    fs[:, F_T_GYRO : F_T_ENC_CHANGE + 1] = np.nan  # set to the first step's time
    fs[:, F_RAMP_START] = -np.inf
    fs[:, F_ENC : F_ENC + 2] = encoder_rad
    fs[:, F_RAMP] = 1.0
    fs[:, F_ERR_SINCE] = np.nan
    fs[:, F_ERR_WITHIN] = np.nan
    fs[:, F_GYRO_SINCE] = np.nan
    return fs, np.zeros((n, NL), dtype=np.int64), np.zeros(NC, dtype=np.int64)


@jit
def _angle_weight(par, delay_s):  # type: ignore[no-untyped-def]
    """The lag fallback's angle gain over its damping at ``delay_s`` [rad/s]."""
    lo = par[P_ANGLE_DELAY]
    hi = par[P_ANGLE_DELAY + 1]
    w = (hi - delay_s) / (hi - lo)
    return par[P_ANGLE_ZERO] * min(max(w, 0.0), 1.0)


@jit
def _latch(fl, cnt, i, cause):  # type: ignore[no-untyped-def]
    """Latch member ``i``; the first cause of a new fault is kept for its reason."""
    if fl[i, L_FAULT] == 0:
        cnt[C_FAULTS] += 1
        fl[i, L_CAUSE] = cause
    fl[i, L_FAULT] = 1


@jit
def pre_step(t, dt, has_gyro, gyro, has_enc, enc, par, fs, fl, cnt, g_use, e_use):  # type: ignore[no-untyped-def]
    """The input checks of one step for every member (before the controller step).

    Parameters
    ----------
    t, dt : float
        Sample time and step since the previous one (0 after a jump) [s].
    has_gyro, has_enc : bool
        Whether a gyro / encoder sample came this step (``gyro`` / ``enc`` ignored
        otherwise; a non-finite row is a missing sample of that member).
    gyro : ndarray (N, 3); enc : ndarray (N, 2)
    par, fs, fl, cnt : the parameters and the state (updated).
    g_use : ndarray (N, 3), out
        The gyro the controller gets (the last valid one where missing).
    e_use : ndarray (N, 2), out
        The encoder the controller gets (the last valid one), written when ``has_enc``.

    Returns
    -------
    bool
        Whether a member's gyro came back after a loss (a takeover: the controller is
        re-initialised before its step, and the member's torque ramps in from zero).
    """
    n = fs.shape[0]
    takeover = False
    for i in range(n):
        fl[i, L_CAUSE] = 0
        fl[i, L_EVENT] = 0
        for c in (F_T_GYRO, F_T_ENC, F_T_ENC_CHANGE):
            if math.isnan(fs[i, c]):
                fs[i, c] = t
        # ---- gyro
        g_ok = False
        if has_gyro:
            finite = True
            over = False
            for j in range(3):
                if not math.isfinite(gyro[i, j]):
                    finite = False
            if finite:
                for j in range(3):
                    if abs(gyro[i, j]) > par[P_GYRO_MAX]:
                        over = True
            if over:
                _latch(fl, cnt, i, CAUSE_GYRO_RANGE)
            g_ok = finite and not over
        if g_ok:
            # the start rule: a gyro that has not yet streamed steadily for
            # gyro_timeout_s is not "lost for good" when it pauses (a late start of its
            # source), only out (zero torque, resume on return)
            if math.isnan(fs[i, F_GYRO_SINCE]) or t - fs[i, F_T_GYRO] > par[P_GYRO_TIMEOUT]:
                fs[i, F_GYRO_SINCE] = t
            if t - fs[i, F_GYRO_SINCE] >= par[P_GYRO_TIMEOUT]:
                fl[i, L_ARMED] = 1
            for j in range(3):
                fs[i, F_GYRO + j] = gyro[i, j]
            fs[i, F_T_GYRO] = t
        for j in range(3):
            g_use[i, j] = fs[i, F_GYRO + j]
        gap = t - fs[i, F_T_GYRO]
        fs[i, F_GAP] = gap
        lost = (not g_ok) and gap > par[P_GYRO_TIMEOUT]
        if lost and gap > par[P_GYRO_LATCH] and fl[i, L_ARMED] != 0:
            fl[i, L_EVENT] |= EV_GYRO_LATCH
            _latch(fl, cnt, i, CAUSE_GYRO_LOST)
        if g_ok and fl[i, L_GYRO_OUT] != 0 and fl[i, L_FAULT] == 0:
            # back after a loss: re-initialise (the estimates integrated a held sample)
            # and ramp in from the zero torque of the loss
            takeover = True
            fl[i, L_RAMP_PENDING] = 1
            fs[i, F_RAMP_FROM] = 0.0
            fs[i, F_RAMP_FROM + 1] = 0.0
        fl[i, L_GYRO_OUT] = 1 if lost and fl[i, L_FAULT] == 0 else 0
        fl[i, L_HOLDING] = 1 if (not g_ok) and fl[i, L_FAULT] == 0 else 0
        # ---- encoder
        if has_enc:
            finite = math.isfinite(enc[i, 0]) and math.isfinite(enc[i, 1])
            out_of = False
            if finite:
                for j in range(2):
                    if enc[i, j] < par[P_ENC_LO + j] or enc[i, j] > par[P_ENC_HI + j]:
                        out_of = True
            if out_of:
                _latch(fl, cnt, i, CAUSE_ENC_RANGE)
            if finite and not out_of:
                changed = enc[i, 0] != fs[i, F_ENC] or enc[i, 1] != fs[i, F_ENC + 1]
                fs[i, F_T_ENC] = t
                if changed:
                    fs[i, F_T_ENC_CHANGE] = t
                    fs[i, F_MOTION] = 0.0
                fs[i, F_ENC] = enc[i, 0]
                fs[i, F_ENC + 1] = enc[i, 1]
            e_use[i, 0] = fs[i, F_ENC]
            e_use[i, 1] = fs[i, F_ENC + 1]
        w2 = g_use[i, 0] * g_use[i, 0] + g_use[i, 1] * g_use[i, 1] + g_use[i, 2] * g_use[i, 2]
        fs[i, F_MOTION] += math.sqrt(w2) * dt * (1.0 if g_ok else 0.0)
        missing = t - fs[i, F_T_ENC] > par[P_ENC_TIMEOUT]
        frozen = (t - fs[i, F_T_ENC_CHANGE] > par[P_ENC_STALE]) and (
            fs[i, F_MOTION] > par[P_ENC_STALE_MOTION]
        )
        fl[i, L_MISSING] = 1 if missing else 0
        fl[i, L_STALE] = 1 if missing or frozen else 0
    return takeover


@jit
def check_lost(t, a, t_c, z1, wn, in_control, in_loop, par, fs, fl, cnt):  # type: ignore[no-untyped-def]
    """The lost-gimbal rules on one step's output, every member (``SafetySupervisor``).

    Parameters
    ----------
    t : float
        Sample time [s] (the tracking-error rule's dwell).
    a : float
        Weight of this step in the exponential window, ``-expm1(-dt / window)`` (0
        when ``dt`` is 0: the averages stay).
    t_c : ndarray (N, 2)
        Designed torque [N m].
    z1 : ndarray (N, 2)
        Tracking error [rad].
    wn : ndarray (N, k)
        NN weight norms (the largest counts).
    in_control : ndarray of bool (N,)
        Members whose torque is the controller's this step (the others start anew).
    in_loop : ndarray of bool (N,)
        Members whose ``z1`` is the loop's own tracking error this step: those in
        control and those in the lag fallback (a loop that cannot keep up with its
        samples, thrashing between the fallback and the ramp back, loses the gimbal as
        surely as one in control); the tracking-error rule counts through them.
    """
    n = fs.shape[0]
    for i in range(n):
        saturated = 1.0 if (abs(t_c[i, 0]) > par[P_LIMIT] or abs(t_c[i, 1]) > par[P_LIMIT]) else 0.0
        e0 = abs(z1[i, 0])
        e1 = abs(z1[i, 1])
        err = math.nan if (math.isnan(e0) or math.isnan(e1)) else max(e0, e1)
        if a > 0.0:
            fs[i, F_SAT_SHARE] += (saturated - fs[i, F_SAT_SHARE]) * a
            fs[i, F_ERR_AVG] += (err - fs[i, F_ERR_AVG]) * a
        if not in_control[i]:
            fs[i, F_SAT_SHARE] = 0.0
            fs[i, F_ERR_AVG] = err
        # growing: above its own recent average (a saturated loop bringing a large error
        # back, after a knock, is not lost)
        if (
            in_control[i]
            and fs[i, F_SAT_SHARE] >= par[P_SAT_SHARE]
            and err >= par[P_SAT_ERR]
            and err > fs[i, F_ERR_AVG]
        ):
            fl[i, L_EVENT] |= EV_LOST
            fs[i, F_LOST_SHARE] = fs[i, F_SAT_SHARE]
            fs[i, F_LOST_ERR] = err
            _latch(fl, cnt, i, CAUSE_LOST)
        # a tracking error held beyond its bound, saturated or not (a loop that
        # oscillates or sticks far off the reference within the torque limit); a break
        # counts once |z1| stayed within the bound for P_TRACK_BREAK (an oscillation's
        # |z1| passes through zero twice a cycle)
        if in_loop[i] and err > par[P_TRACK_MAX]:
            fs[i, F_ERR_WITHIN] = math.nan
            if math.isnan(fs[i, F_ERR_SINCE]):
                fs[i, F_ERR_SINCE] = t
                fs[i, F_ERR_LAGS] = cnt[C_LAGS]
            elif t - fs[i, F_ERR_SINCE] >= par[P_TRACK_TIME]:
                fl[i, L_EVENT] |= EV_TRACK
                fs[i, F_TRACK_ERR] = err
                fs[i, F_TRACK_FOR] = t - fs[i, F_ERR_SINCE]
                fs[i, F_TRACK_LAGS] = cnt[C_LAGS] - fs[i, F_ERR_LAGS]
                _latch(fl, cnt, i, CAUSE_TRACKING)
        elif in_loop[i] and not math.isnan(fs[i, F_ERR_SINCE]):
            # within the bound (or NaN) inside a dwell: a break once it lasts
            if math.isnan(fs[i, F_ERR_WITHIN]):
                fs[i, F_ERR_WITHIN] = t
            if t - fs[i, F_ERR_WITHIN] >= par[P_TRACK_BREAK]:
                fs[i, F_ERR_SINCE] = math.nan
                fs[i, F_ERR_WITHIN] = math.nan
        else:
            fs[i, F_ERR_SINCE] = math.nan
            fs[i, F_ERR_WITHIN] = math.nan
        w = wn[i, 0]
        for j in range(1, wn.shape[1]):
            if math.isnan(wn[i, j]) or wn[i, j] > w:
                w = wn[i, j]
        fs[i, F_WN] = w
        if in_control[i] and w > par[P_MAX_WN] * (1.0 + 1e-9):
            fl[i, L_EVENT] |= EV_NN
            _latch(fl, cnt, i, CAUSE_NN)


@jit
def post_step(t, a, has_out, t_cmd, t_sat, z1, wn, par, fs, fl, cnt, torque, sat):  # type: ignore[no-untyped-def]
    """The lost-gimbal rule, the state machine and the output torque of one step.

    Parameters
    ----------
    t : float
        Sample time [s].
    a : float
        Weight of this step in the lost rule's window (:func:`check_lost`).
    has_out : bool
        Whether the controller gave an output (``t_cmd``, ``t_sat``, ``z1``, ``wn``;
        else zeros, and the lost rule does not run).
    torque : ndarray (N, 2), out
        Commanded torque (the controller's designed one where passed through) [N m].
    sat : ndarray (N, 2), out
        The same within the limit [N m].

    Returns
    -------
    bool
        Whether every member is NORMAL with a controller output: then the controller's
        own output is the supervisor's, untouched (``torque`` / ``sat`` not written).
    """
    n = fs.shape[0]
    if has_out:
        # only where the controller's own torque goes out this step
        in_control = np.empty(n, dtype=np.bool_)
        in_loop = np.empty(n, dtype=np.bool_)
        for i in range(n):
            in_loop[i] = fl[i, L_HOLDING] == 0 and fl[i, L_STALE] == 0 and fl[i, L_FAULT] == 0
            in_control[i] = in_loop[i] and fl[i, L_LAG] == 0
        check_lost(t, a, t_cmd, z1, wn, in_control, in_loop, par, fs, fl, cnt)
    lim = par[P_LIMIT]
    ramp_s = par[P_RAMP_S]
    all_normal = True
    for i in range(n):
        prev = fl[i, L_MODE]
        fault = fl[i, L_FAULT] != 0
        lag = fl[i, L_LAG] != 0
        stale = fl[i, L_STALE] != 0 or lag
        holding = fl[i, L_HOLDING] != 0
        if lag and fl[i, L_LAG_WAS] == 0:
            # behind: the last torque stays, with damping about it (docs/SAFETY.md)
            fs[i, F_BIAS] = fs[i, F_TORQUE]
            fs[i, F_BIAS + 1] = fs[i, F_TORQUE + 1]
            if not fault:
                cnt[C_LAGS] += 1
        fl[i, L_LAG_WAS] = fl[i, L_LAG]
        # leaving FALLBACK blends back in; a pending takeover starts its ramp now
        if prev == FALLBACK and not stale and not holding and not fault:
            fl[i, L_RAMP_PENDING] = 1
            fs[i, F_RAMP_FROM] = fs[i, F_TORQUE]
            fs[i, F_RAMP_FROM + 1] = fs[i, F_TORQUE + 1]
        if fl[i, L_RAMP_PENDING] != 0 and not fault:
            fs[i, F_RAMP_START] = t
            fl[i, L_RAMP_PENDING] = 0  # a faulted member keeps its pending ramp
        r = 1.0
        if ramp_s > 0.0:
            r = (t - fs[i, F_RAMP_START]) / ramp_s
            if r < 0.0:
                r = 0.0
            elif r > 1.0:
                r = 1.0
        fs[i, F_RAMP] = r
        mode = NORMAL
        if r < 1.0:
            mode = RECOVERING
        if stale:
            mode = FALLBACK
        if holding:
            mode = HOLDING
        if fault:
            mode = FAULT
        if mode == HOLDING and prev != HOLDING:
            cnt[C_DROPOUTS] += 1
        if mode == FALLBACK and prev != FALLBACK and fl[i, L_STALE] != 0:
            cnt[C_FALLBACKS] += 1
        fl[i, L_MODE] = mode
        if mode != NORMAL:
            all_normal = False
    if has_out and all_normal:
        for i in range(n):
            fs[i, F_TORQUE] = t_sat[i, 0]
            fs[i, F_TORQUE + 1] = t_sat[i, 1]
        return True
    for i in range(n):
        mode = fl[i, L_MODE]
        for j in range(2):
            ctrl = t_sat[i, j] if has_out else 0.0
            u = t_cmd[i, j] if has_out else 0.0
            if mode == RECOVERING:
                u0 = fs[i, F_RAMP_FROM + j]
                u = u0 + fs[i, F_RAMP] * (ctrl - u0)
            elif mode == FALLBACK:
                # rate-only damping on the LOS axis rates [omega_Px, omega_Az]
                if j == 0:
                    rate = fs[i, F_GYRO]
                else:
                    th = fs[i, F_ENC]
                    rate = math.sin(th) * fs[i, F_GYRO + 1] + math.cos(th) * fs[i, F_GYRO + 2]
                u = -par[P_KD + j] * rate
                if fl[i, L_LAG] != 0:
                    u += fs[i, F_BIAS + j]
                    if has_out and math.isfinite(z1[i, j]):
                        # the angle the held torque lets drift, pulled back with a zero
                        # below the damping's bandwidth; tapered off with the delay
                        u -= _angle_weight(par, fs[i, F_DELAY]) * par[P_KD + j] * z1[i, j]
            elif mode == HOLDING:
                u = fs[i, F_TORQUE + j]
            if fl[i, L_GYRO_OUT] != 0 or mode == FAULT:
                u = 0.0
            torque[i, j] = u
        if not (math.isfinite(torque[i, 0]) and math.isfinite(torque[i, 1])):
            # never expected: the last line of defence against a NaN torque
            _latch(fl, cnt, i, CAUSE_INTERNAL)
            torque[i, 0] = 0.0
            torque[i, 1] = 0.0
            fl[i, L_MODE] = FAULT
        for j in range(2):
            sat[i, j] = min(max(torque[i, j], -lim), lim)
            fs[i, F_TORQUE + j] = sat[i, j]
    return False


def load() -> None:
    """Compile (or load from numba's cache) every kernel now, on a one-member dummy state.

    The supervisor calls it when it is built: a node's first control step must not wait
    for a compilation (about a minute) or a cache load (a fraction of a second).
    """
    par = pack_params(
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        0.5,
        0.1,
        0.1,
        1.0,
        1.0,
        (-1, -1),
        (1, 1),
        (0, 0),
        1.0,
        1.0,
        0.0,
        (0.0, 1.0),
        0.0,
    )
    fs, fl, cnt = new_state(np.zeros((1, 2)))
    g, e, z = np.zeros((1, 3)), np.zeros((1, 2)), np.zeros((1, 2))
    pre_step(0.0, 0.0, True, g, True, e, par, fs, fl, cnt, np.empty((1, 3)), np.empty((1, 2)))
    post_step(0.0, 0.0, True, z, z, z, z, par, fs, fl, cnt, np.empty((1, 2)), np.empty((1, 2)))
