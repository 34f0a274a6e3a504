"""Commissioning of the Hall phase (``sdfc tune --hall-calibration``, sdfc.hall_calibration): the
arithmetic of one edge and of the mean, homing with a measured phase (Python and C alike), the
gains column, the procedure on an arm whose phase is known, what it changes at the link, and the
refusals."""
from __future__ import annotations

import math

import pytest
import yaml

from sdfc import cli, description, hall_calibration as hc, tuning
from sdfc.description import JOINTS
from sdfc.errors import DescriptionError
from sdfc.firmware import config
from sdfc.firmware.hall import CODE_OF_SECTOR, HallDecoder, sector_of_code
from sdfc.firmware.kernel import make_firmware

RES = 2.0 * math.pi / (24 * 80.0)   # J1-J4: one Hall count at the link [rad]


@pytest.mark.parametrize("phase", [-2.9, -0.5, 0.0, 0.37, 0.999, 2.5])
@pytest.mark.parametrize("n", [-13, 0, 4, 250])
def test_one_edge_gives_back_the_phase_that_placed_it(phase, n):
    edge = (n + phase + 0.5) * RES   # between the sector of count n and n + 1
    got = hc.phase_of_edge(edge, n % 6, RES)
    assert got == pytest.approx(phase, abs=1e-9)


def test_the_mean_wraps_with_the_code_pattern_and_reports_its_spread():
    mean, spread = hc.circular_mean([2.98, 2.99, -2.99, -2.98])   # around +-3 sectors: the same place
    assert abs(abs(mean) - 3.0) < 1e-6 and spread < 0.02
    mean, spread = hc.circular_mean([0.30, 0.32, 0.34])
    assert mean == pytest.approx(0.32, abs=1e-9) and spread == pytest.approx(0.0163, abs=0.001)


@pytest.mark.parametrize("phase", [0.05, 0.45, 0.93])
@pytest.mark.parametrize("q0_counts", [-3.4, 0.0, 0.49, 7.2])
def test_homing_with_a_measured_phase_puts_the_count_at_its_sectors_centre(phase, q0_counts):
    # the arm stands somewhere in a sector; the code is the one the sector at q0 has
    m = math.floor(q0_counts - phase + 0.5)          # the sector (count) that holds q0
    code = CODE_OF_SECTOR[m % 6]
    for guess in (q0_counts, q0_counts + 1.9, q0_counts - 1.9):   # the homing angle ~2 sectors wrong
        h = HallDecoder(RES, 0.001, False, 3, 100)
        h.home(guess * RES, code, phase_sectors=phase)
        assert h.count == m and sector_of_code(code) == m % 6
        assert h.count * RES + h.origin_rad == pytest.approx((m + phase) * RES, abs=1e-12)
        h.home(guess * RES, code, on_grid=True, phase_sectors=phase)   # a rejoin: the same origin
        assert h.origin_rad == pytest.approx(phase * RES, abs=1e-15)
    # without the measurement, the sector is taken to be at the homing angle (within half a count)
    h = HallDecoder(RES, 0.001, False, 3, 100)
    h.home(q0_counts * RES, code)
    assert h.count * RES + h.origin_rad == pytest.approx(q0_counts * RES, abs=1e-12)


@pytest.mark.parametrize("kernel", ["python", "compiled"])
def test_the_firmware_homes_with_the_gains_phase(kernel):
    cal = config.load("J1", overrides={"hall_phase_calibrated": True, "hall_phase_sectors": 0.45})
    off = config.load("J1", overrides={"hall_phase_calibrated": False, "hall_phase_sectors": 0.45})
    code = CODE_OF_SECTOR[0]
    a, b = make_firmware(cal, kernel=kernel), make_firmware(off, kernel=kernel)
    a.home(0.1 * RES, code)
    b.home(0.1 * RES, code)
    assert a.q_hall_rad == pytest.approx(0.45 * RES, abs=1e-15)   # count 0's sector centre
    assert b.q_hall_rad == pytest.approx(0.1 * RES, abs=1e-15)    # the homing angle


def test_python_and_c_home_alike_with_a_phase():
    cfg = config.load("J3", overrides={"hall_phase_calibrated": True, "hall_phase_sectors": -1.73})
    for q0 in (-0.7, 0.0, 0.0123, 1.2):
        for code in (1, 3, 2, 6, 4, 5):
            py, c = make_firmware(cfg, kernel="python"), make_firmware(cfg, kernel="compiled")
            py.home(q0, code)
            c.home(q0, code)
            assert py.q_hall_rad == c.q_hall_rad   # bit for bit: the same arithmetic


def test_the_gains_column_round_trips_and_a_bad_value_is_named(tmp_path):
    g = description.load_sdfc_gains(description.config_path("sdfc_gains_tuned.yaml"))
    assert all(v.hall_phase_sectors is None for v in g.values())   # the committed gains: not measured
    g["J2"] = tuning.replace(g["J2"], hall_phase_sectors=0.6125)
    p = tmp_path / "g.yaml"
    tuning.write_gains(p, g, provenance="test")
    doc = yaml.safe_load(p.read_text())
    assert doc["gains"]["J2"]["hall_phase_sectors"] == 0.6125 and "hall_phase_sectors" not in doc["gains"]["J1"]
    back = description.load_sdfc_gains(p)
    assert back["J2"].hall_phase_sectors == 0.6125 and back["J1"].hall_phase_sectors is None
    j2, j1 = config.load("J2", gains_path=p), config.load("J1", gains_path=p)
    assert j2.hall_phase_calibrated and j2.hall_phase_sectors == 0.6125 and not j1.hall_phase_calibrated
    doc["gains"]["J2"]["hall_phase_sectors"] = 4.0
    p.write_text(yaml.safe_dump(doc))
    with pytest.raises(DescriptionError, match=r"gains\.J2\.hall_phase_sectors.*\[-3, 3\]"):
        description.load_sdfc_gains(p)


