"""sdfc twin fit: the gear friction factors s_j that make the paper's system draw Table 9's currents."""
import json

import pytest
import yaml

from sdfc import cli, report, twin_fit
from sdfc.description import JOINTS
from sdfc.plant.family import load_base
from sdfc.plant.params import PlantParams, ROS_NODE_KEY

TWIN = "sdfc_sim/config/plants/twin_v1.yaml"
PAPER = {j: float(v["total_a"]) for j, v in report.paper_figures()["paper_efficiency"].items()}


def test_the_first_step_scales_by_the_current_ratio_and_later_steps_are_secant_roots():
    assert twin_fit._next_factor([(1.0, 0.8)], 1.0) == pytest.approx(1.25)
    # I = 0.4 + 0.4 s: the secant through two points lands on the root s = 1.5
    assert twin_fit._next_factor([(1.0, 0.8), (1.25, 0.9)], 1.0) == pytest.approx(1.5)


def test_a_bracketed_root_is_never_left_and_the_bounds_hold():
    # a jump between s 2.0 (short) and 2.5 (far over): the next step stays inside (2.0, 2.5)
    s = twin_fit._next_factor([(1.0, 0.5), (2.0, 0.95), (2.5, 2.0)], 1.0)
    assert 2.0 < s < 2.5
    assert twin_fit._next_factor([(1.0, 0.2)], 1.0) == twin_fit.S_MAX
    assert twin_fit._next_factor([(1.0, 5.0)], 1.0) == twin_fit.S_MIN


def test_the_fit_converges_on_a_linear_arm_and_writes_a_valid_plant_file(tmp_path, monkeypatch):
    """_totals replaced by a known law I_j = g_j + c_j s_j (no simulation): the fit must find each
    s_j = (I_paper - g_j) / c_j, stop a joint whose root lies beyond S_MAX at the bound, and write
    the fitted friction as base level x s_j."""
    params, base_over = load_base(TWIN)
    roots = {"J1": 1.3, "J2": 4.0, "J3": 0.7, "J4": 2.0, "J5": 1.0, "J6": 1.8, "J7": 0.9}
    base_level = {jp.name: jp.friction.gear_coulomb_nm for jp in params.joints}
    calls = []

    def totals(plant_file, gains_path, seed):
        calls.append(plant_file)
        p = PlantParams.load(overrides=plant_file)
        out = {}
        for jp in p.joints:
            s = jp.friction.gear_coulomb_nm / base_level[jp.name]
            g = 0.3 * PAPER[jp.name]        # a share that does not scale with friction
            out[jp.name] = g + (PAPER[jp.name] - g) * s / roots[jp.name]
        return out
    monkeypatch.setattr(twin_fit, "_totals", totals)
    rec = twin_fit.fit(TWIN, tmp_path / "fit", iterations=8, progress=lambda m: None)
    for j in JOINTS:
        r = rec["result"][j]
        if roots[j] <= twin_fit.S_MAX:
            assert r["fitted"] and abs(r["factor"] - roots[j]) < 0.05 * roots[j], (j, r)
        else:     # the bound reached, still off: the base level kept (step 5)
            assert r["kept_base"] and r["bound_reached"] == twin_fit.S_MAX and r["factor"] == 1.0, (j, r)
            assert not r["fitted"] and r["bound_residual"] < -twin_fit.TOLERANCE
    assert len(calls) == len(rec["iterations"]) + 1          # the fitted arm measured once more
    fitted = yaml.safe_load((tmp_path / "fit" / "twin_fitted.yaml").read_text())
    joints = fitted[ROS_NODE_KEY]["ros__parameters"]["plant"]["joints"]
    for jp in params.joints:
        s = rec["result"][jp.name]["factor"]
        for f in twin_fit.FIT_FIELDS:
            assert joints[jp.name][f] == pytest.approx(getattr(jp.friction, f) * s)
        kept = {k: v for k, v in base_over["joints"][jp.name].items() if k not in twin_fit.FIT_FIELDS}
        assert kept and all(joints[jp.name][k] == v for k, v in kept.items())   # the base file's own values
    PlantParams.load(overrides=tmp_path / "fit" / "twin_fitted.yaml")
    assert json.loads((tmp_path / "fit" / "fit.json").read_text())["base_sha256"] == rec["base_sha256"]
    for it in range(len(rec["iterations"])):
        assert (tmp_path / "fit" / "iterations" / f"round-0-iter-{it}.yaml").is_file()


