"""Emulated driver board behind the codec, and the controller-side BoardLink."""
import pytest

from sdfc.errors import FrameSequenceError
from sdfc.firmware import Fault, JointFirmware, Status, load
from sdfc.firmware.hall import code_of_count
from sdfc.spi import codec
from sdfc.spi.codec import JointCommand, SlotFlags
from sdfc.spi.emulated import EmulatedBoard, EmulatedTransport
from sdfc.spi.link import BoardLink

# these tests look at the loops right after home(); the sensor-offset calibration ticks would
# only delay them (it has its own test in test_firmware_joint.py)
NO_CAL = {"current_offset_calibration_ticks": 0}

F = SlotFlags
C0 = code_of_count(0)


def board_and_link(joints=("J1", "J2")):
    cfgs = [load(j, NO_CAL) if j else None for j in joints]
    board = EmulatedBoard(1, cfgs)
    return board, BoardLink(EmulatedTransport(board), 1), cfgs


def test_board_answers_what_two_local_firmwares_compute():
    board, link, cfgs = board_and_link()
    local = [JointFirmware(c) for c in cfgs]
    for fw in local:
        fw.home(0.0, C0)
    for slot in (0, 1):
        board.sense(slot, C0, 0.0)
    link.transfer(0, (JointCommand(F.ACTIVE | F.HOME), JointCommand(F.ACTIVE | F.HOME)))
    for fw in local:
        fw.tick(C0, 0.0, None, None, None)
    local[1].set_dynamics(0, 70)
    for k in range(1, 30):
        q = 0.002 * k
        cmds = (JointCommand(F.ACTIVE | F.SETPOINT, q, 0.1, 0.0),
                JointCommand(F.ACTIVE | F.SETPOINT | (F.DYNAMICS if k == 1 else 0), -q, -0.1, 0.5, 0, 70))
        for slot in (0, 1):
            board.sense(slot, C0, 0.05 * slot)
        state = link.transfer(k, cmds)
        wire = [codec.quantise_command(c) for c in cmds]
        outs = [local[i].tick(C0, 0.05 * i, wire[i].q_d_rad, wire[i].qd_d_rad_s, wire[i].qdd_d_rad_s2)
                for i in (0, 1)]
        assert state.tick == k and state.seq == link.seq
        for i in (0, 1):
            assert board.duties[i] == outs[i].duty
            assert state.slots[i].duty == pytest.approx(outs[i].duty, abs=1 / 32767)
            assert state.slots[i].i_sdfc_a == pytest.approx(outs[i].i_sdfc_a, abs=1e-3)
            assert state.slots[i].status == outs[i].status


def test_unpopulated_slot_stays_silent():
    board, link, _ = board_and_link(("J7", None))
    board.sense(0, C0, 0.0)
    link.transfer(0, (JointCommand(F.ACTIVE | F.HOME), JointCommand()))
    state = link.transfer(1, (JointCommand(F.ACTIVE | F.SETPOINT, 0.01), JointCommand(F.ACTIVE | F.SETPOINT, 1.0)))
    assert state.slots[1] == codec.JointState() and board.duties[1] == 0.0


def test_corrupted_command_costs_a_tick_and_is_reported():
    board, link, _ = board_and_link()
    for slot in (0, 1):
        board.sense(slot, C0, 0.0)
    link.transfer(0, (JointCommand(F.ACTIVE | F.HOME), JointCommand(F.ACTIVE | F.HOME)))
    good = codec.encode_command(codec.CommandFrame(1, 2, 1, (JointCommand(F.ACTIVE | F.SETPOINT, 0.1),
                                                             JointCommand(F.ACTIVE | F.SETPOINT, 0.1))))
    bad = bytearray(good)
    bad[20] ^= 0xFF
    answer = codec.decode_state(EmulatedTransport(board).exchange(bytes(bad)))
    assert board.rx_errors == 1 and "CRC" in board.last_error
    assert answer.seq == 1  # the last accepted command
    assert all(s.status & Status.LINK_ERROR and s.status & Status.SETPOINT_MISSING for s in answer.slots)
    assert board.firmware[0].ticks == 2


def test_replayed_command_is_rejected_by_the_board_and_the_stale_answer_by_the_link():
    board, link, _ = board_and_link()
    link.transfer(0, (JointCommand(F.ACTIVE), JointCommand(F.ACTIVE)))
    frame = codec.encode_command(codec.CommandFrame(1, link.seq, 0, (JointCommand(F.ACTIVE), JointCommand(F.ACTIVE))))
    EmulatedTransport(board).exchange(frame)  # the same seq again
    assert "replayed" in board.last_error
    link.seq = 0  # a controller that restarted its numbering reuses seq 1: the board refuses it
    with pytest.raises(FrameSequenceError, match="board 1 rejected command seq 1"):
        link.transfer(1, (JointCommand(F.ACTIVE), JointCommand(F.ACTIVE)))
    link.seq = 10
    link.transfer(2, (JointCommand(F.ACTIVE), JointCommand(F.ACTIVE)))  # newer again: accepted
    assert link.errors == 1 and board.sequence.lost == 9


def test_reset_fault_flag_reaches_the_firmware():
    board, link, _ = board_and_link()
    board.sense(0, C0, 0.0)
    board.sense(1, C0, 0.0)
    link.transfer(0, (JointCommand(F.ACTIVE | F.HOME), JointCommand(F.ACTIVE | F.HOME)))
    board.sense(0, C0, 50.0)  # a huge current on slot 0
    for k in range(1, 80):
        state = link.transfer(k, (JointCommand(F.ACTIVE | F.SETPOINT), JointCommand(F.ACTIVE | F.SETPOINT)))
    assert state.slots[0].fault == Fault.OVERCURRENT and state.slots[1].fault == 0
    board.sense(0, C0, 0.0)
    state = link.transfer(80, (JointCommand(F.ACTIVE | F.SETPOINT | F.RESET_FAULT), JointCommand(F.ACTIVE)))
    assert state.slots[0].fault == 0
