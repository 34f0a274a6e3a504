"""Test rig for sdfc_sim: a private rclpy context with a probe node, and the real package on the path."""
import importlib
import pathlib
import sys
import time

import pytest

PKG_DIR = pathlib.Path(__file__).resolve().parents[1]


def _use_real_package():
    """With --import-mode=importlib pytest registers this folder (sdfc_sim/) as a namespace package
    ``sdfc_sim``, hiding the Python package sdfc_sim/sdfc_sim; put the real one in its place."""
    mod = sys.modules.get("sdfc_sim")
    if mod is not None and getattr(mod, "__file__", None):
        return
    sys.modules.pop("sdfc_sim", None)
    if str(PKG_DIR) not in sys.path:
        sys.path.append(str(PKG_DIR))
    real = importlib.import_module("sdfc_sim")
    if "sdfc_sim.test" in sys.modules:
        real.test = sys.modules["sdfc_sim.test"]


_use_real_package()


class Rig:
    """A private context, one executor, a probe node; spin helpers with timeouts."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self.probe = self.add(rclpy.create_node("sim_probe", context=self.context))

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
        self.spin_until(lambda: client.service_is_ready(), timeout, f"service {client.srv_name}")
        fut = client.call_async(request)
        self.spin_until(fut.done, timeout, f"reply of {client.srv_name}")
        return fut.result()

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
