"""Hypothesis properties of the host's protocol code: round trips, recovery from garbage, bit flips."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from curlnav.protocol import (
    MAX_ENCODED,
    MESSAGES,
    Frame,
    FrameError,
    ProtocolError,
    StreamDecoder,
    decode_frame,
    encode,
)

TYPE_RANGES = {
    "u8": (0, 0xFF),
    "i8": (-0x80, 0x7F),
    "u16": (0, 0xFFFF),
    "i16": (-0x8000, 0x7FFF),
    "u32": (0, 0xFFFFFFFF),
    "i32": (-0x80000000, 0x7FFFFFFF),
}
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def message_of(cls, valid_only: bool):
    def field(spec):
        lo, hi = (spec.lo, spec.hi) if valid_only else TYPE_RANGES[spec.type]
        values = st.integers(lo, hi)
        return values.filter(spec.valid) if valid_only else values

    return st.builds(cls, **{spec.name: field(spec) for spec in cls.FIELDS})


any_message = st.one_of([message_of(cls, valid_only=False) for cls in MESSAGES])
valid_message = st.one_of([message_of(cls, valid_only=True) for cls in MESSAGES])
seqs = st.integers(0, 0xFFFF)


@SETTINGS
@given(any_message, seqs)
def test_every_message_round_trips(msg, seq):
    frame = encode(msg, seq, check_ranges=False)
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    assert len(frame) <= MAX_ENCODED + 1
    header, back = decode_frame(frame)
    assert back == msg and header.seq == seq and header.msg_id == msg.MSG_ID


@SETTINGS
@given(st.lists(st.tuples(st.binary(max_size=80), valid_message, seqs), min_size=1, max_size=8), st.integers(1, 64))
def test_frames_between_garbage_are_all_recovered(items, chunk):
    # Garbage may contain anything, 0x00 included; the 0x00 after it ends it before each frame.
    stream = b"".join(garbage + b"\x00" + encode(msg, seq) for garbage, msg, seq in items)
    dec = StreamDecoder()
    frames = [f for i in range(0, len(stream), chunk) for f in dec.feed(stream[i : i + chunk])]
    want = [(msg, seq) for _, msg, seq in items]
    # For garbage to pass as a frame it would need valid COBS, version 1, a known id, the right
    # length and a matching CRC-16: exactly the frames sent come out, in order.
    assert [(f.message, f.header.seq) for f in frames] == want


@SETTINGS
@given(st.binary(max_size=600), st.integers(1, 100))
def test_garbage_never_raises_and_never_overflows(data, chunk):
    dec = StreamDecoder()
    for i in range(0, len(data), chunk):
        for ev in dec.feed_events(data[i : i + chunk]):
            assert isinstance(ev, (Frame, FrameError))
        assert dec.pending <= MAX_ENCODED
    try:
        decode_frame(data)
    except ProtocolError:
        pass  # the one documented exception; anything else fails the test


@SETTINGS
@given(any_message, seqs, st.data())
def test_a_flipped_bit_is_rejected(msg, seq, data):
    frame = bytearray(encode(msg, seq, check_ranges=False))
    bit = data.draw(st.integers(0, (len(frame) - 1) * 8 - 1))  # any bit but the delimiter's
    frame[bit // 8] ^= 1 << (bit % 8)
    dec = StreamDecoder()
    events = dec.feed_events(bytes(frame) + b"\x00")
    assert events, "a damaged frame must be reported, not swallowed"
    assert not any(isinstance(ev, Frame) for ev in events)
    assert not any(
        isinstance(ev, FrameError) and ev.reason in ("version", "unknown_id", "bad_length") for ev in events
    ), "a flipped bit got past the CRC"
