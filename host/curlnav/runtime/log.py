"""Run logs as MCAP (opens in Foxglove): every cycle's scan, hits, pose estimate and command,
and the firmware's telemetry, as JSON messages with a JSON schema per topic.

Topics: /scan (ranges in mm with their beam angles), /hits (world-frame points), /pose (the
estimate the cycle steered on), /command (DRIVE ratios and TTL, or STOP with its reason),
/telemetry (the firmware's TELEMETRY fields). The run's target and guidance constants are the
"curlnav.run" metadata record, so `curlnav replay` can run the guidance again over the log.
Times are the host's monotonic clock in nanoseconds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
from pathlib import Path

from mcap.writer import Writer

SCHEMAS = {
    "/scan": {"ranges_mm": "array", "angles_rad": "array", "host_time": "number", "seq": "integer"},
    "/hits": {"points": "array"},
    "/pose": {"t": "number", "x": "number", "y": "number", "theta": "number", "v": "number",
              "usable": "boolean", "reason": "string"},
    "/command": {"left": "number", "right": "number", "ttl_ms": "integer", "stop": "boolean",
                 "reason": "string", "mode": "string"},
    "/telemetry": {"time_ms": "integer", "left_ticks": "integer", "right_ticks": "integer",
                   "left_speed_tps": "integer", "right_speed_tps": "integer",
                   "left_pwm": "integer", "right_pwm": "integer", "command_seq": "integer",
                   "flags": "integer"},
}


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _num(v: float):
    return None if not math.isfinite(v) else float(v)


class McapRecorder:
    """The runtime's recorder: pass it as `Runtime(..., recorder=McapRecorder(path, ...))`."""

    def __init__(self, path: str | Path, target, guidance_config=None):
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="curlnav")
        self._lock = threading.Lock()
        self._channels = {}
        for topic, fields in SCHEMAS.items():
            schema = {"type": "object", "properties": {k: {"type": v} for k, v in fields.items()}}
            sid = self._writer.register_schema(name="curlnav" + topic.replace("/", "."),
                                               encoding="jsonschema",
                                               data=json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic=topic,
                                                                  message_encoding="json",
                                                                  schema_id=sid)
        meta = {"target": json.dumps([float(v) for v in target])}
        if guidance_config is not None:
            meta["guidance"] = json.dumps({f.name: getattr(guidance_config, f.name)
                                           for f in dataclasses.fields(guidance_config) if f.init})
        self._writer.add_metadata("curlnav.run", meta)
        self.messages = 0

    def _put(self, topic: str, t: float, payload: dict) -> None:
        data = json.dumps(payload).encode()
        with self._lock:
            if self._writer is None:
                return
            self._writer.add_message(self._channels[topic], _ns(t), data, _ns(t))
            self.messages += 1

    def telemetry(self, t: float, msg) -> None:
        self._put("/telemetry", t, {k: int(getattr(msg, k)) for k in SCHEMAS["/telemetry"]})

    def command(self, t: float, cmd) -> None:
        self._put("/command", t, {"left": cmd.left, "right": cmd.right, "ttl_ms": cmd.ttl_ms,
                                  "stop": cmd.stop, "reason": cmd.reason, "mode": cmd.mode})

    def cycle(self, t: float, scan, est, hits, cmd, result=None) -> None:
        self._put("/scan", scan.host_time, {"ranges_mm": scan.ranges_mm.tolist(),
                                            "angles_rad": [round(a, 6) for a in scan.angles.tolist()],
                                            "host_time": scan.host_time, "seq": scan.seq})
        self._put("/pose", t, {"t": est.t, "x": _num(est.x), "y": _num(est.y),
                               "theta": _num(est.theta), "v": _num(est.v),
                               "usable": bool(est.usable), "reason": est.reason})
        if hits is not None:
            self._put("/hits", t, {"points": [[round(x, 4), round(y, 4)] for x, y in hits.tolist()]})

    def close(self) -> None:
        with self._lock:
            if self._writer is None:
                return
            self._writer.finish()
            self._writer = None
            self._file.close()


def read_log(path: str | Path) -> tuple[dict, dict[str, list[tuple[float, dict]]]]:
    """(metadata of the run, {topic: [(t seconds, message)]}) of a log written by McapRecorder."""
    from mcap.reader import make_reader

    topics: dict[str, list[tuple[float, dict]]] = {t: [] for t in SCHEMAS}
    meta: dict = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for record in reader.iter_metadata():
            if record.name == "curlnav.run":
                meta = {k: json.loads(v) for k, v in record.metadata.items()}
        for _schema, channel, message in reader.iter_messages():
            topics.setdefault(channel.topic, []).append((message.log_time / 1e9,
                                                         json.loads(message.data)))
    return meta, topics
