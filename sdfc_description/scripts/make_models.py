#!/usr/bin/env python3
"""Generate the arm's URDF and MJCF from sdfc_description/config/*.yaml (one source of numbers).

Reads Table 3 and our inertia assumptions (``arm_table3.yaml``), Table 2 (``motors.yaml``:
module masses, velocity and effort limits), Table 8 (``work_ranges.yaml``: joint limits) and
``postures.yaml`` (keyframes), and writes::

    urdf/sdfc_arm.urdf   the arm for Pinocchio, the model (eq. 7, 8) and /robot_description
    mjcf/sdfc_arm.xml    the same arm for MuJoCo (no actuators; armature/damping/friction 0)
    mjcf/scene.xml       includes the arm; floor, light, sky

Usage::

    python sdfc_description/scripts/make_models.py            # write into sdfc_description/
    python sdfc_description/scripts/make_models.py --out DIR  # write into DIR/urdf, DIR/mjcf
    python sdfc_description/scripts/make_models.py --summary  # also print the link inertia table

Each link is a few solid bodies (joint module, aluminium tube, "rest") whose inertia tensors add
up about the link's centre of mass; the rest body's mass and centre are solved for so that the
link keeps Table 3's mass and centre of mass exactly (README.md explains the numbers).
"""
from __future__ import annotations

import argparse
import math
import pathlib
import sys
from dataclasses import dataclass

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
PACKAGE_DIR = HERE.parent
try:
    from sdfc import description
except ImportError:  # run from a checkout without the environment script
    sys.path.insert(0, str(PACKAGE_DIR.parent / "src"))
    from sdfc import description
from sdfc.errors import DescriptionError
from sdfc.model import STANDARD_GRAVITY

JOINTS = description.JOINTS


@dataclass(frozen=True)
class Solid:
    """One solid body of a link, in the link's (joint's) frame: mass [kg], centre [m], inertia
    about its own centre [kg*m^2], and its cylinder shape for the visual geometry."""

    name: str
    mass: float
    pos: np.ndarray
    inertia: np.ndarray
    radius: float
    length: float
    axis: np.ndarray


def _cylinder_inertia(mass: float, r_out: float, r_in: float, length: float, axis) -> np.ndarray:
    """Inertia [kg*m^2] of a (hollow) cylinder about its centre, its axis along unit ``axis``.

    Axial: m (r_o^2 + r_i^2) / 2; transverse: m (3 (r_o^2 + r_i^2) + L^2) / 12.
    """
    a = np.asarray(axis, float)
    r2 = r_out ** 2 + r_in ** 2
    i_axial = mass * r2 / 2.0
    i_trans = mass * (3.0 * r2 + length ** 2) / 12.0
    return i_trans * np.eye(3) + (i_axial - i_trans) * np.outer(a, a)


def link_solids(k: int, arm: description.ArmTable3, motors: dict, source) -> list[Solid]:
    """The solid bodies of link k (1-based), in joint k's frame."""
    joint = JOINTS[k - 1]
    row = arm.rows[joint]
    spec = arm.links[f"link{k}"]
    field = f"inertia_model.links.link{k}"
    solids: list[Solid] = []
    if row.mass_kg == 0.0:
        # Table 3's massless link: the stand-in disc on the joint's axis, at Table 3's CM.
        r = arm.stand_in_diameter_m / 2.0
        pos = np.array([0.0, 0.0, row.cm_m])
        axis = np.array(row.axis, float)
        return [Solid("flange", arm.stand_in_mass_kg, pos,
                      _cylinder_inertia(arm.stand_in_mass_kg, r, 0.0, arm.stand_in_length_m, axis),
                      r, arm.stand_in_length_m, axis)]
    nxt = arm.rows[JOINTS[k]] if k < len(JOINTS) else None
    for mod_joint in spec.modules:
        if nxt is None or mod_joint != nxt.joint:
            raise DescriptionError(source, field + ".modules",
                                   f"link{k} can carry only the next joint's module ({nxt.joint if nxt else 'none'}), got {mod_joint}")
        mtype = motors[mod_joint].motor_type
        if mtype not in arm.module_types:
            raise DescriptionError(source, f"inertia_model.module_types.{mtype}", "missing (needed by " + mod_joint + ")")
        shape = arm.module_types[mtype]
        mass = motors[mod_joint].weight_kg + shape.gear_and_housing_kg
        axis = np.array(nxt.axis, float)
        r = shape.diameter_m / 2.0
        solids.append(Solid(f"module_{mod_joint}", mass, np.array(nxt.origin_m, float),
                            _cylinder_inertia(mass, r, 0.0, shape.length_m, axis), r, shape.length_m, axis))
    if spec.tube_outer_diameter_m is not None:
        if nxt is None:
            raise DescriptionError(source, field + ".tube", "the last link has no next joint to reach")
        end = np.array(nxt.origin_m, float)
        length = float(np.linalg.norm(end))
        axis = end / length
        r_o = spec.tube_outer_diameter_m / 2.0
        r_i = r_o - spec.tube_wall_m
        mass = arm.aluminium_density_kg_m3 * math.pi * (r_o ** 2 - r_i ** 2) * length
        solids.append(Solid("tube", mass, end / 2.0, _cylinder_inertia(mass, r_o, r_i, length, axis),
                            r_o, length, axis))
    # The rest closes Table 3's mass and centre of mass exactly.
    m_known = sum(s.mass for s in solids)
    m_rest = row.mass_kg - m_known
    if m_rest <= 0.0:
        raise DescriptionError(source, field, f"modules and tube weigh {m_known:.3f} kg, more than Table 3's {row.mass_kg} kg")
    cm = np.array([0.0, 0.0, row.cm_m])
    pos = (row.mass_kg * cm - sum(s.mass * s.pos for s in solids)) / m_rest
    z_axis = np.array([0.0, 0.0, 1.0])
    r = spec.rest_diameter_m / 2.0
    solids.append(Solid("rest", m_rest, pos, _cylinder_inertia(m_rest, r, 0.0, spec.rest_length_m, z_axis),
                        r, spec.rest_length_m, z_axis))
    return solids


