"""scvt_core.control.ShiftLoop: one step per state, HOLD on stale or bad input."""
import math

import pytest

from scvt_core.control import Gains, LoopConfig, NEUTRAL_LOCKED, ShiftLoop, SupervisorState
from scvt_core.params import load_parameters

P = load_parameters()
T = 1.0 / 250.0


def _loop(**kw):
    return ShiftLoop(P, LoopConfig(force_source='state', **kw))


def _run(loop, n, t0=0.0, theta=0.0, ref=(0.05, 0.0, 0.0), track=True, forces=(2.0, 30.0)):
    """Feed n states at 250 Hz, a fresh TRACK reference with each; return the outputs."""
    outs = []
    for k in range(n):
        now = t0 + k * T
        loop.on_reference(now, 1 if track else 0, *ref)
        outs.append(loop.on_state(now, 0.001, 100.0 + now, theta, 0.0, 10.0, 10.0, *forces))
    return outs


def test_a_state_with_a_reference_gives_force_answering_that_state():
    loop = _loop()
    out = _run(loop, 3)[-1]
    assert not out.hold and out.state == SupervisorState.RUNNING
    # theta below the reference: the law pushes it up (F_s > 0), stamped with the state
    assert out.shifting_force > 0.0
    assert out.state_stamp == pytest.approx(100.0 + 2 * T)
    assert out.tracking_error == pytest.approx(-0.05, abs=1e-3)


