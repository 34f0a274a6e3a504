"""Tools of the robot controller package: bag recorder and player nodes (thin wrappers of sdfc.bags).

Helpers shared by the tool nodes live here.
"""
from __future__ import annotations

import importlib
import math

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


def declare_number(node, name: str, default: float, description: str, lo: float, hi: float,
                   read_only: bool = False) -> float:
    """Declare a numeric parameter that accepts int or double overrides; returns its value.

    The range is stated in the descriptor (for tools) and checked here and in the nodes'
    on-set callbacks (ROS checks ranges of double values only)."""
    node.declare_parameter(name, float(default), ParameterDescriptor(
        description=description, read_only=read_only, dynamic_typing=True,
        floating_point_range=[FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]))
    value = node.get_parameter(name).value
    problem = check_number(name, value, lo, hi)
    if problem:
        raise ConfigError(f"parameter {problem}")
    return float(value)
