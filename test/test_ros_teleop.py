"""The teleop advisor answers request_advice from Twist / TwistStamped commands of a person.

A real teleop_advisor process; this test plays both the learner (a request_advice client) and
the teleop station (a cmd_vel publisher) from an rclpy node of its own.
"""
from __future__ import annotations

import time
from typing import Any

import pytest

from conftest import node_cmd, start, wait_until

pytest.importorskip('rclpy')

from ccrl_ros.core.world import load_world
from ccrl_ros.nodes.teleop_advisor import twist_to_move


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


@pytest.mark.ros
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
        from std_msgs.msg import String

        from ccrl_ros import protocol
        from ccrl_ros.nodes.common import LATCHED
        client = node.create_client(SetParameters, 'request_advice')
        twist = node.create_publisher(Twist, 'cmd_vel', 10)
        stamped = node.create_publisher(TwistStamped, 'cmd_vel_stamped', 10)
        prompts: list[str] = []
        node.create_subscription(String, protocol.ADVICE_PROMPT,
                                 lambda msg: prompts.append(msg.data), LATCHED)

        def spin_until(cond, timeout: float) -> bool:
            """The suite's one wait, spinning this test's executor between looks."""
            return bool(wait_until(cond, timeout, 'the teleop advisor', every=0.02,
                                   fail=False, step=lambda s: executor.spin_once(timeout_sec=s)))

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

        def answer_with(publish):
            # As a person does: the command once the prompt shows the request (the node
            # queues a request before it prompts, so the command cannot come too early, which
            # a fixed delay could not promise on a loaded machine).
            future, r = ask()
            assert spin_until(lambda: any(f'request {r} from' in p for p in prompts), 15), \
                log.read_text()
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


# --- what the person sees -------------------------------------------------------------------


def test_the_view_text_follows_the_sessions_view():
    from ccrl_ros.nodes.teleop_advisor import describe_view, prompt_text
    world = load_world('I')
    trans = world.compile(__import__('ccrl_ros.config', fromlist=['EnvConfig']).EnvConfig())
    inside = next(c for c in ((x, y, z) for x in range(10) for y in range(10) for z in range(10))
                  if world.in_view(c) and c not in world.obstacles)
    outside = world.start
    assert not world.in_view(outside)
    for cell in (inside, outside):
        full = describe_view(world, trans, world.index(cell), 'full')
        assert 'field of view' not in full and full.startswith(f'robot at {list(cell)}; goal')
    assert "(inside the advisor's field of view)" in describe_view(
        world, trans, world.index(inside), 'limited')
    assert "(outside the advisor's field of view)" in describe_view(
        world, trans, world.index(outside), 'limited')
    block = prompt_text({'request_id': 5, 'requester': '/ccrl/learner', 'episode': 2,
                         'step': 3, 'state': world.index(outside)}, world, trans, 'full', 30)
    assert 'ADVICE WANTED: request 5 from /ccrl/learner (episode 2, step 3)' in block
    assert 'field of view' not in block and 'answer within 30 s' in block
    for key, move in (('i', 'forward (+x)'), (',', 'backward (-x)'), ('J', 'left (+y)'),
                      ('L', 'right (-y)'), ('t', 'up (+z)'), ('b', 'down (-z)')):
        assert f'{key:<2}{move}' in block, block
    assert 'k   no advice' in block


class Terminal:
    """A pseudo-terminal: the slave is a process's controlling terminal, as a terminal
    window's is; ``read`` takes what was written to it."""

    def __init__(self) -> None:
        import pty
        self.master, self.slave = pty.openpty()
        self.seen = b''

    def controlling(self):
        """preexec_fn making the slave the child's controlling terminal (a session leader
        opening a terminal acquires it, as a shell in a terminal window has it)."""
        import os
        name = os.ttyname(self.slave)

        def make() -> None:
            os.setsid()
            os.close(os.open(name, os.O_RDWR))
        return make

    def read(self, timeout: float = 0.0) -> str:
        import os
        import select
        deadline = time.monotonic() + timeout
        while True:
            ready, _, _ = select.select([self.master], [], [], max(0.0, min(
                0.05, deadline - time.monotonic())))
            if ready:
                try:
                    self.seen += os.read(self.master, 65536)
                except OSError:
                    break
                continue
            if time.monotonic() >= deadline:
                break
        return self.seen.decode('utf-8', 'replace')

    def close(self) -> None:
        import os
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


class Station:
    """The test's own node: the learner's request_advice client, the teleop station's
    publisher, and what an operator's RViz / topic echo would see."""

    def __init__(self, context, namespace: str = '/t') -> None:
        from geometry_msgs.msg import Twist
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from visualization_msgs.msg import Marker

        from ccrl_ros.nodes import common
        import rclpy
        self.node = rclpy.create_node('station', namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.client = self.node.create_client(SetParameters, 'request_advice')
        self.twist = self.node.create_publisher(Twist, 'cmd_vel', 10)
        self.texts: list[str] = []
        self.markers: list = []
        self.node.create_subscription(String, 'advice_prompt',
                                      self._on_text, common.LATCHED)
        self.node.create_subscription(Marker, 'advice_prompt_marker', self.markers.append,
                                      common.LATCHED)
        self.rid = 100

    def _on_text(self, msg: Any) -> None:
        self.texts.append(msg.data)

    def spin_until(self, cond, timeout: float) -> bool:
        """The suite's one wait, spinning this asker's executor between looks."""
        return bool(wait_until(cond, timeout, 'the teleop advisor', every=0.02, fail=False,
                               step=lambda s: self.executor.spin_once(timeout_sec=s)))

    def ask(self, cell):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        self.rid += 1
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in
            (('episode', 1), ('step', self.rid), ('x', cell[0]), ('y', cell[1]),
             ('z', cell[2]), ('requester', 'test'), ('request_id', self.rid))])
        return self.client.call_async(request), self.rid

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()


def stop(proc, timeout: float = 10.0) -> int:
    proc.send_signal(2)
    try:
        return proc.wait(timeout=timeout)
    except Exception:  # noqa: BLE001 - the fixture kills what is left
        proc.kill()
        return -9


