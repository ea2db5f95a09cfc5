"""Step-wise pieces of a session, shared by the reference loop and the ROS nodes.

:class:`Learner` is the robot's learning mind (Q table, exploration stream, the IA width test,
the bookkeeping of one episode); :class:`GridSimulator` is the world's side of the lockstep (it
owns the robot's cell and the step counter). The reference loop in :mod:`ccrl_ros.core.session`
drives them directly; the learner and simulator nodes drive the very same classes from
messages, which is what makes the node system reproduce the reference session exactly.

The learner (:class:`Learner`). Per episode: ``begin_episode(n, guided)``; per step:
``wants_advice(s, importance)``, then ``act(s, t, advice)`` with the advisor's answer (None if
not asked or not answered), then ``learn(s, a, outcome)``. ``episode_counts()`` gives
(helped, requests, unavailable).

The action-advising baselines (``Method.budgeted``) spend a per-session budget of advised
steps (``budget_left``); while it lasts, a step is a request when

* early: always (the teacher advises from the first step until the budget is spent);
* importance: the teacher's importance of the state, max Q* - min Q* (the ``importance``
  argument, from ``SimulatedAdvisor.importance``), exceeds ``MethodConfig.importance``;
* mistake: as importance; the learner first makes its own softmax draw, exactly as when
  acting alone, and the teacher's answer replaces it only if it differs (only a corrected
  step is a helped step and costs budget, so an uncorrected step is the autonomous one);
* ask_uncertain: the learner's Q range in the state is below ``psi`` (IA's test, budgeted);
* ask_important: the learner's Q range exceeds ``student_importance`` (Amir et al. 2016).

The teacher's answer is the advisor model's (softmax at tau by default); a request outside a
limited view is unanswered (counted unavailable), for the teacher-initiated methods too:
the teacher cannot advise a robot it cannot see.

With several advisors (``SessionConfig.advisors``) the caller picks who answers
(``ccrl_ros.core.advisor.pick_advisor`` over the Supervisor's ranking) and passes its
index to ``act``; ``helped_by[i]`` counts the steps advisor i's answer was executed.

The learning rules the paper leaves open (``docs/choices.md``, "The learner" and "The rules
the fit searched"):

* ``learn`` backs a move up with the learner's ``update`` rule, or, for a move executed on
  advice, with ``advised_update`` (``same``: the learner's own rule; ``none``: no update).
  A SARSA backup needs the next move: it is kept pending and applied in the next ``act``,
  once that move is chosen (so the width test and the choice of that step see Q without
  it, as in textbook SARSA); a move that ends the episode, or does not bootstrap, is backed
  up at once (at the step limit with max Q(s'), there being no next move).
* A collision does not bootstrap with ``env.collision_update: terminal``.
* ``ia_width: tried``: the width tests use the range over the actions updated so far in
  the state (``tried``, a bit mask per state).
* ``q_init`` and ``temperature_episode``: the initial Q table and eq. (7)'s n.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ccrl_ros.config import SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.records import methods
from ccrl_ros.core.learner import (initial_q, inverse_temperature, q_update, row_width,
                                   sarsa_update, softmax_choice, tried_width)
from ccrl_ros.core.world import EVENT_COLLISION, EVENT_GOAL, Transitions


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


TEACHER_INITIATED = tuple(m.name for m in methods.ALL if m.teacher_initiated)
"""Baselines in which the teacher decides when to advise (Torrey & Taylor 2013)."""


class Learner:
    """Q-learning with Boltzmann exploration, and the per-step advice test of its method
    (its contract: the module docstring)."""

    def __init__(self, cfg: SessionConfig, n_states: int, q: np.ndarray | None = None) -> None:
        self.method = cfg.method.method
        self.traits = methods.method(self.method)
        """The method's record (:mod:`ccrl_ros.records.methods`)."""
        self.psi = cfg.method.psi
        self.alpha = cfg.learner.alpha
        self.gamma = cfg.learner.gamma
        self.beta = cfg.learner.beta
        self.key = rng.stream_key(cfg.seed, rng.STREAM_LEARNER)
        lc = cfg.learner
        if q is None:
            q = initial_q(lc.q_init, lc.q_init_scale, n_states,
                          rng.stream_key(cfg.seed, rng.STREAM_Q_INIT))
        self.q = q
        self.update_rule = lc.update
        self.advised_rule = lc.update if lc.advised_update == 'same' else lc.advised_update
        self.cut_collisions = cfg.env.collision_update == 'terminal'
        self.temperature_offset = 1 if lc.temperature_episode == 'performed' else 0
        self.tried: np.ndarray | None = (np.zeros(n_states, dtype=np.int64)
                                         if cfg.method.ia_width == 'tried' else None)
        """Per state, the bit mask of the actions whose Q was updated (ia_width: tried)."""
        self.pending: tuple[int, int, float, int] | None = None
        """A SARSA backup (s, a, r, s') waiting for the move taken in s'."""
        self.advised = False
        """Whether the move of the last ``act`` was executed on advice."""
        self.episode = 0
        self.guided = False
        self.inv_temp = 1.0
        self.helped = self.requests = self.unavailable = 0
        self.n_advisors = len(cfg.advisor_list)
        self.helped_by = [0] * self.n_advisors
        """Steps of this episode executed on each advisor's answer."""
        m = cfg.method
        self.budgeted = self.traits.budgeted
        self.budget_left = m.budget if self.budgeted else -1
        """Advised steps left this session (-1: the method has no budget)."""
        self.importance_threshold = m.importance
        self.student_importance = m.student_importance

    @property
    def teacher_initiated(self) -> bool:
        """Whether wants_advice needs the teacher's importance of the state."""
        return self.traits.teacher_initiated

    @property
    def watches(self) -> bool:
        """Whether this step's state must be shown to the teacher for its importance (the
        importance and mistake baselines while the budget lasts; early needs none)."""
        return self.traits.watches and self.budget_left > 0

    def begin_episode(self, episode: int, guided: bool) -> None:
        self.episode = episode
        self.guided = guided
        self.inv_temp = inverse_temperature(episode - self.temperature_offset, self.beta)
        self.helped = self.requests = self.unavailable = 0
        self.helped_by = [0] * self.n_advisors

    def wants_advice(self, state: int, importance: float = 0.0) -> bool:
        """The advice-request test of this step (IA eq. 5; CCRL's episode mode; both; the
        baselines' tests, ``importance`` being the teacher's importance of the state)."""
        if self.budgeted and self.budget_left <= 0:
            return False
        test = self.traits.request
        if test == methods.WIDTH:
            return self.width(state) < self.psi
        if test == methods.GUIDED:
            return self.guided
        if test == methods.GUIDED_WIDTH:
            return self.guided and self.width(state) < self.psi
        if test == methods.ALWAYS:
            return True
        if test == methods.STUDENT:
            return self.width(state) > self.student_importance
        if test == methods.TEACHER:
            return importance > self.importance_threshold
        return False

    def width(self, state: int) -> float:
        """The learner's Q range in ``state`` (eq. 5; ``ia_width``)."""
        if self.tried is None:
            return row_width(self.q[state])
        return tried_width(self.q[state], int(self.tried[state]))

    def act(self, state: int, step: int, asked: bool, advice: int | None,
            advisor: int = 0) -> int:
        """The move of this step: the advice if there is one (from advisor index
        ``advisor``), else the learner's own choice. A pending SARSA backup of the previous
        move is applied with it."""
        action = self._choose(state, step, asked, advice, advisor)
        if self.pending is not None:
            s, a, r, s2 = self.pending
            sarsa_update(self.q, s, a, r, s2, action, self.alpha, self.gamma)
            self._mark_tried(s, a)
            self.pending = None
        return action

    def _choose(self, state: int, step: int, asked: bool, advice: int | None,
                advisor: int) -> int:
        self.advised = False
        if asked:
            self.requests += 1
            if advice is None:
                self.unavailable += 1
            else:
                if self.traits.corrects_mistakes:
                    own = softmax_choice(self.q[state], self.inv_temp,
                                         rng.uniform(self.key, self.episode, step))
                    if own == advice:
                        return own
                self.helped += 1
                self.helped_by[advisor] += 1
                if self.budgeted:
                    self.budget_left -= 1
                self.advised = True
                return advice
        return softmax_choice(self.q[state], self.inv_temp,
                              rng.uniform(self.key, self.episode, step))

    def learn(self, state: int, action: int, outcome: StepOutcome) -> None:
        """Back up the move ``action`` just taken in ``state`` (class docstring)."""
        rule = self.advised_rule if self.advised else self.update_rule
        if rule == 'none':
            return
        no_bootstrap = outcome.terminal or (self.cut_collisions
                                            and outcome.event == EVENT_COLLISION)
        if rule == 'sarsa' and not no_bootstrap and not outcome.done:
            self.pending = (state, action, outcome.reward, outcome.state)
            return
        q_update(self.q, state, action, outcome.reward, outcome.state, no_bootstrap,
                 self.alpha, self.gamma)
        self._mark_tried(state, action)

    def _mark_tried(self, state: int, action: int) -> None:
        if self.tried is not None:
            self.tried[state] |= 1 << action

    @staticmethod
    def reached(outcome: StepOutcome) -> bool:
        return outcome.event == EVENT_GOAL
