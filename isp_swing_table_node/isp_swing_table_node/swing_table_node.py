"""isp_swing_table: base motion for the plant and the LOS reference for the controller.

Publishes, for every control sample ``k = 0 .. n_steps`` (stamp ``k * dt``):

* ``base/motion`` (trajectory_msgs/MultiDOFJointTrajectory): the base-motion samples
  of the core profile (``isp_core.disturbances.make_profile``), exactly the
  ``BaseSample`` fields, ``ros.block_steps`` samples per message (one point each);
* ``reference`` (trajectory_msgs/JointTrajectory): the reference
  (``isp_core.trajectory.QuarticReference``) at ``t_k``, ``ros.block_steps`` samples
  per message (one point each, stamp of the first + ``time_from_start``).

Both streams are known in advance, so the node stays off the per-step critical
path: it publishes up to ``ros.lockstep_window_steps`` samples ahead of the last
``/clock`` it received (the plant publishes /clock in both time modes). It starts
once both topics have a subscriber, so no sample is lost to discovery.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from isp_core.kinematics import JOINT_NAMES
from isp_ros_common.diagnostics import OK, WARN, RateMeter, Status
from isp_ros_common.node_base import IspNode
from isp_ros_common.qos import clock_qos, reliable_qos
from isp_ros_common.spin import run_node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from isp_core import trajectory
from isp_ros_common import topics, wire

__all__ = ["SwingTableNode", "main"]


def _disturbance_specs() -> tuple[Any, ...]:
    from isp_core import disturbances

    return tuple(disturbances.PARAM_SPECS)


class SwingTableNode(IspNode):
    """Publishes base motion and reference, a bounded window ahead of /clock."""

    on_control_path = False  # it runs a window ahead: support priority

    def __init__(self) -> None:
        from isp_core.disturbances import make_profile

        super().__init__("isp_swing_table", _disturbance_specs() + tuple(trajectory.PARAM_SPECS))
        self.profile = make_profile(self.core_flat)
        self.reference = trajectory.make_reference(self.core_flat)
        # Both streams for the whole run at once, with the same core calls as the
        # offline loop (t_k = k * dt), so the plant and controller see identical numbers.
        self.base_series = self.profile.samples(self.n_steps + 1, self.dt_s, 1)
        t_all = np.arange(self.n_steps + 1, dtype=np.float64) * self.dt_s
        self.ref_series = self.reference.evaluate(t_all)
        # Writer history of record_depth: a lagging recorder loses nothing (see plant_node).
        self._base_pub = self.create_publisher(
            MultiDOFJointTrajectory, topics.BASE_MOTION, reliable_qos(self.record_depth)
        )
        self._ref_pub = self.create_publisher(
            JointTrajectory, topics.REFERENCE, reliable_qos(self.record_depth)
        )
        # per-step topics carry CDR bytes (isp_ros_common.wire): a raw subscription
        self._clock_sub = self.create_subscription(
            Clock, topics.CLOCK, self._on_clock, clock_qos(), raw=True
        )
        # this subscription also drives the node's sim-time clock (no second /clock take)
        self._own_clock = self.drive_own_clock()
        self._base_writer = wire.BaseMotionWriter(self.block)
        self._ref_writer = wire.ReferenceWriter(JOINT_NAMES, self.block)
        self.started = False
        self.clock_seen = False
        self.clock_k = 0
        self.next_k = 0  # next sample to publish
        self.rate = RateMeter()
        self.start_diagnostics()

    # -- publishing ----------------------------------------------------------------
    def _publish_upto(self, last: int) -> None:
        last = min(last, self.n_steps)
        while self.next_k <= last:
            k = self.next_k
            t_ns = self.t_ns(k)
            last_k = k == self.n_steps
            base = self._base_writer.add(t_ns, self.base_series[k])
            _send(self._base_pub, self._base_writer, base, last_k)
            ref = self.ref_series
            block = self._ref_writer.add(
                t_ns, ref.angle_rad[k], ref.rate_rad_s[k], ref.accel_rad_s2[k]
            )
            _send(self._ref_pub, self._ref_writer, block, last_k)
            self.next_k += 1
            self.rate.tick()

    def _on_clock(self, msg: bytes) -> None:
        try:
            k = wire.read_clock(msg) // self.dt_ns
        except ValueError as exc:
            self.log_throttled("clock", f"malformed /clock ignored: {exc}", "error")
            return
        self.clock_seen = True
        if self._own_clock:
            self.set_sim_time_ns(k * self.dt_ns)
        if k > self.clock_k:
            self.clock_k = k
            self.progressed()
        if self.started:
            self._publish_upto(self.clock_k + self.window)

    def tick(self, now_s: float) -> float:
        if not self.started:
            missing = [
                name
                for name, pub in (
                    ("plant (base/motion)", self._base_pub),
                    ("controller (reference)", self._ref_pub),
                )
                if not self.readers_matched(pub, 2 if self.wait_for_recorder else 1)
            ]
            # The plant creates /clock and the controller its command publisher only
            # once their input subscriptions matched, so both ends are ready then.
            if self._clock_sub.get_publisher_count() == 0:
                missing.append("plant (/clock publisher)")
            if self.count_publishers(self.resolve_topic_name(topics.TORQUE_COMMAND)) == 0:
                missing.append("controller (torque command publisher)")
            if not self.recorder_ready():
                missing.append("the recorder (ros.wait_for_recorder)")
            if missing:
                self.wait_note("peers", "waiting for subscribers: " + ", ".join(missing))
                return 0.02
            self.get_logger().info("peers present: publishing base motion and reference")
            self.started = True
            self.progressed()
            self._publish_upto(self.clock_k + self.window)
            return 0.05
        if self.clock_seen and self.next_k <= self.n_steps:
            self.check_peer(now_s, "/clock from isp_plant")
        return 0.05

    def status(self) -> Status:
        level = OK if self.started else WARN
        msg = "publishing" if self.started else "waiting for subscribers"
        if self.next_k > self.n_steps:
            msg = "all samples published"
        return (
            level,
            msg,
            [
                ("time_mode", self.flat["ros.time_mode"]),
                ("published_upto_step", self.next_k - 1),
                ("clock_step", self.clock_k),
                ("window_steps", self.window),
                ("publish_rate_hz", self.rate.rate_hz()),
                ("n_steps", self.n_steps),
            ],
        )


def _send(pub: Any, writer: Any, block: bytes | None, last: bool) -> None:
    """Publish a block a writer's ``add`` completed; after the run's last sample, its rest."""
    if block is None and last:
        block = writer.flush()
    if block is not None:
        pub.publish(block)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run isp_swing_table_node isp_swing_table``."""
    return run_node(SwingTableNode, args)


if __name__ == "__main__":
    sys.exit(main())
