"""A pre-imported process that forks a graph's nodes (ROS-free: what it imports, its caller names).

Why: every node of a graph is a Python interpreter of its own, and each one imports rclpy, numpy
and the project before it builds its node, about 0.3-0.5 s of CPU every time; `sdfc bringup`'s
per-joint graph starts twelve of them at once on two cores. The fork server imports each node's
module once, at its start, then forks one child per node on request. (Importing each module at
its first request instead, so that the first processes start while the server imports the
others', gave 2.05-2.32 s to the first tick against 1.22-1.36 s for imports at the start, but in
runs 20 minutes apart on a machine that had slowed meanwhile: not a clean comparison, and no
gain seen, so the simpler order stays.) A child is the same process `ros2 run`
would give (its own pid, session, DDS participant, parameters, log and exit code; its
``sys.argv`` and environment are the command line's), only its imports are already done. The
nodes' own code is unchanged: the child calls the console script's entry point, as the script
would (``sys.exit(main())``).

Safety of the fork: a fork copies only the calling thread, and a lock another thread held stays
locked in the child. The server never initialises rclpy (no DDS threads, no participant to copy);
numpy's OpenBLAS gets ``OPENBLAS_NUM_THREADS=1`` unless the caller set it (no BLAS threads: the
nodes' matrices are 7 x 7); the one library that starts threads at import is LTTng-UST, which the
Jazzy wheels' rcl and rmw load for ros2_tracing (two listener threads waiting for a session
daemon): the server registers its fork handlers (``ust_before_fork`` / ``ust_after_fork_*``, what
LTTng's ``liblttng-ust-fork.so`` wraps ``fork`` with) so its locks are held across the fork and the
child starts its own listeners. Any other thread alive after the imports is refused at start-up.
The objects of the imports are frozen out of the garbage collector (:func:`gc.freeze`) so the
children share their pages instead of copying them on the first collection (they stay frozen in
the children: Python's own advice for fork without exec). What a request's environment cannot
change is what an interpreter reads at its own start: ``sys.path`` (PYTHONPATH), the stdio
buffering (PYTHONUNBUFFERED) and the string hash seed (PYTHONHASHSEED) are the server's, which
the supervisor starts with the children's environment; the children share one hash seed.

Protocol: one Unix SOCK_SEQPACKET socket between the client (:class:`ForkServer`, in the
supervisor) and the server (``python -m sdfc.forkserver --fd N SCRIPT...``); each message one JSON
object:

* ``{"op": "ready"}`` once, when the server has imported the scripts' modules (or
  ``{"op": "error", ...}`` and it exits);
* request ``{"op": "spawn", "argv": [...], "env": {...}}`` with the child's output pipe attached
  as an SCM_RIGHTS file descriptor (the child's stdout and stderr);
* reply ``{"op": "spawned", "pid": N}`` or ``{"op": "error", "message": "...", "fallback": B}``
  (B true: this script is not forked, :class:`NotForked`: start it as a new interpreter), in
  request order;
* event ``{"op": "exit", "pid": N, "code": C}`` when a child ends (``C`` < 0: killed by signal
  ``-C``, as :attr:`subprocess.Popen.returncode`).

The server leaves when the socket closes and its last child has ended. Parent death: the server
asks for SIGTERM when the supervisor dies (:func:`sdfc.process_guard.die_with_supervisor`) and
each child for SIGTERM when the server dies (its ``SDFC_SUPERVISOR_PID`` is the server's), so no
node outlives a killed supervisor.
"""
from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import pathlib
import re
import selectors
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings

from sdfc import process_guard

MAX_MESSAGE = 1 << 20     # [bytes] a request's JSON (argv and environment), at most
ENTRY_LINE = re.compile(r"#\s*EASY-INSTALL-ENTRY-SCRIPT:\s*'([^']+)','([^']+)','([^']+)'")
PIP_IMPORT = re.compile(r"^from ([\w.]+) import (\w+)$", re.MULTILINE)     # pip's console scripts

SERVER_EXIT_UNKNOWN = 255   # returncode of a child whose server died before it reported the child's end


class ForkServerError(RuntimeError):
    """The fork server could not start or could not fork a child."""


class NotForked(ForkServerError):
    """The fork server does not fork this script (not a console script of this interpreter, its
    import failed, or a thread made forking unsafe): start it as a new interpreter."""


