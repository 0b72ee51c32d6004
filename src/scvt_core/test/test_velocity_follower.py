"""
VelocityFollower (cmd_vel) tests (pure Python, fake clock, a simple drive).

The mixing rule and its hysteresis, the ramps and their limits, the command timeout, NaN
refusal, the mode change through the pivot sequencer and the wheel-rotation feedback.
"""
import math

import pytest

from runner_rig import PARAMS, ScriptedSequencer
from scvt_core import vehicle
from scvt_core.planning import (follower_config, FOLLOWER_PARAMETERS, FollowerConfig,
                                FollowerState, Mode, traction_acceleration_limit,
                                variator_reference, VelocityFollower)
from scvt_core.planning.velocity import ramp_step
from scvt_core.sequencer import SeqState

VP = PARAMS.vehicle
G, R = VP.wheel_gear_ratio, VP.wheel_radius
OMEGA = 731.0
DT = 0.01


class Rig:
    """
    A follower on a fake clock with a motor feed, a drive and a scripted sequencer.

    The drive realises ``slip`` of the wheel speed sent with a first-order lag ``tau``
    in the mode the sequencer has engaged (the left wheel turns back in pivot mode), and
    feeds the wheel positions and output-shaft speeds back; a switch request reaches the
    sequencer (the result goes back when ``confirm``).
    """

    def __init__(self, slip=1.0, tau=0.05, seq=SeqState.DRIVE, confirm=True, **config):
        self.f = VelocityFollower(PARAMS, FollowerConfig(**config))
        self.now = 0.0
        self.slip, self.tau, self.confirm = slip, tau, confirm
        self.seq = ScriptedSequencer(stop=0.05, swing=1.0, state=seq) if seq is not None else None
        self.w = 0.0                   # right wheel speed [rad/s]
        self.drive = self.turn = 0.0   # (l + r)/2 and (r - l)/2 [rad]
        self.outs, self.requests, self.speeds = [], [], []
        self.motor = True
        self._pivot = False
        self.f.observe_motor_speed(self.now, OMEGA)
        if self.seq is not None:
            self.f.observe_sequencer(self.now, self.seq.state, self.seq.detail)

    @property
    def pivot(self):
        """Return whether the switch is in pivot position (while it swings: its last end one)."""
        if self.seq is not None and self.seq.state in (SeqState.DRIVE, SeqState.PIVOT):
            self._pivot = self.seq.state == SeqState.PIVOT
        return self._pivot

    def tick(self, seconds, cmd=None):
        """
        Step for ``seconds``, sending ``cmd`` = (v, w) before each step.

        ``cmd`` None sends no command. Return the last output.
        """
        o = None
        for _ in range(max(1, round(seconds / DT))):
            self.now += DT
            if self.motor:
                self.f.observe_motor_speed(self.now, OMEGA)
            if cmd is not None:
                assert self.f.command(self.now, *cmd) is None
            o = self.f.step(self.now)
            self.outs.append(o)
            if o.switch_request is not None:
                self.requests.append(o.switch_request)
                if self.seq is not None:
                    self.seq.request(self.now, o.switch_request)
            if self.seq is not None:
                was = self.seq.state
                self.seq.step(self.now)
                self.f.observe_sequencer(self.now, self.seq.state, self.seq.detail)
                if self.confirm and was != self.seq.state and self.seq.state in (
                        SeqState.DRIVE, SeqState.PIVOT) and self.requests:
                    self.f.switch_result(self.requests[-1].segment_index, True, 'ok')
            self.w += DT / self.tau * (self.slip * o.wheel_speed - self.w)
            self.speeds.append(self.w)
            if self.pivot:
                self.turn += self.w * DT
            else:
                self.drive += self.w * DT
            left, right = self.drive - self.turn, self.drive + self.turn
            self.f.observe_wheel_positions(self.now, left, right)
            wl = -self.w if self.pivot else self.w
            self.f.observe_wheels(self.now, G * wl, G * self.w)
        return o

    def distance(self):
        return self.drive * R

    def heading(self):
        return vehicle.pivot_heading_change(self.turn, VP)


# -- configuration, refusals -------------------------------------------------------------

@pytest.mark.parametrize('field,value', [('max_speed', 0.0), ('max_speed', math.nan),
                                         ('max_acceleration', -1.0), ('max_jerk', math.inf),
                                         ('command_timeout', 0.0), ('deadband', 1.0),
                                         ('traction_fraction', 1.5), ('mode_hold', -0.1),
                                         ('max_correction', 2.0), ('switch_timeout', True)])
