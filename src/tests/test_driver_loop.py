"""The compiled driver tick loop (sdfc.firmware._driver_loop.c, DriverLoop) against the Python
reference: plan sampling, and a lock-step run over the real wiring harness, bit for bit.

The reference is what driver_node._shm_loop does per tick (PlanBuffer.sample_tick, the newest
dynamics before k, LocalDrivers.home on the first frame, LocalDrivers.step with the Python
JointFirmware); the compiled loop gets the same frames through a HarnessSim in this process and
answers from a thread. Assertions are on values, never on speed."""
import math
import os
import threading
import time

import pytest

from sdfc import description, plan, wiring
from sdfc.firmware import config as fw_config
from sdfc.firmware import kernel, tick_loop
from sdfc.firmware.drivers import LocalDrivers
from sdfc.plant.hall import SECTOR_CODES
from sdfc.trajectory import JointLimits, Trajectory, TrajectoryGenerator

try:
    CMOD = kernel.load()
except kernel.KernelUnavailable as exc:   # pragma: no cover (CI builds it at set-up)
    pytest.skip(f"compiled firmware unavailable: {exc}", allow_module_level=True)

_COUNT = iter(range(1_000_000))
DT = 0.001


@pytest.fixture
def name():
    nm = f"sdfcl_{os.getpid()}_{next(_COUNT)}"
    yield nm
    wiring.unlink(nm)


def _generator():
    return TrajectoryGenerator(JointLimits.from_description())


def _plans(q0):
    """Two plans: a move, and a newer one that supersedes it from 0.3 s on (a new goal)."""
    gen = _generator()
    q1 = [a + 0.15 * (-1) ** i for i, a in enumerate(q0)]
    t1 = gen.plan(gen.make_goal(description.JOINTS, [q1], speed_fraction=0.8), 0.05, q0)
    t2 = gen.plan(gen.make_goal(description.JOINTS, [q0]), 0.3, t1)     # replaces it while moving
    return [(1, t1), (2, t2)]


def test_the_compiled_plan_buffer_samples_the_python_floats():
    q0 = description.load_postures()["home"]
    loop = CMOD.DriverLoop([kernel.make_firmware(fw_config.load("J1"), kernel="compiled")], q0)
    ref = plan.PlanBuffer(q0)
    cp = tick_loop.CompiledPlans(loop, q0)
    plans = _plans(q0)
    assert cp.add(*plans[0]) is True and ref.add(*plans[0]) is True
    assert cp.add(*plans[0]) is False        # not newer: ignored, as PlanBuffer does
    for k in range(0, 1500):
        if k == 250:                         # the second goal arrives before its t_begin
            assert cp.add(*plans[1]) == ref.add(*plans[1])
        assert cp.sample_tick(k) == tuple(ref.sample_tick(k)), k
    late = Trajectory(q0, 0.2)               # a plan for a time already sampled: counted late
    assert cp.add(3, late) and ref.add(3, late)
    assert (cp.plans_received, cp.plans_late, cp.last_plan_id) == (ref.plans_received, ref.plans_late, 3)
    assert cp.sample_tick(1600) == tuple(ref.sample_tick(1600))
    cp.reset()
    ref.reset()
    assert cp.sample_tick(5) == tuple(ref.sample_tick(5)) and cp.plans_received == 0


def test_a_malformed_plan_is_refused():
    q0 = description.load_postures()["home"]
    loop = CMOD.DriverLoop([kernel.make_firmware(fw_config.load("J1"), kernel="compiled")], q0)
    with pytest.raises(ValueError, match="layout"):
        loop.plan_add(1, [0.0, 1.0])
    with pytest.raises(TypeError):
        CMOD.DriverLoop([object()], q0)


def test_row_flags_agree_with_the_module():
    assert (tick_loop.ROW_POST, tick_loop.ROW_HOMED, tick_loop.ROW_REALTIME) == \
        (CMOD.ROW_POST, CMOD.ROW_HOMED, CMOD.ROW_REALTIME)
    assert (CMOD.ROW_FIXED, CMOD.ROW_PER_JOINT) == (tick_loop.ROW_FIXED, 11)


class ToyJoint:
    """A test double of one joint (not the project's plant): winding current and a damped inertia,
    Hall code from the motor angle; enough to close the firmware's loops."""

    def __init__(self, cfg, q0):
        self.cfg = cfg
        self.q, self.qd, self.i = q0, 0.0, 0.0
        self.ktn = cfg.k_t_nm_per_a * cfg.gear_ratio

    def sensors(self):
        th = self.cfg.pole_pairs * self.cfg.gear_ratio * self.q + math.pi / 6
        return SECTOR_CODES[int(math.floor(th / (math.pi / 3))) % 6], abs(self.i)

    def step(self, duty):
        for _ in range(5):
            h = DT / 5
            self.i += (duty * self.cfg.bus_voltage_v - 1.1 * self.i - self.ktn * self.qd) / 0.002 * h
            self.qd += (self.ktn * self.i - 4.0 * self.qd - 0.5 * math.sin(self.q)) / 0.8 * h
            self.q += self.qd * h


