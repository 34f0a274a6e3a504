"""bag_recorder: records the sdfc topics of a run into a rosbag2 bag (MCAP or sqlite3).

    ros2 run sdfc_controller bag_recorder --ros-args -p path:=DIR -p storage:=mcap

Subscribes raw (CDR bytes, no conversion) to the bus topics, ground truth, /joint_states,
/clock, the experiment's events and meta, the trajectory topics and /robot_description, and
writes them with :class:`sdfc.bags.BagRecorder`. Topics whose type is not known in advance are
subscribed when a publisher appears, with the type the graph reports.

Timestamps come from one time base for the whole bag (``time_source``), never mixed:

* ``sim`` (default): simulated time, whatever ``use_sim_time`` says. /clock is stamped with
  its value, bus messages and arrays with their own tick (tick * 1 ms), everything else with the newest
  /clock received (the newest bus tick while no /clock has come). Messages that arrive before
  any sim time is known (typically the latched /robot_description and experiment meta) are
  held, up to ``queue_depth`` of them (later ones are dropped and counted), and written at the
  first sim time that arrives; if none ever comes they are written at t = 0 on close, with a
  warning (record a graph without a simulator with ``time_source:=wall``).
* ``wall``: every message, /clock and bus arrays included, is stamped with the system clock
  when it is received.

SIGINT/SIGTERM close the bag cleanly and exit with 0, with either time source and with
``use_sim_time`` true or false.
"""
from __future__ import annotations

import math
import sys
import time

import rclpy
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from sdfc import bags, bus, bus_messages
from sdfc.errors import BagError, ConfigError
from sdfc.process_guard import die_with_supervisor
from sdfc_controller.tools import check_number, declare_parameters, message_class, number_param, stop_on_signals

