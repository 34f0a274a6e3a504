"""Hall decoding and edge-timing velocity (sdfc.firmware.hall)."""
import math

import pytest

from sdfc.errors import FirmwareError
from sdfc.firmware.hall import (CODE_OF_SECTOR, SECTOR_OF_CODE, EdgeVelocity, HallDecoder, code_of_count,
                                sector_of_code)

RES = 2 * math.pi / (24 * 80)  # J1: 0.1875 deg
DT = 0.001


def decoder(**kw):
    args = dict(resolution_rad=RES, dt_s=DT, accept_double_step=True, error_limit=5, error_window_ticks=100)
    args.update(kw)
    return HallDecoder(**args)


def test_decoder_tables_are_inverse_and_follow_the_positive_order():
    assert CODE_OF_SECTOR == (1, 3, 2, 6, 4, 5)  # INTERFACES.md: 1 -> 3 -> 2 -> 6 -> 4 -> 5
    for s, c in enumerate(CODE_OF_SECTOR):
        assert sector_of_code(c) == s
    for c in range(1, 7):
        assert CODE_OF_SECTOR[SECTOR_OF_CODE[c]] == c
    assert sector_of_code(0) == sector_of_code(7) == -1
    assert sector_of_code(8) == sector_of_code(-1) == -1


def test_adjacent_codes_differ_in_one_bit():
    for s in range(6):
        a, b = CODE_OF_SECTOR[s], CODE_OF_SECTOR[(s + 1) % 6]
        assert bin(a ^ b).count("1") == 1


def code_at(q, pole_pairs=4, gear=80):
    """The plant's geometry (INTERFACES.md): theta_e = pp*N*q + pi/6, sector = floor(theta_e / 60 deg)."""
    th = pole_pairs * gear * q + math.pi / 6
    return CODE_OF_SECTOR[int(math.floor(th / (math.pi / 3))) % 6]


@pytest.mark.parametrize("direction", [1, -1])
def test_count_follows_motion_both_directions_over_several_turns(direction):
    d = decoder()
    d.home(0.0, code_at(0.0))
    n_steps = 0
    for k in range(1, 20000):
        q = direction * k * RES / 7.0  # < 1 edge per tick
        steps = d.update(code_at(q), v_hint_rad_s=direction * RES / 7.0 / DT)
        n_steps += steps
        assert abs(d.count * RES - q) <= 0.5 * RES + 1e-12  # q_hall is the sector centre
    assert n_steps == d.count
    assert abs(d.count) > 2 * 6 * 4 * 10  # several electrical turns
    assert d.invalid_count == d.jump_count == 0


@pytest.mark.parametrize("q0_deg", [0.0, 12.34, -47.9, 89.99, 300.0])
def test_home_aligns_count_with_angle_and_code(q0_deg):
    q0 = math.radians(q0_deg)
    d = decoder()
    code = code_at(q0)
    d.home(q0, code)
    assert code_of_count(d.count) == code
    assert abs(d.count * RES - q0) <= 0.5 * RES + 1e-12


@pytest.mark.parametrize("phase", [0.0, 0.3, 0.5, 0.7, 0.95])
@pytest.mark.parametrize("q0_deg", [0.0, -30.0, 12.34])
def test_with_the_sectors_at_any_phase_the_position_is_within_half_a_count_of_the_sector(phase, q0_deg):
    """Sectors centred on q = (n - phase) * resolution (a magnet mounted at a phase to the joint
    zero: the plant's hall_phase_offset); the arm at q0 when homed. The firmware's position of
    every sector it passes is off the true centre by one constant within half a count. (Homing on
    the count grid, as before, was phase of a count off: 0.95 of one at the last phase.)"""
    def code(q):
        th = 4 * 80 * q + math.pi / 6 + phase * math.pi / 3
        return CODE_OF_SECTOR[int(math.floor(th / (math.pi / 3))) % 6]

    def centre(q):
        n = math.floor((4 * 80 * q + math.pi / 6 + phase * math.pi / 3) / (math.pi / 3))
        return (n - phase) * RES
    q0 = math.radians(q0_deg)
    d = decoder()
    d.home(q0, code(q0))
    assert d.count * RES + d.origin_rad == pytest.approx(q0, abs=1e-12)   # the sector it stands in is q0
    assert code_of_count(d.count) == code(q0)                              # the count still follows the code
    errors = set()
    for k in range(1, 4000):
        q = q0 + k * RES / 7.0
        d.update(code(q), v_hint_rad_s=RES / 7.0 / DT)
        errors.add(round((d.count * RES + d.origin_rad - centre(q)) / RES, 9))
    assert len(errors) == 1 and abs(errors.pop()) <= 0.5 + 1e-9


