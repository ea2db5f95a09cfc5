"""Read an MCAP file record by record and check that its index tells the truth.

``FileScan(path).items()`` walks the file with ``mcap.stream_reader.StreamReader`` (chunks
are broken up with the library's ``breakup_chunk``, their CRCs checked) and yields the
schemas, channels and messages of every chunk that is intact, in file order. While it walks,
it records what it finds, so that afterwards

* ``good_end`` is the offset after the last complete record of the data section and
  ``problem`` says why the walk stopped early (a torn record, garbage, a damaged chunk whose
  framing is gone);
* ``dropped`` lists the chunks that were read but not trusted (a CRC that does not match, no
  CRC in a file whose writer writes them, a byte-identical copy of an earlier chunk), with the
  number of messages each held;
* ``skipped`` lists the stretches that could not be read at all (a chunk whose length is
  impossible), each with where the walk went on: the next chunk in the summary's chunk
  index;
* ``closed`` says whether the file has its data end, summary and footer, and
  ``index_problems()`` lists every way the summary disagrees with the data: the chunk
  indexes (offset, length, time range, sizes, channels), the statistics (message counts per
  channel, time range, chunk count), the repeated schemas and channels, the message indexes
  after each chunk, the summary CRC, the data section CRC and the footer's offsets.

Nothing here trusts the index: a reader that did (rosbags' ``AnyReader``, ``mcap``'s
``make_reader``) reads a bag whose chunk index was changed as a shorter bag without a word,
which is why ``ccrl_ros.bag.reader`` and ``ccrl bag-repair`` check with this first.

``mcap_files`` / ``recording_id`` / ``check_bag`` work on a bag folder. No rclpy import.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Iterator

from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          MessageIndex, Metadata, Schema, Statistics)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC

from ccrl_ros.bag.writer import LIBRARY, RECORDING_METADATA
from ccrl_ros.errors import BagError
from ccrl_ros.yaml_input import read_yaml

MAGIC = MCAP0_MAGIC
SHOW = 3   # problems of one kind listed before "and N more"

# What a damaged file makes the library raise: its own errors, and those of the struct,
# text and decompression code it calls on bytes that are not what they claim to be.
DAMAGE = (McapError, struct.error, UnicodeDecodeError, ValueError, RuntimeError,
          MemoryError, OverflowError, KeyError)


def record_size(record: Any) -> int:
    """Bytes ``record`` takes in a file (opcode and length included), as the library
    writes it."""
    if isinstance(record, Message):
        return 9 + 22 + len(record.data)
    if isinstance(record, Chunk):
        return 9 + 8 + 8 + 8 + 4 + 4 + len(record.compression.encode()) + 8 + len(record.data)
    builder = RecordBuilder()
    record.write(builder)
    return builder.count


@dataclass
class ChunkScan:
    """One chunk record of the data section and what it holds."""

    offset: int
    length: int
    record: Chunk
    counts: dict[int, int] = field(default_factory=dict)
    start_time: int | None = None     # of its messages, None if it holds none
    end_time: int | None = None
    index: dict[int, list[tuple[int, int]]] | None = None
    """``{channel: [(log time, offset in the chunk)]}`` as recomputed from its records (None
    if it holds records this reader does not know, whose sizes it cannot tell)."""
    found_index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    found_index_offsets: dict[int, int] = field(default_factory=dict)
    index_length: int = 0
    problem: str = ''                 # why its messages were dropped ('' if they were not)

    @property
    def messages(self) -> int:
        return sum(self.counts.values())


@dataclass
class Skip:
    """Bytes ``start`` to ``end`` of the data section, unreadable (``reason``): the walk went
    on at ``end``, the next chunk that the summary's chunk index locates."""

    start: int
    end: int
    reason: str
    messages: int | None = None
    """Messages lost with it, as the message indexes of the chunks it covered count them
    (None: unknown)."""
    times: tuple[int, int] | None = None
    """Log times (ns) of the first and last message lost, from the chunk index."""


