#!/usr/bin/env python3
"""Writes the shared protocol test vectors, protocol/vectors/messages.json and streams.json.

Each case below states its intent (field values; for malformed streams the verdict it must get);
the bytes are computed here from messages.toml's layout. The Python and C tests then both check
their own implementation against these files. Run: .venv/bin/python protocol/vectors/make_vectors.py
(`--check` fails instead of writing when the files are out of date).
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

from cobs import cobs

from curlnav.protocol import MESSAGES_BY_NAME, crc16, decode_stream, encode_raw, range_errors
from curlnav.protocol.framing import Frame

HERE = Path(__file__).resolve().parent
I32_MIN, I32_MAX = -(2**31), 2**31 - 1

# (message, seq, fields) -- typical values first (the SPEC's worked example), then edges.
MESSAGE_CASES: list[tuple[str, int, dict[str, int]]] = [
    ("HELLO", 1, {"protocol_version": 1}),
    ("HELLO", 65535, {"protocol_version": 255}),
    ("DRIVE", 7, {"left": 16384, "right": -8192, "ttl_ms": 200}),
    ("DRIVE", 65535, {"left": 32767, "right": -32767, "ttl_ms": 0}),
    ("DRIVE", 0, {"left": 0, "right": 0, "ttl_ms": 65535}),
    ("DRIVE", 8, {"left": -32768, "right": 0, "ttl_ms": 100}),
    ("STOP", 9, {}),
    ("STOP", 0, {}),
    ("STOP", 65535, {}),
    ("RAW_PWM", 10, {"left": 500, "right": -250, "ttl_ms": 300}),
    ("RAW_PWM", 65535, {"left": 1000, "right": -1000, "ttl_ms": 0}),
    ("RAW_PWM", 11, {"left": 1001, "right": 0, "ttl_ms": 0}),
    ("SET_CALIBRATION", 20, {"branch": 1, "c0": 80 << 16, "c1": 700 << 16, "c2": -(150 << 16),
                             "c3": 370 << 16, "deadband_pwm": 95}),
    ("SET_CALIBRATION", 65535, {"branch": 3, "c0": I32_MIN, "c1": I32_MAX, "c2": 0, "c3": -1,
                                "deadband_pwm": 1000}),
    ("SET_CALIBRATION", 21, {"branch": 4, "c0": 0, "c1": 0, "c2": 0, "c3": 0, "deadband_pwm": 0}),
    ("GET_CALIBRATION", 22, {"branch": 2}),
    ("GET_CALIBRATION", 0, {"branch": 0}),
    ("GET_CALIBRATION", 23, {"branch": 255}),
    ("SAVE_CALIBRATION", 24, {}),
    ("SAVE_CALIBRATION", 65535, {}),
    ("SET_CONFIG", 25, {"telemetry_period_ms": 50, "default_ttl_ms": 250, "stop_mode": 1,
                        "encoder_mode": 0, "control_mode": 0, "ticks_per_rev": 360,
                        "max_speed_tps": 1200, "kp": 256, "ki": 64, "max_ttl_ms": 500, "encoder_polarity": 0, "ramp_pwm_per_ms": 10, "min_edge_us": 250}),
    ("SET_CONFIG", 0, {"telemetry_period_ms": 0, "default_ttl_ms": 2000, "stop_mode": 0,
                       "encoder_mode": 1, "control_mode": 1, "ticks_per_rev": 65535,
                       "max_speed_tps": 1, "kp": 65535, "ki": 0, "max_ttl_ms": 2000, "encoder_polarity": 3, "ramp_pwm_per_ms": 1000, "min_edge_us": 20000}),
    ("SET_CONFIG", 26, {"telemetry_period_ms": 5, "default_ttl_ms": 0, "stop_mode": 2,
                        "encoder_mode": 0, "control_mode": 0, "ticks_per_rev": 0,
                        "max_speed_tps": 1200, "kp": 256, "ki": 64, "max_ttl_ms": 2001, "encoder_polarity": 4, "ramp_pwm_per_ms": 0, "min_edge_us": 20001}),
    ("GET_CONFIG", 27, {}),
    ("GET_CONFIG", 65535, {}),
    ("GET_STATUS", 28, {}),
    ("GET_STATUS", 0, {}),
    ("HELLO_REPLY", 1, {"protocol_version": 1, "fw_major": 0, "fw_minor": 3, "fw_patch": 1,
                        "build_id": 0x5EEDC0DE, "capabilities": 0x0F, "reset_cause": 0x01}),
    ("HELLO_REPLY", 65535, {"protocol_version": 255, "fw_major": 255, "fw_minor": 0,
                            "fw_patch": 255, "build_id": 0, "capabilities": 0xFFFF,
                            "reset_cause": 0x80}),
    ("TELEMETRY", 100, {"time_ms": 123456, "left_ticks": 5120, "right_ticks": -2560,
                        "left_speed_tps": 410, "right_speed_tps": -205, "left_pwm": 620,
                        "right_pwm": -340, "command_seq": 7, "flags": 0x00}),
    ("TELEMETRY", 65535, {"time_ms": 0xFFFFFFFF, "left_ticks": I32_MIN, "right_ticks": I32_MAX,
                          "left_speed_tps": -32768, "right_speed_tps": 32767, "left_pwm": -1000,
                          "right_pwm": 1000, "command_seq": 65535, "flags": 0x7F}),
    ("TELEMETRY", 0, {"time_ms": 0, "left_ticks": 0, "right_ticks": 0, "left_speed_tps": 0,
                      "right_speed_tps": 0, "left_pwm": 0, "right_pwm": 0, "command_seq": 0,
                      "flags": 0x0B}),
    ("ACK", 2, {"msg_id": 0x20, "seq": 25}),
    ("ACK", 65535, {"msg_id": 0x12, "seq": 65535}),
    ("NACK", 3, {"msg_id": 0x3E, "seq": 40, "error": 1}),
    ("NACK", 0, {"msg_id": 0x20, "seq": 0, "error": 6}),
    ("NACK", 4, {"msg_id": 0x01, "seq": 1, "error": 7}),
    ("CALIBRATION", 5, {"branch": 0, "c0": 75 << 16, "c1": (650 << 16) + 0x8000,
                        "c2": -(100 << 16), "c3": 300 << 16, "deadband_pwm": 90}),
    ("CALIBRATION", 65535, {"branch": 3, "c0": -1, "c1": I32_MIN, "c2": I32_MAX, "c3": 0,
                            "deadband_pwm": 0}),
    ("CONFIG", 6, {"telemetry_period_ms": 50, "default_ttl_ms": 250, "stop_mode": 1,
                   "encoder_mode": 0, "control_mode": 0, "ticks_per_rev": 360,
                   "max_speed_tps": 1200, "kp": 256, "ki": 64, "max_ttl_ms": 500, "encoder_polarity": 1, "ramp_pwm_per_ms": 10, "min_edge_us": 250}),
    ("CONFIG", 65535, {"telemetry_period_ms": 60000, "default_ttl_ms": 1, "stop_mode": 0,
                       "encoder_mode": 1, "control_mode": 1, "ticks_per_rev": 1,
                       "max_speed_tps": 65535, "kp": 0, "ki": 65535, "max_ttl_ms": 1, "encoder_polarity": 2, "ramp_pwm_per_ms": 1, "min_edge_us": 0}),
    ("STATUS", 7, {"crc_errors": 3, "framing_errors": 1, "rx_overruns": 0,
                   "stale_drives_dropped": 12, "invalid_commands": 2, "ttl_expiries": 1,
                   "tx_dropped": 0, "reset_cause": 0x01, "resets": 42, "ttl_clamped": 5, "runaway_faults": 1,
                   "fault_refused": 9, "brown_out_mv": 4300, "left_edge_glitches": 17, "right_edge_glitches": 0}),
    ("STATUS", 65535, {"crc_errors": 65535, "framing_errors": 65535, "rx_overruns": 65535,
                       "stale_drives_dropped": 65535, "invalid_commands": 65535,
                       "ttl_expiries": 65535, "tx_dropped": 65535, "reset_cause": 0x0F,
                       "resets": 65535, "ttl_clamped": 65535, "runaway_faults": 65535,
                       "fault_refused": 65535, "brown_out_mv": 65535, "left_edge_glitches": 65535, "right_edge_glitches": 65535}),
]


def body_of(msg_id: int, seq: int, payload: bytes, version: int = 1) -> bytes:
    body = struct.pack("<BBH", version, msg_id, seq) + payload
    return body + struct.pack("<H", crc16(body))


def message_vectors() -> list[dict]:
    out = []
    counts: dict[str, int] = {}
    for name, seq, values in MESSAGE_CASES:
        cls = MESSAGES_BY_NAME[name]
        msg = cls(**values)
        payload = struct.pack(cls.FORMAT, *values.values())
        body = body_of(cls.MSG_ID, seq, payload)
        counts[name] = counts.get(name, 0) + 1
        out.append({
            "name": f"{name.lower()}_{counts[name]}",
            "message": name,
            "seq": seq,
            "fields": values,
            "valid": not range_errors(msg),
            "payload_hex": payload.hex(),
            "body_hex": body.hex(),
            "frame_hex": (cobs.encode(body) + b"\x00").hex(),
        })
    return out


def frame(name: str, seq: int, **values: int) -> bytes:
    cls = MESSAGES_BY_NAME[name]
    return encode_raw(cls.MSG_ID, seq, struct.pack(cls.FORMAT, *values.values()))


def frame_event(name: str, seq: int) -> dict:
    return {"kind": "frame", "msg_id": MESSAGES_BY_NAME[name].MSG_ID, "seq": seq}


def flip_in_body(body: bytes, bit: int) -> bytes:
    b = bytearray(body)
    b[bit // 8] ^= 1 << (bit % 8)
    return cobs.encode(bytes(b)) + b"\x00"


def stream_vectors() -> list[dict]:
    drive7 = frame("DRIVE", 7, left=16384, right=-8192, ttl_ms=200)
    drive8 = frame("DRIVE", 8, left=-100, right=100, ttl_ms=0)
    stop = frame("STOP", 65535)
    telem = frame("TELEMETRY", 0, time_ms=1, left_ticks=0, right_ticks=-1, left_speed_tps=0,
                  right_speed_tps=0, left_pwm=0, right_pwm=0, command_seq=0, flags=8)
    drive_body = body_of(0x02, 7, struct.pack("<hhH", 16384, -8192, 200))
    cases = [
        ("one_frame", "a single DRIVE", drive7, [frame_event("DRIVE", 7)]),
        ("two_frames", "two frames back to back", drive7 + drive8,
         [frame_event("DRIVE", 7), frame_event("DRIVE", 8)]),
        ("resync_delimiters", "leading and repeated 0x00 (empty frames) are ignored",
         b"\x00\x00" + drive7 + b"\x00\x00\x00" + stop, [frame_event("DRIVE", 7), frame_event("STOP", 65535)]),
        ("only_delimiters", "nothing but 0x00", b"\x00" * 5, []),
        ("bad_crc", "last CRC byte wrong, then a good frame",
         cobs.encode(drive_body[:-1] + bytes([drive_body[-1] ^ 0x01])) + b"\x00" + drive8,
         [{"kind": "crc"}, frame_event("DRIVE", 8)]),
        ("flipped_payload_bit", "one bit of the payload flipped", flip_in_body(drive_body, 8 * 5 + 3),
         [{"kind": "crc"}]),
        ("flipped_version_bit", "a bit of the version byte flipped: the CRC catches it first",
         flip_in_body(drive_body, 1), [{"kind": "crc"}]),
        ("truncated_body", "a valid COBS chunk of 5 bytes: shorter than header + CRC",
         cobs.encode(drive_body[:5]) + b"\x00" + drive8, [{"kind": "truncated"}, frame_event("DRIVE", 8)]),
        ("empty_body", "a lone COBS code byte decodes to nothing", b"\x01\x00", [{"kind": "truncated"}]),
        ("cut_frame", "a DRIVE frame cut after 6 bytes, then a good frame: the COBS run overruns",
         drive7[:6] + b"\x00" + drive8, [{"kind": "cobs"}, frame_event("DRIVE", 8)]),
        ("bad_cobs", "a code byte pointing past the end of the frame", b"\x05\x11\x22\x00",
         [{"kind": "cobs"}]),
        ("oversize_encoded", "57 non-zero bytes before the delimiter, then a good frame",
         bytes(range(1, 58)) + b"\x00" + drive8, [{"kind": "oversize"}, frame_event("DRIVE", 8)]),
        ("oversize_long", "300 bytes of non-zero noise: one oversize, then recovery",
         bytes((i * 7) % 255 + 1 for i in range(300)) + b"\x00" + drive8,
         [{"kind": "oversize"}, frame_event("DRIVE", 8)]),
        ("oversize_body", "a 55-byte body (49-byte payload): 56 encoded bytes, one too many",
         cobs.encode(body_of(0x3F, 1, bytes(range(1, 50)))) + b"\x00", [{"kind": "oversize"}]),
        ("largest_frame", "the largest legal frame (48-byte payload, 55 encoded bytes), id unknown",
         encode_raw(0x3F, 300, bytes(range(1, 49))), [{"kind": "unknown_id", "msg_id": 0x3F, "seq": 300}]),
        ("unknown_id_host", "a good frame with an id no message uses (host range)",
         encode_raw(0x3E, 40, b""), [{"kind": "unknown_id", "msg_id": 0x3E, "seq": 40}]),
        ("unknown_id_reply", "a good frame with an id outside both ranges", encode_raw(0xC0, 41, b"\x01"),
         [{"kind": "unknown_id", "msg_id": 0xC0, "seq": 41}]),
        ("wrong_version", "protocol version 2 in the header",
         encode_raw(0x01, 42, b"\x02", version=2), [{"kind": "version", "msg_id": 0x01, "seq": 42}]),
        ("version_zero", "protocol version 0 in the header",
         encode_raw(0x02, 43, struct.pack("<hhH", 1, 1, 1), version=0),
         [{"kind": "version", "msg_id": 0x02, "seq": 43}]),
        ("bad_length", "a DRIVE with a 5-byte payload", encode_raw(0x02, 44, b"\x01\x02\x03\x04\x05"),
         [{"kind": "bad_length", "msg_id": 0x02, "seq": 44}]),
        ("bad_length_empty", "a TELEMETRY with an empty payload", encode_raw(0x82, 45, b""),
         [{"kind": "bad_length", "msg_id": 0x82, "seq": 45}]),
        ("garbage_between", "noise between two frames, delimited on both sides",
         drive7 + b"\x11\x22\x33\x44\x55\x66\x77\x00" + drive8,
         [frame_event("DRIVE", 7), {"kind": "cobs"}, frame_event("DRIVE", 8)]),
        ("garbage_before", "noise with no delimiter of its own glued in front of a frame",
         b"\xfe\xfd\x02" + telem, [{"kind": "cobs"}]),
        ("glued_frames", "two frames without the delimiter between: both lost, the third recovered",
         drive7[:-1] + drive8 + stop, [{"kind": "crc"}, frame_event("STOP", 65535)]),
        ("telemetry_zeros", "a frame whose body has many zero bytes", telem, [frame_event("TELEMETRY", 0)]),
    ]
    return [
        {"name": n, "description": d, "stream_hex": s.hex(), "events": e} for n, d, s, e in cases
    ]


def check_stream_intent(vectors: list[dict]) -> None:
    """Refuse to write a stream vector whose stated verdict the Python decoder disagrees with."""
    for v in vectors:
        got = []
        for ev in decode_stream(bytes.fromhex(v["stream_hex"])):
            if isinstance(ev, Frame):
                got.append({"kind": "frame", "msg_id": ev.header.msg_id, "seq": ev.header.seq})
            elif ev.header is not None:
                got.append({"kind": ev.reason, "msg_id": ev.header.msg_id, "seq": ev.header.seq})
            else:
                got.append({"kind": ev.reason})
        if got != v["events"]:
            raise SystemExit(f"make_vectors: {v['name']}: intended {v['events']}, decoder says {got}")


def render() -> dict[str, str]:
    streams = stream_vectors()
    check_stream_intent(streams)
    messages = {
        "about": "Message vectors: fields -> payload -> body (header+payload+CRC) -> frame "
                 "(COBS + 0x00). valid=false: the receiver must refuse the values (NACK "
                 "out_of_range or drop), though the frame itself is good.",
        "crc16": {"algorithm": "CRC-16/IBM-3740", "check_input": "123456789", "check": 0x29B1},
        "vectors": message_vectors(),
    }
    stream_doc = {
        "about": "Stream vectors: feed stream_hex to a fresh stream decoder; it must report "
                 "exactly events, in order (kind frame | oversize | cobs | truncated | crc | "
                 "version | unknown_id | bad_length; msg_id/seq where the header is known).",
        "vectors": streams,
    }
    return {
        "messages.json": json.dumps(messages, indent=1) + "\n",
        "streams.json": json.dumps(stream_doc, indent=1) + "\n",
    }


def main(argv: list[str]) -> int:
    stale = []
    for name, text in render().items():
        path = HERE / name
        if not path.exists() or path.read_text() != text:
            stale.append(name)
            if "--check" not in argv:
                path.write_text(text)
                print(f"make_vectors: wrote protocol/vectors/{name}")
    if "--check" in argv and stale:
        print(f"make_vectors: out of date: {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
