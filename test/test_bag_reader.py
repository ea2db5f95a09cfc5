"""Reading bags without ROS: complete bags, unclosed and truncated ones, and the one-line errors.

The bags here are written by ccrl_ros.bag.writer with messages serialized by rosbags, so no
ROS is needed; test_recorder.py does the same with a real recorder process.
"""
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from ccrl_ros.bag import types
from ccrl_ros.bag.reader import BagWarning, bag_info, iter_messages, open_bag
from ccrl_ros.bag.writer import BagWriter
from ccrl_ros.errors import BagError

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000
STORE = types.jazzy_store()
INT_ARRAY = 'std_msgs/msg/Int32MultiArray'
STRING = 'std_msgs/msg/String'
STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'


def int_array(i):
    cls = STORE.types[INT_ARRAY]
    layout = STORE.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
    return bytes(STORE.serialize_cdr(cls(layout=layout, data=np.array([i, 2 * i], np.int32)),
                                     INT_ARRAY))


def string(text):
    return bytes(STORE.serialize_cdr(STORE.types[STRING](data=text), STRING))


def write_bag(path, n=100, flush_at=(), close=True):
    """A bag with n actions (ns /ccrl) and a string every 10; returns the writer."""
    writer = BagWriter(path, flush_period=None).open()
    act = writer.add_connection('/ccrl/action', INT_ARRAY)
    log = writer.add_connection('/ccrl/log', STRING)
    writer.add_connection('/ccrl/episode_summary', STATUS)  # a topic with no message
    for i in range(n):
        writer.write(act, T0 + i * 1000, int_array(i))
        if i % 10 == 0:
            writer.write(log, T0 + i * 1000 + 1, string(f'line {i}'))
        if i + 1 in flush_at:
            writer.flush()
    if close:
        writer.close()
    return writer


def crash_bag(path, n_flushed, n_unflushed):
    """A bag whose writer process died (os._exit) after n_flushed + n_unflushed messages."""
    code = (
        'import os, sys\n'
        f'sys.path.insert(0, {str(Path(__file__).parent)!r})\n'
        'from test_bag_reader import write_bag\n'
        f'w = write_bag({str(path)!r}, n={n_flushed + n_unflushed}, '
        f'flush_at=({n_flushed},), close=False)\n'
        'os._exit(0)\n')
    subprocess.run([sys.executable, '-c', code], cwd=REPO, check=True, timeout=60)


def read_actions(path):
    return [int(m.data[0]) for _t, _s, m in iter_messages(path, ['action'])]


# -- complete bags ---------------------------------------------------------------------------

def test_complete_bag_round_trip(tmp_path):
    write_bag(tmp_path / 'b', n=100)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with open_bag(tmp_path / 'b', topics={'action': INT_ARRAY, '/ccrl/log': STRING}) as bag:
            assert bag.warnings == [] and bag.salvage is None
            assert bag.counts == {'/ccrl/action': 100, '/ccrl/log': 10,
                                  '/ccrl/episode_summary': 0}
            assert bag.topics['/ccrl/episode_summary'] == STATUS
            msgs = list(bag.messages(['action', 'log']))
    assert [t for t, _s, _m in msgs[:3]] == ['/ccrl/action', '/ccrl/log', '/ccrl/action']
    stamps = [s for _t, s, _m in msgs]
    assert stamps == sorted(stamps)
    assert read_actions(tmp_path / 'b') == list(range(100))
    assert (tmp_path / 'b' / 'b.mcap').is_file() and (tmp_path / 'b' / 'metadata.yaml').is_file()


def test_relative_names_match_every_namespace(tmp_path):
    writer = BagWriter(tmp_path / 'fleet').open()
    for ns in ('/robot_1', '/robot_2'):
        conn = writer.add_connection(f'{ns}/action', INT_ARRAY)
        writer.write(conn, T0, int_array(1))
    conn = writer.add_connection('/other_action', INT_ARRAY)
    writer.write(conn, T0, int_array(1))
    writer.close()
    with open_bag(tmp_path / 'fleet') as bag:
        assert bag.resolve(['action']) == ['/robot_1/action', '/robot_2/action']
        assert bag.resolve(['robot_2/action', '/other_action']) == ['/robot_2/action',
                                                                    '/other_action']


def test_read_in_a_process_without_rclpy(tmp_path):
    write_bag(tmp_path / 'b', n=20)
    code = ('import sys, json\n'
            'sys.modules["rclpy"] = None\n'
            'from ccrl_ros.bag.reader import iter_messages\n'
            'print(json.dumps([int(m.data[1]) for _t, _s, m in '
            f'iter_messages({str(tmp_path / "b")!r}, ["action"])]))\n'
            'assert sys.modules["rclpy"] is None\n')
    out = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [2 * i for i in range(20)]


# -- unclosed and truncated bags ---------------------------------------------------------------

