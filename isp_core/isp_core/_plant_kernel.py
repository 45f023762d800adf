"""Compiled (numba) per-period step of :class:`isp_core.plant.GimbalPlant`.

This is the fast path. The *reference* implementation is the vectorised numpy
code in :mod:`isp_core.dynamics`, :mod:`isp_core.friction`, :mod:`isp_core.motor`,
:mod:`isp_core.imbalance`, :mod:`isp_core.kinematics` and
``GimbalPlant(..., backend="numpy")``; ``docs/MODEL.md`` derives it and the tests
check the physics there. The kernels here repeat the same arithmetic, operation
for operation (same association order, so the two agree to rounding), with an
explicit loop over the batch members and scalar math inside: one code path for
N = 1 and for Monte Carlo batches, no Python objects, no temporaries.
``tests/core/test_plant_kernel.py`` proves kernel == reference.

Everything is passed as a handful of float64 arrays with fixed layouts (index
constants below) so that each kernel has exactly one compiled signature, cached
on disk (``cache=True``):

* ``par`` (``P_SIZE``,): scalar parameters (flags stored as 0.0/1.0);
* ``mem`` (N, ``M_SIZE``): per-member parameters (perturbed inertia, friction,
  imbalance factor);
* ``state`` (N, ``X_SIZE``): ``q``, ``qd``, the previous sub-step start rate
  (reversal detection) and the winding current; updated in place;
* ``out`` (N, ``O_SIZE``) float64 and ``out_flags`` (N, ``B_SIZE``) bool: the truth.

The loop body is two per-member functions, :func:`step_member` (one control period)
and :func:`truth_member` (kinematic truth), that :mod:`isp_core._loop_kernel` calls too
(the compiled closed loop of ``simulate``): both give the same numbers, bit for bit.

``error_model="numpy"``: divisions follow IEEE (as numpy) instead of raising.
"""

from __future__ import annotations

import math

import numba

__all__ = [
    "B_SIZE",
    "M_SIZE",
    "O_SIZE",
    "P_SIZE",
    "STATUS_MESSAGES",
    "X_SIZE",
    "step_constants",
    "step_kernel",
    "step_member",
    "truth_kernel",
    "truth_member",
]

# ---- par: scalar parameters
P_DT = 0  # control period [s]
P_SUBSTEPS = 1  # RK4 sub-steps (integer value)
P_FRICTION_ON = 2
P_IMBALANCE_ON = 3
P_PER_STAGE = 4  # drive limit at every RK4 stage
P_USE_L = 5  # inductance > 0: current is a state
P_BAND = 6  # Karnopp stick band [rad/s]
P_KT = 7
P_KB = 8
P_V = 9
P_R = 10
P_L = 11
P_TLIM = 12
P_VTORQ = 13  # K_T V / R
P_EMFTORQ = 14  # K_T K_b / R
P_M_IN = 15  # inner mass [kg]
P_M_OUT = 16  # outer mass [kg]
P_RP = 17  # inner CG offset (3)
P_RA = 20  # outer CG offset (3)
P_RHO = 23  # pivot offset in B (3)
P_TL_ON = 26  # any travel stop active
P_TL_ACT = 27  # per joint: stop active (2)
P_TL_MIN = 29  # lower stop angle [rad] (2)
P_TL_MAX = 31  # upper stop angle [rad] (2)
P_TL_K = 33  # stop stiffness [N m/rad] (2)
P_TL_C = 35  # stop damping [N m s/rad] (2)
P_SIZE = 37

# ---- mem: per-member parameters
M_IXX, M_IYY, M_IZZ, M_IXY, M_IXZ, M_IYZ = 0, 1, 2, 3, 4, 5
M_OXX, M_OYY, M_OZZ, M_OXY, M_OXZ, M_OYZ = 6, 7, 8, 9, 10, 11
M_MC = 12  # Coulomb [N m]
M_MS = 13  # static [N m]
M_SIGMA = 14  # viscous [N m s/rad]
M_WS = 15  # Stribeck velocity [rad/s]
M_IMB = 16  # imbalance factor [-]
M_SIZE = 17

# ---- state
X_Q = 0  # (2)
X_QD = 2  # (2)
X_QD_PREV = 4  # (2)
X_CURRENT = 6  # (2)
X_SIZE = 8

# ---- out (float64) and out_flags (bool)
O_Q = 0
O_QD = 2
O_WP = 4  # (3)
O_LOS = 7
O_LOS_D = 9
O_TM = 11
O_TF = 13
O_TI = 15
O_SIZE = 17
B_SAT = 0
B_VLIM = 2
B_STUCK = 4
B_AT_STOP = 6
B_SIZE = 8

