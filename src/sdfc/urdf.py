"""URDF -> serial kinematic chain (:class:`Chain`), with a pure-numpy forward kinematics.

Reads any URDF whose links form one unbranched chain from a root link: revolute, continuous
and fixed joints (origin xyz [m] + rpy [rad], axis, limits), and each link's inertial (mass
[kg], centre-of-mass origin [m], inertia [kg*m^2]). Visual and collision elements are ignored.
Every problem raises :class:`sdfc.errors.DescriptionError` naming the file and the field, e.g.
``joint[J3].axis`` or ``link[link2].inertial.mass``.

Frames follow the URDF convention: joint k's frame is its child link's frame; at angle q it is
``T_parent * T_origin * Rot(axis, q)``. The root link's frame is the world frame.
"""
from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np

from sdfc.errors import DescriptionError, ModelError

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "fixed")
MOVABLE_JOINT_TYPES = ("revolute", "continuous")
_UNSUPPORTED_JOINT_TYPES = ("prismatic", "floating", "planar")


@dataclass(frozen=True)
class Inertial:
    """A link's inertial: mass [kg]; ``com`` [m] and ``rpy`` [rad] of the inertia frame in the
    link frame; ``inertia`` [kg*m^2] about the centre of mass, in that frame (3x3 tuple)."""

    mass: float
    com: tuple[float, float, float]
    rpy: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]

    def inertia_in_link_frame(self) -> np.ndarray:
        """Inertia about the centre of mass [kg*m^2], in the link frame's axes."""
        r = rpy_matrix(self.rpy)
        return r @ np.array(self.inertia) @ r.T


@dataclass(frozen=True)
class Link:
    """A link; ``inertial`` is None for a link without one (massless, as URDF allows)."""

    name: str
    inertial: Inertial | None


@dataclass(frozen=True)
class Joint:
    """A joint: origin of its frame in the parent link frame (``xyz`` [m], ``rpy`` [rad]), unit
    ``axis`` in its own frame, limits ``lower``/``upper`` [rad] (None: unlimited),
    ``velocity`` [rad/s] and ``effort`` [N*m] (None: not given)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None
    velocity: float | None
    effort: float | None

    @property
    def movable(self) -> bool:
        return self.type in MOVABLE_JOINT_TYPES

    def origin_matrix(self) -> np.ndarray:
        """4x4 transform of the joint frame (at q = 0) in the parent link frame."""
        t = np.eye(4)
        t[:3, :3] = rpy_matrix(self.rpy)
        t[:3, 3] = self.xyz
        return t


@dataclass(frozen=True)
class Chain:
    """An unbranched chain: ``links[0]`` is the root; ``joints[i]`` joins ``links[i]`` to
    ``links[i + 1]``. ``source`` names the file it came from (for messages)."""

    source: str
    robot_name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...] = field(default=())

    @cached_property
    def movable_joints(self) -> tuple[Joint, ...]:
        """The revolute/continuous joints in chain order (the entries of a pose q)."""
        return tuple(j for j in self.joints if j.movable)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.movable_joints)

    @property
    def dof(self) -> int:
        return len(self.movable_joints)

    def link(self, name: str) -> Link:
        for ln in self.links:
            if ln.name == name:
                return ln
        raise DescriptionError(self.source, f"link[{name}]", "no such link in the chain")

    def _check_pose(self, q: Sequence[float]) -> np.ndarray:
        qa = np.asarray(q, dtype=float).reshape(-1)
        if qa.shape[0] != self.dof:
            raise ModelError(f"pose: need {self.dof} joint angles [rad] for {self.source}, got {qa.shape[0]}")
        return qa

    def link_frames(self, q: Sequence[float]) -> list[np.ndarray]:
        """4x4 world transforms of every link frame (``links`` order) at pose q [rad]."""
        qa = self._check_pose(q)
        t = np.eye(4)
        frames = [t.copy()]
        i = 0
        for j in self.joints:
            t = t @ j.origin_matrix()
            if j.movable:
                r = np.eye(4)
                r[:3, :3] = axis_angle_matrix(j.axis, qa[i])
                t = t @ r
                i += 1
            frames.append(t.copy())
        return frames

    def joint_frames(self, q: Sequence[float]) -> list[np.ndarray]:
        """4x4 world transforms of each movable joint's frame at pose q [rad].

        Joint k's frame (= its child link's frame) includes its own rotation q_k; its origin is
        the joint's anchor and ``T[:3, :3] @ axis`` its axis in the world (like Pinocchio's
        ``oMi`` and MuJoCo's body frames).
        """
        frames = self.link_frames(q)
        return [frames[i + 1] for i, j in enumerate(self.joints) if j.movable]


# --- rotations --------------------------------------------------------------------------

def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] -> rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def axis_angle_matrix(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    v = 1.0 - c
    return np.array([[c + x * x * v, x * y * v - z * s, x * z * v + y * s],
                     [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
                     [z * x * v - y * s, z * y * v + x * s, c + z * z * v]])


# --- parsing ----------------------------------------------------------------------------

def load_chain(path) -> Chain:
    """Parse the URDF at ``path`` into a :class:`Chain`."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise DescriptionError(path, None, "file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise DescriptionError(path, None, f"malformed XML: {exc}") from exc
    return chain_from_element(root, str(path))


