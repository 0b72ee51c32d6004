"""pivot_sequencer: swings the pivot switch (paper §5.1) and turns the robot in place.

Thin ROS shell around scvt_core.sequencer.PivotSequencer (the state machine, pure).

Subscribes  scvt/state (ScvtState, sensor data): output speeds (wheels stopped?)
            pivot_switch/state (PivotSwitchState, sensor data): mode, current, end stop
            odom (nav_msgs/Odometry, sensor data): heading for the `pivot` result
Publishes   pivot_switch/command (PivotSwitchCommand, reliable depth 10) at 20 Hz
            (TO_PIVOT / TO_DRIVE only during a swing, OFF otherwise: the safe state)
            pivot_sequencer/state (PivotState, reliable transient-local depth 1) on every
            change and at 10 Hz; /diagnostics (1 Hz)
Actions     switch_mode (scvt_msgs/SwitchMode, server; used by the variator planner)
            pivot (scvt_msgs/Pivot, server): sends a one-pivot mission to the planner's
            follow_mission (client) and reports the heading change from odom.
A second goal while one runs is rejected (not queued). MultiThreadedExecutor with
reentrant groups: a `pivot` goal waits on follow_mission, whose pivot segment calls
switch_mode back on this node.
"""
from __future__ import annotations

import math
import threading
import time

import rclpy
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from scvt_msgs.action import FollowMission, Pivot, SwitchMode
from scvt_msgs.msg import PivotState, PivotSwitchCommand, PivotSwitchState, ScvtState

from scvt_core import params as mosts_params
from scvt_core.mission import MissionError, one_pivot_mission
from scvt_core.sequencer import PivotSequencer, SeqState, SequencerConfig, SwitchFeedback
from scvt_ros.drain import DRAINED_SENSOR_QOS, LATEST_SENSOR_QOS, Drain
from scvt_ros.goal_sender import GoalSender
from scvt_ros.parameters import descriptor
from scvt_ros.spin import run_node

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# ranges of the signed physical parameters (values are checked by params.from_flat)
SIGNED_RANGES = {'scvt.variator_angle_min': (-math.pi / 2, 0.0),
                 'scvt.variator_angle_max': (0.0, math.pi / 2),
                 'vehicle.road_grade': (-math.pi / 2, math.pi / 2)}

# name: (default, description, (lo, hi) or None)
NODE_PARAMETERS = {
    'stopped_speed': (0.5, '|output speed| below which the wheels count as stopped [rad/s]',
                      (0.0, 100.0)),
    'refuse_speed': (5.0, 'switch requests are refused while an output turns faster [rad/s]',
                     (0.0, 1000.0)),
    'stop_settle_time': (0.05, 'the wheels must stay stopped this long before the swing [s]',
                         (0.0, 10.0)),
    'stop_timeout': (3.0, 'give up when the wheels have not stopped within this long [s]',
                     (0.01, 60.0)),
    'switch_timeout': (4.0, 'FAULT when the switch current has not crossed the limit '
                            'within this long (2 x pivot.switch_time) [s]', (0.01, 60.0)),
    'end_stop_blanking': (0.2, 'end-stop samples in the first part of a swing are ignored '
                               '(motor inrush current, the previous end stop\'s flag) [s]',
                          (0.0, 10.0)),
    'confirm_timeout': (0.5, 'FAULT when the switch does not report the target mode this '
                             'long after the end stop [s]', (0.01, 10.0)),
    'feedback_timeout': (0.5, 'scvt/state and pivot_switch/state older than this are stale '
                              '[s]', (0.01, 10.0)),
    'command_rate': (20.0, 'pivot_switch/command re-send rate [Hz]', (1.0, 1000.0)),
    'step_rate': (100.0, 'state machine rate [Hz]', (1.0, 1000.0)),
    'state_rate': (10.0, 'pivot_sequencer/state re-publish rate [Hz]', (0.1, 100.0)),
    'pivot_max_speed': (0.6, 'rim speed limit of the turn the `pivot` action plans [m/s]',
                        (0.01, 10.0)),
    'server_timeout': (5.0, 'how long the `pivot` action waits for follow_mission [s]',
                       (0.1, 60.0)),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', (0.1, 60.0)),
}


