"""
MOSTS serial protocol, version 1: message types and payload layouts (pure Python).

The wire format is documented in ../PROTOCOL.md (the reference for firmware authors);
this module is its executable form and the single place the layouts live. Framing
(COBS, CRC, delimiters) is in :mod:`mosts_driver.codec`.

Raw frame (before COBS):  version u8 | type u8 | seq u16 | payload | crc16
All multi-byte fields little-endian. CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF,
no reflection, no xor-out) over header and payload, appended little-endian.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
import math
import struct
from typing import Union

from scvt_core import interfaces

__all__ = [
    'PROTOCOL_VERSION', 'HEADER', 'HEADER_SIZE', 'CRC_SIZE', 'MAX_RAW_FRAME',
    'MAX_ENCODED_FRAME', 'SHIFT_COMMAND_TIMEOUT', 'PIVOT_COMMAND_TIMEOUT', 'MsgType',
    'ShiftMode', 'PivotDirection', 'PivotMode', 'Status', 'Fault', 'AckResult', 'Hello',
    'Telemetry', 'Ack', 'ShiftCommand', 'PivotCommand', 'Heartbeat', 'HelloRequest', 'Message',
    'PAYLOAD_STRUCTS', 'MESSAGE_CLASSES', 'pack_payload', 'unpack_payload', 'ProtocolError',
]

PROTOCOL_VERSION = 1

HEADER = struct.Struct('<BBH')          # version, type, sequence
HEADER_SIZE = HEADER.size               # 4
CRC_SIZE = 2
#: Largest raw frame (header + payload + CRC) any version-1 message may have.
MAX_RAW_FRAME = 64
#: Largest COBS-encoded frame between two delimiters (COBS adds 1 byte per 254).
MAX_ENCODED_FRAME = MAX_RAW_FRAME + 1 + MAX_RAW_FRAME // 254
#: The MCU holds the shifting actuator when no shift command arrived for
#: SHIFT_COMMAND_TIMEOUT and stops the pivot motor without a pivot command for
#: PIVOT_COMMAND_TIMEOUT [s] (the graph contract's watchdogs, scvt_core.interfaces).
SHIFT_COMMAND_TIMEOUT = interfaces.SHIFT_COMMAND_TIMEOUT
PIVOT_COMMAND_TIMEOUT = interfaces.PIVOT_COMMAND_TIMEOUT


class ProtocolError(ValueError):
    """A payload cannot be packed or unpacked (the message names the field)."""


class MsgType(IntEnum):
    # MCU -> host
    HELLO = 0x01
    TELEMETRY = 0x02
    ACK = 0x03
    # host -> MCU
    SHIFT_COMMAND = 0x10
    PIVOT_COMMAND = 0x11
    HEARTBEAT = 0x12
    HELLO_REQUEST = 0x13


class ShiftMode(IntEnum):
    FORCE = 0
    HOLD = 1


class PivotDirection(IntEnum):
    OFF = 0
    TO_PIVOT = 1
    TO_DRIVE = -1


class PivotMode(IntEnum):
    DRIVE = 0
    PIVOT = 1
    MOVING = 2
    UNKNOWN = 3


class Status:
    """Bits of Telemetry.status."""

    SHIFT_HOLD = 1 << 0          # shifting actuator is in HOLD (locked)
    SHIFT_WATCHDOG = 1 << 1      # HOLD was forced by the 200 ms command watchdog
    PIVOT_MOTOR_ON = 1 << 2      # pivot-switch motor energised
    END_STOP = 1 << 3            # pivot current crossed its preset limit
    PIVOT_WATCHDOG = 1 << 4      # pivot motor stopped by the 200 ms command watchdog
    PIVOT_MODE_SHIFT = 5         # bits 5-6: PivotMode
    PIVOT_MODE_MASK = 0b11 << 5


class Fault:
    """Bits of Telemetry.faults (latched on the MCU until the next HELLO)."""

    MOTOR_OVERCURRENT = 1 << 0
    PIVOT_STALL = 1 << 1         # pivot motor on past its time limit without end stop
    VARIATOR_SENSOR = 1 << 2     # variator angle sensor out of range / not responding
    VARIATOR_END_STOP = 1 << 3   # variator reached a mechanical limit
    BROWNOUT = 1 << 4
    RX_ERROR = 1 << 5            # MCU saw bad frames from the host
    COMMAND_REJECTED = 1 << 6    # a command was refused (see Ack.result)
    NAMES = {
        1 << 0: 'motor overcurrent', 1 << 1: 'pivot stall', 1 << 2: 'variator sensor',
        1 << 3: 'variator end stop', 1 << 4: 'brownout', 1 << 5: 'rx error',
        1 << 6: 'command rejected',
    }

    @classmethod
    def describe(cls, faults: int) -> str:
        names = [n for bit, n in cls.NAMES.items() if faults & bit]
        unknown = faults & ~sum(cls.NAMES)
        if unknown:
            names.append(f'unknown 0x{unknown:04x}')
        return ', '.join(names) if names else 'none'


class AckResult(IntEnum):
    OK = 0
    REJECTED_RANGE = 1           # value out of range or not finite -> MCU went to HOLD
    REJECTED_STATE = 2           # not allowed in the MCU's state (e.g. booting)
    UNKNOWN_TYPE = 3


# --- messages ------------------------------------------------------------------------

@dataclass(frozen=True)
class Hello:
    """
    MCU -> host after every boot/reset and on HELLO_REQUEST.

    Its layout is frozen across protocol versions so a host can always read the
    version of a firmware it does not speak.
    """

    protocol_version: int        # u16, equals the header's version for v1 firmware
    firmware_version: int        # u16, major << 8 | minor
    telemetry_period_us: int     # u32, telemetry period [us]
    boot_id: int                 # u32, random per boot: a change means the MCU reset
    TYPE = MsgType.HELLO


@dataclass(frozen=True)
class Telemetry:
    mcu_time_us: int             # u32, free-running microsecond clock, wraps
    input_counts: int            # i32, input (motor) shaft encoder, wraps
    left_counts: int             # i32, left output shaft encoder, wraps
    right_counts: int            # i32, right output shaft encoder, wraps
    variator_raw: int            # i32, absolute variator-angle sensor
    motor_voltage_adc: int       # u16
    motor_current_adc: int       # u16
    pivot_current_adc: int       # u16
    status: int                  # u8, Status bits
    pivot_direction: int         # i8, PivotDirection the motor is driven with
    faults: int                  # u16, Fault bits
    TYPE = MsgType.TELEMETRY

    @property
    def pivot_mode(self) -> PivotMode:
        return PivotMode((self.status & Status.PIVOT_MODE_MASK) >> Status.PIVOT_MODE_SHIFT)


@dataclass(frozen=True)
class Ack:
    acked_sequence: int          # u16, sequence number of the acknowledged host frame
    acked_type: int              # u8, its MsgType
    result: int                  # u8, AckResult
    TYPE = MsgType.ACK


@dataclass(frozen=True)
class ShiftCommand:
    mode: int                    # u8, ShiftMode
    shifting_force: float        # f32, F_s [N]; ignored in HOLD; not finite -> HOLD
    flags: int = 0               # u8, bit 0: request an Ack
    TYPE = MsgType.SHIFT_COMMAND


@dataclass(frozen=True)
class PivotCommand:
    direction: int               # i8, PivotDirection
    flags: int = 0               # u8, bit 0: request an Ack
    TYPE = MsgType.PIVOT_COMMAND


@dataclass(frozen=True)
class Heartbeat:
    """Host -> MCU: keeps the link alive; always acknowledged; never extends a command."""

    TYPE = MsgType.HEARTBEAT


@dataclass(frozen=True)
class HelloRequest:
    """Host -> MCU: answer with a Hello (after a host restart the MCU may not reset)."""

    TYPE = MsgType.HELLO_REQUEST


FLAG_ACK_REQUEST = 0x01

Message = Union[Hello, Telemetry, Ack, ShiftCommand, PivotCommand, Heartbeat, HelloRequest]

PAYLOAD_STRUCTS = {
    MsgType.HELLO: struct.Struct('<HHII'),
    MsgType.TELEMETRY: struct.Struct('<IiiiiHHHBbH'),
    MsgType.ACK: struct.Struct('<HBB'),
    MsgType.SHIFT_COMMAND: struct.Struct('<BfB'),
    MsgType.PIVOT_COMMAND: struct.Struct('<bB'),
    MsgType.HEARTBEAT: struct.Struct('<'),
    MsgType.HELLO_REQUEST: struct.Struct('<'),
}

MESSAGE_CLASSES = {
    MsgType.HELLO: Hello, MsgType.TELEMETRY: Telemetry, MsgType.ACK: Ack,
    MsgType.SHIFT_COMMAND: ShiftCommand, MsgType.PIVOT_COMMAND: PivotCommand,
    MsgType.HEARTBEAT: Heartbeat, MsgType.HELLO_REQUEST: HelloRequest,
}

for _t, _s in PAYLOAD_STRUCTS.items():
    assert HEADER_SIZE + _s.size + CRC_SIZE <= MAX_RAW_FRAME, _t


def _fields(msg) -> tuple:
    if isinstance(msg, Hello):
        return (msg.protocol_version, msg.firmware_version, msg.telemetry_period_us,
                msg.boot_id)
    if isinstance(msg, Telemetry):
        return (msg.mcu_time_us, msg.input_counts, msg.left_counts, msg.right_counts,
                msg.variator_raw, msg.motor_voltage_adc, msg.motor_current_adc,
                msg.pivot_current_adc, msg.status, msg.pivot_direction, msg.faults)
    if isinstance(msg, Ack):
        return (msg.acked_sequence, msg.acked_type, msg.result)
    if isinstance(msg, ShiftCommand):
        return (int(msg.mode), float(msg.shifting_force), msg.flags)
    if isinstance(msg, PivotCommand):
        return (int(msg.direction), msg.flags)
    if isinstance(msg, (Heartbeat, HelloRequest)):
        return ()
    raise ProtocolError(f'not a protocol message: {msg!r}')


def pack_payload(msg: Message) -> bytes:
    """Payload bytes of a message; raises ProtocolError for out-of-range fields."""
    s = PAYLOAD_STRUCTS[msg.TYPE]
    try:
        return s.pack(*_fields(msg))
    except (struct.error, OverflowError, TypeError) as exc:
        raise ProtocolError(f'{type(msg).__name__}: {exc}') from exc


def unpack_payload(msg_type: int, payload: bytes) -> Message:
    """Message from its type and payload; raises ProtocolError (unknown type, bad length)."""
    try:
        t = MsgType(msg_type)
    except ValueError:
        raise ProtocolError(f'unknown message type 0x{msg_type:02x}') from None
    s = PAYLOAD_STRUCTS[t]
    if len(payload) != s.size:
        raise ProtocolError(
            f'{t.name}: payload of {len(payload)} bytes, expected {s.size}')
    values = s.unpack(payload)
    if t == MsgType.SHIFT_COMMAND:
        mode, force, flags = values
        if mode not in (ShiftMode.FORCE, ShiftMode.HOLD):
            raise ProtocolError(f'SHIFT_COMMAND: unknown mode {mode}')
        return ShiftCommand(mode, force, flags)
    if t == MsgType.PIVOT_COMMAND and values[0] not in (-1, 0, 1):
        raise ProtocolError(f'PIVOT_COMMAND: unknown direction {values[0]}')
    return MESSAGE_CLASSES[t](*values)


def shift_force_is_valid(force: float) -> bool:
    return isinstance(force, float) and math.isfinite(force)
