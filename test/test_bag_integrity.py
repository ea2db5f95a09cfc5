"""A damaged or doctored bag is never read as a shorter good one.

One real session is recorded once for the module (``ccrl launch``: every node a process, the
recorder writing MCAP); each test builds an altered copy of its bag in the test and feeds it
to the reader, ``ccrl audit``, ``ccrl analyze`` and ``ccrl bag-repair``. The storage layer
must notice every change (chunk CRCs, an index that disagrees with the data, a summary that
is not what was written), the reader must then read the data itself and say so, and
``bag-repair`` must rebuild the index (never "complete, nothing to repair"). A session_config
changed consistently (a bag rewritten with fresh CRCs) must be found by the audit's
consistency check against the recorded world, the episodes, the session's end and the nodes'
start lines. Two recordings in one folder without metadata.yaml are refused.
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import struct
import subprocess
import uuid
import warnings
from argparse import Namespace
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from conftest import PYTHON, REPO, _claim_domain, kill_token
from ccrl_ros.analysis.runs.audit import audit
from ccrl_ros.analysis.runs.bag_report import analyze
from ccrl_ros.bag import salvage
from ccrl_ros.cli import bag_repair
from ccrl_ros.bag.reader import BagWarning, open_bag
from ccrl_ros.bag.scan import check_bag
from ccrl_ros.errors import BagError

EPISODES = 40
SESSION = {'world': 'I', 'episodes': EPISODES, 'seed': 0, 'learner': {'beta': 1.3},
           'advisor': {'tau': 0.01, 'view': 'full'},
           'method': {'method': 'ccrl', 'lam': 0.05, 'omega': 1.0}}


def record_session(root: Path, session: dict, timeout: float = 240.0) -> Path:
    """Run ``session`` with ``ccrl launch`` (recording) on a domain of its own; its folder."""
    domain, fd = _claim_domain()
    token = uuid.uuid4().hex
    try:
        system = {'session': session, 'out_dir': str(root / 'runs'), 'record': True,
                  'ready_timeout': 90.0}
        (root / 'system.yaml').write_text(yaml.safe_dump(system))
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(domain), CCRL_TEST_TOKEN=token, PYTHONUNBUFFERED='1',
                   PYTHONPATH=os.pathsep.join([REPO] + [p for p in os.environ.get(
                       'PYTHONPATH', '').split(os.pathsep) if p]))
        proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(root / 'system.yaml'),
                               '--domain-id', str(domain), '--quiet'], env=env, cwd=REPO,
                              capture_output=True, text=True, timeout=timeout)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        (folder,) = sorted((root / 'runs').glob('*'))
        return folder
    finally:
        kill_token(token)
        os.close(fd)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Path:
    """The bag folder of a fresh 40-episode CCRL session (expert advisor)."""
    pytest.importorskip('rclpy')
    return record_session(tmp_path_factory.mktemp('recorded'), SESSION) / 'bag'


@pytest.fixture(scope='module')
def original(recorded, tmp_path_factory):
    """What the untouched bag gives: messages, audit, measures."""
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with open_bag(recorded) as bag:
            messages = list(bag.raw_messages())
            counts = bag.counts
    analyses, _ = analyze([str(recorded)], str(tmp_path_factory.mktemp('analysis')),
                          plots=False, html=False)
    return {'messages': messages, 'counts': counts, 'measures': analyses[0].measures,
            'audit': analyses[0].audit}


def mcap_of(bag: Path) -> Path:
    (path,) = sorted(bag.glob('*.mcap'))
    return path


def altered(src: Path, dst: Path, change) -> Path:
    """A copy of the bag folder ``src`` whose .mcap bytes went through ``change``."""
    shutil.copytree(src, dst)
    path = mcap_of(dst)
    data = bytearray(path.read_bytes())
    out = change(data)
    path.write_bytes(bytes(data if out is None else out))
    return dst


def summary_of(bag: Path):
    with mcap_of(bag).open('rb') as fobj:
        return make_reader(fobj).get_summary()


def chunk_index(bag: Path, k: int):
    return sorted(summary_of(bag).chunk_indexes, key=lambda c: c.chunk_start_offset)[k]


def chunk_data_start(ix) -> int:
    """Offset of the first byte of a chunk's records (its header is 9 + 28 + 4 + len + 8)."""
    return ix.chunk_start_offset + 9 + 28 + 4 + len(ix.compression) + 8


