"""SDFC gain tuning, section 4.2, on the simulated arm through the drivers' own signals.

The three procedures per joint, in the paper's order, each from what a real driver reports
(the servo current I_servo, the commands, the Hall position, M_k and G_k): never from the
simulator's ground truth.

(a) Gravity, eq. (13), I_g = k_g G_k: at the joint's maximum-gravity posture (G_k = +-100).
    The paper reads the holding current at rest. At rest static friction makes that current
    anything within +-breakaway of the gravity current, so we sweep the joint slowly through
    the posture in both directions and average the mean total currents (servo + SDFC) of the
    two directions: friction enters them with opposite signs and cancels, gravity does not.
    The SDFC runs with the current gain guesses meanwhile, so the low-gain servo only has to
    make up their error (it converges in the sweep instead of after many seconds).
    k_g = mean(I_total) / mean(G_k) over the sweep windows.
(b) Friction, eq. (14), i_f = k_v0 sgn(qd) + k_v qd: constant-velocity runs in both
    directions at several speeds (Figure 10), the mean servo current over the second half of
    each run's constant-speed period, a linear regression per direction (slope k_v, intercept
    k_v0), and the two directions averaged. The current regressed is the total current less
    the gravity term k_g G_k (at constant speed the inertia term is zero): the servo's share
    plus the friction guess the SDFC already supplies.
(c) Inertia, eq. (15), i_inertia = (k_a0 + k_a M_k) qdd: k_a0 at the joint's lowest-inertia
    posture, then k_a at its highest-inertia posture, each by reducing the servo current in the
    acceleration and deceleration intervals of a move: the two intervals' mean servo currents
    differ by the missing inertia gain times the difference of their accelerations (the
    paper's "numerical approximation", done as a fixed-point iteration of a few moves).

Gains are in SI (see sdfc.description.SdfcGains); the result is written in Table 6's layout.

Two profiles (``tune_all(profile=...)``; ``sdfc tune --compensator sdfc | sdfc-paper``):

``sdfc``   the project's gains (``sdfc_gains_tuned.yaml``) on the project's firmware: the
           procedures above plus the extensions (the breakaway k_s of the Stribeck term, a last
           gravity pass corrected for the friction asymmetry, the asymmetry a_f) and, asked for
           (``posture_map``, ``sdfc tune --posture-map``), the posture map last
           (:func:`tune_posture_map`);
``paper``  the paper's system (``sdfc_gains_paper.yaml``, compensator ``sdfc-paper``): the
           sessions run the paper profile's firmware (:data:`sdfc.compensators.PAPER_PROFILE`),
           the gains are eq. (12)'s only (k_s = a_f = 0), and (a) is as the paper describes it:
           the stable holding current at rest at the maximum-gravity posture
           (:func:`tune_gravity_holding`), whatever static friction leaves in it. (b) and (c) as
           above, in the same two rounds ("this process was repeated for further adjustment").
"""
from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np
import yaml

from sdfc import compensators, description, metrics, model, urdf
from sdfc import trajectory as tj
from sdfc.description import JOINTS, SdfcGains
from sdfc.errors import ConfigError
from sdfc.experiments import Session
from sdfc.firmware import config as fw_config

TICK_S = 0.001
FRICTION_SPEEDS_DEG_S = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
STRIBECK_V_S = 0.02  # [rad/s] fading speed of the breakaway term (about 1 deg/s at the joint)
PROFILES = {"sdfc": "sdfc", "paper": "sdfc-paper"}   # tuning profile -> the compensator it tunes


def _session(gains: dict, pose, seed: int, joint: str, joint_gains: SdfcGains, extra: dict | None = None,
             compensator: str = "sdfc", plant=None) -> Session:
    """A Session of ``compensator`` (``sdfc`` or ``sdfc-paper``: its firmware profile) with
    ``gains`` for every joint and ``joint_gains`` for ``joint``, powered up at home (where the
    project's drivers calibrate their current sensors at rest, as on the real arm) and then
    moved to ``pose`` and settled."""
    over = {}
    for j in JOINTS:
        g = joint_gains if j == joint else gains[j]
        over[j] = asdict(g)
        over[j].update(fw_config.hall_phase_fields(over[j].pop("hall_phase_sectors")))   # a gains column: two fields
    over[joint].update(extra or {})
    s = Session(compensator=compensator, seed=seed, keyframe="home", firmware_overrides=over, plant_params=plant)
    s.run_for(0.1)
    s.move(list(pose), 0.5, None)
    s.run_for(0.5)
    return s


def _window_mean(log, stream_fn, k0: int, k1: int) -> float:
    ticks = log.ticks("driver_state")
    i0, i1 = np.searchsorted(ticks, [k0, k1])
    return float(np.mean(stream_fn()[i0:i1]))


def _posture_extremes(chain, ranges):
    """Per joint: poses of max |G_k|, max M_k and min M_k over the work ranges."""
    maxima = model.table5_maxima(chain, ranges)
    return maxima


SWEEP_RAMP = tj.RampTimes(0.2, 0.2)  # short ramps: the sweeps are about their constant-speed part


