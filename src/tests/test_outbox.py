"""sdfc.outbox: the tick threads' hand-over to a plain publishing thread."""
from __future__ import annotations

import threading
import time

from sdfc.outbox import Outbox


def _wait(cond, timeout=5.0):
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.001)


def test_drains_in_its_own_thread_on_trigger_and_coalesces():
    drained, threads, calls = [], set(), []
    box = []
    gate = threading.Event()

    def drain():
        calls.append(1)
        threads.add(threading.current_thread().name)
        gate.wait()
        while box:
            drained.append(box.pop(0))

    ob = Outbox(drain, name="test_outbox")
    box.append(1)
    ob.trigger()
    for i in range(2, 50):       # while the first drain is held: one more drain, not 48
        box.append(i)
        ob.trigger()
    gate.set()
    _wait(lambda: len(drained) == 49)
    assert drained == list(range(1, 50)) and threads == {"test_outbox"}
    assert 1 <= len(calls) <= 2, len(calls)   # 49 triggers, at most two drains
    ob.stop()


def test_stop_drains_what_is_queued_then_ends_the_thread():
    drained, box = [], []
    ob = Outbox(lambda: drained.extend(box.pop(0) for _ in range(len(box))), name="test_outbox_stop")
    box += ["a", "b"]            # queued, never triggered
    ob.stop(timeout_s=2.0)
    assert drained == ["a", "b"]
    assert not any(t.name == "test_outbox_stop" for t in threading.enumerate())


def test_an_error_in_a_drain_is_reported_and_the_thread_keeps_draining():
    errors, calls = [], []

    def drain():
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("publisher gone")

    ob = Outbox(drain, name="test_outbox_err", on_error=errors.append)
    ob.trigger()
    _wait(lambda: errors)
    ob.trigger()
    _wait(lambda: len(calls) >= 2)
    assert [str(e) for e in errors] == ["publisher gone"]
    ob.stop()
