"""An emulated driver board behind the same codec: two JointFirmware instances answering frames.

The board of Figure 1 drives two motors. Here it reads its sensors through :meth:`sense` (what
the real board's Hall inputs and ADC would give: from the simulator's sensor frames), runs one
firmware tick per received command frame (lock-step emulation of the 1 ms interrupt) and
answers with a state frame in the second half of the same full-duplex transfer (see
spidev.py for the layout). Its PWM outputs are :attr:`duties` (to the simulated motors).

A command frame the board rejects (bad CRC, truncated, replayed ...) still costs a tick: the
interrupt runs with no fresh setpoint (the firmware's watchdog counts), and the answer carries
the last accepted seq and the LINK_ERROR status bit, which the controller side then rejects as
a stale answer.
"""
from __future__ import annotations

from sdfc.errors import FrameError
from sdfc.firmware import JointFirmware
from sdfc.firmware.config import FirmwareConfig
from sdfc.firmware.status import Status
from sdfc.spi import codec
from sdfc.spi.codec import SlotFlags

_LINK_ERROR = int(Status.LINK_ERROR)


class EmulatedBoard:
    """A two-motor driver board; ``configs[i]`` is None for an unpopulated slot (J7's board)."""

    def __init__(self, address: int, configs: list[FirmwareConfig | None], turnaround_bytes: int = 2):
        if len(configs) != codec.JOINTS_PER_BOARD:
            raise ValueError(f"a board has {codec.JOINTS_PER_BOARD} slots, got {len(configs)} configs")
        self.address = address
        self.firmware = [JointFirmware(c) if c is not None else None for c in configs]
        self.turnaround_bytes = turnaround_bytes
        self.duties = [0.0] * codec.JOINTS_PER_BOARD
        self._hall = [1] * codec.JOINTS_PER_BOARD
        self._current = [0.0] * codec.JOINTS_PER_BOARD
        self.sequence = codec.SequenceChecker()
        self.rx_errors = 0
        self.last_error: str | None = None
        self._last_tick = 0

    def sense(self, slot: int, hall_code: int, current_a: float) -> None:
        """The board's own sensor readings for this tick (Hall code 0..7, current magnitude [A])."""
        self._hall[slot] = int(hall_code)
        self._current[slot] = float(current_a)

    def clock(self, tx: bytes) -> bytes:
        """One full-duplex transfer: MOSI bytes in, MISO bytes (same length) out."""
        n_cmd = codec.COMMAND_LEN
        cmd = None
        try:
            frame = codec.decode_command(tx[:n_cmd])
            if frame.board != self.address:
                raise FrameError(f"command for board {frame.board}, this is board {self.address}")
            self.sequence.accept(frame.seq)
            cmd = frame
        except FrameError as exc:
            self.rx_errors += 1
            self.last_error = str(exc)
        states = []
        for i, fw in enumerate(self.firmware):
            if fw is None:
                states.append(codec.JointState())
                continue
            s = cmd.slots[i] if cmd is not None else None
            args = (None, None, None)
            if s is not None and s.flags & SlotFlags.ACTIVE:
                if s.flags & SlotFlags.RESET_FAULT:
                    fw.reset()
                if s.flags & SlotFlags.HOME:
                    try:
                        fw.home(s.q_d_rad, self._hall[i])
                    except Exception as exc:  # noqa: BLE001 - an invalid code at homing: stay unhomed
                        self.last_error = str(exc)
                if s.flags & SlotFlags.DYNAMICS:
                    fw.set_dynamics(s.M_k, s.G_k)
                if s.flags & SlotFlags.SETPOINT:
                    args = (s.q_d_rad, s.qd_d_rad_s, s.qdd_d_rad_s2)
            out = fw.tick(self._hall[i], self._current[i], *args)
            self.duties[i] = out.duty
            status = out.status | (_LINK_ERROR if cmd is None else 0)
            states.append(codec.JointState(out.q_hall_rad, out.qd_filtered_rad_s, out.i_servo_a, out.i_sdfc_a,
                                           out.i_total_a, out.i_measured_a, out.duty, status, out.fault))
        if cmd is not None:
            self._last_tick = cmd.tick
        seq = self.sequence.last if self.sequence.last is not None else 0
        state = codec.encode_state(codec.StateFrame(self.address, seq, self._last_tick, tuple(states)))
        head = n_cmd + self.turnaround_bytes
        rx = bytes(head) + state
        return rx + bytes(max(0, len(tx) - len(rx)))


class EmulatedTransport:
    """``exchange(command) -> state`` against an EmulatedBoard, with the spidev transfer layout."""

    def __init__(self, board: EmulatedBoard, turnaround_bytes: int = 2):
        self.board = board
        self.turnaround_bytes = turnaround_bytes

    def exchange(self, command: bytes) -> bytes:
        length = len(command) + self.turnaround_bytes + codec.STATE_LEN
        rx = self.board.clock(bytes(command) + bytes(length - len(command)))
        return rx[length - codec.STATE_LEN:length]

    def close(self) -> None:
        pass