def tune_gravity(joint: str, gains: dict, pose, seed: int = 0, sweep_deg: float = 6.0,
                 speed_deg_s: float = 6.0, margin_deg: float = 12.0, passes: int = 1, asym_fit=None,
                 compensator: str = "sdfc", plant=None) -> tuple[float, dict]:
    """(a) k_g, in ``passes`` rounds (each starts from the last round's k_g, so the low-gain
    servo's sag under a wrong guess shrinks); the sweep stays ``margin_deg`` inside the work
    range, because maximum-gravity postures lie on its edge and a sagging joint resting on its
    end stop would carry part of its load on the stop instead of the motor."""
    g = dict(gains)
    data = {}
    k_g = gains[joint].k_g
    for p in range(passes):
        g[joint] = replace(gains[joint], k_g=k_g)
        k_g, data[f"pass{p + 1}"] = _gravity_pass(joint, g, pose, seed, sweep_deg, speed_deg_s, margin_deg,
                                                  asym_fit, compensator, plant=plant)
        if data[f"pass{p + 1}"].get("note"):
            break
    return k_g, data


def _gravity_pass(joint, gains, pose, seed, sweep_deg, speed_deg_s, margin_deg, asym_fit=None,
                  compensator: str = "sdfc", plant=None) -> tuple[float, dict]:
    """(a) k_g [A per G_k count] from slow sweeps through ``pose`` in both directions."""
    j = JOINTS.index(joint)
    g0 = gains[joint]
    r_lo, r_hi = description.load_work_ranges()[joint]
    span = math.radians(2 * sweep_deg)
    m = math.radians(margin_deg)
    a = min(max(pose[j] - span / 2, r_lo + m), r_hi - m - span)  # stay inside the work range
    lo = list(pose)
    lo[j] = a
    hi = list(pose)
    hi[j] = a + span
    s = _session(gains, lo, seed, joint, g0, compensator=compensator, plant=plant)
    s.run_for(2.0)
    frac = speed_deg_s / 60.0
    currents, g_ks = [], []
    for target in (hi, lo, hi, lo):
        ev = s.move(target, frac, joint, ramp=SWEEP_RAMP)
        k0, k1 = ev["accel_end"], ev["decel_start"]
        mid0 = k0 + (k1 - k0) * 2 // 5       # skip the servo's settling after the ramp
        currents.append(_window_mean(s.log, lambda: s.log.driver(j, "i_total_a"), mid0, k1))
        dyn = s.log.array("dynamics")
        sel = (dyn[:, 0] >= mid0) & (dyn[:, 0] < k1)
        g_ks.append(float(np.mean(dyn[sel, 1 + 7 + j])))
    i_g = float(np.mean(currents))
    asym = 0.0
    if asym_fit is not None:
        # friction is not symmetric (harmonic drives rarely are): the two sweep directions then
        # differ by more than twice the friction, and their mean keeps (F+ - F-)/2 at the sweep
        # speed; the friction fits of both directions (eq. 14 runs) give that and it is removed
        (c_pos, s_pos), (c_neg, s_neg) = asym_fit
        v = math.radians(speed_deg_s)
        asym = 0.5 * ((c_pos - c_neg) + (s_pos - s_neg) * v)
        i_g -= asym
    G_k = float(np.mean(g_ks))
    if abs(G_k) < 1.0:
        return 0.0, {"i_g_a": i_g, "G_k": G_k, "note": "no gravity torque on this joint"}
    return i_g / G_k, {"i_g_a": i_g, "G_k": G_k, "sweep_currents_a": currents, "asymmetry_a": asym}


def tune_gravity_holding(joint: str, gains: dict, pose, seed: int = 0, margin_deg: float = 12.0,
                         settle_s: float = 3.0, window_s: float = 1.0,
                         compensator: str = "sdfc-paper", plant=None) -> tuple[float, dict]:
    """(a) as the paper describes it: k_g [A per G_k count] = i_g / G_k, eq. (13), from the
    stable motor current i_g [A] (mean I_total, servo + SDFC, over ``window_s`` [s] after
    ``settle_s`` [s] at rest) at the joint's maximum-gravity posture, ``margin_deg`` inside its
    work range (as the sweep: a sagging joint must not rest on its end stop).

    At rest static friction can carry any part of the load up to breakaway, so i_g is the
    gravity current give or take what the servo had not yet pushed through friction: the
    paper's method, kept so (the project's profile sweeps instead, :func:`tune_gravity`)."""
    j = JOINTS.index(joint)
    r_lo, r_hi = description.load_work_ranges()[joint]
    m = math.radians(margin_deg)
    hold = list(pose)
    hold[j] = min(max(pose[j], r_lo + m), r_hi - m)
    s = _session(gains, hold, seed, joint, gains[joint], compensator=compensator, plant=plant)
    s.run_for(settle_s)
    k0 = s.tick
    s.run_for(window_s)
    i_g = _window_mean(s.log, lambda: s.log.driver(j, "i_total_a"), k0, s.tick)
    dyn = s.log.array("dynamics")
    sel = (dyn[:, 0] >= k0) & (dyn[:, 0] < s.tick)
    G_k = float(np.mean(dyn[sel, 1 + 7 + j]))
    ticks = s.log.ticks("driver_state")
    i0, i1 = np.searchsorted(ticks, [k0, s.tick - 1])
    q_h = s.log.driver(j, "q_hall_rad")
    moved_deg = math.degrees(abs(float(q_h[i1]) - float(q_h[i0])))
    if abs(G_k) < 1.0:
        return 0.0, {"i_g_a": i_g, "G_k": G_k, "note": "no gravity torque on this joint"}
    return i_g / G_k, {"i_g_a": i_g, "G_k": G_k, "pose_deg": math.degrees(hold[j]),
                       "moved_in_window_deg": moved_deg}


