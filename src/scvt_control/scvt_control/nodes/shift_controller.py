"""
shift_controller: the S-CVT shift loop (feedback linearization, paper eqs. 23-28).

Thin ROS shell around scvt_core.control.ShiftLoop. Each scvt/state that arrives is one
step: the command answering it goes out on scvt/shift_command, stamped with that
state's stamp, and the step's figures on ~/status. A steady-clock watchdog steps when
states stop, so a stale feed gives HOLD (the safe action) within state_timeout.

Subscribes  scvt/state, motor/state, pivot_switch/state (sensor data),
            scvt/shift_reference (reliable)
Publishes   scvt/shift_command (reliable), ~/status (sensor data), /diagnostics (1 Hz)
Service     ~/hold (std_srvs/SetBool): force HOLD / release

Hosted (mosts_bringup's control_host): the hardware interface's process steps the loop on
each of its samples (on_sample) and takes the command at once; the three input topics
are then not subscribed, and the command and status still go out for the recorder.
"""
from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from scvt_core import interfaces as graph
from scvt_core import params as mosts_params
from scvt_core.control import (ESTIMATOR_METHODS, FORCE_SOURCES, Gains, LoopConfig,
                               NEUTRAL_LOCKED, ShiftLoop, SupervisorState)
from scvt_core.hardware import HardwareSample
from scvt_msgs.msg import (MotorState, PivotSwitchState, ScvtState, ShiftCommand,
                           ShiftControllerStatus, ShiftReference)
from scvt_ros.diagnostics import publish_status
from scvt_ros.hardware import stamp_msg
from scvt_ros.parameters import declare_and_watch, Param
from scvt_ros.qos import publisher, subscription
from scvt_ros.spin import run_node
from std_srvs.srv import SetBool

NODE_PARAMETERS = {
    'rate': Param(graph.CONTROL_RATE, 'nominal rate of the hardware state the loop steps on '
                  '[Hz]: the watchdog and the delay compensation use it', (10.0, 5000.0)),
    'k1': Param(100.0, 'position gain k1 = omega_n^2 of e" + k2 e\' + k1 e = 0 [1/s^2] '
                '(Table 1: case A 100, case B 50)', (0.0, 1.0e6)),
    'k2': Param(20.0, 'velocity gain k2 = 2 zeta omega_n [1/s] (case A 20, case B 14.142)',
                (0.0, 1.0e4)),
    'state_timeout': Param(0.05, 'HOLD when the newest valid scvt/state sample is older than '
                           'this (by its stamp) [s]', (0.002, 10.0)),
    'reference_timeout': Param(0.1, 'HOLD when a TRACK reference is older than this [s]',
                               (0.002, 10.0)),
    'force_timeout': Param(0.05, 'HOLD when the force inputs are older than this [s]',
                           (0.002, 10.0)),
    'force_source': Param('estimate', "F_i, F_o from 'estimate' (motor current and speed, "
                          "output speeds) or 'state' (ScvtState forces when finite)",
                          choices=FORCE_SOURCES),
    'delay_compensation': Param(True, "predict state and reference over the state's age and "
                                'half a period'),
    'command_latency': Param(0.001, 'expected time from a decision to the hardware taking the '
                             'command [s], predicted over with delay_compensation', (0.0, 0.05)),
    'integral_gain': Param(LoopConfig.integral_gain, 'ki of the integral term of the demand, '
                           "nu = ... - ki int(e) [1/s^3]; 0: the paper's law (eq. 26)",
                           (0.0, 1.0e6)),
    'neutral_lock': Param(LoopConfig.neutral_lock, 'lock the actuator (HOLD) once the variator '
                          'is this close to a REGULATE reference at neutral [rad]; 0: never',
                          (0.0, 0.05)),
    'angle_margin': Param(0.0, 'keep the reference this far inside the variator range [rad]',
                          (0.0, 0.5)),
    'estimator.accel_filter_tau': Param(0.005, "time constant of the force estimate's speed "
                                        'derivatives [s]', (0.0, 1.0)),
    'estimator.motor_friction': Param(True, 'subtract motor.friction_torque in the input '
                                      'force'),
    'estimator.method': Param('given', "'given' (the paper's eq. 3 forces, inertia "
                              "excluded), 'kinematic' (direction from the measured angle) "
                              "or 'measured'", choices=ESTIMATOR_METHODS),
    'estimator.spin_loss': Param(False, "subtract the model's spin loss in the input force "
                                 '(a plant with its losses on)'),
    'estimator.load_model': Param('paper', "vehicle load model of the output force: 'paper' "
                                  "or 'rolling'", choices=('paper', 'rolling')),
    'status_rate': Param(graph.SLOW_RATE, 'rate of ~/status [Hz] (also at each change of '
                         "state); the diagnostics carry each period's peak tracking error",
                         (1.0, 5000.0)),
    'diagnostics_period': Param(1.0, 'period of /diagnostics [s]', (0.1, 60.0),
                                read_only=True),
    'log_throttle': Param(1.0, 'minimum interval between repeated warnings [s]', (0.0, 60.0)),
}


