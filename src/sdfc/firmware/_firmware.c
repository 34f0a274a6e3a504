/* Compiled joint firmware: sdfc.firmware.joint_firmware.JointFirmware in C, bit-identical.
 *
 * Built and loaded by sdfc/firmware/kernel.py (which documents the why and the build flags); the
 * Python code in sdfc/firmware/ is the reference. Block by block this file does what the Python
 * blocks do (hall.py: HallDecoder, EdgeVelocity; lpf.py: AdaptiveLowPass; current_sign.py:
 * VoltageSign, WindingObserver; pi.py: PI; final_approach.py: FinalApproach; protections.py:
 * CommandWatchdog, OvercurrentMonitor; compensator.py: sdfc_current_a; joint_firmware.py:
 * JointFirmware), with the same doubles in the same operation order (C evaluates a + b + c as
 * (a + b) + c, as Python does), compiled without FMA contraction or fast-math, calling libm's exp
 * as Python's math.exp does. Python ints (counts, ticks) are long long here; the Hall count and the
 * counters never come near 2**62. Comments name the Python they mirror.
 *
 * Two parts:
 *   1. the plain C API of _firmware.h (no Python objects; callable without the GIL);
 *   2. the CPython type sdfc.firmware._cfirmware.Firmware, a drop-in for JointFirmware: it reads a
 *      FirmwareConfig (validated by sdfc.firmware.config.validate), converts arguments to C types
 *      at the boundary and returns sdfc.firmware.joint_firmware.TickOutput instances.
 *
 * Differences from the Python reference, all outside what the callers pass (documented in kernel.py):
 * arguments are converted to double / int at the call (numpy.float32 values are computed in double
 * here, partly in float32 by the reference; a wrong argument type raises TypeError before the tick
 * changes any state, where the reference raises part-way); hall_error_limit <= SDFC_FW_HALL_ERRORS_MAX;
 * home() refuses |q0 / resolution| >= 2**62 with OverflowError (the reference takes any finite angle);
 * the C set_dynamics ignores NaN / inf (the Python type raises as the reference does).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "_firmware.h"

static const double TWO_PI = 2.0 * M_PI;   /* lpf.TWO_PI = 2.0 * math.pi */

/* hall.SECTOR_OF_CODE; -1 = invalid (000, 111) */
static const int SECTOR_OF_CODE[8] = {-1, 0, 2, 1, 4, 5, 3, -1};

/* status.Status bits */
enum {
    NOT_HOMED = 1 << 0, SETPOINT_MISSING = 1 << 1, WATCHDOG = 1 << 2, DYNAMICS_STALE = 1 << 3,
    HALL_INVALID = 1 << 4, HALL_JUMP = 1 << 5, CURRENT_LIMIT = 1 << 6, VOLTAGE_LIMIT = 1 << 7,
    FINAL_APPROACH = 1 << 8, HOLDING = 1 << 9, OVERCURRENT_WARN = 1 << 10, FAULT = 1 << 11,
    CALIBRATING = 1 << 13
};
/* status.Fault codes */
enum { FAULT_NONE = 0, FAULT_HALL = 1, FAULT_OVERCURRENT = 2 };
/* final_approach states */
enum { TRACK = 0, APPROACH = 1, HOLD = 2, COAST = 3 };
#define MAX_COAST_TICKS 300        /* final_approach.MAX_COAST_TICKS */
#define LOCK_TICKS 5               /* WindingObserver.LOCK_TICKS */
#define HUGE_COUNT 4611686018427387904.0   /* 2**62: counts beyond are "huge" (never inside a window) */

static const char MSG_INF_TO_INT[] = "cannot convert float infinity to integer";
static const char MSG_NAN_TO_INT[] = "cannot convert float NaN to integer";
static const char MSG_HOME_CODE[] = "cannot home on invalid Hall code (valid: 1..6)";
static const char MSG_HOME_ANGLE[] = "cannot home at non-finite angle";
static const char MSG_HOME_RANGE[] = "compiled firmware: home angle beyond 2**62 Hall counts";

static inline long long floor_mod(long long a, long long b) {   /* Python's a % b, b > 0 */
    long long m = a % b;
    return m < 0 ? m + b : m;
}

/* ---- lpf.py: AdaptiveLowPass --------------------------------------------------------------------- */

static void lpf_configure(sdfc_fw_lpf *f, double k_t, double f_min, double f_max) {
    f->k_t = k_t;
    f->f_min = f_min;
    f->f_max = f_max;
    f->f_cached = -1.0;
    f->f_c = f_min;
    f->alpha = 0.0;
}

static void lpf_init(sdfc_fw_lpf *f, double k_t, double f_min, double f_max, double dt) {
    f->dt = dt;
    f->y = 0.0;
    lpf_configure(f, k_t, f_min, f_max);
}

static inline double lpf_update(sdfc_fw_lpf *lp, double x, double v_abs) {
    double f = lp->k_t * v_abs;
    f = f < lp->f_min ? lp->f_min : (f > lp->f_max ? lp->f_max : f);
    if (f != lp->f_cached) {
        lp->f_cached = f;
        lp->f_c = f;
        lp->alpha = 1.0 - exp(-TWO_PI * f * lp->dt);
    }
    lp->y += lp->alpha * (x - lp->y);
    return lp->y;
}

/* ---- pi.py: PI ----------------------------------------------------------------------------------- */

static inline void pi_reset(sdfc_fw_pi *pi, double integral) {
    pi->integral = integral;
    pi->saturated = 0;
}

static inline double pi_update(sdfc_fw_pi *pi, double e, double lo, double hi) {
    double p = pi->kp * e;
    double u = p + pi->integral;
    if (!((u >= hi && e > 0.0) || (u <= lo && e < 0.0)))
        pi->integral += pi->ki * e * pi->dt;
    if (pi->integral > hi)   /* keep the integrator inside the output range */
        pi->integral = hi;
    else if (pi->integral < lo)
        pi->integral = lo;
    u = p + pi->integral;
    if (u >= hi) {
        pi->saturated = 1;
        return hi;
    }
    if (u <= lo) {
        pi->saturated = -1;
        return lo;
    }
    pi->saturated = 0;
    return u;
}

/* ---- hall.py: HallDecoder ------------------------------------------------------------------------ */

static inline void hall_error(sdfc_fw_hall *h) {   /* _error: append this tick to the window */
    if (h->err_n == SDFC_FW_HALL_ERRORS_MAX) {     /* full: the oldest is not needed (limit <= capacity) */
        h->err_head = (h->err_head + 1) % SDFC_FW_HALL_ERRORS_MAX;
        h->err_n--;
    }
    h->errors[(h->err_head + h->err_n) % SDFC_FW_HALL_ERRORS_MAX] = h->tick;
    h->err_n++;
}

static inline int hall_fault(const sdfc_fw_hall *h) {   /* the fault property */
    return h->err_n >= h->error_limit;
}

static inline void hall_clear_errors(sdfc_fw_hall *h) {
    h->err_head = 0;
    h->err_n = 0;
}

static inline int hall_sample(sdfc_fw_hall *h, int code, long long elapsed_ticks) {   /* _sample */
    h->tick += elapsed_ticks;
    while (h->err_n > 0 && h->tick - h->errors[h->err_head] >= h->error_window_ticks) {   /* popleft */
        h->err_head = (h->err_head + 1) % SDFC_FW_HALL_ERRORS_MAX;
        h->err_n--;
    }
    h->invalid = h->jump = 0;
    int s = (0 <= code && code <= 7) ? SECTOR_OF_CODE[code] : -1;
    if (s < 0) {
        h->invalid = 1;
        h->invalid_count++;
        hall_error(h);
    }
    return s;
}

/* HallDecoder.update: the signed steps counted (0, +-1, +-2, +-3) */
static int hall_update(sdfc_fw_hall *h, int code, double v_hint_rad_s, long long elapsed_ticks) {
    int s = hall_sample(h, code, elapsed_ticks);
    if (s < 0) return 0;
    int d = (int)floor_mod(s - h->sector, 6);
    if (d == 0) return 0;
    int step;
    if (elapsed_ticks > 1) {   /* sectors passed while the driver was late: motion, not an error */
        static const int STEPS[6] = {0, 1, 2, 0, -2, -1};
        step = d == 3 ? (v_hint_rad_s > 0.0 ? 3 : v_hint_rad_s < 0.0 ? -3 : 0) : STEPS[d];
        h->gap_steps += step < 0 ? -step : step;
    } else if (d == 1 || d == 5) {
        step = d == 1 ? 1 : -1;
    } else {
        step = d == 2 ? 2 : -2;
        int plausible = (d != 3 && h->accept_double_step && v_hint_rad_s * step > 0.0
                         && fabs(v_hint_rad_s) * h->dt_s >= 0.5 * h->resolution_rad);
        if (!plausible) {
            h->jump = 1;
            h->jump_count++;
            hall_error(h);
            h->sector = s;   /* new reference, no motion counted */
            return 0;
        }
        h->double_step_count++;
    }
    h->sector = s;
    h->count += step;
    return step;
}

/* ---- hall.py: EdgeVelocity ----------------------------------------------------------------------- */

static void ev_reset(sdfc_fw_edge_velocity *ev) {
    ev->v_rad_s = 0.0;
    ev->ticks_since_edge = 0;
    ev->last_interval_s = INFINITY;   /* no interval known: no decay until the timeout */
    ev->last_interval_ticks = 0;
    ev->last_steps = 0;
    ev->last_dir = 0;
}

/* speed_interval_rad_s: (lo, hi) [rad/s] the edge timing allows */
static inline void ev_speed_interval(const sdfc_fw_edge_velocity *ev, double *lo, double *hi) {
    long long n = ev->ticks_since_edge;
    double dt = ev->dt_s;
    double t = (double)n * dt;
    if (t > ev->timeout_s) {
        *lo = 0.0;
        *hi = 0.0;
        return;
    }
    if (t <= ev->last_interval_s && ev->last_interval_ticks > 0) {
        long long m = ev->last_interval_ticks;
        double fast = (double)ev->last_steps * ev->resolution_rad / (m > 1 ? (double)(m - 1) * dt : 0.5 * dt);
        if (fast > 0.0) {
            *lo = 0.0;
            *hi = fast;
        } else {
            *lo = fast;
            *hi = 0.0;
        }
        return;
    }
    double b = n > 1 ? ev->resolution_rad / (t - dt) : ev->resolution_rad / (0.5 * dt);
    *lo = -b;
    *hi = b;
}

static inline double ev_update(sdfc_fw_edge_velocity *ev, int steps) {
    ev->ticks_since_edge += 1;
    double t = (double)ev->ticks_since_edge * ev->dt_s;
    if (steps) {
        int direction = steps > 0 ? 1 : -1;
        if (ev->last_dir && direction != ev->last_dir) {
            ev->v_rad_s = 0.0;
            ev->last_interval_s = INFINITY;
            ev->last_interval_ticks = 0;
        } else {
            ev->v_rad_s = (double)steps * ev->resolution_rad / t;
            ev->last_interval_s = t;
            ev->last_interval_ticks = ev->ticks_since_edge;
            ev->last_steps = steps;
        }
        ev->last_dir = direction;
        ev->ticks_since_edge = 0;
    } else if (t > ev->timeout_s) {
        ev->v_rad_s = 0.0;
    } else if (t > ev->last_interval_s) {
        ev->v_rad_s = (double)ev->last_dir * ev->resolution_rad / t;
    }
    return ev->v_rad_s;
}

/* ---- current_sign.py: VoltageSign, WindingObserver ----------------------------------------------- */

