"""Q-learning with Boltzmann (softmax) action selection: paper eqs. (6) and (7).

These scalar functions are the reference: the numba kernels repeat exactly the same floating-
point operations in the same order, so sessions agree bit for bit. Keep them plain loops.

Softmax sampling with one uniform draw ``u`` in [0, 1):

    w_a = exp((Q[a] - max Q) * inv_temp)          for a = 0..5, summed in order
    pick the first a with u * sum(w) < w_0 + ... + w_a

where ``inv_temp`` is 1/T. For the learner T = 1/n^beta (eq. 7), so ``inv_temp = n ** beta``
exactly, with n the number of the current episode (1 for the first: the paper's "episodes
already performed" would make T infinite at the start). For the advisor ``inv_temp = 1/tau``.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

N_ACTIONS = 6


def inverse_temperature(episode: int, beta: float) -> float:
    """1/T for episode ``episode`` (from 1): n ** beta."""
    return float(episode) ** beta


def softmax_choice(q_row: Sequence[float], inv_temp: float, u: float) -> int:
    """Sample an action from the Boltzmann distribution over ``q_row`` with draw ``u``."""
    m = q_row[0]
    for a in range(1, N_ACTIONS):
        if q_row[a] > m:
            m = q_row[a]
    w = [0.0] * N_ACTIONS
    total = 0.0
    for a in range(N_ACTIONS):
        w[a] = math.exp((q_row[a] - m) * inv_temp)
        total += w[a]
    x = u * total
    acc = 0.0
    last = 0
    for a in range(N_ACTIONS):
        if w[a] > 0.0:
            last = a
        acc += w[a]
        if x < acc:
            return a
    return last


def row_max(q_row: Sequence[float]) -> float:
    m = q_row[0]
    for a in range(1, N_ACTIONS):
        if q_row[a] > m:
            m = q_row[a]
    return m


def row_width(q_row: Sequence[float]) -> float:
    """max Q - min Q of a state, the IA uncertainty measure (eq. 5)."""
    lo = q_row[0]
    hi = q_row[0]
    for a in range(1, N_ACTIONS):
        if q_row[a] > hi:
            hi = q_row[a]
        if q_row[a] < lo:
            lo = q_row[a]
    return hi - lo


def tried_width(q_row: Sequence[float], tried: int) -> float:
    """max Q - min Q over the actions whose bit is set in ``tried`` (``ia_width: tried``); 0.0
    while fewer than two are set."""
    lo = hi = 0.0
    first = True
    for a in range(N_ACTIONS):
        if (tried >> a) & 1:
            v = q_row[a]
            if first:
                lo = hi = v
                first = False
            else:
                if v > hi:
                    hi = v
                if v < lo:
                    lo = v
    return hi - lo


def initial_q(kind: str, scale: float, n_states: int, key: int) -> np.ndarray:
    """The initial Q table of ``LearnerConfig.q_init``: zero, +scale (optimistic), -scale
    (pessimistic) or ``scale * (2u - 1)`` with u = rng.uniform(key, state, action) (noise;
    ``key`` is the session's STREAM_Q_INIT key)."""
    if kind == 'zero':
        return np.zeros((n_states, N_ACTIONS), dtype=np.float64)
    if kind == 'optimistic':
        return np.full((n_states, N_ACTIONS), scale, dtype=np.float64)
    if kind == 'pessimistic':
        return np.full((n_states, N_ACTIONS), -scale, dtype=np.float64)
    if kind != 'noise':
        raise ValueError(f'q_init: got {kind!r}, allowed zero, optimistic, pessimistic, noise')
    from ccrl_ros.core import rng
    q = np.empty((n_states, N_ACTIONS), dtype=np.float64)
    for s in range(n_states):
        for a in range(N_ACTIONS):
            q[s, a] = scale * (2.0 * rng.uniform(key, s, a) - 1.0)
    return q


def greedy_action(q_row: Sequence[float]) -> int:
    """argmax with ties to the lowest action index."""
    best = 0
    for a in range(1, N_ACTIONS):
        if q_row[a] > q_row[best]:
            best = a
    return best


def q_update(q: np.ndarray, s: int, a: int, r: float, s2: int, terminal: bool,
             alpha: float, gamma: float) -> None:
    """One Q-learning backup, Q[s,a] += alpha * (r + gamma * max Q[s'] - Q[s,a]).

    ``terminal``: no bootstrap (a terminal move, or a collision with ``collision_update:
    terminal``). The step limit is a truncation, not a terminal: a timed-out move still
    bootstraps.
    """
    target = r if terminal else r + gamma * row_max(q[s2])
    q[s, a] = q[s, a] + alpha * (target - q[s, a])


def sarsa_update(q: np.ndarray, s: int, a: int, r: float, s2: int, a2: int, alpha: float,
                 gamma: float) -> None:
    """One SARSA backup, Q[s,a] += alpha * (r + gamma * Q[s',a'] - Q[s,a]), with a' the move
    taken next in s' (``LearnerConfig.update: sarsa``)."""
    target = r + gamma * q[s2, a2]
    q[s, a] = q[s, a] + alpha * (target - q[s, a])
