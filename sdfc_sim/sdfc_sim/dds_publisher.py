"""sim_node's publisher process: /clock, /sdfc/sim/ground_truth, /sdfc/sim/telemetry and sim_node's
/diagnostics go out from a process of their own, fed through a pipe by sim_node.

Why a process. rclpy's ``publish`` holds the GIL for the whole call: the message's conversion and
the middleware's write, 0.2-0.3 ms a message on this kind of machine, and now and then a write
that blocked for about 340 ms. sim_node's 1 kHz tick thread is Python, so a wake-up that fell into
a publish of its own process waited for it: with the default rates (220 publishes a second) the
tick thread woke p99 139-185 us late, with a tenth of them 81-109 us (interleaved 15 s real-time
runs, seven per-joint drivers), and the 340 ms blocks stalled the arm (a 180 ms stall came back
once while the 1 Hz /diagnostics were still published in-process). Writing a record to a pipe
holds the GIL for microseconds (``os.write`` releases it), so the tick thread's interpreter no
longer waits for DDS. This is the paper's bridge between the real-time and the non-real-time side
(section 5.3), on one machine.

The node is ``<sim_node's name>_publisher`` in sim_node's namespace; sim_node passes the topic
names it resolved (after its remappings), the QoS is :data:`QOS`. It publishes nothing of its own
and has no parameters. Once its publishers exist it writes ``ready`` to its stdout (a pipe to
sim_node, which waits for it before the first tick: messages published before a subscriber has
matched are lost to it, so the publishers must be there before tick 0, as they were when sim_node
published itself). It ends when the pipe closes (sim_node finished or died) after publishing what
was written, or with its parent (``die_with_supervisor``).

Records on stdin, native byte order: ``<kind: u8><n: u32><payload: n bytes>``; ``CLOCK``: one
int64 tick, ``TRUTH``: :func:`sdfc.bus.pack_ground_truth`'s float64 array, ``TELEMETRY``: a
:class:`sdfc.bus.SimTelemetryBatch` block (float64), ``DIAGNOSTICS``: a serialized
diagnostic_msgs/DiagnosticArray (``rclpy.serialization.serialize_message``, published as it is). A
record it cannot read ends the process with an error line naming it (exit 1).
"""
from __future__ import annotations

import argparse
import array
import fcntl
import json
import os
import select
import signal
import struct
import subprocess
import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sdfc_msgs.msg import GroundTruth
from std_msgs.msg import Float64MultiArray

from sdfc import bus_messages
from sdfc.process_guard import ENV_SUPERVISOR, die_with_supervisor

CLOCK, TRUTH, TELEMETRY, DIAGNOSTICS = 1, 2, 3, 4
KINDS = {"clock": CLOCK, "truth": TRUTH, "telemetry": TELEMETRY, "diagnostics": DIAGNOSTICS}
NS_PER_TICK = 1_000_000
_HEAD = struct.Struct("=BI")
_TICK = struct.Struct("=q")
PIPE_BYTES = 1 << 20          # the pipe's capacity asked for (Linux F_SETPIPE_SZ; 64 KiB otherwise): ~2.5 s of records
MAX_RECORD_BYTES = 1 << 24    # a longer record is a broken stream
F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)
CLOCK_QOS = 10
TRUTH_QOS = 10
DIAGNOSTICS_QOS = 10
# transient local: a recorder or orchestrator that matches late still gets the last batches
TELEMETRY_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def time_of_tick(tick: int) -> Time:
    """The simulated time of tick ``tick`` (1 ms a tick) as a builtin_interfaces/Time."""
    ns = tick * NS_PER_TICK
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def encode(kind: str, payload) -> bytes:
    """One record: ``kind`` 'clock' (payload: the tick, int), 'truth' / 'telemetry' (a float64
    sequence; an ``array('d')`` is not copied) or 'diagnostics' (a serialized message, bytes)."""
    code = KINDS[kind]
    if code == CLOCK:
        body = _TICK.pack(int(payload))
    elif code == DIAGNOSTICS:
        body = bytes(payload)
    else:
        body = payload.tobytes() if isinstance(payload, array.array) else array.array("d", payload).tobytes()
    return _HEAD.pack(code, len(body)) + body


