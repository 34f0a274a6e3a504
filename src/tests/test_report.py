"""sdfc.report: Markdown tables from hand-made report.json dicts (numbers in the right cells)."""
from __future__ import annotations

import math

import pytest

from sdfc import report
from sdfc.description import JOINTS
from sdfc.errors import ReportError


def tables(md: str) -> list[list[list[str]]]:
    """Every Markdown table in ``md`` as rows of cells (header first, rule dropped)."""
    out, cur = [], None
    for line in md.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if cur is None:
                cur = [cells]
            elif not all(set(c) <= set(":-") for c in cells):
                cur.append(cells)
        elif cur is not None:
            out.append(cur)
            cur = None
    if cur is not None:
        out.append(cur)
    return out


def table_after(md: str, heading: str) -> list[list[str]]:
    """The first table after the line starting with ``heading``."""
    i = md.index(heading)
    return tables(md[i:])[0]


def row(table, first_cell: str, occurrence: int = 0) -> list[str]:
    rows = [r for r in table[1:] if r[0] == first_cell]
    return rows[occurrence]


def acc(mae, sd, mx=None, sensed=None):
    d = {"mae_deg": mae, "sd_deg": sd}
    if mx is not None:
        d["max_abs_deg"] = mx
    if sensed is not None:
        d["mae_sensed_deg"] = sensed
    return d


def single(comp="sdfc", scale=1.0):
    return {"experiment": "single-axis", "compensator": comp, "mode": "inprocess", "seed": 7,
            "sim_seconds": 412.0, "wall_seconds": 95.3,
            "joints": {j: acc(0.01 * (i + 1) * scale, 0.002 * (i + 1), 0.05 * (i + 1), 0.09)
                       for i, j in enumerate(JOINTS)}}


def multi(comp="sdfc"):
    return {"experiment": "multi-axis", "compensator": comp, "mode": "ros", "seed": 7,
            "joints": {j: acc(0.031 + i / 1000, 0.012, 0.2 + i / 100) for i, j in enumerate(JOINTS)}}


def efficiency(comp="sdfc", e2_j2=4.25):
    return {"experiment": "efficiency", "compensator": comp, "mode": "inprocess", "seed": 0,
            "joints": {j: {"E_percent": {"I": 7.5 + i, "II": e2_j2 if j == "J2" else 3.0, "III": 2.5},
                           "servo_current_a": 0.05 + i / 100, "total_current_a": 1.2 + i / 10}
                       for i, j in enumerate(JOINTS)}}


def phase(comp, err, delay):
    return {"experiment": "phase", "compensator": comp, "mode": "inprocess", "seed": 0,
            "joints": {"J1": {"max_dynamic_error_deg": err, "delay_ms": delay,
                              "max_dynamic_error_sensed_deg": err + 0.1}}}


def test_table8_layout_ours_beside_paper():
    md = report.markdown_for([single(), multi()])
    t = table_after(md, "### Table 8 layout")
    assert t[0][:4] == ["Joint", "Min [°]", "Max [°]", "Exp. 1 MAE ours"]
    j2 = row(t, "J2")
    # joint, range, exp1 MAE ours/paper, SD ours/paper, exp2 MAE ours/paper, SD ours/paper
    assert j2 == ["J2", "-90", "30", "0.020", "0.23", "0.004", "0.33", "0.032", "0.23", "0.012", "0.24"]
    j7 = row(t, "J7")
    assert j7[1:3] == ["-360", "360"] and j7[3] == "0.070" and j7[4] == "0.08" and j7[8] == "0.09"


def test_table8_with_only_experiment1_leaves_experiment2_cells_empty_but_paper_filled():
    t = table_after(report.markdown_for([single()]), "### Table 8 layout")
    j4 = row(t, "J4")
    assert j4[3] == "0.040" and j4[7] == report.MISSING and j4[8] == "0.20"


def test_partial_joint_fields_print_missing():
    rep = {"experiment": "single-axis", "compensator": "sdfc", "joints": {"J3": {"mae_deg": 0.05}}}
    t = table_after(report.markdown_for([rep]), "### Table 8 layout")
    assert row(t, "J3")[3:7] == ["0.050", "0.09", report.MISSING, "0.10"]
    assert row(t, "J1")[3] == report.MISSING
    details = table_after(report.markdown_for([rep]), "### Accuracy details")
    assert [r[0] for r in details[1:]] == ["J3"]  # only the joints that ran


