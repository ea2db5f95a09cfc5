"""The teleop advisor node: a person at a teleop station answers ``request_advice``.

It serves the same ``request_advice`` as the simulated advisor from the commands of a
standard teleop node (teleop_twist_keyboard, teleop_twist_joy, ...): the dominant linear axis
of a fresh ``Twist`` / ``TwistStamped`` on ``cmd_topic`` and its sign give the move, a zero
command is "no advice", and a request unanswered after ``timeout`` seconds or superseded by a
newer one from the same learner gets "no advice" too. The person is shown each request (the
robot's cell, its neighbours, the goal, the time left) on the node's terminal, on
``advice_prompt`` and as a marker on ``advice_prompt_marker``. All of it: msg_docs/teleop.md;
the texts are ``ccrl_ros/protocol/``'s.
"""
from __future__ import annotations

import errno
import math
import os
import signal
import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration as DurationMsg
from geometry_msgs.msg import Point, Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.service_introspection import ServiceIntrospectionState
from rclpy.time import Time
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker

from ccrl_ros import fields, protocol
from ccrl_ros.core.world import (ACTION_NAMES, EVENT_COLLISION, EVENT_GOAL, GridWorld,
                                 MOVES, Transitions, load_world)
from ccrl_ros.errors import AdviceError
from ccrl_ros.nodes import common
from ccrl_ros.nodes.advisor import parse_request, refuse_bad_request

SECTIONS = ('world', 'env', 'advisor.view')
PROMPT = protocol.ADVICE_PROMPT
"""std_msgs/String (latched): the request the operator is asked to answer, and its outcome."""
PROMPT_MARKER = protocol.ADVICE_PROMPT_MARKER
"""visualization_msgs/Marker (latched): the same, as a text above the robot (frame grid)."""
KEYS = ('i', ',', 'J', 'L', 't', 'b')
"""teleop_twist_keyboard's key of each move (J, L: shift, holonomic); k (any other key but
the speed keys) is a zero command: no advice."""
EXTRAS = {
    'cmd_topic': (protocol.CMD_VEL, fields.text('Topic of the teleop commands.')),
    'twist_type': ('twist', fields.choice(
        'Which command type to take: twist (geometry_msgs/Twist), stamped (TwistStamped on '
        'the same topic) or both (TwistStamped on <cmd_topic>_stamped).',
        ('twist', 'stamped', 'both'))),
    'timeout': (30.0, fields.number(
        'Seconds a request waits for a fresh command before answering "no advice".',
        0.0, 86400.0, lo_open=True)),
    'frame_id': ('', fields.text(
        'If set, a TwistStamped must carry this header.frame_id (e.g. base_link); one in '
        'another frame is ignored with a log line. Empty: any frame.')),
    'deadband': (0.05, fields.number(
        'A command with |linear| below this on every axis means "no advice".', 0.0, 1e6)),
    'threads': (4, fields.number(
        'Executor threads: at most threads - 1 requests wait for the operator at once.',
        2, 64, integer=True)),
    'prompt_terminal': ('auto', fields.text(
        'Where the request prompt (bell, block, countdown) is written besides the topics: '
        'auto = if stdin, stdout or stderr is a terminal, the controlling terminal (/dev/tty: '
        'under ros2 launch the one it runs in), else that terminal; a terminal device path; '
        'empty = nowhere.')),
}


def twist_to_move(x: float, y: float, z: float, deadband: float) -> int | None:
    """The move of a linear velocity: the dominant axis and its sign; None if below deadband.

    Ties go to the earlier axis (x before y before z); NaN components count as zero.
    """
    comps = [0.0 if v != v else float(v) for v in (x, y, z)]
    axis = max(range(3), key=lambda i: abs(comps[i]))
    if abs(comps[axis]) <= deadband:
        return None
    return 2 * axis + (0 if comps[axis] > 0 else 1)


