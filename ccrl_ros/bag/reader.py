"""Open a recorded bag for analysis, without rclpy and without ROS installed.

::

    from ccrl_ros.bag.reader import open_bag, iter_messages

    with open_bag('bags/run1', topics={'action': 'std_msgs/msg/Int32MultiArray'}) as bag:
        print(bag.warnings, bag.counts)
        for topic, stamp_ns, msg in bag.messages(['action', 'observation']):
            ...

    for topic, stamp_ns, msg in iter_messages('bags/run1', ['episode_summary']):
        ...

Messages are rosbags objects (fields as in the ROS type; numeric arrays are numpy arrays),
yielded in timestamp order (the recorder's receive time, ns since the epoch).

Topic names: a name starting with ``/`` must match exactly; a relative name matches every
recorded topic that ends with it on a ``/`` boundary, so ``'action'`` finds ``/ccrl/action``
and, in a fleet bag, ``/robot_1/action`` and ``/robot_2/action`` (the full name is yielded).

Everything that goes wrong is one ``BagError`` line: not a bag folder, a metadata.yaml from a
newer rosbag2 than this reader supports, a requested topic missing or of the wrong type, an
unreadable file, several ``.mcap`` files of different recordings without a metadata.yaml.

An MCAP bag is read through its index (rosbags' ``AnyReader``) only if
``ccrl_ros.bag.scan.check_bag`` finds it closed, its chunk CRCs right and its index (chunk
indexes, statistics, message indexes, summary CRC, metadata.yaml) in agreement with its
data: a reader that trusts a wrong index reads a shorter bag without a word. Any other bag
is not an error: a killed recorder's (no metadata.yaml, no footer), a truncated one, one
with a damaged chunk or a lying index is read from its data instead -- salvaged into a
temporary folder (``ccrl_ros.bag.salvage``; the original is not touched) -- and
``bag.warnings`` (also issued as a ``BagWarning``) says why and how much was recovered or
lost. ``repair=False`` refuses such a bag instead, with the reasons.
"""
from __future__ import annotations

import tempfile
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Union

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection

from ccrl_ros.bag.salvage import SalvageReport, salvage_to
from ccrl_ros.bag.scan import check_bag
from ccrl_ros.errors import BagError, ConfigError
from ccrl_ros.yaml_input import read_yaml

SUPPORTED_VERSION = 9
STORAGES = ('mcap', 'sqlite3')

TopicSpec = Union[Iterable[str], Mapping[str, str], None]


class BagWarning(UserWarning):
    """A bag could be read, but not all of it (see the message)."""


def _one_line(text: object) -> str:
    return ' '.join(str(text).split())