static inline double voltage_sign_update(sdfc_fw_voltage_sign *vs, double v_applied_v) {
    if (v_applied_v > 0.0)
        vs->sign = 1.0;
    else if (v_applied_v < 0.0)
        vs->sign = -1.0;
    return vs->sign;
}

static void winding_configure(sdfc_fw_winding *w, double resistance_ohm, double inductance_h, double k_e,
                              double dt_s, double hysteresis_a, double observer_tau_s, double anchor_tau_s) {
    w->r = resistance_ohm;
    w->k_e = k_e;
    w->dt = dt_s;
    w->a = exp(-dt_s * resistance_ohm / inductance_h);
    w->g = 1.0 - exp(-dt_s / observer_tau_s);
    w->g_anchor = 1.0 - exp(-dt_s / anchor_tau_s);
    w->hysteresis = hysteresis_a;
    w->lock_ticks = LOCK_TICKS;
}

static void winding_reset(sdfc_fw_winding *w, double w_motor_rad_s) {
    w->i_est = 0.0;
    w->i_pred = 0.0;
    w->e_hat = w->e_lo = w->e_hi = w->e_edge = w->k_e * w_motor_rad_s;
    w->v_applied = 0.0;
    w->sign = 1.0;
    w->decisive = 0;
    w->predicted = 0;
    w->lock = 0;
}

static inline double winding_predict(sdfc_fw_winding *w, double v_applied_v, double e_lo_v, double e_hi_v,
                                     double e_edge_v, double wd_motor_cmd_rad_s2) {
    double e = w->e_hat + w->k_e * wd_motor_cmd_rad_s2 * w->dt;
    w->e_lo = e_lo_v;
    w->e_hi = e_hi_v;
    w->e_edge = e_edge_v < e_lo_v ? e_lo_v : (e_edge_v > e_hi_v ? e_hi_v : e_edge_v);
    w->e_hat = e;
    w->v_applied = v_applied_v;
    double a = w->a;
    double i_pred = a * w->i_est + (1.0 - a) * (v_applied_v - e) / w->r;
    w->i_pred = i_pred;
    return i_pred;
}

static inline double winding_outside(const sdfc_fw_winding *w, double e) {   /* _outside */
    return e < w->e_lo ? w->e_lo - e : (e > w->e_hi ? e - w->e_hi : 0.0);
}

static inline double winding_model_sign(sdfc_fw_winding *w, double current_abs_a) {
    double h = w->hysteresis;
    double m = current_abs_a;
    w->decisive = 0;
    w->predicted = 0;
    if (m > 2.0 * h) {
        double rm = w->r * m;
        double d_plus = winding_outside(w, w->v_applied - rm);
        double d_minus = winding_outside(w, w->v_applied + rm);
        double margin = w->r * h;
        double wd = 0.25 * (w->e_hi - w->e_lo);
        if (wd > margin) margin = wd;
        if (w->lock >= w->lock_ticks) margin += rm;   /* overruling a locked observer takes more evidence */
        if (d_plus + margin < d_minus) {
            w->sign = 1.0;
            w->decisive = 1;
            return w->sign;
        }
        if (d_minus + margin < d_plus) {
            w->sign = -1.0;
            w->decisive = 1;
            return w->sign;
        }
    }
    double i_pred = w->i_pred;
    if (w->lock >= w->lock_ticks && (i_pred > h || i_pred < -h)) {
        w->sign = i_pred > 0.0 ? 1.0 : -1.0;
        w->predicted = 1;
    } else if (w->v_applied > 0.0) {
        w->sign = 1.0;
    } else if (w->v_applied < 0.0) {
        w->sign = -1.0;
    }
    return w->sign;
}

static inline double winding_hybrid_sign(sdfc_fw_winding *w, double current_abs_a, double i_command_a) {
    double last = w->sign;
    double sign = winding_model_sign(w, current_abs_a);
    if (w->decisive || w->predicted) return sign;
    double h = w->hysteresis;
    if (i_command_a > h)
        sign = 1.0;
    else if (i_command_a < -h)
        sign = -1.0;
    else
        sign = last;
    w->sign = sign;
    return sign;
}

static inline void winding_correct(sdfc_fw_winding *w, double v_applied_v, double i_signed_a) {
    double m = fabs(i_signed_a);
    double lo = w->e_lo, hi = w->e_hi;
    double i_pred = w->i_pred;
    int clear = m > 2.0 * w->hysteresis;
    double s_pred = i_pred >= 0.0 ? 1.0 : -1.0;
    int explained = fabs(s_pred * m - i_pred) < 0.5 * m + w->hysteresis;
    if (clear) w->lock = explained ? w->lock + 1 : 0;
    if (clear && (w->decisive || (explained && (i_signed_a >= 0.0) == (s_pred > 0.0)))) {
        double a = w->a;
        double e_meas = v_applied_v - w->r * (i_signed_a - a * w->i_est) / (1.0 - a);
        double e = w->e_hat + w->g * (e_meas - w->e_hat);
        w->i_est = i_signed_a;
        double target = e < lo ? lo : (e > hi ? hi : e);   /* keep it where the Hall timing allows */
        w->e_hat = e + w->g_anchor * (target - e);
    } else {   /* not learning: drift towards the Hall back-EMF, the faster the narrower its interval */
        double e = w->e_hat;
        w->i_est = i_pred;
        double width = hi - lo;
        double rh = w->r * w->hysteresis;
        double g = width <= rh ? w->g_anchor : w->g_anchor * rh / width;
        w->e_hat = e + g * (w->e_edge - e);
    }
}

/* ---- final_approach.py: FinalApproach ------------------------------------------------------------ */

static void fa_configure(sdfc_fw_final_approach *f, long long window_counts, long long settle_ticks,
                         double ramp_a_per_s, double ramp_max_a, double bleed_tau_s, double dt_s,
                         double creep_rad_s) {
    f->window_counts = window_counts;
    f->settle_ticks = settle_ticks;
    f->ramp_step_a = ramp_a_per_s * dt_s;
    f->ramp_max_a = ramp_max_a;
    f->bleed = exp(-dt_s / bleed_tau_s);
    f->creep_rad_s = creep_rad_s;
}

static void fa_reset(sdfc_fw_final_approach *f) {
    f->state = TRACK;
    f->base_a = 0.0;
    f->ramp_a = 0.0;
    f->direction = 0;
    f->current_a = 0.0;
    f->arrivals = 0;
    f->coast_left = 0;
    f->last_error = 0;
    f->last_error_huge = 0;
    f->ticks_since_edge = 0;
}

static inline void fa_start_approach(sdfc_fw_final_approach *f, long long error_counts) {
    f->state = APPROACH;
    f->ramp_a = 0.0;
    f->direction = error_counts > 0 ? 1 : -1;
    f->ticks_since_edge = 0;
}

/* FinalApproach.update; error_huge: the error is beyond +-2**62 counts (then never inside the window,
 * and error_counts is not used: only whether the next error differs, which it always does) */
static int fa_update(sdfc_fw_final_approach *f, long long rest_ticks, long long error_counts, int error_huge,
                     double servo_current_a, double creep_ff_a, long long edge_interval_ticks,
                     double target_fraction, long long creep_interval_ticks) {
    long long abs_err = error_counts < 0 ? -error_counts : error_counts;
    int inside = rest_ticks >= f->settle_ticks && !error_huge && abs_err <= f->window_counts;
    int edge = f->last_error_huge || error_counts != f->last_error;   /* used only when inside */
    f->last_error = error_counts;
    f->last_error_huge = error_huge;
    if (f->state == TRACK) {
        if (!inside) return TRACK;
        f->base_a = 0.0;
        if (error_counts == 0) {
            f->state = HOLD;
            f->base_a = servo_current_a;
        } else {
            fa_start_approach(f, error_counts);
        }
    } else if (!inside) {
        f->state = TRACK;
        return TRACK;
    } else if (f->state == APPROACH) {
        if (error_counts == 0) {   /* the edge that entered the target count */
            f->arrivals += 1;
            /* int(interval * (0.5 + dir f)): truncation toward zero, as Python's int() (f = 0: interval // 2) */
            long long coast = edge_interval_ticks > 0
                ? (long long)((double)edge_interval_ticks * (0.5 + (double)f->direction * target_fraction)) : 0;
            f->coast_left = coast < MAX_COAST_TICKS ? coast : MAX_COAST_TICKS;
            f->state = f->coast_left > 0 ? COAST : HOLD;
            if (f->state == HOLD) f->base_a = 0.0;
        } else if ((error_counts > 0) != (f->direction > 0)) {
            fa_start_approach(f, error_counts);   /* overshot: flip, restart */
        }
    } else if (f->state == COAST) {
        if (error_counts != 0) {
            fa_start_approach(f, error_counts);   /* coasted out of the sector: approach again */
        } else {
            f->coast_left -= 1;
            if (f->coast_left <= 0) {
                f->state = HOLD;
                f->base_a = 0.0;
            }
        }
    } else if (error_counts != 0) {   /* HOLD, pushed off the target count */
        fa_start_approach(f, error_counts);
    }

    if (f->state == APPROACH || f->state == COAST) {
        if (f->state == APPROACH) {
            if (edge) {
                if (creep_interval_ticks <= 0 || f->ticks_since_edge + 1 < creep_interval_ticks)
                    f->ramp_a *= 0.5;   /* (else: slower than the creep speed, keep the ramp) */
                f->ticks_since_edge = 0;
            } else {
                f->ticks_since_edge += 1;
                double r = f->ramp_a + f->ramp_step_a;
                f->ramp_a = r < f->ramp_max_a ? r : f->ramp_max_a;
            }
        }
        f->current_a = (double)f->direction * (creep_ff_a + f->ramp_a);
    } else {   /* HOLD */
        f->base_a *= f->bleed;
        f->current_a = f->base_a;
    }
    return f->state;
}

/* ---- protections.py: CommandWatchdog, OvercurrentMonitor ----------------------------------------- */

static inline int watchdog_update(sdfc_fw_watchdog *w, int fresh) {
    if (fresh) {
        w->missing = 0;
        w->fired = 0;
        return 0;
    }
    w->missing += 1;
    if (!w->fired && w->missing >= w->timeout_ticks) {
        w->fired = 1;
        w->events += 1;
        return 1;
    }
    return 0;
}

static inline int overcurrent_update(sdfc_fw_overcurrent *o, double current_abs_a) {
    if (current_abs_a > o->limit_a)
        o->over += 1;
    else
        o->over = 0;
    return o->over >= o->ticks;
}

/* ---- compensator.py: sdfc_current_a, eq. (12) + Stribeck + asymmetry extensions ------------------ */

static inline double friction_current_a(double k_v0, double k_v, double qd_d, double k_s, double v_s,
                                        double v_meas, double a_f) {
    double s;
    if (qd_d > 0.0)
        s = 1.0;
    else if (qd_d < 0.0)
        s = -1.0;
    else
        return 0.0;
    double f = k_v0 * s + k_v * qd_d;
    if (k_s != 0.0) {
        double x = v_meas / v_s;
        f += k_s * s * exp(-x * x);
    }
    if (a_f != 0.0) f *= 1.0 + a_f * s;
    return f;
}

static inline double sdfc_current_a(double k_a0, double k_a, double k_v0, double k_v, double k_g, double M_k,
                                    double G_k, double qd_d, double qdd_d, double k_s, double v_s,
                                    double v_meas, double a_f, double friction_scale, double gravity_scale) {
    if (!(qd_d > 0.0 || qd_d < 0.0))
        return (k_a0 + k_a * M_k) * qdd_d + k_g * G_k * gravity_scale;
    double f = friction_current_a(k_v0, k_v, qd_d, k_s, v_s, v_meas, a_f) * friction_scale;
    return (k_a0 + k_a * M_k) * qdd_d + f + k_g * G_k * gravity_scale;
}

