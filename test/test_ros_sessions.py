"""One session, one set of settings; and what the nodes say on the way (issue 21, Sessions).

* Nodes started with other settings than the learner's (the shipped file for the others, the
  learner with ``-p episodes:=10 -p advisor.tau:=0.5 -p method.method:=ia``): the learner
  ends the session before episode 1, exit 1, one line naming each field with its value and
  each differing node's; the others end with the failed session. A peer's own ``seed`` is
  not compared: the learner gives it (every advice request carries it).
* The learner's waiting hint leads to a consistent session: its lines, run as printed, give
  a session that completes; a learner without a parameter file is told to use the shipped
  one; under a launch (``launched_by``) it does not advise starting nodes by hand.
* ``use_sim_time`` true is refused at start (exit 2, one line) by every node, and when set
  while running (the set_parameters service): the learner goes on, on wall time.
* ``<node> --help`` prints the usage, every parameter the running node declares, and exits 0.
* ``session_status`` reports the episodes done while the session runs.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import threading

import pytest
import yaml

from conftest import PYTHON, REPO, Output, node_cmd, wait_until

pytestmark = pytest.mark.ros  # every test here starts ROS processes

pytest.importorskip('rclpy')

PARAMS = os.path.join(REPO, 'config', 'ccrl_nodes.yaml')
NODES = ('simulator', 'learner', 'advisor', 'teleop_advisor', 'supervisor', 'recorder')


def node(name: str, env: dict, *args: str, params: str | None = PARAMS) -> Output:
    return Output(subprocess.Popen(node_cmd(name, *args, params=params), env=env, cwd=REPO,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True))


def short_file(tmp_path, episodes: int, **node_only) -> str:
    """The shipped parameter file with ``episodes`` and node-only values changed."""
    doc = yaml.safe_load(open(PARAMS))
    doc['/**']['ros__parameters'].update(episodes=episodes, **node_only)
    path = tmp_path / 'nodes.yaml'
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_nodes_with_other_settings_end_the_session_before_episode_1(ros_env, tmp_path):
    others = {name: node(name, ros_env, *(['-p', f'bag_path:={tmp_path / "bag"}']
                                          if name == 'recorder' else []))
              for name in ('simulator', 'supervisor', 'advisor', 'recorder')}
    for name, out in others.items():
        out.wait_for('ready' if name != 'recorder' else 'recording into', 60)
    learner = node('learner', ros_env, '-p', 'episodes:=10', '-p', 'advisor.tau:=0.5', '-p',
                   'method.method:=ia')
    text = learner.finish(120)
    assert learner.proc.returncode == 1, text
    (line,) = [x for x in text.splitlines() if 'other settings' in x]
    assert '[ERROR]' in line, line
    for words in ('episodes: learner 10, /advisor 40, /supervisor 40',
                  'advisor.tau: learner 0.5, /advisor 0.01, /supervisor 0.01',
                  'method.method: learner ia, /supervisor ccrl',
                  f'(--ros-args --params-file {PARAMS} -p episodes:=10 -p advisor.tau:=0.5 '
                  '-p method.method:=ia)'):
        assert words in line, text
    assert 'seed' not in line.split('; start')[0] and 'session started' not in text, text
    for name, out in others.items():
        log = out.finish(60)
        assert out.proc.returncode == 0, f'{name} exited {out.proc.returncode}:\n{log}'
        assert 'Traceback' not in log, log
        if name != 'recorder':
            assert 'failed after 0 of 10 episodes: the session' in log, (name, log)


def test_the_learner_gives_the_seed(ros_env, tmp_path):
    """An advisor started with another seed answers with the learner's (each request carries
    it): not a mismatch, and the session is the learner's."""
    params = short_file(tmp_path, 5, record=False)
    procs = [node(n, ros_env, *(['-p', 'seed:=7'] if n == 'advisor' else []), params=params)
             for n in ('simulator', 'supervisor', 'advisor')]
    learner = node('learner', ros_env, '-p', f'results_path:={tmp_path / "r.json"}',
                   params=params)
    text = learner.finish(120)
    assert learner.proc.returncode == 0 and 'session done: 5 episodes' in text, text
    for out in procs:
        assert out.finish(60) and out.proc.returncode == 0, out.text


