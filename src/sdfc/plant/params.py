"""Plant parameters: a validated dataclass tree, loaded from sdfc_sim/config/sim.yaml.

One source: the ``plant`` subtree of the sim node's ROS params file (``sim_node.ros__parameters
.plant``) holds every value the paper does not give (resistance, inductance, rotor inertia,
friction, sensor noise). Table 2 values (k_t, pole pairs, gear ratio, rated current) come from
:func:`sdfc.description.load_motors` and are never re-typed here.

Each numeric field carries its schema in ``metadata`` (description with unit, lower/upper
bound); :meth:`PlantParams.validate` checks every bound and raises
:class:`sdfc.errors.ConfigError` naming the dotted field (``plant.joints.J3.gear_coulomb_nm``).
The sim node declares one ROS parameter per flat key of :meth:`PlantParams.to_flat` with the
same descriptions and ranges.
"""
from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

import yaml

from sdfc.description import JOINTS, MotorSpec, load_motors, parse_yaml, read_yaml
from sdfc.errors import ConfigError, DescriptionError

TICK_S = 0.001
ROS_NODE_KEY = "sim_node"


_REQUIRED = object()


def _f(desc: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False,
       default: Any = _REQUIRED) -> Any:
    """A dataclass field with its schema: description (with unit) and bounds.

    Without ``default`` the key is required in sim.yaml. With one (the plant effects of issue 13,
    every one off at its default) a missing key takes the default, so a parameter file written
    before the effect existed describes the same plant."""
    md = {"description": desc, "min": lo, "max": hi, "min_open": lo_open, "max_open": hi_open}
    if default is _REQUIRED:
        return field(metadata=md)
    return field(default=default, metadata=dict(md, optional=True))


@dataclass(frozen=True)
class MotorTypeParams:
    """Chosen electrical and rotor data of one Table 2 motor type (motor side)."""

    resistance_ohm: float = _f("effective line-to-line winding + power-stage resistance R [ohm]", 0.0, 100.0,
                               lo_open=True)
    inductance_h: float = _f("line-to-line inductance L [H]", 0.0, 1.0, lo_open=True)
    rotor_inertia_kgm2: float = _f("rotor + wave-generator inertia at the motor shaft [kg*m^2]", 0.0, 1.0)
    ripple_fraction: float = _f("six-step commutation torque ripple amplitude [-]", 0.0, 0.3)
    current_limit_a: float = _f("power-stage peak current limit (chopping) [A]", 0.0, 100.0, lo_open=True)
    current_limit_enabled: bool = field(metadata={"description": "power-stage current limit on (false: unlimited)"})
    efficiency: float = _f("gear efficiency eta applied to motor torque at the joint [-]", 0.0, 1.0,
                           lo_open=True)
    # issue 13: cogging (G4), off at 0
    slot_count: int = _f("stator slots N_s; cogging has lcm(N_s, 2p) periods per motor revolution [-] "
                         "(0 = unknown; needed when cogging_torque_nm > 0)", 0, 200, default=0)
    cogging_torque_nm: float = _f("cogging torque amplitude A_cog [N*m at the motor shaft] (0 = off)", 0.0, 1.0,
                                  default=0.0)


@dataclass(frozen=True)
class FrictionParams:
    """Joint friction: motor side (Coulomb + viscous) and gear side (breakaway, Stribeck, viscous).

    Sliding friction at joint speed v (joint side, eq. in README):
    tau_f = -sgn(v) * [F_c + (F_s - F_c) * exp(-(v / v_s)^2)] - b * v, with
    F_s = r*motor_coulomb + gear_breakaway*(1 +- a), F_c = r*motor_coulomb + gear_coulomb*(1 +- a),
    b = r^2*motor_viscous + gear_viscous; a = asymmetry, + for v > 0.
    """

    motor_coulomb_nm: float = _f("motor-side Coulomb friction [N*m at the motor shaft]", 0.0, 10.0)
    motor_viscous_nms: float = _f("motor-side viscous friction [N*m*s/rad at the motor shaft]", 0.0, 1.0)
    gear_breakaway_nm: float = _f("gear-side static (breakaway) friction [N*m at the joint]", 0.0, 500.0)
    gear_coulomb_nm: float = _f("gear-side Coulomb (sliding) friction [N*m at the joint]", 0.0, 500.0)
    stribeck_velocity_rad_s: float = _f("Stribeck velocity v_s [rad/s at the joint]", 0.0, 10.0, lo_open=True)
    gear_viscous_nms: float = _f("gear-side viscous friction [N*m*s/rad at the joint]", 0.0, 500.0)
    asymmetry: float = _f("direction asymmetry a: positive levels x (1+a), negative x (1-a) [-]", -0.5, 0.5)


