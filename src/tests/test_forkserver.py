"""sdfc.forkserver: a child forked from the pre-imported server is the process its command line
would give (argv, environment, own session, exit code, signals), its imports already done; the
server refuses what it did not preload; no child outlives a killed server; a Supervisor can start
and stop its children through it."""
import os
import pathlib
import signal
import sys
import textwrap
import time

import pytest

from sdfc import bringup, forkserver
from sdfc.process_guard import ENV_SUPERVISOR, pid_alive

TOY = '''
import os, signal, sys, time
import toy_heavy                       # the "expensive" import: the server did it
from sdfc import process_guard

def main():
    guard = process_guard.die_with_supervisor()
    print("argv", " ".join(sys.argv[1:]), flush=True)
    print("env", os.environ.get("TOY_VALUE", "-"), flush=True)
    print("session", os.getsid(0) == os.getpid(), flush=True)
    print("imported_before", toy_heavy.IMPORTED_IN != os.getpid(), flush=True)
    print("guard", guard, flush=True)
    print("cmdline", open("/proc/self/cmdline").read().rstrip("\\0").replace("\\0", " "), flush=True)
    print("comm", open("/proc/self/comm").read().strip(), flush=True)
    import ctypes
    libc = ctypes.CDLL(None)            # what rcl names a node's log file after: the #! interpreter
    print("invocation", ctypes.c_char_p.in_dll(libc, "program_invocation_name").value.decode(),
          ctypes.c_char_p.in_dll(libc, "program_invocation_short_name").value.decode(), flush=True)
    if sys.argv[1] == "sleep":
        try:
            time.sleep(60)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            return 5
    return int(sys.argv[1]) if sys.argv[1].isdigit() else 0
'''


def _script(path: pathlib.Path, module: str, interpreter: str = sys.executable) -> pathlib.Path:
    """A console script in pip's form for ``module:main``."""
    path.write_text(f"#!{interpreter}\n# -*- coding: utf-8 -*-\nimport re\nimport sys\nfrom {module} import main\n"
                    "if __name__ == '__main__':\n    sys.exit(main())\n")
    path.chmod(0o755)
    return path


@pytest.fixture
def toy(tmp_path):
    (tmp_path / "toy_heavy.py").write_text("import os\nIMPORTED_IN = os.getpid()\n")
    (tmp_path / "toy_node.py").write_text(textwrap.dedent(TOY))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
               PYTHONUNBUFFERED="1")
    return _script(tmp_path / "toy_node", "toy_node"), env


def _lines(proc, timeout_s=30.0):
    proc.wait(timeout_s)
    return dict(line.split(" ", 1) for line in proc.stdout.read().splitlines() if " " in line)


def test_entry_points_of_colcons_and_pips_console_scripts(tmp_path):
    installed = bringup.executable("sdfc_driver", "driver_node")        # colcon's (setuptools') form
    assert forkserver.entry_point(installed) == "sdfc_driver.driver_node:main"
    assert forkserver.entry_point(_script(tmp_path / "a", "pkg.mod")) == "pkg.mod:main"
    (tmp_path / "b").write_text("just text\n")
    with pytest.raises(forkserver.ForkServerError, match="not a script"):
        forkserver.entry_point(tmp_path / "b")
    with pytest.raises(forkserver.ForkServerError, match="not this interpreter"):
        forkserver.entry_point(_script(tmp_path / "c", "pkg.mod", interpreter="/usr/bin/python2"))
    (tmp_path / "d").write_text(f"#!{sys.executable}\nprint('hello')\n")
    with pytest.raises(forkserver.ForkServerError, match="not a console script"):
        forkserver.entry_point(tmp_path / "d")


def test_a_forked_child_is_the_process_its_command_line_gives(toy, tmp_path):
    script, env = toy
    server = forkserver.ForkServer(tmp_path / "server.log", env=env)
    try:
        child_env = dict(env, TOY_VALUE="from-the-request", **{ENV_SUPERVISOR: str(os.getpid())})
        child = server.spawn([str(script), "7", "--ros-args", "-p", "x:=1"], child_env)
        out = _lines(child)
        assert child.returncode == 7 and child.poll() == 7
        assert out["argv"] == "7 --ros-args -p x:=1"
        assert out["env"] == "from-the-request"
        assert out["session"] == "True"                 # its own session, as start_new_session gives
        assert out["imported_before"] == "True"         # the import was the server's
        assert out["guard"] == "SIGTERM when the supervisor dies"   # its parent, the server, is its supervisor
        assert out["cmdline"] == f"{script} 7 --ros-args -p x:=1"   # what ps and pgrep -f show
        assert out["comm"] == "toy_node"
        assert out["invocation"] == f"{sys.executable} {os.path.basename(sys.executable)}"
        other = server.spawn([str(script), "0"], env)
        assert _lines(other)["env"] == "-" and other.returncode == 0   # no variable of the server's leaks
    finally:
        assert server.close() == 0
    log = (tmp_path / "server.log").read_text()
    assert log.count("toy_node:main imported in") == 1      # at its first request (not given at the start), once


def test_signals_reach_the_child_and_its_end_is_reported(toy, tmp_path):
    script, env = toy
    server = forkserver.ForkServer(tmp_path / "server.log", env=env)
    try:
        a = server.spawn([str(script), "sleep"], env)
        b = server.spawn([str(script), "sleep"], env)
        time.sleep(1.0)
        assert a.poll() is None and pid_alive(a.pid)
        with pytest.raises(forkserver.subprocess.TimeoutExpired):
            a.wait(0.1)
        a.send_signal(signal.SIGINT)                   # Python's own SIGINT handling, as in a new interpreter
        assert a.wait(30) == 5 and "interrupted" in a.stdout.read()
        b.kill()
        assert b.wait(30) == -signal.SIGKILL
    finally:
        server.close()