def test_table9_layout_ours_beside_paper():
    md = report.markdown_for([efficiency()])
    t = table_after(md, "### Table 9 layout")
    assert t[0] == ["Joint", "E I ours", "paper", "E II ours", "paper", "E III ours", "paper",
                    "Servo [A] ours", "paper", "Total [A] ours", "paper"]
    assert row(t, "J2") == ["J2", "8.50", "10.67", "4.25", "39.68", "2.50", "6.08", "0.060", "0.17", "1.300", "1.51"]
    assert row(t, "J5")[7:] == ["0.090", "0.05", "1.600", "0.91"]


def test_phase_table_and_side_by_side_comparison():
    md = report.markdown_for([phase("none", 12.4, 52.0), phase("sdfc", 0.31, 3.0), phase("model", 0.8, 6.0)])
    t = table_after(md, "### Phase")
    assert row(t, "sdfc") == ["sdfc", "J1", "0.310", "0.410", "3", "< 1°"]
    assert row(t, "none") == ["none", "J1", "12.400", "12.500", "52", "> 10° lag, 50 ms delay"]
    cmp_ = table_after(md, "### Compensators side by side")
    assert cmp_[0] == ["Joint", "sdfc: max dyn. err [°]", "sdfc: delay [ms]", "none: max dyn. err [°]",
                       "none: delay [ms]", "model: max dyn. err [°]", "model: delay [ms]"]
    assert row(cmp_, "J1") == ["J1", "0.310", "3", "12.400", "52", "0.800", "6"]


def test_comparison_groups_by_experiment_and_orders_compensators():
    md = report.markdown_for([single("model", 2.0), single("none", 10.0), single("sdfc"), efficiency("none", 55.0),
                              efficiency("sdfc")])
    assert md.index("## Experiment 1") < md.index("## Experiment 3")
    c1 = table_after(md, "### Compensators side by side (sdfc, none, model)")
    assert c1[0][1:5] == ["sdfc: MAE [°]", "sdfc: SD [°]", "sdfc: max abs [°]", "none: MAE [°]"]
    assert row(c1, "J1")[1] == "0.010" and row(c1, "J1")[4] == "0.100" and row(c1, "J1")[7] == "0.020"
    # Table 8 shows the SDFC run even when others are listed first
    t8 = table_after(md, "### Table 8 layout (sdfc)")
    assert row(t8, "J1")[3] == "0.010"
    c3 = table_after(md[md.index("## Experiment 3"):], "### Compensators side by side")
    assert row(c3, "J2")[1:5] == ["8.50", "4.25", "2.50", "0.060"]
    assert row(c3, "J2")[6] == "55.00"


def test_duplicate_compensator_runs_get_unique_labels():
    a, b = single(), single()
    b["mode"], b["seed"] = "ros", 8
    runs = report.group_reports([a, b])["single-axis"]
    assert list(runs) == ["sdfc (inprocess, seed 7)", "sdfc (ros, seed 8)"]


def test_targets_met_and_not_met():
    reps = [phase("none", 12.4, 52.0), phase("sdfc", 0.31, 3.0), single(), multi(), efficiency(e2_j2=12.0)]
    t = tables(report.targets_table(reps))[0]
    by = {r[0]: r for r in t[1:]}
    assert by["phase, J1 60°/s, no SDFC"][3] == "J1 12.400°" and by["phase, J1 60°/s, no SDFC"][4] == "yes"
    assert by["phase, with SDFC"][3] == "J1 0.310°" and by["phase, with SDFC"][4] == "yes"
    assert by["experiment 1 MAE (true)"][3].startswith("worst J7 0.070°; 7/7 pass")
    assert by["experiment 1 MAE (true)"][4] == "yes"
    assert by["experiment 2 max error (true)"][3].startswith("worst J7 0.260°")
    assert by["experiment 3 E, period II"][3].startswith("worst J2 12.00 %; 6/7 pass")
    assert by["experiment 3 E, period II"][4] == "**no**"
    assert by["experiment 3 E, period I"][4] == "**no**"  # 7.5, 8.5, 9.5, then 10.5 ...
    assert by["experiment 3 E, period I"][3].startswith("worst J7 13.50 %; 3/7 pass")
    assert by["servo current share"][3].startswith("worst J7 0.110 A") and by["servo current share"][4] == "yes"
    assert by["tuned gains vs plant truth"][3:] == ["not run", "not run"]


