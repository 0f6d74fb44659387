"""Run logs as MCAP, which Foxglove opens as it is: every topic of `curlnav.runtime.topics`.

Scans, hits, pose, transforms, the field and the scene use Foxglove's well-known schemas
(JSON-encoded), so the 3-D panel draws the run with no set-up; the estimate, the field's
numbers, the commands and the telemetry are curlnav's own JSON with a JSON schema each. The
run's target and guidance constants are the "curlnav.run" metadata record, so `curlnav replay`
can run the guidance again over the log. Times are the host's monotonic clock.

    rec = McapRecorder("run.mcap", target, guidance_config, mount=runtime.mount)
    Runtime(..., recorder=rec); ...; rec.close()
"""

from __future__ import annotations

import dataclasses
import json
import threading
from pathlib import Path

from mcap.writer import Writer

from curlnav.runtime.topics import SCHEMAS, RunTopics


def _ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


class TopicSink:
    """What every sink shares: the runtime's calls become topic messages, JSON-encoded once.

    The interface the runtime calls: `telemetry(t, msg)`, `command(t, cmd)`, `cycle(t, scan,
    est, hits, cmd, result=None, soft=None)`, `imu(t, reading)`, `close()`; the twin adds
    `truth(t, x, y, theta, v, omega)`. A subclass writes with `write(topic,
    log_ns, data)`."""

    def __init__(self, target, guidance_config=None, mount=None):
        self.topics = RunTopics(target, guidance_config, mount)
        self.messages = 0
        self._count_lock = threading.Lock()

    def write(self, topic: str, log_ns: int, data: bytes) -> None:
        raise NotImplementedError

    def _emit(self, messages) -> None:
        for topic, t, payload in messages:
            self.write(topic, _ns(t), json.dumps(payload, allow_nan=False).encode())
        with self._count_lock:
            self.messages += len(messages)

    def telemetry(self, t: float, msg) -> None:
        self._emit(self.topics.telemetry(t, msg))

    def command(self, t: float, cmd) -> None:
        self._emit(self.topics.command(t, cmd))

    def cycle(self, t: float, scan, est, hits, cmd, result=None, soft=None, field_hits=None, odom=None) -> None:
        self._emit(self.topics.cycle(t, scan, est, hits, cmd, result, soft, field_hits, odom))

    def imu(self, t: float, reading) -> None:
        self._emit(self.topics.imu(t, reading))

    def truth(self, t: float, x: float, y: float, theta: float, v: float, omega: float) -> None:
        self._emit(self.topics.truth(t, x, y, theta, v, omega))

    def close(self) -> None:
        pass


class McapRecorder(TopicSink):
    """The runtime's recorder: pass it as `Runtime(..., recorder=McapRecorder(path, ...))`.

    mount: the LIDAR's pose on the robot (`Runtime.mount`), for the base_link -> laser transform;
    runtime_config: the run's `RuntimeConfig`, kept whole in the metadata (its planner, robot
    and settings: what a replay needs to rebuild the run's control cycle)."""

    def __init__(self, path: str | Path, target, guidance_config=None, *, mount=None, runtime_config=None):
        super().__init__(target, guidance_config, mount)
        self.path = Path(path)
        self._file = open(self.path, "wb")
        # chunks of 256 KiB: a run cut short loses at most its last few seconds
        writer = Writer(self._file, chunk_size=256 * 1024)
        self._writer: Writer | None = writer
        writer.start(profile="", library="curlnav")
        self._lock = threading.Lock()
        self._channels = {}
        schema_ids = {}
        for topic, schema in SCHEMAS.items():
            name = schema["title"]
            if name not in schema_ids:
                schema_ids[name] = writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
            self._channels[topic] = writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_ids[name]
            )
        meta = {"target": json.dumps(list(self.topics.target))}
        if guidance_config is not None:
            meta["guidance"] = json.dumps(
                {f.name: getattr(guidance_config, f.name) for f in dataclasses.fields(guidance_config) if f.init}
            )
        if runtime_config is not None:
            meta["runtime"] = json.dumps(dataclasses.asdict(runtime_config))
        writer.add_metadata("curlnav.run", meta)

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """One more metadata record (e.g. the run's pre-run checks)."""
        with self._lock:
            if self._writer is not None:
                self._writer.add_metadata(name, values)

    def write(self, topic: str, log_ns: int, data: bytes) -> None:
        with self._lock:
            if self._writer is None:
                return
            self._writer.add_message(self._channels[topic], log_ns, data, log_ns)

    def close(self) -> None:
        with self._lock:
            if self._writer is None:
                return
            self._writer.finish()
            self._writer = None
            self._file.close()


def read_log(path: str | Path) -> tuple[dict, dict[str, list[tuple[float, dict]]]]:
    """(metadata of the run, {topic: [(t seconds, message)]}) of a log written by McapRecorder.

    A log that was cut short (the recorder never closed it: power lost, the process killed) has
    no summary at its end; it is then read from the start up to its last whole chunk, and the
    metadata gets "truncated": True."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    topics: dict[str, list[tuple[float, dict]]] = {t: [] for t in SCHEMAS}
    meta: dict = {}
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            for record in reader.iter_metadata():
                if record.name == "curlnav.run":
                    meta = {k: json.loads(v) for k, v in record.metadata.items()}
            for _schema, channel, message in reader.iter_messages():
                topics.setdefault(channel.topic, []).append((message.log_time / 1e9, json.loads(message.data)))
            return meta, topics
        except McapError:
            f.seek(0)
            if f.read(8)[1:5] != b"MCAP":
                raise
    return _read_cut_short(path, SCHEMAS)


def _read_cut_short(path, known) -> tuple[dict, dict[str, list[tuple[float, dict]]]]:
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    topics: dict[str, list[tuple[float, dict]]] = {t: [] for t in known}
    meta: dict = {}
    channels: dict[int, str] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in channels:
                    topics.setdefault(channels[record.channel_id], []).append(
                        (record.log_time / 1e9, json.loads(record.data))
                    )
                elif isinstance(record, Metadata) and record.name == "curlnav.run":
                    meta = {k: json.loads(v) for k, v in record.metadata.items()}
        except Exception:  # noqa: BLE001 - the cut: mcap fails in whatever way the bytes stop
            pass
    for messages in topics.values():
        messages.sort(key=lambda m: m[0])
    meta["truncated"] = True
    return meta, topics
