"""
MissionRunner tests (pure Python, fake clock).

The plan clock, the switch handshake, the motor feed, cancel and the API's refusals.
Position feedback and closing: test_runner_closing.py.
"""
import math

import numpy as np
import pytest

from runner_rig import ok, PARAMS, RunnerRig, ScriptedSequencer
from scvt_core.planning import (Fault, MissionResult, MissionRunner, Mode, Phase, RunnerConfig,
                                SegmentType, SwitchRequest, variator_reference)
from scvt_core.sequencer import SeqState


@pytest.fixture(scope='module')
def plan(rig_plan):
    """Return the rig mission's plan: the runner is tested on it (conftest.rig_plan)."""
    return rig_plan


def test_runner_follows_the_plan_and_ends_at_neutral(plan):
    rig = RunnerRig(plan)
    o = rig.tick(30000, on_switch=ok)
    assert o.finished and o.result == MissionResult.SUCCEEDED and o.phase == Phase.FINISHED
    assert o.fault is None and o.message == 'mission complete'
    assert not o.track and o.theta_d == 0.0
    assert o.elapsed == pytest.approx(22.0, abs=2e-3)
    assert o.distance == pytest.approx(20.0, rel=0.01)
    reqs = rig.requests()
    assert [q.target for q in reqs] == [Mode.PIVOT, Mode.DRIVE, Mode.PIVOT, Mode.DRIVE]
    assert [q.segment_index for q in reqs] == [1, 3, 5, 7] and all(q.attempt == 1 for q in reqs)
    # the reference tracks what the plan's offline prediction gives at the same speed
    mid = next(x for x in rig.outs if abs(x.plan_time - 2.0) < 5e-4)
    s = plan.sample(mid.plan_time, prediction=False)
    th, _, _ = variator_reference(s.wheel_speed, 0.0, 731.0, 0.0, PARAMS)
    assert mid.theta_d == pytest.approx(th, rel=1e-6)
    assert mid.phase == Phase.RUNNING and mid.segment_type == SegmentType.STRAIGHT


def test_runner_replans_on_measured_motor_speed(plan):
    a, b = RunnerRig(plan, omega=731.0), RunnerRig(plan, omega=650.0)
    oa, ob = a.tick(2000), b.tick(2000)
    assert oa.wheel_speed == pytest.approx(ob.wheel_speed)
    # a slower motor needs a larger variator angle for the same wheel speed
    assert ob.theta_d > oa.theta_d > 0
    G = PARAMS.vehicle.wheel_gear_ratio
    assert math.tan(ob.theta_d) == pytest.approx(G * ob.wheel_speed / 650.0, rel=1e-3)


def test_runner_holds_plan_clock_until_switch_confirmed(plan):
    rig = RunnerRig(plan)
    pending = []
    o = rig.tick(8000, on_switch=lambda r, o: pending.append(o.segment_index))
    assert pending == [1]                       # asked once, not confirmed
    asked = next(x for x in rig.outs if x.switch_request)
    assert asked.plan_time == pytest.approx(4.1 + 0.05, abs=2e-3)  # after the settle time
    assert o.phase == Phase.SWITCHING and o.plan_time == pytest.approx(6.1, abs=1e-3)
    assert o.wheel_speed == 0.0 and o.theta_d == 0.0 and not o.track
    rig.r.switch_result(1, True)
    o = rig.tick(100)
    assert o.phase == Phase.RUNNING and o.segment_type == SegmentType.PIVOT
    assert o.elapsed - o.plan_time == pytest.approx(8.0 - 6.1, abs=2e-3)


def test_a_late_confirmation_makes_the_mission_late_not_failed(plan):
    """
    The first switch is confirmed 20 s after its planned period.

    The plan clock waits at the period's end all that time, then the mission goes on and
    succeeds, 20 s late.
    """
    rig = RunnerRig(plan)
    o = rig.tick(6100 + 20000, on_switch=lambda r, o: ok(r, o) if o.segment_index != 1 else None)
    assert not o.finished and o.phase == Phase.SWITCHING and o.result is None
    assert o.plan_time == pytest.approx(6.1, abs=1e-3) and o.elapsed == pytest.approx(26.1)
    assert len(rig.requests()) == 1             # no sequencer seen: nothing to resend
    rig.r.switch_result(1, True, 'switched to PIVOT')
    o = rig.tick(30000, on_switch=ok)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert o.elapsed == pytest.approx(22.0 + 20.0, abs=3e-3)


