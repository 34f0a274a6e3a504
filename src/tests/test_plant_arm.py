"""ArmPlant over the description's MJCF: motor equations, Hall counts, rigid-body dynamics,
friction, determinism, faults, and the calibration against the paper's currents."""
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from sdfc.description import scene_path
from sdfc.errors import ConfigError, PlantError
from sdfc.plant import ArmPlant, FrictionParams, Obstacle, PlantParams
from sdfc.plant.calibration import paper_move_peak_current, trapezoid
from sdfc.plant.friction import JointFriction
from sdfc.plant.hall import CODE_TO_SECTOR, SECTOR_CODES

DT = 0.001
ZERO_FRICTION = FrictionParams(0.0, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0)
LOCKED = FrictionParams(0.0, 0.0, 400.0, 400.0, 0.02, 0.0, 0.0)


@pytest.fixture(scope="module")
def base():
    return PlantParams.load()


def run(plant, duty, n):
    """n ticks at constant duty; returns the truth after each tick and the frames before it."""
    out = []
    for _ in range(n):
        fr = plant.sensor_frames()
        plant.step(duty)
        out.append((fr, plant.truth()))
    return out


def only_joint(j, value):
    d = [0.0] * 7
    d[j] = value
    return d


def bisect(f, lo, hi, n=200):
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


# --- motor equations ---------------------------------------------------------------------------
@pytest.mark.parametrize("duty", [0.1, -0.25])
def test_constant_duty_without_friction_reaches_no_load_speed(base, duty):
    p = base.with_joint("J1", friction=ZERO_FRICTION)   # J2..J7 keep friction: they stay put
    plant = ArmPlant(p, seed=1)
    res = run(plant, only_joint(0, duty), 1500)
    qd = np.mean([t.qd[0] for _, t in res[-200:]])
    s = p.joints[0].spec
    expected = duty * p.bus_voltage_v / s.k_t / s.gear_ratio    # k_e*w_m = V at zero load
    assert qd == pytest.approx(expected, rel=5e-3)
    assert max(abs(v) for v in res[-1][1].qd[1:]) < 1e-6


def test_constant_duty_with_friction_reaches_the_speed_motor_and_friction_equations_predict(base):
    p = base.with_all_joints(ripple_fraction=0.0)
    plant = ArmPlant(p, seed=1)
    duty = 0.4
    res = run(plant, only_joint(0, duty), 2000)
    jp = p.joints[0]
    s, m = jp.spec, jp.motor
    fr = JointFriction(jp.friction, s.gear_ratio)

    def residual(v):  # duty*V = R*i + k_e*r*v with r*k_t*i = friction torque at v
        i = -fr.sliding_torque(v) / (s.gear_ratio * s.k_t * m.efficiency)
        return duty * p.bus_voltage_v - m.resistance_ohm * i - s.k_t * s.gear_ratio * v

    v_pred = bisect(residual, 1e-4, 3.0)
    qd = np.mean([t.qd[0] for _, t in res[-200:]])
    assert qd == pytest.approx(v_pred, rel=5e-3)
    i = np.mean([t.i_motor_a[0] for _, t in res[-200:]])
    assert i == pytest.approx(-fr.sliding_torque(v_pred) / (s.gear_ratio * s.k_t), rel=5e-3)


def test_locked_rotor_draws_v_over_r(base):
    p = base.with_joint("J1", friction=LOCKED,
                        motor=dataclasses.replace(base.joints[0].motor, current_limit_enabled=False))
    plant = ArmPlant(p, seed=2)
    res = run(plant, only_joint(0, 0.5), 60)
    fr, t = res[-1]
    v_over_r = 0.5 * p.bus_voltage_v / p.joints[0].motor.resistance_ohm
    assert t.i_motor_a[0] == pytest.approx(v_over_r, rel=1e-6)
    assert abs(t.q[0]) < 1e-9
    assert plant.sensor_frames()[0].current_a == pytest.approx(v_over_r, abs=0.15)


def test_power_stage_limits_a_locked_rotor_at_its_peak_current(base):
    p = base.with_joint("J1", friction=LOCKED)
    plant = ArmPlant(p, seed=2)
    res = run(plant, only_joint(0, 1.0), 60)
    limit = p.joints[0].motor.current_limit_a
    assert limit < p.bus_voltage_v / p.joints[0].motor.resistance_ohm
    assert max(t.i_motor_a[0] for _, t in res) == pytest.approx(limit)


