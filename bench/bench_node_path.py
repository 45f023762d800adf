"""CPU per sample of the nodes' own Python path, against the core step it wraps (prints only).

In real time on two cores the graph's CPU is the margin everything else lives on (the
plant, the controller, the swing table, the recorder and the DDS threads all run at
SCHED_FIFO; a core they fill is throttled by the kernel, docs/STATUS.md). This measures
what each node spends per 1 ms sample in its own code, apart from the DDS transport:

1. ``isp_controller`` in real time: per sample the gyro message read, the supervised
   BSMC-NN step, the torque command and the signals block written and published (to no
   subscriber: the transport's cost is not counted), the encoder every 8th sample and a
   reference block every 10th; against ``SafetySupervisor.step`` around the same
   compiled controller alone (the core's cost, the baseline).
2. ``isp_plant`` in real time: per period the command read, the plant step, the gyro,
   encoder, truth and /clock written and published, a base motion block every 10th;
   against ``PlantCore.advance`` + ``sample`` alone (the plant's physics and sensors).

Each node is built in-process (its own ROS domain, no peers) from the parameter files
under ``config/`` and driven by calling its callbacks, with a simulated monotonic clock
so every sample is on time; thread CPU time, the best of ``--repeat`` runs (the machine
may be shared). The ratio node / core is the node's overhead per sample.

    python bench/bench_node_path.py [--samples 5000] [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
NS = 1_000_000  # one sample period [ns]


class _SimClock:
    """A stand-in for the node modules' ``time``: ``monotonic`` is the simulated wall."""

    now = 1000.0
    perf_counter = staticmethod(time.perf_counter)
    time_ns = staticmethod(time.time_ns)
    time = staticmethod(time.time)  # (last: it shadows the module in this body)

    @staticmethod
    def monotonic() -> float:
        return _SimClock.now


def _best_cpu(step: Callable[[int], None], k: int, samples: int, repeat: int) -> tuple[float, int]:
    """Best thread CPU per call of ``step(k)`` [s] over ``repeat`` rounds of ``samples``
    calls after one round of warm-up, ``k`` counting on; and the next ``k``."""
    best = np.inf
    for r in range(repeat + 1):
        c0 = time.thread_time()
        for _ in range(samples):
            step(k)
            k += 1
        if r:
            best = min(best, (time.thread_time() - c0) / samples)
    return best, k


def _init(node: str, workdir: Path) -> None:
    import rclpy

    from isp_core.config import default_files

    over = workdir / f"{node}.yaml"
    over.write_text(
        f"{node}:\n  ros__parameters:\n    ros:\n      time_mode: realtime\n"
        "      wait_for_recorder: false\n    use_sim_time: false\n"
        # level and long: the run must not finish inside the measurement
        "    scenario:\n      initial_los_rad: [0.0, 0.0]\n      duration_s: 3600.0\n"
    )
    args = ["bench", "--ros-args", "--log-level", "warn"]
    for f in [*default_files(), SCENARIO, over]:
        args += ["--params-file", str(f)]
    rclpy.init(args=args)


