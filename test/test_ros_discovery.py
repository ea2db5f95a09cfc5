"""Discovery across machines: loopback by default, subnet or static peers when chosen.

The machines are two network namespaces the test makes itself (``ip netns``, a veth pair
with addresses of 198.18.0.0/15, the range RFC 2544 reserves for such tests; each side with
its own /dev/shm, so Fast DDS cannot take its shared-memory shortcut between them): no
other address is ever a target, and nothing leaves the machine. Skipped with the reason
where namespaces cannot be made (not root, no ``ip``, a container without the capability).
The environments are those ``ccrl launch`` gives its nodes (``processes.ros_env``), and each
process sets up DDS as a ccrl_ros node does (``dds.use_profile``: the project's Fast DDS
profile), so a profile that undid subnet or static peers would fail here.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import textwrap

import pytest
import yaml

from conftest import PYTHON, REPO

from ccrl_ros import dds
from ccrl_ros.config import SessionConfig, to_parameters
from ccrl_ros.errors import ConfigError
from ccrl_ros.launcher.processes import ros_env
from ccrl_ros.launcher.system import discovery_notes, load_system

PROBE = textwrap.dedent('''
    """talker|listener SECONDS: the listener exits 0 on the first message, 1 if none came."""
    import os, sys, time
    from ccrl_ros.dds import is_ours, use_profile
    use_profile()
    assert is_ours(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    role, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('probe_' + role)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    if role == 'talker':
        pub = node.create_publisher(String, 'ccrl_probe', qos)
    else:
        node.create_subscription(String, 'ccrl_probe', lambda m: got.append(m.data), qos)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not got:
        if role == 'talker':
            pub.publish(String(data='hello'))
        rclpy.spin_once(node, timeout_sec=0.2)
    print(role, 'received' if got else 'nothing', flush=True)
    node.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if role == 'talker' or got else 1)
''')


# --- everywhere: what the options set -------------------------------------------------------


def test_discovery_is_loopback_unless_chosen(monkeypatch, tmp_path):
    monkeypatch.setenv('ROS_STATIC_PEERS', 'someone-else')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_LOCALHOST_ONLY', '0')
    system = load_system(None)
    assert (system.discovery, system.static_peers) == ('localhost', ())
    env = ros_env(7)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in env and 'ROS_LOCALHOST_ONLY' not in env
    notes = discovery_notes(system, os.environ)
    assert notes == ['note: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET of the environment not used: '
                     'discovery is localhost (--discovery to choose)',
                     'note: ROS_STATIC_PEERS=someone-else of the environment not used '
                     '(--static-peers to choose)']
    chosen = load_system(None, {'discovery': 'subnet', 'static_peers': 'teleop-pc;198.18.0.9'})
    assert chosen.static_peers == ('teleop-pc', '198.18.0.9')
    env = ros_env(7, discovery='subnet', static_peers=chosen.static_peers)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['ROS_STATIC_PEERS'] == 'teleop-pc;198.18.0.9'
    (warning,) = discovery_notes(chosen, env)
    assert warning.startswith('warning: discovery subnet, static peers teleop-pc;198.18.0.9: '
                              'every host of the local network on the same domain can')
    path = tmp_path / 'system.yaml'
    path.write_text('discovery: localhost\nstatic_peers: [teleop-pc]\n')
    assert load_system(str(path)).static_peers == ('teleop-pc',)
    for bad, field in (('discovery: internet\n', "discovery: got 'internet'"),
                       ("static_peers: ['a b']\n", 'static_peers: got'),
                       ('static_peers: [1]\n', 'static_peers: got')):
        path.write_text(bad)
        with pytest.raises(ConfigError, match=field):
            load_system(str(path))


def test_a_node_started_by_hand_defaults_to_loopback():
    env = {}
    assert dds.use_default_discovery(env) == 'LOCALHOST' and env == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}  # the user's choice stays
    assert dds.use_default_discovery(env) == 'SUBNET'
    env = {'ROS_LOCALHOST_ONLY': '1'}  # so does the deprecated variable's
    assert dds.use_default_discovery(env) == '' and env == {'ROS_LOCALHOST_ONLY': '1'}
    # The profile holds no transport, locator or peer list that could undo a choice.
    text = dds.dds_profile()
    for tag in ('transport', 'Locator', 'initialPeers', 'interfaceWhiteList', 'metatraffic',
                'useBuiltinTransports'):
        assert tag not in text, tag


# --- two machines: two network namespaces ---------------------------------------------------


class Machines:
    """Namespaces ``<name>a`` (198.18.X.1) and ``<name>b`` (198.18.X.2) joined by a veth."""

    def __init__(self) -> None:
        tag = f'{os.getpid() % 100000}'
        self.ns = (f'ccrl{tag}a', f'ccrl{tag}b')
        self.link = (f'vc{tag}a', f'vc{tag}b')
        net = 11 + os.getpid() % 240
        self.addr = (f'198.18.{net}.1', f'198.18.{net}.2')
        self.made: list[str] = []

    def ip(self, *args: str) -> None:
        run = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
        if run.returncode != 0:
            raise OSError(f'ip {" ".join(args)}: {run.stderr.strip().splitlines()[0]}'
                          if run.stderr.strip() else f'ip {" ".join(args)} failed')

    def make(self) -> None:
        for ns in self.ns:
            self.ip('netns', 'add', ns)
            self.made.append(ns)
        self.ip('link', 'add', self.link[0], 'type', 'veth', 'peer', 'name', self.link[1])
        for ns, link, addr in zip(self.ns, self.link, self.addr):
            self.ip('link', 'set', link, 'netns', ns)
            self.ip('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', link)
            self.ip('-n', ns, 'link', 'set', 'lo', 'up')
            self.ip('-n', ns, 'link', 'set', link, 'up')

    def remove(self) -> None:
        for ns in self.made:  # the veth goes with its namespace
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True, timeout=30)

    def cmd(self, side: int, argv: list[str]) -> list[str]:
        """``argv`` on machine ``side`` (0: a, 1: b), with a /dev/shm of its own."""
        return ['ip', 'netns', 'exec', self.ns[side], 'unshare', '--mount', 'sh', '-c',
                'mount -t tmpfs none /dev/shm && exec "$@"', 'sh', *argv]


@pytest.fixture
def machines():
    if shutil.which('ip') is None or shutil.which('unshare') is None:
        pytest.skip('needs ip (iproute2) and unshare (util-linux)')
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root')
    m = Machines()
    try:
        m.make()
    except OSError as err:
        m.remove()
        pytest.skip(f'cannot make network namespaces here: {err}')
    try:
        yield m
    finally:
        m.remove()


def side_env(base: dict[str, str], domain: int, discovery: str,
             peers: tuple[str, ...] = ()) -> dict[str, str]:
    env = dict(ros_env(domain, discovery=discovery, static_peers=peers))
    env.update({k: base[k] for k in ('CCRL_TEST_TOKEN', 'PYTHONPATH')})
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)  # each process picks ours, as a node does
    env.pop('CCRL_PARENT_PID', None)
    return env


@pytest.mark.ros
@pytest.mark.parametrize('a, b, b_peers, joined', [
    ('localhost', 'localhost', False, False),   # the default: each machine alone
    ('subnet', 'subnet', False, True),          # both chose the local network
    ('localhost', 'subnet', False, False),      # one side alone cannot open it
    ('localhost', 'localhost', True, True),     # static peers, no multicast
])
def test_who_can_join_whom(machines, ros_env, ros_domain, tmp_path, a, b, b_peers, joined):
    """A listener on machine a, a talker on machine b. The last case is also the security
    consequence docs/reliability.md states: loopback discovery does not refuse a host that
    names this one among its static peers."""
    probe = tmp_path / 'probe.py'
    probe.write_text(PROBE)
    seconds = '12' if joined else '8'
    peers = (machines.addr[0],) if b_peers else ()
    listener = subprocess.Popen(
        machines.cmd(0, [PYTHON, str(probe), 'listener', seconds]),
        env=side_env(ros_env, ros_domain, a), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    talker = subprocess.Popen(
        machines.cmd(1, [PYTHON, str(probe), 'talker', seconds]),
        env=side_env(ros_env, ros_domain, b, peers), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    out, _ = listener.communicate(timeout=60)
    talker_out, _ = talker.communicate(timeout=60)
    assert talker.returncode == 0, talker_out
    assert ('listener received' in out) == joined, (out, talker_out)
    assert listener.returncode == (0 if joined else 1), out


@pytest.mark.ros
def test_an_advisor_on_another_machine_joins_a_subnet_session(
        machines, ros_env, ros_domain, tmp_path):
    """ccrl launch --discovery subnet on machine a with advisor: external; the advisor node
    on machine b, started by hand as a user there would, with SUBNET in its environment:
    every request of the session is answered across the link."""
    session = SessionConfig.from_mapping({'world': 'I', 'episodes': 30, 'seed': 3,
                                          'method': {'method': 'ccrl'}})
    system = tmp_path / 'system.yaml'
    system.write_text(yaml.safe_dump({
        'session': session.to_mapping(), 'advisor': 'external',
        'advisor_service': '/ccrl/request_advice', 'record': False,
        'out_dir': str(tmp_path / 'runs'), 'restart': False}))
    params = tmp_path / 'advisor.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': to_parameters(session)}}))
    env_a = side_env(ros_env, ros_domain, 'localhost')  # ccrl launch sets its own
    env_b = side_env(ros_env, ros_domain, 'subnet')
    advisor = subprocess.Popen(
        machines.cmd(1, [PYTHON, '-m', 'ccrl_ros.nodes.advisor', '--ros-args', '-r',
                         '__ns:=/ccrl', '--params-file', str(params)]),
        env=env_b, cwd=REPO, stdout=open(tmp_path / 'advisor.log', 'w'),
        stderr=subprocess.STDOUT)
    try:
        run = subprocess.run(
            machines.cmd(0, [PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(system),
                             '--discovery', 'subnet', '--domain-id', str(ros_domain)]),
            env=env_a, cwd=REPO, capture_output=True, text=True, timeout=240)
    finally:
        advisor.send_signal(2)
        advisor.wait(timeout=20)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert 'warning: discovery subnet: every host of the local network' in run.stderr
    (results,) = (tmp_path / 'runs').glob('*/results.json')
    doc = json.loads(results.read_text())
    requests = sum(e.get('requests', 0) for e in doc['episodes'])
    unavailable = sum(e.get('unavailable', 0) for e in doc['episodes'])
    assert requests > 0 and unavailable == 0, (requests, unavailable)
    assert sum(doc['helped']) > 0
    assert 'advisor 0 ready on request_advice' in (tmp_path / 'advisor.log').read_text()
