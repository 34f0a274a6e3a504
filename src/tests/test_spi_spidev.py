"""spidev transport: ioctl numbers and struct packing (no SPI hardware here), device-absent error."""
import ctypes
import struct

import pytest

from sdfc.errors import TransportError
from sdfc.spi import codec
from sdfc.spi.spidev import (SPI_IOC_WR_BITS_PER_WORD, SPI_IOC_WR_MAX_SPEED_HZ, SPI_IOC_WR_MODE, SpiIocTransfer,
                             SpidevTransport, spi_ioc_message)


def test_ioctl_request_numbers_match_linux_spidev_h():
    # values of the C macros on Linux (asm-generic ioctl encoding)
    assert spi_ioc_message(1) == 0x40206B00
    assert spi_ioc_message(2) == 0x40406B00
    assert SPI_IOC_WR_MODE == 0x40016B01
    assert SPI_IOC_WR_BITS_PER_WORD == 0x40016B03
    assert SPI_IOC_WR_MAX_SPEED_HZ == 0x40046B04


def test_spi_ioc_transfer_layout():
    assert ctypes.sizeof(SpiIocTransfer) == 32
    offsets = {name: getattr(SpiIocTransfer, name).offset for name, _ in SpiIocTransfer._fields_}
    assert offsets == {"tx_buf": 0, "rx_buf": 8, "len": 16, "speed_hz": 20, "delay_usecs": 24,
                       "bits_per_word": 26, "cs_change": 27, "tx_nbits": 28, "rx_nbits": 29,
                       "word_delay_usecs": 30, "pad": 31}
    x = SpiIocTransfer(tx_buf=0x1122334455667788, rx_buf=0x99, len=102, speed_hz=4_000_000, bits_per_word=8)
    assert bytes(x) == struct.pack("<QQIIHBBBBBB", 0x1122334455667788, 0x99, 102, 4_000_000, 0, 8, 0, 0, 0, 0, 0)


class FakeSpi:
    """Records the ioctls; answers a transfer by writing a state frame at the end of rx."""

    def __init__(self, answer: bytes):
        self.answer = answer
        self.calls = []
        self.sent = None

    def open(self, path, flags):
        self.path = path
        return 42

    def ioctl(self, fd, request, arg):
        self.calls.append((fd, request))
        if request == spi_ioc_message(1):
            assert isinstance(arg, SpiIocTransfer)
            self.sent = ctypes.string_at(arg.tx_buf, arg.len)
            self.xfer = (arg.len, arg.speed_hz, arg.bits_per_word)
            ctypes.memmove(arg.rx_buf + arg.len - len(self.answer), self.answer, len(self.answer))
        return 0


def test_exchange_is_one_full_duplex_transfer_with_the_state_at_the_end():
    state = codec.encode_state(codec.StateFrame(0, 5, 9, (codec.JointState(q_hall_rad=0.5), codec.JointState())))
    fake = FakeSpi(state)
    t = SpidevTransport("/dev/spidev0.0", 4_000_000, codec.STATE_LEN, ioctl=fake.ioctl, opener=fake.open)
    assert [r for _, r in fake.calls] == [SPI_IOC_WR_MODE, SPI_IOC_WR_BITS_PER_WORD, SPI_IOC_WR_MAX_SPEED_HZ]
    cmd = codec.encode_command(codec.CommandFrame(0, 5, 9, (codec.JointCommand(), codec.JointCommand())))
    rx = t.exchange(cmd)
    assert rx == state
    n = codec.COMMAND_LEN + 2 + codec.STATE_LEN
    assert fake.xfer == (n, 4_000_000, 8)
    assert fake.sent == cmd + bytes(n - len(cmd))  # MOSI: command, then zeros while the answer comes


def test_absent_device_fails_with_a_clear_message():
    with pytest.raises(TransportError, match="/dev/spidev9.9: no such SPI device.*use backend 'sim' or 'emulated'"):
        SpidevTransport("/dev/spidev9.9", 1_000_000, codec.STATE_LEN)


def test_bad_mode_is_refused():
    with pytest.raises(TransportError, match="SPI mode 4"):
        SpidevTransport("/dev/spidev0.0", 1_000_000, codec.STATE_LEN, mode=4)
