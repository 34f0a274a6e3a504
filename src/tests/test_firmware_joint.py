"""JointFirmware as a whole: final approach stage, run-time configuration, a closed loop on a test motor."""
import math

import pytest

from sdfc.errors import FirmwareError
from sdfc.firmware import JointFirmware, Status, load
from sdfc.firmware.final_approach import APPROACH, COAST, HOLD, TRACK, FinalApproach
from sdfc.firmware.hall import CODE_OF_SECTOR, code_of_count

DT = 0.001


def fa(**kw):
    args = dict(window_counts=3, settle_ticks=5, ramp_a_per_s=100.0, ramp_max_a=0.5, bleed_tau_s=0.01, dt_s=DT)
    args.update(kw)
    return FinalApproach(**args)


def test_final_approach_enters_only_at_rest_and_within_the_window():
    f = fa()
    assert f.update(rest_ticks=4, error_counts=2, servo_current_a=0.1) == TRACK   # not settled
    assert f.update(rest_ticks=10, error_counts=4, servo_current_a=0.1) == TRACK  # outside window
    assert f.update(rest_ticks=10, error_counts=2, servo_current_a=0.1, creep_ff_a=0.8) == APPROACH
    assert f.direction == 1 and f.current_a == pytest.approx(0.8)   # the creep feedforward, no ramp yet


def test_creep_ramp_grows_only_without_edges_and_each_edge_halves_it():
    f = fa()
    f.update(10, -3, 0.0, creep_ff_a=0.7)
    currents = [f.current_a]
    for _ in range(10):
        f.update(10, -3, 0.0, creep_ff_a=0.7)   # no edge: the ramp rises at 100 A/s to its max
        currents.append(f.current_a)
    assert currents[1] == pytest.approx(-0.8)
    assert min(currents) == pytest.approx(-1.2)  # 0.7 + ramp_max_a 0.5
    f.update(10, -2, 0.0, creep_ff_a=0.7)        # an edge: the ramp halves
    assert f.ramp_a == pytest.approx(0.25)


def test_arrival_coasts_half_an_edge_interval_then_holds_and_bleeds():
    f = fa(bleed_tau_s=0.01)
    f.update(10, 1, 0.0, creep_ff_a=0.5)
    assert f.update(10, 0, 0.0, creep_ff_a=0.5, edge_interval_ticks=8) == COAST   # entered the count
    assert f.arrivals == 1 and f.coast_left == 4 and f.current_a == pytest.approx(0.5)
    states = [f.update(10, 0, 0.0, creep_ff_a=0.5) for _ in range(4)]
    assert states[:3] == [COAST] * 3 and states[3] == HOLD
    held = f.current_a
    f.update(10, 0, 0.0)
    assert abs(f.current_a) <= abs(held)
    assert f.update(10, -1, 0.0, creep_ff_a=0.5) == APPROACH and f.direction == -1   # pushed off: again


@pytest.mark.parametrize("direction, fraction, coast", [(1, 0.0, 5), (1, 0.3, 8), (1, -0.35, 1), (-1, 0.3, 2),
                                                         (-1, -0.4, 9)])
def test_arrival_coasts_to_the_targets_place_in_its_sector(direction, fraction, coast):
    f = fa()
    f.update(10, 2 * direction, 0.0, creep_ff_a=0.5)           # approaching from below (+1) or above (-1)
    # entering at the sector's near edge: 0.5 + dir * f of a sector to go, at 10 ticks a sector
    assert f.update(10, 0, 0.0, creep_ff_a=0.5, edge_interval_ticks=10, target_fraction=fraction) == COAST
    assert f.coast_left == coast


def test_with_the_creep_speed_held_a_slow_edge_keeps_the_ramp_and_a_fast_one_halves_it():
    def ramp_after(interval_ticks, creep_interval_ticks):
        f = fa(window_counts=10)
        f.update(10, 5, 0.0, creep_ff_a=0.5, creep_interval_ticks=creep_interval_ticks)
        for _ in range(interval_ticks - 1):                    # no edge: the ramp grows at 0.1 A a tick
            f.update(10, 5, 0.0, creep_ff_a=0.5, creep_interval_ticks=creep_interval_ticks)
        before = f.ramp_a
        f.update(10, 4, 0.0, creep_ff_a=0.5, creep_interval_ticks=creep_interval_ticks)   # the edge
        return before, f.ramp_a
    before, after = ramp_after(4, creep_interval_ticks=3)     # slower than the creep speed: kept
    assert after == before > 0.0
    before, after = ramp_after(2, creep_interval_ticks=3)     # faster: halved, as without it
    assert after == pytest.approx(0.5 * before)
    before, after = ramp_after(4, creep_interval_ticks=0)     # off: every edge halves
    assert after == pytest.approx(0.5 * before)


