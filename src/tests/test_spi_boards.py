"""BoardDrivers: joints on emulated boards through the codec, the node's emulated backend."""
import pytest

from sdfc.errors import FrameError
from sdfc.firmware import config
from sdfc.firmware.drivers import LocalDrivers
from sdfc.firmware.hall import code_of_count
from sdfc.spi.boards import BoardDrivers, board_of

# these tests look at the loops right after home(); the sensor-offset calibration ticks would
# only delay them (it has its own test in test_firmware_joint.py)
NO_CAL = {"current_offset_calibration_ticks": 0}


def test_board_of_two_joints_per_board():
    assert [board_of(j) for j in range(7)] == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1), (3, 0)]


def test_emulated_boards_match_local_firmware_within_wire_quantisation():
    joints = [0, 1, 2, 6]
    cfgs = {j: config.load(f"J{j + 1}", NO_CAL) for j in joints}
    boards, local = BoardDrivers(cfgs, emulate=True), LocalDrivers(cfgs)
    assert sorted(boards.boards) == [0, 1, 3]
    codes = [code_of_count(0)] * 7
    for d in (boards, local):
        d.home([0.0] * 7, codes)
    for k in range(40):
        sp = ([0.001 * k] * 7, [0.05] * 7, [0.1] * 7)
        dyn = ([20] * 7, [-30] * 7) if k % 20 == 1 else None
        db, sb = boards.step(k, codes, [0.02] * 7, sp, dyn)
        # the boards' first frame carries the homing angle instead of a setpoint
        dl, sl = local.step(k, codes, [0.02] * 7, sp if k else None, dyn)
        assert [s.joint_index for s in sb] == joints
        for a, b in zip(db, dl):
            assert a == pytest.approx(b, abs=2e-4)
        for a, b in zip(sb, sl):
            assert a.i_sdfc_a == pytest.approx(b.i_sdfc_a, abs=2e-3)


def test_reset_request_travels_with_the_next_frame():
    cfgs = {0: config.load("J1", {**NO_CAL, "overcurrent_limit_a": 1.0, "overcurrent_ticks": 3})}
    d = BoardDrivers(cfgs, emulate=True)
    codes = [code_of_count(0)] * 7
    d.home([0.0] * 7, codes)
    for k in range(6):
        d.step(k, codes, [5.0] * 7, None, None)
    assert d.fault_of(0) == 2
    d.reset_faults()
    d.step(6, codes, [0.0] * 7, None, None)
    assert d.fault_of(0) == 0


def test_real_boards_refuse_configuration_changes():
    class NullTransport:
        def exchange(self, command):
            return b""

    d = BoardDrivers({0: config.load("J1", NO_CAL)}, transport_for=lambda b: NullTransport())
    with pytest.raises(FrameError, match="no configuration frames"):
        d.configure(0, config.load("J1", NO_CAL))
    duties, states = d.step(0, None, None, None, None)  # a dead link: counted, last states kept
    assert duties is None and d.link_errors == 1 and len(states) == 1
