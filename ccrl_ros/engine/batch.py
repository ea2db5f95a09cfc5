"""Run many sessions at once and collect their results as arrays.

``run_batch(configs, engine=...)`` is the one entry point the sweeps, the benchmarks and the
tests use. ``engine='reference'`` runs the readable core loop (:mod:`ccrl_ros.core.session`)
session by session; ``engine='numba'`` runs the compiled kernels of
:mod:`ccrl_ros.engine.kernels`, which are tested to give identical sessions;
``engine='fast'`` runs :mod:`ccrl_ros.engine.fast`, the same algorithm computed in another
order, tested to agree in distribution with the kernels (``docs/performance.md``).
"""
from __future__ import annotations

from typing import Sequence

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.session import run_session
# The batch's types live below the engines (batch_data), and are re-exported here, their
# importers' one address.
from ccrl_ros.engine.batch_data import BatchResult, WorldCache, empty_result

__all__ = ['ENGINES', 'EXACT_ENGINES', 'BatchResult', 'WorldCache', 'empty_result',
           'run_batch']

ENGINES = ('numba', 'fast', 'reference')
"""The engines: the exact kernels, the fast kernel, the reference loop."""
EXACT_ENGINES = ('numba', 'reference')
"""The engines that give the reference's sessions bit for bit."""


_CACHE = WorldCache()


def run_batch(configs: Sequence[SessionConfig], engine: str = 'numba', keep_q: bool = False,
              cache: WorldCache | None = None) -> BatchResult:
    """Run every session in ``configs`` (all with the same number of episodes)."""
    if engine not in ENGINES:
        raise ValueError(f'engine: got {engine!r}, allowed one of {", ".join(ENGINES)}')
    configs = list(configs)
    if not configs:
        raise ValueError('run_batch: no sessions')
    n_episodes = configs[0].episodes
    if any(c.episodes != n_episodes for c in configs):
        raise ValueError('run_batch: all sessions of a batch need the same episodes')
    cache = cache or _CACHE
    n_states = cache.world(configs[0].world).n_states
    out = empty_result(configs, n_episodes, n_states, keep_q)
    if engine == 'numba':
        from ccrl_ros.engine.packing import run_into
        run_into(out, cache)
        return out
    if engine == 'fast':
        from ccrl_ros.engine.fast import run_into as run_fast
        run_fast(out, cache)
        return out
    assert out.helped_by is not None and out.advisor_ml is not None  # empty_result's
    for i, cfg in enumerate(configs):
        res = run_session(cfg, cache.world(cfg.world), cache.transitions(cfg),
                          cache.q_star(cfg))
        for j, e in enumerate(res.episodes):
            out.steps[i, j] = e.steps
            out.reached[i, j] = e.reached
            out.mode[i, j] = e.mode
            out.helped[i, j] = e.helped
            out.requests[i, j] = e.requests
            out.unavailable[i, j] = e.unavailable
            out.ml[i, j] = e.ml
            out.helped_by[i, j, :len(e.helped_by)] = e.helped_by
        out.advisor_ml[i, :len(res.advisor_ml)] = res.advisor_ml
        out.rejected_at[i] = res.rejected_at
        out.converged_at[i] = res.converged_at
        out.greedy_length[i] = res.greedy_length
        out.optimal_length[i] = res.optimal_length
        if out.q is not None:
            out.q[i] = res.q
    return out