@dataclass(frozen=True)
class HarmonicDriveParams:
    """Harmonic-drive friction effects beyond (F1) (issue 13; all off at their defaults).

    (H1) load: a Coulomb term mu_L * |tau_t| added to the static and sliding levels, tau_t the
    torque the gear transmits (motor torque at the joint, commutation ripple and cogging included).
    (H2) wave generator: the gear-side levels times c_wg = 1 + A_wg * cos(2 theta_m + phi_wg).
    (H3) temperature: the gear-side levels times c_T = exp(-k_T * dT), dT the gear's temperature
    rise over ambient: tau_th d(dT)/dt = R_th * P_gear - dT, P_gear the gear friction power.
    """

    load_friction_coeff: float = _f("mu_L: Coulomb friction per N*m of transmitted torque [N*m/N*m]", 0.0, 0.5,
                                    default=0.0)
    wave_generator_ripple: float = _f("A_wg: gear friction modulation at 2x the motor revolution, amplitude "
                                      "[fraction of the gear-side levels]", 0.0, 0.5, default=0.0)
    wave_generator_phase_rad: float = _f("phi_wg: phase of the wave-generator friction ripple [rad of 2 theta_m]",
                                         0.0, 2.0 * math.pi, default=0.0)
    thermal_time_constant_s: float = _f("tau_th: gear warm-up time constant [s]", 0.0, 36000.0, lo_open=True,
                                        default=600.0)
    thermal_resistance_k_per_w: float = _f("R_th: steady gear temperature rise per W of friction power [K/W]",
                                           0.0, 20.0, default=0.0)
    friction_temperature_coeff_per_k: float = _f("k_T: relative fall of gear friction per K of warming "
                                                 "[1/K] (0 = off)", 0.0, 0.05, default=0.0)
    initial_temperature_rise_k: float = _f("dT at reset: gear temperature above ambient at tick 0 [K]", 0.0, 80.0,
                                           default=0.0)


@dataclass(frozen=True)
class DynamicFrictionParams:
    """LuGre friction (Canudas de Wit et al. 1995) instead of the static map, per joint (issue 13):

        dz/dt = v - sigma_0 |v| z / g(v),   tau_f = -(sigma_0 z + sigma_1 dz/dt) - b v      (L1)

    g(v) the sliding level of (F1) (with H1-H3), b the viscous part (MuJoCo ``dof_damping``)."""

    dynamic_friction: bool = field(default=False, metadata={
        "description": "LuGre friction (pre-sliding, hysteresis, frictional lag) instead of the static map of (F1)",
        "optional": True})
    lugre_stiffness_nm_per_rad: float = _f("sigma_0: bristle (pre-sliding) stiffness [N*m/rad at the joint]",
                                           0.0, 1.0e7, lo_open=True, default=1.0e4)
    lugre_damping_nms: float = _f("sigma_1: bristle damping [N*m*s/rad at the joint]", 0.0, 1.0e4, default=20.0)


@dataclass(frozen=True)
class CableParams:
    """Cable harness across a joint (issue 13; off at 0): a spring about a neutral angle plus one
    elasto-plastic (Maxwell-slip) element for its hysteresis:

        tau_c = -k_c (q - q_c) - h,   h <- clip(h + (H / q_h) dq, -H, H)                     (K1)"""

    cable_stiffness_nm_per_rad: float = _f("k_c: cable-harness stiffness [N*m/rad at the joint]", 0.0, 100.0,
                                           default=0.0)
    cable_neutral_rad: float = _f("q_c: joint angle where the harness is relaxed [rad]", -2.0 * math.pi,
                                  2.0 * math.pi, default=0.0)
    cable_hysteresis_nm: float = _f("H: harness hysteresis (slip) torque [N*m at the joint] (0 = none)", 0.0, 20.0,
                                    default=0.0)
    cable_hysteresis_angle_rad: float = _f("q_h: joint travel over which the hysteresis torque builds up [rad]",
                                           0.0, 1.0, lo_open=True, default=0.02)


