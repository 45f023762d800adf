"""Soak run of the real-time graph (benchmark, not CI): losses, deadlines, latency, memory.

    python bench/bench_soak.py [--duration 600] [--scenario config/scenarios/case1.yaml]
                               [--rss-growth-mb 16] [--light]

Starts ``isp_plant``, ``isp_controller`` and ``isp_swing_table`` in real time in an
isolated ROS domain, with an observer that announces itself on
``isp/recorder/ready`` (so it sees every sample from k = 0, as isp-graph's recorder
does) and counts every message on every data topic from raw CDR (no
deserialisation: the observer shares the two cores). After ``--duration`` wall
seconds it prints:

* messages sent and received per topic (sent = the sample indices that must exist
  up to the last gyro sample minus an in-flight margin), and the lost ones: all
  topics are reliable, so anything lost is a finding (but reliable + KEEP_LAST
  depth 10 on the writer still drops samples for a reader lagging more than 10
  behind); the controller's topics are per controller step, so only counted;
* deadline misses, late commands and on-time share (the plant's /diagnostics);
* command latency percentiles: the plant's (sample published -> command received)
  and the observer's (gyro received -> command received);
* the CPU share of each process over the same span (``/proc/<pid>/stat``), and the CPU
  time the hypervisor took from the machine meanwhile (``steal`` in ``/proc/stat``: on
  a shared virtual machine, time every deadline loses whatever the graph needs);
* resident memory (``VmRSS`` of ``/proc/<pid>/status``) of each node 5 s into the
  run and at the end, the growth and its rate, against ``--rss-growth-mb``;
* **the gimbal held**: the elevation RMS LOS rate (the plant's ground truth) over each
  ``--window`` s of the run after the first second, the worst window against the
  offline run of the same scenario (``isp-sim``'s ``simulate``, the baseline, 21 s)
  times ``1 + --rate-tolerance``; the plant's overrun slips, and how many of its
  watchdog trips fall within 60 ms of one phase of the wall-clock second (a core taken
  off the controller once a second; a stall of the whole machine trips nothing);
* real-time throttling: each node's ``rt_throttling`` verdict (its freezes ending at one
  phase of the wall-clock second, ``isp_ros_common.rt.FreezePhases``); a soak in which
  any node suspected it does not pass (on 2 cores the graph must leave headroom).

The observer runs at the support priority (ten below the nodes' SCHED_FIFO), as the
launcher's recorder does (with ``--light`` at normal scheduling, see below; either
``--observer-priority``): at normal scheduling beside SCHED_FIFO nodes it starved and
lost most messages; if the kernel refuses SCHED_FIFO it says so. On a machine too slow
for the graph the nodes fill both cores and starve it even there: when its newest
sample is short of ``OBSERVER_SEEN_SHARE`` of the run's wall time it says how much of
the run it saw, and the soak does not pass.

``--light`` takes only the topics sent in blocks of samples (truth, for the LOS rate;
controller signals, reference and base motion, whose publishers wait for a recorder
reading them) and /diagnostics: the losses on the gyro and the encoder are then the
controller's own counts (``*_samples_missing`` on its /diagnostics, up to its last
report), the torque commands the controller published are set against those the
plant received, and there is no observer's command latency. On a machine where the
graph fills nearly both cores, the full observer's 0.4 of a core adds to the
throttling it is there to see (soak 21). The light observer (0.2 of a core) runs at
normal scheduling: it takes the cores' idle share and cannot count towards the real-time
throttling (60 s here: the plant at 999 Hz and no throttling, against 974 Hz and
throttling every second with it at SCHED_FIFO 40).
Without ``--light`` the nodes' counts are printed beside the observer's.

Exit code 1 when the observer fell behind, a reliable topic lost a message, a node grew
beyond the bound, fewer than ``--on-time`` of the commands were on time, or a window
lost the gimbal.
"""

from __future__ import annotations

import argparse
import os
import re
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from isp_bringup.graph import (
    NODES,
    cpu_seconds,
    find_executable,
    node_command,
    stop_process,
    write_overrides,
)
from isp_ros_common.rt import densest_arc

REPO = Path(__file__).resolve().parents[1]


