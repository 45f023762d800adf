"""isp-graph: run one scenario on the three-node ROS 2 graph and print its metrics.

    isp-graph --scenario config/scenarios/case1.yaml [--mode lockstep|realtime]
              [--controller bsmc_nn] [--duration 5] [--out runs/graph]

Starts ``isp_plant``, ``isp_controller`` and ``isp_swing_table`` as separate
processes (each in its own process group) with ``--ros-args --params-file`` for
every default parameter file plus the scenario overlay, and ``isp_record`` (a
fourth process) to record their topics into a rosbag2 (MCAP) bag (``--record``, else
``<out>/bag``); the plant starts once the recorder is ready, the recorder closes the
bag after the plant's last ground-truth sample, and the launcher then stops the nodes
cleanly and prints the metrics table computed from the bag by the bag report's path
(``isp_core.cli.report``, ``isp_core.metrics``: the figures ``isp-sim`` gives). Ctrl-C
stops everything: SIGINT, then SIGTERM, then SIGKILL to each process group, with
bounded waits.

Executables are found in the environment the launcher runs in, never set up by it:
as ``ros2 run`` finds them in a sourced workspace (``AMENT_PREFIX_PATH`` ->
``share/ament_index/resource_index/packages/<pkg>`` -> ``<prefix>/lib/<pkg>/<exe>``),
else as the console scripts beside this interpreter (the activated ``.venv/bin``), else
on ``PATH``. The children inherit the launcher's environment unchanged.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

__all__ = [
    "NODES",
    "BagSummary",
    "GraphRun",
    "cpu_seconds",
    "driver_table",
    "find_executable",
    "graph_figures",
    "loop_delay_line",
    "main",
    "metrics_table",
    "node_command",
    "read_summary",
    "run_graph",
    "stop_process",
    "write_overrides",
]

#: (package, executable, node name) of the three nodes.
NODES: tuple[tuple[str, str, str], ...] = (
    ("isp_plant_node", "isp_plant", "isp_plant"),
    ("isp_controller_node", "isp_controller", "isp_controller"),
    ("isp_swing_table_node", "isp_swing_table", "isp_swing_table"),
)

#: Longest wait for isp_record to finish the bag once the last sample was published [s].
BAG_CLOSE_TIMEOUT_S = 30.0

#: --no-plant: a first gyro stamp past the run's end counts as the relay's own lateness,
#: not as a driver stamping from the wall clock, when it is no later than the relay's
#: age plus this [s] (a driver starts at k = 0 when the controller appears, after it).
RELAY_LATE_SLACK_S = 1.0

#: The shortest wall span a driver's pace is computed over [s].
MIN_PACE_SPAN_S = 0.1


# ----------------------------------------------------------------------------- executables
def find_executable(package: str, executable: str, env: Mapping[str, str] | None = None) -> Path:
    """Path of ``executable`` of ``package`` in the environment ``env`` (default: this one).

    Looked up as ``ros2 run`` does when ``AMENT_PREFIX_PATH`` holds the package (a
    sourced workspace or ROS installation); else the console script beside the running
    interpreter (``.venv/bin``, where ``pip install`` put it), else on ``PATH``.

    Raises
    ------
    FileNotFoundError
        With where it looked and how to set the environment up.
    """
    env = os.environ if env is None else env
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            exe = Path(prefix) / "lib" / package / executable
            if exe.is_file() and os.access(exe, os.X_OK):
                return exe
            raise FileNotFoundError(f"package '{package}' in {prefix} has no executable {exe}")
    beside = Path(sys.executable).parent / executable
    if beside.is_file() and os.access(beside, os.X_OK):
        return beside
    found = shutil.which(executable, path=env.get("PATH", os.defpath))
    if found:
        return Path(found)
    raise FileNotFoundError(
        f"package '{package}' not found in AMENT_PREFIX_PATH ({', '.join(prefixes) or 'empty'}) "
        f"and no '{executable}' beside {sys.executable} or on PATH; after `make build`, "
        "`source ros2_ws/install/setup.bash` or `source .venv/bin/activate`"
    )


def node_command(
    exe: Path, params_files: Sequence[Path], log_level: str | None = None
) -> list[str]:
    """Command line of one node: ``exe --ros-args --params-file f1 --params-file f2 ...``."""
    cmd = [str(exe), "--ros-args"]
    for f in params_files:
        cmd += ["--params-file", str(f)]
    if log_level:
        cmd += ["--log-level", log_level]
    return cmd


def write_overrides(path: Path, per_node: Mapping[str, Mapping[str, Any]]) -> Path:
    """Write launcher overrides as a params file, one section per node.

    A params file rather than ``-p``: with several ``--params-file``, rcl lets the
    files win over ``-p``, and a node's own section wins over ``/**`` whatever the
    file order; so the overrides go into each node's own section of the last file.
    """
    import yaml

    doc: dict[str, Any] = {}
    for node, values in per_node.items():
        tree: dict[str, Any] = {}
        for name, value in values.items():
            parts = name.split(".")
            cur = tree
            for part in parts[:-1]:
                cur = cur.setdefault(part, {})
            cur[parts[-1]] = value
        doc[node] = {"ros__parameters": tree}
    path.write_text(yaml.safe_dump(doc, sort_keys=True), encoding="utf-8")
    return path


def _yaml_value(text: str) -> Any:
    """A ``-p`` style value as YAML would read it (``2`` int, ``2.0`` float, ``true`` bool)."""
    import yaml

    return yaml.safe_load(text)


def stop_process(proc: subprocess.Popen[Any], grace_s: float = 3.0, term_s: float = 2.0) -> int:
    """Stop a child and its process group: SIGINT, then SIGTERM, then SIGKILL.

    Returns the exit code (negative: killed by that signal).
    """
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, term_s), (signal.SIGKILL, 2.0)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
    code = proc.wait(timeout=5.0)
    # the group may hold grandchildren: make sure nothing is left
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    return code


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of a running process (Linux /proc), NaN if unknown."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks = os.sysconf("SC_CLK_TCK")
        return (int(fields[11]) + int(fields[12])) / ticks
    except (OSError, ValueError, IndexError):
        return float("nan")


def _note_cpu(procs: Mapping[str, subprocess.Popen[Any]], cpu: dict[str, float]) -> None:
    """Each live process's CPU time into ``cpu`` [s]. It is readable only while the
    process lives (``poll()`` reaps it): the recorder ends the run by exiting, so its
    figure is the last reading taken before."""
    for name, proc in procs.items():
        if proc.poll() is None:
            cpu[name] = cpu_seconds(proc.pid)


# ----------------------------------------------------------------------------- no plant
class _DriverRelay:
    """``--no-plant``: watch the external driver's gyro and pace the swing table.

    The swing table publishes a window ahead of ``/clock``, which the plant would
    publish; without it this relay republishes the driver's gyro stamps as ``/clock``
    (the driver stamps sample ``k`` as ``k * dt``, docs/HARDWARE.md), every
    ``clock_every`` samples as the plant does (``ros.clock_every_steps``), not at 1 kHz,
    and the run's last.

    The mistakes a driver author makes show here, as ``error`` (the run then stops
    and exits non-zero): a gyro offered with a QoS the controller's RELIABLE reader
    cannot match (BEST_EFFORT, found with the incompatible-QoS event), and stamps
    off the sample grid or counted from the wall clock instead of the driver's start.
    """

    def __init__(
        self, node: Any, dt_ns: int, depth: int, n_steps: int, clock_every: int = 1
    ) -> None:
        from isp_ros_common.qos import clock_qos, reliable_qos
        from rclpy.event_handler import SubscriptionEventCallbacks
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu

        from isp_ros_common import topics

        self.dt_ns = dt_ns
        self.n_steps = n_steps
        self.clock_every = max(1, int(clock_every))
        self.last_k = -1
        self.received = 0  # gyro messages handled
        self.created_wall = time.monotonic()
        self.first_wall: float | None = None
        self.last_wall: float | None = None  # the last sample of the run
        self.error = ""  # a driver mistake that ends the run
        self._clock = Clock()
        self._pub = node.create_publisher(Clock, topics.CLOCK, clock_qos())
        self._topic = node.resolve_topic_name(topics.GYRO)
        node.create_subscription(
            Imu,
            topics.GYRO,
            self._on_gyro,
            reliable_qos(depth),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible),
        )

    def _on_incompatible(self, status: Any) -> None:
        from rclpy.qos import QoSPolicyKind

        try:
            policy = QoSPolicyKind(int(status.last_policy_kind)).name
        except ValueError:
            policy = str(status.last_policy_kind)
        if self.error:
            return
        if policy == "RELIABILITY":
            self.error = (
                f"{self._topic} is offered BEST_EFFORT; the controller needs RELIABLE "
                "(docs/HARDWARE.md, QoS)"
            )
        else:
            self.error = (
                f"{self._topic} is offered an incompatible QoS ({policy}; docs/HARDWARE.md)"
            )

    def _on_gyro(self, msg: Any) -> None:
        self.received += 1
        if self.first_wall is None:
            self.first_wall = time.monotonic()
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        k, rem = divmod(t_ns, self.dt_ns)
        if self.last_k >= self.n_steps:
            return  # the run is over; the driver's later samples are no mistake
        # past the end on the first sample: stamps not counted from the driver's start;
        # later (a driver that skipped ticks, a relay that lost samples) it ends the run
        if not self.error and (rem or (k > self.n_steps and self.last_k < 0)):
            waited_s = time.monotonic() - self.created_wall
            if not rem and t_ns * 1e-9 <= waited_s + RELAY_LATE_SLACK_S:
                # a stamp no further than this relay's own age: a driver that counted
                # from its start while this process did not run (a start-up stall),
                # not stamps from the wall clock
                self.error = (
                    f"the launcher's relay took its first {self._topic} sample only at "
                    f"stamp {t_ns * 1e-9:.3f} s, past the run's end "
                    f"({self.n_steps * self.dt_ns * 1e-9:g} s), {waited_s:.1f} s after it "
                    "subscribed: the run's samples went by while this process did not run "
                    "(starved of the CPU, or the machine froze), not a driver mistake"
                )
                return
            why = (
                f"off the {self.dt_ns} ns sample grid"
                if rem
                else "past the end of the run, so not counted from the driver's start"
            )
            self.error = (
                f"the driver's stamps are off the sample grid: {self._topic} stamp "
                f"{t_ns * 1e-9:.9f} s is {why}; stamp sample k as k * dt from the driver's "
                "start, not from the wall clock (docs/HARDWARE.md, Stamps)"
            )
            return
        # once per block of clock_every samples, and the run's end: a driver that skipped
        # ticks may never stamp the multiple of clock_every itself (then /clock, and the
        # swing table's window behind it, would stop short of the end)
        if k // self.clock_every > self.last_k // self.clock_every or (
            k >= self.n_steps > self.last_k
        ):
            self._clock.clock = msg.header.stamp
            self._pub.publish(self._clock)
        self.last_k = max(self.last_k, k)
        self.last_wall = time.monotonic()

    @property
    def pace(self) -> DriverPace:
        """The driver's samples so far and the wall time they spanned."""
        span = 0.0
        if self.first_wall is not None and self.last_wall is not None:
            span = self.last_wall - self.first_wall
        return DriverPace(self.received, max(self.last_k, -1) + 1, span)

    @classmethod
    def start(
        cls, params: Mapping[str, Any], dt_ns: int, n_steps: int, env: Mapping[str, str]
    ) -> _DriverRelay:
        """A relay on a node of its own (in ``env``'s ROS domain), spun by :meth:`spin`."""
        import rclpy
        from isp_ros_common.rt import set_fifo_priority, support_priority
        from isp_ros_common.spin import make_executor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        from isp_ros_common import topics

        domain = env.get("ROS_DOMAIN_ID", "")
        kwargs: dict[str, Any] = {"domain_id": int(domain)} if domain.isdigit() else {}
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO, **kwargs)
        node = Node("isp_graph_relay", namespace=topics.DEFAULT_NAMESPACE or None)
        relay = cls(
            node,
            dt_ns,
            int(params["ros.qos.sensor_depth"]),
            n_steps,
            int(params["ros.clock_every_steps"]),
        )
        relay._node = node
        relay._executor = make_executor()
        relay._executor.add_node(node)
        # /clock keeps up with nodes under SCHED_FIFO only if the relay is one too
        set_fifo_priority(support_priority(int(params["ros.realtime_priority"])))
        return relay

    def spin(self, timeout_s: float) -> None:
        """Handle everything that arrived, waiting at most ``timeout_s`` for the first.

        All of it, not one message per call: the launcher's loop polls the processes
        between calls, and a relay that takes one 1 kHz sample per loop falls behind
        the driver on a loaded machine (then /clock lags and the swing table stalls).
        """
        seen = self.received
        self._executor.spin_once(timeout_sec=timeout_s)
        for _ in range(1000):
            if self.received == seen:
                break
            seen = self.received
            self._executor.spin_once(timeout_sec=0.0)

    def close(self) -> None:
        """Destroy the node, shut rclpy down, back to normal scheduling."""
        import rclpy
        from isp_ros_common.rt import reset_scheduling

        reset_scheduling()
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        rclpy.try_shutdown()


