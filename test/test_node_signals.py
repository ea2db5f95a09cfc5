"""A node's main run inside another program leaves that program's signal handlers as it
found them; run as the process's own main it ignores its signals once done.

The leak this guards against: run_node and the recorder set SIGINT to SIG_IGN at their end
(right for the process's own main, which is exiting), also when run in-process; a child
inherits SIG_IGN across exec, so every ``ccrl launch`` that process started afterwards would
ignore Ctrl-C. The same inherited SIG_IGN, from a pytest started as a shell's background job,
is what failed three Ctrl-C tests in earlier runs; ``ccrl launch`` (and ``ccrl study``,
test_ros_study) now take SIGINT whatever they inherit. Run in a Python of its own so that its
rclpy stays out of pytest.
"""
from __future__ import annotations

import json
import signal
import subprocess

import pytest
import yaml

from conftest import PYTHON, REPO, Output, session_dir, wait_for_episodes, wait_for_exit

pytestmark = pytest.mark.ros

SCRIPT = r'''
import json, signal, subprocess, sys
from ccrl_ros.errors import ConfigError
from ccrl_ros.nodes import common, recorder

NAMES = {id(signal.default_int_handler): 'default_int_handler', id(signal.SIG_DFL): 'SIG_DFL',
         id(signal.SIG_IGN): 'SIG_IGN'}
CHILD = ('import json, signal; print(json.dumps([signal.getsignal(signal.SIGINT) is '
         'signal.default_int_handler, sorted(signal.pthread_sigmask(signal.SIG_BLOCK, []))]))')


def name(sig):
    handler = signal.getsignal(sig)
    return NAMES.get(id(handler), repr(handler))


def state():
    """This process's SIGINT/SIGTERM/SIGHUP handlers, and what a child it starts finds."""
    child = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True,
                           check=True).stdout
    return {'int': name(signal.SIGINT), 'term': name(signal.SIGTERM),
            'hup': name(signal.SIGHUP), 'child': json.loads(child)}


during = []


def refused():
    # Called once the main has taken the signals: what the node runs with.
    during.append({'int': name(signal.SIGINT), 'term': name(signal.SIGTERM),
                   'blocked': sorted(signal.pthread_sigmask(signal.SIG_BLOCK, []))})
    raise ConfigError('world', 'refused by the test')


out = {'before': state()}
out['run_node_code'] = common.run_node('simulator', refused, ['simulator'])
out['run_node'] = state()
out['recorder_code'] = recorder.main(['recorder', '--ros-args', '-p', 'flush_period:=0.0'])
out['recorder'] = state()
# A parent that left SIGINT ignored and SIGINT and SIGTERM blocked (both are inherited across
# exec): the node still stops on them while it runs, and gets them back as they were.
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGINT, signal.SIGTERM])
out['deaf_code'] = common.run_node('simulator', refused, ['simulator'])
out['deaf_after'] = [name(signal.SIGINT), sorted(signal.pthread_sigmask(signal.SIG_BLOCK, []))]
out['during'] = list(during)
signal.signal(signal.SIGINT, signal.default_int_handler)
signal.pthread_sigmask(signal.SIG_SETMASK, [])
sys.argv = ['simulator']
out['own_code'] = common.run_node('simulator', refused)
out['own'] = state()
print(json.dumps(out))
'''


def test_a_node_main_run_in_process_puts_the_handlers_back(ros_env):
    done = subprocess.run([PYTHON, '-c', SCRIPT], env=ros_env, cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    fresh = {'int': 'default_int_handler', 'term': 'SIG_DFL', 'hup': 'SIG_DFL',
             'child': [True, []]}
    assert out['before'] == fresh
    # Both refused the configuration after rclpy.init, inside the main's try: the end of
    # the main ran (exit 2, the refused-configuration code).
    assert out['run_node_code'] == 2 and out['recorder_code'] == 2, done.stderr
    assert out['run_node'] == fresh, 'run_node left the handlers changed'
    assert out['recorder'] == fresh, 'the recorder left the handlers changed'
    # Taken: the node's own handler on both, none blocked, also under a deaf parent; then
    # that parent's state back (SIG_IGN, SIGINT and SIGTERM blocked).
    assert out['deaf_code'] == 2
    assert len(out['during']) == 2
    for seen in out['during']:
        assert '_on_signal' in seen['int'] and '_on_signal' in seen['term'], seen
        assert seen['blocked'] == [], seen
    assert out['deaf_after'] == ['SIG_IGN', [2, 15]]
    # The process's own main (no args: its own command line) is exiting: it ignores SIGINT
    # and SIGTERM, so a signal in the interpreter's teardown cannot change its exit code.
    assert out['own_code'] == 2
    assert out['own']['int'] == out['own']['term'] == 'SIG_IGN'


# Execs its arguments with SIGINT ignored and SIGINT and SIGTERM blocked: a deaf parent's
# state, which exec passes on.
DEAF = ('import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); '
        'signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGINT, signal.SIGTERM]); '
        'os.execv(sys.executable, [sys.executable] + sys.argv[1:])')


def test_ccrl_launch_from_a_deaf_parent_still_stops_on_ctrl_c(tmp_path, ros_env):
    """Python leaves an inherited SIG_IGN in place, so such a launch once ran on through the
    Ctrl-C (test_ros_system's, test_ros_fleet's and test_ros_study's in a shared worker)."""
    system = {'session': {'world': 'I', 'episodes': 100000, 'seed': 1,
                          'method': {'method': 'autonomous'}},
              'out_dir': str(tmp_path / 'runs'), 'record': False}
    path = tmp_path / 'system.yaml'
    path.write_text(yaml.safe_dump(system))
    out = Output(subprocess.Popen(
        [PYTHON, '-c', DEAF, '-m', 'ccrl_ros.cli', 'launch', str(path), '--domain-id',
         ros_env['ROS_DOMAIN_ID']], env=ros_env, cwd=REPO, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True))
    out.wait_for('session running', timeout=120)
    wait_for_episodes(session_dir(tmp_path) / 'checkpoint.bin', 1)
    out.proc.send_signal(signal.SIGINT)
    text = out.finish(timeout=60)
    assert out.proc.returncode == 130, text
    assert 'interrupted, stopping the nodes' in text
    assert wait_for_exit(ros_env['CCRL_TEST_TOKEN']) == []
