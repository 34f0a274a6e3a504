"""FirmwareConfig: every gain, filter constant and limit of one joint's driver, with units.

Sources, merged by :func:`load` in this order (later wins):

1. Table 2 (``sdfc_description/config/motors.yaml`` via ``sdfc.description.load_motors``):
   torque constant, pole pairs, Hall edges, gear ratio, rated current, bus voltage, max speed;
2. ``sdfc_driver/config/driver.yaml``: its ``defaults`` section, then the joint's own section
   (loop gains, filter constants, watchdog, protection limits, nominal motor R and L);
3. the SDFC gains of eq. (12): Table 6 converted to SI (``gains_from_table6``) or a tuned SI
   gains file (``gains_path``, read with ``load_sdfc_gains``);
4. ``overrides`` (a dict field -> value), e.g. from the driver node's parameters.

Every value is validated against :data:`SCHEMA` (type, range, unit, description); a bad one
raises :class:`sdfc.errors.ConfigError` naming the joint, the field and the allowed range.
The driver node declares its ROS parameters from the same schema, so the ranges live here only.
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping, NamedTuple

from sdfc import description
from sdfc.errors import ConfigError, DescriptionError

CURRENT_SIGN_METHODS = ("voltage", "model", "hybrid")
BACK_EMF_ESTIMATES = ("velocity", "observer")


class FieldSpec(NamedTuple):
    """One configuration entry: ``kind`` is float|int|bool|str|float[] (POSTURE_KNOTS floats, each
    within [lo, hi]); ``source`` motors|driver|sdfc."""

    name: str
    kind: str
    unit: str
    lo: float | None
    hi: float | None
    source: str
    description: str
    choices: tuple[str, ...] = ()


_F, _I, _B, _S, _FA = "float", "int", "bool", "str", "float[]"
POSTURE_KNOTS = description.POSTURE_KNOTS   # posture_i_a's knots, evenly spaced over [posture_q_min_rad, posture_q_max_rad]

SCHEMA: tuple[FieldSpec, ...] = (
    # --- Table 2 (motors.yaml): read-only for the node ---------------------------------------
    FieldSpec("k_t_nm_per_a", _F, "N*m/A", 1e-4, 10.0, "motors", "motor torque constant k_t (= back-EMF constant k_e [V*s/rad])"),
    FieldSpec("pole_pairs", _I, "1", 1, 64, "motors", "motor pole pairs"),
    FieldSpec("hall_edges_per_rev", _I, "1/rev", 6, 384, "motors", "Hall edges per motor revolution (6 * pole pairs)"),
    FieldSpec("gear_ratio", _F, "1", 1.0, 1000.0, "motors", "gear reduction (motor turns per joint turn)"),
    FieldSpec("rated_current_a", _F, "A", 0.01, 100.0, "motors", "rated motor current: limit of I_total"),
    FieldSpec("bus_voltage_v", _F, "V", 1.0, 200.0, "motors", "DC bus voltage V_bus (duty = V / V_bus)"),
    FieldSpec("max_joint_speed_rad_s", _F, "rad/s", 0.01, 100.0, "motors", "maximum joint speed (Table 2)"),
    # --- driver.yaml -------------------------------------------------------------------------
    FieldSpec("dt_s", _F, "s", 1e-5, 0.01, "driver", "firmware interrupt period (one tick)"),
    FieldSpec("motor_resistance_ohm", _F, "ohm", 1e-3, 100.0, "driver", "nominal winding resistance R (datasheet-like; the plant may differ)"),
    FieldSpec("motor_inductance_h", _F, "H", 1e-7, 1.0, "driver", "nominal winding inductance L (datasheet-like)"),
    FieldSpec("position_gain_per_s", _F, "1/s", 0.0, 200.0, "driver", "position loop P gain: velocity reference per position error"),
    FieldSpec("position_loop_limit_rad_s", _F, "rad/s", 0.0, 100.0, "driver", "limit of the position loop's velocity output (before feedforward)"),
    FieldSpec("velocity_kp_a_per_rad_s", _F, "A*s/rad", 0.0, 100.0, "driver", "velocity PI proportional gain (joint velocity error -> motor current)"),
    FieldSpec("velocity_ki_a_per_rad", _F, "A/rad", 0.0, 10000.0, "driver", "velocity PI integral gain"),
    FieldSpec("current_kp_v_per_a", _F, "V/A", 0.0, 100.0, "driver", "current PI proportional gain"),
    FieldSpec("current_ki_v_per_a_s", _F, "V/(A*s)", 0.0, 1e6, "driver", "current PI integral gain"),
    FieldSpec("velocity_lpf_k_t_hz_per_rad_s", _F, "Hz*s/rad", 0.0, 1000.0, "driver", "k_T of eq. (2) for the velocity-feedback LPF: f_c = k_T*|qd_d|"),
    FieldSpec("velocity_lpf_min_hz", _F, "Hz", 0.01, 499.0, "driver", "velocity-feedback LPF cut-off floor"),
    FieldSpec("velocity_lpf_max_hz", _F, "Hz", 0.01, 499.0, "driver", "velocity-feedback LPF cut-off ceiling"),
    FieldSpec("servo_lpf_k_t_hz_per_rad_s", _F, "Hz*s/rad", 0.0, 1000.0, "driver", "k_T of eq. (2) for the LPF on the velocity controller's output"),
    FieldSpec("servo_lpf_min_hz", _F, "Hz", 0.01, 499.0, "driver", "servo-output LPF cut-off floor"),
    FieldSpec("servo_lpf_max_hz", _F, "Hz", 0.01, 499.0, "driver", "servo-output LPF cut-off ceiling"),
    FieldSpec("current_lpf_k_t_hz_per_rad_s", _F, "Hz*s/rad", 0.0, 1000.0, "driver", "k_T of eq. (2) for the current-feedback LPF (0: fixed at the floor)"),
    FieldSpec("current_lpf_min_hz", _F, "Hz", 0.01, 499.0, "driver", "current-feedback LPF cut-off floor"),
    FieldSpec("current_lpf_max_hz", _F, "Hz", 0.01, 499.0, "driver", "current-feedback LPF cut-off ceiling"),
    FieldSpec("edge_timeout_s", _F, "s", 1e-3, 10.0, "driver", "no Hall edge for this long: velocity estimate 0"),
    FieldSpec("filter_velocity_reference", _B, "", None, None, "driver", "pass the velocity reference through the same LPF as the measured velocity"),
    FieldSpec("velocity_feedforward_enabled", _B, "", None, None, "driver", "add qd_d to the velocity reference (section 2.2)"),
    FieldSpec("sdfc_enabled", _B, "", None, None, "driver", "add the SDFC current of eq. (12) to the servo current"),
    FieldSpec("back_emf_feedforward_enabled", _B, "", None, None, "driver", "add R*I + k_e*w_motor_est to the current loop's voltage"),
    FieldSpec("back_emf_estimate", _S, "", None, None, "driver", "back-EMF of the voltage feedforward: velocity (k_e*N*qd_filtered) | observer (winding observer's E_hat)", BACK_EMF_ESTIMATES),
    FieldSpec("current_sign_method", _S, "", None, None, "driver", "sign of the single current sensor's magnitude: voltage (paper) | model (winding observer) | hybrid (observer where decisive or locked, else the command)", CURRENT_SIGN_METHODS),
    FieldSpec("current_sign_hysteresis_a", _F, "A", 0.0, 10.0, "driver", "model sign method: below this |i_pred| the sign comes from the command or is kept; the back-EMF observer learns above twice this"),
    FieldSpec("current_observer_tau_s", _F, "s", 1e-4, 10.0, "driver", "winding observer: time constant of learning the back-EMF from the current"),
    FieldSpec("current_observer_anchor_tau_s", _F, "s", 1e-3, 100.0, "driver", "winding observer: time constant of the pull towards the Hall edge back-EMF"),
    FieldSpec("hall_accept_double_step", _B, "", None, None, "driver", "accept a +-2 sector jump as two steps when the velocity estimate makes it plausible"),
    FieldSpec("hall_error_limit", _I, "1", 1, 1000000, "driver", "Hall errors (invalid codes, impossible jumps) within the window that latch the Hall fault"),
    FieldSpec("hall_error_window_ticks", _I, "ticks", 1, 100000000, "driver", "window of the Hall error count"),
    FieldSpec("watchdog_ticks", _I, "ticks", 1, 1000000, "driver", "no fresh setpoint for this many ticks: hold the last Hall position"),
    FieldSpec("dynamics_stale_ticks", _I, "ticks", 1, 1000000, "driver", "M_k/G_k older than this: status DYNAMICS_STALE (last ones kept)"),
    FieldSpec("overcurrent_limit_a", _F, "A", 0.01, 200.0, "driver", "measured current magnitude limit"),
    FieldSpec("current_offset_calibration_ticks", _I, "ticks", 0, 1000, "driver",
              "after home(): ticks of zero duty averaging the current reading as the sensor offset (0: off)"),
    FieldSpec("current_offset_max_a", _F, "A", 0.0, 1.0, "driver",
              "largest plausible sensor offset; a larger calibration reading (or a joint that moved) is rejected"),
    FieldSpec("dynamics_extrapolation_enabled", _B, "", None, None, "driver",
              "extension: continue M_k, G_k along their last slope between the 20 ms updates while moving"),
    FieldSpec("overcurrent_ticks", _I, "ticks", 1, 1000000, "driver", "consecutive ticks above the limit that latch the over-current fault"),
    FieldSpec("final_approach_enabled", _B, "", None, None, "driver", "final-approach / hold stage at the end of a move"),
    FieldSpec("final_approach_in_sector", _B, "", None, None, "driver",
              "final approach: coast from the entering Hall edge to the target's place inside its sector (from the last edge interval), not to the sector centre"),
    FieldSpec("final_approach_hold_creep_speed", _B, "", None, None, "driver",
              "final approach: a Hall edge halves the creep ramp only when it came sooner than the creep speed's interval, so a load the SDFC does not know cannot slow the approach"),
    FieldSpec("final_approach_window_counts", _I, "Hall counts", 1, 1000, "driver", "enter the final approach when the Hall error is within this many counts"),
    FieldSpec("final_approach_settle_ticks", _I, "ticks", 0, 1000000, "driver", "ticks the setpoint must have been at rest before the final approach starts"),
    FieldSpec("final_approach_ramp_a_per_s", _F, "A/s", 0.0, 1000.0, "driver", "breakaway ramp rate of the final approach current"),
    FieldSpec("final_approach_ramp_max_a", _F, "A", 0.0, 100.0, "driver", "largest final approach ramp current"),
    FieldSpec("final_approach_creep_rad_s", _F, "rad/s", 1e-4, 1.0, "driver",
              "final approach: creep speed whose friction feedforward (SDFC gains) moves the joint count by count"),
    FieldSpec("final_approach_bleed_tau_s", _F, "s", 1e-3, 1000.0, "driver", "time constant of the servo current bleed while holding"),
    FieldSpec("friction_adapt_rate_per_s", _F, "1/s", 0.0, 100.0, "driver",
              "in-service friction adaptation extension: rate of the friction scale's update from the servo current "
              "while the joint is commanded at a steady speed, lambda += rate*dt*I_servo/I_friction (0: off, the paper)"),
    FieldSpec("gravity_adapt_rate_per_s", _F, "1/s", 0.0, 100.0, "driver",
              "in-service gravity adaptation extension: rate of the gravity scale mu's update from the servo current "
              "(a payload, link masses as built), jointly with lambda: (lambda, mu) += rate*dt*I_servo*phi/|phi|^2, "
              "phi = (I_friction, k_g*G_k) (0: off, the paper)"),
    FieldSpec("adapt_min_speed_rad_s", _F, "rad/s", 1e-3, 10.0, "driver",
              "friction and gravity adaptation: only while |qd_d| >= this (static friction makes the servo current at "
              "rest ambiguous; the friction terms are then well above the servo noise)"),
    FieldSpec("adapt_max_accel_rad_s2", _F, "rad/s^2", 0.0, 1000.0, "driver",
              "friction and gravity adaptation: only while |qdd_d| <= this (an inertia error must not be read as "
              "friction or gravity)"),
    FieldSpec("friction_scale", _F, "-", 0.1, 2.0, "driver",
              "friction scale lambda at power-up: the SDFC's friction terms (k_v0, k_v, k_s; the final approach's creep "
              "feedforward) times lambda (1: as tuned); what the adaptation learned in service, carried over"),
    FieldSpec("friction_scale_limit", _F, "-", 0.0, 0.9, "driver",
              "friction adaptation: lambda stays within 1 +- this (what a wrong estimate can add is bounded)"),
    FieldSpec("gravity_scale", _F, "-", 0.0, 3.0, "driver",
              "gravity scale mu at power-up: the SDFC's gravity term k_g*G_k times mu (1: as tuned); what the "
              "gravity adaptation learned in service, carried over"),
    FieldSpec("gravity_scale_limit", _F, "-", 0.0, 2.0, "driver",
              "gravity adaptation: mu stays within 1 +- this, and >= 0"),
    # --- eq. (12) SDFC gains, SI (INTERFACES.md) ------------------------------------------------
    FieldSpec("k_a0", _F, "A*s^2/rad", 0.0, 100.0, "sdfc", "eq. (12) constant inertia gain"),
    FieldSpec("k_a", _F, "A*s^2/rad per M_k count", 0.0, 10.0, "sdfc", "eq. (12) dynamic inertia gain"),
    FieldSpec("k_v0", _F, "A", 0.0, 100.0, "sdfc", "eq. (12) Coulomb friction gain"),
    FieldSpec("k_v", _F, "A*s/rad", 0.0, 1000.0, "sdfc", "eq. (12) viscous friction gain"),
    FieldSpec("k_g", _F, "A per G_k count", -10.0, 10.0, "sdfc", "eq. (12) gravity gain"),
    FieldSpec("k_s", _F, "A", 0.0, 10.0, "sdfc",
              "Stribeck extension of eq. (12): breakaway excess k_s*sgn(qd_d)*exp(-(v_hall/v_s)^2), v_hall the Hall edge speed (0: the paper's eq. 12)"),
    FieldSpec("v_s", _F, "rad/s", 1e-4, 10.0, "sdfc", "Stribeck extension: decay speed v_s of the breakaway excess"),
    FieldSpec("a_f", _F, "-", -0.5, 0.5, "sdfc",
              "friction asymmetry extension: friction terms x (1 + a_f*sgn(qd_d)) (0: direction-averaged, the paper)"),
    FieldSpec("gear_stiffness_nm_per_rad", _F, "N*m/rad", 0.0, 1e7, "sdfc",
              "deflection compensation extension: the harmonic drive's torsional stiffness K (a datasheet's one number); "
              "the position setpoint moves by k_t*gear_ratio*k_g*G_k/K, the wind-up under the gravity current (0: off, the paper)"),
    FieldSpec("hall_phase_calibrated", _B, "", None, None, "sdfc",
              "commissioning: hall_phase_sectors was measured (`sdfc tune --hall-calibration`); homing puts the "
              "count at its sector's centre (false: the sector the arm stands in is taken to be at the homing "
              "angle, within half a count)"),
    FieldSpec("hall_phase_sectors", _F, "sector", -3.0, 3.0, "sdfc",
              "commissioning: the Hall sectors' phase to the joint zero, measured against an external reference; the "
              "sector with count n's code is centred on (n + phase) * resolution (used while hall_phase_calibrated)"),
    FieldSpec("posture_q_min_rad", _F, "rad", -10.0, 10.0, "sdfc",
              "posture map extension: the joint angle of its first knot (the map is off while posture_q_max_rad <= this)"),
    FieldSpec("posture_q_max_rad", _F, "rad", -10.0, 10.0, "sdfc", "posture map extension: the joint angle of its last knot"),
    FieldSpec("posture_i_a", _FA, "A", -10.0, 10.0, "sdfc",
              f"posture map extension: {POSTURE_KNOTS} currents at evenly spaced knots, interpolated at q_d and added to "
              "the SDFC current: the quasi-static torque eq. (12) does not know that goes with the joint's own angle "
              "(a cable harness, the shape of a gravity error), identified by `sdfc tune` (all 0: off, the paper)"),
)

SPEC: dict[str, FieldSpec] = {f.name: f for f in SCHEMA}


@dataclass(frozen=True)
class FirmwareConfig:
    """One joint's driver constants. Joint-side angles/velocities, motor-side current/voltage.

    Field meanings, units and ranges: :data:`SCHEMA`. Build with :func:`load`.
    """

    joint: str
    # Table 2
    k_t_nm_per_a: float
    pole_pairs: int
    hall_edges_per_rev: int
    gear_ratio: float
    rated_current_a: float
    bus_voltage_v: float
    max_joint_speed_rad_s: float
    # driver.yaml
    dt_s: float
    motor_resistance_ohm: float
    motor_inductance_h: float
    position_gain_per_s: float
    position_loop_limit_rad_s: float
    velocity_kp_a_per_rad_s: float
    velocity_ki_a_per_rad: float
    current_kp_v_per_a: float
    current_ki_v_per_a_s: float
    velocity_lpf_k_t_hz_per_rad_s: float
    velocity_lpf_min_hz: float
    velocity_lpf_max_hz: float
    servo_lpf_k_t_hz_per_rad_s: float
    servo_lpf_min_hz: float
    servo_lpf_max_hz: float
    current_lpf_k_t_hz_per_rad_s: float
    current_lpf_min_hz: float
    current_lpf_max_hz: float
    edge_timeout_s: float
    filter_velocity_reference: bool
    velocity_feedforward_enabled: bool
    sdfc_enabled: bool
    back_emf_feedforward_enabled: bool
    back_emf_estimate: str
    current_sign_method: str
    current_sign_hysteresis_a: float
    current_observer_tau_s: float
    current_observer_anchor_tau_s: float
    hall_accept_double_step: bool
    hall_error_limit: int
    hall_error_window_ticks: int
    watchdog_ticks: int
    dynamics_stale_ticks: int
    overcurrent_limit_a: float
    overcurrent_ticks: int
    dynamics_extrapolation_enabled: bool
    current_offset_calibration_ticks: int
    current_offset_max_a: float
    final_approach_enabled: bool
    final_approach_in_sector: bool
    final_approach_hold_creep_speed: bool
    final_approach_window_counts: int
    final_approach_settle_ticks: int
    final_approach_ramp_a_per_s: float
    final_approach_ramp_max_a: float
    final_approach_bleed_tau_s: float
    final_approach_creep_rad_s: float
    friction_adapt_rate_per_s: float
    adapt_min_speed_rad_s: float
    adapt_max_accel_rad_s2: float
    friction_scale: float
    friction_scale_limit: float
    gravity_adapt_rate_per_s: float
    gravity_scale: float
    gravity_scale_limit: float
    # eq. (12)
    k_a0: float
    k_a: float
    k_v0: float
    k_v: float
    k_g: float
    k_s: float
    v_s: float
    a_f: float
    gear_stiffness_nm_per_rad: float
    hall_phase_calibrated: bool
    hall_phase_sectors: float
    posture_q_min_rad: float
    posture_q_max_rad: float
    posture_i_a: tuple

    @property
    def posture_map_enabled(self) -> bool:
        """The posture map's term is added (sdfc_enabled, a span and a non-zero knot)."""
        return (self.sdfc_enabled and self.posture_q_max_rad > self.posture_q_min_rad
                and any(v != 0.0 for v in self.posture_i_a))

    @property
    def resolution_rad(self) -> float:
        """Joint angle per Hall edge [rad] = 2*pi / (edges_per_rev * gear_ratio)."""
        return 2.0 * math.pi / (self.hall_edges_per_rev * self.gear_ratio)

    @property
    def k_e_v_s_per_rad(self) -> float:
        """Back-EMF constant [V*s/rad] (motor side) = k_t in SI."""
        return self.k_t_nm_per_a

    def with_changes(self, **changes) -> "FirmwareConfig":
        """A validated copy with some fields changed (ConfigError if any is bad)."""
        cfg = replace(self, **{k: _coerce(self.joint, k, v) for k, v in changes.items()})
        validate(cfg)
        return cfg


