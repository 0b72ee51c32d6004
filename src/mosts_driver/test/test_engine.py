"""
The sans-IO link engine with a fake clock and MCU frames made by the codec.

Covered: the hello handshake, the command gate on the wire, staleness, the safe command
and its ACKs, version mismatch, the hello timeout, reconnect backoff and MCU resets.
"""
import math

from mosts_driver import protocol as P
from mosts_driver.codec import FrameDecoder, FrameEncoder
from mosts_driver.conversion import Calibration, TelemetryConverter
from mosts_driver.engine import link_status, LinkConfig, LinkEngine
from mosts_driver.link import LinkState
import pytest
from scvt_core.params import load_parameters

PARAMS = load_parameters()


class FakeMcu:
    """Frames as the firmware sends them (its own sequence numbers)."""

    def __init__(self, boot_id=7, version=P.PROTOCOL_VERSION):
        self.enc = FrameEncoder(version=version)
        self.boot_id, self.version = boot_id, version
        self.t_us = 0
        self.counts = 0

    def hello(self):
        return self.enc.encode(P.Hello(self.version, 0x0102, 1000, self.boot_id))[1]

    def telemetry(self, n=1, status=P.Status.SHIFT_HOLD):
        out = b''
        for _ in range(n):
            self.t_us += 1000
            self.counts += 10
            out += self.enc.encode(P.Telemetry(self.t_us, self.counts, self.counts,
                                               self.counts, 100, 32768, 32768, 0, status,
                                               0, 0))[1]
        return out

    def ack(self, seq, msg_type, result=P.AckResult.OK):
        return self.enc.encode(P.Ack(seq, msg_type, result))[1]


def sent(data):
    """Return the host frames in ``data``: [(seq, message)]."""
    return [(f.seq, f.message) for f in FrameDecoder().feed(data)]


def engine(**cfg):
    cfg.setdefault('path', '/dev/ttyMOSTS')
    return LinkEngine(LinkConfig(**cfg), TelemetryConverter(Calibration(), PARAMS))


def connected(t=0.0, **cfg):
    e, mcu = engine(**cfg), FakeMcu()
    e.opened(t)
    e.poll(t)
    assert e.receive(t, mcu.hello()) == []
    assert e.state == LinkState.OK
    e.take_events()
    return e, mcu


def test_hello_requests_until_a_hello_and_nothing_counts_before_it():
    e, mcu = engine(), FakeMcu()
    e.opened(10.0)
    assert e.state == LinkState.WAITING_HELLO
    assert 'waiting for the MCU hello on /dev/ttyMOSTS' in e.monitor.reason
    assert [type(m) for _, m in sent(e.poll(10.0))] == [P.HelloRequest]
    assert e.poll(10.1) == b''                                   # every 250 ms
    assert [type(m) for _, m in sent(e.poll(10.26))] == [P.HelloRequest]
    assert e.receive(10.27, mcu.telemetry(5)) == []              # before the hello
    assert link_status(e.snapshot(10.27), False)[0] == 'warn'
    e.receive(10.28, mcu.hello())
    assert e.state == LinkState.OK
    assert any('firmware 1.2' in ev.text for ev in e.take_events())
    samples = e.receive(10.29, mcu.telemetry(3))
    assert len(samples) == 3 and samples[-1].telemetry.input_counts == mcu.counts
    # the hello asks for the current commands at once: HOLD and OFF while inactive
    out = [m for _, m in sent(e.poll(10.29))]
    assert P.ShiftCommand(P.ShiftMode.HOLD, 0.0) in out and P.PivotCommand(0) in out


def test_no_hello_within_the_timeout_is_an_error_and_it_keeps_asking():
    e = engine(hello_timeout=1.0)
    e.opened(0.0)
    t, requests = 0.0, 0
    while t < 3.0:
        requests += len(sent(e.poll(t)))
        t += 0.01
    assert requests == 12                                    # 3 s of 250 ms
    events = e.take_events()
    assert len(events) == 1 and events[0].level == 'error' and 'no HELLO' in events[0].text
    assert e.state == LinkState.WAITING_HELLO and e.hello_overdue
    assert link_status(e.snapshot(t), False) == ('error', e.monitor.reason)


@pytest.mark.parametrize('force', [math.nan, math.inf, -math.inf, 5.01, -100.0])
def test_an_unsafe_shift_command_is_hold_on_the_wire(force):
    e, mcu = connected(shifting_force_max=5.0)
    e.activate(0.0)
    e.receive(0.001, mcu.telemetry())
    data, reason = e.shift_command(0.001, P.ShiftMode.FORCE, force)
    assert reason
    assert [m for _, m in sent(data)] == [P.ShiftCommand(P.ShiftMode.HOLD, 0.0)]
    e.receive(0.03, mcu.telemetry())
    out = [m for _, m in sent(e.poll(0.03)) if isinstance(m, P.ShiftCommand)]
    assert out == [P.ShiftCommand(P.ShiftMode.HOLD, 0.0)]    # and in every refresh
    data, reason = e.shift_command(0.031, P.ShiftMode.FORCE, 1.5)
    assert reason is None and sent(data)[0][1] == P.ShiftCommand(P.ShiftMode.FORCE, 1.5)


