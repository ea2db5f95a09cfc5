"""The summary, the autonomous baseline, the advisor alone (Fig. 1) and expert CCRL (III.F)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from ccrl_ros.analysis.sweeps import labels
from ccrl_ros.analysis.sweeps.markdown import num, pct, table_block
from ccrl_ros.analysis.sweeps.reproduction.data import (Context, auto_row, calibration,
                                                        expert_best, expert_rows, get, one, span)
from ccrl_ros.analysis.sweeps.reproduction.fig_data import fig_rows
from ccrl_ros.config import AdvisorConfig, LearnerConfig
from ccrl_ros.errors import CcrlError
from ccrl_ros.paper import (FIG1_TAUS, FIG3_RANDOM_TEXT, PAPER_CLAIMS, TABLE_TAUS,
                            table_rows)

FIG1_EPISODES = 500
"""Advisor-only episodes per tau behind our Fig. 1 table."""
Q_GAP = 0.1
"""The Q difference of the example move in the expert section (how much weight the
last episode's temperature leaves a slightly worse move)."""
MUCH_WORSE = 20.0
"""Points of greedy SP below the best by which a Lambda, Omega 'does much worse'."""


@dataclass
class Headline:
    claim: str
    paper: str
    final: str
    greedy: str
    where: str


def _fig_headlines(ctx: Context) -> list[Headline]:
    fig = fig_rows(ctx.main, 'limited')
    if fig is None:
        return []
    lo, hi = min(fig.taus), max(fig.taus)
    where = '§ Figs. 3 and 4'

    def line(claim: str, paper: str, rows, omega: float, tau: float) -> Headline:
        return Headline(claim, paper, pct(rows.value(omega, tau, 'sp_final')),
                        pct(rows.value(omega, tau, 'sp_greedy')), where)

    out = [line('Fig. 3 (Ω = ∞), expert', pct(PAPER_CLAIMS['fig3_expert'].value), fig,
                math.inf, lo),
           line('Fig. 3 (Ω = ∞), random: the "vicious cycle"', FIG3_RANDOM_TEXT, fig,
                math.inf, hi)]
    high = fig_rows(ctx.main, 'limited', lam=max(ctx.main.combos['lam'].dropna()))
    if high is not None and high.lam != fig.lam:
        out.append(line(f'  the same at Λ = {high.lam:g}', FIG3_RANDOM_TEXT, high, math.inf, hi))
    off = fig_rows(ctx.extras.get('convergence_off'), 'limited')
    if off is not None:
        out.append(line(f'  the same at Λ = {fig.lam:g}, `convergence: off`', FIG3_RANDOM_TEXT,
                        off, math.inf, hi))
    out += [line(f'Fig. 4 (Ω = {fig.omega:g}), expert', pct(PAPER_CLAIMS['fig4_expert'].value),
                 fig, fig.omega, lo),
            line(f'Fig. 4 (Ω = {fig.omega:g}), random', pct(PAPER_CLAIMS['fig4_random'].value),
                 fig, fig.omega, hi)]
    worst = fig.worst(fig.omega, 'sp_final')
    worst_g = fig.worst(fig.omega, 'sp_greedy')
    out.append(Headline(f'Fig. 4 (Ω = {fig.omega:g}), worst advisor',
                        f'τ = {PAPER_CLAIMS["fig4_worst_tau"].value:g}',
                        f'τ = {worst:g}', f'τ = {worst_g:g}', where))
    return out


def headlines(ctx: Context) -> list[Headline]:
    """The key comparisons (the summary table)."""
    out: list[Headline] = []
    for w in ('I', 'II'):
        row = auto_row(ctx, w)
        out.append(Headline(f'Autonomous SP, world {w}', pct(PAPER_CLAIMS[f'auto_{w}'].value),
                            pct(get(row, 'sp_final')), pct(get(row, 'sp_greedy')),
                            '§ Autonomous'))
    for w in ('I', 'II'):
        best = expert_best(ctx, w)
        best_g = expert_best(ctx, w, by='sp_greedy')
        out.append(Headline(f'Expert CCRL SP, world {w}, full view (best Λ, Ω for each SP)',
                            pct(PAPER_CLAIMS[f'expert_{w}'].value),
                            pct(get(best, 'sp_final')), pct(get(best_g, 'sp_greedy')),
                            '§ Expert CCRL'))
    return out + _fig_headlines(ctx)


def section_summary(ctx: Context) -> list[str]:
    lines = ['## Summary', '']
    rows = [[h.claim, h.paper, h.final, h.greedy, h.where] for h in headlines(ctx)]
    lines += table_block(['claim', 'paper', 'ours, SP final', 'ours, SP greedy', 'details'],
                         rows, 'lrrrl')
    return lines


# -- autonomous and Fig. 1 ---

def _calibration_text() -> str:
    """'within 2 points on 4000 sessions', from the world files' calibration records."""
    records = {w: calibration(w) for w in ('I', 'II')}
    terms = {w: f'within {r["tolerance"]:g} points on {r["sessions"]} sessions'
             for w, r in records.items() if 'tolerance' in r and 'sessions' in r}
    if len(set(terms.values())) == 1:
        return next(iter(terms.values()))
    return ', '.join(f'{t} (world {w})' for w, t in terms.items()) or 'closely'


def agreement_tolerance(world: str, row: pd.Series) -> float:
    """Points within which our autonomous SP agrees with the paper's: the calibration's
    tolerance, or two standard errors of this run's replications if larger."""
    tol = float(calibration(world).get('tolerance', 0.0))
    return max(tol, 2.0 * float(row['se_final']))


def _baseline_agreement(ctx: Context) -> str:
    """The sentence on whether the autonomous baseline agrees with the paper."""
    apart = []
    for w in ('I', 'II'):
        row = auto_row(ctx, w)
        if row is None:
            continue
        paper = PAPER_CLAIMS[f'auto_{w}'].value
        tol = agreement_tolerance(w, row)
        if abs(float(row['sp_final']) - paper) > tol:
            apart.append(f'world {w}: {pct(row["sp_final"])} against {pct(paper)}, more than '
                         f'{tol:.1f} points apart')
    if not apart:
        return 'The baseline agreeing is therefore by construction; everything below is not.'
    return ('Here it does not agree (' + '; '.join(apart) + "): this run's rules differ from "
            'those the layouts were calibrated under, and everything below compares against '
            'this baseline.')


def _sp_parting(ctx: Context) -> list[str]:
    parts = []
    n = ctx.episodes
    for w in ('I', 'II'):
        row = auto_row(ctx, w)
        if row is not None:
            beta = float(row['beta'])
            parts.append(f'world {w} (β = {beta:g}, last-episode temperature T = {n}^-{beta:g}'
                         f' = {n ** -beta:.4f}): {pct(row["final_only"])} of the sessions '
                         f'succeed by the final episode only, {pct(row["greedy_only"])} by the '
                         'greedy path only')
    if not parts:
        return []
    return ['Where the two SP definitions part: '
            + '; '.join(parts) + '. A session can end on an optimal path its greedy '
            'policy would not take (a lucky exploratory last episode), or know the '
            'optimal path and stray from it in the last episode; the warmer the last '
            'episode, the more of both.', '']


def section_autonomous(ctx: Context) -> list[str]:
    lines = ['## Autonomous baseline (paper III.F)', '']
    rows = []
    for w in ('I', 'II'):
        row = auto_row(ctx, w)
        rows.append([f'world {w}', f'β = {PAPER_CLAIMS[f"beta_{w}"].value:g}: '
                     f'{pct(PAPER_CLAIMS[f"auto_{w}"].value)}',
                     '—' if row is None else f'β = {row["beta"]:g}',
                     pct(get(row, 'sp_final'), get(row, 'se_final')),
                     pct(get(row, 'sp_greedy'), get(row, 'se_greedy')),
                     '—' if row is None else f'{int(row["sessions"])}',
                     num(get(row, 'final_steps'))])
    lines += table_block(['world', 'paper', 'ours', 'SP final', 'SP greedy', 'sessions',
                          'final-episode steps'], rows, 'llrrrrr')
    lines += [
        'The layouts of worlds I and II are not published (only their obstacle counts, shortest '
        'paths and Fig. 2); ours are generated from a seed and the seed was chosen so that the '
        f"autonomous SP at the paper's β matches the paper {_calibration_text()} "
        '(`docs/choices.md`, "The layouts"). ' + _baseline_agreement(ctx), '']
    return lines + _sp_parting(ctx)


def section_fig1(ctx: Context) -> list[str]:
    lines = ['## The advisor alone (paper III.B, Fig. 1)', '']
    try:
        from ccrl_ros.config import EnvConfig
        from ccrl_ros.engine.advisor_skill import advisor_skill
        env = ctx.rules(EnvConfig, 'env')
        gamma = (ctx.sweep.get('advisor') or {}).get('gamma')
        taus = sorted(set(FIG1_TAUS) | {float(t) for t in ctx.sweep.get('tau', [])})
        points = advisor_skill('I', env, taus=taus, episodes=FIG1_EPISODES, seed=0,
                               gamma=gamma)
    except CcrlError as err:
        return lines + [f'Not computed: {err}.', '']
    rows = [[f'{p.tau:g}', num(p.mean_steps), pct(p.pct_optimal), pct(p.pct_reached)]
            for p in points]
    lines += table_block(['τ', 'mean steps', 'optimal episodes', 'goal reached'], rows, 'rrrr')
    by_tau = {p.tau: p for p in points}
    expert, random = by_tau[FIG1_TAUS[0]], by_tau[FIG1_TAUS[-1]]
    claims = PAPER_CLAIMS
    lines += [
        f'Paper: τ = {FIG1_TAUS[0]:g} is optimal ({claims["fig1_expert_steps"].value:g} steps) '
        f'in {pct(claims["fig1_expert_optimal"].value)} of the cases, τ = {FIG1_TAUS[-1]:g} '
        f'needs {claims["fig1_random_steps"].value:g} steps on average. Ours (world I, '
        f'{FIG1_EPISODES} advisor-only episodes per τ): {pct(expert.pct_optimal)} and '
        f"{random.mean_steps:.0f} steps. The advisor is the paper's (softmax over the "
        'optimal Q table); the discount of that table '
        f'(γ = {AdvisorConfig().gamma if gamma is None else gamma:g}) '
        'is ours (`docs/choices.md`): a larger γ flattens Q* and makes the poor advisors '
        'wander longer.', '']
    return lines


# -- expert CCRL ---

def _table_expert_ccrl() -> tuple[float | None, float | None]:
    """Lambda, Omega of Table I's expert CCRL row (the expert section's reference column)."""
    row = next(r for r in table_rows('full', TABLE_TAUS[0]) if r.method == 'ccrl')
    return row.lam, row.omega


def _expert_row(ctx: Context, w: str, view: str) -> list[str]:
    cand = expert_rows(ctx, w, view)
    best = expert_best(ctx, w, view)
    best_g = expert_best(ctx, w, view, by='sp_greedy')
    paper = pct(PAPER_CLAIMS[f'expert_{w}'].value) if view == 'full' else '—'
    if best is None or best_g is None:
        return [f'world {w}, {view}', paper, 'not run'] + [''] * 5
    lam, omega = _table_expert_ccrl()
    fix = one(cand, lam=lam, omega=omega) if cand is not None else None
    return [f'world {w}, {view}', paper,
            f'{labels.params_text(best, False)}: {pct(best["sp_final"], best["se_final"])}',
            f'(greedy {pct(best["sp_greedy"])})',
            f'{labels.params_text(best_g, False)}: '
            f'{pct(best_g["sp_greedy"], best_g["se_greedy"])}',
            f'(final {pct(best_g["sp_final"])})',
            '—' if fix is None else f'{pct(fix["sp_final"])} / {pct(fix["sp_greedy"])}',
            '—' if cand is None else f'{span(cand["sp_greedy"])} %']


def section_expert(ctx: Context) -> list[str]:
    lam, omega = _table_expert_ccrl()
    lines = ['## Expert CCRL (paper III.F)', '',
             f'τ = {TABLE_TAUS[0]:g}; the paper gives SP for the full view without its Λ and Ω, '
             'so ours is the best combination for each SP definition, and the '
             f'Λ = {lam:g}, Ω = {omega:g} of Table I for reference.', '']
    rows = [_expert_row(ctx, w, view) for w in ('I', 'II') for view in ('full', 'limited')]
    lines += table_block(['world, view', 'paper', 'best by SP final', '', 'best by SP greedy',
                          '', f'Λ = {lam:g}, Ω = {omega:g}: final / greedy',
                          'greedy SP over all Λ, Ω'], rows, 'llrlrlrr')
    w1 = expert_best(ctx, 'I')
    text = []
    if w1 is not None:
        text.append(f'World I, full view: ours {pct(w1["sp_final"])} against the paper\'s '
                    f'{PAPER_CLAIMS["expert_I"].value:g} %.')
    text += _world_ii_text(ctx, w1)
    lines += [' '.join(text), '']
    return lines


def _world_ii_text(ctx: Context, w1: pd.Series | None) -> list[str]:
    """Expert CCRL in world II: the two SPs against the paper's, and why they part."""
    w2 = expert_best(ctx, 'II')
    w2g = expert_best(ctx, 'II', by='sp_greedy')
    if w2 is None or w2g is None:
        return ['World II: the `world_II` extra sweep was not run.']
    paper = PAPER_CLAIMS['expert_II'].value
    final, greedy = float(w2['sp_final']), float(w2g['sp_greedy'])
    text = [f'World II: final-episode SP at most {pct(final)}, greedy SP up to {pct(greedy)} '
            f'(paper {paper:g} %).']
    if greedy > final:
        text.append(_temperature_text(ctx, w1, w2))
    gaps = abs(greedy - paper), abs(final - paper)
    text[-1] += (f" Neither SP reading is closer to the paper's {paper:g} %." if gaps[0] == gaps[1]
                 else f" {'Greedy' if gaps[0] < gaps[1] else 'Final-episode'} SP is the closer "
                 f"reading of the paper's {paper:g} %.")
    cand = expert_rows(ctx, 'II', 'full')
    worst = cand.sort_values('sp_greedy').iloc[0] if cand is not None else None
    if worst is not None and worst['sp_greedy'] < greedy - MUCH_WORSE:
        text.append(_much_worse_text(ctx, worst))
    return text


def _temperature_text(ctx: Context, w1: pd.Series | None, w2: pd.Series) -> str:
    beta2 = float(w2['beta'])
    beta1 = float(w1['beta']) if w1 is not None else PAPER_CLAIMS['beta_I'].value
    n = ctx.episodes
    t2 = n ** -beta2
    return (f'The difference is the exploration left in the last episode: at β = {beta2:g} '
            f'the temperature of episode {n} is T = {n}^-{beta2:g} = {t2:.4f}, against '
            f'{n ** -beta1:.4f} at β = {beta1:g} (world I). A move whose Q is {Q_GAP:g} below '
            f'the best still has e^(-{Q_GAP:g}/T) = {100 * math.exp(-Q_GAP / t2):.1f} % of its '
            f'weight, and the {PAPER_CLAIMS["optimal_II"].value:g} steps of world II offer '
            'several such moves, so the learner knows the optimal path (greedy SP) but its '
            'final episode often strays from it.')


def _much_worse_text(ctx: Context, worst: pd.Series) -> str:
    try:
        gamma = ctx.rules(LearnerConfig, 'learner').gamma
    except CcrlError:
        gamma = LearnerConfig().gamma
    late = float(worst['converged_episode']) > ctx.episodes / 2
    return (f'Some Λ do much worse (greedy {pct(worst["sp_greedy"])} at '
            f'{labels.params_text(worst, False)}, {num(worst["ar"])} guided episodes): a '
            'full-view expert that guides whole episodes leaves the other moves untried, '
            'their Q stays at the initial 0 while the advised moves far from the goal have '
            f'negative values (γ = {gamma:g}, {PAPER_CLAIMS["optimal_II"].value:g} steps), and '
            f'the convergence rule fired {"late " if late else ""}'
            f'(in {pct(worst["converged"])} of the sessions, at episode '
            f'{num(worst["converged_episode"], 0)} on average), leaving '
            f'{"few" if late else "the remaining"} autonomous '
            'episodes to learn that those moves are worse: the final greedy policy does '
            f'not reach the goal at all in {pct(worst["greedy_lost"])} of the sessions.')
