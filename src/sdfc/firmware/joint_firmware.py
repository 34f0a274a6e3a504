"""JointFirmware: one joint's driver interrupt (Figures 2 and 9), one :meth:`tick` per 1 ms.

Signal flow of one tick (joint-side angles/velocities [rad], [rad/s]; motor current [A],
voltage [V]):

1. Hall: code -> sector -> signed count; q_hall = count * resolution + origin (hall.py); edge-timing velocity.
2. Setpoint (q_d, qd_d, qdd_d) or, when missing, the last one extrapolated (q_d += qd_d*dt);
   after ``watchdog_ticks`` missing ticks: hold the Hall position of that moment, qd_d = qdd_d = 0.
3. Velocity feedback LPF with the adaptive cut-off of eq. (2), f_c = k_T * |qd_d|.
4. Current: magnitude from the sensor, sign by ``current_sign_method`` (voltage | model | hybrid,
   see current_sign.py), then the current-feedback LPF.
5. Protections: Hall fault, over-current -> latched fault (duty 0 until :meth:`reset`).
6. SDFC current, eq. (12), with qd_d, qdd_d from the command stream and M_k, G_k from
   :meth:`set_dynamics` (hybrid approach (c)); or an external feedforward ``i_ff_a``.
7. Position P (gain [1/s]) + velocity feedforward qd_d (section 2.2) -> velocity reference,
   filtered like the measured velocity (``filter_velocity_reference``) -> velocity PI ->
   servo-output LPF -> I_servo (or the final-approach stage's current, final_approach.py).
8. I_total = I_servo + I_sdfc, clipped to the rated current.
   8a. (extension, ``friction_adapt_rate_per_s`` / ``gravity_adapt_rate_per_s`` > 0) the friction
   scale lambda of step 6's friction terms and the gravity scale mu of its gravity term follow
   I_servo while the command is at a steady speed (in-service adaptation).
9. Current PI on the signed, filtered measured current + voltage feedforward
   R*I_total + k_e*w_motor_est -> V, clipped to +-V_bus -> duty = V / V_bus.

All integrators have output limits and conditional-integration anti-windup (pi.py).
Everything on the hot path is plain Python floats; no numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from sdfc.errors import FirmwareError
from sdfc.firmware.compensator import friction_current_a, posture_current_a, sdfc_current_a
from sdfc.firmware.config import FirmwareConfig, validate
from sdfc.firmware.current_sign import VoltageSign, WindingObserver
from sdfc.firmware.final_approach import HOLD, TRACK, FinalApproach
from sdfc.firmware.hall import EdgeVelocity, HallDecoder
from sdfc.firmware.lpf import AdaptiveLowPass
from sdfc.firmware.pi import PI
from sdfc.firmware.protections import CommandWatchdog, OvercurrentMonitor
from sdfc.firmware.status import Fault, Status

_isfinite = math.isfinite

# status bits as plain ints on the hot path
_NOT_HOMED = int(Status.NOT_HOMED)
_CALIBRATING = int(Status.CALIBRATING)
_SETPOINT_MISSING = int(Status.SETPOINT_MISSING)
_WATCHDOG = int(Status.WATCHDOG)
_DYNAMICS_STALE = int(Status.DYNAMICS_STALE)
_HALL_INVALID = int(Status.HALL_INVALID)
_HALL_JUMP = int(Status.HALL_JUMP)
_CURRENT_LIMIT = int(Status.CURRENT_LIMIT)
_VOLTAGE_LIMIT = int(Status.VOLTAGE_LIMIT)
_FINAL_APPROACH = int(Status.FINAL_APPROACH)
_HOLDING = int(Status.HOLDING)
_OVERCURRENT_WARN = int(Status.OVERCURRENT_WARN)
_FAULT = int(Status.FAULT)


@dataclass(slots=True)
class TickOutput:
    """What one tick produced. duty in [-1, 1]; currents motor-side [A]; q, qd joint-side."""

    duty: float
    i_servo_a: float       # servo (cascade) current I_servo
    i_sdfc_a: float        # compensator current I_sdfc, eq. (12) (or the external feedforward)
    i_total_a: float       # I_total = I_servo + I_sdfc after the rated-current clip
    i_measured_a: float    # sensor magnitude with the inferred sign (before the LPF)
    i_filtered_a: float    # the current loop's feedback (after the LPF)
    q_hall_rad: float      # Hall position
    qd_filtered_rad_s: float  # filtered velocity estimate
    voltage_v: float       # applied voltage V = duty * V_bus
    status: int            # Status bits
    fault: int             # Fault code, 0 = none


class JointFirmware:
    """One joint's driver firmware; see the module docstring for the signal flow."""

    def __init__(self, cfg: FirmwareConfig):
        validate(cfg)
        self.cfg = cfg
        dt = cfg.dt_s
        self.hall = HallDecoder(cfg.resolution_rad, dt, cfg.hall_accept_double_step,
                                cfg.hall_error_limit, cfg.hall_error_window_ticks)
        self.edge_velocity = EdgeVelocity(cfg.resolution_rad, dt, cfg.edge_timeout_s)
        self.velocity_lpf = AdaptiveLowPass(cfg.velocity_lpf_k_t_hz_per_rad_s, cfg.velocity_lpf_min_hz,
                                            cfg.velocity_lpf_max_hz, dt)
        self.reference_lpf = AdaptiveLowPass(cfg.velocity_lpf_k_t_hz_per_rad_s, cfg.velocity_lpf_min_hz,
                                             cfg.velocity_lpf_max_hz, dt)
        self.servo_lpf = AdaptiveLowPass(cfg.servo_lpf_k_t_hz_per_rad_s, cfg.servo_lpf_min_hz,
                                         cfg.servo_lpf_max_hz, dt)
        self.current_lpf = AdaptiveLowPass(cfg.current_lpf_k_t_hz_per_rad_s, cfg.current_lpf_min_hz,
                                           cfg.current_lpf_max_hz, dt)
        self.voltage_sign = VoltageSign()
        self.winding = WindingObserver(cfg.motor_resistance_ohm, cfg.motor_inductance_h, cfg.k_e_v_s_per_rad,
                                    dt, cfg.current_sign_hysteresis_a, cfg.current_observer_tau_s,
                                        cfg.current_observer_anchor_tau_s)
        self.velocity_pi = PI(cfg.velocity_kp_a_per_rad_s, cfg.velocity_ki_a_per_rad, dt)
        self.current_pi = PI(cfg.current_kp_v_per_a, cfg.current_ki_v_per_a_s, dt)
        self.final_approach = FinalApproach(cfg.final_approach_window_counts, cfg.final_approach_settle_ticks,
                                            cfg.final_approach_ramp_a_per_s, cfg.final_approach_ramp_max_a,
                                            cfg.final_approach_bleed_tau_s, dt, cfg.final_approach_creep_rad_s)
        self.watchdog = CommandWatchdog(cfg.watchdog_ticks)
        self.overcurrent = OvercurrentMonitor(cfg.overcurrent_limit_a, cfg.overcurrent_ticks)
        self.homed = False
        self._dM = self._dG = 0.0
        self._cal_left = 0
        self.current_offset_a = 0.0
        self.offset_calibration_rejected = False
        self.fault = Fault.NONE
        self.ticks = 0
        self.M_k = 0
        self.G_k = 0
        self.dynamics_age_ticks = 0
        self.dynamics_updates = 0
        self.status = _NOT_HOMED
        self._sp = (0.0, 0.0, 0.0)     # last fresh setpoint
        self._sp_age = 0               # ticks since the last fresh setpoint
        self._hold_q = 0.0             # watchdog hold position
        self._rest_ticks = 0
        self._v_applied = 0.0          # voltage applied over the last tick [V]
        self._i_total = 0.0            # last I_total [A]
        self._i_servo = 0.0            # last I_servo [A]
        self.last: TickOutput | None = None
        self.friction_scale = cfg.friction_scale   # lambda: the in-service friction adaptation's state
        self.friction_adapt_ticks = 0              # ticks that updated lambda
        self.gravity_scale = cfg.gravity_scale     # mu: the in-service gravity adaptation's state
        self.gravity_adapt_ticks = 0               # ticks that updated mu
        self._apply_config(cfg)

    # --- configuration --------------------------------------------------------------------
    def configure(self, cfg: FirmwareConfig) -> None:
        """Apply new gains/filters/limits at run time; the state (position, integrators) is kept.

        The joint and the Table 2 data cannot change (they define the Hall count).
        """
        validate(cfg)
        old = self.cfg
        for name in ("joint", "pole_pairs", "hall_edges_per_rev", "gear_ratio", "dt_s"):
            if getattr(cfg, name) != getattr(old, name):
                raise FirmwareError(f"{old.joint}: {name} cannot change at run time "
                                    f"({getattr(old, name)!r} -> {getattr(cfg, name)!r})")
        self.cfg = cfg
        self.hall.accept_double_step = cfg.hall_accept_double_step
        self.hall.error_limit = cfg.hall_error_limit
        self.hall.error_window_ticks = cfg.hall_error_window_ticks
        self.edge_velocity.timeout_s = cfg.edge_timeout_s
        self.velocity_lpf.configure(cfg.velocity_lpf_k_t_hz_per_rad_s, cfg.velocity_lpf_min_hz, cfg.velocity_lpf_max_hz)
        self.reference_lpf.configure(cfg.velocity_lpf_k_t_hz_per_rad_s, cfg.velocity_lpf_min_hz, cfg.velocity_lpf_max_hz)
        self.servo_lpf.configure(cfg.servo_lpf_k_t_hz_per_rad_s, cfg.servo_lpf_min_hz, cfg.servo_lpf_max_hz)
        self.current_lpf.configure(cfg.current_lpf_k_t_hz_per_rad_s, cfg.current_lpf_min_hz, cfg.current_lpf_max_hz)
        self.winding.configure(cfg.motor_resistance_ohm, cfg.motor_inductance_h, cfg.k_e_v_s_per_rad,
                                  cfg.dt_s, cfg.current_sign_hysteresis_a, cfg.current_observer_tau_s,
                              cfg.current_observer_anchor_tau_s)
        self.velocity_pi.kp, self.velocity_pi.ki = cfg.velocity_kp_a_per_rad_s, cfg.velocity_ki_a_per_rad
        self.current_pi.kp, self.current_pi.ki = cfg.current_kp_v_per_a, cfg.current_ki_v_per_a_s
        self.final_approach.configure(cfg.final_approach_window_counts, cfg.final_approach_settle_ticks,
                                      cfg.final_approach_ramp_a_per_s, cfg.final_approach_ramp_max_a,
                                      cfg.final_approach_bleed_tau_s, cfg.dt_s, cfg.final_approach_creep_rad_s)
        if not cfg.final_approach_enabled and self.final_approach.state != TRACK:
            self.velocity_pi.reset(self._i_servo)
            self.final_approach.reset()
        self.watchdog.timeout_ticks = cfg.watchdog_ticks
        self.overcurrent.limit_a, self.overcurrent.ticks = cfg.overcurrent_limit_a, cfg.overcurrent_ticks
        if cfg.friction_scale != old.friction_scale:   # a new scale given; else what was learned stays
            self.friction_scale = cfg.friction_scale
        if cfg.gravity_scale != old.gravity_scale:
            self.gravity_scale = cfg.gravity_scale
        self._apply_config(cfg)

    def _apply_config(self, cfg: FirmwareConfig) -> None:
        """Hot-path copies of the constants."""
        self._res = cfg.resolution_rad
        self._dt = cfg.dt_s
        self._kp_pos = cfg.position_gain_per_s
        self._pos_lim = cfg.position_loop_limit_rad_s
        self._i_rated = cfg.rated_current_a
        self._v_bus = cfg.bus_voltage_v
        self._r = cfg.motor_resistance_ohm
        self._k_e_gear = cfg.k_e_v_s_per_rad * cfg.gear_ratio  # V per joint rad/s
        self._gear = cfg.gear_ratio
        self._model_sign = cfg.current_sign_method == "model"
        self._hybrid_sign = cfg.current_sign_method == "hybrid"
        self._observer_emf = cfg.back_emf_estimate == "observer"
        self._gains = (cfg.k_a0, cfg.k_a, cfg.k_v0, cfg.k_v, cfg.k_g, cfg.k_s, cfg.v_s, cfg.a_f)
        self._creep = cfg.final_approach_creep_rad_s
        self._extrapolate = cfg.dynamics_extrapolation_enabled
        # deflection compensation [rad per G_k count]: k_t r k_g / K (0: off)
        k = cfg.gear_stiffness_nm_per_rad
        self._defl_per_g = cfg.k_t_nm_per_a * cfg.gear_ratio * cfg.k_g / k if k > 0.0 and cfg.sdfc_enabled else 0.0
        # the posture map extension (None: off)
        self._posture = ((cfg.posture_q_min_rad, cfg.posture_q_max_rad, cfg.posture_i_a)
                         if cfg.posture_map_enabled else None)
        # the in-service adaptation extension (None: off): the rates of lambda and mu, the speed floor,
        # the acceleration ceiling, lambda's bounds, mu's bounds
        on = cfg.friction_adapt_rate_per_s > 0.0 or cfg.gravity_adapt_rate_per_s > 0.0
        mu_lo = 1.0 - cfg.gravity_scale_limit
        self._adapt = ((cfg.friction_adapt_rate_per_s, cfg.gravity_adapt_rate_per_s, cfg.adapt_min_speed_rad_s,
                        cfg.adapt_max_accel_rad_s2, 1.0 - cfg.friction_scale_limit, 1.0 + cfg.friction_scale_limit,
                        mu_lo if mu_lo > 0.0 else 0.0, 1.0 + cfg.gravity_scale_limit)
                       if on and cfg.sdfc_enabled else None)

    # --- commands from outside the interrupt ---------------------------------------------------
    def home(self, q0_rad: float, hall_code: int, on_grid: bool = False) -> None:
        """Homing reference at power-up: the Hall count nearest q0 [rad] that matches ``hall_code``,
        at q0 (or, ``on_grid``, at its grid point; with a commissioned Hall phase, at its sector's
        centre; HallDecoder.home)."""
        self.hall.home(q0_rad, hall_code, on_grid,
                       self.cfg.hall_phase_sectors if self.cfg.hall_phase_calibrated else None)
        self.homed = True
        # current-sensor offset: measured with the bridge off (duty 0) for a few ticks, as a
        # driver does at power-up; subtracted from every reading afterwards
        self._cal_left = self.cfg.current_offset_calibration_ticks
        self._cal_sum = 0.0
        self._cal_n = 0
        self._cal_moved = False
        self.current_offset_a = 0.0
        self.offset_calibration_rejected = False
        q = self.hall.count * self._res + self.hall.origin_rad
        self._sp = (q, 0.0, 0.0)
        self._hold_q = q
        self.edge_velocity.reset()

    def set_dynamics(self, M_k: int, G_k: int) -> None:
        """Normalised M_k, G_k (integers, clipped to [-100, 100]) from the kinematics node (section 4.1)."""
        M_k = max(-100, min(100, int(round(M_k))))
        G_k = max(-100, min(100, int(round(G_k))))
        gap = self.dynamics_age_ticks
        if self.dynamics_updates and 0 < gap <= 2 * self.cfg.dynamics_stale_ticks:
            # slopes per tick for the optional extrapolation between 50 Hz updates
            self._dM = (M_k - self.M_k) / gap
            self._dG = (G_k - self.G_k) / gap
        else:
            self._dM = self._dG = 0.0
        self.M_k, self.G_k = M_k, G_k
        self.dynamics_age_ticks = 0
        self.dynamics_updates += 1

    def reset(self) -> None:
        """Leave the fault state: integrators, filters of the loops and error counters cleared.

        The Hall count is kept (re-home with :meth:`home` if it is in doubt); the joint holds its
        Hall position until a fresh setpoint arrives.
        """
        self.fault = Fault.NONE
        self.hall.clear_errors()
        self.overcurrent.reset()
        self._reset_loops()
        q = self.hall.count * self._res + self.hall.origin_rad
        self._hold_q = q
        self._sp = (q, 0.0, 0.0)
        self.watchdog.fired = True  # hold here until a fresh setpoint

    def _reset_loops(self) -> None:
        self.velocity_pi.reset()
        self.current_pi.reset()
        self.servo_lpf.y = 0.0
        self.current_lpf.y = 0.0
        self.reference_lpf.y = 0.0
        self.final_approach.reset()
        self.voltage_sign.reset()
        self.winding.reset(self.edge_velocity.v_rad_s * self._gear)
        self._v_applied = 0.0
        self._i_total = 0.0
        self._i_servo = 0.0

    @property
    def q_hall_rad(self) -> float:
        """Hall position [rad] (count * resolution + origin, HallDecoder.home)."""
        return self.hall.count * self._res + self.hall.origin_rad

    def counters(self) -> dict[str, int]:
        """Event counters for diagnostics."""
        return {"ticks": self.ticks, "hall_invalid": self.hall.invalid_count, "hall_jumps": self.hall.jump_count,
                "hall_double_steps": self.hall.double_step_count, "hall_gap_steps": self.hall.gap_steps, "watchdog_events": self.watchdog.events,
                "dynamics_updates": self.dynamics_updates, "final_approach_arrivals": self.final_approach.arrivals,
                "friction_adapt_ticks": self.friction_adapt_ticks, "gravity_adapt_ticks": self.gravity_adapt_ticks}

    # --- the 1 ms interrupt ------------------------------------------------------------------
    def tick(self, hall_code: int, current_a: float, q_d: float | None, qd_d: float | None,
             qdd_d: float | None, i_ff_a: float | None = None, elapsed_ticks: int = 1,
             missed_hall_codes: Sequence[int] = ()) -> TickOutput:
        """One interrupt: sensors (Hall code 0..7, current magnitude [A]) and setpoints -> duty.

        ``q_d`` [rad], ``qd_d`` [rad/s], ``qdd_d`` [rad/s^2] may be None (no fresh command).
        ``i_ff_a`` [A], if given, replaces the SDFC current (an external current feedforward).
        ``elapsed_ticks`` > 1: this call follows ticks an emulated driver missed (real time, late):
        the Hall decoder counts the sectors passed meanwhile instead of flagging a jump
        (HallDecoder.update); the real FPGA samples every tick and never passes it.
        ``missed_hall_codes``: the Hall codes of the missed ticks, oldest first, as the wiring
        harness keeps them (its Hall history): decoded tick by tick before this tick's code, as the
        FPGA's edge logic would have seen them, so lateness costs no Hall count; ``elapsed_ticks``
        then counts the ticks before the first of them that no history covers (1: none).
        """
        cfg = self.cfg
        self.ticks += 1
        if not self.homed:
            out = TickOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, _NOT_HOMED, 0)
            self.last = out
            return out
        if self._cal_left > 0:
            self._cal_left -= 1
            self._cal_sum += current_a
            self._cal_n += 1
            count0 = self.hall.count
            for code in missed_hall_codes:
                self.hall.update(code, 0.0)
            self.hall.update(hall_code, 0.0)
            if self.hall.count != count0:
                self._cal_moved = True
            if self._cal_left == 0:
                offset = self._cal_sum / self._cal_n
                # plausible only if the joint stood still (a falling joint drives current through
                # the shorted bridge) and the reading is within a sensor's offset range
                if not self._cal_moved and offset <= self.cfg.current_offset_max_a:
                    self.current_offset_a = offset
                else:
                    self.current_offset_a = 0.0
                    self.offset_calibration_rejected = True
            q = self.hall.count * self._res + self.hall.origin_rad
            out = TickOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q, 0.0, 0.0, _CALIBRATING, 0)
            self.last = out
            return out
        current_a -= self.current_offset_a
        if current_a < 0.0:
            current_a = 0.0
        status = 0
        dt = self._dt

        # 1. Hall position and edge velocity
        hall = self.hall
        ev = self.edge_velocity
        for code in missed_hall_codes:       # the ticks this driver was late for, from the history
            steps = hall.update(code, ev.v_rad_s, elapsed_ticks)
            elapsed_ticks = 1
            if hall.invalid:
                status |= _HALL_INVALID
            elif hall.jump:
                status |= _HALL_JUMP
            ev.update(steps)
        steps = hall.update(hall_code, ev.v_rad_s, elapsed_ticks)
        if hall.invalid:
            status |= _HALL_INVALID
        elif hall.jump:
            status |= _HALL_JUMP
        v_edge = ev.update(steps)
        count = hall.count
        q_hall = count * self._res + hall.origin_rad

        # 2. setpoint, watchdog
        fresh = (q_d is not None and qd_d is not None and qdd_d is not None
                 and _isfinite(q_d) and _isfinite(qd_d) and _isfinite(qdd_d))
        fired = self.watchdog.update(fresh)
        if fresh:
            self._sp = (q_d, qd_d, qdd_d)
            self._sp_age = 0
        else:
            status |= _SETPOINT_MISSING
            if fired:
                self._hold_q = q_hall
            if self.watchdog.fired:
                status |= _WATCHDOG
                q_d, qd_d, qdd_d = self._hold_q, 0.0, 0.0
            else:  # short gap: extrapolate the last command
                self._sp_age += 1
                q_d = self._sp[0] + self._sp[1] * self._sp_age * dt
                qd_d, qdd_d = self._sp[1], 0.0
        if self._defl_per_g != 0.0 and not self.watchdog.fired:
            # extension: the link is the command; the Hall sensors see the motor, ahead of it by the
            # gear's wind-up under the gravity current k_g G_k: command that much further
            q_d = q_d + self._defl_per_g * self.G_k
        v_abs = qd_d if qd_d >= 0.0 else -qd_d
        self._rest_ticks = self._rest_ticks + 1 if (qd_d == 0.0 and qdd_d == 0.0) else 0

        self.dynamics_age_ticks += 1
        if self.dynamics_age_ticks > cfg.dynamics_stale_ticks:
            status |= _DYNAMICS_STALE

        # 3. velocity feedback LPF, eq. (2)
        qd_f = self.velocity_lpf.update(v_edge, v_abs)

        # 4. signed current measurement and its LPF
        winding = self.winding
        w_lo, w_hi = self.edge_velocity.speed_interval_rad_s()
        k_e_gear = self._k_e_gear
        winding.predict(self._v_applied, k_e_gear * w_lo, k_e_gear * w_hi, k_e_gear * v_edge, qdd_d * self._gear)
        if self._hybrid_sign:
            sign = winding.hybrid_sign(current_a, self._i_total)
        elif self._model_sign:
            sign = winding.model_sign(current_a, self._i_total)
        else:
            sign = self.voltage_sign.update(self._v_applied)
        i_meas = sign * current_a
        winding.correct(self._v_applied, i_meas)
        i_f = self.current_lpf.update(i_meas, v_abs)

        # 5. protections
        if self.overcurrent.update(current_a):
            self.fault = Fault.OVERCURRENT
        elif self.overcurrent.over:
            status |= _OVERCURRENT_WARN
        if hall.fault and not self.fault:
            self.fault = Fault.HALL
        if self.fault:
            self._reset_loops()
            out = TickOutput(0.0, 0.0, 0.0, 0.0, i_meas, i_f, q_hall, qd_f, 0.0, status | _FAULT, int(self.fault))
            self.status = out.status
            self.last = out
            return out

        # 6. SDFC, eq. (12) (hybrid approach (c): qd_d, qdd_d from the commands)
        g1 = 0.0       # the gravity term at mu = 1 [A] (step 8a's regressor)
        g_used = 0.0   # the G_k it used
        if i_ff_a is not None:
            i_sdfc = i_ff_a
        elif cfg.sdfc_enabled:
            k_a0, k_a, k_v0, k_v, k_g, k_s, v_s, a_f = self._gains
            M_k, G_k = self.M_k, self.G_k
            if self._extrapolate and qd_d != 0.0:
                # extension: M_k, G_k are 20 ms apart and one tick late; while the joint is
                # commanded to move, continue their last slope (bounded to the normalised range)
                age = self.dynamics_age_ticks
                M_k += self._dM * age
                G_k += self._dG * age
                M_k = 100.0 if M_k > 100.0 else (-100.0 if M_k < -100.0 else M_k)
                G_k = 100.0 if G_k > 100.0 else (-100.0 if G_k < -100.0 else G_k)
            i_sdfc = sdfc_current_a(k_a0, k_a, k_v0, k_v, k_g, M_k, G_k, qd_d, qdd_d, k_s, v_s, v_edge, a_f,
                                    self.friction_scale, self.gravity_scale)
            g1 = k_g * G_k
            g_used = G_k
            if self._posture is not None:   # extension: the posture map at the setpoint
                i_sdfc += posture_current_a(q_d, *self._posture)
        else:
            i_sdfc = 0.0

        # 7. position P + velocity feedforward -> velocity PI -> servo LPF
        i_rated = self._i_rated
        hi = i_rated - i_sdfc
        hi = 0.0 if hi < 0.0 else (i_rated if hi > i_rated else hi)
        lo = -i_rated - i_sdfc
        lo = 0.0 if lo > 0.0 else (-i_rated if lo < -i_rated else lo)
        fa_state = TRACK
        if cfg.final_approach_enabled:
            fa = self.final_approach
            x_counts = (q_d - hall.origin_rad) / self._res
            target = round(x_counts)
            err_counts = target - count
            was = fa.state
            creep_ff = 0.0
            creep_interval = 0
            if cfg.sdfc_enabled:  # the friction the SDFC knows (eq. 12 + its Stribeck extension)
                k_a0, k_a, k_v0, k_v, k_g, k_s, v_s, a_f = self._gains
                x = v_edge / v_s
                # creep speed: the position gain on the remaining error, between the creep
                # speed and 10x it, so a far-off joint comes back quickly and the last counts slowly
                v_c = self._kp_pos * abs(err_counts) * self._res
                v_c = self._creep if v_c < self._creep else (10.0 * self._creep if v_c > 10.0 * self._creep else v_c)
                creep_ff = ((k_v0 + k_s * math.exp(-x * x) + k_v * v_c) * (1.0 + a_f * (1 if err_counts > 0 else -1))
                            * self.friction_scale)
                if cfg.final_approach_hold_creep_speed:
                    creep_interval = int(self._res / (v_c * dt))   # the creep speed as an edge interval
            ve = v_edge if v_edge >= 0.0 else -v_edge
            interval = int(self._res / (ve * dt)) if ve > 0.0 else 0
            frac = x_counts - target if cfg.final_approach_in_sector else 0.0   # the target's place in its sector
            fa_state = fa.update(self._rest_ticks, err_counts, self._i_servo, creep_ff, interval, frac, creep_interval)
            if fa_state == TRACK and was != TRACK:
                # back to the cascade with a clean integrator: the stage's current is creep
                # friction feedforward (plus its ramp), which the SDFC supplies itself once the
                # setpoint moves; seeding the integrator with it would push the joint twice
                self.velocity_pi.reset(0.0)
                self.servo_lpf.y = 0.0
        v_ref = self._kp_pos * (q_d - q_hall)
        lim = self._pos_lim
        v_ref = lim if v_ref > lim else (-lim if v_ref < -lim else v_ref)
        if cfg.velocity_feedforward_enabled:
            v_ref += qd_d  # section 2.2
        if cfg.filter_velocity_reference:
            v_ref = self.reference_lpf.update(v_ref, v_abs)
        if fa_state == TRACK:
            u = self.velocity_pi.update(v_ref - qd_f, lo, hi)
            i_servo = self.servo_lpf.update(u, v_abs)
        else:
            i_servo = self.final_approach.current_a
            i_servo = hi if i_servo > hi else (lo if i_servo < lo else i_servo)
            self.servo_lpf.y = i_servo
            status |= _HOLDING if fa_state == HOLD else _FINAL_APPROACH

        # 8. total current, clipped to the rated current
        i_total = i_servo + i_sdfc
        if i_total > i_rated:
            i_total = i_rated
            status |= _CURRENT_LIMIT
        elif i_total < -i_rated:
            i_total = -i_rated
            status |= _CURRENT_LIMIT

        # 8a. extension: in-service adaptation. While the joint is commanded at a steady speed, what
        # the servo loop adds is mostly what the SDFC misses of friction and gravity (no inertia error
        # at constant speed): I_servo ~ (lambda* - lambda) phi_f + (mu* - mu) phi_g, phi_f the friction
        # terms and phi_g the gravity term at scale 1. Each scale moves by rate * dt * I_servo / phi
        # (its own regressor: the two differ by 100x in size on the wrist joints), within its bounds;
        # mu only where gravity is a fifth of its normalised range or more (|G_k| >= 20). phi_f changes
        # sign with the direction and phi_g does not, so over moves both ways across the same angles
        # what each scale took of the other's error cancels (a cable's error, in neither, too). An
        # estimate, not a gain: it changes what the feedforward supplies, not how stiff the joint is.
        ad = self._adapt
        if ad is not None and fresh and i_ff_a is None and fa_state == TRACK and v_abs >= ad[2] \
                and -ad[3] <= qdd_d <= ad[3] and not status & _CURRENT_LIMIT:
            if ad[0] > 0.0:
                k_a0, k_a, k_v0, k_v, k_g, k_s, v_s, a_f = self._gains
                phi_f = friction_current_a(k_v0, k_v, qd_d, k_s, v_s, v_edge, a_f)
                if phi_f > 1e-3 or phi_f < -1e-3:
                    lam = self.friction_scale + ad[0] * dt * i_servo / phi_f
                    self.friction_scale = ad[4] if lam < ad[4] else (ad[5] if lam > ad[5] else lam)
                    self.friction_adapt_ticks += 1
            if ad[1] > 0.0 and (g_used >= 20.0 or g_used <= -20.0) and (g1 > 1e-4 or g1 < -1e-4):
                mu = self.gravity_scale + ad[1] * dt * i_servo / g1
                self.gravity_scale = ad[6] if mu < ad[6] else (ad[7] if mu > ad[7] else mu)
                self.gravity_adapt_ticks += 1

        # 9. current PI + resistive and back-EMF voltage feedforward -> duty
        v_bus = self._v_bus
        if cfg.back_emf_feedforward_enabled:
            e_ff = winding.e_hat if self._observer_emf else self._k_e_gear * qd_f
            v_ff = self._r * i_total + e_ff
        else:
            v_ff = 0.0
        v = v_ff + self.current_pi.update(i_total - i_f, -v_bus - v_ff, v_bus - v_ff)
        if v >= v_bus:
            v = v_bus
            status |= _VOLTAGE_LIMIT
        elif v <= -v_bus:
            v = -v_bus
            status |= _VOLTAGE_LIMIT
        self._v_applied = v
        self._i_total = i_total
        self._i_servo = i_servo
        out = TickOutput(v / v_bus, i_servo, i_sdfc, i_total, i_meas, i_f, q_hall, qd_f, v, status, 0)
        self.status = status
        self.last = out
        return out
