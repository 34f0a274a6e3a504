"""Markdown reports from report.json dicts, laid out like the paper's Tables 8 and 9.

A report dict (one run, issue 6's schema)::

    {"experiment": "phase" | "single-axis" | "multi-axis" | "efficiency", "compensator": "sdfc" |
     "none" | "model" | "sdfc-paper", "mode": ..., "seed": ..., "sim_seconds": ..., "wall_seconds": ...,
     "joints": {"J1": {"mae_deg", "sd_deg", "max_abs_deg", "mae_sensed_deg",
                       "max_dynamic_error_deg", "delay_ms",
                       "E_percent": {"I", "II", "III"}, "servo_current_a", "total_current_a"}, ...}}

Any subset of the fields may be present; a missing figure prints as "–". The paper's figures
come from sdfc_description/config/work_ranges.yaml (Tables 8 and 9 as printed). Pure string
building: no I/O beyond reading that YAML once. Bad input raises ReportError.
"""
from __future__ import annotations

import functools
import math

from sdfc import compensators, description
from sdfc.description import JOINTS
from sdfc.errors import ReportError

EXPERIMENT_ORDER = ("phase", "single-axis", "multi-axis", "efficiency")
COMPENSATOR_ORDER = compensators.COMPENSATORS
PAPER_EXPERIMENT = {"single-axis": "experiment1", "multi-axis": "experiment2"}
TITLES = {
    "phase": "Phase compensation (Figure 12: J1 at 60°/s)",
    "single-axis": "Experiment 1: single-axis repeatability",
    "multi-axis": "Experiment 2: multi-axis repeatability (P1-P4)",
    "efficiency": "Experiment 3: compensator efficiency",
}
MISSING = "–"


@functools.cache
def paper_figures() -> dict:
    """{'work_ranges_deg', 'paper_results_deg', 'paper_efficiency'} from work_ranges.yaml."""
    path = description.config_path("work_ranges.yaml")
    data = description.read_yaml(path)
    for key in ("work_ranges_deg", "paper_results_deg", "paper_efficiency"):
        if key not in data:
            raise description.DescriptionError(path, key, "missing")
    return data


# --- formatting ---------------------------------------------------------------------------------
def fmt(value, digits: int = 3) -> str:
    """A number with ``digits`` decimals; None -> '–', NaN -> 'n/a'."""
    if value is None:
        return MISSING
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if math.isnan(value):
        return "n/a"
    return f"{value:.{digits}f}"


