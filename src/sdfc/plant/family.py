"""A family of arms (issue 14): a documented distribution of plants around a base plant file,
drawn by seed, each member a plant file (``--plant FILE``) so that any result can be re-run alone.

A member is another unit off the same line as the base arm (default ``config/plants/twin_v2.yaml``,
the twin fitted to Table 9; ``twin_v0.yaml`` until Dec 24),
in another state: friction level and its load and temperature dependence, warm-up, the link masses
and centres of mass as built, a payload on link 7, its motors' constants, its Hall sensors'
placement and its current sensors' offsets and gains. Every draw is uniform over a tolerance band (the
bands below are limits from datasheets and assembly, not standard deviations) and lies inside the
field's validated range (:mod:`sdfc.plant.params`); a value that a band would carry outside it is
clipped to the range and the member's header names it.

Seed scheme (reproducible, and one field's draws independent of every other's): each named draw
``name`` (e.g. ``friction_level.J3``) has its own generator
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(SPAWN_KEY, SEED_VERSION, key(name))))``,
``key(name)`` the first 8 bytes of sha256(name) as a big-endian integer. The generator gives
unit draws (u in [-1, 1) or [0, 1)); the spread only scales them. So a member's values depend on
(seed, base file) and the draws of its FAMILY_VERSION only, and changing one spread, or adding a
draw, leaves every other field's values unchanged, across versions too (SEED_VERSION stays 2: a v3
member is its v2 self with its gears' stiffness drawn). The written file holds floats by ``repr``
(round-trip exact).

The paper (section 3.2) adjusts link 7's mass for its gripper: the payload here is added to link
7's mass the same way (``plant.joints.J7.link_mass_offset_kg``, inertia scaled with the mass).
ROS-free.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import math
import pathlib
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import yaml

from sdfc.description import JOINTS, scene_path
from sdfc.errors import ConfigError
from sdfc.plant.params import PlantParams, ROS_NODE_KEY, default_config_path, read_overrides

FAMILY_VERSION = 3
"""Bumped whenever a draw or a default spread changes: members of another version differ
(v2: the current-sensor gain draw added; v3: the gear stiffness draw added)."""
SEED_VERSION = 2
"""Second spawn-key word of every generator: the version the seed scheme was fixed in (v2). Kept
when FAMILY_VERSION moves, so that a draw added later leaves the earlier draws' values as they were."""
SPAWN_KEY = 14
"""First spawn-key word of every family generator (issue 14); keeps them apart from the plant's
own streams (noise: ``SeedSequence(seed)`` spawned; as built: spawn_key (13,))."""
_REPO = pathlib.Path(__file__).resolve().parents[3]
DEFAULT_BASE = _REPO / "sdfc_sim" / "config" / "plants" / "twin_v2.yaml"

