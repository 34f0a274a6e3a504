"""sdfc.bags: RunLog <-> rosbag2 (MCAP, sqlite3), bags cut short, info, playback; and the
bag_recorder / bag_player ROS nodes (marked ``ros``)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.interfaces import QosDurability
from rosbags.rosbag2 import Reader

from sdfc import bags, bus, description, runlog
from sdfc.errors import BagError, ConfigError
from sdfc.runlog import RunLog

SRC = Path(__file__).resolve().parents[1]


def make_runlog(n_ticks: int = 120, first_tick: int = 0, seed: int = 1) -> RunLog:
    """A run log with every stream filled with distinct random values, dynamics every 20 ticks."""
    rng = np.random.default_rng(seed)
    log = RunLog(meta={"experiment": "phase", "compensator": "sdfc", "seed": seed,
                       "gains": {"J1": {"k_g": 0.0, "k_v0": 0.145}}})
    for k in range(first_tick, first_tick + n_ticks):
        pairs = zip(rng.integers(1, 7, 7), rng.random(7))
        log.append("sensor_frames", [k] + [float(v) for pair in pairs for v in pair])
        log.append("setpoints", [k] + list(rng.normal(size=21)))
        log.append("driver_state", np.concatenate([[k]] + [[j, *rng.normal(size=7), 3.0] for j in range(7)]))
        log.append("ground_truth", [k] + list(rng.normal(size=28)))
        if k % bus.KINEMATICS_PERIOD_TICKS == 0:
            log.append("dynamics", [k] + list(rng.integers(-100, 101, 14).astype(float)) + list(rng.normal(size=7)))
    k0 = first_tick
    log.event(k0 + 10, "move", joint="J1", start=k0 + 10, accel_end=k0 + 30, decel_start=k0 + 80, end=k0 + 110)
    log.event(k0 + 110, "measure", joints=["J1"], **{"from": k0 + 110, "to": k0 + 120}, target_rad={"J1": 0.5})
    return log


def assert_same_runlog(a: RunLog, b: RunLog) -> None:
    for s in runlog.STREAMS:
        assert np.array_equal(a.array(s), b.array(s)), s
    assert a.events == b.events
    assert a.meta == b.meta


# --- round trip ---------------------------------------------------------------------------------
def test_bags_hold_the_typed_bus_messages_with_headers(tmp_path):
    """Driver state, dynamics and ground truth go in as sdfc_msgs types, stamped with their tick."""
    log = make_runlog(n_ticks=45)
    bags.write_runlog(tmp_path / "bag", log)
    topics = bags.bag_info(tmp_path / "bag")["topics"]
    assert topics[bus.TOPIC_DRIVER_STATE]["type"] == "sdfc_msgs/msg/DriverState"
    assert topics[bus.TOPIC_DYNAMICS]["type"] == "sdfc_msgs/msg/Dynamics"
    assert topics[bus.TOPIC_GROUND_TRUTH]["type"] == "sdfc_msgs/msg/GroundTruth"
    assert topics[bus.TOPIC_SENSOR_FRAMES]["type"] == bags.T_ARRAY
    ts = bags.typestore()
    with Reader(tmp_path / "bag") as r:
        conn = next(c for c in r.connections if c.topic == bus.TOPIC_DRIVER_STATE)
        t, raw = next((t, raw) for _, t, raw in r.messages(connections=[conn]))
        assert "float64[] q_hall" in conn.msgdef.data   # the definition travels with the bag
    msg = ts.deserialize_cdr(raw, "sdfc_msgs/msg/DriverState")
    row = log.array("driver_state")[0]
    assert msg.tick == 0 and t == 0 and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    assert list(msg.name) == list(description.JOINTS) and list(msg.joint_index) == list(range(7))
    assert list(msg.q_hall) == list(row[2::9]) and list(msg.status) == [3] * 7


def test_bags_with_the_old_array_layout_read_the_same(tmp_path):
    """A bag whose bus topics are all Float64MultiArray (written before sdfc_msgs) reads back to the
    same RunLog as the typed one."""
    log = make_runlog(n_ticks=45)
    bags.write_runlog(tmp_path / "typed", log)
    with bags.BagRecorder(tmp_path / "arrays", flush_interval_s=None) as rec:
        rec.write(bags.TOPIC_META, bags.T_STRING, 0, bags.to_json(log.meta), latched=True)
        for k in range(45):
            for stream in runlog.STREAMS:
                a = log.array(stream)
                rows = a[a[:, 0] == k]
                if rows.size:
                    rec.write(runlog.TOPIC_OF[stream], bags.T_ARRAY, k * 10**6, rows[0])
        for ev in log.events:
            rec.write(bags.TOPIC_EVENTS, bags.T_STRING, ev["tick"] * 10**6, bags.to_json(ev))
    assert bags.bag_info(tmp_path / "arrays")["topics"][bus.TOPIC_DRIVER_STATE]["type"] == bags.T_ARRAY
    assert_same_runlog(bags.read_runlog(tmp_path / "arrays"), bags.read_runlog(tmp_path / "typed"))


def test_the_committed_sample_bags_still_read():
    """bags/ holds recordings in the array layout: the reader takes them."""
    root = Path(__file__).resolve().parents[2] / "bags"
    found = sorted(root.rglob("*.bag"))
    assert found, root
    for bag in found:
        log = bags.read_runlog(bag)
        assert log.array("driver_state").shape[1] == 1 + 7 * len(bus.DRIVER_STATE_FIELDS), bag
        assert log.ticks("ground_truth").size > 1000 and log.meta, bag


def test_a_typed_message_with_unequal_arrays_is_a_bag_error(tmp_path):
    ts = bags.typestore()
    good = bags.typed_msg(make_runlog(n_ticks=1).array("ground_truth")[0], "ground_truth")
    bad = ts.types["sdfc_msgs/msg/GroundTruth"](header=good.header, tick=3, name=list(good.name), q=good.q,
                                                 qd=good.qd[:3], i_motor=good.i_motor, tau_motor=good.tau_motor)
    with bags.BagRecorder(tmp_path / "bag", flush_interval_s=None) as rec:
        rec.write(bus.TOPIC_GROUND_TRUTH, "sdfc_msgs/msg/GroundTruth", 3 * 10**6, bad)
    with pytest.raises(BagError, match=r"ground_truth.*different lengths.*qd 3"):
        bags.read_runlog(tmp_path / "bag")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_write_read_roundtrip_is_exact(tmp_path, storage):
    log = make_runlog()
    bags.write_runlog(tmp_path / "bag", log, storage=storage)
    back = bags.read_runlog(tmp_path / "bag")
    assert_same_runlog(log, back)
    assert "truncated" not in back.meta


def test_zstd_compressed_mcap_roundtrip(tmp_path):
    log = make_runlog()
    bags.write_runlog(tmp_path / "bag", log, compression="zstd")
    assert_same_runlog(log, bags.read_runlog(tmp_path / "bag"))


def test_bag_layout_timestamps_clock_and_latched_meta(tmp_path):
    log = make_runlog(n_ticks=60, first_tick=1000)
    bags.write_runlog(tmp_path / "bag", log)
    ts = bags.typestore()
    seen = {}
    with Reader(tmp_path / "bag") as r:
        conns = {c.topic: c for c in r.connections}
        meta_qos = conns[bags.TOPIC_META].ext.offered_qos_profiles
        assert [q.durability for q in meta_qos] == [QosDurability.TRANSIENT_LOCAL]
        assert conns[bags.TOPIC_META].ext.offered_qos_profiles[0].depth == 1
        for conn, t_ns, raw in r.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((t_ns, msg))
    # every stream message stamped tick * 1 ms; typed ones carry it in tick and header, arrays
    # are labelled like sdfc.bus says
    for stream, topic in runlog.TOPIC_OF.items():
        if conns[topic].msgtype != bags.T_ARRAY:
            for t_ns, msg in seen[topic]:
                assert t_ns == msg.tick * 1_000_000 == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            continue
        for t_ns, msg in seen[topic]:
            assert t_ns == int(msg.data[0]) * 1_000_000
        kind_dims = bus.layout_dims(stream, 7)
        _, msg = seen[topic][0]
        assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == kind_dims
        assert msg.layout.data_offset == 1
    clocks = seen[bags.TOPIC_CLOCK]
    assert [t for t, _ in clocks] == [k * 1_000_000 for k in range(1000, 1060)]
    assert all(m.clock.sec * 10**9 + m.clock.nanosec == t for t, m in clocks)
    assert json.loads(seen[bags.TOPIC_META][0][1].data) == log.meta
    assert [json.loads(m.data) for _, m in seen[bags.TOPIC_EVENTS]] == log.events
    assert [t for t, _ in seen[bags.TOPIC_EVENTS]] == [1_010_000_000, 1_110_000_000]


def test_messages_are_in_timestamp_order(tmp_path):
    bags.write_runlog(tmp_path / "bag", make_runlog())
    with Reader(tmp_path / "bag") as r:
        stamps = [t for _, t, _ in r.messages()]
    assert stamps == sorted(stamps)


def test_write_refuses_existing_path_and_bad_input(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="taken.*exists already"):
        bags.write_runlog(tmp_path / "taken", make_runlog())
    with pytest.raises(BagError, match="no recorded ticks"):
        bags.write_runlog(tmp_path / "empty", RunLog())
    with pytest.raises(BagError, match="storage 'rosbag1' unknown"):
        bags.write_runlog(tmp_path / "x", make_runlog(), storage="rosbag1")
    unjsonable = make_runlog()
    unjsonable.meta["plant"] = object()
    with pytest.raises(BagError, match="meta is not JSON-serialisable"):
        bags.write_runlog(tmp_path / "z", unjsonable)
    with pytest.raises(BagError, match="compression 'zstd' with sqlite3"):
        bags.write_runlog(tmp_path / "y", make_runlog(), storage="sqlite3", compression="zstd")
    assert not any((tmp_path / n).exists() for n in ("empty", "x", "y", "z"))


def test_read_missing_or_foreign_path_names_it(tmp_path):
    with pytest.raises(BagError, match="nope: no such bag"):
        bags.read_runlog(tmp_path / "nope")
    (tmp_path / "dir").mkdir()
    with pytest.raises(BagError, match=r"dir: no \.mcap or \.db3"):
        bags.read_runlog(tmp_path / "dir")
    garbage = tmp_path / "g" / "g.mcap"
    garbage.parent.mkdir()
    garbage.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(BagError, match="g.mcap: not an MCAP file"):
        bags.read_runlog(garbage.parent)


# --- driver_state from several driver nodes ---------------------------------------------------
def test_partial_driver_state_merged_in_joint_order_and_incomplete_ticks_skipped(tmp_path):
    def rec(j, k):
        return [float(j), 0.1 * j + k, 1.0 + j, 2.0 + j, 3.0, 4.0, 5.0, 6.0, float(j)]

    with bags.BagRecorder(tmp_path / "bag") as r:
        for k in (5, 6, 7):
            # two "driver nodes": joints 4..6 first, then 0..3, out of index order
            r.write(bus.TOPIC_DRIVER_STATE, bags.T_ARRAY, k * 10**6, [k] + rec(6, k) + rec(4, k) + rec(5, k))
            if k != 6:  # tick 6 never gets joints 0..3
                r.write(bus.TOPIC_DRIVER_STATE, bags.T_ARRAY, k * 10**6, [k] + sum((rec(j, k) for j in range(4)), []))
    log = bags.read_runlog(tmp_path / "bag")
    a = log.array("driver_state")
    assert list(a[:, 0]) == [5.0, 7.0]
    for row, k in zip(a, (5, 7)):
        assert list(row[1:]) == sum((rec(j, k) for j in range(7)), [])
    assert log.driver(4, "q_hall_rad")[1] == pytest.approx(0.4 + 7)


def test_recorder_converts_ros_like_messages(tmp_path):
    js = SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=3, nanosec=500), frame_id="base"),
        name=["J1", "J2"], position=[0.1, 0.2], velocity=[0.0, -1.0], effort=[])
    with bags.BagRecorder(tmp_path / "bag") as r:
        r.write("/joint_states", "sensor_msgs/msg/JointState", 3_000_000_500, js)
        r.write("/note", bags.T_STRING, 3_000_000_500, "hello")
        r.write("/raw", bags.T_STRING, 3_000_000_600, bags.serialize("/raw", bags.T_STRING, "raw cdr"))
    got = {}
    with Reader(tmp_path / "bag") as rd:
        for conn, t, raw in rd.messages():
            got[conn.topic] = bags.typestore().deserialize_cdr(raw, conn.msgtype)
    m = got["/joint_states"]
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (3, 500, "base")
    assert list(m.name) == ["J1", "J2"] and list(m.position) == [0.1, 0.2] and list(m.velocity) == [0.0, -1.0]
    assert got["/note"].data == "hello" and got["/raw"].data == "raw cdr"
    with pytest.raises(BagError, match="has no field 'position'"):
        with bags.BagRecorder(tmp_path / "bag2") as r:
            r.write("/joint_states", "sensor_msgs/msg/JointState", 0, SimpleNamespace(header=js.header, name=[]))


def test_recorder_rejects_type_change_and_unknown_types(tmp_path):
    with bags.BagRecorder(tmp_path / "bag") as r:
        r.write("/a", bags.T_STRING, 0, "x")
        with pytest.raises(BagError, match="/a is std_msgs/msg/String, got a"):
            r.write("/a", bags.T_ARRAY, 1, [0.0])
        with pytest.raises(BagError, match="not a ROS 2 Jazzy message type"):
            r.write("/b", "my_msgs/msg/Custom", 1, b"")


# --- bags cut short -----------------------------------------------------------------------------
WRITER_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from sdfc import bags, bus
    rec = bags.BagRecorder(sys.argv[1], storage=sys.argv[2], flush_interval_s=0.02)
    rec.open()
    rec.write(bags.TOPIC_META, bags.T_STRING, 0, '{"experiment": "killed"}')
    k = 0
    while True:
        t = k * 1_000_000
        rec.write(bags.TOPIC_CLOCK, bags.T_CLOCK, t, bags.clock_msg(t))
        rec.write(bus.TOPIC_SENSOR_FRAMES, bags.T_ARRAY, t, [k] + [float(k)] * 14)
        rec.write(bus.TOPIC_GROUND_TRUTH, bags.T_ARRAY, t, [k] + [k * 1e-3] * 28)
        if k % 200 == 0:
            print(k, flush=True)
        k += 1
""")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_writer_killed_mid_run_gives_flagged_partial_runlog(tmp_path, storage):
    bag = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(bag), storage],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if int(line) >= 1200:
                break
        assert proc.poll() is None, "writer ended before it was killed"
        time.sleep(0.1)  # let at least one more flush land
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert not (bag / "metadata.yaml").exists()
    log = bags.read_runlog(bag)
    assert log.meta["truncated"] is True
    assert log.meta["experiment"] == "killed"
    n = log.meta["ticks_recovered"]
    assert n >= 1000  # everything up to a flush 20 ms before the kill
    reason = log.meta["truncated_reason"]
    assert str(bag) in reason and "cut short" in reason and "not closed" in reason
    sf = log.array("sensor_frames")
    assert list(sf[:, 0]) == list(range(len(sf)))  # contiguous from tick 0, nothing mangled
    assert np.all(sf[:, 1:] == sf[:, :1])
    gt = log.array("ground_truth")
    assert np.allclose(gt[:, 1:], gt[:, :1] * 1e-3)
    info = bags.bag_info(bag)
    assert info["truncated"] and info["storage"] == storage
    assert info["topics"][bus.TOPIC_SENSOR_FRAMES]["count"] == len(sf)
    assert "TRUNCATED" in bags.format_bag_info(info)


