"""
What a hardware interface publishes, as data: one sample of the robot in SI units.

Pure Python (no rclpy). The simulated plant (mosts_sim) and the hardware driver
(mosts_driver) both turn their own state into :class:`HardwareSample` values; the one
publisher of the hardware-interface topics (``scvt_ros.hardware``) turns samples into
messages, so nothing else in the graph can tell the two apart (docs/interfaces.md).

:class:`TelemetrySchedule` says which sample goes out on the slow topics: odometry,
joint states and TF at :data:`~scvt_core.interfaces.SLOW_RATE` of sample time, and
pivot_switch/state also at once when the switch's discrete state changes or an end stop
is seen (events the sequencer decides on, which a decimation must not lose).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['HardwareSample', 'Decimator', 'PivotStateLatch', 'TelemetrySchedule']


@dataclass
class HardwareSample:
    """One sample of the robot, SI units (docs/interfaces.md, the HW rows)."""

    stamp: float                 # sample time on the publishing node's clock [s]
    variator_angle: float        # theta [rad]
    variator_velocity: float     # theta_dot [rad/s]
    input_speed: float           # motor = S-CVT input shaft [rad/s]
    left_output_speed: float     # output shafts [rad/s], + drives forward
    right_output_speed: float
    armature_voltage: float      # [V]
    armature_current: float      # [A]
    input_angle: float           # unwrapped joint positions [rad]
    left_wheel_angle: float
    right_wheel_angle: float
    left_wheel_speed: float      # [rad/s]
    right_wheel_speed: float
    x: float                     # pose in odom [m, rad]
    y: float
    yaw: float
    linear_velocity: float       # base_link twist [m/s, rad/s]
    yaw_rate: float
    pivot_mode: int              # PivotSwitchState.MODE_*
    pivot_motor_on: bool
    pivot_direction: int         # +1 towards pivot, -1 towards drive, 0 off
    pivot_current: float         # [A]
    end_stop: bool
    slip: bool
    input_force: float = math.nan       # F_i [N]; NaN where not measured (hardware)
    output_force: float = math.nan      # F_o [N]
    traction_margin: float = math.nan   # [-]; NaN where not known


class Decimator:
    """
    Decimator: ``due(t)`` is true once per ``period`` of sample time, on a steady cadence.

    A jump of the time base (backwards by more than ``resync`` s, or forwards past a period)
    restarts the cadence.
    """

    def __init__(self, period: float, resync: float = 1.0):
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f'period must be finite and > 0, got {period!r}')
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
    """
    What pivot_switch/state must carry between two decimated publications.

    ``observe`` every sample; ``due`` is true when the switch's discrete state (mode,
    motor on, direction) or the end-stop flag differs from what was last published;
    ``take`` returns the end-stop flag to publish (true if any sample since the last
    publication had it) and restarts the latch. Each edge is published once, at the
    sample that shows it.
    """

    def __init__(self):
        self._published = None        # (mode, motor_on, direction, end_stop) last published
        self._key = None              # (mode, motor_on, direction) of the last sample
        self._end_stop = False        # any sample since the last publication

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


class TelemetrySchedule:
    """
    Which topics a sample goes out on.

    ``observe(sample)`` for every sample the interface has (also those it does not publish
    on the fast topics: the end-stop latch must see them); returns
    ``(slow, pivot, end_stop)``: publish odometry, joint states and TF; publish
    pivot_switch/state, with this end-stop flag.
    """

    def __init__(self, slow_period: float):
        self._slow = Decimator(slow_period)
        self._latch = PivotStateLatch()

    def observe(self, s: HardwareSample) -> tuple:
        return self.decide(s.stamp, s.pivot_mode, s.pivot_motor_on, s.pivot_direction,
                           s.end_stop)

    def decide(self, stamp: float, mode: int, motor_on: bool, direction: int,
               end_stop: bool) -> tuple:
        """
        Decide as :meth:`observe` does, from the few fields it needs.

        A plant step need not build a sample unless something is due.
        """
        latch = self._latch
        latch.observe(mode, motor_on, direction, end_stop)
        slow = self._slow.due(stamp)
        if slow or latch.due:
            return slow, True, latch.take()
        return False, False, False