def _dynamics(k):
    """Deterministic normalised M_k, G_k of tick k (integers in [-100, 100], as the node sends)."""
    return ([int(40 + 30 * math.sin(0.001 * k + j)) for j in range(7)],
            [int(-60 + 50 * math.cos(0.0007 * k + 2 * j)) for j in range(7)])


def _reference(joints, q0, n_ticks, plans):
    cfgs = {j: fw_config.load(description.JOINTS[j]) for j in joints}
    drivers = LocalDrivers(cfgs, kernel="python")
    toys = {j: ToyJoint(cfgs[j], q0[j]) for j in joints}
    buf = plan.PlanBuffer(q0)
    for p in plans:
        buf.add(*p)
    dyn = {}
    duties_trace, states_trace = [], []
    for k in range(n_ticks):
        halls, currents = [0] * 7, [0.0] * 7
        for j in joints:
            halls[j], currents[j] = toys[j].sensors()
        sp = buf.sample_tick(k)
        older = [t for t in dyn if t < k]
        d = None
        if older:
            d = dyn[max(older)]
            for t in older:
                del dyn[t]
        if not drivers.homed:
            drivers.home(q0, halls)
        duties, states = drivers.step(k, halls, currents, sp, d)
        for j, x in zip(drivers.joint_indices, duties):
            toys[j].step(x)
        if k % 20 == 0:
            dyn[k] = _dynamics(k)
        duties_trace.append(list(duties))
        states_trace.append([(s.q_hall_rad, s.qd_filtered_rad_s, s.i_servo_a, s.i_sdfc_a, s.i_total_a,
                              s.i_measured_a, s.duty, s.status, sp[0][s.joint_index], sp[1][s.joint_index],
                              sp[2][s.joint_index]) for s in states])
    return duties_trace, states_trace


def _tick_thread(loop, q0, events):
    """The driver node's tick thread around ``loop.run`` (events appended to ``events``), started."""
    def run():
        while True:
            ev = loop.run(0.5)
            events.append(ev[0])
            if ev[0] == "new_epoch":
                loop.set_home(q0)
            elif ev[0] in ("stopped", "sim_gone", "idle"):
                return

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _stop(loop, thread, drv) -> list:
    """Stop the tick thread, detach, close the driver's harness; the rows still in the ring."""
    loop.request_stop()
    thread.join(5)
    loop.detach()
    drv.close()
    return list(tick_loop.rows(loop.drain(0.0), loop.row_width))


def _compiled(name, joints, q0, n_ticks, plans):
    cfgs = {j: fw_config.load(description.JOINTS[j]) for j in joints}
    fws = [kernel.make_firmware(cfgs[j], kernel="compiled") for j in joints]
    loop = CMOD.DriverLoop(fws, q0)
    cp = tick_loop.CompiledPlans(loop, q0)
    for p in plans:
        cp.add(*p)
    toys = {j: ToyJoint(cfgs[j], q0[j]) for j in joints}
    events = []
    with wiring.HarnessSim.create(name, n_joints=7, expected=joints) as sim:
        drv = wiring.HarnessDriver.attach(name, joints, timeout_s=5)
        loop.attach(name, joints, 7, drv._slice_s, drv._instance)

        t = _tick_thread(loop, q0, events)
        duties_trace = []
        rows = []
        for k in range(n_ticks):
            halls, currents = [0] * 7, [0.0] * 7
            for j in joints:
                halls[j], currents[j] = toys[j].sensors()
            sim.publish(k, halls, currents)
            duties = sim.wait_duties(timeout_s=10)
            for j in joints:
                toys[j].step(duties[j])
            if k % 20 == 0:
                loop.push_dynamics(k, *_dynamics(k))
            duties_trace.append([duties[j] for j in joints])
            rows += list(tick_loop.rows(loop.drain(0.0), loop.row_width))
        rows += _stop(loop, t, drv)
    return duties_trace, rows, events, loop.counters()