# --- Hall sensors in the plant -------------------------------------------------------------------
@pytest.mark.parametrize("duty", [0.08, -0.08])
def test_hall_edges_per_motor_revolution_and_direction_in_motion(base, duty):
    plant = ArmPlant(base.with_joint("J1", friction=ZERO_FRICTION), seed=4)
    res = run(plant, only_joint(0, duty), 2500)
    codes = [fr[0].hall_code for fr, _ in res]
    assert set(codes) <= set(SECTOR_CODES)
    changes = [(a, b) for a, b in zip(codes, codes[1:]) if a != b]
    step = 1 if duty > 0 else -1
    assert all(CODE_TO_SECTOR[b] == (CODE_TO_SECTOR[a] + step) % 6 for a, b in changes)
    q_last = res[-2][1].q[0]   # angle when the last frame was taken (start q = 0, home)
    motor_revs = abs(q_last) * base.joints[0].gear_ratio / (2 * math.pi)
    assert motor_revs > 3
    assert len(changes) == pytest.approx(24 * motor_revs, abs=1.5)


def test_every_joint_resolution_over_a_full_revolution(base):
    plant = ArmPlant(base, seed=4)
    for jp, hall in zip(base.joints, plant.halls):
        n_edges = hall.sector_index(math.pi) - hall.sector_index(-math.pi)
        assert n_edges == jp.spec.hall_edges_per_rev * jp.spec.gear_ratio
        assert math.degrees(2 * math.pi / n_edges) == pytest.approx(jp.spec.printed_resolution_deg)


# --- rigid-body dynamics ---------------------------------------------------------------------------
def test_known_motor_torque_from_rest_gives_rigid_body_accelerations(base):
    p = base.without_friction().with_all_joints(ripple_fraction=0.0)
    rng = np.random.default_rng(11)
    ref_model = mujoco.MjModel.from_xml_path(str(scene_path()))
    ref_model.dof_armature[:] = 0.0
    ref_data = mujoco.MjData(ref_model)
    armature = np.diag([jp.armature_kgm2 for jp in p.joints])
    lo, hi = ref_model.jnt_range[:, 0] + 0.05, ref_model.jnt_range[:, 1] - 0.05   # inside the joint limits
    for _ in range(5):
        q0 = rng.uniform(lo, hi)
        duty = rng.uniform(-0.6, 0.6, 7).tolist()
        plant = ArmPlant(p, seed=0, keyframe=q0.tolist())
        plant.step(duty)
        t = plant.truth()
        tau = np.array(t.tau_motor_joint_nm)
        assert np.all(np.abs(tau) > 0.05)
        ref_data.qpos[:] = q0
        ref_data.qvel[:] = 0.0
        mujoco.mj_forward(ref_model, ref_data)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(ref_model, ref_data, M)
        G = ref_data.qfrc_bias.copy()   # gravity only (qvel = 0)
        qdd_pred = np.linalg.solve(M + armature, tau - G)   # (M(q) + r^2 J_rotor)^-1 (tau - G(q))
        np.testing.assert_allclose(t.qdd, qdd_pred, rtol=0.01, atol=1e-3 * np.abs(qdd_pred).max())


# --- friction -------------------------------------------------------------------------------------
def _stall_duty(p, j, torque_nm):
    """Duty whose locked-rotor current gives ``torque_nm`` at joint j."""
    jp = p.joints[j]
    i = torque_nm / (jp.spec.gear_ratio * jp.spec.k_t * jp.motor.efficiency)
    return i * jp.motor.resistance_ohm / p.bus_voltage_v


@pytest.mark.parametrize("j", [0, 6])   # J1 (large inertia) and J7 (an almost massless link)
@pytest.mark.parametrize("sign", [1, -1])
def test_friction_sticks_below_breakaway_without_creep_and_slides_above(base, sign, j):
    p = base.with_all_joints(ripple_fraction=0.0)
    fr = JointFriction(p.joints[j].friction, p.joints[j].gear_ratio)
    breakaway = fr.static_pos_nm if sign > 0 else fr.static_neg_nm
    below = ArmPlant(p, seed=3)
    run(below, only_joint(j, sign * _stall_duty(p, j, 0.95 * breakaway)), 3000)
    t = below.truth()
    assert abs(t.q[j]) < 1e-5                        # no visible creep in 3 s at 95 % of breakaway
    assert abs(t.tau_friction_nm[j] + t.tau_motor_joint_nm[j]) < 1e-3 * breakaway
    above = ArmPlant(p, seed=3)
    run(above, only_joint(j, sign * _stall_duty(p, j, 1.05 * breakaway)), 600)
    assert sign * above.truth().q[j] > math.radians(0.5)


def test_gravity_below_breakaway_is_held_by_friction_without_creep(base):
    """J2 tilted 10 deg: its gravity current (~0.44 A) is below its breakaway (~0.55 A)."""
    plant = ArmPlant(base, seed=3, keyframe=[0.0, math.radians(-10), 0.0, 0.0, 0.0, 0.0, 0.0])
    q0 = plant.truth().q
    run(plant, [0.0] * 7, 3000)
    t = plant.truth()
    assert max(abs(a - b) for a, b in zip(t.q, q0)) < 1e-5
    assert abs(t.tau_friction_nm[1]) > 1.0   # friction is what holds it


