"""The per-session measures (paper III.E), once, over per-episode arrays (pure numpy).

The reference (:class:`ccrl_ros.core.session.SessionResult`), the sweeps
(:func:`ccrl_ros.engine.sweep.session_measures`) and the bag analysis
(:func:`ccrl_ros.analysis.runs.bag_report.session_measures`) all call
:func:`session_measures`. Arrays are [sessions, episodes] (one session: [episodes]); the
per-combination aggregates (SP %, the Score of eq. 8) are :mod:`ccrl_ros.analysis.sweeps.measures`.
Definitions: ``docs/architecture.md`` ("Measures").
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ccrl_ros.core.selftests import MODE_GUIDED

MEASURES = ('sp', 'sp_final', 'sp_greedy', 'hs', 'ar', 'requests', 'final_steps')
"""The measures :func:`session_measures` returns."""


def session_measures(steps: Any, reached: Any, mode: Any, helped: Any, requests: Any, *,
                     per_step: Any, optimal_length: Any, greedy_length: Any,
                     greedy_sp: Any) -> dict[str, np.ndarray]:
    """The measures of every session: arrays [S] (int64, bool), or 0-d for one session.

    hs = steps executed on advice; ar = episodes in guided mode, or, where ``per_step`` (the
    method asks per step, ``Method.per_step``), episodes with at least one request; requests =
    steps asked on; sp_final = the last episode reached the goal in ``optimal_length`` steps;
    sp_greedy = ``greedy_length`` (the final greedy path) is optimal; sp = sp_greedy where
    ``greedy_sp`` (``sp_definition: greedy``), else sp_final. ``per_step``, ``optimal_length``,
    ``greedy_length`` and ``greedy_sp`` are per session (or one value for all).
    """
    steps, reached, mode, helped, requests = (
        np.asarray(a) for a in (steps, reached, mode, helped, requests))
    sp_final = reached[..., -1] & (steps[..., -1] == optimal_length)
    sp_greedy = np.asarray(greedy_length) == optimal_length
    guided = (mode == MODE_GUIDED).sum(axis=-1)
    asked = (requests > 0).sum(axis=-1)
    return {
        'sp': np.where(greedy_sp, sp_greedy, sp_final),
        'sp_final': sp_final,
        'sp_greedy': sp_greedy,
        'hs': helped.sum(axis=-1, dtype=np.int64),
        'ar': np.where(per_step, asked, guided).astype(np.int64),
        'requests': requests.sum(axis=-1, dtype=np.int64),
        'final_steps': steps[..., -1].astype(np.int64),
    }
