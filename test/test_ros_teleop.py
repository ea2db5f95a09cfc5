"""The teleop advisor answers request_advice from Twist / TwistStamped commands of a person.

A real teleop_advisor process; this test plays both the learner (a request_advice client) and
the teleop station (a cmd_vel publisher) from an rclpy node of its own.
"""
from __future__ import annotations

import time

import pytest

from conftest import node_cmd, start

pytest.importorskip('rclpy')

from ccrl_ros.core.world import load_world  # noqa: E402
from ccrl_ros.nodes.teleop_advisor import twist_to_move  # noqa: E402


def test_twist_to_move_maps_the_dominant_linear_axis():
    assert twist_to_move(0.5, 0.1, -0.2, 0.05) == 0
    assert twist_to_move(-0.5, 0.1, -0.2, 0.05) == 1
    assert twist_to_move(0.0, 0.3, 0.0, 0.05) == 2
    assert twist_to_move(0.1, -0.3, 0.0, 0.05) == 3
    assert twist_to_move(0.0, 0.0, 2.0, 0.05) == 4
    assert twist_to_move(0.0, 0.1, -2.0, 0.05) == 5
    assert twist_to_move(0.01, 0.0, -0.02, 0.05) is None
    assert twist_to_move(float('nan'), 0.0, 1.0, 0.05) == 4
    assert twist_to_move(0.5, -0.5, 0.0, 0.05) == 0  # a tie goes to the earlier axis


def test_teleop_advisor_serves_requests_from_cmd_vel(tmp_path, ros_env, rclpy_context):
    import rclpy
    from geometry_msgs.msg import Twist, TwistStamped
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    log = tmp_path / 'teleop.log'
    proc = start(node_cmd('teleop_advisor', '-r', '__ns:=/t', '-p', 'timeout:=2.0',
                          '-p', 'twist_type:=both'), ros_env, str(log))
    node = rclpy.create_node('station', namespace='/t', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    try:
        client = node.create_client(SetParameters, 'request_advice')
        twist = node.create_publisher(Twist, 'cmd_vel', 10)
        stamped = node.create_publisher(TwistStamped, 'cmd_vel_stamped', 10)

        def spin_until(cond, timeout: float) -> bool:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if cond():
                    return True
                executor.spin_once(timeout_sec=0.02)
            return cond()

        assert spin_until(lambda: client.service_is_ready() and twist.get_subscription_count()
                          and stamped.get_subscription_count(), 30), log.read_text()
        world = load_world('I')
        rid = [100]

        def ask(cell=None):
            rid[0] += 1
            x, y, z = world.start if cell is None else cell
            request = SetParameters.Request(parameters=[
                Parameter(k, value=v).to_parameter_msg() for k, v in
                (('episode', 1), ('step', rid[0]), ('x', x), ('y', y), ('z', z),
                 ('requester', 'test'), ('request_id', rid[0]))])
            return client.call_async(request), rid[0]

        def answer_with(publish, delay: float = 0.3):
            future, r = ask()
            t_end = time.monotonic() + delay
            spin_until(lambda: time.monotonic() > t_end, delay + 1)
            publish()
            assert spin_until(future.done, 5), log.read_text()
            res = future.result().results[0]
            return res.successful, res.reason, r

        def lin(x=0.0, y=0.0, z=0.0):
            t = Twist()
            t.linear.x, t.linear.y, t.linear.z = x, y, z
            return t

        ok, reason, r = answer_with(lambda: twist.publish(lin(y=-0.5)))
        assert ok and reason == f'request_id={r} action=3'
        ok, reason, r = answer_with(lambda: twist.publish(lin(x=-1.0, z=0.2)))
        assert ok and reason == f'request_id={r} action=1'

        def stamped_up():
            m = TwistStamped()
            m.header.stamp = node.get_clock().now().to_msg()
            m.twist.linear.z = 1.0
            stamped.publish(m)
        ok, reason, r = answer_with(stamped_up)
        assert ok and reason == f'request_id={r} action=4'

        # The keyboard's stop key: a zero command is "no advice", at once.
        ok, reason, r = answer_with(lambda: twist.publish(lin()))
        assert not ok and reason.startswith(f'request_id={r} no advice') and 'zero' in reason

        # A command sent before the request is stale: the request times out (2 s).
        twist.publish(lin(x=1.0))
        spin_until(lambda: False, 0.3)
        t0 = time.monotonic()
        future, r = ask()
        assert spin_until(future.done, 6)
        waited = time.monotonic() - t0
        res = future.result().results[0]
        assert not res.successful and 'no command within 2 s' in res.reason, res.reason
        assert 1.5 < waited < 4.0, waited

        # A stamped command stamped before the request does not answer it either.
        old = node.get_clock().now().to_msg()
        spin_until(lambda: False, 0.1)

        def stale_stamped():
            m = TwistStamped()
            m.header.stamp = old
            m.twist.linear.x = 1.0
            stamped.publish(m)
        future, r = ask()
        spin_until(lambda: False, 0.2)
        stale_stamped()
        assert spin_until(future.done, 6)
        assert not future.result().results[0].successful

        # Asked again (the learner gave up on the first): the command answers the newest.
        first, r1 = ask()
        spin_until(lambda: False, 0.2)
        second, r2 = ask()
        assert spin_until(first.done, 5)
        res = first.result().results[0]
        assert not res.successful and f'superseded by request {r2}' in res.reason
        spin_until(lambda: False, 0.2)
        twist.publish(lin(z=-1.0))
        assert spin_until(second.done, 5)
        assert second.result().results[0].reason == f'request_id={r2} action=5'

        # A malformed request gets a failure reply, and the node lives on.
        future, r = ask(cell=(99, 0, 0))
        assert spin_until(future.done, 5)
        res = future.result().results[0]
        assert not res.successful and 'outside the grid' in res.reason
        ok, reason, r = answer_with(lambda: twist.publish(lin(x=0.7)))
        assert ok and reason == f'request_id={r} action=0'
        assert proc.poll() is None
    finally:
        node.destroy_node()
        executor.shutdown()
        proc.send_signal(2)
        try:
            proc.wait(timeout=10)
        except Exception:  # noqa: BLE001 - the fixture kills what is left
            proc.kill()
    text = log.read_text()
    # The operator is told what the robot sees.
    delta = ', '.join(f'{g - c:+d} {a}' for g, c, a in zip(world.goal, world.start, 'xyz'))
    assert f'robot at {list(world.start)}' in text
    assert f'goal {list(world.goal)} is {delta}' in text
    assert 'forward(+x)' in text and 'Traceback' not in text
    assert proc.returncode == 0
