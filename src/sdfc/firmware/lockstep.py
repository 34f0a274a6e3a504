"""When a driver may run tick k: the lock-step rule of docs/INTERFACES.md, ROS-free.

Tick k runs once the driver has ``sensor_frames(k)``, ``setpoints(k)``, when
``(k-1) % 20 == 0`` and k >= 1, ``dynamics(k-1)`` (computed by the kinematics at tick k-1,
applied at tick k), and, with an external current feedforward (``feedforward=True``, the
``model`` compensator), ``feedforward(k)``. Switches for a free-running (real-time) graph:
``wait_for_dynamics=False`` uses the newest dynamics that arrived; ``wait_for_setpoints=False``
runs on the sensor frame alone (the firmware then extrapolates / its watchdog counts);
``wait_for_feedforward=False`` runs without ``feedforward(k)``: the newest feedforward of an
earlier tick is held for up to ``feedforward_hold_ticks`` ticks (counted in
:attr:`feedforward_held`), after that the tick gets none (the driver applies 0 A; counted in
:attr:`feedforward_missing`).

``add_setpoints(k, None)`` says setpoints(k) came but were unusable (the driver rejected them):
tick k does not wait for them and runs without (the firmware holds its last setpoint).

Messages for ticks already run are dropped and counted (re-published ticks); a sensor frame
for tick 0 after later ticks means the simulator was reset: the gate starts over and says so
(:attr:`restarted`), so the driver re-homes.
"""
from __future__ import annotations

from typing import Any


class TickGate:
    """Buffers bus messages by tick and releases complete ticks in order."""

    def __init__(self, wait_for_dynamics: bool = True, wait_for_setpoints: bool = True, period_ticks: int = 20,
                 max_pending: int = 1000, feedforward: bool = False, wait_for_feedforward: bool = True,
                 feedforward_hold_ticks: int = 10):
        self.wait_for_dynamics = wait_for_dynamics
        self.wait_for_setpoints = wait_for_setpoints
        self.period = period_ticks
        self.max_pending = max_pending
        self.feedforward = feedforward
        self.wait_for_feedforward = wait_for_feedforward
        self.feedforward_hold_ticks = feedforward_hold_ticks
        self.duplicates = 0
        self.restarts = 0
        self.feedforward_held = 0      # ticks run on an older tick's feedforward (free-running only)
        self.feedforward_missing = 0   # ticks run without any (free-running only): 0 A
        self.reset()

    def reset(self) -> None:
        self.last_done = -1
        self._sensors: dict[int, Any] = {}
        self._setpoints: dict[int, Any] = {}
        self._dynamics: dict[int, Any] = {}
        self._feedforward: dict[int, Any] = {}
        self._ff_last: tuple[int, Any] | None = None   # newest feedforward released: (tick, payload)
        self._dyn_applied = -1
        self.restarted = False

    def _add(self, store: dict, tick: int, payload) -> None:
        if tick <= self.last_done or tick in store:
            self.duplicates += 1
            return
        store[tick] = payload
        if len(store) > self.max_pending:  # a stream that never completes: keep memory bounded
            del store[min(store)]

    def add_sensor(self, tick: int, payload) -> None:
        if tick == 0 and self.last_done > 0:
            self.reset()
            self.restarts += 1
            self.restarted = True
        self._add(self._sensors, tick, payload)

    def add_setpoints(self, tick: int, payload) -> None:
        self._add(self._setpoints, tick, payload)

    def add_dynamics(self, tick: int, payload) -> None:
        if tick <= self._dyn_applied or tick in self._dynamics:
            self.duplicates += 1
            return
        self._dynamics[tick] = payload

    def add_feedforward(self, tick: int, payload) -> None:
        self._add(self._feedforward, tick, payload)

    def _needs_dynamics(self, k: int) -> bool:
        return self.wait_for_dynamics and k >= 1 and (k - 1) % self.period == 0

    def _take_feedforward(self, k: int):
        """The feedforward payload for tick k (see the module docstring), or None."""
        store = self._feedforward
        ff = store.pop(k, None)
        older = [t for t in store if t < k]
        if older:
            t = max(older)
            if self._ff_last is None or t > self._ff_last[0]:
                self._ff_last = (t, store[t])
            for t2 in older:
                del store[t2]
        if ff is not None:
            self._ff_last = (k, ff)
            return ff
        if self._ff_last is not None and k - self._ff_last[0] <= self.feedforward_hold_ticks:
            self.feedforward_held += 1
            return self._ff_last[1]
        self.feedforward_missing += 1
        return None

    def ready(self) -> list[tuple[int, Any, Any, Any, Any]]:
        """Complete ticks in order: (k, sensor payload, setpoints payload or None, dynamics payload
        or None, feedforward payload or None).

        The dynamics payload is the newest one of a tick < k not applied yet (in lock-step exactly
        dynamics(k-1) on the grid), else None (keep the last). The feedforward payload is None
        unless the gate was made with ``feedforward=True``; in lock-step it is feedforward(k).
        """
        out = []
        while self._sensors:
            k = min(self._sensors)
            if self.wait_for_setpoints and k not in self._setpoints:
                break
            sp = self._setpoints.get(k)
            if self._needs_dynamics(k) and (k - 1) not in self._dynamics:
                break
            if self.feedforward and self.wait_for_feedforward and k not in self._feedforward:
                break
            dyn = None
            older = [t for t in self._dynamics if t < k]
            if older:
                t = max(older)
                dyn = self._dynamics[t]
                self._dyn_applied = t
                for t2 in older:
                    del self._dynamics[t2]
            ff = self._take_feedforward(k) if self.feedforward else None
            sensor = self._sensors.pop(k)
            self._setpoints.pop(k, None)
            for t in [t for t in self._setpoints if t < k]:
                del self._setpoints[t]
            self.last_done = k
            out.append((k, sensor, sp, dyn, ff))
        return out
