"""RunLog: what one run recorded, tick by tick, in the bus layouts of sdfc.bus.

The same RunLog comes from an in-process run (the harness appends the arrays it passes between
the parts), from a live ROS graph (a recorder subscribes to the bus topics) and from a bag
(sdfc.bags reads the topics back), so metrics computed from it are the same in all three.

Streams (each a 2-D float64 array, one row per recorded tick, column 0 the tick number):
  sensor_frames  [tick, (hall_code, current_a) x 7]
  setpoints      [tick, (q_d, qd_d, qdd_d) x 7]
  driver_state   [tick, (joint_index, q_hall, qd_filt, i_servo, i_sdfc, i_total, i_meas, duty, status) x 7]
  ground_truth   [tick, (q, qd, i_motor, tau_motor_joint) x 7]      (evaluation only)
  dynamics       [tick, M_k x 7, G_k x 7, q x 7]                    (every 20 ticks)
events: list of dicts (JSON-able), e.g. {"tick": 1200, "kind": "segment", "joint": "J2", ...},
which experiments write to mark the intervals their metrics use.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from sdfc import bus

STREAMS = ("sensor_frames", "setpoints", "driver_state", "ground_truth", "dynamics")
TOPIC_OF = {
    "sensor_frames": bus.TOPIC_SENSOR_FRAMES,
    "setpoints": bus.TOPIC_SETPOINTS,
    "driver_state": bus.TOPIC_DRIVER_STATE,
    "ground_truth": bus.TOPIC_GROUND_TRUTH,
    "dynamics": bus.TOPIC_DYNAMICS,
}
TOPIC_EVENTS = "/sdfc/experiment/events"
STRIDE = {"sensor_frames": 2, "setpoints": 3, "driver_state": len(bus.DRIVER_STATE_FIELDS), "ground_truth": 4}
DRIVER_COL = {name: i for i, name in enumerate(bus.DRIVER_STATE_FIELDS)}


class _Growable:
    """Row-appendable float64 matrix (amortised doubling; no per-row list of arrays)."""

    def __init__(self, width: int, capacity: int = 4096):
        self.width = width
        self.buf = np.empty((capacity, width))
        self.n = 0

    def append(self, row) -> None:
        if self.n == self.buf.shape[0]:
            self.buf = np.concatenate([self.buf, np.empty_like(self.buf)])
        self.buf[self.n, :] = row
        self.n += 1

    def extend(self, rows: np.ndarray) -> None:
        """Append an (n, width) block of rows."""
        n = rows.shape[0]
        while self.n + n > self.buf.shape[0]:
            self.buf = np.concatenate([self.buf, np.empty_like(self.buf)])
        self.buf[self.n:self.n + n, :] = rows
        self.n += n

    def array(self) -> np.ndarray:
        return self.buf[: self.n]


@dataclass
class RunLog:
    meta: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    _streams: dict = field(default_factory=dict)

    def append(self, stream: str, row) -> None:
        """Append one bus array (a list of floats starting with its tick) to a stream."""
        g = self._streams.get(stream)
        if g is None:
            g = self._streams[stream] = _Growable(len(row))
        if len(row) != g.width:
            raise ValueError(f"{stream}: row of {len(row)} values, stream has {g.width}")
        g.append(row)

    def extend(self, stream: str, rows: np.ndarray) -> None:
        """Append an (n, width) block of bus arrays (rows in tick order) to a stream."""
        if rows.ndim != 2:
            raise ValueError(f"{stream}: a block must be 2-D, got shape {rows.shape}")
        g = self._streams.get(stream)
        if g is None:
            g = self._streams[stream] = _Growable(rows.shape[1])
        if rows.shape[1] != g.width:
            raise ValueError(f"{stream}: rows of {rows.shape[1]} values, stream has {g.width}")
        g.extend(rows)

    def event(self, tick: int, kind: str, **data) -> None:
        self.events.append({"tick": int(tick), "kind": kind, **data})

    def array(self, stream: str) -> np.ndarray:
        """The stream as an (n, width) array; empty (0, 0) if nothing was recorded."""
        g = self._streams.get(stream)
        return g.array() if g is not None else np.empty((0, 0))

    def ticks(self, stream: str) -> np.ndarray:
        a = self.array(stream)
        return a[:, 0].astype(np.int64) if a.size else np.empty(0, dtype=np.int64)

    def column(self, stream: str, joint: int, field_index: int) -> np.ndarray:
        """Per-joint field of a record stream (not 'dynamics')."""
        a = self.array(stream)
        return a[:, 1 + joint * STRIDE[stream] + field_index]

    # convenient named views -----------------------------------------------------------------
    def truth_q(self, j: int) -> np.ndarray:
        return self.column("ground_truth", j, 0)

    def truth_qd(self, j: int) -> np.ndarray:
        return self.column("ground_truth", j, 1)

    def driver(self, j: int, name: str) -> np.ndarray:
        return self.column("driver_state", j, DRIVER_COL[name])

    def setpoint(self, j: int, which: int = 0) -> np.ndarray:
        return self.column("setpoints", j, which)

    def events_json(self) -> str:
        return json.dumps(self.events)
