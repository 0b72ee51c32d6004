"""
Pivot sequencer core: the state machine that swings the pivot switch (paper §5.1).

Pure Python (no rclpy); time is passed in (``now`` [s], any monotonic clock: the node's
clock, sim time or a fake clock in tests).

States (the values are scvt_msgs/PivotState.STATE_*)::

    DRIVE --request(pivot)--> STOPPING --wheels stopped--> SWITCHING_TO_PIVOT --end stop,
      ^                          |                           mode confirmed--> PIVOT
      |                          +--wheels did not stop: back (request fails)
      +---- SWITCHING_TO_DRIVE <--wheels stopped-- STOPPING <--request(drive)-- PIVOT
    any SWITCHING_* --timeout / no end stop / wrong mode / stale feedback / wheels turning /
                      cancel mid-swing--> FAULT (switch OFF)
    FAULT --request(x)--> STOPPING (a retry, with every check again)

Sequence of one switch: (the planner brings the output to neutral;) wait until both
output speeds stay below ``stopped_speed`` for ``stop_settle_time``; drive the switch
motor towards the target (command re-sent by the node at 20 Hz) until its current
crosses the preset limit (``end_stop`` flag of pivot_switch/state, or current >=
``current_limit``; latched between steps, a single sample suffices) or
``switch_timeout``; switch the motor OFF; confirm that the switch reports the target
mode within ``confirm_timeout``. Reaching the target mode WITHOUT the current crossing
the limit is not enough: that switch ends in FAULT at the timeout.

Refusals (``request`` returns ``Decision(False, reason)``, nothing changes): busy with
another switch; output speeds above ``refuse_speed``; no wheel speed or no switch
feedback for ``feedback_timeout``. A request for the mode already engaged succeeds at
once. The motor command is OFF in every state except the swing itself: the safe state.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
import math
from typing import NamedTuple, Optional

__all__ = ['SeqState', 'SequencerConfig', 'SwitchFeedback', 'Decision', 'SwitchEvent',
           'SequencerOutput', 'PivotSequencer', 'DIRECTION_OFF', 'DIRECTION_TO_PIVOT',
           'DIRECTION_TO_DRIVE', 'SWITCH_MODE_DRIVE', 'SWITCH_MODE_PIVOT', 'SWITCH_MODE_MOVING',
           'SWITCH_MODE_UNKNOWN']

# scvt_msgs/PivotSwitchCommand.DIRECTION_* and PivotSwitchState.MODE_*
DIRECTION_OFF, DIRECTION_TO_PIVOT, DIRECTION_TO_DRIVE = 0, 1, -1
SWITCH_MODE_DRIVE, SWITCH_MODE_PIVOT, SWITCH_MODE_MOVING, SWITCH_MODE_UNKNOWN = 0, 1, 2, 3


class SeqState(IntEnum):
    DRIVE = 0
    STOPPING = 1
    SWITCHING_TO_PIVOT = 2
    PIVOT = 3
    SWITCHING_TO_DRIVE = 4
    FAULT = 5


_TARGETS = {'drive': SeqState.DRIVE, 'pivot': SeqState.PIVOT}
_SWITCH_MODE_OF = {SeqState.DRIVE: SWITCH_MODE_DRIVE, SeqState.PIVOT: SWITCH_MODE_PIVOT}


@dataclass(frozen=True)
class SequencerConfig:
    stopped_speed: float = 1.0       # |output speed| below which the wheels are stopped [rad/s]
    refuse_speed: float = 5.0        # |output speed| above which a request is refused [rad/s]
    stop_settle_time: float = 0.05   # the wheels must stay stopped this long [s]
    stop_timeout: float = 3.0        # ... within this long after the request [s]
    switch_timeout: float = 4.0      # end stop must be reached within this long [s]
    confirm_timeout: float = 0.5     # switch must report the target mode this long after [s]
    # End-stop samples in the first end_stop_blanking of a swing are ignored: the motor's
    # inrush current at start can cross the limit, and the device may still hold the
    # previous end stop's flag (the plant holds it 0.1 s).
    end_stop_blanking: float = 0.2   # [s]
    feedback_timeout: float = 0.5    # wheel speed / switch state older than this: stale [s]
    current_limit: float = 1.5       # preset current limit of the switch motor [A]

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {v!r}')
        if self.refuse_speed < self.stopped_speed:
            raise ValueError('refuse_speed must be >= stopped_speed')


@dataclass(frozen=True)
class SwitchFeedback:
    """pivot_switch/state in SI units; ``stamp`` on the sequencer's clock."""

    stamp: float
    mode: int
    motor_on: bool
    motor_direction: int
    motor_current: float
    end_stop: bool


