"""
plant: the simulated MOSTS hardware interface (thin ROS shell around scvt_core.plant).

The same interface as mosts_driver's driver (docs/interfaces.md, the HW rows): a
steady-clock timer every ``tick_period`` integrates the simulated time that is due
(RK4, ``step``), each shift or pivot command applied from the step at its arrival
(mosts_sim.realtime), and publishes the last step's sample on scvt/state and
motor/state and the slow topics as they fall due (scvt_ros.hardware); /clock with the
simulated time after each tick when ``publish_clock`` (the stamps are then simulated
time: nodes with use_sim_time follow it). The plant's own watchdog holds the variator
``command_timeout`` (simulated) after the last shift command. A controller more than
``max_command_lag`` behind makes the simulation wait for it (mosts_sim.realtime), at
most ``command_wait_limit`` of wall time per command.

Services  ~/reset (std_srvs/Trigger), ~/pause (std_srvs/SetBool),
          ~/set_state (scvt_msgs/SetPlantState)

Hosting a shift step (mosts_bringup's sim_control_host): each tick's published sample
goes to it, and its commands come back by take_shift_command instead of the topic.
"""
from __future__ import annotations

import math
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from scvt_core import interfaces as graph
from scvt_core import params as mosts_params
from scvt_core import spin_loss, vehicle
from scvt_core.latency import LatencyHistogram
from scvt_core.plant import FORCE_MODELS, Plant, PlantOptions
from scvt_msgs.msg import PivotSwitchCommand, ShiftCommand
from scvt_msgs.srv import SetPlantState
from scvt_ros.diagnostics import publish_status
from scvt_ros.hardware import HardwarePublisher, stamp_msg
from scvt_ros.parameters import declare_and_watch, Param
from scvt_ros.qos import publisher, subscription
from scvt_ros.spin import run_node
from std_srvs.srv import SetBool, Trigger

from ..realtime import Answers, RealTimeStepper

NODE_PARAMETERS = {
    'step': Param(1e-3, 'RK4 step of the simulation [s]', (1e-5, 0.01), read_only=True),
    'real_time_factor': Param(1.0, 'simulated seconds per wall second', (0.01, 1000.0)),
    'tick_period': Param(1.0 / graph.CONTROL_RATE, 'wall period of the integration timer [s]:'
                         ' scvt/state and motor/state go out once per tick', (0.001, 0.1),
                         read_only=True),
    'max_steps_per_tick': Param(20, 'cap of RK4 steps per tick (beyond it the simulation '
                                'falls behind real time)', (1, 1000000)),
    'max_command_lag': Param(0.008, 'the simulation waits when the newest shift command '
                             'answers a state older than this [s, sim]; 0: never waits',
                             (0.0, 1.0)),
    'command_wait_limit': Param(0.1, 'it waits at most this long for a command [s, wall]: '
                                'then the controller is gone and the watchdog holds',
                                (0.0, 10.0)),
    'publish_clock': Param(False, 'publish /clock with the simulated time; stamps are then '
                           'simulated time', read_only=True),
    'diagnostics_period': Param(1.0, 'period of /diagnostics [s, wall]', (0.1, 60.0),
                                read_only=True),
    'losses': Param(False, 'losses on (spin loss, bearing friction); false: the ideal case'),
    'spin_loss': Param(True, 'spin loss at the six contacts (with losses)'),
    'bearing_friction': Param(True, 'motor.friction_torque (with losses)'),
    'traction_limit': Param(True, 'contacts slip above T_max = r mu_s N'),
    'spin_form': Param('polar', "spin moment form: 'polar' or 'axis'", choices=spin_loss.FORMS),
    'load_model': Param('paper', "wheel load: 'paper' (constant) or 'rolling'",
                        choices=vehicle.LOAD_MODELS),
    'force_model': Param(PlantOptions.force_model, "F_i, F_o of eq. 3: 'paper' (given forces:"
                         " the open loop is the saddle of eq. 14) or 'contact' (scvt_core.plant)",
                         choices=FORCE_MODELS),
    'voltage': Param(-1.0, 'armature voltage [V]; < 0: motor.rated_voltage', (-1.0, 48.0)),
    'command_timeout': Param(PlantOptions.command_timeout, 'HOLD when no shift command for '
                             'this long [s, sim]', (0.001, 10.0)),
    'pivot_command_timeout': Param(PlantOptions.pivot_command_timeout, 'switch motor off '
                                   'without pivot commands [s, sim]', (0.001, 10.0)),
    'initial_variator_angle': Param(0.0, 'theta at start and reset [rad]', (-1.5, 1.5)),
    'initial_motor_speed': Param(-1.0, 'motor speed at start and reset [rad/s]; < 0: the '
                                 'no-load steady state', (-1.0, 2000.0)),
    'current_noise': Param(0.0, 'std dev of the measured armature current [A]', (0.0, 100.0)),
    'voltage_noise': Param(0.0, 'std dev of the measured armature voltage [V]', (0.0, 100.0)),
    'angle_noise': Param(0.0, 'std dev of the measured variator angle [rad]', (0.0, 1.0)),
    'pivot_current_noise': Param(0.0, 'std dev of the measured switch current [A]',
                                 (0.0, 100.0)),
    'seed': Param(0, 'seed of the sensor noise', (0, 2 ** 31 - 1)),
    'base_frame_id': Param(graph.BASE_FRAME, 'robot frame (scvt/state, odom child)',
                           read_only=True),
    'odom_frame_id': Param(graph.ODOM_FRAME, 'odometry frame', read_only=True),
    'publish_tf': Param(True, 'broadcast odom -> base_link on /tf', read_only=True),
}
OPTION_KEYS = ('step', 'losses', 'spin_loss', 'bearing_friction', 'traction_limit',
               'spin_form', 'load_model', 'force_model', 'voltage', 'command_timeout',
               'pivot_command_timeout', 'initial_variator_angle', 'initial_motor_speed',
               'current_noise', 'voltage_noise', 'angle_noise', 'pivot_current_noise', 'seed')


