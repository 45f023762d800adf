"""isp-graph: run one scenario on the three-node ROS 2 graph and print its metrics.

    isp-graph --scenario config/scenarios/case1.yaml [--mode lockstep|realtime]
              [--controller bsmc_nn] [--duration 5] [--out runs/graph]

Starts ``isp_plant``, ``isp_controller`` and ``isp_swing_table`` as separate
processes (each in its own process group) with ``--ros-args --params-file`` for
every default parameter file plus the scenario overlay, records the ground truth,
torque commands and controller signals from their topics, stops the nodes cleanly
when the plant published its last sample, and prints the metrics table computed
from the recording (``isp_core.metrics``). Ctrl-C stops everything: SIGINT, then
SIGTERM, then SIGKILL to each process group, with bounded waits.

Executables are found as ``ros2 run`` finds them: ``AMENT_PREFIX_PATH`` ->
``share/ament_index/resource_index/packages/<pkg>`` -> ``<prefix>/lib/<pkg>/<exe>``.
Without ``AMENT_PREFIX_PATH`` the repository's ``ros2_ws/install`` is used and the
children get the environment sourcing its ``setup.bash`` would give.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "NODES",
    "GraphRun",
    "Recording",
    "find_executable",
    "main",
    "node_command",
    "run_graph",
    "stop_process",
    "workspace_env",
]

#: (package, executable, node name) of the three nodes.
NODES: tuple[tuple[str, str, str], ...] = (
    ("isp_plant_node", "isp_plant", "isp_plant"),
    ("isp_controller_node", "isp_controller", "isp_controller"),
    ("isp_swing_table_node", "isp_swing_table", "isp_swing_table"),
)

#: Longest wait for isp_record to finish the bag once the last sample was published [s].
BAG_CLOSE_TIMEOUT_S = 30.0

REPO_ROOT = Path(__file__).resolve().parents[1]  # isp_bringup/ -> repository (source tree)


def _repo_install() -> Path:
    """The workspace install dir: next to the source tree (symlink installs resolve here)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / "ros2_ws" / "install"
        if cand.is_dir():
            return cand
    return REPO_ROOT / "ros2_ws" / "install"


# ----------------------------------------------------------------------------- environment
def _apply_dsv(env: dict[str, str], prefix: Path, dsv: Path, seen: set[Path]) -> None:
    """Apply one colcon ``.dsv`` file (what ``setup.bash`` sources) to ``env``."""
    if dsv in seen or not dsv.is_file():
        return
    seen.add(dsv)
    for line in dsv.read_text(encoding="utf-8").splitlines():
        parts = line.strip().split(";")
        if len(parts) < 2:
            continue
        kind, rest = parts[0], parts[1:]
        if kind == "source":
            target = Path(rest[0])
            target = target if target.is_absolute() else prefix / target
            if target.suffix == ".dsv":
                _apply_dsv(env, prefix, target.resolve(), seen)
        elif kind in ("prepend-non-duplicate", "prepend-non-duplicate-if-exists"):
            name = rest[0]
            values = [v for v in rest[1:] if v != ""] or [""]
            for value in values:
                path = Path(value) if os.path.isabs(value) else prefix / value if value else prefix
                if kind.endswith("if-exists") and not path.exists():
                    continue
                current = [p for p in env.get(name, "").split(os.pathsep) if p]
                if str(path) not in current:
                    env[name] = os.pathsep.join([str(path), *current])
        elif kind == "set" and len(rest) >= 2:
            env[rest[0]] = rest[1]


