"""Compiled (numba) control step of every controller.

This is the fast path of :mod:`isp_core.controllers`. The *reference* implementation is
the vectorised numpy code in :mod:`isp_core.controllers` (``backend="numpy"``);
``docs/CONTROLLERS.md`` derives it and the tests check the laws there.
The kernels repeat the same arithmetic operation for operation
(same association order, so the two agree to rounding), with an explicit loop over
the batch members and scalar math inside: one code path for N = 1 and for Monte
Carlo batches, no Python objects, no temporaries. ``tests/core/test_controller_kernels.py``
proves kernel == reference.

Data are a handful of float64 arrays with fixed layouts (index constants below):

* ``par`` (``P_SIZE + 3 M``,): scalar gains (flags and codes stored as floats), then
  the RBF factors ``2 c_i / eta^2``, ``-2 c_i^2 / eta^2`` and the factors
  ``exp(lk2_i - lk2_b)`` of the blocked basis evaluation (``M`` neurons, ``b`` the
  first neuron of ``i``'s block, see ``_network``);
* ``state`` (N, ``X_SIZE`` [+ ``4 M`` for BSMC-NN]): estimator and controller state,
  updated in place; BSMC-NN appends ``W_hat`` (``2 M``, axis-major) and the last
  ``Theta`` (``2 M``);
* the inputs, each (N, 3) or (N, 2), any strides (typed read-only ``A`` layout);
* ``out`` (``O_SIZE``, N, 2): ``T_c``, ``T_u`` and the signals in the order of
  ``SIGNAL_NAMES``.

The kernel has exactly one compiled signature (:func:`control_kernel` compiles it on
first use, cached on disk). Its loop bodies are per-member functions
(:func:`control_member`, :func:`after_member`)
that :mod:`isp_core._loop_kernel` (the compiled closed loop of ``simulate``) calls too.
The time bookkeeping (``dt``, encoder intervals) stays in Python, where it is a few
float operations (``ControllerBase.kernel_schedule`` for the compiled loop).
``error_model="numpy"``: divisions follow IEEE (as numpy) instead of raising.
"""

from __future__ import annotations

import math
from typing import Any

import numba
from numba import types as nt

__all__ = [
    "ENC_EXTRAPOLATE",
    "ENC_FIRST",
    "ENC_NONE",
    "ENC_SAMPLE",
    "KIND_CODES",
    "O_SIZE",
    "P_SIZE",
    "X_SIZE",
    "after_member",
    "aux_decay",
    "control_kernel",
    "control_member",
]

# ---- controller kinds (par[P_KIND])
K_SMC, K_BSMC, K_BSMC_NN, K_PID, K_ADRC = 0, 1, 2, 3, 4
KIND_CODES: dict[str, int] = {
    "smc": K_SMC,
    "bsmc": K_BSMC,
    "bsmc_nn": K_BSMC_NN,
    "pid": K_PID,
    "adrc": K_ADRC,
}
#: robust modification codes of the NN update law (par[P_ROBUST])
ROBUST_CODES: dict[str, int] = {"none": 0, "sigma": 1, "e": 2, "projection": 3}
#: PID anti-windup codes (par[P_PID_AW])
AW_CODES: dict[str, int] = {"none": 0, "clamping": 1, "back_calculation": 2}

# ---- encoder handling of one step (argument enc_mode)
ENC_NONE = 0  # no sample, joint angles held
ENC_FIRST = 1  # first sample since reset: angles only
ENC_SAMPLE = 2  # sample: angles, and the rate from the previous sample (enc_dt)
ENC_EXTRAPOLATE = 3  # no sample: angles = last sample + rate * enc_dt