class FileScan:
    """Walks one MCAP file; see the module docstring."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = path.stat().st_size
        self.header: Header | None = None
        self.recording_id: str | None = None
        self.good_end = 0          # offset after the last complete record of the data section
        self.closed = False        # the data end, summary and footer were all read
        self.data_end: int | None = None   # offset of the DataEnd record
        self.problem = ''          # why the walk stopped before the data end ('' if it did not)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkScan] = []
        self.dropped: list[ChunkScan] = []
        self.loose_messages: dict[int, int] = {}   # messages outside chunks, by channel
        self.messages = 0          # messages yielded
        self.first_time: int | None = None
        self.last_time: int | None = None
        self.stray: list[str] = []   # records of the data section that do not belong there
        self.skipped: list[Skip] = []
        """Unreadable stretches of the data section the walk went past, to the next chunk the
        summary's chunk index locates."""
        # The summary section, as found.
        self.data_end_record: DataEnd | None = None
        self.summary_schemas: dict[int, Schema] = {}
        self.summary_channels: dict[int, Channel] = {}
        self.statistics: Statistics | None = None
        self.chunk_indexes: list[ChunkIndex] = []
        self.footer: Footer | None = None
        self.footer_offset: int | None = None
        self.summary_problem = ''
        self.trailing = 0          # bytes after the closing magic

    @property
    def expects_crcs(self) -> bool:
        """True if the file's writer writes chunk, data and summary CRCs (ours does)."""
        return self.header is not None and self.header.library.startswith(LIBRARY.split(';')[0])

    # -- the walk --------------------------------------------------------------------------

    def items(self) -> Iterator[tuple[str, Any]]:
        """``('schema', Schema)``, ``('channel', Channel)``, ``('message', Message)`` of the
        intact part of the file, in file order. ``BagError`` if it is not an MCAP file or
        not of the ros2 profile."""
        with self.path.open('rb') as fobj:
            magic = fobj.read(8)
            if magic != MAGIC:
                if len(magic) == 8 or not MAGIC.startswith(magic):
                    raise BagError(f'{self.path}: not an MCAP file (bad magic)')
                # A recorder killed before its first flush leaves 0 bytes (or part of the
                # magic).
                self.problem = 'no MCAP header: killed before the first flush'
                return
            fobj.seek(0)
            self.good_end = 8
            yield from self._walk(fobj)

    def _walk(self, fobj: BinaryIO) -> Iterator[tuple[str, Any]]:
        # The file's position after each record is where the next one starts: the reader
        # reads through the file object itself, nothing ahead.
        reader = StreamReader(fobj, emit_chunks=True, record_size_limit=max(self.size, 1))
        records = reader.records
        pending_index: ChunkScan | None = None   # the chunk whose message indexes follow
        in_summary = False
        start = 8
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except DAMAGE as err:
                what = 'torn record at the end of the file' if fobj.tell() >= self.size \
                    else f'unreadable record ({_one_line(err)})'
                if in_summary:
                    self.summary_problem = f'summary: {what}'
                    return
                skip = self._skip_to_next_chunk(start, what)
                if skip is None:
                    self.problem = what
                    return
                # The summary's chunk index locates a later chunk: read on from there.
                self.skipped.append(skip)
                pending_index = None
                fobj.seek(skip.end)
                records = StreamReader(fobj, skip_magic=True, emit_chunks=True,
                                       record_size_limit=max(self.size, 1)).records
                start = skip.end
                continue
            end = fobj.tell()
            if in_summary:
                self._summary_record(record, end)
                start = end
                continue
            if isinstance(record, MessageIndex):
                if pending_index is None:
                    self.stray.append(f'a message index at byte {start} follows no chunk')
                else:
                    pending_index.found_index[record.channel_id] = list(record.records)
                    pending_index.found_index_offsets[record.channel_id] = start
                    pending_index.index_length = end - (pending_index.offset
                                                        + pending_index.length)
                self.good_end = end
                start = end
                continue
            pending_index = None
            if isinstance(record, (Schema, Channel, Message)) and self.chunks:
                # A file that holds its messages in chunks never writes one outside them
                # after: such a record is the disk's garbage after a killed writer's last
                # chunk (5000 random bytes once parsed as an observation), not data.
                self.problem = f'a {type(record).__name__} record outside any chunk at byte ' \
                    f'{start}, after the chunks: read as garbage'
                return
            yield from self._data_record(record, start, end)
            if isinstance(record, Chunk):
                pending_index = self.chunks[-1]
            in_summary = isinstance(record, (DataEnd, Footer))
            if not in_summary:
                self.good_end = end
            start = end
        if not in_summary:
            return
        if self.footer is None:
            self.summary_problem = self.summary_problem or 'no footer'
            return
        self.closed = True
        self.trailing = self.size - fobj.tell()

    def _data_record(self, record: Any, start: int, end: int) -> Iterator[tuple[str, Any]]:
        """One record of the data section (from byte ``start`` to ``end``): what it
        tells is noted, the schemas, channels and messages it holds are yielded."""
        if isinstance(record, Header):
            if self.header is not None:
                self.stray.append(f'a second header at byte {start}')
            else:
                self.header = record
                if record.profile != 'ros2':
                    raise BagError(f'{self.path}: MCAP profile {record.profile!r}, '
                                   'not ros2')
        elif isinstance(record, Chunk):
            offset = end - record_size(record)
            if offset != start:
                self.stray.append(f'{offset - start} bytes of unknown records before the '
                                  f'chunk at byte {offset}')
            chunk = ChunkScan(offset, end - offset, record)
            items = self._chunk(chunk)
            self.chunks.append(chunk)
            if chunk.problem:
                self.dropped.append(chunk)
            else:
                yield from items
        elif isinstance(record, (Schema, Channel, Message)):
            item = self._item(record)
            if item is not None:
                if isinstance(record, Message):
                    self.loose_messages[record.channel_id] = \
                        self.loose_messages.get(record.channel_id, 0) + 1
                yield item
        elif isinstance(record, Metadata):
            if record.name == RECORDING_METADATA and self.recording_id is None:
                self.recording_id = record.metadata.get('recording_id')
        elif isinstance(record, DataEnd):
            self.data_end = end - record_size(record)
            self.data_end_record = record
        elif isinstance(record, Footer):
            # A footer without a data end: the summary is the footer alone.
            self._summary_record(record, end)
            self.data_end = end - record_size(record)
        else:
            self.stray.append(f'a {type(record).__name__} record at byte {start} in the '
                              'data section')

    def _summary_record(self, record: Any, end: int) -> None:
        if isinstance(record, Schema):
            self.summary_schemas[record.id] = record
        elif isinstance(record, Channel):
            self.summary_channels[record.id] = record
        elif isinstance(record, Statistics):
            self.statistics = record
        elif isinstance(record, ChunkIndex):
            self.chunk_indexes.append(record)
        elif isinstance(record, Footer):
            self.footer = record
            self.footer_offset = end - record_size(record)

    def _chunk(self, chunk: ChunkScan) -> list[tuple[str, Any]]:
        """The items of ``chunk`` (parsed completely before anything is yielded: a damaged
        chunk is dropped as a whole); sets ``chunk.problem`` instead of raising."""
        rec = chunk.record
        try:
            records = breakup_chunk(rec, validate_crc=True)
        except CRCValidationError as err:
            chunk.problem = (f'failed its CRC check (stored {err.expected:#010x}, its bytes give '
                             f'{err.actual:#010x})')
            try:   # how many messages are lost with it, if its records still parse
                chunk.counts = _counts(breakup_chunk(rec, validate_crc=False))
            except Exception:  # noqa: BLE001 - nothing to count: the report says "unknown number"
                pass
            return []
        except DAMAGE as err:
            chunk.problem = f'damaged ({_one_line(err)})'
            return []
        except Exception as err:  # noqa: BLE001 - each decompressor has its own errors
            chunk.problem = f'cannot be decompressed ({_one_line(err)})'
            return []
        index: dict[int, list[tuple[int, int]]] | None = {}
        pos = 0
        for r in records:
            if isinstance(r, Message):
                chunk.counts[r.channel_id] = chunk.counts.get(r.channel_id, 0) + 1
                t = r.log_time
                chunk.start_time = t if chunk.start_time is None else min(chunk.start_time, t)
                chunk.end_time = t if chunk.end_time is None else max(chunk.end_time, t)
                if index is not None:
                    index.setdefault(r.channel_id, []).append((t, pos))
            pos += record_size(r)
        if pos != rec.uncompressed_size:
            index = None   # records the library skipped: their offsets are unknown
        chunk.index = index
        if rec.uncompressed_crc == 0 and self.expects_crcs:
            chunk.problem = 'has no CRC, but its writer writes one'
        else:
            for other in self.chunks:
                if not other.problem and other.record.data == rec.data and \
                        other.record.message_start_time == rec.message_start_time:
                    chunk.problem = f'is a copy of the chunk at byte {other.offset}'
                    break
        if chunk.problem:
            return []
        out = []
        for r in records:
            item = self._item(r)
            if item is not None:
                out.append(item)
        return out

    def _item(self, record: Any) -> tuple[str, Any] | None:
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
            return 'schema', record
        if isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
            return 'channel', record
        if isinstance(record, Message):
            self.messages += 1
            t = record.log_time
            self.first_time = t if self.first_time is None else min(self.first_time, t)
            self.last_time = t if self.last_time is None else max(self.last_time, t)
            return 'message', record
        return None

    def _skip_to_next_chunk(self, start: int, reason: str) -> Skip | None:
        """Where to go on after an unreadable record at byte ``start``: the next chunk the
        summary's chunk index locates (None if there is none, or no readable summary)."""
        indexes = _summary_chunk_indexes(self.path)
        later = sorted((ix for ix in indexes if ix.chunk_start_offset > start),
                       key=lambda ix: ix.chunk_start_offset)
        if not later:
            return None
        end = later[0].chunk_start_offset
        lost = [ix for ix in indexes if start <= ix.chunk_start_offset < end]
        counts = [_indexed_messages(self.path, ix) for ix in lost]
        known = [n for n in counts if n is not None]
        times = ((min(ix.message_start_time for ix in lost),
                  max(ix.message_end_time for ix in lost)) if lost else None)
        return Skip(start, end, reason,
                    sum(known) if lost and len(known) == len(counts) else None, times)

    def run(self) -> FileScan:
        """Walk the whole file without keeping anything; returns self."""
        for _ in self.items():
            pass
        return self

    # -- what the walk found ---------------------------------------------------------------

    @property
    def lost(self) -> bool:
        """True if part of the data section could not be read (dropped or skipped)."""
        return bool(self.dropped or self.skipped)

    @property
    def bytes_lost(self) -> int:
        """Bytes after the last complete record, for a file that was not closed."""
        return 0 if self.closed else self.size - self.good_end

    def damage(self) -> list[str]:
        """Damage that loses data: dropped chunks and the reason the walk stopped early."""
        out = [f'chunk at byte {c.offset} {c.problem}: its {c.messages or "unknown number of"}'
               f' messages dropped' for c in self.dropped]
        for k in self.skipped:
            n = 'an unknown number of' if k.messages is None else str(k.messages)
            when = '' if k.times is None else f', log times {k.times[0]}-{k.times[1]}'
            out.append(f'bytes {k.start}-{k.end} unreadable ({k.reason}): {n} messages '
                       f'lost{when}; read on at byte {k.end}, the next chunk in the '
                       "summary's chunk index")
        if self.problem and self.bytes_lost:
            out.append(f'stopped at byte {self.good_end}: {self.problem}')
        return out

    def index_problems(self) -> list[str]:
        """Every way the summary, the footer or the CRCs disagree with the data (empty:
        the index can be trusted). Only meaningful for a closed file."""
        out: list[str] = []
        if self.summary_problem:
            out.append(self.summary_problem)
        out += self.stray
        if not self.closed:
            return out
        out += self._footer_problems()
        out += _cap(self._chunk_index_problems(), 'chunk index')
        out += _cap(self._message_index_problems(), 'message index')
        if not self.lost:   # a dropped chunk's messages are missing from every count
            out += self._statistics_problems()
        for kind, data, summary in (('schema', self.schemas, self.summary_schemas),
                                    ('channel', self.channels, self.summary_channels)):
            for key in sorted(set(data) | set(summary)):
                if key in summary and key in data and summary[key] != data[key]:
                    out.append(f"the summary's {kind} {key} differs from the data's")
                elif key in summary and key not in data and not self.lost:
                    out.append(f'the summary has a {kind} {key} that the data has not')
        return out

    def _footer_problems(self) -> list[str]:
        footer = self.footer
        assert footer is not None and self.footer_offset is not None
        out = []
        after_data_end = None
        if self.data_end is not None and self.data_end_record is not None:
            after_data_end = self.data_end + record_size(self.data_end_record)
        if footer.summary_start and after_data_end is not None and \
                footer.summary_start != after_data_end:
            out.append(f'the footer puts the summary at byte {footer.summary_start}, the data '
                       f'ends at byte {after_data_end}')
        if self.trailing:
            out.append(f'{self.trailing} bytes after the end of the file')
        with self.path.open('rb') as fobj:
            if footer.summary_crc or self.expects_crcs:
                if not footer.summary_start:
                    out.append('no summary, but its writer writes one')
                elif not 0 < footer.summary_start <= self.footer_offset:
                    out.append(f'the footer puts the summary at byte {footer.summary_start}, '
                               f"outside the file's {self.size} bytes")
                else:
                    fobj.seek(footer.summary_start)
                    data = fobj.read(self.footer_offset + 9 + 16 - footer.summary_start)
                    crc = zlib.crc32(data)
                    if crc != footer.summary_crc:
                        out.append(f'summary CRC {footer.summary_crc:#010x} does not match '
                                   f'its bytes ({crc:#010x})')
            crc_rec = self.data_end_record
            # (A chunk that failed its own CRC fails the data section's too: said once.)
            if crc_rec is not None and self.data_end is not None and not self.lost and (
                    crc_rec.data_section_crc or self.expects_crcs):
                fobj.seek(0)
                crc, left = 0, self.data_end
                while left:
                    block = fobj.read(min(left, 1 << 20))
                    if not block:
                        break
                    crc = zlib.crc32(block, crc)
                    left -= len(block)
                if crc != crc_rec.data_section_crc:
                    out.append(f'data section CRC {crc_rec.data_section_crc:#010x} does not '
                               f'match its bytes ({crc:#010x})')
        return out

    def _chunk_index_problems(self) -> list[str]:
        out = []
        by_offset = {c.offset: c for c in self.chunks}
        indexed = {ix.chunk_start_offset for ix in self.chunk_indexes}
        for ix in self.chunk_indexes:
            c = by_offset.get(ix.chunk_start_offset)
            where = f'the chunk index entry for byte {ix.chunk_start_offset}'
            if c is None and any(k.start <= ix.chunk_start_offset < k.end
                                 for k in self.skipped):
                continue   # in a stretch that could not be read: said in damage()
            if c is None:
                out.append(f'{where}: there is no chunk there')
                continue
            rec = c.record
            checks = [
                ('length', ix.chunk_length, c.length),
                ('message start time', ix.message_start_time,
                 c.start_time if c.start_time is not None else rec.message_start_time),
                ('message end time', ix.message_end_time,
                 c.end_time if c.end_time is not None else rec.message_end_time),
                ('compression', ix.compression, rec.compression),
                ('compressed size', ix.compressed_size, len(rec.data)),
                ('uncompressed size', ix.uncompressed_size, rec.uncompressed_size),
                ('message index length', ix.message_index_length, c.index_length),
                ('message index offsets', dict(ix.message_index_offsets),
                 c.found_index_offsets),
            ]
            for name, have, real in checks:
                if have != real:
                    out.append(f"{where}: {name} {have}, the chunk's is {real}")
        for c in self.chunks:
            if c.offset not in indexed:
                out.append(f'the chunk at byte {c.offset} is not in the chunk index')
            elif c.start_time is not None and (
                    c.record.message_start_time != c.start_time
                    or c.record.message_end_time != c.end_time):
                out.append(f'the chunk at byte {c.offset} claims times '
                           f'{c.record.message_start_time}-{c.record.message_end_time}, its '
                           f'messages span {c.start_time}-{c.end_time}')
        return out

    def _message_index_problems(self) -> list[str]:
        out = []
        for c in self.chunks:
            if c.problem or c.index is None:
                continue
            if {k: sorted(v) for k, v in c.found_index.items() if v} != \
                    {k: sorted(v) for k, v in c.index.items()}:
                out.append(f'the message index of the chunk at byte {c.offset} does not list '
                           'its messages')
        return out

    def _statistics_problems(self) -> list[str]:
        st = self.statistics
        if st is None:
            return ['no statistics record, but its writer writes one'] if self.expects_crcs \
                else []
        out = []
        counts: dict[int, int] = dict(self.loose_messages)
        for c in self.chunks:
            for cid, n in c.counts.items():
                counts[cid] = counts.get(cid, 0) + n
        total = sum(counts.values())
        if st.message_count != total:
            out.append(f'the statistics count {st.message_count} messages, the data holds '
                       f'{total}')
        have = {k: v for k, v in st.channel_message_counts.items() if v}
        if have != {k: v for k, v in counts.items() if v}:
            diff = [f'channel {k}: {have.get(k, 0)} vs {counts.get(k, 0)}'
                    for k in sorted(set(have) | set(counts)) if have.get(k, 0) != counts.get(k, 0)]
            out.append("the statistics' message counts per channel differ from the data ("
                       + ', '.join(diff[:SHOW]) + (', ...' if len(diff) > SHOW else '') + ')')
        if st.chunk_count != len(self.chunks):
            out.append(f'the statistics count {st.chunk_count} chunks, the data holds '
                       f'{len(self.chunks)}')
        times = [c for c in self.chunks if c.start_time is not None]
        if total and times:
            first = min(c.start_time for c in times if c.start_time is not None)
            last = max(c.end_time for c in times if c.end_time is not None)
            if (st.message_start_time, st.message_end_time) != (first, last) and \
                    not self.loose_messages:
                out.append(f"the statistics' time range {st.message_start_time}-"
                           f"{st.message_end_time} differs from the messages' {first}-{last}")
        return out


