"""Pivot sequencer state machine: every transition, timeout and refusal (fake clock)."""
import math

import pytest

from scvt_core.sequencer import (DIRECTION_OFF, DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT,
                                 PivotSequencer, SeqState, SequencerConfig, SWITCH_MODE_DRIVE,
                                 SWITCH_MODE_MOVING, SWITCH_MODE_PIVOT, SWITCH_MODE_UNKNOWN,
                                 SwitchFeedback)

DT = 0.01


class FakeSwitch:
    """
    Fake pivot-switch device.

    It swings in `swing_time` while driven, then the current rises to the stall current at
    the end stop (unless `jammed`: runs forever at low current, or `no_limit`: the current
    never reaches the limit).
    """

    def __init__(self, mode=SWITCH_MODE_DRIVE, swing_time=2.0, running=0.6, stall=3.0,
                 stall_reaches_limit=True, wrong_mode=False):
        self.mode, self.swing_time = mode, swing_time
        self.running, self.stall = running, stall
        self.stall_reaches_limit, self.wrong_mode = stall_reaches_limit, wrong_mode
        self.progress = 0.0 if mode == SWITCH_MODE_DRIVE else 1.0
        self.direction = 0
        self.current = 0.0

    def step(self, direction, dt):
        self.direction = direction
        if direction == 0:
            self.current = 0.0
            return
        self.progress += direction * dt / self.swing_time
        if 0.0 < self.progress < 1.0:
            self.mode, self.current = SWITCH_MODE_MOVING, self.running
        else:
            self.progress = min(1.0, max(0.0, self.progress))
            self.current = self.stall if self.stall_reaches_limit else self.running
            end_mode = SWITCH_MODE_PIVOT if self.progress >= 1.0 else SWITCH_MODE_DRIVE
            if self.wrong_mode:
                end_mode = SWITCH_MODE_UNKNOWN
            self.mode = end_mode

    def feedback(self, now, limit=1.5):
        on = self.direction != 0
        return SwitchFeedback(now, self.mode, on, self.direction, self.current,
                              on and self.current >= limit)


class Rig:

    def __init__(self, seq=None, switch=None, wheel=0.0):
        self.seq = seq or PivotSequencer(SequencerConfig())
        self.sw = switch or FakeSwitch()
        self.now = 0.0
        self.wheel = wheel
        self.feed_wheels = True
        self.feed_switch = True
        self.outputs = []
        self.events = []
        self.tick()

    def tick(self, n=1):
        out = None
        for _ in range(n):
            self.now += DT
            if self.feed_wheels:
                self.seq.observe_wheels(self.now, self.wheel, -self.wheel)
            if self.feed_switch:
                self.seq.observe_switch(self.sw.feedback(self.now))
            out = self.seq.step(self.now)
            self.sw.step(out.direction, DT)
            self.outputs.append(out)
            if out.event:
                self.events.append(out.event)
        return out

    def run_until_event(self, limit=10.0):
        n0 = len(self.events)
        t_end = self.now + limit
        while self.now < t_end and len(self.events) == n0:
            self.tick()
        assert len(self.events) > n0, f'no event within {limit} s; state {self.seq.state.name}'
        return self.events[-1]


def test_switch_to_pivot_and_back():
    r = Rig()
    assert r.seq.state == SeqState.DRIVE
    d = r.seq.request('pivot', r.now)
    assert d.accepted
    assert r.seq.state == SeqState.STOPPING
    assert r.tick().direction == DIRECTION_OFF          # still settling
    r.tick(15)
    assert r.seq.state == SeqState.SWITCHING_TO_PIVOT
    assert r.outputs[-1].direction == DIRECTION_TO_PIVOT
    ev = r.run_until_event()
    assert ev.success and ev.target == 'pivot' and ev.mode == SWITCH_MODE_PIVOT
    assert r.seq.state == SeqState.PIVOT and r.seq.direction == DIRECTION_OFF
    assert 2.0 <= ev.duration <= 2.6
    # and back
    assert r.seq.request('drive', r.now).accepted
    r.tick(15)
    assert r.seq.state == SeqState.SWITCHING_TO_DRIVE
    assert r.outputs[-1].direction == DIRECTION_TO_DRIVE
    ev = r.run_until_event()
    assert ev.success and r.seq.state == SeqState.DRIVE and ev.mode == SWITCH_MODE_DRIVE
    # states visited, in order
    seen = []
    for o in r.outputs:
        if not seen or seen[-1] != o.state:
            seen.append(o.state)
    assert seen == [SeqState.DRIVE, SeqState.STOPPING, SeqState.SWITCHING_TO_PIVOT,
                    SeqState.PIVOT, SeqState.STOPPING, SeqState.SWITCHING_TO_DRIVE,
                    SeqState.DRIVE]
    # the motor ran only in the SWITCHING states
    for o in r.outputs:
        if o.direction != DIRECTION_OFF:
            assert o.state in (SeqState.SWITCHING_TO_PIVOT, SeqState.SWITCHING_TO_DRIVE)


