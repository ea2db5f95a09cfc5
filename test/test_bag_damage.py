"""A bag damaged in its summary, cut short, or with an impossible chunk length (#21, 13-16).

One synthetic CCRL session is written once for the module (``test_analysis_bags``: the core's
session recorded through ``BagWriter``, flushed after every episode as the recorder does);
each test damages a copy of it the way a disk, a copy or a killed process can, and runs the
reader, ``ccrl audit``, ``ccrl analyze`` and ``ccrl bag-repair`` on it: never a traceback,
never a shorter run without saying why. Read what the data section holds, or refuse in one
line.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader

from ccrl_ros.analysis.runs.audit import audit
from ccrl_ros.analysis.runs.bag_report import analyze
from ccrl_ros.bag.reader import BagWarning, open_bag
from ccrl_ros.bag.scan import check_bag
from ccrl_ros.bag.writer import BagWriter
from ccrl_ros.errors import BagError

REPO = str(Path(__file__).resolve().parents[1])


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    """The bag of a 25-episode CCRL session, its messages and its analysis."""
    from test_analysis_bags import CASES, write_session_bag
    root = tmp_path_factory.mktemp('damage')
    write_session_bag(CASES['ccrl_limited'], root / 'bag')
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with open_bag(root / 'bag') as bag:
            messages = list(bag.raw_messages())
    analyses, _ = analyze([str(root / 'bag')], str(root / 'analysis'), plots=False,
                          html=False)
    return {'bag': root / 'bag', 'messages': messages, 'measures': analyses[0].measures}


def mcap_of(bag: Path) -> Path:
    (path,) = sorted(bag.glob('*.mcap'))
    return path


def damaged(src: Path, dst: Path, change) -> Path:
    """A copy of the bag folder ``src`` whose .mcap bytes went through ``change``."""
    shutil.copytree(src, dst)
    path = mcap_of(dst)
    data = bytearray(path.read_bytes())
    out = change(data)
    path.write_bytes(bytes(data if out is None else out))
    return dst


def summary_start(data: bytes | bytearray) -> int:
    """Where the summary section begins (the footer's field, read from the file's end)."""
    footer = len(data) - 8 - (1 + 8 + 8 + 8 + 4)
    return int.from_bytes(data[footer + 9:footer + 17], 'little')


def chunk_offsets(bag: Path) -> list[int]:
    with mcap_of(bag).open('rb') as fobj:
        summary = make_reader(fobj).get_summary()
    assert summary is not None
    return sorted(ix.chunk_start_offset for ix in summary.chunk_indexes)


def ccrl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', *args], cwd=REPO,
                          capture_output=True, text=True, timeout=300)


def assert_one_line_error(out: subprocess.CompletedProcess, command: str, pattern: str):
    assert 'Traceback' not in out.stderr, out.stderr
    assert out.returncode == 2, out.stdout + out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith(f'ccrl {command}: error: '), line
    assert re.search(pattern, line), line


# -- 13: a damaged summary: the data section is read ------------------------------------------

def _not_utf8(data: bytearray) -> None:
    start = summary_start(data)
    data[data.index(b'module', start)] = 0xff    # inside an IDL schema of the summary


def _unparsable(data: bytearray) -> None:
    start = summary_start(data)
    i = data.index(b'string data', start)        # std_msgs/msg/String in the summary
    data[i:i + 6] = b'strin$'


@pytest.mark.parametrize('change', [_not_utf8, _unparsable], ids=['not-utf8', 'unparsable'])
def test_a_damaged_schema_in_the_summary_is_read_from_the_data(session, tmp_path, change):
    bag = damaged(session['bag'], tmp_path / 'bag', change)
    assert not check_bag(bag).trusted
    with pytest.warns(BagWarning, match=r"summary's schema \d+ differs from the data's"):
        with open_bag(bag) as opened:
            assert list(opened.raw_messages()) == session['messages']
    result = audit(bag)
    assert result.conforms, result.report()
    analyses, _ = analyze([str(bag)], str(tmp_path / 'out'), plots=False, html=False,
                          audit=False)
    assert analyses[0].measures['hs'] == session['measures']['hs']
    assert analyses[0].measures['episodes'] == session['measures']['episodes']
    out = ccrl('bag-repair', str(bag))
    assert out.returncode == 0 and 'Traceback' not in out.stderr, out.stdout + out.stderr
    assert 'repaired' in out.stdout and '0 of 14691 messages lost' in out.stdout, out.stdout
    assert check_bag(bag).trusted


def test_a_definition_that_does_not_parse_anywhere_is_refused_in_one_line(session, tmp_path):
    # A consistent bag (CRCs and index true) whose writer stored a broken definition: the
    # topic cannot be read by anyone; the rest of the bag still is, and the loss is said.
    from test_analysis_bags import copy_bag
    copy_bag(session['bag'], tmp_path / 'copy', lambda *_: None)
    with open_bag(tmp_path / 'copy') as src:
        conns = list(src.reader.connections)
        raw = list(src.reader.messages())
    writer = BagWriter(tmp_path / 'bag', flush_period=None).open()
    out = {}
    for c in conns:
        broken = c.topic.endswith('/session_config')
        out[c.topic] = writer.add_connection(
            c.topic, c.msgtype, msgdef='strin$ data\n' if broken else None,
            rihs01='RIHS01_' + '0' * 64 if broken else None)
    for conn, stamp, data in raw:
        writer.write(out[conn.topic], stamp, data)
    writer.close()
    with pytest.warns(BagWarning, match=r"session_config: its schema 'std_msgs/msg/String' "
                                        r'does not parse .*its messages are skipped'):
        with open_bag(tmp_path / 'bag') as opened:
            # (The world shares the schema of std_msgs/msg/String: lost with it.)
            assert not any(t.endswith(('/session_config', '/world')) for t in opened.topics)
            assert opened.message_count == len(raw) - 2
    result = ccrl('audit', str(tmp_path / 'bag'))
    assert_one_line_error(result, 'audit', r'missing topic\(s\) session_config.*does not parse')


# -- 14, 15: a file cut short ---------------------------------------------------------------

@pytest.mark.parametrize('keep', [8, 13, 'before-first-chunk', 'at-first-chunk'])
def test_a_bag_cut_before_its_first_chunk_is_called_truncated(session, tmp_path, keep):
    first = chunk_offsets(session['bag'])[0]
    cut = {'before-first-chunk': first - 3, 'at-first-chunk': first}.get(keep, keep)
    bag = damaged(session['bag'], tmp_path / 'bag', lambda d: d[:cut])
    with pytest.raises(BagError, match='truncated before its first chunk') as err:
        audit(bag)
    assert f'holds {cut} bytes and none of its messages; metadata.yaml counts 14691' in \
        str(err.value)
    for command in ('audit', 'analyze'):
        extra = ['--out', str(tmp_path / 'out'), '--match-sessions', '0'] \
            if command == 'analyze' else []
        out = ccrl(command, str(bag), *extra)
        assert_one_line_error(out, command, 'truncated before its first chunk')
    out = ccrl('bag-repair', str(bag))
    assert out.returncode == 0 and 'Traceback' not in out.stderr, out.stdout + out.stderr
    assert '14691 of 14691 messages lost' in out.stdout
    assert mcap_of(bag).with_name(mcap_of(bag).name + '.damaged').exists() or \
        list(bag.glob('*.damaged')), 'the original bytes are kept'


# -- 16: a chunk of impossible length, the later chunks located by the summary ---------------

def test_a_chunk_of_impossible_length_loses_only_its_own_episodes(session, tmp_path):
    offsets = chunk_offsets(session['bag'])
    bad = offsets[len(offsets) // 3]

    def impossible(data: bytearray) -> None:
        data[bad + 1:bad + 9] = (1 << 62).to_bytes(8, 'little')
    bag = damaged(session['bag'], tmp_path / 'bag', impossible)
    damage = check_bag(bag).damage
    assert len(damage) == 1 and f'bytes {bad}-' in damage[0], damage
    assert 'read on at byte' in damage[0] and 'messages lost' in damage[0], damage
    lost = int(re.search(r'(\d+) messages lost', damage[0]).group(1))
    with pytest.warns(BagWarning):
        with open_bag(bag) as opened:
            got = list(opened.raw_messages())
    assert len(got) == len(session['messages']) - lost > len(session['messages']) // 2
    assert set(got) <= set(session['messages'])
    analyses, _ = analyze([str(bag)], str(tmp_path / 'out'), plots=False, html=False)
    m = analyses[0].measures
    absent = analyses[0].run.absent
    # Every episode but those recorded in the lost chunk: one flush per episode.
    assert absent and m['episodes'] == 25 - len(absent) - len(analyses[0].run.incomplete)
    assert max(analyses[0].run.numbers) == 25
    text = ' '.join(analyses[0].run.warnings)
    assert 'not in the bag (lost where the bag is damaged' in text, text
    assert f'bytes {bad}-' in text, text
    assert analyses[0].audit is not None and 'departure' not in analyses[0].audit.verdict()
    out = ccrl('bag-repair', str(bag))
    assert out.returncode == 0 and f'{lost} of 14691 messages lost' in out.stdout, out.stdout


def test_episodes_missing_from_a_bag_whose_damage_lost_nothing_are_not_blamed_on_it(session,
                                                                                  tmp_path):
    # Review 9: any warning (here a summary schema read from the data instead, nothing lost)
    # made every gap "lost where the bag is damaged".
    with open_bag(session['bag']) as bag:
        types = bag.topics
        stamps = [stamp for _topic, stamp, _raw in bag.raw_messages()]
    lo, hi = stamps[len(stamps) * 2 // 5], stamps[len(stamps) * 3 // 5]
    gap = tmp_path / 'gap'
    writer = BagWriter(gap, flush_period=None).open()
    conns = {}
    with open_bag(session['bag']) as bag:
        for topic, stamp, raw in bag.raw_messages():
            if lo < stamp < hi and topic not in ('/session_config', '/world'):
                continue
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, types[topic])
            writer.write(conns[topic], stamp, raw)
    writer.close()
    bag = damaged(gap, tmp_path / 'bag', _not_utf8)
    with pytest.warns(BagWarning, match=r"summary's schema \d+ differs from the data's"):
        with open_bag(bag) as opened:
            assert opened.salvage is not None and not opened.salvage.problems
    analyses, _ = analyze([str(bag)], str(tmp_path / 'out'), plots=False, html=False,
                          audit=False)
    run = analyses[0].run
    text = ' '.join(run.warnings)
    assert run.absent and 'not in the bag' in text, text
    assert 'differs from the data' in text and 'lost where the bag is damaged' not in text, text


def test_garbage_after_a_killed_recorders_last_chunk_that_parses_as_a_message_is_not_read(
        session, tmp_path):
    # The disk's bytes after a killed writer's last chunk once parsed as a loose Message
    # record of a real channel (test_bag_integrity's 5000 random bytes): a file that keeps
    # its messages in chunks never writes one outside them, so it is the torn tail.
    import struct
    last = chunk_offsets(session['bag'])[-1]
    body = struct.pack('<HIQQ', 1, 7, 10**18, 10**18) + b'garbage that parses'
    loose = bytes([0x05]) + struct.pack('<Q', len(body)) + body

    def cut(data: bytearray) -> bytes:
        with mcap_of(session['bag']).open('rb') as fobj:
            summary = make_reader(fobj).get_summary()
        assert summary is not None
        (ix,) = [c for c in summary.chunk_indexes if c.chunk_start_offset == last]
        end = ix.chunk_start_offset + ix.chunk_length + ix.message_index_length
        return bytes(data[:end]) + loose + bytes(64)
    bag = damaged(session['bag'], tmp_path / 'bag', cut)
    (bag / 'metadata.yaml').unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        with open_bag(bag) as reader:
            messages = list(reader.raw_messages())
    assert messages and messages == session['messages'][:len(messages)]
    assert any('outside any chunk' in str(w.message) or 'tail' in str(w.message)
               for w in caught), [str(w.message) for w in caught]
