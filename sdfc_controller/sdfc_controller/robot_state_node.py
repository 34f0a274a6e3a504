"""Robot-state node: /tf and /tf_static from the URDF and /joint_states, as robot_state_publisher.

The transforms are :mod:`sdfc.frames`'s (ROS-free): for every joint of the URDF chain, the child
link's frame relative to its parent link's frame (``header.frame_id`` = ``frame_prefix`` +
parent link, ``child_frame_id`` = ``frame_prefix`` + child link; translation [m], unit
quaternion).

* ``/tf_static`` (tf2_msgs/TFMessage, transient local, depth 1): the fixed joints, once at start
  (and again when ``frame_prefix`` changes), stamped with the node's clock. Published even when
  the URDF has no fixed joint (an empty message), as robot_state_publisher does.
* ``/tf`` (tf2_msgs/TFMessage, reliable, depth 100): for each accepted ``/joint_states`` message
  one TransformStamped per movable joint it names, stamped with the message's header stamp.
  Names may come in any order; a partial message publishes (updates) only the joints it names.

Rate limit (robot_state_publisher's rule, in the stamps' time, so independent of the wall clock):
a message is published when its stamp is at least 1 / ``publish_frequency_hz`` after the
oldest last-published stamp of the joints it names (a joint never published passes at once);
``publish_frequency_hz: 0`` or ``ignore_timestamp: true`` publishes every message. A stamp older
than a joint's last published one (a simulator reset, a bag played again) or the node's clock
going back clears that memory, so the new timeline is published at once.

Not fatal, counted in ``/diagnostics`` (every second) and logged rate-limited: names that are
no movable joint of the URDF (each new name is logged once), messages whose position list does
not match the names, non-finite positions (that joint is skipped).

/joint_states is subscribed reliable (depth 100), as every publisher of this project and
ros2_control's joint_state_broadcaster publish it; robot_state_publisher subscribes best effort
(SensorDataQoS), which also hears best-effort publishers.
"""
from __future__ import annotations

import collections
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from sdfc import description
from sdfc.errors import ConfigError
from sdfc.frames import ChainFrames, LinkTransform
from sdfc_controller.node_common import double_param, param, run_node, stamp_ns

_P = ParameterType
PARAMETERS = (
    ("publish_frequency_hz", 50.0, double_param(
        "Most /tf messages per joint per second of /joint_states stamp time (robot_state_publisher's "
        "publish_frequency): a message is published when its stamp is >= 1/f after the oldest last-published "
        "stamp of its joints; 0: every message", 0.0, 1000.0)),
    ("frame_prefix", "", param(
        _P.PARAMETER_STRING, "Prefix of every frame id on /tf and /tf_static (e.g. 'arm1/'); a change "
        "republishes /tf_static", constraints="must not start with '/' nor contain whitespace")),
    ("ignore_timestamp", False, param(
        _P.PARAMETER_BOOL, "Publish /tf for every /joint_states message, whatever its stamp "
        "(no rate limit)")),
    ("urdf_path", "", param(
        _P.PARAMETER_STRING, "URDF the transforms come from; empty: sdfc_description's urdf/sdfc_arm.urdf",
        read_only=True)),
)
DIAGNOSTICS_PERIOD_S = 1.0


def tf_qos() -> QoSProfile:
    """tf2_ros's DynamicBroadcasterQoS."""
    return QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def tf_static_qos() -> QoSProfile:
    """tf2_ros's StaticBroadcasterQoS: a late subscriber (transient local) still gets it."""
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def frame_prefix_problem(prefix: str) -> str:
    if prefix.startswith("/"):
        return f"{prefix!r} starts with '/' (tf2 frame ids must not)"
    if any(c.isspace() for c in prefix):
        return f"{prefix!r} contains whitespace"
    return ""


def transform_stamped(t: LinkTransform, stamp, prefix: str) -> TransformStamped:
    x, y, z = t.translation
    qx, qy, qz, qw = t.rotation
    return TransformStamped(header=Header(stamp=stamp, frame_id=prefix + t.parent), child_frame_id=prefix + t.child,
                            transform=Transform(translation=Vector3(x=x, y=y, z=z),
                                                rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))


