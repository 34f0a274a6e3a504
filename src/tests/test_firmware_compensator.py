"""SDFC current, equation (12), alone and inside JointFirmware."""
import math

import pytest

from sdfc import description
from sdfc.firmware import JointFirmware, load
from sdfc.firmware.compensator import sdfc_current_a, sgn
from sdfc.firmware.hall import code_of_count
from sdfc.firmware.status import Status

# these tests look at the loops right after home(); the sensor-offset calibration ticks would
# only delay them (it has its own test in test_firmware_joint.py)
NO_CAL = {"current_offset_calibration_ticks": 0}


def test_sgn_is_zero_at_zero():
    assert sgn(0.0) == 0.0 and sgn(2.0) == 1.0 and sgn(-1e-9) == -1.0


@pytest.mark.parametrize("M_k,G_k,qd,qdd", [(50, -80, 1.0, 2.0), (0, 0, -0.3, 0.0), (100, 100, 0.0, -4.0),
                                             (-10, 33, 0.5, -1.5)])
def test_sdfc_current_equals_equation_12(M_k, G_k, qd, qdd):
    k_a0, k_a, k_v0, k_v, k_g = 0.05, 0.002, 0.145, 2.29, -0.0125
    expected = (k_a0 + k_a * M_k) * qdd + k_v0 * (1 if qd > 0 else -1 if qd < 0 else 0) + k_v * qd + k_g * G_k
    assert sdfc_current_a(k_a0, k_a, k_v0, k_v, k_g, M_k, G_k, qd, qdd) == pytest.approx(expected, abs=1e-15)


def test_each_term_of_equation_12_alone():
    assert sdfc_current_a(0.1, 0, 0, 0, 0, 0, 0, 0.0, 3.0) == pytest.approx(0.3)        # k_a0 * qdd
    assert sdfc_current_a(0, 0.01, 0, 0, 0, 40, 0, 0.0, 3.0) == pytest.approx(1.2)      # k_a * M_k * qdd
    assert sdfc_current_a(0, 0, 0.2, 0, 0, 0, 0, -0.1, 0.0) == pytest.approx(-0.2)      # k_v0 * sgn(qd)
    assert sdfc_current_a(0, 0, 0, 2.0, 0, 0, 0, -0.1, 0.0) == pytest.approx(-0.2)      # k_v * qd
    assert sdfc_current_a(0, 0, 0, 0, -0.0125, 0, 80, 0.0, 0.0) == pytest.approx(-1.0)  # k_g * G_k


def homed(joint, **overrides):
    fw = JointFirmware(load(joint, {**NO_CAL, **(overrides or {})}))
    fw.home(0.0, code_of_count(0))
    return fw


def test_firmware_reports_equation_12_with_table6_gains_and_set_dynamics():
    g = description.gains_from_table6()["J2"]
    fw = homed("J2")
    fw.set_dynamics(60, -45)
    out = fw.tick(code_of_count(0), 0.0, 0.0, 0.7, -1.2)
    expected = (g.k_a0 + g.k_a * 60) * -1.2 + g.k_v0 + g.k_v * 0.7 + g.k_g * -45
    assert out.i_sdfc_a == pytest.approx(expected)
    assert out.i_total_a == pytest.approx(max(-3.6, min(3.6, out.i_servo_a + out.i_sdfc_a)))


def test_dynamics_are_clipped_to_plus_minus_100():
    fw = homed("J3")
    fw.set_dynamics(250, -1000)
    assert (fw.M_k, fw.G_k) == (100, -100)


def test_sdfc_switch_and_external_feedforward():
    fw = homed("J1", sdfc_enabled=False)
    assert fw.tick(code_of_count(0), 0.0, 0.0, 1.0, 1.0).i_sdfc_a == 0.0
    fw = homed("J1")
    assert fw.tick(code_of_count(0), 0.0, 0.0, 1.0, 1.0, i_ff_a=0.42).i_sdfc_a == 0.42


