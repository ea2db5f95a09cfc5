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

    The step limit is a truncation, not a terminal: a timed-out move still bootstraps.
    """
    target = r if terminal else r + gamma * row_max(q[s2])
    q[s, a] = q[s, a] + alpha * (target - q[s, a])