def _summary_chunk_indexes(path: Path) -> list[ChunkIndex]:
    """The chunk index of the file's summary ([] if it has none that reads)."""
    try:
        with path.open('rb') as fobj:
            summary = make_reader(fobj).get_summary()
    except (*DAMAGE, OSError):
        return []
    return list(summary.chunk_indexes) if summary is not None else []


def _indexed_messages(path: Path, ix: ChunkIndex) -> int | None:
    """How many messages the message indexes after the chunk of ``ix`` list (None: they
    cannot be read)."""
    total = 0
    try:
        with path.open('rb') as fobj:
            for offset in ix.message_index_offsets.values():
                fobj.seek(offset)
                record = next(StreamReader(fobj, skip_magic=True,
                                           record_size_limit=1 << 30).records)
                if not isinstance(record, MessageIndex):
                    return None
                total += len(record.records)
    except (*DAMAGE, OSError, StopIteration):
        return None
    return total


def _counts(records: list[Any]) -> dict[int, int]:
    out: dict[int, int] = {}
    for r in records:
        if isinstance(r, Message):
            out[r.channel_id] = out.get(r.channel_id, 0) + 1
    return out


def _cap(problems: list[str], kind: str) -> list[str]:
    if len(problems) <= SHOW:
        return problems
    return problems[:SHOW] + [f'and {len(problems) - SHOW} more {kind} problems']