def tune_friction(joint: str, gains: dict, pose, seed: int = 0, span_deg: float = 80.0,
                  speeds_deg_s=FRICTION_SPEEDS_DEG_S, compensator: str = "sdfc",
                  plant=None) -> tuple[tuple[float, float], dict]:
    """(b) (k_v0 [A], k_v [A*s/rad]) by regression of the constant-speed servo current (eq. 14)."""
    j = JOINTS.index(joint)
    g0 = gains[joint]
    ranges = description.load_work_ranges()
    lo_r, hi_r = ranges[joint]
    mid = min(max(pose[j], lo_r + math.radians(span_deg / 2 + 2)), hi_r - math.radians(span_deg / 2 + 2))
    a = list(pose)
    a[j] = mid - math.radians(span_deg / 2)
    b = list(pose)
    b[j] = mid + math.radians(span_deg / 2)
    s = _session(gains, a, seed, joint, g0, compensator=compensator, plant=plant)
    s.run_for(1.0)
    pts = {+1: ([], []), -1: ([], [])}
    for v in speeds_deg_s:
        for target, sign in ((b, +1), (a, -1)):
            ev = s.move(target, v / 60.0, joint)
            k0, k1 = ev["accel_end"], ev["decel_start"]
            if k1 - k0 < 100:
                continue
            half = (k0 + k1) // 2
            dyn = s.log.array("dynamics")
            sel = (dyn[:, 0] >= half) & (dyn[:, 0] < k1)
            i_grav = g0.k_g * float(np.mean(dyn[sel, 1 + 7 + j])) if sel.any() else 0.0
            i_f = _window_mean(s.log, lambda: s.log.driver(j, "i_total_a"), half, k1) - i_grav
            ticks = s.log.ticks("driver_state")
            i0, i1 = np.searchsorted(ticks, [half, k1 - 1])
            q_h = s.log.driver(j, "q_hall_rad")
            v_meas = abs(q_h[i1] - q_h[i0]) / ((ticks[i1] - ticks[i0]) * TICK_S)  # Hall speed over the window
            if v_meas < 0.5 * math.radians(v):
                continue  # the joint did not follow the command (stuck or stick-slip): no point
            pts[sign][0].append(v_meas)
            pts[sign][1].append(sign * i_f)   # magnitude along the direction of motion
            s.run_for(0.3)
    fits = {}
    for sign, (vs, cs) in pts.items():
        if len(vs) < 2:
            g = gains[joint]
            return (g.k_v0, g.k_v), {"note": f"direction {sign:+d}: the joint followed fewer than 2 runs; "
                                             "gains kept", "v_pos_rad_s": [], "i_pos_a": [], "v_neg_rad_s": [],
                                     "i_neg_a": [], "fit_pos": (g.k_v0, g.k_v), "fit_neg": (g.k_v0, g.k_v)}
        slope, intercept = np.polyfit(np.array(vs), np.array(cs), 1)
        fits[sign] = (float(intercept), float(slope))
    k_v0 = 0.5 * (fits[+1][0] + fits[-1][0])
    k_v = 0.5 * (fits[+1][1] + fits[-1][1])
    data = {"v_pos_rad_s": pts[+1][0], "i_pos_a": pts[+1][1], "v_neg_rad_s": pts[-1][0],
            "i_neg_a": pts[-1][1], "fit_pos": fits[+1], "fit_neg": fits[-1]}
    return (k_v0, k_v), data


