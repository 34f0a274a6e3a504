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

A goal is validated on receipt (and planned against the state it will start from); a rejected
goal is logged and published with its reason and nothing moves.
"""
from __future__ import annotations

import json
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from sdfc import bus, description
from sdfc.errors import ConfigError, FrameError, TrajectoryError
from sdfc.trajectory import (JOINTS, TICK_S, Goal, JointLimits, RampAccels, RampTimes, Trajectory,
                             TrajectoryGenerator)
from sdfc_controller.node_common import (NS_PER_TICK, bus_array, double_param, param, run_node,
                                         stamp_ns)

TOPIC_JOINT_TRAJECTORY = "/sdfc/trajectory/joint_trajectory"
TOPIC_TARGET = "/sdfc/trajectory/target"
TOPIC_STATUS = "/sdfc/trajectory/status"

RAMPS = ("times", "limits")
# how a goal ends (the status' last_result.outcome, and its state once the goal is over)
ENDED = ("succeeded", "stopped", "cancelled", "aborted")
TARGET_TYPES = ("JointState", "JointTrajectory")
_P = ParameterType

# the node's parameter schema: (name, default, descriptor); validated again in _check on every set
PARAMETERS = (
    ("initial_posture", "home", param(
        _P.PARAMETER_STRING, "Named posture (sdfc_description config/postures.yaml) held until the first goal",
        read_only=True)),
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
    ("lockstep", True, param(
        _P.PARAMETER_BOOL, "true: publish setpoints(k) on receipt of sensor_frames(k); false: every 1 ms of "
        "the node's clock", read_only=True)),
    ("target_msg_type", "JointState", param(
        _P.PARAMETER_STRING, "Message type of /sdfc/trajectory/target: JointState or JointTrajectory "
        "(one point)", read_only=True, constraints="one of: JointState, JointTrajectory")),
    ("status_rate_hz", 10.0, double_param(
        "Rate [Hz] of the periodic status message (it is also sent on every change)", 0.1, 100.0,
        read_only=True)),
)
_GENERATOR_PARAMETERS = ("ramp", "accel_time_s", "decel_time_s", "max_acceleration_rad_s2", "nominal_speed_deg_s")


class _Pending:
    """A validated goal waiting for its start tick."""

    def __init__(self, goal_id: int, goal: Goal, start_ns: int | None):
        self.goal_id = goal_id
        self.goal = goal
        self.start_ns = start_ns  # None: the next tick processed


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
        self._mode = "idle"               # idle | moving | stopping | holding | an ENDED outcome
        self._goal_id: int | None = None  # the goal being executed (or last executed)
        self._next_goal_id = 1
        self._pending: _Pending | None = None
        self._command: str | None = None  # "stop" | "hold", applied at the next tick
        self._last_tick: int | None = None
        self._last_setpoints: list[float] | None = None
        self._rejection: dict | None = None
        self._result: dict | None = None  # how the last goal ended: {goal_id, outcome, progress, reason}
        self._reached: float | None = None  # progress of the current goal_id when it ended
        self._last_status_key = None

        self._pub_setpoints = self.create_publisher(Float64MultiArray, bus.TOPIC_SETPOINTS, 10)
        self._pub_status = self.create_publisher(String, TOPIC_STATUS, 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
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
        self.get_logger().info(f"holding posture '{self.get_parameter('initial_posture').value}' until the first goal")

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
        start_ns = stamp_ns(stamp) or None
        if start_ns is not None and self._last_tick is not None and start_ns <= self._last_tick * NS_PER_TICK:
            self.get_logger().warning(f"goal {goal_id}: start time {start_ns * 1e-9:.4f} s is not after the last "
                                      f"tick processed ({self._last_tick} ms): starting at the next tick")
            start_ns = None
        try:
            goal = make_goal(self._generator)
            # plan once now against the state the goal will start from, to reject it at once
            self._plan(goal, self._start_time(start_ns))
        except TrajectoryError as exc:
            self._reject(goal_id, str(exc))
            return
        if self._pending is not None:
            self.get_logger().info(f"goal {self._pending.goal_id} replaced by goal {goal_id} before it started")
            self._cancel_pending(f"replaced by goal {goal_id} before it started")
        self._pending = _Pending(goal_id, goal, start_ns)
        self.get_logger().info(f"goal {goal_id} accepted: {len(goal.positions)} point(s), "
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

    def _reject(self, goal_id: int, reason: str) -> None:
        self.get_logger().error(f"goal {goal_id} rejected: {reason}")
        self._rejection = {"goal_id": goal_id, "reason": reason}
        self._publish_status()

    def _end(self, goal_id: int, outcome: str, progress: float, reason: str) -> None:
        """Record how goal ``goal_id`` ended (one of ENDED) with the progress it had reached."""
        self._result = {"goal_id": goal_id, "outcome": outcome, "progress": progress, "reason": reason}
        if goal_id == self._goal_id:
            self._reached = progress
        text = f"goal {goal_id} {outcome} at progress {progress:.3f}: {reason}"
        if outcome == "aborted":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _end_running(self, t: float, outcome: str, reason: str) -> None:
        """End the goal that is moving now (if any) with ``outcome`` at time ``t``."""
        if self._mode == "moving" and self._goal_id is not None:
            self._end(self._goal_id, outcome, self._traj.progress(t), reason)

    def _cancel_pending(self, reason: str) -> None:
        if self._pending is not None:
            self._end(self._pending.goal_id, "cancelled", 0.0, reason)
            self._pending = None

    # --- services ---------------------------------------------------------------------------------
    def _on_stop(self, request, response):
        self._command = "stop"
        self._cancel_pending("stop requested before it started")
        response.success, response.message = True, "decelerating to rest from the next tick"
        return response

    def _on_hold(self, request, response):
        self._command = "hold"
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
        if self._last_tick is None or tick > self._last_tick:
            self._tick(tick)

    def _tick(self, k: int) -> None:
        if self._last_tick is not None and k == self._last_tick:  # a repeated frame: same answer
            self._pub_setpoints.publish(bus_array("setpoints", self._last_setpoints))
            return
        if self._last_tick is not None and k < self._last_tick:
            self.get_logger().warning(f"tick went back from {self._last_tick} to {k}: restarting from the "
                                      f"initial posture")
            reason = f"the tick went back from {self._last_tick} to {k} (simulator reset)"
            self._end_running(self._last_tick * TICK_S, "aborted", reason)
            if self._pending is not None:
                self._end(self._pending.goal_id, "aborted", 0.0, reason)
            self._traj, self._pending, self._command = Trajectory(self._q_initial, 0.0), None, None
            self._mode = {"moving": "aborted", "stopping": "stopped"}.get(
                self._mode, self._mode if self._mode in ENDED else "idle")
        t = k * TICK_S
        if self._command == "stop":
            if self._mode == "moving":
                self._end_running(t, "stopped", "~/stop")
                self._mode = "stopping"
            self._traj = self._traj.stopped(t)
        elif self._command == "hold":
            self._end_running(t, "stopped", "~/hold")
            self._traj, self._mode = self._traj.held(t), "holding"
        self._command = None
        p = self._pending
        if p is not None and (p.start_ns is None or p.start_ns <= k * NS_PER_TICK):
            self._pending = None
            try:
                traj = self._plan(p.goal, self._start_time(p.start_ns, k))
            except TrajectoryError as exc:  # the state changed since receipt (stop, hold)
                self._end(p.goal_id, "aborted", 0.0, f"cannot start: {exc}")
                self._reject(p.goal_id, str(exc))
            else:
                self._end_running(t, "cancelled", f"preempted by goal {p.goal_id}")
                self._traj, self._mode, self._goal_id, self._reached = traj, "moving", p.goal_id, None
        if self._mode in ("moving", "stopping") and not self._traj.is_moving(t):
            if self._mode == "moving":
                self._end(self._goal_id, "succeeded", 1.0, "reached the goal")
            self._mode = "succeeded" if self._mode == "moving" else "stopped"
        self._last_tick = k
        q, qd, qdd = self._traj.sample(t)
        self._last_setpoints = bus.pack_setpoints(k, q, qd, qdd)
        self._pub_setpoints.publish(bus_array("setpoints", self._last_setpoints))
        if self._status_key() != self._last_status_key:
            self._publish_status()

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
                              values=[KeyValue(key=k, value=str(v)) for k, v in s.items()])
        self._pub_diag.publish(DiagnosticArray(header=self._header(), status=[st]))

    def _header(self) -> Header:
        return Header(stamp=self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
