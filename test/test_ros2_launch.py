"""launch/ccrl.launch.py under the real ``ros2 launch`` (launch, launch_ros, ros2cli).

These need the ROS 2 command-line clients, which no registry this project reaches carries:
they skip when ``ros2`` is not on PATH or does not know ccrl_ros (build them with
/work/shared/tools/ros2-clients.sh, see docs/ros2.md). The launch file and the parameter file
are the checkout's; the node code too (PYTHONPATH of ros_env); the executables are the
installed ``lib/ccrl_ros`` wrappers. test/test_launch_file.py checks the same decisions
everywhere, with stand-ins of launch.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, processes_with_token, wait_for_text, wait_until

pytestmark = pytest.mark.ros  # every test here starts ROS processes

LAUNCH_FILE = os.path.join(REPO, 'launch', 'ccrl.launch.py')
SHIPPED = os.path.join(REPO, 'config', 'ccrl_nodes.yaml')


@pytest.fixture
def ros2(ros_env):
    exe = shutil.which('ros2', path=ros_env.get('PATH'))
    if exe is None:
        pytest.skip('the ros2 CLI is not on PATH (see docs/ros2.md to build it)')
    probe = subprocess.run([exe, 'pkg', 'prefix', 'ccrl_ros'], env=ros_env,
                           capture_output=True, text=True, timeout=60)
    if probe.returncode != 0:
        pytest.skip(f'ros2 does not know ccrl_ros: {probe.stderr.strip()[:200]}')
    return exe


def launch(ros2: str, env: dict, cwd: Path, log: Path, *args: str) -> subprocess.Popen:
    env = dict(env, ROS_LOG_DIR=str(cwd / 'ros_log'))
    return subprocess.Popen([ros2, 'launch', LAUNCH_FILE, *args], env=env, cwd=cwd,
                            stdin=subprocess.DEVNULL, stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, start_new_session=True)


def wait_exit(proc: subprocess.Popen, timeout: float, log: Path) -> int:
    """ros2 launch's exit code; if it is still running after ``timeout`` s, it is stopped
    (SIGINT) and the wait's WaitTimeout shows the end of its log."""
    try:
        wait_until(lambda: proc.poll() is not None, timeout, 'ros2 launch to exit',
                   seen=lambda: log.read_text()[-3000:], every=0.1)
    except AssertionError:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        raise
    return proc.returncode


def launched_node_pid(token: str, name: str) -> int:
    """The pid of the node ``name`` ros2 launch started (``-r __node:=<name>``)."""
    for pid in processes_with_token(token):
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as fh:
                cmd = fh.read().split(b'\0')
        except OSError:
            continue
        if f'__node:={name}'.encode() in cmd and any(b'python' in c for c in cmd[:1]):
            return pid
    raise AssertionError(f'no process of node {name}')


def long_session(tmp_path: Path, episodes: int = 3000) -> str:
    path = tmp_path / 'long.yaml'
    path.write_text(Path(SHIPPED).read_text().replace('episodes: 40', f'episodes: {episodes}')
                    .replace('log_every: 25', 'log_every: 1'))  # 'episode 1/...' is logged
    return str(path)


def test_a_session_with_two_advisors_and_the_shipped_file(ros2, ros_env, tmp_path):
    log = tmp_path / 'launch.log'
    proc = launch(ros2, ros_env, tmp_path, log, f'params_file:={SHIPPED}', 'advisors:=2',
                  'bag_path:=bag')
    rc = wait_exit(proc, 180, log)
    text = log.read_text()
    assert rc == 0, text[-3000:]
    assert 'advisor 1 ready on advisor_1/request_advice' in text, text[-3000:]
    assert '2 advisors' in text  # the supervisor's ready line: every node has n_advisors 2
    assert text.count('process has finished cleanly') == 6, text[-3000:]
    assert 'deprecated' not in text and 'Traceback' not in text
    audit = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'audit', str(tmp_path / 'bag')],
                           capture_output=True, text=True, env=ros_env, cwd=REPO, timeout=300)
    assert audit.returncode == 0 and 'conforms to the algorithm (40 episodes' in audit.stdout, (
        audit.stdout + audit.stderr)


