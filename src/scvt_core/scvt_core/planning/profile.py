"""Wheel-speed profiles: the rest-to-rest sine-ramp move and the stop ramp (pure Python).

Each straight run and each pivot turn is a rest-to-rest move with sine-shaped
acceleration and deceleration (paper §5.3, Fig. 13b)::

    ramp up   v = V/2 (1 - cos(pi tau/t_r)),  a = V pi/(2 t_r) sin(pi tau/t_r)
    cruise    v = V
    ramp down mirror image

so speed and acceleration are continuous (a = 0 at both ends of a ramp). A cancel or a
fault ramps the wheel speed to zero with the same sine shape (:class:`StopRamp`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['SineProfile', 'StopRamp']


@dataclass(frozen=True)
class SineProfile:
    """Displacement ``displacement`` (signed) in ``duration`` with sine-shaped ramps of
    ``ramp_time`` each; peak speed V = |D| / (T - t_r)."""
    displacement: float
    duration: float
    ramp_time: float

    def __post_init__(self):
        vals = (self.displacement, self.duration, self.ramp_time)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise ValueError(f'SineProfile: non-finite value in {vals}')
        if not 0.0 < self.ramp_time <= 0.5 * self.duration * (1.0 + 1e-9):
            raise ValueError(f'SineProfile: ramp_time {self.ramp_time} s must be in '
                             f'(0, duration/2 = {0.5 * self.duration}] s')

    @property
    def peak_speed(self) -> float:
        return abs(self.displacement) / (self.duration - self.ramp_time)

    @property
    def peak_acceleration(self) -> float:
        return math.pi * self.peak_speed / (2.0 * self.ramp_time)

    def evaluate(self, tau):
        """(s, v, a, j) at local time tau (scalar or array), clipped to [0, T]."""
        if np.ndim(tau) == 0:
            return self._evaluate_scalar(float(tau))
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, self.duration)
        T, tr = self.duration, self.ramp_time
        V = self.peak_speed
        sgn = 1.0 if self.displacement >= 0 else -1.0
        w = math.pi / tr
        up = tau < tr
        down = tau > T - tr
        s = np.where(up, 0.5 * V * (tau - np.sin(w * tau) / w), 0.5 * V * tr + V * (tau - tr))
        v = np.where(up, 0.5 * V * (1 - np.cos(w * tau)), V)
        a = np.where(up, 0.5 * V * w * np.sin(w * tau), 0.0)
        j = np.where(up, 0.5 * V * w * w * np.cos(w * tau), 0.0)
        td = T - tau
        s = np.where(down, abs(self.displacement) - 0.5 * V * (td - np.sin(w * td) / w), s)
        v = np.where(down, 0.5 * V * (1 - np.cos(w * td)), v)
        a = np.where(down, -0.5 * V * w * np.sin(w * td), a)
        j = np.where(down, 0.5 * V * w * w * np.cos(w * td), j)
        return (sgn * s, sgn * v, sgn * a, sgn * j)

    def _evaluate_scalar(self, tau: float):
        """The same as :meth:`evaluate` with math on one float (the on-line loop)."""
        T, tr = self.duration, self.ramp_time
        tau = min(max(tau, 0.0), T)
        V = self.peak_speed
        sgn = 1.0 if self.displacement >= 0 else -1.0
        w = math.pi / tr
        if tau > T - tr:
            td = T - tau
            s = abs(self.displacement) - 0.5 * V * (td - math.sin(w * td) / w)
            v = 0.5 * V * (1 - math.cos(w * td))
            a = -0.5 * V * w * math.sin(w * td)
            j = 0.5 * V * w * w * math.cos(w * td)
        elif tau < tr:
            s = 0.5 * V * (tau - math.sin(w * tau) / w)
            v = 0.5 * V * (1 - math.cos(w * tau))
            a = 0.5 * V * w * math.sin(w * tau)
            j = 0.5 * V * w * w * math.cos(w * tau)
        else:
            s, v, a, j = 0.5 * V * tr + V * (tau - tr), V, 0.0, 0.0
        return sgn * s, sgn * v, sgn * a, sgn * j


@dataclass(frozen=True)
class StopRamp:
    """Sine-shaped ramp of the wheel speed from ``speed`` to 0 in ``duration`` (cancel):
    v = v0 (1 + cos(pi tau/T))/2, peak deceleration pi |v0| / (2T)."""
    speed: float
    duration: float

    def __post_init__(self):
        if not (math.isfinite(self.speed) and math.isfinite(self.duration)
                and self.duration > 0):
            raise ValueError(f'StopRamp: speed must be finite and duration finite > 0, got '
                             f'{self.speed!r}, {self.duration!r}')

    @classmethod
    def for_limit(cls, speed: float, max_accel: float, min_duration: float = 0.05):
        if not (math.isfinite(speed) and math.isfinite(max_accel) and max_accel > 0):
            raise ValueError('speed and max_accel must be finite, max_accel > 0')
        return cls(speed, max(min_duration, math.pi * abs(speed) / (2.0 * max_accel)))

    def evaluate(self, tau: float):
        """(v, a, j) at local time tau."""
        if tau >= self.duration:
            return 0.0, 0.0, 0.0
        tau = max(0.0, tau)
        w = math.pi / self.duration
        v0 = self.speed
        return (0.5 * v0 * (1 + math.cos(w * tau)), -0.5 * v0 * w * math.sin(w * tau),
                -0.5 * v0 * w * w * math.cos(w * tau))

    def displacement(self, tau: float) -> float:
        """Rotation made since the ramp's start (signed, as ``speed``) at local time tau."""
        T = self.duration
        tau = min(max(tau, 0.0), T)
        return 0.5 * self.speed * (tau + T / math.pi * math.sin(math.pi * tau / T))