# --- the entry point of a console script -----------------------------------------------------------
def _head(path: pathlib.Path) -> str:
    try:
        with open(path, errors="replace") as fh:
            return fh.read(1 << 16)      # (a console script is a few lines; a binary is not read whole)
    except OSError as exc:
        raise ForkServerError(f"{path}: {exc.strerror}") from None


def interpreter_of(script: str | os.PathLike) -> str:
    """The interpreter on the script's ``#!`` line, as written (the kernel's argv[0] for it)."""
    text = _head(pathlib.Path(script))
    first = text.splitlines()[0] if text else ""
    if not first.startswith("#!") or not first[2:].strip():
        raise ForkServerError(f"{script}: not a script (no #! line)")
    return first[2:].strip().split()[0]


def entry_point(script: str | os.PathLike) -> str:
    """``module:function`` that the console script ``script`` runs: colcon's (setuptools') names
    the distribution and the entry point on its ``EASY-INSTALL-ENTRY-SCRIPT`` line and the
    distribution's metadata gives the value; pip's imports the function and calls it. Raises
    ForkServerError when the file is not such a script, or its interpreter is not this one (a
    fork would run it under another Python)."""
    path = pathlib.Path(script)
    text = _head(path)
    interpreter = interpreter_of(path)
    if os.path.realpath(interpreter) != os.path.realpath(sys.executable):
        raise ForkServerError(f"{path}: runs under {interpreter}, not this interpreter {sys.executable}")
    m = ENTRY_LINE.search(text)
    if m is None:
        pip = PIP_IMPORT.search(text)
        if pip is not None and f"sys.exit({pip.group(2)}())" in text:
            return f"{pip.group(1)}:{pip.group(2)}"
        raise ForkServerError(f"{path}: not a console script (neither setuptools' EASY-INSTALL-ENTRY-SCRIPT "
                              f"line nor pip's `from MODULE import FUNCTION` and `sys.exit(FUNCTION())`)")
    dist, group, name = m.groups()
    from importlib.metadata import PackageNotFoundError, distribution
    try:
        eps = [ep for ep in distribution(dist.partition("==")[0]).entry_points
               if ep.group == group and ep.name == name]
    except PackageNotFoundError:
        raise ForkServerError(f"{path}: distribution {dist} is not installed") from None
    if not eps:
        raise ForkServerError(f"{path}: {dist} has no {group} entry point {name}")
    return eps[0].value


def _load(entry: str):
    module, _, attr = entry.partition(":")
    obj = importlib.import_module(module.strip())
    for part in attr.strip().split("."):
        obj = getattr(obj, part)
    return obj


# --- the server ------------------------------------------------------------------------------------
def _send(sock: socket.socket, msg: dict, fds=()) -> None:
    data = json.dumps(msg).encode()
    if fds:
        socket.send_fds(sock, [data], list(fds))
    else:
        sock.send(data)


LTTNG_UST = re.compile(r"/liblttng-ust(-[0-9a-f]{8})?\.so")   # the library, not its -tracepoint helper
LTTNG_LISTENERS = 2   # threads per loaded LTTng-UST: the global and the per-user session daemon's listener
_lttng_hooks: list = []   # (library, sigset buffer): kept alive for the registered handlers


def lttng_fork_hooks(hooked: set) -> int:
    """Register the fork handlers of every LTTng-UST library this process has loaded and that is
    not in ``hooked`` yet (see the module docstring; ``hooked`` gets their paths); returns how
    many are hooked in all."""
    import ctypes
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split()[-1] for line in fh if LTTNG_UST.search(line)} - hooked)
    except OSError:
        return len(hooked)
    for path in paths:
        lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD)
        names = next((n for n in (("lttng_ust_before_fork", "lttng_ust_after_fork_parent", "lttng_ust_after_fork_child"),
                                  ("ust_before_fork", "ust_after_fork_parent", "ust_after_fork_child"))
                      if all(hasattr(lib, f) for f in n)), None)
        if names is None:
            raise ForkServerError(f"{path} has no fork handlers (lttng_ust_before_fork / ust_before_fork)")
        sigset = ctypes.create_string_buffer(1024)     # a sigset_t (128 bytes on Linux), saved across the fork
        before, parent, child = (getattr(lib, f) for f in names)
        os.register_at_fork(before=lambda f=before, b=sigset: f(b), after_in_parent=lambda f=parent, b=sigset: f(b),
                            after_in_child=lambda f=child, b=sigset: f(b))
        _lttng_hooks.append((lib, sigset))
        hooked.add(path)
    return len(hooked)


