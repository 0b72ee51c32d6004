"""The driver's link worker against the MCU emulator over a real pty (in-process).

Fault counters must match the injected faults exactly; late boot, version mismatch,
wrong port, deactivate ack, stall, unplug/replug and the int32 encoder wrap.
"""
import gc
import math
import os
import sys
import tempfile
import threading
import time

import pytest

from mosts_driver import protocol as P
from mosts_driver.codec import FrameEncoder
from mosts_driver.conversion import Calibration, Geometry, TelemetryConverter
from mosts_driver.link import LinkState
from mosts_driver.transport import SerialTransport, TransportError, open_error_reason
from mosts_driver.worker import LinkWorker, WorkerConfig
from mosts_sim.mcu_emulator import (EmulatorOptions, EmulatorRunner, KinematicPlant,
                                    McuEmulator, PtyPort)
from mosts_testing import wait_until

RATE = 250.0   # Hz: lean on the shared machine; the protocol does 1 kHz


@pytest.fixture
def tmpdir_path():
    with tempfile.TemporaryDirectory(prefix='mosts-link-') as d:
        yield d


class Rig:
    def __init__(self, path, plant=None, worker_kw=None, **opt):
        opt.setdefault('telemetry_period', 1.0 / RATE)
        self.cal = Calibration()
        self.emu = McuEmulator(plant or KinematicPlant(), self.cal, EmulatorOptions(**opt))
        self.runner = EmulatorRunner(self.emu, path).start()
        self.samples = []
        self.events = []
        kw = dict(path=path, min_stale_timeout=0.1, hello_timeout=5.0)
        kw.update(worker_kw or {})
        self.worker = LinkWorker(WorkerConfig(**kw), TelemetryConverter(self.cal, Geometry()),
                                 on_sample=lambda s, t: self.samples.append((s, t)),
                                 on_event=lambda lvl, txt: self.events.append((lvl, txt)))

    def wait(self, cond, timeout=5.0):
        return wait_until(cond, timeout, 0.01)

    def close(self):
        self.worker.destroy()
        self.runner.stop()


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
    res = rig.worker.connect()
    assert res.ok, res.reason
    assert rig.wait(lambda: len(rig.samples) > 20)
    base = rig.worker.snapshot()
    for _ in range(3):
        rig.emu.drop(2)
        time.sleep(0.05)
        rig.emu.flip(1)
        time.sleep(0.05)
        rig.emu.garbage(1)
        time.sleep(0.05)
    assert rig.wait(lambda: rig.emu.injected['garbage_bursts'] == 3
                    and not rig.emu._pending['garbage'])
    time.sleep(0.1)
    snap = rig.worker.snapshot()
    d = {k: snap[k] - base[k] for k in ('crc_errors', 'decode_errors', 'overflows',
                                        'frames_lost', 'version_errors')}
    assert d['crc_errors'] + d['decode_errors'] == 3          # one per bit flip
    assert d['overflows'] == 3                                # one per garbage burst
    assert d['frames_lost'] == 3 * 2 + 3                      # dropped + corrupted
    assert d['version_errors'] == 0
    assert snap['reconnects'] == 0 and snap['disconnects'] == 0


def test_boots_two_seconds_late_still_connects(rig_factory):
    rig = rig_factory(boot_delay=2.0)
    t0 = time.monotonic()
    res = rig.worker.connect()
    assert res.ok, res.reason
    assert time.monotonic() - t0 >= 1.9
    assert rig.wait(lambda: len(rig.samples) > 5)


def test_wrong_protocol_version_is_a_clear_error(rig_factory):
    rig = rig_factory(protocol_version=2)
    res = rig.worker.connect()
    assert not res.ok
    assert 'protocol version mismatch' in res.reason
    assert 'version 2' in res.reason and 'version 1' in res.reason
    assert not rig.worker.transport.is_open


def test_wrong_port_and_permission_reasons(tmpdir_path):
    w = LinkWorker(WorkerConfig(path=os.path.join(tmpdir_path, 'nope')),
                   TelemetryConverter(Calibration(), Geometry()))
    res = w.connect()
    assert not res.ok and 'does not exist' in res.reason
    w.destroy()
    err = open_error_reason('/dev/ttyACM0', PermissionError(13, 'Permission denied'))
    assert err.kind == 'permission' and 'dialout' in str(err)
    t = SerialTransport(os.path.join(tmpdir_path, 'nope'))
    with pytest.raises(TransportError):
        t.open()


def test_no_hello_times_out_with_reason(rig_factory):
    rig = rig_factory(boot_delay=30.0, worker_kw={'hello_timeout': 0.5})
    res = rig.worker.connect()
    assert not res.ok and 'no HELLO' in res.reason