#: Messages of the nonzero status codes of :func:`step_kernel` (index = code).
STATUS_MESSAGES: tuple[str, ...] = (
    "",
    "torque_cmd_nm: contains NaN or Inf",
    "base_k.quat_gb_xyzw: must be finite",
    "base_k.omega_b_rad_s: must be finite",
    "base_k.specific_force_b_m_s2: must be finite",
    "base_k1.quat_gb_xyzw: must be finite",
    "base_k1.omega_b_rad_s: must be finite",
    "base_k1.specific_force_b_m_s2: must be finite",
    "base_k.quat_gb_xyzw: quaternion norm is zero",
    "base_k1.quat_gb_xyzw: quaternion norm is zero",
)

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)


@_jit
def _sign(x):  # type: ignore[no-untyped-def]
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 * x  # keeps the sign of zero, as np.sign


@_jit
def _terms(mem, i, sp, cp, sa, ca, qdp, qda, p, q, r, dp, dq, dr):  # type: ignore[no-untyped-def]
    """``m00, m01, m11, c0, c1`` as ``dynamics._terms`` (same operation order)."""
    ixx = mem[i, M_IXX]
    iyy = mem[i, M_IYY]
    izz = mem[i, M_IZZ]
    ixy = mem[i, M_IXY]
    ixz = mem[i, M_IXZ]
    iyz = mem[i, M_IYZ]
    wax = ca * p + sa * q
    way = ca * q - sa * p
    waz = r + qda
    aax = ca * dp + sa * dq + qda * way
    aay = ca * dq - sa * dp - qda * wax
    aaz = dr
    wpx = wax + qdp
    wpy = cp * way + sp * waz
    wpz = cp * waz - sp * way
    apx = aax
    apy = cp * aay + sp * aaz + qdp * wpz
    apz = cp * aaz - sp * aay - qdp * wpy
    hx = ixx * wpx + ixy * wpy + ixz * wpz
    hy = ixy * wpx + iyy * wpy + iyz * wpz
    hz = ixz * wpx + iyz * wpy + izz * wpz
    epx = ixx * apx + ixy * apy + ixz * apz + (wpy * hz - wpz * hy)
    epy = ixy * apx + iyy * apy + iyz * apz + (wpz * hx - wpx * hz)
    epz = ixz * apx + iyz * apy + izz * apz + (wpx * hy - wpy * hx)
    jux = ixy * sp + ixz * cp
    juy = iyy * sp + iyz * cp
    juz = iyz * sp + izz * cp
    m00 = ixx
    m01 = jux
    m11 = mem[i, M_OZZ] + sp * juy + cp * juz
    oxx = mem[i, M_OXX]
    oyy = mem[i, M_OYY]
    oxy = mem[i, M_OXY]
    oxz = mem[i, M_OXZ]
    oyz = mem[i, M_OYZ]
    gx = oxx * wax + oxy * way + oxz * waz
    gy = oxy * wax + oyy * way + oyz * waz
    c0 = epx
    c1 = oxz * aax + oyz * aay + mem[i, M_OZZ] * aaz + (wax * gy - way * gx) + sp * epy + cp * epz
    return m00, m01, m11, c0, c1


@_jit
def _imbalance(par, mem, i, sp, cp, sa, ca, fx, fy, fz):  # type: ignore[no-untyped-def]
    """``(elevation, azimuth)`` imbalance torque as ``imbalance._imbalance``."""
    fax = ca * fx + sa * fy
    fay = ca * fy - sa * fx
    faz = fz
    fpy = cp * fay + sp * faz
    fpz = cp * faz - sp * fay
    factor = mem[i, M_IMB]
    mp = -par[P_M_IN] * factor
    ma = -par[P_M_OUT] * factor
    rp0 = par[P_RP]
    rp1 = par[P_RP + 1]
    rp2 = par[P_RP + 2]
    tpx = mp * (rp1 * fpz - rp2 * fpy)
    tpy = mp * (rp2 * fax - rp0 * fpz)
    tpz = mp * (rp0 * fpy - rp1 * fax)
    taz = ma * (par[P_RA] * fay - par[P_RA + 1] * fax) + sp * tpy + cp * tpz
    return tpx, taz