# ----------------------------------------------------------------------------- the bag
@dataclass
class BagSummary:
    """What the run's bag holds beyond the metrics: counts, stamps, diagnostics.

    Sample indices ``k`` are stamps over the control period; the sensor and command
    stamps of samples past the run (an external driver goes on) are left out.
    """

    truth_k: list[int] = field(default_factory=list)
    truth_wall_s: list[float] = field(default_factory=list)  # reception, wall clock
    gyro_k: list[int] = field(default_factory=list)
    encoder_k: list[int] = field(default_factory=list)
    command_k: list[int] = field(default_factory=list)
    signals_k: list[int] = field(default_factory=list)
    signals: dict[str, list[np.ndarray]] = field(default_factory=dict)
    #: last values per status: a node's own by node name ("isp_plant"), others by their
    #: full name ("isp_controller: safety")
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)

    def sim_speed(self, dt_s: float) -> float:
        """Simulated seconds per wall second between the first and last truth sample."""
        if len(self.truth_k) < 2:
            return float("nan")
        wall = self.truth_wall_s[-1] - self.truth_wall_s[0]
        sim = (self.truth_k[-1] - self.truth_k[0]) * dt_s
        return sim / wall if wall > 0 else float("nan")


def read_summary(bag: Path, dt_ns: int, n_steps: int) -> BagSummary:
    """The :class:`BagSummary` of a closed bag of the graph (``isp_core.bag.BagReader``)."""
    from isp_core.bag import BagReader
    from isp_core.layout import multiarray_samples

    from isp_ros_common import topics

    def name(topic: str) -> str:
        return topic if topic.startswith("/") else "/" + topic

    def stamp_k(msg: Any) -> int:
        st = msg.header.stamp
        return (int(st.sec) * 1_000_000_000 + int(st.nanosec)) // dt_ns

    def blocks(msg: Any) -> list[tuple[float, dict[str, np.ndarray]]]:
        dims = [(str(d.label), int(d.size), int(d.stride)) for d in msg.layout.dim]
        data = np.asarray(msg.data, dtype=np.float64)
        return multiarray_samples(dims, int(msg.layout.data_offset), data)

    out = BagSummary()
    want = {
        name(t): t
        for t in (
            topics.TRUTH,
            topics.GYRO,
            topics.ENCODER,
            topics.TORQUE_COMMAND,
            topics.CONTROLLER_SIGNALS,
            topics.DIAGNOSTICS,
        )
    }
    with BagReader(bag) as reader:
        present = [t for t in want if t in reader.topics]
        truth_wall = {
            m.log_time_ns: m.publish_time_ns for m in reader.messages([name(topics.TRUTH)])
        }
        for topic, log_ns, msg in reader.decoded(present):
            kind = want[topic]
            if kind == topics.TRUTH:
                for t_s, _rows in blocks(msg):
                    out.truth_k.append(round(t_s * 1e9 / dt_ns))
                    out.truth_wall_s.append(truth_wall.get(log_ns, 0) * 1e-9)
            elif kind == topics.CONTROLLER_SIGNALS:
                for t_s, rows in blocks(msg):
                    k = round(t_s * 1e9 / dt_ns)
                    if k <= n_steps:
                        out.signals_k.append(k)
                        for key, value in rows.items():
                            out.signals.setdefault(key, []).append(value)
            elif kind == topics.DIAGNOSTICS:
                for st in msg.status:
                    # "isp_plant: /isp_plant" (a node's own) -> "isp_plant"; a node's
                    # other statuses keep their name ("isp_controller: safety")
                    node, _, rest = st.name.partition(":")
                    key = node if not rest.strip() or rest.strip().startswith("/") else st.name
                    out.diagnostics[key] = {kv.key: kv.value for kv in st.values}
            else:
                k = stamp_k(msg)
                if k <= n_steps:
                    {
                        topics.GYRO: out.gyro_k,
                        topics.ENCODER: out.encoder_k,
                        topics.TORQUE_COMMAND: out.command_k,
                    }[kind].append(k)
    if not out.command_k and "torque_sat_nm" in out.signals:
        out.command_k = list(out.signals_k)  # the command as sent, from the signals
    return out


