"""The plant's fast paths give exactly what the per-joint models and plain MuJoCo give.

ArmPlant.step / sensor_frames run the models' equations inlined (src/sdfc/plant/arm.py); these
tests hold them against the models themselves (motor.py, friction.py, hall.py,
current_sensor.py), bit for bit, and check the contact guard (contact_guard.py) that skips
MuJoCo's collision detection: its bound is a true bound, and skipping changes nothing. Each
test runs on both hot paths (``kernel``: the compiled one of sdfc/plant/kernel.py, skipped with
the reason only where it cannot be built, and the Python reference).
test_plant_reference.py holds a fixed run against a recorded reference (by tolerance: last bits
differ between CPUs); test_plant_kernel.py compares the two paths directly.
"""
import math
import random
import struct

import mujoco
import numpy as np
import pytest

from sdfc.plant import ArmPlant, PlantParams
from sdfc.plant import arm as arm_module
from sdfc.plant import kernel as plant_kernel
from sdfc.plant.arm import SensorFrame
from sdfc.plant.contact_guard import ContactGuard
from sdfc.plant.current_sensor import CurrentSensor
from sdfc.plant.friction import JointFriction
from sdfc.plant.hall import SECTOR_CODES, HallSensor
from sdfc.plant.motor import BldcMotor
from sdfc.plant.params import TICK_S


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


@pytest.fixture(params=["python", "compiled"])
def kernel(request):
    """The plant's hot path under test."""
    if request.param == "compiled":
        try:
            plant_kernel.load()
        except plant_kernel.KernelUnavailable as exc:
            pytest.skip(f"compiled plant kernel unavailable here: {exc}")
    return request.param


def assert_ran(plant, kernel):
    """The compiled kernel did the ticks and frame reads (it hands back only rare cases)."""
    if kernel == "compiled":
        counts = plant._kernel.counts()
        assert counts["step"] > 0 and counts["step_python"] == 0 and counts["frames_python"] == 0, counts
    else:
        assert plant.kernel == "python"


def duties(n, seed):
    """Piecewise-constant random duties: rest, sticking, moderate, full (current limit), clipped."""
    rng = random.Random(seed)
    out = [[0.0] * 7 for _ in range(n)]
    for j in range(7):
        k = 0
        while k < n:
            length = rng.randint(20, 300)
            v = rng.choice((0.0, 0.03, -0.05, 0.3, -0.4, 1.0, -1.0, 1.7, -2.5))
            for t in range(k, min(n, k + length)):
                out[t][j] = v
            k += length
    return out


def unit_noise(seed):
    """The plant's sensor noise stream, regenerated from its documented seeding (second spawn)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[1])
    while True:
        yield from rng.standard_normal((1024, 7)).tolist()


@pytest.mark.parametrize("variant", ["base", "no_ripple_no_limit"])
def test_step_and_frames_are_the_per_joint_models_bit_for_bit(variant, kernel):
    p = PlantParams.load()
    if variant != "base":
        p = p.with_all_joints(ripple_fraction=0.0, current_limit_enabled=False)
    seed = 11
    plant = ArmPlant(p, seed=seed, keyframe="P2", kernel=kernel)
    motors, frictions, sensors = [], [], []
    for jp in p.joints:
        s, m = jp.spec, jp.motor
        limit = m.current_limit_a if m.current_limit_enabled else math.inf
        motors.append(BldcMotor(s.k_t, m.resistance_ohm, m.inductance_h, p.bus_voltage_v, limit, m.ripple_fraction,
                                s.pole_pairs, TICK_S))
        frictions.append(JointFriction(jp.friction, s.gear_ratio))
        sensors.append(CurrentSensor(jp.current_sensor))
    halls = [HallSensor(jp.spec.pole_pairs, jp.gear_ratio, h.edge_errors) for jp, h in zip(p.joints, plant.halls)]
    noise = unit_noise(seed)
    limited = 0
    for duty in duties(3000, 5):
        q, qd = plant.data.qpos.tolist(), plant.data.qvel.tolist()
        e = next(noise)
        i0 = plant.truth().i_motor_a
        expected_frames = [SensorFrame(halls[j].code(q[j]), sensors[j].read(i0[j], e[j], plant.tick * TICK_S))
                           for j in range(7)]
        assert plant.sensor_frames() == expected_frames
        plant.step(duty)
        t = plant.truth()
        for j, jp in enumerate(p.joints):
            u = duty[j] if -2.0 < duty[j] < 2.0 else math.copysign(1.0, duty[j])
            r = jp.gear_ratio
            mot = motors[j]
            mot.reset(i0[j])
            i_avg = mot.advance(u, r * qd[j])                                           # (M1)
            tm = r * jp.motor.efficiency * jp.spec.k_t * i_avg * mot.ripple_factor(r * q[j], r * qd[j])  # (M3), (M2)
            tf = frictions[j].applied(qd[j])                                           # (F1)
            assert bits(t.i_motor_a[j]) == bits(mot.i) and bits(t.i_motor_avg_a[j]) == bits(i_avg)
            assert bits(t.tau_motor_joint_nm[j]) == bits(tm)
            assert bits(float(plant.data.qfrc_applied[j])) == bits(tm + tf)
            limited += abs(mot.i) == mot.current_limit_a
    assert variant != "base" or limited > 100   # the current-limit branch was exercised
    assert_ran(plant, kernel)


def test_sensor_frames_are_new_lists_of_shared_immutable_frames(kernel):
    plant = ArmPlant(PlantParams.load(), seed=2, kernel=kernel)
    first = plant.sensor_frames()
    snapshot = [tuple(f) for f in first]
    assert plant.sensor_frames() is first          # same tick: the same list
    readings = {}
    for _ in range(300):
        plant.step([0.05, -0.3, 0.0, 0.2, 0.0, 0.0, 0.1])
        frames = plant.sensor_frames()
        assert frames is not first and len(frames) == 7
        for f in frames:
            assert type(f) is SensorFrame and isinstance(f.hall_code, int) and isinstance(f.current_a, float)
            assert readings.setdefault(tuple(f), f) is f   # equal readings: one shared object
    assert [tuple(f) for f in first] == snapshot   # earlier lists are not touched by later ticks
    assert len(readings) > 50
    assert_ran(plant, kernel)


def test_hall_sector_bounds_bracket_q_and_give_the_code():
    s = PlantParams.load().joints[5].spec
    h = HallSensor(s.pole_pairs, s.gear_ratio, np.random.default_rng(3).uniform(-0.02, 0.02, 48).tolist())
    for q in np.random.default_rng(4).uniform(-3.0, 3.0, 2000).tolist():
        lo, hi, code = h.sector_bounds(q)
        assert lo <= q < hi
        assert code == SECTOR_CODES[h.sector_index(q) % 6] == h.code(q)


# --- contact guard ------------------------------------------------------------------------------
def _moves(m, j, g):
    """Joint j is on the chain from the world to geom g's body."""
    b = int(m.geom_bodyid[g])
    while b > 0:
        if int(m.jnt_bodyid[j]) == b:
            return True
        b = int(m.body_parentid[b])
    return False


