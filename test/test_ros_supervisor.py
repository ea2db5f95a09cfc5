"""The supervisor node decides each episode's mode from the summaries exactly as the core
Supervisor does, refuses out-of-order summaries, and reports itself through self_test and
/diagnostics (including a learner configured differently).
"""
from __future__ import annotations

import pytest
import yaml

from conftest import node_cmd, start, wait_until

pytest.importorskip('rclpy')

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.selftests import Supervisor

pytestmark = pytest.mark.ros  # every test here starts ROS processes


def test_supervisor_node_follows_the_core(tmp_path, ros_env, rclpy_context):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from diagnostic_msgs.srv import SelfTest
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from ccrl_ros.nodes import common

    log = tmp_path / 'supervisor.log'
    proc = start(node_cmd('supervisor', '-r', '__ns:=/s', '-p', 'episodes:=12', '-p',
                          'method.k:=2', '-p', 'method.omega:=0.0'), ros_env, str(log))
    node = rclpy.create_node('judge', namespace='/s', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    modes: list[dict] = []
    diags: list = []
    node.create_subscription(DiagnosticStatus, 'mode',
                             lambda m: modes.append(common.kv_dict(m.values)), common.DECISIONS)
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, common.DIAGNOSTICS)
    summary = node.create_publisher(DiagnosticStatus, 'episode_summary', common.LOCKSTEP)
    config = node.create_publisher(String, 'session_config', common.LATCHED)
    client = node.create_client(SelfTest, 'self_test')

    def spin_until(cond, timeout: float = 20.0) -> bool:
        """The suite's one wait, spinning the judge's executor between looks."""
        return bool(wait_until(cond, timeout, 'the supervisor', every=0.02, fail=False,
                               step=lambda s: executor.spin_once(timeout_sec=s)))

    def send(episode: int, steps: int, reached: bool, helped: int) -> None:
        summary.publish(DiagnosticStatus(values=[
            KeyValue(key='episode', value=str(episode)), KeyValue(key='steps', value=str(steps)),
            KeyValue(key='reached', value='true' if reached else 'false'),
            KeyValue(key='helped', value=str(helped))]))

    def self_test():
        future = client.call_async(SelfTest.Request())
        assert spin_until(future.done)
        return future.result()

    try:
        assert spin_until(lambda: modes and summary.get_subscription_count()
                          and client.service_is_ready()), log.read_text()
        cfg = SessionConfig.from_mapping({'episodes': 12, 'method': {'k': 2, 'omega': 0.0}})
        core = Supervisor(cfg.method, cfg.env.max_steps)
        # No improvement after the warm-up (IR 0): episode 5 is guided; it takes longer than
        # the mean of the last K: a mislead, and with Omega 0 advice is refused from 6 on.
        results = [(100, True, 0), (101, True, 0), (100, True, 0), (101, True, 0),
                   (150, True, 40), (200, False, 0), (90, True, 0), (80, True, 0),
                   (50, True, 0), (45, True, 0), (44, True, 0), (40, True, 0)]
        for n, (steps, reached, helped) in enumerate(results, start=1):
            expected = core.decide()
            assert spin_until(lambda: len(modes) >= n), (n, modes)
            got = modes[n - 1]
            assert int(got['episode']) == n == expected.episode
            assert int(got['mode']) == expected.mode, (n, got, expected)
            assert int(got['ml']) == expected.ml
            assert got['ir'] == repr(expected.ir)
            if n == 6:
                send(9, 10, True, 0)  # out of order: refused, nothing changes
            core.record(steps, reached, helped)
            send(n, steps, reached, helped)
        assert spin_until(lambda: any('session over' in s.message for d in diags
                                      for s in d.status))
        final = [s for d in diags for s in d.status if 'session over' in s.message][-1]
        assert int(common.kv_dict(final.values)['rejected_at']) == core.rejected_at
        assert core.rejected_at  # omega 0: the first mislead refuses advice
        reply = self_test()
        assert reply.passed == b'\x00'  # the out-of-order summary was refused and counted
        values = common.kv_dict(reply.status[0].values)
        assert values['no refused summaries'] == 'false'
        assert values['same session as the learner'] == 'true'

        config.publish(String(data=yaml.safe_dump(cfg.replace(episodes=13).to_mapping())))
        assert spin_until(lambda: any('differs in episodes' in s.message for d in diags
                                      for s in d.status)), log.read_text()
        values = common.kv_dict(self_test().status[0].values)
        assert values['same session as the learner'] == 'false'
        assert proc.poll() is None
    finally:
        node.destroy_node()
        executor.shutdown()
        proc.send_signal(2)
        proc.wait(timeout=10)
    assert proc.returncode == 0 and 'Traceback' not in log.read_text()
