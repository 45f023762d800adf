"""The driver path: isp_conformance against four devices, and isp-graph --no-plant.

* the simulated plant in real-time mode passes the check;
* the fake driver (tests/ros/fake_driver.py) without faults passes it;
* the skeleton driver of docs/HARDWARE.md, extracted from the page at test time and
  run with its two hardware stubs filled by a simple physics, passes it;
* the fake driver with each deliberate fault fails on exactly the items that fault
  breaks; a BEST_EFFORT gyro is named as such;
* the launcher (``isp-graph --no-plant``) stops with a clear message and a non-zero
  exit code on a BEST_EFFORT gyro and on wall-clock stamps.

Tolerances: the checker's defaults are for real hardware (rates within 5 %, stamp
latency 5 ms, watchdog 10 + 5 ms). This 2-core machine, shared with other test runs,
cannot hold 1 kHz in real time (the plant reaches roughly 450-650 Hz here and,
having fallen behind, runs missed periods back-to-back, so its stamps lag the wall
clock by up to about a second), so the tests pass looser values: what the simulated
plant and the fake driver meet here, still tight enough for each fault to show.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, find_executable, stop_process, write_params
from isp_bringup.graph import write_overrides

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
FAKE = Path(__file__).resolve().parent / "fake_driver.py"

#: Device watchdog used in these tests [ms]: 10 ms (and even 100 ms) trips on this loaded machine
#: whenever a process is descheduled for a moment.
WATCHDOG_MS = 400.0
#: below this the skeleton did not keep its pace (a stalled machine): a skip, not a failure
MIN_DRIVER_RATE_HZ = 900.0
#: the controller's tracking-error estimate after the transient on the skeleton's gimbal
#: (measured here: elevation RMS 0.38 mrad, peak 5.5; azimuth 0.02) [mrad]
MAX_SKELETON_Z1_RMS_MRAD = 2.0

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
    # the limit item skips --settle-ms of feedback in each pulse: pulses longer than it
    "--pulse-ms", "500",
]  # fmt: skip

#: What each fault of the fake driver must fail (and nothing else).
FAULT_ITEMS = {
    "gyro_rate": {"gyro.rate"},
    "covariance": {"gyro.covariance"},
    "nan": {"refuse.nan", "refuse.inf", "refuse.size", "refuse.diagnostic"},
    "watchdog": {"watchdog.zero", "watchdog.diagnostic"},
    "start": {"start.handshake"},
}

HARDWARE_MD = REPO / "docs" / "HARDWARE.md"

#: Runs the skeleton of docs/HARDWARE.md as printed there: the code block is taken from
#: the page, and only its two hardware stubs are replaced, by a two-axis inertia with
#: static, Coulomb and viscous friction integrated on the wall clock (static friction
#: above the checker's 0.05 N m test torque, as the precondition of --test-torque-nm).
SKELETON_RUNNER = textwrap.dedent(
    """
    import math, os, re, sys, time
    from pathlib import Path

    doc = Path(sys.argv[1]).read_text()
    section = doc[doc.index("## A minimal driver skeleton"):]
    src = re.search(r"```python\\n(.*?)```", section, re.S).group(1)

    # [kg m^2] per axis, static, Coulomb [N m], viscous [N m s/rad]: a heavy test load
    # for the checker, or (SKELETON_PHYSICS=gimbal) this project's gimbal, whose
    # inertias the controller's nominal model assumes (config/gimbal.yaml)
    J, FS, FC, B = (0.2, 0.2), 0.08, 0.06, 0.2
    if os.environ.get("SKELETON_PHYSICS") == "gimbal":
        J, FS, FC, B = (4.0e-3, 4.9e-3 + 9.8e-3), 0.06, 0.03, 0.057


    class Physics:
        def __init__(self):
            self.q, self.v = [0.0, 0.0], [0.0, 0.0]
            self.t, self.torque = time.monotonic(), [0.0, 0.0]

        def advance(self):
            now = time.monotonic()
            n = max(1, min(1000, int((now - self.t) / 1e-4)))
            h, self.t = (now - self.t) / n, now
            for _ in range(n):
                for i in range(2):
                    u, v = self.torque[i], self.v[i]
                    if abs(v) < 1e-3 and abs(u) <= FS:
                        self.v[i] = 0.0  # stuck
                        continue
                    s = math.copysign(1.0, v if abs(v) >= 1e-3 else u)
                    self.v[i] = v + h * (u - FC * s - B * v) / J[i]
                    self.q[i] += h * self.v[i]

        def read(self):  # the stub read_sensors(): (omega_P xyz, joint angles)
            self.advance()
            return (self.v[0], 0.0, self.v[1]), tuple(self.q)

        def write(self, t_nm):  # the stub write_torque(): returns the applied torque
            self.advance()
            self.torque = [float(v) for v in t_nm]
            return list(self.torque)


    phys = Physics()
    ns = {"__name__": "hardware_md_skeleton"}
    exec(compile(src, "docs/HARDWARE.md (skeleton)", "exec"), ns)
    ns["read_sensors"], ns["write_torque"] = phys.read, phys.write
    ns["main"](sys.argv[1:])
    """
)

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


#: limit.returns is not judged when the device applied the pulses this unequally (ms at
#: the limit, the item's applied-impulse figure): a stalled host, not the device.
MAX_APPLIED_IMBALANCE_MS = 10.0


def _skip_if_pulses_stalled(report: dict[str, Any]) -> None:
    """Skip when limit.returns alone failed and the feedback shows unequal pulses."""
    if _failed(report) != {"limit.returns"}:
        return
    detail = {r["item"]: r for r in report["items"]}["limit.returns"]["detail"]
    found = re.search(r"\(([0-9.]+) ms at the limit\)", detail)
    if found and float(found.group(1)) >= MAX_APPLIED_IMBALANCE_MS:
        pytest.skip(
            "the machine stalled during the limit pulses: the device applied them unequally "
            f"by {found.group(1)} ms at the limit (>= {MAX_APPLIED_IMBALANCE_MS:g} ms), "
            "limit.returns not judged; every other item passed"
        )


#: The items that judge when the device applied a command: on a host that cannot keep the
#: driver at 1 kHz they fail by a phase (CI, 2026-12-18: the skeleton at 733 Hz, stamp
#: latency p99 42 ms, torque.follows off by the whole test torque).
TIMING_ITEMS = {"torque.follows", "resume.follows", "watchdog.zero", "limit.returns"}


def _skip_if_driver_slow(code: int, report: dict[str, Any]) -> None:
    """Skip when only timing items failed and the driver's gyro ran below MIN_DRIVER_RATE_HZ."""
    failed = _failed(report)
    if code == 0 or not failed or not failed <= TIMING_ITEMS:
        return
    rate = {r["item"]: r for r in report["items"]}["gyro.rate"]["measured"]
    found = re.match(r"([0-9.]+) Hz", rate)
    if found and float(found.group(1)) < MIN_DRIVER_RATE_HZ:
        pytest.skip(
            f"the machine did not keep the driver at 1 kHz in this run (gyro {rate}, needs "
            f">= {MIN_DRIVER_RATE_HZ:g} Hz): {', '.join(sorted(failed))} not judged; every "
            "other item passed\n" + _table(report)
        )