def test_home_on_the_grid_keeps_the_origin_zero():
    d = decoder()
    for q0 in (0.0, math.radians(-30.0), math.radians(60.0), -480 * RES):
        d.home(q0, code_of_count(round(q0 / RES)))
        assert d.origin_rad == 0.0 and d.count == round(q0 / RES)


def test_home_rejects_invalid_code():
    with pytest.raises(FirmwareError, match="invalid Hall code 7"):
        decoder().home(0.0, 7)


@pytest.mark.parametrize("bad", [0, 7])
def test_invalid_codes_are_flagged_counted_and_never_motion(bad):
    d = decoder()
    d.home(0.0, code_of_count(0))
    assert d.update(bad) == 0
    assert d.invalid and not d.jump
    assert d.count == 0 and d.invalid_count == 1
    # back to the same code: still no motion; the next sector: one step
    assert d.update(code_of_count(0)) == 0 and not d.invalid
    assert d.update(code_of_count(1)) == 1 and d.count == 1


@pytest.mark.parametrize("jump", [3, -3, 2, -2])
def test_impossible_jumps_are_flagged_and_not_counted(jump):
    d = decoder()
    d.home(0.0, code_of_count(0))
    assert d.update(code_of_count(jump), v_hint_rad_s=0.0) == 0
    assert d.jump and d.jump_count == 1 and d.count == 0
    # the new sector is the reference: the next adjacent step counts one
    assert d.update(code_of_count(jump + 1)) == 1 and d.count == 1


def test_double_step_accepted_only_when_the_velocity_makes_it_plausible():
    fast = 0.6 * RES / DT  # 0.6 edges per tick
    d = decoder()
    d.home(0.0, code_of_count(0))
    assert d.update(code_of_count(2), v_hint_rad_s=fast) == 2
    assert d.count == 2 and d.double_step_count == 1 and not d.jump
    # wrong direction hint: flagged
    assert d.update(code_of_count(4), v_hint_rad_s=-fast) == 0 and d.jump
    # switched off: flagged even when fast
    d2 = decoder(accept_double_step=False)
    d2.home(0.0, code_of_count(0))
    assert d2.update(code_of_count(2), v_hint_rad_s=fast) == 0 and d2.jump


def test_sectors_passed_during_missed_ticks_are_counted_not_flagged():
    """An emulated driver that missed ticks (real time, late: a timing fault of the wiring) sees
    the joint several sectors on: counted the short way (3 sectors: the velocity's way), no Hall
    error; the same change in consecutive ticks is a jump."""
    d = decoder(accept_double_step=False, error_limit=2)
    d.home(0.0, code_of_count(0))
    assert d.update(code_of_count(2), elapsed_ticks=3) == 2 and not d.jump and d.count == 2
    assert d.update(code_of_count(0), elapsed_ticks=2) == -2 and d.count == 0
    assert d.update(code_of_count(3), v_hint_rad_s=0.5, elapsed_ticks=4) == 3 and d.count == 3
    assert d.update(code_of_count(0), v_hint_rad_s=-0.5, elapsed_ticks=4) == -3 and d.count == 0
    for _ in range(5):   # never a fault however often
        d.update(code_of_count(2), elapsed_ticks=2)
        d.update(code_of_count(0), elapsed_ticks=2)
    assert not d.fault and d.jump_count == 0 and d.gap_steps == 30
    assert d.update(code_of_count(2)) == 0 and d.jump     # consecutive ticks: impossible