/* ---- compensator.py: posture_current_a, the posture map extension (same operations, same order) ---- */

static inline double posture_current_a(double q, double q_min, double q_max, const double *table, int n) {
    int n1 = n - 1;
    double x = (q - q_min) / (q_max - q_min) * (double)n1;
    if (x <= 0.0) return table[0];
    if (x >= (double)n1) return table[n1];
    int k = (int)x;
    double f = x - (double)k;
    return table[k] + (table[k + 1] - table[k]) * f;
}

/* ---- joint_firmware.py: JointFirmware ------------------------------------------------------------ */

/* FirmwareConfig, as read from the dataclass (the fields the firmware uses) */
typedef struct {
    double resolution_rad, k_e_v_s_per_rad, gear_ratio, rated_current_a, bus_voltage_v, dt_s,
        motor_resistance_ohm, motor_inductance_h, position_gain_per_s, position_loop_limit_rad_s,
        velocity_kp_a_per_rad_s, velocity_ki_a_per_rad, current_kp_v_per_a, current_ki_v_per_a_s,
        velocity_lpf_k_t_hz_per_rad_s, velocity_lpf_min_hz, velocity_lpf_max_hz, servo_lpf_k_t_hz_per_rad_s,
        servo_lpf_min_hz, servo_lpf_max_hz, current_lpf_k_t_hz_per_rad_s, current_lpf_min_hz, current_lpf_max_hz,
        edge_timeout_s, current_sign_hysteresis_a, current_observer_tau_s, current_observer_anchor_tau_s,
        overcurrent_limit_a, current_offset_max_a, final_approach_ramp_a_per_s, final_approach_ramp_max_a,
        final_approach_bleed_tau_s, final_approach_creep_rad_s, k_a0, k_a, k_v0, k_v, k_g, k_s, v_s, a_f,
        k_t_nm_per_a, gear_stiffness_nm_per_rad, hall_phase_sectors, posture_q_min_rad, posture_q_max_rad,
        friction_adapt_rate_per_s, adapt_min_speed_rad_s, adapt_max_accel_rad_s2, friction_scale,
        friction_scale_limit, gravity_adapt_rate_per_s, gravity_scale, gravity_scale_limit;
    double posture_i_a[SDFC_FW_POSTURE_KNOTS];
    int posture_map_enabled, hall_phase_calibrated;
    long long hall_error_limit, hall_error_window_ticks, watchdog_ticks, dynamics_stale_ticks, overcurrent_ticks,
        current_offset_calibration_ticks, final_approach_window_counts, final_approach_settle_ticks;
    int filter_velocity_reference, velocity_feedforward_enabled, sdfc_enabled, back_emf_feedforward_enabled,
        hall_accept_double_step, dynamics_extrapolation_enabled, final_approach_enabled, final_approach_in_sector,
        final_approach_hold_creep_speed;
    int observer_emf, model_sign, hybrid_sign;   /* back_emf_estimate, current_sign_method */
} fw_config;

static void fw_apply_config(sdfc_fw *fw, const fw_config *c) {   /* _apply_config: hot-path copies */
    fw->res = c->resolution_rad;
    fw->dt = c->dt_s;
    fw->kp_pos = c->position_gain_per_s;
    fw->pos_lim = c->position_loop_limit_rad_s;
    fw->i_rated = c->rated_current_a;
    fw->v_bus = c->bus_voltage_v;
    fw->r = c->motor_resistance_ohm;
    fw->k_e_gear = c->k_e_v_s_per_rad * c->gear_ratio;   /* V per joint rad/s */
    fw->gear = c->gear_ratio;
    fw->model_sign = c->model_sign;
    fw->hybrid_sign = c->hybrid_sign;
    fw->observer_emf = c->observer_emf;
    fw->k_a0 = c->k_a0;
    fw->k_a = c->k_a;
    fw->k_v0 = c->k_v0;
    fw->k_v = c->k_v;
    fw->k_g = c->k_g;
    fw->k_s = c->k_s;
    fw->v_s = c->v_s;
    fw->a_f = c->a_f;
    fw->creep = c->final_approach_creep_rad_s;
    fw->extrapolate = c->dynamics_extrapolation_enabled;
    /* deflection compensation [rad per G_k count]: k_t r k_g / K (0: off) */
    fw->defl_per_g = (c->gear_stiffness_nm_per_rad > 0.0 && c->sdfc_enabled)
                     ? c->k_t_nm_per_a * c->gear_ratio * c->k_g / c->gear_stiffness_nm_per_rad : 0.0;
    fw->posture_on = c->posture_map_enabled;
    fw->posture_q_min = c->posture_q_min_rad;
    fw->posture_q_max = c->posture_q_max_rad;
    fw->hall_phase_known = c->hall_phase_calibrated;
    fw->hall_phase = c->hall_phase_sectors;
    for (int n = 0; n < SDFC_FW_POSTURE_KNOTS; n++) fw->posture_i[n] = c->posture_i_a[n];
    fw->ad_on = (c->friction_adapt_rate_per_s > 0.0 || c->gravity_adapt_rate_per_s > 0.0) && c->sdfc_enabled;
    fw->ad_rate_f = c->friction_adapt_rate_per_s;
    fw->ad_rate_g = c->gravity_adapt_rate_per_s;
    fw->ad_vmin = c->adapt_min_speed_rad_s;
    fw->ad_amax = c->adapt_max_accel_rad_s2;
    fw->ad_lo_f = 1.0 - c->friction_scale_limit;
    fw->ad_hi_f = 1.0 + c->friction_scale_limit;
    double mu_lo = 1.0 - c->gravity_scale_limit;
    fw->ad_lo_g = mu_lo > 0.0 ? mu_lo : 0.0;
    fw->ad_hi_g = 1.0 + c->gravity_scale_limit;
    fw->cfg_friction_scale = c->friction_scale;
    fw->cfg_gravity_scale = c->gravity_scale;
    /* the cfg fields the Python reads from self.cfg at tick / home time */
    fw->sdfc_enabled = c->sdfc_enabled;
    fw->final_approach_enabled = c->final_approach_enabled;
    fw->fa_in_sector = c->final_approach_in_sector;
    fw->fa_speed_held = c->final_approach_hold_creep_speed;
    fw->velocity_feedforward_enabled = c->velocity_feedforward_enabled;
    fw->filter_velocity_reference = c->filter_velocity_reference;
    fw->back_emf_feedforward_enabled = c->back_emf_feedforward_enabled;
    fw->dynamics_stale_ticks = c->dynamics_stale_ticks;
    fw->current_offset_calibration_ticks = c->current_offset_calibration_ticks;
    fw->current_offset_max_a = c->current_offset_max_a;
}

static void fw_init(sdfc_fw *fw, const fw_config *c) {   /* JointFirmware.__init__ */
    memset(fw, 0, sizeof *fw);
    double dt = c->dt_s;
    sdfc_fw_hall *h = &fw->hall;
    h->resolution_rad = c->resolution_rad;
    h->dt_s = dt;
    h->accept_double_step = c->hall_accept_double_step;
    h->error_limit = c->hall_error_limit;
    h->error_window_ticks = c->hall_error_window_ticks;
    h->count = 0;
    h->sector = -1;
    fw->edge_velocity.resolution_rad = c->resolution_rad;
    fw->edge_velocity.dt_s = dt;
    fw->edge_velocity.timeout_s = c->edge_timeout_s;
    ev_reset(&fw->edge_velocity);
    lpf_init(&fw->velocity_lpf, c->velocity_lpf_k_t_hz_per_rad_s, c->velocity_lpf_min_hz, c->velocity_lpf_max_hz, dt);
    lpf_init(&fw->reference_lpf, c->velocity_lpf_k_t_hz_per_rad_s, c->velocity_lpf_min_hz, c->velocity_lpf_max_hz, dt);
    lpf_init(&fw->servo_lpf, c->servo_lpf_k_t_hz_per_rad_s, c->servo_lpf_min_hz, c->servo_lpf_max_hz, dt);
    lpf_init(&fw->current_lpf, c->current_lpf_k_t_hz_per_rad_s, c->current_lpf_min_hz, c->current_lpf_max_hz, dt);
    fw->voltage_sign.sign = 1.0;
    winding_configure(&fw->winding, c->motor_resistance_ohm, c->motor_inductance_h, c->k_e_v_s_per_rad, dt,
                      c->current_sign_hysteresis_a, c->current_observer_tau_s, c->current_observer_anchor_tau_s);
    winding_reset(&fw->winding, 0.0);
    fw->velocity_pi.kp = c->velocity_kp_a_per_rad_s;
    fw->velocity_pi.ki = c->velocity_ki_a_per_rad;
    fw->velocity_pi.dt = dt;
    pi_reset(&fw->velocity_pi, 0.0);
    fw->current_pi.kp = c->current_kp_v_per_a;
    fw->current_pi.ki = c->current_ki_v_per_a_s;
    fw->current_pi.dt = dt;
    pi_reset(&fw->current_pi, 0.0);
    fa_configure(&fw->final_approach, c->final_approach_window_counts, c->final_approach_settle_ticks,
                 c->final_approach_ramp_a_per_s, c->final_approach_ramp_max_a, c->final_approach_bleed_tau_s, dt,
                 c->final_approach_creep_rad_s);
    fa_reset(&fw->final_approach);
    fw->watchdog.timeout_ticks = c->watchdog_ticks;
    fw->overcurrent.limit_a = c->overcurrent_limit_a;
    fw->overcurrent.ticks = c->overcurrent_ticks;
    fw->homed = 0;
    fw->dM = fw->dG = 0.0;
    fw->cal_left = 0;
    fw->friction_scale = c->friction_scale;
    fw->friction_adapt_ticks = 0;
    fw->gravity_scale = c->gravity_scale;
    fw->gravity_adapt_ticks = 0;
    fw->current_offset_a = 0.0;
    fw->offset_calibration_rejected = 0;
    fw->fault = FAULT_NONE;
    fw->ticks = 0;
    fw->M_k = 0.0;
    fw->G_k = 0.0;
    fw->status = NOT_HOMED;
    fw->sp_q = fw->sp_qd = fw->sp_qdd = 0.0;
    fw->hold_q = 0.0;
    fw->v_applied = fw->i_total = fw->i_servo = 0.0;
    fw->have_last = 0;
    fw->tick_error = NULL;
    fw_apply_config(fw, c);
}

static void fw_reset_loops(sdfc_fw *fw) {   /* _reset_loops */
    pi_reset(&fw->velocity_pi, 0.0);
    pi_reset(&fw->current_pi, 0.0);
    fw->servo_lpf.y = 0.0;
    fw->current_lpf.y = 0.0;
    fw->reference_lpf.y = 0.0;
    fa_reset(&fw->final_approach);
    fw->voltage_sign.sign = 1.0;
    winding_reset(&fw->winding, fw->edge_velocity.v_rad_s * fw->gear);
    fw->v_applied = 0.0;
    fw->i_total = 0.0;
    fw->i_servo = 0.0;
}

