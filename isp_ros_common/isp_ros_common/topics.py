"""Topic names and frame ids of the ISP graph.

The nodes live in the root namespace (so that the ``isp_plant:`` ... sections of the
params files apply to them: a section key is the node's fully qualified name) and
their topics are *relative* names under :data:`TOPIC_PREFIX`: ``isp/gyro`` resolves
to ``/isp/gyro``. ``-r __ns:=/robot1`` moves the whole graph to ``/robot1/isp/...``
and each topic can be remapped alone (``-r isp/gyro:=/my/gyro``). ``/clock`` and
``/diagnostics`` are absolute, as everywhere in ROS.
"""

from __future__ import annotations

__all__ = [
    "BASE_FRAME",
    "BASE_MOTION",
    "CLOCK",
    "CONTROLLER_SIGNALS",
    "DEFAULT_NAMESPACE",
    "DIAGNOSTICS",
    "DRIVE_JOINT_STATES",
    "ENCODER",
    "GYRO",
    "GYRO_FRAME",
    "RECORDER_READY",
    "REFERENCE",
    "TOPIC_PREFIX",
    "TORQUE_COMMAND",
    "TRUTH",
    "WORLD_FRAME",
]

#: Namespace the nodes are created in (root: params-file sections are node names).
DEFAULT_NAMESPACE = ""
#: Common prefix of the relative topic names.
TOPIC_PREFIX = "isp"

GYRO = "isp/gyro"  # sensor_msgs/Imu, plant -> controller, 1 kHz
ENCODER = "isp/joint_states"  # sensor_msgs/JointState, plant -> controller, 125 Hz
TORQUE_COMMAND = "isp/torque_command"  # sensor_msgs/JointState (effort), controller -> plant
#: sensor_msgs/JointState (effort = torque applied over the period before), a real
#: driver -> anyone, every period (docs/HARDWARE.md); the simulated plant puts the same
#: in ENCODER's effort instead (no extra message per period)
DRIVE_JOINT_STATES = "isp/drive/joint_states"
# trajectory_msgs/MultiDOFJointTrajectory, blocks of base-motion samples, swing table -> plant
BASE_MOTION = "isp/base/motion"
REFERENCE = "isp/reference"  # trajectory_msgs/JointTrajectory, swing table -> controller
TRUTH = "isp/truth"  # std_msgs/Float64MultiArray, plant -> analysis
CONTROLLER_SIGNALS = "isp/controller/signals"  # std_msgs/Float64MultiArray, controller -> analysis
RECORDER_READY = "isp/recorder/ready"  # std_msgs/Empty publisher: exists once a recorder matched
#: A recorder announces RECORDER_READY once all its topics stayed matched this long [s]:
#: the writers learn of its readers by the same discovery, a moment after it matched
#: them (a controller once stepped before it knew of a bag recorder's reader).
RECORDER_READY_SETTLE_S = 0.5
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"

#: REP 103 / REP 105 style frame ids.
WORLD_FRAME = "world"  # G: local level ENU
BASE_FRAME = "base_link"  # B: vehicle / swing-table body
GYRO_FRAME = "elevation_link"  # P: inner gimbal, carries the payload and the rate gyro
