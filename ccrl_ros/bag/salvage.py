"""Repair a bag whose recorder was killed, whose file was damaged, or whose index lies.

A killed recorder (``kill -9``, power loss, a full disk) leaves a ``.mcap`` with a valid
prefix of complete records (everything up to the writer's last flush, see
``ccrl_ros.bag.writer``), then perhaps a torn record, and no summary, footer or
``metadata.yaml``. A copied or edited bag may have a chunk whose bytes changed (its CRC no
longer matches), a chunk copied twice or cut out, or a summary whose index disagrees with the
data. The repair:

1. walks the MCAP data section record by record with ``ccrl_ros.bag.scan.FileScan`` (on
   ``mcap.stream_reader.StreamReader``), stopping at the first record that is torn (its
   length runs past the end of the file) or does not parse (garbage after a crash, a chunk
   whose framing is damaged) -- unless the file's summary reads and its chunk index locates
   a later chunk: then the walk goes on there, and the report names the bytes skipped, the
   messages lost with them (counted from the message indexes after the lost chunks) and
   their log times; everything read is kept, except chunks that fail
   their CRC, lack the CRC their writer writes, or repeat an earlier chunk byte for byte
   (each is dropped and named in the report);
2. rewrites the schemas, channels and messages found into a fresh bag through
   ``ccrl_ros.bag.writer.BagWriter``, so the result is an ordinary indexed MCAP with a
   summary and a ``metadata.yaml`` (with the type hashes, recomputed from the definitions
   found in the file, which is what every reader checks them against) -- the index is
   rebuilt from the data, never copied. The definitions are the data section's own (its
   chunks carry CRCs); the summary's serve only a channel whose own records were lost, and
   only if they read: a schema that is not UTF-8 or does not parse loses its topic, said in
   one line of the report, never a traceback;
3. ``repair_bag`` swaps the result into the original folder, keeping the damaged file as
   ``NAME.mcap.damaged`` unless told otherwise; ``salvage_to`` writes elsewhere (the reader
   uses it with a temporary folder and leaves the original untouched).

The same code handles a complete bag whose ``.mcap`` was cut short afterwards (a failed
copy): then ``metadata.yaml`` tells how many messages there should have been, and the report
says how many were lost. A bag is left alone only if ``ccrl_ros.bag.scan.check_bag`` finds
it closed, intact and its index true to its data; the reader reads exactly those bags
directly. Several ``.mcap`` files without a ``metadata.yaml`` are one recording only if they
carry the same recording id; otherwise the repair refuses to mix them.

``ccrl bag-repair BAG`` is ``add_arguments`` / ``run_cli`` below. No rclpy import.
"""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from rosbags.rosbag2.metadata import parse_qos

from ccrl_ros.bag.scan import DAMAGE, FileScan, check_bag, load_metadata, mcap_files
from ccrl_ros.bag.types import rihs01_from_msgdef
from ccrl_ros.bag.writer import BagConnection, BagWriter
from ccrl_ros.errors import BagError


@dataclass
class SalvageReport:
    """What a scan or a repair found. Times are log times in ns since the epoch."""

    bag: Path
    files: list[str] = field(default_factory=list)
    complete: bool = True          # closed, intact and its index true: nothing to repair
    messages: int = 0              # messages recovered
    counts: dict[str, int] = field(default_factory=dict)
    first_time: int | None = None
    last_time: int | None = None   # log time of the last complete message recovered
    bytes_total: int = 0
    bytes_lost: int = 0            # bytes after the last complete record
    expected_messages: int | None = None   # from a metadata.yaml, if there was one
    damaged_copy: Path | None = None
    problems: list[str] = field(default_factory=list)
    """Damage that lost data (dropped chunks, a skipped topic, where the walk stopped)."""
    index_problems: list[str] = field(default_factory=list)
    """Why the bag's own index was not trusted (rebuilt from the data instead)."""
    recording_id: str | None = None
    truncated: bool = False        # a file ends before its summary (not closed)

    @property
    def lost_messages(self) -> int | None:
        if self.expected_messages is None:
            return None
        return max(0, self.expected_messages - self.messages)

    def summary(self) -> str:
        """One line for a log or a warning."""
        when = 'none' if self.last_time is None else _fmt_time(self.last_time)
        # The damage first: an error line that quotes this may be cut.
        text = ''.join(f'{p}; ' for p in self.problems)
        text += (f'recovered {self.messages} messages (last complete message at {when}); '
                 f'{self.bytes_lost} bytes of incomplete tail dropped')
        if self.lost_messages is not None:
            text += f'; {self.lost_messages} of {self.expected_messages} messages lost'
        if self.index_problems:
            text += '; index rebuilt from the data, because ' + '; '.join(self.index_problems)
        return text


