"""
pivot_sequencer: swings the pivot switch (paper §5.1) and turns the robot in place.

Thin ROS shell around scvt_core.sequencer.PivotSequencer (the state machine). One
single-threaded executor: the action goals are coroutines that await the machine's
end, the step timer drives it.

Subscribes  joint_states (wheel speeds: are they stopped?), pivot_switch/state (mode,
            current, end stop), odom (heading, for the `pivot` result)
Publishes   pivot_switch/command (TO_PIVOT / TO_DRIVE during a swing, OFF otherwise: the
            safe state; re-sent while swinging), ~/state (PivotState, latched) on every
            change and at 10 Hz, /diagnostics (1 Hz)
Actions     switch_mode (server; the variator planner's): a goal for the switch already
            running joins it, a goal for the mode engaged succeeds at once;
            pivot (server): a one-pivot mission through the planner's follow_mission.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from scvt_core import interfaces as graph
from scvt_core import params as mosts_params
from scvt_core.planning import MissionError, one_pivot_mission
from scvt_core.sequencer import PivotSequencer, SeqState, SequencerConfig, SwitchFeedback
from scvt_core.vehicle import wrap_angle, yaw_of_quaternion
from scvt_msgs.action import FollowMission, Pivot, SwitchMode
from scvt_msgs.msg import PivotState, PivotSwitchCommand, PivotSwitchState
from scvt_ros.aio import wait_until
from scvt_ros.diagnostics import publish_status
from scvt_ros.parameters import declare_and_watch, Param
from scvt_ros.qos import publisher, subscription
from scvt_ros.spin import run_node
from sensor_msgs.msg import JointState

NODE_PARAMETERS = {
    'stopped_speed': Param(0.5, '|output speed| below which the wheels count as stopped '
                           '[rad/s]', (0.0, 100.0)),
    'refuse_speed': Param(5.0, 'switch requests are refused while an output turns faster '
                          '[rad/s]', (0.0, 1000.0)),
    'stop_settle_time': Param(0.05, 'the wheels must stay stopped this long before the swing '
                              '[s]', (1e-6, 10.0)),
    'stop_timeout': Param(3.0, 'give up when the wheels have not stopped within this long [s]',
                          (0.01, 60.0)),
    'switch_timeout': Param(4.0, 'FAULT when the switch current has not crossed the limit '
                            'within this long (> pivot.switch_time) [s]', (0.01, 60.0)),
    'end_stop_blanking': Param(0.2, 'end-stop samples this early in a swing are ignored '
                               "(inrush current, the previous end stop's flag) [s]",
                               (1e-6, 10.0)),
    'confirm_timeout': Param(0.5, 'FAULT when the switch does not report the target mode '
                             'this long after the end stop [s]', (0.01, 10.0)),
    'feedback_timeout': Param(0.5, 'joint_states and pivot_switch/state older than this are '
                              'stale [s]', (0.01, 10.0)),
    'pivot_max_speed': Param(0.6, 'rim speed limit of the turn the `pivot` action plans '
                             '[m/s]', (0.01, 10.0)),
    'server_timeout': Param(5.0, 'how long the `pivot` action waits for follow_mission [s]',
                            (0.1, 60.0)),
}
_LEFT, _RIGHT = graph.JOINT_NAMES[1], graph.JOINT_NAMES[2]


def _finish(goal_handle, success: bool) -> None:
    """Succeeded, else canceled if a cancel was asked, else aborted."""
    if success:
        goal_handle.succeed()
    elif goal_handle.is_cancel_requested:
        goal_handle.canceled()
    else:
        goal_handle.abort()


class PivotSequencerNode(Node):

    def __init__(self):
        super().__init__('pivot_sequencer')
        declare_and_watch(self, NODE_PARAMETERS, self._configure)
        self.seq = PivotSequencer(self._config)
        self._waiters: list = []          # (goal_handle, Future) of the running switch
        self._pivot_goal = None
        self._stopping = False
        self._yaw = self._yaw_raw = None  # unwrapped heading from odom
        self._cmd_pub = publisher(self, PivotSwitchCommand, graph.PIVOT_SWITCH_COMMAND)
        self._state_pub = publisher(self, PivotState, graph.SEQUENCER_STATE)
        self._diag_pub = publisher(self, DiagnosticArray, graph.DIAGNOSTICS)
        subscription(self, JointState, graph.JOINT_STATES, self._on_joints)
        subscription(self, PivotSwitchState, graph.PIVOT_SWITCH_STATE, self._on_switch)
        subscription(self, Odometry, graph.ODOM, self._on_odom)
        ActionServer(self, SwitchMode, 'switch_mode', execute_callback=self._execute_switch,
                     goal_callback=self._goal_switch,
                     cancel_callback=lambda _: CancelResponse.ACCEPT)
        ActionServer(self, Pivot, 'pivot', execute_callback=self._execute_pivot,
                     goal_callback=self._goal_pivot,
                     cancel_callback=lambda _: CancelResponse.ACCEPT)
        self._missions = ActionClient(self, FollowMission, 'follow_mission')
        self.create_timer(1.0 / graph.SLOW_RATE, self._step)
        self.create_timer(1.0 / graph.PIVOT_COMMAND_RATE, self._send_command)
        self.create_timer(0.1, self._publish_state)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_state()
        self.get_logger().info(f'pivot_sequencer ready in {self.seq.state.name} (current '
                               f'limit {self._config.current_limit:g} A)')

    def _configure(self, v: dict) -> str | None:
        if getattr(self, 'seq', None) is not None and self.seq.busy:
            return 'refused while a switch is in progress'
        try:
            phys = mosts_params.from_node_values(v)
            cfg = SequencerConfig(**{k: float(v[k]) for k in (
                'stopped_speed', 'refuse_speed', 'stop_settle_time', 'stop_timeout',
                'switch_timeout', 'confirm_timeout', 'end_stop_blanking', 'feedback_timeout')},
                current_limit=phys.pivot.current_limit)
        except ValueError as exc:
            return str(exc)
        if cfg.switch_timeout <= phys.pivot.switch_time:
            return (f'switch_timeout {cfg.switch_timeout} s must exceed pivot.switch_time '
                    f'{phys.pivot.switch_time} s')
        self._gear = phys.vehicle.wheel_gear_ratio
        self._config, self._v = cfg, v
        if getattr(self, 'seq', None) is not None:
            self.seq.config = cfg
        return None

    # -- inputs ------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_joints(self, msg: JointState) -> None:
        try:
            left = msg.velocity[msg.name.index(_LEFT)]
            right = msg.velocity[msg.name.index(_RIGHT)]
        except (ValueError, IndexError):
            return
        reason = self.seq.observe_wheels(self._now(), left * self._gear, right * self._gear)
        if reason:
            self.get_logger().warning(f'joint_states: {reason}', throttle_duration_sec=1.0)

    def _on_switch(self, msg: PivotSwitchState) -> None:
        reason = self.seq.observe_switch(SwitchFeedback(
            self._now(), int(msg.mode), bool(msg.motor_on), int(msg.motor_direction),
            float(msg.motor_current), bool(msg.end_stop)))
        if reason:
            self.get_logger().warning(f'pivot_switch/state: {reason}', throttle_duration_sec=1.0)

    def _on_odom(self, msg: Odometry) -> None:
        q = msg.pose.pose.orientation
        y = yaw_of_quaternion(q.x, q.y, q.z, q.w)
        if math.isfinite(y):
            self._yaw = y if self._yaw_raw is None else self._yaw + wrap_angle(y - self._yaw_raw)
            self._yaw_raw = y

    # -- the machine -------------------------------------------------------------------
    def _step(self) -> None:
        old = self.seq.direction
        if self._waiters and any(gh.is_cancel_requested for gh, _ in self._waiters):
            self.seq.cancel(self._now())
        out = self.seq.step(self._now())
        if out.event is not None:
            log = self.get_logger()
            text = f'switch to {out.event.target.upper()}: {out.event.message}'
            log.info(text) if out.event.success else log.error(text)
            for _, fut in self._waiters:
                if not fut.done():
                    fut.set_result(out.event)
            self._waiters = []
        elif self._waiters:
            self._feedback()
        if out.direction != old:
            self._send_command()
        if out.changed:
            self._publish_state()

    def _feedback(self) -> None:
        fb = SwitchMode.Feedback()
        fb.state, fb.state_name = int(self.seq.state), self.seq.state.name
        last = self.seq.last_switch
        fb.motor_current = float(last.motor_current) if last is not None else math.nan
        for gh, _ in self._waiters:
            gh.publish_feedback(fb)

    def _send_command(self) -> None:
        msg = PivotSwitchCommand(direction=int(self.seq.direction))
        msg.header.stamp = self.get_clock().now().to_msg()
        self._cmd_pub.publish(msg)

    def _publish_state(self) -> None:
        msg = PivotState(state=int(self.seq.state), state_name=self.seq.state.name,
                         detail=self.seq.detail)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._state_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        now = self._now()
        seq = self.seq
        wheel = seq.wheel_speed(now)
        if seq.state == SeqState.FAULT:
            level, message = 'error', f'FAULT: {seq.detail}'
        elif wheel is None or not seq.switch_fresh(now):
            level, message = 'warn', 'stale input: ' + ', '.join(
                n for n, ok in ((graph.JOINT_STATES.name, wheel is not None),
                                (graph.PIVOT_SWITCH_STATE.name, seq.switch_fresh(now))) if not ok)
        else:
            level, message = 'ok', seq.state.name
        publish_status(self, self._diag_pub, 'pivot_sequencer', 'mosts', level, message, [
            ('state', seq.state.name), ('detail', seq.detail),
            ('max_output_speed', 'nan' if wheel is None else f'{wheel:.3f}')])

    # -- switch_mode -------------------------------------------------------------------
    @staticmethod
    def _target(goal) -> str:
        return 'pivot' if goal.target_mode == SwitchMode.Goal.MODE_PIVOT else 'drive'

    def _goal_switch(self, goal) -> GoalResponse:
        if goal.target_mode not in (SwitchMode.Goal.MODE_DRIVE, SwitchMode.Goal.MODE_PIVOT):
            self.get_logger().warning(f'switch_mode: unknown target_mode {goal.target_mode}')
            return GoalResponse.REJECT
        if self._stopping or (self.seq.busy and self.seq.target != self._target(goal)):
            self.get_logger().warning(f'switch_mode: busy ({self.seq.state.name}): rejected')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_switch(self, goal_handle):
        target = self._target(goal_handle.request)
        result = SwitchMode.Result()
        last = self.seq.last_switch
        result.mode = int(last.mode) if last is not None else PivotSwitchState.MODE_UNKNOWN
        if not self.seq.busy:            # else: joins the switch already running
            decision = self.seq.request(target, self._now())
            if not decision.accepted:
                self.get_logger().warning(f'switch_mode to {target.upper()} refused: '
                                          f'{decision.reason}')
                result.success, result.message = False, decision.reason
                goal_handle.abort()
                return result
            self._publish_state()
        fut = Future()
        self._waiters.append((goal_handle, fut))
        event = await fut
        if event is None:
            result.success, result.message = False, 'shutting down'
            goal_handle.abort()
            return result
        result.success, result.message = event.success, event.message
        result.mode, result.duration = int(event.mode), float(event.duration)
        _finish(goal_handle, event.success)
        return result

    # -- pivot -------------------------------------------------------------------------
    def _goal_pivot(self, goal) -> GoalResponse:
        a = goal.angle
        if not math.isfinite(a) or a == 0.0 or abs(a) > 2 * math.pi:
            self.get_logger().warning(f'pivot: angle {a} rejected (finite, non-zero, '
                                      '|angle| <= 2 pi)')
            return GoalResponse.REJECT
        if self._stopping or self._pivot_goal is not None or self._waiters or self.seq.busy:
            self.get_logger().warning('pivot: busy, second goal rejected')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_pivot(self, goal_handle):
        result = Pivot.Result(angle=math.nan)
        self._pivot_goal = goal_handle
        try:
            angle = float(goal_handle.request.angle)
            try:
                text = one_pivot_mission(angle, max_speed=float(self._v['pivot_max_speed']),
                                         name=f'pivot {math.degrees(angle):+.1f} deg')
            except MissionError as exc:
                result.success, result.message = False, str(exc)
                goal_handle.abort()
                return result
            timeout = float(self._v['server_timeout'])
            if not await wait_until(self, self._missions.server_is_ready, timeout):
                result.success = False
                result.message = 'follow_mission server (variator_planner) not available'
                goal_handle.abort()
                return result
            yaw0 = self._yaw

            def on_feedback(msg):
                f = Pivot.Feedback(state=int(self.seq.state), state_name=self.seq.state.name,
                                   progress=float(msg.feedback.segment_progress))
                goal_handle.publish_feedback(f)
            gh = await self._missions.send_goal_async(FollowMission.Goal(mission_yaml=text),
                                                      feedback_callback=on_feedback)
            if not gh.accepted:
                result.success = False
                result.message = 'follow_mission rejected the pivot mission (busy?)'
                goal_handle.abort()
                return result
            res_fut = gh.get_result_async()
            # 1.0e9 s: no deadline (wait_until needs a finite one)
            await wait_until(self, lambda: res_fut.done() or goal_handle.is_cancel_requested
                             or self._stopping, 1.0e9)
            if not res_fut.done():       # cancelled (or shutting down): stop the mission
                gh.cancel_goal_async()
                if not self._stopping:
                    await wait_until(self, lambda: res_fut.done() or self._stopping, 10.0)
            if not res_fut.done():
                result.success, result.message = False, 'shutting down'
                goal_handle.abort()
                return result
            res = res_fut.result()
            yaw1 = self._yaw
            if yaw0 is not None and yaw1 is not None:
                result.angle = float(yaw1 - yaw0)
            result.success = bool(res.result.success)
            result.message = res.result.message + (
                '' if math.isfinite(result.angle) else ' (no odom: achieved angle unknown)')
            _finish(goal_handle, result.success)
            return result
        finally:
            self._pivot_goal = None

    # -- safe stop (scvt_ros.spin) ---------------------------------------------------------
    def safe_stop(self) -> None:
        """Ctrl-C: switch motor OFF; running goals end (aborted: 'shutting down')."""
        self._stopping = True
        self.seq.cancel(self._now())     # mid-swing: FAULT, motor OFF
        self._send_command()
        for _, fut in self._waiters:
            if not fut.done():
                fut.set_result(None)
        self._waiters = []

    def stopped(self) -> bool:
        return not self._waiters and self._pivot_goal is None


def main(args=None):
    return run_node(PivotSequencerNode, 'pivot_sequencer', args)


if __name__ == '__main__':
    main()