def hint_lines(text: str) -> dict[str, str]:
    """node -> the 'ros2 run ccrl_ros <node> ...' line of a learner's waiting hint."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        m = re.match(r'\s+(ros2 run ccrl_ros (\w+) --ros-args.*?)(   \(.*)?$', line)
        if m:
            out.setdefault(m.group(2), m.group(1))
    return out


def test_the_waiting_hint_run_as_printed_gives_a_consistent_session(ros_env, tmp_path):
    params = short_file(tmp_path, 40, record=False)
    learner = node('learner', ros_env, '-p', 'episodes:=6', '-p', 'method.method:=ia',
                   '-p', 'peer_timeout:=120.0', params=params)
    hint = hint_lines(learner.wait_for('ros2 run ccrl_ros advisor', 60))
    assert set(hint) == {'simulator', 'supervisor', 'advisor'}, hint
    others = []
    for name, line in hint.items():
        argv = shlex.split(line)
        assert argv[:3] == ['ros2', 'run', 'ccrl_ros'] and '-p' in argv, line
        assert 'episodes:=6' in argv and 'method.method:=ia' in argv, line
        cmd = [PYTHON, '-m', f'ccrl_ros.nodes.{argv[3]}'] + argv[4:]
        others.append(Output(subprocess.Popen(cmd, env=ros_env, cwd=REPO, text=True,
                                              stdin=subprocess.DEVNULL,
                                              stdout=subprocess.PIPE,
                                              stderr=subprocess.STDOUT)))
    text = learner.finish(120)
    assert learner.proc.returncode == 0, text
    assert 'session done: 6 episodes' in text and 'other settings' not in text, text
    for out in others:
        out.finish(60)
        assert out.proc.returncode == 0, out.text


def test_a_learner_without_a_file_is_told_to_use_the_shipped_one(ros_env):
    learner = node('learner', ros_env, '-p', 'record:=true', '-p', 'episodes:=9',
                   params=None)
    text = learner.wait_for('ros2 run ccrl_ros recorder', 60)
    assert 'this learner has no parameter file and runs its built-in defaults' in text, text
    hint = hint_lines(text)
    assert set(hint) == {'learner', 'simulator', 'supervisor', 'advisor', 'recorder'}, text
    for line in hint.values():
        assert f'--params-file {PARAMS} -p episodes:=9' in line, line
    learner.proc.send_signal(2)
    assert learner.finish(30) and learner.proc.returncode == 0


def test_under_a_launch_the_learner_does_not_advise_starting_nodes(ros_env):
    learner = node('learner', ros_env, '-p', 'launched_by:=ccrl.launch.py', '-p',
                   'peer_timeout:=3.0')
    text = learner.wait_for('waiting for simulator', 60)
    line = text.splitlines()[-1]
    assert line.endswith('; ccrl.launch.py starts them'), line
    text = learner.finish(60)
    assert learner.proc.returncode == 1, text
    assert 'ros2 run' not in text and 'start in a terminal' not in text, text
    assert 'ros2 launch' not in text and '-p record' not in text, text
    assert text.rstrip().endswith('to run without a bag: the launch argument record:=false of '
                                  'ccrl.launch.py'), text


def test_use_sim_time_true_is_refused_by_every_node_at_start(ros_env, tmp_path):
    procs = [node(n, ros_env, '-r', f'__ns:=/sim{i}', '-p', 'use_sim_time:=true',
                  *(['-p', f'bag_path:={tmp_path / "bag"}'] if n == 'recorder' else []))
             for i, n in enumerate(NODES)]
    for name, out in zip(NODES, procs):
        text = out.finish(60).strip()
        assert out.proc.returncode == 2, (name, text)
        assert text.splitlines() == [text] and text.startswith(
            f'{name}: error: use_sim_time: got true'), (name, text)
        assert 'allowed false only: the ccrl_ros nodes run on wall time' in text, text
    assert not (tmp_path / 'bag').exists()


def call(context, service_type, name: str, request, timeout: float = 20.0):
    """One service call from a node of ``context``; its response."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    client_node = rclpy.create_node('sessions_test_client', context=context)
    try:
        client = client_node.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=timeout), name
        future = client.call_async(request)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(client_node)
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        executor.shutdown()
        assert future.done(), name
        return future.result()
    finally:
        client_node.destroy_node()


