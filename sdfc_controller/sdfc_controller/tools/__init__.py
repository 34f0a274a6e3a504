"""Tools of the robot controller package: bag recorder and player nodes (thin wrappers of sdfc.bags).

Helpers shared by the tool nodes live here.
"""
from __future__ import annotations

import importlib
import math
import signal
import threading

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

from sdfc.errors import ConfigError


def message_class(msgtype: str):
    """'pkg/msg/Name' -> the rclpy message class."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def check_number(name: str, value, lo: float, hi: float) -> str | None:
    """Why ``value`` is not a number in [lo, hi] (None if it is). Integers count: users type
    ``-p rate:=2`` as well as ``rate:=2.0``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"{name} must be a finite number, got {value!r}"
    if not lo <= value <= hi:
        return f"{name} {value} outside [{lo}, {hi}]"
    return None


def number_param(description: str, lo: float, hi: float, read_only: bool = False) -> ParameterDescriptor:
    """Descriptor of a numeric parameter that accepts int or double values (range in the descriptor)."""
    return ParameterDescriptor(
        description=description, read_only=read_only, dynamic_typing=True,
        floating_point_range=[FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)])


def declare_parameters(node, schema) -> None:
    """Declare a node's ``PARAMETERS`` schema ``(name, default, descriptor)``; numeric ones
    (:func:`number_param`) are range-checked here too (ROS checks ranges of double values only)."""
    for name, default, descriptor in schema:
        node.declare_parameter(name, default, descriptor)
        if descriptor.dynamic_typing and descriptor.floating_point_range:
            r = descriptor.floating_point_range[0]
            problem = check_number(name, node.get_parameter(name).value, r.from_value, r.to_value)
            if problem:
                raise ConfigError(f"parameter {problem}")


def declare_number(node, name: str, default: float, description: str, lo: float, hi: float,
                   read_only: bool = False) -> float:
    """Declare a numeric parameter that accepts int or double overrides; returns its value.

    The range is stated in the descriptor (for tools) and checked here and in the nodes'
    on-set callbacks (ROS checks ranges of double values only)."""
    declare_parameters(node, [(name, float(default), number_param(description, lo, hi, read_only))])
    return float(node.get_parameter(name).value)


def stop_on_signals() -> threading.Event:
    """SIGINT and SIGTERM set the returned event (call in the main thread, and init rclpy with
    ``signal_handler_options=SignalHandlerOptions.NO``): the node's own loop then ends and closes
    what it has open, instead of rclpy shutting the context down under a running executor
    (``RCLError: failed to initialize wait set: the given context is not valid``)."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop
