"""
MissionRunner position feedback tests (pure Python, fake clock).

Position feedback, closing a run or turn before its switch and its bound, and the runaway
guard.
"""
import pytest

from runner_rig import fly_mission, G, lagging_drive, ok, PARAMS, planned_totals, RunnerRig
from scvt_core.planning import (Fault, MissionResult, MissionRunner, Phase, RunnerConfig,
                                SegmentType)


@pytest.fixture(scope='module')
def plan(rig_plan):
    """Return the rig mission's plan: the runner is tested on it (conftest.rig_plan)."""
    return rig_plan


def test_rotation_feedback_completes_the_run_before_the_switch(plan):
    run1 = plan.segments[0]
    planned = run1.wheel_angle
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=0.05)
    got = lagging_drive(rig)
    assert got is not None, 'switch never requested'
    angle, speed = got
    assert abs(angle - planned) < 0.05 + 1e-3          # run 1 completed within tolerance
    assert speed * PARAMS.vehicle.wheel_gear_ratio < 0.5   # and the wheels stand still
    # the plan clock waited for it: the request came after the planned switch settle time
    assert rig.r.plan_time(rig.now) >= run1.t_end


def test_without_feedback_the_lagging_drive_falls_short(plan):
    run1 = plan.segments[0]
    rig = RunnerRig(plan, position_gain=0.0)
    got = lagging_drive(rig)
    assert got is not None
    assert got[0] < 0.95 * run1.wheel_angle           # 10 % slip: ~10 % short


def test_rotation_feedback_counts_from_the_mission_start(plan):
    """
    What the first turn leaves over the second turn takes back.

    Here the wheels creep 0.1 rad after the first turn's switch request; the second turn
    takes that back, so the heading errors do not add up.
    """
    tol = 0.05
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=tol)
    turns = [s.index for s in plan.segments if s.type == SegmentType.PIVOT]
    runs = [s.index for s in plan.segments if s.type.is_motion]
    (drive, pivot), closed, o = fly_mission(
        rig, nudge=lambda o: 0.1 if o.segment_index == turns[0] + 1 else 0.0)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert o.message == 'mission complete'
    want_drive, want_pivot = planned_totals(plan)
    assert abs(pivot - want_pivot) < tol + 1e-3          # not 0.1 + the residuals
    # the last run is not held for its residual (the mission keeps the plan's time)
    assert abs(drive - want_drive) < 0.02 * plan.segments[runs[-1]].wheel_angle
    # each request reports its run or turn: (index, planned, made, residual), and the end
    # the last one
    assert [c.segment_index for c in closed] == runs[:-1]
    # (made = planned + what the run before it in the same coordinate left - residual,
    # give or take what the wheels coasted after that request)
    last = rig.r.closed_run
    before = next(c for c in reversed(closed)
                  if plan.segments[c.segment_index].type == SegmentType.STRAIGHT)
    assert last.segment_index == runs[-1]
    assert last.made == pytest.approx(last.planned + before.residual - last.residual,
                                      abs=tol)   # + coasting
    second = next(c for c in closed if c.segment_index == turns[1])
    assert second.made - second.planned < -0.1 + tol   # the second turn took the 0.1 back
    assert all(abs(c.residual) < tol for c in closed)


def test_rotation_feedback_from_output_speeds_alone(plan):
    """Without joint_states the same counting runs on the integrated output speeds."""
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=0.05)
    (drive, pivot), closed, o = fly_mission(rig, speeds_only=True)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    want_drive, want_pivot = planned_totals(plan)
    assert abs(pivot - want_pivot) < 0.05 + 1e-3
    assert abs(drive - want_drive) < 0.02 * plan.segments[-1].wheel_angle
    assert len(closed) == 4 and all(abs(c.residual) < 0.05 for c in closed)


def test_closing_integral_gets_through_a_dead_band(plan):
    """
    The closing integral closes the runs where the wheels do not follow small speeds.

    Reference wheel speeds below 0.15 rad/s do not move the wheels (as one count of the
    variator-angle sensor on the robot): the proportional correction alone stalls up to
    0.075 rad off the plan, beyond the 0.05 rad tolerance, so each switch is asked for only
    after its closing bound, with the residual left over; with the integral the runs close
    within tolerance.
    """
    kw = {'position_gain': 2.0, 'switch_speed': 0.5, 'position_tolerance': 0.05}
    _, closed, o = fly_mission(RunnerRig(plan, **kw), dead_band=0.15)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert len(closed) == 4 and max(abs(c.residual) for c in closed) > 0.05
    (drive, pivot), closed, o = fly_mission(RunnerRig(plan, closing_integral_gain=1.0, **kw),
                                            dead_band=0.15)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert len(closed) == 4 and all(abs(c.residual) < 0.05 for c in closed)
    assert abs(pivot - planned_totals(plan)[1]) < 0.05 + 1e-3


