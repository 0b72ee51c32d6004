"""plant: the simulated MOSTS hardware interface (thin ROS shell around scvt_core.plant).

Same interface as mosts_driver/driver (docs/interfaces.md, HW rows):

Publishes   scvt/state (ScvtState, sensor data) and motor/state (MotorState, sensor data)
            every ``state_decimation`` simulated steps (1 kHz at the 1 ms step);
            pivot_switch/state (PivotSwitchState), joint_states (JointState) and odom
            (nav_msgs/Odometry), sensor data, at ``slow_rate`` (100 Hz) of simulated time,
            pivot_switch/state also at once on a change of the switch's state or an end
            stop (as the driver does); /diagnostics (1 Hz); /clock (rosgraph_msgs/Clock)
            after every batch of steps when ``publish_clock`` is true (the stamps are then
            simulated time; nodes with use_sim_time follow it).
Subscribes  scvt/shift_command (ShiftCommand, reliable 10), pivot_switch/command
            (PivotSwitchCommand, reliable 10).
Services    plant/reset (std_srvs/Trigger), plant/pause (std_srvs/SetBool),
            plant/set_state (scvt_msgs/SetPlantState).

A steady-clock timer (``tick_period``, wall time) integrates the simulated time that is due
at ``real_time_factor`` in one batch of RK4 steps; a batch is capped at
``max_steps_per_tick`` (the plant falls behind instead of stalling the executor; the
achieved factor is in /diagnostics). The plant's own watchdog puts the actuator in HOLD
200 ms (simulated) after the last shift command.

Parameters: the physical ones with the dotted names of config/mosts.yaml, the node's own
in config/plant.yaml.
"""
from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from mosts_driver.conversion import PivotStateLatch
from scvt_core import params as mosts_params
from scvt_core import spin_loss as _spin_loss
from scvt_core import vehicle as _vehicle
from scvt_core.latency import LatencyHistogram
from scvt_ros.drain import Drain
from scvt_ros.parameters import descriptor as _descriptor
from scvt_ros.spin import run_node
from scvt_msgs.msg import MotorState, PivotSwitchCommand, PivotSwitchState, ScvtState, ShiftCommand
from scvt_msgs.srv import SetPlantState

from scvt_core.plant import FORCE_MODELS, Plant, PlantOptions

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

SIGNED_RANGES = {'scvt.variator_angle_min': (-math.pi / 2, 0.0),
                 'scvt.variator_angle_max': (0.0, math.pi / 2),
                 'vehicle.road_grade': (-math.pi / 2, math.pi / 2)}

