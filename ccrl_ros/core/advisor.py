"""The simulated advisor of paper III.B: softmax over the optimal Q table at temperature tau.

The advisor knows Q* (value iteration on the same world and rules); asked in state s it
suggests an action drawn from Prob(a) = exp(Q*(s,a)/tau) / sum_i exp(Q*(s,i)/tau) (eq. 6),
using its own random stream (one draw per answer, indexed by the learner's episode and step).
tau = 0.01 is an expert, tau = 1 nearly random. In the limited view it can answer only while
the robot is inside the field of view; elsewhere it returns None ("no advice").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ccrl_ros.config import AdvisorConfig
from ccrl_ros.core import rng
from ccrl_ros.core.learner import softmax_choice
from ccrl_ros.core.world import Transitions, optimal_q


@dataclass
class SimulatedAdvisor:
    """An advisor of skill tau over a fixed Q* table."""

    q_star: np.ndarray
    """Q* [S, 6] from value iteration."""
    in_view: np.ndarray
    """bool [S]: where the advisor can see the robot."""
    inv_tau: float
    """1/tau."""
    limited: bool
    """Answer only inside the field of view."""
    key: int
    """The advisor's random-stream key (from the session seed)."""

    @classmethod
    def build(cls, trans: Transitions, cfg: AdvisorConfig, seed: int,
              q_star: np.ndarray | None = None) -> 'SimulatedAdvisor':
        if q_star is None:
            q_star = optimal_q(trans, cfg.gamma)
        return cls(q_star=q_star, in_view=trans.in_view, inv_tau=1.0 / cfg.tau,
                   limited=cfg.view == 'limited', key=rng.stream_key(seed, rng.STREAM_ADVISOR))

    def can_see(self, state: int) -> bool:
        return not self.limited or bool(self.in_view[state])

    def advise(self, state: int, episode: int, step: int) -> int | None:
        """The suggested move for the learner at ``state``, or None outside the view."""
        if not self.can_see(state):
            return None
        u = rng.uniform(self.key, episode, step)
        return softmax_choice(self.q_star[state], self.inv_tau, u)
