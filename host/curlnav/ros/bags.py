"""Opening a ROS bag of either ROS, and what is wrong with one, in one line.

A ROS 1 bag is a `.bag` file; a ROS 2 bag is a folder with `metadata.yaml` and its MCAP or
SQLite storage. `open_bag` checks what a caller needs (topics and their types) before a single
message is read, and every failure, from a missing topic to a file cut short, is a `BagError`
whose message names the bag and what is missing or wrong.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


class BagError(ValueError):
    """A bag that cannot be used: the message says which and why, in one line."""


def _one_line(exc: BaseException) -> str:
    def flat(args: tuple[Any, ...]) -> list[str]:
        return [x for a in args for x in (flat(a) if isinstance(a, tuple) else [str(a)])]

    text = " ".join(flat(exc.args)) if exc.args else type(exc).__name__
    return " ".join(text.split()) or type(exc).__name__


def bag_kind(path: Path) -> str:
    """ "ROS 1" or "ROS 2" for a path that looks like a bag, BagError otherwise."""
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise BagError(f"{path}: a folder without metadata.yaml is not a ROS 2 bag")
        return "ROS 2"
    if path.is_file():
        if path.suffix != ".bag":
            hint = " (give its folder, the one with metadata.yaml)" if path.suffix in (".mcap", ".db3") else ""
            raise BagError(f"{path}: not a ROS 1 .bag file{hint}")
        return "ROS 1"
    raise BagError(f"{path}: no such bag")


@contextmanager
def open_bag(path: str | Path, wanted: list[tuple[str, str, str]]) -> Iterator[Any]:
    """An open `rosbags.highlevel.AnyReader` of the bag at `path`, checked to hold every topic
    of `wanted` ([(topic, type, what it is for)]) with that type ("sensor_msgs/msg/LaserScan":
    rosbags names ROS 1 types the same way)."""
    from rosbags.highlevel import AnyReader

    from curlnav.ros.msgs import typestore

    path = Path(path)
    kind = bag_kind(path)
    try:
        reader = AnyReader([path], default_typestore=typestore(2) if kind == "ROS 2" else None)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags' and the storage's errors alike
        raise BagError(f"{path}: not a readable {kind} bag, cut short or damaged ({_one_line(exc)})") from None
    try:
        topics = reader.topics
        for topic, msgtype, what in wanted:
            info = topics.get(topic)
            if info is None:
                have = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topics.items())) or "none"
                raise BagError(f"{path}: no topic {topic} ({what}, {msgtype}); the bag has: {have}")
            if info.msgtype != msgtype:
                raise BagError(f"{path}: topic {topic} is {info.msgtype}, not {msgtype} ({what})")
            if info.msgcount == 0:
                raise BagError(f"{path}: topic {topic} ({what}) has no messages")
        yield reader
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001 - closing a broken bag must not hide why it broke
            pass


def read_messages(reader: Any, path: Path, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    """(topic, bag time ns, decoded message) of `topics`, in time order; a message that does
    not decode, or storage that ends early, is a BagError."""
    conns = [c for c in reader.connections if c.topic in topics]
    try:
        for conn, t, raw in reader.messages(connections=conns):
            yield conn.topic, int(t), reader.deserialize(raw, conn.msgtype)
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - a cut or corrupt file fails in whatever way
        raise BagError(f"{path}: the bag ends or breaks while reading it ({_one_line(exc)})") from None
