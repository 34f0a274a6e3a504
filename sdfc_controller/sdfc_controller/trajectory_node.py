"""Trajectory node: goals in, setpoints(k) = profile at t = k ms out, one bus message per tick.

Translates messages, parameters and services into calls of :mod:`sdfc.trajectory`.

* ``/sdfc/trajectory/joint_trajectory`` (trajectory_msgs/JointTrajectory, as the
  joint_trajectory_controller's topic interface): points with ``time_from_start``, or all zero
  times for motion at ``speed_fraction``. ``header.stamp`` zero = start at the next tick
  processed; non-zero = start at that sim time exactly (first sampled at the first tick >= it).
* ``/sdfc/trajectory/target`` (sensor_msgs/JointState by default, or a single-point
  JointTrajectory with ``target_msg_type``): positions by name, moved at ``speed_fraction``.
* ``/sdfc/bus/setpoints``: in lock-step, ``setpoints(k)`` on receipt of ``sensor_frames(k)``;
  free-running, every 1 ms of the node's clock.
* ``/sdfc/trajectory/status`` (std_msgs/String, JSON): state (idle, moving, stopping, holding,
  or how the last goal ended: succeeded, stopped, cancelled, aborted), goal id, progress 0..1
  (of an ended goal: as reached), time remaining, last rejection, last result; on change and at
  ``status_rate_hz``. See the package README, "Status".
* services ``~/stop`` (decelerate to rest) and ``~/hold`` (hold the current desired position),
  std_srvs/Trigger, applied at the next tick.
* ``/sdfc/trajectory/plan`` (std_msgs/Float64MultiArray, :func:`sdfc.plan.pack`; reliable,
  transient local, depth 8): the whole trajectory each time it changes (start-up, a goal starts,
  a stop, a hold, a restart), for drivers that sample it themselves each tick.
* action ``action_name`` (control_msgs/action/FollowJointTrajectory, as the
  joint_trajectory_controller serves it): goal and path tolerances against ``/joint_states``
  (the robot's Hall-sensed state), goal_time_tolerance, feedback at ``action_monitor_rate_hz``,
  cancel (decelerate to rest), preemption by a newer goal, partial-joint goals
  (``allow_partial_joints_goal``). ``~/controller_state`` (control_msgs/JointTrajectoryControllerState)
  at ``state_publish_rate_hz``. Rates and tolerance times count in the stamp time of
  /joint_states, i.e. bus ticks (sim time on the graph). See the package README, "Action".

A goal is validated on receipt (and planned against the state it will start from); a rejected
goal is logged and published with its reason and nothing moves.
"""
from __future__ import annotations

import json
import math
import time

from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTrajectoryControllerState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import GoalEvent, RCLError
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdfc import bus, description
from sdfc import plan as sdfc_plan
from sdfc.errors import ConfigError, FrameError, TrajectoryError
from sdfc.trajectory import (JOINTS, TICK_S, Goal, JointLimits, RampAccels, RampTimes, Trajectory,
                             TrajectoryGenerator)
from sdfc_controller.node_common import (NS_PER_TICK, bus_array, double_param, param, run_node,
                                         stamp_ns)

TOPIC_JOINT_TRAJECTORY = "/sdfc/trajectory/joint_trajectory"
TOPIC_TARGET = "/sdfc/trajectory/target"
TOPIC_STATUS = "/sdfc/trajectory/status"

TOPIC_JOINT_STATES = "/joint_states"
ACTION_NAME = "/sdfc_arm_controller/follow_joint_trajectory"

RAMPS = ("times", "limits")
RESTART_TICKS = 100   # lockstep false: the clock this far behind the last tick is a simulator reset
# how a goal ends (the status' last_result.outcome, and its state once the goal is over)
ENDED = ("succeeded", "stopped", "cancelled", "aborted")
TARGET_TYPES = ("JointState", "JointTrajectory")
_P = ParameterType
_R = FollowJointTrajectory.Result
# the joint_trajectory_controller's result strings (Jazzy, ros2_controllers 4.x)
TEXT_SUCCEEDED = "Goal successfully reached!"
TEXT_PATH = "Aborted due to path tolerance violation"
TEXT_PREEMPTED = "Current goal preempted by new incoming action."
START_POINT_TOLERANCE_RAD = 0.01  # a time-0 first point further than this from the start is logged

