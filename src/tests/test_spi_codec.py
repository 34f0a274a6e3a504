"""SPI frame codec: round trips, corruption, truncation, replay (property tests with hypothesis)."""
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sdfc.errors import FrameCrcError, FrameError, FrameSequenceError, FrameTruncatedError, FrameVersionError
from sdfc.spi import codec
from sdfc.spi.codec import (CommandFrame, JointCommand, JointState, SequenceChecker, StateFrame, decode_command,
                            decode_state, encode_command, encode_state)

micro = st.integers(min_value=-2**31, max_value=2**31 - 1)
norm = st.integers(min_value=-100, max_value=100)
milli = st.integers(min_value=-2**15, max_value=2**15 - 1)

command_slot = st.builds(lambda f, q, qd, qdd, m, g: JointCommand(f, q * 1e-6, qd * 1e-6, qdd * 1e-6, m, g),
                         st.integers(0, 255), micro, micro, micro, norm, norm)
command_frame = st.builds(lambda b, s, t, a, c: CommandFrame(b, s, t, (a, c)),
                          st.integers(0, codec.MAX_BOARDS - 1), st.integers(0, 0xFFFF),
                          st.integers(0, 0xFFFFFFFF), command_slot, command_slot)
state_slot = st.builds(lambda q, qd, a, b, c, d, duty, s, f: JointState(q * 1e-6, qd * 1e-6, a * 1e-3, b * 1e-3,
                                                                        c * 1e-3, d * 1e-3, duty / 32767, s, f),
                       micro, micro, milli, milli, milli, milli, st.integers(-32767, 32767),
                       st.integers(0, 0xFFFF), st.integers(0, 255))
state_frame = st.builds(lambda b, s, t, a, c: StateFrame(b, s, t, (a, c)),
                        st.integers(0, codec.MAX_BOARDS - 1), st.integers(0, 0xFFFF),
                        st.integers(0, 0xFFFFFFFF), state_slot, state_slot)


def close_slots(a, b, fields, tol):
    for x, y in zip(a, b):
        for f in fields:
            assert getattr(x, f) == pytest.approx(getattr(y, f), abs=tol), f


def test_frame_lengths_are_fixed():
    assert codec.COMMAND_LEN == 44 and codec.STATE_LEN == 56


@settings(max_examples=300, deadline=None)
@given(command_frame)
def test_command_round_trip(frame):
    data = encode_command(frame)
    assert len(data) == codec.COMMAND_LEN
    back = decode_command(data)
    assert (back.board, back.seq, back.tick) == (frame.board, frame.seq, frame.tick)
    for x, y in zip(back.slots, frame.slots):
        assert (x.flags, x.M_k, x.G_k) == (y.flags, y.M_k, y.G_k)
    close_slots(back.slots, frame.slots, ("q_d_rad", "qd_d_rad_s", "qdd_d_rad_s2"), 1e-9)
    assert encode_command(back) == data  # the decoded frame is a fixed point


@settings(max_examples=300, deadline=None)
@given(state_frame)
def test_state_round_trip(frame):
    back = decode_state(encode_state(frame))
    assert (back.board, back.seq, back.tick) == (frame.board, frame.seq, frame.tick)
    for x, y in zip(back.slots, frame.slots):
        assert (x.status, x.fault) == (y.status, y.fault)
    close_slots(back.slots, frame.slots, ("q_hall_rad", "qd_filtered_rad_s", "i_servo_a", "i_sdfc_a", "i_total_a",
                                          "i_measured_a", "duty"), 1e-9)


@settings(max_examples=500, deadline=None)
@given(command_frame, st.data())
def test_any_corruption_of_a_command_frame_is_detected(frame, data):
    raw = bytearray(encode_command(frame))
    positions = data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=8, unique=True))
    for p in positions:
        raw[p] ^= data.draw(st.integers(1, 255))
    with pytest.raises(FrameError):
        decode_command(bytes(raw))


@settings(max_examples=500, deadline=None)
@given(state_frame, st.data())
def test_any_corruption_of_a_state_frame_is_detected(frame, data):
    raw = bytearray(encode_state(frame))
    positions = data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=8, unique=True))
    for p in positions:
        raw[p] ^= data.draw(st.integers(1, 255))
    with pytest.raises(FrameError):
        decode_state(bytes(raw))


@settings(max_examples=200, deadline=None)
@given(command_frame, st.data())
def test_truncated_or_extended_frames_are_detected(frame, data):
    raw = encode_command(frame)
    cut = data.draw(st.integers(0, len(raw) - 1))
    with pytest.raises(FrameTruncatedError):
        decode_command(raw[:cut])
    extra = data.draw(st.binary(min_size=1, max_size=8))
    with pytest.raises(FrameTruncatedError):
        decode_command(raw + extra)


def test_each_defect_has_its_own_error_and_message():
    raw = bytearray(encode_command(CommandFrame(1, 7, 99, (JointCommand(), JointCommand()))))
    bad_crc = bytearray(raw)
    bad_crc[12] ^= 0x01
    with pytest.raises(FrameCrcError, match="CRC"):
        decode_command(bytes(bad_crc))
    wrong_version = bytearray(raw)
    wrong_version[1] = 2
    with pytest.raises(FrameVersionError, match="protocol version 2, this codec speaks 1"):
        decode_command(bytes(wrong_version))
    with pytest.raises(FrameVersionError, match="kind 1, expected 2"):
        decode_state(bytes(raw) + bytes(12))
    with pytest.raises(FrameTruncatedError, match="shorter than the 10-byte header"):
        decode_command(bytes(raw[:5]))


def test_command_values_out_of_range_are_refused_by_name():
    with pytest.raises(FrameError, match="slot 1: qd_d"):
        encode_command(CommandFrame(0, 0, 0, (JointCommand(), JointCommand(qd_d_rad_s=5000.0))))
    with pytest.raises(FrameError, match="slot 0: M_k = 101"):
        encode_command(CommandFrame(0, 0, 0, (JointCommand(M_k=101), JointCommand())))
    with pytest.raises(FrameError, match="board address 4"):
        encode_command(CommandFrame(4, 0, 0, (JointCommand(), JointCommand())))


def test_state_telemetry_saturates_instead_of_failing():
    s = decode_state(encode_state(StateFrame(0, 0, 0, (JointState(i_total_a=99.0, duty=3.0), JointState()))))
    assert s.slots[0].i_total_a == pytest.approx(32.767) and s.slots[0].duty == 1.0


def test_crc_is_zlib_crc32_of_the_frame_body():
    import zlib
    raw = encode_command(CommandFrame(0, 1, 2, (JointCommand(), JointCommand())))
    assert struct.unpack("<I", raw[-4:])[0] == zlib.crc32(raw[:-4])


@given(st.integers(0, 0xFFFF), st.lists(st.integers(1, 0x7FFF), min_size=1, max_size=20))
def test_increasing_sequence_numbers_are_accepted_across_the_wrap(start, steps):
    chk = SequenceChecker()
    seq = start
    chk.accept(seq)
    for d in steps:
        seq = (seq + d) & 0xFFFF
        chk.accept(seq)
    assert chk.lost == sum(d - 1 for d in steps)


@given(st.integers(0, 0xFFFF), st.integers(0, 0x7FFF))
def test_replayed_and_reordered_sequence_numbers_are_rejected(last, back):
    chk = SequenceChecker()
    chk.accept(last)
    with pytest.raises(FrameSequenceError):
        chk.accept((last - back) & 0xFFFF)  # back = 0: a replay; else older
    assert chk.rejected == 1 and chk.last == last