def test_a_late_confirmation_does_not_shorten_the_next_wait(plan):
    """
    A late first confirmation does not shorten the wait of the second switch.

    The first switch is confirmed 0.55 s after its planned period (the plan clock waits for
    it); at the second, the wheels still turn until 1 s after its period, so its request
    waits. That wait is its own: its closing bound (closing_settle 1.5 s here, no residual
    without the feedback) counts from the end of the second period, not from the end of the
    first.
    """
    rig = RunnerRig(plan, switch_speed=0.5, closing_settle=1.5)
    second = plan.segments[3]
    assert second.type == SegmentType.SWITCH_TO_DRIVE
    pending, requests = [], []

    def later(rig_, o):
        requests.append((o.segment_index, rig_.now))
        pending.append((o.segment_index, rig_.now + (2.5 if o.segment_index == 1 else 0.0)))

    o = None
    for _ in range(40000):
        o = rig.tick(1, 1e-3, on_switch=later)
        if o.finished:
            break
        for item in list(pending):
            if rig.now >= item[1]:
                rig.r.switch_result(item[0], True, 'ok')
                pending.remove(item)
        turning = o.segment_index == 3 and rig.now < second.t_end + 0.55 + 1.0
        rig.r.observe_wheels(rig.now, 5.0 if turning else 0.0, 5.0 if turning else 0.0)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    assert [i for i, _ in requests] == [1, 3, 5, 7]
    # requested once the wheels have stood for switch_settle (0.05 s)
    assert requests[1][1] == pytest.approx(second.t_end + 0.55 + 1.0 + 0.05, abs=0.01)


def test_turns_close_on_the_heading_tolerance(plan):
    """
    A turn closes on heading_tolerance, converted to wheel rotation.

    heading_tolerance is the heading a turn may be off before the switch after it is
    requested; as wheel rotation (b/2)/r of it: 0.008 rad -> 0.02 rad.
    """
    r = MissionRunner(plan, RunnerConfig(position_tolerance=0.05, heading_tolerance=0.008))
    assert r.turn_tolerance == pytest.approx(0.008 * 0.5 * PARAMS.vehicle.track_width
                                             / PARAMS.vehicle.wheel_radius)
    assert MissionRunner(plan, RunnerConfig(position_tolerance=0.05, heading_tolerance=None)
                         ).turn_tolerance == 0.05
    tight = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=0.05,
                      heading_tolerance=0.008, closing_integral_gain=1.0)
    (_, pivot), closed, o = fly_mission(tight, dead_band=0.15)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    turns = [c for c in closed if plan.segments[c.segment_index].type == SegmentType.PIVOT]
    assert len(turns) == 2 and all(abs(c.residual) < tight.r.turn_tolerance for c in turns)
    assert abs(pivot) < tight.r.turn_tolerance + 0.01    # + what coasted after the request


def test_one_slow_reading_of_turning_wheels_is_not_settled(plan):
    """
    A quantised output speed flickers 0.785 / 0.262 rad/s while the wheels still turn.

    The wheels turn at ~0.5 rad/s: the switch is requested only after switch_settle of
    readings below switch_speed without a break, not at the first low one.
    """
    rig = RunnerRig(plan, switch_speed=0.5, switch_settle=0.05)
    first = plan.segments[1]
    stop_at = first.t_start + 0.5
    requests = []
    k = 0
    while not requests and rig.now < first.t_end + 1.0:
        rig.tick(1, 1e-3, on_switch=lambda r, o: requests.append(r.now))
        k += 1
        turning = rig.now < stop_at
        w = (0.785 if k % 2 else 0.262) if turning else 0.0
        rig.r.observe_wheels(rig.now, w, w)
    assert requests, 'never requested'
    assert requests[0] == pytest.approx(stop_at + 0.05, abs=3e-3)


def test_a_runaway_stops_the_mission(plan):
    """
    Wheels that run away from the plan stop the mission past max_position_error.

    Wheels that turn at three times the reference (a stand-in for the variator at its stops)
    leave the plan further and further behind them: past max_position_error the mission
    stops as on a cancel (ramp to neutral, failed), it does not drive on.
    """
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, max_position_error=10.0)
    angle = 0.0
    o = None
    for _ in range(20000):
        o = rig.tick(1, 1e-3, on_switch=ok)
        if o.finished:
            break
        w = 3.0 * o.wheel_speed
        angle += w * 1e-3
        rig.r.observe_wheel_positions(angle, angle)
        rig.r.observe_wheels(rig.now, w * G, w * G)
    assert o.finished and o.result == MissionResult.FAILED and o.fault == Fault.RUNAWAY
    assert 'past the plan' in o.message and 'run 1' in o.message
    assert not o.track and o.theta_d == 0.0
    stopping = [x for x in rig.outs if x.phase == Phase.STOPPING]
    assert stopping, 'no stop ramp'
    assert angle < plan.segments[0].wheel_angle * 1.5      # stopped well before 3x the run


