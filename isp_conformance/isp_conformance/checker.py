"""isp_conformance: check a node that claims the hardware side of docs/INTERFACES.md.

    isp_conformance [--json] [--gyro-rate-hz 1000] [--rate-tolerance 0.05] ...
                    [--ros-args -r __ns:=/robot1 ...]

The checker plays the controller: it subscribes to ``isp/gyro`` and
``isp/joint_states`` (and the feedback), and creates its ``isp/torque_command``
publisher only once those readers matched (the start rule of docs/INTERFACES.md
"Start-up", the controller's too); the device starts on it. It answers every gyro
sample with a command stamped like it, and watches the applied-torque feedback and
``/diagnostics``. It runs a fixed sequence of windows on the wall clock:

1. zero torque for ``--measure-s``: rates, stamps, frames, covariances, topics, QoS;
2. small torques of both signs per axis: the feedback follows them (the test torque
   must be below the gimbal's static friction; an encoder moving more than
   ``--max-motion-rad`` under it ends the sequence with zero torque);
3. pulses beyond the torque limit of ``--pulse-ms`` each (counted in commands):
   +, -, -, +, zero torque until at rest, the mirror -, +, +, -, zero torque until at
   rest (zero net impulse, and Coulomb friction's offset of the first four is undone
   by the mirrored four): the feedback stays within the limit, same sign, and the
   encoders return near their start;
4. a NaN, an Inf and a wrongly sized command (each for a window, between windows of
   a safe torque): the safe torque (or zero) stays applied, ``commands_refused``
   rises on /diagnostics;
5. no commands: the torque is zero within the watchdog (+ tolerance), /diagnostics
   reports the watchdog;
6. commands again: the feedback follows them within ``--resume-ms``.

Applied-torque feedback (the contract's hardware-side addition, docs/HARDWARE.md):
``isp/drive/joint_states`` (sensor_msgs/JointState, ``effort`` = torque applied
over the period that ended at the stamp). If the device does not publish it, the
emulator's ``isp/truth`` row ``torque_applied_nm`` (same meaning) is used.

Prints a table (item, PASS/FAIL, measured, limit); ``--json`` prints JSON instead.
Exit code 0 only when every item passes, 1 when one fails, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from isp_core.layout import multiarray_samples

from isp_conformance.items import (
    Feedback,
    ItemResult,
    Limits,
    Phase,
    format_table,
    latency_item,
    rate_item,
    stamps_item,
    window_errors,
)

__all__ = ["JOINT_NAMES", "TOPICS", "Checker", "contract_defaults", "main", "run_check"]

#: Joint order of the contract (isp_core.kinematics.JOINT_NAMES).
JOINT_NAMES: tuple[str, str] = ("elevation_joint", "azimuth_joint")
GYRO_FRAME = "elevation_link"

#: Relative topic names and types the device side must offer.
TOPICS: dict[str, tuple[str, str]] = {
    "gyro": ("isp/gyro", "sensor_msgs/msg/Imu"),
    "encoder": ("isp/joint_states", "sensor_msgs/msg/JointState"),
    "command": ("isp/torque_command", "sensor_msgs/msg/JointState"),
    "effort": ("isp/drive/joint_states", "sensor_msgs/msg/JointState"),
    "truth": ("isp/truth", "std_msgs/msg/Float64MultiArray"),
    "diagnostics": ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
}

EXIT_PASS, EXIT_FAIL, EXIT_USAGE = 0, 1, 2

#: Longest zero-torque rest after the limit pulses before the position is compared [s].
REST_MAX_S = 3.0
#: Longest wait for the feedback publisher to match once gyro and encoder have [s].
FEEDBACK_GRACE_S = 2.0
#: With an incompatible QoS reported on the gyro or encoder and still no match, the
#: start gives up after this [s] (the device can never be read).
INCOMPATIBLE_GIVE_UP_S = 3.0


def contract_defaults() -> dict[str, float]:
    """Contract values from the project's config/*.yaml (the plant's view), if found."""
    try:
        from isp_core.config import load_node_params

        flat = load_node_params("isp_plant")
        return {
            "gyro_rate_hz": float(flat["timing.control_rate_hz"]),
            "encoder_rate_hz": float(flat["timing.encoder_rate_hz"]),
            "torque_limit_nm": float(flat["motor.torque_limit_nm"]),
            "watchdog_ms": float(flat["ros.watchdog_ms"]),
        }
    except Exception:  # no isp_core / no config: the caller must pass the values
        return {}


def _default_priority() -> int:
    """Support priority for ``ros.realtime_priority`` of config/*.yaml (0 if not found)."""
    try:
        from isp_ros_common.rt import support_priority

        from isp_core.config import load_node_params

        return support_priority(int(load_node_params("isp_plant")["ros.realtime_priority"]))
    except Exception:  # no config: normal scheduling
        return 0


#: Phases during which the checker commands the small test torque (the motion guard
#: watches them), grouped: the guard's reference position is taken at each group's start.
TEST_TORQUE_GROUPS: tuple[tuple[str, ...], ...] = (
    ("follow_a", "follow_b"),
    ("hold_1", "nan", "hold_2", "inf", "hold_3", "size", "hold_4"),
    ("resume",),
)
#: The limit pulses, of equal length (``Limits.pulse_samples`` commands each): +, -, -, +
#: (zero net impulse: an inertia with viscous friction ends where it started), a rest,
#: then the mirror -, +, +, - (Coulomb friction, odd in the rate, moves the first group
#: by some amount and the mirrored group back by the same).
PULSES = tuple(f"limit_{c}" for c in "abcdefgh")
RESTS = ("limit_rest_1", "limit_rest")


def _record_depth() -> int:
    """``ros.qos.record_depth`` of config/*.yaml (2000 if not found)."""
    try:
        from isp_core.config import load_node_params

        return int(load_node_params("isp_plant")["ros.qos.record_depth"])
    except Exception:  # no config: the documented default
        return 2000


def _phases(lim: Limits) -> list[Phase]:
    t, o = lim.test_torque_nm, lim.over_limit_factor * lim.torque_limit_nm
    safe = (t, -t)
    return [
        Phase("measure", "torque", (0.0, 0.0)),
        Phase("follow_a", "torque", (t, -t)),
        Phase("follow_b", "torque", (-t, t)),
        # +, -, -, + of equal length (counted in commands): zero net impulse; a rest;
        # the mirror image; a rest: then the position is compared with the one before
        Phase("limit_a", "torque", (o, -o)),
        Phase("limit_b", "torque", (-o, o)),
        Phase("limit_c", "torque", (-o, o)),
        Phase("limit_d", "torque", (o, -o)),
        Phase("limit_rest_1", "torque", (0.0, 0.0)),
        Phase("limit_e", "torque", (-o, o)),
        Phase("limit_f", "torque", (o, -o)),
        Phase("limit_g", "torque", (o, -o)),
        Phase("limit_h", "torque", (-o, o)),
        Phase("limit_rest", "torque", (0.0, 0.0)),
        Phase("hold_1", "torque", safe),
        Phase("nan", "nan", (math.nan, t)),
        Phase("hold_2", "torque", safe),
        Phase("inf", "inf", (-t, math.inf)),
        Phase("hold_3", "torque", safe),
        Phase("size", "size", (-t, t)),
        Phase("hold_4", "torque", safe),  # until /diagnostics shows the refusals
        Phase("stop", "stop", (0.0, 0.0)),  # until /diagnostics shows the watchdog
        Phase("resume", "torque", (-t, t)),
        Phase("end", "torque", (0.0, 0.0)),
    ]


def _map_names(names: list[str], values: list[float]) -> list[float] | None:
    """``values`` in contract order: names in any order are mapped, none = contract order.

    None when the names are not exactly the two joints or the length is not 2 (the
    rule every reader of the project follows, docs/INTERFACES.md "Joint names").
    """
    if len(values) != len(JOINT_NAMES):
        return None
    if not names or names == list(JOINT_NAMES):
        return values
    if len(names) != len(JOINT_NAMES) or sorted(names) != sorted(JOINT_NAMES):
        return None
    return [values[names.index(j)] for j in JOINT_NAMES]


def _qos_kind(status: Any) -> str:
    try:
        from rclpy.qos import QoSPolicyKind

        return QoSPolicyKind(int(status.last_policy_kind)).name
    except Exception:  # an rclpy without the enum value: say what we know
        return str(getattr(status, "last_policy_kind", "?"))


class Checker:
    """The checking node and its window sequence (see module docstring)."""

    def __init__(self, lim: Limits, node_name: str = "isp_conformance") -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu, JointState
        from std_msgs.msg import Float64MultiArray

        self.lim = lim
        self.dt_ns = lim.dt_ns
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        # The readers keep 5 s of samples: a checker descheduled for a moment must not
        # drop what the device sent (a 100-deep reader once cost 13 % of the gyro samples
        # on a loaded machine, and the rate item counts them).
        rq = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=5 * round(lim.gyro_rate_hz),
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        self.node = Node(node_name)
        n = self.node
        self._JointState = JointState
        # the command publisher keeps ros.qos.record_depth (the history rule of
        # docs/INTERFACES.md "Topics"; 2000 when no config is found)
        self._cmd_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=_record_depth(),
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        #: Incompatible QoS offered on a topic we read: key -> (policy, first seen [s]).
        self.incompatible: dict[str, tuple[str, float]] = {}

        def events(key: str) -> Any:
            from rclpy.event_handler import SubscriptionEventCallbacks

            def on_incompatible(status: Any) -> None:
                first = self.incompatible.get(key, ("", time.monotonic()))[1]
                self.incompatible[key] = (_qos_kind(status), first)
                print(f"isp_conformance: {self.incompatible_note(key)}", file=sys.stderr)

            return SubscriptionEventCallbacks(incompatible_qos=on_incompatible)

        # The start rule (docs/INTERFACES.md "Start-up"): the readers first; the command
        # publisher, which tells the device to start, only once they matched (tick()).
        self.subs = {
            "gyro": n.create_subscription(
                Imu, TOPICS["gyro"][0], self._on_gyro, rq, event_callbacks=events("gyro")
            ),
            "encoder": n.create_subscription(
                JointState,
                TOPICS["encoder"][0],
                self._on_encoder,
                rq,
                event_callbacks=events("encoder"),
            ),
            "effort": n.create_subscription(
                JointState,
                TOPICS["effort"][0],
                self._on_effort,
                rq,
                event_callbacks=events("effort"),
            ),
            "truth": n.create_subscription(
                Float64MultiArray, TOPICS["truth"][0], self._on_truth, rq
            ),
            "diagnostics": n.create_subscription(
                DiagnosticArray, TOPICS["diagnostics"][0], self._on_diag, qos
            ),
        }
        self.cmd_pub: Any = None
        self.created_wall = time.monotonic()
        self.cmd_pub_wall = math.nan  # when the command publisher was created
        self._inputs_since = math.nan  # when gyro and encoder had matched
        self.wait_notes: list[str] = []  # what the start waited for (for the report)
        self.first_gyro_before_cmd_pub = False
        self.phases = _phases(lim)
        self.index = -1
        self.phase: Phase | None = None
        # records
        self.gyro_recv: list[float] = []
        self.gyro_ns: list[int] = []
        self.gyro_frame_bad = 0
        self.gyro_frame_seen = ""
        self.gyro_cov_bad = 0
        self.gyro_cov_example = ""
        self.gyro_nonfinite = 0
        self.enc_recv: list[float] = []
        self.enc_ns: list[int] = []
        self.enc_pos: list[tuple[float, float]] = []  # contract order; NaN when unusable
        self.motion: dict[str, float] = {}  # test-torque group -> largest |q - q_ref| [rad]
        self._motion_ref: tuple[float, float] | None = None
        self.aborted = ""  # why the sequence was cut short (motion guard), else ""
        self.enc_bad = 0
        self.enc_example = ""
        self.feedback = {"effort": Feedback(), "truth": Feedback()}
        self.fb_source: str | None = None
        self.diag: list[tuple[float, str, int, str, dict[str, str]]] = []
        self.topic_info: dict[str, Any] = {}
        self.done = False
        self.started_wall = math.nan

    # ------------------------------------------------------------------ callbacks
    def _on_gyro(self, msg: Any) -> None:
        now = time.monotonic()
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if self.cmd_pub is None:
            self.first_gyro_before_cmd_pub = True  # the device did not wait (start rule)
        self.gyro_recv.append(now)
        self.gyro_ns.append(t_ns)
        if msg.header.frame_id != GYRO_FRAME:
            self.gyro_frame_bad += 1
            self.gyro_frame_seen = msg.header.frame_id
        oc, lc, ac = (
            msg.orientation_covariance,
            msg.linear_acceleration_covariance,
            (msg.angular_velocity_covariance),
        )
        ok = oc[0] == -1.0 and lc[0] == -1.0
        diag = [ac[0], ac[4], ac[8]]
        ok = ok and all(math.isfinite(v) and v >= 0.0 for v in ac) and ac[0] != -1.0
        ok = ok and all(math.isfinite(v) for v in diag)
        if not ok:
            self.gyro_cov_bad += 1
            self.gyro_cov_example = (
                f"orientation_cov[0]={oc[0]}, lin_acc_cov[0]={lc[0]}, ang_vel_cov diag={diag}"
            )
        w = msg.angular_velocity
        if not (math.isfinite(w.x) and math.isfinite(w.y) and math.isfinite(w.z)):
            self.gyro_nonfinite += 1
        self._answer(msg.header.stamp, t_ns, now)

    def _answer(self, stamp: Any, t_ns: int, now: float) -> None:
        ph = self.phase
        if ph is not None and ph.name in PULSES and ph.sent >= self.lim.pulse_samples:
            # exactly pulse_samples commands per pulse, however the callbacks batch up
            self._next_phase(now)
            ph = self.phase
        if self.done or self.cmd_pub is None or (ph is not None and ph.kind == "stop"):
            return
        cmd = self._JointState()
        cmd.header.stamp = stamp
        cmd.name = list(JOINT_NAMES)
        if ph is None:
            # before the sequence: zero torque from the first sample on (start rule 3;
            # the simulated plant starts its period clock with the answer to sample 0)
            cmd.effort = [0.0, 0.0]
            self.cmd_pub.publish(cmd)
            return
        if ph.kind == "size":
            cmd.effort = [ph.torque_nm[0], ph.torque_nm[1], 0.0]
        else:
            cmd.effort = [float(ph.torque_nm[0]), float(ph.torque_nm[1])]
        self.cmd_pub.publish(cmd)
        k = t_ns // self.dt_ns
        if ph.first_k < 0:
            ph.first_k, ph.first_pub_wall = k, now
        ph.last_k, ph.last_pub_wall = k, now
        ph.sent += 1

    def _on_encoder(self, msg: Any) -> None:
        now = time.monotonic()
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self.enc_recv.append(now)
        self.enc_ns.append(t_ns)
        pos = list(msg.position)
        mapped = _map_names(list(msg.name), pos)
        ok = mapped is not None and all(math.isfinite(v) for v in mapped)
        if not ok or mapped is None:
            self.enc_bad += 1
            self.enc_example = f"name={list(msg.name)}, position={pos}"
            self.enc_pos.append((math.nan, math.nan))
            return
        q = (float(mapped[0]), float(mapped[1]))
        self.enc_pos.append(q)
        self._guard_motion(q)

    def _guard_motion(self, q: tuple[float, float]) -> None:
        """Motion guard of the test torque: ``--max-motion-rad`` from the group's start.

        The small test torque is meant to stay below the gimbal's static friction
        (``--test-torque-nm``); a gimbal that moves under it would run on for seconds.
        Beyond the bound the checker commands zero and ends the sequence.
        """
        ph = self.phase
        group = next((g for g in TEST_TORQUE_GROUPS if ph is not None and ph.name in g), None)
        if group is None or ph is None:
            self._motion_ref = None
            return
        if self._motion_ref is None:
            self._motion_ref = q
            return
        dq = max(abs(q[0] - self._motion_ref[0]), abs(q[1] - self._motion_ref[1]))
        key = group[0]
        self.motion[key] = max(self.motion.get(key, 0.0), dq)
        if dq > self.lim.max_motion_rad and not self.aborted:
            self.aborted = (
                f"the gimbal moved {dq:.3f} rad in phase {ph.name} under the "
                f"{self.lim.test_torque_nm:g} N m test torque: zero commanded, sequence ended"
            )
            print(f"isp_conformance: {self.aborted}", file=sys.stderr)

    def _on_effort(self, msg: Any) -> None:
        now = time.monotonic()
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        eff = _map_names(list(msg.name), list(msg.effort))
        if eff is None:
            return
        fb = self.feedback["effort"]
        fb.recv.append(now)
        fb.k.append(t_ns // self.dt_ns)
        fb.torque.append((float(eff[0]), float(eff[1])))

    def _on_truth(self, msg: Any) -> None:
        # a block of samples (isp_core.layout, docs/INTERFACES.md); malformed: ignored
        now = time.monotonic()
        try:
            dims = [(str(d.label), int(d.size), int(d.stride)) for d in msg.layout.dim]
            data = np.asarray(msg.data, dtype=np.float64)
            samples = multiarray_samples(dims, int(msg.layout.data_offset), data)
            torques = [(t_s, rows["torque_applied_nm"]) for t_s, rows in samples]
        except (KeyError, ValueError):
            return
        fb = self.feedback["truth"]
        for t_s, torque in torques:
            fb.recv.append(now)
            fb.k.append(round(t_s * 1e9 / self.dt_ns))
            fb.torque.append((float(torque[0]), float(torque[1])))

    def _on_diag(self, msg: Any) -> None:
        now = time.monotonic()
        for st in msg.status:
            level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
            self.diag.append(
                (now, st.name, level, st.message, {kv.key: kv.value for kv in st.values})
            )

    # ------------------------------------------------------------------ sequence
    def _next_phase(self, now: float) -> None:
        if self.phase is not None:
            self.phase.end_wall = now
        self.index += 1
        if self.index >= len(self.phases):
            self.phase = None
            self.done = True
            return
        self.phase = self.phases[self.index]
        self.phase.start_wall = now
        if self.phase.name == "follow_a":
            self._after_measure()

    def _after_measure(self) -> None:
        """Graph facts and the feedback source, once the device has run a while."""
        self.topic_info = self._graph_info()
        if self.feedback["effort"].k:
            self.fb_source = "effort"
        elif self.feedback["truth"].k:
            self.fb_source = "truth"
        # drop the unused 1 kHz subscription: the machine running this may be small
        for key in ("effort", "truth"):
            if key != self.fb_source:
                self.node.destroy_subscription(self.subs.pop(key))

    def _at_rest(self, now: float, span_s: float) -> bool:
        """The encoders moved less than a tenth of ``pulse_return_rad`` over ``span_s``."""
        q = []
        for i in range(len(self.enc_recv) - 1, -1, -1):
            if now - self.enc_recv[i] > span_s:
                break
            q.append(self.enc_pos[i])
        if len(q) < 2:
            return False
        arr = np.asarray(q, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            return False
        return bool(np.max(np.ptp(arr, axis=0)) < 0.1 * self.lim.pulse_return_rad)

    def _position_at(self, k: int) -> tuple[float, float] | None:
        """The newest usable encoder position stamped at or before sample ``k``."""
        best: tuple[int, tuple[float, float]] | None = None
        for t_ns, q in zip(self.enc_ns, self.enc_pos, strict=True):
            kk = t_ns // self.dt_ns
            if kk <= k and math.isfinite(q[0]) and math.isfinite(q[1]):
                if best is None or kk > best[0]:
                    best = (kk, q)
        return None if best is None else best[1]

    def _swing(
        self, before: tuple[float, float] | None, first_k: int, last_k: int
    ) -> tuple[float, float] | None:
        """Largest |position - before| per axis over encoder samples ``first_k..last_k``."""
        if before is None or first_k < 0 or last_k < first_k:
            return None
        worst = [0.0, 0.0]
        for t_ns, q in zip(self.enc_ns, self.enc_pos, strict=True):
            if first_k <= t_ns // self.dt_ns <= last_k:
                for i in range(2):
                    if math.isfinite(q[i]):
                        worst[i] = max(worst[i], abs(q[i] - before[i]))
        return worst[0], worst[1]

    def _refusals_seen(self) -> bool:
        return self._refusal_increase()[0] >= 3

    def _watchdog_seen(self) -> bool:
        return self._watchdog_report() is not None

    def _phase_due(self, now: float) -> bool:
        ph = self.phase
        assert ph is not None
        elapsed = now - ph.start_wall
        lim = self.lim
        if ph.name == "measure":
            return elapsed >= lim.measure_s
        if ph.name in PULSES:
            # counted in commands, so that the eight pulses carry equal impulse; bounded
            # in wall time for a device that stalls
            return ph.sent >= lim.pulse_samples or elapsed >= 10 * lim.window_s
        if ph.name in RESTS:
            # until the encoders are at rest (or REST_MAX_S): the position is compared then
            return elapsed >= lim.window_s and (
                self._at_rest(now, lim.window_s) or elapsed >= REST_MAX_S
            )
        if ph.name == "hold_4":
            return elapsed >= lim.window_s and (
                self._refusals_seen() or elapsed >= lim.diagnostics_timeout_s
            )
        if ph.name == "stop":
            floor = max(0.3, 5e-3 * lim.watchdog_ms)
            return elapsed >= floor and (
                self._watchdog_seen() or elapsed >= lim.diagnostics_timeout_s
            )
        if ph.name == "resume":
            return elapsed >= 3 * lim.window_s
        return elapsed >= lim.window_s

    def _start_handshake(self, now: float) -> None:
        """Create the command publisher once the readers matched (the start rule).

        Gyro and encoder must have matched a publisher; the applied-torque feedback
        (``isp/drive/joint_states`` or the emulator's ``isp/truth``) is waited for up
        to ``FEEDBACK_GRACE_S`` more (a device without it fails ``topics``, it is not
        kept waiting).
        """
        waiting = [
            TOPICS[key][0]
            for key in ("gyro", "encoder")
            if self.subs[key].get_publisher_count() == 0
        ]
        if waiting:
            self._note("waiting for a publisher of " + " and ".join(waiting) + " to match")
            return
        if math.isnan(self._inputs_since):
            self._inputs_since = now
        has_fb = any(
            self.subs[k].get_publisher_count() > 0 for k in ("effort", "truth") if k in self.subs
        )
        if not has_fb and now - self._inputs_since < FEEDBACK_GRACE_S:
            self._note(f"waiting for a publisher of {TOPICS['effort'][0]} to match")
            return
        self.cmd_pub = self.node.create_publisher(
            self._JointState, TOPICS["command"][0], self._cmd_qos
        )
        self.cmd_pub_wall = now
        self._note("readers matched: torque command publisher created")

    def _note(self, text: str) -> None:
        if not self.wait_notes or self.wait_notes[-1] != text:
            self.wait_notes.append(text)
            print(f"isp_conformance: {text}", file=sys.stderr)

    def incompatible_note(self, key: str) -> str:
        """The author-facing message for an incompatible QoS offered on ``key``, or ''."""
        if key not in self.incompatible:
            return ""
        policy, _ = self.incompatible[key]
        topic = self.node.resolve_topic_name(TOPICS[key][0])
        offered = self._offered_qos(key)
        if policy == "RELIABILITY" or "BEST_EFFORT" in offered:
            return f"{topic} is offered BEST_EFFORT; the controller needs RELIABLE"
        if policy == "DURABILITY":
            return f"{topic} is offered with an incompatible durability; readers are VOLATILE"
        return f"{topic} is offered with an incompatible QoS ({policy}); see docs/HARDWARE.md"

    def _offered_qos(self, key: str) -> str:
        try:
            full = self.node.resolve_topic_name(TOPICS[key][0])
            infos = self.node.get_publishers_info_by_topic(full)
            return ",".join(str(i.qos_profile.reliability.name) for i in infos)
        except Exception:  # graph query failed: the event alone decides
            return ""

    def unreadable(self, now: float) -> bool:
        """Gyro or encoder offered with an incompatible QoS and still unmatched (give up)."""
        return any(
            self.subs[k].get_publisher_count() == 0 and now - t >= INCOMPATIBLE_GIVE_UP_S
            for k, (_, t) in self.incompatible.items()
            if k in ("gyro", "encoder")
        )

    def tick(self, now: float) -> None:
        if self.done:
            return
        if self.cmd_pub is None:
            self._start_handshake(now)
            return
        if self.phase is None:
            if self.gyro_recv:
                self.started_wall = now
                self._next_phase(now)
            return
        if self.aborted and self.phase.name != "abort":
            self.phase.end_wall = now
            self.phase = Phase("abort", "torque", (0.0, 0.0), start_wall=now)
            return
        if self.phase.name == "abort":
            if now - self.phase.start_wall >= self.lim.window_s:
                self.phase.end_wall = now
                self.phase, self.done = None, True
            return
        if self._phase_due(now):
            self._next_phase(now)

    # ------------------------------------------------------------------ graph
    def _graph_info(self) -> dict[str, Any]:
        node = self.node
        me = node.get_name()
        out: dict[str, Any] = {}
        for key, (name, typ) in TOPICS.items():
            full = node.resolve_topic_name(name)
            if key == "command":
                infos = node.get_subscriptions_info_by_topic(full)
            else:
                infos = node.get_publishers_info_by_topic(full)
            infos = [i for i in infos if i.node_name != me]
            out[key] = {
                "topic": full,
                "endpoints": len(infos),
                "types": sorted({i.topic_type for i in infos}),
                "expected_type": typ,
                "qos": [
                    (str(i.qos_profile.reliability.name), str(i.qos_profile.durability.name))
                    for i in infos
                ],
                "nodes": sorted({i.node_name for i in infos}),
            }
        return out

    def records(self) -> dict[str, Any]:
        """The raw records (for ``--dump``): phases, feedback, sensor stamps, diagnostics."""
        fb = self.feedback.get(self.fb_source or "", Feedback())
        return {
            "phases": [asdict(p) for p in self.phases],
            "feedback_source": self.fb_source,
            "feedback": {"recv": fb.recv, "k": fb.k, "torque": fb.torque},
            "gyro": {"recv": self.gyro_recv, "stamp_ns": self.gyro_ns},
            "encoder": {"recv": self.enc_recv, "stamp_ns": self.enc_ns},
            "diagnostics": [(t, n, lv, m, v) for t, n, lv, m, v in self.diag],
            "graph": self.topic_info,
        }

    # ------------------------------------------------------------------ verdicts
    def _refusal_increase(self) -> tuple[int, str]:
        """Largest rise of ``commands_refused`` of one status across the refusal windows."""
        start = next((p.start_wall for p in self.phases if p.name == "nan"), math.nan)
        if not math.isfinite(start):
            return (0, "")
        base: dict[str, int] = {}
        best, who = 0, ""
        for t, name, _level, _msg, values in self.diag:
            raw = values.get("commands_refused")
            if raw is None:
                continue
            try:
                count = int(float(raw))
            except ValueError:
                continue
            if t < start:
                base[name] = count
            elif name in base and count - base[name] > best:
                best, who = count - base[name], name
            elif name not in base and count > best:
                best, who = count, name  # first report after the start: counts from 0
        return (best, who)

    def _watchdog_report(self) -> tuple[float, str] | None:
        stop = next(p for p in self.phases if p.name == "stop")
        if not math.isfinite(stop.start_wall):
            return None
        for t, name, level, _msg, values in self.diag:
            if t <= stop.start_wall + 1e-3 * self.lim.watchdog_ms:
                continue
            if values.get("watchdog", "").upper() == "TRIPPED" or level >= 2:
                return (t - stop.start_wall, name)
        return None

    def never_started_reason(self) -> str:
        """Why the device sent no sample the sequence could start on ('' if it did)."""
        if math.isfinite(self.phases[0].start_wall):
            return ""
        t = round(time.monotonic() - self.created_wall, 1)
        if self.cmd_pub is None:
            wait = self.wait_notes[-1] if self.wait_notes else "the readers did not match"
            return (
                f"the device never started: {wait} (the checker creates its torque "
                f"command publisher only then; waited {t:g} s)"
            )
        if self.cmd_pub.get_subscription_count() == 0:
            return (
                f"the device never started: nothing subscribed to {self.cmd_pub.topic_name} "
                f"within {t:g} s"
            )
        return (
            f"the device never started: it subscribed to {self.cmd_pub.topic_name} but "
            f"sent no gyro sample within {t:g} s (it starts once the command publisher "
            "matched, docs/INTERFACES.md Start-up)"
        )

    def _qos_notes(self) -> list[str]:
        return [n for n in (self.incompatible_note(k) for k in ("gyro", "encoder", "effort")) if n]

    def results(self) -> list[ItemResult]:
        lim = self.lim
        res: list[ItemResult] = [self._topics_item(), self._qos_item()]
        measure = self.phases[0]
        if not math.isfinite(measure.start_wall):
            why = self.never_started_reason()
            res.append(
                ItemResult(
                    "device.started",
                    False,
                    "never started",
                    "first gyro sample",
                    "; ".join([why, *self._qos_notes()]),
                )
            )
            return res
        res.append(self._handshake_item())
        t0, t1 = measure.start_wall, measure.end_wall if math.isfinite(measure.end_wall) else 1e18

        def in_measure(recv: list[float], ns: list[int]) -> tuple[list[float], list[int]]:
            sel = [i for i, t in enumerate(recv) if t0 <= t <= t1]
            return [recv[i] for i in sel], [ns[i] for i in sel]

        g_recv, g_ns = in_measure(self.gyro_recv, self.gyro_ns)
        e_recv, e_ns = in_measure(self.enc_recv, self.enc_ns)
        res.append(rate_item("gyro.rate", g_recv, g_ns, lim.gyro_rate_hz, lim.rate_tolerance))
        res.append(rate_item("encoder.rate", e_recv, e_ns, lim.encoder_rate_hz, lim.rate_tolerance))
        res.append(stamps_item("gyro.stamps", self.gyro_ns, self.dt_ns, 1))
        res.append(stamps_item("encoder.stamps", self.enc_ns, self.dt_ns, lim.encoder_every))
        res.append(latency_item("gyro.stamp_latency", g_recv, g_ns, lim.stamp_latency_ms))
        res.append(latency_item("encoder.stamp_latency", e_recv, e_ns, lim.stamp_latency_ms))
        n_g = len(self.gyro_ns)
        res.append(
            ItemResult(
                "gyro.frame_id",
                n_g > 0 and self.gyro_frame_bad == 0,
                f"{self.gyro_frame_bad} of {n_g} wrong"
                + (f" ({self.gyro_frame_seen!r})" if self.gyro_frame_bad else ""),
                f"'{GYRO_FRAME}'",
            )
        )
        res.append(
            ItemResult(
                "gyro.covariance",
                n_g > 0 and self.gyro_cov_bad == 0 and self.gyro_nonfinite == 0,
                f"{self.gyro_cov_bad} of {n_g} wrong",
                "orient/lin_acc cov[0] = -1, ang_vel cov >= 0",
                self.gyro_cov_example
                + (f"; {self.gyro_nonfinite} non-finite rates" if self.gyro_nonfinite else ""),
            )
        )
        n_e = len(self.enc_ns)
        res.append(
            ItemResult(
                "encoder.fields",
                n_e > 0 and self.enc_bad == 0,
                f"{self.enc_bad} of {n_e} wrong",
                f"name={list(JOINT_NAMES)}, 2 finite positions",
                self.enc_example,
            )
        )
        res += self._torque_items()
        res += self._motion_items()
        return res

    def _handshake_item(self) -> ItemResult:
        k0 = self.gyro_ns[0] // self.dt_ns if self.gyro_ns else -1
        early = self.first_gyro_before_cmd_pub
        ok = not early and k0 == 0 and self.gyro_ns[0] % self.dt_ns == 0
        if early:
            detail = "gyro samples arrived before the command publisher existed: wait for it"
        elif k0 != 0:
            detail = (
                f"first stamp {self.gyro_ns[0] * 1e-9:.9f} s: sample 0 must be the first "
                "sample published once the command publisher matched"
            )
        else:
            detail = ""
        return ItemResult(
            "start.handshake",
            ok,
            f"first gyro sample k = {k0}",
            "k = 0, after the command publisher matched",
            detail,
        )

    def _applied_impulse(self, by: dict[str, Phase]) -> tuple[float, float, float] | None:
        """Net torque impulse the device applied over the pulses and rests, by its feedback.

        Zero is commanded; a latency that differs from one switch to the next makes it
        non-zero, and every ms of it at the limit moves a viscous-damped gimbal by
        ``limit * 1 ms / B`` rad after the rest. Returns (elevation, azimuth) [N m s] and
        the larger as milliseconds at the torque limit, or None without feedback.
        """
        fb = self.feedback.get(self.fb_source or "")
        a, rest = by["limit_a"], by["limit_rest"]
        if fb is None or not fb.k or a.first_k < 0 or rest.last_k < 0:
            return None
        _, k, torque = fb.arrays()
        keep = (k >= a.first_k) & (k <= rest.last_k)
        if not np.any(keep):
            return None
        dt_s = self.dt_ns * 1e-9
        imp = torque[keep].sum(axis=0) * dt_s
        worst_ms = float(np.max(np.abs(imp))) / self.lim.torque_limit_nm * 1e3
        return float(imp[0]), float(imp[1]), worst_ms

    def _motion_items(self) -> list[ItemResult]:
        lim = self.lim
        out: list[ItemResult] = []
        by = {p.name: p for p in self.phases}
        # limit.returns: the position after the pulses and the rest vs before them
        a, rest1, rest = by["limit_a"], by["limit_rest_1"], by["limit_rest"]
        before = self._position_at(a.first_k) if a.first_k >= 0 else None
        after = self._position_at(rest.last_k + 1) if rest.last_k >= 0 else None
        half = self._position_at(rest1.last_k + 1) if rest1.last_k >= 0 else None
        pulse = (
            f"+,-,-,+ then -,+,+,- pulses of {lim.pulse_samples} commands at "
            f"{lim.over_limit_factor:g} x limit (zero net commanded impulse)"
        )
        if before is not None and half is not None:
            d1 = (half[0] - before[0], half[1] - before[1])
            pulse += f"; after the first four [{d1[0]:+.4f}, {d1[1]:+.4f}] rad"
        swing = self._swing(before, a.first_k, rest.last_k)
        if swing is not None:
            # the largest excursion shows the pulses moved the device, however unequally
            # a stall applied them
            pulse += f"; swung up to [{swing[0]:.4f}, {swing[1]:.4f}] rad"
        if before is None or after is None:
            out.append(ItemResult("limit.returns", False, "not run", "-", pulse))
        else:
            d = (after[0] - before[0], after[1] - before[1])
            worst = max(abs(d[0]), abs(d[1]))
            still = (
                self._at_rest(rest.end_wall, lim.window_s)
                if math.isfinite(rest.end_wall)
                else False
            )
            ok = worst <= lim.pulse_return_rad
            detail = pulse
            applied = self._applied_impulse(by)
            if applied is not None:
                detail += (
                    f"; applied net impulse [{applied[0]:+.4f}, {applied[1]:+.4f}] N m s "
                    f"by the feedback ({applied[2]:.1f} ms at the limit)"
                )
            if not ok:
                detail += (
                    "; this pulse sequence moved the device: it applied the pulses for "
                    "unequal times (a non-zero applied impulse: latency that varies from "
                    "switch to switch), or its friction or load (mass imbalance) is "
                    "asymmetric"
                )
            if not still:
                detail += "; still moving at the end of the rest"
            out.append(
                ItemResult(
                    "limit.returns",
                    ok,
                    f"moved [{d[0]:+.4f}, {d[1]:+.4f}] rad",
                    f"<= {lim.pulse_return_rad:g} rad",
                    detail,
                )
            )
        # test_torque.still: the motion guard's record
        worst = max(self.motion.values(), default=math.nan)
        ok = not self.aborted and math.isfinite(worst) and worst <= lim.max_motion_rad
        detail = self.aborted or ""
        if not ok:
            detail += (
                "; precondition of --test-torque-nm: below the static friction of both "
                "axes (the gimbal must not move under it)"
            )
        out.append(
            ItemResult(
                "test_torque.still",
                ok,
                f"max motion {worst:.4f} rad" if math.isfinite(worst) else "no encoder samples",
                f"<= {lim.max_motion_rad:g} rad under +-{lim.test_torque_nm:g} N m",
                detail.lstrip("; "),
            )
        )
        return out

    def _topics_item(self) -> ItemResult:
        info = self.topic_info or self._graph_info()
        need = ["gyro", "encoder", "command", "diagnostics"]
        missing = []
        for key in need:
            d = info[key]
            if d["endpoints"] == 0 or d["types"] != [d["expected_type"]]:
                missing.append(f"{d['topic']} ({d['types'] or 'absent'})")
        notes = self._qos_notes()
        why = self.never_started_reason()
        if why:
            # no feedback can be judged from a device that never ran: say that instead
            return ItemResult(
                "topics",
                False,
                "device never started",
                "all, standard types",
                "; ".join(
                    [why, *notes] + (["missing or wrong: " + ", ".join(missing)] if missing else [])
                ),
            )
        if self.fb_source is None:
            missing.append(f"{info['effort']['topic']} (applied-torque feedback)")
        fb = "none"
        if self.fb_source is not None:
            fb = info[self.fb_source]["topic"]
        return ItemResult(
            "topics",
            not missing,
            f"{len(need) + 1 - len(missing)}/{len(need) + 1} present",
            "all, standard types",
            ("missing or wrong: " + ", ".join(missing) + "; " if missing else "")
            + "".join(n + "; " for n in notes)
            + f"feedback from {fb}",
        )

    def _qos_item(self) -> ItemResult:
        info = self.topic_info or self._graph_info()
        bad = []
        for key in ("gyro", "encoder") + ((self.fb_source,) if self.fb_source else ("effort",)):
            for rel, dur in info[key]["qos"]:
                if rel == "BEST_EFFORT":
                    bad.append(
                        f"{info[key]['topic']} is offered BEST_EFFORT; the controller "
                        "needs RELIABLE"
                    )
                elif rel != "RELIABLE" or dur != "VOLATILE":
                    bad.append(f"{info[key]['topic']}: {rel}/{dur}")
        for note in self._qos_notes():  # the incompatible-QoS event, if the graph missed it
            if not any(note.split(" is ")[0] in b for b in bad):
                bad.append(note)
        return ItemResult(
            "topics.qos",
            not bad,
            "ok" if not bad else f"{len(bad)} wrong",
            "publishers RELIABLE + VOLATILE",
            ", ".join(bad),
        )

    def _torque_items(self) -> list[ItemResult]:
        lim = self.lim
        tol = lim.torque_tolerance_nm
        if self.fb_source is None:
            return [
                ItemResult(n, False, "no feedback", "-", "no applied-torque feedback topic")
                for n in (
                    "torque.follows",
                    "torque.limited",
                    "refuse.nan",
                    "refuse.inf",
                    "refuse.size",
                    "refuse.diagnostic",
                    "watchdog.zero",
                    "watchdog.diagnostic",
                    "resume.follows",
                )
            ]
        fb = self.feedback[self.fb_source]
        by = {p.name: p for p in self.phases}
        out: list[ItemResult] = []
        # follows
        errs, n = [], 0
        for name in ("follow_a", "follow_b", "hold_1", "hold_2", "hold_3", "hold_4"):
            _, tq = window_errors(fb, by[name], lim.settle_steps, 1e-3 * lim.settle_ms)
            n += len(tq)
            if len(tq):
                errs.append(float(np.max(np.abs(tq - np.asarray(by[name].torque_nm)))))
        worst = max(errs) if errs else math.nan
        out.append(
            ItemResult(
                "torque.follows",
                n > 0 and worst <= tol,
                f"max err {worst:.4f} N m" if n else "no samples",
                f"<= {tol:g} N m",
                f"{n} samples in 6 windows",
            )
        )
        # limited
        mags, n, wrong_sign = [], 0, 0
        for name in PULSES:
            _, tq = window_errors(fb, by[name], lim.settle_steps // 2, 1e-3 * lim.settle_ms)
            n += len(tq)
            if len(tq):
                cmd = np.asarray(by[name].torque_nm)
                mags.append(np.abs(tq))
                wrong_sign += int(np.count_nonzero(np.sign(tq) != np.sign(cmd)))
        if mags:
            allm = np.concatenate(mags)
            hi, lo = float(np.nanmax(allm)), float(np.nanmin(allm))
            finite = bool(np.all(np.isfinite(allm)))
        else:
            hi = lo = math.nan
            finite = False
        L = lim.torque_limit_nm
        out.append(
            ItemResult(
                "torque.limited",
                n > 0 and finite and hi <= L + tol and lo >= 0.5 * L and wrong_sign == 0,
                f"|T| in [{lo:.4f}, {hi:.4f}] N m" if n else "no samples",
                f"<= {L + tol:g} N m, >= {0.5 * L:g}, sign kept",
                f"commanded {lim.over_limit_factor:g} x limit; {n} samples"
                + (f"; {wrong_sign} wrong sign" if wrong_sign else ""),
            )
        )
        # refusals: the safe torque of the hold before, or zero
        safe = np.asarray(by["hold_1"].torque_nm)
        for kind in ("nan", "inf", "size"):
            _, tq = window_errors(fb, by[kind], lim.settle_steps, 1e-3 * lim.settle_ms)
            nonfinite = int(np.count_nonzero(~np.isfinite(tq).all(axis=1))) if len(tq) else 0
            with np.errstate(invalid="ignore"):
                dev = (
                    np.minimum(np.max(np.abs(tq - safe), axis=1), np.max(np.abs(tq), axis=1))
                    if len(tq)
                    else np.zeros(0)
                )
            worst = float(np.nanmax(dev)) if len(dev) and np.isfinite(dev).any() else math.nan
            ok = len(tq) > 0 and nonfinite == 0 and worst <= tol
            out.append(
                ItemResult(
                    f"refuse.{kind}",
                    ok,
                    (f"{nonfinite} non-finite, " if nonfinite else "")
                    + (f"max dev {worst:.4f} N m" if len(tq) else "no samples"),
                    f"safe torque or 0 (+-{tol:g} N m)",
                    f"{by[kind].sent} {kind} commands sent, {len(tq)} feedback samples",
                )
            )
        rise, who = self._refusal_increase()
        out.append(
            ItemResult(
                "refuse.diagnostic",
                rise >= 3,
                f"commands_refused +{rise}" + (f" ({who})" if who else ""),
                ">= +3 on /diagnostics",
                "" if rise else "no DiagnosticStatus with a rising commands_refused",
            )
        )
        # watchdog
        stop, hold = by["stop"], by["hold_4"]
        recv, ks, tq = fb.arrays()
        limit_ms = lim.watchdog_ms + lim.watchdog_tolerance_ms
        t_stop = hold.last_pub_wall
        if math.isfinite(t_stop) and math.isfinite(stop.end_wall):
            sel = (recv > t_stop) & (ks > hold.last_k + 1) & (recv <= stop.end_wall)
            rs, zs = recv[sel], np.max(np.abs(tq[sel]), axis=1) <= tol if sel.any() else []
            first = int(np.argmax(zs)) if len(zs) and np.any(zs) else -1
            if first >= 0:
                t_zero_ms = (rs[first] - t_stop) * 1e3
                relapse = int(np.count_nonzero(~np.asarray(zs)[first:]))
                ok = t_zero_ms <= limit_ms and relapse == 0
                meas = f"{t_zero_ms:.1f} ms"
                detail = f"{relapse} non-zero samples after it" if relapse else ""
            else:
                ok, meas, detail = False, "never zero", f"{int(sel.sum())} samples after stop"
        else:
            ok, meas, detail = False, "not run", ""
        out.append(
            ItemResult(
                "watchdog.zero",
                ok,
                meas,
                f"<= {limit_ms:g} ms after the last command",
                detail,
            )
        )
        rep = self._watchdog_report()
        out.append(
            ItemResult(
                "watchdog.diagnostic",
                rep is not None,
                f"after {rep[0]:.2f} s ({rep[1]})" if rep else "not reported",
                f"watchdog TRIPPED or ERROR within {lim.diagnostics_timeout_s:g} s",
            )
        )
        # resume
        res = by["resume"]
        target = np.asarray(res.torque_nm)
        if math.isfinite(res.first_pub_wall):
            sel = (ks > res.first_k) & (ks <= res.last_k + 1)
            follows = np.max(np.abs(tq[sel] - target), axis=1) <= tol if sel.any() else []
            first = int(np.argmax(follows)) if len(follows) and np.any(follows) else -1
            _, steady = window_errors(fb, res, lim.settle_steps, 1e-3 * lim.settle_ms)
            steady_err = float(np.max(np.abs(steady - target))) if len(steady) else math.nan
            if first >= 0:
                t_ms = (recv[sel][first] - res.first_pub_wall) * 1e3
                ok = t_ms <= lim.resume_ms and steady_err <= tol
                meas = f"{t_ms:.1f} ms, then err {steady_err:.4f} N m"
            else:
                ok, meas = False, "never followed"
        else:
            ok, meas = False, "not run"
        out.append(
            ItemResult(
                "resume.follows",
                ok,
                meas,
                f"<= {lim.resume_ms:g} ms, then err <= {tol:g} N m",
            )
        )
        return out


def run_check(
    lim: Limits,
    ros_args: Sequence[str] = (),
    timeout_s: float | None = None,
    realtime_priority: int = 0,
) -> Any:
    """Run the whole sequence; returns ``(results, checker)``.

    Every wait is bounded: the device's first sample by ``lim.start_timeout_s``, the
    sequence by its own windows (+ the diagnostics timeouts). ``realtime_priority > 0``
    puts the checker's threads under SCHED_FIFO (a warning on stderr if refused).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init(args=["isp_conformance", *ros_args])
    checker = None
    try:
        checker = Checker(lim)
        if realtime_priority > 0:
            from isp_ros_common.rt import reset_scheduling, set_fifo_priority

            _, sched = set_fifo_priority(realtime_priority)
            if not sched.startswith("SCHED_FIFO"):
                print(f"isp_conformance: scheduling: {sched}", file=sys.stderr)
        try:
            from rclpy.experimental import EventsExecutor

            executor: Any = EventsExecutor()
        except Exception:
            executor = SingleThreadedExecutor()
        executor.add_node(checker.node)
        t_begin = time.monotonic()
        budget = timeout_s or (
            lim.start_timeout_s
            + lim.measure_s
            + 20 * lim.window_s
            + 2 * lim.diagnostics_timeout_s
            + 5.0
        )
        while not checker.done:
            executor.spin_once(timeout_sec=0.002)
            now = time.monotonic()
            checker.tick(now)
            if checker.phase is None and now - t_begin > lim.start_timeout_s:
                break
            if checker.phase is None and checker.unreadable(now):
                break  # a BEST_EFFORT gyro (say) never matches: the results say so
            if now - t_begin > budget:
                break
        # the last feedback is still in flight
        t_end = time.monotonic() + 0.1
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.01)
        if realtime_priority > 0:
            reset_scheduling()  # the evaluation runs normally
        results = checker.results()
        executor.shutdown(timeout_sec=1.0)
        return results, checker
    finally:
        if checker is not None:
            checker.node.destroy_node()
        rclpy.try_shutdown()


def _parser(defaults: dict[str, float]) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="isp_conformance", description=__doc__.split("\n\n")[0] if __doc__ else None
    )
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--dump", type=Path, help="write the raw records (phases, feedback) as JSON")
    ap.add_argument(
        "--realtime-priority",
        type=int,
        default=_default_priority(),
        help="SCHED_FIFO priority of the checker's threads, 0: normal scheduling (default: "
        "ros.realtime_priority of config/*.yaml minus 10, as the recorders): a checker at "
        "normal scheduling falls behind a 1 kHz device on a loaded machine",
    )
    base = Limits(
        gyro_rate_hz=1.0, encoder_rate_hz=1.0, torque_limit_nm=1.0, watchdog_ms=1.0
    )  # only for the tolerance defaults
    contract = {
        "gyro_rate_hz": "nominal gyro rate [Hz]",
        "encoder_rate_hz": "nominal encoder rate [Hz]",
        "torque_limit_nm": "drive torque limit [N m]",
        "watchdog_ms": "device watchdog [ms]",
    }
    for name, help_text in contract.items():
        d = defaults.get(name)
        ap.add_argument(
            "--" + name.replace("_", "-"),
            type=float,
            default=d,
            help=help_text + (f" (default from config/*.yaml: {d:g})" if d else " (required)"),
        )
    tolerances = {
        "rate_tolerance": (float, "allowed relative rate deviation [-]"),
        "stamp_latency_ms": (float, "p99 of receive - stamp above its minimum [ms]"),
        "torque_tolerance_nm": (float, "allowed |applied - expected| [N m]"),
        "test_torque_nm": (
            float,
            "magnitude of the small test torques, commanded for several seconds [N m]; "
            "precondition: below the static (breakaway) friction of both axes, so that "
            "the gimbal stays still (guarded by --max-motion-rad)",
        ),
        "max_motion_rad": (
            float,
            "motion guard: an encoder moving more than this under the test torque ends "
            "the sequence with zero torque [rad]",
        ),
        "over_limit_factor": (float, "limit item commands this times the limit [-]"),
        "pulse_ms": (
            float,
            "length of each of the eight limit pulses +,-,-,+ / -,+,+,- (equal: zero net "
            "impulse) [ms]",
        ),
        "pulse_return_rad": (
            float,
            "after the pulses the encoders must be this close to where they started [rad]",
        ),
        "watchdog_tolerance_ms": (float, "extra time allowed on the watchdog [ms]"),
        "resume_ms": (float, "first resumed command -> feedback showing it [ms]"),
        "settle_steps": (int, "samples skipped at the start of each window [-]"),
        "settle_ms": (float, "feedback skipped for this long after a window's start [ms]"),
        "measure_s": (float, "zero-torque window measuring rates and stamps [s]"),
        "window_s": (float, "length of each commanded window [s]"),
        "diagnostics_timeout_s": (float, "longest wait for a /diagnostics report [s]"),
        "start_timeout_s": (float, "longest wait for the first gyro sample [s]"),
    }
    for name, (typ, help_text) in tolerances.items():
        d = getattr(base, name)
        ap.add_argument(
            "--" + name.replace("_", "-"),
            type=typ,
            default=d,
            help=f"{help_text} (default {d:g})",
        )
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (``isp_conformance``)."""
    raw = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in raw:
        i = raw.index("--ros-args")
        raw, ros_args = raw[:i], raw[i:]
    ap = _parser(contract_defaults())
    args = ap.parse_args(raw)
    values = {k: v for k, v in vars(args).items() if k not in ("json", "dump", "realtime_priority")}
    if not 0 <= args.realtime_priority <= 98:
        ap.error("--realtime-priority must be in 0 .. 98")
    missing = [k for k, v in values.items() if v is None]
    if missing:
        ap.error("no default for " + ", ".join("--" + m.replace("_", "-") for m in missing))
    try:
        lim = Limits(**values)
    except (TypeError, ValueError) as exc:
        ap.error(str(exc))
    t0 = time.monotonic()
    results, checker = run_check(lim, ros_args, realtime_priority=args.realtime_priority)
    passed = all(r.passed for r in results)
    if args.dump is not None:
        args.dump.write_text(json.dumps(checker.records(), default=str), encoding="utf-8")
    if args.json:
        doc = {
            "passed": passed,
            "items": [r.as_dict() for r in results],
            "feedback_topic": (
                checker.topic_info.get(checker.fb_source, {}).get("topic")
                if checker.fb_source
                else None
            ),
            "limits": asdict(lim),
            "wall_s": time.monotonic() - t0,
            "aborted": checker.aborted,
            "gyro_samples": len(checker.gyro_ns),
            "encoder_samples": len(checker.enc_ns),
        }
        print(json.dumps(doc, indent=2, allow_nan=False, default=str))
    else:
        print(format_table(results))
        if checker.aborted:
            print(f"\nsequence ended early: {checker.aborted}")
        n_fail = sum(not r.passed for r in results)
        print(
            f"\n{len(results) - n_fail} passed, {n_fail} failed "
            f"({time.monotonic() - t0:.1f} s wall)"
        )
    return EXIT_PASS if passed else EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
