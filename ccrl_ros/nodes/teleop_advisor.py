"""The teleop advisor node: a person at a teleop station answers ``request_advice``.

It serves the same ``request_advice`` as the simulated advisor, from the commands of a standard
teleop node (teleop_twist_keyboard, teleop_twist_joy, ...): ``geometry_msgs/Twist`` and/or
``TwistStamped`` on ``cmd_topic`` (``twist_type``: twist, stamped or both). The dominant linear
axis of a command and its sign give the move:

    +x forward 0   -x backward 1   +y left 2   -y right 3   +z up 4   -z down 5

Only commands on ``cmd_topic`` count (and, with ``frame_id`` set, only a TwistStamped in that
frame). A command whose linear part is below ``deadband`` on every axis (the keyboard's stop key)
answers "no advice" at once. Each request is logged with what the robot sees (its cell, which
neighbours are free, blocked or a wall, where the goal lies, whether it is in the field of
view), then waits for a *fresh* command, one received after the request arrived (a
TwistStamped must also be stamped after it); after ``timeout`` seconds it answers "no advice".
A new request from the same requester supersedes its older ones (answered "no advice"): the
learner gave up on them, so the operator's next command answers the question now asked.

Why threads: an rclpy service must return its response from the callback (it cannot defer a
reply), and an ``async`` callback awaiting a future is re-run by the executor on every spin
(a busy loop while a person thinks). So the service runs in a reentrant callback group on a
MultiThreadedExecutor and waits on a threading.Event, bounded by ``timeout``, while the
``cmd_vel`` callbacks run in their own group and set it. ``threads`` bounds the requests
waiting at once (the rest queue in the executor); the learner's ``advice_timeout`` must exceed
``timeout``.
"""
from __future__ import annotations

import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.service_introspection import ServiceIntrospectionState
from rclpy.time import Time

from ccrl_ros.core.world import (ACTION_NAMES, EVENT_COLLISION, EVENT_GOAL, GridWorld,
                                 MOVES, Transitions, load_world)
from ccrl_ros.errors import AdviceError
from ccrl_ros.nodes import common
from ccrl_ros.nodes.advisor import parse_request, request_id_of

SECTIONS = ('world', 'env')
EXTRAS = {
    'cmd_topic': ('cmd_vel', common.text('Topic of the teleop commands.')),
    'twist_type': ('twist', common.choice(
        'Which command type to take: twist (geometry_msgs/Twist), stamped (TwistStamped on '
        'the same topic) or both (TwistStamped on <cmd_topic>_stamped).',
        ('twist', 'stamped', 'both'))),
    'timeout': (30.0, common.number(
        'Seconds a request waits for a fresh command before answering "no advice".',
        0.0, 86400.0, lo_open=True)),
    'frame_id': ('', common.text(
        'If set, a TwistStamped must carry this header.frame_id (e.g. base_link); one in '
        'another frame is ignored with a log line. Empty: any frame.')),
    'deadband': (0.05, common.number(
        'A command with |linear| below this on every axis means "no advice".', 0.0, 1e6)),
    'threads': (4, common.number(
        'Executor threads: at most threads - 1 requests wait for the operator at once.',
        2, 64, integer=True)),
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


def describe_view(world: GridWorld, trans: Transitions, state: int) -> str:
    """What the robot sees: its cell, its neighbours, the goal's direction, the view."""
    cell = world.cell(state)
    parts = []
    signs = ('+x', '-x', '+y', '-y', '+z', '-z')
    for a in range(6):
        target = tuple(int(c + m) for c, m in zip(cell, MOVES[a]))
        if trans.event[state, a] == EVENT_GOAL:
            what = 'GOAL'
        elif trans.event[state, a] == EVENT_COLLISION:
            what = 'wall' if not world.inside(target) else 'BLOCKED'
        elif not world.inside(target):
            what = 'wall'
        else:
            what = 'free'
        parts.append(f'{ACTION_NAMES[a]}({signs[a]}) {what}')
    delta = np.array(world.goal) - np.array(cell)
    goal = ', '.join(f'{int(d):+d} {axis}' for d, axis in zip(delta, 'xyz'))
    view = 'inside' if world.in_view(cell) else 'outside'
    return (f'robot at {list(cell)} ({view} the field of view); goal {list(world.goal)} is '
            f'{goal}; moves: ' + ', '.join(parts))


class Pending:
    """One request waiting for the operator."""

    def __init__(self, arrived: Time) -> None:
        self.arrived = arrived
        self.event = threading.Event()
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
        self.lock = threading.Lock()
        self.pending: deque[Pending] = deque()
        self.closing = False
        self.answered = self.no_advice = self.timeouts = 0
        service_group = ReentrantCallbackGroup()
        command_group = MutuallyExclusiveCallbackGroup()
        self.srv = self.create_service(SetParameters, common.REQUEST_ADVICE, self.on_request,
                                       qos_profile=common.ADVICE,
                                       callback_group=service_group)
        self.srv.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                         ServiceIntrospectionState.CONTENTS)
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
            '-z down; a zero command = no advice')
        self.watch_session()  # exits 0 when the learner's session is over

    def make_executor(self):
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
            slot.why = 'no advice: the operator sent a zero command' if move is None else ''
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
            response.results = [SetParametersResult(
                successful=False,
                reason=common.advice_reason(request_id_of(request), f'bad request: {err}'))]
            return response
        slot = Pending(self.get_clock().now())
        slot.requester = str(f.get('requester', ''))
        with self.lock:
            # A learner that asks again has given up on its earlier request (its own advice
            # timeout): the operator's next command is for the newest question.
            for old in self.pending:
                if old.requester == slot.requester and not old.event.is_set():
                    old.why = f'no advice: superseded by request {f["request_id"]}'
                    old.event.set()
            self.pending.append(slot)
        timeout = self.opts['timeout']
        self.get_logger().info(
            f'advice request {f["request_id"]} (episode {f["episode"]}, step {f["step"]}) from '
            f'{f.get("requester", "?")}: {describe_view(self.world, self.trans, f["state"])}; '
            f'answer within {timeout:g} s')
        deadline = time.monotonic() + timeout
        # Wait in slices so a shutdown does not hold the executor for a whole timeout.
        while not slot.event.wait(min(0.2, max(0.0, deadline - time.monotonic()))):
            if self.closing or time.monotonic() >= deadline:
                break
        with self.lock:
            answered = slot.event.is_set()
            if not answered:
                slot.event.set()  # take_command skips it from now on
                slot.why = ('no advice: the advisor is shutting down' if self.closing else
                            f'no advice: no command within {timeout:g} s')
        rid = f['request_id']
        if slot.move is None:
            if answered:
                self.no_advice += 1
            else:
                self.timeouts += 1
            self.get_logger().info(f'request {rid}: {slot.why}')
            response.results = [SetParametersResult(
                successful=False, reason=common.advice_reason(rid, slot.why))]
        else:
            self.answered += 1
            self.get_logger().info(f'request {rid}: advice {ACTION_NAMES[slot.move]} '
                                   f'({slot.move})')
            response.results = [SetParametersResult(
                successful=True, reason=common.advice_reason(rid, f'action={slot.move}'))]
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
                               f'{self.no_advice} declined, {self.timeouts} timed out')


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('teleop_advisor', TeleopAdvisorNode, args))


if __name__ == '__main__':
    main()