class RobotStateNode(Node):
    def __init__(self, **kwargs):
        super().__init__("robot_state_node", **kwargs)
        for name, default, descriptor in PARAMETERS:
            self.declare_parameter(name, default, descriptor)
        from sdfc.urdf import load_chain

        problem = frame_prefix_problem(self.get_parameter("frame_prefix").value)
        if problem:
            raise ConfigError(f"parameter frame_prefix: {problem}")
        path = self.get_parameter("urdf_path").value or str(description.urdf_path())
        self._frames = ChainFrames(load_chain(path))
        self._movable = set(self._frames.moving_joint_names)
        self._prefix = self.get_parameter("frame_prefix").value
        self._interval_ns = self._interval_of(self.get_parameter("publish_frequency_hz").value)
        self._ignore_timestamp = self.get_parameter("ignore_timestamp").value
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._last_published_ns: dict[str, int] = {}  # joint -> stamp of its last /tf [ns]
        self._last_clock_ns = self.get_clock().now().nanoseconds
        self.received = 0
        self.published = 0        # /tf messages
        self.rate_limited = 0     # /joint_states messages not published (too soon)
        self.bad_messages = 0     # position list not matching the names
        self.nonfinite = 0        # joint positions skipped (NaN, inf)
        self.time_jumps_back = 0
        self.unknown = collections.Counter()  # name -> occurrences
        self._period_received = 0
        self._period_problems = 0
        self._last_stamp_ns: int | None = None

        self._pub_tf = self.create_publisher(TFMessage, "/tf", tf_qos())
        self._pub_static = self.create_publisher(TFMessage, "/tf_static", tf_static_qos())
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, "/joint_states", self._on_joint_state,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._publish_static()
        self.get_logger().info(
            f"/tf for {len(self._movable)} movable joints (at most {self._rate_text()}), /tf_static for "
            f"{len(self._frames.static)} fixed joints, from {path}")

    # --- parameters -----------------------------------------------------------------------------
    @staticmethod
    def _interval_of(frequency_hz: float) -> int:
        return 0 if frequency_hz <= 0.0 else int(round(1e9 / frequency_hz))

    def _rate_text(self) -> str:
        if self._ignore_timestamp or not self._interval_ns:
            return "every /joint_states message"
        return f"{1e9 / self._interval_ns:g} Hz per joint in stamp time"

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "frame_prefix":
                problem = frame_prefix_problem(p.value)
                if problem:
                    return SetParametersResult(successful=False, reason=f"frame_prefix: {problem}")
            elif p.name == "publish_frequency_hz" and not (math.isfinite(p.value) and 0.0 <= p.value <= 1000.0):
                return SetParametersResult(successful=False, reason="publish_frequency_hz must be in [0, 1000]")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        for p in params:
            if p.name == "publish_frequency_hz":
                self._interval_ns = self._interval_of(p.value)
            elif p.name == "ignore_timestamp":
                self._ignore_timestamp = p.value
            elif p.name == "frame_prefix" and p.value != self._prefix:
                self._prefix = p.value
                self._publish_static()

    # --- /tf_static -----------------------------------------------------------------------------
    def _publish_static(self) -> None:
        stamp = self.get_clock().now().to_msg()
        self._pub_static.publish(TFMessage(transforms=[transform_stamped(t, stamp, self._prefix)
                                                       for t in self._frames.static]))

    # --- /joint_states -> /tf -------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        self.received += 1
        self._period_received += 1
        if len(msg.position) != len(msg.name):
            self.bad_messages += 1
            self._period_problems += 1
            self.get_logger().warning(
                f"/joint_states with {len(msg.name)} names but {len(msg.position)} positions: ignored",
                throttle_duration_sec=1.0)
            return
        positions: dict[str, float] = {}
        for name, value in zip(msg.name, msg.position):
            if name not in self._movable:
                self._note_unknown(name)
            elif not math.isfinite(value):
                self.nonfinite += 1
                self._period_problems += 1
                self.get_logger().warning(f"/joint_states: {name} position {value}: skipped",
                                          throttle_duration_sec=1.0)
            else:
                positions[name] = value
        if not positions:
            return
        stamp = stamp_ns(msg.header.stamp)
        self._last_stamp_ns = stamp
        self._detect_time_going_back(stamp, positions)
        if not (self._ignore_timestamp or self._due(stamp, positions)):
            self.rate_limited += 1
            return
        transforms = self._frames.moving(positions)
        self._pub_tf.publish(TFMessage(transforms=[transform_stamped(t, msg.header.stamp, self._prefix)
                                                   for t in transforms]))
        self.published += 1
        for name in positions:
            self._last_published_ns[name] = stamp

    def _due(self, stamp: int, positions) -> bool:
        """robot_state_publisher's rule: the oldest last-published stamp of these joints is at
        least one interval old (a joint never published: due)."""
        if not self._interval_ns:
            return True
        last = [self._last_published_ns.get(n) for n in positions]
        if any(v is None for v in last):
            return True
        return stamp >= min(last) + self._interval_ns

    def _detect_time_going_back(self, stamp: int, positions) -> None:
        now = self.get_clock().now().nanoseconds
        clock_back = now < self._last_clock_ns
        self._last_clock_ns = now
        stamp_back = any(stamp < self._last_published_ns.get(n, stamp) for n in positions)
        if clock_back or stamp_back:
            self.time_jumps_back += 1
            self._last_published_ns.clear()
            self.get_logger().info(
                f"{'clock' if clock_back else '/joint_states stamp'} went back in time (a reset or a replayed "
                "bag?): publishing the new timeline's transforms at once", throttle_duration_sec=1.0)

    def _note_unknown(self, name: str) -> None:
        first = name not in self.unknown
        self.unknown[name] += 1
        if first:
            self._period_problems += 1
            self.get_logger().warning(
                f"/joint_states names {name!r}, not a movable joint of the URDF "
                f"({', '.join(self._frames.moving_joint_names)}): ignored, counted in /diagnostics",
                throttle_duration_sec=1.0)

    # --- /diagnostics ---------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        received, problems, self._period_received, self._period_problems = (
            self._period_received, self._period_problems, 0, 0)
        if problems:
            level, message = DiagnosticStatus.WARN, f"{problems} new problems with /joint_states in the last period"
        elif not received:
            level, message = DiagnosticStatus.OK, "waiting for /joint_states"
        else:
            level, message = DiagnosticStatus.OK, f"{received} joint states in the last period"
        values = (("received", self.received), ("tf_published", self.published),
                  ("rate_limited", self.rate_limited), ("last_stamp_ns", self._last_stamp_ns),
                  ("unknown_joints", sum(self.unknown.values())),
                  ("unknown_joint_names", ",".join(sorted(self.unknown))),
                  ("bad_messages", self.bad_messages), ("nonfinite_positions", self.nonfinite),
                  ("time_jumps_back", self.time_jumps_back), ("static_transforms", len(self._frames.static)),
                  ("publish_rate", self._rate_text()), ("frame_prefix", self._prefix))
        st = DiagnosticStatus(level=level, name="sdfc_controller: robot state", hardware_id="sdfc_arm",
                              message=message, values=[KeyValue(key=k, value=str(v)) for k, v in values])
        self._pub_diag.publish(DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[st]))


def main(args=None) -> int:
    return run_node(RobotStateNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