def _many_chunk_bag(path, n_ticks=400, compression="none"):
    """A closed MCAP bag with one chunk per ~50 ticks (flush after each block of ticks)."""
    log = make_runlog(n_ticks)
    with bags.BagRecorder(path, flush_interval_s=None, compression=compression) as rec:
        rec.write(bags.TOPIC_META, bags.T_STRING, 0, bags.to_json(log.meta))
        for i, row in enumerate(log.array("ground_truth")):
            rec.write(bus.TOPIC_GROUND_TRUTH, bags.T_ARRAY, int(row[0]) * 10**6, row)
            if i % 50 == 49:
                rec.flush()
    return log


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_mcap_cut_in_the_middle_reads_whole_chunks_before_the_cut(tmp_path, compression):
    log = _many_chunk_bag(tmp_path / "bag", compression=compression)
    f = tmp_path / "bag" / "bag.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    back = bags.read_runlog(tmp_path / "bag")  # metadata.yaml still claims 400 messages
    assert back.meta["truncated"] is True
    n = back.meta["ticks_recovered"]
    assert 50 <= n < 400 and n % 50 == 0  # whole chunks only
    assert np.array_equal(back.array("ground_truth"), log.array("ground_truth")[:n])
    assert "bag.mcap" in back.meta["truncated_reason"]


