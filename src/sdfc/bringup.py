"""`sdfc bringup`: the whole ROS graph as separate processes, as a launch file would start it.

ROS-free (no rclpy here): this module builds the command lines of the nodes and supervises the
processes. The graph (docs/INTERFACES.md):

  sim_node            sdfc_sim         simulated arm, /clock, sensor frames, ground truth
  driver_bus          sdfc_driver      one driver_node with all seven joints (bus layout, default)
  driver_J1..J7       sdfc_driver      or one driver_node per joint (per-joint layout)
  kinematics_node     sdfc_controller  M_k, G_k every 20 ms
  trajectory_node     sdfc_controller  setpoints(k) per tick
  joint_state_node    sdfc_controller  /joint_states, /robot_description
  robot_state_node    sdfc_controller  /tf, /tf_static from the URDF and /joint_states (for RViz)
  model_feedforward_node
                      sdfc_controller  optional (--compensator model): the rigid-body current
                                       feedforward per tick, which the drivers add in place of
                                       the SDFC (their current_feedforward: true)
  bag_recorder        sdfc_controller  optional (--record DIR)

Compensators (sdfc.compensators): sdfc (default), none (every joint's sdfc_enabled false),
model (above), sdfc-paper (the paper's system: the paper profile's firmware fields as per-joint
parameters ``-p <J>.<field>:=<value>`` and its gains file through ``sdfc_gains_file``).

Each node gets its package's params file (install/<pkg>/share/<pkg>/config/*.yaml, else the
source tree's config/) with ``--ros-args --params-file``, ``use_sim_time:=true`` (not sim_node and
the drivers: they keep time by the tick and stamp with it; sim_node publishes /clock), and the
environment with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. Lock-step by default (the sim
steps when every duty of the tick is in); ``--realtime`` runs the sim on the wall clock at
1 kHz and lets the drivers use the newest dynamics instead of waiting for them.

Start order: lock-step, every node but trajectory_node at once, and when each has printed its
first line (its node is built) and a settle time has passed, trajectory_node (nothing can happen
at tick 0 before its setpoints(0), so every one-shot message of tick 0 finds its subscribers).
Real time on the shm wiring: every node at once; the sim holds its first tick until every joint's
driver has attached to the harness (``realtime_start_wait_s``), so the physics starts with its
drivers and the start-ups overlap. Real time on the dds wiring: sim_node last, as trajectory_node
in lock-step.

Processes: each child is forked from a fork server (:mod:`sdfc.forkserver`, ``<run dir>/fork_server.log``)
that has imported the nodes' modules: the same separate processes, command lines and logs as new
interpreters, without twelve interpreters importing rclpy at once (``--no-fork-server``: new
interpreters, as `ros2 run` starts them).

Supervision: every child's output goes to ``<run dir>/<name>.log``; warnings, errors and each
node's first line are echoed with a ``[name]`` prefix. One Ctrl-C (SIGINT) or SIGTERM stops
the graph: SIGINT to the sim first (the arm is not left driven by a half-stopped graph), then
to the drivers and controller nodes, the recorder last; SIGTERM, then SIGKILL, to any that
outlive the timeouts (SIGUSR1 just before SIGKILL: the project's nodes write every thread's stack
into their log, and bringup prints the end of it). Each node also ends itself within 6 s of the
signal whatever hangs (:func:`sdfc.process_guard.exit_after_shutdown`). A child that exits on its own is reported (name, exit code, the last
lines of its log) and brings the rest to the same safe stop; the exit code is then 1. A clean
stop on request exits 0 when every child exited 0.
"""
from __future__ import annotations

import argparse
import itertools
import collections
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace as dataclass_replace

from sdfc import bus, compensators, process_guard
from sdfc.description import JOINTS
from sdfc.errors import BringupError, ConfigError

SOURCE_ROOT = pathlib.Path(__file__).resolve().parents[2]
WIRINGS = ("shm", "dds")
LAYOUTS = ("bus", "per-joint")
COMPENSATORS = compensators.COMPENSATORS
# stop rank: lower ranks are stopped first and waited for before the next rank is signalled
RANK_SIM, RANK_NODES, RANK_RECORDER = 0, 1, 2
IMPORTANT = re.compile(r"\[(WARN|ERROR|FATAL)\]|Traceback|Error|error:|exception", re.IGNORECASE)
TAIL_LINES = 15
STOP_TAIL_LINES = 60      # log lines shown for a child that did not stop cleanly
STACK_DUMP_WAIT_S = 0.3   # [s] between SIGUSR1 (a node writes its threads' stacks) and SIGKILL