def test_hold_at_entry_bleeds_the_servo_current():
    f = fa(bleed_tau_s=0.01)
    f.update(10, 0, 0.3)
    assert f.state == HOLD
    for _ in range(10):
        f.update(10, 0, 0.0)
    assert f.current_a == pytest.approx(0.3 * math.exp(-11 * DT / 0.01))


def test_overshoot_flips_the_direction_and_motion_returns_to_track():
    f = fa()
    f.update(10, 2, 0.0)
    f.update(10, 2, 0.0)
    f.update(10, -1, 0.0)
    assert f.direction == -1 and f.ramp_a == 0.0
    assert f.update(0, -1, 0.0) == TRACK  # the setpoint moves again


def test_configure_applies_gains_keeps_state_and_refuses_geometry_changes():
    cfg = load("J1")
    fw = JointFirmware(cfg)
    fw.home(0.0, code_of_count(0))
    for _ in range(50):
        fw.tick(code_of_count(0), 0.0, 0.01, 0.0, 0.0)
    integral = fw.velocity_pi.integral
    fw.configure(cfg.with_changes(velocity_kp_a_per_rad_s=0.9, sdfc_enabled=False))
    assert fw.velocity_pi.kp == 0.9 and fw.velocity_pi.integral == integral and not fw.cfg.sdfc_enabled
    with pytest.raises(FirmwareError, match="gear_ratio cannot change"):
        fw.configure(cfg.with_changes(gear_ratio=100.0))


class MotorDouble:
    """A minimal test double of one joint (not the project's plant): winding, inertia, Coulomb + viscous."""

    def __init__(self, cfg, J=0.6, coulomb_a=0.3, viscous_a_per_rad_s=0.7, r=1.2, l=0.0012):
        self.cfg, self.J, self.r, self.l = cfg, J, r, l
        self.ktn = cfg.k_t_nm_per_a * cfg.gear_ratio
        self.fc, self.fv = coulomb_a * self.ktn, viscous_a_per_rad_s * self.ktn
        self.q = self.qd = self.i = 0.0

    def code(self):
        th = self.cfg.pole_pairs * self.cfg.gear_ratio * self.q + math.pi / 6
        return CODE_OF_SECTOR[int(math.floor(th / (math.pi / 3))) % 6]

    def step(self, duty, n=10):
        h = DT / n
        for _ in range(n):
            self.i += (duty * self.cfg.bus_voltage_v - self.r * self.i - self.ktn * self.qd) / self.l * h
            tau = self.ktn * self.i
            if self.qd == 0.0 and abs(tau) <= 1.2 * self.fc:
                continue  # static friction holds
            f = self.fc * math.copysign(1.0, self.qd if self.qd else tau) + self.fv * self.qd
            qd = self.qd + (tau - f) / self.J * h
            self.qd = 0.0 if self.qd and qd * self.qd < 0 else qd
            self.q += self.qd * h


def trapezoid(t, q1, v, t_acc=0.25):
    """(q_d, qd_d, qdd_d) of a 0 -> q1 move at speed v with t_acc long accelerations."""
    a = v / t_acc
    t_end = q1 / v + t_acc
    if t < t_acc:
        return 0.5 * a * t * t, a * t, a
    if t < t_end - t_acc:
        return 0.5 * a * t_acc ** 2 + v * (t - t_acc), v, 0.0
    if t < t_end:
        r = t_end - t
        return q1 - 0.5 * a * r * r, a * r, -a
    return q1, 0.0, 0.0


def ramp_move(fw, motor, q1, v, ff, ticks):
    """Move 0 -> q1; returns the max |q_d - q| [rad] during the move. ff: the motor double's exact
    inertia and friction as external current feedforward (an ideal SDFC)."""
    t_end = q1 / v + 0.25
    lag = 0.0
    for k in range(ticks):
        t = k * DT
        q_d, qd_d, qdd_d = trapezoid(t, q1, v)
        i_ff = None
        if ff:
            i_ff = motor.J / motor.ktn * qdd_d + (0.3 * math.copysign(1.0, qd_d) + 0.7 * qd_d if qd_d else 0.0)
        out = fw.tick(motor.code(), abs(motor.i), q_d, qd_d, qdd_d, i_ff_a=i_ff)
        assert -1.0 <= out.duty <= 1.0
        motor.step(out.duty)
        if t < t_end:
            lag = max(lag, abs(q_d - motor.q))
    return lag


