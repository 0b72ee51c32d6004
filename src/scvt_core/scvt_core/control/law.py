"""
Shift control law of the S-CVT: input-state feedback linearization (eqs. 15-28).

Pure Python (no rclpy). The dynamics come from :mod:`scvt_core.model` (eq. 3).

Control law (docs/scvt-model.md §3):

    F_s = (D / a22) · { ν − (a12/D) ρ sin(θ − φ) }                  (23)
        = (D ν + a12 (F_i cos θ − F_o sin θ)) / a22                 (same, no φ needed)
    ν   = θ̈_d − k1 e − k2 ė,   e = θ − θ_d                          (26)
    ë + k2 ė + k1 e = 0                                              (27)
    k1 = ω_n²,  k2 = 2 ζ ω_n                                         (28)

Case A (default) k1 = 100, k2 = 20 (ω_n = 10 rad/s); case B k1 = 50, k2 = 10√2
(ω_n = 7.07 rad/s); both critically damped (ζ = 1).

About the paper's settling times (0.7 s case A, 1.2 s case B, "time to reach the zero
tracking error", read off Fig. 10a). With ė(0) = 0 a critically damped error is
e0 (1 + ω_n t) e^(−ω_n t) and reaches 1 % of e0 at ω_n t ≈ 6.64: 0.66 s (A), 0.94 s
(B). In the paper's test ė(0) ≠ 0: θ̇(0) = 0 but θ̇_d(0) = (π/3)(π/2) cos φ = 1.16 rad/s,
so the error e(t) = (e0 + (ė0 + ω_n e0) t) e^(−ω_n t) first grows from e0 = −0.0074 rad
to a peak of −0.048 rad (A) / −0.066 rad (B) — exactly the −0.06 rad scale of Fig. 10a,
which supports the "+φ" reading — and then decays without overshoot. Measured on this
model (continuous-time law): 1 % of the peak after 0.76 s (A) and 1.08 s (B); 1 % of
the small e0 after 0.97 s / 1.42 s. The paper's 0.7 s matches the first measure; its
1.2 s for case B is longer than the 1.08 s it gives: for any fixed threshold the two
cases' times scale as ω_nA/ω_nB = √2 (1.08/0.76 = 1.42), while 1.2/0.7 = 1.71. The
paper's figures are eyeball readings of where the curves look flat (case B's slow tail).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional

import numpy as np

from .. import model
from ..params import ScvtParams

__all__ = ['Gains', 'CASE_A', 'CASE_B', 'CASES', 'gains_from_natural_frequency',
           'validate_gains', 'advance_reference', 'ControlOutput', 'ShiftControlLaw']


# --------------------------------------------------------------------------------------
# Gains (eq. 28)
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Gains:
    """Feedback gains of the tracker (26): ë + k2 ė + k1 e = 0."""

    k1: float
    k2: float

    @property
    def omega_n(self) -> float:
        return math.sqrt(self.k1) if self.k1 > 0 else math.nan

    @property
    def zeta(self) -> float:
        return self.k2 / (2.0 * self.omega_n) if self.k1 > 0 else math.nan

    def poles(self) -> np.ndarray:
        """Roots of s² + k2 s + k1 (the closed-loop error dynamics)."""
        return np.roots([1.0, self.k2, self.k1]).astype(complex)


def gains_from_natural_frequency(omega_n: float, zeta: float = 1.0) -> Gains:
    """k1 = ω_n², k2 = 2 ζ ω_n (eq. 28). Raises ValueError for non-finite/non-positive."""
    if not (math.isfinite(omega_n) and omega_n > 0):
        raise ValueError(f'natural frequency must be finite and > 0, got {omega_n!r}')
    if not (math.isfinite(zeta) and zeta > 0):
        raise ValueError(f'damping ratio must be finite and > 0, got {zeta!r}')
    return Gains(omega_n * omega_n, 2.0 * zeta * omega_n)


CASE_A = Gains(100.0, 20.0)                  # Table 1, case A (chosen by the paper)
CASE_B = Gains(50.0, 10.0 * math.sqrt(2.0))  # Table 1, case B
CASES = {'A': CASE_A, 'B': CASE_B}


def validate_gains(gains: Gains, loop_period: float | None = None,
                   max_pole_period: float = 0.2) -> None:
    """
    Accept a stable, sensible gain set or raise ``ValueError(reason)``.

    Refused: non-numeric or non-finite gains; k1 ≤ 0 or k2 ≤ 0 (s² + k2 s + k1 is then
    not Hurwitz: the error diverges or oscillates forever); with ``loop_period`` given,
    closed-loop poles so fast that |λ| · T > ``max_pole_period`` (a 1 kHz loop cannot
    realise the continuous design: for T = 1 ms |λ| ≤ 200 1/s).
    """
    for name in ('k1', 'k2'):
        v = getattr(gains, name, None)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f'{name} must be a number, got {v!r}')
        if not math.isfinite(v):
            raise ValueError(f'{name} must be finite, got {v!r}')
    if gains.k1 <= 0:
        raise ValueError(f'k1 = {gains.k1} must be > 0: with k1 <= 0 the error dynamics '
                         'e" + k2 e\' + k1 e = 0 are unstable')
    if gains.k2 <= 0:
        raise ValueError(f'k2 = {gains.k2} must be > 0: with k2 <= 0 the error dynamics '
                         'are undamped or unstable')
    if loop_period is not None:
        fastest = float(np.max(np.abs(gains.poles())))
        if fastest * loop_period > max_pole_period:
            raise ValueError(
                f'gains too fast for the loop: closed-loop pole |s| = {fastest:.1f} 1/s '
                f'times period {loop_period:g} s exceeds {max_pole_period} '
                f'(|s| must be <= {max_pole_period / loop_period:.0f} 1/s)')


# --------------------------------------------------------------------------------------
# Control law (eqs. 23, 26)
# --------------------------------------------------------------------------------------

def advance_reference(theta_d: float, theta_dot_d: float, theta_ddot_d: float,
                      age: float) -> tuple[float, float]:
    """
    Move a tracking reference computed ``age`` [s] ago along its derivatives to now.

    The reference (θ_d, θ̇_d, θ̈_d) becomes (θ_d + (θ̇_d + ½ θ̈_d age) age, θ̇_d + θ̈_d age).
    The planner runs slower than the control loop (250 Hz vs 1 kHz); the shift controller
    and the batch mode both bridge the gap with this.
    """
    return (theta_d + (theta_dot_d + 0.5 * theta_ddot_d * age) * age,
            theta_dot_d + theta_ddot_d * age)


class ControlOutput(NamedTuple):
    shifting_force: float          # F_s to send [N], after saturation
    shifting_force_demand: float   # F_s before saturation [N]
    saturated: bool                # a force, angle or rate limit acted in this step
    error: float                   # e = θ − θ_d (θ_d after limiting) [rad]
    error_rate: float              # ė [rad/s]
    phi: float                     # equilibrium angle atan(F_i/F_o) [rad]
    nu: float = 0.0                # outer-loop acceleration demand ν [rad/s²]
    theta_d: float = 0.0           # reference angle used (after limiting) [rad]
    limits: tuple = ()             # which limits acted: 'force', 'angle', 'rate'


_new_tuple = tuple.__new__


class ShiftControlLaw:
    """
    Feedback-linearizing tracker/regulator of the variator angle.

    ``gains`` overrides ``case`` ('A' default, or 'B'). Limits (from ``scvt_params``):
    reference angle clipped to [variator_angle_min, variator_angle_max] minus
    ``angle_margin``; reference rate clipped to ±variator_rate_max; when |θ̇| exceeds
    the rate limit the acceleration demand may only slow the variator down; F_s
    saturated at ±shifting_force_max. Every limit that acts is reported.
    """

    def __init__(self, scvt_params: ScvtParams, gains: Optional[Gains] = None,
                 case: str = 'A', angle_margin: float = 0.0,
                 force_limit: float | None = None, lookahead: float = 0.0,
                 integral_gain: float = 0.0, integral_limit: float = 2.0):
        if gains is None:
            if case not in CASES:
                raise ValueError(f"case must be 'A' or 'B', got {case!r}")
            gains = CASES[case]
        validate_gains(gains)
        self.p = scvt_params
        self._c = model.shift_coefficients(scvt_params)
        self.gains = gains
        self.case = case
        if not (math.isfinite(angle_margin) and angle_margin >= 0):
            raise ValueError('angle_margin must be finite and >= 0')
        self.angle_min = scvt_params.variator_angle_min + angle_margin
        self.angle_max = scvt_params.variator_angle_max - angle_margin
        if not self.angle_min < self.angle_max:
            raise ValueError('angle_margin leaves no variator range')
        self.rate_max = scvt_params.variator_rate_max
        fmax = scvt_params.shifting_force_max if force_limit is None else force_limit
        if not (math.isfinite(fmax) and fmax > 0):
            raise ValueError(f'force limit must be finite and > 0, got {fmax!r}')
        self.force_max = float(fmax)
        if not (math.isfinite(lookahead) and lookahead >= 0):
            raise ValueError(f'lookahead must be finite and >= 0, got {lookahead!r}')
        self.lookahead = float(lookahead)
        if not (math.isfinite(integral_gain) and integral_gain >= 0):
            raise ValueError(f'integral_gain must be finite and >= 0, got {integral_gain!r}')
        if (integral_gain > 0
                and np.max(np.roots([1.0, gains.k2, gains.k1, integral_gain]).real) >= 0):
            raise ValueError(f'integral_gain {integral_gain:g} makes s^3 + k2 s^2 + k1 s + ki '
                             'unstable (it must stay below k1 k2)')
        if not (math.isfinite(integral_limit) and integral_limit >= 0):
            raise ValueError(f'integral_limit must be finite and >= 0, got {integral_limit!r}')
        self.integral_gain = float(integral_gain)
        self.integral_limit = float(integral_limit)
        self._last_nu = 0.0
        self._integral = 0.0

    def set_gains(self, gains: Gains, loop_period: float | None = None) -> None:
        validate_gains(gains, loop_period)
        self.gains = gains

    def reset(self, integral: bool = True) -> None:
        """
        Forget the acceleration memory of the lookahead (after a HOLD), and the integral.

        ``integral=False`` keeps the integral: it holds the bias of the force inputs,
        which a short HOLD does not change.
        """
        self._last_nu = 0.0
        if integral:
            self._integral = 0.0

    def feedforward(self, theta: float, input_force: float, output_force: float,
                    nu: float) -> float:
        """Eq. 23 without limits: F_s = (D ν + a12 (F_i cos θ − F_o sin θ)) / a22."""
        c = self._c
        return (c.det * nu + c.a12 * model.sphere_load(theta, input_force, output_force)) / c.a22

    def compute(self, theta: float, theta_dot: float, input_force: float, output_force: float,
                theta_d: float, theta_dot_d: float = 0.0,
                theta_ddot_d: float = 0.0, dt: float = 0.0) -> ControlOutput:
        """
        Compute one control step; all inputs must be finite (the supervisor checks them).

        With ``integral_gain`` ki > 0 and the step's period ``dt`` the demand gains an
        integral term, ν = θ̈_d − k1 e − k2 ė − ki ∫e (error dynamics s³ + k2 s² + k1 s + ki):
        it removes the static error a force known only approximately leaves (eq. 23's
        feed-forward is exact only with exact forces; the open loop's gain on a force
        error is large, so 1 mN of F_i leaves about 0.2 mrad with k1 = 100). Its share of
        ν is limited to ±``integral_limit`` [rad/s²] and it is held while a limit acts.
        ki = 0 is the paper's law (26).

        With ``lookahead`` h > 0 (a sampled loop holds F_s for one period T; h = T/2
        compensates that half-period delay to first order), state and reference are
        predicted h ahead (θ + θ̇ h + ½ ν h², θ̇ + ν h with the last ν; θ_d likewise).
        """
        h = self.lookahead
        if h > 0.0:
            a = self._last_nu
            theta, theta_dot = theta + theta_dot * h + 0.5 * a * h * h, theta_dot + a * h
            theta_d = theta_d + theta_dot_d * h + 0.5 * theta_ddot_d * h * h
            theta_dot_d = theta_dot_d + theta_ddot_d * h
        limits = []
        # = min(max(theta_d, angle_min), angle_max), without the builtin calls
        lo, hi = self.angle_min, self.angle_max
        td = lo if lo > theta_d else theta_d
        if hi < td:
            td = hi
        tdd, tddd = theta_dot_d, theta_ddot_d
        if td != theta_d:
            limits.append('angle')
            # the clipped reference is constant at the limit
            tdd, tddd = 0.0, 0.0
        if abs(tdd) > self.rate_max:
            tdd = math.copysign(self.rate_max, tdd)
            tddd = 0.0
            limits.append('rate')
        e = theta - td
        ed = theta_dot - tdd
        gains = self.gains
        k1, k2 = gains.k1, gains.k2
        nu = tddd - k1 * e - k2 * ed
        ki = self.integral_gain
        integral = self._integral
        if ki > 0.0 and dt > 0.0:
            integral += e * dt
            bound = self.integral_limit / ki
            if integral > bound:
                integral = bound
            elif integral < -bound:
                integral = -bound
            nu -= ki * integral
        rate_max = self.rate_max
        if theta_dot > rate_max:
            cap = -k2 * (theta_dot - rate_max)
            if nu > cap:
                nu = cap
                limits.append('rate')
        elif theta_dot < -rate_max:
            cap = -k2 * (theta_dot + rate_max)
            if nu < cap:
                nu = cap
                limits.append('rate')
        self._last_nu = nu
        demand = self.feedforward(theta, input_force, output_force, nu)
        fs = demand
        force_max = self.force_max
        if fs > force_max:
            fs = force_max
            limits.append('force')
        elif fs < -force_max:
            fs = -force_max
            limits.append('force')
        if not limits:
            self._integral = integral       # held (anti-windup) while a limit acts
        # tuple.__new__ = ControlOutput(...) without the NamedTuple's Python-level __new__
        return _new_tuple(ControlOutput, (
            fs, demand, bool(limits), e, ed, model.equilibrium_angle(input_force, output_force),
            nu, td, tuple(dict.fromkeys(limits)) if limits else ()))