@pytest.mark.ros
def test_the_operator_sees_the_request_on_the_terminal_and_the_topics(
        tmp_path, ros_env, rclpy_context):
    """prompt_terminal auto: the node's controlling terminal (a pty here, as a terminal
    window) while its stdin is a pipe and its stdout another pty, as under ros2 launch
    (output=screen, emulate_tty); advice_prompt and advice_prompt_marker."""
    import subprocess

    from geometry_msgs.msg import Twist
    from visualization_msgs.msg import Marker

    from conftest import REPO
    world = load_world('I')
    term, launch_pty = Terminal(), Terminal()
    log = tmp_path / 'teleop.log'  # the rcutils log goes to stderr
    proc = subprocess.Popen(
        node_cmd('teleop_advisor', '-r', '__ns:=/t', '-p', 'timeout:=3.0',
                 '-p', 'advisor.view:=limited'),
        env=ros_env, cwd=REPO, stdin=subprocess.PIPE, stdout=launch_pty.slave,
        stderr=open(log, 'w'), preexec_fn=term.controlling())
    st = Station(rclpy_context)
    try:
        assert st.spin_until(lambda: st.client.service_is_ready()
                             and st.twist.get_subscription_count()
                             and 'no request waiting' in st.texts, 30), log.read_text()
        # 1: answered. The prompt: bell, block and countdown on the terminal; the text and a
        # marker above the robot on the topics.
        future, r = st.ask(world.start)
        assert st.spin_until(lambda: any(f'ADVICE WANTED: request {r}' in t
                                         for t in st.texts), 5), st.texts
        text = next(t for t in st.texts if f'ADVICE WANTED: request {r}' in t)
        assert "(outside the advisor's field of view)" in text
        assert text.endswith('time left: 3 s'), text
        assert st.spin_until(lambda: st.markers and st.markers[-1].action == Marker.ADD, 5)
        m = st.markers[-1]
        assert m.type == Marker.TEXT_VIEW_FACING and m.header.frame_id == 'grid'
        assert (m.pose.position.x, m.pose.position.y) == (world.start[0] + 0.5,
                                                          world.start[1] + 0.5)
        assert m.pose.position.z > world.start[2] + 1 and f'request {r}' in m.text
        assert m.lifetime.sec >= 3
        screen = term.read(1.0)
        assert '\a' in screen and f'ADVICE WANTED: request {r}' in screen, screen
        assert 'i forward (+x)' in screen and 'time left:' in screen
        t = Twist()
        t.linear.y = -0.5
        st.twist.publish(t)
        assert st.spin_until(future.done, 5)
        assert future.result().results[0].reason == f'request_id={r} action=3'
        assert st.spin_until(lambda: st.texts[-1] == f'request {r}: advice right (3)\n'
                             'no request waiting', 5), st.texts[-3:]
        assert st.spin_until(lambda: st.markers[-1].action == Marker.DELETE, 5)
        assert f'request {r}: advice right (3)' in term.read(0.5)

        # 2: not answered: the countdown reaches 1 s, then "no command within 3 s".
        n0 = len(st.texts)
        future, r = st.ask(world.start)
        assert st.spin_until(future.done, 8)
        lefts = [t.rsplit('time left: ', 1)[1] for t in st.texts[n0:] if 'time left:' in t]
        assert lefts == ['3 s', '2 s', '1 s'], st.texts[n0:]
        assert st.spin_until(lambda: 'no command within 3 s' in st.texts[-1], 5)

        # 3: still waiting at shutdown: answered "no advice", not counted as a timeout.
        future, r = st.ask(world.start)
        assert st.spin_until(lambda: any(f'request {r}' in t for t in st.texts), 5)
        assert stop(proc) == 0
        assert st.spin_until(future.done, 5)
        assert 'shutting down' in future.result().results[0].reason
    finally:
        st.close()
        if proc.poll() is None:
            stop(proc)
        term.close()
        launch_pty.close()
    text = log.read_text()
    assert 'and the terminal /dev/tty' in text
    assert 'teleop advisor done: 1 advised, 0 declined, 1 timed out, 1 unanswered at ' \
        'shutdown' in text, text
    assert 'Traceback' not in text


@pytest.mark.ros
def test_without_a_terminal_the_prompt_is_on_the_topics_only(tmp_path, ros_env, rclpy_context):
    """No terminal attached (ccrl launch, CI): auto writes to no terminal, says where the
    prompt is, and never touches the terminal of whoever runs the tests."""
    log = tmp_path / 'teleop.log'
    proc = start(node_cmd('teleop_advisor', '-r', '__ns:=/t'), ros_env, str(log))
    st = Station(rclpy_context)
    try:
        assert st.spin_until(lambda: 'no request waiting' in st.texts, 30), log.read_text()
        future, r = st.ask(load_world('I').start)
        assert st.spin_until(lambda: any(f'request {r}' in t for t in st.texts), 5)
    finally:
        st.close()
        assert stop(proc) == 0
    text = log.read_text()
    assert 'prompts on /t/advice_prompt and /t/advice_prompt_marker;' not in text
    assert 'prompts on /t/advice_prompt and /t/advice_prompt_marker' in text
    assert 'and the terminal' not in text and 'no terminal for the prompt' not in text


