"""The plant effects of issue 13, item 1 (sdfc/plant/effects.py): each one's physics, its
validation, that all of them are off by default, and that the compiled kernel reproduces the
Python reference bit for bit with every effect on (in one process; across machines nothing
here is compared with a recorded file)."""
import dataclasses
import math
import struct

import mujoco
import numpy as np
import pytest

from sdfc.errors import ConfigError
from sdfc.plant import ArmPlant, Obstacle, PlantParams
from sdfc.plant import kernel as plant_kernel
from sdfc.plant.effects import cogging_periods, effect_consts, joint_tick
from sdfc.plant.friction import JointFriction
from sdfc.plant.hall import SECTOR_CODES, HallSensor

DT = 0.001


@pytest.fixture(scope="module")
def base():
    return PlantParams.load()


def kernels():
    try:
        plant_kernel.load()
        return ["python", "compiled"]
    except plant_kernel.KernelUnavailable:
        return ["python"]


def only_joint(j, value):
    d = [0.0] * 7
    d[j] = value
    return d


def replace(p, joint, section, **changes):
    """p with fields of one section of one joint changed (validated)."""
    jp = p.joints[int(joint[1]) - 1]
    return p.with_joint(joint, **{section: dataclasses.replace(getattr(jp, section), **changes)})


def all_effects(p):
    """Every effect on, at plausible values (README ranges); J1 and J5 with LuGre."""
    p = p.with_all_joints(load_friction_coeff=0.1, wave_generator_ripple=0.1, wave_generator_phase_rad=0.7,
                          thermal_time_constant_s=30.0, thermal_resistance_k_per_w=1.5,
                          friction_temperature_coeff_per_k=0.01, initial_temperature_rise_k=2.0,
                          hall_phase_offset=0.37, cable_stiffness_nm_per_rad=0.8, cable_neutral_rad=0.1,
                          cable_hysteresis_nm=0.3)
    for name in ("type1", "type2", "type3"):
        j = next(jp.name for jp in p.joints if jp.spec.motor_type == name)
        slots = 12 if name == "type1" else 18
        p = replace(p, j, "motor", slot_count=slots, cogging_torque_nm=0.012 if name == "type1" else 0.002)
    for j in ("J1", "J5"):
        p = replace(p, j, "dynamic_friction", dynamic_friction=True)
    return p


def bits(values):
    return [struct.pack("<d", float(v)) for v in values]


# --- defaults, schema, validation ---------------------------------------------------------------
def test_every_effect_is_off_in_sim_yaml_and_a_file_without_the_fields_is_the_same_plant(base):
    assert not ArmPlant(base, kernel="python")._effects_on
    optional = {name for name, md in PlantParams.schema().items() if md.get("optional")}
    d = base.to_dict()
    assert {"load_friction_coeff", "wave_generator_ripple", "thermal_resistance_k_per_w", "dynamic_friction",
            "hall_phase_offset", "cable_stiffness_nm_per_rad", "link_mass_offset_kg"} <= set(d["joints"]["J1"])
    assert {"cogging_torque_nm", "slot_count"} <= set(d["motor_types"]["type1"]) and "as_built_seed" in d

    def strip(mapping):
        return {k: strip(v) if isinstance(v, dict) else v for k, v in mapping.items() if k not in optional}

    old_style = PlantParams.from_dict(strip(d))   # a parameter file from before the effects
    off = {f.name: f.default for cls in (PlantParams,) for f in dataclasses.fields(cls) if f.metadata.get("optional")}
    assert old_style == dataclasses.replace(base, **off).with_all_joints(slot_count=0)
    assert not ArmPlant(old_style, kernel="python")._effects_on