class _Prefork:
    """A publisher process forked at sim_node's start (:func:`prefork`), waiting on a pipe for its
    command line and environment; once given them (:meth:`start`) it has the part of
    :class:`subprocess.Popen`'s interface PublisherProcess uses (``pid``, ``stdin``, ``stdout``,
    ``wait``, ``kill``)."""

    def __init__(self, pid: int, cmd_w: int, stdin_w: int, stdout_r: int):
        self.pid = pid
        self._cmd_w = cmd_w
        self.stdin = os.fdopen(stdin_w, "wb", buffering=0)
        self.stdout = os.fdopen(stdout_r, "rb", buffering=0)
        self.returncode = None

    def start(self, argv: list[str], env: dict) -> None:
        data = json.dumps({"argv": argv, "env": env}).encode()
        with os.fdopen(self._cmd_w, "wb") as fh:
            fh.write(data)

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
                break
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired(["sdfc_sim.dds_publisher"], timeout)
            time.sleep(0.01)
        return self.returncode

    def kill(self) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


_prefork: list = []   # the process's one pre-forked publisher, taken by the first PublisherProcess


def prefork() -> bool:
    """Fork the publisher process now, at sim_node's start, when sim_node is itself a child of
    sdfc.forkserver (its imports done, rclpy not initialised, no thread of its own yet): the child
    then waits for its command line, so the publisher costs no interpreter start and no imports of
    rclpy and the messages (about 0.4 s of CPU on this machine's kind, on the way to the first
    tick: sim_node waits for its ``ready``). Elsewhere (a new interpreter, `ros2 run`) it does
    nothing and PublisherProcess starts ``python -m sdfc_sim.dds_publisher``. True if forked."""
    from sdfc import forkserver

    if _prefork or not forkserver.forked_child():
        return False
    cmd_r, cmd_w = os.pipe()
    in_r, in_w = os.pipe()
    out_r, out_w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:                                   # the publisher, once told what to publish
        code = 1
        try:
            forkserver.retitle([sys.executable, "-m", "sdfc_sim.dds_publisher"], sys.executable)   # (not sim_node's)
            for fd in (cmd_w, in_w, out_r):
                os.close(fd)
            with os.fdopen(cmd_r, "rb") as fh:
                data = fh.read()
            if not data:                           # sim_node ended without a publisher
                code = 0
            else:
                req = json.loads(data)
                os.dup2(in_r, 0)
                os.dup2(out_w, 1)
                os.close(in_r)
                os.close(out_w)
                os.environ.clear()
                os.environ.update(req["env"])
                forkserver.retitle([sys.executable, "-m", "sdfc_sim.dds_publisher", *req["argv"]], sys.executable)
                code = main(req["argv"])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            import traceback
            traceback.print_exc()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)                         # (never back into sim_node's own main)
    for fd in (cmd_r, in_r, out_w):
        os.close(fd)
    _prefork.append(_Prefork(pid, cmd_w, in_w, out_r))
    return True


def release_prefork() -> None:
    """A pre-forked publisher that no PublisherProcess took (sim_node on the dds wiring publishes
    itself) ends: its command pipe closes empty."""
    while _prefork:
        early = _prefork.pop()
        os.close(early._cmd_w)
        early.stdin.close()
        early.wait(5.0)


