"""The learner's side of one session, message by message: the learner node's state machine.

:class:`LearnerSession` runs a :class:`~ccrl_ros.core.agent.Learner` from what the node
receives -- the supervisor's decisions, the observations, the advice replies -- and tells the
node what to send through its :class:`Ports`. It makes the same calls in the same order as the
reference loop :func:`ccrl_ros.core.session.run_session`:

    episode n: the decision for n -> begin_episode(n, guided) -> the reset, the start cell
    each step t: wants_advice(s)? -> ask the advisors in the decision's ranking (the next
        when one has no advice) -> act(s, t, asked, advice) -> the observation -> learn
    at done: the episode's record (``rows``); the next decision, or the session's end

msg_docs/README.md has the protocol; docs/reliability.md what happens when a peer fails (the
node measures the time-outs and calls :meth:`advice_timed_out`, :meth:`fallback_episode`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.agent import Learner, StepOutcome
from ccrl_ros.core.checkpoint import Checkpoint
from ccrl_ros.core.selftests import MODE_AUTONOMOUS, MODE_GUIDED, MODE_REJECTED
from ccrl_ros.core.world import EVENT_GOAL, GridWorld

CONNECTING, WAIT_MODE, WAIT_RESET, WAIT_OBS, WAIT_ADVICE, DONE = range(6)
"""The phases of a session: waiting for its peers, for the decision of the next episode, for
the reset's observation, for a move's observation, for an advice reply; over."""
FAULTS = ('advice_timeouts', 'advice_bad_replies', 'advice_no_service')
"""Per-episode counts of advice that was unavailable because of a fault (not a refusal)."""
REPLAY_GRACE = 1.0
"""Seconds a supervisor may lack summaries before they are republished (and between two
republications)."""
REPLAY_TRIES = 3
"""Republications to one supervisor without progress before it is taken for gone."""


@dataclass(frozen=True)
class Assignment:
    """The supervisor's decision for one episode, as the learner runs it."""

    episode: int
    mode: int
    order: tuple[int, ...]
    """The advisors to ask, most trusted first."""
    ir: float = math.nan
    ml: int = 0
    fallback: bool = False
    """Decided by the learner itself: no supervisor answered in time (autonomous)."""


class Ports(Protocol):
    """What a session needs of its transport (the learner node)."""

    def send_action(self, episode: int, step: int, move: int) -> None:
        """Publish move ``move`` as step ``step`` of ``episode``."""

    def send_reset(self, episode: int) -> None:
        """Publish the reset of ``episode``."""

    def advisor_ready(self, who: int) -> bool:
        """Whether advisor ``who`` serves requests now."""

    def advisor_name(self, who: int) -> str:
        """Advisor ``who``'s service, for messages."""

    def send_request(self, who: int, request_id: int, episode: int, step: int,
                     cell: tuple[int, int, int]) -> None:
        """Ask advisor ``who``; its reply goes to :meth:`LearnerSession.advice`."""

    def log_fault(self, key: str, text: str) -> None:
        """Say that advice was unavailable through a fault (``key``: its kind and cause)."""

    def episode_ended(self, row: dict[str, Any]) -> None:
        """An episode's record is done (checkpoint it, then publish its summary)."""

    def session_done(self) -> None:
        """The last episode ended."""

    def supervisor_back(self, episode: int) -> None:
        """Episode ``episode`` follows the supervisor again after fallback episodes."""

    def supervisor_lost(self, episode: int, waited: float) -> None:
        """No decision for ``episode`` within ``waited`` seconds: learning autonomously."""