def test_without_feedback_no_runaway_guard(plan):
    """
    Without feedback the runaway guard has nothing to measure against.

    With position_gain 0 (pure feed-forward, no wheel measurement) the guard has nothing to
    measure against and the plan runs to its end.
    """
    rig = RunnerRig(plan, position_gain=0.0, max_position_error=1.0)
    o = rig.tick(30000, on_switch=ok)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message


def test_wheels_behind_the_plan_are_not_a_runaway(plan):
    """
    Wheels that make only 30 % of the reference fall far behind the plan.

    That is a starved plant on the wall clock: the guard does not stop that, the mission goes
    on.
    """
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, max_position_error=10.0)
    angle = 0.0
    worst = 0.0
    for _ in range(8000):
        o = rig.tick(1, 1e-3, on_switch=ok)
        assert not o.finished, o.message
        w = 0.3 * o.wheel_speed
        angle += w * 1e-3
        rig.r.observe_wheel_positions(angle, angle)
        rig.r.observe_wheels(rig.now, w * G, w * G)
        worst = max(worst, rig.r.position_error)
    assert worst > 10.0                               # far behind, still running


CLOSING = {'position_gain': 2.0, 'switch_speed': 0.5, 'position_tolerance': 0.05,
           'closing_integral_gain': 1.0, 'closing_factor': 3.0, 'closing_settle': 1.5}


def _stuck_short_of_run_1(plan, short, free_at=None):
    """
    Fly run 1 through a lagging drive whose wheels get stuck `short` rad before its end.

    The wheels stop `short` rad of wheel before the end of run 1 and stay there (until
    `free_at` [s], if given).
    """
    end = plan.segments[0].wheel_angle - short
    rig = RunnerRig(plan, **CLOSING)
    _, closed, o = fly_mission(rig, n=30000, stuck=lambda r, d: d >= end and (
        free_at is None or r.now < free_at))
    return rig, o, closed


@pytest.mark.parametrize('short', [1.0, 20.0])
def test_a_run_that_cannot_close_switches_after_its_bound(plan, short):
    """
    A run that cannot close asks for its switch after its bound: late, not failed.

    The wheels do not move `short` rad before the end of run 1: once the plan clock has
    waited at the end of the switch period for 3 |e| / (0.25 peak) + 1.5 s (1.9 s for 1 rad,
    9.1 s for 20 rad: not a fixed time) the switch is asked for with the residual left over
    (the wheels are at rest): late, not failed.
    """
    rig, o, closed = _stuck_short_of_run_1(plan, short)
    lim = 0.25 * plan.segments[0].peak_wheel_speed
    bound = 3.0 * short / lim + 1.5
    assert bound == pytest.approx({1.0: 1.88, 20.0: 9.12}[short], abs=0.02)
    asked = next(x for x in rig.outs if x.switch_request)
    assert asked.elapsed == pytest.approx(plan.segments[1].t_end + bound, abs=0.1)
    assert closed[0].segment_index == 0
    assert closed[0].residual == pytest.approx(short, abs=0.05)
    assert o.fault != Fault.STALLED


def test_wheels_that_do_not_come_to_rest_fail_stalled(plan):
    """
    Wheels that do not come to rest in a switch period fail STALLED.

    Wheels that keep turning faster than switch_speed in the switch period after a run (a
    variator that cannot reach neutral) fail STALLED after twice the closing bound, and the
    message says so.
    """
    rig = RunnerRig(plan, **CLOSING)
    _, _, o = fly_mission(rig, n=30000, creep=2.0)
    assert o.finished and o.result == MissionResult.FAILED and o.fault == Fault.STALLED
    assert 'do not come to rest' in o.message, o.message
    assert not rig.requests()
    assert not o.track and o.theta_d == 0.0


def test_a_large_residual_closes_within_its_scaled_bound(plan):
    """
    A large residual closes within its scaled bound, and the mission goes on, late.

    Wheels that make half the reference leave run 1 about 20 rad short when the plan clock
    starts waiting at the end of the switch period after it; the correction, limited to 0.25
    of the run's peak speed (and halved by the wheels), needs more than 3 s to close that:
    within the bound that scales with it (about 10 s), so the mission goes on, late.
    """
    rig = RunnerRig(plan, **CLOSING)
    _, closed, o = fly_mission(rig, slip=0.5, n=80000)
    assert o.finished and o.result == MissionResult.SUCCEEDED, o.message
    wait = plan.segments[1].t_end
    asked = next(x for x in rig.outs if x.switch_request)
    assert asked.elapsed - wait > 3.0
    assert asked.plan_time == pytest.approx(wait, abs=1e-3)     # the clock waited for it
    assert closed[0].segment_index == 0 and abs(closed[0].residual) < 0.05
    assert o.elapsed > 22.0 + 3.0
