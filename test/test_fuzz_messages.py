"""Fuzzed messages at live nodes: one pool of real processes (simulator, advisor, supervisor,
teleop_advisor and a learner waiting for its ~/start) takes hypothesis-made input on every
channel it accepts: actions and observations of any length with any numbers (NaN, inf, cells
outside the grid), malformed mode decisions and episode summaries, unreadable session
configs, advice requests with missing, mistyped or out-of-range fields, teleop commands with
NaN, in the wrong frame or without a request. Every bad input is refused (a failure reply or
a log line); afterwards every node is alive, none logged a traceback, and the pool still runs
the reference session exactly.
"""
from __future__ import annotations

import json
import math
import os
import uuid

import pytest
from typing import Any

pytest.importorskip('rclpy')

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import REPO, _claim_domain, kill_token, node_cmd, start, wait_until

pytestmark = pytest.mark.ros  # every test here starts ROS processes

NS = '/fz'
SETTINGS = settings(max_examples=80, deadline=None, derandomize=True,
                    suppress_health_check=list(HealthCheck))
NODES = ('simulator', 'advisor', 'supervisor', 'teleop_advisor', 'learner')
SESSION: dict[str, Any] = {'world': 'I', 'episodes': 6, 'seed': 11, 'learner': {'beta': 1.3},
           'advisor': {'tau': 0.3}, 'method': {'method': 'ccrl', 'k': 2,
                                               'warmup': 'guided'}}

int32 = st.integers(-2 ** 31, 2 ** 31 - 1)
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.integers(-20, 20).map(float))
text = st.one_of(st.text(max_size=20), st.sampled_from(
    ['1', '0', '-1', 'nan', 'inf', '1e400', '9' * 30, 'true', 'false', '', ' 1', '1.5']))


