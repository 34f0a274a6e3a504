"""The SPI frame codec between the robot controller and a driver board (sections 4.1, 5.2).

What crosses the wire (section 4.1: "the dynamic inertia and gravity torque are included in
real-time control commands, such as position and velocity command"; section 5.2: "data
packets that contained ... each's position, velocity, and current"), for the two joints a
board drives (Figure 1):

* controller -> board, :class:`CommandFrame`: per joint q_d, qd_d, qdd_d and the normalised
  M_k, G_k, with flags (setpoint fresh, dynamics fresh, home, reset fault);
* board -> controller, :class:`StateFrame`: per joint Hall position, filtered velocity, the
  currents I_servo, I_sdfc, I_total and the measured current, the duty, status and fault.

Layout, little-endian, fixed length per version (``struct`` formats below):

    header  magic u8 = 0x5D | version u8 = 1 | kind u8 (1 command, 2 state) | board u8 |
            seq u16 | tick u32                                                  (10 bytes)
    command slot x 2: flags u8 | q_d i32 [1e-6 rad] | qd_d i32 [1e-6 rad/s] |
            qdd_d i32 [1e-6 rad/s^2] | M_k i8 | G_k i8                          (15 bytes)
    state slot x 2:   q_hall i32 [1e-6 rad] | qd_filtered i32 [1e-6 rad/s] |
            i_servo, i_sdfc, i_total, i_measured i16 [mA] | duty i16 [1/32767] |
            status u16 | fault u8                                               (21 bytes)
    trailer crc u32: CRC-32 (zlib, IEEE 802.3) of every byte before it

Command frames are 44 bytes, state frames 56. Ranges: angles and velocities +-2147 rad(/s),
currents +-32.767 A, duty [-1, 1], M_k and G_k [-100, 100]. Encoding a command outside its
range raises FrameError (a controller bug); telemetry outside its range saturates (the board
must always be able to answer).

The sequence number (u16, serial-number arithmetic of RFC 1982) protects against replayed and
reordered frames: :class:`SequenceChecker` accepts only a sequence number that is newer than
the last accepted one (0 < (seq - last) mod 2^16 < 2^15); a state frame answers the command
with the same seq. Every error is a :class:`sdfc.errors.FrameError` subclass saying what is
wrong: truncated/oversized, wrong start byte/version/kind, bad CRC, replayed/out of order.
"""
from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from enum import IntFlag

from sdfc.errors import (FrameCrcError, FrameError, FrameSequenceError, FrameTruncatedError,
                         FrameVersionError)

MAGIC = 0x5D
VERSION = 1
KIND_COMMAND = 1
KIND_STATE = 2
JOINTS_PER_BOARD = 2
MAX_BOARDS = 4  # 7 joints, two per board (Figure 1); the RS485 chain of Figure 14

HEADER = struct.Struct("<BBBBHI")
COMMAND_SLOT = struct.Struct("<Biiibb")
STATE_SLOT = struct.Struct("<iihhhhhHB")
CRC = struct.Struct("<I")

COMMAND_LEN = HEADER.size + JOINTS_PER_BOARD * COMMAND_SLOT.size + CRC.size
STATE_LEN = HEADER.size + JOINTS_PER_BOARD * STATE_SLOT.size + CRC.size

MICRO = 1e-6       # angle / velocity / acceleration unit [rad, rad/s, rad/s^2]
MILLI = 1e-3       # current unit [A]
DUTY_SCALE = 32767
I32 = (-2**31, 2**31 - 1)
I16 = (-2**15, 2**15 - 1)


class SlotFlags(IntFlag):
    """Per-joint flags of a command slot."""

    ACTIVE = 1       # the slot carries a joint
    SETPOINT = 2     # q_d, qd_d, qdd_d are fresh (else the board's watchdog counts)
    DYNAMICS = 4     # M_k, G_k are fresh (the board calls set_dynamics)
    HOME = 8         # q_d is the homing angle: home at the current Hall code
    RESET_FAULT = 16  # leave the latched fault state


@dataclass(frozen=True)
class JointCommand:
    """One joint's command slot. Units: rad, rad/s, rad/s^2; M_k, G_k normalised integers."""

    flags: int = 0
    q_d_rad: float = 0.0
    qd_d_rad_s: float = 0.0
    qdd_d_rad_s2: float = 0.0
    M_k: int = 0
    G_k: int = 0


