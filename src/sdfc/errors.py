"""Named exceptions: each says what is wrong and with what (file, field, value)."""


class SdfcError(Exception):
    """Base class of every error the sdfc core raises on purpose."""


class DescriptionError(SdfcError):
    """A description file (URDF, MJCF, YAML) is missing or malformed.

    Attributes: ``file`` (path), ``field`` (dotted name of the offending entry or ``None``),
    ``reason`` (human sentence).
    """

    def __init__(self, file, field, reason):
        self.file = str(file)
        self.field = field
        self.reason = reason
        where = f"{self.file}: {field}" if field else self.file
        super().__init__(f"{where}: {reason}")


class ConfigError(SdfcError):
    """A parameter value is out of range or inconsistent; the message names it and why."""


class TrajectoryError(SdfcError):
    """A trajectory goal is rejected before any motion; the message gives the reason."""


class FrameError(SdfcError):
    """A bus / SPI frame is corrupt, truncated, of the wrong version or replayed."""


class BagError(SdfcError):
    """A bag (rosbag2 directory or storage file) is missing, unreadable or cut short; the message
    names the file and what is wrong with it."""


class FrameCrcError(FrameError):
    """An SPI frame's CRC does not match its bytes (corruption on the wire)."""


class FrameTruncatedError(FrameError):
    """An SPI frame is shorter (or longer) than its version's fixed length."""


class FrameVersionError(FrameError):
    """An SPI frame has the wrong start byte, protocol version or frame kind."""


class FrameSequenceError(FrameError):
    """An SPI frame's sequence number is replayed, out of order, or not the one answered."""


class TransportError(SdfcError):
    """An SPI transport cannot be opened or a transfer failed; the message names the device."""


class FirmwareError(SdfcError):
    """The firmware was used wrongly (e.g. homing with an invalid Hall code); says what and why."""


class PlantError(SdfcError):
    """The simulated plant was driven wrongly (wrong number of duties, NaN duty); says what."""


class ReportError(SdfcError):
    """A report table or plot cannot be made from the given input (empty run log, missing
    stream, event or figure); the message says which."""


class ModelError(SdfcError):
    """A model computation (eq. 7, 8, normalisation) got bad input: a pose of the wrong length,
    a non-finite angle or value; the message names it."""


class BringupError(SdfcError):
    """The ROS graph cannot be started, a process of it died, or a ROS-mode run lost sync with
    it (an executable or params file missing, a node exiting, a bus stream with a gap); the
    message names the process or stream and what happened."""


class WiringError(SdfcError):
    """The shared-memory wiring harness (sdfc.wiring) cannot be created, attached or used: its name
    is in use by a live simulator, a joint is already driven, the layout version differs; the
    message names the harness and what is wrong."""


class WiringTimeout(WiringError):
    """A wiring harness wait ran out: no simulator created the harness, or (lock-step) a joint's
    duty for the tick did not come. ``joints`` lists the joint names missing, ``tick`` the tick."""

    def __init__(self, message: str, joints=(), tick: int = -1):
        super().__init__(message)
        self.joints = list(joints)
        self.tick = tick