# ----------------------------------------------------------------------------- run
class DriverPace(NamedTuple):
    """``--no-plant``: how fast the external driver delivered its samples (the relay's
    count, independent of the bag).

    Attributes
    ----------
    received : int
        Gyro messages received.
    steps : int
        Samples of the run's grid covered (highest stamp index + 1).
    span_s : float
        Wall time from the first to the last sample of the run [s].
    """

    received: int
    steps: int
    span_s: float

    def rate_hz(self) -> float:
        """Samples of the grid per wall second; NaN over less than
        ``MIN_PACE_SPAN_S`` (a burst of queued samples says nothing of the pace)."""
        return (self.steps - 1) / self.span_s if self.span_s >= MIN_PACE_SPAN_S else math.nan


@dataclass
class GraphRun:
    """Outcome of :func:`run_graph`."""

    ok: bool
    message: str
    exit_codes: dict[str, int]
    bag: Path
    n_steps: int
    wall_s: float
    log_dir: Path
    params: dict[str, Any]
    cpu_s: dict[str, float] = field(default_factory=dict)
    summary: BagSummary = field(default_factory=BagSummary)
    driver: DriverPace | None = None  # --no-plant only


#: How long the launcher lets the last samples of an external driver's run reach the bag
#: before it closes it (longer than Fast DDS's 3 s heartbeat, which re-sends a lost one) [s].
DRAIN_QUIET_S = 4.0

