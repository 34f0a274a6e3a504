"""A bounded process exit, and no orphans (ROS-free).

:func:`bounded_teardown`: leave with the intended code when teardown hangs.

Destroying DDS entities can hang inside the middleware on a loaded machine (a known class of Fast
DDS destruction hangs, e.g. eProsima/Fast-DDS#235). A node whose state needs no saving should
then leave with its exit code and say so, instead of waiting for a supervisor's SIGKILL::

    with bounded_teardown(code):
        node.destroy_node()
        rclpy.try_shutdown()

:func:`die_with_supervisor`: a node that ``sdfc bringup``, an experiment or a test started (the
supervisor puts its pid in ``SDFC_SUPERVISOR_PID``) asks the kernel for SIGTERM when the supervisor
dies, so a supervisor killed by SIGKILL, by an unhandled SIGTERM or by a second Ctrl-C in its
clean-up leaves no nodes running (they had their own session: a terminal's Ctrl-C reaches only
the supervisor).

:func:`exit_after_shutdown`: once a signal (or the node itself) has shut the rclpy context down,
the process is gone within ``deadline_s`` whatever hangs, with the exit code it meant to give
and, first, every thread's stack written to stderr (the node's log): where it hung. Both timers
run in C (:mod:`faulthandler`'s watchdog thread, a POSIX timer calling ``_exit``), so they fire
even when a thread holds the GIL in a middleware call that never returns, which a Python timer
cannot (CI saw a driver node outlive SIGINT and SIGTERM, Dec 2026). ``kill -USR1 PID`` writes the
stacks of a running node on demand (:func:`faulthandler.register`).

:func:`sigint_without_keyboard_interrupt`: a SIGINT ends a node through the context that rclpy's
signal handler shuts down (the executor then raises ``ExternalShutdownException`` between
callbacks), not also through a ``KeyboardInterrupt`` that Python raises at whatever bytecode the
main thread is at. That exception, landing inside an object's ``__init__`` (CI, Dec 2026: inside
``rclpy.task.Future.__init__``, in kinematics_node), leaves a half-built object whose ``__del__``
writes a traceback to the log, and it can cut a callback off half-way.
"""
from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import os
import platform
import signal
import sys
import threading
import time

GRACE_S = 4.0   # [s] a healthy rclpy teardown takes milliseconds
SHUTDOWN_DEADLINE_S = 6.0   # [s] from the context's shutdown to the process's exit, at most: below
                            # sdfc bringup's 8 s between SIGINT and SIGTERM
STACKS_BEFORE_S = 0.5       # [s] the stacks are written this long before the deadline's _exit
_stacks_at: list[float] = []   # monotonic time of exit_after_shutdown's stack dump, once armed
                               # (faulthandler keeps one dump_traceback_later: bounded_teardown re-arms it)
ENV_SUPERVISOR = "SDFC_SUPERVISOR_PID"
_PR_SET_PDEATHSIG = 1   # linux/prctl.h


def _leave(code: int, grace_s: float) -> None:
    print(f"{os.path.basename(sys.argv[0])}: the middleware's shutdown did not finish within {grace_s:.0f} s; "
          f"exiting", file=sys.stderr, flush=True)
    os._exit(code)


@contextlib.contextmanager
def bounded_teardown(code: int, grace_s: float = GRACE_S):
    """Run the block; if it has not finished after ``grace_s`` [s], exit the process with ``code``
    (a Python timer that says so; should the GIL be held by the hung call, the C timers of
    :func:`exit_timer` write the stacks and exit with ``code`` ``STACKS_BEFORE_S`` + 0.5 s later)."""
    timer = threading.Timer(grace_s, _leave, args=(code, grace_s))
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(grace_s + STACKS_BEFORE_S, exit=False)
    cancel = exit_timer(code, grace_s + STACKS_BEFORE_S + 0.5)
    try:
        yield
    finally:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()
        cancel()
        if _stacks_at:   # the node's shutdown deadline stands: its stacks too, should the exit itself hang
            faulthandler.dump_traceback_later(max(0.001, _stacks_at[0] - time.monotonic()), exit=False)


# --- a deadline that needs no GIL -------------------------------------------------------------------
class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


class _Sigevent(ctypes.Structure):
    """glibc's struct sigevent (64 bytes) for SIGEV_THREAD: value, signo, notify, function, attribute."""
    _fields_ = [("sigev_value", ctypes.c_void_p), ("sigev_signo", ctypes.c_int), ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p), ("sigev_notify_attributes", ctypes.c_void_p),
                ("_pad", ctypes.c_int * 8)]


_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


def exit_timer(code: int, after_s: float):
    """``_exit(code)`` after ``after_s`` [s] from a thread of the C library's POSIX timer (Linux,
    glibc), which needs neither the GIL nor the interpreter; returns the function that cancels it.

    The timer's notify function is libc's ``_exit`` itself: on the x86-64 and AArch64 Linux ABIs a
    ``union sigval`` argument is passed in the first integer register, where ``_exit`` reads its int.
    Where the timer cannot be created (another libc), :func:`faulthandler.dump_traceback_later` with
    ``exit=True`` is the fallback: the same deadline, exit code 1."""
    libc = ctypes.CDLL(None, use_errno=True)
    try:
        create, settime, delete = libc.timer_create, libc.timer_settime, libc.timer_delete
        exit_fn = ctypes.cast(libc._exit, ctypes.c_void_p).value
    except AttributeError:
        create = None
    if create is None or sys.platform != "linux" or platform.machine() not in ("x86_64", "aarch64"):
        faulthandler.dump_traceback_later(after_s, exit=True)
        return faulthandler.cancel_dump_traceback_later
    ev = _Sigevent(sigev_value=int(code) & 0xFFFFFFFF, sigev_notify=_SIGEV_THREAD, sigev_notify_function=exit_fn)
    tid = ctypes.c_void_p()
    if create(_CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(tid)) != 0:
        faulthandler.dump_traceback_later(after_s, exit=True)
        return faulthandler.cancel_dump_traceback_later
    sec = int(after_s)
    spec = _Itimerspec(it_value=_Timespec(sec, max(1, int((after_s - sec) * 1e9))))
    settime(tid, 0, ctypes.byref(spec), None)
    done = []

    def cancel() -> None:
        if not done:
            done.append(True)
            delete(tid)
    return cancel


