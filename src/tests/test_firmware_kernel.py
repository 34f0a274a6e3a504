"""The compiled joint firmware (sdfc/firmware/kernel.py, _firmware.c) against the Python reference.

Tick by tick, bit for bit: every TickOutput field (NaN-aware, else the same bits), the counters,
the attributes other code reads and the blocks' state (Firmware._state() against the
JointFirmware's blocks), over (a) each joint's closed loop on a small motor model through a move
with stops, with every current-sign method, back-EMF estimate, final approach, SDFC, dynamics
extrapolation and external feedforward setting, and (b) adversarial inputs: invalid and jumping
Hall codes, missed codes with late ticks, NaN / inf / huge setpoints, watchdog gaps, over-current
and Hall faults, reset, configure mid-run, homing twice, rejected calibrations, and a seeded fuzz
of all of it. Exceptions must match in type and message, and the state after them too. Then the
kernel's choice, fallback and build (sources, cache key, the weak sdfc_loop_register).
"""
import math
import os
import random
import struct
import subprocess
import sys
import warnings
from dataclasses import replace

import pytest

from sdfc.errors import ConfigError, FirmwareError
from sdfc.firmware import JointFirmware, TickOutput, load
from sdfc.firmware import kernel as fw_kernel
from sdfc.firmware.hall import CODE_OF_SECTOR, code_of_count

DT = 0.001
JOINTS = ("J1", "J2", "J3", "J4", "J5", "J6", "J7")
HUGE = 0x7FFFFFFFFFFFFFFF   # Firmware._state()'s final_approach._last_error beyond 2**62 counts


@pytest.fixture(scope="module")
def cmod():
    """The compiled module; skip (with the reason) where it cannot be built."""
    try:
        return fw_kernel.load()
    except fw_kernel.KernelUnavailable as exc:
        pytest.skip(f"compiled firmware unavailable here: {exc}")


# --- comparing ------------------------------------------------------------------------------------

def same(a, b) -> bool:
    """Equal values of the same kind; floats to the bit (any NaN equals any NaN)."""
    if isinstance(a, (tuple, list)):
        return isinstance(b, (tuple, list)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, float) or isinstance(b, float):
        if not (isinstance(a, (float, int)) and isinstance(b, (float, int))):
            return False
        a, b = float(a), float(b)
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return struct.pack("<d", a) == struct.pack("<d", b)
    return a == b


FIELDS = ("duty", "i_servo_a", "i_sdfc_a", "i_total_a", "i_measured_a", "i_filtered_a", "q_hall_rad",
          "qd_filtered_rad_s", "voltage_v", "status", "fault")


def out_fields(o):
    return tuple(getattr(o, f) for f in FIELDS)


def py_state(fw: JointFirmware) -> dict:
    """The reference's block state in the layout of Firmware._state()."""
    h, ev, w, fa = fw.hall, fw.edge_velocity, fw.winding, fw.final_approach

    def lpf(f):
        return (f.y, f.f_c, f._alpha, f._f_cached)
    last_error = fa._last_error if abs(fa._last_error) < 2 ** 62 else HUGE
    return {
        "hall": (h.count, h.sector, h.invalid_count, h.jump_count, h.double_step_count, h.gap_steps,
                 int(h.invalid), int(h.jump), h._tick, list(h._errors), h.origin_rad),
        "edge_velocity": (ev.v_rad_s, ev._ticks_since_edge, ev._last_interval_s, ev._last_interval_ticks,
                          ev._last_steps, ev._last_dir),
        "velocity_lpf": lpf(fw.velocity_lpf), "reference_lpf": lpf(fw.reference_lpf),
        "servo_lpf": lpf(fw.servo_lpf), "current_lpf": lpf(fw.current_lpf),
        "voltage_sign": fw.voltage_sign.sign,
        "winding": (w.i_est, w.i_pred, w.e_hat, w.e_lo, w.e_hi, w.e_edge, w.v_applied, w.sign, int(w.decisive),
                    int(w.predicted), w.lock),
        "velocity_pi": (fw.velocity_pi.integral, fw.velocity_pi.saturated),
        "current_pi": (fw.current_pi.integral, fw.current_pi.saturated),
        "final_approach": (fa.state, fa.base_a, fa.ramp_a, fa.direction, fa.current_a, fa.arrivals, fa.coast_left,
                           last_error, fa._ticks_since_edge),
        "watchdog": (fw.watchdog.missing, int(fw.watchdog.fired), fw.watchdog.events),
        "overcurrent": fw.overcurrent.over,
        "dynamics_slopes": (float(fw._dM), float(fw._dG)),
        "cal_left": fw._cal_left,
        "cal": (getattr(fw, "_cal_sum", 0.0), getattr(fw, "_cal_n", 0), int(getattr(fw, "_cal_moved", False))),
        "sp": tuple(float(x) for x in fw._sp), "sp_age": fw._sp_age, "hold_q": fw._hold_q,
        "rest_ticks": fw._rest_ticks, "loop": (fw._v_applied, fw._i_total, fw._i_servo),
    }


