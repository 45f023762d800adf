"""Fixtures of the ROS graph tests: built workspace, isolated domain, node processes.

Every test gets its own ROS_DOMAIN_ID (derived from the pytest process id and a
counter, in 1..101) and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so parallel test
runs on the machine do not see each other. The processes run in the environment a user
has after ``source ros2_ws/install/setup.bash`` (colcon's own script, run once by bash).
Every wait is bounded; processes are started in their own process group and killed at
teardown whatever happens.
"""

from __future__ import annotations

import functools
import itertools
import os
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from isp_bringup.graph import find_executable, stop_process

REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "ros2_ws" / "install"

__all__ = ["find_executable", "stop_process"]

_counter = itertools.count()

NODE_EXES = {
    "isp_plant": ("isp_plant_node", "isp_plant"),
    "isp_controller": ("isp_controller_node", "isp_controller"),
    "isp_swing_table": ("isp_swing_table_node", "isp_swing_table"),
}


def _require_build() -> None:
    marker = INSTALL / "isp_plant_node" / "share" / "ament_index"
    if not marker.exists():
        pytest.fail(
            "ros2_ws is not built: run `make build` (or `cd ros2_ws && colcon build "
            "--symlink-install`) before the ROS tests"
        )


@functools.cache
def _sourced_workspace() -> tuple[tuple[str, str], ...]:
    """This environment after ``source ros2_ws/install/setup.bash`` (run by bash)."""
    out = subprocess.run(
        ["bash", "-c", f"source {INSTALL / 'setup.bash'} && env -0"],
        capture_output=True,
        check=True,
        timeout=60.0,
    ).stdout
    pairs = (item.partition(b"=") for item in out.split(b"\0") if b"=" in item)
    return tuple((k.decode(), v.decode(errors="replace")) for k, _, v in pairs)


def graph_env(offset: int = 0) -> dict[str, str]:
    """A sourced workspace's environment in a fresh, isolated ROS domain."""
    _require_build()
    env = dict(_sourced_workspace())
    env["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 7 + offset + next(_counter)) % 101)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ISP_CONFIG_DIR", None)
    return env


def processes_in_domain(domain: str) -> list[int]:
    """Pids of live processes started with ROS_DOMAIN_ID=domain (from /proc)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in environ and ") Z " not in stat:
            pids.append(int(entry.name))
    return pids


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Environment of a sourced workspace in a fresh, isolated ROS domain (this process's
    ROS domain too, for the tests' own rclpy nodes)."""
    env = graph_env()
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH"):
        monkeypatch.setenv(key, env[key])
    return env


def config_files(env: dict[str, str]) -> list[Path]:
    """The installed default parameter files, in merge order."""
    from isp_core.config import DEFAULT_FILES

    prefix = Path(env["AMENT_PREFIX_PATH"].split(os.pathsep)[0]).parent / "isp_core"
    base = prefix / "share" / "isp_core" / "config"
    return [base / f for f in DEFAULT_FILES]


def write_params(path: Path, values: dict[str, Any]) -> Path:
    """A params file setting ``values`` in the own section of every node that reads them."""
    from isp_bringup.graph import write_overrides

    from isp_core.config import split_by_node

    return write_overrides(path, split_by_node(values))


class NodeProc:
    """One node process with its output in a file, read incrementally."""

    def __init__(self, name: str, proc: subprocess.Popen[bytes], log: Path) -> None:
        self.name = name
        self.proc = proc
        self.log = log

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match[str]:
        """Block until ``pattern`` appears in the output (bounded), else fail."""
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            m = rx.search(self.output())
            if m:
                return m
            if self.proc.poll() is not None:
                m = rx.search(self.output())
                if m:
                    return m
                pytest.fail(
                    f"{self.name} exited ({self.proc.returncode}) before /{pattern}/:\n"
                    + self.output()[-3000:]
                )
            time.sleep(0.05)  # polling an observable condition, not synchronisation by sleep
        pytest.fail(
            f"{self.name}: /{pattern}/ not seen within {timeout_s} s:\n" + self.output()[-3000:]
        )

    def wait_exit(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.name} still running after {timeout_s} s:\n" + self.output()[-3000:])

    def signal(self, sig: int) -> None:
        os.killpg(self.proc.pid, sig)


