"""
Shift supervisor: input validation and staleness decide HOLD or FORCE each step.

Pure Python (no rclpy); times are seconds on any monotonic clock.
"""
from __future__ import annotations

from enum import IntEnum
import math
from typing import NamedTuple

from ..params import ScvtParams

__all__ = ['SupervisorState', 'Decision', 'ShiftSupervisor', 'CLOCK_MISMATCH',
           'sample_time']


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
    """
    Return when a sample was taken and whether its stamp is on the node's clock.

    The time is on the clock of ``arrival`` (the steady clock the sample was taken from its
    queue at) and follows from the sample's age then (node clock now - header stamp).

    The staleness of a feed is the age of its newest *sample*, not of its newest arrival:
    a feed that comes in late (a starved driver or plant sending a backlog) is as stale
    as one that stopped. On a slowed machine a HIL run otherwise closes the loop on 100 ms
    old states that keep arriving (the controller sees theta = -0.008 while it is 0.03-0.2)
    and the unstable variator runs away (+10 rad of wheel past the plan). Age in
    [0, mismatch]: ``arrival - age``. Slightly negative (the publisher's clock a little
    ahead, /clock late): ``arrival``. Beyond ``mismatch`` either way, or not finite, the
    stamp is on another clock (e.g. simulated-time stamps read without use_sim_time):
    ``arrival``, False (the caller warns).
    """
    if not (-mismatch <= age <= mismatch):           # also NaN
        return arrival, False
    return arrival - max(age, 0.0), True


class ShiftSupervisor:
    """
    Decides every step whether the controller may apply force or must HOLD.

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

    def carry_over(self, other: 'ShiftSupervisor') -> None:
        """
        Take the inputs and the hold request of ``other``.

        A reconfiguration changes the limits, not what was measured.
        """
        for attr in ('state_time', 'state', 'state_fault', 'reference_time', 'reference',
                     'reference_fault', 'force_time', 'forces', 'force_fault',
                     'hold_requested', 'rejected'):
            setattr(self, attr, getattr(other, attr))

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