@_jit
def _drive(par, cmd, rate):  # type: ignore[no-untyped-def]
    """``motor.drive_torque`` for one joint: ``(torque, torque_limited, voltage_limited)``."""
    k = par[P_KT] / par[P_R]
    emf = par[P_KB] * rate
    hi_v = k * (par[P_V] - emf)
    lo_v = k * (-par[P_V] - emf)
    t_lim = par[P_TLIM]
    lo = max(lo_v, -t_lim)
    hi = min(hi_v, t_lim)
    torque = min(max(cmd, lo), hi)
    above = cmd > hi
    below = cmd < lo
    vl = (above and hi_v < t_lim) or (below and lo_v > -t_lim)
    tl = (above or below) and not vl
    return torque, tl, vl


@_jit
def _current_step(par, i0, cmd, rate, decay, gain):  # type: ignore[no-untyped-def]
    """``motor.current_step`` for one joint: ``(i_end, i_mean, voltage_limited)``.

    ``decay = exp(-h R / L)``, ``gain = L / (R h)``.
    """
    t_lim = par[P_TLIM]
    i_cmd = min(max(cmd, -t_lim), t_lim) / par[P_KT]
    emf = par[P_KB] * rate
    u_wanted = par[P_R] * i_cmd + emf
    u = min(max(u_wanted, -par[P_V]), par[P_V])
    i_ss = (u - emf) / par[P_R]
    i_end = i_ss + (i0 - i_ss) * decay
    i_mean = i_ss + (i0 - i_ss) * gain * (1.0 - decay)
    return i_end, i_mean, abs(u_wanted) > par[P_V]


@_jit
def _stage_motor(par, cmd, rate):  # type: ignore[no-untyped-def]
    """Drive limit at a stage rate, as ``GimbalPlant._rhs`` (flags not needed)."""
    emf_t = par[P_EMFTORQ] * rate
    t_lim = par[P_TLIM]
    lo = max(-par[P_VTORQ] - emf_t, -t_lim)
    hi = min(par[P_VTORQ] - emf_t, t_lim)
    return min(max(cmd, lo), hi)


@_jit
def _stop_torque(par, j, q, v):  # type: ignore[no-untyped-def]
    """Mechanical stop of joint ``j`` as ``plant.stop_torque``: spring-damper, never pulling."""
    if par[P_TL_ACT + j] == 0.0:
        return 0.0
    hi = par[P_TL_MAX + j]
    lo = par[P_TL_MIN + j]
    if q > hi:
        return min(-par[P_TL_K + j] * (q - hi) - par[P_TL_C + j] * v, 0.0)
    if q < lo:
        return max(-par[P_TL_K + j] * (q - lo) - par[P_TL_C + j] * v, 0.0)
    return 0.0


@_jit
def _cut_at_stop(par, j, q, cmd):  # type: ignore[no-untyped-def]
    """``(command, at_stop)`` as ``motor.cut_at_stop``: no drive torque into an active stop."""
    if par[P_TL_ACT + j] == 0.0:
        return cmd, False
    if q >= par[P_TL_MAX + j]:
        return (0.0 if cmd > 0.0 else cmd), True
    if q <= par[P_TL_MIN + j]:
        return (0.0 if cmd < 0.0 else cmd), True
    return cmd, False