def test_cascade_with_feedforward_tracks_and_without_it_lags_the_low_gain_way():
    v, q1 = math.radians(60), math.radians(20)
    cfg = load("J1")
    fw, motor = JointFirmware(cfg), MotorDouble(cfg)
    fw.home(0.0, motor.code())
    lag_ff = ramp_move(fw, motor, q1, v, True, 1500)
    cfg0 = load("J1", {"sdfc_enabled": False})
    fw0, motor0 = JointFirmware(cfg0), MotorDouble(cfg0)
    fw0.home(0.0, motor0.code())
    lag_no = ramp_move(fw0, motor0, q1, v, False, 1500)
    assert math.degrees(lag_ff) < 1.5
    assert math.degrees(lag_no) > 5.0


def test_final_approach_brings_a_stuck_joint_onto_the_target_count():
    cfg = load("J1", {"sdfc_enabled": False, "final_approach_settle_ticks": 50})
    fw, motor = JointFirmware(cfg), MotorDouble(cfg)
    fw.home(0.0, motor.code())
    target = 6 * cfg.resolution_rad  # 6 counts: the low-gain servo alone takes seconds to break away
    states = set()
    for _ in range(3000):
        out = fw.tick(motor.code(), abs(motor.i), target, 0.0, 0.0)
        states.add(out.status & (Status.FINAL_APPROACH | Status.HOLDING))
        motor.step(out.duty)
    assert Status.FINAL_APPROACH in states and Status.HOLDING in states
    assert fw.final_approach.arrivals >= 1
    assert abs(fw.hall.count - 6) <= 1


# --- deflection compensation (extension): the setpoint moves by the gear's wind-up ------------------
@pytest.mark.parametrize("kernel", ["python", "compiled"])
def test_a_gravity_loaded_joint_at_its_target_is_commanded_on_by_the_gears_wind_up(kernel):
    from sdfc.firmware.kernel import make_firmware

    over = dict(final_approach_enabled=False, current_offset_calibration_ticks=0, k_g=-0.03, k_v0=0.0, k_v=0.0,
                k_s=0.0, k_a0=0.0, k_a=0.0)
    K = 2.9e4
    stiff = make_firmware(load("J2", overrides=dict(over, gear_stiffness_nm_per_rad=K)), kernel=kernel)
    rigid = make_firmware(load("J2", overrides=dict(over, gear_stiffness_nm_per_rad=0.0)), kernel=kernel)
    G_k = 80
    for fw in (stiff, rigid):
        fw.home(0.0, code_of_count(0))
        fw.set_dynamics(0, G_k)
    cfg = stiff.cfg
    wind_up = cfg.k_t_nm_per_a * cfg.gear_ratio * cfg.k_g * G_k / K   # [rad]: -1.06 mrad, a third of a count
    outs = []
    for _ in range(200):   # at rest on the target count, the Hall code unchanged
        outs.append((stiff.tick(code_of_count(0), 0.0, 0.0, 0.0, 0.0), rigid.tick(code_of_count(0), 0.0, 0.0, 0.0, 0.0)))
    s, r = outs[-1]
    assert r.i_sdfc_a == pytest.approx(cfg.k_g * G_k) and s.i_sdfc_a == r.i_sdfc_a
    assert r.i_servo_a == pytest.approx(0.0, abs=1e-12)        # no error: nothing to correct
    # the position loop now sees the wind-up as an error: v_ref = kp * wind_up, integrated by the PI
    assert s.i_servo_a < -1e-4 and math.copysign(1.0, s.i_servo_a) == math.copysign(1.0, wind_up)
    off = make_firmware(load("J2", overrides=dict(over, gear_stiffness_nm_per_rad=K, sdfc_enabled=False)),
                        kernel=kernel)
    off.home(0.0, code_of_count(0))
    off.set_dynamics(0, G_k)
    for _ in range(200):
        o = off.tick(code_of_count(0), 0.0, 0.0, 0.0, 0.0)
    assert o.i_servo_a == pytest.approx(0.0, abs=1e-12)         # without the SDFC's gravity estimate: off
