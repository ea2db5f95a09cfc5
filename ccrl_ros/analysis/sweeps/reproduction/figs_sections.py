"""Figs. 3 and 4 (paper III.F): the table, and why ours differ from or agree with the paper's.

Every verdict here ("above", "breaks the cycle", "nearer", "the shape of Fig. 3") is computed
from the sweep and :mod:`ccrl_ros.paper`.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ccrl_ros.analysis.sweeps.markdown import num, pct, table_block
from ccrl_ros.analysis.sweeps.reproduction.data import Context, get, in_words, one, select, span
from ccrl_ros.analysis.sweeps.reproduction.fig_data import FigData, above, fig_rows, shape
from ccrl_ros.config import LearnerConfig, MethodConfig
from ccrl_ros.errors import CcrlError
from ccrl_ros.paper import LESSER_SKILLED_TAUS, PAPER_CLAIMS, QUOTES

SP_POINTS = 5.0
"""Points within which one of our SPs counts as the paper's (the smallest SP tolerance of the
fit's claims, ccrl_ros/fit/claims.py)."""
LOW_GREEDY = 50.0
"""Greedy SP (%) below which the Lambda table's cells are named."""
ALMOST_EVERY = 0.9
"""Guided episodes, as a share of all, from which the learner 'asks in almost every episode'."""
VARIANTS = ('convergence_off', 'mislead_all')
"""The extra sweeps that rerun Figs. 3/4 under another rule."""


def very_low_bound() -> float:
    """SP below which Fig. 3's random advisor is the paper's "very low": Fig. 4's random SP,
    which the paper says assessment improves on (as the fit reads it)."""
    return PAPER_CLAIMS['fig4_random'].value


def _fig_table(fig: FigData, label: str) -> list[list[str]]:
    out = []
    for omega in (math.inf, fig.omega):
        for tau in fig.taus:
            r = one(fig.rows, omega=omega, tau=tau)
            if r is None:
                continue
            out.append([label, '∞' if math.isinf(omega) else f'{omega:g}', f'{tau:g}',
                        pct(r['sp_final'], r['se_final']), pct(r['sp_greedy']),
                        num(r['ar']), num(r['hs']), pct(r['converged']), pct(r['rejected'])])
    return out


def _intro(fig: FigData) -> str:
    claims = PAPER_CLAIMS
    return (f'World I, limited view, Λ = {fig.lam:g}; Fig. 3 is Ω = ∞ (no advice assessment), '
            f'Fig. 4 is Ω = {fig.omega:g}. Paper: without assessment the learner falls into a '
            f'{QUOTES["vicious_cycle"].text} (it asks because it does not improve, and poor '
            f'advice makes it worse), {QUOTES["fig3_random"].text}; the expert reaches '
            f'{pct(claims["fig3_expert"].value)}. With assessment the expert reaches '
            f'{pct(claims["fig4_expert"].value)} (misjudged and rejected sometimes), the random '
            f'advisor {pct(claims["fig4_random"].value)} (rejected early, slightly below the '
            f'autonomous {pct(claims["auto_I"].value)}), and '
            f'τ = {claims["fig4_worst_tau"].value:g} is the worst. Our autonomous baseline: '
            f'{pct(get(fig.auto, "sp_final"))}.')


def section_figs(ctx: Context) -> list[str]:
    lines = ['## Figs. 3 and 4: CCRL without and with advice assessment (paper III.F)', '']
    fig = fig_rows(ctx.main, 'limited')
    if fig is None:
        return lines + ['No CCRL sessions in the limited view of world I in this sweep.', '']
    lines += [_intro(fig), '']
    if ctx.figures:
        lines += [f'![Figs. 3 and 4]({f})' for f in ctx.figures] + ['']
    rows = _fig_table(fig, 'default')
    variants = {name: fig_rows(ctx.extras.get(name), 'limited') for name in VARIANTS}
    for name, var in variants.items():
        if var is not None:
            rows += _fig_table(var, f'`{name}`')
    lines += table_block(['rules', 'Ω', 'τ', 'SP final', 'SP greedy', 'AR', 'HS', 'converged',
                          'rejected'], rows, 'lrrrrrrrr')
    lines += ['AR = guided episodes per session; converged / rejected = % of sessions in which '
              'the convergence rule fired / advice was refused (ML > Ω). `convergence_off`: '
              '`method.convergence: off` (never stop asking because results repeat); '
              '`mislead_all`: `method.mislead_needs_help: false` (eq. 3 judges every guided '
              'episode, also those in which the advisor, outside its field of view, gave no '
              'advice).', '']
    lines += [fig3_text(ctx, fig, variants.get('convergence_off')), '']
    lines += lambda_cycle(ctx)
    lines += [fig4_text(ctx, fig, variants), '']
    full = fig_rows(ctx.main, 'full')
    if full is not None:
        lo, hi = min(full.taus), max(full.taus)
        lines += [
            'Full view, same Λ, for comparison: Ω = ∞ gives '
            f'{pct(full.value(math.inf, lo, "sp_final"))}'
            f' (expert) and {pct(full.value(math.inf, hi, "sp_final"))} (random); '
            f'Ω = {full.omega:g} gives {pct(full.value(full.omega, lo, "sp_final"))} and '
            f'{pct(full.value(full.omega, hi, "sp_final"))}.', '']
    return lines


def _rule(ctx: Context, kind: Any, key: str) -> Any:
    try:
        return ctx.rules(kind, key)
    except CcrlError:
        return kind()


# -- Fig. 3 ---

def _cycle_broken_text(ctx: Context, fig: FigData) -> str:
    """Why our random advisor does not fall into the cycle: the rules that break it."""
    hi = fig.taus[-1]
    conv_hi = fig.value(math.inf, hi, 'converged')
    k = _rule(ctx, MethodConfig, 'method').k
    alpha = _rule(ctx, LearnerConfig, 'learner').alpha
    rules = [f'(1) Q-learning with α = {alpha:g} learns off-policy: every advised move updates '
             'Q(s, a) as if the learner had chosen it (paper II.A), so episodes driven by a '
             'random advisor are exhaustive exploration rather than damage, and the greedy '
             'policy still converges.']
    if conv_hi:
        rules.append(
            f'(2) The convergence rule ({QUOTES["convergence"].text}) fires once an autonomous '
            f'stretch of 2K = {2 * k} episodes repeats the same goal-reaching length: in '
            f'{pct(conv_hi)} of the random-advisor sessions, after '
            f'{num(fig.value(math.inf, hi, "ar"))} guided episodes on average; from then on '
            'the learner exploits what it learned. At a small Λ such stretches come easily: a '
            f'bad guided episode raises T_c, and {in_words(k)} episodes later, when it has '
            'moved into T_p, it makes IR large and the learner autonomous for a while.')
    lead = ('Two rules of our model break the cycle.' if len(rules) == 2 else
            'One rule of our model breaks the cycle (the convergence rule never fired here).')
    return ' '.join([lead] + rules)


def _convergence_off_text(ctx: Context, fig: FigData, off: FigData) -> str:
    lo, hi = fig.taus[0], fig.taus[-1]
    bound = very_low_bound()
    o_hi = off.value(math.inf, hi, 'sp_final')
    o_hi_g = off.value(math.inf, hi, 'sp_greedy')
    o_lo = off.value(math.inf, lo, 'sp_final')
    o_ar = off.value(math.inf, hi, 'ar')
    inf_hi = fig.value(math.inf, hi, 'sp_final')
    inf_lo = fig.value(math.inf, lo, 'sp_final')
    worst = off.worst(math.inf, 'sp_final')
    asks = above(o_ar, fig.value(math.inf, hi, 'ar'), 'keeps asking', 'asks no more',
                 'asks no more')
    falls = above(inf_hi, o_hi, 'falls to', 'rises to', 'stays at')
    keeps = 'keeps' if o_lo is not None and inf_lo is not None and o_lo >= inf_lo else 'has'
    low = o_hi is not None and o_hi < bound
    shaped = low and o_lo is not None and o_lo >= bound
    text = (f'With `convergence: off` the learner {asks} ({num(o_ar)} guided episodes of '
            f'{ctx.episodes} with the random advisor) and final-episode SP {falls} '
            f'{pct(o_hi)} (lowest {pct(off.value(math.inf, worst, "sp_final"))} at '
            f'τ = {worst:g}) while the expert {keeps} {pct(o_lo)}'
            + (": the shape of the paper's Fig. 3." if shaped else
               ", not the shape of the paper's Fig. 3."))
    if low and o_hi_g is not None and o_hi_g >= bound:
        text += (f' But greedy SP stays at {pct(o_hi_g)}: in our model the "vicious cycle" '
                 'is in the measurement (the last episode is itself guided by the poor '
                 'advisor), not in what the learner has learned.')
    elif low:
        text += (f' Greedy SP falls too ({pct(o_hi_g)}): the cycle is in what the learner has '
                 'learned.')
    else:
        text += f' Greedy SP: {pct(o_hi_g)}.'
    return text


