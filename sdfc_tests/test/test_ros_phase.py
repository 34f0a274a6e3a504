"""The phase experiment on the ROS graph (separate processes, lock-step) gives the in-process
numbers: the same report.json figures and the same RunLog, bit for bit.

The full Figure 12 run with the SDFC (J1 0 -> 90 deg at 60 deg/s) and a shortened one without it
(30 deg, another plant seed: the compensator switch and the seed reach the nodes). Prints the
ROS run's wall time and its real-time factor in lock-step.
"""
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

from sdfc import experiments, rosrun  # noqa: E402
from sdfc.runlog import STREAMS  # noqa: E402


@pytest.mark.parametrize("compensator, seed, kwargs", [
    ("sdfc", 0, {}),
    ("none", 3, {"distance_deg": 30.0}),
])
def test_ros_phase_equals_in_process(tmp_path, compensator, seed, kwargs):
    ros, ros_log = rosrun.run_ros("phase", compensator=compensator, seed=seed, log_dir=tmp_path / "logs", **kwargs)
    ref, ref_log = experiments.run("phase", compensator=compensator, seed=seed, **kwargs)
    r = ros["ros"]
    print(f"\nphase/{compensator}: ROS run {ros['wall_seconds']:.1f} s wall ({r['graph_wall_seconds']:.1f} s "
          f"stepping {ros['sim_seconds']:.2f} s of sim time: real-time factor {r['real_time_factor']:.3f}); "
          f"in-process {ref['wall_seconds']:.2f} s")
    assert ros["mode"] == "ros" and ref["mode"] == "inprocess"
    for key in ("experiment", "compensator", "seed", "sim_seconds", "gains"):
        assert ros[key] == ref[key], key
    assert ros["joints"] == ref["joints"]          # every figure exactly
    assert ros["joints"]["J1"]["max_dynamic_error_deg"] > 0.0
    for stream in STREAMS:
        a, b = ros_log.array(stream), ref_log.array(stream)
        assert a.shape == b.shape and a.size, stream
        assert np.array_equal(a, b), (stream, np.argwhere(a != b)[:3])
    assert ros_log.events == ref_log.events


def test_model_compensator_is_refused_in_ros_mode(tmp_path):
    with pytest.raises(rosrun.ConfigError, match="model"):
        rosrun.run_ros("phase", compensator="model", log_dir=tmp_path)
