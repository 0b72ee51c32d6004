"""
The variator planner's messages, from its core's outputs (scvt_core.planning).

Pure conversion, no rclpy: the node stamps and publishes what these return.
"""
from __future__ import annotations

from scvt_core.planning import MissionResult, Mode, Phase, SegmentType
from scvt_msgs.action import FollowMission, SwitchMode
from scvt_msgs.msg import MissionState, ShiftReference

__all__ = ['shift_reference', 'mission_state', 'mission_feedback', 'switch_goal']

_SEGMENT = {SegmentType.STRAIGHT: MissionState.SEGMENT_STRAIGHT,
            SegmentType.WAIT: MissionState.SEGMENT_STRAIGHT,
            SegmentType.SWITCH_TO_PIVOT: MissionState.SEGMENT_SWITCH_TO_PIVOT,
            SegmentType.PIVOT: MissionState.SEGMENT_PIVOT,
            SegmentType.SWITCH_TO_DRIVE: MissionState.SEGMENT_SWITCH_TO_DRIVE}


def shift_reference(track: bool, theta: float, theta_dot: float,
                    theta_ddot: float) -> ShiftReference:
    """Return theta_d and its derivatives: TRACK them, or REGULATE (theta = 0)."""
    return ShiftReference(
        mode=ShiftReference.MODE_TRACK if track else ShiftReference.MODE_REGULATE,
        variator_angle=float(theta), variator_velocity=float(theta_dot),
        variator_acceleration=float(theta_ddot))


def mission_state(out, mission_name: str, segment_count: int) -> MissionState:
    """Return mission/state of a runner output (None: idle)."""
    msg = MissionState(segment_type=MissionState.SEGMENT_IDLE, segment_label='idle',
                       segment_count=segment_count)
    if out is None:
        return msg
    msg.mission_name = mission_name
    msg.segment_index, msg.segment_label = out.segment_index, out.label
    msg.segment_progress, msg.elapsed = float(out.progress), float(out.elapsed)
    msg.distance = float(out.distance)
    if out.finished:
        msg.segment_type = (MissionState.SEGMENT_DONE if out.result == MissionResult.SUCCEEDED
                            else MissionState.SEGMENT_ABORTED)
    elif out.phase == Phase.STOPPING:
        msg.segment_type = MissionState.SEGMENT_STOPPING
    else:
        msg.segment_type = _SEGMENT[out.segment_type]
    return msg


def mission_feedback(out, segment_count: int, energy: float) -> FollowMission.Feedback:
    """Return follow_mission's feedback of a runner output and the energy so far [J]."""
    return FollowMission.Feedback(
        segment_index=out.segment_index, segment_count=segment_count, segment_label=out.label,
        segment_progress=float(out.progress), elapsed=float(out.elapsed),
        distance=float(out.distance), energy=float(energy))


def switch_goal(target: Mode) -> SwitchMode.Goal:
    """Return the switch_mode goal of a switch request's target mode."""
    return SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_PIVOT if target == Mode.PIVOT
                           else SwitchMode.Goal.MODE_DRIVE)