def test_total_current_is_clipped_to_the_rated_current():
    fw = homed("J1")
    out = fw.tick(code_of_count(0), 0.0, 0.0, 1.0, 500.0)  # absurd acceleration
    assert out.i_total_a == pytest.approx(3.6)
    assert out.status & 64  # CURRENT_LIMIT
    assert math.isfinite(out.duty) and -1.0 <= out.duty <= 1.0


def test_stribeck_extension_is_zero_by_default_and_fades_with_measured_speed():
    from sdfc.firmware.compensator import sdfc_current_a

    base = sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, 0.3, 1.0)
    assert base == sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, 0.3, 1.0, 0.0, 0.05, 0.0)
    at_rest = sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, 0.3, 1.0, 0.25, 0.05, 0.0)
    assert at_rest - base == pytest.approx(0.25)          # full breakaway excess while standing
    moving = sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, 0.3, 1.0, 0.25, 0.05, 0.05)
    assert moving - base == pytest.approx(0.25 * math.exp(-1.0))
    back = sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, -0.3, 1.0, 0.25, 0.05, 0.0)
    assert back - sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, -0.3, 1.0) == pytest.approx(-0.25)
    assert sdfc_current_a(0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, 0.0, 0.0, 0.25) == pytest.approx(-0.02 * 50)


def test_current_offset_is_measured_after_home_with_the_bridge_off():
    fw = JointFirmware(load("J1", {"current_offset_calibration_ticks": 20}))
    fw.home(0.0, 1)
    for _ in range(20):
        out = fw.tick(1, 0.03, 0.0, 0.0, 0.0)
        assert out.duty == 0.0 and out.status & Status.CALIBRATING
    assert fw.current_offset_a == pytest.approx(0.03)
    out = fw.tick(1, 0.03, 0.0, 0.0, 0.0)
    assert not out.status & Status.CALIBRATING
    assert abs(out.i_measured_a) < 1e-12          # the offset no longer reads as current


def test_current_offset_calibration_is_rejected_when_the_joint_moves_or_reads_too_much():
    fw = JointFirmware(load("J1", {"current_offset_calibration_ticks": 5}))
    fw.home(0.0, 1)
    for _ in range(5):
        fw.tick(1, 0.9, 0.0, 0.0, 0.0)     # a falling joint's braking current, not an offset
    assert fw.current_offset_a == 0.0 and fw.offset_calibration_rejected
    fw = JointFirmware(load("J1", {"current_offset_calibration_ticks": 5}))
    fw.home(0.0, 1)
    for code in (1, 3, 3, 3, 3):            # an edge during calibration: the joint moved
        fw.tick(code, 0.02, 0.0, 0.0, 0.0)
    assert fw.current_offset_a == 0.0 and fw.offset_calibration_rejected


def test_dynamics_extrapolation_continues_the_last_slope_only_while_moving():
    cfg = {"current_offset_calibration_ticks": 0, "sdfc_enabled": True}
    plain = homed("J2", **cfg)
    extra = homed("J2", **cfg, dynamics_extrapolation_enabled=True)
    for fw in (plain, extra):
        fw.set_dynamics(100, -40)
        for _ in range(20):
            fw.tick(code_of_count(0), 0.0, 0.0, 0.5, 0.0)
        fw.set_dynamics(100, -50)                      # G_k fell 10 counts in 20 ticks
        for _ in range(10):
            out = fw.tick(code_of_count(0), 0.0, 0.0, 0.5, 0.0)
    k_g = plain.cfg.k_g
    assert out.i_sdfc_a - plain.last.i_sdfc_a == pytest.approx(k_g * -5.0)   # 10 ticks on: G_k -55
    resting = homed("J2", **cfg, dynamics_extrapolation_enabled=True)
    resting.set_dynamics(0, -40)
    for _ in range(20):
        resting.tick(code_of_count(0), 0.0, 0.0, 0.0, 0.0)
    resting.set_dynamics(0, -50)
    for _ in range(10):
        rest_out = resting.tick(code_of_count(0), 0.0, 0.0, 0.0, 0.0)
    assert rest_out.i_sdfc_a == pytest.approx(k_g * -50)                     # at rest: no extrapolation


