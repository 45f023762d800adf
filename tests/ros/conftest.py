"""Fixtures of the ROS graph tests: built workspace, isolated domain, node processes.

Every test gets its own ROS_DOMAIN_ID (derived from the pytest process id and a
counter, in 1..101) and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so parallel test
runs on the machine do not see each other. Every wait is bounded; processes are
started in their own process group and killed at teardown whatever happens.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "ros2_ws" / "install"
sys.path.insert(0, str(REPO / "isp_bringup"))
sys.path.insert(0, str(REPO / "isp_ros_common"))

from isp_bringup.graph import find_executable, stop_process, workspace_env  # noqa: E402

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


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Environment of a sourced workspace in a fresh, isolated ROS domain."""
    _require_build()
    domain = 1 + (os.getpid() * 7 + next(_counter)) % 101
    env = workspace_env(INSTALL, {k: v for k, v in os.environ.items()})
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ISP_CONFIG_DIR", None)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH"):
        monkeypatch.setenv(key, env[key])
    return env


@contextlib.contextmanager
def graph_environment() -> Iterator[None]:
    """This process's environment as a sourced workspace in a fresh, isolated ROS domain,
    for calling the launcher's API (``isp_bringup.graph.run_graph``); restored after."""
    _require_build()
    env = workspace_env(INSTALL, dict(os.environ))
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH", "PYTHONPATH")
    saved = {k: os.environ.get(k) for k in keys}
    os.environ.update(
        AMENT_PREFIX_PATH=env["AMENT_PREFIX_PATH"],
        PYTHONPATH=env.get("PYTHONPATH", ""),
        ROS_DOMAIN_ID=str(1 + (os.getpid() * 7 + 50 + next(_counter)) % 101),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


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
