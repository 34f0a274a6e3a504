"""driver_node: the joint drivers on the ROS bus (firmware emulation, emulated boards, or real SPI).

    ros2 run sdfc_driver driver_node --ros-args -p joint:=J2
    ros2 run sdfc_driver driver_node --ros-args -p "joints:=[J1,J2,J3,J4,J5,J6,J7]"   # bus mode
    ... --params-file $(ros2 pkg prefix sdfc_driver)/share/sdfc_driver/config/driver.yaml

This node only translates: bus messages (sdfc.bus layouts) -> sdfc.firmware.lockstep.TickGate
-> a backend (sdfc.firmware.drivers.LocalDrivers for ``sim``, sdfc.spi.boards.BoardDrivers for
``emulated`` / ``spi``) -> /sdfc/bus/duty, /sdfc/bus/driver_state; ROS parameters <->
sdfc.firmware.config (one schema: config.SCHEMA); a 1 Hz timer -> /diagnostics; ~/reset_fault.
A fault latch is logged (an error line with the joint and the fault), and so is a rejected
setpoints message (non-finite values, or a tick ahead of the sensor frames), each rate-limited
per joint / kind to one line a second, and counted in /diagnostics.
With ``current_feedforward: true`` (backend ``sim``) it also takes /sdfc/bus/current_feedforward
(model_feedforward_node) and adds those currents in place of the SDFC.
See the package README for the parameters and the tick rule.
"""
from __future__ import annotations

import collections
import contextlib
import math
import sys
import threading
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from sdfc_msgs.msg import DriverState, Dynamics, PlanAck
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from std_srvs.srv import Trigger

from sdfc import bus, bus_messages, compensators, description, plan, wiring
from sdfc.outbox import Outbox
from sdfc.process_guard import (bounded_teardown, die_with_supervisor, exit_after_shutdown, shutting_down,
                                 sigint_without_keyboard_interrupt)
from sdfc.errors import (ConfigError, DescriptionError, FrameError, SdfcError, TransportError, WiringError,
                         WiringTimeout)
from sdfc.firmware import config as fw_config
from sdfc.firmware import tick_loop
from sdfc.firmware.drivers import LocalDrivers
from sdfc.firmware.lockstep import TickGate
from sdfc.firmware.status import Fault, Status

BACKENDS = ("sim", "emulated", "spi")
PLAN_LATE_WARN_MS = 20   # a plan this late into its motion [ms of arm time] logs a warning
WIRINGS = ("shm", "dds")
TOPIC_TELEMETRY = "/sdfc/bus/driver_telemetry"
TELEMETRY_FIELDS = bus.DRIVER_STATE_FIELDS + bus.SETPOINT_FIELDS   # per joint in a telemetry row
_PTYPE = {"float": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER,
          "bool": ParameterType.PARAMETER_BOOL, "str": ParameterType.PARAMETER_STRING,
          "float[]": ParameterType.PARAMETER_DOUBLE_ARRAY}
_WARN_BITS = int(Status.WATCHDOG | Status.DYNAMICS_STALE | Status.HALL_INVALID | Status.HALL_JUMP |
                 Status.OVERCURRENT_WARN | Status.NOT_HOMED | Status.LINK_ERROR)
_FAULT_BIT = int(Status.FAULT)

# setpoints(k) may legitimately arrive before sensor_frames(k) (the trajectory answers the same
# frame); one for a tick further ahead of the newest sensor frame than this is rejected
SETPOINT_LEAD_TICKS = 20
LOG_INTERVAL_S = 1.0  # at most one log line per joint and fault kind / per rejection kind


class _LogLimiter:
    """At most one line per key every ``interval_s`` of wall time; counts what it holds back."""

    def __init__(self, interval_s: float = LOG_INTERVAL_S):
        self.interval_s = interval_s
        self._last: dict = {}
        self.suppressed: dict = {}

    def take(self, key) -> int | None:
        """None: stay quiet; else the number of lines held back for ``key`` since the last one."""
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.interval_s:
            self.suppressed[key] = self.suppressed.get(key, 0) + 1
            return None
        self._last[key] = now
        return self.suppressed.pop(key, 0)


def _fault_name(code: int) -> str:
    try:
        return Fault(code).name
    except ValueError:
        return f"code {code}"


def _layout(kind: str, n: int) -> MultiArrayLayout:
    return MultiArrayLayout(dim=[MultiArrayDimension(label=lab, size=size, stride=stride)
                                 for lab, size, stride in bus.layout_dims(kind, n)], data_offset=1)


def _descriptor(spec: fw_config.FieldSpec, joint: str) -> ParameterDescriptor:
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(name=f"{joint}.{spec.name}", type=_PTYPE[spec.kind],
                            description=f"{joint}: {spec.description}{unit}",
                            read_only=spec.source == "motors" or spec.name == "dt_s")
    if spec.kind == "float":
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
    elif spec.kind == "int":
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    elif spec.kind == "str":
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    elif spec.kind == "float[]":
        d.additional_constraints = f"{fw_config.POSTURE_KNOTS} values, each within [{spec.lo:g}, {spec.hi:g}] {spec.unit}"
    if d.read_only and spec.source == "motors":
        d.additional_constraints = "Table 2 (sdfc_description/config/motors.yaml)"
    return d


