"""Parameters the ROS 2 way, on the installed nodes (test/installed.py) with the shipped file.

* ``ros2 param set`` (``SetParameters`` on ``/<node>/set_parameters``): a parameter the node
  reads only at start is read-only in its descriptor, and a set is refused saying so; one the
  node uses while running is checked with the start-up check and refused with the start-up
  reason; a good value is taken and ``ros2 param get`` returns it.
* Command-line overrides after ``--params-file`` win for every key of the shipped file; one
  before it loses (rcl applies them in order); a bad value is refused however it is given,
  including a value of another type than the file's (which rcl itself drops silently:
  ``-p episodes:=abc`` ran with the file's 40).
* Late joiners: ``mode/current`` gives the current decision alone; ``mode`` the history.
"""
from __future__ import annotations

import subprocess

import pytest

from conftest import wait_for_text, wait_until
from installed import installed

pytestmark = pytest.mark.ros  # every test here starts ROS processes

pytest.importorskip('rclpy')


@pytest.fixture(scope='module')
def prefix(tmp_path_factory):
    return installed(tmp_path_factory)


def start(prefix, env, node: str, *args: str, log=None) -> subprocess.Popen:
    return subprocess.Popen(prefix.ros2_run(node, *args), env=prefix.env(env),
                            stdin=subprocess.DEVNULL, stdout=open(log, 'w') if log else
                            subprocess.PIPE, stderr=subprocess.STDOUT if log else
                            subprocess.PIPE, text=True)


