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

import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from std_srvs.srv import Trigger

from sdfc import bus, description
from sdfc.errors import ConfigError, DescriptionError, FrameError, SdfcError, TransportError
from sdfc.firmware import config as fw_config
from sdfc.firmware.drivers import LocalDrivers
from sdfc.firmware.lockstep import TickGate
from sdfc.firmware.status import Fault, Status

BACKENDS = ("sim", "emulated", "spi")
_PTYPE = {"float": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER,
          "bool": ParameterType.PARAMETER_BOOL, "str": ParameterType.PARAMETER_STRING}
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
        self._gains_path = g("sdfc_gains_file").value or None
        self.configs = {}
        for j in self.joint_names:
            base = fw_config.load(j, gains_path=self._gains_path, driver_path=self._driver_path)
            values = {}
            for spec in fw_config.SCHEMA:
                p = self.declare_parameter(f"{j}.{spec.name}", getattr(base, spec.name), _descriptor(spec, j))
                values[spec.name] = p.value
            self.configs[description.JOINTS.index(j)] = fw_config.load(
                j, overrides=values, gains_path=self._gains_path, driver_path=self._driver_path)
        self.current_feedforward = g("current_feedforward").value
        if self.current_feedforward and self.backend_name != "sim":
            raise ConfigError(f"current_feedforward: true needs backend 'sim' (backend {self.backend_name!r}: "
                              f"the SPI codec v1 has no feedforward current field)")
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
        self._pending_dynamics = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        depth = g("queue_depth").value
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        n = len(self.joint_names)
        self._duty_layout = _layout("duty", n)
        self._state_layout = _layout("driver_state", n)
        self.pub_duty = self.create_publisher(Float64MultiArray, bus.TOPIC_DUTY, qos)
        self.pub_state = self.create_publisher(Float64MultiArray, bus.TOPIC_DRIVER_STATE, qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        if self.backend_name != "spi":
            self.create_subscription(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, self._on_sensor_frames, qos)
        self.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS, self._on_setpoints, qos)
        self.create_subscription(Float64MultiArray, bus.TOPIC_DYNAMICS, self._on_dynamics, qos)
        if self.current_feedforward:
            self.create_subscription(Float64MultiArray, bus.TOPIC_FEEDFORWARD, self._on_feedforward, qos)
        self.create_service(Trigger, "~/reset_fault", self._on_reset_fault)
        self.create_timer(g("diagnostics_period_s").value, self._publish_diagnostics)
        self.ticks_done = 0
        self.bad_messages = 0
        self.last_tick = -1
        self.fault_latches = 0
        self.rejected_setpoints = {"non_finite": 0, "future_tick": 0}
        self._faulted: set[int] = set()   # joints whose FAULT bit was set on the last tick
        self._sensor_tick: int | None = None  # newest sensor frame's tick (the reference for setpoints)
        self._log_limit = _LogLimiter()
        self.get_logger().info(f"driving {', '.join(self.joint_names)} with backend '{self.backend_name}'" +
                               (f", current feedforward from {bus.TOPIC_FEEDFORWARD}" if self.current_feedforward else ""))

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
        self.declare_parameter("sdfc_gains_file", "", ro("tuned SDFC gains in SI (sdfc_gains.yaml layout; "
                                                         "'' = Table 6 converted)", S))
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
            elif p.name == "wait_for_setpoints":
                self.gate.wait_for_setpoints = p.value
            elif p.name == "wait_for_feedforward":
                self.gate.wait_for_feedforward = p.value
            elif p.name == "feedforward_hold_ticks":
                self.gate.feedforward_hold_ticks = p.value
        for j, ch in self._joint_changes(params).items():
            cfg = self.configs[j].with_changes(**ch)
            self.backend.configure(j, cfg)
            self.configs[j] = cfg
            self.get_logger().info(f"{description.JOINTS[j]}: applied {', '.join(f'{k}={v!r}' for k, v in ch.items())}")

    # --- backend -----------------------------------------------------------------------------------
    def _make_backend(self):
        if self.backend_name == "sim":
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

    def _on_dynamics(self, msg: Float64MultiArray) -> None:
        try:
            tick, M_k, G_k, _q = bus.unpack_dynamics(msg.data)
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

    def _run_tick(self, k, sensor, setpoints, dynamics, feedforward=None) -> None:
        halls, currents = sensor if sensor is not None else (None, None)
        if not self.backend.homed:
            try:
                self.backend.home(self._q0, halls)
            except SdfcError as exc:
                self.get_logger().error(f"homing at tick {k} failed: {exc}", throttle_duration_sec=1.0)
        if feedforward is None:
            duties, states = self.backend.step(k, halls, currents, setpoints, dynamics)
        else:
            duties, states = self.backend.step(k, halls, currents, setpoints, dynamics, feedforward)
        if duties is not None:
            msg = Float64MultiArray(layout=self._duty_layout,
                                    data=bus.pack_duty(k, [s.joint_index for s in states], duties))
            self.pub_duty.publish(msg)
        self.pub_state.publish(Float64MultiArray(layout=self._state_layout, data=bus.pack_driver_state(k, states)))
        self.ticks_done += 1
        self.last_tick = k
        if self._faulted or any(s.status & _FAULT_BIT for s in states):
            self._track_faults(k, states)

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
        arr.header.stamp = self.get_clock().now().to_msg()
        ff_missing_now = self.gate.feedforward_missing - self._ff_missing_reported
        self._ff_missing_reported = self.gate.feedforward_missing
        for name in self.joint_names:
            j = description.JOINTS.index(name)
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
            st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
            arr.status.append(st)
        self.pub_diag.publish(arr)


def _node_name(argv) -> str:
    """sdfc_driver_<joint> from '-p joint:=J2' on the command line (remap __node to override)."""
    joint, joints = None, False
    for a in argv:
        if a.startswith("joint:="):
            joint = a.split(":=", 1)[1].strip().lower()
        elif a.startswith("joints:="):
            joints = True
    if joints:
        return "sdfc_driver_bus"
    return f"sdfc_driver_{joint}" if joint else "sdfc_driver"


def main(args=None) -> int:
    argv = sys.argv if args is None else args
    rclpy.init(args=argv)
    node = None
    rc = 0
    try:
        node = DriverNode(node_name=_node_name(argv))
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, TransportError, DescriptionError, ParameterException) as exc:
        print(f"driver_node: {exc}", file=sys.stderr)   # e.g. a bad value or type of a parameter
        rc = 1
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return rc


if __name__ == "__main__":
    sys.exit(main())