@_jit
def _rhs(  # type: ignore[no-untyped-def]
    par,
    mem,
    i,
    t,
    q0,
    q1,
    v0,
    v1,
    wb0,
    wb1,
    wb2,
    dw0,
    dw1,
    dw2,
    fpx,
    fpy,
    fpz,
    c_0,
    c_1,
    held,
    hm0,
    hm1,
    st0,
    st1,
    bk0,
    bk1,
    fb0,
    fb1,
    sg0,
    sg1,
):
    """One RK4 stage as ``GimbalPlant._rhs``: ``(qdd0, qdd1, tm0, tm1, tf0, tf1, ti0, ti1)``."""
    sp = math.sin(q0)
    sa = math.sin(q1)
    cp = math.cos(q0)
    ca = math.cos(q1)
    p = wb0 + dw0 * t
    q = wb1 + dw1 * t
    r = wb2 + dw2 * t
    m00, m01, m11, c0, c1 = _terms(mem, i, sp, cp, sa, ca, v0, v1, p, q, r, dw0, dw1, dw2)
    if held:
        tm0 = hm0
        tm1 = hm1
    else:
        tm0 = _stage_motor(par, c_0, v0)
        tm1 = _stage_motor(par, c_1, v1)
    if par[P_IMBALANCE_ON] != 0.0:
        ti0, ti1 = _imbalance(par, mem, i, sp, cp, sa, ca, fpx, fpy, fpz)
    else:
        ti0 = 0.0
        ti1 = 0.0
    fs0 = 1.0 if st0 else 0.0
    fs1 = 1.0 if st1 else 0.0
    free0 = 1.0 - fs0
    free1 = 1.0 - fs1
    fr_on = par[P_FRICTION_ON] != 0.0
    tf0 = 0.0
    tf1 = 0.0
    if fr_on:
        # Stribeck curve only where it is used (a stuck joint's value is discarded, x 0)
        ws = mem[i, M_WS]
        mc = mem[i, M_MC]
        dm = mem[i, M_MS] - mc
        sig = mem[i, M_SIGMA]
        if bk0:
            tf0 = fb0 * free0
        elif not st0:
            x0 = v0 / ws
            tf0 = -((mc + dm * math.exp(-(x0 * x0))) * sg0 + sig * v0) * free0
        if bk1:
            tf1 = fb1 * free1
        elif not st1:
            x1 = v1 / ws
            tf1 = -((mc + dm * math.exp(-(x1 * x1))) * sg1 + sig * v1) * free1
    tl_on = par[P_TL_ON] != 0.0
    ts0 = 0.0
    ts1 = 0.0
    if tl_on:
        ts0 = _stop_torque(par, 0, q0, v0)
        ts1 = _stop_torque(par, 1, q1, v1)
        r0 = (tm0 + ti0 + tf0 + ts0 - c0) * free0
        r1 = (tm1 + ti1 + tf1 + ts1 - c1) * free1
    else:
        r0 = (tm0 + ti0 + tf0 - c0) * free0
        r1 = (tm1 + ti1 + tf1 - c1) * free1
    a00 = m00 * free0 + fs0
    a11 = m11 * free1 + fs1
    a01 = m01 * free0 * free1
    det = a00 * a11 - a01 * a01
    qdd0 = (a11 * r0 - a01 * r1) / det
    qdd1 = (a00 * r1 - a01 * r0) / det
    if fr_on:
        # friction of a stuck joint = its holding torque
        if st0:
            tf0 = m00 * qdd0 + m01 * qdd1 + c0 - tm0 - ti0
            if tl_on:
                tf0 = tf0 - ts0
        if st1:
            tf1 = m01 * qdd0 + m11 * qdd1 + c1 - tm1 - ti1
            if tl_on:
                tf1 = tf1 - ts1
    return qdd0, qdd1, tm0, tm1, tf0, tf1, ti0, ti1


@_jit
def _stick_slip(  # type: ignore[no-untyped-def]
    par,
    mem,
    i,
    t0,
    q0,
    q1,
    v0,
    v1,
    cand0,
    cand1,
    wb0,
    wb1,
    wb2,
    dw0,
    dw1,
    dw2,
    fpx,
    fpy,
    fpz,
    c_0,
    c_1,
    held,
    hm0,
    hm1,
):
    """Karnopp decision as ``GimbalPlant._stick_slip``: ``(stuck0, stuck1, brk0, brk1, fb0, fb1)``.

    Identical to the batched version member by member: its ``breaks.any()``
    early exit only skips a round that would change nothing for this member.
    """
    u0 = 0.0 if cand0 else v0
    u1 = 0.0 if cand1 else v1
    sp = math.sin(q0)
    sa = math.sin(q1)
    cp = math.cos(q0)
    ca = math.cos(q1)
    p = wb0 + dw0 * t0
    q = wb1 + dw1 * t0
    r = wb2 + dw2 * t0
    m00, m01, m11, c0, c1 = _terms(mem, i, sp, cp, sa, ca, u0, u1, p, q, r, dw0, dw1, dw2)
    if held:
        tm0 = hm0
        tm1 = hm1
    else:
        tm0 = _drive(par, c_0, u0)[0]
        tm1 = _drive(par, c_1, u1)[0]
    if par[P_IMBALANCE_ON] != 0.0:
        ti0, ti1 = _imbalance(par, mem, i, sp, cp, sa, ca, fpx, fpy, fpz)
    else:
        ti0 = 0.0
        ti1 = 0.0
    tl_on = par[P_TL_ON] != 0.0
    ts0 = 0.0
    ts1 = 0.0
    if tl_on:
        ts0 = _stop_torque(par, 0, q0, u0)
        ts1 = _stop_torque(par, 1, q1, u1)
    ws = mem[i, M_WS]
    mc = mem[i, M_MC]
    ms = mem[i, M_MS]
    sig = mem[i, M_SIGMA]
    x0 = u0 / ws
    x1 = u1 / ws
    sl0 = -((mc + (ms - mc) * math.exp(-(x0 * x0))) * _sign(u0) + sig * u0)
    sl1 = -((mc + (ms - mc) * math.exp(-(x1 * x1))) * _sign(u1) + sig * u1)
    st0 = cand0
    st1 = cand1
    bk0 = False
    bk1 = False
    fb0 = 0.0
    fb1 = 0.0
    for _ in range(2):
        tf0 = fb0 if bk0 else (0.0 if st0 else sl0)
        tf1 = fb1 if bk1 else (0.0 if st1 else sl1)
        if tl_on:
            r0 = tm0 + ti0 + tf0 + ts0 - c0
            r1 = tm1 + ti1 + tf1 + ts1 - c1
        else:
            r0 = tm0 + ti0 + tf0 - c0
            r1 = tm1 + ti1 + tf1 - c1
        if not st0 and not st1:
            det = m00 * m11 - m01 * m01
            a0 = (m11 * r0 - m01 * r1) / det
            a1 = (m00 * r1 - m01 * r0) / det
        else:
            a0 = 0.0 if st0 else r0 / m00
            a1 = 0.0 if st1 else r1 / m11
        h0 = m01 * a1 - r0
        h1 = m01 * a0 - r1
        br0 = st0 and abs(h0) > ms
        br1 = st1 and abs(h1) > ms
        if not (br0 or br1):
            break
        if br0:
            fb0 = _sign(h0) * ms
            bk0 = True
            st0 = False
        if br1:
            fb1 = _sign(h1) * ms
            bk1 = True
            st1 = False
    return st0, st1, bk0, bk1, fb0, fb1


