"""ROS-mode experiments (`sdfc experiment NAME --mode ros`): the same runs on the ROS graph.

A tool, not core: it imports rclpy (the core modules never do). :func:`run_ros` starts the
graph of :mod:`sdfc.bringup` in lock-step (bus driver layout by default) and runs the same
experiment functions as the in-process mode (:data:`sdfc.experiments.RUNNERS`) against a
:class:`RosSession`, which has the interface of :class:`sdfc.experiments.Session`:

* the RunLog is assembled from the bus topics (sensor_frames, setpoints, driver_state,
  ground_truth, dynamics), one row per tick, by a subscriber in this process;
* moves are planned here with the same generator (for the events and their ticks) and sent to
  trajectory_node as JointTrajectory goals stamped with their exact start time, so it starts
  them at the same tick as the in-process run; the speed fraction goes as its parameter;
* the sim's ``hold_at_tick`` parameter is the barrier between the two: before a goal for
  tick k0 the sim is held at tick k0 - 1 (every node has done that tick and waits), the goal is
  sent and accepted, then the hold is raised. Reading the log (metrics) holds the graph at the
  session's tick - 1 and waits until every stream has it;
* after the run, the recorded setpoints are checked against the planned trajectory tick by
  tick and every stream for gaps (a missed message is an error, never a silent difference).

Same tick order as the harness (docs/INTERFACES.md), same plant seed, firmware config and
gains file, same homing (keyframe ``home``), so in lock-step the report's numbers equal the
in-process ones. Compensator ``model`` adds model_feedforward_node (the in-process
``RigidBodyFeedforward`` on the drivers' Hall positions of tick k-1 and the setpoints of tick k)
and the drivers take its current feedforward (``current_feedforward: true``): one more hop per
tick. Compensator ``sdfc-paper`` gives the drivers the paper profile's firmware fields as
per-joint parameters and the paper gains file (``sdfc.compensators``), as the in-process
Session builds its firmware. Not available in ROS mode: moves with a custom ramp.
"""
from __future__ import annotations

import array
import json
import math
import pathlib
import threading
import time

import numpy as np
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sdfc_msgs.msg import DriverState, Dynamics, GroundTruth, PlanAck
from std_msgs.msg import Float64MultiArray, Header, String
from builtin_interfaces.msg import Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdfc import bags, bringup, bus, bus_messages, compensators, description, experiments, plan
from sdfc import wiring as harness
from sdfc import trajectory as tj
from sdfc.description import JOINTS
from sdfc.errors import BringupError, ConfigError, FrameError, TrajectoryError
from sdfc.runlog import TOPIC_OF, RunLog

TICK_S = bus.TICK_S
NS_PER_TICK = 1_000_000
PER_TICK = ("sensor_frames", "setpoints", "driver_state", "ground_truth")
TOPIC_GOALS = "/sdfc/trajectory/joint_trajectory"
TOPIC_SIM_TELEMETRY = "/sdfc/sim/telemetry"            # sim_node, wiring shm
TOPIC_DRIVER_TELEMETRY = "/sdfc/bus/driver_telemetry"  # driver_node, wiring shm
TOPIC_STATUS = "/sdfc/trajectory/status"
SERVICE_RETRY_S = 3.0     # a parameter service call unanswered this long is sent again [s]
SERVICE_TIMEOUT_S = 60.0  # and given up after this long [s]
RAMP = tj.RampTimes(0.5, 1.0)   # the in-process Session's ramp (experiment 1: accel 0.5 s, decel 1 s)
REALTIME_START_LEAD_TICKS = 1000   # real time: the session starts 1 s after the graph's current tick
REALTIME_GOAL_LEAD_TICKS = 1000    # real time: a goal goes out 1 s before its start tick (plan acks under load)


def _stamp(tick: int) -> Time:
    ns = int(tick) * NS_PER_TICK
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --- the RunLog from the bus ---------------------------------------------------------------------
def _batch_rows(data) -> np.ndarray:
    """bus.pack_batch's rows as one (n, width) float64 block (a view of the message's buffer);
    FrameError on a malformed array."""
    a = np.frombuffer(data, dtype=np.float64) if isinstance(data, array.array) else np.asarray(data, dtype=np.float64)
    if a.size < 2:
        raise FrameError(f"batch: length {a.size} < 2")
    n, width = a[0], a[1]
    if n != int(n) or width != int(width) or n < 0 or (width < 1 and n):
        raise FrameError(f"batch: header {n!r}, {width!r} is not (n_rows, row_width)")
    n, width = int(n), int(width)
    if a.size != 2 + n * width:
        raise FrameError(f"batch: length {a.size}, expected 2 + {n} x {width}")
    return a[2:].reshape(n, width) if n else a[2:2].reshape(0, max(width, 1))