def test_truth_friction_is_only_friction_when_a_joint_limit_is_active(base):
    plant = ArmPlant(base, seed=3)
    run(plant, only_joint(0, 0.6), 4000)           # J1 runs into its +90 deg limit and stays there
    t = plant.truth()
    assert plant.data.nl > 0 and t.q[0] > math.radians(89)
    fr = JointFriction(base.joints[0].friction, base.joints[0].gear_ratio)
    # pressed against the stop: friction stays inside its static window, the stop takes the rest
    assert -fr.static_pos_nm - 1e-6 <= t.tau_friction_nm[0] <= fr.static_neg_nm + 1e-6
    generic = plant._friction_constraint_forces()
    fast = plant.data.efc_force[plant.data.ne:plant.data.ne + 7].tolist()
    assert generic == fast


def test_asymmetric_breakaway_window(base):
    """A torque between the two breakaway levels moves the joint one way but not the other."""
    p = base.with_all_joints(ripple_fraction=0.0)
    fr = JointFriction(p.joints[0].friction, p.joints[0].gear_ratio)
    assert fr.static_pos_nm > fr.static_neg_nm
    mid = 0.5 * (fr.static_pos_nm + fr.static_neg_nm)
    up, down = ArmPlant(p, seed=3), ArmPlant(p, seed=3)
    run(up, only_joint(0, _stall_duty(p, 0, mid)), 1000)
    run(down, only_joint(0, -_stall_duty(p, 0, mid)), 1000)
    assert abs(up.truth().q[0]) < 1e-5
    assert down.truth().q[0] < -math.radians(0.2)


# --- determinism ----------------------------------------------------------------------------------
def _pattern(k):
    return [0.35 * math.sin(2 * math.pi * (0.3 + 0.1 * j) * k * DT + j) for j in range(7)]


def _record(plant, n):
    rec = []
    for k in range(n):
        fr = plant.sensor_frames()
        plant.step(_pattern(k))
        t = plant.truth()
        rec.append((tuple(fr), t.q, t.qd, t.qdd, t.i_motor_a, t.tau_motor_joint_nm, t.tau_friction_nm))
    return rec


def test_same_seed_same_inputs_bit_identical_over_10_s(base):
    a = _record(ArmPlant(base, seed=7), 10000)
    b = _record(ArmPlant(base, seed=7), 10000)
    assert a == b
    codes = {c for r in a for c, _ in r[0]}
    assert codes <= set(SECTOR_CODES)     # 000/111 never without a fault
    assert len(codes) == 6                 # and the joints did move through every sector
    c = _record(ArmPlant(base, seed=8), 200)
    assert [r[0] for r in c] != [r[0] for r in a[:200]]   # a different seed gives other noise


def test_reset_restarts_the_identical_run(base):
    plant = ArmPlant(base, seed=5, keyframe="P1")
    first = _record(plant, 300)
    plant.reset()
    assert plant.tick == 0
    assert _record(plant, 300) == first


# --- faults ------------------------------------------------------------------------------------------
def test_hall_glitch_flips_bits_at_the_given_rate(base):
    clean, glitchy = ArmPlant(base, seed=9), ArmPlant(base, seed=9)
    glitchy.set_hall_glitch("J3", 200.0)
    diffs = 0
    for k in range(5000):
        a, b = clean.sensor_frames(), glitchy.sensor_frames()
        x = a[2].hall_code ^ b[2].hall_code
        assert x in (0, 1, 2, 4)
        diffs += x != 0
        assert [f for i, f in enumerate(a) if i != 2] == [f for i, f in enumerate(b) if i != 2]
        clean.step([0.0] * 7)
        glitchy.step([0.0] * 7)
    assert diffs == pytest.approx(200 * 5.0, rel=0.15)


def test_stuck_hall_line_and_current_drift(base):
    plant = ArmPlant(base.with_joint("J1", friction=ZERO_FRICTION), seed=9)
    plant.set_hall_stuck("J1", "C", 1)
    res = run(plant, only_joint(0, 0.1), 600)
    codes = {fr[0].hall_code for fr, _ in res}
    assert all(c & 0b100 for c in codes) and 7 in codes
    plant.set_hall_stuck("J1", None)
    p = base.with_joint("J1", friction=LOCKED)   # a steady 2.4 A, well inside the ADC range
    ref, drift = ArmPlant(p, seed=9), ArmPlant(p, seed=9)
    drift.set_current_drift("J1", 0.5)
    run(ref, only_joint(0, 0.2), 1000)
    run(drift, only_joint(0, 0.2), 1000)
    lsb = 10.0 / 4095
    assert drift.sensor_frames()[0].current_a - ref.sensor_frames()[0].current_a == pytest.approx(0.5, abs=1.01 * lsb)
    assert drift.truth().i_motor_a == ref.truth().i_motor_a


