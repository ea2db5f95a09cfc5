"""A bag recorded by ``ccrl launch`` holds every message the nodes sent, even when the recorder
was starved for a while: what the node system sends is counted against the learner's
results.json (one reset and one move per step, an observation for each, one episode summary
and one mode per episode, four service events per advice request).

The reported loss (episode summaries 21-30 of 30 missing, everything else there, no error):
a starved recorder misses samples (its DDS shared-memory queue overflows), the writer resends
them only at its next heartbeat, DDS holds back everything that writer sent after the gap,
and a writer that exits first takes all of it along. With Fast DDS' default heartbeat (3 s)
the learner's low-rate writers were neither repaired nor acknowledged within its exit wait;
the nodes' profile sets 100 ms. test_recorder.py checks the mechanism with one publisher.
"""
from __future__ import annotations

import glob
import json
import os
import signal
import subprocess
import threading
import time
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import pytest
from typing import Any
import yaml

from conftest import PYTHON, REPO, node_pids, wait_until

FASTDDS_NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def writer_heartbeat(profile: str) -> float:
    """The heartbeat period (s) of the default data_writer profile of a Fast DDS XML file."""
    root = ET.parse(profile).getroot()
    for writer in root.iter(FASTDDS_NS + 'data_writer'):
        if writer.get('is_default_profile') == 'true':
            period = writer.find(f'{FASTDDS_NS}times/{FASTDDS_NS}heartbeatPeriod')
            assert period is not None, 'the default data_writer profile sets no heartbeat'
            return (int(period.findtext(FASTDDS_NS + 'sec', '0'))
                    + int(period.findtext(FASTDDS_NS + 'nanosec', '0')) / 1e9)
    return 3.0  # Fast DDS' own default


def test_the_nodes_get_a_short_writer_heartbeat(monkeypatch):
    from ccrl_ros.launcher.processes import ros_env
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    env = ros_env(1)
    profile = env['FASTRTPS_DEFAULT_PROFILES_FILE']
    # Well inside the 1 s the nodes wait for acknowledgements at exit (CcrlNode.drain).
    assert writer_heartbeat(profile) <= 0.2
    # A user's own profile is left alone.
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/their/profile.xml')
    assert ros_env(1)['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/their/profile.xml'


def recorder_pid(token: str, out: Path) -> int | None:
    pids = node_pids(token, 'recorder', arg_containing=str(out))
    return pids[0] if pids else None


def starve_recorder(token: str, out: Path, log_line: str, seconds: float,
                    done: threading.Event, report: dict) -> None:
    """SIGSTOP the session's recorder for ``seconds`` once the learner logged ``log_line``."""
    def logged() -> bool:
        logs = glob.glob(str(out / '*' / 'logs' / 'learner.log'))
        return bool(logs) and log_line in Path(logs[0]).read_text(errors='replace')
    if not wait_until(logged, 600, f'{log_line!r} in the learner log', give_up=done.is_set,
                      every=0.01, fail=False):
        return  # the session ended first: report stays empty and the test says so
    pid = recorder_pid(token, out)
    if pid is None:
        return
    os.kill(pid, signal.SIGSTOP)
    try:
        done.wait(seconds)  # not a condition: the starvation itself, what the test is about
    finally:
        os.kill(pid, signal.SIGCONT)
    report['frozen'] = seconds


def bag_messages(bag: Path) -> dict:
    """What the checks need from the bag, read with rosbags only."""
    from rosbags.highlevel import AnyReader
    counts: Counter = Counter()
    summaries: list[int] = []
    events: Counter = Counter()
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            name = conn.topic.rsplit('/', 1)[-1]
            counts[name] += 1
            if name == 'episode_summary':
                msg: Any = reader.deserialize(raw, conn.msgtype)
                summaries.append(int({kv.key: kv.value for kv in msg.values}['episode']))
            elif name == '_service_event':
                msg = reader.deserialize(raw, conn.msgtype)
                events[int(msg.info.event_type)] += 1
    return {'counts': counts, 'summaries': summaries, 'events': events}


@pytest.mark.ros
@pytest.mark.parametrize('seconds', [1.5, 5.0])
def test_a_launch_whose_recorder_starves_still_records_everything(seconds, tmp_path, ros_env):
    pytest.importorskip('rclpy')
    # Frozen from episode 20 of 30 for 1.5 s: the last episodes are published to a recorder
    # that takes nothing in, and the learner finishes while (or just after) it is frozen.
    # For 5 s, longer than the nodes' 3 s lease: the recorder's own 30 s lease keeps it
    # matched (dds.RECORDER_LEASE; with 3 s everything after the stall was lost).
    episodes, starve_at = 30, 20
    system = {'session': {'world': 'I', 'episodes': episodes, 'seed': 0,
                          'advisor': {'tau': 0.01, 'view': 'full'},
                          'method': {'method': 'ccrl', 'lam': 0.05, 'omega': 1.0}},
              'out_dir': str(tmp_path / 'runs'), 'ready_timeout': 60.0,
              'nodes': {'learner': {'log_every': starve_at}}}
    path = tmp_path / 'system.yaml'
    path.write_text(yaml.safe_dump(system))
    env = dict(ros_env)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)  # the profile ccrl launch gives the nodes
    out = tmp_path / 'runs'
    done, report = threading.Event(), {}
    starver = threading.Thread(target=starve_recorder, args=(
        env['CCRL_TEST_TOKEN'], out, f'episode {starve_at}/{episodes}', seconds, done, report))
    starver.start()
    try:
        proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(path),
                               '--domain-id', env['ROS_DOMAIN_ID']], env=env, cwd=REPO,
                              capture_output=True, text=True, timeout=180)
    finally:
        done.set()
        starver.join()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert report.get('frozen') == seconds, 'the recorder was never starved'
    session = sorted(out.glob('*'))[-1]
    results = json.loads((session / 'results.json').read_text())
    steps, n = results['total_steps'], len(results['steps'])
    requests = sum(e['requests'] for e in results['episodes'])
    got = bag_messages(session / 'bag')
    counts = got['counts']
    problems = []
    for topic, want in (('action', steps + n), ('observation', steps + n),
                        ('episode_summary', n), ('mode', n)):
        if counts[topic] != want:
            problems.append(f'{topic}: {counts[topic]} of {want}')
    if got['summaries'] != list(range(1, n + 1)):
        problems.append(f'summaries of episodes {got["summaries"]}')
    if requests and dict(got['events']) != {k: requests for k in range(4)}:
        problems.append(f'service events by type {dict(got["events"])}, {requests} requests')
    assert not problems, '; '.join(problems)