@pytest.fixture
def launch(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Any]:
    """``launch(name, *param_files)`` starts a node; all are stopped at teardown."""
    procs: list[NodeProc] = []

    def _launch(name: str, *extra_files: Path, args: tuple[str, ...] = ()) -> NodeProc:
        pkg, exe = NODE_EXES[name]
        path = find_executable(pkg, exe, ros_env)
        cmd = [str(path), "--ros-args"]
        for f in [*config_files(ros_env), *extra_files]:
            cmd += ["--params-file", str(f)]
        cmd += list(args)
        log = tmp_path / f"{name}-{len(procs)}.log"
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                cmd, env=ros_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
            )
        node = NodeProc(name, proc, log)
        procs.append(node)
        return node

    yield _launch
    for node in procs:
        if node.proc.poll() is None:
            stop_process(node.proc, grace_s=2.0, term_s=2.0)
        else:
            try:
                os.killpg(node.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def bag_arrays(bag: Path, dt_ns: int = 1_000_000) -> dict[str, Any]:
    """A launcher bag's streams by sample ``k`` (stamp / control period), as dense arrays.

    ``k``, ``t_s`` and every truth row (``los_rad``, ``torque_applied_nm``, ...) over the
    truth samples; ``command_k``, ``command_nm`` (the command topic, else the signals'
    ``torque_sat_nm``); ``signals_k`` and ``signal_<name>``; ``gyro_k``, ``encoder_k``.
    """
    import numpy as np
    from isp_core.bag import BagReader
    from isp_core.layout import multiarray_samples

    def blocks(msg: Any) -> list[tuple[float, dict[str, Any]]]:
        dims = [(str(d.label), int(d.size), int(d.stride)) for d in msg.layout.dim]
        data = np.asarray(msg.data, dtype=np.float64)
        return multiarray_samples(dims, int(msg.layout.data_offset), data)

    def k_of(msg: Any) -> int:
        return (int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)) // dt_ns

    truth: dict[int, tuple[float, dict[str, Any]]] = {}
    signals: dict[int, dict[str, Any]] = {}
    command: dict[int, Any] = {}
    gyro_k: list[int] = []
    encoder_k: list[int] = []
    with BagReader(bag) as reader:
        for topic, _log, msg in reader.decoded(list(reader.topics)):
            if topic == "/isp/truth":
                for t_s, rows in blocks(msg):
                    truth[round(t_s * 1e9 / dt_ns)] = (t_s, rows)
            elif topic == "/isp/controller/signals":
                for t_s, rows in blocks(msg):
                    signals[round(t_s * 1e9 / dt_ns)] = rows
            elif topic == "/isp/torque_command":
                command[k_of(msg)] = np.asarray(msg.effort, dtype=np.float64)
            elif topic == "/isp/gyro":
                gyro_k.append(k_of(msg))
            elif topic == "/isp/joint_states":
                encoder_k.append(k_of(msg))
    if not command:
        command = {k: rows["torque_sat_nm"] for k, rows in signals.items()}
    ks = sorted(truth)
    out: dict[str, Any] = {"k": np.array(ks, dtype=np.int64)}
    out["t_s"] = np.array([truth[k][0] for k in ks])
    for name in truth[ks[0]][1] if ks else ():
        out[name] = np.array([truth[k][1][name] for k in ks])
    kc = sorted(command)
    out["command_k"] = np.array(kc, dtype=np.int64)
    out["command_nm"] = np.array([command[k] for k in kc]).reshape(-1, 2)
    ksig = sorted(signals)
    out["signals_k"] = np.array(ksig, dtype=np.int64)
    for name in signals[ksig[0]] if ksig else ():
        out["signal_" + name] = np.array([signals[k][name] for k in ksig])
    out["gyro_k"] = np.array(gyro_k, dtype=np.int64)
    out["encoder_k"] = np.array(encoder_k, dtype=np.int64)
    return out
