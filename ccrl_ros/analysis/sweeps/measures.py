"""The paper's performance measures (III.E) and the weighted normalised Score (eq. 8).

Per session the sweep records ``sp`` (the session reached the optimum), ``hs`` (steps executed
on advice) and ``ar`` (advice requests: guided episodes; for IA, episodes with a request).
From those, per combination of parameters:

    SP  = percentage of sessions with sp, HS = mean hs, AR = mean ar

computed as the mean over replications of the per-replication values (the paper reports
averages over its 5 replications of 100 sessions; with equal replications this is the plain
mean over sessions).

Score (eq. 8), for combination i of a group G:

    Score_i = W1 (SP_i - min_G SP) / (max_G SP - min_G SP)
            + W2 (max_G HS - HS_i) / (max_G HS - min_G HS),        W1 + W2 = 1

Choices (collected into docs/choices.md):

* The group G is one (world, view, tau): all parameter combinations of all three collaborative
  methods (ccrl, ia, combined) at that advisor skill. The methods are normalised together, as
  the paper's tables compare them on one scale (Table I: the combined method's 100 % SP at the
  lowest HS scores 1.00). The autonomous baseline is not in G: it has no tau and HS = 0 would
  pin the HS scale to a method that never asks.
* max == min: every combination of G has the same value of that measure, so it ranks none
  above another; its normalised term is 1 for all (each attains the best value), which keeps
  a lone combination's Score at 1 = "best of its group" and changes no ranking.
* 'All levels' (the paper's robustness row): the Score of a combination (method and its
  parameters except tau) is the mean of its Scores over the tau levels of its (world, view);
  SP, HS and AR in that row are the means over tau too. A combination that lacks some tau level
  of the group is left out of 'all levels', since its mean would cover other advisors.
* Replication scores (the samples of the ANOVA/Tukey tests, ``.stats``): each replication's
  SP% and HS are scored with the *same* group min/max as the combination means (normalising
  per replication would rescale every replication to [0, 1] and hide the differences the test
  is about). Eq. 8 is affine in SP and HS, so the mean of a combination's replication scores
  equals its Score exactly; single replications may fall outside [0, 1]. The all-levels sample
  of replication r is the mean over tau of replication r's scores (replication r uses the same
  seeds at every tau: common random numbers).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from ccrl_ros.core import measures as core_measures
from ccrl_ros.records import methods
from ccrl_ros.errors import ConfigError

COMBO_COLUMNS = ('method', 'world', 'view', 'tau', 'lam', 'omega', 'psi', 'beta')
"""The columns that identify a combination of parameters (NaN/None where unused)."""
GROUP_COLUMNS = ('world', 'view', 'tau')
"""A Score normalisation group: one world, view and advisor skill."""
LEVEL_COLUMNS = ('world', 'view', 'method', 'lam', 'omega', 'psi', 'beta')
"""A combination across advisor skills (the 'all levels' row)."""
COLLABORATIVE = methods.COLLABORATIVE
"""The methods that take advice and are scored against each other (the paper's three, then
the budgeted action-advising baselines; a sweep without the baselines scores as before)."""


def read_columns() -> tuple[str, ...]:
    """The columns the analysis reads: the combination, the replication and the measures
    the table summarises (``core.measures.summarised``)."""
    return COMBO_COLUMNS + ('replication',) + tuple(m.name for m in core_measures.summarised())


def sessions_path(path: str) -> str:
    """``path`` itself, or ``path/sessions.parquet`` for a sweep directory."""
    return os.path.join(path, 'sessions.parquet') if os.path.isdir(path) else path


def load_sessions(path: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Read the sessions table: ``columns`` (default :func:`read_columns`; only what the
    analysis needs, fast at millions). A measure of the table that the file lacks (a sweep
    run before the measure was added) reads as NaN in every row."""
    import pyarrow.parquet as pq
    file = sessions_path(path)
    if not os.path.exists(file):
        raise ConfigError('results', f'no sessions.parquet at {file}; run `ccrl sweep` first')
    wanted = list(dict.fromkeys(read_columns() if columns is None else columns))
    present = set(pq.read_schema(file).names)
    known = set(core_measures.names())
    for name in wanted:
        if name not in present and name not in known:
            raise ConfigError('results', f'{file} has no column {name!r}: not the sessions '
                              'file of a ccrl sweep')
    frame = pq.read_table(file, columns=[c for c in wanted if c in present]).to_pandas()
    for name in wanted:
        if name not in present:
            frame[name] = np.nan
    return frame[wanted]


