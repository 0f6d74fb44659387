"""`curlnav proto encode/decode`, run as a user runs it: a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from curlnav.cli import main
from curlnav.protocol import ENUMS, MESSAGES, decode_frame


def proto(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "curlnav", "proto", *args], input=stdin, capture_output=True, text=True, timeout=60
    )


def option(cls, name: str) -> str:
    return "--field-seq" if name == "seq" else "--" + name.replace("_", "-")


def test_drive_in_user_units():
    out = proto("encode", "DRIVE", "--left", "0.5", "--right", "-0.25", "--ttl-ms", "200", "--seq", "7")
    assert out.returncode == 0, out.stderr
    header, msg = decode_frame(bytes.fromhex(out.stdout.strip()))
    assert (msg.left, msg.right, msg.ttl_ms, header.seq) == (16384, -8192, 200, 7)


def edge_value(spec) -> int:
    if spec.enum:
        return int(max(ENUMS[spec.enum]))
    return spec.also if spec.also is not None else spec.hi


def test_every_message_round_trips_through_encode_and_decode(capsys):
    # Encoding runs in-process (17 interpreter start-ups would cost seconds); the decode of all
    # of them together runs as a subprocess. Values: each field's upper edge, as wire integers.
    frames = []
    for i, cls in enumerate(MESSAGES):
        args = ["proto", "encode", cls.NAME, "--raw", "--seq", str((65530 + i) & 0xFFFF)]
        for spec in cls.FIELDS:
            args += [option(cls, spec.name), str(edge_value(spec))]
        assert main(args) == 0, cls.NAME
        frames.append(capsys.readouterr().out.strip())
    out = proto("decode", *frames)
    assert out.returncode == 0, out.stderr
    objs = [json.loads(line) for line in out.stdout.splitlines()]
    assert [o["message"] for o in objs] == [cls.NAME for cls in MESSAGES]
    for i, (o, cls) in enumerate(zip(objs, MESSAGES)):
        assert o["seq"] == (65530 + i) & 0xFFFF
        assert o["fields"] == {s.name: edge_value(s) for s in cls.FIELDS}


def test_names_and_scaled_values():
    out = proto(
        "encode",
        "SET_CONFIG",
        "--telemetry-period-ms",
        "50",
        "--default-ttl-ms",
        "250",
        "--stop-mode",
        "brake",
        "--encoder-mode",
        "quadrature",
        "--control-mode",
        "closed_loop",
        "--ticks-per-rev",
        "360",
        "--max-speed-tps",
        "0x4b0",
        "--kp",
        "1.5",
        "--ki",
        "0.25",
        "--max-ttl-ms",
        "500",
        "--encoder-polarity",
        "0",
        "--ramp-pwm-per-ms",
        "10",
        "--min-edge-us",
        "250",
    )
    assert out.returncode == 0, out.stderr
    dec = json.loads(proto("decode", out.stdout.strip()).stdout)
    assert dec["fields"]["kp"] == 384 and dec["fields"]["max_speed_tps"] == 1200
    assert dec["readable"]["stop_mode"] == "brake" and dec["readable"]["ki"] == 0.25


def test_decode_reports_bad_frames_and_fails():
    good = proto("encode", "STOP", "--seq", "3").stdout.strip()
    damaged = good[:4] + ("0" if good[4] != "0" else "1") + good[5:]
    out = proto("decode", good, damaged, "05 11 22")
    assert out.returncode == 1
    lines = [json.loads(x) for x in out.stdout.splitlines()]
    assert lines[0]["message"] == "STOP" and lines[0]["seq"] == 3
    assert [x.get("error") for x in lines[1:]] == ["crc", "cobs"]


def test_decode_reads_stdin():
    good = proto("encode", "GET_STATUS", "--seq", "9").stdout.strip()
    out = proto("decode", "-", stdin=good + "\n" + good + "\n")
    assert out.returncode == 0 and len(out.stdout.splitlines()) == 2


@pytest.mark.parametrize(
    "args,needle",
    [
        (["encode", "DRIVE", "--left", "1.5", "--right", "0", "--ttl-ms", "1"], "--left '1.5': outside -1..1"),
        (["encode", "DRIVE", "--left", "0.1", "--ttl-ms", "1"], "DRIVE needs --right"),
        (["encode", "FLY", "--seq", "1"], "unknown message 'FLY'"),
        (["encode", "RAW_PWM", "--left", "2000", "--right", "0", "--ttl-ms", "0"], "RAW_PWM.left = 2000"),
        (
            [
                "encode",
                "SET_CONFIG",
                "--telemetry-period-ms",
                "50",
                "--default-ttl-ms",
                "1",
                "--stop-mode",
                "park",
                "--encoder-mode",
                "0",
                "--control-mode",
                "0",
                "--ticks-per-rev",
                "1",
                "--max-speed-tps",
                "1",
                "--kp",
                "0",
                "--ki",
                "0",
            ],
            "--stop-mode 'park': expected an integer or one of coast, brake",
        ),
        (["encode", "STOP", "--seq", "70000"], "--seq 70000"),
        (["decode", "zz"], "not hex: 'zz'"),
    ],
)
def test_user_errors_name_the_input(args, needle, capsys):
    assert main(["proto", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err, err


def test_user_error_exit_status_from_the_console():
    out = proto("encode", "DRIVE", "--left", "-1.01", "--right", "0", "--ttl-ms", "1")
    assert out.returncode == 2 and "--left '-1.01': outside -1..1" in out.stderr
