"""Repair a bag whose recorder was killed (``kill -9``, power loss, a full disk).

Such a bag folder holds a ``.mcap`` with a valid prefix of complete records (everything up to
the writer's last flush, see ``ccrl_ros.bag.writer``), then perhaps a torn record, and no
summary, footer or ``metadata.yaml``. The repair:

1. scans the MCAP data section record by record, stopping at the first record that is torn
   (its length runs past the end of the file) or does not parse (a chunk whose content is
   damaged, garbage after a crash); everything before that point is kept;
2. rewrites the schemas, channels and messages found into a fresh bag through
   ``ccrl_ros.bag.writer.BagWriter``, so the result is an ordinary indexed MCAP with a
   summary and a ``metadata.yaml`` (with the type hashes, recomputed from the definitions
   found in the file, which is what every reader checks them against);
3. ``repair_bag`` swaps the result into the original folder, keeping the damaged file as
   ``NAME.mcap.damaged`` unless told otherwise; ``salvage_to`` writes elsewhere (the reader
   uses it with a temporary folder and leaves the original untouched).

The same code handles a complete bag whose ``.mcap`` was cut short afterwards (a failed
copy): then ``metadata.yaml`` tells how many messages there should have been, and the report
says how many were lost.

``ccrl bag-repair BAG`` is ``add_arguments`` / ``run_cli`` below. No rclpy import.
"""
from __future__ import annotations

import argparse
import shutil
import struct
import tempfile
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Iterator

from lz4.frame import decompress as lz4_decompress
from rosbags.rosbag2.metadata import parse_qos

from ccrl_ros.bag.types import rihs01_from_msgdef
from ccrl_ros.bag.writer import BagWriter
from ccrl_ros.errors import BagError
from ccrl_ros.yaml_input import read_yaml

try:
    from compression import zstd  # type: ignore[import-not-found]  # Python >= 3.14
except ImportError:
    from backports import zstd  # type: ignore[no-redef]  # rosbags depends on it

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x05, 0x06, 0x0F
# The largest record we believe: a torn length field can claim anything.
MAX_RECORD = 1 << 40


@dataclass
class SalvageReport:
    """What a scan or a repair found. Times are log times in ns since the epoch."""

    bag: Path
    files: list[str] = field(default_factory=list)
    complete: bool = True          # every file had its footer: nothing to repair
    messages: int = 0              # messages recovered
    counts: dict[str, int] = field(default_factory=dict)
    first_time: int | None = None
    last_time: int | None = None   # log time of the last complete message recovered
    bytes_total: int = 0
    bytes_lost: int = 0            # bytes after the last complete record
    expected_messages: int | None = None   # from a metadata.yaml, if there was one
    damaged_copy: Path | None = None
    problems: list[str] = field(default_factory=list)

    @property
    def lost_messages(self) -> int | None:
        if self.expected_messages is None:
            return None
        return max(0, self.expected_messages - self.messages)

    def summary(self) -> str:
        """One line for a log or a warning."""
        when = 'none' if self.last_time is None else _fmt_time(self.last_time)
        text = (f'recovered {self.messages} messages (last complete message at {when}); '
                f'{self.bytes_lost} bytes of incomplete tail dropped')
        if self.lost_messages is not None:
            text += f'; {self.lost_messages} of {self.expected_messages} messages lost'
        if self.problems:
            text += '; ' + '; '.join(self.problems)
        return text


def _fmt_time(ns: int) -> str:
    import datetime
    stamp = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return stamp.strftime('%Y-%m-%dT%H:%M:%S.%fZ') + f' ({ns} ns)'


# -- the scanner -----------------------------------------------------------------------------

class _Torn(Exception):
    """The record at this point is incomplete or damaged: the valid prefix ends before it."""


def _u16(buf: BytesIO) -> int:
    return int(struct.unpack('<H', _take(buf, 2))[0])


def _u32(buf: BytesIO) -> int:
    return int(struct.unpack('<I', _take(buf, 4))[0])


