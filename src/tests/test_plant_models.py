"""Per-joint plant models (no MuJoCo): motor + power stage, friction, Hall sensor, current sensor,
and the parameter tree."""
import dataclasses
import math

import numpy as np
import pytest

from sdfc.description import JOINTS, load_motors
from sdfc.errors import ConfigError
from sdfc.plant.current_sensor import CurrentSensor
from sdfc.plant.friction import JointFriction
from sdfc.plant.hall import CODE_TO_SECTOR, SECTOR_CODES, HallSensor
from sdfc.plant.motor import BldcMotor
from sdfc.plant.params import CurrentSensorParams, FrictionParams, PlantParams

DT = 0.001


def type1_motor(limit=math.inf, ripple=0.0):
    return BldcMotor(k_t=0.16, resistance_ohm=2.0, inductance_h=0.004, bus_voltage_v=24.0, current_limit_a=limit,
                     ripple_fraction=ripple, pole_pairs=4, dt=DT)


def fine_rl(i0, v, w, k_t, r, l, limit, t_end, n=20000):
    """Reference: explicit Euler with n substeps and a hard clamp at the limit; returns (i_end, mean i)."""
    h = t_end / n
    i = i0
    acc = 0.0
    for _ in range(n):
        i_next = i + h * (v - r * i - k_t * w) / l
        i_next = max(-limit, min(limit, i_next))
        acc += 0.5 * (i + i_next) * h
        i = i_next
    return i, acc / t_end


# --- motor + power stage -------------------------------------------------------------------------
@pytest.mark.parametrize("duty,w_motor,i0", [(0.5, 0.0, 0.0), (0.3, 20.0, 1.0), (-0.8, 40.0, -2.0), (0.0, -30.0, 0.5)])
def test_motor_closed_form_matches_fine_integration(duty, w_motor, i0):
    m = type1_motor()
    m.reset(i0)
    avg = m.advance(duty, w_motor)
    i_ref, avg_ref = fine_rl(i0, duty * 24.0, w_motor, 0.16, 2.0, 0.004, math.inf, DT)
    assert m.i == pytest.approx(i_ref, abs=2e-4)
    assert avg == pytest.approx(avg_ref, abs=2e-4)


def test_locked_rotor_draws_v_over_r_without_limit():
    m = type1_motor()
    for _ in range(50):  # 25 electrical time constants
        m.advance(0.5, 0.0)
    assert m.i == pytest.approx(0.5 * 24.0 / 2.0, rel=1e-9)


@pytest.mark.parametrize("limit", [3.0, 7.2])  # hit inside the first tick / in a later tick
def test_current_limit_chops_at_the_limit_and_mean_is_exact(limit):
    m = type1_motor(limit=limit)
    i_ref, avg_ref = fine_rl(0.0, 24.0, 0.0, 0.16, 2.0, 0.004, limit, DT)
    avg = m.advance(1.0, 0.0)
    assert avg == pytest.approx(avg_ref, abs=2e-4)
    assert m.i == pytest.approx(i_ref, abs=2e-4)
    peak = 0.0
    for _ in range(20):
        m.advance(1.0, 0.0)
        peak = max(peak, m.i)
    assert m.i == pytest.approx(limit) and peak <= limit
    assert m.i_avg == pytest.approx(limit)
    i_ref, avg_ref = fine_rl(limit, -24.0, 0.0, 0.16, 2.0, 0.004, limit, DT)
    assert m.advance(-1.0, 0.0) == pytest.approx(avg_ref, abs=2e-4)
    for _ in range(20):
        m.advance(-1.0, 0.0)
    assert m.i == pytest.approx(-limit)


def test_back_emf_reduces_current_and_k_e_equals_k_t():
    m = type1_motor()
    w = 24.0 * 0.5 / 0.16  # half duty at no-load speed: back-EMF cancels the applied voltage
    for _ in range(50):
        m.advance(0.5, w)
    assert abs(m.i) < 1e-9


def test_duty_is_clipped_to_plus_minus_one():
    a, b = type1_motor(), type1_motor()
    for _ in range(30):
        a.advance(3.0, 0.0)
        b.advance(1.0, 0.0)
    assert a.i == b.i


def test_steady_speed_formula_is_the_fixed_point_of_the_electrical_equation():
    m = type1_motor()
    w = m.steady_speed(0.4, load_torque_nm=0.05, viscous_nms=1e-4)
    i = (0.05 + 1e-4 * w) / 0.16
    assert 0.4 * 24.0 == pytest.approx(2.0 * i + 0.16 * w, rel=1e-12)


