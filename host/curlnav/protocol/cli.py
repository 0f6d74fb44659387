"""`curlnav proto`: encode a message as a frame in hex, or decode hex frames to JSON.

For people debugging a serial line: `curlnav proto encode DRIVE --left 0.5 --right -0.25
--ttl-ms 200` prints the frame; `curlnav proto decode 0401020701...00` prints each frame as one
JSON object per line, with the field names of protocol/SPEC.md.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys

from curlnav.errors import CliError
from curlnav.protocol.framing import (
    Frame,
    ProtocolError,
    StreamDecoder,
    encode,
    range_errors,
)
from curlnav.protocol.messages import (
    ENUMS,
    FLAGS,
    MESSAGES,
    MESSAGES_BY_NAME,
    PROTOCOL_VERSION,
    FieldSpec,
)

# Fixed-point formats: wire integer = round(value * factor). Q15 is scaled by 32767 so that
# +-1.0 are both representable (-32768 is not a valid ratio).
SCALES = {"Q15": 32767, "Q16.16": 65536, "Q8.8": 256}


# Field names that would clash with the encoder's own options get a "field-" prefix
# (ACK and NACK carry a `seq` field: the refused command's, not the frame's).
_OWN_OPTIONS = {"seq", "raw", "allow_invalid", "message", "help"}


# Fields with a value that goes without saying: HELLO speaks this host's protocol version.
DEFAULTS = {("HELLO", "protocol_version"): str(PROTOCOL_VERSION)}


def _dest(name: str) -> str:
    return f"field_{name}" if name in _OWN_OPTIONS else name


def _option(name: str) -> str:
    return "--" + _dest(name).replace("_", "-")


# Every field of every message, by name (the first message's spec where names repeat): one
# option each on `proto encode`.
FIELD_OPTIONS: dict[str, FieldSpec] = {}
for _cls in MESSAGES:
    for _spec in _cls.FIELDS:
        FIELD_OPTIONS.setdefault(_spec.name, _spec)


def _to_wire(spec: FieldSpec, text: str, raw: bool, raw_ok: bool = False) -> int:
    """One field's command-line value -> the integer on the wire."""
    where = f"{_option(spec.name)} {text!r}"
    if spec.enum and not raw:
        table = ENUMS[spec.enum]
        if text.upper() in table.__members__:
            return int(table[text.upper()])
    if spec.flags and not raw and re.fullmatch(r"[A-Za-z_]+([+,][A-Za-z_]+)*", text):
        flags = FLAGS[spec.flags]
        value = 0
        for name in re.split(r"[+,]", text):
            if name.upper() not in flags.__members__:
                known = ", ".join(m.lower() for m in flags.__members__)
                raise CliError(f"{where}: no flag {name!r} (known: {known})")
            value |= int(flags[name.upper()])
        return value
    if spec.scale in SCALES and not raw:
        try:
            number = float(text)
        except ValueError:
            raise CliError(f"{where}: expected a number ({spec.scale}, {spec.units})") from None
        if not math.isfinite(number):
            raise CliError(f"{where}: expected a finite number ({spec.scale}, {spec.units})")
        wire = round(number * SCALES[spec.scale])
        if not raw_ok and not spec.valid(wire):
            lo, hi = spec.lo / SCALES[spec.scale], spec.hi / SCALES[spec.scale]
            raise CliError(f"{where}: outside {lo:g}..{hi:g} ({spec.scale}, {spec.units})")
        return wire
    try:
        return int(text, 0)
    except ValueError:
        kind = "an integer"
        if spec.enum:
            kind += " or one of " + ", ".join(m.lower() for m in ENUMS[spec.enum].__members__)
        raise CliError(f"{where}: expected {kind}") from None


def _readable(spec: FieldSpec, value: int):
    """The wire integer in the user's units, or None when it is just the integer."""
    if spec.scale in SCALES:
        return round(value / SCALES[spec.scale], 6)
    if spec.enum:
        member = ENUMS[spec.enum]._value2member_map_.get(value)
        return member.name.lower() if member is not None else None
    if spec.flags:
        return [name.lower() for name, m in FLAGS[spec.flags].__members__.items() if value & int(m)]
    return None


def frame_to_json(frame: Frame) -> dict:
    msg = frame.message
    out = {
        "message": msg.NAME,
        "msg_id": msg.MSG_ID,
        "seq": frame.header.seq,
        "version": frame.header.version,
        "fields": {spec.name: getattr(msg, spec.name) for spec in msg.FIELDS},
    }
    readable = {}
    for spec in msg.FIELDS:
        value = _readable(spec, getattr(msg, spec.name))
        if value is not None:
            readable[spec.name] = value
    if readable:
        out["readable"] = readable
    bad = range_errors(msg)
    if bad:
        out["out_of_range"] = bad
    return out


def _parse_hex(text: str) -> bytes:
    cleaned = re.sub(r"0x|[\s:,]", "", text, flags=re.IGNORECASE)
    try:
        return bytes.fromhex(cleaned)
    except ValueError:
        raise CliError(f"not hex: {text!r}") from None


