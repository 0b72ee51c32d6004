"""variator_planner: follows a mission by planning the variator angle (paper §5.3).

Thin ROS shell around scvt_core.mission / scvt_core.planner (pure): the mission is
planned (plan_mission: wheel-speed profile with sine ramps, limits checked), then run by
a MissionRunner on the node clock (use_sim_time works): every tick theta_d, theta_dot_d,
theta_ddot_d are re-planned from the MEASURED motor speed (eq. 1 inverted, computed-torque
motor prediction: 12 V, load torque, equivalent inertia).

Subscribes  motor/state (MotorState, sensor data): motor speed (and e_a, i_a for energy)
            scvt/state (ScvtState, sensor data): input_speed (speed_source: scvt)
Publishes   scvt/shift_reference (ShiftReference, reliable depth 10): MODE_TRACK while
            driving or turning, MODE_REGULATE theta = 0 when idle, at neutral or switching
            mission/state (MissionState, reliable transient-local depth 1): on change, 10 Hz
            /diagnostics (1 Hz)
Action      follow_mission (scvt_msgs/FollowMission, server): feedback segment, progress,
            distance, energy (E = integral |e_a i_a| dt over motor/state, scvt_core.energy);
            cancel ramps the wheels to a stop (sine-shaped) and ends at neutral; a second
            goal while one runs is rejected.
Client      switch_mode (scvt_msgs/SwitchMode) of the pivot_sequencer, at each switch period.
"""
from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import rclpy
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from scvt_msgs.action import FollowMission, SwitchMode
from scvt_msgs.msg import MissionState, MotorState, PivotState, ScvtState, ShiftReference
from sensor_msgs.msg import JointState

from scvt_core import params as mosts_params
from scvt_core.energy import integrate_energy
from scvt_core.mission import MissionError, default_missions_dir, load_mission
from scvt_core.planner import MissionRunner, MotorSpeedPredictor, plan_mission
from scvt_ros.drain import DRAINED_SENSOR_QOS, LATEST_SENSOR_QOS, Drain
from scvt_ros.goal_sender import GoalSender
from .pivot_sequencer import (LATCHED, RELIABLE, check_numbers, declare_node_parameters,
                              declare_physical)
from scvt_ros.spin import run_node

SPEED_SOURCES = ('motor', 'scvt')
LOAD_MODELS = ('paper', 'rolling')

