"""The firmware's C decoder and the host's StreamDecoder give the same verdicts on the same bytes.

The C codec is built as a shared library (gcc, as for the native tests) and driven with ctypes
on random streams made of good frames, damaged frames and noise.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from curlnav.protocol import MAX_ENCODED, MESSAGES, Frame, StreamDecoder, encode_raw

ROOT = Path(__file__).resolve().parents[2]
PROTO = ROOT / "firmware" / "src" / "proto"
# The C status codes, in cnp_dec_status_t order.
C_KINDS = [None, "frame", "oversize", "cobs", "truncated", "crc", "version"]


@pytest.fixture(scope="module")
def libcnp(tmp_path_factory):
    cc = shutil.which("gcc") or shutil.which("cc")
    assert cc, "a C compiler is needed (Debian package gcc)"
    lib = tmp_path_factory.mktemp("cnp") / "libcnp.so"
    subprocess.run(
        [
            cc,
            "-std=c99",
            "-O1",
            "-shared",
            "-fPIC",
            f"-I{PROTO}",
            "-o",
            str(lib),
            str(PROTO / "cnp_frame.c"),
            str(PROTO / "cnp_messages.c"),
        ],
        check=True,
    )
    return ctypes.CDLL(str(lib))


class CDecoderStruct(ctypes.Structure):
    """cnp_decoder_t as declared in cnp_frame.h (ctypes applies the same native alignment)."""

    _fields_ = [
        ("len", ctypes.c_uint8),
        ("discarding", ctypes.c_bool),
        ("body_len", ctypes.c_uint8),
        ("run", ctypes.c_uint8),
        ("zero_due", ctypes.c_bool),
        ("crc", ctypes.c_uint16),
        ("version", ctypes.c_uint8),
        ("msg_id", ctypes.c_uint8),
        ("seq", ctypes.c_uint16),
        ("payload", ctypes.c_void_p),
        ("payload_len", ctypes.c_uint8),
        ("buf", ctypes.c_uint8 * MAX_ENCODED),
    ]


class CDecoder:
    """The C stream decoder, reporting events in the vectors' vocabulary."""

    def __init__(self, lib):
        self.lib = lib
        self.d = CDecoderStruct()
        lib.cnp_decoder_feed.restype = ctypes.c_int
        lib.cnp_decoder_feed.argtypes = [ctypes.POINTER(CDecoderStruct), ctypes.c_uint8]
        lib.cnp_decoder_init.argtypes = [ctypes.POINTER(CDecoderStruct)]
        lib.cnp_msg_len.restype = ctypes.c_int8
        lib.cnp_decoder_init(ctypes.byref(self.d))

    def events(self, data: bytes) -> list[tuple]:
        out = []
        for b in data:
            kind = C_KINDS[self.lib.cnp_decoder_feed(ctypes.byref(self.d), b)]
            if kind is None:
                continue
            if kind in ("frame", "version"):
                if kind == "frame":
                    want = self.lib.cnp_msg_len(self.d.msg_id)
                    if want < 0:
                        kind = "unknown_id"
                    elif want != self.d.payload_len:
                        kind = "bad_length"
                out.append((kind, self.d.msg_id, self.d.seq))
            else:
                out.append((kind,))
        return out


def py_events(data: bytes) -> list[tuple]:
    out = []
    for ev in StreamDecoder().feed_events(data):
        if isinstance(ev, Frame):
            out.append(("frame", ev.header.msg_id, ev.header.seq))
        elif ev.header is not None:
            out.append((ev.reason, ev.header.msg_id, ev.header.seq))
        else:
            out.append((ev.reason,))
    return out


def test_struct_layout_matches(libcnp):
    # Known frames check that the ctypes mirror of cnp_decoder_t reads the right fields.
    frame = encode_raw(0x02, 0xBEEF, b"\x01\x02\x03\x04\x05\x06")
    assert CDecoder(libcnp).events(frame) == [("frame", 0x02, 0xBEEF)]
    assert CDecoder(libcnp).events(encode_raw(0x02, 7, b"\x01")) == [("bad_length", 0x02, 7)]


@st.composite
def pieces(draw):
    kind = draw(st.sampled_from(["frame", "damaged", "noise", "zeros", "custom"]))
    if kind == "noise":
        return draw(st.binary(max_size=90))
    if kind == "zeros":
        return b"\x00" * draw(st.integers(1, 3))
    cls = draw(st.sampled_from(MESSAGES))
    length = cls.LENGTH if kind != "custom" else draw(st.integers(0, 48))
    frame = encode_raw(
        draw(st.sampled_from([cls.MSG_ID, 0x3E, 0xC0])) if kind == "custom" else cls.MSG_ID,
        draw(st.integers(0, 0xFFFF)),
        draw(st.binary(min_size=length, max_size=length)),
        version=draw(st.sampled_from([1, 1, 2])) if kind == "custom" else 1,
    )
    if kind == "damaged":
        frame = bytearray(frame)
        i = draw(st.integers(0, len(frame) - 1))
        frame[i] = draw(st.integers(0, 255))
        if draw(st.booleans()):
            del frame[draw(st.integers(0, len(frame) - 1)) :]
        frame = bytes(frame)
    return frame


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(pieces(), max_size=12))
def test_c_and_python_agree_on_random_streams(libcnp, stream_pieces):
    data = b"".join(stream_pieces)
    assert CDecoder(libcnp).events(data) == py_events(data)
