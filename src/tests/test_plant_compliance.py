"""(T1) gear compliance and transmission error (sdfc.plant.compliance): the three-segment curve,
the hysteresis, and that the plant's Hall sensors see the motor (q + delta) while truth's q is
the link; off by default."""
import math

import pytest

from sdfc.errors import ConfigError
from sdfc.plant.arm import ArmPlant
from sdfc.plant.compliance import ComplianceConsts, deflection, elastic_deflection, play
from sdfc.plant.hall import HallSensor
from sdfc.plant.params import PlantParams

# a size-25 cup-type gear of the catalogues' order (sdfc_sim/README.md, "Effects beyond eq. (12)")
CSF25 = dict(gear_stiffness_k1_nm_per_rad=2.5e4, gear_stiffness_k2_nm_per_rad=3.4e4,
             gear_stiffness_k3_nm_per_rad=4.4e4, gear_stiffness_t1_nm=14.0, gear_stiffness_t2_nm=48.0)
HORIZONTAL = [0.0, -math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0]   # P3: J2 holds the whole arm out


def _consts(**kw) -> ComplianceConsts:
    base = dict(k1=2.5e4, k2=3.4e4, k3=4.4e4, t1=14.0, t2=48.0, half_loss=0.0, te_out=0.0, te_out_phase=0.0,
                te_wg=0.0, te_wg_phase=0.0, ratio=80.0, delta_m=0.0)
    base.update(kw)
    return ComplianceConsts(**base)


def test_the_three_segment_curve_is_continuous_odd_and_has_the_catalogue_slopes():
    c = _consts()
    assert elastic_deflection(c, 7.0) == pytest.approx(7.0 / 2.5e4)
    at_t1 = 14.0 / 2.5e4
    at_t2 = at_t1 + 34.0 / 3.4e4
    assert elastic_deflection(c, 14.0) == pytest.approx(at_t1)
    assert elastic_deflection(c, 30.0) == pytest.approx(at_t1 + 16.0 / 3.4e4)
    assert elastic_deflection(c, 48.0) == pytest.approx(at_t2)
    assert elastic_deflection(c, 60.0) == pytest.approx(at_t2 + 12.0 / 4.4e4)
    for tau in (0.5, 14.0, 20.0, 48.0, 70.0):
        assert elastic_deflection(c, -tau) == -elastic_deflection(c, tau)
        eps = 1e-6
        assert elastic_deflection(c, tau + eps) - elastic_deflection(c, tau - eps) < 2 * eps / 2.5e4 * 1.0001
    assert elastic_deflection(_consts(k1=0.0), 30.0) == 0.0   # rigid


def test_the_hysteresis_loop_is_the_catalogues_loss_wide_at_zero_torque():
    w = 1.45e-4                     # half of a 1 arcmin hysteresis loss
    c = _consts(half_loss=w)
    p = 0.0
    for tau in [i * 0.5 for i in range(0, 41)] + [20.0 - i * 0.5 for i in range(0, 41)]:   # 0 -> +20 -> 0 N*m
        _, p = deflection(c, p, tau, 0.0)
    from_above = p
    for tau in [-i * 0.5 for i in range(0, 41)] + [-20.0 + i * 0.5 for i in range(0, 41)]:   # 0 -> -20 -> 0 N*m
        _, p = deflection(c, p, tau, 0.0)
    assert from_above - p == pytest.approx(2 * w)       # lost motion at zero torque: the loss
    assert play(0.0, 1e-4, w) == 0.0 and play(0.0, 3e-4, w) == pytest.approx(3e-4 - w)


def test_transmission_error_has_its_two_harmonics():
    c = _consts(k1=0.0, te_out=1.45e-4, te_out_phase=0.3, te_wg=7e-5, te_wg_phase=1.1, delta_m=0.2)
    q = 0.7
    d, _ = deflection(c, 0.0, 30.0, q)     # a rigid gear: no wind-up, whatever the torque
    assert d == pytest.approx(1.45e-4 * math.sin(q + 0.3) + 7e-5 * math.sin(2 * (80.0 * q + 0.2) + 1.1))


def _plant(keyframe=HORIZONTAL, **fields) -> ArmPlant:
    return ArmPlant(PlantParams.load().with_all_joints(**fields), keyframe=keyframe)