#: In-flight margin at the end [samples]: what was still on the wire at the stop.
MARGIN = 200
#: Share of the run's wall time the observer's newest gyro sample must reach (the
#: plant pauses its emulated time at an overrun, a few seconds in a 600 s run at most):
#: below it the observer fell behind and the run is not judged.
OBSERVER_SEEN_SHARE = 0.9
#: Topics published per controller step (not per sample of the plant).
CONTROLLER_TOPICS = ("isp/torque_command", "isp/controller/signals")
#: The receiving node's own count of a topic on /diagnostics: node, received, missing.
NODE_COUNTS = {
    "isp/gyro": ("isp_controller", "gyro_samples_received", "gyro_samples_missing"),
    "isp/joint_states": ("isp_controller", "encoder_samples_received", "encoder_samples_missing"),
    "isp/reference": ("isp_controller", "", "reference_samples_missing"),
    "isp/base/motion": ("isp_plant", "base_samples_received", "base_samples_missing"),
}


def node_count(diag: dict[str, dict[str, str]], topic: str) -> tuple[int, int] | None:
    """(received, missing) of ``topic`` by its receiving node's last /diagnostics, or None
    (a topic no node counts, no report, or a node without the counts); received is -1
    where it is not reported."""
    if topic not in NODE_COUNTS:
        return None
    name, rx_key, miss_key = NODE_COUNTS[topic]
    d = diag.get(name, {})
    try:
        return (int(d[rx_key]) if rx_key else -1), int(d[miss_key])
    except (KeyError, ValueError):
        return None


