"""The shared-memory wiring harness (sdfc.wiring): layout, lock-step, real-time safety, epochs,
clean-up, errors. Sims and drivers run in forked processes where it matters; every assertion is
on behaviour (ticks, stamps, counters), never on speed."""
import math
import multiprocessing as mp
import os
import struct
import time

import pytest

from sdfc import wiring
from sdfc.errors import ConfigError, SdfcError, WiringError, WiringTimeout

CTX = mp.get_context("fork")
_COUNT = iter(range(1_000_000))


def _ours(name):
    return sorted(f for f in os.listdir("/dev/shm") if f == name or f.startswith(f"sem.{name}."))


@pytest.fixture
def name():
    """A fresh harness name; after the test nothing of it may be left in /dev/shm."""
    nm = f"sdfct_{os.getpid()}_{next(_COUNT)}"
    yield nm
    left = _ours(nm)
    wiring.unlink(nm)
    assert left == [], f"leaked: {left}"


@pytest.fixture
def procs():
    """Processes started by a test; killed (by their own pid) if still alive at the end."""
    started = []
    yield started
    for p in started:
        if p.is_alive():
            p.kill()
        p.join(5)


def _start(procs, target, *args):
    p = CTX.Process(target=target, args=args, daemon=True)
    p.start()
    procs.append(p)
    return p


# --- deterministic plant and drivers ----------------------------------------------------------------
def frames_of(k, prev_duties):
    """Sensor frames of tick k, closed over the previous tick's duties (so the order matters)."""
    halls = [(3 * k + j) % 8 for j in range(len(prev_duties))]
    currents = [math.sin(0.013 * k + j) * 2.5 + 0.37 * prev_duties[j] for j in range(len(prev_duties))]
    return halls, currents


class Firmware:
    """A stateful per-joint law: an integrator over every frame it sees, in order."""

    def __init__(self, j):
        self.j = j
        self.s = 0.0

    def tick(self, k, hall, current):
        self.s = 0.98 * self.s + current * 1e-2 + hall * 1e-3
        return math.tanh(self.s + 0.1 * self.j - 1e-4 * k)


def reference_trace(n_joints, n_ticks):
    fws = [Firmware(j) for j in range(n_joints)]
    duties = [0.0] * n_joints
    out = []
    for k in range(n_ticks):
        halls, cur = frames_of(k, duties)
        duties = [fws[j].tick(k, halls[j], cur[j]) for j in range(n_joints)]
        out.append(struct.pack(f"{n_joints}d", *duties))
    return out


def driver_main(name, joints, slow_s=0.0, max_s=30.0, constant=None):
    """A driver process: answers every frame with Firmware (or ``constant``), re-homes on a new
    epoch, exits when the sim closes (or after ``max_s``)."""
    drv = wiring.HarnessDriver.attach(name, joints, timeout_s=10)
    idx = [wiring.joint_index(j) for j in joints]
    fws = [Firmware(j) for j in idx]
    end = time.monotonic() + max_s
    while time.monotonic() < end:
        f = drv.wait_frame(0.05)
        if f is None:
            if not drv.connected:
                break
            continue
        if f.new_epoch:
            fws = [Firmware(j) for j in idx]
        if constant is not None:
            duties = [constant] * len(idx)
        else:
            duties = [fw.tick(f.tick, f.hall_codes[n], f.currents_a[n]) for n, fw in enumerate(fws)]
        if slow_s:
            time.sleep(slow_s)
        drv.answer(duties)
    drv.close()


def lockstep_sim_main(name, n_joints, n_ticks, conn):
    sim = wiring.HarnessSim.create(name, n_joints=n_joints)
    try:
        sim.wait_attached(timeout_s=20)
        duties = [0.0] * n_joints
        trace = []
        for k in range(n_ticks):
            halls, cur = frames_of(k, duties)
            sim.publish(k, halls, cur)
            duties = list(sim.wait_duties(timeout_s=20))
            trace.append(struct.pack(f"{n_joints}d", *duties))
        conn.send((trace, sim.counters()))
    finally:
        sim.close()


