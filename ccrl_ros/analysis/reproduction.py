"""The reproduction report ``docs/reproduction.md``: our numbers beside the paper's (issue 2).

The rest of this documentation: ``docs/modules.md``, "ccrl_ros.analysis.reproduction".
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import subprocess
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from ccrl_ros.analysis import measures, tables
from ccrl_ros.analysis.markdown import markdown_table
from ccrl_ros.analysis.stats import ALPHA
from ccrl_ros.errors import CcrlError
from ccrl_ros.paper import (FIG_LAMBDA, PAPER, PAPER_CLAIMS, PAPER_TABLES,  # noqa: F401
                            TABLE_TAUS, Claim, PaperRow)

# --- the paper's numbers: ccrl_ros/paper.py ---------------------------------------------------

FIT_BEGIN = '<!-- fit: the section written by `ccrl fit` (ccrl_ros/fit); kept as it is -->'
FIT_END = '<!-- fit: end -->'
"""The markers of the fit's section, which a regenerated report keeps (:func:`_keep_fit`)."""


def _keep_fit(old: str, new: str) -> str:
    """``new`` with the fit's section of ``old`` (if any) before its '## Regenerating'."""
    if FIT_BEGIN not in old or FIT_END not in old:
        return new
    block = FIT_BEGIN + old.split(FIT_BEGIN, 1)[1].split(FIT_END, 1)[0] + FIT_END
    marker = '\n## Regenerating'
    if marker not in new:
        return new.rstrip('\n') + '\n\n' + block + '\n'
    head, tail = new.split(marker, 1)
    return head.rstrip('\n') + '\n\n' + block + '\n' + marker + tail