# --- where the executables and params files are --------------------------------------------------
def package_prefix(pkg: str) -> pathlib.Path:
    """Install prefix of ament package ``pkg``: the first AMENT_PREFIX_PATH entry that indexes it,
    else this checkout's install/<pkg>. Raises BringupError when neither exists."""
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry and (pathlib.Path(entry) / "share/ament_index/resource_index/packages" / pkg).exists():
            return pathlib.Path(entry)
    local = SOURCE_ROOT / "install" / pkg
    if (local / "share" / pkg).is_dir():
        return local
    raise BringupError(f"package {pkg} is not installed (not in AMENT_PREFIX_PATH, no {local}); "
                       f"run `bash tools/setup.sh` and `source env.sh`")


def executable(pkg: str, exe: str) -> pathlib.Path:
    """``<prefix>/lib/<pkg>/<exe>``, what `ros2 run pkg exe` would start."""
    path = package_prefix(pkg) / "lib" / pkg / exe
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise BringupError(f"{pkg}: executable {path} is missing; rebuild the package with colcon "
                           f"(see README, 'Set-up')")
    return path


def params_file(pkg: str, name: str) -> pathlib.Path:
    """The package's installed params file config/<name>, else the source tree's."""
    try:
        installed = package_prefix(pkg) / "share" / pkg / "config" / name
        if installed.is_file():
            return installed
    except BringupError:
        pass
    source = SOURCE_ROOT / pkg / "config" / name
    if source.is_file():
        return source
    raise BringupError(f"{pkg}: params file config/{name} not found (installed or in {SOURCE_ROOT / pkg})")


# --- the graph --------------------------------------------------------------------------------------
@dataclass
class ProcessSpec:
    """One child process: ``name`` (log file stem), its argv, its stop rank and start stage."""

    name: str
    argv: list[str]
    rank: int = RANK_NODES
    stage: int = 0


@dataclass
class GraphOptions:
    """What `sdfc bringup` and the ROS-mode experiments start.

    ``seed`` None keeps sim.yaml's; ``gains_path`` None gives the drivers' default (the committed
    tuned gains, else Table 6 in SI; ``"table6"``: Table 6); ``sdfc_enabled`` False switches the
    SDFC off in every joint (compensator ``none``); ``firmware`` sets firmware fields on every
    joint, ``-p <J>.<field>:=<value>`` (compensator ``sdfc-paper``: the paper profile);
    ``model_feedforward`` True adds model_feedforward_node and sets the drivers'
    ``current_feedforward: true`` (compensator ``model``, with ``sdfc_enabled`` False);
    ``hold_at_tick`` (lock-step) makes the sim wait at that tick until the parameter is raised;
    ``max_ticks`` > 0 makes the sim stop and exit after that many ticks; ``plant_file``: a plant
    file merged over sim.yaml's plant (the sim's ``plant_file``, as an absolute path); ``wiring``: the motors'
    wires, ``shm`` (shared memory, sdfc.wiring) or ``dds`` (a topic per tick); ``extra`` adds
    ``-p name:=value`` arguments per process name; ``compose`` True runs the driver nodes in one
    process and the controller nodes in another (``node_container``: the same nodes, names,
    parameters and topics, one interpreter each group instead of one per node); ``fork_server``
    True (default) has the Supervisor fork every process from one that imported their modules
    (:mod:`sdfc.forkserver`: the same processes, command lines and logs, a shorter start-up);
    False starts a new interpreter for each, as `ros2 run` does.
    """

    realtime: bool = False
    driver_layout: str = "bus"
    keyframe: str = "home"
    seed: int | None = None
    gains_path: str | None = None
    sdfc_enabled: bool = True
    model_feedforward: bool = False
    firmware: dict = field(default_factory=dict)
    record_dir: str | None = None
    storage: str = "mcap"
    max_ticks: int = 0
    hold_at_tick: int | None = None
    wiring: str = "shm"
    wiring_name: str | None = None
    robot_state: bool = True
    plant_file: str | None = None
    extra: dict = field(default_factory=dict)
    compose: bool = False
    fork_server: bool = True

    def wires(self) -> str:
        """The motors' wires this graph uses: ``shm`` unless asked for ``dds`` or the model
        compensator runs (its feedforward is a per-tick message that needs the DDS wiring)."""
        return "dds" if self.model_feedforward else self.wiring


def _p(name: str, value) -> list[str]:
    if isinstance(value, bool):
        value = "true" if value else "false"
    elif isinstance(value, (list, tuple)):
        value = "[" + ",".join(str(v) for v in value) + "]"
    return ["-p", f"{name}:={value}"]


_HARNESS_COUNT = itertools.count()


