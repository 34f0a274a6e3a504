"""The paper's system as a compensator profile, ``sdfc-paper`` (sdfc.compensators).

The profile switches exactly the firmware fields PAPER_PROFILE lists (every other field of
driver.yaml's defaults is decided in PAPER_KEEPS), its built firmware runs eq. (12) exactly
(k_s = a_f = 0), a Session of it uses the paper gains file, and the ROS graph's drivers get the
same fields as per-joint parameters, and its Hall decoding counts the edges the FPGA would have
counted. Fast: one closed-loop move (J6, ~1 s), the rest without.
"""
import argparse
import pathlib
import dataclasses

import pytest

from sdfc import bringup, compensators, description, experiments, tuning
from sdfc.errors import ConfigError
from sdfc.firmware import config
from sdfc.firmware.compensator import sdfc_current_a


def test_every_driver_yaml_default_is_decided_once():
    defaults = set(config.read_driver_yaml()["defaults"])
    switched = set(compensators.PAPER_PROFILE)
    kept = set(compensators.PAPER_KEEPS)
    assert not switched & kept
    gains = {"k_s", "a_f", "gear_stiffness_nm_per_rad", "posture_q_min_rad", "posture_q_max_rad"}   # from the gains file
    assert defaults == (switched | kept) - gains
    assert gains <= switched
    for name, value in compensators.PAPER_PROFILE.items():    # every value is valid for its field
        config.check_field("J1", name, value)


@pytest.mark.parametrize("joint", description.JOINTS)
def test_the_profile_switches_exactly_the_fields_it_lists(joint):
    gains = compensators.gains_file("sdfc")       # the same gains file on both sides
    project = config.load(joint, compensators.firmware_overrides("sdfc"), gains_path=gains)
    paper = config.load(joint, compensators.firmware_overrides("sdfc-paper"), gains_path=gains)
    for f in dataclasses.fields(config.FirmwareConfig):
        want = compensators.PAPER_PROFILE.get(f.name, getattr(project, f.name))
        assert getattr(paper, f.name) == want, f.name
    assert paper.k_s == 0.0 and paper.a_f == 0.0 and paper.sdfc_enabled


def test_the_built_firmware_is_eq_12_exactly():
    s = experiments.Session(compensator="sdfc-paper", record_every=1000)
    for fw in s.firmwares:
        c = fw.cfg
        assert c.k_s == 0.0 and c.a_f == 0.0
        for qd, qdd, M, G in ((0.3, 1.0, 40, -70), (-0.5, -2.0, 100, 20), (0.0, 0.5, 10, 100)):
            sgn = (qd > 0) - (qd < 0)
            eq12 = (c.k_a0 + c.k_a * M) * qdd + c.k_v0 * sgn + c.k_v * qd + c.k_g * G
            assert sdfc_current_a(c.k_a0, c.k_a, c.k_v0, c.k_v, c.k_g, M, G, qd, qdd, c.k_s, c.v_s,
                                  0.0, c.a_f) == pytest.approx(eq12, abs=1e-15)


def test_a_paper_session_uses_the_paper_gains_file():
    paper = compensators.gains_file("sdfc-paper")
    assert paper.name == "sdfc_gains_paper.yaml" and paper.is_file()    # written by sdfc tune
    s = experiments.Session(compensator="sdfc-paper", record_every=1000)
    assert s.gains_path == paper
    assert s.log.meta["gains"] == description.display_path(paper)
    g = description.load_sdfc_gains(paper)
    for j, fw in zip(description.JOINTS, s.firmwares):
        assert (fw.cfg.k_g, fw.cfg.k_v, fw.cfg.k_v0, fw.cfg.k_a, fw.cfg.k_a0) == \
            (g[j].k_g, g[j].k_v, g[j].k_v0, g[j].k_a, g[j].k_a0)
        assert g[j].k_s == 0.0 and g[j].a_f == 0.0
    assert experiments.Session(compensator="sdfc", record_every=1000).gains_path == compensators.gains_file("sdfc")


def test_unknown_compensator_is_one_clear_error():
    with pytest.raises(ConfigError, match=r"^compensator: must be one of sdfc, none, model, sdfc-paper, got 'mpc'$"):
        experiments.Session(compensator="mpc")
    with pytest.raises(ConfigError, match="tuning profile: must be one of sdfc, paper, got 'mpc'"):
        tuning.main_tune(profile="mpc")


def _args(spec):
    a = spec.argv
    return dict(a[i + 1].split(":=", 1) for i in range(len(a) - 1) if a[i] == "-p")