NODE_PARAMETERS = {
    'rate': (1000.0, 'reference rate while a mission runs [Hz] (node clock)', (1.0, 5000.0)),
    'idle_rate': (20.0, 'MODE_REGULATE theta = 0 re-send rate when idle [Hz]', (0.1, 1000.0)),
    'state_rate': (10.0, 'mission/state re-publish rate [Hz]', (0.1, 100.0)),
    'feedback_rate': (10.0, 'follow_mission feedback rate [Hz]', (0.1, 100.0)),
    'motor_timeout': (0.2, 'a running mission stops (ramp to neutral) when the motor speed '
                           'is older than this [s]', (0.001, 10.0)),
    'motor_speed_filter_time': (0.02, 'first-order filter of the measured motor speed [s]',
                                (0.0, 1.0)),
    'stop_accel': (1.5, 'rim deceleration of the cancel / fault ramp to a stop [m/s^2]',
                   (0.01, 20.0)),
    'switch_wait_timeout': (3.0, 'fail when the pivot switch has not confirmed this long '
                                 'after the planned switch period [s]', (0.0, 60.0)),
    'switch_settle': (0.05, 'switch_mode is requested once the wheels have been settled '
                            '(slow, within tolerance) this long without a break [s]',
                      (0.0, 10.0)),
    'server_timeout': (5.0, 'wait for the switch_mode server [s]', (0.0, 60.0)),
    'position_gain': (2.0, 'wheel-rotation feedback: reference wheel speed = plan + gain * '
                           '(planned - measured rotation in the current run or turn) [1/s]; '
                           '0 = pure feed-forward', (0.0, 50.0)),
    'max_correction': (0.25, 'limit of that correction as a fraction of the segment\'s peak '
                             'wheel speed [-]', (0.0, 1.0)),
    'position_tolerance': (0.05, 'a pivot switch waits until the straight run before it is '
                                 'within this wheel rotation of the plan [rad]', (0.0, 10.0)),
    'heading_tolerance': (0.008, '...and until the turn before it is within this heading of '
                                 'the plan [rad]', (0.0, 1.0)),
    'max_position_error': (10.0, 'stop the mission (as a cancel) when the wheels are more '
                                 'than this rotation past the plan of a run or turn: a '
                                 'runaway guard, not a tolerance [rad]', (0.1, 1000.0)),
    'closing_integral_gain': (1.0, 'integral gain of that correction while a run or turn '
                                   'is closed in the switch period after it, wheels nearly '
                                   'standing (a dead band of the drive) [1/s^2]; 0 = P only',
                              (0.0, 100.0)),
    'switch_speed': (0.5, 'request a pivot switch only when both output shafts turn slower '
                          'than this [rad/s] (below the sequencer\'s refusal threshold)',
                     (0.0, 100.0)),
    'speed_source': ('motor', "measured motor speed from 'motor' (motor/state speed) or "
                              "'scvt' (scvt/state input_speed)", None),
    'load_model': ('paper', "load model of the motor-speed predictor: 'paper' (2.5215 Nm) "
                            "or 'rolling'", None),
    'predictor_friction': (False, 'include motor.friction_torque in the motor-speed '
                                  'prediction (the paper\'s simulation has none)', None),
    'require_drive_mode': (True, 'start a mission only when pivot_sequencer/state says DRIVE '
                                 '(a robot left in pivot mode would turn instead of driving)',
                           None),
    'missions_dir': ('', 'directory for relative mission_file names (default: '
                         'config/missions)', None),
    'energy_max_gap': (0.05, 'motor/state gaps longer than this are not bridged in the '
                             'energy integral [s] (scvt_core.energy)', (0.001, 10.0)),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', (0.1, 60.0)),
}

SEGMENT_TYPES = {'straight': MissionState.SEGMENT_STRAIGHT,
                 'wait': MissionState.SEGMENT_STRAIGHT,        # standing still in drive mode
                 'switch_to_pivot': MissionState.SEGMENT_SWITCH_TO_PIVOT,
                 'pivot': MissionState.SEGMENT_PIVOT,
                 'switch_to_drive': MissionState.SEGMENT_SWITCH_TO_DRIVE,
                 'stopping': MissionState.SEGMENT_STOPPING}
_TRACKED = ('straight', 'pivot', 'stopping')