def test_at_power_up_the_gear_is_wound_by_the_gravity_it_holds():
    loss = 2.9e-4
    pl = _plant(gear_hysteresis_loss_rad=loss, **CSF25)
    c = _consts(half_loss=loss / 2)
    g = pl.data.qfrc_bias.tolist()
    assert g[1] > 30.0                   # J2 holds ~32.5 N*m at P3
    defl = pl.truth().gear_deflection_rad
    for j in range(7):
        want = elastic_deflection(c, g[j])
        want = want - loss / 2 if want > loss / 2 else want + loss / 2 if want < -loss / 2 else 0.0
        assert defl[j] == pytest.approx(want, abs=1e-12)
    assert 5e-4 < defl[1] < 2e-3         # J2: about 0.06 deg at the link, the accuracy targets' order


def test_the_hall_sensors_see_the_motor_and_truth_is_the_link():
    soft = dict(gear_stiffness_k1_nm_per_rad=100.0, gear_stiffness_k2_nm_per_rad=100.0,
                gear_stiffness_k3_nm_per_rad=100.0, gear_stiffness_t1_nm=0.0, gear_stiffness_t2_nm=0.0)
    pl = _plant(**soft)                  # 0.3 rad of wind-up on J2: dozens of Hall sectors
    rigid = _plant()
    assert pl.truth().gear_deflection_rad[1] > 0.3
    for _ in range(50):
        frames = pl.sensor_frames()
        t = pl.truth()
        for j in range(7):
            jp = pl.params.joints[j]
            h = HallSensor(jp.spec.pole_pairs, jp.spec.gear_ratio, pl.halls[j].edge_errors, pl.halls[j].phase_offset)
            assert frames[j].hall_code == h.code(t.q[j] + t.gear_deflection_rad[j])
        assert t.gear_deflection_rad[1] > 0.01   # (less once the arm slides: friction and braking carry it)
        pl.step([0.0] * 7)
        rigid.sensor_frames()
        rigid.step([0.0] * 7)
    assert rigid.truth().gear_deflection_rad == [0.0] * 7
    assert rigid.sensor_frames()[1].hall_code != pl.sensor_frames()[1].hall_code


def test_transmitted_torque_balances_the_motor_side_while_the_arm_moves():
    pl = _plant(keyframe="home", **CSF25)
    duty = [0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # J1 accelerates against its friction and rotor inertia
    for _ in range(300):
        pl.sensor_frames()
        pl.step(duty)
    t = pl.truth()
    tau_s = t.tau_motor_joint_nm[0] + t.tau_friction_nm[0] - pl.params.joints[0].armature_kgm2 * t.qdd[0]
    assert t.qd[0] > 0.1
    assert t.gear_deflection_rad[0] == pytest.approx(elastic_deflection(_consts(), tau_s), rel=1e-9)


def test_off_by_default():
    pl = ArmPlant(PlantParams.load())
    assert not pl._compliance_on and pl.truth().gear_deflection_rad == [0.0] * 7


@pytest.mark.parametrize("fields, message", [
    (dict(gear_stiffness_k1_nm_per_rad=2.5e4), "gear_stiffness_k2_nm_per_rad: must be > 0"),
    (dict(CSF25, gear_stiffness_t2_nm=10.0), "gear_stiffness_t2_nm: 10.0 must be >= gear_stiffness_t1_nm"),
    (dict(gear_hysteresis_loss_rad=3e-4), "gear_hysteresis_loss_rad: needs gear_stiffness_k1_nm_per_rad > 0"),
    (dict(transmission_error_wg_rad=0.02), "transmission_error_wg_rad"),
])
def test_bad_compliance_parameters_are_refused_with_the_field(fields, message):
    with pytest.raises(ConfigError, match=message):
        PlantParams.load().with_all_joints(**fields)


def test_twin_v1_is_twin_v0_with_a_compliant_gear_on_every_joint():
    import pathlib

    plants = pathlib.Path(__file__).resolve().parents[2] / "sdfc_sim" / "config" / "plants"
    v0 = PlantParams.load(overrides=plants / "twin_v0.yaml")
    v1 = PlantParams.load(overrides=plants / "twin_v1.yaml")
    for a, b in zip(v0.joints, v1.joints):
        assert b.compliance.gear_stiffness_k1_nm_per_rad > 0.0 and b.compliance.gear_hysteresis_loss_rad > 0.0
        assert b.compliance.transmission_error_output_rad > 0.0
        assert dataclasses_without(a, "compliance") == dataclasses_without(b, "compliance")
    pl = ArmPlant(v1, keyframe=HORIZONTAL)
    wind_up_deg = math.degrees(pl.truth().gear_deflection_rad[1])
    assert 0.04 < wind_up_deg < 0.1     # the header's 0.063 deg, less half the hysteresis, plus TE


def dataclasses_without(jp, name):
    import dataclasses

    return dataclasses.replace(jp, **{name: type(getattr(jp, name))()})
