"""The simulated wiring harness: the motors' wires between the simulated arm and the driver nodes.

ROS-free. One harness per graph, in POSIX shared memory, with one POSIX named semaphore per joint
to wake the drivers and one to wake the simulator. The sim side creates it
(:meth:`HarnessSim.create`), each driver node attaches for one joint or several
(:meth:`HarnessDriver.attach`). It carries exactly what a real board reads and drives per 1 ms
tick: the 3-bit Hall code and one current reading per motor (sim -> driver), and one PWM duty
per motor (driver -> sim). Nothing above the sim and driver nodes uses it (docs/STYLE.md).

Names: the harness ``name`` (default :func:`default_name`: ``sdfc_wiring_<ROS_DOMAIN_ID>``, so
test processes with distinct domains do not collide) gives the objects ``/<name>`` (shared
memory, ``/dev/shm/<name>`` on Linux), ``/<name>.w<j>`` (wake of joint j) and ``/<name>.done``
(answers), ``/dev/shm/sem.<name>.*`` on Linux. They are created with POSIX calls (the
``posix_ipc`` package), not ``multiprocessing.shared_memory``: an attaching process never
registers anything with multiprocessing's resource tracker, so a driver's exit cannot unlink the
sim's segment (the pitfall of ENVIRONMENT.md). The creator unlinks everything on
:meth:`HarnessSim.close` (also at interpreter exit); a segment left by a creator that was killed
is found stale (its pid is gone) and replaced by the next :meth:`HarnessSim.create` of that name,
or removed by :func:`unlink`. (SIGTERM without a handler also skips clean-up: nodes close the
harness on shutdown.)

Frame layout (version 1): native byte order (little-endian on x86-64; same host only), every
field naturally aligned, size 128 + 128 n bytes (1024 for n = 7 joints)::

  header, 128 B, written by the sim only
     0 u32 magic            0x57464453 (b"SDFW")
     4 u16 layout_version   1
     6 u16 n_joints         1..7
     8 u64 sim_seq          seqlock over the whole sim block (header 16..127, sim records); odd = writing
    16 u64 epoch            0 until the first publish, then >= 1; +1 on every sim reset
    24 u64 tick             tick k of the frames in the block [ticks of 1 ms]
    32 u32 mode             0 lock-step, 1 real time
    36 u32 state            0 initialising, 1 running, 2 closed
    40 u32 sim_pid
    44 u32 hold_ticks       N: a late duty is held at most N ticks, then 0 (real time)
    48 u64 sim_heartbeat_ns CLOCK_MONOTONIC [ns] of the last publish, written last before the seqlock ends
                             (a driver's release latency is measured from it)
    56 u64 deadline_ns      CLOCK_MONOTONIC [ns] at which the sim takes the duties answering tick k
                             (real time; 0 in lock-step)
    64 u64 driver_timeout_ns T [ns]: a driver whose heartbeat is older -> its joints safe
    72 u64 instance         random id of this creation (a replaced harness has another)
    80 u64 release_ns       CLOCK_MONOTONIC [ns] at which the drivers act on tick k's frames: the tick's
                             start on their 1 kHz clock (real time; 0 in lock-step). Before the
                             publication when the sim publishes ahead (``duty_window``, below)
    88 ..127                reserved, 0
  sim record of joint j, 64 B at 128 + 64 j, written by the sim under sim_seq
    +0 u64 frame_tick       tick of this joint's frame (= header tick)
    +8 f64 current_a        current-sensor reading [A]
   +16 i32 hall_code        3-bit Hall code 0..7 as the sensors give it (0, 7 invalid: passed as is)
   +20 u32 safe             1: the power stage holds this joint at duty 0 for a timing fault
   +24 f64 applied_duty     PWM duty [-1, 1] the sim applied in the step into this tick
   +32 u32 late_ticks       timing-fault counters (never sensor faults), wrap at 2**32; see
   +36 u32 missing_ticks    :data:`COUNTERS` for what each counts
   +40 u32 lost_ticks
   +44 u32 driver_losses
   +48 u32 stale_duties
   +52 u32 bad_duties
   +56 u32 lockstep_timeouts
   +60 u32 hall_history     the Hall codes of the last HALL_HISTORY_TICKS (9) ticks, 3 bits each, this
                            tick's in bits 0-2, tick k-1's in 3-5, ...; bits 28-31: how many are
                            known (a reset or a gap in ticks starts over): what an FPGA's edge logic
                            sees every tick; a late driver decodes the ticks it missed from it
  driver record of joint j, 64 B at 128 + 64 (n + j), written by the driver owning joint j
    +0 u64 duty_seq         seqlock over duty_tick, duty_epoch, duty; odd = writing
    +8 u64 duty_tick        tick of the frame this duty answers
   +16 u64 duty_epoch       epoch of that frame (0 = none)
   +24 f64 duty             PWM duty [-1, 1]; sign = direction, 0 = windings shorted (safe state)
   +32 u64 heartbeat_ns     CLOCK_MONOTONIC [ns]: every answer and every idle wait slice (<= T/4)
   +40 u32 driver_pid       0 = no driver attached
   +44 u32 wake_index       the semaphore the sim posts for this joint (lowest joint of its driver)
   +48 u32 answers          counters, wrap at 2**32
   +52 u32 frames_skipped   ticks the driver never saw (real time, driver too slow)
   +56 u32 attaches
   +60 u32 torn_retries     seqlock retries the driver needed

No torn frames: each block has one writer and a sequence counter (seqlock). The writer makes the
counter odd, writes the fields, makes it even again; a reader reads the counter, the fields and
the counter, and keeps the fields only if both reads are the same even number (else a driver
retries, up to :data:`SEQLOCK_RETRIES` times, counting ``torn_retries``; the sim keeps the duty it
had and reads the record again at its next look). Every field is written and
read through a native-format ``memoryview`` cast, one aligned 8- (or 4-) byte store or load per
field, which is single-copy atomic on x86-64 and on ARM64. Memory ordering, CPython on x86-64:
each store or load is its own C call made by the interpreter, so the compiler cannot reorder them
across each other, and x86-64 (TSO) keeps stores in order with stores and loads in order with
loads, which is all a seqlock needs: the program order is the order other cores see. Elsewhere
(ARM64, POWER: weakly ordered) the writer needs a release fence after making the counter odd and
before making it even, and the reader an acquire fence after the first counter read and before
the second; CPython exposes no fences, so that needs a small C extension (C11
``atomic_thread_fence``). Lock-step is correct on any CPU as it is: a duty or frame is only read
after the semaphore post that follows its write, and ``sem_post`` / ``sem_wait`` synchronise
memory (POSIX 4.12). A driver killed in mid-write leaves its counter odd: the next driver to
attach that joint invalidates the record (epoch 0) and makes it even.

Lock-step (``mode="lockstep"``), per tick k: the sim writes the frames of tick k
(:meth:`HarnessSim.publish`) and posts each attached driver's wake semaphore; each driver reads
its joints' frames (:meth:`HarnessDriver.wait_frame`), computes, writes its duties stamped
(epoch, k) and posts ``done`` (:meth:`HarnessDriver.answer`); the sim waits until every expected
joint's duty of (epoch, k) is there (:meth:`HarnessSim.wait_duties`), else raises
:class:`~sdfc.errors.WiringTimeout` naming the missing joints, and steps. Semaphore posts are only
hints; what counts are the stamps, so extra or lost posts cost a wake-up, never a wrong duty.

Real time (``mode="realtime"``): the sim runs an absolute-deadline 1 kHz loop (:class:`TickClock`).
At each deadline it takes each joint's newest duty (:meth:`HarnessSim.take_duties`) for the tick it
published before, steps, publishes the next tick and wakes the drivers; it never waits for them.
Tick k starts, on the drivers' clock, at ``release_ns`` R_k; the sim takes its duties a duty window
w later (``deadline_ns`` = R_k + w, w <= 1 ms) and publishes tick k+1's frames before R_{k+1}. A
driver sleeps until R_k (``clock_nanosleep``, absolute) before it acts on the frames, and after its
answer sleeps to R_k + 1 ms (its next tick) instead of waiting for the sim's wake-up: each driver
ticks on its own 1 kHz clock, as the paper's FPGA boards do (section 5.3), reading the sensor values
of that instant, and its lateness is its own wake-up from R_k, not the sim's step. With w = 1 ms,
R_k is the sim's own wake-up: the drivers act on publication (the frames are never early). When the
sim publishes late (after R_k), a driver waits for its post and acts on publication.
The safe behaviour, per joint (counted in the sim record, timing faults only):

* duty stamped with the previous tick: applied;
* newest duty of this epoch 1..N ticks old (``hold_ticks`` N, default 10): held, ``late_ticks``;
* none within N ticks: duty 0 (shorted windings, the safe state), ``missing_ticks``, ``safe``;
* no driver (never attached, detached) or its heartbeat older than T (``driver_timeout_ms``,
  default 20 ms): duty 0, ``lost_ticks`` and one ``driver_losses`` per loss, ``safe``.

So a driver that dies brings its joints to duty 0 at the latest N + 1 ticks after the last tick
it answered or T after its last heartbeat, whichever comes first (11 ms with the defaults), and
the sim reports it lost within T. A joint leaves the safe state with its next fresh duty. The sim
re-reads which drivers are live (and so whom to wake) every :data:`WAKE_REFRESH_TICKS` ticks.

Epochs: :meth:`HarnessSim.reset_epoch` (a sim reset) increments the epoch; duties stamped with
another epoch are ignored and counted (``stale_duties``); a driver reads the epoch from each
frame (``Frame.new_epoch`` tells it to re-home), so one that re-attaches follows the current one.
A driver may attach before the sim exists (it retries until ``timeout_s``), may be restarted
(a dead driver's joints are claimed again), and follows a sim that is restarted (on an idle wait
slice it sees the harness closed or its creator gone and re-attaches by name).

Wake-ups, measured on this machine kind (2 cores, Python 3.12, SCHED_OTHER, load ~2 from other
engineers' tests), 1 sim + 7 driver processes, shared-memory frames, ~5 us of work per driver,
lock-step round trip per tick (5000 ticks): posix_ipc named semaphores p50 79-84 us, p99 129-144
us (10 760 ticks/s); eventfd p50 70-79 us (12 640-13 920 ticks/s); pipes p50 78 us (12 240-12 530
ticks/s); iceoryx2 0.10 events p50 125 us, p99 175 us (7 740-7 800 ticks/s). With SCHED_FIFO 50:
posix_ipc 13 130, eventfd 14 770, pipes 13 350, iceoryx2 8 860 ticks/s. posix_ipc is chosen:
eventfd and anonymous pipes are a little faster but can only reach processes that inherit or are
sent the descriptors (a handshake server in the sim) while driver nodes start on their own
(``ros2 run``) and restart; named semaphores are opened by name, wait with a timeout
(``sem_timedwait``), release the GIL while waiting and leave one small file each; iceoryx2 was the
slowest here, brings flatbuffers along, coalesces notifications of one id, and left its segments
in /dev/shm when its processes were killed.

This module, same machine, 1 sim + 7 per-joint driver processes doing ~5 us of work each (1-minute
load average in brackets: other engineers' tests ran beside it). Lock-step: 4 700-5 600 ticks/s
SCHED_OTHER, 6 900-7 100 with SCHED_FIFO 50 (load 1.5-2.6); 1 300-2 500 and 3 300-3 600 (load 4-9).
Real time, 20 s: the sim's wake-up lateness with SCHED_FIFO p50 41-58 us, p99 121-248 us, max
0.5-3.7 ms, 8-165 of 140 000 duties late, none missing (load 2-10); SCHED_OTHER p50 104 us, p99
280 us, max 2.1 ms, 545 late (load 2-3, 50 us default timer slack), and with 1 ns slack p50 35-49
us but p99 1-8.5 ms, max 25-108 ms (load 5-10). The last of the 7 drivers woke p50 340-490 us,
p99 640-870 us after the deadline (FIFO, or OTHER at load 2-3): the 7 wake-ups run in turn on 2
cores. The cost is in the wake-ups and context switches (each sleep/wake costs ~30-60 us of CPU
on this VM) and the interpreter, not in copying the frames.

Real-time helpers for the sim and driver nodes' 1 kHz loops: :class:`TickClock` (absolute
deadlines on CLOCK_MONOTONIC, ``clock_nanosleep(TIMER_ABSTIME)``), :func:`try_realtime`
(SCHED_FIFO if granted, 1 ns timer slack, one line saying what was), :func:`freeze_gc` /
:func:`gc_paused`, and
:class:`LatenessStats` (fixed histogram: p50/p99/max [us], late and missed counts, O(1) per tick).

The hot path (publish, take_duties, wait_duties, wait_frame, answer) allocates only what CPython
must (the ints and floats it reads), reuses its lists, and never logs. Objects are not
thread-safe: use each from one thread.
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
import ctypes.util
import gc
import math
import mmap
import os
import re
import time
import weakref
from typing import Iterable, Sequence

import posix_ipc

from sdfc.description import JOINTS
from sdfc.errors import ConfigError, WiringError, WiringTimeout
from sdfc.process_guard import pid_alive

# --- layout ---------------------------------------------------------------------------------------
MAGIC = 0x57464453            # b"SDFW" little-endian
LAYOUT_VERSION = 3   # 2: the sim record's Hall history; 3: the header's release_ns
TICK_NS = 1_000_000  # the drivers' tick [ns]: their next tick starts this long after the last one's release
MAX_JOINTS = len(JOINTS)      # 7
HEADER_BYTES = 128
RECORD_BYTES = 64

MODES = ("lockstep", "realtime")
LOCKSTEP, REALTIME = 0, 1
INITIALISING, RUNNING, CLOSED = 0, 1, 2

# header offsets [bytes]
H_MAGIC, H_VERSION, H_NJOINTS, H_SEQ, H_EPOCH, H_TICK = 0, 4, 6, 8, 16, 24
H_MODE, H_STATE, H_SIM_PID, H_HOLD_TICKS = 32, 36, 40, 44
H_SIM_HEARTBEAT, H_DEADLINE, H_DRIVER_TIMEOUT, H_INSTANCE, H_RELEASE = 48, 56, 64, 72, 80
# sim record offsets [bytes] (relative)
S_FRAME_TICK, S_CURRENT, S_HALL, S_SAFE, S_APPLIED = 0, 8, 16, 20, 24
S_COUNTERS = 32               # 7 u32 counters, in COUNTERS order
S_HALL_HIST = 60
HALL_HISTORY_TICKS = 9        # Hall codes kept per joint (this tick and the 8 before), 27 bits + a 4-bit count
_HIST_MASK = (1 << 3 * HALL_HISTORY_TICKS) - 1
# driver record offsets [bytes] (relative)
D_SEQ, D_TICK, D_EPOCH, D_DUTY, D_HEARTBEAT = 0, 8, 16, 24, 32
D_PID, D_WAKE, D_ANSWERS, D_SKIPPED, D_ATTACHES, D_TORN = 40, 44, 48, 52, 56, 60

COUNTERS = (
    "late_ticks",          # ticks run on a held duty 1..N ticks old (real time)
    "missing_ticks",       # ticks at duty 0: no duty of this epoch within N ticks (real time)
    "lost_ticks",          # ticks at duty 0: no driver attached or its heartbeat older than T
    "driver_losses",       # transitions into "lost"
    "stale_duties",        # duties stamped with another epoch, ignored
    "bad_duties",          # duties outside [-1, 1] or not finite, ignored
    "lockstep_timeouts",   # wait_duties timeouts this joint was missing from
)
LATE, MISSING, LOST, LOSSES, STALE, BAD, LS_TIMEOUTS = range(len(COUNTERS))

DEFAULT_HOLD_TICKS = 10          # N
DEFAULT_DRIVER_TIMEOUT_MS = 20   # T
SEQLOCK_RETRIES = 100
WAKE_REFRESH_TICKS = 8           # publish re-reads which drivers are live every this many ticks
_SIM_SLICE_S = 0.01              # wait_duties re-wakes pending drivers after this long without answers
_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,62}")
_U32 = 0xFFFFFFFF


def layout_size(n_joints: int) -> int:
    """Bytes of a harness of ``n_joints`` joints."""
    return HEADER_BYTES + 2 * RECORD_BYTES * n_joints


def sim_record(j: int) -> int:
    """Byte offset of joint j's sim record (frame, applied duty, timing counters)."""
    return HEADER_BYTES + RECORD_BYTES * j


