"""The in-service adaptation extension: the friction scale lambda and the gravity scale mu learned
from the servo current while a joint is commanded at a steady speed, bounded, carried from a warm-up
into the experiment, and what they do for an arm whose friction or payload is not the one the gains
were tuned on."""
import math

import pytest
import yaml

from sdfc import experiments
from sdfc.errors import ConfigError
from sdfc.firmware import JointFirmware, load
from sdfc.firmware.compensator import friction_current_a, sdfc_current_a
from sdfc.firmware.hall import code_of_count

NO_CAL = {"current_offset_calibration_ticks": 0}
ON = {"friction_adapt_rate_per_s": 1.0}
# sim.yaml's J1 harmonic-drive friction (plant.joints.J1), which the committed gains were tuned on
J1_GEAR = {"gear_breakaway_nm": 11.5, "gear_coulomb_nm": 8.5, "gear_viscous_nms": 6.0}


def _plant(tmp_path, scale: float) -> str:
    """sim.yaml's arm with J1's gear friction times ``scale`` (a plant file)."""
    path = tmp_path / f"j1-friction-x{scale:g}.yaml"
    path.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": {"joints": {"J1": {
        k: v * scale for k, v in J1_GEAR.items()}}}}}}))
    return str(path)


# --- the law --------------------------------------------------------------------------------------

def test_the_scale_multiplies_the_friction_terms_and_nothing_else():
    args = (0.1, 0.001, 0.8, 0.5, -0.02, 10, 50, 0.3, 1.0, 0.25, 0.05, 0.01, 0.03)
    rest = sdfc_current_a(0.1, 0.001, 0.0, 0.0, -0.02, 10, 50, 0.3, 1.0)          # inertia + gravity
    f = friction_current_a(0.8, 0.5, 0.3, 0.25, 0.05, 0.01, 0.03)
    assert sdfc_current_a(*args) == sdfc_current_a(*args, friction_scale=1.0)     # 1: as tuned, to the bit
    assert sdfc_current_a(*args, friction_scale=1.3) - rest == pytest.approx(1.3 * f, abs=1e-12)
    assert sdfc_current_a(*args[:7], 0.0, 1.0, friction_scale=1.3) == pytest.approx((0.1 + 0.001 * 10) * 1.0 - 0.02 * 50)
    no_gravity = sdfc_current_a(0.1, 0.001, 0.8, 0.5, 0.0, 10, 50, 0.3, 1.0, 0.25, 0.05, 0.01, 0.03)
    assert sdfc_current_a(*args, gravity_scale=1.5) - no_gravity == pytest.approx(1.5 * -0.02 * 50, abs=1e-12)
    assert sdfc_current_a(*args[:7], 0.0, 1.0, gravity_scale=0.5) == pytest.approx((0.1 + 0.001 * 10) * 1.0 - 0.01 * 50)


def _firmware(joint="J1", **over):
    fw = JointFirmware(load(joint, {**NO_CAL, **over}))
    fw.home(0.0, code_of_count(0))
    return fw


def _drive(fw, qd: float, qdd: float, ticks: int = 400) -> None:
    """Commands at speed qd [rad/s] and acceleration qdd, the Hall code following the command
    exactly (a joint that tracks; the servo current is what the firmware makes of it)."""
    res = fw.cfg.resolution_rad
    q = fw.q_hall_rad
    for _ in range(ticks):
        q += qd * fw.cfg.dt_s
        fw.tick(code_of_count(round(q / res)), 0.3, q, qd, qdd)


@pytest.mark.parametrize("qd,qdd,adapts", [(0.0, 0.0, False), (0.05, 0.0, False), (0.5, 2.0, False),
                                           (0.5, 0.0, True), (-0.5, 0.04, True)])
def test_it_adapts_only_while_the_command_is_steady_and_fast_enough(qd, qdd, adapts):
    fw = _firmware(**ON)   # J1: 0.1 rad/s and 0.05 rad/s^2 (driver.yaml)
    _drive(fw, qd, qdd)
    assert (fw.friction_adapt_ticks > 300) == adapts
    assert (fw.friction_adapt_ticks == 0) == (not adapts)
    if not adapts:
        assert fw.friction_scale == 1.0


