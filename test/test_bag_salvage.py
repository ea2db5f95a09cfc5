"""The crash-tolerant writer and the repair of bags after kill -9 (no ROS needed)."""
import os
import signal
import subprocess
import sys
import time
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ccrl_ros.bag import salvage
from ccrl_ros.cli import bag_repair
from ccrl_ros.bag.reader import BagWarning, open_bag
from ccrl_ros.bag.writer import BagWriter
from ccrl_ros.errors import BagError

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000
EVENT = 'rcl_interfaces/srv/SetParameters_Event'
FLOATS = 'std_msgs/msg/Float64MultiArray'


def floats(store, i):
    layout = store.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
    msg = store.types[FLOATS](layout=layout, data=np.full(8, float(i)))
    return bytes(store.serialize_cdr(msg, FLOATS))


def anyreader_counts(bag):
    with AnyReader([Path(bag)]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


# -- the writer ------------------------------------------------------------------------------

def test_writer_refuses_a_non_empty_folder_and_accepts_an_empty_one(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'keep.txt').write_text('precious')
    with pytest.raises(BagError, match='exists and is not empty') as err:
        BagWriter(tmp_path / 'full')
    assert '\n' not in str(err.value)
    assert (tmp_path / 'full' / 'keep.txt').read_text() == 'precious'
    (tmp_path / 'empty').mkdir()
    with BagWriter(tmp_path / 'empty'):
        pass
    assert anyreader_counts(tmp_path / 'empty') == {}


def test_flush_puts_complete_records_on_disk_while_open(tmp_path):
    from ccrl_ros.bag.types import jazzy_store
    store = jazzy_store()
    writer = BagWriter(tmp_path / 'live', flush_period=None).open()
    conn = writer.add_connection('/obs', FLOATS)
    for i in range(50):
        writer.write(conn, T0 + i, floats(store, i))
    writer.flush()
    writer.write(conn, T0 + 50, floats(store, 50))  # in memory only
    # A reader sees exactly the flushed messages of a bag that is still being written.
    with pytest.warns(BagWarning, match='recovered 50 messages'):
        with open_bag(tmp_path / 'live') as bag:
            assert bag.counts == {'/obs': 50}
    assert writer.flushed_messages == 50 and writer.message_count == 51
    writer.close()
    assert anyreader_counts(tmp_path / 'live') == {'/obs': 51}


def test_flush_period_is_applied_on_write(tmp_path):
    from ccrl_ros.bag.types import jazzy_store
    store = jazzy_store()
    with BagWriter(tmp_path / 'b', flush_period=0.05) as writer:
        conn = writer.add_connection('/obs', FLOATS)
        before = writer.flush_count
        writer.write(conn, T0, floats(store, 0))
        time.sleep(0.06)  # the flush period passing is what is under test, not a wait
        writer.write(conn, T0 + 1, floats(store, 1))
        assert writer.flush_count == before + 1 and writer.flushed_messages == 2


# -- repair ------------------------------------------------------------------------------------

WRITER_SCRIPT = """
import os, signal, sys, time
import numpy as np
from ccrl_ros.bag.types import jazzy_store
from ccrl_ros.bag.writer import BagWriter
store = jazzy_store()
w = BagWriter(sys.argv[1], flush_period=None).open()
obs = w.add_connection('/ccrl/observation', 'std_msgs/msg/Float64MultiArray')
ev = w.add_connection('/ccrl/request_advice/_service_event',
                      'rcl_interfaces/srv/SetParameters_Event')
layout = store.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
cls = store.types['std_msgs/msg/Float64MultiArray']
for i in range(int(sys.argv[2])):
    w.write(obs, 1_700_000_000_000_000_000 + i,
            bytes(store.serialize_cdr(cls(layout=layout, data=np.full(8, float(i))),
                                      'std_msgs/msg/Float64MultiArray')))
    if i % 100 == 99:
        w.flush()
print('ready', flush=True)
time.sleep(60)  # hold the bag open until the test's SIGKILL (the fault), not a wait
"""


def killed_bag(tmp_path, n):
    """A bag whose writer got SIGKILL after writing n messages (flushed every 100)."""
    bag = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-c', WRITER_SCRIPT, str(bag), str(n)], cwd=REPO,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    return bag


def test_repair_after_kill9_in_place(tmp_path):
    bag = killed_bag(tmp_path, 1050)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(Exception):
        anyreader_counts(bag)
    report = salvage.repair_bag(bag)
    assert not report.complete and report.messages == 1000
    assert report.last_time == T0 + 999
    assert report.damaged_copy == bag / 'killed.mcap.damaged'
    # Now an ordinary complete bag: plain AnyReader, hashes checked, event topic present.
    assert salvage.is_complete(bag)
    assert anyreader_counts(bag) == {'/ccrl/observation': 1000,
                                     '/ccrl/request_advice/_service_event': 0}
    with open_bag(bag, topics={'request_advice/_service_event': EVENT}) as opened:
        assert opened.warnings == []
        values = [m.data[0] for _t, _s, m in opened.messages(['observation'])]
    assert values == [float(i) for i in range(1000)]
    again = salvage.repair_bag(bag)
    assert again.complete and again.messages == 1000


def test_repair_drops_a_torn_tail(tmp_path):
    bag = killed_bag(tmp_path, 300)
    mcap = bag / 'killed.mcap'
    with mcap.open('ab') as fobj:
        fobj.write(b'\x06\xff\xff\xff')  # a record header cut in the middle
    report = salvage.repair_bag(bag, keep_damaged=False)
    assert report.messages == 300 and report.bytes_lost == 4
    assert not (bag / 'killed.mcap.damaged').exists()
    assert anyreader_counts(bag)['/ccrl/observation'] == 300


def test_repair_of_a_garbled_chunk_keeps_the_chunks_before_it(tmp_path):
    bag = killed_bag(tmp_path, 300)
    mcap = bag / 'killed.mcap'
    data = bytearray(mcap.read_bytes())
    # Walk the top-level records to find the third chunk, then garble its compression field.
    pos, chunks = 8, []
    while pos + 9 <= len(data):
        size = int.from_bytes(data[pos + 1:pos + 9], 'little')
        if data[pos] == 0x06:
            chunks.append(pos)
        pos += 9 + size
    assert len(chunks) >= 3
    data[chunks[2] + 9 + 28:chunks[2] + 9 + 32] = b'\xff\xff\xff\x7f'
    mcap.write_bytes(bytes(data))
    report = salvage.repair_bag(bag)
    assert report.messages == 200 and report.problems
    assert anyreader_counts(bag)['/ccrl/observation'] == 200


def test_repair_refuses_what_is_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='not a bag folder'):
        salvage.repair_bag(tmp_path / 'nothing')
    (tmp_path / 'dir').mkdir()
    with pytest.raises(BagError, match='not a rosbag2 folder'):
        salvage.repair_bag(tmp_path / 'dir')
    (tmp_path / 'dir' / 'dir.mcap').write_bytes(b'hello world, no mcap')
    with pytest.raises(BagError, match='not an MCAP file'):
        salvage.repair_bag(tmp_path / 'dir')


def test_bag_repair_command(tmp_path, capsys):
    bag = killed_bag(tmp_path, 250)
    assert bag_repair.run_cli(Namespace(bags=[bag], discard_damaged=False)) == 0
    assert 'repaired: recovered 200 messages' in capsys.readouterr().out
    assert bag_repair.run_cli(Namespace(bags=[bag], discard_damaged=False)) == 0
    assert 'complete, nothing to repair (200 messages)' in capsys.readouterr().out