# --- the extra sweeps ------------------------------------------------------------------------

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
    cols = tuple(measures.READ_COLUMNS) + ('sp_final', 'sp_greedy', 'rejected_at',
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
    return SweepData(path=os.path.abspath(path), info=_read_json(os.path.join(path, 'run.json')),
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


# --- formatting ------------------------------------------------------------------------------

def pct(value: float | None, se: float | None = None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '—'
    text = f'{value:.1f} %'
    return text + f' ± {se:.1f}' if se is not None and se > 0 else text


def num(value: float | None, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '—'
    return f'{value:.{digits}f}'


def table(header: Sequence[str], rows: Sequence[Sequence[str]], align: str = '') -> list[str]:
    """A Markdown table (:func:`~ccrl_ros.analysis.markdown.markdown_table`) and a blank line."""
    return markdown_table(header, rows, align) + ['']


def tau_label(tau: float | None) -> str:
    return tables.skill_label(tau)


def _beta_of(data: SweepData, world: str) -> float | None:
    betas = select(data.combos, world=world)['beta']
    return float(betas.iloc[0]) if len(betas) else None


# --- the report ------------------------------------------------------------------------------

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
    """Our Tables I/II blocks, see :func:`_our_blocks`."""


def _sweep_command(data: SweepData) -> str:
    info = data.info
    source = info.get('source') or 'SWEEP.yaml'
    engine = info.get('engine', 'numba')
    cmd = f'ccrl sweep {source} --out {data.path}'
    return cmd + ('' if engine == 'numba' else f' --engine {engine}')


def _git_commit() -> str:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=here, check=True,
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def _mtime(path: str) -> str:
    file = measures.sessions_path(path)
    stamp = _dt.datetime.fromtimestamp(os.path.getmtime(file), tz=_dt.timezone.utc)
    return stamp.strftime('%Y-%m-%d %H:%M UTC')


def section_provenance(ctx: Context) -> list[str]:
    info = ctx.main.info
    sw = info.get('sweep', {})
    lines = [
        '# Reproduction report: CCRL against the paper', '',
        f'Generated by `{ctx.command}` from a real run; do not edit by hand. Paper: {PAPER} '
        '(the numbers quoted from it carry their section; tables and figures are those of the '
        'paper).', '',
        '## The run', '',
    ]
    rows = [['main sweep', f'`{_sweep_command(ctx.main)}`', _mtime(ctx.main.path),
             _run_size(info)]]
    for name, data in ctx.extras.items():
        rows.append([f'extra `{name}`', f'`{_sweep_command(data)}` (written by '
                     '`--run-extras`)', _mtime(data.path), _run_size(data.info)])
    lines += table(['part', 'command', 'finished', 'size and time'], rows)
    lines += [
        f'Outputs: `{ctx.main.path}` (sessions.parquet/csv, curves.npz, run.json, tables.md, '
        f"combinations.csv, the sweep's own plots) and `{ctx.main.path}/{EXTRAS_DIR}/NAME`; "
        'they stay outside the repository. '
        f'Engine: {info.get("engine", "?")}; repository HEAD when the report was written: '
        f'{_git_commit()}; report written '
        f'{_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}.', '',
        f'Design: {sw.get("replications", "?")} replications x {sw.get("sessions", "?")} '
        f'sessions of {sw.get("episodes", "?")} episodes per combination (paper: 5 x 100 x '
        f'200), seed {sw.get("seed", "?")}; world {_list(sw.get("worlds"))}, views '
        f'{_list(sw.get("views"))}; '
        f'τ {_list(sw.get("tau"))}; Λ {_list(sw.get("lam"))}; Ω {_list(sw.get("omega"))}; '
        f'Ψ {_list(sw.get("psi"))}; β {_betas(sw.get("beta"))}. Every other rule is the '
        'default of `docs/choices.md`.', '']
    if ctx.missing:
        lines += [f'Extra sweeps not run (their sections say so): {", ".join(ctx.missing)}; '
                  'run with `--run-extras`.', '']
    lines += [
        "**SP, two ways.** *final*: the session's last episode took the optimal number of "
        'steps (our default, `sp_definition: final_episode`); *greedy*: the final greedy policy '
        'walks an optimal path. The paper says "percentage of learning sessions reaching the '
        'optimal solution", which can be read either way; where they differ both are shown. '
        '± is one standard error over the replications.', '']
    return lines


def _list(values: Any) -> str:
    if values is None:
        return '?'
    return ', '.join(str(v) for v in (values if isinstance(values, list) else [values]))


def _betas(value: Any) -> str:
    if isinstance(value, dict):
        return ', '.join(f'{v[0] if isinstance(v, list) and len(v) == 1 else v} (world {k})'
                         for k, v in value.items())
    return str(value)


def _run_size(info: Mapping[str, Any]) -> str:
    if not info:
        return '—'
    steps = info.get('agent_steps', 0)
    secs = info.get('run_seconds', 0.0)
    rate = info.get('steps_per_second', 0)
    return (f'{info.get("combinations", "?")} combinations, {info.get("sessions", "?"):,} '
            f'sessions, {steps / 1e9:.2f} G agent steps in {secs / 60:.1f} min '
            f'({rate / 1e6:.1f} M steps/s)')


# -- summary ---

@dataclass
class Headline:
    claim: str
    paper: str
    final: str
    greedy: str
    where: str


def headlines(ctx: Context) -> list[Headline]:
    """The key comparisons (the summary table)."""
    out: list[Headline] = []
    auto = {w: _auto(ctx, w) for w in ('I', 'II')}
    for w in ('I', 'II'):
        row = auto[w]
        out.append(Headline(f'Autonomous SP, world {w}', pct(PAPER_CLAIMS[f'auto_{w}'].value),
                            pct(_get(row, 'sp_final')), pct(_get(row, 'sp_greedy')),
                            '§ Autonomous'))
    for w in ('I', 'II'):
        best = _expert_best(ctx, w)
        best_g = _expert_best(ctx, w, by='sp_greedy')
        out.append(Headline(f'Expert CCRL SP, world {w}, full view (best Λ, Ω for each SP)',
                            pct(PAPER_CLAIMS[f'expert_{w}'].value),
                            pct(_get(best, 'sp_final')), pct(_get(best_g, 'sp_greedy')),
                            '§ Expert CCRL'))
    fig = fig_rows(ctx.main, 'limited')
    if fig is not None:
        lo, hi = min(fig.taus), max(fig.taus)
        out.append(Headline('Fig. 3 (Ω = ∞), expert', pct(PAPER_CLAIMS['fig3_expert'].value),
                            pct(fig.value(math.inf, lo, 'sp_final')),
                            pct(fig.value(math.inf, lo, 'sp_greedy')), '§ Figs. 3 and 4'))
        out.append(Headline('Fig. 3 (Ω = ∞), random: the "vicious cycle"', 'very low',
                            pct(fig.value(math.inf, hi, 'sp_final')),
                            pct(fig.value(math.inf, hi, 'sp_greedy')), '§ Figs. 3 and 4'))
        high = fig_rows(ctx.main, 'limited', lam=max(ctx.main.combos['lam'].dropna()))
        if high is not None and high.lam != fig.lam:
            out.append(Headline(f'  the same at Λ = {high.lam:g}', 'very low',
                                pct(high.value(math.inf, hi, 'sp_final')),
                                pct(high.value(math.inf, hi, 'sp_greedy')),
                                '§ Figs. 3 and 4'))
        off = fig_rows(ctx.extras.get('convergence_off'), 'limited')
        if off is not None:
            out.append(Headline(f'  the same at Λ = {fig.lam:g}, `convergence: off`',
                                'very low',
                                pct(off.value(math.inf, hi, 'sp_final')),
                                pct(off.value(math.inf, hi, 'sp_greedy')), '§ Figs. 3 and 4'))
        out.append(Headline(f'Fig. 4 (Ω = {fig.omega:g}), expert',
                            pct(PAPER_CLAIMS['fig4_expert'].value),
                            pct(fig.value(fig.omega, lo, 'sp_final')),
                            pct(fig.value(fig.omega, lo, 'sp_greedy')), '§ Figs. 3 and 4'))
        out.append(Headline(f'Fig. 4 (Ω = {fig.omega:g}), random',
                            pct(PAPER_CLAIMS['fig4_random'].value),
                            pct(fig.value(fig.omega, hi, 'sp_final')),
                            pct(fig.value(fig.omega, hi, 'sp_greedy')), '§ Figs. 3 and 4'))
        worst = fig.worst(fig.omega, 'sp_final')
        worst_g = fig.worst(fig.omega, 'sp_greedy')
        out.append(Headline(f'Fig. 4 (Ω = {fig.omega:g}), worst advisor',
                            f'τ = {PAPER_CLAIMS["fig4_worst_tau"].value:g}',
                            f'τ = {worst:g}', f'τ = {worst_g:g}', '§ Figs. 3 and 4'))
    return out


def _get(row: pd.Series | None, col: str) -> float | None:
    return None if row is None else float(row[col])


def _auto(ctx: Context, world: str) -> pd.Series | None:
    for data in [ctx.main] + list(ctx.extras.values()):
        beta = _beta_of(data, world)
        row = one(data.combos, method='autonomous', world=world, beta=beta)
        if row is not None:
            return row
    return None


def _expert_rows(ctx: Context, world: str, view: str = 'full') -> pd.DataFrame | None:
    for data in [ctx.main] + list(ctx.extras.values()):
        c = data.combos
        rows = c[(c['method'] == 'ccrl') & (c['world'] == world) & (c['view'] == view)]
        if len(rows):
            return rows[rows['tau'] == rows['tau'].min()]
    return None


def _expert_best(ctx: Context, world: str, view: str = 'full', by: str = 'sp_final'
                 ) -> pd.Series | None:
    """The expert CCRL combination with the highest SP ``by`` (then the other SP, then the
    lowest HS)."""
    rows = _expert_rows(ctx, world, view)
    if rows is None or rows.empty:
        return None
    other = 'sp_greedy' if by == 'sp_final' else 'sp_final'
    return rows.sort_values([by, other, 'hs'], ascending=[False, False, True],
                            kind='mergesort').iloc[0]


def section_summary(ctx: Context) -> list[str]:
    lines = ['## Summary', '']
    rows = [[h.claim, h.paper, h.final, h.greedy, h.where] for h in headlines(ctx)]
    lines += table(['claim', 'paper', 'ours, SP final', 'ours, SP greedy', 'details'], rows,
                   'lrrrl')
    return lines


# -- autonomous and Fig. 1 ---

def section_autonomous(ctx: Context) -> list[str]:
    lines = ['## Autonomous baseline (paper III.F)', '']
    rows = []
    for w in ('I', 'II'):
        row = _auto(ctx, w)
        rows.append([f'world {w}', f'β = {PAPER_CLAIMS[f"beta_{w}"].value:g}: '
                     f'{pct(PAPER_CLAIMS[f"auto_{w}"].value)}',
                     '—' if row is None else f'β = {row["beta"]:g}',
                     pct(_get(row, 'sp_final'), _get(row, 'se_final')),
                     pct(_get(row, 'sp_greedy'), _get(row, 'se_greedy')),
                     '—' if row is None else f'{int(row["sessions"])}',
                     num(_get(row, 'final_steps'))])
    lines += table(['world', 'paper', 'ours', 'SP final', 'SP greedy', 'sessions',
                    'final-episode steps'], rows, 'llrrrrr')
    lines += [
        'The layouts of worlds I and II are not published (only their obstacle counts, shortest '
        'paths and Fig. 2); ours are generated from a seed and the seed was chosen so that the '
        "autonomous SP at the paper's β matches the paper within 2 points on 4000 sessions "
        '(`docs/choices.md`, "The layouts"). The baseline agreeing is therefore by construction; '
        'everything below is not.', '']
    parts = []
    n = _n_episodes(ctx)
    for w in ('I', 'II'):
        row = _auto(ctx, w)
        if row is not None:
            beta = float(row['beta'])
            parts.append(f'world {w} (β = {beta:g}, last-episode temperature T = {n}^-{beta:g}'
                         f' = {n ** -beta:.4f}): {pct(row["final_only"])} of the sessions '
                         f'succeed by the final episode only, {pct(row["greedy_only"])} by the '
                         'greedy path only')
    if parts:
        lines += ['Where the two SP definitions part: '
                  + '; '.join(parts) + '. A session can end on an optimal path its greedy '
                  'policy would not take (a lucky exploratory last episode), or know the '
                  'optimal path and stray from it in the last episode; the warmer the last '
                  'episode, the more of both.', '']
    return lines


def section_fig1(ctx: Context) -> list[str]:
    lines = ['## The advisor alone (paper III.B, Fig. 1)', '']
    try:
        from ccrl_ros.config import EnvConfig
        from ccrl_ros.engine.advisor_skill import advisor_skill
        sw = ctx.main.info.get('sweep', {})
        env = EnvConfig.from_mapping(sw.get('env') or {}, 'run.json', 'env.')
        gamma = (sw.get('advisor') or {}).get('gamma')
        taus = sorted({0.01, 1.0} | {float(t) for t in sw.get('tau', [])})
        points = advisor_skill('I', env, taus=taus, episodes=500, seed=0, gamma=gamma)
    except CcrlError as err:
        return lines + [f'Not computed: {err}.', '']
    rows = [[f'{p.tau:g}', num(p.mean_steps), pct(p.pct_optimal), pct(p.pct_reached)]
            for p in points]
    lines += table(['τ', 'mean steps', 'optimal episodes', 'goal reached'], rows, 'rrrr')
    expert, random = points[0], points[-1]
    lines += [
        'Paper: τ = 0.01 is optimal (13 steps) in '
        f'{pct(PAPER_CLAIMS["fig1_expert_optimal"].value)}'
        f' of the cases, τ = 1 needs {PAPER_CLAIMS["fig1_random_steps"].value:g} steps on '
        f'average. Ours (world I, 500 advisor-only episodes per τ): {pct(expert.pct_optimal)} '
        f"and {random.mean_steps:.0f} steps. The advisor is the paper's (softmax over the "
        f'optimal Q table); the discount of that table (γ = {0.9 if gamma is None else gamma:g})'
        ' '
        'is ours (`docs/choices.md`): a larger γ flattens Q* and makes the poor advisors '
        'wander longer.', '']
    return lines


# -- expert CCRL ---

def section_expert(ctx: Context) -> list[str]:
    lines = ['## Expert CCRL (paper III.F)', '',
             'τ = 0.01; the paper gives SP for the full view without its Λ and Ω, so ours is '
             'the best combination for each SP definition, and the Λ = 0.05, Ω = 1 of Table I '
             'for reference.', '']
    rows = []
    for w in ('I', 'II'):
        for view in ('full', 'limited'):
            cand = _expert_rows(ctx, w, view)
            best = _expert_best(ctx, w, view)
            best_g = _expert_best(ctx, w, view, by='sp_greedy')
            paper = pct(PAPER_CLAIMS[f'expert_{w}'].value) if view == 'full' else '—'
            if best is None or best_g is None:
                rows.append([f'world {w}, {view}', paper, 'not run'] + [''] * 5)
                continue
            fix = one(cand, lam=FIG_LAMBDA, omega=1.0) if cand is not None else None
            rows.append([f'world {w}, {view}', paper,
                         f'{tables.params_text(best, False)}: '
                         f'{pct(best["sp_final"], best["se_final"])}',
                         f'(greedy {pct(best["sp_greedy"])})',
                         f'{tables.params_text(best_g, False)}: '
                         f'{pct(best_g["sp_greedy"], best_g["se_greedy"])}',
                         f'(final {pct(best_g["sp_final"])})',
                         '—' if fix is None else f'{pct(fix["sp_final"])} / '
                         f'{pct(fix["sp_greedy"])}',
                         '—' if cand is None else f'{_span(cand["sp_greedy"])} %'])
    lines += table(['world, view', 'paper', 'best by SP final', '', 'best by SP greedy', '',
                    'Λ = 0.05, Ω = 1: final / greedy', 'greedy SP over all Λ, Ω'], rows,
                   'llrlrlrr')
    w1 = _expert_best(ctx, 'I')
    w2 = _expert_best(ctx, 'II')
    w2g = _expert_best(ctx, 'II', by='sp_greedy')
    text = []
    if w1 is not None:
        text.append(f'World I, full view: ours {pct(w1["sp_final"])} against the paper\'s '
                    '99 %.')
    if w2 is not None and w2g is not None:
        beta2 = float(w2['beta'])
        beta1 = float(w1['beta']) if w1 is not None else PAPER_CLAIMS['beta_I'].value
        n = _n_episodes(ctx)
        t2 = n ** -beta2
        text.append(
            f'World II: final-episode SP at most {pct(w2["sp_final"])}, greedy SP up to '
            f'{pct(w2g["sp_greedy"])} (paper 96 %). The difference is the exploration left in '
            f'the last episode: at β = {beta2:g} the temperature of episode {n} is '
            f'T = {n}^-{beta2:g} = {t2:.4f}, against {n ** -beta1:.4f} at β = {beta1:g} '
            f'(world I). A move whose Q is 0.1 below the best still has e^(-0.1/T) = '
            f'{100 * math.exp(-0.1 / t2):.1f} % of its weight, and the 16 steps of world II '
            'offer several such moves, so the learner knows the optimal path (greedy SP) but '
            'its final episode often strays from it. Greedy SP is the closer reading of the '
            "paper's 96 %.")
        cand = _expert_rows(ctx, 'II', 'full')
        worst = cand.sort_values('sp_greedy').iloc[0] if cand is not None else None
        if worst is not None and worst['sp_greedy'] < w2g['sp_greedy'] - 20:
            text.append(
                f'Some Λ do much worse (greedy {pct(worst["sp_greedy"])} at '
                f'{tables.params_text(worst, False)}, {num(worst["ar"])} guided episodes): a '
                'full-view expert that guides whole episodes leaves the other moves untried, '
                'their Q stays at the initial 0 while the advised moves far from the goal have '
                'negative values (γ = 0.9, 16 steps), and the convergence rule fired late '
                f'(in {pct(worst["converged"])} of the sessions, at episode '
                f'{num(worst["converged_episode"], 0)} on average), leaving few autonomous '
                'episodes to learn that those moves are worse: the final greedy policy does '
                f'not reach the goal at all in {pct(worst["greedy_lost"])} of the sessions.')
    else:
        text.append('World II: the `world_II` extra sweep was not run.')
    lines += [' '.join(text), '']
    return lines


# -- Figs. 3 and 4 ---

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
    """CCRL of ``data`` at Lambda ``lam`` (default: nearest 0.05), Omega inf and ~1."""
    if data is None:
        return None
    c = data.combos
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == world) & (c['view'] == view)]
    if ccrl.empty:
        return None
    lam = _nearest(sorted(ccrl['lam'].unique()), FIG_LAMBDA if lam is None else lam)
    beta = _beta_of(data, world)
    rows = select(ccrl, lam=lam, beta=beta)
    finite = sorted(o for o in rows['omega'].unique() if not math.isinf(o))
    omega = 1.0 if 1.0 in finite else (finite[0] if finite else math.inf)
    rows = rows[rows['omega'].isin([math.inf, omega])]
    auto = one(c, method='autonomous', world=world, beta=beta)
    return FigData(rows=rows, lam=lam, omega=omega, taus=sorted(rows['tau'].unique()),
                   auto=auto)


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


def section_figs(ctx: Context) -> list[str]:
    lines = ['## Figs. 3 and 4: CCRL without and with advice assessment (paper III.F)', '']
    fig = fig_rows(ctx.main, 'limited')
    if fig is None:
        return lines + ['No CCRL sessions in the limited view of world I in this sweep.', '']
    auto = fig.auto
    lines += [
        f'World I, limited view, Λ = {fig.lam:g}; Fig. 3 is Ω = ∞ (no advice assessment), '
        f'Fig. 4 is Ω = {fig.omega:g}. Paper: without assessment the learner falls into a '
        '"vicious cycle" (it asks because it does not improve, and poor advice makes it worse), '
        '"resulting in very low performance ... especially ... when advice is random"; the '
        f'expert reaches {pct(PAPER_CLAIMS["fig3_expert"].value)}. With assessment the expert '
        f'reaches {pct(PAPER_CLAIMS["fig4_expert"].value)} (misjudged and rejected sometimes), '
        f'the random advisor {pct(PAPER_CLAIMS["fig4_random"].value)} (rejected early, slightly '
        f'below the autonomous {pct(PAPER_CLAIMS["auto_I"].value)}), and τ = 0.3 is the worst. '
        f'Our autonomous baseline: {pct(_get(auto, "sp_final"))}.', '']
    if ctx.figures:
        lines += [f'![Figs. 3 and 4]({f})' for f in ctx.figures] + ['']
    rows = _fig_table(fig, 'default')
    variants = [(name, fig_rows(ctx.extras.get(name), 'limited'))
                for name in ('convergence_off', 'mislead_all')]
    for name, var in variants:
        if var is not None:
            rows += _fig_table(var, f'`{name}`')
    lines += table(['rules', 'Ω', 'τ', 'SP final', 'SP greedy', 'AR', 'HS', 'converged',
                    'rejected'], rows, 'lrrrrrrrr')
    lines += ['AR = guided episodes per session; converged / rejected = % of sessions in which '
              'the convergence rule fired / advice was refused (ML > Ω). `convergence_off`: '
              '`method.convergence: off` (never stop asking because results repeat); '
              '`mislead_all`: `method.mislead_needs_help: false` (eq. 3 judges every guided '
              'episode, also those in which the advisor, outside its field of view, gave no '
              'advice).', '']
    lines += _figs_explained(ctx, fig, dict(variants))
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


def _episodes(ctx: Context) -> str:
    return str(ctx.main.info.get('sweep', {}).get('episodes', '?'))


def _n_episodes(ctx: Context) -> int:
    return int(ctx.main.info.get('sweep', {}).get('episodes', 200))


def _shape(fig: FigData, omega: float, col: str) -> str:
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


def _cmp(a: float | None, b: float | None, above: str = 'above', below: str = 'below'
         ) -> str:
    if a is None or b is None:
        return '?'
    return above if a > b else below


def _figs_explained(ctx: Context, fig: FigData, variants: Mapping[str, FigData | None]
                    ) -> list[str]:
    lo, hi = fig.taus[0], fig.taus[-1]
    inf_lo = fig.value(math.inf, lo, 'sp_final')
    inf_hi = fig.value(math.inf, hi, 'sp_final')
    inf_hi_g = fig.value(math.inf, hi, 'sp_greedy')
    conv_hi = fig.value(math.inf, hi, 'converged')
    ar_hi = fig.value(math.inf, hi, 'ar')
    auto = _get(fig.auto, 'sp_final')
    fig3 = ['**Why Fig. 3 differs.** '
            f'At Λ = {fig.lam:g} without assessment our random advisor leaves SP at '
            f'{pct(inf_hi)} (greedy {pct(inf_hi_g)}), {_cmp(inf_hi, auto)} the autonomous '
            f'{pct(auto)}, where the paper has "very low performance". Two rules of our model '
            'break the cycle. (1) Q-learning with α = 1 learns off-policy: every advised move '
            'updates Q(s, a) as if the learner had chosen it (paper II.A), so episodes driven '
            'by a random advisor are exhaustive exploration rather than damage, and the greedy '
            'policy still converges. (2) The convergence rule ("if after 2K episodes the robot '
            'produces the same result ... it stops asking") fires once an autonomous stretch '
            'of 2K = 10 episodes repeats the same goal-reaching length: in '
            f'{pct(conv_hi)} of the random-advisor sessions, after {num(ar_hi)} guided '
            'episodes on average; from then on the learner exploits what it learned. At a '
            'small Λ such stretches come easily: a bad guided episode raises T_c, and five '
            'episodes later, when it has moved into T_p, it makes IR large and the learner '
            'autonomous for a while.']
    off = variants.get('convergence_off')
    if off is not None:
        o_hi = off.value(math.inf, hi, 'sp_final')
        o_hi_g = off.value(math.inf, hi, 'sp_greedy')
        o_ar = off.value(math.inf, hi, 'ar')
        o_lo = off.value(math.inf, lo, 'sp_final')
        worst = off.worst(math.inf, 'sp_final')
        fig3.append(
            f'With `convergence: off` the learner keeps asking ({num(o_ar)} guided episodes of '
            f'{_episodes(ctx)} with the random advisor) and final-episode SP falls to '
            f'{pct(o_hi)} (lowest {pct(off.value(math.inf, worst, "sp_final"))} at '
            f"τ = {worst:g}) while the expert keeps {pct(o_lo)}: the shape of the paper's "
            f'Fig. 3. But greedy SP stays at {pct(o_hi_g)}: in our model the "vicious cycle" '
            'is in the measurement (the last episode is itself guided by the poor advisor), '
            'not in what the learner has learned.')
    lines = [' '.join(fig3), '']
    lines += _lambda_cycle(ctx)
    f4_lo = fig.value(fig.omega, lo, 'sp_final')
    f4_hi = fig.value(fig.omega, hi, 'sp_final')
    rej_lo = fig.value(fig.omega, lo, 'rejected')
    text = [f'**Why Fig. 4 differs.** With Ω = {fig.omega:g} our SP '
            f'{_shape(fig, fig.omega, "sp_final")} (paper: lowest at τ = 0.3, higher again '
            f'for the random advisor): expert {pct(f4_lo)} (paper 72 %), random {pct(f4_hi)} '
            f'(paper 53 %). With assessment the expert does '
            f'{_cmp(f4_lo, inf_lo, "better", "worse")} than without ({pct(f4_lo)} against '
            f'{pct(inf_lo)}; the paper: worse, 72 against 82 %): it was rejected in '
            f'{pct(rej_lo)} of the sessions, because in the limited view a guided episode is '
            'advised only inside the field of view, and the '
            "learner's own exploratory moves outside it often make that episode longer than "
            f'the mean of the K before (eq. 3){_full_view_rejection(ctx, fig)}. The random '
            f'advisor ends {_cmp(f4_hi, auto)} the '
            f'autonomous baseline ({pct(f4_hi)} against {pct(auto)}; the paper: below, 53 '
            f'against 63 %): it is refused at episode '
            f'{num(fig.value(fig.omega, hi, "rejected_episode"), 0)} on average, after '
            f'{num(fig.value(fig.omega, hi, "ar"))} guided episodes, and those episodes were '
            'exploration that Q-learning uses (see Fig. 3).']
    mis = variants.get('mislead_all')
    if mis is not None:
        m_lo = mis.value(mis.omega, lo, 'sp_final')
        m_hi = mis.value(mis.omega, hi, 'sp_final')
        m_rej = mis.value(mis.omega, lo, 'rejected')
        m_ar = mis.value(mis.omega, lo, 'ar')
        text.append(
            f'With `mislead_needs_help: false` (unadvised guided episodes count as misleads '
            f'too) the expert is rejected sooner ({num(m_ar)} guided episodes instead of '
            f'{num(fig.value(fig.omega, lo, "ar"))}, rejected in {pct(m_rej)}) and Fig. 4\'s '
            f"expert SP becomes {pct(m_lo)} (random {pct(m_hi)}), nearer the paper's 72 %.")
    shapes = [f for f in [fig] + [v for v in variants.values() if v is not None]]
    interior = [f for f in shapes if f.worst(f.omega, 'sp_final') not in (lo, hi)]
    if not interior:
        text.append('Neither the defaults nor the alternatives above have their Fig. 4 minimum '
                    "between the expert and the random advisor, as the paper's τ = 0.3 is.")
    return lines + [' '.join(text), '']


def _span(values: pd.Series) -> str:
    lo, hi = f'{values.min():.0f}', f'{values.max():.0f}'
    return lo if lo == hi else f'{lo}-{hi}'


def _full_view_rejection(ctx: Context, fig: FigData) -> str:
    full = fig_rows(ctx.main, 'full', lam=fig.lam)
    if full is None:
        return ''
    rej = full.value(full.omega, full.taus[0], 'rejected')
    return ('' if rej is None else
            f'; in the full view, where the expert walks the whole optimal path, it is '
            f'rejected in {pct(rej)}')


def _lambda_cycle(ctx: Context) -> list[str]:
    """Omega = inf by Lambda: where the vicious cycle does appear with the default rules."""
    c = ctx.main.combos
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == 'I') & np.isinf(c['omega'])]
    lams = sorted(ccrl['lam'].unique())
    if len(lams) < 2:
        return []
    rows = []
    for view in ('full', 'limited'):
        for tau in sorted(ccrl['tau'].unique()):
            cells = []
            for lam in lams:
                r = one(ccrl, view=view, tau=tau, lam=lam)
                cells.append('—' if r is None else
                             f'{r["sp_final"]:.0f} / {r["sp_greedy"]:.0f} / {r["ar"]:.0f}')
            rows.append([view, f'{tau:g}'] + cells)
    hi_lam = lams[-1]
    lim = select(ccrl, view='limited', lam=hi_lam)
    poor = lim[lim['tau'] >= 0.3]
    text = [
        '**The cycle and Λ.** With the default rules the cycle does appear, at larger Λ. '
        'Without assessment (Ω = ∞), SP final / SP greedy / AR (guided episodes) per Λ:', '']
    text += table(['view', 'τ'] + [f'Λ = {v:g}' for v in lams], rows, 'lr' + 'r' * len(lams))
    low = ccrl[ccrl['sp_greedy'] < 50].sort_values(['view', 'tau', 'lam'])
    where = ', '.join(f'{r.view} τ = {r.tau:g} Λ = {r.lam:g} ({r.sp_greedy:.0f} %)'
                      for r in low.itertuples()) or 'nowhere'
    if len(poor):
        text += [
            f'At Λ = {hi_lam:g} the test IR < Λ demands that the mean steps fall by '
            f'{100 * hi_lam:.0f} % every K episodes, so the learner asks in almost every episode '
            f'(AR {_span(poor["ar"])} for τ ≥ 0.3, limited view), '
            'guided episodes rarely repeat a result, the convergence rule '
            + ('never fires' if poor['converged'].max() == 0 else
               f'fires in at most {poor["converged"].max():.0f} % of the sessions') + ', and '
            f'final-episode SP drops to {_span(poor["sp_final"])} % — the paper\'s vicious '
            f'cycle. Greedy SP stays at {_span(poor["sp_greedy"])} % for these advisors '
            f'(off-policy learning again). Greedy SP is below 50 % only at {where}: there a '
            'good-but-imperfect advisor guides nearly every step of every episode, the learner '
            'never tries the alternatives, and their Q stays at the initial 0, above the '
            "advised moves' negative values far from the goal.", '']
    return text


