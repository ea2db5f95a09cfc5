"""Measure a rule set: run the claims' cells with the engine and reduce them to statistics.

Every cell of every rule set runs the same session seeds, ``rng.session_seed(seed, r, i)`` for
replication r and session i (common random numbers), so two rule sets differ only by their
rules, and a small size is a prefix of a larger one. Sessions run through
:func:`ccrl_ros.engine.batch.run_batch` (numba) in batches of at most ``BATCH`` sessions, and
are measured by :func:`ccrl_ros.engine.sweep.batch_measures`, the sweeps' own measures. The
advisor alone (Fig. 1) is :func:`ccrl_ros.engine.advisor_skill.advisor_skill` on the rule
set's world rules and advisor discount.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ccrl_ros import paper
from ccrl_ros.config import AdvisorConfig, EnvConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.fit.claims import Cell, CellStats
from ccrl_ros.fit.space import RuleSet, merge

BATCH = 20000
"""Sessions per run_batch call (bounds the per-episode arrays to a few hundred MB)."""
FIG1_EPISODES = 500
"""Advisor-alone episodes per tau (as the reproduction report's Fig. 1)."""


@dataclass(frozen=True)
class Size:
    """How many sessions a cell gets: replications x sessions, from a base seed."""

    replications: int
    sessions: int
    seed: int = 2012
    episodes: int = paper.EPISODES

    @property
    def per_cell(self) -> int:
        return self.replications * self.sessions

    @property
    def key(self) -> str:
        return f'{self.replications}x{self.sessions}x{self.episodes}@{self.seed}'


PAPER_SIZE = Size(paper.REPLICATIONS, paper.SESSIONS)
"""The paper's size: 5 replications of 100 sessions of 200 episodes (III.E)."""


def cell_config(cell: Cell, rules: RuleSet, episodes: int) -> SessionConfig:
    """The session config of a cell under a rule set (seed 0; set per session)."""
    data = merge(cell.mapping(), rules.session_overrides())
    data['episodes'] = episodes
    data['sp_definition'] = rules.sp_definition
    return SessionConfig.from_mapping(data, source='fit')


def measure_cells(cells: Sequence[Cell], rules: RuleSet, size: Size, engine: str = 'numba',
                  cache=None) -> tuple[dict[str, CellStats], int]:
    """Statistics of every cell under ``rules`` at ``size``, and the agent steps it took."""
    from ccrl_ros.engine.batch import run_batch
    from ccrl_ros.engine.sweep import batch_measures
    seeds = [rng.session_seed(size.seed, r, i) for r in range(size.replications)
             for i in range(size.sessions)]
    bases = [cell_config(c, rules, size.episodes) for c in cells]
    # One config object per cell, the seed replaced per session (every other field is the
    # cell's, already validated).
    tasks = [(ci, k) for ci in range(len(cells)) for k in range(len(seeds))]
    per_cell = {name: np.zeros((len(cells), len(seeds))) for name in
                ('sp_final', 'sp_greedy', 'hs', 'ar')}
    steps = 0
    for lo in range(0, len(tasks), BATCH):
        chunk = tasks[lo:lo + BATCH]
        configs = [_with_seed(bases[ci], seeds[k]) for ci, k in chunk]
        res = run_batch(configs, engine=engine, cache=cache)
        m = batch_measures(res)
        steps += int(res.steps.sum())
        rows = np.array([ci for ci, _ in chunk])
        cols = np.array([k for _, k in chunk])
        for name in per_cell:
            per_cell[name][rows, cols] = m[name]
    out = {}
    for ci, cell in enumerate(cells):
        def reps(name: str, pct: bool = False) -> tuple[float, ...]:
            values = per_cell[name][ci].reshape(size.replications, size.sessions).mean(axis=1)
            return tuple(float(v) * (100.0 if pct else 1.0) for v in values)
        out[cell.key] = CellStats(sp_final=reps('sp_final', True),
                                  sp_greedy=reps('sp_greedy', True), hs=reps('hs'),
                                  ar=reps('ar'))
    return out, steps


def _with_seed(cfg: SessionConfig, seed: int) -> SessionConfig:
    new = object.__new__(SessionConfig)
    for f in dataclasses.fields(SessionConfig):
        object.__setattr__(new, f.name, getattr(cfg, f.name))
    object.__setattr__(new, 'seed', seed)
    return new


def measure_fig1(rules: RuleSet, taus: Sequence[float], world: str = 'I', seed: int = 0
                 ) -> dict[float, tuple[float, float]]:
    """tau -> (mean steps, % optimal) of the advisor alone under the rule set's world rules
    and advisor discount (Fig. 1)."""
    from ccrl_ros.engine.advisor_skill import advisor_skill
    over = rules.session_overrides()
    env = EnvConfig.from_mapping(over.get('env', {}))
    gamma = AdvisorConfig.from_mapping(over.get('advisor', {})).gamma
    points = advisor_skill(world, env, taus=list(taus), episodes=FIG1_EPISODES, seed=seed,
                           gamma=gamma)
    return {p.tau: (p.mean_steps, p.pct_optimal) for p in points}


class Timer:
    """Wall time of a block, for the run log."""

    def __enter__(self) -> 'Timer':
        self.start = time.perf_counter()
        self.seconds = 0.0
        return self

    def __exit__(self, *exc: object) -> None:
        self.seconds = time.perf_counter() - self.start
