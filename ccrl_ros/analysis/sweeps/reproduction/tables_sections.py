"""Tables I and II (paper III.G): our best Score per method beside the paper's, and why they
differ (every comparison computed from the blocks and :mod:`ccrl_ros.paper`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ccrl_ros.analysis.sweeps import labels, measures, tables
from ccrl_ros.analysis.sweeps.markdown import num, pct, table_block
from ccrl_ros.analysis.sweeps.reproduction.data import Context, SweepData, select
from ccrl_ros.config import LearnerConfig
from ccrl_ros.errors import CcrlError
from ccrl_ros.paper import PAPER_TABLES, TABLE_TAUS, PaperRow

HS_FAR = 1.5
"""Times the paper's HS from which ours is 'far above' it (the fit's HS tolerance, x1.5)."""
LOW_GREEDY = 50.0
"""Greedy SP (%) below which a greedy policy is 'poor'."""
HS_APART = 2.0
"""Times the next method's mean HS from which one method's HS is 'far larger'."""


def table_analyses(data: SweepData) -> tuple[measures.Analysis, measures.Analysis] | None:
    """The analyses behind our Tables I/II: the paper's design, Omega finite (Omega = inf is
    Fig. 3's "without assessment", not a table parameter), every tau; and the same restricted
    to the tables' advisor levels (for 'All levels')."""
    sessions = measures.load_sessions(data.path, measures.read_columns() + ('sp_final',))
    collab = sessions['method'].isin(measures.COLLABORATIVE)
    if not collab.any():
        return None
    sessions = sessions[~np.isinf(sessions['omega'].fillna(0.0))]
    sessions = sessions.assign(sp=sessions['sp_final'])
    collab = sessions['method'].isin(measures.COLLABORATIVE)
    taus = sessions['tau'].isin(TABLE_TAUS)
    every = measures.analyse(sessions, data.final.w1)
    four = measures.analyse(sessions[~collab | taus], data.final.w1)
    return every, four


def our_blocks(data: SweepData, alpha: float) -> dict[tuple[str, str, float | None], tuple]:
    """(world, view, tau or None) -> (block, the analysis it comes from)."""
    pair = table_analyses(data)
    if pair is None:
        return {}
    every, four = pair
    out: dict[tuple, tuple] = {}
    for t in tables.build_tables(every, alpha):
        for block in t.blocks:
            if block.tau is not None:
                out[(t.world, t.view, block.tau)] = (block, every)
    for t in tables.build_tables(four, alpha):
        for block in t.blocks:
            if block.tau is None:
                out[(t.world, t.view, None)] = (block, four)
    return out


def _best_combo(world: str, view: str, tau: float | None, method: str,
                analysis: measures.Analysis) -> pd.Series | None:
    """The combination a table row shows (the same pick as tables.build_tables)."""
    if tau is not None:
        frame = select(analysis.combos, world=world, view=view, tau=tau, method=method)
    else:
        frame = select(analysis.levels, world=world, view=view, method=method)
    if frame.empty:
        return None
    return measures.best_rows(frame, ['method']).iloc[0]


def _greedy_of(data: SweepData, row: pd.Series, tau: float | None) -> float | None:
    """SP greedy of the combination of a best row (mean over the table taus for None)."""
    keys = {k: row[k] for k in ('world', 'view', 'method', 'lam', 'omega', 'psi', 'beta')}
    keys = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in keys.items()}
    frame = select(data.combos, **keys)
    if tau is not None:
        frame = select(frame, tau=tau)
    else:
        frame = frame[frame['tau'].isin(TABLE_TAUS)]
    return float(frame['sp_greedy'].mean()) if len(frame) else None


def paper_row(view: str, tau: float | None, method: str) -> PaperRow | None:
    for row in PAPER_TABLES:
        if row.view == view and row.tau == tau and row.method == method:
            return row
    return None


def block_value(blocks, view: str, tau: float | None, method: str, attr: str
                ) -> float | None:
    entry = blocks.get(('I', view, tau))
    if entry is None:
        return None
    for r in entry[0].rows:
        if r.method == method:
            return float(getattr(r, attr))
    return None


