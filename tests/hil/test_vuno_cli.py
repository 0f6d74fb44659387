"""`curlnav vuno`: the firmware in the virtual UNO as a stand-in board, in real time, on a pty
that any serial client can open."""

from __future__ import annotations

import subprocess
import sys

import serial

from curlnav.protocol import Hello, HelloReply, StreamDecoder, Telemetry, encode


def test_vuno_command_serves_the_firmware_on_a_pty_in_real_time(firmware):
    proc = subprocess.Popen(
        [sys.executable, "-m", "curlnav", "vuno", "--firmware", str(firmware), "--duration", "2.5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stdout.readline()
        assert "virtual UNO:" in first and " on /dev/pts/" in first, first + proc.stderr.read()
        pty = first.split(" on ")[1].split()[0]
        with serial.Serial(pty, 115200, timeout=0.05) as port:
            decoder = StreamDecoder()
            frames = []
            seq = 0

            def has(kind):
                return any(isinstance(f.message, kind) for f in frames)

            def read():
                try:
                    return port.read(256)
                except serial.SerialException:  # the command ended: its pty is gone
                    return b""

            # as a host does with a board that may still be booting: ask again until it answers,
            # for as long as the command serves (a loaded machine boots it later, not never)
            while proc.poll() is None and not has(HelloReply):
                port.write(b"\x00" + encode(Hello(1), seq))
                seq += 1
                for _ in range(4):
                    frames += decoder.feed(read())
            while proc.poll() is None and not has(Telemetry):
                frames += decoder.feed(read())
        assert any(isinstance(f.message, HelloReply) for f in frames)
        assert any(isinstance(f.message, Telemetry) for f in frames)  # it runs on its own
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "watchdog resets 0, MCU running" in out


def test_vuno_command_refuses_bad_options(tmp_path):
    for args, words in (
        (["--speed", "0"], "--speed"),
        (["--duration", "-1"], "--max-time"),
        (["--firmware", str(tmp_path / "none.elf")], "not found"),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "curlnav", "vuno", *args], capture_output=True, text=True, timeout=30
        )
        assert proc.returncode == 2 and words in proc.stderr, proc.stderr