def run_encode(args: argparse.Namespace) -> int:
    cls = MESSAGES_BY_NAME.get(args.message.upper())
    if cls is None:
        raise CliError(f"unknown message {args.message!r}")
    own = {spec.name for spec in cls.FIELDS}
    stray = [_option(name) for name in FIELD_OPTIONS if name not in own and getattr(args, _dest(name)) is not None]
    if stray:
        fields = ", ".join(_option(spec.name) for spec in cls.FIELDS) or "none"
        raise CliError(f"{cls.NAME} has no field {', '.join(stray)} (its fields: {fields})")
    values = {}
    for spec in cls.FIELDS:
        text = getattr(args, _dest(spec.name))
        if text is None:
            text = DEFAULTS.get((cls.NAME, spec.name))
        if text is None:
            raise CliError(f"{cls.NAME} needs {_option(spec.name)}")
        values[spec.name] = _to_wire(spec, text, args.raw, args.allow_invalid)
    msg = cls(**values)
    if not 0 <= args.seq <= 0xFFFF:
        raise CliError(f"--seq {args.seq}: a sequence number is 0..65535")
    try:
        frame = encode(msg, args.seq, check_ranges=not args.allow_invalid)
    except ProtocolError as exc:
        raise CliError(str(exc)) from None
    print(frame.hex())
    return 0


def run_decode(args: argparse.Namespace) -> int:
    chunks = args.hex or []
    if chunks == ["-"]:
        chunks = sys.stdin.read().split()
    if not chunks:
        raise CliError("give at least one hex frame (or - to read them from stdin)")
    decoder = StreamDecoder()
    failed = False
    seen = 0
    for text in chunks:
        data = _parse_hex(text)
        # A frame given without its delimiter still gets one, so arguments never glue together.
        if not data.endswith(b"\x00"):
            data += b"\x00"
        for event in decoder.feed_events(data):
            seen += 1
            if isinstance(event, Frame):
                print(json.dumps(frame_to_json(event)))
                continue
            failed = True
            err: dict[str, object] = {"error": event.reason, "detail": event.detail}
            if event.header is not None:
                err.update(msg_id=event.header.msg_id, seq=event.header.seq, version=event.header.version)
            print(json.dumps(err))
    if not seen:
        shown = " ".join(repr(c) for c in chunks)
        raise CliError(
            f"proto decode: no frame in {shown[:60]} (a frame is at least version, msg id, seq and CRC, COBS-encoded)"
        )
    return 1 if failed else 0


def register(subparsers) -> None:
    proto = subparsers.add_parser(
        "proto",
        help="encode/decode protocol frames (hex) for debugging a serial line",
        description="Encode one message as a frame in hex, or decode hex frames to JSON.",
    )
    sub = proto.add_subparsers(dest="proto_command", metavar="ACTION", required=True)

    enc = sub.add_parser(
        "encode",
        help="print the frame of one message as hex",
        description="Print MESSAGE as a frame (COBS + 0x00) in hex. Values are in the user's "
        "units: Q15 ratios as floats (-1..1), Q16.16 and Q8.8 as decimal numbers, enums by name "
        "(or number), flags as names joined by + (or a number); integers may be hex (0x..). "
        "With --raw every value is the integer on the wire. ACK/NACK's own seq field is "
        "--field-seq (--seq is the frame's). Messages: " + ", ".join(cls.NAME for cls in MESSAGES) + ".",
    )
    enc.add_argument("message", metavar="MESSAGE", help="message name, e.g. DRIVE")
    enc.add_argument("--seq", type=lambda s: int(s, 0), default=0, help="sequence number (default 0)")
    enc.add_argument("--raw", action="store_true", help="values are wire integers, no scaling")
    enc.add_argument(
        "--allow-invalid",
        action="store_true",
        help="encode out-of-range values too (to test how a receiver refuses them)",
    )
    for name, spec in FIELD_OPTIONS.items():
        users = [cls.NAME for cls in MESSAGES if any(f.name == name for f in cls.FIELDS)]
        hint = spec.scale or spec.enum or spec.flags or spec.type
        enc.add_argument(
            _option(name),
            dest=_dest(name),
            metavar="V",
            help=f"{hint}{', ' + spec.units if spec.units else ''} ({', '.join(users)})",
        )
    enc.epilog = "example: curlnav proto encode DRIVE --left 0.5 --right -0.25 --ttl-ms 200 --seq 7"
    enc.set_defaults(func=run_encode)

    dec = sub.add_parser(
        "decode",
        help="print hex frames as JSON, one object per frame",
        description="Decode hex (spaces, colons and 0x allowed; a missing trailing 00 is added "
        "per argument; - reads from stdin). Prints one JSON object per frame, or "
        '{"error": REASON, ...} for a bad one; exit status 1 if any frame was bad. An argument '
        "that is not hex, or input with no frame at all, is refused (exit status 2).",
        epilog="example: curlnav proto decode 0401020701024003e0c803a7a100",
    )
    dec.add_argument("hex", nargs="*", metavar="HEX")
    dec.set_defaults(func=run_decode)
