"""sdfc.rosrun.BusRecorder on the shared-memory wiring's telemetry batches: the block path (numpy,
no Python step per row) records what a tick-by-tick merge records, for the bus layout and for
one driver node per joint whose batches arrive in any order, repeated, or with ticks missing."""
from __future__ import annotations

import array
import random

import numpy as np
import pytest

pytest.importorskip("rclpy")

from sdfc import bus, rosrun  # noqa: E402
from sdfc.description import JOINTS  # noqa: E402
from sdfc.runlog import RunLog  # noqa: E402

N = len(JOINTS)
W = len(bus.DRIVER_STATE_FIELDS) + len(bus.SETPOINT_FIELDS)
N_STATE = len(bus.DRIVER_STATE_FIELDS)
N_F = 1 + len(bus.SENSOR_FIELDS) * N


def _record(tick: int, j: int) -> list[float]:
    """Joint j's telemetry record of tick `tick`: index, then values that name tick and joint."""
    return [float(j)] + [tick + 0.01 * j + 1e-4 * f for f in range(1, W)]


def _batch(ticks, joints) -> np.ndarray:
    rows = [[float(k)] + sum((_record(k, j) for j in joints), []) for k in ticks]
    a = np.array(rows, dtype=np.float64).reshape(len(rows), 1 + W * len(joints))
    return np.concatenate(([float(a.shape[0]), float(a.shape[1])], a.ravel()))


def _reference(batches) -> tuple[list, list, list]:
    """Tick by tick: a tick is appended once all seven joints are in and it is after the last one
    appended; a jump is a gap. Returns (driver_state rows, setpoints rows, gaps)."""
    last, open_, state, setp, gaps = -1, {}, [], [], []
    for data in batches:
        n, width = int(data[0]), int(data[1])
        for row in np.asarray(data[2:]).reshape(n, width):
            k = int(row[0])
            if k <= last:
                continue
            recs = row[1:].reshape(-1, W)
            got = open_.setdefault(k, {})
            for r in recs:
                got[int(r[0])] = r
            if len(got) < N:
                continue
            del open_[k]
            if k != (last + 1 if last >= 0 else 0):
                gaps += [(stream, last + 1 if last >= 0 else 0, k) for stream in ("driver_state", "setpoints")]
            done = np.stack([got[j] for j in range(N)])
            state.append([float(k), *done[:, :N_STATE].ravel()])
            setp.append([float(k), *done[:, N_STATE:].ravel()])
            last = k
    return state, setp, gaps


def _run(batches) -> rosrun.BusRecorder:
    rec = rosrun.BusRecorder(RunLog())
    for b in batches:
        rec.on_driver_telemetry(b)
    return rec


def test_bus_layout_batches_are_recorded_row_for_row():
    batches = [_batch(range(t, t + 50), range(N)) for t in range(0, 300, 50)]
    rec = _run(batches)
    state, setp, gaps = _reference(batches)
    assert np.array_equal(rec.log.array("driver_state"), np.array(state))
    assert np.array_equal(rec.log.array("setpoints"), np.array(setp))
    assert rec.gaps == gaps == [] and rec.last["driver_state"] == 299


@pytest.mark.parametrize("seed", range(8))
def test_per_joint_batches_in_any_order_merge_as_tick_by_tick(seed):
    rnd = random.Random(seed)
    missing = {(rnd.randrange(400), rnd.randrange(N)) for _ in range(3)}   # ticks a late driver never ran
    batches = []
    for j in range(N):                      # each driver node: its own batch boundaries
        t = 0
        while t < 400:
            n = rnd.randint(1, 60)
            ticks = [k for k in range(t, min(t + n, 400)) if (k, j) not in missing]
            if ticks:
                batches.append((rnd.random(), _batch(ticks, [j])))
            t += n
    order = sorted(batches, key=lambda b: b[0])
    data = [b for _, b in order]
    data += [data[rnd.randrange(len(data))] for _ in range(3)]            # repeats (transient local)
    rec = _run(data)
    state, setp, gaps = _reference(data)
    assert len(state) > 0
    assert np.array_equal(rec.log.array("driver_state"), np.array(state))
    assert np.array_equal(rec.log.array("setpoints"), np.array(setp))
    assert gaps and sorted(rec.gaps) == sorted(gaps)      # (the missing ticks make gaps)
    assert rec.last["driver_state"] == int(state[-1][0])