def _intro(ctx: Context) -> str:
    w1 = ctx.main.final.w1
    weights = 'W1 = W2 = 0.5' if w1 == 0.5 else f'W1 = {w1:g}, W2 = {1 - w1:g}'
    omegas = [r.omega for r in PAPER_TABLES if r.omega is not None]
    levels = ', '.join(f'{t:g}' for t in TABLE_TAUS)
    return ("World I. For each advisor level, each method's best-scoring parameters (eq. 8, "
            f'{weights}, normalised over every combination of CCRL, IA and Combined at that '
            "level, see `ccrl_ros/analysis/sweeps/measures.py`), the paper's row beside ours. Our "
            '**bold** Score: significantly best by ANOVA + Tukey HSD at '
            f"{100 * (1 - ctx.alpha):g} % over the replications (the paper's gray cells, "
            'which our copy of the paper does not show). SP final picks the row; SP greedy '
            "is that combination's. Ω ranges over the finite values of the sweep (the paper "
            f'varies Ω from {min(omegas):g} to {max(omegas):g}; Ω = ∞, no assessment, is '
            f'Fig. 3). "All levels" averages τ = {levels}, the levels of the paper\'s tables.')


def _table_rows(ctx: Context, view: str) -> list[list[str]]:
    blocks = ctx.blocks
    rows = []
    taus = sorted({t for (_, v, t) in blocks if v == view and t is not None})
    for tau in taus + [None]:
        key = ('I', view, tau)
        if key not in blocks:
            continue
        block, analysis = blocks[key]
        for i, r in enumerate(block.rows):
            paper = paper_row(view, tau, r.method)
            best = _best_combo('I', view, tau, r.method, analysis)
            greedy = _greedy_of(ctx.main, best, tau) if best is not None else None
            score = f'**{r.score:.2f}**' if r.marked else f'{r.score:.2f}'
            rows.append([labels.skill_label(tau) if i == 0 else '',
                         tables.METHOD_LABELS[r.method],
                         paper.params if paper else '—',
                         pct(paper.sp) if paper else '—',
                         num(paper.hs) if paper else '—',
                         f'{paper.score:.2f}' if paper else '—',
                         r.params, pct(r.sp), pct(greedy), num(r.hs), num(r.ar), score])
    return rows


def section_tables(ctx: Context) -> list[str]:
    lines = ['## Tables I and II: best Score per method (paper III.G)', '', _intro(ctx), '']
    blocks = ctx.blocks
    if not blocks:
        return lines + ['No collaborative methods in this sweep.', '']
    views = sorted({v for (_, v, _) in blocks}, key=lambda v: ('full', 'limited').index(v)
                   if v in ('full', 'limited') else 2)
    for view in views:
        name = 'Table I, full view' if view == 'full' else 'Table II, limited view'
        lines += [f'### {name}', '']
        lines += table_block(['advisor (τ)', 'method', 'paper: parameters', 'SP', 'HS', 'Score',
                              'ours: parameters', 'SP final', 'SP greedy', 'HS', 'AR', 'Score'],
                             _table_rows(ctx, view), 'llllrrlrrrrr')
    lines += tables_explained(ctx, blocks)
    return lines


# -- why the tables differ ---

def _winner(blocks, view: str, tau: float | None) -> str | None:
    entry = blocks.get(('I', view, tau))
    if entry is None or not entry[0].rows:
        return None
    best = max(entry[0].rows, key=lambda r: r.score)
    return best.method


def _paper_winner(view: str, tau: float | None) -> str:
    rows = [r for r in PAPER_TABLES if r.view == view and r.tau == tau]
    return max(rows, key=lambda r: (r.score, r.sp)).method


def ia_hs_ratio(blocks, view: str) -> tuple[float, list[tuple[float, float]]] | None:
    """Our best IA rows' HS over the paper's (mean ratio) and the pairs, or None."""
    ia_hs = [block_value(blocks, view, t, 'ia', 'hs') for t in TABLE_TAUS]
    paper = [paper_row(view, t, 'ia') for t in TABLE_TAUS]
    pairs = [(h, p.hs) for h, p in zip(ia_hs, paper) if h is not None and p is not None]
    return (float(np.mean([h / p for h, p in pairs])), pairs) if pairs else None


def _ccrl_text(blocks, view: str) -> str | None:
    parts, better = [], 0
    for t in TABLE_TAUS:
        sp = block_value(blocks, view, t, 'ccrl', 'sp')
        hs = block_value(blocks, view, t, 'ccrl', 'hs')
        p = paper_row(view, t, 'ccrl')
        if sp is None or p is None:
            continue
        better += sp > p.sp
        parts.append(f'τ = {t:g}: SP {sp:.0f} vs {p.sp:.0f} %, HS {hs:.0f} vs {p.hs:.0f}')
    if not parts:
        return None
    text = (f'CCRL, {view} view (ours vs paper): ' + '; '.join(parts) + f'. Our '
            f"CCRL's SP is higher at {better} of {len(parts)} levels.")
    if better:
        text += (' The reasons are those of Figs. 3/4: guided episodes with a poor '
                 'advisor still teach off-policy Q-learning, and advice ends after '
                 'Ω + 1 misleads or at convergence.')
    return text