def _u64(buf: BytesIO) -> int:
    return int(struct.unpack('<Q', _take(buf, 8))[0])


def _take(buf: BytesIO, size: int) -> bytes:
    data = buf.read(size)
    if len(data) != size:
        raise _Torn(f'short read ({len(data)} of {size} bytes)')
    return data


def _string(buf: BytesIO) -> str:
    return _take(buf, _u32(buf)).decode()


def _parse_map(data: bytes) -> dict[str, str]:
    buf = BytesIO(data)
    out = {}
    while buf.tell() < len(data):
        key = _string(buf)
        out[key] = _string(buf)
    return out


@dataclass
class _Schema:
    name: str
    encoding: str
    data: str


@dataclass
class _Channel:
    schema_id: int
    topic: str
    encoding: str
    metadata: dict[str, str]


def _records(buf: BytesIO, end: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each complete record in ``buf`` up to ``end``; _Torn on damage."""
    while buf.tell() < end:
        head = buf.read(9)
        if len(head) < 9:
            raise _Torn('torn record header')
        op, size = head[0], int(struct.unpack_from('<Q', head, 1)[0])
        if size > MAX_RECORD or buf.tell() + size > end:
            raise _Torn(f'record 0x{op:02x} of {size} bytes runs past the end')
        yield op, _take(buf, size)


def _parse_chunk(body: bytes) -> list[tuple[int, bytes]]:
    buf = BytesIO(body)
    _start, _end, size, _crc = struct.unpack('<QQQI', _take(buf, 28))
    compression = _string(buf)
    raw = _take(buf, _u64(buf))
    if compression == 'zstd':
        raw = zstd.decompress(raw)
    elif compression == 'lz4':
        raw = lz4_decompress(raw)
    elif compression:
        raise _Torn(f'unknown chunk compression {compression!r}')
    if len(raw) != size:
        raise _Torn('chunk size mismatch')
    # Parse it completely before yielding anything: a damaged chunk is dropped as a whole.
    return list(_records(BytesIO(raw), len(raw)))


class _Scan:
    """Walks one MCAP file; ``events()`` yields schema/channel/message items in file order."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = path.stat().st_size
        self.good_end = 0          # offset after the last complete record
        self.closed = False        # reached DataEnd/Footer: the writer closed this file
        self.problem = ''

    def events(self, fobj: BinaryIO) -> Iterator[tuple[str, object]]:
        magic = fobj.read(8)
        if magic != MAGIC:
            if len(magic) == 8 or not MAGIC.startswith(magic):
                raise BagError(f'{self.path}: not an MCAP file (bad magic)')
            # A recorder killed before its first flush leaves 0 bytes (or part of the magic).
            self.problem = 'no MCAP header: killed before the first flush'
            return
        self.good_end = 8
        try:
            while True:
                head = fobj.read(9)
                if not head:
                    return
                if len(head) < 9:
                    raise _Torn('torn record header')
                op, size = head[0], int(struct.unpack_from('<Q', head, 1)[0])
                if op in (OP_DATA_END, OP_FOOTER):
                    self.closed = True
                    self.good_end = fobj.tell() - 9
                    return
                if size > MAX_RECORD or fobj.tell() + size > self.size:
                    raise _Torn(f'record 0x{op:02x} of {size} bytes runs past the end')
                body = fobj.read(size)
                if len(body) != size:
                    raise _Torn('short read')
                if op == OP_CHUNK:
                    inner = _parse_chunk(body)
                    items = [self._item(iop, ibody) for iop, ibody in inner]
                    for item in items:
                        if item is not None:
                            yield item
                elif op == OP_HEADER and self.good_end == 8:
                    profile = _string(BytesIO(body))
                    if profile != 'ros2':
                        raise BagError(f'{self.path}: MCAP profile {profile!r}, not ros2')
                else:
                    item = self._item(op, body)
                    if item is not None:
                        yield item
                self.good_end = fobj.tell()
        except (_Torn, struct.error, UnicodeDecodeError, zstd.ZstdError, RuntimeError) as err:
            self.problem = str(err)

    def _item(self, op: int, body: bytes) -> tuple[str, object] | None:
        buf = BytesIO(body)
        if op == OP_SCHEMA:
            sid = _u16(buf)
            return 'schema', (sid, _Schema(_string(buf), _string(buf), _string(buf)))
        if op == OP_CHANNEL:
            cid, sid = _u16(buf), _u16(buf)
            topic, encoding = _string(buf), _string(buf)
            meta = _parse_map(_take(buf, _u32(buf)))
            return 'channel', (cid, _Channel(sid, topic, encoding, meta))
        if op == OP_MESSAGE:
            cid, _seq, log_time, _pub = struct.unpack('<HIQQ', _take(buf, 22))
            return 'message', (cid, log_time, body[22:])
        return None  # message indexes, attachments, metadata: rebuilt or not needed


# -- salvage ---------------------------------------------------------------------------------

def mcap_files(bag: Path) -> list[Path]:
    """The ``.mcap`` files of a bag folder: those named in metadata.yaml, else all of them."""
    meta = _load_metadata(bag)
    if meta is not None:
        names = meta.get('relative_file_paths') or []
        files = [bag / Path(name).name for name in names]
        if files and all(f.is_file() for f in files):
            return files
    return sorted(p for p in bag.glob('*.mcap') if p.is_file())


def _load_metadata(bag: Path) -> dict | None:
    path = bag / 'metadata.yaml'
    if not path.is_file():
        return None
    try:
        data = read_yaml(path, 'metadata')
        info = data['rosbag2_bagfile_information']
    except Exception:  # unreadable metadata is treated as absent: the file is the truth
        return None
    return info if isinstance(info, dict) else None


def is_complete(bag: Path | str) -> bool:
    """True if the bag has metadata.yaml and each of its .mcap files ends in a footer."""
    bag = Path(bag)
    if not (bag / 'metadata.yaml').is_file():
        return False
    files = mcap_files(bag)
    if not files:
        return False
    for path in files:
        size = path.stat().st_size
        if size < 45:
            return False
        with path.open('rb') as fobj:
            fobj.seek(size - 37)
            tail = fobj.read(37)
        if tail[:1] != bytes([OP_FOOTER]) or tail[-8:] != MAGIC:
            return False
    return True


def salvage_to(bag: Path | str, out: Path | str) -> SalvageReport:
    """Write the recoverable content of ``bag`` as a new, complete bag folder ``out``."""
    bag = Path(bag)
    files = mcap_files(bag)
    if not files:
        raise BagError(f'{bag}: no .mcap file to salvage')
    meta = _load_metadata(bag)
    report = SalvageReport(bag=bag, files=[f.name for f in files])
    if meta is not None and isinstance(meta.get('message_count'), int):
        report.expected_messages = meta['message_count']
    # Connections are keyed by (topic, type) across files: one file's channel ids mean
    # nothing in the next file.
    with BagWriter(out, flush_period=None) as writer:
        headers = sum(_salvage_file(path, writer, report) for path in files)
    report.counts = dict(writer.counts)
    if not headers:
        shutil.rmtree(out, ignore_errors=True)
        raise BagError(f'{bag}: {", ".join(report.files)} holds no MCAP data (the recorder '
                       'was killed before its first flush); nothing to recover')
    return report


def _salvage_file(path: Path, writer: BagWriter, report: SalvageReport) -> bool:
    """Copy what can be read of ``path`` into ``writer``; False if it had no MCAP header."""
    scan = _Scan(path)
    schemas: dict[int, _Schema] = {}
    conns: dict[int, object] = {}
    pending: dict[int, _Channel] = {}
    with path.open('rb') as fobj:
        for kind, item in scan.events(fobj):
            if kind == 'schema':
                sid, schema = item  # type: ignore[misc]
                schemas[sid] = schema
            elif kind == 'channel':
                cid, chan = item  # type: ignore[misc]
                pending[cid] = chan
                # Eagerly, so that a topic with no message yet still shows in the bag.
                conn = _connect(cid, pending, schemas, writer, report)
                if conn is not None:
                    conns[cid] = conn
            else:
                cid, log_time, data = item  # type: ignore[misc]
                conn = conns.get(cid)
                if conn is None:
                    conn = _connect(cid, pending, schemas, writer, report)
                    if conn is None:
                        continue
                    conns[cid] = conn
                writer.write(conn, log_time, data)  # type: ignore[arg-type]
                report.messages += 1
                report.first_time = (log_time if report.first_time is None
                                     else min(report.first_time, log_time))
                report.last_time = (log_time if report.last_time is None
                                    else max(report.last_time, log_time))
    report.bytes_total += scan.size
    if not scan.closed:
        report.complete = False
        report.bytes_lost += scan.size - scan.good_end
        if scan.problem and scan.size - scan.good_end:
            report.problems.append(f'{path.name}: stopped at byte {scan.good_end}: '
                                   f'{scan.problem}')
    return scan.good_end > 0


def _connect(cid: int, channels: dict[int, _Channel], schemas: dict[int, '_Schema'],
             writer: BagWriter, report: SalvageReport) -> object | None:
    chan = channels.get(cid)
    if chan is None:
        report.problems.append(f'messages on unknown channel {cid} skipped')
        return None
    schema = schemas.get(chan.schema_id)
    if schema is None or not schema.data:
        # Without a definition nobody can read the messages; say so instead of guessing.
        report.problems.append(f'{chan.topic}: no schema, its messages are skipped')
        return None
    rihs01 = rihs01_from_msgdef(schema.name, schema.data)
    qos = parse_qos(chan.metadata.get('offered_qos_profiles', ''))
    return writer.add_connection(chan.topic, schema.name, qos=qos, msgdef=schema.data,
                                 rihs01=rihs01)


def repair_bag(bag: Path | str, *, keep_damaged: bool = True) -> SalvageReport:
    """Repair ``bag`` in place (see the module docstring). A complete bag is left alone."""
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f'{bag}: not a bag folder')
    if is_complete(bag):
        report = SalvageReport(bag=bag, files=[f.name for f in mcap_files(bag)])
        report.messages = int((_load_metadata(bag) or {}).get('message_count', 0))
        return report
    files = mcap_files(bag)
    if not files:
        raise BagError(f'{bag}: not a rosbag2 folder (no metadata.yaml and no .mcap file)')
    # Build the repaired bag next to the original (same file system, so the swap is a
    # rename) in a folder named like the bag, because rosbags names the .mcap after it.
    tmp_root = Path(tempfile.mkdtemp(prefix=f'.{bag.name}.repair-', dir=bag.parent))
    try:
        out = tmp_root / bag.name
        report = salvage_to(bag, out)
        for path in files:
            if keep_damaged:
                damaged = path.with_name(path.name + '.damaged')
                path.replace(damaged)
                report.damaged_copy = damaged
            else:
                path.unlink()
        old_meta = bag / 'metadata.yaml'
        if old_meta.exists():
            if keep_damaged:
                old_meta.replace(bag / 'metadata.yaml.damaged')
            else:
                old_meta.unlink()
        for item in out.iterdir():
            item.replace(bag / item.name)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return report


# -- ccrl bag-repair -------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bags', nargs='+', type=Path, help='bag folders to repair')
    parser.add_argument('--discard-damaged', action='store_true',
                        help='delete the damaged .mcap instead of keeping NAME.mcap.damaged')


def run_cli(args: argparse.Namespace) -> int:
    for bag in args.bags:
        report = repair_bag(bag, keep_damaged=not args.discard_damaged)
        if report.complete:
            print(f'{bag}: complete, nothing to repair ({report.messages} messages)')
        else:
            print(f'{bag}: repaired: {report.summary()}')
    return 0