def neighbours(world: GridWorld, trans: Transitions, state: int) -> list[str]:
    """What each of the six moves leads to from ``state``: GOAL, BLOCKED, wall or free."""
    cell = world.cell(state)
    out = []
    for a in range(6):
        target = tuple(int(c + m) for c, m in zip(cell, MOVES[a]))
        if trans.event[state, a] == EVENT_GOAL:
            out.append('GOAL')
        elif trans.event[state, a] == EVENT_COLLISION:
            out.append('wall' if not world.inside(target) else 'BLOCKED')
        elif not world.inside(target):
            out.append('wall')
        else:
            out.append('free')
    return out


def goal_offset(world: GridWorld, state: int) -> str:
    delta = np.array(world.goal) - np.array(world.cell(state))
    return ', '.join(f'{int(d):+d} {axis}' for d, axis in zip(delta, 'xyz'))


def view_note(world: GridWorld, state: int, view: str) -> str:
    """' (inside the advisor's field of view)' etc. in a limited-view session; '' in a
    full-view one, where the field of view limits nobody."""
    if view != 'limited':
        return ''
    where = 'inside' if world.in_view(world.cell(state)) else 'outside'
    return f" ({where} the advisor's field of view)"


def describe_view(world: GridWorld, trans: Transitions, state: int, view: str = 'full') -> str:
    """What the robot sees: its cell, its neighbours, the goal's direction, the view."""
    signs = ('+x', '-x', '+y', '-y', '+z', '-z')
    parts = [f'{ACTION_NAMES[a]}({signs[a]}) {what}'
             for a, what in enumerate(neighbours(world, trans, state))]
    return (f'robot at {list(world.cell(state))}{view_note(world, state, view)}; goal '
            f'{list(world.goal)} is {goal_offset(world, state)}; moves: ' + ', '.join(parts))


def prompt_text(fields: dict[str, Any], world: GridWorld, trans: Transitions, view: str,
                timeout: float) -> str:
    """The block shown to the operator for one request (no trailing newline)."""
    state = fields['state']
    what = neighbours(world, trans, state)
    signs = ('+x', '-x', '+y', '-y', '+z', '-z')
    rows = [f'  {KEYS[a]:<2}{ACTION_NAMES[a] + " (" + signs[a] + ")":<16}{what[a]:<9}'
            f'{KEYS[a + 1]:<2}{ACTION_NAMES[a + 1] + " (" + signs[a + 1] + ")":<16}'
            f'{what[a + 1]}' for a in (0, 2, 4)]
    head = protocol.prompt_head(fields['request_id'], fields.get('requester', '?'),
                                fields['episode'], fields['step'])
    return '\n'.join([
        '=' * 78, head,
        f'robot at {list(world.cell(state))}{view_note(world, state, view)}; goal '
        f'{list(world.goal)} is {goal_offset(world, state)}',
        'teleop_twist_keyboard key, move, what the robot would meet:', *rows,
        '  k   no advice (a zero command)',
        f'answer within {timeout:g} s', '=' * 78])


def terminal_candidates() -> list[str]:
    """Where ``prompt_terminal: auto`` writes, in order: the controlling terminal (under
    ``ros2 launch`` the user's, while the node's stdout is launch's pty), then the terminal
    its stdout / stderr / stdin is (``ccrl launch`` starts nodes in sessions of their own,
    with no controlling terminal, the teleop advisor's stdout on the user's terminal). None
    when no terminal is attached (CI, a test, a log file)."""
    ttys = []
    for fd in (1, 2, 0):
        try:
            if os.isatty(fd):
                ttys.append(os.ttyname(fd))
        except OSError:
            continue
    return ['/dev/tty'] + list(dict.fromkeys(ttys)) if ttys else []