# ---- par
P_KIND = 0
P_TLIM = 1
P_NOM = 2  # 12 nominal inertia components (NominalModel.components)
P_COUPLING = 14
P_PAPER_GAIN = 15
P_MIN_COS = 16
P_K1 = 17
P_C1 = 18
P_H = 19
P_KLAM = 20
P_MU = 21
P_INSIDE = 22  # nextafter(mu, 0): where zeta stops inside the dead zone
P_SW_GAIN = 23  # F_bar + h phi
P_SW_SAT = 24  # 1: sat(s / Phi), 0: sgn(s)
P_SW_BL = 25
P_M = 26  # neurons
P_INV_S0 = 27
P_INV_S1 = 28
P_INV_W2 = 29
P_G1 = 30
P_G2 = 31
P_ROBUST = 32
P_SIGMA = 33
P_MAXN = 34
P_SMC_C = 35
P_SMC_K = 36
P_SMC_ETA = 37
P_SMC_SAT = 38
P_SMC_BL = 39
P_PID_KPA = 40  # (2) angle kp
P_PID_KIA = 42  # (2) angle ki
P_PID_KP = 44  # (2) rate kp
P_PID_KI = 46  # (2) rate ki
P_PID_KD = 48  # (2) rate kd
P_PID_TAU = 50
P_PID_AW = 51
P_PID_KB = 52
P_PID_FF = 53
P_ADRC_L1 = 54  # 3 omega_o
P_ADRC_L2 = 55  # 3 omega_o^2
P_ADRC_L3 = 56  # omega_o^3
P_ADRC_KP = 57  # omega_c^2
P_ADRC_KD = 58  # 2 omega_c
P_ADRC_B0S = 59
P_D2 = 60  # mean spacing of c2 (the NN basis recurrence)
P_MAXEPS = 61  # |eps_hat| bound (projection)
P_MAXDT = 62  # longest interval an adaptation step integrates over [s]
P_FREEZE = 63  # 1: hold the adaptation while saturated (s dtau b > 0)
P_SIZE = 64  # then c2 (M), log_k2 (M), exp(log_k2[k] - log_k2[block start of k]) (M)

#: Neurons per exactly evaluated exponential in the NN basis (see ``_network``).
EXP_BLOCK = 8

# ---- state (per member)
X_LOS = 0  # (2) x1_hat, x3_hat
X_LOS_D = 2  # (2) x2, x4
X_Q = 4  # (2) joint angles
X_QD = 6  # (2) joint rates
X_ENC = 8  # (2) last encoder sample
X_ZETA = 10
X_S = 12
X_B = 14
X_DTAU = 16
X_EPS = 18
X_IR = 20  # PID rate integrator
X_IA = 22  # PID angle integrator
X_D = 24  # PID filtered derivative
X_X2P = 26  # PID previous x2
X_ER = 28
X_EA = 30
X_TC = 32
X_TU = 34
X_Z = 36  # (6) ADRC ESO [axis0 z1 z2 z3, axis1 z1 z2 z3]
X_B0U = 42
X_B0 = 44
X_SIZE = 46  # BSMC-NN: then W_hat (2 M), Theta (2 M)

# ---- out (first index)
O_TC = 0
O_TU = 1
O_Z1 = 2
O_Z2 = 3
O_S = 4
O_ZETA = 5
O_WN = 6
O_EPS = 7
O_DIST = 8
O_LOS = 9
O_LOS_D = 10
O_B = 11
O_SIZE = 12

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)

_F1 = nt.Array(nt.float64, 1, "C")
_F2 = nt.Array(nt.float64, 2, "C")
_F3 = nt.Array(nt.float64, 3, "C")
_RO1 = nt.Array(nt.float64, 1, "A", readonly=True)
_RO2 = nt.Array(nt.float64, 2, "A", readonly=True)
_RO3 = nt.Array(nt.float64, 3, "A", readonly=True)


@_jit
def _sign(x):  # type: ignore[no-untyped-def]
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 * x  # keeps the sign of zero, as np.sign


@_jit
def _switch(s, sat, bl):  # type: ignore[no-untyped-def]
    """``base.switching``: ``sgn(s)`` or ``clip(s / Phi, -1, 1)``."""
    if sat != 0.0:
        return min(max(s / bl, -1.0), 1.0)
    return _sign(s)