def _default_driver_path() -> pathlib.Path:
    """sdfc_driver/config/driver.yaml: the source tree next to this library, else the ament share."""
    src = pathlib.Path(__file__).resolve().parents[3] / "sdfc_driver" / "config" / "driver.yaml"
    if src.is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return pathlib.Path(get_package_share_directory("sdfc_driver")) / "config" / "driver.yaml"
    except Exception:  # noqa: BLE001 - not installed: report the source path as missing
        return src


DEFAULT_DRIVER_PATH = _default_driver_path()


def _coerce(joint: str, name: str, value: Any) -> Any:
    """Type-check one value against its FieldSpec (ints accepted for floats)."""
    spec = SPEC.get(name)
    if spec is None:
        raise ConfigError(f"{joint}: unknown firmware config field {name!r}")
    where = f"{joint}.{name}"
    if spec.kind == _B:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if spec.kind == _S:
        if value not in spec.choices:
            raise ConfigError(f"{where} must be one of {'|'.join(spec.choices)}, got {value!r}")
        return value
    if spec.kind == _FA:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != POSTURE_KNOTS or \
                any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise ConfigError(f"{where} must be a list of {POSTURE_KNOTS} numbers [{spec.unit}], got {value!r}")
        return tuple(float(v) for v in value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where} must be a number [{spec.unit}], got {value!r}")
    if spec.kind == _I:
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(f"{where} must be an integer [{spec.unit}], got {value!r}")
        return int(value)
    return float(value)


