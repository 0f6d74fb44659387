"""The live view: a real WebSocket client speaks Foxglove's protocol to the server foxglove-sdk
runs, sees the run's channels advertised with their schemas, subscribes and decodes what one
cycle publishes; the server binds to 127.0.0.1 unless another host is asked for."""

from __future__ import annotations

import json
import math
import struct
import time

import jsonschema
import numpy as np
import pytest
from websockets.sync.client import connect

from curlnav.drivers.urg04lx import Scan
from curlnav.estimation.ekf import Estimate
from curlnav.guidance import GuidanceConfig
from curlnav.protocol import Telemetry
from curlnav.runtime.cycle import ControlCycle
from curlnav.runtime.live import LiveView, LiveViewError, Sinks, make_sinks, parse_address
from curlnav.runtime.log import McapRecorder, read_log
from curlnav.runtime.topics import SCHEMAS

TARGET = (4.0, 1.0)
# The Foxglove app offers both names of the protocol; foxglove-sdk 0.30 answers to the newer.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode of a message on a subscription


def _listening(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on a TCP port."""
    found = set()
    for line in open("/proc/net/tcp").read().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if int(p, 16) == port and state == "0A":
            found.add(addr)
    return found


def _recv_json(ws, until, timeout=5.0):
    """Text messages until `until(msg)` is true; returns them all."""
    got = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        raw = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        if isinstance(raw, str):
            got.append(json.loads(raw))
            if until(got):
                return got
    raise AssertionError(f"timed out; got {got}")


def test_a_client_gets_the_channels_subscribes_and_decodes_a_cycle(tmp_path):
    cfg = GuidanceConfig()
    sinks = make_sinks(tmp_path / "run.mcap", TARGET, cfg, "0", announce=lambda s: None)
    try:
        view = sinks.live
        assert view.host == "127.0.0.1" and view.port > 0 and view.url == f"ws://127.0.0.1:{view.port}"
        with connect(view.url, subprotocols=SUBPROTOCOLS, open_timeout=5) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            advertised = {}

            def all_there(msgs):
                for m in msgs:
                    if m["op"] == "advertise":
                        advertised.update({c["topic"]: c for c in m["channels"]})
                return set(advertised) >= set(SCHEMAS)

            msgs = _recv_json(ws, all_there)
            assert msgs[0]["op"] == "serverInfo" and msgs[0]["name"] == "curlnav"
            for topic, channel in advertised.items():
                assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
                assert channel["schemaName"] == SCHEMAS[topic]["title"]
                assert json.loads(channel["schema"]) == SCHEMAS[topic]
            assert advertised["/scan"]["schemaName"] == "foxglove.LaserScan"
            subs = {1: "/field", 2: "/scan", 3: "/telemetry"}
            ws.send(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [{"id": i, "channelId": advertised[t]["id"]} for i, t in subs.items()],
                    }
                )
            )
            # the subscription is taken in by the server's own thread: publish until it counts
            cycle = ControlCycle(TARGET, config=cfg, cruise=0.5)
            scan = Scan(np.full(682, 2500, dtype=np.int32), 44, 1, 0, 20.0, 20.0, 1)
            est = Estimate(20.0, 0.5, 0.2, 0.1, 0.2, 0.0, 0.0, np.eye(6), {}, frozenset(), True, "")
            hits = np.array([[1.5, 0.3], [1.5, 0.4], [1.6, 0.35]])
            got: dict[str, tuple[int, dict]] = {}
            deadline = time.monotonic() + 5.0
            k = 0
            while len(got) < len(subs) and time.monotonic() < deadline:
                t = 20.0 + 0.1 * k
                cmd = cycle.step(est, hits)
                sinks.cycle(t, scan, est, hits, cmd, cycle.last_result)
                sinks.telemetry(t, Telemetry(k, 1, 2, 3, 4, 5, 6, k, 0))
                k += 1
                try:
                    raw = ws.recv(timeout=0.1)
                    while True:
                        if isinstance(raw, bytes):
                            assert raw[0] == MESSAGE_DATA
                            sub, log_ns = struct.unpack_from("<IQ", raw, 1)
                            got.setdefault(subs[sub], (log_ns, json.loads(raw[13:])))
                        raw = ws.recv(timeout=0.05)
                except TimeoutError:
                    pass
            assert set(got) == set(subs.values())
        for topic, (log_ns, msg) in got.items():
            jsonschema.validate(msg, SCHEMAS[topic])
        log_ns, field = got["/field"]
        assert log_ns % 100_000_000 == 0 and field["timestamp"]["sec"] == log_ns // 10**9
        assert math.isclose(field["theta_target"], math.atan2(field["G"]["y"], field["G"]["x"]))
        assert field["hard_hits"] == 3 and field["position"] == {"x": 0.5, "y": 0.2}
        assert len(got["/scan"][1]["ranges"]) == 682 and got["/scan"][1]["ranges"][0] == 2.5
        assert got["/telemetry"][1]["right_pwm"] == 6
    finally:
        sinks.close()
    # what went live is what the log kept, byte for byte the same messages
    _, topics = read_log(tmp_path / "run.mcap")
    assert len(topics["/field"]) == k and sinks.messages == sinks.recorder.messages
    logged = {round(t * 1e9): m for t, m in topics["/field"]}
    assert logged[got["/field"][0]] == got["/field"][1]


def test_binds_to_localhost_unless_asked():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address(0) == ("127.0.0.1", 0)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:9000") == ("::1", 9000)
    for bad, why in (("localhost:web", "whole number"), ("99999", "0..65535"), (":80", "empty host")):
        with pytest.raises(ValueError, match=why):
            parse_address(bad)
    view = LiveView(TARGET, port=0)
    try:
        assert _listening(view.port) == {"0100007F"}  # 127.0.0.1 only
        with pytest.raises(LiveViewError, match=f"127.0.0.1:{view.port}"):
            LiveView(TARGET, port=view.port)  # taken: a clear error, not a silent second server
    finally:
        view.close()
    other = LiveView(TARGET, host="127.0.0.2", port=0)  # another address, only when asked
    try:
        assert _listening(other.port) == {"0200007F"}
    finally:
        other.close()


def test_sinks_fan_out_and_make_sinks_builds_only_what_was_asked(tmp_path):
    assert make_sinks(None, TARGET, None, None) is None
    lines = []
    sinks = make_sinks(tmp_path / "sub" / "a.mcap", TARGET, None, None, announce=lines.append)
    assert isinstance(sinks, Sinks) and sinks.live is None and sinks.recorder is not None
    assert lines == [f"log: recording to {tmp_path / 'sub' / 'a.mcap'}"]
    sinks.telemetry(1.0, Telemetry(1, 2, 3, 4, 5, 6, 7, 8, 9))
    sinks.close()
    sinks.close()  # twice is harmless (Ctrl-C paths)
    _, topics = read_log(tmp_path / "sub" / "a.mcap")
    assert topics["/telemetry"] == [
        (
            1.0,
            {
                "time_ms": 1,
                "left_ticks": 2,
                "right_ticks": 3,
                "left_speed_tps": 4,
                "right_speed_tps": 5,
                "left_pwm": 6,
                "right_pwm": 7,
                "command_seq": 8,
                "flags": 9,
            },
        )
    ]
    with pytest.raises(IsADirectoryError):
        McapRecorder(tmp_path, TARGET)