@dataclass(frozen=True)
class ComplianceParams:
    """Torsional compliance of the harmonic drive and its transmission error (issue 13; off at 0):
    the motor shaft over the gear ratio is not where the link is (quasi-static, :mod:`sdfc.plant.compliance`):

        theta_m / r = q + delta,   delta = play_w(phi(tau_s)) + TE                            (T1)

    phi: the catalogues' three-segment stiffness curve (slopes 1/K1 up to T1, 1/K2 to T2, 1/K3
    beyond; odd); play_w: hysteresis of half-width w = half the catalogue's hysteresis loss;
    tau_s: the torque the flexspline transmits; TE = A_1 sin(q + phi_1) + A_2 sin(2 theta_m + phi_2)."""

    gear_stiffness_k1_nm_per_rad: float = _f("K1: harmonic-drive torsional stiffness below T1 [N*m/rad at the joint] "
                                             "(0 = rigid: compliance off)", 0.0, 1.0e7, default=0.0)
    gear_stiffness_k2_nm_per_rad: float = _f("K2: torsional stiffness from T1 to T2 [N*m/rad]", 0.0, 1.0e7,
                                             default=0.0)
    gear_stiffness_k3_nm_per_rad: float = _f("K3: torsional stiffness above T2 [N*m/rad]", 0.0, 1.0e7, default=0.0)
    gear_stiffness_t1_nm: float = _f("T1: end of the first stiffness segment [N*m]", 0.0, 1000.0, default=0.0)
    gear_stiffness_t2_nm: float = _f("T2: end of the second stiffness segment [N*m]", 0.0, 1000.0, default=0.0)
    gear_hysteresis_loss_rad: float = _f("hysteresis loss: width of the torque-deflection loop at zero torque "
                                         "[rad at the joint] (catalogues: 1-2 arcmin)", 0.0, 0.01, default=0.0)
    transmission_error_output_rad: float = _f("A_1: transmission error once per output revolution, amplitude "
                                              "[rad at the joint]", 0.0, 0.01, default=0.0)
    transmission_error_output_phase_rad: float = _f("phi_1: its phase [rad]", 0.0, 2.0 * math.pi, default=0.0)
    transmission_error_wg_rad: float = _f("A_2: transmission error twice per wave-generator (motor) revolution, "
                                          "amplitude [rad at the joint]", 0.0, 0.01, default=0.0)
    transmission_error_wg_phase_rad: float = _f("phi_2: its phase [rad of 2 theta_m]", 0.0, 2.0 * math.pi,
                                                default=0.0)


@dataclass(frozen=True)
class AsBuiltParams:
    """The arm as built, not Table 3 (issue 13): per-link mass and centre-of-mass offsets applied to
    the MuJoCo model only (the controller keeps the URDF). Added to the seed-drawn tolerances of
    :class:`PlantParams` (``link_mass_tolerance``, ``link_com_tolerance_m``)."""

    link_mass_offset_kg: float = _f("mass added to the link this joint moves [kg] (inertia scaled with it)",
                                    -5.0, 5.0, default=0.0)
    link_com_offset_x_m: float = _f("centre-of-mass offset of that link, x of its body frame [m]", -0.1, 0.1,
                                    default=0.0)
    link_com_offset_y_m: float = _f("centre-of-mass offset of that link, y of its body frame [m]", -0.1, 0.1,
                                    default=0.0)
    link_com_offset_z_m: float = _f("centre-of-mass offset of that link, z of its body frame [m]", -0.1, 0.1,
                                    default=0.0)


@dataclass(frozen=True)
class MotorUnitParams:
    """This joint's motor unit against its Table 2 / motor-type data (issue 14: another unit off the
    same line; both 1 at their defaults, the type's values exactly). Applied to the plant only:
    the firmware keeps Table 2's k_t."""

    torque_constant_ratio: float = _f("this motor's k_t (= k_e) over Table 2's [-] (datasheets: +-5-10 %)", 0.8, 1.2,
                                      default=1.0)
    resistance_ratio: float = _f("this motor's R over its motor type's resistance_ohm [-] (winding tolerance, "
                                 "copper +0.39 %/K)", 0.7, 1.5, default=1.0)


@dataclass(frozen=True)
class HallParams:
    hall_edge_error: float = _f("max Hall edge-placement error, fraction of a sector [-]", 0.0, 0.25)
    hall_phase_offset: float = _f("joint zero to the motor angle: Hall sectors (and the motor-angle effects) "
                                  "shifted by this fraction of a sector [-], in [0, 1)", 0.0, 1.0, hi_open=True,
                                  default=0.0)


