"""The family of arms (sdfc.plant.family, issue 14): reproducible by seed, every member a valid
plant file, the documented spreads, one field's draws independent of another's, `sdfc arm draw`."""
from __future__ import annotations

import dataclasses
import hashlib
import pathlib

import numpy as np
import pytest
import yaml

from sdfc import cli
from sdfc.description import JOINTS
from sdfc.errors import ConfigError
from sdfc.plant import family
from sdfc.plant.arm import ArmPlant
from sdfc.plant.params import PlantParams, read_overrides

N_SPREAD = 200


@pytest.fixture(scope="module")
def twin():
    return family.load_base()[0]


@pytest.fixture(scope="module")
def members():
    """Members 0..N_SPREAD-1 of the default family (plant mappings)."""
    return [family.draw(s)[0] for s in range(N_SPREAD)]


def joint_values(members, joint, field):
    return np.array([m["joints"][joint][field] for m in members])


def test_the_same_seed_gives_the_same_file_bit_for_bit(tmp_path, monkeypatch):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    family.write(a, 7)
    monkeypatch.chdir(tmp_path)   # from another working directory too
    family.write(b, 7)
    assert a.read_bytes() == b.read_bytes()
    head = a.read_text().splitlines()[:5]
    sha = hashlib.sha256(family.DEFAULT_BASE.read_bytes()).hexdigest()
    assert f"family v{family.FAMILY_VERSION}, member seed 7" in head[0] and sha in head[1]
    # the written floats round-trip: the file is the drawn mapping exactly
    assert read_overrides(a) == family.draw(7)[0]


def test_different_seeds_give_different_values(members):
    nominal = PlantParams.load()
    flat = [nominal.with_overrides(m).to_flat() for m in members[:3]]
    for key in ("plant.joints.J1.gear_coulomb_nm", "plant.joints.J7.link_mass_offset_kg",
                "plant.joints.J3.torque_constant_ratio", "plant.joints.J5.hall_phase_offset"):
        assert len({f[key] for f in flat}) == 3, key


def test_every_member_of_40_seeds_loads_as_a_plant_file(tmp_path):
    for seed in range(40):
        path = family.write(tmp_path / f"m{seed}.yaml", seed)
        p = PlantParams.load(overrides=path)
        assert p.link_mass_tolerance == 0.0 and p.joints[0].dynamic_friction.dynamic_friction   # twin_v0 kept
        if seed < 3:   # the model-side checks too (a link's mass must stay > 0): the arm builds
            ArmPlant(p, kernel="python")


def test_payload_is_uniform_on_0_to_0p5_kg_on_link_7(members, twin):
    masses = family.link_masses_kg(twin)
    offset = joint_values(members, "J7", "link_mass_offset_kg")
    payload = np.array([family.payload_kg(s) for s in range(N_SPREAD)])
    assert np.all((payload >= 0.0) & (payload <= family.PAYLOAD_MAX_KG))
    assert abs(payload.mean() - family.PAYLOAD_MAX_KG / 2) < 0.05   # sigma of the mean 0.010 kg
    assert payload.max() > 0.45 and payload.min() < 0.05
    # the J7 offset is the payload plus the link's own +-10 %
    rest = offset - payload
    assert np.all(np.abs(rest) <= family.LINK_MASS * masses["J7"] + 1e-12)


def test_motor_constants_within_datasheet_tolerance(members):
    for j in ("J1", "J6"):
        kt = joint_values(members, j, "torque_constant_ratio")
        r = joint_values(members, j, "resistance_ratio")
        assert np.all(np.abs(kt - 1.0) <= family.TORQUE_CONSTANT) and np.all(np.abs(r - 1.0) <= family.RESISTANCE)
        # uniform over the band: its ends are reached, its mean is the datasheet value
        assert np.abs(kt - 1.0).max() > 0.9 * family.TORQUE_CONSTANT
        assert abs(kt.mean() - 1.0) < 0.01 and abs(r.mean() - 1.0) < 0.02
        assert abs(kt.std() - family.TORQUE_CONSTANT / np.sqrt(3)) < 0.005


def test_current_sensor_offset_and_gain_within_their_bands(members, twin):
    for n, j in ((0, "J1"), (4, "J5")):
        cs = twin.joints[n].current_sensor
        g = joint_values(members, j, "current_gain_ratio")
        off = joint_values(members, j, "current_offset_a")
        assert np.all(np.abs(g - cs.current_gain_ratio) <= family.CURRENT_GAIN * cs.current_gain_ratio)
        assert np.abs(g - 1.0).max() > 0.9 * family.CURRENT_GAIN and abs(g.mean() - 1.0) < 0.005
        assert np.all(np.abs(off - cs.current_offset_a) <= family.CURRENT_OFFSET_A + 1e-15)
    assert len({m["joints"]["J1"]["current_gain_ratio"] for m in members}) == len(members)