# --- layout -----------------------------------------------------------------------------------------
def test_layout_round_trip_at_the_documented_offsets(name):
    with wiring.HarnessSim.create(name, n_joints=3, hold_ticks=7, driver_timeout_ms=33) as sim:
        with wiring.HarnessDriver.attach(name, ["J2", "J3"], timeout_s=2) as drv:
            t0 = time.monotonic_ns()
            sim.publish(41, [5, 0, 7], [1.25, -2.5, 1e-300])
            t1 = time.monotonic_ns()
            f = drv.wait_frame(2)
            assert (f.tick, f.epoch, f.mode, f.new_epoch) == (41, 1, "lockstep", True)
            assert t0 <= f.published_ns <= t1               # the publication's stamp (a driver's release is from it)
            assert f.hall_codes == [0, 7] and f.currents_a == [-2.5, 1e-300]
            drv.answer([-1.0, 0.1 + 0.2])
            with open(f"/dev/shm/{name}", "rb") as fh:
                raw = fh.read()
            assert len(raw) == wiring.layout_size(3) == 128 + 128 * 3
            magic, version, n, seq, epoch, tick, mode, state, pid, hold = struct.unpack_from("=IHHQQQIIII", raw, 0)
            assert (magic, version, n, epoch, tick, mode, state, pid, hold) == (
                wiring.MAGIC, wiring.LAYOUT_VERSION, 3, 1, 41, 0, 1, os.getpid(), 7)
            assert raw[:4] == b"SDFW" and seq % 2 == 0
            assert struct.unpack_from("=Q", raw, 64)[0] == 33_000_000
            assert struct.unpack_from("=Q", raw, 48)[0] == f.published_ns    # H_SIM_HEARTBEAT
            assert struct.unpack_from("=QQ", raw, 56) == (0, 33_000_000)     # H_DEADLINE: lock-step
            assert struct.unpack_from("=Q", raw, 80)[0] == 0 == f.release_ns   # H_RELEASE: lock-step
            for j, (h, c) in enumerate([(5, 1.25), (0, -2.5), (7, 1e-300)]):
                s = wiring.sim_record(j)
                assert s == 128 + 64 * j
                assert struct.unpack_from("=QdiI", raw, s) == (41, c, h, 1)   # safe: nothing applied yet
                assert struct.unpack_from("=I", raw, s + 60)[0] == h | 1 << 28    # Hall history: this tick's code, 1 known
            for j, duty in [(1, -1.0), (2, 0.1 + 0.2)]:
                r = wiring.driver_record(j, 3)
                assert r == 128 + 64 * (3 + j)
                dseq, dtick, depoch, d = struct.unpack_from("=QQQd", raw, r)
                assert (dseq % 2, dtick, depoch, d) == (0, 41, 1, duty)
                assert struct.unpack_from("=II", raw, r + 40) == (os.getpid(), 1)   # pid, wake = lowest joint
            assert struct.unpack_from("=I", raw, wiring.driver_record(0, 3) + 40)[0] == 0   # J1: no driver
            duties = sim.wait_duties(timeout_s=2, joints=["J2", "J3"])
            assert duties == [0.0, -1.0, 0.1 + 0.2]
            snap = wiring.inspect(name)
            assert snap["tick"] == 41 and snap["joints"][2]["duty"] == 0.1 + 0.2
            assert snap["joints"][1]["hall_code"] == 0 and snap["joints"][1]["driver_pid"] == os.getpid()