@dataclass(frozen=True)
class CurrentSensorParams:
    current_offset_a: float = _f("current sensor offset [A]", -5.0, 5.0)
    current_noise_a: float = _f("current sensor gaussian noise, standard deviation [A]", 0.0, 5.0)
    adc_bits: int = _f("current ADC resolution [bit]", 1, 24)
    adc_full_scale_a: float = _f("current ADC full scale (reading range [0, full scale]) [A]", 0.0, 1000.0,
                                 lo_open=True)
    # issue 14: the sensor's gain error (shunt tolerance and amplifier gain), 1 = exact
    current_gain_ratio: float = _f("current sensor gain: reading's slope over the true |i| [-] (shunt +-1 %, "
                                   "amplifier gain error +-0.2-1 %; 1 = exact)", 0.8, 1.2, default=1.0)


# flat YAML keys of one joint entry -> the section dataclass that owns them
_JOINT_SECTIONS = (("friction", FrictionParams), ("hall", HallParams), ("current_sensor", CurrentSensorParams),
                   ("harmonic_drive", HarmonicDriveParams), ("dynamic_friction", DynamicFrictionParams),
                   ("cable", CableParams), ("as_built", AsBuiltParams), ("motor_unit", MotorUnitParams),
                   ("compliance", ComplianceParams))


@dataclass(frozen=True)
class JointParams:
    """Everything the plant needs for one joint: Table 2 spec plus chosen values."""

    name: str
    spec: MotorSpec
    motor: MotorTypeParams
    friction: FrictionParams
    hall: HallParams
    current_sensor: CurrentSensorParams
    harmonic_drive: HarmonicDriveParams = HarmonicDriveParams()
    dynamic_friction: DynamicFrictionParams = DynamicFrictionParams()
    cable: CableParams = CableParams()
    as_built: AsBuiltParams = AsBuiltParams()
    motor_unit: MotorUnitParams = MotorUnitParams()
    compliance: ComplianceParams = ComplianceParams()

    @property
    def gear_ratio(self) -> float:
        return self.spec.gear_ratio

    @property
    def armature_kgm2(self) -> float:
        """Rotor inertia reflected to the joint, r^2 * J_rotor [kg*m^2]."""
        return self.spec.gear_ratio ** 2 * self.motor.rotor_inertia_kgm2