# -- Tables I and II ---

def table_analyses(data: SweepData) -> tuple[measures.Analysis, measures.Analysis] | None:
    """The analyses behind our Tables I/II: the paper's design, Omega finite (Omega = inf is
    Fig. 3's "without assessment", not a table parameter), every tau; and the same restricted
    to the tables' advisor levels (for 'All levels')."""
    sessions = measures.load_sessions(data.path, tuple(measures.READ_COLUMNS) + ('sp_final',))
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


def _our_blocks(data: SweepData, alpha: float) -> dict[tuple[str, str, float | None], tuple]:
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


def section_tables(ctx: Context) -> list[str]:
    lines = ['## Tables I and II: best Score per method (paper III.G)', '',
             "World I. For each advisor level, each method's best-scoring parameters (eq. 8, "
             'W1 = W2 = 0.5, normalised over every combination of CCRL, IA and Combined at that '
             "level, see `ccrl_ros/analysis/measures.py`), the paper's row beside ours. Our "
             '**bold** Score: significantly best by ANOVA + Tukey HSD at '
             f"{100 * (1 - ctx.alpha):g} % over the replications (the paper's gray cells, "
             'which our copy of the paper does not show). SP final picks the row; SP greedy '
             "is that combination's. Ω ranges over the finite values of the sweep (the paper "
             'varies Ω from 1 to 7; Ω = ∞, no assessment, is Fig. 3). "All levels" averages '
             "τ = 0.01, 0.1, 0.3, 1, the levels of the paper's tables.", '']
    blocks = ctx.blocks
    if not blocks:
        return lines + ['No collaborative methods in this sweep.', '']
    views = sorted({v for (_, v, _) in blocks}, key=lambda v: ('full', 'limited').index(v)
                   if v in ('full', 'limited') else 2)
    for view in views:
        name = 'Table I, full view' if view == 'full' else 'Table II, limited view'
        lines += [f'### {name}', '']
        rows = []
        taus = sorted({t for (_, v, t) in blocks if v == view and t is not None})
        for tau in taus + [None]:
            key = ('I', view, tau)
            if key not in blocks:
                continue
            block, analysis = blocks[key]
            for i, r in enumerate(block.rows):
                paper = _paper_row(view, tau, r.method)
                best = _best_combo('I', view, tau, r.method, analysis)
                greedy = _greedy_of(ctx.main, best, tau) if best is not None else None
                score = f'**{r.score:.2f}**' if r.marked else f'{r.score:.2f}'
                rows.append([tau_label(tau) if i == 0 else '', tables.METHOD_LABELS[r.method],
                             paper.params if paper else '—',
                             pct(paper.sp) if paper else '—',
                             num(paper.hs) if paper else '—',
                             f'{paper.score:.2f}' if paper else '—',
                             r.params, pct(r.sp), pct(greedy), num(r.hs), num(r.ar), score])
        lines += table(['advisor (τ)', 'method', 'paper: parameters', 'SP', 'HS', 'Score',
                        'ours: parameters', 'SP final', 'SP greedy', 'HS', 'AR', 'Score'],
                       rows, 'llllrrlrrrrr')
    lines += _tables_explained(ctx, blocks)
    return lines


