"""A crash-tolerant rosbag2 (MCAP) writer on the ``mcap`` library's public API.

Bag layout (what ``ccrl_ros`` bags look like on disk):

    BAG/                     the folder given as ``bag_path``
      BAG.mcap               one MCAP file, profile ros2, uncompressed chunks with CRCs
      metadata.yaml          rosbag2 version 9, storage mcap; written by ``close()`` only

The ``.mcap`` is written by ``mcap.writer.Writer`` (profile ``ros2``, schemas ``ros2msg`` or
``ros2idl``, channels ``cdr`` with the ``offered_qos_profiles`` metadata rosbag2 writes), with
every chunk's CRC (``enable_crcs``) and the data section's CRC (``enable_data_crcs``), so that
``bag.scan.check_bag`` notices any byte changed after the fact. Its first record after the
header is an MCAP metadata record ``ccrl_ros.recording`` holding a random ``recording_id``:
the salvage uses it to refuse mixing the files of two recordings. ``close()`` adds the
``rosbag2`` metadata record (the serialized ``metadata.yaml``, as rosbag2 does), then the
summary and footer, then writes ``metadata.yaml`` (type hashes and QoS as rosbag2 Jazzy).

Why one file and not one file per episode: a single ``.mcap`` is what rosbag2, Foxglove and
``AnyReader`` expect, and crash tolerance does not need rotation. The MCAP data section is a
sequence of self-delimiting records (schemas, channels, chunks of messages), so a file that
was cut off anywhere still has a valid prefix. ``flush()`` makes sure that prefix reaches the
file: it calls the library's ``Writer.flush()``, which finishes the chunk in progress (the
writer buffers up to ``CHUNK_SIZE`` bytes of messages, and every new schema and channel
record, in memory), writes it and flushes the file object. After ``kill -9`` the file
therefore holds every record written before the last flush, followed by perhaps a torn
record, and has no summary, footer or ``metadata.yaml``. (A channel registered after the last
flush that never carried a message is not in such a file: the library writes schema and
channel records with the first chunk that holds a message.)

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
"""
from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Sequence

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

from ccrl_ros.bag.types import IDL_SEP, connection_args
from ccrl_ros.errors import BagError

BAG_VERSION = 9
CHUNK_SIZE = 1 << 20        # bytes of messages buffered before a chunk is written anyway
RECORDING_METADATA = 'ccrl_ros.recording'
LIBRARY = f'ccrl_ros; {LIBRARY_IDENTIFIER}'
"""The MCAP header's ``library``: the reader expects CRCs in files that carry it."""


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


def _yaml() -> YAML:
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    return yaml


def qos_text(qos: Sequence[Qos]) -> str:
    """The ``offered_qos_profiles`` channel metadata: rosbag2 v9's YAML list of profiles."""
    stream = StringIO()
    _yaml().dump(dump_qos_v9(list(qos)), stream)
    return stream.getvalue().strip()


@dataclass(eq=False)
class BagConnection:
    """One topic and type of the bag (the MCAP channel ``id``)."""

    id: int
    topic: str
    msgtype: str
    msgdef: str
    rihs01: str
    qos: list[Qos] = field(default_factory=list)
    count: int = 0