@pytest.mark.ros
def test_with_no_controlling_terminal_the_prompt_goes_to_its_stdout_terminal(
        tmp_path, ros_env, rclpy_context):
    """As under ccrl launch: a session of its own (no controlling terminal), stdout on the
    user's terminal."""
    import os
    import subprocess

    from conftest import REPO
    term = Terminal()
    name = os.ttyname(term.slave)
    log = tmp_path / 'teleop.log'
    proc = subprocess.Popen(node_cmd('teleop_advisor', '-r', '__ns:=/t'), env=ros_env, cwd=REPO,
                            stdin=subprocess.DEVNULL, stdout=term.slave, stderr=open(log, 'w'),
                            start_new_session=True)
    st = Station(rclpy_context)
    try:
        assert st.spin_until(lambda: 'no request waiting' in st.texts, 30), log.read_text()
        future, r = st.ask(load_world('I').start)
        assert st.spin_until(lambda: any(f'request {r}' in t for t in st.texts), 5)
        screen = term.read(1.0)
        assert '\a' in screen and f'ADVICE WANTED: request {r}' in screen, screen
    finally:
        st.close()
        assert stop(proc) == 0
        term.close()
    text = log.read_text()
    assert f'and the terminal {name}' in text and 'no terminal' not in text, text


@pytest.mark.ros
def test_a_person_answers_with_the_real_teleop_twist_keyboard(tmp_path, ros_env, rclpy_context):
    """teleop_twist_keyboard (ros2/teleop_twist_keyboard, not on any registry: skipped
    without it) reads its terminal in raw mode: it runs in a pty whose master the test types
    into, key by key, as a person does; the teleop advisor's prompt is on another pty."""
    import os
    import shutil
    import subprocess

    from conftest import REPO
    keyboard = shutil.which('teleop_twist_keyboard', path=ros_env.get('PATH'))
    if keyboard is None:
        pytest.skip('teleop_twist_keyboard is not on PATH (see docs/ros2.md to build it)')
    world = load_world('I')
    prompt_term, key_term = Terminal(), Terminal()
    log = tmp_path / 'teleop.log'
    advisor = subprocess.Popen(
        node_cmd('teleop_advisor', '-r', '__ns:=/t', '-p', 'timeout:=10.0'),
        env=ros_env, cwd=REPO, stdin=prompt_term.slave, stdout=open(log, 'w'),
        stderr=subprocess.STDOUT, preexec_fn=prompt_term.controlling())
    kbd = subprocess.Popen([keyboard, '--ros-args', '-r', 'cmd_vel:=/t/cmd_vel'], env=ros_env,
                           stdin=key_term.slave, stdout=key_term.slave, stderr=key_term.slave,
                           preexec_fn=key_term.controlling())
    st = Station(rclpy_context)
    try:
        assert st.spin_until(lambda: st.client.service_is_ready()
                             and st.node.count_publishers('/t/cmd_vel') >= 2, 30), (
            log.read_text(), key_term.read())
        assert 'This node takes keypresses' in key_term.read(1.0)
        st.spin_until(lambda: False, 1.0)  # the keyboard's writer matches the advisor's reader
        for key, expect in ((b'L', 'action=3'), (b'J', 'action=2'), (b'i', 'action=0'),
                            (b',', 'action=1'), (b't', 'action=4'), (b'b', 'action=5'),
                            (b'k', 'no advice: the operator sent a zero command'),
                            # lower-case j is a rotation: no linear part, no advice
                            (b'j', 'no advice: the operator sent a zero command')):
            future, r = st.ask(world.start)
            assert st.spin_until(lambda: any(f'ADVICE WANTED: request {r}' in t
                                             for t in st.texts), 5), st.texts[-2:]
            assert f'ADVICE WANTED: request {r}' in prompt_term.read(0.5)
            os.write(key_term.master, key)
            assert st.spin_until(future.done, 5), (key, log.read_text()[-1500:])
            reason = future.result().results[0].reason
            assert reason == f'request_id={r} {expect}', (key, reason)
        os.write(key_term.master, b'\x03')  # Ctrl-C: it publishes a zero twist and exits
        assert kbd.wait(timeout=10) == 0
    finally:
        st.close()
        if kbd.poll() is None:
            kbd.kill()
        stop(advisor)
        prompt_term.close()
        key_term.close()
    assert 'teleop advisor done: 6 advised, 2 declined, 0 timed out, 0 unanswered' in \
        log.read_text()