def fig3_text(ctx: Context, fig: FigData, off: FigData | None) -> str:
    """The paragraph on Fig. 3 (Omega = inf): whether our random advisor is "very low"."""
    hi = fig.taus[-1]
    inf_hi = fig.value(math.inf, hi, 'sp_final')
    auto = get(fig.auto, 'sp_final')
    low = inf_hi is not None and inf_hi < very_low_bound()
    head = '**Fig. 3 agrees.**' if low else '**Why Fig. 3 differs.**'
    text = [f'{head} At Λ = {fig.lam:g} without assessment our random advisor leaves SP at '
            f'{pct(inf_hi)} (greedy {pct(fig.value(math.inf, hi, "sp_greedy"))}), '
            f'{above(inf_hi, auto)} the autonomous {pct(auto)}, where the paper has '
            f'{QUOTES["fig3_random_short"].text}.']
    if low:
        text.append(f"It is below the paper's Fig. 4 random advisor "
                    f'({pct(very_low_bound())}), as the cycle makes it.')
    else:
        text.append(_cycle_broken_text(ctx, fig))
    if off is not None:
        text.append(_convergence_off_text(ctx, fig, off))
    return ' '.join(text)


# -- Lambda ---

def _lambda_table(ccrl, lams: list[float]) -> list[list[str]]:
    rows = []
    for view in ('full', 'limited'):
        for tau in sorted(ccrl['tau'].unique()):
            cells = []
            for lam in lams:
                r = one(ccrl, view=view, tau=tau, lam=lam)
                cells.append('—' if r is None else
                             f'{r["sp_final"]:.0f} / {r["sp_greedy"]:.0f} / {r["ar"]:.0f}')
            rows.append([view, f'{tau:g}'] + cells)
    return rows


def _lambda_lead(ccrl, lams: list[float], poor_tau: float) -> str:
    """Whether the cycle (final SP of the poorer advisors below the bound) appears."""
    bound = very_low_bound()
    lim = select(ccrl, view='limited')
    poor = lim[lim['tau'] >= poor_tau]
    at_hi = len(poor) and poor[poor['lam'] == lams[-1]]['sp_final'].min() < bound
    at_lo = len(poor) and poor[poor['lam'] == lams[0]]['sp_final'].min() < bound
    if at_hi and not at_lo:
        return 'With the default rules the cycle does appear, at larger Λ.'
    if at_hi:
        return f'With the default rules the cycle appears from Λ = {lams[0]:g} on.'
    return 'With the default rules the cycle does not appear at the largest Λ either.'


def _high_lambda_text(ctx: Context, poor, hi_lam: float, poor_tau: float, low,
                      taus: list[float]) -> str:
    bound = very_low_bound()
    ar_min = float(poor['ar'].min())
    asks = ('asks in almost every episode' if ar_min >= ALMOST_EVERY * ctx.episodes else
            'asks often')
    cycle = (" — the paper's vicious cycle." if poor['sp_final'].max() < bound else
             ", not the paper's vicious cycle.")
    text = (f'At Λ = {hi_lam:g} the test IR < Λ demands that the mean steps fall by '
            f'{100 * hi_lam:.0f} % every K episodes, so the learner {asks} '
            f'(AR {span(poor["ar"])} for τ ≥ {poor_tau:g}, limited view), '
            'guided episodes rarely repeat a result, the convergence rule '
            + ('never fires' if poor['converged'].max() == 0 else
               f'fires in at most {poor["converged"].max():.0f} % of the sessions') + ', and '
            f'final-episode SP drops to {span(poor["sp_final"])} %' + cycle)
    if poor['sp_greedy'].min() >= bound:
        text += (f' Greedy SP stays at {span(poor["sp_greedy"])} % for these advisors '
                 '(off-policy learning again).')
    else:
        text += f' Greedy SP is {span(poor["sp_greedy"])} % for these advisors.'
    if not len(low):
        return text + f' Greedy SP is nowhere below {LOW_GREEDY:g} %.'
    where = ', '.join(f'{r.view} τ = {r.tau:g} Λ = {r.lam:g} ({r.sp_greedy:.0f} %)'
                      for r in low.itertuples())
    text += f' Greedy SP is below {LOW_GREEDY:g} % only at {where}'
    if all(taus[0] < t < taus[-1] for t in low['tau']):
        text += (': there a good-but-imperfect advisor guides nearly every step of every '
                 'episode, the learner never tries the alternatives, and their Q stays at the '
                 "initial 0, above the advised moves' negative values far from the goal.")
    else:
        text += '.'
    return text


