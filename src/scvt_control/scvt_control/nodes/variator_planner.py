"""
variator_planner: plans the variator angle for a mission (paper §5.3) or cmd_vel.

Thin ROS shell around scvt_core.planning (plan_mission, MissionRunner, VelocityFollower).
One timer at ``rate`` steps the runner on the node clock (use_sim_time works), or the
velocity follower while no mission runs: theta_d and its derivatives go out on
scvt/shift_reference (TRACK while the wheels move, else REGULATE theta = 0), switch
requests go to the pivot sequencer's switch_mode action, and its latched ~/state is
followed too, so a lost goal or result only makes the motion late. follow_mission's
goal is a coroutine that awaits the mission's end; a second goal while one runs, and a
goal while cmd_vel moves the robot, are rejected; cmd_vel while a mission runs is
ignored (a throttled warning), a NaN or infinite one refused (a throttled warning).
cmd_vel is geometry_msgs/Twist, or TwistStamped with ``cmd_vel_stamped`` (Nav2 Jazzy).

Subscribes  motor/state (speed, e_a and i_a for the energy), joint_states (wheel
            rotation and speeds), pivot_sequencer/state (latched), cmd_vel
Publishes   scvt/shift_reference, mission/state (latched, at each change and 10 Hz),
            /diagnostics (1 Hz)
"""
from __future__ import annotations

import dataclasses
import math
import os

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from scvt_core import interfaces as graph
from scvt_core import params as mosts_params
from scvt_core.energy import EnergyMeter
from scvt_core.planning import (default_missions_dir, Fault, follower_config,
                                FOLLOWER_PARAMETERS, FollowerConfig, FollowerState,
                                load_mission, MissionError, MissionResult, MissionRunner,
                                MotorSpeedPredictor, plan_mission, ProfileKind,
                                RunnerConfig, VelocityFollower)
from scvt_core.sequencer import SeqState
from scvt_msgs.action import FollowMission, SwitchMode
from scvt_msgs.msg import (MissionState, MotorState, PivotState, ShiftControllerStatus,
                           ShiftReference)
from scvt_ros.aio import in_process, wait_until
from scvt_ros.diagnostics import publish_status
from scvt_ros.parameters import declare_and_watch, Param
from scvt_ros.qos import of, publisher, subscription
from scvt_ros.spin import run_node
from sensor_msgs.msg import JointState

from .. import planner_messages as messages

_RUNNER = {f.name: f.default for f in dataclasses.fields(RunnerConfig)}
NODE_PARAMETERS = {
    'rate': Param(graph.REFERENCE_RATE, 'reference rate while a mission runs [Hz]',
                  (1.0, 1000.0), read_only=True),
    'load_model': Param('paper', 'load model of the motor-speed predictor',
                        choices=('paper', 'rolling')),
    'predictor_friction': Param(False, 'motor.friction_torque in the motor-speed prediction'),
    'require_drive_mode': Param(True, 'start a mission only when the sequencer says DRIVE'),
    'require_controller': Param(True, 'start a mission only when the shift controller '
                                'reports RUNNING on its ~/status (it follows the reference)'),
    'missions_dir': Param('', 'directory of relative mission_file names (default: the '
                          'missions installed with scvt_core)'),
    'energy_max_gap': Param(0.05, 'motor/state gaps longer than this are not bridged [s]',
                            (0.001, 10.0)),
    **{name: Param(float(v), f'RunnerConfig.{name} (scvt_core.planning.runner)',
                   (0.0, 1.0e6)) for name, v in _RUNNER.items() if v is not None},
    'cmd_vel_stamped': Param(False, 'cmd_vel is geometry_msgs/TwistStamped (Nav2 Jazzy), '
                             'else Twist', read_only=True),
    **{f'cmd_vel.{name}': Param(float(getattr(FollowerConfig, name)), f'{text} '
                                '(scvt_core.planning.velocity)', rng)
       for name, (text, rng) in FOLLOWER_PARAMETERS.items()},
}
_LEFT, _RIGHT = graph.JOINT_NAMES[1], graph.JOINT_NAMES[2]


