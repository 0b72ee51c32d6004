"""
The driver node's parameters as data, their checks, and what they build (pure Python).

Each parameter: ``name: (default, description, (lo, hi) or None)``; the node declares
them (scvt_ros.parameters), with the physical ones of config/mosts.yaml. Values are the
node's, in config/driver.yaml; the defaults owned by the graph contract (slow rate,
frames) come from scvt_core.interfaces.
"""
from __future__ import annotations

from scvt_core import interfaces as graph
from scvt_core import params as mosts_params

from .conversion import Calibration, TelemetryConverter
from .engine import LinkConfig

__all__ = ['NODE_PARAMETERS', 'CALIBRATION_PARAMETERS', 'RUN_TIME', 'check',
           'build_converter', 'link_config']

NODE_PARAMETERS = {
    'port': ('/tmp/mosts_mcu', 'serial device of the MCU (udev symlink)', None),
    'baudrate': (921600, 'serial baud rate (ignored by a pty)', (1200, 4000000)),
    'autostart': (False, 'configure and activate at start and after a failure', None),
    'autostart_retry_min': (0.5, 'first autostart retry delay [s]', (0.01, 60.0)),
    'autostart_retry_max': (5.0, 'largest autostart retry delay [s]', (0.01, 600.0)),
    'hello_timeout': (5.0, 'no MCU hello this long after opening the port is an error (the '
                      'link keeps asking) [s]', (0.1, 60.0)),
    'stale_periods': (3.0, 'telemetry is stale after this many periods', (1.0, 1000.0)),
    'min_stale_timeout': (0.02, 'floor of the stale timeout [s]', (0.0, 10.0)),
    'command_timeout': (graph.SHIFT_COMMAND_TIMEOUT, 'a shift command older than this gives HOLD '
                        '[s] (scvt_core.interfaces.SHIFT_COMMAND_TIMEOUT)', (0.005, 1.0)),
    'pivot_command_timeout': (graph.PIVOT_COMMAND_TIMEOUT, 'a pivot command older than this '
                              'stops the switch motor [s]', (0.01, 1.0)),
    'ack_timeout': (0.5, 'the safe command is acknowledged within this [s]', (0.01, 10.0)),
    'reconnect_backoff_min': (0.05, 'first reconnect delay [s]', (0.001, 10.0)),
    'reconnect_backoff_max': (1.0, 'largest reconnect delay [s]', (0.001, 60.0)),
    'slow_rate': (graph.SLOW_RATE, 'odom, joint_states, /tf, pivot_switch/state [Hz] '
                  '(scvt_core.interfaces.SLOW_RATE)', (1.0, 1000.0)),
    'velocity_bandwidth': (30.0, 'natural frequency of the speed filters [Hz]', (1.0, 400.0)),
    'velocity_damping': (0.707, 'damping ratio of the speed filters [-]', (0.3, 3.0)),
    'slip_speed_tolerance': (1.0, 'kinematic slip: absolute tolerance [rad/s]', (0.0, 1000.0)),
    'slip_relative_tolerance': (0.1, 'kinematic slip: relative tolerance [-]', (0.0, 10.0)),
    'base_frame_id': (graph.BASE_FRAME, 'robot frame (scvt/state, odom child)', None),
    'odom_frame_id': (graph.ODOM_FRAME, 'odometry frame', None),
    'publish_tf': (True, 'broadcast odom -> base_link on /tf', None),
}
_CAL = Calibration()
CALIBRATION_PARAMETERS = {
    'calibration.' + name: (float(getattr(_CAL, name)), text, None) for name, text in (
        ('input_counts_per_rev', 'input-shaft encoder counts per turn'),
        ('output_counts_per_rev', 'output-shaft encoder counts per turn'),
        ('input_sign', '+1/-1 counting direction of the input encoder'),
        ('left_sign', '+1/-1 counting direction of the left output encoder (+ forward)'),
        ('right_sign', '+1/-1 counting direction of the right output encoder (+ forward)'),
        ('variator_radians_per_count', 'variator-angle sensor scale [rad/count]'),
        ('variator_zero_count', 'variator-angle sensor code at theta = 0'),
        ('motor_voltage_gain', 'armature voltage ADC gain [V/code]'),
        ('motor_voltage_offset', 'armature voltage ADC code at 0 V'),
        ('motor_current_gain', 'armature current ADC gain [A/code]'),
        ('motor_current_offset', 'armature current ADC code at 0 A'),
        ('pivot_current_gain', 'pivot-switch current ADC gain [A/code]'),
        ('pivot_current_offset', 'pivot-switch current ADC code at 0 A'))}
# changed at any time; every other parameter is taken at configure
RUN_TIME = frozenset({'ack_timeout', 'autostart', 'autostart_retry_min',
                      'autostart_retry_max'})


def check(values: dict) -> str | None:
    """Why a complete set of values (node, calibration, physical) is refused, or None."""
    v = values
    if v['reconnect_backoff_min'] > v['reconnect_backoff_max']:
        return 'reconnect_backoff_min must not exceed reconnect_backoff_max'
    if v['autostart_retry_min'] > v['autostart_retry_max']:
        return 'autostart_retry_min must not exceed autostart_retry_max'
    if not str(v['port']).strip():
        return 'port must not be empty'
    try:
        build_converter(v)
    except ValueError as exc:
        return str(exc)
    return None


def build_converter(values: dict) -> TelemetryConverter:
    """Return the telemetry converter of these values; ValueError (named) if one is invalid."""
    v = values
    params = mosts_params.from_node_values(v)
    cal = Calibration.from_flat({k: x for k, x in v.items() if k.startswith('calibration.')})
    return TelemetryConverter(cal, params, v['velocity_bandwidth'], v['velocity_damping'],
                              v['slip_speed_tolerance'], v['slip_relative_tolerance'])


def link_config(values: dict, shifting_force_max: float) -> LinkConfig:
    v = values
    return LinkConfig(
        path=v['port'], hello_timeout=v['hello_timeout'], stale_periods=v['stale_periods'],
        min_stale_timeout=v['min_stale_timeout'], command_timeout=v['command_timeout'],
        pivot_command_timeout=v['pivot_command_timeout'],
        backoff_initial=v['reconnect_backoff_min'], backoff_max=v['reconnect_backoff_max'],
        ack_timeout=v['ack_timeout'], shifting_force_max=shifting_force_max)