def _paper_row(view: str, tau: float | None, method: str) -> PaperRow | None:
    for row in PAPER_TABLES:
        if row.view == view and row.tau == tau and row.method == method:
            return row
    return None


def _block_value(blocks, view: str, tau: float | None, method: str, attr: str
                 ) -> float | None:
    entry = blocks.get(('I', view, tau))
    if entry is None:
        return None
    for r in entry[0].rows:
        if r.method == method:
            return float(getattr(r, attr))
    return None


def _winner(blocks, view: str, tau: float | None) -> str | None:
    entry = blocks.get(('I', view, tau))
    if entry is None or not entry[0].rows:
        return None
    best = max(entry[0].rows, key=lambda r: r.score)
    return best.method


def _paper_winner(view: str, tau: float | None) -> str:
    rows = [r for r in PAPER_TABLES if r.view == view and r.tau == tau]
    return max(rows, key=lambda r: (r.score, r.sp)).method


def _tables_explained(ctx: Context, blocks) -> list[str]:
    lines = ['### Why the tables differ', '']
    items = []
    # IA's HS.
    for view in ('full', 'limited'):
        ia_hs = [_block_value(blocks, view, t, 'ia', 'hs') for t in TABLE_TAUS]
        paper = [_paper_row(view, t, 'ia') for t in TABLE_TAUS]
        pairs = [(h, p.hs) for h, p in zip(ia_hs, paper) if h is not None and p is not None]
        if pairs:
            ratio = np.mean([h / p for h, p in pairs])
            items.append(f'IA, {view} view: our best IA rows need {ratio:.1f} times the '
                         "paper's helped steps on average (" + ', '.join(
                             f'{h:.0f} vs {p:.0f}' for h, p in pairs) + ').')
    ia = _ia_facts(ctx)
    if ia:
        items.append(ia)
    # CCRL's HS and SP.
    for view in ('full', 'limited'):
        ours = [(t, _block_value(blocks, view, t, 'ccrl', 'sp'),
                 _block_value(blocks, view, t, 'ccrl', 'hs')) for t in TABLE_TAUS]
        parts, better = [], 0
        for t, sp, hs in ours:
            p = _paper_row(view, t, 'ccrl')
            if sp is None or p is None:
                continue
            better += sp > p.sp
            parts.append(f'τ = {t:g}: SP {sp:.0f} vs {p.sp:.0f} %, HS {hs:.0f} vs {p.hs:.0f}')
        if parts:
            text = (f'CCRL, {view} view (ours vs paper): ' + '; '.join(parts) + f'. Our '
                    f"CCRL's SP is higher at {better} of {len(parts)} levels.")
            if better:
                text += (' The reasons are those of Figs. 3/4: guided episodes with a poor '
                         'advisor still teach off-policy Q-learning, and advice ends after '
                         'Ω + 1 misleads or at convergence.')
            items.append(text)
    # Winners.
    wins = []
    for view in ('full', 'limited'):
        for tau in list(TABLE_TAUS) + [None]:
            winner = _winner(blocks, view, tau)
            if winner is None:
                continue
            wins.append(f'{view} {tau_label(tau)}: paper '
                        f'{tables.METHOD_LABELS[_paper_winner(view, tau)]}, ours '
                        f'{tables.METHOD_LABELS[winner]}')
    if wins:
        items.append('Highest Score per block (paper → ours): ' + '; '.join(wins) + '. The '
                     'Score is relative to the other combinations of the same block (eq. 8), '
                     "so a method whose HS is far larger than the others' (our IA) scores "
                     'low on its HS half whatever its SP.')
    ours_hs = [h for h in (_block_value(blocks, 'limited', t, m, 'hs') for t in TABLE_TAUS
                           for m in ('ccrl', 'combined')) if h is not None]
    paper_hs = [r.hs for r in PAPER_TABLES if r.view == 'limited' and r.tau is not None
                and r.method in ('ccrl', 'combined')]
    path = optimal_path(ctx)
    if ours_hs and path is not None:
        items.append(
            'The paper does not say where its limited-view field of view lies. Ours is a box '
            f'around the goal that holds {path.in_view} of the {len(path.widths)} states of the '
            "optimal path and never the start (`docs/choices.md`). The paper's CCRL and "
            'Combined rows of Table II have HS '
            f'{min(paper_hs):.0f}-{max(paper_hs):.0f}, ours {min(ours_hs):.0f}-'
            f'{max(ours_hs):.0f}: its field of view is probably smaller than ours, or its '
            'learner was guided in fewer episodes.')
    lines += [f'{i + 1}. {text}' for i, text in enumerate(items)] + ['']
    return lines


