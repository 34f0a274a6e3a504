"""sim_node: the simulated arm (sdfc.plant.ArmPlant) on the ROS graph.

The motors' wires (parameter ``wiring``, read-only):

* ``shm`` (default): the simulated wiring harness in shared memory (:mod:`sdfc.wiring`): per
  1 ms tick the Hall codes and current readings go to the driver nodes and their PWM duties come
  back without DDS, as a real arm's wires are not a network. A thread of its own runs the tick
  loop (lock-step: publish frames, wait for every duty, step; real time: an absolute-deadline
  1 kHz loop, SCHED_FIFO where granted). On DDS, at controller rates: ``/clock`` every
  ``clock_every_ticks``, ``/sdfc/sim/telemetry`` (batches of ``[tick, (hall_code, current_a) x 7,
  (q, qd, i_motor, tau_motor_joint) x 7]`` rows every ``telemetry_batch_ticks``, for recorders
  and evaluation), ``/sdfc/sim/ground_truth`` every ``ground_truth_every_ticks``: these three
  and ``/diagnostics`` from the process ``sdfc_sim.dds_publisher`` starts (node ``<name>_publisher``), fed through a
  pipe, so that no publish holds the GIL the tick thread needs (that module says why).
* ``dds``: the wires as topics, one message per tick each way (slow: for inspection with
  ``ros2 topic echo``): per tick ``/clock``, ``/sdfc/bus/sensor_frames``
  (``[tick, (hall_code, current_a) x 7]``) and ``/sdfc/sim/ground_truth``; subscribes
  ``/sdfc/bus/duty`` (``[tick, (joint_index, duty) x n]``, a driver node sends only its own
  joints: records are collected until all 7 are there for tick k).

Always ``/diagnostics`` (1 Hz, wall time; ``shm``: serialized here, published by the publisher process).

Modes (parameter ``mode``, read-only):

* ``lockstep``: the sim publishes sensor_frames(k) and /clock = k ms, then steps only when
  every joint's duty for tick k has arrived (deterministic: the same seed and the same driver
  code give bit-identical runs, in-process and on the graph). While waiting, the frames of the
  current tick are re-sent every ``republish_period_s`` of wall time with the same tick number,
  so subscribers that appear late still get them (receivers de-duplicate by tick).
  Parameter ``hold_at_tick`` (>= 0) is a barrier: the sim does not step from that tick on
  until the parameter is raised (an orchestrator, sdfc.rosrun, acts between ticks with it).
* ``realtime``: a wall-clock 1 kHz absolute-deadline loop (own thread); at each deadline the
  plant steps with the newest duty per joint (zero-order hold). With ``wiring: shm`` a duty not
  stamped with the previous tick is a timing fault, never a sensor fault: held for at most
  ``hold_ticks`` ticks, then duty 0 (windings shorted: the power stage's safe state); a driver
  whose heartbeat is older than ``driver_timeout_ms`` gets duty 0 at once (sdfc.wiring gives the
  rule). Counted per joint in /diagnostics, one log line per second while they grow. With
  ``wiring: dds`` a tick whose duties had not all arrived is counted late (zero-order hold).

Services: ``~/reset`` (std_srvs/Trigger: back to tick 0 at the ``keyframe`` parameter, seed
``seed``; with ``wiring: shm`` a new wiring epoch, so every driver re-homes and drops what it
held), ``~/pause`` (std_srvs/SetBool: true pauses, false resumes).

Parameters: node parameters and the plant's physical parameters (``plant.*``, read-only) are
declared from sdfc_sim/config/sim.yaml (one source; ``--params-file`` overrides), fault
injection (``fault.*``) can be changed at run time. Only translation lives here; the plant
is sdfc.plant (ROS-free).
"""
from __future__ import annotations

import collections
import dataclasses
import math
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sdfc_msgs.msg import GroundTruth
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout
from std_srvs.srv import SetBool, Trigger

from sdfc import bus, bus_messages, cpu_latency, heap, wiring
from sdfc.outbox import Outbox
from sdfc.description import JOINTS, read_yaml
from sdfc.process_guard import (bounded_teardown, die_with_supervisor, exit_after_shutdown, shutting_down,
                                 sigint_without_keyboard_interrupt)
from sdfc.errors import ConfigError, DescriptionError, FrameError, SdfcError, WiringTimeout
from sdfc.plant import ArmPlant, Obstacle, PlantParams
from sdfc.plant.params import (ROS_NODE_KEY, default_config_path, file_info, overridden_flat,
                               read_overrides)
from sdfc_sim.dds_publisher import CLOCK_QOS, TRUTH_QOS, PublisherProcess, time_of_tick
from sdfc_sim.dds_publisher import prefork as prefork_publisher, release_prefork

NS_PER_TICK = 1_000_000
N = len(JOINTS)
MODES = ("lockstep", "realtime")
WIRINGS = ("shm", "dds")
TOPIC_TELEMETRY = "/sdfc/sim/telemetry"
PUBLISHER_READY_S = 30.0  # wiring shm: the tick loop waits this long at most for the publisher process [s]
STALL_LOG_NS = 20_000_000   # real time: a tick loop waking this late [ns] writes a WARN line (one a second at most)
# the exit line's steady pace starts this many ticks after the first: lock-step's first ticks wait for
# the first dynamics round trips (driver state -> joint_state -> kinematics -> drivers), i.e. for DDS
# discovery between nodes that started at once; `sdfc bench` reports that time apart from the pace
PACE_STEADY_AFTER_TICKS = 100
MAX_AHEAD_TICKS = 100   # lock-step: duties for ticks further ahead are dropped as bogus
_P = ParameterType


def _desc(kind, text, read_only=False, lo=None, hi=None, constraints="") -> ParameterDescriptor:
    d = ParameterDescriptor(type=kind, description=text, read_only=read_only, additional_constraints=constraints)
    if lo is not None and kind == _P.PARAMETER_DOUBLE:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    elif lo is not None and kind == _P.PARAMETER_INTEGER:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


