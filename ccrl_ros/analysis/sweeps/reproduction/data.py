"""The sweep directories the report reads, the lookups its sections share, and the run's rules.

Only reads results (``ccrl sweep`` and ``ccrl_ros.studies.reproduction`` write them).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ccrl_ros import yaml_input
from ccrl_ros.analysis.sweeps import measures
from ccrl_ros.errors import CcrlError
from ccrl_ros.paper import EPISODES
from ccrl_ros.resources import config_path

EXTRAS_DIR = 'extras'
EXTRA_NAMES = ('world_II', 'convergence_off', 'mislead_all')
"""The extra sweeps the report reads from DIR/extras/NAME (how each is derived from the main
sweep, and run: :data:`ccrl_ros.studies.reproduction.EXTRAS`)."""


def _nearest(values: Sequence[float], target: float) -> float:
    return min(values, key=lambda v: (abs(v - target), v))


def _read_json(path: str) -> dict:
    if not os.path.exists(path):
        return {}
    with open(path, encoding='utf-8') as fh:
        return json.load(fh)


@dataclass
class SweepData:
    """One sweep directory, analysed under both SP definitions."""

    path: str
    """The directory as given to :func:`load_sweep_data` (normalised, not made absolute)."""
    info: dict
    final: measures.Analysis
    """SP = last episode optimal (the default)."""
    greedy: measures.Analysis
    """SP = final greedy path optimal."""
    combos: pd.DataFrame
    """final.combos with sp_final, sp_greedy, se_final, se_greedy (standard errors over the
    replications), converged and rejected (% of sessions), rejected_episode (mean first
    episode with advice refused, over the sessions that refused it), converged_episode (the
    same for the convergence rule) and greedy_lost (% of sessions whose final greedy policy
    does not reach the goal), final_only / greedy_only (% of sessions that succeed under one
    SP definition only)."""


def _se(analysis: measures.Analysis) -> pd.Series:
    reps = analysis.replications.groupby('combo')['sp']
    return (reps.std(ddof=1) / np.sqrt(reps.size())).fillna(0.0)


def load_sweep_data(path: str, w1: float = 0.5) -> SweepData:
    """Read and analyse one sweep directory (see :class:`SweepData`)."""
    cols = measures.read_columns() + ('sp_final', 'sp_greedy', 'rejected_at',
                                      'converged_at', 'greedy_length')
    df = measures.load_sessions(path, cols)
    final = measures.analyse(df.assign(sp=df['sp_final']), w1)
    greedy = measures.analyse(df.assign(sp=df['sp_greedy']), w1)
    ids = measures._combo_ids(df)
    flags = df.assign(combo=ids, converged=(df['converged_at'] > 0) * 100.0,
                      rejected=(df['rejected_at'] > 0) * 100.0,
                      rejected_episode=df['rejected_at'].where(df['rejected_at'] > 0),
                      converged_episode=df['converged_at'].where(df['converged_at'] > 0),
                      greedy_lost=(df['greedy_length'] < 0) * 100.0,
                      final_only=(df['sp_final'] & ~df['sp_greedy']) * 100.0,
                      greedy_only=(df['sp_greedy'] & ~df['sp_final']) * 100.0)
    extra = flags.groupby('combo')[['converged', 'rejected', 'rejected_episode',
                                    'converged_episode', 'greedy_lost', 'final_only',
                                    'greedy_only']].mean()
    combos = final.combos.copy()
    combos['sp_final'] = combos['sp']
    combos['sp_greedy'] = greedy.combos['sp']
    combos['se_final'] = _se(final)
    combos['se_greedy'] = _se(greedy)
    combos = combos.join(extra)
    # The path as given (relative stays relative), so that a report written from the
    # repository with `out/...` names no directory of the machine it ran on.
    return SweepData(path=os.path.normpath(path),
                     info=_read_json(os.path.join(path, 'run.json')),
                     final=final, greedy=greedy, combos=combos)


def select(frame: pd.DataFrame, **values: Any) -> pd.DataFrame:
    """Rows of ``frame`` whose columns equal the given values (None: the column is empty)."""
    mask = np.ones(len(frame), dtype=bool)
    for col, value in values.items():
        series = frame[col]
        if value is None:
            mask &= series.isna().to_numpy()
        else:
            mask &= (series == value).to_numpy()
    return frame[mask]


def one(frame: pd.DataFrame, **values: Any) -> pd.Series | None:
    """The single row of ``frame`` matching ``values``, or None."""
    rows = select(frame, **values)
    return rows.iloc[0] if len(rows) else None


def get(row: pd.Series | None, col: str) -> float | None:
    """``row[col]`` as a float, None without a row."""
    return None if row is None else float(row[col])


def beta_of(data: SweepData, world: str) -> float | None:
    betas = select(data.combos, world=world)['beta']
    return float(betas.iloc[0]) if len(betas) else None


@dataclass
class Context:
    """Everything the sections read."""

    main: SweepData
    extras: dict[str, SweepData]
    missing: list[str]
    alpha: float
    fig_dir: str | None
    doc_dir: str
    command: str
    figures: list[str]
    blocks: dict
    """Our Tables I/II blocks, see :func:`.tables_section.our_blocks`."""

    @property
    def sweep(self) -> dict:
        """The main sweep's resolved sweep file (run.json 'sweep')."""
        return self.main.info.get('sweep', {})

    def rules(self, kind: Any, key: str) -> Any:
        """The main sweep's ``key`` section (env, learner, advisor, method) as ``kind``, the
        config dataclass: its defaults where the sweep sets nothing."""
        return kind.from_mapping(self.sweep.get(key) or {}, 'run.json', f'{key}.')

    @property
    def episodes(self) -> int:
        """Episodes per session of the main sweep (the paper's without a run.json)."""
        return int(self.sweep.get('episodes', EPISODES))

    def all_data(self) -> list[SweepData]:
        return [self.main] + list(self.extras.values())


