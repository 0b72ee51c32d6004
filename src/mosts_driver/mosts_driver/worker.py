"""The driver's I/O thread: owns the port, the codec and the link state machines.

No rclpy here. The node gives it commands (thread-safe setters that only store the
value and wake the thread through a self-pipe) and receives Samples and events through
callbacks that run in this thread. Executor callbacks never touch the port.

Loop: select() on the port and the wake pipe (<= ``poll_period``) -> decode -> handle
frames -> staleness check -> send due frames (commands, heartbeat, hello requests).
A failing read or write closes the port, latches the safe command state, and reopens
the configured path with exponential backoff (50 ms .. 1 s); after a reopen the MCU must
announce itself with a HELLO before telemetry counts as fresh.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from . import protocol as P
from .codec import FrameDecoder, FrameEncoder, SequenceTracker
from .conversion import Sample, TelemetryConverter
from .link import Backoff, CommandGate, LinkMonitor, LinkState
from .transport import SerialTransport, TransportError

__all__ = ['WorkerConfig', 'LinkWorker', 'ConnectResult']


@dataclass
class WorkerConfig:
    path: str = '/tmp/mosts_mcu'
    baudrate: int = 921600
    hello_timeout: float = 5.0          # configure waits this long for the MCU hello
    hello_request_period: float = 0.25
    stale_periods: float = 3.0
    min_stale_timeout: float = 0.02
    command_timeout: float = P.COMMAND_TIMEOUT
    command_refresh_period: float = 0.02   # re-send the current command at 50 Hz
    heartbeat_period: float = 0.1
    backoff_initial: float = 0.05
    backoff_max: float = 1.0
    poll_period: float = 0.002
    shifting_force_max: float = 5.0


@dataclass
class ConnectResult:
    ok: bool
    reason: str
    hello: P.Hello | None = None


@dataclass
class Counters:
    sequence_gaps: int = 0        # gap events
    frames_lost: int = 0          # frames missing from the MCU's sequence
    acks: int = 0
    nacks: int = 0
    unexpected: int = 0           # valid frames of a type the host does not take
    tx_frames: int = 0
    tx_errors: int = 0
    disconnects: int = 0
    extra: dict = field(default_factory=dict)


class LinkWorker:
    def __init__(self, config: WorkerConfig, converter: TelemetryConverter,
                 on_sample: Callable[[Sample, P.Telemetry], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 transport: SerialTransport | None = None):
        self.cfg = config
        self.converter = converter
        self._on_sample_cb = on_sample or (lambda s, t: None)
        self._on_event_cb = on_event or (lambda level, text: None)
        self.callback_errors = 0
        self.last_callback_error = ''
        self.clock = clock
        self.transport = transport or SerialTransport(config.path, config.baudrate)
        self.decoder = FrameDecoder()
        self.encoder = FrameEncoder()
        self.rx_seq = SequenceTracker()
        self.monitor = LinkMonitor(config.stale_periods, config.min_stale_timeout)
        self.gate = CommandGate(config.command_timeout, config.shifting_force_max)
        self.backoff = Backoff(config.backoff_initial, config.backoff_max)
        self.counters = Counters()
        self.active = False
        self._lock = threading.RLock()
        self._acked = threading.Condition(self._lock)
        self._ack_results: dict = {}
        self._ack_wanted: dict = {}        # kind -> requested
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._dirty = False           # send both commands now (state change)
        self._dirty_shift = False     # a new shift command to forward
        self._dirty_pivot = False
        self._next = {'cmd': 0.0, 'hb': 0.0, 'hello_req': 0.0, 'reopen': 0.0}
        self._first = threading.Event()
        self._first_result: ConnectResult | None = None
        self.last_faults = 0

    # ---- called from the node (any thread) ---------------------------------------
    def connect(self) -> ConnectResult:
        """Open the port and wait for a matching HELLO (configure). Never raises."""
        now = self.clock()
        try:
            self.transport.open()
        except TransportError as exc:
            self.monitor.on_close(now, exc.reason)
            return ConnectResult(False, exc.reason)
        with self._lock:
            self.decoder.reset()
            self.rx_seq.reset()
            self.monitor.on_open(now)
            self._next['hello_req'] = 0.0
        self._stop.clear()
        self._first.clear()
        self._first_result = None
        self._thread = threading.Thread(target=self._run, name='mosts_driver_io', daemon=True)
        self._thread.start()
        if not self._first.wait(self.cfg.hello_timeout):
            self.close()
            return ConnectResult(False, f'no HELLO from the MCU on {self.cfg.path} within '
                                        f'{self.cfg.hello_timeout:g} s (MCU powered, flashed, '
                                        'right port and baud rate?)')
        res = self._first_result
        if not res.ok:
            self.close()
        return res

    def close(self) -> None:
        self._stop.set()
        self._wake()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(2.0)
        self.transport.close()
        with self._lock:
            self.monitor.on_closed_by_user()

    def destroy(self) -> None:
        self.close()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_r = self._wake_w = -1

    def set_active(self, active: bool) -> None:
        with self._lock:
            self.active = active
            self._dirty = True
        self._wake()

    def shift_command(self, mode: int, force: float) -> str | None:
        with self._lock:
            r = self.gate.on_shift(self.clock(), mode, force)
            self._dirty_shift = True
        self._wake()
        return r

    def pivot_command(self, direction: int) -> str | None:
        with self._lock:
            r = self.gate.on_pivot(self.clock(), direction)
            self._dirty_pivot = True
        self._wake()
        return r

    def send_safe_and_wait(self, timeout: float) -> tuple:
        """Deactivate: send HOLD + pivot OFF with ack requests; wait for both acks.
        Returns (ok, reason)."""
        with self._lock:
            self.active = False
            self._ack_results.clear()
            self._ack_wanted = {'shift': None, 'pivot': None}
            self._dirty = True
        self._wake()
        deadline = self.clock() + timeout
        with self._acked:
            while True:
                if all(k in self._ack_results for k in ('shift', 'pivot')):
                    bad = [k for k, r in self._ack_results.items() if r != P.AckResult.OK]
                    self._ack_wanted = {}
                    if bad:
                        return False, f'MCU refused the safe command ({", ".join(bad)})'
                    return True, 'safe command acknowledged'
                left = deadline - self.clock()
                if left <= 0 or self._stop.is_set():
                    self._ack_wanted = {}
                    return False, (f'safe command not acknowledged within {timeout:g} s '
                                   '(the MCU watchdog holds the variator after 200 ms)')
                self._acked.wait(min(left, 0.05))

    def snapshot(self) -> dict:
        now = self.clock()
        with self._lock:
            m = self.monitor
            d = dict(self.decoder.stats.as_dict())
            d.update(link_state=m.state.value, link_reason=m.reason,
                     age=m.age(now), sequence_gaps=self.rx_seq.gaps,
                     frames_lost=self.rx_seq.missing, mcu_restarts=self.rx_seq.restarts,
                     reconnects=m.reconnects, stale_events=m.stale_events,
                     mcu_resets=m.mcu_resets, disconnects=self.counters.disconnects,
                     tx_frames=self.counters.tx_frames, tx_errors=self.counters.tx_errors,
                     acks=self.counters.acks, nacks=self.counters.nacks,
                     commands_rejected=self.gate.rejected,
                     last_rejection=self.gate.last_rejection,
                     last_decode_error=self.decoder.last_error,
                     stale_timeout=m.stale_timeout,
                     firmware_version=(m.hello.firmware_version if m.hello else None),
                     active=self.active, mcu_faults=self.last_faults,
                     callback_errors=self.callback_errors,
                     last_callback_error=self.last_callback_error)
        return d

    # ---- the thread ----------------------------------------------------------------
    def on_sample(self, sample, telemetry) -> None:
        try:
            self._on_sample_cb(sample, telemetry)
        except Exception as exc:  # noqa: BLE001 - a consumer bug must not drop the link
            self.callback_errors += 1
            self.last_callback_error = f'{type(exc).__name__}: {exc}'

    def on_event(self, level: str, text: str) -> None:
        try:
            self._on_event_cb(level, text)
        except Exception as exc:  # noqa: BLE001
            self.callback_errors += 1
            self.last_callback_error = f'{type(exc).__name__}: {exc}'

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b'x')
        except (BlockingIOError, OSError):
            pass

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 512):
                pass
        except (BlockingIOError, OSError):
            pass

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if self.transport.is_open:
                    self._service()
                else:
                    self._reopen()
            except TransportError as exc:
                self._lost(exc.reason)
            except Exception as exc:  # noqa: BLE001 - the I/O thread must never die
                self.on_event('error', f'I/O thread: unexpected {type(exc).__name__}: {exc}')
                self._lost(f'internal error: {exc}')
        self._drain_wake()

    def _service(self) -> None:
        data = self.transport.read(self.cfg.poll_period, self._wake_r)
        self._drain_wake()
        now = self.clock()
        frames = self.decoder.feed(data) if data else []
        for f in frames:
            self._handle(f, now)
        with self._lock:
            before = self.monitor.state
            state = self.monitor.check(now)
            if state == LinkState.STALE and before != LinkState.STALE:
                self.gate.latch_safe(now)
                self._dirty = True
                self.on_event('error', self.monitor.reason)
        self._send_due(now)

    def _handle(self, f, now: float) -> None:
        msg = f.message
        with self._lock:
            if isinstance(msg, P.Hello):
                prev = self.monitor.hello
                if (self.monitor.state in (LinkState.OK, LinkState.STALE) and prev is not None
                        and msg.boot_id == prev.boot_id and f.version == prev.protocol_version):
                    # a repeated hello of the same boot (the answer to a request sent
                    # while stale): it took a sequence number like any frame
                    self.rx_seq.update(f.seq)
                    return
                err = self.monitor.on_hello(now, msg, f.version)
                self.rx_seq.reset()
                self.rx_seq.update(f.seq)
                if err:
                    self.gate.latch_safe(now)
                    self._signal_first(ConnectResult(False, err, msg))
                    self.on_event('error', err)
                    return
                if prev is not None and prev.boot_id != msg.boot_id:
                    self.converter.mcu_reset()
                    self.gate.latch_safe(now)
                    self.on_event('warn', f'MCU rebooted (boot id 0x{msg.boot_id:08x}); '
                                          'counters re-seeded, positions continue')
                self._dirty = True
                self._signal_first(ConnectResult(True, 'MCU hello: protocol version '
                                                 f'{msg.protocol_version}, firmware '
                                                 f'{msg.firmware_version >> 8}.'
                                                 f'{msg.firmware_version & 0xFF}, telemetry '
                                                 f'period {msg.telemetry_period_us} us', msg))
                return
            if self.monitor.state not in (LinkState.OK, LinkState.STALE):
                return    # before the hello (or after a mismatch) nothing counts
            self.rx_seq.update(f.seq)
            if isinstance(msg, P.Telemetry):
                self.last_faults = msg.faults
                was_stale = self.monitor.state == LinkState.STALE
                self.monitor.on_telemetry(now)
                if was_stale:
                    self.on_event('info', 'telemetry fresh again')
            elif isinstance(msg, P.Ack):
                self._on_ack(msg)
                return
            else:
                self.counters.unexpected += 1
                return
        sample = self.converter.convert(msg, now)
        self.on_sample(sample, msg)

    def _on_ack(self, ack: P.Ack) -> None:
        if ack.result == P.AckResult.OK:
            self.counters.acks += 1
        else:
            self.counters.nacks += 1
        for kind, seq in self._ack_wanted.items():
            if seq is not None and seq == ack.acked_sequence:
                self._ack_results[kind] = ack.result
                self._acked.notify_all()

    def _signal_first(self, res: ConnectResult) -> None:
        if not self._first.is_set():
            self._first_result = res
            self._first.set()

    def _write(self, msg) -> int:
        seq, data = self.encoder.encode(msg)
        try:
            self.transport.write(data)
        except TransportError:
            self.counters.tx_errors += 1
            raise
        self.counters.tx_frames += 1
        return seq

    def _send_due(self, now: float) -> None:
        with self._lock:
            st = self.monitor.state
            if st == LinkState.WAITING_HELLO:
                if now >= self._next['hello_req']:
                    self._next['hello_req'] = now + self.cfg.hello_request_period
                    self._write(P.HelloRequest())
                return
            if st not in (LinkState.OK, LinkState.STALE):
                return
            want = self._ack_wanted
            if want and (want.get('shift') is None or want.get('pivot') is None):
                # deactivate: the safe command with ack requests (once per request)
                if want.get('shift') is None:
                    want['shift'] = self._write(P.ShiftCommand(P.ShiftMode.HOLD, 0.0,
                                                               P.FLAG_ACK_REQUEST))
                if want.get('pivot') is None:
                    want['pivot'] = self._write(P.PivotCommand(P.PivotDirection.OFF,
                                                               P.FLAG_ACK_REQUEST))
                self._next['cmd'] = now + self.cfg.command_refresh_period
                self._dirty = False
            periodic = now >= self._next['cmd']
            fresh = self.monitor.fresh
            if self._dirty or self._dirty_shift or (periodic and self.active):
                s = self.gate.shift_output(now, self.active, fresh)
                self._write(P.ShiftCommand(s.mode, s.force))
            if self._dirty or self._dirty_pivot or (periodic and self.active):
                self._write(P.PivotCommand(self.gate.pivot_output(now, self.active, fresh)))
            self._dirty = self._dirty_shift = self._dirty_pivot = False
            if periodic:
                self._next['cmd'] = now + self.cfg.command_refresh_period
            if now >= self._next['hb']:
                self._next['hb'] = now + self.cfg.heartbeat_period
                self._write(P.Heartbeat())

    def _lost(self, reason: str) -> None:
        now = self.clock()
        self.transport.close()
        with self._lock:
            self.counters.disconnects += 1
            self.gate.latch_safe(now)
            self.monitor.on_close(now, f'link lost: {reason}')
            self.decoder.reset()
            self._next['reopen'] = now + self.backoff.next()
        self.on_event('error', f'link lost: {reason}; reconnecting')

    def _reopen(self) -> None:
        now = self.clock()
        wait = self._next['reopen'] - now
        if wait > 0:
            self._stop.wait(min(wait, 0.05))
            return
        try:
            self.transport.open()
        except TransportError as exc:
            with self._lock:
                self.monitor.reason = f'reconnecting: {exc.reason}'
                self._next['reopen'] = self.clock() + self.backoff.next()
            return
        with self._lock:
            self.decoder.reset()
            self.rx_seq.reset()
            self.monitor.on_open(self.clock())
            self._next['hello_req'] = 0.0
            self.backoff.reset()
        self.on_event('info', f'reopened {self.cfg.path}, waiting for the MCU hello')