def _unique_harness_name() -> str:
    """``sdfc_<domain>_<pid>_<n>``: unique on this machine for each graph this process starts."""
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    return f"sdfc_{domain}_{os.getpid()}_{next(_HARNESS_COUNT)}"


NO_SIM_TIME = ("sim_node", "driver_node")   # they keep time by the tick: no /clock subscription
CONTAINER_KINDS = {"driver_node": ("drivers", "driver"), "joint_state_node": ("controllers", "joint_state"),
                   "kinematics_node": ("controllers", "kinematics"), "trajectory_node": ("controllers", "trajectory"),
                   "robot_state_node": ("controllers", "robot_state"),
                   "model_feedforward_node": ("controllers", "model_feedforward")}
"""``compose``: executable -> (container process, node kind of sdfc_controller.node_container)."""


def graph_specs(opts: GraphOptions) -> list[ProcessSpec]:
    """The processes of the graph; stage 1 (started last): trajectory_node in lock-step, the sim
    in real time on the dds wiring, none in real time on the shm wiring (the module docstring)."""
    if opts.driver_layout not in LAYOUTS:
        raise BringupError(f"driver layout must be one of {', '.join(LAYOUTS)}, got {opts.driver_layout!r}")
    sim_cfg = params_file("sdfc_sim", "sim.yaml")
    drv_cfg = params_file("sdfc_driver", "driver.yaml")
    ctl_cfg = params_file("sdfc_controller", "controller.yaml")
    sim_time = _p("use_sim_time", True)

    def own_args(exe, name, args):
        out = list(args)
        for key, value in opts.extra.get(name, {}).items():
            out += _p(key, value)
        if exe == "driver_node":   # extra["driver_node"]: parameters for every driver node
            for key, value in opts.extra.get("driver_node", {}).items():
                out += _p(key, value)
        return out

    composed: dict[str, list] = {"drivers": [], "controllers": []}   # (kind, node ROS args) per container

    def node(pkg, exe, cfg, name, args, rank=RANK_NODES):
        # (lock-step, and real time on dds: trajectory_node stays a process of its own, started last)
        alone = exe == "trajectory_node" and not (opts.realtime and opts.wires() == "shm")
        if opts.compose and exe in CONTAINER_KINDS and not alone:
            group, kind = CONTAINER_KINDS[exe]
            remap = ["-r", f"__node:={bus.driver_node_name(args)}"] if exe == "driver_node" else []
            composed[group].append((kind, cfg, remap + own_args(exe, name, args)))
            return None
        # sim_node is the clock: on sim time it would take its own /clock back through DDS at 100 Hz
        # (measured: a fifth of a core of its executor, and the GIL its tick thread waits for); a
        # driver's time is its frames' tick (~3 % of a core each for a /clock it never reads)
        clock = [] if exe in NO_SIM_TIME else sim_time
        argv = [str(executable(pkg, exe)), "--ros-args", "--params-file", str(cfg), *clock,
                *own_args(exe, name, args)]
        return ProcessSpec(name, argv, rank)

    specs = []
    if opts.record_dir:
        specs.append(node("sdfc_controller", "bag_recorder", ctl_cfg, "bag_recorder",
                          _p("path", opts.record_dir) + _p("storage", opts.storage), RANK_RECORDER))
    specs.append(node("sdfc_controller", "joint_state_node", ctl_cfg, "joint_state_node", []))
    if opts.robot_state:   # /tf for RViz; the ROS-mode experiments leave it out (not on their path)
        specs.append(node("sdfc_controller", "robot_state_node", ctl_cfg, "robot_state_node", []))
    specs.append(node("sdfc_controller", "kinematics_node", ctl_cfg, "kinematics_node", []))
    traj_args = _p("initial_posture", opts.keyframe)
    if opts.wires() == "dds":   # tick k on sensor_frames(k), setpoints(k) per tick for the drivers
        traj_args += _p("lockstep", True) + _p("publish_setpoints", True)
    specs.append(node("sdfc_controller", "trajectory_node", ctl_cfg, "trajectory_node", traj_args))
    if opts.model_feedforward:
        ff_args = _p("initial_posture", opts.keyframe)
        if opts.realtime:
            ff_args += _p("lockstep", False)   # free-running: from the newest driver state
        if opts.gains_path:
            ff_args += _p("sdfc_gains_file", str(opts.gains_path))
        specs.append(node("sdfc_controller", "model_feedforward_node", ctl_cfg, "model_feedforward_node", ff_args))
    wires = opts.wires()
    if wires not in WIRINGS:
        raise BringupError(f"wiring must be one of {', '.join(WIRINGS)}, got {wires!r}")
    # a harness of its own for every graph this process starts: a graph left running elsewhere on
    # the same domain cannot take its wires (a name the user chose is kept)
    harness = opts.wiring_name or _unique_harness_name()
    groups = [("driver_bus", list(JOINTS))] if opts.driver_layout == "bus" else [(f"driver_{j}", [j]) for j in JOINTS]
    for name, joints in groups:
        args = _p("joints", joints) if len(joints) > 1 else _p("joint", joints[0])
        args += _p("initial_keyframe", opts.keyframe) + _p("wiring", wires)
        if wires == "shm":
            args += _p("wiring_name", harness)
        if opts.gains_path:
            args += _p("sdfc_gains_file", str(opts.gains_path))
        if opts.realtime and wires == "dds":
            args += _p("wait_for_dynamics", False)  # free-running: use the newest M_k, G_k (shm: from the frame's mode)
        if opts.model_feedforward:
            args += _p("current_feedforward", True)
            if opts.realtime:
                args += _p("wait_for_feedforward", False)  # free-running: hold the newest, then 0 A
        for j in joints:
            for key, value in opts.firmware.items():
                if key != "sdfc_enabled":
                    args += _p(f"{j}.{key}", value)
            if not opts.sdfc_enabled:
                args += _p(f"{j}.sdfc_enabled", False)
        specs.append(node("sdfc_driver", "driver_node", drv_cfg, name, args))
    sim_args = _p("mode", "realtime" if opts.realtime else "lockstep") + _p("keyframe", opts.keyframe)
    sim_args += _p("wiring", wires)
    if wires == "shm":
        sim_args += _p("wiring_name", harness)
    if wires == "dds":
        sim_args += _p("ground_truth_every_ticks", 1)   # the DDS graph's recorders want every tick
    if opts.seed is not None:
        sim_args += _p("seed", int(opts.seed))
    if opts.plant_file:   # absolute: the sim's working directory is not the caller's
        sim_args += _p("plant_file", str(pathlib.Path(opts.plant_file).resolve()))
    if opts.max_ticks:
        sim_args += _p("max_ticks", int(opts.max_ticks))
    if opts.hold_at_tick is not None:
        sim_args += _p("hold_at_tick", int(opts.hold_at_tick))
    specs.append(node("sdfc_sim", "sim_node", sim_cfg, "sim_node", sim_args, RANK_SIM))
    for group, entries in composed.items():     # compose: one node_container per group
        if entries:
            cfgs = list(dict.fromkeys(str(cfg) for _, cfg, _ in entries))
            argv = [str(executable("sdfc_controller", "node_container")), "--ros-args"]
            for cfg in cfgs:
                argv += ["--params-file", cfg]
            argv += [*([] if group == "drivers" else sim_time), "--"]
            for kind, _, args in entries:
                argv += ["--node", kind, *args]
            specs.append(ProcessSpec(group, argv, RANK_NODES))
    specs = [sp for sp in specs if sp is not None]
    # real time on the shm wiring: one stage, the sim holds its first tick until every joint's driver
    # has attached (realtime_start_wait_s) and its start-up overlaps the others'
    last = None if opts.realtime and wires == "shm" else "sim_node" if opts.realtime else "trajectory_node"
    for spec in specs:
        spec.stage = 1 if spec.name == last else 0
    # the sim first in its stage: the harness it creates and its publisher process are on every
    # other node's path to the first tick (a forked sim starts while the server imports the rest)
    return sorted(specs, key=lambda sp: (sp.stage, sp.name != "sim_node"))