# the node's parameter schema: (name, default, descriptor); validated again in _check on every set
PARAMETERS = (
    ("initial_posture", "home", param(
        _P.PARAMETER_STRING, "Named posture (sdfc_description config/postures.yaml) held until the first goal",
        read_only=True)),
    ("join_tolerance_rad", 0.005, double_param(
        "At start, a first /joint_states farther than this from initial_posture on any joint [rad] means the "
        "node joined a running arm (it was restarted): it holds the measured posture, as "
        "joint_trajectory_controller holds the current position on activation", 0.0, 10.0, read_only=True)),
    ("speed_fraction", 1.0, double_param(
        "Speed of untimed goals as a fraction of the nominal speed (section 6.1.1: 0.2 .. 1.0)", 0.01, 1.0)),
    ("nominal_speed_deg_s", 60.0, double_param(
        "Nominal joint speed [deg/s] that speed_fraction scales (section 6.1: 60 deg/s)", 1.0, 600.0,
        read_only=True)),
    ("ramp", "times", param(
        _P.PARAMETER_STRING, "Ramp kind: 'times' (accel_time_s / decel_time_s from rest to peak speed) or "
        "'limits' (max_acceleration_rad_s2 for both)", constraints="one of: times, limits")),
    ("accel_time_s", 0.5, double_param(
        "Acceleration time [s] from rest to the segment's peak speed (experiment 1: 0.5 s)", 0.01, 10.0)),
    ("decel_time_s", 1.0, double_param(
        "Deceleration time [s] from the segment's peak speed to rest (experiment 1: 1 s)", 0.01, 10.0)),
    ("max_acceleration_rad_s2", [4.0] * 7, param(
        _P.PARAMETER_DOUBLE_ARRAY, "Per-joint acceleration limits J1..J7 [rad/s^2]: goals needing more are "
        "rejected; also the ramp rates when ramp = 'limits'", constraints="7 values, each in (0, 100]")),
    ("lockstep", False, param(
        _P.PARAMETER_BOOL, "true: run tick k on receipt of sensor_frames(k) (the DDS wiring); false: every 1 ms of "
        "the node's clock (the shared-memory wiring: the drivers sample /sdfc/trajectory/plan)", read_only=True)),
    ("publish_setpoints", False, param(
        _P.PARAMETER_BOOL, "publish /sdfc/bus/setpoints every tick (the DDS wiring's drivers need them; with the "
        "shared-memory wiring the drivers sample the plan and this is false)", read_only=True)),
    ("plan_lead_s", 0.03, double_param(
        "lockstep false: an unstamped goal starts this long after the node's clock, so that its plan reaches "
        "the drivers before it starts [s] (/clock comes at 100 Hz)", 0.0, 10.0, read_only=True)),
    ("target_msg_type", "JointState", param(
        _P.PARAMETER_STRING, "Message type of /sdfc/trajectory/target: JointState or JointTrajectory "
        "(one point)", read_only=True, constraints="one of: JointState, JointTrajectory")),
    ("status_rate_hz", 10.0, double_param(
        "Rate [Hz] of the periodic status message (it is also sent on every change)", 0.1, 100.0,
        read_only=True)),
    # FollowJointTrajectory and ~/controller_state: the joint_trajectory_controller's parameters (rates in _hz)
    ("action_name", ACTION_NAME, param(
        _P.PARAMETER_STRING, "Name of the control_msgs/action/FollowJointTrajectory server (MoveIt's "
        "controller action)", read_only=True, constraints="a valid absolute or relative action name")),
    ("allow_partial_joints_goal", False, param(
        _P.PARAMETER_BOOL, "Accept action goals that name only some joints; the others hold where the "
        "current motion brings them to rest")),
    ("action_monitor_rate_hz", 20.0, double_param(
        "Rate [Hz] of the action feedback, in /joint_states stamp time (sim time on the graph)", 0.1, 1000.0)),
    ("state_publish_rate_hz", 50.0, double_param(
        "Rate [Hz] of ~/controller_state, in /joint_states stamp time; 0 = not published", 0.0, 1000.0)),
    ("constraints.stopped_velocity_tolerance", 0.01, double_param(
        "Default goal tolerance on the velocity error [rad/s] of every joint (the arm is at rest); 0 = "
        "not checked", 0.0, 100.0)),
    ("constraints.goal_time", 0.0, double_param(
        "Default goal_time_tolerance [s]: time after the trajectory's end allowed to get within the goal "
        "tolerances; 0 = wait as long as it takes", 0.0, 3600.0)),
    *((f"constraints.{j}.trajectory", 0.0, double_param(
        f"Default path tolerance of {j} [rad] during the motion; 0 = not checked", 0.0, 100.0)) for j in JOINTS),
    *((f"constraints.{j}.goal", 0.0, double_param(
        f"Default goal tolerance of {j} [rad] at the end of the trajectory; 0 = not checked", 0.0, 100.0))
      for j in JOINTS),
)
_GENERATOR_PARAMETERS = ("ramp", "accel_time_s", "decel_time_s", "max_acceleration_rad_s2", "nominal_speed_deg_s")


class _Pending:
    """A validated goal waiting for its start tick. ``make(generator, q_rest)`` rebuilds the goal
    at its start from the position the running motion comes to rest at (partial-joint goals)."""

    def __init__(self, goal_id: int, goal: Goal, start_ns: int | None, make=None, action=None):
        self.goal_id = goal_id
        self.goal = goal
        self.start_ns = start_ns  # None: the next tick processed
        self.make = make
        self.action = action      # _ActionGoal of an action goal, else None
        self.planned: Trajectory | None = None   # planned and published at acceptance (start time known)


class _Tolerances:
    """Per-joint (J1..J7) path and goal tolerances [rad, rad/s, rad/s^2] and the goal time [s];
    0 = not checked (the joint_trajectory_controller's SegmentTolerances)."""

    KINDS = ("position", "velocity", "acceleration")

    def __init__(self, path: dict, goal: dict, goal_time: float):
        self.path, self.goal, self.goal_time = path, goal, goal_time

    def copy(self) -> "_Tolerances":
        return _Tolerances({k: list(v) for k, v in self.path.items()},
                           {k: list(v) for k, v in self.goal.items()}, self.goal_time)

    @staticmethod
    def violation(tol: dict, err_q, err_qd) -> str:
        """'' when the errors are within ``tol``, else which joint is outside and by how much."""
        for kind, err, unit in (("position", err_q, "rad"), ("velocity", err_qd, "rad/s")):
            if err is None:
                continue
            for j, e, t in zip(JOINTS, err, tol[kind]):
                if t > 0.0 and abs(e) > t:
                    return f"{j} {kind} error {e:+.6g} {unit} beyond {t:g} {unit}"
        return ""


def _resolve_tolerance(default: float, value: float) -> float:
    """control_msgs/JointTolerance: > 0 the value, 0 the default, -1 erased (not checked)."""
    if value > 0.0:
        return value
    if abs(value + 1.0) < 1e-7:
        return 0.0
    if value < 0.0:
        raise ValueError(f"illegal tolerance value {value!r}")
    return default  # 0 (or NaN, as the joint_trajectory_controller takes it)


class _ActionGoal:
    """An accepted FollowJointTrajectory goal until its result is sent."""

    def __init__(self, handle, goal_id: int, tolerances: _Tolerances):
        self.handle = handle
        self.goal_id = goal_id
        self.tol = tolerances
        self.t_start: float | None = None   # trajectory time origin once started [s]
        self.t_end: float | None = None     # end of its trajectory [s]
        self.last_feedback_ns: int | None = None


