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

from ccrl_ros.config import SessionConfig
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


class Learner:
    """Q-learning with Boltzmann exploration, and the per-step advice test of its method.

    Per episode: ``begin_episode(n, guided)``; per step: ``wants_advice(s)``, then
    ``act(s, t, advice)`` with the advisor's answer (None if not asked or not answered), then
    ``learn(s, a, outcome)``. ``episode_counts()`` gives (helped, requests, unavailable).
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

    def begin_episode(self, episode: int, guided: bool) -> None:
        self.episode = episode
        self.guided = guided
        self.inv_temp = inverse_temperature(episode, self.beta)
        self.helped = self.requests = self.unavailable = 0

    def wants_advice(self, state: int) -> bool:
        """The advice-request test of this step (IA eq. 5; CCRL's episode mode; both)."""
        if self.method == 'ia':
            return row_width(self.q[state]) < self.psi
        if self.method == 'ccrl':
            return self.guided
        if self.method == 'combined':
            return self.guided and row_width(self.q[state]) < self.psi
        return False

    def act(self, state: int, step: int, asked: bool, advice: int | None) -> int:
        """The move of this step: the advice if there is one, else the learner's own choice."""
        if asked:
            self.requests += 1
            if advice is None:
                self.unavailable += 1
            else:
                self.helped += 1
                return advice
        return softmax_choice(self.q[state], self.inv_temp,
                              rng.uniform(self.key, self.episode, step))

    def learn(self, state: int, action: int, outcome: StepOutcome) -> None:
        q_update(self.q, state, action, outcome.reward, outcome.state, outcome.terminal,
                 self.alpha, self.gamma)

    @staticmethod
    def reached(outcome: StepOutcome) -> bool:
        return outcome.event == EVENT_GOAL
