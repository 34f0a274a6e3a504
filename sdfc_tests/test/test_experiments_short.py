"""Short versions of the paper's experiments, in-process, against issue 6's targets.

They run on the committed tuned gains (sdfc_description/config/sdfc_gains_tuned.yaml) and the
simulated arm, and assert the targets a short run can check. The full runs and every figure
are printed by `sdfc demo` / `sdfc experiment`; these tests keep regressions out.
"""
import math

import pytest

from sdfc import bags, experiments, metrics, tuning
from sdfc import description

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def phase_runs():
    return {c: experiments.run("phase", compensator=c, seed=0) for c in ("sdfc", "none")}


def test_phase_without_sdfc_lags_more_than_10_deg_like_figure_12(phase_runs):
    r, _ = phase_runs["none"]
    assert r["joints"]["J1"]["max_dynamic_error_deg"] > 10.0      # low gain: the paper's blue line
    assert r["joints"]["J1"]["delay_ms"] > 50.0


def test_phase_with_sdfc_stays_within_half_a_degree(phase_runs):
    r, _ = phase_runs["sdfc"]
    assert r["joints"]["J1"]["max_dynamic_error_deg"] < 0.5       # paper < 1 deg; our target 0.5


def test_a_bag_of_the_run_gives_the_same_figures(phase_runs, tmp_path):
    r, log = phase_runs["sdfc"]
    bags.write_runlog(tmp_path / "phase.bag", log)
    back = bags.read_runlog(tmp_path / "phase.bag")
    assert metrics.phase(back, "J1") == metrics.phase(log, "J1")
    assert metrics.accuracy(back, "J1") == metrics.accuracy(log, "J1")


@pytest.mark.parametrize("seed", [0, 1])
def test_single_axis_true_mae_of_every_joint_is_within_the_target(seed):
    # README's experiment 1 row: every joint <= 0.1 deg (true, at the link); 5 targets per joint,
    # the out-of-sample issue's run length (the README's figures are 20 targets)
    session = experiments.Session(seed=seed)
    out = experiments.run_single_axis(session, n_targets=5)
    for j in description.JOINTS:
        assert out[j]["n"] == 5, j
        assert out[j]["mae_deg"] <= 0.1, (j, out[j]["mae_deg"])
        assert out[j]["max_abs_deg"] < 0.5, (j, out[j]["max_abs_deg"])


def test_multi_axis_short_run_keeps_every_joint_within_the_targets():
    session = experiments.Session(seed=0)
    out = experiments.run_multi_axis(session, cycles=1)
    for j in description.JOINTS:
        assert out[j]["n"] == 4
        assert out[j]["mae_deg"] <= 0.1, j                          # target: every joint <= 0.1 deg
        assert out[j]["max_abs_deg"] < 0.5, j                       # target: all errors < 0.5 deg


def test_efficiency_and_servo_share_of_every_joint():
    session = experiments.Session(seed=0)
    out = experiments.run_efficiency(session)
    for joint in description.JOINTS:
        for period in ("I", "II", "III"):
            # eq. (16), every period; J2 period II is the paper's zero-crossing figure (39.7 %)
            assert out[joint]["E_percent"][period] < 10.0, (joint, period)
        assert out[joint]["servo_current_a"] < 0.2, joint


def test_tuned_gravity_gains_are_within_5_percent_of_the_plant_truth_on_every_joint_with_gravity():
    gains = description.load_sdfc_gains(experiments.default_gains_path())
    check = tuning.gravity_truth_check(gains)
    assert set(check) == {"J2", "J3", "J4", "J5", "J6"}        # J1 and J7 carry no gravity (G_k = 0)
    for joint, c in check.items():
        assert abs(c["k_g_error_percent"]) < 5.0, (joint, c)


def test_the_tuner_run_on_one_joint_finds_its_gravity_gain_within_5_percent():
    # section 4.2 through the drivers' own signals (never ground truth); truth only checks it.
    # (On twin_v0 the same run misses: J4 +9.2 %, J2 -8.7 %; README, "On the twin".)
    gains, _ = tuning.tune_all(seed=0, joints=("J4",), initial=description.gains_from_table6(),
                               progress=lambda *a: None)   # as `sdfc tune --joints J4` (from Table 6)
    check = tuning.gravity_truth_check(gains)
    assert abs(check["J4"]["k_g_error_percent"]) < 5.0, check["J4"]
