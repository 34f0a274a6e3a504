"""The Python heap of a 1 kHz tick thread: start-up objects out of the cyclic collector's way.

A full (generation 2) collection of CPython's cyclic garbage collector walks every tracked object
while holding the GIL: in a process that has imported rclpy, numpy and MuJoCo and built the arm
(about 60 000 objects), one took 39 ms on this machine, and a Python tick thread waits for it.
Such collections come while objects are still being created, i.e. in the first seconds after
start-up, when the other nodes of the graph start too. :func:`freeze_startup_objects`, called once
before the first real-time tick, collects once and moves every object that survived into the
permanent generation (``gc.freeze``), so that later collections only walk objects made since
(the tick loop's short-lived ones). Nothing is leaked: frozen objects are the process's start-up
state, which lives until exit anyway. ROS-free.
"""
from __future__ import annotations

import gc
import time


def freeze_startup_objects() -> str:
    """Collect once, then freeze the survivors; returns a line for the start-up log (count, ms)."""
    t0 = time.perf_counter()
    gc.collect()
    gc.freeze()
    ms = (time.perf_counter() - t0) * 1e3
    return f"gc: {gc.get_freeze_count()} start-up objects frozen (collected in {ms:.0f} ms, before tick 0)"