def driver_record(j: int, n_joints: int) -> int:
    """Byte offset of joint j's driver record (duty, heartbeat, pid)."""
    return HEADER_BYTES + RECORD_BYTES * (n_joints + j)


def default_name() -> str:
    """``sdfc_wiring_<ROS_DOMAIN_ID>`` (0 when unset): one harness per ROS graph."""
    dom = os.environ.get("ROS_DOMAIN_ID", "").strip() or "0"
    if not dom.isdigit():
        raise ConfigError(f"ROS_DOMAIN_ID {dom!r} is not a number: give the wiring harness a name")
    return f"sdfc_wiring_{int(dom)}"


def _check_name(name: str | None) -> str:
    name = default_name() if name is None else name
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise ConfigError(f"wiring harness name {name!r}: 1-63 characters of A-Z a-z 0-9 _ - "
                          "(no '/'), not starting with '-'")
    return name


def _check_n_joints(n) -> int:
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_JOINTS:
        raise ConfigError(f"n_joints {n!r}: must be an integer in 1..{MAX_JOINTS}")
    return n


def joint_index(joint, n_joints: int = MAX_JOINTS) -> int:
    """Index 0..n-1 of a joint given as index or name (``"J1"`` is 0)."""
    if isinstance(joint, str):
        if joint not in JOINTS[:n_joints]:
            raise ConfigError(f"joint {joint!r} is not one of {', '.join(JOINTS[:n_joints])}")
        return JOINTS.index(joint)
    if isinstance(joint, bool) or not isinstance(joint, int) or not 0 <= joint < n_joints:
        raise ConfigError(f"joint {joint!r} is not an index in 0..{n_joints - 1} or a name "
                          f"{JOINTS[0]}..{JOINTS[n_joints - 1]}")
    return joint


