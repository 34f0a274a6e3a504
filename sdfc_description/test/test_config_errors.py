"""Bad description YAML: every loader raises DescriptionError naming the file and the field."""
import pathlib
import shutil

import pytest

from sdfc import description
from sdfc.errors import DescriptionError

PKG = pathlib.Path(__file__).resolve().parents[1]
CONFIG = PKG / "config"

LOADERS = {
    "motors.yaml": description.load_motors,
    "normalisers.yaml": description.load_normalisers,
    "work_ranges.yaml": description.load_work_ranges,
    "postures.yaml": description.load_postures,
    "sdfc_gains_table6.yaml": description.load_table6,
    "arm_table3.yaml": description.load_arm_table3,
}


def _edited(tmp_path, name, old, new):
    text = (CONFIG / name).read_text()
    assert old in text, old
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def _raises(loader, path, field, reason):
    with pytest.raises(DescriptionError) as exc:
        loader(path)
    err = exc.value
    assert err.file == str(path)
    assert err.field == field
    assert reason in err.reason
    assert str(path) in str(err) and (field is None or field in str(err))


@pytest.mark.parametrize("name", sorted(LOADERS))
def test_the_shipped_files_load(name):
    assert LOADERS[name](CONFIG / name)


@pytest.mark.parametrize("name", sorted(LOADERS))
def test_missing_file_names_the_file(tmp_path, name):
    _raises(LOADERS[name], tmp_path / name, None, "file not found")


@pytest.mark.parametrize("name", sorted(LOADERS))
def test_malformed_yaml_names_the_file(tmp_path, name):
    path = tmp_path / name
    path.write_text((CONFIG / name).read_text() + "\n  bad: [unclosed\n")
    _raises(LOADERS[name], path, None, "malformed YAML")


CASES = [
    # (file, old text, new text, field, reason)
    ("arm_table3.yaml", "mass_kg: 4.35", "mass_kg: heavy", "table3.J3.mass_kg", "finite number"),
    ("arm_table3.yaml", "mass_kg: 2.43", "mass_kg: -2.43", "table3.J4.mass_kg", ">= 0"),
    ("arm_table3.yaml", 'axis: "-Y"}', 'axis: "-W"}', "table3.J2.axis", "must be one of"),
    ("arm_table3.yaml", "cm_mm: 70.5,", "", "table3.J6.cm_mm", "missing"),
    ("arm_table3.yaml", "{outer_diameter_mm: 70.0, wall_mm: 3.0}", "{outer_diameter_mm: 70.0, wall_mm: 40.0}",
     "inertia_model.links.link3.tube.wall_mm", "less than half"),
    ("arm_table3.yaml", "rest: {diameter_mm: 64.0, length_mm: 120.0}", "rest: null",
     "inertia_model.links.link3.rest", "required"),
    ("arm_table3.yaml", "modules: [J5]", "modules: [J9]", "inertia_model.links.link4.modules", "joint names"),
    ("work_ranges.yaml", "J3: {min: -90.0, max: 90.0}", "J3: {min: 90.0, max: -90.0}", "work_ranges_deg.J3",
     "must be < max"),
    ("postures.yaml", "P3: [0, -90, 0, 0, 0, 0, 0]", "P3: [0, -90, 0]", "postures_deg.P3", "must list 7"),
    ("normalisers.yaml", "P_G: 108.99}", "P_G: .nan}", "normalisers.J3.P_G", "finite number"),
    ("motors.yaml", "hall_edges_per_rev: 24", "hall_edges_per_rev: 20", "motor_types.type1.hall_edges_per_rev",
     "6 * pole_pairs"),
    ("sdfc_gains_table6.yaml", "J5: {k_g: -120,", "J5: {", "gains.J5.k_g", "missing"),
]


@pytest.mark.parametrize("name,old,new,field,reason", CASES, ids=[f"{c[0]}:{c[3]}" for c in CASES])
def test_bad_field_names_file_and_field(tmp_path, name, old, new, field, reason):
    _raises(LOADERS[name], _edited(tmp_path, name, old, new), field, reason)


def test_motor_weights_loader_names_the_field(tmp_path):
    path = _edited(tmp_path, "motors.yaml", "weight_kg: 0.150", "weight_kg: 0")
    _raises(description.load_motor_weights, path, "motor_types.type2.weight_kg", "> 0")
    assert description.load_motor_weights()["J1"] == 1.05


def test_make_models_reports_a_bad_config_by_file_and_field(tmp_path):
    """The generator reads through the same loaders: a bad arm_table3.yaml stops it with the
    file and the field, not a traceback from deep inside."""
    import importlib.util
    import sys

    cfg = tmp_path / "config"
    shutil.copytree(CONFIG, cfg)
    text = (cfg / "arm_table3.yaml").read_text().replace("z_mm: 229.5", "z_mm: [229.5]")
    (cfg / "arm_table3.yaml").write_text(text)
    spec = importlib.util.spec_from_file_location(
        "make_models", PKG / "scripts" / "make_models.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_models"] = mod
    spec.loader.exec_module(mod)
    with pytest.raises(DescriptionError) as exc:
        mod.generate(tmp_path / "out", cfg)
    assert exc.value.file == str(cfg / "arm_table3.yaml") and exc.value.field == "table3.J4.z_mm"
