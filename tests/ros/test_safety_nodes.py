"""Safety in the nodes (docs/SAFETY.md "In the nodes"): each condition injected into real
node processes in an isolated ROS domain.

* Lock-step: a fault scenario (command link + a 3 ms gyro dropout) through the whole graph
  equals ``simulate()`` to 1e-9 rad, safety states included.
* Real time, a test process plays the plant (gyro, encoder, reference at ~1 kHz wall)
  against the real ``isp_controller`` with the supervisor on: gyro dropout (publishing
  stops), stale encoder, time jump back (stamps restart), gyro out of range (+ the
  clear_fault service). Every torque command must stay finite and within the limit, and
  /diagnostics must show the documented reaction.
* Real time, the real plant: the controller is killed and restarted; meanwhile the
  plant's watchdog holds the torque at zero (truth and /diagnostics), and the new
  controller takes over from zero torque without a jump beyond its normal steps.

Every wait is bounded; pacing the fake sensor stream by the wall clock is the data
source's rate, not synchronisation (every check waits for an observable condition).
"""

from __future__ import annotations

import math
import re
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import REPO, write_params
from isp_bringup.graph import write_overrides

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DT_S = 1e-3
DT_NS = 1_000_000
JOINTS = ["elevation_joint", "azimuth_joint"]

#: Real-time overrides of every test here. The wall-clock gyro timeout is raised from
#: 5 ms to 50 ms: a Python test publisher on a shared 2-core machine can stall for a few
#: ms, and these tests must see only the faults they inject.
RT = {
    "ros.time_mode": "realtime",
    "use_sim_time": False,
    "scenario.duration_s": 300.0,
    "safety.enabled": True,
    "safety.gyro_timeout_s": 0.05,
    "ros.diagnostics_period_s": 0.1,
    # the fake plant does not move with the torque: to the supervisor it is a lost
    # gimbal (saturated, growing error) once the reference moves; not what these test
    "safety.saturation_error_rad": 10.0,
}
#: For the tests that inject no gyro dropout: a stalled test publisher must not look like one.
NO_DROPOUT = pytest.mark.parametrize("fake", [{"safety.gyro_timeout_s": 0.5}], indirect=True)


def _limit_nm() -> float:
    from isp_core.motor import MotorParams

    from isp_core.config import load_node_params

    return float(MotorParams.from_params(load_node_params("isp_controller")).torque_limit_nm)


