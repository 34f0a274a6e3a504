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
