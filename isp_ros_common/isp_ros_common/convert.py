"""Layouts and time conventions of the ISP topics, between isp_core (numpy, N = 1) and ROS.

Time: sample ``k`` of a run is stamped ``k * dt_ns`` nanoseconds (``dt_ns`` the
control period in integer ns), so every node recovers ``k`` exactly from a stamp
(:func:`step_of`) and computes its float time as ``k * dt_s``, bit-identical to the
offline loop. The bytes of the per-step messages are written and read by
:mod:`isp_ros_common.wire`; the helpers here work on its decoded data and on message
objects alike.

Layouts of the Float64MultiArray topics are fixed here and documented in
``docs/INTERFACES.md``: a block of ``n`` consecutive samples, ``layout.dim =
[sample (n), quantity (Q), axis (A)]`` with ``dim[1].label`` listing the quantity
names; ``data[0:n]`` are the sample times [s] (``layout.data_offset = n``), then the
row-major ``(sample, quantity, axis)`` values, axis ``[elevation, azimuth]``. The
reference is a JointTrajectory of ``n`` points, point ``i`` at header stamp +
``time_from_start``. Blocks of ``ros.block_steps`` samples cut the per-message cost
of the analysis and feed-forward topics (docs/INTERFACES.md "Blocks"). Readers also
take the single-sample layout without the sample dimension (older bags).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from isp_core.layout import SAMPLE_LABEL, multiarray_samples
from numpy.typing import NDArray

__all__ = [
    "SAMPLE_LABEL",
    "SIGNALS_LAYOUT",
    "TRUTH_LAYOUT",
    "ReferenceSampleT",
    "dt_ns_of",
    "joint_vector",
    "multiarray_samples",
    "ns_of",
    "reference_samples",
    "step_of",
]

FloatArray = NDArray[np.float64]

#: Quantities of the ground-truth topic, each a 2-vector [elevation, azimuth].
TRUTH_LAYOUT: tuple[str, ...] = (
    "los_rad",
    "los_rate_rad_s",
    "joint_position_rad",
    "joint_velocity_rad_s",
    "torque_applied_nm",
    "torque_friction_nm",
    # appended (docs/INTERFACES.md): mechanical stops
    "at_stop",
    "travel_min_rad",
    "travel_max_rad",
)

#: Quantities of the controller-signal topic, each a 2-vector [elevation, azimuth].
SIGNALS_LAYOUT: tuple[str, ...] = (
    "s",
    "zeta",
    "nn_weight_norm",
    "torque_cmd_nm",
    "torque_sat_nm",
    "z1",
    "z2",
    "eps_hat",
    "disturbance_est",
    "los_est_rad",
    # appended (docs/INTERFACES.md): isp_core.safety.SafetyState code, -1 without supervisor
    "safety_state",
)


def dt_ns_of(rate_hz: float) -> int:
    """Control period in integer nanoseconds; ValueError unless it is exact to 1 ns."""
    dt_ns = round(1e9 / rate_hz)
    if dt_ns <= 0 or abs(dt_ns - 1e9 / rate_hz) > 1e-6:
        raise ValueError(f"control rate {rate_hz} Hz has no integer-nanosecond period")
    return int(dt_ns)


def ns_of(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (or Duration)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def step_of(stamp: Any, dt_ns: int) -> int:
    """Sample index ``k`` of a stamp; ValueError if it is not on the sample grid."""
    t_ns = ns_of(stamp)
    k, rem = divmod(t_ns, dt_ns)
    if rem:
        raise ValueError(f"stamp {t_ns} ns is not a multiple of the period {dt_ns} ns")
    return k


def joint_vector(msg: Any, field: str, names: Sequence[str]) -> FloatArray | None:
    """``msg.<field>`` as a (1, 2) array in ``names`` order, or None if unusable.

    None when the field has the wrong length, the names do not match (an empty
    ``name`` list means axis order), or a value is not finite.
    """
    values = getattr(msg, field)
    if len(values) != len(names):
        return None
    if not msg.name or tuple(msg.name) == tuple(names):
        # the usual case, on the control step's path: no reordering
        if not all(math.isfinite(v) for v in values):
            return None
        return np.array(values, dtype=np.float64).reshape(1, len(names))
    if sorted(msg.name) != sorted(names) or len(msg.name) != len(names):
        return None
    order = [list(msg.name).index(n) for n in names]
    arr = np.asarray([values[i] for i in order], dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        return None
    return arr.reshape(1, len(names))


#: One reference sample: (stamp [ns], angle, rate, accel), each (1, n_joints).
ReferenceSampleT = tuple[int, FloatArray, FloatArray, FloatArray]


def reference_samples(
    stamp_ns: int, joint_names: Sequence[str], points: Sequence[Any], names: Sequence[str]
) -> list[ReferenceSampleT] | None:
    """Samples of a reference message, or None if malformed or not finite.

    ``points``: objects with ``positions``, ``velocities``, ``accelerations`` and
    ``time_from_start`` (a Duration), or :class:`isp_ros_common.wire.TrajectoryPointData`.
    """
    if not points or list(joint_names) != list(names):
        return None
    n = len(names)
    out: list[ReferenceSampleT] = []
    for p in points:
        if len(p.positions) != n or len(p.velocities) != n or len(p.accelerations) != n:
            return None
        vals = np.array((p.positions, p.velocities, p.accelerations), dtype=np.float64)
        if not np.isfinite(vals).all():
            return None
        dt = getattr(p, "time_from_start_ns", None)
        if dt is None:
            dt = ns_of(p.time_from_start)
        out.append((stamp_ns + dt, vals[0:1], vals[1:2], vals[2:3]))
    return out