def test_off_by_default_the_scale_stays_what_it_was_given():
    fw = _firmware(friction_scale=1.2)
    _drive(fw, 0.5, 0.0)
    assert fw.friction_scale == 1.2 and fw.friction_adapt_ticks == 0 and fw.counters()["friction_adapt_ticks"] == 0


def test_the_scale_stays_within_its_bounds():
    # a joint that cannot follow (held at count 0) while commanded: the servo current climbs, lambda rises to its bound
    fw = _firmware(friction_scale_limit=0.1, friction_adapt_rate_per_s=50.0)
    for k in range(1500):
        fw.tick(code_of_count(0), 0.3, 0.5 * k * 1e-3, 0.5, 0.0)
    assert fw.friction_adapt_ticks > 0 and fw.friction_scale == pytest.approx(1.1, abs=1e-12)


def test_configure_keeps_what_was_learned_unless_a_new_scale_is_given():
    fw = _firmware(**ON)
    fw.friction_scale = 0.9                       # as if learned
    fw.configure(load("J1", {**NO_CAL, **ON, "velocity_kp_a_per_rad_s": 1.1}))
    assert fw.friction_scale == 0.9
    fw.configure(load("J1", {**NO_CAL, **ON, "friction_scale": 1.05}))
    assert fw.friction_scale == 1.05


@pytest.mark.parametrize("over,field", [({"friction_scale": 1.5}, "friction_scale"),       # limit 0.4
                                        ({"gravity_scale": 1.5}, "gravity_scale"),         # J1's limit 0.3
                                        ({"friction_scale_limit": 0.95}, "friction_scale_limit"),
                                        ({"friction_adapt_rate_per_s": -1.0}, "friction_adapt_rate_per_s")])
def test_bad_settings_are_refused_with_the_field(over, field):
    with pytest.raises(ConfigError, match=field):
        load("J1", over)


# --- on the arm -----------------------------------------------------------------------------------

@pytest.mark.parametrize("scale,lo,hi", [(1.25, 1.12, 1.30), (0.8, 0.75, 0.90)])
def test_on_an_arm_with_other_friction_it_learns_the_level_and_takes_back_the_phase_error(tmp_path, scale, lo, hi):
    plant = _plant(tmp_path, scale)
    without, _ = experiments.run("phase", plant_file=plant)
    adapted, _ = experiments.run("phase", plant_file=plant, friction_adaptation=True)
    fa = adapted["adaptation"]
    lam = fa["after_warm_up"]["friction_scale"]
    assert lo < lam["J1"] < hi                                       # J1's gear friction (not the motor's) scaled
    assert all(abs(lam[j] - 1.0) < 0.06 for j in lam if j != "J1")   # the others are the tuned arm's
    e0 = without["joints"]["J1"]["max_dynamic_error_deg"]
    e1 = adapted["joints"]["J1"]["max_dynamic_error_deg"]
    assert e0 > 1.5                                                  # the mismatch costs something to win back
    assert e1 < 0.3 * e0 and e1 < 0.6
    assert fa["warm_up_sim_s"] > 30 and set(fa["at_end"]["friction_scale"]) == set(lam)
    assert set(fa["after_warm_up"]["gravity_scale"].values()) == {1.0}          # not asked for: not moved


def test_on_the_arm_the_gains_were_tuned_on_it_learns_about_nothing(tmp_path):
    adapted, _ = experiments.run("phase", friction_adaptation=True, gravity_adaptation=True)
    plain, _ = experiments.run("phase")
    for scales in adapted["adaptation"]["after_warm_up"].values():
        assert all(abs(v - 1.0) < 0.06 for v in scales.values())
    assert adapted["joints"]["J1"]["max_dynamic_error_deg"] == pytest.approx(
        plain["joints"]["J1"]["max_dynamic_error_deg"], abs=0.05)
    assert "adaptation" not in plain