def check_weight(w1: float) -> float:
    """W1 must lie in [0, 1] (W2 = 1 - W1)."""
    if isinstance(w1, bool) or not isinstance(w1, (int, float)) or not 0.0 <= w1 <= 1.0:
        raise ConfigError('w1', f'got {w1!r}, allowed a number in [0, 1] (W2 = 1 - W1)')
    return float(w1)


def normalised(values: ArrayLike, lo: ArrayLike, hi: ArrayLike,
               higher_is_better: bool) -> np.ndarray:
    """(x - min) / (max - min), or (max - x) / (max - min); 1 where max == min."""
    values, lo, hi = (np.asarray(v, dtype=np.float64) for v in (values, lo, hi))
    span = hi - lo
    gain = values - lo if higher_is_better else hi - values
    with np.errstate(divide='ignore', invalid='ignore'):
        out = gain / span
    return np.where(span == 0, 1.0, out)


def score(sp: ArrayLike, hs: ArrayLike, sp_min: ArrayLike, sp_max: ArrayLike,
          hs_min: ArrayLike, hs_max: ArrayLike, w1: float = 0.5) -> np.ndarray:
    """Eq. 8 with W2 = 1 - W1 (vectorised; see the module docstring for max == min)."""
    w1 = check_weight(w1)
    return (w1 * normalised(sp, sp_min, sp_max, True)
            + (1.0 - w1) * normalised(hs, hs_min, hs_max, False))


@dataclass
class Analysis:
    """Every table the reports need, computed once from the sessions."""

    combos: pd.DataFrame
    """One row per combination (index ``combo``): COMBO_COLUMNS, the summarised measures
    (``core.measures.summarised``: sp in %, hs, ar, requests, final_steps), sessions,
    replications; for collaborative methods also score and the group's sp_min, sp_max,
    hs_min, hs_max."""
    replications: pd.DataFrame
    """One row per (combo, replication): the summarised measures, sessions and
    (collaborative) score."""
    levels: pd.DataFrame
    """One row per 'all levels' combination (index ``level``): LEVEL_COLUMNS, the measures
    shown in the tables (``core.measures.in_tables``) and score (means over tau), n_tau."""
    level_replications: pd.DataFrame
    """One row per (level, replication): the mean over tau of the replication scores."""
    w1: float


def _combo_ids(df: pd.DataFrame) -> pd.Series:
    return df.groupby(list(COMBO_COLUMNS), dropna=False, sort=True).ngroup()