def test_mcap_cut_before_first_chunk_is_a_clear_error(tmp_path):
    _many_chunk_bag(tmp_path / "bag")
    f = tmp_path / "bag" / "bag.mcap"
    f.write_bytes(f.read_bytes()[:200])
    (tmp_path / "bag" / "metadata.yaml").unlink()
    with pytest.raises(BagError, match=r"bag\.mcap: cut short before any complete chunk"):
        bags.read_runlog(tmp_path / "bag")
    f.write_bytes(b"")
    with pytest.raises(BagError, match=r"bag\.mcap: empty file"):
        bags.bag_info(tmp_path / "bag")


def test_sqlite3_never_committed_is_a_clear_error(tmp_path):
    rec = bags.BagRecorder(tmp_path / "bag", storage="sqlite3", flush_interval_s=None).open()
    rec.write("/x", bags.T_STRING, 0, "lost")
    # the writer dies here: nothing committed; simulate by reading while it is still open
    with pytest.raises(BagError, match=r"bag\.db3: .*nothing to recover"):
        bags.read_runlog(tmp_path / "bag")
    rec.close()
    assert bags.bag_info(tmp_path / "bag")["message_count"] == 1


# --- info ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_info_counts_types_duration(tmp_path, storage):
    log = make_runlog(n_ticks=100, first_tick=40)
    bags.write_runlog(tmp_path / "bag", log, storage=storage)
    info = bags.bag_info(tmp_path / "bag")
    assert info["storage"] == storage and not info["truncated"]
    assert info["topics"][bags.TOPIC_CLOCK] == {"type": bags.T_CLOCK, "count": 100, "latched": False}
    assert info["topics"][bus.TOPIC_DYNAMICS]["count"] == 5  # ticks 40, 60, ..., 120
    assert info["topics"][bags.TOPIC_META] == {"type": bags.T_STRING, "count": 1, "latched": True}
    assert info["topics"][bags.TOPIC_EVENTS]["count"] == 2
    assert info["message_count"] == 100 * 5 + 5 + 2 + 1
    assert info["start_ns"] == 40 * 10**6 and info["end_ns"] == 150 * 10**6  # last event at tick 150
    assert info["duration_s"] == pytest.approx(0.110)
    text = bags.format_bag_info(info)
    assert bus.TOPIC_GROUND_TRUTH in text and "(latched)" in text and "0.110 s" in text


