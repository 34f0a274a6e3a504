"""Joint-state node: the drivers' sensed state as /joint_states, and /robot_description.

Subscribes ``/sdfc/bus/driver_state`` (from one or several driver nodes, each carrying some
joints), aggregates the records of each tick until all 7 joints are present and, every
``publish_every_ticks`` ticks, publishes ``/joint_states`` (sensor_msgs/JointState, names
J1..J7, header.stamp = tick * 1 ms). A joint that sends a later tick while an older one still
lacks it (its driver restarted, or skipped the tick) completes the older tick with that later
record, counted as ``filled_from_later``: in lock-step the other drivers wait for the dynamics of
that older tick, and the graph would stall on a record that can never come:

* position = the Hall-based joint angle q_hall [rad] (what the hardware gives),
* velocity = the firmware's filtered velocity [rad/s],
* effort   = estimated joint torque k_t * r * i_total [N*m] (Table 2's k_t, gear ratio r; the
  total current command of the servo plus the SDFC).

Also publishes ``/robot_description`` (std_msgs/String, transient local) with the URDF text of
sdfc_description, once, for RViz and other ROS 2 tools. /joint_states is transient local (depth
10): a driver restarted while the arm stands still re-homes on the last one. Also ``/diagnostics`` every second
(last tick published, messages published, ticks dropped incomplete, bad frames; WARN when no
tick completed in the last second although driver states came, or on bad frames).
"""
from __future__ import annotations

import time

import pathlib

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from sdfc_msgs.msg import DriverState
from std_msgs.msg import Header, String

from sdfc import bus, bus_messages, description
from sdfc.errors import ConfigError, DescriptionError, FrameError
from sdfc_controller.node_common import int_param, param, run_node, stamp_of_tick

_P = ParameterType
PARAMETERS = (
    ("publish_every_ticks", 10, int_param(
        "Publish /joint_states every this many ticks; must divide kinematics_period_ticks so that the "
        "kinematics grid is served", 1, 1000)),
    ("kinematics_period_ticks", bus.KINEMATICS_PERIOD_TICKS, int_param(
        "The kinematics node's period [ticks] (section 3.3: 20)", 1, 1000, read_only=True)),
    ("publish_robot_description", True, param(
        _P.PARAMETER_BOOL, "Publish /robot_description (transient local) with sdfc_description's URDF",
        read_only=True)),
    ("urdf_path", "", param(
        _P.PARAMETER_STRING, "URDF for /robot_description; empty: sdfc_description's urdf/sdfc_arm.urdf",
        read_only=True)),
)
MAX_OPEN_TICKS = 50  # incomplete ticks kept while waiting for the remaining joints
# driver_state history kept (KEEP_LAST), in ticks of every joint's state (7 messages per tick in the
# per-joint layout, 1 in the bus layout): the newest. A deeper queue is a backlog: on the real-time
# graph, with this node short of CPU, 50 messages put M_k/G_k 0.65-0.94 s behind the sim (p50; p99
# 1.8 s) and the low-gain arm oscillated on stale gravity; 2 ticks' worth, 0.09-0.19 s; 1 tick's,
# 20-30 ms. Lock-step keeps its order: its drivers wait for each kinematics grid tick's dynamics, and
# a held tick's states are re-sent, so a state pushed out of the queue costs a wait, never a tick.
DRIVER_STATE_DEPTH = 1
RESTART_TICKS = 100    # a tick this far behind the last one (or tick 0) is a simulator reset


def robot_description_qos() -> QoSProfile:
    return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