def check_field(joint: str, name: str, value: Any) -> Any:
    """Type and range check of one field; returns the coerced value or raises ConfigError."""
    v = _coerce(joint, name, value)
    spec = SPEC[name]
    if spec.kind in (_F, _I):
        if not math.isfinite(v) or not spec.lo <= v <= spec.hi:
            raise ConfigError(f"{joint}.{name} = {value!r} is out of range [{spec.lo:g}, {spec.hi:g}] {spec.unit}")
    elif spec.kind == _FA:
        for n, x in enumerate(v):
            if not math.isfinite(x) or not spec.lo <= x <= spec.hi:
                raise ConfigError(f"{joint}.{name}[{n}] = {x!r} is out of range [{spec.lo:g}, {spec.hi:g}] {spec.unit}")
    return v


def validate(cfg: FirmwareConfig) -> None:
    """Range of every field and the cross-field rules; ConfigError names the first bad one."""
    j = cfg.joint
    for spec in SCHEMA:
        check_field(j, spec.name, getattr(cfg, spec.name))
    nyquist = 0.5 / cfg.dt_s
    for f in ("velocity", "servo", "current"):
        lo, hi = getattr(cfg, f"{f}_lpf_min_hz"), getattr(cfg, f"{f}_lpf_max_hz")
        if lo > hi:
            raise ConfigError(f"{j}.{f}_lpf_min_hz = {lo:g} must be <= {f}_lpf_max_hz = {hi:g} Hz")
        if hi >= nyquist:
            raise ConfigError(f"{j}.{f}_lpf_max_hz = {hi:g} must be below the Nyquist frequency {nyquist:g} Hz")
    if cfg.hall_edges_per_rev != 6 * cfg.pole_pairs:
        raise ConfigError(f"{j}.hall_edges_per_rev = {cfg.hall_edges_per_rev} must be 6 * pole_pairs = {6 * cfg.pole_pairs}")
    if cfg.final_approach_ramp_max_a > cfg.rated_current_a:
        raise ConfigError(f"{j}.final_approach_ramp_max_a = {cfg.final_approach_ramp_max_a:g} must be <= "
                          f"rated_current_a = {cfg.rated_current_a:g} A")
    if abs(cfg.friction_scale - 1.0) > cfg.friction_scale_limit + 1e-12:
        raise ConfigError(f"{j}.friction_scale = {cfg.friction_scale:g} must be within 1 +- friction_scale_limit = "
                          f"{cfg.friction_scale_limit:g}")
    if abs(cfg.gravity_scale - 1.0) > cfg.gravity_scale_limit + 1e-12:
        raise ConfigError(f"{j}.gravity_scale = {cfg.gravity_scale:g} must be within 1 +- gravity_scale_limit = "
                          f"{cfg.gravity_scale_limit:g}")
    if cfg.edge_timeout_s < cfg.dt_s:
        raise ConfigError(f"{j}.edge_timeout_s = {cfg.edge_timeout_s:g} must be >= dt_s = {cfg.dt_s:g} s")