def test_runner_fails_on_a_failed_switch_result(plan):
    rig = RunnerRig(plan)
    o = rig.tick(30000, on_switch=lambda r, o: r.r.switch_result(o.segment_index, False,
                                                                 'FAULT: timed out'))
    assert o.finished and o.result == MissionResult.FAILED and o.phase == Phase.FINISHED
    assert o.fault == Fault.SWITCH_FAULT and o.segment_index == 1
    assert 'timed out' in o.message and o.theta_d == 0.0 and not o.track


def test_a_lost_switch_result_is_confirmed_by_the_sequencer_state(plan):
    """
    No switch_mode result ever arrives, yet the sequencer's state confirms each switch.

    The sequencer's state (STOPPING, SWITCHING, then the target) confirms each switch, and
    the mission completes.
    """
    rig = RunnerRig(plan)
    rig.sequencer = ScriptedSequencer(swing=1.5)
    o = rig.tick(30000)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert [q.attempt for q in rig.requests()] == [1, 1, 1, 1]
    # each switch ended when the sequencer showed its target, not at a timeout
    seen = [x for x in rig.outs if x.segment_type == SegmentType.PIVOT]
    assert seen[0].elapsed == pytest.approx(6.1, abs=2e-3)      # 4.15 + 0.05 + 1.5 < 6.1
    assert o.elapsed == pytest.approx(22.0, abs=3e-3)


def test_a_lost_goal_is_asked_again_after_resend_after(plan):
    """
    The first goal never reaches the sequencer, so the step asks again.

    The sequencer stays in DRIVE, and resend_after (0.7 s) later the step asks again; that
    one is taken and the mission goes on.
    """
    rig = RunnerRig(plan, resend_after=0.7)
    rig.sequencer = ScriptedSequencer(drop=1, swing=1.5)
    o = rig.tick(30000)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    first, second = (x for x in rig.outs if x.switch_request and x.segment_index == 1)
    assert second.switch_request == SwitchRequest(Mode.PIVOT, 1, attempt=2)
    assert second.elapsed - first.elapsed == pytest.approx(0.7, abs=2e-3)
    assert [q.attempt for q in rig.requests()] == [1, 2, 1, 1, 1]
    # the second request at 4.85 s, PIVOT 1.55 s later: the plan clock waits 0.3 s
    assert o.elapsed == pytest.approx(22.0 + 4.85 + 1.55 - 6.1, abs=3e-3)


def test_a_request_the_sequencer_works_on_is_not_asked_again(plan):
    """A slow swing (4 s, STOPPING then SWITCHING_TO_PIVOT) is not a lost goal."""
    rig = RunnerRig(plan, resend_after=0.5)
    rig.sequencer = ScriptedSequencer(swing=4.0)
    o = rig.tick(40000)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert [q.attempt for q in rig.requests()] == [1, 1, 1, 1]


def test_sequencer_fault_fails_the_mission_with_its_detail(plan):
    rig = RunnerRig(plan)
    rig.sequencer = ScriptedSequencer(end=SeqState.FAULT, swing=2.0,
                                      end_detail='switch timed out: no end stop within 4.0 s')
    o = rig.tick(30000)
    assert o.finished and o.result == MissionResult.FAILED and o.fault == Fault.SWITCH_FAULT
    assert 'no end stop within 4.0 s' in o.message and 'pivot ccw' in o.message
    assert o.elapsed == pytest.approx(4.15 + 0.05 + 2.0, abs=3e-3)     # at once
    assert not o.track and o.theta_d == 0.0 and o.wheel_speed == 0.0


def test_a_fault_left_from_before_the_request_is_a_retry_not_a_failure(plan):
    """
    A FAULT shown from an earlier switch does not fail the next request.

    The sequencer still shows FAULT (of an earlier switch) when the first request goes out,
    and for the 0.2 s the request takes to reach it; then the request takes it out of FAULT,
    and the switch succeeds.
    """
    rig = RunnerRig(plan)
    rig.sequencer = ScriptedSequencer(state=SeqState.FAULT, delay=0.2)
    rig.r.observe_sequencer(rig.now, SeqState.FAULT, 'switch timed out')
    o = rig.tick(30000)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message


