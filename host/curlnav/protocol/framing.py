"""curlnav protocol frames on the host: CRC-16, COBS framing, frame encode/decode, stream decoder.

A frame on the wire is COBS(body) + 0x00, body = header (version u8, msg id u8, seq u16) +
payload + CRC-16/IBM-3740 (little-endian). The checks and their order are those of the firmware's
decoder (firmware/src/proto/cnp_frame.h), so both sides give the same verdict on the same bytes.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from dataclasses import dataclass
from typing import Iterable, Union

from cobs import cobs

from curlnav.protocol.messages import (
    CRC_LEN,
    ENUMS,
    HEADER_LEN,
    MAX_PAYLOAD,
    MESSAGES_BY_ID,
    PROTOCOL_VERSION,
    Message,
)

MAX_BODY = HEADER_LEN + MAX_PAYLOAD + CRC_LEN
MIN_BODY = HEADER_LEN + CRC_LEN
MAX_ENCODED = MAX_BODY + (MAX_BODY + 253) // 254
MAX_FRAME = MAX_ENCODED + 1
DELIMITER = b"\x00"
CRC16_INIT = 0xFFFF

_HEADER = struct.Struct("<BBH")
_CRC = struct.Struct("<H")

# Why a frame or message was refused; frame-layer reasons first, in the order they are checked.
REASONS = ("oversize", "cobs", "truncated", "crc", "version", "unknown_id", "bad_length", "range")


class ProtocolError(ValueError):
    """A frame or message that breaks the protocol.

    `reason` is one of REASONS; `header` is the frame's Header when the frame got as far as a
    good CRC (version, unknown_id, bad_length), else None.
    """

    def __init__(self, reason: str, detail: str, header: Header | None = None):
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
        self.header = header


@dataclass(frozen=True)
class Header:
    version: int
    msg_id: int
    seq: int


@dataclass(frozen=True)
class Frame:
    """A good frame: its header and the message it carries."""

    header: Header
    message: Message


@dataclass(frozen=True)
class FrameError:
    """A frame the stream decoder dropped, and why."""

    reason: str
    detail: str
    header: Header | None = None


def crc16(data: bytes, crc: int = CRC16_INIT) -> int:
    """CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF, unreflected, xorout 0; "123456789" -> 0x29B1).

    binascii.crc_hqx is exactly this polynomial, unreflected; the init is its second argument.
    """
    return binascii.crc_hqx(data, crc)


def seq_newer(seq: int, last: int) -> bool:
    """Latest-wins, wrap-aware: seq is newer than last iff (int16)(seq - last) > 0."""
    diff = (seq - last) & 0xFFFF
    return 0 < diff < 0x8000


def next_seq(seq: int) -> int:
    return (seq + 1) & 0xFFFF


# ---- messages <-> payloads ----------------------------------------------------------------


def range_errors(msg: Message) -> list[str]:
    """Fields of msg whose values the receiver refuses (outside min..max or not in the enum)."""
    bad = []
    for spec in msg.FIELDS:
        value = getattr(msg, spec.name)
        if not spec.valid(value):
            allowed = f"{spec.lo}..{spec.hi}" + (f" or {spec.also}" if spec.also is not None else "")
            if spec.enum:
                allowed = ", ".join(f"{e.value} ({e.name.lower()})" for e in ENUMS[spec.enum])
            bad.append(f"{msg.NAME}.{spec.name} = {value} (valid: {allowed})")
    return bad


def validate(msg: Message) -> Message:
    """Return msg, or raise ProtocolError('range') naming every out-of-range field."""
    bad = range_errors(msg)
    if bad:
        raise ProtocolError("range", "; ".join(bad))
    return msg


def pack_payload(msg: Message) -> bytes:
    values = [getattr(msg, f.name) for f in msg.FIELDS]
    try:
        return struct.pack(msg.FORMAT, *values)
    except struct.error as exc:
        raise ProtocolError("range", f"{msg.NAME}: a value does not fit its wire type ({exc})") from None


def unpack_payload(msg_id: int, payload: bytes, header: Header | None = None) -> Message:
    cls = MESSAGES_BY_ID.get(msg_id)
    if cls is None:
        raise ProtocolError("unknown_id", f"message id 0x{msg_id:02X} is not defined", header)
    if len(payload) != cls.LENGTH:
        raise ProtocolError("bad_length", f"{cls.NAME} payload is {len(payload)} bytes, expected {cls.LENGTH}", header)
    return cls(*struct.unpack(cls.FORMAT, payload))


# ---- frames -------------------------------------------------------------------------------


def encode_raw(msg_id: int, seq: int, payload: bytes, version: int = PROTOCOL_VERSION) -> bytes:
    """A frame (with delimiter) from raw parts; no check that the payload suits the id."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError("oversize", f"payload is {len(payload)} bytes, at most {MAX_PAYLOAD}")
    if not 0 <= seq <= 0xFFFF:
        raise ProtocolError("range", f"sequence number {seq} is not a u16")
    body = _HEADER.pack(version, msg_id, seq) + payload
    body += _CRC.pack(crc16(body))
    return cobs.encode(body) + DELIMITER


