"""The reference session, for every method: the specification the engine and the nodes match.

    for episode n = 1 .. episodes:
        decision = supervisor.decide()                 # CCRL tests (ccrl, combined)
        s = start; for step t = 0 .. max_steps-1:
            ask = learner.wants_advice(s)              # the method's test (records/methods.py)
            i = first advisor of decision.order that sees s     # several advisors
            a = advisor[i].advise(s, n, t) if ask else None   # None outside a limited view
            if a is None: a = softmax(Q[s], 1/T = n^beta, u = learner draw (n, t))
            s', r = world[s, a];  backup (as if chosen, paper II.A);  stop at the goal (or a
            terminating collision); otherwise s = s'
        supervisor.record(steps, reached goal, helped steps, helped steps per advisor)

This readable loop *is* the specification of ccrl_ros: the numba engine and the ROS node
system are tested to reproduce its sessions exactly for the same seed. Each method's per-step
test (``wants_advice``) follows its record in :mod:`ccrl_ros.records.methods` (the baselines: the
module docstring of :mod:`ccrl_ros.core.agent`). A guided step executes the advised move and
updates Q as if the learner had chosen it (paper II.A).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ccrl_ros.config import SessionConfig
from ccrl_ros.core import measures
from ccrl_ros.records import methods
from ccrl_ros.core.advisor import SimulatedAdvisor, pick_advisor
from ccrl_ros.core.agent import GridSimulator, Learner
from ccrl_ros.core.learner import greedy_action
from ccrl_ros.core.selftests import MODE_GUIDED, Supervisor
from ccrl_ros.core.world import EVENT_GOAL, GridWorld, Transitions, load_world


STEP_METHODS = tuple(m.name for m in methods.ALL if m.per_step)
"""Methods that ask per step: their AR counts the episodes with at least one request."""


@dataclass
class EpisodeRecord:
    """What one episode did."""

    episode: int
    steps: int
    reached: bool
    mode: int
    helped: int
    """Steps executed on advice."""
    requests: int
    """Steps on which the learner asked (answered or not)."""
    unavailable: int
    """Requests the advisor could not answer (outside the field of view)."""
    ir: float
    t_c: float
    t_p: float
    ml: int
    """ML after this episode (several advisors: the sum of their ML_i)."""
    helped_by: tuple[int, ...] = ()
    """Steps executed on each advisor's answer."""


@dataclass
class SessionResult:
    """A finished session: per-episode records, the final Q table and the measures."""

    config: SessionConfig
    optimal_length: int
    episodes: list[EpisodeRecord]
    q: np.ndarray
    rejected_at: int
    converged_at: int
    greedy_length: int
    """Steps of the final greedy policy from the start to the goal; -1 if it never arrives."""
    extra: dict = field(default_factory=dict)
    advisor_ml: tuple[int, ...] = ()
    """Final ML_i of each advisor."""
    advisor_trust: tuple[float, ...] = ()
    """Final trust posterior mean a_i / (a_i + b_i) of each advisor."""
    advisor_refused: tuple[bool, ...] = ()
    """Whether each advisor is refused at the end (Supervisor.refused)."""

    @property
    def advisor_hs(self) -> tuple[int, ...]:
        """Helped steps per advisor over the session."""
        return tuple(int(sum(col)) for col in zip(*(e.helped_by for e in self.episodes)))

    @property
    def steps(self) -> list[int]:
        return [e.steps for e in self.episodes]

    def arrays(self) -> measures.SessionArrays:
        """What the measures are computed from (:class:`ccrl_ros.core.measures.SessionArrays`)."""
        e = self.episodes
        return measures.SessionArrays(
            steps=[r.steps for r in e], reached=[r.reached for r in e],
            mode=[r.mode for r in e], helped=[r.helped for r in e],
            requests=[r.requests for r in e], unavailable=[r.unavailable for r in e],
            per_step=methods.method(self.config.method.method).per_step,
            optimal_length=self.optimal_length, greedy_length=self.greedy_length,
            greedy_sp=self.config.sp_definition == 'greedy', rejected_at=self.rejected_at,
            converged_at=self.converged_at, episode=[r.episode for r in e])

    def measures(self) -> dict[str, np.ndarray]:
        """Every measure of the table (:func:`ccrl_ros.core.measures.compute_measures`)."""
        return measures.compute_measures(self.arrays())

    @property
    def hs(self) -> int:
        """Helped steps: steps executed on advice during the session."""
        return int(self.measures()['hs'])

    @property
    def ar(self) -> int:
        """Advice requests: episodes the learner spent in guided mode (CCRL's request unit);
        for IA and the baselines, the episodes in which it asked at least once."""
        return int(self.measures()['ar'])

    @property
    def requests(self) -> int:
        return int(self.measures()['requests'])

    @property
    def final_steps(self) -> int:
        return self.episodes[-1].steps

    @property
    def sp_final(self) -> bool:
        return bool(self.measures()['sp_final'])

    @property
    def sp_greedy(self) -> bool:
        return bool(self.measures()['sp_greedy'])

    @property
    def success(self) -> bool:
        """Success for SP under the configured definition."""
        return bool(self.measures()['sp'])


