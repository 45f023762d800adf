"""isp_plant: the gimbal plant of isp_core behind the interface a real driver offers.

Per control sample ``k`` (stamp ``k * dt``) it publishes, in this order:

1. ``joint_states`` (sensor_msgs/JointState, encoder positions) on encoder steps, with
   in ``effort`` the torque the drive applied over the period before (the command it
   held, bit for bit; NaN before the first): the controller finds which of its commands
   that was, and so the loop's delay (docs/SAFETY.md "Drive echo");
2. ``gyro`` (sensor_msgs/Imu, inner-gimbal rate in ``elevation_link``);
3. ``/clock`` = ``t_k``;
4. ``truth`` (std_msgs/Float64MultiArray, ground truth, layout in convert.TRUTH_LAYOUT),
   in blocks of ``ros.block_steps`` samples (the last block of a run, or at shutdown,
   may be shorter).

It applies the ``torque_command`` (sensor_msgs/JointState effort) stamped with the
sample it was computed from; a NaN/Inf/wrong-size command is refused and the last
safe torque is kept (a diagnostic counts it). Base motion comes from ``base/motion``
(blocks of samples).

Lock-step (``ros.time_mode: lockstep``): the plant advances ``t_k -> t_{k+1}`` only
when it holds the command of sample ``k`` and the base samples ``k`` and ``k+1``,
exactly the offline order of docs/DESIGN.md. Real time: a steady-clock tick every
``dt`` integrates with the command held (the newest received), a base sample not
there in time is dead-reckoned with the attitude kept continuous
(``isp_core.base_motion.BaseGapFiller``, docs/INTERFACES.md "Late base samples"), and
a watchdog sets the torque to zero when commands stop for ``ros.watchdog_ms``.

Fault injection (``faults.*``, docs/SAFETY.md): an ``isp_core.faults.FaultInjector``
alters the gyro and encoder samples before they are published and the command and
plant factors before each step, with the calls and order of ``isp_core.simulation``
(``on_gyro``, ``on_encoder``; then ``on_params`` / ``set_perturbation`` and
``on_command``), so a lock-step run with faults equals the offline one.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from isp_core.base_motion import BaseGapFiller
from isp_core.disturbances import BaseSample
from isp_core.kinematics import JOINT_NAMES, joint_angles_for_los
from isp_core.timing import DELAY_MARGIN_PERIODS
from isp_ros_common.arrival import StreamCount
from isp_ros_common.convert import TRUTH_LAYOUT, joint_vector
from isp_ros_common.diagnostics import ERROR, OK, WARN, LatencyStats, RateMeter, Status
from isp_ros_common.node_base import IspNode
from isp_ros_common.qos import reliable_qos
from isp_ros_common.spin import run_node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from isp_core import faults as core_faults
from isp_core import plant as core_plant
from isp_core import sensors
from isp_core.config import ParamSpec
from isp_ros_common import topics, wire

__all__ = ["PLANT_ROS_SPECS", "SCENARIO_SPECS", "PlantCore", "PlantNode", "main"]

#: Real time: lateness of a tick beyond this many periods pauses the emulated time.
SLIP_PERIODS = 2.0
#: Real time: buckets of the applied command's age (0 .. AGE_BUCKETS - 2 periods, then
#: "that many or more") in ``applied_command_age_steps``; past the delay margin, so that
#: ``steps_beyond_delay_margin`` is the sum of the buckets from the margin on.
AGE_BUCKETS = 6

PLANT_ROS_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "ros.watchdog_ms",
        "double",
        "real-time mode: torque is set to zero when no command arrived for this long [ms]",
        min_value=0.1,
        max_value=60000.0,
    ),
)

SCENARIO_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario.name", "string", "scenario name (for logs)", read_only=True),
    ParamSpec(
        "scenario.seed",
        "integer",
        "master seed of sensor noise and seeded profiles [-]",
        min_value=0,
        max_value=2**31 - 1,
        read_only=True,
    ),
    ParamSpec(
        "scenario.initial_los_rad",
        "double_array",
        "initial LOS angles in G [rad], [elevation, azimuth]",
        length=2,
        read_only=True,
    ),
)


class PlantCore:
    """The plant side of one control step, with the core calls of the offline loop.

    ``reset(base_0)`` -> ``sample(k)`` -> ``advance(cmd, base_k, base_k1)`` -> ...
    (docs/DESIGN.md "Time and the control step", steps 1 and 3).
    """

    def __init__(self, flat: dict[str, Any], dt_s: float, encoder_every: int) -> None:
        self.params = core_plant.PlantParams.from_params(flat)
        self.plant = core_plant.GimbalPlant(self.params, 1)
        seed = int(flat["scenario.seed"])
        self.gyro = sensors.RateGyro(sensors.GyroParams.from_params(flat), 1, dt_s, seed)
        self.encoder = sensors.Encoder(sensors.EncoderParams.from_params(flat), 1, seed)
        self.initial_los = np.asarray(flat["scenario.initial_los_rad"], dtype=np.float64).reshape(
            1, 2
        )
        self.encoder_every = encoder_every
        self.dt_s = float(dt_s)
        self.torque_limit_nm = float(self.params.motor.torque_limit_nm)
        #: None when no fault is enabled (the loop is then the plain one).
        self.faults = core_faults.make_fault_injector(flat, 1, dt_s, seed)
        self._pert0 = self.plant.perturbation
        #: The torque integrated over the last step (after the faults), (1, 2) [N m]:
        #: the encoder's effort. NaN before the first step.
        self.applied_nm = np.full((1, 2), np.nan)
        lim = self.params.travel_limits
        lo = np.full((1, 2), -np.inf)
        hi = np.full((1, 2), np.inf)
        for j in np.flatnonzero(lim.active):  # TravelLimits.active: joints with stops
            lo[0, j] = lim.min_rad[j]
            hi[0, j] = lim.max_rad[j]
        #: Stop angles per joint for the truth topic (+-inf: no stop on that joint).
        self.travel_min_rad, self.travel_max_rad = lo, hi

    def warm_up(self) -> None:
        """One step of scratch copies of the plant and sensors (nothing of self changes).

        The compiled kernels load on their first call (7 ms for the plant here): done at
        start-up instead of inside the first real-time period.
        """
        plant = core_plant.GimbalPlant(self.params, 1)
        base = BaseSample(
            0.0,
            np.array([[0.0, 0.0, 0.0, 1.0]]),
            np.zeros((1, 3)),
            np.array([[0.0, 0.0, 9.80665]]),
        )
        plant.reset(np.zeros((1, 2)), None, base)
        plant.step(np.zeros((1, 2)), base, base)
        gyro = sensors.RateGyro(self.gyro.params, 1, self.dt_s, 0)
        gyro.sample(plant.truth.omega_p_rad_s)
        sensors.Encoder(self.encoder.params, 1, 0).sample(plant.truth.joint_angles_rad)

    def reset(self, base_0: BaseSample) -> None:
        q0 = joint_angles_for_los(base_0.quat_gb_xyzw, self.initial_los)
        self.plant.reset(q0, None, base_0)

    def t_s(self, k: int) -> float:
        """``t_k`` as the offline loop computes it (``isp_core.simulation.step_time_s``)."""
        return k * self.dt_s

    def sample(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Gyro (1, 3) and, on encoder steps, encoder (1, 2) readings at ``t_k``.

        With faults, as delivered to the controller (after ``on_gyro`` / ``on_encoder``).
        """
        truth = self.plant.truth
        enc = self.encoder.sample(truth.joint_angles_rad) if k % self.encoder_every == 0 else None
        gyro = self.gyro.sample(truth.omega_p_rad_s)
        if self.faults is not None:
            t = self.t_s(k)
            gyro = self.faults.on_gyro(k, t, gyro)
            enc = self.faults.on_encoder(k, t, enc)
        return gyro, enc

    def advance(self, k: int, cmd: np.ndarray, base_k: BaseSample, base_k1: BaseSample) -> None:
        """Integrate ``[t_k, t_{k+1})`` with the command received for sample ``k``."""
        if self.faults is not None:
            t = self.t_s(k)
            pert = self.faults.on_params(t, self._pert0)
            if pert is not None:
                self.plant.set_perturbation(pert)
            cmd = self.faults.on_command(k, t, cmd)
        self.plant.step(cmd, base_k, base_k1)
        self.applied_nm = np.array(cmd, dtype=np.float64).reshape(1, 2)


