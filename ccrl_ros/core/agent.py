"""Step-wise pieces of a session, shared by the reference loop and the ROS nodes.

:class:`Learner` is the robot's learning mind (Q table, exploration stream, the IA width test,
the bookkeeping of one episode); :class:`GridSimulator` is the world's side of the lockstep (it
owns the robot's cell and the step counter). The reference loop in :mod:`ccrl_ros.core.session`
drives them directly; the learner and simulator nodes drive the very same classes from
messages, which is what makes the node system reproduce the reference session exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ccrl_ros.config import ADVISING_METHODS, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.core.learner import inverse_temperature, q_update, row_width, softmax_choice
from ccrl_ros.core.world import EVENT_GOAL, Transitions


@dataclass
class StepOutcome:
    """What the world did with one move."""

    state: int
    """The robot's state after the move."""
    reward: float
    event: int
    """EVENT_STEP, EVENT_GOAL or EVENT_COLLISION."""
    terminal: bool
    """The move ended the episode by its nature (goal, or a terminating collision)."""
    step: int
    """Steps taken in this episode, this one included."""
    done: bool
    """The episode is over: terminal, or the step limit reached."""


class GridSimulator:
    """The world's side: reset to the start, apply moves, count steps, end episodes."""

    def __init__(self, trans: Transitions) -> None:
        self.trans = trans
        self.state = trans.start
        self.step_count = 0
        self.episode = 0

    def reset(self, episode: int) -> int:
        self.episode = episode
        self.state = self.trans.start
        self.step_count = 0
        return self.state

    def step(self, action: int) -> StepOutcome:
        if not 0 <= action < self.trans.next_state.shape[1]:
            raise ValueError(f'action: got {action!r}, allowed an integer in [0, 5]')
        s = self.state
        s2 = int(self.trans.next_state[s, action])
        terminal = bool(self.trans.terminal[s, action])
        self.step_count += 1
        self.state = s2
        done = terminal or self.step_count >= self.trans.max_steps
        return StepOutcome(state=s2, reward=float(self.trans.reward[s, action]),
                           event=int(self.trans.event[s, action]), terminal=terminal,
                           step=self.step_count, done=done)


TEACHER_INITIATED = ('early', 'importance', 'mistake')
"""Baselines in which the teacher decides when to advise (Torrey & Taylor 2013)."""


class Learner:
    """Q-learning with Boltzmann exploration, and the per-step advice test of its method.

    Per episode: ``begin_episode(n, guided)``; per step: ``wants_advice(s, importance)``, then
    ``act(s, t, advice)`` with the advisor's answer (None if not asked or not answered), then
    ``learn(s, a, outcome)``. ``episode_counts()`` gives (helped, requests, unavailable).

    The action-advising baselines (``ADVISING_METHODS``) spend a per-session budget of advised
    steps (``budget_left``); while it lasts, a step is a request when

    * early: always (the teacher advises from the first step until the budget is spent);
    * importance: the teacher's importance of the state, max Q* - min Q* (the ``importance``
      argument, from :meth:`SimulatedAdvisor.importance`), exceeds ``MethodConfig.importance``;
    * mistake: as importance; the learner first makes its own softmax draw, exactly as when
      acting alone, and the teacher's answer replaces it only if it differs (only a corrected
      step is a helped step and costs budget, so an uncorrected step is the autonomous one);
    * ask_uncertain: the learner's Q range in the state is below ``psi`` (IA's test, budgeted);
    * ask_important: the learner's Q range exceeds ``student_importance`` (Amir et al. 2016).

    The teacher's answer is the advisor model's (softmax at tau by default); a request outside a
    limited view is unanswered (counted unavailable), for the teacher-initiated methods too:
    the teacher cannot advise a robot it cannot see.

    With several advisors (``SessionConfig.advisors``) the caller picks who answers
    (:func:`ccrl_ros.core.advisor.pick_advisor` over the Supervisor's ranking) and passes its
    index to ``act``; ``helped_by[i]`` counts the steps advisor i's answer was executed.
    """

    def __init__(self, cfg: SessionConfig, n_states: int, q: np.ndarray | None = None) -> None:
        self.method = cfg.method.method
        self.psi = cfg.method.psi
        self.alpha = cfg.learner.alpha
        self.gamma = cfg.learner.gamma
        self.beta = cfg.learner.beta
        self.key = rng.stream_key(cfg.seed, rng.STREAM_LEARNER)
        self.q = np.zeros((n_states, 6), dtype=np.float64) if q is None else q
        self.episode = 0
        self.guided = False
        self.inv_temp = 1.0
        self.helped = self.requests = self.unavailable = 0
        self.n_advisors = len(cfg.advisor_list)
        self.helped_by = [0] * self.n_advisors
        """Steps of this episode executed on each advisor's answer."""
        m = cfg.method
        self.budgeted = self.method in ADVISING_METHODS
        self.budget_left = m.budget if self.budgeted else -1
        """Advised steps left this session (-1: the method has no budget)."""
        self.importance_threshold = m.importance
        self.student_importance = m.student_importance

    @property
    def teacher_initiated(self) -> bool:
        """Whether wants_advice needs the teacher's importance of the state."""
        return self.method in TEACHER_INITIATED

    @property
    def watches(self) -> bool:
        """Whether this step's state must be shown to the teacher for its importance (the
        importance and mistake baselines while the budget lasts; early needs none)."""
        return self.teacher_initiated and self.method != 'early' and self.budget_left > 0

    def begin_episode(self, episode: int, guided: bool) -> None:
        self.episode = episode
        self.guided = guided
        self.inv_temp = inverse_temperature(episode, self.beta)
        self.helped = self.requests = self.unavailable = 0
        self.helped_by = [0] * self.n_advisors

    def wants_advice(self, state: int, importance: float = 0.0) -> bool:
        """The advice-request test of this step (IA eq. 5; CCRL's episode mode; both; the
        baselines' tests, ``importance`` being the teacher's importance of the state)."""
        if self.budgeted:
            if self.budget_left <= 0:
                return False
            if self.method == 'early':
                return True
            if self.method == 'ask_uncertain':
                return row_width(self.q[state]) < self.psi
            if self.method == 'ask_important':
                return row_width(self.q[state]) > self.student_importance
            return importance > self.importance_threshold
        if self.method == 'ia':
            return row_width(self.q[state]) < self.psi
        if self.method == 'ccrl':
            return self.guided
        if self.method == 'combined':
            return self.guided and row_width(self.q[state]) < self.psi
        return False

    def act(self, state: int, step: int, asked: bool, advice: int | None,
            advisor: int = 0) -> int:
        """The move of this step: the advice if there is one (from advisor index
        ``advisor``), else the learner's own choice."""
        if asked:
            self.requests += 1
            if advice is None:
                self.unavailable += 1
            else:
                if self.method == 'mistake':
                    own = softmax_choice(self.q[state], self.inv_temp,
                                         rng.uniform(self.key, self.episode, step))
                    if own == advice:
                        return own
                self.helped += 1
                self.helped_by[advisor] += 1
                if self.budgeted:
                    self.budget_left -= 1
                return advice
        return softmax_choice(self.q[state], self.inv_temp,
                              rng.uniform(self.key, self.episode, step))

    def learn(self, state: int, action: int, outcome: StepOutcome) -> None:
        q_update(self.q, state, action, outcome.reward, outcome.state, outcome.terminal,
                 self.alpha, self.gamma)

    @staticmethod
    def reached(outcome: StepOutcome) -> bool:
        return outcome.event == EVENT_GOAL
