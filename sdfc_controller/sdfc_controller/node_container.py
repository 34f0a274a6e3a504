"""node_container: several of the project's nodes in one process (composition, as rclcpp's
component_container does for C++ nodes).

Each node keeps its own name, parameters, services, topics and /diagnostics; they share one
process, one rclpy context (one DDS participant) and one executor thread. What it saves is what
every Python node pays at start-up (the interpreter, numpy, rclpy and the message packages:
0.5-0.6 s of CPU each, measured; on 2 cores seven per-joint driver processes spend ~4 s of CPU
before the first tick). A driver node's 1 kHz tick thread runs its compiled loop without the GIL,
so seven of them in one process do not wait for each other.

    ros2 run sdfc_controller node_container --ros-args --params-file driver.yaml -p use_sim_time:=true -- \\
        --node driver -r __node:=sdfc_driver_j1 -p joint:=J1 \\
        --node driver -r __node:=sdfc_driver_j2 -p joint:=J2

Everything before the first ``--node`` is the process's (global) ROS arguments, applied to every
node; after each ``--node KIND`` come that node's own ROS arguments (``-p``, ``-r``,
``--params-file``). KIND is one of :data:`KINDS`. Exit codes as the single nodes' mains: 0 on a
normal or signalled exit, 1 when a node cannot start (its kind and the reason are printed), 2 for
a malformed command line.
"""
from __future__ import annotations

import importlib
import sys

KINDS = {
    "driver": ("sdfc_driver.driver_node", "DriverNode"),
    "joint_state": ("sdfc_controller.joint_state_node", "JointStateNode"),
    "kinematics": ("sdfc_controller.kinematics_node", "KinematicsNode"),
    "trajectory": ("sdfc_controller.trajectory_node", "TrajectoryNode"),
    "robot_state": ("sdfc_controller.robot_state_node", "RobotStateNode"),
    "model_feedforward": ("sdfc_controller.model_feedforward_node", "ModelFeedforwardNode"),
}
"""The node kinds a container can hold: kind -> (module, class)."""


class UsageError(ValueError):
    pass


def split_argv(argv: list[str]) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """``(global ROS args, [(kind, node ROS args), ...])`` from ``argv`` without the program name."""
    if "--node" not in argv:
        raise UsageError("no --node KIND given (kinds: " + ", ".join(KINDS) + ")")
    first = argv.index("--node")
    glob = [a for a in argv[:first] if a != "--"]
    nodes: list[tuple[str, list[str]]] = []
    rest = argv[first:]
    while rest:
        if len(rest) < 2 or rest[1].startswith("-"):
            raise UsageError("--node needs a kind (kinds: " + ", ".join(KINDS) + ")")
        kind = rest[1]
        if kind not in KINDS:
            raise UsageError(f"--node {kind}: not a node kind (kinds: {', '.join(KINDS)})")
        rest = rest[2:]
        end = rest.index("--node") if "--node" in rest else len(rest)
        args = [a for a in rest[:end] if a not in ("--ros-args", "--")]
        nodes.append((kind, args))
        rest = rest[end:]
    return glob, nodes


def _maker(kind: str, args: list[str]):
    module, cls = KINDS[kind]

    def make():
        try:
            return getattr(importlib.import_module(module), cls)(cli_args=["--ros-args", *args])
        except Exception:
            print(f"node_container: --node {kind} {' '.join(args)} did not start:", file=sys.stderr)
            raise
    return make


def main(args=None) -> int:
    argv = list(sys.argv if args is None else args)
    try:
        glob, nodes = split_argv(argv[1:])
    except UsageError as exc:
        print(f"node_container: {exc}", file=sys.stderr)
        return 2
    from sdfc_controller.node_common import run_nodes

    return run_nodes([_maker(kind, a) for kind, a in nodes], [argv[0], *glob], label="node_container: ")


if __name__ == "__main__":
    sys.exit(main())
