"""bag_recorder: records the sdfc topics of a run into a rosbag2 bag (MCAP or sqlite3).

    ros2 run sdfc_controller bag_recorder --ros-args -p path:=DIR -p storage:=mcap

Subscribes raw (CDR bytes, no conversion) to the bus topics, ground truth, /joint_states,
/clock, the experiment's events and meta, the trajectory topics and /robot_description, and
writes them with :class:`sdfc.bags.BagRecorder`. Bus arrays are stamped with their own tick
(tick * 1 ms), /clock with its value, everything else with the latest /clock seen (the node's
clock before the first /clock). Topics whose type is not known in advance are subscribed when
a publisher appears, with the type the graph reports. SIGINT/SIGTERM close the bag cleanly.
"""
from __future__ import annotations

import sys

import rclpy
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sdfc import bags, bus
from sdfc.errors import BagError, ConfigError
from sdfc_controller.tools import check_number, declare_number, message_class

KNOWN_TYPES = {
    bags.TOPIC_CLOCK: bags.T_CLOCK,
    bus.TOPIC_SENSOR_FRAMES: bags.T_ARRAY,
    bus.TOPIC_DUTY: bags.T_ARRAY,
    bus.TOPIC_SETPOINTS: bags.T_ARRAY,
    bus.TOPIC_DYNAMICS: bags.T_ARRAY,
    bus.TOPIC_DRIVER_STATE: bags.T_ARRAY,
    bus.TOPIC_GROUND_TRUTH: bags.T_ARRAY,
    bus.TOPIC_FEEDFORWARD: bags.T_ARRAY,   # only on a graph with model_feedforward_node
    "/joint_states": "sensor_msgs/msg/JointState",
    bags.TOPIC_EVENTS: bags.T_STRING,
    bags.TOPIC_META: bags.T_STRING,
    "/robot_description": bags.T_STRING,
    "/sdfc/trajectory/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
}
FLUSH_RANGE_S = (0.01, 60.0)
# recorded by default; the status topic's type is taken from the graph when it appears
DEFAULT_TOPICS = [*KNOWN_TYPES, "/sdfc/trajectory/status"]


class BagRecorderNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("bag_recorder", **node_kwargs)
        self.declare_parameter("path", "", ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description="Bag directory to create (must not exist)."))
        self.declare_parameter("storage", "mcap", ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description="Storage plugin: 'mcap' (Jazzy's default) or 'sqlite3'."))
        self.declare_parameter("compression", "none", ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description="'none' or 'zstd' (MCAP chunk compression)."))
        self.declare_parameter("topics", DEFAULT_TOPICS, ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
            description="Topics to record; types of topics not known in advance come from the graph."))
        self.declare_parameter("queue_depth", 10000, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, read_only=True,
            description="Subscription history depth [messages] (reliable, keep-last).",
            integer_range=[IntegerRange(from_value=1, to_value=1_000_000, step=1)]))
        flush_s = declare_number(self, "flush_interval_s", 1.0,
                                 "Wall time between flushes to disk [s]: bounds what a crash loses.",
                                 *FLUSH_RANGE_S)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        path = self.get_parameter("path").value
        if not path:
            raise BagError("parameter 'path' is empty: give the bag directory to create (-p path:=DIR)")
        self.recorder = bags.BagRecorder(
            path, storage=self.get_parameter("storage").value,
            flush_interval_s=flush_s,
            compression=self.get_parameter("compression").value).open()
        self._last_clock_ns: int | None = None
        depth = self.get_parameter("queue_depth").value
        self._qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                               reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self._qos_latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                       reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._subs = {}
        self._pending = []
        for topic in self.get_parameter("topics").value:
            if topic in KNOWN_TYPES:
                self._subscribe(topic, KNOWN_TYPES[topic])
            else:
                self._pending.append(topic)
        self._discovery = self.create_timer(0.5, self._discover) if self._pending else None
        self.get_logger().info(f"recording {len(self._subs)} topics into {path} "
                               f"({self.recorder.storage}); waiting for {self._pending or 'none'}")

    def _on_set_parameters(self, params):
        for p in params:
            if p.name == "flush_interval_s":
                problem = check_number(p.name, p.value, *FLUSH_RANGE_S)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
        if not hasattr(self, "recorder"):
            return SetParametersResult(successful=True)
        for p in params:
            if p.name == "flush_interval_s":
                self.recorder.flush_interval_s = float(p.value)
        return SetParametersResult(successful=True)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"{topic}: cannot import message type {msgtype}: {exc}; not recorded")
            return
        qos = self._qos_latched if topic in bags.LATCHED_TOPICS else self._qos
        self.recorder.add_topic(topic, msgtype)
        self._subs[topic] = self.create_subscription(
            cls, topic, lambda raw, t=topic, m=msgtype: self._on_message(t, m, raw), qos, raw=True)

    def _discover(self) -> None:
        types = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            if topic in types and types[topic]:
                self._pending.remove(topic)
                self.get_logger().info(f"{topic} appeared as {types[topic][0]}; recording it")
                self._subscribe(topic, types[topic][0])
        if not self._pending:
            self._discovery.cancel()

    def _stamp(self, topic: str, msgtype: str, raw: bytes) -> int:
        """Bag timestamp [ns] of one message (see module doc)."""
        if msgtype == bags.T_CLOCK:
            c = bags.typestore().deserialize_cdr(raw, bags.T_CLOCK).clock
            self._last_clock_ns = c.sec * 1_000_000_000 + c.nanosec
            return self._last_clock_ns
        if msgtype == bags.T_ARRAY and topic in bags.KIND_OF_TOPIC:
            data = bags.typestore().deserialize_cdr(raw, bags.T_ARRAY).data
            if data.size and data[0] >= 0:
                return bags.tick_ns(data[0])
        if self._last_clock_ns is not None:
            return self._last_clock_ns
        return self.get_clock().now().nanoseconds

    def _on_message(self, topic: str, msgtype: str, raw: bytes) -> None:
        if not self.recorder.is_open:
            return
        self.recorder.write(topic, msgtype, self._stamp(topic, msgtype, raw), raw)

    def close(self) -> None:
        if self.recorder.is_open:
            self.recorder.close()
            counts = ", ".join(f"{t} {n}" for t, n in self.recorder.counts.items() if n)
            print(f"bag_recorder: closed {self.recorder.path}: {counts or 'no messages'}", flush=True)


def main(args=None) -> int:
    rclpy.init(args=args)
    node = None
    try:
        node = BagRecorderNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ConfigError) as exc:
        print(f"bag_recorder: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