def test_friction_level_and_link_masses_match_the_documented_spread(members, twin):
    jp = twin.joints[2]   # J3
    coulomb = joint_values(members, "J3", "gear_coulomb_nm") / jp.friction.gear_coulomb_nm
    breakaway = joint_values(members, "J3", "gear_breakaway_nm") / jp.friction.gear_breakaway_nm
    assert np.all(np.abs(coulomb - 1.0) <= family.FRICTION_LEVEL + 1e-12)
    assert np.abs(coulomb - 1.0).max() > 0.9 * family.FRICTION_LEVEL
    assert np.allclose(coulomb, breakaway)    # one level per joint: breakaway stays >= Coulomb
    load = joint_values(members, "J3", "load_friction_coeff") / jp.harmonic_drive.load_friction_coeff
    assert np.all(np.abs(load - 1.0) <= family.LOAD_FRICTION + 1e-12)
    assert not np.allclose(load, coulomb)     # an independent draw
    mass = joint_values(members, "J2", "link_mass_offset_kg") / family.link_masses_kg(twin)["J2"]
    assert np.all(np.abs(mass) <= family.LINK_MASS + 1e-12) and np.abs(mass).max() > 0.9 * family.LINK_MASS
    com = joint_values(members, "J4", "link_com_offset_z_m")
    assert np.all(np.abs(com) <= family.LINK_COM_M) and abs(com.mean()) < 0.001
    warm = joint_values(members, "J1", "initial_temperature_rise_k")
    assert np.all((warm >= 0) & (warm <= family.WARM_UP_MAX_K))
    assert np.array_equal(warm, joint_values(members, "J6", "initial_temperature_rise_k"))   # one per arm
    phase = joint_values(members, "J5", "hall_phase_offset")
    assert np.all((phase >= 0) & (phase < 1)) and 0.4 < phase.mean() < 0.6


def test_gear_stiffness_drawn_per_joint_within_its_band_shape_kept(members, twin):
    jp = twin.joints[1]   # J2: a compliant gear in the twin
    ratios = [joint_values(members, "J2", k) / getattr(jp.compliance, k)
              for k in ("gear_stiffness_k1_nm_per_rad", "gear_stiffness_k2_nm_per_rad", "gear_stiffness_k3_nm_per_rad")]
    assert np.allclose(ratios[0], ratios[1]) and np.allclose(ratios[0], ratios[2])   # one factor: the curve's shape
    assert np.all(np.abs(ratios[0] - 1.0) <= family.GEAR_STIFFNESS + 1e-12)
    assert np.abs(ratios[0] - 1.0).max() > 0.9 * family.GEAR_STIFFNESS and abs(ratios[0].mean() - 1.0) < 0.03
    other = joint_values(members, "J3", "gear_stiffness_k1_nm_per_rad") / twin.joints[2].compliance.gear_stiffness_k1_nm_per_rad
    assert not np.allclose(ratios[0], other)   # per joint
    # the torques at the segment ends are the catalogue's: not drawn
    assert all(m["joints"]["J2"].get("gear_stiffness_t1_nm", jp.compliance.gear_stiffness_t1_nm)
               == jp.compliance.gear_stiffness_t1_nm for m in members[:20])


def test_a_draw_added_in_a_later_version_leaves_the_earlier_draws_values(twin):
    # the generators are keyed by SEED_VERSION, not FAMILY_VERSION: v3 added the gear stiffness draw,
    # and without it a member is what v2 drew (the current-sensor gain of seed 5 on J1, from its key)
    assert family.SEED_VERSION == 2 and family.FAMILY_VERSION >= 3
    no_stiffness = family.Spreads(gear_stiffness=0.0)
    a, b = family.draw(5)[0], family.draw(5, spreads=no_stiffness)[0]
    for j in JOINTS:
        diff = {k for k in a["joints"][j] if a["joints"][j][k] != b["joints"][j].get(k)}
        assert diff <= {"gear_stiffness_k1_nm_per_rad", "gear_stiffness_k2_nm_per_rad", "gear_stiffness_k3_nm_per_rad"}
    key = int.from_bytes(hashlib.sha256(b"current_gain.J1").digest()[:8], "big")
    u = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(family.SPAWN_KEY, 2, key))).uniform(-1.0, 1.0)
    cs = twin.joints[0].current_sensor
    assert a["joints"]["J1"]["current_gain_ratio"] == cs.current_gain_ratio * (1.0 + family.CURRENT_GAIN * u)


def test_changing_one_spread_leaves_the_other_fields_draws_unchanged(twin):
    wide = family.Spreads(payload_max_kg=1.0, friction_level=0.3)
    nominal = PlantParams.load()
    level = {f"plant.joints.{j}.{f}" for j in JOINTS for f in family._FRICTION_LEVEL_FIELDS}
    for seed in (0, 11):
        fa, fb = (nominal.with_overrides(family.draw(seed, spreads=s)[0]).to_flat() for s in (family.Spreads(), wide))
        changed = {k for k in fa if fa[k] != fb[k]}
        # the friction levels and J7's mass change (and only they), by the spreads' ratio
        assert changed <= level | {"plant.joints.J7.link_mass_offset_kg"}
        assert "plant.joints.J7.link_mass_offset_kg" in changed and changed & level
        for jp in twin.joints:
            key = f"plant.joints.{jp.name}.gear_coulomb_nm"
            ra, rb = (f[key] / jp.friction.gear_coulomb_nm - 1.0 for f in (fa, fb))
            assert rb == pytest.approx(ra * 0.3 / 0.2, rel=1e-9, abs=1e-12)
        assert family.payload_kg(seed, wide) == pytest.approx(2.0 * family.payload_kg(seed))