def read_driver_yaml(path=None) -> dict[str, dict[str, Any]]:
    """driver.yaml's ``defaults`` and per-joint sections (ROS params-file layout ``/**: ros__parameters``)."""
    path = pathlib.Path(path or DEFAULT_DRIVER_PATH)
    data = description.read_yaml(path)
    params = data.get("/**", {}).get("ros__parameters") if isinstance(data.get("/**"), dict) else None
    if not isinstance(params, dict):
        raise DescriptionError(path, "/**.ros__parameters", "missing (driver.yaml is a ROS 2 params file)")
    out = {}
    for section in ("defaults",) + description.JOINTS:
        sec = params.get(section, {})
        if not isinstance(sec, dict):
            raise DescriptionError(path, f"/**.ros__parameters.{section}", "must be a mapping")
        for k in sec:
            if k not in SPEC or SPEC[k].source == "motors":
                raise DescriptionError(path, f"/**.ros__parameters.{section}.{k}",
                                       "unknown firmware field (or a Table 2 value, which comes from motors.yaml)")
        out[section] = dict(sec)
    return out


def hall_phase_fields(phase_sectors: float | None) -> dict:
    """The gains column ``hall_phase_sectors`` [sector; None: not measured] as the firmware's two
    fields ``hall_phase_calibrated`` / ``hall_phase_sectors``."""
    return {"hall_phase_calibrated": phase_sectors is not None,
            "hall_phase_sectors": 0.0 if phase_sectors is None else float(phase_sectors)}


