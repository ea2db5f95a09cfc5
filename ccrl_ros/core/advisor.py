"""The simulated advisor of paper III.B, and the advisor models beyond it.

The advisor knows Q* (value iteration on the same world and rules). Asked in state s, the
paper's advisor (``model: softmax``) suggests an action drawn from
Prob(a) = exp(Q*(s,a)/tau) / sum_i exp(Q*(s,i)/tau) (eq. 6), using its own random stream (one
draw u per answer, indexed by the learner's episode and step). tau = 0.01 is an expert, tau = 1
nearly random. The other models (``AdvisorConfig.model``):

* ``reliable``: if u < rho the best move by Q* (argmax, ties to the lowest action), else a
  uniformly random move int(6 * v);
* ``degrading``: softmax at tau_n = tau + (tau_end - tau) * (n - 1) / (N - 1) in episode n of
  N (tau for a one-episode session), so an expert turns into a poor advisor over the session;
* ``adversarial``: if u < rho the worst move by Q* (argmin, ties to the lowest action), else the
  softmax answer at tau with draw v.

v is the answer's second number, from the same counter-based function with another stream id
(``STREAM_ADVISOR_AUX``), drawn only when it is used. In the limited view every model
answers only while the robot is inside the field of view; elsewhere it returns None.

A session with several advisors (``SessionConfig.advisors``) builds one per index: advisor i
draws u and v from the stream ids ``rng.advisor_stream(i, STREAM_ADVISOR)`` and
``rng.advisor_stream(i, STREAM_ADVISOR_AUX)``, which are the single advisor's for i = 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ccrl_ros.config import AdvisorConfig
from ccrl_ros.core import rng
from ccrl_ros.records import advisor_models
# The models' codes and the degrading schedule are the records' (re-exported here).
from ccrl_ros.records.advisor_models import MODEL_ADVERSARIAL as MODEL_ADVERSARIAL
from ccrl_ros.records.advisor_models import MODEL_CODES as MODEL_CODES
from ccrl_ros.records.advisor_models import MODEL_DEGRADING as MODEL_DEGRADING
from ccrl_ros.records.advisor_models import MODEL_RELIABLE as MODEL_RELIABLE
from ccrl_ros.records.advisor_models import MODEL_SOFTMAX as MODEL_SOFTMAX
from ccrl_ros.records.advisor_models import degrading_inv_tau as degrading_inv_tau
from ccrl_ros.core.learner import N_ACTIONS, greedy_action, row_width, softmax_choice
from ccrl_ros.core.world import Transitions, optimal_q

STREAM_ADVISOR_AUX = 4
"""Stream id of an answer's second number (reliable: the random move; adversarial: the softmax
draw). rng's ids are 1-3."""


def worst_action(q_row: np.ndarray) -> int:
    """argmin with ties to the lowest action index."""
    worst = 0
    for a in range(1, N_ACTIONS):
        if q_row[a] < q_row[worst]:
            worst = a
    return worst


@dataclass
class SimulatedAdvisor:
    """An advisor of skill tau over a fixed Q* table; its model's record
    (:mod:`ccrl_ros.records.advisor_models`) gives its answer."""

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
    config: AdvisorConfig = field(default_factory=AdvisorConfig)
    """Its settings: the model and the model's parameters."""
    episodes: int = 1
    """Session length (the degrading model's time axis)."""
    aux_key: int = 0
    """The key of the answers' second numbers."""
    n_actions: int = N_ACTIONS

    @property
    def model(self) -> str:
        return self.config.model

    @classmethod
    def build(cls, trans: Transitions, cfg: AdvisorConfig, seed: int,
              q_star: np.ndarray | None = None, episodes: int = 1, index: int = 0
              ) -> 'SimulatedAdvisor':
        """The advisor of ``cfg``; ``index`` is its place among the session's advisors."""
        if q_star is None:
            q_star = optimal_q(trans, cfg.gamma)
        key = rng.stream_key(seed, rng.advisor_stream(index, rng.STREAM_ADVISOR))
        aux_key = rng.stream_key(seed, rng.advisor_stream(index, STREAM_ADVISOR_AUX))
        return cls(q_star=q_star, in_view=trans.in_view, inv_tau=1.0 / cfg.tau,
                   limited=cfg.view == 'limited', key=key, config=cfg, episodes=episodes,
                   aux_key=aux_key)

    def can_see(self, state: int) -> bool:
        return not self.limited or bool(self.in_view[state])

    def importance(self, state: int) -> float:
        """The teacher's importance of a state, max Q* - min Q* (Torrey & Taylor 2013)."""
        return row_width(self.q_star[state])

    def advise(self, state: int, episode: int, step: int) -> int | None:
        """The suggested move for the learner at ``state``, or None outside the view."""
        if not self.can_see(state):
            return None
        answer = advisor_models.BY_NAME[self.config.model].answer
        return answer(self, self.q_star[state], rng.uniform(self.key, episode, step), episode,
                      step)

    # The words a model's answer is written in (advisor_models.Answering).
    def aux(self, episode: int, step: int) -> float:
        """The answer's second uniform number (stream STREAM_ADVISOR_AUX)."""
        return rng.uniform(self.aux_key, episode, step)

    def softmax(self, row: Any, inv_tau: float, u: float) -> int:
        return softmax_choice(row, inv_tau, u)

    def best(self, row: Any) -> int:
        return greedy_action(row)

    def worst(self, row: Any) -> int:
        return worst_action(row)


def pick_advisor(order: Sequence[int], advisors: Sequence[SimulatedAdvisor],
                 state: int) -> int | None:
    """The advisor that answers a request in ``state``: the first of ``order`` (the
    Supervisor's ranking, most trusted first) that can see the robot; None if none can."""
    for i in order:
        if advisors[i].can_see(state):
            return i
    return None