class VariatorPlanner(Node):

    def __init__(self):
        super().__init__('variator_planner')
        declare_and_watch(self, NODE_PARAMETERS, self._configure)
        self._runner = self._goal = self._done = self._out = self._final = None
        self._planning: Future | None = None       # a least_energy plan being computed
        self._omega = self._seq = None        # (time, speed); (SeqState, detail)
        self._mission_name = ''
        self._joints_seen = None              # node time of the last joint_states
        self._energy = EnergyMeter(self._v['energy_max_gap'])
        self._ticks = 0
        self._follower = VelocityFollower(self._phys, self._fconfig, self._predictor())
        self._fout = self._follower.step(self._now())
        self._ref_pub = publisher(self, ShiftReference, graph.SHIFT_REFERENCE)
        self._state_pub = publisher(self, MissionState, graph.MISSION_STATE)
        self._diag_pub = publisher(self, DiagnosticArray, graph.DIAGNOSTICS)
        subscription(self, MotorState, graph.MOTOR_STATE, self._on_motor)
        subscription(self, JointState, graph.JOINT_STATES, self._on_joints)
        subscription(self, PivotState, graph.SEQUENCER_STATE, self._on_sequencer)
        self._controller_seen = None          # node time of the last RUNNING status
        subscription(self, ShiftControllerStatus, graph.CONTROLLER_STATUS, self._on_controller)
        self._stamped = bool(self._v['cmd_vel_stamped'])
        # keep last 1: a starved node takes the newest command, not a backlog of old ones
        self.create_subscription(TwistStamped if self._stamped else Twist, graph.CMD_VEL.name,
                                 self._on_cmd_vel, of(graph.CMD_VEL, 1))
        ActionServer(self, FollowMission, 'follow_mission', execute_callback=self._execute,
                     goal_callback=self._accept, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self._switch = ActionClient(self, SwitchMode, 'switch_mode')
        self._period = 1.0 / float(self._v['rate'])
        self.create_timer(self._period, self._tick)
        self.create_timer(0.1, self._publish_state)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_state()
        self.get_logger().info(f'variator_planner ready ({self._v["rate"]:g} Hz)')

    def _configure(self, v: dict) -> str | None:
        if getattr(self, '_runner', None) is not None:
            return 'refused while a mission runs'
        follower = getattr(self, '_follower', None)
        if follower is not None and not follower.stopped:
            return 'refused while cmd_vel moves the robot'
        try:
            self._phys = mosts_params.from_node_values(v)
            self._config = RunnerConfig(**{k: v[k] for k in _RUNNER if k in v})
            self._fconfig = follower_config(v)
        except ValueError as exc:
            return str(exc)
        if v['missions_dir'] and not os.path.isdir(v['missions_dir']):
            return f"missions_dir {v['missions_dir']!r} is not a directory"
        self._v = v
        if follower is not None:
            follower.reconfigure(self._phys, self._fconfig, self._predictor())
        return None

    def _predictor(self) -> MotorSpeedPredictor:
        return MotorSpeedPredictor(self._phys, load_model=self._v['load_model'],
                                   friction=self._v['predictor_friction'])

    # -- inputs --------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_motor(self, msg: MotorState) -> None:
        now = self._now()
        if math.isfinite(msg.speed) and msg.speed > 0.0:
            self._omega = (now, float(msg.speed))
        self._follower.observe_motor_speed(now, msg.speed)
        if self._runner is not None:
            self._runner.observe_motor_speed(now, msg.speed)
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            self._energy.add(stamp or now, msg.armature_voltage, msg.armature_current)

    def _on_joints(self, msg: JointState) -> None:
        self._joints_seen = now = self._now()
        try:
            i, j = msg.name.index(_LEFT), msg.name.index(_RIGHT)
            g = self._phys.vehicle.wheel_gear_ratio
            self._follower.observe_wheel_positions(now, msg.position[i], msg.position[j])
            self._follower.observe_wheels(now, g * msg.velocity[i], g * msg.velocity[j])
            if self._runner is not None:
                self._runner.observe_wheel_positions(msg.position[i], msg.position[j])
                self._runner.observe_wheels(now, g * msg.velocity[i], g * msg.velocity[j])
        except (ValueError, IndexError):
            self.get_logger().warning('joint_states without the wheel joints',
                                      throttle_duration_sec=5.0)

    def _on_sequencer(self, msg: PivotState) -> None:
        try:
            self._seq = (SeqState(msg.state), msg.detail)
        except ValueError:
            return
        self._follower.observe_sequencer(self._now(), *self._seq)
        if self._runner is not None:
            self._runner.observe_sequencer(self._now(), *self._seq)

    def _on_controller(self, msg: ShiftControllerStatus) -> None:
        if msg.state == ShiftControllerStatus.STATE_RUNNING:
            self._controller_seen = self._now()

    def _on_cmd_vel(self, msg) -> None:
        t = msg.twist if self._stamped else msg
        if self._goal is not None:
            self.get_logger().warning('cmd_vel ignored: a mission runs', throttle_duration_sec=2.0)
            return
        reason = self._follower.command(self._now(), t.linear.x, t.angular.z, extra=(
            t.linear.y, t.linear.z, t.angular.x, t.angular.y))
        if reason:
            self.get_logger().warning(reason, throttle_duration_sec=1.0)

    # -- the loop ------------------------------------------------------------------------
    def _tick(self) -> None:
        self._ticks += 1
        runner, now = self._runner, self._now()
        if self._goal is None:
            return self._follow(now)
        self._follower.clear()               # the mission has the wheels
        if runner is None or not runner.started:
            if self._ticks % 10 == 0:        # REGULATE never goes stale: 10 Hz is enough
                self._reference(False, 0.0, 0.0, 0.0)
            return
        if self._goal is not None and self._goal.is_cancel_requested and not runner.finished:
            runner.cancel(now)
        out = runner.step(now)
        self._reference(out.track, out.theta_d, out.theta_dot_d, out.theta_ddot_d)
        if out.switch_request is not None:
            self._request_switch(runner, out.switch_request)
        changed = self._out is None or (out.segment_index, out.phase) != \
            (self._out.segment_index, self._out.phase)
        self._out = out
        if changed:
            self._publish_state()
        if self._ticks % max(1, round(0.1 / self._period)) == 0 or out.finished:
            self._feedback(out)
        if out.finished and self._done is not None and not self._done.done():
            self._done.set_result(out)

    def _follow(self, now: float) -> None:
        out, last = self._follower.step(now), self._fout
        if out.track or last.track or self._ticks % 10 == 0:
            self._reference(out.track, out.theta_d, out.theta_dot_d, out.theta_ddot_d)
        if out.switch_request is not None:
            self._request_switch(self._follower, out.switch_request)
        if out.state != last.state:
            self.get_logger().info(f'cmd_vel: {out.state.value}: {out.reason}')
        self._fout = out

    def _reference(self, track: bool, theta: float, theta_dot: float, theta_ddot: float):
        msg = messages.shift_reference(track, theta, theta_dot, theta_ddot)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._ref_pub.publish(msg)

    def _request_switch(self, runner, req) -> None:
        """Send a switch_mode goal for the runner's (or the velocity follower's) request."""
        mission = runner is self._runner
        closed = runner.closed_run if mission else None
        self.get_logger().info(
            f'{"segment" if mission else "cmd_vel request"} {req.segment_index}: switch_mode '
            f'to {req.target.upper()} (attempt {req.attempt})' + (
                f'; segment {closed.segment_index} made {closed.made:+.3f} of '
                f'{closed.planned:+.3f} rad' if closed else ''))

        def on_goal(fut):
            gh = fut.result()
            if not gh.accepted:
                if req.attempt == 1:
                    runner.switch_result(req.segment_index, False, 'switch_mode rejected')
                return
            gh.get_result_async().add_done_callback(
                lambda rf: runner.switch_result(req.segment_index, rf.result().result.success,
                                                rf.result().result.message))
        self._switch.send_goal_async(messages.switch_goal(req.target)).add_done_callback(on_goal)

    # -- follow_mission --------------------------------------------------------------------
    def _accept(self, goal) -> GoalResponse:
        if self._runner is not None or self._goal is not None:
            self.get_logger().warning('follow_mission: a mission runs: second goal rejected')
            return GoalResponse.REJECT
        if not self._follower.stopped:
            self.get_logger().warning(f'follow_mission: rejected: cmd_vel moves the robot '
                                      f'({self._fout.state.value}: {self._fout.reason}); '
                                      'send a zero cmd_vel and wait for it to stop')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _load(self, goal):
        if goal.mission_file:
            path = goal.mission_file
            if not os.path.isabs(path) and not os.path.isfile(path):
                path = os.path.join(self._v['missions_dir'] or default_missions_dir(), path)
            if not os.path.isfile(path):
                raise MissionError('mission file not found', goal.mission_file)
            return load_mission(path)
        if goal.mission_yaml.strip():
            return load_mission(goal.mission_yaml)
        raise MissionError('give mission_file or mission_yaml', 'goal')

    async def _execute(self, goal_handle):
        self._goal = goal_handle
        result = FollowMission.Result()
        try:
            try:
                plan = await self._plan(self._load(goal_handle.request))
            except MissionError as exc:
                result.message = f'invalid mission: {exc}'
                self.get_logger().error(f'follow_mission refused: {exc}')
                goal_handle.abort()
                return result
            if plan is None:
                result.message = 'shutting down'
                goal_handle.abort()
                return result
            # a just-started graph: the motor speed, the wheels and the sequencer's state
            # come soon (each pair of endpoints is discovered on its own)
            fresh = lambda: not self._missing()  # noqa: E731
            await wait_until(self, fresh, 10.0)
            if self._v['require_drive_mode'] and (self._seq is None
                                                  or self._seq[0] != SeqState.DRIVE):
                result.message = ('pivot_sequencer/state is ' + (
                    'unknown (is the pivot_sequencer running?)' if self._seq is None
                    else f'{self._seq[0].name} ({self._seq[1]})') + ': a mission starts in '
                    'DRIVE only')
            elif not fresh():
                result.message = f'no fresh {self._missing()}: not started'
            if result.message:
                self.get_logger().error(f'follow_mission refused: {result.message}')
                goal_handle.abort()
                return result
            runner = MissionRunner(plan, self._config, self._predictor())
            runner.observe_motor_speed(*self._omega)
            runner.observe_sequencer(self._now(), *self._seq) if self._seq else None
            runner.start(self._now())
            self._energy.reset()
            self._runner, self._done, self._out, self._final = runner, Future(), None, None
            self._mission_name = plan.mission.name
            self.get_logger().info(f"mission '{plan.mission.name}': {len(plan.segments)} "
                                   f'segments, {plan.duration:.2f} s, '
                                   f'{plan.total_distance:.2f} m')
            out = await self._done
            result.success = out.result == MissionResult.SUCCEEDED
            result.message = out.message
            result.elapsed, result.distance = float(out.elapsed), float(out.distance)
            result.energy = float(self._energy.energy)
            self._final = out
            self.get_logger().info(f'mission ended: {out.result}: {out.message} '
                                   f'({out.elapsed:.2f} s, {out.distance:.2f} m, '
                                   f'{result.energy:.1f} J)')
            if out.fault == Fault.SHUTDOWN:
                goal_handle.abort()
            elif result.success:
                goal_handle.succeed()
            elif out.result == MissionResult.CANCELED:
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        finally:
            self._runner = self._goal = self._done = None
            self._publish_state()

    async def _plan(self, mission):
        """
        Return the mission's plan; None when safe_stop() ended the planning.

        A least_energy move is optimised for seconds: in a process of its own, so the
        executor keeps serving the graph meanwhile.
        """
        if not any(mission.profile_of(i) == ProfileKind.LEAST_ENERGY
                   for i in range(len(mission.segments))):
            return plan_mission(mission, self._phys, predict=False)
        self.get_logger().info(f"mission '{mission.name}': optimising its least_energy moves")
        self._planning = in_process(self, plan_mission, mission, self._phys, predict=False)
        try:
            return await self._planning
        finally:
            self._planning = None

    def _missing(self) -> str:
        """Return the inputs a mission needs that are not fresh ('' when all are)."""
        now, limit = self._now(), self._config.motor_timeout
        feeds = [('motor/state', self._omega and self._omega[0]),
                 ('joint_states', self._joints_seen)]
        if self._v['require_controller']:
            # a controller whose reference subscription is not yet matched would meet the
            # first run's reference far along its ramp
            feeds.append((f'{graph.CONTROLLER_STATUS.name} RUNNING', self._controller_seen))
        missing = [name for name, t in feeds if t is None or now - t > limit]
        if self._seq is None and self._v['require_drive_mode']:
            missing.append('pivot_sequencer/state')
        return ', '.join(missing)

    def _feedback(self, out) -> None:
        if self._goal is None or self._runner is None:
            return
        self._goal.publish_feedback(messages.mission_feedback(
            out, len(self._runner.plan.segments), self._energy.energy))

    # -- mission/state, diagnostics ----------------------------------------------------------
    def _publish_state(self) -> None:
        runner, out = self._runner, self._out if self._runner is not None else self._final
        msg = messages.mission_state(out, self._mission_name,
                                     len(runner.plan.segments) if runner is not None else 0)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._state_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        omega, runner = self._omega, self._runner
        fresh = omega is not None and self._now() - omega[0] <= self._config.motor_timeout
        fout = self._fout
        phase = runner.phase.value if runner is not None else 'idle'
        level, message = 'ok', (phase if runner is not None or fout.state == FollowerState.IDLE
                                else f'cmd_vel {fout.state.value}: {fout.reason}')
        if not fresh:
            level = 'error' if runner is not None or not self._follower.stopped else 'warn'
            message = 'motor speed stale' + (' during a mission' if runner else '')
        publish_status(self, self._diag_pub, 'variator_planner', 'mosts', level, message, [
            ('phase', phase), ('motor_speed', 'nan' if omega is None else f'{omega[1]:.2f}'),
            ('cmd_vel', f'{fout.state.value}: {fout.reason}')])

    # -- safe stop (scvt_ros.spin) -----------------------------------------------------------
    def safe_stop(self) -> None:
        """
        On Ctrl-C, end a running mission now, aborted 'shutting down'.

        The shift controller holds the variator when the reference goes stale; cmd_vel motion
        ends at neutral (REGULATE, which never goes stale).
        """
        if self._planning is not None:
            self._planning.cancel()
        if self._runner is None and not self._follower.stopped:
            self._reference(False, 0.0, 0.0, 0.0)
        if self._runner is not None:
            self._runner.cancel(self._now(), Fault.SHUTDOWN)
            out = self._runner.step(self._now())
            if self._done is not None and not self._done.done():
                self._done.set_result(dataclasses.replace(
                    out, finished=True, result=MissionResult.FAILED, fault=Fault.SHUTDOWN,
                    message='shutting down'))

    def stopped(self) -> bool:
        return self._goal is None


def main(args=None):
    return run_node(VariatorPlanner, 'variator_planner', args)


if __name__ == '__main__':
    main()
