"""Reading robot logs without ROS: ROS 1 ``.bag``, ROS 2 bag folders (sqlite3 or mcap storage)
and plain ``.mcap`` files, through ``rosbags`` (``pip install hsr[bags]``).

:class:`Bag` opens any of them, names its format, lists its topics and iterates the
deserialized messages of chosen topics in log order. Errors (:class:`BagError`, a
``ValueError``) name the path or the topic.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["BagError", "Bag", "FORMATS", "bag_format", "Message", "require_rosbags"]

#: The log formats hsr reads and writes: a ROS 1 bag file, a ROS 2 bag folder with sqlite3 or
#: mcap storage, a plain MCAP file (ROS 2 messages in CDR, no metadata.yaml).
FORMATS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap")


class BagError(ValueError):
    """A log that cannot be read as asked: missing file or topic, wrong type, bad field."""


def require_rosbags():
    """Import ``rosbags`` or say how to install it."""
    try:
        import rosbags  # noqa: F401
        from rosbags.highlevel import AnyReader  # noqa: F401
    except ImportError:
        raise ImportError(
            "reading and writing robot logs needs the 'rosbags' package: pip install 'hsr[bags]'"
        ) from None


def bag_format(path: str | os.PathLike) -> str:
    """The format of an existing log at ``path`` (one of :data:`FORMATS`)."""
    p = Path(path)
    if p.is_dir():
        if not (p / "metadata.yaml").is_file():
            raise BagError(f"{p}: a folder without metadata.yaml is not a ROS 2 bag")
        storage = (p / "metadata.yaml").read_text(errors="replace")
        return "ros2-mcap" if "storage_identifier: mcap" in storage else "ros2-sqlite3"
    if not p.exists():
        raise BagError(f"{p}: no such file or folder")
    if p.suffix in (".bag", ".mcap"):
        return "ros1" if p.suffix == ".bag" else "mcap"
    if p.suffix.lower() in (".bag", ".mcap"):
        # rosbags tells a file's format by its lower-case suffix alone
        raise BagError(f"{p}: rename it to {p.stem}{p.suffix.lower()} (a log's suffix is read in lower case)")
    raise BagError(f"{p}: not a log hsr reads (a .bag file, a .mcap file or a ROS 2 bag folder)")


@dataclass(frozen=True)
class Message:
    """One deserialized message: its topic, ROS type, log time (ns) and the message object."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


class Bag:
    """An open log (a context manager). ``Bag(path)`` accepts any of :data:`FORMATS`."""

    def __init__(self, path: str | os.PathLike) -> None:
        require_rosbags()
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        self.format = bag_format(self.path)
        # Bags without embedded definitions fall back to the newest ROS 2 types.
        self._reader = AnyReader([self.path], default_typestore=get_typestore(Stores.LATEST))
        try:
            self._reader.open()
        except Exception as e:  # rosbags raises its own error types
            raise BagError(f"{self.path}: cannot open the log: {e}") from None
        self.topics: dict[str, str] = {}
        #: every message type each topic's connections carry (a well-formed log: one each)
        self.topic_types: dict[str, tuple[str, ...]] = {}
        for c in self._reader.connections:
            self.topics.setdefault(c.topic, c.msgtype)
            if c.msgtype not in self.topic_types.get(c.topic, ()):
                self.topic_types[c.topic] = (*self.topic_types.get(c.topic, ()), c.msgtype)
        if not self.topics or self._reader.message_count == 0:
            self.close()
            raise BagError(f"{self.path}: the log is empty (no messages)")

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._reader.stack is not None:
            self._reader.close()

    @property
    def message_count(self) -> int:
        return int(self._reader.message_count)

    def count(self, topic: str) -> int:
        """Messages on ``topic``."""
        return sum(c.msgcount for c in self._reader.connections if c.topic == topic)

    def check_topic(self, topic: str, msgtypes: Sequence[str], what: str) -> str:
        """The type of ``topic``, which must exist, carry one message type (a log may hold
        several connections of a topic) and be one of ``msgtypes`` (ROS 2 names,
        ``pkg/msg/Name``); ``what`` names the flag or role in the error."""
        if topic not in self.topics:
            have = ", ".join(f"{t} ({m})" for t, m in sorted(self.topics.items()))
            raise BagError(f"{what} {topic}: no such topic in {self.path} (topics: {have})")
        types = self.topic_types[topic]
        if len(types) > 1:
            raise BagError(
                f"{what} {topic}: carries {len(types)} message types ({', '.join(types)}); a topic must carry one type"
            )
        t = self.topics[topic]
        if t not in msgtypes:
            raise BagError(f"{what} {topic}: has type {t}, expected {' or '.join(msgtypes)}")
        if self.count(topic) == 0:
            raise BagError(f"{what} {topic}: no messages")
        return t

    def messages(self, topics: Sequence[str]) -> Iterator[Message]:
        """The messages of ``topics``, deserialized, in log-time order."""
        conns = [c for c in self._reader.connections if c.topic in set(topics)]
        if not conns:  # rosbags reads every topic when given none
            return
        it = self._reader.messages(connections=conns)
        while True:
            # A damaged file fails while it is read (sqlite3, struct, rosbags' own errors):
            # only the reader's own errors are caught here, never the caller's.
            try:
                conn, t, raw = next(it)
            except StopIteration:
                return
            except Exception as e:
                raise BagError(f"{self.path}: cannot read the log (damaged?): {type(e).__name__}: {e}") from None
            try:
                msg = self._reader.deserialize(raw, conn.msgtype)
            except Exception as e:
                raise BagError(f"{conn.topic}: cannot decode a {conn.msgtype} message: {e}") from None
            yield Message(conn.topic, conn.msgtype, int(t), msg)