def test_what_the_server_does_not_fork_it_says_why_and_goes_on_serving(toy, tmp_path):
    script, env = toy
    (tmp_path / "bad").write_text("not a script\n")
    (tmp_path / "broken.py").write_text("raise RuntimeError('a broken node module')\n")
    broken = _script(tmp_path / "broken_node", "broken")
    server = forkserver.ForkServer(tmp_path / "server.log", env=env)
    try:
        with pytest.raises(forkserver.NotForked, match=r"bad: not a script"):
            server.spawn([str(tmp_path / "bad")], env)
        with pytest.raises(forkserver.NotForked, match="elsewhere: No such file"):
            server.spawn([str(tmp_path / "elsewhere"), "0"], env)
        with pytest.raises(forkserver.NotForked, match="importing RuntimeError: a broken node module"):
            server.spawn([str(broken)], env)
        assert server.spawn([str(script), "3"], env).wait(30) == 3      # and goes on serving
    finally:
        server.close()
    assert "RuntimeError: a broken node module" in (tmp_path / "server.log").read_text()   # its traceback


def test_a_thread_alive_after_an_import_ends_the_forking(toy, tmp_path):
    script, env = toy
    (tmp_path / "toy_threaded.py").write_text("import threading, time\n"
                                             "threading.Thread(target=time.sleep, args=(60,), daemon=True).start()\n"
                                             "def main():\n    return 0\n")
    threaded = _script(tmp_path / "toy_threaded", "toy_threaded")
    server = forkserver.ForkServer(tmp_path / "server.log", env=env)
    try:
        assert server.spawn([str(script), "0"], env).wait(30) == 0
        with pytest.raises(forkserver.NotForked, match="2 threads after importing toy_threaded:main.*refused"):
            server.spawn([str(threaded)], env)
        with pytest.raises(forkserver.NotForked, match="refused from now on"):
            server.spawn([str(script), "0"], env)         # nor any other, once a thread is alive
    finally:
        server.close()


def test_no_child_outlives_a_killed_server(toy, tmp_path):
    script, env = toy
    server = forkserver.ForkServer(tmp_path / "server.log", env=env)
    child = server.spawn([str(script), "sleep"], dict(env, **{ENV_SUPERVISOR: str(os.getpid())}))
    first = [child.stdout.readline() for _ in range(8)]    # it is up, and asked for the parent-death signal
    assert "guard SIGTERM when the supervisor dies\n" in first
    server.proc.kill()                                 # the server dies; the kernel sends the child SIGTERM
    assert child.wait(30) == forkserver.SERVER_EXIT_UNKNOWN
    assert not pid_alive(child.pid)
    with pytest.raises(forkserver.ForkServerError, match="has ended"):
        server.spawn([str(script), "0"], env)
    server.close()


def test_a_supervisor_starts_and_stops_its_children_through_the_server(toy, tmp_path):
    """Forked where the server forks the executable, a new interpreter where not."""
    script, env = toy
    plain = [sys.executable, "-c", "import signal, time\n"     # (SIGINT may be ignored where the test runs)
                                   "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
                                   "print('up', flush=True)\ntry:\n    time.sleep(60)\n"
                                   "except KeyboardInterrupt:\n    raise SystemExit(6)"]
    specs = [bringup.ProcessSpec("one", [str(script), "sleep"], bringup.RANK_SIM),
             bringup.ProcessSpec("two", [str(script), "sleep"], bringup.RANK_NODES),
             bringup.ProcessSpec("three", plain, bringup.RANK_NODES)]
    echoed = []
    sup = bringup.Supervisor(specs, tmp_path / "logs", env=env, echo=lambda n, line: echoed.append(line),
                             fork_server=True)
    sup.start()
    deadline = time.monotonic() + 30
    while not all(c.ready.is_set() for c in sup.children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sorted(sup.alive()) == ["one", "three", "two"]
    kinds = {c.spec.name: type(c.proc).__name__ for c in sup.children}
    assert kinds == {"one": "ForkedProcess", "two": "ForkedProcess", "three": "Popen"}
    assert any("[WARN]" in line and "not a script" in line and "a new interpreter" in line for line in echoed)
    assert sup.stop() == {"one": 5, "two": 5, "three": 6}   # SIGINT in rank order, each its own code
    assert "interrupted" in (tmp_path / "logs" / "one.log").read_text()
    assert (tmp_path / "logs" / "fork_server.log").is_file() and sup._server is None


def test_a_supervisor_whose_fork_server_cannot_start_starts_new_interpreters(toy, tmp_path):
    script, env = toy
    shadow = tmp_path / "shadow" / "sdfc"          # an sdfc package that cannot be imported, first on the path
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError('no sdfc here')\n")
    env = dict(env, PYTHONPATH=os.pathsep.join([str(shadow.parent), env["PYTHONPATH"]]))
    echoed = []
    sup = bringup.Supervisor([bringup.ProcessSpec("t", [str(script), "3"], bringup.RANK_NODES)], tmp_path / "logs",
                             env=env, echo=lambda n, line: echoed.append(line), fork_server=True)
    sup.start()
    assert type(sup.children[0].proc).__name__ == "Popen" and not sup.fork_server
    assert any("no fork server" in line and "did not start" in line for line in echoed)
    assert sup.children[0].proc.wait(30) == 1             # it ran, as a new interpreter, in that environment
    assert sup.stop() == {"t": 1}
    assert "no sdfc here" in (tmp_path / "logs" / "t.log").read_text()
