"""Homing from what a driver knows at power-up (the keyframe and the Hall code), on an arm whose
Hall sectors sit at a phase to the joint zero: the error it leaves between where the driver counts
and where the link is stays within half a count, whatever the phase
(sdfc.firmware.hall.HallDecoder.home; the decoder's own geometry test is in test_firmware_hall.py)."""
import pytest
import yaml

from sdfc import experiments


def _plant(tmp_path, phase: float) -> str:
    path = tmp_path / f"hall-phase-{phase:g}.yaml"
    path.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {"plant": {"joints": {"J4": {
        "hall_phase_offset": phase}}}}}}))
    return str(path)


@pytest.mark.parametrize("phase", [0.3, 0.8])
def test_experiment_1_true_error_stays_within_half_a_count_at_any_phase(tmp_path, phase):
    """Phase 0.8: homing on the count grid (before) left 0.8 of a count (0.15 deg) between the
    count and the link; taking the sector the joint stands in for q0 leaves 0.2 (0.04 deg)."""
    r, _ = experiments.run("single-axis", plant_file=_plant(tmp_path, phase), joints=("J4",), n_targets=3)
    res_deg = 0.1875                                   # J4: one Hall count
    assert r["joints"]["J4"]["mae_deg"] < 0.5 * res_deg