def _table(header: list[str], rows: list[list[str]], align: list[str] | None = None) -> str:
    align = align or ["l"] + ["r"] * (len(header) - 1)
    rule = [":---" if a == "l" else "---:" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(rule) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _get(report: dict, joint: str, key: str, sub: str | None = None):
    j = (report.get("joints") or {}).get(joint) or {}
    v = j.get(key)
    if sub is not None:
        v = v.get(sub) if isinstance(v, dict) else None
    return v


def _joints_of(reports: list[dict]) -> list[str]:
    present = {j for r in reports for j in (r.get("joints") or {})}
    return [j for j in JOINTS if j in present] + sorted(present - set(JOINTS))


def _order(value: str, order: tuple) -> tuple:
    return (order.index(value), "") if value in order else (len(order), str(value))


def group_reports(reports: list[dict]) -> dict[str, dict[str, dict]]:
    """{experiment: {label: report}} in the canonical orders; a label is the compensator, made
    unique with mode and seed when one experiment has several runs of one compensator."""
    by_exp: dict[str, list[dict]] = {}
    for r in reports:
        if "experiment" not in r:
            raise ReportError(f"report without 'experiment': keys {sorted(r)}")
        by_exp.setdefault(r["experiment"], []).append(r)
    out = {}
    for exp in sorted(by_exp, key=lambda e: _order(e, EXPERIMENT_ORDER)):
        runs = sorted(by_exp[exp], key=lambda r: _order(r.get("compensator", "?"), COMPENSATOR_ORDER))
        comps = [r.get("compensator", "?") for r in runs]
        labelled = {}
        for r, c in zip(runs, comps):
            label = c if comps.count(c) == 1 else f"{c} ({r.get('mode', '?')}, seed {r.get('seed', '?')})"
            labelled[label] = r
        out[exp] = labelled
    return out


def _primary(runs: dict[str, dict]) -> tuple[str, dict] | None:
    """The run the paper's tables show: the SDFC one if there is one, else the first."""
    for label, r in runs.items():
        if r.get("compensator") == "sdfc":
            return label, r
    return next(iter(runs.items()), None)


# --- the paper's tables -------------------------------------------------------------------------
def table8(single: dict | None, multi: dict | None) -> str:
    """Table 8's layout: joint, work range, experiment 1 and 2 MAE/SD [deg], ours beside the paper's."""
    paper = paper_figures()
    ranges, results = paper["work_ranges_deg"], paper["paper_results_deg"]
    header = ["Joint", "Min [°]", "Max [°]",
              "Exp. 1 MAE ours", "paper", "Exp. 1 SD ours", "paper",
              "Exp. 2 MAE ours", "paper", "Exp. 2 SD ours", "paper"]
    rows = []
    for j in JOINTS:
        row = [j, fmt(ranges[j]["min"], 0), fmt(ranges[j]["max"], 0)]
        for rep, key in ((single, "experiment1"), (multi, "experiment2")):
            p = results[key][j]
            row += [fmt(_get(rep, j, "mae_deg")) if rep else MISSING, fmt(p["mae"], 2),
                    fmt(_get(rep, j, "sd_deg")) if rep else MISSING, fmt(p["sd"], 2)]
        rows.append(row)
    note = ("Errors in degrees: ours are the true steady-state errors (simulator ground truth); the paper "
            "measured with its Hall sensors (see the details table for our Hall-sensed MAE). Work ranges "
            "as we use them: J2 printed -30..90 (mirrored to our joint sign), J5 printed -90..-90 (typo).")
    return _table(header, rows) + "\n\n" + note


def accuracy_details(runs: dict[str, dict]) -> str:
    """Per joint and run: MAE, SD, max abs error (true) and MAE (Hall-sensed) [deg]."""
    header = ["Joint"]
    for label in runs:
        header += [f"{label} MAE", f"{label} SD", f"{label} max abs", f"{label} MAE sensed"]
    rows = []
    for j in _joints_of(list(runs.values())):
        row = [j]
        for r in runs.values():
            row += [fmt(_get(r, j, k)) for k in ("mae_deg", "sd_deg", "max_abs_deg", "mae_sensed_deg")]
        rows.append(row)
    return _table(header, rows)


def table9(eff: dict) -> str:
    """Table 9's layout: E [%] in periods I, II, III (eq. 16) and mean servo/total current [A],
    ours beside the paper's."""
    paper = paper_figures()["paper_efficiency"]
    header = ["Joint", "E I ours", "paper", "E II ours", "paper", "E III ours", "paper",
              "Servo [A] ours", "paper", "Total [A] ours", "paper"]
    rows = []
    for j in JOINTS:
        p = paper[j]
        rows.append([j,
                     fmt(_get(eff, j, "E_percent", "I"), 2), fmt(p["E_I"], 2),
                     fmt(_get(eff, j, "E_percent", "II"), 2), fmt(p["E_II"], 2),
                     fmt(_get(eff, j, "E_percent", "III"), 2), fmt(p["E_III"], 2),
                     fmt(_get(eff, j, "servo_current_a")), fmt(p["servo_a"], 2),
                     fmt(_get(eff, j, "total_current_a")), fmt(p["total_a"], 2)])
    return _table(header, rows)


PAPER_PHASE = {"none": "> 10° lag, 50 ms delay", "sdfc": "< 1°", "sdfc-paper": "< 1°"}


def phase_table(runs: dict[str, dict]) -> str:
    """Per run and joint: max dynamic error |q_d - q| [deg] and delay [ms], the paper's beside."""
    header = ["Compensator", "Joint", "max dynamic error [°]", "sensed [°]", "delay [ms]", "paper"]
    align = ["l", "l", "r", "r", "r", "l"]
    rows = []
    for label, r in runs.items():
        for j in _joints_of([r]):
            rows.append([label, j, fmt(_get(r, j, "max_dynamic_error_deg")),
                         fmt(_get(r, j, "max_dynamic_error_sensed_deg")), fmt(_get(r, j, "delay_ms"), 0),
                         PAPER_PHASE.get(r.get("compensator"), MISSING) if j == "J1" else MISSING])
    return _table(header, rows, align)


COMPARE_FIELDS = {
    "phase": [("max dyn. err [°]", "max_dynamic_error_deg", None, 3), ("delay [ms]", "delay_ms", None, 0)],
    "single-axis": [("MAE [°]", "mae_deg", None, 3), ("SD [°]", "sd_deg", None, 3),
                    ("max abs [°]", "max_abs_deg", None, 3)],
    "multi-axis": [("MAE [°]", "mae_deg", None, 3), ("SD [°]", "sd_deg", None, 3),
                   ("max abs [°]", "max_abs_deg", None, 3)],
    "efficiency": [("E I [%]", "E_percent", "I", 2), ("E II [%]", "E_percent", "II", 2),
                   ("E III [%]", "E_percent", "III", 2), ("servo [A]", "servo_current_a", None, 3)],
}


def comparison_table(experiment: str, runs: dict[str, dict]) -> str:
    """Side by side: one column group per run (compensator) of the same experiment."""
    fields = COMPARE_FIELDS.get(experiment) or [("MAE [°]", "mae_deg", None, 3)]
    header = ["Joint"] + [f"{label}: {name}" for label in runs for name, *_ in fields]
    rows = []
    for j in _joints_of(list(runs.values())):
        rows.append([j] + [fmt(_get(r, j, key, sub), d) for r in runs.values() for _, key, sub, d in fields])
    return _table(header, rows)


def runs_table(runs: dict[str, dict]) -> str:
    header = ["Run", "compensator", "mode", "seed", "sim [s]", "wall [s]"]
    rows = [[label, str(r.get("compensator", MISSING)), str(r.get("mode", MISSING)), str(r.get("seed", MISSING)),
             fmt(r.get("sim_seconds"), 1), fmt(r.get("wall_seconds"), 1)] for label, r in runs.items()]
    return _table(header, rows, ["l", "l", "l", "r", "r", "r"])


# --- targets (issue 6) --------------------------------------------------------------------------
def _find(groups, experiment: str, compensator: str) -> dict | None:
    for r in groups.get(experiment, {}).values():
        if r.get("compensator") == compensator:
            return r
    return None


def _values(report: dict | None, key: str, sub: str | None = None, joints=None) -> dict[str, float]:
    if report is None:
        return {}
    out = {}
    for j in joints or _joints_of([report]):
        v = _get(report, j, key, sub)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[j] = float(v)
    return out


def _worst(values: dict[str, float], pick_max: bool = True) -> tuple[str, float]:
    """The joint farthest from passing (NaN counts as worst)."""
    def key(item):
        v = item[1]
        return math.inf if math.isnan(v) else (v if pick_max else -v)
    return max(values.items(), key=key)


def _check(values: dict[str, float], ok, unit: str, pick_max: bool = True, digits: int = 3,
           per_joint: bool = True) -> tuple[str, str]:
    """(ours, met): the worst joint's figure and, for every-joint targets, how many pass."""
    if not values:
        return "not run", "not run"
    j, v = _worst(values, pick_max)
    n_ok = sum(1 for x in values.values() if not math.isnan(x) and ok(x))
    met = "yes" if n_ok == len(values) else "**no**"
    if not per_joint:
        return f"{j} {fmt(v, digits)}{unit}", met
    scope = f"{len(values)} of 7 joints" if len(values) < len(JOINTS) else "all joints"
    return f"worst {j} {fmt(v, digits)}{unit}; {n_ok}/{len(values)} pass ({scope})", met


TARGETS = [
    # (label, paper, our target, experiment, compensator, field, sub, test, unit, pick_max, joints)
    ("phase, J1 60°/s, no SDFC", "> 10° lag, 50 ms delay", "reproduce (> 10°)",
     "phase", "none", "max_dynamic_error_deg", None, lambda v: v > 10.0, "°", False, ("J1",)),
    ("phase, with SDFC", "< 1°", "< 0.5°",
     "phase", "sdfc", "max_dynamic_error_deg", None, lambda v: v < 0.5, "°", True, ("J1",)),
    ("experiment 1 MAE (true)", "J2 0.23°, others ≈ 0.1°", "every joint ≤ 0.1°",
     "single-axis", "sdfc", "mae_deg", None, lambda v: v <= 0.1, "°", True, None),
    ("experiment 2 MAE (true)", "J2 0.23°, J4 0.20°", "every joint ≤ 0.1°",
     "multi-axis", "sdfc", "mae_deg", None, lambda v: v <= 0.1, "°", True, None),
    ("experiment 2 max error (true)", "within 0.5° (2 SD)", "all errors < 0.5°",
     "multi-axis", "sdfc", "max_abs_deg", None, lambda v: v < 0.5, "°", True, None),
    ("experiment 3 E, period II", "< 10 % except J2 (39.7 %)", "< 10 % every joint",
     "efficiency", "sdfc", "E_percent", "II", lambda v: v < 10.0, " %", True, None),
    ("experiment 3 E, period III", "< 10 %", "< 10 % every joint",
     "efficiency", "sdfc", "E_percent", "III", lambda v: v < 10.0, " %", True, None),
    ("experiment 3 E, period I", "4.5-12 %", "< 10 % every joint",
     "efficiency", "sdfc", "E_percent", "I", lambda v: v < 10.0, " %", True, None),
    ("servo current share", "< 0.2 A", "< 0.2 A every joint",
     "efficiency", "sdfc", "servo_current_a", None, lambda v: v < 0.2, " A", True, None),
    ("tuned gains vs plant truth", "(not knowable on hardware)", "k_g within 5 % of true gravity current",
     "tune", None, "k_g_error_percent", None, lambda v: abs(v) <= 5.0, " %", True, None),
]


def targets_table(reports: list[dict]) -> str:
    """Issue 6's targets beside ours: the worst joint's figure, how many joints pass, met or not.

    The tuning row reads ``joints.J.k_g_error_percent`` of a report with experiment "tune"."""
    groups = group_reports(reports)
    rows = []
    for label, paper, target, exp, comp, key, sub, ok, unit, pick_max, joints in TARGETS:
        if comp is None:
            rep = next(iter(groups.get(exp, {}).values()), None)
        else:
            rep = _find(groups, exp, comp)
        vals = _values(rep, key, sub, joints)
        if key == "k_g_error_percent":
            vals = {j: abs(v) for j, v in vals.items()}
        ours, met = _check(vals, ok, unit, pick_max, 2 if unit == " %" else 3, per_joint=joints is None)
        rows.append([label, paper, target, ours, met])
    return _table(["target", "paper", "our target", "ours", "met"], rows, ["l", "l", "l", "l", "l"])


# --- the whole report -----------------------------------------------------------------------------
def markdown_for(reports: list[dict]) -> str:
    """report.md: targets, then per experiment the runs, the paper's table layout (for the SDFC
    run) and, when several compensators ran, a side-by-side comparison."""
    if not reports:
        raise ReportError("no reports given: nothing to write")
    groups = group_reports(reports)
    parts = ["# sdfc experiment report", "", "## Targets (issue 6)", "", targets_table(reports)]
    table8_done = False
    for exp, runs in groups.items():
        parts += ["", f"## {TITLES.get(exp, exp)}", "", runs_table(runs)]
        prim = _primary(runs)
        if exp in PAPER_EXPERIMENT and not table8_done:
            single = _primary(groups.get("single-axis", {}))
            multi = _primary(groups.get("multi-axis", {}))
            parts += ["", "### Table 8 layout"
                      + (f" ({', '.join(sorted({p[0] for p in (single, multi) if p}))})"), "",
                      table8(single[1] if single else None, multi[1] if multi else None)]
            table8_done = True
        if exp in PAPER_EXPERIMENT:
            parts += ["", "### Accuracy details [°]", "", accuracy_details(runs)]
        elif exp == "efficiency" and prim:
            parts += ["", f"### Table 9 layout ({prim[0]})", "", table9(prim[1]),
                      "", "E = mean|I_servo| / mean|I_total| x 100 % per period (eq. 16); currents are "
                      "mean absolute values over the whole move."]
        elif exp == "phase":
            parts += ["", "### Phase", "", phase_table(runs)]
        if len(runs) > 1:
            parts += ["", f"### Compensators side by side ({', '.join(runs)})", "", comparison_table(exp, runs)]
    return "\n".join(parts) + "\n"
