"""Metrics of the paper's experiments, computed from a RunLog and its events (ROS-free).

Event kinds the experiments write (all ticks inclusive-exclusive [from, to)):
  move     {"joint": "J1"|None, "start": k0, "accel_end": k1, "decel_start": k2, "end": k3}
           (joint None = every joint moving together, experiment 2); periods I/II/III of
           experiment 3 are [k0, k1), [k1, k2), [k2, k3).
  measure  {"joints": ["J1", ...], "from": k, "to": k', "target_rad": {J: q}}
           a steady-state window: the error is the window mean of (q - target).
Errors are reported in degrees and currents in amperes.
"""
from __future__ import annotations

import math

import numpy as np

from sdfc.description import JOINTS
from sdfc.runlog import RunLog


def _window(log: RunLog, stream: str, k0: int, k1: int) -> slice:
    ticks = log.ticks(stream)
    i0 = int(np.searchsorted(ticks, k0, side="left"))
    i1 = int(np.searchsorted(ticks, k1, side="left"))
    if i1 <= i0:
        raise ValueError(f"{stream}: no recorded ticks in [{k0}, {k1})")
    return slice(i0, i1)


def steady_state_errors(log: RunLog, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """Per measure window of ``joint``: (true error, Hall-sensed error) [deg], window means."""
    j = JOINTS.index(joint)
    true_e, sensed_e = [], []
    for ev in log.events:
        if ev["kind"] != "measure" or joint not in ev["joints"]:
            continue
        target = ev["target_rad"][joint]
        s = _window(log, "ground_truth", ev["from"], ev["to"])
        true_e.append(math.degrees(float(np.mean(log.truth_q(j)[s])) - target))
        s = _window(log, "driver_state", ev["from"], ev["to"])
        sensed_e.append(math.degrees(float(np.mean(log.driver(j, "q_hall_rad")[s])) - target))
    return np.array(true_e), np.array(sensed_e)


def accuracy(log: RunLog, joint: str) -> dict:
    """Table 8's figures for one joint: MAE and SD of the true steady-state error, max |error|,
    and the MAE the Hall sensors report (what the paper could measure)."""
    true_e, sensed_e = steady_state_errors(log, joint)
    if true_e.size == 0:
        return {}
    return {
        "n": int(true_e.size),
        "mae_deg": float(np.mean(np.abs(true_e))),
        "sd_deg": float(np.std(true_e)),
        "max_abs_deg": float(np.max(np.abs(true_e))),
        "mae_sensed_deg": float(np.mean(np.abs(sensed_e))),
        "sd_sensed_deg": float(np.std(sensed_e)),
    }


def moves(log: RunLog, joint: str | None = None) -> list[dict]:
    return [ev for ev in log.events if ev["kind"] == "move" and (joint is None or ev.get("joint") == joint)]


def phase(log: RunLog, joint: str) -> dict:
    """Figure 12: max |q_d - q| during the move (true and sensed) [deg] and the delay [ms]:
    the time shift s that best aligns q(t) with q_d(t - s), searched 0..500 ms in 1 ms steps."""
    j = JOINTS.index(joint)
    ev = moves(log, joint)[0]
    s = _window(log, "ground_truth", ev["start"], ev["end"])
    q = log.truth_q(j)[s]
    sp = _window(log, "setpoints", ev["start"], ev["end"])
    q_d = log.setpoint(j, 0)[sp]
    sh = _window(log, "driver_state", ev["start"], ev["end"])
    q_h = log.driver(j, "q_hall_rad")[sh]
    n = min(len(q), len(q_d), len(q_h))
    q, q_d, q_h = q[:n], q_d[:n], q_h[:n]
    best, best_s = math.inf, 0
    for shift in range(0, min(500, n // 2)):
        err = float(np.mean(np.abs(q[shift:] - q_d[: n - shift])))
        if err < best:
            best, best_s = err, shift
    return {
        "max_dynamic_error_deg": math.degrees(float(np.max(np.abs(q_d - q)))),
        "max_dynamic_error_sensed_deg": math.degrees(float(np.max(np.abs(q_d - q_h)))),
        "delay_ms": float(best_s),
    }


def efficiency(log: RunLog, joint: str) -> dict:
    """Experiment 3, eq. (16) per period: E = mean|I_servo| / mean|I_total| * 100 [%].

    Mean absolute currents (not |mean|): in period III inertia and friction currents nearly
    cancel in the mean (CALIBRATION.md), which would make E meaningless. The servo and total
    mean absolute currents over the whole move are reported beside, as Table 9 does.
    """
    j = JOINTS.index(joint)
    ev = moves(log, joint)[0]
    i_servo = log.driver(j, "i_servo_a")
    i_total = log.driver(j, "i_total_a")
    out = {"E_percent": {}, "servo_current_a": None, "total_current_a": None}
    for name, (a, b) in {"I": ("start", "accel_end"), "II": ("accel_end", "decel_start"),
                         "III": ("decel_start", "end")}.items():
        s = _window(log, "driver_state", ev[a], ev[b])
        tot = float(np.mean(np.abs(i_total[s])))
        out["E_percent"][name] = 100.0 * float(np.mean(np.abs(i_servo[s]))) / tot if tot > 0 else math.nan
    s = _window(log, "driver_state", ev["start"], ev["end"])
    out["servo_current_a"] = float(np.mean(np.abs(i_servo[s])))
    out["total_current_a"] = float(np.mean(np.abs(i_total[s])))
    return out
