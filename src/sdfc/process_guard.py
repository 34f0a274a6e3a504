"""A bounded process exit, and no orphans (ROS-free).

:func:`bounded_teardown`: leave with the intended code when teardown hangs.

Destroying DDS entities can hang inside the middleware on a loaded machine (a known class of Fast
DDS destruction hangs, e.g. eProsima/Fast-DDS#235). A node whose state needs no saving should
then leave with its exit code and say so, instead of waiting for a supervisor's SIGKILL::

    with bounded_teardown(code):
        node.destroy_node()
        rclpy.try_shutdown()

:func:`die_with_supervisor`: a node that ``sdfc bringup``, an experiment or a test started (the
supervisor puts its pid in ``SDFC_SUPERVISOR_PID``) asks the kernel for SIGTERM when the supervisor
dies, so a supervisor killed by SIGKILL, by an unhandled SIGTERM or by a second Ctrl-C in its
clean-up leaves no nodes running (they had their own session: a terminal's Ctrl-C reaches only
the supervisor).
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading

GRACE_S = 4.0   # [s] a healthy rclpy teardown takes milliseconds
ENV_SUPERVISOR = "SDFC_SUPERVISOR_PID"
_PR_SET_PDEATHSIG = 1   # linux/prctl.h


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


def die_with_supervisor(env: dict | None = None) -> str:
    """Linux: SIGTERM to this process when the supervisor named by ``SDFC_SUPERVISOR_PID`` dies
    (prctl PR_SET_PDEATHSIG; the kernel sends it when the thread that started us exits, which is
    why the supervisor sets the variable only when its main thread starts the child). Returns
    what was done, for the start-up log; no variable, or another parent (the variable inherited by
    a grandchild), does nothing."""
    env = os.environ if env is None else env
    want = env.get(ENV_SUPERVISOR, "")
    if not want.isdigit():
        return "no supervisor"
    if not sys.platform.startswith("linux"):
        return "not on Linux: no parent-death signal"
    if os.getppid() != int(want):
        if os.getppid() == 1:              # the supervisor died before we got here
            os.kill(os.getpid(), signal.SIGTERM)
        return f"parent {os.getppid()} is not the supervisor {want}: no parent-death signal"
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return f"prctl(PR_SET_PDEATHSIG) failed: {os.strerror(ctypes.get_errno())}"
    if os.getppid() != int(want):          # it died between the check and prctl
        os.kill(os.getpid(), signal.SIGTERM)
    return "SIGTERM when the supervisor dies"