def steal_s() -> float:
    """CPU time the hypervisor took from this (virtual) machine so far, all cores [s]."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")  # "cpu user nice ... steal"
    except (OSError, IndexError, ValueError):
        return float("nan")


def rss_kb(pid: int) -> int:
    """``VmRSS`` of a process [kB] (-1 if gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def stamp_ns(raw: bytes) -> int:
    """Header stamp of a raw CDR message whose first field is std_msgs/Header."""
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return sec * 1_000_000_000 + nsec


def watchdog_phases(plant_log: Path) -> np.ndarray:
    """Fractional wall-clock second [s] of each watchdog trip the plant logged, sorted."""
    try:
        text = plant_log.read_text(errors="replace")
    except OSError:
        return np.zeros(0)
    stamps = re.findall(r"\[(\d+\.\d+)\] \[[^]]*\]: watchdog: no command", text)
    return np.sort(np.array([float(t) % 1.0 for t in stamps]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="wall seconds of soak")
    ap.add_argument("--scenario", type=Path, default=REPO / "config/scenarios/case1.yaml")
    ap.add_argument("--rss-growth-mb", type=float, default=16.0, help="allowed RSS growth [MB]")
    ap.add_argument("--out", type=Path, help="directory for node logs (default: a temp dir)")
    ap.add_argument("--window", type=float, default=10.0, help="held-gimbal window [s]")
    ap.add_argument("--rate-tolerance", type=float, default=0.15, help="vs offline [-]")
    ap.add_argument("--on-time", type=float, default=0.99, help="commands on time [-]")
    ap.add_argument(
        "--realtime-priority",
        type=int,
        help="ros.realtime_priority of the nodes, the observer at its support priority "
        "(0: every process at normal scheduling, as without CAP_SYS_NICE; default: the "
        "configuration's)",
    )
    ap.add_argument(
        "--observer-priority",
        type=int,
        help="SCHED_FIFO priority of the observer (0: normal scheduling, where it cannot add "
        "to the real-time throttling; default: 0 with --light, else the support priority, "
        "ten below the nodes)",
    )
    ap.add_argument(
        "--light",
        action="store_true",
        help="take only the topics sent in blocks and /diagnostics, and judge the gyro's "
        "and the encoder's losses from the controller's own counts: the observer then "
        "costs a fraction of its 0.4 of a core on a slow machine, where it adds to the "
        "load it measures",
    )
    args = ap.parse_args(argv)
    if args.duration <= 0:
        ap.error("--duration must be > 0")
    if args.realtime_priority is not None and not 0 <= args.realtime_priority <= 99:
        ap.error("--realtime-priority must be in 0 .. 99")
    if args.observer_priority is not None and not 0 <= args.observer_priority <= 99:
        ap.error("--observer-priority must be in 0 .. 99")
    # the environment run in (a sourced workspace or the activated .venv), a domain of its own
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(150 + os.getpid() % 80)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from isp_core.kinematics import JOINT_NAMES
    from isp_core.simulation import Scenario, simulate
    from isp_ros_common.rt import set_fifo_priority, support_priority
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Empty, Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

    from isp_core.config import default_files, load_node_params
    from isp_ros_common import wire

    base_sc = Scenario.load([args.scenario]).with_overrides("/**", {"scenario.duration_s": 21.0})
    offline_rate = simulate(base_sc).metrics(axis=0, transient_s=1.0)[0].los_rate_rms_mrad_s
    node_prio = args.realtime_priority
    if node_prio is None:
        node_prio = int(load_node_params("isp_plant")["ros.realtime_priority"])
    prio, why = args.observer_priority, "--observer-priority 0"
    if prio is None:
        # light, it needs little and gets it from the cores' idle share; at normal
        # scheduling it cannot add to the real-time throttling it is there to see
        prio, why = (0, "--light") if args.light else (support_priority(node_prio), "")
    _, sched = set_fifo_priority(prio)
    if prio == 0 and why:
        sched = f"normal ({why})"
    print(f"observer scheduling: {sched}", flush=True)

    out = args.out or Path(tempfile.mkdtemp(prefix="isp-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    sim_s = args.duration + 120.0  # the plant must not finish before the soak does
    over = {
        "scenario.duration_s": sim_s,
        "ros.time_mode": "realtime",
        "use_sim_time": False,
        "ros.wait_for_recorder": True,
        "ros.realtime_priority": node_prio,
    }
    over_file = write_overrides(out / "soak_overrides.yaml", {n: over for _, _, n in NODES})
    files = [*default_files(), args.scenario.resolve(), over_file]

    rclpy.init(domain_id=int(env["ROS_DOMAIN_ID"]))
    node = Node("isp_soak_observer")
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=5000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    dt_ns = 1_000_000
    n_cap = int((args.duration + 130.0) * 1000)
    # receive time per sample index, NaN = not seen: preallocated, so the observer never
    # pauses to grow a dict (at FIFO priority a 0.5 M-entry rehash held a core)
    seen: dict[str, np.ndarray] = {}

    got_any: set[str] = set()  # topics with at least one sample

    def _store(topic: str) -> np.ndarray:
        return seen.setdefault(topic, np.full(n_cap, np.nan))

    diag: dict[str, dict[str, str]] = {}

    def header_cb(topic: str) -> Any:
        store = _store(topic)

        def cb(raw: bytes) -> None:
            k = stamp_ns(raw) // dt_ns
            if 0 <= k < n_cap:
                store[k] = time.monotonic()
                got_any.add(topic)

        return cb

    los_rate = np.full(n_cap, np.nan)  # elevation LOS rate per sample (ground truth)

    def array_cb(topic: str) -> Any:
        store = _store(topic)
        is_truth = topic == "isp/truth"

        def cb(raw: bytes) -> None:
            now = time.monotonic()
            for t_s, rows in wire.read_multiarray(raw):  # a block of samples
                k = round(t_s * 1e9 / dt_ns)
                if 0 <= k < n_cap:
                    store[k] = now
                    got_any.add(topic)
                    if is_truth:
                        los_rate[k] = float(rows["los_rate_rad_s"][0])

        return cb

    def reference_cb(topic: str) -> Any:
        store = _store(topic)

        def cb(raw: bytes) -> None:
            now = time.monotonic()
            d = wire.read_joint_trajectory(raw)
            for t_ns, *_ in wire.reference_samples(d, JOINT_NAMES) or ():
                if 0 <= t_ns // dt_ns < n_cap:
                    store[t_ns // dt_ns] = now

        return cb

    def base_cb(topic: str) -> Any:
        store = _store(topic)

        def cb(raw: bytes) -> None:
            now = time.monotonic()
            d = wire.read_base_motion(raw)
            for p in d.points:  # a block of samples
                k = (d.stamp_ns + p[0]) // dt_ns
                if 0 <= k < n_cap:
                    store[k] = now

        return cb

    def on_diag(msg: Any) -> None:
        for st in msg.status:
            # "<node>: /<node>" is the node's own entry, "<node>: <task>" an extra one
            node_name, _, task = st.name.partition(": ")
            diag[node_name if task.startswith("/") else st.name] = {
                kv.key: kv.value for kv in st.values
            }

    topics = {
        "isp/gyro": (Imu, header_cb),
        "isp/joint_states": (JointState, header_cb),
        "isp/torque_command": (JointState, header_cb),
        "isp/base/motion": (MultiDOFJointTrajectory, base_cb),
        "isp/reference": (JointTrajectory, reference_cb),
        "isp/truth": (Float64MultiArray, array_cb),
        "isp/controller/signals": (Float64MultiArray, array_cb),
    }
    if args.light:
        # the per-sample topics: the nodes count their own losses on them (/diagnostics);
        # the blocked ones stay (the swing table waits for a recorder reading its two)
        for name in ("isp/gyro", "isp/joint_states", "isp/torque_command"):
            del topics[name]
    # the stream whose first sample starts the run and whose newest one ends it
    first_topic = "isp/truth" if args.light else "isp/gyro"
    subs = [
        node.create_subscription(typ, name, make(name), qos, raw=True)
        for name, (typ, make) in topics.items()
    ]
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    from isp_ros_common.spin import make_executor

    executor = make_executor()
    executor.add_node(node)
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs = []
    ready = None
    rss0: dict[str, int] = {}
    rss1: dict[str, int] = {}
    cpu0: dict[str, float] = {}
    cpu1: dict[str, float] = {}
    steal0 = steal1 = float("nan")
    t_start = t_rss0 = ran_s = float("nan")
    try:
        for pkg, exe, name in NODES:
            log = open(out / f"{name}.log", "wb")
            logs.append(log)
            procs[name] = subprocess.Popen(
                node_command(find_executable(pkg, exe, env), files),
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        t_launch = time.monotonic()
        print(f"soak: {args.duration:g} s wall, logs in {out}", flush=True)
        while True:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if ready is None and all(s.get_publisher_count() > 0 for s in subs):
                ready = node.create_publisher(Empty, "isp/recorder/ready", 1)
            if t_start != t_start and first_topic in got_any:  # NaN: not started yet
                t_start = now
            if t_start == t_start and t_rss0 != t_rss0 and now - t_start >= 5.0:
                t_rss0 = now
                rss0 = {n: rss_kb(p.pid) for n, p in procs.items()}
                rss0["observer"] = rss_kb(os.getpid())
                cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
                cpu0["observer"] = cpu_seconds(os.getpid())
                steal0 = steal_s()
            if t_start == t_start and now - t_start >= args.duration:
                break
            if now - t_launch > args.duration + 120.0:
                print("soak: the graph never started (see the logs)", file=sys.stderr)
                return 1
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                print(f"soak: {dead} exited early (see {out})", file=sys.stderr)
                return 1
        rss1 = {n: rss_kb(p.pid) for n, p in procs.items()}
        rss1["observer"] = rss_kb(os.getpid())
        cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        cpu1["observer"] = cpu_seconds(os.getpid())
        steal1 = steal_s()
        t_rss1 = time.monotonic()
        ran_s = t_rss1 - t_start  # wall seconds of the run the observer waited for
        t_drain = time.monotonic() + 0.5
        while time.monotonic() < t_drain:
            executor.spin_once(timeout_sec=0.02)
    finally:
        for p in procs.values():
            stop_process(p, grace_s=2.0, term_s=2.0)
        for log in logs:
            log.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()

    k_end = int(np.flatnonzero(~np.isnan(seen[first_topic])).max()) - MARGIN
    expected = {
        "isp/gyro": range(0, k_end + 1),
        "isp/joint_states": range(0, k_end + 1, 8),
        "isp/torque_command": range(0, k_end + 1),
        "isp/base/motion": range(0, k_end + 1),
        "isp/reference": range(0, k_end + 1),
        "isp/truth": range(0, k_end + 1),
        "isp/controller/signals": range(0, k_end + 1),
    }
    # An observer starved beside the SCHED_FIFO nodes (a slow machine: they fill both
    # cores) falls behind the run and sees only its start: said, and not passed.
    seen_s = (k_end + MARGIN) * dt_ns * 1e-9
    blind = seen_s < OBSERVER_SEEN_SHARE * ran_s
    if blind:
        print(
            f"\nthe observer saw the run only up to {seen_s:.1f} s of {ran_s:.0f} s wall: it "
            "fell behind (starved of CPU beside the SCHED_FIFO nodes); every figure below "
            "is of what it saw, the rest of the run was not judged"
        )
    print(
        f"\nmessages up to sample {k_end} (last {first_topic.split('/')[-1]} sample - "
        f"{MARGIN} in flight):"
    )
    print(f"{'topic':26s} {'sent':>9s} {'received':>9s} {'lost':>7s}")
    lost_any = False
    p = diag.get("isp_plant", {})
    c = diag.get("isp_controller", {})
    for name, ks in expected.items():
        own = node_count(diag, name)
        who = NODE_COUNTS.get(name, ("",))[0]
        if name not in topics:
            if own is None and who:
                lost_any = True  # not judged: a finding, as a loss would be
                print(f"{name:26s} {'?':>9s} {'?':>9s} {'?':>7s}  (no count from {who})")
            elif own is not None:
                rx, miss = own
                lost_any |= miss > 0
                sent = f"{rx + miss:9d}" if rx >= 0 else f"{'-':>9s}"
                rxs = f"{rx:9d}" if rx >= 0 else f"{'-':>9s}"
                print(f"{name:26s} {sent} {rxs} {miss:7d}  (counted by {who}, to its last "
                      "report)")  # fmt: skip
            else:
                print(f"{name:26s} {'-':>9s} {'-':>9s} {'-':>7s}  (not taken: --light)")
            continue
        got = seen[name]
        rx = int(np.count_nonzero(~np.isnan(got[np.asarray(ks)])))
        if name in CONTROLLER_TOPICS:
            # the controller publishes only for the gyro samples it received and stepped
            # on: "sent" per sample is unknown, so gaps are not counted as losses here
            print(f"{name:26s} {'-':>9s} {rx:9d} {'-':>7s}  ({len(ks) - rx} samples unanswered)")
            continue
        lost = len(ks) - rx
        lost_any |= lost > 0
        also = f"  ({who} counted {own[1]} missing)" if own is not None else ""
        print(f"{name:26s} {len(ks):9d} {rx:9d} {lost:7d}{also}")
    print(
        f"(torque commands: the controller published {c.get('commands_published', '?')}, "
        f"the plant received {p.get('commands_received', '?')}, by their last reports; "
        f"samples the plant got no command for: {p.get('command_samples_unanswered', '?')})"
    )
    lat = np.empty(0)  # the observer's command latency (none with --light)
    if "isp/torque_command" in seen:
        gyro, cmd = seen["isp/gyro"][: k_end + 1], seen["isp/torque_command"][: k_end + 1]
        both = ~np.isnan(gyro) & ~np.isnan(cmd)
        lat = cmd[both] - gyro[both]
    wall = max(t_rss1 - t_start, 1e-9)
    print(f"\nplant: {k_end + MARGIN + 1} samples in {wall:.1f} s wall "
          f"({(k_end + MARGIN + 1) / wall:.0f} Hz of 1000)")  # fmt: skip
    for key in ("deadline_misses", "commands_on_time", "commands_late", "on_time_share",
                "watchdog_trips", "commands_refused", "base_samples_late"):  # fmt: skip
        print(f"  {key:32s} {p.get(key, '?')}")
    print(
        "command latency, plant (sample published -> command received): median "
        f"{p.get('command_latency_run_median_ms', '?')} ms, p99 "
        f"{p.get('command_latency_run_p99_ms', '?')} ms"
    )
    if lat.size:
        q = np.percentile(lat * 1e3, [50, 90, 99, 99.9])
        print(
            "command latency, observer (gyro received -> command received): "
            f"p50 {q[0]:.2f}  p90 {q[1]:.2f}  p99 {q[2]:.2f}  p99.9 {q[3]:.2f}  "
            f"max {lat.max() * 1e3:.2f} ms"
        )
    span_s = max(t_rss1 - t_rss0, 1e-9)
    print(
        f"\nCPU over {span_s:.0f} s [share of one core]: "
        + ", ".join(f"{n} {(cpu1[n] - cpu0.get(n, float('nan'))) / span_s:.0%}" for n in cpu1)
    )
    # a virtual machine whose host runs other guests: the time taken from it is time the
    # graph's deadlines lose, whatever the graph needs (docs/STATUS.md, soak 23)
    stolen = steal1 - steal0
    n_cpu = os.cpu_count() or 1
    print(
        f"CPU taken from this machine by its hypervisor (steal): {stolen:.1f} s of "
        f"{n_cpu} x {span_s:.0f} s ({stolen / (n_cpu * span_s):.1%} of the cores)"
    )
    print(f"\nresident memory (VmRSS) over {t_rss1 - t_rss0:.0f} s:")
    grew = False
    for name in rss1:
        a, b = rss0.get(name, -1), rss1[name]
        growth_mb = (b - a) / 1024.0
        rate = growth_mb / max((t_rss1 - t_rss0) / 60.0, 1e-9)
        # the observer's stamp arrays fill as the run goes (pages touched): by design
        flag = growth_mb > args.rss_growth_mb and name != "observer"
        grew |= flag
        print(
            f"  {name:18s} start {a / 1024:7.1f} MB  end {b / 1024:7.1f} MB  growth "
            f"{growth_mb:+6.1f} MB ({rate:+.2f} MB/min)  "
            + ("(stores all stamps)" if name == "observer" else "OVER" if flag else "ok")
            + f" (bound {args.rss_growth_mb:g} MB)"
        )
    # the gimbal held: RMS LOS rate per window after the first second
    w_n = int(args.window * 1000)
    rates = []
    for k0 in range(1000, k_end + 1 - w_n + 1, w_n):
        seg = los_rate[k0 : k0 + w_n]
        if np.isnan(seg).any():
            rates.append(float("nan"))  # truth samples missing in this window
        else:
            rates.append(1e3 * float(np.sqrt(np.mean(seg * seg))))
    bound = offline_rate * (1.0 + args.rate_tolerance)
    arr = np.array(rates)
    held = bool(arr.size) and bool(np.all(np.isfinite(arr))) and float(np.max(arr)) <= bound
    print(
        f"\nthe gimbal held: elevation RMS LOS rate per {args.window:g} s window: "
        + (
            f"median {np.nanmedian(arr):.3f}, worst {np.nanmax(arr):.3f} mrad/s over "
            f"{arr.size} windows ({int(np.isnan(arr).sum())} with truth samples missing)"
            if arr.size
            else "no window"
        )
        + f"; offline {offline_rate:.3f} mrad/s, bound {bound:.3f}: {'held' if held else 'LOST'}"
    )
    # every window over the bound, with where its LOS rate peaked (sample k = ms of
    # the run): to set beside the nodes' logs, which name samples
    for i, rate in enumerate(rates):
        if rate == rate and rate <= bound:
            continue
        k0 = 1000 + i * w_n
        seg = np.abs(los_rate[k0 : k0 + w_n])
        where = (
            f", peak {1e3 * float(np.nanmax(seg)):.0f} mrad/s at sample "
            f"{k0 + int(np.nanargmax(seg))}"
            if np.isfinite(seg).any()
            else ""
        )
        print(f"  window {k0 / 1000:.0f}-{(k0 + w_n) / 1000:.0f} s: {rate:.3f} mrad/s{where}")
    print(
        f"  plant overrun slips {p.get('overrun_slips', '?')} "
        f"({p.get('overrun_slipped_ms', '?')} ms)"
    )
    phases = watchdog_phases(out / "isp_plant.log")
    if phases.size:
        # a stall of the whole machine pauses the plant (a slip) and cannot trip the
        # watchdog; trips locked to one phase of the wall-clock second are one core
        # taken off the controller once a second (docs/STATUS.md)
        n_arc, start = densest_arc(phases)
        print(
            f"  plant watchdog trips {phases.size}: {n_arc} of them within 60 ms of the "
            f"wall-clock second's phase {start:.3f} s"
        )
    # the blackout of issue 9 item 6: Linux stopping every SCHED_FIFO task for up to
    # 50 ms once a second when they fill a core (each node's own verdict, sticky)
    verdicts = {name: diag.get(name, {}).get("rt_throttling", "no report") for _, _, name in NODES}
    throttled = sorted(n for n, v in verdicts.items() if v.startswith("suspected"))
    print(
        "  real-time throttling (the nodes' freezes at one phase of the second): "
        + ", ".join(f"{n} {v}" for n, v in verdicts.items())
    )
    try:
        on_time = float(p.get("on_time_share", "nan"))
    except ValueError:
        on_time = float("nan")
    late = not on_time >= args.on_time
    bad = {
        f"the observer saw only {seen_s:.0f} s of the run": blind,
        "messages lost": lost_any,
        "memory grew": grew,
        f"commands on time {on_time:.4f} < {args.on_time:g}": late,
        "the gimbal was lost": not held,
        f"real-time throttling suspected by {', '.join(throttled)}": bool(throttled),
    }
    why = [w for w, b in bad.items() if b]
    print(f"\nsoak {'FAIL' if why else 'ok'}" + (": " + ", ".join(why) if why else ""))
    return 1 if why else 0


if __name__ == "__main__":
    sys.exit(main())