ATTRS = ("fault", "status", "homed", "M_k", "G_k", "q_hall_rad", "current_offset_a", "offset_calibration_rejected",
         "ticks", "dynamics_age_ticks", "dynamics_updates", "_hold_q", "friction_scale", "friction_adapt_ticks",
         "gravity_scale", "gravity_adapt_ticks")


class Pair:
    """The reference and the compiled firmware, driven alike; every call compares them."""

    def __init__(self, cmod, cfg, state_every=1):
        self.py, self.c = JointFirmware(cfg), cmod.Firmware(cfg)
        self.state_every = state_every
        self.n = 0
        self.errors = []   # exception types both raised
        self.check(full=True)

    def _call(self, name, *args, **kw):
        results, errors = [], []
        for fw in (self.py, self.c):
            try:
                results.append(getattr(fw, name)(*args, **kw))
                errors.append(None)
            except Exception as exc:  # noqa: BLE001 - compared below
                results.append(None)
                # a wrong argument type: TypeError from both, the messages differ (kernel.py docstring)
                errors.append((type(exc), "" if type(exc) is TypeError else str(exc)))
        assert errors[0] == errors[1], (name, args, kw, errors)
        if errors[0] is not None:
            self.errors.append(errors[0][0])
        return results, errors[0]

    def tick(self, *args, **kw):
        (po, co), err = self._call("tick", *args, **kw)
        if err is None:
            assert type(co) is TickOutput
            assert same(out_fields(po), out_fields(co)), (self.n, args, kw, po, co)
            if not any(isinstance(v, float) and math.isnan(v) for v in out_fields(po)):
                assert po == co
        self.n += 1
        self.check(full=self.n % self.state_every == 0)
        return po, err

    def call(self, name, *args, **kw):
        _, err = self._call(name, *args, **kw)
        self.check(full=True)
        return err

    def check(self, full=True):
        p, c = self.py, self.c
        for a in ATTRS:
            assert same(getattr(p, a), getattr(c, a)), (self.n, a, getattr(p, a), getattr(c, a))
            assert type(getattr(p, a)) is type(getattr(c, a)), (a, type(getattr(p, a)), type(getattr(c, a)))
        assert c.cfg is p.cfg
        assert p.counters() == c.counters()
        if p.last is None:
            assert c.last is None
        else:
            assert same(out_fields(p.last), out_fields(c.last))
        if full:
            ps, cs = py_state(p), c._state()
            assert same(ps, cs), (self.n, {k: (ps[k], cs[k]) for k in ps if not same(ps[k], cs[k])})


# --- (a) closed loops -----------------------------------------------------------------------------

class MotorDouble:
    """A minimal test double of one joint (test_firmware_joint.py's): winding, inertia, Coulomb +
    viscous friction, static friction; SI units, joint side."""

    def __init__(self, cfg, J=0.6, coulomb_a=0.3, viscous_a_per_rad_s=0.7, r=1.2, l=0.0012):
        self.cfg, self.J, self.r, self.l = cfg, J, r, l
        self.ktn = cfg.k_t_nm_per_a * cfg.gear_ratio
        self.fc, self.fv = coulomb_a * self.ktn, viscous_a_per_rad_s * self.ktn
        self.q = self.qd = self.i = 0.0

    def code(self):
        th = self.cfg.pole_pairs * self.cfg.gear_ratio * self.q + math.pi / 6
        return CODE_OF_SECTOR[int(math.floor(th / (math.pi / 3))) % 6]

    def step(self, duty, n=5):
        h = DT / n
        for _ in range(n):
            self.i += (duty * self.cfg.bus_voltage_v - self.r * self.i - self.ktn * self.qd) / self.l * h
            tau = self.ktn * self.i
            if self.qd == 0.0 and abs(tau) <= 1.2 * self.fc:
                continue
            f = self.fc * math.copysign(1.0, self.qd if self.qd else tau) + self.fv * self.qd
            qd = self.qd + (tau - f) / self.J * h
            self.qd = 0.0 if self.qd and qd * self.qd < 0 else qd
            self.q += self.qd * h