def warm_up(packages: set[str]) -> dict:
    """Do once here what every node would do lazily at its construction and first log line:
    import the C type support of every ROS interface its modules imported (rclpy does it at the
    first publisher, subscription or service of the type, and the first one also imports
    rosidl_generator_py with its IDL parser), fill :mod:`inspect`'s module-by-file table (rclpy's
    logger looks its caller up at the first line: a ``realpath`` of every loaded module's file) and
    :mod:`linecache` with the source files of ``packages`` (the same look-up reads its caller's
    file). Measured on a driver node: about 0.1 s of its 0.17 s of CPU from rclpy.init to its
    first line. Returns what was done (counts), for the start-up line; does nothing for a process
    that did not import rclpy."""
    import inspect
    import linecache

    done = {"type_supports": 0, "sources": 0}
    if "rclpy" not in sys.modules:
        return done
    for name, module in list(sys.modules.items()):
        if name.rpartition(".")[2] not in ("msg", "srv", "action") or module is None:
            continue
        for attr in dir(module):
            cls = getattr(module, attr, None)
            load = getattr(type(cls), "__import_type_support__", None) if isinstance(cls, type) else None
            if load is not None:
                try:
                    load()
                    done["type_supports"] += 1
                except Exception:    # (best effort: the child then loads it itself, as without the server)
                    pass
    inspect.getmodule(None, __file__ + ".none")   # (a file it does not know: it fills the table for all loaded modules)
    for name, module in list(sys.modules.items()):
        path = getattr(module, "__file__", None)
        if path and name.partition(".")[0] in packages and path.endswith(".py"):
            linecache.getlines(path)
            done["sources"] += 1
    return done


def retitle(argv: list[str], interpreter: str) -> None:
    """The process's command line and name as a new interpreter of ``argv`` has them (ps, top,
    pgrep -f: a fork inherits the server's): setproctitle rewrites the argument area, PR_SET_NAME
    the 15-character name (the script's file name, as the kernel sets it for a script started
    through its #! line). glibc's ``program_invocation_name`` pointed into that area, and rcl
    names a node's log file after it (``rcutils_get_executable_name``): it is pointed at
    ``interpreter`` (the script's #! interpreter, what it is for a script started through that line)."""
    import ctypes

    import setproctitle
    libc = ctypes.CDLL(None)
    names = [ctypes.c_char_p.in_dll(libc, v) for v in ("program_invocation_name", "program_invocation_short_name")]
    _kept[:] = [ctypes.create_string_buffer(v.encode()) for v in (interpreter, os.path.basename(interpreter))]
    setproctitle.setproctitle(" ".join(argv))
    for n, copy in zip(names, _kept):
        ctypes.cast(ctypes.addressof(n), ctypes.POINTER(ctypes.c_void_p))[0] = ctypes.addressof(copy)
    name = os.path.basename(argv[0]).encode()[:15]
    libc.prctl(_PR_SET_NAME, ctypes.c_char_p(name), 0, 0, 0)


_PR_SET_NAME = 15   # linux/prctl.h
_kept: list = []    # the copies program_invocation_name and its short form point at


_forked_child = False   # True in a process the server forked (set before its entry point runs)


def forked_child() -> bool:
    """This process was forked by the fork server and has not started a thread of its own yet
    but LTTng-UST's listeners (whose fork handlers it inherited): it can fork a helper process the
    same way (sim_node's publisher, :func:`sdfc_sim.dds_publisher.prefork`)."""
    return _forked_child and _threads() == 1 + LTTNG_LISTENERS * len(_lttng_hooks)


