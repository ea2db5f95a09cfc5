"""The learner node's state machine without ROS: core.learner_session.LearnerSession driven by
an in-process wire (the simulator, the supervisor and the simulated advisors of the core)
gives the reference session; a checkpoint taken mid-session resumes to the same session; an
advisor that is gone or silent is a counted fault and the step is taken alone."""
from __future__ import annotations

from collections import deque
from typing import AbstractSet, Any

import numpy as np
import pytest

from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
from ccrl_ros.core import checkpoint
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.agent import GridSimulator
from ccrl_ros.core.learner_session import DONE, WAIT_MODE, Assignment, LearnerSession
from ccrl_ros.core.selftests import Supervisor
from ccrl_ros.core.session import prepare, run_session


class Wire:
    """The other nodes, in process: every message is queued and delivered in order."""

    def __init__(self, cfg: SessionConfig, silent: AbstractSet[int] = frozenset(),
                 absent: AbstractSet[int] = frozenset()) -> None:
        self.cfg = cfg
        world, trans, q_star = prepare(cfg)
        self.world, self.trans = world, trans
        self.sim = GridSimulator(trans)
        self.sup = Supervisor(cfg.method, trans.max_steps, n_advisors=len(cfg.advisor_list))
        self.advisors = [SimulatedAdvisor.build(trans, a, cfg.seed, q_star=q_star,
                                                episodes=cfg.episodes, index=i)
                         for i, a in enumerate(cfg.advisor_list)]
        self.silent, self.absent = silent, absent
        self.queue: deque = deque()
        self.rows: list[dict[str, Any]] = []
        self.faults: list[str] = []
        self.done = False
        self.session: LearnerSession | None = None

    # -- the session's Ports
    def send_reset(self, episode: int) -> None:
        self.queue.append(('obs', self.sim.reset(episode), None))

    def send_action(self, episode: int, step: int, move: int) -> None:
        self.queue.append(('obs', None, self.sim.step(move)))

    def advisor_ready(self, who: int) -> bool:
        return who not in self.absent

    def advisor_name(self, who: int) -> str:
        return f'advisor_{who}/request_advice'

    def send_request(self, who, request_id, episode, step, cell) -> None:
        state = self.world.index(cell)
        advisor = self.advisors[who]
        if who in self.silent:
            self.queue.append(('timeout', request_id, None))
            return
        self.queue.append(('advice', request_id, (advisor.advise(state, episode, step),
                                                  advisor.importance(state))))

    def log_fault(self, key: str, text: str) -> None:
        self.faults.append(key)

    def episode_ended(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        self.sup.record(row['steps'], row['reached'], row['helped'], row['helped_by'])
        if row['episode'] < self.cfg.episodes:
            self.decide()

    def session_done(self) -> None:
        self.done = True

    def supervisor_back(self, episode: int) -> None:
        pass

    def supervisor_lost(self, episode: int, waited: float) -> None:
        pass

    # -- the loop
    def decide(self) -> None:
        d = self.sup.decide()
        self.queue.append(('mode', Assignment(d.episode, d.mode, d.order, d.ir, d.ml), None))

    def run(self, session: LearnerSession, until_episode: int | None = None) -> None:
        while self.queue and not (until_episode and len(session.rows) >= until_episode
                                  and session.phase == WAIT_MODE):
            kind, a, b = self.queue.popleft()
            if kind == 'mode':
                session.take_decision(a, '', 'sup', a.episode - 1)
            elif kind == 'obs':
                if a is not None:
                    cell = self.world.cell(a)
                    assert session.observe(session.episode, 0, cell, 0.0, 0, False, False)
                else:
                    assert session.observe(session.episode, b.step, self.world.cell(b.state),
                                           b.reward, b.event, b.terminal, b.done)
            elif kind == 'advice':
                assert session.awaits(a)
                session.advice(*b)
            else:
                assert session.awaits(a)
                session.advice_timed_out(f'no reply to {a}')


def start(cfg: SessionConfig, **kwargs: Any) -> tuple[Wire, LearnerSession]:
    wire = Wire(cfg, **kwargs)
    session = LearnerSession(cfg, wire.world, wire, 'abc123')
    wire.decide()
    session.begin()
    return wire, session


CASES = {
    'ccrl': SessionConfig(episodes=60, seed=3),
    'ia': SessionConfig(episodes=40, seed=1, method=MethodConfig(method='ia', psi=0.5)),
    'importance': SessionConfig(episodes=40, seed=2, method=MethodConfig(
        method='importance', budget=150)),
    'mistake': SessionConfig(episodes=40, seed=4, method=MethodConfig(method='mistake',
                                                                      budget=150)),
    'two advisors': SessionConfig(episodes=50, seed=5, advisors=(
        AdvisorConfig(tau=0.01, view='limited'), AdvisorConfig(tau=1.0)),
        method=MethodConfig(method='combined', psi=0.5)),
}


@pytest.mark.parametrize('name', sorted(CASES))
def test_the_session_driven_message_by_message_is_the_reference_session(name):
    cfg = CASES[name]
    wire, session = start(cfg)
    wire.run(session)
    assert wire.done and session.phase == DONE and not wire.faults
    ref = run_session(cfg)
    assert [r['steps'] for r in wire.rows] == ref.steps
    assert [r['mode'] for r in wire.rows] == [e.mode for e in ref.episodes]
    assert [r['helped_by'] for r in wire.rows] == [list(e.helped_by) for e in ref.episodes]
    assert [r['requests'] for r in wire.rows] == [e.requests for e in ref.episodes]
    assert np.array_equal(session.core.q, ref.q)
    doc = session.results(1.0)
    assert doc['steps'] == ref.steps and doc['rejected_at'] == ref.rejected_at


def test_a_checkpoint_resumes_to_the_uninterrupted_session(tmp_path):
    cfg = CASES['ccrl']
    wire, session = start(cfg)
    wire.run(session, until_episode=25)
    path = str(tmp_path / 'checkpoint.bin')
    checkpoint.write(path, session.checkpoint())
    ckpt = checkpoint.read(path)
    checkpoint.check_resumable(ckpt, cfg.to_mapping(), session.core.q.shape, path)
    resumed = LearnerSession(cfg, wire.world, wire, 'other')
    resumed.restore(ckpt)
    assert resumed.session_id == 'abc123' and resumed.resumed_from == 25
    wire.queue.clear()
    wire.decide()
    resumed.begin()
    wire.run(resumed)
    ref = run_session(cfg)
    assert [r['steps'] for r in resumed.rows] == ref.steps
    assert np.array_equal(resumed.core.q, ref.q)
    with pytest.raises(Exception, match='checkpoint of another session'):
        checkpoint.check_resumable(ckpt, cfg.replace(seed=9).to_mapping(),
                                   session.core.q.shape, path)


@pytest.mark.parametrize('how', ['absent', 'silent'])
def test_an_advisor_gone_or_silent_is_a_fault_and_the_step_is_taken_alone(how):
    cfg = CASES['ccrl']
    wire, session = start(cfg, **{how: {0}})
    wire.run(session)
    assert wire.done
    kind = 'advice_no_service' if how == 'absent' else 'advice_timeouts'
    requests = sum(r['requests'] for r in wire.rows)
    assert requests > 0 and sum(r[kind] for r in wire.rows) == requests
    assert sum(r['helped'] for r in wire.rows) == 0
    assert sum(r['unavailable'] for r in wire.rows) == requests
    assert set(wire.faults) == {kind + ('0' if how == 'absent' else '')}


def test_a_decision_of_another_session_or_an_old_episode_is_ignored():
    cfg = SessionConfig(episodes=3)
    wire = Wire(cfg)
    session = LearnerSession(cfg, wire.world, wire, 'mine')
    wire.sup.decide()  # what the supervisor decided for episode 1, delivered below
    session.begin()
    session.take_decision(Assignment(1, 0, (0,)), 'theirs', 'x', 0)
    assert session.episode == 0 and not wire.queue
    session.take_decision(Assignment(1, 0, (0,)), 'mine', 'x', 0)
    assert session.episode == 1 and wire.queue
    wire.run(session, until_episode=2)
    assert session.episode == 2 and session.phase == WAIT_MODE
    session.take_decision(Assignment(1, 0, (0,)), '', 'x', 0)  # an old episode's
    assert 1 not in session.decisions and session.episode == 2
    wire.run(session)
    assert wire.done and len(wire.rows) == 3