def greedy_path_length(q: np.ndarray, trans: Transitions) -> int:
    """Follow argmax Q from the start; the steps to the goal, or -1 within the step limit."""
    s = trans.start
    for t in range(trans.max_steps):
        a = greedy_action(q[s])
        if trans.event[s, a] == EVENT_GOAL:
            return t + 1
        if trans.terminal[s, a]:
            return -1
        s = int(trans.next_state[s, a])
    return -1


def prepare(cfg: SessionConfig, world: GridWorld | None = None
            ) -> tuple[GridWorld, Transitions, np.ndarray]:
    """Load and compile the world, and compute the advisor's Q* once."""
    from ccrl_ros.core.world import optimal_q
    world = world or load_world(cfg.world)
    trans = world.compile(cfg.env)
    return world, trans, optimal_q(trans, cfg.advisor_list[0].gamma)


def run_session(cfg: SessionConfig, world: GridWorld | None = None,
                trans: Transitions | None = None, q_star: np.ndarray | None = None
                ) -> SessionResult:
    """Run one session with the reference loop."""
    if trans is None or q_star is None:
        world, trans, q_star = prepare(cfg, world)
    assert world is not None
    advisors = [SimulatedAdvisor.build(trans, acfg, cfg.seed, q_star=q_star,
                                       episodes=cfg.episodes, index=i)
                for i, acfg in enumerate(cfg.advisor_list)]
    advisor = advisors[0]
    supervisor = Supervisor(cfg.method, trans.max_steps, n_advisors=len(advisors))
    learner = Learner(cfg, trans.reward.shape[0])
    world_side = GridSimulator(trans)
    records: list[EpisodeRecord] = []
    for n in range(1, cfg.episodes + 1):
        decision = supervisor.decide()
        learner.begin_episode(n, decision.mode == MODE_GUIDED)
        s = world_side.reset(n)
        reached = False
        while True:
            t = world_side.step_count
            importance = advisor.importance(s) if learner.teacher_initiated else 0.0
            asked = learner.wants_advice(s, importance)
            who = pick_advisor(decision.order, advisors, s) if asked else None
            advice = advisors[who].advise(s, n, t) if who is not None else None
            a = learner.act(s, t, asked, advice, 0 if who is None else who)
            outcome = world_side.step(a)
            learner.learn(s, a, outcome)
            reached = Learner.reached(outcome)
            if outcome.done:
                break
            s = outcome.state
        steps = world_side.step_count
        supervisor.record(steps, reached, learner.helped, learner.helped_by)
        records.append(EpisodeRecord(
            episode=n, steps=steps, reached=reached, mode=decision.mode,
            helped=learner.helped, requests=learner.requests,
            unavailable=learner.unavailable, ir=decision.ir, t_c=decision.t_c,
            t_p=decision.t_p, ml=supervisor.ml, helped_by=tuple(learner.helped_by)))
    q = learner.q
    return SessionResult(config=cfg, optimal_length=world.optimal_length, episodes=records,
                         q=q, rejected_at=supervisor.rejected_at,
                         converged_at=supervisor.converged_at,
                         greedy_length=greedy_path_length(q, trans),
                         advisor_ml=tuple(supervisor.advisor_ml),
                         advisor_trust=tuple(supervisor.advisor_trust(i)
                                             for i in range(len(advisors))),
                         advisor_refused=tuple(supervisor.refused(i)
                                               for i in range(len(advisors))))