@_jit
def truth_member(state, i, qx, qy, qz, qw, wb0, wb1, wb2, out):  # type: ignore[no-untyped-def]
    """Joint state, omega_P and LOS angles/rates of member ``i`` into row ``i`` of ``out``.

    As ``kinematics.inner_gimbal_rate`` and ``kinematics.los_state`` with the base
    attitude ``(qx, qy, qz, qw)`` normalised first and base rate ``wb`` [rad/s];
    returns False for a zero quaternion.
    """
    q0 = state[i, X_Q]
    q1 = state[i, X_Q + 1]
    v0 = state[i, X_QD]
    v1 = state[i, X_QD + 1]
    out[i, O_Q] = q0
    out[i, O_Q + 1] = q1
    out[i, O_QD] = v0
    out[i, O_QD + 1] = v1
    sp = math.sin(q0)
    cp = math.cos(q0)
    sa = math.sin(q1)
    ca = math.cos(q1)
    # omega_P (Eqs. 4-5)
    wax = ca * wb0 + sa * wb1
    way = -sa * wb0 + ca * wb1
    waz = wb2 + v1
    w0 = wax + v0
    w1 = cp * way + sp * waz
    w2 = -sp * way + cp * waz
    out[i, O_WP] = w0
    out[i, O_WP + 1] = w1
    out[i, O_WP + 2] = w2
    # unit quaternion
    nrm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not nrm > 0.0:
        return False
    qx = qx / nrm
    qy = qy / nrm
    qz = qz / nrm
    qw = qw / nrm
    # boresight and omega_P in B
    bb0 = -sa * cp
    bb1 = ca * cp
    bb2 = sp
    way = cp * w1 - sp * w2
    waz = sp * w1 + cp * w2
    wbx = ca * w0 - sa * way
    wby = sa * w0 + ca * way
    wbz = waz
    # rotate into G: v + w t + u x t, t = 2 u x v
    t0 = 2.0 * (qy * bb2 - qz * bb1)
    t1 = 2.0 * (qz * bb0 - qx * bb2)
    t2 = 2.0 * (qx * bb1 - qy * bb0)
    b0 = bb0 + qw * t0 + (qy * t2 - qz * t1)
    b1 = bb1 + qw * t1 + (qz * t0 - qx * t2)
    b2 = bb2 + qw * t2 + (qx * t1 - qy * t0)
    t0 = 2.0 * (qy * wbz - qz * wby)
    t1 = 2.0 * (qz * wbx - qx * wbz)
    t2 = 2.0 * (qx * wby - qy * wbx)
    g0 = wbx + qw * t0 + (qy * t2 - qz * t1)
    g1 = wby + qw * t1 + (qz * t0 - qx * t2)
    g2 = wbz + qw * t2 + (qx * t1 - qy * t0)
    bd0 = g1 * b2 - g2 * b1
    bd1 = g2 * b0 - g0 * b2
    bd2 = g0 * b1 - g1 * b0
    h2 = b0**2 + b1**2
    out[i, O_LOS] = math.atan2(b2, math.hypot(b0, b1))
    out[i, O_LOS + 1] = math.atan2(-b0, b1)
    out[i, O_LOS_D] = bd2 / math.sqrt(h2)
    out[i, O_LOS_D + 1] = (b0 * bd1 - b1 * bd0) / h2
    return True