def _ia_facts(ctx: Context) -> str:
    """IA: how much it still asks at the end, its two SPs, and the Q* widths on the path."""
    c = ctx.main.combos
    ia = c[(c['method'] == 'ia') & (c['world'] == 'I')]
    if ia.empty:
        return ''
    from ccrl_ros.analysis import plots
    curves = plots.load_curves(ctx.main.path)
    parts = []
    for view in ('full', 'limited'):
        sub = select(ia, view=view, tau=float(ia['tau'].min()))
        if sub.empty:
            continue
        best = measures.best_rows(sub, ['method']).iloc[0]
        key = plots._curve_key('ia', 'I', view, [best[k] for k in ('tau', 'lam', 'omega',
                                                                   'psi', 'beta')])
        cur = curves.get(key)
        tail = float(np.mean(cur['helped'][-10:])) if cur is not None else math.nan
        parts.append(f'{view} view, expert, best Ψ = {best["psi"]:g}: '
                     f'{best["requests"]:.0f} requests and {best["hs"]:.0f} helped steps per '
                     f'session, {tail:.1f} helped steps per episode in the last 10 episodes, '
                     f'SP final {pct(best["sp_final"])}, greedy {pct(best["sp_greedy"])}')
    path = optimal_path(ctx)
    text = ('IA never stops asking: ' + '; '.join(parts) + '. ')
    if path is not None:
        widths = path.widths
        psis = sorted(float(p) for p in ia['psi'].unique())
        counts = ', '.join(f'Ψ = {p:g}: {int((widths < p).sum())}' for p in psis)
        text += (f'Even with the optimal Q table (γ = 0.9) the range max Q − min Q is small in '
                 f"open space: along world I's optimal path the {len(widths)} states have "
                 f'ranges from {widths.min():.2f} to {widths.max():.2f}, and the states whose '
                 f"range is below Ψ (where eq. 5 asks for ever) number {counts}. The learner's "
                 'own Q table is narrower still where it has never tried the alternatives. '
                 "So IA asks in most states of every episode, its HS is far above Table I's, "
                 "its last episode is advised (final SP ≈ the advisor's own success rate) and, "
                 'in the full view, where the advisor chooses nearly every move, the untried '
                 "actions keep Q = 0 above the advised action's negative value far from the "
                 'goal, so the greedy policy is poor (greedy SP).')
    return text


