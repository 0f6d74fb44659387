"""curlnav wire protocol, host side: typed messages, frame encode/decode, stream decoder.

The messages are generated from protocol/messages.toml (see protocol/SPEC.md); every bad frame
or message raises (or, in StreamDecoder, is counted as) a ProtocolError with a `reason`.
"""

from __future__ import annotations

from curlnav.protocol.framing import (
    MAX_BODY,
    MAX_ENCODED,
    MAX_FRAME,
    REASONS,
    Frame,
    FrameError,
    Header,
    ProtocolError,
    StreamDecoder,
    crc16,
    decode_frame,
    decode_stream,
    encode,
    encode_raw,
    next_seq,
    range_errors,
    seq_newer,
    validate,
)
from curlnav.protocol.messages import *  # noqa: F401,F403  (one class per message)
from curlnav.protocol.messages import MESSAGES, MESSAGES_BY_ID, MESSAGES_BY_NAME, PROTOCOL_VERSION

__all__ = [
    "MAX_BODY",
    "MAX_ENCODED",
    "MAX_FRAME",
    "REASONS",
    "Frame",
    "FrameError",
    "Header",
    "ProtocolError",
    "StreamDecoder",
    "crc16",
    "decode_frame",
    "decode_stream",
    "encode",
    "encode_raw",
    "next_seq",
    "range_errors",
    "seq_newer",
    "validate",
    "MESSAGES",
    "MESSAGES_BY_ID",
    "MESSAGES_BY_NAME",
    "PROTOCOL_VERSION",
] + [cls.__name__ for cls in MESSAGES]