@_jit
def _all_finite(a):  # type: ignore[no-untyped-def]
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@_jit
def _quat_nonzero(a):  # type: ignore[no-untyped-def]
    for i in range(a.shape[0]):
        if a[i, 0] ** 2 + a[i, 1] ** 2 + a[i, 2] ** 2 + a[i, 3] ** 2 < 1e-24:
            return False
    return True


@_jit
def truth_kernel(state, quat, omega, out, out_flags):  # type: ignore[no-untyped-def]
    """Truth at reset: state, omega_P, LOS; zero torques and flags. Returns a status code.

    Parameters
    ----------
    state : ndarray, shape (N, X_SIZE)
    quat, omega : ndarray, shape (N, 4), (N, 3)
        Base attitude (x, y, z, w) and rate [rad/s] at the reset time.
    out : ndarray, shape (N, O_SIZE)
    out_flags : ndarray of bool, shape (N, B_SIZE)
    """
    for i in range(state.shape[0]):
        if not truth_member(
            state, i, quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3],
            omega[i, 0], omega[i, 1], omega[i, 2], out,
        ):  # fmt: skip
            return 9
        for k in range(O_TM, O_SIZE):
            out[i, k] = 0.0
        for k in range(B_SIZE):
            out_flags[i, k] = False
    return 0


@_jit
def step_constants(par):  # type: ignore[no-untyped-def]
    """What every member's step derives from ``par`` alone (pass to :func:`step_member`).

    ``(dt, substeps, h, h / 2, h / 6, 1 / (6 substeps), decay, gain)`` with the current
    decay ``exp(-h R / L)`` and gain ``L / (R h)`` over a sub-step (0 without inductance).
    """
    dt = par[P_DT]
    m = int(par[P_SUBSTEPS])
    h = dt / m
    hh = 0.5 * h
    h6 = h / 6.0
    scale = 1.0 / (6.0 * m)
    decay = 0.0
    gain = 0.0
    if par[P_USE_L] != 0.0:
        tau_e = par[P_L] / par[P_R]
        decay = math.exp(-h / tau_e)
        gain = tau_e / h
    return dt, m, h, hh, h6, scale, decay, gain