# --- lock-step --------------------------------------------------------------------------------------
@pytest.mark.timeout(120)
def test_lockstep_across_processes_is_bit_identical_to_in_process(name, procs):
    n, ticks = 7, 300
    rx, tx = CTX.Pipe(duplex=False)
    sim_p = _start(procs, lockstep_sim_main, name, n, ticks, tx)
    for joints in (["J1", "J2", "J3"], ["J4"], ["J5"], ["J6"], ["J7"]):   # one bus driver + four per-joint
        _start(procs, driver_main, name, joints)
    assert rx.poll(90), "the sim process sent nothing"
    trace, counters = rx.recv()
    sim_p.join(20)
    for p in procs:
        p.join(20)
    assert sim_p.exitcode == 0
    assert [p.exitcode for p in procs] == [0] * len(procs)        # drivers left when the sim closed
    assert trace == reference_trace(n, ticks)                       # bit for bit
    assert all(c["lockstep_timeouts"] == 0 and c["stale_duties"] == 0 for c in counters)


def test_a_missing_driver_times_out_naming_the_joint(name):
    with wiring.HarnessSim.create(name, n_joints=3) as sim:
        with wiring.HarnessDriver.attach(name, ["J1", "J3"], timeout_s=2) as drv:
            sim.publish(0, [1, 2, 3], [0.0, 0.0, 0.0])
            drv.wait_frame(2)
            drv.answer([0.5, -0.5])
            with pytest.raises(WiringTimeout) as exc:
                sim.wait_duties(timeout_s=0.2)
            assert exc.value.joints == ["J2"] and exc.value.tick == 0
            assert "J2 (no driver attached)" in str(exc.value) and "tick 0" in str(exc.value)
            assert sim.counters()[1]["lockstep_timeouts"] == 1
            with wiring.HarnessDriver.attach(name, "J2", timeout_s=2) as late:   # it comes after all
                f = late.wait_frame(2)
                assert f.tick == 0 and f.new_epoch
                late.answer([0.25])
                assert sim.wait_duties(timeout_s=2) == [0.5, 0.25, -0.5]


@pytest.mark.timeout(60)
def test_driver_before_sim_and_driver_restart_mid_run(name, procs):
    first = _start(procs, driver_main, name, ["J2"], 0.0, 30.0, 0.125)   # starts before the sim exists
    time.sleep(0.2)
    with wiring.HarnessSim.create(name, n_joints=2, expected=["J2"]) as sim:
        sim.wait_attached(timeout_s=10)
        for k in range(50):
            sim.publish(k, [1, 1], [0.0, 0.0])
            assert sim.wait_duties(timeout_s=10)[1] == 0.125
        first.kill()
        first.join(5)
        sim.publish(50, [1, 1], [0.0, 0.0])
        with pytest.raises(WiringTimeout, match=r"J2 \(driver pid \d+, process gone"):
            sim.wait_duties(timeout_s=0.1)
        _start(procs, driver_main, name, ["J2"], 0.0, 30.0, -0.25)          # restarted
        assert sim.wait_duties(timeout_s=10)[1] == -0.25                   # answers the pending tick
        for k in range(51, 80):
            sim.publish(k, [1, 1], [0.0, 0.0])
            assert sim.wait_duties(timeout_s=10)[1] == -0.25
        assert wiring.inspect(name)["joints"][1]["attaches"] == 2