def tune_breakaway(joint: str, gains: dict, pose, seed: int = 0, ramp_a_per_s: float = 1.0,
                   plant=None) -> tuple[float, dict]:
    """Extension: k_s [A], the breakaway excess over k_v0 for the Stribeck term.

    From rest, a slow current ramp in each direction until the joint breaks away: the SDFC is
    the ramp generator (k_v0 = k_s = 0 and a large temporary k_v, so I_sdfc = k_v * qd_d grows
    with the commanded velocity of a move with a 2 s acceleration). The total current less the
    gravity term at the first Hall edge is the breakaway current; k_s = mean - k_v0.
    """
    j = JOINTS.index(joint)
    accel_s = 2.0
    ranges = description.load_work_ranges()
    lo_r, hi_r = ranges[joint]
    span = math.radians(20.0)
    start = list(pose)
    start[j] = min(max(pose[j], lo_r + span + 0.05), hi_r - span - 0.05)
    v_peak = math.radians(60.0)
    g0 = replace(gains[joint], k_v0=0.0, k_s=0.0, k_v=ramp_a_per_s * accel_s / v_peak)
    # the final-approach stage off: it would creep the joint at rest and fake a breakaway
    s = _session(gains, start, seed, joint, g0, {"final_approach_enabled": False}, plant=plant)
    s.run_for(1.0)
    breaks = []
    for sign in (+1, -1):
        target = list(s.traj.q_final)
        target[j] += sign * span
        k0 = s.tick
        q0 = s.firmwares[j].q_hall_rad
        s.move(target, 1.0, joint, ramp=tj.RampTimes(accel_s, 1.0))
        ticks = s.log.ticks("driver_state")
        i0 = int(np.searchsorted(ticks, k0))
        q_h = s.log.driver(j, "q_hall_rad")[i0:]
        moved = np.nonzero(np.abs(q_h - q0) > 1e-12)[0]
        if moved.size:
            i = i0 + int(moved[0])
            dyn = s.log.array("dynamics")
            before = dyn[dyn[:, 0] <= ticks[i]]
            G_k = float(before[-1, 1 + 7 + j]) if before.size else 0.0
            breaks.append(sign * (float(s.log.driver(j, "i_total_a")[i]) - g0.k_g * G_k))
        s.run_for(0.5)
    if not breaks:
        return 0.0, {"note": "no breakaway seen"}
    i_break = float(np.mean(breaks))
    return max(0.0, i_break - gains[joint].k_v0), {"i_break_a": breaks}


def _inertia_residual(joint: str, gains: dict, pose, joint_gains: SdfcGains, seed: int,
                      distance_deg: float, lag_ticks: int = 100, compensator: str = "sdfc",
                      plant=None) -> tuple[float, float]:
    """One move of ``joint`` from ``pose``: (missing inertia gain [A*s^2/rad], mean |I_servo| [A]).

    The servo current supplies what eq. (15) misses: + (k_true - k) qdd in the acceleration
    interval and the opposite in the deceleration interval, on top of slowly varying friction
    and gravity residuals that are the same in both. The difference of the two intervals' mean
    servo currents over the difference of their mean commanded accelerations removes those and
    leaves the missing gain (each window runs ``lag_ticks`` past its end: the low-gain loop
    answers late)."""
    j = JOINTS.index(joint)
    lo_r, hi_r = description.load_work_ranges()[joint]
    target = list(pose)
    if pose[j] + math.radians(distance_deg) <= hi_r:
        target[j] = pose[j] + math.radians(distance_deg)
    else:
        target[j] = pose[j] - math.radians(distance_deg)
    s = _session(gains, pose, seed, joint, joint_gains, compensator=compensator, plant=plant)
    s.run_for(0.3)
    ev = s.move(target, 1.0, joint)
    s.run_for(0.3)
    i_servo = s.log.driver(j, "i_servo_a")
    qdd = s.log.setpoint(j, 2)
    ticks = s.log.ticks("driver_state")
    a0, a1, d0, d1 = np.searchsorted(ticks, [ev["start"], ev["accel_end"] + lag_ticks,
                                             ev["decel_start"], ev["end"] + lag_ticks])
    acc_i, dec_i = float(np.mean(i_servo[a0:a1])), float(np.mean(i_servo[d0:d1]))
    acc_a, dec_a = float(np.mean(qdd[a0:a1])), float(np.mean(qdd[d0:d1]))
    cost = float(np.mean(np.abs(np.concatenate([i_servo[a0:a1], i_servo[d0:d1]]))))
    return (acc_i - dec_i) / (acc_a - dec_a), cost


def tune_inertia(joint: str, gains: dict, pose_low, pose_high, M_low: float, M_high: float,
                 seed: int = 0, iters: int = 3, distance_deg: float = 60.0,
                 compensator: str = "sdfc", plant=None) -> tuple[tuple[float, float], dict]:
    """(c) k_a0 at the low-inertia pose, then k_a at the high-inertia pose (eq. 15), each by
    reducing the servo current in the acceleration and deceleration intervals: ``iters`` moves,
    each correcting the gain by the inertia the servo current still supplies."""
    g = gains[joint]
    k_a0, k_a = g.k_a0, g.k_a
    trace0, trace1 = [], []
    for _ in range(iters):  # low inertia: the constant part (k_a M_low kept as it is)
        dk, cost = _inertia_residual(joint, gains, pose_low, replace(g, k_a0=k_a0, k_a=k_a), seed, distance_deg,
                                     compensator=compensator, plant=plant)
        trace0.append((k_a0, cost))
        k_a0 = max(0.0, k_a0 + dk)
    if M_high - M_low >= 5.0:
        for _ in range(iters):  # high inertia: the dynamic part
            dk, cost = _inertia_residual(joint, gains, pose_high, replace(g, k_a0=k_a0, k_a=k_a), seed,
                                         distance_deg, compensator=compensator, plant=plant)
            trace1.append((k_a0 + k_a * M_high, cost))
            k_a = max(0.0, k_a + dk / M_high)
    return (k_a0, k_a), {"trace_k_a0": trace0, "trace_k_a_total": trace1, "M_low": M_low, "M_high": M_high}


POSTURE_SPEED_DEG_S = 30.0   # the posture sweeps' constant speed [deg/s]
POSTURE_MARGIN_DEG = 8.0     # the first and last knots this far inside the work range [deg]
POSTURE_SPAN_MAX_DEG = 180.0  # at most this span of knots, centred on the range (J7 turns +-360 deg) [deg]