class BusRecorder:
    """Appends bus arrays to a RunLog, one row per tick and stream, in tick order.

    Repeats of a tick (the sim re-sends a held tick's frames) are dropped; driver_state records
    of one tick from several driver nodes are merged into one row (joint order); a tick that
    skips ahead is recorded in ``gaps``. ``last[stream]`` is the newest tick appended.
    """

    def __init__(self, log: RunLog):
        self.log = log
        self.last = {s: -1 for s in (*PER_TICK, "dynamics")}
        self.gaps: list[tuple[str, int, int]] = []
        self.duplicates = 0
        self._driver_open: dict[int, dict[int, list[float]]] = {}
        self._win = None                     # on_driver_telemetry's staging window (see _stage)
        self._win_in = None
        self._win_base = 0
        self.joint_last = [-1] * len(JOINTS)   # per joint: the newest tick its driver telemetry brought
        self.cond = threading.Condition()

    def _append(self, stream: str, tick: int, row, step: int = 1, notify: bool = True) -> None:
        last = self.last[stream]
        if tick <= last:
            self.duplicates += 1
            return
        expected = last + step if last >= 0 else 0
        if tick != expected:
            self.gaps.append((stream, expected, tick))
        with self.cond:
            self.log.append(stream, row)
            self.last[stream] = tick
            if notify:
                self.cond.notify_all()

    def _notify(self) -> None:
        with self.cond:
            self.cond.notify_all()

    def on_array(self, stream: str, data) -> None:
        tick = int(data[0])
        if stream == "driver_state":
            self._on_driver_state(tick, data)
        elif stream == "dynamics":
            self._append(stream, tick, data, bus.KINEMATICS_PERIOD_TICKS)
        else:
            self._append(stream, tick, data)

    def _append_block(self, stream: str, rows: np.ndarray, step: int = 1) -> None:
        """:meth:`_append` for a block of rows (column 0 the tick), without a Python step per row:
        rows whose tick is not after every tick before them are duplicates, jumps are gaps."""
        if not rows.shape[0]:
            return
        ticks = rows[:, 0].astype(np.int64)
        last = self.last[stream]
        before = np.maximum.accumulate(np.concatenate(([last], ticks)))[:-1]   # the newest tick before each
        keep = ticks > before
        self.duplicates += int(rows.shape[0] - keep.sum())
        if not keep.any():
            return
        ticks, rows = ticks[keep], rows[keep]
        expected = np.concatenate(([last + step if last >= 0 else 0], ticks[:-1] + step))
        for i in np.flatnonzero(ticks != expected):
            self.gaps.append((stream, int(expected[i]), int(ticks[i])))
        with self.cond:
            self.log.extend(stream, rows)
            self.last[stream] = int(ticks[-1])

    def on_sim_telemetry(self, data) -> None:
        """wiring shm: a batch of ``[tick, (hall, current) x 7, (q, qd, i_motor, tau) x 7]`` rows
        (sim_node's /sdfc/sim/telemetry) -> the sensor_frames and ground_truth streams."""
        n_f = 1 + len(bus.SENSOR_FIELDS) * len(JOINTS)
        rows = _batch_rows(data)      # (one numpy block per message: ~1000 rows a second, real time)
        self._append_block("sensor_frames", rows[:, :n_f])
        self._append_block("ground_truth", np.hstack((rows[:, :1], rows[:, n_f:])))
        self._notify()

    def on_driver_telemetry(self, data) -> None:
        """wiring shm: a batch of ``[tick, (driver state fields, q_d, qd_d, qdd_d) x n]`` rows from
        one driver node -> the driver_state and setpoints streams, joints merged across nodes.

        Merging (one driver node per joint, or one for several): each batch's records go into a
        staging window indexed by (tick, joint); every tick whose seven joints are in is appended,
        in tick order, and the window moves past the newest appended tick (a tick a driver never
        ran stays incomplete and becomes a gap, as on the per-message path)."""
        width = len(bus.DRIVER_STATE_FIELDS) + len(bus.SETPOINT_FIELDS)
        n_state = len(bus.DRIVER_STATE_FIELDS)
        rows = _batch_rows(data)
        if not rows.size:
            return
        n = rows.shape[0]
        per_row = (rows.shape[1] - 1) // width
        recs = rows[:, 1:1 + per_row * width].reshape(n, per_row, width)
        joints = recs[0, :, 0].astype(np.int64)
        ticks = rows[:, 0].astype(np.int64)
        newest = int(ticks.max())
        for j in joints:
            if 0 <= j < len(JOINTS) and newest > self.joint_last[j]:
                self.joint_last[j] = newest
        if per_row == len(JOINTS) and (joints == np.arange(len(JOINTS))).all():
            done_ticks, done = ticks, recs     # the bus layout: the whole arm in one row
        else:
            done_ticks, done = self._stage(ticks, joints, recs)
            if done_ticks is None:
                return
        head = done_ticks.astype(np.float64)[:, None]
        m = done.shape[0]
        self._append_block("driver_state", np.hstack((head, done[:, :, :n_state].reshape(m, -1))))
        self._append_block("setpoints", np.hstack((head, done[:, :, n_state:].reshape(m, -1))))
        self._notify()

    def _stage(self, ticks: np.ndarray, joints: np.ndarray, recs: np.ndarray):
        """Put one driver node's records in the window; (ticks, records (m, 7, width)) of the ticks
        now complete, or (None, None)."""
        last = self.last["driver_state"]
        keep = ticks > last
        self.duplicates += int(ticks.size - keep.sum())
        if not keep.any():
            return None, None
        ticks, recs = ticks[keep], recs[keep]
        lo, hi = int(ticks.min()), int(ticks.max())
        if self._win is None:
            self._win_base = lo
            self._win = np.zeros((max(256, hi - lo + 1), len(JOINTS), recs.shape[2]))
            self._win_in = np.zeros((self._win.shape[0], len(JOINTS)), dtype=bool)
        if lo < self._win_base:                      # an older tick than the window holds: widen it down
            shift = self._win_base - lo
            self._win = np.concatenate((np.zeros((shift,) + self._win.shape[1:]), self._win))
            self._win_in = np.concatenate((np.zeros((shift, len(JOINTS)), dtype=bool), self._win_in))
            self._win_base = lo
        need = hi - self._win_base + 1
        if need > self._win.shape[0]:
            grow = max(need, 2 * self._win.shape[0]) - self._win.shape[0]
            self._win = np.concatenate((self._win, np.zeros((grow,) + self._win.shape[1:])))
            self._win_in = np.concatenate((self._win_in, np.zeros((grow, len(JOINTS)), dtype=bool)))
        at = ticks - self._win_base
        self._win[at[:, None], joints[None, :]] = recs
        self._win_in[at[:, None], joints[None, :]] = True
        complete = np.flatnonzero(self._win_in.all(axis=1))
        if not complete.size:
            return None, None
        done_ticks = complete + self._win_base
        done = self._win[complete].copy()
        cut = int(complete[-1]) + 1                   # the window moves past the newest complete tick
        self._win = np.concatenate((self._win[cut:], np.zeros((cut,) + self._win.shape[1:])))
        self._win_in = np.concatenate((self._win_in[cut:], np.zeros((cut, len(JOINTS)), dtype=bool)))
        self._win_base += cut
        return done_ticks, done

    def _on_driver_state(self, tick: int, data) -> None:
        width = len(bus.DRIVER_STATE_FIELDS)
        if len(data) == 1 + width * len(JOINTS):   # the bus layout: all joints in one message
            self._append("driver_state", tick, data)
            return
        if tick <= self.last["driver_state"]:
            self.duplicates += 1
            return
        records = self._driver_open.setdefault(tick, {})
        for i in range(1, len(data), width):
            records[int(data[i])] = list(data[i:i + width])
        if len(records) == len(JOINTS):
            del self._driver_open[tick]
            row = [float(tick)]
            for j in range(len(JOINTS)):
                row += records[j]
            self._append("driver_state", tick, row)

    def reached(self, tick: int) -> bool:
        """Every per-tick stream has ``tick`` and the dynamics have the last grid tick <= it."""
        grid = tick - tick % bus.KINEMATICS_PERIOD_TICKS
        return all(self.last[s] >= tick for s in PER_TICK) and self.last["dynamics"] >= grid

    def missing(self, tick: int) -> str:
        grid = tick - tick % bus.KINEMATICS_PERIOD_TICKS
        parts = [f"{s} at {self.last[s]}" for s in PER_TICK if self.last[s] < tick]
        if self.last["driver_state"] < tick and max(self.joint_last) >= 0:   # whose driver telemetry is behind
            parts.append("driver telemetry per joint at " + ", ".join(
                f"{j} {t}" for j, t in zip(JOINTS, self.joint_last)))
        if self.last["dynamics"] < grid:
            parts.append(f"dynamics at {self.last['dynamics']} (want {grid})")
        return ", ".join(parts) or "nothing"

    def progress(self) -> int:
        return min(self.last[s] for s in PER_TICK)