def test_the_hall_history_gives_a_late_driver_the_codes_of_the_ticks_it_missed(name):
    """The sim record keeps each joint's last HALL_HISTORY_TICKS codes; a driver that reads tick k
    after missing ticks gets theirs, oldest first, as far as the history reaches. A tick published
    again is not shifted in twice; a jump in ticks or a reset starts the history over."""
    codes = [1, 3, 2, 6, 4, 5] * 3
    assert wiring.HALL_HISTORY_TICKS == 9
    with wiring.HarnessSim.create(name, n_joints=2) as sim, wiring.HarnessDriver.attach(name, ["J1", "J2"], 2) as drv:
        for k, c in enumerate(codes[:13]):
            sim.publish(k, [c, 7 - c], [0.0, 0.0])
        sim.publish(12, [codes[12], 7 - codes[12]], [0.0, 0.0])      # the same tick again (lock-step repeat)
        f = drv.wait_frame(2)
        assert f.tick == 12
        assert f.missed_hall_codes(0, 4) == codes[9:12]               # ticks 9, 10, 11
        assert f.missed_hall_codes(1, 4) == [7 - c for c in codes[9:12]]
        n = wiring.HALL_HISTORY_TICKS - 1
        assert f.missed_hall_codes(0, 50) == codes[12 - n:12]         # no further back than the history
        assert f.missed_hall_codes(0, 1) == []
        sim.publish(20, [4, 4], [0.0, 0.0])                           # ticks 13..19 never published
        f = drv.wait_frame(2)
        assert f.missed_hall_codes(0, 8) == []                        # nothing known before a gap
        sim.publish(21, [5, 5], [0.0, 0.0])
        assert drv.wait_frame(2).missed_hall_codes(0, 3) == [4]
        sim.reset_epoch()
        sim.publish(0, [2, 2], [0.0, 0.0])
        f = drv.wait_frame(2)
        assert f.missed_hall_codes(0, 5) == [] and f.hall_history[0] & 7 == 2


def test_a_driver_knows_whether_another_had_its_wires_before(name):
    """``rejoined``: the first driver of a joint on a harness is fresh; one attaching after it (a
    restart) is not, and re-homes on the last joint state instead of the start posture."""
    with wiring.HarnessSim.create(name, n_joints=3):
        with wiring.HarnessDriver.attach(name, ["J1", "J2"], 2) as first:
            assert not first.rejoined
        with wiring.HarnessDriver.attach(name, "J3", 2) as other:
            assert not other.rejoined               # J3 never had a driver
        with wiring.HarnessDriver.attach(name, "J2", 2) as again:
            assert again.rejoined


def test_a_new_epoch_ignores_stale_duties_and_the_driver_follows_it(name):
    with wiring.HarnessSim.create(name, n_joints=1) as sim, wiring.HarnessDriver.attach(name, "J1", 2) as drv:
        sim.publish(5, [3], [1.0])
        f = drv.wait_frame(2)
        assert (f.epoch, f.tick) == (1, 5)
        assert sim.reset_epoch() == 2
        sim.publish(5, [3], [1.0])            # the same tick number again, after a reset
        drv.answer([0.75])                    # answers the frame it read: epoch 1
        with pytest.raises(WiringTimeout):
            sim.wait_duties(timeout_s=0.1)
        assert sim.counters()[0]["stale_duties"] == 1
        f = drv.wait_frame(2)
        assert (f.epoch, f.tick, f.new_epoch) == (2, 5, True)
        drv.answer([-0.75])
        assert sim.wait_duties(timeout_s=2) == [-0.75]
        sim.publish(6, [3], [1.0])
        f = drv.wait_frame(2)
        assert (f.epoch, f.tick, f.new_epoch) == (2, 6, False)


def test_a_driver_follows_a_restarted_sim(name):
    sim = wiring.HarnessSim.create(name, n_joints=1)
    drv = wiring.HarnessDriver.attach(name, "J1", 2)
    try:
        sim.publish(0, [1], [0.0])
        assert drv.wait_frame(2).tick == 0
        sim.close()
        assert drv.wait_frame(0.5) is None and not drv.connected
        sim = wiring.HarnessSim.create(name, n_joints=1)
        sim.publish(0, [2], [0.5])
        f = drv.wait_frame(5)
        assert f is not None and drv.connected and f.new_epoch and f.hall_codes == [2]
        drv.answer([0.5])
        assert sim.wait_duties(2) == [0.5]
    finally:
        drv.close()
        sim.close()