def _threads() -> int:
    """Threads of this process, the kernel's count (C threads included)."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


class _NoFork(Exception):
    """This script is not forked (the reason): the client starts it as a new interpreter."""


class _Server:
    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.entries: dict[str, str] = {}      # script path -> module:function, imported
        self.interpreters: dict[str, str] = {}  # script path -> its #! interpreter, as written
        self.skipped: dict[str, str] = {}      # script path -> why it is not forked
        self.refused: str | None = None        # why no fork is safe any more
        self.hooked: set[str] = set()          # LTTng-UST libraries whose fork handlers are registered
        self.children: set[int] = set()
        import setproctitle      # the children's retitle: set up here, where it finds the argument
        setproctitle.getproctitle()  # area from the environment's (a child's new environment hides it)

    def prepare(self, script: str) -> str:
        """The entry point of ``script``, its module imported (once), rclpy's lazy loading warmed,
        LTTng's handlers registered, the heap frozen; raises _NoFork (the reason is kept for
        the script's requests)."""
        path = os.path.realpath(script)
        if self.refused:
            raise _NoFork(self.refused)
        if path in self.skipped:
            raise _NoFork(self.skipped[path])
        if path in self.entries:
            return self.entries[path]
        t0 = time.monotonic()
        try:
            entry = entry_point(script)
            _load(entry)                          # the import is the point: every module it pulls in
        except ForkServerError as exc:
            self.skipped[path] = str(exc)
            raise _NoFork(str(exc)) from None
        except Exception as exc:                  # (an import that fails: the node's own error, in the log)
            import traceback
            traceback.print_exc()
            self.skipped[path] = f"{script}: importing {exc.__class__.__name__}: {exc}"
            raise _NoFork(self.skipped[path]) from None
        self.entries[path] = entry
        self.interpreters[path] = interpreter_of(script)
        warmed = warm_up({e.partition(":")[0].partition(".")[0] for e in self.entries.values()} | {"sdfc"})
        lttng = lttng_fork_hooks(self.hooked)
        threads = _threads()
        if threads != 1 + LTTNG_LISTENERS * lttng:
            self.refused = (f"{threads} threads after importing {entry}, {LTTNG_LISTENERS * lttng} of them "
                            f"LTTng-UST's: a fork would copy only the calling one (refused from now on)")
            print(f"fork server: {self.refused}", flush=True)
            raise _NoFork(self.refused)
        gc.collect()
        gc.freeze()
        print(f"fork server: {entry} imported in {time.monotonic() - t0:.2f} s; warmed "
              f"{warmed['type_supports']} interface type supports and {warmed['sources']} source files; "
              f"LTTng-UST fork handlers: {lttng}", flush=True)
        return entry

    def serve(self):
        """Run until the socket closes and the last child ended; returns the child's job
        (argv, entry) in a forked child, None in the server."""
        rd, wr = os.pipe()
        os.set_blocking(wr, False)
        signal.set_wakeup_fd(wr)
        signal.signal(signal.SIGCHLD, lambda signum, frame: None)
        sel = selectors.DefaultSelector()
        sel.register(self.sock, selectors.EVENT_READ, "sock")
        sel.register(rd, selectors.EVENT_READ, "chld")
        open_sock = True
        try:
            while open_sock or self.children:
                for key, _ in sel.select(timeout=1.0):
                    if key.data == "chld":
                        try:
                            os.read(rd, 4096)
                        except BlockingIOError:
                            pass
                    elif open_sock:
                        try:
                            data, fds, _flags, _addr = socket.recv_fds(self.sock, MAX_MESSAGE, 4)
                        except ConnectionResetError:
                            data, fds = b"", []
                        if not data:
                            open_sock = False
                            sel.unregister(self.sock)
                            continue
                        job = self._spawn(data, fds)
                        if job is not None:        # in the child
                            os.close(rd)
                            os.close(wr)
                            sel.close()
                            return job
                self._reap(open_sock)
        finally:
            signal.set_wakeup_fd(-1)
        return None

    def _reap(self, report: bool) -> None:
        while self.children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                self.children.clear()
                return
            if pid == 0:
                return
            self.children.discard(pid)
            code = os.waitstatus_to_exitcode(status)
            if report:
                try:
                    _send(self.sock, {"op": "exit", "pid": pid, "code": code})
                except OSError:
                    pass

    def _spawn(self, data: bytes, fds: list[int]):
        try:
            req = json.loads(data)
            argv = [str(a) for a in req["argv"]]
            env = {str(k): str(v) for k, v in req["env"].items()}
            if req.get("op") != "spawn" or len(fds) != 1 or not argv:
                raise ValueError("a spawn request with an argv and one file descriptor expected")
            entry = self.prepare(argv[0])
        except (ValueError, KeyError, TypeError, IndexError, _NoFork) as exc:
            for fd in fds:
                os.close(fd)
            _send(self.sock, {"op": "error", "message": str(exc), "fallback": isinstance(exc, _NoFork)})
            return None
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            pid = os.fork()
        except OSError as exc:
            os.close(fds[0])
            _send(self.sock, {"op": "error", "message": f"fork: {exc.strerror}"})
            return None
        if pid == 0:
            return self._child(argv, env, entry, self.interpreters[os.path.realpath(argv[0])], fds[0])
        os.close(fds[0])
        self.children.add(pid)
        _send(self.sock, {"op": "spawned", "pid": pid})
        return None

    def _child(self, argv, env, entry, interpreter, out_fd):
        """In the forked child: a session of its own, the output pipe as stdout and stderr, the
        request's environment and argv, the signals as a fresh interpreter has them."""
        server = os.getppid()
        self.sock.close()
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.setsid()
        os.dup2(out_fd, 1)
        os.dup2(out_fd, 2)
        os.close(out_fd)
        if process_guard.ENV_SUPERVISOR in env:     # our parent is the server: die with it (it dies with the supervisor)
            env[process_guard.ENV_SUPERVISOR] = str(server)
        os.environ.clear()
        os.environ.update(env)
        sys.argv = list(argv)
        retitle(argv, interpreter)
        global _forked_child
        _forked_child = True
        return argv, entry      # (the imports' objects stay frozen: no collection copies their pages)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sdfc.forkserver", description=__doc__.split("\n\n")[0])
    p.add_argument("--fd", type=int, required=True, help="the SOCK_SEQPACKET socket to the client")
    p.add_argument("scripts", nargs="*", help="console scripts whose modules to import before it is ready "
                   "(another is imported at its first request)")
    args = p.parse_args(argv)
    sock = socket.socket(fileno=args.fd)
    guard = process_guard.die_with_supervisor()
    try:
        server = _Server(sock)
    except Exception as exc:      # (its own set-up: setproctitle)
        import traceback
        traceback.print_exc()
        msg = f"{type(exc).__name__}: {exc}"
        print(f"fork server: {msg}", flush=True)
        _send(sock, {"op": "error", "message": msg})
        return 2
    t0 = time.monotonic()
    for script in args.scripts:
        try:
            server.prepare(script)
        except _NoFork as exc:
            print(f"fork server: not forked (its requests get a new interpreter): {exc}", flush=True)
    print(f"fork server: pid {os.getpid()}, ready after {time.monotonic() - t0:.2f} s of imports; {guard}", flush=True)
    warnings.filterwarnings("ignore", message=r"This process \(pid=\d+\) is multi-threaded", category=DeprecationWarning)
    _send(sock, {"op": "ready"})
    job = server.serve()
    if job is None:
        return 0
    argv, entry = job
    sys.exit(_load(entry)())


