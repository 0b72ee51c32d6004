"""
The pivot switch device: an uncontrolled motor that swings the output shaft.

It swings the shaft between the drive and the pivot end stops (paper §5.1, §5.3). The
shaft takes ``pivot.switch_time`` from stop to stop at the running current. At an
end stop the current rises towards the stall current (first order, time constant
``pivot_current_tau``); when it crosses ``pivot.current_limit`` the device cuts its
motor (it stays off for that direction until a command of the other direction) and
raises the end-stop flag for ``end_stop_hold``. The motor stops when no command
came for ``pivot_command_timeout``. The device writes the pivot fields of the
:class:`~scvt_core.plant.state.PlantState` it steps (position, mode, motor direction,
current, end stop); what a change of mode does to the drivetrain is the plant's
(:meth:`scvt_core.plant.dynamics.ContactDynamics._pivot_engage`).
"""
from __future__ import annotations

import math

from scvt_core.params import PivotParams

from .options import (DIRECTION_OFF, DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT, PIVOT_DRIVE,
                      PIVOT_MOVING, PIVOT_PIVOT, PlantOptions)
from .state import PlantState

__all__ = ['PivotSwitch']


class PivotSwitch:
    """The switch motor with its current limit and command watchdog."""

    def __init__(self, params: PivotParams, options: PlantOptions):
        self._pp = params
        self._h = options.step
        self._tau = options.pivot_current_tau
        self._gain = min(1.0, options.step / options.pivot_current_tau)  # at the default step
        self._timeout = options.pivot_command_timeout + 1e-12
        self._end_stop_hold = options.end_stop_hold
        self.reset()

    def reset(self) -> None:
        """No command yet, motor off, no end stop seen."""
        self._t_cmd = -math.inf
        self._cmd = DIRECTION_OFF
        self._latched = 0                # direction whose end stop cut the motor off
        self._t_end_stop = -math.inf

    def command(self, direction: int, s: PlantState) -> None:
        """
        Take a PivotSwitchCommand direction at time ``s.t``: +1 to pivot, -1 to drive, 0 off.

        An unknown direction turns the motor off and raises ValueError.
        """
        if direction not in (DIRECTION_OFF, DIRECTION_TO_PIVOT, DIRECTION_TO_DRIVE):
            self._cmd = DIRECTION_OFF
            raise ValueError(f'pivot command: unknown direction {direction!r} (OFF applied)')
        if direction != DIRECTION_OFF and direction != self._latched:
            # a new swing: the latched end-stop flag of the last one clears at once
            s.end_stop = False
        self._cmd = int(direction)
        self._t_cmd = s.t

    def step(self, s: PlantState, h: float):
        """
        Advance the device by ``h`` seconds at the time ``s.t``.

        Returns the pivot mode before the step when the motor ran (the mode is then derived anew
        from the position), None when it was off (position, mode unchanged).
        """
        t = s.t
        if t - self._t_cmd > self._timeout:
            self._cmd = DIRECTION_OFF
        d = self._cmd
        latched = self._latched
        if d != latched:
            latched = self._latched = 0 if d != 0 else latched
        on = d != 0 and latched != d
        pos = s.pivot_position
        # first-order current: gain min(1, h / tau), computed once for the default step
        a = self._gain if h == self._h else min(1.0, h / self._tau)
        pc = s.pivot_current
        if on:
            pp = self._pp
            at_stop = (d > 0 and pos >= 1.0) or (d < 0 and pos <= 0.0)
            if at_stop:
                target = pp.stall_current
            else:
                target = pp.running_current
                pos = pos + d * h / pp.switch_time
                if pos > 1.0 - 1e-9:
                    pos = 1.0
                elif pos < 1e-9:
                    pos = 0.0
                s.pivot_position = pos
                s.end_stop = False
            s.pivot_current = pc = pc + (target - pc) * a
            if pc >= pp.current_limit and target == pp.stall_current:
                s.end_stop = True
                self._t_end_stop = t
                self._latched = d            # the device cuts its motor at the current limit
                on = False
            elif s.end_stop and t - self._t_end_stop > self._end_stop_hold:
                s.end_stop = False
        else:
            s.pivot_current = pc + (0.0 - pc) * a        # target 0
            if s.end_stop and t - self._t_end_stop > self._end_stop_hold:
                # the flag reports the crossing for end_stop_hold, then clears: a stale
                # flag must not be mistaken for the end stop of the next swing
                s.end_stop = False
            s.pivot_motor_direction = 0
            # the position did not move: the mode is the one the last call (or the
            # plant's reset) derived from it
            return None
        s.pivot_motor_direction = d if on else 0
        old = s.pivot_mode
        if pos <= 0.0:
            s.pivot_mode = PIVOT_DRIVE
        elif pos >= 1.0:
            s.pivot_mode = PIVOT_PIVOT
        else:
            s.pivot_mode = PIVOT_MOVING
        return old