# name: (default, description, range or choices)
NODE_PARAMETERS = {
    'step': (1e-3, 'RK4 step of the simulation [s]', (1e-5, 0.01)),
    'real_time_factor': (1.0, 'simulated seconds per wall second (> 1 faster, < 1 slower)',
                         (0.01, 1000.0)),
    'tick_period': (0.005, 'wall period of the integration timer [s]', (0.001, 0.1)),
    'max_steps_per_tick': (20, 'cap of RK4 steps per timer tick (the sim falls behind '
                                 'real time beyond, rather than run long on a stale command)',
                           (1, 1000000)),
    'publish_clock': (False, 'publish /clock with the simulated time; stamps are then sim time',
                      None),
    'state_decimation': (1, 'publish scvt/state and motor/state every N steps', (1, 10000)),
    'slow_rate': (100.0, 'rate of odom, joint_states, pivot_switch/state [Hz, sim time]',
                  (1.0, 1000.0)),
    'diagnostics_period': (1.0, 'period of /diagnostics [s, wall]', (0.1, 60.0)),
    'losses': (False, 'losses on (spin loss, bearing friction); false = the ideal case', None),
    'spin_loss': (True, 'spin loss at the six contacts (when losses)', None),
    'bearing_friction': (True, 'motor.friction_torque (when losses)', None),
    'traction_limit': (True, 'contacts slip above T_max = r mu_s N', None),
    'spin_form': ('polar', "spin moment form: 'polar' or 'axis'", _spin_loss.FORMS),
    'load_model': ('paper', "wheel load: 'paper' (2.5215 Nm) or 'rolling'", _vehicle.LOAD_MODELS),
    'force_model': ('contact', "F_i, F_o of eq. 3: 'contact' or 'paper' (see scvt_core.plant)",
                    FORCE_MODELS),
    'voltage': (-1.0, 'armature voltage [V]; < 0: motor.rated_voltage', (-1.0, 48.0)),
    'command_timeout': (0.2, 'HOLD when no shift command for this long [s, sim]', (0.001, 10.0)),
    'pivot_command_timeout': (0.2, 'switch motor off when no pivot command for this long [s]',
                              (0.001, 10.0)),
    'initial_variator_angle': (0.0, 'theta at start and reset [rad]', (-1.5, 1.5)),
    'initial_motor_speed': (-1.0, 'motor speed at start and reset [rad/s]; < 0: no-load '
                                  'steady state', (-1.0, 2000.0)),
    'current_noise': (0.0, 'std dev of the measured armature current [A]', (0.0, 100.0)),
    'voltage_noise': (0.0, 'std dev of the measured armature voltage [V]', (0.0, 100.0)),
    'angle_noise': (0.0, 'std dev of the measured variator angle [rad]', (0.0, 1.0)),
    'pivot_current_noise': (0.0, 'std dev of the measured switch current [A]', (0.0, 100.0)),
    'seed': (0, 'seed of the sensor noise', (0, 2 ** 31 - 1)),
    'frame_id': ('base_link', 'frame of scvt/state and odom child', None),
    'odom_frame': ('odom', 'odometry frame', None),
}
OPTION_KEYS = ('step', 'losses', 'spin_loss', 'bearing_friction', 'traction_limit',
               'spin_form', 'load_model', 'force_model', 'voltage', 'command_timeout',
               'pivot_command_timeout', 'initial_variator_angle', 'initial_motor_speed',
               'current_noise', 'voltage_noise', 'angle_noise', 'pivot_current_noise', 'seed')
JOINTS = ['input_shaft', 'left_wheel_joint', 'right_wheel_joint', 'variator_joint']