@dataclass
class OptimalPath:
    """The greedy path of the optimal Q table from the start (the expert's path)."""

    widths: np.ndarray
    """max Q* - min Q* of each state on it (the IA width of a converged learner)."""
    in_view: int
    """States of the path inside the limited view's field of view."""


def optimal_path(ctx: Context, world: str = 'I') -> OptimalPath | None:
    """The path under the main sweep's rules and learner discount."""
    try:
        from ccrl_ros.config import EnvConfig
        from ccrl_ros.core.world import EVENT_GOAL, load_world, optimal_q
        sw = ctx.main.info.get('sweep', {})
        env = EnvConfig.from_mapping(sw.get('env') or {}, 'run.json', 'env.')
        gamma = float((sw.get('learner') or {}).get('gamma', 0.9))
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
    return OptimalPath(widths=np.array(widths), in_view=seen)


# -- the paper's other statements ---

def _trend(values: Sequence[float]) -> str:
    diffs = np.diff(np.asarray(values, dtype=np.float64))
    return ('rising' if np.all(diffs >= 0) else 'falling' if np.all(diffs <= 0)
            else 'not monotone')


def _by_lam(frame: pd.DataFrame) -> tuple[str, str]:
    ar = frame.groupby('lam')['ar'].mean()
    trend = _trend(ar.to_numpy())
    return ', '.join(f'{lam:g}: {v:.1f}' for lam, v in ar.items()) + f' ({trend})', trend