@pytest.mark.parametrize("path,value,message", [
    (("joints", "J2", "load_friction_coeff"), -0.1, r"plant\.joints\.J2\.load_friction_coeff: must be >= 0\.0"),
    (("joints", "J3", "wave_generator_ripple"), 0.6, r"plant\.joints\.J3\.wave_generator_ripple: must be <= 0\.5"),
    (("joints", "J1", "thermal_time_constant_s"), 0.0, r"plant\.joints\.J1\.thermal_time_constant_s: must be > 0"),
    (("joints", "J4", "friction_temperature_coeff_per_k"), 0.2,
     r"plant\.joints\.J4\.friction_temperature_coeff_per_k: must be <= 0\.05"),
    (("joints", "J6", "hall_phase_offset"), 1.0, r"plant\.joints\.J6\.hall_phase_offset: must be < 1\.0"),
    (("joints", "J5", "dynamic_friction"), 1, r"plant\.joints\.J5\.dynamic_friction: must be true/false"),
    (("joints", "J7", "cable_hysteresis_angle_rad"), 0.0, r"plant\.joints\.J7\.cable_hysteresis_angle_rad: must be > 0"),
    (("motor_types", "type2", "slot_count"), 2.5, r"plant\.motor_types\.type2\.slot_count: must be an integer"),
    (("link_mass_tolerance",), 0.9, r"plant\.link_mass_tolerance: must be <= 0\.5"),
])
def test_invalid_effect_values_raise_config_error_naming_the_field_and_range(base, path, value, message):
    d = base.to_dict()
    cur = d
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    with pytest.raises(ConfigError, match=message):
        PlantParams.from_dict(d)


def test_cross_field_rules_cogging_needs_slots_and_lugre_must_be_stable_at_1_ms(base):
    d = base.to_dict()
    d["motor_types"]["type1"].update(cogging_torque_nm=0.01, slot_count=0)
    with pytest.raises(ConfigError, match=r"plant\.motor_types\.type1\.slot_count: must be >= 3"):
        PlantParams.from_dict(d)
    d = base.to_dict()
    d["joints"]["J7"].update(dynamic_friction=True, lugre_stiffness_nm_per_rad=5.0e4)   # J7: r^2 J = 0.0525
    with pytest.raises(ConfigError, match=r"plant\.joints\.J7\.lugre_stiffness_nm_per_rad: must be <= 1\.31"):
        PlantParams.from_dict(d)
    d["joints"]["J7"].update(lugre_stiffness_nm_per_rad=1.0e4, lugre_damping_nms=40.0)
    with pytest.raises(ConfigError, match=r"plant\.joints\.J7\.lugre_damping_nms: must be <= 26"):
        PlantParams.from_dict(d)
    d["joints"]["J7"].update(lugre_damping_nms=20.0)
    PlantParams.from_dict(d)


# --- the compiled kernel against the Python reference ------------------------------------------
def _duty(k):
    return [0.25 * math.sin(2 * math.pi * (0.4 + 0.15 * j) * k * DT + j) + (0.6 if k % 1500 < 200 and j == 6 else 0.0)
            for j in range(7)]


def _trace(p, kernel, n=4000):
    plant = ArmPlant(p, seed=4, keyframe="P2", kernel=kernel)
    rows = []
    for k in range(n):
        if k == 1200:
            plant.set_obstacle("J4", Obstacle(position_rad=plant.truth().q[3] + 0.01, side=1))
            plant.set_hall_glitch("J2", 50.0)
        if k == 1800:
            plant.clear_faults()
        if k == 2500:
            plant.reset("P1", seed=9)
        frames = plant.sensor_frames()
        plant.step(_duty(k))
        t = plant.truth()
        rows.append((tuple(frames), bits(t.q + t.qd + t.i_motor_a + t.tau_motor_joint_nm + t.tau_friction_nm
                                         + t.tau_cable_nm + t.gear_temperature_rise_k + t.gear_deflection_rad)))
    return rows, plant


def test_compiled_kernel_reproduces_the_python_effects_bit_for_bit(base):
    if "compiled" not in kernels():
        pytest.skip("compiled plant kernel unavailable here")
    p = all_effects(base)
    ref, _ = _trace(p, "python")
    got, plant = _trace(p, "compiled")
    counts = plant._kernel.counts()
    assert counts["step"] > 3 * counts["step_python"]   # the compiled effects path really ran
    for k, (a, b) in enumerate(zip(ref, got)):
        assert a == b, f"tick {k}"


def _with_compliance(p):
    return p.with_all_joints(gear_stiffness_k1_nm_per_rad=2.5e4, gear_stiffness_k2_nm_per_rad=3.4e4,
                             gear_stiffness_k3_nm_per_rad=4.4e4, gear_stiffness_t1_nm=14.0, gear_stiffness_t2_nm=48.0,
                             gear_hysteresis_loss_rad=2.9e-4, transmission_error_output_rad=1.45e-4,
                             transmission_error_output_phase_rad=0.9, transmission_error_wg_rad=4.4e-5,
                             transmission_error_wg_phase_rad=4.0)


