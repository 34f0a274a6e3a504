"""Test-session set-up shared by every test folder.

Each pytest process gets its own ROS_DOMAIN_ID (so parallel runs do not hear each other) and
discovery stays on loopback. Child processes that tests start inherit both.

Also here, for every package's tests: the real ROS packages in place of the folders pytest's
importlib mode would register under their names, and the ``rig`` fixture (a private rclpy
context with a probe node and spin helpers).
"""
import importlib
import os
import pathlib
import sys
import time

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# always overridden: env.sh exports a default domain that every shell would otherwise share
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = pathlib.Path(__file__).resolve().parent
ROS_PACKAGES = ("sdfc_sim", "sdfc_driver", "sdfc_controller")


def _import_real_packages() -> None:
    """With --import-mode=importlib pytest names a test module after its path
    (``sdfc_sim.test.test_x``) and registers any missing parent as an empty namespace module, so
    the folder sdfc_sim/ would hide the Python package sdfc_sim/sdfc_sim. This conftest is
    loaded before any package's tests: import the real packages first (from PYTHONPATH, i.e.
    the colcon build, else from the source tree) and pytest only adds ``<pkg>.test`` beneath them."""
    for name in ROS_PACKAGES:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            mod = None
        if mod is None or getattr(mod, "__file__", None) is None:   # missing, or the folder itself
            sys.modules.pop(name, None)
            sys.path.append(str(ROOT / name))
            importlib.import_module(name)


_import_real_packages()


class Rig:
    """A private rclpy context, one executor, a probe node; spin helpers with timeouts [s]."""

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
            self.executor.spin_once(timeout_sec=0.005)

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)

    def call(self, client, request, timeout=10.0):
        """A service call through ``client``, spun until its reply comes."""
        self.spin_until(lambda: client.service_is_ready(), timeout, f"service {client.srv_name}")
        fut = client.call_async(request)
        self.spin_until(fut.done, timeout, f"reply of {client.srv_name}")
        return fut.result()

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