def declare_physical(node: Node) -> list:
    """Declare every physical parameter with its dotted name (config/mosts.yaml)."""
    defaults = mosts_params.flatten(mosts_params.load_parameters())
    for name in sorted(defaults):
        node.declare_parameter(name, defaults[name], descriptor(
            name, defaults[name], f'physical parameter {name} [SI] (config/mosts.yaml)',
            SIGNED_RANGES.get(name, (0.0, 1.0e12))))
    return sorted(defaults)


def declare_node_parameters(node: Node, table: dict) -> None:
    for name, (default, desc, rng) in table.items():
        node.declare_parameter(name, default, descriptor(name, default, desc, rng))


def check_numbers(values: dict, table: dict) -> str | None:
    """Reason if a numeric node parameter is not finite or out of its range."""
    for name, (default, _, rng) in table.items():
        if name not in values or isinstance(default, (bool, str)):
            continue
        x = values[name]
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            return f'{name} must be a finite number, got {x!r}'
        if rng is not None and not rng[0] <= x <= rng[1]:
            return f'{name} must be within [{rng[0]}, {rng[1]}], got {x}'
    return None


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class PivotSequencerNode(Node):

    def __init__(self):
        super().__init__('pivot_sequencer')
        self._lock = threading.RLock()
        self._phys_names = declare_physical(self)
        declare_node_parameters(self, NODE_PARAMETERS)
        values = {n: self.get_parameter(n).value
                  for n in self._phys_names + list(NODE_PARAMETERS)}
        reason = self._configure(values)
        if reason:
            raise ValueError(f'invalid parameters: {reason}')
        self.seq = PivotSequencer(self._config)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._events: list = []
        self._event_cv = threading.Condition(self._lock)
        self._switch_goal_active = False
        self._pivot_goal_active = False
        self._stopping = threading.Event()      # set by begin_shutdown (Ctrl-C)
        self._last_switch: PivotSwitchState | None = None
        self._yaw = None               # unwrapped heading from odom
        self._yaw_raw = None
        self._odom_time = None
        self._warned = {}

        timer_group = MutuallyExclusiveCallbackGroup()
        action_group = ReentrantCallbackGroup()
        self._cmd_pub = self.create_publisher(PivotSwitchCommand, 'pivot_switch/command',
                                              RELIABLE)
        self._state_pub = self.create_publisher(PivotState, 'pivot_sequencer/state', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # the 1 kHz state stream is taken in batches by the 100 Hz step (drain.py)
        self._rx = Drain(self)
        self._rx.subscribe(ScvtState, 'scvt/state', self._on_scvt, LATEST_SENSOR_QOS)
        self._rx.subscribe(PivotSwitchState, 'pivot_switch/state', self._on_switch,
                           DRAINED_SENSOR_QOS)
        self._rx.subscribe(Odometry, 'odom', self._on_odom, DRAINED_SENSOR_QOS)
        self._switch_server = ActionServer(
            self, SwitchMode, 'switch_mode', execute_callback=self._execute_switch,
            goal_callback=self._goal_switch, cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=action_group)
        self._pivot_server = ActionServer(
            self, Pivot, 'pivot', execute_callback=self._execute_pivot,
            goal_callback=self._goal_pivot, cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=action_group)
        # goals go out through a GoalSender (goal_sender.py: rclpy's send_goal_async is
        # not safe from the execute callback's thread)
        self._mission_sender = GoalSender(self, FollowMission, 'follow_mission')
        self._mission_client = self._mission_sender.client
        self._step_timer = self.create_timer(1.0 / self._step_rate, self._step,
                                             callback_group=timer_group)
        self._cmd_timer = self.create_timer(1.0 / self._command_rate, self._send_command,
                                            callback_group=timer_group)
        self._state_timer = self.create_timer(1.0 / self._state_rate, self._publish_state,
                                              callback_group=timer_group)
        self._diag_timer = self.create_timer(self._diag_period, self._publish_diagnostics,
                                             callback_group=timer_group)
        self._publish_state()
        self.get_logger().info(f'pivot_sequencer ready in {self.seq.state.name} '
                               f'(current limit {self._config.current_limit:g} A)')

    # -- parameters --------------------------------------------------------------------
    def _configure(self, v: dict) -> str | None:
        try:
            phys = mosts_params.from_flat({n: v[n] for n in self._phys_names})
        except mosts_params.ParameterError as exc:
            return str(exc)
        reason = check_numbers(v, NODE_PARAMETERS)
        if reason:
            return reason
        try:
            cfg = SequencerConfig(
                stopped_speed=float(v['stopped_speed']), refuse_speed=float(v['refuse_speed']),
                stop_settle_time=max(1e-6, float(v['stop_settle_time'])),
                stop_timeout=float(v['stop_timeout']),
                switch_timeout=float(v['switch_timeout']),
                confirm_timeout=float(v['confirm_timeout']),
                end_stop_blanking=max(1e-6, float(v['end_stop_blanking'])),
                feedback_timeout=float(v['feedback_timeout']),
                current_limit=phys.pivot.current_limit)
        except ValueError as exc:
            return str(exc)
        if cfg.switch_timeout <= phys.pivot.switch_time:
            return (f'switch_timeout {cfg.switch_timeout} s must exceed pivot.switch_time '
                    f'{phys.pivot.switch_time} s')
        self._phys, self._config = phys, cfg
        self._command_rate = float(v['command_rate'])
        self._step_rate = float(v['step_rate'])
        self._state_rate = float(v['state_rate'])
        self._pivot_max_speed = float(v['pivot_max_speed'])
        self._server_timeout = float(v['server_timeout'])
        self._diag_period = float(v['diagnostics_period'])
        return None

    def _on_set_parameters(self, changes):
        values = {n: self.get_parameter(n).value
                  for n in self._phys_names + list(NODE_PARAMETERS)}
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        with self._lock:
            if self.seq.busy:
                return SetParametersResult(successful=False,
                                           reason='refused while a switch is in progress')
            old_rates = (self._command_rate, self._step_rate, self._state_rate,
                         self._diag_period)
            reason = self._configure(values)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            self.seq.config = self._config
            if old_rates != (self._command_rate, self._step_rate, self._state_rate,
                             self._diag_period):
                self._step_timer.timer_period_ns = int(1e9 / self._step_rate)
                self._cmd_timer.timer_period_ns = int(1e9 / self._command_rate)
                self._state_timer.timer_period_ns = int(1e9 / self._state_rate)
                self._diag_timer.timer_period_ns = int(1e9 * self._diag_period)
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, key: str, text: str, period: float = 1.0):
        t = time.monotonic()
        if t - self._warned.get(key, -1e9) >= period:
            self._warned[key] = t
            self.get_logger().warning(text)

    def _on_scvt(self, msg: ScvtState):
        with self._lock:
            reason = self.seq.observe_wheels(self._now(), msg.left_output_speed,
                                             msg.right_output_speed)
        if reason:
            self._warn('scvt', f'scvt/state: {reason}')

    def _on_switch(self, msg: PivotSwitchState):
        fb = SwitchFeedback(self._now(), int(msg.mode), bool(msg.motor_on),
                            int(msg.motor_direction), float(msg.motor_current),
                            bool(msg.end_stop))
        with self._lock:
            reason = self.seq.observe_switch(fb)
            if reason is None:
                self._last_switch = msg
        if reason:
            self._warn('switch', f'pivot_switch/state: {reason}')

    def _on_odom(self, msg: Odometry):
        y = yaw_of(msg.pose.pose.orientation)
        if not math.isfinite(y):
            return
        with self._lock:
            if self._yaw_raw is None:
                self._yaw = y
            else:
                self._yaw += wrap(y - self._yaw_raw)
            self._yaw_raw = y
            self._odom_time = self._now()

    # -- the machine -------------------------------------------------------------------
    def _step(self):
        self._rx.drain()
        with self._lock:
            old_dir = self.seq.direction
            out = self.seq.step(self._now())
            if out.event is not None:
                self._events.append(out.event)
                self._event_cv.notify_all()
                text = f'switch to {out.event.target.upper()}: {out.event.message}'
                # (one call site per severity: rclpy refuses a severity change per site)
                if out.event.success:
                    self.get_logger().info(text)
                else:
                    self.get_logger().error(text)
            changed = out.changed
        if out.direction != old_dir:
            self._send_command()
        if changed:
            self._publish_state()

    def _send_command(self):
        msg = PivotSwitchCommand()
        msg.header.stamp = self.get_clock().now().to_msg()
        with self._lock:
            msg.direction = int(self.seq.direction)
        self._cmd_pub.publish(msg)

    def _publish_state(self):
        msg = PivotState()
        msg.header.stamp = self.get_clock().now().to_msg()
        with self._lock:
            msg.state = int(self.seq.state)
            msg.state_name = self.seq.state.name
            msg.detail = self.seq.detail
        self._state_pub.publish(msg)

    def _publish_diagnostics(self):
        now = self._now()
        with self._lock:
            state, detail = self.seq.state, self.seq.detail
            wheel = self.seq.wheel_speed(now)
            fresh_switch = (self.seq._switch is not None
                            and now - self.seq._switch.stamp <= self._config.feedback_timeout)
        ds = DiagnosticStatus(name='pivot_sequencer', hardware_id='mosts')
        if state == SeqState.FAULT:
            ds.level, ds.message = DiagnosticStatus.ERROR, f'FAULT: {detail}'
        elif wheel is None or not fresh_switch:
            ds.level = DiagnosticStatus.WARN
            ds.message = 'stale input: ' + ', '.join(
                n for n, ok in (('scvt/state', wheel is not None),
                                ('pivot_switch/state', fresh_switch)) if not ok)
        else:
            ds.level, ds.message = DiagnosticStatus.OK, state.name
        ds.values = [KeyValue(key='state', value=state.name), KeyValue(key='detail', value=detail),
                     KeyValue(key='max_output_speed',
                              value='nan' if wheel is None else f'{wheel:.3f}')]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ds]
        self._diag_pub.publish(arr)

    # -- switch_mode -------------------------------------------------------------------
    def _goal_switch(self, goal):
        with self._lock:
            if goal.target_mode not in (SwitchMode.Goal.MODE_DRIVE, SwitchMode.Goal.MODE_PIVOT):
                self.get_logger().warning(f'switch_mode: unknown target_mode '
                                          f'{goal.target_mode}: rejected')
                return GoalResponse.REJECT
            if self._switch_goal_active or self.seq.busy:
                self.get_logger().warning(
                    f'switch_mode: busy ({self.seq.state.name}): second goal rejected')
                return GoalResponse.REJECT
            self._switch_goal_active = True
        return GoalResponse.ACCEPT

    def _execute_switch(self, goal_handle):
        target = 'pivot' if goal_handle.request.target_mode == SwitchMode.Goal.MODE_PIVOT \
            else 'drive'
        result = SwitchMode.Result()
        t0 = self._now()
        try:
            with self._lock:
                self._events.clear()
                decision = self.seq.request(target, self._now())
            if not decision.accepted:
                self.get_logger().warning(f'switch_mode to {target.upper()} refused: '
                                          f'{decision.reason}')
                result.success, result.message = False, decision.reason
                result.mode = self._switch_mode()
                goal_handle.abort()
                return result
            self._publish_state()
            ev = None
            fb = SwitchMode.Feedback()
            last_fb = 0.0
            while rclpy.ok() and not self._stopping.is_set():
                with self._lock:
                    if self._events:
                        ev = self._events.pop(0)
                        break
                    if goal_handle.is_cancel_requested:
                        self.seq.cancel(self._now())
                    self._event_cv.wait(0.05)
                    state = self.seq.state
                    current = (self._last_switch.motor_current if self._last_switch is not None
                               else math.nan)
                if time.monotonic() - last_fb >= 0.1:
                    last_fb = time.monotonic()
                    fb.state, fb.state_name = int(state), state.name
                    fb.elapsed = self._now() - t0
                    fb.motor_current = float(current)
                    goal_handle.publish_feedback(fb)
            if ev is None:
                result.success, result.message = False, 'shutting down'
                goal_handle.abort()
                return result
            result.success, result.message = ev.success, ev.message
            result.mode = int(ev.mode)
            result.duration = float(ev.duration)
            _finish(goal_handle, ev.success)
            return result
        finally:
            with self._lock:
                self._switch_goal_active = False
            self._publish_state()

    def _switch_mode(self) -> int:
        with self._lock:
            return int(self._last_switch.mode) if self._last_switch is not None \
                else PivotSwitchState.MODE_UNKNOWN

    # -- pivot -------------------------------------------------------------------------
    def _goal_pivot(self, goal):
        a = goal.angle
        if not math.isfinite(a) or a == 0.0 or abs(a) > 2 * math.pi:
            self.get_logger().warning(f'pivot: angle {a} rejected (finite, non-zero, '
                                      '|angle| <= 2 pi)')
            return GoalResponse.REJECT
        with self._lock:
            if self._pivot_goal_active or self._switch_goal_active or self.seq.busy:
                self.get_logger().warning('pivot: busy, second goal rejected')
                return GoalResponse.REJECT
            self._pivot_goal_active = True
        return GoalResponse.ACCEPT

    def _execute_pivot(self, goal_handle):
        result = Pivot.Result()
        angle = float(goal_handle.request.angle)
        try:
            try:
                text = one_pivot_mission(angle, max_speed=self._pivot_max_speed,
                                         name=f'pivot {math.degrees(angle):+.1f} deg')
            except MissionError as exc:
                result.success, result.message, result.angle = False, str(exc), math.nan
                goal_handle.abort()
                return result
            if not self._mission_client.wait_for_server(timeout_sec=self._server_timeout):
                result.success, result.angle = False, math.nan
                result.message = 'follow_mission server (variator_planner) not available'
                goal_handle.abort()
                return result
            with self._lock:
                yaw0 = self._yaw
            done = threading.Event()
            box = {}

            def on_feedback(msg):
                f = Pivot.Feedback()
                with self._lock:
                    f.state, f.state_name = int(self.seq.state), self.seq.state.name
                f.progress = float(msg.feedback.segment_progress)
                goal_handle.publish_feedback(f)

            fm_goal = FollowMission.Goal(mission_file='', mission_yaml=text)
            self._mission_sender.send(
                fm_goal, lambda fut: (box.__setitem__('gh', fut.result()), done.set()),
                feedback_callback=on_feedback)
            if not done.wait(self._server_timeout):
                result.success, result.message, result.angle = False, \
                    'follow_mission did not answer', math.nan
                goal_handle.abort()
                return result
            gh = box['gh']
            if not gh.accepted:
                result.success, result.angle = False, math.nan
                result.message = 'follow_mission rejected the pivot mission (busy?)'
                goal_handle.abort()
                return result
            done.clear()
            res_future = gh.get_result_async()
            res_future.add_done_callback(lambda fut: (box.__setitem__('res', fut.result()),
                                                      done.set()))
            cancel_sent = False
            while rclpy.ok() and not self._stopping.is_set() and not done.wait(0.05):
                if goal_handle.is_cancel_requested and not cancel_sent:
                    gh.cancel_goal_async()
                    cancel_sent = True
            if 'res' not in box:
                result.success, result.message, result.angle = False, 'shutting down', math.nan
                goal_handle.abort()
                return result
            res = box['res']
            with self._lock:
                yaw1 = self._yaw
            achieved = (yaw1 - yaw0) if (yaw0 is not None and yaw1 is not None) else math.nan
            result.angle = float(achieved)
            result.success = bool(res.result.success) and res.status == GoalStatus.STATUS_SUCCEEDED
            result.message = res.result.message + (
                '' if math.isfinite(achieved) else ' (no odom: achieved angle unknown)')
            _finish(goal_handle, result.success)
            return result
        finally:
            with self._lock:
                self._pivot_goal_active = False

    # -- shutdown (scvt_ros.spin) ----------------------------------------------
    def begin_shutdown(self) -> None:
        """Ctrl-C: switch motor OFF, running goals end (aborted: 'shutting down')."""
        self._stopping.set()
        self._switch_off()

    def goals_active(self) -> bool:
        with self._lock:
            return self._switch_goal_active or self._pivot_goal_active

    def _switch_off(self) -> None:
        try:
            with self._lock:
                self.seq.direction = 0
            self._send_command()          # leave the switch motor OFF
        except Exception:  # noqa: BLE001 - context may already be shut down
            pass

    def destroy_node(self):
        if not self._stopping.is_set():   # begin_shutdown has sent it already
            self._switch_off()
        super().destroy_node()


def _finish(goal_handle, success: bool) -> None:
    """End an action goal: succeeded, else canceled if a cancel was asked, else aborted."""
    if success:
        goal_handle.succeed()
    elif goal_handle.is_cancel_requested:
        goal_handle.canceled()
    else:
        goal_handle.abort()


def main(args=None):
    # MultiThreadedExecutor: the pivot goal waits for the nested switch_mode goal
    return run_node(PivotSequencerNode, 'pivot_sequencer', args, threads=4)


if __name__ == '__main__':
    main()
