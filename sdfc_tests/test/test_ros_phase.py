"""The phase experiment on the ROS graph (separate processes, lock-step) gives the in-process
numbers: the same report.json figures and the same RunLog, bit for bit.

The full Figure 12 run with the SDFC (J1 0 -> 90 deg at 60 deg/s), a shortened one without it
(30 deg, another plant seed: the compensator switch and the seed reach the nodes; its drivers run
the Python tick loop, the reference of the compiled one the others run; its processes are new
interpreters, the others' are forked from the fork server, sdfc.forkserver) and a shortened
one with the full rigid-body model (30 deg, seed 1: model_feedforward_node's current feedforward
reaches the drivers' firmware, one more hop per tick) and the full run of the paper's system
(``sdfc-paper``: the paper profile's firmware fields reach the drivers as per-joint parameters and
the paper gains file as ``sdfc_gains_file``; about 25 s). Prints the ROS run's wall time and its
real-time factor in lock-step.
"""
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

from sdfc import experiments, rosrun  # noqa: E402
from sdfc.runlog import DRIVER_COL, STREAMS  # noqa: E402


@pytest.mark.parametrize("compensator, seed, kwargs", [
    ("sdfc", 0, {}),
    ("none", 3, {"distance_deg": 30.0, "driver_params": {"tick_loop": "python"},   # the reference loop,
                 "fork_server": False}),                                             # new interpreters
    ("model", 1, {"distance_deg": 30.0}),
    ("sdfc-paper", 0, {}),
])
def test_ros_phase_equals_in_process(tmp_path, compensator, seed, kwargs):
    ros, ros_log = rosrun.run_ros("phase", compensator=compensator, seed=seed, log_dir=tmp_path / "logs", **kwargs)
    kwargs.pop("driver_params", None)
    forked = kwargs.pop("fork_server", True)
    server_log = tmp_path / "logs" / "fork_server.log"    # forked from the fork server, or new interpreters
    assert ("sdfc_driver.driver_node:main imported in" in server_log.read_text()) if forked else not server_log.exists()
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
    if compensator == "sdfc-paper":
        assert ros["gains"].endswith("sdfc_gains_paper.yaml")
    if compensator == "model":   # the node's feedforward is what the firmware added (i_sdfc), not zeros
        i_ff = ros_log.array("driver_state")[:, 1 + DRIVER_COL["i_sdfc_a"]::len(DRIVER_COL)]
        assert i_ff.shape[1] == 7 and np.abs(i_ff).max() > 1e-3


def test_unknown_compensator_is_refused_before_the_graph_starts(tmp_path):
    with pytest.raises(rosrun.ConfigError, match="compensator 'mpc' is not one of sdfc, none, model"):
        rosrun.run_ros("phase", compensator="mpc", log_dir=tmp_path)
    assert not any(tmp_path.iterdir())   # no process was started
