"""mosts_driver/driver: managed (lifecycle) node bridging the MOSTS microcontroller.

The hardware interface of docs/interfaces.md (HW rows), indistinguishable from
mosts_sim/plant: publishes scvt/state, motor/state (every telemetry frame),
pivot_switch/state, joint_states, odom (slow_rate) and /diagnostics; subscribes
scvt/shift_command and pivot_switch/command.

Lifecycle: configure opens and checks the link (FAILURE with a reason: wrong port,
permission, no hello, version mismatch); activate lets commands flow; deactivate sends
the safe command (HOLD, pivot OFF) and waits for its acknowledgement; cleanup closes the
port. ``autostart`` configures and activates on start.

All port I/O runs in the LinkWorker thread (mosts_driver.worker); executor callbacks
only store commands. Conversion and odometry: mosts_driver.conversion (pure).
"""
from __future__ import annotations

import math
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.time import Time
from scvt_msgs.msg import MotorState, PivotSwitchCommand, PivotSwitchState, ScvtState, \
    ShiftCommand
from sensor_msgs.msg import JointState

from .. import protocol as P
from ..conversion import (Calibration, CalibrationError, Decimator, Geometry,
                         PivotStateLatch, TelemetryConverter)
from ..link import LinkState
from ..worker import LinkWorker, WorkerConfig

COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
JOINT_NAMES = ['input_shaft', 'left_wheel_joint', 'right_wheel_joint', 'variator_joint']

_F = ParameterType.PARAMETER_DOUBLE


def _frange(lo, hi):
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


# name: (default, description, (lo, hi) or None)
LINK_PARAMETERS = {
    'port': ('/tmp/mosts_mcu', 'serial device of the MCU (udev symlink)', None),
    'baudrate': (921600, 'serial baud rate (ignored by a pty)', (1200, 4000000)),
    'autostart': (False, 'configure and activate on start', None),
    'hello_timeout': (5.0, 'configure waits this long for the MCU hello [s]', (0.1, 60.0)),
    'stale_periods': (3.0, 'telemetry is stale after this many telemetry periods', (1.0, 1000.0)),
    'min_stale_timeout': (0.02, 'floor of the stale timeout [s] (0: stale_periods only)',
                          (0.0, 10.0)),
    'command_timeout': (0.2, 'a ROS command older than this gives HOLD / OFF [s]', (0.01, 1.0)),
    'ack_timeout': (0.5, 'deactivate waits this long for the safe ack [s]', (0.01, 10.0)),
    'reconnect_backoff_min': (0.05, 'first reconnect delay [s]', (0.001, 10.0)),
    'reconnect_backoff_max': (1.0, 'largest reconnect delay [s]', (0.001, 60.0)),
    'slow_rate': (100.0, 'rate of joint_states, odom, pivot_switch/state [Hz]', (1.0, 1000.0)),
    'velocity_window': (0.005, 'speeds from count differences over this MCU time [s]',
                        (0.0005, 1.0)),
    'slip_speed_tolerance': (1.0, 'kinematic slip: absolute speed tolerance [rad/s]',
                             (0.0, 1000.0)),
    'slip_relative_tolerance': (0.1, 'kinematic slip: relative speed tolerance [-]',
                                (0.0, 10.0)),
    'frame_id': ('base_link', 'frame of scvt/state and the odometry child frame', None),
    'odom_frame_id': ('odom', 'fixed odometry frame', None),
}
CALIBRATION_DESCRIPTIONS = {
    'input_counts_per_rev': 'input-shaft encoder counts per turn',
    'output_counts_per_rev': 'output-shaft encoder counts per turn',
    'input_sign': '+1/-1 counting direction of the input encoder',
    'left_sign': '+1/-1 counting direction of the left output encoder (+ forward)',
    'right_sign': '+1/-1 counting direction of the right output encoder (+ forward)',
    'variator_radians_per_count': 'variator-angle sensor scale [rad/count]',
    'variator_zero_count': 'variator-angle sensor code at theta = 0',
    'motor_voltage_gain': 'armature voltage ADC gain [V/code]',
    'motor_voltage_offset': 'armature voltage ADC code at 0 V',
    'motor_current_gain': 'armature current ADC gain [A/code]',
    'motor_current_offset': 'armature current ADC code at 0 A',
    'pivot_current_gain': 'pivot-switch current ADC gain [A/code]',
    'pivot_current_offset': 'pivot-switch current ADC code at 0 A',
}
PHYSICAL_PARAMETERS = {
    'vehicle.wheel_radius': (0.080, 'wheel radius [m]'),
    'vehicle.track_width': (0.40, 'distance between the wheels [m]'),
    'vehicle.wheel_gear_ratio': (4.0, 'output-shaft speed / wheel speed [-]'),
    'scvt.input_contact_radius': (0.020, 'r_i, input disc contact radius [m]'),
    'scvt.output_contact_radius': (0.020, 'r_o, output disc contact radius [m]'),
    'scvt.shifting_force_max': (5.0, '|F_s| limit; larger commands are refused (HOLD) [N]'),
}
# parameters that shape the link: only changed while unconfigured
_CONFIG_TIME = ((set(LINK_PARAMETERS) - {'ack_timeout', 'autostart'})
                | {'calibration.' + k for k in CALIBRATION_DESCRIPTIONS}
                | set(PHYSICAL_PARAMETERS))


