"""The bus: layouts of the per-tick arrays exchanged on the ROS graph (docs/INTERFACES.md).

ROS-free: these functions pack to / unpack from plain lists of floats; nodes copy them into
``std_msgs/Float64MultiArray.data`` and label ``layout`` with :func:`layout_dims`. Integers
(tick numbers, Hall codes, joint indices, M_k, G_k, status bits) travel as exactly
representable doubles. Every array starts with the tick number it belongs to.

Mirrors the paper's chain (section 5.3, Figure 14): one SPI frame from the robot controller
to the first driver board, relayed over RS485, carries every joint's data for one 1 ms tick.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import Sequence

from sdfc.errors import FrameError

N_JOINTS = 7
TICK_S = 0.001

# field names per joint record, one tuple per array kind; "label" names the array in layouts
SENSOR_FIELDS = ("hall_code", "current_a")
DUTY_FIELDS = ("joint_index", "duty")
SETPOINT_FIELDS = ("q_d_rad", "qd_d_rad_s", "qdd_d_rad_s2")
DRIVER_STATE_FIELDS = ("joint_index", "q_hall_rad", "qd_filtered_rad_s", "i_servo_a", "i_sdfc_a",
                       "i_total_a", "i_measured_a", "duty", "status")
TRUTH_FIELDS = ("q_rad", "qd_rad_s", "i_motor_a", "tau_motor_joint_nm")
FEEDFORWARD_FIELDS = ("joint_index", "i_ff_a")

TOPIC_SENSOR_FRAMES = "/sdfc/bus/sensor_frames"
TOPIC_DUTY = "/sdfc/bus/duty"
TOPIC_SETPOINTS = "/sdfc/bus/setpoints"
TOPIC_DYNAMICS = "/sdfc/bus/dynamics"
TOPIC_DRIVER_STATE = "/sdfc/bus/driver_state"
TOPIC_GROUND_TRUTH = "/sdfc/sim/ground_truth"
TOPIC_FEEDFORWARD = "/sdfc/bus/current_feedforward"   # optional: model_feedforward_node -> drivers

KINEMATICS_PERIOD_TICKS = 20  # section 3.3: M_k, G_k every 20 ms


def driver_node_name(args) -> str:
    """The name a driver node gives itself from its ROS arguments: sdfc_driver_<joint> for
    ``joint:=J2`` (sdfc_driver_j2), sdfc_driver_bus for ``joints:=[...]``, else sdfc_driver
    (``-r __node:=NAME`` overrides it). driver_node's main and ``sdfc bringup --compose`` use it."""
    joint, joints = None, False
    for a in args:
        if a.startswith("joint:="):
            joint = a.split(":=", 1)[1].strip().lower()
        elif a.startswith("joints:="):
            joints = True
    if joints:
        return "sdfc_driver_bus"
    return f"sdfc_driver_{joint}" if joint else "sdfc_driver"


def layout_dims(kind: str, n_records: int) -> list[tuple[str, int, int]]:
    """(label, size, stride) triples for MultiArrayLayout.dim; data_offset is 1 (the tick)."""
    fields = {"sensor_frames": SENSOR_FIELDS, "duty": DUTY_FIELDS, "setpoints": SETPOINT_FIELDS,
              "driver_state": DRIVER_STATE_FIELDS, "ground_truth": TRUTH_FIELDS,
              "feedforward": FEEDFORWARD_FIELDS}
    if kind == "dynamics":
        return [("M_k,G_k,q", 3, 3 * N_JOINTS), ("joint", N_JOINTS, 1)]
    f = fields[kind]
    return [("joint", n_records, n_records * len(f)), ("field:" + ",".join(f), len(f), len(f))]


