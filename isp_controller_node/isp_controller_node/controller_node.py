"""isp_controller: any isp_core controller (BSMC-NN by default, parameter ``type``).

Fed only by ``gyro`` (sensor_msgs/Imu), ``joint_states`` (sensor_msgs/JointState,
encoders, every ``control_rate / encoder_rate`` samples) and ``reference``
(trajectory_msgs/JointTrajectory). For each gyro sample ``k`` it publishes
``torque_command`` (sensor_msgs/JointState, effort = saturated torque ``T_u`` per
named joint, stamped with the stamp of sample ``k``) and then ``controller/signals``
(std_msgs/Float64MultiArray, layout convert.SIGNALS_LAYOUT).

Lock-step: step ``k`` runs as soon as gyro ``k``, reference ``k`` and, on encoder
steps, encoder ``k`` are all in (they arrive on separate topics in any order).
Real time: step ``k`` runs when gyro ``k`` arrives, with the newest encoder sample
not used yet (if any) and the newest reference not after ``t_k``.

Gains can be changed live (``ros2 param set``); the candidate full set is checked
with ``isp_core.controllers.validate_gains`` first, and a refused change leaves the
running controller untouched.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from isp_core.kinematics import JOINT_NAMES
from isp_core.trajectory import ReferenceSample
from isp_ros_common.convert import SIGNALS_LAYOUT, joint_vector
from isp_ros_common.diagnostics import OK, WARN, LatencyStats, RateMeter, Status
from isp_ros_common.node_base import IspNode
from isp_ros_common.params import node_flat_params, reject_invalid, strip_ros
from isp_ros_common.qos import reliable_qos
from isp_ros_common.spin import run_node
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from isp_core import controllers, dynamics, motor
from isp_core import plant as core_plant
from isp_core.config import ConfigError
from isp_ros_common import topics, wire

__all__ = ["ControllerNode", "main"]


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
            + _scenario_specs(),
        )
        self.controller = controllers.make_controller(self.core_flat, 1)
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
        # per-step topics carry CDR bytes (isp_ros_common.wire; ISP_ROS_CODEC=messages: objects)
        raw = wire.use_fast()
        self._subs = [
            self.create_subscription(Imu, topics.GYRO, self._on_gyro, sq, raw=raw),
            self.create_subscription(JointState, topics.ENCODER, self._on_encoder, sq, raw=raw),
            self.create_subscription(
                JointTrajectory,
                topics.REFERENCE,
                self._on_reference,
                reliable_qos(self.stream_depth),
                raw=raw,
            ),
        ]
        self._cmd_w = wire.joint_state_writer(JOINT_NAMES, "effort")
        self._sig_w = wire.multiarray_writer(SIGNALS_LAYOUT, JOINT_NAMES)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.gyro: dict[int, np.ndarray] = {}
        self.gyro_wall: dict[int, float] = {}
        self.encoder: dict[int, np.ndarray] = {}
        self.refs: dict[int, ReferenceSample] = {}
        self.next_k = 0
        self.started = False
        self.pending_encoder: np.ndarray | None = None  # real time
        # statistics
        self.rate = RateMeter()
        self.compute = LatencyStats()
        self.saturated_steps = 0
        self.bad_inputs = 0
        self.gain_changes = 0
        self.gain_refusals = 0
        self.last_refusal = ""
        self.start_diagnostics()
        self.get_logger().info(
            f"isp_controller ready: type '{self.kind}', {self.flat['ros.time_mode']}"
        )

    # ------------------------------------------------------------------ inputs
    def _step_of(self, t_ns: int) -> int | None:
        k, rem = divmod(t_ns, self.dt_ns)
        return None if rem or k < 0 else k

    def _bad(self, what: str) -> None:
        self.bad_inputs += 1
        self.get_logger().warning(f"ignored {what}", throttle_duration_sec=1.0)

    def _on_gyro(self, raw: bytes | Imu) -> None:
        try:
            msg = wire.read_imu(raw)
        except ValueError:
            self._bad("a malformed gyro sample")
            return
        k = self._step_of(msg.stamp_ns)
        omega = np.array([msg.angular_velocity])
        if k is None or not np.isfinite(omega).all():
            self._bad("a gyro sample off the sample grid or not finite")
            return
        if k < self.next_k:
            return  # duplicate or stale
        self.gyro[k] = omega
        self.gyro_wall[k] = time.monotonic()
        self._try_steps()

    def _on_encoder(self, raw: bytes | JointState) -> None:
        try:
            msg = wire.read_joint_state(raw)
        except ValueError:
            self._bad("a malformed encoder sample")
            return
        k = self._step_of(msg.stamp_ns)
        q = joint_vector(msg, "position", JOINT_NAMES)
        if k is None or q is None:
            self._bad("an encoder sample off the sample grid, with wrong joints or not finite")
            return
        if self.lockstep:
            if k >= self.next_k:
                self.encoder[k] = q
                self._try_steps()
        else:
            self.pending_encoder = q

    def _on_reference(self, raw: bytes | JointTrajectory) -> None:
        try:
            msg = wire.read_joint_trajectory(raw)
        except ValueError:
            self._bad("a malformed reference")
            return
        k = self._step_of(msg.stamp_ns)
        parsed = wire.reference_arrays(msg, JOINT_NAMES)
        if k is None or parsed is None:
            self._bad("a malformed reference")
            return
        if k >= self.next_k or not self.lockstep:
            self.refs[k] = ReferenceSample(*parsed)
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
        # real time: the newest reference not after t_k
        ref = self.refs.get(k)
        if ref is None:
            older = [j for j in self.refs if j <= k]
            if not older:
                return None
            ref = self.refs[max(older)]
        enc, self.pending_encoder = self.pending_encoder, None
        if k == 0 and enc is None:
            return None  # the estimator needs the first encoder sample
        return gyro, enc, ref

    def _try_steps(self) -> None:
        if not self.lockstep and self.gyro:
            # real time: skip samples that were overtaken by a newer one
            newest = max(self.gyro)
            for j in [j for j in self.gyro if j < newest]:
                del self.gyro[j]
                self.gyro_wall.pop(j, None)
            self.next_k = max(self.next_k, newest)
        while True:
            k = self.next_k
            inputs = self._inputs(k)
            if inputs is None:
                return
            if not self.started:
                # plant (+ recorder, when one is expected) matched on the writer side too
                need = 2 if self.wait_for_recorder else 1
                if (
                    self._cmd_pub is None
                    or self._cmd_pub.get_subscription_count() < need
                    or self._sig_pub.get_subscription_count() < need - 1
                ):
                    self.wait_note("plant", "waiting for the plant to subscribe to torque commands")
                    return
                self.started = True
            gyro, enc, ref = inputs
            if k == 0:
                q0 = enc if enc is not None else np.zeros((1, 2))
                self.controller.reset(self.initial_los, q0)
            out = self.controller.step(self.t_s(k), gyro, enc, ref)
            t_ns = self.t_ns(k)
            self._cmd_pub.publish(self._cmd_w.fill(t_ns, out.torque_sat_nm))
            rx = self.gyro_wall.pop(k, None)
            if rx is not None:
                self.compute.add(time.monotonic() - rx)
            self._publish_signals(k, out)
            self.gyro.pop(k, None)
            self.encoder.pop(k, None)
            for j in [j for j in self.refs if j < k]:
                del self.refs[j]
            self.next_k = k + 1
            self.rate.tick()
            self.progressed()

    def _publish_signals(self, k: int, out: controllers.ControlOutput) -> None:
        if bool(np.any(out.torque_cmd_nm != out.torque_sat_nm)):
            self.saturated_steps += 1
        # Analysis-only topic: nothing is built or sent while no one subscribes
        # (volatile QoS: a subscriber that is not there would not get it anyway).
        if self._sig_pub.get_subscription_count() == 0:
            return
        sig = out.signals
        rows = []
        for name in SIGNALS_LAYOUT:
            if name == "torque_cmd_nm":
                rows.append(out.torque_cmd_nm)
            elif name == "torque_sat_nm":
                rows.append(out.torque_sat_nm)
            else:
                rows.append(sig[name])
        self._sig_pub.publish(self._sig_w.fill(self.t_s(k), rows))

    def _inputs_matched(self) -> bool:
        return all(sub.get_publisher_count() > 0 for sub in self._subs)

    def service(self, now_s: float) -> float:
        if self._cmd_pub is None:
            if not self._inputs_matched():
                self.wait_note("inputs", "waiting for the gyro, encoder and reference publishers")
                return 0.01
            self._cmd_pub = self.create_publisher(JointState, topics.TORQUE_COMMAND, self._sq)
            self.get_logger().info("inputs matched: torque command publisher created")
            return 0.01
        if self.next_k > 0 and self.next_k < self.n_steps:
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
        return 0.05

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        refusal = reject_invalid(self.specs, params)
        if refusal is not None:
            return self._refused(refusal.reason)
        candidate = node_flat_params(self, self.flat.keys())
        for p in params:
            value = p.value
            if isinstance(value, tuple) or hasattr(value, "tolist"):
                value = list(value)
            candidate[p.name] = value
        core = strip_ros(candidate)
        try:
            controllers.validate_gains(self.kind, core)
            self.controller.set_gains(core)
        except ConfigError as exc:
            return self._refused(str(exc))
        self.flat = candidate
        self.core_flat = core
        self.gain_changes += 1
        names = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters changed: {names}")
        return SetParametersResult(successful=True)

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
        med, worst = self.compute.summary()
        steps = max(self.next_k, 1)
        return (
            level,
            msg,
            [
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


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run isp_controller_node isp_controller``."""
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
