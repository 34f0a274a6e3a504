/* Compiled joint firmware: the plain C API of sdfc.firmware.joint_firmware.JointFirmware.
 *
 * One sdfc_fw is one joint's driver firmware (its configuration constants and all its state),
 * one sdfc_fw_tick() one 1 ms interrupt. The Python code (joint_firmware.py and its blocks) is the
 * reference; these functions give bit-identical results (same doubles, same operations in the same
 * order; see sdfc/firmware/kernel.py for the why and the build flags). They use no Python API, so a
 * caller may run them without the GIL (one thread per sdfc_fw at a time).
 *
 * Units as in the Python: joint-side angles [rad], velocities [rad/s], accelerations [rad/s^2];
 * motor-side currents [A], voltages [V]; times in ticks or [s]. Field names are those of the Python
 * objects (JointFirmware attribute -> member, block attribute -> member of the block's struct).
 *
 * Where the Python tick raises for some input, the C tick stops at the same point with the same state
 * changes, sets sdfc_fw.tick_error to the Python exception's message and fills *out as documented at
 * sdfc_fw_tick below; the Firmware Python type (_firmware.c) then raises the same exception. The one
 * such case: final approach enabled and |q_d / resolution| overflowing to inf (a finite setpoint near
 * 1e306 rad, or an extrapolated one): Python's round() raises OverflowError.
 *
 * A struct sdfc_fw is only set up by the Firmware Python type (Firmware(cfg), configure()); get it with
 * sdfc_fw_of(). It holds no pointers, so it may be copied (e.g. embedded in another struct).
 */
#ifndef SDFC_FIRMWARE_H
#define SDFC_FIRMWARE_H

#include <Python.h>   /* PyObject, for sdfc_fw_of */

/* capacity of the Hall decoder's error window (HallDecoder._errors): the compiled firmware accepts
 * hall_error_limit <= this (the Python deque is unbounded; the schema allows 1e6) */
#define SDFC_FW_HALL_ERRORS_MAX 1024
#define SDFC_FW_POSTURE_KNOTS 13   /* sdfc.firmware.config.POSTURE_KNOTS */

/* AdaptiveLowPass (lpf.py): y += alpha(f_c) * (x - y), f_c = clip(k_t * |v|, f_min, f_max) [Hz] */
typedef struct {
    double k_t, f_min, f_max, dt, y, f_c, alpha, f_cached;   /* alpha = _alpha, f_cached = _f_cached */
} sdfc_fw_lpf;

/* PI (pi.py) with conditional-integration anti-windup */
typedef struct {
    double kp, ki, dt, integral;
    int saturated;   /* +1 upper limit, -1 lower, 0 inside */
} sdfc_fw_pi;

/* HallDecoder (hall.py): signed count and error window; errors[] is a ring of the ticks of the
 * last errors (oldest at err_head) */
typedef struct {
    double resolution_rad, dt_s;
    int accept_double_step;
    long long error_limit, error_window_ticks;
    long long count;             /* Hall count since homing */
    int sector;                  /* 0..5, -1 before homing */
    double origin_rad;           /* position of count 0 [rad] (home) */
    long long invalid_count, jump_count, double_step_count, gap_steps;
    int invalid, jump;           /* this tick's code was invalid / an impossible jump */
    long long tick;              /* _tick */
    int err_head, err_n;
    long long errors[SDFC_FW_HALL_ERRORS_MAX];
} sdfc_fw_hall;

/* EdgeVelocity (hall.py) */
typedef struct {
    double resolution_rad, dt_s, timeout_s;
    double v_rad_s;
    long long ticks_since_edge;      /* _ticks_since_edge */
    double last_interval_s;          /* _last_interval_s [s], inf: none known */
    long long last_interval_ticks;   /* _last_interval_ticks */
    int last_steps, last_dir;        /* _last_steps, _last_dir */
} sdfc_fw_edge_velocity;

/* VoltageSign (current_sign.py) */
typedef struct {
    double sign;
} sdfc_fw_voltage_sign;