class TrajectoryNode(Node):
    def __init__(self, **kwargs):
        super().__init__("trajectory_node", **kwargs)
        for name, default, descriptor in PARAMETERS:
            self.declare_parameter(name, default, descriptor)
        for name, _, _ in PARAMETERS:
            reason = self._check(name, self.get_parameter(name).value)
            if reason:
                raise ConfigError(f"parameter {name}: {reason}")
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._limits_base = JointLimits.from_description()
        postures = description.load_postures()
        q0 = postures[self.get_parameter("initial_posture").value]
        self._generator = self._make_generator()
        self._traj = Trajectory(q0, 0.0)
        self._q_initial = q0
        self._mode = "idle"               # idle | moving | settling | stopping | holding | an ENDED outcome
        self._final_mode = "stopped"      # what "stopping" becomes at rest
        self._goal_id: int | None = None  # the goal being executed (or last executed)
        self._next_goal_id = 1
        self._pending: _Pending | None = None
        self._command: tuple | None = None  # ("stop", final mode) | ("hold", None), applied at the next tick
        self._last_tick: int | None = None
        self._last_setpoints: list[float] | None = None
        self._rejection: dict | None = None
        self._result: dict | None = None  # how the last goal ended: {goal_id, outcome, progress, reason}
        self._reached: float | None = None  # progress of the current goal_id when it ended
        self._outcome: str | None = None    # and how it ended
        self._last_status_key = None
        # plans: what the drivers sample; the same buffer gives the desired state at a /joint_states stamp
        self._epoch = 0
        # plan ids start at the node's start time [us since the Unix epoch], so that the plans of a
        # restarted trajectory_node are newer than its predecessor's (the drivers take only newer ids)
        self._first_plan_id = time.time_ns() // 1000
        self._next_plan_id = self._first_plan_id
        self._started = False   # the first /joint_states came: the hold plan is out (see _start)
        self._plans = sdfc_plan.PlanBuffer(q0)
        self._published: list[Trajectory] = []   # the newest trajectories already sent as plans
        self._publish_setpoints = self.get_parameter("publish_setpoints").value
        self._lead_ticks = 0 if self.get_parameter("lockstep").value else int(
            math.ceil(self.get_parameter("plan_lead_s").value / TICK_S - 1e-9))
        # action goals not yet ended (by goal id), the one whose trajectory runs, validated requests
        self._actions: dict[int, _ActionGoal] = {}
        self._active_action: _ActionGoal | None = None
        self._prepared: dict[int, tuple] = {}
        self._actual: tuple | None = None  # (stamp ns, q, qd or None) of the newest /joint_states
        self._last_state_ns: int | None = None
        self._bad_joint_states = 0

        self._pub_setpoints = self.create_publisher(Float64MultiArray, bus.TOPIC_SETPOINTS, 10)
        self._pub_plan = self.create_publisher(Float64MultiArray, sdfc_plan.TOPIC, QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
            history=HistoryPolicy.KEEP_LAST, depth=8))
        self._pub_status = self.create_publisher(String, TOPIC_STATUS, 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._pub_state = self.create_publisher(JointTrajectoryControllerState, "~/controller_state", 10)
        self._state_msg = JointTrajectoryControllerState(joint_names=list(JOINTS), speed_scaling_factor=1.0)
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self._on_joint_states, 10)
        self._action_server = None   # served from the first /joint_states on (_start): goals need the state
        self.create_subscription(JointTrajectory, TOPIC_JOINT_TRAJECTORY, self._on_joint_trajectory, 10)
        if self.get_parameter("target_msg_type").value == "JointState":
            self.create_subscription(JointState, TOPIC_TARGET, self._on_target_joint_state, 10)
        else:
            self.create_subscription(JointTrajectory, TOPIC_TARGET, self._on_target_trajectory, 10)
        if self.get_parameter("lockstep").value:
            self.create_subscription(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, self._on_sensor_frames, 10)
        else:
            self.create_timer(TICK_S, self._on_timer)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/hold", self._on_hold)
        self.create_timer(1.0 / self.get_parameter("status_rate_hz").value, self._publish_status)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f"waiting for {TOPIC_JOINT_STATES} to hold posture "
                               f"'{self.get_parameter('initial_posture').value}' and serve FollowJointTrajectory")

    def destroy_node(self):
        if self._action_server is not None:
            self._action_server.destroy()
        super().destroy_node()

    # --- parameters ----------------------------------------------------------------------------
    def _check(self, name: str, value) -> str:
        if name == "initial_posture":
            names = description.load_postures()
            if value not in names:
                return f"unknown posture {value!r} (known: {', '.join(names)})"
        elif name == "ramp" and value not in RAMPS:
            return f"must be one of {', '.join(RAMPS)}, got {value!r}"
        elif name == "target_msg_type" and value not in TARGET_TYPES:
            return f"must be one of {', '.join(TARGET_TYPES)}, got {value!r}"
        elif name == "max_acceleration_rad_s2":
            v = list(value)
            if len(v) != len(JOINTS) or not all(math.isfinite(a) and 0 < a <= 100 for a in v):
                return f"must be {len(JOINTS)} values in (0, 100] rad/s^2, got {v}"
        elif name == "action_name":
            from rclpy.validate_topic_name import validate_topic_name
            try:
                validate_topic_name(value)
            except Exception as exc:  # rclpy's InvalidTopicNameException
                return f"not a valid action name: {exc}"
        elif name.startswith("constraints.") or name.endswith("_rate_hz"):
            if not math.isfinite(value) or value < 0.0:
                return f"must be a finite number >= 0, got {value!r}"
        return ""

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            reason = self._check(p.name, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{p.name}: {reason}")
        # the new values take effect for the next goal
        values = {n: self.get_parameter(n).value for n in _GENERATOR_PARAMETERS}
        values.update({p.name: p.value for p in params})
        try:
            self._generator = self._make_generator(values)
        except TrajectoryError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _make_generator(self, values: dict | None = None) -> TrajectoryGenerator:
        v = values or {n: self.get_parameter(n).value for n in _GENERATOR_PARAMETERS}
        base = self._limits_base
        acc = tuple(float(a) for a in v["max_acceleration_rad_s2"])
        limits = JointLimits(base.q_min, base.q_max, base.qd_max, acc)
        ramp = RampTimes(v["accel_time_s"], v["decel_time_s"]) if v["ramp"] == "times" else RampAccels(acc, acc)
        return TrajectoryGenerator(limits, ramp, math.radians(v["nominal_speed_deg_s"]))

    # --- goals -------------------------------------------------------------------------------------
    def _on_joint_trajectory(self, msg: JointTrajectory) -> None:
        times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points]
        self._receive(msg.header.stamp, lambda gen: gen.make_goal(
            msg.joint_names, [list(p.positions) for p in msg.points], times_s=times,
            velocities=[list(p.velocities) for p in msg.points],
            accelerations=[list(p.accelerations) for p in msg.points],
            speed_fraction=self.get_parameter("speed_fraction").value))

    def _on_target_trajectory(self, msg: JointTrajectory) -> None:
        def make(gen):
            if len(msg.points) != 1:
                raise TrajectoryError(f"a target has exactly one point, got {len(msg.points)}")
            return gen.make_goal(msg.joint_names, [list(msg.points[0].positions)],
                                 speed_fraction=self.get_parameter("speed_fraction").value)
        self._receive(msg.header.stamp, make)

    def _on_target_joint_state(self, msg: JointState) -> None:
        self._receive(msg.header.stamp, lambda gen: gen.make_goal(
            msg.name, [list(msg.position)], speed_fraction=self.get_parameter("speed_fraction").value))

    def _receive(self, stamp, make_goal) -> None:
        goal_id = self._next_goal_id
        self._next_goal_id += 1
        start_ns = self._checked_start(goal_id, stamp)
        try:
            goal = make_goal(self._generator)
            # plan once now against the state the goal will start from, to reject it at once
            self._plan(goal, self._start_time(start_ns))
        except TrajectoryError as exc:
            self._reject(goal_id, str(exc))
            return
        self._accept(_Pending(goal_id, goal, start_ns))

    def _checked_start(self, goal_id: int, stamp) -> int | None:
        """The goal's start [ns] from its header stamp: None (the next tick) for a zero stamp or one
        not after the last tick processed."""
        start_ns = stamp_ns(stamp) or None
        if start_ns is not None and self._last_tick is not None and start_ns <= self._last_tick * NS_PER_TICK:
            self.get_logger().warning(f"goal {goal_id}: start time {start_ns * 1e-9:.4f} s is not after the last "
                                      f"tick processed ({self._last_tick} ms): starting at the next tick")
            start_ns = None
        if start_ns is None and self._lead_ticks:   # free-running: ahead of the drivers by the lead
            now = self.get_clock().now().nanoseconds // NS_PER_TICK
            start_ns = (max(now, -1 if self._last_tick is None else self._last_tick) + self._lead_ticks) * NS_PER_TICK
        return start_ns

    def _accept(self, pending: _Pending) -> None:
        if self._pending is not None:
            self.get_logger().info(f"goal {self._pending.goal_id} replaced by goal {pending.goal_id} before it started")
            self._cancel_pending(f"replaced by goal {pending.goal_id} before it started")
        self._pending = pending
        goal, start_ns = pending.goal, pending.start_ns
        if start_ns is not None:   # planned now, published now: the drivers switch at its start tick
            t0 = self._start_time(start_ns)
            try:
                g = goal if pending.make is None else pending.make(self._generator, self._rest_at(t0))
                pending.planned = self._plan(g, t0)
            except TrajectoryError:
                pending.planned = None   # planned again at the start (and rejected there with the reason)
            else:
                self._publish_plan(pending.planned)
        self.get_logger().info(f"goal {pending.goal_id} accepted{' (action)' if pending.action else ''}: "
                               f"{len(goal.positions)} point(s), "
                               f"{'timed' if goal.times_s else f'speed fraction {goal.speed_fraction:g}'}"
                               + (f", start at {start_ns * 1e-9:.3f} s" if start_ns else ""))
        self._publish_status()

    def _start_time(self, start_ns: int | None, tick: int | None = None) -> float:
        """The goal's time origin [s]: its stamp, or (None) the time of ``tick``, by default the
        next tick to be processed."""
        if start_ns is None:
            if tick is None:
                tick = 0 if self._last_tick is None else self._last_tick + 1
            return tick * TICK_S
        if start_ns % NS_PER_TICK == 0:
            return (start_ns // NS_PER_TICK) * TICK_S  # on the grid: the same float as that tick's time
        return start_ns * 1e-9

    def _plan(self, goal: Goal, t0: float) -> Trajectory:
        return self._generator.plan(goal, t0, self._traj)

    def _rest_at(self, t0: float) -> list[float]:
        """Where the running motion comes to rest when a goal starts at ``t0`` (the new goal's
        segments start there: :meth:`TrajectoryGenerator.plan`)."""
        return list(self._traj.stopped(t0).q_final)

    def _reject(self, goal_id: int, reason: str) -> None:
        self.get_logger().error(f"goal {goal_id} rejected: {reason}")
        self._rejection = {"goal_id": goal_id, "reason": reason}
        self._publish_status()

    def _end(self, goal_id: int, outcome: str, progress: float, reason: str, action: tuple | None = None) -> None:
        """Record how goal ``goal_id`` ended (one of ENDED) with the progress it had reached; an
        action goal gets its result: ``action`` = (status, error_code, error_string), by default
        ABORTED with INVALID_GOAL and the reason (a goal the node ended for another cause)."""
        self._result = {"goal_id": goal_id, "outcome": outcome, "progress": progress, "reason": reason}
        if goal_id == self._goal_id:
            self._reached, self._outcome = progress, outcome
        ag = self._actions.pop(goal_id, None)
        if ag is not None:
            status, code, text = action or ("aborted", _R.INVALID_GOAL, f"Current goal {outcome}: {reason}")
            self._result["action"] = {"status": status, "error_code": code, "error_string": text}
            self._finish_action(ag, status, code, text)
            if self._active_action is ag:
                self._active_action = None
        text = f"goal {goal_id} {outcome} at progress {progress:.3f}: {reason}"
        if outcome == "aborted":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _end_running(self, t: float, outcome: str, reason: str) -> None:
        """End the goal that runs now (if any, and not ended yet) with ``outcome`` at time ``t``."""
        if self._mode in ("moving", "settling") and self._goal_id is not None and self._reached is None:
            self._end(self._goal_id, outcome, self._traj.progress(t), reason)

    def _cancel_pending(self, reason: str) -> None:
        if self._pending is not None:
            self._end(self._pending.goal_id, "cancelled", 0.0, reason)
            self._drop_pending()

    def _drop_pending(self) -> None:
        """Forget the pending goal; if its plan went out, send the current trajectory from its start
        on, so that the drivers do not run a goal that will not run (a plan replaces what starts at
        or after its t_begin)."""
        p, self._pending = self._pending, None
        if p is not None and p.planned is not None:
            t0 = p.planned.t_begin
            self._publish_plan(Trajectory(self._traj.q_hold, t0, self._traj.segments))

    # --- FollowJointTrajectory -------------------------------------------------------------------
    def _action_server_name(self) -> str:
        name = self.get_parameter("action_name").value
        return name if name.startswith("/") else f"{self.get_namespace().rstrip('/')}/{name}"

    def _action_goal(self, request) -> GoalResponse:
        """Validate a goal as the joint_trajectory_controller does, and as the topic is validated;
        a rejection is logged and published in the status with its reason."""
        goal_id = self._next_goal_id
        self._next_goal_id += 1
        try:
            self._prepared[id(request)] = self._prepare(goal_id, request)
        except TrajectoryError as exc:
            self._reject(goal_id, f"action goal: {exc}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _prepare(self, goal_id: int, request) -> tuple:
        msg = request.trajectory
        names = list(msg.joint_names)
        if not names:
            raise TrajectoryError("Empty joint names on incoming trajectory.")
        if not msg.points:
            raise TrajectoryError("Empty trajectory received.")
        for n in names:
            if n not in JOINTS:
                raise TrajectoryError(f"Incoming joint {n} doesn't match the controller's joints "
                                      f"({', '.join(JOINTS)}).")
        if set(names) != set(JOINTS) and not self.get_parameter("allow_partial_joints_goal").value:
            raise TrajectoryError(f"Joints on incoming trajectory don't match the controller joints: it names "
                                  f"{', '.join(names)}; a goal must name all {len(JOINTS)} "
                                  f"(allow_partial_joints_goal is false).")
        points = list(msg.points)
        for i, pt in enumerate(points):
            for field, allow_empty in (("positions", False), ("velocities", True), ("accelerations", True)):
                v = list(getattr(pt, field))
                if len(v) != len(names) and not (allow_empty and not v):
                    raise TrajectoryError(f"Mismatch between joint_names size ({len(names)}) and {field} "
                                          f"({len(v)}) at point #{i}.")
                for n, x in zip(names, v):
                    if not math.isfinite(x):
                        raise TrajectoryError(f"point {i}: {n} {field[:-1]} {x!r} is not a finite number")
            if list(pt.effort):
                raise TrajectoryError(f"point {i}: trajectories with effort fields are not supported")
        times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in points]
        skip_first = len(points) > 1 and times[0] == 0.0 and times[1] > 0.0
        start_ns = stamp_ns(msg.header.stamp) or None
        if start_ns is not None and self._last_tick is not None and (
                start_ns * 1e-9 + times[-1] < self._last_tick * TICK_S):
            raise TrajectoryError(f"Received trajectory with non-zero start time ({start_ns * 1e-9:.6f} s) that "
                                  f"ends in the past ({start_ns * 1e-9 + times[-1]:.6f} s; now "
                                  f"{self._last_tick * TICK_S:.6f} s)")
        start_ns = self._checked_start(goal_id, msg.header.stamp)
        missing = [j for j in JOINTS if j not in names]
        fraction = self.get_parameter("speed_fraction").value

        def rows(field):
            return [list(getattr(p, field)) for p in points]

        positions, velocities, accelerations = rows("positions"), rows("velocities"), rows("accelerations")

        def make(gen: TrajectoryGenerator, q_rest) -> Goal:
            """The goal over all joints: missing ones hold ``q_rest`` (rest with zero velocity)."""
            fill = [q_rest[JOINTS.index(j)] for j in missing]
            zeros = [0.0] * len(missing)
            all_names = names + missing
            pos = [p + fill for p in positions]
            vel = [v + zeros if v else v for v in velocities]
            acc = [a + zeros if a else a for a in accelerations]
            first = 1 if skip_first else 0
            return gen.make_goal(all_names, pos[first:], times_s=times[first:], velocities=vel[first:],
                                 accelerations=acc[first:], speed_fraction=fraction)

        t0 = self._start_time(start_ns)
        q_rest = self._rest_at(t0)
        goal = make(self._generator, q_rest)
        self._plan(goal, t0)
        if skip_first:  # MoveIt's first point: the start state at time 0, taken as reached
            dev = max((abs(v - q_rest[JOINTS.index(n)]) for n, v in zip(names, positions[0])), default=0.0)
            if dev > START_POINT_TOLERANCE_RAD:
                self.get_logger().warning(f"goal {goal_id}: its first point (time 0) is {dev:.4g} rad from the "
                                          f"desired start; the motion starts from the desired start")
        return goal_id, goal, start_ns, make, self._tolerances(goal_id, request)

    def _tolerances(self, goal_id: int, request) -> _Tolerances:
        """The node's defaults (constraints.*) with the goal's own tolerances, resolved as the
        joint_trajectory_controller resolves them (an illegal one: the defaults, logged)."""
        p = self.get_parameter
        n = len(JOINTS)
        default = _Tolerances(
            {"position": [p(f"constraints.{j}.trajectory").value for j in JOINTS], "velocity": [0.0] * n,
             "acceleration": [0.0] * n},
            {"position": [p(f"constraints.{j}.goal").value for j in JOINTS],
             "velocity": [p("constraints.stopped_velocity_tolerance").value] * n, "acceleration": [0.0] * n},
            p("constraints.goal_time").value)
        tol = default.copy()
        try:
            d = request.goal_time_tolerance
            tol.goal_time = _resolve_tolerance(default.goal_time, d.sec + d.nanosec * 1e-9)
            for field, target, base in (("path_tolerance", tol.path, default.path),
                                        ("goal_tolerance", tol.goal, default.goal)):
                for jt in getattr(request, field):
                    if jt.name not in JOINTS:
                        raise ValueError(f"joint {jt.name!r} in goal.{field} does not exist")
                    k = JOINTS.index(jt.name)
                    for kind in _Tolerances.KINDS:
                        try:
                            target[kind][k] = _resolve_tolerance(base[kind][k], getattr(jt, kind))
                        except ValueError as exc:
                            raise ValueError(f"goal.{field} {jt.name} {kind}: {exc}") from None
        except ValueError as exc:
            self.get_logger().error(f"goal {goal_id}: {exc}: using the default tolerances")
            return default
        return tol

    def _action_accepted(self, handle) -> None:
        prepared = self._prepared.pop(id(handle.request), None)
        if prepared is None:  # not from _action_goal (cannot happen with rclpy's server): end it
            self._finish_action(_ActionGoal(handle, 0, None), "aborted", _R.INVALID_GOAL, "goal was not validated")
            return
        goal_id, goal, start_ns, make, tol = prepared
        ag = _ActionGoal(handle, goal_id, tol)
        # the joint_trajectory_controller ends the running action goal when it accepts a new one
        for other in list(self._actions.values()):
            progress = 0.0 if other.t_start is None else self._traj.progress((self._last_tick or 0) * TICK_S)
            self._end(other.goal_id, "cancelled", progress, f"preempted by action goal {goal_id}",
                      action=("aborted", _R.INVALID_GOAL, TEXT_PREEMPTED))
            if self._pending is not None and self._pending.goal_id == other.goal_id:
                self._drop_pending()
        self._actions[goal_id] = ag
        self._accept(_Pending(goal_id, goal, start_ns, make=make, action=ag))

    def _action_cancel(self, handle) -> CancelResponse:
        """Cancel: a pending goal is dropped, a running one decelerates to rest from the next tick
        (~/stop); the result is CANCELED with error_code SUCCESSFUL, as the controller's."""
        ag = next((a for a in self._actions.values() if a.handle == handle), None)
        if ag is None:
            return CancelResponse.REJECT
        self.get_logger().info(f"goal {ag.goal_id}: cancel requested by the action client")
        canceled = ("canceled", _R.SUCCESSFUL, "")
        if self._pending is not None and self._pending.goal_id == ag.goal_id:
            self._drop_pending()
            self._end(ag.goal_id, "cancelled", 0.0, "cancel requested before it started", action=canceled)
        else:
            self._end(ag.goal_id, "cancelled", self._traj.progress((self._last_tick or 0) * TICK_S),
                      "cancel requested by the action client", action=canceled)
            self._command = ("stop", "cancelled")
        self._publish_status()
        return CancelResponse.ACCEPT

    def _action_result(self, handle):
        """The execute callback, run once the goal's result is known (see _finish_action)."""
        status, code, text = handle._sdfc_result
        {"succeeded": handle.succeed, "aborted": handle.abort, "canceled": handle.canceled}[status]()
        return FollowJointTrajectory.Result(error_code=code, error_string=text)

    def _finish_action(self, ag: _ActionGoal, status: str, code: int, text: str) -> None:
        """Send the result. rclpy runs the execute callback when told to; it is told only now,
        because an execute coroutine that awaits the result is resumed by the executor on every
        spin, a busy loop for as long as the goal runs."""
        h = ag.handle
        h._sdfc_result = (status, code, text)
        if h.status in (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_CANCELING):
            h.execute(self._action_result)  # ACCEPTED -> EXECUTING (unless canceling), then the callback
        else:
            self._action_server.notify_execute(h, self._action_result)

    @staticmethod
    def _goal_executing(ag: _ActionGoal) -> None:
        """ACCEPTED -> EXECUTING when the goal's trajectory starts (rclpy's execute() would also run
        the execute callback at once)."""
        try:
            if ag.handle.status == GoalStatus.STATUS_ACCEPTED:
                ag.handle._update_state(GoalEvent.EXECUTE)
        except (AttributeError, RCLError):
            pass  # the status stays ACCEPTED until the result; nothing else depends on it

    # --- /joint_states: tolerances, feedback, controller state ------------------------------------
    def _on_joint_states(self, msg: JointState) -> None:
        names = list(msg.name)
        try:
            idx = [names.index(j) for j in JOINTS]
        except ValueError:
            self._bad_joint_states += 1
            self.get_logger().warning(f"{TOPIC_JOINT_STATES} without all of {', '.join(JOINTS)}: ignored",
                                      throttle_duration_sec=5.0)
            return
        if len(msg.position) != len(names):
            self._bad_joint_states += 1
            self.get_logger().warning(f"{TOPIC_JOINT_STATES} with {len(msg.position)} positions for {len(names)} "
                                      f"names: ignored", throttle_duration_sec=5.0)
            return
        q = [float(msg.position[i]) for i in idx]
        qd = [float(msg.velocity[i]) for i in idx] if len(msg.velocity) == len(names) else None
        if not all(math.isfinite(v) for v in q + (qd or [])):
            self._bad_joint_states += 1
            self.get_logger().warning(f"{TOPIC_JOINT_STATES} with a non-finite value: ignored",
                                      throttle_duration_sec=5.0)
            return
        s_ns = stamp_ns(msg.header.stamp)
        if not self._started and (self.get_parameter("lockstep").value or
                                  self.get_clock().now().nanoseconds + RESTART_TICKS * NS_PER_TICK >= s_ns):
            self._start(s_ns, q)   # (free-running: once the node's clock has the sim's time, goals start right)
        if self._actual is not None and s_ns < self._actual[0]:  # time went back (a reset): rates restart
            self._last_state_ns = None
            for ag in self._actions.values():
                ag.last_feedback_ns = None
        self._actual = (s_ns, q, qd)
        s = (s_ns // NS_PER_TICK) * TICK_S if s_ns % NS_PER_TICK == 0 else s_ns * 1e-9  # tick times exactly
        q_d, qd_d, qdd_d = self._plans.trajectory_at(s).sample(s)
        err_q = [d - a for d, a in zip(q_d, q)]
        err_qd = [d - a for d, a in zip(qd_d, qd)] if qd is not None else None
        ag = self._active_action
        if ag is not None and ag.t_start is not None and s >= ag.t_start:
            self._publish_feedback(ag, msg.header.stamp, s, s_ns, (q_d, qd_d, qdd_d), (q, qd), (err_q, err_qd))
            self._check_tolerances(ag, s, err_q, err_qd)
        rate = self.get_parameter("state_publish_rate_hz").value
        if rate > 0 and (self._last_state_ns is None or s_ns - self._last_state_ns >= round(1e9 / rate)):
            self._last_state_ns = s_ns
            m = self._state_msg  # one message, refilled: building one costs more than publishing it
            m.header.stamp = msg.header.stamp
            m.reference.positions, m.reference.velocities, m.reference.accelerations = q_d, qd_d, qdd_d
            m.feedback.positions, m.feedback.velocities = q, qd or []
            m.error.positions, m.error.velocities = err_q, err_qd or []
            self._pub_state.publish(m)

    def _start(self, s_ns: int, q: list[float]) -> None:
        """The first /joint_states: send the hold plan. A fresh arm holds initial_posture (the drivers
        homed on it); an arm farther than join_tolerance_rad from it is a running one this node
        joined after a restart: hold where it is, from the state's stamp on, so nothing jumps."""
        self._started = True
        self._action_server = ActionServer(
            self, FollowJointTrajectory, self.get_parameter("action_name").value,
            execute_callback=self._action_result, goal_callback=self._action_goal,
            handle_accepted_callback=self._action_accepted, cancel_callback=self._action_cancel)
        self.get_logger().info(f"FollowJointTrajectory on {self._action_server_name()}")
        if self._goal_id is not None or self._pending is not None:
            return   # a goal came first: its plan is out
        t = (s_ns // NS_PER_TICK) * TICK_S
        far = max(abs(a - b) for a, b in zip(q, self._q_initial))
        name = self.get_parameter("initial_posture").value
        if far > self.get_parameter("join_tolerance_rad").value:
            self._traj = Trajectory(q, t)
            self.get_logger().warning(f"joined a running arm at t = {t:.3f} s, {math.degrees(far):.2f} deg from "
                                      f"'{name}': holding the measured posture until the first goal")
        else:
            self._traj = Trajectory(self._q_initial, t)
            self.get_logger().info(f"holding posture '{name}' until the first goal")
        self._publish_plan()

    def _publish_feedback(self, ag: _ActionGoal, stamp, s: float, s_ns: int, desired, actual, error) -> None:
        period_ns = round(1e9 / self.get_parameter("action_monitor_rate_hz").value)
        if ag.last_feedback_ns is not None and s_ns - ag.last_feedback_ns < period_ns:
            return
        ag.last_feedback_ns = s_ns
        fb = FollowJointTrajectory.Feedback(header=Header(stamp=stamp), joint_names=list(JOINTS))
        since = max(0, round((s - ag.t_start) * 1e9))
        fb.desired = JointTrajectoryPoint(positions=desired[0], velocities=desired[1], accelerations=desired[2],
                                          time_from_start=Duration(sec=since // 10**9, nanosec=since % 10**9))
        fb.actual = JointTrajectoryPoint(positions=actual[0], velocities=actual[1] or [])
        fb.error = JointTrajectoryPoint(positions=error[0], velocities=error[1] or [])
        ag.handle.publish_feedback(fb)

    def _check_tolerances(self, ag: _ActionGoal, s: float, err_q, err_qd) -> None:
        """The joint_trajectory_controller's checks at the state's time ``s``: path tolerances
        before the trajectory's end (violated: abort, decelerate to rest), goal tolerances after it
        (within: succeeded; still outside goal_time after the end: aborted, holding the goal)."""
        if s < ag.t_end:
            why = _Tolerances.violation(ag.tol.path, err_q, err_qd)
            if why:
                self._end(ag.goal_id, "aborted", self._traj.progress(s), f"path tolerance violated at "
                          f"{s:.3f} s: {why}", action=("aborted", _R.PATH_TOLERANCE_VIOLATED, TEXT_PATH))
                self._command = ("stop", "aborted")
                self._publish_status()
            return
        why = _Tolerances.violation(ag.tol.goal, err_q, err_qd)
        if not why:
            self._end(ag.goal_id, "succeeded", 1.0, "reached the goal within its goal tolerances",
                      action=("succeeded", _R.SUCCESSFUL, TEXT_SUCCEEDED))
            if self._mode in ("moving", "settling") and self._goal_id == ag.goal_id:
                self._mode = "succeeded"
            self._publish_status()
        elif ag.tol.goal_time > 0.0 and s - ag.t_end > ag.tol.goal_time:
            late = s - ag.t_end
            self._end(ag.goal_id, "aborted", 1.0, f"goal tolerance violated {late:.3f} s after the end: {why}",
                      action=("aborted", _R.GOAL_TOLERANCE_VIOLATED,
                              f"Aborted due to goal_time_tolerance exceeding by {late:f} seconds"))
            if self._mode in ("moving", "settling") and self._goal_id == ag.goal_id:
                self._mode = "aborted"
            self._publish_status()
        # else: within goal_time (or none set): wait for the next state

    # --- services ---------------------------------------------------------------------------------
    def _on_stop(self, request, response):
        self._command = ("stop", "stopped")
        self._cancel_pending("stop requested before it started")
        response.success, response.message = True, "decelerating to rest from the next tick"
        return response

    def _on_hold(self, request, response):
        self._command = ("hold", None)
        self._cancel_pending("hold requested before it started")
        response.success, response.message = True, "holding the desired position from the next tick"
        return response

    # --- ticks -------------------------------------------------------------------------------------
    def _on_sensor_frames(self, msg: Float64MultiArray) -> None:
        try:
            tick, _, _ = bus.unpack_sensor_frames(msg.data)
        except FrameError as exc:
            self.get_logger().warning(f"ignoring a sensor frame: {exc}", throttle_duration_sec=1.0)
            return
        self._tick(tick)

    def _on_timer(self) -> None:
        tick = self.get_clock().now().nanoseconds // NS_PER_TICK
        if self._last_tick is None or tick > self._last_tick or tick < self._last_tick - RESTART_TICKS:
            self._tick(tick)   # (far behind: the simulator was reset; _tick starts over)

    def _tick(self, k: int) -> None:
        if self._last_tick is not None and k == self._last_tick:  # a repeated frame: same answer
            if self._publish_setpoints and self._last_setpoints is not None:
                self._pub_setpoints.publish(bus_array("setpoints", self._last_setpoints))
            return
        before = self._traj
        if self._last_tick is not None and k < self._last_tick:
            self.get_logger().warning(f"tick went back from {self._last_tick} to {k}: restarting from the "
                                      f"initial posture")
            reason = f"the tick went back from {self._last_tick} to {k} (simulator reset)"
            self._end_running(self._last_tick * TICK_S, "aborted", reason)
            if self._pending is not None:
                self._end(self._pending.goal_id, "aborted", 0.0, reason)
            for ag in list(self._actions.values()):  # (none should be left)
                self._end(ag.goal_id, "aborted", 0.0, reason)
            self._traj, self._pending, self._command = Trajectory(self._q_initial, 0.0), None, None
            self._mode = {"moving": "aborted", "settling": "aborted", "stopping": self._final_mode}.get(
                self._mode, self._mode if self._mode in ENDED else "idle")
        t = k * TICK_S
        if self._command is not None:
            kind, final = self._command
            if kind == "stop":
                if self._mode in ("moving", "settling"):
                    self._end_running(t, "stopped", "~/stop")  # nothing when the goal has ended already
                    self._mode, self._final_mode = "stopping", final
                self._traj = self._traj.stopped(t)
            else:
                self._end_running(t, "stopped", "~/hold")
                self._traj, self._mode = self._traj.held(t), "holding"
        self._command = None
        p = self._pending
        if p is not None and (p.start_ns is None or p.start_ns <= k * NS_PER_TICK):
            self._pending = None
            t0 = self._start_time(p.start_ns, k)
            try:
                if p.planned is not None:
                    traj = p.planned
                else:
                    goal = p.goal if p.make is None else p.make(self._generator, self._rest_at(t0))
                    traj = self._plan(goal, t0)
            except TrajectoryError as exc:  # the state changed since receipt (stop, hold)
                self._end(p.goal_id, "aborted", 0.0, f"cannot start: {exc}")
                self._reject(p.goal_id, str(exc))
            else:
                self._end_running(t, "cancelled", f"preempted by goal {p.goal_id}")
                self._traj, self._mode, self._goal_id, self._reached = traj, "moving", p.goal_id, None
                if p.action is not None:
                    p.action.t_start, p.action.t_end = traj.t_begin, traj.t_end
                    self._active_action = p.action
                    self._goal_executing(p.action)
        if self._mode in ("moving", "stopping") and not self._traj.is_moving(t):
            if self._mode == "stopping":
                self._mode = self._final_mode
            elif self._active_action is not None and self._active_action.goal_id == self._goal_id:
                self._mode = "settling"  # the action's goal tolerances decide (on /joint_states)
            else:
                if self._reached is None:
                    self._end(self._goal_id, "succeeded", 1.0, "reached the goal")
                self._mode = self._outcome  # "succeeded", or how it ended while it ran (preempted)
        self._last_tick = k
        if self._traj is not before and not any(self._traj is x for x in self._published):
            self._publish_plan(self._traj)
        if self._publish_setpoints:
            q, qd, qdd = self._traj.sample(t)
            self._last_setpoints = bus.pack_setpoints(k, q, qd, qdd)
            self._pub_setpoints.publish(bus_array("setpoints", self._last_setpoints))
        if self._status_key() != self._last_status_key:
            self._publish_status()

    def _publish_plan(self, traj: Trajectory | None = None) -> None:
        """A trajectory in force from its t_begin on (default: the current one), as every driver
        will sample it."""
        traj = self._traj if traj is None else traj
        plan_id = self._next_plan_id
        self._next_plan_id += 1
        self._published = (self._published + [traj])[-8:]
        data = sdfc_plan.pack(plan_id, self._epoch, traj)
        self._plans.add(plan_id, traj)
        self._pub_plan.publish(Float64MultiArray(layout=MultiArrayLayout(
            dim=[MultiArrayDimension(label="plan", size=len(data), stride=len(data))]), data=data))

    # --- status -------------------------------------------------------------------------------------
    def status(self) -> dict:
        t = (self._last_tick or 0) * TICK_S
        active = self._mode in ("moving", "stopping")
        if self._goal_id is None:
            progress = 0.0
        elif self._reached is not None:   # the goal has ended (stopped, held, cancelled, aborted, succeeded)
            progress = self._reached
        else:
            progress = self._traj.progress(t)
        return {
            "state": self._mode,
            "goal_id": self._goal_id,
            "pending_goal_id": self._pending.goal_id if self._pending else None,
            "progress": progress,
            "time_remaining_s": self._traj.time_remaining(t) if active else 0.0,
            "tick": self._last_tick,
            "last_rejection": self._rejection,
            "last_result": self._result,
            "plan_id": self._next_plan_id - 1,   # the newest plan sent on /sdfc/trajectory/plan
        }

    def _status_key(self):
        return (self._mode, self._goal_id, self._pending.goal_id if self._pending else None,
                self._rejection and self._rejection["goal_id"],
                self._result and (self._result["goal_id"], self._result["outcome"]))

    def _publish_status(self) -> None:
        s = self.status()
        self._last_status_key = self._status_key()
        self._pub_status.publish(String(data=json.dumps(s)))

    def _publish_diagnostics(self) -> None:
        s = self.status()
        level = DiagnosticStatus.WARN if s["last_rejection"] else DiagnosticStatus.OK
        st = DiagnosticStatus(level=level, name="sdfc_controller: trajectory", hardware_id="sdfc_arm",
                              message=s["state"],
                              values=[KeyValue(key=k, value=str(v)) for k, v in s.items()]
                              + [KeyValue(key="ignored_joint_states", value=str(self._bad_joint_states))])
        self._pub_diag.publish(DiagnosticArray(header=self._header(), status=[st]))

    def _header(self) -> Header:
        return Header(stamp=self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