def _joint_list(joints, n_joints: int, what: str) -> list[int]:
    if isinstance(joints, (str, int)):
        joints = [joints]
    try:
        idx = [joint_index(j, n_joints) for j in joints]
    except TypeError:
        raise ConfigError(f"{what} {joints!r}: expected joint names or indices") from None
    if not idx:
        raise ConfigError(f"{what}: no joint given")
    if len(set(idx)) != len(idx):
        raise ConfigError(f"{what} {list(joints)!r} lists a joint twice")
    return idx


def _check_policy(hold_ticks, driver_timeout_ms) -> None:
    if isinstance(hold_ticks, bool) or not isinstance(hold_ticks, int) or not 0 <= hold_ticks <= 10_000:
        raise ConfigError(f"hold_ticks {hold_ticks!r}: must be an integer in 0..10000 [ticks]")
    if isinstance(driver_timeout_ms, bool) or not isinstance(driver_timeout_ms, (int, float)) or \
            not 1 <= driver_timeout_ms <= 60_000:
        raise ConfigError(f"driver_timeout_ms {driver_timeout_ms!r}: must be a number in 1..60000 [ms]")


def _check_mode(mode) -> int:
    if mode not in MODES:
        raise ConfigError(f"mode {mode!r}: must be one of {', '.join(MODES)}")
    return MODES.index(mode)


def _check_timeout(timeout_s, what="timeout_s"):
    if timeout_s is not None and (isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float))
                                  or not timeout_s >= 0):
        raise ConfigError(f"{what} {timeout_s!r}: must be a number of seconds >= 0, or None")


def _shm_path(name):
    return "/" + name


def _sem_paths(name, n=MAX_JOINTS):
    return [f"/{name}.w{j}" for j in range(n)] + [f"/{name}.done"]


def unlink(name: str | None = None) -> bool:
    """Remove harness ``name``'s shared memory and semaphores if present (after a killed sim;
    never while a sim uses it). True if anything was removed."""
    name = _check_name(name)
    removed = False
    for path in _sem_paths(name):
        with contextlib.suppress(posix_ipc.ExistentialError):
            posix_ipc.unlink_semaphore(path)
            removed = True
    with contextlib.suppress(posix_ipc.ExistentialError):
        posix_ipc.unlink_shared_memory(_shm_path(name))
        removed = True
    return removed


class _Mapping:
    """One mapping of a harness segment with its native-format views (u64, f64, u32, i32, u16)."""

    def __init__(self, shm: posix_ipc.SharedMemory):
        self.mm = mmap.mmap(shm.fd, shm.size)
        shm.close_fd()
        self.mv = memoryview(self.mm)
        self.q = self.mv.cast("Q")
        self.d = self.mv.cast("d")
        self.u = self.mv.cast("I")
        self.i = self.mv.cast("i")
        self.h = self.mv.cast("H")

    def close(self):
        for v in (self.q, self.d, self.u, self.i, self.h, self.mv):
            v.release()
        self.mm.close()


def _open_existing(name: str) -> _Mapping | None:
    """The mapping of harness ``name``, None if it does not exist (or is being created: size 0)."""
    try:
        shm = posix_ipc.SharedMemory(_shm_path(name))
    except posix_ipc.ExistentialError:
        return None
    if shm.size == 0:
        shm.close_fd()
        return None
    if shm.size < HEADER_BYTES or shm.size % 8:
        shm.close_fd()
        raise WiringError(f"wiring harness {name!r}: /dev/shm segment of {shm.size} bytes is not a harness")
    return _Mapping(shm)


