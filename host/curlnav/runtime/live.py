"""The live view: the run's topics streamed to Foxglove over its WebSocket protocol, while it runs.

    view = LiveView(target, guidance_config, mount=runtime.mount, port=8765)   # 127.0.0.1
    print(view.url)    # ws://127.0.0.1:8765: Foxglove, "Open connection", "Foxglove WebSocket"

The messages are those of the run log (`curlnav.runtime.topics`, the same JSON and schemas),
served by foxglove-sdk's WebSocket server. It binds to 127.0.0.1 unless another host is asked
for: the robot's data stays on the robot unless its user opens it up. `Sinks` feeds one
runtime's calls to the recorder and the live view together; `make_sinks` builds what a run asked
for (`curlnav run --log/--no-log/--foxglove`, the twin).
"""

from __future__ import annotations

import threading
from pathlib import Path

from curlnav.runtime.log import McapRecorder, TopicSink
from curlnav.runtime.topics import SCHEMAS

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class LiveViewError(RuntimeError):
    """The live view's server could not start (the port taken, a host that is not ours...)."""


def parse_address(text: str | int) -> tuple[str, int]:
    """`[HOST:]PORT` -> (host, port); the host is 127.0.0.1 unless given. Port 0: any free one."""
    text = str(text).strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    host = host.strip("[]")  # [::1]:8765
    if sep and not host:
        raise ValueError(f"--foxglove {text!r}: empty host before ':' (write PORT or HOST:PORT)")
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"--foxglove {text!r}: the port must be a whole number, got {port!r}") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"--foxglove {text!r}: the port must be 0..65535 (0: any free port)")
    return host, number


class LiveView(TopicSink):
    """A Foxglove WebSocket server publishing the run's topics (`close()` stops it)."""

    def __init__(
        self,
        target,
        guidance_config=None,
        *,
        mount=None,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        name: str = "curlnav",
    ):
        import foxglove

        super().__init__(target, guidance_config, mount)
        self.host = host
        self._context = foxglove.Context()  # its own channels: several views can run at once
        self._channels = {
            topic: foxglove.Channel(topic, schema=schema, context=self._context) for topic, schema in SCHEMAS.items()
        }
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._context)
        except Exception as exc:  # foxglove's own error type for a bind that failed
            for channel in self._channels.values():
                channel.close()
            raise LiveViewError(f"live view: cannot serve on {host}:{port}: {exc}") from None
        self.port = self._server.port
        self._lock = threading.Lock()
        self._closed = False

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def hint(self) -> str:
        return f"live view: {self.url} (in Foxglove: Open connection, Foxglove WebSocket, this URL)"

    def write(self, topic: str, log_ns: int, data: bytes) -> None:
        if not self._closed:
            self._channels[topic].log(data, log_time=log_ns)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._server.stop()
        for channel in self._channels.values():
            channel.close()


class Sinks(TopicSink):
    """One object for the runtime that feeds several sinks: each message is built and encoded
    once and written to all of them."""

    def __init__(self, sinks, target, guidance_config=None, mount=None):
        super().__init__(target, guidance_config, mount)
        self.sinks = list(sinks)

    def write(self, topic: str, log_ns: int, data: bytes) -> None:
        for sink in self.sinks:
            sink.write(topic, log_ns, data)

    def _emit(self, messages) -> None:
        super()._emit(messages)
        for sink in self.sinks:  # each sink's count says what reached it
            with sink._count_lock:
                sink.messages += len(messages)

    def of(self, kind):
        """The first sink of a kind (McapRecorder, LiveView), or None."""
        return next((s for s in self.sinks if isinstance(s, kind)), None)

    @property
    def recorder(self) -> McapRecorder | None:
        return self.of(McapRecorder)

    @property
    def live(self) -> LiveView | None:
        return self.of(LiveView)

    def close(self) -> None:
        for sink in self.sinks:
            sink.close()


def make_sinks(
    log_path: str | Path | None, target, guidance=None, foxglove=None, *, mount=None, config=None, announce=print
) -> Sinks | None:
    """The sinks a run asked for: an MCAP log at `log_path` (None: no log), a live view at
    `foxglove` (None: none; else "[HOST:]PORT", a port number or (host, port)); None when
    neither. guidance: the run's GuidanceConfig; mount: its LidarMount; config: its
    RuntimeConfig (kept in the log's metadata). `announce` is given the lines that say where
    the log and the view are.
    Raises ValueError for a bad address, LiveViewError when the server cannot start, OSError
    when the log cannot be created."""
    sinks: list[LiveView | McapRecorder] = []
    if foxglove is not None:
        host, port = foxglove if isinstance(foxglove, tuple) else parse_address(foxglove)
        view = LiveView(target, guidance, mount=mount, host=host, port=port)
        sinks.append(view)
    if log_path is not None:
        log_path = Path(log_path)
        try:
            log_path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(McapRecorder(log_path, target, guidance, mount=mount, runtime_config=config))
        except OSError:
            for s in sinks:
                s.close()
            raise
    if not sinks:
        return None
    for s in sinks:
        if isinstance(s, LiveView):
            announce(s.hint)
        else:
            announce(f"log: recording to {s.path}")
    return Sinks(sinks, target, guidance, mount)


def describe(sinks: Sinks | None) -> str:
    """One line on where a run's messages went, for the end of a run."""
    if sinks is None:
        return "log: none (--no-log)"
    parts = []
    if sinks.recorder is not None:
        parts.append(f"log: {sinks.recorder.path} ({sinks.recorder.messages} messages)")
    if sinks.live is not None:
        parts.append(f"live view: {sinks.live.url} ({sinks.live.messages} messages published)")
    return "; ".join(parts)


__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LiveView",
    "LiveViewError",
    "Sinks",
    "describe",
    "make_sinks",
    "parse_address",
]