# node parameters: name -> descriptor (defaults come from sim.yaml)
NODE_PARAMETERS = {
    "mode": _desc(_P.PARAMETER_STRING, "lockstep: step when all 7 duties of the tick arrived (deterministic); "
                  "realtime: wall-clock 1 kHz, zero-order hold on late duties", True, constraints="lockstep|realtime"),
    "seed": _desc(_P.PARAMETER_INTEGER, "plant RNG seed (sensor noise, Hall edge errors, glitches); "
                  "a change applies at the next ~/reset", False, 0, 2 ** 31 - 1),
    "keyframe": _desc(_P.PARAMETER_STRING, "initial and ~/reset posture: a scene.xml keyframe (home, P1..P4)"),
    "max_ticks": _desc(_P.PARAMETER_INTEGER, "stop stepping and exit after this many ticks (0 = unbounded)",
                       False, 0, 2 ** 62),
    "model_path": _desc(_P.PARAMETER_STRING, "MJCF scene; empty: sdfc_description's mjcf/scene.xml", True),
    "plant_file": _desc(_P.PARAMETER_STRING, "a plant file in sim.yaml's layout (any subset of plant.*, e.g. "
                        "sdfc_sim/config/plants/twin_v0.yaml) merged over the plant.* parameters, as `sdfc "
                        "--plant FILE` runs it; '' = none. A bad file stops the node at start-up with the reason",
                        True),
    "republish_period_s": _desc(_P.PARAMETER_DOUBLE, "lockstep: re-send the current tick's frames and /clock "
                                "after this much wall time without a step [s]", False, 0.01, 10.0),
    "diagnostics_period_s": _desc(_P.PARAMETER_DOUBLE, "/diagnostics period [s] (wall time)", True, 0.1, 60.0),
    "ground_truth_every_ticks": _desc(_P.PARAMETER_INTEGER, "publish /sdfc/sim/ground_truth every this many "
                                      "ticks (0 = never)", False, 0, 1000),
    "wiring": _desc(_P.PARAMETER_STRING, "the motors' wires: shm (shared-memory harness, sdfc.wiring; "
                    "DDS at controller rates) or dds (one topic message per tick each way, slow)", True,
                    constraints="shm|dds"),
    "wiring_name": _desc(_P.PARAMETER_STRING, "wiring: shm: the harness name ('' = sdfc_wiring_<ROS_DOMAIN_ID>); "
                         "drivers use the same", True),
    "clock_every_ticks": _desc(_P.PARAMETER_INTEGER, "wiring: shm: publish /clock every this many ticks "
                               "(wiring: dds: every tick)", True, 1, 1000),
    "telemetry_batch_ticks": _desc(_P.PARAMETER_INTEGER, "wiring: shm: ticks per /sdfc/sim/telemetry batch "
                                   "(every tick's frames and ground truth, for recorders; 0 = off)", True, 0, 1000),
    "hold_ticks": _desc(_P.PARAMETER_INTEGER, "realtime, wiring: shm: a late duty is held at most this many ticks, "
                        "then duty 0 (the safe state) [ticks]", True, 1, 1000),
    "driver_timeout_ms": _desc(_P.PARAMETER_DOUBLE, "realtime, wiring: shm: a driver silent this long is lost: "
                               "its joints at duty 0 at once [ms]", True, 1.0, 10000.0),
    "lockstep_timeout_s": _desc(_P.PARAMETER_DOUBLE, "lockstep, wiring: shm: wait this long for a tick's duties "
                                "before a warning naming the joints (it keeps waiting) [s]", True, 0.1, 600.0),
    "helper_priority": _desc(_P.PARAMETER_INTEGER, "wiring shm: SCHED_FIFO priority of the node's other Python "
                             "threads (executor, outbox) while the tick loop runs at realtime_priority, below it: a "
                             "thread holding the GIL when the tick thread wakes is then not preempted by ordinary load "
                             "(0 = leave them at the default scheduler)", True, 0, 98),
    "realtime_start_wait_s": _desc(_P.PARAMETER_DOUBLE, "realtime, wiring: shm: before the first tick, wait at "
                                   "most this long for a driver on every joint (0 = start at once); joints still "
                                   "without one start at the safe state (duty 0) and are named in the log [s]",
                                   True, 0.0, 600.0),
    "duty_window_us": _desc(_P.PARAMETER_INTEGER, "realtime, wiring: shm: the sim takes the drivers' duties of "
                            "a tick this long after the tick starts on their clock, steps, and publishes the next "
                            "tick's frames ahead of its start; each driver sleeps to that start on its own 1 kHz "
                            "clock (as the paper's FPGA boards), so its timing does not wait for the sim's step. "
                            "1000 = one tick: the drivers act when the frames are published [us]", True, 100, 1000),
    "realtime_priority": _desc(_P.PARAMETER_INTEGER, "realtime: SCHED_FIFO priority asked for the 1 kHz loop "
                               "(0 = the default scheduler); the start-up line says what was granted", True, 0, 99),
    "cpu_latency_us": _desc(_P.PARAMETER_INTEGER, "realtime, wiring: shm: while the tick loop runs, ask the kernel "
                            "(PM QoS, /dev/cpu_dma_latency) for CPU idle states that wake within this long: 0 keeps "
                            "idle CPUs polling, so a tick never waits for a halted CPU (sdfc.cpu_latency has the "
                            "figures; costs power); -1 = leave the OS's idle states; the start-up line says what was "
                            "granted [us]", True, -1, 10_000_000),
    "fault.hall_glitch_rate_hz": _desc(_P.PARAMETER_DOUBLE_ARRAY, "per joint: random Hall bit flips per second "
                                       "(0 = off), 7 values in [0, 1000] Hz"),
    "fault.hall_stuck_line": _desc(_P.PARAMETER_INTEGER_ARRAY, "per joint: Hall line stuck (0=A, 1=B, 2=C; "
                                   "-1 = none), 7 values"),
    "fault.hall_stuck_value": _desc(_P.PARAMETER_INTEGER_ARRAY, "per joint: level of the stuck line (0/1), 7 values"),
    "fault.current_drift_a_per_s": _desc(_P.PARAMETER_DOUBLE_ARRAY, "per joint: current sensor offset drift "
                                         "[A/s] from the time it is set, 7 values in [-10, 10]"),
    "fault.external_torque_nm": _desc(_P.PARAMETER_DOUBLE_ARRAY, "per joint k: external torque on link k about "
                                      "joint k's axis [N*m], 7 values in [-500, 500]"),
    "fault.obstacle_side": _desc(_P.PARAMETER_INTEGER_ARRAY, "per joint: obstacle spring beyond "
                                 "fault.obstacle_position_rad on this side (+1 above, -1 below, 0 = none), 7 values"),
    "fault.obstacle_position_rad": _desc(_P.PARAMETER_DOUBLE_ARRAY, "per joint: obstacle position [rad], 7 values"),
    "fault.obstacle_stiffness_nm_per_rad": _desc(_P.PARAMETER_DOUBLE, "obstacle spring stiffness [N*m/rad]",
                                                 False, 1.0, 1e6),
    "fault.obstacle_damping_nms": _desc(_P.PARAMETER_DOUBLE, "obstacle damping [N*m*s/rad]", False, 0.0, 1e4),
}
FAULT_ARRAYS = {  # name -> (element check, reason)
    "fault.hall_glitch_rate_hz": (lambda v: math.isfinite(v) and 0.0 <= v <= 1000.0, "in [0, 1000] Hz"),
    "fault.hall_stuck_line": (lambda v: v in (-1, 0, 1, 2), "-1 (none) or 0..2"),
    "fault.hall_stuck_value": (lambda v: v in (0, 1), "0 or 1"),
    "fault.current_drift_a_per_s": (lambda v: math.isfinite(v) and abs(v) <= 10.0, "in [-10, 10] A/s"),
    "fault.external_torque_nm": (lambda v: math.isfinite(v) and abs(v) <= 500.0, "in [-500, 500] N*m"),
    "fault.obstacle_side": (lambda v: v in (-1, 0, 1), "-1, 0 or +1"),
    "fault.obstacle_position_rad": (lambda v: math.isfinite(v) and abs(v) <= 4 * math.pi, "finite, |q| <= 4*pi"),
}


