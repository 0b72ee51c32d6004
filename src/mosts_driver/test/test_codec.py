"""Codec property tests: round trip, fuzzing, garbage bursts, bit flips."""
import random

from hypothesis import given, HealthCheck, settings, strategies as st

from mosts_driver import codec
from mosts_driver import protocol as P
from mosts_driver.codec import encode_frame, FrameDecoder

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)
i32 = st.integers(-2**31, 2**31 - 1)
i8 = st.integers(-128, 127)

telemetry = st.builds(P.Telemetry, u32, i32, i32, i32, i32, u16, u16, u16, u8, i8, u16)
hello = st.builds(P.Hello, u16, u16, u32, u32)
ack = st.builds(P.Ack, u16, u8, u8)
f32 = st.floats(width=32, allow_nan=False)
shift = st.builds(P.ShiftCommand, st.sampled_from([0, 1]), f32, u8)
pivot = st.builds(P.PivotCommand, st.sampled_from([-1, 0, 1]), u8)
messages = st.one_of(telemetry, hello, ack, shift, pivot, st.just(P.Heartbeat()),
                     st.just(P.HelloRequest()))


def _stream(msgs):
    return [encode_frame(m, i & 0xFFFF) for i, m in enumerate(msgs)]


def test_crc_is_ccitt_false():
    # the standard check value of CRC-16/CCITT-FALSE
    assert codec.crc16(b'123456789') == 0x29B1


@SETTINGS
@given(messages, u16)
def test_round_trip(msg, seq):
    data = encode_frame(msg, seq)
    assert data[0] == 0 and data[-1] == 0 and 0 not in data[1:-1]
    assert len(data) - 2 <= P.MAX_ENCODED_FRAME
    frames = FrameDecoder().feed(data)
    assert len(frames) == 1
    f = frames[0]
    assert (f.seq, f.msg_type, f.version) == (seq, msg.TYPE, P.PROTOCOL_VERSION)
    assert f.message == msg


@SETTINGS
@given(st.lists(messages, min_size=1, max_size=40), st.data())
def test_round_trip_any_chunking(msgs, data):
    wire = b''.join(_stream(msgs))
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=20)))
    dec = FrameDecoder()
    out = []
    prev = 0
    for c in cuts + [len(wire)]:
        out += dec.feed(wire[prev:c])
        prev = c
    assert [f.message for f in out] == msgs
    assert dec.stats.bad_frames == 0


def test_fuzzed_streams_never_raise():
    # 10^5 fuzzed streams' worth of bytes in a few large streams: random bytes with
    # zeros at a realistic density, intact frames mixed in, random chunking.
    rng = random.Random(1234)
    total_streams = 0
    for _ in range(4):
        dec = FrameDecoder()
        buf = bytearray()
        for _ in range(25000):
            kind = rng.random()
            if kind < 0.4:
                n = rng.randrange(0, 80)
                buf += bytes(rng.choice((0, rng.randrange(1, 256))) if rng.random() < 0.1
                             else rng.randrange(256) for _ in range(n))
            elif kind < 0.8:
                msg = P.Telemetry(*[rng.randrange(0, 2**16) for _ in range(8)], 0, 0, 0)
                frame = bytearray(encode_frame(msg, rng.randrange(65536)))
                if rng.random() < 0.5:
                    i = rng.randrange(len(frame))
                    frame[i] ^= 1 << rng.randrange(8)
                buf += frame
            else:
                buf += bytes(rng.randrange(1, 256) for _ in range(rng.randrange(60, 300)))
            total_streams += 1
        i = 0
        while i < len(buf):
            n = rng.randrange(1, 500)
            dec.feed(bytes(buf[i:i + n]))
            i += n
        assert len(dec._buf) <= P.MAX_ENCODED_FRAME
    assert total_streams == 10**5


@SETTINGS
@given(st.binary(max_size=2000))
def test_arbitrary_bytes_never_raise(data):
    dec = FrameDecoder()
    dec.feed(data)
    assert len(dec._buf) <= P.MAX_ENCODED_FRAME