def _yaw_to_quaternion(yaw):
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class MostsDriver(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('driver', **kwargs)
        for name, (default, desc, rng) in LINK_PARAMETERS.items():
            d = ParameterDescriptor(description=desc)
            if rng is not None and isinstance(default, float):
                d.floating_point_range = _frange(*rng)
            elif rng is not None:
                d.integer_range = [IntegerRange(from_value=rng[0], to_value=rng[1], step=1)]
            self.declare_parameter(name, default, d)
        cal = Calibration()
        for k, desc in CALIBRATION_DESCRIPTIONS.items():
            self.declare_parameter('calibration.' + k, float(getattr(cal, k)),
                                   ParameterDescriptor(description=desc, type=_F))
        for name, (default, desc) in PHYSICAL_PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=desc + ' (config/mosts.yaml)', type=_F,
                floating_point_range=_frange(1e-6, 1e3)))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._worker: LinkWorker | None = None
        self._active = False
        self._pubs: dict = {}
        self._subs: list = []
        self._slow = Decimator(0.01)
        self._pivot_latch = PivotStateLatch()
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        # 50 Hz supervision tick: proves the executor stays free while the link is down
        self._tick_period = 0.02
        self._tick_count = 0
        self._tick_last = None
        self._tick_late_max = 0.0
        self._tick_timer = self.create_timer(self._tick_period, self._on_tick)
        self._last_level = None
        self._lock = threading.Lock()

    # ---- parameters -------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        configured = self._worker is not None
        values = {p.name: p.value for p in params}
        for name, v in values.items():
            if configured and name in _CONFIG_TIME:
                return SetParametersResult(successful=False, reason=(
                    f'{name} takes effect at configure: deactivate and clean up the driver '
                    'first'))
            if isinstance(v, float) and not math.isfinite(v):
                return SetParametersResult(successful=False, reason=f'{name} must be finite')
        lo = values.get('reconnect_backoff_min', self._get('reconnect_backoff_min'))
        hi = values.get('reconnect_backoff_max', self._get('reconnect_backoff_max'))
        if lo is not None and hi is not None and lo > hi:
            return SetParametersResult(successful=False, reason=(
                'reconnect_backoff_min must not exceed reconnect_backoff_max'))
        if 'port' in values and not str(values['port']).strip():
            return SetParametersResult(successful=False, reason='port must not be empty')
        cal_values = {k: v for k, v in values.items() if k.startswith('calibration.')}
        if cal_values:
            try:
                current = {('calibration.' + k): self._get('calibration.' + k)
                           for k in CALIBRATION_DESCRIPTIONS}
                current.update(cal_values)
                Calibration.from_flat({k: v for k, v in current.items() if v is not None})
            except (CalibrationError, TypeError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _get(self, name):
        try:
            return self.get_parameter(name).value
        except Exception:  # noqa: BLE001 - not yet declared during declaration
            return None

    # ---- lifecycle --------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        g = self._get
        try:
            cal = Calibration.from_flat({'calibration.' + k: g('calibration.' + k)
                                         for k in CALIBRATION_DESCRIPTIONS})
            geo = Geometry.from_flat({k: g(k) for k in PHYSICAL_PARAMETERS
                                      if k in Geometry.PARAMETER_NAMES})
        except (CalibrationError, TypeError, ValueError) as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        cfg = WorkerConfig(
            path=g('port'), baudrate=int(g('baudrate')), hello_timeout=g('hello_timeout'),
            stale_periods=g('stale_periods'), min_stale_timeout=g('min_stale_timeout'),
            command_timeout=g('command_timeout'), backoff_initial=g('reconnect_backoff_min'),
            backoff_max=g('reconnect_backoff_max'),
            shifting_force_max=g('scvt.shifting_force_max'))
        conv = TelemetryConverter(cal, geo, velocity_window=g('velocity_window'),
                                  slip_abs_tolerance=g('slip_speed_tolerance'),
                                  slip_rel_tolerance=g('slip_relative_tolerance'))
        self._frame_id, self._odom_frame = g('frame_id'), g('odom_frame_id')
        self._slow = Decimator(1.0 / g('slow_rate'))
        self._pivot_latch = PivotStateLatch()
        self._pubs = {
            'scvt': self.create_lifecycle_publisher(ScvtState, 'scvt/state',
                                                    qos_profile_sensor_data),
            'motor': self.create_lifecycle_publisher(MotorState, 'motor/state',
                                                     qos_profile_sensor_data),
            'pivot': self.create_lifecycle_publisher(PivotSwitchState, 'pivot_switch/state',
                                                     qos_profile_sensor_data),
            'joints': self.create_lifecycle_publisher(JointState, 'joint_states',
                                                      qos_profile_sensor_data),
            'odom': self.create_lifecycle_publisher(Odometry, 'odom', qos_profile_sensor_data),
        }
        worker = LinkWorker(cfg, conv, on_sample=self._on_sample, on_event=self._on_event)
        self.get_logger().info(f'opening {cfg.path} and waiting for the MCU hello '
                               f'(up to {cfg.hello_timeout:g} s)')
        res = worker.connect()
        if not res.ok:
            worker.destroy()
            self._destroy_entities()
            self.get_logger().error(f'configure failed: {res.reason}')
            self._publish_diagnostics(override=(DiagnosticStatus.ERROR, res.reason))
            return TransitionCallbackReturn.FAILURE
        self._worker = worker
        self._subs = [
            self.create_subscription(ShiftCommand, 'scvt/shift_command', self._on_shift,
                                     COMMAND_QOS),
            self.create_subscription(PivotSwitchCommand, 'pivot_switch/command',
                                     self._on_pivot, COMMAND_QOS),
        ]
        self.get_logger().info(f'configured: {res.reason}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)      # enables the lifecycle publishers
        self._active = True
        self._worker.set_active(True)
        self.get_logger().info('active: commands flow to the MCU')
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        ok, reason = self._worker.send_safe_and_wait(self._get('ack_timeout'))
        if ok:
            self.get_logger().info(f'deactivated: {reason}')
        else:
            # Still deactivate: no command flows any more and the MCU watchdog holds.
            self.get_logger().error(f'deactivated: {reason}')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_link()
        self.get_logger().info('cleaned up: port closed')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_link(send_safe=True)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_link(send_safe=True)
        return TransitionCallbackReturn.SUCCESS

    def _shutdown_link(self, send_safe: bool = False) -> None:
        self._active = False
        w, self._worker = self._worker, None
        if w is not None:
            if send_safe:
                w.send_safe_and_wait(0.1)
            w.destroy()
        self._destroy_entities()

    def _destroy_entities(self) -> None:
        for s in self._subs:
            self.destroy_subscription(s)
        self._subs = []
        for p in self._pubs.values():
            self.destroy_lifecycle_publisher(p)
        self._pubs = {}

    def destroy_node(self):
        try:
            self._shutdown_link(send_safe=True)
        except Exception:  # noqa: BLE001 - shutting down regardless
            pass
        return super().destroy_node()

    # ---- commands (executor thread: store only) -----------------------------------
    def _on_shift(self, msg: ShiftCommand) -> None:
        w = self._worker
        if w is None or not self._active:
            return
        reason = w.shift_command(int(msg.mode), float(msg.shifting_force))
        if reason:
            self.get_logger().warn(f'shift command refused, HOLD: {reason}',
                                   throttle_duration_sec=1.0)

    def _on_pivot(self, msg: PivotSwitchCommand) -> None:
        w = self._worker
        if w is None or not self._active:
            return
        reason = w.pivot_command(int(msg.direction))
        if reason:
            self.get_logger().warn(f'pivot command refused, OFF: {reason}',
                                   throttle_duration_sec=1.0)

    # ---- telemetry (I/O thread) ------------------------------------------------------
    def _stamp(self, sample_mono: float):
        now_ros = self.get_clock().now().nanoseconds
        ns = now_ros - int((time.monotonic() - sample_mono) * 1e9)
        return Time(nanoseconds=max(0, ns)).to_msg()

    def _on_sample(self, s, t: P.Telemetry) -> None:
        if not self._active or not self._pubs:
            return
        pubs = self._pubs
        stamp = self._stamp(s.stamp)
        m = ScvtState()
        m.header.stamp = stamp
        m.header.frame_id = self._frame_id
        m.variator_angle = s.variator_angle
        m.variator_velocity = s.variator_velocity
        m.input_speed = s.input_speed
        m.left_output_speed = s.left_output_speed
        m.right_output_speed = s.right_output_speed
        m.input_force = math.nan
        m.output_force = math.nan
        m.slip = s.slip
        m.traction_margin = math.nan
        pubs['scvt'].publish(m)
        mm = MotorState()
        mm.header.stamp = stamp
        mm.header.frame_id = self._frame_id
        mm.armature_voltage = s.motor_voltage
        mm.armature_current = s.motor_current
        mm.speed = s.input_speed
        pubs['motor'].publish(mm)
        # slow topics on the sample time (host-mapped: continuous across MCU resets);
        # pivot_switch/state also at once when the switch's discrete state changes or an
        # end stop is seen, with the end stop of any frame since the last one (an event
        # the decimation must not lose)
        latch = self._pivot_latch
        latch.observe(s.pivot_mode, s.pivot_motor_on, s.pivot_direction, s.end_stop)
        slow = self._slow.due(s.stamp)
        if slow or latch.due:
            ps = PivotSwitchState()
            ps.header.stamp = stamp
            ps.header.frame_id = self._frame_id
            ps.mode = int(s.pivot_mode)
            ps.motor_on = s.pivot_motor_on
            ps.motor_direction = int(s.pivot_direction) if s.pivot_motor_on else 0
            ps.motor_current = s.pivot_current
            ps.end_stop = latch.take()
            pubs['pivot'].publish(ps)
        if not slow:
            return
        conv = self._worker.converter if self._worker else None
        if conv is None:
            return
        js = JointState()
        js.header.stamp = stamp
        js.name = list(JOINT_NAMES)
        wa = conv.wheel_angle
        js.position = [s.input_angle, wa(s.left_output_angle), wa(s.right_output_angle),
                       s.variator_angle]
        js.velocity = [s.input_speed, wa(s.left_output_speed), wa(s.right_output_speed),
                       s.variator_velocity]
        pubs['joints'].publish(js)
        od = Odometry()
        od.header.stamp = stamp
        od.header.frame_id = self._odom_frame
        od.child_frame_id = self._frame_id
        od.pose.pose.position.x = s.x
        od.pose.pose.position.y = s.y
        q = _yaw_to_quaternion(s.yaw)
        (od.pose.pose.orientation.x, od.pose.pose.orientation.y,
         od.pose.pose.orientation.z, od.pose.pose.orientation.w) = q
        od.twist.twist.linear.x = s.linear_velocity
        od.twist.twist.angular.z = s.yaw_rate
        pubs['odom'].publish(od)

    def _on_event(self, level: str, text: str) -> None:
        log = self.get_logger()
        if level == 'error':
            log.error(text)
            self._publish_diagnostics()
        elif level == 'warn':
            log.warning(text)
        else:
            log.info(text)

    # ---- 50 Hz tick and diagnostics ------------------------------------------------------
    def _on_tick(self) -> None:
        now = time.monotonic()
        if self._tick_last is not None:
            late = abs(now - self._tick_last - self._tick_period)
            self._tick_late_max = max(self._tick_late_max, late)
        self._tick_last = now
        self._tick_count += 1

    def _publish_diagnostics(self, override=None) -> None:
        with self._lock:
            st = DiagnosticStatus()
            st.name = 'mosts_driver: link'
            st.hardware_id = str(self._get('port'))
            w = self._worker
            kv = {'executor_ticks': self._tick_count,
                  'executor_tick_late_max': f'{self._tick_late_max:.4f}'}
            self._tick_late_max = 0.0
            if override is not None:
                st.level, st.message = override
                kv['link_state'] = 'closed'
            elif w is None:
                st.level, st.message = DiagnosticStatus.OK, 'unconfigured (port closed)'
                kv['link_state'] = LinkState.CLOSED.value
            else:
                snap = w.snapshot()
                kv.update(snap)
                state = snap['link_state']
                if state == LinkState.OK.value:
                    st.level = DiagnosticStatus.OK
                    st.message = 'telemetry fresh' + ('' if self._active else ' (inactive)')
                elif state == LinkState.WAITING_HELLO.value:
                    st.level = DiagnosticStatus.WARN
                    st.message = snap['link_reason']
                else:
                    st.level = DiagnosticStatus.ERROR
                    st.message = snap['link_reason']
                if snap['mcu_faults'] and st.level != DiagnosticStatus.ERROR:
                    st.level = DiagnosticStatus.ERROR
                    st.message = 'MCU faults: ' + P.Fault.describe(snap['mcu_faults'])
            st.values = [KeyValue(key=str(k), value=str(v)) for k, v in kv.items()]
            arr = DiagnosticArray()
            arr.header.stamp = self.get_clock().now().to_msg()
            arr.status = [st]
            try:
                self._diag_pub.publish(arr)
            except Exception:  # noqa: BLE001 - during shutdown the context may be gone
                pass


def main(args=None):
    # The I/O thread handles 1 kHz telemetry: a 1 ms GIL switch interval (default 5 ms)
    # keeps the executor's timers responsive.
    sys.setswitchinterval(0.001)
    rclpy.init(args=args)
    node = MostsDriver()
    try:
        if node.get_parameter('autostart').value:
            if node.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                node.trigger_activate()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - rclpy 7.1.6: a SIGINT/SIGTERM while the executor
        # builds its wait set raises RCLError from an already shut-down context
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
