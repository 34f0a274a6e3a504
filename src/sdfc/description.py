"""Paths and validated loaders for sdfc_description's data (the paper's tables as YAML).

Every loader raises :class:`sdfc.errors.DescriptionError` naming the file and the field when a
file is missing or an entry is absent or malformed. Angles are returned in rad.
"""
from __future__ import annotations

import math
import os
import pathlib
from dataclasses import dataclass

import yaml

from sdfc.errors import DescriptionError

JOINTS = ("J1", "J2", "J3", "J4", "J5", "J6", "J7")


def share_dir() -> pathlib.Path:
    """Directory holding sdfc_description's urdf/, mjcf/, config/.

    Order: env ``SDFC_DESCRIPTION_DIR``; the source tree next to this library (a checkout);
    the ament index (an installed workspace without the sources).
    """
    env = os.environ.get("SDFC_DESCRIPTION_DIR")
    if env:
        return pathlib.Path(env)
    src = pathlib.Path(__file__).resolve().parents[2] / "sdfc_description"
    if (src / "config").is_dir():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return pathlib.Path(get_package_share_directory("sdfc_description"))
    except Exception as exc:  # noqa: BLE001
        raise DescriptionError("sdfc_description", None,
                               "package not found (no source tree, not in AMENT_PREFIX_PATH)") from exc


def config_path(name: str) -> pathlib.Path:
    return share_dir() / "config" / name


def urdf_path() -> pathlib.Path:
    return share_dir() / "urdf" / "sdfc_arm.urdf"


def mjcf_path() -> pathlib.Path:
    return share_dir() / "mjcf" / "sdfc_arm.xml"


def scene_path() -> pathlib.Path:
    return share_dir() / "mjcf" / "scene.xml"