@_jit
def _all_finite(a):  # type: ignore[no-untyped-def]
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@_jit
def _nominal(par, sp, cp, wpx, wpy, wpz, qdp, qda):  # type: ignore[no-untyped-def]
    """``f1, f2, b1, b2`` as ``estimator.nominal_dynamics`` (same operation order)."""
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


@_jit
def _aux_step(zeta, s, dtau, b, k_lambda, mu, inside, dt, e):  # type: ignore[no-untyped-def]
    """``bsmc.aux_step`` for one element; ``e = exp(-k_lambda dt)``."""
    if not abs(zeta) >= mu:
        return zeta
    z_lin = zeta * e + dtau * ((1.0 - e) / k_lambda)
    x = abs(b * s * dtau) + 0.5 * dtau * dtau
    w = z_lin * z_lin - (2.0 * dt) * x
    sgn = math.copysign(1.0, zeta)
    if w >= mu * mu and z_lin * sgn > 0.0:
        return sgn * math.sqrt(w)
    return sgn * inside


@_jit
def _learn(par, state, i, a, dt):  # type: ignore[no-untyped-def]
    """``rbf.update_weights`` for member ``i``, axis ``a`` (s, Theta of the last step)."""
    m = int(par[P_M])
    w0 = X_SIZE + a * m
    t0 = X_SIZE + 2 * m + a * m
    g1 = par[P_G1]
    g2 = par[P_G2]
    robust = par[P_ROBUST]
    sigma = par[P_SIGMA]
    s = state[i, X_S + a]
    eps = state[i, X_EPS + a]
    if robust == 1.0:
        cw = dt * g1 * sigma
        for k in range(m):
            state[i, w0 + k] -= cw * state[i, w0 + k]
        eps -= (dt * g2 * sigma) * eps
    elif robust == 2.0:
        leak = (dt * sigma) * abs(s)
        cw = g1 * leak
        for k in range(m):
            state[i, w0 + k] -= cw * state[i, w0 + k]
        eps -= g2 * leak * eps
    gs = (dt * g1) * s
    for k in range(m):
        state[i, w0 + k] += state[i, t0 + k] * gs
    eps += (dt * g2) * s
    if robust == 3.0:
        eps = min(max(eps, -par[P_MAXEPS]), par[P_MAXEPS])
    state[i, X_EPS + a] = eps
    if robust == 3.0:
        acc = 0.0
        for k in range(m):
            acc += state[i, w0 + k] * state[i, w0 + k]
        scale = min(1.0, par[P_MAXN] / max(math.sqrt(acc), 1e-300))
        for k in range(m):
            state[i, w0 + k] *= scale