# --- playback -----------------------------------------------------------------------------------
class FakeTime:
    def __init__(self):
        self.t = 100.0
        self.slept = []

    def now(self):
        return self.t

    def sleep(self, dt):
        self.slept.append(dt)
        self.t += dt


def test_play_follows_recorded_timing_scaled_by_rate(tmp_path):
    bags.write_runlog(tmp_path / "bag", make_runlog(n_ticks=100))
    for rate in (1.0, 4.0):
        clock = FakeTime()
        got = []
        n = bags.play(tmp_path / "bag", lambda tp, ty, m: got.append((clock.t, tp, m)), rate=rate,
                      sleep=clock.sleep, now=clock.now)
        assert n == len(got) == 100 * 5 + 5 + 2 + 1
        clocks = [(t, m) for t, tp, m in got if tp == bags.TOPIC_CLOCK]
        t0 = clocks[0][0]
        for t_wall, m in clocks:  # each /clock k ms is published k ms / rate after the first
            assert t_wall - t0 == pytest.approx((m.clock.nanosec / 1e9) / rate, abs=1e-9)
        assert sum(clock.slept) == pytest.approx(0.110 / rate)  # last message: event at tick 110


def test_play_real_time_and_as_fast_as_possible(tmp_path):
    bags.write_runlog(tmp_path / "bag", make_runlog(n_ticks=150))  # 0.15 s of bag (event at 110 ms)
    t = time.monotonic()
    bags.play(tmp_path / "bag", lambda *a: None, rate=1.0)
    assert time.monotonic() - t >= 0.149
    order = []
    bags.play(tmp_path / "bag", lambda tp, ty, m: order.append(tp), rate=0)
    assert order[0] == bags.TOPIC_META and order[1] == bags.TOPIC_CLOCK