def test_config_refuses_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        FollowerConfig(**{field: value})


def test_config_from_node_parameters():
    values = {f'cmd_vel.{k}': getattr(FollowerConfig, k) for k in FOLLOWER_PARAMETERS}
    values.update(max_speed=9.0, switch_speed=0.7, switch_settle=0.1, resend_after=2.0,
                  motor_timeout=0.3, motor_speed_filter_time=0.0, feed_grace=1.0)
    values['cmd_vel.max_speed'] = 0.8
    c = follower_config(values)
    assert c.max_speed == 0.8 and c.switch_speed == 0.7 and c.resend_after == 2.0


@pytest.mark.parametrize('cmd', [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 0.3),
                                 (True, 0.0), ('0.5', 0.0)])
def test_nan_and_inf_commands_are_refused_and_never_followed(cmd):
    rig = Rig()
    rig.tick(0.5)
    reason = rig.f.command(rig.now, *cmd)
    assert reason is not None and 'refused' in reason
    o = rig.tick(1.0)
    assert all(not x.track and x.theta_d == 0.0 and x.wheel_speed == 0.0 for x in rig.outs)
    assert o.state == FollowerState.IDLE and rig.f.stopped and not rig.requests


def test_a_nan_in_the_components_mosts_cannot_follow_refuses_the_twist():
    rig = Rig()
    reason = rig.f.command(rig.now, 0.5, 0.0, extra=(0.0, math.nan, 0.0, 0.0))
    assert 'finite' in reason
    assert not rig.tick(0.5).track
    assert rig.f.command(rig.now, 0.5, 0.0, extra=(0.1, 0.0, 0.0, 0.0)) is None


def test_a_refused_command_leaves_the_last_good_one_to_time_out():
    rig = Rig()
    rig.tick(1.0, (0.5, 0.0))
    assert rig.f.command(rig.now, math.nan, 0.0) is not None
    o = rig.tick(0.3)                            # the good one, still fresh
    assert o.state == FollowerState.FOLLOWING and o.linear == pytest.approx(0.5)
    rig.tick(3.0)
    assert rig.f.stopped and rig.outs[-1].state == FollowerState.IDLE


def test_step_refuses_a_non_finite_time():
    with pytest.raises(ValueError):
        VelocityFollower(PARAMS).step(math.nan)


# -- driving: limits, reference, timeout -----------------------------------------------------

def test_linear_x_drives_straight_at_the_clipped_speed_through_the_variator():
    rig = Rig()
    o = rig.tick(3.0, (2.5, 0.0))                # above max_speed 1 m/s
    assert o.state == FollowerState.FOLLOWING and o.mode == Mode.DRIVE and o.track
    assert o.linear == pytest.approx(1.0) and o.yaw_rate == 0.0
    # the ramped speed is the one theta_d gives at the measured motor speed
    th, _, _ = variator_reference(1.0 / R, 0.0, OMEGA, 0.0, PARAMS)
    assert o.theta_d == pytest.approx(th, rel=0.02)
    assert math.tan(o.theta_d) == pytest.approx(G * o.wheel_speed / OMEGA, rel=1e-3)
    assert rig.distance() > 2.0 and abs(rig.heading()) < 1e-12
    assert not rig.requests                      # no switch for a drive in DRIVE


def test_reverse_is_a_negative_variator_angle():
    o = Rig().tick(2.0, (-0.4, 0.0))
    assert o.linear == pytest.approx(-0.4) and o.theta_d < 0


def test_ramps_keep_the_acceleration_and_jerk_limits():
    rig = Rig()
    rig.tick(2.0, (1.0, 0.0))
    rig.tick(2.0, (-1.0, 0.0))
    rig.tick(2.0, (0.0, 0.0))
    v = [o.linear for o in rig.outs]
    acc = [(b - a) / DT for a, b in zip(v, v[1:])]
    jerk = [(b - a) / DT for a, b in zip(acc, acc[1:])]
    assert max(map(abs, acc)) <= 1.0 + 1e-9
    assert max(map(abs, acc)) > 0.99             # the limit is used
    assert max(map(abs, jerk)) <= 5.0 + 1e-6
    assert v[-1] == 0.0