class PlantNode(IspNode):
    """The plant node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__(
            "isp_plant",
            tuple(core_plant.PARAM_SPECS)
            + tuple(sensors.PARAM_SPECS)
            + tuple(core_faults.PARAM_SPECS)
            + SCENARIO_SPECS
            + PLANT_ROS_SPECS,
        )
        self.core = PlantCore(self.core_flat, self.dt_s, self.encoder_every)
        self.core.warm_up()
        self.watchdog_s = float(self.flat["ros.watchdog_ms"]) * 1e-3
        sq = reliable_qos(self.sensor_depth)
        # per-step topics carry CDR bytes (isp_ros_common.wire): raw subscriptions
        # Writer history as deep as a recorder may lag: a reliable KEEP_LAST writer drops
        # what a slow reader has not acknowledged once its history is full.
        pq = reliable_qos(self.record_depth)
        self._gyro_pub = self.create_publisher(Imu, topics.GYRO, pq)
        self._enc_pub = self.create_publisher(JointState, topics.ENCODER, pq)
        # /clock is created once the plant's own inputs have matched (see _peers_ready):
        # the swing table waits for it, so no base sample is lost to discovery.
        self._clock_pub: Any = None
        self._truth_pub = self.create_publisher(
            Float64MultiArray, topics.TRUTH, reliable_qos(self.record_depth)
        )
        self._cmd_sub = self.create_subscription(
            JointState, topics.TORQUE_COMMAND, self._on_command, sq, raw=True
        )
        self._base_sub = self.create_subscription(
            MultiDOFJointTrajectory,
            topics.BASE_MOTION,
            self._on_base,
            reliable_qos(self.stream_depth),
            raw=True,
        )
        # the plant is the /clock source: its own sim-time clock is set directly
        self._own_clock = self.lockstep and self.drive_own_clock()
        self._gyro_w = wire.GyroWriter(self.core.gyro.angular_velocity_variance())
        self._enc_w = wire.JointStateWriter(JOINT_NAMES, ("position", "effort"), frame_id="")
        self._clock_w = wire.ClockWriter()
        self._truth_w = wire.MultiArrayWriter(TRUTH_LAYOUT, JOINT_NAMES, self.block)

        self.base: dict[int, BaseSample] = {}
        self.commands: dict[int, np.ndarray] = {}
        self.k = 0
        self.phase = "waiting"  # waiting -> [starting, real time] -> running -> finished
        self.sample_sent = False
        self.safe_torque = np.zeros((1, 2))
        # statistics
        self.gyro_rate = RateMeter()
        self.enc_rate = RateMeter()
        self.sim_rate = RateMeter()
        self.refused = 0
        self.future_ignored = 0  # commands for samples not sent yet (stand-ins)
        self.last_refusal = ""
        self.commands_rx = 0
        self.saturated_steps = 0
        self.latency = LatencyStats()
        self.on_time = 0
        self.late = 0
        self.missed = 0  # real time: no new command at all for a period
        self.watchdog_trips = 0
        # real time: the base integrated over late base samples (dead-reckoned, the
        # attitude kept continuous when they resume); None before the start
        self._base_fill: BaseGapFiller | None = None
        self._resync_warned_rad = 0.0
        self.watchdog_active = False
        self.base_stale = 0  # base samples that arrived after their period was integrated
        # this node's own losses on its inputs (/diagnostics; docs/INTERFACES.md): the
        # commands' gaps include the samples the controller did not answer
        self.base_count = StreamCount()
        self.command_count = StreamCount()
        self._pub_wall: dict[int, float] = {}  # real time: samples not yet answered
        self._late_wall: dict[int, float] = {}  # ... and those answered after their deadline
        self._last_cmd_wall = 0.0
        self._t0_wall = 0.0
        self._latest_cmd_k = -1
        self.slips = 0  # real time: periods the emulated time paused (plant overrun)
        self.slipped_s = 0.0
        self.at_stop_steps = 0
        # real time: steps by the age of the command they integrate (the sample it
        # answers, periods before the step): 0 when it came within its period
        self.age_steps = [0] * AGE_BUCKETS
        self._beyond_window = 0  # ... at or beyond the delay margin, this diagnostics window
        self.start_diagnostics()
        if self.core.faults is not None:
            on = [n for n in core_faults.FAULT_NAMES if self.core.faults.params.enabled(n)]
            self.get_logger().info("fault injection on: " + ", ".join(on))
        self.get_logger().info(
            f"isp_plant ready ({self.flat['ros.time_mode']}, {self.n_steps} steps of "
            f"{self.dt_s * 1e3:g} ms, scenario '{self.flat['scenario.name']}')"
        )

    # ------------------------------------------------------------------ inputs
    def _on_base(self, msg: bytes) -> None:
        try:
            samples = wire.read_base_block(msg)
        except ValueError as exc:
            self.get_logger().error(f"malformed base motion block ignored: {exc}")
            return
        if isinstance(samples, str):
            k0 = wire.stamp_ns(msg) // self.dt_ns
            self.get_logger().error(f"base motion block from sample {k0} ignored: {samples}")
            return
        q, w, f = samples.quat_gb_xyzw, samples.omega_b_rad_s, samples.specific_force_b_m_s2
        for i, t_ns in enumerate(samples.stamps_ns):
            k = t_ns // self.dt_ns
            self.base_count.note(k)
            if k < self.k:
                # late (real time): that period is already integrated; keeping it would
                # grow the buffer for the rest of the run (the soak benchmark caught it).
                self.base_stale += 1
                continue
            self.base[k] = BaseSample(self.t_s(k), q[i : i + 1], w[i : i + 1], f[i : i + 1])
        if self.lockstep:
            self._advance_lockstep()

    def _on_command(self, raw: bytes) -> None:
        now = time.monotonic()
        try:
            msg = wire.read_joint_state(raw)
        except ValueError as exc:
            self.commands_rx += 1
            self._refuse(f"malformed torque command refused ({exc}); keeping last safe torque")
            return
        t_ns = msg.stamp_ns
        k, rem = divmod(t_ns, self.dt_ns)
        if rem or k < 0:
            self._refuse(f"stamp {t_ns} ns names no sample (period {self.dt_ns} ns)")
            return
        torque = joint_vector(msg, "effort", JOINT_NAMES)
        self.commands_rx += 1
        self.command_count.note(k)
        newest = self.k if self.sample_sent else self.k - 1
        if k > newest:
            # It answers no sample: a controller's stand-in for samples it did not get
            # (this plant paused or started late). Held as "the newest", it would shadow
            # the real answers behind it (a start-up once ran 326 ms on stand-in zeros).
            self.future_ignored += 1
            self.log_throttled(
                "future",
                f"command for sample {k} ignored: that sample was not sent yet (newest sent: "
                f"{newest}; {self.future_ignored} such commands so far); keeping the last one",
            )
            return
        if torque is None:
            self._refuse(
                f"command for sample {k} refused (need finite efforts for {list(JOINT_NAMES)}, "
                f"got names {list(msg.name)} efforts {list(msg.effort)}); keeping last safe torque"
            )
            torque = self.safe_torque
        else:
            self.safe_torque = torque
        self._last_cmd_wall = now
        if self.lockstep:
            self.commands[k] = torque
            self._advance_lockstep()
            return
        # real time: latency against the publication of the sample it answers
        sent = self._pub_wall.pop(k, None)
        if sent is not None:
            self.latency.add(now - sent)
            self.on_time += 1
        else:
            sent = self._late_wall.pop(k, None)
            if sent is not None:  # arrived after the next sample was due
                self.latency.add(now - sent)
                self.late += 1
        if k > self._latest_cmd_k:
            self._latest_cmd_k = k
            self.commands[0] = torque  # the held command
        if self.phase == "starting" and k == 0:
            self._start_clock(now)

    def _refuse(self, why: str) -> None:
        self.refused += 1
        self.last_refusal = why
        self.log_throttled("refused", why)

    # ------------------------------------------------------------------ stepping
    def _peers_ready(self) -> bool:
        """All peers present and matched on both ends (a late reader would lose samples)."""
        missing = []
        if self._clock_pub is None and self._base_sub.get_publisher_count() > 0:
            # deep writer history, as the data topics: a lagging bag recorder loses nothing
            self._clock_pub = self.create_publisher(
                Clock, topics.CLOCK, reliable_qos(self.record_depth)
            )
        if not self.readers_matched(self._gyro_pub):
            missing.append("a gyro subscriber (isp_controller) and every known gyro reader")
        if not self.readers_matched(self._enc_pub):
            missing.append("an encoder subscriber (isp_controller) and every known reader")
        if self._cmd_sub.get_publisher_count() == 0:
            missing.append("a torque command publisher (isp_controller)")
        if self.wait_for_recorder and (
            not self.readers_matched(self._truth_pub) or not self.recorder_ready()
        ):
            missing.append("the recorder (ros.wait_for_recorder)")
        if self._clock_pub is None or self._clock_pub.get_subscription_count() == 0:
            missing.append("a /clock subscriber (isp_swing_table)")
        if 0 not in self.base or 1 not in self.base:
            missing.append("base motion samples 0 and 1 (isp_swing_table)")
        if missing:
            self.wait_note("peers", "waiting for " + ", ".join(missing))
            return False
        return True

    def _resolved(self, name: str) -> str:
        return self.resolve_topic_name(name)

    def _start(self) -> None:
        self._base_fill = BaseGapFiller(self.base[0])
        self.core.reset(self.base[0])
        # Real time: sample 0 goes out now and the period clock starts when its command
        # arrives (docs/INTERFACES.md "Start"), so the first period is not lost to the
        # controller's first answer; at most ros.peer_timeout_s, then it runs anyway.
        self.phase = "running" if self.lockstep else "starting"
        self.k = 0
        self._t0_wall = time.monotonic()
        self._last_cmd_wall = self._t0_wall
        self.get_logger().info(
            "peers present: running"
            + (
                ""
                if self.lockstep
                else " (sample 0 sent; the period clock starts with its command)"
            )
        )
        self.progressed()
        self._publish_sample()

    def _start_clock(self, now: float) -> None:
        """Real time: period 0 starts now (its command came, or the wait ended)."""
        self.phase = "running"
        self._t0_wall = now
        self._last_cmd_wall = now
        self.progressed()

    def _publish_sample(self) -> None:
        k = self.k
        t_ns = self.t_ns(k)
        gyro, enc = self.core.sample(k)
        if enc is not None:
            self._enc_pub.publish(self._enc_w.fill(t_ns, enc, self.core.applied_nm))
            self.enc_rate.tick()
        self._gyro_pub.publish(self._gyro_w.fill(t_ns, gyro))
        if not self.lockstep:
            self._pub_wall[k] = time.monotonic()
        self.gyro_rate.tick()
        if k % self.clock_every == 0 or k >= self.n_steps:
            self._clock_pub.publish(self._clock_w.fill(t_ns))
        tr = self.core.plant.truth
        block = self._truth_w.add(
            self.t_s(k),
            (
                tr.los_angles_rad,
                tr.los_rates_rad_s,
                tr.joint_angles_rad,
                tr.joint_rates_rad_s,
                tr.applied_torque_nm,
                tr.friction_torque_nm,
                tr.at_stop.astype(np.float64),
                self.core.travel_min_rad,
                self.core.travel_max_rad,
            ),
        )
        if block is not None:
            self._truth_pub.publish(block)
        # (ndarray.any: a third of np.any's cost per call, twice a period)
        if k > 0 and tr.saturated.any():
            self.saturated_steps += 1
        if k > 0 and tr.at_stop.any():
            self.at_stop_steps += 1
        self.sample_sent = True
        if k >= self.n_steps:
            self._flush_truth()
            self.phase = "finished"
            self.get_logger().info(f"run finished at t = {self.t_s(k):g} s ({k} steps)")

    def _step(self, torque: np.ndarray, base_k: BaseSample, base_k1: BaseSample) -> None:
        self.core.advance(self.k, torque, base_k, base_k1)
        self.base.pop(self.k, None)
        self.k += 1
        self.sim_rate.tick()
        self.sample_sent = False

    def _advance_lockstep(self) -> None:
        if self.phase == "waiting":
            if not self._peers_ready():
                return
            self._start()
        while self.phase == "running":
            k = self.k
            torque = self.commands.get(k)
            base_k1 = self.base.get(k + 1)
            if torque is None or base_k1 is None:
                return
            del self.commands[k]
            self._step(torque, self.base[k], base_k1)
            self.progressed()
            self._publish_sample()

    def _tick_realtime(self, now: float) -> float:
        """Advance one period if it is due on the steady clock; seconds to the next.

        One period per call: between two calls the executor takes the commands and
        base samples that arrived (a late plant catches up without starving them).
        """
        if self.phase == "starting":
            if now - self._t0_wall <= self.peer_timeout_s:
                return 0.001
            self.get_logger().warning(
                f"no command for sample 0 within ros.peer_timeout_s = {self.peer_timeout_s:g} s:"
                " starting the clock without it (zero torque until commands come)"
            )
            self._start_clock(now)
        if self.phase == "running":
            due = self._due_wall()
            if now < due:
                return due - now
            late = now - due
            if late > SLIP_PERIODS * self.dt_s:
                # The emulator itself overran (scheduling, throttling): the emulated time
                # pauses with it instead of integrating the missed periods in a burst on
                # stale commands, which no physical gimbal would see.
                self.slips += 1
                self.slipped_s += late
                self.note_freeze(late)
                self._t0_wall += late
                # the watchdog counts emulated time without a command: a controller
                # frozen with the emulator (a whole-machine stall) did not miss anything
                self._last_cmd_wall = min(now, self._last_cmd_wall + late)
                if self.slips == 1 or self.slips % 100 == 0:
                    self.get_logger().warning(
                        f"plant overran by {late * 1e3:.1f} ms at sample {self.k}: emulated "
                        f"time paused ({self.slips} slips, {self.slipped_s * 1e3:.0f} ms so far)"
                    )
            k = self.k
            sent = self._pub_wall.pop(k, None)
            if sent is not None:
                self.missed += 1  # no command for sample k before the next was due
                self._late_wall[k] = sent
                if len(self._late_wall) > 1000:
                    self._late_wall.pop(min(self._late_wall))
            if now - self._last_cmd_wall > self.watchdog_s:
                if not self.watchdog_active:
                    self.watchdog_trips += 1
                    self.get_logger().warning(
                        f"watchdog: no command for {self.watchdog_s * 1e3:g} ms, torque -> 0"
                    )
                self.watchdog_active = True
                torque = np.zeros((1, 2))
            else:
                if self.watchdog_active:
                    self.get_logger().info("watchdog: commands back, torque applied again")
                self.watchdog_active = False
                torque = self.commands.get(0, np.zeros((1, 2)))
                if self._latest_cmd_k >= 0:
                    self._count_age(k - self._latest_cmd_k)
            # the swing table late: its sample dead-reckoned (isp_core.base_motion)
            fill = self._base_fill
            if fill is None:
                raise RuntimeError("isp_plant: running before its start")
            base_k = fill.current
            base_k1 = fill.next(self.base.get(k + 1), self.t_s(k + 1))
            if fill.max_resync_rad > 2.0 * self._resync_warned_rad + 1e-3:
                self._resync_warned_rad = fill.max_resync_rad
                self.get_logger().warning(
                    f"base motion came late ({fill.filled} samples dead-reckoned so far): "
                    f"when it resumed, the dead-reckoned attitude was "
                    f"{fill.max_resync_rad * 1e3:.2f} mrad off isp_swing_table's; the base "
                    f"now runs {fill.offset_rad * 1e3:.2f} mrad turned from it (no jump: "
                    "the LOS truth stays consistent with the gyro)"
                )
            self._step(torque, base_k, base_k1)
            self.progressed()
            self._publish_sample()
            # wait for the next period taking events as they come; 0 (the loop drains
            # what is queued first) only when that period is already due
            return max(self._due_wall() - time.monotonic(), 0.0)
        return 0.05

    def _count_age(self, age: int) -> None:
        """Real time: one step integrated a command that answers the sample ``age``
        periods before it (the delay the loop ran with, as ``faults.command_link``'s)."""
        self.age_steps[min(max(age, 0), AGE_BUCKETS - 1)] += 1
        if age >= DELAY_MARGIN_PERIODS[0]:
            self._beyond_window += 1

    def _due_wall(self) -> float:
        """Steady-clock time at which the period of sample ``k`` ends (real time) [s]."""
        return self._t0_wall + (self.k + 1) * self.dt_s

    def tick(self, now_s: float) -> float:
        if self.phase == "waiting":
            if self._peers_ready():
                if self.lockstep:
                    self._advance_lockstep()
                else:
                    self._start()
            return 0.01
        if self.phase == "finished":
            return 0.05
        if self.lockstep:
            k = self.k
            if k not in self.commands:
                self.check_peer(now_s, f"the torque command for sample {k} (t = {self.t_s(k):g} s)")
            elif k + 1 not in self.base:
                self.check_peer(now_s, f"base motion sample {k + 1} from isp_swing_table")
            return 0.05
        return self._tick_realtime(now_s)

    def _flush_truth(self) -> None:
        block = self._truth_w.flush()
        if block is not None:
            self._truth_pub.publish(block)

    def close(self) -> None:
        """At shutdown (run_node): send the truth samples of a partly filled block."""
        self._flush_truth()

    # ------------------------------------------------------------------ diagnostics
    def status(self) -> Status:
        if self._own_clock:
            self.set_sim_time_ns(self.t_ns(self.k))  # the /diagnostics stamp reads it
        level, msg = OK, self.phase
        if self.phase == "waiting":
            level, msg = WARN, "waiting for peers"
        if self.watchdog_active:
            level, msg = ERROR, "watchdog tripped: no torque commands, torque held at zero"
        elif self._beyond_window:
            level, msg = (
                WARN,
                (
                    f"{self._beyond_window} steps on commands {DELAY_MARGIN_PERIODS[0]} or more "
                    "periods old: beyond the controllers' delay margin (docs/TUNING.md)"
                ),
            )
        elif self.refused:
            level = WARN
        self._beyond_window = 0
        steps = max(self.k, 1)
        med, worst = self.latency.summary()
        values: list[tuple[str, object]] = [
            ("time_mode", self.flat["ros.time_mode"]),
            ("step", self.k),
            ("sim_time_s", self.t_s(self.k)),
            ("gyro_rate_hz_wall", self.gyro_rate.rate_hz()),
            ("encoder_rate_hz_wall", self.enc_rate.rate_hz()),
            ("sim_steps_per_wall_s", self.sim_rate.rate_hz()),
            ("commands_received", self.commands_rx),
            ("commands_refused", self.refused),
            ("command_samples_unanswered", self.command_count.missing),
            ("base_samples_received", self.base_count.received),
            ("base_samples_missing", self.base_count.missing),
            ("commands_for_unsent_samples", self.future_ignored),
            ("last_refusal", self.last_refusal),
            ("saturation_time_share", self.saturated_steps / steps),
            ("watchdog", "TRIPPED" if self.watchdog_active else "ok"),
            ("watchdog_trips", self.watchdog_trips),
        ]
        if self.phase != "waiting":  # the plant has a state once it started
            tr = self.core.plant.truth
            values += [
                ("torque_applied_nm", self._fmt_vec(tr.applied_torque_nm)),
                ("at_stop", self._fmt_vec(tr.at_stop.astype(int))),
                ("at_stop_time_share", self.at_stop_steps / steps),
            ]
        inj = self.core.faults
        if inj is not None:
            t = self.t_s(self.k)
            on = [n for n in core_faults.FAULT_NAMES if inj.params.enabled(n)]
            values += [
                ("faults_enabled", ",".join(on)),
                ("faults_active", ",".join(n for n in on if inj.active(n, t))),
                *((f"faults_{name}", count) for name, count in inj.counts.items()),
            ]
        if not self.lockstep:
            fill = self._base_fill
            p50, p99 = self.latency.run_quantiles()
            values += [
                ("command_latency_run_median_ms", p50 * 1e3),
                ("command_latency_run_p99_ms", p99 * 1e3),
                ("command_latency_median_ms", med * 1e3),
                ("command_latency_max_ms", worst * 1e3),
                ("commands_on_time", self.on_time),
                ("commands_late", self.late),
                ("deadline_misses", self.missed),
                # of the samples decided (answered on time, or the next one came first);
                # a share of steps would count sample 0's command as one beyond 100 %
                ("on_time_share", self.on_time / max(self.on_time + self.missed, 1)),
                ("base_samples_late", fill.filled if fill is not None else 0),
                ("base_gaps_resumed", fill.resyncs if fill is not None else 0),
                (
                    "base_resync_error_max_mrad",
                    fill.max_resync_rad * 1e3 if fill is not None else 0.0,
                ),
                ("base_attitude_offset_mrad", fill.offset_rad * 1e3 if fill is not None else 0.0),
                ("base_samples_stale_dropped", self.base_stale),
                ("overrun_slips", self.slips),
                ("overrun_slipped_ms", self.slipped_s * 1e3),
                ("applied_command_age_steps", self._fmt_vec(np.asarray(self.age_steps))),
                ("steps_beyond_delay_margin", sum(self.age_steps[DELAY_MARGIN_PERIODS[0] :])),
            ]
        return (level, msg, values)

    @staticmethod
    def _fmt_vec(v: np.ndarray) -> str:
        return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v).reshape(-1)) + "]"


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run isp_plant_node isp_plant``."""
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
