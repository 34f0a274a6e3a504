"""Kinematics node: M_k, G_k (eq. 7, 8) of the sensed pose every 20 ms, normalised (section 4.1).

Subscribes ``/joint_states`` (the Hall-based sensed state from joint_state_node; never the
simulator's ground truth) and, for each JointState whose stamp lies on the ``period_ticks`` grid
(tick = stamp in ms, tick % period_ticks == 0), publishes ``/sdfc/bus/dynamics`` =
``[tick, M_k x 7, G_k x 7, q x 7]`` (normalised integers with Table 5's P_M, P_G and the pose
used). The drivers apply dynamics(k) at tick k + 1 (docs/INTERFACES.md).

Compute time per update (M_k, G_k and normalisation) goes to ``~/compute_time_us``
(std_msgs/Float64) and, summarised, to ``/diagnostics``; the paper's budget is one period
(20 ms) on a Raspberry Pi 3 (section 3.3).
"""
from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from sdfc_msgs.msg import Dynamics
from std_msgs.msg import Float64, Header

from sdfc import bus, bus_messages, description
from sdfc_controller.node_common import int_param, param, run_node, tick_of_stamp

_P = ParameterType
PARAMETERS = (
    ("period_ticks", bus.KINEMATICS_PERIOD_TICKS, int_param(
        "Kinematics period [ticks of 1 ms] (section 3.3: 20 ms); only /joint_states stamped on this grid "
        "are used", 1, 1000, read_only=True)),
    ("urdf_path", "", param(
        _P.PARAMETER_STRING, "URDF the chain is read from; empty: sdfc_description's urdf/sdfc_arm.urdf",
        read_only=True)),
    ("diagnostics_every_updates", 50, int_param(
        "Publish a compute-time summary on /diagnostics every this many updates", 1, 100000)),
)


class KinematicsNode(Node):
    def __init__(self, **kwargs):
        super().__init__("kinematics_node", **kwargs)
        for name, default, descriptor in PARAMETERS:
            self.declare_parameter(name, default, descriptor)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        from sdfc.harness import Kinematics  # the in-process harness's 50 Hz task: the same code
        from sdfc.urdf import load_chain

        self._period = self.get_parameter("period_ticks").value
        path = self.get_parameter("urdf_path").value or str(description.urdf_path())
        self._kinematics = Kinematics(load_chain(path), description.load_normalisers())
        self._joints = description.JOINTS
        self._updates = 0
        self._compute_us: list[float] = []  # since the last diagnostics message
        self._max_us = 0.0
        self._last_tick: int | None = None
        self._pub_dynamics = self.create_publisher(Dynamics, bus.TOPIC_DYNAMICS, 10)
        self._last_dynamics = None   # re-sent when the same grid tick's /joint_states comes again
        self._last_sent = 0.0
        self._pub_compute = self.create_publisher(Float64, "~/compute_time_us", 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # the newest two /joint_states (KEEP_LAST): a backlog would be stale gravity (joint_state_node's
        # DRIVER_STATE_DEPTH says what it did); lock-step has at most one grid tick's state in flight
        self.create_subscription(JointState, "/joint_states", self._on_joint_state, 2)
        self.get_logger().info(f"M_k, G_k every {self._period} ticks from {path}")

    def _on_set_parameters(self, params) -> SetParametersResult:
        # period_ticks and urdf_path are read-only (rclpy refuses them before this callback)
        for p in params:
            if p.name == "diagnostics_every_updates" and p.value < 1:
                return SetParametersResult(successful=False, reason="diagnostics_every_updates must be >= 1")
        return SetParametersResult(successful=True)

    def _pose(self, msg: JointState) -> list[float] | None:
        index = {n: i for i, n in enumerate(msg.name)}
        missing = [j for j in self._joints if j not in index]
        if missing or len(msg.position) != len(msg.name):
            self.get_logger().warning(f"/joint_states without positions for {missing or 'all joints'}: skipped",
                                      throttle_duration_sec=1.0)
            return None
        q = [float(msg.position[index[j]]) for j in self._joints]
        if not all(math.isfinite(v) for v in q):
            self.get_logger().warning(f"/joint_states with non-finite positions {q}: skipped",
                                      throttle_duration_sec=1.0)
            return None
        return q

    def _on_joint_state(self, msg: JointState) -> None:
        tick = tick_of_stamp(msg.header.stamp)
        if tick is None or tick % self._period:
            return
        if self._last_tick is not None and tick == self._last_tick:
            # done already; a repeat means a held graph whose drivers may have matched late: answer again
            now = time.monotonic()
            if self._last_dynamics is not None and now - self._last_sent > 0.1:
                self._last_sent = now
                self._pub_dynamics.publish(self._last_dynamics)
            return
        q = self._pose(msg)
        if q is None:
            return
        t0 = time.perf_counter()
        M_k, G_k = self._kinematics(q)  # eq. (7), (8), normalised with P_M, P_G (section 4.1)
        compute_us = (time.perf_counter() - t0) * 1e6
        self._last_tick = tick
        self._last_dynamics = bus_messages.msg_of_array("dynamics", bus.pack_dynamics(tick, M_k, G_k, q), Dynamics)
        self._last_sent = time.monotonic()
        self._pub_dynamics.publish(self._last_dynamics)
        self._pub_compute.publish(Float64(data=compute_us))
        self._updates += 1
        self._compute_us.append(compute_us)
        self._max_us = max(self._max_us, compute_us)
        if len(self._compute_us) >= self.get_parameter("diagnostics_every_updates").value:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        us = self._compute_us
        budget_us = self._period * 1000.0
        mean = sum(us) / len(us)
        level = DiagnosticStatus.OK if self._max_us < budget_us else DiagnosticStatus.WARN
        st = DiagnosticStatus(level=level, name="sdfc_controller: kinematics", hardware_id="sdfc_arm",
                              message=f"M_k/G_k compute {mean:.1f} us mean (budget {budget_us:.0f} us)",
                              values=[KeyValue(key="updates", value=str(self._updates)),
                                      KeyValue(key="last_tick", value=str(self._last_tick)),
                                      KeyValue(key="compute_time_us_last", value=f"{us[-1]:.1f}"),
                                      KeyValue(key="compute_time_us_mean", value=f"{mean:.1f}"),
                                      KeyValue(key="compute_time_us_max", value=f"{self._max_us:.1f}"),
                                      KeyValue(key="budget_us", value=f"{budget_us:.0f}")])
        self._pub_diag.publish(DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[st]))
        self._compute_us = []


def main(args=None) -> int:
    return run_node(KinematicsNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