# -- spreads: each a named constant with its physical reason --------------------------------------
FRICTION_LEVEL = 0.20
"""+- fraction of every friction level of a joint (motor Coulomb and viscous, gear breakaway,
Coulomb and viscous; one factor per joint, so breakaway stays >= Coulomb) [-]. Harmonic-drive
no-load running torque varies this much unit to unit with lubricant fill and assembly preload
(catalogues give the no-load torque as a typical value, units differ by tens of %)."""
LOAD_FRICTION = 0.20
"""+- fraction of (H1)'s mu_L ``load_friction_coeff`` per joint [-]: catalogue efficiency curves
are typical values; tooth contact and lubricant film differ unit to unit (issue 14: +-20 %)."""
TEMPERATURE_FRICTION = 0.20
"""+- fraction of (H3)'s k_T ``friction_temperature_coeff_per_k`` per joint [-]: the grease's
viscosity-temperature curve and fill differ unit to unit (issue 14: +-20 %)."""
WARM_UP_MAX_K = 20.0
"""Upper end of the initial gear temperature rise ``initial_temperature_rise_k`` [K], one draw per
arm in [0, WARM_UP_MAX_K] for every joint (the arm's history is one: cold from the shelf to a
working day's steady state; R_th 1.5 K/W times a few W of gear friction power is ~5-15 K)."""
LINK_MASS = 0.10
"""+- fraction of each link's MJCF (Table 3) mass [-]: cabling, fasteners and electronics that the
CAD model lacks (issue 13's as-built range 5-10 %; issue 14: +-10 %)."""
LINK_COM_M = 0.005
"""+- offset of each link's centre of mass per axis of its body frame [m] (5 mm): where the
cables and electronics sit (issue 13's as-built value)."""
PAYLOAD_MAX_KG = 0.5
"""Payload on link 7 uniform in [0, PAYLOAD_MAX_KG] [kg]: a service robot's cup, tool or gripper
load (issue 14: 0-0.5 kg); added to link 7's mass as section 3.2 adds the gripper."""
TORQUE_CONSTANT = 0.05
"""+- fraction of each motor's k_t (= k_e) [-]: BLDC datasheets give the torque constant within
+-5-10 % (magnet grade and air gap); issue 14: +-5 %."""
RESISTANCE = 0.10
"""+- fraction of each motor's winding resistance R [-]: datasheets give terminal resistance within
+-10-12 % (wire gauge, winding length); issue 14: +-10 %."""
HALL_EDGE = 0.50
"""+- fraction of the base's maximum Hall edge-placement error ``hall_edge_error`` [-] (2 % of a
sector in the base: 1-3 %): sensor soldering and magnet ring tolerance."""
# hall_phase_offset: uniform in [0, 1) of a sector, always (the flange is fixed to the link at any
# rotor angle: magnet mounting has no preferred phase), so it has no spread constant.
CURRENT_OFFSET_A = 0.02
"""+- current-sensor offset added to the base's ``current_offset_a`` [A]: shunt-amplifier input
offset and PWM coupling, the base offsets' own magnitude (0.01-0.03 A)."""
GEAR_STIFFNESS = 0.20
"""+- fraction of the harmonic drive's torsional stiffness per joint (one factor on K1, K2 and K3 of
the base's three-segment curve, so its shape stays) [-]. Catalogues give the stiffness as average
values of a size; flexspline wall and tooth engagement differ unit to unit, and the wind-up of a
gear measured on a test bench is commonly 10-30 % off its catalogue curve (an assumption: no
catalogue states a tolerance). The firmware's deflection compensation takes the catalogue's number
(sdfc_description/config/gears.yaml), never the member's."""
CURRENT_GAIN = 0.02
"""+- fraction of the base's current-sensor gain ``current_gain_ratio`` [-]: a 1 % shunt resistor
plus a current-sense amplifier's gain error (datasheets: +-0.2 % to +-1 %), summed: +-2 %."""


@dataclass(frozen=True)
class Spreads:
    """The family's spreads (defaults: the module constants above; units as there). A study may
    widen one (``Spreads(payload_max_kg=1.0)``): every other field's draws stay the same."""

    friction_level: float = FRICTION_LEVEL
    load_friction: float = LOAD_FRICTION
    temperature_friction: float = TEMPERATURE_FRICTION
    warm_up_max_k: float = WARM_UP_MAX_K
    link_mass: float = LINK_MASS
    link_com_m: float = LINK_COM_M
    payload_max_kg: float = PAYLOAD_MAX_KG
    torque_constant: float = TORQUE_CONSTANT
    resistance: float = RESISTANCE
    hall_edge: float = HALL_EDGE
    current_offset_a: float = CURRENT_OFFSET_A
    current_gain: float = CURRENT_GAIN
    gear_stiffness: float = GEAR_STIFFNESS


_FRICTION_LEVEL_FIELDS = ("motor_coulomb_nm", "motor_viscous_nms", "gear_breakaway_nm", "gear_coulomb_nm",
                          "gear_viscous_nms")


def generator(seed: int, name: str) -> np.random.Generator:
    """The generator of draw ``name`` of member ``seed`` (module doc: the seed scheme)."""
    key = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big")
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(SPAWN_KEY, SEED_VERSION, key)))


def _sym(seed: int, name: str, n: int | None = None):
    """Unit draw(s) uniform in [-1, 1) of draw ``name`` [-]."""
    return generator(seed, name).uniform(-1.0, 1.0, n)


def _unit(seed: int, name: str) -> float:
    """One unit draw uniform in [0, 1) of draw ``name`` [-]."""
    return float(generator(seed, name).random())


def link_masses_kg(base: PlantParams) -> dict[str, float]:
    """MJCF mass [kg] of the link body each joint moves (the model the plant loads), J1..J7."""
    return dict(_link_masses(base.model_path))