def test_the_traction_limit_caps_the_acceleration():
    f = VelocityFollower(PARAMS, FollowerConfig(max_acceleration=10.0, traction_fraction=0.5))
    for mode in Mode:
        assert f.acceleration_limit(mode) == pytest.approx(
            traction_acceleration_limit(PARAMS, 0.5, mode))
    assert f.acceleration_limit(Mode.DRIVE) < 10.0
    assert VelocityFollower(PARAMS).acceleration_limit(Mode.DRIVE) == 1.0


def test_the_ramps_up_and_down_cancel():
    """A stream of v for T, then zero: the wheels make v T (the ramps are mirror images)."""
    rig = Rig(position_gain=0.0, tau=DT)
    rig.tick(4.0, (0.5, 0.0))
    rig.tick(2.0, (0.0, 0.0))
    assert rig.distance() == pytest.approx(2.0, abs=0.01)


def test_no_command_for_the_timeout_ramps_to_a_stop_at_neutral():
    rig = Rig()
    rig.tick(2.0, (0.5, 0.0))
    t_last = rig.now
    rig.tick(3.0)
    still = [o for o, t in zip(rig.outs[200:], range(300)) if (t + 1) * DT <= 0.5 - 1e-9]
    assert all(o.state == FollowerState.FOLLOWING and o.linear == pytest.approx(0.5)
               for o in still)
    stop = next(i for i, o in enumerate(rig.outs) if o.state == FollowerState.STOPPING)
    assert (stop + 1) * DT - t_last == pytest.approx(0.5 + DT, abs=1.5 * DT)
    assert 'command_timeout' in rig.outs[stop].reason
    o = rig.outs[-1]
    assert o.state == FollowerState.IDLE and not o.track and o.theta_d == 0.0
    assert rig.f.stopped
    # ramp 0.5 m/s of the stream, 0.5 s at 0.5 m/s after it, the ramp down
    assert rig.distance() == pytest.approx(0.5 * 2.5, abs=0.02)


def test_a_starved_caller_stops_in_the_same_time():
    """
    Stepped at 4 Hz instead of 100 Hz, the stop after the timeout takes the same time.

    The same time on the clock: coarser, not slower.
    """
    rig = Rig(tau=DT, position_gain=0.0)
    rig.tick(2.0, (0.5, 0.0))
    f, t = rig.f, rig.now
    for k in range(1, 9):
        f.observe_motor_speed(t + 0.25 * k, OMEGA)
        o = f.step(t + 0.25 * k)
        assert abs(o.linear) <= 0.5 + 1e-9
    assert o.wheel_speed == 0.0 and o.state == FollowerState.IDLE   # 0.5 s + 0.7 s ramp


def test_after_clear_the_follower_starts_from_rest():
    rig = Rig()
    rig.tick(1.0, (0.8, 0.0))
    rig.f.clear()                                # a mission takes the wheels
    rig.now += 20.0                              # ... for 20 s
    o = rig.tick(DT, (0.8, 0.0))
    assert o.linear == 0.0 and rig.tick(DT, (0.8, 0.0)).linear < 0.01


def test_a_timed_out_command_makes_nothing_up():
    """
    The stop after a command timeout only slows the wheels down.

    A drive lags (80 % of the wheel speed sent) behind a stream that stops: the stop after
    the timeout only slows the wheels down; a zero command closes the lag.
    """
    quiet = Rig(slip=0.8, tau=0.05)
    quiet.tick(2.0, (0.5, 0.0))
    quiet.tick(3.0)
    zero = Rig(slip=0.8, tau=0.05)
    zero.tick(2.0, (0.5, 0.0))
    zero.tick(0.5, (0.5, 0.0))                   # as long as the other's timeout
    zero.tick(3.0, (0.0, 0.0))
    assert quiet.outs[-1].state == zero.outs[-1].state == FollowerState.IDLE
    stop = next(i for i, o in enumerate(quiet.outs) if o.state == FollowerState.STOPPING)
    assert all(o.residual == 0.0 for o in quiet.outs[stop:])
    assert zero.distance() == pytest.approx(0.5 * 2.5, abs=0.01)
    assert quiet.distance() < zero.distance() - 0.02


def test_a_zero_command_stops_and_counts_as_released():
    rig = Rig()
    rig.tick(1.0, (0.5, 0.0))
    assert not rig.f.stopped
    o = rig.tick(2.0, (0.005, -0.01))            # within the deadband
    assert o.state == FollowerState.IDLE and o.reason == 'zero command' and rig.f.stopped