def composite_inertia(solids: list[Solid]) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass [kg], centre of mass [m] and inertia about it [kg*m^2] (parallel-axis theorem)."""
    mass = sum(s.mass for s in solids)
    com = sum(s.mass * s.pos for s in solids) / mass
    inertia = np.zeros((3, 3))
    for s in solids:
        d = s.pos - com
        inertia += s.inertia + s.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


@dataclass(frozen=True)
class LinkModel:
    name: str
    joint: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    axis_label: str
    mass: float
    com: tuple[float, float, float]
    inertia: np.ndarray
    solids: list[Solid]
    lower: float
    upper: float
    velocity: float
    effort: float
    note: str


def build_links(config_dir: pathlib.Path) -> list[LinkModel]:
    """Everything the writers need, from the YAML files in ``config_dir``."""
    arm_path = config_dir / "arm_table3.yaml"
    arm = description.load_arm_table3(arm_path)
    motors = _motors_with_weight(config_dir / "motors.yaml")
    ranges = description.load_work_ranges(config_dir / "work_ranges.yaml")
    links = []
    for k, joint in enumerate(JOINTS, start=1):
        row = arm.rows[joint]
        solids = link_solids(k, arm, motors, arm_path)
        mass, com, inertia = composite_inertia(solids)
        # 10 significant digits: an assumption does not deserve 17, and the files stay readable.
        inertia = np.array([[float(f"{v:.10g}") for v in r] for r in inertia])
        # Mass and CM are written as Table 3 prints them; the composite reproduces them.
        table_mass = row.mass_kg if row.mass_kg > 0.0 else arm.stand_in_mass_kg
        table_com = np.array([0.0, 0.0, row.cm_m])
        assert abs(mass - table_mass) < 1e-12 and np.allclose(com, table_com, atol=1e-12, rtol=0.0)
        m = motors[joint]
        lo, hi = ranges[joint]
        note = (f"Table 3 {joint}: origin {_mm(row.origin_m)} mm, axis {row.axis_label}, "
                f"M = {row.mass_kg} kg, CM = {row.cm_m * 1000:g} mm along +z")
        if row.mass_kg == 0.0:
            note += f"; massless in Table 3: {table_mass * 1000:g} g flange stand-in (MuJoCo needs mass)"
        links.append(LinkModel(
            name=f"link{k}", joint=joint, origin=row.origin_m, axis=row.axis, axis_label=row.axis_label,
            mass=table_mass, com=tuple(table_com), inertia=inertia, solids=solids, lower=lo, upper=hi,
            velocity=m.max_joint_speed_rad_s, effort=m.rated_torque_nm * m.gear_ratio, note=note))
    return links


@dataclass(frozen=True)
class _Motor:
    motor_type: str
    weight_kg: float
    rated_torque_nm: float
    gear_ratio: float
    max_joint_speed_rad_s: float


def _motors_with_weight(path: pathlib.Path) -> dict[str, _Motor]:
    """Table 2 per joint, with the motor weight [kg] (MotorSpec does not carry it)."""
    specs = description.load_motors(path)
    weights = description.load_motor_weights(path)
    return {j: _Motor(s.motor_type, weights[j], s.rated_torque_nm, s.gear_ratio, s.max_joint_speed_rad_s)
            for j, s in specs.items()}


# --- formatting ---------------------------------------------------------------------------

def _f(x: float) -> str:
    """A float as the files write it: the shortest text that reads back as the same double
    (so URDF, MJCF and the model agree exactly), no '-0'."""
    x = float(x)
    if x == 0.0:
        return "0"
    return repr(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _mm(xs) -> str:
    return "(" + ", ".join(f"{x * 1000:g}" for x in xs) + ")"


def _rpy_z_to(direction) -> tuple[float, float, float]:
    """URDF rpy whose rotation turns +z onto ``direction`` (visual and collision cylinders).

    R = Ry(pitch) Rx(roll) maps z to (cos r sin p, -sin r, cos r cos p).
    """
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return (-math.asin(max(-1.0, min(1.0, d[1]))), math.atan2(d[0], d[2]), 0.0)


# --- URDF ---------------------------------------------------------------------------------

def urdf_text(links: list[LinkModel]) -> str:
    out = ['<?xml version="1.0"?>',
           "<!-- GENERATED by sdfc_description/scripts/make_models.py from config/*.yaml; do not edit.",
           "     Table 3 of the paper: every joint frame is parallel to the world frame at q = 0 (arm",
           "     straight up); joint origins are Table 3's X/Y/Z, link masses and centres of mass are",
           "     Table 3's M and CM (along +z of the joint frame), axes carry Table 3's signs.",
           "     Inertia tensors (about the CM) are our distributed-mass assumptions (README.md).",
           "     Limits: position = Table 8 work ranges (work_ranges.yaml), velocity = Table 2 max joint",
           "     speed, effort = Table 2 rated torque * gear ratio. -->",
           '<robot name="sdfc_arm">',
           '  <material name="module"><color rgba="0.25 0.25 0.28 1"/></material>',
           '  <material name="aluminium"><color rgba="0.78 0.79 0.80 1"/></material>',
           '  <material name="rest"><color rgba="0.55 0.58 0.62 1"/></material>',
           "",
           '  <!-- base: fixed to the world on the floor; it carries J1\'s module. No inertial: it never moves. -->',
           '  <link name="base">',
           '    <visual><origin xyz="0 0 0.053" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.106"/></geometry><material name="aluminium"/></visual>',
           '    <visual><origin xyz="0 0 0.156" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry><material name="module"/></visual>',
           "  </link>"]
    parent = "base"
    for ln in links:
        i = ln.inertia
        out += ["", f"  <!-- {ln.note} -->",
                f'  <joint name="{ln.joint}" type="revolute">',
                f'    <parent link="{parent}"/>',
                f'    <child link="{ln.name}"/>',
                f'    <origin xyz="{_v(ln.origin)}" rpy="0 0 0"/>',
                f'    <axis xyz="{_v(ln.axis)}"/>',
                f'    <limit lower="{_f(ln.lower)}" upper="{_f(ln.upper)}" velocity="{_f(ln.velocity)}" effort="{_f(ln.effort)}"/>',
                "  </joint>",
                f'  <link name="{ln.name}">',
                "    <inertial>",
                f'      <origin xyz="{_v(ln.com)}" rpy="0 0 0"/>',
                f'      <mass value="{_f(ln.mass)}"/>',
                f'      <inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" '
                f'iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/>',
                "    </inertial>"]
        for s in ln.solids:
            rpy = _rpy_z_to(s.axis)
            mat = {"tube": "aluminium", "rest": "rest"}.get(s.name, "module")
            out.append(f'    <visual><origin xyz="{_v(s.pos)}" rpy="{_v(rpy)}"/><geometry>'
                       f'<cylinder radius="{_f(s.radius)}" length="{_f(s.length)}"/></geometry>'
                       f'<material name="{mat}"/></visual>')
        seg = _collision_segment(ln, links)
        if seg is not None:
            (a, b), r = seg
            d = np.asarray(b) - np.asarray(a)
            length = float(np.linalg.norm(d))
            rpy = _rpy_z_to(d)
            out.append(f'    <collision><origin xyz="{_v((np.asarray(a) + np.asarray(b)) / 2)}" rpy="{_v(rpy)}"/>'
                       f'<geometry><cylinder radius="{_f(r)}" length="{_f(length)}"/></geometry></collision>')
        out.append("  </link>")
        parent = ln.name
    out += ["</robot>", ""]
    return "\n".join(out)


def _collision_segment(ln: LinkModel, links: list[LinkModel]):
    """Collision capsule of a link: from its joint's origin to the next joint's [m], and radius."""
    k = links.index(ln)
    if k + 1 >= len(links):
        return None
    end = links[k + 1].origin
    radius = 0.03 if ln.mass > 1.5 else 0.022
    return ((0.0, 0.0, 0.0), end), radius


# --- MJCF ---------------------------------------------------------------------------------

def mjcf_text(links: list[LinkModel], postures: dict[str, list[float]]) -> str:
    out = ['<!-- GENERATED by sdfc_description/scripts/make_models.py from config/*.yaml; do not edit.',
           "     The SDFC paper's 7-axis arm (Table 3), the same numbers as urdf/sdfc_arm.urdf.",
           "     Body frames = joint frames, all parallel to the world at q = 0 (arm straight up).",
           "     No actuators: the plant drives the joints through qfrc_applied. Armature, damping and",
           "     frictionloss are 0 here; the plant sets dof_armature (rotor inertia * gear ratio^2),",
           "     damping and friction at load time from its own parameters. -->",
           '<mujoco model="sdfc_arm">',
           '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
           "  <!-- 1 ms = one driver interrupt (TICK_S). implicitfast: joint damping that the plant adds",
           "       is integrated implicitly, so it stays stable even on link 7's tiny inertia; it skips",
           "       the Coriolis derivatives of full implicit, so it costs about what Euler costs. -->",
           f'  <option timestep="0.001" integrator="implicitfast" gravity="0 0 {_f(-STANDARD_GRAVITY)}"/>',
           "",
           "  <default>",
           '    <default class="sdfc_arm">',
           '      <joint armature="0" damping="0" frictionloss="0"/>',
           '      <default class="visual">',
           '        <geom type="cylinder" contype="0" conaffinity="0" group="2"/>',
           "      </default>",
           "      <!-- Collision capsules touch the floor only: contype 0 never starts a contact, so the",
           "           links never collide with each other (the paper's postures keep them apart). -->",
           '      <default class="collision">',
           '        <geom type="capsule" contype="0" conaffinity="1" group="3" rgba="0.8 0.4 0.4 0.3"/>',
           "      </default>",
           "    </default>",
           "  </default>",
           "",
           "  <asset>",
           '    <material name="module" rgba="0.25 0.25 0.28 1"/>',
           '    <material name="aluminium" rgba="0.78 0.79 0.80 1" specular="0.6"/>',
           '    <material name="rest" rgba="0.55 0.58 0.62 1"/>',
           "  </asset>",
           "",
           "  <worldbody>",
           "    <!-- base: welded to the world on the floor; carries J1's module (80 x 100 mm). -->",
           '    <body name="base" childclass="sdfc_arm">',
           '      <geom class="visual" name="base_pedestal" size="0.06 0.053" pos="0 0 0.053" material="aluminium"/>',
           '      <geom class="visual" name="base_module_J1" size="0.04 0.05" pos="0 0 0.156" material="module"/>']
    indent = "      "
    for ln in links:
        i = ln.inertia
        out += [f"{indent}<!-- {ln.note} -->",
                f'{indent}<body name="{ln.name}" pos="{_v(ln.origin)}">',
                f"{indent}  <!-- inertia about the CM from {', '.join(s.name for s in ln.solids)} (README.md) -->",
                f'{indent}  <inertial pos="{_v(ln.com)}" mass="{_f(ln.mass)}" '
                f'fullinertia="{_f(i[0, 0])} {_f(i[1, 1])} {_f(i[2, 2])} {_f(i[0, 1])} {_f(i[0, 2])} {_f(i[1, 2])}"/>',
                f'{indent}  <joint name="{ln.joint}" axis="{_v(ln.axis)}" range="{_f(ln.lower)} {_f(ln.upper)}"/>']
        for s in ln.solids:
            mat = {"tube": "aluminium", "rest": "rest"}.get(s.name, "module")
            if s.name == "tube":
                a, b = s.pos - s.axis * s.length / 2, s.pos + s.axis * s.length / 2
                out.append(f'{indent}  <geom class="visual" name="{ln.name}_tube" fromto="{_v(a)} {_v(b)}" '
                           f'size="{_f(s.radius)}" material="{mat}"/>')
            else:
                out.append(f'{indent}  <geom class="visual" name="{ln.name}_{s.name}" pos="{_v(s.pos)}" '
                           f'zaxis="{_v(s.axis)}" size="{_f(s.radius)} {_f(s.length / 2)}" material="{mat}"/>')
        seg = _collision_segment(ln, links)
        if seg is not None:
            (a, b), r = seg
            out.append(f'{indent}  <geom class="collision" name="{ln.name}_collision" fromto="{_v(a)} {_v(b)}" size="{_f(r)}"/>')
        indent += "  "
    for ln in reversed(links):
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    out += ["    </body>", "  </worldbody>", "",
            "  <!-- Named postures from config/postures.yaml [rad]: home (straight up) and the paper's",
            "       experiment-2 postures P1-P4 (section 6.1.2). -->",
            "  <keyframe>"]
    for name, q in postures.items():
        out.append(f'    <key name="{name}" qpos="{_v(q)}"/>')
    out += ["  </keyframe>", "</mujoco>", ""]
    return "\n".join(out)


def scene_text() -> str:
    return "\n".join([
        "<!-- GENERATED by sdfc_description/scripts/make_models.py; do not edit.",
        "     The arm (sdfc_arm.xml, with its keyframes) on a floor, with a light and a sky. -->",
        '<mujoco model="sdfc_arm scene">',
        '  <include file="sdfc_arm.xml"/>',
        "",
        '  <statistic center="0 0 0.45" extent="1.1"/>',
        "  <visual>",
        '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
        '    <global azimuth="135" elevation="-20"/>',
        "  </visual>",
        "",
        "  <asset>",
        '    <texture type="skybox" builtin="gradient" rgb1="0.35 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>',
        '    <texture type="2d" name="floor" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"',
        '             markrgb="0.8 0.8 0.8" width="300" height="300"/>',
        '    <material name="floor" texture="floor" texuniform="true" texrepeat="5 5" reflectance="0.2"/>',
        "  </asset>",
        "",
        "  <worldbody>",
        '    <light pos="0 0 2.0" dir="0 0 -1" directional="true"/>',
        "    <!-- The base stands on this plane; the arm's collision capsules can touch it. -->",
        '    <geom name="floor" size="0 0 0.05" type="plane" material="floor"/>',
        "  </worldbody>",
        "</mujoco>",
        ""])


def generate(out_dir: pathlib.Path, config_dir: pathlib.Path | None = None) -> list[pathlib.Path]:
    """Write urdf/sdfc_arm.urdf, mjcf/sdfc_arm.xml, mjcf/scene.xml under ``out_dir``."""
    config_dir = pathlib.Path(config_dir or PACKAGE_DIR / "config")
    links = build_links(config_dir)
    postures = description.load_postures(config_dir / "postures.yaml")
    files = {out_dir / "urdf" / "sdfc_arm.urdf": urdf_text(links),
             out_dir / "mjcf" / "sdfc_arm.xml": mjcf_text(links, postures),
             out_dir / "mjcf" / "scene.xml": scene_text()}
    for path, text in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return list(files)


def summary(links: list[LinkModel]) -> str:
    """A plain-text table of every link's bodies and resulting inertia (for README.md)."""
    rows = []
    for ln in links:
        rows.append(f"{ln.name}: M = {ln.mass:g} kg, CM = {ln.com[2] * 1000:g} mm; "
                    f"I_cm diag = ({ln.inertia[0, 0]:.3e}, {ln.inertia[1, 1]:.3e}, {ln.inertia[2, 2]:.3e}) kg*m^2, "
                    f"I_xz = {ln.inertia[0, 2]:.2e}")
        for s in ln.solids:
            rows.append(f"    {s.name:10s} {s.mass:6.3f} kg at {_mm(s.pos)} mm, cylinder d {s.radius * 2000:g} x {s.length * 1000:.1f} mm")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=pathlib.Path, default=PACKAGE_DIR, help="output root (default: the package)")
    p.add_argument("--config", type=pathlib.Path, default=None, help="config dir (default: the package's)")
    p.add_argument("--summary", action="store_true", help="print the link inertia table")
    args = p.parse_args(argv)
    for path in generate(args.out, args.config):
        print(f"wrote {path}")
    if args.summary:
        print(summary(build_links(pathlib.Path(args.config or PACKAGE_DIR / "config"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
