"""The compiled control step: the estimator, the nominal model, and a dispatch over the law.

This is the fast path of :mod:`isp_core.controllers`. One step of member ``i``
(:func:`control_member`) advances the estimator (joint angles from the encoder, the
LOS-axis rates from the gyro and their trapezoidal integral, ``docs/CONTROLLERS.md``),
evaluates the nominal model ``f, b`` of Eq. 25 (:func:`nominal`, the rigid-body model of
:func:`isp_core.dynamics.dynamics_terms` rewritten in the gyro rate) and then calls the
law of ``par[P_KIND]`` on each axis: :func:`.smc.smc_axis`, :func:`.bsmc.bsmc_axis`,
:func:`.bsmc_nn.bsmc_nn_axis`, :func:`.pid.pid_axis`, :func:`.adrc.adrc_axis`;
:func:`after_member` does the laws' post-saturation bookkeeping. Data layouts:
:mod:`.law`. The kernels loop over the batch members with scalar math inside: one code
path for N = 1 and for Monte Carlo batches. ``tests/core/test_controller_kernels.py``
holds them to the vectorised numpy oracle of ``tests/core/controller_oracle.py``.

:func:`control_kernel` compiles the whole step for exactly one signature on first use
(cached on disk); :mod:`isp_core._loop_kernel` (the compiled closed loop of ``simulate``)
calls :func:`control_member` and :func:`after_member` itself. The time bookkeeping
(``dt``, encoder intervals) stays in Python (``ControllerBase.kernel_schedule``).
"""

from __future__ import annotations

import math
from typing import Any

from numba import types as nt

from .._jit import F1, F2, F3, RO2, all_finite, compiled, jit
from . import adrc, bsmc, bsmc_nn, pid, smc
from .law import (
    ENC_EXTRAPOLATE,
    ENC_FIRST,
    ENC_SAMPLE,
    K_ADRC,
    K_BSMC,
    K_BSMC_NN,
    K_PID,
    K_SMC,
    O_LOS,
    O_LOS_D,
    O_SIZE,
    O_TC,
    O_TU,
    O_Z1,
    P_COUPLING,
    P_KIND,
    P_MIN_COS,
    P_NOM,
    P_PAPER_GAIN,
    P_TLIM,
    X_ENC,
    X_LOS,
    X_LOS_D,
    X_OVERRIDE,
    X_Q,
    X_QD,
)

__all__ = [
    "KIND_CODES",
    "after_member",
    "aux_decay",
    "control_kernel",
    "control_member",
    "nominal",
]

#: Law code (``par[P_KIND]``) of each controller ``type``.
KIND_CODES: dict[str, int] = {
    "smc": K_SMC,
    "bsmc": K_BSMC,
    "bsmc_nn": K_BSMC_NN,
    "pid": K_PID,
    "adrc": K_ADRC,
}


@jit
def nominal(par, sp, cp, wpx, wpy, wpz, qdp, qda):  # type: ignore[no-untyped-def]
    """``f1, f2, b1, b2`` of Eq. 25 (``docs/CONTROLLERS.md``).

    The same operation order as the tests' oracle (``nominal_dynamics`` in
    ``tests/core/estimator_oracle.py``).
    """
    ixx = par[P_NOM]
    iyy = par[P_NOM + 1]
    izz = par[P_NOM + 2]
    ixy = par[P_NOM + 3]
    ixz = par[P_NOM + 4]
    iyz = par[P_NOM + 5]
    oxx = par[P_NOM + 6]
    oyy = par[P_NOM + 7]
    ozz = par[P_NOM + 8]
    oxy = par[P_NOM + 9]
    oxz = par[P_NOM + 10]
    oyz = par[P_NOM + 11]
    wax = wpx - qdp
    way = cp * wpy - sp * wpz
    waz = sp * wpy + cp * wpz
    aax = qda * way
    aay = -qda * wax
    apy = cp * aay + qdp * wpz
    apz = -sp * aay - qdp * wpy
    hx = ixx * wpx + ixy * wpy + ixz * wpz
    hy = ixy * wpx + iyy * wpy + iyz * wpz
    hz = ixz * wpx + iyz * wpy + izz * wpz
    epx = ixx * aax + ixy * apy + ixz * apz + (wpy * hz - wpz * hy)
    epy = ixy * aax + iyy * apy + iyz * apz + (wpz * hx - wpx * hz)
    epz = ixz * aax + iyz * apy + izz * apz + (wpx * hy - wpy * hx)
    gx = oxx * wax + oxy * way + oxz * waz
    gy = oxy * wax + oyy * way + oyz * waz
    c1 = oxz * aax + oyz * aay + (wax * gy - way * gx) + sp * epy + cp * epz
    m11 = ozz + sp * (iyy * sp + iyz * cp) + cp * (iyz * sp + izz * cp)
    if par[P_PAPER_GAIN] != 0.0:
        g = math.copysign(max(abs(cp), par[P_MIN_COS]), cp)
    else:
        g = 1.0
    if par[P_COUPLING] != 0.0:
        f1 = aax - epx / ixx
        f2 = -c1 / m11
    else:
        f1 = 0.0
        f2 = 0.0
    return f1, f2, 1.0 / ixx, g / m11


