"""Pure evaluation of the conformance items from what the checker recorded (no rclpy).

The checker node (:mod:`isp_conformance.checker`) records every message it received
with its wall (monotonic) receive time and every command it sent; the functions
here turn those records into :class:`ItemResult` rows. Keeping them free of ROS
makes the verdicts reproducible from a JSON dump.

Conventions: ``k`` is the sample index of a stamp (``stamp_ns // dt_ns``), times are
seconds on the checker's monotonic clock, torques [N m] in axis order
``[elevation, azimuth]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Feedback",
    "ItemResult",
    "Limits",
    "Phase",
    "format_table",
    "latency_item",
    "rate_item",
    "stamps_item",
    "window_errors",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Limits:
    """What the device must meet, and how the checker drives it.

    The contract values (rates, torque limit, watchdog) default to ``config/*.yaml``
    (see :func:`isp_conformance.checker.contract_defaults`); the tolerances are the
    checker's own, with defaults meant for real hardware.

    Attributes
    ----------
    gyro_rate_hz, encoder_rate_hz : float
        Nominal rates [Hz] (``timing.control_rate_hz``, ``timing.encoder_rate_hz``).
    rate_tolerance : float
        Allowed relative deviation of a measured rate [-] (0.05 = 5 %).
    stamp_latency_ms : float
        Bound on the 99th percentile of (receive - stamp) above its minimum [ms]:
        stamps must keep pace with the receive clock (jitter + drift).
    torque_limit_nm : float
        Drive torque limit [N m] (``motor.torque_limit_nm``).
    torque_tolerance_nm : float
        Allowed |applied - expected| [N m].
    test_torque_nm : float
        Magnitude of the small torques the checker commands for several seconds [N m].
        Precondition: below the breakaway (static) friction torque of both axes, mass
        imbalance included, so that the gimbal stays still; ``max_motion_rad`` guards it.
    max_motion_rad : float
        Motion guard: if an encoder moves more than this [rad] while the test torque
        is commanded, the checker commands zero and ends the sequence.
    over_limit_factor : float
        The limit item commands ``factor * torque_limit_nm`` [-].
    pulse_ms : float
        Length of each of the eight limit pulses (+, -, -, +, then the mirror) [ms],
        counted in commands (``pulse_samples``), so that their commanded impulse sums
        to zero.
    pulse_return_rad : float
        After the pulses and a rest the encoders must be within this [rad] of where
        they were before them (``limit.returns``).
    watchdog_ms : float
        Device watchdog [ms] (``ros.watchdog_ms``).
    watchdog_tolerance_ms : float
        Extra time allowed on top of the watchdog (transport of the feedback) [ms].
    resume_ms : float
        Bound from the first resumed command to feedback showing it [ms].
    settle_steps : int
        Samples skipped at the start of each commanded window (command transport).
    settle_ms : float
        Also skipped: feedback received less than this after the window's first
        command [ms] (a device that stalls and skips samples shows an old command
        on a new stamp).
    measure_s : float
        Length of the zero-torque window that measures rates and stamps [s].
    window_s : float
        Length of each commanded torque window [s].
    diagnostics_timeout_s : float
        Longest wait for a /diagnostics report after an event [s].
    start_timeout_s : float
        Longest wait for the device's first gyro sample [s].
    """

    gyro_rate_hz: float
    encoder_rate_hz: float
    torque_limit_nm: float
    watchdog_ms: float
    rate_tolerance: float = 0.05
    stamp_latency_ms: float = 5.0
    torque_tolerance_nm: float = 0.01
    test_torque_nm: float = 0.05
    max_motion_rad: float = 0.05
    over_limit_factor: float = 1.5
    pulse_ms: float = 50.0
    pulse_return_rad: float = 0.05
    watchdog_tolerance_ms: float = 5.0
    resume_ms: float = 10.0
    settle_steps: int = 10
    settle_ms: float = 5.0
    measure_s: float = 2.0
    window_s: float = 0.1
    diagnostics_timeout_s: float = 3.0
    start_timeout_s: float = 30.0

    def __post_init__(self) -> None:
        for name in ("gyro_rate_hz", "encoder_rate_hz", "torque_limit_nm", "watchdog_ms"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not 0 < self.test_torque_nm < self.torque_limit_nm:
            raise ValueError(
                f"test_torque_nm ({self.test_torque_nm}) must be in (0, torque_limit_nm "
                f"= {self.torque_limit_nm})"
            )
        if self.over_limit_factor <= 1.0:
            raise ValueError(f"over_limit_factor must exceed 1, got {self.over_limit_factor}")
        ratio = self.gyro_rate_hz / self.encoder_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"gyro_rate_hz / encoder_rate_hz = {ratio} must be an integer")
        if self.settle_steps < 0 or self.settle_ms < 0:
            raise ValueError("settle_steps and settle_ms must be >= 0")
        if self.measure_s <= 0 or self.window_s <= 0:
            raise ValueError("measure_s and window_s must be > 0")
        for name in ("pulse_ms", "pulse_return_rad", "max_motion_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")

    @property
    def dt_ns(self) -> int:
        """Sample period [ns]."""
        return round(1e9 / self.gyro_rate_hz)

    @property
    def pulse_samples(self) -> int:
        """Commands per limit pulse (``pulse_ms`` at the gyro rate, at least 1)."""
        return max(1, round(self.pulse_ms * 1e-3 * self.gyro_rate_hz))

    @property
    def encoder_every(self) -> int:
        """Gyro samples per encoder sample."""
        return round(self.gyro_rate_hz / self.encoder_rate_hz)


@dataclass(frozen=True)
class ItemResult:
    """One row of the report."""

    item: str
    passed: bool
    measured: str
    limit: str
    detail: str = ""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Phase:
    """One commanded window: what the checker sent for samples ``first_k .. last_k``.

    ``kind`` is ``"torque"`` (a valid command of ``torque_nm``), ``"nan"``, ``"inf"``,
    ``"size"`` (refusable commands), or ``"stop"`` (nothing sent).
    """

    name: str
    kind: str
    torque_nm: tuple[float, float]
    start_wall: float = math.nan
    end_wall: float = math.nan
    first_k: int = -1
    last_k: int = -1
    sent: int = 0
    first_pub_wall: float = math.nan
    last_pub_wall: float = math.nan


@dataclass
class Feedback:
    """Applied-torque feedback samples: receive time, sample index, (2,) torque."""

    recv: list[float] = field(default_factory=list)
    k: list[int] = field(default_factory=list)
    torque: list[tuple[float, float]] = field(default_factory=list)

    def arrays(self) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
        return (
            np.asarray(self.recv, dtype=np.float64),
            np.asarray(self.k, dtype=np.int64),
            np.asarray(self.torque, dtype=np.float64).reshape(-1, 2),
        )


def rate_item(
    name: str, recv: Sequence[float], stamps_ns: Sequence[int], nominal_hz: float, tol: float
) -> ItemResult:
    """Sample rate over the stamps (``(n - 1) / stamp span``) within ``tol`` of nominal.

    Judged on the device's stamps, not on the receive times: the checker's own executor
    takes one topic's backlog in bursts when it is descheduled (a 125 Hz encoder once
    measured 473 Hz over receive times on a loaded machine). Missing samples lower the
    stamp rate; a device that keeps the rate in its stamps but falls behind the wall
    clock shows in ``*.stamp_latency``. The receive-time rate is reported alongside.
    """
    limit = f"{nominal_hz:g} Hz +-{tol * 100:g}%"
    if len(stamps_ns) < 3:
        return ItemResult(name, False, f"{len(stamps_ns)} samples", limit, "too few samples")
    span_s = (max(stamps_ns) - min(stamps_ns)) * 1e-9
    rate = (len(stamps_ns) - 1) / span_s if span_s > 0 else math.inf
    recv_span = recv[-1] - recv[0]
    recv_rate = (len(recv) - 1) / recv_span if recv_span > 0 else math.inf
    ok = abs(rate - nominal_hz) <= tol * nominal_hz
    return ItemResult(
        name, ok, f"{rate:.1f} Hz", limit, f"over receive times {recv_rate:.1f} Hz (not judged)"
    )


def stamps_item(name: str, stamps_ns: Sequence[int], dt_ns: int, every: int) -> ItemResult:
    """Stamps strictly increasing, on the ``dt_ns`` grid, and at ``k % every == 0``.

    Measured: the samples with at least one violation, of all samples (a sample off
    the grid and off the encoder step counts once).
    """
    s = np.asarray(stamps_ns, dtype=np.int64)
    if s.size < 2:
        return ItemResult(name, False, f"{s.size} samples", "monotonic, on grid", "too few")
    back = np.concatenate(([False], np.diff(s) <= 0))
    off_grid = s % dt_ns != 0
    off_step = (s // dt_ns) % every != 0 if every > 1 else np.zeros(s.size, dtype=bool)
    bad = int(np.count_nonzero(back | off_grid | off_step))
    detail = f"not increasing {int(back.sum())}, off the {dt_ns} ns grid {int(off_grid.sum())}"
    if every > 1:
        detail += f", not at k % {every} == 0: {int(off_step.sum())}"
    if off_grid.any():
        first = int(s[np.argmax(off_grid)])
        detail += (
            f"; stamps are off the sample grid (e.g. {first * 1e-9:.9f} s): stamp sample k "
            f"as k * {dt_ns} ns from the device's start, not from the wall clock"
        )
    limit = "0 violations" if every == 1 else f"0 violations (k % {every} == 0)"
    return ItemResult(name, bad == 0, f"{bad} of {s.size} samples", limit, detail)


def latency_item(
    name: str, recv: Sequence[float], stamps_ns: Sequence[int], limit_ms: float
) -> ItemResult:
    """99th percentile of ``(recv - stamp) - min(recv - stamp)`` [ms] within the limit.

    The stamp's epoch is the device's (the contract stamps sample k as ``k * dt``
    from the start of a run), so only the variation of the offset is meaningful:
    it grows with transport jitter and with any drift of the device's sample
    clock against the receiver's wall clock.
    """
    limit = f"<= {limit_ms:g} ms (p99)"
    if len(recv) < 3:
        return ItemResult(name, False, f"{len(recv)} samples", limit, "too few samples")
    off = np.asarray(recv, dtype=np.float64) - np.asarray(stamps_ns, dtype=np.float64) * 1e-9
    excess_ms = (off - off.min()) * 1e3
    p99 = float(np.percentile(excess_ms, 99))
    return ItemResult(
        name,
        p99 <= limit_ms,
        f"{p99:.2f} ms",
        limit,
        f"median {np.median(excess_ms):.2f} ms, max {excess_ms.max():.2f} ms",
    )


def window_errors(
    fb: Feedback, phase: Phase, settle_steps: int, settle_s: float = 0.0
) -> tuple[NDArray[np.int64], FloatArray]:
    """Feedback samples that answer the commands of ``phase``: (k, torque (M, 2)).

    Feedback stamped ``j`` carries the torque applied over ``[t_{j-1}, t_j)``, i.e. the
    answer to the command of sample ``j - 1``: the window is ``first_k + settle < j <=
    last_k + 1``, received at least ``settle_s`` after the window's first command.
    """
    recv, ks, torque = fb.arrays()
    if phase.first_k < 0 or ks.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    sel = (ks > phase.first_k + settle_steps) & (ks <= phase.last_k + 1)
    sel &= recv >= phase.first_pub_wall + settle_s
    return ks[sel], torque[sel]


def format_table(results: Sequence[ItemResult]) -> str:
    """Plain-text table: item, PASS/FAIL, measured, limit (and a detail column)."""
    head = ("item", "result", "measured", "limit", "detail")
    rows = [head] + [
        (r.item, "PASS" if r.passed else "FAIL", r.measured, r.limit, r.detail) for r in results
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = []
    for n, row in enumerate(rows):
        lines.append(
            "  ".join(c.ljust(w) for c, w in zip(row[:4], widths, strict=True)) + "  " + row[4]
        )
        if n == 0:
            lines.append("  ".join("-" * w for w in widths) + "  ------")
    return "\n".join(line.rstrip() for line in lines)
