"""sim_node's publisher process (sdfc_sim.dds_publisher): the record stream, and the child that
publishes /clock, ground truth and sim telemetry from it under the topic names it is given."""
import array
import io
import subprocess
import sys

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sdfc_msgs.msg import GroundTruth  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from sdfc import bus  # noqa: E402
from sdfc_sim import dds_publisher as dp  # noqa: E402


def test_records_round_trip_in_order():
    truth = bus.pack_ground_truth(12, [0.1] * 7, [0.2] * 7, [0.3] * 7, [0.4] * 7)
    block = array.array("d", [1.0, 2.5, -3.0])
    stream = io.BytesIO(dp.encode("clock", 7) + dp.encode("truth", truth) + dp.encode("telemetry", block))
    got = list(dp.read_records(stream))
    assert [code for code, _ in got] == [dp.CLOCK, dp.TRUTH, dp.TELEMETRY]
    assert dp._TICK.unpack(got[0][1])[0] == 7
    assert array.array("d", got[1][1]).tolist() == truth
    assert array.array("d", got[2][1]).tolist() == [1.0, 2.5, -3.0]


@pytest.mark.parametrize("data, message", [
    (dp._HEAD.pack(9, 8) + bytes(8), "unknown kind 9"),
    (dp._HEAD.pack(dp.CLOCK, 16) + bytes(16), "kind 1 with 16 bytes"),
    (dp._HEAD.pack(dp.TRUTH, 12) + bytes(12), "kind 2 with 12 bytes"),
    (dp._HEAD.pack(dp.DIAGNOSTICS, dp.MAX_RECORD_BYTES + 1), "kind 4 with"),
    (dp.encode("clock", 3)[:7], "inside a record"),
    (dp._HEAD.pack(dp.TRUTH, 16) + bytes(8), "inside a record"),
])
def test_a_broken_stream_is_an_error_naming_the_record(data, message):
    with pytest.raises((ValueError, EOFError), match=message):
        list(dp.read_records(io.BytesIO(dp.encode("clock", 1) + data)))


def test_the_child_publishes_every_record_under_the_given_names_and_ends_with_the_pipe(rig):
    clocks, truths, batches = [], [], []
    latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    rig.probe.create_subscription(Clock, "/t/clock", clocks.append, 50)
    rig.probe.create_subscription(GroundTruth, "/t/truth", truths.append, 50)
    rig.probe.create_subscription(Float64MultiArray, "/t/telemetry", batches.append, latched)
    diags = []
    rig.probe.create_subscription(DiagnosticArray, "/t/diagnostics", diags.append, 10)
    pub = dp.PublisherProcess("sim_x", "/ns", rig.context.get_domain_id(),
                              {"clock": "/t/clock", "truth": "/t/truth", "telemetry": "/t/telemetry",
                               "diagnostics": "/t/diagnostics"})
    try:
        assert pub.wait_ready(30.0), "no ready line from the publisher process"
        rig.spin_until(lambda: "sim_x_publisher" in rig.probe.get_node_names()
                       and rig.probe.count_publishers("/t/clock") == 1, 20.0, "the publisher node")
        assert ("sim_x_publisher", "/ns") in rig.probe.get_node_names_and_namespaces()
        for k in range(1, 4):
            assert pub.send("clock", 1500 * k)
        assert pub.send("truth", bus.pack_ground_truth(42, [0.5] * 7, [0.0] * 7, [1.0] * 7, [2.0] * 7))
        rows = bus.SimTelemetryBatch(2)
        rows.add(0, [1] * 7, [0.1] * 7, [0.0] * 7, [0.0] * 7, [0.0] * 7, [0.0] * 7)
        rows.add(1, [3] * 7, [0.2] * 7, [0.0] * 7, [0.0] * 7, [0.0] * 7, [0.0] * 7)
        data = rows.take()
        assert pub.send("telemetry", data)
        status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="sdfc_sim: sim_node", message="late",
                                  values=[KeyValue(key="tick", value="42")])
        assert pub.send("diagnostics", serialize_message(DiagnosticArray(status=[status])))
        rig.spin_until(lambda: len(clocks) == 3 and truths and batches and diags, 10.0, "the published records")
        assert [(c.clock.sec, c.clock.nanosec) for c in clocks] == [(1, 500_000_000), (3, 0), (4, 500_000_000)]
        assert truths[0].tick == 42 and list(truths[0].q) == [0.5] * 7
        assert (truths[0].header.stamp.sec, truths[0].header.stamp.nanosec) == (0, 42_000_000)
        assert list(batches[0].data) == list(data)
        got = diags[0].status[0]
        assert (got.level, got.name, got.message, got.values[0].value) == (DiagnosticStatus.WARN,
                                                                           "sdfc_sim: sim_node", "late", "42")
    finally:
        code = pub.close()
    assert code == 0
    assert not pub.send("clock", 5)   # the pipe is closed: nothing written, no exception


def test_wait_ready_is_false_when_the_child_ends_first():
    pub = dp.PublisherProcess("sim_y", "/", 0, {"clock": "bad topic name!", "truth": "/t", "telemetry": "/m",
                                                 "diagnostics": "/d"})
    try:
        assert not pub.wait_ready(30.0)          # an invalid topic name: it ends before it is ready
        assert pub.broken and not pub.send("clock", 1)
    finally:
        assert pub.close() not in (0, None)


def test_the_child_rejects_a_broken_stream_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "sdfc_sim.dds_publisher", "--clock", "/c", "--truth", "/t",
                           "--telemetry", "/m", "--diagnostics", "/d"], input=dp.encode("clock", 1) + dp._HEAD.pack(7, 0),
                          capture_output=True, timeout=60)
    assert proc.returncode == 1
    assert b"record 1: unknown kind 7" in proc.stderr
