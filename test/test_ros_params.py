"""Every node refuses bad parameters with a one-line reason and exit code 2, no traceback;
and the packaged parameter file is accepted by every node.
"""
from __future__ import annotations

import importlib.util
import os
import subprocess

import pytest

from conftest import REPO, node_cmd, start, wait_for_text

pytestmark = pytest.mark.ros  # every test here starts ROS processes

pytest.importorskip('rclpy')

PARAMS = os.path.join(REPO, 'config', 'ccrl_nodes.yaml')

# node -> (ros args, text the one-line reason must contain)
BAD = [
    ('simulator', ['-p', 'env.max_steps:=0'], 'env.max_steps'),
    ('simulator', ['-p', 'world:=no_such_world'], 'no_such_world'),
    ('simulator', ['-p', 'robot_marker_period:=-1.0'], 'robot_marker_period'),
    ('learner', ['-p', 'learner.alpha:=1.5'], 'learner.alpha'),
    ('learner', ['-p', 'learner.alpha:=0.0'], '(0, 1]'),
    ('learner', ['-p', 'learner.alpha:=1'], 'write 1.0'),
    ('learner', ['-p', 'method.method:=magic'], 'method.method'),
    ('learner', ['-p', 'advice_timeout:=0.0'], 'advice_timeout'),
    ('advisor', ['-p', 'advisor.tau:=0.0'], 'advisor.tau'),
    ('advisor', ['-p', 'advisor.view:=sideways'], 'advisor.view'),
    ('supervisor', ['-p', 'method.lam:=nan'], 'method.lam'),
    ('supervisor', ['-p', 'method.k:=0'], 'method.k'),
    ('supervisor', ['-p', 'method.omega:=-1.0'], 'method.omega'),
    ('teleop_advisor', ['-p', 'twist_type:=joystick'], 'twist_type'),
    ('teleop_advisor', ['-p', 'timeout:=0.0'], 'timeout'),
    ('learner', ['--params-file', '/nonexistent/params.yaml'], 'params'),
    # A world file has no paper beta: the learner is given one or says so.
    ('learner', ['-p', f"world:={os.path.join(REPO, 'config', 'worlds', 'world_II.yaml')}"],
     'learner.beta'),
    # Several advisors: the node's index must name one of the session's advisors.
    ('advisor', ['-p', 'index:=1'], 'index'),
    ('advisor', ['-p', 'n_advisors:=2', '-p', 'index:=4'], 'index'),
    ('advisor', ['-p', 'n_advisors:=5'], 'n_advisors'),
    ('advisor', ['-p', 'n_advisors:=2', '-p', 'advisor_1.tau:=0.0'], 'advisor_1.tau'),
    ('learner', ['-p', 'n_advisors:=2', '-p', 'method.method:=early'], 'advisors'),
    ('supervisor', ['-p', 'n_advisors:=0'], 'n_advisors'),
]
if importlib.util.find_spec('ccrl_ros.nodes.recorder') is not None:
    BAD.append(('recorder', ['-p', 'close_timeout:=-1.0'], 'close_timeout'))


def test_every_node_refuses_bad_parameters(ros_env):
    procs = []
    for name, args, _needle in BAD:
        cmd = node_cmd(name, '-r', f'__ns:=/bad{len(procs)}', *args)
        procs.append(start(cmd, ros_env))
    for (name, args, needle), proc in zip(BAD, procs):
        # A bound, not a wait (it returns at the exit): all of them start at once, and at
        # load 19 with the ROS tests in two workers one took over 60 s to refuse.
        out, err = proc.communicate(timeout=180)
        text = (out + err).strip()
        assert proc.returncode == 2, (name, args, text)
        assert 'Traceback' not in text, (name, args, text)
        lines = [line for line in err.strip().splitlines() if line.strip()]
        assert len(lines) == 1, (name, args, err)
        assert lines[0].startswith(f'{name}: error:'), lines[0]
        assert needle in lines[0], (name, args, lines[0])


def test_the_learner_gives_world_ii_the_papers_beta_unless_told(rclpy_context):
    """Without learner.beta from the file or a -p, the learner's is the paper's for its world
    (0.7 for world II, as ccrl run and ccrl launch give it); a given one wins."""
    import rclpy
    from rclpy.parameter import Parameter

    from ccrl_ros.nodes import common, learner
    for overrides, want in (({'world': 'II'}, 0.7), ({}, 1.3),
                            ({'world': 'II', 'learner.beta': 1.1}, 1.1)):
        node = rclpy.create_node('learner', context=rclpy_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        try:
            cfg = common.declare_session(node, learner.SECTIONS)
            assert cfg.learner.beta == want, overrides
            assert node.get_parameter('learner.beta').value == want, overrides
        finally:
            node.destroy_node()


def check_descriptors(context) -> None:
    """The parameters carry the config's documentation and ranges (ros2 param describe)."""
    import rclpy
    from rcl_interfaces.srv import DescribeParameters
    from rclpy.executors import SingleThreadedExecutor
    node = rclpy.create_node('describer', context=context)
    try:
        client = node.create_client(DescribeParameters, '/good/supervisor/describe_parameters')
        assert client.wait_for_service(timeout_sec=20)
        future = client.call_async(DescribeParameters.Request(
            names=['method.lam', 'method.k', 'method.method']))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=20)
        executor.shutdown()
        lam, k, method = future.result().descriptors
        assert 'Lambda' in lam.description and lam.additional_constraints.startswith(
            'allowed: a number in (0, 1]; read-only')
        assert lam.read_only and k.read_only and method.read_only
        assert k.integer_range[0].from_value == 1 and k.integer_range[0].to_value == 1000
        assert 'one of autonomous, ccrl, ia, combined' in method.additional_constraints
    finally:
        node.destroy_node()


def test_every_node_accepts_the_packaged_parameter_file(ros_env, rclpy_context, tmp_path):
    names = ['simulator', 'advisor', 'supervisor', 'teleop_advisor', 'learner']
    ready = {'simulator': 'simulator ready', 'advisor': 'ready on',
             'supervisor': 'supervisor ready', 'teleop_advisor': 'teleop advisor ready',
             'learner': 'learner ready'}
    logs = {n: tmp_path / f'{n}.log' for n in names}
    procs = [start(node_cmd(n, '-r', '__ns:=/good', params=PARAMS), ros_env, str(logs[n]))
             for n in names]
    try:
        # A node that refuses the file exits before its ready line; each one says it.
        for name, proc in zip(names, procs):
            wait_for_text(logs[name], ready[name], 90, proc=proc)
        for name, proc in zip(names, procs):
            # The learner may already have run the file's whole session (and exited 0).
            if name != 'learner' or proc.poll() not in (0, None):
                assert proc.poll() is None, (name, logs[name].read_text())
        check_descriptors(rclpy_context)
    finally:
        for proc in procs:
            proc.send_signal(2)
        for name, proc in zip(names, procs):
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            text = logs[name].read_text()
            assert proc.returncode == 0, (name, text)
            assert 'Traceback' not in text, (name, text)