def test_targets_short_run_says_how_many_joints_and_nan_fails():
    rep = {"experiment": "efficiency", "compensator": "sdfc",
           "joints": {"J1": {"E_percent": {"I": 5.0, "II": math.nan, "III": 1.0}, "servo_current_a": 0.3}}}
    t = tables(report.targets_table([rep, {"experiment": "tune", "joints": {"J1": {"k_g_error_percent": -3.0},
                                                                             "J2": {"k_g_error_percent": 6.5}}}]))[0]
    by = {r[0]: r for r in t[1:]}
    assert by["experiment 3 E, period II"][3] == "worst J1 n/a %; 0/1 pass (1 of 7 joints)"
    assert by["experiment 3 E, period II"][4] == "**no**"
    assert by["servo current share"][4] == "**no**"
    assert by["experiment 1 MAE (true)"][4] == "not run"
    assert by["tuned gains vs plant truth"][3].startswith("worst J2 6.50 %; 1/2 pass")


def test_markdown_lists_runs_and_rejects_bad_input():
    md = report.markdown_for([single()])
    runs = table_after(md, "## Experiment 1")
    assert runs[1] == ["sdfc", "sdfc", "inprocess", "7", "412.0", "95.3"]
    with pytest.raises(ReportError, match="no reports"):
        report.markdown_for([])
    with pytest.raises(ReportError, match="without 'experiment'"):
        report.markdown_for([{"joints": {}}])


def test_fmt():
    assert report.fmt(None) == "–" and report.fmt(math.nan) == "n/a" and report.fmt(0.12345) == "0.123"
    assert report.fmt(3, 0) == "3" and report.fmt("x") == "x"


# --- plots --------------------------------------------------------------------------------------
import numpy as np  # noqa: E402

from sdfc import plots  # noqa: E402
from sdfc.runlog import RunLog  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def assert_png(path, min_bytes=15_000):
    assert path.is_file()
    w, h = png_size(path)
    assert w >= 400 and h >= 300
    assert path.stat().st_size > min_bytes  # a blank canvas of this size is a few kB


