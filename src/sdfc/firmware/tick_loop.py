"""The compiled driver tick loop's Python side: plans, output rows, and the choice of loop.

The driver node's 1 kHz loop over the wiring harness exists twice: in Python
(``driver_node._shm_loop``, the reference) and compiled (``_driver_loop.c``'s ``DriverLoop``, which
runs the harness protocol, the plan sampling and the compiled firmware of every owned joint with
the GIL released; its docstring says why). This module is what the node needs around the
compiled one, ROS-free:

* :func:`choose` decides which loop runs (parameter ``tick_loop``: auto | compiled | python);
* :class:`CompiledPlans`: the :class:`sdfc.plan.PlanBuffer` interface over the loop's own buffer
  (the loop samples the plans itself each tick, so they live in C);
* :func:`rows`: the loop's output rows (bytes of float64) as per-tick records with the driver
  states and setpoints, for the node's driver-state and telemetry messages.

Row layout (``DriverLoop.row_width`` = 6 + 11 n floats for n owned joints)::

    [tick, lateness_ns, flags, epoch, release_ns, work_ns, (q_hall_rad, qd_filtered_rad_s, i_servo_a, i_sdfc_a,
     i_total_a, i_measured_a, duty, status, q_d_rad, qd_d_rad_s, qdd_d_rad_s) x n]

``flags``: ROW_POST (publish this tick's driver state), ROW_HOMED (homed on this tick),
ROW_REALTIME (a real-time frame: lateness_ns is the wake-up against the tick's start, the
frames' release_ns; release_ns against the later of that start and the sim's stamp of the frame,
written last before its publication; and work_ns from the wake-up to the written answer; all
three 0 in lock-step).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

from sdfc import bus
from sdfc.errors import ConfigError
from sdfc.plan import trajectory_to_floats
from sdfc.trajectory import Trajectory

CHOICES = ("auto", "compiled", "python")


def choose(request: str, backend: str, wiring: str) -> tuple[str, str]:
    """(loop, reason): ``compiled`` or ``python`` for the parameter value ``request``.

    The compiled loop serves backend ``sim`` over wiring ``shm`` (the emulated FPGA next to the
    simulated motors); ``auto`` takes it when the extension builds and loads here, else the Python
    loop with the reason; ``compiled`` makes that an error.
    """
    if request not in CHOICES:
        raise ConfigError(f"tick_loop {request!r} is not one of {', '.join(CHOICES)}")
    if request == "python":
        return "python", "tick_loop python"
    if backend != "sim" or wiring != "shm":
        if request == "compiled":
            raise ConfigError(f"tick_loop compiled needs backend 'sim' and wiring 'shm' "
                              f"(backend {backend!r}, wiring {wiring!r})")
        return "python", f"backend {backend} / wiring {wiring}"
    from sdfc.firmware import kernel

    try:
        kernel.load()
    except kernel.KernelUnavailable as exc:
        if request == "compiled":
            raise ConfigError(f"tick_loop compiled: the compiled firmware is unavailable: {exc}") from None
        return "python", f"compiled firmware unavailable: {exc}"
    return "compiled", "compiled firmware and tick loop"


class CompiledPlans:
    """:class:`sdfc.plan.PlanBuffer`'s interface over a ``DriverLoop``'s plan buffer."""

    def __init__(self, loop, q_initial: Sequence[float]):
        self._loop = loop
        self.q_initial = tuple(float(x) for x in q_initial)
        loop.plan_reset(list(self.q_initial))

    def reset(self) -> None:
        self._loop.plan_reset(list(self.q_initial))

    def add(self, plan_id: int, traj: Trajectory) -> bool:
        return self._loop.plan_add(int(plan_id), trajectory_to_floats(traj))

    def sample_tick(self, k: int):
        return self._loop.plan_sample(int(k))

    @property
    def plans_received(self) -> int:
        return self._loop.counters()["plans_received"]

    @property
    def plans_late(self) -> int:
        return self._loop.counters()["plans_late"]

    @property
    def last_plan_id(self) -> int:
        return self._loop.counters()["last_plan_id"]


@dataclass(slots=True)
class Row:
    """One tick of the compiled loop's output."""

    tick: int
    lateness_ns: int
    flags: int
    epoch: int
    release_ns: int             # wake-up after the frame's publication [ns] (real time)
    work_ns: int                # wake-up to the written answer [ns] (real time)
    values: memoryview          # 11 floats per owned joint (module docstring)

    def status(self, i: int) -> int:
        return int(self.values[11 * i + 7])

    def driver_states(self, joint_indices: Sequence[int]) -> list[bus.DriverState]:
        v = self.values
        return [bus.DriverState(j, v[11 * i], v[11 * i + 1], v[11 * i + 2], v[11 * i + 3], v[11 * i + 4],
                                v[11 * i + 5], v[11 * i + 6], int(v[11 * i + 7]))
                for i, j in enumerate(joint_indices)]

    def driver_state_array(self, joint_indices: Sequence[int]) -> list[float]:
        """bus.pack_driver_state's layout."""
        v = self.values
        out = [float(self.tick)]
        for i, j in enumerate(joint_indices):
            out += (float(j), *v[11 * i:11 * i + 7], float(int(v[11 * i + 7])))
        return out

    def telemetry_row(self, joint_indices: Sequence[int]) -> list[float]:
        """driver_node._after_tick's telemetry row: [k, (j, q_hall .. status, q_d, qd_d, qdd_d) x n]."""
        v = self.values
        out = [float(self.tick)]
        for i, j in enumerate(joint_indices):
            out += (float(j), *v[11 * i:11 * i + 7], float(int(v[11 * i + 7])), *v[11 * i + 8:11 * i + 11])
        return out