@_jit
def _network(par, state, out, i, a, z1, s, learn_dt):  # type: ignore[no-untyped-def]
    """``Theta(z)`` (stored), ``W_hat^T Theta + eps_hat``, and the NN signals.

    ``learn_dt > 0``: first the update of :func:`_learn` (robust none/sigma/e) fused
    into the same pass over the neurons (identical arithmetic, one sweep of memory).
    """
    m = int(par[P_M])
    w0 = X_SIZE + a * m
    t0 = X_SIZE + 2 * m + a * m
    cw = 0.0
    gs = 0.0
    if learn_dt > 0.0:
        dt = learn_dt
        g1 = par[P_G1]
        g2 = par[P_G2]
        robust = par[P_ROBUST]
        sigma = par[P_SIGMA]
        s_prev = state[i, X_S + a]
        eps = state[i, X_EPS + a]
        if robust == 1.0:
            cw = dt * g1 * sigma
            eps -= (dt * g2 * sigma) * eps
        elif robust == 2.0:
            leak = (dt * sigma) * abs(s_prev)
            cw = g1 * leak
            eps -= g2 * leak * eps
        gs = (dt * g1) * s_prev
        eps += (dt * g2) * s_prev
        state[i, X_EPS + a] = eps
    za = z1 * par[P_INV_S0]
    zb = s * par[P_INV_S1]
    r2 = (za * za + zb * zb) * par[P_INV_W2]
    zs = za + zb
    # Theta_k = exp(zs c2_k - r2 + lk2_k), the reference's factorised Eq. 30, evaluated
    # exactly at the first neuron b of each block of EXP_BLOCK and inside it as
    # Theta_b exp(zs d2)^(k - b) exp(lk2_k - lk2_b) (c2_k is linear in k: equal centre
    # spacing). Rounding: at most a few ulp more than the reference's (~1e-15 relative);
    # the exponentials were most of the kernel's time at N = 1000.
    q = math.exp(zs * par[P_D2])
    rat = P_SIZE + 2 * m
    acc = 0.0
    ww = 0.0
    th_b = 0.0
    for k in range(m):
        if learn_dt > 0.0:
            wk = state[i, w0 + k]
            if cw != 0.0:
                wk -= cw * wk
            wk += state[i, t0 + k] * gs  # Theta of the last step
            state[i, w0 + k] = wk
        else:
            wk = state[i, w0 + k]
        j = k % EXP_BLOCK
        if j == 0:
            th_b = math.exp((zs * par[P_SIZE + k] - r2) + par[P_SIZE + m + k])
            th = th_b
        else:
            th_b = th_b * q
            th = th_b * par[rat + k]
        state[i, t0 + k] = th
        acc += wk * th
        ww += wk * wk
    eps = state[i, X_EPS + a]
    nn = acc + eps
    out[O_WN, i, a] = math.sqrt(ww)
    out[O_EPS, i, a] = eps
    out[O_DIST, i, a] = nn
    return nn


@_jit
def _bsmc_axis(par, state, out, i, a, kind, dt, e_aux, x1, x2, xd, xd_d, xd_dd, f, b):  # type: ignore[no-untyped-def]
    """BSMC (Eq. 42) / BSMC-NN (Eq. 46) on one axis: ``T_c``; ``e_aux = exp(-K_lambda dt)``."""
    k1 = par[P_K1]
    c1 = par[P_C1]
    h = par[P_H]
    zeta = state[i, X_ZETA + a]
    if dt > 0.0:
        zeta = _aux_step(
            zeta,
            state[i, X_S + a],
            state[i, X_DTAU + a],
            state[i, X_B + a],
            par[P_KLAM],
            par[P_MU],
            par[P_INSIDE],
            dt,
            e_aux,
        )
        state[i, X_ZETA + a] = zeta
    z1 = x1 - xd
    z1_dot = x2 - xd_d
    z2 = z1_dot + k1 * z1
    s = c1 * z1 + z2
    alpha1_dot = xd_dd - k1 * z1_dot
    if kind == K_BSMC_NN:
        # BsmcNnController._learn's rules: no update over a gap, none into saturation
        learn_dt = dt
        if not dt <= par[P_MAXDT]:
            learn_dt = 0.0
        elif (
            par[P_FREEZE] != 0.0
            and state[i, X_S + a] * state[i, X_DTAU + a] * state[i, X_B + a] > 0.0
        ):
            learn_dt = 0.0
        if learn_dt > 0.0 and par[P_ROBUST] == 3.0:
            _learn(par, state, i, a, learn_dt)  # projection needs the norm after the step
            learn_dt = 0.0
        robust = _network(par, state, out, i, a, z1, s, learn_dt)
    else:
        robust = par[P_SW_GAIN] * _switch(s, par[P_SW_SAT], par[P_SW_BL])
    bracket = f + c1 * z1_dot + z1 + h * (s - zeta) - alpha1_dot + robust
    state[i, X_S + a] = s
    state[i, X_B + a] = b
    out[O_Z1, i, a] = z1
    out[O_Z2, i, a] = z2
    out[O_S, i, a] = s
    out[O_ZETA, i, a] = zeta
    out[O_B, i, a] = b
    return -bracket / b