def test_one_real_iteration_measures_the_twin_and_the_check_repeats_it(tmp_path):
    rec = twin_fit.fit(TWIN, tmp_path / "fit", iterations=1, progress=lambda m: None)
    first = rec["iterations"][0]
    assert all(v == 1.0 for v in first["factors"].values())
    assert rec["check"]["total_current_a"] == first["total_current_a"]   # the same arm, the same bits
    assert all(0.1 < first["total_current_a"][j] < 5.0 for j in JOINTS)


def test_bad_input_is_refused_before_anything_is_written(tmp_path, capsys):
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "keep.txt").write_text("mine")
    assert cli.main(["twin", "fit", "--plant", TWIN, "--out", str(busy)]) == 2
    assert "not empty" in capsys.readouterr().err and sorted(p.name for p in busy.iterdir()) == ["keep.txt"]
    assert cli.main(["twin", "fit", "--plant", TWIN, "--iterations", "0", "--out", str(tmp_path / "a")]) == 2
    assert cli.main(["twin", "fit", "--plant", TWIN, "--name", "../x", "--out", str(tmp_path / "b")]) == 2
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_each_further_round_tunes_on_the_last_rounds_fitted_arm_and_fits_with_those_gains(tmp_path, monkeypatch):
    seen = []

    def totals(plant_file, gains_path, seed):
        seen.append(gains_path)
        p = PlantParams.load(overrides=plant_file)
        return {jp.name: PAPER[jp.name] for jp in p.joints}     # every joint met at once

    def tune(plant_file, out_path, seed):
        assert plant_file == str(tmp_path / "fit" / "twin_fitted.yaml")
        PlantParams.load(overrides=plant_file)                   # the round's fitted arm, written by then
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text("tuned\n")
        return out_path
    monkeypatch.setattr(twin_fit, "_totals", totals)
    monkeypatch.setattr(twin_fit, "_tune", tune)
    rec = twin_fit.fit(TWIN, tmp_path / "fit", iterations=3, rounds=3, progress=lambda m: None)
    g1, g2 = (str(tmp_path / "fit" / "gains" / f"round-{r}.yaml") for r in (1, 2))
    assert seen == [None, None, g1, g1, g2, g2]                  # (an iteration and the check per round)
    assert [r["gains"] for r in rec["rounds"]] == ["sdfc_gains_paper.yaml", g1, g2] and rec["gains"] == g2


def test_twin_v2_is_twin_v1_with_only_the_gear_friction_scaled_by_the_factors_in_its_header():
    import pathlib
    import re

    plants = pathlib.Path(__file__).resolve().parents[2] / "sdfc_sim" / "config" / "plants"
    v1 = PlantParams.load(overrides=plants / "twin_v1.yaml").to_flat()
    v2 = PlantParams.load(overrides=plants / "twin_v2.yaml").to_flat()
    header = (plants / "twin_v2.yaml").read_text()
    factors = {j: float(s) for j, s in re.findall(r"#   (J\d): s ([0-9.]+)[ ,]", header)}
    assert sorted(factors) == list(JOINTS)
    changed = {k for k in v1 if v1[k] != v2[k]}
    assert changed == {f"plant.joints.{j}.{f}" for j in JOINTS for f in twin_fit.FIT_FIELDS if factors[j] != 1.0}
    for key in changed:
        j = key.split(".")[2]
        assert v2[key] == pytest.approx(v1[key] * factors[j], rel=1e-4)
        assert twin_fit.S_MIN <= factors[j] <= twin_fit.S_MAX
