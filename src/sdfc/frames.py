"""Link-to-link transforms of a URDF chain, as robot_state_publisher puts them on /tf, /tf_static.

For every joint of a :class:`sdfc.urdf.Chain` this gives the transform of its child link's frame
relative to its parent link's frame (``frame_id`` = parent link, ``child_frame_id`` = child link,
as in geometry_msgs/TransformStamped):

* ``translation`` [m]: the child frame's origin in the parent frame, i.e. the joint's
  ``<origin xyz>`` (a revolute joint turns about an axis through that origin, so its angle never
  changes the translation);
* ``rotation``: the unit quaternion ``(x, y, z, w)`` that turns parent-frame axes into the child
  frame's: ``q_origin (x) q(axis, angle)``, with ``q_origin`` from the joint's ``<origin rpy>``
  [rad] (R = Rz(yaw) Ry(pitch) Rx(roll)) and ``q(axis, angle)`` the rotation by the joint angle
  [rad] about its unit ``<axis>`` given in the joint (= child link) frame. ``w >= 0``.

This is :meth:`Chain.link_frames`'s ``T_parent * T_origin * Rot(axis, q)`` one link at a time:
composing the transforms from the root link outwards gives every link's world transform (the
root link's frame is the world frame). Fixed joints give the same transform at every pose
(/tf_static, published once); revolute and continuous joints change with their angle (/tf).

ROS-free (numpy only for :meth:`LinkTransform.matrix`); the per-message path is plain floats.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from sdfc.errors import ModelError
from sdfc.urdf import Chain

Quaternion = tuple[float, float, float, float]  # (x, y, z, w)


@dataclass(frozen=True)
class LinkTransform:
    """The ``child`` link's frame relative to the ``parent`` link's frame across ``joint``:
    ``translation`` [m] in the parent frame, ``rotation`` unit quaternion (x, y, z, w)."""

    joint: str
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: Quaternion

    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform (child frame in the parent frame)."""
        t = np.eye(4)
        t[:3, :3] = quaternion_matrix(self.rotation)
        t[:3, 3] = self.translation
        return t


@dataclass(frozen=True)
class LinkTransforms:
    """A pose's transforms split as robot_state_publisher splits them: ``static`` for the fixed
    joints (/tf_static), ``moving`` for the revolute/continuous ones (/tf), each in chain order."""

    static: tuple[LinkTransform, ...]
    moving: tuple[LinkTransform, ...]


class ChainFrames:
    """The chain's joints prepared for repeated use: origin quaternions are computed once, so
    :meth:`moving` costs one quaternion product per joint."""

    def __init__(self, chain: Chain):
        self.chain = chain
        self._origin = {j.name: (j, tuple(float(v) for v in j.xyz), rpy_quaternion(j.rpy)) for j in chain.joints}
        self.static: tuple[LinkTransform, ...] = tuple(
            LinkTransform(j.name, j.parent, j.child, xyz, q) for j, xyz, q in self._origin.values() if not j.movable)
        self.moving_joint_names: tuple[str, ...] = chain.joint_names

    def _movable(self, joint: str):
        entry = self._origin.get(joint)
        if entry is None or not entry[0].movable:
            raise ModelError(f"{self.chain.source}: {joint!r} is not a movable joint of the chain "
                             f"(movable: {', '.join(self.moving_joint_names)})")
        return entry

    def moving_one(self, joint: str, angle_rad: float) -> LinkTransform:
        """The transform across movable ``joint`` at ``angle_rad`` [rad]."""
        j, xyz, q_origin = self._movable(joint)
        angle = float(angle_rad)
        if not math.isfinite(angle):
            raise ModelError(f"joint {joint}: angle must be finite, got {angle_rad!r}")
        return LinkTransform(j.name, j.parent, j.child, xyz, quaternion_multiply(q_origin, axis_angle_quaternion(j.axis, angle)))

    def moving(self, positions: Mapping[str, float] | Sequence[float]) -> tuple[LinkTransform, ...]:
        """Transforms across the movable joints at ``positions`` [rad]: a mapping joint name ->
        angle (only the joints it names, in chain order; a partial state), or a full pose in
        chain order (``chain.joint_names``). Unknown names or non-finite angles: ModelError."""
        if isinstance(positions, Mapping):
            for name in positions:
                self._movable(name)
            return tuple(self.moving_one(n, positions[n]) for n in self.moving_joint_names if n in positions)
        q = list(positions)
        if len(q) != len(self.moving_joint_names):
            raise ModelError(f"pose: need {len(self.moving_joint_names)} joint angles [rad] "
                             f"({', '.join(self.moving_joint_names)}), got {len(q)}")
        return tuple(self.moving_one(n, v) for n, v in zip(self.moving_joint_names, q))

    def at(self, positions: Mapping[str, float] | Sequence[float]) -> LinkTransforms:
        return LinkTransforms(static=self.static, moving=self.moving(positions))


def link_transforms(chain: Chain, positions: Mapping[str, float] | Sequence[float]) -> LinkTransforms:
    """Every child link's transform relative to its parent link at ``positions`` [rad] (a full
    pose in chain order, or a mapping joint name -> angle), split into fixed joints (``static``)
    and movable joints (``moving``). See the module docstring for units and frames."""
    return ChainFrames(chain).at(positions)


def world_transforms(chain: Chain, transforms: Sequence[LinkTransform]) -> dict[str, np.ndarray]:
    """Compose link-to-link transforms from the root link outwards: link name -> 4x4 world
    transform (the root link's frame is the world). Links whose path from the root misses a
    transform are left out (as a tf listener could not resolve them)."""
    by_child = {t.child: t for t in transforms}
    out = {chain.links[0].name: np.eye(4)}
    for j in chain.joints:
        t = by_child.get(j.child)
        if t is None or j.parent not in out:
            break
        out[j.child] = out[j.parent] @ t.matrix()
    return out


# --- quaternions (x, y, z, w) ------------------------------------------------------------------

def rpy_quaternion(rpy: Sequence[float]) -> Quaternion:
    """URDF roll-pitch-yaw [rad] (R = Rz(yaw) Ry(pitch) Rx(roll)) as a unit quaternion, w >= 0."""
    r, p, y = (0.5 * float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return _canonical((sr * cp * cy - cr * sp * sy,
                       cr * sp * cy + sr * cp * sy,
                       cr * cp * sy - sr * sp * cy,
                       cr * cp * cy + sr * sp * sy))


def axis_angle_quaternion(axis: Sequence[float], angle_rad: float) -> Quaternion:
    """Rotation by ``angle_rad`` [rad] about the unit ``axis``."""
    h = 0.5 * angle_rad
    s = math.sin(h)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(h))


def quaternion_multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """Hamilton product a (x) b (first b, then a: R(a) @ R(b)), normalised, w >= 0."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return _canonical((aw * bx + ax * bw + ay * bz - az * by,
                       aw * by - ax * bz + ay * bw + az * bx,
                       aw * bz + ax * by - ay * bx + az * bw,
                       aw * bw - ax * bx - ay * by - az * bz))


def quaternion_matrix(q: Quaternion) -> np.ndarray:
    """3x3 rotation matrix of the unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _canonical(q: Quaternion) -> Quaternion:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[3] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


__all__ = ["LinkTransform", "LinkTransforms", "ChainFrames", "link_transforms", "world_transforms",
           "rpy_quaternion", "axis_angle_quaternion", "quaternion_multiply", "quaternion_matrix"]