def encode(msg: Message, seq: int, *, check_ranges: bool = True) -> bytes:
    """The full frame for msg with sequence number seq, delimiter included.

    Out-of-range values raise ProtocolError('range'); check_ranges=False lets them through
    (for testing how a receiver refuses them).
    """
    if check_ranges:
        validate(msg)
    return encode_raw(msg.MSG_ID, seq, pack_payload(msg))


def _decode_chunk(chunk: bytes) -> tuple[Header, Message]:
    """Decode the bytes between two delimiters; the checks are the firmware decoder's, in order."""
    if len(chunk) > MAX_ENCODED:
        raise ProtocolError("oversize", f"{len(chunk)} encoded bytes, at most {MAX_ENCODED}")
    try:
        body = cobs.decode(chunk)
    except cobs.DecodeError as exc:
        raise ProtocolError("cobs", f"invalid COBS ({exc})") from None
    if len(body) > MAX_BODY:
        raise ProtocolError("oversize", f"{len(body)}-byte body, at most {MAX_BODY}")
    if len(body) < MIN_BODY:
        raise ProtocolError("truncated", f"{len(body)}-byte body, at least {MIN_BODY}")
    (crc,) = _CRC.unpack_from(body, len(body) - CRC_LEN)
    computed = crc16(body[:-CRC_LEN])
    if crc != computed:
        raise ProtocolError("crc", f"CRC 0x{crc:04X} in frame, 0x{computed:04X} computed")
    header = Header(*_HEADER.unpack_from(body))
    if header.version != PROTOCOL_VERSION:
        raise ProtocolError(
            "version", f"protocol version {header.version}, this side speaks {PROTOCOL_VERSION}", header
        )
    return header, unpack_payload(header.msg_id, body[HEADER_LEN:-CRC_LEN], header)


def decode_frame(frame: bytes) -> tuple[Header, Message]:
    """Decode one frame (its trailing 0x00 delimiter optional) or raise ProtocolError."""
    frame = bytes(frame)
    if frame.endswith(DELIMITER):
        frame = frame[:-1]
    if DELIMITER in frame:
        raise ProtocolError("cobs", "0x00 inside the frame: more than one frame given")
    return _decode_chunk(frame)


# ---- stream decoder -----------------------------------------------------------------------

Event = Union[Frame, FrameError]


class StreamDecoder:
    """Turns a byte stream (any chunking) into frames; never raises on bad input.

    Bad frames are counted in `errors` (by reason) and dropped; decoding resumes after the next
    0x00. Like the firmware's decoder it holds at most MAX_ENCODED bytes of a pending frame, and
    an empty frame (0x00 0x00) is ignored: a sender may start with 0x00 to resynchronise us.
    """

    def __init__(self) -> None:
        self._pending = bytearray()
        self._discarding = False
        self.errors: Counter[str] = Counter()
        self.frames = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Decode what data completes; return the good frames in order."""
        return [e for e in self.feed_events(data) if isinstance(e, Frame)]

    def feed_events(self, data: bytes) -> list[Event]:
        """Like feed, but also return a FrameError where a bad frame was dropped."""
        events: list[Event] = []
        parts = bytes(data).split(DELIMITER)
        for i, part in enumerate(parts):
            if part and not self._discarding:
                if len(self._pending) + len(part) > MAX_ENCODED:
                    # Reported when the overflowing byte arrives, as the firmware does.
                    self._record(events, FrameError("oversize", f"more than {MAX_ENCODED} bytes without a delimiter"))
                    self._discarding = True
                    self._pending.clear()
                else:
                    self._pending += part
            if i == len(parts) - 1:
                break  # no delimiter after the last part: the frame continues in the next feed
            if self._discarding:
                self._discarding = False
                continue
            if not self._pending:
                continue
            chunk = bytes(self._pending)
            self._pending.clear()
            try:
                header, message = _decode_chunk(chunk)
            except ProtocolError as exc:
                self._record(events, FrameError(exc.reason, exc.detail, exc.header))
            else:
                self.frames += 1
                events.append(Frame(header, message))
        return events

    def _record(self, events: list[Event], error: FrameError) -> None:
        self.errors[error.reason] += 1
        events.append(error)

    @property
    def pending(self) -> int:
        """Bytes of an unfinished frame held."""
        return len(self._pending)


def decode_stream(data: Iterable[int] | bytes) -> list[Event]:
    """All events of one complete byte stream (convenience for tools and tests)."""
    return StreamDecoder().feed_events(bytes(data))