def test_sim_telemetry_blocks_split_into_sensor_frames_and_ground_truth_with_gaps_and_repeats():
    def block(ticks):
        a = np.zeros((len(ticks), N_F + 4 * N))
        a[:, 0] = ticks
        a[:, 1:] = np.arange(1, a.shape[1]) + np.asarray(ticks, dtype=float)[:, None] * 1e-3
        return np.concatenate(([float(a.shape[0]), float(a.shape[1])], a.ravel())), a

    rec = rosrun.BusRecorder(RunLog())
    (b1, a1), (b2, _a2), (b3, a3) = block(range(0, 10)), block(range(5, 10)), block([10, 11, 14, 15])
    for b in (b1, b2, b3):
        rec.on_sim_telemetry(b)
    want = np.vstack((a1, a3))
    assert np.array_equal(rec.log.array("sensor_frames"), want[:, :N_F])
    assert np.array_equal(rec.log.array("ground_truth"), np.hstack((want[:, :1], want[:, N_F:])))
    assert rec.duplicates == 2 * 5
    assert rec.gaps == [("sensor_frames", 12, 14), ("ground_truth", 12, 14)]
    assert rec.reached(15) is False and rec.progress() == -1   # no driver rows yet


def test_the_recorder_benchmark_records_every_tick_of_both_layouts(capsys):
    from sdfc.benchmarks import recorder

    assert recorder.main(["--ticks", "200"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0].split(",")[1].strip() for line in out] == ["bus", "per-joint"]
    for line in out:
        assert float(line.split(":")[1].split("us")[0]) > 0
    with pytest.raises(SystemExit):
        recorder.main(["--ticks", "10"])


def test_sim_telemetry_batch_is_pack_batch_bit_for_bit():
    """The sim's in-place batch gives exactly the message data of pack_batch over the rows the
    sim built before (frames, then the truth vectors), full and partial, and starts over after take."""
    from sdfc.errors import FrameError

    rnd = random.Random(3)
    b = bus.SimTelemetryBatch(4)
    rows = []
    for k in range(6):
        halls = [rnd.randrange(8) for _ in range(N)]
        cur = [rnd.uniform(-3, 3) for _ in range(N)]
        vecs = [[rnd.uniform(-1e3, 1e3) * 10 ** rnd.randint(-12, 3) for _ in range(N)] for _ in range(4)]
        rows.append(bus.pack_sensor_frames(k, halls, cur) + bus.pack_ground_truth(k, *vecs)[1:])
        full = b.add(k, halls, cur, *vecs)
        assert full == (k == 3)
        if full:
            data = b.take()
            assert data.typecode == "d" and data.tobytes() == array.array("d", bus.pack_batch(rows)).tobytes()
            assert bus.unpack_batch(data) == rows
            rows = []
    data = b.take()                       # the partial batch (ticks 4, 5)
    assert data.tobytes() == array.array("d", bus.pack_batch(rows)).tobytes()
    assert b.take() is None
    with pytest.raises(FrameError, match="n_rows"):
        bus.SimTelemetryBatch(0)
    for k in range(4):
        b.add(k, [0] * N, [0.0] * N, *[[0.0] * N] * 4)
    with pytest.raises(FrameError, match="full"):
        b.add(4, [0] * N, [0.0] * N, *[[0.0] * N] * 4)


def test_a_stalled_recording_names_the_joint_whose_driver_telemetry_stopped():
    """One driver's telemetry stops at tick 149 (the others go on to 299): the recorder's account
    of what a wait is missing names each joint's newest tick, so the stalled stream is found."""
    batches = [_batch(range(t, t + 50), [j]) for j in range(N) for t in range(0, 300, 50) if not (j == 2 and t >= 150)]
    rec = _run(batches)
    assert rec.last["driver_state"] == 149
    text = rec.missing(300)
    assert "driver_state at 149" in text
    assert "driver telemetry per joint at J1 299, J2 299, J3 149, J4 299" in text, text
