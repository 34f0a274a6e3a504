"""The typed bus messages (interfaces/sdfc_msgs) <-> the bus arrays of :mod:`sdfc.bus`.

On DDS, driver state, M_k/G_k and ground truth travel as ``sdfc_msgs/msg/DriverState``,
``Dynamics`` and ``GroundTruth``: typed fields with units and a ``std_msgs/Header``, what a ROS
engineer reads with ``ros2 topic echo``. Inside the project (RunLog, metrics, the firmware's
inputs) the same data are the flat per-tick arrays of :mod:`sdfc.bus`, starting with the tick.
This module converts between the two, both ways, without importing rclpy: a message is any
object with the fields' attribute names (an rclpy message, a rosbags type-store message), and
the other way it returns the field values for the caller's message class.

Older bags hold these topics as ``std_msgs/msg/Float64MultiArray`` in the bus layout;
:mod:`sdfc.bags` reads both.
"""
from __future__ import annotations

from typing import Sequence

from sdfc import bus
from sdfc.description import JOINTS as JOINT_NAMES
from sdfc.errors import FrameError

T_DRIVER_STATE = "sdfc_msgs/msg/DriverState"
T_DYNAMICS = "sdfc_msgs/msg/Dynamics"
T_GROUND_TRUTH = "sdfc_msgs/msg/GroundTruth"
T_PLAN_ACK = "sdfc_msgs/msg/PlanAck"

# bus array kind -> message type, and the message's per-joint array fields in the array's order
TYPE_OF_KIND = {"driver_state": T_DRIVER_STATE, "dynamics": T_DYNAMICS, "ground_truth": T_GROUND_TRUTH}
KIND_OF_TYPE = {t: k for k, t in TYPE_OF_KIND.items()}
TYPE_OF_TOPIC = {bus.TOPIC_DRIVER_STATE: T_DRIVER_STATE, bus.TOPIC_DYNAMICS: T_DYNAMICS,
                 bus.TOPIC_GROUND_TRUTH: T_GROUND_TRUTH}
DRIVER_STATE_MSG_FIELDS = ("joint_index", "q_hall", "qd_filtered", "i_servo", "i_sdfc", "i_total",
                           "i_measured", "duty", "status")   # = bus.DRIVER_STATE_FIELDS, in order
GROUND_TRUTH_MSG_FIELDS = ("q", "qd", "i_motor", "tau_motor")  # = bus.TRUTH_FIELDS, in order
DYNAMICS_MSG_FIELDS = ("m_k", "g_k", "q")                      # = [M_k x 7, G_k x 7, q x 7]
_INTEGER_FIELDS = frozenset({"joint_index", "status", "m_k", "g_k"})

assert len(DRIVER_STATE_MSG_FIELDS) == len(bus.DRIVER_STATE_FIELDS)
assert len(GROUND_TRUTH_MSG_FIELDS) == len(bus.TRUTH_FIELDS)


def _record_fields(kind: str) -> tuple[str, ...]:
    return {"driver_state": DRIVER_STATE_MSG_FIELDS, "ground_truth": GROUND_TRUTH_MSG_FIELDS}[kind]


def fields_of_array(kind: str, data: Sequence[float]) -> dict:
    """The message fields (all but ``header``) of bus array ``data`` of ``kind``: ``tick``,
    ``name`` and one list per field. Integer fields (joint index, status, M_k, G_k) as ints."""
    if kind == "dynamics":
        tick, M_k, G_k, q = bus.unpack_dynamics(data)
        return {"tick": tick, "name": list(JOINT_NAMES), "m_k": M_k, "g_k": G_k, "q": [float(v) for v in q]}
    fields = _record_fields(kind)
    width = len(fields)
    if len(data) < 1 or (len(data) - 1) % width:
        raise FrameError(f"{kind}: length {len(data)} is not 1 + n*{width}")
    tick = data[0]
    if tick != int(tick) or tick < 0:
        raise FrameError(f"{kind}: tick {tick!r} is not a non-negative integer")
    n = (len(data) - 1) // width
    out: dict = {"tick": int(tick)}
    for c, f in enumerate(fields):
        col = [data[1 + r * width + c] for r in range(n)]
        out[f] = [int(v) for v in col] if f in _INTEGER_FIELDS else [float(v) for v in col]
    if kind == "driver_state":
        bad = [j for j in out["joint_index"] if not 0 <= j < bus.N_JOINTS]
        if bad:
            raise FrameError(f"driver_state: joint index {bad[0]} out of range")
        out["name"] = [JOINT_NAMES[j] for j in out["joint_index"]]
    else:
        out["name"] = list(JOINT_NAMES[:n])
    return out


def array_of_msg(kind: str, msg) -> list[float]:
    """The bus array ``[tick, ...]`` of a typed message of ``kind`` (FrameError when its arrays
    are not parallel, its tick is negative or a dynamics message has not 7 joints)."""
    tick = int(msg.tick)
    if tick < 0:
        raise FrameError(f"{kind}: tick {tick} is negative")
    fields = DYNAMICS_MSG_FIELDS if kind == "dynamics" else _record_fields(kind)
    cols = [getattr(msg, f) for f in fields]
    n = len(cols[0])
    lengths = {f: len(c) for f, c in zip(fields, cols)}
    names = len(msg.name)
    if any(v != n for v in lengths.values()) or names not in (0, n):
        raise FrameError(f"{kind}: arrays of different lengths ({', '.join(f'{f} {v}' for f, v in lengths.items())}, "
                         f"name {names})")
    if kind == "dynamics":
        if n != bus.N_JOINTS:
            raise FrameError(f"dynamics: {n} joints, expected {bus.N_JOINTS}")
        return [float(tick)] + [float(v) for c in cols for v in c]
    out = [float(tick)]
    for r in range(n):
        out += (float(c[r]) for c in cols)
    return out



def stamp_of_tick(tick: int) -> tuple[int, int]:
    """(sec, nanosec) of a tick's simulated time (tick * 1 ms), the typed messages' header stamp."""
    return divmod(int(tick) * 1_000_000, 1_000_000_000)


def msg_of_array(kind: str, data: Sequence[float], msg_cls):
    """An instance of ``msg_cls`` (the rclpy class of ``TYPE_OF_KIND[kind]``) holding bus array
    ``data``, its header stamped with the tick's simulated time."""
    msg = msg_cls(**fields_of_array(kind, data))
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_tick(msg.tick)
    return msg