def test_already_in_mode_succeeds_at_once():
    r = Rig()
    assert r.seq.request('drive', r.now).accepted
    ev = r.tick().event
    assert ev.success and 'already' in ev.message and r.seq.state == SeqState.DRIVE


def test_refused_while_wheels_turn():
    r = Rig(wheel=20.0)
    d = r.seq.request('pivot', r.now)
    assert not d.accepted and 'wheels turn at 20.00 rad/s' in d.reason
    assert r.seq.state == SeqState.DRIVE and r.tick().direction == DIRECTION_OFF


def test_refused_without_wheel_speed_or_switch_state():
    r = Rig()
    r.feed_wheels = False
    r.tick(60)
    d = r.seq.request('pivot', r.now)
    assert not d.accepted and 'scvt/state' in d.reason
    r2 = Rig()
    r2.feed_switch = False
    r2.tick(60)
    d = r2.seq.request('pivot', r2.now)
    assert not d.accepted and 'pivot_switch/state' in d.reason


def test_unknown_target_refused():
    r = Rig()
    assert not r.seq.request('sideways', r.now).accepted


def test_second_request_while_busy_rejected():
    r = Rig()
    assert r.seq.request('pivot', r.now).accepted
    d = r.seq.request('drive', r.now)
    assert not d.accepted and 'busy' in d.reason and 'not queued' in d.reason
    r.tick(20)
    assert r.seq.state == SeqState.SWITCHING_TO_PIVOT
    d = r.seq.request('pivot', r.now)
    assert not d.accepted and 'busy' in d.reason
    ev = r.run_until_event()
    assert ev.success and ev.target == 'pivot'     # the first one, unaffected


def test_wheels_do_not_stop_times_out_back_to_origin():
    r = Rig(wheel=2.0)          # below refuse, above stopped
    assert r.seq.request('pivot', r.now).accepted
    ev = r.run_until_event()
    assert not ev.success and 'did not stop' in ev.message
    assert r.seq.state == SeqState.DRIVE and r.seq.direction == DIRECTION_OFF
    assert 3.0 <= ev.duration <= 3.1


def test_wheels_speed_up_while_stopping():
    r = Rig(wheel=1.0)
    assert r.seq.request('pivot', r.now).accepted
    r.tick(5)
    r.wheel = 10.0
    ev = r.run_until_event()
    assert not ev.success and 'sped up' in ev.message and r.seq.state == SeqState.DRIVE


def test_switch_timeout_current_never_reaches_limit_faults_safe():
    r = Rig(switch=FakeSwitch(stall_reaches_limit=False))
    assert r.seq.request('pivot', r.now).accepted
    ev = r.run_until_event()
    assert not ev.success and 'timed out' in ev.message and 'peak current 0.60 A' in ev.message
    assert r.seq.state == SeqState.FAULT
    assert r.tick().direction == DIRECTION_OFF
    assert 4.0 <= ev.duration - SequencerConfig().stop_settle_time <= 4.2


def test_jammed_switch_times_out():
    sw = FakeSwitch(swing_time=1e9)      # never arrives
    r = Rig(switch=sw)
    assert r.seq.request('pivot', r.now).accepted
    ev = r.run_until_event()
    assert not ev.success and r.seq.state == SeqState.FAULT and 'timed out' in ev.message


def test_end_stop_but_wrong_mode_faults():
    r = Rig(switch=FakeSwitch(wrong_mode=True))
    assert r.seq.request('pivot', r.now).accepted
    ev = r.run_until_event()
    assert not ev.success and 'reports mode UNKNOWN' in ev.message
    assert r.seq.state == SeqState.FAULT and r.seq.direction == DIRECTION_OFF