#: How long the recorder may take to close the bag after SIGINT before SIGTERM (it
#: flushes its queue and writes the MCAP summary; a stalled machine took over 3 s) [s].
RECORDER_CLOSE_S = 20.0


def _stop_node(name: str, proc: subprocess.Popen[Any]) -> int:
    """:func:`stop_process` for a node of the graph; SIGINT makes ``isp_record`` close the
    bag, the run's data, so it gets ``RECORDER_CLOSE_S`` for that on a slow machine."""
    if name == "isp_record":
        return stop_process(proc, grace_s=RECORDER_CLOSE_S)
    return stop_process(proc)


def _scenario_params(files: Sequence[Path], scenario: Path | None) -> dict[str, Any]:
    """Merged parameters of all three nodes (for run length, limits and metrics).

    A scenario that sets a name no node reads where it stands (a typo) is refused.
    """
    from isp_core.config import check_params_file, known_names, load_node_params

    if scenario is not None:
        check_params_file(scenario, known_names(files))
    merged: dict[str, Any] = {}
    for _, _, name in reversed(NODES):
        merged.update(load_node_params(name, files, [scenario] if scenario else []))
    return merged


def _record_topics(full: bool, record_all: bool) -> list[str] | None:
    """``isp_record --topics``: None (every graph topic) for a full bag; else what the
    metrics need (the command as sent comes with the controller signals: one reader less
    on the command topic, whose publish is on the control step's path)."""
    from isp_ros_common import topics

    if full:
        return None
    names = [topics.TRUTH, topics.REFERENCE, topics.BASE_MOTION, topics.CONTROLLER_SIGNALS]
    names.append(topics.DIAGNOSTICS)
    if record_all:
        names += [topics.TORQUE_COMMAND, topics.GYRO, topics.ENCODER]
    return names


