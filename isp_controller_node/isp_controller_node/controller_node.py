"""isp_controller: any isp_core controller (BSMC-NN by default, parameter ``type``).

Fed only by ``gyro`` (sensor_msgs/Imu), ``joint_states`` (sensor_msgs/JointState,
encoders, every ``control_rate / encoder_rate`` samples) and ``reference``
(trajectory_msgs/JointTrajectory). For each gyro sample ``k`` it publishes
``torque_command`` (sensor_msgs/JointState, effort = saturated torque ``T_u`` per
named joint, stamped with the stamp of sample ``k``) and then ``controller/signals``
(std_msgs/Float64MultiArray, layout convert.SIGNALS_LAYOUT, in blocks of
``ros.block_steps`` samples). The reference arrives in blocks too (one point per sample).

Lock-step: step ``k`` runs as soon as gyro ``k``, reference ``k`` and, on encoder
steps, encoder ``k`` are all in (they arrive on separate topics in any order).
Real time: step ``k`` runs when gyro ``k`` arrives, with the newest encoder sample
not used yet (if any) and the newest reference not after ``t_k``.

Gains can be changed live (``ros2 param set``), the rclpy way: the on-set parameters
callback judges a change once (each value against its ParamSpec, the candidate full set
with the controller's ``check_gains``) and refuses it with a reason, leaving the running
controller untouched; the post-set callback adopts the gains it judged
(``adopt_gains``), without judging them again.

Safety (``safety.enabled``, docs/SAFETY.md "In the nodes"): the controller runs inside
``isp_core.safety.SafetySupervisor``, which gets every gyro sample as it arrives (a
non-finite one too: that is a missing sample for it). In real time a steady-clock check
steps it with ``gyro=None`` once no gyro sample arrived for ``safety.gyro_timeout_s``
(gyro lost); a sample stamped before one already used (a bag looping, a plant restarted)
is a time jump the supervisor handles; a controller that starts while the plant already
runs (first sample ``k > 0``) takes over bumplessly (``SafetySupervisor.takeover``).
The state goes to /diagnostics (entry ``isp_controller: safety``) and to the last row of
``controller/signals``; ``isp/controller/clear_fault`` (std_srvs/Trigger) unlatches a
fault. Whatever happens, a non-finite torque is never published (zero instead).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from isp_core.controllers.base import all_finite
from isp_core.kinematics import JOINT_NAMES
from isp_core.safety import SafetyState, SafetySupervisor, bumpless_reset
from isp_core.trajectory import ReferenceSample
from isp_ros_common.arrival import ArrivalClock, CommandEcho, StreamCount
from isp_ros_common.convert import SIGNALS_LAYOUT, joint_vector
from isp_ros_common.diagnostics import OK, WARN, LatencyStats, RateMeter, Status
from isp_ros_common.node_base import IspNode
from isp_ros_common.params import reject_invalid, strip_ros
from isp_ros_common.qos import reliable_qos
from isp_ros_common.spin import run_node
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from isp_core import controllers, dynamics, motor
from isp_core import plant as core_plant
from isp_core import safety as core_safety
from isp_core.config import ConfigError
from isp_ros_common import topics, wire

__all__ = ["CLEAR_FAULT_SERVICE", "STALE_PERIODS", "ControllerNode", "main"]

#: Real time: a sample processed more than this many periods after its on-time arrival
#: is stale (its period is over, the command for it acts on nothing): the estimator
#: takes it, the adaptation does not (docs/CONTROLLERS.md "Adaptation under real sampling").
STALE_PERIODS = 2.0
#: Real time: a gap this long in the node's own loop means the process was starved (a
#: scheduling delay, a freeze); the gyro timeout is not judged right after it, so that
#: samples queued meanwhile are taken first instead of stood in for [s].
SELF_STARVED_S = 0.01
#: Real time: after such a gap the gyro timeout is judged only this long after the node
#: runs again. A stall of the whole machine (real-time throttling, a VM freeze) stops
#: the gyro's source too, and its next sample comes a period or two after the resume:
#: without the grace a stall longer than safety.gyro_timeout_s read as a dropout [s].
RESUME_GRACE_S = 0.005
#: Real time: while catching up on stale samples, publish a command at least this often
#: (well within the plant's default watchdog, ros.watchdog_ms = 50 ms) [s].
STALE_PUBLISH_S = 0.005
#: Real time: samples taken back to back (not spaced) this many in a row make a backlog
#: for the supervisor's lag fallback: a controller starved for longer than
#: safety.lag_limit_s finds that many periods queued, where a stall of the whole
#: machine (the plant paused with it) leaves only the one or two in flight (counted as a
#: backlog, they put the supervisor in its fallback at every such stall).
LAG_BACKLOG_SAMPLES = 4

#: std_srvs/Trigger service that unlatches a safety fault (relative name, like the topics).
CLEAR_FAULT_SERVICE = "isp/controller/clear_fault"

#: Non-zero drive echoes (2 s at the encoder rate) that matched no command sent, none
#: having matched, before the one warning that the command age is unknown: a driver
#: publishing a measured torque (K_T * i), not the applied command (docs/HARDWARE.md).
ECHO_UNMATCHED_WARN = 250


def _scenario_specs() -> tuple[Any, ...]:
    from isp_core.config import ParamSpec

    return (
        ParamSpec(
            "scenario.initial_los_rad",
            "double_array",
            "initial LOS angles in G [rad], [elevation, azimuth] (the estimator starts here)",
            length=2,
            read_only=True,
        ),
    )


class ControllerNode(IspNode):
    """The controller node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__(
            "isp_controller",
            tuple(controllers.PARAM_SPECS)
            + tuple(dynamics.PARAM_SPECS)
            + tuple(motor.PARAM_SPECS)
            + tuple(core_plant.TIMING_PARAM_SPECS)
            + tuple(core_safety.PARAM_SPECS)
            + _scenario_specs(),
        )
        #: The bare controller; ``self.controller`` is it or the supervisor around it.
        self.inner = controllers.make_controller(self.core_flat, 1)
        self.supervisor: SafetySupervisor | None = None
        if SafetySupervisor.enabled_in(self.core_flat, realtime=not self.lockstep):
            self.supervisor = SafetySupervisor.from_params(self.inner, self.core_flat)
        self.controller: Any = self.inner if self.supervisor is None else self.supervisor
        #: The change the on-set callback judged, for the post-set callback to adopt.
        self._accepted: tuple[list[str], controllers.ControllerParams] | None = None
        self.torque_limit_nm = float(motor.MotorParams.from_params(self.core_flat).torque_limit_nm)
        self.gyro_timeout_s = (
            None if self.supervisor is None else float(self.supervisor.params.gyro_timeout_s)
        )
        self.kind = str(self.flat["type"])
        self.initial_los = np.asarray(
            self.flat["scenario.initial_los_rad"], dtype=np.float64
        ).reshape(1, 2)
        sq = reliable_qos(self.sensor_depth)
        self._sq = sq
        # The command publisher is created only once every input subscription has
        # matched its publisher (see _inputs_matched): its appearance tells the plant
        # and the swing table that nothing they publish from then on is lost.
        self._cmd_pub: Any = None
        self._sig_pub = self.create_publisher(
            Float64MultiArray, topics.CONTROLLER_SIGNALS, reliable_qos(self.record_depth)
        )
        # per-step topics carry CDR bytes (isp_ros_common.wire): raw subscriptions
        self._subs = [
            self.create_subscription(Imu, topics.GYRO, self._on_gyro, sq, raw=True),
            self.create_subscription(JointState, topics.ENCODER, self._on_encoder, sq, raw=True),
            self.create_subscription(
                JointTrajectory,
                topics.REFERENCE,
                self._on_reference,
                reliable_qos(self.stream_depth),
                raw=True,
            ),
        ]
        # real time: a driver's applied-torque feedback, the drive echo where its encoder
        # message has none (optional: not one of the inputs the start waits for)
        self._drive_sub = (
            None
            if self.lockstep
            else self.create_subscription(
                JointState, topics.DRIVE_JOINT_STATES, self._on_drive_state, sq, raw=True
            )
        )
        self._cmd_w = wire.JointStateWriter(JOINT_NAMES, "effort")
        self._sig_w = wire.MultiArrayWriter(SIGNALS_LAYOUT, JOINT_NAMES, self.block)
        self._sig_listened = False  # someone subscribed to the signals (per block)
        # validated once in the on-set callback, applied in the post-set callback
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._clear_srv = self.create_service(Trigger, CLEAR_FAULT_SERVICE, self._on_clear_fault)

        self.gyro: dict[int, np.ndarray] = {}
        self.gyro_wall: dict[int, float] = {}
        self.encoder: dict[int, np.ndarray] = {}
        self.refs: dict[int, ReferenceSample] = {}
        self.next_k = 0
        self.started = False
        self.pending_encoder: np.ndarray | None = None  # real time
        self._last_real_k = -1  # newest gyro sample received (virtual steps excluded)
        self._last_gyro_wall = 0.0
        self._last_tick_wall = math.inf  # the gyro-timeout check's own last run
        self._judge_gyro_from = -math.inf  # no gyro-timeout verdict before (a resume's grace)
        self._last_publish_wall = -math.inf  # real time: last command published
        self._standin_from: int | None = None  # first gyro-timeout stand-in step
        self._last_enc = np.zeros((1, 2))  # newest finite encoder sample used
        self._last_los: np.ndarray | None = None
        self._reinit_bare = False  # no supervisor: re-initialise at the next step
        self._arrival = ArrivalClock(self.dt_s)
        # this node's own losses on its inputs, and the commands it sent (/diagnostics):
        # a soak judges the losses from them without taking the 1 kHz topics itself
        self.gyro_count = StreamCount()
        self.encoder_count = StreamCount(self.encoder_every)
        self.reference_count = StreamCount()
        self.commands_published = 0
        # real time: the drive's echo of the torque it applied (encoder effort) -> how
        # old the command it runs on is (docs/SAFETY.md "Drive echo")
        self._echo = CommandEcho()
        self.command_age_s = 0.0  # as the newest echo told (0: on time, or not known)
        self.command_age_max = 0  # [periods]
        self.echoes_matched = 0
        self.echoes_unmatched = 0
        self._echoes_unmatched_nonzero = 0  # zero is ambiguous (no command, a fault)
        self._first_wait_wall: float | None = None  # inputs matched, no sample yet
        self._first_wait_warned = False
        self.stale_steps = 0
        self._unspaced_run = 0  # samples taken back to back in a row (LAG_BACKLOG_SAMPLES)
        self.takeovers = 0
        self.time_jumps_seen = 0
        self.gyro_timeouts = 0
        self.virtual_steps = 0
        self._real_steps = 0  # steps on a received gyro sample
        self._was_stale = False
        self._unsteady_warned = False
        self.nonfinite_torques = 0
        self.nonfinite_gyro_unsupervised = 0
        self.fault_clears = 0
        self._last_safety: SafetyState | None = None
        self._last_ref: ReferenceSample | None = None
        self._in_gyro_timeout = False
        # statistics
        self.rate = RateMeter()
        self.compute = LatencyStats()
        self.saturated_steps = 0
        self.bad_inputs = 0
        self.gain_changes = 0
        self.gain_refusals = 0
        self.last_refusal = ""
        self.start_diagnostics()
        if self.diagnostics is not None:
            self.diagnostics.extra = self._safety_statuses
        sup = "on" if self.supervisor is not None else "off"
        self.get_logger().info(
            f"isp_controller ready: type '{self.kind}', {self.flat['ros.time_mode']}, "
            f"safety supervisor {sup}"
        )

    # ------------------------------------------------------------------ inputs
    def _step_of(self, t_ns: int) -> int | None:
        k, rem = divmod(t_ns, self.dt_ns)
        return None if rem or k < 0 else k

    def _bad(self, what: str) -> None:
        self.bad_inputs += 1
        self.log_throttled("ignored", f"ignored {what}")

    def _read(
        self, raw: bytes, reader: Callable[[bytes], Any], what: str
    ) -> tuple[Any, int] | None:
        """A stamped message and its sample index, or None (ignored, counted, logged)."""
        try:
            msg = reader(raw)
        except ValueError:
            self._bad(f"a malformed {what}")
            return None
        k = self._step_of(msg.stamp_ns)
        if k is None:
            self._bad(f"a {what} off the sample grid")
            return None
        return msg, k

    def _on_gyro(self, raw: bytes) -> None:
        got = self._read(raw, wire.read_imu, "gyro sample")
        if got is None:
            return
        msg, k = got
        self.gyro_count.note(k)
        # A non-finite sample is kept: it is a missing sample for the supervisor (and a
        # zero-torque step without one), so lock-step goes on exactly as offline.
        omega = np.array([msg.angular_velocity], dtype=np.float64)
        if self.started and k < self._last_real_k:
            self._time_jump_back(k)
        elif k <= self._last_real_k:
            return  # duplicate
        now = time.monotonic()
        self._last_real_k = k
        self._in_gyro_timeout = False  # samples are back: no more stand-in steps
        self._last_gyro_wall = now
        if k < self.next_k:
            if self._standin_from is None or k < self._standin_from:
                return  # a duplicate of a sample already stepped
            # The source paused and resumes behind the stand-in steps (the simulated
            # plant pauses its emulated time when it overran; a driver's samples that
            # were only held up): take them. The supervisor sees time go back and
            # re-initialises the controller from its last LOS estimate, ramping in.
            self.next_k = k
        self._standin_from = None
        self.gyro[k] = omega
        self.gyro_wall[k] = now
        self._try_steps()

    def _time_jump_back(self, k: int) -> None:
        """A sample stamped before one already used: time went back (bag loop, restart)."""
        self.time_jumps_seen += 1
        self.get_logger().warning(
            f"time jump back: gyro sample {k} (t = {self.t_s(k):g} s) after sample "
            f"{self._last_real_k}; "
            + (
                "the safety supervisor re-initialises the controller"
                if self.supervisor is not None
                else "controller re-initialised (bumpless_reset)"
            )
        )
        self.gyro.clear()
        self.gyro_wall.clear()
        for j in [j for j in self.refs if j > k]:
            del self.refs[j]  # from the old time line, "in the future" of the new one
        self.next_k = k
        self._last_real_k = k
        if self.supervisor is None:
            self._reinit_bare = True

    def _on_encoder(self, raw: bytes) -> None:
        try:
            msg = wire.read_joint_state(raw)
        except ValueError:
            self._bad("a malformed encoder sample")
            return
        k = self._step_of(msg.stamp_ns)
        q = joint_vector(msg, "position", JOINT_NAMES)
        if q is None and self.supervisor is not None:
            q = _nonfinite_positions(msg)  # NaN: a missing sample for the supervisor
        if k is None or q is None:
            self._bad("an encoder sample off the sample grid, with wrong joints or not finite")
            return
        self.encoder_count.note(k)
        if self.lockstep:
            # kept even if older than next_k: after a time jump back it may be the new
            # time line's (stale ones are purged at every step)
            self.encoder[k] = q
            self._try_steps()
        else:
            self.pending_encoder = q
            self._note_echo(k, msg)

    def _on_drive_state(self, raw: bytes) -> None:
        got = self._read(raw, wire.read_joint_state, "drive joint state")
        if got is not None:
            self._note_echo(got[1], got[0])

    def _note_echo(self, k: int, msg: Any) -> None:
        """Real time: the age of the command the drive applied before sample ``k``, from
        the effort in its joint state (``CommandEcho``); unknown counts as on time."""
        applied = joint_vector(msg, "effort", JOINT_NAMES)
        age = None if applied is None else self._echo.age(k, applied.reshape(-1))
        if age is None:
            self.echoes_unmatched += int(applied is not None)
            self.command_age_s = 0.0
            if applied is not None and np.any(applied != 0.0):
                self._echoes_unmatched_nonzero += 1
                if (
                    self._echoes_unmatched_nonzero == ECHO_UNMATCHED_WARN
                    and self.echoes_matched == 0
                ):
                    self.get_logger().warning(
                        f"drive echo: {ECHO_UNMATCHED_WARN} efforts in the drive's joint "
                        "state matched no command sent (a measured torque, not the applied "
                        "command?): how old the commands the drive runs on are is unknown, "
                        "only this controller's own lateness starts the lag fallback "
                        "(docs/HARDWARE.md)"
                    )
            return
        self.echoes_matched += 1
        self.command_age_max = max(self.command_age_max, age)
        self.command_age_s = age * self.dt_s

    def _echo_state(self) -> str:
        """What the drive echo tells (/diagnostics key ``drive_echo``)."""
        if self.echoes_matched:
            return "matched: command age known"
        if self._echoes_unmatched_nonzero >= ECHO_UNMATCHED_WARN:
            return "no match (a measured torque?): command age unknown"
        return "none yet"

    def _on_reference(self, raw: bytes) -> None:
        try:
            msg = wire.read_joint_trajectory(raw)
        except ValueError:
            self._bad("a malformed reference")
            return
        samples = wire.reference_samples(msg, JOINT_NAMES)
        if samples is None:
            self._bad("a malformed reference")
            return
        for t_ns, angle, rate, accel in samples:
            k = self._step_of(t_ns)
            if k is None:
                self._bad("a reference point off the sample grid")
                return
            self.reference_count.note(k)
            if k >= self.next_k or not self.lockstep:
                self.refs[k] = ReferenceSample(angle, rate, accel)
        self._try_steps()

    # ------------------------------------------------------------------ stepping
    def _inputs(self, k: int) -> tuple[np.ndarray, np.ndarray | None, ReferenceSample] | None:
        gyro = self.gyro.get(k)
        if gyro is None:
            return None
        if self.lockstep:
            ref = self.refs.get(k)
            if ref is None:
                return None
            enc = None
            if k % self.encoder_every == 0:
                enc = self.encoder.get(k)
                if enc is None:
                    return None
            return gyro, enc, ref
        # real time: the newest reference not after t_k (else the last one used: after
        # stand-in steps the source may resume behind references already dropped)
        ref = self.refs.get(k)
        if ref is None:
            older = [j for j in self.refs if j <= k]
            if not older and self._last_ref is None:
                return None
            ref = self.refs[max(older)] if older else self._last_ref
        if self.n_stepped == 0 and self.pending_encoder is None:
            return None  # the estimator needs a first encoder sample
        enc, self.pending_encoder = self.pending_encoder, None
        self._last_ref = ref
        return gyro, enc, ref

    def _try_steps(self) -> None:
        if not self.lockstep and self.gyro:
            if self.n_stepped == 0:
                # real time, not started: begin with the newest sample (a controller
                # joining a running plant has nothing to estimate from older ones)
                newest = max(self.gyro)
                for j in [j for j in self.gyro if j < newest]:
                    del self.gyro[j]
                    self.gyro_wall.pop(j, None)
            # then every sample is stepped in order (the LOS estimate integrates each
            # gyro sample); one lost in transport is a gap the law handles
            self.next_k = max(self.next_k, min(self.gyro))
        while True:
            k = self.next_k
            inputs = self._inputs(k)
            if inputs is None:
                return
            if not self.started:
                # the plant (and the recorder's signal reader, when one is expected: it
                # takes the commands from torque_sat_nm) matched on the writer side too
                if (
                    self._cmd_pub is None
                    or not self.readers_matched(self._cmd_pub)
                    or not self.readers_matched(self._sig_pub, int(self.wait_for_recorder))
                ):
                    self.wait_note("plant", "waiting for the plant to subscribe to torque commands")
                    return
                self.started = True
            gyro, enc, ref = inputs
            if self.n_stepped == 0:
                self._first_step(k, enc, ref)
            publish, stale, late = True, False, 0.0
            if not self.lockstep:
                now = time.monotonic()
                # sample 0 of a clean start is off the period grid (the plant's clock
                # starts with its command; docs/INTERFACES.md "Real time")
                late = self._arrival.lateness(
                    self.t_s(k), now, STALE_PERIODS * self.dt_s, on_grid=k != 0
                )
                stale = late > STALE_PERIODS * self.dt_s
                if stale and not self._was_stale:
                    self.note_freeze(late)  # the first sample after a freeze
                self._was_stale = stale
                self.stale_steps += int(stale)
                self.inner.hold_adaptation(stale)
                self._unspaced_run = 0 if self._arrival.last_spaced else self._unspaced_run + 1
                if self.supervisor is not None:
                    # far behind inside a backlog: the lag fallback (docs/SAFETY.md); a
                    # late sample that came on its own is a pause of the source, not a lag
                    self.supervisor.set_lag(
                        late, self._unspaced_run >= LAG_BACKLOG_SAMPLES, self.command_age_s
                    )
                # A stale sample's command inside a backlog burst acts on nothing and the
                # newer ones follow at once: catching up costs no publications (~0.1 ms
                # each), but a command still goes out at least every STALE_PUBLISH_S (the
                # plant's watchdog). A late sample that came on its own (the source paused,
                # or the whole machine stalled) is the newest there is: its command goes out.
                publish = (
                    not stale
                    or self._arrival.last_spaced
                    or now - self._last_publish_wall >= STALE_PUBLISH_S
                )
                if publish:
                    self._last_publish_wall = now
            self._control(k, gyro, enc, ref, publish=publish)
            self._real_steps += 1
            if stale:
                # (after the command went out) the loop has that much more delay than
                # the gains were tuned for (docs/STATUS.md: 10 ms of it made BSMC-NN
                # oscillate into saturation): said, at most once a second
                self.log_throttled(
                    "stale",
                    f"behind the gyro: sample {k} processed {late * 1e3:.1f} ms after its "
                    f"on-time arrival (stale beyond {STALE_PERIODS:g} periods): adaptation "
                    f"held, its command late ({self.stale_steps} stale steps so far)",
                )
            rx = self.gyro_wall.pop(k, None)
            if rx is not None:
                self.compute.add(time.monotonic() - rx)
            self.gyro.pop(k, None)
            for j in [j for j in self.encoder if j <= k]:
                del self.encoder[j]
            for j in [j for j in self.refs if j < k]:
                del self.refs[j]
            self.next_k = k + 1
            self.rate.tick()
            self.progressed()

    def _first_step(self, k: int, enc: np.ndarray | None, ref: ReferenceSample) -> None:
        """Initialise at the first step: a clean start at k = 0, else a takeover."""
        q0 = enc if enc is not None and np.isfinite(enc).all() else np.zeros((1, 2))
        self._last_enc = q0.copy()
        if k == 0:
            self.controller.reset(self.initial_los, q0)
            return
        # The plant is already running (this controller was (re)started mid-run): start
        # from what is measured now, LOS estimate = reference (z1 = 0), and ramp in.
        self.takeovers += 1
        if self.supervisor is not None:
            self.supervisor.reset(np.asarray(ref.angle_rad, dtype=np.float64), q0)
            self.supervisor.takeover()
            how = "torque ramps in over safety.takeover_ramp_s = "
            how += f"{self.supervisor.params.takeover_ramp_s:g} s"
        else:
            bumpless_reset(self.inner, ref, q0)
            how = "no ramp (safety.enabled is false)"
        self.get_logger().info(
            f"plant already running (first sample {k}): bumpless takeover, {how}"
        )

    @property
    def n_stepped(self) -> int:
        return self.rate.count

    def _control(
        self,
        k: int,
        gyro: np.ndarray | None,
        enc: np.ndarray | None,
        ref: ReferenceSample,
        publish: bool = True,
    ) -> None:
        """One control step ``k`` and its publications (command first, then signals)."""
        t = self.t_s(k)
        if enc is not None and all_finite(enc):
            self._last_enc = enc.copy()
        if self.supervisor is not None:
            out = self.supervisor.step(t, gyro, enc, ref)
            self._note_safety()
        elif gyro is None or not all_finite(gyro):
            # nothing can use a missing gyro sample without the supervisor: zero torque
            self.nonfinite_gyro_unsupervised += 1
            self.log_throttled(
                "gyro-unsupervised",
                f"gyro sample {k} missing or not finite and safety.enabled is false: "
                "zero torque sent",
                "error",
            )
            zero = np.zeros((1, 2))
            out = controllers.ControlOutput(
                torque_cmd_nm=zero,
                torque_sat_nm=zero,
                signals={name: np.zeros((1, 2)) for name in controllers.SIGNAL_NAMES},
            )
        else:
            if self._reinit_bare:
                self._reinit_bare = False
                bumpless_reset(self.inner, ref, self._last_enc, self._last_los)
            out = self.inner.step(t, gyro, enc, ref)
        los = out.signals.get("los_est_rad")
        if los is not None and all_finite(los):
            self._last_los = np.array(los, dtype=np.float64)
        torque = np.asarray(out.torque_sat_nm, dtype=np.float64)
        if not all_finite(torque):
            # belt and braces: the supervisor never returns one, a bare controller might
            self.nonfinite_torques += 1
            self.log_throttled(
                "nonfinite-torque",
                f"non-finite torque {torque.tolist()} at sample {k}: zero torque sent instead",
                "error",
            )
            torque = np.zeros((1, 2))
        if publish:
            self._cmd_pub.publish(self._cmd_w.fill(self.t_ns(k), torque))
            self.commands_published += 1
            if not self.lockstep:
                self._echo.sent(k, torque.ravel().tolist())
            self._publish_signals(k, out, torque)

    def _note_safety(self) -> None:
        """Log state changes of the supervisor (throttled by nature: on change only)."""
        assert self.supervisor is not None
        if self.supervisor.state == self._last_safety:
            return  # (every step: the full status, with its reason, only on a change)
        st = self.supervisor.status
        self._last_safety = st.state
        log = self.get_logger()
        text = f"safety: {st.state.name}" + (f": {st.reason}" if st.reason else "")
        if st.state.level >= 2:
            log.error(text)
        elif st.state.level == 1:
            log.warning(text)
        else:
            log.info(text)

    def _note_unsteady_start(self, now_s: float) -> None:
        """The start rule: before the gyro has streamed for gyro_timeout_s, a silence is
        a source (or a transport) still starting, not a lost gyro: no stand-in steps,
        whose commands would name samples the plant may not have sent; said once."""
        assert self.gyro_timeout_s is not None
        elapsed = now_s - self._last_gyro_wall
        if elapsed > self.gyro_timeout_s and not self._unsteady_warned:
            self._unsteady_warned = True
            self.get_logger().warning(
                f"no gyro sample for {elapsed * 1e3:.1f} ms after the first "
                f"{self._real_steps}, before the stream was steady (safety.gyro_timeout_s = "
                f"{self.gyro_timeout_s * 1e3:g} ms): waiting for it, no stand-in steps"
            )

    def _gyro_timeout_check(self, now_s: float) -> float:
        """Real time: step with ``gyro=None`` when no sample came for gyro_timeout_s.

        The stand-in steps are the samples due since the last one received, one by one
        (as offline with missing samples): the supervisor holds the torque for
        ``gyro_timeout_s`` of stamps and then latches "gyro lost". The newest stand-in's
        command is published (zero once faulted), and while the silence lasts every later
        check steps the samples due since. Returns the seconds until the next check.
        """
        assert self.gyro_timeout_s is not None
        starved = now_s - self._last_tick_wall > SELF_STARVED_S
        self._last_tick_wall = now_s
        if starved:
            # this process itself did not run for a while: the samples of that time may
            # be queued, not missing, or (the whole machine stalled) their source is
            # only resuming too; let them come before judging
            self._judge_gyro_from = now_s + RESUME_GRACE_S
        if now_s < self._judge_gyro_from:
            return min(self._judge_gyro_from - now_s, self.dt_s)
        elapsed = now_s - self._last_gyro_wall
        if elapsed <= self.gyro_timeout_s:
            return max(self.gyro_timeout_s - elapsed, 0.0) + 1e-4
        # ceil: the stand-ins reach at least the wall gap, beyond the timeout
        k_due = min(self._last_real_k + math.ceil(elapsed / self.dt_s), self.n_steps - 1)
        if k_due < self.next_k:
            return self.dt_s
        if not self._in_gyro_timeout:
            self._in_gyro_timeout = True
            self._standin_from = self.next_k
            self.gyro_timeouts += 1
            self.get_logger().warning(
                f"no gyro sample for {elapsed * 1e3:.1f} ms (safety.gyro_timeout_s = "
                f"{self.gyro_timeout_s * 1e3:g} ms): stepping the supervisor without one"
            )
        for k in range(self.next_k, k_due + 1):
            ref = self.refs.get(k)
            if ref is None:
                older = [j for j in self.refs if j <= k]
                ref = self.refs[max(older)] if older else self._last_ref
            if ref is None:
                return self.dt_s
            self.virtual_steps += 1
            self._control(k, None, None, ref, publish=k == k_due)
            self.next_k = k + 1
        return self.dt_s

    def _publish_signals(
        self, k: int, out: controllers.ControlOutput, torque_sent: np.ndarray
    ) -> None:
        if np.asarray(out.torque_cmd_nm).tolist() != np.asarray(out.torque_sat_nm).tolist():
            self.saturated_steps += 1
        # Analysis-only topic: nothing is built or sent while no one subscribes
        # (volatile QoS: a subscriber that is not there would not get it anyway); asked
        # once a block, not every step (it costs microseconds)
        if self._sig_w.pending == 0:
            self._sig_listened = self._sig_pub.get_subscription_count() > 0
        if not self._sig_listened:
            return
        sig = out.signals
        rows = []
        for name in SIGNALS_LAYOUT:
            if name == "torque_cmd_nm":
                rows.append(out.torque_cmd_nm)
            elif name == "torque_sat_nm":
                rows.append(torque_sent)
            elif name == "safety_state":
                code = -1 if self.supervisor is None else int(self.supervisor.state)
                rows.append(_STATE_ROWS[code])
            else:
                rows.append(sig[name])
        block = self._sig_w.add(self.t_s(k), rows)
        if block is None and k >= self.n_steps - 1:
            block = self._sig_w.flush()  # the run's last samples
        if block is not None:
            self._sig_pub.publish(block)

    def close(self) -> None:
        """At shutdown (run_node): send the signals of a partly filled block."""
        block = self._sig_w.flush()
        if block is not None:
            self._sig_pub.publish(block)

    def _inputs_matched(self) -> bool:
        return all(sub.get_publisher_count() > 0 for sub in self._subs)

    def tick(self, now_s: float) -> float:
        wait = 0.05
        if (
            not self.lockstep
            and self.gyro_timeout_s is not None
            and self.started
            and self.n_stepped > 0
            and self.next_k < self.n_steps
        ):
            if self._real_steps * self.dt_s >= self.gyro_timeout_s:
                wait = self._gyro_timeout_check(now_s)
            else:
                self._note_unsteady_start(now_s)
        if self._cmd_pub is None:
            if not self._inputs_matched():
                self.wait_note("inputs", "waiting for the gyro, encoder and reference publishers")
                return 0.01
            # deep writer history: a lagging recorder must not lose commands (see plant_node)
            self._cmd_pub = self.create_publisher(
                JointState, topics.TORQUE_COMMAND, reliable_qos(self.record_depth)
            )
            self.get_logger().info("inputs matched: torque command publisher created")
            return 0.01
        if not self.started:
            # The inputs may all be here while the writer side of the command topic had
            # not matched yet; no further sample comes in lock-step until we answer, so
            # retry from here (a missed retry deadlocked the graph once).
            self._try_steps()
        if self.started and self.next_k > 0 and self.next_k < self.n_steps:
            # (before the start it waits for its peers indefinitely, as every node does;
            # in real time next_k already follows the newest gyro sample then)
            k = self.next_k
            if k not in self.gyro:
                what = f"gyro sample {k} from isp_plant"
            elif self.lockstep and k not in self.refs:
                what = f"reference sample {k} from isp_swing_table"
            else:
                what = f"encoder sample {k} from isp_plant"
            self.check_peer(now_s, what)
        elif self.next_k == 0:
            self.wait_note("start", "waiting for the first gyro, encoder and reference samples")
            self._note_no_first_sample(now_s)
        return min(wait, 0.05)

    def _note_no_first_sample(self, now_s: float) -> None:
        """Warn once when the matched inputs sent nothing for ``ros.peer_timeout_s``.

        Waiting for the first samples is no error (a driver may wait for its own start),
        but a silent wait hid a restarted controller whose DDS readers had matched and
        got nothing for a minute; this line says what is missing.
        """
        if self._first_wait_wall is None:
            self._first_wait_wall = now_s
            return
        if self._first_wait_warned or now_s - self._first_wait_wall <= self.peer_timeout_s:
            return
        self._first_wait_warned = True
        got = {"gyro": len(self.gyro), "encoder": len(self.encoder), "reference": len(self.refs)}
        none = [name for name, count in got.items() if count == 0]
        self.get_logger().warning(
            f"no {', '.join(none) or 'complete first'} sample within ros.peer_timeout_s = "
            f"{self.peer_timeout_s:g} s although the publishers are matched (received: "
            + ", ".join(f"{name} {count}" for name, count in got.items())
            + "): is the plant or driver started, or is DDS still delivering to this "
            "restarted reader? still waiting"
        )

    # ------------------------------------------------------------------ clear fault
    def _on_clear_fault(self, _request: Any, response: Any) -> Any:
        """std_srvs/Trigger: unlatch a safety fault (the controller ramps back in)."""
        if self.supervisor is None:
            response.success = False
            response.message = "safety.enabled is false: no supervisor, nothing to clear"
            return response
        before = self.supervisor.status
        self.supervisor.clear_fault()
        self.fault_clears += 1
        response.success = True
        response.message = (
            f"cleared (was {before.state.name}"
            + (f": {before.reason}" if before.reason else "")
            + "); the controller is re-initialised at the next step and ramps in; "
            "a condition still present faults again"
        )
        self.get_logger().info(f"clear_fault: {response.message}")
        return response

    # ------------------------------------------------------------------ parameters
    def _with_changes(self, params: list[Parameter]) -> dict[str, Any]:
        """The node's flat parameters with ``params`` applied (plain Python values)."""
        candidate = dict(self.flat)
        for p in params:
            value = p.value
            if isinstance(value, tuple) or hasattr(value, "tolist"):
                value = list(value)
            candidate[p.name] = value
        return candidate

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """On-set callback: judge a change once, change nothing (rclpy then sets it).

        rclpy has checked type, range and read-only already; here each value against
        its ParamSpec, then the whole candidate set against the controller's stability
        conditions (``ControllerBase.check_gains``).
        """
        refusal = reject_invalid(self.specs, params)
        if refusal is not None:
            return self._refused(refusal.reason)
        fixed = [p.name for p in params if p.name.startswith("safety.")]
        if fixed:
            return self._refused(
                f"{', '.join(fixed)}: safety.* is fixed at start (restart the node to change it)"
            )
        try:
            checked = self.inner.check_gains(strip_ros(self._with_changes(params)))
        except ConfigError as exc:
            self._accepted = None
            return self._refused(str(exc))
        # rclpy runs the post-set callbacks right after this one, for the same change
        self._accepted = ([p.name for p in params], checked)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Post-set callback: the change was judged and set; the controller adopts it."""
        self.flat = self._with_changes(params)
        self.core_flat = strip_ros(self.flat)
        accepted, self._accepted = self._accepted, None
        if accepted is not None and accepted[0] == [p.name for p in params]:
            self.inner.adopt_gains(accepted[1])
        else:  # not judged by this node's callback (cannot happen in rclpy): judge it now
            self.inner.set_gains(self.core_flat)
        self.gain_changes += 1
        names = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters changed: {names}")

    def _refused(self, reason: str) -> SetParametersResult:
        self.gain_refusals += 1
        self.last_refusal = reason
        self.get_logger().warning(f"parameter change refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    # ------------------------------------------------------------------ diagnostics
    def status(self) -> Status:
        level, msg = OK, "running"
        if not self.started:
            level, msg = WARN, "waiting for peers"
        elif self.next_k >= self.n_steps:
            msg = "run finished"
        safety_state = "disabled"
        if self.supervisor is not None:
            st = self.supervisor.status
            safety_state = st.state.name
            if st.state.level > 0 and self.started:
                level = max(level, bytes([st.state.level]))
                msg = f"{msg}; safety {st.state.name}"
        if self.nonfinite_torques:
            level = max(level, WARN)
        med, worst = self.compute.summary()
        steps = max(self.next_k, 1)
        return (
            level,
            msg,
            [
                ("safety", safety_state),
                ("takeovers", self.takeovers),
                ("time_jumps_back_seen", self.time_jumps_seen),
                ("gyro_timeouts", self.gyro_timeouts),
                ("gyro_standin_steps", self.virtual_steps),
                ("stale_steps_adaptation_held", self.stale_steps),
                ("command_age_periods", round(self.command_age_s / self.dt_s)),
                ("command_age_max_periods", self.command_age_max),
                ("drive_echoes_matched", self.echoes_matched),
                ("drive_echoes_unmatched", self.echoes_unmatched),
                ("drive_echo", self._echo_state()),
                ("nonfinite_torques_replaced", self.nonfinite_torques),
                ("nonfinite_gyro_without_supervisor", self.nonfinite_gyro_unsupervised),
                ("gyro_samples_received", self.gyro_count.received),
                ("gyro_samples_missing", self.gyro_count.missing),
                ("encoder_samples_received", self.encoder_count.received),
                ("encoder_samples_missing", self.encoder_count.missing),
                ("reference_samples_missing", self.reference_count.missing),
                ("commands_published", self.commands_published),
                ("type", self.kind),
                ("time_mode", self.flat["ros.time_mode"]),
                ("step", self.next_k),
                ("step_rate_hz_wall", self.rate.rate_hz()),
                ("gyro_to_command_median_ms", med * 1e3),
                ("gyro_to_command_max_ms", worst * 1e3),
                ("saturation_time_share", self.saturated_steps / steps),
                ("ignored_inputs", self.bad_inputs),
                ("gain_changes", self.gain_changes),
                ("gain_refusals", self.gain_refusals),
                ("last_refusal", self.last_refusal),
            ],
        )

    def _safety_statuses(self) -> list[tuple[str, bytes, str, list[tuple[str, object]]]]:
        """The ``safety`` entry of /diagnostics (docs/SAFETY.md)."""
        if self.supervisor is None:
            return []
        st = self.supervisor.status
        return [
            (
                "safety",
                bytes([st.state.level]),
                f"{st.state.name}: {st.reason}",
                [
                    ("state", st.state.name),
                    ("reason", st.reason),
                    ("time_jumps", st.time_jumps),
                    ("faults_latched", st.faults_latched),
                    ("gyro_dropouts", st.gyro_dropouts),
                    ("encoder_fallbacks", st.encoder_fallbacks),
                    ("lag_fallbacks", st.lag_fallbacks),
                    ("gyro_timeouts", self.gyro_timeouts),
                    ("fault_clears", self.fault_clears),
                    ("takeovers", self.takeovers),
                ],
            )
        ]


#: The signals' safety_state row per state code (-1: no supervisor).
_STATE_ROWS = {code: np.full((1, 2), float(code)) for code in range(-1, max(SafetyState) + 1)}


def _nonfinite_positions(msg: Any) -> np.ndarray | None:
    """(1, 2) positions of a well-formed JointState whose values are not all finite."""
    names = list(msg.name)
    pos = list(msg.position)
    if len(pos) != len(JOINT_NAMES):
        return None
    if names and sorted(names) != sorted(JOINT_NAMES):
        return None
    order = [names.index(n) for n in JOINT_NAMES] if names else [0, 1]
    return np.array([[pos[i] for i in order]], dtype=np.float64)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run isp_controller_node isp_controller``."""
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
