"""isp_play: replay a rosbag2 MCAP bag with its original timing.

    isp_play BAG [--rate R] [--loop] [--topics T ...] [--remap FROM=TO ...]
             [--clock] [--wait-for-subscribers S] [--wait-for-publisher TOPIC ...]
             [--ros-args ...]

Publishes each recorded message (serialized CDR, as stored) at its log time scaled
by ``1 / rate`` from the start of the replay, with the publisher QoS the bag recorded
(reliability, durability, depth of the first offered profile; the history at least
``MIN_DEPTH`` deep: a replay faster than the recording must not drop a reliable
reader's samples that a short stall of that reader left unacknowledged). ``--topics`` replays a
subset, ``--remap`` renames topics (exact names, repeatable), ``--loop`` starts over
at the end, ``--clock`` publishes ``/clock`` with each message's log time (the bag's
own ``/clock`` is then not replayed). ``--wait-for-subscribers S`` holds the start
until every publisher has a subscriber or ``S`` seconds passed. ``--wait-for-publisher
TOPIC`` (repeatable) holds it until TOPIC has a publisher: a consumer that creates its
output once its inputs matched (the controller's ``/isp/torque_command``) thereby says
that its readers matched the player's writers on their side too, which a writer
cannot see (samples sent before are dropped by such a reader); without one within
``--wait-for-subscribers`` S seconds (30 if not given) the player exits 2. Exits 0 at
the end of a one-shot replay (once every reliable reader acknowledged the last
messages, or after ``ACK_TIMEOUT_S`` with a warning naming the topics: exiting at once
lost the last messages to a reader still behind), on SIGINT/SIGTERM, and 2 with one
line on stderr for a bad bag.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from isp_core.bag import BagError, BagReader, RawMessage

__all__ = ["ACK_TIMEOUT_S", "MIN_DEPTH", "main", "make_player_node", "parse_args"]

#: Writer history of every replayed topic, at least [messages].
MIN_DEPTH = 1000
#: At the end of a one-shot replay, how long the readers may take to acknowledge [s].
ACK_TIMEOUT_S = 5.0


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Options (ROS arguments already removed)."""
    ap = argparse.ArgumentParser(prog="isp_play", description="Replay a rosbag2 MCAP bag.")
    ap.add_argument("bag", type=Path)
    ap.add_argument("--rate", type=float, default=1.0, help="replay speed factor (> 0)")
    ap.add_argument("--loop", action="store_true", help="start over at the end")
    ap.add_argument("--topics", nargs="+", help="replay only these topics")
    ap.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="FROM=TO",
        help="rename a topic (FROM=TO: rcl would take FROM:=TO as a ROS remap rule)",
    )
    ap.add_argument("--clock", action="store_true", help="publish /clock from the log times")
    ap.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for a subscriber on every topic before starting",
    )
    ap.add_argument(
        "--wait-for-publisher",
        action="append",
        default=[],
        metavar="TOPIC",
        help="start only once TOPIC has a publisher, e.g. the consumer's output created "
        "once its inputs matched (repeatable; exit 2 after S seconds, default 30)",
    )
    opts = ap.parse_args(list(argv))
    for name in opts.wait_for_publisher:
        if not name.startswith("/"):
            ap.error(f"--wait-for-publisher expects an absolute topic name, got {name!r}")
    if opts.wait_for_publisher and opts.wait_for_subscribers <= 0.0:
        opts.wait_for_subscribers = 30.0
    if not opts.rate > 0.0:
        ap.error(f"--rate must be > 0, got {opts.rate}")
    remap: dict[str, str] = {}
    for item in opts.remap:
        src, sep, dst = item.partition("=")
        if not sep or not src.startswith("/") or not dst.startswith("/"):
            ap.error(f"--remap expects /FROM=/TO, got {item!r}")
        remap[src] = dst
    opts.remap_map = remap
    return opts


