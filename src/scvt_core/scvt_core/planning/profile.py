# noqa: A005 - scvt_core.planning.profile, the wheel-speed profiles (not the stdlib profiler)
"""
Wheel-speed profiles: the rest-to-rest sine-ramp move and the stop ramp (pure Python).

Each straight run and each pivot turn is a rest-to-rest move with sine-shaped
acceleration and deceleration (paper §5.3, Fig. 13b)::

    ramp up   v = V/2 (1 - cos(pi tau/t_r)),  a = V pi/(2 t_r) sin(pi tau/t_r)
    cruise    v = V
    ramp down mirror image

so speed and acceleration are continuous (a = 0 at both ends of a ramp). A cancel or a
fault ramps the wheel speed to zero with the same sine shape (:class:`StopRamp`).

The least-energy move (:class:`SplineProfile`, computed by
:mod:`scvt_core.planning.optimal`) is the same rest-to-rest move with a free speed shape:
a quintic B-spline of the normalised time x = tau/T with uniform knots::

    v = (D/T) u(x),  u(x) = sum_k c_k B_k(x),  int_0^1 u dx = 1
    c_0 = c_1 = c_{n-2} = c_{n-1} = 0  (v = a = 0 at both ends),  c_k >= 0  (v never
    reverses: a B-spline lies in the hull of its coefficients)

so speed, acceleration and jerk are continuous. :class:`ProfileKind` names the two.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from enum import StrEnum
import functools
import math
from typing import ClassVar

import numpy as np

__all__ = ['ProfileKind', 'SineProfile', 'SplineProfile', 'StopRamp', 'SPLINE_DEGREE',
           'spline_knots']

SPLINE_DEGREE = 5            # quintic: speed, acceleration and jerk continuous
_INTEGRAL_TOL = 1e-6         # |int u dx - 1| a SplineProfile accepts
_PEAK_SAMPLES = 2001         # grid of the peak speed and acceleration of a SplineProfile


class ProfileKind(StrEnum):
    """The wheel-speed profile of a run or turn (its value is the mission's spelling)."""

    SINE = 'sine'                    # the paper's sine-ramp move (:class:`SineProfile`)
    LEAST_ENERGY = 'least_energy'    # the optimised move (:class:`SplineProfile`)


@dataclass(frozen=True)
class SineProfile:
    """
    Displacement ``displacement`` (signed) in ``duration`` with sine-shaped ramps.

    Each ramp takes ``ramp_time``; peak speed V = |D| / (T - t_r).
    """

    displacement: float
    duration: float
    ramp_time: float
    kind: ClassVar[ProfileKind] = ProfileKind.SINE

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
        """Evaluate as :meth:`evaluate` does, with math on one float (the on-line loop)."""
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


def spline_knots(n_coefficients: int) -> np.ndarray:
    """
    Return the clamped uniform knot vector on [0, 1] of a quintic B-spline.

    The spline has ``n_coefficients`` coefficients (at least degree + 1 = 6: the four end
    coefficients fixed at 0 then leave two free).
    """
    k = SPLINE_DEGREE
    if isinstance(n_coefficients, bool) or not isinstance(n_coefficients, int) \
            or n_coefficients < k + 1:
        raise ValueError(f'a quintic rest-to-rest spline needs at least {k + 1} '
                         f'coefficients, got {n_coefficients!r}')
    inner = np.linspace(0.0, 1.0, n_coefficients - k + 1)
    return np.concatenate((np.zeros(k), inner, np.ones(k)))


@dataclass(frozen=True)
class SplineProfile:
    """
    Displacement ``displacement`` (signed) in ``duration`` with a B-spline speed shape.

    The speed shape u(x) is that of the B-spline ``coefficients`` (see the module
    docstring): v = (D/T) u(tau/T).

    Refused (ValueError): non-finite values, duration <= 0, fewer than 6 coefficients,
    a negative one, the four end ones not 0 (not rest-to-rest), or int u dx not 1 (the
    move would not cover D). :meth:`from_weights` scales any non-negative weights so
    that it is.
    """

    displacement: float
    duration: float
    coefficients: tuple
    kind: ClassVar[ProfileKind] = ProfileKind.LEAST_ENERGY

    def __post_init__(self):
        c = self.coefficients
        if not isinstance(c, tuple):
            raise ValueError(f'SplineProfile: coefficients must be a tuple, got '
                             f'{type(c).__name__}')
        vals = (self.displacement, self.duration, *c)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                   and math.isfinite(v) for v in vals):
            raise ValueError(f'SplineProfile: non-finite or non-numeric value in {vals}')
        if self.duration <= 0:
            raise ValueError(f'SplineProfile: duration must be > 0, got {self.duration}')
        spline_knots(len(c))
        if min(c) < 0:
            raise ValueError('SplineProfile: coefficients must be >= 0 (the wheel would '
                             'turn back)')
        if c[0] != 0 or c[1] != 0 or c[-2] != 0 or c[-1] != 0:
            raise ValueError('SplineProfile: the first two and the last two coefficients '
                             'must be 0 (speed and acceleration 0 at both ends)')
        area = float(np.dot(c, self.coefficient_integrals(len(c))))
        if abs(area - 1.0) > _INTEGRAL_TOL:
            raise ValueError(f'SplineProfile: the speed shape integrates to {area:.9f}, '
                             'not 1 (use SplineProfile.from_weights)')

    @classmethod
    def from_weights(cls, displacement: float, duration: float, weights) -> 'SplineProfile':
        """
        Return the profile whose coefficients are ``weights`` scaled to int u dx = 1.

        The weights are >= 0, the four end ones 0.
        """
        w = np.asarray(weights, dtype=float)
        if w.ndim != 1 or not np.all(np.isfinite(w)):
            raise ValueError('SplineProfile.from_weights: weights must be a finite 1-D '
                             'sequence')
        area = float(np.dot(w, cls.coefficient_integrals(w.size)))
        if not area > 0:
            raise ValueError('SplineProfile.from_weights: the weights give no motion')
        return cls(float(displacement), float(duration), tuple(float(x) for x in w / area))

    @staticmethod
    def coefficient_integrals(n_coefficients: int) -> np.ndarray:
        """int_0^1 B_k(x) dx of each basis function: (t_{k+d+1} - t_k) / (d + 1)."""
        t, d = spline_knots(n_coefficients), SPLINE_DEGREE
        return (t[d + 1:] - t[:-d - 1]) / (d + 1)

    # the shape, its antiderivative and derivatives (built once per profile)
    @functools.cached_property
    def _splines(self):
        # (scipy.interpolate loads when a spline profile is first used, not with the
        # planning package: the nodes that import it never need it otherwise)
        from scipy.interpolate import BSpline
        u = BSpline(spline_knots(len(self.coefficients)), np.asarray(self.coefficients),
                    SPLINE_DEGREE, extrapolate=False)
        return u.antiderivative(), u, u.derivative(1), u.derivative(2)

    @functools.cached_property
    def _pieces(self):
        """
        Return (breakpoints, per interval the polynomial coefficients of U, u, u', u'').

        The coefficients are in the local variable x - x_i, highest power first. They are the
        scalar path (the runner samples the plan every reference step).
        """
        from scipy.interpolate import PPoly
        big_u = PPoly.from_spline(self._splines[0])
        polys = [big_u, big_u.derivative(1), big_u.derivative(2), big_u.derivative(3)]
        x = polys[0].x
        keep = [i for i in range(len(x) - 1) if x[i + 1] > x[i]]
        pieces = [tuple(tuple(float(c) for c in p.c[:, i]) for p in polys) for i in keep]
        return [float(x[i]) for i in keep], pieces

    def _evaluate_scalar(self, tau: float):
        T = self.duration
        x = min(max(tau, 0.0), T) / T
        starts, pieces = self._pieces
        i = max(0, bisect.bisect_right(starts, x) - 1)
        dx = x - starts[i]
        out = []
        for coeffs in pieces[i]:
            acc = 0.0
            for c in coeffs:
                acc = acc * dx + c
            out.append(acc)
        d = self.displacement
        return d * out[0], d / T * out[1], d / T ** 2 * out[2], d / T ** 3 * out[3]

    @functools.cached_property
    def _peaks(self):
        x = np.linspace(0.0, 1.0, _PEAK_SAMPLES)
        _, u, du, _ = self._splines
        return float(np.max(np.abs(u(x)))), float(np.max(np.abs(du(x))))

    @property
    def peak_speed(self) -> float:
        return abs(self.displacement) / self.duration * self._peaks[0]

    @property
    def peak_acceleration(self) -> float:
        return abs(self.displacement) / self.duration ** 2 * self._peaks[1]

    def evaluate(self, tau):
        """(s, v, a, j) at local time tau (scalar or array), clipped to [0, T]."""
        if np.ndim(tau) == 0:
            return self._evaluate_scalar(float(tau))
        T = self.duration
        x = np.clip(np.asarray(tau, dtype=float), 0.0, T) / T
        big_u, u, du, ddu = self._splines
        d = self.displacement
        return d * big_u(x), d / T * u(x), d / T ** 2 * du(x), d / T ** 3 * ddu(x)


@dataclass(frozen=True)
class StopRamp:
    """
    Sine-shaped ramp of the wheel speed from ``speed`` to 0 in ``duration`` (cancel).

    The speed is v = v0 (1 + cos(pi tau/T))/2, peak deceleration pi |v0| / (2T).
    """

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