def test_an_existing_bag_folder_is_refused_before_any_node(ros2, ros_env, tmp_path):
    (tmp_path / 'ccrl_bag').mkdir()
    (tmp_path / 'ccrl_bag' / 'metadata.yaml').write_text('old recording\n')
    log = tmp_path / 'launch.log'
    rc = wait_exit(launch(ros2, ros_env, tmp_path, log, 'bag_path:=ccrl_bag'), 60, log)
    text = log.read_text()
    assert rc == 1, text
    errors = [line for line in text.splitlines() if '[ERROR]' in line]
    assert errors == ['[ERROR] [launch]: Caught exception in launch (see debug for traceback): '
                      f'ccrl.launch.py: bag_path: {str(tmp_path / "ccrl_bag")!r} exists and is '
                      'not empty (a recording is never overwritten): give another bag_path:=, '
                      'or none for a new time-stamped folder'], text
    assert 'process started' not in text
    assert (tmp_path / 'ccrl_bag' / 'metadata.yaml').read_text() == 'old recording\n'


@pytest.mark.parametrize('node, sig, expect', [
    ('recorder', signal.SIGKILL, 'required node recorder was killed by SIGKILL mid-session'),
    ('supervisor', signal.SIGKILL, 'required node supervisor was killed by SIGKILL'),
    ('advisor', signal.SIGTERM, 'required node advisor exited (code 0) and the learner has '
     'not finished 2 s later'),
])
def test_a_node_lost_mid_session_ends_the_launch_with_exit_1(
        ros2, ros_env, tmp_path, node, sig, expect):
    log = tmp_path / 'launch.log'
    proc = launch(ros2, ros_env, tmp_path, log, f'params_file:={long_session(tmp_path)}',
                  'end_grace:=2', 'bag_path:=bag')
    wait_for_text(log, 'episode 1/3000', 120)  # mid-session: an episode is done
    os.kill(launched_node_pid(ros_env['CCRL_TEST_TOKEN'], node), sig)
    t0 = time.monotonic()
    rc = wait_exit(proc, 60, log)
    took = time.monotonic() - t0
    text = log.read_text()
    assert rc == 1, text[-3000:]
    assert expect in text, text[-3000:]
    assert 'Caught exception in launch' in text
    # Every other node was stopped, and the recorder (if alive) closed its bag.
    assert not processes_with_token(ros_env['CCRL_TEST_TOKEN']), text[-2000:]
    if node != 'recorder':
        assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    else:  # the one line names the bag left without metadata and how to recover it
        bag = tmp_path / 'bag'
        assert f'its bag {bag} was left without metadata.yaml: ccrl bag-repair {bag}' in text
    assert took < 40, took


def test_ctrl_c_the_launch_does_not_see_ends_it_without_a_false_report(ros2, ros_env, tmp_path):
    """SIGINT to every node but not to the launch (a launch started in the background from a
    shell script ignores SIGINT): no node is said to have finished before the learner."""
    log = tmp_path / 'launch.log'
    proc = launch(ros2, ros_env, tmp_path, log, f'params_file:={long_session(tmp_path)}',
                  'bag_path:=bag')
    wait_for_text(log, 'session started', 90)
    text = log.read_text()
    assert 'start in a terminal' not in text and 'ros2 run' not in text, text  # launched_by
    token = ros_env['CCRL_TEST_TOKEN']
    for name in ('advisor', 'supervisor', 'simulator', 'learner', 'recorder'):
        os.kill(launched_node_pid(token, name), signal.SIGINT)
    rc = wait_exit(proc, 60, log)
    text = log.read_text()
    assert rc == 0, text[-3000:]
    assert 'before the learner' not in text and 'Caught exception' not in text, text[-3000:]
    assert text.count('process has finished cleanly') == 5, text[-3000:]
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