def test_play_clock_options_and_raw(tmp_path):
    with bags.BagRecorder(tmp_path / "noclock") as r:
        for k in (0, 0, 5, 9):
            r.write("/x", bags.T_STRING, k * 10**6, f"m{k}")
    got = []
    bags.play(tmp_path / "noclock", lambda tp, ty, m: got.append((tp, m)), rate=0)
    assert [tp for tp, _ in got] == ["/clock", "/x", "/x", "/clock", "/x", "/clock", "/x"]
    assert [m.clock.nanosec for tp, m in got if tp == "/clock"] == [0, 5_000_000, 9_000_000]
    raw = []
    bags.play(tmp_path / "noclock", lambda tp, ty, m: raw.append((tp, ty, m)), rate=0, clock=False, raw=True)
    assert [tp for tp, _, _ in raw] == ["/x"] * 4
    assert all(isinstance(m, bytes) for _, _, m in raw)
    assert bags.typestore().deserialize_cdr(raw[2][2], raw[2][1]).data == "m5"
    bags.write_runlog(tmp_path / "run", make_runlog(n_ticks=20))
    topics = []
    bags.play(tmp_path / "run", lambda tp, ty, m: topics.append(tp), rate=0, clock=False)
    assert bags.TOPIC_CLOCK not in topics and len(topics) == 20 * 4 + 1 + 2 + 1
    stop_after = []
    n = bags.play(tmp_path / "run", lambda *a: stop_after.append(1), rate=0,
                  should_stop=lambda: len(stop_after) >= 7)
    assert n == 7
    with pytest.raises(BagError, match="rate must be a finite number >= 0"):
        bags.play(tmp_path / "run", lambda *a: None, rate=-1.0)


