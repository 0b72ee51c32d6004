"""
The wheel rotation a running mission has made, in the plan's two coordinates.

The drive coordinate is (l + r)/2, the rotation of both wheels in a straight run; the
pivot coordinate is (r - l)/2, the right wheel's rotation in a turn (the heading turns
by r_w / (b/2) of it). Both count from :meth:`WheelRotation.start`. They come from the
measured wheel positions when there are any (a dropped sample then loses nothing) and
otherwise from the integrated output-shaft speeds (trapezoidal rule over their stamps).
"""
from __future__ import annotations

import math
from typing import Optional

from .predictor import Mode

__all__ = ['WheelRotation']

_MAX_SPEED_GAP = 0.1         # output-speed samples further apart are not integrated [s]


class WheelRotation:

    def __init__(self, gear_ratio: float):
        if not (math.isfinite(gear_ratio) and gear_ratio > 0):
            raise ValueError(f'gear_ratio must be finite and > 0, got {gear_ratio!r}')
        self._G = float(gear_ratio)
        self._integral = [0.0, 0.0]          # (drive, pivot) from output speeds [rad]
        self._origin: Optional[tuple] = None  # position coordinates at the start
        self._speed_stamp: Optional[float] = None
        self._speeds = (0.0, 0.0)             # last (drive, pivot) wheel speeds [rad/s]
        self._positions: Optional[tuple] = None   # (left, right) wheel angles [rad]
        self.output_speed = 0.0               # largest |output-shaft speed| (none yet: 0)

    def start(self) -> None:
        """Count from here (the last positions and speeds stay known)."""
        self._integral = [0.0, 0.0]
        self._origin = None

    def observe_positions(self, left: float, right: float) -> Optional[str]:
        """Measured (unwrapped) wheel angles [rad]. Returns the reason when refused."""
        if not (math.isfinite(left) and math.isfinite(right)):
            return f'wheel positions ({left!r}, {right!r}) rejected (must be finite)'
        self._positions = (float(left), float(right))
        return None

    def observe_speeds(self, stamp: float, left_output_speed: float,
                       right_output_speed: float) -> Optional[str]:
        """Measured output-shaft speeds [rad/s] at their own stamp [s]."""
        if not (math.isfinite(left_output_speed) and math.isfinite(right_output_speed)
                and math.isfinite(stamp)):
            return (f'output speeds ({left_output_speed!r}, {right_output_speed!r}) at '
                    f'{stamp!r} rejected (must be finite)')
        G = self._G
        w = (0.5 * (left_output_speed + right_output_speed) / G,
             0.5 * (right_output_speed - left_output_speed) / G)
        if self._speed_stamp is not None:
            dt = stamp - self._speed_stamp
            if 0.0 < dt < _MAX_SPEED_GAP:
                for k in (0, 1):
                    self._integral[k] += 0.5 * (w[k] + self._speeds[k]) * dt
        self._speed_stamp = stamp
        self._speeds = w
        self.output_speed = max(abs(left_output_speed), abs(right_output_speed))
        return None

    def measured(self, mode: Mode) -> float:
        """Return the drive or pivot coordinate made since :meth:`start` [rad]."""
        k = 0 if mode == Mode.DRIVE else 1
        if self._positions is None:
            return self._integral[k]
        l, r = self._positions
        c = (0.5 * (l + r), 0.5 * (r - l))
        if self._origin is None:      # positions from now on, continuing the speeds'
            self._origin = (c[0] - self._integral[0], c[1] - self._integral[1])
        return c[k] - self._origin[k]