def test_deactivate_waits_for_ack_and_reports_missing_ack(rig_factory):
    rig = rig_factory()
    assert rig.worker.connect().ok
    rig.worker.set_active(True)
    rig.worker.shift_command(P.ShiftMode.FORCE, 0.5)
    assert rig.wait(lambda: rig.emu.shift_mode == P.ShiftMode.FORCE)
    ok, reason = rig.worker.send_safe_and_wait(1.0)
    assert ok, reason
    assert rig.emu.shift_mode == P.ShiftMode.HOLD and rig.emu.pivot_dir == 0
    rig.emu.stall(1.0)
    ok, reason = rig.worker.send_safe_and_wait(0.2)
    assert not ok and 'not acknowledged' in reason


def test_stall_goes_stale_safe_then_recovers(rig_factory):
    rig = rig_factory()
    assert rig.worker.connect().ok
    rig.worker.set_active(True)
    rig.worker.shift_command(P.ShiftMode.FORCE, 0.5)
    assert rig.wait(lambda: rig.emu.shift_mode == P.ShiftMode.FORCE)
    rig.emu.stall(0.5)
    t0 = time.monotonic()
    assert rig.wait(lambda: rig.worker.monitor.state == LinkState.STALE, 2.0)
    assert time.monotonic() - t0 < 0.4        # 0.1 s stale timeout, generous margin
    n = len(rig.samples)
    time.sleep(0.2)
    assert len(rig.samples) == n              # nothing republished while stale
    assert rig.wait(lambda: rig.worker.monitor.state == LinkState.OK, 2.0)
    # the old FORCE command is not resumed after the outage: HOLD until a new one
    time.sleep(0.1)
    assert rig.emu.shift_mode == P.ShiftMode.HOLD
    rig.worker.shift_command(P.ShiftMode.FORCE, 0.3)
    assert rig.wait(lambda: rig.emu.force == pytest.approx(0.3, abs=1e-6))


def test_unplug_replug_reconnects_and_positions_continue(rig_factory):
    rig = rig_factory()
    assert rig.worker.connect().ok
    assert rig.wait(lambda: len(rig.samples) > 10)
    # (process-wide count: earlier tests' objects may still close theirs when collected,
    # so collect first and allow fewer, never more)
    gc.collect()
    fds = len(os.listdir('/proc/self/fd'))
    for k in range(3):
        rig.runner.unplug(0.2)
        assert rig.wait(lambda: rig.worker.monitor.state == LinkState.DISCONNECTED, 2.0)
        assert rig.wait(lambda: rig.worker.monitor.state == LinkState.OK, 5.0)
        time.sleep(0.05)
    snap = rig.worker.snapshot()
    assert snap['reconnects'] == 3 and snap['disconnects'] == 3 and snap['mcu_resets'] == 3
    gc.collect()
    assert len(os.listdir('/proc/self/fd')) <= fds     # three reopens leaked nothing
    # input angle continues across MCU reboots (counters restart at 0 on each boot)
    angles = [s.input_angle for s, _ in rig.samples]
    steps = [b - a for a, b in zip(angles, angles[1:])]
    assert min(steps) >= -1e-9 and max(steps) < 1.0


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
        assert t.read(0.5) == b'\x00abc\x00'
        port.close()                              # unplug
        with pytest.raises(TransportError) as exc:
            for _ in range(5):
                t.read(0.2)
                t.write(b'\x00x\x00')
        assert exc.value.kind == 'io'
        errors += 1
        t.close()
        with pytest.raises(TransportError) as exc:
            t.open()                              # link gone: a clear error, no leak
        assert exc.value.kind == 'not_found'
    assert errors == 100
    assert len(os.listdir('/proc/self/fd')) == before


def test_a_slow_but_complete_write_is_not_a_timeout(tmpdir_path):
    """A write that went out whole is no error, however long the writing thread waited
    for the CPU or the GIL (pyserial's own write timeout raised then and the driver
    dropped a healthy link on a loaded machine); bytes that cannot leave within the
    write timeout are an 'io' error."""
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
    assert got == b'\x00abc\x00' * 20
    # nobody reads the other end: the pty buffer fills and the rest times out
    t0 = time.monotonic()
    with pytest.raises(TransportError) as exc:
        for _ in range(1000):
            t.write(bytes(4096))
    assert exc.value.kind == 'io' and 'write timed out' in str(exc.value)
    assert time.monotonic() - t0 < 5.0
    t.close()
    port.close()


def test_encoder_crossing_int32_max_has_no_discontinuity(rig_factory):
    # 4000 counts/rev at 50 rad/s = 31831 counts/s: the input encoder crosses
    # 2^31-1 about 30 ms after boot
    rig = rig_factory(encoder_offset=2**31 - 1000)
    assert rig.worker.connect().ok
    assert rig.wait(lambda: len(rig.samples) > 60)
    raws = [t.input_counts for _, t in rig.samples]
    assert raws[0] > 0 and min(raws) < 0              # it did wrap
    angles = [s.input_angle for s, _ in rig.samples]
    times = [s.mcu_time for s, _ in rig.samples]
    for a0, a1, t0, t1 in zip(angles, angles[1:], times, times[1:]):
        assert (a1 - a0) == pytest.approx(50.0 * (t1 - t0), abs=3 * 2 * math.pi / 4000)
    assert all(abs(s.input_speed - 50.0) < 1.0 for s, _ in rig.samples[5:])