def node_defaults(path=None) -> dict:
    """Flat ``name -> value`` of sim.yaml's node parameters (plant subtree excluded)."""
    path = path or default_config_path()
    data = read_yaml(path)
    params = data.get(ROS_NODE_KEY, {}).get("ros__parameters")
    if not isinstance(params, dict):
        raise DescriptionError(path, f"{ROS_NODE_KEY}.ros__parameters", "missing")

    def flat(d, prefix=""):
        out = {}
        for k, v in d.items():
            key = f"{prefix}{k}"
            if key == "plant":
                continue
            if isinstance(v, dict):
                out.update(flat(v, key + "."))
            else:
                out[key] = v
        return out

    out = flat(params)
    missing = [n for n in NODE_PARAMETERS if n not in out]
    if missing:
        raise DescriptionError(path, f"{ROS_NODE_KEY}.ros__parameters", f"missing {missing}")
    return out


def plant_descriptor(name: str, value, schema: dict) -> ParameterDescriptor:
    leaf = name.rsplit(".", 1)[-1]
    md = schema.get(leaf, {})
    text = md.get("description", leaf)
    lo, hi = md.get("min"), md.get("max")
    if isinstance(value, bool):
        return _desc(_P.PARAMETER_BOOL, text, True)
    if isinstance(value, int):
        return _desc(_P.PARAMETER_INTEGER, text, True, lo, hi)
    return _desc(_P.PARAMETER_DOUBLE, text, True, lo, hi)


def _layout(kind: str) -> MultiArrayLayout:
    return MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=size, stride=stride)
                                 for label, size, stride in bus.layout_dims(kind, N)], data_offset=1)


class SimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("sim_node", **kwargs)
        self._lock = threading.RLock()   # plant + bus state: executor callbacks vs the real-time thread
        defaults = node_defaults()
        for name, descriptor in NODE_PARAMETERS.items():
            self.declare_parameter(name, defaults[name], descriptor)
        mode = self.get_parameter("mode").value
        if mode not in MODES:
            raise ConfigError(f"parameter mode: must be one of {MODES}, got {mode!r}")
        self.wiring = self.get_parameter("wiring").value
        if self.wiring not in WIRINGS:
            raise ConfigError(f"parameter wiring: must be one of {WIRINGS}, got {self.wiring!r}")
        self._cv = threading.Condition(self._lock)      # shm: hold_at_tick, pause, reset wake the tick thread
        base = PlantParams.load()
        schema = PlantParams.schema()
        flat = base.to_flat()
        # plant_file: its values win over plant.* from sim.yaml / --params-file / -p, and the
        # declared plant.* parameters show them (read-only), so `ros2 param get` tells the arm run
        plant_file = self.get_parameter("plant_file").value
        from_file = {}
        if plant_file:
            from_file = overridden_flat(base, read_overrides(plant_file), plant_file)   # ConfigError naming it
        for name, value in flat.items():
            value = from_file.get(name, value)
            self.declare_parameter(name, value, plant_descriptor(name, value, schema),
                                   ignore_override=name in from_file)
        params = PlantParams.from_flat({n: self.get_parameter(n).value for n in flat},
                                       source=f"sim_node parameters + plant_file {plant_file}" if plant_file
                                       else "sim_node parameters")
        self.plant_file = file_info(plant_file)
        params = dataclasses.replace(params, model_path=self.get_parameter("model_path").value)
        for name in FAULT_ARRAYS:
            reason = self._check(name, self.get_parameter(name).value)
            if reason:
                raise ConfigError(f"parameter {name}: {reason}")
        # wiring shm: the process that publishes /clock, ground truth, telemetry and /diagnostics, started
        # once the parameters are valid, so that it comes up while the plant loads (sdfc_sim.dds_publisher)
        self._publisher = None
        if self.wiring == "shm":
            self._publisher = PublisherProcess(
                self.get_name(), self.get_namespace(), self.context.get_domain_id(),
                {"clock": self.resolve_topic_name("/clock"), "truth": self.resolve_topic_name(bus.TOPIC_GROUND_TRUTH),
                 "telemetry": self.resolve_topic_name(TOPIC_TELEMETRY),
                 "diagnostics": self.resolve_topic_name("/diagnostics")})
        else:
            release_prefork()    # (wiring dds: the node publishes itself)
        try:
            self.plant = ArmPlant(params, seed=self.get_parameter("seed").value,
                                  keyframe=self.get_parameter("keyframe").value)
            self._keyframes = self._scene_keyframes()
        except BaseException:
            if self._publisher is not None:   # (a node that failed to construct leaves no process behind)
                self._publisher.close(1.0)
            raise
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._apply_faults()

        self.mode = mode
        self._pending: dict[int, dict[int, float]] = {}     # lockstep: tick -> joint -> duty
        self._latest = [(-1, 0.0)] * N                        # realtime: (tick, duty) per joint
        self.paused = False
        self.finished = False
        self.counters = dict(stale_duties=0, future_dropped=0, bad_frames=0, republished=0, late_ticks=0,
                             resyncs=0)
        self._max_lateness_s = 0.0
        # lockstep barrier for an orchestrator (sdfc.rosrun): do not step past this tick (-1 = none)
        self._hold_at_tick = -1
        self.declare_parameter("hold_at_tick", -1, _desc(
            _P.PARAMETER_INTEGER, "lockstep: do not step from this tick on (the graph waits at it; -1 = no "
            "hold); raise it at run time to let the run go on", False, -1, 2 ** 62))
        self._hold_at_tick = self.get_parameter("hold_at_tick").value
        self._last_publish_wall = time.monotonic()
        self._diag_last = (time.monotonic(), 0)
        self._layout_frames = _layout("sensor_frames")

        self._cpu_latency = None  # real time: the PM QoS request held while the tick loop runs
        self._pub_diag = None if self.wiring == "shm" else self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/pause", self._on_pause)
        steady = Clock(clock_type=ClockType.STEADY_TIME)   # wall timers, never sim time
        self.create_timer(self.get_parameter("diagnostics_period_s").value, self._publish_diagnostics, clock=steady)
        self._rt_thread = None
        self._rt_stop = threading.Event()
        self.sched = "default scheduler"
        self.lateness = wiring.LatenessStats()     # real time: the tick thread's wake-up against its deadline
        self.tick_work = wiring.LatenessStats()    # its wake-up to the next frames published (duties, step, frames)
        if self.wiring == "dds":
            self._pub_clock = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
            self._pub_truth = self.create_publisher(GroundTruth, bus.TOPIC_GROUND_TRUTH, TRUTH_QOS)
            self._pub_frames = self.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, 10)
            self.create_subscription(Float64MultiArray, bus.TOPIC_DUTY, self._on_duty, 50)
            self._publish_tick()
            if mode == "lockstep":
                self.create_timer(0.01, self._republish_if_waiting, clock=steady)
            else:
                self._rt_thread = threading.Thread(target=self._realtime_loop, name="sim_realtime", daemon=True)
        else:
            self._start_shm(mode)
        if self.get_parameter("use_sim_time").value:
            self.get_logger().warning("use_sim_time is true on the node that publishes /clock: it takes its own "
                                      "/clock back through DDS at 100 Hz for nothing (its stamps are its ticks), "
                                      "at about a fifth of a core; leave use_sim_time false for sim_node")
        self.get_logger().info(f"{mode} at keyframe {self.get_parameter('keyframe').value!r}, "
                               f"seed {self.get_parameter('seed').value}, model {params.model_path or 'scene.xml'}, "
                               f"wiring {self.wiring}" + (f" {self.harness.name!r}" if self.wiring == "shm" else "") +
                               (f", plant file {self.plant_file['path']} (sha256 {self.plant_file['sha256'][:12]})"
                                if self.plant_file else ""))
        if self._rt_thread is not None:
            self._rt_thread.start()

    # --- shared-memory wiring ---------------------------------------------------------------------
    def _start_shm(self, mode: str) -> None:
        """Create the harness, the outbox the tick thread fills for the executor, and the thread."""
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        sys.setswitchinterval(1e-4)   # the tick thread gets the GIL within 0.1 ms of its wake-up, not 5 ms
        self.harness = wiring.HarnessSim.create(g("wiring_name") or None, mode=mode, hold_ticks=g("hold_ticks"),
                                                driver_timeout_ms=g("driver_timeout_ms"))
        self._clock_every = g("clock_every_ticks")
        self._batch_ticks = g("telemetry_batch_ticks")
        self._truth_every = g("ground_truth_every_ticks")
        self._outbox: collections.deque = collections.deque()   # (kind, payload) for the executor
        self._batch = bus.SimTelemetryBatch(self._batch_ticks) if self._batch_ticks else None
        self._last_row_tick = -1
        # drained by a plain thread, not the executor (sdfc.outbox says why)
        self._outbox_guard = Outbox(self._drain_outbox, "sim_outbox", on_error=self._outbox_failed)
        self._publisher_lost = False
        self._reset_request = False
        self._timing_reported = (0, 0, 0)
        self._first_tick_wall = None     # wall time [s, monotonic] of the first step, and its tick
        self._first_tick = 0
        self._last_tick_wall = None      # of the newest step
        self._steady_tick_wall = None    # of the step into tick first + PACE_STEADY_AFTER_TICKS
        self._started_wall = time.monotonic()
        loop = self._shm_lockstep_loop if mode == "lockstep" else self._shm_realtime_loop
        self._rt_thread = threading.Thread(target=loop, name="sim_wiring", daemon=True)

    def _frames_and_publish(self, deadline_ns: int = 0, release_ns: int = 0, trigger: bool = True) -> bool:
        """Put the plant's frames of the current tick k on the wires (real time: ``deadline_ns``, when
        this loop takes their answers, and ``release_ns``, when the drivers' tick k starts; sdfc.wiring),
        and queue tick k's telemetry
        row (frames and truth at the start of tick k, as the in-process RunLog records them) and
        its decimated ground truth (lock held). Whether something was queued; ``trigger`` False
        leaves waking the outbox to the caller."""
        plant = self.plant
        k = plant.tick
        frames = plant.sensor_frames()
        halls = [f.hall_code for f in frames]
        currents = [f.current_a for f in frames]
        self.harness.publish(k, halls, currents, deadline_ns=deadline_ns, release_ns=release_ns)
        if k == self._last_row_tick:   # a re-publish of the same tick (a late driver): queued already
            return False
        self._last_row_tick = k
        post = False
        truth_now = self._truth_every and k % self._truth_every == 0
        if self._batch is not None or truth_now:
            q, qd, i_motor, tau = plant.truth_vectors()
            if self._batch is not None and self._batch.add(k, halls, currents, q, qd, i_motor, tau):
                self._outbox.append(("telemetry", self._batch.take()))
                post = True
            if truth_now:
                self._outbox.append(("truth", bus.pack_ground_truth(k, q, qd, i_motor, tau)))
                post = True
        if post and trigger:
            self._outbox_guard.trigger()
        return post

    def _shm_step(self, duties, trigger: bool = True) -> bool:
        """The plant's step from tick k into k+1 with the drivers' duties; /clock (lock held).
        Whether something was queued for the outbox (``trigger`` as :meth:`_frames_and_publish`)."""
        self.plant.step(duties)
        now = time.monotonic()
        if self._first_tick_wall is None:
            self._first_tick_wall = now
            self._first_tick = self.plant.tick
        elif self._steady_tick_wall is None and self.plant.tick >= self._first_tick + PACE_STEADY_AFTER_TICKS:
            self._steady_tick_wall = now
        self._last_tick_wall = now
        post = False
        if self.plant.tick % self._clock_every == 0:
            self._outbox.append(("clock", self.plant.tick))
            post = True
        max_ticks = self.get_parameter("max_ticks").value
        if max_ticks and self.plant.tick >= max_ticks and not self.finished:
            self.finished = True
            self._flush_batch()
            post = True
            self._outbox.append(("log", f"max_ticks {max_ticks} reached: stopped"))
        if post and trigger:
            self._outbox_guard.trigger()
        return post

    def _flush_batch(self) -> None:
        data = self._batch.take() if self._batch is not None else None
        if data is not None:
            self._outbox.append(("telemetry", data))

    def _outbox_failed(self, exc: BaseException) -> None:
        print(f"sim_node: publishing from the tick thread failed: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _drain_outbox(self) -> None:
        """Outbox thread: hand what the tick thread queued to the publisher process (never the
        other way round); log lines from here."""
        box = self._outbox
        while box:
            kind, payload = box.popleft()
            if kind in ("clock", "telemetry", "truth"):
                if not self._publisher.send(kind, payload) and not self._publisher_lost:
                    self._publisher_lost = True
                    self.get_logger().error(f"the publisher process {self._publisher.node_name} ended: /clock, "
                                            "ground truth and sim telemetry are no longer published")
            elif not self.context.ok():      # shut down (a signal): nothing can be logged through it any more
                continue
            elif kind == "log":
                self.get_logger().info(payload)
            elif kind == "warn":
                self.get_logger().warning(payload)

    def _blocked(self) -> bool:
        """Lock-step: the tick thread may not step now (lock held)."""
        k = self.plant.tick
        return self.paused or self.finished or 0 <= self._hold_at_tick <= k

    def _do_reset(self) -> None:
        """A requested ~/reset, run by the tick thread between ticks (lock held)."""
        self._reset_request = False
        self.plant.reset(self.get_parameter("keyframe").value, seed=self.get_parameter("seed").value)
        self.harness.reset_epoch()
        if self._batch is not None:
            self._batch.clear()
        self._last_row_tick = -1
        self.finished = False
        self._outbox.append(("clock", 0))
        self._outbox_guard.trigger()

    def _boost_helpers(self, tick_priority: int) -> str:
        """(tick thread) SCHED_FIFO ``helper_priority`` for the executor and outbox threads, when the
        tick loop got SCHED_FIFO; '' or '; helpers ...' for the start-up line."""
        prio = self.get_parameter("helper_priority").value
        if not prio or not tick_priority or "granted" not in self.sched:
            return ""
        ids = [threading.main_thread().native_id, self._outbox_guard.native_id]
        return "; helper threads: " + wiring.boost_threads(ids, min(prio, tick_priority - 1))

    def _shm_lockstep_loop(self) -> None:
        """publish frames(k) -> every driver's duty(k) -> (hold?) -> step; the tick order of the
        in-process harness, so the same seed gives the same bits."""
        h = self.harness
        warn_after = self.get_parameter("lockstep_timeout_s").value
        self._wait_publisher()
        # (no SCHED_FIFO in lock-step: timing cannot change its results, and FIFO loops there starve the
        # controller nodes and the orchestrators that wait for them; measured no faster on 2 cores)
        try:
            with self._lock:
                self._outbox.append(("clock", self.plant.tick))
                self._outbox_guard.trigger()
            while not self._rt_stop.is_set():
                with self._lock:
                    if self._reset_request:
                        self._do_reset()
                    self._frames_and_publish()
                    k = self.plant.tick
                waited = 0.0
                while True:
                    try:
                        duties = h.wait_duties(timeout_s=0.05)
                        break
                    except WiringTimeout as exc:
                        if self._rt_stop.is_set() or self._reset_request:
                            break
                        waited += 0.05
                        if waited >= warn_after:
                            self._outbox.append(("warn", f"tick {k}: still waiting for the duty of "
                                                 f"{', '.join(exc.joints)} after {waited:.1f} s"))
                            self._outbox_guard.trigger()
                            waited = 0.0
                            with self._lock:
                                self._frames_and_publish()   # wakes a driver that attached late
                if self._rt_stop.is_set():
                    return
                with self._cv:
                    if self._reset_request:
                        continue
                    while self._blocked() and not self._rt_stop.is_set() and not self._reset_request:
                        self._flush_batch()
                        if self._outbox:
                            self._outbox_guard.trigger()
                        self._cv.wait(0.1)
                    if self._rt_stop.is_set():
                        return
                    if self._reset_request:
                        continue
                    self._shm_step(duties)
        except Exception as exc:  # noqa: BLE001 (report, do not die silently)
            if not self._rt_stop.is_set():
                self._outbox.append(("warn", f"tick loop stopped: {type(exc).__name__}: {exc}"))
                self._outbox_guard.trigger()
                raise

    def _wait_publisher(self) -> None:
        """(tick thread) Before tick 0: wait for the publisher process's publishers, at most
        PUBLISHER_READY_S (what is published before a subscriber matched is lost to it)."""
        t0 = time.monotonic()
        while not self._rt_stop.is_set() and time.monotonic() - t0 < PUBLISHER_READY_S:
            if self._publisher.wait_ready(0.1):
                return
            if self._publisher.broken:    # it ended: the outbox's first send logs that
                return
        if not self._rt_stop.is_set():
            self._outbox.append(("warn", f"the publisher process {self._publisher.node_name} was not ready after "
                                 f"{PUBLISHER_READY_S:g} s: ticking; /clock, ground truth and telemetry go out "
                                 "once it is"))
            self._outbox_guard.trigger()

    def _wait_for_drivers(self, timeout_s: float) -> None:
        """(tick thread, real time) Hold the physics until every joint has a live driver, at most
        ``timeout_s`` [s]: a graph started all at once (``sdfc bringup --realtime``) then begins with
        its drivers attached, without a start-up delay chosen by guess."""
        if timeout_s <= 0:
            return
        t0 = time.monotonic()
        while True:                     # in short waits: a shutdown meanwhile is seen at once
            try:
                self.harness.wait_attached(timeout_s=0.1)
                kind, text = "log", f"every joint's driver attached after {time.monotonic() - t0:.2f} s: ticking"
                break
            except WiringTimeout as exc:
                if self._rt_stop.is_set():
                    return
                if time.monotonic() - t0 >= timeout_s:
                    kind, text = "warn", (f"no driver for {', '.join(exc.joints)} after {timeout_s:g} s "
                                          "(realtime_start_wait_s): ticking, those joints at the safe state (duty 0)")
                    break
        self._outbox.append((kind, text))
        self._outbox_guard.trigger()

    def _shm_realtime_loop(self) -> None:
        """At each 1 ms deadline: the newest duties (safe rule of sdfc.wiring), step, publish."""
        h = self.harness
        prio = self.get_parameter("realtime_priority").value
        self.sched = wiring.try_realtime(prio) if prio else "default scheduler (realtime_priority 0)"
        self.sched += self._boost_helpers(prio)
        self._cpu_latency = cpu_latency.request(self.get_parameter("cpu_latency_us").value)
        if self._cpu_latency is not None:
            self.sched += "; " + self._cpu_latency.line
        self._outbox.append(("log", f"real-time tick loop: {self.sched}"))
        self._outbox_guard.trigger()
        self._wait_publisher()
        self._wait_for_drivers(self.get_parameter("realtime_start_wait_s").value)
        self._outbox.append(("log", heap.freeze_startup_objects()))   # no 30-40 ms full collections mid-run
        self._outbox_guard.trigger()
        clock = wiring.TickClock()
        window_ns = self.get_parameter("duty_window_us").value * 1000
        stats, work = self.lateness, self.tick_work
        self._stall_logged = -1.0
        with self._lock:
            self._frames_and_publish(clock.deadline_ns, clock.deadline_ns - window_ns)
        try:
            with wiring.gc_paused():
                while not self._rt_stop.is_set():
                    late = clock.wait()
                    with self._lock:
                        if self._reset_request:
                            self._do_reset()
                            self._frames_and_publish(clock.deadline_ns, clock.deadline_ns - window_ns)
                            continue
                        if self.paused or self.finished:
                            continue
                        stats.record(late)
                        post = False
                        if late >= STALL_LOG_NS and time.monotonic() - self._stall_logged >= 1.0:
                            self._stall_logged = time.monotonic()    # one line a second at most
                            self._outbox.append(("warn", f"tick {self.plant.tick}: the tick loop woke "
                                                 f"{late / 1e6:.1f} ms after its deadline (a stall: the "
                                                 "deadlines between were skipped, sim time fell behind by as much)"))
                            post = True
                        duties = h.take_duties()
                        # the outbox is woken once the frames are out: its publishes then run while this
                        # thread sleeps, instead of taking the GIL from it mid-tick (a switch interval each)
                        post |= self._shm_step(duties, trigger=False)
                        post |= self._frames_and_publish(clock.deadline_ns, clock.deadline_ns - window_ns,
                                                         trigger=False)
                        work.record(time.monotonic_ns() - clock.tick_deadline_ns - late)
                        if post:
                            self._outbox_guard.trigger()
        except Exception as exc:  # noqa: BLE001
            if not self._rt_stop.is_set():
                self._outbox.append(("warn", f"tick loop stopped: {type(exc).__name__}: {exc}"))
                self._outbox_guard.trigger()
                raise

    # --- parameters -----------------------------------------------------------------------------
    def _scene_keyframes(self) -> list[str]:
        import mujoco

        m = self.plant.model
        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, i) for i in range(m.nkey)]

    def _check(self, name: str, value) -> str:
        if name in FAULT_ARRAYS:
            ok, what = FAULT_ARRAYS[name]
            v = list(value)
            if len(v) != N or not all(ok(x) for x in v):
                return f"must be {N} values, each {what}; got {v}"
        elif name == "keyframe" and hasattr(self, "_keyframes") and value not in self._keyframes:
            return f"unknown keyframe {value!r} (scene has {self._keyframes})"
        return ""

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            reason = self._check(p.name, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{p.name}: {reason}")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        if any(p.name.startswith("fault.") for p in params):
            with self._lock:
                self._apply_faults(changed={p.name for p in params})
        for p in params:
            if p.name == "hold_at_tick":
                with self._lock:
                    self._hold_at_tick = p.value
                    if self.wiring == "shm":
                        self._cv.notify_all()
                    elif self.mode == "lockstep":
                        self._advance_lockstep()

    def _apply_faults(self, changed=None) -> None:
        g = lambda n: list(self.get_parameter(n).value)  # noqa: E731
        plant = self.plant
        glitch, line, level = g("fault.hall_glitch_rate_hz"), g("fault.hall_stuck_line"), g("fault.hall_stuck_value")
        drift, ext = g("fault.current_drift_a_per_s"), g("fault.external_torque_nm")
        side, pos = g("fault.obstacle_side"), g("fault.obstacle_position_rad")
        k = self.get_parameter("fault.obstacle_stiffness_nm_per_rad").value
        c = self.get_parameter("fault.obstacle_damping_nms").value
        for j in range(N):
            plant.set_hall_glitch(j, glitch[j])
            plant.set_hall_stuck(j, None if line[j] < 0 else line[j], level[j])
            if changed is None or "fault.current_drift_a_per_s" in changed:
                if plant.current_sensors[j].drift_a_per_s != drift[j]:
                    plant.set_current_drift(j, drift[j])
            plant.set_external_torque(j, ext[j])
            plant.set_obstacle(j, Obstacle(pos[j], side[j], k, c) if side[j] else None)

    def active_faults(self) -> str:
        names = []
        for name in FAULT_ARRAYS:
            if name in ("fault.hall_stuck_value", "fault.obstacle_position_rad"):
                continue
            v = list(self.get_parameter(name).value)
            off = -1 if name == "fault.hall_stuck_line" else 0
            hit = [JOINTS[j] for j, x in enumerate(v) if x != off]
            if hit:
                names.append(f"{name.split('.', 1)[1]}:{','.join(hit)}")
        return " ".join(names) or "none"

    # --- publishing -------------------------------------------------------------------------------
    def _publish_tick(self) -> None:
        """/clock and sensor_frames of the current tick (and ground truth on its grid)."""
        k = self.plant.tick
        self._pub_clock.publish(ClockMsg(clock=time_of_tick(k)))
        frames = self.plant.sensor_frames()
        self._pub_frames.publish(Float64MultiArray(layout=self._layout_frames, data=bus.pack_sensor_frames(
            k, [f.hall_code for f in frames], [f.current_a for f in frames])))
        every = self.get_parameter("ground_truth_every_ticks").value
        if every and k % every == 0:
            t = self.plant.truth()
            self._pub_truth.publish(bus_messages.msg_of_array("ground_truth", bus.pack_ground_truth(
                k, t.q, t.qd, t.i_motor_a, t.tau_motor_joint_nm), GroundTruth))
        self._last_publish_wall = time.monotonic()

    def _republish_if_waiting(self) -> None:
        with self._lock:
            if self.finished or time.monotonic() - self._last_publish_wall < \
                    self.get_parameter("republish_period_s").value:
                return
            self.counters["republished"] += 1
            self._publish_tick()

    def _step(self, duties: list[float]) -> None:
        self.plant.step(duties)
        self._publish_tick()
        max_ticks = self.get_parameter("max_ticks").value
        if max_ticks and self.plant.tick >= max_ticks and not self.finished:
            self.finished = True
            self.get_logger().info(f"max_ticks {max_ticks} reached: stopped")

    # --- lock-step -----------------------------------------------------------------------------------
    def _on_duty(self, msg: Float64MultiArray) -> None:
        try:
            tick, duties = bus.unpack_duty(msg.data)
        except FrameError as exc:
            self.counters["bad_frames"] += 1
            self.get_logger().warning(f"bad duty frame: {exc}", throttle_duration_sec=1.0)
            return
        with self._lock:
            if self.mode == "realtime":
                for j, d in duties.items():
                    if tick >= self._latest[j][0]:
                        self._latest[j] = (tick, d)
                return
            k = self.plant.tick
            if tick < k:
                self.counters["stale_duties"] += 1   # a re-answer to republished frames, or late
                return
            if tick > k + MAX_AHEAD_TICKS:
                self.counters["future_dropped"] += 1
                return
            pend = self._pending.setdefault(tick, {})
            for j, d in duties.items():
                pend.setdefault(j, d)               # first answer wins (de-duplication)
            self._advance_lockstep()

    def _advance_lockstep(self) -> None:
        while not self.paused and not self.finished:
            k = self.plant.tick
            if 0 <= self._hold_at_tick <= k:
                return
            pend = self._pending.get(k)
            if pend is None or len(pend) < N:
                return
            del self._pending[k]
            self._step([pend[j] for j in range(N)])

    # --- real time ------------------------------------------------------------------------------------
    def _realtime_loop(self) -> None:
        period = bus.TICK_S
        deadline = time.monotonic() + period
        while not self._rt_stop.is_set():
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
            with self._lock:
                if self.paused or self.finished:
                    deadline = time.monotonic() + period
                    continue
                lateness = time.monotonic() - deadline
                self._max_lateness_s = max(self._max_lateness_s, lateness)
                if not self.context.ok():                 # shutting down (Ctrl-C / SIGTERM)
                    return
                k = self.plant.tick
                if any(t != k for t, _ in self._latest):
                    self.counters["late_ticks"] += 1      # zero-order hold on the missing joints
                try:
                    self._step([d for _, d in self._latest])
                except Exception:  # noqa: BLE001 (rcl's error type is not public)
                    if not self.context.ok():             # the context went down while publishing
                        return
                    raise
            deadline += period
            if time.monotonic() - deadline > 0.05:      # hopelessly behind: re-anchor, count it
                self.counters["resyncs"] += 1
                deadline = time.monotonic() + period

    # --- services -----------------------------------------------------------------------------------
    def _on_reset(self, request, response):
        kf = self.get_parameter("keyframe").value
        if self.wiring == "shm":   # the tick thread resets between two ticks: a new wiring epoch
            with self._cv:
                self._reset_request = True
                self._cv.notify_all()
            deadline = time.monotonic() + 10.0
            while self._reset_request and time.monotonic() < deadline and self._rt_thread.is_alive():
                time.sleep(0.002)
            if self._reset_request:
                response.success, response.message = False, "the tick thread did not take the reset within 10 s"
            else:
                response.success = True
                response.message = f"reset to {kf!r} at tick 0, wiring epoch {self.harness.epoch}"
            return response
        with self._lock:
            try:
                self.plant.reset(kf, seed=self.get_parameter("seed").value)
            except SdfcError as exc:
                response.success, response.message = False, str(exc)
                return response
            self._pending.clear()
            self._latest = [(-1, 0.0)] * N
            self.finished = False
            self._publish_tick()
        response.success, response.message = True, f"reset to {kf!r} at tick 0"
        return response

    def _on_pause(self, request, response):
        with self._lock:
            self.paused = bool(request.data)
            if self.wiring == "shm":
                self._cv.notify_all()
            elif not self.paused and self.mode == "lockstep":
                self._advance_lockstep()
        response.success, response.message = True, "paused" if self.paused else "running"
        return response

    # --- diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            now = time.monotonic()
            t_prev, k_prev = self._diag_last
            k = self.plant.tick
            rtf = (k - k_prev) * bus.TICK_S / max(now - t_prev, 1e-9)
            self._diag_last = (now, k)
            c = dict(self.counters)
            lateness, self._max_lateness_s = self._max_lateness_s, 0.0
        level = DiagnosticStatus.OK
        held = self.mode == "lockstep" and 0 <= self._hold_at_tick <= k
        msg = "finished" if self.finished else "paused" if self.paused else f"held at tick {k}" if held else "running"
        values = dict(mode=self.mode, wiring=self.wiring, tick=k, sim_time_s=f"{k * bus.TICK_S:.3f}",
                      real_time_factor=f"{rtf:.3f}", paused=self.paused, finished=self.finished,
                      hold_at_tick=self._hold_at_tick, faults=self.active_faults())
        if self.wiring == "dds":
            if self.mode == "realtime" and c["late_ticks"]:
                level = DiagnosticStatus.WARN
                msg += f", {c['late_ticks']} late ticks"
            values.update(max_deadline_lateness_us=f"{lateness * 1e6:.0f}", **c)
        else:
            timing = self.timing_faults()
            values.update(harness=self.harness.name, epoch=self.harness.epoch, scheduler=self.sched,
                          **{f"{key}_ticks": v for key, v in timing.items() if key != "per_joint"})
            if self.mode == "realtime":
                values.update(self.lateness.diagnostic_values("tick_lateness"),
                              deadlines_missed=self.lateness.summary()["missed"])
                values.update(self.tick_work.diagnostic_values("tick_work"))
            if self._first_tick_wall is not None:
                values["startup_s"] = f"{self._first_tick_wall - self._started_wall:.3f}"
            for j, name in enumerate(JOINTS):
                values[f"{name}.timing"] = " ".join(f"{key}={v}" for key, v in timing["per_joint"][j].items())
            new = (timing["late"], timing["missing"], timing["lost"])
            if new != self._timing_reported:
                grown = [f"{n} +{b - a}" for n, a, b in zip(("late", "missing", "lost"), self._timing_reported, new)
                         if b > a]
                if grown and self.mode == "realtime":
                    level = DiagnosticStatus.WARN
                    msg += ", timing faults: " + ", ".join(grown)
                    self.get_logger().warning(f"timing faults since the last report: {', '.join(grown)} ticks "
                                              f"(per joint in /diagnostics); affected joints got held or 0 duty",
                                              throttle_duration_sec=1.0)
                self._timing_reported = new
        st = DiagnosticStatus(level=level, name="sdfc_sim: sim_node", message=msg, hardware_id="sdfc_sim",
                              values=[KeyValue(key=key, value=str(v)) for key, v in values.items()])
        # stamped with the plant's tick (sim time) from the plant itself: this node never subscribes /clock
        msg = DiagnosticArray(header=Header(stamp=time_of_tick(k)), status=[st])
        if self._publisher is not None:   # wiring shm: from the publisher process (never a publish here)
            if not self._publisher.send("diagnostics", serialize_message(msg)):
                self._pub_diag_fallback(msg)
        else:
            self._pub_diag.publish(msg)

    def _pub_diag_fallback(self, msg) -> None:
        """/diagnostics from here once the publisher process is gone (what went wrong stays visible)."""
        if self._pub_diag is None:
            self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._pub_diag.publish(msg)

    def _log_timing_totals(self) -> None:
        """At exit, the run's timing-fault totals (ticks) per kind and the joints they hit: the one line
        to read after a run, whether or not a periodic report caught the last faults; and the run's
        pace (``N ticks in T s of wall time after the first: F x real time``, and the steady pace after
        the first PACE_STEADY_AFTER_TICKS, what `sdfc bench` reads for lock-step, as no subscriber can
        miss it)."""
        if self._first_tick_wall is not None and self._last_tick_wall > self._first_tick_wall:
            n = self.plant.tick - self._first_tick
            wall = self._last_tick_wall - self._first_tick_wall
            steady = None
            if self._steady_tick_wall is not None and self._last_tick_wall > self._steady_tick_wall:
                steady = self._last_tick_wall - self._steady_tick_wall
            self.get_logger().info(pace_line(n, wall, self._first_tick, steady))
        timing = self.timing_faults()
        kinds = ("late", "missing", "lost")
        if not any(timing[key] for key in kinds):
            self.get_logger().info(f"no timing faults in {self.plant.tick} ticks")
            return
        hit = [f"{name} ({' '.join(f'{key}={c.get(key + '_ticks', 0)}' for key in kinds)})"
               for name, c in zip(JOINTS, timing["per_joint"]) if any(c.get(key + "_ticks", 0) for key in kinds)]
        self.get_logger().warning(f"timing faults over the run ({self.plant.tick} ticks): "
                                  + ", ".join(f"{key} {timing[key]}" for key in kinds) + "; " + ", ".join(hit))

    def timing_faults(self) -> dict:
        """wiring: shm: the harness's timing-fault counters, summed and per joint (sdfc.wiring)."""
        per = self.harness.counters()
        out = {key: sum(c.get(key + "_ticks", c.get(key, 0)) for c in per) for key in ("late", "missing", "lost")}
        out["per_joint"] = per
        return out

    def destroy_node(self):
        self._rt_stop.set()
        if self.wiring == "shm":
            with self._cv:
                self._cv.notify_all()
        if self._rt_thread is not None and self._rt_thread.is_alive():
            self._rt_thread.join(timeout=2.0)
        if getattr(self, "_outbox_guard", None) is not None:
            self._outbox_guard.stop()
        if self._publisher is not None:   # (after the outbox: it publishes what was queued, then ends)
            self._publisher.close()
        if self._cpu_latency is not None:
            self._cpu_latency.close()
        if self.wiring == "shm":
            self._log_timing_totals()
            self.harness.close()
        return super().destroy_node()


def pace_line(n: int, wall_s: float, first_tick: int, steady_wall_s: float | None) -> str:
    """The exit line's pace: ``n`` ticks in ``wall_s`` [s] after the first (tick ``first_tick``), and
    when ``steady_wall_s`` is given, the wall time [s] of the ticks after the first
    PACE_STEADY_AFTER_TICKS (`sdfc bench` parses it: sdfc.benchmarks.suite.parse_pace)."""
    line = f"{n} ticks in {wall_s:.3f} s of wall time after the first: {n * 1e-3 / wall_s:.3f} x real time"
    if steady_wall_s is not None:
        n2 = n - PACE_STEADY_AFTER_TICKS
        line += (f"; steady: {n2} ticks in {steady_wall_s:.3f} s after tick {first_tick + PACE_STEADY_AFTER_TICKS}"
                 f" (the first {PACE_STEADY_AFTER_TICKS} took {wall_s - steady_wall_s:.3f} s): "
                 f"{n2 * 1e-3 / steady_wall_s:.3f} x real time")
    return line


def main(args=None) -> int:
    prefork_publisher()     # forked from sdfc.forkserver: the publisher process now, before any thread
    die_with_supervisor()   # no orphan when whoever started us dies
    sigint_without_keyboard_interrupt()   # Ctrl-C: the context's shutdown, no exception mid-bytecode
    rclpy.init(args=args)
    node = None
    code = 0
    exit_after_shutdown(rclpy.ok, lambda: code)   # gone within 6 s of a SIGINT/SIGTERM whatever hangs
    try:
        node = SimNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        if node.finished:   # let the last messages go out
            end = time.monotonic() + 0.3
            while rclpy.ok() and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not shutting_down(rclpy.ok):
            raise   # (else: SIGINT shut the context down during a take; the signalled exit, see node_common)
    except (SdfcError, ValueError) as exc:
        print(f"sim_node: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        with bounded_teardown(code):   # (a hung middleware teardown: leave, do not wait for SIGKILL)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