def posture_span(joint: str) -> tuple[float, float]:
    """The posture map's first and last knot [rad] for ``joint``: its work range less
    POSTURE_MARGIN_DEG at each end, at most POSTURE_SPAN_MAX_DEG wide around the range's centre."""
    lo, hi = description.load_work_ranges()[joint]
    m = math.radians(POSTURE_MARGIN_DEG)
    lo, hi = lo + m, hi - m
    half = min(0.5 * (hi - lo), 0.5 * math.radians(POSTURE_SPAN_MAX_DEG))
    mid = 0.5 * (lo + hi)
    return mid - half, mid + half


def hat_basis(q: np.ndarray, q_min: float, q_max: float, n: int) -> np.ndarray:
    """(len(q), n) weights of the posture map's piecewise-linear interpolation at angles q [rad]
    (sdfc.firmware.compensator.posture_current_a is ``basis @ table``), the end knots held beyond."""
    x = np.clip((np.asarray(q, float) - q_min) / (q_max - q_min) * (n - 1), 0.0, n - 1)
    k = np.minimum(np.floor(x).astype(int), n - 2)
    f = x - k
    B = np.zeros((len(x), n))
    B[np.arange(len(x)), k] = 1.0 - f
    B[np.arange(len(x)), k + 1] = f
    return B


def tune_posture_map(joint: str, gains: dict, pose, seed: int = 0, passes: int = 3,
                     speed_deg_s: float = POSTURE_SPEED_DEG_S, plant=None) -> tuple[SdfcGains, dict]:
    """(extension) The posture map of ``joint``: what the servo still supplies at constant speed, as a
    function of the joint's own angle, with every other gain in place.

    The joint sweeps its span (:func:`posture_span`, the other joints at ``pose``) at
    ``speed_deg_s`` up and back; over each sweep's constant-speed part the servo current is
    i_servo(q) = r(q) +- e_f: the quasi-static residual r that goes with the angle (a cable
    harness, the shape of a gravity error k_g cannot scale away) and the friction gains' error e_f,
    whose sign follows the direction and which the two directions therefore cancel, as the lag of the
    low-gain servo behind a changing residual does to first order. The samples of both directions
    (Hall position, servo current) are fitted by least squares on the map's own interpolation
    (:func:`hat_basis`), and the fit is added to the map; ``passes`` rounds, each with the last
    round's map in the SDFC. Nothing of the plant's form is assumed: a table of
    ``POSTURE_KNOTS`` currents. Returns (the joint's gains with the map, fit data)."""
    POSTURE_KNOTS = description.POSTURE_KNOTS
    j = JOINTS.index(joint)
    q_min, q_max = posture_span(joint)
    ext = math.radians(4.0)       # sweep a little beyond the end knots: the ramps stay outside the span
    a = list(pose)
    a[j] = q_min - ext
    b = list(pose)
    b[j] = q_max + ext
    g0 = gains[joint]
    same_span = (g0.posture_q_min_rad, g0.posture_q_max_rad) == (q_min, q_max)   # a map to refine, else from 0
    table = np.array(g0.posture_i_a, float) if same_span else np.zeros(POSTURE_KNOTS)
    g = replace(g0, posture_q_min_rad=q_min, posture_q_max_rad=q_max)
    data = {"q_min_rad": q_min, "q_max_rad": q_max, "speed_deg_s": speed_deg_s, "passes": []}
    for _ in range(passes):
        g = replace(g, posture_i_a=tuple(float(v) for v in table))
        s = _session(gains, a, seed, joint, g, plant=plant)
        qs, cs = [], []
        for target in (b, a):
            ev = s.move(target, speed_deg_s / 60.0, joint, ramp=SWEEP_RAMP)
            ticks = s.log.ticks("driver_state")
            i0, i1 = np.searchsorted(ticks, [ev["accel_end"], ev["decel_start"]])
            qs.append(s.log.driver(j, "q_hall_rad")[i0:i1])
            cs.append(s.log.driver(j, "i_servo_a")[i0:i1])
            s.run_for(0.3)
        q, c = np.concatenate(qs), np.concatenate(cs)
        if len(q) < 10 * POSTURE_KNOTS or min(len(x) for x in qs) == 0:
            data["note"] = "the sweeps had no constant-speed samples over the span: map kept"
            break
        B = hat_basis(q, q_min, q_max, POSTURE_KNOTS)
        r, *_ = np.linalg.lstsq(B, c, rcond=None)
        table = np.clip(table + r, -10.0, 10.0)
        data["passes"].append({"residual_a": [float(v) for v in r], "samples": int(len(q)),
                               "rms_after_a": float(np.sqrt(np.mean((c - B @ r) ** 2)))})
    return replace(g, posture_i_a=tuple(float(v) for v in table)), data


