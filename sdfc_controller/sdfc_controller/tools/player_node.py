"""bag_player: publishes a recorded bag with /clock at its recorded timing.

    ros2 run sdfc_controller bag_player --ros-args -p path:=DIR -p rate:=1.0

Messages go out as recorded CDR bytes (no conversion) through :func:`sdfc.bags.play`, in
timestamp order, ``rate`` times real time (0 = as fast as possible; changeable while playing).
Latched topics (transient-local in the bag, e.g. the experiment meta) are re-offered latched.
The node exits with code 0 when the bag is done or on SIGINT/SIGTERM.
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

from sdfc import bags
from sdfc.errors import BagError, ConfigError
from sdfc_controller.tools import check_number, declare_number, message_class

RATE_RANGE = (0.0, 1000.0)


class BagPlayerNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("bag_player", **node_kwargs)
        self.declare_parameter("path", "", ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description="Bag to play (directory, or a .mcap / .db3 file)."))
        self.rate = declare_number(self, "rate", 1.0,
                                   "Playback speed as a factor of recorded time (0 = as fast as possible).",
                                   *RATE_RANGE)
        self.declare_parameter("clock", True, ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL, read_only=True,
            description="Publish /clock (the bag's own, or one per timestamp if it has none)."))
        self.wait_s = declare_number(self, "wait_for_subscribers_s", 0.0,
                                     "Before playing, wait up to this long [s] until every topic has a subscriber.",
                                     0.0, 600.0, read_only=True)
        self.linger_s = declare_number(self, "linger_s", 1.0,
                                       "Stay up this long [s] after the last message so reliable delivery completes.",
                                       0.0, 600.0, read_only=True)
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
        while rclpy.ok() and time.monotonic() < deadline:
            missing = [t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0]
            if not missing:
                return
            time.sleep(0.05)
        if timeout > 0:
            missing = [t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0]
            if missing:
                self.get_logger().info(f"no subscriber after {timeout} s on {missing}; playing anyway")

    def publish(self, topic: str, _msgtype: str, raw: bytes) -> None:
        try:
            self.publishers_by_topic[topic].publish(raw)
        except Exception:  # noqa: BLE001 - a publish racing a Ctrl-C shutdown is not an error
            if rclpy.ok():
                raise

    def run(self) -> int:
        self.wait_for_subscribers()
        stop = lambda: not rclpy.ok()  # noqa: E731

        def sleep(dt: float) -> None:  # in slices, so a shutdown is noticed during long gaps
            end = time.monotonic() + dt
            while not stop() and (left := end - time.monotonic()) > 0:
                time.sleep(min(left, 0.05))

        n = bags.play(self.path, self.publish, rate=lambda: self.rate, clock=self.clock, raw=True,
                      should_stop=stop, sleep=sleep)
        if rclpy.ok():
            self.get_logger().info(f"played {n} messages from {self.path}")
        else:
            print(f"bag_player: stopped after {n} messages from {self.path}", flush=True)
        sleep(self.linger_s)
        return n


def main(args=None) -> int:
    rclpy.init(args=args)
    node = None
    executor = SingleThreadedExecutor()
    spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
    try:
        node = BagPlayerNode()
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
