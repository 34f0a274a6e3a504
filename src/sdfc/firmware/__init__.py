"""The driver firmware emulation (the paper's FPGA/DSP driver, Figures 2 and 9), ROS-free.

One :meth:`JointFirmware.tick` is one 1 ms interrupt. Blocks, each its own module:
``hall`` (decoder, edge velocity), ``lpf`` (adaptive LPF, eq. 2), ``current_sign`` (single
current sensor sign: voltage | model), ``pi`` (PI with anti-windup), ``compensator`` (SDFC,
eq. 12), ``protections`` (watchdog, over-current), ``final_approach`` (end-of-move stage),
``status`` (status bits, fault codes), ``config`` (FirmwareConfig and its loader).
"""
from sdfc.firmware.config import FirmwareConfig, load
from sdfc.firmware.joint_firmware import JointFirmware, TickOutput
from sdfc.firmware.status import Fault, Status

__all__ = ["FirmwareConfig", "JointFirmware", "TickOutput", "Fault", "Status", "load"]