WALL_NS = 1_797_440_550 * 10**9  # a wall-clock stamp (2026) among sim-time ones


def _time_jump_bag(path, n_ticks=50, n_wall=3):
    """A bag as the old recorder wrote it: sim-time ticks, then messages stamped with wall time."""
    with bags.BagRecorder(path) as r:
        for k in range(n_ticks):
            r.write(bags.TOPIC_CLOCK, bags.T_CLOCK, k * 10**6, bags.clock_msg(k * 10**6))
            r.write(bus.TOPIC_SENSOR_FRAMES, bags.T_ARRAY, k * 10**6, [k] + [1.0, 0.5] * 7)
        for i in range(n_wall):
            r.write("/sdfc/trajectory/status", bags.T_STRING, WALL_NS + i * 10**6, f"late {i}")
    return 2 * n_ticks + n_wall


def test_play_does_not_wait_for_a_time_jump(tmp_path):
    total = _time_jump_bag(tmp_path / "bag")
    clock = FakeTime()
    gaps = []
    n = bags.play(tmp_path / "bag", lambda *a: None, rate=1.0, sleep=clock.sleep, now=clock.now,
                  max_gap_s=60.0, on_gap=lambda a, b: gaps.append((a, b)))
    assert n == total
    assert sum(clock.slept) == pytest.approx(0.049 + 0.002)  # the ticks, then the wall-stamped ones at once
    assert gaps == [(49 * 10**6, WALL_NS)]
    clock = FakeTime()
    bags.play(tmp_path / "bag", lambda *a: None, rate=1.0, sleep=clock.sleep, now=clock.now)
    assert sum(clock.slept) > 1e9  # without max_gap_s every gap is waited for, as recorded


# --- ROS nodes ------------------------------------------------------------------------------------
def _ros_env():
    """Child env: loopback discovery, this test process's domain, the node package from source."""
    pkg = SRC.parent / "sdfc_controller"
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONPATH=os.pathsep.join([str(pkg), str(SRC), os.environ.get("PYTHONPATH", "")]))


