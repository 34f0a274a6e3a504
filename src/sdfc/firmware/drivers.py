"""LocalDrivers: the firmware of several joints in one process (the driver node's ``sim`` backend).

Takes the bus' per-tick data for the whole arm (7 joints, sdfc.bus layouts), runs the
firmware of the joints it owns and returns their duties and driver states. ROS-free.
"""
from __future__ import annotations

from typing import Sequence

from sdfc import bus
from sdfc.firmware.config import FirmwareConfig
from sdfc.firmware.kernel import make_firmware


class LocalDrivers:
    """One firmware per owned joint; ``joint_indices`` are positions 0..6 in the bus arrays.

    The firmware is the compiled port when it is available (:func:`sdfc.firmware.kernel.make_firmware`,
    ``$SDFC_FIRMWARE_KERNEL``; bit-identical to JointFirmware), else JointFirmware.
    """

    def __init__(self, configs: dict[int, FirmwareConfig], kernel: str | None = None):
        self.joint_indices = sorted(configs)
        self.firmware = {j: make_firmware(configs[j], kernel) for j in self.joint_indices}
        self.homed = False

    def home(self, q0: Sequence[float], hall_codes: Sequence[int], on_grid: bool = False) -> None:
        """q0 [rad], hall codes: arm-wide lists (index = joint index); ``on_grid``: JointFirmware.home."""
        for j, fw in self.firmware.items():
            fw.home(q0[j], hall_codes[j], on_grid)
        self.homed = True

    def step(self, tick: int, hall_codes, currents_a, setpoints, dynamics, feedforward=None, elapsed_ticks: int = 1,
             missed_hall_codes=None):
        """One tick. ``setpoints`` = (q_d, qd_d, qdd_d) arm-wide lists or None; ``dynamics`` = (M_k, G_k) or None;
        ``feedforward`` = external current feedforward [A] by joint index (a dict or an arm-wide list) or
        None: given, each firmware adds it in place of its SDFC (``JointFirmware.tick(..., i_ff_a=...)``).
        ``missed_hall_codes`` (by joint index, a dict or an arm-wide list of lists) and ``elapsed_ticks``:
        the Hall codes of ticks a late driver missed, and the ticks before them no history covered
        (``JointFirmware.tick``).

        Returns (duties: list, states: list of bus.DriverState) in joint_indices order.
        """
        if dynamics is not None:
            M_k, G_k = dynamics
            for j, fw in self.firmware.items():
                fw.set_dynamics(M_k[j], G_k[j])
        duties, states = [], []
        for j in self.joint_indices:
            fw = self.firmware[j]
            i_ff = None if feedforward is None else feedforward[j]
            missed = () if missed_hall_codes is None else missed_hall_codes[j]
            if setpoints is None:
                o = fw.tick(hall_codes[j], currents_a[j], None, None, None, i_ff_a=i_ff, elapsed_ticks=elapsed_ticks,
                            missed_hall_codes=missed)
            else:
                o = fw.tick(hall_codes[j], currents_a[j], setpoints[0][j], setpoints[1][j], setpoints[2][j],
                            i_ff_a=i_ff, elapsed_ticks=elapsed_ticks, missed_hall_codes=missed)
            duties.append(o.duty)
            states.append(bus.DriverState(j, o.q_hall_rad, o.qd_filtered_rad_s, o.i_servo_a, o.i_sdfc_a,
                                          o.i_total_a, o.i_measured_a, o.duty, int(o.status)))
        return duties, states

    def reset_faults(self) -> dict[int, int]:
        """Reset every owned joint; returns the fault codes they had."""
        had = {j: int(fw.fault) for j, fw in self.firmware.items()}
        for fw in self.firmware.values():
            fw.reset()
        return had

    def configure(self, joint_index: int, cfg: FirmwareConfig) -> None:
        self.firmware[joint_index].configure(cfg)

    def diagnostics(self, joint_index: int) -> tuple[int, int, dict]:
        """(status bits, fault, counters) of one joint; with the friction and gravity scales lambda,
        mu the firmware uses (1 unless the in-service adaptation learned others or they were given)."""
        fw = self.firmware[joint_index]
        return int(fw.status), int(fw.fault), {**fw.counters(), "friction_scale": f"{fw.friction_scale:.4f}",
                                               "gravity_scale": f"{fw.gravity_scale:.4f}"}