def write_gains(path, gains: dict, provenance: str) -> None:
    """Write SI gains in Table 6's layout (k_g, k_v, k_v0, k_a, k_a0 per joint)."""
    doc = {
        "units": {"k_g": "A per G_k count", "k_v": "A*s/rad", "k_v0": "A", "k_a": "A*s^2/rad per M_k count",
                  "k_a0": "A*s^2/rad"},
        "provenance": provenance,
        "gains": {j: {**{k: float(getattr(gains[j], k)) for k in description.GAIN_NAMES + description.EXTENSION_GAIN_NAMES},
                      **({"posture_i_a": [float(v) for v in gains[j].posture_i_a]}
                         if any(v != 0.0 for v in gains[j].posture_i_a) else {}),
                      **({"hall_phase_sectors": float(gains[j].hall_phase_sectors)}
                         if gains[j].hall_phase_sectors is not None else {})}
                  for j in JOINTS},
    }
    with open(path, "w") as fh:
        fh.write("# SDFC gains, eq. (12), in SI; Table 6's layout. Written by `sdfc tune`.\n")
        yaml.safe_dump(doc, fh, sort_keys=False)


def _min_inertia_pose(chain, ranges, joint: str, pose_max):
    """A low-inertia posture for k_a0: joints beyond ``joint`` folded so M_k is smallest
    (coarse grid over the next two joints that move mass; others at 0)."""
    j = JOINTS.index(joint)
    best, best_pose = math.inf, None
    cand = [x for x in range(j + 1, len(JOINTS))][:3]
    grids = []
    for c in cand:
        lo, hi = ranges[JOINTS[c]]
        grids.append(np.linspace(max(lo, -math.pi / 2), min(hi, math.pi / 2), 7))
    import itertools

    for combo in itertools.product(*grids) if grids else [()]:
        q = [0.0] * len(JOINTS)
        for c, v in zip(cand, combo):
            q[c] = float(v)
        q[j] = float(np.clip(pose_max[j], *ranges[joint]))
        M, _ = model.mk_gk(chain, q)
        if M[j] < best:
            best, best_pose = M[j], q
    return best_pose


def tune_all(seed: int = 0, joints=JOINTS, initial: dict | None = None, progress=print,
             rounds: int = 2, profile: str = "sdfc", plant=None, posture_map: bool = False) -> tuple[dict, dict]:
    """Section 4.2 for every joint, ``rounds`` times ("this process was repeated for further
    adjustment"): returns (gains per joint, fit data per joint and round).

    ``profile``: ``sdfc`` (the project's gains, with the extensions) or ``paper`` (compensator
    ``sdfc-paper``: its firmware in every session, (a) from the holding current, no k_s, no a_f,
    no corrected last gravity pass); see the module docstring. ``plant``: the arm tuned on
    (:class:`PlantParams`, e.g. from a ``--plant`` file; None: sim.yaml's).

    Why more than one round: on most joints static friction exceeds gravity, so with untuned
    friction gains the low-gain servo cannot move the joint through the gravity sweep at all.
    Round 1's friction fit does not need good gravity gains (gravity errors enter the two
    directions' intercepts with opposite signs and cancel in their average), so round 2's
    gravity sweep runs with working friction feedforward. Inertia is tuned in the last round,
    when gravity and friction are in place.
    """
    comp = _compensator_of(profile)
    paper = profile == "paper"
    chain = urdf.load_chain(description.urdf_path())
    ranges = description.load_work_ranges()
    P = description.load_normalisers()
    ext = model.table5_maxima(chain, ranges)
    gains = dict(initial or description.gains_from_table6())
    data = {j: {} for j in joints}
    home = list(description.load_postures()["home"])
    for rnd in range(1, rounds + 1):
        last = rnd == rounds
        for joint in joints:
            j = JOINTS.index(joint)
            P_M, P_G = P[joint]
            d = data[joint][f"round{rnd}"] = {}
            if P_G <= 0:
                k_g, d["gravity"] = 0.0, {"note": "P_G = 0: no gravity torque on this joint (Table 5)"}
            elif paper:
                k_g, d["gravity"] = tune_gravity_holding(joint, gains, ext[joint]["G_k_pose"], seed,
                                                         compensator=comp, plant=plant)
            else:
                k_g, d["gravity"] = tune_gravity(joint, gains, ext[joint]["G_k_pose"], seed, plant=plant)
            gains[joint] = replace(gains[joint], k_g=k_g)
            (k_v0, k_v), d["friction"] = tune_friction(joint, gains, home, seed, compensator=comp,
                                                       plant=plant)
            gains[joint] = replace(gains[joint], k_v0=k_v0, k_v=k_v)
            msg = (f"tune round {rnd} {joint}: k_g = {k_g:.5g} A/count, k_v0 = {k_v0:.4g} A, "
                   f"k_v = {k_v:.4g} A*s/rad")
            if not paper:   # extension: the breakaway excess of the Stribeck term
                k_s, d["breakaway"] = tune_breakaway(joint, gains, home, seed, plant=plant)
                gains[joint] = replace(gains[joint], k_s=k_s, v_s=STRIBECK_V_S)
                msg += f", k_s = {k_s:.4g} A"
            if last:
                pose_hi = ext[joint]["M_k_pose"]
                pose_lo = _min_inertia_pose(chain, ranges, joint, pose_hi)
                M_lo = model.normalise([model.mk_gk(chain, pose_lo)[0][j]], [P_M])[0]
                M_hi = model.normalise([model.mk_gk(chain, pose_hi)[0][j]], [P_M])[0]
                (k_a0, k_a), d["inertia"] = tune_inertia(joint, gains, pose_lo, pose_hi, M_lo, M_hi, seed,
                                                         compensator=comp, plant=plant)
                gains[joint] = replace(gains[joint], k_a0=k_a0, k_a=k_a)
                msg += f", k_a0 = {k_a0:.4g} A*s^2/rad, k_a = {k_a:.4g} A*s^2/rad/count"
            progress(msg)
    if paper:   # eq. (12) exactly: the extension columns stay 0 (section 4.2 ends here)
        for joint in joints:
            gains[joint] = replace(gains[joint], k_s=0.0, a_f=0.0)
        return gains, data
    # a last gravity pass with every other term tuned: the friction feedforward now moves the
    # sweeps cleanly, and the friction fits of both directions correct the sweeps' asymmetry
    for joint in joints:
        if P[joint][1] > 0:
            fr = data[joint][f"round{rounds}"]["friction"]
            asym = (fr["fit_pos"], fr["fit_neg"]) if "note" not in fr else None
            k_g, data[joint]["final_gravity"] = tune_gravity(joint, gains, ext[joint]["G_k_pose"], seed,
                                                             asym_fit=asym, plant=plant)
            gains[joint] = replace(gains[joint], k_g=k_g)
            progress(f"tune final gravity pass {joint}: k_g = {k_g:.5g} A/count")
    # extension: the friction asymmetry the two directions' fits show (the paper averages them)
    for joint in joints:
        fr = data[joint][f"round{rounds}"]["friction"]
        if "note" in fr:
            continue
        v_m = math.radians(30.0)  # mid speed of the runs
        f_pos = fr["fit_pos"][0] + fr["fit_pos"][1] * v_m
        f_neg = fr["fit_neg"][0] + fr["fit_neg"][1] * v_m
        a_f = float(np.clip((f_pos - f_neg) / (f_pos + f_neg), -0.5, 0.5)) if f_pos + f_neg > 0 else 0.0
        gains[joint] = replace(gains[joint], a_f=a_f)
        progress(f"tune friction asymmetry {joint}: a_f = {a_f:+.4f}")
    if posture_map:   # extension, last: what the servo still supplies with every other term in place
        for joint in joints:
            gains[joint], data[joint]["posture_map"] = tune_posture_map(joint, gains, home, seed, plant=plant)
            t = gains[joint].posture_i_a
            progress(f"tune posture map {joint}: {min(t):+.3f} .. {max(t):+.3f} A over "
                     f"{math.degrees(gains[joint].posture_q_min_rad):.0f} .. "
                     f"{math.degrees(gains[joint].posture_q_max_rad):.0f} deg")
    return gains, data