def test_stale_motor_speed_stops_the_wheels():
    rig = Rig()
    rig.tick(1.5, (0.5, 0.0))
    rig.motor = False
    rig.tick(3.0, (0.5, 0.0))
    o = rig.outs[-1]
    assert o.state == FollowerState.HOLD and 'stale' in o.reason and not o.track
    rig.motor = True
    assert rig.tick(1.0, (0.5, 0.0)).state == FollowerState.FOLLOWING


def test_no_motor_speed_or_sequencer_state_holds_at_neutral():
    f = VelocityFollower(PARAMS)
    f.command(0.0, 0.5, 0.0)
    o = f.step(0.01)
    assert o.state == FollowerState.HOLD and 'motor speed' in o.reason and not o.track
    rig = Rig(seq=None)
    o = rig.tick(1.0, (0.5, 0.0))
    assert o.state == FollowerState.HOLD and 'unknown' in o.reason and not o.track
    assert not rig.f.stopped                     # a motion is asked for


# -- the mixing rule and the mode change ---------------------------------------------------

def test_a_mixed_command_follows_the_engaged_mode_and_drops_the_other_part():
    rig = Rig()
    o = rig.tick(3.0, (0.5, 0.3))                # nv 0.5 > nw 0.3: no arc, linear only
    assert o.state == FollowerState.FOLLOWING and o.mode == Mode.DRIVE
    assert o.linear == pytest.approx(0.5) and 'angular.z +0.30 dropped' in o.reason
    assert abs(rig.heading()) < 1e-12 and not rig.requests


def test_hysteresis_a_lead_below_the_margin_never_switches():
    rig = Rig()
    rig.tick(5.0, (0.5, 0.58))                   # nw - nv = 0.08 < margin 0.1
    assert not rig.requests and rig.outs[-1].mode == Mode.DRIVE
    assert rig.outs[-1].linear == pytest.approx(0.5)


def test_hysteresis_a_noisy_stick_does_not_toggle_the_switch():
    """The yaw part leads by more than the margin, but never for mode_hold on end."""
    rig = Rig()
    for k in range(40):
        rig.tick(0.2, (0.3, 0.6) if k % 2 else (0.6, 0.3))
    assert not rig.requests
    assert all(o.mode == Mode.DRIVE for o in rig.outs)


def test_angular_z_alone_asks_for_pivot_after_the_hold_and_turns_in_place():
    rig = Rig()
    w = 0.5
    rig.tick(0.29, (0.0, w))
    assert not rig.requests                      # mode_hold 0.3 s not yet over
    rig.tick(0.2, (0.0, w))
    assert [q.target for q in rig.requests] == [Mode.PIVOT]
    asked = next(o for o in rig.outs if o.switch_request)
    assert asked.state == FollowerState.SWITCHING and not asked.track
    o = rig.tick(0.8, (0.0, w))                  # the swing (1 s here)
    assert o.state == FollowerState.SWITCHING and not o.track and o.wheel_speed == 0.0
    o = rig.tick(2.0, (0.0, w))
    assert o.state == FollowerState.FOLLOWING and o.mode == Mode.PIVOT and o.track
    assert o.yaw_rate == pytest.approx(w) and o.linear == 0.0
    # the right wheel turns forward for a counter-clockwise yaw
    assert o.wheel_speed == pytest.approx(0.5 * VP.track_width * w / R, rel=0.01)
    assert o.theta_d > 0 and rig.heading() > 0 and rig.distance() == 0.0


def test_a_mode_change_ramps_the_wheels_to_rest_before_the_switch():
    rig = Rig()
    rig.tick(2.0, (0.8, 0.0))
    rig.tick(3.0, (0.0, 0.6))
    i = next(k for k, o in enumerate(rig.outs) if o.switch_request)
    before = rig.outs[200:i]
    assert before[0].linear > 0.5 and all(o.mode == Mode.DRIVE for o in before)
    assert any(o.state == FollowerState.STOPPING for o in before)
    assert before[-1].wheel_speed == 0.0 and not before[-1].track
    assert rig.outs[i].wheel_speed == 0.0
    assert abs(rig.speeds[i - 1]) * G < rig.f.config.switch_speed
    # then it turns; and a linear command asks for DRIVE again
    assert rig.outs[-1].mode == Mode.PIVOT and rig.outs[-1].yaw_rate > 0.5
    rig.tick(4.0, (0.4, 0.0))
    assert [q.target for q in rig.requests] == [Mode.PIVOT, Mode.DRIVE]
    assert rig.outs[-1].mode == Mode.DRIVE and rig.outs[-1].linear == pytest.approx(0.4)