def test_contact_guard_radius_bounds_every_collidable_pair():
    plant = ArmPlant(PlantParams.load(), seed=0)
    m, d = plant.model, mujoco.MjData(plant.model)
    guard = ContactGuard(m)
    assert guard.usable and guard._planes   # the floor against the link capsules
    rng = np.random.default_rng(7)
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    reach = guard._reach(m)
    free = 0
    for _ in range(400):
        q1 = rng.uniform(lo, hi)
        d.qpos[:] = q1
        mujoco.mj_forward(m, d)
        for g in range(m.ngeom):   # lever arms: distances of the geom centre from the joint axes
            arms = [np.linalg.norm(np.cross(d.geom_xpos[g] - d.xanchor[j], d.xaxis[j])) for j in range(m.njnt)
                    if _moves(m, j, g)]
            assert np.linalg.norm(arms) <= reach[g] + 1e-12
        radius = guard.free_radius(d)
        if d.ncon:
            assert radius == 0.0
        if radius <= 0.0:
            continue
        free += 1
        step = rng.normal(size=7)
        d.qpos[:] = q1 + step / np.linalg.norm(step) * min(radius, 6.0) * rng.uniform(0.5, 0.999)
        mujoco.mj_forward(m, d)
        gaps = [mujoco.mj_geomDistance(m, d, g, h, 1.0, None) - m.geom_margin[g] - m.geom_margin[h]
                for g, h in guard._planes + guard._spheres]
        assert min(gaps) > 0.0 and d.ncon == 0
    assert free > 200   # not vacuous: most random postures are well clear of the floor


def test_skipping_collision_detection_changes_no_bit_through_floor_contact(monkeypatch, kernel):
    """P3 (arm horizontal), J4 and J6 driven down into the floor, then lifted off again."""
    p = PlantParams.load()
    fast, full = ArmPlant(p, seed=4, keyframe="P3", kernel=kernel), ArmPlant(p, seed=4, keyframe="P3", kernel=kernel)
    full.skip_idle_collision = False
    models = []
    real_step = mujoco.mj_step

    class Spy:
        def __getattr__(self, name):
            return getattr(mujoco, name)

        @staticmethod
        def mj_step(m, d):
            models.append(bool(m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT))
            real_step(m, d)

    monkeypatch.setattr(arm_module, "mujoco", Spy())
    contact_ticks = 0
    for k in range(1800):
        duty = [0.0, 0.0, 0.0, -0.6, 0.0, -0.3, 0.0] if k < 1300 else [0.0, 0.0, 0.0, 0.8, 0.0, 0.5, 0.0]
        a, b = fast.sensor_frames(), full.sensor_frames()
        assert a == b
        fast.step(duty)
        full.step(duty)
        ta, tb = fast.truth(), full.truth()
        for field in ("q", "qd", "qdd", "i_motor_a", "tau_motor_joint_nm", "tau_friction_nm"):
            assert [bits(x) for x in getattr(ta, field)] == [bits(x) for x in getattr(tb, field)], field
        contact_ticks += full.data.ncon > 0
        assert fast.data.ncon == full.data.ncon
    if kernel == "compiled":   # it calls mj_step itself; it counts the steps per model
        assert not models
        assert_ran(fast, kernel)
        assert_ran(full, kernel)
        skipped_fast = fast._kernel.counts()["mj_step_nocontact"]
        assert full._kernel.counts()["mj_step_nocontact"] == 0   # the full plant always ran collision detection
    else:
        skipped_fast = sum(models[0::2])
        assert sum(models[1::2]) == 0                  # the full plant always ran collision detection
    assert contact_ticks > 300                     # there was floor contact ...
    assert 300 < skipped_fast <= 1800 - contact_ticks   # ... and the guard skipped only free ticks
    assert not fast.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT   # public model untouched