@pytest.mark.parametrize("layout", ["bus", "per-joint"])
def test_bringup_gives_every_driver_the_paper_fields_and_gains(layout):
    p = argparse.ArgumentParser()
    bringup.add_arguments(p)
    opts = bringup.options_from_args(p.parse_args(["--compensator", "sdfc-paper", "--driver-layout", layout]))
    assert opts.gains_path == str(compensators.gains_file("sdfc-paper")) and opts.sdfc_enabled
    drivers = [s for s in bringup.graph_specs(opts) if s.name.startswith("driver_")]
    assert len(drivers) == (1 if layout == "bus" else 7)
    seen = set()
    for spec in drivers:
        d = _args(spec)
        assert d["sdfc_gains_file"] == opts.gains_path
        joints = d["joints"].strip("[]").split(",") if "joints" in d else [d["joint"]]
        for j in joints:
            seen.add(j)
            for name, value in compensators.PAPER_PROFILE.items():
                text = ("true" if value else "false") if isinstance(value, bool) else str(value)
                assert d[f"{j}.{name}"] == text, (j, name)
            assert f"{j}.sdfc_enabled" not in d
        assert not any(k.split(".", 1)[-1] in compensators.PAPER_KEEPS for k in d)
    assert seen == set(description.JOINTS)
    plain = bringup.options_from_args(p.parse_args([]))
    assert plain.firmware == {} and plain.gains_path == bringup.default_gains("sdfc")


def test_tune_cli_picks_the_profile_and_its_file(monkeypatch):
    from sdfc import cli

    calls = []
    monkeypatch.setattr(tuning, "main_tune", lambda **kw: calls.append(kw))
    assert cli.main(["tune", "--compensator", "sdfc-paper", "--joints", "J2"]) == 0
    assert cli.main(["tune"]) == 0
    assert [c["profile"] for c in calls] == ["paper", "sdfc"] and calls[0]["joints"] == ["J2"]
    assert tuning.PROFILES == {"sdfc": "sdfc", "paper": "sdfc-paper"}
    with pytest.raises(SystemExit):
        cli.main(["tune", "--compensator", "none"])


def test_readme_table_lists_the_profile_as_the_code_has_it():
    import pathlib
    import re

    readme = (pathlib.Path(__file__).resolve().parents[2] / "README.md").read_text()
    m = re.search(r"<!-- paper-profile:begin -->(.*?)<!-- paper-profile:end -->", readme, re.S)
    assert m, "README lost its paper-profile markers"
    table, kept_text = m.group(1).split("Kept", 1)
    found = re.findall(r"^\| `(\w+)`(?: \(gains\))? \| ([^|]+) \| `([^`]+)` \|", table, re.M)
    rows = {name: (project.strip(), paper) for name, project, paper in found}
    assert set(rows) == set(compensators.PAPER_PROFILE)
    defaults = config.read_driver_yaml()["defaults"]

    def text(value):
        return ("true" if value else "false") if isinstance(value, bool) else str(value)
    # gains-file columns are "tuned", but the gear stiffness, which the tuning cannot identify: it
    # writes the datasheet's (gears.yaml) with --deflection-compensation
    gains_source = {"gear_stiffness_nm_per_rad": "datasheet (`--deflection-compensation`)"}
    for name, value in compensators.PAPER_PROFILE.items():
        assert rows[name][1] == text(value), name
        assert rows[name][0] == (f"`{text(defaults[name])}`" if name in defaults
                                 else gains_source.get(name, "tuned")), name
    assert set(re.findall(r"`(\w+)`", kept_text)) == set(compensators.PAPER_KEEPS)


@pytest.mark.slow
def test_the_paper_profile_counts_the_hall_edges_the_fpga_would_have_seen():
    """J6 (ratio 120) at 60 deg/s makes about one Hall edge per 1 ms sample, so a small overshoot puts
    two edges in one sample. The paper's FPGA counts edges at its own clock and never misses one;
    the paper profile takes a plausible +-2 jump as two edges. Refusing them (the old profile) latches
    a Hall fault on the same move: the check that the scenario exercises it (experiment 3's J6 move
    on twin_v2 with the committed paper gains, in-process; ~1 s)."""
    from sdfc.firmware.status import Fault
    from sdfc.plant.params import load_plant

    assert "hall_accept_double_step" not in compensators.PAPER_PROFILE   # the project's decoding: true
    plant = load_plant(pathlib.Path(__file__).resolve().parents[2] / "sdfc_sim/config/plants/twin_v2.yaml")
    results = {}
    for accept in (True, False):
        s = experiments.Session(compensator="sdfc-paper", plant_params=plant,
                                firmware_overrides={"J6": {"hall_accept_double_step": accept}})
        assert s.gains_path.name == "sdfc_gains_paper.yaml"
        experiments.run_efficiency(s, ["J6"])
        fw = s.firmwares[5]
        results[accept] = (fw.counters(), fw.fault)
    counted, fault = results[True]
    assert counted["hall_double_steps"] > 0 and counted["hall_jumps"] == 0 and fault == Fault.NONE, results
    refused, fault = results[False]
    assert refused["hall_jumps"] > 0 and fault == Fault.HALL, results