# --- real time --------------------------------------------------------------------------------------
def _realtime_run(sim, n_ticks, on_tick=None):
    """The sim's real-time loop; returns [(k_prev, duties, safe)] per step."""
    clock = wiring.TickClock()
    rec = []
    halls = [1] * sim.n_joints
    cur = [0.0] * sim.n_joints
    sim.publish(0, halls, cur, deadline_ns=clock.deadline_ns - clock.period_ns)
    for k in range(1, n_ticks + 1):
        clock.wait()
        duties = sim.take_duties()
        rec.append((k - 1, list(duties), sim.safe))
        sim.publish(k, halls, cur, deadline_ns=clock.tick_deadline_ns)
        if on_tick is not None and on_tick(k):
            break
    return rec


def test_a_driver_acts_on_frames_published_ahead_at_the_ticks_start(name):
    """Real time with the frames published before their tick starts (release_ns, 800 us later):
    wait_frame returns no earlier than the release, on the driver's own clock; the next call
    sleeps to the predicted next tick (release + 1 ms) and, the sim being late there, still
    returns that frame on its publication."""
    with wiring.HarnessSim.create(name, n_joints=2, mode="realtime") as sim:
        with wiring.HarnessDriver.attach(name, ["J1"], timeout_s=2) as drv:
            for k in range(20):
                r_k = time.monotonic_ns() + 800_000
                sim.publish(k, [1, 1], [0.0, 0.0], deadline_ns=r_k + 200_000, release_ns=r_k)
                f = drv.wait_frame(1.0)
                t = time.monotonic_ns()
                assert f is not None and f.tick == k and f.release_ns == r_k
                assert t >= r_k, (k, t - r_k)               # not before the tick's start
                drv.answer([0.0])
                time.sleep(0.0015)                         # the next frame comes after its predicted start
            assert sim.take_duties()[0] == 0.0 and sim.counters()[0]["late_ticks"] == 0
            with open(f"/dev/shm/{name}", "rb") as fh:
                assert struct.unpack_from("=Q", fh.read(), 80)[0] == r_k   # H_RELEASE


@pytest.mark.timeout(60)
def test_a_killed_driver_brings_its_joints_to_duty_zero_within_hold_ticks(name, procs):
    N = 10
    with wiring.HarnessSim.create(name, n_joints=2, mode="realtime", hold_ticks=N, driver_timeout_ms=200) as sim:
        _start(procs, driver_main, name, ["J1"], 0.0, 30.0, 0.5)
        victim = _start(procs, driver_main, name, ["J2"], 0.0, 30.0, -0.5)
        sim.wait_attached(timeout_s=10)
        killed_at = []

        def on_tick(k):
            if k == 300:
                victim.kill()
                victim.join(5)
                killed_at.append(sim.tick)        # no duty can be stamped later than this
            return bool(killed_at) and sim.tick > killed_at[0] + 3 * N and sim.counters()[1]["driver_losses"]

        rec = _realtime_run(sim, 20_000, on_tick)
        k_dead = killed_at[0]
        after = [(k, d[1], s[1]) for k, d, s in rec if k > k_dead + N]
        assert after, "the loop stopped too early"
        assert all(d == 0.0 and s for _, d, s in after)              # shorted windings, the safe state
        assert any(d[1] == -0.5 for k, d, _ in rec if k <= k_dead)  # it was driving before
        c = sim.counters()
        assert c[1]["driver_losses"] >= 1 and c[1]["lost_ticks"] + c[1]["missing_ticks"] > 0
        assert any(d[0] == 0.5 for k, d, _ in rec if k > k_dead + N)   # the other joint is still driven
        assert set(c[1]) == {"joint", "safe", "driver_pid", *wiring.COUNTERS}   # timing counters only