class JointStateNode(Node):
    def __init__(self, **kwargs):
        super().__init__("joint_state_node", **kwargs)
        for name, default, descriptor in PARAMETERS:
            self.declare_parameter(name, default, descriptor)
        reason = self._check_every(self.get_parameter("publish_every_ticks").value)
        if reason:
            raise ConfigError(f"parameter publish_every_ticks: {reason}")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._every = self.get_parameter("publish_every_ticks").value
        motors = description.load_motors()
        self._joints = description.JOINTS
        self._torque_per_amp = [motors[j].k_t * motors[j].gear_ratio for j in self._joints]  # [N*m/A] joint side
        self._open: dict[int, dict[int, bus.DriverState]] = {}
        self._last_complete: int | None = None
        self.dropped_ticks = 0
        self.restarts = 0   # simulator resets seen (the tick went back)
        self.filled_from_later = 0   # joint records of a tick taken from the joint's next state (a driver restarted)
        self._last_msg = None      # the newest /joint_states, re-sent when a held graph repeats its tick
        self._last_resend = 0.0
        self.published = 0
        self.bad_frames = 0
        self._received = 0   # driver_state messages since the last diagnostics
        self._completed = 0  # ticks completed since the last diagnostics
        self._bad_reported = 0
        # transient local (compatible with every volatile subscriber): a driver restarted while the
        # arm stands still gets the last measured state to re-home on (sdfc_driver, rejoin_wait_s)
        self._pub = self.create_publisher(JointState, "/joint_states", QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_subscription(DriverState, bus.TOPIC_DRIVER_STATE, self._on_driver_state,
                                 DRIVER_STATE_DEPTH * len(self._joints))
        if self.get_parameter("publish_robot_description").value:
            path = pathlib.Path(self.get_parameter("urdf_path").value or description.urdf_path())
            if not path.is_file():
                raise DescriptionError(path, None, "URDF not found (run sdfc_description/scripts/make_models.py)")
            self._pub_description = self.create_publisher(String, "/robot_description", robot_description_qos())
            self._pub_description.publish(String(data=path.read_text()))
            self.get_logger().info(f"/robot_description from {path}")

    def _check_every(self, every: int) -> str:
        period = self.get_parameter("kinematics_period_ticks").value
        if every < 1 or period % every:
            return (f"{every} does not divide the kinematics period of {period} ticks "
                    f"(use one of {[d for d in range(1, period + 1) if period % d == 0]})")
        return ""

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "publish_every_ticks":
                reason = self._check_every(p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=f"publish_every_ticks: {reason}")
                self._every = p.value
        return SetParametersResult(successful=True)

    def _on_driver_state(self, msg: DriverState) -> None:
        try:
            tick, states = bus.unpack_driver_state(bus_messages.array_of_msg("driver_state", msg))
        except FrameError as exc:
            self.bad_frames += 1
            self.get_logger().warning(f"ignoring a driver_state frame: {exc}", throttle_duration_sec=1.0)
            return
        self._received += 1
        if self._last_complete is not None and tick <= self._last_complete:
            if (tick == 0 and self._last_complete > 0) or tick < self._last_complete - RESTART_TICKS:   # a sim reset
                self.get_logger().warning(f"driver_state went back from tick {self._last_complete} to {tick}: "
                                          f"simulator reset, starting over")
                self._open.clear()
                self._last_complete = None
                self.restarts += 1
            else:
                if tick == self._last_complete and self._last_msg is not None:
                    now = time.monotonic()   # a held graph's drivers repeat their state: so do we, for
                    if now - self._last_resend > 0.1:   # a kinematics node that matched late
                        self._last_resend = now
                        self._pub.publish(self._last_msg)
                return  # late records of a tick already published or dropped
        # a driver restarted mid-run: its first state is for a tick after one it never ran, which the
        # others' lock-step waits on (via dynamics); complete such an older tick with this record
        for older in sorted(t for t in self._open if t < tick):
            recs = self._open[older]
            for s in states:
                if 0 <= s.joint_index < len(self._joints) and s.joint_index not in recs:
                    recs[s.joint_index] = s
                    self.filled_from_later += 1
            if len(recs) == len(self._joints):
                self._complete(older, recs)
        records = self._open.setdefault(tick, {})
        for s in states:
            if not 0 <= s.joint_index < len(self._joints):
                self.bad_frames += 1
                self.get_logger().warning(f"driver_state: joint index {s.joint_index} out of range",
                                          throttle_duration_sec=1.0)
                continue
            records[s.joint_index] = s
        if len(records) == len(self._joints):
            self._complete(tick, records)
        elif len(self._open) > MAX_OPEN_TICKS:
            oldest = min(self._open)
            del self._open[oldest]
            self.dropped_ticks += 1

    def _complete(self, tick: int, records: dict[int, bus.DriverState]) -> None:
        for k in [k for k in self._open if k <= tick]:  # older incomplete ticks can no longer be in order
            if k != tick:
                self.dropped_ticks += 1
            del self._open[k]
        self._last_complete = tick
        self._completed += 1
        if tick % self._every:
            return
        self.published += 1
        st = [records[i] for i in range(len(self._joints))]
        self._last_msg = JointState(
            header=Header(stamp=stamp_of_tick(tick)), name=list(self._joints),
            position=[s.q_hall_rad for s in st], velocity=[s.qd_filtered_rad_s for s in st],
            effort=[c * s.i_total_a for c, s in zip(self._torque_per_amp, st)])
        self._pub.publish(self._last_msg)

    def _publish_diagnostics(self) -> None:
        received, completed, self._received, self._completed = self._received, self._completed, 0, 0
        new_bad, self._bad_reported = self.bad_frames - self._bad_reported, self.bad_frames
        if new_bad:
            level, message = DiagnosticStatus.WARN, f"{new_bad} bad driver_state frames in the last period"
        elif received and not completed:
            level, message = DiagnosticStatus.WARN, "driver states arrive but no tick has all 7 joints"
        elif not received:
            level, message = DiagnosticStatus.OK, "waiting for driver states"
        else:
            level, message = DiagnosticStatus.OK, f"{completed} ticks complete in the last period"
        values = (("last_tick", self._last_complete), ("published", self.published),
                  ("dropped_ticks", self.dropped_ticks), ("open_ticks", len(self._open)),
                  ("bad_frames", self.bad_frames), ("publish_every_ticks", self._every),
                  ("filled_from_later", self.filled_from_later))
        st = DiagnosticStatus(level=level, name="sdfc_controller: joint states", hardware_id="sdfc_arm",
                              message=message, values=[KeyValue(key=k, value=str(v)) for k, v in values])
        self._pub_diag.publish(DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[st]))


def main(args=None) -> int:
    return run_node(JointStateNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
