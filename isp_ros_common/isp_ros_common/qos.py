"""QoS profiles of the ISP topics (documented per topic in docs/INTERFACES.md).

Every publisher is RELIABLE + VOLATILE, so any subscriber matches it (a best-effort
subscriber too). Every subscriber is RELIABLE + VOLATILE, so it matches a standard
reliable publisher (a real driver's, ``ros2 topic pub``'s); lock-step needs every
sample, hence reliable, and nothing is latched, hence volatile.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["clock_qos", "diagnostics_qos", "reliable_qos"]


def reliable_qos(depth: int) -> QoSProfile:
    """RELIABLE, VOLATILE, KEEP_LAST ``depth``: the profile of every data topic."""
    if depth < 1:
        raise ValueError(f"QoS depth must be >= 1, got {depth}")
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=int(depth),
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def clock_qos() -> QoSProfile:
    """/clock: RELIABLE depth 10 (rclpy's own time source subscribes best effort depth 1)."""
    return reliable_qos(10)


def diagnostics_qos() -> QoSProfile:
    """/diagnostics: RELIABLE depth 10, as diagnostic_updater publishes it."""
    return reliable_qos(10)