class PublisherProcess:
    """(sim_node side) The child process and the pipe to it. :meth:`send` is called by one thread
    (the outbox's); it blocks while the pipe is full, with the GIL released."""

    def __init__(self, node_name: str, namespace: str, domain_id: int, topics: dict[str, str]):
        cmd = [sys.executable, "-m", "sdfc_sim.dds_publisher",
               "--clock", topics["clock"], "--truth", topics["truth"], "--telemetry", topics["telemetry"],
               "--diagnostics", topics["diagnostics"],
               "--ros-args", "-r", f"__node:={node_name}_publisher", "-r", f"__ns:={namespace or '/'}"]
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        env.pop(ENV_SUPERVISOR, None)
        if threading.current_thread() is threading.main_thread():   # (the parent-death signal follows the thread)
            env[ENV_SUPERVISOR] = str(os.getpid())
        self.node_name = f"{node_name}_publisher"
        self.preforked = bool(_prefork)
        if _prefork:     # forked at sim_node's start (prefork): told its command line now
            self._proc = _prefork.pop()
            self._proc.start(cmd[3:], env)
        else:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, bufsize=0)
        self.ready = False
        self._fd = self._proc.stdin.fileno()
        try:
            fcntl.fcntl(self._fd, F_SETPIPE_SZ, PIPE_BYTES)
        except OSError:   # (above /proc/sys/fs/pipe-max-size: the default 64 KiB)
            pass
        self._lock = threading.Lock()
        self.broken = False
        self.records = 0

    @property
    def pid(self) -> int:
        return self._proc.pid

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` [s] for the child's ``ready`` line (its publishers exist); True
        once it came, False after the wait or when the child ended first."""
        if self.ready:
            return True
        if self.broken:
            return False
        fd = self._proc.stdout.fileno()
        end = time.monotonic() + timeout_s
        buf = b""
        while b"\n" not in buf:
            left = end - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return False
            chunk = os.read(fd, 64)
            if not chunk:            # ended before it was ready: nothing will be published
                self.broken = True
                return False
            buf += chunk
        self.ready = buf.startswith(b"ready")
        return self.ready

    def send(self, kind: str, payload) -> bool:
        """Write one record; False (and nothing written from then on) once the child is gone."""
        if self.broken:
            return False
        view = memoryview(encode(kind, payload))
        with self._lock:
            try:
                while view:
                    n = os.write(self._fd, view)
                    view = view[n:]
            except (BrokenPipeError, OSError):
                self.broken = True
                return False
            self.records += 1
        return True

    def close(self, timeout_s: float = 3.0) -> int | None:
        """Close the pipe (the child publishes what is left, then ends) and wait up to ``timeout_s``
        [s]; the child's exit code (None: killed after the wait)."""
        with self._lock:
            try:
                self._proc.stdin.close()
            except OSError:
                pass
        try:
            return self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(1.0)
            return None


def _read_exactly(stream, n: int) -> bytes | None:
    """``n`` bytes from ``stream``; None at a clean end of stream before the first byte."""
    buf = bytearray()
    while len(buf) < n:
        chunk = stream.read(n - len(buf))
        if not chunk:
            if not buf:
                return None
            raise EOFError(f"the stream ended inside a record ({len(buf)} of {n} bytes)")
        buf += chunk
    return bytes(buf)


def read_records(stream):
    """(kind code, payload bytes) from ``stream`` until its end; ValueError for a broken record."""
    count = 0
    while True:
        head = _read_exactly(stream, _HEAD.size)
        if head is None:
            return
        code, n = _HEAD.unpack(head)
        if code not in (CLOCK, TRUTH, TELEMETRY, DIAGNOSTICS):
            raise ValueError(f"record {count}: unknown kind {code}")
        if n > MAX_RECORD_BYTES or (code == CLOCK and n != _TICK.size) or (code in (TRUTH, TELEMETRY) and n % 8):
            raise ValueError(f"record {count}: kind {code} with {n} bytes")
        body = _read_exactly(stream, n)
        if body is None:
            raise EOFError(f"record {count}: the stream ended after its header")
        count += 1
        yield code, body


def main(argv=None) -> int:
    die_with_supervisor()   # gone with sim_node, whatever happens to the pipe
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # a Ctrl-C reaches sim_node too: end with its pipe, publishing all
    argv = sys.argv[1:] if argv is None else argv
    ours = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    ap = argparse.ArgumentParser(prog="sdfc_sim.dds_publisher", description=__doc__.split("\n")[0])
    ap.add_argument("--clock", required=True, help="resolved /clock topic")
    ap.add_argument("--truth", required=True, help="resolved ground-truth topic")
    ap.add_argument("--telemetry", required=True, help="resolved sim telemetry topic")
    ap.add_argument("--diagnostics", required=True, help="resolved /diagnostics topic")
    args = ap.parse_args(ours)
    rclpy.init(args=["dds_publisher"] + argv[len(ours):], signal_handler_options=SignalHandlerOptions.NO)
    code = 0
    node = Node("sim_node_publisher", start_parameter_services=False)
    try:
        pub_clock = node.create_publisher(ClockMsg, args.clock, CLOCK_QOS)
        pub_truth = node.create_publisher(GroundTruth, args.truth, TRUTH_QOS)
        pub_telemetry = node.create_publisher(Float64MultiArray, args.telemetry, TELEMETRY_QOS)
        pub_diag = node.create_publisher(DiagnosticArray, args.diagnostics, DIAGNOSTICS_QOS)
        sys.stdout.write("ready\n")     # (sim_node waits for it before its first tick)
        sys.stdout.flush()
        for code_, body in read_records(sys.stdin.buffer):
            if not rclpy.ok():
                break
            if code_ == CLOCK:
                pub_clock.publish(ClockMsg(clock=time_of_tick(_TICK.unpack(body)[0])))
            elif code_ == DIAGNOSTICS:
                pub_diag.publish(body)      # serialized by sim_node: published as it is
            else:
                data = array.array("d")
                data.frombytes(body)
                if code_ == TRUTH:
                    pub_truth.publish(bus_messages.msg_of_array("ground_truth", data, GroundTruth))
                else:
                    pub_telemetry.publish(Float64MultiArray(data=data))
    except (ValueError, EOFError) as exc:
        print(f"{node.get_name()}: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