class VariatorPlanner(Node):

    def __init__(self):
        super().__init__('variator_planner')
        self._lock = threading.RLock()
        self._phys_names = declare_physical(self)
        declare_node_parameters(self, NODE_PARAMETERS)
        reason = self._configure(self._values())
        if reason:
            raise ValueError(f'invalid parameters: {reason}')
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._runner: MissionRunner | None = None
        self._plan = None
        self._goal_reserved = False
        self._stopping = threading.Event()      # set by begin_shutdown (Ctrl-C)
        self._last_out = None
        self._final_state = None        # (segment_type, label) after a mission ended
        self._state_key = None
        self._energy = 0.0
        self._energy_buf: list = []
        self._energy_last = None
        self._energy_gaps = 0
        self._motor_seen = None         # steady time of the last valid speed
        self._warned = {}
        self._stats = {'ticks': 0, 'max_gap': 0.0, 'last_tick': None}

        sensor_group = MutuallyExclusiveCallbackGroup()
        timer_group = MutuallyExclusiveCallbackGroup()
        action_group = ReentrantCallbackGroup()
        self._ref_pub = self.create_publisher(ShiftReference, 'scvt/shift_reference', RELIABLE)
        self._state_pub = self.create_publisher(MissionState, 'mission/state', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # the 1 kHz streams are taken in batches at every tick (drain.py)
        self._rx = Drain(self)
        self._rx.subscribe(MotorState, 'motor/state', self._on_motor, DRAINED_SENSOR_QOS)
        self._rx.subscribe(ScvtState, 'scvt/state', self._on_scvt, LATEST_SENSOR_QOS)
        self._rx.subscribe(JointState, 'joint_states', self._on_joints, DRAINED_SENSOR_QOS)
        self._pivot_state = None
        self.create_subscription(PivotState, 'pivot_sequencer/state', self._on_pivot_state,
                                 LATCHED, callback_group=sensor_group)
        self._server = ActionServer(self, FollowMission, 'follow_mission',
                                    execute_callback=self._execute, goal_callback=self._goal,
                                    cancel_callback=lambda _: CancelResponse.ACCEPT,
                                    callback_group=action_group)
        # goals go out through a GoalSender (goal_sender.py: rclpy's send_goal_async is
        # not safe from the worker thread that waits for the server)
        self._switch_sender = GoalSender(self, SwitchMode, 'switch_mode')
        self._switch_client = self._switch_sender.client
        # the loop runs at `rate` while a mission runs and at `idle_rate` otherwise
        self._timer = self.create_timer(1.0 / self._idle_rate, self._tick,
                                        callback_group=timer_group)
        self._state_timer = self.create_timer(1.0 / self._state_rate, self._publish_state,
                                              callback_group=timer_group)
        self._diag_timer = self.create_timer(self._diag_period, self._publish_diagnostics,
                                             callback_group=timer_group)
        self._omega = None              # (node time, speed) of the last valid measurement
        self._publish_state()
        self.get_logger().info(f'variator_planner ready ({self._rate:g} Hz, speed from '
                               f'{self._speed_source}/state)')

    # -- parameters --------------------------------------------------------------------
    def _values(self) -> dict:
        return {n: self.get_parameter(n).value for n in self._phys_names + list(NODE_PARAMETERS)}

    def _configure(self, v: dict) -> str | None:
        try:
            phys = mosts_params.from_flat({n: v[n] for n in self._phys_names})
        except mosts_params.ParameterError as exc:
            return str(exc)
        reason = check_numbers(v, NODE_PARAMETERS)
        if reason:
            return reason
        if v['speed_source'] not in SPEED_SOURCES:
            return f"speed_source must be one of {SPEED_SOURCES}, got {v['speed_source']!r}"
        if v['load_model'] not in LOAD_MODELS:
            return f"load_model must be one of {LOAD_MODELS}, got {v['load_model']!r}"
        if v['missions_dir'] and not os.path.isdir(v['missions_dir']):
            return f"missions_dir {v['missions_dir']!r} is not a directory"
        self._phys = phys
        self._rate = float(v['rate'])
        self._idle_rate = float(v['idle_rate'])
        self._state_rate = float(v['state_rate'])
        self._feedback_rate = float(v['feedback_rate'])
        self._motor_timeout = float(v['motor_timeout'])
        self._filter_time = float(v['motor_speed_filter_time'])
        self._stop_accel = float(v['stop_accel'])
        self._switch_wait = float(v['switch_wait_timeout'])
        self._switch_settle = float(v['switch_settle'])
        self._position_gain = float(v['position_gain'])
        self._max_correction = float(v['max_correction'])
        self._switch_speed = float(v['switch_speed'])
        self._position_tolerance = float(v['position_tolerance'])
        self._closing_integral_gain = float(v['closing_integral_gain'])
        self._heading_tolerance = float(v['heading_tolerance'])
        self._max_position_error = float(v['max_position_error'])
        self._server_timeout = float(v['server_timeout'])
        self._speed_source = v['speed_source']
        self._load_model = v['load_model']
        self._friction = bool(v['predictor_friction'])
        self._missions_dir = v['missions_dir'] or default_missions_dir()
        self._require_drive = bool(v['require_drive_mode'])
        self._diag_period = float(v['diagnostics_period'])
        self._energy_max_gap = float(v['energy_max_gap'])
        return None

    def _on_set_parameters(self, changes):
        values = self._values()
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        with self._lock:
            if self._runner is not None:
                return SetParametersResult(successful=False,
                                           reason='refused while a mission runs')
            reason = self._configure(values)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            self._timer.timer_period_ns = int(1e9 / self._idle_rate)
            self._state_timer.timer_period_ns = int(1e9 / self._state_rate)
            self._diag_timer.timer_period_ns = int(1e9 * self._diag_period)
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, key, text, period=1.0):
        t = time.monotonic()
        if t - self._warned.get(key, -1e9) >= period:
            self._warned[key] = t
            self.get_logger().warning(text)

    def _speed(self, speed: float, source: str):
        if source != self._speed_source:
            return
        now = self._now()
        if not (math.isfinite(speed) and speed > 0):
            self._warn('speed', f'{source}/state: motor speed {speed!r} rejected')
            return
        with self._lock:
            self._omega = (now, float(speed))
            if self._runner is not None:
                self._runner.observe_motor_speed(now, float(speed))

    def _on_motor(self, msg: MotorState):
        self._speed(msg.speed, 'motor')
        with self._lock:
            if self._runner is not None:
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                if t == 0.0:
                    t = self._now()
                self._energy_buf.append((t, msg.armature_voltage, msg.armature_current))

    def _on_scvt(self, msg: ScvtState):
        self._speed(msg.input_speed, 'scvt')
        with self._lock:
            if self._runner is not None:
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                self._runner.observe_wheels(t, msg.left_output_speed, msg.right_output_speed)

    def _on_joints(self, msg: JointState):
        """Wheel positions for the plan's rotation feedback (robust to dropped samples)."""
        try:
            left = msg.position[msg.name.index('left_wheel_joint')]
            right = msg.position[msg.name.index('right_wheel_joint')]
        except (ValueError, IndexError):
            return
        with self._lock:
            if self._runner is not None:
                self._runner.observe_wheel_positions(left, right)

    def _on_pivot_state(self, msg: PivotState):
        with self._lock:
            self._pivot_state = (msg.state_name, msg.detail)

    # -- energy ------------------------------------------------------------------------
    def _update_energy(self) -> float:
        """Integrate the buffered motor/state samples (one rule: scvt_core.energy)."""
        with self._lock:
            buf, self._energy_buf = self._energy_buf, []
            if not buf:
                return self._energy
            rows = ([self._energy_last] if self._energy_last else []) + buf
            self._energy_last = buf[-1]
        a = np.asarray(rows, dtype=float)
        res = integrate_energy(a[:, 0], a[:, 1], a[:, 2], max_gap=self._energy_max_gap)
        with self._lock:
            self._energy += res.energy
            self._energy_gaps += len(res.gaps)
            return self._energy

    # -- the loop ----------------------------------------------------------------------
    def _tick(self):
        self._rx.drain()
        now = self._now()
        st = self._stats
        t = time.monotonic()
        if st['last_tick'] is not None:
            st['max_gap'] = max(st['max_gap'], t - st['last_tick'])
        st['last_tick'] = t
        st['ticks'] += 1
        with self._lock:
            runner = self._runner
            if runner is not None and runner.t0 is None:
                runner.start(now)
            if runner is None:
                self._publish_reference(False, 0.0, 0.0, 0.0)
                return
            try:
                out = runner.step(now)
            except ValueError as exc:          # a non-finite reference: stop safely
                self._warn('ref', f'reference not computable: {exc}; stopping')
                runner.cancel(now, f'reference not computable: {exc}')
                out = runner.step(now) if runner.phase == 'stopping' else None
                if out is None:
                    return
            self._last_out = out
        # switch periods are tracked too while the runner still corrects the residual of
        # the run or turn before them (a non-zero reference); otherwise neutral
        track = out.track and (out.segment_type in _TRACKED or out.theta_d != 0.0)
        self._publish_reference(track, out.theta_d if track else 0.0,
                                out.theta_dot_d if track else 0.0,
                                out.theta_ddot_d if track else 0.0)
        if out.switch_request:
            self._request_switch(out.segment_index, out.switch_request)
        key = (out.segment_index, out.segment_type, out.phase)
        if key != self._state_key:
            self._state_key = key
            self._publish_state()

    def _publish_reference(self, track, theta, theta_dot, theta_ddot):
        msg = ShiftReference()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.mode = ShiftReference.MODE_TRACK if track else ShiftReference.MODE_REGULATE
        msg.variator_angle = float(theta)
        msg.variator_velocity = float(theta_dot)
        msg.variator_acceleration = float(theta_ddot)
        self._ref_pub.publish(msg)

    def _request_switch(self, seg_index: int, target: str):
        runner = self._runner
        closed = runner.closed_run
        rot = ''
        if closed is not None and closed[0] == seg_index - 1:
            rot = (f' (segment {closed[0]} turned the reference wheel {closed[2]:+.3f} rad '
                   f'of {closed[1]:+.3f} rad; {closed[3]:+.4f} rad short of the plan)')
        self.get_logger().info(f'segment {seg_index}: switch_mode to {target.upper()}{rot}')

        def fail(msg):
            self.get_logger().error(f'switch_mode to {target.upper()} failed: {msg}')
            with self._lock:
                runner.switch_result(seg_index, False, msg)

        def worker():
            if not self._switch_client.wait_for_server(timeout_sec=self._server_timeout):
                return fail('switch_mode server (pivot_sequencer) not available')
            goal = SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_PIVOT if target == 'pivot'
                                   else SwitchMode.Goal.MODE_DRIVE)

            def on_goal(f):
                gh = f.result()
                if not gh.accepted:
                    return fail('switch_mode goal rejected (sequencer busy)')

                def on_result(rf):
                    r = rf.result()
                    ok = r.status == GoalStatus.STATUS_SUCCEEDED and r.result.success
                    if ok:
                        self.get_logger().info(f'switch to {target.upper()}: {r.result.message}')
                        with self._lock:
                            runner.switch_result(seg_index, True, r.result.message)
                    else:
                        fail(r.result.message or f'status {r.status}')
                gh.get_result_async().add_done_callback(on_result)
            self._switch_sender.send(goal, on_goal)

        threading.Thread(target=worker, daemon=True).start()

    # -- mission/state, diagnostics ----------------------------------------------------
    def _publish_state(self):
        msg = MissionState()
        msg.header.stamp = self.get_clock().now().to_msg()
        with self._lock:
            plan, out, runner = self._plan, self._last_out, self._runner
            if plan is not None:
                msg.mission_name = plan.mission.name
                msg.segment_count = len(plan.segments)
            if runner is not None and out is not None:
                msg.segment_index = out.segment_index
                msg.segment_type = SEGMENT_TYPES.get(out.segment_type,
                                                     MissionState.SEGMENT_STRAIGHT)
                msg.segment_label = out.label
                msg.segment_progress = float(out.progress)
                msg.elapsed = float(out.elapsed)
                msg.distance = float(out.distance)
            elif self._final_state is not None and out is not None:
                msg.segment_index = out.segment_index
                msg.segment_type = self._final_state[0]
                msg.segment_label = self._final_state[1]
                msg.segment_progress = float(out.progress)
                msg.elapsed = float(out.elapsed)
                msg.distance = float(out.distance)
            else:
                msg.segment_type = MissionState.SEGMENT_IDLE
                msg.segment_label = 'idle'
        self._state_pub.publish(msg)

    def _publish_diagnostics(self):
        now = self._now()
        with self._lock:
            omega = self._omega
            running = self._runner is not None
            phase = self._runner.phase if running else 'idle'
        st = self._stats
        ds = DiagnosticStatus(name='variator_planner', hardware_id='mosts')
        fresh = omega is not None and now - omega[0] <= self._motor_timeout
        if running and not fresh:
            ds.level, ds.message = DiagnosticStatus.ERROR, 'motor speed stale during a mission'
        elif not fresh:
            ds.level, ds.message = DiagnosticStatus.WARN, f'no {self._speed_source}/state'
        else:
            ds.level, ds.message = DiagnosticStatus.OK, phase
        ds.values = [KeyValue(key='phase', value=phase),
                     KeyValue(key='motor_speed', value='nan' if omega is None
                              else f'{omega[1]:.2f}'),
                     KeyValue(key='ticks', value=str(st['ticks'])),
                     KeyValue(key='max_tick_gap', value=f"{st['max_gap']:.4f}")]
        st['ticks'], st['max_gap'] = 0, 0.0
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ds]
        self._diag_pub.publish(arr)

    # -- follow_mission ----------------------------------------------------------------
    def _goal(self, goal):
        with self._lock:
            if self._goal_reserved or self._runner is not None:
                self.get_logger().warning('follow_mission: a mission is running: second goal '
                                          'rejected')
                return GoalResponse.REJECT
            self._goal_reserved = True
        return GoalResponse.ACCEPT

    def _load(self, goal):
        if goal.mission_file:
            path = goal.mission_file
            if not os.path.isabs(path) and not os.path.isfile(path):
                path = os.path.join(self._missions_dir, path)
            if not os.path.isfile(path):
                raise MissionError('mission file not found', goal.mission_file)
            return load_mission(path)
        if goal.mission_yaml.strip():
            return load_mission(goal.mission_yaml)
        raise MissionError('give mission_file or mission_yaml', 'goal')

    def _execute(self, goal_handle):
        result = FollowMission.Result()
        try:
            try:
                mission = self._load(goal_handle.request)
                plan = plan_mission(mission, self._phys)
            except MissionError as exc:
                self.get_logger().error(f'follow_mission refused: {exc}')
                result.success, result.message = False, f'invalid mission: {exc}'
                goal_handle.abort()
                return result
            # Planning holds the GIL for a while; give the tick (which drains motor/state)
            # a moment to bring the measured speed up to date before judging it stale, and
            # a just-started graph a moment to deliver the sequencer's latched state (on a
            # loaded machine discovery takes a while).
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline and not self._stopping.is_set():
                with self._lock:
                    omega, ps = self._omega, self._pivot_state
                if (omega is not None and self._now() - omega[0] <= 0.5 * self._motor_timeout
                        and (ps is not None or not self._require_drive)):
                    break
                time.sleep(0.01)
            now = self._now()
            pred = MotorSpeedPredictor(self._phys, load_model=self._load_model,
                                       friction=self._friction)
            runner = MissionRunner(plan, motor_timeout=self._motor_timeout,
                                   filter_time=self._filter_time, stop_accel=self._stop_accel,
                                   switch_wait_timeout=self._switch_wait, predictor=pred,
                                   switch_settle=self._switch_settle,
                                   position_gain=self._position_gain,
                                   max_correction=self._max_correction,
                                   switch_speed=self._switch_speed,
                                   position_tolerance=self._position_tolerance,
                                   heading_tolerance=self._heading_tolerance,
                                   max_position_error=self._max_position_error,
                                   closing_integral_gain=self._closing_integral_gain)
            with self._lock:
                ps = self._pivot_state
                if self._require_drive and (ps is None or ps[0] != 'DRIVE'):
                    result.success = False
                    result.message = ('pivot_sequencer/state is ' + (
                        'unknown (is the pivot_sequencer running?)' if ps is None
                        else f'{ps[0]} ({ps[1]})') + ': a mission starts in DRIVE only')
                    self.get_logger().error(f'follow_mission refused: {result.message}')
                    goal_handle.abort()
                    return result
                omega = self._omega
                if omega is None or now - omega[0] > self._motor_timeout:
                    result.success = False
                    result.message = (f'no fresh motor speed ({self._speed_source}/state) '
                                      'within motor_timeout: not started')
                    goal_handle.abort()
                    return result
                runner.observe_motor_speed(omega[0], omega[1])
                # the mission clock starts at the first loop tick, not here: this thread
                # may hold the GIL a while longer, and a clock started now would make the
                # first reference jump into the plan
                self._plan, self._runner, self._last_out = plan, runner, None
                self._timer.timer_period_ns = int(1e9 / self._rate)
                self._timer.reset()
                self._final_state = None
                self._energy, self._energy_buf, self._energy_last = 0.0, [], None
                self._energy_gaps = 0
            self.get_logger().info(f"mission '{mission.name}': {len(plan.segments)} segments, "
                                   f'{plan.duration:.2f} s, {plan.total_distance:.2f} m')
            fb = FollowMission.Feedback()
            cancelled = False
            out = None
            while rclpy.ok() and not self._stopping.is_set():
                time.sleep(1.0 / self._feedback_rate)
                with self._lock:
                    out = self._last_out
                if goal_handle.is_cancel_requested and not cancelled:
                    cancelled = True
                    with self._lock:
                        runner.cancel(self._now(), 'cancelled')
                    self.get_logger().info('follow_mission cancelled: ramping to neutral')
                energy = self._update_energy()
                if out is None:
                    continue
                fb.segment_index, fb.segment_count = out.segment_index, len(plan.segments)
                fb.segment_label, fb.segment_progress = out.label, float(out.progress)
                fb.elapsed, fb.distance, fb.energy = float(out.elapsed), float(out.distance), energy
                goal_handle.publish_feedback(fb)
                if out.finished:
                    break
            energy = self._update_energy()
            if out is None or not out.finished:
                result.success, result.message = False, 'shutting down'
                goal_handle.abort()
                return result
            result.success, result.message = bool(out.success), out.message
            result.elapsed, result.distance, result.energy = float(out.elapsed), \
                float(out.distance), float(energy)
            with self._lock:
                self._final_state = (MissionState.SEGMENT_DONE if out.success
                                     else MissionState.SEGMENT_ABORTED, out.message)
                self._runner = None
            self._publish_state()
            self.get_logger().info(f'mission ended: {out.phase}: {out.message} '
                                   f'({out.elapsed:.2f} s, {out.distance:.2f} m, {energy:.1f} J'
                                   f', {self._energy_gaps} motor/state gaps not bridged)')
            if out.success:
                goal_handle.succeed()
            elif cancelled:
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        finally:
            with self._lock:
                self._runner = None
                self._goal_reserved = False
                self._timer.timer_period_ns = int(1e9 / self._idle_rate)

    # -- shutdown (scvt_ros.spin) ----------------------------------------------
    def begin_shutdown(self) -> None:
        """Ctrl-C: a running mission ends now (aborted: 'shutting down')."""
        if self._runner is not None:
            self.get_logger().warning('shutting down during a mission: the shift controller '
                                      'holds the variator when the reference goes stale')
        self._stopping.set()

    def goals_active(self) -> bool:
        with self._lock:
            return self._goal_reserved


def main(args=None):
    # MultiThreadedExecutor: the mission goal runs while the tick and the switch goals do
    return run_node(VariatorPlanner, 'variator_planner', args, threads=4)


if __name__ == '__main__':
    main()