class _Orchestrator(Node):
    """This process on the graph: records the bus, sends goals, sets the sim's hold."""

    def __init__(self, recorder: BusRecorder, context: Context, wires: str = "shm"):
        super().__init__("sdfc_experiment", context=context)
        self.recorder = recorder
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.subs = {}
        if wires == "dds":
            for stream in (*PER_TICK, "dynamics"):
                self.subs[stream] = self._bus_subscription(stream, deep)
        else:   # every tick's data comes in batches at controller rates (transient local: none is missed)
            kept = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.subs["sim_telemetry"] = self.create_subscription(
                Float64MultiArray, TOPIC_SIM_TELEMETRY, lambda msg: recorder.on_sim_telemetry(msg.data), kept)
            self.subs["driver_telemetry"] = self.create_subscription(
                Float64MultiArray, TOPIC_DRIVER_TELEMETRY, lambda msg: recorder.on_driver_telemetry(msg.data), kept)
            self.subs["dynamics"] = self._bus_subscription("dynamics", deep)  # (a held graph repeats its last)
        self.status_cond = threading.Condition()
        self.statuses: list[dict] = []
        self.plan_acks = [0] * len(JOINTS)   # per joint: the newest plan id its driver took (wiring shm)
        self.create_subscription(PlanAck, plan.TOPIC_ACK, self._on_plan_ack, 100)
        self.create_subscription(String, TOPIC_STATUS, self._on_status, 100)
        self.pub_goal = self.create_publisher(JointTrajectory, TOPIC_GOALS, 10)
        self.pub_events = self.create_publisher(String, bags.TOPIC_EVENTS, 10)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_meta = self.create_publisher(String, bags.TOPIC_META, latched)
        self.clients_ = {n: self.create_client(SetParameters, f"/{n}/set_parameters")
                         for n in ("sim_node", "trajectory_node")}

    def _bus_subscription(self, stream: str, qos):
        """Subscribe ``stream``'s bus topic: typed (sdfc_msgs) for driver state, dynamics and ground
        truth, Float64MultiArray for the per-tick wires of ``wiring: dds``; rows go to the recorder."""
        kind_type = {"driver_state": DriverState, "dynamics": Dynamics, "ground_truth": GroundTruth}.get(stream)
        rec = self.recorder
        if kind_type is None:
            return self.create_subscription(Float64MultiArray, TOPIC_OF[stream],
                                            lambda msg: rec.on_array(stream, msg.data), qos)
        return self.create_subscription(
            kind_type, TOPIC_OF[stream], lambda msg: rec.on_array(stream, bus_messages.array_of_msg(stream, msg)), qos)

    def _on_plan_ack(self, msg: PlanAck) -> None:
        pid = int(msg.plan_id)
        with self.status_cond:
            for j in msg.joint_index:
                j = int(j)
                if 0 <= j < len(self.plan_acks) and pid > self.plan_acks[j]:
                    self.plan_acks[j] = pid
            self.status_cond.notify_all()

    def _on_status(self, msg: String) -> None:
        try:
            s = json.loads(msg.data)
        except ValueError:
            return
        with self.status_cond:
            self.statuses.append(s)
            self.status_cond.notify_all()


