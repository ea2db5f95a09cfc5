"""The advisor alone (paper Fig. 1): how well a softmax advisor of temperature tau walks a world.

The simulated advisor of ``ccrl_ros.core.advisor`` is put in charge of the robot: from the
start it takes every step it suggests, on the compiled world (so the collision and wall rules of
``ccrl_ros.config.EnvConfig`` apply: with ``collision: restart`` a collision puts the
robot back on the start and the episode goes on, with ``terminate`` it ends the episode as a
failure), until it reaches the goal or the step limit. Nothing is learned. For each tau this
gives the advisor's average steps and the percentage of episodes on an optimal path, the two
curves of Fig. 1 (13 steps and 100 % at tau = 0.01 for world I; about 178 steps and 0 % at
tau = 1 in the paper).

Choices (collected into docs/choices.md):

* An episode that misses the goal costs the step limit in the average, as T_i of a failed
  episode does for the learner's self-tests (``MethodConfig.failed_cost`` default); with
  ``collision: restart`` failed episodes use the whole limit anyway.
* Episode n of the advisor-alone run uses the advisor's random stream of session ``seed`` at
  (n, step), the same draws the advisor would make for a learner, so the curves describe the
  very advisor the sweeps use. ``advisor_episode`` drives one episode through
  ``SimulatedAdvisor.advise``; ``advisor_episodes`` runs all episodes at once with the
  same arithmetic (tested identical), since Fig. 1 is drawn at the end of every sweep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ccrl_ros.config import AdvisorConfig, EnvConfig
from ccrl_ros.core import rng
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.learner import N_ACTIONS
from ccrl_ros.core.world import EVENT_GOAL, GridWorld, Transitions, load_world, optimal_q

DEFAULT_TAUS = (0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""Fig. 1's range, tau = 0.01 (expert) to 1 (random)."""


@dataclass(frozen=True)
class SkillPoint:
    """The advisor-alone performance at one temperature."""

    tau: float
    episodes: int
    mean_steps: float
    """Mean steps per episode (a failed episode counts the step limit)."""
    pct_optimal: float
    """Percentage of episodes that reached the goal in the optimal number of steps."""
    pct_reached: float
    """Percentage of episodes that reached the goal at all."""


def advisor_episode(advisor: SimulatedAdvisor, trans: Transitions, episode: int
                    ) -> tuple[int, bool]:
    """(steps, reached goal) of one episode in which the advisor drives the robot."""
    s = trans.start
    for t in range(trans.max_steps):
        a = advisor.advise(s, episode, t)
        assert a is not None  # a full-view advisor always answers
        if trans.event[s, a] == EVENT_GOAL:
            return t + 1, True
        if trans.terminal[s, a]:
            return t + 1, False
        s = int(trans.next_state[s, a])
    return trans.max_steps, False


def advisor_tables(advisor: SimulatedAdvisor) -> tuple[np.ndarray, np.ndarray]:
    """Per state, the running sums of the advisor's softmax weights and the fallback action.

    The same floating-point operations in the same order as
    :func:`ccrl_ros.core.learner.softmax_choice` (max, ``math.exp`` of the shifted values,
    left-to-right sums), so a draw u picks the same action from these tables as from the
    function: the first a with ``u * total < cum[a]``, else the last action of non-zero weight.
    """
    n_states = advisor.q_star.shape[0]
    cum = np.zeros((n_states, N_ACTIONS), dtype=np.float64)
    last = np.zeros(n_states, dtype=np.int64)
    for s in range(n_states):
        row = advisor.q_star[s]
        m = row[0]
        for a in range(1, N_ACTIONS):
            if row[a] > m:
                m = row[a]
        acc = 0.0
        for a in range(N_ACTIONS):
            w = math.exp((row[a] - m) * advisor.inv_tau)
            if w > 0.0:
                last[s] = a
            acc += w
            cum[s, a] = acc
    return cum, last


def _uniforms(key: int, episodes: np.ndarray, step: int) -> np.ndarray:
    """:func:`ccrl_ros.core.rng.uniform` for many episodes at one step (exact uint64 math)."""
    with np.errstate(over='ignore'):
        z = (np.uint64(key) + ((episodes << np.uint64(rng.STEP_BITS)) | np.uint64(step))
             * np.uint64(rng.GOLDEN))
        z = (z ^ (z >> np.uint64(30))) * np.uint64(rng.MIX1)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(rng.MIX2)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * rng.UNIT


def advisor_episodes(advisor: SimulatedAdvisor, trans: Transitions, episodes: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(steps, reached) of advisor-driven episodes 1..episodes, all at once.

    The same episodes as :func:`advisor_episode` one by one (tested), vectorised over the
    episodes so Fig. 1 costs milliseconds instead of seconds.
    """
    cum, last = advisor_tables(advisor)
    total = cum[:, -1]
    ep = np.arange(1, episodes + 1, dtype=np.uint64)
    state = np.full(episodes, trans.start, dtype=np.int64)
    alive = np.ones(episodes, dtype=bool)
    steps = np.full(episodes, trans.max_steps, dtype=np.int64)
    reached = np.zeros(episodes, dtype=bool)
    for t in range(trans.max_steps):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        s = state[idx]
        x = _uniforms(advisor.key, ep[idx], t) * total[s]
        below = x[:, None] < cum[s]
        a = np.where(below.any(axis=1), below.argmax(axis=1), last[s])
        goal = trans.event[s, a] == EVENT_GOAL
        done = trans.terminal[s, a]
        reached[idx[goal]] = True
        steps[idx[done]] = t + 1
        alive[idx[done]] = False
        state[idx] = trans.next_state[s, a]
    return steps, reached


def advisor_alone(world: GridWorld, trans: Transitions, q_star: np.ndarray, tau: float,
                  episodes: int = 500, seed: int = 0) -> SkillPoint:
    """Run ``episodes`` advisor-driven episodes at temperature ``tau``."""
    cfg = AdvisorConfig(tau=tau, view='full')
    advisor = SimulatedAdvisor.build(trans, cfg, seed, q_star=q_star)
    steps, reached = advisor_episodes(advisor, trans, episodes)
    costs = np.where(reached, steps, trans.max_steps)
    optimal = reached & (steps == world.optimal_length)
    return SkillPoint(tau=float(tau), episodes=episodes, mean_steps=float(costs.mean()),
                      pct_optimal=100.0 * float(optimal.mean()),
                      pct_reached=100.0 * float(reached.mean()))


def advisor_skill(world: str | GridWorld = 'I', env: EnvConfig | None = None,
                  taus: Sequence[float] = DEFAULT_TAUS, episodes: int = 500, seed: int = 0,
                  gamma: float | None = None) -> list[SkillPoint]:
    """Fig. 1's data: the advisor alone at each tau, on ``world`` under ``env``'s rules."""
    grid = load_world(world) if isinstance(world, str) else world
    env = env or EnvConfig()
    trans = grid.compile(env)
    q_star = optimal_q(trans, AdvisorConfig.gamma if gamma is None else gamma)
    return [advisor_alone(grid, trans, q_star, tau, episodes, seed) for tau in taus]
