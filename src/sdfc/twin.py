"""The twin against the paper's hardware: the calibration table of issue 13, item 3.

The paper's system (compensator ``sdfc-paper``: eq. (12) exactly, the paper profile's firmware,
its own gains) runs the paper's experiments on an arm (a ``--plant`` file; default sim.yaml's),
and each figure the paper measured on its hardware is set against the twin's, with the issue's
tolerance:

| figure | tolerance |
| --- | --- |
| Figure 12, J1 at 60 deg/s without SDFC (``none``) | lag > 10 deg, delay in 50-500 ms |
| Figure 12, with the paper's SDFC | max dynamic error < 1 deg |
| Table 9 total current per joint | within +-25 % of the paper's |
| Table 9 servo current per joint | within a factor of 2 |
| Table 9 E per joint and period | within +-5 percentage points |
| Table 8 experiments 1 and 2 MAE, Hall-sensed (as the paper measured) | within a factor of 1.5 |

:func:`compare` runs them (in-process, lock-step) and returns the rows; :func:`markdown` lays them
out. :mod:`sdfc.twin_fit` fits the one free parameter these rows fix most directly (each joint's gear
friction level, to Table 9's total currents); the README's calibration table comes from
``sdfc twin compare`` on the arms before and after that fit.
"""
from __future__ import annotations

import time

from sdfc import experiments, report
from sdfc.description import JOINTS
from sdfc.plant.params import file_info


def _row(figure: str, joint: str, paper, twin, ok: bool, tolerance: str) -> dict:
    return {"figure": figure, "joint": joint, "paper": paper, "twin": twin, "ok": bool(ok), "tolerance": tolerance}


def compare(plant_file=None, seed: int = 0, cycles: int = 1, targets: int = 20, gains_path=None,
            progress=print) -> dict:
    """The calibration rows for the arm of ``plant_file`` (None: sim.yaml's): ``{"rows": [...],
    "met": n, "total": n, "wall_seconds": s, "plant_file": ..., "seed": seed}``. ``cycles`` of
    experiment 2 (the paper: 100) and ``targets`` per joint of experiment 1 (the paper: 20);
    ``gains_path``: the paper's system's gains (None: the committed sdfc_gains_paper.yaml, tuned on
    sim.yaml; e.g. a file of ``sdfc tune --compensator sdfc-paper --plant F --out G``)."""
    t0 = time.perf_counter()
    paper = report.paper_figures()
    rows = []
    progress("twin: phase (none, sdfc-paper)")
    none, _ = experiments.run("phase", compensator="none", seed=seed, plant_file=plant_file)
    sp, _ = experiments.run("phase", compensator="sdfc-paper", seed=seed, plant_file=plant_file, gains_path=gains_path)
    lag, delay = none["joints"]["J1"]["max_dynamic_error_deg"], none["joints"]["J1"]["delay_ms"]
    rows.append(_row("Figure 12 without SDFC: lag [deg], delay [ms]", "J1", "> 10, 50-500",
                     f"{lag:.2f}, {delay:.0f}", lag > 10.0 and 50.0 <= delay <= 500.0, "lag > 10, delay 50-500 ms"))
    err = sp["joints"]["J1"]["max_dynamic_error_deg"]
    rows.append(_row("Figure 12 with SDFC: max dynamic error [deg]", "J1", "< 1", round(err, 3), err < 1.0, "< 1 deg"))
    progress("twin: experiment 3 (sdfc-paper)")
    eff, _ = experiments.run("efficiency", compensator="sdfc-paper", seed=seed, plant_file=plant_file,
                             gains_path=gains_path)
    for j in JOINTS:
        p, t = paper["paper_efficiency"][j], eff["joints"][j]
        rows.append(_row("Table 9 total current [A]", j, p["total_a"], round(t["total_current_a"], 3),
                         abs(t["total_current_a"] - p["total_a"]) <= 0.25 * p["total_a"], "+-25 %"))
        rows.append(_row("Table 9 servo current [A]", j, p["servo_a"], round(t["servo_current_a"], 3),
                         p["servo_a"] / 2.0 <= t["servo_current_a"] <= 2.0 * p["servo_a"], "factor 2"))
        for period in ("I", "II", "III"):
            e = t["E_percent"][period]
            rows.append(_row(f"Table 9 E period {period} [%]", j, p[f"E_{period}"], round(e, 2),
                             abs(e - p[f"E_{period}"]) <= 5.0, "+-5 points"))
    for name, paper_key, kwargs in (("single-axis", "experiment1", {"n_targets": targets}),
                                    ("multi-axis", "experiment2", {"cycles": cycles})):
        progress(f"twin: {name} (sdfc-paper)")
        r, _ = experiments.run(name, compensator="sdfc-paper", seed=seed, plant_file=plant_file, gains_path=gains_path,
                               **kwargs)
        for j in JOINTS:
            p = paper["paper_results_deg"][paper_key][j]["mae"]
            t = r["joints"][j]["mae_sensed_deg"]
            rows.append(_row(f"Table 8 {paper_key} MAE, Hall-sensed [deg]", j, p, round(t, 3),
                             p / 1.5 <= t <= 1.5 * p, "factor 1.5"))
    met = sum(r["ok"] for r in rows)
    return {"rows": rows, "met": met, "total": len(rows), "wall_seconds": time.perf_counter() - t0,
            "plant_file": file_info(plant_file), "gains": sp["gains"], "seed": seed, "cycles": cycles,
            "targets": targets}


def markdown(result: dict) -> str:
    """The calibration table: one line per figure and joint, paper against twin, met or not."""
    lines = ["| figure | joint | paper | twin | tolerance | met |", "| --- | --- | --- | --- | --- | --- |"]
    for r in result["rows"]:
        lines.append(f"| {r['figure']} | {r['joint']} | {r['paper']} | {r['twin']} | {r['tolerance']} | "
                     f"{'yes' if r['ok'] else 'no'} |")
    lines.append("")
    lines.append(f"{result['met']} of {result['total']} figures within tolerance "
                 f"({result['wall_seconds']:.0f} s wall; gains {result['gains']}; seed {result['seed']}, "
                 f"experiment 2: {result['cycles']} "
                 f"cycle(s), experiment 1: {result['targets']} targets per joint)")
    return "\n".join(lines) + "\n"