def lambda_cycle(ctx: Context) -> list[str]:
    """Omega = inf by Lambda: where the vicious cycle does appear with the default rules."""
    c = ctx.main.combos
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == 'I') & np.isinf(c['omega'])]
    lams = sorted(ccrl['lam'].unique())
    if len(lams) < 2:
        return []
    poor_tau = min(LESSER_SKILLED_TAUS)
    text = [f'**The cycle and Λ.** {_lambda_lead(ccrl, lams, poor_tau)} '
            'Without assessment (Ω = ∞), SP final / SP greedy / AR (guided episodes) per Λ:', '']
    text += table_block(['view', 'τ'] + [f'Λ = {v:g}' for v in lams], _lambda_table(ccrl, lams),
                        'lr' + 'r' * len(lams))
    lim = select(ccrl, view='limited', lam=lams[-1])
    poor = lim[lim['tau'] >= poor_tau]
    low = ccrl[ccrl['sp_greedy'] < LOW_GREEDY].sort_values(['view', 'tau', 'lam'])
    if len(poor):
        text += [_high_lambda_text(ctx, poor, lams[-1], poor_tau, low,
                                  sorted(ccrl['tau'].unique())), '']
    return text


# -- Fig. 4 ---

def _full_view_rejection(ctx: Context, fig: FigData) -> str:
    full = fig_rows(ctx.main, 'full', lam=fig.lam)
    if full is None:
        return ''
    rej = full.value(full.omega, full.taus[0], 'rejected')
    return ('' if rej is None else
            f'; in the full view, where the expert walks the whole optimal path, it is '
            f'rejected in {pct(rej)}')


def _fig4_differs(fig: FigData) -> bool:
    """Whether our Fig. 4 differs from the paper's: another worst tau, or the expert's or the
    random advisor's SP more than :data:`SP_POINTS` from the paper's."""
    lo, hi = fig.taus[0], fig.taus[-1]
    pairs = ((fig.value(fig.omega, lo, 'sp_final'), PAPER_CLAIMS['fig4_expert'].value),
             (fig.value(fig.omega, hi, 'sp_final'), PAPER_CLAIMS['fig4_random'].value))
    far = any(ours is None or abs(ours - paper) > SP_POINTS for ours, paper in pairs)
    return far or fig.worst(fig.omega, 'sp_final') != PAPER_CLAIMS['fig4_worst_tau'].value


def _expert_assessed_text(ctx: Context, fig: FigData) -> str:
    lo = fig.taus[0]
    f4_lo = fig.value(fig.omega, lo, 'sp_final')
    inf_lo = fig.value(math.inf, lo, 'sp_final')
    p4, p3 = PAPER_CLAIMS['fig4_expert'].value, PAPER_CLAIMS['fig3_expert'].value
    verdict = above(f4_lo, inf_lo, 'better', 'worse', 'no better')
    paper = above(p4, p3, 'better', 'worse', 'no better')
    text = (f'With assessment the expert does {verdict} than without ({pct(f4_lo)} against '
            f'{pct(inf_lo)}; the paper: {paper}, {p4:g} against '
            f'{p3:g} %): it was rejected in {pct(fig.value(fig.omega, lo, "rejected"))} of the '
            'sessions')
    if verdict == 'worse':
        text += (', because in the limited view a guided episode is advised only inside the '
                 "field of view, and the learner's own exploratory moves outside it often make "
                 'that episode longer than the mean of the K before (eq. 3)'
                 + _full_view_rejection(ctx, fig))
    return text + '.'