def _config(v: dict) -> LoopConfig:
    return LoopConfig(
        gains=Gains(float(v['k1']), float(v['k2'])), rate=float(v['rate']),
        state_timeout=float(v['state_timeout']), reference_timeout=float(v['reference_timeout']),
        force_timeout=float(v['force_timeout']), force_source=v['force_source'],
        delay_compensation=bool(v['delay_compensation']),
        command_latency=float(v['command_latency']), angle_margin=float(v['angle_margin']),
        integral_gain=float(v['integral_gain']), neutral_lock=float(v['neutral_lock']),
        accel_filter_tau=float(v['estimator.accel_filter_tau']),
        motor_friction=bool(v['estimator.motor_friction']),
        spin_loss=bool(v['estimator.spin_loss']),
        estimator_method=v['estimator.method'], load_model=v['estimator.load_model'])


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class ShiftController(Node):

    def __init__(self):
        super().__init__('shift_controller')
        # the loop's clock: steady on wall time; the simulated time under use_sim_time,
        # so a simulation slowed by a loaded machine is not a stale feed
        self._loop_clock = (self.get_clock() if self.get_parameter('use_sim_time').value
                            else Clock(clock_type=ClockType.STEADY_TIME))
        self._loop: ShiftLoop | None = None
        table = declare_and_watch(self, NODE_PARAMETERS, self._reconfigure)
        v = {n: self.get_parameter(n).value for n in table}
        self._steps, self._last_status_state = 0, None

        self._cmd_pub = publisher(self, ShiftCommand, graph.SHIFT_COMMAND)
        self._status_pub = publisher(self, ShiftControllerStatus, graph.CONTROLLER_STATUS)
        self._diag_pub = publisher(self, DiagnosticArray, graph.DIAGNOSTICS)
        self._take: Callable[[int, float], None] | None = None
        self._feeds = [
            subscription(self, ScvtState, graph.SCVT_STATE, self._on_state),
            subscription(self, MotorState, graph.MOTOR_STATE, self._on_motor),
            subscription(self, PivotSwitchState, graph.PIVOT_SWITCH_STATE, self._on_switch)]
        subscription(self, ShiftReference, graph.SHIFT_REFERENCE, self._on_reference)
        self.create_service(SetBool, '~/hold', self._on_hold)
        self._watchdog = self.create_timer(1.0 / graph.SLOW_RATE, self._on_watchdog,
                                           clock=self._loop_clock)
        self.create_timer(float(v['diagnostics_period']), self._publish_diagnostics,
                          clock=self._loop_clock)
        g = self._loop.config.gains
        self.get_logger().info(f'shift_controller stepping on scvt/state ({v["rate"]:g} Hz '
                               f'nominal), k1={g.k1:g}, k2={g.k2:g}, '
                               f'force_source={v["force_source"]}')

    def _reconfigure(self, v: dict) -> str | None:
        """Build the loop from the parameters (at start), or reconfigure it."""
        try:
            physical, config = mosts_params.from_node_values(v), _config(v)
            if self._loop is None:
                self._loop = ShiftLoop(physical, config)
            else:
                self._loop.configure(physical, config)
        except ValueError as exc:
            return str(exc)
        self._throttle = float(v['log_throttle'])
        self._status_every = max(1, round(float(v['rate']) / float(v['status_rate'])))
        return None

    # -- callbacks ------------------------------------------------------------------------
    def _now(self) -> float:
        return self._loop_clock.now().nanoseconds * 1e-9

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text, throttle_duration_sec=self._throttle)

    def _on_state(self, msg: ScvtState) -> None:
        stamp = _stamp(msg)
        age = self.get_clock().now().nanoseconds * 1e-9 - stamp
        out = self._loop.on_state(self._now(), age, stamp, msg.variator_angle,
                                  msg.variator_velocity, msg.left_output_speed,
                                  msg.right_output_speed, msg.input_force, msg.output_force)
        self._publish(out, msg.header.stamp)

    def host(self, take_command: Callable[[int, float], None]) -> None:
        """Step on on_sample() instead of the input topics; each command to take_command."""
        for sub in self._feeds:
            self.destroy_subscription(sub)
        self._feeds, self._take = [], take_command

    def on_sample(self, s: HardwareSample) -> None:
        """One step on a sample of the hardware interface of this process."""
        now = self._now()
        reason = self._loop.on_motor(now, s.stamp, s.armature_current, s.input_speed)
        if reason:
            self._warn(reason)
        self._loop.on_switch(s.pivot_mode)
        age = self.get_clock().now().nanoseconds * 1e-9 - s.stamp
        out = self._loop.on_state(now, age, s.stamp, s.variator_angle, s.variator_velocity,
                                  s.left_output_speed, s.right_output_speed, s.input_force,
                                  s.output_force)
        self._publish(out, stamp_msg(s.stamp))

    def _on_watchdog(self) -> None:
        out = self._loop.watchdog(self._now())
        if out is not None:
            self._publish(out, self.get_clock().now().to_msg())

    def _on_motor(self, msg: MotorState) -> None:
        now = self._now()
        stamp = _stamp(msg)
        reason = self._loop.on_motor(now, stamp if stamp > 0.0 else now,
                                     msg.armature_current, msg.speed)
        if reason:
            self._warn(reason)

    def _on_switch(self, msg: PivotSwitchState) -> None:
        self._loop.on_switch(msg.mode)

    def _on_reference(self, msg: ShiftReference) -> None:
        reason = self._loop.on_reference(self._now(), msg.mode, msg.variator_angle,
                                         msg.variator_velocity, msg.variator_acceleration)
        if reason:
            self._warn(reason)

    def _on_hold(self, request, response):
        self._loop.set_hold(request.data)
        response.success = True
        response.message = 'HOLD forced' if request.data else 'HOLD released'
        self.get_logger().info(response.message)
        return response

    def _publish(self, out, stamp) -> None:
        for w in out.warnings:
            self._warn(w)
        cmd = ShiftCommand()
        cmd.header.stamp = stamp
        cmd.mode = ShiftCommand.MODE_HOLD if out.hold else ShiftCommand.MODE_FORCE
        cmd.shifting_force = out.shifting_force
        self._send(cmd)
        self._steps += 1
        if self._steps % self._status_every and out.state == self._last_status_state:
            return
        self._last_status_state = out.state
        s = ShiftControllerStatus()
        s.header.stamp = stamp
        s.state = int(out.state)
        s.reference_mode = out.reference_mode
        s.reference_angle = out.reference_angle
        s.variator_angle = out.variator_angle
        s.tracking_error = out.tracking_error
        s.tracking_error_rate = out.tracking_error_rate
        s.shifting_force = out.shifting_force
        s.shifting_force_demand = out.shifting_force_demand
        s.saturated = out.saturated
        s.phi = out.phi
        s.input_force = out.input_force
        s.output_force = out.output_force
        s.loop_period = out.loop_period
        self._status_pub.publish(s)

    def _send(self, cmd: ShiftCommand) -> None:
        if self._take is not None:
            self._take(cmd.mode, cmd.shifting_force)
        self._cmd_pub.publish(cmd)

    def _publish_diagnostics(self) -> None:
        loop = self._loop
        st = loop.reset_stats()
        rate = loop.config.rate
        level, msg = DiagnosticStatus.OK, 'running'
        if loop.last_state in (SupervisorState.STALE, SupervisorState.FAULT):
            level, msg = DiagnosticStatus.ERROR, f'HOLD: {loop.last_reason}'
        elif loop.last_state != SupervisorState.RUNNING:
            msg = f'HOLD: {loop.last_reason}'
        elif loop.last_reason == NEUTRAL_LOCKED:
            msg = NEUTRAL_LOCKED
        elif st.saturated:
            level = DiagnosticStatus.WARN
            msg = f'saturated in {st.saturated} steps ({", ".join(sorted(st.limits))})'
        elif st.steps and st.mean_period > 1.5 / rate:
            level, msg = DiagnosticStatus.WARN, \
                f'states slow: mean period {st.mean_period * 1e3:.2f} ms'
        mean = st.mean_period
        kv = [('state', SupervisorState(loop.last_state).name), ('reason', loop.last_reason),
              ('rate_nominal_hz', f'{rate:g}'),
              ('rate_achieved_hz', f'{1.0 / mean:.1f}' if mean > 0 else 'nan'),
              ('period_max_ms', f'{st.period_max * 1e3:.3f}'),
              ('saturated_steps', str(st.saturated)),
              ('limits', ','.join(f'{k}:{n}' for k, n in sorted(st.limits.items()))),
              ('rejected_inputs', str(st.rejected)), ('holds', str(st.holds)),
              ('stale_holds', str(st.stale_holds)), ('neutral_locks', str(st.neutral_locks)),
              ('max_abs_tracking_error', f'{st.abs_error_max:.6f}'),
              ('force_source', f'{loop.config.force_source} (using {loop.force_source_used})'),
              ('k1', f'{loop.config.gains.k1:g}'), ('k2', f'{loop.config.gains.k2:g}'),
              *st.state_age.summary_ms('state_age')]
        publish_status(self, self._diag_pub, 'shift_controller: control loop', 'scvt', level,
                       msg, kv)

    # -- safe stop (scvt_ros.spin) ---------------------------------------------------------
    def safe_stop(self) -> None:
        """
        On Ctrl-C / SIGTERM, HOLD at once and for every state after.

        The hardware's watchdog would hold only after its timeout, with the last force applied.
        """
        self._loop.set_hold(True)
        cmd = ShiftCommand()
        cmd.header.stamp = self.get_clock().now().to_msg()
        cmd.mode = ShiftCommand.MODE_HOLD
        self._send(cmd)
        self.get_logger().info('shutting down: HOLD')


def main(args=None):
    return run_node(ShiftController, 'shift_controller', args)


if __name__ == '__main__':
    main()