@dataclass(frozen=True)
class PlantParams:
    """The plant's parameter tree: global values plus one :class:`JointParams` per joint J1..J7."""

    joints: tuple[JointParams, ...]
    bus_voltage_v: float = _f("DC bus voltage of every power stage [V]", 0.0, 100.0, lo_open=True)
    friction_timeconst_s: float = _f("MuJoCo frictionloss solref time constant [s] (>= 2 ms)", 0.002, 1.0)
    friction_impedance: float = _f("MuJoCo frictionloss solimp impedance d [-]", 0.9, 0.9999)
    friction_noslip_iterations: int = _f("MuJoCo noslip iterations (removes creep of stuck joints) [-]", 0, 50)
    model_path: str = ""  # MJCF scene; "" = sdfc_description's scene.xml
    source: str = field(default="", compare=False)  # file the values came from (for messages)
    # issue 13: the arm as built (AsBuiltParams per joint); off at 0
    link_mass_tolerance: float = _f("link masses drawn uniformly within +- this fraction of the MJCF's [-]",
                                    0.0, 0.5, default=0.0)
    link_com_tolerance_m: float = _f("link centres of mass drawn uniformly within +- this per axis [m]", 0.0, 0.05,
                                     default=0.0)
    as_built_seed: int = _f("seed of the as-built draws (one arm instance; independent of the noise seed) [-]",
                            0, 2 ** 31 - 1, default=0)

    # -- loading ---------------------------------------------------------------------------------
    @classmethod
    def load(cls, path=None, motors: Mapping[str, MotorSpec] | None = None, overrides=None) -> "PlantParams":
        """Load from a sim params file (default :func:`default_config_path`) and validate.

        ``overrides``: a plant file (``--plant FILE``) in sim.yaml's own layout with any subset of
        its ``plant`` keys, merged over it (:func:`read_overrides`, :meth:`with_overrides`); the
        result is validated like sim.yaml, and an error in it names that file."""
        path = pathlib.Path(path) if path else default_config_path()
        try:
            data = read_yaml(path)
        except DescriptionError as exc:
            raise ConfigError(str(exc)) from exc
        node = data.get(ROS_NODE_KEY, {})
        plant = node.get("ros__parameters", {}).get("plant") if isinstance(node, dict) else None
        if not isinstance(plant, dict):
            raise ConfigError(f"{path}: {ROS_NODE_KEY}.ros__parameters.plant: missing or not a mapping")
        base = cls.from_dict(plant, motors=motors, source=str(path))
        if overrides is None or str(overrides) == "":
            return base
        return base.with_overrides(read_overrides(overrides), source=str(overrides), motors=motors)

    def with_overrides(self, overrides: Mapping[str, Any], source: str = "<overrides>",
                       motors: Mapping[str, MotorSpec] | None = None) -> "PlantParams":
        """Copy with the nested ``plant`` mapping ``overrides`` (YAML layout, any subset of the
        keys of :meth:`to_dict`) merged over these values, validated; errors name ``source``.

        An unknown key, a mapping where a value belongs (or the reverse), a wrong type or a value
        out of its range raises :class:`ConfigError` naming ``source`` and the dotted field."""
        merged = self.to_dict()
        _merge_checked(merged, overrides, "plant", source)
        out = type(self).from_dict(merged, motors=motors, source=source)
        return dataclasses.replace(out, model_path=self.model_path, source=f"{self.source} + {source}")

    @classmethod
    def from_dict(cls, plant: Mapping[str, Any], motors: Mapping[str, MotorSpec] | None = None,
                  source: str = "<dict>") -> "PlantParams":
        """Build from the nested ``plant`` mapping (YAML layout) and validate."""
        motors = dict(motors) if motors is not None else load_motors()

        def need(mapping, key, where):
            if not isinstance(mapping, Mapping) or key not in mapping:
                raise ConfigError(f"{source}: plant.{where}: missing")
            return mapping[key]

        def section(klass, mapping, where):
            kw = {}
            for f in dataclasses.fields(klass):
                if f.metadata.get("optional") and isinstance(mapping, Mapping) and f.name not in mapping:
                    continue   # an effect's field not given: its default (off)
                kw[f.name] = _coerce(need(mapping, f.name, f"{where}.{f.name}"), f, f"plant.{where}.{f.name}",
                                     source)
            return klass(**kw)

        types = need(plant, "motor_types", "motor_types")
        joints_map = need(plant, "joints", "joints")
        joints = []
        for j in JOINTS:
            spec = motors[j]
            jm = need(joints_map, j, f"joints.{j}")
            mt = need(types, spec.motor_type, f"motor_types.{spec.motor_type}")
            motor = section(MotorTypeParams, mt, f"motor_types.{spec.motor_type}")
            sections = {name: section(klass, jm, f"joints.{j}") for name, klass in _JOINT_SECTIONS}
            joints.append(JointParams(name=j, spec=spec, motor=motor, **sections))
        top = {}
        for f in dataclasses.fields(cls):
            if f.name in ("joints", "model_path", "source"):
                continue
            if f.metadata.get("optional") and f.name not in plant:
                continue
            top[f.name] = _coerce(need(plant, f.name, f.name), f, f"plant.{f.name}", source)
        out = cls(joints=tuple(joints), model_path=str(plant.get("model_path", "") or ""), source=source, **top)
        out.validate()
        return out

    # -- flat view for ROS parameters --------------------------------------------------------------
    def to_dict(self) -> dict:
        """The nested ``plant`` mapping (YAML layout) these parameters came from."""
        types: dict[str, dict] = {}
        joints: dict[str, dict] = {}
        for jp in self.joints:
            types[jp.spec.motor_type] = dataclasses.asdict(jp.motor)
            entry: dict = {}
            for name, _ in _JOINT_SECTIONS:
                entry.update(dataclasses.asdict(getattr(jp, name)))
            joints[jp.name] = entry
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name not in ("joints", "model_path", "source")}
        out.update(motor_types=types, joints=joints)
        return out

    def to_flat(self, prefix: str = "plant") -> dict[str, Any]:
        """``{"plant.joints.J1.gear_coulomb_nm": 8.5, ...}`` (ROS parameter names)."""
        return _flatten(self.to_dict(), prefix)

    @classmethod
    def from_flat(cls, flat: Mapping[str, Any], prefix: str = "plant",
                  motors: Mapping[str, MotorSpec] | None = None, source: str = "<parameters>") -> "PlantParams":
        nested: dict = {}
        for key, value in flat.items():
            if not key.startswith(prefix + "."):
                continue
            cur = nested
            parts = key[len(prefix) + 1:].split(".")
            for p in parts[:-1]:
                cur = cur.setdefault(p, {})
            cur[parts[-1]] = value
        return cls.from_dict(nested, motors=motors, source=source)

    @staticmethod
    def schema() -> dict[str, dict]:
        """Field name -> metadata (description, min, max) for every leaf of the YAML layout."""
        out = {}
        for klass in (PlantParams, MotorTypeParams) + tuple(k for _, k in _JOINT_SECTIONS):
            for f in dataclasses.fields(klass):
                if f.metadata:
                    out[f.name] = dict(f.metadata)
        return out

    # -- validation and variants -------------------------------------------------------------------
    def validate(self) -> None:
        """Check every bound and the cross-field rules; ConfigError names the offending field."""
        if len(self.joints) != len(JOINTS) or tuple(j.name for j in self.joints) != JOINTS:
            raise ConfigError(f"{self.source}: plant.joints: must be {JOINTS}")
        _check_bounds(self, "plant", self.source)
        for jp in self.joints:
            _check_bounds(jp.motor, f"plant.motor_types.{jp.spec.motor_type}", self.source)
            for name, _ in _JOINT_SECTIONS:
                _check_bounds(getattr(jp, name), f"plant.joints.{jp.name}", self.source)
            fr = jp.friction
            if fr.gear_breakaway_nm < fr.gear_coulomb_nm:
                raise ConfigError(f"{self.source}: plant.joints.{jp.name}.gear_breakaway_nm: "
                                  f"{fr.gear_breakaway_nm} must be >= gear_coulomb_nm {fr.gear_coulomb_nm}")
            if jp.motor.cogging_torque_nm > 0.0 and jp.motor.slot_count < 3:
                raise ConfigError(f"{self.source}: plant.motor_types.{jp.spec.motor_type}.slot_count: must be >= 3 "
                                  f"when cogging_torque_nm > 0, got {jp.motor.slot_count}")
            co = jp.compliance
            where = f"{self.source}: plant.joints.{jp.name}"
            if co.gear_stiffness_k1_nm_per_rad > 0.0:
                for name in ("gear_stiffness_k2_nm_per_rad", "gear_stiffness_k3_nm_per_rad"):
                    if not getattr(co, name) > 0.0:
                        raise ConfigError(f"{where}.{name}: must be > 0 when gear_stiffness_k1_nm_per_rad > 0, "
                                          f"got {getattr(co, name)!r}")
                if co.gear_stiffness_t2_nm < co.gear_stiffness_t1_nm:
                    raise ConfigError(f"{where}.gear_stiffness_t2_nm: {co.gear_stiffness_t2_nm!r} must be >= "
                                      f"gear_stiffness_t1_nm {co.gear_stiffness_t1_nm!r}")
            elif co.gear_hysteresis_loss_rad > 0.0:
                raise ConfigError(f"{where}.gear_hysteresis_loss_rad: needs gear_stiffness_k1_nm_per_rad > 0 "
                                  f"(the hysteresis of a compliant gear), got {co.gear_hysteresis_loss_rad!r}")
            dyn = jp.dynamic_friction
            if dyn.dynamic_friction:
                # (L1) is integrated with the tick's start speed: the bristle spring and damper act
                # explicitly on the joint, whose inertia is at least the reflected rotor's r^2 J_rotor.
                # Stable (and accurate) while omega dt = sqrt(sigma_0 / J) dt <= 1/2, sigma_1 dt / J <= 1/2.
                arm = jp.armature_kgm2
                s0_max = 0.25 * arm / TICK_S ** 2
                s1_max = 0.5 * arm / TICK_S
                if dyn.lugre_stiffness_nm_per_rad > s0_max:
                    raise ConfigError(f"{self.source}: plant.joints.{jp.name}.lugre_stiffness_nm_per_rad: must be "
                                      f"<= {s0_max:.4g} (0.25 r^2 J_rotor / dt^2, explicit at 1 ms), got "
                                      f"{dyn.lugre_stiffness_nm_per_rad!r}")
                if dyn.lugre_damping_nms > s1_max:
                    raise ConfigError(f"{self.source}: plant.joints.{jp.name}.lugre_damping_nms: must be "
                                      f"<= {s1_max:.4g} (0.5 r^2 J_rotor / dt), got {dyn.lugre_damping_nms!r}")

    def with_joint(self, name: str, **sections) -> "PlantParams":
        """Copy with one joint's sections replaced, e.g. ``with_joint("J1", friction=FrictionParams(...))``."""
        joints = tuple(dataclasses.replace(j, **sections) if j.name == name else j for j in self.joints)
        out = dataclasses.replace(self, joints=joints)
        out.validate()
        return out

    def with_all_joints(self, **changes) -> "PlantParams":
        """Copy with fields changed in every joint's sections, e.g. ``with_all_joints(ripple_fraction=0)``.

        Each keyword names a leaf field of MotorTypeParams or of a joint section (FrictionParams,
        HallParams, CurrentSensorParams, HarmonicDriveParams, DynamicFrictionParams, CableParams,
        AsBuiltParams, MotorUnitParams, ComplianceParams).
        """
        owners = {f.name: sec for sec, klass in (("motor", MotorTypeParams),) + _JOINT_SECTIONS
                  for f in dataclasses.fields(klass)}
        unknown = [k for k in changes if k not in owners]
        if unknown:
            raise ConfigError(f"with_all_joints: unknown field(s) {unknown}")
        joints = []
        for j in self.joints:
            secs = {}
            for key, value in changes.items():
                sec = owners[key]
                secs[sec] = dataclasses.replace(secs.get(sec, getattr(j, sec)), **{key: value})
            joints.append(dataclasses.replace(j, **secs))
        out = dataclasses.replace(self, joints=tuple(joints))
        out.validate()
        return out

    def without_friction(self) -> "PlantParams":
        """Copy with every friction term zero (for checks against rigid-body dynamics)."""
        zero = {f.name: 0.0 for f in dataclasses.fields(FrictionParams) if f.name != "stribeck_velocity_rad_s"}
        return self.with_all_joints(**zero)