def workspace_env(install: Path, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment after sourcing ``install/setup.bash`` (colcon isolated layout).

    Applies each package's ``share/<pkg>/package.dsv`` (AMENT_PREFIX_PATH, PYTHONPATH
    and the develop-mode PYTHONPATH of ``--symlink-install``).
    """
    env = dict(os.environ if base is None else base)
    seen: set[Path] = set()
    pkgs = sorted(p for p in install.iterdir() if (p / "share" / p.name / "package.dsv").is_file())
    for pkg in pkgs:
        _apply_dsv(env, pkg, pkg / "share" / pkg.name / "package.dsv", seen)
    return env


def find_executable(package: str, executable: str, env: Mapping[str, str]) -> Path:
    """Path of ``executable`` of ``package``, looked up as ``ros2 run`` does.

    Raises
    ------
    FileNotFoundError
        With the prefixes searched and a hint to build the workspace.
    """
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            exe = Path(prefix) / "lib" / package / executable
            if exe.is_file() and os.access(exe, os.X_OK):
                return exe
            raise FileNotFoundError(f"package '{package}' in {prefix} has no executable {exe}")
    raise FileNotFoundError(
        f"package '{package}' not found in AMENT_PREFIX_PATH ({', '.join(prefixes) or 'empty'}); "
        "build the workspace first: cd ros2_ws && colcon build --symlink-install"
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


# ----------------------------------------------------------------------------- recording
@dataclass
class Recording:
    """What crossed the topics, indexed by sample ``k``."""

    n_steps: int
    truth: dict[int, tuple[float, dict[str, np.ndarray]]] = field(default_factory=dict)
    command: dict[int, np.ndarray] = field(default_factory=dict)
    signals: dict[int, tuple[float, dict[str, np.ndarray]]] = field(default_factory=dict)
    truth_wall: dict[int, float] = field(default_factory=dict)  # arrival [s, monotonic]
    reference: dict[int, np.ndarray] = field(default_factory=dict)  # angle (2,)
    base_rate: dict[int, np.ndarray] = field(default_factory=dict)  # omega_B (3,)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)  # last, per node
    gyro_k: list[int] = field(default_factory=list)  # stamps of the sensor samples seen
    encoder_k: list[int] = field(default_factory=list)

    def sim_speed(self) -> float:
        """Simulated seconds per wall second between the first and last truth sample."""
        ks = sorted(self.truth_wall)
        if len(ks) < 2:
            return float("nan")
        wall = self.truth_wall[ks[-1]] - self.truth_wall[ks[0]]
        sim = self.truth[ks[-1]][0] - self.truth[ks[0]][0]
        return sim / wall if wall > 0 else float("nan")

    @property
    def complete(self) -> bool:
        """The plant's last sample (k = n_steps) arrived."""
        return self.n_steps in self.truth

    def arrays(self) -> dict[str, np.ndarray]:
        """Dense arrays over the truth samples received: ``t_s`` (K,), quantities (K, 2)."""
        ks = sorted(self.truth)
        out: dict[str, np.ndarray] = {"k": np.array(ks, dtype=np.int64)}
        out["t_s"] = np.array([self.truth[k][0] for k in ks])
        if ks:
            for name in self.truth[ks[0]][1]:
                out[name] = np.array([self.truth[k][1][name] for k in ks])
        kc = sorted(self.command)
        out["command_k"] = np.array(kc, dtype=np.int64)
        out["command_nm"] = np.array([self.command[k] for k in kc]).reshape(-1, 2)
        kr = sorted(self.reference)
        out["reference_k"] = np.array(kr, dtype=np.int64)
        out["reference_rad"] = np.array([self.reference[k] for k in kr]).reshape(-1, 2)
        kb = sorted(self.base_rate)
        out["base_k"] = np.array(kb, dtype=np.int64)
        out["base_rate_rad_s"] = np.array([self.base_rate[k] for k in kb]).reshape(-1, 3)
        out["gyro_k"] = np.array(self.gyro_k, dtype=np.int64)
        out["encoder_k"] = np.array(self.encoder_k, dtype=np.int64)
        ksig = sorted(self.signals)
        out["signals_k"] = np.array(ksig, dtype=np.int64)
        if ksig:
            for name in self.signals[ksig[0]][1]:
                out["signal_" + name] = np.array([self.signals[k][1][name] for k in ksig])
        return out


