"""
Pure state machines of the driver's link (no rclpy, no I/O, explicit clock).

* :class:`LinkMonitor`  - link state and telemetry staleness (no frame for
  ``stale_periods`` telemetry periods -> STALE).
* :class:`CommandGate`  - what the driver may send to the MCU: the last ROS command
  while it is fresh (``command_timeout`` for the shift, ``pivot_command_timeout`` for
  the pivot switch), valid and the link is healthy; otherwise the
  safe action (shift HOLD, pivot OFF).
* :class:`Backoff`      - delays doubling up to a maximum (the reconnect: 50 ms to 1 s;
  the driver's autostart retry: 0.5 s to 5 s).

Every method takes ``now`` (seconds, monotonic) so tests drive them with a fake clock.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
import math

from . import protocol as P

__all__ = ['LinkState', 'LinkMonitor', 'CommandGate', 'Backoff', 'ShiftOutput']


class LinkState(str, Enum):
    CLOSED = 'closed'                    # not configured
    DISCONNECTED = 'disconnected'        # port lost, reconnecting
    WAITING_HELLO = 'waiting_hello'      # port open, MCU not yet announced
    OK = 'ok'                            # fresh telemetry
    STALE = 'stale'                      # no telemetry for stale_periods periods
    VERSION_MISMATCH = 'version_mismatch'


class LinkMonitor:
    def __init__(self, stale_periods: float = 3.0, min_stale_timeout: float = 0.0,
                 expected_version: int = P.PROTOCOL_VERSION):
        if not (math.isfinite(stale_periods) and stale_periods > 0):
            raise ValueError('stale_periods must be > 0')
        self.stale_periods = stale_periods
        self.min_stale_timeout = min_stale_timeout
        self.expected_version = expected_version
        self.state = LinkState.CLOSED
        self.period: float | None = None
        self.hello: P.Hello | None = None
        self.last_frame_time: float | None = None
        self.stale_since: float | None = None
        self.waiting_since: float | None = None     # port opened, no hello yet
        self.reason = 'not configured'
        self.reconnects = 0
        self.stale_events = 0
        self.mcu_resets = 0
        self._opened_once = False

    @property
    def stale_timeout(self) -> float:
        if self.period is None:
            return math.inf
        return max(self.stale_periods * self.period, self.min_stale_timeout)

    def on_open(self, now: float, path: str = 'the port') -> None:
        if self._opened_once:
            self.reconnects += 1
        self._opened_once = True
        self.state = LinkState.WAITING_HELLO
        self.reason = f'waiting for the MCU hello on {path}'
        self.waiting_since = now
        self.last_frame_time = None

    def on_close(self, now: float, reason: str) -> None:
        self.state = LinkState.DISCONNECTED
        self.reason = reason
        self.last_frame_time = None

    def on_closed_by_user(self) -> None:
        self.state = LinkState.CLOSED
        self.reason = 'not configured'
        self.last_frame_time = None
        self._opened_once = False

    def on_hello(self, now: float, hello: P.Hello, header_version: int) -> str | None:
        """Return an error text on a version mismatch (the link is then unusable)."""
        version = hello.protocol_version if hello.protocol_version else header_version
        if version != self.expected_version or header_version != self.expected_version:
            self.state = LinkState.VERSION_MISMATCH
            self.reason = (f'protocol version mismatch: the MCU firmware speaks version '
                           f'{version}, this driver speaks version {self.expected_version}; '
                           f'flash matching firmware or update mosts_driver')
            return self.reason
        if hello.telemetry_period_us <= 0:
            self.state = LinkState.VERSION_MISMATCH
            self.reason = 'MCU hello announces a telemetry period of 0 us'
            return self.reason
        if self.hello is not None and hello.boot_id != self.hello.boot_id:
            self.mcu_resets += 1
        self.hello = hello
        self.period = hello.telemetry_period_us * 1e-6
        self.last_frame_time = now
        self.state = LinkState.OK
        self.reason = 'telemetry fresh'
        return None

    def on_telemetry(self, now: float) -> None:
        if self.state in (LinkState.OK, LinkState.STALE):
            self.last_frame_time = now
            if self.state == LinkState.STALE:
                self.state = LinkState.OK
                self.reason = 'telemetry fresh again'
                self.stale_since = None

    def check(self, now: float) -> LinkState:
        """Evaluate staleness at ``now``; returns the (possibly new) state."""
        if self.state == LinkState.OK and self.last_frame_time is not None:
            if now - self.last_frame_time > self.stale_timeout:
                self.state = LinkState.STALE
                self.stale_since = now
                self.stale_events += 1
                self.reason = (f'no telemetry for {now - self.last_frame_time:.3f} s '
                               f'(> {self.stale_periods:g} periods)')
        return self.state

    def age(self, now: float) -> float:
        return math.inf if self.last_frame_time is None else now - self.last_frame_time

    @property
    def fresh(self) -> bool:
        return self.state == LinkState.OK


@dataclass(frozen=True)
class ShiftOutput:
    mode: int            # protocol.ShiftMode
    force: float         # [N], 0.0 in HOLD
    reason: str


class CommandGate:
    """Decides the command the MCU gets; nothing unsafe passes."""

    def __init__(self, command_timeout: float = P.SHIFT_COMMAND_TIMEOUT,
                 shifting_force_max: float = 5.0,
                 pivot_command_timeout: float = P.PIVOT_COMMAND_TIMEOUT):
        self.command_timeout = command_timeout
        self.pivot_command_timeout = pivot_command_timeout
        self.shifting_force_max = shifting_force_max
        self._shift: tuple | None = None      # (t, mode, force)
        self._pivot: tuple | None = None      # (t, direction)
        self._safe_after = -math.inf
        self.rejected = 0
        self.last_rejection = ''

    def latch_safe(self, now: float) -> None:
        """Link lost or stale: forget the commands; only ones received later count."""
        self._safe_after = now
        self._shift = None
        self._pivot = None

    def on_shift(self, now: float, mode: int, force: float) -> str | None:
        """Store a ROS ShiftCommand; returns a rejection reason (stored as HOLD)."""
        reason = None
        if mode == P.ShiftMode.HOLD:
            self._shift = (now, P.ShiftMode.HOLD, 0.0)
            return None
        if mode != P.ShiftMode.FORCE:
            reason = f'unknown shift mode {mode}'
        elif not (isinstance(force, (int, float)) and math.isfinite(force)):
            reason = f'shifting_force {force!r} is not finite'
        elif abs(force) > self.shifting_force_max:
            reason = (f'shifting_force {force:.3f} N beyond '
                      f'scvt.shifting_force_max {self.shifting_force_max:g} N')
        if reason:
            self.rejected += 1
            self.last_rejection = reason
            self._shift = (now, P.ShiftMode.HOLD, 0.0)
            return reason
        self._shift = (now, P.ShiftMode.FORCE, float(force))
        return None

    def on_pivot(self, now: float, direction: int) -> str | None:
        if direction not in (-1, 0, 1):
            self.rejected += 1
            self.last_rejection = f'unknown pivot direction {direction}'
            self._pivot = (now, P.PivotDirection.OFF)
            return self.last_rejection
        self._pivot = (now, int(direction))
        return None

    def shift_output(self, now: float, active: bool, link_fresh: bool) -> ShiftOutput:
        if not active:
            return ShiftOutput(P.ShiftMode.HOLD, 0.0, 'inactive')
        if not link_fresh:
            return ShiftOutput(P.ShiftMode.HOLD, 0.0, 'telemetry not fresh')
        if self._shift is None or self._shift[0] < self._safe_after:
            return ShiftOutput(P.ShiftMode.HOLD, 0.0, 'no shift command')
        t, mode, force = self._shift
        if now - t > self.command_timeout:
            return ShiftOutput(P.ShiftMode.HOLD, 0.0, 'shift command timed out')
        return ShiftOutput(mode, force, 'command')

    def pivot_output(self, now: float, active: bool, link_fresh: bool) -> int:
        if not (active and link_fresh) or self._pivot is None \
                or self._pivot[0] < self._safe_after \
                or now - self._pivot[0] > self.pivot_command_timeout:
            return P.PivotDirection.OFF
        return self._pivot[1]


class Backoff:

    def __init__(self, initial: float = 0.05, maximum: float = 1.0):
        if not 0 < initial <= maximum:
            raise ValueError('0 < initial <= maximum required')
        self.initial, self.maximum = initial, maximum
        self._next = initial

    def reset(self) -> None:
        self._next = self.initial

    def next(self) -> float:  # noqa: A003 - public API name
        d = self._next
        self._next = min(self.maximum, self._next * 2.0)
        return d