def _swing(detail: str) -> float:
    """The larger axis' excursion during the limit pulses [rad], from the item's detail."""
    found = re.search(r"swung up to \[([0-9.]+), ([0-9.]+)\] rad", detail)
    assert found is not None, detail
    return max(float(g) for g in found.groups())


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
    # The precondition of --test-torque-nm (a gimbal that stays still under it) needs a
    # still base and a balanced gimbal: case1's 1 Hz base pitch turns the joint angles,
    # and the default plant's mass imbalance (0.086 N m > the 0.06 N m static friction,
    # config/plant.yaml) makes the elevation fall even at zero torque; the motion guard
    # then ends the sequence (test_torque.still), as it should on such a device.
    bench = write_overrides(
        tmp_path / "bench.yaml",
        {
            "isp_swing_table": {"profile.type": "still"},
            "isp_plant": {"plant.imbalance.enabled": False},
        },
    )
    launch("isp_plant", SCENARIO, over, bench)
    launch("isp_swing_table", SCENARIO, over, bench)
    # the swing table starts once its reference has a reader (the controller's, here none)
    procs.append(_start([sys.executable, "-c", SINK], ros_env, tmp_path / "sink.log"))
    # Measured here: ~450-650 Hz, stamps up to ~0.8 s behind the wall clock after it
    # fell behind; and while it runs missed periods back-to-back it applies a command
    # answered up to ~150 samples earlier, hence the long settle (the later options win).
    plant_opts = ["--stamp-latency-ms", "1500"]
    plant_opts += ["--settle-steps", "200", "--window-s", "0.6"]
    # limit.returns: each ms by which the latency of one switch differs from another's
    # leaves 0.5 N m * 1 ms of net impulse, and moves this gimbal 2.5 mrad (B = 0.2 N m s
    # per rad); the real-time plant's latency varies by 0-8 ms from switch to switch even
    # on an idle machine (the item's applied-impulse figure), which the offline plant
    # with those lags turns into up to 0.2 rad. Hence 0.25 rad, as for the skeleton.
    plant_opts += ["--pulse-return-rad", "0.25"]
    code, report = run_checker(ros_env, plant_opts)
    assert report["feedback_topic"] == "/isp/truth", _table(report)
    _skip_if_pulses_stalled(report)
    assert code == 0 and report["passed"], _table(report)
    detail = {r["item"]: r for r in report["items"]}["limit.returns"]["detail"]
    assert _swing(detail) > 0.1, detail
    assert "applied net impulse" in detail, detail