def calibration(world: str) -> dict[str, Any]:
    """The calibration record of a packaged world file (target and measured SP, sessions,
    tolerance; docs/choices.md, "The layouts"); {} for a world without one."""
    try:
        data = yaml_input.read_yaml_mapping(config_path('worlds', f'world_{world}.yaml'),
                                            'world')
    except CcrlError:
        return {}
    record = data.get('calibration')
    return record if isinstance(record, dict) else {}


def auto_row(ctx: Context, world: str) -> pd.Series | None:
    """The autonomous combination of ``world`` at its sweep's beta (main sweep first)."""
    for data in ctx.all_data():
        row = one(data.combos, method='autonomous', world=world, beta=beta_of(data, world))
        if row is not None:
            return row
    return None


def expert_rows(ctx: Context, world: str, view: str = 'full') -> pd.DataFrame | None:
    """CCRL with the sweep's best advisor (lowest tau) in ``world`` and ``view``."""
    for data in ctx.all_data():
        c = data.combos
        rows = c[(c['method'] == 'ccrl') & (c['world'] == world) & (c['view'] == view)]
        if len(rows):
            return rows[rows['tau'] == rows['tau'].min()]
    return None


def expert_best(ctx: Context, world: str, view: str = 'full', by: str = 'sp_final'
                ) -> pd.Series | None:
    """The expert CCRL combination with the highest SP ``by`` (then the other SP, then the
    lowest HS)."""
    rows = expert_rows(ctx, world, view)
    if rows is None or rows.empty:
        return None
    other = 'sp_greedy' if by == 'sp_final' else 'sp_final'
    return rows.sort_values([by, other, 'hs'], ascending=[False, False, True],
                            kind='mergesort').iloc[0]


def span(values: pd.Series) -> str:
    """'lo-hi' of ``values`` in whole numbers ('lo' when they round alike)."""
    lo, hi = f'{values.min():.0f}', f'{values.max():.0f}'
    return lo if lo == hi else f'{lo}-{hi}'


def trend(values: Sequence[float]) -> str:
    """'rising', 'falling' (each step, ties allowed) or 'not monotone'."""
    diffs = np.diff(np.asarray(values, dtype=np.float64))
    return ('rising' if np.all(diffs >= 0) else 'falling' if np.all(diffs <= 0)
            else 'not monotone')


WORDS = ('zero', 'one', 'two', 'three', 'four', 'five', 'six', 'seven', 'eight', 'nine', 'ten')


def in_words(n: int) -> str:
    """A small count in words ('five'), larger ones in digits."""
    return WORDS[n] if 0 <= n < len(WORDS) else str(n)