# --- the graph as one object -------------------------------------------------------------------------
class RosGraph:
    """The supervised graph (sdfc.bringup) plus this process's orchestrator node, in lock-step
    (the sim holds between the orchestrator's actions) or in real time (``opts.realtime``: the sim
    runs on the wall clock and the orchestrator sends each goal ahead of its start tick)."""

    def __init__(self, opts: bringup.GraphOptions, run_dir, domain_id: int | None = None,
                 stall_timeout_s: float = 30.0, echo=None):
        if opts.realtime and opts.wires() != "shm":
            raise ConfigError("real-time ROS-mode experiments need wiring shm")
        self.opts = opts
        self.run_dir = pathlib.Path(run_dir)
        self.domain_id = domain_id
        self.stall_timeout_s = stall_timeout_s
        self.echo = echo or bringup._stderr_echo
        self.log = RunLog()
        self.recorder = BusRecorder(self.log)
        self.hold = 0
        self.goals_sent = 0
        self.retried_service_calls = 0   # parameter calls sent again (a response lost to discovery)
        self._speed_fraction = None
        self.supervisor = None
        self.context = None
        self.node = None
        self._spin_thread = None
        self.t_released = None
        self.harness = None

    # lifecycle ---------------------------------------------------------------------------------
    def start(self) -> None:
        import dataclasses

        opts = self.opts if self.opts.realtime else dataclasses.replace(self.opts, hold_at_tick=0)
        specs = bringup.graph_specs(opts)
        sim = next(sp for sp in specs if sp.name == "sim_node")
        self.harness = next((a.split(":=", 1)[1] for a in sim.argv if a.startswith("wiring_name:=")), None)
        env = bringup.child_environment(self.domain_id)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        wires = opts.wires()
        self.node = _Orchestrator(self.recorder, self.context, wires)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._spin_thread = threading.Thread(target=self._spin, name="sdfc_experiment", daemon=True)
        self._spin_thread.start()
        self.supervisor = bringup.Supervisor(specs, self.run_dir, env=env, echo=self.echo, fork_server=opts.fork_server)
        # stage 0 (all but trajectory_node; the sim held at tick 0) until this node hears every
        # publisher and the graph has every subscriber; then trajectory_node, whose setpoints(0)
        # set tick 0 going (its outputs are repeated on the sim's repeated frames, the others'
        # one-shot messages of tick 0 then find this recorder matched)
        self.supervisor.start(only={s.name for s in specs if s.stage == 0})
        n_drivers = sum(1 for s in specs if s.name.startswith("driver_"))
        n_bag = 1 if opts.record_dir else 0
        n_ff = 1 if opts.model_feedforward else 0
        node = self.node
        if wires == "dds":
            heard = {"sensor_frames": 1, "ground_truth": 1, "driver_state": n_drivers, "dynamics": 1}
            listened = {bus.TOPIC_SENSOR_FRAMES: n_drivers + 1 + n_bag, bus.TOPIC_DRIVER_STATE: 2 + n_ff + n_bag,
                        bus.TOPIC_DYNAMICS: n_drivers + 1 + n_bag, bus.TOPIC_DUTY: 1, "/joint_states": 1}
        elif opts.realtime:   # the sim starts last (stage 1): its telemetry and the dynamics come after it
            heard = {}
            listened = {bus.TOPIC_DRIVER_STATE: 1 + n_bag, bus.TOPIC_DYNAMICS: n_drivers + 1 + n_bag,
                        "/joint_states": 1, TOPIC_SIM_TELEMETRY: 1 + n_bag, TOPIC_DRIVER_TELEMETRY: 1 + n_bag}
        else:   # the wires are shared memory; the drivers' state, /joint_states and dynamics are DDS
            heard = {"sim_telemetry": 1, "driver_telemetry": n_drivers, "dynamics": 1}
            listened = {bus.TOPIC_DRIVER_STATE: 1 + n_bag, bus.TOPIC_DYNAMICS: n_drivers + 1 + n_bag,
                        "/joint_states": 1, TOPIC_SIM_TELEMETRY: 1 + n_bag, TOPIC_DRIVER_TELEMETRY: 1 + n_bag}
        published = {}
        if n_ff:   # model_feedforward_node publishes, every driver (and a recorder) listens
            listened[bus.TOPIC_FEEDFORWARD] = n_drivers + n_bag
            listened[bus.TOPIC_SETPOINTS] = n_drivers + 2 + n_bag   # + this node and the model node
            published[bus.TOPIC_FEEDFORWARD] = 1
        self._wait(lambda: all(node.subs[s].get_publisher_count() >= n for s, n in heard.items())
                   and all(node.count_subscribers(t) >= n for t, n in listened.items())
                   and all(node.count_publishers(t) >= n for t, n in published.items())
                   and (opts.realtime or node.clients_["sim_node"].service_is_ready()),
                   90.0, "the nodes to come up (" + ", ".join(s.name for s in specs if s.stage == 0) + ")")
        time.sleep(0.5)   # let the other side of each match settle
        self.supervisor.start(only={s.name for s in specs if s.stage == 1})
        if opts.realtime:   # the arm runs from now on: wait until every stream flows
            self._wait(lambda: node.pub_goal.get_subscription_count() >= 1 and self.recorder.progress() > 0,
                       60.0, "the real-time graph's first ticks")
            return
        self._wait(lambda: node.pub_goal.get_subscription_count() >= 1, 60.0, "trajectory_node to come up")
        self.wait_for_tick(0)
        if n_bag:   # held at tick 0 the sim re-sends frames(0) every 0.1 s and trajectory_node its
            time.sleep(0.5)   # setpoints(0): the bag recorder, matched later than us, gets them too

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - the context went down under the executor
                if not self.context.ok():
                    return
                raise

    def stop(self) -> dict[str, int]:
        """Stop the graph (sim first) and this node; returns the children's exit codes."""
        codes = self.supervisor.stop() if self.supervisor is not None else {}
        if self.context is not None and self.context.ok():
            if self.node is not None:
                self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)
        if self._spin_thread is not None:
            self._spin_thread.join(timeout=2.0)
        return codes

    # waiting ----------------------------------------------------------------------------------------
    def _check_children(self) -> None:
        ex = self.supervisor.poll() if self.supervisor is not None else None
        if ex is not None:
            raise BringupError("a process of the graph died: " + ex.describe())

    def _wait(self, predicate, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not predicate():
            self._check_children()
            if time.monotonic() > end:
                raise BringupError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            time.sleep(0.05)

    def wait_for_tick(self, tick: int, progress=None) -> None:
        """Block until every stream has ``tick``; error on a death or no progress for
        ``stall_timeout_s``."""
        rec = self.recorder
        last_progress, last_change = rec.progress(), time.monotonic()
        while True:
            with rec.cond:
                if rec.reached(tick):
                    return
                rec.cond.wait(0.2)
            self._check_children()
            p = rec.progress()
            if p != last_progress:
                last_progress, last_change = p, time.monotonic()
                if progress is not None:
                    progress(p)
            elif time.monotonic() - last_change > self.stall_timeout_s:
                raise BringupError(f"the graph stalled: waiting for tick {tick}, have {rec.missing(tick)} "
                                   f"(no progress for {self.stall_timeout_s:.0f} s; logs in {self.run_dir})")

    # acting between ticks ------------------------------------------------------------------------------
    def _set(self, node_name: str, name: str, value) -> None:
        client = self.node.clients_[node_name]
        if not client.wait_for_service(timeout_sec=30.0):
            raise BringupError(f"{node_name}: set_parameters service not available")
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        # a service whose response writer has not matched our reader yet drops the response ("failed
        # to send response (timeout)"; wait_for_service sees only the request side): setting a
        # parameter is idempotent, so ask again after SERVICE_RETRY_S, up to SERVICE_TIMEOUT_S
        end = time.monotonic() + SERVICE_TIMEOUT_S
        while True:
            done = threading.Event()
            future = client.call_async(req)
            future.add_done_callback(lambda f: done.set())
            retry_at = time.monotonic() + SERVICE_RETRY_S
            while not done.wait(0.2) and time.monotonic() < retry_at:
                self._check_children()
            if done.is_set():
                break
            client.remove_pending_request(future)
            if time.monotonic() > end:
                raise BringupError(f"{node_name}: setting {name} = {value!r}: no answer within "
                                   f"{SERVICE_TIMEOUT_S:.0f} s")
            self.retried_service_calls += 1
        result = future.result().results[0]
        if not result.successful:
            raise BringupError(f"{node_name}: setting {name} = {value!r} refused: {result.reason}")

    def hold_at(self, tick: int, progress=None) -> None:
        """Let the graph run up to ``tick`` and hold it there (every node has done that tick)."""
        if tick < self.hold:
            raise BringupError(f"cannot hold at tick {tick}: the graph may be at {self.hold} already")
        if tick > self.hold:
            if self.t_released is None:
                self.t_released = time.monotonic()
            self._set("sim_node", "hold_at_tick", int(tick))
            self.hold = tick
        self.wait_for_tick(tick, progress)

    def send_goal(self, k0: int, target, speed_fraction: float, progress=None) -> None:
        """Goal to ``target`` [rad] at ``speed_fraction``, stamped to start exactly at tick ``k0``."""
        if k0 < 1:
            raise ConfigError("a ROS-mode move cannot start at tick 0 (the trajectory node runs it already)")
        self.hold_at(k0 - 1, progress)
        if speed_fraction != self._speed_fraction:
            self._set("trajectory_node", "speed_fraction", float(speed_fraction))
            self._speed_fraction = speed_fraction
        self._publish_goal(k0, target)

    def sim_tick(self) -> int:
        """The tick the simulated arm is at now, read from the wiring harness (wiring shm; the
        recorder's progress lags it by the telemetry batches), else the recorder's progress."""
        info = harness.inspect(self.harness) if self.harness else None
        return int(info["tick"]) if info and info.get("tick", -1) >= 0 else self.recorder.progress()

    def send_goal_ahead(self, k0: int, target, speed_fraction: float, lead_ticks: int, progress=None) -> None:
        """Real time: goal to ``target`` [rad] stamped to start at tick ``k0``, sent when the arm is
        ``lead_ticks`` before it; BringupError when it is past half of that already."""
        if self.sim_tick() > k0 - lead_ticks // 2:
            raise BringupError(f"real time ran ahead of the experiment: the arm is at tick {self.sim_tick()}, "
                               f"the goal should start at {k0}")
        while self.sim_tick() < k0 - lead_ticks:
            self._check_children()
            time.sleep(0.005)
        if speed_fraction != self._speed_fraction:
            self._set("trajectory_node", "speed_fraction", float(speed_fraction))
            self._speed_fraction = speed_fraction
        self._publish_goal(k0, target)
        # (an acknowledgement seen after k0 may only be late here, behind the telemetry this process
        # takes in: whether every driver sampled the plan from k0 on is what RosSession.check asserts
        # on the recorded setpoints)

    def _publish_goal(self, k0: int, target) -> None:
        """Publish the goal stamped with ``k0``; return when trajectory_node took it and (wiring shm)
        every driver acknowledged its plan."""
        self.goals_sent += 1
        goal_id = self.goals_sent
        with self.node.status_cond:
            self.node.statuses.clear()
        self.node.pub_goal.publish(JointTrajectory(
            header=Header(stamp=_stamp(k0)), joint_names=list(JOINTS),
            points=[JointTrajectoryPoint(positions=[float(q) for q in target])]))
        end = time.monotonic() + 30.0
        while True:
            with self.node.status_cond:
                for s in self.node.statuses:
                    rej = s.get("last_rejection") or {}
                    if rej.get("goal_id") == goal_id:
                        raise TrajectoryError(f"trajectory_node rejected the goal for tick {k0}: {rej.get('reason')}")
                    if s.get("pending_goal_id") == goal_id or (self.opts.realtime and s.get("goal_id") == goal_id):
                        if self.opts.wires() == "dds":
                            return
                        pid = s.get("plan_id") or 0   # shm: every driver has the goal's plan before the release
                        if min(self.node.plan_acks) >= pid:
                            return
                self.node.status_cond.wait(0.2)
            self._check_children()
            if time.monotonic() > end:
                raise BringupError(f"trajectory_node did not acknowledge the goal for tick {k0} within 30 s")

    def publish_log_info(self, meta: dict, events: list) -> None:
        """Events and meta for a bag_recorder on the graph (bags.read_runlog reads them back)."""
        node = self.node
        if node.pub_events.get_subscription_count() < 1:
            return
        node.pub_events.publish(String(data=bags.to_json(events)))
        node.pub_meta.publish(String(data=bags.to_json(meta)))
        time.sleep(0.5)


# --- the session ---------------------------------------------------------------------------------------
class RosSession:
    """:class:`sdfc.experiments.Session`'s interface over a lock-step :class:`RosGraph`.

    ``tick`` is the tick the in-process session would be at; the graph runs ahead freely up to
    the next point where this session must act (a goal) or read (``log``).

    Real time (the graph's ``opts.realtime``): the arm runs on the wall clock from the sim's start;
    the session's tick 0 is :data:`REALTIME_START_LEAD_TICKS` after the tick the graph is at when the
    session starts (the arm has stood at its keyframe since power-up), every goal is sent
    :data:`REALTIME_GOAL_LEAD_TICKS` before its start tick (as a controller plans ahead), and the
    records may have gaps (ticks a late driver never ran), which ``check`` counts instead of refusing.
    """

    def __init__(self, graph: RosGraph, compensator: str, seed: int, gains: str | None,
                 keyframe: str = "home", progress=None, plant_file=None):
        from sdfc.plant.arm import ArmPlant
        from sdfc.plant.params import load_plant

        self.graph = graph
        self.compensator = compensator
        self.seed = seed
        self.keyframe = keyframe
        self.progress = progress
        # the in-process session's home: the plant's keyframe posture (its truth, read once)
        self.q_home = list(ArmPlant(load_plant(plant_file), seed=seed, keyframe=keyframe).truth().q)
        self.generator = tj.TrajectoryGenerator(tj.JointLimits.from_description(), RAMP)
        self.traj = tj.Trajectory(list(self.q_home), 0.0)
        self.pieces: list[tuple[int, tj.Trajectory]] = [(0, self.traj)]
        self.realtime = bool(graph.opts.realtime)
        self.start_tick = graph.sim_tick() + REALTIME_START_LEAD_TICKS if self.realtime else 0
        self._tick = self.start_tick
        self.gaps = 0
        self._log = graph.log
        self._log.meta.update({"compensator": compensator, "seed": seed, "keyframe": keyframe,
                               "gains": description.display_path(gains) if gains not in (None, "table6") else "table6"})

    @property
    def tick(self) -> int:
        return self._tick

    @property
    def log(self) -> RunLog:
        """The RunLog up to the current tick (waits for the graph to get there)."""
        self.sync()
        return self._log

    def sync(self) -> None:
        if self._tick >= 1:
            if self.realtime:
                self.graph.wait_for_tick(self._tick - 1, self.progress)
            else:
                self.graph.hold_at(self._tick - 1, self.progress)

    def run_for(self, seconds: float) -> None:
        self._tick += int(round(seconds / TICK_S))

    def move(self, target, speed_fraction: float = 1.0, joint: str | None = None, ramp=None) -> dict:
        """As Session.move: plan here, send the goal stamped with its start tick, log the event."""
        if ramp is not None:
            raise ConfigError("ROS mode: a move with its own ramp is not supported (trajectory_node's ramp "
                              "parameters apply to every goal)")
        k0 = self._tick
        goal = self.generator.make_goal(JOINTS, [target], speed_fraction=speed_fraction)
        self.traj = self.generator.plan(goal, k0 * TICK_S, self.traj)
        self.pieces.append((k0, self.traj))
        if not self.traj.segments or self.traj.segments[-1].t_end <= k0 * TICK_S:
            ev = {"joint": joint, "start": k0, "accel_end": k0, "decel_start": k0, "end": k0,
                  "target_rad": list(target), "speed_fraction": speed_fraction}
            self._log.event(k0, "move", **ev)
            return ev
        seg = self.traj.segments[-1]

        def tick_of(t):
            return int(math.ceil(t / TICK_S - 1e-9))
        ev = {"joint": joint, "start": tick_of(seg.t_start), "accel_end": tick_of(seg.t_accel_end),
              "decel_start": tick_of(seg.t_decel_start), "end": tick_of(seg.t_end),
              "target_rad": list(target), "speed_fraction": speed_fraction}
        self._log.event(k0, "move", **ev)
        if self.realtime:
            self.graph.send_goal_ahead(k0, target, speed_fraction, REALTIME_GOAL_LEAD_TICKS, self.progress)
        else:
            self.graph.send_goal(k0, target, speed_fraction, self.progress)
        self._tick = ev["end"]
        return ev

    def measure(self, joints, target, settle_s: float = experiments.SETTLE_S,
                window_s: float = experiments.MEASURE_S) -> None:
        self.run_for(settle_s)
        k = self._tick
        self.run_for(window_s)
        self._log.event(k, "measure", joints=list(joints), **{"from": k, "to": self._tick},
                        target_rad={j: target[JOINTS.index(j)] for j in joints})

    def check(self) -> None:
        """The recorded run is complete (no gaps) and its setpoints are the planned trajectory."""
        rec = self.graph.recorder
        if self.realtime:   # ticks a late driver never ran have no record: counted (from the session's start)
            self.gaps = sum(got - max(expected, self.start_tick) for _stream, expected, got in rec.gaps
                            if got > max(expected, self.start_tick) and _stream == "driver_state")
        elif rec.gaps:
            raise BringupError(f"bus messages were lost: {rec.gaps[:5]} (stream, expected tick, got)")
        sp = self._log.array("setpoints")
        ticks = self._log.ticks("setpoints")
        if not self.realtime and (ticks.size != self._tick or
                                  (ticks.size and (ticks[0] != 0 or ticks[-1] != self._tick - 1))):
            raise BringupError(f"setpoints: recorded ticks {ticks[:1]}..{ticks[-1:]}, expected 0..{self._tick - 1}")
        row_of = {int(k): i for i, k in enumerate(ticks)}
        bounds = [k for k, _ in self.pieces[1:]] + [self._tick]
        for (k_start, traj), k_end in zip(self.pieces, bounds):
            for k in range(max(k_start, self.start_tick), k_end):
                if k not in row_of:
                    continue            # (real time only: checked above)
                want = bus.pack_setpoints(k, *traj.sample(k * TICK_S))
                if list(sp[row_of[k]]) != want:
                    raise BringupError(f"setpoints on the bus differ from the planned trajectory at tick {k} "
                                       f"(a goal started at another tick?)")


# --- the entry point ------------------------------------------------------------------------------------------
def run_ros(name: str, compensator: str = "sdfc", seed: int = 0, gains_path=None, driver_layout: str = "bus",
            log_dir=None, record_dir=None, storage: str = "mcap", domain_id: int | None = None,
            progress=None, echo=None, wiring: str = "shm", plant_file=None, driver_params: dict | None = None,
            realtime: bool = False, fork_server: bool = True, **kwargs) -> tuple[dict, RunLog]:
    """Run experiment ``name`` on the ROS graph in lock-step; returns (report dict in report.json's
    schema, RunLog) like :func:`sdfc.experiments.run`, with ``mode`` "ros" and a ``ros`` entry
    (driver layout, graph wall time, real-time factor, log folder).

    ``kwargs`` go to the experiment function (e.g. ``distance_deg`` for phase, ``n_targets``).
    ``plant_file``: a plant file merged over sim.yaml, passed to sim_node as ``plant_file``;
    ``log_dir``: the processes' logs (default runs/ros-<name>-<compensator>-<time>);
    ``record_dir``: also record a bag with bag_recorder; ``domain_id``: the graph's ROS domain;
    ``driver_params``: parameters for every driver node (e.g. ``{"tick_loop": "python"}``);
    ``realtime``: the graph on the wall clock (:class:`RosSession` says how the run maps onto it);
    ``fork_server``: the graph's processes forked from one pre-imported process (sdfc.forkserver;
    default), False: each a new interpreter.
    """
    if name not in experiments.RUNNERS:
        raise ValueError(f"experiment must be one of {experiments.EXPERIMENTS}, got {name!r}")
    if compensator not in experiments.COMPENSATORS:
        raise ConfigError(f"compensator {compensator!r} is not one of {', '.join(experiments.COMPENSATORS)}")
    from sdfc.plant.params import file_info, load_plant

    load_plant(plant_file)   # a bad plant file: ConfigError before any process starts
    t0 = time.perf_counter()
    gains = str(gains_path) if gains_path else bringup.default_gains(compensator)
    limits = tj.JointLimits.from_description()
    opts = bringup.GraphOptions(
        realtime=realtime, driver_layout=driver_layout, keyframe="home", seed=seed, gains_path=gains, wiring=wiring, robot_state=False,
        sdfc_enabled=compensators.sdfc_enabled(compensator), model_feedforward=compensator == "model",
        firmware=compensators.firmware_overrides(compensator), plant_file=plant_file,
        record_dir=str(record_dir) if record_dir else None, storage=storage, fork_server=fork_server,
        extra={"trajectory_node": {"ramp": "times", "accel_time_s": RAMP.accel_s, "decel_time_s": RAMP.decel_s,
                                   "max_acceleration_rad_s2": list(limits.qdd_max)},
               "driver_node": dict(driver_params or {})})
    run_dir = pathlib.Path(log_dir) if log_dir else bringup.default_run_dir(f"ros-{name}-{compensator}")
    graph = RosGraph(opts, run_dir, domain_id=domain_id, echo=echo)
    try:
        graph.start()
        session = RosSession(graph, compensator, seed, gains, progress=progress, plant_file=plant_file)
        t_session = time.monotonic()
        joints = experiments.RUNNERS[name](session, **kwargs)
        session.sync()
        t_graph = time.monotonic() - (graph.t_released or t_session)
        session.check()
        sim_s = (session.tick - session.start_tick) * TICK_S
        report = {"experiment": name, "compensator": compensator, "mode": "ros", "seed": seed,
                  "sim_seconds": sim_s, "wall_seconds": time.perf_counter() - t0,
                  "gains": session._log.meta["gains"], "plant_file": file_info(plant_file), "joints": joints,
                  "ros": {"driver_layout": driver_layout, "graph_wall_seconds": t_graph,
                          "real_time_factor": sim_s / t_graph if t_graph > 0 else math.nan,
                          "realtime": realtime,
                          "retried_service_calls": graph.retried_service_calls, "log_dir": str(run_dir)}}
        if realtime:   # where the run sits on the free-running arm's clock, and what it could not record
            report["ros"].update(start_tick=session.start_tick, record_gaps_ticks=session.gaps)
        session._log.meta.update({k: v for k, v in report.items() if k != "joints"})
        if record_dir:
            graph.publish_log_info(session._log.meta, session._log.events)
    finally:
        codes = graph.stop()
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad:
        raise BringupError(f"the run finished but not every process exited cleanly: {bad} (logs in {run_dir})")
    report["wall_seconds"] = time.perf_counter() - t0
    return report, session._log
