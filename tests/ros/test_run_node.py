"""The one process loop every node and tool runs through (isp_ros_common.spin.run_node):
its exit codes for a tool's bad input and for a close() that fails."""

from __future__ import annotations

import subprocess
import sys
import textwrap

WAIT_S = 60.0

_PROGRAM = textwrap.dedent(
    """
    import sys
    from rclpy.node import Node
    from isp_ros_common.spin import run_node

    how = sys.argv[1]

    class Once(Node):
        exit_code = None

        def __init__(self):
            super().__init__("run_node_probe")
            if how == "usage":
                raise FileNotFoundError("no such bag: /nowhere\\nsecond line")

        def tick(self, now_s):
            self.exit_code = 0
            return 0.0

        def close(self):
            if how == "close":
                raise OSError("disk full")

    sys.exit(run_node(Once, ["probe", how], usage_errors=(OSError,)))
    """
)


def _run(how: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", _PROGRAM, how],
        env=env,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )


def test_a_clean_end_exits_0(ros_env: dict[str, str]) -> None:
    out = _run("clean", ros_env)
    assert out.returncode == 0, out.stderr


def test_a_usage_error_is_one_line_and_exit_2(ros_env: dict[str, str]) -> None:
    out = _run("usage", ros_env)
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert lines == ["probe: error: no such bag: /nowhere"], out.stderr


def test_a_failed_close_is_not_a_clean_exit(ros_env: dict[str, str]) -> None:
    """What close() had to finish (a bag's summary) is lost: the exit code says so."""
    out = _run("close", ros_env)
    assert out.returncode == 1, out.stderr
    assert "error while closing" in out.stderr and "disk full" in out.stderr