/* WindingObserver (current_sign.py): R [ohm], k_e [V*s/rad], voltages [V], currents [A] */
typedef struct {
    double r, k_e, dt, a, g, g_anchor, hysteresis;
    double i_est, i_pred, e_hat, e_lo, e_hi, e_edge, v_applied, sign;
    int decisive, predicted;
    long long lock, lock_ticks;
} sdfc_fw_winding;

/* FinalApproach (final_approach.py); state TRACK 0, APPROACH 1, HOLD 2, COAST 3 */
typedef struct {
    long long window_counts, settle_ticks;
    double ramp_step_a, ramp_max_a, bleed, creep_rad_s;
    int state;
    double base_a, ramp_a;
    int direction;
    double current_a;
    long long arrivals, coast_left;
    long long last_error;            /* _last_error [Hall counts] */
    int last_error_huge;             /* _last_error was beyond +-2**62 counts (a setpoint far off) */
    long long ticks_since_edge;      /* _ticks_since_edge */
} sdfc_fw_final_approach;

/* CommandWatchdog (protections.py) */
typedef struct {
    long long timeout_ticks, missing;
    int fired;
    long long events;
} sdfc_fw_watchdog;

/* OvercurrentMonitor (protections.py) */
typedef struct {
    double limit_a;
    long long ticks, over;
} sdfc_fw_overcurrent;

typedef struct {
    double duty, i_servo_a, i_sdfc_a, i_total_a, i_measured_a, i_filtered_a, q_hall_rad, qd_filtered_rad_s, voltage_v;
    long status, fault;
} sdfc_fw_out;

typedef struct sdfc_fw sdfc_fw;

struct sdfc_fw {
    /* -- configuration (FirmwareConfig fields read at tick time, JointFirmware._apply_config copies) -- */
    double res;                  /* _res = resolution_rad [rad per Hall count] */
    double dt;                   /* _dt = dt_s [s] */
    double kp_pos;               /* _kp_pos = position_gain_per_s [1/s] */
    double pos_lim;              /* _pos_lim = position_loop_limit_rad_s [rad/s] */
    double i_rated;              /* _i_rated = rated_current_a [A] */
    double v_bus;                /* _v_bus = bus_voltage_v [V] */
    double r;                    /* _r = motor_resistance_ohm [ohm] */
    double k_e_gear;             /* _k_e_gear = k_e * gear_ratio [V per joint rad/s] */
    double gear;                 /* _gear = gear_ratio */
    int model_sign, hybrid_sign; /* current_sign_method model / hybrid (else voltage) */
    int observer_emf;            /* back_emf_estimate == observer */
    double k_a0, k_a, k_v0, k_v, k_g, k_s, v_s, a_f;   /* _gains, eq. (12) (SI, INTERFACES.md) */
    double creep;                /* _creep = final_approach_creep_rad_s [rad/s] */
    int extrapolate;             /* _extrapolate = dynamics_extrapolation_enabled */
    int fa_in_sector;            /* cfg.final_approach_in_sector */
    int fa_speed_held;           /* cfg.final_approach_hold_creep_speed */
    double defl_per_g;           /* _defl_per_g: deflection compensation k_t r k_g / K [rad per G_k count] (0: off) */
    int hall_phase_known;        /* cfg.hall_phase_calibrated */
    double hall_phase;           /* cfg.hall_phase_sectors [sector] */
    int posture_on;              /* _posture is not None: the posture map extension */
    double posture_q_min, posture_q_max;              /* its knots' span [rad] */
    double posture_i[SDFC_FW_POSTURE_KNOTS];          /* its currents [A] */
    int ad_on;                   /* _adapt is not None: the in-service adaptation extension */
    double ad_rate_f, ad_rate_g, ad_vmin, ad_amax, ad_lo_f, ad_hi_f, ad_lo_g, ad_hi_g;
                                 /* _adapt: rates of lambda, mu [1/s], |qd_d| floor [rad/s], |qdd_d| ceiling [rad/s^2], bounds */
    double cfg_friction_scale, cfg_gravity_scale;   /* configure() resets lambda / mu only when these change */
    int sdfc_enabled, final_approach_enabled, velocity_feedforward_enabled, filter_velocity_reference,
        back_emf_feedforward_enabled;
    long long dynamics_stale_ticks, current_offset_calibration_ticks;
    double current_offset_max_a; /* [A] */

