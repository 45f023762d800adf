"""Speed of the three-node graph (prints figures, asserts nothing).

1. Baseline: a bare ring of three rclpy processes (A -> B -> C -> A, one
   sensor_msgs/Imu per hop, EventsExecutor + spin_once, reliable QoS): round trips
   per wall second = the best lock-step rate any three-process graph reaches here.
2. Lock-step: ``isp-graph`` on a scenario; simulated seconds per wall second while
   running, and its ratio to the ring.
3. Real time: ``isp-graph --mode realtime`` for ``--rt-duration`` seconds at 1 kHz:
   command latency median / p99 (from the plant's diagnostics), share of samples
   whose command arrived before the next sample was due, CPU per node.
4. The gimbal held: for each of ``--controllers`` a ``--quality-duration`` s real-time
   run of the scenario against ``isp-sim``'s run of the same scenario (the baseline):
   elevation RMS LOS rate after 1 s, real-time / offline ratio (target within 15 %),
   saturated share, and the latency figures of that run beside them.

    python bench/bench_graph.py [--duration 5] [--rt-duration 60] [--scenario ...]
        [--controllers bsmc_nn,bsmc,smc,pid,adrc] [--quality-duration 20]

Needs the workspace built (``make build``). Each part runs in its own ROS domain.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

RING_NODE = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, DurabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu
from rclpy.experimental import EventsExecutor

idx, n_nodes, n_trips = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = Node(f"ring{idx}")
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
pub = node.create_publisher(Imu, f"ring/hop{(idx + 1) % n_nodes}", qos)
state = {"count": 0, "t0": None, "done": False}

def on_msg(msg):
    if idx == 0:
        state["count"] += 1
        if state["count"] == 100:
            state["t0"] = time.perf_counter()
        if state["count"] >= n_trips + 100:
            dt = time.perf_counter() - state["t0"]
            print(f"{n_trips / dt:.1f}", flush=True)
            state["done"] = True
            return
    pub.publish(msg)

sub = node.create_subscription(Imu, f"ring/hop{idx}", on_msg, qos)
ex = EventsExecutor()
ex.add_node(node)
started = False
deadline = time.monotonic() + 120
while not state["done"] and time.monotonic() < deadline:
    ex.spin_once(timeout_sec=0.01)
    if idx == 0 and not started and pub.get_subscription_count() and sub.get_publisher_count():
        # every hop matched: the others start forwarding as soon as they are matched too
        time.sleep(1.0)
        started = True
        pub.publish(Imu())
    if idx != 0 and time.monotonic() > deadline - 1:
        break
"""


def _domain(offset: int) -> str:
    return str(1 + (os.getpid() + offset) % 100)