@pytest.mark.timeout(60)
def test_a_slow_driver_gives_counted_late_duties_and_the_sim_keeps_ticking(name, procs):
    with wiring.HarnessSim.create(name, n_joints=2, mode="realtime", hold_ticks=50, driver_timeout_ms=200) as sim:
        _start(procs, driver_main, name, ["J1"], 0.0, 30.0, 0.5)
        _start(procs, driver_main, name, ["J2"], 0.003, 30.0, -0.5)    # 3 ms per answer
        sim.wait_attached(timeout_s=10)
        rec = _realtime_run(sim, 400)
        assert sim.tick == 400 and len(rec) == 400                  # never waited for the drivers
        c = sim.counters()
        assert c[1]["late_ticks"] > 0
        assert any(d[1] == -0.5 and not s[1] for _, d, s in rec)    # held, not zeroed
        snap = wiring.inspect(name)
        assert snap["joints"][1]["frames_skipped"] > 0               # the slow one skipped ticks
        assert snap["joints"][1]["late_ticks"] == c[1]["late_ticks"]  # the drivers see the counts too
        assert [j["hall_code"] for j in snap["joints"]] == [1, 1]    # the sensor wires untouched


def _torn_writer(name, seconds):
    drv = wiring.HarnessDriver.attach(name, "J1", 5)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        f = drv.wait_frame(0.05)
        if f is not None:
            drv.answer([math.sin(f.tick)])          # the duty tells which tick it answers
    drv.close()


@pytest.mark.timeout(60)
def test_no_torn_frames_or_duties_under_contention(name, procs):
    with wiring.HarnessSim.create(name, n_joints=2, mode="realtime", hold_ticks=10**4, driver_timeout_ms=5000) as sim:
        p = _start(procs, _torn_writer, name, 1.0)
        sim.wait_attached(["J1"], timeout_s=10)
        checked = 0
        end = time.monotonic() + 0.8
        k = 0
        while time.monotonic() < end:             # as fast as it goes: writers and readers collide
            sim.publish(k, [k % 8, (k + 1) % 8], [float(k), -float(k)])
            sim.take_duties()
            t = sim._new_tick[0]
            if t >= 0:
                assert sim._new_duty[0] == math.sin(t)
                checked += 1
            k += 1
        p.join(10)
        assert checked > 0


def test_the_driver_reads_whole_frames(name):
    """Reader side of the seqlock: a frame is all of one tick or not returned."""
    with wiring.HarnessSim.create(name, n_joints=7) as sim, wiring.HarnessDriver.attach(name, list(range(7)), 2) as drv:
        for k in range(2000):
            sim.publish(k, [k % 8] * 7, [float(k)] * 7)
            f = drv.wait_frame(1)
            assert f.tick == k and f.currents_a == [float(k)] * 7 and f.hall_codes == [k % 8] * 7


# --- clean-up ---------------------------------------------------------------------------------------
def _create_and_hang(name, ready):
    wiring.HarnessSim.create(name, n_joints=2)
    ready.set()
    time.sleep(60)


def test_a_killed_sim_leaves_a_stale_harness_that_the_next_create_replaces(name, procs):
    ready = CTX.Event()
    p = _start(procs, _create_and_hang, name, ready)
    assert ready.wait(10)
    with pytest.raises(WiringError, match="in use by the simulator with pid"):
        wiring.HarnessSim.create(name, n_joints=2)
    p.kill()
    p.join(5)
    assert _ours(name)                                  # SIGKILL: nobody could unlink
    with wiring.HarnessSim.create(name, n_joints=3) as sim:   # stale: replaced
        assert sim.n_joints == 3 and wiring.inspect(name)["sim_pid"] == os.getpid()
    assert _ours(name) == []


def test_a_killed_driver_leaves_nothing_after_the_sim_closes(name, procs):
    with wiring.HarnessSim.create(name, n_joints=1) as sim:
        p = _start(procs, driver_main, name, ["J1"], 0.0, 30.0, 0.5)
        sim.wait_attached(timeout_s=10)
        sim.publish(0, [1], [0.0])
        assert sim.wait_duties(10) == [0.5]
        p.kill()
        p.join(5)
    assert _ours(name) == []