/* configure(): the run-time part, after the checks (validate, the fields that cannot change) */
static void fw_configure(sdfc_fw *fw, const fw_config *c) {
    fw->hall.accept_double_step = c->hall_accept_double_step;
    fw->hall.error_limit = c->hall_error_limit;
    fw->hall.error_window_ticks = c->hall_error_window_ticks;
    fw->edge_velocity.timeout_s = c->edge_timeout_s;
    lpf_configure(&fw->velocity_lpf, c->velocity_lpf_k_t_hz_per_rad_s, c->velocity_lpf_min_hz, c->velocity_lpf_max_hz);
    lpf_configure(&fw->reference_lpf, c->velocity_lpf_k_t_hz_per_rad_s, c->velocity_lpf_min_hz, c->velocity_lpf_max_hz);
    lpf_configure(&fw->servo_lpf, c->servo_lpf_k_t_hz_per_rad_s, c->servo_lpf_min_hz, c->servo_lpf_max_hz);
    lpf_configure(&fw->current_lpf, c->current_lpf_k_t_hz_per_rad_s, c->current_lpf_min_hz, c->current_lpf_max_hz);
    winding_configure(&fw->winding, c->motor_resistance_ohm, c->motor_inductance_h, c->k_e_v_s_per_rad, c->dt_s,
                      c->current_sign_hysteresis_a, c->current_observer_tau_s, c->current_observer_anchor_tau_s);
    fw->velocity_pi.kp = c->velocity_kp_a_per_rad_s;
    fw->velocity_pi.ki = c->velocity_ki_a_per_rad;
    fw->current_pi.kp = c->current_kp_v_per_a;
    fw->current_pi.ki = c->current_ki_v_per_a_s;
    fa_configure(&fw->final_approach, c->final_approach_window_counts, c->final_approach_settle_ticks,
                 c->final_approach_ramp_a_per_s, c->final_approach_ramp_max_a, c->final_approach_bleed_tau_s, c->dt_s,
                 c->final_approach_creep_rad_s);
    if (!c->final_approach_enabled && fw->final_approach.state != TRACK) {
        pi_reset(&fw->velocity_pi, fw->i_servo);
        fa_reset(&fw->final_approach);
    }
    fw->watchdog.timeout_ticks = c->watchdog_ticks;
    fw->overcurrent.limit_a = c->overcurrent_limit_a;
    fw->overcurrent.ticks = c->overcurrent_ticks;
    if (c->friction_scale != fw->cfg_friction_scale)   /* a new scale given; else what was learned stays */
        fw->friction_scale = c->friction_scale;
    if (c->gravity_scale != fw->cfg_gravity_scale)
        fw->gravity_scale = c->gravity_scale;
    fw_apply_config(fw, c);
}

int sdfc_fw_home(sdfc_fw *fw, double q0_rad, int hall_code, int on_grid, const char **err) {
    /* HallDecoder.home: the count nearest q0 whose sector matches the code, its position q0 */
    sdfc_fw_hall *h = &fw->hall;
    int s = (0 <= hall_code && hall_code <= 7) ? SECTOR_OF_CODE[hall_code] : -1;
    if (s < 0) {
        if (err) *err = MSG_HOME_CODE;
        return -1;
    }
    if (!isfinite(q0_rad)) {
        if (err) *err = MSG_HOME_ANGLE;
        return -1;
    }
    double x = q0_rad / h->resolution_rad;
    if (fw->hall_phase_known) x = x - fw->hall_phase;   /* each count at its sector's centre */
    if (isinf(x)) {   /* round(inf): OverflowError */
        if (err) *err = MSG_INF_TO_INT;
        return -1;
    }
    double nr = rint(x);   /* round(): half to even (the default rounding mode) */
    if (!(fabs(nr) < HUGE_COUNT)) {
        if (err) *err = MSG_HOME_RANGE;
        return -1;
    }
    long long n = (long long)nr;
    n += floor_mod(floor_mod(s - n, 6) + 3, 6) - 3;   /* nearest n' = n + d with n' = s (mod 6), d in -3..2 */
    double frac = x - (double)n;   /* Python: q0 / res - n (n an int: exact below 2**53) */
    h->count = n;
    if (fw->hall_phase_known)
        h->origin_rad = fw->hall_phase * h->resolution_rad;
    else
        h->origin_rad = (!on_grid && (frac > 1e-9 || frac < -1e-9)) ? frac * h->resolution_rad : 0.0;
    h->sector = s;
    h->invalid = h->jump = 0;
    /* JointFirmware.home */
    fw->homed = 1;
    fw->cal_left = fw->current_offset_calibration_ticks;
    fw->cal_sum = 0.0;
    fw->cal_n = 0;
    fw->cal_moved = 0;
    fw->current_offset_a = 0.0;
    fw->offset_calibration_rejected = 0;
    double q = (double)h->count * fw->res + h->origin_rad;
    fw->sp_q = q;
    fw->sp_qd = 0.0;
    fw->sp_qdd = 0.0;
    fw->hold_q = q;
    ev_reset(&fw->edge_velocity);
    return 0;
}

/* max(-100, min(100, int(round(x)))) of a finite x, as a double (+0.0 for zero, like the int 0) */
static inline double dyn_round_clip(double x) {
    double n = rint(x);
    n = n > 100.0 ? 100.0 : (n < -100.0 ? -100.0 : n);
    return n == 0.0 ? 0.0 : n;
}

void sdfc_fw_set_dynamics(sdfc_fw *fw, double M_k, double G_k) {
    if (!isfinite(M_k) || !isfinite(G_k)) return;   /* Python raises before changing anything */
    double m = dyn_round_clip(M_k), g = dyn_round_clip(G_k);
    long long gap = fw->dynamics_age_ticks;
    if (fw->dynamics_updates && 0 < gap && gap <= 2 * fw->dynamics_stale_ticks) {
        /* slopes per tick for the optional extrapolation between 50 Hz updates (int / int in Python:
           both exact doubles, one correctly rounded division) */
        fw->dM = (m - fw->M_k) / (double)gap;
        fw->dG = (g - fw->G_k) / (double)gap;
    } else {
        fw->dM = fw->dG = 0.0;
    }
    fw->M_k = m;
    fw->G_k = g;
    fw->dynamics_age_ticks = 0;
    fw->dynamics_updates += 1;
}

void sdfc_fw_reset(sdfc_fw *fw) {
    fw->fault = FAULT_NONE;
    hall_clear_errors(&fw->hall);
    fw->overcurrent.over = 0;
    fw_reset_loops(fw);
    double q = (double)fw->hall.count * fw->res + fw->hall.origin_rad;
    fw->hold_q = q;
    fw->sp_q = q;
    fw->sp_qd = 0.0;
    fw->sp_qdd = 0.0;
    fw->watchdog.fired = 1;   /* hold here until a fresh setpoint */
}

static inline void set_out(sdfc_fw_out *o, double duty, double i_servo, double i_sdfc, double i_total, double i_meas,
                           double i_f, double q_hall, double qd_f, double v, long status, long fault) {
    o->duty = duty;
    o->i_servo_a = i_servo;
    o->i_sdfc_a = i_sdfc;
    o->i_total_a = i_total;
    o->i_measured_a = i_meas;
    o->i_filtered_a = i_f;
    o->q_hall_rad = q_hall;
    o->qd_filtered_rad_s = qd_f;
    o->voltage_v = v;
    o->status = status;
    o->fault = fault;
}

static inline void store_last(sdfc_fw *fw, const sdfc_fw_out *out) {   /* self.last = out */
    fw->last = *out;
    fw->have_last = 1;
    fw->out_serial++;
}