def _options(v: dict) -> PlantOptions:
    kw = {k: v[k] for k in OPTION_KEYS}
    kw['voltage'] = None if kw['voltage'] < 0 else float(kw['voltage'])
    kw['initial_motor_speed'] = (None if kw['initial_motor_speed'] < 0
                                 else float(kw['initial_motor_speed']))
    return PlantOptions(**kw)


class PlantNode(Node):

    def __init__(self):
        super().__init__('plant')
        declare_and_watch(
            self, NODE_PARAMETERS, lambda values: self._rebuild(values, keep_state=True),
            first=lambda values: self._rebuild(values, keep_state=False))
        v = self._v
        self._stepper = RealTimeStepper(self.plant.state.t, time.monotonic(),
                                        v['real_time_factor'], v['max_steps_per_tick'])
        self._wall_epoch = time.time() - time.monotonic()
        self._paused = False
        self._answers = Answers()
        self._rejected, self._last_reject = 0, ''
        self._command_age = LatencyHistogram()
        self._rtf_window = (time.monotonic(), self.plant.state.t)
        self._hw = HardwarePublisher(self, v['base_frame_id'], v['odom_frame_id'],
                                     v['publish_tf'])
        self._clock_pub = (publisher(self, ClockMsg, graph.CLOCK)
                           if v['publish_clock'] else None)
        self._diag_pub = publisher(self, DiagnosticArray, graph.DIAGNOSTICS)
        self._hosted_step: Callable | None = None
        self._shift_sub = subscription(self, ShiftCommand, graph.SHIFT_COMMAND, self._on_shift)
        subscription(self, PivotSwitchCommand, graph.PIVOT_SWITCH_COMMAND, self._on_pivot)
        self.create_service(Trigger, '~/reset', self._srv_reset)
        self.create_service(SetBool, '~/pause', self._srv_pause)
        self.create_service(SetPlantState, '~/set_state', self._srv_set_state)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v['tick_period'], self._tick, clock=steady)
        self.create_timer(v['diagnostics_period'], self._diagnostics, clock=steady)
        self.get_logger().info(
            f"plant running: step {v['step'] * 1e3:g} ms, tick {v['tick_period'] * 1e3:g} ms, "
            f"real-time factor {v['real_time_factor']:g}, force model {v['force_model']}, "
            f"losses {'on' if v['losses'] else 'off'}, publish_clock {v['publish_clock']}")

    # -- configuration ---------------------------------------------------------------------
    def _rebuild(self, v: dict, keep_state: bool) -> str | None:
        try:
            params = mosts_params.from_node_values(v)
            opts = _options(v)
            plant = Plant(params, opts)
            sp = params.scvt
            if not sp.variator_angle_min <= v['initial_variator_angle'] <= sp.variator_angle_max:
                return 'initial_variator_angle outside the variator range'
            if keep_state:
                old = self.plant.state
                plant.set_state(min(max(old.variator_angle, sp.variator_angle_min),
                                    sp.variator_angle_max), 0.0, old.motor_speed,
                                old.x, old.y, old.yaw)
                plant.state.t = old.t
                self._stepper.retime(old.t, time.monotonic(), v['real_time_factor'],
                                     v['max_steps_per_tick'])
        except ValueError as exc:
            return str(exc)
        self.plant, self._v = plant, dict(v)
        return None

    # -- commands (applied from the step at their arrival) ----------------------------------
    def _reject(self, text: str) -> None:
        self._rejected += 1
        self._last_reject = text
        self.get_logger().warning(text, throttle_duration_sec=1.0)

    def host(self, step: Callable) -> None:
        """Give each tick's sample to ``step``; it commands by take_shift_command."""
        self.destroy_subscription(self._shift_sub)
        self._hosted_step = step

    def _on_shift(self, msg: ShiftCommand) -> None:
        self.take_shift_command(int(msg.mode), float(msg.shifting_force),
                                msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def take_shift_command(self, mode: int, force: float, sent: float = 0.0) -> None:
        """Apply a shift command from the next step; ``sent``: the stamp of its state."""
        mode, force = int(mode), float(force)
        self._answers.answered(sent, time.monotonic())

        def apply():
            try:
                self.plant.set_shift_command(mode, force)
            except ValueError as exc:
                self._reject(str(exc))
                return
            if sent > 0.0:
                self._command_age.add(self._clock_of(self.plant.state.t) - sent)
        self._stepper.command(time.monotonic(), apply)

    def _on_pivot(self, msg: PivotSwitchCommand) -> None:
        direction = int(msg.direction)

        def apply():
            try:
                self.plant.set_pivot_command(direction)
            except ValueError as exc:
                self._reject(str(exc))
        self._stepper.command(time.monotonic(), apply)

    # -- services ---------------------------------------------------------------------------
    def _srv_reset(self, request, response):
        t = self.plant.state.t
        self.plant.reset()
        self.plant.state.t = t          # simulated time (and /clock) never goes back
        self._stepper.retime(t, time.monotonic())
        response.success, response.message = True, 'plant reset to the initial state'
        return response

    def _srv_pause(self, request, response):
        self._paused = bool(request.data)
        self._stepper.retime(self.plant.state.t, time.monotonic())
        response.success = True
        response.message = 'paused' if self._paused else 'running'
        return response

    def _srv_set_state(self, request, response):
        try:
            self.plant.set_state(request.variator_angle, request.variator_velocity,
                                 request.input_speed, request.x, request.y, request.yaw)
            response.success, response.message = True, 'state set'
        except ValueError as exc:
            response.success, response.message = False, str(exc)
        return response

    # -- simulation ---------------------------------------------------------------------------
    def _clock_of(self, t_sim: float) -> float:
        """Return the stamp of simulated time t_sim: itself with publish_clock, else wall time."""
        if self._clock_pub is not None:
            return t_sim
        return self._wall_epoch + self._stepper.wall_time_at(t_sim)

    def _step(self) -> float:
        plant = self.plant
        s = plant.step()
        d = s.pivot_motor_direction
        stamp = self._clock_of(s.t)
        due = self._hw.due(stamp, s.pivot_mode, d != 0, d, s.end_stop)
        if due is not None:
            self._hw.publish_slow(plant.hardware_sample(stamp), due)
        return s.t

    def _tick(self) -> None:
        plant = self.plant
        if not self._paused:
            now = time.monotonic()
            v = self._v
            n = self._stepper.advance(plant.state.t, plant.options.step, now, self._step,
                                      self._answers.limit(now, v['max_command_lag'],
                                                          v['command_wait_limit']))
            if n:
                sample = plant.hardware_sample(self._clock_of(plant.state.t))
                self._answers.published(sample.stamp, plant.state.t)
                self._hw.publish_fast(sample)
                if self._hosted_step is not None:
                    self._hosted_step(sample)
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=stamp_msg(plant.state.t)))

    def _diagnostics(self) -> None:
        s = self.plant.state
        now = time.monotonic()
        w0, t0 = self._rtf_window
        achieved = (s.t - t0) / (now - w0) if now > w0 else math.nan
        self._rtf_window = (now, s.t)
        target = self._v['real_time_factor']
        if self._paused:
            level, message = 'ok', 'paused'
        elif math.isfinite(achieved) and achieved < 0.9 * target:
            level = 'warn'
            message = f'behind real time: achieved factor {achieved:.2f} < target {target:g}'
        elif s.watchdog:
            level, message = 'warn', 'shift command watchdog: HOLD'
        else:
            level, message = 'ok', 'running'
        kv = [('sim_time', f'{s.t:.3f}'), ('real_time_factor_target', f'{target:g}'),
              ('real_time_factor_achieved', f'{achieved:.3f}'),
              ('lagged_steps', str(self._stepper.lagged_steps)),
              ('waits_for_controller', str(self._stepper.waits)),
              ('shift_mode', str(s.shift_mode)), ('watchdog_hold', str(s.watchdog)),
              ('slip', str(s.slip)), ('traction_margin', f'{s.traction_margin:.3f}'),
              ('pivot_mode', str(s.pivot_mode)), ('energy_abs_J', f'{s.absolute_energy:.2f}'),
              ('rejected_commands', str(self._rejected)), ('last_rejection', self._last_reject),
              ('tf', str(self._hw.tf_enabled)), *self._command_age.summary_ms('command_age')]
        publish_status(self, self._diag_pub, 'plant: simulation', 'mosts_sim', level, message,
                       kv, stamp_msg(self._clock_of(s.t)))
        self._command_age.reset()


def main(args=None):
    return run_node(PlantNode, 'plant', args)


if __name__ == '__main__':
    main()
