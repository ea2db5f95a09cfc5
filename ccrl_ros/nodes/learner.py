"""The learner node: the robot's learning mind, driving the session over the lockstep.

It holds a :class:`~ccrl_ros.core.agent.Learner` (Q table, Boltzmann exploration, the IA width
test) and runs it from messages, the same calls in the same order as the reference loop
:func:`ccrl_ros.core.session.run_session`:

    for episode n: wait for the supervisor's ``mode`` of episode n  -> begin_episode(n, guided)
        action [n, 0, -1] (reset)       -> observation of step 0 (the start cell)
        per step t: wants_advice(s)? -> request_advice (call_async; the reply, a failure or the
                    advice timeout continue the step) -> act(s, t, asked, advice)
                    action [n, t, a]     -> observation of step t+1 -> learn(s, a, outcome)
        at done: publish episode_summary (the supervisor decides episode n+1 from it)

Nothing here blocks: every stage continues from a callback (observation, mode, the advice
future's done-callback, a 20 Hz timer for readiness and the advice timeout), and the main loop
only spins. The learner publishes the whole SessionConfig latched on ``session_config`` so a
bag is a complete record, and exits (code 0) after the last episode, having waited (bounded)
until its last messages were acknowledged.

Start. The learner first waits until its peers are there (the simulator and supervisor matched
on the lockstep topics, the advisor's service when the method asks); with ``wait_for_start``
it then also waits for a call of its ``~/start`` (std_srvs/Trigger) service, which is how
``ccrl launch`` holds it until the recorder has subscribed to every topic. ``~/start`` answers
success only once the session is under way; otherwise its message says what is missing.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from typing import Any

import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.service_introspection import ServiceIntrospectionState
from std_msgs.msg import Float64MultiArray, Int32MultiArray, String
from std_srvs.srv import Trigger

from ccrl_ros.core.agent import Learner, StepOutcome
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_NAMES
from ccrl_ros.core.world import EVENT_GOAL, load_world
from ccrl_ros.nodes import common

SECTIONS = ('world', 'episodes', 'seed', 'sp_definition', 'env', 'learner', 'advisor',
            'method')
EXTRAS = {
    'wait_for_start': (False, common.flag(
        'Hold the first episode until ~/start (std_srvs/Trigger) is called, e.g. by ccrl '
        'launch once the recorder is subscribed.')),
    'peer_timeout': (60.0, common.number(
        'Seconds to wait for the simulator, supervisor and advisor before giving up (exit 1).',
        0.0, 86400.0, lo_open=True)),
    'advice_timeout': (60.0, common.number(
        'Seconds to wait for an advice reply; then the step is taken alone and counted as '
        'advice unavailable. Keep it above the teleop advisor\'s timeout.', 0.0, 86400.0,
        lo_open=True)),
    'results_path': ('', common.text(
        'If set, write the per-episode results of the session to this JSON file at the end.')),
    'requester': ('', common.text(
        'Name sent with each advice request (empty: the node\'s full name).')),
    'log_every': (25, common.number(
        'Log a progress line every this many episodes (0: only at the end).', 0, 10 ** 6,
        integer=True)),
}

CONNECTING, WAIT_MODE, WAIT_RESET, WAIT_OBS, WAIT_ADVICE, DONE = range(6)


def action_layout():
    from std_msgs.msg import MultiArrayDimension, MultiArrayLayout
    return MultiArrayLayout(dim=[MultiArrayDimension(
        label=','.join(common.ACTION_FIELDS), size=3, stride=3)], data_offset=0)


class LearnerNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('learner')
        self.cfg = common.declare_session(self, SECTIONS)
        self.opts = common.declare_extras(self, EXTRAS)
        self.world = load_world(self.cfg.world)
        self.size = self.world.size
        self.core = Learner(self.cfg, self.world.n_states)
        self.asks = self.cfg.method.method != 'autonomous'
        self.requester = self.opts['requester'] or self.get_fully_qualified_name()

        self.action_pub = self.create_publisher(Int32MultiArray, common.ACTION,
                                                common.LOCKSTEP)
        self.summary_pub = self.create_publisher(DiagnosticStatus, common.EPISODE_SUMMARY,
                                                 common.LOCKSTEP)
        self.config_pub = self.create_publisher(String, common.SESSION_CONFIG, common.LATCHED)
        self.flush_publishers = [self.action_pub, self.summary_pub, self.config_pub]
        self.obs_sub = self.create_subscription(Float64MultiArray, common.OBSERVATION,
                                                self.on_observation, common.LOCKSTEP)
        self.mode_sub = self.create_subscription(DiagnosticStatus, common.MODE, self.on_mode,
                                                 common.DECISIONS)
        self.client = self.create_client(SetParameters, common.REQUEST_ADVICE)
        self.client.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                            ServiceIntrospectionState.CONTENTS)
        if self.opts['wait_for_start']:
            self.create_service(Trigger, '~/start', self.on_start)
        self.config_pub.publish(String(data=yaml.safe_dump(self.cfg.to_mapping(),
                                                           sort_keys=False)))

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
        self.pending: tuple[int, Any, float] | None = None
        self.rows: list[dict[str, Any]] = []
        self.total_steps = 0
        self.t_start = 0.0
        self.action_msg = Int32MultiArray(layout=action_layout(), data=[0, 0, 0])
        self.create_timer(0.05, self.tick)
        self.get_logger().info(
            f'learner ready: world {self.world.name}, method {self.cfg.method.method}, '
            f'{self.cfg.episodes} episodes, seed {self.cfg.seed}; waiting for peers')

    # --- start -----------------------------------------------------------------------------

    def missing_peers(self) -> list[str]:
        missing = []
        if self.action_pub.get_subscription_count() < 1:
            missing.append('simulator (action)')
        if self.obs_sub.get_publisher_count() < 1:
            missing.append('simulator (observation)')
        if self.summary_pub.get_subscription_count() < 1:
            missing.append('supervisor (episode_summary)')
        if self.mode_sub.get_publisher_count() < 1:
            missing.append('supervisor (mode)')
        if self.asks and not self.client.service_is_ready():
            missing.append('advisor (request_advice)')
        return missing

    def begin_session(self) -> None:
        self.phase = WAIT_MODE
        self.t_start = time.monotonic()
        self.get_logger().info('session started')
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

    def tick(self) -> None:
        now = time.monotonic()
        if self.phase == CONNECTING:
            missing = self.missing_peers()
            if not missing and self.start_requested:
                self.begin_session()
            elif now - self.created > self.opts['peer_timeout']:
                what = ', '.join(missing) if missing else 'a ~/start call'
                self.get_logger().error(f'gave up after {self.opts["peer_timeout"]:g} s '
                                        f'waiting for {what}')
                self.exit_code, self.finished = 1, True
        elif self.phase == WAIT_ADVICE and self.pending is not None and now > self.pending[2]:
            rid, future, _ = self.pending
            self.client.remove_pending_request(future)
            self.get_logger().warning(
                f'no reply to advice request {rid} within {self.opts["advice_timeout"]:g} s: '
                'acting alone')
            self.pending = None
            self.execute(self.core.act(self.state, self.t, True, None))

    # --- episodes --------------------------------------------------------------------------

    def on_mode(self, msg: DiagnosticStatus) -> None:
        values = common.kv_dict(msg.values)
        try:
            episode = int(values['episode'])
            int(values['mode'])
        except (KeyError, ValueError):
            self.get_logger().error(f'malformed mode message ignored: {values}')
            return
        if episode < max(self.episode, 1) or episode > self.cfg.episodes:
            return  # history of a transient-local publisher, or past the session
        self.decisions[episode] = values
        if self.phase == WAIT_MODE:
            self.try_begin_episode()

    def try_begin_episode(self) -> None:
        n = self.episode + 1
        decision = self.decisions.pop(n, None)
        if decision is None:
            return
        self.decision = decision
        self.core.begin_episode(n, int(decision['mode']) == MODE_GUIDED)
        self.episode, self.t = n, 0
        self.phase = WAIT_RESET
        self.publish_action(common.RESET)

    def publish_action(self, move: int) -> None:
        self.action_msg.data = [self.episode, self.t, move]
        self.action_pub.publish(self.action_msg)

    def on_observation(self, msg: Float64MultiArray) -> None:
        d = msg.data
        if len(d) != len(common.OBSERVATION_FIELDS):
            self.get_logger().error(f'malformed observation ignored: {list(d)}')
            return
        episode, step = int(d[0]), int(d[1])
        expected = 0 if self.phase == WAIT_RESET else self.t + 1
        if self.phase not in (WAIT_RESET, WAIT_OBS) or episode != self.episode \
                or step != expected:
            self.get_logger().warning(f'unexpected observation (episode {episode}, step {step})'
                                      ' ignored', throttle_duration_sec=1.0)
            return
        state = (int(d[2]) * self.size + int(d[3])) * self.size + int(d[4])
        if self.phase == WAIT_RESET:
            self.state = state
            self.next_step()
            return
        outcome = StepOutcome(state=state, reward=d[5], event=int(d[6]), terminal=d[7] != 0.0,
                              step=step, done=d[8] != 0.0)
        self.core.learn(self.state, self.last_action, outcome)
        self.t = step
        if outcome.done:
            self.end_episode(step, outcome.event == EVENT_GOAL)
        else:
            self.state = state
            self.next_step()

    def next_step(self) -> None:
        if self.core.wants_advice(self.state):
            self.ask()
        else:
            self.execute(self.core.act(self.state, self.t, False, None))

    def execute(self, action: int) -> None:
        self.last_action = action
        self.phase = WAIT_OBS
        self.publish_action(action)

    # --- advice ----------------------------------------------------------------------------

    def ask(self) -> None:
        rid = self.next_request_id
        self.next_request_id += 1
        x, y, z = self.world.cell(self.state)
        values = (self.episode, self.t, x, y, z, self.requester, rid)
        request = SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg()
            for name, value in zip(common.REQUEST_FIELDS, values)])
        future = self.client.call_async(request)
        self.pending = (rid, future, time.monotonic() + self.opts['advice_timeout'])
        self.phase = WAIT_ADVICE

    def after_spin(self) -> None:
        # The reply is picked up here, right after the spin that received it, rather than by a
        # done-callback: that would be one more executor task per request (measured slower).
        pending = self.pending
        if pending is not None and pending[1].done():
            self.on_advice(pending[0], pending[1])

    def on_advice(self, rid: int, future: Any) -> None:
        if self.phase != WAIT_ADVICE or self.pending is None or self.pending[0] != rid:
            return  # a late reply to a request that timed out
        self.pending = None
        advice = None
        try:
            results = future.result().results
        except Exception as err:  # noqa: BLE001 - a failed call is "no advice", not a crash
            self.get_logger().warning(f'advice request {rid} failed: {err}')
            results = []
        if results:
            mine, advice, why = common.parse_advice_reply(results[0].successful,
                                                          results[0].reason, rid)
            if not mine:
                self.get_logger().warning(f'reply to request {rid} carries another request id '
                                          f'({results[0].reason!r}): ignored')
                advice = None
        elif future.exception() is None:
            self.get_logger().warning(f'empty reply to advice request {rid}')
        self.execute(self.core.act(self.state, self.t, True, advice))

    # --- end of an episode -----------------------------------------------------------------

    def end_episode(self, steps: int, reached: bool) -> None:
        n = self.episode
        mode = int(self.decision['mode'])
        core = self.core
        self.total_steps += steps
        row = {'episode': n, 'steps': steps, 'reached': reached, 'mode': mode,
               'helped': core.helped, 'requests': core.requests,
               'unavailable': core.unavailable,
               'ir': float(self.decision.get('ir', 'nan')),
               'ml_before': int(self.decision.get('ml', '0'))}
        self.rows.append(row)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name='learner: episode',
                                  hardware_id=self.requester,
                                  message=f'episode {n}: {steps} steps, '
                                  f'{"goal" if reached else "no goal"}, {MODE_NAMES[mode]}')
        status.values = common.key_values({
            'episode': n, 'steps': steps, 'reached': reached, 'mode': mode,
            'helped': core.helped, 'requests': core.requests,
            'unavailable': core.unavailable})
        self.summary_pub.publish(status)
        every = self.opts['log_every']
        if every and n % every == 0:
            self.get_logger().info(f'episode {n}/{self.cfg.episodes}: {steps} steps, '
                                   f'{MODE_NAMES[mode]}, {self.rate():.0f} steps/s')
        if n >= self.cfg.episodes:
            self.finish()
        else:
            self.phase = WAIT_MODE
            self.try_begin_episode()

    def rate(self) -> float:
        elapsed = time.monotonic() - self.t_start
        return self.total_steps / elapsed if elapsed > 0 else math.nan

    def finish(self) -> None:
        self.phase = DONE
        elapsed = time.monotonic() - self.t_start
        self.get_logger().info(
            f'session done: {self.cfg.episodes} episodes, {self.total_steps} steps in '
            f'{elapsed:.2f} s ({self.rate():.0f} steps/s), '
            f'{sum(r["helped"] for r in self.rows)} helped steps')
        if self.opts['results_path']:
            self.write_results(elapsed)
        self.finished = True

    def write_results(self, elapsed: float) -> None:
        path = self.opts['results_path']
        rejected = [r['episode'] for r in self.rows if r['mode'] == 2]
        doc = {'config': self.cfg.to_mapping(), 'episodes': self.rows,
               'steps': [r['steps'] for r in self.rows],
               'modes': [r['mode'] for r in self.rows],
               'helped': [r['helped'] for r in self.rows],
               'rejected_at': rejected[0] if rejected else 0,
               'total_steps': self.total_steps, 'elapsed_s': elapsed,
               'steps_per_s': self.total_steps / elapsed if elapsed > 0 else None}
        if os.path.dirname(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = path + '.tmp'
        with open(tmp, 'w', encoding='utf-8') as fh:
            json.dump(doc, fh, indent=1, default=str)
        os.replace(tmp, path)


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('learner', LearnerNode, args, spin_period=0.05))


if __name__ == '__main__':
    main()