def test_commands_refresh_while_active_and_time_out_to_hold():
    e, mcu = connected()
    e.activate(0.0)
    e.shift_command(0.0, P.ShiftMode.FORCE, 1.0)
    e.pivot_command(0.0, P.PivotDirection.TO_PIVOT)
    shifts, pivot_cmds, t = [], [], 0.0
    while t < 0.3:
        t += 0.004
        e.receive(t, mcu.telemetry(4))
        out = sent(e.poll(t))
        shifts += [(t, m) for _, m in out if isinstance(m, P.ShiftCommand)]
        pivot_cmds += [(t, m) for _, m in out]
    # the shift command is refreshed until command_timeout, then HOLD goes out
    to = P.SHIFT_COMMAND_TIMEOUT
    forces = [m for ts, m in shifts if ts <= to - 0.004]
    holds = [m for ts, m in shifts if ts > to + 0.005]
    assert forces and all(m.mode == P.ShiftMode.FORCE for m in forces)
    assert holds and all(m.mode == P.ShiftMode.HOLD for m in holds)
    # the pivot command has its own, longer timeout
    pivots = [(ts, m) for ts, m in pivot_cmds if isinstance(m, P.PivotCommand)]
    assert any(m.direction == P.PivotDirection.TO_PIVOT and ts > 0.1 for ts, m in pivots)


def test_stale_telemetry_latches_hold_until_a_newer_command():
    e, mcu = connected(min_stale_timeout=0.02)
    e.activate(0.0)
    e.receive(0.001, mcu.telemetry())
    e.shift_command(0.001, P.ShiftMode.FORCE, 1.0)
    out = sent(e.poll(0.03))                                 # no frame for 29 ms
    assert e.state == LinkState.STALE
    assert [m for _, m in out if isinstance(m, P.ShiftCommand)] == [
        P.ShiftCommand(P.ShiftMode.HOLD, 0.0)]
    ev = e.take_events()
    assert ev[0].level == 'error' and 'no telemetry' in ev[0].text
    assert len(e.receive(0.04, mcu.telemetry())) == 1       # fresh again
    assert e.state == LinkState.OK
    e.receive(0.06, mcu.telemetry())
    assert [m.mode for _, m in sent(e.poll(0.06)) if isinstance(m, P.ShiftCommand)] == [
        P.ShiftMode.HOLD]                                    # the old command is gone
    data, _ = e.shift_command(0.061, P.ShiftMode.FORCE, 1.0)   # newer than the latch
    assert sent(data)[0][1].mode == P.ShiftMode.FORCE


def test_deactivate_sends_the_safe_command_and_reports_its_acks():
    e, mcu = connected()
    e.activate(0.0)
    data = e.deactivate(0.01)
    frames = sent(data)
    assert [m for _, m in frames] == [
        P.ShiftCommand(P.ShiftMode.HOLD, 0.0, P.FLAG_ACK_REQUEST),
        P.PivotCommand(P.PivotDirection.OFF, P.FLAG_ACK_REQUEST)]
    assert e.safe_pending and not e.active
    (s_seq, _), (p_seq, _) = frames
    e.receive(0.02, mcu.ack(s_seq, P.MsgType.SHIFT_COMMAND))
    assert e.safe_pending
    e.receive(0.02, mcu.ack(p_seq, P.MsgType.PIVOT_COMMAND))
    assert not e.safe_pending
    assert [ev.text for ev in e.take_events()] == ['safe command acknowledged']
    # no ACK: an error event after ack_timeout, never a wait
    e.deactivate(1.0)
    e.receive(1.2, mcu.telemetry())
    e.poll(1.2)
    assert e.safe_pending and e.take_events() == []
    e.receive(1.6, mcu.telemetry())
    e.poll(1.6)
    ev = e.take_events()
    assert not e.safe_pending and 'not acknowledged within 0.5 s' in ev[0].text


def test_deactivate_without_a_link_sends_nothing_and_says_so():
    e = engine()
    e.opened(0.0)
    assert e.deactivate(0.1) == b''
    assert not e.safe_pending and 'safe command not sent' in e.take_events()[0].text


def test_version_mismatch():
    e, mcu = engine(), FakeMcu(version=2)
    e.opened(0.0)
    e.poll(0.0)
    e.receive(0.01, mcu.hello())
    assert e.state == LinkState.VERSION_MISMATCH
    text = e.take_events()[0].text
    assert 'protocol version mismatch' in text and 'version 2' in text and 'version 1' in text
    assert e.poll(1.0) == b''                                # no more requests
    assert link_status(e.snapshot(1.0), False) == ('error', text)


def test_lost_port_reopens_with_backoff_and_a_new_hello():
    e, mcu = connected()
    e.lost(1.0, 'read failed: EIO')
    assert e.state == LinkState.DISCONNECTED and not e.reopen_due(1.04)
    assert e.reopen_due(1.05)                               # 50 ms
    e.open_failed(1.05, 'does not exist')
    assert not e.reopen_due(1.149) and e.reopen_due(1.151)    # then 100 ms
    assert 'does not exist' in e.monitor.reason
    e.opened(1.151)
    assert e.state == LinkState.WAITING_HELLO and e.monitor.reconnects == 1
    assert e.receive(1.16, mcu.telemetry()) == []            # a hello first
    e.receive(1.16, mcu.hello())
    assert e.state == LinkState.OK
    texts = [ev.text for ev in e.take_events()]
    assert any(t.startswith('link lost') for t in texts) and any('reopened' in t for t in texts)
    assert e.snapshot(1.2)['disconnects'] == 1


def test_mcu_reset_reseeds_counters_and_positions_continue():
    e, mcu = connected()
    before = e.receive(0.01, mcu.telemetry(20))[-1]
    new = FakeMcu(boot_id=8)
    e.receive(0.02, new.hello())
    assert e.monitor.mcu_resets == 1
    assert any(ev.level == 'warn' and 'rebooted' in ev.text for ev in e.take_events())
    after = e.receive(0.03, new.telemetry(5))
    assert after[0].input_angle == pytest.approx(before.input_angle)
    assert after[-1].input_angle > before.input_angle
    assert e.snapshot(0.03)['frames_lost'] == 0