def read_overrides(path) -> dict:
    """The ``plant`` mapping of a plant file (``--plant FILE``, sim node ``plant_file``).

    Layout: sim.yaml's own, ``sim_node: ros__parameters: plant: {...}`` with any subset of the
    plant keys; an empty file (or an empty ``plant``) overrides nothing. ConfigError naming the
    file for a missing file, malformed YAML, another top-level layout or keys beside ``plant``
    (node parameters such as ``seed`` are not the arm's and are refused here)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: plant file not found")
    try:
        data = parse_yaml(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: malformed YAML: {' '.join(str(exc).split())}") from exc
    if data is None:
        return {}
    where = ""
    for key in (ROS_NODE_KEY, "ros__parameters"):
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path}: {where or 'top level'}: must be a mapping in sim.yaml's layout "
                              f"({ROS_NODE_KEY}.ros__parameters.plant), got {type(data).__name__}")
        extra = sorted(map(str, set(data) - {key}))
        if extra:
            name = f"{where}.{extra[0]}" if where else extra[0]
            raise ConfigError(f"{path}: {name}: unknown key (a plant file is in sim.yaml's layout and holds only "
                              f"{ROS_NODE_KEY}.ros__parameters.plant)")
        where = f"{where}.{key}" if where else key
        data = data.get(key) or {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: {where}: must be a mapping, got {type(data).__name__}")
    extra = sorted(set(data) - {"plant"})
    if extra:
        raise ConfigError(f"{path}: {where}.{extra[0]}: not a plant field (a plant file overrides only plant.*)")
    plant = data.get("plant")
    if plant is None:
        return {}
    if not isinstance(plant, Mapping):
        raise ConfigError(f"{path}: plant: must be a mapping, got {plant!r}")
    return dict(plant)


def file_info(path) -> dict:
    """``{"path": str, "sha256": hex}`` of a plant file, for a run's report and meta (which arm a
    result ran on); ``None`` when ``path`` is None or ''."""
    if path is None or str(path) == "":
        return None
    import hashlib

    p = pathlib.Path(path)
    return {"path": str(p), "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}


def overridden_flat(base: "PlantParams", overrides: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The flat ``plant.*`` values (:meth:`PlantParams.to_flat` names, coerced to each field's
    type) that ``overrides`` sets over ``base``, after validating the merge (errors name ``source``)."""
    merged = base.with_overrides(overrides, source=source).to_flat()
    return {k: merged[k] for k in _flatten(overrides, "plant")}