class Bag:
    """An open bag. ``reader`` is the underlying ``rosbags.highlevel.AnyReader``."""

    def __init__(self, path: Path, reader: AnyReader, warning_list: list[str],
                 salvage: SalvageReport | None, metadata: dict[str, Any],
                 tmpdir: tempfile.TemporaryDirectory[str] | None) -> None:
        self.path = path
        self.reader = reader
        self.warnings = warning_list
        self.salvage = salvage          # set if the bag was read from its data (salvaged)
        self.metadata = metadata        # rosbag2_bagfile_information of what is read
        self._tmpdir = tmpdir

    # -- what is in it ---------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, str]:
        """``{topic: message type}`` of every recorded topic."""
        return {c.topic: c.msgtype for c in self.reader.connections}

    @property
    def counts(self) -> dict[str, int]:
        """``{topic: number of messages}``."""
        out: dict[str, int] = {}
        for conn in self.reader.connections:
            out[conn.topic] = out.get(conn.topic, 0) + conn.msgcount
        return out

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def start_time(self) -> int:
        """Timestamp (ns) of the first message (a huge number if there is none)."""
        return int(self.reader.start_time)

    @property
    def end_time(self) -> int:
        """Timestamp (ns) just after the last message (0 if there is none)."""
        return int(self.reader.end_time)

    def resolve(self, names: Iterable[str]) -> list[str]:
        """Full topic names for ``names`` (see the module docstring); ``BagError`` if one
        of them matches nothing."""
        return resolve_topics(self.path, self.topics, names)

    def check(self, topics: TopicSpec) -> None:
        """``BagError`` unless every topic in ``topics`` is recorded (with the given type,
        if ``topics`` is a mapping ``{name: type}``)."""
        if topics is None:
            return
        if isinstance(topics, str):
            topics = [topics]
        have = self.topics
        if isinstance(topics, Mapping):
            for name, msgtype in topics.items():
                for full in resolve_topics(self.path, have, [name]):
                    if have[full] != msgtype:
                        raise BagError(f'{self.path}: topic {full} has type {have[full]}, '
                                       f'expected {msgtype}')
        else:
            resolve_topics(self.path, have, list(topics))

    # -- messages --------------------------------------------------------------------------

    def connections(self, topics: Iterable[str] | None = None) -> list[Connection]:
        if topics is None:
            return list(self.reader.connections)
        wanted = set(self.resolve(topics))
        return [c for c in self.reader.connections if c.topic in wanted]

    def raw_messages(self, topics: Iterable[str] | None = None, *, start: int | None = None,
                     stop: int | None = None) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, timestamp ns, CDR bytes)`` in timestamp order."""
        conns = self.connections(topics)
        if not conns:
            return
        try:
            for conn, stamp, raw in self.reader.messages(conns, start=start, stop=stop):
                yield conn.topic, stamp, raw
        except Exception as err:  # noqa: BLE001 - rosbags raises many types; callers want one
            raise BagError(f'{self.path}: cannot read messages: {_one_line(err)}') from None

    def messages(self, topics: Iterable[str] | None = None, *, start: int | None = None,
                 stop: int | None = None) -> Iterator[tuple[str, int, Any]]:
        """``(topic, timestamp ns, message)`` in timestamp order, deserialized."""
        types = self.topics
        for topic, stamp, raw in self.raw_messages(topics, start=start, stop=stop):
            try:
                msg = self.reader.deserialize(raw, types[topic])
            except Exception as err:  # noqa: BLE001 - any decoding error of a corrupt message
                raise BagError(f'{self.path}: cannot deserialize a {types[topic]} on {topic} '
                               f'at {stamp}: {_one_line(err)}') from None
            yield topic, stamp, msg

    # -- life cycle ------------------------------------------------------------------------

    def close(self) -> None:
        if self.reader.stack is not None:
            self.reader.close()
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def resolve_topics(path: Path | str, have: Mapping[str, str] | Iterable[str],
                   names: Iterable[str]) -> list[str]:
    """Full names in ``have`` matching ``names`` (exact if absolute, else by suffix)."""
    if isinstance(names, str):
        names = [names]  # one topic, not its characters
    available = sorted(have)
    out: list[str] = []
    missing = []
    for name in names:
        if name.startswith('/'):
            found = [t for t in available if t == name]
        else:
            suffix = '/' + name.strip('/')
            found = [t for t in available if t == suffix or t.endswith(suffix)]
        if not found:
            missing.append(name)
        out.extend(t for t in found if t not in out)
    if missing:
        raise BagError(f'{path}: missing topic(s) {", ".join(missing)} '
                       f'(the bag has: {", ".join(available) or "nothing"})')
    return out


def _read_metadata(bag: Path) -> dict[str, Any] | None:
    """The rosbag2_bagfile_information of ``bag``, None if there is no metadata.yaml."""
    meta_path = bag / 'metadata.yaml'
    if not meta_path.is_file():
        return None
    try:
        data = read_yaml(meta_path, 'metadata')
    except ConfigError as err:
        raise BagError(f'{meta_path}: not valid YAML: {err.reason}') from None
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{meta_path}: not a rosbag2 metadata file '
                       '(no rosbag2_bagfile_information)')
    version = info.get('version')
    if not isinstance(version, int):
        raise BagError(f'{meta_path}: no rosbag2 format version')
    if version > SUPPORTED_VERSION:
        raise BagError(f'{bag}: written by a newer rosbag2 (format version {version}); '
                       f'this reader supports versions up to {SUPPORTED_VERSION}')
    storage = info.get('storage_identifier')
    if storage not in STORAGES:
        raise BagError(f'{bag}: storage {storage!r} is not supported '
                       f'(supported: {", ".join(STORAGES)})')
    return info


def _bag_folder(path: Path) -> Path:
    if not path.exists():
        raise BagError(f'{path}: no such bag folder')
    if path.is_file():
        if path.suffix == '.mcap':
            return path.parent   # the .mcap of a bag: read the whole bag
        raise BagError(f'{path}: not a rosbag2 folder (a file; give the bag folder)')
    return path


def open_bag(path: Path | str, *, topics: TopicSpec = None, repair: bool = True) -> Bag:
    """Open the bag folder ``path``; check ``topics`` (names, or ``{name: type}``) if given.

    ``repair=False`` refuses a bag that cannot be read through its index (unclosed, damaged,
    an index that disagrees with the data) with a ``BagError`` instead of salvaging it.
    """
    path = Path(path)
    bag = _bag_folder(path)
    meta = _read_metadata(bag)
    has_mcap = any(bag.glob('*.mcap'))
    if meta is None and not has_mcap:
        raise BagError(f'{bag}: not a rosbag2 folder (no metadata.yaml and no .mcap file)')
    if meta is not None and meta.get('storage_identifier') != 'mcap':
        result = _open_reader(path, bag, meta, [], None, None)   # sqlite3: no MCAP checks
    else:
        check = check_bag(bag)
        if check.trusted:
            assert meta is not None
            try:
                result = _open_reader(path, bag, meta, [], None, None)
            except BagError as err:
                if not repair:
                    raise
                # Consistent by our checks but still unreadable to rosbags: the data
                # section may be good, so salvage it like an unclosed bag.
                reason = str(err).split(': ', 1)[-1]
                result = _open_salvaged(path, bag, f'unreadable ({reason})', [])
        else:
            if meta is None:
                reason = 'not closed (recorder killed or still running)'
            elif not check.closed:
                reason = 'damaged (truncated .mcap)'
            elif check.index_problems:
                reason = 'damaged (its index is unreadable or disagrees with its data)'
            else:
                reason = 'damaged (data that fails its checks)'
            if not repair:
                raise BagError(f'{bag}: the bag is {reason}: {"; ".join(check.problems)}; '
                               f'`ccrl bag-repair {bag}` repairs it')
            result = _open_salvaged(path, bag, reason, check.index_problems)
    try:
        result.check(topics)
    except BaseException:
        result.close()
        raise
    for text in result.warnings:
        warnings.warn(BagWarning(text), stacklevel=2)
    return result


def _open_salvaged(path: Path, bag: Path, reason: str, index_problems: list[str]) -> Bag:
    tmpdir = tempfile.TemporaryDirectory(prefix='ccrl-bag-')
    try:
        copy = Path(tmpdir.name) / bag.name
        report = salvage_to(bag, copy, index_problems)
        text = (f'{bag}: bag {reason}; reading a salvaged copy: {report.summary()}; '
                f'`ccrl bag-repair {bag}` repairs it on disk')
        copy_meta = _read_metadata(copy)
        assert copy_meta is not None
        return _open_reader(path, copy, copy_meta, [text], report, tmpdir)
    except BaseException:
        tmpdir.cleanup()
        raise


def _open_reader(path: Path, folder: Path, meta: dict[str, Any], warning_list: list[str],
                 report: SalvageReport | None,
                 tmpdir: tempfile.TemporaryDirectory[str] | None) -> Bag:
    reader = AnyReader([folder])
    try:
        reader.open()
    except Exception as err:  # noqa: BLE001 - ReaderError, AnyReaderError, OSError, hashes..
        raise BagError(f'{path}: cannot open bag: {_one_line(err)}') from None
    return Bag(path, reader, warning_list, report, meta, tmpdir)


def iter_messages(path: Path | str, topics: Iterable[str] | None = None, *,
                  start: int | None = None, stop: int | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """``(topic, timestamp ns, message)`` of ``topics`` (all if None) of the bag at ``path``.

    Missing topics raise ``BagError`` before the first message; warnings as in open_bag.
    """
    names = None if topics is None else [topics] if isinstance(topics, str) else list(topics)
    with open_bag(path, topics=names) as bag:
        yield from bag.messages(names, start=start, stop=stop)


def bag_info(path: Path | str) -> dict[str, Any]:
    """A plain summary: topics with types and counts, time span, warnings."""
    with open_bag(path) as bag:
        return {
            'path': str(path),
            'topics': {t: {'type': ty, 'count': bag.counts.get(t, 0)}
                       for t, ty in sorted(bag.topics.items())},
            'message_count': bag.message_count,
            'start_time': bag.start_time if bag.message_count else None,
            'end_time': bag.end_time if bag.message_count else None,
            'warnings': list(bag.warnings),
        }