def _compensator_of(profile: str) -> str:
    """The compensator a tuning ``profile`` (``sdfc`` | ``paper``) tunes; ConfigError otherwise."""
    if profile not in PROFILES:
        raise ConfigError(f"tuning profile: must be one of {', '.join(PROFILES)}, got {profile!r}")
    return PROFILES[profile]


def _writable_folder(path) -> None:
    """Create ``path``'s folder if it is missing; ConfigError (naming it) when that is impossible
    or the folder is not writable."""
    import os

    folder = path.parent
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {path}: {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {path}: cannot create {folder}: {exc.strerror or exc}") from None
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"--out {path}: {folder} is not writable")
    if path.is_dir():
        raise ConfigError(f"--out {path}: is a folder; give a file name (e.g. {path / 'gains.yaml'})")


def main_tune(out_path=None, seed: int = 0, joints=None, profile: str = "sdfc", plant_file=None,
              posture_map: bool = False, deflection_compensation: bool = False,
              hall_calibration: bool = False) -> dict:
    """`sdfc tune`: tune, write the gains YAML (Table 6 layout), fit data JSON and Figure 10.

    ``profile`` ``sdfc``: default file ``sdfc_gains_tuned.yaml``; ``paper`` (``sdfc tune
    --compensator sdfc-paper``): default file ``sdfc_gains_paper.yaml``. ``plant_file``: tune on
    that arm (sim.yaml with the file merged over it); its path and sha256 go into the gains'
    provenance and the fit data. ``deflection_compensation`` (``--deflection-compensation``): the
    gains file carries each joint's datasheet gear stiffness (``gears.yaml``) as
    ``gear_stiffness_nm_per_rad``, which the tuning cannot identify (the wind-up is at the link,
    beyond the Hall sensors). ``hall_calibration`` (``--hall-calibration``): then each joint's Hall
    phase is measured against the commissioning fixture's reference (:mod:`sdfc.hall_calibration`)
    and written as ``hall_phase_sectors``. ConfigError for a bad file before anything runs."""
    import json
    import pathlib
    import time

    from sdfc.plant.params import file_info, load_plant

    comp = _compensator_of(profile)
    plant = load_plant(plant_file)
    info = file_info(plant_file)
    out_path = pathlib.Path(out_path or compensators.gains_file(comp))
    _writable_folder(out_path)   # before minutes of tuning, not after them
    joints = tuple(joints or JOINTS)
    initial = description.gains_from_table6()  # always from Table 6: the result depends on nothing else
    t0 = time.perf_counter()
    if posture_map and profile == "paper":
        raise ConfigError("--posture-map is a project extension: the paper's profile (sdfc-paper) has none")
    if deflection_compensation and profile == "paper":
        raise ConfigError("--deflection-compensation is a project extension: the paper's profile (sdfc-paper) has none")
    if hall_calibration and profile == "paper":
        raise ConfigError("--hall-calibration is a project extension: the paper's profile (sdfc-paper) homes on "
                          "the Hall sectors alone")
    stiffness = description.load_gear_stiffness() if deflection_compensation else None   # a bad file: before tuning
    gains, data = tune_all(seed, joints, initial, profile=profile, plant=plant, posture_map=posture_map)
    if stiffness:   # the datasheet's, not identified: written as given (gears.yaml)
        for joint in joints:
            gains[joint] = replace(gains[joint], gear_stiffness_nm_per_rad=stiffness[joint])
            print(f"tune deflection compensation {joint}: K = {stiffness[joint]:.4g} N*m/rad (gears.yaml)")
    if profile == "paper":
        provenance = (f"sdfc tune --compensator sdfc-paper --seed {seed} (section 4.2 as the paper describes "
                      f"it, eq. (12) only: k_s = a_f = 0, the paper profile firmware, on the simulated arm)")
    else:
        flags = ((" --posture-map" if posture_map else "")
                 + (" --deflection-compensation" if deflection_compensation else "")
                 + (" --hall-calibration" if hall_calibration else ""))
        provenance = (f"sdfc tune --seed {seed}{flags} (section 4.2 procedures "
                      f"on the simulated arm{', then the posture map' if posture_map else ''}"
                      f"{'; gear stiffness from the datasheet (gears.yaml)' if deflection_compensation else ''}"
                      f"{'; Hall phase measured against the fixture reference' if hall_calibration else ''})")
    if info:
        provenance += f"; plant file {info['path']} (sha256 {info['sha256']})"
        data = {"plant_file": info, **data}
    write_gains(out_path, gains, provenance=provenance)
    if hall_calibration:   # on the arm running the gains just written; then written again with the phases
        from sdfc import hall_calibration as hall_cal

        phases = hall_cal.calibrate(out_path, plant=plant, seed=seed, joints=joints)
        for joint in joints:
            gains[joint] = replace(gains[joint], hall_phase_sectors=phases[joint]["hall_phase_sectors"])
        write_gains(out_path, gains, provenance=provenance)
        data = {**data, "hall_calibration": phases}
    fit_path = out_path.with_suffix(".fits.json")
    fit_path.write_text(json.dumps(data, indent=1, default=float))
    try:
        from sdfc import plots

        last = {j: data[j][sorted(data[j])[-1]]["friction"] for j in joints}
        plots.plot_friction({j: {"v": f["v_pos_rad_s"] + [-v for v in f["v_neg_rad_s"]],
                                 "i": f["i_pos_a"] + [-i for i in f["i_neg_a"]],
                                 "fit_pos": f["fit_pos"], "fit_neg": f["fit_neg"]}
                             for j, f in last.items()}, out_path.with_suffix(".figure10.png"))
    except Exception as exc:  # noqa: BLE001
        print(f"tune: Figure 10 not drawn: {exc}")
    print(f"tune: gains written to {out_path}; fits to {fit_path} ({time.perf_counter() - t0:.0f} s wall)")
    return gains