void sdfc_fw_tick(sdfc_fw *fw, int hall_code, double current_a, int have_setpoint, double q_d, double qd_d,
                  double qdd_d, int have_ff, double i_ff_a, long elapsed_ticks_arg, const int *missed, int n_missed,
                  sdfc_fw_out *out) {
    long long elapsed_ticks = elapsed_ticks_arg;
    fw->tick_error = NULL;
    fw->ticks += 1;
    if (!fw->homed) {
        set_out(out, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, NOT_HOMED, 0);
        store_last(fw, out);
        return;
    }
    sdfc_fw_hall *hall = &fw->hall;
    if (fw->cal_left > 0) {   /* current-sensor offset calibration, duty 0 */
        fw->cal_left -= 1;
        fw->cal_sum += current_a;
        fw->cal_n += 1;
        long long count0 = hall->count;
        for (int k = 0; k < n_missed; k++) hall_update(hall, missed[k], 0.0, 1);
        hall_update(hall, hall_code, 0.0, 1);
        if (hall->count != count0) fw->cal_moved = 1;
        if (fw->cal_left == 0) {
            double offset = fw->cal_sum / (double)fw->cal_n;
            /* plausible only if the joint stood still and the reading is within a sensor's offset range */
            if (!fw->cal_moved && offset <= fw->current_offset_max_a) {
                fw->current_offset_a = offset;
            } else {
                fw->current_offset_a = 0.0;
                fw->offset_calibration_rejected = 1;
            }
        }
        double q = (double)hall->count * fw->res + hall->origin_rad;
        set_out(out, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q, 0.0, 0.0, CALIBRATING, 0);
        store_last(fw, out);
        return;
    }
    current_a -= fw->current_offset_a;
    if (current_a < 0.0) current_a = 0.0;
    long status = 0;
    double dt = fw->dt;

    /* 1. Hall position and edge velocity */
    sdfc_fw_edge_velocity *ev = &fw->edge_velocity;
    int steps;
    for (int k = 0; k < n_missed; k++) {   /* the ticks this driver was late for, from the history */
        steps = hall_update(hall, missed[k], ev->v_rad_s, elapsed_ticks);
        elapsed_ticks = 1;
        if (hall->invalid)
            status |= HALL_INVALID;
        else if (hall->jump)
            status |= HALL_JUMP;
        ev_update(ev, steps);
    }
    steps = hall_update(hall, hall_code, ev->v_rad_s, elapsed_ticks);
    if (hall->invalid)
        status |= HALL_INVALID;
    else if (hall->jump)
        status |= HALL_JUMP;
    double v_edge = ev_update(ev, steps);
    long long count = hall->count;
    double q_hall = (double)count * fw->res + hall->origin_rad;

    /* 2. setpoint, watchdog */
    int fresh = have_setpoint && isfinite(q_d) && isfinite(qd_d) && isfinite(qdd_d);
    int fired = watchdog_update(&fw->watchdog, fresh);
    if (fresh) {
        fw->sp_q = q_d;
        fw->sp_qd = qd_d;
        fw->sp_qdd = qdd_d;
        fw->sp_age = 0;
    } else {
        status |= SETPOINT_MISSING;
        if (fired) fw->hold_q = q_hall;
        if (fw->watchdog.fired) {
            status |= WATCHDOG;
            q_d = fw->hold_q;
            qd_d = 0.0;
            qdd_d = 0.0;
        } else {   /* short gap: extrapolate the last command */
            fw->sp_age += 1;
            q_d = fw->sp_q + fw->sp_qd * (double)fw->sp_age * dt;
            qd_d = fw->sp_qd;
            qdd_d = 0.0;
        }
    }
    if (fw->defl_per_g != 0.0 && !fw->watchdog.fired)
        q_d = q_d + fw->defl_per_g * fw->G_k;   /* extension: the gear's wind-up under the gravity current */
    double v_abs = qd_d >= 0.0 ? qd_d : -qd_d;
    fw->rest_ticks = (qd_d == 0.0 && qdd_d == 0.0) ? fw->rest_ticks + 1 : 0;

    fw->dynamics_age_ticks += 1;
    if (fw->dynamics_age_ticks > fw->dynamics_stale_ticks) status |= DYNAMICS_STALE;

    /* 3. velocity feedback LPF, eq. (2) */
    double qd_f = lpf_update(&fw->velocity_lpf, v_edge, v_abs);

    /* 4. signed current measurement and its LPF */
    sdfc_fw_winding *winding = &fw->winding;
    double w_lo, w_hi;
    ev_speed_interval(ev, &w_lo, &w_hi);
    double k_e_gear = fw->k_e_gear;
    winding_predict(winding, fw->v_applied, k_e_gear * w_lo, k_e_gear * w_hi, k_e_gear * v_edge, qdd_d * fw->gear);
    double sign;
    if (fw->hybrid_sign)
        sign = winding_hybrid_sign(winding, current_a, fw->i_total);
    else if (fw->model_sign)
        sign = winding_model_sign(winding, current_a);
    else
        sign = voltage_sign_update(&fw->voltage_sign, fw->v_applied);
    double i_meas = sign * current_a;
    winding_correct(winding, fw->v_applied, i_meas);
    double i_f = lpf_update(&fw->current_lpf, i_meas, v_abs);

    /* 5. protections */
    if (overcurrent_update(&fw->overcurrent, current_a))
        fw->fault = FAULT_OVERCURRENT;
    else if (fw->overcurrent.over)
        status |= OVERCURRENT_WARN;
    if (hall_fault(hall) && !fw->fault) fw->fault = FAULT_HALL;
    if (fw->fault) {
        fw_reset_loops(fw);
        set_out(out, 0.0, 0.0, 0.0, 0.0, i_meas, i_f, q_hall, qd_f, 0.0, status | FAULT, fw->fault);
        fw->status = out->status;
        store_last(fw, out);
        return;
    }

    /* 6. SDFC, eq. (12) (hybrid approach (c): qd_d, qdd_d from the commands) */
    double i_sdfc;
    double g1 = 0.0;       /* the gravity term at mu = 1 [A] (step 8a's regressor) */
    double g_used = 0.0;   /* the G_k it used */
    if (have_ff) {
        i_sdfc = i_ff_a;
    } else if (fw->sdfc_enabled) {
        double M_k = fw->M_k, G_k = fw->G_k;
        if (fw->extrapolate && qd_d != 0.0) {
            /* extension: continue the last slope of M_k, G_k (bounded to the normalised range) */
            double age = (double)fw->dynamics_age_ticks;
            M_k += fw->dM * age;
            G_k += fw->dG * age;
            M_k = M_k > 100.0 ? 100.0 : (M_k < -100.0 ? -100.0 : M_k);
            G_k = G_k > 100.0 ? 100.0 : (G_k < -100.0 ? -100.0 : G_k);
        }
        i_sdfc = sdfc_current_a(fw->k_a0, fw->k_a, fw->k_v0, fw->k_v, fw->k_g, M_k, G_k, qd_d, qdd_d, fw->k_s,
                                fw->v_s, v_edge, fw->a_f, fw->friction_scale, fw->gravity_scale);
        g1 = fw->k_g * G_k;
        g_used = G_k;
        if (fw->posture_on)   /* extension: the posture map at the setpoint */
            i_sdfc += posture_current_a(q_d, fw->posture_q_min, fw->posture_q_max, fw->posture_i, SDFC_FW_POSTURE_KNOTS);
    } else {
        i_sdfc = 0.0;
    }

    /* 7. position P + velocity feedforward -> velocity PI -> servo LPF */
    double i_rated = fw->i_rated;
    double hi = i_rated - i_sdfc;
    hi = hi < 0.0 ? 0.0 : (hi > i_rated ? i_rated : hi);
    double lo = -i_rated - i_sdfc;
    lo = lo > 0.0 ? 0.0 : (lo < -i_rated ? -i_rated : lo);
    int fa_state = TRACK;
    if (fw->final_approach_enabled) {
        sdfc_fw_final_approach *fa = &fw->final_approach;
        double x_counts = (q_d - hall->origin_rad) / fw->res;
        if (!isfinite(x_counts)) {   /* round(inf) raises OverflowError here in Python (NaN: ValueError) */
            fw->tick_error = isnan(x_counts) ? MSG_NAN_TO_INT : MSG_INF_TO_INT;
            set_out(out, 0.0, 0.0, 0.0, 0.0, i_meas, i_f, q_hall, qd_f, 0.0, status, 0);
            return;
        }
        double r_counts = rint(x_counts);   /* round(): half to even */
        int err_huge = !(fabs(r_counts) < HUGE_COUNT);
        long long err_counts = err_huge ? (r_counts > 0.0 ? 1 : -1) : (long long)r_counts - count;
        /* float(abs(err_counts)): exact below 2**53, correctly rounded above, as Python's int -> float */
        double abs_err = err_huge ? fabs(r_counts - (double)count)
                                  : (double)(err_counts < 0 ? -err_counts : err_counts);
        int was = fa->state;
        double creep_ff = 0.0;
        long long creep_interval = 0;
        if (fw->sdfc_enabled) {   /* the friction the SDFC knows (eq. 12 + its Stribeck extension) */
            double x = v_edge / fw->v_s;
            /* creep speed: the position gain on the remaining error, between the creep speed and 10x it */
            double v_c = fw->kp_pos * abs_err * fw->res;
            v_c = v_c < fw->creep ? fw->creep : (v_c > 10.0 * fw->creep ? 10.0 * fw->creep : v_c);
            creep_ff = (fw->k_v0 + fw->k_s * exp(-x * x) + fw->k_v * v_c) * (1.0 + fw->a_f * (err_counts > 0 ? 1.0 : -1.0))
                       * fw->friction_scale;
            if (fw->fa_speed_held) creep_interval = (long long)(fw->res / (v_c * dt));   /* v_c > 0 */
        }
        double ve = v_edge >= 0.0 ? v_edge : -v_edge;
        long long interval = ve > 0.0 ? (long long)(fw->res / (ve * dt)) : 0;
        double frac = fw->fa_in_sector && !err_huge ? x_counts - r_counts : 0.0;   /* the target's place in its sector */
        fa_state = fa_update(fa, fw->rest_ticks, err_counts, err_huge, fw->i_servo, creep_ff, interval, frac,
                             creep_interval);
        if (fa_state == TRACK && was != TRACK) {
            /* back to the cascade with a clean integrator (the stage's current was creep feedforward) */
            pi_reset(&fw->velocity_pi, 0.0);
            fw->servo_lpf.y = 0.0;
        }
    }
    double v_ref = fw->kp_pos * (q_d - q_hall);
    double lim = fw->pos_lim;
    v_ref = v_ref > lim ? lim : (v_ref < -lim ? -lim : v_ref);
    if (fw->velocity_feedforward_enabled) v_ref += qd_d;   /* section 2.2 */
    if (fw->filter_velocity_reference) v_ref = lpf_update(&fw->reference_lpf, v_ref, v_abs);
    double i_servo;
    if (fa_state == TRACK) {
        double u = pi_update(&fw->velocity_pi, v_ref - qd_f, lo, hi);
        i_servo = lpf_update(&fw->servo_lpf, u, v_abs);
    } else {
        i_servo = fw->final_approach.current_a;
        i_servo = i_servo > hi ? hi : (i_servo < lo ? lo : i_servo);
        fw->servo_lpf.y = i_servo;
        status |= fa_state == HOLD ? HOLDING : FINAL_APPROACH;
    }

    /* 8. total current, clipped to the rated current */
    double i_total = i_servo + i_sdfc;
    if (i_total > i_rated) {
        i_total = i_rated;
        status |= CURRENT_LIMIT;
    } else if (i_total < -i_rated) {
        i_total = -i_rated;
        status |= CURRENT_LIMIT;
    }

    /* 8a. extension: in-service adaptation of lambda and mu (joint_firmware.py says why) */
    if (fw->ad_on && fresh && !have_ff && fa_state == TRACK && v_abs >= fw->ad_vmin && -fw->ad_amax <= qdd_d
        && qdd_d <= fw->ad_amax && !(status & CURRENT_LIMIT)) {
        if (fw->ad_rate_f > 0.0) {
            double phi_f = friction_current_a(fw->k_v0, fw->k_v, qd_d, fw->k_s, fw->v_s, v_edge, fw->a_f);
            if (phi_f > 1e-3 || phi_f < -1e-3) {
                double lam = fw->friction_scale + fw->ad_rate_f * dt * i_servo / phi_f;
                fw->friction_scale = lam < fw->ad_lo_f ? fw->ad_lo_f : (lam > fw->ad_hi_f ? fw->ad_hi_f : lam);
                fw->friction_adapt_ticks++;
            }
        }
        if (fw->ad_rate_g > 0.0 && (g_used >= 20.0 || g_used <= -20.0) && (g1 > 1e-4 || g1 < -1e-4)) {
            double mu = fw->gravity_scale + fw->ad_rate_g * dt * i_servo / g1;
            fw->gravity_scale = mu < fw->ad_lo_g ? fw->ad_lo_g : (mu > fw->ad_hi_g ? fw->ad_hi_g : mu);
            fw->gravity_adapt_ticks++;
        }
    }

    /* 9. current PI + resistive and back-EMF voltage feedforward -> duty */
    double v_bus = fw->v_bus;
    double v_ff;
    if (fw->back_emf_feedforward_enabled) {
        double e_ff = fw->observer_emf ? winding->e_hat : fw->k_e_gear * qd_f;
        v_ff = fw->r * i_total + e_ff;
    } else {
        v_ff = 0.0;
    }
    double v = v_ff + pi_update(&fw->current_pi, i_total - i_f, -v_bus - v_ff, v_bus - v_ff);
    if (v >= v_bus) {
        v = v_bus;
        status |= VOLTAGE_LIMIT;
    } else if (v <= -v_bus) {
        v = -v_bus;
        status |= VOLTAGE_LIMIT;
    }
    fw->v_applied = v;
    fw->i_total = i_total;
    fw->i_servo = i_servo;
    set_out(out, v / v_bus, i_servo, i_sdfc, i_total, i_meas, i_f, q_hall, qd_f, v, status, 0);
    fw->status = status;
    store_last(fw, out);
}

/* ==== the Python type sdfc.firmware._cfirmware.Firmware ============================================ */

static PyObject *FirmwareError, *ConfigError, *validate_fn, *TickOutput, *Fault, *builtin_round;
static PyTypeObject *tick_output_type;   /* TickOutput, when its slots can be filled directly */
#define N_OUT 11
static Py_ssize_t out_offset[N_OUT];     /* offsets of TickOutput's slots (duty .. fault) */
static const char *const OUT_FIELDS[N_OUT] = {"duty", "i_servo_a", "i_sdfc_a", "i_total_a", "i_measured_a",
                                              "i_filtered_a", "q_hall_rad", "qd_filtered_rad_s", "voltage_v",
                                              "status", "fault"};
static PyObject *s_tick_kw[3];           /* interned keyword names: i_ff_a, elapsed_ticks, missed_hall_codes */

typedef struct {
    PyObject_HEAD
    PyObject *cfg;                       /* the FirmwareConfig */
    PyObject *last_obj;                  /* the TickOutput of fw.last (serial last_serial), or NULL */
    unsigned long long last_serial;
    sdfc_fw fw;
} FirmwareObject;

static PyTypeObject Firmware_Type;

sdfc_fw *sdfc_fw_of(PyObject *obj) {
    if (obj == NULL || !PyObject_TypeCheck(obj, &Firmware_Type)) {
        PyErr_Format(PyExc_TypeError, "expected a sdfc.firmware._cfirmware.Firmware, got %.200s",
                     obj ? Py_TYPE(obj)->tp_name : "NULL");
        return NULL;
    }
    return &((FirmwareObject *)obj)->fw;
}

