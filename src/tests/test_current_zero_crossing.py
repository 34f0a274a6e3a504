"""Closed loop through a current zero crossing at speed: the single sensor's sign must not run away.

J2 lowering under gravity at 60 deg/s: the motor current goes from driving (negative, friction
and lifting) through zero to braking (positive, gravity helps) while the current command sits
near zero. The current sign comes from `current_sign_method`. The failure this guards
against (seen in the tuning's friction runs before the hybrid method let the locked winding
observer decide): the command's stale sign made the current loop a positive feedback, the true
current ran to 5.7 A with a ~0 A command and the joint fell from 60 to 13 deg/s.

Ground truth (the true motor current and speed) is read here for evaluation only.
"""
import math

import numpy as np
import pytest

from sdfc.experiments import Session

J2 = 1


def _lowering_run(method: str) -> dict:
    over = {"J2": {"current_sign_method": method}}
    s = Session(seed=0, keyframe="home", firmware_overrides=over)
    s.run_for(0.1)
    start = list(s.q_home)
    start[J2] = math.radians(28.0)
    s.move(start, 0.5, "J2")
    s.run_for(0.5)
    target = list(start)
    target[J2] = math.radians(-52.0)
    ev = s.move(target, 1.0, "J2")
    log = s.log
    ticks = log.ticks("ground_truth")
    a, b = np.searchsorted(ticks, [ev["accel_end"], ev["decel_start"]])
    i_true = log.column("ground_truth", J2, 2)[a:b]
    i_cmd = log.driver(J2, "i_total_a")[a:b]
    qd = log.truth_qd(J2)[a:b]
    return {"i_true": i_true, "i_cmd": i_cmd, "qd": qd, "qd_d": log.setpoint(J2, 1)[a:b]}


@pytest.mark.slow
def test_hybrid_sign_keeps_the_current_on_its_command_through_the_zero_crossing():
    r = _lowering_run("hybrid")
    # the run does cross zero at constant speed (otherwise this test proves nothing)
    assert r["i_true"].min() < -0.3 and r["i_true"].max() > 0.3
    # the current follows its command: no runaway (it reached 5.7 A before the fix)
    assert np.max(np.abs(r["i_true"] - r["i_cmd"])) < 0.5
    # and the joint keeps its commanded speed through the crossing (it fell to 0.23 rad/s)
    assert np.max(np.abs(r["qd"] - r["qd_d"])) < 0.15


@pytest.mark.slow
def test_the_papers_voltage_sign_fails_the_same_crossing():
    """The paper's method for contrast (section 2.1, its J2 problem): the same run loses the
    current, so the test above is a real distinction, not a property of the run."""
    r = _lowering_run("voltage")
    assert np.max(np.abs(r["i_true"] - r["i_cmd"])) > 0.5
