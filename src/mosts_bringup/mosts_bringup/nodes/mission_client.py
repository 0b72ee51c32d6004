"""
Send a mission to the variator planner's follow_mission action and follow it.

A small rclpy client (``make demo``, the end-to-end tests, the benchmarks): waits for
the graph to be up (the action server, the hardware state, and the recorder when the
run is recorded), sends the goal, reports feedback, cancels on request. It spins its own
executor from the caller's thread (:meth:`Runner.spin`). On a stock ROS install the same
is ``ros2 action send_goal /follow_mission scvt_msgs/action/FollowMission
"{mission_file: ...}" --feedback``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.action import ActionClient
from rclpy.node import Node

from scvt_core import interfaces as graph
from scvt_msgs.action import FollowMission
from scvt_msgs.msg import MissionState, MotorState
from scvt_ros.qos import subscription
from scvt_ros.spin import make_executor

# What the bag must hold from the start (energy, pose, segments): the goal goes out only
# once the recorder reports messages on each (its diagnostics). On a loaded machine
# discovery can take seconds: a mission sent earlier would lose its first metres.
RECORDED_BEFORE_START = ('motor/state', 'scvt/state', 'odom', 'mission/state')


@dataclass
class Progress:
    segment_index: int = 0
    segment_count: int = 0
    segment_label: str = ''
    segment_progress: float = 0.0
    elapsed: float = 0.0
    distance: float = 0.0
    energy: float = 0.0
    feedback_count: int = 0


@dataclass
class Outcome:
    accepted: bool = False
    finished: bool = False
    success: bool = False
    message: str = ''
    elapsed: float = 0.0
    distance: float = 0.0
    energy: float = 0.0
    status: int = 0
    mission_states: list = field(default_factory=list)


class MissionClient(Node):

    def __init__(self, namespace: str = ''):
        super().__init__('mosts_mission_client', namespace=namespace)
        self.client = ActionClient(self, FollowMission, 'follow_mission')
        self.progress = Progress()
        self.motor_count = 0
        self.mission_states: list = []
        self.recorded: dict = {}            # the recorder's message count per topic
        subscription(self, MissionState, graph.MISSION_STATE, self.mission_states.append)
        self._streams = [
            subscription(self, MotorState, graph.MOTOR_STATE, self._on_motor),
            subscription(self, DiagnosticArray, graph.DIAGNOSTICS, self._on_diagnostics)]

    def _on_motor(self, _msg) -> None:
        self.motor_count += 1

    def _on_diagnostics(self, arr) -> None:
        for st in arr.status:
            if st.name == 'recorder: bag':
                self.recorded = {kv.key.lstrip('/'): int(kv.value) for kv in st.values
                                 if kv.value.isdigit()}

    def recording(self, topics) -> bool:
        return all(self.recorded.get(t.lstrip('/'), 0) > 0 for t in topics)

    def drop_streams(self) -> None:
        """Stop counting the streams once the graph is up (CPU next to the control path)."""
        for sub in self._streams:
            self.destroy_subscription(sub)
        self._streams = []

    def on_feedback(self, msg) -> None:
        fb, p = msg.feedback, self.progress
        p.segment_index, p.segment_count = fb.segment_index, fb.segment_count
        p.segment_label, p.segment_progress = fb.segment_label, fb.segment_progress
        p.elapsed, p.distance, p.energy = fb.elapsed, fb.distance, fb.energy
        p.feedback_count += 1


class Runner:
    """The client and its executor; every call spins it from the caller's thread."""

    def __init__(self, namespace: str = ''):
        rclpy.init()
        self.node = MissionClient(namespace)
        self.executor = make_executor()
        self.executor.add_node(self.node)
        self.outcome = Outcome()
        self._goal_handle = self._result = None

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return predicate()
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def wait_graph(self, timeout: float, recorded: tuple = ()) -> str | None:
        """
        Return None when ready, else what is missing.

        ``recorded``: topics the recorder must have messages of first
        (RECORDED_BEFORE_START when the run is recorded).
        """
        n = self.node
        if self.spin_until(lambda: n.client.server_is_ready() and n.motor_count > 10
                           and n.recording(recorded), timeout):
            n.drop_streams()
            return None
        missing = []
        if not n.recording(recorded):
            missing.append('the recorder recording ' + ', '.join(
                t for t in recorded if n.recorded.get(t, 0) == 0))
        if not n.client.server_is_ready():
            missing.append('the follow_mission action server')
        if n.motor_count <= 10:
            missing.append('motor/state')
        return ', '.join(missing)

    def send(self, mission_file: str = '', mission_yaml: str = '', timeout: float = 10.0) -> bool:
        goal = FollowMission.Goal(mission_file=mission_file, mission_yaml=mission_yaml)
        fut = self.node.client.send_goal_async(goal, feedback_callback=self.node.on_feedback)
        if not self.spin_until(fut.done, timeout):
            self.outcome.message = f'no answer from follow_mission within {timeout:g} s'
            return False
        gh = fut.result()
        self._goal_handle = gh
        self.outcome.accepted = bool(gh.accepted)
        if gh.accepted:
            self._result = gh.get_result_async()
        else:
            self.outcome.message = 'goal rejected (a mission runs?)'
        return self.outcome.accepted

    def done(self) -> bool:
        self.executor.spin_once(timeout_sec=0.0)
        return self._result is not None and self._result.done()

    def result(self) -> Outcome:
        o = self.outcome
        if self._result is not None and self._result.done():
            res = self._result.result()
            r = res.result
            o.finished, o.status = True, res.status
            o.success, o.message = r.success, r.message
            o.elapsed, o.distance, o.energy = r.elapsed, r.distance, r.energy
        o.mission_states = list(self.node.mission_states)
        return o

    def cancel(self, timeout: float = 10.0) -> bool:
        if self._goal_handle is None:
            return False
        fut = self._goal_handle.cancel_goal_async()
        return self.spin_until(fut.done, timeout)

    def close(self) -> None:
        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown()
