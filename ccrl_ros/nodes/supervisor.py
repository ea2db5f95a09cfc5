"""The supervisor node: CCRL's self-tests (eqs. 1-4) deciding each episode's mode.

It holds a :class:`~ccrl_ros.core.selftests.Supervisor`: it decides episode 1 at start, then
episode n+1 from each ``episode_summary`` of episode n, publishing every decision on ``mode``
and ``mode/current`` (msg_docs/mode.md) and on ``/diagnostics``, and serves ``self_test``
(msg_docs/diagnostics.md). A summary of another episode or a malformed one is refused and
changes nothing (msg_docs/episode_summary.md). A (re)started supervisor rebuilds its state
from the summaries the learner republishes; a fallback episode is recorded as it ran
(docs/reliability.md). It judges the learner's session (msg_docs/session_status.md): a new
session starts from a fresh core; a learner's ``session_config`` that differs from its own
parameters is reported.
"""
from __future__ import annotations

import dataclasses
import sys
import uuid
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from diagnostic_msgs.srv import SelfTest
from std_msgs.msg import String

from ccrl_ros import protocol
from ccrl_ros.core.selftests import MODE_AUTONOMOUS, MODE_REJECTED, Decision, Supervisor
from ccrl_ros.errors import CcrlError
from ccrl_ros.nodes import common

SECTIONS = ('episodes', 'method', 'env.max_steps', 'advisor', 'advisors')
"""What the supervisor reads (``advisor`` too: several advisors are checked as one set, e.g.
one gamma)."""


class SupervisorNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('supervisor')
        self.cfg = common.declare_session(self, SECTIONS)
        self.n_advisors = len(self.cfg.advisor_list)
        self.core = Supervisor(self.cfg.method, self.cfg.env.max_steps,
                               n_advisors=self.n_advisors)
        self.mode_pub = self.create_publisher(DiagnosticStatus, protocol.MODE,
                                              common.DECISIONS)
        self.current_pub = self.create_publisher(DiagnosticStatus, protocol.MODE_CURRENT,
                                                 common.CURRENT)
        self.diag_pub = self.create_publisher(DiagnosticArray, protocol.DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.flush_publishers = [self.mode_pub, self.current_pub, self.diag_pub]
        self.create_subscription(DiagnosticStatus, protocol.EPISODE_SUMMARY, self.on_summary,
                                 common.LOCKSTEP)
        self.create_service(SelfTest, protocol.SELF_TEST, self.on_self_test)
        self.create_subscription(String, protocol.SESSION_CONFIG, self.on_session_config,
                                 common.LATCHED)
        self.mismatch = ''
        self.refused = 0
        self.duplicates = 0
        self.fallbacks = 0
        self.instance = uuid.uuid4().hex[:8]
        self.last: Decision | None = None
        self.serving = ''
        """The session whose learner this supervisor judges ('' before one began)."""
        self.watch_session()
        self.get_logger().info(protocol.supervisor_ready_line(self.cfg.method, self.cfg.episodes,
                                                              self.n_advisors))
        self.publish_decision(self.core.decide())

    def status(self, decision: Decision | None) -> DiagnosticStatus:
        core = self.core
        advisors = range(core.n_advisors)
        values = protocol.decision_values(
            decision, session=self.serving, rejected_at=core.rejected_at,
            converged_at=core.converged_at, episodes_done=len(core.costs),
            instance=self.instance, advisor_ml=core.advisor_ml,
            advisor_refused=[core.refused(i) for i in advisors],
            advisor_trust=[core.advisor_trust(i) for i in advisors] if core.trusting else None)
        level = DiagnosticStatus.WARN if core.rejected_at else DiagnosticStatus.OK
        return DiagnosticStatus(level=level, name=protocol.MODE_STATUS,
                                message=protocol.decision_message(decision, len(core.costs),
                                                                  core.ml),
                                hardware_id=self.get_namespace(),
                                values=common.key_values(values))

    def publish_decision(self, decision: Decision | None) -> None:
        status = self.status(decision)
        if decision is not None:
            self.last = decision
            self.mode_pub.publish(status)
            self.current_pub.publish(status)
            if decision.mode == MODE_REJECTED and decision.episode == self.core.rejected_at:
                self.get_logger().warning(f'advice refused from episode {decision.episode} on '
                                          f'(ML={decision.ml} > Omega)')
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def session_begun(self, status) -> None:
        """A learner's session began: judge it. A new session after another (this node stays
        for the next session, or a learner restarted without --resume) starts from a fresh
        core, as a new supervisor would."""
        super().session_begun(status)
        fresh = not self.core.costs and self.core.pending is not None \
            and self.core.pending.episode == 1
        previous, self.serving = self.serving, status.session
        if fresh and not previous:
            return  # the decision of episode 1 is out already (and holds for any session)
        self.get_logger().info(f'new session {status.session}: judging it from episode 1')
        self.core = Supervisor(self.cfg.method, self.cfg.env.max_steps,
                               n_advisors=self.n_advisors)
        self.instance = uuid.uuid4().hex[:8]
        self.refused = self.duplicates = self.fallbacks = 0
        self.mismatch = ''
        self.publish_decision(self.core.decide())

    def on_session_config(self, msg: String) -> None:
        """Warn when the learner runs another session than the one this supervisor judges
        (two parameter files): the decisions would then not be the algorithm's."""
        try:
            theirs = protocol.decode_session_config(msg.data, source='')
        except (CcrlError, TypeError, ValueError, AttributeError) as err:
            self.mismatch = 'unreadable session_config: ' + ' '.join(str(err).split())[:200]
        else:
            diffs = [name for name, a, b in (
                ('method', theirs.method, self.cfg.method),
                ('episodes', theirs.episodes, self.cfg.episodes),
                ('env.max_steps', theirs.env.max_steps, self.cfg.env.max_steps),
                ('n_advisors', len(theirs.advisor_list), self.n_advisors)) if a != b]
            self.mismatch = ("the learner's session differs in " + ', '.join(diffs)
                             if diffs else '')
        if self.mismatch:
            self.get_logger().error(self.mismatch)
            status = DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                      name=protocol.SUPERVISOR_CONFIGURATION,
                                      message=self.mismatch, hardware_id=self.get_namespace())
            array = DiagnosticArray(status=[status])
            array.header.stamp = self.get_clock().now().to_msg()
            self.diag_pub.publish(array)

    def refuse(self, text: str) -> None:
        self.refused += 1
        self.get_logger().error(text, throttle_duration_sec=1.0)

    def on_summary(self, msg: DiagnosticStatus) -> None:
        values = common.kv_dict(msg.values)
        session = values.get('session', '')
        if session and self.serving and session != self.serving:
            self.refuse(f'episode summary of session {session[:20]} refused: this supervisor '
                        f'judges session {self.serving}')
            return
        try:
            summary = protocol.Summary.parse(values, self.n_advisors)
        except (KeyError, ValueError, AttributeError) as err:
            self.refuse(f'malformed episode summary refused ({err}): {values}')
            return
        episode, steps, reached_b, helped = (summary.episode, summary.steps, summary.reached,
                                             summary.helped)
        mode, fallback, helped_by = summary.mode, summary.fallback, summary.helped_by
        max_steps = self.cfg.env.max_steps
        if not 1 <= steps <= max_steps or not 0 <= helped <= steps \
                or (fallback and mode != MODE_AUTONOMOUS):
            self.refuse(f'episode summary refused: episode {episode}, steps {steps} (allowed '
                        f'1..{max_steps}), helped {helped} (allowed 0..steps), mode {mode}, '
                        f'fallback {fallback}')
            return
        core = self.core
        if 1 <= episode <= len(core.costs):
            if core.cost(steps, reached_b) == core.costs[episode - 1] \
                    and reached_b == core.reached[episode - 1]:
                self.duplicates += 1  # a learner republishing what it is not sure we have
                return
            self.refuse(f'episode summary for episode {episode} refused: it differs from the '
                        'one recorded')
            return
        pending = core.pending
        if pending is None or episode != pending.episode:
            expected = pending.episode if pending is not None else 'none'
            self.refuse(f'episode summary for episode {episode} refused (expected {expected})')
            return
        if fallback and pending.mode != MODE_AUTONOMOUS:
            # The learner ran this episode alone while no supervisor answered: record it as
            # it ran, or ML would judge a guided episode that never was.
            self.fallbacks += 1
            self.get_logger().warning(f'episode {episode} was learned autonomously (learner '
                                      f'fallback), not {pending.mode_name}: recorded as run')
            core.pending = dataclasses.replace(pending, mode=MODE_AUTONOMOUS)
        core.record(steps, reached_b, helped, helped_by)
        if episode < self.cfg.episodes:
            self.publish_decision(core.decide())
        else:
            self.publish_decision(None)
            self.get_logger().info(
                f'session over: ML={core.ml}, rejected_at={core.rejected_at}, '
                f'converged_at={core.converged_at}')

    def on_self_test(self, _request: Any, response: Any) -> Any:
        core = self.core
        checks = []
        ok_pending = core.pending is None or core.pending.episode == len(core.costs) + 1
        checks.append(('decision pending matches the next episode', ok_pending))
        checks.append(('one result per decided episode', len(core.costs) == len(core.reached)))
        checks.append(('no refused summaries', self.refused == 0))
        checks.append(('same session as the learner', not self.mismatch))
        passed = all(ok for _, ok in checks)
        status = self.status(core.pending)
        status.values += common.key_values({name: ok for name, ok in checks})
        status.values += common.key_values({'ml_now': core.ml, 'refused_summaries':
                                            self.refused, 'duplicate_summaries':
                                            self.duplicates, 'fallback_episodes':
                                            self.fallbacks, 'method': self.cfg.method.method})
        status.name = protocol.SUPERVISOR_SELF_TEST
        status.level = DiagnosticStatus.OK if passed else DiagnosticStatus.ERROR
        response.id = self.get_fully_qualified_name()
        response.passed = b'\x01' if passed else b'\x00'  # a byte field: bytes, not int
        response.status = [status]
        return response


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('supervisor', SupervisorNode, args, help_text=lambda: common.usage(
        'supervisor', __doc__, common.node_parameters(SECTIONS))))


if __name__ == '__main__':
    main()