@_jit
def step_member(  # type: ignore[no-untyped-def]
    par, mem, state, i, cst, u_0, u_1, w_0, w_1, w_2, w1_0, w1_1, w1_2, f_0, f_1, f_2,
    out, out_flags,
):  # fmt: skip
    """Advance member ``i`` one control period (inputs already validated).

    ``cst`` from :func:`step_constants`; ``u`` the torque command [N m]; ``w`` and ``w1``
    the base rate in B at samples ``k`` and ``k+1`` [rad/s]; ``f`` the specific force of
    sample ``k`` [m/s^2]. Updates ``state[i]``, writes the period-mean torques and the
    flags into row ``i`` of ``out`` / ``out_flags`` (the kinematic truth at ``t_{k+1}``
    is :func:`truth_member`'s).
    """
    dt, m, h, hh, h6, scale, decay, gain = cst
    fr_on = par[P_FRICTION_ON] != 0.0
    per_stage = par[P_PER_STAGE] != 0.0
    use_l = par[P_USE_L] != 0.0
    band = par[P_BAND]
    t_lim = par[P_TLIM]
    kt = par[P_KT]
    rho0 = par[P_RHO]
    rho1 = par[P_RHO + 1]
    rho2 = par[P_RHO + 2]
    tl_on = par[P_TL_ON] != 0.0

    dw0 = (w1_0 - w_0) / dt
    dw1 = (w1_1 - w_1) / dt
    dw2 = (w1_2 - w_2) / dt
    # pivot specific force: f + dw x rho + w x (w x rho)
    cx = w_1 * rho2 - w_2 * rho1
    cy = w_2 * rho0 - w_0 * rho2
    cz = w_0 * rho1 - w_1 * rho0
    fpx = f_0 + (dw1 * rho2 - dw2 * rho1) + (w_1 * cz - w_2 * cy)
    fpy = f_1 + (dw2 * rho0 - dw0 * rho2) + (w_2 * cx - w_0 * cz)
    fpz = f_2 + (dw0 * rho1 - dw1 * rho0) + (w_0 * cy - w_1 * cx)
    c_0 = u_0
    c_1 = u_1
    at0 = False
    at1 = False

    q0 = state[i, X_Q]
    q1 = state[i, X_Q + 1]
    v0 = state[i, X_QD]
    v1 = state[i, X_QD + 1]
    acc_tm0 = 0.0
    acc_tm1 = 0.0
    acc_tf0 = 0.0
    acc_tf1 = 0.0
    acc_ti0 = 0.0
    acc_ti1 = 0.0
    sat0 = False
    sat1 = False
    vl0 = False
    vl1 = False
    st0 = False
    st1 = False

    for j in range(m):
        t0 = j * h
        if tl_on:
            # limit switches at the sub-step start: the drive refuses torque into a stop
            c_0, a0 = _cut_at_stop(par, 0, q0, u_0)
            c_1, a1 = _cut_at_stop(par, 1, q1, u_1)
            at0 = at0 or a0
            at1 = at1 or a1
        held = False
        hm0 = 0.0
        hm1 = 0.0
        if use_l:
            i_end0, i_mean0, lim0 = _current_step(par, state[i, X_CURRENT], c_0, v0, decay, gain)
            i_end1, i_mean1, lim1 = _current_step(
                par, state[i, X_CURRENT + 1], c_1, v1, decay, gain
            )
            state[i, X_CURRENT] = i_end0
            state[i, X_CURRENT + 1] = i_end1
            held = True
            hm0 = kt * i_mean0
            hm1 = kt * i_mean1
            vl0 = vl0 or lim0
            vl1 = vl1 or lim1
            sat0 = sat0 or lim0 or abs(c_0) > t_lim
            sat1 = sat1 or lim1 or abs(c_1) > t_lim
        else:
            d0, tl0, dv0 = _drive(par, c_0, v0)
            d1, tl1, dv1 = _drive(par, c_1, v1)
            if not per_stage:
                held = True
                hm0 = d0
                hm1 = d1
            sat0 = sat0 or tl0 or dv0
            sat1 = sat1 or tl1 or dv1
            vl0 = vl0 or dv0
            vl1 = vl1 or dv1

        bk0 = False
        bk1 = False
        fb0 = 0.0
        fb1 = 0.0
        sg0 = 0.0
        sg1 = 0.0
        if fr_on:
            cand0 = abs(v0) < band or v0 * state[i, X_QD_PREV] < 0.0
            cand1 = abs(v1) < band or v1 * state[i, X_QD_PREV + 1] < 0.0
            state[i, X_QD_PREV] = v0
            state[i, X_QD_PREV + 1] = v1
            if cand0 or cand1:
                st0, st1, bk0, bk1, fb0, fb1 = _stick_slip(
                    par, mem, i, t0, q0, q1, v0, v1, cand0, cand1, w_0, w_1, w_2,
                    dw0, dw1, dw2, fpx, fpy, fpz, c_0, c_1, held, hm0, hm1,
                )  # fmt: skip
                if st0:
                    v0 = 0.0
                if st1:
                    v1 = 0.0
            else:
                st0 = False
                st1 = False
            sg0 = _sign(v0)
            sg1 = _sign(v1)

        # RK4 (stage states as GimbalPlant.step: q + (h/2) v_1, qd + (h/2) a_1, ...)
        k1 = _rhs(
            par, mem, i, t0, q0, q1, v0, v1, w_0, w_1, w_2, dw0, dw1, dw2, fpx, fpy, fpz,
            c_0, c_1, held, hm0, hm1, st0, st1, bk0, bk1, fb0, fb1, sg0, sg1,
        )  # fmt: skip
        v20 = v0 + hh * k1[0]
        v21 = v1 + hh * k1[1]
        k2 = _rhs(
            par, mem, i, t0 + hh, q0 + hh * v0, q1 + hh * v1, v20, v21, w_0, w_1, w_2,
            dw0, dw1, dw2, fpx, fpy, fpz,
            c_0, c_1, held, hm0, hm1, st0, st1, bk0, bk1, fb0, fb1, sg0, sg1,
        )  # fmt: skip
        v30 = v0 + hh * k2[0]
        v31 = v1 + hh * k2[1]
        k3 = _rhs(
            par, mem, i, t0 + hh, q0 + hh * v20, q1 + hh * v21, v30, v31, w_0, w_1, w_2,
            dw0, dw1, dw2, fpx, fpy, fpz,
            c_0, c_1, held, hm0, hm1, st0, st1, bk0, bk1, fb0, fb1, sg0, sg1,
        )  # fmt: skip
        v40 = v0 + h * k3[0]
        v41 = v1 + h * k3[1]
        k4 = _rhs(
            par, mem, i, t0 + h, q0 + h * v30, q1 + h * v31, v40, v41, w_0, w_1, w_2,
            dw0, dw1, dw2, fpx, fpy, fpz,
            c_0, c_1, held, hm0, hm1, st0, st1, bk0, bk1, fb0, fb1, sg0, sg1,
        )  # fmt: skip
        q0 = q0 + h6 * (v0 + 2.0 * (v20 + v30) + v40)
        q1 = q1 + h6 * (v1 + 2.0 * (v21 + v31) + v41)
        v0 = v0 + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        v1 = v1 + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        acc_tm0 += k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]
        acc_tm1 += k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]
        acc_tf0 += k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]
        acc_tf1 += k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]
        acc_ti0 += k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]
        acc_ti1 += k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]

    state[i, X_Q] = q0
    state[i, X_Q + 1] = q1
    state[i, X_QD] = v0
    state[i, X_QD + 1] = v1
    out[i, O_TM] = acc_tm0 * scale
    out[i, O_TM + 1] = acc_tm1 * scale
    out[i, O_TF] = acc_tf0 * scale
    out[i, O_TF + 1] = acc_tf1 * scale
    out[i, O_TI] = acc_ti0 * scale
    out[i, O_TI + 1] = acc_ti1 * scale
    out_flags[i, B_SAT] = sat0
    out_flags[i, B_SAT + 1] = sat1
    out_flags[i, B_VLIM] = vl0
    out_flags[i, B_VLIM + 1] = vl1
    out_flags[i, B_STUCK] = st0
    out_flags[i, B_STUCK + 1] = st1
    out_flags[i, B_AT_STOP] = at0
    out_flags[i, B_AT_STOP + 1] = at1


