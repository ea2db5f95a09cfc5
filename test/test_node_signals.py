"""A node's main run inside another program leaves that program's signal handlers as it
found them; run as the process's own main it ignores its signals once done.

The leak this guards against: run_node and the recorder set SIGINT to SIG_IGN at their end
(right for the process's own main, which is exiting), also when a test ran them in-process; a
child inherits SIG_IGN across exec, so every ``ccrl launch`` that process started afterwards
ignored Ctrl-C (three Ctrl-C tests failed in one pytest run of both kinds of test). The
suite's guard (conftest ``_signals_left_as_found``) catches a test that leaks; this file
checks the library itself, in a Python of its own so that its rclpy stays out of pytest.
"""
from __future__ import annotations

import json
import subprocess

import pytest

from conftest import PYTHON, REPO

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


def refused():
    raise ConfigError('world', 'refused by the test')


out = {'before': state()}
out['run_node_code'] = common.run_node('simulator', refused, ['simulator'])
out['run_node'] = state()
out['recorder_code'] = recorder.main(['recorder', '--ros-args', '-p', 'flush_period:=0.0'])
out['recorder'] = state()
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
    # The process's own main (no args: its own command line) is exiting: it ignores SIGINT
    # and SIGTERM, so a signal in the interpreter's teardown cannot change its exit code.
    assert out['own_code'] == 2
    assert out['own']['int'] == out['own']['term'] == 'SIG_IGN'