def test_compiled_kernel_reproduces_the_python_gear_compliance_bit_for_bit(base):
    if "compiled" not in kernels():
        pytest.skip("compiled plant kernel unavailable here")
    p = _with_compliance(all_effects(base))
    p = p.with_joint("J6", compliance=type(p.joints[5].compliance)())   # one rigid joint among them

    def trace(kernel):
        rows, plant = _trace(p, kernel, n=3000)
        return rows, plant

    ref, _ = trace("python")
    got, plant = trace("compiled")
    counts = plant._kernel.counts()
    assert counts["step"] > 3 * counts["step_python"] and counts["frames"] > 3 * counts["frames_python"]
    for k, (a, b) in enumerate(zip(ref, got)):
        assert a == b, f"tick {k}"
    assert any(d != 0.0 for d in plant.truth().gear_deflection_rad)


def test_the_python_step_is_the_models_joint_tick(base):
    """ArmPlant._step_effects is effects.joint_tick per joint, and what it returns reaches MuJoCo."""
    p = all_effects(base)
    plant = ArmPlant(p, seed=1, kernel="python")
    consts = [effect_consts(jp, h.resolution_rad) for jp, h in zip(p.joints, plant.halls)]
    for k in range(600):
        q, qd = plant.data.qpos.tolist(), plant.data.qvel.tolist()
        state = (plant._gear_dtemp_k[:], plant._lugre_z[:], plant._cable_h[:])
        i0 = plant._i[:]
        duty = _duty(k)
        plant.step(duty)
        t = plant.truth()
        for j, jp in enumerate(p.joints):
            r = jp.gear_ratio
            mot = plant._motors[j]
            mot.i = i0[j]
            i_avg = mot.advance(duty[j], r * qd[j])
            theta_m = r * q[j] + consts[j].delta_m
            tm = r * jp.motor.efficiency * jp.spec.k_t * i_avg * mot.ripple_factor(theta_m, r * qd[j])
            res = joint_tick(consts[j], q[j], qd[j], theta_m, r * qd[j], tm, state[0][j], state[1][j], state[2][j])
            assert bits([t.tau_motor_joint_nm[j], t.tau_cable_nm[j], t.gear_temperature_rise_k[j]]) == bits(
                [res.tau_motor, res.tau_cable, res.dtemp])
            assert plant.model.dof_frictionloss[j] == res.frictionloss == plant._model_nocontact.dof_frictionloss[j]
            assert plant.model.dof_damping[j] == res.damping


# --- (H1) load-dependent friction ---------------------------------------------------------------
def _breakaway_torque(p, j=0, ramp_duty_per_s=0.05, keyframe="home"):
    """Motor torque at the joint [N*m] on the tick joint j starts to slide under a slow duty ramp."""
    plant = ArmPlant(p, seed=3, keyframe=keyframe)
    tm_prev = 0.0
    for k in range(6000):
        plant.step(only_joint(j, ramp_duty_per_s * k * DT))
        t = plant.truth()
        if t.qd[j] > 1e-3:
            return tm_prev
        tm_prev = t.tau_motor_joint_nm[j]
    raise AssertionError("no breakaway")


@pytest.mark.parametrize("mu", [0.0, 0.15, 0.3])
def test_breakaway_grows_with_the_transmitted_torque_by_the_load_coefficient(base, mu):
    """At rest the gear holds |tau_t| < F_s + mu_L |tau_t|: it breaks away at F_s,+ / (1 - mu_L)."""
    p = base.with_all_joints(ripple_fraction=0.0)
    p = replace(p, "J1", "harmonic_drive", load_friction_coeff=mu)
    fr = JointFriction(p.joints[0].friction, p.joints[0].gear_ratio)
    assert _breakaway_torque(p) == pytest.approx(fr.static_pos_nm / (1.0 - mu), rel=0.01)


