"""
Framing of the MOSTS serial protocol: COBS, CRC-16/CCITT-FALSE, 0x00 delimiters.

Pure Python (no rclpy); shared by the driver node and the MCU emulator (mosts_sim).

On the wire every frame is ``0x00 COBS(raw) 0x00``; ``raw`` = header | payload | CRC.
The stream decoder resynchronises on the next delimiter after any error, bounds its
buffer (bytes past MAX_ENCODED_FRAME are discarded up to the next delimiter and counted
once as an overflow) and never raises on input bytes.
"""
from __future__ import annotations

import binascii
from dataclasses import dataclass

from cobs import cobs

from . import protocol as P

__all__ = ['crc16', 'encode_raw', 'encode_frame', 'decode_raw', 'Frame', 'DecodeStats',
           'FrameDecoder', 'FrameEncoder', 'SequenceTracker', 'DELIMITER']

DELIMITER = b'\x00'


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_raw(msg_type: int, seq: int, payload: bytes,
               version: int = P.PROTOCOL_VERSION) -> bytes:
    """Raw frame (header | payload | crc16 little-endian), before COBS."""
    body = P.HEADER.pack(version & 0xFF, msg_type & 0xFF, seq & 0xFFFF) + payload
    if len(body) + P.CRC_SIZE > P.MAX_RAW_FRAME:
        raise P.ProtocolError(f'frame of {len(body) + P.CRC_SIZE} bytes exceeds '
                              f'{P.MAX_RAW_FRAME}')
    return body + crc16(body).to_bytes(2, 'little')


def encode_frame(msg: P.Message, seq: int, version: int = P.PROTOCOL_VERSION) -> bytes:
    """Wire bytes of one message: 0x00 COBS(raw) 0x00."""
    raw = encode_raw(msg.TYPE, seq, P.pack_payload(msg), version)
    return DELIMITER + cobs.encode(raw) + DELIMITER


@dataclass(frozen=True)
class Frame:
    version: int
    msg_type: int
    seq: int
    message: P.Message


class FrameError(ValueError):

    def __init__(self, kind: str, reason: str):
        super().__init__(reason)
        self.kind = kind   # 'crc' | 'decode' | 'version'


def decode_raw(raw: bytes, version: int = P.PROTOCOL_VERSION) -> Frame:
    """
    Check and parse a raw frame; raises FrameError(kind, reason).

    HELLO and HELLO_REQUEST are parsed whatever their version (their layouts are frozen),
    so host and firmware of different versions can still tell each other theirs.
    """
    if len(raw) < P.HEADER_SIZE + P.CRC_SIZE:
        raise FrameError('decode', f'frame of {len(raw)} bytes is shorter than a header')
    body, crc = raw[:-P.CRC_SIZE], int.from_bytes(raw[-P.CRC_SIZE:], 'little')
    if crc16(body) != crc:
        raise FrameError('crc', 'CRC mismatch')
    ver, msg_type, seq = P.HEADER.unpack_from(body)
    if ver != version and msg_type not in (P.MsgType.HELLO, P.MsgType.HELLO_REQUEST):
        raise FrameError('version', f'frame of protocol version {ver}, expected {version}')
    try:
        msg = P.unpack_payload(msg_type, bytes(body[P.HEADER_SIZE:]))
    except P.ProtocolError as exc:
        raise FrameError('decode', str(exc)) from None
    return Frame(ver, msg_type, seq, msg)


@dataclass
class DecodeStats:
    frames_ok: int = 0
    crc_errors: int = 0
    decode_errors: int = 0       # bad COBS, too short, unknown type, wrong length/value
    version_errors: int = 0      # intact frame of another protocol version
    overflows: int = 0           # runs of bytes longer than MAX_ENCODED_FRAME
    bytes_in: int = 0

    @property
    def bad_frames(self) -> int:
        return self.crc_errors + self.decode_errors + self.version_errors + self.overflows

    def as_dict(self) -> dict:
        return {'frames_ok': self.frames_ok, 'crc_errors': self.crc_errors,
                'decode_errors': self.decode_errors, 'version_errors': self.version_errors,
                'overflows': self.overflows, 'bytes_in': self.bytes_in}