def _fmt_time(ns: int) -> str:
    import datetime
    stamp = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return stamp.strftime('%Y-%m-%dT%H:%M:%S.%fZ') + f' ({ns} ns)'


def is_complete(bag: Path | str) -> bool:
    """True if the bag has metadata.yaml and every .mcap file is closed, intact and its
    index agrees with its data (``check_bag``)."""
    bag = Path(bag)
    try:
        return check_bag(bag).trusted
    except BagError:
        return False


# -- salvage ---------------------------------------------------------------------------------

def salvage_to(bag: Path | str, out: Path | str,
               index_problems: list[str] | None = None) -> SalvageReport:
    """Write the recoverable content of ``bag`` as a new, complete bag folder ``out``.

    ``index_problems``: why the caller distrusts the bag's index (for the report)."""
    bag = Path(bag)
    files = mcap_files(bag)
    if not files:
        raise BagError(f'{bag}: no .mcap file to salvage')
    meta = load_metadata(bag)
    report = SalvageReport(bag=bag, files=[f.name for f in files],
                           index_problems=list(index_problems or []))
    if meta is not None and isinstance(meta.get('message_count'), int):
        report.expected_messages = meta['message_count']
    scans = [FileScan(f) for f in files]
    # Keep the recording's identity: the repaired bag is the same recording.
    from ccrl_ros.bag.scan import recording_id
    ids = {recording_id(f) for f in files} - {None}
    report.recording_id = next(iter(ids)) if len(ids) == 1 else None
    # Connections are keyed by (topic, type) across files: one file's channel ids mean
    # nothing in the next file.
    with BagWriter(out, flush_period=None, recording_id=report.recording_id) as writer:
        headers = sum(_salvage_file(scan, writer, report) for scan in scans)
    report.counts = dict(writer.counts)
    if not headers:
        shutil.rmtree(out, ignore_errors=True)
        raise BagError(f'{bag}: {", ".join(report.files)} holds no MCAP data (the recorder '
                       'was killed before its first flush); nothing to recover')
    return report