@dataclass(frozen=True)
class JointState:
    """One joint's state slot. Units: rad, rad/s, A; duty in [-1, 1]."""

    q_hall_rad: float = 0.0
    qd_filtered_rad_s: float = 0.0
    i_servo_a: float = 0.0
    i_sdfc_a: float = 0.0
    i_total_a: float = 0.0
    i_measured_a: float = 0.0
    duty: float = 0.0
    status: int = 0
    fault: int = 0


@dataclass(frozen=True)
class CommandFrame:
    board: int
    seq: int
    tick: int
    slots: tuple[JointCommand, JointCommand]


@dataclass(frozen=True)
class StateFrame:
    board: int
    seq: int
    tick: int
    slots: tuple[JointState, JointState]


def _fixed(value: float, scale: float, lo: int, hi: int, what: str) -> int:
    """Round value/scale to an integer in [lo, hi]; FrameError if it does not fit."""
    if not math.isfinite(value):
        raise FrameError(f"{what} = {value!r} is not finite")
    n = round(value / scale)
    if not lo <= n <= hi:
        raise FrameError(f"{what} = {value!r} is out of the frame's range [{lo * scale:g}, {hi * scale:g}]")
    return n


def _saturated(value: float, scale: float, lo: int, hi: int) -> int:
    """Round value/scale to an integer, saturated to [lo, hi] (non-finite -> 0)."""
    if not math.isfinite(value):
        return 0
    n = round(value / scale)
    return lo if n < lo else (hi if n > hi else n)


def _header(kind: int, board: int, seq: int, tick: int) -> bytes:
    if not 0 <= board < MAX_BOARDS:
        raise FrameError(f"board address {board!r} out of range 0..{MAX_BOARDS - 1}")
    if not 0 <= seq <= 0xFFFF:
        raise FrameError(f"seq {seq!r} out of range 0..65535")
    if not 0 <= tick <= 0xFFFFFFFF:
        raise FrameError(f"tick {tick!r} out of range 0..2^32-1")
    return HEADER.pack(MAGIC, VERSION, kind, board, seq, tick)


def _seal(body: bytes) -> bytes:
    return body + CRC.pack(zlib.crc32(body))


def encode_command(frame: CommandFrame) -> bytes:
    """CommandFrame -> 44 bytes. FrameError names a field that does not fit."""
    if len(frame.slots) != JOINTS_PER_BOARD:
        raise FrameError(f"a command frame has {JOINTS_PER_BOARD} slots, got {len(frame.slots)}")
    parts = [_header(KIND_COMMAND, frame.board, frame.seq, frame.tick)]
    for i, s in enumerate(frame.slots):
        if not 0 <= s.flags <= 0xFF:
            raise FrameError(f"slot {i}: flags {s.flags!r} out of range 0..255")
        for name in ("M_k", "G_k"):
            v = getattr(s, name)
            if not (isinstance(v, int) and -100 <= v <= 100):
                raise FrameError(f"slot {i}: {name} = {v!r} must be an integer in [-100, 100]")
        parts.append(COMMAND_SLOT.pack(
            s.flags,
            _fixed(s.q_d_rad, MICRO, *I32, f"slot {i}: q_d [rad]"),
            _fixed(s.qd_d_rad_s, MICRO, *I32, f"slot {i}: qd_d [rad/s]"),
            _fixed(s.qdd_d_rad_s2, MICRO, *I32, f"slot {i}: qdd_d [rad/s^2]"),
            s.M_k, s.G_k))
    return _seal(b"".join(parts))


def encode_state(frame: StateFrame) -> bytes:
    """StateFrame -> 56 bytes; telemetry values saturate to their ranges."""
    if len(frame.slots) != JOINTS_PER_BOARD:
        raise FrameError(f"a state frame has {JOINTS_PER_BOARD} slots, got {len(frame.slots)}")
    parts = [_header(KIND_STATE, frame.board, frame.seq, frame.tick)]
    for s in frame.slots:
        parts.append(STATE_SLOT.pack(
            _saturated(s.q_hall_rad, MICRO, *I32), _saturated(s.qd_filtered_rad_s, MICRO, *I32),
            _saturated(s.i_servo_a, MILLI, *I16), _saturated(s.i_sdfc_a, MILLI, *I16),
            _saturated(s.i_total_a, MILLI, *I16), _saturated(s.i_measured_a, MILLI, *I16),
            _saturated(s.duty, 1.0 / DUTY_SCALE, -DUTY_SCALE, DUTY_SCALE),
            int(s.status) & 0xFFFF, int(s.fault) & 0xFF))
    return _seal(b"".join(parts))