@pytest.mark.parametrize('feed, says', [
    ('feed_switch', 'pivot_switch/state'), ('feed_wheels', 'stale')])
def test_a_stale_feed_during_swing_faults(feed, says):
    r = Rig()
    assert r.seq.request('pivot', r.now).accepted
    r.tick(30)
    assert r.seq.state == SeqState.SWITCHING_TO_PIVOT
    setattr(r, feed, False)
    ev = r.run_until_event()
    assert not ev.success and says in ev.message
    assert r.seq.state == SeqState.FAULT and r.seq.direction == DIRECTION_OFF


def test_wheels_turn_during_swing_faults():
    r = Rig()
    assert r.seq.request('pivot', r.now).accepted
    r.tick(30)
    r.wheel = 8.0
    ev = r.tick().event
    assert ev is not None and not ev.success and 'during the switch' in ev.message
    assert r.seq.state == SeqState.FAULT


def test_cancel_before_swing_and_mid_swing():
    r = Rig()
    assert r.seq.request('pivot', r.now).accepted
    r.tick(2)
    r.seq.cancel(r.now)
    ev = r.tick().event
    assert not ev.success and 'cancelled before' in ev.message and r.seq.state == SeqState.DRIVE
    assert r.seq.request('pivot', r.now).accepted
    r.tick(50)
    assert r.seq.state == SeqState.SWITCHING_TO_PIVOT
    r.seq.cancel(r.now)
    out = r.tick()
    assert out.event and 'mid-swing' in out.event.message
    assert r.seq.state == SeqState.FAULT and out.direction == DIRECTION_OFF
    assert r.seq.cancel(r.now) is None            # nothing to cancel


def test_retry_from_fault():
    sw = FakeSwitch(stall_reaches_limit=False)
    r = Rig(switch=sw)
    r.seq.request('pivot', r.now)
    r.run_until_event()
    assert r.seq.state == SeqState.FAULT
    sw.stall_reaches_limit = True                 # repaired
    sw.progress = 0.5
    assert r.seq.request('pivot', r.now).accepted
    ev = r.run_until_event()
    assert ev.success and r.seq.state == SeqState.PIVOT


def test_failed_retry_returns_to_fault():
    r = Rig(switch=FakeSwitch(stall_reaches_limit=False))
    r.seq.request('pivot', r.now)
    r.run_until_event()
    r.wheel = 2.0
    assert r.seq.request('pivot', r.now).accepted
    ev = r.run_until_event()
    assert not ev.success and r.seq.state == SeqState.FAULT


def test_idle_state_follows_reported_mode():
    r = Rig(switch=FakeSwitch(mode=SWITCH_MODE_PIVOT))
    r.tick()
    assert r.seq.state == SeqState.PIVOT and 'switch reports PIVOT' in r.seq.detail
    assert any(o.changed for o in r.outputs)


def test_bad_inputs_ignored_with_reason():
    s = PivotSequencer()
    assert 'non-finite' in s.observe_wheels(0.0, math.nan, 0.0)
    assert 'non-finite' in s.observe_switch(SwitchFeedback(0.0, 0, False, 0, math.inf, False))
    assert 'unknown switch mode' in s.observe_switch(SwitchFeedback(0.0, 9, False, 0, 0.0, False))
    assert s.wheel_speed(0.0) is None


def test_config_validation():
    with pytest.raises(ValueError):
        SequencerConfig(switch_timeout=-1)
    with pytest.raises(ValueError):
        SequencerConfig(stopped_speed=math.nan)
    with pytest.raises(ValueError):
        SequencerConfig(stopped_speed=3.0, refuse_speed=1.0)


