"""Send a mission to the variator planner's `follow_mission` action and follow it.

A small rclpy client (used by tools/demo.py and the end-to-end tests): waits for the
graph to be up (action server, sensor stream), sends the goal, reports feedback, and
cancels on request. On a stock ROS install the same is
`ros2 action send_goal /follow_mission scvt_msgs/action/FollowMission "{mission_file: ...}" --feedback`.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from diagnostic_msgs.msg import DiagnosticArray
from scvt_ros.goal_sender import send_goal
from scvt_msgs.action import FollowMission
from scvt_msgs.msg import MissionState, MotorState, ScvtState


# What the bag must hold from the start (energy, pose, segments): the goal goes out only
# once the recorder reports messages on each (its diagnostics, 1 Hz). On a loaded machine
# discovery can take seconds: a mission sent before lost the first metres of its account.
RECORDED_BEFORE_START = ('/motor/state', '/scvt/state', '/odom', '/mission/state')


def _poll(pred, seconds: float) -> bool:
    """Wait until ``pred()`` (the executor thread spins the node)."""
    deadline = time.monotonic() + seconds
    while not pred():
        if time.monotonic() >= deadline:
            return pred()
        time.sleep(0.02)
    return True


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
    def __init__(self):
        super().__init__('mosts_mission_client')
        self._client = ActionClient(self, FollowMission, 'follow_mission')
        self.progress = Progress()
        self.state_count = 0
        self.motor_count = 0
        self.mission_states: list[MissionState] = []
        # the 1 kHz streams (and the recorder's diagnostics) only prove the graph is up
        # (wait_graph), then they go: counting them cost this process a quarter of a
        # core, next to the control path
        self._stream_subs = [
            self.create_subscription(ScvtState, 'scvt/state', self._on_state,
                                     qos_profile_sensor_data),
            self.create_subscription(MotorState, 'motor/state', self._on_motor,
                                     qos_profile_sensor_data)]
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(MissionState, 'mission/state', self.mission_states.append, latched)
        self.recorded: dict[str, int] = {}      # the recorder's message count per topic
        self._stream_subs.append(self.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, 10))
        self._goal_handle = None
        self._lock = threading.Lock()

    def _on_state(self, msg):
        self.state_count += 1

    def _on_motor(self, msg):
        self.motor_count += 1

    def _on_diagnostics(self, arr):
        for st in arr.status:
            if st.name == 'recorder: bag':
                self.recorded = {kv.key: int(kv.value) for kv in st.values
                                 if kv.key.startswith('/') and kv.value.isdigit()}

    def recording(self, topics) -> bool:
        rec = self.recorded
        return all(rec.get(t, 0) > 0 for t in topics)

    def drop_streams(self):
        for sub in self._stream_subs:
            self.destroy_subscription(sub)
        self._stream_subs = []

    def server_ready(self) -> bool:
        return self._client.server_is_ready()

    def _feedback(self, fb_msg):
        fb = fb_msg.feedback
        with self._lock:
            p = self.progress
            p.segment_index, p.segment_count = fb.segment_index, fb.segment_count
            p.segment_label, p.segment_progress = fb.segment_label, fb.segment_progress
            p.elapsed, p.distance, p.energy = fb.elapsed, fb.distance, fb.energy
            p.feedback_count += 1

    def cancel(self):
        gh = self._goal_handle
        if gh is not None:
            return gh.cancel_goal_async()
        return None


class Runner:
    """Owns rclpy in a background executor thread; the caller polls."""

    def __init__(self):
        rclpy.init()
        self.node = MissionClient()
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._io = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = False
        self._thread.start()
        self.outcome = Outcome()
        self._result_future = None

    def _spin(self):
        # rclpy's send_goal_async / get_result_async / cancel_goal_async register the
        # response's future only after sending: the executor must not run in between
        # (an immediate response would be dropped), hence self._io around both
        while not self._stop and rclpy.ok():
            try:
                with self._io:
                    self.executor.spin_once(timeout_sec=0.01)
            except Exception:  # noqa: BLE001 - shutting down
                if self._stop:
                    return
                raise

    def wait_graph(self, timeout: float, recorded: tuple = ()) -> str | None:
        """None when ready, else what is missing. ``recorded``: topics the recorder must
        have messages of first (RECORDED_BEFORE_START when the run is recorded)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (self.node.server_ready() and self.node.state_count > 10
                    and self.node.motor_count > 10 and self.node.recording(recorded)):
                with self._io:
                    self.node.drop_streams()
                return None
            time.sleep(0.1)
        missing = []
        if not self.node.recording(recorded):
            missing.append('recorder not yet recording ' + ', '.join(
                t for t in recorded if self.node.recorded.get(t, 0) == 0))
        if not self.node.server_ready():
            missing.append('follow_mission action server')
        if self.node.state_count <= 10:
            missing.append('scvt/state stream')
        if self.node.motor_count <= 10:
            missing.append('motor/state stream')
        return ', '.join(missing)

    def send(self, mission_file: str = '', mission_yaml: str = '', timeout: float = 10.0) -> bool:
        goal = FollowMission.Goal(mission_file=mission_file, mission_yaml=mission_yaml)
        try:
            # a lost goal response is recovered from the server's status array (a goal
            # sent twice would be rejected: one mission at a time)
            gh = send_goal(self.node, self.node._client, goal, _poll, timeout=timeout,
                           attempt=min(4.0, timeout), feedback_callback=self.node._feedback,
                           guard=lambda: self._io)
        except TimeoutError as exc:
            self.outcome.message = str(exc)
            return False
        self.node._goal_handle = gh
        self.outcome.accepted = bool(gh.accepted)
        if gh.accepted:
            with self._io:
                self._result_future = gh.get_result_async()
        return self.outcome.accepted

    def done(self) -> bool:
        return self._result_future is not None and self._result_future.done()

    def result(self) -> Outcome:
        if self.done():
            res = self._result_future.result()
            r = res.result
            o = self.outcome
            o.finished, o.status = True, res.status
            o.success, o.message = r.success, r.message
            o.elapsed, o.distance, o.energy = r.elapsed, r.distance, r.energy
        self.outcome.mission_states = list(self.node.mission_states)
        return self.outcome

    def cancel(self, timeout: float = 10.0) -> bool:
        with self._io:
            fut = self.node.cancel()
        if fut is None:
            return False
        deadline = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        return fut.done()

    def close(self):
        self._stop = True
        self._thread.join(timeout=2.0)
        try:
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown()
