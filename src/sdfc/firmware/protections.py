"""Protections: command watchdog and over-current monitor (counters, one update per tick).

The Hall fault is counted by :class:`sdfc.firmware.hall.HallDecoder`; the stale M_k/G_k check
is an age counter in :class:`sdfc.firmware.joint_firmware.JointFirmware`.
"""
from __future__ import annotations


class CommandWatchdog:
    """Fires when no fresh setpoint arrived for ``timeout_ticks`` consecutive ticks.

    ``missing`` counts the consecutive ticks without a fresh setpoint; ``fired`` stays True
    until the next fresh one; ``events`` counts how often it fired.
    """

    __slots__ = ("timeout_ticks", "missing", "fired", "events")

    def __init__(self, timeout_ticks: int):
        self.timeout_ticks = timeout_ticks
        self.missing = 0
        self.fired = False
        self.events = 0

    def update(self, fresh: bool) -> bool:
        """One tick; returns True on the tick it fires (the caller then captures the hold position)."""
        if fresh:
            self.missing = 0
            self.fired = False
            return False
        self.missing += 1
        if not self.fired and self.missing >= self.timeout_ticks:
            self.fired = True
            self.events += 1
            return True
        return False


class OvercurrentMonitor:
    """Trips when the measured current magnitude exceeds ``limit_a`` for ``ticks`` ticks in a row."""

    __slots__ = ("limit_a", "ticks", "over")

    def __init__(self, limit_a: float, ticks: int):
        self.limit_a = limit_a
        self.ticks = ticks
        self.over = 0

    def reset(self) -> None:
        self.over = 0

    def update(self, current_abs_a: float) -> bool:
        """One tick; returns True when the over-current condition has lasted ``ticks`` ticks."""
        if current_abs_a > self.limit_a:
            self.over += 1
        else:
            self.over = 0
        return self.over >= self.ticks
