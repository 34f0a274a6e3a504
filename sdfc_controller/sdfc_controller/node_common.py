"""Small helpers the controller's nodes share: one main(), parameter descriptors, bus messages.

Only translation between ROS and the ROS-free core (sdfc.*) lives here.
"""
from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
import rclpy.executors
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from sdfc import bus
from sdfc.errors import SdfcError
from sdfc.process_guard import (bounded_teardown, die_with_supervisor, exit_after_shutdown, shutting_down,
                                 sigint_without_keyboard_interrupt)

NS_PER_TICK = 1_000_000  # one bus tick = 1 ms


# --- the uniform main() -----------------------------------------------------------------------------
def run_node(make_node: Callable[[], "rclpy.node.Node"], args=None) -> int:
    """rclpy.init, build the node, spin until Ctrl-C / SIGTERM, shut down cleanly.

    Returns 0 on a normal or signalled exit, 1 when the node cannot start (bad parameter or
    description file; the reason is printed)."""
    return run_nodes([make_node], args)


def run_nodes(makers: Sequence[Callable[[], "rclpy.node.Node"]], args=None, label: str = "") -> int:
    """:func:`run_node` for several nodes in one process (node_container): built in order, spun by
    one SingleThreadedExecutor, destroyed in reverse order. A node that cannot start stops the
    process with exit code 1 (``label`` and its reason printed) after the ones built are destroyed."""
    die_with_supervisor()   # no orphan when whoever started us dies
    sigint_without_keyboard_interrupt()   # Ctrl-C: the context's shutdown, no exception mid-bytecode
    rclpy.init(args=args)
    nodes = []
    code = 0
    exit_after_shutdown(rclpy.ok, lambda: code)   # gone within 6 s of a SIGINT/SIGTERM whatever hangs
    try:
        executor = rclpy.executors.SingleThreadedExecutor()
        for make in makers:
            nodes.append(make())
            executor.add_node(nodes[-1])
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not shutting_down(rclpy.ok):
            raise
        # SIGINT shut the context down while the executor was taking a message: rclpy raises from
        # the take ("Unable to convert call argument"); that is the signalled exit, not a failure
    except (SdfcError, ParameterException, ValueError) as exc:
        print(f"{label}error: {exc}", file=sys.stderr)
        code = 1
    finally:
        with bounded_teardown(code):   # (a hung middleware teardown: leave, do not wait for SIGKILL)
            for node in reversed(nodes):
                node.destroy_node()
            rclpy.try_shutdown()
    return code


# --- parameter descriptors ---------------------------------------------------------------------------
def double_param(description: str, lo: float | None = None, hi: float | None = None,
                 read_only: bool = False) -> ParameterDescriptor:
    d = ParameterDescriptor(type=ParameterType.PARAMETER_DOUBLE, description=description, read_only=read_only)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def int_param(description: str, lo: int | None = None, hi: int | None = None,
              read_only: bool = False) -> ParameterDescriptor:
    d = ParameterDescriptor(type=ParameterType.PARAMETER_INTEGER, description=description, read_only=read_only)
    if lo is not None:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


def param(kind: int, description: str, read_only: bool = False, constraints: str = "") -> ParameterDescriptor:
    return ParameterDescriptor(type=kind, description=description, read_only=read_only,
                               additional_constraints=constraints)


# --- bus messages -------------------------------------------------------------------------------------
def bus_array(kind: str, data: Sequence[float], n_records: int = bus.N_JOINTS) -> Float64MultiArray:
    """A Float64MultiArray with sdfc.bus's labelled layout (data_offset 1: the tick)."""
    dims = [MultiArrayDimension(label=label, size=size, stride=stride)
            for label, size, stride in bus.layout_dims(kind, n_records)]
    return Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=1), data=list(data))


def stamp_of_tick(tick: int) -> Time:
    """Header stamp of bus tick ``tick`` (tick * 1 ms)."""
    ns = int(tick) * NS_PER_TICK
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def tick_of_stamp(stamp: Time) -> int | None:
    """The bus tick a stamp names, or None when it is not on the 1 ms grid."""
    ns = stamp_ns(stamp)
    if ns < 0 or ns % NS_PER_TICK:
        return None
    return ns // NS_PER_TICK
