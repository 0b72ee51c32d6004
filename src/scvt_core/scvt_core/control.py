"""Shift control of the S-CVT: input-state feedback linearization (eqs. 15-28).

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
paper's figures are eyeball readings of where the curves look flat (case B's slow tail);
we report ours as measured (tests/test_control.py prints them; none are hard-coded).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Callable, NamedTuple, Optional

import numpy as np

from . import model
from .params import ScvtParams

__all__ = [
    'Gains', 'CASE_A', 'CASE_B', 'CASES', 'gains_from_natural_frequency', 'validate_gains',
    'advance_reference', 'ControlOutput', 'ShiftControlLaw', 'SupervisorState', 'Decision', 'ShiftSupervisor',
    'paper_reference', 'PAPER_INITIAL_ANGLE', 'SimulationResult', 'simulate_shift',
    'settling_time', 'CLOCK_MISMATCH', 'sample_time',
]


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
    """Accept a stable, sensible gain set or raise ``ValueError(reason)``.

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
    """A tracking reference (θ_d, θ̇_d, θ̈_d) that was computed ``age`` [s] ago, moved
    along its derivatives to now: (θ_d + (θ̇_d + ½ θ̈_d age) age, θ̇_d + θ̈_d age). The
    planner runs slower than the control loop (250 Hz vs 1 kHz); the shift controller
    and the batch mode both bridge the gap with this."""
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
    """Feedback-linearizing tracker/regulator of the variator angle.

    ``gains`` overrides ``case`` ('A' default, or 'B'). Limits (from ``scvt_params``):
    reference angle clipped to [variator_angle_min, variator_angle_max] minus
    ``angle_margin``; reference rate clipped to ±variator_rate_max; when |θ̇| exceeds
    the rate limit the acceleration demand may only slow the variator down; F_s
    saturated at ±shifting_force_max. Every limit that acts is reported.
    """

    def __init__(self, scvt_params: ScvtParams, gains: Optional[Gains] = None,
                 case: str = 'A', angle_margin: float = 0.0,
                 force_limit: float | None = None, lookahead: float = 0.0):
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
        self._last_nu = 0.0

    def set_gains(self, gains: Gains, loop_period: float | None = None) -> None:
        validate_gains(gains, loop_period)
        self.gains = gains

    def reset(self) -> None:
        """Forget the acceleration memory of the lookahead (after a HOLD)."""
        self._last_nu = 0.0

    def feedforward(self, theta: float, input_force: float, output_force: float,
                    nu: float) -> float:
        """Eq. 23 without limits: F_s = (D ν + a12 (F_i cos θ − F_o sin θ)) / a22."""
        c = self._c
        return (c.det * nu + c.a12 * model.sphere_load(theta, input_force, output_force)) / c.a22

    def compute(self, theta: float, theta_dot: float, input_force: float, output_force: float,
                theta_d: float, theta_dot_d: float = 0.0,
                theta_ddot_d: float = 0.0) -> ControlOutput:
        """One control step; all inputs must be finite (the supervisor checks them).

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
        # tuple.__new__ = ControlOutput(...) without the NamedTuple's Python-level __new__
        return _new_tuple(ControlOutput, (
            fs, demand, bool(limits), e, ed, model.equilibrium_angle(input_force, output_force),
            nu, td, tuple(dict.fromkeys(limits)) if limits else ()))


# --------------------------------------------------------------------------------------
# Supervisor: input validation and staleness -> HOLD / FORCE
# --------------------------------------------------------------------------------------

class SupervisorState(IntEnum):
    """Same numbering as scvt_msgs/ShiftControllerStatus.STATE_*."""
    IDLE = 0
    RUNNING = 1
    STALE = 2
    FAULT = 3


class Decision(NamedTuple):
    hold: bool              # True: command MODE_HOLD (the safe action)
    state: SupervisorState
    reason: str


def _finite(*vals) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)


# A stamp further than this from the node's clock is taken to be on another clock [s].
CLOCK_MISMATCH = 10.0


def sample_time(arrival: float, age: float,
                mismatch: float = CLOCK_MISMATCH) -> tuple[float, bool]:
    """When a sample was taken, on the clock of ``arrival`` (the steady clock it was taken
    from its queue at), from its age then (node clock now - header stamp); and whether the
    stamp is on the node's clock.

    The staleness of a feed is the age of its newest *sample*, not of its newest arrival:
    a feed that comes in late (a starved driver or plant sending a backlog) is as stale
    as one that stopped. A HIL run on a slowed machine closed the loop on 100 ms old
    states that kept arriving (the controller saw theta = -0.008 while it was 0.03-0.2)
    and the unstable variator ran away (+10 rad of wheel past the plan). Age in
    [0, mismatch]: ``arrival - age``. Slightly negative (the publisher's clock a little
    ahead, /clock late): ``arrival``. Beyond ``mismatch`` either way, or not finite, the
    stamp is on another clock (e.g. simulated-time stamps read without use_sim_time):
    ``arrival``, False (the caller warns)."""
    if not (-mismatch <= age <= mismatch):           # also NaN
        return arrival, False
    return arrival - max(age, 0.0), True


class ShiftSupervisor:
    """Decides every step whether the controller may apply force or must HOLD.

    Pure state machine; times are seconds on any monotonic clock (ROS time works).
    HOLD while: no valid state yet or no reference yet (IDLE); state older than
    ``state_timeout`` (the time given to update_state: the sample's, see sample_time),
    or (tracking) reference older than ``reference_timeout``, or force inputs needed and
    older than ``force_timeout`` (STALE); the last state or
    reference was rejected (FAULT: NaN/inf, out of range), until a valid one arrives;
    hold requested (service). Recovers by itself when valid data returns.
    """

    def __init__(self, scvt_params: ScvtParams, state_timeout: float = 0.05,
                 reference_timeout: float = 0.1, force_timeout: float = 0.05,
                 angle_tolerance: float = 0.05, rate_tolerance: float = 2.0):
        for name, v in (('state_timeout', state_timeout),
                        ('reference_timeout', reference_timeout),
                        ('force_timeout', force_timeout)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be finite and > 0, got {v!r}')
        self.p = scvt_params
        self.state_timeout = state_timeout
        self.reference_timeout = reference_timeout
        self.force_timeout = force_timeout
        self.angle_tolerance = angle_tolerance
        self.rate_tolerance = rate_tolerance
        self.reset()

    def reset(self) -> None:
        self.state_time: float | None = None
        self.state = None               # (theta, theta_dot)
        self.state_fault: str | None = None
        self.reference_time: float | None = None
        self.reference = None           # (mode_track: bool, theta_d, theta_dot_d, theta_ddot_d)
        self.reference_fault: str | None = None
        self.force_time: float | None = None
        self.forces = None              # (F_i, F_o)
        self.force_fault: str | None = None
        self.hold_requested = False
        self.rejected = 0

    # -- inputs ---------------------------------------------------------------------
    def update_state(self, now: float, theta: float, theta_dot: float) -> str | None:
        """Offer a measured state. Returns None if accepted, else the rejection reason."""
        reason = None
        if not _finite(theta, theta_dot):
            reason = f'state not finite (theta={theta!r}, theta_dot={theta_dot!r})'
        elif not (self.p.variator_angle_min - self.angle_tolerance <= theta
                  <= self.p.variator_angle_max + self.angle_tolerance):
            reason = (f'variator angle {theta:.4f} rad outside the mechanical range '
                      f'[{self.p.variator_angle_min:.4f}, {self.p.variator_angle_max:.4f}]')
        elif abs(theta_dot) > self.rate_tolerance * self.p.variator_rate_max:
            reason = (f'variator velocity {theta_dot:.3f} rad/s beyond '
                      f'{self.rate_tolerance:g} x variator_rate_max')
        self.state_time = now  # a message arrived: not stale, but maybe faulty
        if reason is None:
            self.state = (float(theta), float(theta_dot))
        else:
            self.rejected += 1
        self.state_fault = reason
        return reason

    def update_reference(self, now: float, track: bool, theta_d: float,
                         theta_dot_d: float = 0.0, theta_ddot_d: float = 0.0) -> str | None:
        """Offer a reference (track=False: regulate theta_d, derivatives ignored)."""
        if not track:
            theta_dot_d, theta_ddot_d = 0.0, 0.0
        reason = None
        if not _finite(theta_d, theta_dot_d, theta_ddot_d):
            reason = (f'reference not finite ({theta_d!r}, {theta_dot_d!r}, '
                      f'{theta_ddot_d!r})')
        elif not self.p.variator_angle_min <= theta_d <= self.p.variator_angle_max:
            reason = (f'reference angle {theta_d:.4f} rad outside '
                      f'[{self.p.variator_angle_min:.4f}, {self.p.variator_angle_max:.4f}]')
        elif abs(theta_dot_d) > self.rate_tolerance * self.p.variator_rate_max:
            reason = f'reference velocity {theta_dot_d:.3f} rad/s beyond the rate limit'
        if reason is None:
            self.reference = (bool(track), float(theta_d), float(theta_dot_d),
                              float(theta_ddot_d))
            self.reference_time = now
        else:
            self.rejected += 1
        self.reference_fault = reason
        return reason

    def update_forces(self, now: float, input_force: float, output_force: float) -> str | None:
        reason = None
        if not _finite(input_force, output_force):
            reason = f'forces not finite (F_i={input_force!r}, F_o={output_force!r})'
        if reason is None:
            self.forces = (float(input_force), float(output_force))
            self.force_time = now
        else:
            self.rejected += 1
        self.force_fault = reason
        return reason

    def set_hold(self, hold: bool) -> None:
        self.hold_requested = bool(hold)

    # -- decision -------------------------------------------------------------------
    def decide(self, now: float, need_forces: bool = True) -> Decision:
        S = SupervisorState
        if self.hold_requested:
            return Decision(True, S.IDLE, 'hold requested')
        if self.state_time is None:
            return Decision(True, S.IDLE, 'no state received yet')
        age = now - self.state_time
        if age > self.state_timeout:
            return Decision(True, S.STALE, f'scvt/state stale ({age * 1e3:.0f} ms > '
                                           f'{self.state_timeout * 1e3:.0f} ms)')
        if self.state_fault is not None:
            return Decision(True, S.FAULT, 'state rejected: ' + self.state_fault)
        if self.reference_fault is not None:
            return Decision(True, S.FAULT, 'reference rejected: ' + self.reference_fault)
        if self.reference is None:
            return Decision(True, S.IDLE, 'no reference received yet')
        if self.reference[0] and now - self.reference_time > self.reference_timeout:
            return Decision(True, S.STALE, 'tracking reference stale '
                            f'({(now - self.reference_time) * 1e3:.0f} ms)')
        if need_forces:
            if self.forces is None:
                if self.force_fault is not None:
                    return Decision(True, S.FAULT, 'forces rejected: ' + self.force_fault)
                return Decision(True, S.IDLE, 'no force estimate yet')
            if now - self.force_time > self.force_timeout:
                return Decision(True, S.STALE, 'force inputs stale '
                                f'({(now - self.force_time) * 1e3:.0f} ms)')
        return Decision(False, S.RUNNING, 'running')


# --------------------------------------------------------------------------------------
# The paper's tracking test (Figs. 9-10) and a closed-loop simulator
# --------------------------------------------------------------------------------------

PAPER_INITIAL_ANGLE = math.radians(42.0)


def paper_reference(t: float, phi: float) -> tuple[float, float, float]:
    """θ_d = (π/3) sin(π t/2 + φ) and its two derivatives (the '+φ' reading, see doc)."""
    w = math.pi / 2.0
    a = math.pi / 3.0
    s, c = math.sin(w * t + phi), math.cos(w * t + phi)
    return a * s, a * w * c, -a * w * w * s


class SimulationResult(NamedTuple):
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    omega: np.ndarray
    theta_d: np.ndarray
    error: np.ndarray
    shifting_force: np.ndarray
    saturated: np.ndarray
    diverged_at: float     # first time |θ| left (−π/2, π/2) (nan: never)


def simulate_shift(p: ScvtParams, law: Optional[ShiftControlLaw], t_end: float,
                   theta0: float, theta_dot0: float = 0.0,
                   input_force: float = 1.0, output_force: float = 1.0,
                   reference: Optional[Callable[[float], tuple]] = None,
                   dt: float = 1e-3, control_period: float | None = None) -> SimulationResult:
    """Integrate eq. 3 with RK4 at ``dt``; the law runs every ``control_period``.

    ``control_period`` > 0: zero-order hold, like the 1 kHz node (default ``dt``);
    ``control_period=0``: the law inside every RK4 stage (continuous-time law, as in
    the paper's simulation). ``law=None`` is open loop (F_s = 0). ``reference(t)``
    returns (θ_d, θ̇_d, θ̈_d); default the paper's with φ from the forces. Stops early
    if θ leaves (−π/2, π/2) (open-loop divergence).
    """
    phi = model.equilibrium_angle(input_force, output_force)
    if reference is None:
        def reference(t, _phi=phi):
            return paper_reference(t, _phi)
    cp = dt if control_period is None else control_period
    n = int(round(t_end / dt)) + 1
    if cp < 0 or not math.isfinite(cp):
        raise ValueError('control_period must be finite and >= 0')
    every = max(1, int(round(cp / dt))) if cp > 0 else 1
    t = np.arange(n) * dt
    out = {k: np.full(n, np.nan) for k in ('theta', 'theta_dot', 'omega', 'theta_d', 'fs')}
    sat = np.zeros(n, dtype=bool)
    th, thd, om = float(theta0), float(theta_dot0), 0.0
    fs, saturated = 0.0, False
    diverged = math.nan
    fi, fo = input_force, output_force

    def f(x1, x2, u):
        return model.shift_dynamics(x1, x2, u, fi, fo, p)

    continuous = cp == 0.0

    def f(tk, x1, x2):
        """(θ̈, ω̇) with the law evaluated at this stage (continuous) or held (ZOH)."""
        u = fs
        if continuous and law is not None:
            u = law.compute(x1, x2, fi, fo, *reference(tk)).shifting_force
        return model.shift_dynamics(x1, x2, u, fi, fo, p)

    for k in range(n):
        tk = t[k]
        ref = reference(tk)
        if law is not None and (continuous or k % every == 0):
            co = law.compute(th, thd, fi, fo, *ref)
            fs, saturated = co.shifting_force, co.saturated
        out['theta'][k], out['theta_dot'][k], out['omega'][k] = th, thd, om
        out['theta_d'][k], out['fs'][k] = ref[0], fs
        sat[k] = saturated
        if abs(th) >= math.pi / 2:
            diverged = tk
            break
        if k == n - 1:
            break
        # RK4 on (θ, θ̇, ω)
        h = 0.5 * dt
        a1, w1 = f(tk, th, thd)
        v2 = thd + h * a1
        a2, w2 = f(tk + h, th + h * thd, v2)
        v3 = thd + h * a2
        a3, w3 = f(tk + h, th + h * v2, v3)
        v4 = thd + dt * a3
        a4, w4 = f(tk + dt, th + dt * v3, v4)
        th += dt / 6.0 * (thd + 2.0 * v2 + 2.0 * v3 + v4)
        thd += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        om += dt / 6.0 * (w1 + 2.0 * w2 + 2.0 * w3 + w4)
    err = out['theta'] - out['theta_d']
    return SimulationResult(t, out['theta'], out['theta_dot'], out['omega'], out['theta_d'],
                            err, out['fs'], sat, diverged)


def settling_time(t: np.ndarray, e: np.ndarray, fraction: float = 0.01,
                  relative_to: str = 'initial') -> float:
    """First time after which |e| stays ≤ fraction · |e_ref| (nan if never).

    ``relative_to``: 'initial' (|e(0)|) or 'peak' (max |e|)."""
    e = np.asarray(e, dtype=float)
    ok = np.isfinite(e)
    t, e = np.asarray(t)[ok], e[ok]
    ref = abs(e[0]) if relative_to == 'initial' else float(np.max(np.abs(e)))
    if relative_to not in ('initial', 'peak'):
        raise ValueError("relative_to must be 'initial' or 'peak'")
    above = np.nonzero(np.abs(e) > fraction * ref)[0]
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return float(t[last + 1]) if last + 1 < t.size else math.nan