def _controller(samples: int, repeat: int, workdir: Path) -> tuple[float, float]:
    import isp_controller_node.controller_node as cn
    from isp_core.trajectory import ReferenceSample
    from sensor_msgs.msg import JointState

    from isp_ros_common import wire

    _init("isp_controller", workdir)
    cn.time = _SimClock
    node = cn.ControllerNode()
    node.readers_matched = lambda pub, n=1: True
    node._cmd_pub = node.create_publisher(JointState, "bench/torque_command", 10)
    node._sig_pub.get_subscription_count = lambda: 1  # build and send the signals
    gyro_w = wire.GyroWriter([0.0, 0.0, 0.0])
    enc_w = wire.JointStateWriter(cn.JOINT_NAMES, ("position", "effort"))
    ref_w = wire.ReferenceWriter(cn.JOINT_NAMES, block=10)
    zero2, zero3 = np.zeros(2), np.zeros(3)
    t0 = _SimClock.now

    def sample(k: int) -> None:
        if k % 10 == 0:
            raw = None
            for j in range(k, k + 10):
                raw = ref_w.add(j * NS, zero2, zero2, zero2)
            node._on_reference(raw)
        if k % 8 == 0:
            node._on_encoder(enc_w.fill(k * NS, zero2, zero2))
        _SimClock.now = t0 + k * 1e-3 + 2e-4  # on time
        node._on_gyro(gyro_w.fill(k * NS, zero3))

    best, k = _best_cpu(sample, 0, samples, repeat)
    assert node.n_stepped == k, (node.n_stepped, k)
    assert node.supervisor is not None and int(node.supervisor.state) == 0
    # the baseline: the same supervised controller step alone
    sup = node.supervisor
    ref = ReferenceSample(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    g, e = np.zeros((1, 3)), np.zeros((1, 2))
    core = np.inf
    for _ in range(repeat):
        c0 = time.thread_time()
        for _ in range(samples):
            sup.step(k * 1e-3, g, e if k % 8 == 0 else None, ref)
            k += 1
        core = min(core, (time.thread_time() - c0) / samples)
    return best, core


def _plant(samples: int, repeat: int, workdir: Path) -> tuple[float, float]:
    import isp_plant_node.plant_node as pn
    from isp_core.disturbances import BaseSample
    from rosgraph_msgs.msg import Clock

    from isp_ros_common import wire

    _init("isp_plant", workdir)
    pn.time = _SimClock
    node = pn.PlantNode()
    node._clock_pub = node.create_publisher(Clock, "bench/clock", 10)
    base_w = wire.BaseMotionWriter(block=10)
    cmd_w = wire.JointStateWriter(pn.JOINT_NAMES, "effort")
    level = BaseSample(
        0.0, np.array([[0.0, 0.0, 0.0, 1.0]]), np.zeros((1, 3)), np.array([[0.0, 0.0, 9.80665]])
    )

    def base_block(k0: int) -> None:
        raw = None
        for j in range(k0, k0 + 10):
            raw = base_w.add(j * NS, level)
        node._on_base(raw)

    base_block(0)
    base_block(10)
    node._start()
    node._on_command(cmd_w.fill(0, np.zeros(2)))  # the period clock starts now
    t0 = _SimClock.now
    torque = np.array([0.01, 0.0])

    def period(k: int) -> None:
        if k % 10 == 0:
            base_block(k + 20)
        _SimClock.now = t0 + k * 1e-3 + 3e-4  # the command of the newest sample, on time
        node._on_command(cmd_w.fill(node.k * NS, torque))
        _SimClock.now = t0 + (k + 1) * 1e-3 + 1e-5
        node._tick_realtime(_SimClock.now)

    best, k = _best_cpu(period, 1, samples, repeat)
    assert node.phase == "running" and node.slips == 0 and node.missed == 0, (
        node.phase,
        node.slips,
        node.missed,
    )
    # the baseline: the plant's physics and sensors alone
    core = node.core
    cmd = torque.reshape(1, 2)
    core_best = np.inf
    for _ in range(repeat):
        c0 = time.thread_time()
        for _ in range(samples):
            core.advance(k, cmd, level, level)
            core.sample(k)
            k += 1
        core_best = min(core_best, (time.thread_time() - c0) / samples)
    return best, core_best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="2000 samples, 2 repeats")
    ap.add_argument("--part", choices=("controller", "plant"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.quick:
        args.samples, args.repeat = 2000, 2
    if args.part:
        with tempfile.TemporaryDirectory() as tmp:
            run = _controller if args.part == "controller" else _plant
            node_s, core_s = run(args.samples, args.repeat, Path(tmp))
        print(f"{node_s * 1e6:.1f} {core_s * 1e6:.1f}")
        return
    print(
        f"CPU per 1 ms sample, thread time, best of {args.repeat} x {args.samples} samples "
        "(the DDS transport not counted)"
    )
    print(f"{'node':<16} {'node path [us]':>15} {'core alone [us]':>16} {'ratio':>7}  core")
    for part, what in (
        ("controller", "SafetySupervisor.step (BSMC-NN)"),
        ("plant", "PlantCore.advance + sample"),
    ):
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(150 + os.getpid() % 50 + (part == "plant"))
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        cmd = [sys.executable, __file__, "--part", part, "--samples", str(args.samples)]
        cmd += ["--repeat", str(args.repeat)]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
        if out.returncode != 0:
            print(f"isp_{part}: failed\n{out.stderr[-2000:]}", file=sys.stderr)
            sys.exit(1)
        node_us, core_us = (float(x) for x in out.stdout.split()[-2:])
        print(
            f"{'isp_' + part:<16} {node_us:>15.1f} {core_us:>16.1f} {node_us / core_us:>7.2f}  "
            f"{what}"
        )


if __name__ == "__main__":
    main()