def chain_from_string(text: str, source: str = "<string>") -> Chain:
    """Parse URDF text (e.g. a /robot_description message) into a :class:`Chain`."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise DescriptionError(source, None, f"malformed XML: {exc}") from exc
    return chain_from_element(root, source)


def chain_from_element(root: ET.Element, source: str) -> Chain:
    if root.tag != "robot":
        raise DescriptionError(source, "robot", f"root element must be <robot>, got <{root.tag}>")
    links: dict[str, Link] = {}
    for el in root.findall("link"):
        name = _name(el, source, "link")
        if name in links:
            raise DescriptionError(source, f"link[{name}]", "duplicate link name")
        links[name] = Link(name, _inertial(el, source, f"link[{name}]"))
    if not links:
        raise DescriptionError(source, "link", "the robot has no links")
    joints: dict[str, Joint] = {}
    by_parent: dict[str, Joint] = {}
    by_child: dict[str, Joint] = {}
    for el in root.findall("joint"):
        j = _joint(el, source, links)
        if j.name in joints:
            raise DescriptionError(source, f"joint[{j.name}]", "duplicate joint name")
        if j.parent in by_parent:
            raise DescriptionError(source, f"joint[{j.name}].parent",
                                   f"link {j.parent!r} already has child joint {by_parent[j.parent].name!r}: "
                                   "a branch, not a serial chain")
        if j.child in by_child:
            raise DescriptionError(source, f"joint[{j.name}].child",
                                   f"link {j.child!r} is already the child of joint {by_child[j.child].name!r}")
        joints[j.name] = j
        by_parent[j.parent] = j
        by_child[j.child] = j
    roots = [n for n in links if n not in by_child]
    if len(roots) != 1:
        raise DescriptionError(source, "link", f"a serial chain has exactly one root link, found {roots}")
    order_links = [links[roots[0]]]
    order_joints: list[Joint] = []
    while order_links[-1].name in by_parent:
        j = by_parent[order_links[-1].name]
        order_joints.append(j)
        order_links.append(links[j.child])
    if len(order_links) != len(links):
        loose = sorted(set(links) - {ln.name for ln in order_links})
        raise DescriptionError(source, "joint", f"links {loose} are not on the chain from {roots[0]!r} (a loop?)")
    return Chain(source=source, robot_name=root.get("name", ""), links=tuple(order_links),
                 joints=tuple(order_joints))


def _name(el: ET.Element, source: str, kind: str) -> str:
    name = el.get("name")
    if not name:
        raise DescriptionError(source, kind, "element without a name attribute")
    return name


def _floats(text: str | None, n: int, source: str, fld: str, default=None) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise DescriptionError(source, fld, "missing")
        return default
    parts = text.split()
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise DescriptionError(source, fld, f"must be {n} numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise DescriptionError(source, fld, f"must be {n} finite numbers, got {text!r}")
    return vals


def _float_attr(el: ET.Element | None, attr: str, source: str, fld: str, default=None) -> float | None:
    text = None if el is None else el.get(attr)
    if text is None:
        if default == "required":
            raise DescriptionError(source, fld, "missing")
        return default
    return _floats(text, 1, source, fld)[0]


def _origin(el: ET.Element, source: str, fld: str):
    o = el.find("origin")
    if o is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return (_floats(o.get("xyz"), 3, source, fld + ".origin.xyz", (0.0, 0.0, 0.0)),
            _floats(o.get("rpy"), 3, source, fld + ".origin.rpy", (0.0, 0.0, 0.0)))


def _inertial(el: ET.Element, source: str, fld: str) -> Inertial | None:
    ine = el.find("inertial")
    if ine is None:
        return None
    fld += ".inertial"
    mass_el = ine.find("mass")
    if mass_el is None:
        raise DescriptionError(source, fld + ".mass", "missing")
    mass = _float_attr(mass_el, "value", source, fld + ".mass.value", "required")
    if mass < 0:
        raise DescriptionError(source, fld + ".mass.value", f"must be >= 0, got {mass}")
    com, rpy = _origin(ine, source, fld)
    i_el = ine.find("inertia")
    if i_el is None:
        raise DescriptionError(source, fld + ".inertia", "missing")
    c = {k: _float_attr(i_el, k, source, f"{fld}.inertia.{k}", "required")
         for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    inertia = ((c["ixx"], c["ixy"], c["ixz"]), (c["ixy"], c["iyy"], c["iyz"]), (c["ixz"], c["iyz"], c["izz"]))
    return Inertial(mass=mass, com=com, rpy=rpy, inertia=inertia)


def _joint(el: ET.Element, source: str, links: dict[str, Link]) -> Joint:
    name = _name(el, source, "joint")
    fld = f"joint[{name}]"
    jtype = el.get("type")
    if jtype is None:
        raise DescriptionError(source, fld + ".type", "missing")
    if jtype not in SUPPORTED_JOINT_TYPES:
        why = "not supported (serial revolute chains only)" if jtype in _UNSUPPORTED_JOINT_TYPES else "unknown type"
        raise DescriptionError(source, fld + ".type", f"{jtype!r}: {why}; supported: {SUPPORTED_JOINT_TYPES}")
    ends = {}
    for end in ("parent", "child"):
        e = el.find(end)
        link = None if e is None else e.get("link")
        if not link:
            raise DescriptionError(source, f"{fld}.{end}", "missing <%s link=...>" % end)
        if link not in links:
            raise DescriptionError(source, f"{fld}.{end}", f"link {link!r} is not defined")
        ends[end] = link
    xyz, rpy = _origin(el, source, fld)
    axis = (1.0, 0.0, 0.0)
    if jtype != "fixed":
        a_el = el.find("axis")
        axis = _floats(None if a_el is None else a_el.get("xyz"), 3, source, fld + ".axis.xyz", (1.0, 0.0, 0.0))
        norm = math.sqrt(sum(a * a for a in axis))
        if norm < 1e-9:
            raise DescriptionError(source, fld + ".axis.xyz", "must not be the zero vector")
        axis = tuple(a / norm for a in axis)
    lower = upper = velocity = effort = None
    lim = el.find("limit")
    if jtype == "revolute" and lim is None:
        raise DescriptionError(source, fld + ".limit", "missing (a revolute joint needs lower/upper)")
    if lim is not None and jtype != "fixed":
        velocity = _float_attr(lim, "velocity", source, fld + ".limit.velocity")
        effort = _float_attr(lim, "effort", source, fld + ".limit.effort")
        if jtype == "revolute":
            lower = _float_attr(lim, "lower", source, fld + ".limit.lower", 0.0)
            upper = _float_attr(lim, "upper", source, fld + ".limit.upper", 0.0)
            if not lower <= upper:
                raise DescriptionError(source, fld + ".limit", f"lower {lower} > upper {upper}")
    return Joint(name=name, type=jtype, parent=ends["parent"], child=ends["child"], xyz=xyz, rpy=rpy,
                 axis=axis, lower=lower, upper=upper, velocity=velocity, effort=effort)
