"""Figs. 3 and 4 as data: CCRL at the figures' Lambda, per Omega and tau (paper III.F)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ccrl_ros.analysis.sweeps.reproduction.data import SweepData, _nearest, beta_of, one, select
from ccrl_ros.paper import FIG4_OMEGA, FIG_LAMBDA


@dataclass
class FigData:
    """CCRL at Lambda ~ 0.05 on world I (or the first world), one view, per Omega and tau."""

    rows: pd.DataFrame
    lam: float
    omega: float
    """The finite Omega of Fig. 4."""
    taus: list[float]
    auto: pd.Series | None

    def value(self, omega: float, tau: float, col: str) -> float | None:
        row = one(self.rows, omega=omega, tau=tau)
        return None if row is None else float(row[col])

    def worst(self, omega: float, col: str) -> float:
        sub = select(self.rows, omega=omega).sort_values([col, 'tau'])
        return float(sub['tau'].iloc[0]) if len(sub) else math.nan


def fig_rows(data: SweepData | None, view: str, world: str = 'I', lam: float | None = None
             ) -> FigData | None:
    """CCRL of ``data`` at Lambda ``lam`` (default: nearest the figures'), Omega inf and the
    finite Omega nearest Fig. 4's (its own if swept, else the smallest)."""
    if data is None:
        return None
    c = data.combos
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == world) & (c['view'] == view)]
    if ccrl.empty:
        return None
    lam = _nearest(sorted(ccrl['lam'].unique()), FIG_LAMBDA if lam is None else lam)
    beta = beta_of(data, world)
    rows = select(ccrl, lam=lam, beta=beta)
    finite = sorted(o for o in rows['omega'].unique() if not math.isinf(o))
    omega = FIG4_OMEGA if FIG4_OMEGA in finite else (finite[0] if finite else math.inf)
    rows = rows[rows['omega'].isin([math.inf, omega])]
    auto = one(c, method='autonomous', world=world, beta=beta)
    return FigData(rows=rows, lam=lam, omega=omega, taus=sorted(rows['tau'].unique()),
                   auto=auto)


def shape(fig: FigData, omega: float, col: str) -> str:
    """How SP ``col`` runs over tau at ``omega``, as words."""
    values = [v for v in (fig.value(omega, t, col) for t in fig.taus) if v is not None]
    if len(values) < 3:
        return 'has too few advisor levels for a shape'
    diffs = np.diff(values)
    worst = fig.worst(omega, col)
    if np.all(diffs <= 0):
        return 'falls monotonically with τ'
    if np.all(diffs <= 0.5):
        return 'falls with τ (never rising by more than half a point)'
    if worst not in (fig.taus[0], fig.taus[-1]):
        return f'is lowest at τ = {worst:g} and rises again towards τ = {fig.taus[-1]:g}'
    return f'is lowest at τ = {worst:g}, not monotone'


def above(a: float | None, b: float | None, word_above: str = 'above',
          word_below: str = 'below', word_equal: str = 'level with') -> str:
    """``word_above`` if a > b, ``word_below`` if a < b, ``word_equal`` if they are equal
    ('?' when either is missing)."""
    if a is None or b is None:
        return '?'
    return word_above if a > b else word_below if a < b else word_equal