# --- errors -----------------------------------------------------------------------------------------
def test_bad_arguments_raise_clear_errors(name):
    for bad in ("", "a/b", "-x", "x" * 64, 3):
        with pytest.raises(ConfigError, match="wiring harness name"):
            wiring.HarnessSim.create(bad)
    with pytest.raises(ConfigError, match="n_joints 8"):
        wiring.HarnessSim.create(name, n_joints=8)
    with pytest.raises(ConfigError, match="mode 'fast'"):
        wiring.HarnessSim.create(name, mode="fast")
    with pytest.raises(ConfigError, match="hold_ticks -1"):
        wiring.HarnessSim.create(name, hold_ticks=-1)
    with pytest.raises(ConfigError, match="driver_timeout_ms 0"):
        wiring.HarnessSim.create(name, driver_timeout_ms=0)
    with pytest.raises(ConfigError, match="joint 'J9'"):
        wiring.HarnessDriver.attach(name, ["J9"], timeout_s=0)
    with pytest.raises(ConfigError, match="twice"):
        wiring.HarnessDriver.attach(name, ["J1", 0], timeout_s=0)
    with pytest.raises(WiringTimeout, match="no simulator created it") as exc:
        wiring.HarnessDriver.attach(name, ["J2"], timeout_s=0.05)
    assert exc.value.joints == ["J2"]
    with wiring.HarnessSim.create(name, n_joints=2) as sim:
        with pytest.raises(WiringError, match="in use"):
            wiring.HarnessSim.create(name)
        with pytest.raises(ConfigError, match="joint 'J3'"):
            wiring.HarnessDriver.attach(name, ["J3"], timeout_s=1)        # the harness has 2 joints
        with pytest.raises(ConfigError, match="Hall code 8 of J2"):
            sim.publish(0, [1, 8], [0.0, 0.0])
        with pytest.raises(ConfigError, match="1 Hall codes"):
            sim.publish(0, [1], [0.0, 0.0])
        with pytest.raises(WiringError, match="before the first publish"):
            sim.wait_duties(0.01)
        with wiring.HarnessDriver.attach(name, "J1", 1) as drv:
            with pytest.raises(WiringError, match="J1 is already driven"):
                wiring.HarnessDriver.attach(name, "J1", 1)
            with pytest.raises(WiringError, match="before any frame"):
                drv.answer([0.0])
            sim.publish(0, [1, 1], [0.0, 0.0])
            drv.wait_frame(1)
            for bad in (1.5, float("nan"), -math.inf):
                with pytest.raises(ConfigError, match="of J1 is not in"):
                    drv.answer([bad])
            with pytest.raises(ConfigError, match="2 duties for 1 joints"):
                drv.answer([0.0, 0.0])
    assert issubclass(WiringTimeout, WiringError) and issubclass(WiringError, SdfcError)


def test_default_name_follows_the_ros_domain(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "17")
    assert wiring.default_name() == "sdfc_wiring_17"
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert wiring.default_name() == "sdfc_wiring_0"
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID"):
        wiring.default_name()


# --- real-time helpers ------------------------------------------------------------------------------
def test_lateness_stats_percentiles_and_counts():
    st = wiring.LatenessStats(late_us=100, missed_us=1000)
    for us in list(range(1, 101)) + [150, 5000, 250_000]:
        st.record(us * 1000)
    st.record(-5)                                       # early: counted as 0
    s = st.summary()
    assert s["ticks"] == 104 and s["late"] == 3 and s["missed"] == 2 and s["max_us"] == 250_000
    assert s["p50_us"] == 52 and s["p99_us"] == 5050     # upper edges of the 1 us and 50 us bins
    assert st.diagnostic_values("tick_work") == {"tick_work_p50_us": "52", "tick_work_p99_us": "5050",
                                                 "tick_work_max_us": "250000"}
    assert wiring.LatenessStats().diagnostic_values("x") == {}   # nothing recorded: no keys
    other = wiring.LatenessStats(late_us=100, missed_us=1000)
    other.record(10_000_000)                            # 10 ms: late and missed
    st.merge(other)
    assert st.count == 105 and st.missed == 3
    assert wiring.LatenessStats().summary()["p99_us"] == 0.0
    with pytest.raises(ConfigError):
        wiring.LatenessStats(late_us=2000, missed_us=1000)


