"""The hardware-side conformance check (isp_conformance) against three devices.

* the simulated plant in real-time mode passes it;
* the fake driver (tests/ros/fake_driver.py) without faults passes it;
* the fake driver with each deliberate fault fails on exactly the items that fault
  breaks.

Tolerances: the checker's defaults are for real hardware (rates within 5 %, stamp
latency 5 ms, watchdog 10 + 5 ms). This 2-core machine, shared with other test runs,
cannot hold 1 kHz in real time (the plant reaches roughly 450-650 Hz here and,
having fallen behind, runs missed periods back-to-back, so its stamps lag the wall
clock by up to about a second), so the tests pass looser values: what the simulated
plant and the fake driver meet here, still tight enough for each fault to show.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, find_executable, stop_process, write_params

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
FAKE = Path(__file__).resolve().parent / "fake_driver.py"

#: Device watchdog used in these tests [ms]: 10 ms (and even 100 ms) trips on this loaded machine
#: whenever a process is descheduled for a moment.
WATCHDOG_MS = 400.0

#: Checker options every test uses (see the module docstring for why).
LOOSE = [
    "--watchdog-ms", str(WATCHDOG_MS),
    "--watchdog-tolerance-ms", "200",
    "--resume-ms", "200",
    "--stamp-latency-ms", "500",
    "--window-s", "0.5",
    "--settle-steps", "80",
    "--settle-ms", "250",
    "--measure-s", "2.0",
    "--start-timeout-s", "60",
]  # fmt: skip

#: What each fault of the fake driver must fail (and nothing else).
FAULT_ITEMS = {
    "gyro_rate": {"gyro.rate"},
    "covariance": {"gyro.covariance"},
    "nan": {"refuse.nan", "refuse.inf", "refuse.size", "refuse.diagnostic"},
    "watchdog": {"watchdog.zero", "watchdog.diagnostic"},
}

SINK = textwrap.dedent(
    """
    import time, rclpy
    from rclpy.node import Node
    from trajectory_msgs.msg import JointTrajectory
    from isp_ros_common.qos import reliable_qos
    rclpy.init()
    n = Node("reference_sink")
    n.create_subscription(JointTrajectory, "isp/reference", lambda m: None, reliable_qos(100))
    t_end = time.monotonic() + 120.0
    while time.monotonic() < t_end:
        rclpy.spin_once(n, timeout_sec=0.1)
    """
)


def _start(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as out:
        return subprocess.Popen(
            cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )


def run_checker(env: dict[str, str], extra: list[str], timeout_s: float = 120.0) -> Any:
    """Run ``isp_conformance --json`` to its end; (exit code, report dict)."""
    exe = find_executable("isp_conformance", "isp_conformance", env)
    proc = subprocess.run(
        [str(exe), "--json", *LOOSE, *extra],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    try:
        report = json.loads(proc.stdout)
    except json.JSONDecodeError:
        pytest.fail(
            f"checker printed no JSON (rc {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
        )
    return proc.returncode, report


def _failed(report: dict[str, Any]) -> set[str]:
    return {r["item"] for r in report["items"] if not r["passed"]}


def _table(report: dict[str, Any]) -> str:
    return "\n".join(
        f"{r['item']:22s} {'PASS' if r['passed'] else 'FAIL'}  {r['measured']}  "
        f"[{r['limit']}] {r['detail']}"
        for r in report["items"]
    )


@pytest.fixture
def procs(tmp_path: Path) -> Any:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for p in started:
        if p.poll() is None:
            stop_process(p, grace_s=2.0, term_s=2.0)


def test_simulated_plant_realtime_passes(
    launch: Any, ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    over = write_params(
        tmp_path / "rt.yaml",
        {
            "scenario.duration_s": 300.0,
            "ros.time_mode": "realtime",
            "use_sim_time": False,
            "ros.watchdog_ms": WATCHDOG_MS,
        },
    )
    launch("isp_plant", SCENARIO, over)
    launch("isp_swing_table", SCENARIO, over)
    # the swing table starts once its reference has a reader (the controller's, here none)
    procs.append(_start([sys.executable, "-c", SINK], ros_env, tmp_path / "sink.log"))
    # Measured here: ~450-650 Hz, stamps up to ~0.8 s behind the wall clock after it
    # fell behind; and while it runs missed periods back-to-back it applies a command
    # answered up to ~150 samples earlier, hence the long settle (the later options win).
    plant_opts = ["--stamp-latency-ms", "1500"]
    plant_opts += ["--settle-steps", "200", "--window-s", "0.6"]
    code, report = run_checker(ros_env, plant_opts)
    assert report["feedback_topic"] == "/isp/truth", report["feedback_topic"]
    assert code == 0 and report["passed"], _table(report)


def test_fake_driver_without_faults_passes(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    cmd = [sys.executable, str(FAKE), "--watchdog-ms", str(WATCHDOG_MS), "--duration-s", "90"]
    procs.append(_start(cmd, ros_env, tmp_path / "fake.log"))
    # 0.5: a sound fake reaches 55-100 % of 1 kHz here, depending on the load
    code, report = run_checker(ros_env, ["--rate-tolerance", "0.5"])
    assert report["feedback_topic"] == "/isp/drive/joint_states"
    assert code == 0 and report["passed"], _table(report)


def test_fake_driver_faults_fail_exactly_their_items(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    faults = sorted(FAULT_ITEMS)
    cmd = [
        sys.executable,
        str(FAKE),
        "--faults",
        ",".join(faults),
        "--watchdog-ms",
        str(WATCHDOG_MS),
        "--duration-s",
        "90",
    ]
    procs.append(_start(cmd, ros_env, tmp_path / "fake.log"))
    # 0.5: the faulty gyro runs at 250 Hz (or less), 75 % off; a sound one here is
    # within 45 % (the encoder is, in this very run)
    code, report = run_checker(ros_env, ["--rate-tolerance", "0.5"])
    expected = set().union(*FAULT_ITEMS.values())
    assert code == 1 and not report["passed"]
    assert _failed(report) == expected, _table(report)
