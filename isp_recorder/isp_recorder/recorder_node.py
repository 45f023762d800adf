"""isp_record: record topics of the ISP graph into a rosbag2 MCAP bag.

    isp_record -o BAG_DIR [--topics T ...] [--all] [--compression zstd|lz4|none]
               [--depth N] [--chunk-size BYTES] [--flush-period S]
               [--params-file F ...] [--ros-args ...]
    isp_record recover SRC NEW_DIR [--compression ...]
    isp_record info BAG

Records the graph's topics (``isp_ros_common.topics``: gyro, encoder, torque command,
base motion, reference, truth, controller signals, /clock, /diagnostics) by default, or
the ``--topics`` given, or (``--all``) every topic that appears. Subscriptions are raw
(serialized CDR goes to the bag as received, no decode/encode), RELIABLE when every
publisher offers it, depth ``ros.qos.record_depth`` of the params files. The log time
of each message is the recorder's clock (``use_sim_time:=true`` records sim time);
publish time and sequence number come from the publisher's message info.

Once every requested topic is subscribed and matched, the node creates a publisher on
``isp/recorder/ready``: with ``ros.wait_for_recorder`` the plant and swing table
start only then, so nothing is lost. SIGINT/SIGTERM close the bag (summary, indexes,
``metadata.yaml``). A SIGKILL leaves an MCAP file without summary whose complete
chunks (everything up to the last ``--flush-period``) ``isp_record recover`` rewrites
into a new valid bag.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from isp_core.bag import COMPRESSIONS, BagError, BagWriter, bag_info, make_qos, recover

__all__ = [
    "DEFAULT_TOPICS",
    "main",
    "make_recorder_node",
    "parse_args",
    "qos_dict",
]


#: With --stop-after: close once no message arrived on any topic for this long [s]
#: (longer than Fast DDS's 3 s heartbeat period: a sample the transport dropped under
#: load is re-sent only after the writer's next heartbeat, and the end of a stream has
#: no later sample to reveal the gap) ...
STOP_QUIET_S = 3.5
#: ... or this long after the stop count was reached, whichever comes first [s].
STOP_DRAIN_MAX_S = 8.0


def _default_topics() -> tuple[str, ...]:
    from isp_ros_common import topics as t

    return (
        t.GYRO,
        t.ENCODER,
        t.TORQUE_COMMAND,
        t.BASE_MOTION,
        t.REFERENCE,
        t.TRUTH,
        t.CONTROLLER_SIGNALS,
        t.CLOCK,
        t.DIAGNOSTICS,
    )


#: Topics recorded by default (relative names resolve in the node's namespace).
DEFAULT_TOPICS: tuple[str, ...] = _default_topics()

_ENUM_NAMES = {
    "history": {0: "system_default", 1: "keep_last", 2: "keep_all"},
    "reliability": {0: "system_default", 1: "reliable", 2: "best_effort"},
    "durability": {0: "system_default", 1: "transient_local", 2: "volatile"},
    "liveliness": {0: "system_default", 1: "automatic", 3: "manual_by_topic"},
}


def qos_dict(qos: Any) -> dict[str, Any]:
    """An rclpy QoSProfile as rosbag2 stores it (isp_core.bag.make_qos form)."""

    def name(kind: str, value: Any) -> str:
        return _ENUM_NAMES[kind].get(int(value), "system_default")

    return make_qos(
        depth=int(qos.depth),
        reliability=name("reliability", qos.reliability),
        durability=name("durability", qos.durability),
        history=name("history", qos.history),
        liveliness=name("liveliness", qos.liveliness),
        deadline_ns=int(qos.deadline.nanoseconds),
        lifespan_ns=int(qos.lifespan.nanoseconds),
        liveliness_lease_ns=int(qos.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
    )


def _message_class(type_name: str) -> Any:
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _record_depth(files: Sequence[Path]) -> int:
    from isp_core.config import load_node_params

    params = load_node_params("isp_recorder", None if not files else files)
    if "ros.qos.record_depth" not in params:
        raise BagError("ros.qos.record_depth is not in the params files; give --depth")
    return int(params["ros.qos.record_depth"])


def _realtime_priority(files: Sequence[Path]) -> int:
    """``ros.realtime_priority`` of the params files (0 without files or without it).

    The loop's own priority, not a support one: a bag recorder must keep up with every
    per-step topic. Ten below it, in a 2.6x lock-step run, the bag lost the last 114
    encoder samples and 57 of 601 /clock messages (cause in DDS not found); at equal
    priority nothing was lost.
    """
    if not files:
        return 0
    from isp_core.config import load_node_params

    params = load_node_params("isp_recorder", files)
    return int(params.get("ros.realtime_priority", 0))


def _run_params(files: Sequence[Path]) -> dict[str, str]:
    """Merged parameters of the three nodes, JSON per value (stored in the bag)."""
    from isp_core.config import NODE_NAMES, load_node_params

    merged: dict[str, Any] = {}
    for node in reversed(NODE_NAMES):
        merged.update(load_node_params(node, None if not files else files))
    return {k: json.dumps(v) for k, v in sorted(merged.items())}


def make_recorder_node(opts: argparse.Namespace) -> Any:
    """The recorder node for ``opts`` (from :func:`parse_args`); rclpy must be initialised."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Empty

    from isp_ros_common import topics as t

    class _Recorder(Node):
        def __init__(self) -> None:
            super().__init__("isp_recorder")
            self.writer = BagWriter(
                opts.output, compression=opts.compression, chunk_size_bytes=opts.chunk_size
            )
            if opts.params_file:
                self.writer.add_metadata("isp_params", _run_params(opts.params_file))
            names = opts.topics or list(DEFAULT_TOPICS)
            self.wanted = [self.resolve_topic_name(n) for n in names]
            self.subs: dict[str, Any] = {}
            self.counts: dict[str, int] = {}
            self.ready_pub: Any = None
            self._matched_since: float | None = None
            self.exit_code: int | None = None
            self._next_scan = 0.0
            self._next_flush = time.monotonic() + opts.flush_period
            self._bad_types: set[str] = set()
            self._clock = self.get_clock()
            self._stop_seen: float | None = None  # steady time the stop count was reached
            self._drain_total, self._drain_quiet_since = -1, 0.0
            self._stop_topic = (
                None if opts.stop_topic is None else self.resolve_topic_name(opts.stop_topic)
            )
            self.get_logger().info(
                f"recording {', '.join(self.wanted)}{' and every other topic' if opts.all else ''}"
                f" into {opts.output} ({opts.compression})"
            )

        # ------------------------------------------------------------------ discovery
        def _scan(self) -> None:
            graph = dict(self.get_topic_names_and_types())
            names = list(self.wanted)
            if opts.all:
                names += [n for n in graph if n not in names]
            for name in names:
                if name in self.subs or name in self._bad_types or name not in graph:
                    continue
                types = graph[name]
                if len(types) != 1:
                    self._bad_types.add(name)
                    self.get_logger().error(f"{name} has several types {types}: not recorded")
                    continue
                self._subscribe(name, types[0])

        def _subscribe(self, name: str, type_name: str) -> None:
            try:
                cls = _message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self._bad_types.add(name)
                self.get_logger().error(f"{name}: type {type_name} not importable: not recorded")
                return
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                return  # a subscriber alone made the topic visible: wait for a publisher
            offered = [qos_dict(i.qos_profile) for i in infos]
            reliable = bool(offered) and all(q["reliability"] == "reliable" for q in offered)
            latched = bool(offered) and all(q["durability"] == "transient_local" for q in offered)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=opts.depth,
                reliability=ReliabilityPolicy.RELIABLE
                if reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if latched
                else DurabilityPolicy.VOLATILE,
            )
            type_hash = ""
            if infos:
                th = getattr(infos[0], "topic_type_hash", None)
                type_hash = str(th) if th is not None and "RIHS01" in str(th) else ""
            self.writer.add_topic(name, type_name, offered, type_hash=type_hash or None)
            self.counts[name] = 0
            write = self.writer.write
            clock = self._clock
            counts = self.counts

            wall_ns = time.time_ns
            seq = [0]

            def on_raw(data: bytes) -> None:
                # log time: the recorder's clock at reception (sim time in a sim-time
                # run), as rosbag2 does; publish time: wall clock at reception and
                # sequence: reception counter (EventsExecutor gives no message info).
                seq[0] += 1
                write(name, data, clock.now().nanoseconds, wall_ns(), seq[0])
                counts[name] += 1

            def on_info(data: bytes, info: Any) -> None:
                # --message-info: the publisher's source timestamp and sequence number.
                write(
                    name,
                    data,
                    clock.now().nanoseconds,
                    int(info["source_timestamp"]),
                    int(info.get("publication_sequence_number", 0) or 0),
                )
                counts[name] += 1

            on_message: Any = on_info if opts.message_info else on_raw
            self.subs[name] = self.create_subscription(cls, name, on_message, qos, raw=True)
            self.get_logger().info(f"subscribed {name} [{type_name}] ({len(infos)} publishers)")

        # ------------------------------------------------------------------ loop hook
        def tick(self, now_s: float) -> float:
            if now_s >= self._next_scan:
                self._next_scan = now_s + 0.1
                self._scan()
                matched = all(
                    n in self.subs and self.subs[n].get_publisher_count() > 0 for n in self.wanted
                )
                if not matched:
                    self._matched_since = None
                elif self._matched_since is None:
                    self._matched_since = now_s
                # matched on our side: announce after t.RECORDER_READY_SETTLE_S (why there)
                if (
                    self.ready_pub is None
                    and self._matched_since is not None
                    and now_s - self._matched_since >= t.RECORDER_READY_SETTLE_S
                ):
                    self.ready_pub = self.create_publisher(Empty, t.RECORDER_READY, 1)
                    self.get_logger().info("all topics matched: recorder ready")
            if self._stop_topic is not None and self.counts.get(self._stop_topic, 0) >= (
                opts.stop_count
            ):
                # Other topics' last messages may still be in flight (no order across
                # topics): drain until every topic was quiet for STOP_QUIET_S, at most
                # STOP_DRAIN_MAX_S, then close.
                total = sum(self.counts.values())
                if self._stop_seen is None:
                    self._stop_seen = now_s
                    self.get_logger().info(
                        f"{opts.stop_count} messages on {self._stop_topic}: draining"
                    )
                if total != self._drain_total:
                    self._drain_total, self._drain_quiet_since = total, now_s
                if (
                    now_s - self._drain_quiet_since >= STOP_QUIET_S
                    or now_s - self._stop_seen >= STOP_DRAIN_MAX_S
                ):
                    self.get_logger().info("done")
                    self.exit_code = 0
                    return 0.0
                return 0.02
            if opts.flush_period > 0 and now_s >= self._next_flush:
                self._next_flush = now_s + opts.flush_period
                self.writer.flush()
            return 0.05

        def close(self) -> None:
            path = self.writer.close()
            total = sum(self.counts.values())
            self.get_logger().info(f"bag closed: {total} messages, {path}")

    return _Recorder()


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Options of the record mode (ROS arguments already removed)."""
    ap = argparse.ArgumentParser(
        prog="isp_record",
        description="Record ISP topics into a rosbag2 MCAP bag (see also: "
        "`isp_record recover SRC DST`, `isp_record info BAG`).",
    )
    ap.add_argument("-o", "--output", type=Path, required=True, help="new bag directory")
    ap.add_argument("--topics", nargs="+", help="topics to record (default: the graph's)")
    ap.add_argument("--all", action="store_true", help="also record every other topic seen")
    ap.add_argument("--compression", choices=COMPRESSIONS, default="zstd")
    ap.add_argument("--depth", type=int, help="subscription depth (default ros.qos.record_depth)")
    ap.add_argument(
        "--realtime-priority",
        type=int,
        help="SCHED_FIFO priority of the recorder's threads, 0: normal scheduling (default: "
        "ros.realtime_priority of the params files, else 0): a recorder below the nodes' "
        "SCHED_FIFO falls behind them",
    )
    ap.add_argument(
        "--chunk-size", type=int, default=1 << 20, help="uncompressed chunk size [bytes]"
    )
    ap.add_argument(
        "--flush-period",
        type=float,
        default=1.0,
        help="write the chunk in progress every S seconds (bounds the loss on SIGKILL); 0: never",
    )
    ap.add_argument(
        "--stop-after",
        metavar="TOPIC:COUNT",
        help="close the bag and exit 0 once COUNT messages of TOPIC are recorded",
    )
    ap.add_argument(
        "--message-info",
        action="store_true",
        help="store the publishers' source timestamps and sequence numbers (uses the "
        "slower default executor: the EventsExecutor has no message info)",
    )
    ap.add_argument(
        "--params-file",
        type=Path,
        action="append",
        default=[],
        help="parameter files of the run (stored in the bag for isp_core.cli.report; "
        "also the source of the default depth)",
    )
    opts = ap.parse_args(list(argv))
    if opts.output.exists() and (not opts.output.is_dir() or any(opts.output.iterdir())):
        ap.error(f"output {opts.output} exists and is not empty")
    for f in opts.params_file:
        if not f.is_file():
            ap.error(f"params file not found: {f}")
    if opts.depth is None:
        try:
            opts.depth = _record_depth(opts.params_file)
        except (ValueError, OSError) as exc:
            ap.error(str(exc))
    if opts.depth < 1:
        ap.error("--depth must be >= 1")
    if opts.realtime_priority is None:
        opts.realtime_priority = _realtime_priority(opts.params_file)
    if not 0 <= opts.realtime_priority <= 98:
        ap.error("--realtime-priority must be in 0 .. 98")
    opts.stop_topic, opts.stop_count = None, 0
    if opts.stop_after:
        topic, sep, count = opts.stop_after.rpartition(":")
        if not sep or not topic or not count.isdigit() or int(count) < 1:
            ap.error(f"--stop-after expects TOPIC:COUNT, got {opts.stop_after!r}")
        opts.stop_topic, opts.stop_count = topic, int(count)
    return opts


def _tool(argv: list[str]) -> int:
    """``recover`` and ``info`` subcommands (no ROS)."""
    if argv[0] == "recover":
        ap = argparse.ArgumentParser(
            prog="isp_record recover",
            description="Rewrite the complete chunks of a damaged bag into a new valid bag "
            "(the input is never modified).",
        )
        ap.add_argument("src", type=Path)
        ap.add_argument("dst", type=Path)
        ap.add_argument("--compression", choices=COMPRESSIONS, default="zstd")
        a = ap.parse_args(argv[1:])
        try:
            res = recover(a.src, a.dst, a.compression)
        except BagError as exc:
            print(f"isp_record recover: {exc}", file=sys.stderr)
            return 1
        note = " (input was truncated)" if res.truncated else ""
        print(
            f"recovered {res.message_count} messages from {res.chunk_count} complete chunks "
            f"({res.skipped_chunks} corrupt chunks skipped){note} into {res.path}"
        )
        return 0
    ap = argparse.ArgumentParser(prog="isp_record info", description="Summary of a bag.")
    ap.add_argument("bag", type=Path)
    a = ap.parse_args(argv[1:])
    try:
        print(bag_info(a.bag))
    except BagError as exc:
        print(f"isp_record info: {exc}", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``isp_record``."""
    args = list(sys.argv if argv is None else argv)
    user = args[1:]
    if user and user[0] in ("recover", "info"):
        return _tool(user)
    from rclpy.utilities import remove_ros_args

    opts = parse_args(remove_ros_args(args)[1:])

    def make() -> Any:
        node = make_recorder_node(opts)
        if opts.realtime_priority > 0:
            from isp_ros_common.rt import set_fifo_priority

            _, sched = set_fifo_priority(opts.realtime_priority)
            log = node.get_logger()
            (log.info if sched.startswith("SCHED_FIFO") else log.warning)(f"scheduling: {sched}")
        return node

    from isp_ros_common.spin import run_node

    # the params files it reads are the nodes' (for ros.realtime_priority): not checked
    # as this process's own
    return run_node(
        make,
        args,
        events=not opts.message_info,
        check_args=False,
        usage_errors=(BagError, ValueError, OSError),
    )


if __name__ == "__main__":
    sys.exit(main())