def test_use_sim_time_set_while_running_is_refused_and_help_lists_every_parameter(
        ros_env, rclpy_context):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
    learner = node('learner', ros_env, '-p', 'peer_timeout:=120.0')
    learner.wait_for('waiting for simulator', 60)
    true = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True)
    reply = call(rclpy_context, SetParameters, '/learner/set_parameters',
                 SetParameters.Request(parameters=[ParameterMsg(name='use_sim_time',
                                                                value=true)]))
    (result,) = reply.results
    assert not result.successful and result.reason.startswith(
        'use_sim_time: allowed false only: the ccrl_ros nodes run on wall time'), result
    value = call(rclpy_context, GetParameters, '/learner/get_parameters',
                 GetParameters.Request(names=['use_sim_time'])).values[0]
    assert value.bool_value is False
    # Still on wall time: its tick goes on (the next report of the peers it waits for).
    reports = learner.text.count('waiting for simulator')
    wait_until(lambda: learner.text.count('waiting for simulator') > reports, 30,
               "the learner's next report of its peers", seen=lambda: learner.text)
    declared = call(rclpy_context, ListParameters, '/learner/list_parameters',
                    ListParameters.Request()).result.names
    learner.proc.send_signal(2)
    assert learner.finish(30) and learner.proc.returncode == 0, learner.text
    helped = subprocess.run([PYTHON, '-m', 'ccrl_ros.nodes.learner', '--help'], env=ros_env,
                            cwd=REPO, capture_output=True, text=True, timeout=60).stdout
    listed = set(re.findall(r'^  (\S+) = ', helped, re.M))
    rclpy_own = {'use_sim_time', 'start_type_description_service'}
    assert set(declared) - rclpy_own == listed, set(declared) ^ listed


@pytest.mark.parametrize('name', NODES)
def test_help_prints_the_usage_and_starts_no_node(name, ros_env):
    for flag in ('--help', '-h'):
        out = subprocess.run([PYTHON, '-m', f'ccrl_ros.nodes.{name}', flag, '--ros-args',
                              '-p', 'world:=no_such_world'], env=ros_env, cwd=REPO,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and out.stderr == '', out
        text = out.stdout
        assert text.startswith(f'usage: ros2 run ccrl_ros {name} '), text
        assert f'ros2 run ccrl_ros {name} --ros-args --params-file {PARAMS}' in text, text
        assert '[INFO]' not in text and 'ready' not in text.split('parameters (')[0], text
        declared = re.findall(r'^  (\S+) = ', text, re.M)
        assert len(declared) > 5 and len(set(declared)) == len(declared), declared
        if name not in ('recorder', 'supervisor'):
            assert 'world' in declared
        if name != 'learner':
            assert 'exit_after_session' in declared


def test_session_status_reports_the_episodes_done_as_it_runs(ros_env, rclpy_context,
                                                             tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from ccrl_ros import protocol
    seen: list[tuple[str, int, int]] = []
    watcher = rclpy.create_node('status_watcher', context=rclpy_context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def take(msg) -> None:
        s = protocol.SessionStatus.from_values({kv.key: kv.value for kv in msg.values})
        seen.append((s.state, s.episodes_done, s.episodes))
    watcher.create_subscription(DiagnosticStatus, '/session_status', take, qos)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(watcher)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05)
                                               for _ in iter(stop.is_set, True)])
    spinner.start()
    try:
        params = short_file(tmp_path, 150, record=False)
        # The learner first, its peers once this watcher has its 'waiting' status: so the
        # watcher is matched before the session runs (started last, the learner once ran
        # its 150 episodes before discovery matched the watcher, which saw only 'done').
        learner = node('learner', ros_env, params=params)
        wait_until(lambda: seen, 60, "the learner's first session_status",
                   seen=lambda: learner.text)
        others = [node(n, ros_env, params=params) for n in ('simulator', 'supervisor',
                                                            'advisor')]
        text = learner.finish(180)
        assert learner.proc.returncode == 0, text
        for out in others:
            out.finish(60)
        wait_until(lambda: seen and seen[-1][0] == 'done', 20, "session_status 'done'",
                   seen=lambda: seen)
        # The watcher is destroyed once the graph has let the nodes go: Fast DDS 2.14 once
        # deadlocked deleting its writer while it removed a departing participant (the
        # receive, event and deleting threads waiting on each other, seen with gdb).
        wait_until(lambda: watcher.get_node_names() == ['status_watcher'], 30,
                   'the nodes gone from the graph', fail=False)
    finally:
        stop.set()
        spinner.join()
        executor.shutdown()
        watcher.destroy_node()
    running = [done for state, done, _n in seen if state == 'running']
    assert seen[-1] == ('done', 150, 150), seen
    assert any(0 < done < 150 for done in running), seen  # before: 0 of 150 all through
    assert running == sorted(running), seen
