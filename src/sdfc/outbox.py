"""Outbox: what a 1 kHz tick thread hands to DDS, drained by a plain thread, not the executor.

The nodes' tick threads (sim_node's plant loop, driver_node's firmware loop) must not publish:
a publish holds the GIL for tens of microseconds and may block. They queue ``(kind, payload)``
items and call :meth:`Outbox.trigger`. Draining them through an rclpy guard condition cost a
wake-up of the SingleThreadedExecutor per trigger, and each wake-up rebuilds its wait set in
Python (~0.1 ms with the GIL held, measured with py-spy on the real-time graph): at 100-200
triggers a second that was the largest GIL load the tick thread competed with. A plain thread
blocked on an Event wakes for the cost of the publish alone; the executor then wakes only for
what the node subscribes and its timers. rclpy publishers and loggers may be used from any thread.
ROS-free: the drain function is the node's.
"""
from __future__ import annotations

import threading
from typing import Callable


class Outbox:
    """Runs ``drain()`` in its own daemon thread every time :meth:`trigger` is called (several
    triggers before it runs coalesce into one drain), and once more on :meth:`stop`."""

    def __init__(self, drain: Callable[[], None], name: str = "outbox",
                 on_error: Callable[[BaseException], None] | None = None):
        self._drain = drain
        self._on_error = on_error
        self._event = threading.Event()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def native_id(self) -> int | None:
        """The drain thread's OS thread id (e.g. for its scheduling policy)."""
        return self._thread.native_id

    def trigger(self) -> None:
        """(any thread) Ask for a drain soon; cheap: one Event.set()."""
        self._event.set()

    def _run(self) -> None:
        while True:
            self._event.wait()
            self._event.clear()
            stopping = self._stopping
            try:
                self._drain()
            except Exception as exc:  # noqa: BLE001 - report, keep draining (a failed publish at shutdown)
                if self._on_error is not None and not stopping:
                    self._on_error(exc)
            if stopping:
                return

    def stop(self, timeout_s: float = 2.0) -> None:
        """Drain what is queued, then end the thread (waits up to ``timeout_s`` [s])."""
        if not self._thread.is_alive():
            return
        self._stopping = True
        self._event.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)