def exit_after_shutdown(ok: "callable", code: "callable" = lambda: 0,
                        deadline_s: float = SHUTDOWN_DEADLINE_S, poll_s: float = 0.05) -> None:
    """A node's guard: ``kill -USR1`` writes every thread's stack to stderr; and once ``ok()`` (e.g.
    ``rclpy.ok``) turns False (a SIGINT/SIGTERM, or the node's own shutdown), the process exits with
    ``code()`` (its value as late as this thread could run) within ``deadline_s`` [s] whatever hangs, having written every thread's stack
    ``STACKS_BEFORE_S`` before (see the module docstring). A daemon thread polls ``ok`` every
    ``poll_s`` [s]; a process that exits in time never hears of it."""
    faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)

    def watch() -> None:
        while ok():
            time.sleep(poll_s)
        end = time.monotonic() + deadline_s
        _stacks_at[:] = [end - STACKS_BEFORE_S]
        faulthandler.dump_traceback_later(max(0.001, deadline_s - STACKS_BEFORE_S), exit=False)
        armed = code()
        cancel = exit_timer(armed, deadline_s)
        while time.monotonic() < end - poll_s:    # the code the node means by then (re-armed while we can run)
            time.sleep(poll_s)
            if code() != armed:
                cancel()
                armed = code()
                cancel = exit_timer(armed, max(0.001, end - time.monotonic()))
    threading.Thread(target=watch, name="exit_after_shutdown", daemon=True).start()


def pid_alive(pid: int) -> bool:
    """The process ``pid`` exists and has not died (not a zombie, killed and not yet reaped, nor
    dead); one that exists under another user counts as alive."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] not in (b"Z", b"X")
    except (OSError, IndexError):
        return True


def rclpy_handles_sigint() -> bool:
    """True once rclpy has installed its SIGINT handler (``rclpy.init``'s default options). The
    import is deferred: this module stays ROS-free for whoever does not call it."""
    from rclpy.signals import SignalHandlerOptions, get_current_signal_handlers_options
    return get_current_signal_handlers_options() in (SignalHandlerOptions.ALL, SignalHandlerOptions.SIGINT)


def sigint_without_keyboard_interrupt(handled: "callable" = rclpy_handles_sigint) -> None:
    """Call before ``rclpy.init``: SIGINT's Python-level handler becomes one that raises
    ``KeyboardInterrupt`` only while ``handled()`` is False (no rclpy signal handler installed yet:
    Ctrl-C during the imports still stops the process at once). Once rclpy has installed its handler
    (it chains to this one), a SIGINT only shuts the context down and the node leaves by its
    executor's ``ExternalShutdownException`` or its ``rclpy.ok()`` loop, at a callback boundary.
    A SIGINT during the teardown is then ignored too: :func:`exit_after_shutdown` bounds that."""
    def on_sigint(signum, frame) -> None:
        if not handled():
            raise KeyboardInterrupt
    signal.signal(signal.SIGINT, on_sigint)


def shutting_down(ok: "callable", wait_s: float = 0.5) -> bool:
    """True when ``ok()`` (e.g. ``rclpy.ok``) turns False within ``wait_s`` [s]: a RuntimeError that
    rclpy raised from a message take while a SIGINT/SIGTERM was shutting the context down is then
    the signalled exit, not a failure. (The take can fail a moment before the signal handler has
    finished the shutdown, so ``ok()`` alone, asked at once, may still say True.)"""
    end = time.monotonic() + wait_s
    while True:
        if not ok():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)


def die_with_supervisor(env: dict | None = None) -> str:
    """Linux: SIGTERM to this process when the supervisor named by ``SDFC_SUPERVISOR_PID`` dies
    (prctl PR_SET_PDEATHSIG; the kernel sends it when the thread that started us exits, which is
    why the supervisor sets the variable only when its main thread starts the child). Returns
    what was done, for the start-up log; no variable, or another parent (the variable inherited by
    a grandchild), does nothing."""
    env = os.environ if env is None else env
    want = env.get(ENV_SUPERVISOR, "")
    if not want.isdigit():
        return "no supervisor"
    if not sys.platform.startswith("linux"):
        return "not on Linux: no parent-death signal"
    if os.getppid() != int(want):
        if os.getppid() == 1:              # the supervisor died before we got here
            os.kill(os.getpid(), signal.SIGTERM)
        return f"parent {os.getppid()} is not the supervisor {want}: no parent-death signal"
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return f"prctl(PR_SET_PDEATHSIG) failed: {os.strerror(ctypes.get_errno())}"
    if os.getppid() != int(want):          # it died between the check and prctl
        os.kill(os.getpid(), signal.SIGTERM)
    return "SIGTERM when the supervisor dies"