def move_with_stops(k):
    """(q_d, qd_d, qdd_d) [rad, rad/s, rad/s^2] at tick k: 0 -> 0.2 rad, rest, -> 0.05 rad, rest."""
    def seg(t, q0, q1, v, t_acc=0.15):
        d = q1 - q0
        s = 1.0 if d >= 0 else -1.0
        a = v / t_acc
        t_end = abs(d) / v + t_acc
        if t < t_acc:
            return q0 + s * 0.5 * a * t * t, s * a * t, s * a
        if t < t_end - t_acc:
            return q0 + s * (0.5 * a * t_acc ** 2 + v * (t - t_acc)), s * v, 0.0
        if t < t_end:
            r = t_end - t
            return q1 - s * 0.5 * a * r * r, s * a * r, -s * a
        return q1, 0.0, 0.0
    t = k * DT
    if t < 1.2:
        return seg(t, 0.0, 0.2, 0.6)
    return seg(t - 1.2, 0.2, 0.05, 0.4)


# a posture map whose span the move crosses (0 -> 0.2 -> 0.05 rad) and leaves below its first knot
POSTURE_MAP = {"posture_q_min_rad": 0.01, "posture_q_max_rad": 0.25,
               "posture_i_a": [0.05 * math.sin(0.7 * n) - 0.02 for n in range(13)]}

# the friction adaptation on, fast enough that lambda moves a lot within the case, from a scale off 1
FRICTION_ADAPTATION = {"friction_adapt_rate_per_s": 4.0, "adapt_min_speed_rad_s": 0.1,
                       "adapt_max_accel_rad_s2": 0.05, "friction_scale": 1.15, "friction_scale_limit": 0.5}
# with the gravity scale too (the joint NLMS step), from a scale off 1; and the gravity scale alone
BOTH_ADAPTATIONS = {**FRICTION_ADAPTATION, "gravity_adapt_rate_per_s": 3.0, "gravity_scale": 0.9,
                    "gravity_scale_limit": 0.6}
GRAVITY_ADAPTATION = {"gravity_adapt_rate_per_s": 3.0, "gravity_scale": 1.2, "gravity_scale_limit": 0.6}

METHODS = [(j, m, e) for j in JOINTS for m in ("voltage", "model", "hybrid") for e in ("velocity", "observer")]


@pytest.mark.parametrize("index", range(len(METHODS)),
                         ids=[f"{j}-{m}-{e}" for j, m, e in METHODS])