class LearnerSession:
    """One session of the learner, driven by the messages its node receives."""

    def __init__(self, cfg: SessionConfig, world: GridWorld, ports: Ports, session_id: str,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.cfg, self.world, self.ports, self.clock = cfg, world, ports, clock
        self.core = Learner(cfg, world.n_states)
        self.n_advisors = len(cfg.advisor_list)
        self.session_id = session_id
        self.phase = CONNECTING
        self.decisions: dict[int, Assignment] = {}
        self.decision = Assignment(0, MODE_AUTONOMOUS, ())
        self.episode = 0
        self.t = 0
        self.state = 0
        self.last_action = 0
        self.next_request_id = 1
        self.awaiting: tuple[int, int] | None = None
        """The advice call in flight: (request id, advisor index)."""
        self.order: tuple[int, ...] = tuple(range(self.n_advisors))
        """The episode's ranking of the advisors (the supervisor's Decision.order)."""
        self.ask_left: list[int] = []
        """Advisors still to ask for this step's request, in ranking order."""
        self.watching = False
        """This step's call only asks the teacher's importance (teacher-initiated baselines):
        the learner's rule then decides whether it is a request."""
        self.rows: list[dict[str, Any]] = []
        """One record per episode done (the summary's values, the checkpoint's rows)."""
        self.total_steps = 0
        self.elapsed_before = 0.0
        self.t_start = 0.0
        self.mode_wait_since = 0.0
        self.faults = dict.fromkeys(FAULTS, 0)
        self.fallback = False
        self.fallback_episodes = 0
        self.resumed_from = 0
        self.supervisors: dict[str, int] = {}
        """Supervisor instance -> the most episodes it said it has (from its decisions)."""
        self.sup_current = ''
        self.behind_since = 0.0
        self.replay_key: tuple[str, int] = ('', 0)
        self.replays = 0

    # -- time ------------------------------------------------------------------------------

    def elapsed(self) -> float:
        return self.elapsed_before + (self.clock() - self.t_start if self.t_start else 0.0)

    def rate(self) -> float:
        elapsed = self.elapsed()
        return self.total_steps / elapsed if elapsed > 0 else math.nan

    # -- the session -----------------------------------------------------------------------

    def begin(self) -> None:
        """The peers are there: run (the next) episode as soon as it is decided."""
        self.phase = WAIT_MODE
        self.t_start = self.clock()
        self.mode_wait_since = self.t_start
        if self.episode >= self.cfg.episodes:
            self.finish()
            return
        self.try_begin_episode()

    def finish(self) -> None:
        self.phase = DONE
        self.ports.session_done()

    def take_decision(self, decision: Assignment, session: str, instance: str,
                      done: int) -> None:
        """A supervisor's decision (``done``: the episodes it has, ``instance``: which
        supervisor); one of another session or of an episode already run is ignored."""
        if session and session != self.session_id:
            return  # a supervisor's decision for another (earlier) session
        if instance:
            self.sup_current = instance
            self.supervisors[instance] = max(self.supervisors.get(instance, 0), done)
        if decision.episode < max(self.episode, 1):
            return  # history of a transient-local publisher, or a replay's decisions
        self.decisions[decision.episode] = decision
        if self.phase == WAIT_MODE:
            self.try_begin_episode()

    def try_begin_episode(self) -> None:
        n = self.episode + 1
        decision = self.decisions.pop(n, None)
        if decision is None:
            return
        if self.fallback:
            self.fallback = False
            self.ports.supervisor_back(n)
        self.start_episode(decision)

    def fallback_episode(self) -> None:
        """No decision for the next episode in time: learn it autonomously."""
        n = self.episode + 1
        if not self.fallback:
            self.fallback = True
            self.ports.supervisor_lost(n, self.clock() - self.mode_wait_since)
        self.fallback_episodes += 1
        self.start_episode(Assignment(n, MODE_AUTONOMOUS, tuple(range(self.n_advisors)),
                                      fallback=True))

    def start_episode(self, decision: Assignment) -> None:
        self.decision = decision
        self.order = decision.order
        self.core.begin_episode(decision.episode, decision.mode == MODE_GUIDED)
        self.faults = dict.fromkeys(FAULTS, 0)
        self.episode, self.t = decision.episode, 0
        self.phase = WAIT_RESET
        self.ports.send_reset(decision.episode)

    # -- steps -----------------------------------------------------------------------------

    def expected_step(self) -> int:
        """The step of the observation awaited."""
        return 0 if self.phase == WAIT_RESET else self.t + 1

    def observe(self, episode: int, step: int, cell: tuple[int, int, int], reward: float,
                event: int, terminal: bool, done: bool) -> bool:
        """An observation; False if it is not the one awaited (then nothing changes)."""
        if self.phase not in (WAIT_RESET, WAIT_OBS) or episode != self.episode \
                or step != self.expected_step():
            return False
        state = self.world.index(cell)
        if self.phase == WAIT_RESET:
            self.state = state
            self.next_step()
            return True
        outcome = StepOutcome(state=state, reward=reward, event=event, terminal=terminal,
                              step=step, done=done)
        self.core.learn(self.state, self.last_action, outcome)
        self.t = step
        if outcome.done:
            self.end_episode(step, outcome.event == EVENT_GOAL)
        else:
            self.state = state
            self.next_step()
        return True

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

    def execute(self, action: int) -> None:
        self.last_action = action
        self.phase = WAIT_OBS
        self.ports.send_action(self.episode, self.t, action)

    def conclude(self, advice: int | None, who: int, importance: float | None) -> None:
        """Take this step with the advice found (None: none), as the reference loop does."""
        core = self.core
        if self.watching:
            asked = importance is not None and core.wants_advice(self.state, importance)
            self.execute(core.act(self.state, self.t, asked, advice if asked else None, 0))
        else:
            self.execute(core.act(self.state, self.t, True, advice, who))

    # -- advice ----------------------------------------------------------------------------

    def fault(self, kind: str, text: str, tag: str = '') -> None:
        """Count advice unavailable through a fault of kind ``kind`` (one of FAULTS)."""
        self.faults[kind] += 1
        self.ports.log_fault(kind + tag, text)

    def ask(self) -> None:
        """Call the next advisor of ``ask_left``; with none left, take the step alone."""
        while self.ask_left:
            who = self.ask_left.pop(0)
            rid = self.next_request_id
            self.next_request_id += 1
            if not self.ports.advisor_ready(who):
                self.fault('advice_no_service', f'advice request {rid}: no advisor serves '
                           f'{self.ports.advisor_name(who)}: '
                           + ('asking the next' if self.ask_left else 'acting alone'), str(who))
                continue
            self.awaiting = (rid, who)
            self.phase = WAIT_ADVICE
            self.ports.send_request(who, rid, self.episode, self.t, self.world.cell(self.state))
            return
        self.conclude(None, 0, None)

    def awaits(self, request_id: int) -> bool:
        """Whether the reply to ``request_id`` is the one awaited (not a late one)."""
        return self.phase == WAIT_ADVICE and self.awaiting is not None \
            and self.awaiting[0] == request_id

    def advice(self, advice: int | None, importance: float | None) -> None:
        """The reply awaited arrived: its move (None: no advice, or a fault already counted)
        and the teacher's importance it carried."""
        assert self.awaiting is not None
        who = self.awaiting[1]
        self.awaiting = None
        if advice is None and self.ask_left:
            self.ask()  # no advice from this one (cannot see, or a fault): the next in rank
            return
        self.conclude(advice, who, importance)

    def advice_timed_out(self, text: str) -> None:
        """The reply awaited did not come in time: the next advisor, or the step alone."""
        self.awaiting = None
        self.fault('advice_timeouts', text)
        self.ask()

    # -- end of an episode -----------------------------------------------------------------

    def end_episode(self, steps: int, reached: bool) -> None:
        n, core, decision = self.episode, self.core, self.decision
        self.total_steps += steps
        row = {'episode': n, 'steps': steps, 'reached': reached, 'mode': decision.mode,
               'helped': core.helped, 'requests': core.requests,
               'unavailable': core.unavailable, 'helped_by': list(core.helped_by),
               'ir': decision.ir, 'ml_before': decision.ml, 'fallback': decision.fallback}
        row.update(self.faults)
        self.rows.append(row)
        self.ports.episode_ended(row)
        if n >= self.cfg.episodes:
            self.finish()
        else:
            self.phase = WAIT_MODE
            self.mode_wait_since = self.clock()
            self.try_begin_episode()

    def replay(self, now: float) -> list[dict[str, Any]]:
        """The records to republish for the current supervisor: those it lacks, once it has
        lacked them for REPLAY_GRACE seconds (a summary in flight is answered in
        milliseconds), and again every REPLAY_GRACE while it stays behind (a republished
        summary can be lost if the supervisor's subscription was not matched yet; duplicates
        are ignored there), REPLAY_TRIES times at most without progress."""
        have = len(self.rows)
        done = self.supervisors.get(self.sup_current, have)
        if (self.sup_current, done) != self.replay_key:
            self.replay_key, self.replays = (self.sup_current, done), 0
        if done >= have:
            self.behind_since = 0.0
            return []
        if not self.behind_since:
            self.behind_since = now
            return []
        if now - self.behind_since < REPLAY_GRACE or self.replays >= REPLAY_TRIES:
            return []  # in flight, or a supervisor that is gone: its successor starts anew
        self.behind_since = now
        self.replays += 1
        return self.rows[done:]

    def supervisor_has(self) -> int:
        """The episodes the current supervisor says it has."""
        return self.supervisors.get(self.sup_current, len(self.rows))

    # -- the learner's files ---------------------------------------------------------------

    def checkpoint(self) -> Checkpoint:
        return Checkpoint(config=self.cfg.to_mapping(), episode=self.episode, rows=self.rows,
                          total_steps=self.total_steps, elapsed_s=self.elapsed(),
                          next_request_id=self.next_request_id,
                          budget_left=self.core.budget_left, q=self.core.q,
                          session=self.session_id)

    def restore(self, ckpt: Checkpoint) -> None:
        """Continue from a checkpoint of this session (core.checkpoint.check_resumable)."""
        self.core.q[:] = ckpt.q
        self.episode = ckpt.episode
        self.rows = ckpt.rows
        self.total_steps, self.elapsed_before = ckpt.total_steps, ckpt.elapsed_s
        self.next_request_id, self.core.budget_left = ckpt.next_request_id, ckpt.budget_left
        self.fallback_episodes = sum(1 for r in self.rows if r.get('fallback'))
        self.resumed_from = ckpt.episode
        # The same session goes on: the nodes serving it keep serving it.
        session = ckpt.session
        if isinstance(session, str) and session.isalnum() and 0 < len(session) <= 64:
            self.session_id = session

    def results(self, elapsed: float) -> dict[str, Any]:
        """The session's ``results.json`` document."""
        rows = self.rows
        rejected = [r['episode'] for r in rows if r['mode'] == MODE_REJECTED]
        return {'config': self.cfg.to_mapping(), 'episodes': rows,
                'steps': [r['steps'] for r in rows], 'modes': [r['mode'] for r in rows],
                'helped': [r['helped'] for r in rows],
                'helped_by': [r.get('helped_by', [r['helped']]) for r in rows],
                'budget_left': self.core.budget_left,
                'rejected_at': rejected[0] if rejected else 0,
                'total_steps': self.total_steps, 'elapsed_s': elapsed,
                'steps_per_s': self.total_steps / elapsed if elapsed > 0 else None,
                'resumed_from': self.resumed_from,
                'fallback_episodes': self.fallback_episodes,
                'advice_faults': {k: sum(r.get(k, 0) for r in rows) for k in FAULTS}}
