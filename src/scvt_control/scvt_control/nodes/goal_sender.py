"""Thread-safe sending of action goals (rclpy 7.1.6, Jazzy).

``ActionClient.send_goal_async`` sends the request and only then registers the future
for its response. Called from a thread other than the one the executor runs the
client's callbacks on, an immediate goal response can be taken in between and dropped
("Ignoring unexpected goal response. There may be more than one action server ..."):
the goal runs, but its handle, feedback and result never reach the caller. A
:class:`GoalSender` owns its ActionClient in a mutually exclusive callback group and
sends from a guard-condition callback in that group, which the client's response
handling cannot overtake.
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