def section_statements(ctx: Context) -> list[str]:
    lines = ["## The paper's other statements (III.F-G)", '']
    c = ctx.main.combos
    items = []
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == 'I')]
    finite = ccrl[~np.isinf(ccrl['omega'])]
    if ccrl['lam'].nunique() > 1:
        text = ('"As Λ rises, high improvement is required and the robot asks for help more '
                'frequently". CCRL\'s mean AR (guided episodes; mean over τ and views) by Λ')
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
        if trends.get('finite') not in (None, 'rising'):
            rej = finite.groupby('lam')['rejected_episode'].mean()
            text += (' With assessment a higher Λ asks more at first, so the Ω + 1 misleads '
                     'that end all advice come sooner (advice refused at episode '
                     f'{rej.iloc[0]:.0f} on average at Λ = {rej.index[0]:g}, at episode '
                     f'{rej.iloc[-1]:.0f} at Λ = {rej.index[-1]:g}) and the session total does '
                     'not rise.')
        items.append(text)
    if finite['omega'].nunique() > 1:
        best = finite.sort_values(['sp', 'omega']).groupby(['view', 'tau']).tail(1)
        parts = [f'{v} τ = {t:g}: Ω = {o:g}' for v, t, o in
                 best.sort_values(['view', 'tau'])[['view', 'tau', 'omega']].itertuples(
                     index=False)]
        sp_by = finite.groupby(['tau', 'omega'])['sp'].mean().unstack('omega')
        poor = sp_by[sp_by.index >= 0.3]
        gap = (poor.iloc[:, -1] - poor.iloc[:, 0]).mean() if len(poor) else math.nan
        items.append(
            '"When the advisor is skilled a use of high values of Ω achieves the best '
            'performance, while when the advisor has limited or no skills lower values of Ω '
            'result in better learning". The finite Ω with our highest CCRL SP (final, best Λ): '
            + '; '.join(parts) + '. For τ ≥ 0.3 the largest finite Ω beats the smallest by '
            f'{gap:.1f} points of SP on average (mean over Λ and views). In our model advice '
            'seldom harms what is learned (off-policy Q-learning, Figs. 3/4), so refusing it '
            "only removes information; the paper's trade-off needs advice that harms.")
    ia = c[(c['method'] == 'ia') & (c['world'] == 'I')]
    if ia['tau'].nunique() > 1:
        hs = ia.groupby(['view', 'tau'])['hs'].mean().unstack('tau')
        parts = [f'{view}: ' + ', '.join(f'τ = {t:g} {v:.0f}' for t, v in row.items())
                 for view, row in hs.iterrows()]
        rising = all(_trend(row.to_numpy()) == 'rising' for _, row in hs.iterrows())
        items.append('"When introducing less competent advisors, IA suffers from the same '
                     'problem ... bad advice leaves the robot uncertain, leading it to ask for '
                     'more advice". Our IA\'s HS (mean over Ψ) by τ: ' + '; '.join(parts)
                     + ('. It asks more with poorer advisors, as stated.' if rising else
                        '. Not monotone in τ.'))
    blocks = ctx.blocks
    for view in ('full', 'limited'):
        entry = blocks.get(('I', view, None))
        if entry is None:
            continue
        block = entry[0]
        marked = [tables.METHOD_LABELS[r.method] for r in block.rows if r.marked]
        ranked = sorted(block.rows, key=lambda r: -r.score)
        items.append(f'"Overall, the combined method achieves the best results" ({view} view, '
                     'all levels): ours ranks ' + ' > '.join(
                         f'{tables.METHOD_LABELS[r.method]} {r.score:.2f}' for r in ranked)
                     + ('; significantly best: ' + ', '.join(marked) if marked else
                        '; no significant difference') + '.')
    pairs = []
    for view in ('full', 'limited'):
        for tau in list(TABLE_TAUS) + [None]:
            ia_s = _block_value(blocks, view, tau, 'ia', 'score')
            cc_s = _block_value(blocks, view, tau, 'ccrl', 'score')
            if ia_s is None or cc_s is None:
                continue
            pairs.append(f'{view} {"all" if tau is None else f"τ = {tau:g}"}: '
                         f'{"IA" if ia_s > cc_s else "CCRL"} ({ia_s:.2f} vs {cc_s:.2f})')
    if pairs:
        items.append('"IA performs better when assisted by skillful advisors (τ = 0.01, 0.1) '
                     'and in average in the full view cases, while CCRL achieves better '
                     'results with lesser skilled advisors (τ = 0.3, 1) and in average in the '
                     'limited cases". The better of IA and CCRL by Score (IA vs CCRL): '
                     + '; '.join(pairs) + '.')
    lines += [f'* {t}' for t in items] + ['']
    return lines