def test_runner_cancel_ramps_smoothly_to_neutral(plan):
    rig = RunnerRig(plan, stop_accel=2.0)
    o = rig.tick(2000)                          # mid run 1, fast
    v0 = o.wheel_speed
    assert v0 > 10
    rig.r.cancel(rig.now)
    stop = []
    while not o.finished:
        o = rig.tick()
        stop.append(o)
    assert o.phase == Phase.FINISHED and o.result == MissionResult.CANCELED
    assert o.fault == Fault.CANCELED and o.message
    assert not o.track and o.theta_d == 0.0
    ramp = [x for x in stop if x.phase == Phase.STOPPING]
    speeds = np.array([x.wheel_speed for x in ramp])
    assert np.all(np.diff(speeds) <= 1e-12)     # monotonic down, no jump
    assert abs(speeds[0] - v0) < 0.05 and speeds[-1] < 0.05
    thetas = np.array([x.theta_d for x in ramp])
    assert np.max(np.abs(np.diff(thetas))) < 1e-3
    duration = ramp[-1].elapsed - ramp[0].elapsed
    assert duration == pytest.approx(math.pi * v0 * PARAMS.vehicle.wheel_radius / (2 * 2.0),
                                     abs=5e-3)
    # the stop names its fault from its start, in the segment it began in
    assert all(x.fault == Fault.CANCELED and x.track and x.segment_index == 0 for x in ramp)
    assert o.distance == pytest.approx(ramp[-1].distance, abs=1e-3)


def test_shutdown_is_a_failure_that_names_it(plan):
    rig = RunnerRig(plan)
    rig.tick(1000)
    rig.r.cancel(rig.now, Fault.SHUTDOWN, 'node shutting down')
    rig.r.cancel(rig.now, Fault.CANCELED)      # the first stop stands
    o = rig.tick(5000)
    assert o.finished and o.result == MissionResult.FAILED and o.fault == Fault.SHUTDOWN
    assert o.message == 'node shutting down'


def test_runner_stale_motor_speed_stops(plan):
    rig = RunnerRig(plan, motor_timeout=0.1, feed_grace=0.5)
    rig.tick(1500)
    last = rig.now
    rig.feed = False
    o = rig.tick(20000)
    assert o.finished and o.result == MissionResult.FAILED and o.fault == Fault.FEED_STALE
    assert 'stale' in o.message
    assert not o.track and o.theta_d == 0.0
    assert all(math.isfinite(x.theta_d) for x in rig.outs)
    # stopped when the feed had not come back within motor_timeout + feed_grace
    first = next(x for x in rig.outs if x.fault == Fault.FEED_STALE)
    assert first.elapsed == pytest.approx(last + 0.1 + 0.5, abs=2e-3)


def test_a_stale_feed_back_within_the_grace_goes_on(plan):
    """
    The motor speed pauses for 0.55 s (motor_timeout 0.1 + 0.45 < feed_grace 0.5).

    The runner predicts it forward meanwhile and the mission completes.
    """
    rig = RunnerRig(plan, motor_timeout=0.1, feed_grace=0.5)
    rig.tick(1500)
    rig.feed = False
    gap = rig.tick(550)
    assert not gap.finished and gap.fault is None and gap.phase == Phase.RUNNING
    predicted = [x.motor_speed for x in rig.outs[1600:2050]]
    assert all(math.isfinite(w) for w in predicted) and predicted[-1] != 731.0
    rig.feed = True
    o = rig.tick(30000, on_switch=ok)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert all(x.fault is None for x in rig.outs)


def test_runner_rejects_bad_input(plan):
    r = MissionRunner(plan)
    assert r.observe_motor_speed(0.0, math.nan) is not None
    assert r.observe_motor_speed(0.0, -5.0) is not None
    with pytest.raises(RuntimeError):
        r.start(0.0)
    with pytest.raises(RuntimeError, match='start'):
        r.step(0.0)
    assert r.observe_motor_speed(0.0, 700.0) is None
    r.start(0.0)
    with pytest.raises(RuntimeError, match='already'):
        r.start(0.0)
    assert r.observe_wheels(0.0, math.inf, 0.0) is not None
    assert r.observe_wheel_positions(math.nan, 0.0) is not None
    assert 'FAULT = 5' in r.observe_sequencer(0.0, 9)
    assert r.observe_sequencer(0.0, 0) is None              # the PivotState number
    with pytest.raises(ValueError, match='not a switch period'):
        r.switch_result(0, True)
    assert 'not requested' in r.switch_result(1, True)
    with pytest.raises(ValueError, match='Fault'):
        r.cancel(0.0, 'canceled')


@pytest.mark.parametrize('field, value', [
    ('motor_timeout', 0.0), ('feed_grace', -1.0), ('resend_after', math.nan),
    ('max_correction', 0.0), ('position_tolerance', math.inf), ('closing_factor', True),
    ('stop_accel', -1.0), ('heading_tolerance', 'small')])
def test_runner_config_refuses_bad_values(field, value):
    with pytest.raises(ValueError, match=f'RunnerConfig.{field}'):
        RunnerConfig(**{field: value})
    RunnerConfig(resend_after=math.inf, feed_grace=math.inf, stop_accel=None)