def test_hall_fault_after_too_many_errors_in_the_window_and_errors_expire():
    d = decoder(error_limit=3, error_window_ticks=10)
    d.home(0.0, code_of_count(0))
    d.update(0)
    d.update(7)
    assert not d.fault
    for _ in range(10):  # the two errors leave the window
        d.update(code_of_count(0))
    d.update(0)
    assert not d.fault
    d.update(7)
    d.update(0)
    assert d.fault
    d.clear_errors()
    assert not d.fault


def feed_edges(ev, interval_ticks, n_edges, direction=1):
    v = 0.0
    for _ in range(n_edges):
        for _ in range(interval_ticks - 1):
            v = ev.update(0)
        v = ev.update(direction)
    return v


def test_edge_velocity_is_resolution_over_interval_and_decays_then_times_out():
    ev = EdgeVelocity(RES, DT, timeout_s=0.1)
    v = feed_edges(ev, 5, 4)
    assert v == pytest.approx(RES / 0.005)
    for _ in range(5):  # within the last interval: held
        assert ev.update(0) == pytest.approx(RES / 0.005)
    v = ev.update(0)  # 6 ticks since the edge: decays as res / t
    assert v == pytest.approx(RES / 0.006)
    for _ in range(200):
        v = ev.update(0)
    assert v == 0.0


def test_edge_velocity_negative_direction_and_reversal_gives_zero():
    ev = EdgeVelocity(RES, DT, timeout_s=0.1)
    assert feed_edges(ev, 4, 3, direction=-1) == pytest.approx(-RES / 0.004)
    for _ in range(3):
        ev.update(0)
    assert ev.update(+1) == 0.0  # crossed the same boundary back


def test_speed_interval_bounds_the_true_speed_and_is_zero_at_rest():
    ev = EdgeVelocity(RES, DT, timeout_s=0.1)
    feed_edges(ev, 5, 3)
    lo, hi = ev.speed_interval_rad_s()
    assert lo == 0.0 and hi >= RES / 0.005
    for _ in range(20):
        ev.update(0)
    lo, hi = ev.speed_interval_rad_s()
    assert lo == -hi and hi == pytest.approx(RES / (0.020 - DT))  # 20 ticks without an edge
    for _ in range(100):
        ev.update(0)
    assert ev.speed_interval_rad_s() == (0.0, 0.0)


def test_a_late_driver_decodes_the_missed_ticks_from_the_hall_history_without_losing_counts():
    """JointFirmware.tick(missed_hall_codes=...): the codes of the ticks a late emulated driver
    missed are decoded in order before this tick's, as the FPGA's edge logic sees every tick. At
    one sector per tick a driver that runs every 4th tick keeps the exact count of one that runs
    every tick; bridging the same gaps by the sectors passed alone aliases (4 sectors look like -2)."""
    from sdfc.firmware import config as fw_config
    from sdfc.firmware.joint_firmware import JointFirmware

    def firmware():
        fw = JointFirmware(fw_config.load("J6"))
        fw.home(0.0, code_of_count(0))
        return fw

    every, history, gap = firmware(), firmware(), firmware()
    counts = [0] * 40 + list(range(1, 121))                      # still (offset calibration), then 1 sector/tick
    for k, n in enumerate(counts):
        every.tick(code_of_count(n), 0.0, 0.0, 0.0, 0.0)
        if k % 4 == 3:
            missed = [code_of_count(m) for m in counts[k - 3:k]]
            history.tick(code_of_count(n), 0.0, 0.0, 0.0, 0.0, missed_hall_codes=missed)
            gap.tick(code_of_count(n), 0.0, 0.0, 0.0, 0.0, elapsed_ticks=4)
    assert every.hall.count == history.hall.count == 120
    assert history.hall.jump_count == history.hall.invalid_count == 0 and history.hall.gap_steps == 0
    assert gap.hall.count != 120                                  # what the history is for
