"""
The driver's link (engine + pump + transport) against the MCU emulator over a real pty.

Both are pumped in the test's own loop (no threads).

Fault counters must match the injected faults exactly; late boot, version mismatch,
wrong port, the missing hello, the safe command and its ACKs, stall, unplug/replug, the
int32 encoder wrap, unsafe commands on the wire.
"""
import gc
import math
import os
import sys
import tempfile
import threading
import time

from mosts_driver import protocol as P
from mosts_driver.codec import FrameEncoder
from mosts_driver.conversion import Calibration, TelemetryConverter
from mosts_driver.engine import LinkConfig, LinkEngine
from mosts_driver.link import LinkState
from mosts_driver.pump import LinkPump
from mosts_driver.transport import open_error_reason, SerialTransport, TransportError
from mosts_sim.mcu import EmulatorOptions, EmulatorRunner, KinematicPlant, McuEmulator, PtyPort
import pytest
from scvt_core.params import load_parameters

RATE = 250.0   # Hz: lean on the shared machine; the protocol does 1 kHz
PARAMS = load_parameters()


@pytest.fixture
def tmpdir_path():
    with tempfile.TemporaryDirectory(prefix='mosts-link-') as d:
        yield d


class Rig:
    """Emulator and link on one pty, pumped together by :meth:`run` / :meth:`wait`."""

    def __init__(self, path, plant=None, link_kw=None, **opt):
        opt.setdefault('telemetry_period', 1.0 / RATE)
        self.path = path
        self.cal = Calibration()
        self.emu = McuEmulator(plant or KinematicPlant(), self.cal, EmulatorOptions(**opt))
        self.runner = EmulatorRunner(self.emu, path).open()
        kw = {'path': path, 'min_stale_timeout': 0.1, 'hello_timeout': 5.0}
        kw.update(link_kw or {})
        self.engine = LinkEngine(LinkConfig(**kw), TelemetryConverter(self.cal, PARAMS))
        self.link = LinkPump(self.engine, SerialTransport(path))
        self.samples = []
        self.events = []
        self.longest_service = 0.0

    def pump(self):
        now = time.monotonic()
        self.runner.pump(now)
        step = self.link.service(now)
        self.longest_service = max(self.longest_service, time.monotonic() - now)
        self.samples += step.samples
        self.events += step.events

    def wait(self, cond, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.pump()
            if cond():
                return True
            time.sleep(0.002)
        return cond()

    def run(self, seconds):
        self.wait(lambda: False, seconds)

    def connect(self, timeout=5.0):
        """Open the port (configure) and pump until the hello: None, or the reason."""
        err = self.link.open(time.monotonic())
        if err is not None:
            return err.reason
        self.wait(lambda: self.engine.state in (LinkState.OK, LinkState.VERSION_MISMATCH),
                  timeout)
        return None if self.engine.state == LinkState.OK else self.engine.monitor.reason

    def force(self, force=0.5):
        """Connect, activate and command FORCE ``force``; return once the MCU applies it."""
        assert self.connect() is None
        self.link.activate(time.monotonic())
        self.link.shift_command(time.monotonic(), P.ShiftMode.FORCE, force)
        assert self.wait(lambda: self.emu.shift_mode == P.ShiftMode.FORCE)

    @property
    def state(self):
        return self.engine.state

    def snapshot(self):
        return self.link.snapshot(time.monotonic())

    def close(self):
        self.link.close()
        self.runner.close()


@pytest.fixture
def rig_factory(tmpdir_path):
    rigs = []

    def make(**kw):
        r = Rig(os.path.join(tmpdir_path, f'mcu{len(rigs)}'), **kw)
        rigs.append(r)
        return r
    yield make
    for r in rigs:
        r.close()


def test_counters_match_injected_faults(rig_factory):
    rig = rig_factory()
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 20)
    base = rig.snapshot()
    for _ in range(3):
        rig.emu.drop(2)
        rig.run(0.05)
        rig.emu.flip(1)
        rig.run(0.05)
        rig.emu.garbage(1)
        rig.run(0.05)
    assert rig.wait(lambda: rig.emu.injected['garbage_bursts'] == 3
                    and not rig.emu.injector.pending_garbage)
    rig.run(0.1)
    snap = rig.snapshot()
    d = {k: snap[k] - base[k] for k in ('crc_errors', 'decode_errors', 'overflows',
                                        'frames_lost', 'version_errors')}
    assert d['crc_errors'] + d['decode_errors'] == 3          # one per bit flip
    assert d['overflows'] == 3                                # one per garbage burst
    assert d['frames_lost'] == 3 * 2 + 3                      # dropped + corrupted
    assert d['version_errors'] == 0
    assert snap['reconnects'] == 0 and snap['disconnects'] == 0