def _salvage_file(scan: FileScan, writer: BagWriter, report: SalvageReport) -> bool:
    """Copy what can be read of ``scan.path`` into ``writer``; False if it had no MCAP
    header."""
    # The data section's own schemas and channels define its messages (its chunks carry
    # CRCs). A closed file repeats them in its summary, which is used only for a channel
    # whose own records were in a chunk that is lost, and only if its definition reads.
    summary_schemas, summary_channels = _summary_definitions(scan.path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    conns: dict[int, BagConnection | None] = {}

    def connect(cid: int) -> BagConnection | None:
        if cid not in conns:
            chan = channels.get(cid)
            if chan is None and cid in summary_channels:
                chan = channels[cid] = summary_channels[cid]
            schema = None if chan is None else (
                schemas.get(chan.schema_id) or summary_schemas.get(chan.schema_id))
            conns[cid] = _connect(cid, chan, schema, writer, report)
        return conns[cid]

    for kind, record in scan.items():
        if kind == 'schema':
            schemas.setdefault(record.id, record)
        elif kind == 'channel':
            channels.setdefault(record.id, record)
            connect(record.id)   # at once: a topic with no message yet still shows
        else:
            msg: Message = record
            conn = connect(msg.channel_id)
            if conn is None:
                continue
            writer.write(conn, msg.log_time, msg.data, msg.publish_time)
            report.messages += 1
            report.first_time = (msg.log_time if report.first_time is None
                                 else min(report.first_time, msg.log_time))
            report.last_time = (msg.log_time if report.last_time is None
                                else max(report.last_time, msg.log_time))
    for cid in sorted(summary_channels):   # topics the summary names, none of whose
        connect(cid)                       # records survived in the data
    report.bytes_total += scan.size
    name = scan.path.name
    if not scan.closed:
        report.complete = False
        report.truncated = True
        report.bytes_lost += scan.bytes_lost
    if scan.lost or scan.stray:
        report.complete = False
    report.problems += [f'{name}: {p}' for p in scan.damage()]
    return scan.good_end > 0


def _summary_definitions(path: Path) -> tuple[dict[int, Schema], dict[int, Channel]]:
    """The schemas and channels of the file's summary ({} if it has none that reads)."""
    try:
        with path.open('rb') as fobj:
            summary = make_reader(fobj).get_summary()
    except (*DAMAGE, OSError):   # OSError: a file shorter than a footer
        return {}, {}
    if summary is None:
        return {}, {}
    return dict(summary.schemas), dict(summary.channels)


def _connect(cid: int, chan: Channel | None, schema: Schema | None, writer: BagWriter,
             report: SalvageReport) -> BagConnection | None:
    """The writer's connection for channel ``cid``; None (and the reason in ``report``) if
    its messages cannot be kept: no channel record, no schema, or one that does not read."""
    if chan is None:
        text = f'messages on unknown channel {cid} skipped'
        if text not in report.problems:
            report.problems.append(text)
        return None
    if schema is None or not schema.data:
        # Without a definition nobody can read the messages; say so instead of guessing.
        report.problems.append(f'{chan.topic}: no schema, its messages are skipped')
        return None
    try:
        msgdef = schema.data.decode()
        rihs01 = rihs01_from_msgdef(schema.name, msgdef)
    except Exception as err:  # noqa: BLE001 - UnicodeDecodeError, the parsers' own errors
        why = 'not UTF-8 text' if isinstance(err, UnicodeDecodeError) else \
            f'does not parse ({_one_line(err)[:120]})'
        report.problems.append(f'{chan.topic}: its schema {schema.name!r} {why}; its messages '
                               'are skipped')
        return None
    qos = parse_qos(chan.metadata.get('offered_qos_profiles', ''))
    return writer.add_connection(chan.topic, schema.name, qos=qos, msgdef=msgdef,
                                 rihs01=rihs01)


def _one_line(err: BaseException) -> str:
    return ' '.join(str(err).split()) or type(err).__name__


def repair_bag(bag: Path | str, *, keep_damaged: bool = True) -> SalvageReport:
    """Repair ``bag`` in place (see the module docstring). A complete bag whose index
    agrees with its data is left alone."""
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f'{bag}: not a bag folder')
    files = mcap_files(bag)
    if not files:
        raise BagError(f'{bag}: not a rosbag2 folder (no metadata.yaml and no .mcap file)')
    check = check_bag(bag)
    if check.trusted:
        report = SalvageReport(bag=bag, files=[f.name for f in files])
        report.messages = sum(s.messages for s in check.scans)
        return report
    # Build the repaired bag next to the original (same file system, so the swap is a
    # rename) in a folder named like the bag, because the writer names the .mcap after it.
    tmp_root = Path(tempfile.mkdtemp(prefix=f'.{bag.name}.repair-', dir=bag.parent))
    try:
        out = tmp_root / bag.name
        report = salvage_to(bag, out, check.index_problems)
        report.complete = False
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