def _hs_outlier(blocks) -> str | None:
    """The method whose mean HS over the blocks is :data:`HS_APART` times the next's, or None."""
    by_method: dict[str, list[float]] = {}
    for entry in blocks.values():
        for r in entry[0].rows:
            by_method.setdefault(r.method, []).append(float(r.hs))
    means = sorted(((float(np.mean(v)), m) for m, v in by_method.items()), reverse=True)
    if len(means) < 2 or means[0][0] < HS_APART * means[1][0]:
        return None
    return means[0][1]


def _winners_text(blocks) -> str | None:
    wins = []
    for view in ('full', 'limited'):
        for tau in list(TABLE_TAUS) + [None]:
            winner = _winner(blocks, view, tau)
            if winner is None:
                continue
            wins.append(f'{view} {labels.skill_label(tau)}: paper '
                        f'{tables.METHOD_LABELS[_paper_winner(view, tau)]}, ours '
                        f'{tables.METHOD_LABELS[winner]}')
    if not wins:
        return None
    outlier = _hs_outlier(blocks)
    which = f' (our {tables.METHOD_LABELS[outlier]})' if outlier else ''
    return ('Highest Score per block (paper → ours): ' + '; '.join(wins) + '. The '
            'Score is relative to the other combinations of the same block (eq. 8), '
            f"so a method whose HS is far larger than the others'{which} scores "
            'low on its HS half whatever its SP.')


def _field_of_view_text(ctx: Context, blocks) -> str | None:
    ours_hs = [h for h in (block_value(blocks, 'limited', t, m, 'hs') for t in TABLE_TAUS
                           for m in ('ccrl', 'combined')) if h is not None]
    paper_hs = [r.hs for r in PAPER_TABLES if r.view == 'limited' and r.tau is not None
                and r.method in ('ccrl', 'combined')]
    path = optimal_path(ctx)
    if not ours_hs or path is None:
        return None
    start = 'and never the start' if not path.start_in_view else 'and the start'
    text = ('The paper does not say where its limited-view field of view lies. Ours is a box '
            f'around the goal that holds {path.in_view} of the {len(path.widths)} states of the '
            f"optimal path {start} (`docs/choices.md`). The paper's CCRL and "
            'Combined rows of Table II have HS '
            f'{min(paper_hs):.0f}-{max(paper_hs):.0f}, ours {min(ours_hs):.0f}-'
            f'{max(ours_hs):.0f}')
    if np.mean(ours_hs) > np.mean(paper_hs):
        return text + (': its field of view is probably smaller than ours, or its '
                       'learner was guided in fewer episodes.')
    return text + ': ours are not larger on average.'


def tables_explained(ctx: Context, blocks) -> list[str]:
    lines = ['### Why the tables differ', '']
    items: list[str | None] = []
    for view in ('full', 'limited'):
        ratio = ia_hs_ratio(blocks, view)
        if ratio is not None:
            items.append(f'IA, {view} view: our best IA rows need {ratio[0]:.1f} times the '
                         "paper's helped steps on average (" + ', '.join(
                             f'{h:.0f} vs {p:.0f}' for h, p in ratio[1]) + ').')
    items.append(ia_facts(ctx))
    items += [_ccrl_text(blocks, view) for view in ('full', 'limited')]
    items += [_winners_text(blocks), _field_of_view_text(ctx, blocks)]
    kept = [t for t in items if t]
    lines += [f'{i + 1}. {text}' for i, text in enumerate(kept)] + ['']
    return lines


# -- IA ---

