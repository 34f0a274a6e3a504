"""Plant files (``--plant FILE``, sim_node ``plant_file``): sim.yaml's layout, merged over it,
validated like it, every error naming the file, the field and the range."""
from __future__ import annotations

import dataclasses
import hashlib
import pathlib

import pytest
import yaml

from sdfc.errors import ConfigError
from sdfc.plant.params import PlantParams, file_info, load_plant, read_overrides

TWIN = pathlib.Path(__file__).resolve().parents[2] / "sdfc_sim" / "config" / "plants" / "twin_v0.yaml"


@pytest.fixture(scope="module")
def base():
    return PlantParams.load()


def write_plant(tmp_path, plant, name="plant.yaml") -> pathlib.Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": plant}}}))
    return path


def _diff(a: PlantParams, b: PlantParams) -> dict:
    fa, fb = a.to_flat(), b.to_flat()
    assert fa.keys() == fb.keys()
    return {k: (fa[k], fb[k]) for k in fa if fa[k] != fb[k]}


def test_a_good_file_changes_exactly_the_named_values(base, tmp_path):
    path = write_plant(tmp_path, {"joints": {"J2": {"gear_coulomb_nm": 4.5, "gear_breakaway_nm": 6.0},
                                             "J1": {"load_friction_coeff": 0.05}},
                                  "motor_types": {"type1": {"cogging_torque_nm": 0.002}}})
    p = PlantParams.load(overrides=path)
    assert _diff(base, p) == {
        "plant.joints.J2.gear_coulomb_nm": (base.joints[1].friction.gear_coulomb_nm, 4.5),
        "plant.joints.J2.gear_breakaway_nm": (base.joints[1].friction.gear_breakaway_nm, 6.0),
        "plant.joints.J1.load_friction_coeff": (0.0, 0.05),
        "plant.motor_types.type1.cogging_torque_nm": (0.0, 0.002),
    }
    assert str(path) in p.source
    assert load_plant(path) == p


@pytest.mark.parametrize("text", ["", "sim_node:\n", "sim_node:\n  ros__parameters:\n    plant: {}\n"])
def test_an_empty_file_gives_sim_yamls_plant(base, tmp_path, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert read_overrides(path) == {}
    assert PlantParams.load(overrides=path) == base
    assert _diff(base, PlantParams.load(overrides=path)) == {}


def test_no_file_is_no_override(base):
    assert PlantParams.load(overrides=None) == base
    assert PlantParams.load(overrides="") == base
    assert load_plant(None) is None and load_plant("") is None


@pytest.mark.parametrize("plant,message", [
    ({"joints": {"J2": {"gear_colomb_nm": 4.0}}},
     r"plant\.joints\.J2\.gear_colomb_nm: unknown field \(did you mean gear_coulomb_nm\?\)"),
    ({"joints": {"J9": {"gear_coulomb_nm": 4.0}}}, r"plant\.joints\.J9: unknown field \(known: J1, J2"),
    ({"bus_voltage": 24.0}, r"plant\.bus_voltage: unknown field \(did you mean bus_voltage_v\?\)"),
    ({"joints": {"J2": {"gear_coulomb_nm": "high"}}},
     r"plant\.joints\.J2\.gear_coulomb_nm: must be a number, got 'high' \(range \[0\.0, 500\.0\] N\*m at the joint\)"),
    ({"joints": {"J2": {"gear_coulomb_nm": True}}}, r"plant\.joints\.J2\.gear_coulomb_nm: must be a number, got True"),
    ({"joints": {"J3": {"dynamic_friction": "yes"}}}, r"plant\.joints\.J3\.dynamic_friction: must be true/false"),
    ({"joints": {"J1": {"load_friction_coeff": 0.9}}},
     r"plant\.joints\.J1\.load_friction_coeff: must be <= 0\.5, got 0\.9 \(range \[0\.0, 0\.5\] N\*m/N\*m\)"),
    ({"joints": {"J2": {"gear_coulomb_nm": -1.0}}},
     r"plant\.joints\.J2\.gear_coulomb_nm: must be >= 0\.0, got -1\.0 \(range \[0\.0, 500\.0\]"),
    ({"joints": {"J6": {"hall_phase_offset": 1.0}}}, r"plant\.joints\.J6\.hall_phase_offset: must be < 1\.0, got 1\.0 "
                                                     r"\(range \[0\.0, 1\.0\) -\)"),
    ({"joints": {"J2": {"gear_coulomb_nm": 9.0}}},    # above J2's breakaway 5.5: the cross-field rule
     r"plant\.joints\.J2\.gear_breakaway_nm: 5\.5 must be >= gear_coulomb_nm 9\.0"),
    ({"joints": 3}, r"plant\.joints: must be a mapping of J1, J2"),
    ({"joints": {"J2": {"gear_coulomb_nm": {"value": 4.0}}}}, r"plant\.joints\.J2\.gear_coulomb_nm: must be a value"),
])
def test_each_kind_of_bad_file_names_the_file_the_field_and_the_reason(tmp_path, plant, message):
    path = write_plant(tmp_path, plant, "bad.yaml")
    with pytest.raises(ConfigError, match=message) as info:
        PlantParams.load(overrides=path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text,message", [
    ("sim_node:\n  ros__parameters:\n    seed: 3\n", r"sim_node\.ros__parameters\.seed: not a plant field"),
    ("plant:\n  bus_voltage_v: 24.0\n", r": plant: unknown key \(a plant file is in sim\.yaml's layout"),
    ("sim_node: [1, 2]\n", r"sim_node: must be a mapping"),
    ("sim_node: [\n", r"malformed YAML"),
])
def test_a_file_not_in_sim_yamls_layout_is_refused(tmp_path, text, message):
    path = tmp_path / "layout.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        PlantParams.load(overrides=path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_a_missing_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"nothere\.yaml: plant file not found"):
        PlantParams.load(overrides=tmp_path / "nothere.yaml")


def test_file_info_hashes_the_content(tmp_path):
    path = write_plant(tmp_path, {"joints": {"J1": {"load_friction_coeff": 0.05}}})
    info = file_info(path)
    assert info == {"path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    path.write_text(path.read_text() + "# a comment changes the hash, not the arm\n")
    assert file_info(path)["sha256"] != info["sha256"]
    assert file_info(None) is None and file_info("") is None


def test_with_overrides_keeps_the_model_path(base):
    moved = dataclasses.replace(base, model_path="/some/scene.xml")
    assert moved.with_overrides({}).model_path == "/some/scene.xml"



def test_the_twin_file_loads_and_switches_the_effects_on(base):
    twin = PlantParams.load(overrides=TWIN)
    changed = _diff(base, twin)
    for leaf in ("load_friction_coeff", "wave_generator_ripple", "friction_temperature_coeff_per_k",
                 "cogging_torque_nm", "hall_phase_offset", "cable_stiffness_nm_per_rad"):
        assert any(k.endswith("." + leaf) for k in changed), leaf
    assert twin.link_mass_tolerance > 0 and twin.link_com_tolerance_m > 0
    assert [j.cable.cable_stiffness_nm_per_rad > 0 for j in twin.joints] == [True, True] + [False] * 5
    assert all(j.dynamic_friction.dynamic_friction for j in twin.joints)