def test_closed_loop_tick_by_tick(cmod, index):
    joint, method, emf = METHODS[index]
    bits = index % 16   # over the 42 cases every combination of the four switches comes up
    fa_on, sdfc_on, extrap_on, ff_on = bool(bits & 1), bool(bits & 2), bool(bits & 4), bool(bits & 8)
    cfg = load(joint, {"current_sign_method": method, "back_emf_estimate": emf, "final_approach_enabled": fa_on,
                       "sdfc_enabled": sdfc_on, "dynamics_extrapolation_enabled": extrap_on,
                       "final_approach_settle_ticks": 60, "filter_velocity_reference": bool(index % 3 == 0),
                       **(POSTURE_MAP if index % 5 in (1, 2) else {}),
                       **({1: FRICTION_ADAPTATION, 2: BOTH_ADAPTATIONS}.get(index % 3, {})
                          if index % 7 else GRAVITY_ADAPTATION)})
    assert cfg.posture_map_enabled == (sdfc_on and index % 5 in (1, 2))
    pair = Pair(cmod, cfg, state_every=7)
    motor = MotorDouble(cfg)
    pair.tick(motor.code(), 0.0, None, None, None)     # before homing
    pair.call("home", 0.0, motor.code())
    statuses, q_max = 0, 0.0
    for k in range(2200):
        q_d, qd_d, qdd_d = move_with_stops(k)
        if k % 20 == 3:   # 50 Hz dynamics, floats as the node passes them (halves round to even)
            pair.call("set_dynamics", 30.5 + 20.0 * math.sin(k * 0.003), -40.0 + 12.5 * math.cos(k * 0.002))
        i_ff = None
        if ff_on:
            i_ff = motor.J / motor.ktn * qdd_d + (0.3 * math.copysign(1.0, qd_d) + 0.7 * qd_d if qd_d else 0.0)
        out, err = pair.tick(motor.code(), abs(motor.i) + 0.02, q_d, qd_d, qdd_d, i_ff_a=i_ff)
        assert err is None
        statuses |= out.status
        motor.step(out.duty)
        q_max = max(q_max, motor.q)
    assert pair.py.homed and not pair.py.offset_calibration_rejected and pair.py.current_offset_a > 0.0
    assert q_max > 0.05   # it moved (the comparison is not vacuous)
    if index % 7 and index % 3 and sdfc_on and not ff_on:   # the adaptation ran: lambda left its start
        assert pair.py.friction_adapt_ticks > 100 and abs(pair.py.friction_scale - 1.15) > 1e-3
    if (index % 3 == 2 or not index % 7) and sdfc_on and not ff_on and cfg.k_g != 0.0:   # and mu its own
        assert pair.py.gravity_adapt_ticks > 100 and abs(pair.py.gravity_scale - (1.2 if not index % 7 else 0.9)) > 1e-3
    if fa_on:
        assert statuses & (256 | 512)            # FINAL_APPROACH or HOLDING was reached


# --- (b) adversarial ------------------------------------------------------------------------------

def homed_pair(cmod, joint="J2", state_every=1, **over):
    cfg = load(joint, over)
    pair = Pair(cmod, cfg, state_every=state_every)
    pair.call("home", 0.01, code_of_count(0))
    for _ in range(cfg.current_offset_calibration_ticks):
        pair.tick(code_of_count(0), 0.03, None, None, None)
    return pair


def walk(count):
    return code_of_count(count)