def test_with_a_payload_the_gravity_scale_learns_it_and_the_friction_scale_stays(tmp_path):
    """0.4 kg on link 7 (section 3.2's gripper adjustment, not made): J6's gravity torque about 1.6x
    the URDF's, J4's 1.15x; the committed gains know neither."""
    path = tmp_path / "payload.yaml"
    path.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": {"joints": {"J7": {
        "link_mass_offset_kg": 0.4}}}}}}))
    plain, _ = experiments.run("efficiency", plant_file=str(path), joints=("J4", "J6"))
    both, _ = experiments.run("efficiency", plant_file=str(path), joints=("J4", "J6"), friction_adaptation=True,
                              gravity_adaptation=True)
    learned = both["adaptation"]["after_warm_up"]
    assert 1.35 < learned["gravity_scale"]["J6"] < 1.8 and 1.08 < learned["gravity_scale"]["J4"] < 1.25
    assert all(abs(learned["friction_scale"][j] - 1.0) < 0.05 for j in ("J4", "J6"))   # the friction is the tuned arm's
    for j in ("J4", "J6"):
        assert plain["joints"][j]["E_percent"]["III"] > 20.0
        assert both["joints"][j]["E_percent"]["III"] < 0.5 * plain["joints"][j]["E_percent"]["III"]


def test_the_gravity_scale_moves_only_where_gravity_is_large_enough():
    fw = _firmware(joint="J2", gravity_adapt_rate_per_s=1.0)
    res = fw.cfg.resolution_rad
    q = 0.0
    for G_k, adapts in ((5, False), (-60, True)):
        fw.set_dynamics(0, G_k)
        n0 = fw.gravity_adapt_ticks
        for _ in range(300):
            q += 0.5e-3
            fw.set_dynamics(0, G_k)
            fw.tick(code_of_count(round(q / res)), 0.3, q, 0.5, 0.0)
        assert (fw.gravity_adapt_ticks - n0 > 250) == adapts and (fw.gravity_adapt_ticks == n0) == (not adapts)
    assert fw.friction_adapt_ticks == 0 and fw.friction_scale == 1.0


@pytest.mark.parametrize("compensator", ["sdfc-paper", "none", "model"])
def test_only_the_projects_sdfc_has_it(compensator):
    with pytest.raises(ConfigError, match="friction-adaptation"):
        experiments.run("phase", compensator=compensator, friction_adaptation=True)
    with pytest.raises(ConfigError, match="gravity-adaptation"):
        experiments.run("phase", compensator=compensator, gravity_adaptation=True)


def test_the_warm_up_moves_every_joint_both_ways_within_its_range():
    s = experiments.Session(firmware_overrides=experiments.adaptation_overrides())
    seconds = experiments.service_warm_up(s)
    moves = [e for e in s.log.events if e["kind"] == "move"]
    assert len(moves) == 3 * 7 and seconds == pytest.approx(s.tick * 1e-3)
    for fw in s.firmwares:
        assert fw.friction_adapt_ticks > 1000       # > 1 s of steady motion each
    from sdfc import description
    ranges = description.load_work_ranges()
    for e in moves:
        j = ["J1", "J2", "J3", "J4", "J5", "J6", "J7"].index(e["joint"])
        lo, hi = ranges[e["joint"]]
        assert lo + math.radians(4.9) <= e["target_rad"][j] <= hi - math.radians(4.9)


@pytest.mark.parametrize("layout", ["bus", "per-joint"])
def test_bringup_switches_it_on_for_every_driver_and_refuses_it_elsewhere(layout):
    import argparse

    from sdfc import bringup, compensators, description
    from sdfc.errors import BringupError

    p = argparse.ArgumentParser()
    bringup.add_arguments(p)
    opts = bringup.options_from_args(p.parse_args(["--friction-adaptation", "--gravity-adaptation",
                                                   "--driver-layout", layout]))
    seen = set()
    for spec in bringup.graph_specs(opts):
        if not spec.name.startswith("driver_"):
            continue
        args = dict(a.split(":=", 1) for a in spec.argv if ":=" in a)
        joints = args["joints"].strip("[]").split(",") if "joints" in args else [args["joint"]]
        for j in joints:
            assert float(args[f"{j}.friction_adapt_rate_per_s"]) == compensators.FRICTION_ADAPT_RATE_PER_S
            assert float(args[f"{j}.gravity_adapt_rate_per_s"]) == compensators.GRAVITY_ADAPT_RATE_PER_S
            seen.add(j)
    assert seen == set(description.JOINTS)
    assert "friction_adapt_rate_per_s" not in bringup.options_from_args(p.parse_args([])).firmware
    with pytest.raises(BringupError, match="friction-adaptation"):
        bringup.options_from_args(p.parse_args(["--friction-adaptation", "--compensator", "sdfc-paper"]))