@pytest.mark.parametrize("joints", [[1], list(range(7))], ids=["per-joint J2", "bus J1-J7"])
def test_lock_step_over_the_harness_equals_the_python_loop_bit_for_bit(name, joints):
    q0 = description.load_postures()["home"]
    n = 700
    plans = _plans(q0)
    ref_duties, ref_states = _reference(joints, q0, n, plans)
    duties, rows, events, counters = _compiled(name, joints, q0, n, plans)
    assert events[:2] == ["schedule", "new_epoch"]
    assert duties == ref_duties                      # every duty, to the bit
    assert [r.tick for r in rows] == list(range(n))
    for r, ref in zip(rows, ref_states):
        got = [tuple(r.values[11 * i:11 * i + 11]) for i in range(len(joints))]
        assert got == [tuple(float(x) for x in s) for s in ref], r.tick
    assert rows[0].flags & tick_loop.ROW_HOMED and not rows[1].flags & tick_loop.ROW_HOMED
    assert [r.tick for r in rows if r.flags & tick_loop.ROW_POST] == list(range(0, n, 10))
    assert any(abs(d) > 0.01 for tr in duties for d in tr)     # the loops did something
    assert counters["ticks_missed"] == 0 and counters["rows_lost"] == 0


def test_lock_step_waits_for_the_dynamics_of_the_grid_tick(name):
    """Ticks 1 and 21 must not run before dynamics(0) / dynamics(20) came: run() reports the wait
    every 50 ms (the node repeats its state and warns), and the tick runs once they are there."""
    q0 = description.load_postures()["home"]
    fw = kernel.make_firmware(fw_config.load("J1"), kernel="compiled")
    loop = CMOD.DriverLoop([fw], q0)
    with wiring.HarnessSim.create(name, n_joints=1) as sim:
        drv = wiring.HarnessDriver.attach(name, [0], timeout_s=5)
        loop.attach(name, [0], 1, drv._slice_s, drv._instance)
        seen = []

        def tick_thread():
            while True:
                ev = loop.run(1.0)
                seen.append(ev)
                if ev[0] == "new_epoch":
                    loop.set_home(q0)
                elif ev[0] == "dyn_wait" and ev[2] >= 0.1:
                    loop.push_dynamics(ev[1] - 1, [ev[1]] * 7, [0] * 7)
                elif ev[0] in ("stopped", "idle"):
                    return

        t = threading.Thread(target=tick_thread, daemon=True)
        t.start()
        for k in range(23):
            sim.publish(k, [1], [0.0])
            sim.wait_duties(timeout_s=5)
        loop.request_stop()
        t.join(5)
        loop.detach()
        drv.close()
    waits = [e for e in seen if e[0] == "dyn_wait"]
    assert sorted({e[1] for e in waits}) == [1, 21]
    assert all(e[2] <= 0.1 + 1e-9 for e in waits)     # released as soon as they came
    assert fw.dynamics_updates == 2 and fw.M_k == 21


def _one_joint(j, **configure):
    """(start posture, a compiled DriverLoop for joint j configured with ``configure``, its ToyJoint)."""
    q0 = description.load_postures()["home"]
    cfg = fw_config.load(description.JOINTS[j])
    loop = CMOD.DriverLoop([kernel.make_firmware(cfg, kernel="compiled")], q0)
    if configure:
        loop.configure(**configure)
    return q0, loop, ToyJoint(cfg, q0[j])


def _attach_and_tick(name, loop, j, q0):
    """Attach ``loop`` to harness ``name`` for joint j and start its tick thread: (driver, thread)."""
    drv = wiring.HarnessDriver.attach(name, [j], timeout_s=5)
    loop.attach(name, [j], 7, drv._slice_s, drv._instance)
    return drv, _tick_thread(loop, q0, [])


def test_real_time_rows_carry_the_wake_up_the_release_and_the_work(name):
    """Real time: each row says how late the loop woke against the tick's start (release_ns), how
    long after the sim's publication of the frame (its stamp, written last), and how long its tick
    took to the written answer. The 'sim' here publishes 300 us after each tick's start, and the
    loop sleeps 400 us inside each tick (debug_delay_ns), so wake-up - release >= 300 us and
    work >= 400 us."""
    j = 1
    q0, loop, toy = _one_joint(j, debug_delay_ns=400_000)
    with wiring.HarnessSim.create(name, n_joints=7, mode="realtime", expected=[j]) as sim:
        drv, t = _attach_and_tick(name, loop, j, q0)
        rows = []
        for k in range(60):
            t0 = time.monotonic_ns()
            while time.monotonic_ns() < t0 + 300_000:    # the sim's step before it publishes
                pass
            halls, currents = [0] * 7, [0.0] * 7
            halls[j], currents[j] = toy.sensors()
            sim.publish(k, halls, currents, deadline_ns=t0 + 1_000_000, release_ns=t0)
            time.sleep(0.003)                            # the loop answers within this (400 us of work)
            toy.step(sim.take_duties()[j])
            rows += list(tick_loop.rows(loop.drain(0.0), loop.row_width))
        rows += _stop(loop, t, drv)
    assert len(rows) >= 50 and all(r.flags & tick_loop.ROW_REALTIME for r in rows)
    for r in rows:
        assert r.release_ns > 0 and r.lateness_ns - r.release_ns >= 300_000, r
        assert r.work_ns >= 400_000, r