def test_external_torque_on_a_link_accelerates_the_chain_as_predicted(base):
    p = base.without_friction().with_all_joints(ripple_fraction=0.0)
    plant = ArmPlant(p, seed=0)
    plant.set_external_torque("J1", 5.0)   # about J1's (vertical) axis on link 1
    plant.step([0.0] * 7)
    t = plant.truth()
    assert t.tau_external_nm[0] == pytest.approx(5.0)
    m, d = plant.model, mujoco.MjData(plant.model)
    mujoco.mj_forward(m, d)
    M = np.zeros((7, 7))
    mujoco.mj_fullM(m, d, M)
    qdd = np.linalg.solve(M, np.array(t.tau_external_nm) - d.qfrc_bias)
    np.testing.assert_allclose(t.qdd, qdd, rtol=0.01, atol=1e-6)
    plant.clear_faults()
    plant.step([0.0] * 7)
    assert plant.truth().tau_external_nm == [0.0] * 7


def test_obstacle_stops_the_joint_near_its_position(base):
    plant = ArmPlant(base, seed=0)
    plant.set_obstacle("J1", Obstacle(position_rad=math.radians(5.0), side=1))
    run(plant, only_joint(0, 0.3), 3000)
    t = plant.truth()
    assert math.radians(5.0) < t.q[0] < math.radians(5.5)
    assert abs(t.qd[0]) < 1e-3
    assert t.tau_external_nm[0] < -10.0


def test_bad_inputs_raise_named_errors(base):
    plant = ArmPlant(base, seed=0)
    with pytest.raises(PlantError, match="7 duties"):
        plant.step([0.0] * 6)
    with pytest.raises(PlantError, match="J4"):
        plant.step([0.0, 0.0, 0.0, float("nan"), 0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="keyframe"):
        plant.reset("nowhere")
    with pytest.raises(ConfigError, match="joint"):
        plant.set_hall_glitch("J9", 1.0)
    with pytest.raises(ConfigError, match="model_path"):
        ArmPlant(dataclasses.replace(base, model_path="/nonexistent.xml"), seed=0)


# --- calibration against the paper ---------------------------------------------------------------------
def test_j1_friction_current_at_60_deg_s_is_in_table9_range(base):
    jp = base.joints[0]
    fr = JointFriction(jp.friction, jp.gear_ratio)
    k = jp.gear_ratio * jp.spec.k_t * jp.motor.efficiency
    v = math.radians(60)
    i60 = -fr.sliding_torque(v) / k
    assert 1.0 <= i60 <= 1.5
    coulomb = fr.coulomb_pos_nm / k
    assert coulomb > 0.5 * i60                 # Coulomb dominates at 60 deg/s ...
    assert fr.coulomb_pos_nm / -fr.sliding_torque(math.radians(10)) > 0.85   # ... and more so when slow


def test_j2_gravity_current_at_the_horizontal_is_about_2_5_a(base):
    plant = ArmPlant(base, seed=0, keyframe="P3")   # J2 at -90 deg: the arm horizontal
    mujoco.mj_forward(plant.model, plant.data)
    jp = base.joints[1]
    i_g = abs(plant.data.qfrc_bias[1]) / (jp.gear_ratio * jp.spec.k_t * jp.motor.efficiency)
    assert 2.2 <= i_g <= 2.9


@pytest.mark.parametrize("j", range(7))
def test_paper_moves_stay_within_rated_current(base, j):
    """0 -> 90 deg and back at 60 deg/s (accel 0.5 s, decel 1 s) from home (J2: to -90 deg, its
    range): the current the plant needs (rigid body + armature + friction, by inverse dynamics)
    stays below Table 2's rating; J2 lifting the arm from the horizontal is the worst case."""
    peak = paper_move_peak_current(base, j)
    assert 0.2 < peak < base.joints[j].spec.rated_current_a


def test_trapezoid_profile_is_the_papers_move():
    dist, v = math.radians(90), math.radians(60)
    q_end, qd_end, _ = trapezoid(10.0, dist, v, 0.5, 1.0)
    assert (q_end, qd_end) == (dist, 0.0)
    assert trapezoid(0.5, dist, v, 0.5, 1.0)[1] == pytest.approx(v)
    # integrating the speed gives the distance
    assert sum(trapezoid(k * 1e-4, dist, v, 0.5, 1.0)[1] for k in range(30000)) * 1e-4 == pytest.approx(dist, rel=1e-3)