def _ia_view(ctx: Context, ia: pd.DataFrame, view: str, curves: dict
             ) -> tuple[str, float, float] | None:
    """IA's best row with the expert in ``view``: its text, last-10-episode helped steps and
    greedy SP."""
    from ccrl_ros.analysis.sweeps import plots
    sub = select(ia, view=view, tau=float(ia['tau'].min()))
    if sub.empty:
        return None
    best = measures.best_rows(sub, ['method']).iloc[0]
    key = plots._curve_key('ia', 'I', view, [best[k] for k in ('tau', 'lam', 'omega',
                                                               'psi', 'beta')])
    cur = curves.get(key)
    tail = float(np.mean(cur['helped'][-10:])) if cur is not None else math.nan
    return (f'{view} view, expert, best Ψ = {best["psi"]:g}: '
            f'{best["requests"]:.0f} requests and {best["hs"]:.0f} helped steps per '
            f'session, {tail:.1f} helped steps per episode in the last 10 episodes, '
            f'SP final {pct(best["sp_final"])}, greedy {pct(best["sp_greedy"])}',
            tail, float(best['sp_greedy']))


def _ia_conclusion(ctx: Context, asking: bool, full_greedy: float | None) -> str:
    ratio = ia_hs_ratio(ctx.blocks, 'full')
    clauses = ['IA asks in most states of every episode']
    if ratio is not None and ratio[0] > HS_FAR:
        clauses.append("its HS is far above Table I's")
    if asking:
        clauses.append("its last episode is advised (final SP ≈ the advisor's own success "
                       'rate)')
    if full_greedy is not None and full_greedy < LOW_GREEDY:
        return ('So ' + ', '.join(clauses) + ' and, in the full view, where the advisor chooses '
                "nearly every move, the untried actions keep Q = 0 above the advised action's "
                'negative value far from the goal, so the greedy policy is poor (greedy SP).')
    head = ', '.join(clauses[:-1])
    return 'So ' + (f'{head} and {clauses[-1]}' if head else clauses[-1]) + '.'


def ia_facts(ctx: Context) -> str:
    """IA: how much it still asks at the end, its two SPs, and the Q* widths on the path."""
    c = ctx.main.combos
    ia = c[(c['method'] == 'ia') & (c['world'] == 'I')]
    if ia.empty:
        return ''
    from ccrl_ros.analysis.sweeps import plots
    curves = plots.load_curves(ctx.main.path)
    views = {v: _ia_view(ctx, ia, v, curves) for v in ('full', 'limited')}
    found = {v: r for v, r in views.items() if r is not None}
    asking = bool(found) and all(r[1] > 0 for r in found.values())
    lead = 'IA never stops asking: ' if asking else "IA's asking at the end: "
    text = lead + '; '.join(r[0] for r in found.values()) + '. '
    path = optimal_path(ctx)
    if path is not None:
        widths = path.widths
        psis = sorted(float(p) for p in ia['psi'].unique())
        counts = ', '.join(f'Ψ = {p:g}: {int((widths < p).sum())}' for p in psis)
        text += (f'Even with the optimal Q table (γ = {path.gamma:g}) the range max Q − min Q '
                 "is small in open space: along world I's optimal path the "
                 f'{len(widths)} states have ranges from {widths.min():.2f} to '
                 f'{widths.max():.2f}, and the states whose range is below Ψ (where eq. 5 asks '
                 f"for ever) number {counts}. The learner's own Q table is narrower still where "
                 'it has never tried the alternatives. '
                 + _ia_conclusion(ctx, asking, found['full'][2] if 'full' in found else None))
    return text


@dataclass
class OptimalPath:
    """The greedy path of the optimal Q table from the start (the expert's path)."""

    widths: np.ndarray
    """max Q* - min Q* of each state on it (the IA width of a converged learner)."""
    in_view: int
    """States of the path inside the limited view's field of view."""
    start_in_view: bool
    gamma: float
    """The discount of the Q table (the learner's)."""


def optimal_path(ctx: Context, world: str = 'I') -> OptimalPath | None:
    """The path under the main sweep's rules and learner discount."""
    try:
        from ccrl_ros.config import EnvConfig
        from ccrl_ros.core.world import EVENT_GOAL, load_world, optimal_q
        env = ctx.rules(EnvConfig, 'env')
        gamma = float((ctx.sweep.get('learner') or {}).get('gamma', LearnerConfig().gamma))
        trans = load_world(world).compile(env)
        q = optimal_q(trans, gamma)
    except CcrlError:
        return None
    s, widths, seen = trans.start, [], 0
    for _ in range(trans.max_steps):
        row = q[s]
        widths.append(float(row.max() - row.min()))
        seen += bool(trans.in_view[s])
        a = int(np.argmax(row))
        if trans.event[s, a] == EVENT_GOAL:
            break
        s = int(trans.next_state[s, a])
    return OptimalPath(widths=np.array(widths), in_view=seen,
                       start_in_view=bool(trans.in_view[trans.start]), gamma=gamma)