def run_graph(
    scenario: Path | None,
    *,
    mode: str = "lockstep",
    controller: str | None = None,
    duration_s: float | None = None,
    log_dir: Path,
    extra_params: Mapping[str, str] | None = None,
    timeout_s: float | None = None,
    log_level: str | None = None,
    echo: IO[str] | None = None,
    record_all: bool = False,
    no_plant: bool = False,
    external_driver_timeout_s: float = 30.0,
    bag_dir: Path | None = None,
    bag_compression: str = "zstd",
    env: Mapping[str, str] | None = None,
) -> GraphRun:
    """Start the graph and its recorder, run until the bag is closed, stop it.

    Parameters
    ----------
    scenario : path or None
        Scenario overlay (params file) applied after the defaults.
    mode : {"lockstep", "realtime"}
    controller : str, optional
        Controller ``type`` override.
    duration_s : float, optional
        Overrides ``scenario.duration_s`` on every node.
    log_dir : path
        Where each node's output goes (``<node>.log``), and the bag without ``bag_dir``.
    extra_params : mapping, optional
        More ``-p name:=value`` for every node.
    timeout_s : float, optional
        Wall-time limit of the whole run (default from the duration and mode).
    log_level : str, optional
        ROS log level of the nodes.
    echo : text stream, optional
        Progress lines go there.
    record_all : bool
        Also record the torque commands (else they come from the controller signals'
        ``torque_sat_nm``, the same values) and the gyro and encoder samples.
    no_plant : bool
        Real time only: do not start ``isp_plant``; an external driver provides
        gyro, encoder and takes the torque commands (docs/HARDWARE.md). The run ends
        when the driver's gyro stamp reaches the duration; there is no ground truth.
    external_driver_timeout_s : float
        With ``no_plant``: longest wait for the driver's first gyro sample [s].
    bag_dir : path, optional
        Record every topic of the graph into this rosbag2 (MCAP) directory; without it
        the bag goes to ``log_dir / "bag"`` with the topics the metrics need.
    bag_compression : {"zstd", "lz4", "none"}
        Chunk compression of the bag.
    env : mapping, optional
        Environment of the processes (default: this process's, unchanged).
    """
    from isp_core.config import default_files, known_names, split_by_node
    from isp_ros_common import topics

    if mode not in ("lockstep", "realtime"):
        raise ValueError(f"mode must be lockstep or realtime, got {mode!r}")
    if no_plant and mode != "realtime":
        raise ValueError("--no-plant needs --mode realtime (a real driver cannot lock-step)")
    if no_plant and bag_dir is not None:
        raise ValueError("--record needs the simulated plant (its last truth sample ends it)")
    env = dict(os.environ if env is None else env)
    files = default_files()
    params = _scenario_params(files, scenario)
    if duration_s is not None:
        params["scenario.duration_s"] = float(duration_s)
    rate = float(params["timing.control_rate_hz"])
    dt_ns = round(1e9 / rate)
    n_steps = round(float(params["scenario.duration_s"]) / (1.0 / rate))
    overrides: dict[str, Any] = {
        "ros.time_mode": mode,
        "use_sim_time": mode == "lockstep",
    }
    if duration_s is not None:
        overrides["scenario.duration_s"] = float(duration_s)
    extras = {k: _yaml_value(v) for k, v in (extra_params or {}).items()}
    params.update(extras)
    # Plant and swing table start only once isp_record is ready, so no sample is missed;
    # an external driver does not wait for it (the recorder's ready needs the truth topic).
    wait = {"ros.wait_for_recorder": not no_plant}
    # each -p goes to the nodes that read it (a name no node reads is refused); the
    # recorder gating above stays the launcher's
    own = split_by_node(extras, known_names(files))
    per_node = {name: {**overrides, **own[name], **wait} for _, _, name in NODES}
    if controller:
        per_node["isp_controller"]["type"] = controller
    log_dir.mkdir(parents=True, exist_ok=True)
    over_file = write_overrides(log_dir / "launch_overrides.yaml", per_node)
    all_files = [*files, *([scenario] if scenario else []), over_file]
    if timeout_s is None:
        sim = float(params["scenario.duration_s"])
        timeout_s = 60.0 + (10.0 * sim if mode == "lockstep" else 2.0 * sim)
    bag = bag_dir if bag_dir is not None else log_dir / "bag"
    if bag_dir is None and bag.is_dir():
        shutil.rmtree(bag)  # the launcher's own bag of an earlier run in the same --out

    rec_cmd = [str(find_executable("isp_recorder", "isp_record", env)), "-o", str(bag)]
    rec_cmd += ["--compression", bag_compression]
    names = _record_topics(bag_dir is not None, record_all or no_plant)
    if names is not None:
        rec_cmd += ["--topics", *names]
    if not no_plant:
        # truth goes in blocks of ros.block_steps samples (the last one may be short)
        block = int(params["ros.block_steps"])
        rec_cmd += ["--stop-after", f"{topics.TRUTH}:{-(-(n_steps + 1) // block)}"]
    if no_plant or mode == "realtime":
        # a support process (as the relay and the swing table): on the wall clock it must
        # not delay the plant or controller (or an external driver under normal
        # scheduling) on two cores; the writers' history covers its lag. In lock-step
        # the emulated time waits, and at the nodes' priority it loses nothing.
        from isp_ros_common.rt import support_priority

        prio = support_priority(int(params["ros.realtime_priority"]))
        rec_cmd += ["--realtime-priority", str(prio)]
    for f in all_files:
        rec_cmd += ["--params-file", str(f)]
    rec_cmd += ["--ros-args", "-p", f"use_sim_time:={'true' if mode == 'lockstep' else 'false'}"]
    commands = {"isp_record": rec_cmd}
    for pkg, exe_name, name in NODES:
        if not (no_plant and name == "isp_plant"):
            commands[name] = node_command(find_executable(pkg, exe_name, env), all_files, log_level)

    interrupted: dict[str, int | None] = {"sig": None}

    def _on_signal(signum: int, _frame: object) -> None:
        interrupted["sig"] = signum

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: dict[str, subprocess.Popen[Any]] = {}
    logs: list[IO[bytes]] = []
    codes: dict[str, int] = {}
    cpu: dict[str, float] = {}
    ok, message = False, ""
    t0 = time.monotonic()
    relay: _DriverRelay | None = None
    try:
        if no_plant:  # first: it must see the driver's first samples, as the controller
            relay = _DriverRelay.start(params, dt_ns, n_steps, env)
        for name, cmd in commands.items():
            log = open(log_dir / f"{name}.log", "wb")
            logs.append(log)
            procs[name] = subprocess.Popen(
                cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        if echo:
            print(
                f"isp-graph: {mode}, {n_steps} steps, nodes started (logs in {log_dir}); "
                f"recording into {bag}",
                file=echo,
                flush=True,
            )
        recorder = procs["isp_record"]
        t_done: float | None = None
        while True:
            if relay is not None and t_done is None:
                relay.spin(0.05)
            else:
                time.sleep(0.05)  # polling the processes (the recorder ends the run)
            _note_cpu(procs, cpu)
            if interrupted["sig"] is not None:
                message = "interrupted"
                break
            if relay is not None and t_done is not None:
                if time.monotonic() - t_done >= DRAIN_QUIET_S:
                    codes["isp_record"] = _stop_node("isp_record", recorder)
                    ok, message = codes["isp_record"] == 0, "run complete"
                    break
            elif relay is not None:
                if relay.error:
                    message = f"external driver: {relay.error}"
                    break
                if relay.first_wall is None and time.monotonic() - t0 > external_driver_timeout_s:
                    message = (
                        f"no external driver: no sample on {topics.GYRO} within "
                        f"{external_driver_timeout_s:g} s (--no-plant)"
                    )
                    break
                if relay.last_k >= n_steps:
                    t_done = time.monotonic()  # the last samples may still be on their way
            if recorder.poll() == 0 and relay is None:
                # isp_record closed the bag after the plant's last truth sample
                ok, message = True, "run complete"
                break
            dead = {n: p.poll() for n, p in procs.items() if p.poll() is not None}
            if dead:
                name, code = next(iter(dead.items()))
                message = f"{name} exited early with code {code} (see {log_dir / (name + '.log')})"
                break
            if time.monotonic() - t0 > timeout_s:
                message = f"timed out after {timeout_s:g} s (the bag was not closed)"
                break
    finally:
        _note_cpu(procs, cpu)
        for name, proc in procs.items():
            if name not in codes:
                codes[name] = _stop_node(name, proc)
        for log in logs:
            log.close()
        if relay is not None:
            relay.close()
        for s, h in old.items():
            signal.signal(s, h)
    bad = {n: c for n, c in codes.items() if c != 0}
    if ok and bad:
        ok, message = False, f"run complete but nodes exited with {bad}"
    summary = BagSummary()
    if ok:
        summary = read_summary(bag, dt_ns, n_steps)
        if not summary.command_k:
            ok, message = False, "run complete but the controller sent 0 commands"
    params.update({"ros.time_mode": mode})
    if controller:
        params["type"] = controller
    wall = time.monotonic() - t0
    pace = relay.pace if relay is not None else None
    return GraphRun(ok, message, codes, bag, n_steps, wall, log_dir, params, cpu, summary, pace)


# ----------------------------------------------------------------------------- metrics
def graph_figures(run: GraphRun) -> tuple[dict[str, Any], dict[str, int]]:
    """Per-axis ``isp_core.metrics.Metrics`` of a run, from its bag, and the gaps.

    The bag report's path (``isp_core.cli.report.read_bag`` + ``bag_figures``: the
    figures ``isp-sim`` gives on the same data, the window by
    ``isp_core.metrics.default_transient_s``). A real-time recording may miss a
    command or a reference sample: the one before is held (as the plant holds the
    newest command), and ``missing`` counts them.

    Returns
    -------
    figures : dict
        ``{"elevation": Metrics, "azimuth": Metrics}``.
    missing : dict
        ``{"commands": int, "reference": int, "samples": int}``.
    """
    from isp_core.cli.report import bag_figures, read_bag
    from isp_core.simulation import AXES

    bag_run = read_bag(run.bag, hold_gaps=True)
    figures = bag_figures(bag_run, (0, 1))
    return {AXES[a]: m for a, m in figures.metrics.items()}, bag_run.missing


def metrics_table(run: GraphRun) -> str:
    """The metrics table of the run (isp_core.metrics.format_table), with a line
    counting the samples whose command (or reference) did not reach the bag."""
    from isp_core.metrics import format_table

    ctrl = str(run.params.get("type", "controller"))
    figures, missing = graph_figures(run)
    named = {f"{ctrl} {axis}": m for axis, m in figures.items()}
    note = ""
    if missing["commands"] or missing["reference"]:
        note = (
            f"\n{missing['commands']} of {missing['samples']} samples without a recorded "
            f"command, {missing['reference']} without a reference (the one before held in"
            " the torque figures; the LOS figures are the plant's ground truth)"
        )
    return format_table(named, style="text") + note


def driver_table(run: GraphRun) -> str:
    """``--no-plant``: what the controller saw of the driver (no ground truth there).

    Samples and commands counted on the stamps, the controller's own tracking-error
    estimate ``z1`` (LOS estimate from the gyro minus the reference) after the metrics
    window start (``isp_core.metrics.default_transient_s``), the share of those steps
    whose designed torque exceeded the limit and the final safety state.
    """
    from isp_core.metrics import default_transient_s

    rec = run.summary
    n = run.n_steps
    rate = float(run.params["timing.control_rate_hz"])
    lines = [
        f"driver samples: gyro {len(set(rec.gyro_k))} of {n + 1}, encoder "
        f"{len(set(rec.encoder_k))}; controller steps (signals) {len(rec.signals_k)}, "
        f"commands {len(rec.command_k)}"
    ]
    ks = np.asarray(rec.signals_k)
    if len(ks):
        late = ks / rate >= default_transient_s(run.params, n / rate)
        z1 = np.asarray(rec.signals["z1"]).reshape(-1, 2)[late]
        tc = np.asarray(rec.signals["torque_cmd_nm"]).reshape(-1, 2)[late]
        lim = float(run.params["motor.torque_limit_nm"])
        state = np.asarray(rec.signals["safety_state"]).reshape(-1, 2)[-1, 0]
        names = {-1: "disabled", 0: "NORMAL", 1: "RECOVERING", 2: "FALLBACK", 3: "HOLDING"}
        names[4] = "FAULT"
        if len(z1):
            rms = 1e3 * np.sqrt(np.mean(z1**2, axis=0))
            peak = 1e3 * np.max(np.abs(z1), axis=0)
            sat = 100.0 * float(np.mean(np.any(np.abs(tc) > lim, axis=1)))
            lines.append(
                f"estimated tracking error z1 after the transient [mrad]: elevation RMS "
                f"{rms[0]:.4g} peak {peak[0]:.4g}, azimuth RMS {rms[1]:.4g} peak {peak[1]:.4g}; "
                f"designed torque beyond the limit {sat:.3g} % of the steps"
            )
        lines.append(f"safety state at the end: {names.get(int(state), str(state))}")
    return "\n".join(lines)


def loop_delay_line(run: GraphRun) -> str | None:
    """Real time: how old the commands the drive ran on were and whether the controller
    noticed (the plant's age counts, the controller's drive echo and lag fallbacks; SAFETY.md
    "Drive echo"), or None when no real-time diagnostics were recorded."""
    from isp_core.timing import DELAY_MARGIN_PERIODS

    diag = run.summary.diagnostics
    ctrl, safety = diag.get("isp_controller", {}), diag.get("isp_controller: safety", {})
    plant = diag.get("isp_plant", {})
    if ctrl.get("time_mode") != "realtime" or "command_age_max_periods" not in ctrl:
        return None
    parts = []
    if "applied_command_age_steps" in plant:
        parts.append(
            f"the plant ran {plant.get('steps_beyond_delay_margin')} steps on commands "
            f"{DELAY_MARGIN_PERIODS[0]} or more periods old (steps by age 0-4, 5+: "
            f"{plant['applied_command_age_steps']})"
        )
    parts.append(
        f"the controller's drive echo: oldest command applied {ctrl['command_age_max_periods']}"
        f" periods, {ctrl.get('drive_echoes_matched')} echoes matched, "
        f"{ctrl.get('drive_echoes_unmatched')} unmatched"
    )
    if safety:
        parts.append(f"{safety.get('lag_fallbacks', '0')} lag fallbacks")
    return "loop delay: " + "; ".join(parts)


def _summary(run: GraphRun) -> str:
    rec = run.summary
    dt_s = 1.0 / float(run.params["timing.control_rate_hz"])
    # (a process that ended by itself, as isp_record does, has no figure left to read)
    cpu = ", ".join(f"{n} {c:.1f}" for n, c in run.cpu_s.items() if c == c)
    if not rec.truth_k:  # --no-plant: the driver's stamps, no ground truth
        pace = ""
        if run.driver is not None:
            # the relay's own count: there even when the bag could not be read
            d = run.driver
            pace = (
                f" (relay: {d.received} received, {d.steps} of the grid in {d.span_s:.1f} s "
                f"wall, {d.rate_hz():.0f} Hz of {1.0 / dt_s:.0f})"
            )
        return (
            f"{run.message}: {len(set(rec.gyro_k))}/{run.n_steps + 1} gyro samples from the "
            f"driver in the bag{pace}, {len(rec.command_k)} commands, {run.wall_s:.1f} s wall; "
            f"exit codes {run.exit_codes}; CPU s {cpu}"
        )
    return (
        f"{run.message}: {len(rec.truth_k)}/{run.n_steps + 1} truth samples, "
        f"{len(rec.command_k)} commands, {run.wall_s:.1f} s wall for {run.n_steps * dt_s:g} s "
        f"simulated ({rec.sim_speed(dt_s):.2f}x real time while running); "
        f"exit codes {run.exit_codes}; CPU s {cpu}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (``isp-graph``)."""
    ap = argparse.ArgumentParser(prog="isp-graph", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, help="scenario overlay (params file)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--controller", help="controller type (smc, bsmc, bsmc_nn, pid, adrc)")
    ap.add_argument("--duration", type=float, help="override scenario.duration_s [s]")
    ap.add_argument(
        "--out", type=Path, help="directory for node logs and the bag (<out>/bag without --record)"
    )
    ap.add_argument("--timeout", type=float, help="wall-time limit of the run [s]")
    ap.add_argument(
        "--no-plant",
        action="store_true",
        help="real time with an external driver instead of isp_plant (docs/HARDWARE.md)",
    )
    ap.add_argument(
        "--external-driver-timeout",
        type=float,
        default=30.0,
        help="with --no-plant: longest wait for the driver's first gyro sample [s]",
    )
    ap.add_argument(
        "--record",
        type=Path,
        metavar="BAG_DIR",
        help="record every topic of the graph into this rosbag2 (MCAP) bag (docs/BAGS.md; "
        "without it <out>/bag holds what the metrics need)",
    )
    ap.add_argument(
        "--compression",
        choices=("zstd", "lz4", "none"),
        default="zstd",
        help="chunk compression of the bag",
    )
    ap.add_argument("--log-level", help="ROS log level of the nodes (debug, info, warn, ...)")
    ap.add_argument(
        "--record-all",
        action="store_true",
        help="also record the torque commands and the gyro and encoder samples",
    )
    ap.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra parameter for the nodes that read it (repeatable; one no node reads is "
        "refused)",
    )
    args = ap.parse_args(argv)
    if args.scenario is not None and not args.scenario.is_file():
        ap.error(f"scenario file not found: {args.scenario}")
    extra: dict[str, str] = {}
    for item in args.param:
        name, sep, value = item.partition(":=")
        if not sep:
            ap.error(f"-p expects NAME:=VALUE, got {item!r}")
        extra[name] = value
    out = args.out or Path("runs") / time.strftime("graph-%Y%m%d-%H%M%S")
    from isp_core.config import ConfigError

    try:
        run = run_graph(
            args.scenario.resolve() if args.scenario else None,
            mode=args.mode,
            controller=args.controller,
            duration_s=args.duration,
            log_dir=out,
            extra_params=extra,
            timeout_s=args.timeout,
            log_level=args.log_level,
            echo=sys.stdout,
            record_all=args.record_all or args.no_plant,
            no_plant=args.no_plant,
            external_driver_timeout_s=args.external_driver_timeout,
            bag_dir=args.record,
            bag_compression=args.compression,
        )
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        print(f"isp-graph: error: {exc}", file=sys.stderr)
        return 2
    print(_summary(run))
    if args.record is not None and run.ok:
        print(f"isp-graph: bag of the run: {args.record}")
    if run.message == "interrupted":
        return 130
    if not run.ok:
        for name in run.exit_codes:
            log = out / f"{name}.log"
            if log.is_file():
                tail = log.read_text(errors="replace").splitlines()[-8:]
                print(f"--- {name} (last lines) ---", *tail, sep="\n", file=sys.stderr)
        return 1
    delay = loop_delay_line(run)
    if args.no_plant:  # no ground truth without the plant: what the controller saw
        print(driver_table(run))
        if delay:
            print(delay)
        return 0
    try:
        print(metrics_table(run))
    except (ImportError, ValueError, OSError) as exc:
        print(f"isp-graph: no metrics table: {exc}", file=sys.stderr)
        return 1
    if delay:
        print(delay)
    return 0


if __name__ == "__main__":
    sys.exit(main())