def test_boots_two_seconds_late_still_connects(rig_factory):
    """The port opens at once; the link waits for the hello and nothing counts before."""
    rig = rig_factory(boot_delay=2.0)
    t0 = time.monotonic()
    assert rig.link.open(t0) is None
    rig.run(0.5)
    assert rig.state == LinkState.WAITING_HELLO and rig.samples == []
    assert rig.snapshot()['link_reason'] == f'waiting for the MCU hello on {rig.path}'
    assert rig.wait(lambda: rig.state == LinkState.OK, 10.0)
    assert time.monotonic() - t0 >= 1.9
    assert rig.wait(lambda: len(rig.samples) > 5)


def test_wrong_protocol_version_is_a_clear_error(rig_factory):
    rig = rig_factory(protocol_version=2)
    reason = rig.connect()
    assert rig.state == LinkState.VERSION_MISMATCH
    assert 'protocol version mismatch' in reason
    assert 'version 2' in reason and 'version 1' in reason
    rig.run(0.3)
    assert rig.samples == [] and rig.emu.rx['shift'] == 0     # no telemetry, no commands


def test_wrong_port_and_permission_reasons(tmpdir_path):
    link = LinkPump(LinkEngine(LinkConfig(), TelemetryConverter(Calibration(), PARAMS)),
                    SerialTransport(os.path.join(tmpdir_path, 'nope')))
    err = link.open(time.monotonic())
    assert err.kind == 'not_found' and 'does not exist' in err.reason
    err = open_error_reason('/dev/ttyACM0', PermissionError(13, 'Permission denied'))
    assert err.kind == 'permission' and 'dialout' in str(err)
    with pytest.raises(TransportError):
        SerialTransport(os.path.join(tmpdir_path, 'nope')).open()
    # a port another process (or transport) holds: busy, named as such
    port = PtyPort(os.path.join(tmpdir_path, 'tty'))
    port.open()
    first, second = SerialTransport(port.link_path), SerialTransport(port.link_path)
    try:
        first.open()
        with pytest.raises(TransportError) as exc:
            second.open()
        assert exc.value.kind == 'busy' and 'in use' in exc.value.reason
        assert not second.is_open
    finally:
        first.close()
        port.close()


def test_no_hello_is_an_error_after_the_timeout_and_the_link_keeps_asking(rig_factory):
    rig = rig_factory(boot_delay=30.0, link_kw={'hello_timeout': 0.5})
    assert rig.link.open(time.monotonic()) is None
    assert rig.wait(lambda: any('no HELLO' in e.text for e in rig.events), 5.0)
    assert rig.state == LinkState.WAITING_HELLO and rig.snapshot()['hello_overdue']
    tx = rig.snapshot()['tx_frames']
    rig.run(0.6)
    assert rig.snapshot()['tx_frames'] >= tx + 2           # hello requests every 250 ms


def test_deactivate_sends_the_safe_command_and_reports_a_missing_ack(rig_factory):
    rig = rig_factory()
    rig.force()
    rig.link.deactivate(time.monotonic())
    assert rig.engine.safe_pending
    assert rig.wait(lambda: not rig.engine.safe_pending, 2.0)
    assert any(e.text == 'safe command acknowledged' for e in rig.events)
    assert rig.emu.shift_mode == P.ShiftMode.HOLD and rig.emu.pivot_dir == 0
    rig.emu.stall(1.0)
    rig.link.deactivate(time.monotonic())
    assert rig.wait(lambda: not rig.engine.safe_pending, 3.0)
    assert any('not acknowledged' in e.text for e in rig.events)


def test_unsafe_commands_are_hold_on_the_wire(rig_factory):
    """
    NaN, infinite or beyond scvt.shifting_force_max: the MCU gets HOLD.

    A FORCE it would reject, or a too large one it would take, never leaves the host.
    """
    rig = rig_factory(link_kw={'shifting_force_max': 5.0})
    assert rig.connect() is None
    rig.link.activate(time.monotonic())
    for force in (math.nan, math.inf, 50.0):
        rig.link.shift_command(time.monotonic(), P.ShiftMode.FORCE, 0.5)
        assert rig.wait(lambda: rig.emu.shift_mode == P.ShiftMode.FORCE)
        n = rig.emu.rx['shift']
        reason = rig.link.shift_command(time.monotonic(), P.ShiftMode.FORCE, force)
        assert reason
        assert rig.wait(lambda: rig.emu.rx['shift'] > n)
        assert rig.emu.last_shift == P.ShiftCommand(P.ShiftMode.HOLD, 0.0)
        assert rig.emu.shift_mode == P.ShiftMode.HOLD
    assert rig.emu.rx['rejected'] == 0 and rig.snapshot()['commands_rejected'] == 3