def _random_assessed_text(fig: FigData) -> str:
    hi = fig.taus[-1]
    f4_hi = fig.value(fig.omega, hi, 'sp_final')
    auto = get(fig.auto, 'sp_final')
    p4, pa = PAPER_CLAIMS['fig4_random'].value, PAPER_CLAIMS['auto_I'].value
    verdict = above(f4_hi, auto)
    refused = fig.value(fig.omega, hi, 'rejected_episode')
    when = ('never refused, in' if refused is None or math.isnan(refused) else
            f'refused at episode {num(refused, 0)} on average, after')
    text = (f'The random advisor ends {verdict} the autonomous baseline ({pct(f4_hi)} against '
            f'{pct(auto)}; the paper: {above(p4, pa)}, {p4:g} against {pa:g} %): it is {when} '
            f'{num(fig.value(fig.omega, hi, "ar"))} guided episodes')
    if verdict == 'above':
        text += ', and those episodes were exploration that Q-learning uses (see Fig. 3)'
    return text + '.'


def _mislead_text(fig: FigData, mis: FigData) -> str:
    lo, hi = fig.taus[0], fig.taus[-1]
    paper = PAPER_CLAIMS['fig4_expert'].value
    m_lo = mis.value(mis.omega, lo, 'sp_final')
    m_ar = mis.value(mis.omega, lo, 'ar')
    ar = fig.value(fig.omega, lo, 'ar')
    f4_lo = fig.value(fig.omega, lo, 'sp_final')
    sooner = above(ar, m_ar, 'sooner', 'no sooner', 'no sooner')
    nearer = ('nearer' if m_lo is not None and f4_lo is not None
              and abs(m_lo - paper) < abs(f4_lo - paper) else 'no nearer')
    return (f'With `mislead_needs_help: false` (unadvised guided episodes count as misleads '
            f'too) the expert is rejected {sooner} ({num(m_ar)} guided episodes instead of '
            f'{num(ar)}, rejected in {pct(mis.value(mis.omega, lo, "rejected"))}) and Fig. 4\'s '
            f'expert SP becomes {pct(m_lo)} (random {pct(mis.value(mis.omega, hi, "sp_final"))}'
            f"), {nearer} the paper's {paper:g} %.")


def _minimum_text(fig: FigData, variants: Mapping[str, FigData | None]) -> str:
    """Which rule sets have their Fig. 4 minimum between the expert and the random advisor."""
    lo, hi = fig.taus[0], fig.taus[-1]
    shapes = {'the defaults': fig}
    shapes.update({f'`{name}`': v for name, v in variants.items() if v is not None})
    interior = [name for name, f in shapes.items() if f.worst(f.omega, 'sp_final') not in (lo, hi)]
    paper = f"as the paper's τ = {PAPER_CLAIMS['fig4_worst_tau'].value:g} is"
    if not interior:
        if len(shapes) == 1:
            return ('The defaults do not have their Fig. 4 minimum between the expert and the '
                    f'random advisor, {paper}.')
        return ('Neither the defaults nor the alternatives above have their Fig. 4 minimum '
                f'between the expert and the random advisor, {paper}.')
    return (', '.join(interior) + ' ' + ('has' if len(interior) == 1 else 'have')
            + f' the Fig. 4 minimum between the expert and the random advisor, {paper}.')


def fig4_text(ctx: Context, fig: FigData, variants: Mapping[str, FigData | None]) -> str:
    """The paragraph on Fig. 4 (Omega finite): its shape, the expert and the random advisor."""
    lo, hi = fig.taus[0], fig.taus[-1]
    claims = PAPER_CLAIMS
    head = '**Why Fig. 4 differs.**' if _fig4_differs(fig) else '**Fig. 4 agrees.**'
    text = [f'{head} With Ω = {fig.omega:g} our SP {shape(fig, fig.omega, "sp_final")} '
            f'(paper: lowest at τ = {claims["fig4_worst_tau"].value:g}, higher again for the '
            f'random advisor): expert {pct(fig.value(fig.omega, lo, "sp_final"))} (paper '
            f'{claims["fig4_expert"].value:g} %), random '
            f'{pct(fig.value(fig.omega, hi, "sp_final"))} (paper '
            f'{claims["fig4_random"].value:g} %).',
            _expert_assessed_text(ctx, fig), _random_assessed_text(fig)]
    mis = variants.get('mislead_all')
    if mis is not None:
        text.append(_mislead_text(fig, mis))
    text.append(_minimum_text(fig, variants))
    return ' '.join(text)
