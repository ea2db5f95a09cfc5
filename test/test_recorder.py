"""The recorder node in a real process: what it records, its status service, its signals.

The peer publishers, the advice service and its client live in this test process on a
private rclpy context (a publisher that needs the nodes' Fast DDS profile runs in a process of
its own: the profile is read once per process); the bag is then read in a subprocess that
cannot import rclpy. Each test's ROS domain is claimed by conftest's ros_domain (locked, so
never shared with another run on this machine), loopback discovery only.
"""
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterValue, SetParametersResult  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,  # noqa: E402
                       ReliabilityPolicy)
from rclpy.service_introspection import ServiceIntrospectionState  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int32MultiArray, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from ccrl_ros.bag import salvage  # noqa: E402
from ccrl_ros.bag.reader import BagWarning, open_bag  # noqa: E402
from conftest import wait_until  # noqa: E402

pytestmark = pytest.mark.ros  # every test here starts ROS processes

REPO = Path(__file__).resolve().parents[1]
NS = '/ccrl'
LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
INTROSPECTION = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
DEFAULT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)


def ros_env(domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')]).rstrip(os.pathsep)
    return env


class Peer:
    """A node on its own context and domain, in this process."""

    def __init__(self, domain, monkeypatch):
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('peer', namespace=NS, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.status = self.node.create_client(Trigger, 'recorder/status')

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout=10.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(request)
        wait_until(future.done, timeout, f'the reply of {client.srv_name}', step=self.spin_once)
        return future.result()

    def spin_once(self, seconds):
        self.executor.spin_once(timeout_sec=seconds)

    def recorder_topics(self):
        reply = self.call(self.status, Trigger.Request())
        assert reply.success
        return set(filter(None, reply.message.split('\n')))

    def wait_recorded(self, topics, timeout=30.0):
        """The recorder's topics once it has matched all of ``topics``."""
        def matched():
            have = self.recorder_topics()
            return have if set(topics) <= have else set()
        return wait_until(matched, timeout, f'the recorder to match {sorted(topics)}',
                          seen=self.recorder_topics, step=self.spin, every=0.1)

    def close(self):
        self.node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


@pytest.fixture
def procs():
    started = []
    yield started
    for proc in started:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def start_recorder(procs, domain, bag, *params, log=None):
    argv = [sys.executable, '-m', 'ccrl_ros.nodes.recorder', '--ros-args', '-r',
            f'__ns:={NS}', '-p', f'bag_path:={bag}']
    for param in params:
        argv += ['-p', param]
    proc = subprocess.Popen(argv, cwd=REPO, env=ros_env(domain), stdout=subprocess.DEVNULL,
                            stderr=open(log, 'w') if log else subprocess.DEVNULL, text=True)
    procs.append(proc)
    return proc


READ_SCRIPT = r"""
import json, sys
sys.modules['rclpy'] = None  # the analysis side must not need ROS
from ccrl_ros.bag.reader import open_bag
out = {}
with open_bag(sys.argv[1]) as bag:
    out['counts'] = bag.counts
    out['warnings'] = bag.warnings
    ints, floats, strings, markers, status, events = [], [], [], [], [], []
    for topic, stamp, msg in bag.messages():
        if topic.endswith('/action'):
            ints.append(int(msg.data[0]))
        elif topic.endswith('/observation'):
            floats.append(float(msg.data[0]))
        elif topic.endswith('/chatter'):
            strings.append(msg.data)
        elif topic.endswith('/world_markers'):
            markers.append(len(msg.markers))
        elif topic.endswith('/episode_summary'):
            status.append([msg.name, msg.values[0].value])
        elif topic.endswith('/_service_event'):
            req = [[p.name, int(p.value.integer_value)] for r in msg.request
                   for p in r.parameters]
            res = [r.reason for s in msg.response for r in s.results]
            events.append([int(msg.info.event_type), int(msg.info.sequence_number), req, res])
    out.update(ints=ints, floats=floats, strings=strings, markers=markers, status=status,
               events=events)
print(json.dumps(out))
"""


def read_in_subprocess(bag):
    out = subprocess.run([sys.executable, '-c', READ_SCRIPT, str(bag)], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


# The default (take: poll) takes every 10 ms; with take: callback, both executors: the
# EventsExecutor takes what an event announces itself (take_batch 0), the
# SingleThreadedExecutor's callbacks take up to 64 queued messages more (take_batch -1 means
# that choice); both run in the main loop's slices.
@pytest.mark.parametrize('mode', [('take:=poll',), ('take:=callback', 'executor:=events'),
                                  ('take:=callback', 'executor:=single_threaded')],
                         ids=['poll', 'callback-events', 'callback-single_threaded'])
def test_records_every_kind_of_topic_and_closes_on_sigterm(
        mode, tmp_path, procs, monkeypatch, ros_domain):
    peer = Peer(ros_domain, monkeypatch)
    node = peer.node
    try:
        # Latched, before the recorder exists: it must still be in the bag.
        markers = node.create_publisher(MarkerArray, 'world_markers', LATCHED)
        markers.publish(MarkerArray(markers=[Marker(ns='walls', id=i, type=Marker.CUBE)
                                             for i in range(50)]))
        bag = tmp_path / 'bag'
        rec = start_recorder(procs, ros_domain, bag, 'flush_period:=0.5', *mode,
                             log=tmp_path / 'rec.log')
        chatter = node.create_publisher(String, 'chatter', DEFAULT)
        action = node.create_publisher(Int32MultiArray, 'action', LOCKSTEP)
        observation = node.create_publisher(Float64MultiArray, 'observation', LOCKSTEP)
        summary = node.create_publisher(DiagnosticStatus, 'episode_summary', LOCKSTEP)

        def advise(request, response):
            response.results = [SetParametersResult(successful=True,
                                                    reason=str(request.parameters[0].value
                                                               .integer_value % 6))]
            return response
        server = node.create_service(SetParameters, 'request_advice', advise)
        server.configure_introspection(node.get_clock(), INTROSPECTION,
                                       ServiceIntrospectionState.CONTENTS)
        client = node.create_client(SetParameters, 'request_advice')
        client.configure_introspection(node.get_clock(), INTROSPECTION,
                                       ServiceIntrospectionState.CONTENTS)
        wanted = {f'{NS}/{t}' for t in ('world_markers', 'chatter', 'action', 'observation',
                                        'episode_summary', 'request_advice/_service_event')}
        peer.wait_recorded(wanted)

        n_burst = 5000
        start = time.monotonic()
        for i in range(n_burst):
            action.publish(Int32MultiArray(data=[i, 0]))
            observation.publish(Float64MultiArray(data=[float(i)] * 8))
        burst_time = time.monotonic() - start
        # chatter's publisher keeps the last 10 only: a sample the recorder has not taken
        # into its queue yet (still busy with the burst on a loaded machine) is overwritten
        # before it can be repaired, so the burst is acknowledged first (seen at load 7-16).
        for pub in (action, observation):
            assert pub.wait_for_all_acked(Duration(seconds=30))
        for i in range(20):
            chatter.publish(String(data=f'hello {i}'))
        for i in range(10):
            summary.publish(DiagnosticStatus(name='episode', level=DiagnosticStatus.OK,
                                             values=[KeyValue(key='steps', value=str(i))]))
        for i in range(25):
            request = SetParameters.Request(parameters=[
                Parameter(name='step', value=ParameterValue(type=2, integer_value=i))])
            reply = peer.call(client, request)
            assert reply.results[0].reason == str(i % 6)
        # A burst overruns the recorder's queue: the reliable protocol repairs that, at its
        # heartbeat pace. Publishers wait for the acknowledgements before stopping, as the
        # nodes do; then the recorder must have everything.
        for pub in (action, observation, chatter, summary):
            assert pub.wait_for_all_acked(Duration(seconds=30))
        peer.spin(0.3)  # let the recorder's callbacks take what DDS acknowledged (not a wait
        # on a condition the test can see: the recorder's status says topics, not counts)
        rec.send_signal(signal.SIGTERM)
        assert rec.wait(timeout=20) == 0, (tmp_path / 'rec.log').read_text()
    finally:
        peer.close()

    assert (bag / 'metadata.yaml').is_file() and salvage.is_complete(bag)
    got = read_in_subprocess(bag)
    assert got['warnings'] == []
    assert got['markers'] == [50]
    assert got['ints'] == list(range(n_burst)), 'Int32MultiArray burst lost or reordered'
    assert got['floats'] == [float(i) for i in range(n_burst)]
    assert got['strings'] == [f'hello {i}' for i in range(20)]
    assert got['status'] == [['episode', str(i)] for i in range(10)]
    # Four events per call: client sent (0), server received (1), sent (2), client got (3).
    events = got['events']
    assert len(events) == 100
    assert sorted(e[0] for e in events) == sorted([0, 1, 2, 3] * 25)
    for event_type, _seq, req, res in events:
        assert bool(req) == (event_type in (0, 1)) and bool(res) == (event_type in (2, 3))
    assert sorted(req[0][1] for t, _s, req, _r in events if t == 1) == list(range(25))
    print(f'\nburst of {2 * n_burst} messages published in {burst_time:.2f} s')


def test_status_lists_matched_topics_and_topics_param_selects(tmp_path, procs, monkeypatch,
                                                             ros_domain):
    peer = Peer(ros_domain, monkeypatch)
    try:
        start_recorder(procs, ros_domain, tmp_path / 'bag', 'topics:=[wanted, /elsewhere/x]')
        assert peer.call(peer.status, Trigger.Request(), timeout=20).success
        assert peer.recorder_topics() == set()
        wanted = peer.node.create_publisher(String, 'wanted', DEFAULT)
        other = peer.node.create_publisher(String, 'unwanted', DEFAULT)
        assert peer.wait_recorded({f'{NS}/wanted'}) == {f'{NS}/wanted'}
        peer.spin(1.5)  # several discovery rounds: 'unwanted' must stay out
        assert peer.recorder_topics() == {f'{NS}/wanted'}
        wanted.publish(String(data='a'))
        other.publish(String(data='b'))
        assert wanted.wait_for_all_acked(Duration(seconds=20))  # 'a' is in the recorder
        procs[0].send_signal(signal.SIGINT)
        assert procs[0].wait(timeout=20) == 0
    finally:
        peer.close()
    with open_bag(tmp_path / 'bag') as bag:
        assert bag.counts == {f'{NS}/wanted': 1}


def run_refused(procs, domain, *params):
    argv = [sys.executable, '-m', 'ccrl_ros.nodes.recorder', '--ros-args']
    for param in params:
        argv += ['-p', param]
    proc = subprocess.Popen(argv, cwd=REPO, env=ros_env(domain), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    procs.append(proc)
    _out, err = proc.communicate(timeout=30)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1, err
    return lines[0]


def test_refuses_a_non_empty_bag_path(tmp_path, procs, ros_domain):
    bag = tmp_path / 'old'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('precious')
    assert 'exists and is not empty' in run_refused(procs, ros_domain, f'bag_path:={bag}')
    assert (bag / 'metadata.yaml').read_text() == 'precious'


@pytest.mark.parametrize('params, message', [
    (('close_timeout:=-1.0',), 'close_timeout: got -1.0 (from -p close_timeout:=-1.0), '
                               'allowed a number in [0, 3600]'),
    (('flush_period:=0.0',), 'flush_period: got 0.0 (from -p flush_period:=0.0), allowed '
                             'a number in [0.01, 3600]'),
    (('executor:=threads',), "executor: got 'threads' (from -p executor:=threads), allowed "
                             'one of events, single_threaded'),
    (('flush_period:=fast',), 'flush_period'),
    (('take:=timer',), "take: got 'timer' (from -p take:=timer), allowed one of callback, "
                       'poll'),
    (('take_batch:=-2',), 'take_batch: got -2 (from -p take_batch:=-2), allowed an integer in '
                          '[-1, 100000]'),
])
def test_refuses_bad_parameters(tmp_path, procs, params, message, ros_domain):
    first = f'bag_path:={tmp_path / "bag"}' if params else 'topics:=[a]'
    line = run_refused(procs, ros_domain, first, *params)
    assert message in line
    assert not (tmp_path / 'bag').exists()


def ticker_run(tmp_path, procs, monkeypatch, domain, flush_period, seconds, episode_every):
    """Publish ticks at ~200 Hz (an episode summary every ``episode_every``), then kill -9
    the recorder; returns (bag, publish times of the ticks, kill time)."""
    peer = Peer(domain, monkeypatch)
    try:
        bag = tmp_path / 'bag'
        rec = start_recorder(procs, domain, bag, f'flush_period:={flush_period}')
        tick = peer.node.create_publisher(Int32MultiArray, 'action', LOCKSTEP)
        summary = peer.node.create_publisher(DiagnosticStatus, 'episode_summary', LOCKSTEP)
        peer.wait_recorded({f'{NS}/action', f'{NS}/episode_summary'})
        sent = []
        end = time.monotonic() + seconds
        i = 0
        while time.monotonic() < end:
            tick.publish(Int32MultiArray(data=[i]))
            sent.append(time.monotonic())
            i += 1
            if episode_every and i % episode_every == 0:
                summary.publish(DiagnosticStatus(name='episode', values=[
                    KeyValue(key='ticks', value=str(i))]))
            time.sleep(0.005)  # the publishing rate (~200 Hz) under test, not a wait
        killed = time.monotonic()
        os.kill(rec.pid, signal.SIGKILL)
        rec.wait(timeout=10)
    finally:
        peer.close()
    return bag, sent, killed


def test_kill9_loses_at_most_one_flush_period(tmp_path, procs, monkeypatch, ros_domain):
    period = 0.5
    bag, sent, killed = ticker_run(tmp_path, procs, monkeypatch, ros_domain, period, 3.0, 0)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(BagWarning, match='not closed'):
        with open_bag(bag) as opened:
            ticks = [int(m.data[0]) for _t, _s, m in opened.messages(['action'])]
    assert ticks == list(range(len(ticks)))
    # Everything published more than one flush period (plus delivery slack on this loaded
    # 2-core machine) before the kill is in the bag.
    must_have = sum(1 for t in sent if t < killed - period - 0.3)
    assert len(ticks) >= must_have, (len(ticks), must_have, len(sent))
    report = salvage.repair_bag(bag)
    assert report.counts[f'{NS}/action'] == len(ticks) and salvage.is_complete(bag)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with open_bag(bag) as opened:
            assert opened.counts[f'{NS}/action'] == len(ticks)


def test_kill9_keeps_every_finished_episode(tmp_path, procs, monkeypatch, ros_domain):
    # A flush period far longer than the run: only the per-episode flush can save the data.
    bag, sent, _killed = ticker_run(tmp_path, procs, monkeypatch, ros_domain, 600.0, 2.0, 50)
    with pytest.warns(BagWarning):
        with open_bag(bag) as opened:
            ticks = [int(m.data[0]) for _t, _s, m in opened.messages(['action'])]
            episodes = [int(m.values[0].value)
                        for _t, _s, m in opened.messages(['episode_summary'])]
    finished = len(sent) // 50
    # The last summary may still have been in flight at the kill; every one before it is in.
    assert episodes[:finished - 1] == [50 * (k + 1) for k in range(finished - 1)]
    assert len(ticks) >= 50 * len(episodes) and ticks == list(range(len(ticks)))


# A publisher like the learner (actions and observations at ~1 kHz, an episode summary every
# 100), in a process with the nodes' environment: it freezes the recorder (SIGSTOP, what a
# loaded CPU does to it for shorter spells: its shared-memory queue overflows and samples
# are lost to it), goes on after the thaw, then waits at most 1 s in all for the
# acknowledgements, as CcrlNode.drain does, and exits at once.
STARVING_PUBLISHER = r"""
import json, os, signal, sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Int32MultiArray
from std_srvs.srv import Trigger

recorder, freeze, after = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
rclpy.init()
node = Node('burst', namespace='/ccrl')
pubs = [node.create_publisher(Int32MultiArray, 'action', LOCKSTEP),
        node.create_publisher(Float64MultiArray, 'observation', LOCKSTEP),
        node.create_publisher(DiagnosticStatus, 'episode_summary', LOCKSTEP)]
status = node.create_client(Trigger, 'recorder/status')
want = {'/ccrl/action', '/ccrl/observation', '/ccrl/episode_summary'}
end = time.monotonic() + 60
while time.monotonic() < end:
    if status.wait_for_service(timeout_sec=1.0):
        future = status.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=2.0)
        if future.done() and want <= set(future.result().message.split('\n')):
            break
    time.sleep(0.1)  # a poll between status calls (this script cannot import conftest)
else:
    sys.exit('the recorder never matched ' + str(want))
i = episodes = 0
t0 = time.monotonic()
phase = 0
while True:
    now = time.monotonic() - t0
    if phase == 0 and now > 0.5:
        os.kill(recorder, signal.SIGSTOP)
        phase = 1
    elif phase == 1 and now > 0.5 + freeze:
        os.kill(recorder, signal.SIGCONT)
        phase = 2
    elif phase == 2 and now > 0.5 + freeze + after:
        break
    pubs[0].publish(Int32MultiArray(data=[i]))
    pubs[1].publish(Float64MultiArray(data=[float(i)] * 9))
    i += 1
    if i % 100 == 0:
        episodes += 1
        pubs[2].publish(DiagnosticStatus(name='episode', values=[
            KeyValue(key='steps', value=str(episodes))]))
    time.sleep(0.001)  # the rate (~1 kHz) under test, not a wait
t_end = time.monotonic()
acked = []
for pub in pubs:
    left = max(0.0, 1.0 - (time.monotonic() - t_end))
    acked.append(pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))))
print(json.dumps({'sent': i, 'episodes': episodes, 'acked': acked,
                  'ack_s': round(time.monotonic() - t_end, 3)}), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.parametrize('freeze, take', [(1.5, 'callback'), (1.5, 'poll'), (4.0, 'poll')])
def test_a_starved_recorder_gets_everything_a_publisher_waits_for(
        freeze, take, tmp_path, procs, ros_domain):
    # The reported bug: summaries 21-30 of 30 missing from a bag recorded on a loaded
    # machine, everything else there, no error. Samples the starved recorder missed were
    # resent only at the writer's next heartbeat (Fast DDS: 3 s), after the publisher had
    # given up waiting and exited, and with it went every later sample of that writer.
    # With the nodes' profile (100 ms) the acknowledgements come within the 1 s wait.
    # Frozen for longer than the nodes' 3 s lease (4 s), a recorder with a 3 s lease was
    # dropped by every writer and lost the rest (346 of 3556 actions kept); its own lease of
    # 30 s makes the writers keep what it has not acknowledged until it thaws.
    from ccrl_ros.dds import RECORDER_LEASE, dds_profile_path
    from ccrl_ros.launcher.processes import ros_env as node_env
    domain = ros_domain
    env = node_env(domain)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = dds_profile_path()  # ours, not a user's
    rec_env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=dds_profile_path(RECORDER_LEASE))
    bag = tmp_path / 'bag'
    rec = subprocess.Popen([sys.executable, '-m', 'ccrl_ros.nodes.recorder', '--ros-args',
                            '-r', f'__ns:={NS}', '-p', f'bag_path:={bag}', '-p',
                            f'take:={take}'], cwd=REPO,
                           env=rec_env, stdout=subprocess.DEVNULL,
                           stderr=open(tmp_path / 'rec.log', 'w'))
    procs.append(rec)
    # Frozen, then 0.1 s more of publishing: the burst ends just after the thaw.
    pub = subprocess.Popen([sys.executable, '-c', STARVING_PUBLISHER, str(rec.pid),
                            str(freeze), '0.1'],
                           cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    procs.append(pub)
    try:
        out, err = pub.communicate(timeout=120)
    finally:
        if rec.poll() is None:
            rec.send_signal(signal.SIGCONT)  # never leave it frozen
    assert pub.returncode == 0, err
    sent = json.loads(out.strip().splitlines()[-1])
    # The publisher is gone: whatever it had not delivered is lost now, drained or not.
    rec.send_signal(signal.SIGINT)
    assert rec.wait(timeout=30) == 0, (tmp_path / 'rec.log').read_text()
    got = read_in_subprocess(bag)
    n, episodes = sent['sent'], sent['episodes']
    problems = []
    if got['status'] != [['episode', str(k)] for k in range(1, episodes + 1)]:
        problems.append(f'{len(got["status"])} of {episodes} episode summaries')
    if got['ints'] != list(range(n)):
        problems.append(f'{len(got["ints"])} of {n} actions')
    if got['floats'] != [float(k) for k in range(n)]:
        problems.append(f'{len(got["floats"])} of {n} observations')
    if sent['acked'] != [True, True, True]:
        problems.append(f'not acknowledged within 1 s (action, observation, summary): '
                        f'{sent["acked"]}')
    assert not problems, f'recorded {"; ".join(problems)}'
