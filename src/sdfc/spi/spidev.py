"""Linux spidev transport: one full-duplex SPI_IOC_MESSAGE transfer per tick.

One chip-select-low transfer carries the command and the board's answer (the FPGA computes
the tick between the two halves, a few microseconds):

    MOSI: command frame (44 B) | turnaround zeros | zeros for the state frame (56 B)
    MISO: ignored              | ignored          | state frame (56 B)

At 4 MHz the 102-byte transfer takes ~0.2 ms. The ioctl arguments follow
``linux/spi/spidev.h``: ``struct spi_ioc_transfer`` (32 bytes: tx_buf u64, rx_buf u64, len u32,
speed_hz u32, delay_usecs u16, bits_per_word u8, cs_change u8, tx_nbits u8, rx_nbits u8,
word_delay_usecs u8, pad u8) and ``SPI_IOC_MESSAGE(n) = _IOW('k', 0, char[32*n])``.
Note the paper's finding (section 5.2): plain Linux spidev at 1 kHz jitters > 10 ms; the
paper used a Xenomai RTDM driver for < 100 us. This transport is the plain-Linux baseline.
"""
from __future__ import annotations

import ctypes
import fcntl
import os

from sdfc.errors import TransportError

SPI_IOC_MAGIC = ord("k")
_IOC_WRITE = 1
_IOC_NRSHIFT, _IOC_TYPESHIFT, _IOC_SIZESHIFT, _IOC_DIRSHIFT = 0, 8, 16, 30


def _iow(nr: int, size: int) -> int:
    return (_IOC_WRITE << _IOC_DIRSHIFT) | (size << _IOC_SIZESHIFT) | (SPI_IOC_MAGIC << _IOC_TYPESHIFT) | (nr << _IOC_NRSHIFT)


class SpiIocTransfer(ctypes.Structure):
    """struct spi_ioc_transfer of linux/spi/spidev.h."""

    _fields_ = [
        ("tx_buf", ctypes.c_uint64),
        ("rx_buf", ctypes.c_uint64),
        ("len", ctypes.c_uint32),
        ("speed_hz", ctypes.c_uint32),
        ("delay_usecs", ctypes.c_uint16),
        ("bits_per_word", ctypes.c_uint8),
        ("cs_change", ctypes.c_uint8),
        ("tx_nbits", ctypes.c_uint8),
        ("rx_nbits", ctypes.c_uint8),
        ("word_delay_usecs", ctypes.c_uint8),
        ("pad", ctypes.c_uint8),
    ]


def spi_ioc_message(n: int) -> int:
    """SPI_IOC_MESSAGE(n): the ioctl request for n transfers."""
    size = n * ctypes.sizeof(SpiIocTransfer)
    return _iow(0, size if size < (1 << 14) else 0)


SPI_IOC_WR_MODE = _iow(1, 1)
SPI_IOC_WR_BITS_PER_WORD = _iow(3, 1)
SPI_IOC_WR_MAX_SPEED_HZ = _iow(4, 4)


class SpidevTransport:
    """``exchange(command) -> state`` over /dev/spidevB.C (full duplex, one transfer per call)."""

    def __init__(self, device: str, speed_hz: int, state_len: int, mode: int = 0, bits_per_word: int = 8,
                 turnaround_bytes: int = 2, ioctl=fcntl.ioctl, opener=os.open):
        self.device = device
        self.speed_hz = int(speed_hz)
        self.bits_per_word = bits_per_word
        self.turnaround_bytes = turnaround_bytes
        self.state_len = state_len
        self._ioctl = ioctl
        if not 0 <= mode <= 3:
            raise TransportError(f"{device}: SPI mode {mode!r} must be 0..3")
        try:
            self.fd = opener(device, os.O_RDWR)
        except FileNotFoundError as exc:
            raise TransportError(f"{device}: no such SPI device (is spidev loaded and the driver chain "
                                 f"connected? on a desktop there is none; use backend 'sim' or 'emulated')") from exc
        except OSError as exc:
            raise TransportError(f"{device}: cannot open ({exc.strerror})") from exc
        try:
            ioctl(self.fd, SPI_IOC_WR_MODE, bytes([mode]))
            ioctl(self.fd, SPI_IOC_WR_BITS_PER_WORD, bytes([bits_per_word]))
            ioctl(self.fd, SPI_IOC_WR_MAX_SPEED_HZ, ctypes.c_uint32(self.speed_hz))
        except OSError as exc:
            os.close(self.fd)
            raise TransportError(f"{device}: SPI set-up failed ({exc.strerror})") from exc

    def transfer_struct(self, tx, rx, length: int) -> SpiIocTransfer:
        """The spi_ioc_transfer of one full-duplex transfer of ``length`` bytes (tx, rx ctypes buffers)."""
        return SpiIocTransfer(tx_buf=ctypes.addressof(tx), rx_buf=ctypes.addressof(rx), len=length,
                              speed_hz=self.speed_hz, delay_usecs=0, bits_per_word=self.bits_per_word,
                              cs_change=0, tx_nbits=0, rx_nbits=0, word_delay_usecs=0, pad=0)

    def exchange(self, command: bytes) -> bytes:
        """Send a command frame, return the state frame clocked in after it."""
        length = len(command) + self.turnaround_bytes + self.state_len
        tx = ctypes.create_string_buffer(bytes(command) + bytes(length - len(command)), length)
        rx = ctypes.create_string_buffer(length)
        xfer = self.transfer_struct(tx, rx, length)
        try:
            self._ioctl(self.fd, spi_ioc_message(1), xfer)
        except OSError as exc:
            raise TransportError(f"{self.device}: SPI transfer of {length} bytes failed ({exc.strerror})") from exc
        return rx.raw[length - self.state_len:]

    def close(self) -> None:
        if getattr(self, "fd", None) is not None:
            os.close(self.fd)
            self.fd = None