# --- the fair `model` compensator (sdfc.rigid_body_feedforward) ----------------------------------
def test_the_model_compensator_adds_datasheet_rotors_and_the_sdfcs_friction_to_rnea():
    import math

    from sdfc import description
    from sdfc.rigid_body_feedforward import DATASHEET_ROTOR_INERTIA_KGM2, RigidBodyFeedforward

    motors = description.load_motors()
    gains = description.load_sdfc_gains(description.config_path("sdfc_gains_tuned.yaml"))
    bare = RigidBodyFeedforward(motors, gains=None, rotor_inertia=False)
    fair = RigidBodyFeedforward(motors, gains=gains)
    q = [0.2, -0.6, 0.1, -0.9, 0.3, 0.4, -0.2]
    qd = [0.5, -0.3, 0.0, 0.2, -0.4, 0.1, 0.6]
    qdd = [1.0, 2.0, -1.5, 0.0, 0.5, -2.0, 1.0]
    a, b = bare(0, q, q, qd, qdd), fair(0, q, q, qd, qdd)
    for j, name in enumerate(description.JOINTS):
        m, g = motors[name], gains[name]
        rotor = m.gear_ratio ** 2 * DATASHEET_ROTOR_INERTIA_KGM2[m.motor_type] * qdd[j] / (m.k_t * m.gear_ratio)
        s = math.copysign(1.0, qd[j]) if qd[j] else 0.0
        friction = (g.k_v0 * s + g.k_v * qd[j]) * (1.0 + g.a_f * s) if qd[j] else 0.0
        assert b[j] == pytest.approx(a[j] + rotor + friction, rel=1e-12, abs=1e-12), name


def test_posture_map_interpolates_between_its_knots_and_holds_its_end_values_beyond():
    from sdfc.firmware.compensator import posture_current_a

    table = [0.1 * n * n for n in range(13)]          # knots at -0.6, -0.5, ..., 0.6 rad
    q = [-0.6 + 0.1 * n for n in range(13)]
    for n in range(13):
        assert posture_current_a(q[n], -0.6, 0.6, table) == pytest.approx(table[n], abs=1e-12)
    assert posture_current_a(-0.55, -0.6, 0.6, table) == pytest.approx(0.05)           # halfway between knots 0, 1
    assert posture_current_a(0.125, -0.6, 0.6, table) == pytest.approx(0.1 * 49 + 0.25 * (0.1 * 64 - 0.1 * 49))
    assert posture_current_a(-2.0, -0.6, 0.6, table) == table[0]
    assert posture_current_a(5.0, -0.6, 0.6, table) == table[-1]


def test_posture_map_fields_are_validated_and_off_by_default():
    from sdfc.errors import ConfigError
    from sdfc.firmware import config

    cfg = config.load("J1")
    assert not cfg.posture_map_enabled and cfg.posture_i_a == (0.0,) * config.POSTURE_KNOTS
    on = cfg.with_changes(posture_q_min_rad=-1.0, posture_q_max_rad=1.0, posture_i_a=[0.1] * config.POSTURE_KNOTS)
    assert on.posture_map_enabled
    assert not on.with_changes(sdfc_enabled=False).posture_map_enabled
    assert not on.with_changes(posture_q_max_rad=-1.0).posture_map_enabled      # no span: off
    with pytest.raises(ConfigError, match=r"J1.posture_i_a must be a list of 13 numbers"):
        cfg.with_changes(posture_i_a=[0.1] * 5)
    with pytest.raises(ConfigError, match=r"J1.posture_i_a\[3\] = 12.0 is out of range \[-10, 10\] A"):
        cfg.with_changes(posture_i_a=[0.0, 0.0, 0.0, 12.0] + [0.0] * 9)