def anyreader_count(bag: Path) -> int:
    with AnyReader([bag]) as reader:
        return sum(1 for _ in reader.messages())


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def repair_cli(bag: Path) -> str:
    """What ``ccrl bag-repair BAG`` prints (its run_cli, in this process)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert bag_repair.run_cli(Namespace(bags=[bag], discard_damaged=False)) == 0
    return out.getvalue()


def read_with_warning(bag: Path, pattern: str):
    with pytest.warns(BagWarning, match=pattern) as caught:
        with open_bag(bag) as opened:
            messages = list(opened.raw_messages())
    # The bag's warning, not the first caught: a file another test left to the garbage
    # collector once warned first ("unclosed file ...", a ResourceWarning).
    (first, *_rest) = [w for w in caught if issubclass(w.category, BagWarning)
                       and re.search(pattern, str(w.message))]
    return messages, str(first.message)


def assert_repaired(bag: Path, expect_messages: list | None = None) -> str:
    """``ccrl bag-repair`` rebuilds the bag (it does not call it complete) and the result is
    trusted; the second repair has nothing left to do."""
    out = repair_cli(bag)
    assert 'nothing to repair' not in out and 'repaired' in out, out
    assert check_bag(bag).trusted, check_bag(bag).problems
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with open_bag(bag) as opened:
            got = list(opened.raw_messages())
    if expect_messages is not None:
        assert got == expect_messages
    assert 'complete, nothing to repair' in repair_cli(bag)
    return out


# -- the untouched bag ------------------------------------------------------------------------

@pytest.mark.ros
def test_a_fresh_bag_has_crcs_and_an_index_that_tells_the_truth(recorded, original):
    check = check_bag(recorded)
    assert check.trusted, check.problems
    (scan,) = check.scans
    assert scan.header.library.startswith('ccrl_ros') and scan.recording_id
    assert scan.chunks and all(c.record.uncompressed_crc != 0 for c in scan.chunks)
    assert scan.data_end_record.data_section_crc != 0 and scan.footer.summary_crc != 0
    # mcap's own reader validates the same CRCs and finds every message.
    with mcap_of(recorded).open('rb') as fobj:
        n = sum(1 for _ in make_reader(fobj, validate_crcs=True).iter_messages())
    assert n == len(original['messages']) == sum(original['counts'].values())
    assert original['audit'].conforms, original['audit'].report()
    assert original['audit'].episodes == EPISODES
    assert any('session_config agrees with' in n and 'start lines' in n
               for n in original['audit'].notes)
    out = cli('bag-repair', str(recorded))
    assert out.returncode == 0 and 'complete, nothing to repair' in out.stdout


# -- the storage layer ------------------------------------------------------------------------

@pytest.mark.ros
def test_a_byte_changed_in_message_data_fails_its_chunk_crc(recorded, original, tmp_path):
    ix = chunk_index(recorded, 5)

    def flip(data):
        data[chunk_data_start(ix) + ix.uncompressed_size // 2] ^= 0x40
    bag = altered(recorded, tmp_path / 'bag', flip)
    assert any('CRC' in p for p in check_bag(bag).problems)
    messages, text = read_with_warning(bag, 'damaged .data that fails its checks')
    assert 'chunk at byte' in text and 'CRC' in text and 'messages dropped' in text
    kept = set(messages)
    lost = [m for m in original['messages'] if m not in kept]
    assert lost and len(messages) + len(lost) == len(original['messages'])
    result = audit(bag)
    assert any('CRC' in w for w in result.warnings)   # never a silent shorter bag
    report = assert_repaired(bag)
    assert 'CRC' in report


@pytest.mark.ros
def test_a_changed_chunk_index_time_is_found_and_the_data_read_instead(
        recorded, original, tmp_path):
    ix = chunk_index(recorded, 3)
    old = struct.pack('<QQQ', ix.message_start_time, ix.message_end_time,
                      ix.chunk_start_offset)
    new = struct.pack('<QQQ', ix.message_start_time, ix.message_start_time,
                      ix.chunk_start_offset)

    def retime(data):
        at = bytes(data).rindex(old)   # the chunk index, in the summary
        data[at:at + len(old)] = new
    bag = altered(recorded, tmp_path / 'bag', retime)
    # A reader that trusts the index reads fewer messages, without a word.
    assert anyreader_count(bag) < len(original['messages'])
    problems = check_bag(bag).problems
    assert any('message end time' in p for p in problems), problems
    messages, text = read_with_warning(bag, 'disagrees with its data')
    assert messages == original['messages']
    result = audit(bag)
    assert result.conforms and result.episodes == EPISODES, result.report()
    analyses, _ = analyze([str(bag)], str(tmp_path / 'analysis'), plots=False, html=False)
    for key in ('sp', 'hs', 'ar', 'greedy_length'):
        assert analyses[0].measures[key] == original['measures'][key]
    assert_repaired(bag, original['messages'])


def chunk_bytes(data: bytearray, ix) -> tuple[int, int]:
    """(start, end) of a chunk record and its message indexes."""
    start = ix.chunk_start_offset
    return start, start + ix.chunk_length + ix.message_index_length


@pytest.mark.ros
def test_a_duplicated_chunk_is_found_and_read_once(recorded, original, tmp_path):
    ix = chunk_index(recorded, 4)

    def duplicate(data):
        start, end = chunk_bytes(data, ix)
        return data[:end] + data[start:end] + data[end:]
    bag = altered(recorded, tmp_path / 'bag', duplicate)
    problems = check_bag(bag).problems
    assert any('copy of the chunk' in p for p in problems), problems
    messages, text = read_with_warning(bag, 'disagrees with its data')
    assert 'copy of the chunk' in text
    assert messages == original['messages']          # not twice
    result = audit(bag)
    assert result.conforms and result.episodes == EPISODES, result.report()
    assert_repaired(bag, original['messages'])


@pytest.mark.ros
def test_a_deleted_chunk_is_found_and_the_loss_reported(recorded, original, tmp_path):
    ix = chunk_index(recorded, 4)

    def delete(data):
        start, end = chunk_bytes(data, ix)
        return data[:start] + data[end:]
    bag = altered(recorded, tmp_path / 'bag', delete)
    problems = check_bag(bag).problems
    assert any('chunk index' in p for p in problems), problems
    messages, text = read_with_warning(bag, 'disagrees with its data')
    total = len(original['messages'])
    assert f'{total - len(messages)} of {total} messages lost' in text
    assert 0 < total - len(messages) < total
    result = audit(bag)
    assert not (result.conforms and result.episodes == EPISODES)
    assert any('messages lost' in w for w in result.warnings)
    assert_repaired(bag)


@pytest.mark.ros
@pytest.mark.parametrize('field', ['uncompressed_size', 'chunk_length'])
def test_a_byte_flipped_in_the_summary_is_found_and_repaired(recorded, original, tmp_path,
                                                             field):
    ix = chunk_index(recorded, 2)

    def flip(data):
        tail = struct.pack('<Q', ix.compressed_size) + struct.pack('<Q', ix.uncompressed_size)
        at = bytes(data).rindex(tail)          # the end of this chunk's index entry
        if field == 'uncompressed_size':
            data[at + 8] ^= 0x01               # rosbags: "Chunk size mismatch"
        else:
            head = struct.pack('<QQQ', ix.message_start_time, ix.message_end_time,
                               ix.chunk_start_offset)
            where = bytes(data).rindex(head) + len(head)
            data[where] ^= 0x01
    bag = altered(recorded, tmp_path / 'bag', flip)
    problems = check_bag(bag).problems
    assert any('summary CRC' in p for p in problems), problems
    messages, _text = read_with_warning(bag, 'disagrees with its data')
    assert messages == original['messages']
    assert_repaired(bag, original['messages'])


@pytest.mark.ros
def test_a_wrong_non_zero_crc_is_found_and_repaired(recorded, original, tmp_path):
    ix = chunk_index(recorded, 6)
    at = ix.chunk_start_offset + 9 + 24       # start, end, size: then the CRC

    def wrong(data):
        crc = int.from_bytes(data[at:at + 4], 'little')
        data[at:at + 4] = ((crc + 1) & 0xffffffff or 1).to_bytes(4, 'little')
    bag = altered(recorded, tmp_path / 'bag', wrong)
    assert any('CRC' in p for p in check_bag(bag).problems)
    _messages, text = read_with_warning(bag, 'damaged')
    assert 'CRC' in text
    assert 'CRC' in assert_repaired(bag)


@pytest.mark.ros
def test_a_zeroed_crc_in_a_file_whose_writer_writes_them_is_not_trusted(recorded, tmp_path):
    ix = chunk_index(recorded, 1)
    at = ix.chunk_start_offset + 9 + 24

    def zero(data):
        data[at:at + 4] = b'\0\0\0\0'
    bag = altered(recorded, tmp_path / 'bag', zero)
    assert any('has no CRC' in p for p in check_bag(bag).problems)
    assert_repaired(bag)


@pytest.mark.ros
def test_a_killed_recorders_bag_and_garbage_after_it(recorded, original, tmp_path):
    # The file as a killed recorder leaves it: no summary, no metadata.yaml, and after it
    # whatever the disk held (garbage).
    ix = chunk_index(recorded, 8)

    def kill(data):
        start, end = chunk_bytes(data, ix)
        return data[:end] + os.urandom(5000)
    bag = altered(recorded, tmp_path / 'bag', kill)
    (bag / 'metadata.yaml').unlink()
    messages, text = read_with_warning(bag, 'not closed')
    assert messages == original['messages'][:len(messages)] and messages
    assert 'bytes of incomplete tail dropped' in text
    report = salvage.repair_bag(bag)
    assert not report.complete and report.bytes_lost >= 5000 - 9
    assert check_bag(bag).trusted


# -- session_config changed ----------------------------------------------------------------

@pytest.mark.ros
def test_session_config_changed_inside_a_chunk_is_caught_by_its_crc(recorded, tmp_path):
    def edit(data):
        text = f'episodes: {EPISODES}\n'.encode()
        at = bytes(data).index(text)
        data[at + len('episodes: ')] = ord('2')   # 40 -> 20, one byte
    bag = altered(recorded, tmp_path / 'bag', edit)
    assert any('CRC' in p for p in check_bag(bag).problems)
    out = cli('audit', str(bag))
    assert out.returncode != 0
    assert 'CRC' in out.stdout + out.stderr, out.stdout + out.stderr
    assert 'conforms' not in out.stdout


def rewrite(src: Path, dst: Path, config_edit=None, world_edit=None) -> Path:
    """A consistent forgery: the bag rewritten message by message (fresh chunks, CRCs and
    index) with session_config (and/or the world message) changed."""
    from test_analysis_bags import copy_bag

    def edit(topic, _i, msg):
        if topic.endswith('/session_config') and config_edit is not None:
            doc = yaml.safe_load(msg.data)
            config_edit(doc)
            msg.data = yaml.safe_dump(doc, sort_keys=False)
            return msg
        if topic.endswith('/world') and world_edit is not None:
            doc = yaml.safe_load(msg.data)
            world_edit(doc)
            msg.data = yaml.safe_dump(doc, sort_keys=False)
            return msg
        return None
    copy_bag(src, dst, edit)
    assert check_bag(dst).trusted
    return dst


def _set(path: str, value):
    def edit(doc):
        node = doc
        *parents, key = path.split('.')
        for p in parents:
            node = node[p]
        node[key] = value
    return edit


@pytest.mark.ros
@pytest.mark.parametrize('path, value, finding', [
    ('episodes', EPISODES // 2, f'session_config says the session has {EPISODES // 2}'),
    ('advisor.tau', 0.3, 'advisor 0 tau 0.01, session_config 0.3'),
    ('method.omega', 3.0, 'omega 1, session_config 3'),
    ('method.lam', 0.2, 'lam 0.05, session_config 0.2'),
    ('world', 'X', "session_config names world 'X', but the simulator published world 'I'"),
    ('world', 'II', "session_config names world 'II', but the simulator published world 'I'"),
    ('seed', 7, 'seed 0, session_config 7'),
])
def test_a_consistently_changed_session_config_is_named_by_the_audit(
        recorded, tmp_path, path, value, finding):
    bag = rewrite(recorded, tmp_path / 'bag', _set(path, value))
    result = audit(bag)
    assert not result.conforms
    assert result.departures[0].check == 'consistency', result.report()
    assert finding in result.departures[0].message, result.report()
    if path == 'episodes':
        out = cli('audit', str(bag))
        assert out.returncode == 1 and 'consistency' in out.stdout, out.stdout + out.stderr
    # The audit of this bag ran above: the analysis is asked only for its warning.
    analyses, _ = analyze([str(bag)], str(tmp_path / 'analysis'), plots=False, html=False,
                          audit=False)
    assert any('inconsistent recording' in w and finding in w for w in analyses[0].run.warnings)


@pytest.mark.ros
def test_fewer_episodes_in_the_config_do_not_hide_the_recorded_ones(recorded, tmp_path):
    bag = rewrite(recorded, tmp_path / 'bag', _set('episodes', EPISODES // 2))
    text = audit(bag, limit=20).report()
    assert f'the bag holds episodes up to {EPISODES}' in text
    assert f"the supervisor's final status says the session ran {EPISODES} episodes" in text


def test_a_changed_budget_is_found_in_a_budgeted_session(tmp_path):
    from test_analysis_bags import session, write_session_bag
    cfg = session(episodes=30, method={'method': 'early', 'budget': 120})
    write_session_bag(cfg, tmp_path / 'early')
    assert audit(tmp_path / 'early').conforms
    bag = rewrite(tmp_path / 'early', tmp_path / 'bag', _set('method.budget', 50))
    result = audit(bag, limit=20)
    assert not result.conforms
    assert any('more than the advice budget of 50' in d.message for d in result.departures), \
        result.report()


# -- several recordings in one folder ------------------------------------------------------

@pytest.mark.ros
def test_two_recordings_in_one_folder_without_metadata_are_refused(recorded, tmp_path):
    from test_analysis_bags import session, write_session_bag
    write_session_bag(session(episodes=5), tmp_path / 'other')
    mixed = tmp_path / 'mixed'
    mixed.mkdir()
    shutil.copy(mcap_of(recorded), mixed / 'run1.mcap')
    shutil.copy(mcap_of(tmp_path / 'other'), mixed / 'run2.mcap')
    for attempt in (lambda: open_bag(mixed), lambda: salvage.repair_bag(mixed)):
        with pytest.raises(BagError, match='refusing to mix recordings') as err:
            attempt()
        assert '\n' not in str(err.value)
    out = cli('audit', str(mixed))
    assert out.returncode == 2 and 'refusing to mix recordings' in out.stderr + out.stdout
    # One of them alone is a bag (an unclosed one: no metadata.yaml).
    (mixed / 'run2.mcap').unlink()
    with pytest.warns(BagWarning, match='not closed'):
        with open_bag(mixed) as opened:
            assert opened.message_count == sum(1 for _ in opened.raw_messages())


@pytest.mark.ros
def test_bag_repair_command_reports_the_rebuilt_index(recorded, tmp_path, capsys):
    ix = chunk_index(recorded, 3)

    def retime(data):
        old = struct.pack('<QQQ', ix.message_start_time, ix.message_end_time,
                          ix.chunk_start_offset)
        at = bytes(data).rindex(old)
        data[at + 8:at + 16] = struct.pack('<Q', ix.message_start_time)
    bag = altered(recorded, tmp_path / 'bag', retime)
    assert bag_repair.run_cli(Namespace(bags=[bag], discard_damaged=False)) == 0
    text = capsys.readouterr().out
    assert 'repaired' in text and 'index rebuilt from the data' in text
    assert (bag / 'metadata.yaml.damaged').is_file()
    assert check_bag(bag).trusted


@pytest.mark.parametrize('episodes', [12, 40])
def test_a_recording_that_disagrees_with_itself_is_measured_from_one_source(tmp_path,
                                                                            episodes):
    # session_config's episode count rewritten (fresh CRCs): the decisions, summaries and
    # the final status still say 25. Every measure comes from those 25, the analysis says
    # so per measure, and the audit still names the disagreement.
    from test_analysis_bags import CASES, write_session_bag
    from ccrl_ros.analysis.runs.bag_report import measure_labels, read_episodes_csv
    write_session_bag(CASES['ccrl_limited'], tmp_path / 'orig')
    (good,), _ = analyze([str(tmp_path / 'orig')], str(tmp_path / 'a0'), plots=False,
                         html=False)
    bag = rewrite(tmp_path / 'orig', tmp_path / 'bag', _set('episodes', episodes))
    (a,), _ = analyze([str(bag)], str(tmp_path / 'a1'), plots=False, html=False)
    m = a.measures
    labels = measure_labels()
    keys = [k for k, _label in labels] + ['greedy_length', 'hs_by_advisor']
    assert {k: m[k] for k in keys} == {k: good.measures[k] for k in keys}
    df = read_episodes_csv(tmp_path / 'a1' / 'episodes.csv')
    assert len(df) == m['episodes'] == 25 and df['helped'].sum() == m['hs']
    assert df['requests'].sum() == m['requests'] and df['steps'].sum() == m['total_steps']
    sources = m['consistency']
    assert sources['recorded_episodes'] == 25 and sources['session_config_episodes'] == \
        episodes
    assert set(sources['per_measure']) == {k for k, _label in labels}
    text = ' '.join(a.run.warnings)
    assert "every measure is computed from the 25 episodes the rest of the recording " \
        f"states (decisions, summaries, the session's end), not from session_config's " \
        f'{episodes}' in text
    for key, label in labels:
        both = sources['per_measure'][key]
        if both['used'] != both['session_config']:
            assert f"{label} {both['used']} over episodes 1-25 as recorded; " \
                f"{both['session_config']} over session_config's {episodes} episodes" in text
    assert a.audit is not None and not a.audit.conforms
    assert a.audit.departures[0].check == 'consistency'