/* TickOutput(...) of an sdfc_fw_out: the dataclass itself, its slots written directly */
static PyObject *make_output(const sdfc_fw_out *o) {
    PyObject *v[N_OUT] = {PyFloat_FromDouble(o->duty), PyFloat_FromDouble(o->i_servo_a),
                          PyFloat_FromDouble(o->i_sdfc_a), PyFloat_FromDouble(o->i_total_a),
                          PyFloat_FromDouble(o->i_measured_a), PyFloat_FromDouble(o->i_filtered_a),
                          PyFloat_FromDouble(o->q_hall_rad), PyFloat_FromDouble(o->qd_filtered_rad_s),
                          PyFloat_FromDouble(o->voltage_v), PyLong_FromLong(o->status), PyLong_FromLong(o->fault)};
    for (int k = 0; k < N_OUT; k++) {
        if (v[k] == NULL) {
            for (int j = 0; j < N_OUT; j++) Py_XDECREF(v[j]);
            return NULL;
        }
    }
    if (tick_output_type != NULL) {
        PyObject *obj = tick_output_type->tp_alloc(tick_output_type, 0);
        if (obj == NULL) {
            for (int j = 0; j < N_OUT; j++) Py_DECREF(v[j]);
            return NULL;
        }
        for (int k = 0; k < N_OUT; k++) *(PyObject **)((char *)obj + out_offset[k]) = v[k];   /* steals */
        return obj;
    }
    PyObject *obj = PyObject_Vectorcall(TickOutput, v, N_OUT, NULL);
    for (int j = 0; j < N_OUT; j++) Py_DECREF(v[j]);
    return obj;
}

/* -- reading a FirmwareConfig -- */

static int get_f(PyObject *cfg, const char *name, double *out) {
    PyObject *o = PyObject_GetAttrString(cfg, name);
    if (o == NULL) return -1;
    double v = PyFloat_AsDouble(o);
    Py_DECREF(o);
    if (v == -1.0 && PyErr_Occurred()) return -1;
    *out = v;
    return 0;
}

static int get_i(PyObject *cfg, const char *name, long long *out) {
    PyObject *o = PyObject_GetAttrString(cfg, name);
    if (o == NULL) return -1;
    long long v = PyLong_AsLongLong(o);
    Py_DECREF(o);
    if (v == -1 && PyErr_Occurred()) return -1;
    *out = v;
    return 0;
}

static int get_b(PyObject *cfg, const char *name, int *out) {
    PyObject *o = PyObject_GetAttrString(cfg, name);
    if (o == NULL) return -1;
    int v = PyObject_IsTrue(o);
    Py_DECREF(o);
    if (v < 0) return -1;
    *out = v;
    return 0;
}

/* a sequence of exactly n floats (the posture map's currents) */
static int get_fa(PyObject *cfg, const char *name, double *out, Py_ssize_t n) {
    PyObject *o = PyObject_GetAttrString(cfg, name);
    if (o == NULL) return -1;
    PyObject *seq = PySequence_Fast(o, "a sequence of floats");
    Py_DECREF(o);
    if (seq == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        PyErr_Format(PyExc_ValueError, "%s: %zd values, the compiled firmware takes %zd", name,
                     PySequence_Fast_GET_SIZE(seq), n);
        Py_DECREF(seq);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
        if (v == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return -1; }
        out[i] = v;
    }
    Py_DECREF(seq);
    return 0;
}

static int get_s_is(PyObject *cfg, const char *name, const char *value, int *out) {
    PyObject *o = PyObject_GetAttrString(cfg, name);
    if (o == NULL) return -1;
    int v = PyUnicode_Check(o) && PyUnicode_CompareWithASCIIString(o, value) == 0;
    Py_DECREF(o);
    *out = v;
    return 0;
}

/* validate(cfg) (Python), then every field the firmware uses */
static int read_config(PyObject *cfg, fw_config *c) {
    PyObject *r = PyObject_CallOneArg(validate_fn, cfg);
    if (r == NULL) return -1;
    Py_DECREF(r);
#define F(name) if (get_f(cfg, #name, &c->name) < 0) return -1
#define I(name) if (get_i(cfg, #name, &c->name) < 0) return -1
#define B(name) if (get_b(cfg, #name, &c->name) < 0) return -1
    F(resolution_rad); F(k_e_v_s_per_rad); F(gear_ratio); F(rated_current_a); F(bus_voltage_v); F(dt_s);
    F(motor_resistance_ohm); F(motor_inductance_h); F(position_gain_per_s); F(position_loop_limit_rad_s);
    F(velocity_kp_a_per_rad_s); F(velocity_ki_a_per_rad); F(current_kp_v_per_a); F(current_ki_v_per_a_s);
    F(velocity_lpf_k_t_hz_per_rad_s); F(velocity_lpf_min_hz); F(velocity_lpf_max_hz);
    F(servo_lpf_k_t_hz_per_rad_s); F(servo_lpf_min_hz); F(servo_lpf_max_hz);
    F(current_lpf_k_t_hz_per_rad_s); F(current_lpf_min_hz); F(current_lpf_max_hz);
    F(edge_timeout_s); F(current_sign_hysteresis_a); F(current_observer_tau_s); F(current_observer_anchor_tau_s);
    F(overcurrent_limit_a); F(current_offset_max_a); F(final_approach_ramp_a_per_s); F(final_approach_ramp_max_a);
    F(final_approach_bleed_tau_s); F(final_approach_creep_rad_s);
    F(k_a0); F(k_a); F(k_v0); F(k_v); F(k_g); F(k_s); F(v_s); F(a_f); F(k_t_nm_per_a); F(gear_stiffness_nm_per_rad);
    B(hall_phase_calibrated); F(hall_phase_sectors);
    F(posture_q_min_rad); F(posture_q_max_rad); B(posture_map_enabled);
    F(friction_adapt_rate_per_s); F(adapt_min_speed_rad_s); F(adapt_max_accel_rad_s2);
    F(friction_scale); F(friction_scale_limit); F(gravity_adapt_rate_per_s); F(gravity_scale);
    F(gravity_scale_limit);
    if (get_fa(cfg, "posture_i_a", c->posture_i_a, SDFC_FW_POSTURE_KNOTS) < 0) return -1;
    I(hall_error_limit); I(hall_error_window_ticks); I(watchdog_ticks); I(dynamics_stale_ticks);
    I(overcurrent_ticks); I(current_offset_calibration_ticks); I(final_approach_window_counts);
    I(final_approach_settle_ticks);
    B(filter_velocity_reference); B(velocity_feedforward_enabled); B(sdfc_enabled); B(back_emf_feedforward_enabled);
    B(hall_accept_double_step); B(dynamics_extrapolation_enabled); B(final_approach_enabled);
    B(final_approach_in_sector); B(final_approach_hold_creep_speed);
#undef F
#undef I
#undef B
    if (get_s_is(cfg, "back_emf_estimate", "observer", &c->observer_emf) < 0) return -1;
    if (get_s_is(cfg, "current_sign_method", "model", &c->model_sign) < 0) return -1;
    if (get_s_is(cfg, "current_sign_method", "hybrid", &c->hybrid_sign) < 0) return -1;
    if (c->hall_error_limit > SDFC_FW_HALL_ERRORS_MAX) {
        PyObject *joint = PyObject_GetAttrString(cfg, "joint");
        if (joint == NULL) return -1;
        PyErr_Format(ConfigError, "%S.hall_error_limit = %lld: the compiled firmware keeps at most %d Hall errors "
                     "(use the Python firmware, SDFC_FIRMWARE_KERNEL=python)", joint, c->hall_error_limit,
                     SDFC_FW_HALL_ERRORS_MAX);
        Py_DECREF(joint);
        return -1;
    }
    return 0;
}

/* -- the type -- */

static int Firmware_init(FirmwareObject *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"cfg", NULL};
    PyObject *cfg;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O:Firmware", kwlist, &cfg)) return -1;
    fw_config c;
    if (read_config(cfg, &c) < 0) return -1;
    fw_init(&self->fw, &c);
    Py_INCREF(cfg);
    Py_XSETREF(self->cfg, cfg);
    Py_CLEAR(self->last_obj);
    return 0;
}

static int Firmware_traverse(FirmwareObject *self, visitproc visit, void *arg) {
    Py_VISIT(self->cfg);
    Py_VISIT(self->last_obj);
    return 0;
}

static int Firmware_clear(FirmwareObject *self) {
    Py_CLEAR(self->cfg);
    Py_CLEAR(self->last_obj);
    return 0;
}

static void Firmware_dealloc(FirmwareObject *self) {
    PyObject_GC_UnTrack(self);
    Firmware_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *Firmware_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    FirmwareObject *self = (FirmwareObject *)type->tp_alloc(type, 0);   /* zeroed: fw unset until init */
    return (PyObject *)self;
}

static int need_init(FirmwareObject *self) {
    if (self->cfg == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Firmware not initialised (call Firmware(cfg))");
        return -1;
    }
    return 0;
}

/* a Hall code as the Python compares and indexes it: an int (or __index__); outside 0..7 -> -1 */
static int as_code(PyObject *o, int *code) {
    long v;
    int overflow;
    if (PyLong_Check(o)) {
        v = PyLong_AsLongAndOverflow(o, &overflow);
    } else {
        PyObject *i = PyNumber_Index(o);
        if (i == NULL) return -1;
        v = PyLong_AsLongAndOverflow(i, &overflow);
        Py_DECREF(i);
    }
    if (v == -1 && PyErr_Occurred()) return -1;
    *code = (overflow || v < 0 || v > 7) ? -1 : (int)v;
    return 0;
}

static inline int as_double(PyObject *o, double *out) {
    if (PyFloat_CheckExact(o)) {
        *out = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    double v = PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) return -1;
    *out = v;
    return 0;
}

static PyObject *Firmware_home(FirmwareObject *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"q0_rad", "hall_code", "on_grid", NULL};
    PyObject *q0_obj, *code_obj;
    int on_grid = 0;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OO|p:home", kwlist, &q0_obj, &code_obj, &on_grid)) return NULL;
    if (need_init(self) < 0) return NULL;
    int code;
    if (as_code(code_obj, &code) < 0) return NULL;
    if (code < 0 || code == 7 || code == 0) {
        PyErr_Format(FirmwareError, "cannot home on invalid Hall code %R (valid: 1..6)", code_obj);
        return NULL;
    }
    double q0;
    if (as_double(q0_obj, &q0) < 0) return NULL;
    if (!isfinite(q0)) {
        PyErr_Format(FirmwareError, "cannot home at non-finite angle %R rad", q0_obj);
        return NULL;
    }
    const char *err = NULL;
    if (sdfc_fw_home(&self->fw, q0, code, on_grid, &err) < 0) {
        PyErr_SetString(PyExc_OverflowError, err);
        return NULL;
    }
    Py_RETURN_NONE;
}

/* max(-100, min(100, int(round(x)))) of a Python number, raising as Python does */
static int dyn_value(PyObject *o, double *out) {
    if (PyFloat_Check(o)) {
        double x = PyFloat_AS_DOUBLE(o);
        if (isnan(x)) {
            PyErr_SetString(PyExc_ValueError, MSG_NAN_TO_INT);
            return -1;
        }
        if (isinf(x)) {
            PyErr_SetString(PyExc_OverflowError, MSG_INF_TO_INT);
            return -1;
        }
        *out = dyn_round_clip(x);
        return 0;
    }
    PyObject *n;
    if (PyLong_Check(o)) {
        n = o;
        Py_INCREF(n);
    } else {   /* anything else: Python's round() then int(), as the reference */
        PyObject *r = PyObject_CallOneArg(builtin_round, o);
        if (r == NULL) return -1;
        n = PyNumber_Long(r);
        Py_DECREF(r);
        if (n == NULL) return -1;
    }
    int overflow;
    long long v = PyLong_AsLongLongAndOverflow(n, &overflow);
    Py_DECREF(n);
    if (v == -1 && PyErr_Occurred()) return -1;
    if (overflow) v = overflow > 0 ? 100 : -100;
    *out = (double)(v > 100 ? 100 : (v < -100 ? -100 : v));
    return 0;
}

