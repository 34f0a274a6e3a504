"""ROS test rig for sdfc_controller's nodes: one rclpy context per test, a probe node, spin helpers."""
import pathlib
import sys
import time

import pytest

PKG_DIR = pathlib.Path(__file__).resolve().parents[1]


def _import_real_package():
    """pytest's importlib mode registers this folder (sdfc_controller/) as a namespace package
    named ``sdfc_controller`` (from the test's path), which hides the Python package
    sdfc_controller/sdfc_controller. Put the real package in its place (found on PYTHONPATH,
    else from the source tree); the test modules stay registered under it."""
    import importlib

    mod = sys.modules.get("sdfc_controller")
    if mod is not None and getattr(mod, "__file__", None):
        return
    sys.modules.pop("sdfc_controller", None)
    if str(PKG_DIR) not in sys.path:
        sys.path.append(str(PKG_DIR))
    real = importlib.import_module("sdfc_controller")
    if "sdfc_controller.test" in sys.modules:
        real.test = sys.modules["sdfc_controller.test"]


_import_real_package()


class Rig:
    """Spins the node under test and a probe node in one executor of a private context."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self.probe = self.add(rclpy.create_node("probe", context=self.context))

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, cond, timeout=10.0, what="condition"):
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_matched(self, *endpoints, timeout=10.0):
        """Publishers until they have a subscriber, subscriptions until they have a publisher."""
        def ok():
            for e in endpoints:
                n = e.get_subscription_count() if hasattr(e, "get_subscription_count") else e.get_publisher_count()
                if n < 1:
                    return False
            return True
        self.spin_until(ok, timeout, "discovery")

    def close(self):
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        self.rclpy.shutdown(context=self.context)


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()
