"""
The switch handshake of a running mission with the pivot sequencer (pure Python).

Each switch period of the plan asks the sequencer for the other mode. Two signals confirm
the switch, so that one lost message does not stall the mission: the result of the
switch_mode action (:meth:`SwitchHandshake.result`) and the sequencer's latched state
(:meth:`SwitchHandshake.observe`, the values of scvt_msgs/PivotState) showing the target
mode after the request. A failed result, or FAULT after the request, fails the switch.
A request the sequencer has not taken up - ``resend_after`` after it, the latest state
seen since the request is still the starting mode - was lost on the way (the goal or its
answer): it is asked again, and switching to the mode already engaged is idempotent in
the sequencer. A FAULT the sequencer still showed from before the request counts only
once it has moved on (a request takes it out of FAULT: a retry).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from .predictor import Mode
from .runner_types import SwitchRequest
from ..sequencer import SeqState

__all__ = ['SwitchPeriod', 'SequencerView', 'SwitchHandshake']

_STATE_OF = {Mode.DRIVE: SeqState.DRIVE, Mode.PIVOT: SeqState.PIVOT}


@dataclass(frozen=True)
class SequencerView:
    """The sequencer's state as last observed, at the observer's clock."""

    stamp: float
    state: SeqState
    detail: str = ''


@dataclass
class SwitchPeriod:
    """What is known about one switch period of the plan."""

    segment_index: int
    target: Mode
    requested_at: Optional[float] = None    # the last request [s]
    attempts: int = 0
    confirmed: bool = False
    failure: Optional[str] = None           # why the switch failed
    seen_at_request: Optional[SeqState] = None
    moved: bool = False                     # another state seen since the request
    still_since: Optional[float] = None     # wheels settled since [s]
    held_since: Optional[float] = None      # the plan clock reached its end unconfirmed [s]
    residual: float = 0.0                   # residual of the run or turn before, then [rad]
    bound: float = math.inf                 # closing bound from held_since [s]

    @property
    def origin(self) -> SeqState:
        return SeqState.PIVOT if self.target == Mode.DRIVE else SeqState.DRIVE

    @property
    def goal(self) -> SeqState:
        return _STATE_OF[self.target]

    @property
    def requested(self) -> bool:
        return self.requested_at is not None

    @property
    def pending(self) -> bool:
        return self.requested and not self.confirmed and self.failure is None


class SwitchHandshake:

    def __init__(self, segments, resend_after: float):
        self.periods = {s.index: SwitchPeriod(s.index, s.type.switch_target)
                        for s in segments if s.type.is_switch}
        self.resend_after = float(resend_after)
        self.sequencer: Optional[SequencerView] = None
        self._pending: Optional[SwitchPeriod] = None

    def period(self, segment_index: int) -> Optional[SwitchPeriod]:
        return self.periods.get(segment_index)

    def request(self, now: float, period: SwitchPeriod) -> SwitchRequest:
        """Make the first request of ``period``."""
        return self._ask(now, period)

    def resend(self, now: float, period: SwitchPeriod) -> Optional[SwitchRequest]:
        """Repeat the request when the sequencer has not taken it up (module docstring)."""
        seen = self.sequencer
        if (not period.pending or seen is None or seen.stamp < period.requested_at
                or now - period.requested_at < self.resend_after):
            return None
        idle = seen.state == period.origin or (seen.state == SeqState.FAULT
                                               and not period.moved)
        return self._ask(now, period) if idle else None

    def _ask(self, now: float, period: SwitchPeriod) -> SwitchRequest:
        period.requested_at = now
        period.attempts += 1
        period.seen_at_request = self.sequencer.state if self.sequencer else None
        period.moved = False
        self._pending = period
        return SwitchRequest(period.target, period.segment_index, period.attempts)

    def observe(self, now: float, state, detail: str = '') -> Optional[str]:
        """
        Take the sequencer's state (a SeqState or its number).

        Returns the reason when refused.
        """
        try:
            state = SeqState(state)
        except (ValueError, TypeError):
            return (f'sequencer state {state!r} rejected (one of '
                    f'{", ".join(f"{s.name} = {s.value}" for s in SeqState)})')
        if not (isinstance(now, (int, float)) and math.isfinite(now)):
            return f'sequencer state at time {now!r} rejected (must be finite)'
        self.sequencer = SequencerView(float(now), state, str(detail))
        p = self._pending
        if p is None or not p.pending or now < p.requested_at:
            return None
        if state == p.goal:
            p.confirmed = True
        elif state == SeqState.FAULT:
            if p.moved or p.seen_at_request != SeqState.FAULT:
                p.failure = f'pivot sequencer FAULT: {detail}' if detail else \
                    'pivot sequencer FAULT'
        elif state != p.seen_at_request:
            p.moved = True
        return None

    def result(self, segment_index: int, success: bool, message: str = '') -> Optional[str]:
        """
        Take the switch_mode result for switch period ``segment_index``.

        Returns a note when it changes nothing (not requested, or already decided).
        """
        if isinstance(segment_index, bool) or not isinstance(segment_index, int) \
                or segment_index not in self.periods:
            raise ValueError(f'segment {segment_index!r} is not a switch period of the plan '
                             f'(switch periods: {sorted(self.periods)})')
        p = self.periods[segment_index]
        if not p.requested:
            return f'switch result for segment {segment_index} ignored: not requested'
        if not p.pending:
            return (f'switch result for segment {segment_index} ignored: already '
                    f'{"confirmed" if p.confirmed else "failed"}')
        if success:
            p.confirmed = True
        else:
            p.failure = message or 'switch failed'
        return None
