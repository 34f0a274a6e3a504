"""BoardDrivers: owned joints reached through driver boards over SPI links (``emulated``/``spi`` backends).

Joint index j sits on board j // 2, slot j % 2 (two motors per board, Figure 1). Each tick,
one command frame per board carries the setpoints, fresh M_k/G_k and one-off flags (home at
the first tick, reset fault on request); the answers are decoded into bus.DriverState. With
emulated boards the node also feeds each board its sensor readings and forwards its PWM
duties to the simulator; real boards sense and drive their motors themselves.
"""
from __future__ import annotations

from typing import Callable, Sequence

from sdfc import bus
from sdfc.errors import FrameError
from sdfc.firmware.config import FirmwareConfig
from sdfc.spi import codec
from sdfc.spi.codec import JointCommand, SlotFlags
from sdfc.spi.emulated import EmulatedBoard, EmulatedTransport
from sdfc.spi.link import BoardLink

F = SlotFlags


def board_of(joint_index: int) -> tuple[int, int]:
    """(board address, slot) of a joint index."""
    return joint_index // codec.JOINTS_PER_BOARD, joint_index % codec.JOINTS_PER_BOARD


class BoardDrivers:
    """Owned joints on their boards. ``transport_for(board) -> transport``; ``emulate`` builds EmulatedBoards."""

    def __init__(self, configs: dict[int, FirmwareConfig], transport_for: Callable[[int], object] | None = None,
                 emulate: bool = False):
        self.joint_indices = sorted(configs)
        self.configs = dict(configs)
        self.boards: dict[int, EmulatedBoard] = {}
        self.links: dict[int, BoardLink] = {}
        addresses = sorted({board_of(j)[0] for j in self.joint_indices})
        for b in addresses:
            if emulate:
                slots = [self.configs.get(b * codec.JOINTS_PER_BOARD + s) for s in range(codec.JOINTS_PER_BOARD)]
                self.boards[b] = EmulatedBoard(b, slots)
                transport = EmulatedTransport(self.boards[b])
            else:
                transport = transport_for(b)
            self.links[b] = BoardLink(transport, b)
        self._q0: Sequence[float] | None = None
        self._home_pending = False
        self._reset_pending = False
        self.homed = False
        self.link_errors = 0
        self.last_error: str | None = None
        self._last = {j: bus.DriverState(j, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0) for j in self.joint_indices}
        self._fault = {j: 0 for j in self.joint_indices}

    @property
    def emulated(self) -> bool:
        return bool(self.boards)

    def home(self, q0: Sequence[float], hall_codes: Sequence[int] | None = None, on_grid: bool = False) -> None:
        """Homing angles [rad] (arm-wide list), sent with the next frame; the boards use their own Hall codes
        and their own rule (the frame's HOME flag carries no ``on_grid``: a board homes at q0)."""
        self._q0 = list(q0)
        self._home_pending = True
        self.homed = True

    def step(self, tick: int, hall_codes, currents_a, setpoints, dynamics):
        """One tick; see LocalDrivers.step. Duties are None for real boards (they drive their motors)."""
        if self.emulated and hall_codes is not None:
            for j in self.joint_indices:
                b, s = board_of(j)
                self.boards[b].sense(s, hall_codes[j], currents_a[j])
        per_board: dict[int, list[JointCommand]] = {b: [JointCommand(), JointCommand()] for b in self.links}
        for j in self.joint_indices:
            b, s = board_of(j)
            flags = F.ACTIVE
            q = qd = qdd = 0.0
            if self._home_pending:
                flags |= F.HOME
                q = self._q0[j]
            elif setpoints is not None:
                flags |= F.SETPOINT
                q, qd, qdd = setpoints[0][j], setpoints[1][j], setpoints[2][j]
            m = g = 0
            if dynamics is not None:
                flags |= F.DYNAMICS
                m = max(-100, min(100, int(round(dynamics[0][j]))))
                g = max(-100, min(100, int(round(dynamics[1][j]))))
            if self._reset_pending:
                flags |= F.RESET_FAULT
            per_board[b][s] = JointCommand(int(flags), q, qd, qdd, m, g)
        home_sent = self._home_pending
        self._home_pending = False
        self._reset_pending = False
        for b, link in self.links.items():
            try:
                answer = link.transfer(tick, tuple(per_board[b]))
            except FrameError as exc:
                self.link_errors += 1
                self.last_error = str(exc)
                if home_sent:
                    self._home_pending = True  # the homing command did not get through: resend
                continue
            for s, st in enumerate(answer.slots):
                j = b * codec.JOINTS_PER_BOARD + s
                if j in self._last:
                    self._last[j] = bus.DriverState(j, st.q_hall_rad, st.qd_filtered_rad_s, st.i_servo_a, st.i_sdfc_a,
                                                    st.i_total_a, st.i_measured_a, st.duty, st.status)
                    self._fault[j] = st.fault
        states = [self._last[j] for j in self.joint_indices]
        duties = None
        if self.emulated:
            duties = []
            for j in self.joint_indices:
                b, s = board_of(j)
                duties.append(self.boards[b].duties[s])
        return duties, states

    def reset_faults(self) -> dict[int, int]:
        """Ask every owned joint to leave its fault state with the next frame; returns the last reported faults."""
        self._reset_pending = True
        return {j: self.fault_of(j) for j in self.joint_indices}

    def fault_of(self, j: int) -> int:
        """The fault code the board last reported for joint j."""
        return self._fault[j]

    def configure(self, joint_index: int, cfg: FirmwareConfig) -> None:
        """Emulated boards only: the codec has no configuration frames for real ones."""
        if not self.emulated:
            raise FrameError("SPI codec v1 carries no configuration frames: gains live on the boards")
        b, s = board_of(joint_index)
        self.boards[b].firmware[s].configure(cfg)
        self.configs[joint_index] = cfg

    def diagnostics(self, joint_index: int) -> tuple[int, int, dict]:
        b, _ = board_of(joint_index)
        link = self.links[b]
        st = self._last[joint_index]
        counters = {"link_errors": link.errors}
        if self.emulated:
            fw = self.boards[b].firmware[board_of(joint_index)[1]]
            counters.update(fw.counters())
            counters["friction_scale"] = f"{fw.friction_scale:.4f}"
            counters["gravity_scale"] = f"{fw.gravity_scale:.4f}"
            counters["board_rx_errors"] = self.boards[b].rx_errors
            return int(fw.status), int(fw.fault), counters
        return int(st.status), self._fault[joint_index], counters
