"""Model feedforward node: the ``model`` compensator on the ROS graph.

Per tick k it computes the full rigid-body current feedforward
``I_ff = RNEA(q_hall, qd_d, qdd_d) / (k_t * r)`` per joint [A] with the same core code as the
in-process run (:class:`sdfc.rigid_body_feedforward.RigidBodyFeedforward`: Pinocchio with the URDF's
parameters, no friction, no rotor inertia) from the same inputs in the same tick order as
:class:`sdfc.harness.Harness`, and publishes ``/sdfc/bus/current_feedforward`` =
``[tick, (joint_index, i_ff_a) x 7]`` for tick k; drivers started with
``current_feedforward: true`` add it in place of their SDFC.

Inputs (what a robot controller has; never the simulator's ground truth):

* ``/sdfc/bus/setpoints``: ``qd_d``, ``qdd_d`` of tick k (the commands, as the SDFC uses them);
* ``/sdfc/bus/driver_state``: the Hall positions ``q_hall`` the drivers reported after tick
  k-1, i.e. their positions before tick k (records of one tick from several driver nodes are
  merged until all seven joints are in). Tick 0 has no driver state before it: the pose is the
  homing reference, ``initial_posture`` on the Hall grid (count = round(q / resolution)); the
  drivers apply no current in their first ``current_offset_calibration_ticks`` (20) anyway.

``lockstep: true`` (default): feedforward(k) is published once both ``setpoints(k)`` and the
complete ``driver_state(k-1)`` are in, so it is exactly the in-process number; a repeated
``setpoints(k)`` (a held sim) gets the same feedforward(k) again; ``setpoints(0)`` after later
ticks (a sim reset) starts over. ``lockstep: false`` (free-running graph): on every
``setpoints(k)`` at once, from the newest complete driver state.

Compute time per tick goes to ``/diagnostics`` (mean and max over the period) with the counts.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sdfc_msgs.msg import DriverState
from std_msgs.msg import Float64MultiArray, Header

from sdfc import bus, bus_messages, compensators, description
from sdfc.errors import ConfigError, FrameError
from sdfc_controller.node_common import bus_array, double_param, int_param, param, run_node

_P = ParameterType
PARAMETERS = (
    ("lockstep", True, param(
        _P.PARAMETER_BOOL, "true: feedforward(k) once setpoints(k) and the complete driver_state(k-1) are in "
        "(the in-process numbers); false: on every setpoints(k), from the newest complete driver state",
        read_only=True)),
    ("initial_posture", "home", param(
        _P.PARAMETER_STRING, "Named posture (sdfc_description config/postures.yaml) the drivers home on: "
        "the pose of tick 0, which has no driver state before it", read_only=True)),
    ("queue_depth", 100, int_param(
        "Depth of the bus subscriptions and the publisher [messages]", 1, 10000, read_only=True)),
    ("diagnostics_period_s", 1.0, double_param(
        "Period of the /diagnostics summary (compute time, counts) [s]", 0.05, 60.0, read_only=True)),
    ("sdfc_gains_file", "", param(
        _P.PARAMETER_STRING, "SDFC gains whose friction terms (k_v0, k_v, a_f) the model adds; '' = the "
        "committed tuned gains (as the drivers), 'table6' = the paper's Table 6 converted", read_only=True)),
)
MAX_PENDING_TICKS = 1000  # setpoints / incomplete driver states kept while waiting


class ModelFeedforwardNode(Node):
    def __init__(self, **kwargs):
        super().__init__("model_feedforward_node", **kwargs)
        for name, default, descriptor in PARAMETERS:
            self.declare_parameter(name, default, descriptor)
        postures = description.load_postures()
        posture = self.get_parameter("initial_posture").value
        if posture not in postures:
            raise ConfigError(f"parameter initial_posture: unknown posture {posture!r} "
                              f"(known: {', '.join(postures)})")
        from sdfc.rigid_body_feedforward import RigidBodyFeedforward  # the in-process `model` compensator: the same code

        motors = description.load_motors()
        self._joints = description.JOINTS
        self._indices = list(range(len(self._joints)))
        gains_path = compensators.gains_path_of_parameter(self.get_parameter("sdfc_gains_file").value)
        gains = description.load_sdfc_gains(gains_path) if gains_path else description.gains_from_table6()
        self._feedforward = RigidBodyFeedforward(motors, gains=gains)
        res = [motors[j].resolution_rad for j in self._joints]
        self._q_initial = [round(q / r) * r for q, r in zip(postures[posture], res)]
        self._lockstep = self.get_parameter("lockstep").value
        self._open: dict[int, dict[int, float]] = {}     # driver_state records by tick, until complete
        self._q_after: dict[int, list[float]] = {}        # complete Hall poses by tick (lock-step)
        self._q_newest: tuple[int, list[float]] | None = None
        self._setpoints: dict[int, tuple] = {}            # setpoints waiting for driver_state(k-1)
        self._last: tuple[int, list[float]] | None = None  # the newest feedforward sent: (tick, data)
        self.published = 0
        self.republished = 0
        self.restarts = 0
        self.bad_messages = 0
        self._compute_us: list[float] = []
        depth = self.get_parameter("queue_depth").value
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self._pub = self.create_publisher(Float64MultiArray, bus.TOPIC_FEEDFORWARD, qos)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(DriverState, bus.TOPIC_DRIVER_STATE, self._on_driver_state, qos)
        self.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS, self._on_setpoints, qos)
        self.create_timer(self.get_parameter("diagnostics_period_s").value, self._publish_diagnostics)
        self.get_logger().info(f"rigid-body current feedforward (Pinocchio RNEA, {description.urdf_path().name}, "
                               f"datasheet rotor inertia, friction of {gains_path or 'Table 6'}) "
                               f"on {bus.TOPIC_FEEDFORWARD}, {'lock-step' if self._lockstep else 'free-running'}")

    def _bad(self, exc: Exception) -> None:
        self.bad_messages += 1
        self.get_logger().warning(f"dropped a bus message: {exc}", throttle_duration_sec=1.0)

    # --- inputs ----------------------------------------------------------------------------------
    def _on_driver_state(self, msg: DriverState) -> None:
        try:
            tick, states = bus.unpack_driver_state(bus_messages.array_of_msg("driver_state", msg))
        except FrameError as exc:
            self._bad(exc)
            return
        newest = self._q_newest[0] if self._q_newest is not None else -1
        restarted = tick == 0 and newest > 0     # the drivers started over (sim reset)
        if tick <= newest and not restarted:
            return  # a tick already complete: late or repeated records
        records = self._open.setdefault(tick, {})
        for s in states:
            if 0 <= s.joint_index < len(self._joints):
                records[s.joint_index] = s.q_hall_rad
        if len(records) < len(self._joints):
            if len(self._open) > MAX_PENDING_TICKS:
                del self._open[min(self._open)]
            return
        del self._open[tick]
        if restarted:
            self._q_after.clear()
            self._open.clear()
        q = [records[j] for j in self._indices]
        self._q_newest = (tick, q)
        if not self._lockstep:
            return
        self._q_after[tick] = q
        for t in [t for t in self._q_after if t < tick - MAX_PENDING_TICKS]:
            del self._q_after[t]
        sp = self._setpoints.pop(tick + 1, None)
        if sp is not None:
            self._publish(tick + 1, q, sp)

    def _on_setpoints(self, msg: Float64MultiArray) -> None:
        try:
            tick, q_d, qd_d, qdd_d = bus.unpack_setpoints(msg.data)
        except FrameError as exc:
            self._bad(exc)
            return
        sp = (q_d, qd_d, qdd_d)
        last = self._last
        if last is not None and tick == last[0]:
            self._pub.publish(bus_array("feedforward", last[1]))   # a held tick: the same answer again
            self.republished += 1
            return
        if last is not None and tick < last[0]:
            if tick != 0:
                return  # a late duplicate
            self._restart()
        if not self._lockstep:
            q = self._q_newest[1] if self._q_newest is not None else self._q_initial
            self._publish(tick, q, sp)
            return
        if tick == 0:
            self._publish(0, self._q_initial, sp)
            return
        q = self._q_after.get(tick - 1)
        if q is None:
            self._setpoints[tick] = sp       # driver_state(k-1) is not in yet
            if len(self._setpoints) > MAX_PENDING_TICKS:
                del self._setpoints[min(self._setpoints)]
            return
        self._publish(tick, q, sp)

    def _restart(self) -> None:
        self.restarts += 1
        self._open.clear()
        self._q_after.clear()
        self._q_newest = None
        self._setpoints.clear()
        self._last = None
        self.get_logger().warning("setpoints restarted at tick 0 (simulator reset): starting over")

    # --- output ----------------------------------------------------------------------------------
    def _publish(self, tick: int, q_hall: list[float], setpoints) -> None:
        q_d, qd_d, qdd_d = setpoints
        t0 = time.perf_counter()
        ff = self._feedforward(tick, q_hall, q_d, qd_d, qdd_d)   # as Harness.step at tick k
        self._compute_us.append((time.perf_counter() - t0) * 1e6)
        data = bus.pack_feedforward(tick, self._indices, ff)
        self._pub.publish(bus_array("feedforward", data))
        self._last = (tick, data)
        self.published += 1
        for t in [t for t in self._q_after if t < tick - 1]:
            del self._q_after[t]
        for t in [t for t in self._setpoints if t <= tick]:
            del self._setpoints[t]

    def _publish_diagnostics(self) -> None:
        us = self._compute_us
        self._compute_us = []
        mean = sum(us) / len(us) if us else 0.0
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name="sdfc_controller: model feedforward",
                              hardware_id="sdfc_arm",
                              message=f"RNEA {mean:.1f} us mean per tick" if us else "no ticks in this period",
                              values=[KeyValue(key=k, value=str(v)) for k, v in (
                                  ("last_tick", self._last[0] if self._last else None),
                                  ("published", self.published), ("republished", self.republished),
                                  ("waiting_setpoints", len(self._setpoints)), ("restarts", self.restarts),
                                  ("bad_messages", self.bad_messages),
                                  ("compute_time_us_mean", f"{mean:.1f}"),
                                  ("compute_time_us_max", f"{max(us):.1f}" if us else "0.0"))])
        self._pub_diag.publish(DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[st]))


def main(args=None) -> int:
    return run_node(ModelFeedforwardNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
