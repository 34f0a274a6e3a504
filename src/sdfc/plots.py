"""PNG plots like the paper's figures, from RunLogs, report.json dicts and friction fits.

    plot_phase(with_sdfc, without_sdfc, path)        Figure 12
    plot_currents(log, path, joint)                  Figures 11 and 18
    plot_accuracy(reports, path)                     Figures 15 and 17
    plot_friction(fits, path)                        Figure 10

Each writes one PNG and returns its path. Matplotlib is used through its object API on the Agg
canvas (no pyplot state, no display). Angles are plotted in degrees, currents in amperes, time
in seconds from the start of the move. Bad input raises :class:`sdfc.errors.ReportError`.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sdfc import report
from sdfc.bus import TICK_S
from sdfc.description import JOINTS
from sdfc.errors import ReportError
from sdfc.runlog import RunLog

COLOUR_SDFC = "tab:red"
COLOUR_SERVO = "tab:blue"
COLOUR_TOTAL = "black"
PERIOD_COLOURS = {"I": "#fde0c5", "II": "#d5e8d4", "III": "#dae8fc"}
DPI = 110


def _new_figure(width_in: float, height_in: float, rows: int = 1, cols: int = 1, **kw):
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ReportError(f"{path}: plots are written as PNG; give a path ending in .png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path


def _joint_index(joint: str) -> int:
    if joint not in JOINTS:
        raise ReportError(f"unknown joint {joint!r}: use one of {JOINTS}")
    return JOINTS.index(joint)


def _need(log: RunLog, what: str, *streams: str) -> None:
    if not isinstance(log, RunLog):
        raise ReportError(f"{what}: expected a RunLog, got {type(log).__name__}")
    missing = [s for s in streams if log.array(s).size == 0]
    if missing:
        raise ReportError(f"{what}: the run log has no {', '.join(missing)} "
                          f"(empty or not recorded); cannot plot")


def _move_of(log: RunLog, joint: str, index: int = 0) -> dict | None:
    """The ``index``-th move event of ``joint`` (or of every joint together), None if none."""
    moves = [e for e in log.events if e.get("kind") == "move" and e.get("joint") in (joint, None)]
    own = [e for e in moves if e.get("joint") == joint] or moves
    if not own:
        return None
    if index >= len(own):
        raise ReportError(f"{joint}: move {index} requested, the log has {len(own)} moves")
    return own[index]


def periods_of(log: RunLog, joint: str, move: dict | None) -> dict[str, tuple[int, int]]:
    """Periods I (acceleration), II (constant velocity), III (deceleration) as tick ranges
    [from, to): events of kind "period" ({"name": "I", "from", "to", "joint"}) when the log has
    them, otherwise the move event's start / accel_end / decel_start / end."""
    out = {}
    for e in log.events:
        if e.get("kind") == "period" and e.get("joint") in (joint, None) and e.get("name") in PERIOD_COLOURS:
            k0 = e.get("from", e.get("tick"))
            if move is None or move["start"] <= k0 < move["end"]:
                out.setdefault(e["name"], (int(k0), int(e["to"])))
    if out or move is None:
        return out
    keys = (("I", "start", "accel_end"), ("II", "accel_end", "decel_start"), ("III", "decel_start", "end"))
    return {name: (move[a], move[b]) for name, a, b in keys if a in move and b in move and move[b] > move[a]}


def _window(ticks: np.ndarray, k0: int, k1: int) -> np.ndarray:
    return (ticks >= k0) & (ticks < k1)


def _span(log: RunLog, move: dict | None, stream: str, before_s: float, after_s: float) -> tuple[int, int, int]:
    """(k_first, k_last, k_origin): the ticks to plot and the tick shown as t = 0."""
    ticks = log.ticks(stream)
    if move is None:
        return int(ticks[0]), int(ticks[-1]) + 1, int(ticks[0])
    k0 = max(int(ticks[0]), move["start"] - int(before_s / TICK_S))
    k1 = min(int(ticks[-1]) + 1, move["end"] + int(after_s / TICK_S))
    if k1 <= k0:
        raise ReportError(f"{stream}: no recorded ticks around the move [{move['start']}, {move['end']})")
    return k0, k1, move["start"]


