"""Link state machines with a fake clock: staleness and command watchdog bounds."""
import math

from mosts_driver import protocol as P
from mosts_driver.link import Backoff, CommandGate, LinkMonitor, LinkState
import pytest

HELLO = P.Hello(P.PROTOCOL_VERSION, 0x0100, 1000, 7)


def _monitor(**kw):
    m = LinkMonitor(**kw)
    m.on_open(0.0)
    assert m.on_hello(0.0, HELLO, P.PROTOCOL_VERSION) is None
    return m


def test_stale_fires_within_bound_and_recovers():
    m = _monitor()
    dt = 0.0001                      # checked every 0.1 ms of fake time
    t = 0.0
    for _ in range(100):             # 1 kHz telemetry
        t += 0.001
        m.on_telemetry(t)
        assert m.check(t) == LinkState.OK
    last = t
    while m.check(t) == LinkState.OK:
        t += dt
    # 3 periods of 1 ms: fires after 3 ms, well within +-20 ms
    assert 0.003 <= t - last <= 0.003 + 2 * dt
    assert m.stale_events == 1 and 'no telemetry' in m.reason
    m.on_telemetry(t + 0.001)
    assert m.check(t + 0.001) == LinkState.OK


def test_stale_timeout_floor():
    m = _monitor(min_stale_timeout=0.05)
    assert m.stale_timeout == 0.05
    assert m.check(0.049) == LinkState.OK and m.check(0.0501) == LinkState.STALE


def test_version_mismatch_reason_names_both_versions():
    m = LinkMonitor()
    m.on_open(0.0)
    err = m.on_hello(0.0, P.Hello(2, 0x0200, 1000, 1), 2)
    assert m.state == LinkState.VERSION_MISMATCH
    assert 'version 2' in err and 'version 1' in err


def test_reconnect_and_reset_counters():
    m = _monitor()
    m.on_close(1.0, 'unplugged')
    assert m.state == LinkState.DISCONNECTED and m.age(1.0) == math.inf
    m.on_open(1.1)
    assert m.reconnects == 1 and m.state == LinkState.WAITING_HELLO
    m.on_hello(1.2, P.Hello(1, 0x0100, 1000, 8), 1)
    assert m.mcu_resets == 1


def test_command_gate_watchdog_within_bound():
    g = CommandGate(command_timeout=0.2, shifting_force_max=5.0)
    assert g.on_shift(0.0, P.ShiftMode.FORCE, 1.5) is None
    t = 0.0
    while g.shift_output(t, True, True).mode == P.ShiftMode.FORCE:
        t += 0.0001
    assert 0.2 <= t <= 0.2 + 0.0002
    assert g.shift_output(t, True, True).reason == 'shift command timed out'


def test_command_gate_refuses_unsafe_values():
    g = CommandGate(shifting_force_max=5.0)
    for bad in (math.nan, math.inf, -math.inf, 5.01):
        assert g.on_shift(0.0, P.ShiftMode.FORCE, bad)
        out = g.shift_output(0.0, True, True)
        assert out.mode == P.ShiftMode.HOLD and out.force == 0.0
    assert g.rejected == 4
    assert g.on_shift(0.0, 7, 1.0)              # unknown mode
    assert g.on_pivot(0.0, 3)
    assert g.pivot_output(0.0, True, True) == P.PivotDirection.OFF


def test_command_gate_safe_when_inactive_stale_or_after_latch():
    g = CommandGate()
    g.on_shift(0.0, P.ShiftMode.FORCE, 1.0)
    g.on_pivot(0.0, 1)
    assert g.shift_output(0.01, True, True).mode == P.ShiftMode.FORCE
    assert g.pivot_output(0.01, True, True) == 1
    assert g.shift_output(0.01, False, True).mode == P.ShiftMode.HOLD
    assert g.shift_output(0.01, True, False).mode == P.ShiftMode.HOLD
    assert g.pivot_output(0.01, True, False) == 0
    g.latch_safe(0.02)      # stale / link lost: the old command never comes back
    assert g.shift_output(0.03, True, True).mode == P.ShiftMode.HOLD
    g.on_shift(0.04, P.ShiftMode.FORCE, -2.0)
    assert g.shift_output(0.05, True, True).force == -2.0


def test_backoff():
    b = Backoff(0.05, 1.0)
    seq = [b.next() for _ in range(8)]
    assert seq == pytest.approx([0.05, 0.1, 0.2, 0.4, 0.8, 1.0, 1.0, 1.0])
    b.reset()
    assert b.next() == 0.05