def display_path(path) -> str:
    """``path`` as a run's records name it: relative to the working directory when it lies inside
    it (so a committed report does not carry the machine's checkout path), else absolute."""
    p = pathlib.Path(path).resolve()
    try:
        return str(p.relative_to(pathlib.Path.cwd().resolve()))
    except ValueError:
        return str(p)


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's parser where PyYAML has it (the pinned wheel does): the same safe constructor, so the
same values, about 7x faster than the pure-Python scanner (driver.yaml 2 ms against 15 ms). Every
node reads its description and config files at start-up, so this is start-up time."""


def parse_yaml(text: str):
    """``yaml.safe_load`` with :data:`_YAML_LOADER` (yaml.YAMLError on bad syntax, as safe_load)."""
    return yaml.load(text, Loader=_YAML_LOADER)  # noqa: S506 (a safe loader, C or Python)


def read_yaml(path) -> dict:
    """Parse a YAML mapping; missing file or bad syntax -> DescriptionError naming the file."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise DescriptionError(path, None, "file not found")
    try:
        data = parse_yaml(path.read_text())
    except yaml.YAMLError as exc:
        raise DescriptionError(path, None, f"malformed YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise DescriptionError(path, None, "top level must be a mapping")
    return data


def _get(data: dict, path, dotted: str):
    cur = data
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise DescriptionError(path, dotted, "missing")
        cur = cur[part]
    return cur


def _num(data: dict, path, dotted: str, *, positive: bool = False) -> float:
    v = _get(data, path, dotted)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DescriptionError(path, dotted, f"must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise DescriptionError(path, dotted, f"must be > 0, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class MotorSpec:
    """One joint's motor module (Table 2). Motor-side torque/speed; joint-side speed limit."""

    joint: str
    motor_type: str
    voltage_v: float
    rated_speed_rpm: float
    rated_current_a: float
    rated_torque_nm: float
    k_t: float  # torque constant [N*m/A]; k_e = k_t [V*s/rad] in SI
    pole_pairs: int
    hall_edges_per_rev: int
    gear_ratio: float
    max_joint_speed_rad_s: float
    printed_resolution_deg: float

    @property
    def resolution_rad(self) -> float:
        """Joint angle per Hall edge [rad] = 2*pi / (edges_per_rev * gear_ratio)."""
        return 2.0 * math.pi / (self.hall_edges_per_rev * self.gear_ratio)


def load_motors(path=None) -> dict[str, MotorSpec]:
    """Table 2, per joint."""
    path = pathlib.Path(path or config_path("motors.yaml"))
    data = read_yaml(path)
    types = _get(data, path, "motor_types")
    out: dict[str, MotorSpec] = {}
    for tname, t in types.items():
        pre = f"motor_types.{tname}"
        joints = _get(data, path, pre + ".joints")
        pp = _num(data, path, pre + ".pole_pairs", positive=True)
        edges = _num(data, path, pre + ".hall_edges_per_rev", positive=True)
        if edges != 6 * pp:
            raise DescriptionError(path, pre + ".hall_edges_per_rev",
                                   f"must be 6 * pole_pairs = {6 * pp:g} (three Hall sensors), got {edges:g}")
        for j in joints:
            if j not in JOINTS:
                raise DescriptionError(path, pre + ".joints", f"unknown joint {j!r}")
            out[j] = MotorSpec(
                joint=j, motor_type=tname,
                voltage_v=_num(data, path, pre + ".voltage_v", positive=True),
                rated_speed_rpm=_num(data, path, pre + ".rated_speed_rpm", positive=True),
                rated_current_a=_num(data, path, pre + ".rated_current_a", positive=True),
                rated_torque_nm=_num(data, path, pre + ".rated_torque_nm", positive=True),
                k_t=_num(data, path, pre + ".torque_constant_nm_per_a", positive=True),
                pole_pairs=int(pp), hall_edges_per_rev=int(edges),
                gear_ratio=_num(data, path, pre + ".gear_ratio", positive=True),
                max_joint_speed_rad_s=math.radians(_num(data, path, pre + ".max_joint_speed_deg_s", positive=True)),
                printed_resolution_deg=_num(data, path, pre + ".min_joint_resolution_deg", positive=True),
            )
    missing = [j for j in JOINTS if j not in out]
    if missing:
        raise DescriptionError(path, "motor_types", f"no motor type lists joints {missing}")
    return out


def load_normalisers(path=None) -> dict[str, tuple[float, float]]:
    """Table 5: joint -> (P_M, P_G)."""
    path = pathlib.Path(path or config_path("normalisers.yaml"))
    data = read_yaml(path)
    return {j: (_num(data, path, f"normalisers.{j}.P_M"), _num(data, path, f"normalisers.{j}.P_G"))
            for j in JOINTS}


def load_table5(path=None) -> dict[str, dict[str, float]]:
    """Table 5 as printed: joint -> {M_k_max, P_M, G_k_max, P_G}."""
    path = pathlib.Path(path or config_path("normalisers.yaml"))
    data = read_yaml(path)
    return {j: {k: _num(data, path, f"normalisers.{j}.{k}") for k in ("M_k_max", "P_M", "G_k_max", "P_G")}
            for j in JOINTS}


def load_work_ranges(path=None) -> dict[str, tuple[float, float]]:
    """Table 8 work ranges: joint -> (min_rad, max_rad)."""
    path = pathlib.Path(path or config_path("work_ranges.yaml"))
    data = read_yaml(path)
    out = {}
    for j in JOINTS:
        lo = _num(data, path, f"work_ranges_deg.{j}.min")
        hi = _num(data, path, f"work_ranges_deg.{j}.max")
        if not lo < hi:
            raise DescriptionError(path, f"work_ranges_deg.{j}", f"min {lo} must be < max {hi}")
        out[j] = (math.radians(lo), math.radians(hi))
    return out


def load_gear_stiffness(path=None) -> dict[str, float]:
    """The harmonic drives' datasheet torsional stiffness [N*m/rad at the joint], one number per
    joint (``gears.yaml``: its source and the rule that reduces a catalogue curve to it)."""
    path = pathlib.Path(path or config_path("gears.yaml"))
    data = read_yaml(path)
    out = {}
    for j in JOINTS:
        k = _num(data, path, f"gear_stiffness_nm_per_rad.{j}", positive=True)
        if k > 1e7:
            raise DescriptionError(path, f"gear_stiffness_nm_per_rad.{j}",
                                   f"must be within (0, 1e7] N*m/rad, got {k!r}")
        out[j] = k
    return out


def load_postures(path=None) -> dict[str, list[float]]:
    """Named postures (home, P1..P4) in rad."""
    path = pathlib.Path(path or config_path("postures.yaml"))
    data = read_yaml(path)
    raw = _get(data, path, "postures_deg")
    out = {}
    for name, vals in raw.items():
        if not isinstance(vals, list) or len(vals) != len(JOINTS):
            raise DescriptionError(path, f"postures_deg.{name}", f"must list {len(JOINTS)} angles")
        for i, v in enumerate(vals):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DescriptionError(path, f"postures_deg.{name}[{i}]", f"must be a finite number, got {v!r}")
        out[name] = [math.radians(v) for v in vals]
    return out


POSTURE_KNOTS = 13
"""Knots of the posture map extension (``SdfcGains.posture_i_a``)."""


@dataclass(frozen=True)
class SdfcGains:
    """Eq. (12) gains in SI (Table 6's layout).

    k_g [A per G_k count], k_v [A*s/rad], k_v0 [A], k_a [A*s^2/rad per M_k count], k_a0 [A*s^2/rad].
    """

    k_g: float
    k_v: float
    k_v0: float
    k_a: float
    k_a0: float
    # extension beyond eq. (12) (0 = the paper's compensator exactly): a Stribeck term
    # k_s * sgn(qd_d) * exp(-(v_hall / v_s)^2) for the breakaway excess while the joint is commanded
    # to move but stands still (v_hall: the Hall edge speed; sdfc.firmware.compensator)
    k_s: float = 0.0   # [A]
    v_s: float = 0.05  # [rad/s]
    # extension: friction direction asymmetry a_f [-]; the friction terms are scaled by
    # (1 + a_f * sgn(qd_d)) (0: the paper's direction-averaged gains)
    a_f: float = 0.0
    # extension: deflection compensation, the harmonic drive's torsional stiffness K [N*m/rad] as
    # a datasheet gives it (one number); the position setpoint moves by the wind-up
    # k_t r k_g G_k / K that the gravity current causes (0: off, the paper)
    gear_stiffness_nm_per_rad: float = 0.0
    # commissioning: the Hall sectors' phase to the joint zero [sector, in [-3, 3)], measured against
    # an external reference (`sdfc tune --hall-calibration`, sdfc.hall_calibration); None: not measured
    hall_phase_sectors: float | None = None
    # extension: the posture map, POSTURE_KNOTS currents [A] at evenly spaced joint angles from
    # posture_q_min_rad to posture_q_max_rad [rad], interpolated at q_d and added to the SDFC current
    # (sdfc.firmware.compensator.posture_current_a); all 0: off, the paper
    posture_q_min_rad: float = 0.0
    posture_q_max_rad: float = 0.0
    posture_i_a: tuple = (0.0,) * POSTURE_KNOTS


GAIN_NAMES = ("k_g", "k_v", "k_v0", "k_a", "k_a0")  # Table 6's columns
EXTENSION_GAIN_NAMES = ("k_s", "v_s", "a_f", "gear_stiffness_nm_per_rad", "posture_q_min_rad", "posture_q_max_rad")


def load_table6(path=None) -> dict[str, dict[str, float]]:
    """Table 6 as printed, in the paper's driver units."""
    path = pathlib.Path(path or config_path("sdfc_gains_table6.yaml"))
    data = read_yaml(path)
    return {j: {k: _num(data, path, f"gains.{j}.{k}") for k in GAIN_NAMES} for j in JOINTS}


def gains_from_table6(path=None) -> dict[str, SdfcGains]:
    """Convert Table 6 to SI with our reading of its units (see the YAML's comment).

    current mA -> A (/1000); k_v per deg/s -> per rad/s (*180/pi); M_k, G_k as integer/100.
    """
    t6 = load_table6(path)
    out = {}
    for j, g in t6.items():
        out[j] = SdfcGains(
            k_g=g["k_g"] / 1000.0 / 100.0,
            k_v=g["k_v"] / 1000.0 * 180.0 / math.pi,
            k_v0=g["k_v0"] / 1000.0,
            k_a=g["k_a"] / 1000.0 / 100.0,
            k_a0=g["k_a0"] / 1000.0,
        )
    return out


def load_sdfc_gains(path) -> dict[str, SdfcGains]:
    """A gains file in SI (``gains: {J1: {k_g: .., k_v: .., k_v0: .., k_a: .., k_a0: ..}, ...}``)."""
    path = pathlib.Path(path)
    data = read_yaml(path)
    out = {}
    for j in JOINTS:
        vals = {k: _num(data, path, f"gains.{j}.{k}") for k in GAIN_NAMES}
        for k in EXTENSION_GAIN_NAMES:  # optional columns
            if isinstance(data.get("gains", {}).get(j), dict) and k in data["gains"][j]:
                vals[k] = _num(data, path, f"gains.{j}.{k}", positive=(k == "v_s"))
        if not -0.5 <= vals.get("a_f", 0.0) <= 0.5:
            raise DescriptionError(path, f"gains.{j}.a_f", f"must be within [-0.5, 0.5], got {vals['a_f']}")
        row = data["gains"][j] if isinstance(data.get("gains", {}).get(j), dict) else {}
        if "posture_i_a" in row:
            table = row["posture_i_a"]
            if not isinstance(table, list) or len(table) != POSTURE_KNOTS or any(
                    isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > 10.0
                    for v in table):
                raise DescriptionError(path, f"gains.{j}.posture_i_a",
                                       f"must be a list of {POSTURE_KNOTS} currents within [-10, 10] A, got {table!r}")
            vals["posture_i_a"] = tuple(float(v) for v in table)
        for k in ("posture_q_min_rad", "posture_q_max_rad"):
            if not -10.0 <= vals.get(k, 0.0) <= 10.0:
                raise DescriptionError(path, f"gains.{j}.{k}", f"must be within [-10, 10] rad, got {vals[k]}")
        if not 0.0 <= vals.get("gear_stiffness_nm_per_rad", 0.0) <= 1e7:
            raise DescriptionError(path, f"gains.{j}.gear_stiffness_nm_per_rad",
                                   f"must be within [0, 1e7] N*m/rad (0: off), got {vals['gear_stiffness_nm_per_rad']}")
        if "hall_phase_sectors" in row:   # optional: a commissioning measurement
            vals["hall_phase_sectors"] = _num(data, path, f"gains.{j}.hall_phase_sectors")
            if not -3.0 <= vals["hall_phase_sectors"] <= 3.0:
                raise DescriptionError(path, f"gains.{j}.hall_phase_sectors",
                                       f"must be within [-3, 3] sectors, got {vals['hall_phase_sectors']}")
        out[j] = SdfcGains(**vals)
    return out


# --- Table 3 (arm geometry and mass points) and our distributed-inertia assumptions ---------

AXIS_LABELS = {
    "X": (1.0, 0.0, 0.0), "-X": (-1.0, 0.0, 0.0),
    "Y": (0.0, 1.0, 0.0), "-Y": (0.0, -1.0, 0.0),
    "Z": (0.0, 0.0, 1.0), "-Z": (0.0, 0.0, -1.0),
}


@dataclass(frozen=True)
class Table3Row:
    """One row of Table 3: joint k's origin in joint k-1's frame [m], link k's mass [kg] and
    centre of mass along +z of joint k's frame [m], joint k's axis (unit vector, signed)."""

    joint: str
    origin_m: tuple[float, float, float]
    mass_kg: float
    cm_m: float
    axis: tuple[float, float, float]
    axis_label: str


@dataclass(frozen=True)
class ModuleShape:
    """A joint module (motor + harmonic drive + housing) as a solid cylinder [kg, m]."""

    gear_and_housing_kg: float
    diameter_m: float
    length_m: float


@dataclass(frozen=True)
class LinkBodies:
    """How link k's mass is distributed: modules it carries (joint names), an optional aluminium
    tube from joint k to joint k+1 [m], and the solved-for rest body's cylinder size [m]."""

    link: str
    modules: tuple[str, ...]
    tube_outer_diameter_m: float | None
    tube_wall_m: float | None
    rest_diameter_m: float | None
    rest_length_m: float | None


@dataclass(frozen=True)
class ArmTable3:
    """Contents of ``config/arm_table3.yaml`` (SI units)."""

    rows: dict[str, Table3Row]
    aluminium_density_kg_m3: float
    module_types: dict[str, ModuleShape]
    links: dict[str, LinkBodies]
    stand_in_mass_kg: float
    stand_in_diameter_m: float
    stand_in_length_m: float


def _nonneg(data: dict, path, dotted: str) -> float:
    v = _num(data, path, dotted)
    if v < 0:
        raise DescriptionError(path, dotted, f"must be >= 0, got {v!r}")
    return v


def load_arm_table3(path=None) -> ArmTable3:
    """Table 3 plus the inertia assumptions (``config/arm_table3.yaml``); lengths in m."""
    path = pathlib.Path(path or config_path("arm_table3.yaml"))
    data = read_yaml(path)
    rows = {}
    for j in JOINTS:
        pre = f"table3.{j}"
        label = _get(data, path, pre + ".axis")
        if label not in AXIS_LABELS:
            raise DescriptionError(path, pre + ".axis", f"must be one of {sorted(AXIS_LABELS)}, got {label!r}")
        rows[j] = Table3Row(
            joint=j,
            origin_m=tuple(_num(data, path, f"{pre}.{c}_mm") / 1000.0 for c in "xyz"),
            mass_kg=_nonneg(data, path, pre + ".mass_kg"),
            cm_m=_num(data, path, pre + ".cm_mm") / 1000.0,
            axis=AXIS_LABELS[label], axis_label=label)
    pre = "inertia_model"
    density = _num(data, path, pre + ".aluminium_density_kg_m3", positive=True)
    module_types = {}
    for name in _get(data, path, pre + ".module_types"):
        mp = f"{pre}.module_types.{name}"
        module_types[name] = ModuleShape(
            gear_and_housing_kg=_nonneg(data, path, mp + ".gear_and_housing_kg"),
            diameter_m=_num(data, path, mp + ".diameter_mm", positive=True) / 1000.0,
            length_m=_num(data, path, mp + ".length_mm", positive=True) / 1000.0)
    links = {}
    for k, j in enumerate(JOINTS, start=1):
        lp = f"{pre}.links.link{k}"
        modules = _get(data, path, lp + ".modules")
        if not isinstance(modules, list) or any(m not in JOINTS for m in modules):
            raise DescriptionError(path, lp + ".modules", f"must be a list of joint names {JOINTS}, got {modules!r}")
        tube = _get(data, path, lp + ".tube")
        od = wall = None
        if tube is not None:
            od = _num(data, path, lp + ".tube.outer_diameter_mm", positive=True) / 1000.0
            wall = _num(data, path, lp + ".tube.wall_mm", positive=True) / 1000.0
            if not wall < od / 2.0:
                raise DescriptionError(path, lp + ".tube.wall_mm", "must be less than half the outer diameter")
        rest = _get(data, path, lp + ".rest")
        rd = rl = None
        if rest is not None:
            rd = _num(data, path, lp + ".rest.diameter_mm", positive=True) / 1000.0
            rl = _num(data, path, lp + ".rest.length_mm", positive=True) / 1000.0
        elif rows[j].mass_kg > 0.0:
            raise DescriptionError(path, lp + ".rest",
                                   "required: the rest body closes Table 3's mass and centre of mass")
        links[f"link{k}"] = LinkBodies(f"link{k}", tuple(modules), od, wall, rd, rl)
    sp = pre + ".zero_mass_stand_in"
    return ArmTable3(
        rows=rows, aluminium_density_kg_m3=density, module_types=module_types, links=links,
        stand_in_mass_kg=_num(data, path, sp + ".mass_kg", positive=True),
        stand_in_diameter_m=_num(data, path, sp + ".diameter_mm", positive=True) / 1000.0,
        stand_in_length_m=_num(data, path, sp + ".length_mm", positive=True) / 1000.0)


def load_motor_weights(path=None) -> dict[str, float]:
    """Table 2's motor weight per joint [kg] (``motor_types.<type>.weight_kg``)."""
    path = pathlib.Path(path or config_path("motors.yaml"))
    data = read_yaml(path)
    out = {}
    for tname in _get(data, path, "motor_types"):
        w = _num(data, path, f"motor_types.{tname}.weight_kg", positive=True)
        for j in _get(data, path, f"motor_types.{tname}.joints"):
            out[j] = w
    missing = [j for j in JOINTS if j not in out]
    if missing:
        raise DescriptionError(path, "motor_types", f"no motor type lists joints {missing}")
    return out