class BagWriter:
    """Write one rosbag2 folder; see the module docstring for the crash guarantees.

    Use as a context manager, or ``open()`` ... ``close()``. ``close()`` writes the MCAP
    summary and ``metadata.yaml``; an exception inside the ``with`` block still closes the
    bag, because a partial recording is worth keeping.
    """

    def __init__(self, path: Path | str, *, flush_period: float | None = 1.0,
                 fsync: bool = False, recording_id: str | None = None) -> None:
        self.path = check_new_bag_path(path)
        self.flush_period = flush_period
        self.fsync = fsync
        self.recording_id = recording_id or uuid.uuid4().hex
        self._writer: Writer | None = None
        self._file: IO[bytes] | None = None
        self._schemas: dict[str, int] = {}
        self._connections: dict[tuple[str, str], BagConnection] = {}
        self.counts: dict[str, int] = {}
        self.message_count = 0
        self.flush_count = 0
        self.flushed_messages = 0   # messages known to be in the file
        self.start_time: int | None = None
        self.end_time: int | None = None
        self._last_flush = time.monotonic()

    @property
    def mcap_path(self) -> Path:
        return self.path / f'{self.path.name}.mcap'

    # -- life cycle ----------------------------------------------------------------------

    def open(self) -> BagWriter:
        path = check_new_bag_path(self.path)
        try:
            path.mkdir(parents=True, exist_ok=True)
            fobj = self.mcap_path.open('xb')
        except OSError as err:
            raise BagError(f'cannot create bag {str(path)!r}: {err.strerror or err}') from None
        writer = Writer(fobj, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE,
                        enable_crcs=True, enable_data_crcs=True)
        writer.start(profile='ros2', library=LIBRARY)
        writer.add_metadata(RECORDING_METADATA, {'recording_id': self.recording_id})
        self._writer, self._file = writer, fobj
        self.flush()  # the MCAP header on disk at once: a bag killed early is still a bag
        return self

    def close(self) -> None:
        """Write the summary, footer and ``metadata.yaml``. Safe to call twice."""
        writer, fobj = self._writer, self._file
        self._writer = self._file = None
        if writer is None or fobj is None:
            return
        try:
            text = self._metadata_text()
            writer.add_metadata('rosbag2', {'serialized_metadata': text})
            writer.finish()
            fobj.flush()
            if self.fsync:
                os.fsync(fobj.fileno())
        finally:
            fobj.close()
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(text, 'utf8')
        tmp.replace(self.path / 'metadata.yaml')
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
                       msgdef: str | None = None, rihs01: str | None = None
                       ) -> BagConnection:
        """Register ``topic`` with ``msgtype`` (idempotent); returns its connection.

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
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            encoding = 'ros2idl' if msgdef.startswith(f'{IDL_SEP}IDL: ') else 'ros2msg'
            schema_id = writer.register_schema(msgtype, encoding, msgdef.encode())
            self._schemas[msgtype] = schema_id
        cid = writer.register_channel(topic, 'cdr', schema_id,
                                      {'offered_qos_profiles': qos_text(qos)})
        conn = BagConnection(cid, topic, msgtype, msgdef, rihs01, list(qos))
        self._connections[key] = conn
        self.counts.setdefault(topic, 0)
        return conn

    @property
    def connections(self) -> list[BagConnection]:
        return list(self._connections.values())

    def write(self, conn: BagConnection, timestamp: int, data: bytes | memoryview,
              publish_time: int | None = None) -> None:
        """Append one serialized (CDR, with encapsulation header) message.

        ``timestamp`` is the MCAP log time (the receive time); ``publish_time`` the sender's
        (defaults to ``timestamp``, as rosbags wrote it).
        """
        writer = self._writer
        if writer is None:
            raise BagError(f'bag {str(self.path)!r} is not open for writing')
        # mcap writes any bytes-like buffer as it is; its annotation says bytes.
        writer.add_message(conn.id, timestamp, data,  # type: ignore[arg-type]
                           timestamp if publish_time is None else publish_time)
        conn.count += 1
        self.message_count += 1
        self.counts[conn.topic] += 1
        if self.start_time is None or timestamp < self.start_time:
            self.start_time = timestamp
        if self.end_time is None or timestamp > self.end_time:
            self.end_time = timestamp
        if self.flush_period is not None and \
                time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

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
        writer.flush()
        if self.fsync:
            assert self._file is not None
            os.fsync(self._file.fileno())
        self.flush_count += 1
        self.flushed_messages = self.message_count
        self._last_flush = time.monotonic()

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagError(f'bag {str(self.path)!r} is not open for writing')
        return self._writer

    # -- metadata.yaml ---------------------------------------------------------------------

    def _metadata_text(self) -> str:
        start = self.start_time if self.start_time is not None else 0
        duration = (self.end_time - start) if self.end_time is not None else 0
        info: dict[str, Any] = {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [self.mcap_path.name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': dump_qos_v9(c.qos),
                                    'type_description_hash': c.rihs01},
                 'message_count': c.count}
                for c in self._connections.values()],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': self.mcap_path.name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self.message_count}],
            'custom_data': {'ccrl_ros.recording_id': self.recording_id},
            'ros_distro': 'jazzy',
        }
        stream = StringIO()
        _yaml().dump({'rosbag2_bagfile_information': info}, stream)
        return stream.getvalue()