def test_a_band_beyond_a_field_range_is_clipped_and_named():
    member, clipped = family.draw(3, spreads=family.Spreads(hall_edge=20.0))
    edges = [member["joints"][j]["hall_edge_error"] for j in JOINTS]
    assert all(0.0 <= e <= 0.25 for e in edges)
    assert clipped and all(c.endswith(".hall_edge_error") for c in clipped)
    assert len(clipped) == sum(e in (0.0, 0.25) for e in edges)
    assert family.draw(3)[1] == []


def test_a_member_around_another_base(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": {
        "joints": {"J2": {"gear_coulomb_nm": 5.0, "gear_breakaway_nm": 6.0}}}}}}))
    member, _ = family.draw(2, base)
    ratio = member["joints"]["J2"]["gear_coulomb_nm"] / 5.0
    assert ratio == pytest.approx(member["joints"]["J2"]["gear_breakaway_nm"] / 6.0)
    assert abs(ratio - 1.0) <= family.FRICTION_LEVEL
    assert member["joints"]["J1"]["load_friction_coeff"] == 0.0   # sim.yaml's off effect stays off


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_draw_refuses_a_bad_seed(seed):
    with pytest.raises(ConfigError, match="seed: must be an integer >= 0"):
        family.draw(seed)


# -- sdfc arm draw ---------------------------------------------------------------------------------
def test_cli_draw_writes_a_member_that_equals_the_library_one(tmp_path, capsys):
    out = tmp_path / "arm.yaml"
    assert cli.main(["arm", "draw", "--seed", "4", "--out", str(out)]) == 0
    assert out.read_text() == family.member_text(4)
    assert "--plant" in capsys.readouterr().out


def _refused(argv, capsys):
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sdfc arm: error: ")
    return lines[0]


def test_cli_draw_refuses_an_existing_file(tmp_path, capsys):
    out = tmp_path / "arm.yaml"
    out.write_text("keep me\n")
    assert "exists" in _refused(["arm", "draw", "--seed", "1", "--out", str(out)], capsys)
    assert out.read_text() == "keep me\n"


def test_cli_draw_refuses_a_negative_seed(tmp_path, capsys):
    out = tmp_path / "arm.yaml"
    assert "--seed: must be a non-negative integer, got -3" in _refused(
        ["arm", "draw", "--seed", "-3", "--out", str(out)], capsys)
    assert not out.exists()


@pytest.mark.parametrize("plant,needle", [
    ({"joints": {"J1": {"gear_coulomb_nm": -1.0}}}, "plant.joints.J1.gear_coulomb_nm: must be >= 0.0"),
    ({"joints": {"J1": {"gear_colomb_nm": 1.0}}}, "plant.joints.J1.gear_colomb_nm: unknown field"),
])
def test_cli_draw_refuses_a_bad_base_with_the_validation_message(tmp_path, capsys, plant, needle):
    base, out = tmp_path / "base.yaml", tmp_path / "arm.yaml"
    base.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": plant}}}))
    line = _refused(["arm", "draw", "--seed", "1", "--base", str(base), "--out", str(out)], capsys)
    assert str(base) in line and needle in line
    assert not out.exists()


def test_cli_draw_refuses_a_missing_base(tmp_path, capsys):
    out = tmp_path / "arm.yaml"
    assert "plant file not found" in _refused(
        ["arm", "draw", "--seed", "1", "--base", str(tmp_path / "no.yaml"), "--out", str(out)], capsys)
    assert not out.exists()


def test_the_motor_unit_ratios_reach_the_plant_motor():
    p = PlantParams.load().with_overrides({"joints": {"J2": {"torque_constant_ratio": 1.05, "resistance_ratio": 0.9}}})
    plant, nominal = ArmPlant(p, kernel="python"), ArmPlant(PlantParams.load(), kernel="python")
    jp = p.joints[1]
    assert plant.motors[1].k_t == jp.spec.k_t * 1.05 and plant.motors[1].resistance_ohm == jp.motor.resistance_ohm * 0.9
    assert plant._step_consts[1][11] == pytest.approx(1.05 * nominal._step_consts[1][11], rel=1e-12)   # (M3)
    assert plant.motors[0].k_t == nominal.motors[0].k_t == p.joints[0].spec.k_t   # ratio 1: Table 2's float
    with pytest.raises(ConfigError, match=r"plant\.joints\.J2\.torque_constant_ratio: must be <= 1\.2"):
        PlantParams.load().with_overrides({"joints": {"J2": {"torque_constant_ratio": 1.3}}})