def test_a_command_that_goes_before_the_switch_leaves_the_mode():
    rig = Rig()
    rig.tick(1.5, (0.5, 0.0))
    rig.tick(0.4, (0.0, 0.8))                   # PIVOT preferred, the wheels slow down
    assert not rig.requests
    rig.tick(3.0)                                # the stream stops
    assert not rig.requests and rig.outs[-1].state == FollowerState.IDLE
    assert rig.outs[-1].mode == Mode.DRIVE


def test_the_switch_is_confirmed_by_the_sequencer_state_alone():
    rig = Rig(confirm=False)                    # the switch_mode result is lost
    o = rig.tick(3.0, (0.0, 0.5))
    assert o.mode == Mode.PIVOT and o.state == FollowerState.FOLLOWING


def test_a_failed_switch_holds_until_the_command_is_released_then_retries():
    rig = Rig(confirm=False)
    rig.seq.end, rig.seq.end_detail = SeqState.FAULT, 'switch timeout'
    rig.tick(3.0, (0.0, 0.5))
    o = rig.outs[-1]
    assert o.state == FollowerState.HOLD and 'FAULT: switch timeout' in o.reason
    assert not o.track and len(rig.requests) == 1
    rig.tick(2.0, (0.0, 0.5))                    # held: no second request
    assert len(rig.requests) == 1
    rig.seq.end = None
    rig.tick(0.6)                                # released (the command times out)
    rig.tick(3.0, (0.0, 0.5))                    # a retry out of FAULT
    assert [q.target for q in rig.requests] == [Mode.PIVOT, Mode.PIVOT]
    assert rig.outs[-1].mode == Mode.PIVOT and rig.outs[-1].state == FollowerState.FOLLOWING


def test_a_switch_result_for_another_request_is_ignored():
    rig = Rig(confirm=False)
    rig.tick(0.5, (0.0, 0.5))
    n = rig.requests[-1].segment_index
    assert 'ignored' in rig.f.switch_result(n + 7, False, 'old')
    assert rig.f.switch_result(n, False, 'refused: wheels turning') is None
    o = rig.tick(0.1, (0.0, 0.5))
    assert o.state == FollowerState.HOLD and 'refused: wheels turning' in o.reason


def test_an_unanswered_switch_fails_after_the_switch_timeout():
    rig = Rig(switch_timeout=2.0)
    rig.seq.drop = 99                            # every request is lost
    rig.tick(0.5, (0.0, 0.5))
    rig.tick(1.0, (0.0, 0.5))
    assert rig.outs[-1].state == FollowerState.SWITCHING and len(rig.requests) == 2
    o = rig.tick(1.0, (0.0, 0.5))
    assert o.state == FollowerState.HOLD and 'switch_timeout' in o.reason


def test_a_switch_someone_else_asked_for_stops_the_wheels():
    rig = Rig()
    rig.tick(2.0, (0.5, 0.0))
    rig.f.observe_sequencer(rig.now, SeqState.STOPPING, 'waiting for the wheels')
    rig.seq = None
    o = rig.tick(2.5, (0.5, 0.0))
    assert o.state == FollowerState.HOLD and 'STOPPING' in o.reason and not o.track
    assert abs(rig.w) < 0.05


def test_after_a_switch_another_clients_switch_stops_the_turn():
    rig = Rig()
    o = rig.tick(3.0, (0.0, 0.5))
    assert o.mode == Mode.PIVOT and o.state == FollowerState.FOLLOWING
    rig.f.observe_sequencer(rig.now, SeqState.STOPPING, 'waiting for the wheels')
    rig.seq = None
    o = rig.tick(2.5, (0.0, 0.5))
    assert o.state == FollowerState.HOLD and 'STOPPING' in o.reason and not o.track


def test_reconfigure_only_at_rest():
    rig = Rig()
    rig.tick(1.0, (0.5, 0.0))
    with pytest.raises(RuntimeError):
        rig.f.reconfigure(PARAMS, FollowerConfig(max_speed=0.3))
    rig.tick(3.0)
    rig.f.reconfigure(PARAMS, FollowerConfig(max_speed=0.3))
    assert rig.tick(3.0, (1.0, 0.0)).linear == pytest.approx(0.3)


