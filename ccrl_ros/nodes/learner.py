"""The learner node: the robot's learning mind, driving the session over the lockstep.

It holds a :class:`~ccrl_ros.core.agent.Learner` (Q table, Boltzmann exploration, the IA width
test) and runs it from messages, the same calls in the same order as the reference loop
:func:`ccrl_ros.core.session.run_session`:

    for episode n: wait for the supervisor's ``mode`` of episode n  -> begin_episode(n, guided)
        action [n, 0, -1] (reset)       -> observation of step 0 (the start cell)
        per step t: wants_advice(s)? -> request_advice (call_async; the reply, a failure or the
                    advice timeout continue the step) -> act(s, t, asked, advice)
                    action [n, t, a]     -> observation of step t+1 -> learn(s, a, outcome)
        at done: checkpoint, then publish episode_summary (the supervisor decides n+1 from it)

Several advisors (``n_advisors`` > 1): one client per advisor, on ``advisor_<i>/request_advice``.
Each decision carries the supervisor's ranking (``order``, most trusted first); a request goes
to the first of them, and to the next whenever one has no advice (it cannot see the robot, or
a fault), exactly as :func:`ccrl_ros.core.advisor.pick_advisor` picks in the reference loop.
The summary reports ``helped_by`` (executed answers per advisor) so the supervisor can charge
the episode to its main advisor.

The budgeted baselines run here too (``budget_left`` is checkpointed). For the
teacher-initiated importance and mistake methods the teacher watches every step while the
budget lasts: each step is sent to advisor 0, whose reply carries its importance of the state
(`` importance=<x>``), and the learner's rule decides whether the step was a request, as the
reference loop does with :meth:`~ccrl_ros.core.advisor.SimulatedAdvisor.importance`.

Nothing here blocks: every stage continues from a callback (observation, mode, the advice
future polled after each spin, a 20 Hz timer for readiness and the timeouts), and the main
loop only spins. The learner publishes the whole SessionConfig latched on ``session_config``
so a bag is a complete record, and exits (code 0) after the last episode, having waited
(bounded) until its last messages were acknowledged.

Start. The learner first waits until its peers are there (the simulator and supervisor matched
on the lockstep topics, the advisor's service when the method asks, and with ``record`` --
the shipped parameter file sets it -- the recorder: its ``recorder/status`` lists every topic
of the session as matched, and this node's writers matched every reader the graph knows of),
so under ``ros2 run`` the nodes may start in any order, the recorder last included, and the
bag misses nothing. While it waits it says, at once and every PEER_REPORT seconds, which nodes
are missing and the ``ros2 run`` line of each (with its own parameter files and namespace);
after ``peer_timeout`` it gives up (exit 1), naming ``-p record:=false`` to run without a bag.
With ``wait_for_start`` it then also waits for a call of its ``~/start`` (std_srvs/Trigger)
service, which is how ``ccrl launch`` holds it until the recorder has subscribed to every
topic. ``~/start`` answers success only once the session is under way; otherwise its message
says what is missing.

The session on the wire. ``session_status`` (latched, msg_docs/session_status.md) says
``waiting``, ``running``, then ``done`` -- only once every reader acknowledged the last
messages -- or ``failed`` / ``stopped``, with the session's identity (kept in the checkpoint,
so ``--resume`` continues the same session). The other nodes exit on ``done`` or ``failed``.

Faults (docs/reliability.md has the table, test/test_faults_*.py the proofs):

* Advisor gone, hung, slow or answering garbage: a request with no advisor matched, no reply
  within ``advice_timeout``, or a reply that is not a move 0..5 for *this* request id is
  "advice unavailable": the learner acts alone on that step and goes on. Each is counted in
  the episode summary (``advice_timeouts``, ``advice_bad_replies``, ``advice_no_service``),
  logged, and reported on ``/diagnostics`` (``ccrl learner: advice``, WARN). A restarted
  advisor is used again as soon as its service is matched.
* Supervisor gone: a learner that waited ``supervisor_timeout`` seconds for the decision of
  the next episode runs it *autonomously* (mode 0, ``fallback: true`` in its summary and
  results), says so on ``/diagnostics`` (``ccrl learner: supervisor``, WARN) and waits for the
  supervisor again before each following episode. A (re)started supervisor that has fewer
  episodes than the learner (its decisions carry ``episodes_done``) gets the missing
  summaries republished (``replay: true``), rebuilds its state from them and decides the next
  episode; from then on the learner follows it again (OK on ``/diagnostics``).
* Learner killed: with ``checkpoint_path`` set, the Q table and the session state are written
  after every episode (temporary file, then rename: the file is always a complete
  checkpoint), *before* the summary is published. ``--resume`` (or ``resume:=true``) continues
  from the last completed episode; since every random draw is a function of (seed, episode,
  step), the completed session equals an uninterrupted one.
* Simulator gone: no observation within ``step_timeout`` seconds of an action ends the node
  with an error line and exit code 1.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.service_introspection import ServiceIntrospectionState
from std_msgs.msg import Float64MultiArray, Int32MultiArray, String
from std_srvs.srv import Trigger

from ccrl_ros.core.agent import Learner, StepOutcome
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_NAMES, MODE_REJECTED
from ccrl_ros.dds import RECORDER_LEASE
from ccrl_ros.core.world import EVENT_GOAL, load_world
from ccrl_ros.errors import ConfigError
from ccrl_ros.nodes import common
from ccrl_ros import fields, protocol
from ccrl_ros.protocol import FAULTS, split_importance

SECTIONS = ('world', 'episodes', 'seed', 'sp_definition', 'env', 'learner', 'advisor',
            'advisors', 'method')
EXTRAS = {
    'wait_for_start': (False, fields.flag(
        'Hold the first episode until ~/start (std_srvs/Trigger) is called, e.g. by ccrl '
        'launch once the recorder is subscribed.')),
    'record': (False, fields.flag(
        'Expect a recorder: the session starts only once the recorder (its recorder/status '
        'service) has subscribed to every topic of the session and this node\'s writers '
        'matched it, so the bag is complete whatever order the nodes start in. The shipped '
        'parameter file says true; false: run without a bag.')),
    'peer_timeout': (60.0, fields.number(
        'Seconds to wait for the simulator, supervisor, advisor and (record) the recorder '
        'before giving up (exit 1).', 0.0, 86400.0, lo_open=True, dynamic=True)),
    'advice_timeout': (60.0, fields.number(
        'Seconds to wait for an advice reply; then the step is taken alone and counted as '
        'advice unavailable. Keep it above the teleop advisor\'s timeout.', 0.0, 86400.0,
        lo_open=True, dynamic=True)),
    'step_timeout': (10.0, fields.number(
        'Seconds to wait for the observation of an action; then the simulator is taken for '
        'gone and the node exits 1.', 0.0, 86400.0, lo_open=True, dynamic=True)),
    'supervisor_timeout': (5.0, fields.number(
        'Seconds to wait for the supervisor\'s decision of the next episode; then the episode '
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
        'Name sent with each advice request (empty: the node\'s full name).')),
    'readers': (1, fields.number(
        'Readers (writer side) the action and episode_summary publishers must have matched '
        'before the session starts: 1 = the simulator / supervisor; ccrl launch sets 2 when '
        'it records, so the recorder cannot miss the first messages.', 1, 64,
        integer=True)),
    'log_every': (25, fields.number(
        'Log a progress line every this many episodes (0: only at the end).', 0, 10 ** 6,
        integer=True, dynamic=True)),
}
READER_GRACE = 3.0
"""Seconds the session waits for a reader only the graph knows of (see writer_ready)."""
PEER_REPORT = 5.0
"""Seconds between two reports of the peers still missing at start."""
CALL_RETRY = 1.0
"""Seconds before an unanswered recorder/status call is sent again (the first may have gone
to the ghost of a killed recorder)."""

CONNECTING, WAIT_MODE, WAIT_RESET, WAIT_OBS, WAIT_ADVICE, DONE = range(6)
CHECKPOINT_VERSION = 2
CHECKPOINT_MAGIC = b'CCRL-LEARNER-CHECKPOINT\n'
"""A checkpoint: this line, the length of a JSON header (8 bytes, little-endian), the header
(session config, per-episode rows, counters, the Q table's shape), the Q table (float64)."""
REPLAY_GRACE = 1.0
"""Seconds a supervisor may lack summaries before they are republished (and between two
republications)."""
REPLAY_TRIES = 3
"""Republications to one supervisor without progress before it is taken for gone."""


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
        self.core = Learner(self.cfg, self.world.n_states)
        self.asks = self.cfg.method.method != 'autonomous'
        self.requester = self.opts['requester'] or self.get_fully_qualified_name()

        self.action_pub = self.create_publisher(Int32MultiArray, protocol.ACTION,
                                                common.LOCKSTEP)
        self.summary_pub = self.create_publisher(DiagnosticStatus, protocol.EPISODE_SUMMARY,
                                                 common.LOCKSTEP)
        self.config_pub = self.create_publisher(String, protocol.SESSION_CONFIG, common.LATCHED)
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
        self.n_advisors = len(self.cfg.advisor_list)
        self.advice_clients = []
        for i in range(self.n_advisors):
            client = self.create_client(SetParameters,
                                        protocol.advice_service(i, self.n_advisors),
                                        qos_profile=common.ADVICE)
            client.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                           ServiceIntrospectionState.CONTENTS)
            self.advice_clients.append(client)
        self.client = self.advice_clients[0]
        if self.opts['wait_for_start']:
            self.create_service(Trigger, protocol.START, self.on_start)
        self.record = self.opts['record']
        self.recorder_client = (self.create_client(Trigger, protocol.RECORDER_STATUS)
                                if self.record else None)
        self.recorder_call: tuple[Any, float] | None = None
        self.recorder_missing: list[str] = ['recorder']
        """What the recorder lacks (its status reply), ['recorder'] while it is not there."""
        self.last_report = -math.inf
        self.unmatched_since: dict[str, float] = {}
        self.session_id = protocol.new_session_id()
        self.session_state = ''
        self.ending: tuple[str, float] | None = None
        """At the end: ('acks' | 'status', deadline) while the last messages, then the
        session's end, are being acknowledged."""

        self.phase = CONNECTING
        self.start_requested = not self.opts['wait_for_start']
        self.created = time.monotonic()
        self.decisions: dict[int, dict[str, str]] = {}
        self.decision: dict[str, str] = {}
        self.episode = 0
        self.t = 0
        self.state = 0
        self.last_action = 0
        self.next_request_id = 1
        self.pending: tuple[int, Any, float, int] | None = None
        """The advice call in flight: (request id, future, deadline, advisor index)."""
        self.order: tuple[int, ...] = tuple(range(self.n_advisors))
        """The episode's ranking of the advisors (the supervisor's Decision.order)."""
        self.ask_left: list[int] = []
        """Advisors still to ask for this step's request, in ranking order."""
        self.watching = False
        """This step's call only asks the teacher's importance (teacher-initiated baselines):
        the learner's rule then decides whether it is a request."""
        self.rows: list[dict[str, Any]] = []
        self.total_steps = 0
        self.elapsed_before = 0.0
        self.t_start = 0.0
        self.sent_at = 0.0
        self.mode_wait_since = 0.0
        self.faults = dict.fromkeys(FAULTS, 0)
        self.fault_log: dict[str, tuple[float, int]] = {}
        self.fallback = False
        self.fallback_episodes = 0
        self.supervisors: dict[str, int] = {}
        """Supervisor instance -> the most episodes it said it has (from its decisions)."""
        self.sup_current = ''
        self.behind_since = 0.0
        self.replay_key: tuple[str, int] = ('', 0)
        self.replays = 0
        self.resumed_from = 0
        self.action_msg = Int32MultiArray(layout=action_layout(), data=[0, 0, 0])
        if resume or self.opts['resume']:
            self.load_checkpoint()
        self.config_pub.publish(String(data=protocol.encode_session_config(self.cfg)))
        self.publish_status(protocol.WAITING)
        self.create_timer(0.05, self.tick)
        where = f'resuming after episode {self.episode}' if self.resumed_from else \
            'waiting for peers'
        self.get_logger().info(protocol.learner_ready_line(
            self.world.name, self.cfg.method.method, self.cfg.episodes, self.cfg.seed, where))

    # --- checkpoints -------------------------------------------------------------------------

    def save_checkpoint(self) -> None:
        path = self.opts['checkpoint_path']
        if not path:
            return
        q = self.core.q
        state = {'version': CHECKPOINT_VERSION, 'config': self.cfg.to_mapping(),
                 'episode': self.episode, 'rows': self.rows, 'total_steps': self.total_steps,
                 'elapsed_s': self.elapsed(), 'next_request_id': self.next_request_id,
                 'budget_left': self.core.budget_left, 'q_shape': list(q.shape),
                 'session': self.session_id}
        head = json.dumps(state, default=str).encode()
        if os.path.dirname(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = f'{path}.tmp{os.getpid()}'
        # Temporary file + rename: a kill at any moment leaves the old or the new checkpoint,
        # whole. No fsync: against a killed process the page cache is enough (fsync only
        # helps against power loss). Raw bytes, not np.savez: under 1 ms instead of ~4.
        with open(tmp, 'wb') as fh:
            fh.write(CHECKPOINT_MAGIC + len(head).to_bytes(8, 'little') + head)
            fh.write(np.ascontiguousarray(q, dtype='<f8').tobytes())
        os.replace(tmp, path)

    def load_checkpoint(self) -> None:
        path = self.opts['checkpoint_path']
        if not path:
            raise ConfigError('resume', 'needs checkpoint_path (the file to resume from)')
        if not os.path.exists(path):
            self.get_logger().warning(f'--resume: no checkpoint at {path} yet; the session '
                                      'starts at episode 1')
            return
        try:
            with open(path, 'rb') as fh:
                blob = fh.read()
            if not blob.startswith(CHECKPOINT_MAGIC):
                raise ValueError('not a ccrl_ros learner checkpoint')
            start = len(CHECKPOINT_MAGIC) + 8
            end = start + int.from_bytes(blob[len(CHECKPOINT_MAGIC):start], 'little')
            state = json.loads(blob[start:end].decode())
            q = np.frombuffer(blob[end:], dtype='<f8').astype(np.float64).reshape(
                tuple(state['q_shape']))
            theirs = dict(state['config'])
            episode = int(state['episode'])
            rows = list(state['rows'])
            counters = (int(state['total_steps']), float(state['elapsed_s']),
                        int(state['next_request_id']), int(state['budget_left']))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
            raise ConfigError('checkpoint_path', f'{path} is not a readable checkpoint '
                              f'({type(err).__name__}: {err})') from None
        if state.get('version') != CHECKPOINT_VERSION:
            raise ConfigError('checkpoint_path', f'{path}: checkpoint version '
                              f'{state.get("version")!r}, expected {CHECKPOINT_VERSION}')
        # Compared as the checkpoint stores it (the JSON of to_mapping), field by field.
        mine = json.loads(json.dumps(self.cfg.to_mapping(), default=str))
        if theirs != mine:
            diffs = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
            raise ConfigError('checkpoint_path', f'{path} is a checkpoint of another session '
                              f'(differs in {", ".join(diffs)})')
        if q.shape != self.core.q.shape or len(rows) != episode:
            raise ConfigError('checkpoint_path', f'{path}: inconsistent checkpoint (Q table '
                              f'{q.shape}, {len(rows)} rows for {episode} episodes)')
        self.core.q[:] = q
        self.episode = episode
        self.rows = rows
        (self.total_steps, self.elapsed_before, self.next_request_id,
         self.core.budget_left) = counters
        self.fallback_episodes = sum(1 for r in rows if r.get('fallback'))
        self.resumed_from = episode
        # The same session goes on: the nodes serving it keep serving it.
        session = state.get('session')
        if isinstance(session, str) and session.isalnum() and 0 < len(session) <= 64:
            self.session_id = session

    # --- start -----------------------------------------------------------------------------

    def peers_missing(self) -> list[tuple[str, str]]:
        """(node to start, what is missing) for every peer the session still waits for; the
        node is 'simulator', 'supervisor', 'advisor <i>' or 'recorder'."""
        missing = []
        readers = self.opts['readers']
        if not self.writer_ready(self.action_pub, readers):
            missing.append(('simulator', 'simulator (action)' if readers == 1 else
                            f'{readers} readers of action (simulator, recorder)'))
        if self.obs_sub.get_publisher_count() < 1:
            missing.append(('simulator', 'simulator (observation)'))
        if not self.writer_ready(self.summary_pub, readers):
            missing.append(('supervisor', 'supervisor (episode_summary)' if readers == 1 else
                            f'{readers} readers of episode_summary (supervisor, recorder)'))
        if self.mode_sub.get_publisher_count() < 1:
            missing.append(('supervisor', 'supervisor (mode)'))
        if self.asks:
            missing += [(f'advisor {i}', f'advisor ({c.srv_name})')
                        for i, c in enumerate(self.advice_clients) if not c.service_is_ready()]
        if self.record:
            missing += [('recorder', what) for what in self.recorder_missing]
        return missing

    def writer_ready(self, pub: Any, readers: int) -> bool:
        """At least ``readers`` readers matched, and every reader the graph knows of, but
        for READER_GRACE seconds at most: a reader that never matches (its QoS incompatible,
        e.g. a transient-local ``ros2 topic echo``) must not hold the session."""
        if pub.get_subscription_count() < readers:
            return False
        if common.every_reader_matched(self, pub, readers):
            self.unmatched_since.pop(pub.topic_name, None)
            return True
        now = time.monotonic()
        since = self.unmatched_since.setdefault(pub.topic_name, now)
        if now - since < READER_GRACE:
            return False
        if since > 0:
            self.get_logger().warning(f'{pub.topic_name}: a reader the graph knows of has not '
                                      f'matched for {READER_GRACE:g} s (incompatible QoS?): '
                                      'not waiting for it')
            self.unmatched_since[pub.topic_name] = -math.inf
        return True

    def missing_peers(self) -> list[str]:
        return list(dict.fromkeys(what for _node, what in self.peers_missing()))

    def recorder_needs(self) -> list[str]:
        """The topics the recorder must have matched (with every publisher) before the
        session starts."""
        topics = [self.resolve_topic_name(t) for t in protocol.LEARNER_RECORDED]
        if self.asks:
            topics += [self.events_topic(c) for c in self.advice_clients]
        return topics

    def events_topic(self, client: Any) -> str:
        """The (absolute) topic of the introspection events of an advice client."""
        return protocol.events_topic(self.resolve_service_name(client.srv_name))

    def poll_recorder(self, now: float) -> None:
        """Ask the recorder (recorder/status, asynchronously) what it has matched."""
        client = self.recorder_client
        if client is None:
            return
        if self.recorder_call is not None:
            future, sent = self.recorder_call
            if not future.done():
                if now - sent > CALL_RETRY:
                    client.remove_pending_request(future)
                    self.recorder_call = None
                return
            self.recorder_call = None
            try:
                reply = future.result()
            except Exception as err:  # noqa: BLE001 - a failed call: ask again
                self.recorder_missing = [f'recorder (status call failed: {err})']
                return
            if not reply.success:
                self.recorder_missing = ['recorder (its bag is not open)']
                return
            have = protocol.decode_matched(True, reply.message)
            lacking = [t for t in self.recorder_needs() if t not in have]
            for client_ in self.advice_clients if self.asks else []:
                # The learner's client and the advisor's server both publish the events:
                # both must exist for "matched with every publisher" to cover them.
                topic = self.events_topic(client_)
                if topic not in lacking and self.count_publishers(topic) < 2:
                    lacking.append(topic)
            self.recorder_missing = ([f'recorder (not yet subscribed to {", ".join(lacking)})']
                                     if lacking else [])
            return
        if not client.service_is_ready():
            self.recorder_missing = ['recorder']
            return
        self.recorder_call = (client.call_async(Trigger.Request()), now)

    def run_line(self, node: str) -> str:
        """The command line that starts ``node`` ('simulator', 'advisor 1', ...) with this
        learner's parameter files and namespace."""
        from ccrl_ros.resources import config_path
        executable, _, index = node.partition(' ')
        argv = common.launch_argv()
        files = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == '--params-file']
        files = [os.path.abspath(f) for f in files] or [config_path('ccrl_nodes.yaml')]
        parts = ['ros2 run ccrl_ros', executable, '--ros-args']
        parts += [f'--params-file {f}' for f in files]
        if self.get_namespace() != '/':
            parts.append(f'-r __ns:={self.get_namespace()}')
        if index and self.n_advisors > 1:
            parts.append(f'-r __node:=advisor_{index} -p index:={index}')
        return ' '.join(parts)

    def report_peers(self, now: float, missing: list[tuple[str, str]]) -> None:
        """Say which peers are missing and how to start them: at once, then every
        PEER_REPORT seconds."""
        if now - self.last_report < PEER_REPORT:
            return
        self.last_report = now
        waited = now - self.created
        nodes = list(dict.fromkeys(n for n, _w in missing))
        # A node is named; one that is there but not ready yet says what it lacks.
        running = {n: w for n, w in missing if n == 'recorder' and w != 'recorder'}
        what = ', '.join(running.get(n, 'advisor' if n.startswith('advisor') and
                                     self.n_advisors == 1 else n) for n in nodes)
        lines = [f'waiting for {what} ({waited:.0f} s of {self.opts["peer_timeout"]:g} s)'
                 + ('; start in a terminal each:' if set(nodes) - set(running) else '')]
        for node in nodes:
            if node in running:
                continue
            line = '  ' + self.run_line(node)
            if node.startswith('advisor'):
                line += '   (a person advising: teleop_advisor instead of advisor)'
            elif node == 'recorder':
                line += '   (or no bag: restart this learner with -p record:=false)'
            lines.append(line)
        lines.append('  or stop this learner and start the whole system with: '
                     'ros2 launch ccrl_ros ccrl.launch.py')
        self.get_logger().info('\n'.join(lines))

    def begin_session(self) -> None:
        self.phase = WAIT_MODE
        self.publish_status(protocol.RUNNING)
        self.t_start = time.monotonic()
        self.mode_wait_since = self.t_start
        self.get_logger().info('session started' if not self.resumed_from else
                               f'session resumed at episode {self.episode + 1}')
        if self.episode >= self.cfg.episodes:
            self.finish()
            return
        self.try_begin_episode()

    def on_start(self, _request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        if self.phase != CONNECTING:
            response.success, response.message = True, 'session under way'
            return response
        missing = self.missing_peers()
        if missing:
            response.success = False
            response.message = 'waiting for ' + ', '.join(missing)
            return response
        self.start_requested = True
        self.begin_session()
        response.success, response.message = True, 'session started'
        return response

    def fail(self, message: str) -> None:
        self.get_logger().error(message)
        self.report(protocol.SESSION_STATUS_NAME, DiagnosticStatus.ERROR, message)
        self.exit_code, self.finished = 1, True
        self.phase = DONE
        self.publish_status(protocol.FAILED)

    def publish_status(self, state: str) -> None:
        """The session's state on session_status (latched): the other nodes end with it."""
        self.session_state = state
        status = protocol.SessionStatus(self.session_id, state, time.time_ns(),
                                        self.cfg.episodes, len(self.rows), self.record,
                                        self.exit_code)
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

    def tick(self) -> None:
        now = time.monotonic()
        phase = self.phase
        if phase == CONNECTING:
            self.poll_recorder(now)
            missing = self.peers_missing()
            if not missing and self.start_requested:
                self.begin_session()
            elif now - self.created > self.opts['peer_timeout']:
                what = ', '.join(dict.fromkeys(w for _n, w in missing)) if missing else \
                    'a ~/start call'
                hint = ('; to run without a bag: -p record:=false'
                        if any(n == 'recorder' for n, _w in missing) else '')
                self.fail(f'gave up after {self.opts["peer_timeout"]:g} s waiting for '
                          f'{what}{hint}')
            elif missing and not self.opts['wait_for_start'] and now - self.created >= 1.0:
                self.report_peers(now, missing)
            return
        if phase == DONE:
            self.end_session(now)
            return
        self.replay_summaries(now)
        if phase == WAIT_ADVICE and self.pending is not None and now > self.pending[2]:
            rid, future, _, who = self.pending
            self.advice_clients[who].remove_pending_request(future)
            self.advice_fault('advice_timeouts', f'no reply to advice request {rid} from '
                              f'{self.advice_clients[who].srv_name} within '
                              f'{self.opts["advice_timeout"]:g} s: '
                              + ('asking the next' if self.ask_left else 'acting alone'))
            self.pending = None
            self.ask()
        elif phase in (WAIT_RESET, WAIT_OBS) and now - self.sent_at > self.opts['step_timeout']:
            gone = self.obs_sub.get_publisher_count() < 1
            self.fail(f'no observation for episode {self.episode} step '
                      f'{0 if phase == WAIT_RESET else self.t + 1} within '
                      f'{self.opts["step_timeout"]:g} s: the simulator '
                      f'{"is gone" if gone else "does not answer"}; giving up')
        elif phase == WAIT_MODE and now - self.mode_wait_since > self.opts['supervisor_timeout']:
            self.begin_fallback_episode()

    # --- episodes --------------------------------------------------------------------------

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
            protocol.parse_order(values, self.n_advisors)
        except ValueError as err:
            self.get_logger().error(f'mode message for episode {episode} ignored: {err}',
                                    throttle_duration_sec=1.0)
            return
        session = values.get('session', '')
        if session and session != self.session_id:
            return  # a supervisor's decision for another (earlier) session
        if instance:
            self.sup_current = instance
            self.supervisors[instance] = max(self.supervisors.get(instance, 0), done)
        if episode < max(self.episode, 1):
            return  # history of a transient-local publisher, or a replay's decisions
        self.decisions[episode] = values
        if self.phase == WAIT_MODE:
            self.try_begin_episode()

    def replay_summaries(self, now: float) -> None:
        """Republish the summaries the current supervisor lacks, once it has lacked them for
        REPLAY_GRACE seconds (a summary in flight is answered in milliseconds), and again
        every REPLAY_GRACE while it stays behind (a republished summary can be lost if the
        supervisor's subscription was not matched yet; duplicates are ignored there)."""
        have = len(self.rows)
        done = self.supervisors.get(self.sup_current, have)
        if (self.sup_current, done) != self.replay_key:
            self.replay_key, self.replays = (self.sup_current, done), 0
        if done >= have:
            self.behind_since = 0.0
            return
        if not self.behind_since:
            self.behind_since = now
            return
        if now - self.behind_since < REPLAY_GRACE or self.replays >= REPLAY_TRIES:
            return  # in flight, or a supervisor that is gone: its successor starts anew
        self.behind_since = now
        self.replays += 1
        self.get_logger().info(f'supervisor {self.sup_current} has {done} of {have} episodes: '
                               f'republishing the summaries of {done + 1}..{have}')
        for row in self.rows[done:]:
            self.publish_summary(row, replay=True)

    def try_begin_episode(self) -> None:
        n = self.episode + 1
        decision = self.decisions.pop(n, None)
        if decision is None:
            return
        if self.fallback:
            self.fallback = False
            self.get_logger().info(f'supervisor back: episode {n} follows its decision again')
            self.report(protocol.LEARNER_SUPERVISOR, DiagnosticStatus.OK,
                        f'following the supervisor again from episode {n}')
        self.start_episode(n, decision)

    def begin_fallback_episode(self) -> None:
        n = self.episode + 1
        waited = time.monotonic() - self.mode_wait_since
        if not self.fallback:
            self.fallback = True
            text = (f'no decision of the supervisor for episode {n} within {waited:.1f} s: '
                    'learning autonomously until it is back')
            self.get_logger().warning(text)
            self.report(protocol.LEARNER_SUPERVISOR, DiagnosticStatus.WARN, text)
        self.fallback_episodes += 1
        self.start_episode(n, protocol.fallback_decision(n))

    def start_episode(self, n: int, decision: dict[str, str]) -> None:
        self.decision = decision
        self.order = protocol.parse_order(decision, self.n_advisors)
        self.core.begin_episode(n, int(decision['mode']) == MODE_GUIDED)
        self.faults = dict.fromkeys(FAULTS, 0)
        self.episode, self.t = n, 0
        self.phase = WAIT_RESET
        self.publish_action(protocol.RESET)

    def publish_action(self, move: int) -> None:
        self.action_msg.data = [self.episode, self.t, move]
        if not self.publish(self.action_pub, self.action_msg):
            self.fail('cannot publish the next action: giving up')
        self.sent_at = time.monotonic()

    def on_observation(self, msg: Float64MultiArray) -> None:
        d = msg.data
        why = protocol.observation_problem(d, self.size)
        if why:
            self.get_logger().error(f'malformed observation ignored: {why}',
                                    throttle_duration_sec=1.0)
            return
        obs = protocol.Observation.of(d)
        episode, step = int(obs.episode), int(obs.step)
        expected = 0 if self.phase == WAIT_RESET else self.t + 1
        if self.phase not in (WAIT_RESET, WAIT_OBS) or episode != self.episode \
                or step != expected:
            self.get_logger().warning(f'unexpected observation (episode {episode}, step {step})'
                                      ' ignored', throttle_duration_sec=1.0)
            return
        state = self.world.index(obs.cell)
        if self.phase == WAIT_RESET:
            self.state = state
            self.next_step()
            return
        outcome = StepOutcome(state=state, reward=obs.reward, event=int(obs.event),
                              terminal=obs.is_terminal, step=step, done=obs.ended)
        self.core.learn(self.state, self.last_action, outcome)
        self.t = step
        if outcome.done:
            self.end_episode(step, outcome.event == EVENT_GOAL)
        else:
            self.state = state
            self.next_step()

    def next_step(self) -> None:
        core = self.core
        if core.watches:
            # The teacher watches every step: its reply carries its importance of the state,
            # and the learner's rule (Learner.wants_advice) decides if the step is a request.
            self.watching, self.ask_left = True, [0]
        elif core.wants_advice(self.state):
            self.watching, self.ask_left = False, list(self.order)
        else:
            self.execute(core.act(self.state, self.t, False, None))
            return
        self.ask()

    def conclude(self, advice: int | None, who: int, importance: float | None) -> None:
        """Take this step with the advice found (None: none), as the reference loop does."""
        core = self.core
        if self.watching:
            asked = importance is not None and core.wants_advice(self.state, importance)
            self.execute(core.act(self.state, self.t, asked, advice if asked else None, 0))
        else:
            self.execute(core.act(self.state, self.t, True, advice, who))

    def execute(self, action: int) -> None:
        self.last_action = action
        self.phase = WAIT_OBS
        self.publish_action(action)

    # --- advice ----------------------------------------------------------------------------

    def advice_fault(self, kind: str, text: str, tag: str = '') -> None:
        """Count a fault; log it (at most one line a second per kind and ``tag``)."""
        self.faults[kind] += 1
        key = kind + tag
        now = time.monotonic()
        last, muted = self.fault_log.get(key, (-math.inf, 0))
        if now - last < 1.0:
            self.fault_log[key] = (last, muted + 1)
            return
        self.fault_log[key] = (now, 0)
        self.get_logger().warning(text + (f' ({muted} more like it not logged)' if muted
                                          else ''))

    def ask(self) -> None:
        """Call the next advisor of ``ask_left``; with none left, take the step alone."""
        while self.ask_left:
            who = self.ask_left.pop(0)
            client = self.advice_clients[who]
            rid = self.next_request_id
            self.next_request_id += 1
            if not client.service_is_ready():
                self.advice_fault('advice_no_service', f'advice request {rid}: no advisor '
                                  f'serves {client.srv_name}: '
                                  + ('asking the next' if self.ask_left else 'acting alone'),
                                  str(who))
                continue
            x, y, z = self.world.cell(self.state)
            values = (self.episode, self.t, x, y, z, self.requester, rid, self.cfg.seed)
            request = SetParameters.Request(parameters=[
                Parameter(name, value=value).to_parameter_msg()
                for name, value in zip(protocol.REQUEST_FIELDS, values)])
            future = client.call_async(request)
            self.pending = (rid, future, time.monotonic() + self.opts['advice_timeout'], who)
            self.phase = WAIT_ADVICE
            return
        self.conclude(None, 0, None)

    def after_spin(self) -> None:
        # The reply is picked up here, right after the spin that received it, rather than by a
        # done-callback: that would be one more executor task per request (measured slower).
        pending = self.pending
        if pending is not None and pending[1].done():
            self.on_advice(pending[0], pending[1])

    def on_advice(self, rid: int, future: Any) -> None:
        if self.phase != WAIT_ADVICE or self.pending is None or self.pending[0] != rid:
            return  # a late reply to a request that timed out
        who = self.pending[3]
        self.pending = None
        advice = importance = None
        try:
            results = future.result().results
        except Exception as err:  # noqa: BLE001 - a failed call is "no advice", not a crash
            self.advice_fault('advice_bad_replies', f'advice request {rid} failed: {err}')
            results = None
        if results is not None and len(results) != 1:
            self.advice_fault('advice_bad_replies', f'reply to advice request {rid} holds '
                              f'{len(results)} results, expected 1: acting alone',
                              f'n{len(results)}')
        elif results is not None:
            mine, advice, why = protocol.parse_advice_reply(results[0].successful,
                                                            results[0].reason, rid)
            importance = split_importance(results[0].reason)[1] if mine else None
            if not mine:
                self.advice_fault('advice_bad_replies', f'reply to request {rid} carries '
                                  f'another request id ({results[0].reason[:80]!r}): ignored',
                                  'id')
                advice = None
            elif advice is None and results[0].successful:
                self.advice_fault('advice_bad_replies', f'reply to request {rid}: {why}: '
                                  'acting alone', why.split(' ')[0])
            elif self.watching and importance is None:
                self.advice_fault('advice_bad_replies', f'reply to request {rid} lacks the '
                                  'teacher\'s importance (needed by method '
                                  f'{self.cfg.method.method}): acting alone', 'importance')
        if advice is None and self.ask_left:
            self.ask()  # no advice from this one (cannot see, or a fault): the next in rank
            return
        self.conclude(advice, who, importance)

    # --- end of an episode -----------------------------------------------------------------

    def publish_summary(self, row: dict[str, Any], replay: bool = False) -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=protocol.EPISODE_STATUS,
                                  hardware_id=self.requester,
                                  message=protocol.summary_message(row, replay))
        status.values = common.key_values(protocol.summary_values(row, self.session_id,
                                                                  replay))
        self.summary_pub.publish(status)

    def end_episode(self, steps: int, reached: bool) -> None:
        n = self.episode
        mode = int(self.decision['mode'])
        core = self.core
        self.total_steps += steps
        row = {'episode': n, 'steps': steps, 'reached': reached, 'mode': mode,
               'helped': core.helped, 'requests': core.requests,
               'unavailable': core.unavailable, 'helped_by': list(core.helped_by),
               'ir': float(self.decision.get('ir', 'nan')),
               'ml_before': int(self.decision.get('ml', '0')),
               'fallback': self.decision.get('fallback') == 'true'}
        row.update(self.faults)
        self.rows.append(row)
        # Checkpoint first: a supervisor never knows of an episode the checkpoint lacks.
        self.save_checkpoint()
        self.publish_summary(row)
        faults = sum(self.faults.values())
        if faults:
            self.report(protocol.LEARNER_ADVICE, DiagnosticStatus.WARN,
                        f'episode {n}: {faults} of {core.requests} advice requests unavailable '
                        'through a fault (' + ', '.join(f'{k} {v}' for k, v in
                                                        self.faults.items() if v) + ')')
        every = self.opts['log_every']
        if every and n % every == 0:
            self.get_logger().info(f'episode {n}/{self.cfg.episodes}: {steps} steps, '
                                   f'{MODE_NAMES[mode]}, {self.rate():.0f} steps/s')
        if n >= self.cfg.episodes:
            self.finish()
        else:
            self.phase = WAIT_MODE
            self.mode_wait_since = time.monotonic()
            self.try_begin_episode()

    def report(self, name: str, level: int, message: str) -> None:
        status = DiagnosticStatus(level=level, name=name, message=message,
                                  hardware_id=self.requester)
        status.values = common.key_values({
            'episode': self.episode, 'fallback': self.fallback,
            'fallback_episodes': self.fallback_episodes})
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def elapsed(self) -> float:
        return self.elapsed_before + (time.monotonic() - self.t_start if self.t_start else 0.0)

    def rate(self) -> float:
        elapsed = self.elapsed()
        return self.total_steps / elapsed if elapsed > 0 else math.nan

    def finish(self) -> None:
        self.phase = DONE
        elapsed = self.elapsed()
        extra = (f', {self.fallback_episodes} episodes learned without the supervisor'
                 if self.fallback_episodes else '')
        self.get_logger().info(protocol.session_done_line(
            self.cfg.episodes, self.total_steps, elapsed, self.rate(),
            sum(r['helped'] for r in self.rows), extra))
        if self.opts['results_path']:
            self.write_results(elapsed)
        if self.opts['readers'] > 1 or self.record:
            # A recorder reads along: at the end of the session wait until it acknowledged
            # everything, at once normally, up to its DDS lease when it is stalled (it stays
            # matched that long, dds.RECORDER_LEASE).
            self.drain_timeout = float(RECORDER_LEASE)
        # The end is announced only once everything before it is acknowledged, so a node that
        # learns of it (the recorder, about to close its bag) has all the learner sent.
        self.ending = ('acks', time.monotonic() + self.drain_timeout)
        self.end_session(time.monotonic())

    def end_session(self, now: float) -> None:
        """Announce the session's end once the last messages are acknowledged, then finish
        once the announcement is (each bounded by drain_timeout); from the 20 Hz tick, never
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

    def write_results(self, elapsed: float) -> None:
        path = self.opts['results_path']
        rejected = [r['episode'] for r in self.rows if r['mode'] == MODE_REJECTED]
        doc = {'config': self.cfg.to_mapping(), 'episodes': self.rows,
               'steps': [r['steps'] for r in self.rows],
               'modes': [r['mode'] for r in self.rows],
               'helped': [r['helped'] for r in self.rows],
               'helped_by': [r.get('helped_by', [r['helped']]) for r in self.rows],
               'budget_left': self.core.budget_left,
               'rejected_at': rejected[0] if rejected else 0,
               'total_steps': self.total_steps, 'elapsed_s': elapsed,
               'steps_per_s': self.total_steps / elapsed if elapsed > 0 else None,
               'resumed_from': self.resumed_from,
               'fallback_episodes': self.fallback_episodes,
               'advice_faults': {k: sum(r.get(k, 0) for r in self.rows) for k in FAULTS}}
        if os.path.dirname(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = path + '.tmp'
        with open(tmp, 'w', encoding='utf-8') as fh:
            json.dump(doc, fh, indent=1, default=str)
        os.replace(tmp, path)


def main(args: list[str] | None = None) -> None:
    argv, resume = resume_flag(list(sys.argv if args is None else args))
    sys.exit(common.run_node('learner', lambda: LearnerNode(resume=resume), argv,
                             spin_period=0.05))


if __name__ == '__main__':
    main()
