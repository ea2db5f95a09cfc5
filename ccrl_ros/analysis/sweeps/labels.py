"""The names the tables, plots and reports give: the paper's advisor levels and a combination's
parameters. Below :mod:`.tables` and :mod:`.plots`, which both use them."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping

if TYPE_CHECKING:
    import pandas as pd

SKILL_LABELS = {0.01: 'Expert', 0.1: 'Moderately expert', 0.3: 'Limited skills',
                0.9: 'Novice', 1.0: 'Random'}
"""The paper's names for its advisor temperatures (III.B, Tables I-II)."""


def skill_label(tau: float | None) -> str:
    if tau is None:
        return 'All levels (average)'
    name = SKILL_LABELS.get(round(tau, 6))
    return f'{name} ({tau:g})' if name else f'τ = {tau:g}'


def _fmt_param(symbol: str, value: float) -> str:
    return f'{symbol}=∞' if math.isinf(value) else f'{symbol}={value:g}'


def params_text(row: 'Mapping[str, Any] | pd.Series', show_beta: bool) -> str:
    """'Λ=0.05, Ω=1' (CCRL), 'Ψ=0.7' (IA), 'Λ=0.3, Ω=1, Ψ=1' (Combined)."""
    parts = []
    for col, symbol in (('lam', 'Λ'), ('omega', 'Ω'), ('psi', 'Ψ')):
        value = row[col]
        if value is not None and not (isinstance(value, float) and math.isnan(value)):
            parts.append(_fmt_param(symbol, float(value)))
    if show_beta:
        parts.append(_fmt_param('β', float(row['beta'])))
    return ', '.join(parts) or '—'
