"""Status bits and fault codes of the driver firmware: the one place they are defined.

``Status`` is a bit set reported every tick (``TickOutput.status``, the bus' driver_state
``status`` field, the SPI state frame's ``status`` u16). ``Fault`` is the code of the latched
fault state (duty 0 until an explicit ``JointFirmware.reset()``); 0 means no fault.
"""
from __future__ import annotations

from enum import IntEnum, IntFlag


class Status(IntFlag):
    """Per-tick status bits (fit in 16 bits)."""

    NOT_HOMED = 1 << 0          # home() not called yet: duty 0
    SETPOINT_MISSING = 1 << 1   # no (or a non-finite) setpoint this tick: last one held
    WATCHDOG = 1 << 2           # no fresh setpoint for watchdog_ticks: holding the last Hall position
    DYNAMICS_STALE = 1 << 3     # M_k/G_k older than dynamics_stale_ticks: last ones kept
    HALL_INVALID = 1 << 4       # this tick's Hall code is 0 or 7: no motion counted
    HALL_JUMP = 1 << 5          # this tick's code is an impossible sector jump: no motion counted
    CURRENT_LIMIT = 1 << 6      # I_total clipped to the motor's rated current
    VOLTAGE_LIMIT = 1 << 7      # duty clipped to [-1, 1]
    FINAL_APPROACH = 1 << 8     # final-approach breakaway ramp active
    HOLDING = 1 << 9            # arrived on the target Hall count, holding
    OVERCURRENT_WARN = 1 << 10  # measured current above the limit (counting towards the fault)
    FAULT = 1 << 11             # latched fault state (see Fault), duty 0
    LINK_ERROR = 1 << 12        # (SPI board) the last command frame was rejected
    CALIBRATING = 1 << 13       # after home(): duty 0 while the current-sensor offset is measured


class Fault(IntEnum):
    """Latched fault codes (``TickOutput.fault``)."""

    NONE = 0
    HALL = 1         # too many invalid codes / impossible jumps within the window
    OVERCURRENT = 2  # measured current above overcurrent_limit_a for overcurrent_ticks ticks