def test_commutation_ripple_peaks_at_sector_centres_and_averages_to_one():
    m = type1_motor(ripple=0.03)
    res = 2 * math.pi / 24  # one sector of motor angle
    assert m.ripple_factor(0.0, 0.0) == pytest.approx(1.03)          # centre of a sector
    assert m.ripple_factor(0.5 * res, 0.0) == pytest.approx(0.97)    # commutation point
    # constant speed: the tick means over whole electrical periods average to 1
    w = 2 * math.pi * 7.0  # 7 rev/s motor
    n = 1000  # 1 s: 7 revolutions
    mean = sum(m.ripple_factor(k * w * DT, w) for k in range(n)) / n
    assert mean == pytest.approx(1.0, abs=1e-9)
    # the tick mean is the exact average of (M2) over the swept angle
    theta0 = 0.123
    sweep = [1 + 0.03 * math.cos(24 * (theta0 + w * DT * s / 2000)) for s in range(2001)]
    assert m.ripple_factor(theta0, w) == pytest.approx(sum(sweep) / len(sweep), abs=1e-5)


# --- friction ------------------------------------------------------------------------------------
FR = FrictionParams(motor_coulomb_nm=0.02, motor_viscous_nms=1e-4, gear_breakaway_nm=11.0, gear_coulomb_nm=8.0,
                    stribeck_velocity_rad_s=0.02, gear_viscous_nms=5.0, asymmetry=0.05)


def test_friction_levels_follow_the_stribeck_curve_with_asymmetry():
    f = JointFriction(FR, gear_ratio=80)
    assert f.static_pos_nm == pytest.approx(1.6 + 11.0 * 1.05)
    assert f.static_neg_nm == pytest.approx(1.6 + 11.0 * 0.95)
    assert f.viscous_nms == pytest.approx(6400 * 1e-4 + 5.0)
    # just above zero speed: breakaway level; well above v_s: Coulomb + viscous
    assert f.sliding_torque(1e-6) == pytest.approx(-f.static_pos_nm, rel=1e-6)
    assert f.sliding_torque(-1e-6) == pytest.approx(f.static_neg_nm, rel=1e-6)
    assert f.sliding_torque(1.0) == pytest.approx(-(f.coulomb_pos_nm + f.viscous_nms), rel=1e-9)
    assert f.sliding_torque(-1.0) == pytest.approx(f.coulomb_neg_nm + f.viscous_nms, rel=1e-9)
    # Stribeck dip: friction falls from breakaway towards Coulomb before viscous takes over
    mags = [abs(f.sliding_torque(v)) for v in (0.001, 0.02, 0.05, 0.08)]
    assert mags[0] > mags[1] > mags[2]


def test_friction_split_mujoco_constraint_plus_applied_reproduces_the_curve():
    f = JointFriction(FR, gear_ratio=80)
    for v in (-0.5, -0.03, -0.001, 0.001, 0.03, 0.5):
        constraint = -math.copysign(f.frictionloss_nm, v)   # MuJoCo frictionloss while sliding
        total = constraint + f.applied(v) - f.viscous_nms * v
        assert total == pytest.approx(f.sliding_torque(v), rel=1e-12, abs=1e-12)
    # at rest, the bias shifts the stick window to [-F_s-, F_s+]
    assert f.frictionloss_nm - f.bias_nm == pytest.approx(f.static_pos_nm)
    assert f.frictionloss_nm + f.bias_nm == pytest.approx(f.static_neg_nm)


def test_two_term_sdfc_model_cannot_fit_the_plant_friction():
    """The plant is not eq. (10): a Coulomb + viscous line through two speeds misses a third."""
    f = JointFriction(FR, gear_ratio=80)
    v1, v2, v3 = 0.1, 1.0, 0.005
    k_v = (f.sliding_torque(v2) - f.sliding_torque(v1)) / (v2 - v1)
    k_v0 = f.sliding_torque(v1) - k_v * v1
    assert abs(k_v0 + k_v * v3 - f.sliding_torque(v3)) > 1.0  # N*m


# --- Hall sensor -----------------------------------------------------------------------------------
def edges_over(h: HallSensor, q0, q1, n=200000):
    qs = np.linspace(q0, q1, n)
    codes = [h.code(float(q)) for q in qs]
    changes = [(codes[i], codes[i + 1]) for i in range(n - 1) if codes[i] != codes[i + 1]]
    return codes, changes