def test_killed_writer_is_read_up_to_the_last_flush(tmp_path):
    bag = tmp_path / 'killed'
    crash_bag(bag, n_flushed=60, n_unflushed=25)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(BagWarning, match='not closed') as caught:
        with open_bag(bag, topics=['action', 'episode_summary']) as opened:
            counts = opened.counts
            report = opened.salvage
    text = str(caught[0].message)
    assert 'recovered 66 messages' in text and 'ccrl bag-repair' in text and '\n' not in text
    assert counts['/ccrl/action'] == 60 and counts['/ccrl/episode_summary'] == 0
    assert report.last_time == T0 + 59 * 1000
    assert not (bag / 'metadata.yaml').exists()   # the reader never modifies the bag


@pytest.mark.parametrize('fraction', [0.3, 0.6, 0.97])
def test_truncated_mcap_reports_what_was_lost(tmp_path, fraction):
    bag = tmp_path / 'cut'
    write_bag(bag, n=3000, flush_at=range(100, 3000, 100))
    mcap = bag / 'cut.mcap'
    os.truncate(mcap, int(mcap.stat().st_size * fraction))
    with pytest.warns(BagWarning, match='damaged') as caught:
        actions = read_actions(bag)
    # Complete chunks (100 actions each) survive, in order, from the start; the cut one is lost.
    assert actions == list(range(len(actions)))
    assert len(actions) % 100 == 0
    assert fraction - 0.05 < len(actions) / 3000 <= fraction
    text = str(caught[0].message)
    assert f'of {3000 + 300} messages lost' in text


def test_unclosed_bag_can_be_refused(tmp_path):
    crash_bag(tmp_path / 'k', 10, 0)
    with pytest.raises(BagError, match='not closed'):
        open_bag(tmp_path / 'k', repair=False)


def test_recorder_killed_before_its_first_flush(tmp_path):
    bag = tmp_path / 'empty'
    bag.mkdir()
    (bag / 'empty.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='nothing to recover') as err:
        open_bag(bag)
    assert '\n' not in str(err.value)


# -- one-line errors -----------------------------------------------------------------------

@pytest.mark.parametrize('make, pattern', [
    (lambda p: p, 'no such bag folder'),
    (lambda p: (p.mkdir(), p)[1], 'not a rosbag2 folder'),
    (lambda p: (p.write_text('x'), p)[1], 'not a rosbag2 folder'),
    (lambda p: (p.mkdir(), (p / 'notes.txt').write_text('x'), p)[2], 'not a rosbag2 folder'),
    (lambda p: (p.mkdir(), (p / 'metadata.yaml').write_text('a: [b'), p)[2], 'not valid YAML'),
    (lambda p: (p.mkdir(), (p / 'metadata.yaml').write_text('a: 1'), p)[2],
     'not a rosbag2 metadata'),
])
def test_not_a_bag(tmp_path, make, pattern):
    path = make(tmp_path / 'x')
    with pytest.raises(BagError, match=pattern) as err:
        open_bag(path)
    assert '\n' not in str(err.value)


def test_bag_from_a_newer_rosbag2(tmp_path):
    write_bag(tmp_path / 'b', n=5)
    meta = tmp_path / 'b' / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('version: 9', 'version: 10'))
    with pytest.raises(BagError, match='newer rosbag2 .format version 10.*up to 9') as err:
        open_bag(tmp_path / 'b')
    assert '\n' not in str(err.value)


def test_missing_and_mistyped_topics(tmp_path):
    write_bag(tmp_path / 'b', n=5)
    with pytest.raises(BagError, match='missing topic.s. observation, /action .the bag has: '
                       '/ccrl/action, /ccrl/episode_summary, /ccrl/log.') as err:
        open_bag(tmp_path / 'b', topics=['action', 'observation', '/action'])
    assert '\n' not in str(err.value)
    with pytest.raises(BagError, match='/ccrl/log has type std_msgs/msg/String, expected '
                       'std_msgs/msg/Float64MultiArray'):
        open_bag(tmp_path / 'b', topics={'log': 'std_msgs/msg/Float64MultiArray'})
    with pytest.raises(BagError, match='missing topic'):
        next(iter_messages(tmp_path / 'b', ['observation']))


def test_bag_info(tmp_path):
    write_bag(tmp_path / 'b', n=5)
    info = bag_info(tmp_path / 'b')
    assert info['topics']['/ccrl/action'] == {'type': INT_ARRAY, 'count': 5}
    assert info['message_count'] == 6 and info['warnings'] == []
    assert info['start_time'] == T0


def test_closed_bag_with_a_damaged_summary_is_read_from_its_data(tmp_path):
    write_bag(tmp_path / 'b', n=50)
    mcap = tmp_path / 'b' / 'b.mcap'
    data = bytearray(mcap.read_bytes())
    footer = len(data) - 37
    data[footer + 9:footer + 17] = (len(data) + 100).to_bytes(8, 'little')  # summary_start
    mcap.write_bytes(bytes(data))
    with pytest.warns(BagWarning, match='unreadable .*recovered 55 messages'):
        assert read_actions(tmp_path / 'b') == list(range(50))


def test_a_single_topic_may_be_given_as_a_string(tmp_path):
    write_bag(tmp_path / 'b', n=3)
    assert [t for t, _s, _m in iter_messages(tmp_path / 'b', 'log')] == ['/ccrl/log']
    with open_bag(tmp_path / 'b', topics='action') as bag:
        assert len(list(bag.messages('action'))) == 3