static PyObject *Firmware_set_dynamics(FirmwareObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2) {
        PyErr_Format(PyExc_TypeError, "set_dynamics() takes 2 arguments (M_k, G_k), %zd given", nargs);
        return NULL;
    }
    if (need_init(self) < 0) return NULL;
    double m, g;
    if (dyn_value(args[0], &m) < 0 || dyn_value(args[1], &g) < 0) return NULL;
    sdfc_fw_set_dynamics(&self->fw, m, g);
    Py_RETURN_NONE;
}

static PyObject *Firmware_reset(FirmwareObject *self, PyObject *Py_UNUSED(ignored)) {
    if (need_init(self) < 0) return NULL;
    sdfc_fw_reset(&self->fw);
    Py_RETURN_NONE;
}

static PyObject *Firmware_configure(FirmwareObject *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"cfg", NULL};
    PyObject *cfg;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O:configure", kwlist, &cfg)) return NULL;
    if (need_init(self) < 0) return NULL;
    PyObject *r = PyObject_CallOneArg(validate_fn, cfg);   /* validate(cfg) first, as the reference */
    if (r == NULL) return NULL;
    Py_DECREF(r);
    static const char *const FIXED[] = {"joint", "pole_pairs", "hall_edges_per_rev", "gear_ratio", "dt_s"};
    PyObject *old = self->cfg;
    for (int k = 0; k < 5; k++) {
        PyObject *a = PyObject_GetAttrString(cfg, FIXED[k]);
        PyObject *b = a ? PyObject_GetAttrString(old, FIXED[k]) : NULL;
        if (b == NULL) {
            Py_XDECREF(a);
            return NULL;
        }
        int ne = PyObject_RichCompareBool(a, b, Py_NE);
        if (ne != 0) {
            if (ne > 0) {
                PyObject *joint = PyObject_GetAttrString(old, "joint");
                if (joint != NULL) {
                    PyErr_Format(FirmwareError, "%S: %s cannot change at run time (%R -> %R)", joint, FIXED[k], b, a);
                    Py_DECREF(joint);
                }
            }
            Py_DECREF(a);
            Py_DECREF(b);
            return NULL;
        }
        Py_DECREF(a);
        Py_DECREF(b);
    }
    fw_config c;
    if (read_config(cfg, &c) < 0) return NULL;
    fw_configure(&self->fw, &c);
    Py_INCREF(cfg);
    Py_SETREF(self->cfg, cfg);
    Py_RETURN_NONE;
}

static PyObject *Firmware_counters(FirmwareObject *self, PyObject *Py_UNUSED(ignored)) {
    if (need_init(self) < 0) return NULL;
    const sdfc_fw *fw = &self->fw;
    return Py_BuildValue("{sLsLsLsLsLsLsLsLsLsL}", "ticks", fw->ticks, "hall_invalid", fw->hall.invalid_count,
                         "hall_jumps", fw->hall.jump_count, "hall_double_steps", fw->hall.double_step_count,
                         "hall_gap_steps", fw->hall.gap_steps, "watchdog_events", fw->watchdog.events,
                         "dynamics_updates", fw->dynamics_updates, "final_approach_arrivals",
                         fw->final_approach.arrivals, "friction_adapt_ticks", fw->friction_adapt_ticks,
                         "gravity_adapt_ticks", fw->gravity_adapt_ticks);
}

/* _state(): the blocks' state under the reference's names (for the tests that compare both) */
static PyObject *Firmware_state(FirmwareObject *self, PyObject *Py_UNUSED(ignored)) {
    if (need_init(self) < 0) return NULL;
    const sdfc_fw *fw = &self->fw;
    const sdfc_fw_hall *h = &fw->hall;
    PyObject *errors = PyList_New(h->err_n);
    if (errors == NULL) return NULL;
    for (int k = 0; k < h->err_n; k++)
        PyList_SET_ITEM(errors, k, PyLong_FromLongLong(h->errors[(h->err_head + k) % SDFC_FW_HALL_ERRORS_MAX]));
    const sdfc_fw_edge_velocity *ev = &fw->edge_velocity;
    const sdfc_fw_winding *w = &fw->winding;
    const sdfc_fw_final_approach *fa = &fw->final_approach;
    return Py_BuildValue(
        "{s:(LiLLLLiiLNd), s:(dLdLii), s:(dddd), s:(dddd), s:(dddd), s:(dddd), s:d,"
        " s:(ddddddddiiL), s:(di), s:(di), s:(iddidLLLL), s:(LiL), s:L,"
        " s:(dd), s:L, s:(dLi), s:(ddd), s:L, s:d, s:L, s:(ddd)}",
        "hall", h->count, h->sector, h->invalid_count, h->jump_count, h->double_step_count, h->gap_steps,
        h->invalid, h->jump, h->tick, errors, h->origin_rad,
        "edge_velocity", ev->v_rad_s, ev->ticks_since_edge, ev->last_interval_s, ev->last_interval_ticks,
        ev->last_steps, ev->last_dir,
        "velocity_lpf", fw->velocity_lpf.y, fw->velocity_lpf.f_c, fw->velocity_lpf.alpha, fw->velocity_lpf.f_cached,
        "reference_lpf", fw->reference_lpf.y, fw->reference_lpf.f_c, fw->reference_lpf.alpha, fw->reference_lpf.f_cached,
        "servo_lpf", fw->servo_lpf.y, fw->servo_lpf.f_c, fw->servo_lpf.alpha, fw->servo_lpf.f_cached,
        "current_lpf", fw->current_lpf.y, fw->current_lpf.f_c, fw->current_lpf.alpha, fw->current_lpf.f_cached,
        "voltage_sign", fw->voltage_sign.sign,
        "winding", w->i_est, w->i_pred, w->e_hat, w->e_lo, w->e_hi, w->e_edge, w->v_applied, w->sign, w->decisive,
        w->predicted, w->lock,
        "velocity_pi", fw->velocity_pi.integral, fw->velocity_pi.saturated,
        "current_pi", fw->current_pi.integral, fw->current_pi.saturated,
        "final_approach", fa->state, fa->base_a, fa->ramp_a, fa->direction, fa->current_a, fa->arrivals,
        fa->coast_left, fa->last_error_huge ? (long long)0x7fffffffffffffffLL : fa->last_error, fa->ticks_since_edge,
        "watchdog", fw->watchdog.missing, fw->watchdog.fired, fw->watchdog.events,
        "overcurrent", fw->overcurrent.over,
        "dynamics_slopes", fw->dM, fw->dG, "cal_left", fw->cal_left,
        "cal", fw->cal_sum, fw->cal_n, fw->cal_moved,
        "sp", fw->sp_q, fw->sp_qd, fw->sp_qdd, "sp_age", fw->sp_age, "hold_q", fw->hold_q,
        "rest_ticks", fw->rest_ticks, "loop", fw->v_applied, fw->i_total, fw->i_servo);
}

/* tick(hall_code, current_a, q_d, qd_d, qdd_d, i_ff_a=None, elapsed_ticks=1, missed_hall_codes=()) */
static PyObject *Firmware_tick(FirmwareObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kwnames) {
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    PyObject *a[8] = {NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL};
    if (nargs > 8) {
        PyErr_Format(PyExc_TypeError, "tick() takes at most 8 arguments (%zd given)", nargs);
        return NULL;
    }
    for (Py_ssize_t k = 0; k < nargs; k++) a[k] = args[k];
    if (kwnames != NULL) {
        static const char *const NAMES[8] = {"hall_code", "current_a", "q_d", "qd_d", "qdd_d", "i_ff_a",
                                             "elapsed_ticks", "missed_hall_codes"};
        Py_ssize_t nkw = PyTuple_GET_SIZE(kwnames);
        for (Py_ssize_t k = 0; k < nkw; k++) {
            PyObject *name = PyTuple_GET_ITEM(kwnames, k);
            int slot = -1;
            for (int j = 5; j < 8; j++)
                if (name == s_tick_kw[j - 5]) slot = j;
            if (slot < 0)
                for (int j = 0; j < 8; j++)
                    if (PyUnicode_CompareWithASCIIString(name, NAMES[j]) == 0) slot = j;
            if (slot < 0) {
                PyErr_Format(PyExc_TypeError, "tick() got an unexpected keyword argument %R", name);
                return NULL;
            }
            if (a[slot] != NULL) {
                PyErr_Format(PyExc_TypeError, "tick() got multiple values for argument '%s'", NAMES[slot]);
                return NULL;
            }
            a[slot] = args[nargs + k];
        }
    }
    for (int j = 0; j < 5; j++) {
        if (a[j] == NULL) {
            PyErr_SetString(PyExc_TypeError,
                            "tick() missing required arguments (hall_code, current_a, q_d, qd_d, qdd_d)");
            return NULL;
        }
    }
    if (need_init(self) < 0) return NULL;
    sdfc_fw *fw = &self->fw;
    int code;
    double current, q_d = 0.0, qd_d = 0.0, qdd_d = 0.0, i_ff = 0.0;
    if (as_code(a[0], &code) < 0 || as_double(a[1], &current) < 0) return NULL;
    /* fresh setpoint: all three given (not None) and finite; converted in the reference's order, each
       only while the ones before are finite (isfinite short-circuits) */
    int have_sp = a[2] != Py_None && a[3] != Py_None && a[4] != Py_None;
    if (have_sp) {
        if (as_double(a[2], &q_d) < 0) return NULL;
        if (isfinite(q_d)) {
            if (as_double(a[3], &qd_d) < 0) return NULL;
            if (isfinite(qd_d) && as_double(a[4], &qdd_d) < 0) return NULL;
        }
        if (!(isfinite(q_d) && isfinite(qd_d) && isfinite(qdd_d))) have_sp = 0;
    }
    int have_ff = a[5] != NULL && a[5] != Py_None;
    if (have_ff && as_double(a[5], &i_ff) < 0) return NULL;
    long elapsed = 1;
    if (a[6] != NULL) {
        elapsed = PyLong_AsLong(a[6]);
        if (elapsed == -1 && PyErr_Occurred()) return NULL;
    }
    int stack_codes[16];
    int *missed = stack_codes;
    Py_ssize_t n_missed = 0;
    PyObject *seq = NULL;
    if (a[7] != NULL && !(PyTuple_CheckExact(a[7]) && PyTuple_GET_SIZE(a[7]) == 0)) {
        seq = PySequence_Fast(a[7], "tick(): missed_hall_codes must be iterable");
        if (seq == NULL) return NULL;
        n_missed = PySequence_Fast_GET_SIZE(seq);
        if (n_missed > 16) {
            if (n_missed > 0x7fffffff) {
                Py_DECREF(seq);
                return PyErr_NoMemory();
            }
            missed = PyMem_Malloc(sizeof(int) * (size_t)n_missed);
            if (missed == NULL) {
                Py_DECREF(seq);
                return PyErr_NoMemory();
            }
        }
        PyObject **items = PySequence_Fast_ITEMS(seq);
        for (Py_ssize_t k = 0; k < n_missed; k++) {
            if (as_code(items[k], &missed[k]) < 0) {
                if (missed != stack_codes) PyMem_Free(missed);
                Py_DECREF(seq);
                return NULL;
            }
        }
    }
    sdfc_fw_out out;
    sdfc_fw_tick(fw, code, current, have_sp, q_d, qd_d, qdd_d, have_ff, i_ff, elapsed, missed, (int)n_missed, &out);
    if (missed != stack_codes) PyMem_Free(missed);
    Py_XDECREF(seq);
    if (fw->tick_error != NULL) {
        PyErr_SetString(fw->tick_error == MSG_NAN_TO_INT ? PyExc_ValueError : PyExc_OverflowError, fw->tick_error);
        return NULL;
    }
    PyObject *res = make_output(&out);
    if (res == NULL) return NULL;
    Py_INCREF(res);
    Py_XSETREF(self->last_obj, res);
    self->last_serial = fw->out_serial;
    return res;
}