# --- Figure 12 ---------------------------------------------------------------------------------
def plot_phase(with_sdfc: RunLog, without_sdfc: RunLog, path, joint: str = "J1",
               after_s: float = 0.5) -> Path:
    """Figure 12: desired vs true vs Hall position, position error q_d - q and total current over
    the move, with SDFC (red) and without (blue) overlaid."""
    j = _joint_index(joint)
    runs = [("with SDFC", with_sdfc, COLOUR_SDFC), ("without SDFC", without_sdfc, COLOUR_SERVO)]
    for name, log, _ in runs:
        _need(log, f"phase plot, run {name}", "setpoints", "ground_truth", "driver_state")
    fig, ax = _new_figure(8.0, 8.0, 3, 1, sharex=True)
    ax_q, ax_e, ax_i = ax[0, 0], ax[1, 0], ax[2, 0]
    desired_drawn = False
    for name, log, colour in runs:
        move = _move_of(log, joint)
        k0, k1, origin = _span(log, move, "ground_truth", 0.2, after_s)

        def series(stream, values):
            ticks = log.ticks(stream)
            m = _window(ticks, k0, k1)
            return ticks[m], values[m]

        ts, q_d = series("setpoints", log.setpoint(j, 0))
        tt, q = series("ground_truth", log.truth_q(j))
        th, q_h = series("driver_state", log.driver(j, "q_hall_rad"))
        _, i_tot = series("driver_state", log.driver(j, "i_total_a"))
        if not desired_drawn:
            ax_q.plot((ts - origin) * TICK_S, np.degrees(q_d), color="0.4", ls="--", lw=1.2, label="desired q_d")
            desired_drawn = True
        ax_q.plot((tt - origin) * TICK_S, np.degrees(q), color=colour, lw=1.4, label=f"true q, {name}")
        ax_q.step((th - origin) * TICK_S, np.degrees(q_h), where="post", color=colour, lw=0.8, alpha=0.6,
                  ls=":", label=f"Hall q, {name}")
        common, i_d, i_q = np.intersect1d(ts, tt, return_indices=True)
        err = np.degrees(q_d[i_d] - q[i_q])
        peak = float(np.max(np.abs(err))) if err.size else math.nan
        ax_e.plot((common - origin) * TICK_S, err, color=colour, lw=1.3,
                  label=f"{name}: max |q_d - q| = {peak:.2f}°")
        ax_i.plot((th - origin) * TICK_S, i_tot, color=colour, lw=1.0, label=f"I_total, {name}")
    ax_q.set_ylabel(f"{joint} position [°]")
    ax_q.legend(fontsize=8, loc="best")
    ax_e.set_ylabel("error q_d - q [°]")
    ax_e.axhline(0.0, color="0.6", lw=0.6)
    ax_e.legend(fontsize=8, loc="best")
    ax_i.set_ylabel("current [A]")
    ax_i.set_xlabel("time from move start [s]")
    ax_i.legend(fontsize=8, loc="best")
    for a in ax[:, 0]:
        a.grid(True, alpha=0.3)
    fig.suptitle(f"Figure 12: {joint} position control, with and without SDFC")
    return _save(fig, path)


# --- Figures 11 and 18 -------------------------------------------------------------------------
def plot_currents(log: RunLog, path, joint: str = "J2", move_index: int = 0, after_s: float = 0.3) -> Path:
    """Figures 11 / 18: I_sdfc (red), I_servo (blue) and I_total (black) of one joint over a move,
    periods I/II/III shaded."""
    j = _joint_index(joint)
    _need(log, f"current plot of {joint}", "driver_state")
    move = _move_of(log, joint, move_index)
    k0, k1, origin = _span(log, move, "driver_state", 0.2, after_s)
    ticks = log.ticks("driver_state")
    m = _window(ticks, k0, k1)
    t = (ticks[m] - origin) * TICK_S
    fig, ax = _new_figure(8.0, 4.5)
    a = ax[0, 0]
    for name, (p0, p1) in sorted(periods_of(log, joint, move).items(), key=lambda p: p[1][0]):
        a.axvspan((p0 - origin) * TICK_S, (p1 - origin) * TICK_S, color=PERIOD_COLOURS[name], alpha=0.7, lw=0)
        a.text(((p0 + p1) / 2 - origin) * TICK_S, 1.0, name, transform=a.get_xaxis_transform(),
               ha="center", va="bottom", fontsize=10)
    a.plot(t, log.driver(j, "i_sdfc_a")[m], color=COLOUR_SDFC, lw=1.2, label="I_sdfc")
    a.plot(t, log.driver(j, "i_servo_a")[m], color=COLOUR_SERVO, lw=1.0, label="I_servo")
    a.plot(t, log.driver(j, "i_total_a")[m], color=COLOUR_TOTAL, lw=1.2, label="I_total")
    a.axhline(0.0, color="0.6", lw=0.6)
    a.set_xlabel("time from move start [s]" if move else "time [s]")
    a.set_ylabel(f"{joint} current [A]")
    a.grid(True, alpha=0.3)
    a.legend(loc="best", fontsize=9)
    fig.suptitle(f"{joint} currents with SDFC (periods I acceleration, II constant velocity, III deceleration)",
                 fontsize=10)
    return _save(fig, path)


