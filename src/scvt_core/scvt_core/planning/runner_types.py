"""
The public types of :class:`~scvt_core.planning.runner.MissionRunner`.

They are its phases, results and faults (enums), its configuration and what one step gives
(dataclasses).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from enum import StrEnum
import math
from typing import Optional

from .plan import SegmentType
from .predictor import Mode

__all__ = ['Phase', 'MissionResult', 'Fault', 'RunnerConfig', 'SwitchRequest', 'ClosedRun',
           'RunnerOutput', 'DEFAULT_FAULT_MESSAGES']


class Phase(StrEnum):
    IDLE = 'idle'              # not started
    RUNNING = 'running'        # a run, a turn, a wait, or a switch period once confirmed
    CLOSING = 'closing'        # switch period: the run or turn before it closes, wheels settle
    SWITCHING = 'switching'    # switch period: switch requested, not yet confirmed
    STOPPING = 'stopping'      # ramping the wheels to a stop after a cancel or a fault
    FINISHED = 'finished'      # at neutral; see the result


class MissionResult(StrEnum):
    """How a mission ended (as nav2_simple_commander's TaskResult)."""

    SUCCEEDED = 'succeeded'
    CANCELED = 'canceled'      # Fault.CANCELED: the operator's cancel
    FAILED = 'failed'          # every other fault


class Fault(StrEnum):
    """Why a mission did not succeed."""

    SWITCH_FAULT = 'switch_fault'  # the pivot sequencer failed the switch (FAULT or result)
    FEED_STALE = 'feed_stale'      # motor speed stale and not back within feed_grace
    CANCELED = 'canceled'          # the operator canceled
    RUNAWAY = 'runaway'            # wheels past the plan by more than max_position_error
    STALLED = 'stalled'            # the wheels do not come to rest within twice the closing bound
    SHUTDOWN = 'shutdown'          # the node shuts down


DEFAULT_FAULT_MESSAGES = {
    Fault.SWITCH_FAULT: 'pivot switch failed', Fault.FEED_STALE: 'motor speed stale',
    Fault.CANCELED: 'canceled by the operator', Fault.RUNAWAY: 'wheels ran away',
    Fault.STALLED: 'wheels do not come to rest', Fault.SHUTDOWN: 'shutting down',
}

# name: (strictly positive, infinity allowed, None allowed)
_RULES = {
    'motor_timeout': (True, False, False), 'motor_speed_filter_time': (False, False, False),
    'feed_grace': (False, True, False), 'stop_accel': (True, False, True),
    'switch_settle': (False, False, False), 'switch_speed': (True, True, False),
    'resend_after': (True, True, False), 'position_gain': (False, False, False),
    'max_correction': (True, False, False), 'closing_integral_gain': (False, False, False),
    'position_tolerance': (True, False, False), 'heading_tolerance': (True, False, True),
    'max_position_error': (True, True, False), 'closing_factor': (True, False, False),
    'closing_settle': (True, True, False),
}


@dataclass(frozen=True)
class RunnerConfig:
    """
    Settings of a :class:`~scvt_core.planning.runner.MissionRunner`.

    SI units, radians of wheel rotation. The defaults are the deployed values of the
    variator_planner node.
    """

    # motor speed: a sample older than motor_timeout is stale; the mission stops
    # (FEED_STALE) when none came for motor_timeout + feed_grace, predicting meanwhile
    motor_timeout: float = 0.2            # [s]
    motor_speed_filter_time: float = 0.02  # first-order filter of the measured speed [s]
    feed_grace: float = 0.5               # [s]
    # rim deceleration of the stop ramp; None: the mission's max_acceleration
    stop_accel: float | None = 1.5        # [m/s^2]
    # a switch is requested once the output shafts turn slower than switch_speed and the
    # run or turn before it is within tolerance, for switch_settle without a break
    switch_settle: float = 0.05           # [s]
    switch_speed: float = 1.0             # [rad/s] output shaft
    # a request the sequencer has not taken up this long after is asked again
    resend_after: float = 1.0             # [s]
    # position feedback: reference = plan + position_gain (planned - measured rotation),
    # the correction at most max_correction of the segment's peak wheel speed; PI with
    # closing_integral_gain while a run or turn closes in the switch period after it
    position_gain: float = 3.0            # [1/s]; 0 = pure feed-forward
    max_correction: float = 0.25          # [-]
    closing_integral_gain: float = 1.0    # [1/s^2]
    position_tolerance: float = 0.3       # a run's residual before a switch [rad of wheel]
    heading_tolerance: float | None = 0.008  # a turn's [rad of heading]; None: as a run
    max_position_error: float = 10.0      # runaway guard, ahead of the plan [rad of wheel]
    # closing bound, from the end of a switch period the plan clock waits at:
    # closing_factor |residual| / (max_correction peak wheel speed) + closing_settle
    closing_factor: float = 3.0           # [-]
    closing_settle: float = 1.5           # [s]

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            positive, inf_ok, none_ok = _RULES[f.name]
            if v is None and none_ok:
                continue
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool)
                  and not math.isnan(v) and (inf_ok or math.isfinite(v))
                  and (v > 0 if positive else v >= 0))
            if not ok:
                want = ('a number > 0' if positive else 'a number >= 0') + (
                    '' if inf_ok else ', finite') + (' or None' if none_ok else '')
                raise ValueError(f'RunnerConfig.{f.name} must be {want}, got {v!r}')


@dataclass(frozen=True)
class SwitchRequest:
    """
    Ask the pivot sequencer for ``target`` (switch_mode) for switch period ``segment_index``.

    ``attempt`` > 1: the same request again (the first was not taken up).
    """

    target: Mode
    segment_index: int
    attempt: int = 1


@dataclass(frozen=True)
class ClosedRun:
    """
    A run or turn as left at the switch request after it (the last one: at the mission's end).

    It holds its planned and its measured rotation and the residual (planned - measured,
    counted from the mission start) [rad of the reference wheel].
    """

    segment_index: int
    planned: float
    made: float
    residual: float


@dataclass(frozen=True)
class RunnerOutput:
    """One step of the runner: the variator reference and the mission's state."""

    phase: Phase
    track: bool                # True: track theta_d (MODE_TRACK); False: regulate theta = 0
    theta_d: float             # [rad] (0 when not tracking)
    theta_dot_d: float         # [rad/s]
    theta_ddot_d: float        # [rad/s^2]
    segment_index: int         # the plan segment (where the stop began while STOPPING)
    segment_type: SegmentType
    label: str
    progress: float            # 0..1 within the segment (of the stop ramp while STOPPING)
    distance: float            # path length so far [m]
    elapsed: float             # since start [s] (at the end: the mission's time)
    plan_time: float           # the plan clock [s] (elapsed less the waits for switches)
    mode: Mode
    wheel_speed: float         # reference wheel speed [rad/s] (right wheel in pivot mode)
    motor_speed: float         # the one used (measured, filtered; or predicted) [rad/s]
    switch_request: Optional[SwitchRequest] = None   # ask the sequencer now
    finished: bool = False
    result: Optional[MissionResult] = None   # set once finished
    fault: Optional[Fault] = None            # set from the stop's start, and at the end
    message: str = ''                        # what happened, for a human