def test_end_stop_pulse_between_steps_is_latched():
    """
    One end-stop sample followed at once by motor-off samples must not be missed.

    The samples come as a burst of messages between two steps.
    """
    s = PivotSequencer(SequencerConfig())
    now = 0.0

    def fb(t, **kw):
        return SwitchFeedback(t, kw.get('mode', SWITCH_MODE_DRIVE), kw.get('on', False),
                              kw.get('dir', 0), kw.get('i', 0.0), kw.get('end', False))

    s.observe_wheels(now, 0.0, 0.0)
    s.observe_switch(fb(now))
    assert s.request('pivot', now).accepted
    for _ in range(40):                       # past the stop settle and the blanking
        now += 0.01
        s.observe_wheels(now, 0.0, 0.0)
        s.observe_switch(fb(now, mode=SWITCH_MODE_MOVING, on=s.direction != 0, dir=s.direction,
                            i=0.6))
        s.step(now)
    assert s.state == SeqState.SWITCHING_TO_PIVOT
    now += 0.01
    s.observe_wheels(now, 0.0, 0.0)
    s.observe_switch(fb(now, mode=SWITCH_MODE_PIVOT, on=True, dir=1, i=2.9, end=True))
    now += 0.001
    s.observe_switch(fb(now, mode=SWITCH_MODE_PIVOT))          # motor already off
    out = s.step(now)
    assert out.direction == DIRECTION_OFF and 'end stop (end-stop flag, 2.90 A' in s.detail
    now += 0.01
    s.observe_wheels(now, 0.0, 0.0)
    s.observe_switch(fb(now, mode=SWITCH_MODE_PIVOT))
    ev = s.step(now).event
    assert ev is not None and ev.success and 'peak current 2.90 A' in ev.message
    assert s.state == SeqState.PIVOT


def test_target_mode_without_current_limit_is_not_enough():
    """
    The target mode without the current limit does not confirm a switch.

    The switch reports the target mode with its motor off, but the current never crossed the
    limit: not confirmed, FAULT at the timeout (switch OFF).
    """
    s = PivotSequencer(SequencerConfig())
    now = 0.0
    s.observe_wheels(now, 0.0, 0.0)
    s.observe_switch(SwitchFeedback(now, SWITCH_MODE_DRIVE, False, 0, 0.0, False))
    assert s.request('pivot', now).accepted
    ev = None
    while ev is None and now < 10.0:
        now += 0.01
        s.observe_wheels(now, 0.0, 0.0)
        s.observe_switch(SwitchFeedback(now, SWITCH_MODE_PIVOT, False, 0, 0.4, False))
        ev = s.step(now).event
    assert ev is not None and not ev.success and 'timed out' in ev.message
    assert s.state == SeqState.FAULT and s.direction == DIRECTION_OFF


def test_end_stop_blanking_ignores_inrush_and_stale_flag():
    """
    An end stop in the first end_stop_blanking of the swing is ignored.

    Such an end stop (inrush current or the previous end stop's held flag) is ignored; a real
    one later ends the swing.
    """
    cfg = SequencerConfig()
    s = PivotSequencer(cfg)
    now = 0.0
    s.observe_wheels(now, 0.0, 0.0)
    s.observe_switch(SwitchFeedback(now, SWITCH_MODE_DRIVE, False, 0, 0.0, False))
    assert s.request('pivot', now).accepted
    while s.state != SeqState.SWITCHING_TO_PIVOT:
        now += 0.01
        s.observe_wheels(now, 0.0, 0.0)
        s.observe_switch(SwitchFeedback(now, SWITCH_MODE_DRIVE, False, 0, 0.0, False))
        s.step(now)
    t_swing = now
    while now - t_swing < cfg.end_stop_blanking - 0.02:
        now += 0.01
        s.observe_wheels(now, 0.0, 0.0)
        s.observe_switch(SwitchFeedback(now, SWITCH_MODE_MOVING, True, 1, 2.5, True))
        s.step(now)
        assert s.direction == DIRECTION_TO_PIVOT, 'blanked end stop was taken'
    for _ in range(60):
        now += 0.01
        s.observe_wheels(now, 0.0, 0.0)
        s.observe_switch(SwitchFeedback(now, SWITCH_MODE_MOVING, True, 1, 0.6, False))
        s.step(now)
    assert s.direction == DIRECTION_TO_PIVOT
    now += 0.01
    s.observe_switch(SwitchFeedback(now, SWITCH_MODE_PIVOT, True, 1, 3.0, True))
    s.step(now)
    assert s.direction == DIRECTION_OFF
    now += 0.01
    s.observe_wheels(now, 0.0, 0.0)
    s.observe_switch(SwitchFeedback(now, SWITCH_MODE_PIVOT, False, 0, 0.0, False))
    ev = s.step(now).event
    assert ev is not None and ev.success and s.state == SeqState.PIVOT