def ring_rate(n_trips: int = 3000) -> float:
    """Round trips per second of a bare 3-process rclpy ring."""
    env = dict(os.environ, ROS_DOMAIN_ID=_domain(0), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "ring.py"
        script.write_text(RING_NODE)
        others = [
            subprocess.Popen([sys.executable, str(script), str(i), "3", str(n_trips)], env=env)
            for i in (1, 2)
        ]
        try:
            out = subprocess.run(
                [sys.executable, str(script), "0", "3", str(n_trips)],
                env=env,
                capture_output=True,
                text=True,
                timeout=180,
            )
        finally:
            for p in others:
                p.terminate()
                p.wait(timeout=10)
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        print(out.stderr, file=sys.stderr)
        return float("nan")


def graph(
    mode: str,
    scenario: Path,
    duration: float,
    out: Path,
    offset: int,
    extra: dict[str, str] | None = None,
    controller: str | None = None,
) -> object:
    from isp_bringup.graph import run_graph

    env = {**os.environ, "ROS_DOMAIN_ID": _domain(offset)}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return run_graph(
        scenario,
        mode=mode,
        duration_s=duration,
        log_dir=out,
        extra_params=extra,
        controller=controller,
        env=env,
    )


def quality(args: argparse.Namespace, out: Path, extra: dict[str, str]) -> None:
    """Part 4: real-time closed-loop figures against the offline run, per controller."""
    from isp_bringup.graph import graph_figures
    from isp_core.simulation import Scenario, simulate

    print(f"the gimbal held, real time {args.quality_duration:g} s vs isp-sim (same scenario):")
    for i, kind in enumerate(c for c in args.controllers.split(",") if c):
        run = graph(
            "realtime", args.scenario, args.quality_duration, out / f"q-{kind}", 30 + i, extra, kind
        )
        sc = Scenario.load([args.scenario]).with_overrides(
            "/**", {"scenario.duration_s": args.quality_duration}
        )
        off = simulate(sc.with_controller(kind)).metrics(axis=0, transient_s=1.0)[0]
        try:
            figures, _missing = graph_figures(run)  # type: ignore[arg-type]
        except ValueError as exc:
            print(f"  {kind}: no figures ({exc}); {run.message}")  # type: ignore[attr-defined]
            continue
        rt = figures["elevation"]
        diag = _plant_diagnostics(run)
        ratio = rt.los_rate_rms_mrad_s / off.los_rate_rms_mrad_s
        print(
            f"  {kind:8s} RMS LOS rate {rt.los_rate_rms_mrad_s:8.3f} mrad/s, offline "
            f"{off.los_rate_rms_mrad_s:.3f}: ratio {ratio:.3f}"
            f"; peak error {rt.tracking_error_peak_mrad:.3g} (offline "
            f"{off.tracking_error_peak_mrad:.3g}) mrad; saturated {rt.saturation_pct:.3g} %; "
            f"latency p50/p99 {diag['latency_median_ms']}/{diag['latency_p99_ms']} ms, "
            f"on time {diag['on_time_share']}, missing {_missing['commands']} commands, "
            f"slips {diag['overrun_slips']}"
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=REPO / "config/scenarios/case1.yaml")
    ap.add_argument("--duration", type=float, default=5.0, help="lock-step simulated [s]")
    ap.add_argument("--rt-duration", type=float, default=60.0, help="real-time run [s]")
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra parameter for every node, e.g. ros.clock_every_steps:=10 (repeatable)",
    )
    ap.add_argument("--repeat", type=int, default=1, help="lock-step runs (a range is printed)")
    ap.add_argument("--controllers", default="bsmc_nn,bsmc,smc,pid,adrc", help="part 4")
    ap.add_argument("--quality-duration", type=float, default=20.0, help="part 4 run [s]")
    args = ap.parse_args()
    extra = dict(item.split(":=", 1) for item in args.param)
    if extra:
        print("extra parameters:", extra)
    out = Path(tempfile.mkdtemp(prefix="bench_graph_"))

    ring = ring_rate()
    print(
        f"bare 3-process rclpy ring: {ring:.0f} round trips/s "
        f"= {ring / 1000:.2f}x real time at 1 kHz"
    )

    for i in range(args.repeat):
        run = graph("lockstep", args.scenario, args.duration, out / f"lockstep{i}", 10, extra)
        speed = run.summary.sim_speed(1e-3)  # type: ignore[attr-defined]
        print(
            f"lock-step graph: {speed:.2f} simulated s per wall s ({run.message}); "  # type: ignore[attr-defined]
            f"ratio to the ring: {speed / (ring / 1000):.2f}"
        )
        print("  CPU s per process:", {k: round(v, 2) for k, v in run.cpu_s.items()})  # type: ignore[attr-defined]

    if not args.skip_realtime:
        run = graph("realtime", args.scenario, args.rt_duration, out / "realtime", 20, extra)
        diag = _plant_diagnostics(run)
        print(f"real time {args.rt_duration:g} s: {run.message}")  # type: ignore[attr-defined]
        for key, value in diag.items():
            print(f"  {key}: {value}")
        wall = run.wall_s  # type: ignore[attr-defined]
        print(
            "  CPU share per process over the run:",
            {k: f"{v / wall:.0%}" for k, v in run.cpu_s.items()},  # type: ignore[attr-defined]
        )
        quality(args, out, extra)
    print(f"(logs in {out})")
    return 0


def _plant_diagnostics(run: object) -> dict[str, object]:
    """The plant's last /diagnostics report as the bag of the run holds it."""
    diag = run.summary.diagnostics.get("isp_plant", {})  # type: ignore[attr-defined]
    return {
        "latency_median_ms": diag.get("command_latency_run_median_ms"),
        "latency_p99_ms": diag.get("command_latency_run_p99_ms"),
        "on_time_share": diag.get("on_time_share"),
        "deadline_misses": diag.get("deadline_misses"),
        "sim_steps_per_wall_s (last 1 s)": diag.get("sim_steps_per_wall_s"),
        "watchdog_trips": diag.get("watchdog_trips"),
        "overrun_slips": diag.get("overrun_slips"),
        "samples": diag.get("step"),
    }


if __name__ == "__main__":
    sys.exit(main())
