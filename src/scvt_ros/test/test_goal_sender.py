"""GoalSender: goals sent from foreign threads all get their goal responses.

rclpy's ActionClient.send_goal_async registers a goal's response future only after the
request is out; from a thread other than the executor's, an immediate response can be
taken first and dropped, and the caller waits forever (seen in CI: the planner's
switch_mode to DRIVE was carried out but never confirmed). The sender posts the goals
to the client's own mutually exclusive callback group instead. The race itself is too narrow to provoke here on
demand (a direct send_goal_async passed 400 goals in this rig); this test holds the
sender's own contract: every goal posted from any thread is sent, answered and done.
"""
import threading
import time

import pytest

from mosts_testing import free_domain_id

from mosts_testing.ros_helpers import spinning

DOMAIN = free_domain_id()


@pytest.fixture
def ctx():
    import rclpy
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def test_goals_from_worker_threads_all_get_their_response(ctx):
    from rclpy.action import ActionServer
    from rclpy.callback_groups import ReentrantCallbackGroup
    from scvt_ros.goal_sender import GoalSender
    from scvt_msgs.action import SwitchMode

    server_node = ctx.create_node('goal_sender_server')
    client_node = ctx.create_node('goal_sender_client')

    def execute(gh):
        gh.succeed()
        r = SwitchMode.Result()
        r.success, r.message = True, 'done'
        return r
    server = ActionServer(server_node, SwitchMode, 'switch_mode', execute_callback=execute,
                          callback_group=ReentrantCallbackGroup())
    sender = GoalSender(client_node, SwitchMode, 'switch_mode')
    client = sender.client
    try:
        with spinning(server_node, client_node):
            assert client.wait_for_server(timeout_sec=10.0)
            n = 40
            accepted, results = [], []
            lock = threading.Lock()

            def worker(k):
                # like the planner: one goal at a time, waiting for its response
                for _ in range(k):
                    got = threading.Event()

                    def on_goal(fut):
                        gh = fut.result()
                        with lock:
                            accepted.append(gh.accepted)

                        def on_result(rf):
                            with lock:
                                results.append(rf.result().result.success)
                        gh.get_result_async().add_done_callback(on_result)
                        got.set()
                    sender.send(SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_PIVOT), on_goal)
                    if not got.wait(5.0):
                        return
            threads = [threading.Thread(target=worker, args=(n // 4,)) for _ in range(4)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and len(results) < n:
                time.sleep(0.02)
            assert len(accepted) == n and all(accepted), (len(accepted), n)
            assert len(results) == n and all(results), (len(results), n)
    finally:
        server.destroy()
        client.destroy()
        server_node.destroy_node()
        client_node.destroy_node()