def test_frames_published_ahead_are_acted_on_at_the_ticks_start_not_before(name):
    """Real time with a duty window: the sim publishes tick k's frames before the tick starts
    (release_ns R_k, 700 us after the publication); the loop sleeps to R_k on its own clock and
    only then ticks, so every row's wake-up is at or after R_k (lateness >= 0; a loop acting on
    publication would be 700 us early) and its release latency is measured from R_k. Then a sim
    that publishes late (2 ms after R_k): the loop, asleep to its predicted next tick, falls back
    to the sim's post and still answers every tick."""
    j = 2
    q0, loop, toy = _one_joint(j)
    with wiring.HarnessSim.create(name, n_joints=7, mode="realtime", expected=[j]) as sim:
        drv, t = _attach_and_tick(name, loop, j, q0)
        rows, answered = [], 0
        for k in range(60):
            late_sim = k >= 40
            r_k = time.monotonic_ns() + (-2_000_000 if late_sim else 700_000)
            halls, currents = [0] * 7, [0.0] * 7
            halls[j], currents[j] = toy.sensors()
            sim.publish(k, halls, currents, deadline_ns=r_k + 300_000, release_ns=r_k)
            time.sleep(0.003)
            toy.step(sim.take_duties()[j])
            answered += wiring.inspect(name)["joints"][j]["duty_tick"] == k
            rows += list(tick_loop.rows(loop.drain(0.0), loop.row_width))
        rows += _stop(loop, t, drv)
    assert answered == 60
    ahead = [r for r in rows if r.tick < 40]
    assert len(ahead) >= 35
    for r in ahead:   # (no upper bound: how soon it wakes after R_k is the machine's, not the loop's)
        assert r.lateness_ns >= 0 and r.release_ns == r.lateness_ns, r
    for r in rows:
        if r.tick >= 40:             # published 2 ms after its start: acted on publication
            assert r.lateness_ns >= 2_000_000 and r.release_ns < r.lateness_ns, r


def test_the_output_blocks_give_what_the_rows_give():
    """driver_node's output thread handles a drained block with numpy: its telemetry rows and
    status words equal the per-row methods', and TelemetryBatches cuts the blocks into the same
    batches (packed to the bit) as appending row by row does, whatever the block sizes."""
    import array
    import random

    import numpy as np

    from sdfc import bus

    rnd = random.Random(5)
    idx = [1, 4]
    width = tick_loop.ROW_FIXED + 11 * len(idx)
    rows_f = []
    for k in range(173):
        r = [float(k), rnd.uniform(0, 1e6), float(rnd.choice([1, 4, 5])), 2.0, rnd.uniform(0, 1e5), 900.0]
        for _ in idx:
            r += [rnd.uniform(-3, 3) * 10 ** rnd.randint(-9, 2) for _ in range(7)]
            r += [float(rnd.randrange(0, 1 << 12))]
            r += [rnd.uniform(-2, 2) for _ in range(3)]
        rows_f.append(r)
    buf = np.array(rows_f).tobytes()
    a = tick_loop.block(buf, width)
    ref = list(tick_loop.rows(buf, width))
    assert a.shape == (173, width)
    assert tick_loop.telemetry_block(a, idx).tolist() == [r.telemetry_row(idx) for r in ref]
    assert tick_loop.status_columns(a, len(idx)).tolist() == [[r.status(i) for i in range(len(idx))] for r in ref]
    assert all(tick_loop.row_at(a, i) == r for i, r in enumerate(ref))

    n_rows = 50
    batches = tick_loop.TelemetryBatches(n_rows)
    got, want, pending = [], [], []
    s = 0
    while s < len(ref):
        n = rnd.randint(1, 23)
        got += batches.add(tick_loop.telemetry_block(a[s:s + n], idx))
        for r in ref[s:s + n]:
            pending.append(r.telemetry_row(idx))
            if len(pending) >= n_rows:
                want.append(pending)
                pending = []
        s += n
    tail = batches.flush()
    assert len(got) == len(want) == 3 and batches.flush() is None
    for g, w in zip(got + [tail], want + [pending]):
        assert g.tobytes() == array.array("d", bus.pack_batch(w)).tobytes()