def _check(data, kind: int, length: int) -> memoryview:
    """Length, start byte, version, kind, CRC - in that order, each with its own error."""
    view = memoryview(bytes(data))
    what = "command" if kind == KIND_COMMAND else "state"
    if len(view) < HEADER.size:
        raise FrameTruncatedError(f"{what} frame: {len(view)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, k = view[0], view[1], view[2]
    if magic != MAGIC:
        raise FrameVersionError(f"{what} frame: start byte 0x{magic:02X}, expected 0x{MAGIC:02X}")
    if version != VERSION:
        raise FrameVersionError(f"{what} frame: protocol version {version}, this codec speaks {VERSION}")
    if k != kind:
        raise FrameVersionError(f"{what} frame: kind {k}, expected {kind}")
    if len(view) != length:
        raise FrameTruncatedError(f"{what} frame: {len(view)} bytes, version {VERSION} frames are {length}")
    (crc,) = CRC.unpack_from(view, length - CRC.size)
    actual = zlib.crc32(view[:length - CRC.size])
    if crc != actual:
        raise FrameCrcError(f"{what} frame: CRC 0x{crc:08X} does not match the bytes (0x{actual:08X})")
    return view


def decode_command(data) -> CommandFrame:
    """bytes -> CommandFrame (FrameError subclasses on any defect)."""
    view = _check(data, KIND_COMMAND, COMMAND_LEN)
    _, _, _, board, seq, tick = HEADER.unpack_from(view, 0)
    if board >= MAX_BOARDS:
        raise FrameError(f"command frame: board address {board} out of range 0..{MAX_BOARDS - 1}")
    slots = []
    for i in range(JOINTS_PER_BOARD):
        flags, q, qd, qdd, m, g = COMMAND_SLOT.unpack_from(view, HEADER.size + i * COMMAND_SLOT.size)
        if not (-100 <= m <= 100 and -100 <= g <= 100):
            raise FrameError(f"command frame slot {i}: M_k {m} / G_k {g} outside [-100, 100]")
        slots.append(JointCommand(flags, q * MICRO, qd * MICRO, qdd * MICRO, m, g))
    return CommandFrame(board, seq, tick, tuple(slots))


def decode_state(data) -> StateFrame:
    """bytes -> StateFrame (FrameError subclasses on any defect)."""
    view = _check(data, KIND_STATE, STATE_LEN)
    _, _, _, board, seq, tick = HEADER.unpack_from(view, 0)
    slots = []
    for i in range(JOINTS_PER_BOARD):
        q, qd, i_s, i_c, i_t, i_m, duty, status, fault = STATE_SLOT.unpack_from(
            view, HEADER.size + i * STATE_SLOT.size)
        slots.append(JointState(q * MICRO, qd * MICRO, i_s * MILLI, i_c * MILLI, i_t * MILLI, i_m * MILLI,
                                duty / DUTY_SCALE, status, fault))
    return StateFrame(board, seq, tick, tuple(slots))


def quantise_command(c: JointCommand) -> JointCommand:
    """What a command slot becomes after a round trip through the wire."""
    return JointCommand(c.flags, round(c.q_d_rad / MICRO) * MICRO, round(c.qd_d_rad_s / MICRO) * MICRO,
                        round(c.qdd_d_rad_s2 / MICRO) * MICRO, c.M_k, c.G_k)


def seq_newer(seq: int, last: int) -> bool:
    """RFC 1982 serial-number order on 16 bits: is ``seq`` after ``last``?"""
    d = (seq - last) & 0xFFFF
    return 0 < d < 0x8000


def next_seq(seq: int) -> int:
    return (seq + 1) & 0xFFFF


class SequenceChecker:
    """Accepts only newer sequence numbers; counts the frames lost in between."""

    def __init__(self):
        self.last: int | None = None
        self.lost = 0
        self.rejected = 0

    def accept(self, seq: int) -> None:
        """Raise FrameSequenceError for a replayed or older seq; else remember it."""
        if self.last is not None:
            if seq == self.last:
                self.rejected += 1
                raise FrameSequenceError(f"seq {seq} replayed (last accepted {self.last})")
            if not seq_newer(seq, self.last):
                self.rejected += 1
                raise FrameSequenceError(f"seq {seq} is older than the last accepted {self.last} (out of order)")
            self.lost += ((seq - self.last) & 0xFFFF) - 1
        self.last = seq