class FrameDecoder:
    """Incremental stream decoder: ``feed(bytes) -> [Frame]``; never raises on input."""

    def __init__(self, version: int = P.PROTOCOL_VERSION,
                 max_encoded: int = P.MAX_ENCODED_FRAME):
        self.version = version
        self.max_encoded = max_encoded
        self.stats = DecodeStats()
        self.last_error: str = ''
        self._buf = bytearray()
        self._discarding = False

    def reset(self) -> None:
        """Drop any partial frame (after a reconnect); statistics are kept."""
        self._buf = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> list:
        out: list = []
        if not data:
            return out
        self.stats.bytes_in += len(data)
        if DELIMITER not in data:
            if not self._discarding:
                self._buf += data
                if len(self._buf) > self.max_encoded:
                    self._overflow()
            return out
        parts = (bytes(self._buf) + bytes(data)).split(DELIMITER) if self._buf \
            else bytes(data).split(DELIMITER)
        tail = parts.pop()
        for i, part in enumerate(parts):
            if i == 0 and self._discarding:
                self._discarding = False      # end of an overflowed run
                continue
            if not part:
                continue                      # back-to-back delimiters
            if len(part) > self.max_encoded:
                self._overflow(discard=False)
                continue
            frame = self._decode(part)
            if frame is not None:
                out.append(frame)
        self._buf = bytearray(tail)
        if len(self._buf) > self.max_encoded:
            self._overflow()
        return out

    def _overflow(self, discard: bool = True) -> None:
        self.stats.overflows += 1
        self.last_error = f'frame longer than {self.max_encoded} bytes discarded'
        if discard:
            self._buf = bytearray()
            self._discarding = True

    def _decode(self, part: bytes):
        try:
            raw = cobs.decode(part)
        except cobs.DecodeError as exc:
            self.stats.decode_errors += 1
            self.last_error = f'COBS: {exc}'
            return None
        try:
            frame = decode_raw(raw, self.version)
        except FrameError as exc:
            if exc.kind == 'crc':
                self.stats.crc_errors += 1
            elif exc.kind == 'version':
                self.stats.version_errors += 1
            else:
                self.stats.decode_errors += 1
            self.last_error = str(exc)
            return None
        self.stats.frames_ok += 1
        return frame


class FrameEncoder:
    """Wire bytes with this sender's wrapping 16-bit sequence number."""

    def __init__(self, version: int = P.PROTOCOL_VERSION, first_seq: int = 0):
        self.version = version
        self.seq = first_seq & 0xFFFF

    def encode(self, msg: P.Message) -> tuple:
        """-> (seq, wire bytes)."""
        seq = self.seq
        data = encode_frame(msg, seq, self.version)
        self.seq = (seq + 1) & 0xFFFF
        return seq, data


@dataclass
class SequenceTracker:
    """
    Counts frames missing from a sender's 16-bit sequence (modular, wrap-safe).

    A jump of more than ``max_gap`` (or backwards) is taken as a restart of the sender,
    counted in ``restarts`` and not as lost frames.
    """

    max_gap: int = 1000
    expected: int | None = None
    missing: int = 0
    gaps: int = 0
    restarts: int = 0

    def reset(self) -> None:
        self.expected = None

    def update(self, seq: int) -> int:
        """Frames missing before ``seq`` (0 if in order)."""
        seq &= 0xFFFF
        lost = 0
        if self.expected is not None:
            d = (seq - self.expected) & 0xFFFF
            if 0 < d <= self.max_gap:
                lost = d
                self.missing += d
                self.gaps += 1
            elif d > self.max_gap:
                self.restarts += 1
        self.expected = (seq + 1) & 0xFFFF
        return lost
