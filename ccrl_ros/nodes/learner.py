"""The learner node: the robot's learning mind, driving the session over the lockstep.

It declares its parameters, wires its topics and services, and forwards what it receives to
a :class:`~ccrl_ros.core.learner_session.LearnerSession`, which runs the core ``Learner``
exactly as the reference loop does and tells the node what to send (the node is its
``Ports``). The node measures the time-outs, checkpoints every episode before its summary
(``core/checkpoint.py``), waits for its peers before the session starts
(``learner_peers.py``, or ``~/start`` under ``ccrl launch``), checks their settings against
its own before episode 1 (``SettingsCheck``) and announces the session's
state on ``session_status``. Nothing here blocks: every stage continues from a callback or
the 20 Hz tick. The wire: msg_docs/ (README.md, "Start" and the protocol picture); what it
does when a peer fails, hangs or answers garbage: docs/reliability.md.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.service_introspection import ServiceIntrospectionState
from std_msgs.msg import Float64MultiArray, Int32MultiArray, String
from std_srvs.srv import Trigger

from ccrl_ros import fields, protocol
from ccrl_ros.core import checkpoint
from ccrl_ros.records import methods
from ccrl_ros.core.learner_session import (CONNECTING, DONE, WAIT_ADVICE, WAIT_MODE,
                                           WAIT_OBS, WAIT_RESET, Assignment, LearnerSession)
from ccrl_ros.core.selftests import MODE_NAMES
from ccrl_ros.core.world import load_world
from ccrl_ros.dds import RECORDER_LEASE
from ccrl_ros.errors import ConfigError
from ccrl_ros.nodes import common
from ccrl_ros.nodes.learner_peers import Peers, SettingsCheck

SECTIONS = ('world', 'episodes', 'seed', 'sp_definition', 'env', 'learner', 'advisor',
            'advisors', 'method')
EXTRAS = {
    'wait_for_start': (False, fields.flag(
        'Hold the first episode until ~/start (std_srvs/Trigger) is called, e.g. by ccrl '
        'launch once the recorder is subscribed.')),
    'record': (False, fields.flag(
        'Expect a recorder: the session starts only once the recorder (its recorder/status '
        "service) has subscribed to every topic of the session and this node's writers "
        'matched it, so the bag is complete whatever order the nodes start in. The shipped '
        'parameter file says true; false: run without a bag.')),
    'peer_timeout': (60.0, fields.number(
        'Seconds to wait for the simulator, supervisor, advisor and (record) the recorder '
        'before giving up (exit 1).', 0.0, 86400.0, lo_open=True, dynamic=True)),
    'advice_timeout': (60.0, fields.number(
        'Seconds to wait for an advice reply; then the step is taken alone and counted as '
        "advice unavailable. Keep it above the teleop advisor's timeout.", 0.0, 86400.0,
        lo_open=True, dynamic=True)),
    'step_timeout': (10.0, fields.number(
        'Seconds to wait for the observation of an action; then the simulator is taken for '
        'gone and the node exits 1.', 0.0, 86400.0, lo_open=True, dynamic=True)),
    'supervisor_timeout': (5.0, fields.number(
        "Seconds to wait for the supervisor's decision of the next episode; then the episode "
        'is learned autonomously (fallback, reported on /diagnostics).', 0.0, 86400.0,
        lo_open=True, dynamic=True)),
    'checkpoint_path': ('', fields.text(
        'If set, write the Q table and session state to this file after every episode '
        '(atomic: temporary file + rename), for --resume.')),
    'resume': (False, fields.flag(
        'Continue the session of checkpoint_path from its last completed episode (the same '
        'as --resume on the command line); without a checkpoint the session starts anew.')),
    'results_path': ('', fields.text(
        'If set, write the per-episode results of the session to this JSON file at the end.')),
    'requester': ('', fields.text(
        "Name sent with each advice request (empty: the node's full name).")),
    'study': ('', fields.text(
        "The session's place in a study, recorded in session_config (msg_docs/"
        'session_config.md): a YAML mapping of name, participant, condition, method, position, '
        'of; ccrl study sets it, empty = no study.')),
    'readers': (1, fields.number(
        'Readers (writer side) the action and episode_summary publishers must have matched '
        'before the session starts: 1 = the simulator / supervisor; ccrl launch sets 2 when '
        'it records, so the recorder cannot miss the first messages.', 1, 64,
        integer=True)),
    'launched_by': ('', fields.text(
        "Who started the session's nodes: empty = by hand (ros2 run): while waiting, the "
        'learner says how to start each missing node; else the launch that starts them (the '
        'launch file sets ccrl.launch.py): the learner only says what it waits for.')),
    'log_every': (25, fields.number(
        'Log a progress line every this many episodes (0: only at the end).', 0, 10 ** 6,
        integer=True, dynamic=True)),
}
TICK = 0.05
"""Seconds between two looks at the time-outs (and, at the start, at the peers)."""
FIRST_REPORT = 1.0
"""Seconds before the first report of the peers still missing (they may just be starting)."""
STATUS_PERIOD = 0.5
"""Seconds between two session_status updates of a running session (each after an episode):
every node parses each one, so not one per episode of a fast session."""
FAULT_LOG_PERIOD = 1.0
"""Seconds between two log lines of one kind of advice fault."""


def action_layout():
    from std_msgs.msg import MultiArrayDimension, MultiArrayLayout
    return MultiArrayLayout(dim=[MultiArrayDimension(
        label=','.join(protocol.ACTION_FIELDS), size=len(protocol.ACTION_FIELDS),
        stride=len(protocol.ACTION_FIELDS))], data_offset=0)


def resume_flag(argv: list[str]) -> tuple[list[str], bool]:
    """``argv`` without a ``--resume`` before ``--ros-args``, and whether it was there."""
    end = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    head = argv[:end]
    if '--resume' not in head:
        return argv, False
    return [a for a in head if a != '--resume'] + argv[end:], True


class LearnerNode(common.CcrlNode):
    drain_timeout = 3.0
    linger = 1.0

    def __init__(self, resume: bool = False) -> None:
        super().__init__('learner')
        self.cfg = common.declare_session(self, SECTIONS)
        self.opts = common.declare_extras(self, EXTRAS)
        self.world = load_world(self.cfg.world)
        self.size = self.world.size
        self.asks = methods.method(self.cfg.method.method).asks
        self.requester = self.opts['requester'] or self.get_fully_qualified_name()
        self.wire()
        self.record = self.opts['record']
        self.peers = Peers(self, self.asks, self.record)
        self.settings = SettingsCheck(self, self.asks, {
            name: self.get_parameter(name).value for name, _d, _m in common.config_fields(
                SECTIONS)})
        self.session: LearnerSession = LearnerSession(self.cfg, self.world, self,
                                                      protocol.new_session_id())
        self.core = self.session.core
        self.session_state = ''
        self.status_at = 0.0
        """When session_status was last published (monotonic)."""
        self.ending: tuple[str, float] | None = None
        """At the end: ('acks' | 'status', deadline) while the last messages, then the
        session's end, are being acknowledged."""
        self.start_requested = not self.opts['wait_for_start']
        self.call: tuple[int, Any, float, int] | None = None
        """The advice call in flight: (request id, future, deadline, advisor index)."""
        self.sent_at = 0.0
        self.fault_log: dict[str, tuple[float, int]] = {}
        self.action_msg = Int32MultiArray(layout=action_layout(), data=[0, 0, 0])
        if resume or self.opts['resume']:
            self.load_checkpoint()
        try:
            study = protocol.decode_study(self.opts['study'])
        except ValueError as err:      # a ConfigError of the YAML reader is one too
            key, _, why = ' '.join(str(err).split()).partition(': ')
            raise ConfigError(key if key.startswith('study') else 'study', why) from None
        self.config_pub.publish(String(data=protocol.encode_session_config(self.cfg, study)))
        self.publish_status(protocol.WAITING)
        self.create_timer(TICK, self.tick)
        where = f'resuming after episode {self.session.episode}' \
            if self.session.resumed_from else 'waiting for peers'
        self.get_logger().info(protocol.learner_ready_line(
            self.world.name, self.cfg.method.method, self.cfg.episodes, self.cfg.seed, where))

    def wire(self) -> None:
        """The node's publishers, subscriptions, advice clients and services."""
        self.action_pub = self.create_publisher(Int32MultiArray, protocol.ACTION,
                                                common.LOCKSTEP)
        self.summary_pub = self.create_publisher(DiagnosticStatus, protocol.EPISODE_SUMMARY,
                                                 common.LOCKSTEP)
        self.config_pub = self.create_publisher(String, protocol.SESSION_CONFIG,
                                                common.LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, protocol.DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.status_pub = self.create_publisher(DiagnosticStatus, protocol.SESSION_STATUS,
                                                common.LATCHED)
        self.session_pubs = [self.action_pub, self.summary_pub, self.config_pub, self.diag_pub]
        """What must be acknowledged before the session's end is announced."""
        self.flush_publishers = self.session_pubs + [self.status_pub]
        self.obs_sub = self.create_subscription(Float64MultiArray, protocol.OBSERVATION,
                                                self.on_observation, common.LOCKSTEP)
        self.mode_sub = self.create_subscription(DiagnosticStatus, protocol.MODE, self.on_mode,
                                                 common.DECISIONS)
        n = len(self.cfg.advisor_list)
        self.advice_clients = []
        for i in range(n):
            client = self.create_client(SetParameters, protocol.advice_service(i, n),
                                        qos_profile=common.ADVICE)
            client.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                           ServiceIntrospectionState.CONTENTS)
            self.advice_clients.append(client)
        if self.opts['wait_for_start']:
            self.create_service(Trigger, protocol.START, self.on_start)

    @property
    def session_id(self) -> str:
        return self.session.session_id

    # --- checkpoints -------------------------------------------------------------------------

    def save_checkpoint(self) -> None:
        path = self.opts['checkpoint_path']
        if path:
            checkpoint.write(path, self.session.checkpoint())

    def load_checkpoint(self) -> None:
        import os
        path = self.opts['checkpoint_path']
        if not path:
            raise ConfigError('resume', 'needs checkpoint_path (the file to resume from)')
        if not os.path.exists(path):
            self.get_logger().warning(f'--resume: no checkpoint at {path} yet; the session '
                                      'starts at episode 1')
            return
        ckpt = checkpoint.read(path)
        checkpoint.check_resumable(ckpt, self.cfg.to_mapping(), self.core.q.shape, path)
        self.session.restore(ckpt)

    # --- start -----------------------------------------------------------------------------

    def begin_session(self) -> None:
        self.publish_status(protocol.RUNNING)
        episode = self.session.episode
        self.get_logger().info('session started' if not self.session.resumed_from else
                               f'session resumed at episode {episode + 1}')
        self.session.begin()

    def on_start(self, _request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        if self.session.phase != CONNECTING:
            response.success, response.message = True, 'session under way'
            return response
        missing = self.peers.missing_peers()
        if missing:
            response.success = False
            response.message = 'waiting for ' + ', '.join(missing)
            return response
        self.start_requested = True
        if self.settings.verdict != '':
            # The tick starts the session once the peers' settings are checked (the caller
            # calls again; the next reply says the session is under way).
            response.success = False
            response.message = "checking the peers' settings against this learner's"
            return response
        self.begin_session()
        response.success, response.message = True, 'session started'
        return response

    def fail(self, message: str) -> None:
        self.get_logger().error(message)
        self.report(protocol.SESSION_STATUS_NAME, DiagnosticStatus.ERROR, message)
        self.exit_code, self.finished = common.EXIT_FAILED, True
        self.session.phase = DONE
        self.publish_status(protocol.FAILED, message)

    def publish_status(self, state: str, reason: str = '') -> None:
        """The session's state on session_status (latched): the other nodes end with it.
        Published at each change of state and, running, after an episode once STATUS_PERIOD
        has passed."""
        self.session_state, self.status_at = state, time.monotonic()
        status = protocol.SessionStatus(self.session_id, state, time.time_ns(),
                                        self.cfg.episodes, len(self.session.rows), self.record,
                                        self.exit_code, reason)
        level = {protocol.FAILED: DiagnosticStatus.ERROR,
                 protocol.STOPPED: DiagnosticStatus.WARN}.get(state, DiagnosticStatus.OK)
        msg = DiagnosticStatus(level=level, name=protocol.SESSION_STATUS_NAME,
                               hardware_id=self.requester, message=status.message())
        msg.values = common.key_values(status.values())
        self.status_pub.publish(msg)

    def on_exit(self) -> None:
        if self.session_state in protocol.BEGUN:
            # A signal: the session may be resumed (--resume), so it is not over for the
            # nodes serving it.
            self.publish_status(protocol.STOPPED)

    # --- the time-outs ---------------------------------------------------------------------

    def tick(self) -> None:
        now = time.monotonic()
        phase = self.session.phase
        if phase == CONNECTING:
            self.tick_connecting(now)
        elif phase == DONE:
            self.end_session(now)
        else:
            self.replay_summaries(now)
            self.tick_running(now, phase)

    def tick_connecting(self, now: float) -> None:
        peers = self.peers
        peers.poll_recorder(now)
        missing = peers.peers_missing()
        waited = now - peers.created
        if not missing:
            # Checked as soon as the peers are there, so that ~/start (ccrl launch) usually
            # finds it done; the session begins once it passed and the start is requested.
            verdict = self.settings.poll(now)
            if verdict:
                args = ' '.join(self.peers.session_args())
                self.fail("the session's nodes were started with other settings than this "
                          f'learner: {verdict}; start every node with the same parameter file '
                          f'and -p values ({args}), this learner too')
                return
            if verdict == '' and self.start_requested:
                self.begin_session()
                return
        if waited > self.opts['peer_timeout'] and (missing or not self.start_requested):
            what = ', '.join(dict.fromkeys(w for _n, w in missing)) if missing else \
                'a ~/start call'
            no_bag = (f'the launch argument record:=false of {self.opts["launched_by"]}'
                      if self.opts['launched_by'] else '-p record:=false')
            hint = (f'; to run without a bag: {no_bag}'
                    if any(n == 'recorder' for n, _w in missing) else '')
            self.fail(f'gave up after {self.opts["peer_timeout"]:g} s waiting for '
                      f'{what}{hint}')
        elif missing and not self.opts['wait_for_start'] and waited >= FIRST_REPORT:
            peers.report_peers(now, missing)

    def tick_running(self, now: float, phase: int) -> None:
        session = self.session
        if phase == WAIT_ADVICE and self.call is not None and now > self.call[2]:
            rid, future, _, who = self.call
            self.call = None
            client = self.advice_clients[who]
            client.remove_pending_request(future)
            session.advice_timed_out(
                f'no reply to advice request {rid} from {client.srv_name} within '
                f'{self.opts["advice_timeout"]:g} s: '
                + ('asking the next' if session.ask_left else 'acting alone'))
        elif phase in (WAIT_RESET, WAIT_OBS) and now - self.sent_at > self.opts['step_timeout']:
            gone = self.obs_sub.get_publisher_count() < 1
            self.fail(f'no observation for episode {session.episode} step '
                      f'{session.expected_step()} within {self.opts["step_timeout"]:g} s: the '
                      f'simulator {"is gone" if gone else "does not answer"}; giving up')
        elif phase == WAIT_MODE and \
                now - session.mode_wait_since > self.opts['supervisor_timeout']:
            session.fallback_episode()

    # --- what the node receives --------------------------------------------------------------

    def on_mode(self, msg: DiagnosticStatus) -> None:
        values = common.kv_dict(msg.values)
        try:
            episode, mode, done, instance = protocol.parse_decision(values)
        except (KeyError, ValueError, OverflowError) as err:
            self.get_logger().error(f'malformed mode message ignored ({err}): {values}',
                                    throttle_duration_sec=1.0)
            return
        if not 1 <= episode <= self.cfg.episodes:
            self.get_logger().error(f'mode message for episode {episode} ignored: outside '
                                    f'1..{self.cfg.episodes}', throttle_duration_sec=1.0)
            return
        try:
            order = protocol.parse_order(values, self.session.n_advisors)
        except ValueError as err:
            self.get_logger().error(f'mode message for episode {episode} ignored: {err}',
                                    throttle_duration_sec=1.0)
            return
        decision = Assignment(episode, mode, order, ir=protocol.get_float(values, 'ir'),
                              ml=protocol.get_int(values, 'ml'),
                              fallback=values.get('fallback') == 'true')
        self.session.take_decision(decision, values.get('session', ''), instance, done)

    def on_observation(self, msg: Float64MultiArray) -> None:
        why = protocol.observation_problem(msg.data, self.size)
        if why:
            self.get_logger().error(f'malformed observation ignored: {why}',
                                    throttle_duration_sec=1.0)
            return
        obs = protocol.Observation.of(msg.data)
        episode, step = int(obs.episode), int(obs.step)
        if not self.session.observe(episode, step, obs.cell, obs.reward, int(obs.event),
                                    obs.is_terminal, obs.ended):
            self.get_logger().warning(f'unexpected observation (episode {episode}, step {step})'
                                      ' ignored', throttle_duration_sec=1.0)

    def after_spin(self) -> None:
        # The reply is picked up here, right after the spin that received it, rather than by a
        # done-callback: that would be one more executor task per request (measured slower).
        call = self.call
        if call is not None and call[1].done():
            self.on_advice(call[0], call[1])

    def on_advice(self, rid: int, future: Any) -> None:
        """An advice reply: decoded, its faults counted, then the session goes on."""
        session = self.session
        if not session.awaits(rid):
            return  # a late reply to a request that timed out
        self.call = None
        advice = importance = None
        try:
            results = future.result().results
        except Exception as err:  # noqa: BLE001 - a failed call is "no advice", not a crash
            session.fault('advice_bad_replies', f'advice request {rid} failed: {err}')
            results = None
        if results is not None and len(results) != 1:
            session.fault('advice_bad_replies', f'reply to advice request {rid} holds '
                          f'{len(results)} results, expected 1: acting alone',
                          f'n{len(results)}')
        elif results is not None:
            advice, importance = self.decode_reply(rid, results[0])
        session.advice(advice, importance)

    def decode_reply(self, rid: int, result: Any) -> tuple[int | None, float | None]:
        """(the move, the teacher's importance) of a reply's one result; a fault counted for a
        reply that is not a move for this request."""
        session = self.session
        mine, advice, why = protocol.parse_advice_reply(result.successful, result.reason, rid)
        importance = protocol.split_importance(result.reason)[1] if mine else None
        if not mine:
            session.fault('advice_bad_replies', f'reply to request {rid} carries another '
                          f'request id ({result.reason[:80]!r}): ignored', 'id')
            advice = None
        elif advice is None and result.successful:
            session.fault('advice_bad_replies', f'reply to request {rid}: {why}: acting alone',
                          why.split(' ')[0])
        elif session.watching and importance is None:
            session.fault('advice_bad_replies', f"reply to request {rid} lacks the teacher's "
                          f'importance (needed by method {self.cfg.method.method}): acting '
                          'alone', 'importance')
        return advice, importance

    # --- what the session sends (its Ports) --------------------------------------------------

    def send_action(self, episode: int, step: int, move: int) -> None:
        self.action_msg.data = protocol.action_data(episode, step, move)
        if not self.publish(self.action_pub, self.action_msg):
            self.fail('cannot publish the next action: giving up')
        self.sent_at = time.monotonic()

    def send_reset(self, episode: int) -> None:
        self.send_action(episode, 0, protocol.RESET)

    def advisor_ready(self, who: int) -> bool:
        return self.advice_clients[who].service_is_ready()

    def advisor_name(self, who: int) -> str:
        return self.advice_clients[who].srv_name

    def send_request(self, who: int, request_id: int, episode: int, step: int,
                     cell: tuple[int, int, int]) -> None:
        fields_ = protocol.request_fields(episode, step, cell, self.requester, request_id,
                                          self.cfg.seed)
        request = SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in fields_.items()])
        future = self.advice_clients[who].call_async(request)
        self.call = (request_id, future, time.monotonic() + self.opts['advice_timeout'], who)

    def log_fault(self, key: str, text: str) -> None:
        """Log an advice fault, at most one line a second per kind (``key``)."""
        now = time.monotonic()
        last, muted = self.fault_log.get(key, (-math.inf, 0))
        if now - last < FAULT_LOG_PERIOD:
            self.fault_log[key] = (last, muted + 1)
            return
        self.fault_log[key] = (now, 0)
        self.get_logger().warning(text + (f' ({muted} more like it not logged)' if muted
                                          else ''))

    def episode_ended(self, row: dict[str, Any]) -> None:
        # Checkpoint first: a supervisor never knows of an episode the checkpoint lacks.
        self.save_checkpoint()
        self.publish_summary(row)
        if self.session_state == protocol.RUNNING and \
                time.monotonic() - self.status_at >= STATUS_PERIOD:
            self.publish_status(protocol.RUNNING)  # episodes_done as the run goes
        n, faults = row['episode'], self.session.faults
        if sum(faults.values()):
            self.report(protocol.LEARNER_ADVICE, DiagnosticStatus.WARN,
                        f'episode {n}: {sum(faults.values())} of {row["requests"]} advice '
                        'requests unavailable through a fault ('
                        + ', '.join(f'{k} {v}' for k, v in faults.items() if v) + ')')
        every = self.opts['log_every']
        if every and n % every == 0:
            self.get_logger().info(f'episode {n}/{self.cfg.episodes}: {row["steps"]} steps, '
                                   f'{MODE_NAMES[row["mode"]]}, {self.session.rate():.0f} '
                                   'steps/s')

    def supervisor_back(self, episode: int) -> None:
        self.get_logger().info(f'supervisor back: episode {episode} follows its decision again')
        self.report(protocol.LEARNER_SUPERVISOR, DiagnosticStatus.OK,
                    f'following the supervisor again from episode {episode}')

    def supervisor_lost(self, episode: int, waited: float) -> None:
        text = (f'no decision of the supervisor for episode {episode} within {waited:.1f} s: '
                'learning autonomously until it is back')
        self.get_logger().warning(text)
        self.report(protocol.LEARNER_SUPERVISOR, DiagnosticStatus.WARN, text)

    def session_done(self) -> None:
        session = self.session
        elapsed = session.elapsed()
        extra = (f', {session.fallback_episodes} episodes learned without the supervisor'
                 if session.fallback_episodes else '')
        self.get_logger().info(protocol.session_done_line(
            self.cfg.episodes, session.total_steps, elapsed, session.rate(),
            sum(r['helped'] for r in session.rows), extra))
        if self.opts['results_path']:
            checkpoint.write_results(self.opts['results_path'], session.results(elapsed))
        if self.opts['readers'] > 1 or self.record:
            # A recorder reads along: at the end of the session wait until it acknowledged
            # everything, at once normally, up to its DDS lease when it is stalled (it stays
            # matched that long, dds.RECORDER_LEASE).
            self.drain_timeout = float(RECORDER_LEASE)
        # The end is announced only once everything before it is acknowledged, so a node that
        # learns of it (the recorder, about to close its bag) has all the learner sent.
        self.ending = ('acks', time.monotonic() + self.drain_timeout)
        self.end_session(time.monotonic())

    # --- summaries and the session's end -------------------------------------------------

    def publish_summary(self, row: dict[str, Any], replay: bool = False) -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=protocol.EPISODE_STATUS,
                                  hardware_id=self.requester,
                                  message=protocol.summary_message(row, replay))
        status.values = common.key_values(protocol.summary_values(row, self.session_id,
                                                                  replay))
        self.summary_pub.publish(status)

    def replay_summaries(self, now: float) -> None:
        """Republish the summaries the current supervisor lacks (LearnerSession.replay)."""
        rows = self.session.replay(now)
        if not rows:
            return
        done, have = self.session.supervisor_has(), len(self.session.rows)
        self.get_logger().info(f'supervisor {self.session.sup_current} has {done} of {have} '
                               f'episodes: republishing the summaries of {done + 1}..{have}')
        for row in rows:
            self.publish_summary(row, replay=True)

    def report(self, name: str, level: int, message: str) -> None:
        status = DiagnosticStatus(level=level, name=name, message=message,
                                  hardware_id=self.requester)
        status.values = common.key_values({
            'episode': self.session.episode, 'fallback': self.session.fallback,
            'fallback_episodes': self.session.fallback_episodes})
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def end_session(self, now: float) -> None:
        """Announce the session's end once the last messages are acknowledged, then finish
        once the announcement is (each bounded by drain_timeout); from the tick, never
        blocking."""
        if self.finished or self.ending is None:
            return
        stage, deadline = self.ending
        if stage == 'acks':
            if not self.acked(self.session_pubs) and now < deadline:
                return
            self.publish_status(protocol.DONE)
            self.ending = ('status', now + self.drain_timeout)
            return
        if self.acked([self.status_pub]) or now > deadline:
            self.finished = True


def main(args: list[str] | None = None) -> None:
    argv, resume = resume_flag(list(sys.argv if args is None else args))
    sys.exit(common.run_node('learner', lambda: LearnerNode(resume=resume), argv,
                             spin_period=TICK, help_text=help_text,
                             own_process=args is None))


def help_text() -> str:
    return common.usage('learner', __doc__, common.node_parameters(SECTIONS, EXTRAS, False),
                        '[--resume]')


if __name__ == '__main__':
    main()