def load(joint: str, overrides: Mapping[str, Any] | None = None, gains_path=None,
         driver_path=None, motors_path=None) -> FirmwareConfig:
    """The validated FirmwareConfig of ``joint`` ('J1'..'J7'); see the module docstring for the merge order."""
    if joint not in description.JOINTS:
        raise ConfigError(f"unknown joint {joint!r}; expected one of {', '.join(description.JOINTS)}")
    motor = description.load_motors(motors_path)[joint]
    values: dict[str, Any] = {
        "k_t_nm_per_a": motor.k_t, "pole_pairs": motor.pole_pairs,
        "hall_edges_per_rev": motor.hall_edges_per_rev, "gear_ratio": motor.gear_ratio,
        "rated_current_a": motor.rated_current_a, "bus_voltage_v": motor.voltage_v,
        "max_joint_speed_rad_s": motor.max_joint_speed_rad_s,
    }
    driver = read_driver_yaml(driver_path)
    values.update(driver["defaults"])
    values.update(driver[joint])
    gains = (description.load_sdfc_gains(gains_path) if gains_path else description.gains_from_table6())[joint]
    values.update(k_a0=gains.k_a0, k_a=gains.k_a, k_v0=gains.k_v0, k_v=gains.k_v, k_g=gains.k_g,
                  k_s=gains.k_s, v_s=gains.v_s, a_f=gains.a_f, gear_stiffness_nm_per_rad=gains.gear_stiffness_nm_per_rad,
                  **hall_phase_fields(gains.hall_phase_sectors),
                  posture_q_min_rad=gains.posture_q_min_rad, posture_q_max_rad=gains.posture_q_max_rad,
                  posture_i_a=gains.posture_i_a)
    values.update(overrides or {})
    names = {f.name for f in fields(FirmwareConfig)} - {"joint"}
    missing = sorted(names - values.keys())
    if missing:
        raise ConfigError(f"{joint}: no value for {', '.join(missing)} (driver.yaml defaults or the joint's section)")
    unknown = sorted(values.keys() - names)
    if unknown:
        raise ConfigError(f"{joint}: unknown firmware config field(s) {', '.join(unknown)}")
    cfg = FirmwareConfig(joint=joint, **{k: _coerce(joint, k, v) for k, v in values.items()})
    validate(cfg)
    return cfg


def schema_markdown() -> str:
    """The per-joint parameter table of the driver README, generated from SCHEMA (never hand-copied)."""
    rows = ["| field | type | unit | range | source | meaning |", "| --- | --- | --- | --- | --- | --- |"]
    for s in SCHEMA:
        if s.kind in (_F, _I):
            rng = f"[{s.lo:g}, {s.hi:g}]"
        elif s.kind == _FA:
            rng = f"{POSTURE_KNOTS} x [{s.lo:g}, {s.hi:g}]"
        elif s.kind == _S:
            rng = " \\| ".join(s.choices)
        else:
            rng = "true \\| false"
        src = {"motors": "Table 2 (read-only)", "driver": "driver.yaml", "sdfc": "SDFC gains"}[s.source]
        if s.name == "dt_s":
            src = "driver.yaml (read-only)"
        desc = s.description.replace("|", "\\|")
        rows.append(f"| `{s.name}` | {s.kind} | {s.unit or '-'} | {rng} | {src} | {desc} |")
    return "\n".join(rows) + "\n"
