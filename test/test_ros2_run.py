"""The nodes run the ROS 2 way, exactly as ``ros2 run`` runs them: the ``lib/ccrl_ros/<node>``
executables of a non-editable install (test/installed.py), each its own process, with the
installed ``share/ccrl_ros/config/ccrl_nodes.yaml`` and nothing else on the command line.

* Whatever order they start in, recorder last included, the session gives a complete bag
  (``ccrl audit`` conforms on all 40 episodes) and every node exits 0 when the learner is
  done: the recorder records to ``rosbag2_YYYY_MM_DD-HH_MM_SS`` in its working directory.
* The learner alone says at once, and again every few seconds, which nodes are missing and
  the command line of each; it gives up after ``peer_timeout`` naming ``-p record:=false``,
  with which a session runs without a recorder.
* ``exit_after_session:=false`` keeps the servers for a second learner's session, which a
  second recorder records completely (the supervisor judges it from a fresh core; its earlier
  decisions are not taken for the new session's).
* Bags cut from a freshly recorded one at the head, the tail and in the middle: ``ccrl
  analyze`` and ``ccrl audit`` work on every complete episode, say what is missing, and the
  audit exits 3 ("conforms where checkable"); a departure still exits 1.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from conftest import _claim_domain, kill_token, processes_with_token, wait_for_text, \
    wait_until
from installed import installed

pytestmark = pytest.mark.ros  # every test here starts ROS processes

pytest.importorskip('rclpy')

BAG_NAME = re.compile(r'^rosbag2_\d{4}_\d{2}_\d{2}-\d{2}_\d{2}_\d{2}$')
READY = {'simulator': 'simulator ready', 'supervisor': 'supervisor ready',
         'advisor': 'ready on', 'learner': 'learner ready', 'recorder': 'recording into'}
SESSION_NODES = ('learner', 'simulator', 'supervisor', 'advisor', 'recorder')


@pytest.fixture(scope='module')
def prefix(tmp_path_factory):
    return installed(tmp_path_factory)


@pytest.fixture(scope='module')
def module_env():
    """ros_env for a module-scoped fixture: a domain of its own, every process stopped."""
    domain, fd = _claim_domain()
    token = uuid.uuid4().hex
    from ccrl_ros.dds import dds_profile_path
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain), CCRL_TEST_TOKEN=token, PYTHONUNBUFFERED='1')
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', dds_profile_path())
    try:
        yield env
    finally:
        kill_token(token)
        os.close(fd)


class Node:
    """One node process, its merged output in a log file."""

    def __init__(self, prefix, env: dict, cwd: Path, name: str, *args: str,
                 log: str = '') -> None:
        self.name = name
        self.log = cwd / f'{log or name}.log'
        self.proc = subprocess.Popen(prefix.ros2_run(name, *args), env=prefix.env(env),
                                     cwd=cwd, stdin=subprocess.DEVNULL,
                                     stdout=open(self.log, 'w'), stderr=subprocess.STDOUT)

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def wait_for(self, needle: str, timeout: float = 60.0) -> str:
        return wait_for_text(self.log, needle, timeout, proc=self.proc)

    def wait(self, timeout: float) -> int:
        wait_until(lambda: self.proc.poll() is not None, timeout, f'{self.name} to exit',
                   seen=self.text, every=0.1)
        return self.proc.returncode


def run_session(prefix, env: dict, cwd: Path, order: tuple[str, ...], *args: str,
                timeout: float = 600.0) -> dict[str, Node]:
    """Start the nodes in ``order``, each once the one before it is up (the recorder, when
    last, once the learner waits for nothing else), then wait until all have exited (a
    40-episode session took 179 s at load 30 in a fresh-clone run, past the 180 s this
    waited before; the wait ends as soon as they have)."""
    cwd.mkdir(parents=True, exist_ok=True)
    nodes: dict[str, Node] = {}
    for name in order:
        if name == 'recorder' and 'learner' in nodes and len(nodes) == len(order) - 1:
            nodes['learner'].wait_for('waiting for recorder (', 90)
        nodes[name] = Node(prefix, env, cwd, name, *args)
        nodes[name].wait_for(READY[name], 90)
    deadline = time.monotonic() + timeout
    for node in nodes.values():
        node.wait(max(1.0, deadline - time.monotonic()))
    return nodes


def ccrl(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def assert_all_exit_0(nodes: dict[str, Node]) -> None:
    for name, node in nodes.items():
        text = node.text()
        assert node.proc.returncode == 0, f'{name} exited {node.proc.returncode}:\n{text}'
        assert 'Traceback' not in text, text


def the_bag(cwd: Path) -> Path:
    bags = [p for p in cwd.iterdir() if p.is_dir() and p.name.startswith('rosbag2_')]
    assert len(bags) == 1 and BAG_NAME.match(bags[0].name), bags
    return bags[0]


def assert_complete_bag(bag: Path, episodes: int = 40) -> None:
    out = ccrl('audit', str(bag))
    assert out.returncode == 0, out.stdout + out.stderr
    assert f'conforms to the algorithm ({episodes} episodes checked)' in out.stdout, out.stdout
    assert 'warning' not in out.stderr, out.stderr


@pytest.fixture(scope='module')
def recorded(prefix, module_env, tmp_path_factory):
    """One session started the README way with the recorder last: (its nodes, its bag)."""
    cwd = tmp_path_factory.mktemp('recorder_last')
    nodes = run_session(prefix, module_env, cwd, SESSION_NODES)
    return nodes, the_bag(cwd)


def test_the_install_is_the_non_editable_copy(prefix, ros_env):
    out = subprocess.run([sys.executable, '-c', 'import ccrl_ros, ccrl_ros.resources as r; '
                          'print(ccrl_ros.__file__); print(r.config_dir())'],
                         env=prefix.env(ros_env), cwd='/', capture_output=True, text=True)
    lines = out.stdout.split()
    assert lines[0].startswith(str(prefix.site)), out
    assert lines[1] == str(prefix.params.parent), out
    for node in ('simulator', 'learner', 'advisor', 'teleop_advisor', 'station', 'supervisor',
                 'recorder'):
        assert os.access(prefix.exe(node), os.X_OK), node


def test_recorder_last_gives_a_complete_bag_and_every_node_exits_0(recorded):
    nodes, bag = recorded
    assert_all_exit_0(nodes)
    assert_complete_bag(bag)
    learner = nodes['learner'].text()
    # Said at once what was missing (the recorder) and how to start it, then waited.
    assert 'ros2 run ccrl_ros recorder --ros-args --params-file' in learner, learner
    assert 'session done: 40 episodes' in learner
    for name in ('simulator', 'supervisor', 'advisor'):
        assert 'is over (learner: done after 40 of 40 episodes): exiting' in nodes[name].text()
    recorder = nodes['recorder'].text()
    assert f'closed {bag.name}:' in recorder, recorder
    assert 'closing the bag although' not in recorder, recorder  # every writer drained first


@pytest.mark.parametrize('order', [
    ('recorder', 'advisor', 'supervisor', 'simulator', 'learner'),
    ('simulator', 'learner', 'recorder', 'advisor', 'supervisor'),
], ids=['learner_last', 'mixed'])
def test_any_order_gives_a_complete_bag(order, prefix, ros_env, tmp_path):
    nodes = run_session(prefix, ros_env, tmp_path, order)
    assert_all_exit_0(nodes)
    assert_complete_bag(the_bag(tmp_path))


def test_the_learner_alone_says_what_is_missing_then_gives_up(prefix, ros_env, tmp_path):
    started = time.monotonic()
    learner = Node(prefix, ros_env, tmp_path, 'learner', '-p', 'peer_timeout:=7.0')
    text = learner.wait_for('waiting for simulator, supervisor, advisor, recorder (', 30)
    first = time.monotonic() - started
    for node in ('simulator', 'supervisor', 'advisor', 'recorder'):
        assert f'ros2 run ccrl_ros {node} --ros-args --params-file {prefix.params}' in text
    assert 'ros2 launch ccrl_ros ccrl.launch.py' in text
    assert 'no bag: restart this learner with -p record:=false' in text
    assert learner.wait(60) == 1
    text = learner.text()
    assert text.count('waiting for simulator, supervisor, advisor, recorder (') >= 2, text
    assert 'gave up after 7 s waiting for' in text and 'recorder' in text
    assert text.rstrip().endswith('to run without a bag: -p record:=false'), text
    assert first < 7.0   # the first report well before the end (1 s after start, unloaded)


def test_a_learner_with_other_settings_ends_the_session_before_episode_1(prefix, ros_env,
                                                                          tmp_path):
    """The others with the shipped file, the learner with ``-p episodes:=10 -p
    advisor.tau:=0.5 -p method.method:=ia`` (issue 21: they ran as one session, every node
    exit 0, the supervisor logging an ERROR per episode): exit 1 before episode 1, one line."""
    others = {name: Node(prefix, ros_env, tmp_path, name)
              for name in ('simulator', 'supervisor', 'advisor', 'recorder')}
    for name, node in others.items():
        node.wait_for(READY[name], 90)
    learner = Node(prefix, ros_env, tmp_path, 'learner', '-p', 'episodes:=10', '-p',
                   'advisor.tau:=0.5', '-p', 'method.method:=ia')
    assert learner.wait(120) == 1, learner.text()
    (line,) = [x for x in learner.text().splitlines() if 'other settings' in x]
    assert 'episodes: learner 10, /advisor 40, /supervisor 40; advisor.tau: learner 0.5, ' \
        '/advisor 0.01, /supervisor 0.01; method.method: learner ia, /supervisor ccrl' in line
    assert 'session started' not in learner.text()
    for name, node in others.items():
        assert node.wait(60) == 0, (name, node.text())
    assert (the_bag(tmp_path) / 'metadata.yaml').is_file()  # the recorder closed its bag


def test_record_false_runs_a_session_without_a_recorder(prefix, ros_env, tmp_path):
    nodes = run_session(prefix, ros_env, tmp_path, ('simulator', 'supervisor', 'advisor',
                                                    'learner'), '-p', 'record:=false')
    assert_all_exit_0(nodes)
    assert not [p for p in tmp_path.iterdir() if p.is_dir()]
    assert 'ros2 run ccrl_ros recorder' not in nodes['learner'].text()


def test_servers_stay_for_the_next_session(prefix, ros_env, tmp_path):
    """exit_after_session:=false: the servers serve a second learner; each session's recorder
    gives a complete bag, and the two (same seed) sessions are the same."""
    stay = ('-p', 'exit_after_session:=false', '-p', 'episodes:=12')
    servers = {name: Node(prefix, ros_env, tmp_path, name, *stay)
               for name in ('simulator', 'supervisor', 'advisor')}
    for name, node in servers.items():
        node.wait_for(READY[name])
    results = []
    for i in (1, 2):
        cwd = tmp_path / f'session{i}'
        cwd.mkdir()
        result = cwd / 'results.json'
        rec = Node(prefix, ros_env, cwd, 'recorder', *stay[2:])
        rec.wait_for(READY['recorder'])
        learner = Node(prefix, ros_env, cwd, 'learner', *stay[2:], '-p',
                       f'results_path:={result}')
        assert learner.wait(120) == 0, learner.text()
        assert rec.wait(60) == 0, rec.text()
        assert_complete_bag(the_bag(cwd), 12)
        results.append(json.loads(result.read_text()))
        for name, node in servers.items():
            assert node.proc.poll() is None, (name, node.text())
    assert results[0]['episodes'] == results[1]['episodes']
    assert 'judging it from episode 1' in servers['supervisor'].text()
    for node in servers.values():
        assert 'serving the next session (exit_after_session false)' in node.text()
        node.proc.send_signal(2)
    for node in servers.values():
        assert node.wait(20) == 0, node.text()


def test_every_node_ends_with_its_session_not_an_old_one(prefix, ros_env, rclpy_context,
                                                         tmp_path):
    """A session's end reaches every kind of node on the wire: an end stamped before they
    started (an old session's, still latched) leaves them running; the end of the session
    they saw begin ends them, exit 0, the recorder with a closed bag."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor

    from ccrl_ros import protocol
    from ccrl_ros.nodes import common
    node = rclpy.create_node('learner_stand_in', namespace='/end', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    pub = node.create_publisher(DiagnosticStatus, protocol.SESSION_STATUS, common.LATCHED)

    def say(session: str, state: str) -> None:
        status = protocol.SessionStatus(session, state, time.time_ns(), 40, 40)
        pub.publish(DiagnosticStatus(name='ccrl learner: session',
                                     values=common.key_values(status.values())))

    def spin_until_every_node_says(needle: str) -> None:
        wait_until(lambda: all(needle in p.text() for p in nodes.values()), 60,
                   f'every node to log {needle!r}', step=lambda s: executor.spin_once(
                       timeout_sec=s), give_up=lambda: any(
                       p.proc.poll() is not None for p in nodes.values()),
                   seen=lambda: {n: p.text()[-300:] for n, p in nodes.items()})
    try:
        say('old0session', 'done')     # over before the nodes start (latched: they get it)
        names = ('simulator', 'supervisor', 'advisor', 'teleop_advisor', 'recorder')
        nodes = {n: Node(prefix, ros_env, tmp_path, n, '-r', '__ns:=/end') for n in names}
        for n, proc in nodes.items():
            proc.wait_for(READY.get(n, 'ready'))
        # One writer's samples arrive in order: a node serving new1session has taken the
        # latched old0session first, and must not have ended on it.
        say('new1session', 'waiting')
        spin_until_every_node_says('serving session new1session')
        for n, proc in nodes.items():
            assert proc.proc.poll() is None, (n, proc.text())
            assert 'is over' not in proc.text(), (n, proc.text())
        say('new1session', 'done')
        spin_until_every_node_says('session new1session is over')
        node.destroy_publisher(pub)     # the learner exits after its end is acknowledged
        for n, proc in nodes.items():
            assert proc.wait(30) == 0, (n, proc.text())
            assert 'session new1session is over' in proc.text(), (n, proc.text())
        assert 'closed rosbag2_' in nodes['recorder'].text()
        the_bag(tmp_path)
    finally:
        node.destroy_node()
        executor.shutdown()


# -- bags cut from the recorded one ----------------------------------------------------------

def cut(src: Path, dst: Path, keep) -> None:
    """Rewrite the bag ``src`` as ``dst`` with the messages ``keep(topic, index in topic,
    stamp, message)`` says yes to."""
    from ccrl_ros.bag.reader import open_bag
    from ccrl_ros.bag.writer import BagConnection, BagWriter
    with open_bag(src) as bag:
        types = bag.topics
        writer = BagWriter(dst, flush_period=None).open()
        conns: dict[str, BagConnection] = {}
        index: dict[str, int] = {}
        for (topic, stamp, raw), (_t, _s, msg) in zip(bag.raw_messages(), bag.messages()):
            i = index.get(topic, 0)
            index[topic] = i + 1
            if keep(topic, i, stamp, msg):
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, types[topic])
                writer.write(conns[topic], stamp, raw)
        writer.close()


def action_stamp(bag: Path, fraction: float) -> int:
    """The stamp of the action at ``fraction`` of the session's actions. By actions, not by
    the bag's time span: the span includes the wait for the session's start, and the first
    episodes are the longest, so 60 % of the span once fell in episode 4 of 40."""
    from ccrl_ros.bag.reader import iter_messages
    stamps = [stamp for _topic, stamp, _msg in iter_messages(bag, ['/action'])]
    return stamps[int(fraction * (len(stamps) - 1))]


def episodes_text(first: int, last: int) -> str:
    """A range of episodes as the audit writes it ('3', '3-7')."""
    return f'{first}' if first == last else f'{first}-{last}'


def audit_lines(bag: Path) -> tuple[int, list[str], str]:
    out = ccrl('audit', str(bag))
    return out.returncode, out.stdout.splitlines(), out.stderr


def analyzed(bag: Path, out: Path) -> dict:
    # --match-sessions 0: these bags are about cut recordings, not the advisor match
    proc = ccrl('analyze', str(bag), '--out', str(out), '--match-sessions', '0')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads((out / 'measures.json').read_text())


def test_a_bag_without_its_head(recorded, tmp_path):
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    _nodes, bag = recorded
    first = load_run(bag).episodes[0]
    n1 = len(first.actions)
    drop = n1 - 3 if n1 > 4 else 1
    head = tmp_path / 'head'
    cut(bag, head, lambda topic, i, stamp, msg: not (topic == '/action' and i < drop))
    code, lines, err = audit_lines(head)
    missing = f'episode 1 incomplete (first {drop} of {n1} actions not recorded)'
    assert code == 3, lines
    assert lines[0] == f'{head}: conforms on episodes 2-40; {missing}', lines
    assert any(f'episode 1: {drop - 1} unrecorded actions rebuilt' in ln for ln in lines), lines
    assert f'analysed episodes 2-40 of 40; episode 1 is incomplete (first {drop}' in err
    full, part = analyzed(bag, tmp_path / 'full'), analyzed(head, tmp_path / 'out')
    m = part['measures']
    assert (m['episodes'], m['complete'], m['analysed'], m['missing']) == (
        39, False, '2-40', missing)
    # Every transition is known again (rebuilt): the learner's own final greedy path.
    assert m['greedy_exact'] and part['greedy_path'] == full['greedy_path']
    assert m['audit'].startswith('conforms on episodes 2-40')


def test_a_bag_without_its_tail(recorded, tmp_path):
    _nodes, bag = recorded
    end = action_stamp(bag, 0.6)
    tail = tmp_path / 'tail'
    cut(bag, tail, lambda topic, i, stamp, msg: stamp < end)
    code, lines, err = audit_lines(tail)
    assert code == 3, lines
    match = re.match(rf'{re.escape(str(tail))}: conforms on episodes 1-(\d+); (.*)$', lines[0])
    assert match, lines
    k = int(match.group(1))
    assert 5 < k < 40
    assert match.group(2).endswith('-40 not recorded') or match.group(2).endswith(
        '40 not recorded'), lines[0]
    m = analyzed(tail, tmp_path / 'out')['measures']
    assert (m['episodes'], m['analysed'], m['complete']) == (k, f'1-{k}', False)


def test_a_bag_without_a_middle_part(recorded, tmp_path):
    _nodes, bag = recorded
    lo, hi = action_stamp(bag, 0.5), action_stamp(bag, 0.56)
    middle = tmp_path / 'middle'
    cut(bag, middle, lambda topic, i, stamp, msg: not lo < stamp < hi)
    code, lines, err = audit_lines(middle)
    assert code == 3, lines
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    run = load_run(middle)
    gap = sorted(list(run.incomplete) + run.absent)
    assert gap == list(range(gap[0], gap[-1] + 1)) and 1 < gap[0] <= gap[-1] < 40, gap
    assert run.numbers == list(range(1, gap[0])) + list(range(gap[-1] + 1, 41))
    kept = f'{episodes_text(1, gap[0] - 1)}, {episodes_text(gap[-1] + 1, 40)}'
    assert lines[0].startswith(f'{middle}: conforms on episodes {kept} (episodes '
                               f'{episodes_text(gap[-1] + 1, 40)} in part: '), lines
    assert "the learner's moves not checked, its Q table unknown after episode" in lines[0]
    assert lines[0].endswith(f'); {run.missing_text()}'), lines
    for n in run.incomplete:
        assert f'episode {n} incomplete (' in lines[0]
    m = analyzed(middle, tmp_path / 'out')['measures']
    assert m['analysed'] == kept and not m['greedy_exact']
    assert m['missing'] == run.missing_text()


def test_a_departure_in_a_cut_bag_still_exits_1(recorded, tmp_path):
    from test_analysis_bags import copy_bag
    _nodes, bag = recorded
    head = tmp_path / 'head'
    cut(bag, head, lambda topic, i, stamp, msg: not (topic == '/action' and i < 5))

    def edit(topic, _i, msg):
        if topic == '/observation' and int(msg.data[0]) == 10 and int(msg.data[1]) == 1:
            msg.data = msg.data.copy()
            msg.data[2] = float((int(msg.data[2]) + 1) % 10)
            return msg
        return None
    tampered = tmp_path / 'tampered'
    copy_bag(head, tampered, edit)
    code, lines, _err = audit_lines(tampered)
    assert code == 1, lines
    assert 'departs from the algorithm at episode 10, step 0' in lines[0], lines


def test_no_process_left(recorded, module_env):
    """The session's processes all exited by themselves (none for the teardown to stop)."""
    assert processes_with_token(module_env['CCRL_TEST_TOKEN']) == []