def move_log(delay_ticks: int, j: int = 0, k_start: int = 200, record_every: int = 1) -> RunLog:
    """A synthetic J{j+1} move 0 -> 90 deg at 60 deg/s (accel 0.5 s, decel 1 s); the true
    position lags the desired one by ``delay_ticks``; Hall position quantised to 0.1875 deg."""
    v, ta, td = math.radians(60.0), 0.5, 1.0
    tc = (math.radians(90.0) - v * ta / 2 - v * td / 2) / v
    t_end = ta + tc + td

    def q_d(t):
        t = np.clip(t, 0.0, t_end)
        return np.where(t < ta, 0.5 * v / ta * t**2,
                        np.where(t < ta + tc, v * ta / 2 + v * (t - ta),
                                 math.radians(90.0) - 0.5 * v / td * (t_end - t) ** 2))

    log = RunLog()
    n = k_start + int(t_end / 1e-3) + 500
    res = math.radians(0.1875)
    for k in range(0, n, record_every):
        t = (k - k_start) * 1e-3
        qd, q = float(q_d(t)), float(q_d(t - delay_ticks * 1e-3))
        qd_dot = float((q_d(t + 1e-3) - q_d(t - 1e-3)) / 2e-3)
        qdd = float((q_d(t + 1e-3) - 2 * q_d(t) + q_d(t - 1e-3)) / 1e-6)
        i_sdfc = 0.8 * qdd + 0.15 * np.sign(qd_dot) + 0.3 * qd_dot
        i_servo = 0.05 * math.sin(k / 15.0)
        sp = [0.0] * 21
        sp[3 * j:3 * j + 3] = [qd, qd_dot, qdd]
        log.append("setpoints", [k] + sp)
        gt = [0.0] * 28
        gt[4 * j:4 * j + 2] = [q, qd_dot]
        log.append("ground_truth", [k] + gt)
        ds = []
        for jj in range(7):
            rec = [jj, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            if jj == j:
                rec[1:7] = [round(q / res) * res, qd_dot, i_servo, i_sdfc, i_sdfc + i_servo, abs(i_sdfc + i_servo)]
            ds += rec
        log.append("driver_state", [k] + ds)
    end = k_start + int(round(t_end / 1e-3))
    log.event(k_start, "move", joint=JOINTS[j], start=k_start, accel_end=k_start + 500,
              decel_start=end - 1000, end=end)
    return log


def test_plot_phase_writes_png(tmp_path):
    p = plots.plot_phase(move_log(3), move_log(50), tmp_path / "fig12.png")
    assert p == tmp_path / "fig12.png"
    assert_png(p)


def test_plot_phase_handles_decimated_logs_and_rejects_empty(tmp_path):
    assert_png(plots.plot_phase(move_log(3, record_every=5), move_log(50), tmp_path / "a.png"))
    with pytest.raises(ReportError, match="run without SDFC: the run log has no setpoints, ground_truth, driver_state"):
        plots.plot_phase(move_log(3), RunLog(), tmp_path / "b.png")
    with pytest.raises(ReportError, match="unknown joint 'J9'"):
        plots.plot_phase(move_log(3), move_log(50), tmp_path / "c.png", joint="J9")
    with pytest.raises(ReportError, match="ending in .png"):
        plots.plot_phase(move_log(3), move_log(50), tmp_path / "c.jpg")
    assert not (tmp_path / "b.png").exists()


def test_plot_currents_shades_periods_from_move_or_period_events(tmp_path):
    log = move_log(3, j=1)
    assert plots.periods_of(log, "J2", log.events[0]) == {"I": (200, 700), "II": (700, 1450), "III": (1450, 2450)}
    assert_png(plots.plot_currents(log, tmp_path / "fig18.png", joint="J2"))
    log.event(200, "period", joint="J2", name="I", **{"from": 200, "to": 650})
    log.event(650, "period", joint="J2", name="II", **{"from": 650, "to": 1750})
    assert plots.periods_of(log, "J2", log.events[0]) == {"I": (200, 650), "II": (650, 1750)}
    assert_png(plots.plot_currents(log, tmp_path / "fig11.png", joint="J2"))
    with pytest.raises(ReportError, match="current plot of J1: the run log has no driver_state"):
        plots.plot_currents(RunLog(), tmp_path / "x.png", joint="J1")
    with pytest.raises(ReportError, match="move 3 requested, the log has 1 moves"):
        plots.plot_currents(log, tmp_path / "x.png", joint="J2", move_index=3)


def test_plot_accuracy_bars_with_paper(tmp_path):
    assert_png(plots.plot_accuracy(single(), tmp_path / "fig15.png"), 10_000)
    assert_png(plots.plot_accuracy([multi(), multi("none"), multi("model")], tmp_path / "fig17.png"), 10_000)
    with pytest.raises(ReportError, match="reports of one experiment expected"):
        plots.plot_accuracy([single(), multi()], tmp_path / "x.png")
    with pytest.raises(ReportError, match="no joint has mae_deg"):
        plots.plot_accuracy({"experiment": "single-axis", "joints": {}}, tmp_path / "x.png")
    with pytest.raises(ReportError, match="no report given"):
        plots.plot_accuracy([], tmp_path / "x.png")


def test_plot_friction(tmp_path):
    rng = np.random.default_rng(0)
    fits = {}
    for j, (kv0, kv) in {"J1": (0.145, 0.6), "J2": (0.18, 0.7), "J3": (0.2, 0.9)}.items():
        v = np.concatenate([np.linspace(0.1, 1.0, 8), -np.linspace(0.1, 1.0, 8)])
        i = kv0 * np.sign(v) + kv * v + rng.normal(0, 0.01, v.size)
        fits[j] = {"v": v.tolist(), "i": i.tolist(), "fit_pos": (kv0, kv), "fit_neg": (kv0 * 1.05, kv * 0.95)}
    assert_png(plots.plot_friction(fits, tmp_path / "fig10.png"))
    with pytest.raises(ReportError, match="no joints"):
        plots.plot_friction({}, tmp_path / "x.png")
    with pytest.raises(ReportError, match="J1 has no 'fit_neg'"):
        plots.plot_friction({"J1": {"v": [1.0], "i": [0.2], "fit_pos": (0.1, 0.1)}}, tmp_path / "x.png")
    with pytest.raises(ReportError, match="J1 needs as many currents as velocities"):
        plots.plot_friction({"J1": {"v": [1.0, 2.0], "i": [0.2], "fit_pos": (0, 0), "fit_neg": (0, 0)}},
                            tmp_path / "x.png")


def test_records_name_files_inside_the_working_directory_relatively(tmp_path, monkeypatch):
    from sdfc import description

    inside = tmp_path / "cfg" / "gains.yaml"
    monkeypatch.chdir(tmp_path)
    assert description.display_path(inside) == "cfg/gains.yaml"
    assert description.display_path("cfg/gains.yaml") == "cfg/gains.yaml"
    outside = tmp_path.parent / "elsewhere.yaml"
    assert description.display_path(outside) == str(outside.resolve())