def test_invalid_codes_jumps_and_missed_codes(cmod):
    for accept in (False, True):
        pair = homed_pair(cmod, "J6", hall_accept_double_step=accept, hall_error_limit=40,
                          hall_error_window_ticks=300)
        n = 0
        for k in range(900):
            q = n * pair.py.cfg.resolution_rad
            r = k % 37
            if r == 5:
                code = 0
            elif r == 9:
                code = 7
            elif r == 11:
                code = (-1, 8, 99, 10 ** 30)[k % 4]
            elif r == 14:
                n += 2
                code = walk(n)                   # +-2 jump (a double step when plausible)
            elif r == 20:
                n += 3
                code = walk(n)                   # ambiguous 3-sector jump
            elif r == 25:
                n -= 2
                code = walk(n)
            else:
                n += 1 if (k // 150) % 2 == 0 else -1
                code = walk(n)
            kw = {}
            if k % 13 == 0:   # a late tick: codes of the ticks missed, and ticks no history covers
                missed = [walk(n - 2), walk(n - 1), 0 if k % 26 == 0 else walk(n)]
                kw = dict(elapsed_ticks=1 + k % 4, missed_hall_codes=missed)
            elif k % 17 == 0:
                kw = dict(elapsed_ticks=2 + k % 3)  # late, no history: sectors passed counted
            elif k % 29 == 0:
                kw = dict(missed_hall_codes=(walk(n),), elapsed_ticks=0)
            pair.tick(code, 0.5 + 0.1 * math.sin(k), q + 0.002, 0.6, 0.0, **kw)
        c = pair.c.counters()
        assert c["hall_invalid"] > 0 and c["hall_jumps"] > 0 and c["hall_gap_steps"] > 0
        if accept:
            assert c["hall_double_steps"] > 0


def test_hall_fault_reset_and_rehome(cmod):
    pair = homed_pair(cmod, hall_error_limit=5, hall_error_window_ticks=50)
    for k in range(40):
        pair.tick(0 if k % 3 == 0 else walk(0), 0.2, 0.0, 0.0, 0.0)
    assert int(pair.py.fault) == 1
    for k in range(10):                           # faulted: duty 0, state still tracked
        pair.tick(walk(k // 3), 0.2, 0.001 * k, 0.1, 0.0)
    pair.call("reset")
    for k in range(100):
        pair.tick(walk(k // 10), 0.2, None if k < 30 else 0.002 * k, 0.2, 0.0)
    pair.call("home", 0.3, walk(5))               # home twice: a new reference mid-run
    for k in range(60):
        pair.tick(walk(5 + k // 10), 0.1, 0.3 + 0.001 * k, 0.1, 0.0)
    assert pair.py.hall.origin_rad != 0.0          # 0.3 rad is off the count grid: the origin carries it
    pair.call("home", 0.31, walk(6), on_grid=True)   # a rejoin's homing: on the count grid
    assert pair.py.hall.origin_rad == 0.0
    for k in range(30):
        pair.tick(walk(6 + k // 10), 0.1, 0.31 + 0.001 * k, 0.1, 0.0)
    assert pair.call("home", 0.0, 0) is not None  # invalid code: FirmwareError, same message
    assert pair.call("home", 0.0, 7)[0] is FirmwareError
    assert pair.call("home", math.nan, 1)[0] is FirmwareError
    assert pair.call("home", math.inf, 1)[0] is FirmwareError
    assert pair.call("home", 1e308, 1)[0] is OverflowError   # round(inf) in the reference
    assert pair.call("home", 0.0, 3.0)[0] is TypeError
    for k in range(30):
        pair.tick(walk(5), 0.1, 0.3, 0.0, 0.0)


def test_overcurrent_fault_reset_and_watchdog_gaps(cmod):
    pair = homed_pair(cmod, "J1", overcurrent_ticks=5, watchdog_ticks=8)
    for k in range(200):
        cur = 50.0 if 40 <= k < 48 else (8.0 if 60 <= k < 63 else 0.4)
        sp = (0.001 * k, 0.05, 0.0) if (k < 100 or k > 130) else (None, None, None)
        pair.tick(walk(k // 20), cur, *sp)
        if k == 70:
            assert int(pair.py.fault) == 2
            pair.call("reset")
    for k in range(60):                            # gaps shorter and longer than the watchdog
        fresh = (k % 25) < 3
        pair.tick(walk(10), 0.3, 0.05 if fresh else None, 0.1 if fresh else None, 0.0 if fresh else None)
    assert pair.py.counters()["watchdog_events"] >= 2
    pair.call("reset")                             # reset without a fault
    pair.tick(walk(10), 0.3, None, None, None)


def test_non_finite_and_huge_setpoints_and_currents(cmod):
    for fa_on in (True, False):
        pair = homed_pair(cmod, "J3", final_approach_enabled=fa_on, watchdog_ticks=30)
        nan, inf = math.nan, math.inf
        cases = [(nan, 0.1, 0.0), (0.1, inf, 0.0), (0.1, 0.1, -inf), (None, 0.1, 0.0), (0.1, None, 0.0),
                 (0.1, 0.1, None), (1e300, 0.0, 0.0), (-1e306, 0.0, 0.0), (1e-300, 5e-324, 0.0),
                 (0.02, 1e308, 0.0), (0.0, -0.0, -0.0), (1, 2, 0)]
        for k in range(400):
            sp = cases[k % len(cases)] if k % 3 else (0.0005 * k, 0.5, 0.0)
            cur = (nan, inf, -1.0, 0.0, 1e-320, 3)[k % 6] if k % 5 == 0 else 0.3
            pair.tick(walk(k // 25), cur, *sp, i_ff_a=(nan if k % 50 == 7 else None))
        for k in range(40):   # qd_d = 1e308 then a gap: the extrapolated q_d overflows
            pair.tick(walk(16), 0.3, *((0.0, 1e308, 0.0) if k % 20 == 0 else (None, None, None)))
        for k in range(40):
            pair.tick(walk(16), 0.3, 0.05, 0.0, 0.0)
        # round(inf) of the final approach: OverflowError from both (and the same state after it)
        assert (OverflowError in pair.errors) == fa_on
    # documented deviations (kernel.py): a wrong argument type raises before the compiled tick changes
    # anything (the reference counted the tick first); an angle beyond 2**62 counts is refused
    _, err = pair._call("tick", walk(0), "x", 0.0, 0.0, 0.0)
    assert err[0] is TypeError and pair.py.ticks == pair.c.ticks + 1
    pair.py.home(1e300, walk(0))
    with pytest.raises(OverflowError, match="2\\*\\*62"):
        pair.c.home(1e300, walk(0))


def test_dynamics_values_and_extrapolation(cmod):
    pair = homed_pair(cmod, "J2", dynamics_extrapolation_enabled=True, dynamics_stale_ticks=15)
    values = [0.5, 1.5, 2.5, -0.5, -2.5, 99.5, 100.4, 1e300, -1e300, 7, -300, True, 0.0, -0.0, 49.999999]
    for k in range(300):
        if k % 9 == 0:
            v = values[(k // 9) % len(values)]
            pair.call("set_dynamics", v, values[(k // 9 + 3) % len(values)])
        if k % 61 == 0:
            assert pair.call("set_dynamics", math.nan, 1.0)[0] is ValueError
            assert pair.call("set_dynamics", 1.0, math.inf)[0] is OverflowError
        pair.tick(walk(k // 30), 0.3, 0.002 * k, 0.3 if k % 40 < 30 else 0.0, 0.1)
    assert pair.py.dynamics_updates > 0


def test_configure_mid_run_and_refused_changes(cmod):
    cfg = load("J1", {"final_approach_settle_ticks": 20})
    pair = homed_pair(cmod, "J1", final_approach_settle_ticks=20)
    for k in range(120):
        pair.tick(walk(3), 0.2, 0.0, 0.0, 0.0)     # error of 3 counts: final approach, then hold
    assert pair.py.final_approach.state != 0
    changes = [dict(final_approach_enabled=False), dict(velocity_kp_a_per_rad_s=0.9, sdfc_enabled=False),
               dict(current_sign_method="model", back_emf_estimate="observer", hall_error_limit=3),
               dict(final_approach_enabled=True, velocity_lpf_min_hz=5.0, current_lpf_max_hz=300.0,
                    watchdog_ticks=3, overcurrent_limit_a=0.5, overcurrent_ticks=2)]
    for ch in changes:
        assert pair.call("configure", cfg.with_changes(**ch)) is None
        for k in range(40):
            pair.tick(walk(3 + k // 20), 0.2 + 0.01 * k, 0.01 if k % 7 else None, 0.0, 0.0)
    for name, value in (("gear_ratio", 100.0), ("joint", "J2"), ("dt_s", 0.002), ("pole_pairs", 5)):
        changed = {"joint": replace(cfg, joint="J2"), "pole_pairs": cfg.with_changes(pole_pairs=5, hall_edges_per_rev=30)}
        err = pair.call("configure", changed.get(name) or cfg.with_changes(**{name: value}))
        assert err[0] is FirmwareError and f"{name} cannot change" in err[1]
    assert pair.call("configure", replace(cfg, velocity_lpf_max_hz=1e6))[0] is ConfigError
    pair.tick(walk(3), 0.2, 0.0, 0.0, 0.0)


def test_configure_with_changed_gear_ratio_raises_the_same_firmware_error(cmod):
    cfg = load("J4")
    msgs = []
    for fw in (JointFirmware(cfg), cmod.Firmware(cfg)):
        with pytest.raises(FirmwareError, match="gear_ratio cannot change at run time") as info:
            fw.configure(cfg.with_changes(gear_ratio=cfg.gear_ratio + 1.0))
        msgs.append(str(info.value))
        with pytest.raises(FirmwareError, match="joint cannot change"):
            fw.configure(replace(cfg, joint="J5"))
    assert msgs[0] == msgs[1] and "J4" in msgs[0]


def test_rejected_calibrations(cmod):
    cases = [lambda k: (walk(k // 5), 0.02),        # the joint moved while calibrating
             lambda k: (walk(0), 0.5),              # offset above current_offset_max_a
             lambda k: (walk(0), math.nan if k == 3 else 0.01),
             lambda k: (0 if k % 4 == 0 else walk(0), -0.2)]   # invalid codes, a negative offset
    for case in cases:
        cfg = load("J5")
        pair = Pair(cmod, cfg)
        pair.call("home", 0.0, walk(0))
        for k in range(cfg.current_offset_calibration_ticks + 30):
            code, cur = case(k)
            pair.tick(code, cur, 0.0, 0.0, 0.0, missed_hall_codes=[walk(0)] if k % 6 == 1 else ())
    assert pair.py.offset_calibration_rejected is False and pair.py.current_offset_a < 0.0
    moved = Pair(cmod, load("J5"))
    moved.call("home", 0.0, walk(0))
    for k in range(30):
        moved.tick(walk(k // 5), 0.02, 0.0, 0.0, 0.0)
    assert moved.py.offset_calibration_rejected is True


@pytest.mark.parametrize("seed", range(6))
def test_fuzz(cmod, seed):
    rng = random.Random(seed)
    joint = JOINTS[seed % 7]
    over = {"current_sign_method": rng.choice(["voltage", "model", "hybrid"]),
            "back_emf_estimate": rng.choice(["velocity", "observer"]),
            "final_approach_enabled": rng.random() < 0.7, "sdfc_enabled": rng.random() < 0.7,
            "dynamics_extrapolation_enabled": rng.random() < 0.5, "hall_accept_double_step": rng.random() < 0.5,
            "watchdog_ticks": rng.choice([2, 20]), "overcurrent_ticks": rng.choice([3, 50]),
            "final_approach_settle_ticks": rng.choice([0, 10]), "final_approach_window_counts": rng.choice([1, 80]),
            "hall_error_limit": rng.choice([3, 10, 1024]), "current_offset_calibration_ticks": rng.choice([0, 5])}
    cfg = load(joint, over)
    pair = Pair(cmod, cfg, state_every=3)
    n = 0
    specials = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e-308, 5e-324, 3, None]
    for k in range(2500):
        r = rng.random()
        if r < 0.01:
            pair.call("home", rng.choice([0.0, 0.1, -3.0, math.nan, math.inf]), rng.randrange(-1, 9))
            continue
        if r < 0.015:
            pair.call("reset")
            continue
        if r < 0.02:
            pair.call("configure", cfg.with_changes(final_approach_enabled=rng.random() < 0.5,
                                                    velocity_ki_a_per_rad=rng.uniform(0.0, 50.0)))
            continue
        if r < 0.07:
            pair.call("set_dynamics", rng.choice([rng.uniform(-150, 150), rng.randrange(-120, 120), 0.5]),
                      rng.choice([rng.uniform(-150, 150), -2.5, math.nan if rng.random() < 0.1 else 1.0]))
        n += rng.choice([0, 0, 1, -1, 1, 2, -2, 3])
        code = walk(n) if rng.random() > 0.05 else rng.choice([0, 7, -5, 12])
        q = n * cfg.resolution_rad
        sp = [q + rng.gauss(0, 0.01), rng.gauss(0, 0.3), rng.gauss(0, 1.0)]
        if rng.random() < 0.15:
            sp[rng.randrange(3)] = rng.choice(specials)
        if rng.random() < 0.1:
            sp = [None, None, None]
        cur = abs(rng.gauss(0.5, 1.0)) if rng.random() > 0.03 else rng.choice([math.nan, 100.0, math.inf])
        kw = {}
        if rng.random() < 0.1:
            kw["i_ff_a"] = rng.uniform(-2, 2)
        if rng.random() < 0.05:
            kw["elapsed_ticks"] = rng.randrange(0, 6)
            kw["missed_hall_codes"] = [walk(n - i) for i in range(rng.randrange(0, 4), 0, -1)]
        pair.tick(code, cur, *sp, **kw)


# --- the kernel: choice, fallback, build ----------------------------------------------------------

def test_make_firmware_choice_and_environment(cmod, monkeypatch):
    cfg = load("J1")
    assert type(fw_kernel.make_firmware(cfg, "compiled")) is cmod.Firmware
    assert type(fw_kernel.make_firmware(cfg, "python")) is JointFirmware
    monkeypatch.setenv("SDFC_FIRMWARE_KERNEL", "python")
    assert fw_kernel.kernel_of(fw_kernel.make_firmware(cfg)) == "python"
    monkeypatch.setenv("SDFC_FIRMWARE_KERNEL", "fast")
    with pytest.raises(ConfigError, match="SDFC_FIRMWARE_KERNEL"):
        fw_kernel.make_firmware(cfg)
    monkeypatch.delenv("SDFC_FIRMWARE_KERNEL")
    assert fw_kernel.kernel_of(fw_kernel.make_firmware(cfg)) == "compiled"
    with pytest.raises(ConfigError, match="kernel: must be one of"):
        fw_kernel.make_firmware(cfg, "c")
    big = cfg.with_changes(hall_error_limit=cmod.HALL_ERRORS_MAX + 1)
    with pytest.raises(ConfigError, match="hall_error_limit"):
        cmod.Firmware(big)
    monkeypatch.setattr(fw_kernel, "_warned", False)
    with pytest.warns(RuntimeWarning, match="hall_error_limit"):
        assert type(fw_kernel.make_firmware(big)) is JointFirmware


def test_unavailable_kernel_falls_back_with_one_warning_or_fails_when_required(monkeypatch):
    monkeypatch.setattr(fw_kernel, "_module", None)
    monkeypatch.setattr(fw_kernel, "_failure", "no C compiler: 'gcc' not found (install gcc)")
    monkeypatch.setattr(fw_kernel, "_warned", False)
    monkeypatch.delenv("SDFC_FIRMWARE_KERNEL", raising=False)
    cfg = load("J2")
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        assert type(fw_kernel.make_firmware(cfg)) is JointFirmware
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert type(fw_kernel.make_firmware(cfg)) is JointFirmware   # once per process
    with pytest.raises(ConfigError, match="'compiled' requested but unavailable"):
        fw_kernel.make_firmware(cfg, "compiled")


def test_local_drivers_and_experiments_use_the_compiled_firmware(cmod):
    from sdfc.firmware.drivers import LocalDrivers
    d = LocalDrivers({0: load("J1"), 3: load("J4")})
    assert all(type(fw) is cmod.Firmware for fw in d.firmware.values())


def test_sources_headers_and_the_weak_loop_register(cmod, tmp_path):
    """The cache key covers every source and header; a _driver_loop.c next to _firmware.c is compiled
    in, and its strong sdfc_loop_register replaces the weak default (in a child process)."""
    src = tmp_path / "fw"
    src.mkdir()
    for name in ("_firmware.c", "_firmware.h"):
        (src / name).write_bytes((fw_kernel.HERE / name).read_bytes())
    loop = src / "_driver_loop.c"
    loop.write_text('#include <Python.h>\n#include "_firmware.h"\n'
                    "int sdfc_loop_register(PyObject *m) {\n"
                    '    PyObject *t = PyObject_GetAttrString(m, "Firmware");\n'
                    "    if (t == NULL) return -1;\n    Py_DECREF(t);\n"
                    '    return PyModule_AddIntConstant(m, "LOOP_REGISTERED", 1);\n}\n')
    code = f"""
import sys, pathlib
from sdfc.firmware import kernel as k, load
k.HERE = pathlib.Path({str(src)!r})
assert [p.name for p in k.sources()] == ["_firmware.c", "_driver_loop.c"], k.sources()
key = k.cache_key()
h = k.HERE / "_firmware.h"
h.write_text(h.read_text() + "\\n/* changed */\\n")
assert k.cache_key() != key
m = k.load()
assert m.LOOP_REGISTERED == 1
fw = m.Firmware(load("J1"))
fw.home(0.0, 1)
print("ok", k.find().parent == pathlib.Path({str(tmp_path / 'cache')!r}))
"""
    env = dict(os.environ, SDFC_FIRMWARE_KERNEL_DIR=str(tmp_path / "cache"))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "ok True"
    assert not hasattr(cmod, "LOOP_REGISTERED")     # the weak default: nothing registered


def test_no_compiler_reports_why(tmp_path):
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"), SDFC_FIRMWARE_KERNEL_DIR=str(tmp_path / "cache"))
    run = subprocess.run([sys.executable, "-m", "sdfc.firmware.kernel", "build", "--quiet"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert run.returncode == 1 and "no C compiler" in run.stderr