def block(buf: bytes, width: int):
    """The rows of one ``DriverLoop.drain`` result as an (n, width) float64 array (a view, no copy)."""
    return np.frombuffer(buf, dtype=np.float64).reshape(-1, width)


def status_columns(a, n_joints: int):
    """The firmware status words of an (n, width) block, (n, n_joints) int64."""
    return a[:, ROW_FIXED + 7:ROW_FIXED + 11 * n_joints:11].astype("int64")


def telemetry_block(a, joint_indices: Sequence[int]):
    """:meth:`Row.telemetry_row` of every row of an (n, width) block, as an (n, 1 + 12 m) array
    (the same doubles: the loop writes each status word as an exact integer)."""
    m = len(joint_indices)
    out = np.empty((a.shape[0], 1 + 12 * m))
    out[:, 0] = a[:, 0]
    for i, j in enumerate(joint_indices):
        out[:, 1 + 12 * i] = j
        out[:, 2 + 12 * i:13 + 12 * i] = a[:, ROW_FIXED + 11 * i:ROW_FIXED + 11 * (i + 1)]
    return out


class TelemetryBatches:
    """Telemetry rows in blocks (numpy) cut into batches of ``n_rows`` rows, each returned packed
    (:func:`sdfc.bus.pack_batch_block`): the batches the Python loop sends, row for row."""

    def __init__(self, n_rows: int):
        self.n_rows = n_rows
        self._blocks: list = []
        self._count = 0

    def add(self, block) -> list:
        """Append a block of rows (None: nothing); the full batches it completes, packed."""
        if block is None or not len(block):
            return []
        self._blocks.append(block)
        self._count += len(block)
        out = []
        if self._count >= self.n_rows:
            rows = np.concatenate(self._blocks) if len(self._blocks) > 1 else self._blocks[0]
            n_full = len(rows) // self.n_rows * self.n_rows
            out = [bus.pack_batch_block(rows[b:b + self.n_rows]) for b in range(0, n_full, self.n_rows)]
            rest = rows[n_full:]
            self._blocks = [rest] if len(rest) else []
            self._count = len(rest)
        return out

    def flush(self):
        """The rows so far as one packed batch (None when there are none)."""
        if not self._count:
            return None
        rows = np.concatenate(self._blocks) if len(self._blocks) > 1 else self._blocks[0]
        self._blocks, self._count = [], 0
        return bus.pack_batch_block(rows)


def row_at(a, r: int) -> Row:
    """Row ``r`` of a :func:`block` as a :class:`Row` (as :func:`rows` gives it)."""
    v = memoryview(a[r]).cast("B").cast("d")
    return Row(int(v[0]), int(v[1]), int(v[2]), int(v[3]), int(v[4]), int(v[5]), v[ROW_FIXED:])


def rows(buf: bytes, width: int) -> Iterator[Row]:
    """The rows of one ``DriverLoop.drain`` result, oldest first."""
    v = memoryview(buf).cast("d")
    for r in range(len(v) // width):
        b = r * width
        yield Row(int(v[b]), int(v[b + 1]), int(v[b + 2]), int(v[b + 3]), int(v[b + 4]), int(v[b + 5]),
                  v[b + ROW_FIXED:b + width])


ROW_FIXED = 6   # the fixed floats before the joints' (the C module's ROW_FIXED; a test checks they agree)
# row flags (the C module's ROW_POST, ROW_HOMED, ROW_REALTIME; a test checks they agree)
ROW_POST, ROW_HOMED, ROW_REALTIME = 1, 2, 4