def _one_line(text: object) -> str:
    return ' '.join(str(text).split()) or type(text).__name__


# -- bag folders -----------------------------------------------------------------------------

def load_metadata(bag: Path) -> dict | None:
    """The rosbag2_bagfile_information of ``bag``; None if absent or unreadable (the files
    are the truth then)."""
    path = bag / 'metadata.yaml'
    if not path.is_file():
        return None
    try:
        data = read_yaml(path, 'metadata')
        info = data['rosbag2_bagfile_information']
    except Exception:  # noqa: BLE001 - unreadable metadata = absent: the file is truth
        return None
    return info if isinstance(info, dict) else None


def recording_id(path: Path) -> str | None:
    """The ``recording_id`` a ccrl_ros writer put at the start of ``path`` (None: none)."""
    with path.open('rb') as fobj:
        if fobj.read(8) != MAGIC:
            return None
        fobj.seek(0)
        try:
            for record in StreamReader(fobj, emit_chunks=True,
                                       record_size_limit=max(path.stat().st_size, 1)).records:
                if isinstance(record, Metadata) and record.name == RECORDING_METADATA:
                    return record.metadata.get('recording_id')
                if not isinstance(record, Header):
                    return None
        except DAMAGE:
            return None
    return None


def mcap_files(bag: Path) -> list[Path]:
    """The ``.mcap`` files of a bag folder: those named in metadata.yaml, else all of them
    (``BagError`` if those are parts of different recordings)."""
    meta = load_metadata(bag)
    if meta is not None:
        names = meta.get('relative_file_paths') or []
        files = [bag / Path(name).name for name in names]
        if files and all(f.is_file() for f in files):
            return files
    files = sorted(p for p in bag.glob('*.mcap') if p.is_file())
    if len(files) > 1:
        ids = {f.name: recording_id(f) for f in files}
        if len(set(ids.values())) > 1 or None in ids.values():
            who = ', '.join(f'{name} ({rid[:8] if rid else "no recording id"})'
                            for name, rid in ids.items())
            raise BagError(f'{bag}: refusing to mix recordings: {who} are not parts of one '
                           'recording and no metadata.yaml lists which belong to the bag; '
                           'move all but one out of the folder')
    return files


