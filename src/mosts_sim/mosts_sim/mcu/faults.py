"""
Fault injection of the emulated MCU.

What a bad cable, a noisy line or a hung firmware does to the byte stream (pure Python,
explicit clock).

Knobs: drop the next frames, flip one bit in each of the next frames, append garbage
bursts longer than any frame, hold every outgoing byte back for a while (order kept),
stall (the MCU hangs: no frames, bytes it receives are lost). Each knob is counted in
``injected`` as it takes effect, so a test can compare the host's counters exactly.
"""
from __future__ import annotations

from collections import deque
import random

from mosts_driver import protocol as P

__all__ = ['FaultInjector']


class FaultInjector:

    def __init__(self, rng: random.Random):
        self.rng = rng
        self.injected = {'dropped': 0, 'flipped': 0, 'garbage_bursts': 0, 'stalls': 0,
                         'resets': 0, 'unplugs': 0, 'delayed': 0}
        self._drop = 0
        self._flip = 0
        self._garbage: list = []          # lengths of the bursts still to send
        self._delay_s = 0.0
        self._delay_until = 0.0
        self._delayed: deque = deque()    # (release time, bytes)
        self.stall_until = 0.0

    # knobs ------------------------------------------------------------------------
    def drop(self, count: int = 1) -> None:
        self._drop += int(count)

    def flip(self, count: int = 1) -> None:
        self._flip += int(count)

    def garbage(self, count: int = 1, length: int = P.MAX_ENCODED_FRAME + 16) -> None:
        self._garbage += [int(length)] * int(count)

    def delay(self, seconds: float, duration: float, now: float) -> None:
        """Hold every outgoing byte back by ``seconds`` for ``duration`` (order kept)."""
        self._delay_s = float(seconds)
        self._delay_until = now + float(duration)

    def stall(self, seconds: float, now: float) -> None:
        self.stall_until = now + float(seconds)
        self.injected['stalls'] += 1

    # state ----------------------------------------------------------------------------
    def stalled(self, now: float) -> bool:
        return now < self.stall_until

    @property
    def pending_garbage(self) -> int:
        """Garbage bursts not yet sent."""
        return len(self._garbage)

    def next_release(self) -> float | None:
        """When the oldest held-back bytes go out (None: nothing held)."""
        return self._delayed[0][0] if self._delayed else None

    # the stream -------------------------------------------------------------------------
    def telemetry(self, frame: bytes) -> bytes:
        """
        Return what goes on the wire for one telemetry frame.

        Nothing (dropped), the frame with a bit flipped, or the frame followed by a garbage
        burst.
        """
        if self._drop > 0:
            self._drop -= 1
            self.injected['dropped'] += 1
            return b''
        if self._flip > 0:
            self._flip -= 1
            self.injected['flipped'] += 1
            frame = self._corrupt(frame)
        if self._garbage:
            length = self._garbage.pop(0)
            self.injected['garbage_bursts'] += 1
            frame += bytes(self.rng.randrange(1, 256) for _ in range(length)) + b'\x00'
        return frame

    def through_delay(self, out: bytes, now: float) -> bytes:
        """
        Pass outgoing bytes through the delay knob, holding them back or releasing them.

        Every outgoing byte (telemetry, acks, hellos) passes here, so a delay keeps the order
        of the MCU's sequence numbers.
        """
        delaying = self._delay_s > 0 and now < self._delay_until
        if out and (delaying or self._delayed):
            release = now + self._delay_s if delaying else now
            if self._delayed:
                release = max(release, self._delayed[-1][0])
            self._delayed.append((release, out))
            self.injected['delayed'] += 1
            out = b''
        if self._delayed and self._delayed[0][0] <= now:
            buf = bytearray(out)
            while self._delayed and self._delayed[0][0] <= now:
                buf += self._delayed.popleft()[1]
            out = bytes(buf)
        return out

    def _corrupt(self, data: bytes) -> bytes:
        """
        Return the frame with one bit flipped inside its body.

        The flip never creates or removes a delimiter, so exactly one frame is lost.
        """
        b = bytearray(data)
        for _ in range(100):
            i = self.rng.randrange(1, len(b) - 1)
            bit = 1 << self.rng.randrange(8)
            if b[i] ^ bit:
                b[i] ^= bit
                return bytes(b)
        return bytes(b)
