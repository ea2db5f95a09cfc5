"""The paper's other statements (III.F-G), each beside what our sweep says about it; whether
ours agrees is computed (:mod:`ccrl_ros.paper` holds the quotes)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ccrl_ros.analysis.sweeps import tables
from ccrl_ros.analysis.sweeps.reproduction.data import Context, trend
from ccrl_ros.analysis.sweeps.reproduction.tables_sections import block_value
from ccrl_ros.paper import LESSER_SKILLED_TAUS, QUOTES, TABLE_TAUS


def _by_lam(frame: pd.DataFrame) -> tuple[str, str]:
    ar = frame.groupby('lam')['ar'].mean()
    how = trend(ar.to_numpy())
    return ', '.join(f'{lam:g}: {v:.1f}' for lam, v in ar.items()) + f' ({how})', how


def _lambda_statement(ccrl: pd.DataFrame, finite: pd.DataFrame) -> str:
    text = (f'{QUOTES["lambda_ar"].text}. CCRL\'s mean AR (guided episodes; mean over τ and '
            'views) by Λ')
    trends = {}
    if np.isinf(ccrl['omega']).any():
        values, trends['inf'] = _by_lam(ccrl[np.isinf(ccrl['omega'])])
        text += ', without assessment (Ω = ∞): ' + values
    if len(finite):
        values, trends['finite'] = _by_lam(finite)
        text += '; with assessment (Ω finite): ' + values
    text += '.'
    if trends.get('inf') == 'rising':
        text += ' Without assessment ours agrees.'
    elif 'inf' in trends:
        text += f' Without assessment ours does not ({trends["inf"]}).'
    if trends.get('finite') not in (None, 'rising'):
        rej = finite.groupby('lam')['rejected_episode'].mean()
        if rej.iloc[-1] < rej.iloc[0]:
            text += (' With assessment a higher Λ asks more at first, so the Ω + 1 misleads '
                     'that end all advice come sooner (advice refused at episode '
                     f'{rej.iloc[0]:.0f} on average at Λ = {rej.index[0]:g}, at episode '
                     f'{rej.iloc[-1]:.0f} at Λ = {rej.index[-1]:g}) and the session total '
                     'does not rise.')
        else:
            text += (' With assessment the session total does not rise either (advice refused '
                     f'at episode {rej.iloc[0]:.0f} on average at Λ = {rej.index[0]:g}, at '
                     f'episode {rej.iloc[-1]:.0f} at Λ = {rej.index[-1]:g}).')
    return text


def _omega_statement(finite: pd.DataFrame) -> str:
    best = finite.sort_values(['sp', 'omega']).groupby(['view', 'tau']).tail(1)
    parts = [f'{v} τ = {t:g}: Ω = {o:g}' for v, t, o in
             best.sort_values(['view', 'tau'])[['view', 'tau', 'omega']].itertuples(
                 index=False)]
    poor_tau = min(LESSER_SKILLED_TAUS)
    sp_by = finite.groupby(['tau', 'omega'])['sp'].mean().unstack('omega')
    poor = sp_by[sp_by.index >= poor_tau]
    gap = (poor.iloc[:, -1] - poor.iloc[:, 0]).mean() if len(poor) else math.nan
    text = (f'{QUOTES["omega_skill"].text}. The finite Ω with our highest CCRL SP (final, best '
            'Λ): ' + '; '.join(parts) + '. ')
    if gap > 0:
        return text + (f'For τ ≥ {poor_tau:g} the largest finite Ω beats the smallest by '
                       f'{gap:.1f} points of SP on average (mean over Λ and views). In our '
                       'model advice seldom harms what is learned (off-policy Q-learning, Figs. '
                       "3/4), so refusing it only removes information; the paper's trade-off "
                       'needs advice that harms.')
    if gap < 0:
        return text + (f'For τ ≥ {poor_tau:g} the smallest finite Ω beats the largest by '
                       f'{-gap:.1f} points of SP on average (mean over Λ and views), as stated.')
    return text + f'For τ ≥ {poor_tau:g} the finite Ω make no difference on average.'


def _ia_statement(ia: pd.DataFrame) -> str:
    hs = ia.groupby(['view', 'tau'])['hs'].mean().unstack('tau')
    parts = [f'{view}: ' + ', '.join(f'τ = {t:g} {v:.0f}' for t, v in row.items())
             for view, row in hs.iterrows()]
    trends = {trend(row.to_numpy()) for _, row in hs.iterrows()}
    verdict = ('. It asks more with poorer advisors, as stated.' if trends == {'rising'} else
               '. It asks less with poorer advisors, against the statement.'
               if trends == {'falling'} else '. Not monotone in τ.')
    return (f'{QUOTES["ia_uncertain"].text}. Our IA\'s HS (mean over Ψ) by τ: '
            + '; '.join(parts) + verdict)


def _combined_statements(blocks) -> list[str]:
    items = []
    for view in ('full', 'limited'):
        entry = blocks.get(('I', view, None))
        if entry is None:
            continue
        block = entry[0]
        marked = [tables.METHOD_LABELS[r.method] for r in block.rows if r.marked]
        ranked = sorted(block.rows, key=lambda r: -r.score)
        items.append(f'{QUOTES["combined_best"].text} ({view} view, all levels): ours ranks '
                     + ' > '.join(f'{tables.METHOD_LABELS[r.method]} {r.score:.2f}'
                                  for r in ranked)
                     + ('; significantly best: ' + ', '.join(marked) if marked else
                        '; no significant difference') + '.')
    return items


def _ia_vs_ccrl_statement(blocks) -> str | None:
    pairs = []
    for view in ('full', 'limited'):
        for tau in list(TABLE_TAUS) + [None]:
            ia_s = block_value(blocks, view, tau, 'ia', 'score')
            cc_s = block_value(blocks, view, tau, 'ccrl', 'score')
            if ia_s is None or cc_s is None:
                continue
            pairs.append(f'{view} {"all" if tau is None else f"τ = {tau:g}"}: '
                         f'{"IA" if ia_s > cc_s else "CCRL"} ({ia_s:.2f} vs {cc_s:.2f})')
    if not pairs:
        return None
    return (f'{QUOTES["ia_vs_ccrl"].text}. The better of IA and CCRL by Score (IA vs CCRL): '
            + '; '.join(pairs) + '.')


def section_statements(ctx: Context) -> list[str]:
    lines = ["## The paper's other statements (III.F-G)", '']
    c = ctx.main.combos
    items: list[str | None] = []
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == 'I')]
    finite = ccrl[~np.isinf(ccrl['omega'])]
    if ccrl['lam'].nunique() > 1:
        items.append(_lambda_statement(ccrl, finite))
    if finite['omega'].nunique() > 1:
        items.append(_omega_statement(finite))
    ia = c[(c['method'] == 'ia') & (c['world'] == 'I')]
    if ia['tau'].nunique() > 1:
        items.append(_ia_statement(ia))
    items += _combined_statements(ctx.blocks)
    items.append(_ia_vs_ccrl_statement(ctx.blocks))
    lines += [f'* {t}' for t in items if t] + ['']
    return lines
