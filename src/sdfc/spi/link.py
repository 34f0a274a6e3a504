"""Controller side of one board's link: numbers, encodes, exchanges and checks each tick's frames."""
from __future__ import annotations

from sdfc.errors import FrameError, FrameSequenceError
from sdfc.firmware.status import Status
from sdfc.spi import codec

_LINK_ERROR = int(Status.LINK_ERROR)


class BoardLink:
    """One board on a transport (``exchange(bytes) -> bytes``); :meth:`transfer` once per tick."""

    def __init__(self, transport, board: int):
        self.transport = transport
        self.board = board
        self.seq = 0
        self.errors = 0
        self.last_error: str | None = None

    def transfer(self, tick: int, slots: tuple[codec.JointCommand, codec.JointCommand]) -> codec.StateFrame:
        """Send this tick's commands; return the board's answer or raise FrameError (counted)."""
        self.seq = codec.next_seq(self.seq)
        frame = codec.CommandFrame(self.board, self.seq, tick & 0xFFFFFFFF, slots)
        reply = self.transport.exchange(codec.encode_command(frame))
        try:
            state = codec.decode_state(reply)
            if state.board != self.board:
                raise FrameError(f"answer from board {state.board}, expected board {self.board}")
            if state.seq != self.seq:
                raise FrameSequenceError(f"answer to seq {state.seq}, expected {self.seq} (stale or lost command)")
            if any(s.status & _LINK_ERROR for s in state.slots):
                raise FrameSequenceError(f"board {self.board} rejected command seq {self.seq} (LINK_ERROR)")
        except FrameError as exc:
            self.errors += 1
            self.last_error = str(exc)
            raise
        return state