@functools.lru_cache(maxsize=8)
def _link_masses(model_path: str) -> dict[str, float]:
    import mujoco

    path = model_path or str(scene_path())
    m = mujoco.MjModel.from_xml_path(str(path))
    out = {}
    for j in JOINTS:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid < 0:
            raise ConfigError(f"model_path: {path}: joint {j!r} not found")
        out[j] = float(m.body_mass[m.jnt_bodyid[jid]])
    return out


def load_base(base=None) -> tuple[PlantParams, dict]:
    """The base arm (sim.yaml with the base plant file merged) and the base file's own overrides;
    a bad file raises the plant validation's ConfigError naming it."""
    base = pathlib.Path(base) if base else DEFAULT_BASE
    if not base.is_file():
        read_overrides(base)   # its ConfigError: plant file not found
    cfg = default_config_path()
    params, over, masses = _load_base(str(base.resolve()), _sha256(base), str(cfg), _sha256(cfg))
    return params, copy.deepcopy(over)


def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else ""


@functools.lru_cache(maxsize=8)
def _load_base(base: str, base_sha: str, cfg: str, cfg_sha: str):
    """(params, overrides, link masses) of a base file, cached by the contents of it and sim.yaml
    (drawing many members reads them once; PlantParams is frozen)."""
    params = PlantParams.load(cfg, overrides=base)
    return params, read_overrides(base), _link_masses(params.model_path)


def draw(seed: int, base=None, spreads: Spreads = Spreads()) -> tuple[dict, list[str]]:
    """Member ``seed`` (an integer >= 0) of the family around ``base`` (a plant file, default
    twin_v2.yaml): ``(plant mapping, clipped)``. The mapping is a plant file's ``plant`` mapping
    over sim.yaml (the base file's overrides with the drawn values over them), validated with
    :meth:`PlantParams.with_overrides`; ``clipped`` lists the dotted fields a band would have
    carried outside the field's range, clipped to it (empty with the default spreads on twin_v2)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed: must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    params, base_over = load_base(base)
    sp = spreads
    schema = PlantParams.schema()
    clipped: list[str] = []
    joints: dict[str, dict] = {}

    def put(j: str, field: str, value: float) -> None:
        joints.setdefault(j, {})[field] = _clip(field, float(value), schema, f"plant.joints.{j}.{field}", clipped)

    masses = link_masses_kg(params)
    warm = _unit(seed, "warm_up")
    payload = sp.payload_max_kg * _unit(seed, "payload")
    for jp in params.joints:
        j, fr = jp.name, jp.friction
        level = 1.0 + sp.friction_level * float(_sym(seed, f"friction_level.{j}"))
        for name in _FRICTION_LEVEL_FIELDS:
            put(j, name, getattr(fr, name) * level)
        hd = jp.harmonic_drive
        put(j, "load_friction_coeff", hd.load_friction_coeff * (1.0 + sp.load_friction * float(
            _sym(seed, f"load_friction.{j}"))))
        put(j, "friction_temperature_coeff_per_k", hd.friction_temperature_coeff_per_k * (
            1.0 + sp.temperature_friction * float(_sym(seed, f"temperature_friction.{j}"))))
        put(j, "initial_temperature_rise_k", sp.warm_up_max_k * warm)
        # as built: explicit offsets from the MJCF (the base's tolerance draws are switched off
        # below, so a member's masses are these and nothing else)
        mass = masses[j] * sp.link_mass * float(_sym(seed, f"link_mass.{j}"))
        put(j, "link_mass_offset_kg", mass + (payload if j == JOINTS[-1] else 0.0))
        com = _sym(seed, f"link_com.{j}", 3) * sp.link_com_m
        for axis, value in zip("xyz", com):
            put(j, f"link_com_offset_{axis}_m", value)
        put(j, "torque_constant_ratio", 1.0 + sp.torque_constant * float(_sym(seed, f"torque_constant.{j}")))
        put(j, "resistance_ratio", 1.0 + sp.resistance * float(_sym(seed, f"resistance.{j}")))
        put(j, "hall_edge_error", jp.hall.hall_edge_error * (1.0 + sp.hall_edge * float(_sym(seed, f"hall_edge.{j}"))))
        put(j, "hall_phase_offset", _unit(seed, f"hall_phase.{j}"))
        put(j, "current_offset_a", jp.current_sensor.current_offset_a
            + sp.current_offset_a * float(_sym(seed, f"current_offset.{j}")))
        put(j, "current_gain_ratio", jp.current_sensor.current_gain_ratio * (
            1.0 + sp.current_gain * float(_sym(seed, f"current_gain.{j}"))))
        co = jp.compliance
        if co.gear_stiffness_k1_nm_per_rad > 0.0:   # a rigid base gear stays rigid
            stiff = 1.0 + sp.gear_stiffness * float(_sym(seed, f"gear_stiffness.{j}"))
            for k in ("gear_stiffness_k1_nm_per_rad", "gear_stiffness_k2_nm_per_rad", "gear_stiffness_k3_nm_per_rad"):
                put(j, k, getattr(co, k) * stiff)
    drawn = {"link_mass_tolerance": 0.0, "link_com_tolerance_m": 0.0, "joints": joints}
    member = _merged(base_over, drawn)
    params.with_overrides(member, source=f"family member {seed}")   # the plant's own validation
    return member, clipped


def member_text(seed: int, base=None, spreads: Spreads = Spreads()) -> str:
    """Member ``seed`` as a plant file's text: a header comment (family version, base file and its
    sha256, seed, clipped fields, the payload) and sim.yaml's layout."""
    base_path = pathlib.Path(base) if base else DEFAULT_BASE
    member, clipped = draw(seed, base_path, spreads)
    sha = hashlib.sha256(base_path.read_bytes()).hexdigest()
    j7 = JOINTS[-1]
    payload = payload_kg(seed, spreads)
    head = [
        f"# sdfc arm family v{FAMILY_VERSION}, member seed {int(seed)} (sdfc arm draw --seed {int(seed)}"
        + ("" if base is None else f" --base {_shown(base_path)}") + ")",
        f"# base: {_shown(base_path)} sha256 {sha}",
        f"# spreads: {', '.join(f'{k} {v!r}' for k, v in dataclasses.asdict(spreads).items())}",
        f"# payload on link 7: {payload!r} kg (in plant.joints.{j7}.link_mass_offset_kg); as built: explicit "
        "offsets from the MJCF, the base's tolerance draws off",
        f"# clipped to the field's range: {', '.join(clipped) if clipped else 'none'}",
        "# A plant file (--plant FILE): src/sdfc/plant/family.py, sdfc_sim/README.md \"A family of arms\".",
    ]
    body = yaml.safe_dump({ROS_NODE_KEY: {"ros__parameters": {"plant": member}}}, sort_keys=False,
                          default_flow_style=False)
    return "\n".join(head) + "\n" + body