def child_environment(domain_id: int | None = None) -> dict:
    """The children's environment: ours, loopback discovery, unbuffered Python output."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    return env


# --- supervision -----------------------------------------------------------------------------------
@dataclass
class Exit:
    """A child that ended: name, exit code (negative: killed by that signal), its log's tail."""

    name: str
    code: int
    log_path: pathlib.Path
    tail: list[str]

    def describe(self) -> str:
        how = f"killed by signal {-self.code}" if self.code < 0 else f"exit code {self.code}"
        lines = "\n".join(f"    {line}" for line in self.tail) or "    (no output)"
        return f"{self.name} ended ({how}); last lines of {self.log_path}:\n{lines}"


def _popen(argv: list[str], env: dict) -> subprocess.Popen:
    """A child as `ros2 run` starts it: a new interpreter, its own session, output to a pipe."""
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=env, start_new_session=True, text=True, errors="replace", bufsize=1)


class _Child:
    def __init__(self, spec: ProcessSpec, log_path: pathlib.Path, env: dict, echo, restarted: bool = False,
                 spawn=_popen):
        self.spec = spec
        self.log_path = log_path
        self.tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self.ready = threading.Event()   # set on the first line of output (the node is built)
        self._echo = echo
        self._log = open(log_path, "a" if restarted else "w", buffering=1)
        self._log.write(("--- restarted ---\n" if restarted else "") + "$ " + " ".join(spec.argv) + "\n")
        env = dict(env)
        if threading.current_thread() is threading.main_thread():   # (see process_guard.die_with_supervisor)
            env[process_guard.ENV_SUPERVISOR] = str(os.getpid())
        else:
            env.pop(process_guard.ENV_SUPERVISOR, None)
        self.proc = spawn(spec.argv, env)
        self._pump = threading.Thread(target=self._read, name=f"log:{spec.name}", daemon=True)
        self._pump.start()

    def _read(self) -> None:
        first = True
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self._log.write(line + "\n")
            self.tail.append(line)
            if first or IMPORTANT.search(line):
                self._echo(self.spec.name, line)
            first = False
            self.ready.set()
        self.ready.set()

    def finish(self) -> None:
        self._pump.join(timeout=2.0)
        self._log.close()

    def signal(self, sig) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass


def _stderr_echo(name: str, line: str) -> None:
    sys.stderr.write(f"[{name}] {line}\n")
    sys.stderr.flush()


class Supervisor:
    """Starts ``specs`` as child processes and stops them in rank order (see module docstring).

    ``finish_on``: names whose exit with code 0 ends the run normally (e.g. the sim after
    ``max_ticks``); any other exit of a child is a death.
    """

    def __init__(self, specs: list[ProcessSpec], run_dir, env: dict | None = None, echo=_stderr_echo,
                 finish_on: frozenset = frozenset(), sigint_timeout_s: float = 8.0,
                 sigterm_timeout_s: float = 3.0, fork_server: bool = False):
        self.specs = list(specs)
        self.fork_server = fork_server      # fork the children from one pre-imported process (sdfc.forkserver)
        self._server = None
        self.run_dir = pathlib.Path(run_dir)
        self.env = env if env is not None else child_environment()
        self.echo = echo
        self.finish_on = frozenset(finish_on)
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self.children: list[_Child] = []
        self.exits: dict[str, Exit] = {}
        self.stopping = False

    def start(self, only=None) -> None:
        """Start the specs (or just those named in ``only``) in order, without waiting."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        spawn = self._spawner()
        for spec in self.specs:
            if only is not None and spec.name not in only:
                continue
            self.children.append(_Child(spec, self.run_dir / f"{spec.name}.log", self.env, self.echo, spawn=spawn))
        self._write_graph()

    def start_staged(self, stop_event: threading.Event | None = None, ready_timeout_s: float = 60.0,
                     settle_s: float = 1.0) -> bool:
        """Start stage by stage: each stage once the previous one's children have all printed
        their first line, plus ``settle_s`` for discovery. False if a child ended or
        ``stop_event`` was set meanwhile (nothing more is started)."""
        for stage in sorted({sp.stage for sp in self.specs}):
            if stage > 0:
                end = time.monotonic() + ready_timeout_s
                while not all(c.ready.is_set() for c in self.children):
                    if any(c.proc.poll() is not None for c in self.children) or \
                            (stop_event is not None and stop_event.is_set()):
                        return False
                    if time.monotonic() > end:
                        slow = [c.spec.name for c in self.children if not c.ready.is_set()]
                        self.echo("bringup", f"{', '.join(slow)} silent after {ready_timeout_s:.0f} s: going on")
                        break
                    time.sleep(0.05)
                if stop_event is not None and stop_event.wait(settle_s):
                    return False
            self.start(only={sp.name for sp in self.specs if sp.stage == stage})
        return True

    def _spawner(self):
        """How a child starts: a new interpreter (`ros2 run`'s way), or forked from the fork server,
        which is started at the first call with every spec's executable imported. A script the server does not fork, or a server that
        could not start, gets a new interpreter (a WARN line on the echo, the reason in
        fork_server.log)."""
        if not self.fork_server:
            return _popen
        from sdfc import forkserver
        if self._server is None:
            try:
                self._server = forkserver.ForkServer(self.run_dir / "fork_server.log", env=self.env,
                                                     scripts=list(dict.fromkeys(sp.argv[0] for sp in self.specs)))
            except forkserver.ForkServerError as exc:
                self.echo("bringup", f"[WARN] no fork server ({exc}): every process a new interpreter")
                self.fork_server = False
                return _popen
        server = self._server

        def spawn(argv, env):
            try:
                return server.spawn(argv, env)
            except forkserver.NotForked as exc:
                self.echo("bringup", f"[WARN] {exc}: a new interpreter")
                return _popen(argv, env)
            except forkserver.ForkServerError as exc:
                raise BringupError(str(exc)) from None
        return spawn

    def _write_graph(self) -> None:
        info = [{"name": c.spec.name, "pid": c.proc.pid, "argv": c.spec.argv, "log": str(c.log_path),
                 "exit_code": c.proc.returncode} for c in self.children]
        (self.run_dir / "graph.json").write_text(json.dumps(info, indent=2))

    def child(self, name: str) -> _Child:
        for c in self.children:
            if c.spec.name == name:
                return c
        raise KeyError(name)

    def restart(self, name: str, sig=signal.SIGINT, timeout_s: float = 10.0) -> Exit:
        """Stop child ``name`` with ``sig`` (SIGKILL after ``timeout_s``) and start it again with the
        same command line, its output appended to the same log; the old run's Exit."""
        old = self.child(name)
        old.signal(sig)
        try:
            old.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            old.signal(signal.SIGKILL)
            old.proc.wait()
        old.finish()
        ex = Exit(name, old.proc.returncode, old.log_path, list(old.tail))
        self.children[self.children.index(old)] = _Child(old.spec, old.log_path, self.env, self.echo, restarted=True,
                                                         spawn=self._spawner())
        self.exits.pop(name, None)
        self._write_graph()
        return ex

    def poll(self) -> Exit | None:
        """The first child found ended since the last call (recorded in ``exits``), else None."""
        for c in self.children:
            if c.spec.name not in self.exits and c.proc.poll() is not None:
                c.finish()
                ex = Exit(c.spec.name, c.proc.returncode, c.log_path, list(c.tail))
                self.exits[ex.name] = ex
                return ex
        return None

    def alive(self) -> list[str]:
        return [c.spec.name for c in self.children if c.proc.poll() is None]

    def stop(self, fast: threading.Event | None = None) -> dict[str, int]:
        """Stop every child, sim first, then the nodes, the recorder last; returns exit codes.

        Per rank: SIGINT, wait ``sigint_timeout_s``; SIGTERM, wait ``sigterm_timeout_s``; SIGKILL.
        ``fast`` set (a second Ctrl-C) skips the waiting. Called from the main thread with Python's
        default SIGINT handler (an experiment, a test), a Ctrl-C meanwhile sets ``fast`` instead of
        raising KeyboardInterrupt out of the clean-up (which left the nodes running)."""
        fast = fast if fast is not None else threading.Event()
        shield = (threading.current_thread() is threading.main_thread()
                  and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
        previous = signal.signal(signal.SIGINT, lambda signum, frame: fast.set()) if shield else None
        try:
            return self._stop(fast)
        finally:
            if shield:
                signal.signal(signal.SIGINT, previous)

    def _stop(self, fast: threading.Event) -> dict[str, int]:
        self.stopping = True
        for rank in sorted({c.spec.rank for c in self.children}):
            group = [c for c in self.children if c.spec.rank == rank]
            for sig, timeout in ((signal.SIGINT, self.sigint_timeout_s), (signal.SIGTERM, self.sigterm_timeout_s),
                                 (signal.SIGKILL, 5.0)):
                running = [c for c in group if c.proc.poll() is None]
                if not running:
                    break
                if sig != signal.SIGINT:
                    self.echo("bringup", f"{', '.join(c.spec.name for c in running)} still running: "
                                         f"sending {signal.Signals(sig).name}")
                if sig == signal.SIGKILL and not fast.is_set():   # first, where each one hangs, into its log
                    for c in running:                               # (our nodes dump their stacks on SIGUSR1)
                        c.signal(signal.SIGUSR1)
                    time.sleep(STACK_DUMP_WAIT_S)
                for c in running:
                    c.signal(sig)
                end = time.monotonic() + timeout
                while time.monotonic() < end and any(c.proc.poll() is None for c in running):
                    if fast.is_set() and sig != signal.SIGKILL:
                        break
                    time.sleep(0.02)
        codes = {}
        for c in self.children:
            c.proc.wait()
            if c.spec.name not in self.exits:
                c.finish()
                self.exits[c.spec.name] = Exit(c.spec.name, c.proc.returncode, c.log_path, list(c.tail))
            codes[c.spec.name] = c.proc.returncode
        self._write_graph()
        if self._server is not None:   # after its children: its death would SIGTERM them
            code = self._server.close()
            if code:
                self.echo("bringup", f"the fork server exited with code {code}; see {self._server.log_path}")
            self._server = None
        return codes

    def run(self, stop_event: threading.Event | None = None, start: bool = True) -> int:
        """Start (staged), then supervise until SIGINT/SIGTERM (or ``stop_event``), a death or a
        ``finish_on`` exit; stop; return the exit code (0: clean stop, every child exited 0;
        1 otherwise)."""
        stop_event = stop_event or threading.Event()
        fast = threading.Event()
        signals = {"n": 0}

        def on_signal(signum, frame):
            signals["n"] += 1
            if signals["n"] > 1:
                fast.set()
            stop_event.set()

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        code = 0
        try:
            if start:
                try:
                    self.start_staged(stop_event)
                except BringupError as exc:    # (the fork server failed): stop what did start
                    self.echo("bringup", f"could not start the graph: {exc}")
                    code = 1
                    stop_event.set()
            while not stop_event.is_set():
                ex = self.poll()
                if ex is not None:
                    if ex.name in self.finish_on and ex.code == 0:
                        self.echo("bringup", f"{ex.name} finished: stopping the graph")
                    else:
                        self.echo("bringup", "a process died: " + ex.describe())
                        code = 1
                    break
                stop_event.wait(0.05)
            self.echo("bringup", "stopping: sim first, then the nodes" +
                      (", the recorder last" if any(c.spec.rank == RANK_RECORDER for c in self.children) else ""))
            codes = self.stop(fast)
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        bad = {n: c for n, c in codes.items() if c != 0}
        if bad:
            self.echo("bringup", "not every process exited cleanly: " +
                      ", ".join(f"{n} ({c})" for n, c in bad.items()))
            for n in bad:   # (its log's end: for a node that hung, the stacks it wrote)
                ex = self.exits[n]
                try:
                    tail = ex.log_path.read_text(errors="replace").splitlines()[-STOP_TAIL_LINES:]
                except OSError:
                    tail = ex.tail
                self.echo("bringup", dataclass_replace(ex, tail=tail).describe())
            code = 1
        else:
            self.echo("bringup", f"all {len(codes)} processes stopped (exit code 0); logs in {self.run_dir}")
        return code


# --- the command ---------------------------------------------------------------------------------------
def default_run_dir(stem: str = "bringup") -> pathlib.Path:
    return pathlib.Path("runs") / f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"


def default_gains(compensator: str = "sdfc") -> str | None:
    """The gains file the in-process experiments use for ``compensator``, for the drivers'
    ``sdfc_gains_file``: its committed file when present; else None (the drivers' default) for
    ``sdfc``, and ``"table6"`` for ``sdfc-paper`` (never the project's tuned gains)."""
    path = compensators.default_gains_path(compensator)
    if path is not None:
        return str(path)
    return "table6" if compensator == "sdfc-paper" else None


def add_arguments(p) -> None:
    p.add_argument("--realtime", action="store_true",
                   help="wall-clock 1 kHz sim (zero-order hold on late duties); default: lock-step")
    p.add_argument("--driver-layout", choices=LAYOUTS, default="bus",
                   help="bus: one driver_node with all seven joints (default, fastest); "
                        "per-joint: seven driver_node processes (-p joint:=Jk)")
    p.add_argument("--record", metavar="DIR", default=None,
                   help="also run bag_recorder into DIR (a new rosbag2 folder)")
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="bag storage (default mcap)")
    p.add_argument("--keyframe", default="home", help="initial posture of the sim, drivers' homing and the "
                   "trajectory's hold (home, P1..P4; default home)")
    p.add_argument("--seed", type=int, default=None, help="plant seed (default: sim.yaml's)")
    p.add_argument("--plant", metavar="FILE", default=None, help="plant file in sim.yaml's layout merged over "
                   "its plant (e.g. sdfc_sim/config/plants/twin_v0.yaml); the sim's plant_file")
    p.add_argument("--gains", default=None, help="SDFC gains YAML (default: the compensator's committed "
                   "gains, sdfc_gains_tuned.yaml or for sdfc-paper sdfc_gains_paper.yaml, else Table 6)")
    p.add_argument("--compensator", choices=COMPENSATORS, default=None,
                   help="sdfc: the drivers' SDFC, eq. 12 with the project's extensions (default); none: no "
                        "compensator; model: the full rigid-body model (Pinocchio RNEA, no friction) from "
                        "model_feedforward_node as the drivers' current feedforward in place of the SDFC; "
                        "sdfc-paper: the paper's system (eq. 12 exactly, the paper profile's firmware fields, "
                        "the paper gains)")
    p.add_argument("--no-sdfc", action="store_true", help="switch the SDFC off in every joint "
                   "(the same as --compensator none)")
    p.add_argument("--friction-adaptation", action="store_true",
                   help="compensator sdfc: every driver adapts its friction scale from its servo current in "
                        "service (the extension's friction_adapt_rate_per_s on every joint; /diagnostics shows "
                        "each joint's friction_scale)")
    p.add_argument("--gravity-adaptation", action="store_true",
                   help="compensator sdfc: the same for every driver's gravity scale (gravity_adapt_rate_per_s; "
                        "/diagnostics: gravity_scale)")
    p.add_argument("--wiring", choices=WIRINGS, default="shm",
                   help="the motors' wires between sim and drivers: shm (shared memory, default) or dds (a "
                        "topic message per tick, slow: for inspection); --compensator model needs dds")
    p.add_argument("--compose", action="store_true",
                   help="the driver nodes in one process and the controller nodes in another "
                        "(sdfc_controller node_container; the same nodes, names and topics): a faster start-up")
    p.add_argument("--no-fork-server", dest="fork_server", action="store_false",
                   help="start every node as a new interpreter, as `ros2 run` does (default: forked from one "
                        "process that imported their modules, sdfc.forkserver: the same separate processes, a "
                        "faster start-up)")
    p.add_argument("--max-ticks", type=int, default=0, help="lock-step: stop the graph after this many "
                   "ticks (0 = run until Ctrl-C)")
    p.add_argument("--log-dir", default=None, help="folder for the per-process logs "
                   "(default runs/bringup-<time>)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the graph (default: the "
                   "environment's)")


def compensator_of(args) -> str:
    """The compensator ``--compensator`` / ``--no-sdfc`` ask for (BringupError if they contradict)."""
    compensator = args.compensator or ("none" if args.no_sdfc else "sdfc")
    if args.no_sdfc and compensator != "none":
        raise BringupError(f"--no-sdfc contradicts --compensator {compensator}")
    return compensator


def options_from_args(args) -> GraphOptions:
    """GraphOptions of the command line; a bad ``--plant`` file is a ConfigError naming it."""
    compensator = compensator_of(args)
    if getattr(args, "plant", None):
        from sdfc.plant.params import load_plant

        load_plant(args.plant)
    gains = args.gains if args.gains is not None else default_gains(compensator)
    firmware = compensators.firmware_overrides(compensator)
    for flag, field_name, rate in (("friction_adaptation", "friction_adapt_rate_per_s", compensators.FRICTION_ADAPT_RATE_PER_S),
                                   ("gravity_adaptation", "gravity_adapt_rate_per_s", compensators.GRAVITY_ADAPT_RATE_PER_S)):
        if getattr(args, flag, False):
            if compensator != "sdfc":
                raise BringupError(f"--{flag.replace('_', '-')} is an extension of compensator sdfc, not of {compensator}")
            firmware[field_name] = rate
    return GraphOptions(realtime=args.realtime, driver_layout=args.driver_layout, keyframe=args.keyframe,
                        seed=args.seed, gains_path=gains, sdfc_enabled=compensators.sdfc_enabled(compensator),
                        model_feedforward=compensator == "model", firmware=firmware,
                        record_dir=args.record, storage=args.storage, max_ticks=args.max_ticks,
                        wiring=args.wiring, plant_file=getattr(args, "plant", None),
                        compose=getattr(args, "compose", False), fork_server=getattr(args, "fork_server", True))


def cmd_bringup(args) -> int:
    try:
        opts = options_from_args(args)
        specs = graph_specs(opts)
    except (BringupError, ConfigError) as exc:
        print(f"bringup: {exc}", file=sys.stderr)
        return 2
    run_dir = pathlib.Path(args.log_dir) if args.log_dir else default_run_dir()
    sup = Supervisor(specs, run_dir, env=child_environment(args.domain_id),
                     finish_on=frozenset({"sim_node"}) if opts.max_ticks else frozenset(),
                     fork_server=opts.fork_server)
    mode = "real time" if opts.realtime else "lock-step"
    comp = compensator_of(args)
    how = " (composed)" if opts.compose else ""
    how += " (forked from a fork server)" if sup.fork_server else ""
    print(f"bringup: {len(specs)} processes{how}, {mode}, "
          f"{opts.driver_layout} drivers, wiring {opts.wires()}, "
          f"compensator {comp}, keyframe {opts.keyframe}, "
          f"gains {opts.gains_path or 'Table 6'}, plant {opts.plant_file or 'sim.yaml'}; logs in {run_dir}/ "
          f"(Ctrl-C stops all)", file=sys.stderr)
    return sup.run()


def add_subcommands(sub) -> None:
    """Register `bringup` on the `sdfc` command's subparsers (called by sdfc.cli.build_parser)."""
    s = sub.add_parser("bringup", help="start the whole ROS graph as separate processes (Ctrl-C stops all)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(s)
    s.set_defaults(fn=cmd_bringup)


def main(argv=None) -> int:
    """`python -m sdfc.bringup ...`: the same as `sdfc bringup ...`."""
    p = argparse.ArgumentParser(prog="sdfc bringup", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return cmd_bringup(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