def make_player_node(opts: argparse.Namespace) -> Any:
    """The player node; rclpy must be initialised. BagError for an unusable bag."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from isp_recorder.recorder_node import _message_class

    reader = BagReader(opts.bag)
    topics = list(reader.topics) if not opts.topics else list(opts.topics)
    for name in topics:
        reader.require(name)
    if opts.clock:
        topics = [n for n in topics if n != "/clock"]
    if not topics:
        raise BagError(f"{opts.bag}: nothing to replay")

    class _Player(Node):
        def __init__(self) -> None:
            super().__init__("isp_player")
            self.exit_code: int | None = None
            self.pubs: dict[str, Any] = {}
            self.published = 0
            for name in topics:
                info = reader.topics[name]
                q = info.offered_qos_profiles[0] if info.offered_qos_profiles else {}
                qos = QoSProfile(
                    history=HistoryPolicy.KEEP_LAST,
                    depth=max(int(q.get("depth", 10) or 10), MIN_DEPTH),
                    reliability=ReliabilityPolicy.BEST_EFFORT
                    if q.get("reliability") in ("best_effort", 2)
                    else ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL
                    if q.get("durability") in ("transient_local", 1)
                    else DurabilityPolicy.VOLATILE,
                )
                out = opts.remap_map.get(name, name)
                self.pubs[name] = self.create_publisher(_message_class(info.type), out, qos)
            self.clock_pub = (
                self.create_publisher(
                    Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
                )
                if opts.clock
                else None
            )
            self._clock_msg = Clock()
            self._t_wait_end = time.monotonic() + opts.wait_for_subscribers
            self._started = False
            self._iter: Iterator[RawMessage] | None = None
            self._next: RawMessage | None = None
            self._t0_wall = 0.0
            self._t0_bag = reader.start_ns
            self._last_clock = -1
            self.get_logger().info(
                f"replaying {len(topics)} topics of {opts.bag} at rate {opts.rate:g}"
                f"{' (loop)' if opts.loop else ''}"
            )

        def _restart(self, now_s: float) -> None:
            self._iter = reader.messages(topics)
            self._next = next(self._iter, None)
            self._t0_wall = now_s
            self._started = True

        def tick(self, now_s: float) -> float:
            if not self._started:
                absent = [t for t in opts.wait_for_publisher if self.count_publishers(t) == 0]
                if absent:
                    if now_s < self._t_wait_end:
                        return 0.01
                    raise BagError(
                        f"no publisher on {', '.join(absent)} within "
                        f"{opts.wait_for_subscribers:g} s (--wait-for-publisher): not started"
                    )
                waiting = any(p.get_subscription_count() == 0 for p in self.pubs.values())
                if waiting and now_s < self._t_wait_end:
                    return 0.01
                self._restart(now_s)
            scale = 1e-9 / opts.rate
            while self._next is not None:
                m = self._next
                due = self._t0_wall + (m.log_time_ns - self._t0_bag) * scale
                if due > now_s:
                    return due - now_s
                if self.clock_pub is not None and m.log_time_ns != self._last_clock:
                    self._last_clock = m.log_time_ns
                    c = self._clock_msg.clock
                    c.sec, c.nanosec = divmod(m.log_time_ns, 1_000_000_000)
                    self.clock_pub.publish(self._clock_msg)
                self.pubs[m.topic].publish(m.data)
                self.published += 1
                assert self._iter is not None
                self._next = next(self._iter, None)
                now_s = time.monotonic()
            if opts.loop:
                self._restart(time.monotonic())
                return 0.0
            self.get_logger().info(f"replay finished: {self.published} messages")
            self._wait_for_acks()
            self.exit_code = 0
            return 0.0

        def _wait_for_acks(self) -> None:
            """Bounded: the reliable readers acknowledged everything sent (else said)."""
            from rclpy.duration import Duration

            deadline = time.monotonic() + ACK_TIMEOUT_S
            unacked = []
            pubs = [(opts.remap_map.get(n, n), p) for n, p in self.pubs.items()]
            if self.clock_pub is not None:
                pubs.append(("/clock", self.clock_pub))
            for name, pub in pubs:
                left = max(deadline - time.monotonic(), 0.0)
                if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                    unacked.append(name)
            if unacked:
                self.get_logger().warning(
                    f"not every reader acknowledged the last messages of {', '.join(unacked)} "
                    f"within {ACK_TIMEOUT_S:g} s: a reader that lags or vanished may miss them"
                )

        def close(self) -> None:
            reader.close()

    return _Player()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``isp_play``."""
    from isp_ros_common.spin import run_node
    from rclpy.utilities import remove_ros_args

    args = list(sys.argv if argv is None else argv)
    opts = parse_args(remove_ros_args(args)[1:])
    return run_node(
        lambda: make_player_node(opts),
        args,
        check_args=False,
        usage_errors=(BagError, ValueError, OSError),
    )


if __name__ == "__main__":
    sys.exit(main())
