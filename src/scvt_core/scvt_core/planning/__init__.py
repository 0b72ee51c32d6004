"""
Mission planning and execution, pure Python (no rclpy).

- :mod:`.mission`: the mission file format (YAML) and its validation;
- :mod:`.profile`: the sine-ramp wheel-speed profile, the least-energy (spline) one and
  the stop ramp;
- :mod:`.predictor`: load, traction, motor-speed prediction and the variator reference;
- :mod:`.plan`: a mission expanded into timed, checked segments (:func:`plan_mission`);
- :mod:`.optimal`: the least-energy profiles of ``profile: least_energy`` entries
  (:func:`optimise_plan`), with :mod:`.optimal_model` (the energy model),
  :mod:`.optimal_limits` (the limits they keep) and :mod:`.optimal_report` (the report,
  ``python -m scvt_core.planning.optimal MISSION``);
- :mod:`.runner`: :class:`MissionRunner`, the plan run on line (its API in the module
  docstring), with :mod:`.runner_types` (its enums and dataclasses), :mod:`.switching`
  (the switch handshake with the pivot sequencer) and :mod:`.rotation` (the wheel
  rotation measured);
- :mod:`.velocity`: :class:`VelocityFollower`, the robot driven by velocity commands
  (cmd_vel): the mixing rule, the ramps and the mode changes in its module docstring.
"""
from .mission import (default_missions_dir, EntryType, load_mission, Mission, mission_to_yaml,
                      MissionError, MissionLimits, one_pivot_mission, parse_mission, PivotSegment,
                      SEGMENT_TYPES, StraightSegment, WaitSegment)
from .plan import DEFAULT_DT, Plan, plan_mission, PlanSample, PlanSegment, SegmentType
from .predictor import (Mode, mode_wheel_inertia, MotorSpeedPredictor, traction_acceleration_limit,
                        variator_reference, wheel_power)
from .profile import ProfileKind, SineProfile, SplineProfile, StopRamp
from .runner import MissionRunner
from .runner_types import (ClosedRun, Fault, MissionResult, Phase, RunnerConfig,
                           RunnerOutput, SwitchRequest)
from .velocity import (follower_config, FOLLOWER_PARAMETERS, FollowerConfig, FollowerOutput,
                       FollowerState, VelocityFollower)

__all__ = [
    'SEGMENT_TYPES', 'EntryType', 'Mission', 'MissionError', 'MissionLimits', 'PivotSegment',
    'StraightSegment', 'WaitSegment', 'default_missions_dir', 'load_mission',
    'mission_to_yaml', 'one_pivot_mission', 'parse_mission',
    'DEFAULT_DT', 'Plan', 'PlanSample', 'PlanSegment', 'SegmentType', 'plan_mission',
    'MoveResult', 'OptimalConfig', 'OptimalResult', 'optimise_plan', 'EnergyModel',
    'Mode', 'MotorSpeedPredictor', 'mode_wheel_inertia', 'traction_acceleration_limit',
    'variator_reference', 'wheel_power',
    'ProfileKind', 'SineProfile', 'SplineProfile', 'StopRamp',
    'MissionRunner',
    'ClosedRun', 'Fault', 'MissionResult', 'Phase', 'RunnerConfig', 'RunnerOutput',
    'SwitchRequest',
    'FOLLOWER_PARAMETERS', 'FollowerConfig', 'FollowerOutput', 'FollowerState',
    'VelocityFollower', 'follower_config',
]

# the least-energy optimisation (scipy.optimize) loads on first use: the nodes that
# import this package rarely need it, and `python -m scvt_core.planning.optimal` runs
# that module as a script
_LAZY = {'MoveResult': 'optimal', 'OptimalConfig': 'optimal', 'OptimalResult': 'optimal',
         'optimise_plan': 'optimal', 'EnergyModel': 'optimal_model'}


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    import importlib
    return getattr(importlib.import_module(f'.{_LAZY[name]}', __name__), name)
