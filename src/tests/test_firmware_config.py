"""FirmwareConfig loading and validation (sdfc.firmware.config)."""
import dataclasses
import math

import pytest
import yaml

from sdfc import description
from sdfc.errors import ConfigError, DescriptionError
from sdfc.firmware import config


@pytest.mark.parametrize("joint", description.JOINTS)
def test_every_joint_loads_with_table2_and_table6(joint):
    cfg = config.load(joint)
    m = description.load_motors()[joint]
    g = description.gains_from_table6()[joint]
    assert cfg.k_t_nm_per_a == m.k_t and cfg.gear_ratio == m.gear_ratio
    assert cfg.rated_current_a == m.rated_current_a and cfg.pole_pairs == m.pole_pairs
    assert cfg.resolution_rad == pytest.approx(m.resolution_rad)
    assert (cfg.k_a0, cfg.k_a, cfg.k_v0, cfg.k_v, cfg.k_g) == (g.k_a0, g.k_a, g.k_v0, g.k_v, g.k_g)


def test_schema_and_dataclass_list_the_same_fields():
    names = {f.name for f in dataclasses.fields(config.FirmwareConfig)} - {"joint"}
    assert names == {s.name for s in config.SCHEMA}


def test_overrides_apply_and_are_validated():
    cfg = config.load("J2", {"position_gain_per_s": 3.0, "sdfc_enabled": False})
    assert cfg.position_gain_per_s == 3.0 and cfg.sdfc_enabled is False
    with pytest.raises(ConfigError, match=r"J2\.position_gain_per_s = -1.*out of range \[0, 200\] 1/s"):
        config.load("J2", {"position_gain_per_s": -1.0})
    with pytest.raises(ConfigError, match=r"velocity_lpf_k_t_hz_per_rad_s.*out of range"):
        config.load("J1", {"velocity_lpf_k_t_hz_per_rad_s": 5000.0})
    with pytest.raises(ConfigError, match="unknown firmware config field.*gain"):
        config.load("J1", {"gain": 1.0})
    with pytest.raises(ConfigError, match="current_sign_method must be one of voltage|model"):
        config.load("J1", {"current_sign_method": "guess"})
    with pytest.raises(ConfigError, match="sdfc_enabled must be true or false"):
        config.load("J1", {"sdfc_enabled": 1})
    with pytest.raises(ConfigError, match="watchdog_ticks must be an integer"):
        config.load("J1", {"watchdog_ticks": 2.5})
    with pytest.raises(ConfigError, match="unknown joint 'J8'"):
        config.load("J8")


def test_cross_field_rules():
    with pytest.raises(ConfigError, match="velocity_lpf_min_hz = 30 must be <= velocity_lpf_max_hz = 25"):
        config.load("J1", {"velocity_lpf_min_hz": 30.0})
    with pytest.raises(ConfigError, match="final_approach_ramp_max_a = 3.5 must be <= rated_current_a = 3.26"):
        config.load("J5", {"final_approach_ramp_max_a": 3.5})
    cfg = config.load("J1")
    with pytest.raises(ConfigError, match="Nyquist"):
        cfg.with_changes(dt_s=0.005)
    assert cfg.with_changes(k_v=1.0).k_v == 1.0


def test_tuned_si_gains_file(tmp_path):
    gains = {j: {"k_g": -0.01, "k_v": 1.5, "k_v0": 0.2, "k_a": 0.001, "k_a0": 0.05} for j in description.JOINTS}
    p = tmp_path / "sdfc_gains.yaml"
    p.write_text(yaml.safe_dump({"gains": gains}))
    cfg = config.load("J4", gains_path=p)
    assert (cfg.k_g, cfg.k_v, cfg.k_v0, cfg.k_a, cfg.k_a0) == (-0.01, 1.5, 0.2, 0.001, 0.05)


def test_driver_yaml_with_an_unknown_or_table2_key_is_rejected(tmp_path):
    data = yaml.safe_load(config.DEFAULT_DRIVER_PATH.read_text())
    data["/**"]["ros__parameters"]["J3"]["gear_ratio"] = 100
    p = tmp_path / "driver.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match=r"J3\.gear_ratio"):
        config.load("J3", driver_path=p)


def test_missing_field_is_named(tmp_path):
    data = yaml.safe_load(config.DEFAULT_DRIVER_PATH.read_text())
    del data["/**"]["ros__parameters"]["J6"]["motor_resistance_ohm"]
    p = tmp_path / "driver.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="J6: no value for motor_resistance_ohm"):
        config.load("J6", driver_path=p)


def test_every_schema_entry_has_a_unit_or_is_a_switch_and_a_description():
    for s in config.SCHEMA:
        assert s.description
        if s.kind in ("float", "int"):
            assert s.unit and s.lo is not None and s.hi is not None and s.lo < s.hi
            assert math.isfinite(s.lo) and math.isfinite(s.hi)