def _shown(path: pathlib.Path) -> str:
    """``path`` for a member's header, the same from any working directory: relative to the
    source tree's root when inside it, else absolute."""
    p = path.resolve()
    try:
        return str(p.relative_to(_REPO))
    except ValueError:
        return str(p)


def payload_kg(seed: int, spreads: Spreads = Spreads()) -> float:
    """Member ``seed``'s payload on link 7 [kg] (the draw inside :func:`draw`)."""
    return spreads.payload_max_kg * _unit(int(seed), "payload")


def write(out, seed: int, base=None, spreads: Spreads = Spreads()) -> pathlib.Path:
    """Write member ``seed`` to ``out`` (never over an existing file: ConfigError); returns the path."""
    out = pathlib.Path(out)
    text = member_text(seed, base, spreads)   # validation first: nothing written for bad input
    if out.exists():
        raise ConfigError(f"{out}: exists (a member is never overwritten; remove it or choose another --out)")
    if not out.parent.is_dir():
        raise ConfigError(f"{out}: folder {out.parent} does not exist")
    try:
        with open(out, "x") as fh:
            fh.write(text)
    except FileExistsError as exc:
        raise ConfigError(f"{out}: exists (a member is never overwritten)") from exc
    return out


def _clip(field: str, value: float, schema: Mapping[str, Mapping], name: str, clipped: list[str]) -> float:
    """``value`` inside ``field``'s documented range (an open bound: the nearest float inside it);
    a clip is appended to ``clipped`` by its dotted ``name``."""
    md = schema[field]
    lo, hi = md.get("min"), md.get("max")
    out = value
    if lo is not None:
        floor = math.nextafter(lo, math.inf) if md.get("min_open") else lo
        out = max(out, floor)
    if hi is not None:
        ceil = math.nextafter(hi, -math.inf) if md.get("max_open") else hi
        out = min(out, ceil)
    if out != value:
        clipped.append(name)
    return out


def _merged(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict:
    """Deep merge of two plant mappings (``over`` wins), neither changed."""
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