def _stamp(t: float) -> TimeMsg:
    ns = int(round(t * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class PlantNode(Node):

    def __init__(self):
        super().__init__('plant')
        defaults = mosts_params.flatten(mosts_params.load_parameters())
        self._physical = sorted(defaults)
        for name in self._physical:
            self.declare_parameter(name, defaults[name], _descriptor(
                name, defaults[name], f'physical parameter {name} [SI] (config/mosts.yaml)',
                SIGNED_RANGES.get(name, (0.0, 1.0e12))))
        for name, (default, desc, rng) in NODE_PARAMETERS.items():
            self.declare_parameter(name, default, _descriptor(name, default, desc, rng))
        values = {n: self.get_parameter(n).value for n in self._physical + list(NODE_PARAMETERS)}
        reason = self._check(values)
        if reason:
            raise ValueError(f'plant: invalid parameters: {reason}')
        self._v = values
        self._build(values, keep_state=False)

        self._pub_scvt = self.create_publisher(ScvtState, 'scvt/state', qos_profile_sensor_data)
        self._pub_motor = self.create_publisher(MotorState, 'motor/state', qos_profile_sensor_data)
        self._pub_pivot = self.create_publisher(PivotSwitchState, 'pivot_switch/state',
                                                qos_profile_sensor_data)
        self._pub_joint = self.create_publisher(JointState, 'joint_states', qos_profile_sensor_data)
        self._pub_odom = self.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', 10)
        # the 1 kHz command stream is taken in a batch at every integration tick (the
        # executor would apply it only between ticks anyway); see scvt_control drain.py
        self._rx = Drain(self)
        self._rx.subscribe(ShiftCommand, 'scvt/shift_command', self._on_shift,
                           QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(PivotSwitchCommand, 'pivot_switch/command', self._on_pivot,
                                 RELIABLE)
        self.create_service(Trigger, 'plant/reset', self._srv_reset)
        self.create_service(SetBool, 'plant/pause', self._srv_pause)
        self.create_service(SetPlantState, 'plant/set_state', self._srv_set_state)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._paused = False
        self._rejected = 0
        self._last_reject = ''
        # age of each shift command when the plant takes it (its stamp to the plant's
        # clock then), per diagnostics period: /diagnostics command_age_*
        self._command_age = LatencyHistogram()
        self._lag_steps = 0
        self._rtf_window = (time.monotonic(), self.plant.state.t)
        self._rtf_achieved = float('nan')
        self._sync()
        self._timer = self.create_timer(values['tick_period'], self._tick, clock=self._steady)
        self._diag_timer = self.create_timer(values['diagnostics_period'], self._diagnostics,
                                             clock=self._steady)
        self._scvt_msg, self._motor_msg = ScvtState(), MotorState()
        self._scvt_msg.header.frame_id = values['frame_id']
        self._motor_msg.header.frame_id = values['frame_id']
        self.get_logger().info(
            f"plant running: step {values['step'] * 1e3:g} ms, real-time factor "
            f"{values['real_time_factor']:g}, losses {'on' if values['losses'] else 'off'}, "
            f"publish_clock {values['publish_clock']}")

    # ---------------------------------------------------------------- configuration
    @staticmethod
    def _check(v: dict) -> str | None:
        for name, (default, _, rng) in NODE_PARAMETERS.items():
            x = v[name]
            if isinstance(default, bool):
                if not isinstance(x, bool):
                    return f'{name} must be a bool'
            elif isinstance(default, str):
                if not isinstance(x, str) or (rng is not None and x not in rng):
                    return f'{name} must be one of {rng}, got {x!r}' if rng else f'{name} must be a string'
            else:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    return f'{name} must be a finite number, got {x!r}'
                if isinstance(default, int) and not isinstance(x, int):
                    return f'{name} must be an integer'
                if rng is not None and not rng[0] <= x <= rng[1]:
                    return f'{name} must be within [{rng[0]}, {rng[1]}], got {x}'
        try:
            p = mosts_params.from_flat({n: v[n] for n in v if '.' in n})
            PlantOptions(**PlantNode._options_kw(v))
            if v['initial_variator_angle'] > p.scvt.variator_angle_max or \
                    v['initial_variator_angle'] < p.scvt.variator_angle_min:
                return 'initial_variator_angle outside the variator range'
        except ValueError as exc:
            return str(exc)
        return None

    @staticmethod
    def _options_kw(v: dict) -> dict:
        kw = {k: v[k] for k in OPTION_KEYS}
        kw['voltage'] = None if kw['voltage'] < 0 else float(kw['voltage'])
        kw['initial_motor_speed'] = (None if kw['initial_motor_speed'] < 0
                                     else float(kw['initial_motor_speed']))
        return kw

    def _build(self, v: dict, keep_state: bool):
        params = mosts_params.from_flat({n: v[n] for n in self._physical})
        opts = PlantOptions(**self._options_kw(v))
        old = self.plant.state if keep_state else None
        self.plant = Plant(params, opts)
        if old is not None:
            sp = params.scvt
            try:
                self.plant.set_state(min(max(old.variator_angle, sp.variator_angle_min),
                                         sp.variator_angle_max), 0.0, old.motor_speed,
                                     old.x, old.y, old.yaw)
                self.plant.state.t = old.t
            except ValueError:
                self.plant.state.t = old.t
        self._slow_every = max(1, int(round(1.0 / (v['slow_rate'] * opts.step))))
        self._k = 0
        self._pivot_latch = PivotStateLatch()

    def _on_set_parameters(self, changes):
        v = dict(self._v)
        for prm in changes:
            if prm.name in v:
                v[prm.name] = prm.value
        reason = self._check(v)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        rebuild = any(prm.name in self._physical or prm.name in OPTION_KEYS or
                      prm.name == 'slow_rate' for prm in changes)
        old = self._v
        self._v = v
        if rebuild:
            self._build(v, keep_state=True)
        if v['tick_period'] != old['tick_period']:
            self._timer.cancel()
            self._timer = self.create_timer(v['tick_period'], self._tick, clock=self._steady)
        self._sync()
        return SetParametersResult(successful=True)

    def _sync(self):
        """Wall/sim time reference (after start, pause, a rate change)."""
        self._wall_ref = time.monotonic()
        self._wall_epoch = time.time()
        self._sim_ref = self.plant.state.t

    # ---------------------------------------------------------------- callbacks
    def _reject(self, text: str):
        self._rejected += 1
        self._last_reject = text
        self.get_logger().warning(text, throttle_duration_sec=1.0)

    def _on_shift(self, msg: ShiftCommand):
        s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if s > 0.0 and not self._paused:
            self._command_age.add(self._clock_of(self._due()) - s)
        try:
            self.plant.set_shift_command(int(msg.mode), float(msg.shifting_force))
        except ValueError as exc:
            self._reject(str(exc))

    def _on_pivot(self, msg: PivotSwitchCommand):
        try:
            self.plant.set_pivot_command(int(msg.direction))
        except ValueError as exc:
            self._reject(str(exc))

    def _srv_reset(self, request, response):
        t = self.plant.state.t
        self.plant.reset()
        self.plant.state.t = t          # simulated time (and /clock) never goes back
        self._sync()
        response.success, response.message = True, 'plant reset to the initial state'
        return response

    def _srv_pause(self, request, response):
        self._paused = bool(request.data)
        self._sync()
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

    # ---------------------------------------------------------------- simulation
    def _due(self) -> float:
        """The simulated time that is due now (real_time_factor from the last reference)."""
        return self._sim_ref + (time.monotonic() - self._wall_ref) * self._v['real_time_factor']

    def _clock_of(self, t_sim: float) -> float:
        """The stamp [s] of simulated time t_sim: itself with publish_clock, else wall time."""
        if self._v['publish_clock']:
            return t_sim
        return self._wall_epoch + (t_sim - self._sim_ref) / self._v['real_time_factor']

    def _stamp_of(self, t_sim: float) -> TimeMsg:
        return _stamp(self._clock_of(t_sim))

    def _tick(self):
        try:
            self._rx.drain()
            self._integrate()
        except Exception:  # noqa: BLE001 - a shutdown (SIGINT/SIGTERM) mid-batch is not an error
            if self.context.ok():
                raise

    def _integrate(self):
        if self._paused:
            if self._v['publish_clock']:
                self._pub_clock.publish(ClockMsg(clock=_stamp(self.plant.state.t)))
            return
        v = self._v
        plant = self.plant
        dt = plant.options.step
        due = self._due()
        n = int((due - plant.state.t) / dt + 1e-9)
        cap = v['max_steps_per_tick']
        if n > cap:
            self._lag_steps += n - cap
            n = cap
            # fall behind rather than catch up later in a burst
            self._sim_ref = plant.state.t + cap * dt
            self._wall_ref = time.monotonic()
            self._wall_epoch = time.time()
        dec = v['state_decimation']
        latch = self._pivot_latch
        for _ in range(n):
            s = plant.step()
            self._k += 1
            if self._k % dec == 0:
                self._publish_fast(s)
            # pivot_switch/state as the driver publishes it: at slow_rate, and at once on
            # a change of the switch's state or an end stop (mosts_driver.conversion)
            d = s.pivot_motor_direction
            latch.observe(s.pivot_mode, d != 0, d, s.end_stop)
            slow = self._k % self._slow_every == 0
            if slow or latch.due:
                self._publish_pivot(s, latch.take())
            if slow:
                self._publish_slow(s)
        if n and v['publish_clock']:
            self._pub_clock.publish(ClockMsg(clock=_stamp(plant.state.t)))

    def _publish_fast(self, s):
        m = self.plant.sensors()
        stamp = self._stamp_of(s.t)
        a = self._scvt_msg
        a.header.stamp = stamp
        a.variator_angle = s.variator_angle
        a.variator_velocity = s.variator_velocity
        a.input_speed = s.motor_speed
        a.left_output_speed = s.output_speed_left
        a.right_output_speed = s.output_speed_right
        a.input_force = s.input_force
        a.output_force = s.output_force
        a.slip = s.slip
        a.traction_margin = s.traction_margin
        self._pub_scvt.publish(a)
        b = self._motor_msg
        b.header.stamp = stamp
        b.armature_voltage = m.armature_voltage
        b.armature_current = m.armature_current
        b.speed = s.motor_speed
        self._pub_motor.publish(b)

    def _publish_pivot(self, s, end_stop: bool):
        p = PivotSwitchState()
        p.header.stamp = self._stamp_of(s.t)
        p.header.frame_id = self._v['frame_id']
        p.mode = s.pivot_mode
        p.motor_on = s.pivot_motor_direction != 0
        p.motor_direction = s.pivot_motor_direction
        p.motor_current = self.plant.sensors().pivot_current
        p.end_stop = end_stop
        self._pub_pivot.publish(p)

    def _publish_slow(self, s):
        stamp = self._stamp_of(s.t)
        j = JointState()
        j.header.stamp = stamp
        j.name = JOINTS
        j.position = [s.input_angle, s.wheel_angle_left, s.wheel_angle_right, s.variator_angle]
        j.velocity = [s.motor_speed, s.wheel_speed_left, s.wheel_speed_right, s.variator_velocity]
        self._pub_joint.publish(j)
        o = Odometry()
        o.header.stamp = stamp
        o.header.frame_id = self._v['odom_frame']
        o.child_frame_id = self._v['frame_id']
        o.pose.pose.position.x = s.x
        o.pose.pose.position.y = s.y
        o.pose.pose.orientation.z = math.sin(0.5 * s.yaw)
        o.pose.pose.orientation.w = math.cos(0.5 * s.yaw)
        o.twist.twist.linear.x = s.v
        o.twist.twist.angular.z = s.yaw_rate
        self._pub_odom.publish(o)

    def _diagnostics(self):
        s = self.plant.state
        now = time.monotonic()
        w0, t0 = self._rtf_window
        if now > w0:
            self._rtf_achieved = (s.t - t0) / (now - w0)
        self._rtf_window = (now, s.t)
        st = DiagnosticStatus(name='plant: simulation', hardware_id='mosts_sim')
        target = self._v['real_time_factor']
        if self._paused:
            st.level, st.message = DiagnosticStatus.OK, 'paused'
        elif math.isfinite(self._rtf_achieved) and self._rtf_achieved < 0.9 * target:
            st.level = DiagnosticStatus.WARN
            st.message = (f'behind real time: achieved factor {self._rtf_achieved:.2f} '
                          f'< target {target:g}')
        elif s.watchdog:
            st.level, st.message = DiagnosticStatus.WARN, 'shift command watchdog: HOLD'
        else:
            st.level, st.message = DiagnosticStatus.OK, 'running'
        kv = [('sim_time', f'{s.t:.3f}'), ('real_time_factor_target', f'{target:g}'),
              ('real_time_factor_achieved', f'{self._rtf_achieved:.3f}'),
              ('lagged_steps', str(self._lag_steps)), ('shift_mode', str(s.shift_mode)),
              ('watchdog_hold', str(s.watchdog)),
              ('last_shift_command_time', f'{self.plant.last_shift_command_time:.6f}'),
              ('slip', str(s.slip)),
              ('traction_margin', f'{s.traction_margin:.3f}'),
              ('pivot_mode', str(s.pivot_mode)), ('energy_abs_J', f'{s.absolute_energy:.2f}'),
              ('rejected_commands', str(self._rejected)), ('last_rejection', self._last_reject),
              *self._command_age.summary_ms('command_age')]
        st.values = [KeyValue(key=k, value=v) for k, v in kv]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self._stamp_of(s.t)
        self._pub_diag.publish(arr)
        self._command_age.reset()


def main(args=None):
    return run_node(PlantNode, 'plant', args, executor_kind='events')


if __name__ == '__main__':
    main()