@_jit
def step_kernel(  # type: ignore[no-untyped-def]
    par, mem, state, cmd, quat_k, omega_k, force_k, quat_k1, omega_k1, force_k1, out, out_flags
):
    """Advance every member one control period; write the truth at ``t_{k+1}``.

    Parameters
    ----------
    par : ndarray, shape (P_SIZE,)
    mem : ndarray, shape (N, M_SIZE)
    state : ndarray, shape (N, X_SIZE)
        Updated in place (only if the status is 0).
    cmd : ndarray, shape (N, 2)
        Torque command [N m].
    quat_k, omega_k, force_k, quat_k1, omega_k1, force_k1 : ndarray
        Base samples ``k`` and ``k+1``: (N, 4), (N, 3), (N, 3).
    out : ndarray, shape (N, O_SIZE)
    out_flags : ndarray of bool, shape (N, B_SIZE)

    Returns
    -------
    int
        0, or the index of the message in :data:`STATUS_MESSAGES` (nothing changed).
    """
    # validate everything before touching the state
    if not _all_finite(cmd):
        return 1
    if not _all_finite(quat_k):
        return 2
    if not _all_finite(omega_k):
        return 3
    if not _all_finite(force_k):
        return 4
    if not _all_finite(quat_k1):
        return 5
    if not _all_finite(omega_k1):
        return 6
    if not _all_finite(force_k1):
        return 7
    if not _quat_nonzero(quat_k):
        return 8
    if not _quat_nonzero(quat_k1):
        return 9
    cst = step_constants(par)
    for i in range(state.shape[0]):
        step_member(
            par, mem, state, i, cst, cmd[i, 0], cmd[i, 1],
            omega_k[i, 0], omega_k[i, 1], omega_k[i, 2],
            omega_k1[i, 0], omega_k1[i, 1], omega_k1[i, 2],
            force_k[i, 0], force_k[i, 1], force_k[i, 2], out, out_flags,
        )  # fmt: skip
        truth_member(
            state, i, quat_k1[i, 0], quat_k1[i, 1], quat_k1[i, 2], quat_k1[i, 3],
            omega_k1[i, 0], omega_k1[i, 1], omega_k1[i, 2], out,
        )  # fmt: skip
    return 0