def _make_recorder(
    rec: Recording, dt_ns: int, depth: int, record_all: bool, wait_for_bag: bool = False
) -> Any:
    from diagnostic_msgs.msg import DiagnosticArray
    from isp_core.kinematics import JOINT_NAMES
    from isp_ros_common.convert import joint_vector
    from isp_ros_common.qos import reliable_qos
    from rclpy.node import Node
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Empty, Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from isp_ros_common import topics, wire

    node = Node("isp_graph_recorder", namespace=topics.DEFAULT_NAMESPACE or None)
    # raw CDR (isp_ros_common.wire): the recorder shares the two cores with the graph
    raw = wire.use_fast()
    read_multiarray = wire.read_multiarray

    def on_truth(msg: Float64MultiArray) -> None:
        now = time.monotonic()
        for t_s, rows in read_multiarray(msg):  # a block of samples
            k = round(t_s * 1e9 / dt_ns)
            rec.truth[k] = (t_s, rows)
            rec.truth_wall[k] = now

    def on_signals(msg: Float64MultiArray) -> None:
        for t_s, rows in read_multiarray(msg):
            k = round(t_s * 1e9 / dt_ns)
            rec.signals[k] = (t_s, rows)
            if not record_all:
                # torque_sat_nm is the command as sent, the same doubles: one reader less
                # on the command topic, whose publish is on the control step's path
                rec.command[k] = rows["torque_sat_nm"]

    def on_command(msg: JointState) -> None:
        data = wire.read_joint_state(msg)
        effort = joint_vector(data, "effort", JOINT_NAMES)  # type: ignore[arg-type]
        if effort is not None:
            rec.command[data.stamp_ns // dt_ns] = effort.reshape(2)

    def on_reference(msg: JointTrajectory) -> None:
        samples = wire.reference_samples(wire.read_joint_trajectory(msg), JOINT_NAMES)
        for t_ns, angle, _rate, _accel in samples or ():
            rec.reference[t_ns // dt_ns] = angle.reshape(2)

    def on_base(msg: Imu) -> None:
        rec.base_rate[wire.stamp_ns(msg) // dt_ns] = np.array(wire.read_imu(msg).angular_velocity)

    def on_gyro(msg: Imu) -> None:
        rec.gyro_k.append(wire.stamp_ns(msg) // dt_ns)

    def on_encoder(msg: JointState) -> None:
        rec.encoder_k.append(wire.stamp_ns(msg) // dt_ns)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            rec.diagnostics[st.name.split(":")[0]] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, 10)
    qos = reliable_qos(depth)
    # What the metrics need; the sensor stamps and controller signals only on request
    # (each subscription costs CPU the two-core graph is short of).
    subs = [
        node.create_subscription(JointTrajectory, topics.REFERENCE, on_reference, qos, raw=raw),
        node.create_subscription(Imu, topics.BASE_IMU, on_base, qos, raw=raw),
        node.create_subscription(Float64MultiArray, topics.TRUTH, on_truth, qos, raw=raw),
    ]
    subs.append(
        node.create_subscription(
            Float64MultiArray, topics.CONTROLLER_SIGNALS, on_signals, qos, raw=raw
        )
    )
    if record_all:
        subs += [
            node.create_subscription(JointState, topics.TORQUE_COMMAND, on_command, qos, raw=raw),
            node.create_subscription(Imu, topics.GYRO, on_gyro, qos, raw=raw),
            node.create_subscription(JointState, topics.ENCODER, on_encoder, qos, raw=raw),
        ]
    ready: list[Any] = []
    matched_since: dict[str, float] = {}

    def check_ready() -> None:
        # Announce readiness (a publisher the plant waits for) only once every
        # subscription matched its publisher: samples sent before would be lost.
        # With a bag recorder (isp_record), also wait for its own ready publisher, so the
        # plant, which waits for ours, starts only once the bag misses nothing either.
        # And only after topics.RECORDER_READY_SETTLE_S (as isp_record).
        bag_ready = not wait_for_bag or node.count_publishers(topics.RECORDER_READY) > 0
        now = time.monotonic()
        if not (bag_ready and all(sub.get_publisher_count() > 0 for sub in subs)):
            matched_since.clear()
            return
        first = matched_since.setdefault("t", now)
        if not ready and now - first >= topics.RECORDER_READY_SETTLE_S:
            ready.append(node.create_publisher(Empty, topics.RECORDER_READY, 1))

    node.check_ready = check_ready  # type: ignore[attr-defined]
    return node


# ----------------------------------------------------------------------------- no plant
class _DriverRelay:
    """``--no-plant``: watch the external driver's gyro and pace the swing table.

    The swing table publishes a window ahead of ``/clock``, which the plant would
    publish; without it this relay republishes the driver's gyro stamps as ``/clock``
    (the driver stamps sample ``k`` as ``k * dt``, docs/HARDWARE.md), every
    ``clock_every`` samples as the plant does (``ros.clock_every_steps``), not at 1 kHz.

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
        self.first_wall: float | None = None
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
        if self.first_wall is None:
            self.first_wall = time.monotonic()
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        k, rem = divmod(t_ns, self.dt_ns)
        if not self.error and (rem or k > self.n_steps):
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
        self.last_k = max(self.last_k, k)
        if k % self.clock_every == 0:
            self._clock.clock = msg.header.stamp
            self._pub.publish(self._clock)


# ----------------------------------------------------------------------------- run
@dataclass
class GraphRun:
    """Outcome of :func:`run_graph`."""

    ok: bool
    message: str
    exit_codes: dict[str, int]
    recording: Recording
    wall_s: float
    log_dir: Path
    params: dict[str, Any]
    cpu_s: dict[str, float] = field(default_factory=dict)


#: Longest the launcher waits after the plant's last sample for queued samples [s] ...
DRAIN_MAX_S = 12.0
#: ... and longest without a new one while some are missing (> Fast DDS's 3 s heartbeat).
DRAIN_QUIET_S = 4.0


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
) -> GraphRun:
    """Start the graph, record until the plant's last sample, stop it.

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
        Where each node's output goes (``<node>.log``).
    extra_params : mapping, optional
        More ``-p name:=value`` for every node.
    timeout_s : float, optional
        Wall-time limit of the whole run (default from the duration and mode).
    log_level : str, optional
        ROS log level of the nodes.
    echo : text stream, optional
        Progress lines go there.
    record_all : bool
        Also subscribe to the torque commands (else they come from the controller
        signals' ``torque_sat_nm``, the same values) and record the gyro and encoder stamps.
    no_plant : bool
        Real time only: do not start ``isp_plant``; an external driver provides
        gyro, encoder and takes the torque commands (docs/HARDWARE.md). The run ends
        when the driver's gyro stamp reaches the duration; there is no ground truth.
    external_driver_timeout_s : float
        With ``no_plant``: longest wait for the driver's first gyro sample [s].
    bag_dir : path, optional
        Also record every topic of the graph into this rosbag2 (MCAP) directory with
        ``isp_record`` (a fourth process); the plant starts only once it is ready, and
        the run waits for it to close the bag after the last ground-truth sample.
    bag_compression : {"zstd", "lz4", "none"}
        Chunk compression of the bag.
    """
    if "AMENT_PREFIX_PATH" not in os.environ:
        os.environ.update(workspace_env(_repo_install()))
        for entry in reversed(os.environ.get("PYTHONPATH", "").split(os.pathsep)):
            if entry and entry not in sys.path:
                sys.path.insert(1, entry)
    import rclpy
    from isp_ros_common.convert import dt_ns_of
    from isp_ros_common.rt import reset_scheduling, set_fifo_priority, support_priority
    from isp_ros_common.spin import make_executor
    from isp_ros_common.topics import GYRO as GYRO_TOPIC
    from isp_ros_common.topics import TRUTH as TRUTH_TOPIC
    from rclpy.signals import SignalHandlerOptions

    from isp_core.config import default_files, known_names, split_by_node

    if mode not in ("lockstep", "realtime"):
        raise ValueError(f"mode must be lockstep or realtime, got {mode!r}")
    env = dict(os.environ)
    files = default_files()
    params = _scenario_params(files, scenario)
    if duration_s is not None:
        params["scenario.duration_s"] = float(duration_s)
    rate = float(params["timing.control_rate_hz"])
    dt_ns = dt_ns_of(rate)
    n_steps = round(float(params["scenario.duration_s"]) / (1.0 / rate))
    enc_every = round(rate / float(params["timing.encoder_rate_hz"]))
    overrides: dict[str, Any] = {
        "ros.time_mode": mode,
        "use_sim_time": mode == "lockstep",
    }
    if duration_s is not None:
        overrides["scenario.duration_s"] = float(duration_s)
    extras = {k: _yaml_value(v) for k, v in (extra_params or {}).items()}
    params.update(extras)
    # Plant and swing table start only once this recorder matched, so no sample is missed.
    overrides["ros.wait_for_recorder"] = True
    if no_plant:
        if mode != "realtime":
            raise ValueError("--no-plant needs --mode realtime (a real driver cannot lock-step)")
        # the recorder announces itself only once truth matched, which nobody publishes now
        overrides["ros.wait_for_recorder"] = False
    # each -p goes to the nodes that read it (a name no node reads is refused); the
    # recorder gating above stays the launcher's
    own = split_by_node(extras, known_names(files))
    wait = {"ros.wait_for_recorder": overrides["ros.wait_for_recorder"]}
    per_node = {name: {**overrides, **own[name], **wait} for _, _, name in NODES}
    if controller:
        per_node["isp_controller"]["type"] = controller
    log_dir.mkdir(parents=True, exist_ok=True)
    over_file = write_overrides(log_dir / "launch_overrides.yaml", per_node)
    all_files = [*files, *([scenario] if scenario else []), over_file]
    if timeout_s is None:
        sim = float(params["scenario.duration_s"])
        timeout_s = 60.0 + (10.0 * sim if mode == "lockstep" else 2.0 * sim)

    rec = Recording(n_steps=n_steps)
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    interrupted = {"sig": None}

    def _on_signal(signum: int, _frame: object) -> None:
        interrupted["sig"] = signum

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: dict[str, subprocess.Popen[Any]] = {}
    logs: list[IO[bytes]] = []
    codes: dict[str, int] = {}
    ok, message = False, ""
    t0 = time.monotonic()
    node = None
    executor = None
    try:
        bag_proc = None
        if bag_dir is not None:
            if no_plant:
                raise ValueError(
                    "--record needs the simulated plant (its last truth sample ends it)"
                )
            bag_cmd = [str(find_executable("isp_recorder", "isp_record", env)), "-o", str(bag_dir)]
            bag_cmd += ["--compression", bag_compression]
            # truth goes in blocks of ros.block_steps samples (the last one may be short)
            block = int(params["ros.block_steps"])
            bag_cmd += ["--stop-after", f"{TRUTH_TOPIC}:{-(-(n_steps + 1) // block)}"]
            for f in all_files:
                bag_cmd += ["--params-file", str(f)]
            bag_cmd += [
                "--ros-args",
                "-p",
                f"use_sim_time:={'true' if mode == 'lockstep' else 'false'}",
            ]
            log = open(log_dir / "isp_record.log", "wb")
            logs.append(log)
            bag_proc = subprocess.Popen(
                bag_cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        node = _make_recorder(
            rec,
            dt_ns,
            int(params["ros.qos.record_depth"]),
            record_all,
            wait_for_bag=bag_proc is not None,
        )
        relay = (
            _DriverRelay(
                node,
                dt_ns,
                int(params["ros.qos.sensor_depth"]),
                n_steps,
                int(params["ros.clock_every_steps"]),
            )
            if no_plant
            else None
        )
        executor = make_executor()
        executor.add_node(node)
        for pkg, exe_name, name in NODES:
            if no_plant and name == "isp_plant":
                continue
            exe = find_executable(pkg, exe_name, env)
            cmd = node_command(exe, all_files, log_level)
            log = open(log_dir / f"{name}.log", "wb")
            logs.append(log)
            procs[name] = subprocess.Popen(
                cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        # the recorder keeps up with nodes under SCHED_FIFO only if it is one too (set
        # after the nodes started: they set their own, from the same parameter)
        _, sched = set_fifo_priority(support_priority(int(params["ros.realtime_priority"])))
        if echo:
            print(
                f"isp-graph: {mode}, {n_steps} steps, nodes started (logs in {log_dir}); "
                f"recorder scheduling: {sched}",
                file=echo,
                flush=True,
            )
        while True:
            executor.spin_once(timeout_sec=0.05)
            node.check_ready()
            if relay is not None and relay.error:
                message = f"external driver: {relay.error}"
                break
            if rec.complete or (relay is not None and relay.last_k >= n_steps):
                ok, message = True, "run complete"
                if relay is not None and not rec.command:
                    ok, message = False, "run complete but the controller sent 0 commands"
                break
            if (
                relay is not None
                and relay.first_wall is None
                and time.monotonic() - t0 > external_driver_timeout_s
            ):
                message = (
                    f"no external driver: no sample on {GYRO_TOPIC} within "
                    f"{external_driver_timeout_s:g} s (--no-plant)"
                )
                break
            if interrupted["sig"] is not None:
                message = "interrupted"
                break
            dead = {n: p.poll() for n, p in procs.items() if p.poll() is not None}
            if bag_proc is not None and bag_proc.poll() not in (None, 0):
                dead["isp_record"] = bag_proc.poll()
            if dead:
                name, code = next(iter(dead.items()))
                message = f"{name} exited early with code {code} (see {log_dir / (name + '.log')})"
                break
            if time.monotonic() - t0 > timeout_s:
                message = f"timed out after {timeout_s:g} s at sample {max(rec.truth, default=-1)}"
                break

        # The last signals, commands (and with --record-all the sensor stamps) may still
        # be queued: the per-sample topics reach this lower-priority recorder after the
        # truth blocks, and a sample the transport dropped under load comes back only
        # with the writer's next heartbeat (Fast DDS: every 3 s). Drain while anything
        # is missing, until DRAIN_QUIET_S without a new sample or DRAIN_MAX_S.
        def pending() -> bool:
            if len(rec.command) < n_steps or len(rec.signals) < n_steps:
                return True
            if len(rec.reference) < n_steps + 1 or len(rec.base_rate) < n_steps + 1:
                return True
            if not record_all or no_plant:
                return False
            return len(rec.gyro_k) < n_steps + 1 or len(rec.encoder_k) < n_steps // enc_every + 1

        t_end = time.monotonic() + DRAIN_MAX_S
        seen, t_quiet = -1, time.monotonic() + DRAIN_QUIET_S
        while ok and pending() and time.monotonic() < min(t_end, t_quiet):
            executor.spin_once(timeout_sec=0.05)
            now_count = sum(
                map(len, (rec.command, rec.signals, rec.gyro_k, rec.encoder_k, rec.reference))
            ) + len(rec.base_rate)
            if now_count != seen:
                seen, t_quiet = now_count, time.monotonic() + DRAIN_QUIET_S
        if ok and bag_proc is not None:
            # isp_record closes the bag by itself after the last truth sample (--stop-after).
            try:
                bag_proc.wait(timeout=BAG_CLOSE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                ok, message = (
                    False,
                    f"isp_record did not close the bag within {BAG_CLOSE_TIMEOUT_S:g} s",
                )
    finally:
        reset_scheduling()  # the metrics and plots after the run: normal scheduling
        if bag_proc is not None:
            codes["isp_record"] = stop_process(bag_proc)
        cpu = {name: cpu_seconds(proc.pid) for name, proc in procs.items()}
        for name, proc in procs.items():
            codes[name] = stop_process(proc)
        for log in logs:
            log.close()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    bad = {n: c for n, c in codes.items() if c != 0}
    if ok and bad:
        ok, message = False, f"run complete but nodes exited with {bad}"
    params.update({"ros.time_mode": mode})
    if controller:
        params["type"] = controller
    cpu["recorder"] = time.process_time()
    return GraphRun(ok, message, codes, rec, time.monotonic() - t0, log_dir, params, cpu)


# ----------------------------------------------------------------------------- metrics
def run_metrics(run: GraphRun) -> dict[str, Any]:
    """Per-axis ``isp_core.metrics.Metrics`` of a recorded run, from the topic data.

    LOS angle / rate and applied torque come from the ground truth, the commanded
    torque from ``torque_command``, the reference from ``reference`` and the base
    rate from ``base/imu`` (all on the truth sample grid ``k = 0 .. n_steps``).
    """
    from isp_core.metrics import compute_metrics

    arr = run.recording.arrays()
    n = run.recording.n_steps
    if sorted(arr["k"].tolist()) != list(range(n + 1)):
        raise ValueError(f"ground truth incomplete: {len(arr['k'])} of {n + 1} samples recorded")
    # On the offline grid (isp_core.simulation.SimResult): sample k = 0 .. n-1 holds the
    # state at t_k and the torque applied over [t_k, t_k+1), which the truth message of
    # sample k+1 carries (its torques are means over the period that ended then).
    ks = arr["k"][:n]
    p = run.params

    def on_grid(keys: np.ndarray, values: np.ndarray) -> tuple[np.ndarray | None, int]:
        """``values`` on the sample grid, a missing sample holding the one before (as
        the plant holds the newest command); ``(None, n)`` if the first is missing."""
        lookup = {int(k): i for i, k in enumerate(keys)}
        rows, last, missing = [], None, 0
        for k in ks:
            i = lookup.get(int(k))
            if i is None:
                missing += 1
                if last is None:
                    return None, len(ks)
                i = last
            rows.append(i)
            last = i
        return values[rows], missing

    # the designed law T_c (controller signals) as offline; T_u from the command topic
    # when the signals were not recorded
    cmd_grid, cmd_missing = None, n
    if len(arr["signals_k"]):
        cmd_grid, cmd_missing = on_grid(arr["signals_k"], arr["signal_torque_cmd_nm"])
    if cmd_grid is None:
        cmd_grid, cmd_missing = on_grid(arr["command_k"], arr["command_nm"])
    if cmd_grid is None:
        raise ValueError("no torque command for sample 0 in the recording")
    applied = arr["torque_applied_nm"][1 : n + 1]
    ref, ref_missing = on_grid(arr["reference_k"], arr["reference_rad"])
    if ref is None:
        raise ValueError("no reference sample 0 in the recording")
    base, _ = on_grid(arr["base_k"], arr["base_rate_rad_s"])
    kind = str(p.get("profile.type", ""))
    freq = p.get(f"profile.{kind}.frequency_hz")
    axis = {"x": 0, "y": 1, "z": 2}.get(str(p.get("profile.axis", "")), None)
    # the metrics window starts after the 1 s transient (docs/METRICS.md); a run shorter
    # than 2 s (a quick check) uses its second half
    t_s = arr["t_s"][:n]
    duration = float(t_s[-1] - t_s[0])
    transient = min(1.0, 0.5 * duration)
    if freq is not None and duration - transient < 1.0 / float(freq):
        freq = None  # isolation needs one whole disturbance period in the window
    out = {}
    for j, name in enumerate(("elevation", "azimuth")):
        out[name] = compute_metrics(
            t_s,
            arr["los_rad"][:n, j],
            ref[:, j],
            arr["los_rate_rad_s"][:n, j],
            torque_cmd_nm=cmd_grid[:, j],
            torque_applied_nm=applied[:, j],
            torque_limit_nm=float(p["motor.torque_limit_nm"]),
            base_rate_rad_s=None if base is None or axis is None else base[:, axis],
            transient_s=transient,
            disturbance_hz=None if freq is None else float(freq),
        )
    out["missing"] = {"commands": cmd_missing, "reference": ref_missing, "samples": n}
    return out


def metrics_table(run: GraphRun) -> str:
    """The metrics table of the recording (isp_core.metrics.format_table), with a line
    counting the samples whose command (or reference) did not reach the recording."""
    from isp_core.metrics import format_table

    ctrl = str(run.params.get("type", "controller"))
    figures = run_metrics(run)
    missing = figures.pop("missing")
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
    estimate ``z1`` (LOS estimate from the gyro minus the reference), the share of
    steps whose designed torque exceeded the limit and the final safety state.
    """
    rec = run.recording
    arr = rec.arrays()
    n = rec.n_steps
    rate = float(run.params["timing.control_rate_hz"])
    lines = [
        f"driver samples: gyro {len(set(rec.gyro_k))} of {n + 1}, encoder "
        f"{len(set(rec.encoder_k))}; controller steps (signals) {len(arr['signals_k'])}, "
        f"commands {len(rec.command)}"
    ]
    ks = arr["signals_k"]
    if len(ks):
        late = ks / rate >= min(1.0, 0.5 * n / rate)
        z1 = arr["signal_z1"].reshape(-1, 2)[late]
        tc = arr["signal_torque_cmd_nm"].reshape(-1, 2)[late]
        lim = float(run.params["motor.torque_limit_nm"])
        state = arr["signal_safety_state"].reshape(-1, 2)[-1, 0]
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


def _summary(run: GraphRun) -> str:
    rec = run.recording
    sim_s = rec.n_steps / float(run.params["timing.control_rate_hz"])
    if not rec.truth:  # --no-plant: the driver's stamps, no ground truth
        return (
            f"{run.message}: {len(set(rec.gyro_k))}/{rec.n_steps + 1} gyro samples from the "
            f"driver, {len(rec.command)} commands, {run.wall_s:.1f} s wall; exit codes "
            f"{run.exit_codes}; CPU s " + ", ".join(f"{n} {c:.1f}" for n, c in run.cpu_s.items())
        )
    return (
        f"{run.message}: {len(rec.truth)}/{rec.n_steps + 1} truth samples, "
        f"{len(rec.command)} commands, {run.wall_s:.1f} s wall for {sim_s:g} s simulated "
        f"({rec.sim_speed():.2f}x real time while running); "
        f"exit codes {run.exit_codes}; CPU s "
        + ", ".join(f"{n} {c:.1f}" for n, c in run.cpu_s.items())
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (``isp-graph``)."""
    ap = argparse.ArgumentParser(prog="isp-graph", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, help="scenario overlay (params file)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--controller", help="controller type (smc, bsmc, bsmc_nn, pid, adrc)")
    ap.add_argument("--duration", type=float, help="override scenario.duration_s [s]")
    ap.add_argument("--out", type=Path, help="directory for node logs and the recording (npz)")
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
        help="also record the graph's topics into a rosbag2 (MCAP) bag (docs/BAGS.md)",
    )
    ap.add_argument(
        "--compression",
        choices=("zstd", "lz4", "none"),
        default="zstd",
        help="chunk compression of the --record bag",
    )
    ap.add_argument("--log-level", help="ROS log level of the nodes (debug, info, warn, ...)")
    ap.add_argument(
        "--record-all",
        action="store_true",
        help="also record the gyro and encoder stamps",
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
    np.savez(out / "recording.npz", **run.recording.arrays())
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
    if args.no_plant:  # no ground truth without the plant: what the controller saw
        print(driver_table(run))
        return 0
    try:
        print(metrics_table(run))
    except (ImportError, ValueError) as exc:
        print(f"isp-graph: no metrics table: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