class Decision(NamedTuple):
    accepted: bool
    reason: str


@dataclass(frozen=True)
class SwitchEvent:
    """End of a requested switch: success (target engaged) or failure with a message."""

    success: bool
    message: str
    mode: int            # PivotSwitchState.MODE_* reported at the end (UNKNOWN if none)
    duration: float      # since the request [s]
    target: str


class SequencerOutput(NamedTuple):
    state: SeqState
    direction: int       # PivotSwitchCommand.DIRECTION_*
    detail: str
    event: Optional[SwitchEvent]
    changed: bool        # state changed in this step


@dataclass
class _Job:
    target: str
    origin: SeqState
    t_request: float
    t_stopped_since: Optional[float] = None
    t_swing: Optional[float] = None
    t_end_stop: Optional[float] = None
    peak_current: float = 0.0
    end_stop_fb: Optional[SwitchFeedback] = None   # latched: the end stop is an edge


class PivotSequencer:
    def __init__(self, config: SequencerConfig | None = None,
                 initial: SeqState = SeqState.DRIVE):
        self.config = config or SequencerConfig()
        self.state = SeqState(initial)
        self.detail = 'start'
        self.direction = DIRECTION_OFF
        self._job: Optional[_Job] = None
        self._wheels: Optional[tuple] = None        # (stamp, left, right)
        self._switch: Optional[SwitchFeedback] = None
        self._events: list = []
        self._changed = False

    # ---- inputs ----------------------------------------------------------------------
    def observe_wheels(self, now: float, left: float, right: float) -> Optional[str]:
        """Output speeds [rad/s] (scvt/state). Returns a reason if refused (non-finite)."""
        if not (math.isfinite(left) and math.isfinite(right)):
            return f'non-finite output speed ({left}, {right}) ignored'
        self._wheels = (now, float(left), float(right))
        return None

    def observe_switch(self, fb: SwitchFeedback) -> Optional[str]:
        if not math.isfinite(fb.motor_current):
            return f'non-finite switch current {fb.motor_current} ignored'
        if fb.mode not in (SWITCH_MODE_DRIVE, SWITCH_MODE_PIVOT, SWITCH_MODE_MOVING,
                           SWITCH_MODE_UNKNOWN):
            return f'unknown switch mode {fb.mode} ignored'
        self._switch = fb
        job = self._job
        if job is not None and job.t_swing is not None and fb.stamp >= job.t_swing:
            # latch what happens between two steps: the peak current and the end stop
            # (one sample of it may be followed at once by the motor-off samples)
            job.peak_current = max(job.peak_current, abs(fb.motor_current))
            blanked = fb.stamp - job.t_swing < self.config.end_stop_blanking
            if job.end_stop_fb is None and not blanked and (
                    fb.end_stop or abs(fb.motor_current) >= self.config.current_limit):
                job.end_stop_fb = fb
        return None

    @property
    def busy(self) -> bool:
        return self.state in (SeqState.STOPPING, SeqState.SWITCHING_TO_PIVOT,
                              SeqState.SWITCHING_TO_DRIVE)

    @property
    def target(self) -> Optional[str]:
        return self._job.target if self._job else None

    def wheel_speed(self, now: float) -> Optional[float]:
        """Largest |output speed| if fresh, else None."""
        if self._wheels is None or now - self._wheels[0] > self.config.feedback_timeout:
            return None
        return max(abs(self._wheels[1]), abs(self._wheels[2]))

    def switch_fresh(self, now: float) -> bool:
        """Return whether a pivot_switch/state younger than feedback_timeout has been seen."""
        return (self._switch is not None
                and now - self._switch.stamp <= self.config.feedback_timeout)

    @property
    def last_switch(self) -> Optional[SwitchFeedback]:
        """Return the newest pivot_switch/state taken (None before the first)."""
        return self._switch

    # ---- commands --------------------------------------------------------------------
    def request(self, target: str, now: float) -> Decision:
        """Ask for mode ``target`` ('drive' | 'pivot')."""
        if target not in _TARGETS:
            return Decision(False, f"unknown target mode {target!r} (expected 'drive' or 'pivot')")
        if self.busy:
            return Decision(False, f'busy: {self.state.name} towards {self._job.target.upper()}; '
                                   'request rejected (not queued)')
        goal = _TARGETS[target]
        if self.state == goal:
            self._events.append(SwitchEvent(True, f'already in {goal.name}',
                                            _SWITCH_MODE_OF[goal], 0.0, target))
            return Decision(True, f'already in {goal.name}')
        speed = self.wheel_speed(now)
        if speed is None:
            return Decision(False, 'no fresh output speed (scvt/state) within '
                                   f'{self.config.feedback_timeout:.2f} s: cannot tell the '
                                   'wheels have stopped')
        if speed > self.config.refuse_speed:
            return Decision(False, f'wheels turn at {speed:.2f} rad/s, above the '
                                   f'{self.config.refuse_speed:.2f} rad/s switching threshold: '
                                   'bring the output to neutral first')
        if not self.switch_fresh(now):
            return Decision(False, 'no fresh pivot_switch/state within '
                                   f'{self.config.feedback_timeout:.2f} s')
        self._job = _Job(target=target, origin=self.state, t_request=now)
        self._set(SeqState.STOPPING, f'waiting for the wheels to stop before switching to '
                                     f'{target.upper()}')
        return Decision(True, 'accepted')

    def cancel(self, now: float) -> Optional[SwitchEvent]:
        """
        Abort the current request.

        Before the swing: back where it was. During the swing the gear is between its end
        stops: FAULT (switch OFF).
        """
        job = self._job
        if job is None:
            return None
        if self.state == SeqState.STOPPING:
            self._finish(now, False, 'cancelled before the swing', job.origin)
        else:
            self._fault(now, 'cancelled mid-swing: the switch is between its end stops')
        return self._events[-1] if self._events else None

    # ---- the machine -----------------------------------------------------------------
    def step(self, now: float) -> SequencerOutput:
        c = self.config
        job = self._job
        fb = self._switch
        if self.state in (SeqState.DRIVE, SeqState.PIVOT) and fb is not None \
                and self.switch_fresh(now):
            other = SeqState.PIVOT if self.state == SeqState.DRIVE else SeqState.DRIVE
            if fb.mode == _SWITCH_MODE_OF[other] and not fb.motor_on:
                self._set(other, f'switch reports {other.name}')
        elif self.state == SeqState.STOPPING:
            speed = self.wheel_speed(now)
            if speed is not None and speed <= c.stopped_speed:
                if job.t_stopped_since is None:
                    job.t_stopped_since = now
                if now - job.t_stopped_since >= c.stop_settle_time:
                    if not self.switch_fresh(now):
                        self._finish(now, False, 'no fresh pivot_switch/state: switch not '
                                                 'started', job.origin)
                    else:
                        job.t_swing = now
                        new = (SeqState.SWITCHING_TO_PIVOT if job.target == 'pivot'
                               else SeqState.SWITCHING_TO_DRIVE)
                        self.direction = (DIRECTION_TO_PIVOT if job.target == 'pivot'
                                          else DIRECTION_TO_DRIVE)
                        self._set(new, f'wheels stopped; switch motor on towards '
                                       f'{job.target.upper()}')
            else:
                job.t_stopped_since = None
                if speed is not None and speed > c.refuse_speed:
                    self._finish(now, False, f'wheels sped up to {speed:.2f} rad/s while '
                                             'stopping', job.origin)
                elif now - job.t_request > c.stop_timeout:
                    why = ('no fresh output speed' if speed is None
                           else f'still {speed:.2f} rad/s > {c.stopped_speed:.2f} rad/s')
                    self._finish(now, False, f'wheels did not stop within '
                                             f'{c.stop_timeout:.1f} s ({why})', job.origin)
        elif self.state in (SeqState.SWITCHING_TO_PIVOT, SeqState.SWITCHING_TO_DRIVE):
            self._step_swing(now, job)
        out = SequencerOutput(self.state, self.direction, self.detail,
                              self._events.pop(0) if self._events else None, self._changed)
        self._changed = False
        return out

    def _step_swing(self, now: float, job: _Job):
        c = self.config
        fb = self._switch
        speed = self.wheel_speed(now)
        if speed is not None and speed > c.refuse_speed:
            return self._fault(now, f'wheels turned at {speed:.2f} rad/s during the switch')
        if speed is None:
            return self._fault(now, 'output speed (scvt/state) stale during the switch')
        if not self.switch_fresh(now):
            return self._fault(now, f'no pivot_switch/state for more than '
                                    f'{c.feedback_timeout:.2f} s during the switch')
        target_mode = SWITCH_MODE_PIVOT if job.target == 'pivot' else SWITCH_MODE_DRIVE
        if job.t_end_stop is None:
            hit = job.end_stop_fb
            if hit is not None:
                job.t_end_stop = now
                self.direction = DIRECTION_OFF
                how = 'end-stop flag' if hit.end_stop else 'current'
                self.detail = (f'end stop ({how}, {abs(hit.motor_current):.2f} A, limit '
                               f'{c.current_limit:.2f} A) after {now - job.t_swing:.2f} s; '
                               'switch OFF, confirming mode')
                self._changed = True
            elif now - job.t_swing > c.switch_timeout:
                return self._fault(now, f'switch timed out: no end stop within '
                                        f'{c.switch_timeout:.1f} s (peak current '
                                        f'{job.peak_current:.2f} A, limit '
                                        f'{c.current_limit:.2f} A)')
            return None
        if fb.mode == target_mode and fb.stamp >= job.t_end_stop - 1e-9 and not fb.motor_on:
            goal = _TARGETS[job.target]
            self._finish(now, True, f'switched to {goal.name} in {now - job.t_swing:.2f} s '
                                    f'(peak current {job.peak_current:.2f} A)', goal)
        elif now - job.t_end_stop > c.confirm_timeout:
            self._fault(now, f'end stop reached but the switch reports mode '
                             f'{_mode_name(fb.mode)}, not {job.target.upper()}')
        return None

    # ---- helpers ---------------------------------------------------------------------
    def _set(self, state: SeqState, detail: str):
        if state != self.state or detail != self.detail:
            self._changed = True
        self.state = state
        self.detail = detail

    def _finish(self, now: float, success: bool, message: str, state: SeqState):
        job = self._job
        self.direction = DIRECTION_OFF
        mode = self._switch.mode if self._switch is not None else SWITCH_MODE_UNKNOWN
        self._events.append(SwitchEvent(success, message, mode, now - job.t_request, job.target))
        self._job = None
        self._set(state, message)

    def _fault(self, now: float, message: str):
        self._finish(now, False, message, SeqState.FAULT)


def _mode_name(mode: int) -> str:
    return {SWITCH_MODE_DRIVE: 'DRIVE', SWITCH_MODE_PIVOT: 'PIVOT', SWITCH_MODE_MOVING: 'MOVING',
            SWITCH_MODE_UNKNOWN: 'UNKNOWN'}.get(mode, str(mode))
