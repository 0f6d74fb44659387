"""A fake serial device served on the master side of a pty, with unplug, replug and silence.

The driver opens `path`, a stable symlink to the current pty slave (like a udev by-id link):
unplugging closes the pty, so the driver's next read fails exactly as on a real USB unplug,
and replugging creates a new pty behind the same path.
"""

from __future__ import annotations

import errno
import os
import select
import shutil
import tempfile
import threading
import time
import tty


class PtyDevice:
    """Base of the fakes: subclasses implement `on_receive(data)` and optionally `on_tick(now)`."""

    tick = 0.002  # seconds between on_tick calls while idle

    def __init__(self, name: str = "dev"):
        self._dir = tempfile.mkdtemp(prefix=f"curlnav-fake-{name}-")
        self.path = os.path.join(self._dir, name)
        self._master: int | None = None
        self._slave: int | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._faults: dict[str, int] = {}
        self._lock = threading.Lock()
        self.silent = False
        self.bytes_received = 0
        self.bytes_sent = 0

    # -- life cycle -------------------------------------------------------------------------
    def start(self) -> "PtyDevice":
        self._plug()
        return self

    def __enter__(self) -> "PtyDevice":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes pass through untouched
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        link = self.path + ".new"
        try:
            os.unlink(link)
        except FileNotFoundError:
            pass
        os.symlink(os.ttyname(slave), link)
        os.replace(link, self.path)
        self.on_plug()
        # A fresh stop flag per plug: a serving thread of an earlier plug can never resume.
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._serve, args=(master, self._stop), name=f"fake:{self.path}", daemon=True
        )
        self._thread.start()

    def unplug(self) -> None:
        """The cable is pulled: the pty closes and the path disappears."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass

    def replug(self) -> None:
        """The cable goes back in: a fresh device (power-on state) behind the same path."""
        if self.plugged:
            self.unplug()
        self.reset()
        self._plug()

    def close(self) -> None:
        self.unplug()
        shutil.rmtree(self._dir, ignore_errors=True)

    # -- faults -----------------------------------------------------------------------------
    def inject(self, fault: str, count: int = 1) -> None:
        """Arm a one-shot fault for the next `count` occasions (names are per device)."""
        if fault not in self.FAULTS:
            raise ValueError(f"unknown fault {fault!r} for {type(self).__name__}; known: {sorted(self.FAULTS)}")
        with self._lock:
            self._faults[fault] = self._faults.get(fault, 0) + count

    def take_fault(self, fault: str) -> bool:
        with self._lock:
            left = self._faults.get(fault, 0)
            if left:
                self._faults[fault] = left - 1
            return bool(left)

    FAULTS: frozenset[str] = frozenset()

    # -- hooks for subclasses -----------------------------------------------------------------
    def reset(self) -> None:
        """Back to the power-on state."""

    def on_plug(self) -> None:
        """Called when a (new) pty is ready."""

    def on_receive(self, data: bytes) -> None:
        raise NotImplementedError

    def on_tick(self, now: float) -> None:
        """Called every `tick` seconds: streaming devices send from here."""

    # -- byte pump ------------------------------------------------------------------------------
    def send(self, data: bytes) -> None:
        """Write to the host; blocks while the host is not reading, gives up on unplug/stop."""
        if self.silent or self._master is None:
            return
        view = memoryview(data)
        while view and not self._stop.is_set():
            try:
                n = os.write(self._master, view)
                view = view[n:]
                self.bytes_sent += n
            except BlockingIOError:
                select.select([], [self._master], [], 0.05)
            except OSError as exc:
                if exc.errno in (errno.EIO, errno.EBADF):
                    return
                raise

    def _serve(self, master: int, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                readable, _, _ = select.select([master], [], [], self.tick)
            except (OSError, ValueError):
                return
            if readable:
                try:
                    data = os.read(master, 4096)
                except BlockingIOError:
                    data = b""
                except OSError:
                    return
                if data and not stop.is_set():
                    self.bytes_received += len(data)
                    self.on_receive(data)
            if not stop.is_set():
                self.on_tick(time.monotonic())