@pytest.mark.parametrize("joint", ["J1", "J5", "J6"])
def test_hall_edges_per_motor_revolution_and_sequence(joint):
    s = load_motors()[joint]
    rng = np.random.default_rng(3)
    h = HallSensor(s.pole_pairs, s.gear_ratio, rng.uniform(-0.02, 0.02, 6 * s.pole_pairs).tolist())
    motor_rev = 2 * math.pi / s.gear_ratio
    codes, changes = edges_over(h, 0.013, 0.013 + motor_rev)
    assert len(changes) == 6 * s.pole_pairs == s.hall_edges_per_rev
    assert set(codes) <= set(SECTOR_CODES)  # never 000 / 111
    for a, b in changes:  # positive motion: 1 -> 3 -> 2 -> 6 -> 4 -> 5 -> 1
        assert CODE_TO_SECTOR[b] == (CODE_TO_SECTOR[a] + 1) % 6
    codes_rev, changes_rev = edges_over(h, 0.013 + motor_rev, 0.013)
    for a, b in changes_rev:  # reversed
        assert CODE_TO_SECTOR[b] == (CODE_TO_SECTOR[a] - 1) % 6


@pytest.mark.parametrize("joint", ["J1", "J5", "J6"])
def test_full_joint_revolution_gives_table2_resolution(joint):
    s = load_motors()[joint]
    h = HallSensor(s.pole_pairs, s.gear_ratio, [0.0] * (6 * s.pole_pairs))
    # count sector changes over one joint revolution from the unwrapped sector index
    n_edges = h.sector_index(math.pi) - h.sector_index(-math.pi)
    assert n_edges == s.hall_edges_per_rev * s.gear_ratio
    assert math.degrees(2 * math.pi / n_edges) == pytest.approx(s.printed_resolution_deg, rel=1e-12)
    # q = n * resolution is a sector centre: +-0.49 resolution stays in the same code
    for n in (-7, 0, 5, 1234):
        q = n * h.resolution_rad
        c = h.code(q)
        assert h.code(q - 0.49 * h.resolution_rad) == c == h.code(q + 0.49 * h.resolution_rad)
        assert h.code(q + 0.51 * h.resolution_rad) != c


def test_hall_edge_errors_move_edges_by_at_most_the_given_fraction():
    s = load_motors()["J1"]
    errs = np.random.default_rng(5).uniform(-0.02, 0.02, 24).tolist()
    h = HallSensor(s.pole_pairs, s.gear_ratio, errs)
    res = h.resolution_rad
    qs = np.linspace(-0.5 * res, 24.5 * res, 400001)
    idx = [h.sector_index(float(q)) for q in qs]
    for i in range(len(qs) - 1):
        if idx[i + 1] != idx[i]:
            n = idx[i + 1]
            nominal = (n - 0.5) * res
            assert abs(qs[i + 1] - nominal) <= 0.02 * res + (qs[1] - qs[0])
            assert qs[i + 1] - nominal == pytest.approx(errs[n % 24] * res, abs=2 * (qs[1] - qs[0]))


def test_stuck_hall_line_forces_the_bit_and_gives_invalid_codes():
    s = load_motors()["J1"]
    h = HallSensor(s.pole_pairs, s.gear_ratio, [0.0] * 24)
    h.set_stuck(1, 1)  # line B stuck high
    codes = {h.code(n * h.resolution_rad) for n in range(6)}
    assert all(c & 0b010 for c in codes)
    assert 7 in codes   # 101 | 010
    h.set_stuck(0, 0)
    codes = {h.code(n * h.resolution_rad) for n in range(6)}
    assert all(not c & 0b001 for c in codes) and 0 in codes
    h.set_stuck(None)
    assert {h.code(n * h.resolution_rad) for n in range(6)} == set(SECTOR_CODES)
    with pytest.raises(ConfigError):
        h.set_stuck(3, 1)


# --- current sensor ------------------------------------------------------------------------------
CS = CurrentSensorParams(current_offset_a=0.03, current_noise_a=0.02, adc_bits=12, adc_full_scale_a=10.0)


def test_current_sensor_measures_magnitude_with_offset_and_quantisation():
    cs = CurrentSensor(CS)
    lsb = 10.0 / 4095
    for i in (-2.0, 2.0):
        r = cs.read(i, 0.0, 0.0)
        assert r == pytest.approx(2.03, abs=lsb / 2)
        assert r / lsb == pytest.approx(round(r / lsb), abs=1e-9)  # an ADC code
    assert cs.read(-2.0, 0.0, 0.0) == cs.read(2.0, 0.0, 0.0)  # sign is not measured
    assert cs.read(50.0, 0.0, 0.0) == pytest.approx(10.0)     # clipped at full scale
    neg = CurrentSensor(dataclasses.replace(CS, current_offset_a=-0.05))
    assert neg.read(0.0, 0.0, 0.0) == 0.0                       # clipped at zero