class DriverNode(Node):
    """Drives one joint (``joint``) or several (``joints``) through the chosen backend."""

    def __init__(self, node_name: str = "sdfc_driver", **kwargs):
        super().__init__(node_name, **kwargs)
        self._declare_node_parameters()
        g = self.get_parameter
        names = list(self._optional("joints") or []) or [g("joint").value]
        for j in names:
            if j not in description.JOINTS:
                raise ConfigError(f"joint {j!r} is not one of {', '.join(description.JOINTS)}")
        if len(set(names)) != len(names):
            raise ConfigError(f"joints {names} lists a joint twice")
        self.joint_names = sorted(names, key=description.JOINTS.index)
        self.backend_name = g("backend").value
        if self.backend_name not in BACKENDS:
            raise ConfigError(f"backend {self.backend_name!r} is not one of {', '.join(BACKENDS)}")
        self._driver_path = g("config_file").value or None
        self._gains_path = compensators.gains_path_of_parameter(g("sdfc_gains_file").value)
        self.configs = {}
        for j in self.joint_names:
            base = fw_config.load(j, gains_path=self._gains_path, driver_path=self._driver_path)
            values = {}
            for spec in fw_config.SCHEMA:
                v = getattr(base, spec.name)
                p = self.declare_parameter(f"{j}.{spec.name}", list(v) if isinstance(v, tuple) else v, _descriptor(spec, j))
                values[spec.name] = p.value
            self.configs[description.JOINTS.index(j)] = fw_config.load(
                j, overrides=values, gains_path=self._gains_path, driver_path=self._driver_path)
        self.current_feedforward = g("current_feedforward").value
        if self.current_feedforward and self.backend_name != "sim":
            raise ConfigError(f"current_feedforward: true needs backend 'sim' (backend {self.backend_name!r}: "
                              f"the SPI codec v1 has no feedforward current field)")
        self.wiring = g("wiring").value
        if self.wiring not in WIRINGS:
            raise ConfigError(f"wiring {self.wiring!r} is not one of {', '.join(WIRINGS)}")
        if self.wiring == "shm" and self.backend_name == "spi":
            self.wiring = "dds"   # real boards: the SPI link is the wire; the setpoint stream is the tick
        if self.wiring == "shm" and self.current_feedforward:
            raise ConfigError("current_feedforward: true needs wiring 'dds' (the model compensator's feedforward "
                              "is a per-tick message; the shared-memory wiring carries only the motors' wires)")
        self._backend_lock = threading.RLock()     # backend: tick thread vs parameters, services, diagnostics
        self._cloop = None
        self.tick_loop, self._tick_loop_reason = (
            tick_loop.choose(g("tick_loop").value, self.backend_name, self.wiring) if self.wiring == "shm"
            else ("python", f"wiring {self.wiring}"))
        self.backend = self._make_backend()
        self._zero_feedforward = {j: 0.0 for j in self.backend.joint_indices}
        self.gate = TickGate(wait_for_dynamics=g("wait_for_dynamics").value,
                             wait_for_setpoints=g("wait_for_setpoints").value,
                             period_ticks=bus.KINEMATICS_PERIOD_TICKS,
                             feedforward=self.current_feedforward,
                             wait_for_feedforward=g("wait_for_feedforward").value,
                             feedforward_hold_ticks=g("feedforward_hold_ticks").value)
        self._ff_missing_reported = 0
        self._q0 = self._initial_positions()
        self._home_ref = self._q0            # what the next homing takes as the joints' angles [rad]
        self._home_on_grid = False           # the next homing on the count grid (a rejoin; HallDecoder.home)
        self._pending_dynamics = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        depth = g("queue_depth").value
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        n = len(self.joint_names)
        self._duty_layout = _layout("duty", n)
        self.pub_duty = self.create_publisher(Float64MultiArray, bus.TOPIC_DUTY, qos)
        self.pub_state = self.create_publisher(DriverState, bus.TOPIC_DRIVER_STATE, qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        if self.wiring == "dds":
            if self.backend_name != "spi":
                self.create_subscription(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, self._on_sensor_frames, qos)
            self.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS, self._on_setpoints, qos)
            self.create_subscription(Dynamics, bus.TOPIC_DYNAMICS, self._on_dynamics, qos)
        if self.current_feedforward:
            self.create_subscription(Float64MultiArray, bus.TOPIC_FEEDFORWARD, self._on_feedforward, qos)
        self.create_service(Trigger, "~/reset_fault", self._on_reset_fault)
        self.create_timer(g("diagnostics_period_s").value, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))   # wall time, sim time or not
        self.ticks_done = 0
        self.bad_messages = 0
        self.last_tick = -1
        self.fault_latches = 0
        self.rejected_setpoints = {"non_finite": 0, "future_tick": 0}
        self._faulted: set[int] = set()   # joints whose FAULT bit was set on the last tick
        self._sensor_tick: int | None = None  # newest sensor frame's tick (the reference for setpoints)
        self._log_limit = _LogLimiter()
        self._tick_thread = None
        self._stop = threading.Event()
        if self.wiring == "shm":
            self._start_shm(qos)
        self.get_logger().info(f"driving {', '.join(self.joint_names)} with backend '{self.backend_name}', "
                               f"wiring {self.wiring}" +
                               (f" {self._harness_name!r}, tick loop {self.tick_loop} ({self._tick_loop_reason})"
                                if self.wiring == "shm" else "") +
                               (f", current feedforward from {bus.TOPIC_FEEDFORWARD}" if self.current_feedforward else ""))
        if self._tick_thread is not None:
            self._tick_thread.start()

    # --- shared-memory wiring: the tick thread ------------------------------------------------------
    def _start_shm(self, qos) -> None:
        """Plans and dynamics from DDS (executor thread), the motors' wires from the harness (tick
        thread), driver state and telemetry back to DDS through an outbox (never blocking the tick)."""
        g = self.get_parameter
        sys.setswitchinterval(1e-4)   # the tick thread gets the GIL within 0.1 ms of its wake-up, not 5 ms
        self._harness_name = g("wiring_name").value or wiring.default_name()
        self._state_every = g("state_every_ticks").value
        self._batch_ticks = g("telemetry_batch_ticks").value
        self._rt_priority = g("realtime_priority").value
        self._debug_delay_s = g("debug_tick_delay_us").value * 1e-6
        self._lockstep_warn_s = g("lockstep_timeout_s").value
        self._cloop = None
        if self.tick_loop == "compiled":     # the C loop owns the plans, the dynamics and the firmware's lock
            fws = [self.backend.firmware[j] for j in self.backend.joint_indices]
            self._cloop = self._make_cloop(fws)
            self._backend_lock = self._cloop
        self.plans = self._new_plans(self._q0)
        self._rejoin_wait_s = g("rejoin_wait_s").value
        self._epoch_first_tick = 0           # the first tick this driver ran in the current epoch
        self._last_joint_states = None       # (tick, {name: position rad}) of the newest /joint_states
        self._joint_states_seen = threading.Event()
        self._plan_seen = threading.Event()
        # /joint_states only while a restarted driver rejoins (_rejoin_reference): transient local, so the
        # controller's last joint state reaches it even when nothing moves; not subscribed otherwise (at
        # 100 Hz it would cost the executor thread a callback every 10 ms for nothing)
        self._joint_states_sub = None
        self._joint_states_wanted = False    # set by the tick thread; the executor applies it (below)
        self._joint_states_guard = self.create_guard_condition(self._subscribe_joint_states)
        self._plans_lock = threading.Lock()
        self.plans_rejected = 0
        self._dyn: dict[int, tuple] = {}           # tick -> (M_k, G_k), from the executor thread
        self._dyn_applied = -1
        self._dyn_cv = threading.Condition()
        self._outbox: collections.deque = collections.deque()
        self._batch: list[list[float]] = []
        # drained by a plain thread, not the executor (sdfc.outbox says why)
        self._outbox_guard = Outbox(self._drain_outbox, "driver_outbox", on_error=self._outbox_failed)
        # transient local: a recorder or orchestrator that matches late still gets the last batches
        self.pub_telemetry = self.create_publisher(Float64MultiArray, TOPIC_TELEMETRY, QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        plan_qos = QoSProfile(depth=8, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_plan_ack = self.create_publisher(PlanAck, plan.TOPIC_ACK, qos)
        self.create_subscription(Float64MultiArray, plan.TOPIC, self._on_plan, plan_qos)
        # the newest M_k/G_k count (KEEP_LAST 2, not queue_depth: a backlog would be stale gravity); lock-step
        # waits for each grid tick's dynamics, so one is in flight at a time
        self.create_subscription(Dynamics, bus.TOPIC_DYNAMICS, self._on_dynamics_shm, QoSProfile(
            depth=2, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST))
        self._last_state = None      # the newest driver_state, repeated while the sim holds (see _shm_loop)
        self._last_state_sent = 0.0
        self.harness_driver = None
        self.ticks_missed = 0    # real time: ticks this driver never saw (it was late); timing, not sensor
        self.ticks_from_hall_history = 0   # of those, the ones whose Hall codes it decoded from the history
        self.epoch = 0
        self.epochs_seen = 0
        self.sched = "default scheduler"
        self.lateness = wiring.LatenessStats()   # real time: wake-up against the tick's deadline [ns]
        self.release = wiring.LatenessStats()    # wake-up against the sim's publication of the frame [ns]
        self.work = wiring.LatenessStats()       # wake-up to the written answer [ns]
        self._output_thread = None
        if self._cloop is not None:
            self._tick_thread = threading.Thread(target=self._compiled_loop, name="driver_wiring", daemon=True)
            self._output_thread = threading.Thread(target=self._output_loop, name="driver_output", daemon=True)
        else:
            self._tick_thread = threading.Thread(target=self._shm_loop, name="driver_wiring", daemon=True)

    def _make_cloop(self, firmware):
        from sdfc.firmware import kernel

        loop = kernel.load().DriverLoop(firmware, list(self._q0), state_every=self._state_every,
                                        kinematics_period=bus.KINEMATICS_PERIOD_TICKS,
                                        wait_for_dynamics=bool(self.gate.wait_for_dynamics))
        loop.configure(debug_delay_ns=int(round(self._debug_delay_s * 1e9)))
        return loop

    def _new_plans(self, q_initial):
        """A plan buffer holding ``q_initial`` [rad]: the C loop's own, or a PlanBuffer."""
        if self._cloop is not None:
            return tick_loop.CompiledPlans(self._cloop, q_initial)
        return plan.PlanBuffer(q_initial)

    def _on_plan(self, msg: Float64MultiArray) -> None:
        try:
            plan_id, _epoch, traj = plan.unpack(msg.data)
        except FrameError as exc:
            self.plans_rejected += 1
            self._bad(exc)
            return
        with self._plans_lock:
            late_before = self.plans.plans_late
            self.plans.add(plan_id, traj)
            late = self.plans.plans_late > late_before
        late_ms = self.last_tick - traj.t_begin * 1e3
        if late and traj.segments and late_ms >= PLAN_LATE_WARN_MS:
            # its start had been sampled already: the setpoint jumps into the motion (one line per plan;
            # a hold, or a stop planned at the present and a few ticks late, is continuous)
            self.get_logger().warning(
                f"plan {plan_id} arrived {late_ms:.0f} ms late: it starts at {traj.t_begin:.3f} s, this driver had "
                f"run tick {self.last_tick}; its setpoints are taken from the present on (an unstamped goal "
                f"starts trajectory_node's plan_lead_s after its clock)")
        self._plan_seen.set()
        self.pub_plan_ack.publish(PlanAck(plan_id=plan_id, joint_index=list(self.backend.joint_indices)))

    def _on_dynamics_shm(self, msg: Dynamics) -> None:
        try:
            tick, M_k, G_k, _q = bus.unpack_dynamics(bus_messages.array_of_msg("dynamics", msg))
        except FrameError as exc:
            self._bad(exc)
            return
        if self._cloop is not None:
            if not self._cloop.push_dynamics(tick, M_k, G_k):
                self.gate.duplicates += 1
            return
        with self._dyn_cv:
            if tick > self._dyn_applied and tick not in self._dyn:
                self._dyn[tick] = (M_k, G_k)
                self._dyn_cv.notify_all()
            else:
                self.gate.duplicates += 1

    def _take_dynamics_shm(self, k: int, lockstep: bool):
        """Lock-step: dynamics(k-1) when (k-1) is on the 20-tick grid, waited for (a warning names the
        tick every lockstep_timeout_s); else (and in real time) the newest not applied yet, or None."""
        period = bus.KINEMATICS_PERIOD_TICKS
        # (only for a tick this driver ran itself: a driver restarted mid-run never sent the state that
        # dynamics(k-1) answers, so it takes the next dynamics that come)
        need = lockstep and self.gate.wait_for_dynamics and k >= 1 and (k - 1) % period == 0 and \
            k - 1 >= self._epoch_first_tick
        with self._dyn_cv:
            if need:
                waited = 0.0
                while (k - 1) not in self._dyn and not self._stop.is_set():
                    if not self._dyn_cv.wait(0.05):
                        waited += 0.05
                        if self._last_state is not None and int(self._last_state[0]) == k - 1 and \
                                round(waited / 0.05) % 2 == 0:
                            # every 0.1 s: our state of k-1 again, for a joint_state or kinematics node
                            # that matched late (they answer a repeat with their last message again)
                            self._outbox.append(("state", self._last_state))
                            self._outbox_guard.trigger()
                        if waited >= self._lockstep_warn_s:
                            self._outbox.append(("warn", f"tick {k}: still waiting for dynamics({k - 1}) from "
                                                 f"the kinematics node after {waited:.1f} s"))
                            self._outbox_guard.trigger()
                            waited = 0.0
            older = [t for t in self._dyn if t < k]
            if not older:
                return None
            t = max(older)
            payload = self._dyn[t]
            for t2 in older:
                del self._dyn[t2]
            self._dyn_applied = t
            return payload

    def _shm_loop(self) -> None:
        n_all = len(description.JOINTS)
        halls, currents = [0] * n_all, [0.0] * n_all
        idx = self.backend.joint_indices
        waiting_logged = False
        rt_asked = False
        drv = None
        last_k = -1
        try:
            while not self._stop.is_set():
                if drv is None:
                    drv, waiting_logged = self._attach_harness(idx, waiting_logged)
                    if drv is None:
                        continue
                f = drv.wait_frame(timeout_s=0.02)
                if f is None:
                    if self._batch:                      # idle (a held or paused sim): flush what we have
                        self._outbox.append(("telemetry", self._batch))
                        self._batch = []
                        self._outbox_guard.trigger()
                    now = time.monotonic()
                    if self._last_state is not None and now - self._last_state_sent > 0.1:
                        self._last_state_sent = now      # and repeat our state for nodes that matched late
                        self._outbox.append(("state", self._last_state))
                        self._outbox_guard.trigger()
                    continue
                k = f.tick
                realtime = f.mode == "realtime"
                if realtime:
                    t_wake = time.monotonic_ns()
                    self.lateness.record(t_wake - f.release_ns if f.release_ns else 0)   # from the tick's start
                    self.release.record(t_wake - max(f.published_ns, f.release_ns) if f.published_ns else 0)
                if not rt_asked:                 # the first frame: SCHED_FIFO for this thread in real time
                    rt_asked = True
                    self.sched = (wiring.try_realtime(self._rt_priority) if self._rt_priority and realtime
                                  else "default scheduler (lock-step)" if self._rt_priority
                                  else "default scheduler (realtime_priority 0)")
                    self._outbox.append(("log", f"{'real-time' if realtime else 'lock-step'} ticks: {self.sched}"))
                    self._outbox_guard.trigger()
                if f.new_epoch:
                    self._new_epoch(f.epoch, k)
                for i, j in enumerate(idx):
                    halls[j] = f.hall_codes[i]
                    currents[j] = f.currents_a[i]
                with self._plans_lock:
                    setpoints = self.plans.sample_tick(k)
                dynamics = self._take_dynamics_shm(k, not realtime)
                if self._stop.is_set():
                    return
                elapsed = k - last_k if 0 <= last_k < k and not f.new_epoch else 1
                if elapsed > 1:
                    self.ticks_missed += elapsed - 1
                last_k = k
                missed = None
                if elapsed > 1:                  # late: the ticks missed, from the harness' Hall history
                    missed = {j: f.missed_hall_codes(i, elapsed) for i, j in enumerate(idx)}
                    self.ticks_from_hall_history += len(missed[idx[0]])
                    elapsed -= len(missed[idx[0]])
                with self._backend_lock:
                    duties, states = self._tick_core(k, halls, currents, setpoints, dynamics, elapsed_ticks=elapsed,
                                                     missed_hall_codes=missed)
                if self._debug_delay_s:
                    time.sleep(self._debug_delay_s)
                drv.answer(duties)
                if realtime:
                    self.work.record(time.monotonic_ns() - t_wake)
                self._after_tick(k, states, setpoints)
        except Exception as exc:  # noqa: BLE001 (report, do not die silently)
            if not self._stop.is_set():
                self._outbox.append(("error", f"tick thread stopped: {type(exc).__name__}: {exc}"))
                self._outbox_guard.trigger()
                raise
        finally:
            if drv is not None:
                drv.close()

    def _attach_harness(self, idx, waiting_logged: bool):
        """(tick thread) HarnessDriver.attach for up to 0.5 s; (driver or None, waiting_logged)."""
        try:
            drv = wiring.HarnessDriver.attach(self._harness_name, idx, timeout_s=0.5)
        except WiringTimeout:
            if not waiting_logged:
                self._outbox.append(("log", f"waiting for the simulator's wiring harness {self._harness_name!r}"))
                self._outbox_guard.trigger()
            return None, True
        self.harness_driver = drv
        self._outbox.append(("log", f"attached to wiring harness {self._harness_name!r} for "
                             f"{', '.join(self.joint_names)}"))
        self._outbox_guard.trigger()
        return drv, waiting_logged

    def _cloop_attach(self, drv) -> None:
        self._cloop.attach(drv.name, list(drv._idx), drv.n_joints, drv._slice_s, drv._instance)

    def _compiled_loop(self) -> None:
        """The tick thread with ``tick_loop: compiled``: ``DriverLoop.run`` ticks in C without the GIL and
        returns only for what needs Python (the events below); ``_output_loop`` publishes its rows.
        The same protocol as :meth:`_shm_loop`, which stays the reference."""
        loop = self._cloop
        idx = self.backend.joint_indices
        waiting_logged = False
        drv = None
        self._output_thread.start()
        try:
            while not self._stop.is_set():
                if drv is None:
                    drv, waiting_logged = self._attach_harness(idx, waiting_logged)
                    if drv is None:
                        continue
                    self._cloop_attach(drv)
                ev = loop.run(0.02)
                kind = ev[0]
                if kind == "idle":
                    now = time.monotonic()
                    if self._last_state is not None and now - self._last_state_sent > 0.1:
                        self._last_state_sent = now      # repeat our state for nodes that matched late
                        self._outbox.append(("state", self._last_state))
                        self._outbox_guard.trigger()
                elif kind in ("sim_gone", "not_attached"):
                    loop.detach()                        # follow the sim: re-attach when a new one is there
                    drv._disconnect(release=False)
                    while not self._stop.is_set():
                        try:
                            if drv._try_open():
                                drv.reattaches += 1
                                self._cloop_attach(drv)
                                break
                        except WiringError:
                            pass
                        time.sleep(0.02)
                elif kind == "schedule":       # the first frame: the 1 kHz thread asks for SCHED_FIFO (real time)
                    self.sched = (wiring.try_realtime(self._rt_priority) if self._rt_priority and ev[2] == "realtime"
                                  else "default scheduler (lock-step)" if self._rt_priority
                                  else "default scheduler (realtime_priority 0)")
                    self._outbox.append(("log", f"{'real-time' if ev[2] == 'realtime' else 'lock-step'} ticks: "
                                                f"{self.sched} (compiled tick loop)"))
                    self._outbox_guard.trigger()
                elif kind == "new_epoch":
                    self._new_epoch(ev[2], ev[1])
                elif kind == "dyn_wait":
                    k, waited = ev[1], ev[2]
                    if self._last_state is not None and int(self._last_state[0]) == k - 1 and \
                            round(waited / 0.05) % 2 == 0:
                        self._outbox.append(("state", self._last_state))   # every 0.1 s (see _take_dynamics_shm)
                        self._outbox_guard.trigger()
                    if round(waited / 0.05) % max(1, round(self._lockstep_warn_s / 0.05)) == 0:
                        self._outbox.append(("warn", f"tick {k}: still waiting for dynamics({k - 1}) from "
                                             f"the kinematics node after {waited:.1f} s"))
                        self._outbox_guard.trigger()
                elif kind == "stopped":
                    break
                elif kind == "tick_error":     # where the Python firmware raises (an overflowing setpoint)
                    raise OverflowError(ev[1])
        except Exception as exc:  # noqa: BLE001 (report, do not die silently)
            if not self._stop.is_set():
                self._outbox.append(("error", f"tick thread stopped: {type(exc).__name__}: {exc}"))
                self._outbox_guard.trigger()
                raise
        finally:
            loop.request_stop()
            loop.detach()
            if drv is not None:
                drv.close()

    def _output_loop(self) -> None:
        """(plain thread, compiled tick loop) The loop's rows -> driver state, telemetry batches,
        lateness statistics, fault log lines; what :meth:`_after_tick` and :meth:`_tick_core` do
        after each tick of the Python loop. A drained block is handled with numpy (lateness
        histograms, telemetry rows) and only the rows to publish one by one; a block with a fault
        in it (or while a joint is faulted) row by row, as the fault log needs."""
        loop = self._cloop
        idx = self.backend.joint_indices
        width = loop.row_width
        out = tick_loop.TelemetryBatches(self._batch_ticks)
        epoch = None
        try:
            while not self._stop.is_set():
                buf = loop.drain(0.02)
                if not buf:
                    data = out.flush()                   # idle (a held or paused sim): flush what we have
                    if data is not None:
                        self._outbox.append(("telemetry", data))
                        self._outbox_guard.trigger()
                    continue
                a = tick_loop.block(buf, width)
                post = False
                cuts = [0, *(np.flatnonzero(a[1:, 3] != a[:-1, 3]) + 1), len(a)]
                for s0, s1 in zip(cuts[:-1], cuts[1:]):  # one segment per epoch
                    seg = a[s0:s1]
                    if int(seg[0, 3]) != epoch:
                        data = out.flush()
                        if data is not None:
                            self._outbox.append(("telemetry", data))
                        epoch = int(seg[0, 3])
                    flags = seg[:, 2].astype(np.int64)
                    rt = (flags & tick_loop.ROW_REALTIME) != 0
                    if rt.any():
                        self.lateness.record_many(seg[rt, 1])
                        self.release.record_many(seg[rt, 4])
                        self.work.record_many(seg[rt, 5])
                    self.ticks_done += len(seg)
                    self.last_tick = int(seg[-1, 0])
                    slow = self._faulted or bool((tick_loop.status_columns(seg, len(idx)) & _FAULT_BIT).any())
                    for r in (range(len(seg)) if slow else np.flatnonzero(flags & tick_loop.ROW_POST)):
                        row = tick_loop.row_at(seg, r)
                        if slow and (self._faulted or any(row.status(i) & _FAULT_BIT for i in range(len(idx)))):
                            self._track_faults(row.tick, row.driver_states(idx))
                        if row.flags & tick_loop.ROW_POST:   # published from here: one thread hop less
                            self._last_state = row.driver_state_array(idx)
                            self._last_state_sent = time.monotonic()
                            try:
                                self.pub_state.publish(bus_messages.msg_of_array("driver_state", self._last_state,
                                                                                 DriverState))
                            except Exception:  # noqa: BLE001 - a context shut down by a signal meanwhile
                                if self.context.ok():
                                    raise
                    for data in out.add(tick_loop.telemetry_block(seg, idx) if self._batch_ticks else None):
                        self._outbox.append(("telemetry", data))
                        post = True
                if post:
                    self._outbox_guard.trigger()
        except Exception as exc:  # noqa: BLE001
            if not self._stop.is_set():
                self._outbox.append(("error", f"output thread stopped: {type(exc).__name__}: {exc}"))
                self._outbox_guard.trigger()
                raise

    def _subscribe_joint_states(self) -> None:
        """(executor thread: a subscription is created or destroyed only between its waits) Subscribe
        /joint_states (transient local, depth 1) while ``_joint_states_wanted``, else drop it."""
        on = self._joint_states_wanted
        if on and self._joint_states_sub is None:
            self._joint_states_sub = self.create_subscription(
                JointState, "/joint_states", self._on_joint_states, QoSProfile(
                    depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
        elif not on and self._joint_states_sub is not None:
            self.destroy_subscription(self._joint_states_sub)
            self._joint_states_sub = None

    def _on_joint_states(self, msg: JointState) -> None:
        tick = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000
        if len(msg.position) == len(msg.name):
            self._last_joint_states = (tick, dict(zip(msg.name, msg.position)))
            self._joint_states_seen.set()

    def _rejoin_reference(self, k: int):
        """A driver started while the arm runs (its first frame is tick ``k`` > 0 of the epoch): the
        joints' angles [rad, arm-wide] from the newest /joint_states at or before tick ``k`` (what the
        previous driver last measured), after waiting up to ``rejoin_wait_s`` for it and for the
        plans; None when none came. A driver has only Hall sensors: this is how it learns where its
        joints are without going back to the start posture."""
        end = time.monotonic() + self._rejoin_wait_s
        self._joint_states_wanted = True                 # the executor subscribes
        self._joint_states_guard.trigger()
        self._joint_states_seen.wait(self._rejoin_wait_s)
        self._plan_seen.wait(max(0.0, end - time.monotonic()))
        self._joint_states_wanted = False                # and unsubscribes: rejoined
        self._joint_states_guard.trigger()
        js = self._last_joint_states
        if js is None or js[0] > k or not all(n in js[1] for n in self.joint_names):
            return None
        q = list(self._q0)
        for j, n in zip(self.backend.joint_indices, self.joint_names):
            q[j] = float(js[1][n])
        return q if all(math.isfinite(v) for v in q) else None

    def _new_epoch(self, epoch: int, k: int) -> None:
        """First frame after attaching, or the sim was reset: re-home, forget plans and dynamics.
        Attached mid-run where a driver was before (a restart, tick ``k`` > 0): re-home on the last measured joint
        state and keep the plans that came (the trajectory node's transient-local history)."""
        with self._backend_lock:
            self.backend.homed = False
        self._epoch_first_tick = k
        joined = k > 0 and not self.epochs_seen and getattr(self.harness_driver, "rejoined", False)
        ref = self._rejoin_reference(k) if joined else None
        self._home_ref = ref if ref is not None else self._q0
        # a rejoin homes on its predecessor's angles on the count grid, where the code corrects what
        # the joint moved meanwhile (HallDecoder.home); at power-up the sector it stands in is q0
        self._home_on_grid = ref is not None
        with self._plans_lock:
            if ref is None:
                self.plans.reset()
            elif not self.plans.plans_received:   # no plan (yet): hold where the joints are
                self.plans = self._new_plans(ref)
        if joined:
            where = (f"re-homing on /joint_states of tick {self._last_joint_states[0]}" if ref is not None else
                     f"no /joint_states within {self._rejoin_wait_s} s: homing on initial_keyframe")
            self._outbox.append(("warn", f"joined a running arm at tick {k} (driver restarted): {where}; "
                                         f"{self.plans.plans_received} plan(s) held"))
            self._outbox_guard.trigger()
        if self._cloop is not None:
            self._cloop.clear_dynamics()
            self._cloop.set_home(list(self._home_ref), self._home_on_grid)   # homed on this frame's Hall codes
        with self._dyn_cv:
            self._dyn.clear()
            self._dyn_applied = -1
        self._batch = []
        if self.epochs_seen:
            self._outbox.append(("warn", f"wiring epoch {epoch} (simulator reset or restarted) at tick {k}: re-homing"))
            self._outbox_guard.trigger()
        self.epoch = epoch
        self.epochs_seen += 1

    def _after_tick(self, k: int, states, setpoints) -> None:
        """Driver state every state_every_ticks and on the kinematics grid; telemetry batches."""
        post = False
        # (and on the first tick after joining a running arm: the others may wait in lock-step for the
        # dynamics of the tick before it, which joint_state_node completes with this record)
        if k % self._state_every == 0 or k % bus.KINEMATICS_PERIOD_TICKS == 0 or k == self._epoch_first_tick:
            self._last_state = bus.pack_driver_state(k, states)
            self._last_state_sent = time.monotonic()
            self._outbox.append(("state", self._last_state))
            post = True
        if self._batch_ticks:
            row = [float(k)]
            q_d, qd_d, qdd_d = setpoints
            for st in states:
                j = st.joint_index
                row += (float(j), st.q_hall_rad, st.qd_filtered_rad_s, st.i_servo_a, st.i_sdfc_a, st.i_total_a,
                        st.i_measured_a, st.duty, float(st.status), q_d[j], qd_d[j], qdd_d[j])
            self._batch.append(row)
            if len(self._batch) >= self._batch_ticks:
                self._outbox.append(("telemetry", self._batch))
                self._batch = []
                post = True
        if post:
            self._outbox_guard.trigger()

    def _outbox_failed(self, exc: BaseException) -> None:
        print(f"driver_node: publishing from the tick thread failed: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _drain_outbox(self) -> None:
        box = self._outbox
        while box:
            kind, payload = box.popleft()
            if not self.context.ok():      # shut down (a signal): nothing can be published any more
                continue
            if kind == "state":
                self.pub_state.publish(bus_messages.msg_of_array("driver_state", payload, DriverState))
            elif kind == "telemetry":      # rows (the Python loop) or packed (TelemetryBatches)
                data = bus.pack_batch(payload) if isinstance(payload, list) else payload
                self.pub_telemetry.publish(Float64MultiArray(data=data))
            elif kind == "log":
                self.get_logger().info(payload)
            elif kind == "warn":
                self.get_logger().warning(payload)
            elif kind == "error":
                self.get_logger().error(payload)

    # --- parameters ------------------------------------------------------------------------------
    def _declare_node_parameters(self) -> None:
        def ro(desc, ptype, **kw):
            return ParameterDescriptor(description=desc, type=ptype, read_only=True, **kw)

        S, B, D, I = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_BOOL,
                      ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER)
        self.declare_parameter("joint", "J1", ro("the joint this node drives (J1..J7); ignored when 'joints' is set", S,
                                                 additional_constraints="one of: " + ", ".join(description.JOINTS)))
        self.declare_parameter("joints", Parameter.Type.STRING_ARRAY, ro(
            "several joints in one node (bus mode, like the paper's SPI + RS485 chain), e.g. [J1, ..., J7]",
            ParameterType.PARAMETER_STRING_ARRAY))
        self.declare_parameter("backend", "sim", ro("sim: firmware emulation on the simulator's sensor frames; "
                                                    "emulated: emulated driver boards behind the SPI codec; "
                                                    "spi: real boards over Linux spidev", S,
                                                    additional_constraints="one of: " + ", ".join(BACKENDS)))
        self.declare_parameter("config_file", "", ro("driver.yaml with the firmware defaults ('' = the package's)", S))
        self.declare_parameter("sdfc_gains_file", "", ro(
            "SDFC gains in SI (sdfc_gains.yaml layout); '' = the committed tuned gains "
            "(sdfc_description/config/sdfc_gains_tuned.yaml, what the README's results use), 'table6' = "
            "the paper's Table 6 converted", S))
        self.declare_parameter("initial_keyframe", "home", ro(
            "posture (sdfc_description/config/postures.yaml) the arm powers up in: homing reference", S))
        self.declare_parameter("initial_positions", Parameter.Type.DOUBLE_ARRAY, ro(
            "homing reference [rad], 7 values; overrides initial_keyframe", ParameterType.PARAMETER_DOUBLE_ARRAY))
        self.declare_parameter("wait_for_dynamics", True, ParameterDescriptor(
            description="lock-step: tick k waits for dynamics(k-1) when (k-1) % 20 == 0; false: use the latest",
            type=B))
        self.declare_parameter("wait_for_setpoints", True, ParameterDescriptor(
            description="lock-step: tick k waits for setpoints(k); false: run on the sensor frame alone", type=B))
        self.declare_parameter("current_feedforward", False, ro(
            "true: take an external current feedforward per tick from " + bus.TOPIC_FEEDFORWARD +
            " ([tick, (joint_index, i_ff_a) x n], model_feedforward_node) and add it in place of the SDFC "
            "(backend sim only)", B))
        self.declare_parameter("wait_for_feedforward", True, ParameterDescriptor(
            description="with current_feedforward, lock-step: tick k waits for feedforward(k); false: use the "
                        "newest, held up to feedforward_hold_ticks, then 0 A", type=B))
        self.declare_parameter("feedforward_hold_ticks", 10, ParameterDescriptor(
            description="with current_feedforward and wait_for_feedforward false: ticks an older feedforward "
                        "is held before the drivers fall back to 0 A (counted in /diagnostics) [ticks]", type=I,
            integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)]))
        self.declare_parameter("diagnostics_period_s", 1.0, ro(
            "period of /diagnostics [s]", D, floating_point_range=[FloatingPointRange(from_value=0.05, to_value=60.0)]))
        self.declare_parameter("queue_depth", 100, ro(
            "depth of the bus subscriptions and publishers [messages]", I,
            integer_range=[IntegerRange(from_value=1, to_value=10000, step=1)]))
        self.declare_parameter("wiring", "shm", ro(
            "the motors' wires: shm (the simulator's shared-memory harness, sdfc.wiring: Hall codes, currents "
            "and duties per 1 ms tick without DDS; setpoints sampled from /sdfc/trajectory/plan) or dds (a topic "
            "message per tick each way: sensor_frames, setpoints, duty; slow); backend spi always uses its link", S,
            additional_constraints="one of: " + ", ".join(WIRINGS)))
        self.declare_parameter("wiring_name", "", ro(
            "wiring shm: the harness name ('' = sdfc_wiring_<ROS_DOMAIN_ID>, as sim_node's default)", S))
        self.declare_parameter("state_every_ticks", 10, ro(
            "wiring shm: publish /sdfc/bus/driver_state every this many ticks, and on every 20-tick kinematics "
            "tick [ticks]", I, integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)]))
        self.declare_parameter("telemetry_batch_ticks", 50, ro(
            "wiring shm: ticks per /sdfc/bus/driver_telemetry batch (every tick's state and setpoints, for "
            "recorders; 0 = off) [ticks]", I, integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)]))
        self.declare_parameter("realtime_priority", 50, ro(
            "wiring shm, real time: SCHED_FIFO priority asked for the tick thread (0 = the default scheduler); "
            "a log line says what was granted", I, integer_range=[IntegerRange(from_value=0, to_value=99, step=1)]))
        self.declare_parameter("lockstep_timeout_s", 2.0, ro(
            "wiring shm, lock-step: warn (and keep waiting) when dynamics(k-1) takes longer [s]", D,
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=600.0)]))
        self.declare_parameter("rejoin_wait_s", 10.0, ro(
            "wiring shm: a driver whose first frame is mid-run (it was restarted) waits this long for the last "
            "/joint_states and the trajectory plans before it re-homes on them [s]; without them it homes on "
            "initial_keyframe", D, floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0)]))
        self.declare_parameter("tick_loop", "auto", ro(
            "wiring shm, backend sim: the 1 kHz loop: compiled (C, GIL-free: harness, plans, firmware; "
            "sdfc.firmware.tick_loop) | python (the reference) | auto (compiled when it builds here; the "
            "start-up line says which runs)", S, additional_constraints="one of: " + ", ".join(tick_loop.CHOICES)))
        self.declare_parameter("debug_tick_delay_us", 0.0, ro(
            "test only: sleep this long in every tick before answering, to make a deliberately slow driver [us]", D,
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)]))
        self.declare_parameter("spi_device", "/dev/spidev0.0", ro("backend spi: the spidev device", S))
        self.declare_parameter("spi_speed_hz", 4_000_000, ro(
            "backend spi: clock [Hz]", I, integer_range=[IntegerRange(from_value=1000, to_value=50_000_000, step=1)]))

    def _optional(self, name: str):
        """Value of a parameter declared without a default, None when it was not given."""
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return None

    def _joint_changes(self, params) -> dict[int, dict]:
        """Group '<joint>.<field>' parameters by joint index."""
        out: dict[int, dict] = {}
        for p in params:
            joint, _, field = p.name.partition(".")
            if field and joint in self.joint_names:
                out.setdefault(description.JOINTS.index(joint), {})[field] = p.value
        return out

    def _validate_parameters(self, params) -> SetParametersResult:
        try:
            changes = self._joint_changes(params)
            if changes and self.backend_name == "spi":
                return SetParametersResult(successful=False, reason=(
                    "backend spi: the SPI codec v1 carries no configuration frames; set gains on the boards"))
            for j, ch in changes.items():
                self.configs[j].with_changes(**ch)  # raises ConfigError with the field and the range
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        for p in params:
            if p.name == "wait_for_dynamics":
                self.gate.wait_for_dynamics = p.value
                if getattr(self, "_cloop", None) is not None:
                    self._cloop.configure(wait_for_dynamics=bool(p.value))
            elif p.name == "wait_for_setpoints":
                self.gate.wait_for_setpoints = p.value
            elif p.name == "wait_for_feedforward":
                self.gate.wait_for_feedforward = p.value
            elif p.name == "feedforward_hold_ticks":
                self.gate.feedforward_hold_ticks = p.value
        for j, ch in self._joint_changes(params).items():
            cfg = self.configs[j].with_changes(**ch)
            with self._backend_lock:
                self.backend.configure(j, cfg)
            self.configs[j] = cfg
            self.get_logger().info(f"{description.JOINTS[j]}: applied {', '.join(f'{k}={v!r}' for k, v in ch.items())}")

    # --- backend -----------------------------------------------------------------------------------
    def _make_backend(self):
        if self.backend_name == "sim":
            if self.tick_loop == "compiled":
                return LocalDrivers(self.configs, kernel="compiled")
            return LocalDrivers(self.configs)
        from sdfc.spi import codec
        from sdfc.spi.boards import BoardDrivers

        if self.backend_name == "emulated":
            return BoardDrivers(self.configs, emulate=True)
        from sdfc.spi.spidev import SpidevTransport

        device = self.get_parameter("spi_device").value
        speed = self.get_parameter("spi_speed_hz").value
        transport = SpidevTransport(device, speed, codec.STATE_LEN)  # TransportError if absent
        return BoardDrivers(self.configs, transport_for=lambda board: transport)

    def _initial_positions(self) -> list[float]:
        q = self._optional("initial_positions")
        if q:
            if len(q) != len(description.JOINTS) or not all(math.isfinite(v) for v in q):
                raise ConfigError(f"initial_positions must be {len(description.JOINTS)} finite angles [rad], got {list(q)}")
            return list(q)
        name = self.get_parameter("initial_keyframe").value
        postures = description.load_postures()
        if name not in postures:
            raise ConfigError(f"initial_keyframe {name!r} is not one of {', '.join(postures)}")
        return postures[name]

    # --- bus ------------------------------------------------------------------------------------------
    def _on_sensor_frames(self, msg: Float64MultiArray) -> None:
        try:
            tick, halls, currents = bus.unpack_sensor_frames(msg.data)
        except FrameError as exc:
            self._bad(exc)
            return
        self.gate.add_sensor(tick, (halls, currents))
        if self._sensor_tick is None or tick > self._sensor_tick or self.gate.restarted:
            self._sensor_tick = tick
        if self.gate.restarted:
            self.gate.restarted = False
            self.backend.homed = False
            self.get_logger().warn("sensor frames restarted at tick 0 (simulator reset): re-homing")
        self._drain()

    def _on_setpoints(self, msg: Float64MultiArray) -> None:
        try:
            tick, q, qd, qdd = bus.unpack_setpoints(msg.data)
        except FrameError as exc:
            self._bad(exc)
            return
        setpoints = (q, qd, qdd)
        if not all(map(math.isfinite, msg.data)):   # NaN or inf anywhere
            self._reject_setpoints("non_finite", tick, self._non_finite_reason(q, qd, qdd))
            setpoints = None   # tick k still runs, without setpoints: the firmware holds (SETPOINT_MISSING)
        elif self._sensor_tick is not None and tick > self._sensor_tick + SETPOINT_LEAD_TICKS \
                and self.backend_name != "spi":
            self._reject_setpoints("future_tick", tick, f"the newest sensor frame is tick {self._sensor_tick} "
                                   f"(at most {SETPOINT_LEAD_TICKS} ticks ahead are accepted)")
            return
        if self.backend_name == "spi":  # real boards: the setpoint stream is the tick
            self._run_tick(tick, None, setpoints, self._take_dynamics(tick))
            return
        self.gate.add_setpoints(tick, setpoints)
        self._drain()

    @staticmethod
    def _non_finite_reason(q, qd, qdd) -> str:
        for what, values in (("q_d", q), ("qd_d", qd), ("qdd_d", qdd)):
            for j, v in enumerate(values):
                if not math.isfinite(v):
                    return f"{what} of {description.JOINTS[j]} is {v!r}"
        return "a non-finite value"

    def _reject_setpoints(self, kind: str, tick: int, reason: str) -> None:
        self.rejected_setpoints[kind] += 1
        held_back = self._log_limit.take(("setpoints", kind))
        if held_back is not None:
            then = "the tick runs without them (the firmware holds)" if kind == "non_finite" else "dropped"
            self.get_logger().warning(
                f"rejected setpoints for tick {tick}: {reason}; {then} ({self.rejected_setpoints[kind]} "
                f"{kind.replace('_', '-')} rejections so far" + (f", {held_back} not logged" if held_back else "") + ")")

    def _on_dynamics(self, msg: Dynamics) -> None:
        try:
            tick, M_k, G_k, _q = bus.unpack_dynamics(bus_messages.array_of_msg("dynamics", msg))
        except FrameError as exc:
            self._bad(exc)
            return
        if self.backend_name == "spi":
            self._pending_dynamics = (M_k, G_k)
            return
        self.gate.add_dynamics(tick, (M_k, G_k))
        self._drain()

    def _on_feedforward(self, msg: Float64MultiArray) -> None:
        try:
            tick, currents = bus.unpack_feedforward(msg.data)
            missing = [description.JOINTS[j] for j in self.backend.joint_indices if j not in currents]
            if missing:
                raise FrameError(f"feedforward for tick {tick} has no current for {', '.join(missing)}")
        except FrameError as exc:
            self._bad(exc)
            return
        self.gate.add_feedforward(tick, currents)
        self._drain()

    def _take_dynamics(self, tick):
        dyn, self._pending_dynamics = self._pending_dynamics, None
        return dyn

    def _bad(self, exc: Exception) -> None:
        self.bad_messages += 1
        self.get_logger().warn(f"dropped a bus message: {exc}", throttle_duration_sec=1.0)

    def _drain(self) -> None:
        for k, sensor, setpoints, dynamics, feedforward in self.gate.ready():
            if self.current_feedforward and feedforward is None:
                feedforward = self._zero_feedforward  # no fresh or held feedforward: 0 A, never a stale one
                self.get_logger().warn(f"tick {k}: no current feedforward within feedforward_hold_ticks: 0 A "
                                       f"({self.gate.feedforward_missing} ticks so far)", throttle_duration_sec=1.0)
            self._run_tick(k, sensor, setpoints, dynamics, feedforward)

    def _tick_core(self, k, halls, currents, setpoints, dynamics, feedforward=None, elapsed_ticks=1,
                   missed_hall_codes=None):
        """Home if needed, run the backend's tick k; (duties, states). Both wirings.
        ``missed_hall_codes`` (by joint index) / ``elapsed_ticks`` > 1: ticks were missed since the
        last one (a late emulated driver): their Hall codes from the harness' history, and the
        ticks before them it did not cover."""
        if not self.backend.homed:
            try:
                self.backend.home(self._home_ref, halls, on_grid=self._home_on_grid)
            except SdfcError as exc:
                self.get_logger().error(f"homing at tick {k} failed: {exc}", throttle_duration_sec=1.0)
            elapsed_ticks, missed_hall_codes = 1, None
        if (elapsed_ticks > 1 or missed_hall_codes) and isinstance(self.backend, LocalDrivers):
            duties, states = self.backend.step(k, halls, currents, setpoints, dynamics, elapsed_ticks=elapsed_ticks,
                                               missed_hall_codes=missed_hall_codes)
        elif feedforward is None:
            duties, states = self.backend.step(k, halls, currents, setpoints, dynamics)
        else:
            duties, states = self.backend.step(k, halls, currents, setpoints, dynamics, feedforward)
        self.ticks_done += 1
        self.last_tick = k
        if self._faulted or any(s.status & _FAULT_BIT for s in states):
            self._track_faults(k, states)
        return duties, states

    def _run_tick(self, k, sensor, setpoints, dynamics, feedforward=None) -> None:
        halls, currents = sensor if sensor is not None else (None, None)
        duties, states = self._tick_core(k, halls, currents, setpoints, dynamics, feedforward)
        if duties is not None:
            msg = Float64MultiArray(layout=self._duty_layout,
                                    data=bus.pack_duty(k, [s.joint_index for s in states], duties))
            self.pub_duty.publish(msg)
        self.pub_state.publish(bus_messages.msg_of_array("driver_state", bus.pack_driver_state(k, states), DriverState))

    def _track_faults(self, k: int, states) -> None:
        """One error line per fault latch (rate-limited per joint and fault kind)."""
        faulted = {s.joint_index for s in states if s.status & _FAULT_BIT}
        for j in sorted(faulted - self._faulted):
            self.fault_latches += 1
            _, fault, counters = self.backend.diagnostics(j)
            name = _fault_name(fault)
            held_back = self._log_limit.take(("fault", j, fault))
            if held_back is None:
                continue
            detail = {"HALL": ("hall_invalid", "hall_jumps"), "OVERCURRENT": ("overcurrent_events",)}.get(name, ())
            extra = ", ".join(f"{c} {counters[c]}" for c in detail if c in counters)
            self.get_logger().error(
                f"{description.JOINTS[j]}: fault {name} latched at tick {k}" + (f" ({extra})" if extra else "") +
                "; duty 0 until ~/reset_fault" + (f" ({held_back} more latches not logged)" if held_back else ""))
        self._faulted = faulted

    # --- services, diagnostics ----------------------------------------------------------------------------
    def _on_reset_fault(self, request, response):
        with self._backend_lock:
            had = self.backend.reset_faults()
        self._faulted.clear()  # a fault on the next tick is a new latch (logged again)
        faults = {description.JOINTS[j]: _fault_name(f) for j, f in had.items() if f}
        response.success = True
        response.message = (f"reset {', '.join(self.joint_names)}; faults were: " +
                            (", ".join(f"{j} {n}" for j, n in faults.items()) if faults else "none"))
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        k = max(self.last_tick, 0)                  # stamped with the tick (sim time): no /clock needed
        arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        ff_missing_now = self.gate.feedforward_missing - self._ff_missing_reported
        self._ff_missing_reported = self.gate.feedforward_missing
        for name in self.joint_names:
            j = description.JOINTS.index(name)
            if self._cloop is not None:
                # a snapshot without the tick lock: each field is one aligned word of the firmware's
                # struct; taking the lock from a Python thread could make the 1 kHz loop wait for it
                status, fault, counters = self.backend.diagnostics(j)
            else:
                with self._backend_lock:
                    status, fault, counters = self.backend.diagnostics(j)
            st = DiagnosticStatus(name=f"sdfc_driver: {name}", hardware_id=name)
            if fault:
                st.level, st.message = DiagnosticStatus.ERROR, f"fault {_fault_name(fault)} (call ~/reset_fault)"
            elif status & _WARN_BITS:
                st.level = DiagnosticStatus.WARN
                st.message = ", ".join(b.name for b in Status if b & status and b & _WARN_BITS)
            elif ff_missing_now:
                st.level = DiagnosticStatus.WARN
                st.message = f"current feedforward missing on {ff_missing_now} ticks since the last report: 0 A used"
            else:
                st.level, st.message = DiagnosticStatus.OK, "ok"
            values = {"backend": self.backend_name, "last_tick": self.last_tick, "ticks_done": self.ticks_done,
                      "status_bits": f"0x{status:04X}", "fault": fault, "bad_messages": self.bad_messages,
                      "duplicate_messages": self.gate.duplicates, "fault_latches": self.fault_latches,
                      "rejected_setpoints_non_finite": self.rejected_setpoints["non_finite"],
                      "rejected_setpoints_future_tick": self.rejected_setpoints["future_tick"], **counters}
            if self.current_feedforward:
                values.update(feedforward_held_ticks=self.gate.feedforward_held,
                              feedforward_missing_ticks=self.gate.feedforward_missing)
            if self.wiring == "shm":
                values.update(self._shm_diagnostics(j))
                if values.get("safe") == "True" and st.level == DiagnosticStatus.OK:
                    st.level, st.message = DiagnosticStatus.WARN, "power stage in the safe state (timing fault)"
            st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
            arr.status.append(st)
        self.pub_diag.publish(arr)

    def _shm_diagnostics(self, j: int) -> dict:
        """wiring shm: harness, epoch, plans, lateness, and the sim's timing-fault counters of joint j."""
        if self._cloop is not None:
            c = self._cloop.counters()
            self.ticks_missed, self.ticks_from_hall_history = c["ticks_missed"], c["ticks_from_hall_history"]
        out = {"wiring": f"shm {self._harness_name}", "epoch": self.epoch, "scheduler": self.sched,
               "tick_loop": self.tick_loop,
               "ticks_missed": self.ticks_missed, "ticks_from_hall_history": self.ticks_from_hall_history,
               "plans_received": self.plans.plans_received, "plans_late": self.plans.plans_late,
               "plans_rejected": self.plans_rejected}
        if self._cloop is not None:   # lock-step: the time the 1 kHz loop waited for M_k, G_k (section 3.3's 20 ms grid)
            out.update(dynamics_waits=c["dynamics_waits"], dynamics_wait_s=f"{c['dynamics_wait_s']:.3f}")
        for key, stats in (("wake_lateness", self.lateness), ("release_latency", self.release),
                           ("tick_work", self.work)):
            out.update(stats.diagnostic_values(key))
        drv = self.harness_driver
        if drv is not None:
            for c in drv.sim_counters():
                if c.get("joint") == description.JOINTS[j]:
                    out.update({key: str(v) for key, v in c.items() if key != "joint"})
        return out

    def destroy_node(self):
        self._stop.set()
        if getattr(self, "_cloop", None) is not None:
            c = self._cloop.counters()
            with contextlib.suppress(Exception):   # (a context already shut down by the signal)
                self.get_logger().info(
                    f"compiled tick loop: {self.ticks_done} ticks, {c['ticks_missed']} missed "
                    f"({c['ticks_from_hall_history']} decoded from the Hall history); lock-step waits for "
                    f"dynamics: {c['dynamics_waits']} ({c['dynamics_wait_s']:.2f} s)")
            self._cloop.request_stop()
            if self._output_thread is not None and self._output_thread.is_alive():
                self._output_thread.join(timeout=2.0)
        if self._tick_thread is not None and self._tick_thread.is_alive():
            with self._dyn_cv:
                self._dyn_cv.notify_all()
            self._tick_thread.join(timeout=2.0)
        if getattr(self, "_outbox_guard", None) is not None:
            self._outbox_guard.stop()
        return super().destroy_node()


def main(args=None) -> int:
    argv = sys.argv if args is None else args
    die_with_supervisor()   # no orphan when whoever started us dies
    sigint_without_keyboard_interrupt()   # Ctrl-C: the context's shutdown, no exception mid-bytecode
    rclpy.init(args=argv)
    node = None
    rc = 0
    exit_after_shutdown(rclpy.ok, lambda: rc)   # gone within 6 s of a SIGINT/SIGTERM whatever hangs
    try:
        node = DriverNode(node_name=bus.driver_node_name(argv))
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not shutting_down(rclpy.ok):
            raise   # (else: SIGINT shut the context down during a take; the signalled exit, see node_common)
    except (ConfigError, TransportError, DescriptionError, ParameterException) as exc:
        print(f"driver_node: {exc}", file=sys.stderr)   # e.g. a bad value or type of a parameter
        rc = 1
    finally:
        with bounded_teardown(rc):   # (a hung middleware teardown: leave, do not wait for SIGKILL)
            if node is not None:
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
    return rc


if __name__ == "__main__":
    sys.exit(main())