@pytest.mark.ros
@pytest.mark.parametrize("use_sim_time", [False, True])
@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_recorder_node_records_published_topics_and_closes_on_signal(tmp_path, stop_signal, use_sim_time):
    """The README's command (plus use_sim_time): sim-time stamps from the first message on, even for
    what comes before the first /clock, and exit 0 on a signal that arrives while /clock streams."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from sdfc_msgs.msg import DriverState
    from std_msgs.msg import Float64MultiArray, String

    from sdfc import bus_messages

    bag = tmp_path / "live"
    proc = subprocess.Popen([sys.executable, "-m", "sdfc_controller.tools.recorder_node", "--ros-args",
                             "-p", f"path:={bag}", "-p", f"use_sim_time:={str(use_sim_time).lower()}"],
                            env=_ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node("bag_test_publisher")
    try:
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub_sf = node.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, reliable)
        pub_ds = node.create_publisher(DriverState, bus.TOPIC_DRIVER_STATE, reliable)
        pub_clock = node.create_publisher(Clock, "/clock", reliable)
        pub_js = node.create_publisher(JointState, "/joint_states", reliable)
        pub_meta = node.create_publisher(String, bags.TOPIC_META, latched)
        pub_meta.publish(String(data='{"experiment": "live"}'))  # before the recorder listens: latched
        deadline = time.monotonic() + 20
        while pub_sf.get_subscription_count() == 0 or pub_js.get_subscription_count() == 0 \
                or pub_clock.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "recorder never subscribed"
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(0.3)
        pub_js.publish(JointState(name=["J1"], position=[0.0]))  # before any sim time: held, stamped at tick 1
        time.sleep(0.2)
        for k in range(1, 6):
            pub_clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=k * 10**6).to_msg()))
            pub_sf.publish(Float64MultiArray(data=[float(k)] + [1.0, 0.5] * 7))
            for part in (range(0, 4), range(4, 7)):
                recs = [v for j in part for v in (j, 0.01 * j, 0, 0, 0, 0, 0, 0, 0)]
                pub_ds.publish(bus_messages.msg_of_array("driver_state", [float(k)] + [float(v) for v in recs],
                                                         DriverState))
            pub_js.publish(JointState(name=["J1"], position=[0.1 * k]))
            time.sleep(0.02)
        time.sleep(0.5)
        end = time.monotonic() + 0.3  # the signal lands while /clock streams (the executor is busy)
        while time.monotonic() < end:
            pub_clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=5 * 10**6).to_msg()))
            time.sleep(0.0005)
    finally:
        proc.send_signal(stop_signal)
        for _ in range(200):
            pub_clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=5 * 10**6).to_msg()))
            time.sleep(0.0005)
        out, _ = proc.communicate(timeout=20)
        node.destroy_node()
        rclpy.shutdown()
    assert proc.returncode == 0, out
    assert (bag / "metadata.yaml").is_file(), out  # closed cleanly
    info = bags.bag_info(bag)
    assert info["topics"][bus.TOPIC_SENSOR_FRAMES]["count"] == 5
    assert info["topics"]["/joint_states"]["count"] == 6
    assert info["start_ns"] == 1 * 10**6 and info["end_ns"] == 5 * 10**6, info  # sim time only
    assert info["topics"][bags.TOPIC_META]["latched"]
    log = bags.read_runlog(bag)
    assert list(log.ticks("sensor_frames")) == [1, 2, 3, 4, 5]
    assert list(log.ticks("driver_state")) == [1, 2, 3, 4, 5]
    assert log.driver(6, "q_hall_rad")[0] == pytest.approx(0.06)
    assert log.meta == {"experiment": "live"}
    with Reader(bag) as r:
        stamps = {conn.topic: [] for conn in r.connections}
        for conn, t, raw in r.messages():
            stamps[conn.topic].append(t)
    assert stamps[bus.TOPIC_SENSOR_FRAMES] == [k * 10**6 for k in range(1, 6)]  # stamped by tick
    # the one sent before any sim time is held and written at the first (1 ms); the others carry the
    # newest /clock when they are taken (within a tick of their own)
    assert len(stamps["/joint_states"]) == 6 and stamps["/joint_states"][0] == 10**6
    assert all(10**6 <= t <= 5 * 10**6 for t in stamps["/joint_states"])
    assert stamps[bags.TOPIC_META] == [1 * 10**6]


@pytest.mark.ros
def test_player_node_publishes_bag_with_clock(tmp_path):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, String

    log = RunLog(meta={"experiment": "replay"})
    for k in range(200):
        log.append("sensor_frames", [k] + [1.0, 0.001 * k] * 7)
    bags.write_runlog(tmp_path / "bag", log)
    rclpy.init()
    node = rclpy.create_node("bag_test_listener")
    got = {"clock": [], "sf": [], "meta": []}
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Clock, "/clock", lambda m: got["clock"].append(m.clock.nanosec), reliable)
    node.create_subscription(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, lambda m: got["sf"].append(list(m.data)),
                             reliable)
    node.create_subscription(String, bags.TOPIC_META, lambda m: got["meta"].append(m.data),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    proc = subprocess.Popen([sys.executable, "-m", "sdfc_controller.tools.player_node", "--ros-args",
                             "-p", f"path:={tmp_path / 'bag'}", "-p", "rate:=0.5",
                             "-p", "wait_for_subscribers_s:=10.0"],
                            env=_ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.02)
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.02)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        node.destroy_node()
        rclpy.shutdown()
    assert proc.returncode == 0, out
    assert got["sf"] == [list(r) for r in log.array("sensor_frames")]
    assert got["clock"] == [k * 10**6 for k in range(200)]
    assert [json.loads(m) for m in got["meta"]] == [log.meta]


@pytest.mark.ros
def test_player_node_plays_a_bag_with_a_time_jump_to_the_end(tmp_path):
    """A bag with wall-clock stamps after sim-time ones (what the recorder used to write) plays to
    its end at rate 1.0 instead of waiting 57 years for the first wall-stamped message."""
    total = _time_jump_bag(tmp_path / "bag")
    out = subprocess.run([sys.executable, "-m", "sdfc_controller.tools.player_node", "--ros-args",
                          "-p", f"path:={tmp_path / 'bag'}", "-p", "rate:=1.0", "-p", "linger_s:=0.0"],
                         env=_ros_env(), capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert f"played {total} messages" in out.stderr, out.stderr
    assert "bag time jumps by" in out.stderr and "not waited for" in out.stderr


@pytest.mark.ros
def test_recorder_time_sources(rig, tmp_path):
    """In-process: 'sim' holds what comes before the first sim time and writes it at that time;
    'wall' stamps everything, /clock and bus ticks included, with the system clock."""
    from rclpy.parameter import Parameter

    from sdfc_controller.tools.recorder_node import BagRecorderNode

    def raw(topic, msgtype, msg):
        return bags.serialize(topic, msgtype, msg)

    msgs = [(bags.TOPIC_META, bags.T_STRING, raw(bags.TOPIC_META, bags.T_STRING, "{}")),
            ("/sdfc/trajectory/status", bags.T_STRING, raw("", bags.T_STRING, "before")),
            (bags.TOPIC_CLOCK, bags.T_CLOCK, raw("", bags.T_CLOCK, bags.clock_msg(7 * 10**6))),
            ("/sdfc/trajectory/status", bags.T_STRING, raw("", bags.T_STRING, "after")),
            (bus.TOPIC_SENSOR_FRAMES, bags.T_ARRAY, raw(bus.TOPIC_SENSOR_FRAMES, bags.T_ARRAY,
                                                        [8.0] + [1.0, 0.5] * 7))]
    stamps = {}
    for source in ("sim", "wall"):
        node = BagRecorderNode(context=rig.context, parameter_overrides=[
            Parameter("path", value=str(tmp_path / source)), Parameter("time_source", value=source)])
        t_before = time.time_ns()
        for m in msgs:
            node._on_message(*m)
        t_after = time.time_ns()
        node.close()
        node.destroy_node()
        with Reader(tmp_path / source) as r:
            stamps[source] = [(c.topic, t) for c, t, _ in r.messages()]
        assert [t for _, t in stamps[source]] == sorted(t for _, t in stamps[source])
        if source == "wall":
            assert all(t_before <= t <= t_after for _, t in stamps[source])
    assert sorted(stamps["sim"]) == sorted([(bags.TOPIC_META, 7 * 10**6), ("/sdfc/trajectory/status", 7 * 10**6),
                                            (bags.TOPIC_CLOCK, 7 * 10**6), ("/sdfc/trajectory/status", 7 * 10**6),
                                            (bus.TOPIC_SENSOR_FRAMES, 8 * 10**6)])
    with pytest.raises(ConfigError, match="time_source must be one of sim, wall"):
        BagRecorderNode(context=rig.context, parameter_overrides=[
            Parameter("path", value=str(tmp_path / "x")), Parameter("time_source", value="gps")])


@pytest.mark.ros
def test_node_parameters_validated_on_set(tmp_path):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter

    sys.path.insert(0, str(SRC.parent / "sdfc_controller"))
    from sdfc_controller.tools.player_node import BagPlayerNode
    from sdfc_controller.tools.recorder_node import BagRecorderNode

    bags.write_runlog(tmp_path / "bag", make_runlog(n_ticks=10))
    rclpy.init()
    try:
        player = BagPlayerNode(parameter_overrides=[Parameter("path", value=str(tmp_path / "bag")),
                                                    Parameter("rate", value=2)])  # an int is accepted
        assert player.rate == 2.0
        bad = player.set_parameters([Parameter("rate", value=-1.0)])[0]  # ROS checks the double range
        assert not bad.successful and "out of range" in bad.reason
        bad = player.set_parameters([Parameter("rate", value=-1)])[0]  # our callback checks ints
        assert not bad.successful and "rate -1 outside [0.0, 1000.0]" in bad.reason
        assert player.rate == 2.0
        assert player.set_parameters([Parameter("rate", value="fast")])[0].reason.startswith("rate must be a")
        assert player.set_parameters([Parameter("rate", value=0.25)])[0].successful and player.rate == 0.25
        assert set(player.publishers_by_topic) == set(bags.bag_info(tmp_path / "bag")["topics"])
        player.destroy_node()
        recorder = BagRecorderNode(parameter_overrides=[Parameter("path", value=str(tmp_path / "rec"))])
        assert not recorder.set_parameters([Parameter("flush_interval_s", value=0.0)])[0].successful
        assert recorder.set_parameters([Parameter("flush_interval_s", value=5)])[0].successful
        assert recorder.recorder.flush_interval_s == 5.0
        recorder.close()
        recorder.destroy_node()
        with pytest.raises(BagError, match="rec: exists already"):
            BagRecorderNode(parameter_overrides=[Parameter("path", value=str(tmp_path / "rec"))])
        with pytest.raises(BagError, match="parameter 'path' is empty"):
            BagRecorderNode()
    finally:
        rclpy.shutdown()