def metadata_problems(bag: Path, scans: list[FileScan]) -> list[str]:
    """Where metadata.yaml disagrees with what the files hold."""
    meta = load_metadata(bag)
    if meta is None:
        return []
    out = []
    total = sum(s.messages for s in scans)
    if meta.get('message_count') != total:
        out.append(f'metadata.yaml counts {meta.get("message_count")} messages, the files '
                   f'hold {total}')
    have: dict[str, int] = {}
    for entry in meta.get('topics_with_message_count') or []:
        try:
            name = entry['topic_metadata']['name']
            have[name] = have.get(name, 0) + int(entry['message_count'])
        except (KeyError, TypeError, ValueError):
            out.append('metadata.yaml has an unreadable topic entry')
    real: dict[str, int] = {}
    for s in scans:
        per_channel: dict[int, int] = dict(s.loose_messages)
        for c in s.chunks:
            if not c.problem:
                for cid, n in c.counts.items():
                    per_channel[cid] = per_channel.get(cid, 0) + n
        for cid, n in per_channel.items():
            chan = s.channels.get(cid)
            if chan is not None:
                real[chan.topic] = real.get(chan.topic, 0) + n
    diff = [f'{t}: {have.get(t, 0)} vs {real.get(t, 0)}' for t in sorted(set(have) | set(real))
            if have.get(t, 0) != real.get(t, 0)]
    if diff:
        out.append("metadata.yaml's message counts per topic differ from the files ("
                   + ', '.join(diff[:SHOW]) + (', ...' if len(diff) > SHOW else '') + ')')
    return out


