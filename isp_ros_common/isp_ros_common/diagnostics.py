"""A small /diagnostics publisher (diagnostic_msgs/DiagnosticArray at ~1 Hz, wall time).

Each node owns one :class:`DiagnosticsReporter`; it calls ``status`` (a callable
returning level, message and key/value pairs) on a steady-clock timer, so the
status keeps coming at the same pace whatever the sim time does.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from isp_ros_common.qos import diagnostics_qos
from isp_ros_common.topics import DIAGNOSTICS

__all__ = ["ERROR", "OK", "STALE", "WARN", "DiagnosticsReporter", "LatencyStats", "RateMeter"]

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

Status = tuple[bytes, str, Sequence[tuple[str, object]]]


@dataclass
class RateMeter:
    """Counts events and turns them into a rate over the last report window."""

    count: int = 0
    _last_count: int = 0
    _last_wall: float = field(default_factory=time.monotonic)

    def tick(self, n: int = 1) -> None:
        self.count += n

    def rate_hz(self) -> float:
        """Events per wall second since the previous call."""
        now = time.monotonic()
        dt = now - self._last_wall
        rate = (self.count - self._last_count) / dt if dt > 0 else 0.0
        self._last_count, self._last_wall = self.count, now
        return rate


@dataclass
class LatencyStats:
    """Running latency figures [s] over the report window, plus totals."""

    window: list[float] = field(default_factory=list)
    total: int = 0
    worst_s: float = 0.0
    everything: list[float] = field(default_factory=list)

    def add(self, latency_s: float) -> None:
        self.window.append(latency_s)
        self.everything.append(latency_s)
        self.total += 1
        self.worst_s = max(self.worst_s, latency_s)

    def run_quantiles(self) -> tuple[float, float]:
        """(median, 99th percentile) [s] over the whole run so far."""
        if not self.everything:
            return (float("nan"), float("nan"))
        data = sorted(self.everything)
        return (data[len(data) // 2], data[min(len(data) - 1, (99 * len(data)) // 100)])

    def summary(self) -> tuple[float, float]:
        """(median, max) of the window in seconds, then clears the window."""
        if not self.window:
            return (float("nan"), float("nan"))
        data = sorted(self.window)
        self.window.clear()
        return (data[len(data) // 2], data[-1])


class DiagnosticsReporter:
    """Publishes one DiagnosticStatus for the node on ``/diagnostics``.

    Parameters
    ----------
    node : rclpy.node.Node
        The owning node.
    period_s : float
        Report period [s] on the steady clock.
    status : callable
        Returns ``(level, message, [(key, value), ...])``.
    hardware_id : str
        Shown as ``hardware_id`` (the emulated device).
    """

    def __init__(
        self,
        node: Node,
        period_s: float,
        status: Callable[[], Status],
        hardware_id: str = "isp_emulation",
    ) -> None:
        self._node = node
        self._status = status
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, diagnostics_qos())
        self._name = f"{node.get_name()}: {node.get_fully_qualified_name()}"
        self._hardware_id = hardware_id
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = node.create_timer(period_s, self.publish, clock=self._steady)

    def publish(self) -> None:
        level, message, values = self._status()
        status = DiagnosticStatus()
        status.level = level if isinstance(level, bytes) else bytes([int(level)])
        status.name = self._name
        status.message = message
        status.hardware_id = self._hardware_id
        status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values]
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)
