"""An experiment through the ROS graph on the wall clock (``sdfc experiment ... --mode ros
--realtime``): the sim free-running at 1 kHz on the shared-memory wiring, the orchestrator sending
each goal ahead of its start tick. Asserts the protocol and the outcome, never a speed: the run
completes, the setpoints the drivers sampled are the planned trajectory on every recorded tick
(RosSession.check), the report says where the run sat on the arm's clock, and J1 truly reached the
target. How close the figures come to the in-process run is ``sdfc bench``'s and the closing
notes' business (it depends on the machine's load)."""
import math

import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

from sdfc import rosrun  # noqa: E402
from sdfc.errors import ConfigError  # noqa: E402


def test_a_real_time_phase_run_through_the_graph(tmp_path):
    report, log = rosrun.run_ros("phase", driver_layout="bus", realtime=True, log_dir=tmp_path / "logs",
                                 distance_deg=30.0)
    r = report["ros"]
    assert report["mode"] == "ros" and r["realtime"] is True
    assert r["start_tick"] >= rosrun.REALTIME_START_LEAD_TICKS
    assert 0 <= r["record_gaps_ticks"] < report["sim_seconds"] * 1000
    j1 = report["joints"]["J1"]
    assert 0.0 < j1["max_dynamic_error_deg"] < 5.0
    assert j1["mae_deg"] < 1.0                      # at rest on the target after the move, true (link) angle
    ev = [e for e in log.events if e["kind"] == "move"][0]
    assert ev["start"] >= r["start_tick"]
    q = log.truth_q(0)
    assert abs(math.degrees(q[-1] - q[0]) - 30.0) < 1.0


def test_realtime_needs_the_shared_memory_wiring(tmp_path):
    with pytest.raises(ConfigError, match="wiring shm"):
        rosrun.run_ros("phase", realtime=True, wiring="dds", log_dir=tmp_path / "logs")