# --- the client ------------------------------------------------------------------------------------
class ForkedProcess:
    """A child of the fork server, with the part of :class:`subprocess.Popen`'s interface the
    supervisor uses: ``pid``, ``stdout`` (text, line-buffered), ``returncode``, ``poll``, ``wait``,
    ``send_signal``, ``terminate``, ``kill``. Signals go through a pidfd (no pid reuse race)."""

    def __init__(self, argv: list[str], pid: int, stdout):
        self.args = argv
        self.pid = pid
        self.stdout = stdout
        self.returncode: int | None = None
        self._ended = threading.Event()
        self._fd_lock = threading.Lock()    # the pidfd is closed once the end is heard
        try:
            self._pidfd = os.pidfd_open(pid)
        except (OSError, AttributeError):
            self._pidfd = None

    def _exited(self, code: int) -> None:
        with self._fd_lock:
            if self.returncode is None:
                self.returncode = code
            if self._pidfd is not None:
                os.close(self._pidfd)
                self._pidfd = None
        self._ended.set()

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if not self._ended.wait(timeout):
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.returncode

    def send_signal(self, sig) -> None:
        with self._fd_lock:
            if self.returncode is not None:
                return
            try:
                if self._pidfd is not None:
                    signal.pidfd_send_signal(self._pidfd, sig)
                else:
                    os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """The supervisor's side: starts ``python -m sdfc.forkserver`` with ``scripts`` imported (its
    output to ``log_path``), then :meth:`spawn` forks a child from it (a script not among them:
    its module is imported at its first request). ``env`` is the
    server's environment (the children get their own with each request)."""

    def __init__(self, log_path, env: dict | None = None, scripts=(), timeout_s: float = 60.0):
        self._sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.log_path = pathlib.Path(log_path)
        env = dict(os.environ if env is None else env)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")     # no BLAS threads in the server (module docstring)
        if threading.current_thread() is threading.main_thread():   # (see process_guard.die_with_supervisor)
            env[process_guard.ENV_SUPERVISOR] = str(os.getpid())
        else:
            env.pop(process_guard.ENV_SUPERVISOR, None)
        self._log = open(self.log_path, "w", buffering=1)
        self.proc = subprocess.Popen([sys.executable, "-m", "sdfc.forkserver", "--fd", str(theirs.fileno()),
                                      *map(str, scripts)],
                                     stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, env=env, pass_fds=[theirs.fileno()],
                                     start_new_session=True)
        theirs.close()
        self._lock = threading.Lock()       # one request and its reply at a time
        self._replies: list[dict] = []
        self._reply = threading.Condition()
        self._children: dict[int, ForkedProcess] = {}
        self._early: dict[int, int] = {}     # exits heard before their spawn reply was handled
        self._closed = False
        self._sock.settimeout(timeout_s)
        try:
            first = json.loads(self._sock.recv(MAX_MESSAGE) or b"{}")
        except (socket.timeout, json.JSONDecodeError, OSError) as exc:
            self.close()
            raise ForkServerError(f"the fork server did not start ({exc}); see {self.log_path}") from None
        if first.get("op") != "ready":
            self.close()
            raise ForkServerError(f"the fork server did not start: {first.get('message', 'no reply')} "
                                  f"(see {self.log_path})")
        self._sock.settimeout(None)
        self._reader = threading.Thread(target=self._read, name="forkserver", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                data = self._sock.recv(MAX_MESSAGE)
            except OSError:
                data = b""
            if not data:
                break
            msg = json.loads(data)
            if msg.get("op") == "exit":
                with self._reply:
                    child = self._children.pop(msg["pid"], None)
                    if child is None:
                        self._early[msg["pid"]] = int(msg["code"])
                if child is not None:
                    child._exited(int(msg["code"]))
            else:
                with self._reply:
                    self._replies.append(msg)
                    self._reply.notify_all()
        with self._reply:                    # the server is gone: its children's ends cannot be heard
            self._closed = True
            orphans = list(self._children.values())
            self._children.clear()
            self._reply.notify_all()
        for child in orphans:
            threading.Thread(target=self._await_orphan, args=(child,), daemon=True).start()

    @staticmethod
    def _await_orphan(child: ForkedProcess) -> None:
        """A child whose server died: it gets SIGTERM from the kernel (parent death); wait for its
        pidfd to say it ended; its code is unknown (SERVER_EXIT_UNKNOWN)."""
        fd = child._pidfd
        if fd is not None:
            sel = selectors.DefaultSelector()
            sel.register(fd, selectors.EVENT_READ)
            sel.select()
            sel.close()
        child._exited(SERVER_EXIT_UNKNOWN)

    def spawn(self, argv: list[str], env: dict) -> ForkedProcess:
        """Fork a child running ``argv`` (argv[0]: a console script of this interpreter) with
        ``env``; its stdout and stderr are the returned process's ``stdout`` pipe. NotForked: the
        server does not fork this script (start it as a new interpreter)."""
        rd, wr = os.pipe()
        try:
            with self._lock:
                with self._reply:
                    if self._closed:
                        raise ForkServerError(f"the fork server has ended (see {self.log_path})")
                _send(self._sock, {"op": "spawn", "argv": list(map(str, argv)), "env": dict(env)}, [wr])
                with self._reply:
                    while not self._replies and not self._closed:
                        self._reply.wait()
                    if not self._replies:
                        raise ForkServerError(f"the fork server ended before it forked {argv[0]} (see {self.log_path})")
                    reply = self._replies.pop(0)
                    if reply.get("op") != "spawned":
                        kind = NotForked if reply.get("fallback") else ForkServerError
                        raise kind(f"the fork server does not fork {argv[0]}: {reply.get('message')}")
                    child = ForkedProcess(list(argv), int(reply["pid"]),
                                          os.fdopen(rd, "r", buffering=1, errors="replace"))
                    rd = None
                    if child.pid in self._early:
                        code = self._early.pop(child.pid)
                    else:
                        code = None
                        self._children[child.pid] = child
            if code is not None:
                child._exited(code)
            return child
        finally:
            os.close(wr)
            if rd is not None:
                os.close(rd)

    def close(self, timeout_s: float = 5.0) -> int | None:
        """Close the socket (the server leaves once its children have) and wait for the server;
        SIGKILL after ``timeout_s``. Its exit code."""
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._sock.close()
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._log.close()
        return self.proc.returncode


if __name__ == "__main__":   # run as sdfc.forkserver, not as __main__: its state (the forked-child flag, the
    from sdfc import forkserver as _module    # LTTng handlers) is then the module the nodes import
    sys.exit(_module.main())