# -- the wheel-rotation feedback -------------------------------------------------------------

@pytest.mark.parametrize('slip', [0.9, 1.05])
def test_rotation_feedback_makes_the_wheels_follow_the_commanded_distance(slip):
    rig = Rig(slip=slip, tau=0.08)
    rig.tick(4.0, (0.5, 0.0))
    rig.tick(3.0, (0.0, 0.0))
    assert rig.distance() == pytest.approx(2.0, abs=0.01)
    assert rig.outs[-1].state == FollowerState.IDLE
    loose = Rig(slip=slip, tau=0.08, position_gain=0.0)
    loose.tick(4.0, (0.5, 0.0))
    loose.tick(3.0, (0.0, 0.0))
    assert abs(loose.distance() - 2.0) > 0.08


def test_rotation_feedback_turns_the_commanded_angle():
    rig = Rig(slip=0.9, tau=0.08)
    o = rig.tick(DT, (0.0, 0.5))
    while not (o.state == FollowerState.FOLLOWING and o.mode == Mode.PIVOT):
        assert rig.now < 3.0                     # hold, settle, swing
        o = rig.tick(DT, (0.0, 0.5))
    rig.tick(math.pi - DT, (0.0, 0.5))
    rig.tick(3.0, (0.0, 0.0))
    assert math.degrees(rig.heading()) == pytest.approx(90.0, abs=0.5)


def test_wheels_held_for_a_while_are_made_up():
    """
    The shift loop holds the variator (HOLD on a late state) for 0.3 s twice.

    The lag (about 2.5 rad of wheel) is made up, the distance is the one commanded.
    """
    rig = Rig(tau=0.05)
    rig.tick(0.2, (0.5, 0.0))
    for _ in range(2):
        rig.slip = 0.0
        rig.tick(0.3, (0.5, 0.0))
        rig.slip = 1.0
        rig.tick(0.5, (0.5, 0.0))
    assert max(o.residual for o in rig.outs) > 2.0
    rig.tick(4.0 - 1.8, (0.5, 0.0))
    rig.tick(3.0, (0.0, 0.0))
    assert rig.distance() == pytest.approx(2.0, abs=0.01)


def test_a_blocked_wheel_does_not_wind_the_lag_up():
    rig = Rig(slip=0.0, max_lag=1.0)             # the wheels do not turn
    o = rig.tick(4.0, (0.5, 0.0))
    assert o.residual == pytest.approx(1.0)      # max_lag
    lim = 0.25 * 1.0 / R                         # max_correction of the top wheel speed
    assert o.wheel_speed == pytest.approx(0.5 / R + min(3.0 * 1.0, lim))
    rig.slip = 1.0                               # free again, the stream stops
    rig.tick(3.0)
    # what the reference makes from here (0.5 s to the timeout, the 0.7 s ramp down:
    # 0.25 + 0.175 m) and the lag of max_lag (0.073 m), not the 2 m of the blocked time
    assert rig.outs[-1].state == FollowerState.IDLE
    assert rig.distance() == pytest.approx(0.25 + 0.175 + 1.0 * R, abs=0.02)


def test_without_wheel_measurements_there_is_no_correction():
    f = VelocityFollower(PARAMS)
    f.observe_motor_speed(0.0, OMEGA)
    f.observe_sequencer(0.0, SeqState.DRIVE)
    t = 0.0
    for _ in range(300):
        t += DT
        f.observe_motor_speed(t, OMEGA)
        f.command(t, 0.5, 0.0)
        o = f.step(t)
    assert o.residual == 0.0 and o.wheel_speed == pytest.approx(0.5 / R)


# -- the ramp ----------------------------------------------------------------------------------

@pytest.mark.parametrize('dt', [0.004, 0.01, 0.037])
@pytest.mark.parametrize('target', [6.85, -3.0, 0.4])
def test_ramp_step_lands_on_the_target_within_its_limits(dt, target):
    v = a = 0.0
    a_max, j_max = 13.7, 68.5
    vs = []
    for _ in range(int(3.0 / dt)):
        v, a, j = ramp_step(v, a, target, a_max, j_max, dt)
        vs.append(v)
        assert abs(a) <= a_max + 1e-9 and abs(j) <= j_max + 1e-6
        assert (target - v) * target >= -1e-12   # never past the target
    assert v == target and a == 0.0
    assert ramp_step(v, a, target, a_max, j_max, dt) == (target, 0.0, 0.0)