@jit
def control_member(  # type: ignore[no-untyped-def]
    par, state, i, g0, g1, g2, e0, e1, xd0, xd1, xdd0, xdd1, xddd0, xddd1, out,
    dt, enc_mode, enc_dt, e_aux,
):  # fmt: skip
    """One control step of member ``i`` (inputs already checked): ``(T_c0, T_c1)``.

    ``g`` gyro [rad/s], ``e`` encoder sample [rad] (read for ENC_FIRST / ENC_SAMPLE),
    ``xd, xdd, xddd`` the reference angle, rate, acceleration; writes column ``i`` of
    ``out`` (O_SIZE, N, 2). ``e_aux = exp(-K_lambda dt)`` (BSMC kinds, else unused).
    :func:`after_member` does the post-saturation bookkeeping.
    """
    kind = int(par[P_KIND])
    lim = par[P_TLIM]
    hdt = 0.5 * dt
    # -- estimator (the oracle's JointEstimator.update)
    if enc_mode == ENC_FIRST or enc_mode == ENC_SAMPLE:
        if enc_mode == ENC_SAMPLE:
            state[i, X_QD] = (e0 - state[i, X_ENC]) / enc_dt
            state[i, X_QD + 1] = (e1 - state[i, X_ENC + 1]) / enc_dt
        state[i, X_ENC] = e0
        state[i, X_ENC + 1] = e1
        state[i, X_Q] = e0
        state[i, X_Q + 1] = e1
    elif enc_mode == ENC_EXTRAPOLATE:
        for j in range(2):
            state[i, X_Q + j] = state[i, X_ENC + j] + state[i, X_QD + j] * enc_dt
    tp = state[i, X_Q]
    sp = math.sin(tp)
    cp = math.cos(tp)
    wpx = g0
    wpy = g1
    wpz = g2
    r0 = wpx
    r1 = sp * wpy + cp * wpz
    if dt > 0.0:
        state[i, X_LOS] += hdt * (state[i, X_LOS_D] + r0)
        state[i, X_LOS + 1] += hdt * (state[i, X_LOS_D + 1] + r1)
    state[i, X_LOS_D] = r0
    state[i, X_LOS_D + 1] = r1
    x1a = state[i, X_LOS]
    x1b = state[i, X_LOS + 1]
    for k in range(O_Z1, O_SIZE):
        out[k, i, 0] = 0.0
        out[k, i, 1] = 0.0
    out[O_LOS, i, 0] = x1a
    out[O_LOS, i, 1] = x1b
    out[O_LOS_D, i, 0] = r0
    out[O_LOS_D, i, 1] = r1
    f0, f1, b0, b1 = nominal(par, sp, cp, wpx, wpy, wpz, state[i, X_QD], state[i, X_QD + 1])
    # -- the law, axis 0 then axis 1 (a loop variable, not the literals 0 and 1: numba
    # would compile every axis function once per literal)
    tc0 = 0.0
    tc1 = 0.0
    for a in range(2):
        if a == 0:
            x1, x2, xd, xdd, xddd, f, b = x1a, r0, xd0, xdd0, xddd0, f0, b0
        else:
            x1, x2, xd, xdd, xddd, f, b = x1b, r1, xd1, xdd1, xddd1, f1, b1
        if kind == K_BSMC_NN:
            tc = bsmc_nn.bsmc_nn_axis(par, state, out, i, a, dt, e_aux, x1, x2, xd, xdd, xddd, f, b)
        elif kind == K_BSMC:
            tc = bsmc.bsmc_axis(par, state, out, i, a, dt, e_aux, x1, x2, xd, xdd, xddd, f, b)
        elif kind == K_SMC:
            tc = smc.smc_axis(par, out, i, a, x1, x2, xd, xdd, xddd, f, b)
        elif kind == K_PID:
            tc = pid.pid_axis(par, state, out, i, a, dt, x1, x2, xd, xdd, xddd, b)
        else:
            tc = adrc.adrc_axis(par, state, out, i, a, dt, x1, xd, xdd, xddd, b)
        if a == 0:
            tc0 = tc
        else:
            tc1 = tc
    # the laws have read it for the interval just over; note_applied sets it anew
    state[i, X_OVERRIDE] = 0.0
    out[O_TC, i, 0] = tc0
    out[O_TC, i, 1] = tc1
    out[O_TU, i, 0] = min(max(tc0, -lim), lim)
    out[O_TU, i, 1] = min(max(tc1, -lim), lim)
    return tc0, tc1