def section_regenerate(ctx: Context) -> list[str]:
    return ['## Regenerating', '', '```',
            _sweep_command(ctx.main).replace(ctx.main.path, 'DIR'),
            'python -m ccrl_ros.studies.reproduction DIR --run-extras --out '
            'docs/reproduction.md', '```', '',
            '`--run-extras` runs the extra sweeps that are missing (`ccrl_ros/studies/'
            'reproduction.py`, `EXTRAS`) into DIR/extras; the figures go to docs/figures.', '']


SECTIONS = (section_provenance, section_summary, section_autonomous, section_fig1,
            section_expert, section_figs, section_tables, section_statements,
            section_regenerate)


# -- figures ---

def write_figures(ctx: Context) -> list[str]:
    """docs/figures/reproduction_fig34_I_limited.png: Figs. 3 and 4 side by side, with the
    paper's stated points and the convergence-off variant. Returns Markdown-relative paths."""
    fig_data = fig_rows(ctx.main, 'limited')
    if fig_data is None or ctx.fig_dir is None:
        return []
    from matplotlib.figure import Figure
    os.makedirs(ctx.fig_dir, exist_ok=True)
    off = fig_rows(ctx.extras.get('convergence_off'), 'limited')
    high = fig_rows(ctx.main, 'limited', lam=max(ctx.main.combos['lam'].dropna()))
    fig = Figure(figsize=(9.0, 4.4), layout='constrained')
    axes = fig.subplots(1, 2, sharey=True)
    pos = {t: i for i, t in enumerate(fig_data.taus)}
    paper = {math.inf: [(fig_data.taus[0], PAPER_CLAIMS['fig3_expert'].value)],
             fig_data.omega: [(fig_data.taus[0], PAPER_CLAIMS['fig4_expert'].value),
                              (fig_data.taus[-1], PAPER_CLAIMS['fig4_random'].value)]}
    for ax, omega, title in ((axes[0], math.inf, 'Fig. 3: no assessment (Ω = ∞)'),
                             (axes[1], fig_data.omega, f'Fig. 4: assessment (Ω = '
                              f'{fig_data.omega:g})')):
        lines = [(fig_data, 'sp_final', 'ours, SP final', 'tab:blue', '-'),
                 (fig_data, 'sp_greedy', 'ours, SP greedy', 'tab:blue', ':')]
        if high is not None and high.lam != fig_data.lam and omega == math.inf:
            lines += [(high, 'sp_final', f'Λ = {high.lam:g}, SP final', 'tab:green', '-'),
                      (high, 'sp_greedy', f'Λ = {high.lam:g}, SP greedy', 'tab:green', ':')]
        if off is not None and omega == math.inf:
            lines += [(off, 'sp_final', 'convergence off, SP final', 'tab:red', '-'),
                      (off, 'sp_greedy', 'convergence off, SP greedy', 'tab:red', ':')]
        for data, col, label, color, ls in lines:
            ys = [data.value(omega, t, col) for t in data.taus]
            xs = [pos[t] for t, y in zip(data.taus, ys) if y is not None and t in pos]
            ys = [y for t, y in zip(data.taus, ys) if y is not None and t in pos]
            ax.plot(xs, ys, marker='o', color=color, ls=ls, label=label)
        px = [pos[t] for t, _ in paper.get(omega, []) if t in pos]
        py = [v for t, v in paper.get(omega, []) if t in pos]
        ax.plot(px, py, 'kX', ms=9, ls='none', label='paper (text)')
        if fig_data.auto is not None:
            ax.axhline(float(fig_data.auto['sp_final']), color='tab:gray', ls='--', lw=1,
                       label='ours, autonomous')
        ax.axhline(PAPER_CLAIMS['auto_I'].value, color='k', ls=':', lw=0.8,
                   label='paper, autonomous')
        ax.set_xticks(range(len(fig_data.taus)), [f'{t:g}' for t in fig_data.taus])
        ax.set_xlabel('advisor τ (0.01 expert … 1 random)')
        ax.set_title(title, fontsize=10)
        ax.set_ylim(-3, 103)
    axes[0].set_ylabel('SP, % of sessions')
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='outside lower center', ncols=4, fontsize=7)
    fig.suptitle(f'CCRL, world I, limited view, Λ = {fig_data.lam:g} unless labelled',
                 fontsize=10)
    path = os.path.join(ctx.fig_dir, 'reproduction_fig34_I_limited.png')
    fig.savefig(path, dpi=90)
    return [os.path.relpath(path, ctx.doc_dir)]


# --- entry points ----------------------------------------------------------------------------

def build_report(main_dir: str, out: str, figures_dir: str | None = None, w1: float = 0.5,
                 alpha: float = ALPHA, command: str = '') -> str:
    """Write the report for the sweep in ``main_dir`` (and its extras) to ``out``."""
    main = load_sweep_data(main_dir, w1)
    extras: dict[str, SweepData] = {}
    missing = []
    for name in EXTRA_NAMES:
        path = os.path.join(main_dir, EXTRAS_DIR, name)
        if os.path.exists(os.path.join(path, 'sessions.parquet')):
            extras[name] = load_sweep_data(path, w1)
        else:
            missing.append(name)
    doc_dir = os.path.dirname(os.path.abspath(out))
    ctx = Context(main=main, extras=extras, missing=missing, alpha=alpha,
                  fig_dir=figures_dir, doc_dir=doc_dir,
                  command=command or f'python -m ccrl_ros.studies.reproduction {main_dir} '
                  f'--out {out}', figures=[], blocks=_our_blocks(main, alpha))
    ctx.figures = write_figures(ctx)
    lines: list[str] = []
    for section in SECTIONS:
        lines += section(ctx)
    text = '\n'.join(lines).rstrip('\n') + '\n'
    if os.path.exists(out):
        with open(out, encoding='utf-8') as fh:
            text = _keep_fit(fh.read(), text)
    os.makedirs(doc_dir, exist_ok=True)
    tmp = out + '.partial'
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(text)
    os.replace(tmp, out)
    return out