def test_stall_goes_stale_safe_then_recovers(rig_factory):
    rig = rig_factory()
    rig.force()
    rig.emu.stall(0.5)
    t0 = time.monotonic()
    assert rig.wait(lambda: rig.state == LinkState.STALE, 2.0)
    assert time.monotonic() - t0 < 0.4        # 0.1 s stale timeout, generous margin
    n = len(rig.samples)
    rig.run(0.2)
    assert len(rig.samples) == n              # nothing arrives while stalled
    assert rig.wait(lambda: rig.state == LinkState.OK, 2.0)
    # the old FORCE command is not resumed after the outage: HOLD until a new one
    rig.run(0.1)
    assert rig.emu.shift_mode == P.ShiftMode.HOLD
    rig.link.shift_command(time.monotonic(), P.ShiftMode.FORCE, 0.3)
    assert rig.wait(lambda: rig.emu.force == pytest.approx(0.3, abs=1e-6))


def test_unplug_replug_reconnects_and_positions_continue(rig_factory):
    rig = rig_factory()
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 10)
    # (process-wide count: earlier tests' objects may still close theirs when collected,
    # so collect first and allow fewer, never more)
    gc.collect()
    fds = len(os.listdir('/proc/self/fd'))
    for k in range(3):
        rig.runner.unplug(0.2)
        assert rig.wait(lambda: rig.state == LinkState.DISCONNECTED, 2.0)
        assert rig.wait(lambda: rig.state == LinkState.OK, 5.0)
        rig.run(0.05)
    snap = rig.snapshot()
    assert snap['reconnects'] == 3 and snap['disconnects'] == 3 and snap['mcu_resets'] == 3
    gc.collect()
    assert len(os.listdir('/proc/self/fd')) <= fds     # three reopens leaked nothing
    # input angle continues across MCU reboots (counters restart at 0 on each boot)
    angles = [s.input_angle for s in rig.samples]
    steps = [b - a for a, b in zip(angles, angles[1:])]
    assert min(steps) >= -1e-9 and max(steps) < 1.0


def _read_until(t, n, timeout=2.0):
    got = b''
    deadline = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        got += t.read_available()
        time.sleep(0.002)
    return got


def test_hundred_unplug_cycles_at_the_transport_level(tmpdir_path):
    path = os.path.join(tmpdir_path, 'tty')
    port = PtyPort(path)
    t = SerialTransport(path)
    port.open()
    t.open()
    t.close()
    port.close()
    before = len(os.listdir('/proc/self/fd'))
    errors = 0
    for _ in range(100):
        port.open()
        t.open()
        port.write(b'\x00abc\x00')
        assert _read_until(t, 5) == b'\x00abc\x00'
        assert t.read_available() == b''          # nothing more: no wait, no error
        port.close()                              # unplug
        with pytest.raises(TransportError) as exc:
            for _ in range(5):
                t.read_available()
                t.write(b'\x00x\x00')
                time.sleep(0.01)
        assert exc.value.kind == 'io'
        errors += 1
        t.close()
        with pytest.raises(TransportError) as exc:
            t.open()                              # link gone: a clear error, no leak
        assert exc.value.kind == 'not_found'
    assert errors == 100
    assert len(os.listdir('/proc/self/fd')) == before


def test_a_slow_but_complete_write_is_not_an_error(tmpdir_path):
    """
    A write that went out whole is no error, however long the writer waited for the CPU or GIL.

    Bytes the device does not take stay queued, in order, and only a queue that makes no
    progress is an 'io' error (the caller reconnects).
    """
    path = os.path.join(tmpdir_path, 'tty')
    port = PtyPort(path)
    port.open()
    t = SerialTransport(path, write_timeout=0.05)
    t.open()
    old = sys.getswitchinterval()
    stop = threading.Event()

    def hog():                      # keeps the GIL for up to a switch interval
        while not stop.is_set():
            sum(range(1000))
    th = threading.Thread(target=hog, daemon=True)
    sys.setswitchinterval(0.1)
    th.start()
    try:
        for _ in range(20):
            t.write(b'\x00abc\x00')
    finally:
        stop.set()
        th.join()
        sys.setswitchinterval(old)
    got = b''
    deadline = time.monotonic() + 2.0
    while len(got) < 100 and time.monotonic() < deadline:
        got += port.read()
        time.sleep(0.005)
    assert got == b'\x00abc\x00' * 20 and t.pending == 0
    # nobody reads the other end: the pty buffer fills, the rest queues, then it is an
    # error (never a wait: each call returns at once)
    t0 = time.monotonic()
    with pytest.raises(TransportError) as exc:
        for _ in range(1000):
            t.write(bytes(1024))
            time.sleep(0.001)
    assert exc.value.kind == 'io' and 'write stalled' in str(exc.value)
    assert time.monotonic() - t0 < 5.0
    t.close()
    port.close()