def _arm_with_phases(tmp_path, phases: dict):
    """sim.yaml's arm with the Hall sectors of some joints at a phase to the joint zero."""
    from sdfc.plant.params import load_plant

    joints = {j: {"hall_phase_offset": v} for j, v in phases.items()}
    p = tmp_path / "plant.yaml"
    p.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": {"joints": joints}}}}))
    return load_plant(str(p))


def test_the_procedure_measures_a_known_phase(tmp_path):
    truth = {"J1": 0.93, "J2": 0.05, "J4": 0.5, "J6": 0.71}
    plant = _arm_with_phases(tmp_path, truth)
    gains = description.config_path("sdfc_gains_tuned.yaml")
    out = hc.calibrate(gains, plant=plant, seed=3, progress=lambda *_: None)
    for k, j in enumerate(JOINTS):
        res = config.load(j).resolution_rad
        err = hc.phase_error_deg(out[j]["hall_phase_sectors"], truth.get(j, 0.0), res)
        # within the fixture's zero error and a little more; not knowing it costs up to half a count
        assert abs(err) <= hc.REFERENCE_ZERO_DEG + 0.006, (j, err)
        assert out[j]["edges"] >= 20 and out[j]["spread_sectors"] < 0.2


def test_a_measured_phase_puts_the_firmwares_frame_on_the_sectors(tmp_path):
    """J1's sectors at 0.45 of a sector to the joint zero, the arm started at the zero: without the
    measurement the firmware takes the sector it stands in to be at 0 and its frame is 0.45 count
    (0.084 deg) off the sectors for good; with it, over a move of 30 counts, the true angle is
    always within the sector the firmware reports (half a count each side)."""
    from sdfc import experiments

    plant = _arm_with_phases(tmp_path, {"J1": 0.45})
    g = description.load_sdfc_gains(description.config_path("sdfc_gains_tuned.yaml"))
    offsets = {}
    for measured in (None, 0.45):
        g["J1"] = tuning.replace(g["J1"], hall_phase_sectors=measured)
        p = tmp_path / f"g{measured}.yaml"
        tuning.write_gains(p, g, provenance="test")
        s = experiments.Session(gains_path=p, plant_params=plant)
        s.run_for(0.3)
        target = list(s.traj.q_final)
        target[0] += 30 * RES
        s.move(target, 0.1, "J1")
        s.run_for(0.5)
        e = (s.log.truth_q(0) - s.log.driver(0, "q_hall_rad")) / RES   # true - reported [counts]
        offsets[measured] = (float(e.min()), float(e.max()))
    lo, hi = offsets[0.45]
    assert -0.55 <= lo and hi <= 0.55, offsets   # edge errors: 2 % of a sector
    lo, hi = offsets[None]
    assert hi > 0.85, offsets   # the frame 0.45 count behind the sectors: [-0.05, 0.95]


def test_the_paper_profile_refuses_it(tmp_path, capsys):
    rc = cli.main(["tune", "--compensator", "sdfc-paper", "--hall-calibration", "--out", str(tmp_path / "p.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "--hall-calibration is a project extension" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.yaml").exists()


def test_tune_writes_the_measured_phases(tmp_path, monkeypatch, capsys):
    committed = description.load_sdfc_gains(description.config_path("sdfc_gains_tuned.yaml"))

    def fake(seed, joints, initial, **kw):   # the tuning itself is tested elsewhere
        return dict(committed), {}
    monkeypatch.setattr(tuning, "tune_all", fake)
    out = tmp_path / "h.yaml"
    assert cli.main(["tune", "--joints", "J2", "--hall-calibration", "--out", str(out)]) == 0
    doc = yaml.safe_load(out.read_text())
    assert "--hall-calibration" in doc["provenance"]
    phase = doc["gains"]["J2"]["hall_phase_sectors"]
    assert abs(hc.phase_error_deg(phase, 0.0, RES)) <= hc.REFERENCE_ZERO_DEG + 0.006   # sim.yaml's arm: phase 0
    assert "hall_phase_sectors" not in doc["gains"]["J1"]   # only the joints tuned
    fits = yaml.safe_load(out.with_suffix(".fits.json").read_text())
    assert fits["hall_calibration"]["J2"]["edges"] >= 20


def test_the_phase_experiment_runs_from_the_homing_posture_with_a_measured_phase(tmp_path):
    """With J1's sectors at 0.3 of a sector, the driver reports the arm at home 0.056 deg above the
    zero; Figure 12's move goes from home to +90 deg, the end of J1's range, not to 90.056 deg."""
    from sdfc import experiments

    plant = _arm_with_phases(tmp_path, {"J1": 0.3})
    g = description.load_sdfc_gains(description.config_path("sdfc_gains_tuned.yaml"))
    g["J1"] = tuning.replace(g["J1"], hall_phase_sectors=0.3)
    p = tmp_path / "g.yaml"
    tuning.write_gains(p, g, provenance="test")
    s = experiments.Session(gains_path=p, plant_params=plant)
    assert s.firmwares[0].q_hall_rad == pytest.approx(0.3 * RES, abs=1e-15)
    out = experiments.run_phase(s)
    assert s.traj.q_final[0] == pytest.approx(math.pi / 2, abs=1e-12)
    assert out["J1"]["max_dynamic_error_deg"] < 5.0
