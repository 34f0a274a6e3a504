"""The deflection compensation's datasheet stiffness (extension): ``gears.yaml`` is loaded and
validated, ``sdfc tune --deflection-compensation`` writes it into the gains as given (the tuning
cannot identify it: the wind-up is at the link, beyond the Hall sensors), the paper's profile
refuses it, and the sweep passes it to every tuning. What the firmware does with it:
test_firmware_joint.py (the setpoint moves by the wind-up)."""
from __future__ import annotations

import pathlib

import pytest
import yaml

from sdfc import cli, description, sweep, tuning
from sdfc.description import JOINTS
from sdfc.errors import ConfigError, DescriptionError


def test_the_datasheet_stiffness_is_one_number_per_joint_and_not_a_plant_constant():
    from sdfc.plant.params import PlantParams

    k = description.load_gear_stiffness()
    assert set(k) == set(JOINTS) and all(v > 0.0 for v in k.values())
    # the secant of the catalogue curve to T2 (gears.yaml's rule), not one of the twin's segment stiffnesses
    from sdfc.plant import family

    twin = PlantParams.load(overrides=str(family.DEFAULT_BASE))
    for jp in twin.joints:
        c = jp.compliance
        assert k[jp.name] not in (c.gear_stiffness_k1_nm_per_rad, c.gear_stiffness_k2_nm_per_rad,
                                  c.gear_stiffness_k3_nm_per_rad)
        t1, t2 = c.gear_stiffness_t1_nm, c.gear_stiffness_t2_nm
        secant = t2 / (t1 / c.gear_stiffness_k1_nm_per_rad + (t2 - t1) / c.gear_stiffness_k2_nm_per_rad)
        assert k[jp.name] == pytest.approx(secant, rel=0.005)


@pytest.mark.parametrize("body,needle", [
    ("gear_stiffness_nm_per_rad: {J1: 1.0}\n", "gear_stiffness_nm_per_rad.J2"),
    ("gear_stiffness_nm_per_rad: {J1: -5.0, J2: 1, J3: 1, J4: 1, J5: 1, J6: 1, J7: 1}\n", "must be > 0"),
    ("gear_stiffness_nm_per_rad: {J1: 20000000.0, J2: 1, J3: 1, J4: 1, J5: 1, J6: 1, J7: 1}\n", "within (0, 1e7]"),
    ("gear_stiffness_nm_per_rad: {J1: x, J2: 1, J3: 1, J4: 1, J5: 1, J6: 1, J7: 1}\n", "finite number"),
])
def test_a_bad_gears_file_is_refused_naming_the_field(tmp_path, body, needle):
    p = tmp_path / "gears.yaml"
    p.write_text(body)
    with pytest.raises(DescriptionError, match=needle.replace("(", r"\(").replace("]", r"\]")) as exc:
        description.load_gear_stiffness(p)
    assert str(p) in str(exc.value)


@pytest.fixture()
def fast_tune(monkeypatch):
    """tune_all replaced by the committed gains (the tuning itself is tested elsewhere): what
    main_tune adds and writes is what is tested here."""
    committed = description.load_sdfc_gains(description.config_path("sdfc_gains_tuned.yaml"))
    calls = []

    def fake(seed, joints, initial, **kw):
        calls.append(kw)
        return dict(committed), {j: {"round1": {"friction": {
            "v_pos_rad_s": [0.1], "i_pos_a": [0.5], "v_neg_rad_s": [0.1], "i_neg_a": [0.5],
            "fit_pos": [0.4, 1.0], "fit_neg": [0.4, 1.0]}}} for j in joints}
    monkeypatch.setattr(tuning, "tune_all", fake)
    return calls


def test_tune_writes_the_datasheet_stiffness_only_when_asked(tmp_path, fast_tune, capsys):
    k = description.load_gear_stiffness()
    argv = ["tune", "--joints", "J2", "J6", "--deflection-compensation", "--out", str(tmp_path / "k.yaml")]
    assert cli.main(argv) == 0
    doc = yaml.safe_load((tmp_path / "k.yaml").read_text())
    assert doc["gains"]["J2"]["gear_stiffness_nm_per_rad"] == k["J2"]
    assert doc["gains"]["J6"]["gear_stiffness_nm_per_rad"] == k["J6"]
    assert "--deflection-compensation" in doc["provenance"] and "gears.yaml" in doc["provenance"]
    back = description.load_sdfc_gains(tmp_path / "k.yaml")
    assert back["J2"].gear_stiffness_nm_per_rad == k["J2"]
    assert cli.main(["tune", "--joints", "J2", "--out", str(tmp_path / "off.yaml")]) == 0
    off = yaml.safe_load((tmp_path / "off.yaml").read_text())
    assert off["gains"]["J2"]["gear_stiffness_nm_per_rad"] == 0.0 and "deflection" not in off["provenance"]


def test_the_paper_profile_has_no_deflection_compensation(tmp_path, fast_tune, capsys):
    rc = cli.main(["tune", "--compensator", "sdfc-paper", "--deflection-compensation", "--out", str(tmp_path / "p.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "--deflection-compensation is a project extension" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.yaml").exists() and fast_tune == []


def test_a_bad_gears_file_stops_the_tuning_before_it_runs(tmp_path, fast_tune, monkeypatch):
    bad = tmp_path / "gears.yaml"
    bad.write_text("gear_stiffness_nm_per_rad: {J1: 1.0}\n")
    real = description.config_path
    monkeypatch.setattr(description, "config_path", lambda name: bad if name == "gears.yaml" else real(name))
    with pytest.raises(DescriptionError, match="gear_stiffness_nm_per_rad.J2"):
        tuning.main_tune(out_path=tmp_path / "g.yaml", joints=("J2",), deflection_compensation=True)
    assert fast_tune == [] and not (tmp_path / "g.yaml").exists()


def test_the_sweep_passes_it_to_the_tuning_and_into_its_identity(tmp_path, monkeypatch):
    calls = []

    def fake_tune(out_path, **kw):
        calls.append(kw)
        pathlib.Path(out_path).write_text(description.config_path("sdfc_gains_tuned.yaml").read_text())
    monkeypatch.setattr(tuning, "main_tune", fake_tune)
    spec = sweep.SweepSpec(arms=1, seed=1, experiments=("phase",), deflection_compensation=True)
    assert spec.identity()["deflection_compensation"] is True
    assert "deflection_compensation" not in sweep.SweepSpec(arms=1, seed=1, experiments=("phase",)).identity()
    sweep.tune_into(tmp_path / "g", "base.yaml", None, 0, ("J2",), False, spec.deflection_compensation)
    sweep.tune_into(tmp_path / "h", "base.yaml", None, 0, ("J2",))
    assert [c["deflection_compensation"] for c in calls] == [True, False]
    with pytest.raises(ConfigError, match="--deflection-compensation is a tuning option"):
        sweep.validate(sweep.SweepSpec(arms=1, seed=1, experiments=("phase",), deflection_compensation=True,
                                       gains=str(description.config_path("sdfc_gains_tuned.yaml"))))