# ----------------------------------------------------------------------------- fake plant
class FakePlant:
    """The plant side of the interface, played by the test process (no physics)."""

    def __init__(self, node: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from isp_ros_common.qos import reliable_qos
        from sensor_msgs.msg import Imu, JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        self.node = node
        self.next_k = 0  # the next sample stamp of the stream
        #: The controller's wall-clock gyro timeout in this test [s] (set by the fixture).
        self.gyro_timeout_s = math.inf
        #: Longest wall time between two samples of one stream [s]: the test process
        #: stalled (a loaded machine), a dropout the test did not inject.
        self.max_stall_s = 0.0
        self._last_pub_wall: float | None = None
        self._Imu, self._JS, self._JT, self._JTP = Imu, JointState, JointTrajectory, None
        self._JTP = JointTrajectoryPoint
        self.gyro_pub = node.create_publisher(Imu, "isp/gyro", reliable_qos(10))
        self.enc_pub = node.create_publisher(JointState, "isp/joint_states", reliable_qos(10))
        self.ref_pub = node.create_publisher(JointTrajectory, "isp/reference", reliable_qos(100))
        #: (arrival wall time, k, [el, az]) of every torque command
        self.commands: list[tuple[float, int, list[float]]] = []
        #: (k, safety state code) from controller/signals, in arrival order
        self.states: list[tuple[int, int]] = []
        #: latest /diagnostics entries by name: (level, message, {key: value})
        self.diag: dict[str, tuple[int, str, dict[str, str]]] = {}
        node.create_subscription(JointState, "isp/torque_command", self._on_cmd, reliable_qos(100))
        node.create_subscription(
            Float64MultiArray, "isp/controller/signals", self._on_sig, reliable_qos(2000)
        )
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)

    def _on_cmd(self, msg: Any) -> None:
        k = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // DT_NS
        self.commands.append((time.monotonic(), int(k), [float(v) for v in msg.effort]))

    def _on_sig(self, msg: Any) -> None:
        from isp_ros_common.wire import read_multiarray

        for t_s, rows in read_multiarray(msg):  # a block of samples
            self.states.append((round(t_s / DT_S), int(rows["safety_state"][0])))

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            self.diag[st.name] = (
                st.level[0] if isinstance(st.level, bytes) else int(st.level),
                st.message,
                {kv.key: kv.value for kv in st.values},
            )

    def safety(self) -> tuple[int, str, dict[str, str]] | None:
        return self.diag.get("isp_controller: safety")

    def publish(
        self,
        k: int,
        gyro: tuple[float, float, float],
        enc: tuple[float, float] | None,
        effort: tuple[float, float] | None = None,
    ) -> None:
        now = time.monotonic()
        if self._last_pub_wall is not None:
            self.max_stall_s = max(self.max_stall_s, now - self._last_pub_wall)
        self._last_pub_wall = now
        sec, nsec = divmod(k * DT_NS, 1_000_000_000)
        if enc is not None:
            m = self._JS()
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            m.name = JOINTS
            m.position = list(enc)
            if effort is not None:  # the drive's echo of the torque it applied
                m.effort = list(effort)
            self.enc_pub.publish(m)
        g = self._Imu()
        g.header.stamp.sec, g.header.stamp.nanosec = sec, nsec
        g.header.frame_id = "elevation_link"
        g.angular_velocity.x, g.angular_velocity.y, g.angular_velocity.z = gyro
        g.orientation_covariance[0] = -1.0
        g.linear_acceleration_covariance[0] = -1.0
        self.gyro_pub.publish(g)
        r = self._JT()
        r.header.stamp.sec, r.header.stamp.nanosec = sec, nsec
        r.joint_names = JOINTS
        p = self._JTP()
        p.positions, p.velocities, p.accelerations = [0.1, 0.0], [0.0, 0.0], [0.0, 0.0]
        r.points = [p]
        self.ref_pub.publish(r)

    def spin_for(self, wall_s: float) -> None:
        """Take callbacks for ``wall_s`` (a pause of the data source, not a wait on state)."""
        import rclpy

        self._last_pub_wall = None  # a pause of the stream, not a stall
        end = time.monotonic() + wall_s
        while (left := end - time.monotonic()) > 0:
            rclpy.spin_once(self.node, timeout_sec=min(left, 0.01))

    def stream(
        self,
        k0: int,
        n: int,
        gyro: Callable[[int], tuple[float, float, float]] = lambda k: (0.0, 0.0, 0.0),
        encoder: bool = True,
        effort: Callable[[int], tuple[float, float]] | None = None,
    ) -> int:
        """Publish samples ``k0 .. k0+n-1`` paced at 1 kHz wall; returns the next k."""
        import rclpy

        t0 = time.monotonic()
        for i in range(n):
            k = k0 + i
            enc = (0.1, 0.0) if encoder and k % 8 == 0 else None
            self.publish(k, gyro(k), enc, None if effort is None else effort(k))
            due = t0 + (i + 1) * DT_S
            while (left := due - time.monotonic()) > 0:
                rclpy.spin_once(self.node, timeout_sec=left)
            rclpy.spin_once(self.node, timeout_sec=0.0)
        return k0 + n

    def until(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin until ``cond()`` (bounded), keeping no sensor stream going."""
        import rclpy

        self._last_pub_wall = None  # a pause of the stream, not a stall
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.02)
            if cond():
                return
        self.fail(what, timeout_s)

    def stream_until(
        self, k: int, cond: Callable[[], bool], timeout_s: float, what: str, **kw: Any
    ) -> int:
        """Keep streaming (chunks of 50 samples) until ``cond()``; returns the next k."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            k = self.stream(k, 50, **kw)
            if cond():
                return k
        self.fail(what, timeout_s)

    def fail(self, what: str, timeout_s: float) -> None:
        """Fail naming the diagnostics; skip when the controller latched the gyro lost
        over a stall of this test's own stream (a loaded machine: not the injected fault)."""
        s = self.safety()
        if (
            s is not None
            and s[1].startswith("FAULT: gyro lost")
            and self.max_stall_s >= self.gyro_timeout_s
        ):
            pytest.skip(
                f"this test's sample stream stalled {self.max_stall_s:.2f} s (the machine), "
                f"beyond the controller's gyro timeout {self.gyro_timeout_s:g} s: it latched "
                f"{s[1]!r}, a dropout the test did not inject ({what})"
            )
        pytest.fail(f"{what} within {timeout_s} s; diagnostics: {s}")

    def signals_up_to(self, k: int, timeout_s: float = 10.0) -> None:
        """Wait (bounded) until controller/signals of stamp >= ``k`` arrived.

        /diagnostics and the signals are separate topics: a state seen on one may not
        have been taken from the other yet.
        """
        self.until(
            lambda: bool(self.states) and self.states[-1][0] >= k,
            timeout_s,
            f"no controller signals up to sample {k}",
        )

    def check_commands(self, limit_nm: float) -> None:
        assert self.commands, "no torque command received"
        eff = np.array([c[2] for c in self.commands])
        assert eff.shape[1] == 2
        assert np.isfinite(eff).all(), "a non-finite torque command was published"
        assert np.abs(eff).max() <= limit_nm + 1e-12, f"torque beyond +-{limit_nm} N m"


@pytest.fixture
def ros_node(ros_env: dict[str, str]) -> Iterator[Any]:
    """The test's node. It plays a device and observes the controller as a recorder
    would, so it runs at the recorders' priority (isp_ros_common.rt.support_priority):
    at normal scheduling, under SCHED_FIFO nodes, its DDS threads answered discovery so
    late that a restarted controller's first commands went out before it had matched."""
    import rclpy
    from isp_ros_common.rt import reset_scheduling, set_fifo_priority, support_priority
    from rclpy.node import Node

    from isp_core.config import load_node_params

    rclpy.init()
    node = Node("safety_test")
    prio = int(load_node_params("isp_controller")["ros.realtime_priority"])
    set_fifo_priority(support_priority(prio))
    try:
        yield node
    finally:
        reset_scheduling()
        node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def fake(
    launch: Any, ros_node: Any, tmp_path: Path, request: pytest.FixtureRequest
) -> Iterator[tuple[FakePlant, Any]]:
    """The real controller (supervisor on, real time) fed by the test's fake plant.

    Tests that do not inject a gyro dropout raise the wall-clock gyro timeout to 0.5 s
    (``@pytest.mark.parametrize("fake", [...], indirect=True)`` sets the overrides).
    """
    params = {**RT, **getattr(request, "param", {})}
    over = write_params(tmp_path / "rt.yaml", params)
    ctrl = launch("isp_controller", SCENARIO, over)
    plant = FakePlant(ros_node)
    plant.gyro_timeout_s = float(params["safety.gyro_timeout_s"])
    ctrl.wait_for(r"isp_controller ready: .*safety supervisor on", timeout_s=60.0)
    # the controller creates its command publisher once our publishers matched, and
    # steps once it sees us subscribed to it: stream until commands come back
    plant.next_k = plant.stream_until(
        0, lambda: len(plant.commands) > 20, 60.0, "no torque commands"
    )
    yield plant, ctrl
    plant.check_commands(_limit_nm())
    assert ctrl.proc.poll() is None, ctrl.output()[-3000:]


def _normal(plant: FakePlant) -> bool:
    s = plant.safety()
    return s is not None and s[2].get("state") == "NORMAL"


# ----------------------------------------------------------------------------- real time
def test_matched_but_silent_inputs_are_named(launch: Any, ros_node: Any, tmp_path: Path) -> None:
    """Inputs whose publishers matched but sent nothing for ros.peer_timeout_s: one
    warning naming what is missing (a restarted controller waited silently for a minute
    once); still waiting, and it starts when the samples come."""
    over = write_params(tmp_path / "rt.yaml", {**RT, "ros.peer_timeout_s": 2.0})
    ctrl = launch("isp_controller", SCENARIO, over)
    plant = FakePlant(ros_node)  # the publishers match; nothing is sent yet
    ctrl.wait_for(r"inputs matched", timeout_s=60.0)
    ctrl.wait_for(
        r"no gyro, encoder, reference sample within ros.peer_timeout_s = 2 s although the "
        r"publishers are matched \(received: gyro 0, encoder 0, reference 0\)",
        timeout_s=30.0,
    )
    assert ctrl.proc.poll() is None, ctrl.output()[-3000:]
    plant.stream_until(0, lambda: len(plant.commands) > 20, 60.0, "no torque commands")
    assert len(re.findall("no gyro, encoder, reference sample", ctrl.output())) == 1


def test_a_silence_before_the_gyro_is_steady_has_no_stand_ins(
    launch: Any, ros_node: Any, tmp_path: Path
) -> None:
    """The start rule: a gyro that stops after its first few samples (a source, or a
    transport, still starting) gets no stand-in steps: their commands would name samples
    the plant may not have sent. Said once; the controller answers when samples come."""
    over = write_params(tmp_path / "rt.yaml", RT)
    ctrl = launch("isp_controller", SCENARIO, over)
    plant = FakePlant(ros_node)
    ctrl.wait_for(r"isp_controller ready: .*safety supervisor on", timeout_s=60.0)
    k = 0
    deadline = time.monotonic() + 60.0
    while not plant.commands and time.monotonic() < deadline:
        k = plant.stream(k, 2)  # a few samples at a time until the first answer
    assert plant.commands, "no torque command"
    # (a controller that starts late begins with the newest sample it has, then steps
    # every one streamed after it, answered yet or still in flight: those are its steps)
    first = min(c[1] for c in plant.commands)
    if k - first > 40:
        pytest.skip(
            f"the controller began at sample {first} with {k - first} samples streamed "
            "from there: the stream was steady before the silence"
        )
    plant.spin_for(0.3)  # the silence (the fault), beyond safety.gyro_timeout_s
    ctrl.wait_for(r"before the stream was steady .*: waiting for it, no stand-in steps", 10.0)
    assert max(c[1] for c in plant.commands) < k, plant.commands[-5:]
    plant.stream_until(k, lambda: max(c[1] for c in plant.commands) >= k + 20, 30.0, "answers")
    assert ctrl.proc.poll() is None, ctrl.output()[-3000:]


def test_gyro_dropout_latches_fault_and_zero_torque(fake: tuple[FakePlant, Any]) -> None:
    plant, ctrl = fake
    k = plant.stream_until(plant.next_k, lambda: _normal(plant), 30.0, "safety not NORMAL")
    n_before = len(plant.commands)
    # the gyro stops (encoder and reference too: the plant is gone) for 0.6 s > 50 ms
    plant.until(
        lambda: (s := plant.safety()) is not None and s[2]["state"] == "FAULT",
        10.0,
        "no FAULT after the gyro stopped",
    )
    level, message, values = plant.safety()  # type: ignore[misc]
    assert level == 2 and message.startswith("FAULT: gyro lost"), message
    assert int(values["faults_latched"]) >= 1 and int(values["gyro_timeouts"]) >= 1
    # the stand-in steps published zero torque, stamped on the sample grid after the gap
    during = [c for c in plant.commands[n_before:] if c[1] >= k]
    assert during, "no command during the dropout"
    assert all(c[2] == [0.0, 0.0] for c in during), (k, during[:5], plant.states[-80:])
    assert "stepping the supervisor without one" in ctrl.output()
    # the gyro comes back: the fault stays latched (zero torque) until clear_fault
    n_back = len(plant.commands)
    plant.stream(k + 2000, 100)
    # the answers may still be on their way when the stream ends (a slow machine)
    plant.until(lambda: len(plant.commands) > n_back, 10.0, "no command after the gyro returned")
    back = plant.commands[n_back:]
    assert back and all(c[2] == [0.0, 0.0] for c in back)


def _controller_counts(plant: FakePlant, after_k: int) -> dict[str, int]:
    """The controller's own input counts from a report made after it stepped ``after_k``."""
    main = "isp_controller: /isp_controller"
    plant.until(
        lambda: main in plant.diag and int(plant.diag[main][2]["step"]) > after_k,
        10.0,
        f"no controller report after sample {after_k}",
    )
    keys = ("gyro_samples_received", "gyro_samples_missing", "encoder_samples_missing",
            "reference_samples_missing", "commands_published")  # fmt: skip
    return {key: int(plant.diag[main][2][key]) for key in keys}


@NO_DROPOUT
def test_the_controller_counts_the_samples_it_never_got(fake: tuple[FakePlant, Any]) -> None:
    """Its /diagnostics name the gyro, encoder and reference samples lost on the way to
    it (a soak judges losses from them, bench/bench_soak.py --light)."""
    plant, _ = fake
    k = plant.stream_until(plant.next_k, lambda: _normal(plant), 30.0, "safety not NORMAL")
    before = _controller_counts(plant, k - 1)
    # samples k .. k + 15 never sent (two encoder samples among them), then 200 more
    end = plant.stream(k + 16, 200)
    after = _controller_counts(plant, end - 1)
    assert after["gyro_samples_received"] - before["gyro_samples_received"] == 200, after
    assert after["gyro_samples_missing"] - before["gyro_samples_missing"] == 16, (before, after)
    assert after["encoder_samples_missing"] - before["encoder_samples_missing"] == 2
    assert after["reference_samples_missing"] - before["reference_samples_missing"] == 16
    assert after["commands_published"] > before["commands_published"]


@NO_DROPOUT
def test_stale_encoder_falls_back_then_recovers(fake: tuple[FakePlant, Any]) -> None:
    plant, _ = fake
    k = plant.stream_until(plant.next_k, lambda: _normal(plant), 30.0, "safety not NORMAL")
    gyro = lambda k: (0.05, 0.0, 0.0)  # noqa: E731  (a moving gimbal: damping shows)
    n0 = len(plant.states)
    k = plant.stream_until(
        k,
        lambda: (s := plant.safety()) is not None and s[2]["state"] == "FALLBACK",
        10.0,
        "no FALLBACK without encoder samples",
        gyro=gyro,
        encoder=False,
    )
    level, message, values = plant.safety()  # type: ignore[misc]
    assert level == 1 and message.startswith("FALLBACK: no encoder sample for"), message
    assert int(values["encoder_fallbacks"]) >= 1
    # the fallback law T = -K [omega_Px, omega_Az] opposes the measured rate; the
    # diagnostics may overtake the commands answering the last chunk: wait for them
    plant.until(
        lambda: any(c[1] >= k - 50 for c in plant.commands),
        10.0,
        "no command answering the last samples streamed",
    )
    fallback = [c for c in plant.commands if c[1] >= k - 50]
    assert fallback and all(c[2][0] < 0.0 for c in fallback), fallback[:3]
    # encoder back: RECOVERING (ramp) then NORMAL, seen per step in controller/signals
    k = plant.stream_until(k, lambda: _normal(plant), 10.0, "not NORMAL again", gyro=gyro)
    plant.signals_up_to(k - 1)
    seq = [s for _, s in plant.states[n0:]]
    assert 2 in seq and 1 in seq, sorted(set(seq))
    assert seq.index(1, seq.index(2)) > seq.index(2)  # fallback, then the ramp


@NO_DROPOUT
def test_time_jump_back_reinitialises_and_ramps(fake: tuple[FakePlant, Any]) -> None:
    plant, ctrl = fake
    k = plant.stream_until(plant.next_k, lambda: _normal(plant), 30.0, "safety not NORMAL")
    k = plant.stream(k, 300)
    jumps0 = int(plant.safety()[2]["time_jumps"])  # type: ignore[index]
    # the stamps start again at 1 (a bag looping / a plant restarted)
    k = plant.stream_until(
        1,
        lambda: (s := plant.safety()) is not None and int(s[2]["time_jumps"]) > jumps0,
        10.0,
        "time jump not counted",
    )
    assert "time jump back" in ctrl.output()
    seq = plant.states

    def backs() -> list[int]:
        return [i for i in range(1, len(seq)) if seq[i][0] < seq[i - 1][0]]

    plant.until(lambda: bool(backs()), 10.0, "no signals of the new time line")
    assert len(backs()) == 1, backs()
    i = backs()[0]
    # RECOVERING at the first step on the new time line (real time may skip samples
    # that a newer one overtook, so it need not be stamp 1), NORMAL before
    assert seq[i][1] == 1 and seq[i][0] < k, seq[i - 2 : i + 3]
    assert seq[i - 1][1] == 0, seq[i - 2 : i + 3]
    # on along the new time line (a loaded machine may have streamed it past 400 already
    # before the jump was counted: starting again at 400 would be a second jump back)
    k = plant.stream_until(max(k, 400), lambda: _normal(plant), 10.0, "not NORMAL after the jump")
    # exactly one jump back (a controller falling behind on a loaded machine may add a
    # forward jump of its own: skipped samples, which the supervisor counts too)
    main = plant.diag["isp_controller: /isp_controller"][2]
    assert main["time_jumps_back_seen"] == "1", main
    assert int(plant.safety()[2]["time_jumps"]) >= jumps0 + 1  # type: ignore[index]
    # the controller kept answering on the new time line (streamed, bounded, until 50
    # answers came: a loaded machine may still be delivering them when NORMAL shows)
    cmds = plant.commands

    def jumps() -> list[int]:
        return [i for i in range(1, len(cmds)) if cmds[i][1] < cmds[i - 1][1]]

    plant.stream_until(
        k,
        lambda: len(jumps()) == 1 and len(cmds) - jumps()[0] > 50,
        10.0,
        "fewer than 50 answers on the new time line",
    )
    jump = jumps()
    assert len(jump) == 1 and cmds[jump[0]][1] < 400, jump


@NO_DROPOUT
def test_a_measured_torque_echo_is_named(fake: tuple[FakePlant, Any]) -> None:
    """A driver whose joint state carries a measured torque (K_T * i), never a command
    sent bit for bit: one warning that the command age is unknown, /diagnostics says so,
    and the loop runs on (docs/HARDWARE.md)."""
    plant, ctrl = fake

    def main() -> dict[str, str]:
        entry = plant.diag.get("isp_controller: /isp_controller")
        return {} if entry is None else entry[2]

    def measured(k: int) -> tuple[float, float]:
        return (0.01 + 1e-7 * k, -0.02)

    k = plant.stream_until(
        plant.next_k,
        lambda: main().get("drive_echo", "").startswith("no match"),
        30.0,
        "no 'drive_echo: no match' on /diagnostics",
        effort=measured,
    )
    ctrl.wait_for(r"drive echo: 250 efforts .* matched no command sent", timeout_s=10.0)
    assert main()["drive_echoes_matched"] == "0", main()
    assert int(main()["drive_echoes_unmatched"]) >= 250, main()
    plant.stream(k, 300, effort=measured)
    assert len(re.findall("drive echo: 250 efforts", ctrl.output())) == 1
    assert _normal(plant), plant.safety()


@NO_DROPOUT
def test_gyro_out_of_range_faults_until_cleared(fake: tuple[FakePlant, Any]) -> None:
    from std_srvs.srv import Trigger

    plant, ctrl = fake
    k = plant.stream_until(plant.next_k, lambda: _normal(plant), 30.0, "safety not NORMAL")
    # 20 ms of clipped gyro readings (9 rad/s > safety.gyro_max_rad_s = 8.5), then valid
    # ones: a controller that falls behind in real time takes the newest sample and may skip
    # a single one, so the condition lasts a few samples, as a real saturated gyro does.
    k_bad_end = plant.stream(k, 20, gyro=lambda k: (9.0, 0.0, 0.0))
    k = plant.stream_until(
        k_bad_end,
        lambda: (s := plant.safety()) is not None and s[2]["state"] == "FAULT",
        10.0,
        "no FAULT after an out-of-range gyro sample",
    )
    level, message, _ = plant.safety()  # type: ignore[misc]
    assert level == 2 and message.startswith("FAULT: gyro out of range"), message
    k = plant.stream(k, 50)
    # latched: zero torque for every sample after the bad ones (by stamp: this process
    # may still be taking answers to earlier samples)
    plant.until(
        lambda: any(c[1] >= k - 10 for c in plant.commands),
        10.0,
        "no command answering the last samples streamed",
    )
    after = [c for c in plant.commands if c[1] >= k_bad_end]
    assert after and all(c[2] == [0.0, 0.0] for c in after), [c for c in after if any(c[2])][:3]
    client = plant.node.create_client(Trigger, "isp/controller/clear_fault")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    plant.until(future.done, 10.0, "clear_fault did not answer")
    assert future.result().success, future.result().message
    plant.stream_until(k, lambda: _normal(plant), 10.0, "not NORMAL after clear_fault")
    assert int(plant.safety()[2]["fault_clears"]) == 1  # type: ignore[index]
    assert "clear_fault: cleared (was FAULT" in ctrl.output()


# ----------------------------------------------------------------------------- restart
# real-time process timing (the VM stalled at times in this session): retried as the
# replay tests are; the assertions are unchanged
@pytest.mark.flaky(reruns=2)
def test_controller_restart_watchdog_then_bumpless_takeover(
    launch: Any, ros_node: Any, tmp_path: Path
) -> None:
    from isp_ros_common.qos import reliable_qos
    from std_msgs.msg import Float64MultiArray

    over = write_params(tmp_path / "rt.yaml", RT)
    # Between the kill and the new controller's first sample the plant holds zero torque
    # for as long as discovery takes (2-9 s measured here, Fast DDS finding the new
    # participant): the default mass imbalance (0.086 N m > the static friction) drops the
    # elevation meanwhile and the base motion drags it through friction, out of the
    # encoder range at times (the new controller then latches "encoder out of range", as
    # it should). This test is about the takeover: a balanced gimbal on a still base.
    bench = write_overrides(
        tmp_path / "bench.yaml",
        {
            "isp_plant": {"plant.imbalance.enabled": False},
            "isp_swing_table": {"profile.type": "still"},
        },
    )
    plant_p = launch("isp_plant", SCENARIO, over, bench)
    ctrl = launch("isp_controller", SCENARIO, over)
    launch("isp_swing_table", SCENARIO, over, bench)
    plant_p.wait_for(r"peers present: running", timeout_s=60.0)
    obs = FakePlant.__new__(FakePlant)  # only the subscriptions: the real plant publishes
    obs.node, obs.commands, obs.states, obs.diag = ros_node, [], [], {}
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    ros_node.create_subscription(JointState, "isp/torque_command", obs._on_cmd, reliable_qos(100))
    ros_node.create_subscription(DiagnosticArray, "/diagnostics", obs._on_diag, 50)
    truth: list[tuple[float, float, list[float]]] = []  # (wall, t_s, torque applied)

    def on_truth(msg: Any) -> None:
        from isp_ros_common.wire import read_multiarray

        now = time.monotonic()
        for t_s, rows in read_multiarray(msg):  # a block of samples
            truth.append((now, t_s, rows["torque_applied_nm"].tolist()))

    ros_node.create_subscription(Float64MultiArray, "isp/truth", on_truth, reliable_qos(2000))
    plant_diag = "isp_plant: /isp_plant"
    obs.until(lambda: len(obs.commands) > 500, 30.0, "no commands from the first controller")
    first = np.array([c[2] for c in obs.commands])
    ctrl.signal(signal.SIGKILL)
    assert ctrl.wait_exit(timeout_s=10.0) != 0
    obs.until(
        lambda: obs.diag.get(plant_diag, (0, "", {}))[2].get("watchdog") == "TRIPPED",
        10.0,
        "the plant's watchdog did not trip",
    )
    assert obs.diag[plant_diag][0] == 2

    # held safe: the truth shows zero applied torque from some sample on (commands in
    # flight when the watchdog tripped, or a controller stalled just before the kill,
    # may still show nonzero rows after a first zero one): 100 zero rows in a row ...
    def zero_run() -> bool:
        return len(truth) >= 100 and all(tr[2] == [0.0, 0.0] for tr in truth[-100:])

    obs.until(zero_run, 10.0, "no 100 samples of zero torque in truth")
    i_zero = len(truth) - 100
    obs.until(
        lambda: obs.diag[plant_diag][2].get("torque_applied_nm") == "[0, 0]",
        10.0,
        "plant diagnostics do not show zero torque",
    )
    # ... and keeps it until a controller is back
    held = truth[i_zero:]
    assert all(tr[2] == [0.0, 0.0] for tr in held), [tr for tr in held if tr[2] != [0.0, 0.0]][:3]
    # restart: the new controller finds the plant running and takes over
    n_old = len(obs.commands)
    ctrl2 = launch("isp_controller", SCENARIO, over)
    try:
        ctrl2.wait_for(r"bumpless takeover", timeout_s=60.0)
    except pytest.fail.Exception:
        # Seen here in about one run in five, never at a clean start: Fast DDS had not
        # matched the new participant's endpoints (either side) a minute after the old
        # one was SIGKILLed (docs/STATUS.md "Known gaps"); what this test judges is
        # the takeover, once the samples flow.
        if ctrl2.proc.poll() is None and re.search(
            r"waiting for the (first )?gyro", ctrl2.output()
        ):
            pytest.skip(
                "the restarted controller got no sample within 60 s (DDS discovery after a "
                "SIGKILL): " + ctrl2.output().strip().splitlines()[-1]
            )
        raise
    found = re.search(r"plant already running \(first sample (\d+)\)", ctrl2.output())
    assert found, ctrl2.output()[-2000:]
    k_takeover = int(found.group(1))
    obs.until(
        lambda: bool(truth) and truth[-1][1] >= (k_takeover + 300) * DT_S,
        30.0,
        "truth stopped after the restart",
    )
    obs.until(
        lambda: obs.diag.get(plant_diag, (0, "", {}))[2].get("watchdog") == "ok",
        10.0,
        "the plant's watchdog did not recover",
    )
    # the new controller's commands by their stamps (this observer may still have been
    # taking the first controller's last ones when the restart began, and it may have
    # matched the new publisher after its first commands: judged on the truth below)
    mine = [c for c in obs.commands[n_old:] if c[1] >= k_takeover]
    new = np.array([c[2] for c in mine]).reshape(-1, 2)
    limit = _limit_nm()
    assert np.isfinite(new).all() and (new.size == 0 or np.abs(new).max() <= limit + 1e-12)
    assert np.abs(first).max() <= limit + 1e-12
    # the takeover ramps in from zero: what the plant applied (truth row k = the torque
    # over the period that ended at k, from a command answering sample k - 1 or older)
    # stays inside the envelope limit * (k - 1 - k_takeover) dt / takeover_ramp_s, zero
    # up to the first command's period; before it the watchdog's zero
    # (the first controller's normal range is the full +-limit: it saturates at times)
    from isp_core.config import load_node_params

    ramp_s = float(load_node_params("isp_controller")["safety.takeover_ramp_s"])
    rows = {round(tr[1] / DT_S): tr[2] for tr in truth[i_zero:]}
    ks = np.array(sorted(k for k in rows if k_takeover - 50 <= k <= k_takeover + 300))
    applied = np.abs(np.array([rows[int(k)] for k in ks])).max(axis=1)
    envelope = limit * np.clip((ks - 1 - k_takeover) * DT_S / ramp_s, 0.0, 1.0)
    assert len(ks) >= 300, (len(ks), k_takeover)
    assert (applied <= envelope + 1e-12).all(), [
        (int(k), a, e) for k, a, e in zip(ks, applied, envelope, strict=True) if a > e + 1e-12
    ][:3]
    assert applied.max() > 0.0  # the new controller's torque reached the plant
    assert ctrl2.proc.poll() is None and plant_p.proc.poll() is None


# ----------------------------------------------------------------------------- lock-step
FAULT_SCENARIO = REPO / "config" / "scenarios" / "faults_command_link.yaml"
FAULT_DURATION_S = 0.5
#: A 3 ms gyro dropout (NaN samples: HOLDING) on top of the command-link fault.
DROPOUT = {
    "faults.gyro_dropout.enabled": True,
    "faults.gyro_dropout.start_s": 0.2,
    "faults.gyro_dropout.duration_s": 0.003,
    "faults.gyro_dropout.probability": 1.0,
    "faults.gyro_dropout.mode": "nan",
}


def _fault_scenario(path: Path) -> Path:
    """faults_command_link.yaml with DROPOUT merged into its isp_plant section.

    A file rather than launcher ``-p`` overrides: those are written unquoted, and rcl
    reads a bare ``nan`` (``faults.gyro_dropout.mode``) as a double.
    """
    import yaml

    class Quoted(yaml.SafeDumper):
        pass

    Quoted.add_representer(
        str, lambda d, v: d.represent_scalar("tag:yaml.org,2002:str", v, style='"')
    )
    doc = yaml.safe_load(FAULT_SCENARIO.read_text())
    tree = doc["isp_plant"]["ros__parameters"]
    for name, value in DROPOUT.items():
        *parents, leaf = name.split(".")
        cur = tree
        for part in parents:
            cur = cur.setdefault(part, {})
        cur[leaf] = value
    path.write_text(yaml.dump(doc, Dumper=Quoted, sort_keys=True), encoding="utf-8")
    return path


def test_lockstep_fault_scenario_equals_offline(tmp_path: Path) -> None:
    from conftest import bag_arrays, graph_env
    from isp_bringup.graph import run_graph
    from isp_core.safety import SafetyState
    from isp_core.simulation import Scenario, simulate

    scenario = _fault_scenario(tmp_path / "faults_command_link_dropout.yaml")
    run = run_graph(
        scenario,
        mode="lockstep",
        duration_s=FAULT_DURATION_S,
        log_dir=tmp_path / "graph",
        record_all=True,
        timeout_s=120.0,
        env=graph_env(50),
    )
    assert run.ok, run.message
    arr = bag_arrays(run.bag)
    scen = Scenario.load([scenario]).with_overrides(
        "/**", {"scenario.duration_s": FAULT_DURATION_S}
    )
    off = simulate(scen)
    n = off.t_s.shape[0]
    err = np.abs(arr["los_rad"][:n] - off.los_angle_rad[0]).max()
    assert err <= 1e-9, f"graph LOS differs from the offline simulation by {err:.3g} rad"
    # the commands that crossed the topic are the offline T_u (compared on the stamps the
    # recorder got: its torque_command reader keeps only ros.qos.sensor_depth messages,
    # and it may fall behind on a loaded machine)
    ck = arr["command_k"]
    sel = ck < n
    assert sel.sum() > n // 2
    np.testing.assert_allclose(
        arr["command_nm"][sel], off.torque_sent_nm[0][ck[sel]], rtol=0, atol=1e-12
    )
    # the applied torque differs from the sent one (the link delays and loses commands)
    assert np.abs(arr["torque_applied_nm"][1 : n + 1] - off.torque_sent_nm[0]).max() > 1e-6
    # the supervisor's states, step by step, as offline: HOLDING during the dropout
    assert off.safety_state is not None
    sk = arr["signals_k"]
    states = arr["signal_safety_state"][sk < n, 0].astype(int)
    assert len(states) > n // 2
    np.testing.assert_array_equal(states, off.safety_state[0][sk[sk < n]])
    assert int(SafetyState.HOLDING) in states.tolist()
    assert math.isfinite(float(np.abs(arr["command_nm"]).max()))
    # the new truth rows: no stop reached, elevation stops at the configured angles
    assert not arr["at_stop"].any()
    assert np.isfinite(arr["travel_min_rad"][:, 0]).all()
    assert np.isinf(arr["travel_max_rad"][:, 1]).all()  # azimuth on a slip ring
