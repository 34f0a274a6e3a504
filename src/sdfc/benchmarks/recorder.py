"""Benchmark: cost of the experiment recorder (sdfc.rosrun.BusRecorder) per recorded tick.

A ``--mode ros`` experiment's recorder takes the shared-memory wiring's telemetry batches (the
sim's, and each driver node's) and merges them into the RunLog. In real time it has to keep up
with the arm beside the graph on the same two cores. This times it on synthetic batches in the
layouts the nodes publish (``sdfc.bus.pack_batch``: the sim's 50-tick batches of
``[tick, (hall, current) x 7, (q, qd, i_motor, tau) x 7]``, and the drivers' 50-tick batches of
``[tick, (driver state, q_d, qd_d, qdd_d) x n]``, one node for the bus layout, seven interleaved
for per-joint), no DDS. Prints us per tick [µs of one core per 1 ms tick of the arm].
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from sdfc import bus
from sdfc.description import JOINTS

BATCH_TICKS = 50   # sim_node's and driver_node's telemetry_batch_ticks default


def _batch(rows: np.ndarray) -> np.ndarray:
    return np.concatenate(([float(rows.shape[0]), float(rows.shape[1])], rows.ravel()))


def messages(layout: str, ticks: int) -> list[tuple[str, np.ndarray]]:
    """(kind, flat batch) in arrival order: per 50 ticks the sim's batch, then the drivers'."""
    n = len(JOINTS)
    n_f = 1 + len(bus.SENSOR_FIELDS) * n
    width = len(bus.DRIVER_STATE_FIELDS) + len(bus.SETPOINT_FIELDS)
    nodes = [list(range(n))] if layout == "bus" else [[j] for j in range(n)]
    out = []
    for t0 in range(0, ticks, BATCH_TICKS):
        k = np.arange(t0, t0 + BATCH_TICKS, dtype=np.float64)
        sim = np.zeros((k.size, n_f + 4 * n))
        sim[:, 0] = k
        out.append(("sim", _batch(sim)))
        for joints in nodes:
            rows = np.zeros((k.size, 1 + width * len(joints)))
            rows[:, 0] = k
            for i, j in enumerate(joints):
                rows[:, 1 + i * width] = j
                rows[:, 2 + i * width:1 + (i + 1) * width] = 0.1
            out.append(("driver", _batch(rows)))
    return out


def us_per_tick(layout: str, ticks: int = 20_000) -> dict:
    """Median over 5 runs of the recorder's time per tick [us] for ``layout`` (bus | per-joint)."""
    from sdfc.rosrun import BusRecorder
    from sdfc.runlog import RunLog

    msgs = messages(layout, ticks)
    times = []
    for _ in range(5):
        rec = BusRecorder(RunLog())
        t0 = time.perf_counter()
        for kind, data in msgs:
            (rec.on_sim_telemetry if kind == "sim" else rec.on_driver_telemetry)(data)
        times.append(time.perf_counter() - t0)
        if rec.progress() != ticks - 1 or rec.gaps:
            raise RuntimeError(f"recorder ended at tick {rec.progress()} with gaps {rec.gaps[:3]}")
    times.sort()
    return {"layout": layout, "ticks": ticks, "us_per_tick": 1e6 * times[2] / ticks}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sdfc bench recorder", description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20_000, help="ticks recorded per run (default 20000)")
    args = ap.parse_args(argv)
    if args.ticks < BATCH_TICKS:
        ap.error(f"--ticks must be >= {BATCH_TICKS}")
    ticks = args.ticks - args.ticks % BATCH_TICKS
    for layout in ("bus", "per-joint"):
        r = us_per_tick(layout, ticks)
        print(f"recorder, {layout:9s}: {r['us_per_tick']:7.2f} us per tick ({r['ticks']} ticks, median of 5)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