def test_sim_counters_from_another_thread_survive_a_close_meanwhile(name):
    """A driver node's /diagnostics timer reads sim_counters while its tick thread may close the
    harness (shutdown): a closed harness gives [], never a released-memoryview error."""
    with wiring.HarnessSim.create(name, n_joints=2, mode="realtime"):
        drv = wiring.HarnessDriver.attach(name, ["J1"], timeout_s=2)
        assert [c["joint"] for c in drv.sim_counters()] == ["J1"]
        m = drv._m
        m.close()                      # the views released under a reader that still holds them
        assert drv.sim_counters() == []
        drv._m, drv._connected = None, False
        assert drv.sim_counters() == []


def test_lateness_stats_record_many_equals_recording_one_by_one():
    import random

    rnd = random.Random(2)
    values = [rnd.choice([-5, 0, 999, 1000, 1_999_999, 2_000_000, 99_999_999, 100_000_000, 3 * 10**9])
              if rnd.random() < 0.2 else int(rnd.expovariate(1 / 300_000)) for _ in range(5000)]
    one, many = wiring.LatenessStats(), wiring.LatenessStats()
    for v in values:
        one.record(v)
    for s in range(0, len(values), 37):
        many.record_many([float(v) for v in values[s:s + 37]])
    many.record_many([])
    assert many._bins == one._bins
    assert (many.count, many.late, many.missed, many.max_ns) == (one.count, one.late, one.missed, one.max_ns)
    assert many.summary() == one.summary()


def test_tick_clock_keeps_absolute_deadlines_and_counts_missed_ticks():
    clock = wiring.TickClock(period_ns=1_000_000)
    first = clock.deadline_ns
    for _ in range(5):
        assert clock.wait() >= 0
    periods = (clock.deadline_ns - first) // 1_000_000
    assert clock.deadline_ns == first + periods * 1_000_000            # on the grid
    assert clock.ticks == 5 and periods == 5 + clock.missed            # a loaded machine may skip some
    assert (clock.tick_deadline_ns - first) % 1_000_000 == 0 and clock.tick_deadline_ns < clock.deadline_ns
    missed = clock.missed
    time.sleep(0.006)                                   # a stall of > 5 periods
    late = clock.wait()
    assert late >= 5_000_000 and clock.missed >= missed + 5
    assert (clock.deadline_ns - first) % 1_000_000 == 0  # still on the grid, no burst to catch up
    with pytest.raises(ConfigError):
        wiring.TickClock(period_ns=0)


def _probe_realtime(conn):
    import gc
    line = wiring.try_realtime(10)
    wiring.freeze_gc()
    with wiring.gc_paused():
        off = gc.isenabled()
    conn.send((line, off, gc.isenabled(), os.sched_getscheduler(0)))


def test_try_realtime_says_what_was_granted_and_gc_helpers(procs):
    rx, tx = CTX.Pipe(duplex=False)
    _start(procs, _probe_realtime, tx)               # never change the test process's scheduling
    assert rx.poll(20)
    line, during, after, policy = rx.recv()
    assert "\n" not in line and ("SCHED_FIFO priority 10 granted" in line) == (policy == os.SCHED_FIFO)
    assert "refused" in line or policy == os.SCHED_FIFO
    assert "timer slack 1 ns" in line or "timer slack unchanged" in line
    assert during is False and after is True
    with pytest.raises(ConfigError):
        wiring.try_realtime(1000)
