"""sdfc.cpu_latency: the PM QoS request is written as the kernel reads it, held while open, and a
device that cannot be opened is reported, not raised."""
import os
import struct

import pytest

from sdfc import cpu_latency


def test_the_request_writes_a_32_bit_value_and_holds_the_file_until_closed(tmp_path):
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    req = cpu_latency.request(25, device=str(dev))
    assert req.held and req.line == f"CPU idle exit latency <= 25 us held ({dev})"
    assert struct.unpack("=i", dev.read_bytes()) == (25,)
    fd = req._fd
    os.fstat(fd)                        # open while held
    req.close()
    assert not req.held
    with pytest.raises(OSError):
        os.fstat(fd)
    req.close()                         # twice is harmless


def test_a_device_that_cannot_be_opened_is_reported_in_the_line(tmp_path):
    req = cpu_latency.request(0, device=str(tmp_path / "missing"))
    assert not req.held
    assert req.line.startswith("CPU idle latency unchanged (") and "No such file" in req.line


@pytest.mark.parametrize("bad", [True, 1.5, "0", cpu_latency.MAX_US + 1])
def test_bad_values_are_errors_and_minus_one_leaves_the_idle_states(bad):
    with pytest.raises(ValueError, match="CPU latency"):
        cpu_latency.CpuLatencyRequest(bad)
    assert cpu_latency.request(-1) is None