@jit
def after_member(par, state, out, i):  # type: ignore[no-untyped-def]
    """What member ``i``'s next step needs of ``T_c``, ``T_u`` (the law's ``after``)."""
    kind = int(par[P_KIND])
    for a in range(2):
        if kind == K_BSMC or kind == K_BSMC_NN:
            bsmc.after(state, out, i, a)
        elif kind == K_PID:
            pid.after(state, out, i, a)
        elif kind == K_ADRC:
            adrc.after(state, out, i, a)


@jit
def aux_decay(par, dt):  # type: ignore[no-untyped-def]
    """``exp(-K_lambda dt)`` for the BSMC laws (the same for every member), else 0."""
    kind = int(par[P_KIND])
    return bsmc.aux_decay(par, dt) if kind == K_BSMC or kind == K_BSMC_NN else 0.0


def _control_py(par, state, gyro, enc, xd, xd_d, xd_dd, out, dt, enc_mode, enc_dt):  # type: ignore[no-untyped-def]
    """One control step of every member (``ControllerBase.step`` after the input checks).

    Parameters
    ----------
    par : ndarray, shape (P,)
        Header and the law's gains (layouts: :mod:`.law` and the law's module).
    state : ndarray, shape (N, X)
        Updated in place (only if the status is 0 or 6).
    gyro : ndarray, shape (N, 3)
    enc : ndarray, shape (N, 2)
        Encoder sample (read only if ``enc_mode`` is ENC_FIRST or ENC_SAMPLE).
    xd, xd_d, xd_dd : ndarray, shape (N, 2)
        Reference angle, rate, acceleration.
    out : ndarray, shape (O_SIZE, N, 2)
    dt : float
        Time since the last step (0 on the first step after reset) [s].
    enc_mode : int
        ENC_NONE, ENC_FIRST, ENC_SAMPLE or ENC_EXTRAPOLATE.
    enc_dt : float
        Time since the previous encoder sample (ENC_SAMPLE, ENC_EXTRAPOLATE) [s].

    Returns
    -------
    int
        0; 1..5 for a non-finite gyro, encoder, reference angle, rate, acceleration
        (nothing changed); 6 for a non-finite torque (state advanced except the
        post-saturation bookkeeping, as the reference).
    """
    if not all_finite(gyro):
        return 1
    read_enc = enc_mode == ENC_FIRST or enc_mode == ENC_SAMPLE
    if read_enc and not all_finite(enc):
        return 2
    if not all_finite(xd):
        return 3
    if not all_finite(xd_d):
        return 4
    if not all_finite(xd_dd):
        return 5
    n = state.shape[0]
    # the same for every member (aux_step computes it once per call too)
    e_aux = aux_decay(par, dt)
    bad = False
    for i in range(n):
        e0 = enc[i, 0] if read_enc else 0.0
        e1 = enc[i, 1] if read_enc else 0.0
        tc0, tc1 = control_member(
            par, state, i, gyro[i, 0], gyro[i, 1], gyro[i, 2], e0, e1,
            xd[i, 0], xd[i, 1], xd_d[i, 0], xd_d[i, 1], xd_dd[i, 0], xd_dd[i, 1], out,
            dt, enc_mode, enc_dt, e_aux,
        )  # fmt: skip
        if not (math.isfinite(tc0) and math.isfinite(tc1)):
            bad = True
    if bad:
        return 6
    for i in range(n):
        after_member(par, state, out, i)
    return 0


_CONTROL_SIG = nt.int64(F1, F2, RO2, RO2, RO2, RO2, RO2, F3, nt.float64, nt.int64, nt.float64)


def control_kernel() -> Any:
    """The compiled control step (see :func:`_control_py` for the arguments)."""
    return compiled("control", _control_py, _CONTROL_SIG)
