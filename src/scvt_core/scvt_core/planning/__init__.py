"""Mission planning and execution, pure Python (no rclpy).

- :mod:`.mission`: the mission file format (YAML) and its validation;
- :mod:`.profile`: the sine-ramp wheel-speed profile and the stop ramp;
- :mod:`.predictor`: load, traction, motor-speed prediction and the variator reference;
- :mod:`.plan`: a mission expanded into timed, checked segments (:func:`plan_mission`);
- :mod:`.runner`: :class:`MissionRunner`, the plan run on line (its API in the module
  docstring), with :mod:`.runner_types` (its enums and dataclasses), :mod:`.switching`
  (the switch handshake with the pivot sequencer) and :mod:`.rotation` (the wheel
  rotation measured).
"""
from .mission import (SEGMENT_TYPES, EntryType, Mission, MissionError, MissionLimits,
                      PivotSegment, StraightSegment, WaitSegment, default_missions_dir,
                      load_mission, mission_to_yaml, one_pivot_mission, parse_mission)
from .plan import DEFAULT_DT, Plan, PlanSample, PlanSegment, SegmentType, plan_mission
from .predictor import (Mode, MotorSpeedPredictor, mode_wheel_inertia,
                        traction_acceleration_limit, variator_reference, wheel_power)
from .profile import SineProfile, StopRamp
from .runner import MissionRunner
from .runner_types import (ClosedRun, Fault, MissionResult, Phase, RunnerConfig,
                           RunnerOutput, SwitchRequest)

__all__ = [
    'SEGMENT_TYPES', 'EntryType', 'Mission', 'MissionError', 'MissionLimits', 'PivotSegment',
    'StraightSegment', 'WaitSegment', 'default_missions_dir', 'load_mission',
    'mission_to_yaml', 'one_pivot_mission', 'parse_mission',
    'DEFAULT_DT', 'Plan', 'PlanSample', 'PlanSegment', 'SegmentType', 'plan_mission',
    'Mode', 'MotorSpeedPredictor', 'mode_wheel_inertia', 'traction_acceleration_limit',
    'variator_reference', 'wheel_power',
    'SineProfile', 'StopRamp',
    'MissionRunner',
    'ClosedRun', 'Fault', 'MissionResult', 'Phase', 'RunnerConfig', 'RunnerOutput',
    'SwitchRequest',
]