    /* -- the blocks -- */
    sdfc_fw_hall hall;
    sdfc_fw_edge_velocity edge_velocity;
    sdfc_fw_lpf velocity_lpf, reference_lpf, servo_lpf, current_lpf;
    sdfc_fw_voltage_sign voltage_sign;
    sdfc_fw_winding winding;
    sdfc_fw_pi velocity_pi, current_pi;
    sdfc_fw_final_approach final_approach;
    sdfc_fw_watchdog watchdog;
    sdfc_fw_overcurrent overcurrent;

    /* -- JointFirmware's own state -- */
    int homed;
    double dM, dG;               /* _dM, _dG: M_k, G_k slopes per tick */
    long long cal_left, cal_n;   /* _cal_left, _cal_n */
    double cal_sum;              /* _cal_sum [A] */
    int cal_moved;               /* _cal_moved */
    double current_offset_a;     /* [A] */
    int offset_calibration_rejected;
    long fault;                  /* Fault code, 0 = none */
    long long ticks;
    double M_k, G_k;             /* normalised, integer-valued in [-100, 100] (Python ints) */
    long long dynamics_age_ticks, dynamics_updates;
    long status;                 /* Status bits of the last output (JointFirmware.status) */
    double sp_q, sp_qd, sp_qdd;  /* _sp: last fresh setpoint */
    long long sp_age;            /* _sp_age */
    double hold_q;               /* _hold_q [rad] */
    long long rest_ticks;        /* _rest_ticks */
    double v_applied;            /* _v_applied [V] */
    double i_total, i_servo;     /* _i_total, _i_servo [A] */
    double friction_scale;       /* lambda: the friction adaptation's state (JointFirmware.friction_scale) */
    long long friction_adapt_ticks;   /* ticks that updated lambda */
    double gravity_scale;        /* mu: the gravity adaptation's state (JointFirmware.gravity_scale) */
    long long gravity_adapt_ticks;    /* ticks that updated mu */
    int have_last;               /* last is set (JointFirmware.last is not None) */
    sdfc_fw_out last;            /* JointFirmware.last */
    unsigned long long out_serial;   /* incremented whenever last is written */
    const char *tick_error;      /* NULL, or the message of the exception Python raises in this tick */
};

/* JointFirmware.home(q0_rad, hall_code); returns 0, or -1 where Python raises (set *err to a static message) */
int sdfc_fw_home(sdfc_fw *fw, double q0_rad, int hall_code, int on_grid, const char **err);
/* JointFirmware.set_dynamics(M_k, G_k) (the float arguments as the node passes them: round half-even, clip).
   A NaN or inf argument (where Python raises ValueError / OverflowError before changing anything) is ignored. */
void sdfc_fw_set_dynamics(sdfc_fw *fw, double M_k, double G_k);
/* JointFirmware.tick(hall_code, current_a, q_d, qd_d, qdd_d, i_ff_a, elapsed_ticks, missed_hall_codes):
   have_setpoint 0 means q_d/qd_d/qdd_d are None; have_ff 0 means i_ff_a is None;
   missed: n_missed Hall codes, oldest first. Fills *out (what TickOutput holds).
   fw->tick_error is NULL after a tick that Python completes; else the message of the exception Python
   raises part-way (see the top of this file): the state is changed as far as Python changed it,
   fw->last / fw->status are not, and *out holds duty 0, voltage 0, the servo / SDFC / total currents 0,
   this tick's measured and filtered current, Hall position, filtered velocity and status bits so far,
   fault 0. */
void sdfc_fw_tick(sdfc_fw *fw, int hall_code, double current_a, int have_setpoint, double q_d, double qd_d,
                  double qdd_d, int have_ff, double i_ff_a, long elapsed_ticks, const int *missed, int n_missed,
                  sdfc_fw_out *out);
void sdfc_fw_reset(sdfc_fw *fw);   /* JointFirmware.reset() */
/* the sdfc_fw inside a Firmware Python object (below), or NULL with a TypeError set */
sdfc_fw *sdfc_fw_of(PyObject *obj);

#endif /* SDFC_FIRMWARE_H */