@_jit
def _smc_axis(par, out, i, a, x1, x2, xd, xd_d, xd_dd, f, b):  # type: ignore[no-untyped-def]
    c = par[P_SMC_C]
    e = x1 - xd
    e_dot = x2 - xd_d
    s = c * e + e_dot
    sw = _switch(s, par[P_SMC_SAT], par[P_SMC_BL])
    out[O_Z1, i, a] = e
    out[O_Z2, i, a] = e_dot
    out[O_S, i, a] = s
    out[O_B, i, a] = b
    return (-f + xd_dd - c * e_dot - par[P_SMC_K] * s - par[P_SMC_ETA] * sw) / b


@_jit
def _pid_axis(par, state, out, i, a, dt, x1, x2, xd, xd_d, xd_dd, b):  # type: ignore[no-untyped-def]
    if dt > 0.0:
        state[i, X_IA + a] += dt * state[i, X_EA + a]
        e_rate = state[i, X_ER + a]
        inc = par[P_PID_KI + a] * e_rate
        aw = par[P_PID_AW]
        if aw == 2.0:
            inc = inc + par[P_PID_KB] * (state[i, X_TU + a] - state[i, X_TC + a])
        elif aw == 1.0:
            t_c_prev = state[i, X_TC + a]
            if state[i, X_TU + a] != t_c_prev and _sign(e_rate) == _sign(t_c_prev):
                inc = 0.0
        state[i, X_IR + a] += dt * inc
        # dt > 0 means a step happened since reset, so x2_prev exists
        tau = par[P_PID_TAU]
        state[i, X_D + a] = (
            tau * state[i, X_D + a] - par[P_PID_KD + a] * (x2 - state[i, X_X2P + a])
        ) / (tau + dt)
    state[i, X_X2P + a] = x2
    e_a = xd - x1
    w_cmd = xd_d + par[P_PID_KPA + a] * e_a + par[P_PID_KIA + a] * state[i, X_IA + a]
    e_r = w_cmd - x2
    t_c = par[P_PID_KP + a] * e_r + state[i, X_IR + a] + state[i, X_D + a]
    if par[P_PID_FF] != 0.0:
        t_c = t_c + xd_dd / b
    state[i, X_EA + a] = e_a
    state[i, X_ER + a] = e_r
    out[O_Z1, i, a] = -e_a
    out[O_Z2, i, a] = -e_r
    out[O_DIST, i, a] = state[i, X_IR + a]
    return t_c


@_jit
def _adrc_axis(par, state, out, i, a, dt, y, xd, xd_d, xd_dd, b):  # type: ignore[no-untyped-def]
    j = X_Z + 3 * a
    z0 = state[i, j]
    z1 = state[i, j + 1]
    z2 = state[i, j + 2]
    if dt > 0.0:
        err = y - z0
        n0 = z0 + dt * (z1 + par[P_ADRC_L1] * err)
        n1 = z1 + dt * (z2 + state[i, X_B0U + a] + par[P_ADRC_L2] * err)
        n2 = z2 + dt * (par[P_ADRC_L3] * err)
        z0 = n0
        z1 = n1
        z2 = n2
    else:
        z0 = y
    state[i, j] = z0
    state[i, j + 1] = z1
    state[i, j + 2] = z2
    b0 = par[P_ADRC_B0S] * b
    state[i, X_B0 + a] = b0
    u0 = xd_dd + par[P_ADRC_KP] * (xd - z0) + par[P_ADRC_KD] * (xd_d - z1)
    out[O_Z1, i, a] = z0 - xd
    out[O_Z2, i, a] = z1 - xd_d
    out[O_DIST, i, a] = z2
    out[O_B, i, a] = b
    return (u0 - z2) / b0