class GatedSimulator:
    """A simulator with observation_readers 2 and a test node that drives it."""

    def __init__(self, ros_env: dict, context, ns: str, readers_timeout: float) -> None:
        import rclpy
        from std_msgs.msg import Int32MultiArray

        from conftest import node_cmd, start
        from ccrl_ros.nodes.common import LOCKSTEP
        self.ns, self.qos = ns, LOCKSTEP
        self.proc = start(node_cmd('simulator', '-r', f'__ns:={ns}', '-p',
                                   'observation_readers:=2', '-p',
                                   f'readers_timeout:={readers_timeout}'), ros_env)
        self.node = rclpy.create_node('gate_test', context=context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.action = self.node.create_publisher(Int32MultiArray, f'{ns}/action', LOCKSTEP)
        self.Int32MultiArray = Int32MultiArray

    def reader(self, got: list, tag: str):
        from std_msgs.msg import Float64MultiArray
        return self.node.create_subscription(
            Float64MultiArray, f'{self.ns}/observation',
            lambda m: got.append((tag, time.monotonic())), self.qos)

    def send(self, episode: int, step: int, move: int) -> float:
        self.action.publish(self.Int32MultiArray(data=[episode, step, move]))
        return time.monotonic()

    def wait_matched(self, sub) -> None:
        """Until the simulator matched our action writer and ``sub`` its observation."""
        wait_until(lambda: self.action.get_subscription_count() == 1
                   and sub.get_publisher_count() == 1, 30,
                   'the simulator to match our action writer and the observation reader',
                   step=self.spin, seen=lambda: (self.action.get_subscription_count(),
                                                 sub.get_publisher_count()))

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def spin_until(self, cond, timeout: float) -> bool:
        """Spin until ``cond()``; False if not within ``timeout`` s (some checks want that)."""
        return bool(wait_until(cond, timeout, 'a condition', step=self.spin, every=0.02,
                               fail=False))

    def close(self) -> str:
        self.node.destroy_node()
        self.proc.send_signal(signal.SIGINT)
        _out, err = self.proc.communicate(timeout=15)
        return err


@pytest.mark.ros
def test_the_first_observation_waits_for_every_reader(ros_env, rclpy_context):
    """With observation_readers 2 (what ccrl launch sets when it records) the simulator holds
    its first observation until two readers are matched on its side, so a recorder whose
    own side matched first cannot miss it."""
    sim = GatedSimulator(ros_env, rclpy_context, '/gate', 4.0)
    got: list = []
    try:
        sim.wait_matched(sim.reader(got, 'first'))
        sim.send(1, 0, -1)
        assert not sim.spin_until(lambda: got, 1.0), 'sent with one reader of two'
        sim.reader(got, 'second')
        t0 = time.monotonic()
        assert sim.spin_until(lambda: len(got) == 2, 3.0), got
        assert max(t for _, t in got) - t0 < 2.5   # released by the match, not the timeout
        # Later observations are not held (each step answered at once).
        sim.send(1, 0, 0)
        assert sim.spin_until(lambda: len(got) == 4, 2.0), got
    finally:
        sim.close()


@pytest.mark.ros
def test_a_held_first_observation_is_sent_at_the_readers_timeout(ros_env, rclpy_context):
    sim = GatedSimulator(ros_env, rclpy_context, '/gate2', 1.5)
    got: list = []
    try:
        sim.wait_matched(sim.reader(got, 'only'))
        t0 = sim.send(1, 0, -1)
        assert sim.spin_until(lambda: got, 10.0)
        assert 1.2 < got[0][1] - t0 < 5.0, got
    finally:
        err = sim.close()
    assert 'observation has 1 of 2 readers after' in err, err
