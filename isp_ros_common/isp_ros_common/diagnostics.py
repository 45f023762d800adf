"""A small /diagnostics publisher (diagnostic_msgs/DiagnosticArray at ~1 Hz, wall time).

Each node owns one :class:`DiagnosticsReporter`; it calls ``status`` (a callable
returning level, message and key/value pairs) on a steady-clock timer, so the
status keeps coming at the same pace whatever the sim time does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from isp_ros_common.qos import diagnostics_qos
from isp_ros_common.topics import DIAGNOSTICS

__all__ = [
    "ERROR",
    "OK",
    "STALE",
    "WARN",
    "DiagnosticsReporter",
    "ExtraStatus",
    "LatencyStats",
    "RateMeter",
]

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

Status = tuple[bytes, str, Sequence[tuple[str, object]]]
#: An extra status entry: (task name, level, message, key/values); published as
#: ``"<node>: <task>"`` next to the node's own entry (diagnostic_updater's naming).
ExtraStatus = tuple[str, bytes, str, Sequence[tuple[str, object]]]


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


#: Run-long latency histogram: log-spaced bins from 1 us to 100 s, 2 % wide each.
_HIST_MIN_S = 1e-6
_HIST_RATIO = 1.02
_HIST_BINS = math.ceil(math.log(100.0 / _HIST_MIN_S) / math.log(_HIST_RATIO)) + 1


@dataclass
class LatencyStats:
    """Running latency figures [s] over the report window, plus run totals.

    The run quantiles come from a fixed log-spaced histogram (2 % bins), so memory
    stays constant however long a node runs (a soak run must not grow).
    """

    window: list[float] = field(default_factory=list)
    total: int = 0
    worst_s: float = 0.0
    histogram: list[int] = field(default_factory=lambda: [0] * _HIST_BINS)

    def add(self, latency_s: float) -> None:
        self.window.append(latency_s)
        self.total += 1
        self.worst_s = max(self.worst_s, latency_s)
        x = max(latency_s, _HIST_MIN_S)
        i = min(_HIST_BINS - 1, int(math.log(x / _HIST_MIN_S) / math.log(_HIST_RATIO)))
        self.histogram[i] += 1

    def run_quantiles(self) -> tuple[float, float]:
        """(median, 99th percentile) [s] over the whole run so far (to within 2 %)."""
        if not self.total:
            return (float("nan"), float("nan"))
        return (self._quantile(0.5), self._quantile(0.99))

    def _quantile(self, q: float) -> float:
        rank = q * (self.total - 1)
        seen = 0
        for i, count in enumerate(self.histogram):
            seen += count
            if seen > rank:
                # geometric centre of the bin, capped by the worst value seen
                return min(_HIST_MIN_S * _HIST_RATIO ** (i + 0.5), self.worst_s)
        return self.worst_s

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
        #: Optional callable returning extra entries (:data:`ExtraStatus`) per report.
        self.extra: Callable[[], Sequence[ExtraStatus]] | None = None

    def _entry(
        self, name: str, level: object, message: str, values: Sequence[tuple[str, object]]
    ) -> DiagnosticStatus:
        status = DiagnosticStatus()
        status.level = level if isinstance(level, bytes) else bytes([int(level)])  # type: ignore[call-overload]
        status.name = name
        status.message = message
        status.hardware_id = self._hardware_id
        status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values]
        return status

    def publish(self) -> None:
        level, message, values = self._status()
        entries = [self._entry(self._name, level, message, values)]
        if self.extra is not None:
            node_name = self._node.get_name()
            for task, lvl, msg_text, vals in self.extra():
                entries.append(self._entry(f"{node_name}: {task}", lvl, msg_text, vals))
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = entries
        self._pub.publish(msg)


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)