@_jit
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
    # -- estimator (JointEstimator.update)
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
    f0, f1, b0, b1 = _nominal(par, sp, cp, wpx, wpy, wpz, state[i, X_QD], state[i, X_QD + 1])
    # -- the law, axis 0 then axis 1 (a loop variable, not the literals 0 and 1: numba
    # would compile every axis function once per literal)
    tc0 = 0.0
    tc1 = 0.0
    for a in range(2):
        if a == 0:
            x1, x2, xd, xdd, xddd, f, b = x1a, r0, xd0, xdd0, xddd0, f0, b0
        else:
            x1, x2, xd, xdd, xddd, f, b = x1b, r1, xd1, xdd1, xddd1, f1, b1
        if kind == K_BSMC or kind == K_BSMC_NN:
            tc = _bsmc_axis(par, state, out, i, a, kind, dt, e_aux, x1, x2, xd, xdd, xddd, f, b)
        elif kind == K_SMC:
            tc = _smc_axis(par, out, i, a, x1, x2, xd, xdd, xddd, f, b)
        elif kind == K_PID:
            tc = _pid_axis(par, state, out, i, a, dt, x1, x2, xd, xdd, xddd, b)
        else:
            tc = _adrc_axis(par, state, out, i, a, dt, x1, xd, xdd, xddd, b)
        if a == 0:
            tc0 = tc
        else:
            tc1 = tc
    out[O_TC, i, 0] = tc0
    out[O_TC, i, 1] = tc1
    out[O_TU, i, 0] = min(max(tc0, -lim), lim)
    out[O_TU, i, 1] = min(max(tc1, -lim), lim)
    return tc0, tc1


@_jit
def after_member(par, state, out, i):  # type: ignore[no-untyped-def]
    """What member ``i``'s next step needs of ``T_c``, ``T_u`` (``ControllerBase._after``)."""
    kind = int(par[P_KIND])
    for a in range(2):
        t_c = out[O_TC, i, a]
        t_u = out[O_TU, i, a]
        if kind == K_BSMC or kind == K_BSMC_NN:
            state[i, X_DTAU + a] = t_u - t_c
        elif kind == K_PID:
            state[i, X_TC + a] = t_c
            state[i, X_TU + a] = t_u
        elif kind == K_ADRC:
            state[i, X_B0U + a] = state[i, X_B0 + a] * t_u


@_jit
def aux_decay(par, dt):  # type: ignore[no-untyped-def]
    """``exp(-K_lambda dt)`` for the BSMC kinds (the same for every member), else 0."""
    kind = int(par[P_KIND])
    return math.exp(-par[P_KLAM] * dt) if kind == K_BSMC or kind == K_BSMC_NN else 0.0


def _control_py(par, state, gyro, enc, xd, xd_d, xd_dd, out, dt, enc_mode, enc_dt):  # type: ignore[no-untyped-def]
    """One control step of every member (``ControllerBase.step`` after the input checks).

    Parameters
    ----------
    par : ndarray, shape (P_SIZE + 3 M,)
    state : ndarray, shape (N, X_SIZE [+ 4 M])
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
    if not _all_finite(gyro):
        return 1
    read_enc = enc_mode == ENC_FIRST or enc_mode == ENC_SAMPLE
    if read_enc and not _all_finite(enc):
        return 2
    if not _all_finite(xd):
        return 3
    if not _all_finite(xd_d):
        return 4
    if not _all_finite(xd_dd):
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


_CONTROL_SIG = nt.int64(
    _F1, _F2, _RO2, _RO2, _RO2, _RO2, _RO2, _F3, nt.float64, nt.int64, nt.float64
)


_KERNELS: dict[str, Any] = {}


def _compiled(name: str, fn: Any, sig: Any) -> Any:
    """The dispatcher of ``fn`` with exactly one signature, compiled (or loaded) on first use."""
    disp = _KERNELS.get(name)
    if disp is None:
        disp = _jit(fn)
        disp.compile(sig)
        disp.disable_compile()
        _KERNELS[name] = disp
    return disp


def control_kernel() -> Any:
    """The compiled control step (see :func:`_control_py` for the arguments)."""
    return _compiled("control", _control_py, _CONTROL_SIG)
