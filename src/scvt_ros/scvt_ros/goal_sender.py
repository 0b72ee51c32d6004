"""Thread-safe sending of action goals (rclpy 7.1.6, Jazzy).

``ActionClient.send_goal_async`` sends the request and only then registers the future
for its response. Called from a thread other than the one the executor runs the
client's callbacks on, an immediate goal response can be taken in between and dropped
("Ignoring unexpected goal response. There may be more than one action server ..."):
the goal runs, but its handle, feedback and result never reach the caller. A
:class:`GoalSender` owns its ActionClient in a mutually exclusive callback group and
sends from a guard-condition callback in that group, which the client's response
handling cannot overtake.

:func:`send_goal` sends a goal from a thread that waits for its answer (a test, the
mission client), also when the goal response is lost on the way.
"""
from __future__ import annotations

import threading

from rclpy.action import ActionClient
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup


class GoalSender:
    """An ActionClient (``.client``: wait_for_server, destroy) whose goals are sent with
    ``send(goal, on_goal_handle_future, feedback_callback=None)`` from any thread."""

    def __init__(self, node, action_type, action_name: str):
        group = MutuallyExclusiveCallbackGroup()
        self.client = ActionClient(node, action_type, action_name, callback_group=group)
        self._lock = threading.Lock()
        self._queue: list = []
        self._gc = node.create_guard_condition(self._send_queued, callback_group=group)

    def send(self, goal, done_callback, feedback_callback=None) -> None:
        with self._lock:
            self._queue.append((goal, done_callback, feedback_callback))
        self._gc.trigger()

    def _send_queued(self) -> None:
        with self._lock:
            queue, self._queue = self._queue, []
        for goal, done, feedback in queue:
            fut = self.client.send_goal_async(goal, feedback_callback=feedback)
            fut.add_done_callback(done)


def send_goal(node, client, goal, wait, timeout: float = 30.0, attempt: float = 4.0,
              feedback_callback=None, guard=None):
    """The goal handle of ``goal`` sent by ``client`` (an rclpy ActionClient of ``node``),
    also when its goal response is lost; :class:`TimeoutError` when the server never
    answers within ``timeout`` s.

    A goal response can be lost: ``wait_for_server`` is true once the client has seen the
    server, and the server (rmw_fastrtps) waits only 100 ms for the client's response
    reader to match before it drops the response (a CI run: a just-started planner's
    goal response never came). A goal is not idempotent: sent again, a server that runs
    one goal at a time (the planner) rejects the second. So when no response came within
    ``attempt`` s, the server's goal status array (``<action>/_action/status``, latched)
    says what happened: this goal's id there means accepted, response lost: the handle
    is made from it, and the goal's feedback and result reach the caller as usual; not
    there means the request was lost or the goal rejected: it is sent again, with a new
    id.

    ``wait(pred, seconds) -> bool`` waits until ``pred()`` is true (spinning ``node`` if
    no executor thread does). ``guard()``: a context manager held around each rclpy call
    when an executor thread spins ``node`` and must not run in between (the caller's
    lock); none by default."""
    import contextlib
    import time
    import uuid
    import weakref

    from action_msgs.msg import GoalStatusArray
    from rclpy.action.client import ClientGoalHandle
    from rclpy.qos import qos_profile_action_status_default
    from unique_identifier_msgs.msg import UUID

    guard = guard or contextlib.nullcontext
    action_name = client._action_name        # as given to the client: resolved alike
    seen: set[bytes] = set()

    def on_status(msg):
        seen.update(bytes(s.goal_info.goal_id.uuid) for s in msg.status_list)

    with guard():
        sub = node.create_subscription(GoalStatusArray, f'{action_name}/_action/status',
                                       on_status, qos_profile_action_status_default)
    deadline = time.monotonic() + timeout
    tries = 0
    try:
        if not client.wait_for_server(timeout_sec=timeout):
            raise TimeoutError(f'action server {action_name} not available in {timeout} s')
        while True:
            tries += 1
            goal_id = UUID(uuid=list(uuid.uuid4().bytes))
            key = bytes(goal_id.uuid)
            with guard():
                fut = client.send_goal_async(goal, feedback_callback=feedback_callback,
                                             goal_uuid=goal_id)
            left = deadline - time.monotonic()
            if wait(lambda: fut.done() or key in seen, max(0.0, min(attempt, left))) \
                    and not fut.done():
                # in the status array before its response came: give the response a
                # moment more, then make the handle from the status
                wait(fut.done, min(1.0, max(0.0, deadline - time.monotonic())))
            if fut.done():
                return fut.result()
            if key in seen:
                with guard():
                    # forget the request, so that a response coming late after all is
                    # ignored (with a warning), not taken for a second goal of this id
                    for seq, gid in list(client._goal_sequence_number_to_goal_id.items()):
                        if bytes(gid.uuid) == key:
                            client._goal_sequence_number_to_goal_id.pop(seq, None)
                            client._pending_goal_requests.pop(seq, None)
                    response = client._action_type.Impl.SendGoalService.Response(accepted=True)
                    handle = ClientGoalHandle(client, goal_id, response)
                    client._goal_handles[key] = weakref.ref(handle)
                node.get_logger().warning(
                    f'{action_name}: goal response lost; accepted (seen in the status '
                    'array): following it')
                return handle
            if time.monotonic() >= deadline:
                raise TimeoutError(f'action {action_name}: no goal response in {timeout} s '
                                   f'({tries} goals sent)')
            node.get_logger().warning(f'{action_name}: no goal response in {attempt} s and '
                                      'not in the status array: sent again')
    finally:
        with guard():
            node.destroy_subscription(sub)