class Client:
    """``ros2 param`` in the test process: SetParameters / GetParameters / Describe."""

    def __init__(self, context, fqn: str) -> None:
        import rclpy
        from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
        from rclpy.executors import SingleThreadedExecutor
        self.node = rclpy.create_node('ros2param', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.set_cli = self.node.create_client(SetParameters, f'{fqn}/set_parameters')
        self.get_cli = self.node.create_client(GetParameters, f'{fqn}/get_parameters')
        self.describe_cli = self.node.create_client(DescribeParameters,
                                                    f'{fqn}/describe_parameters')
        wait_until(lambda: self.set_cli.service_is_ready() and self.get_cli.service_is_ready()
                   and self.describe_cli.service_is_ready(), 60,
                   f'the parameter services of {fqn}',
                   step=lambda s: self.executor.spin_once(timeout_sec=s))

    def call(self, client, request):
        future = client.call_async(request)
        # 60 s: a reply took over 20 s once at load 9 (two suites and a benchmark on 2 cores)
        self.executor.spin_until_future_complete(future, timeout_sec=60)
        assert future.done()
        return future.result()

    def set(self, name: str, value) -> tuple[bool, str]:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        reply = self.call(self.set_cli, SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        return reply.results[0].successful, reply.results[0].reason

    def get(self, *names: str) -> list:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        reply = self.call(self.get_cli, GetParameters.Request(names=list(names)))
        return [parameter_value_to_python(v) for v in reply.values]

    def describe(self, *names: str) -> list:
        from rcl_interfaces.srv import DescribeParameters
        return self.call(self.describe_cli, DescribeParameters.Request(
            names=list(names))).descriptors

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()


def stop(proc: subprocess.Popen) -> str:
    proc.send_signal(2)
    out, _err = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    return out or ''


def test_ros2_param_set_refuses_with_the_reason(prefix, ros_env, rclpy_context, tmp_path):
    # Waits for its peers (none come): long enough to be set while it runs.
    learner = start(prefix, ros_env, 'learner', '-r', '__ns:=/p', '-p', 'peer_timeout:=600.0',
                    log=tmp_path / 'learner.log')
    sim = start(prefix, ros_env, 'simulator', '-r', '__ns:=/p', log=tmp_path / 'sim.log')
    client = Client(rclpy_context, '/p/learner')
    try:
        # Read once at start: read-only, and refused with the reason.
        for name, value in (('learner.alpha', 5.0), ('learner.alpha', -1.0),
                            ('method.method', 'bogus'), ('world', 'XYZ'), ('episodes', 3),
                            ('record', False), ('checkpoint_path', '/tmp/x')):
            ok, reason = client.set(name, value)
            assert not ok and reason == f'{name}: read-only: read once at start (restart ' \
                f'the node with -p {name}:=<value>)', (name, reason)
        assert client.get('learner.alpha', 'method.method', 'world', 'episodes') == [
            1.0, 'ccrl', 'I', 40]
        alpha, timeout = client.describe('learner.alpha', 'advice_timeout')
        assert alpha.read_only and not timeout.read_only
        # Used while running: the start-up check, the start-up reason.
        for value, reason in (
                (-1.0, 'advice_timeout: got -1.0, allowed a number in (0, 86400]'),
                (0.0, 'advice_timeout: got 0.0, allowed a number in (0, 86400]'),
                (5, 'advice_timeout: got 5 (an integer), allowed a number in (0, 86400] '
                    '(write 5.0: YAML reads 5 as an integer)'),
                ('soon', "advice_timeout: got 'soon' (a string), allowed a number in "
                         "(0, 86400]")):
            assert client.set('advice_timeout', value) == (False, reason)
        assert client.get('advice_timeout') == [60.0]
        assert client.set('advice_timeout', 7.5) == (True, '')
        assert client.set('log_every', 3) == (True, '')
        assert client.get('advice_timeout', 'log_every') == [7.5, 3]
        client.close()
        client = Client(rclpy_context, '/p/simulator')
        ok, reason = client.set('env.max_steps', 10)
        assert not ok and 'read-only' in reason
        assert client.set('readers_timeout', -2.0) == (
            False, 'readers_timeout: got -2.0, allowed a number in [0, 3600]')
        assert client.set('readers_timeout', 2.5) == (True, '')
        assert client.get('readers_timeout') == [2.5]
    finally:
        client.close()
        log = stop(learner) + (tmp_path / 'learner.log').read_text()
        stop(sim)
    assert 'parameters set: advice_timeout = 7.5' in log, log


def test_the_set_reason_is_the_start_up_reason(prefix, ros_env, tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text(prefix.params.read_text().replace('advice_timeout: 60.0',
                                                        'advice_timeout: -1.0'))
    proc = subprocess.run([prefix.exe('learner'), '--ros-args', '--params-file', str(params)],
                          env=prefix.env(ros_env), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ('learner: error: advice_timeout: got -1.0, allowed a '
                                   'number in (0, 86400]'), proc.stderr


def test_command_line_overrides_win_over_the_shipped_file(prefix, ros_env, rclpy_context,
                                                          tmp_path):
    learner = start(prefix, ros_env, 'learner', '-r', '__ns:=/o', '-p', 'readers:=2', '-p',
                    'episodes:=3', '-p', 'learner.alpha:=0.5', '-p', 'advice_timeout:=7.5',
                    '-p', 'peer_timeout:=600.0', '-p', 'method.method:=ia',
                    log=tmp_path / 'learner.log')
    # rcl applies -p and --params-file in order: a -p before the file loses to it.
    before = subprocess.Popen([prefix.exe('simulator'), '--ros-args', '-r', '__ns:=/o', '-p',
                               'env.max_steps:=50', '--params-file', str(prefix.params), '-p',
                               'robot_marker_period:=0.5'], env=prefix.env(ros_env),
                              stdout=open(tmp_path / 'sim.log', 'w'),
                              stderr=subprocess.STDOUT)
    try:
        client = Client(rclpy_context, '/o/learner')
        assert client.get('readers', 'episodes', 'learner.alpha', 'advice_timeout',
                          'method.method', 'record') == [2, 3, 0.5, 7.5, 'ia', True]
        client.close()
        client = Client(rclpy_context, '/o/simulator')
        assert client.get('env.max_steps', 'robot_marker_period') == [200, 0.5]
        client.close()
    finally:
        stop(learner)
        stop(before)


@pytest.mark.parametrize('args, reason', [
    # The file says 40 (an integer): rcl keeps both values and rclpy takes the integer.
    (['-p', 'episodes:=abc'], "episodes: got 'abc' (a string, from -p episodes:=abc), "
                              'allowed an integer in [1, 1000000]'),
    (['-p', 'learner.alpha:=abc'], "learner.alpha: got 'abc' (a string, from -p "
                                   'learner.alpha:=abc), allowed a number in (0, 1]'),
    (['-p', 'record:=7'], 'record: got 7 (an integer, from -p record:=7), allowed true or '
                          'false'),
    (['-p', 'learner.alpha:=5'], 'learner.alpha: got 5 (an integer, from -p '
                                 'learner.alpha:=5), allowed a number in (0, 1] (write 5.0'),
    (['-p', 'learner.alpha:=5.0'], 'learner.alpha: got 5.0 (from -p learner.alpha:=5.0), '
                                   'allowed a number in (0, 1]'),
    (['-p', 'world:=XYZ'], 'XYZ'),
    (['-p', 'learner:episodes:=0'], 'episodes: got 0 (from -p learner:episodes:=0)'),
])
def test_a_bad_value_is_refused_however_it_is_given(args, reason, prefix, ros_env):
    proc = subprocess.run([prefix.exe('learner'), '--ros-args', '--params-file',
                           str(prefix.params), *args], env=prefix.env(ros_env),
                          capture_output=True, text=True, timeout=60)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith('learner: error: ') and reason in lines[0], lines[0]


def test_a_parameter_the_node_does_not_have_is_named(prefix, ros_env, tmp_path):
    proc = start(prefix, ros_env, 'supervisor', '-r', '__ns:=/typo', '-p', 'episode:=3',
                 log=tmp_path / 'sup.log')
    try:
        wait_for_text(tmp_path / 'sup.log', 'supervisor ready', 60, proc=proc)
    finally:
        stop(proc)
    assert '-p episode:=3: this node has no parameter episode (ignored)' in (
        tmp_path / 'sup.log').read_text()


def test_a_late_joiner_gets_the_current_decision(prefix, ros_env, rclpy_context, tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from rclpy.executors import SingleThreadedExecutor

    from ccrl_ros.nodes import common
    proc = start(prefix, ros_env, 'supervisor', '-r', '__ns:=/late',
                 log=tmp_path / 'sup.log')
    node = rclpy.create_node('learner_stand_in', namespace='/late', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)

    def spin_until(cond, timeout=30.0) -> bool:
        return bool(wait_until(cond, timeout, 'a condition', every=0.02, fail=False,
                               step=lambda s: executor.spin_once(timeout_sec=s)))
    early: list = []
    node.create_subscription(DiagnosticStatus, 'mode', lambda m: early.append(
        common.kv_dict(m.values)), common.DECISIONS)
    summary = node.create_publisher(DiagnosticStatus, 'episode_summary', common.LOCKSTEP)
    try:
        assert spin_until(lambda: early and summary.get_subscription_count())
        for n in range(1, 13):
            assert spin_until(lambda: len(early) >= n), early
            summary.publish(DiagnosticStatus(values=[
                KeyValue(key=k, value=v) for k, v in (
                    ('episode', str(n)), ('steps', '100'), ('reached', 'true'),
                    ('helped', '0'))]))
        assert spin_until(lambda: len(early) == 13)
        # Late: the current decision alone on mode/current; mode replays the history.
        current: list = []
        history: list = []
        node.create_subscription(DiagnosticStatus, 'mode/current', lambda m: current.append(
            common.kv_dict(m.values)), common.CURRENT)
        node.create_subscription(DiagnosticStatus, 'mode', lambda m: history.append(
            common.kv_dict(m.values)), common.DECISIONS)
        assert spin_until(lambda: current and len(history) == 13)
        spin_until(lambda: len(current) > 1, 1.0)
        assert [int(c['episode']) for c in current] == [13]
        assert [int(h['episode']) for h in history] == list(range(1, 14))
    finally:
        node.destroy_node()
        executor.shutdown()
        stop(proc)