def _records(data: Sequence[float], width: int, what: str) -> tuple[int, list[Sequence[float]]]:
    if len(data) < 1 or (len(data) - 1) % width:
        raise FrameError(f"{what}: length {len(data)} is not 1 + n*{width}")
    tick = data[0]
    if tick != int(tick) or tick < 0:
        raise FrameError(f"{what}: tick {tick!r} is not a non-negative integer")
    return int(tick), [data[1 + i * width:1 + (i + 1) * width] for i in range((len(data) - 1) // width)]


# --- sensor frames: sim -> drivers -------------------------------------------------------------
def pack_sensor_frames(tick: int, hall_codes: Sequence[int], currents_a: Sequence[float]) -> list[float]:
    out = [float(tick)]
    for h, i in zip(hall_codes, currents_a, strict=True):
        out += (float(h), float(i))
    return out


def unpack_sensor_frames(data) -> tuple[int, list[int], list[float]]:
    tick, recs = _records(data, 2, "sensor_frames")
    if len(recs) != N_JOINTS:
        raise FrameError(f"sensor_frames: {len(recs)} joints, expected {N_JOINTS}")
    return tick, [int(r[0]) for r in recs], [float(r[1]) for r in recs]


# --- duty: drivers -> sim -------------------------------------------------------------------------
def pack_duty(tick: int, joint_indices: Sequence[int], duties: Sequence[float]) -> list[float]:
    out = [float(tick)]
    for j, d in zip(joint_indices, duties, strict=True):
        out += (float(j), float(d))
    return out


def unpack_duty(data) -> tuple[int, dict[int, float]]:
    tick, recs = _records(data, 2, "duty")
    out = {}
    for r in recs:
        j = int(r[0])
        if not 0 <= j < N_JOINTS or r[0] != j:
            raise FrameError(f"duty: joint index {r[0]!r} out of range")
        out[j] = float(r[1])
    return tick, out


# --- setpoints: trajectory -> drivers --------------------------------------------------------------
def pack_setpoints(tick: int, q_d, qd_d, qdd_d) -> list[float]:
    out = [float(tick)]
    for a, b, c in zip(q_d, qd_d, qdd_d, strict=True):
        out += (float(a), float(b), float(c))
    return out


def unpack_setpoints(data) -> tuple[int, list[float], list[float], list[float]]:
    tick, recs = _records(data, 3, "setpoints")
    if len(recs) != N_JOINTS:
        raise FrameError(f"setpoints: {len(recs)} joints, expected {N_JOINTS}")
    return tick, [r[0] for r in recs], [r[1] for r in recs], [r[2] for r in recs]


# --- dynamics: kinematics -> drivers ------------------------------------------------------------
def pack_dynamics(tick: int, M_k: Sequence[int], G_k: Sequence[int], q: Sequence[float]) -> list[float]:
    return [float(tick)] + [float(v) for v in M_k] + [float(v) for v in G_k] + [float(v) for v in q]


def unpack_dynamics(data) -> tuple[int, list[int], list[int], list[float]]:
    if len(data) != 1 + 3 * N_JOINTS:
        raise FrameError(f"dynamics: length {len(data)}, expected {1 + 3 * N_JOINTS}")
    tick, _ = _records(data[:1], 1, "dynamics")
    n = N_JOINTS
    return tick, [int(v) for v in data[1:1 + n]], [int(v) for v in data[1 + n:1 + 2 * n]], list(data[1 + 2 * n:])


# --- current feedforward: model_feedforward_node -> drivers (optional, compensator "model") ------
def pack_feedforward(tick: int, joint_indices: Sequence[int], currents_a: Sequence[float]) -> list[float]:
    """``[tick, (joint_index, i_ff_a) x n]``: motor current [A] each joint's firmware adds in
    place of the SDFC at tick ``tick`` (JointFirmware.tick(..., i_ff_a=...))."""
    out = [float(tick)]
    for j, i in zip(joint_indices, currents_a, strict=True):
        out += (float(j), float(i))
    return out


def unpack_feedforward(data) -> tuple[int, dict[int, float]]:
    """(tick, {joint_index: i_ff_a [A]}); a joint index out of range or a non-finite current is
    a FrameError (a driver must never add a NaN to its current command)."""
    tick, recs = _records(data, 2, "feedforward")
    out = {}
    for r in recs:
        j = int(r[0])
        if not 0 <= j < N_JOINTS or r[0] != j:
            raise FrameError(f"feedforward: joint index {r[0]!r} out of range")
        i = float(r[1])
        if not math.isfinite(i):
            raise FrameError(f"feedforward: current {i!r} A for joint index {j} is not finite")
        out[j] = i
    return tick, out


# --- driver state: drivers -> joint_state / recorders --------------------------------------------
@dataclass(frozen=True)
class DriverState:
    joint_index: int
    q_hall_rad: float
    qd_filtered_rad_s: float
    i_servo_a: float
    i_sdfc_a: float
    i_total_a: float
    i_measured_a: float
    duty: float
    status: int


def pack_driver_state(tick: int, states: Sequence[DriverState]) -> list[float]:
    out = [float(tick)]
    for s in states:
        out += (float(s.joint_index), s.q_hall_rad, s.qd_filtered_rad_s, s.i_servo_a, s.i_sdfc_a,
                s.i_total_a, s.i_measured_a, s.duty, float(s.status))
    return out


def unpack_driver_state(data) -> tuple[int, list[DriverState]]:
    tick, recs = _records(data, len(DRIVER_STATE_FIELDS), "driver_state")
    return tick, [DriverState(int(r[0]), *[float(v) for v in r[1:8]], int(r[8])) for r in recs]


# --- ground truth: sim -> evaluation only ---------------------------------------------------------
def pack_ground_truth(tick: int, q, qd, i_motor, tau) -> list[float]:
    out = [float(tick)]
    for a, b, c, d in zip(q, qd, i_motor, tau, strict=True):
        out += (float(a), float(b), float(c), float(d))
    return out


def unpack_ground_truth(data):
    tick, recs = _records(data, 4, "ground_truth")
    return tick, [r[0] for r in recs], [r[1] for r in recs], [r[2] for r in recs], [r[3] for r in recs]


# --- batches: many ticks' rows in one message (telemetry at controller rates) -------------------
def pack_batch(rows: Sequence[Sequence[float]]) -> list[float]:
    """``[n_rows, row_width, row_1..., row_n...]``: rows of equal width (each one of the per-tick
    arrays above, starting with its tick), so that a 1 kHz stream crosses DDS at 1 kHz / n."""
    n = len(rows)
    width = len(rows[0]) if n else 0
    out = [float(n), float(width)]
    for r in rows:
        if len(r) != width:
            raise FrameError(f"batch: rows of width {len(r)} and {width}")
        out += r
    return out


def pack_batch_block(block) -> "array.array":
    """:func:`pack_batch` of the rows of a 2-D float64 array (the same doubles, bit for bit) as an
    ``array.array('d')``: one copy, and a ``Float64MultiArray.data`` setter takes it without
    checking each element (a list of 2 000 floats costs it ~60 us on this machine)."""
    n, width = block.shape if len(block) else (0, 0)
    out = array.array("d", (float(n), float(width)))
    if n:
        out.frombytes(block.astype("<f8", copy=False).tobytes())
    return out


class SimTelemetryBatch:
    """The sim's telemetry batch built in place: per tick one row of :func:`pack_sensor_frames`
    followed by :func:`pack_ground_truth` without its tick (43 doubles for 7 joints), ``n_rows``
    rows a message, as :func:`pack_batch` lays them out (the same values, bit for bit).

    For the sim's 1 kHz tick thread: :meth:`add` writes a row into a preallocated buffer (seven
    strided stores, no per-tick lists), :meth:`take` returns the message's data as an
    ``array.array('d')`` (one copy; a ``Float64MultiArray.data`` setter takes it without checking
    each element, which a list of 2 000 floats costs ~60 us on this machine)."""

    WIDTH = 1 + 2 * N_JOINTS + 4 * N_JOINTS

    def __init__(self, n_rows: int):
        import numpy as np

        if isinstance(n_rows, bool) or not isinstance(n_rows, int) or n_rows < 1:
            raise FrameError(f"telemetry batch: n_rows {n_rows!r} must be an integer >= 1")
        self.n_rows = n_rows
        self._buf = np.zeros((n_rows, self.WIDTH))
        self.count = 0

    def add(self, tick: int, hall_codes, currents_a, q, qd, i_motor, tau) -> bool:
        """Append tick ``tick``'s row; True when the batch is full (take it)."""
        if self.count >= self.n_rows:
            raise FrameError(f"telemetry batch: full ({self.n_rows} rows): take() it first")
        r = self._buf[self.count]
        r[0] = tick
        r[1:15:2] = hall_codes
        r[2:15:2] = currents_a
        r[15::4] = q
        r[16::4] = qd
        r[17::4] = i_motor
        r[18::4] = tau
        self.count += 1
        return self.count >= self.n_rows

    def take(self) -> "array.array | None":
        """The rows so far as :func:`pack_batch`'s data (None when empty); the batch starts over."""
        n = self.count
        if not n:
            return None
        self.count = 0
        return pack_batch_block(self._buf[:n])

    def clear(self) -> None:
        self.count = 0


def unpack_batch(data) -> list[list[float]]:
    """The rows of :func:`pack_batch`; FrameError on a malformed array."""
    if len(data) < 2:
        raise FrameError(f"batch: length {len(data)} < 2")
    n, width = data[0], data[1]
    if n != int(n) or width != int(width) or n < 0 or width < 1 and n:
        raise FrameError(f"batch: header {n!r}, {width!r} is not (n_rows, row_width)")
    n, width = int(n), int(width)
    if len(data) != 2 + n * width:
        raise FrameError(f"batch: length {len(data)}, expected 2 + {n} x {width}")
    return [list(data[2 + i * width:2 + (i + 1) * width]) for i in range(n)]