# --- Figures 15 and 17 -------------------------------------------------------------------------
def plot_accuracy(reports, path, title: str | None = None) -> Path:
    """Figures 15 / 17: per-joint MAE bars with SD error bars [deg], one bar per report (e.g. per
    compensator), the paper's Table 8 figures beside (grey) for experiments 1 and 2."""
    reps = [reports] if isinstance(reports, dict) else list(reports)
    if not reps:
        raise ReportError("accuracy plot: no report given")
    experiments = {r.get("experiment") for r in reps}
    if len(experiments) != 1:
        raise ReportError(f"accuracy plot: reports of one experiment expected, got {sorted(map(str, experiments))}")
    exp = experiments.pop()
    series = []
    for r in reps:
        mae = [_num((r.get("joints") or {}).get(j, {}).get("mae_deg")) for j in JOINTS]
        sd = [_num((r.get("joints") or {}).get(j, {}).get("sd_deg")) for j in JOINTS]
        series.append((r.get("compensator", "?"), mae, sd, None))
    if all(all(math.isnan(v) for v in s[1]) for s in series):
        raise ReportError(f"accuracy plot ({exp}): no joint has mae_deg in the reports")
    paper_key = report.PAPER_EXPERIMENT.get(exp)
    if paper_key:
        p = report.paper_figures()["paper_results_deg"][paper_key]
        series.append(("paper", [p[j]["mae"] for j in JOINTS], [p[j]["sd"] for j in JOINTS], "0.65"))
    colours = {"sdfc": COLOUR_SDFC, "none": COLOUR_SERVO, "model": "tab:green"}
    fig, ax = _new_figure(8.0, 4.5)
    a = ax[0, 0]
    x = np.arange(len(JOINTS))
    width = 0.8 / len(series)
    for i, (name, mae, sd, colour) in enumerate(series):
        a.bar(x + (i - (len(series) - 1) / 2) * width, np.nan_to_num(mae), width, yerr=np.nan_to_num(sd),
              capsize=3, color=colour or colours.get(name, f"C{i}"), label=name, alpha=0.9)
    a.set_xticks(x, JOINTS)
    a.set_ylabel("steady-state error: MAE ± SD [°]")
    a.grid(True, axis="y", alpha=0.3)
    a.legend(fontsize=9)
    figure = {"single-axis": "Figure 15 (experiment 1)", "multi-axis": "Figure 17 (experiment 2)"}.get(exp, exp)
    fig.suptitle(title or f"{figure}: position error per joint")
    return _save(fig, path)


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


# --- Figure 10 ---------------------------------------------------------------------------------
def plot_friction(fits: dict, path) -> Path:
    """Figure 10: mean servo current i_f [A] vs joint velocity [rad/s] at constant velocity, per
    joint, with the eq. (14) regression lines i_f = k_v0 * sgn(v) + k_v * v of each direction.

    ``fits``: {joint: {"v": [...], "i": [...], "fit_pos": (k_v0, k_v), "fit_neg": (k_v0, k_v)}}
    with k_v0 [A] and k_v [A*s/rad] (the negative line is -k_v0 + k_v * v)."""
    if not isinstance(fits, dict) or not fits:
        raise ReportError("friction plot: no joints in the fit data")
    joints = [j for j in JOINTS if j in fits] + sorted(set(fits) - set(JOINTS))
    for j in joints:
        d = fits[j]
        for key in ("v", "i", "fit_pos", "fit_neg"):
            if key not in d:
                raise ReportError(f"friction plot: {j} has no {key!r}")
        if len(d["v"]) != len(d["i"]) or len(d["v"]) == 0:
            raise ReportError(f"friction plot: {j} needs as many currents as velocities (> 0), "
                              f"got {len(d['v'])} and {len(d['i'])}")
    cols = min(len(joints), 4)
    rows = math.ceil(len(joints) / cols)
    fig, ax = _new_figure(3.2 * cols, 2.8 * rows, rows, cols)
    for n, j in enumerate(joints):
        a = ax[n // cols, n % cols]
        v = np.asarray(fits[j]["v"], dtype=float)
        i = np.asarray(fits[j]["i"], dtype=float)
        a.plot(v, i, "o", color=COLOUR_SERVO, ms=4, label="mean i_f")
        for key, sign in (("fit_pos", 1.0), ("fit_neg", -1.0)):
            k_v0, k_v = (float(x) for x in fits[j][key])
            side = v[np.sign(v) == sign]
            vmax = float(np.max(np.abs(side))) if side.size else float(np.max(np.abs(v)))
            line_v = np.linspace(0.0, sign * vmax, 20)
            a.plot(line_v, sign * k_v0 + k_v * line_v, "-", color=COLOUR_SDFC, lw=1.4,
                   label=f"{'+' if sign > 0 else '-'}: k_v0={k_v0:.3f} A, k_v={k_v:.3f} A·s/rad")
        a.axhline(0.0, color="0.6", lw=0.5)
        a.axvline(0.0, color="0.6", lw=0.5)
        a.set_title(j, fontsize=10)
        a.set_xlabel("velocity [rad/s]", fontsize=8)
        a.set_ylabel("current [A]", fontsize=8)
        a.tick_params(labelsize=7)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=6, loc="upper left")
    for n in range(len(joints), rows * cols):
        ax[n // cols, n % cols].set_visible(False)
    fig.suptitle("Figure 10: friction identification (eq. 14), both directions")
    return _save(fig, path)