def gravity_truth_check(gains: dict, seed: int = 0, plant=None) -> dict:
    """Evaluation only (the simulator's ground truth, never used by the tuning itself): at each
    joint's maximum-gravity posture, the motor current the plant really needs to hold gravity,
    G(q) / (r * eta * k_t) from MuJoCo at rest, against the tuned k_g * G_k. Percent error per joint.
    ``plant``: the arm (:class:`PlantParams`; None: sim.yaml's), whose as-built masses set the truth."""
    import mujoco

    from sdfc.plant.arm import ArmPlant

    chain = urdf.load_chain(description.urdf_path())
    ranges = description.load_work_ranges()
    ext = model.table5_maxima(chain, ranges)
    P = description.load_normalisers()
    out = {}
    for joint in JOINTS:
        if P[joint][1] <= 0:
            continue
        j = JOINTS.index(joint)
        pose = ext[joint]["G_k_pose"]
        arm = ArmPlant(plant, seed=seed, keyframe=list(pose))
        m, d = arm.model, arm.data
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        jp = arm.params.joints[j]
        i_true = float(d.qfrc_bias[j]) / (jp.spec.gear_ratio * jp.motor.efficiency * jp.spec.k_t)
        G_k = model.normalise([model.mk_gk(chain, pose)[1][j]], [P[joint][1]])[0]
        i_sdfc = gains[joint].k_g * G_k
        out[joint] = {"i_true_a": i_true, "i_sdfc_a": i_sdfc, "G_k": G_k,
                      "k_g_error_percent": 100.0 * (i_sdfc - i_true) / i_true if i_true else float("nan")}
    return out