def test_no_reference_holds():
    loop = _loop()
    out = loop.on_state(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
    assert out.hold and out.state == SupervisorState.IDLE


@pytest.mark.parametrize('bad', [math.nan, math.inf, 3.0])
def test_bad_state_holds_and_says_why(bad):
    loop = _loop()
    _run(loop, 2)
    out = loop.on_state(2 * T, 0.0, 101.0, bad, 0.0, 0.0, 0.0, 1.0, 1.0)
    assert out.hold and out.state == SupervisorState.FAULT
    assert any('rejected' in w for w in out.warnings)


@pytest.mark.parametrize('start', ['track', 'regulate at neutral'])
def test_late_states_are_stale_even_while_they_keep_arriving(start):
    loop = _loop(state_timeout=0.05)
    (_run if start == 'track' else _regulate)(loop, 2)
    # the sample is 200 ms old when it arrives: stale by its stamp, at neutral as well
    out = loop.on_state(1.0, 0.2, 100.8, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
    assert out.hold and out.state == SupervisorState.STALE


def test_watchdog_holds_when_states_stop_and_is_quiet_while_they_come():
    loop = _loop(state_timeout=0.05)
    _run(loop, 5)
    assert loop.watchdog(5 * T) is None                  # a state just came
    out = loop.watchdog(4 * T + 0.06)                    # none for 60 ms
    assert out is not None and out.hold and out.state == SupervisorState.STALE
    assert loop.reset_stats().stale_holds == 1


def test_hold_service_and_release():
    loop = _loop()
    _run(loop, 2)
    loop.set_hold(True)
    assert _run(loop, 1, t0=2 * T)[0].hold
    loop.set_hold(False)
    assert not _run(loop, 1, t0=3 * T)[0].hold


def test_delay_compensation_predicts_over_the_state_age():
    """
    The same state answered later is predicted further ahead.

    With a positive rate the error the law sees grows with the age (the command acts later).
    At theta = 0 with F_i = 0 the sphere-load term of eq. 23 vanishes: F_s is D nu / a22
    alone.
    """
    fresh, aged = _loop(), _loop()
    for lp, age in ((fresh, 0.0), (aged, 0.006)):
        lp.on_reference(0.0, 1, 0.0, 0.0, 0.0)
        lp.on_state(0.0, age, 100.0, 0.0, 0.5, 0.0, 0.0, 0.0, 30.0)
        lp.on_reference(T, 1, 0.0, 0.0, 0.0)
        out = lp.on_state(T, age, 100.0 + T, 0.0, 0.5, 0.0, 0.0, 0.0, 30.0)
        lp.result = out
    assert aged.result.shifting_force < fresh.result.shifting_force < 0.0


def test_reconfigure_keeps_the_inputs_and_refuses_bad_gains():
    loop = _loop()
    _run(loop, 2)
    loop.configure(P, LoopConfig(force_source='state', gains=Gains(50.0, 14.142)))
    assert not loop.on_state(2 * T, 0.0, 101.0, 0.0, 0.0, 0.0, 0.0, 2.0, 30.0).hold
    with pytest.raises(ValueError):
        LoopConfig(gains=Gains(-1.0, 20.0))
    with pytest.raises(ValueError):          # too fast for a 250 Hz loop
        LoopConfig(gains=Gains(1e5, 1e3))


def _regulate(loop, n, t0=0.0, theta=0.0, theta_d=0.0):
    return _run(loop, n, t0=t0, theta=theta, ref=(theta_d, 0.0, 0.0), track=False)


def test_regulate_at_neutral_locks_once_the_variator_is_there():
    loop = _loop()
    out = _regulate(loop, 3, theta=0.0003)[-1]
    assert out.hold and out.state == SupervisorState.RUNNING and out.reason == NEUTRAL_LOCKED
    assert out.shifting_force == 0.0
    stats = loop.reset_stats()
    assert stats.neutral_locks == 1 and stats.holds == 0


@pytest.mark.parametrize('theta, theta_d, track', [
    (0.002, 0.0, False),           # not yet at neutral: the law brings it there
    (0.0, 0.0, True),              # TRACK through neutral: the wheels are meant to move
    (0.3, 0.3, False),             # REGULATE away from neutral
])
def test_no_lock_off_neutral_or_while_tracking(theta, theta_d, track):
    loop = _loop()
    out = _run(loop, 3, theta=theta, ref=(theta_d, 0.0, 0.0), track=track)[-1]
    assert not out.hold and out.reason != NEUTRAL_LOCKED


def test_the_lock_holds_within_twice_its_tolerance_and_ends_with_the_reference():
    loop = _loop(neutral_lock=0.0005)
    assert _regulate(loop, 2, theta=0.0004)[-1].reason == NEUTRAL_LOCKED
    assert _regulate(loop, 1, t0=2 * T, theta=0.0009)[0].reason == NEUTRAL_LOCKED
    assert not _regulate(loop, 1, t0=3 * T, theta=0.0011)[0].hold      # beyond 2 x: control
    assert not _regulate(loop, 1, t0=4 * T, theta=0.0009)[0].hold      # relocks within 1 x
    assert _regulate(loop, 1, t0=5 * T, theta=0.0004)[0].reason == NEUTRAL_LOCKED
    out = _run(loop, 1, t0=6 * T, theta=0.0004, ref=(0.0, 0.5, 0.0))[0]
    assert not out.hold and out.shifting_force > 0.0                  # TRACK: the law again


def test_neutral_lock_zero_never_locks_and_bad_values_are_refused():
    loop = _loop(neutral_lock=0.0)
    assert not _regulate(loop, 3)[-1].hold
    for bad in (-1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match='neutral_lock'):
            LoopConfig(neutral_lock=bad)


def test_the_integral_carries_over_a_stale_hold_but_not_the_hold_service():
    """
    After a gap in the states the integral (the force inputs' bias) is what it was.

    Three loops integrate the same error for 50 steps; one then misses a state (stale), one
    is held by the service, one goes on. Answering the same next state, the stale one
    commands what the uninterrupted one commands; the service's release starts afresh.
    """
    outs = {}
    for case in ('gap', 'service', 'none'):
        loop = _loop(integral_gain=100.0, delay_compensation=False)
        _run(loop, 50, theta=0.0, ref=(0.01, 0.0, 0.0))
        now = 50 * T
        loop.on_reference(now, 1, 0.01, 0.0, 0.0)
        if case == 'gap':
            assert loop.on_state(now, 0.2, 100.0 + now - 0.2, 0.0, 0.0, 10.0, 10.0,
                                 2.0, 30.0).hold
        elif case == 'service':
            loop.set_hold(True)
            assert _run(loop, 1, t0=now, ref=(0.01, 0.0, 0.0))[0].hold
            loop.set_hold(False)
        outs[case] = _run(loop, 1, t0=51 * T, ref=(0.01, 0.0, 0.0))[0].shifting_force
    assert outs['gap'] == pytest.approx(outs['none'], rel=1e-9)
    assert abs(outs['service'] - outs['none']) > 1e-4
