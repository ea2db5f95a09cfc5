"""A crash-tolerant rosbag2 (MCAP) writer around rosbags.

Bag layout (what ``ccrl_ros`` bags look like on disk)::

    BAG/                     the folder given as ``bag_path``
      BAG.mcap               one MCAP file, profile ros2, uncompressed chunks
      metadata.yaml          rosbag2 version 9, storage mcap; written by ``close()`` only

Why one file and not one file per episode: a single ``.mcap`` is what rosbag2, Foxglove and
``AnyReader`` expect, and crash tolerance does not need rotation. The MCAP data section is a
sequence of self-delimiting records (schemas, channels, chunks of messages), so a file that
was cut off anywhere still has a valid prefix. ``flush()`` makes sure that prefix reaches the
file: it closes the chunk rosbags is filling (rosbags buffers up to 1 MiB of messages, plus
every new schema and channel record, in memory) and flushes the file object. After ``kill
-9`` the file therefore holds every record written before the last flush, followed by
perhaps a torn record, and has no summary, footer or ``metadata.yaml``.

``ccrl_ros.bag.salvage`` turns such a file back into a complete bag (it rewrites the valid
prefix through this writer, so the result has a summary, an index and a ``metadata.yaml``
with the type hashes), and ``ccrl_ros.bag.reader.open_bag`` does the same into a temporary
folder on the fly, with a warning saying what was recovered.

Flush policy: ``flush_period`` seconds (checked on every ``write()`` and by the caller's
timer via ``maybe_flush()``), plus an explicit ``flush()`` whenever the caller knows a unit
of work ended (the recorder flushes after every episode summary). A flush costs one chunk
(about 100 bytes of index overhead) and one ``write(2)``; ``fsync=True`` adds an
``fsync(2)``, which only matters for power loss, not for a killed process (the page cache
survives the process).

The flush reaches into rosbags' ``McapWriter`` (``chunk``, ``close_chunk()``, ``bio``),
which is not public API; ``open()`` checks that those attributes exist so that a rosbags
upgrade that changes them fails loudly at the start instead of silently losing data.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from types import TracebackType
from typing import Sequence

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError

from ccrl_ros.bag.types import connection_args
from ccrl_ros.errors import BagError

BAG_VERSION = 9


def check_new_bag_path(path: Path | str) -> Path:
    """``path`` as a Path if a bag may be created there; ``BagError`` if it holds anything."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise BagError(f'bag_path {str(path)!r} exists and is not a folder')
        if any(path.iterdir()):
            raise BagError(f'bag_path {str(path)!r} exists and is not empty; '
                           'refusing to overwrite a recording (give a new folder)')
    return path


class BagWriter:
    """Write one rosbag2 folder; see the module docstring for the crash guarantees.

    Use as a context manager, or ``open()`` ... ``close()``. ``close()`` writes the MCAP
    summary and ``metadata.yaml``; an exception inside the ``with`` block still closes the
    bag (unlike rosbags' own Writer, which aborts it), because a partial recording is worth
    keeping.
    """

    def __init__(self, path: Path | str, *, flush_period: float | None = 1.0,
                 fsync: bool = False) -> None:
        self.path = check_new_bag_path(path)
        self.flush_period = flush_period
        self.fsync = fsync
        self._writer: Writer | None = None
        self._connections: dict[tuple[str, str], Connection] = {}
        self.counts: dict[str, int] = {}
        self.message_count = 0
        self.flush_count = 0
        self.flushed_messages = 0   # messages known to be in the file
        self._last_flush = time.monotonic()

    # -- life cycle ----------------------------------------------------------------------

    def open(self) -> BagWriter:
        path = check_new_bag_path(self.path)
        if path.exists():
            path.rmdir()  # rosbags creates the folder itself and refuses an existing one
        writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        try:
            writer.open()
        except WriterError as err:
            raise BagError(f'cannot create bag {str(path)!r}: {err}') from None
        storage = writer.storage
        if not all(hasattr(storage, name) for name in ('chunk', 'close_chunk', 'bio')):
            writer.abort()
            raise BagError('this rosbags version changed its MCAP writer internals; '
                           'ccrl_ros.bag.writer cannot flush it (pin rosbags 0.11)')
        self._writer = writer
        self.flush()  # the MCAP header on disk at once: a bag killed early is still a bag
        return self

    def close(self) -> None:
        """Write the summary, footer and ``metadata.yaml``. Safe to call twice."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()
            self.flushed_messages = self.message_count

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- connections and messages ----------------------------------------------------------

    def add_connection(self, topic: str, msgtype: str, *, qos: Sequence[Qos] = (),
                       msgdef: str | None = None, rihs01: str | None = None) -> Connection:
        """Register ``topic`` with ``msgtype`` (idempotent); returns the rosbags Connection.

        ``msgdef``/``rihs01`` default to ``ccrl_ros.bag.types.connection_args(msgtype)``;
        the salvage passes the definitions found in the damaged file instead.
        """
        writer = self._require_open()
        key = (topic, msgtype)
        if key in self._connections:
            return self._connections[key]
        if msgdef is None or rihs01 is None:
            args = connection_args(msgtype)
            msgdef, rihs01 = args['msgdef'], args['rihs01']
        conn = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01,
                                     offered_qos_profiles=list(qos))
        self._connections[key] = conn
        self.counts.setdefault(topic, 0)
        return conn

    def write(self, conn: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR, with encapsulation header) message."""
        writer = self._require_open()
        writer.write(conn, timestamp, data)
        self.message_count += 1
        self.counts[conn.topic] += 1
        if self.flush_period is not None:
            self.maybe_flush()

    def maybe_flush(self) -> bool:
        """Flush if ``flush_period`` has passed since the last flush; True if it flushed."""
        if (self.flush_period is not None and self._writer is not None
                and time.monotonic() - self._last_flush >= self.flush_period):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Put every message written so far into the file as complete records."""
        writer = self._require_open()
        storage = writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        if self.fsync:
            os.fsync(storage.bio.fileno())
        self.flush_count += 1
        self.flushed_messages = self.message_count
        self._last_flush = time.monotonic()

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagError(f'bag {str(self.path)!r} is not open for writing')
        return self._writer