@dataclass
class BagCheck:
    """What ``check_bag`` found about a bag folder."""

    files: list[Path]
    scans: list[FileScan]
    has_metadata: bool
    damage: list[str]
    """Data lost: chunks that cannot be trusted, where a walk stopped early."""
    index_problems: list[str]
    """Where a closed file's summary or metadata.yaml disagrees with its data."""

    @property
    def closed(self) -> bool:
        return self.has_metadata and all(s.closed for s in self.scans)

    @property
    def problems(self) -> list[str]:
        """Why the bag cannot be read through its index as it is (empty: complete, intact
        and consistent)."""
        out = [] if self.has_metadata else ['no metadata.yaml']
        out += [f'{s.path.name}: not closed' for s in self.scans if not s.closed]
        return out + self.damage + self.index_problems

    @property
    def trusted(self) -> bool:
        return not self.problems


def check_bag(bag: Path | str) -> BagCheck:
    """Walk every file of the bag folder and compare its index with its data."""
    bag = Path(bag)
    files = mcap_files(bag)
    scans = [FileScan(f).run() for f in files]
    has_meta = (bag / 'metadata.yaml').is_file()
    damage: list[str] = []
    index: list[str] = []
    for scan in scans:
        name = scan.path.name
        damage += [f'{name}: {p}' for p in scan.damage()]
        index += [f'{name}: {p}' for p in scan.index_problems()]
    if has_meta and all(s.closed for s in scans) and not any(s.lost for s in scans):
        index += metadata_problems(bag, scans)
    return BagCheck(files, scans, has_meta, damage, index)