def test_sliding_friction_grows_by_mu_times_the_transmitted_torque(base):
    """J1 sliding at ~0.4 rad/s, once free and once against an external link torque that makes the
    motor transmit about twice as much: friction beyond (F1) at the same speed is mu_L |tau_t|."""
    mu = 0.2
    p = replace(base.with_all_joints(ripple_fraction=0.0), "J1", "harmonic_drive", load_friction_coeff=mu)
    fr = JointFriction(p.joints[0].friction, p.joints[0].gear_ratio)
    ratios, loads = [], []
    for duty, ext in ((0.35, 0.0), (0.6, -16.0)):
        plant = ArmPlant(p, seed=3)
        plant.set_external_torque(0, ext)
        excess, tau_t = [], []
        for k in range(1500):
            plant.step(only_joint(0, duty))
            t = plant.truth()
            if k >= 1000:
                excess.append(fr.sliding_torque(t.qd[0]) - t.tau_friction_nm[0])
                tau_t.append(abs(t.tau_motor_joint_nm[0]))
        assert plant.truth().qd[0] > 0.1
        ratios.append(np.mean(excess) / np.mean(tau_t))
        loads.append(np.mean(tau_t))
    assert loads[1] > 1.8 * loads[0]
    assert ratios == pytest.approx([mu, mu], rel=0.01)


