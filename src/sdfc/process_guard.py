"""A bounded process exit: leave with the intended code when teardown hangs (ROS-free).

Destroying DDS entities can hang inside the middleware on a loaded machine (a known class of Fast
DDS destruction hangs, e.g. eProsima/Fast-DDS#235). A node whose state needs no saving should
then leave with its exit code and say so, instead of waiting for a supervisor's SIGKILL::

    with bounded_teardown(code):
        node.destroy_node()
        rclpy.try_shutdown()
"""
from __future__ import annotations

import contextlib
import os
import sys
import threading

GRACE_S = 4.0   # [s] a healthy rclpy teardown takes milliseconds


def _leave(code: int, grace_s: float) -> None:
    print(f"{os.path.basename(sys.argv[0])}: the middleware's shutdown did not finish within {grace_s:.0f} s; "
          f"exiting", file=sys.stderr, flush=True)
    os._exit(code)


@contextlib.contextmanager
def bounded_teardown(code: int, grace_s: float = GRACE_S):
    """Run the block; if it has not finished after ``grace_s`` [s], exit the process with ``code``."""
    timer = threading.Timer(grace_s, _leave, args=(code, grace_s))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def shutting_down(ok: "callable", wait_s: float = 0.5) -> bool:
    """True when ``ok()`` (e.g. ``rclpy.ok``) turns False within ``wait_s`` [s]: a RuntimeError that
    rclpy raised from a message take while a SIGINT/SIGTERM was shutting the context down is then
    the signalled exit, not a failure. (The take can fail a moment before the signal handler has
    finished the shutdown, so ``ok()`` alone, asked at once, may still say True.)"""
    import time

    end = time.monotonic() + wait_s
    while True:
        if not ok():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)