def _header_of(m: _Mapping) -> dict:
    return dict(magic=m.u[H_MAGIC // 4], layout_version=m.h[H_VERSION // 2], n_joints=m.h[H_NJOINTS // 2],
                seq=m.q[H_SEQ // 8], epoch=m.q[H_EPOCH // 8], tick=m.q[H_TICK // 8],
                mode=m.u[H_MODE // 4], state=m.u[H_STATE // 4], sim_pid=m.u[H_SIM_PID // 4],
                hold_ticks=m.u[H_HOLD_TICKS // 4], sim_heartbeat_ns=m.q[H_SIM_HEARTBEAT // 8],
                deadline_ns=m.q[H_DEADLINE // 8], driver_timeout_ns=m.q[H_DRIVER_TIMEOUT // 8],
                instance=m.q[H_INSTANCE // 8], release_ns=m.q[H_RELEASE // 8])


def _check_layout(name: str, m: _Mapping) -> dict:
    hdr = _header_of(m)
    if hdr["magic"] != MAGIC:
        raise WiringError(f"wiring harness {name!r}: bad magic 0x{hdr['magic']:08x} (not a harness)")
    if hdr["layout_version"] != LAYOUT_VERSION:
        raise WiringError(f"wiring harness {name!r}: layout version {hdr['layout_version']}, this code "
                          f"speaks {LAYOUT_VERSION} (sim and drivers from different builds)")
    n = hdr["n_joints"]
    if not 1 <= n <= MAX_JOINTS or len(m.mm) < layout_size(n):
        raise WiringError(f"wiring harness {name!r}: n_joints {n} does not fit its {len(m.mm)} bytes")
    return hdr


def inspect(name: str | None = None) -> dict | None:
    """A snapshot of harness ``name`` (header and per-joint records as dicts), None if absent.
    For tools and tests; not the hot path, no seqlock (fields may be of different ticks)."""
    name = _check_name(name)
    m = _open_existing(name)
    if m is None:
        return None
    try:
        hdr = _check_layout(name, m) if m.u[H_MAGIC // 4] == MAGIC else _header_of(m)
        n = hdr["n_joints"] if hdr["magic"] == MAGIC else 0
        joints = []
        for j in range(n):
            s, r = sim_record(j), driver_record(j, n)
            joints.append(dict(
                joint=JOINTS[j], frame_tick=m.q[(s + S_FRAME_TICK) // 8], current_a=m.d[(s + S_CURRENT) // 8],
                hall_code=m.i[(s + S_HALL) // 4], safe=bool(m.u[(s + S_SAFE) // 4]),
                applied_duty=m.d[(s + S_APPLIED) // 8],
                **{c: m.u[(s + S_COUNTERS) // 4 + k] for k, c in enumerate(COUNTERS)},
                duty_seq=m.q[(r + D_SEQ) // 8], duty_tick=m.q[(r + D_TICK) // 8], duty_epoch=m.q[(r + D_EPOCH) // 8],
                duty=m.d[(r + D_DUTY) // 8], heartbeat_ns=m.q[(r + D_HEARTBEAT) // 8],
                driver_pid=m.u[(r + D_PID) // 4], wake_index=m.u[(r + D_WAKE) // 4],
                answers=m.u[(r + D_ANSWERS) // 4], frames_skipped=m.u[(r + D_SKIPPED) // 4],
                attaches=m.u[(r + D_ATTACHES) // 4], torn_retries=m.u[(r + D_TORN) // 4]))
        hdr["joints"] = joints
        return hdr
    finally:
        m.close()


def _drain(sem) -> None:
    while sem.value > 0:
        try:
            sem.acquire(0)
        except posix_ipc.BusyError:
            return


# --- sim side ---------------------------------------------------------------------------------------
_LIVE_SIMS: "weakref.WeakSet[HarnessSim]" = weakref.WeakSet()


@atexit.register
def _close_live_sims():
    for sim in list(_LIVE_SIMS):
        if sim._pid == os.getpid():
            sim.close()


class HarnessSim:
    """The simulated arm's end of the harness (its creator and only writer of frames).

    Lock-step tick::

        sim.publish(k, hall_codes, currents_a)      # frames of tick k, drivers woken
        duties = sim.wait_duties(timeout_s=1.0)     # every expected joint's duty of (epoch, k)
        plant.step(duties)

    Real-time tick (at each deadline of a :class:`TickClock`)::

        duties = sim.take_duties()                  # newest duties for the tick published before
        plant.step(duties)
        sim.publish(plant.tick, hall_codes, currents_a, deadline_ns=clock.tick_deadline_ns)

    The list returned by wait_duties / take_duties is reused: it is valid until the next call.
    """

    def __init__(self, name, m, sems, n, mode, hold_ticks, timeout_ns, expected):
        self.name = name
        self.n_joints = n
        self._m = m
        self._sems = sems[:n]
        self._done = sems[-1]
        self._all_sems = sems
        self._pid = os.getpid()
        self._mode = mode
        self.hold_ticks = hold_ticks
        self._timeout_ns = timeout_ns
        self._epoch = 1
        self._tick = -1               # last published tick (-1: none yet)
        self._duties = [0.0] * n      # returned duties (reused)
        self._applied = [0.0] * n     # written into the next frame
        self._safe = [1] * n
        self._new_tick = [-1] * n     # newest valid duty of this epoch: tick, value
        self._new_duty = [0.0] * n
        self._last_seq = [-1] * n
        self._lost = [True] * n
        self._counts = [[0] * len(COUNTERS) for _ in range(n)]
        self._counts_dirty = True
        self._set_expected(expected)
        self.closed = False
        # element indices into the views
        self._s_tick = [(sim_record(j) + S_FRAME_TICK) // 8 for j in range(n)]
        self._s_cur = [(sim_record(j) + S_CURRENT) // 8 for j in range(n)]
        self._s_hall = [(sim_record(j) + S_HALL) // 4 for j in range(n)]
        self._s_safe = [(sim_record(j) + S_SAFE) // 4 for j in range(n)]
        self._s_applied = [(sim_record(j) + S_APPLIED) // 8 for j in range(n)]
        self._s_counts = [(sim_record(j) + S_COUNTERS) // 4 for j in range(n)]
        self._s_hist = [(sim_record(j) + S_HALL_HIST) // 4 for j in range(n)]
        self._hist = [0] * n
        self._hist_tick = -1
        self._hist_known = 0
        self._d_seq = [(driver_record(j, n) + D_SEQ) // 8 for j in range(n)]
        self._d_tick = [(driver_record(j, n) + D_TICK) // 8 for j in range(n)]
        self._d_epoch = [(driver_record(j, n) + D_EPOCH) // 8 for j in range(n)]
        self._d_duty = [(driver_record(j, n) + D_DUTY) // 8 for j in range(n)]
        self._d_hb = [(driver_record(j, n) + D_HEARTBEAT) // 8 for j in range(n)]
        self._d_pid = [(driver_record(j, n) + D_PID) // 4 for j in range(n)]
        self._d_wake = [(driver_record(j, n) + D_WAKE) // 4 for j in range(n)]
        self._s_rec = [(self._s_tick[j], self._s_cur[j], self._s_hall[j], self._s_safe[j], self._s_applied[j])
                       for j in range(n)]
        self._wake_sems = []
        self._wake_refresh = 0
        _LIVE_SIMS.add(self)

    # -- creation / teardown
    @classmethod
    def create(cls, name: str | None = None, *, n_joints: int = MAX_JOINTS, mode: str = "lockstep",
               hold_ticks: int = DEFAULT_HOLD_TICKS, driver_timeout_ms: float = DEFAULT_DRIVER_TIMEOUT_MS,
               expected: Iterable | None = None) -> "HarnessSim":
        """Create harness ``name`` (default :func:`default_name`) for ``n_joints`` joints.

        ``mode``: ``"lockstep"`` or ``"realtime"``; ``hold_ticks`` N and ``driver_timeout_ms`` T: the
        real-time safe behaviour (module docstring); ``expected``: the joints (names or indices)
        :meth:`wait_duties` waits for, default all. A harness of that name left by a dead creator is
        replaced; one whose creator is alive raises :class:`~sdfc.errors.WiringError`.
        """
        name = _check_name(name)
        n = _check_n_joints(n_joints)
        mode_i = _check_mode(mode)
        _check_policy(hold_ticks, driver_timeout_ms)
        expected = list(range(n)) if expected is None else _joint_list(expected, n, "expected")
        size = layout_size(n)
        path = _shm_path(name)
        try:
            shm = posix_ipc.SharedMemory(path, posix_ipc.O_CREX, mode=0o600, size=size)
        except posix_ipc.ExistentialError:
            old = _open_existing(name)
            if old is not None:
                try:
                    pid, state, magic = old.u[H_SIM_PID // 4], old.u[H_STATE // 4], old.u[H_MAGIC // 4]
                finally:
                    old.close()
                if pid == os.getpid():
                    in_use = any(s.name == name and not s.closed for s in _LIVE_SIMS)
                else:
                    in_use = pid_alive(pid)
                if magic == MAGIC and state != CLOSED and in_use:
                    raise WiringError(f"wiring harness {name!r} is in use by the simulator with pid {pid}") from None
            unlink(name)                       # stale: its creator is gone
            shm = posix_ipc.SharedMemory(path, posix_ipc.O_CREX, mode=0o600, size=size)
        m = _Mapping(shm)
        sems = []
        try:
            for p in _sem_paths(name, n):
                try:
                    sems.append(posix_ipc.Semaphore(p, posix_ipc.O_CREX, mode=0o600, initial_value=0))
                except posix_ipc.ExistentialError:     # left by a dead creator
                    posix_ipc.unlink_semaphore(p)
                    sems.append(posix_ipc.Semaphore(p, posix_ipc.O_CREX, mode=0o600, initial_value=0))
            u, q = m.u, m.q
            u[H_SIM_PID // 4] = os.getpid()
            u[H_MAGIC // 4] = MAGIC
            m.h[H_VERSION // 2] = LAYOUT_VERSION
            m.h[H_NJOINTS // 2] = n
            q[H_EPOCH // 8] = 0                 # no frame yet
            u[H_MODE // 4] = mode_i
            u[H_HOLD_TICKS // 4] = hold_ticks
            timeout_ns = int(driver_timeout_ms * 1_000_000)
            q[H_DRIVER_TIMEOUT // 8] = timeout_ns
            q[H_INSTANCE // 8] = int.from_bytes(os.urandom(8), "little")
            q[H_SIM_HEARTBEAT // 8] = time.monotonic_ns()
            for j in range(n):
                u[(sim_record(j) + S_SAFE) // 4] = 1
            u[H_STATE // 4] = RUNNING
        except BaseException:
            m.close()
            for s in sems:
                s.close()
            unlink(name)
            raise
        return cls(name, m, sems, n, mode_i, hold_ticks, timeout_ns, expected)

    def close(self) -> None:
        """Mark the harness closed, wake every driver (they see it and wait for a new sim), unlink
        the shared memory and the semaphores. Idempotent."""
        if self.closed:
            return
        self.closed = True
        _LIVE_SIMS.discard(self)
        if os.getpid() != self._pid:          # a forked child: the parent owns it
            return
        m = self._m
        q = m.q
        s = q[H_SEQ // 8]
        q[H_SEQ // 8] = s + 1 | 1
        m.u[H_STATE // 4] = CLOSED
        q[H_SEQ // 8] = (s + 1 | 1) + 1
        for sem in self._sems:
            with contextlib.suppress(posix_ipc.Error):
                sem.release()
        for sem in self._all_sems:
            with contextlib.suppress(posix_ipc.Error):
                sem.close()
        m.close()
        for p in _sem_paths(self.name, self.n_joints):
            with contextlib.suppress(posix_ipc.ExistentialError):
                posix_ipc.unlink_semaphore(p)
        with contextlib.suppress(posix_ipc.ExistentialError):
            posix_ipc.unlink_shared_memory(_shm_path(self.name))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- configuration
    def _set_expected(self, joints):
        self.expected = list(joints)
        mask = 0
        for j in self.expected:
            mask |= 1 << j
        self._expected_mask = mask

    def set_expected(self, joints: Iterable) -> None:
        """The joints (names or indices) :meth:`wait_duties` waits for."""
        self._set_expected(_joint_list(joints, self.n_joints, "expected"))

    @property
    def mode(self) -> str:
        return MODES[self._mode]

    def set_mode(self, mode: str) -> None:
        """Switch lock-step / real time; drivers see it in the next published frame."""
        self._mode = _check_mode(mode)

    @property
    def epoch(self) -> int:
        return self._epoch

    @property
    def tick(self) -> int:
        """The last published tick (-1 before the first publish)."""
        return self._tick

    def reset_epoch(self) -> int:
        """A sim reset: the epoch goes up by one, every duty of older epochs is ignored from now on,
        held duties are dropped (joints at 0 until their drivers answer). Publish the new tick next
        (usually 0). Returns the new epoch."""
        self._epoch += 1
        self._hist = [0] * self.n_joints     # no history across a reset
        self._hist_tick = -1
        self._hist_known = 0
        for j in range(self.n_joints):
            self._new_tick[j] = -1
            self._new_duty[j] = 0.0
            self._applied[j] = 0.0
            self._safe[j] = 1
        return self._epoch

    # -- hot path
    def publish(self, tick: int, hall_codes: Sequence[int], currents_a: Sequence[float],
                deadline_ns: int = 0, release_ns: int = 0) -> None:
        """Write the frames of tick ``tick`` (Hall codes 0..7, currents [A], one per joint) with the
        duties applied into it and the counters, then wake the attached drivers. Real time, on
        CLOCK_MONOTONIC [ns]: ``deadline_ns``, when the sim takes the answers; ``release_ns``, when
        the drivers act on the frames (the tick's start: they measure their lateness from it);
        0 (lock-step): at once."""
        n = self.n_joints
        if len(hall_codes) != n or len(currents_a) != n:
            raise ConfigError(f"publish: {len(hall_codes)} Hall codes and {len(currents_a)} currents "
                              f"for {n} joints")
        if tick < 0:
            raise ConfigError(f"publish: tick {tick!r} is negative")
        for h in hall_codes:
            if not 0 <= h <= 7:
                raise ConfigError(f"publish: Hall code {h!r} of {JOINTS[list(hall_codes).index(h)]} "
                                  "is not a 3-bit code 0..7")
        m = self._m
        q, d, u, i = m.q, m.d, m.u, m.i
        seq = q[1] + 1 | 1                   # H_SEQ; odd: writing
        q[1] = seq
        q[2] = self._epoch                   # H_EPOCH
        q[3] = tick                          # H_TICK
        u[8] = self._mode                    # H_MODE
        q[7] = deadline_ns                   # H_DEADLINE
        q[10] = release_ns                   # H_RELEASE
        for (ti, ci, hi, fi, ai), h, c, sf, a in zip(self._s_rec, hall_codes, currents_a, self._safe, self._applied):
            q[ti] = tick
            d[ci] = c
            i[hi] = h
            u[fi] = sf
            d[ai] = a
        hist = self._hist
        if tick != self._hist_tick:          # a tick published again (lock-step repeat) is not shifted in twice
            if tick == self._hist_tick + 1:
                known = min(self._hist_known + 1, HALL_HISTORY_TICKS)
                for j, h in enumerate(hall_codes):
                    hist[j] = ((hist[j] << 3) | h) & _HIST_MASK
            else:                            # the first tick, or a gap: nothing known before it
                known = 1
                for j, h in enumerate(hall_codes):
                    hist[j] = h
            for a, v in zip(self._s_hist, hist):
                u[a] = v | known << 28
            self._hist_known = known
            self._hist_tick = tick
        if self._counts_dirty:
            for j in range(n):
                base, c = self._s_counts[j], self._counts[j]
                for k in range(len(COUNTERS)):
                    u[base + k] = c[k] & _U32
            self._counts_dirty = False
        q[6] = time.monotonic_ns()           # H_SIM_HEARTBEAT: the frame's publication, just before the seqlock ends
        q[1] = seq + 1                       # even: done
        self._tick = tick
        self._wake_refresh -= 1
        if self._wake_refresh <= 0:
            self._refresh_wakes()
        for sem in self._wake_sems:
            sem.release()

    def _refresh_wakes(self) -> None:
        """The semaphores to post: each live driver's (the one of its lowest joint) once. Refreshed
        every :data:`WAKE_REFRESH_TICKS` publishes (a new driver reads the frame itself on attach)."""
        q, u = self._m.q, self._m.u
        now = time.monotonic_ns()
        posted = 0
        sems = []
        for j in range(self.n_joints):
            if u[self._d_pid[j]] and now - q[self._d_hb[j]] <= self._timeout_ns:
                w = u[self._d_wake[j]]
                if w < self.n_joints and not posted >> w & 1:
                    posted |= 1 << w
                    sems.append(self._sems[w])
        self._wake_sems = sems
        self._wake_refresh = WAKE_REFRESH_TICKS

    def _read_duty(self, j: int) -> None:
        """Fold joint j's duty record into the newest valid duty of this epoch (seqlock)."""
        q = self._m.q
        si = self._d_seq[j]
        s1 = q[si]
        if s1 == self._last_seq[j] or s1 & 1:
            return
        t = q[self._d_tick[j]]
        e = q[self._d_epoch[j]]
        x = self._m.d[self._d_duty[j]]
        if q[si] != s1:
            return                          # torn: the driver is writing; read it next time
        self._last_seq[j] = s1
        if e != self._epoch:
            if e:
                self._counts[j][STALE] += 1
                self._counts_dirty = True
        elif not -1.0 <= x <= 1.0:
            self._counts[j][BAD] += 1
            self._counts_dirty = True
        elif t > self._new_tick[j]:
            self._new_tick[j] = t
            self._new_duty[j] = x

    def take_duties(self) -> list[float]:
        """Real time: the duty per joint for the step after the last published tick k, by the
        module docstring's rule (fresh / held <= N ticks / 0 with a timing fault counted)."""
        n = self.n_joints
        q, u = self._m.q, self._m.u
        now = time.monotonic_ns()
        k, hold, tmo = self._tick, self.hold_ticks, self._timeout_ns
        out, applied, safe, counts, lost = self._duties, self._applied, self._safe, self._counts, self._lost
        new_tick, new_duty = self._new_tick, self._new_duty
        fault = False
        for j in range(n):
            self._read_duty(j)
            if not u[self._d_pid[j]] or now - q[self._d_hb[j]] > tmo:
                c = counts[j]
                if not lost[j]:
                    lost[j] = True
                    c[LOSSES] += 1
                c[LOST] += 1
                fault = True
                x, sf = 0.0, 1
            else:
                lost[j] = False
                t = new_tick[j]
                if t == k:
                    x, sf = new_duty[j], 0
                elif t >= 0 and k - t <= hold:
                    counts[j][LATE] += 1
                    fault = True
                    x, sf = new_duty[j], 0
                else:
                    counts[j][MISSING] += 1
                    fault = True
                    x, sf = 0.0, 1
            out[j] = applied[j] = x
            safe[j] = sf
        if fault:
            self._counts_dirty = True
        return out

    def wait_duties(self, timeout_s: float = 1.0, joints: Iterable | None = None) -> list[float]:
        """Lock-step: block until every expected joint (or ``joints``) has answered the last
        published tick in this epoch; returns all joints' duties (joints not waited for: their
        newest, else 0). Raises :class:`~sdfc.errors.WiringTimeout` naming the missing joints after
        ``timeout_s`` [s] (None: for ever; the call may simply be repeated)."""
        mask = self._expected_mask if joints is None else self._mask_of(joints)
        k = self._tick
        if k < 0:
            raise WiringError(f"wiring harness {self.name!r}: wait_duties before the first publish")
        n = self.n_joints
        new_tick, new_duty, out, applied, safe = self._new_tick, self._new_duty, self._duties, self._applied, self._safe
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        read = self._read_duty
        pending = 0
        for j in range(n):
            read(j)
            if new_tick[j] == k:
                out[j] = applied[j] = new_duty[j]
                safe[j] = 0
            elif mask >> j & 1:
                pending |= 1 << j
            else:
                out[j] = applied[j] = new_duty[j] if new_tick[j] >= 0 else 0.0
        while True:
            if not pending:
                if self._done.value:
                    _drain(self._done)
                return out
            try:
                self._done.acquire(_SIM_SLICE_S if deadline is None
                                   else max(0.0, min(deadline - time.monotonic(), _SIM_SLICE_S)))
            except (posix_ipc.BusyError, posix_ipc.SignalError):
                if deadline is not None and time.monotonic() >= deadline:
                    raise self._timeout(pending, k, timeout_s) from None
                self._rewake(pending)
            q = self._m.q
            d_seq, last_seq = self._d_seq, self._last_seq
            for j in range(n):                # only the joints still missing, whose record changed
                if pending >> j & 1 and q[d_seq[j]] != last_seq[j]:
                    read(j)
                    if new_tick[j] == k:
                        out[j] = applied[j] = new_duty[j]
                        safe[j] = 0
                        pending &= ~(1 << j)

    def _rewake(self, pending: int) -> None:
        """A slice passed without answers: refresh the live drivers and wake the pending ones again
        (a driver that attached since the last refresh, or a lost post)."""
        self._refresh_wakes()
        u = self._m.u
        posted = 0
        for j in range(self.n_joints):
            if pending >> j & 1 and u[self._d_pid[j]]:
                w = u[self._d_wake[j]]
                if w < self.n_joints and not posted >> w & 1:
                    posted |= 1 << w
                    self._sems[w].release()

    def _mask_of(self, joints) -> int:
        mask = 0
        for j in _joint_list(joints, self.n_joints, "joints"):
            mask |= 1 << j
        return mask

    def _timeout(self, pending: int, k: int, timeout_s: float) -> WiringTimeout:
        q, u = self._m.q, self._m.u
        now = time.monotonic_ns()
        parts, names = [], []
        for j in range(self.n_joints):
            if not pending >> j & 1:
                continue
            self._counts[j][LS_TIMEOUTS] += 1
            self._counts_dirty = True
            names.append(JOINTS[j])
            pid = u[self._d_pid[j]]
            if not pid:
                parts.append(f"{JOINTS[j]} (no driver attached)")
            else:
                age_ms = (now - q[self._d_hb[j]]) / 1e6
                alive = "" if pid_alive(pid) else ", process gone"
                last = self._new_tick[j]
                parts.append(f"{JOINTS[j]} (driver pid {pid}{alive}, heartbeat {age_ms:.0f} ms ago, "
                             f"last answered tick {last if last >= 0 else 'none'} of this epoch)")
        return WiringTimeout(f"wiring harness {self.name!r}: no duty for tick {k} (epoch {self._epoch}) "
                             f"within {timeout_s:g} s from {', '.join(parts)}", joints=names, tick=k)

    # -- not the hot path
    def attached(self) -> list[bool]:
        """Per joint: a driver is attached and its heartbeat is younger than T."""
        q, u = self._m.q, self._m.u
        now = time.monotonic_ns()
        return [bool(u[self._d_pid[j]]) and now - q[self._d_hb[j]] <= self._timeout_ns
                for j in range(self.n_joints)]

    def wait_attached(self, joints: Iterable | None = None, timeout_s: float = 10.0) -> None:
        """Block until the given joints (default: expected) have live drivers; WiringTimeout names
        the others."""
        _check_timeout(timeout_s)
        want = self.expected if joints is None else _joint_list(joints, self.n_joints, "joints")
        deadline = time.monotonic() + timeout_s
        while True:
            a = self.attached()
            missing = [j for j in want if not a[j]]
            if not missing:
                return
            if time.monotonic() > deadline:
                names = [JOINTS[j] for j in missing]
                raise WiringTimeout(f"wiring harness {self.name!r}: no driver attached for "
                                    f"{', '.join(names)} within {timeout_s:g} s", joints=names, tick=self._tick)
            time.sleep(0.01)

    def counters(self) -> list[dict]:
        """Per joint: the timing-fault counters (:data:`COUNTERS`), ``safe`` and ``driver_pid``."""
        u = self._m.u
        return [dict(joint=JOINTS[j], safe=bool(self._safe[j]), driver_pid=u[self._d_pid[j]],
                     **dict(zip(COUNTERS, self._counts[j]))) for j in range(self.n_joints)]

    @property
    def safe(self) -> list[bool]:
        """Per joint: held at duty 0 for a timing fault in the last take_duties."""
        return [bool(s) for s in self._safe]


# --- driver side ------------------------------------------------------------------------------------
_CLAIMED: set[tuple[str, int, int]] = set()     # (name, instance, joint) claimed by this process


class Frame:
    """What a driver reads for one tick: its joints' values in the order it attached them.
    One instance per driver, refilled by every :meth:`HarnessDriver.wait_frame`."""

    __slots__ = ("tick", "epoch", "mode", "deadline_ns", "release_ns", "published_ns", "hall_codes", "currents_a", "safe",
                 "new_epoch", "hall_history")

    def __init__(self, n: int):
        self.tick = -1
        self.epoch = 0
        self.mode = "lockstep"
        self.deadline_ns = 0            # CLOCK_MONOTONIC [ns] the sim takes the answer (0: lock-step)
        self.release_ns = 0             # CLOCK_MONOTONIC [ns] the tick starts: the driver acts (0: lock-step)
        self.published_ns = 0           # CLOCK_MONOTONIC [ns] the sim finished writing the frame
        self.hall_codes = [0] * n       # 3-bit codes 0..7
        self.currents_a = [0.0] * n     # [A]
        self.safe = [False] * n         # the sim held the joint at 0 in the step into this tick
        self.new_epoch = True           # first frame after attach, or the sim was reset: re-home
        self.hall_history = [0] * n     # the sim record's hall_history (module docstring), per joint

    def missed_hall_codes(self, i: int, elapsed_ticks: int) -> list[int]:
        """Joint ``i``'s Hall codes of the ``elapsed_ticks - 1`` ticks before this frame's, oldest
        first, as far as the history reaches (at most HALL_HISTORY_TICKS - 1 of them)."""
        h = self.hall_history[i]
        n = min(elapsed_ticks - 1, (h >> 28) - 1)
        return [(h >> 3 * m) & 7 for m in range(n, 0, -1)]


class HarnessDriver:
    """A driver node's end of the harness for one joint or several.

    Tick loop (lock-step and real time alike)::

        drv = HarnessDriver.attach(name, ["J3"], timeout_s=30)
        while running:
            f = drv.wait_frame(timeout_s=0.1)   # None: no new tick yet
            if f is None:
                continue
            if f.new_epoch:
                reset the firmware (re-home)
            drv.answer([firmware.tick(f.hall_codes[0], f.currents_a[0], ...).duty])
    """

    def __init__(self, name: str, joints: list[int], attach_timeout_s):
        self.name = name
        self.joints = joints
        self.frame = Frame(len(joints))
        self._pid = os.getpid()
        self._m = None
        self._connected = False
        self._last_tick = -1
        self._last_epoch = 0
        self._returned = False
        self._next_release = 0        # real time, frames published ahead: our next tick's start [ns]
        self._sleeper = Sleeper()
        self.torn_retries = 0
        self.reattaches = 0
        self.closed = False
        self._connect(attach_timeout_s)

    @classmethod
    def attach(cls, name: str | None = None, joints: Iterable = (0,), timeout_s: float | None = 10.0) -> "HarnessDriver":
        """Attach to harness ``name`` (default :func:`default_name`) for ``joints`` (names such as
        ``"J3"`` or indices); waits for the sim to create it, up to ``timeout_s`` [s] (None: for
        ever), else :class:`~sdfc.errors.WiringTimeout`. A joint already driven by a live driver
        raises :class:`~sdfc.errors.WiringError`."""
        name = _check_name(name)
        _check_timeout(timeout_s)
        if isinstance(joints, (str, int)):
            joints = [joints]
        joints = list(joints)
        _joint_list(joints, MAX_JOINTS, "joints")   # early check; against n_joints on connect
        return cls(name, joints, timeout_s)

    # -- connection
    def _try_open(self) -> bool:
        m = _open_existing(self.name)
        if m is None:
            return False
        wake = done = None
        try:
            # the sim stores state last: read it first, then the rest is complete (TSO)
            if m.u[H_STATE // 4] != RUNNING:
                m.close()
                return False
            hdr = _check_layout(self.name, m)
            n = hdr["n_joints"]
            idx = _joint_list(self.joints, n, "joints")
            try:
                wake = posix_ipc.Semaphore(f"/{self.name}.w{min(idx)}")
                done = posix_ipc.Semaphore(f"/{self.name}.done")
            except posix_ipc.ExistentialError:
                if wake is not None:
                    wake.close()
                m.close()
                return False
        except BaseException:
            if not m.mm.closed:
                m.close()
            raise
        self._bind(m, hdr, n, idx, wake, done)
        return True

    def _bind(self, m, hdr, n, idx, wake, done):
        q, u = m.q, m.u
        now = time.monotonic_ns()
        hb_age_limit = max(hdr["driver_timeout_ns"], 1_000_000_000)
        inst = hdr["instance"]
        for j in idx:
            r = driver_record(j, n)
            pid = u[(r + D_PID) // 4]
            mine = (self.name, inst, j) in _CLAIMED
            if mine or (pid and pid != self._pid and pid_alive(pid) and now - q[(r + D_HEARTBEAT) // 8] < hb_age_limit):
                wake.close()
                done.close()
                m.close()
                who = "another driver in this process" if mine else f"the driver with pid {pid}"
                raise WiringError(f"wiring harness {self.name!r}: {JOINTS[j]} is already driven by {who}")
        self.rejoined = False   # another driver had these wires before (since the harness was created)
        for j in idx:
            r = driver_record(j, n)
            si = (r + D_SEQ) // 8
            s = q[si]
            if s & 1:                          # a driver died writing: invalidate the record
                q[(r + D_EPOCH) // 8] = 0
                q[(r + D_TICK) // 8] = 0
                m.d[(r + D_DUTY) // 8] = 0.0
                q[si] = s + 1
            q[(r + D_HEARTBEAT) // 8] = now
            u[(r + D_WAKE) // 4] = min(idx)
            u[(r + D_ATTACHES) // 4] = (u[(r + D_ATTACHES) // 4] + 1) & _U32
            if u[(r + D_ATTACHES) // 4] != 1:
                self.rejoined = True
            u[(r + D_PID) // 4] = self._pid
            _CLAIMED.add((self.name, inst, j))
        self._m, self._n_joints, self._idx, self._wake, self._done = m, n, idx, wake, done
        self._instance = inst
        self._timeout_ns = hdr["driver_timeout_ns"]
        self._slice_s = max(0.001, min(0.05, hdr["driver_timeout_ns"] / 4e9))
        self._r_seq = [(driver_record(j, n) + D_SEQ) // 8 for j in idx]
        self._r_tick = [(driver_record(j, n) + D_TICK) // 8 for j in idx]
        self._r_epoch = [(driver_record(j, n) + D_EPOCH) // 8 for j in idx]
        self._r_duty = [(driver_record(j, n) + D_DUTY) // 8 for j in idx]
        self._r_hb = [(driver_record(j, n) + D_HEARTBEAT) // 8 for j in idx]
        self._r_answers = [(driver_record(j, n) + D_ANSWERS) // 4 for j in idx]
        self._r_skipped = [(driver_record(j, n) + D_SKIPPED) // 4 for j in idx]
        self._r_torn = [(driver_record(j, n) + D_TORN) // 4 for j in idx]
        self._r_rec = [(self._r_seq[k], self._r_tick[k], self._r_epoch[k], self._r_duty[k], self._r_hb[k],
                        self._r_answers[k]) for k in range(len(idx))]
        self._s_rec = [((sim_record(j) + S_HALL) // 4, (sim_record(j) + S_CURRENT) // 8, (sim_record(j) + S_SAFE) // 4,
                        (sim_record(j) + S_HALL_HIST) // 4) for j in idx]
        self._torn_written = -1
        self._connected = True
        self._last_tick, self._last_epoch = -1, 0
        self.frame.new_epoch = True
        self._returned = False
        self._next_release = 0
        _drain(wake)

    def _connect(self, timeout_s):
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self._try_open():
            if deadline is not None and time.monotonic() >= deadline:
                raise WiringTimeout(f"wiring harness {self.name!r}: no simulator created it within "
                                    f"{timeout_s:g} s (driver of {', '.join(map(str, self.joints))})",
                                    joints=[JOINTS[joint_index(j)] for j in self.joints], tick=-1)
            time.sleep(0.02)

    def _disconnect(self, release: bool) -> None:
        if not self._connected:
            return
        m = self._m
        if release:
            u = m.u
            for j in self._idx:
                a = (driver_record(j, self._n_joints) + D_PID) // 4
                if u[a] == self._pid:
                    u[a] = 0
        for j in self._idx:
            _CLAIMED.discard((self.name, self._instance, j))
        self._wake.close()
        self._done.close()
        m.close()
        self._m = None
        self._connected = False

    def _sim_gone(self) -> bool:
        u = self._m.u
        return u[H_STATE // 4] == CLOSED or not pid_alive(u[H_SIM_PID // 4])

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def n_joints(self) -> int:
        """Joints of the harness (the sim's), not of this driver."""
        return self._n_joints

    def close(self) -> None:
        """Detach: the joints' records say 'no driver' (the sim holds them safe in real time)."""
        if self.closed:
            return
        self.closed = True
        if os.getpid() == self._pid:
            self._disconnect(release=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- hot path
    def _heartbeat(self, now: int) -> None:
        q = self._m.q
        for a in self._r_hb:
            q[a] = now

    def _read(self) -> bool:
        """Read the frame block under the seqlock into self.frame; True if it is a new tick."""
        m = self._m
        q, d, u, i = m.q, m.d, m.u, m.i
        f = self.frame
        halls, curs, safe, hist = f.hall_codes, f.currents_a, f.safe, f.hall_history
        for attempt in range(SEQLOCK_RETRIES):
            s1 = q[1]                         # H_SEQ
            if s1 & 1:
                self.torn_retries += 1
                if attempt > 3:
                    os.sched_yield()
                continue
            epoch = q[2]                      # H_EPOCH
            tick = q[3]                       # H_TICK
            if epoch == 0 or (tick == self._last_tick and epoch == self._last_epoch):
                return False                  # no frame yet, or nothing new (no need to copy)
            mode = u[8]                       # H_MODE
            deadline = q[7]                   # H_DEADLINE
            release = q[10]                   # H_RELEASE
            published = q[6]                  # H_SIM_HEARTBEAT
            k = 0
            for hi, ci, fi, yi in self._s_rec:
                halls[k] = i[hi]
                curs[k] = d[ci]
                safe[k] = u[fi] == 1
                hist[k] = u[yi]
                k += 1
            if q[1] == s1:
                break
            self.torn_retries += 1
        else:
            return False
        if epoch != self._last_epoch:
            f.new_epoch = True
        elif tick > self._last_tick + 1:
            gap = tick - self._last_tick - 1
            for a in self._r_skipped:
                u[a] = (u[a] + gap) & _U32
        f.tick = tick
        f.epoch = epoch
        f.mode = MODES[mode]
        f.deadline_ns = deadline
        f.release_ns = release
        f.published_ns = published
        self._last_tick = tick
        self._last_epoch = epoch
        return True

    def wait_frame(self, timeout_s: float | None = 1.0) -> Frame | None:
        """The frame of a tick not returned before (newest first: a slow driver skips ticks), or
        None after ``timeout_s`` [s] (None: wait for ever). While waiting it keeps the heartbeat
        fresh, and follows a sim that closes or dies (re-attaches when a new one creates the
        harness; the next frame then has ``new_epoch``)."""
        if self._returned:
            self.frame.new_epoch = False
            self._returned = False
        deadline = None
        while True:
            if self._connected and self._read():
                if self._wake.value > 1:
                    _drain(self._wake)        # posts that piled up while this driver was slow
                f = self.frame
                self._next_release = 0
                if f.release_ns and f.mode == "realtime":
                    now = time.monotonic_ns()
                    if f.release_ns > now:    # published ahead: the tick starts at R_k on our clock
                        self._sleeper.sleep_until(min(f.release_ns, now + TICK_NS))
                    if f.release_ns > f.published_ns:
                        self._next_release = f.release_ns + TICK_NS   # the next frame will be there by then
                self._returned = True
                return f
            if deadline is None:
                deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            if remaining > self._slice_s:
                remaining = self._slice_s
            if self._next_release:            # our next tick's start: sleep to it, not to the sim's post
                t, self._next_release = self._next_release, 0
                now = time.monotonic_ns()
                if now < t <= now + remaining * 1e9:
                    self._sleeper.sleep_until(t)
                    continue
            if not self._connected:
                time.sleep(remaining)
                with contextlib.suppress(WiringError):
                    if self._try_open():
                        self.reattaches += 1
                continue
            try:
                self._wake.acquire(remaining)
            except (posix_ipc.BusyError, posix_ipc.SignalError):
                self._heartbeat(time.monotonic_ns())
                if self._sim_gone():
                    self._disconnect(release=False)

    def answer(self, duties: Sequence[float]) -> None:
        """Write the duties [-1, 1] (one per attached joint, in attach order) stamped with the last
        returned frame's (epoch, tick), refresh the heartbeat, and in lock-step wake the sim."""
        if len(duties) != len(self._r_rec):
            raise ConfigError(f"answer: {len(duties)} duties for {len(self._r_rec)} joints "
                              f"({', '.join(map(str, self.joints))})")
        if not self._connected:
            return                            # the sim went away: nobody to answer
        f = self.frame
        tick = f.tick
        if tick < 0:
            raise WiringError(f"wiring harness {self.name!r}: answer before any frame was read")
        epoch = f.epoch
        m = self._m
        q, dv, u = m.q, m.d, m.u
        now = time.monotonic_ns()
        k = 0
        for si, ti, ei, di, hi, ai in self._r_rec:
            x = duties[k]
            if not -1.0 <= x <= 1.0:          # also NaN
                raise ConfigError(f"answer: duty {x!r} of {JOINTS[self._idx[k]]} is not in [-1, 1]")
            s = q[si] + 1 | 1                 # odd: writing
            q[si] = s
            q[ti] = tick
            q[ei] = epoch
            dv[di] = x
            q[si] = s + 1                     # even: done
            q[hi] = now
            u[ai] = (u[ai] + 1) & _U32
            k += 1
        if self.torn_retries != self._torn_written:
            self._torn_written = self.torn_retries
            for a in self._r_torn:
                u[a] = self.torn_retries & _U32
        if f.mode == "lockstep":
            self._done.release()

    def sim_counters(self) -> list[dict]:
        """The sim's timing-fault counters of this driver's joints (for /diagnostics). The one call
        another thread may make while the tick thread uses the harness (a driver node's
        /diagnostics timer): a harness closed meanwhile (its views released) gives []."""
        m = self._m
        if not self._connected or m is None:
            return []
        try:
            u = m.u
            return [dict(joint=JOINTS[j], safe=bool(u[(sim_record(j) + S_SAFE) // 4]),
                         **{c: u[(sim_record(j) + S_COUNTERS) // 4 + k] for k, c in enumerate(COUNTERS)})
                    for j in self._idx]
        except ValueError:              # "operation forbidden on released memoryview object"
            return []


# --- real-time helpers ------------------------------------------------------------------------------
class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _load_clock_nanosleep():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.clock_nanosleep
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.POINTER(_Timespec)]
    fn.restype = ctypes.c_int
    return fn


_CLOCK_NANOSLEEP = _load_clock_nanosleep()
_CLOCK_MONOTONIC = getattr(time, "CLOCK_MONOTONIC", 1)
_TIMER_ABSTIME = 1


class Sleeper:
    """Sleep to an absolute CLOCK_MONOTONIC time [ns] (``clock_nanosleep(TIMER_ABSTIME)``, the GIL
    released; ``time.sleep`` where libc has no clock_nanosleep). One per thread."""

    def __init__(self):
        self._ts = _Timespec()
        self._pts = ctypes.pointer(self._ts)

    def sleep_until(self, t_ns: int) -> None:
        if _CLOCK_NANOSLEEP is not None:
            ts = self._ts
            ts.tv_sec, ts.tv_nsec = divmod(t_ns, 1_000_000_000)
            while _CLOCK_NANOSLEEP(_CLOCK_MONOTONIC, _TIMER_ABSTIME, self._pts, None) == 4:   # EINTR
                pass
        else:
            dt = t_ns - time.monotonic_ns()
            if dt > 0:
                time.sleep(dt / 1e9)


class TickClock(Sleeper):
    """Absolute deadlines every ``period_ns`` [ns] (default 1 ms) on CLOCK_MONOTONIC.

    ``wait()`` sleeps until the next deadline (``clock_nanosleep(TIMER_ABSTIME)``, so lateness never
    accumulates) and returns how late it woke [ns]; ``tick_deadline_ns`` is the deadline it slept
    for, ``deadline_ns`` the next one. A wake-up one or more whole periods late counts the deadlines it missed in
    ``missed`` and, with ``skip_missed`` (default), skips them (the loop does not burst to catch
    up), else runs them back to back.
    """

    def __init__(self, period_ns: int = 1_000_000, skip_missed: bool = True):
        if isinstance(period_ns, bool) or not isinstance(period_ns, int) or not 10_000 <= period_ns <= 10**10:
            raise ConfigError(f"period_ns {period_ns!r}: must be an integer in 10 us..10 s [ns]")
        self.period_ns = period_ns
        self.skip_missed = skip_missed
        self.deadline_ns = 0          # the next deadline [ns, CLOCK_MONOTONIC]
        self.tick_deadline_ns = 0     # the deadline the last wait() slept for
        self.ticks = 0
        self.missed = 0
        Sleeper.__init__(self)
        self.start()

    def start(self, now_ns: int | None = None) -> None:
        """(Re-)anchor: the next deadline is one period from ``now_ns`` (default: now)."""
        self.deadline_ns = (time.monotonic_ns() if now_ns is None else now_ns) + self.period_ns

    def wait(self) -> int:
        d = self.deadline_ns
        self.sleep_until(d)
        self.tick_deadline_ns = d
        late = time.monotonic_ns() - d          # against the deadline it slept for
        p = self.period_ns
        if late >= p:
            skipped = late // p
            self.missed += skipped
            if self.skip_missed:
                d += skipped * p
        self.deadline_ns = d + p
        self.ticks += 1
        return late


class LatenessStats:
    """Per-tick lateness [ns in, us out] in a fixed histogram: O(1) per :meth:`record`, no
    allocation. 1 us bins to 2 ms, 50 us bins to 100 ms, then one overflow bin; percentiles are the
    upper edge of their bin, the maximum is exact. ``late_us``: a tick later than this counts as
    late (default 500 us, half a tick); ``missed_us``: one this late missed its tick (default 1000)."""

    _FINE, _COARSE_W, _COARSE_END = 2000, 50, 100_000

    def __init__(self, late_us: float = 500.0, missed_us: float = 1000.0):
        if not 0 < late_us <= missed_us:
            raise ConfigError(f"late_us {late_us!r}, missed_us {missed_us!r}: need 0 < late_us <= missed_us")
        self.late_ns = int(late_us * 1000)
        self.missed_ns = int(missed_us * 1000)
        n_coarse = (self._COARSE_END - self._FINE) // self._COARSE_W
        self._bins = [0] * (self._FINE + n_coarse + 1)
        self.reset()

    def reset(self) -> None:
        b = self._bins
        for k in range(len(b)):
            b[k] = 0
        self.count = 0
        self.late = 0
        self.missed = 0
        self.max_ns = 0

    def record(self, lateness_ns: int) -> None:
        if lateness_ns < 0:
            lateness_ns = 0
        us = lateness_ns // 1000
        if us < 2000:
            self._bins[us] += 1
        elif us < 100_000:
            self._bins[2000 + (us - 2000) // 50] += 1
        else:
            self._bins[-1] += 1
        self.count += 1
        if lateness_ns > self.max_ns:
            self.max_ns = lateness_ns
        if lateness_ns > self.late_ns:
            self.late += 1
            if lateness_ns >= self.missed_ns:
                self.missed += 1

    def record_many(self, lateness_ns) -> None:
        """:meth:`record` of every value of a 1-D array of lateness [ns] (numpy, no Python step per
        value): the same bins, counts and maximum as recording them one by one."""
        import numpy as np

        ns = np.maximum(np.asarray(lateness_ns, dtype=np.int64), 0)
        if not ns.size:
            return
        us = ns // 1000
        idx = np.where(us < self._FINE, us, np.where(us < self._COARSE_END, self._FINE + (us - self._FINE) //
                                                     self._COARSE_W, len(self._bins) - 1))
        counts = np.bincount(idx)
        bins = self._bins
        for k in np.flatnonzero(counts):
            bins[k] += int(counts[k])
        self.count += int(ns.size)
        self.max_ns = max(self.max_ns, int(ns.max()))
        late = ns > self.late_ns
        self.late += int(late.sum())
        self.missed += int((late & (ns >= self.missed_ns)).sum())

    def merge(self, other: "LatenessStats") -> None:
        for k, v in enumerate(other._bins):
            self._bins[k] += v
        self.count += other.count
        self.late += other.late
        self.missed += other.missed
        self.max_ns = max(self.max_ns, other.max_ns)

    def percentile_us(self, p: float) -> float:
        """Upper edge [us] of the bin holding the p-th percentile (p in 0..100); 0 with no ticks."""
        if not 0 <= p <= 100:
            raise ConfigError(f"percentile {p!r}: must be in 0..100")
        if not self.count:
            return 0.0
        rank = max(1, math.ceil(self.count * p / 100))
        acc = 0
        for k, v in enumerate(self._bins):
            acc += v
            if acc >= rank:
                if k < self._FINE:
                    edge = k + 1
                elif k < len(self._bins) - 1:
                    edge = self._FINE + (k - self._FINE + 1) * self._COARSE_W
                else:
                    return self.max_ns / 1000
                return float(min(edge, self.max_ns / 1000))
        return self.max_ns / 1000

    def summary(self) -> dict:
        """ticks, p50_us, p99_us, max_us, late, missed."""
        return dict(ticks=self.count, p50_us=self.percentile_us(50), p99_us=self.percentile_us(99),
                    max_us=self.max_ns / 1000, late=self.late, missed=self.missed)

    def diagnostic_values(self, key: str) -> dict[str, str]:
        """``{key}_p50_us``, ``{key}_p99_us``, ``{key}_max_us`` as /diagnostics strings [us, whole];
        empty before the first record."""
        st = self.summary()
        if not st["ticks"]:
            return {}
        return {f"{key}_{p}_us": f"{st[f'{p}_us']:.0f}" for p in ("p50", "p99", "max")}


def try_realtime(priority: int | None = 50, lock_memory: bool = False, timer_slack_ns: int | None = 1) -> str:
    """Ask for SCHED_FIFO at ``priority`` (None: keep the scheduler) for the calling thread (Linux:
    per thread; call it from the 1 kHz loop's thread), set its timer slack to ``timer_slack_ns``
    (Linux adds 50 us to every SCHED_OTHER sleep by default; None: leave it) and, with
    ``lock_memory``, ``mlockall``. Returns one line saying what was granted, e.g. for the node's
    start-up log. A refusal is reported, never raised."""
    if priority is not None and (isinstance(priority, bool) or not isinstance(priority, int)):
        raise ConfigError(f"priority {priority!r}: must be an integer or None")
    parts = []
    if priority is None:
        pass
    elif not hasattr(os, "sched_setscheduler"):
        parts.append("SCHED_FIFO unavailable on this OS")
    else:
        lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        if not lo <= priority <= hi:
            raise ConfigError(f"priority {priority}: SCHED_FIFO priorities are {lo}..{hi}")
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            parts.append(f"SCHED_FIFO priority {priority} granted")
        except OSError as exc:
            parts.append(f"SCHED_FIFO {priority} refused ({exc.strerror or exc})")
    if not any("granted" in x for x in parts) and hasattr(os, "sched_getscheduler"):
        pol = os.sched_getscheduler(0)
        name = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(pol, f"policy {pol}")
        parts.append(f"running {name} nice {os.getpriority(os.PRIO_PROCESS, 0)}")
    libc = None
    with contextlib.suppress(OSError):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if timer_slack_ns is not None:
        if isinstance(timer_slack_ns, bool) or not isinstance(timer_slack_ns, int) or timer_slack_ns < 1:
            raise ConfigError(f"timer_slack_ns {timer_slack_ns!r}: must be an integer >= 1 or None")
        ok = libc is not None and hasattr(libc, "prctl") and libc.prctl(29, ctypes.c_ulong(timer_slack_ns), 0, 0, 0) == 0
        parts.append(f"timer slack {timer_slack_ns} ns" if ok else "timer slack unchanged")   # PR_SET_TIMERSLACK
    if lock_memory:
        ok = libc is not None and libc.mlockall(1 | 2) == 0          # MCL_CURRENT | MCL_FUTURE
        parts.append("memory locked" if ok else f"mlockall refused ({os.strerror(ctypes.get_errno())})")
    with contextlib.suppress(AttributeError, OSError):
        parts.append(f"on {len(os.sched_getaffinity(0))} CPUs")
    return "; ".join(parts)


def boost_threads(native_ids: Iterable, priority: int) -> str:
    """SCHED_FIFO ``priority`` for the threads ``native_ids`` (Linux thread ids, e.g.
    ``threading.Thread.native_id``) of this process: a node's Python threads that may hold the GIL
    when its SCHED_FIFO tick thread wakes, so that ordinary load cannot preempt them while it waits
    (they block on I/O, never spin). One line says what was granted; a refusal is reported."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= 98:
        raise ConfigError(f"priority {priority!r}: must be an integer in 1..98")
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO unavailable on this OS"
    done, refused = 0, []
    for tid in native_ids:
        if not tid:
            continue
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            done += 1
        except OSError as exc:
            refused.append(exc.strerror or str(exc))
    return f"SCHED_FIFO priority {priority} for {done} thread(s)" + (f", refused ({refused[0]})" if refused else "")


def freeze_gc() -> None:
    """Collect once and move every object that exists now out of the collector's sight
    (``gc.freeze``): call after start-up, before the 1 kHz loop."""
    gc.collect()
    gc.freeze()


@contextlib.contextmanager
def gc_paused():
    """``with gc_paused(): loop`` runs with the cyclic collector off, restoring it afterwards
    (collect in a quiet moment with ``gc.collect(0)`` if the loop creates cycles)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