def test_current_sensor_gain_scales_the_magnitude_not_the_offset():
    lsb = 10.0 / 4095
    hi = CurrentSensor(dataclasses.replace(CS, current_gain_ratio=1.02))
    assert hi.read(-2.0, 0.0, 0.0) == pytest.approx(2.0 * 1.02 + 0.03, abs=lsb / 2)
    assert hi.read(0.0, 0.0, 0.0) == CurrentSensor(CS).read(0.0, 0.0, 0.0)   # offset alone: unchanged
    assert CurrentSensor(CS).gain == 1.0   # default: exact, (C1) as before
    with pytest.raises(ConfigError, match=r"current_gain_ratio: must be <= 1\.2"):
        PlantParams.load().with_overrides({"joints": {"J3": {"current_gain_ratio": 1.3}}})


def test_current_sensor_noise_has_the_given_sigma_and_drift_adds_up():
    cs = CurrentSensor(CS)
    rng = np.random.default_rng(0)
    vals = np.array([cs.read(1.0, float(e), 0.0) for e in rng.standard_normal(20000)])
    assert vals.std() == pytest.approx(0.02, rel=0.05)
    assert vals.mean() == pytest.approx(1.03, abs=0.002)
    cs.drift_a_per_s = 0.1
    assert cs.read(1.0, 0.0, 2.0) == pytest.approx(1.23, abs=10.0 / 4095)


# --- parameters ------------------------------------------------------------------------------------
def test_params_load_from_sim_yaml_with_table2_values():
    p = PlantParams.load()
    motors = load_motors()
    assert tuple(j.name for j in p.joints) == JOINTS
    for jp in p.joints:
        assert jp.spec == motors[jp.name]
        assert jp.armature_kgm2 == pytest.approx(jp.spec.gear_ratio ** 2 * jp.motor.rotor_inertia_kgm2)
    assert PlantParams.from_flat(p.to_flat()) == p


def test_rated_point_of_table2_is_consistent_with_chosen_resistance():
    """At 24 V, rated current and rated speed: V = R*I + k_e*w (k_e = k_t)."""
    p = PlantParams.load()
    for jp in p.joints:
        s = jp.spec
        w = s.rated_speed_rpm * 2 * math.pi / 60
        v = jp.motor.resistance_ohm * s.rated_current_a + s.k_t * w
        assert v == pytest.approx(s.voltage_v, rel=0.02), jp.name


def _nested():
    return PlantParams.load().to_dict()


@pytest.mark.parametrize("path,value,field", [
    (("motor_types", "type1", "resistance_ohm"), -1.0, "plant.motor_types.type1.resistance_ohm"),
    (("joints", "J3", "gear_coulomb_nm"), -0.5, "plant.joints.J3.gear_coulomb_nm"),
    (("joints", "J5", "adc_bits"), 12.5, "plant.joints.J5.adc_bits"),
    (("joints", "J2", "hall_edge_error"), 0.6, "plant.joints.J2.hall_edge_error"),
    (("bus_voltage_v",), "24", "plant.bus_voltage_v"),
    (("motor_types", "type2", "current_limit_enabled"), 1, "plant.motor_types.type2.current_limit_enabled"),
])
def test_invalid_values_raise_config_error_naming_the_field(path, value, field):
    d = _nested()
    cur = d
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        PlantParams.from_dict(d)


def test_missing_field_and_breakaway_below_coulomb_are_named():
    d = _nested()
    del d["joints"]["J4"]["stribeck_velocity_rad_s"]
    with pytest.raises(ConfigError, match=r"plant\.joints\.J4\.stribeck_velocity_rad_s: missing"):
        PlantParams.from_dict(d)
    d = _nested()
    d["joints"]["J1"]["gear_breakaway_nm"] = 1.0
    with pytest.raises(ConfigError, match=r"plant\.joints\.J1\.gear_breakaway_nm"):
        PlantParams.from_dict(d)


def test_without_friction_zeroes_every_term():
    p = PlantParams.load().without_friction()
    for jp in p.joints:
        f = JointFriction(jp.friction, jp.gear_ratio)
        assert f.frictionloss_nm == f.bias_nm == f.viscous_nms == 0.0
        assert f.sliding_torque(0.3) == 0.0


def test_hall_code_cache_agrees_with_the_sector_formula_in_any_order():
    s = load_motors()["J6"]
    h = HallSensor(s.pole_pairs, s.gear_ratio, np.random.default_rng(2).uniform(-0.02, 0.02, 48).tolist())
    rng = np.random.default_rng(4)
    qs = np.concatenate([rng.uniform(-3, 3, 3000), np.cumsum(rng.normal(0, 2e-4, 3000))])
    for q in qs.tolist():
        assert h.code(q) == SECTOR_CODES[h.sector_index(q) % 6]