# retried like the other real-time process tests: on a loaded machine the checker's or the
# fake's callbacks can fall behind the 1 kHz stream for a whole run (CI, 2026-12-16:
# torque.follows and watchdog.zero off by one phase); the assertions are unchanged
@pytest.mark.flaky(reruns=2)
def test_fake_driver_without_faults_passes(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    cmd = [sys.executable, str(FAKE), "--watchdog-ms", str(WATCHDOG_MS), "--duration-s", "90"]
    procs.append(_start(cmd, ros_env, tmp_path / "fake.log"))
    # 0.5: a sound fake reaches 55-100 % of 1 kHz here, depending on the load
    code, report = run_checker(ros_env, ["--rate-tolerance", "0.5"])
    assert report["feedback_topic"] == "/isp/drive/joint_states"
    if code != 0:
        skipped = _fake_ticks_skipped(tmp_path / "fake.log")
        if skipped is not None and skipped[0] > 0.1 * skipped[1]:
            pytest.skip(
                f"the machine did not keep the fake at 1 kHz in this run: {skipped[0]} of "
                f"{skipped[1]} ticks skipped (needs <= 10 %); checker:\n" + _table(report)
            )
    assert code == 0 and report["passed"], _table(report)


def _fake_ticks_skipped(log: Path) -> tuple[int, int] | None:
    """(ticks skipped, ticks) from the fake driver's last "fell behind" line, if any."""
    found = re.findall(r"fell behind: (\d+) ticks skipped so far of (\d+)", log.read_text())
    return (int(found[-1][0]), int(found[-1][1])) if found else None


def test_skeleton_from_hardware_md_passes(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    assert "## A minimal driver skeleton" in HARDWARE_MD.read_text()
    runner = tmp_path / "skeleton_runner.py"
    runner.write_text(SKELETON_RUNNER)
    cmd = [sys.executable, str(runner), str(HARDWARE_MD)]
    cmd += ["--ros-args", "-p", f"watchdog_ms:={WATCHDOG_MS}"]
    procs.append(_start(cmd, ros_env, tmp_path / "skeleton.log"))
    # The skeleton runs under SCHED_FIFO 50 (as the plant): a checker 10 below it, as by
    # default, is held off the cores by it and by other jobs' real-time graphs on this
    # shared machine, falls up to ~0.4 s behind and the device then applies commands
    # answered that much earlier; the checker runs at the driver's priority here, with
    # the plant test's settle and windows. Rates within 50 % as for the fake driver.
    # limit.returns: the pulses move this gimbal ~0.3 rad and back; a pulse the load
    # lengthens by dt moves it by 0.5 N m * dt / B (2.5 rad per s), hence 0.25 rad
    # here rather than the 0.05 meant for hardware.
    opts = ["--realtime-priority", "50", "--rate-tolerance", "0.5"]
    opts += ["--settle-steps", "200", "--window-s", "0.6", "--pulse-ms", "600"]
    opts += ["--pulse-return-rad", "0.25"]
    code, report = run_checker(ros_env, opts)
    log = (tmp_path / "skeleton.log").read_text(errors="replace")
    assert report["feedback_topic"] == "/isp/drive/joint_states", log[-2000:]
    _skip_if_pulses_stalled(report)
    _skip_if_driver_slow(code, report)
    assert code == 0 and report["passed"], _table(report) + "\n" + log[-2000:]
    items = {r["item"]: r for r in report["items"]}
    # the pulses did move it (the return is measured, not trivially zero); the swing, not
    # the position after the first four pulses, which a stall between them can bring near
    # zero (CI, 2026-12-17: -0.066 rad after four, 0.17 rad moved at the end)
    assert _swing(items["limit.returns"]["detail"]) > 0.1, items["limit.returns"]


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


def test_best_effort_gyro_is_named(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    cmd = [sys.executable, str(FAKE), "--faults", "best_effort", "--duration-s", "60"]
    procs.append(_start(cmd, ros_env, tmp_path / "fake.log"))
    code, report = run_checker(ros_env, ["--start-timeout-s", "30"], timeout_s=60.0)
    items = {r["item"]: r for r in report["items"]}
    want = "isp/gyro is offered BEST_EFFORT; the controller needs RELIABLE"
    assert code == 1 and not report["passed"]
    assert want in items["topics.qos"]["detail"], _table(report)
    assert not items["device.started"]["passed"]
    assert want in items["device.started"]["detail"], _table(report)
    # a device that never started is reported as such, not as missing feedback
    assert "device never started" in items["topics"]["measured"], _table(report)
    assert "applied-torque feedback" not in items["topics"]["detail"], _table(report)


def _no_plant_run(
    env: dict[str, str],
    tmp_path: Path,
    driver: list[str],
    procs: list[Any],
    driver_env: dict[str, str] | None = None,
) -> Any:
    """``isp-graph --no-plant`` for 2 s against ``driver`` (started first)."""
    procs.append(_start(driver, {**env, **(driver_env or {})}, tmp_path / "driver.log"))
    exe = find_executable("isp_bringup", "isp-graph", env)
    graph = [str(exe), "--mode", "realtime", "--no-plant", "--scenario", str(SCENARIO)]
    graph += ["--duration", "2", "--external-driver-timeout", "40", "--out", str(tmp_path / "g")]
    return subprocess.run(graph, env=env, capture_output=True, text=True, timeout=120.0)


def _fake(fault: str) -> list[str]:
    cmd = [sys.executable, str(FAKE), "--faults", fault, "--duration-s", "60"]
    return [*cmd, "--watchdog-ms", str(WATCHDOG_MS)]


# real-time process timing (the VM stalled at times in this session): retried as the
# replay tests are; the assertions are unchanged
@pytest.mark.flaky(reruns=2)
def test_launcher_runs_the_skeleton_driver(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    """The skeleton follows the controller's side of the start rule: the run completes,
    and the default controller, joining the running driver, holds its gimbal."""
    runner = tmp_path / "skeleton_runner.py"
    runner.write_text(SKELETON_RUNNER)
    driver = [sys.executable, str(runner), str(HARDWARE_MD)]
    driver += ["--ros-args", "-p", f"watchdog_ms:={WATCHDOG_MS}"]
    # this project's gimbal behind the skeleton (the checker's heavy test load is 40x
    # the inertia the controller's nominal model assumes: BSMC-NN saturated on it and
    # rightly latched "gimbal lost")
    gimbal = {"SKELETON_PHYSICS": "gimbal"}
    proc = _no_plant_run(ros_env, tmp_path, driver, procs, driver_env=gimbal)
    out = proc.stdout + proc.stderr
    if proc.returncode != 0:
        # the device itself did not deliver the run's samples at 1 kHz (the launcher's
        # relay counts them, bag or no bag): a machine that cannot keep the driver's
        # pace, not the launcher; the same figures ending normally are a failure
        if "not a driver mistake" in out:  # the launcher's own relay stalled at the start
            pytest.skip(f"the launcher's relay did not run in time in this run:\n{out}")
        pace = re.search(r"relay: (\d+) received, (\d+) of the grid in \S+ s wall, (\S+) Hz", out)
        assert pace is not None, out
        received, steps, rate_hz = int(pace[1]), int(pace[2]), float(pace[3])
        if received < steps or not rate_hz >= MIN_DRIVER_RATE_HZ:
            pytest.skip(
                f"the machine did not keep the driver at 1 kHz in this run: {received} "
                f"samples, {rate_hz:g} Hz; launcher:\n{out}"
            )
    assert proc.returncode == 0, out + (tmp_path / "driver.log").read_text(errors="replace")
    m = re.search(r"run complete: .*?(\d+) commands", out)
    assert m is not None and int(m.group(1)) > 0, out
    # the gimbal held (the controller's own estimate: no ground truth from a driver)
    state = re.search(r"safety state at the end: (\w+)", out)
    assert state is not None and state[1] == "NORMAL", out + _controller_log(tmp_path)
    z1 = re.search(r"\[mrad\]: elevation RMS (\S+) peak (\S+), azimuth RMS (\S+)", out)
    assert z1 is not None, out
    assert float(z1[1]) < MAX_SKELETON_Z1_RMS_MRAD, out
    assert float(z1[3]) < MAX_SKELETON_Z1_RMS_MRAD, out


def _controller_log(tmp_path: Path) -> str:
    log = tmp_path / "g" / "isp_controller.log"
    return "\n--- isp_controller.log ---\n" + log.read_text(errors="replace")[-3000:]


def test_launcher_names_a_best_effort_gyro(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    proc = _no_plant_run(ros_env, tmp_path, _fake("best_effort"), procs)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "isp/gyro is offered BEST_EFFORT; the controller needs RELIABLE" in out, out
    assert "no external driver" not in out, out


def test_launcher_refuses_wall_clock_stamps(
    ros_env: dict[str, str], tmp_path: Path, procs: list[Any]
) -> None:
    proc = _no_plant_run(ros_env, tmp_path, _fake("wall_stamps"), procs)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "stamps are off the sample grid" in out, out
    assert "run complete" not in out, out


def test_stamp_violations_count_samples_once() -> None:
    """A sample off the grid and off the encoder step is one bad sample ("991 of 545")."""
    from isp_conformance.items import stamps_item

    wall = [1_765_000_000_123_456_789 + i * 8_000_000 for i in range(545)]
    res = stamps_item("encoder.stamps", wall, 1_000_000, 8)
    assert not res.passed
    assert res.measured == "545 of 545 samples", res
    assert "off the sample grid" in res.detail, res
    good = stamps_item("encoder.stamps", [8_000_000 * i for i in range(10)], 1_000_000, 8)
    assert good.passed and good.measured == "0 of 10 samples"


def test_checker_reads_joint_names_in_any_order() -> None:
    from isp_conformance.checker import _map_names

    assert _map_names(["azimuth_joint", "elevation_joint"], [1.0, 2.0]) == [2.0, 1.0]
    assert _map_names([], [1.0, 2.0]) == [1.0, 2.0]
    assert _map_names(["elevation_joint", "azimuth_joint"], [1.0, 2.0]) == [1.0, 2.0]
    assert _map_names(["elevation_joint", "other"], [1.0, 2.0]) is None
    assert _map_names(["elevation_joint", "azimuth_joint"], [1.0, 2.0, 3.0]) is None


def test_limit_pulses_have_zero_net_impulse() -> None:
    from isp_conformance.checker import PULSES, _phases
    from isp_conformance.items import Limits

    lim = Limits(gyro_rate_hz=1000.0, encoder_rate_hz=125.0, torque_limit_nm=0.5, watchdog_ms=10)
    by = {p.name: p for p in _phases(lim)}
    # each pulse lasts lim.pulse_samples commands, so the impulse is the sum of torques
    for axis in (0, 1):
        assert sum(by[n].torque_nm[axis] for n in PULSES) == 0.0
    assert lim.pulse_samples == 50


def test_relay_clock_reaches_the_end_when_the_driver_skips_ticks() -> None:
    """--no-plant: /clock once per block of clock_every samples and at the run's end,
    also when the driver's stamps skip the block's multiple (a driver that fell behind)."""
    from types import SimpleNamespace

    from isp_bringup.graph import _DriverRelay

    def relay(n_steps: int) -> tuple[Any, list[int]]:
        r: Any = object.__new__(_DriverRelay)
        sent: list[int] = []
        r.dt_ns, r.n_steps, r.clock_every = 1_000_000, n_steps, 10
        r.last_k, r.received, r.first_wall, r.error, r._topic = -1, 0, None, "", "/isp/gyro"
        r.created_wall = time.monotonic()
        r._clock = SimpleNamespace(clock=None)
        r._pub = SimpleNamespace(publish=lambda m: sent.append(m.clock.nanosec // 1_000_000))
        return r, sent

    def gyro(k: int) -> Any:
        return SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=k * 1_000_000))
        )

    r, sent = relay(200)
    for k in range(0, 206):
        r._on_gyro(gyro(k))
    assert sent == list(range(0, 201, 10)) and not r.error  # as every 10th, to the end
    r, sent = relay(200)
    for k in [*range(0, 143), *range(151, 188), 203, 204]:  # skips 143-150 and 188-202
        r._on_gyro(gyro(k))
    assert sent == [*range(0, 141, 10), 151, *range(160, 181, 10), 203] and not r.error
    r, sent = relay(205)  # a run length off the block grid: its last sample still sent
    for k in range(0, 210):
        r._on_gyro(gyro(k))
    assert sent == [*range(0, 201, 10), 205]
    # the first sample past the run's end: a driver stamping from elsewhere (its stamp
    # far beyond the relay's age), or the relay itself late (a start-up stall)
    r, sent = relay(200)
    r._on_gyro(gyro(5000))  # 5 s into a relay just made
    assert "not counted from the driver's start" in r.error and not sent
    r, sent = relay(200)
    r.created_wall -= 3.3  # subscribed 3.3 s ago, then did not run (CI, 2026-12-17)
    r._on_gyro(gyro(3238))
    assert "relay took its first /isp/gyro sample only at stamp 3.238 s" in r.error, r.error
    assert "not a driver mistake" in r.error and "3.3 s after" in r.error


def test_a_burst_says_nothing_of_the_drivers_pace() -> None:
    from isp_bringup.graph import MIN_PACE_SPAN_S, DriverPace

    assert math.isnan(DriverPace(2042, 3240, 0.004).rate_hz())  # one queued burst
    assert DriverPace(2001, 2001, 2.0).rate_hz() == 1000.0
    assert DriverPace(3, 3, MIN_PACE_SPAN_S).rate_hz() == 20.0