# --- (H2) wave-generator angle ------------------------------------------------------------------
def test_breakaway_follows_the_wave_generator_angle_twice_per_motor_revolution(base):
    """At rest at motor angle theta_m the gear breaks away at r tau_cm + F_brk (1 + a) (1 + A_wg
    cos(2 theta_m + phi_wg)): maximal at theta* = -phi/2 and again half a motor revolution later
    (the wave generator's two lobes), minimal a quarter revolution from there."""
    amp, phase = 0.15, 1.1
    p = replace(base.with_all_joints(ripple_fraction=0.0), "J1", "harmonic_drive", wave_generator_ripple=amp,
                wave_generator_phase_rad=phase)
    jp = p.joints[0]
    r, fr = jp.gear_ratio, jp.friction
    got = []
    for quarter in range(4):
        theta_m = -phase / 2 + quarter * math.pi / 2 + 4 * 2 * math.pi   # a few motor revolutions out
        plant_q = [theta_m / r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        got.append(_breakaway_torque(p, keyframe=plant_q))
    gear = fr.gear_breakaway_nm * (1 + fr.asymmetry)
    want = [r * fr.motor_coulomb_nm + gear * (1 + amp * math.cos(quarter * math.pi)) for quarter in range(4)]
    assert got == pytest.approx(want, rel=0.01)
    assert got[0] - got[1] == pytest.approx(2 * amp * gear, rel=0.05)


# --- (H3) temperature ---------------------------------------------------------------------------
def test_gear_warms_with_its_friction_power_over_the_time_constant_and_friction_falls(base):
    tau_th, r_th, k_t = 15.0, 3.0, 0.012
    p = replace(base.with_all_joints(ripple_fraction=0.0), "J1", "harmonic_drive", thermal_time_constant_s=tau_th,
                thermal_resistance_k_per_w=r_th, friction_temperature_coeff_per_k=k_t)
    jp = p.joints[0]
    r, fr = jp.gear_ratio, jp.friction
    plant = ArmPlant(p, seed=3)
    temp, gear, power = [], [], []
    n = int(5 * tau_th / DT)
    for k in range(n):
        plant.step(only_joint(0, 0.25 if (k // 3000) % 2 == 0 else -0.25))   # back and forth, 3 s each way
        t = plant.truth()
        v = t.qd[0]
        motor_side = r * fr.motor_coulomb_nm * math.copysign(1.0, v) + r * r * fr.motor_viscous_nms * v
        gear_torque = -t.tau_friction_nm[0] - motor_side   # the gear's share of the friction [N*m]
        temp.append(t.gear_temperature_rise_k[0])
        gear.append(abs(gear_torque))
        power.append(abs(gear_torque * v))
    temp, gear, power = np.array(temp), np.array(gear), np.array(power)
    final = temp[-3000:].mean()
    assert final > 5.0
    # first order: 1 - 1/e of the final rise after one time constant (the power falls as it warms)
    t63 = (np.argmax(temp > (1 - math.exp(-1)) * final) + 1) * DT
    assert t63 == pytest.approx(tau_th, rel=0.15)
    # steady state: dT = R_th * P_gear (the mean power over the last reversals)
    assert final == pytest.approx(r_th * power[-6000:].mean(), rel=0.03)
    # friction falls as exp(-k_T dT): compare sliding ticks early and late at similar speeds
    early, late = slice(200, 2900), slice(n - 2800, n - 100)
    ratio = gear[late].mean() / gear[early].mean()
    expected = math.exp(-k_t * temp[late].mean()) / math.exp(-k_t * temp[early].mean())
    assert ratio == pytest.approx(expected, rel=0.02)
    assert ratio < 0.95


# --- (L1) LuGre --------------------------------------------------------------------------------
def _lugre(base, sigma0=1.0e4, sigma1=20.0):
    p = base.with_all_joints(ripple_fraction=0.0)
    return replace(p, "J1", "dynamic_friction", dynamic_friction=True, lugre_stiffness_nm_per_rad=sigma0,
                   lugre_damping_nms=sigma1)


def test_lugre_slides_at_the_static_maps_level(base):
    p = _lugre(base)
    fr = JointFriction(p.joints[0].friction, p.joints[0].gear_ratio)
    for duty in (0.15, -0.3):
        plant = ArmPlant(p, seed=3)
        rows = []
        for k in range(2000):
            plant.step(only_joint(0, duty))
            if k >= 1500:
                t = plant.truth()
                rows.append((t.tau_friction_nm[0], fr.sliding_torque(t.qd[0])))
        got, want = np.array(rows).T
        assert got == pytest.approx(want, rel=2e-3)
    assert plant.model.dof_frictionloss[0] == 0.0   # no constraint: the bristles carry it


def _quasi_static_load(plant, torques_nm, p, ticks_each=4):
    """Drive J1's motor torque through the given sequence (slowly), return (tau_m, q) per tick."""
    jp = p.joints[0]
    gain = jp.gear_ratio * jp.spec.k_t * jp.motor.efficiency
    out = []
    for tq in torques_nm:
        duty = tq / gain * jp.motor.resistance_ohm / p.bus_voltage_v   # at rest: i = V / R
        for _ in range(ticks_each):
            plant.step(only_joint(0, duty))
        t = plant.truth()
        out.append((t.tau_motor_joint_nm[0], t.q[0]))
    return np.array(out)


def test_lugre_presliding_is_elastic_at_small_loads_and_hysteretic_towards_breakaway(base):
    """Below breakaway the joint deflects, it does not slide: along LuGre's virgin curve
    q = -(g/sigma_0) ln(1 - F/g) (slope 1/sigma_0 at small F), and unloading from 0.9 g leaves
    q_res = q_peak - (g/sigma_0) ln(1 + F_peak/g) (unloading is stiffer: a hysteresis loop)."""
    sigma0 = 1.0e4
    p = _lugre(base, sigma0=sigma0)
    fr = JointFriction(p.joints[0].friction, p.joints[0].gear_ratio)
    g_up, g_down = fr.static_pos_nm, fr.static_neg_nm
    plant = ArmPlant(p, seed=3)
    peak = 0.9 * g_up
    ramp = np.linspace(0.0, peak, 1500)
    up = _quasi_static_load(plant, ramp, p)
    down = _quasi_static_load(plant, ramp[::-1], p)
    small = up[(up[:, 0] > 0.005 * g_up) & (up[:, 0] < 0.03 * g_up)]
    slope = np.polyfit(small[:, 0], small[:, 1], 1)[0]
    assert slope == pytest.approx(1.0 / sigma0, rel=0.03)                       # elastic
    f = up[:, 0]
    sel = (f > 0.1 * g_up) & (f < 0.88 * g_up)
    virgin = -(g_up / sigma0) * np.log(1.0 - f[sel] / g_up)
    assert up[sel, 1] == pytest.approx(virgin, rel=0.05, abs=2e-6)
    q_peak = up[-1, 1]
    assert 0.0 < q_peak < 3.0 * g_up / sigma0                                  # deflected, not sliding
    q_res = down[-1, 1]
    expected_res = q_peak - (g_down / sigma0) * math.log(1.0 + peak / g_down)
    assert q_res == pytest.approx(expected_res, rel=0.1)
    assert q_res > 0.3 * q_peak                                                 # hysteresis: it does not return


def test_lugre_friction_lags_the_speed(base):
    """Speed oscillating through the Stribeck range without reversing: on the way up friction is
    higher than on the way down at the same speed (frictional lag), unlike the static map."""
    p = _lugre(base)
    jp = p.joints[0]
    c = effect_consts(jp, 2 * math.pi / (6 * jp.spec.pole_pairs * jp.gear_ratio))
    fr = JointFriction(jp.friction, jp.gear_ratio)
    z, q = 0.0, 0.0
    up, down = [], []
    for k in range(4000):
        t = k * DT
        v = 0.03 + 0.025 * math.sin(2 * math.pi * 2.0 * t)
        res = joint_tick(c, q, v, 0.0, 0.0, 0.0, 0.0, z, 0.0)
        z, q = res.z, q + v * DT
        if k > 1000 and 0.02 < v < 0.04:
            (up if math.cos(2 * math.pi * 2.0 * t) > 0 else down).append(-res.tau_friction)
    static_gap = fr.sliding_torque(0.025) - fr.sliding_torque(0.035)
    lag = np.mean(up) - np.mean(down)
    assert lag > 0.2 * abs(static_gap) and lag > 0.05


# --- (G4) cogging -------------------------------------------------------------------------------
def test_cogging_has_lcm_slots_poles_periods_per_motor_revolution_and_the_configured_amplitude(base):
    slots, amp = 9, 0.012    # 9 slots, 8 poles: lcm 72 (distinct from the 6p = 24 commutation ripple)
    p = replace(base.with_all_joints(ripple_fraction=0.0), "J1", "motor", slot_count=slots, cogging_torque_nm=amp)
    jp = p.joints[0]
    r = jp.gear_ratio
    n_cog = cogging_periods(slots, jp.spec.pole_pairs)
    assert n_cog == 72
    plant = ArmPlant(p, seed=3)
    th, cog, dx = [], [], []
    for k in range(3000):
        t0 = plant.truth()
        plant.step(only_joint(0, 0.2))
        t = plant.truth()
        if k >= 500:
            # the motor's own torque is r eta k_t i_avg (no ripple here): the rest is cogging
            cog.append(t.tau_motor_joint_nm[0] - r * jp.motor.efficiency * jp.spec.k_t * t.i_motor_avg_a[0])
            th.append(r * t0.q[0])
            dx.append(n_cog * r * t0.qd[0] * DT)
    th, cog = np.array(th), np.array(cog)
    sinc = np.mean([math.sin(d / 2) / (d / 2) for d in dx])
    c = np.mean(cog * np.exp(-1j * (n_cog * th + np.array(dx) / 2))) * 2   # mean over the tick: centred
    assert abs(c) == pytest.approx(r * amp * sinc, rel=0.03)
    assert np.angle(c) == pytest.approx(-math.pi / 2, abs=0.05)            # A sin(N theta)
    for other in (24, 36, 48, 144):
        assert abs(np.mean(cog * np.exp(-1j * other * th))) * 2 < 0.05 * abs(c)


# --- Hall phase offset ---------------------------------------------------------------------------
@pytest.mark.parametrize("phi", [0.0, 0.25, 0.8])
def test_hall_code_changes_at_the_configured_phase_offset(base, phi):
    p = base.with_all_joints(hall_edge_error=0.0, hall_phase_offset=phi)
    for kernel in kernels():
        plant = ArmPlant(p, seed=0, kernel=kernel)
        for j, jp in enumerate(p.joints):
            res = plant.halls[j].resolution_rad
            for n, eps in ((0, -1e-4), (0, 1e-4), (3, -1e-4), (3, 1e-4), (-2, 1e-4)):
                q_edge = (n + 0.5 + phi) * res            # the edge from sector n to n+1
                q = [0.0] * 7
                q[j] = q_edge + eps * res
                plant.reset(q)
                code = plant.sensor_frames()[j].hall_code
                assert code == SECTOR_CODES[(n + (1 if eps > 0 else 0)) % 6], (kernel, jp.name, n, eps)


def test_hall_phase_offset_moves_the_motor_angle_effects_with_the_sectors(base):
    """Commutation ripple keeps its maxima at the sector centres, q = (n + phi) * resolution."""
    phi = 0.4
    s = base.joints[0].spec
    h = HallSensor(s.pole_pairs, s.gear_ratio, [0.0] * (6 * s.pole_pairs), phi)
    lo, hi, _ = h.sector_bounds(0.3 * h.resolution_rad)
    assert (lo + hi) / 2 == pytest.approx(phi * h.resolution_rad, abs=1e-12)
    p = replace(base, "J1", "hall", hall_phase_offset=phi)
    c = effect_consts(p.joints[0], h.resolution_rad)
    centre_theta_m = s.gear_ratio * (phi * h.resolution_rad) + c.delta_m
    assert math.cos(6 * s.pole_pairs * centre_theta_m) == pytest.approx(1.0, abs=1e-9)


# --- (K1) cable harness --------------------------------------------------------------------------
def test_cable_harness_is_a_spring_about_its_neutral_angle_with_a_hysteresis_band(base):
    k_c, q_c, h_nm = 1.5, 0.2, 0.4
    p = replace(base, "J1", "cable", cable_stiffness_nm_per_rad=k_c, cable_neutral_rad=q_c, cable_hysteresis_nm=h_nm,
                cable_hysteresis_angle_rad=0.01)
    plant = ArmPlant(p, seed=3)
    rows = []
    for k in range(6000):
        plant.step(only_joint(0, 0.3 if (k // 1500) % 2 == 0 else -0.3))
        t = plant.truth()
        rows.append((t.q[0], t.qd[0], t.tau_cable_nm[0]))
    q, v, tc = np.array(rows).T
    # sliding branches: 3 q_h past each reversal, where the hysteresis element has saturated
    start = np.repeat(q[::1500], 1500)
    settled = np.abs(q - start) > 0.03
    moving_up, moving_down = settled & (v > 0.1), settled & (v < -0.1)
    slope_up, off_up = np.polyfit(q[moving_up], tc[moving_up], 1)
    slope_down, off_down = np.polyfit(q[moving_down], tc[moving_down], 1)
    assert slope_up == pytest.approx(-k_c, rel=0.01) and slope_down == pytest.approx(-k_c, rel=0.01)
    # tau = -k (q - q_c) -+ H: the two branches 2H apart, centred on the neutral angle
    assert off_up - off_down == pytest.approx(-2 * h_nm, rel=0.01)
    assert (off_up + off_down) / 2 == pytest.approx(k_c * q_c, rel=0.01)


# --- the arm as built ----------------------------------------------------------------------------
def test_as_built_link_offsets_change_the_mujoco_model_and_its_gravity_as_predicted(base):
    dm, dz = 0.5, 0.03
    p = replace(base, "J3", "as_built", link_mass_offset_kg=dm, link_com_offset_z_m=dz)
    pose = [0.0, -math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0]   # J2 horizontal: the largest gravity torque
    nominal, built = ArmPlant(base, keyframe=pose), ArmPlant(p, keyframe=pose)
    b = nominal._body[2]
    m0 = float(nominal.model.body_mass[b])
    assert built.model.body_mass[b] == pytest.approx(m0 + dm)
    assert built.model.body_inertia[b] == pytest.approx(nominal.model.body_inertia[b] * (m0 + dm) / m0)
    assert built.model.body_ipos[b] == pytest.approx(nominal.model.body_ipos[b] + np.array([0.0, 0.0, dz]))
    # J2's gravity torque: (r x m g) . axis over the links it carries, from each model's own frames
    def gravity_j2(plant):
        d = plant.data
        mujoco.mj_forward(plant.model, d)
        return float(d.qfrc_bias[1])

    def lever_torque(plant):
        m, d = plant.model, plant.data
        jid = plant._jnt[1]
        axis, anchor = d.xaxis[jid], d.xanchor[jid]
        g = m.opt.gravity
        return sum(float(np.dot(np.cross(d.xipos[i] - anchor, m.body_mass[i] * g), axis))
                   for i in range(plant._body[1], m.nbody))

    assert gravity_j2(built) - gravity_j2(nominal) == pytest.approx(
        -(lever_torque(built) - lever_torque(nominal)), rel=1e-6)
    assert abs(gravity_j2(built) - gravity_j2(nominal)) > 0.5 * dm * 9.81 * 0.2


def test_as_built_tolerances_are_drawn_by_their_own_seed_within_their_bounds(base):
    p = dataclasses.replace(base, link_mass_tolerance=0.1, link_com_tolerance_m=0.005, as_built_seed=4)
    nominal = ArmPlant(base)
    a, b = ArmPlant(p, seed=1), ArmPlant(p, seed=2)   # another noise seed: the same arm
    c = ArmPlant(dataclasses.replace(p, as_built_seed=5), seed=1)
    bodies = nominal._body
    m0, ma, mc = (np.array([pl.model.body_mass[i] for i in bodies]) for pl in (nominal, a, c))
    assert np.array_equal(ma, np.array([b.model.body_mass[i] for i in bodies]))
    assert not np.array_equal(ma, mc)
    assert np.all(np.abs(ma / m0 - 1) <= 0.1 + 1e-12) and np.abs(ma / m0 - 1).max() > 0.02
    dcom = np.array([a.model.body_ipos[i] - nominal.model.body_ipos[i] for i in bodies])
    assert np.all(np.abs(dcom) <= 0.005 + 1e-12) and np.abs(dcom).max() > 0.001
