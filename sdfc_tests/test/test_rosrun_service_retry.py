"""RosGraph._set asks again when a parameter service's response is lost (a DDS discovery race:
the request is matched, the response writer not yet, and rmw drops the response with "failed to
send response (timeout)"). The CI run of session 4 hung for good on one such lost response."""
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.task import Future  # noqa: E402

from sdfc import rosrun  # noqa: E402
from sdfc.errors import SdfcError  # noqa: E402


class _Client:
    """Answers only from call number ``answer_from`` on (earlier calls: the response is lost)."""

    def __init__(self, answer_from):
        self.answer_from, self.calls, self.removed = answer_from, [], []

    def wait_for_service(self, timeout_sec=None):
        return True

    def call_async(self, req):
        f = Future()
        self.calls.append(req)
        if len(self.calls) >= self.answer_from:
            f.set_result(SetParameters.Response(results=[SetParametersResult(successful=True)]))
        return f

    def remove_pending_request(self, future):
        self.removed.append(future)


def _graph(client):
    g = rosrun.RosGraph.__new__(rosrun.RosGraph)
    g.node = type("N", (), {"clients_": {"trajectory_node": client}})()
    g.retried_service_calls = 0
    g._check_children = lambda: None
    return g


def test_a_lost_response_is_asked_again(monkeypatch):
    monkeypatch.setattr(rosrun, "SERVICE_RETRY_S", 0.2)
    client = _Client(answer_from=3)
    g = _graph(client)
    g._set("trajectory_node", "speed_fraction", 0.5)
    assert len(client.calls) == 3 and len(client.removed) == 2 and g.retried_service_calls == 2
    assert client.calls[0] is client.calls[2]          # the same request: setting a parameter is idempotent


def test_no_answer_at_all_is_a_clear_error_not_a_hang(monkeypatch):
    monkeypatch.setattr(rosrun, "SERVICE_RETRY_S", 0.1)
    monkeypatch.setattr(rosrun, "SERVICE_TIMEOUT_S", 0.5)
    g = _graph(_Client(answer_from=10**9))
    with pytest.raises(SdfcError, match="trajectory_node: setting speed_fraction = 0.5: no answer within"):
        g._set("trajectory_node", "speed_fraction", 0.5)