def load_plant(plant_file=None, path=None) -> "PlantParams":
    """The arm a command runs: sim.yaml (or ``path``) with ``plant_file`` merged over it, or None
    without a plant file (every caller then takes its default, sim.yaml)."""
    if plant_file is None or str(plant_file) == "":
        return None
    return PlantParams.load(path, overrides=plant_file)


def _merge_checked(base: dict, over: Mapping, prefix: str, source: str) -> None:
    """Merge ``over`` into ``base`` in place; every key of ``over`` must exist in ``base`` with the
    same shape (mapping or leaf). ConfigError ``source: prefix.key: ...`` otherwise."""
    if not isinstance(over, Mapping):
        raise ConfigError(f"{source}: {prefix}: must be a mapping, got {over!r}")
    for key, value in over.items():
        name = f"{prefix}.{key}"
        if key not in base:
            import difflib

            near = difflib.get_close_matches(str(key), [str(k) for k in base], n=1)
            hint = f" (did you mean {near[0]}?)" if near else f" (known: {', '.join(map(str, base))})"
            raise ConfigError(f"{source}: {name}: unknown field{hint}")
        if isinstance(base[key], Mapping):
            if not isinstance(value, Mapping):
                raise ConfigError(f"{source}: {name}: must be a mapping of {', '.join(map(str, base[key]))}, "
                                  f"got {value!r}")
            _merge_checked(base[key], value, name, source)
        else:
            if isinstance(value, Mapping):
                raise ConfigError(f"{source}: {name}: must be a value, not a mapping")
            base[key] = value


