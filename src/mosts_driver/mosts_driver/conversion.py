"""Telemetry -> SI conversion, encoder unwrapping and wheel odometry (pure Python).

No rclpy and no scvt_control import (mosts_driver depends only on scvt_msgs): the
handful of kinematic relations the driver needs live here once.

* Encoder counts are int32 that wrap; positions are accumulated from modular deltas, so
  crossing 2**31 - 1 -> -2**31 gives no jump. The MCU clock is a wrapping u32 of us.
* Speeds are count differences over a short window of MCU time (not host time).
* Wheel odometry integrates the wheel-angle increments (exact for arcs).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

from . import protocol as P

__all__ = ['wrap_delta', 'Unwrapper', 'Calibration', 'Geometry', 'VelocityEstimator',
           'Odometry', 'ClockMapper', 'Sample', 'TelemetryConverter', 'kinematic_slip',
           'CalibrationError', 'Decimator', 'PivotStateLatch']

TWO_PI = 2.0 * math.pi


class CalibrationError(ValueError):
    """A calibration or geometry value is invalid; the message names it."""


def wrap_delta(new: int, old: int, bits: int = 32) -> int:
    """Signed difference new - old of two wrapping ``bits``-bit counters."""
    m = 1 << bits
    half = m >> 1
    return ((int(new) - int(old) + half) % m) - half


class Unwrapper:
    """Continuous value of a wrapping counter (Python int, unbounded)."""

    def __init__(self, bits: int = 32):
        self.bits = bits
        self.last: int | None = None
        self.value = 0

    def update(self, raw: int) -> int:
        if self.last is not None:
            self.value += wrap_delta(raw, self.last, self.bits)
        self.last = int(raw)
        return self.value

    def reseed(self) -> None:
        """The counter restarted (MCU reset): next raw value is a new baseline, the
        accumulated value continues from where it was (no jump)."""
        self.last = None


def _check_positive(name, v):
    if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            and v > 0):
        raise CalibrationError(f'{name} must be a finite number > 0, got {v!r}')


def _check_finite(name, v):
    if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
        raise CalibrationError(f'{name} must be a finite number, got {v!r}')


@dataclass(frozen=True)
class Calibration:
    """Counts and ADC codes -> SI. Defaults equal config/driver.yaml (see its comments)."""
    input_counts_per_rev: float = 4000.0      # quadrature counts per input-shaft turn
    output_counts_per_rev: float = 4000.0     # per output-shaft turn
    input_sign: float = 1.0                   # +1/-1: encoder direction -> REP-103
    left_sign: float = 1.0
    right_sign: float = 1.0
    variator_radians_per_count: float = TWO_PI / 16384.0   # 14-bit absolute sensor
    variator_zero_count: float = 0.0          # raw value at theta = 0
    motor_voltage_gain: float = 20.0 / 32768.0   # V per ADC code
    motor_voltage_offset: float = 32768.0        # ADC code at 0 V
    motor_current_gain: float = 120.0 / 32768.0  # A per ADC code
    motor_current_offset: float = 32768.0        # ADC code at 0 A
    pivot_current_gain: float = 5.0 / 65535.0    # A per ADC code
    pivot_current_offset: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith('_sign'):
                if v not in (1.0, -1.0):
                    raise CalibrationError(f'calibration.{f.name} must be +1 or -1, got {v!r}')
            elif f.name.endswith(('_offset', '_zero_count')):
                _check_finite('calibration.' + f.name, v)
            else:
                _check_positive('calibration.' + f.name, v)

    # forward (driver) ------------------------------------------------------------
    def input_angle(self, counts: int) -> float:
        return self.input_sign * TWO_PI * counts / self.input_counts_per_rev

    def output_angle(self, counts: int, side: str) -> float:
        sign = self.left_sign if side == 'left' else self.right_sign
        return sign * TWO_PI * counts / self.output_counts_per_rev

    def variator_angle(self, raw: int) -> float:
        return (raw - self.variator_zero_count) * self.variator_radians_per_count

    def motor_voltage(self, adc: int) -> float:
        return (adc - self.motor_voltage_offset) * self.motor_voltage_gain

    def motor_current(self, adc: int) -> float:
        return (adc - self.motor_current_offset) * self.motor_current_gain

    def pivot_current(self, adc: int) -> float:
        return (adc - self.pivot_current_offset) * self.pivot_current_gain

    # inverse (the MCU emulator uses these, so both ends share one calibration) ------
    def input_counts(self, angle: float) -> float:
        return self.input_sign * angle * self.input_counts_per_rev / TWO_PI

    def output_counts(self, angle: float, side: str) -> float:
        sign = self.left_sign if side == 'left' else self.right_sign
        return sign * angle * self.output_counts_per_rev / TWO_PI

    def variator_raw(self, angle: float) -> int:
        return int(round(angle / self.variator_radians_per_count + self.variator_zero_count))

    @staticmethod
    def _adc(value: float, gain: float, offset: float) -> int:
        if not math.isfinite(value):
            return 0
        return int(min(65535, max(0, round(value / gain + offset))))

    def motor_voltage_adc(self, volts: float) -> int:
        return self._adc(volts, self.motor_voltage_gain, self.motor_voltage_offset)

    def motor_current_adc(self, amps: float) -> int:
        return self._adc(amps, self.motor_current_gain, self.motor_current_offset)

    def pivot_current_adc(self, amps: float) -> int:
        return self._adc(amps, self.pivot_current_gain, self.pivot_current_offset)

    @classmethod
    def from_flat(cls, values: dict, prefix: str = 'calibration.') -> 'Calibration':
        kw = {}
        names = {f.name for f in fields(cls)}
        for k, v in values.items():
            if not k.startswith(prefix):
                continue
            name = k[len(prefix):]
            if name not in names:
                raise CalibrationError(f'unknown calibration parameter {k!r}')
            kw[name] = float(v)
        return cls(**kw)


@dataclass(frozen=True)
class Geometry:
    """The physical parameters the driver needs (dotted names of config/mosts.yaml)."""
    wheel_radius: float = 0.080           # vehicle.wheel_radius [m]
    track_width: float = 0.40             # vehicle.track_width [m]
    wheel_gear_ratio: float = 4.0         # vehicle.wheel_gear_ratio, output shaft / wheel
    input_contact_radius: float = 0.020   # scvt.input_contact_radius r_i [m]
    output_contact_radius: float = 0.020  # scvt.output_contact_radius r_o [m]

    PARAMETER_NAMES = {
        'vehicle.wheel_radius': 'wheel_radius', 'vehicle.track_width': 'track_width',
        'vehicle.wheel_gear_ratio': 'wheel_gear_ratio',
        'scvt.input_contact_radius': 'input_contact_radius',
        'scvt.output_contact_radius': 'output_contact_radius',
    }

    def __post_init__(self):
        for dotted, name in self.PARAMETER_NAMES.items():
            _check_positive(dotted, getattr(self, name))

    @classmethod
    def from_flat(cls, values: dict) -> 'Geometry':
        return cls(**{n: float(values[d]) for d, n in cls.PARAMETER_NAMES.items()
                      if d in values})

    def speed_ratio(self, theta: float) -> float:
        """Eq. (1) of the paper: omega_out / omega_in = (r_i / r_o) tan(theta)."""
        return self.input_contact_radius / self.output_contact_radius * math.tan(theta)


class Decimator:
    """``due(t)`` is true once per ``period`` of sample time, on a steady cadence; a jump
    of the time base (backwards by more than ``resync`` s, or forwards past a period)
    restarts the cadence."""

    def __init__(self, period: float, resync: float = 1.0):
        _check_positive('period', period)
        self.period, self.resync = period, resync
        self._next = -math.inf

    def due(self, t: float) -> bool:
        if self._next - self.resync <= t + 1e-9 < self._next:
            return False
        if abs(t - self._next) < self.period:
            self._next += self.period
        else:
            self._next = t + self.period
        return True


class PivotStateLatch:
    """What pivot_switch/state must carry between two decimated publications.

    The switch's discrete state (mode, motor on, direction) and the end-stop flag are
    events, not samples: the sequencer decides on them, and a 100 Hz decimation of 1 kHz
    telemetry (or a burst of frames after a host stall) can skip the few frames that
    carried them. ``observe`` every frame; ``due`` is true when the discrete state or the
    end-stop flag differs from what was last published; ``take`` returns the end-stop
    flag to publish (true if any frame since the last publication had it) and restarts
    the latch. Each edge is published once, at the frame that shows it.
    """

    def __init__(self):
        self._published = None        # (mode, motor_on, direction, end_stop) last published
        self._key = None              # (mode, motor_on, direction) of the last frame
        self._end_stop = False        # any frame since the last publication

    def observe(self, mode: int, motor_on: bool, direction: int, end_stop: bool) -> None:
        self._key = (int(mode), bool(motor_on), int(direction) if motor_on else 0)
        self._end_stop = self._end_stop or bool(end_stop)

    @property
    def due(self) -> bool:
        return self._key is not None and self._key + (self._end_stop,) != self._published

    def take(self) -> bool:
        end_stop, self._end_stop = self._end_stop, False
        self._published = self._key + (end_stop,)
        return end_stop


class VelocityEstimator:
    """Rate of a continuous position over the last ``window`` seconds of sample time."""

    def __init__(self, window: float = 0.005):
        _check_positive('velocity_window', window)
        self.window = window
        self._buf: deque = deque()

    def reset(self) -> None:
        self._buf.clear()

    def update(self, t: float, position: float) -> float:
        buf = self._buf
        buf.append((t, position))
        while len(buf) > 2 and t - buf[1][0] >= self.window:
            buf.popleft()
        t0, p0 = buf[0]
        dt = t - t0
        return (position - p0) / dt if dt > 0 else 0.0


def kinematic_slip(theta: float, input_speed: float, left_speed: float, right_speed: float,
                   pivot_mode: int, geometry: Geometry, abs_tolerance: float,
                   rel_tolerance: float) -> bool:
    """Slip seen from the shaft speeds alone (no force sensors on the robot).

    Expected output speeds from eq. (1); drive mode: both outputs turn with
    ratio * omega_in; pivot mode: the left output counter-rotates (a positive variator
    angle turns the robot counter-clockwise). Unknown or moving switch: no verdict.
    """
    if pivot_mode == P.PivotMode.DRIVE:
        sl = 1.0
    elif pivot_mode == P.PivotMode.PIVOT:
        sl = -1.0
    else:
        return False
    if not all(math.isfinite(v) for v in (theta, input_speed, left_speed, right_speed)):
        return False
    expected = geometry.speed_ratio(theta) * input_speed
    for measured, exp in ((left_speed, sl * expected), (right_speed, expected)):
        if abs(measured - exp) > abs_tolerance + rel_tolerance * abs(exp):
            return True
    return False


class Odometry:
    """Differential-drive pose from wheel-angle increments (REP-103, odom frame)."""

    def __init__(self, geometry: Geometry):
        self.g = geometry
        self.x = self.y = self.yaw = 0.0

    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        self.x, self.y, self.yaw = x, y, yaw

    def twist(self, left_wheel_speed: float, right_wheel_speed: float) -> tuple:
        r, b = self.g.wheel_radius, self.g.track_width
        return (r * (left_wheel_speed + right_wheel_speed) / 2.0,
                r * (right_wheel_speed - left_wheel_speed) / b)

    def update(self, d_left_wheel: float, d_right_wheel: float) -> tuple:
        """Advance by wheel rotations [rad]; exact arc integration. Returns the pose."""
        r, b = self.g.wheel_radius, self.g.track_width
        ds = r * (d_left_wheel + d_right_wheel) / 2.0
        dyaw = r * (d_right_wheel - d_left_wheel) / b
        if abs(dyaw) < 1e-9:
            mid = self.yaw + dyaw / 2.0
            self.x += ds * math.cos(mid)
            self.y += ds * math.sin(mid)
        else:
            rad = ds / dyaw
            self.x += rad * (math.sin(self.yaw + dyaw) - math.sin(self.yaw))
            self.y -= rad * (math.cos(self.yaw + dyaw) - math.cos(self.yaw))
        self.yaw = math.atan2(math.sin(self.yaw + dyaw), math.cos(self.yaw + dyaw))
        return self.x, self.y, self.yaw


class ClockMapper:
    """Maps the MCU clock to host time: offset = smallest (host - mcu) seen, allowed to
    drift by ``drift`` (s/s) so a slower/faster MCU crystal is followed."""

    def __init__(self, drift: float = 200e-6):
        self.drift = drift
        self._mcu = Unwrapper(32)
        self.offset: float | None = None
        self._last_mcu: float | None = None

    def reset(self) -> None:
        self._mcu = Unwrapper(32)
        self.offset = None
        self._last_mcu = None

    def mcu_seconds(self, mcu_time_us: int) -> float:
        return self._mcu.update(mcu_time_us) * 1e-6

    def map(self, mcu_s: float, host_s: float) -> float:
        d = host_s - mcu_s
        if self.offset is None:
            self.offset = d
        else:
            dt = max(0.0, mcu_s - (self._last_mcu if self._last_mcu is not None else mcu_s))
            self.offset = min(self.offset + self.drift * dt, d)
        self._last_mcu = mcu_s
        return mcu_s + self.offset


@dataclass
class Sample:
    """One telemetry frame in SI units (what the node publishes)."""
    stamp: float                 # host time of the sample [s] (mapped MCU clock)
    mcu_time: float              # unwrapped MCU time [s]
    input_angle: float           # unwrapped [rad]
    input_speed: float           # [rad/s]
    left_output_angle: float
    left_output_speed: float
    right_output_angle: float
    right_output_speed: float
    variator_angle: float
    variator_velocity: float
    motor_voltage: float         # [V]
    motor_current: float         # [A]
    pivot_current: float         # [A]
    pivot_mode: int              # protocol.PivotMode
    pivot_direction: int
    pivot_motor_on: bool
    end_stop: bool
    shift_hold: bool
    status: int
    faults: int
    slip: bool
    x: float
    y: float
    yaw: float
    linear_velocity: float
    yaw_rate: float


class TelemetryConverter:
    """Telemetry frames -> Samples: unwrapping, speeds, calibration, slip, odometry."""

    def __init__(self, calibration: Calibration, geometry: Geometry,
                 velocity_window: float = 0.005, slip_abs_tolerance: float = 1.0,
                 slip_rel_tolerance: float = 0.1):
        self.cal, self.geo = calibration, geometry
        self.velocity_window = velocity_window
        self.slip_abs_tolerance = slip_abs_tolerance
        self.slip_rel_tolerance = slip_rel_tolerance
        self.clock = ClockMapper()
        self._enc = {k: Unwrapper(32) for k in ('input', 'left', 'right')}
        self._vel = {k: VelocityEstimator(velocity_window)
                     for k in ('input', 'left', 'right', 'variator')}
        self.odometry = Odometry(geometry)
        self._last_wheels: tuple | None = None

    def mcu_reset(self) -> None:
        """The MCU rebooted: its counters restart. Positions and pose continue."""
        for u in self._enc.values():
            u.reseed()
        for v in self._vel.values():
            v.reset()
        self.clock.reset()
        self._last_wheels = None

    def wheel_angle(self, output_angle: float) -> float:
        return output_angle / self.geo.wheel_gear_ratio

    def convert(self, t: P.Telemetry, host_time: float) -> Sample:
        cal = self.cal
        mcu_s = self.clock.mcu_seconds(t.mcu_time_us)
        stamp = self.clock.map(mcu_s, host_time)
        a_in = cal.input_angle(self._enc['input'].update(t.input_counts))
        a_l = cal.output_angle(self._enc['left'].update(t.left_counts), 'left')
        a_r = cal.output_angle(self._enc['right'].update(t.right_counts), 'right')
        theta = cal.variator_angle(t.variator_raw)
        w_in = self._vel['input'].update(mcu_s, a_in)
        w_l = self._vel['left'].update(mcu_s, a_l)
        w_r = self._vel['right'].update(mcu_s, a_r)
        theta_dot = self._vel['variator'].update(mcu_s, theta)
        mode = t.pivot_mode
        slip = kinematic_slip(theta, w_in, w_l, w_r, mode, self.geo,
                              self.slip_abs_tolerance, self.slip_rel_tolerance)
        wl, wr = self.wheel_angle(a_l), self.wheel_angle(a_r)
        if self._last_wheels is not None:
            self.odometry.update(wl - self._last_wheels[0], wr - self._last_wheels[1])
        self._last_wheels = (wl, wr)
        v, yaw_rate = self.odometry.twist(self.wheel_angle(w_l), self.wheel_angle(w_r))
        return Sample(
            stamp=stamp, mcu_time=mcu_s, input_angle=a_in, input_speed=w_in,
            left_output_angle=a_l, left_output_speed=w_l, right_output_angle=a_r,
            right_output_speed=w_r, variator_angle=theta, variator_velocity=theta_dot,
            motor_voltage=cal.motor_voltage(t.motor_voltage_adc),
            motor_current=cal.motor_current(t.motor_current_adc),
            pivot_current=cal.pivot_current(t.pivot_current_adc),
            pivot_mode=int(mode), pivot_direction=int(t.pivot_direction),
            pivot_motor_on=bool(t.status & P.Status.PIVOT_MOTOR_ON),
            end_stop=bool(t.status & P.Status.END_STOP),
            shift_hold=bool(t.status & P.Status.SHIFT_HOLD), status=t.status,
            faults=t.faults, slip=slip, x=self.odometry.x, y=self.odometry.y,
            yaw=self.odometry.yaw, linear_velocity=v, yaw_rate=yaw_rate)