def analyse(sessions: pd.DataFrame, w1: float = 0.5) -> Analysis:
    """Per-combination and per-replication measures and scores (module docstring)."""
    w1 = check_weight(w1)
    df = sessions.copy()
    df['combo'] = _combo_ids(df)
    summarised = core_measures.summarised()
    for m in summarised:
        if m.name not in df:
            df[m.name] = np.nan          # sessions of before the measure was added
        elif m.summary == 'percent':
            df[m.name] = df[m.name].astype(np.float64) * 100.0
    names = [m.name for m in summarised]
    grouped = df.groupby(['combo', 'replication'], sort=True)
    per_rep = grouped[names].mean()
    per_rep['sessions'] = grouped.size()
    per_rep = per_rep.reset_index()
    keys = df.groupby('combo', sort=True)[list(COMBO_COLUMNS)].first()
    by_combo = per_rep.groupby('combo', sort=True)
    means = by_combo[names].mean()
    means['sessions'] = by_combo['sessions'].sum()
    means['replications'] = by_combo.size()
    combos = keys.join(means)

    collab = combos['method'].isin(COLLABORATIVE)
    group = combos[collab].groupby(list(GROUP_COLUMNS), dropna=False)
    for name, col, fn in (('sp_min', 'sp', 'min'), ('sp_max', 'sp', 'max'),
                          ('hs_min', 'hs', 'min'), ('hs_max', 'hs', 'max')):
        combos[name] = np.nan
        combos.loc[collab, name] = group[col].transform(fn)
    combos['score'] = np.nan
    c = combos[collab]
    combos.loc[collab, 'score'] = score(c['sp'], c['hs'], c['sp_min'], c['sp_max'],
                                        c['hs_min'], c['hs_max'], w1)

    bounds = combos.loc[per_rep['combo'], ['sp_min', 'sp_max', 'hs_min', 'hs_max']].to_numpy()
    per_rep['score'] = score(per_rep['sp'], per_rep['hs'], bounds[:, 0], bounds[:, 1],
                             bounds[:, 2], bounds[:, 3], w1)
    per_rep.loc[~per_rep['combo'].map(collab).to_numpy(dtype=bool), 'score'] = np.nan

    levels, level_reps = _all_levels(combos[collab], per_rep)
    return Analysis(combos=combos, replications=per_rep, levels=levels,
                    level_replications=level_reps, w1=w1)


def _all_levels(combos: pd.DataFrame, per_rep: pd.DataFrame
                ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Means over tau of the collaborative combinations present at every tau of their
    (world, view)."""
    cols = list(LEVEL_COLUMNS)
    shown = [m.name for m in core_measures.in_tables()]
    if combos.empty:
        empty = pd.DataFrame(columns=cols + shown + ['score', 'n_tau'])
        return empty, pd.DataFrame(columns=['level', 'replication', 'score'])
    frame = combos.reset_index()
    frame['level'] = frame.groupby(cols, dropna=False, sort=True).ngroup()
    frame['group_tau'] = frame.groupby(['world', 'view'], dropna=False)['tau'].transform(
        'nunique')
    levels = frame.groupby('level', sort=True).agg(
        **{k: (k, 'first') for k in cols}, **{k: (k, 'mean') for k in shown},
        score=('score', 'mean'), n_tau=('tau', 'nunique'),
        group_tau=('group_tau', 'first'))
    levels = levels[levels['n_tau'] == levels['group_tau']].drop(columns='group_tau')
    level_of = frame.set_index('combo')['level']
    reps = per_rep[per_rep['combo'].isin(level_of.index)].copy()
    reps['level'] = level_of.loc[reps['combo']].to_numpy()
    reps = reps[reps['level'].isin(levels.index)]
    level_reps = reps.groupby(['level', 'replication'], sort=True)['score'].mean().reset_index()
    return levels, level_reps


def best_rows(frame: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """The best-scoring row per ``by`` group: highest Score, then SP, then lowest HS; a
    remaining tie goes to the first combination in sweep order (sorted parameters)."""
    ranked = frame.assign(_neg_score=-frame['score'], _neg_sp=-frame['sp'])
    ranked = ranked.sort_values(['_neg_score', '_neg_sp', 'hs'], kind='mergesort')
    return ranked.groupby(list(by), dropna=False, sort=False).head(1).drop(
        columns=['_neg_score', '_neg_sp'])


def replication_samples(analysis: Analysis, combo_ids: Sequence[int]) -> list[np.ndarray]:
    """The replication scores of each combination, in the order given."""
    reps = analysis.replications
    return [reps.loc[reps['combo'] == c, 'score'].to_numpy(dtype=np.float64) for c in combo_ids]


def level_samples(analysis: Analysis, level_ids: Sequence[int]) -> list[np.ndarray]:
    """The all-levels replication scores of each 'all levels' combination."""
    reps = analysis.level_replications
    return [reps.loc[reps['level'] == lv, 'score'].to_numpy(dtype=np.float64)
            for lv in level_ids]
