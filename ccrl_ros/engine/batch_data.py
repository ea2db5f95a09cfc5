"""What a batch of sessions reads and fills: the world cache and the result arrays.

Below every engine: :mod:`ccrl_ros.engine.batch` (``run_batch``), the kernels' packing
(:mod:`ccrl_ros.engine.packing`) and the fast engine (:mod:`ccrl_ros.engine.fast`) all import
these types from here, so that no engine imports ``batch`` back. ``batch`` re-exports them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.world import GridWorld, Transitions, load_world, optimal_q


@dataclass
class BatchResult:
    """Per-session, per-episode arrays of a batch of sessions (B sessions, E episodes)."""

    configs: list[SessionConfig]
    steps: np.ndarray
    """int32 [B, E]: steps of each episode."""
    reached: np.ndarray
    """bool [B, E]: the episode reached the goal."""
    mode: np.ndarray
    """int8 [B, E]: the supervisor's mode (ccrl_ros.core.selftests.MODE_*)."""
    helped: np.ndarray
    """int32 [B, E]: steps executed on advice."""
    requests: np.ndarray
    """int32 [B, E]: steps on which the learner asked."""
    unavailable: np.ndarray
    """int32 [B, E]: requests the advisor could not answer."""
    ml: np.ndarray
    """int32 [B, E]: ML after each episode."""
    rejected_at: np.ndarray
    """int32 [B]: first episode with advice refused (0: never)."""
    converged_at: np.ndarray
    """int32 [B]: first episode after the convergence rule fired (0: never)."""
    greedy_length: np.ndarray
    """int32 [B]: final greedy path length (-1: does not reach the goal)."""
    optimal_length: np.ndarray
    """int32 [B]: the world's shortest path."""
    q: np.ndarray | None = None
    """float64 [B, S, 6]: final Q tables, when asked for."""
    helped_by: np.ndarray | None = None
    """int32 [B, E, A]: steps executed on each advisor's answer (A: the batch's most
    advisors; one advisor: ``helped[:, :, None]``)."""
    advisor_ml: np.ndarray | None = None
    """int32 [B, A]: each advisor's final ML_i (0 beyond a session's own advisors)."""

    def __len__(self) -> int:
        return len(self.configs)


def empty_result(configs: Sequence[SessionConfig], n_episodes: int, n_states: int,
                 keep_q: bool) -> BatchResult:
    b = len(configs)
    width = max((len(c.advisor_list) for c in configs), default=1)
    return BatchResult(
        configs=list(configs),
        steps=np.zeros((b, n_episodes), dtype=np.int32),
        reached=np.zeros((b, n_episodes), dtype=bool),
        mode=np.zeros((b, n_episodes), dtype=np.int8),
        helped=np.zeros((b, n_episodes), dtype=np.int32),
        requests=np.zeros((b, n_episodes), dtype=np.int32),
        unavailable=np.zeros((b, n_episodes), dtype=np.int32),
        ml=np.zeros((b, n_episodes), dtype=np.int32),
        rejected_at=np.zeros(b, dtype=np.int32),
        converged_at=np.zeros(b, dtype=np.int32),
        greedy_length=np.zeros(b, dtype=np.int32),
        optimal_length=np.zeros(b, dtype=np.int32),
        q=np.zeros((b, n_states, 6), dtype=np.float64) if keep_q else None,
        helped_by=np.zeros((b, n_episodes, width), dtype=np.int32),
        advisor_ml=np.zeros((b, width), dtype=np.int32),
    )


class WorldCache:
    """Loaded worlds, compiled transitions and Q* tables, computed once per key."""

    def __init__(self) -> None:
        self._worlds: dict[str, GridWorld] = {}
        self._trans: dict[tuple, Transitions] = {}
        self._qstar: dict[tuple, np.ndarray] = {}

    def world(self, name: str) -> GridWorld:
        if name not in self._worlds:
            self._worlds[name] = load_world(name)
        return self._worlds[name]

    def transitions(self, cfg: SessionConfig) -> Transitions:
        key = (cfg.world, cfg.env)
        if key not in self._trans:
            self._trans[key] = self.world(cfg.world).compile(cfg.env)
        return self._trans[key]

    def q_star(self, cfg: SessionConfig) -> np.ndarray:
        key = (cfg.world, cfg.env, cfg.advisor.gamma)
        if key not in self._qstar:
            self._qstar[key] = optimal_q(self.transitions(cfg), cfg.advisor.gamma)
        return self._qstar[key]
