"""
Telemetry -> SI conversion, encoder unwrapping, velocity filter and odometry (pure Python).

No rclpy. The kinematics are the core's (scvt_core.vehicle, scvt_core.model), with the
physical parameters of config/mosts.yaml (scvt_core.params.MostsParams).

* Encoder counts are int32 that wrap; positions are accumulated from modular deltas, so
  crossing 2**31 - 1 -> -2**31 gives no jump. The MCU clock is a wrapping u32 of us.
* Speeds come from an alpha-beta filter on each position (:class:`VelocityFilter`), run
  at the telemetry rate on MCU time: the MCU samples fast, the host filters.
* Wheel odometry integrates the wheel-angle increments (exact arcs, scvt_core.vehicle).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import math

from scvt_core import model, vehicle
from scvt_core.hardware import HardwareSample
from scvt_core.params import MostsParams, ScvtParams

from . import protocol as P

__all__ = ['wrap_delta', 'Unwrapper', 'Calibration', 'CalibrationError', 'VelocityFilter',
           'ClockMapper', 'Sample', 'TelemetryConverter', 'kinematic_slip']

TWO_PI = 2.0 * math.pi


class CalibrationError(ValueError):
    """A calibration or filter value is invalid; the message names it."""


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
        """
        Take the next raw value as a new baseline: the counter restarted (MCU reset).

        The accumulated value continues from where it was (no jump).
        """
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
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise CalibrationError(f'{k} must be a number, got {v!r}')
            kw[name] = float(v)
        return cls(**kw)


class VelocityFilter:
    """
    Rate of a measured position: an alpha-beta filter run on every sample.

    Predict ``x += v dt``, then correct with the residual ``r = z - x``:
    ``x += alpha r``, ``v += (beta / dt) r``. The gains put the two poles of the error
    dynamics where a continuous second-order loop of natural frequency ``bandwidth`` [Hz]
    and damping ``damping`` has them (z = exp(s dt)), recomputed for each sample's
    ``dt`` of MCU time, so a lost frame changes nothing but that step. Linear, so a
    quantised position gives a bounded error and no limit cycle: at 30 Hz a position
    that toggles by one count moves the estimate by at most about 0.1 count / ms, where
    a count difference over 5 ms jumps by 0.2 count / ms at every toggle.

    A constant rate is tracked without error; under a constant acceleration the estimate
    lags by about ``2 damping / (2 pi bandwidth)`` seconds (7 ms at 30 Hz, 0.707).
    ``src/mosts_driver/bench/bench_velocity.py`` gives its noise and lag.

    A gap of more than ``max_gap`` seconds (an MCU stall, a reconnect) restarts the
    filter at the new position with the mean rate across the gap.
    """

    def __init__(self, bandwidth: float = 30.0, damping: float = 0.707, max_gap: float = 0.05):
        _check_positive('velocity_bandwidth', bandwidth)
        _check_positive('velocity_damping', damping)
        _check_positive('max_gap', max_gap)
        self.bandwidth, self.damping, self.max_gap = bandwidth, damping, max_gap
        self._gains: dict = {}
        self.reset()

    def reset(self) -> None:
        """Forget the state: the next sample starts the filter afresh."""
        self.t: float | None = None
        self.x = 0.0
        self.v = 0.0
        self._samples = 0

    def gains(self, dt: float) -> tuple:
        """(alpha, beta) for a step of ``dt`` seconds."""
        g = self._gains.get(dt)
        if g is None:
            wn, zeta = TWO_PI * self.bandwidth, self.damping
            if zeta >= 1.0:
                root = math.sqrt(zeta * zeta - 1.0)
                z1 = math.exp(-wn * (zeta - root) * dt)
                z2 = math.exp(-wn * (zeta + root) * dt)
                total, product = z1 + z2, z1 * z2
            else:
                r = math.exp(-zeta * wn * dt)
                total = 2.0 * r * math.cos(wn * math.sqrt(1.0 - zeta * zeta) * dt)
                product = r * r
            g = (1.0 - product, 1.0 + product - total)
            if len(self._gains) < 64:
                self._gains[dt] = g
        return g

    def update(self, t: float, z: float) -> float:
        """Return the rate estimate after the position ``z`` sampled at ``t`` [s]."""
        if self.t is None:
            self.t, self.x, self.v, self._samples = t, z, 0.0, 1
            return self.v
        dt = t - self.t
        if dt <= 0.0:
            return self.v                   # a repeated or older sample: nothing new
        if dt > self.max_gap or self._samples == 1:
            # second sample, or across a gap: the mean rate since the last one
            self.v = (z - self.x) / dt
            self.t, self.x = t, z
            self._samples = 2
            return self.v
        alpha, beta = self.gains(dt)
        x = self.x + self.v * dt
        r = z - x
        self.x = x + alpha * r
        self.v += beta / dt * r
        self.t = t
        return self.v


def kinematic_slip(theta: float, input_speed: float, left_speed: float, right_speed: float,
                   pivot_mode: int, scvt: ScvtParams, abs_tolerance: float,
                   rel_tolerance: float) -> bool:
    """
    Slip seen from the shaft speeds alone (no force sensors on the robot).

    Expected output speeds from eq. (1) (scvt_core.model.speed_ratio); drive mode: both
    outputs turn with ratio * omega_in; pivot mode: the left output counter-rotates (a
    positive variator angle turns the robot counter-clockwise). Unknown or moving
    switch: no verdict.
    """
    if pivot_mode == P.PivotMode.DRIVE:
        sl = 1.0
    elif pivot_mode == P.PivotMode.PIVOT:
        sl = -1.0
    else:
        return False
    if not all(math.isfinite(v) for v in (theta, input_speed, left_speed, right_speed)):
        return False
    expected = model.speed_ratio(theta, scvt) * input_speed
    for measured, exp in ((left_speed, sl * expected), (right_speed, expected)):
        if abs(measured - exp) > abs_tolerance + rel_tolerance * abs(exp):
            return True
    return False


class ClockMapper:
    """
    Maps the MCU clock to host time.

    The offset is the smallest (host - mcu) seen, allowed to drift by ``drift`` (s/s) so
    a slower/faster MCU crystal is followed: a reading delayed on its way (a descheduled
    process) only raises the difference, so the smallest one is the clocks' offset. With
    ``max_step``, a difference that exceeds the offset by more is a step of the host clock
    (an NTP step) and is taken at once. The same mapping serves between any two clocks.
    """

    def __init__(self, drift: float = 200e-6, max_step: float | None = None):
        self.drift = drift
        self.max_step = max_step
        self._mcu = Unwrapper(32)
        self.offset: float | None = None
        self._last_mcu: float | None = None

    def reset(self) -> None:
        self._mcu = Unwrapper(32)
        self.offset = None
        self._last_mcu = None

    def mcu_seconds(self, mcu_time_us: int) -> float:
        return self._mcu.update(mcu_time_us) * 1e-6

    def map(self, mcu_s: float, host_s: float) -> float:  # noqa: A003 - public API name
        d = host_s - mcu_s
        if self.offset is None or (self.max_step is not None
                                   and d - self.offset > self.max_step):
            self.offset = d
        else:
            dt = max(0.0, mcu_s - (self._last_mcu if self._last_mcu is not None else mcu_s))
            self.offset = min(self.offset + self.drift * dt, d)
        self._last_mcu = mcu_s
        return mcu_s + self.offset


@dataclass
class Sample:
    """One telemetry frame in SI units."""

    stamp: float                 # host (monotonic) time of the sample [s], mapped MCU clock
    mcu_time: float              # unwrapped MCU time [s]
    input_angle: float           # unwrapped [rad]
    input_speed: float           # [rad/s]
    left_output_angle: float
    left_output_speed: float
    right_output_angle: float
    right_output_speed: float
    left_wheel_angle: float      # output / vehicle.wheel_gear_ratio
    left_wheel_speed: float
    right_wheel_angle: float
    right_wheel_speed: float
    variator_angle: float
    variator_velocity: float
    motor_voltage: float         # [V]
    motor_current: float         # [A]
    pivot_current: float         # [A]
    pivot_mode: int              # protocol.PivotMode (= PivotSwitchState.MODE_*)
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
    telemetry: P.Telemetry | None = None   # the frame it came from

    def to_hardware(self, stamp: float) -> HardwareSample:
        """
        Return the sample the hardware-interface publisher takes, stamped ``stamp``.

        ``stamp`` is on the publishing node's clock; forces and traction margin are not
        measured (NaN).
        """
        return HardwareSample(
            stamp=stamp, variator_angle=self.variator_angle,
            variator_velocity=self.variator_velocity, input_speed=self.input_speed,
            left_output_speed=self.left_output_speed,
            right_output_speed=self.right_output_speed,
            armature_voltage=self.motor_voltage, armature_current=self.motor_current,
            input_angle=self.input_angle, left_wheel_angle=self.left_wheel_angle,
            right_wheel_angle=self.right_wheel_angle, left_wheel_speed=self.left_wheel_speed,
            right_wheel_speed=self.right_wheel_speed, x=self.x, y=self.y, yaw=self.yaw,
            linear_velocity=self.linear_velocity, yaw_rate=self.yaw_rate,
            pivot_mode=self.pivot_mode, pivot_motor_on=self.pivot_motor_on,
            pivot_direction=self.pivot_direction if self.pivot_motor_on else 0,
            pivot_current=self.pivot_current, end_stop=self.end_stop, slip=self.slip)


class TelemetryConverter:
    """Telemetry frames -> Samples: unwrapping, calibration, speeds, slip, odometry."""

    CHANNELS = ('input', 'left', 'right', 'variator')

    def __init__(self, calibration: Calibration, params: MostsParams,
                 velocity_bandwidth: float = 30.0, velocity_damping: float = 0.707,
                 slip_abs_tolerance: float = 1.0, slip_rel_tolerance: float = 0.1):
        self.cal, self.params = calibration, params
        self.slip_abs_tolerance = slip_abs_tolerance
        self.slip_rel_tolerance = slip_rel_tolerance
        self.clock = ClockMapper()
        self._enc = {k: Unwrapper(32) for k in ('input', 'left', 'right')}
        self._vel = {k: VelocityFilter(velocity_bandwidth, velocity_damping)
                     for k in self.CHANNELS}
        self.x = self.y = self.yaw = 0.0
        self._last_wheels: tuple | None = None

    def mcu_reset(self) -> None:
        """Handle an MCU reboot: its counters restart; positions and pose continue."""
        for u in self._enc.values():
            u.reseed()
        for v in self._vel.values():
            v.reset()
        self.clock.reset()
        self._last_wheels = None

    def convert(self, t: P.Telemetry, host_time: float) -> Sample:
        cal, vp = self.cal, self.params.vehicle
        mcu_s = self.clock.mcu_seconds(t.mcu_time_us)
        stamp = self.clock.map(mcu_s, host_time)
        a_in = cal.input_angle(self._enc['input'].update(t.input_counts))
        a_l = cal.output_angle(self._enc['left'].update(t.left_counts), 'left')
        a_r = cal.output_angle(self._enc['right'].update(t.right_counts), 'right')
        theta = cal.variator_angle(t.variator_raw)
        vel = self._vel
        w_in = vel['input'].update(mcu_s, a_in)
        w_l = vel['left'].update(mcu_s, a_l)
        w_r = vel['right'].update(mcu_s, a_r)
        theta_dot = vel['variator'].update(mcu_s, theta)
        mode = t.pivot_mode
        slip = kinematic_slip(theta, w_in, w_l, w_r, mode, self.params.scvt,
                              self.slip_abs_tolerance, self.slip_rel_tolerance)
        wheel = vehicle.output_to_wheel_speed      # angles scale as the speeds
        wl, wr = wheel(a_l, vp), wheel(a_r, vp)
        ww_l, ww_r = wheel(w_l, vp), wheel(w_r, vp)
        if self._last_wheels is not None:
            # the increments over one frame as a twist over unit time: the same arc
            ds, dyaw = vehicle.wheel_speeds_to_twist(wl - self._last_wheels[0],
                                                     wr - self._last_wheels[1], vp)
            self.x, self.y, self.yaw = vehicle.integrate_pose(self.x, self.y, self.yaw,
                                                              ds, dyaw, 1.0)
        self._last_wheels = (wl, wr)
        v, yaw_rate = vehicle.wheel_speeds_to_twist(ww_l, ww_r, vp)
        return Sample(
            stamp=stamp, mcu_time=mcu_s, input_angle=a_in, input_speed=w_in,
            left_output_angle=a_l, left_output_speed=w_l, right_output_angle=a_r,
            right_output_speed=w_r, left_wheel_angle=wl, left_wheel_speed=ww_l,
            right_wheel_angle=wr, right_wheel_speed=ww_r, variator_angle=theta,
            variator_velocity=theta_dot,
            motor_voltage=cal.motor_voltage(t.motor_voltage_adc),
            motor_current=cal.motor_current(t.motor_current_adc),
            pivot_current=cal.pivot_current(t.pivot_current_adc),
            pivot_mode=int(mode), pivot_direction=int(t.pivot_direction),
            pivot_motor_on=bool(t.status & P.Status.PIVOT_MOTOR_ON),
            end_stop=bool(t.status & P.Status.END_STOP),
            shift_hold=bool(t.status & P.Status.SHIFT_HOLD), status=t.status,
            faults=t.faults, slip=slip, x=self.x, y=self.y, yaw=self.yaw,
            linear_velocity=v, yaw_rate=yaw_rate, telemetry=t)
