"""Shared skeleton of the three ISP nodes: parameters, timing, waiting for peers.

A node built on :class:`IspNode` declares its parameters from specs (values from
the default files, overridden by ``--params-file``), knows the control period and
the run length, reports on ``/diagnostics``, and has a ``tick(now)`` hook that
:func:`isp_ros_common.spin.run_node` calls between events.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.time import Time as RclTime
from rclpy.time_source import CLOCK_TOPIC, TimeSource

from isp_core.config import ConfigError, ParamSpec
from isp_ros_common import topics
from isp_ros_common.convert import dt_ns_of
from isp_ros_common.diagnostics import DiagnosticsReporter, Status
from isp_ros_common.params import ROS_SPECS, collect_specs, declare_node_params, strip_ros
from isp_ros_common.rt import FreezePhases, set_fifo_priority, support_priority
from isp_ros_common.spin import PeerLostError
from isp_ros_common.topics import DEFAULT_NAMESPACE

__all__ = ["OWN_STALL_S", "TIMING_SPECS", "UNMATCHED_GRACE_S", "IspNode"]

#: Shared timing / scenario parameters every node needs (values in gimbal.yaml and
#: scenario.yaml, section /**). Core modules may declare the same names; identical
#: declarations merge.
TIMING_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "timing.control_rate_hz",
        "double",
        "control (gyro) rate [Hz]",
        min_value=1.0,
        max_value=100000.0,
        read_only=True,
    ),
    ParamSpec(
        "timing.encoder_rate_hz",
        "double",
        "encoder rate [Hz]; control_rate_hz / encoder_rate_hz must be an integer",
        min_value=1.0,
        max_value=100000.0,
        read_only=True,
    ),
    ParamSpec(
        "scenario.duration_s",
        "double",
        "simulated duration of a run [s]",
        min_value=0.0,
        read_only=True,
    ),
)


#: Longest a node waits for a known reader of its topic to match its writer [s].
UNMATCHED_GRACE_S = 5.0


#: Shortest interval between two lines of one :meth:`IspNode.log_throttled` key [s].
THROTTLE_S = 1.0

#: Longest gap between two turns of a node's loop that still counts against its peers
#: [s]. The loop turns at least every 50 ms; a longer gap is the node's own stall
#: (starved of the cores, the machine frozen), in which it could not take what the
#: peers sent.
OWN_STALL_S = 0.5


class IspNode(Node):
    """Base of the ISP nodes.

    Parameters
    ----------
    name : str
        Node name (also the params-file section).
    specs : sequence of ParamSpec
        Specs of the node's consumers; :data:`ROS_SPECS` and :data:`TIMING_SPECS`
        are added.
    """

    #: False for a node off the control step's path: it runs at
    #: :func:`isp_ros_common.rt.support_priority` of ``ros.realtime_priority``.
    on_control_path = True

    def __init__(self, name: str, specs: Sequence[ParamSpec]) -> None:
        super().__init__(name, namespace=DEFAULT_NAMESPACE or None)
        self.specs = collect_specs(ROS_SPECS, TIMING_SPECS, specs)
        self.flat: dict[str, Any] = declare_node_params(self, self.specs)
        #: Parameters for the core consumers (``ros.*`` removed).
        self.core_flat = strip_ros(self.flat)
        rate = float(self.flat["timing.control_rate_hz"])
        ratio = rate / float(self.flat["timing.encoder_rate_hz"])
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"timing: control_rate_hz / encoder_rate_hz = {ratio} must be a positive integer"
            )
        self.encoder_every = round(ratio)
        self.dt_s = 1.0 / rate
        try:
            self.dt_ns = dt_ns_of(rate)
        except ValueError as exc:
            raise ConfigError(f"timing.control_rate_hz: {exc}") from exc
        # the offline loop's formula (isp_core.simulation): same step count for any duration
        self.n_steps = round(float(self.flat["scenario.duration_s"]) / self.dt_s)
        self.lockstep = self.flat["ros.time_mode"] == "lockstep"
        self.peer_timeout_s = float(self.flat["ros.peer_timeout_s"])
        self.window = int(self.flat["ros.lockstep_window_steps"])
        self.sensor_depth = int(self.flat["ros.qos.sensor_depth"])
        self.stream_depth = int(self.flat["ros.qos.stream_depth"])
        self.record_depth = int(self.flat["ros.qos.record_depth"])
        self.clock_every = int(self.flat["ros.clock_every_steps"])
        if self.clock_every >= self.window:
            raise ConfigError(
                f"ros.clock_every_steps ({self.clock_every}) must be below "
                f"ros.lockstep_window_steps ({self.window}): the swing table paces on /clock"
            )
        #: Samples per message on truth, controller signals and reference.
        self.block = int(self.flat["ros.block_steps"])
        if self.block + self.clock_every > self.window:
            # the reference block of sample k must leave the swing table, which publishes
            # whole blocks up to the last /clock + window, before the controller needs it
            raise ConfigError(
                f"ros.block_steps ({self.block}) + ros.clock_every_steps ({self.clock_every}) "
                f"must not exceed ros.lockstep_window_steps ({self.window})"
            )
        if self.stream_depth < self.window + 2:
            raise ConfigError(
                f"ros.qos.stream_depth ({self.stream_depth}) must be at least "
                f"ros.lockstep_window_steps + 2 ({self.window + 2})"
            )
        self.wait_for_recorder = bool(self.flat["ros.wait_for_recorder"])
        #: What scheduling is in effect (for /diagnostics, key ``scheduling``).
        prio = int(self.flat["ros.realtime_priority"])
        if not self.on_control_path:
            prio = support_priority(prio)
        n_threads, self.scheduling = set_fifo_priority(prio)
        log = self.get_logger()
        if prio > 0 and not self.scheduling.startswith("SCHED_FIFO"):
            log.warning(
                f"real-time scheduling: {self.scheduling}; real time may lose periods, "
                "lock-step runs slower"
            )
        elif prio > 0:
            log.info(f"real-time scheduling: {self.scheduling} ({n_threads} threads)")
        #: Set to an int to make run_node exit with that code.
        self.exit_code: int | None = None
        self._waiting_logged: set[str] = set()
        self._throttled_logged: dict[str, float] = {}  # log_throttled: key -> last
        self._unmatched_since: dict[str, float] = {}
        self._last_progress = time.monotonic()
        self._last_loop_s: float | None = None
        self._freezes = FreezePhases()
        #: Own stalls excluded from the peer timeout: count and seconds (note_loop).
        self.own_stalls = 0
        self.own_stall_s = 0.0
        self.diagnostics: DiagnosticsReporter | None = None

    def drive_own_clock(self) -> bool:
        """Drop rclpy's /clock subscription; the node sets its ROS time itself.

        With ``use_sim_time`` the node's TimeSource takes every /clock message in a
        subscription of its own. A node that publishes /clock (the plant) or
        subscribes to it anyway (the swing table) saves that take by calling
        :meth:`set_sim_time_ns` with the time it already knows. Public rclpy calls
        only: the one subscription on /clock whose callback is a TimeSource's is
        destroyed (``Node.destroy_subscription``; should ``use_sim_time`` be switched
        off later, the TimeSource's own destroy of it is then a no-op, and switched on
        again it subscribes anew). Returns False (nothing changed) without sim time or
        when no such subscription is found.
        """
        if self.get_parameter("use_sim_time").value is not True:
            return False
        theirs = [
            sub
            for sub in self.subscriptions
            if sub.topic_name == CLOCK_TOPIC
            and isinstance(getattr(sub.callback, "__self__", None), TimeSource)
        ]
        if len(theirs) != 1:
            return False
        return bool(self.destroy_subscription(theirs[0]))

    def set_sim_time_ns(self, t_ns: int) -> None:
        """Set the node's ROS (sim) time, as rclpy's /clock callback would."""
        self.get_clock().set_ros_time_override(
            RclTime(nanoseconds=int(t_ns), clock_type=ClockType.ROS_TIME)
        )

    def start_diagnostics(self) -> None:
        """Begin the ~1 Hz /diagnostics report (call at the end of __init__)."""

        def status() -> Status:
            level, message, values = self.status()
            own = f"{self.own_stalls} ({self.own_stall_s:.2f} s)"
            phase = self._freezes.phase_s
            throttled = "not seen" if phase is None else f"suspected (freezes end at {phase:.3f} s)"
            return (
                level,
                message,
                [
                    *values,
                    ("scheduling", self.scheduling),
                    ("own_stalls", own),
                    ("rt_throttling", throttled),
                ],
            )

        self.diagnostics = DiagnosticsReporter(
            self, float(self.flat["ros.diagnostics_period_s"]), status
        )

    def status(self) -> Status:  # overridden by each node
        return (b"\x00", "running", [])

    def recorder_ready(self) -> bool:
        """True unless ``ros.wait_for_recorder`` and no recorder announced itself yet."""
        if not self.wait_for_recorder:
            return True
        return self.count_publishers(self.resolve_topic_name(topics.RECORDER_READY)) > 0

    def readers_matched(self, pub: Any, at_least: int = 1) -> bool:
        """True once ``pub`` matched ``at_least`` readers and every reader the graph knows.

        Discovery is not atomic: a recorder may already see our writer (and announce
        itself ready) while our writer has not matched its reader yet; what we publish
        then never reaches it. Waiting for every known reader closes that gap. A reader
        that stays unmatched for :data:`UNMATCHED_GRACE_S` (incompatible QoS) is given
        up on with a warning, so it cannot stall the run.
        """
        matched = int(pub.get_subscription_count())
        if matched < at_least:
            return False
        known = int(self.count_subscribers(pub.topic_name))
        if matched >= known:
            self._unmatched_since.pop(pub.topic_name, None)
            return True
        now = time.monotonic()
        first = self._unmatched_since.setdefault(pub.topic_name, now)
        if now - first < UNMATCHED_GRACE_S:
            return False
        self.wait_note(
            "unmatched:" + pub.topic_name,
            f"{known - matched} known reader(s) of {pub.topic_name} did not match within "
            f"{UNMATCHED_GRACE_S:g} s (incompatible QoS?): going on without them",
        )
        return True

    def t_ns(self, k: int) -> int:
        """Stamp of sample ``k`` [ns]."""
        return k * self.dt_ns

    def t_s(self, k: int) -> float:
        """Time of sample ``k`` [s], computed exactly as the offline loop does."""
        return k * self.dt_s

    def wait_note(self, key: str, text: str) -> None:
        """Log ``text`` once per ``key`` (waiting for peers is not an error)."""
        if key not in self._waiting_logged:
            self._waiting_logged.add(key)
            self.get_logger().info(text)

    def log_throttled(self, key: str, text: str, level: str = "warning") -> None:
        """Log ``text`` at most once every THROTTLE_S per ``key`` (``level``: warning, error).

        rclpy's own ``throttle_duration_sec`` inspects the caller's frame on every call,
        logged or not: about 0.4 ms here, most of a period in a flood of bad input.
        """
        now = time.monotonic()
        if now - self._throttled_logged.get(key, -math.inf) >= THROTTLE_S:
            self._throttled_logged[key] = now
            getattr(self.get_logger(), level)(text)

    def progressed(self) -> None:
        """Mark that the run moved on (resets the peer timeout)."""
        self._last_progress = time.monotonic()

    def note_loop(self, now_s: float) -> None:
        """Called by :func:`isp_ros_common.spin.run_node` before every ``tick``.

        A gap beyond :data:`OWN_STALL_S` since the previous call is the node's own stall
        (what its peers sent meanwhile may still be queued): it does not count against
        ``ros.peer_timeout_s`` (added to the last progress) and is said once a second.
        """
        last, self._last_loop_s = self._last_loop_s, now_s
        if last is None or now_s - last <= OWN_STALL_S:
            return
        gap = now_s - last
        self.own_stalls += 1
        self.own_stall_s += gap
        self._last_progress = min(self._last_progress + gap, now_s)
        self.log_throttled(
            "own_stall",
            f"this node did not run for {gap:.2f} s (starved of the CPU, or the machine "
            f"froze): not counted against ros.peer_timeout_s ({self.own_stalls} such "
            f"stalls, {self.own_stall_s:.2f} s so far)",
        )

    def note_freeze(self, freeze_s: float, wall_s: float | None = None) -> None:
        """A real-time delay of ``freeze_s`` [s] that ends now (a plant overrun, a late
        sample; ``wall_s``: the wall-clock time, ``time.time()`` when omitted). Once such
        freezes end at one phase of the wall-clock second, says once that this looks like
        real-time throttling (:class:`isp_ros_common.rt.FreezePhases`).
        """
        if self._freezes.add(time.time() if wall_s is None else wall_s, freeze_s):
            self.get_logger().warning(self._freezes.explain())

    def check_peer(self, now_s: float, waiting_for: str) -> None:
        """Raise PeerLostError if nothing progressed for ``ros.peer_timeout_s``.

        Only the time the node itself ran counts (:meth:`note_loop`).
        """
        if now_s - self._last_progress > self.peer_timeout_s:
            raise PeerLostError(
                f"{self.get_name()}: {waiting_for} did not arrive within "
                f"ros.peer_timeout_s = {self.peer_timeout_s:g} s; the peer publishing it "
                "stopped or vanished"
            )

    def tick(self, now_s: float) -> float:  # overridden
        """Periodic work between events at monotonic time ``now_s`` [s].

        Peer timeouts, start gating, real-time periods: whatever the node does besides
        answering messages. Returns how long [s] the loop may wait for events before
        calling it again (:func:`isp_ros_common.spin.run_node`).
        """
        return 0.05
