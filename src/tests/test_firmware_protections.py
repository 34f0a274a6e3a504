"""Watchdog, stale dynamics, over-current, Hall fault and the latched fault state."""
import math

import pytest

from sdfc.firmware import Fault, JointFirmware, Status, load
from sdfc.firmware.hall import code_of_count
from sdfc.firmware.protections import CommandWatchdog, OvercurrentMonitor

# these tests look at the loops right after home(); the sensor-offset calibration ticks would
# only delay them (it has its own test in test_firmware_joint.py)
NO_CAL = {"current_offset_calibration_ticks": 0}

C0 = code_of_count(0)


def homed(joint="J1", **overrides):
    fw = JointFirmware(load(joint, {**NO_CAL, **(overrides or {})}))
    fw.home(0.0, C0)
    return fw


def test_watchdog_fires_exactly_at_its_timeout_and_clears_on_a_fresh_command():
    wd = CommandWatchdog(5)
    fired = [wd.update(False) for _ in range(8)]
    assert fired == [False, False, False, False, True, False, False, False]
    assert wd.fired and wd.events == 1
    wd.update(True)
    assert not wd.fired and wd.missing == 0


def test_firmware_watchdog_holds_the_hall_position_of_that_moment():
    fw = homed(watchdog_ticks=20)
    res = fw.cfg.resolution_rad
    for n in (1, 2, 3):  # the joint is 3 counts further when commands stop
        for _ in range(4):
            fw.tick(code_of_count(n), 0.0, 0.5, 0.2, 0.0)
    code = code_of_count(3)
    outs = [fw.tick(code, 0.0, None, None, None) for _ in range(25)]
    short, long_ = outs[:19], outs[19:]
    assert all(o.status & Status.SETPOINT_MISSING for o in outs)
    assert not any(o.status & Status.WATCHDOG for o in short)      # a short gap: extrapolated
    assert all(o.status & Status.WATCHDOG for o in long_)          # fires at tick 20
    assert fw.watchdog.events == 1
    assert fw._hold_q == pytest.approx(3 * res)
    # holding: no motion terms in the SDFC (J1 has k_g = 0)
    assert long_[-1].i_sdfc_a == 0.0
    out = fw.tick(code, 0.0, 0.5, 0.0, 0.0)
    assert not out.status & (Status.WATCHDOG | Status.SETPOINT_MISSING)


def test_watchdog_hold_keeps_the_gravity_term():
    fw = homed("J2", watchdog_ticks=3)
    fw.set_dynamics(0, 80)
    for _ in range(5):
        out = fw.tick(C0, 0.0, None, None, None)
    assert out.status & Status.WATCHDOG
    assert out.i_sdfc_a == pytest.approx(fw.cfg.k_g * 80)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_setpoints_count_as_missing(bad):
    fw = homed()
    out = fw.tick(C0, 0.0, bad, 0.0, 0.0)
    assert out.status & Status.SETPOINT_MISSING and math.isfinite(out.duty)


def test_stale_dynamics_warn_and_keep_the_last_values():
    fw = homed("J2", dynamics_stale_ticks=40)
    fw.set_dynamics(10, 50)
    outs = [fw.tick(C0, 0.0, 0.0, 0.0, 0.0) for _ in range(45)]
    assert not outs[39].status & Status.DYNAMICS_STALE
    assert outs[40].status & Status.DYNAMICS_STALE
    assert (fw.M_k, fw.G_k) == (10, 50)
    assert outs[44].i_sdfc_a == pytest.approx(fw.cfg.k_g * 50)
    fw.set_dynamics(11, 51)
    assert not fw.tick(C0, 0.0, 0.0, 0.0, 0.0).status & Status.DYNAMICS_STALE


def test_overcurrent_monitor_needs_consecutive_ticks():
    m = OvercurrentMonitor(5.0, 3)
    assert [m.update(x) for x in (6, 6, 1, 6, 6, 6)] == [False, False, False, False, False, True]


def test_overcurrent_fault_sticks_until_reset():
    fw = homed(overcurrent_limit_a=5.0, overcurrent_ticks=10)
    outs = [fw.tick(C0, 6.0, 0.1, 0.0, 0.0) for _ in range(10)]
    assert outs[8].fault == 0 and outs[8].status & Status.OVERCURRENT_WARN
    assert outs[9].fault == Fault.OVERCURRENT and outs[9].duty == 0.0
    for _ in range(100):  # current back to normal: still in fault
        out = fw.tick(C0, 0.1, 0.1, 0.0, 0.0)
        assert out.fault == Fault.OVERCURRENT and out.status & Status.FAULT and out.duty == 0.0
    fw.reset()
    out = fw.tick(C0, 0.1, 0.1, 0.0, 0.0)
    assert out.fault == 0 and not out.status & Status.FAULT


def test_hall_fault_from_invalid_codes_sticks_until_reset():
    fw = homed(hall_error_limit=5, hall_error_window_ticks=100)
    for _ in range(4):
        out = fw.tick(0, 0.0, 0.0, 0.0, 0.0)
        assert out.status & Status.HALL_INVALID and out.fault == 0
    out = fw.tick(7, 0.0, 0.0, 0.0, 0.0)
    assert out.fault == Fault.HALL and out.duty == 0.0
    for _ in range(200):
        assert fw.tick(C0, 0.0, 0.1, 0.0, 0.0).fault == Fault.HALL
    fw.reset()
    assert fw.tick(C0, 0.0, 0.1, 0.0, 0.0).fault == 0
    assert fw.q_hall_rad == 0.0  # invalid codes never moved the count


def test_not_homed_gives_zero_duty():
    fw = JointFirmware(load("J1", NO_CAL))
    out = fw.tick(C0, 0.0, 1.0, 0.0, 0.0)
    assert out.duty == 0.0 and out.status == Status.NOT_HOMED
