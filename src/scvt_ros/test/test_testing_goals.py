"""scvt_ros.goal_sender.send_goal: a goal whose response is lost still gets
its handle, feedback and result, and is not sent twice; a goal whose request is lost is
sent again.

The loss is made here, in this process: a client wrapper that drops the goal response
(its pending request is forgotten right after sending, so rclpy ignores the response
when it comes, as if rmw_fastrtps had dropped it because the client's response reader
had not matched the server's writer in time) or does not send the request at all.
"""
import threading

import pytest

from scvt_ros.goal_sender import send_goal
from mosts_testing import free_domain_id, wait_until

from mosts_testing.ros_helpers import spinning

DOMAIN = free_domain_id()


class LossyClient:
    """An rclpy ActionClient whose first ``lose`` goals lose their response
    (``'response'``) or their request (``'request'``)."""

    def __init__(self, client, lose: str, count: int = 1):
        self._client, self._lose, self._count = client, lose, count
        self.sent = 0

    def __getattr__(self, name):
        return getattr(self._client, name)

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        from rclpy.task import Future
        self.sent += 1
        if self.sent > self._count:
            return self._client.send_goal_async(goal, feedback_callback, goal_uuid)
        if self._lose == 'request':
            return Future()
        self._client.send_goal_async(goal, feedback_callback, goal_uuid)
        seq = list(self._client._pending_goal_requests)[-1]
        self._client._pending_goal_requests.pop(seq)
        self._client._goal_sequence_number_to_goal_id.pop(seq)
        return Future()


@pytest.fixture
def rig():
    """A FollowMission server that runs one goal at a time (rejects a second while one
    runs, as the planner does), sends two feedbacks and succeeds after 0.3 s; a client
    node; both spun by a thread."""
    import time

    import rclpy
    from rclpy.action import ActionClient, ActionServer, GoalResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from scvt_msgs.action import FollowMission

    rclpy.init()
    server_node = rclpy.create_node('send_goal_server')
    client_node = rclpy.create_node('send_goal_client')
    lock = threading.Lock()
    state = {'running': False, 'goals': 0, 'rejected': 0}

    def on_goal(_goal):
        with lock:
            state['goals'] += 1
            if state['running']:
                state['rejected'] += 1
                return GoalResponse.REJECT
            state['running'] = True
        return GoalResponse.ACCEPT

    def execute(gh):
        for k in range(2):
            fb = FollowMission.Feedback()
            fb.segment_index = k
            gh.publish_feedback(fb)
            time.sleep(0.15)
        gh.succeed()
        with lock:
            state['running'] = False
        return FollowMission.Result(success=True, message='done')

    server = ActionServer(server_node, FollowMission, 'follow_mission', execute_callback=execute,
                          goal_callback=on_goal, callback_group=ReentrantCallbackGroup())
    client = ActionClient(client_node, FollowMission, 'follow_mission')
    try:
        with spinning(server_node, client_node):
            yield client_node, client, state, FollowMission
    finally:
        server.destroy()
        client.destroy()
        server_node.destroy_node()
        client_node.destroy_node()
        rclpy.try_shutdown()


def _wait(pred, seconds):
    return wait_until(pred, seconds, 0.01)


def _run(rig, client):
    node, _, state, FollowMission = rig
    feedback = []
    gh = send_goal(node, client, FollowMission.Goal(mission_yaml='x'), _wait,
                   timeout=10.0, attempt=1.0, feedback_callback=feedback.append)
    assert gh.accepted
    res = gh.get_result_async()
    assert _wait(res.done, 10.0), 'no result'
    return res.result().result, feedback, state


def test_answered_goal_is_sent_once(rig):
    result, feedback, state = _run(rig, rig[1])
    assert result.success and result.message == 'done'
    assert [f.feedback.segment_index for f in feedback] == [0, 1]
    assert state['goals'] == 1


def test_lost_response_gives_the_handle_from_the_status_and_no_second_goal(rig):
    lossy = LossyClient(rig[1], 'response')
    result, feedback, state = _run(rig, lossy)
    assert lossy.sent == 1
    assert state['goals'] == 1 and state['rejected'] == 0
    assert result.success and result.message == 'done'
    assert [f.feedback.segment_index for f in feedback] == [0, 1]


def test_lost_request_is_sent_again(rig):
    lossy = LossyClient(rig[1], 'request', count=2)
    result, _, state = _run(rig, lossy)
    assert lossy.sent == 3
    assert state['goals'] == 1
    assert result.success


def test_no_server_answer_at_all_is_an_error(rig):
    node, client, _, FollowMission = rig
    lossy = LossyClient(client, 'request', count=100)
    with pytest.raises(TimeoutError, match='no goal response in 2.5 s'):
        send_goal(node, lossy, FollowMission.Goal(), _wait,
                  timeout=2.5, attempt=1.0)
    assert lossy.sent == 3