/* -- attributes (all read from the struct, so a tick run by C code shows here) -- */

static PyObject *get_cfg(FirmwareObject *self, void *c) {
    if (self->cfg == NULL) Py_RETURN_NONE;
    Py_INCREF(self->cfg);
    return self->cfg;
}
static PyObject *get_fault(FirmwareObject *self, void *c) {
    PyObject *v = PyLong_FromLong(self->fw.fault);
    if (v == NULL) return NULL;
    PyObject *r = PyObject_CallOneArg(Fault, v);   /* Fault(code), as the reference keeps it */
    Py_DECREF(v);
    return r;
}
static PyObject *get_status(FirmwareObject *self, void *c) { return PyLong_FromLong(self->fw.status); }
static PyObject *get_homed(FirmwareObject *self, void *c) { return PyBool_FromLong(self->fw.homed); }
static PyObject *get_M_k(FirmwareObject *self, void *c) { return PyLong_FromDouble(self->fw.M_k); }
static PyObject *get_G_k(FirmwareObject *self, void *c) { return PyLong_FromDouble(self->fw.G_k); }
static PyObject *get_q_hall(FirmwareObject *self, void *c) {
    return PyFloat_FromDouble((double)self->fw.hall.count * self->fw.res + self->fw.hall.origin_rad);
}
static PyObject *get_offset(FirmwareObject *self, void *c) { return PyFloat_FromDouble(self->fw.current_offset_a); }
static PyObject *get_rejected(FirmwareObject *self, void *c) {
    return PyBool_FromLong(self->fw.offset_calibration_rejected);
}
static PyObject *get_ticks(FirmwareObject *self, void *c) { return PyLong_FromLongLong(self->fw.ticks); }
static PyObject *get_age(FirmwareObject *self, void *c) { return PyLong_FromLongLong(self->fw.dynamics_age_ticks); }
static PyObject *get_updates(FirmwareObject *self, void *c) { return PyLong_FromLongLong(self->fw.dynamics_updates); }
static PyObject *get_friction_scale(FirmwareObject *self, void *c) { return PyFloat_FromDouble(self->fw.friction_scale); }
static PyObject *get_friction_adapt_ticks(FirmwareObject *self, void *c) {
    return PyLong_FromLongLong(self->fw.friction_adapt_ticks);
}
static PyObject *get_gravity_scale(FirmwareObject *self, void *c) { return PyFloat_FromDouble(self->fw.gravity_scale); }
static PyObject *get_gravity_adapt_ticks(FirmwareObject *self, void *c) {
    return PyLong_FromLongLong(self->fw.gravity_adapt_ticks);
}
static PyObject *get_hold_q(FirmwareObject *self, void *c) { return PyFloat_FromDouble(self->fw.hold_q); }
static PyObject *get_last(FirmwareObject *self, void *c) {
    if (!self->fw.have_last) Py_RETURN_NONE;
    if (self->last_obj == NULL || self->last_serial != self->fw.out_serial) {   /* ticked from C meanwhile */
        PyObject *o = make_output(&self->fw.last);
        if (o == NULL) return NULL;
        Py_XSETREF(self->last_obj, o);
        self->last_serial = self->fw.out_serial;
    }
    Py_INCREF(self->last_obj);
    return self->last_obj;
}

static PyGetSetDef Firmware_getset[] = {
    {"cfg", (getter)get_cfg, NULL, "the FirmwareConfig in use", NULL},
    {"fault", (getter)get_fault, NULL, "latched Fault code (Fault.NONE = 0: none)", NULL},
    {"status", (getter)get_status, NULL, "Status bits of the last output", NULL},
    {"homed", (getter)get_homed, NULL, "home() was called", NULL},
    {"M_k", (getter)get_M_k, NULL, "normalised inertia M_k (int, [-100, 100])", NULL},
    {"G_k", (getter)get_G_k, NULL, "normalised gravity G_k (int, [-100, 100])", NULL},
    {"q_hall_rad", (getter)get_q_hall, NULL, "Hall position [rad] (count * resolution + origin)", NULL},
    {"current_offset_a", (getter)get_offset, NULL, "current-sensor offset [A] from the calibration", NULL},
    {"offset_calibration_rejected", (getter)get_rejected, NULL, "the offset calibration was implausible", NULL},
    {"ticks", (getter)get_ticks, NULL, "ticks run", NULL},
    {"dynamics_age_ticks", (getter)get_age, NULL, "ticks since the last set_dynamics", NULL},
    {"dynamics_updates", (getter)get_updates, NULL, "set_dynamics calls", NULL},
    {"friction_scale", (getter)get_friction_scale, NULL, "lambda: the friction adaptation's scale of the SDFC's friction terms", NULL},
    {"friction_adapt_ticks", (getter)get_friction_adapt_ticks, NULL, "ticks that updated lambda", NULL},
    {"gravity_scale", (getter)get_gravity_scale, NULL, "mu: the gravity adaptation's scale of the SDFC's gravity term", NULL},
    {"gravity_adapt_ticks", (getter)get_gravity_adapt_ticks, NULL, "ticks that updated mu", NULL},
    {"last", (getter)get_last, NULL, "the last TickOutput (None before the first tick)", NULL},
    {"_hold_q", (getter)get_hold_q, NULL, "watchdog hold position [rad]", NULL},
    {NULL}
};

static PyMethodDef Firmware_methods[] = {
    {"tick", (PyCFunction)(void (*)(void))Firmware_tick, METH_FASTCALL | METH_KEYWORDS,
     "tick(hall_code, current_a, q_d, qd_d, qdd_d, i_ff_a=None, elapsed_ticks=1, missed_hall_codes=()) -> TickOutput\n"
     "One 1 ms interrupt (JointFirmware.tick)."},
    {"home", (PyCFunction)(void (*)(void))Firmware_home, METH_VARARGS | METH_KEYWORDS,
     "home(q0_rad, hall_code): homing reference (JointFirmware.home)"},
    {"set_dynamics", (PyCFunction)(void (*)(void))Firmware_set_dynamics, METH_FASTCALL,
     "set_dynamics(M_k, G_k): normalised dynamics (JointFirmware.set_dynamics)"},
    {"reset", (PyCFunction)Firmware_reset, METH_NOARGS, "leave the fault state (JointFirmware.reset)"},
    {"configure", (PyCFunction)(void (*)(void))Firmware_configure, METH_VARARGS | METH_KEYWORDS,
     "configure(cfg): new constants at run time (JointFirmware.configure)"},
    {"counters", (PyCFunction)Firmware_counters, METH_NOARGS, "event counters (JointFirmware.counters)"},
    {"_state", (PyCFunction)Firmware_state, METH_NOARGS, "the blocks' state, for tests"},
    {NULL}
};

static PyTypeObject Firmware_Type = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "sdfc.firmware._cfirmware.Firmware",
    .tp_doc = "Firmware(cfg): one joint's driver firmware, compiled; a drop-in for JointFirmware "
              "(sdfc/firmware/kernel.py).",
    .tp_basicsize = sizeof(FirmwareObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = Firmware_new,
    .tp_init = (initproc)Firmware_init,
    .tp_dealloc = (destructor)Firmware_dealloc,
    .tp_traverse = (traverseproc)Firmware_traverse,
    .tp_clear = (inquiry)Firmware_clear,
    .tp_methods = Firmware_methods,
    .tp_getset = Firmware_getset,
};

/* the other engineer's _driver_loop.c provides the strong one when it is compiled in */
__attribute__((weak)) int sdfc_loop_register(PyObject *m) {
    (void)m;
    return 0;
}

static struct PyModuleDef firmware_module = {
    PyModuleDef_HEAD_INIT, "sdfc.firmware._cfirmware",
    "Compiled joint firmware (sdfc/firmware/kernel.py): Firmware, a drop-in for JointFirmware.", -1, NULL,
};

static PyObject *import_attr(const char *module, const char *name) {
    PyObject *m = PyImport_ImportModule(module);
    if (m == NULL) return NULL;
    PyObject *a = PyObject_GetAttrString(m, name);
    Py_DECREF(m);
    return a;
}

/* TickOutput's slot offsets, so make_output fills a real TickOutput without running its __init__ */
static void find_output_slots(void) {
    tick_output_type = NULL;
    if (!PyType_Check(TickOutput)) return;
    PyTypeObject *tp = (PyTypeObject *)TickOutput;
    for (int k = 0; k < N_OUT; k++) {
        PyObject *d = PyDict_GetItemString(tp->tp_dict, OUT_FIELDS[k]);   /* borrowed */
        if (d == NULL || !Py_IS_TYPE(d, &PyMemberDescr_Type)) return;
        PyMemberDef *md = ((PyMemberDescrObject *)d)->d_member;
        if (md->type != T_OBJECT_EX || (md->flags & READONLY)) return;
        out_offset[k] = md->offset;
    }
    if (tp->tp_alloc == NULL) return;
    tick_output_type = tp;
}

PyMODINIT_FUNC PyInit__cfirmware(void) {
    if (FirmwareError == NULL) {
        FirmwareError = import_attr("sdfc.errors", "FirmwareError");
        ConfigError = FirmwareError ? import_attr("sdfc.errors", "ConfigError") : NULL;
        validate_fn = ConfigError ? import_attr("sdfc.firmware.config", "validate") : NULL;
        TickOutput = validate_fn ? import_attr("sdfc.firmware.joint_firmware", "TickOutput") : NULL;
        Fault = TickOutput ? import_attr("sdfc.firmware.status", "Fault") : NULL;
        builtin_round = Fault ? import_attr("builtins", "round") : NULL;
        if (builtin_round == NULL) return NULL;
        find_output_slots();
        const char *kw[3] = {"i_ff_a", "elapsed_ticks", "missed_hall_codes"};
        for (int k = 0; k < 3; k++) {
            s_tick_kw[k] = PyUnicode_InternFromString(kw[k]);
            if (s_tick_kw[k] == NULL) return NULL;
        }
    }
    if (PyType_Ready(&Firmware_Type) < 0) return NULL;
    PyObject *m = PyModule_Create(&firmware_module);
    if (m == NULL) return NULL;
    Py_INCREF(&Firmware_Type);
    if (PyModule_AddObject(m, "Firmware", (PyObject *)&Firmware_Type) < 0) {
        Py_DECREF(&Firmware_Type);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "HALL_ERRORS_MAX", SDFC_FW_HALL_ERRORS_MAX) < 0
        || PyModule_AddIntConstant(m, "TICK_OUTPUT_DIRECT", tick_output_type != NULL) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    if (sdfc_loop_register(m) == -1) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ImportError, "sdfc_loop_register failed");
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
