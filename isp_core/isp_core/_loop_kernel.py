"""Compiled (numba) closed loop of :func:`isp_core.simulation.simulate`, many steps per call.

The per-step loop of ``simulate`` (gyro sample, encoder sample, control step, plant
step, recording) costs tens of microseconds of Python per step, more than the
kernels themselves at N = 1 and a third of the time at N = 1000. This kernel runs
the same calls for a range of members over a range of steps in one compiled loop:
it calls the very per-member functions the step kernels call
(:func:`isp_core.controllers.kernel.control_member`, :func:`isp_core.sensors.gyro_axis`,
:func:`isp_core._plant_kernel.step_member`,
:func:`truth_member <isp_core._plant_kernel.truth_member>`), in the same order, on
the same numbers, so its results are bit-identical to the Python loop of
``simulate`` (``tests/core/test_plant_kernel.py`` checks it).

Members are independent, so the loop runs member by member (each member's state stays
in cache for the whole step range) and disjoint member ranges can run in parallel
threads (``nogil``; :mod:`isp_core.simulation` does that). Nothing here raises: any
input the Python loop would refuse gives a nonzero status, and the caller then runs
the Python loop, which raises its usual error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from . import _plant_kernel as _pk
from .controllers import kernel as _ck
from .controllers import law as _cl
from .sensors import gyro_axis

__all__ = [
    "STATUS_BAD_ENCODER",
    "STATUS_BAD_GYRO",
    "STATUS_BAD_TORQUE",
    "BaseArrays",
    "ControlArrays",
    "EncoderArrays",
    "GyroArrays",
    "PlantArrays",
    "Records",
    "closed_loop_kernel",
]

#: Status codes of :func:`closed_loop_kernel` (0: done).
STATUS_BAD_GYRO = 1  # non-finite true rate at a gyro sample
STATUS_BAD_ENCODER = 2  # non-finite joint angle at an encoder sample
STATUS_BAD_TORQUE = 3  # non-finite torque from the controller

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)

FloatArray = NDArray[np.float64]


class PlantArrays(NamedTuple):
    """The plant's kernel arrays (``_plant_kernel`` layouts; ``GimbalPlant.kernel_arrays``).

    ``par``, ``mem``, ``state``: parameters, members, state (updated). ``truth`` (N,
    ``O_SIZE``) and ``flags`` (N, ``B_SIZE``, bool): the truth at ``t_k0`` on entry, at
    ``t_k1`` on return.
    """

    par: FloatArray
    mem: FloatArray
    state: FloatArray
    truth: FloatArray
    flags: NDArray[np.bool_]


class BaseArrays(NamedTuple):
    """Base samples ``0 .. K-1`` (``K > k1``): finite, nonzero quaternions.

    ``quat`` (K, Nb, 4), ``omega`` (K, Nb, 3) [rad/s], ``force`` (K, Nb, 3) [m/s^2];
    ``Nb`` is N, or 1 for a base motion shared by every member.
    """

    quat: FloatArray
    omega: FloatArray
    force: FloatArray


class ControlArrays(NamedTuple):
    """The controller's kernel arrays, its step timing and the reference.

    ``par``, ``state``: ``isp_core.controllers.law`` layouts (state updated); ``out``
    (O_SIZE, N, 2): scratch for one step's outputs; ``step_dt``, ``enc_dt`` (T,): time
    since the previous step / encoder sample [s]; ``enc_mode`` (T,) int64: the ``ENC_*``
    mode of each step (``ControllerBase.kernel_schedule``); ``ref_angle``, ``ref_rate``,
    ``ref_accel`` (T, 2): the reference at each step (the same for every member), finite.
    """

    par: FloatArray
    state: FloatArray
    out: FloatArray
    step_dt: FloatArray
    enc_mode: NDArray[np.int64]
    enc_dt: FloatArray
    ref_angle: FloatArray
    ref_rate: FloatArray
    ref_accel: FloatArray


class GyroArrays(NamedTuple):
    """The gyro model (``RateGyro.kernel_arrays``) and its noise block of this range.

    ``par`` ``[white sigma, random-walk step, range, resolution]``; ``scale`` (3,);
    ``bias``, ``drift`` (N, 3) [rad/s] (drift advanced in place); ``buf`` (N, B, 6): noise
    block, step ``k`` uses index ``pos0 + k - k0``; ``ideal``: reads the true rate.
    """

    par: FloatArray
    scale: FloatArray
    bias: FloatArray
    drift: FloatArray
    buf: FloatArray
    pos0: int
    ideal: bool


class EncoderArrays(NamedTuple):
    """The encoder model and its noise block of this range.

    ``offset`` (2,) [rad]; ``lsb``, ``sigma``: LSB and white-noise sigma [rad]; ``buf``
    (N, Be, 2): noise block, the ``j``-th sample of the range uses index ``pos0 + j``
    (read only if ``sigma > 0`` and not ``ideal``); ``last`` (N, 2): last reading (the
    reset sample at ``k = 0``), updated.
    """

    offset: FloatArray
    lsb: float
    sigma: float
    buf: FloatArray
    pos0: int
    ideal: bool
    last: FloatArray


class Records(NamedTuple):
    """What the loop records, written at step ``k``.

    ``q``, ``qd``, ``los``, ``los_d`` (N, T, 2): truth at ``t_k``; ``tm``, ``tf``, ``ti``
    (N, T, 2): period-mean motor, friction, imbalance torques over ``[t_k, t_{k+1})``
    [N m]; ``gyro`` (N, T, 3) [rad/s]; ``ctl`` (O_SIZE, N, T, 2): the control outputs
    (``T_c``, ``T_u``, the signals).
    """

    q: FloatArray
    qd: FloatArray
    los: FloatArray
    los_d: FloatArray
    tm: FloatArray
    tf: FloatArray
    ti: FloatArray
    gyro: FloatArray
    ctl: FloatArray


@_jit
def closed_loop_kernel(plant, base, ctl, gyro, enc, rec, decimation, lo, hi, k0, k1):  # type: ignore[no-untyped-def]
    """Steps ``k0 .. k1-1`` of members ``lo .. hi-1``; returns 0 or a ``STATUS_*`` code.

    Parameters
    ----------
    plant : PlantArrays
    base : BaseArrays
    ctl : ControlArrays
    gyro : GyroArrays
    enc : EncoderArrays
    rec : Records
    decimation, lo, hi, k0, k1 : int
        Control steps per encoder sample; member and step ranges.
    """
    ppar, pmem, pstate, truth, flags = plant
    bquat, bomega, bforce = base
    cpar, cstate, cout, step_dt, enc_mode, enc_dt, ref_angle, ref_rate, ref_accel = ctl
    gpar, gscale, gbias, gdrift, gbuf, gpos0, gideal = gyro
    eoffset, elsb, esigma, ebuf, epos0, eideal, enc_last = enc
    rec_q, rec_qd, rec_los, rec_los_d, rec_tm, rec_tf, rec_ti, rec_gyro, rec_ctl = rec
    shared = bquat.shape[1] == 1
    cst = _pk.step_constants(ppar)
    edraw = esigma > 0.0 and not eideal
    n_out = cout.shape[0]
    e_aux = np.empty(max(k1 - k0, 0))  # the same for every member: once per step
    for k in range(k0, k1):
        e_aux[k - k0] = _ck.aux_decay(cpar, step_dt[k])
    for i in range(lo, hi):
        b = 0 if shared else i
        gp = gpos0
        ep = epos0
        for k in range(k0, k1):
            # 1. gyro at t_k (and the encoder on its steps)
            w0 = truth[i, _pk.O_WP]
            w1 = truth[i, _pk.O_WP + 1]
            w2 = truth[i, _pk.O_WP + 2]
            if not (math.isfinite(w0) and math.isfinite(w1) and math.isfinite(w2)):
                return STATUS_BAD_GYRO
            for j in range(3):  # (a loop index: one compiled gyro_axis, not one per literal)
                w = truth[i, _pk.O_WP + j]
                if not gideal:
                    w = gyro_axis(w, i, j, gbuf, gp, gscale, gbias, gdrift, gpar)
                rec_gyro[i, k, j] = w
            if not gideal:
                gp += 1
            y0 = rec_gyro[i, k, 0]
            y1 = rec_gyro[i, k, 1]
            y2 = rec_gyro[i, k, 2]
            if k > 0 and k % decimation == 0:
                q0 = truth[i, _pk.O_Q]
                q1 = truth[i, _pk.O_Q + 1]
                if not (math.isfinite(q0) and math.isfinite(q1)):
                    return STATUS_BAD_ENCODER
                if eideal:
                    enc_last[i, 0] = q0
                    enc_last[i, 1] = q1
                else:
                    e0 = q0 + eoffset[0]
                    e1 = q1 + eoffset[1]
                    if edraw:
                        e0 = e0 + esigma * ebuf[i, ep, 0]
                        e1 = e1 + esigma * ebuf[i, ep, 1]
                        ep += 1
                    enc_last[i, 0] = np.rint(e0 / elsb) * elsb
                    enc_last[i, 1] = np.rint(e1 / elsb) * elsb
            # 2. control step
            dt = step_dt[k]
            tc0, tc1 = _ck.control_member(
                cpar, cstate, i, y0, y1, y2, enc_last[i, 0], enc_last[i, 1],
                ref_angle[k, 0], ref_angle[k, 1], ref_rate[k, 0], ref_rate[k, 1],
                ref_accel[k, 0], ref_accel[k, 1], cout, dt, enc_mode[k], enc_dt[k],
                e_aux[k - k0],
            )  # fmt: skip
            if not (math.isfinite(tc0) and math.isfinite(tc1)):
                return STATUS_BAD_TORQUE
            _ck.after_member(cpar, cstate, cout, i)
            for f in range(n_out):
                rec_ctl[f, i, k, 0] = cout[f, i, 0]
                rec_ctl[f, i, k, 1] = cout[f, i, 1]
            for j in range(2):
                rec_q[i, k, j] = truth[i, _pk.O_Q + j]
                rec_qd[i, k, j] = truth[i, _pk.O_QD + j]
                rec_los[i, k, j] = truth[i, _pk.O_LOS + j]
                rec_los_d[i, k, j] = truth[i, _pk.O_LOS_D + j]
            # 3. plant over [t_k, t_k+1)
            _pk.step_member(
                ppar, pmem, pstate, i, cst, cout[_cl.O_TU, i, 0], cout[_cl.O_TU, i, 1],
                bomega[k, b, 0], bomega[k, b, 1], bomega[k, b, 2],
                bomega[k + 1, b, 0], bomega[k + 1, b, 1], bomega[k + 1, b, 2],
                bforce[k, b, 0], bforce[k, b, 1], bforce[k, b, 2], truth, flags,
            )  # fmt: skip
            _pk.truth_member(
                pstate, i, bquat[k + 1, b, 0], bquat[k + 1, b, 1], bquat[k + 1, b, 2],
                bquat[k + 1, b, 3], bomega[k + 1, b, 0], bomega[k + 1, b, 1],
                bomega[k + 1, b, 2], truth,
            )  # fmt: skip
            for j in range(2):
                rec_tm[i, k, j] = truth[i, _pk.O_TM + j]
                rec_tf[i, k, j] = truth[i, _pk.O_TF + j]
                rec_ti[i, k, j] = truth[i, _pk.O_TI + j]
    return 0
