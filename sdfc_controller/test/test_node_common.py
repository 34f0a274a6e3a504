"""node_common.run_node: a SIGINT ends a node at a callback boundary, with exit code 0 and a clean log."""
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

BUSY_NODE = """
import sys, time
from rclpy.node import Node
from sdfc_controller.node_common import run_node

class Busy(Node):
    def __init__(self):
        super().__init__("busy_node")
        self.calls = 0
        self.create_timer(0.001, self.work)

    def work(self):   # nearly all of the main thread's time is spent in here
        self.calls += 1
        if self.calls == 5:
            print("busy", flush=True)
        try:
            end = time.monotonic() + 0.05
            while time.monotonic() < end:
                pass
        except KeyboardInterrupt:
            print("KeyboardInterrupt inside a callback", flush=True)
            raise

sys.exit(run_node(Busy))
"""


@pytest.mark.parametrize("attempt", range(3))
def test_sigint_ends_a_busy_node_between_callbacks_not_inside_one(attempt):
    """CI, Dec 2026: the KeyboardInterrupt Python raised for rclpy's chained SIGINT landed inside
    ``rclpy.task.Future.__init__``; the half-built Task's ``__del__`` wrote a traceback into
    kinematics_node's log. Here the callback holds the main thread ~98 % of the time: an interrupt
    raised at any bytecode would land in it."""
    proc = subprocess.Popen([sys.executable, "-c", BUSY_NODE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "busy"
        time.sleep(0.2 + 0.013 * attempt)
        proc.send_signal(subprocess.signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert "KeyboardInterrupt inside a callback" not in out
    assert "Traceback" not in err, err
    assert proc.returncode == 0, err