KNOWN_TYPES = {
    bags.TOPIC_CLOCK: bags.T_CLOCK,
    bus.TOPIC_SENSOR_FRAMES: bags.T_ARRAY,
    bus.TOPIC_DUTY: bags.T_ARRAY,
    bus.TOPIC_SETPOINTS: bags.T_ARRAY,
    bus.TOPIC_DYNAMICS: bus_messages.T_DYNAMICS,
    bus.TOPIC_DRIVER_STATE: bus_messages.T_DRIVER_STATE,
    bus.TOPIC_GROUND_TRUTH: bus_messages.T_GROUND_TRUTH,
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
TIME_SOURCES = ("sim", "wall")
_P = ParameterType


def _ro(kind: int, description: str, constraints: str = "", **kw) -> ParameterDescriptor:
    return ParameterDescriptor(type=kind, description=description, read_only=True,
                               additional_constraints=constraints, **kw)


# the node's parameter schema: (name, default, descriptor)
PARAMETERS = (
    ("path", "", _ro(_P.PARAMETER_STRING, "Bag directory to create (must not exist).")),
    ("storage", "mcap", _ro(_P.PARAMETER_STRING, "Storage plugin: 'mcap' (Jazzy's default) or 'sqlite3'.",
                            "one of: mcap, sqlite3")),
    ("compression", "none", _ro(_P.PARAMETER_STRING, "'none' or 'zstd' (MCAP chunk compression).",
                                "one of: none, zstd")),
    ("topics", DEFAULT_TOPICS, _ro(_P.PARAMETER_STRING_ARRAY,
                                   "Topics to record; types of topics not known in advance come from the graph.")),
    ("queue_depth", 10000, _ro(_P.PARAMETER_INTEGER,
                               "Subscription history depth [messages] (reliable, keep-last); also the most "
                               "messages held while no sim time is known (time_source sim).",
                               integer_range=[IntegerRange(from_value=1, to_value=1_000_000, step=1)])),
    ("flush_interval_s", 1.0, number_param("Wall time between flushes to disk [s]: bounds what a crash loses.",
                                           *FLUSH_RANGE_S)),
    ("time_source", "sim", _ro(_P.PARAMETER_STRING,
                               "Time base of the bag's timestamps: 'sim' (/clock and bus ticks; messages before "
                               "the first sim time are held and written at it) or 'wall' (system clock at "
                               "receipt, for every message).", "one of: sim, wall")),
)


class BagRecorderNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("bag_recorder", **node_kwargs)
        declare_parameters(self, PARAMETERS)
        flush_s = float(self.get_parameter("flush_interval_s").value)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        path = self.get_parameter("path").value
        if not path:
            raise BagError("parameter 'path' is empty: give the bag directory to create (-p path:=DIR)")
        time_source = self.get_parameter("time_source").value
        if time_source not in TIME_SOURCES:
            raise ConfigError(f"parameter time_source must be one of {', '.join(TIME_SOURCES)}, got {time_source!r}")
        self._wall = time_source == "wall"
        depth = self.get_parameter("queue_depth").value
        self.recorder = bags.BagRecorder(
            path, storage=self.get_parameter("storage").value,
            flush_interval_s=flush_s,
            compression=self.get_parameter("compression").value).open()
        self._last_clock_ns: int | None = None   # newest /clock [ns]
        self._last_tick_ns: int | None = None    # newest bus tick [ns]
        self._held: list[tuple[str, str, bytes]] = []   # waiting for the first sim time
        self._max_held = depth
        self.dropped_before_sim_time = 0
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
        # on the steady clock: with use_sim_time and no /clock yet, a ROS-time timer would never fire
        self._discovery = (self.create_timer(0.5, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
                           if self._pending else None)
        self.get_logger().info(f"recording {len(self._subs)} topics into {path} "
                               f"({self.recorder.storage}, {time_source} time); waiting for {self._pending or 'none'}")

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

    def _sim_stamp(self, topic: str, msgtype: str, raw: bytes) -> int | None:
        """Sim-time bag timestamp [ns] of one message (see module doc); None: no sim time known yet."""
        if msgtype == bags.T_CLOCK:
            c = bags.typestore().deserialize_cdr(raw, bags.T_CLOCK).clock
            self._last_clock_ns = c.sec * 1_000_000_000 + c.nanosec
            return self._last_clock_ns
        if msgtype in bus_messages.KIND_OF_TYPE:      # typed bus messages carry their tick
            self._last_tick_ns = bags.tick_ns(bags.typestore().deserialize_cdr(raw, msgtype).tick)
            return self._last_tick_ns
        if msgtype == bags.T_ARRAY and topic in bags.KIND_OF_TOPIC:
            data = bags.typestore().deserialize_cdr(raw, bags.T_ARRAY).data
            if data.size and math.isfinite(data[0]) and data[0] >= 0:
                self._last_tick_ns = bags.tick_ns(data[0])
                return self._last_tick_ns
        return self._last_clock_ns if self._last_clock_ns is not None else self._last_tick_ns

    def _on_message(self, topic: str, msgtype: str, raw: bytes) -> None:
        if not self.recorder.is_open:
            return
        if self._wall:
            self.recorder.write(topic, msgtype, time.time_ns(), raw)
            return
        t_ns = self._sim_stamp(topic, msgtype, raw)
        if t_ns is None:
            if len(self._held) < self._max_held:
                self._held.append((topic, msgtype, raw))
            else:
                self.dropped_before_sim_time += 1
                self.get_logger().warning(
                    f"no sim time yet (no /clock, no bus tick): {len(self._held)} messages held, "
                    f"{self.dropped_before_sim_time} dropped; without a simulator use time_source:=wall",
                    throttle_duration_sec=5.0)
            return
        if self._held:
            self._write_held(t_ns)
        self.recorder.write(topic, msgtype, t_ns, raw)

    def _write_held(self, t_ns: int) -> None:
        held, self._held = self._held, []
        for topic, msgtype, raw in held:
            self.recorder.write(topic, msgtype, t_ns, raw)

    def close(self) -> None:
        if self.recorder.is_open:
            if self._held:
                print(f"bag_recorder: no sim time (no /clock, no bus tick) was received: {len(self._held)} "
                      f"messages written at t = 0 (use time_source:=wall to record a graph without a simulator)",
                      file=sys.stderr, flush=True)
                self._write_held(0)
            self.recorder.close()
            counts = ", ".join(f"{t} {n}" for t, n in self.recorder.counts.items() if n)
            print(f"bag_recorder: closed {self.recorder.path}: {counts or 'no messages'}", flush=True)


def main(args=None) -> int:
    stop = stop_on_signals()  # our own handlers: the loop below ends, then the bag is closed
    die_with_supervisor()     # (SIGTERM when whoever started us dies: the bag is still closed)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = SingleThreadedExecutor()
    try:
        node = BagRecorderNode()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (BagError, ConfigError) as exc:
        print(f"bag_recorder: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.close()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
