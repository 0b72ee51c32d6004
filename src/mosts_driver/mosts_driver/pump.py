"""
Moves bytes between the serial port and the link engine, without ever waiting.

No rclpy, no threads: the driver node calls :meth:`LinkPump.service` from its
CONTROL_RATE timer (tests call it in a loop). Each call reads every byte the port has,
feeds the engine, writes what the engine wants to send, and turns a failing read or
write into a closed port that the engine reopens with its backoff. Commands are framed
by the engine and written at once (:meth:`shift_command`, :meth:`pivot_command`).
"""
from __future__ import annotations

from .engine import LinkEngine, Step
from .transport import SerialTransport, TransportError

__all__ = ['LinkPump']


class LinkPump:
    def __init__(self, engine: LinkEngine, transport: SerialTransport,
                 read_limit: int = 65536):
        self.engine = engine
        self.transport = transport
        self.read_limit = read_limit
        self.tx_errors = 0
        self.rx_errors = 0

    def open(self, now: float) -> TransportError | None:  # noqa: A003 - public API name
        """Open the port (configure); the error, with its reason, if it cannot be."""
        try:
            self.transport.open()
        except TransportError as exc:
            return exc
        self.engine.opened(now)
        return None

    def close(self) -> None:
        self.transport.close()
        self.engine.close()

    def service(self, now: float) -> Step:
        """One tick: reopen when due, read, feed, write -> (samples, bytes sent, events)."""
        t, e = self.transport, self.engine
        samples: list = []
        out = b''
        if not t.is_open:
            if e.reopen_due(now):
                try:
                    t.open()
                except TransportError as exc:
                    e.open_failed(now, exc.reason)
                else:
                    e.opened(now)
        if t.is_open:
            try:
                data = t.read_available(self.read_limit)
            except TransportError as exc:
                self.rx_errors += 1
                self._lost(now, exc)
            else:
                samples = e.receive(now, data)
                out = e.poll(now)
                self.send(now, out)
        return Step(samples, out, e.take_events())

    def send(self, now: float, data: bytes) -> None:
        """Write ``data`` (or what is still queued) without waiting."""
        t = self.transport
        if not t.is_open:
            return
        try:
            t.write(data, now)
        except TransportError as exc:
            self.tx_errors += 1
            self._lost(now, exc)

    def activate(self, now: float) -> None:
        self.send(now, self.engine.activate(now))

    def deactivate(self, now: float) -> None:
        self.send(now, self.engine.deactivate(now))

    def shift_command(self, now: float, mode: int, force: float) -> str | None:
        data, reason = self.engine.shift_command(now, mode, force)
        self.send(now, data)
        return reason

    def pivot_command(self, now: float, direction: int) -> str | None:
        data, reason = self.engine.pivot_command(now, direction)
        self.send(now, data)
        return reason

    def snapshot(self, now: float) -> dict:
        d = self.engine.snapshot(now)
        d.update(tx_errors=self.tx_errors, rx_errors=self.rx_errors,
                 tx_pending=self.transport.pending)
        return d

    def _lost(self, now: float, exc: TransportError) -> None:
        self.transport.close()
        self.engine.lost(now, exc.reason)