class Prompt:
    """The operator's view of the request waiting: terminal, topics (see the module doc)."""

    def __init__(self, node: 'TeleopAdvisorNode', where: str) -> None:
        self.node = node
        self.lock = threading.Lock()
        self.fd: int | None = None
        self.path = ''
        self.text_pub = node.create_publisher(String, PROMPT, common.LATCHED)
        self.marker_pub = node.create_publisher(Marker, PROMPT_MARKER, common.LATCHED)
        candidates = [where] if where != 'auto' else terminal_candidates()
        if candidates:
            # A background process writing to its terminal would be stopped (TOSTOP): better
            # an EIO we ignore. Non-blocking: never hold a callback on a tty.
            signal.signal(signal.SIGTTOU, signal.SIG_IGN)
        failed = []
        for path in candidates:
            try:
                self.fd = os.open(path, os.O_WRONLY | os.O_NOCTTY | os.O_NONBLOCK)
                self.path = path
                break
            except OSError as err:
                failed.append(f'{path}: {err.strerror}')
        if self.fd is None and failed:
            node.get_logger().info(f'no terminal for the prompt ({"; ".join(failed)}); it is '
                                   f'on {node.resolve_topic_name(PROMPT)}')
        self.publish_text(protocol.PROMPT_IDLE)

    def write(self, text: str) -> None:
        if self.fd is None:
            return
        data = text.encode('utf-8', 'replace')
        with self.lock:
            try:
                os.write(self.fd, data)
            except OSError as err:
                if err.errno not in (errno.EAGAIN, errno.EIO):
                    self.close()

    def close(self) -> None:
        with self.lock:
            if self.fd is not None:
                try:
                    os.close(self.fd)
                except OSError:
                    pass
                self.fd = None

    def publish_text(self, text: str) -> None:
        self.text_pub.publish(String(data=text))

    def marker(self, cell: tuple[int, ...] | None, text: str = '', lifetime: float = 0.0
               ) -> None:
        m = Marker(ns='advice_prompt', id=0)
        m.header.frame_id = protocol.FRAME
        m.header.stamp = self.node.get_clock().now().to_msg()
        if cell is None:
            m.action = Marker.DELETE
        else:
            m.action, m.type, m.text = Marker.ADD, Marker.TEXT_VIEW_FACING, text
            m.pose.position = Point(x=cell[0] + 0.5, y=cell[1] + 0.5, z=cell[2] + 1.6)
            m.pose.orientation.w = 1.0
            m.scale.z = 0.5
            m.color = ColorRGBA(r=1.0, g=0.85, b=0.1, a=1.0)
            # Gone by itself if the node dies with the request open.
            sec = int(math.ceil(lifetime))
            m.lifetime = DurationMsg(sec=sec, nanosec=0)
        self.marker_pub.publish(m)

    def ask(self, block: str, cell: tuple[int, ...], rid: int, left: float) -> None:
        # \r\n: the terminal may be in raw mode (teleop_twist_keyboard in the same one).
        self.write('\a\r\n\033[1m' + block.replace('\n', '\r\n') + '\033[0m\r\n')
        self.tick(block, cell, rid, left)

    def tick(self, block: str, cell: tuple[int, ...], rid: int, left: float) -> None:
        seconds = max(0, int(math.ceil(left)))
        self.write(f'\r  time left: {seconds:3d} s ')
        self.publish_text(protocol.prompt_time_left(block, seconds))
        self.marker(cell, protocol.prompt_marker_text(rid, seconds), left + 1.0)

    def outcome(self, rid: int, text: str, still_waiting: bool, shown: bool) -> None:
        if shown:
            self.write(f'\r\n  request {rid}: {text}\r\n')
        self.publish_text(protocol.prompt_outcome(rid, text, still_waiting))
        if not still_waiting:
            self.marker(None)


class Pending:
    """One request waiting for the operator."""

    def __init__(self, arrived: Time) -> None:
        self.arrived = arrived
        self.event = threading.Event()
        self.shown = False
        self.move: int | None = None
        self.why = ''
        self.requester = ''


class TeleopAdvisorNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('teleop_advisor')
        cfg = common.declare_session(self, SECTIONS)
        self.opts = common.declare_extras(self, EXTRAS)
        self.world = load_world(cfg.world)
        self.trans = self.world.compile(cfg.env)
        self.view = cfg.advisor.view
        self.lock = threading.Lock()
        self.pending: deque[Pending] = deque()
        self.closing = False
        self.answered = self.no_advice = self.timeouts = self.unanswered = 0
        service_group = ReentrantCallbackGroup()
        command_group = MutuallyExclusiveCallbackGroup()
        self.srv = self.create_service(SetParameters, protocol.REQUEST_ADVICE, self.on_request,
                                       qos_profile=common.ADVICE,
                                       callback_group=service_group)
        self.srv.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                         ServiceIntrospectionState.CONTENTS)
        self.prompt = Prompt(self, self.opts['prompt_terminal'])
        topic, kind = self.opts['cmd_topic'], self.opts['twist_type']
        if kind in ('twist', 'both'):
            self.create_subscription(Twist, topic, self.on_twist, common.TELEOP,
                                     callback_group=command_group)
        if kind in ('stamped', 'both'):
            stamped_topic = topic if kind == 'stamped' else topic + '_stamped'
            self.create_subscription(TwistStamped, stamped_topic, self.on_stamped,
                                     common.TELEOP, callback_group=command_group)
        self.get_logger().info(
            f'teleop advisor ready: commands from {topic} ({kind}), timeout '
            f'{self.opts["timeout"]:g} s; +x forward, -x backward, +y left, -y right, +z up, '
            '-z down; a zero command = no advice; prompts on '
            f'{self.resolve_topic_name(PROMPT)} and {self.resolve_topic_name(PROMPT_MARKER)}'
            + ('' if self.prompt.fd is None else f' and the terminal {self.prompt.path}'))
        self.watch_session()  # exits 0 when the learner's session is over

    def make_executor(self):
        # Why threads: an rclpy service must return its response from the callback (it cannot
        # defer a reply), and an ``async`` callback awaiting a future is re-run by the
        # executor on every spin (a busy loop while a person thinks). So the service runs in a
        # reentrant callback group on a MultiThreadedExecutor and waits on a threading.Event,
        # bounded by ``timeout``, while the ``cmd_vel`` callbacks run in their own group and
        # set it. ``threads`` bounds the requests waiting at once (the rest queue in the
        # executor); the learner's ``advice_timeout`` must exceed ``timeout``.
        return MultiThreadedExecutor(num_threads=self.opts['threads'])

    # --- commands --------------------------------------------------------------------------

    def take_command(self, linear: Any, stamp: Time | None) -> None:
        move = twist_to_move(linear.x, linear.y, linear.z, self.opts['deadband'])
        with self.lock:
            # Only the oldest request waiting takes the command, and only if the command is
            # newer than the request: a command sent before the question is no answer to it.
            while self.pending and self.pending[0].event.is_set():
                self.pending.popleft()
            if not self.pending:
                return
            slot = self.pending[0]
            if stamp is not None and stamp.nanoseconds and stamp < slot.arrived:
                self.get_logger().warning('stale TwistStamped (stamped before the request) '
                                          'ignored')
                return
            self.pending.popleft()
            slot.move = move
            slot.why = protocol.no_advice(protocol.ZERO_COMMAND) if move is None else ''
            slot.event.set()

    def on_twist(self, msg: Twist) -> None:
        self.take_command(msg.linear, None)

    def on_stamped(self, msg: TwistStamped) -> None:
        frame = self.opts['frame_id']
        if frame and msg.header.frame_id != frame:
            self.get_logger().warning(f'TwistStamped in frame {msg.header.frame_id[:40]!r}, '
                                      f'expected {frame!r}: ignored', throttle_duration_sec=1.0)
            return
        try:
            stamp = Time.from_msg(msg.header.stamp)
        except ValueError as err:  # a stamp rclpy cannot represent
            self.get_logger().warning(f'TwistStamped with an unreadable stamp ignored: {err}',
                                      throttle_duration_sec=1.0)
            return
        self.take_command(msg.twist.linear, stamp)

    # --- requests --------------------------------------------------------------------------

    def on_request(self, request: Any, response: Any) -> Any:
        try:
            f = parse_request(request, self.world)
        except AdviceError as err:
            self.get_logger().warning(f'bad advice request refused: {err}')
            return refuse_bad_request(request, response, err)
        slot = Pending(self.get_clock().now())
        slot.requester = str(f.get('requester', ''))
        with self.lock:
            # A learner that asks again has given up on its earlier request (its own advice
            # timeout): the operator's next command is for the newest question.
            for old in self.pending:
                if old.requester == slot.requester and not old.event.is_set():
                    old.why = protocol.superseded(f['request_id'])
                    old.event.set()
            self.pending.append(slot)
        timeout = self.opts['timeout']
        rid = f['request_id']
        self.get_logger().info(
            f'advice request {rid} (episode {f["episode"]}, step {f["step"]}) from '
            f'{f.get("requester", "?")}: '
            f'{describe_view(self.world, self.trans, f["state"], self.view)}; '
            f'answer within {timeout:g} s')
        block = prompt_text(f, self.world, self.trans, self.view, timeout)
        cell = self.world.cell(f['state'])
        deadline = time.monotonic() + timeout
        shown_left = None
        # Wait in slices so a shutdown does not hold the executor for a whole timeout; the
        # request the next command answers (the oldest waiting) keeps the prompt current.
        while True:
            with self.lock:
                first = next((p for p in self.pending if not p.event.is_set()), None) is slot
            left = deadline - time.monotonic()
            if first and not slot.event.is_set() and math.ceil(left) != shown_left:
                shown_left = math.ceil(left)
                if slot.shown:
                    self.prompt.tick(block, cell, rid, left)
                else:
                    slot.shown = True
                    self.prompt.ask(block, cell, rid, left)
            if slot.event.wait(min(0.2, max(0.0, left))):
                break
            if self.closing or time.monotonic() >= deadline:
                break
        with self.lock:
            answered = slot.event.is_set()
            if not answered:
                slot.event.set()  # take_command skips it from now on
                slot.why = (protocol.no_advice(protocol.SHUTTING_DOWN) if self.closing else
                            protocol.no_command_within(timeout))
            if slot in self.pending:  # done: take_command need not skip it any more
                self.pending.remove(slot)
            waiting = any(not p.event.is_set() for p in self.pending)
        if slot.move is None:
            if answered:
                self.no_advice += 1
            elif self.closing:
                self.unanswered += 1
            else:
                self.timeouts += 1
            self.get_logger().info(f'request {rid}: {slot.why}')
            self.prompt.outcome(rid, slot.why, waiting, slot.shown)
            response.results = [SetParametersResult(
                successful=False, reason=protocol.advice_reason(rid, slot.why))]
        else:
            self.answered += 1
            move = f'{ACTION_NAMES[slot.move]} ({slot.move})'
            self.get_logger().info(f'request {rid}: advice {move}')
            self.prompt.outcome(rid, f'advice {move}', waiting, slot.shown)
            response.results = [SetParametersResult(
                successful=True, reason=protocol.advice_reason(
                    rid, protocol.advice_text(slot.move)))]
        return response

    def on_exit(self) -> None:
        self.closing = True
        # Let the requests still waiting answer "no advice" before the node goes away.
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            with self.lock:
                if not any(not slot.event.is_set() for slot in self.pending):
                    break
            time.sleep(0.05)
        time.sleep(0.1)  # their replies are sent when the callbacks return
        self.get_logger().info(f'teleop advisor done: {self.answered} advised, '
                               f'{self.no_advice} declined, {self.timeouts} timed out, '
                               f'{self.unanswered} unanswered at shutdown')
        self.prompt.publish_text(protocol.PROMPT_STOPPED)
        self.prompt.marker(None)
        self.prompt.close()


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('teleop_advisor', TeleopAdvisorNode, args,
                             help_text=lambda: common.usage(
                                 'teleop_advisor', __doc__,
                                 common.node_parameters(SECTIONS, EXTRAS))))


if __name__ == '__main__':
    main()