@SETTINGS
@given(st.lists(messages, min_size=10, max_size=60), st.randoms(use_true_random=False))
def test_garbage_bursts_recover_every_intact_frame(msgs, rnd):
    frames = _stream(msgs)
    wire = bytearray()
    for f in frames:
        wire += f
        if rnd.random() < 0.3:   # garbage burst after ~30 % of the frames
            n = rnd.randrange(1, 200)
            wire += bytes(rnd.randrange(256) for _ in range(n))
    out = FrameDecoder().feed(bytes(wire))
    # every intact frame recovered, in order, and nothing else accepted
    assert [(f.seq, f.message) for f in out] == [(i & 0xFFFF, m) for i, m in enumerate(msgs)]


@SETTINGS
@given(st.lists(messages, min_size=3, max_size=40), st.data())
def test_one_bit_flip_loses_only_that_frame(msgs, data):
    frames = _stream(msgs)
    wire = bytearray(b''.join(frames))
    pos = data.draw(st.integers(0, len(wire) - 1))
    bit = data.draw(st.integers(0, 7))
    wire[pos] ^= 1 << bit
    # which frame owns the flipped byte
    owner, start = 0, 0
    for i, f in enumerate(frames):
        if start <= pos < start + len(f):
            owner = i
            break
        start += len(f)
    dec = FrameDecoder()
    out = dec.feed(bytes(wire)) + dec.feed(b'\x00')   # (the flip may hit the last delimiter)
    expected = [(i & 0xFFFF, m) for i, m in enumerate(msgs) if i != owner]
    got = [(f.seq, f.message) for f in out]
    assert got == expected
    assert dec.stats.bad_frames >= 1


def test_overflow_discards_until_next_delimiter():
    dec = FrameDecoder()
    good = encode_frame(P.Heartbeat(), 7)
    junk = bytes([0x55]) * (P.MAX_ENCODED_FRAME + 10)
    out = dec.feed(b'\x00' + junk[:30])
    out += dec.feed(junk[30:])          # crosses the limit in the second chunk
    out += dec.feed(junk + good)         # still inside the same run, then a frame
    assert [f.seq for f in out] == [7]
    assert dec.stats.overflows == 1
    assert len(dec._buf) == 0


def test_wrong_version_counted_hello_still_readable():
    dec = FrameDecoder()
    hello = P.Hello(2, 0x0100, 1000, 42)
    out = dec.feed(encode_frame(hello, 0, version=2)
                   + encode_frame(P.Heartbeat(), 1, version=2))
    assert [f.message for f in out] == [hello]
    assert out[0].version == 2
    assert dec.stats.version_errors == 1


def test_bad_payload_length_is_decode_error():
    raw = codec.encode_raw(P.MsgType.TELEMETRY, 0, b'\x01\x02\x03')
    from cobs import cobs
    dec = FrameDecoder()
    assert dec.feed(b'\x00' + cobs.encode(raw) + b'\x00') == []
    assert dec.stats.decode_errors == 1 and dec.stats.crc_errors == 0


def test_sequence_tracker_wraps():
    t = codec.SequenceTracker()
    for s in (65533, 65534, 65535, 0, 1, 4, 5):
        t.update(s)
    assert t.missing == 2 and t.gaps == 1 and t.restarts == 0
    t.update(30000)   # a jump far ahead is a sender restart, not 25000 lost frames
    assert t.restarts == 1 and t.missing == 2


def test_wire_examples_of_protocol_md():
    assert encode_frame(P.Heartbeat(), 7).hex(' ') == '00 04 01 12 07 03 e0 46 00'
    assert encode_frame(P.ShiftCommand(P.ShiftMode.HOLD, 0.0, P.FLAG_ACK_REQUEST), 3).hex(' ') \
        == '00 04 01 10 03 02 01 01 01 01 04 01 76 40 00'
    assert len(encode_frame(P.Telemetry(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), 0)) == 39
