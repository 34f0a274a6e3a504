"""CPU idle-state latency request (Linux PM QoS, ``/dev/cpu_dma_latency``), for the 1 kHz loops.

An idle CPU enters an idle state; waking from it costs that state's exit latency, and in a
virtual machine whose idle vCPU halts, the host has to schedule the vCPU again. On this project's
2-core VM (cpuidle driver haltpoll, ``guest_halt_poll_ns=0``) sim_node alone in real time at
SCHED_FIFO woke p50 70 us / p99 2 150 us late (1 279 late ticks in 20 000) with the machine
otherwise idle; with a request of 0 us held, p50 31 / p99 70 us (1 late tick). On a busy machine
(the whole graph on two cores) the CPUs seldom idle and it measured the same either way.

Writing a 32-bit microsecond value to ``/dev/cpu_dma_latency`` asks the kernel not to use idle
states whose exit latency exceeds it, for as long as the file stays open (cyclictest does the
same). 0 keeps idle CPUs polling: they wake at once and use power (a host CPU each, in a VM)
while the request is held. It needs write access to the device (root, usually); a refusal is
reported, never raised.
"""
from __future__ import annotations

import os
import struct

DEVICE = "/dev/cpu_dma_latency"
MAX_US = 10_000_000


class CpuLatencyRequest:
    """Holds a PM QoS CPU latency request of ``us`` [us] from construction to :meth:`close`;
    ``line`` says what was granted, for a start-up log line."""

    def __init__(self, us: int, device: str = DEVICE):
        if isinstance(us, bool) or not isinstance(us, int) or not 0 <= us <= MAX_US:
            raise ValueError(f"CPU latency {us!r}: must be an integer in 0..{MAX_US} [us]")
        self.us = us
        self.device = device
        self._fd = None
        try:
            fd = os.open(device, os.O_WRONLY)
        except OSError as exc:
            self.line = f"CPU idle latency unchanged ({device}: {exc.strerror or exc})"
            return
        try:
            os.write(fd, struct.pack("=i", us))
        except OSError as exc:
            os.close(fd)
            self.line = f"CPU idle latency unchanged ({device}: {exc.strerror or exc})"
            return
        self._fd = fd
        self.line = f"CPU idle exit latency <= {us} us held ({device})"

    @property
    def held(self) -> bool:
        return self._fd is not None

    def close(self) -> None:
        """Release the request (the kernel drops it when the file closes)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def request(us: int, device: str = DEVICE) -> CpuLatencyRequest | None:
    """A request of ``us`` [us]; None for ``us`` < 0 (leave the OS's idle states)."""
    if isinstance(us, int) and not isinstance(us, bool) and us < 0:
        return None
    return CpuLatencyRequest(us, device)