class Pool:
    """The node processes and the test's own rclpy node."""

    def __init__(self, tmp) -> None:
        import rclpy
        import yaml
        from rclpy.executors import SingleThreadedExecutor

        from ccrl_ros.config import SessionConfig
        from ccrl_ros.dds import dds_profile_path
        self.domain, self.lock = _claim_domain()
        self.token = uuid.uuid4().hex
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(self.domain), CCRL_TEST_TOKEN=self.token,
                   PYTHONUNBUFFERED='1', PYTHONPATH=REPO)
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', dds_profile_path())
        self.cfg = SessionConfig.from_mapping(SESSION)
        self.results = tmp / 'results.json'
        params = tmp / 'params.yaml'
        params.write_text(yaml.safe_dump({
            '/**': {'ros__parameters': self.cfg.to_mapping()},
            '/**/learner': {'ros__parameters': {
                'wait_for_start': True, 'results_path': str(self.results),
                'peer_timeout': 600.0, 'advice_timeout': 5.0}},
            '/**/teleop_advisor': {'ros__parameters': {
                'timeout': 0.3, 'twist_type': 'both', 'frame_id': 'base_link'}}}))
        self.logs = {name: tmp / f'{name}.log' for name in NODES}
        self.procs = {}
        for name in NODES:
            extra = ['-r', 'request_advice:=teleop_advice'] if name == 'teleop_advisor' else []
            self.procs[name] = start(node_cmd(name, '-r', f'__ns:={NS}', *extra,
                                              params=str(params)), env, str(self.logs[name]))
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node('fuzzer', namespace=NS, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_once(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def spin_until(self, cond, timeout: float = 30.0) -> bool:
        return bool(wait_until(cond, timeout, 'a condition', step=self.spin_once, every=0.02,
                               fail=False))

    def call(self, client, request, timeout: float = 10.0):
        future = client.call_async(request)
        wait_until(future.done, timeout, f'a reply of {client.srv_name}', step=self.spin_once)
        return future.result()

    def alive(self, *names: str) -> None:
        """Every node of ``names`` (all without) is still running."""
        for name in names or tuple(self.procs):
            proc = self.procs[name]
            assert proc.poll() is None, (name, self.logs[name].read_text()[-2000:])

    def close(self) -> None:
        import rclpy
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        kill_token(self.token)
        os.close(self.lock)


@pytest.fixture(scope='module')
def pool(tmp_path_factory):
    p = Pool(tmp_path_factory.mktemp('fuzz'))
    try:
        yield p
    finally:
        p.close()


@pytest.fixture(scope='module')
def wired(pool):
    """Publishers and clients of the test node, matched with the pool."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import Twist, TwistStamped
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import Float64MultiArray, Int32MultiArray, String

    from ccrl_ros.nodes import common
    n = pool.node
    w = {'action': n.create_publisher(Int32MultiArray, 'action', common.LOCKSTEP),
         'observation': n.create_publisher(Float64MultiArray, 'observation', common.LOCKSTEP),
         'mode': n.create_publisher(DiagnosticStatus, 'mode', common.DECISIONS),
         'summary': n.create_publisher(DiagnosticStatus, 'episode_summary', common.LOCKSTEP),
         'config': n.create_publisher(String, 'session_config', common.LATCHED),
         'twist': n.create_publisher(Twist, 'cmd_vel', common.TELEOP),
         'stamped': n.create_publisher(TwistStamped, 'cmd_vel_stamped', common.TELEOP),
         'advisor': n.create_client(SetParameters, 'request_advice'),
         'teleop': n.create_client(SetParameters, 'teleop_advice')}
    pubs = [v for k, v in w.items() if k not in ('advisor', 'teleop')]
    assert pool.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                           and w['advisor'].service_is_ready()
                           and w['teleop'].service_is_ready(), 60), {
        k: pool.logs[k].read_text()[-500:] for k in NODES}
    return w


def status(values: dict[str, str]):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    return DiagnosticStatus(values=[KeyValue(key=k, value=v) for k, v in values.items()])


def decision_is_valid(values: dict[str, str]) -> bool:
    from ccrl_ros.protocol import parse_decision
    try:
        episode, _mode, _done, _instance = parse_decision(values)
    except (KeyError, ValueError, OverflowError):
        return False
    return 1 <= episode <= SESSION['episodes']


def summary_could_count(values: dict[str, str]) -> bool:
    try:
        return int(values.get('episode', 'x')) == 1
    except ValueError:
        return False


# --- topics ----------------------------------------------------------------------------------
# A topic has no reply, so each example checks that the node it is for still runs; after the
# examples, every message was taken (each subscriber acknowledged all of them: once per test,
# as the test process's DDS acknowledges at Fast DDS' default 3 s heartbeat) and that node
# has logged its refusal (its lines are throttled to one a second: once per test too).

def delivered(pool, *pubs_and_node) -> None:
    """The publishers' messages were all taken by their subscribers; the node still runs."""
    from rclpy.duration import Duration
    *pubs, node = pubs_and_node
    for pub in pubs:
        assert pub.wait_for_all_acked(Duration(seconds=30)), f'{pub.topic_name} not acked'
    pool.alive(node)


def refusal_logged(pool, node: str, *lines: str) -> None:
    """Within 10 s the log of ``node`` holds one of ``lines``, and the node still runs."""
    log = pool.logs[node]
    wait_until(lambda: any(line in log.read_text(errors='replace') for line in lines), 10,
               f'{node} to log one of {lines}', seen=lambda: log.read_text()[-2000:])
    pool.alive(node)


def test_fuzzed_actions(pool, wired):
    from std_msgs.msg import Int32MultiArray

    @SETTINGS
    @given(data=st.lists(int32, max_size=6))
    def publish(data):
        wired['action'].publish(Int32MultiArray(data=data))
        pool.alive('simulator')
    publish()
    delivered(pool, wired['action'], 'simulator')
    refusal_logged(pool, 'simulator', 'action refused')


def test_fuzzed_observations(pool, wired):
    from std_msgs.msg import Float64MultiArray

    @SETTINGS
    @given(data=st.lists(floats, max_size=12))
    def publish(data):
        wired['observation'].publish(Float64MultiArray(data=data))
        pool.alive('learner')
    publish()
    delivered(pool, wired['observation'], 'learner')
    refusal_logged(pool, 'learner', 'malformed observation ignored')


keys = st.sampled_from(['episode', 'mode', 'episodes_done', 'instance', 'steps', 'reached',
                        'helped', 'fallback', 'replay', 'x'])


def test_fuzzed_mode_decisions(pool, wired):
    @SETTINGS
    @given(values=st.dictionaries(keys, text, max_size=6).filter(
        lambda v: not decision_is_valid(v)))
    def publish(values):
        wired['mode'].publish(status(values))
        pool.alive('learner')
    publish()
    delivered(pool, wired['mode'], 'learner')
    refusal_logged(pool, 'learner', 'malformed mode message ignored', 'mode message for episode')


def test_fuzzed_episode_summaries(pool, wired):
    @SETTINGS
    @given(values=st.dictionaries(keys, text, max_size=7).filter(
        lambda v: not summary_could_count(v)))
    def publish(values):
        wired['summary'].publish(status(values))
        pool.alive('supervisor')
    publish()
    delivered(pool, wired['summary'], 'supervisor')
    refusal_logged(pool, 'supervisor', 'episode summary', 'refused')


def test_fuzzed_session_configs(pool, wired):
    from std_msgs.msg import String

    @SETTINGS
    @given(doc=st.one_of(text, st.text(max_size=200), st.sampled_from([
        '[1, 2]', 'episodes: x', '{method: {method: nope}}', 'world: {a: 1}', '!!binary AAAA',
        'seed: .nan', '? [a]\n: 1'])))
    def publish(doc):
        wired['config'].publish(String(data=doc))
        pool.alive('supervisor')
    publish()
    delivered(pool, wired['config'], 'supervisor')
    refusal_logged(pool, 'supervisor', 'unreadable session_config')


def test_fuzzed_teleop_commands(pool, wired):
    from geometry_msgs.msg import Twist, TwistStamped

    @SETTINGS
    @given(v=st.tuples(floats, floats, floats), frame=st.sampled_from(['', 'map', 'base_link']),
           sec=int32, nanosec=st.integers(0, 2 ** 32 - 1))
    def publish(v, frame, sec, nanosec):
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.linear.z = v
        wired['twist'].publish(twist)
        stamped = TwistStamped(twist=twist)
        stamped.header.frame_id = frame
        stamped.header.stamp.sec, stamped.header.stamp.nanosec = sec, nanosec
        wired['stamped'].publish(stamped)
        pool.alive('teleop_advisor')
    publish()
    delivered(pool, wired['twist'], wired['stamped'], 'teleop_advisor')
    refusal_logged(pool, 'teleop_advisor', 'ignored')


# --- advice requests --------------------------------------------------------------------------

def parameter(name: str, kind: int, value):
    from rcl_interfaces.msg import Parameter, ParameterValue
    v = ParameterValue(type=kind)
    if kind == 2:
        v.integer_value = value
    elif kind == 3:
        v.double_value = value
    elif kind == 4:
        v.string_value = value
    elif kind == 1:
        v.bool_value = value
    return Parameter(name=name, value=v)


def values_for(kind: int):
    return {1: st.booleans(), 2: st.one_of(st.integers(-3, 12), st.integers(-2 ** 63,
                                                                            2 ** 63 - 1)),
            3: floats, 4: st.text(max_size=300)}.get(kind, st.none())


field_names = st.sampled_from(['episode', 'step', 'x', 'y', 'z', 'requester', 'request_id',
                               'seed', 'other'])
params = st.lists(st.tuples(field_names, st.sampled_from([0, 1, 2, 2, 2, 3, 4, 9])).flatmap(
    lambda nk: values_for(nk[1]).map(lambda v: parameter(nk[0], nk[1], v))), max_size=9)


def expected_reply(request) -> tuple[bool, int | None]:
    """(valid, the simulated advisor's move) for a request, by the node's own rules."""
    from ccrl_ros.core.advisor import SimulatedAdvisor
    from ccrl_ros.core.world import load_world
    from ccrl_ros.errors import AdviceError
    from ccrl_ros.nodes.advisor import parse_request
    world = load_world('I')
    try:
        f = parse_request(request, world)
    except AdviceError:
        return False, None
    cfg = pytest.importorskip('ccrl_ros.config').SessionConfig.from_mapping(SESSION)
    seed = f.get('seed', cfg.seed)
    adv = SimulatedAdvisor.build(world.compile(cfg.env), cfg.advisor, seed)
    return True, adv.advise(f['state'], f['episode'], f['step'])


@settings(SETTINGS, max_examples=60)
@given(parameters=params)
def test_fuzzed_advice_requests_get_a_reply(pool, wired, parameters):
    from rcl_interfaces.srv import SetParameters

    from ccrl_ros import protocol
    request = SetParameters.Request(parameters=parameters)
    valid, move = expected_reply(request)
    for name in ('advisor', 'teleop'):
        reply = pool.call(wired[name], request)
        assert len(reply.results) == 1
        result = reply.results[0]
        assert result.reason.startswith('request_id='), result.reason
        if not valid:
            assert not result.successful and 'bad request' in result.reason, result.reason
        elif name == 'advisor':
            rid = [p.value.integer_value for p in parameters if p.name == 'request_id']
            assert protocol.parse_advice_reply(result.successful, result.reason,
                                               rid[-1] if rid else 0)[1] == move
        else:
            assert not result.successful  # nobody at the station: no advice in time


# --- afterwards ---------------------------------------------------------------------------------

def one_bad_input_on_every_channel(pool, wired) -> None:
    """One input of each kind the fuzz tests send, each refused (a log line or a failure
    reply): the last test makes its own, so it holds alone or on a worker of its own (xdist
    splits a file), and not only after the fuzz tests of its process. Their acknowledgement
    also says every channel is matched both ways: alone, without it, the teleop command
    below was lost to a half-matched reader and its 0.3 s answer timed out."""
    from geometry_msgs.msg import Twist, TwistStamped
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import Float64MultiArray, Int32MultiArray, String
    wired['action'].publish(Int32MultiArray(data=[]))
    wired['observation'].publish(Float64MultiArray(data=[math.nan]))
    wired['mode'].publish(status({'x': '1'}))
    wired['summary'].publish(status({'episode': 'x'}))
    wired['config'].publish(String(data='[1, 2]'))
    wired['twist'].publish(Twist())
    wired['stamped'].publish(TwistStamped())   # frame '' where base_link is expected
    for name in ('advisor', 'teleop'):
        (result,) = pool.call(wired[name], SetParameters.Request()).results
        assert not result.successful and 'bad request' in result.reason, result.reason
    delivered(pool, wired['action'], 'simulator')
    delivered(pool, wired['observation'], wired['mode'], 'learner')
    delivered(pool, wired['summary'], wired['config'], 'supervisor')
    delivered(pool, wired['twist'], wired['stamped'], 'teleop_advisor')
    refusal_logged(pool, 'simulator', 'action refused')
    refusal_logged(pool, 'learner', 'malformed observation ignored')
    refusal_logged(pool, 'learner', 'malformed mode message ignored')
    refusal_logged(pool, 'supervisor', 'malformed episode summary refused')
    refusal_logged(pool, 'supervisor', 'unreadable session_config')
    refusal_logged(pool, 'teleop_advisor', 'ignored')
    refusal_logged(pool, 'advisor', 'bad advice request refused')


def test_pool_survived_and_still_runs_the_reference_session(pool, wired):
    import yaml
    from geometry_msgs.msg import TwistStamped
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from ccrl_ros.core.session import run_session
    one_bad_input_on_every_channel(pool, wired)
    pool.alive()  # every fuzzed message was acknowledged (by its test, and by the line above)
    # The teleop advisor takes a fresh command in its frame, and only that.
    request = SetParameters.Request(parameters=[
        Parameter(k, value=v).to_parameter_msg() for k, v in
        (('episode', 1), ('step', 0), ('x', 0), ('y', 0), ('z', 0), ('requester', 't'),
         ('request_id', 77))])
    future = wired['teleop'].call_async(request)
    # The commands must come after the request has reached the node (its log line follows
    # the request's slot): a command before it answers nothing.
    teleop_log = pool.logs['teleop_advisor']
    assert pool.spin_until(lambda: 'advice request 77 ' in teleop_log.read_text(), 30), \
        teleop_log.read_text()[-2000:]
    for frame, y in (('map', -1.0), ('base_link', 1.0)):
        msg = TwistStamped()
        msg.header.frame_id = frame
        msg.header.stamp = pool.node.get_clock().now().to_msg()
        msg.twist.linear.y = y
        wired['stamped'].publish(msg)   # one writer: in order, map's first
    assert pool.spin_until(future.done, 10)
    result = future.result().results[0]
    assert (result.successful, result.reason) == (True, 'request_id=77 action=2'), result
    # The learner's real session_config again (the fuzz left the supervisor "mismatched").
    wired['config'].publish(String(data=yaml.safe_dump(pool.cfg.to_mapping())))
    start = pool.node.create_client(Trigger, 'learner/start')
    assert pool.spin_until(start.service_is_ready, 20)
    # Called again while the learner checks its peers' settings (msg_docs/control.md).

    def started() -> bool:
        reply = pool.call(start, Trigger.Request())
        assert reply.success or 'checking' in reply.message, reply.message
        return reply.success
    wait_until(started, 30, 'learner/start to succeed', step=pool.spin_once, every=0.1)
    assert pool.spin_until(pool.results.exists, 120), pool.logs['learner'].read_text()[-2000:]
    got = json.loads(pool.results.read_text())
    ref = run_session(pool.cfg)
    assert got['steps'] == ref.steps
    assert got['modes'] == [e.mode for e in ref.episodes]
    assert got['helped'] == [e.helped for e in ref.episodes]
    # They survived the fuzz, and ended with the session (session_status), exit 0.
    for name in ('simulator', 'advisor', 'supervisor', 'teleop_advisor', 'learner'):
        assert pool.procs[name].wait(timeout=30) == 0, (name, pool.logs[name].read_text())
    logs = {name: pool.logs[name].read_text() for name in NODES}
    for name, log in logs.items():
        assert 'Traceback' not in log, (name, log[-3000:])
    assert 'action refused' in logs['simulator']
    assert 'malformed observation ignored' in logs['learner']
    assert 'malformed mode message ignored' in logs['learner'] or \
        'mode message for episode' in logs['learner']
    assert 'refused' in logs['supervisor']
    assert 'bad advice request refused' in logs['advisor']
    assert 'ignored' in logs['teleop_advisor']
    assert not math.isnan(got['total_steps'])
