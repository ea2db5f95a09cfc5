"""The advisor station node: a person answers ``request_advice`` from a web page.

An advisor like the teleop advisor: it serves ``request_advice`` (``advisor_<index>/
request_advice`` with several advisors) with the same replies (``ccrl_ros/protocol/``) and
service introspection, so the answers reach the bag as the teleop advisor's do. It respects
its advisor's field of view (a limited-view request for a cell outside it gets the simulated
advisor's "no advice: the robot is outside the field of view" at once, unless
``outside_view: ask``), answers "no advice" after ``timeout`` seconds, and a new request
supersedes the older waiting ones of its requester. The person sees the world in 3D and
answers on a page this node serves itself (NiceGUI, ``station_pages``); the experimenter's
page is on the same server. At start it prints ``station <advisor>: <url>``.
msg_docs/station.md documents the pages, their messages and topics.
"""
from __future__ import annotations

import math
import secrets
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState
from std_msgs.msg import Float64MultiArray

from ccrl_ros import fields, protocol
from ccrl_ros.core.world import load_world
from ccrl_ros.errors import AdviceError, ConfigError
from ccrl_ros.nodes import common
from ccrl_ros.nodes.advisor import parse_request, refuse_bad_request
from ccrl_ros.nodes.station_desk import Desk, Request
from ccrl_ros.nodes.station_pages import LOOPBACK, StationServer
from ccrl_ros.nodes.teleop_advisor import neighbours

SECTIONS = ('world', 'env', 'method', 'advisor', 'advisors')
EXTRAS = {
    'index': (0, fields.number(
        "Which of the session's advisors this station is (0 .. n_advisors-1): its view and "
        'its service advisor_<index>/request_advice (one advisor: request_advice).',
        0, 3, integer=True)),
    'timeout': (30.0, fields.number(
        'Seconds a request waits for the person before the reply is "no advice".',
        0.0, 86400.0, lo_open=True)),
    'threads': (4, fields.number(
        'Executor threads: at most threads - 2 requests wait for the person at once.',
        3, 64, integer=True)),
    'port': (0, fields.number("The web server's TCP port; 0 = a free port (printed).",
                              0, 65535, integer=True)),
    'host': ('127.0.0.1', fields.text(
        'The address the web server binds. Anything but loopback (127.0.0.1, localhost, '
        '::1) lets other machines in: then the pages need the secret token of the printed '
        'URL.')),
    'token': ('', fields.text(
        'The secret the page URLs carry (?token=...). Empty: none on loopback, a random one '
        'otherwise.')),
    'fps': (15, fields.number(
        "Frames per second at most of the page's 3D scene: it is drawn only when something "
        'in it changes (the person turns or zooms it, the robot moves, a request comes), '
        "so this bounds the browser's CPU while the scene changes (NiceGUI's default 20).",
        1, 60, integer=True)),
    'outside_view': ('no_advice', fields.choice(
        'A limited-view request for a cell outside the field of view: no_advice (answered '
        'at once, as the simulated advisor does) or ask (shown to the person, marked).',
        ('no_advice', 'ask'))),
}
OBSERVATIONS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                          reliability=ReliabilityPolicy.BEST_EFFORT)
"""The robot's position for the page: best effort, so the station never holds the lockstep
back (a lost sample only thins the drawn path)."""
SUMMARIES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE)


def advisor_name(index: int, n: int) -> str:
    """The advisor a station serves, as its start line names it."""
    return 'advisor' if n == 1 else f'advisor_{index}'


class StationNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('station')
        cfg = common.declare_session(self, SECTIONS)
        self.opts = common.declare_extras(self, EXTRAS)
        advisors = cfg.advisor_list
        self.index = self.opts['index']
        if self.index >= len(advisors):
            raise ConfigError('index', f'got {self.index}, allowed an integer in '
                              f'[0, {len(advisors) - 1}] (the session has n_advisors '
                              f'{len(advisors)})')
        self.world = load_world(cfg.world)
        self.trans = self.world.compile(cfg.env)
        self.limited = advisors[self.index].view == 'limited'
        self.view_box = self.world.view_box(cfg.env.fov_scale) if self.limited else None
        self.closing = False
        self.desk = Desk(lambda line: self.get_logger().warning(line))
        self.modes: dict[int, dict[str, Any]] = {}
        host, token = self.opts['host'], self.opts['token']
        if host not in LOOPBACK and not token:
            token = secrets.token_urlsafe(18)
        name = advisor_name(self.index, len(advisors))
        self.web = StationServer(self.desk, self.world, self.view_box, f'station {name}',
                                 {'lam': cfg.method.lam, 'omega': cfg.method.omega},
                                 lambda line: self.get_logger().warning(line), self.opts['fps'])
        service = protocol.advice_service(self.index, len(advisors))
        self.srv = self.create_service(SetParameters, service, self.on_request,
                                       qos_profile=common.ADVICE,
                                       callback_group=ReentrantCallbackGroup())
        self.srv.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                         ServiceIntrospectionState.CONTENTS)
        topics = MutuallyExclusiveCallbackGroup()
        self.create_subscription(Float64MultiArray, protocol.OBSERVATION, self.on_observation,
                                 OBSERVATIONS, callback_group=topics)
        self.create_subscription(DiagnosticStatus, protocol.EPISODE_SUMMARY, self.on_summary,
                                 SUMMARIES, callback_group=topics)
        self.create_subscription(DiagnosticStatus, protocol.MODE_CURRENT, self.on_mode,
                                 common.CURRENT, callback_group=topics)
        try:
            url = self.web.start(host, self.opts['port'], token)
        except OSError as err:
            raise ConfigError('port', f'cannot serve on {host}:{self.opts["port"]}: '
                              f'{err.strerror or err}') from None
        # The one line a person (or ccrl study) reads: where the page is.
        print(f'station {name}: {url}', flush=True)
        self.get_logger().info(
            f'station {name} ready on {self.srv.srv_name}: page {url}, experimenter '
            f'{self.web.url("/experimenter")}; timeout {self.opts["timeout"]:g} s'
            + (', limited view' if self.limited else ''))
        if host not in LOOPBACK:
            self.get_logger().warning(f'the station serves on {host}, not only this machine: '
                                      'only URLs with its token are let in')
        self.watch_session()

    def make_executor(self):
        # As the teleop advisor: a service must reply from its callback, so a request waits
        # on its Event in a reentrant group while the page's answer (the web thread) sets it;
        # the topic callbacks have their own group, so at most threads - 2 requests wait.
        return MultiThreadedExecutor(num_threads=self.opts['threads'])

    # --- topics -----------------------------------------------------------------------------

    def on_observation(self, msg: Any) -> None:
        obs = protocol.decode_observation(msg.data)
        if obs is None or not all(map(math.isfinite, (obs.episode, obs.step))):
            return
        if not self.world.inside(obs.cell):
            return
        self.desk.robot_at(int(obs.episode), int(obs.step), obs.cell)

    def on_summary(self, msg: Any) -> None:
        v = common.kv_dict(msg.values)
        if v.get('replay') == 'true':
            return
        try:
            episode, steps = int(v['episode']), int(v['steps'])
            row: dict[str, Any] = {
                'episode': episode, 'steps': steps, 'reached': v.get('reached') == 'true',
                   'mode': int(v.get('mode', '0')), 'helped': int(v.get('helped', '0'))}
        except (KeyError, ValueError):
            return
        mode = self.modes.get(episode, {})
        row['ir'], row['ml'] = mode.get('ir'), mode.get('ml', 0.0)
        with self.desk.lock:
            eps = self.desk.session['episodes']
            if eps and eps[-1]['episode'] >= episode:
                return
            eps.append(row)
        self.desk.changed()

    def on_mode(self, msg: Any) -> None:
        v = common.kv_dict(msg.values)
        try:
            episode = int(v['episode'])
            mode = {'episode': episode, 'mode': int(v['mode']),
                    'ir': float(v.get('ir', 'nan')), 'ml': float(v.get('ml', '0'))}
        except (KeyError, ValueError):
            return
        self.modes[episode] = mode
        with self.desk.lock:
            self.desk.session['mode'] = mode
        self.desk.changed()

    # --- requests ---------------------------------------------------------------------------

    def on_request(self, request: Any, response: Any) -> Any:
        try:
            f = parse_request(request, self.world)
        except AdviceError as err:
            self.get_logger().warning(f'bad advice request refused: {err}')
            return refuse_bad_request(request, response, err)
        rid, state = f['request_id'], f['state']
        cell = self.world.cell(state)
        req = Request(rid=rid, requester=str(f.get('requester', '')), episode=f['episode'],
                      step=f['step'], cell=cell, moves=neighbours(self.world, self.trans, state),
                      timeout=self.opts['timeout'])
        outside = self.limited and not self.world.in_view(cell)
        if outside and self.opts['outside_view'] == 'no_advice':
            text = self.desk.outside(req)
            self.get_logger().info(f'request {rid}: {text}')
            response.results = [SetParametersResult(
                successful=False, reason=protocol.advice_reason(rid, text))]
            return response
        self.get_logger().info(
            f'advice request {rid} (episode {f["episode"]}, step {f["step"]}) from '
            f'{req.requester or "?"}: robot at {list(cell)}; moves: '
            + ', '.join(f'{a} {w}' for a, w in enumerate(req.moves)))
        self.desk.open(req)
        deadline = time.monotonic() + req.timeout
        # Wait in slices so that a shutdown does not hold the executor for a whole timeout.
        while not req.event.wait(min(0.2, max(0.0, deadline - time.monotonic()))):
            if self.closing or time.monotonic() >= deadline:
                break
        text = self.desk.close(req, self.closing)
        self.get_logger().info(f'request {rid}: {text}')
        response.results = [SetParametersResult(
            successful=req.move is not None, reason=protocol.advice_reason(rid, text))]
        return response

    def on_exit(self) -> None:
        self.closing = True
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and self.desk.current() is not None:
            time.sleep(0.05)
        time.sleep(0.1)  # their replies are sent when the callbacks return
        t = self.desk.tally
        self.get_logger().info(
            f'station done: {t.advised} advised, {t.declined} declined, {t.timed_out} timed '
            f'out, {t.superseded} superseded, {t.outside_view} outside the view, '
            f'{t.unanswered} unanswered at shutdown, {t.refused_messages} page messages '
            'refused')
        self.web.stop()


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('station', StationNode, args))


if __name__ == '__main__':
    main()
