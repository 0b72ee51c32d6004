"""
The driver's link engine: protocol, link state machines and commands, sans I/O.

Pure Python: no rclpy, no threads, no port, no clock of its own (every method takes
``now``, monotonic seconds). Bytes read from the port go in, samples and events come
out; what the MCU must get comes out as bytes for the caller to write:

    engine.opened(now)                       # the caller opened the port
    samples = engine.receive(now, data)      # bytes read -> Samples (after the HELLO)
    out = engine.poll(now)                   # staleness, hello requests, refreshes, heartbeat
    out, reason = engine.shift_command(now, mode, force)   # stored, validated, framed
    engine.lost(now, reason)                 # a read or write failed: the caller closed it
    engine.reopen_due(now) -> bool           # time to try the port again (backoff)
    events = engine.take_events()            # [Event(level, text)] since the last call

Link rules (PROTOCOL.md, section 5): HELLO_REQUEST every ``hello_request_period`` until
a HELLO arrives (nothing counts before it); telemetry older than the stale timeout makes
the link STALE and latches the commands to HOLD / OFF until a newer ROS command; the
current command goes out at once and again every ``command_refresh_period`` while
active; a HEARTBEAT every ``heartbeat_period``; a new ``boot_id`` re-seeds the counters;
a lost port is retried with a backoff (50 ms doubling to 1 s). Deactivating frames the
safe command (HOLD, OFF) with ACK requests; its acknowledgement, or its absence after
``ack_timeout``, is an event.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from . import protocol as P
from .codec import FrameDecoder, FrameEncoder, SequenceTracker
from .conversion import TelemetryConverter
from .link import Backoff, CommandGate, LinkMonitor, LinkState

__all__ = ['LinkConfig', 'LinkEngine', 'Event', 'Step', 'link_status']

_UP = (LinkState.OK, LinkState.STALE)


@dataclass
class LinkConfig:
    path: str = '/tmp/mosts_mcu'        # the port's name, for the messages
    hello_timeout: float = 5.0          # waiting longer for the HELLO is an error
    hello_request_period: float = 0.25
    stale_periods: float = 3.0
    min_stale_timeout: float = 0.02
    command_timeout: float = P.SHIFT_COMMAND_TIMEOUT
    pivot_command_timeout: float = P.PIVOT_COMMAND_TIMEOUT
    command_refresh_period: float = 0.02   # the current command again at 50 Hz
    heartbeat_period: float = 0.1
    backoff_initial: float = 0.05
    backoff_max: float = 1.0
    ack_timeout: float = 0.5            # the safe command's ACKs are due within this
    shifting_force_max: float = 5.0


class Event(NamedTuple):
    level: str          # 'info' | 'warn' | 'error'
    text: str


class Step(NamedTuple):
    samples: list       # conversion.Sample, oldest first
    data: bytes         # to write to the port
    events: list        # Event


@dataclass
class Counters:
    acks: int = 0
    nacks: int = 0
    unexpected: int = 0           # valid frames of a type the host does not take
    tx_frames: int = 0
    disconnects: int = 0


class LinkEngine:

    def __init__(self, config: LinkConfig, converter: TelemetryConverter):
        self.cfg = config
        self.converter = converter
        self.decoder = FrameDecoder()
        self.encoder = FrameEncoder()
        self.rx_seq = SequenceTracker()
        self.monitor = LinkMonitor(config.stale_periods, config.min_stale_timeout)
        self.gate = CommandGate(config.command_timeout, config.shifting_force_max,
                                config.pivot_command_timeout)
        self.backoff = Backoff(config.backoff_initial, config.backoff_max)
        self.counters = Counters()
        self.active = False
        self.last_faults = 0
        self._events: list = []
        self._dirty = False           # send both commands at the next poll
        self._next_cmd = self._next_hb = self._next_hello = 0.0
        self._reopen_at: float | None = None
        self._hello_overdue = False
        self._safe: dict | None = None   # the safe command awaiting its ACKs

    # ---- the port (the caller does the I/O and reports it) ---------------------------
    @property
    def state(self) -> LinkState:
        return self.monitor.state

    def opened(self, now: float) -> None:
        """Wait for a HELLO (requested at once): the port is open."""
        reopened = self._reopen_at is not None
        self.decoder.reset()
        self.rx_seq.reset()
        self.monitor.on_open(now, self.cfg.path)
        self._next_hello = now
        self._hello_overdue = False
        self._reopen_at = None
        self.backoff.reset()
        if reopened:
            self._event('info', f'reopened {self.cfg.path}, waiting for the MCU hello')

    def lost(self, now: float, reason: str) -> None:
        """
        Go to the safe state and reopen after the next backoff delay.

        A read or write failed and the caller closed the port.
        """
        self.counters.disconnects += 1
        self.gate.latch_safe(now)
        self._safe = None
        self.decoder.reset()
        delay = self.backoff.next()
        self._reopen_at = now + delay
        self.monitor.on_close(now, f'link lost: {reason}; reconnecting')
        self._event('error', f'link lost: {reason}; reconnecting in {delay:g} s')

    def open_failed(self, now: float, reason: str) -> None:
        """Schedule the next reopen after a longer delay: a reopen attempt failed."""
        delay = self.backoff.next()
        self._reopen_at = now + delay
        self.monitor.reason = f'reconnecting: {reason}; next attempt in {delay:g} s'

    def reopen_due(self, now: float) -> bool:
        return (self.monitor.state == LinkState.DISCONNECTED and self._reopen_at is not None
                and now >= self._reopen_at)

    def close(self) -> None:
        """Take the link down: the user closed it (cleanup)."""
        self.active = False
        self._safe = None
        self._reopen_at = None
        self.monitor.on_closed_by_user()

    # ---- data ------------------------------------------------------------------------
    def step(self, now: float, data: bytes) -> Step:
        """receive, then poll: one tick of the link."""
        samples = self.receive(now, data)
        return Step(samples, self.poll(now), self.take_events())

    def receive(self, now: float, data: bytes) -> list:
        """Bytes read from the port -> the telemetry Samples they complete."""
        samples = []
        if not data:
            return samples
        for f in self.decoder.feed(data):
            s = self._handle(f, now)
            if s is not None:
                samples.append(s)
        return samples

    def poll(self, now: float) -> bytes:
        """Return what is due at ``now``: hello requests, commands, heartbeat."""
        st = self.monitor.state
        if st == LinkState.WAITING_HELLO:
            self._check_hello_timeout(now)
            if now >= self._next_hello:
                self._next_hello = now + self.cfg.hello_request_period
                return self._frame(P.HelloRequest())
            return b''
        if st not in _UP:
            return b''
        if self.monitor.check(now) == LinkState.STALE and st != LinkState.STALE:
            self.gate.latch_safe(now)
            self._dirty = True
            self._event('error', self.monitor.reason)
        if self._safe is not None and now > self._safe['deadline']:
            self._safe = None
            self._event('error', f'safe command not acknowledged within '
                                 f'{self.cfg.ack_timeout:g} s (the MCU watchdog holds the '
                                 f'variator after {P.SHIFT_COMMAND_TIMEOUT * 1e3:g} ms)')
        out = bytearray()
        if self._dirty or (self.active and now >= self._next_cmd):
            out += self._frame_shift(now) + self._frame_pivot(now)
            self._dirty = False
            self._next_cmd = now + self.cfg.command_refresh_period
        if now >= self._next_hb:
            self._next_hb = now + self.cfg.heartbeat_period
            out += self._frame(P.Heartbeat())
        return bytes(out)

    def take_events(self) -> list:
        ev, self._events = self._events, []
        return ev

    # ---- commands ----------------------------------------------------------------------
    def activate(self, now: float) -> bytes:
        """Let the ROS commands through; the current (safe) command goes out at once."""
        self.active = True
        self._dirty = True
        return self.poll(now)

    def deactivate(self, now: float) -> bytes:
        """No more commands: the safe command (HOLD, OFF) with ACK requests."""
        self.active = False
        self._dirty = False
        if self.monitor.state not in _UP:
            self._safe = None
            self._event('warn', f'safe command not sent: link {self.monitor.state.value} '
                                f'(the MCU watchdog holds the variator after '
                                f'{P.SHIFT_COMMAND_TIMEOUT * 1e3:g} ms)')
            return b''
        seq_s, shift = self._encode(P.ShiftCommand(P.ShiftMode.HOLD, 0.0, P.FLAG_ACK_REQUEST))
        seq_p, pivot = self._encode(P.PivotCommand(P.PivotDirection.OFF, P.FLAG_ACK_REQUEST))
        self._safe = {'shift': seq_s, 'pivot': seq_p, 'results': {},
                      'deadline': now + self.cfg.ack_timeout}
        self._next_cmd = now + self.cfg.command_refresh_period
        return shift + pivot

    @property
    def safe_pending(self) -> bool:
        """Return True while the safe command awaits its acknowledgement."""
        return self._safe is not None

    def shift_command(self, now: float, mode: int, force: float) -> tuple:
        """
        Store a ROS shift command -> (bytes to write now, rejection reason or None).

        A refused command is stored, and sent, as HOLD.
        """
        reason = self.gate.on_shift(now, mode, force)
        return (self._frame_shift(now) if self.monitor.state in _UP else b''), reason

    def pivot_command(self, now: float, direction: int) -> tuple:
        """Store a ROS pivot command -> (bytes to write now, rejection reason or None)."""
        reason = self.gate.on_pivot(now, direction)
        return (self._frame_pivot(now) if self.monitor.state in _UP else b''), reason

    # ---- state -------------------------------------------------------------------------
    @property
    def hello_overdue(self) -> bool:
        return self.monitor.state == LinkState.WAITING_HELLO and self._hello_overdue

    def snapshot(self, now: float) -> dict:
        m, c = self.monitor, self.counters
        d = dict(self.decoder.stats.as_dict())
        d.update(link_state=m.state.value, link_reason=m.reason, age=m.age(now),
                 sequence_gaps=self.rx_seq.gaps, frames_lost=self.rx_seq.missing,
                 mcu_restarts=self.rx_seq.restarts, reconnects=m.reconnects,
                 stale_events=m.stale_events, mcu_resets=m.mcu_resets,
                 disconnects=c.disconnects, tx_frames=c.tx_frames, acks=c.acks,
                 nacks=c.nacks, unexpected=c.unexpected,
                 commands_rejected=self.gate.rejected,
                 last_rejection=self.gate.last_rejection,
                 last_decode_error=self.decoder.last_error, stale_timeout=m.stale_timeout,
                 firmware_version=(m.hello.firmware_version if m.hello else None),
                 active=self.active, mcu_faults=self.last_faults,
                 hello_overdue=self.hello_overdue)
        return d

    # ---- internals ---------------------------------------------------------------------
    def _event(self, level: str, text: str) -> None:
        self._events.append(Event(level, text))

    def _encode(self, msg) -> tuple:
        self.counters.tx_frames += 1
        return self.encoder.encode(msg)

    def _frame(self, msg) -> bytes:
        return self._encode(msg)[1]

    def _frame_shift(self, now: float) -> bytes:
        s = self.gate.shift_output(now, self.active, self.monitor.fresh)
        return self._frame(P.ShiftCommand(s.mode, s.force))

    def _frame_pivot(self, now: float) -> bytes:
        return self._frame(P.PivotCommand(
            self.gate.pivot_output(now, self.active, self.monitor.fresh)))

    def _check_hello_timeout(self, now: float) -> None:
        m = self.monitor
        if self._hello_overdue or m.waiting_since is None:
            return
        if now - m.waiting_since > self.cfg.hello_timeout:
            self._hello_overdue = True
            m.reason = (f'waiting for the MCU hello on {self.cfg.path}: none for '
                        f'{self.cfg.hello_timeout:g} s (MCU powered, flashed, right port '
                        'and baud rate?)')
            self._event('error', f'no HELLO from the MCU on {self.cfg.path} within '
                                 f'{self.cfg.hello_timeout:g} s (MCU powered, flashed, right '
                                 'port and baud rate?); still asking')

    def _handle(self, f, now: float):
        msg, m = f.message, self.monitor
        if isinstance(msg, P.Hello):
            self._on_hello(f, msg, now)
            return None
        if m.state not in _UP:
            return None       # before the hello (or after a mismatch) nothing counts
        self.rx_seq.update(f.seq)
        if isinstance(msg, P.Ack):
            self._on_ack(msg)
            return None
        if not isinstance(msg, P.Telemetry):
            self.counters.unexpected += 1
            return None
        self.last_faults = msg.faults
        was_stale = m.state == LinkState.STALE
        m.on_telemetry(now)
        if was_stale:
            self._event('info', 'telemetry fresh again')
        return self.converter.convert(msg, now)

    def _on_hello(self, f, msg: P.Hello, now: float) -> None:
        m = self.monitor
        prev = m.hello
        if (m.state in _UP and prev is not None and msg.boot_id == prev.boot_id
                and f.version == prev.protocol_version):
            # a repeated hello of the same boot (the answer to a request sent while
            # stale): it took a sequence number like any frame
            self.rx_seq.update(f.seq)
            return
        if m.state not in _UP and m.state != LinkState.WAITING_HELLO:
            return            # closed, disconnected or mismatched: a stray frame
        err = m.on_hello(now, msg, f.version)
        self.rx_seq.reset()
        self.rx_seq.update(f.seq)
        if err:
            self.gate.latch_safe(now)
            self._event('error', err)
            return
        if prev is not None and prev.boot_id != msg.boot_id:
            self.converter.mcu_reset()
            self.gate.latch_safe(now)
            self._event('warn', f'MCU rebooted (boot id 0x{msg.boot_id:08x}); counters '
                                're-seeded, positions continue')
        self._dirty = True
        self._event('info', f'MCU hello on {self.cfg.path}: protocol version '
                            f'{msg.protocol_version}, firmware {msg.firmware_version >> 8}.'
                            f'{msg.firmware_version & 0xFF}, telemetry period '
                            f'{msg.telemetry_period_us} us')

    def _on_ack(self, ack: P.Ack) -> None:
        if ack.result == P.AckResult.OK:
            self.counters.acks += 1
        else:
            self.counters.nacks += 1
        safe = self._safe
        if safe is None:
            return
        for kind in ('shift', 'pivot'):
            if safe[kind] == ack.acked_sequence:
                safe['results'][kind] = ack.result
        if len(safe['results']) == 2:
            self._safe = None
            bad = [k for k, r in safe['results'].items() if r != P.AckResult.OK]
            if bad:
                self._event('error', f'MCU refused the safe command ({", ".join(bad)})')
            else:
                self._event('info', 'safe command acknowledged')


def link_status(snap: dict, active: bool) -> tuple:
    """(level 'ok' | 'warn' | 'error', message) of a configured link's snapshot."""
    state = snap['link_state']
    if state == LinkState.OK.value:
        level, text = 'ok', 'telemetry fresh' + ('' if active else ' (inactive)')
    elif state == LinkState.WAITING_HELLO.value:
        level, text = ('error' if snap['hello_overdue'] else 'warn'), snap['link_reason']
    else:
        level, text = 'error', snap['link_reason']
    if snap['mcu_faults'] and level != 'error':
        level, text = 'error', 'MCU faults: ' + P.Fault.describe(snap['mcu_faults'])
    return level, text