def test_encoder_crossing_int32_max_has_no_discontinuity(rig_factory):
    # 4000 counts/rev at 50 rad/s = 31831 counts/s: the input encoder crosses
    # 2^31-1 about 30 ms after boot
    rig = rig_factory(encoder_offset=2**31 - 1000)
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 60)
    raws = [s.telemetry.input_counts for s in rig.samples]
    assert raws[0] > 0 and min(raws) < 0              # it did wrap
    angles = [s.input_angle for s in rig.samples]
    times = [s.mcu_time for s in rig.samples]
    for a0, a1, t0, t1 in zip(angles, angles[1:], times, times[1:]):
        assert (a1 - a0) == pytest.approx(50.0 * (t1 - t0), abs=3 * 2 * math.pi / 4000)
    assert all(abs(s.input_speed - 50.0) < 1.0 for s in rig.samples[5:])


def test_the_pump_never_waits_for_a_stalled_or_unplugged_mcu(rig_factory):
    """
    Each service() call returns at once while the MCU is silent or gone.

    A wait for the port would last the 0.5 s stall or a reconnect delay; the link goes stale,
    disconnected and back.
    """
    rig = rig_factory()
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 10)
    states = set()

    def seen(state):
        states.add(rig.state)
        return rig.state == state
    rig.longest_service = 0.0
    rig.emu.stall(0.5)
    assert rig.wait(lambda: seen(LinkState.STALE), 1.0)
    assert rig.wait(lambda: seen(LinkState.OK), 2.0)
    rig.runner.unplug(0.5)
    assert rig.wait(lambda: seen(LinkState.DISCONNECTED), 1.0)
    assert rig.wait(lambda: seen(LinkState.OK), 5.0)
    assert {LinkState.STALE, LinkState.DISCONNECTED} <= states
    assert rig.snapshot()['reconnects'] == 1
    assert rig.longest_service < 0.25        # generous: a loaded machine deschedules


def test_mcu_reset_with_late_hello_recovers_and_continues(rig_factory):
    rig = rig_factory()
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 10)
    rig.emu.reset(boot_delay=0.5)
    assert rig.wait(lambda: rig.state == LinkState.STALE, 2.0)
    assert rig.wait(lambda: rig.engine.monitor.mcu_resets == 1
                    and rig.state == LinkState.OK, 5.0)
    rig.run(0.1)
    snap = rig.snapshot()
    assert snap['frames_lost'] == 0 and snap['reconnects'] == 0, snap
    angles = [s.input_angle for s in rig.samples]
    assert all(b - a >= -1e-9 for a, b in zip(angles, angles[1:]))


def test_a_repeated_hello_is_not_counted_as_a_lost_frame(rig_factory):
    """
    A repeated HELLO of the same boot advances the receive sequence like any frame.

    The MCU answers every HELLO_REQUEST with a HELLO, which takes a sequence number. A request
    sent while the link was stale can be answered after telemetry is back (a race a loaded
    machine widens); the repeated hello of the same boot must advance the receive sequence like
    any frame.
    """
    rig = rig_factory()
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 10)
    _, request = FrameEncoder().encode(P.HelloRequest())
    asked = rig.emu.rx['hello_request']         # the link's own, while connecting
    for _ in range(3):
        rig.runner.port.write(rig.emu.receive(request, time.monotonic()))
        n = len(rig.samples)
        assert rig.wait(lambda: len(rig.samples) > n + 5)
    snap = rig.snapshot()
    assert rig.emu.rx['hello_request'] == asked + 3
    assert snap['link_state'] == LinkState.OK.value and snap['mcu_resets'] == 0, snap
    assert snap['frames_lost'] == 0 and snap['sequence_gaps'] == 0, snap


def test_delayed_frames_are_not_lost(rig_factory):
    rig = rig_factory()
    assert rig.connect() is None
    assert rig.wait(lambda: len(rig.samples) > 10)
    n0 = len(rig.samples)
    rig.emu.delay(0.05, 0.5)
    rig.run(0.8)
    snap = rig.snapshot()
    assert snap['frames_lost'] == 0 and snap['mcu_restarts'] == 0
    assert snap['crc_errors'] == 0 and snap['decode_errors'] == 0
    assert len(rig.samples) - n0 > 0.6 * RATE
