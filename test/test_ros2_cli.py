"""The same paths with the REAL ``ros2`` clients (ros2cli built from its sources, see
BRIEF.md / docs/ros2.md): skipped unless ``ros2`` is on PATH and finds ccrl_ros
(``ros2 pkg prefix ccrl_ros``). Everything here is also covered, without the real clients,
by test_ros2_run.py and test_ros2_params.py.

* ``ros2 run`` each node in its own process with the installed parameter file, the recorder
  last: every node exits 0, the bag audits conforming;
* ``ros2 param set`` / ``get`` on the running learner: read-only refused with the reason, a
  dynamic one refused with the start-up reason, then set;
* ``ros2 topic echo --once`` late in a session: ``/mode/current`` prints the current decision,
  ``/mode`` an old one (the history, msg_docs/mode.md).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import wait_for_text

ROS2 = shutil.which('ros2') or ''
pytestmark = [pytest.mark.ros,  # every test here starts ROS processes
              pytest.mark.skipif(not ROS2, reason='the real ros2 CLI is not on PATH')]


def cli_env(ros_env: dict) -> dict:
    """The test's domain and loopback, the ros2 install's own ccrl_ros (not the repo's)."""
    env = dict(ros_env)
    env.pop('PYTHONPATH', None)
    env.setdefault('AMENT_PREFIX_PATH', str(Path(ROS2).resolve().parents[1]))
    return env


@pytest.fixture
def env(ros_env):
    env = cli_env(ros_env)
    out = subprocess.run([ROS2, 'pkg', 'prefix', 'ccrl_ros'], env=env, capture_output=True,
                         text=True, timeout=60)
    if out.returncode != 0:
        pytest.skip('ros2 does not find ccrl_ros (install it where ros2 looks)')
    env['CCRL_PARAMS'] = os.path.join(out.stdout.strip(), 'share', 'ccrl_ros', 'config',
                                      'ccrl_nodes.yaml')
    return env


def ros2_run(env: dict, cwd: Path, node: str, *args: str) -> tuple[subprocess.Popen, Path]:
    log = cwd / f'{node}.log'
    proc = subprocess.Popen([ROS2, 'run', 'ccrl_ros', node, '--ros-args', '--params-file',
                             env['CCRL_PARAMS'], *args], env=env, cwd=cwd,
                            stdin=subprocess.DEVNULL, stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, start_new_session=True)
    return proc, log


def wait_text(log: Path, needle: str, timeout: float = 90.0) -> str:
    return wait_for_text(log, needle, timeout)


def ros2(env: dict, *args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """``ros2 ARGS``, its stderr after its stdout (a failed set is reported on stderr)."""
    out = subprocess.run([ROS2, *args], env=env, capture_output=True, text=True,
                         timeout=timeout)
    out.stdout += out.stderr
    return out


def test_ros2_run_recorder_last(env, tmp_path):
    procs = {}
    for node in ('learner', 'simulator', 'supervisor', 'advisor'):
        procs[node] = ros2_run(env, tmp_path, node)
    wait_text(procs['learner'][1], 'waiting for recorder (')
    procs['recorder'] = ros2_run(env, tmp_path, 'recorder')
    for node, (proc, log) in procs.items():
        assert proc.wait(timeout=180) == 0, (node, log.read_text())
    bags = [p for p in tmp_path.iterdir() if p.name.startswith('rosbag2_')]
    assert len(bags) == 1, bags
    out = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'audit', str(bags[0])],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and 'conforms to the algorithm (40 episodes checked)' in \
        out.stdout, out.stdout + out.stderr


def test_ros2_param_set_and_get(env, tmp_path):
    proc, log = ros2_run(env, tmp_path, 'learner', '-p', 'peer_timeout:=300.0', '-p',
                         'readers:=2')
    try:
        wait_text(log, 'learner ready')
        assert 'Integer value is: 2' in ros2(env, 'param', 'get', '/learner', 'readers').stdout
        out = ros2(env, 'param', 'set', '/learner', 'learner.alpha', '5.0')
        assert 'Setting parameter failed: learner.alpha: read-only' in out.stdout, out
        out = ros2(env, 'param', 'set', '/learner', 'advice_timeout', '5')
        assert 'Setting parameter failed: advice_timeout: got 5 (an integer)' in out.stdout
        assert 'Set parameter successful' in ros2(env, 'param', 'set', '/learner',
                                                  'advice_timeout', '7.5').stdout
        assert 'Double value is: 7.5' in ros2(env, 'param', 'get', '/learner',
                                              'advice_timeout').stdout
        assert 'Double value is: 1.0' in ros2(env, 'param', 'get', '/learner',
                                              'learner.alpha').stdout
        out = ros2(env, 'param', 'set', '/learner', 'use_sim_time', 'true')
        assert 'Setting parameter failed: use_sim_time: allowed false only' in out.stdout, out
        assert 'Boolean value is: False' in ros2(env, 'param', 'get', '/learner',
                                                 'use_sim_time').stdout
    finally:
        os.killpg(proc.pid, signal.SIGINT)   # Ctrl-C: ros2 run does not forward signals
        assert proc.wait(timeout=30) == 0, log.read_text()


def test_ros2_run_help_prints_the_usage_and_starts_no_node(env, tmp_path):
    for node in ('learner', 'recorder', 'teleop_advisor'):
        out = subprocess.run([ROS2, 'run', 'ccrl_ros', node, '--help'], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and out.stderr == '', out
        assert out.stdout.startswith(f'usage: ros2 run ccrl_ros {node} '), out.stdout
        assert f'--params-file {env["CCRL_PARAMS"]}' in out.stdout, out.stdout
        assert '[INFO]' not in out.stdout
    assert list(tmp_path.iterdir()) == []  # no recorder started: no bag


def test_ros2_topic_echo_late_in_a_session(env, tmp_path):
    args = ('-p', 'episodes:=100000', '-p', 'record:=false', '-p', 'log_every:=100')
    procs = {node: ros2_run(env, tmp_path, node, *args)
             for node in ('simulator', 'supervisor', 'advisor', 'learner')}
    try:
        wait_text(procs['learner'][1], 'episode 1000/100000', 240)

        def episode(topic: str) -> int:
            out = ros2(env, 'topic', 'echo', '--once', topic, timeout=60).stdout
            lines = out.splitlines()
            i = lines.index('- key: episode')
            return int(lines[i + 1].split(':', 1)[1].strip().strip("'"))
        old = episode('/mode')
        # What the learner had logged before the echo starts: the session runs on while it
        # does (read after it, the log was ahead of the latched sample: 1400 against 1376).
        text = procs['learner'][1].read_text()
        done = max(int(line.split('episode ')[1].split('/')[0]) for line in text.splitlines()
                   if '/100000:' in line)
        current = episode('/mode/current')
        assert current >= done >= 1000, (current, done)
        assert old < current, (old, current)
    finally:
        for proc, _log in procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for node, (proc, log) in procs.items():
            assert proc.wait(timeout=60) == 0, (node, log.read_text())