def test_other_threads_keep_running_while_the_io_thread_sees_a_stall_or_unplug(rig_factory):
    """Transport level: the I/O thread never holds the GIL while the port is silent or
    gone (select with a timeout, no busy loop, no blocking read), so a 50 Hz thread in
    the same process keeps its period. The driver node's own executor timer is tested in
    test_mcu_emulator_driver_node.py."""
    rig = rig_factory()
    assert rig.worker.connect().ok
    assert rig.wait(lambda: len(rig.samples) > 10)
    ticks = []
    states = []
    stop = threading.Event()

    def timer():
        nxt = time.monotonic()
        while not stop.is_set():
            nxt += 0.02
            time.sleep(max(0.0, nxt - time.monotonic()))
            ticks.append(time.monotonic())
            states.append(rig.worker.monitor.state)
    th = threading.Thread(target=timer)
    t0 = time.monotonic()
    th.start()
    try:
        rig.emu.stall(0.5)
        assert rig.wait(lambda: rig.worker.monitor.state == LinkState.STALE, 1.0)
        assert rig.wait(lambda: rig.worker.monitor.state == LinkState.OK, 2.0)
        rig.runner.unplug(0.5)
        assert rig.wait(lambda: rig.worker.monitor.state == LinkState.DISCONNECTED, 1.0)
        assert rig.wait(lambda: rig.worker.monitor.state == LinkState.OK, 5.0)
        time.sleep(0.1)
    finally:
        stop.set()
        th.join()
    elapsed = time.monotonic() - t0
    gaps = [b - a for a, b in zip(ticks, ticks[1:])]
    assert LinkState.STALE in states and LinkState.DISCONNECTED in states
    assert rig.worker.snapshot()['reconnects'] == 1
    assert max(gaps) < 0.25                     # a GIL-holding wait would give ~0.5 s
    assert len(ticks) >= 0.8 * elapsed / 0.02   # the loop catches up late ticks


def test_mcu_reset_with_late_hello_recovers_and_continues(rig_factory):
    rig = rig_factory()
    assert rig.worker.connect().ok
    assert rig.wait(lambda: len(rig.samples) > 10)
    rig.emu.reset(boot_delay=0.5)
    assert rig.wait(lambda: rig.worker.monitor.state == LinkState.STALE, 2.0)
    assert rig.wait(lambda: rig.worker.monitor.mcu_resets == 1
                    and rig.worker.monitor.state == LinkState.OK, 5.0)
    time.sleep(0.1)
    snap = rig.worker.snapshot()
    assert snap['frames_lost'] == 0 and snap['reconnects'] == 0, snap
    angles = [s.input_angle for s, _ in rig.samples]
    assert all(b - a >= -1e-9 for a, b in zip(angles, angles[1:]))


def test_a_repeated_hello_is_not_counted_as_a_lost_frame(rig_factory):
    """The MCU answers every HELLO_REQUEST with a HELLO, which takes a sequence number.
    A request sent while the link was stale can be answered after telemetry is back (a
    race a loaded machine widens: a suite run beside three busy loops counted a frame
    lost after an MCU reset); the repeated hello of the same boot must advance the
    receive sequence like any frame."""
    rig = rig_factory()
    assert rig.worker.connect().ok
    assert rig.wait(lambda: len(rig.samples) > 10)
    _, request = FrameEncoder().encode(P.HelloRequest())
    asked = rig.emu.rx['hello_request']         # the worker's own, while connecting
    for _ in range(3):
        with rig.runner._lock:               # between two telemetry frames
            rig.runner.port.write(rig.emu.receive(request, time.monotonic()))
        n = len(rig.samples)
        assert rig.wait(lambda: len(rig.samples) > n + 5)
    snap = rig.worker.snapshot()
    assert rig.emu.rx['hello_request'] == asked + 3
    assert snap['link_state'] == LinkState.OK.value and snap['mcu_resets'] == 0, snap
    assert snap['frames_lost'] == 0 and snap['sequence_gaps'] == 0, snap


def test_delayed_frames_are_not_lost(rig_factory):
    rig = rig_factory()
    assert rig.worker.connect().ok
    assert rig.wait(lambda: len(rig.samples) > 10)
    n0 = len(rig.samples)
    rig.emu.delay(0.05, 0.5)
    time.sleep(0.8)
    snap = rig.worker.snapshot()
    assert snap['frames_lost'] == 0 and snap['mcu_restarts'] == 0
    assert snap['crc_errors'] == 0 and snap['decode_errors'] == 0
    assert len(rig.samples) - n0 > 0.6 * RATE
