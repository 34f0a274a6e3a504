"""The posture map extension: tuned from the drivers' own signals, carried by the gains file, and
what it does for a joint with a torque that goes with its angle (a cable harness)."""
import math

import numpy as np
import pytest
import yaml

from sdfc import description, experiments, tuning
from sdfc.errors import ConfigError, DescriptionError
from sdfc.firmware.config import POSTURE_KNOTS
from sdfc.plant.params import load_plant

K_C = 2.0   # [N*m/rad] a cable harness on J1, twin_v2's value (sdfc_sim/README.md, (K1))


@pytest.fixture(scope="module")
def cabled(tmp_path_factory):
    """sim.yaml's arm (the one the committed gains were tuned on) with a cable harness on J1 only."""
    path = tmp_path_factory.mktemp("plant") / "cable.yaml"
    path.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": {"joints": {"J1": {
        "cable_stiffness_nm_per_rad": K_C}}}}}}))
    return load_plant(path)


@pytest.fixture(scope="module")
def committed():
    return description.load_sdfc_gains(experiments.default_gains_path())


def _slope_a_per_rad(g) -> float:
    q = np.linspace(g.posture_q_min_rad, g.posture_q_max_rad, POSTURE_KNOTS)
    return float(np.polyfit(q, np.array(g.posture_i_a), 1)[0])


def _phase(gains, plant, tmp_path) -> float:
    path = tmp_path / f"gains-{len(list(tmp_path.iterdir()))}.yaml"
    tuning.write_gains(path, gains, "test")
    s = experiments.Session(compensator="sdfc", seed=0, gains_path=path, plant_params=plant)
    return experiments.run_phase(s)["J1"]["max_dynamic_error_deg"]


def test_the_tuner_finds_a_cable_harness_as_the_slope_of_the_map_and_nothing_where_there_is_none(cabled, committed):
    home = list(description.load_postures()["home"])
    g, data = tuning.tune_posture_map("J1", committed, home, seed=0, plant=cabled)
    motor = description.load_motors()["J1"]
    truth = K_C / (motor.k_t * motor.gear_ratio)     # [A/rad] evaluation only: the tuner never reads it
    assert _slope_a_per_rad(g) == pytest.approx(truth, rel=0.15)
    assert max(abs(v) for v in data["passes"][-1]["residual_a"]) < 0.02     # the second pass converged
    plain, _ = tuning.tune_posture_map("J1", committed, home, seed=0)    # sim.yaml: no cable on J1
    assert max(abs(v) for v in plain.posture_i_a) < 0.03


def test_the_map_takes_back_most_of_the_phase_error_the_cable_costs(cabled, committed, tmp_path):
    home = list(description.load_postures()["home"])
    g, _ = tuning.tune_posture_map("J1", committed, home, seed=0, plant=cabled)
    without = _phase(committed, cabled, tmp_path)
    with_map = _phase({**committed, "J1": g}, cabled, tmp_path)
    clean = _phase(committed, None, tmp_path)        # the arm without the cable, same gains
    assert without > clean + 0.3            # the cable costs J1's phase run something to win back
    assert with_map - clean < 0.3 * (without - clean), (without, with_map, clean)


def test_gains_files_carry_the_map_and_refuse_a_bad_one(tmp_path, committed):
    table = tuple(0.01 * n - 0.06 for n in range(POSTURE_KNOTS))
    gains = dict(committed)
    gains["J1"] = tuning.replace(committed["J1"], posture_q_min_rad=-1.4, posture_q_max_rad=1.4, posture_i_a=table)
    path = tmp_path / "g.yaml"
    tuning.write_gains(path, gains, "test")
    back = description.load_sdfc_gains(path)
    assert back["J1"].posture_i_a == pytest.approx(table) and back["J1"].posture_q_max_rad == 1.4
    assert back["J2"].posture_i_a == (0.0,) * POSTURE_KNOTS          # no table written for a joint without one
    assert "posture_i_a" not in yaml.safe_load(path.read_text())["gains"]["J2"]
    doc = yaml.safe_load(path.read_text())
    doc["gains"]["J1"]["posture_i_a"] = [0.1] * 4
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(DescriptionError, match=r"gains.J1.posture_i_a.*list of 13 currents"):
        description.load_sdfc_gains(path)


def test_the_paper_profile_has_no_posture_map(tmp_path):
    with pytest.raises(ConfigError, match="posture-map is a project extension"):
        tuning.main_tune(out_path=tmp_path / "g.yaml", joints=["J1"], profile="paper", posture_map=True)
    assert not (tmp_path / "g.yaml").exists()