def default_config_path() -> pathlib.Path:
    """sim.yaml: env ``SDFC_SIM_CONFIG``; the source tree's sdfc_sim/config; the ament share dir."""
    env = os.environ.get("SDFC_SIM_CONFIG")
    if env:
        return pathlib.Path(env)
    src = pathlib.Path(__file__).resolve().parents[3] / "sdfc_sim" / "config" / "sim.yaml"
    if src.is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return pathlib.Path(get_package_share_directory("sdfc_sim")) / "config" / "sim.yaml"
    except Exception as exc:  # noqa: BLE001
        raise ConfigError(f"sdfc_sim/config/sim.yaml not found (no source tree, not in AMENT_PREFIX_PATH): {exc}") \
            from exc


def _range_text(md: Mapping) -> str:
    """`` (range [0.0, 500.0] N*m at the joint)``: a field's bounds and unit for its error messages."""
    lo, hi = md.get("min"), md.get("max")
    if lo is None and hi is None:
        return ""
    left = "-inf" if lo is None else repr(lo)
    right = "inf" if hi is None else repr(hi)
    unit = re.search(r"\[([^\]]+)\]", md.get("description", ""))
    return (f" (range {'(' if md.get('min_open') or lo is None else '['}{left}, {right}"
            f"{')' if md.get('max_open') or hi is None else ']'}{' ' + unit.group(1) if unit else ''})")


def _coerce(value, f: dataclasses.Field, name: str, source: str):
    want = f.type if isinstance(f.type, type) else {"float": float, "int": int, "bool": bool, "str": str}.get(
        str(f.type), float)
    rng = _range_text(f.metadata)
    if want is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {name}: must be true/false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{source}: {name}: must be a number, got {value!r}{rng}")
    if want is int:
        if value != int(value):
            raise ConfigError(f"{source}: {name}: must be an integer, got {value!r}{rng}")
        return int(value)
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{source}: {name}: must be finite, got {value!r}{rng}")
    return value


def _check_bounds(obj, prefix: str, source: str) -> None:
    for f in dataclasses.fields(obj):
        md = f.metadata
        if not md or md.get("min") is None and md.get("max") is None:
            continue
        v = getattr(obj, f.name)
        lo, hi = md.get("min"), md.get("max")
        name = f"{prefix}.{f.name}"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{source}: {name}: must be a finite number, got {v!r}")
        if lo is not None and (v <= lo if md.get("min_open") else v < lo):
            raise ConfigError(f"{source}: {name}: must be {'>' if md.get('min_open') else '>='} {lo}, got {v!r}"
                              f"{_range_text(md)}")
        if hi is not None and (v >= hi if md.get("max_open") else v > hi):
            raise ConfigError(f"{source}: {name}: must be {'<' if md.get('max_open') else '<='} {hi}, got {v!r}"
                              f"{_range_text(md)}")


def _flatten(d: Mapping, prefix: str) -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out
