"""bag_player: publishes a recorded bag with /clock at its recorded timing.

    ros2 run sdfc_controller bag_player --ros-args -p path:=DIR -p rate:=1.0

Messages go out as recorded CDR bytes (no conversion) through :func:`sdfc.bags.play`, in
timestamp order, ``rate`` times real time (0 = as fast as possible; changeable while playing).
Latched topics (transient-local in the bag, e.g. the experiment meta) are re-offered latched.
A gap of more than ``max_gap_s`` of bag time between two messages (a bag whose time jumps, e.g.
one recorded before the recorder kept to one time base, with wall-clock stamps among sim-time
ones) is not waited for: the next message goes out at once, with a warning, so a bag always
plays to its end. The node exits with code 0 when the bag is done or on SIGINT/SIGTERM.
"""
from __future__ import annotations

import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from sdfc import bags
from sdfc.errors import BagError, ConfigError
from sdfc.process_guard import die_with_supervisor
from sdfc_controller.tools import check_number, declare_parameters, message_class, number_param, stop_on_signals

RATE_RANGE = (0.0, 1000.0)
_P = ParameterType

# the node's parameter schema: (name, default, descriptor)
PARAMETERS = (
    ("path", "", ParameterDescriptor(type=_P.PARAMETER_STRING, read_only=True,
                                     description="Bag to play (directory, or a .mcap / .db3 file).")),
    ("rate", 1.0, number_param("Playback speed as a factor of recorded time (0 = as fast as possible).",
                               *RATE_RANGE)),
    ("clock", True, ParameterDescriptor(
        type=_P.PARAMETER_BOOL, read_only=True,
        description="Publish /clock (the bag's own, or one per timestamp if it has none).")),
    ("wait_for_subscribers_s", 0.0, number_param(
        "Before playing, wait up to this long [s] until every topic has a subscriber.", 0.0, 600.0, read_only=True)),
    ("linger_s", 1.0, number_param(
        "Stay up this long [s] after the last message so reliable delivery completes.", 0.0, 600.0, read_only=True)),
    ("max_gap_s", 60.0, number_param(
        "A gap of more than this [s of bag time] between two messages is not waited for (the next one goes "
        "out at once, with a warning); 0 = wait for every gap.", 0.0, 1e9, read_only=True)),
)


class BagPlayerNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("bag_player", **node_kwargs)
        declare_parameters(self, PARAMETERS)
        g = self.get_parameter
        self.rate = float(g("rate").value)
        self.wait_s = float(g("wait_for_subscribers_s").value)
        self.linger_s = float(g("linger_s").value)
        self.max_gap_s = float(g("max_gap_s").value)
        self.stop_event = threading.Event()  # main() puts its SIGINT/SIGTERM event here
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.path = self.get_parameter("path").value
        if not self.path:
            raise BagError("parameter 'path' is empty: give the bag to play (-p path:=DIR)")
        self.info = bags.bag_info(self.path)
        if self.info["truncated"]:
            self.get_logger().warning(f"{self.path}: {self.info['truncated_reason']}; playing what is there")
        self.clock = bool(self.get_parameter("clock").value)
        topics = dict(self.info["topics"])
        if self.clock:
            topics.setdefault(bags.TOPIC_CLOCK, {"type": bags.T_CLOCK, "latched": False})
        else:
            topics.pop(bags.TOPIC_CLOCK, None)
        self.publishers_by_topic = {}
        for topic, t in topics.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if t["latched"] else 1000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if t["latched"] else DurabilityPolicy.VOLATILE)
            self.publishers_by_topic[topic] = self.create_publisher(message_class(t["type"]), topic, qos)

    def _on_set_parameters(self, params):
        for p in params:
            if p.name == "rate" and (problem := check_number(p.name, p.value, *RATE_RANGE)):
                return SetParametersResult(successful=False, reason=problem)
        for p in params:
            if p.name == "rate":
                self.rate = float(p.value)
        return SetParametersResult(successful=True)

    def wait_for_subscribers(self) -> None:
        timeout = self.wait_s
        deadline = time.monotonic() + timeout
        while self._running() and time.monotonic() < deadline:
            missing = [t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0]
            if not missing:
                return
            time.sleep(0.05)
        if timeout > 0:
            missing = [t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0]
            if missing:
                self.get_logger().info(f"no subscriber after {timeout} s on {missing}; playing anyway")

    def _running(self) -> bool:
        return not self.stop_event.is_set() and rclpy.ok(context=self.context)

    def publish(self, topic: str, _msgtype: str, raw: bytes) -> None:
        try:
            self.publishers_by_topic[topic].publish(raw)
        except Exception:  # noqa: BLE001 - a publish racing a shutdown is not an error
            if self._running():
                raise

    def _on_gap(self, t_prev_ns: int, t_ns: int) -> None:
        self.get_logger().warning(f"{self.path}: bag time jumps by {(t_ns - t_prev_ns) / 1e9:.3f} s (more than "
                                  f"max_gap_s {self.max_gap_s:g} s) at t = {t_ns / 1e9:.3f} s: not waited for")

    def run(self) -> int:
        self.wait_for_subscribers()
        stop = lambda: not self._running()  # noqa: E731

        def sleep(dt: float) -> None:  # in slices, so a shutdown is noticed during long gaps
            end = time.monotonic() + dt
            while not stop() and (left := end - time.monotonic()) > 0:
                time.sleep(min(left, 0.05))

        n = bags.play(self.path, self.publish, rate=lambda: self.rate, clock=self.clock, raw=True,
                      should_stop=stop, sleep=sleep, max_gap_s=self.max_gap_s or None, on_gap=self._on_gap)
        if self._running():
            self.get_logger().info(f"played {n} messages from {self.path}")
        else:
            print(f"bag_player: stopped after {n} messages from {self.path}", flush=True)
        sleep(self.linger_s)
        return n


def main(args=None) -> int:
    stop = stop_on_signals()  # our own handlers: play() stops, then the node shuts down in order
    die_with_supervisor()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = SingleThreadedExecutor()
    spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
    try:
        node = BagPlayerNode()
        node.stop_event = stop
        executor.add_node(node)
        spinner.start()  # parameter services (live rate changes) while the main thread plays
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ConfigError) as exc:
        print(f"bag_player: {exc}", file=sys.stderr)
        return 1
    finally:
        executor.shutdown(timeout_sec=2.0)
        if spinner.is_alive():
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _spin(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    sys.exit(main())
