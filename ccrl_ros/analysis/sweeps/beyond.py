"""docs/beyond.md's tables from the results of the beyond sweeps (config/sweeps/beyond_*.yaml).

Only reads: each section takes the :class:`Results` of its sweeps (``ccrl sweep`` output
directories) and scores their sessions; nothing here runs a session. Score is eq. (8) with
W1 = W2 = 0.5, normalised over the variants of one table block (one view and tau), as
:mod:`ccrl_ros.analysis.sweeps.measures` does. The runner that runs the sweeps and writes the
doc is :mod:`ccrl_ros.studies.beyond`; the sections and their criteria: ``docs/beyond.md``.
"""
from __future__ import annotations

import math
import string
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ccrl_ros.config import MethodConfig, SessionConfig
from ccrl_ros.core.world import load_world, optimal_q
from ccrl_ros.engine.sweep.store import read_results

TAUS = (0.01, 0.1, 0.3, 1.0)
VIEWS = ('full', 'limited')
SWEEPS = ('variants', 'models', 'teams', 'trust', 'importance', 'budget', 'trust_grid')
"""The beyond sweeps: config/sweeps/beyond_<name>.yaml, results in RESULTS/<name>."""

Cells = dict[tuple[str, Any], dict[str, float]]
"""(view, tau or 'improving') -> measures of one variant."""


class Results:
    """The sessions of one finished beyond sweep, by cell: (variant, view, advisor)."""

    def __init__(self, out_dir: str) -> None:
        frame, self.run = read_results(out_dir)
        sweep = self.run['sweep']
        self.sessions = int(sweep['sessions']) * int(sweep['replications'])
        self.episodes = int(sweep['episodes'])
        self.seed = int(sweep['seed'])
        self.seconds = float(self.run.get('run_seconds', 0.0))
        self.variants: list[dict[str, Any]] = list(sweep['variants'])
        self.teams = {a['label']: a['team'] for a in sweep.get('advisors', []) if 'team' in a}
        view = frame['view'].fillna('')
        advisor = frame['advisor'].where(frame['advisor'].notna(), frame['tau'].map(
            lambda t: '' if t != t else f'{t:g}'))
        rows: dict[tuple[str, str, str], list[int]] = {}
        for i, key in enumerate(zip(frame['variant'], view, advisor)):
            rows.setdefault(key, []).append(i)
        self.cells: dict[tuple[str, str, str], Any] = {
            key: frame.iloc[index] for key, index in rows.items()}

    def cell(self, variant: str, view: str = '', advisor: Any = '') -> Any:
        """The sessions (a DataFrame, in seed order) of one variant, view and advisor (a tau,
        an advisor label or a team); a variant without advisor (autonomous) ignores both."""
        key = (variant, view, advisor if isinstance(advisor, str) else f'{advisor:g}')
        if key not in self.cells and (variant, '', '') in self.cells:
            key = (variant, '', '')
        if key not in self.cells:
            raise KeyError(f'{self.run.get("source", "?")}: no sessions of {key}')
        return self.cells[key]

    def family(self, template: str) -> list[dict[str, Any]]:
        """The variants one entry of the sweep file (its label ``template``) expanded to."""
        return [v for v in self.variants if v['family'] == template]


def _col(d: Any, name: str) -> np.ndarray:
    return d[name].to_numpy()


def measure(d: Any) -> dict[str, float]:
    """SP %, HS, AR, sessions refused (%) and the median first refused episode."""
    rej = _col(d, 'rejected_at')
    return {'sp': 100.0 * float(np.mean(_col(d, 'sp'))), 'hs': float(np.mean(_col(d, 'hs'))),
            'ar': float(np.mean(_col(d, 'ar'))), 'rejected': 100.0 * float(np.mean(rej > 0)),
            'rejected_at': float(np.median(rej[rej > 0])) if np.any(rej > 0) else math.nan}


def trust_measure(d: Any) -> dict[str, float]:
    """:func:`measure` (without AR) plus 'taken': of the episodes after the first distrust in
    which the tests asked for advice, the % that ran guided (probes and re-accepted advice)."""
    m = measure(d)
    guided = int(_col(d, 'guided_after').sum())
    refused = int(_col(d, 'refused_after').sum())
    return {'sp': m['sp'], 'hs': m['hs'], 'rejected': m['rejected'],
            'rejected_at': m['rejected_at'],
            'taken': 100.0 * float(guided / (guided + refused)) if guided + refused else math.nan}


def budget_measure(d: Any, episodes: int) -> dict[str, float]:
    """SP and HS, 'hs_max' / 'hs_min' (the largest / smallest HS of one session),
    'last_advised' (% of sessions with a helped step in the last episode) and 'stopped_at'
    (the median over sessions with advice of the last episode with a helped step; nan: no
    session had advice)."""
    hs = _col(d, 'hs')
    last = _col(d, 'last_helped')
    return {'sp': 100.0 * float(np.mean(_col(d, 'sp'))), 'hs': float(np.mean(hs)),
            'hs_max': float(np.max(hs)), 'hs_min': float(np.min(hs)),
            'last_advised': 100.0 * float(np.mean(last == episodes)),
            'stopped_at': float(np.median(last[last > 0])) if np.any(last > 0) else math.nan}


def scores(rows: Mapping[Any, dict[str, float]]) -> None:
    """Add 'score' (eq. 8, W1 = W2 = 0.5, normalised over ``rows``) to every row."""
    sp = np.array([r['sp'] for r in rows.values()])
    hs = np.array([r['hs'] for r in rows.values()])
    nsp = (sp - sp.min()) / (sp.max() - sp.min()) if sp.max() > sp.min() else np.ones_like(sp)
    nhs = (hs.max() - hs) / (hs.max() - hs.min()) if hs.max() > hs.min() else np.ones_like(hs)
    for r, s in zip(rows.values(), 0.5 * nsp + 0.5 * nhs):
        r['score'] = float(s)


def _fmt_rej(r: dict[str, float]) -> str:
    if r['rejected'] == 0:
        return '0 %'
    return f"{r['rejected']:.0f} % (median ep. {r['rejected_at']:.0f})"


def _q_star() -> np.ndarray:
    """Q* of world I (the advisors' table), for the share of states the text quotes."""
    cfg = SessionConfig(world='I')
    return optimal_q(load_world(cfg.world).compile(cfg.env), cfg.advisor.gamma)


def _placeholder(template: str) -> str | None:
    """The first field a label template fills ('trust_a' of 'trust_a = {trust_a:g}')."""
    names = [f for _, f, _, _ in string.Formatter().parse(template) if f]
    return names[0] if names else None


def _default_mark(variant: Mapping[str, Any]) -> str:
    """' (default)' when the field its label varies has the MethodConfig default."""
    name = _placeholder(variant['family'])
    if name is None:
        return ''
    value = getattr(MethodConfig.from_mapping(variant['method']), name)
    return ' (default)' if value == getattr(MethodConfig(), name) else ''


# --- the variants table and the advisor models ---------------------------------------------

MODEL_VARIANTS = ('CCRL, count Ω=1', 'CCRL, no assessment', 'CCRL, trust', 'Mistake correcting')


def header_lines(variants: Results, command: str) -> list[str]:
    """The title, the generated mark with ``command`` and the autonomous learner's SP."""
    n = variants.sessions
    auto = measure(variants.cell('Autonomous', 'full'))
    return ['# Beyond the paper: trust, advisor models and action-advising baselines', '',
            f'Generated by `{command}` (numba engine, '
            'world I, β = 1.3, K = 5, Λ = 0.05, baselines with a budget of 300 advised steps, '
            f'importance thresholds 0.5). {n} sessions per row, the same seeds in every '
            'row (common random numbers). Score: eq. 8 with W1 = W2 = 0.5, normalised within '
            'each block (one view and τ). "Refused": sessions in which advice was refused '
            '(count: for good; trust: distrusted at least once), and the median first '
            'episode of that.', '',
            f"Autonomous learner: SP {auto['sp']:.1f} %.", '']


def variant_lines(variants: Results) -> list[str]:
    """One table per view and tau: every variant of beyond_variants.yaml but autonomous."""
    labels = [v['label'] for v in variants.variants if v['method']['method'] != 'autonomous']
    lines: list[str] = []
    for view in VIEWS:
        lines += [f'## {view.capitalize()} view', '']
        for tau in TAUS:
            rows = {label: measure(variants.cell(label, view, tau)) for label in labels}
            scores(rows)
            lines += [f'### τ = {tau:g}', '',
                      '| method | SP | HS | AR | refused | Score |', '|---|---|---|---|---|---|']
            for label, r in rows.items():
                lines.append(f"| {label} | {r['sp']:.1f} % | {r['hs']:.0f} | {r['ar']:.1f} "
                             f"| {_fmt_rej(r)} | {r['score']:.2f} |")
            lines.append('')
    return lines


def model_lines(models: Results) -> list[str]:
    """The advisor-models table (full view): every advisor setting x variant."""
    lines = ['## Advisor models (full view)', '',
             '| advisor | method | SP | HS | refused |', '|---|---|---|---|---|']
    for adv in models.run['sweep']['advisors']:
        for v in models.variants:
            r = measure(models.cell(v['label'], 'full', adv['label']))
            lines.append(f"| {adv['label']} | {v['label']} | {r['sp']:.1f} % | {r['hs']:.0f} "
                         f"| {_fmt_rej(r)} |")
    return lines + ['']


# --- several advisors ------------------------------------------------------------------------

def team_measure(d: Any, n_advisors: int, method: Mapping[str, Any]) -> dict[str, Any]:
    """SP, HS and per advisor: helped steps, sessions refused at the end (count) or
    distrusted (trust: at least once, median first episode, still at the end)."""
    out: dict[str, Any] = {'sp': 100.0 * float(np.mean(_col(d, 'sp'))),
                           'hs': float(np.mean(_col(d, 'hs'))),
                           'hs_by': [float(np.mean(_col(d, f'hs_a{k}')))
                                     for k in range(n_advisors)],
                           'refused_by': [100.0 * float(np.mean(_col(d, f'refused_a{k}')))
                                          for k in range(n_advisors)],
                           'rejected': 100.0 * float(np.mean(_col(d, 'rejected_at') > 0))}
    if method.get('assessment', 'count') == 'trust':
        first = [_col(d, f'distrusted_at_a{k}') for k in range(n_advisors)]
        out['distrusted_by'] = [100.0 * float(np.mean(f > 0)) for f in first]
        out['distrusted_at_by'] = [float(np.median(f[f > 0])) if np.any(f > 0) else math.nan
                                   for f in first]
        out['distrusted_end_by'] = [100.0 * float(np.mean(_col(d, f'refused_a{k}')))
                                    for k in range(n_advisors)]
    return out


def _distrust_cell(share: float, at: float, end: float) -> str:
    """'98 % (ep. 31; end 98 %)': sessions distrusted, median first episode, still at the end."""
    if share == 0:
        return '0 %'
    return f'{share:.0f} % (ep. {at:.0f}; end {end:.0f} %)'


def team_lines(teams: Results) -> list[str]:
    """The several-advisors table: every team x variant of beyond_teams.yaml."""
    lines = ['## Several advisors (world I, limited view for the expert)', '',
             'An expert (τ = 0.01) that sees the robot only inside the field of view, and a '
             'novice (τ = 1) that sees it everywhere, as `SessionConfig.advisors`; each alone '
             'for comparison. Per-advisor columns: helped steps, and the sessions in which '
             'that advisor ended refused (count: ML_i > Ω) or was distrusted at least once '
             '(trust: its posterior mean fell below the threshold; in brackets: the median first '
             'such episode, and the sessions in which it is still below after the last '
             'episode); "all refused": '
             'sessions in which every advisor was refused (count) or distrusted at the same '
             'time at least once (trust). Trust rows: the defaults (threshold 0.25, λ 0.9, '
             'probe every 10), and the setting of "Trust parameters" that keeps the expert '
             'and rejects the random advisor about as fast as Ω = 1 (threshold 0.45, λ 0.8, '
             'probe every 10, a = b = 1).', '',
             '| advisors | method | SP | HS | HS expert / novice | refused expert / novice '
             '| all refused |', '|---|---|---|---|---|---|---|']
    for tlabel, team in teams.teams.items():
        names = ['expert' if a['tau'] < 0.5 else 'novice' for a in team]
        for v in teams.variants:
            method = v['method']
            r = team_measure(teams.cell(v['label'], '', tlabel), len(team), method)
            hs = {n: x for n, x in zip(names, r['hs_by'])}
            ref = {n: x for n, x in zip(names, r['refused_by'])}
            counted = method.get('assessment', 'count') == 'count' and \
                not math.isinf(float(method.get('omega', 1.0)))

            def cell(d: dict[str, Any], fmt: str) -> str:
                return ' / '.join(fmt.format(*d[n]) if n in d else '–'
                                  for n in ('expert', 'novice'))
            if 'distrusted_by' in r:
                refusal = cell({n: (_distrust_cell(e, at, f),) for n, e, at, f in zip(
                    names, r['distrusted_by'], r['distrusted_at_by'],
                    r['distrusted_end_by'])}, '{}')
            elif counted:
                refusal = cell({n: (x,) for n, x in ref.items()}, '{:.0f} %')
            else:
                refusal = '–'
            lines.append(f"| {tlabel} | {v['label']} | {r['sp']:.1f} % | {r['hs']:.0f} "
                         f"| {cell({n: (x,) for n, x in hs.items()}, '{:.0f}')} "
                         f"| {refusal} | {r['rejected']:.0f} % |")
    return lines + ['']


# --- trust parameters ------------------------------------------------------------------------

TRUST_REFS = ('count Ω=1', 'no assessment')
"""The reference variants of beyond_trust.yaml."""
TRUST_AXES = ('trust_threshold', 'trust_a', 'trust_forget', 'trust_probe')
"""The trust parameters swept one at a time (the families 'NAME = {NAME:g}')."""
EXPERT_TAU = 0.01
RANDOM_TAU = 1.0
EXPERT_SP_TOL = 2.0
"""'Keeps SP': SP at τ = 0.01 at most this many points below no assessment."""
EXPERT_DISTRUST = 10.0
"""'Trusts the expert': distrusts the τ = 0.01 advisor in at most this % of the sessions."""
GRID_TOP = 8
"""Rows of the grid's best-settings table."""
RANDOM_REJECTED = 95.0
"""'Rejects as fast as Ω = 1': distrusts the τ = 1 advisor in at least this % of sessions ..."""
RANDOM_EPISODES = 10.0
"""... with a median first distrusted episode at most this many episodes after Ω = 1's."""


def trust_label(method: Mapping[str, Any]) -> str:
    """'thr 0.25, a=b 1, λ 0.9, probe 10' with the MethodConfig defaults filled in."""
    m = MethodConfig.from_mapping(method)
    return (f'thr {m.trust_threshold:g}, a=b {m.trust_a:g}, λ {m.trust_forget:g}, '
            f'probe {m.trust_probe}')


def trust_rows(results: Results, labels: Sequence[str], views: Sequence[str],
               taus: Sequence[float], improving: bool = False) -> dict[str, Cells]:
    """label -> (view, tau) -> :func:`trust_measure`; with ``improving`` also
    (view, 'improving')."""
    keys: list[Any] = list(taus) + (['improving'] if improving else [])
    return {label: {(view, key): trust_measure(results.cell(label, view, key))
                    for view in views for key in keys} for label in labels}


def meets(cells: Cells, refs: Mapping[str, Cells], view: str) -> dict[str, bool]:
    """The grid's criteria for one trust setting in one view: keeps_sp (SP with the expert at
    most EXPERT_SP_TOL points below no assessment), trusts_expert (distrusts the expert in at
    most EXPERT_DISTRUST % of the sessions), rejects_fast (distrusts the random advisor in at
    least RANDOM_REJECTED % of the sessions, median first distrust at most RANDOM_EPISODES
    after Ω = 1's first refused episode)."""
    expert = cells[(view, EXPERT_TAU)]
    random_ = cells[(view, RANDOM_TAU)]
    none = refs['no assessment'][(view, EXPERT_TAU)]
    omega1 = refs['count Ω=1'][(view, RANDOM_TAU)]
    fast = (random_['rejected'] >= RANDOM_REJECTED
            and random_['rejected_at'] <= omega1['rejected_at'] + RANDOM_EPISODES)
    return {'keeps_sp': bool(expert['sp'] >= none['sp'] - EXPERT_SP_TOL),
            'trusts_expert': bool(expert['rejected'] <= EXPERT_DISTRUST),
            'rejects_fast': bool(fast)}


def pareto(points: Mapping[str, tuple[float, ...]]) -> list[str]:
    """The labels of the points no other point dominates (every coordinate maximised; equal
    points all kept), in the order of ``points``."""
    def dominated(p: tuple[float, ...]) -> bool:
        return any(all(a >= b for a, b in zip(q, p)) and q != p for q in points.values())
    return [k for k, p in points.items() if not dominated(p)]


def _grid_order(cells: Cells, view: str) -> tuple:
    """Best first: expert SP, random advisor distrusted more often, sooner."""
    r = cells[(view, RANDOM_TAU)]
    at = r['rejected_at'] if r['rejected'] > 0 else math.inf
    return (-round(cells[(view, EXPERT_TAU)]['sp'], 6), -r['rejected'], at)


def _cell(r: dict[str, float], taken: bool = False) -> str:
    share = f"{r['rejected']:.1f}" if 0 < r['rejected'] < 1 else f"{r['rejected']:.0f}"
    text = f"{r['sp']:.1f} / {r['hs']:.0f} / {share} %"
    if r['rejected'] > 0:
        text += f" ({r['rejected_at']:.0f})"
    if taken:
        text += ' / ' + ('–' if math.isnan(r['taken']) else f"{r['taken']:.0f} %")
    return text


def _trust_table(rows: Mapping[str, Cells], view: str, taus: Sequence[float],
                 improving: bool = False) -> list[str]:
    head = '| setting | ' + ' | '.join(f'τ = {t:g}' for t in taus)
    rule = '|---|' + '---|' * len(taus)
    if improving:
        head += ' | improving τ 1→0.01'
        rule += '---|'
    out = [head + ' |', rule]
    for label, cells in rows.items():
        line = f'| {label} | ' + ' | '.join(
            _cell(cells[(view, t)], taken=improving and t == RANDOM_TAU) for t in taus)
        if improving:
            line += ' | ' + _cell(cells[(view, 'improving')], taken=True)
        out.append(line + ' |')
    return out + ['']


def _view_list(results: Results) -> tuple[str, ...]:
    return tuple(results.run['sweep']['views'])


def _tau_list(results: Results) -> tuple[float, ...]:
    sweep = results.run['sweep']
    if 'advisors' in sweep:
        return tuple(float(a['tau']) for a in sweep['advisors']
                     if a.get('model', 'softmax') == 'softmax' and 'tau' in a)
    return tuple(float(t) for t in sweep['tau'])


def trust_lines(trust: Results, grid_results: Results, alone: str) -> list[str]:
    """The 'Trust parameters' section: one parameter at a time (beyond_trust.yaml), then the
    grid's trade-off between keeping the expert and rejecting the random advisor
    (beyond_trust_grid.yaml). ``alone``: the command that rebuilds just this section."""
    views, taus = _view_list(trust), _tau_list(trust)
    d = MethodConfig()
    refs = trust_rows(trust, TRUST_REFS, views, taus, improving=True)
    n = trust.sessions
    lines = ['## Trust parameters', '',
             f'CCRL with the trust assessment, world I, {n} sessions per cell on the '
             'same seeds as every row above (common random numbers). Defaults: threshold '
             f'{d.trust_threshold:g}, prior a = b = {d.trust_a:g}, forgetting λ = '
             f'{d.trust_forget:g}, probe every {d.trust_probe} episodes. Cells: SP % / HS / '
             'sessions distrusted at least once (median first distrusted episode; for Ω = 1 '
             'the first refused one). In the one-at-a-time tables the τ = 1 column and the '
             'improving advisor (the degrading model run backwards, τ 1 → 0.01 over the '
             'session) add "taken": of the episodes after the first distrust in which the '
             'tests asked for advice, the % that ran guided (probes and re-accepted advice; '
             'Ω = 1: 0 %, refusal is final). An advisor that is re-accepted when it improves '
             'has a higher "taken" as improving than as τ = 1.', '']
    for view in views:
        lines += [f'### {view.capitalize()} view, one parameter at a time', '']
        for name in TRUST_AXES:
            family = trust.family(f'{name} = {{{name}:g}}')
            if not family:
                continue
            rows = {'count Ω=1 (reference)': refs['count Ω=1'],
                    'no assessment (reference)': refs['no assessment']}
            for v in family:
                rows[v['label'] + _default_mark(v)] = trust_rows(
                    trust, (v['label'],), (view,), taus, improving=True)[v['label']]
            lines += _trust_table(rows, view, taus, improving=True)
    lines += grid_lines(grid_results, refs, views, taus)
    lines += [f'(trust parameters: sweeps {trust.seconds + grid_results.seconds:.0f} s; '
              f'alone: `{alone}`)', '']
    return lines


def grid_lines(grid_results: Results, refs: Mapping[str, Cells], views: Sequence[str],
               taus: Sequence[float]) -> list[str]:
    """The grid: criteria counts, the trade-off curve, the best settings, both views."""
    variants = grid_results.variants
    methods = {trust_label(v['method']): v for v in variants}
    judged = tuple(t for t in taus if t in (EXPERT_TAU, RANDOM_TAU))
    rows = {k: trust_rows(grid_results, (v['label'],), views, judged)[v['label']]
            for k, v in methods.items()}
    rest = tuple(t for t in taus if t not in judged)

    def fill(labels: Sequence[str], view: str) -> None:
        """The other τ of the rows shown (the criteria need only the expert and random)."""
        for k in labels:
            for t in rest:
                if (view, t) not in rows[k]:
                    rows[k][(view, t)] = trust_measure(
                        grid_results.cell(methods[k]['label'], view, t))
    axes: dict[str, list[Any]] = {}
    for v in variants:
        for name in TRUST_AXES:
            value = v['method'][name]
            if value not in axes.setdefault(name, []):
                axes[name].append(value)
    lines = ['### The grid: keeping the expert against rejecting the random advisor', '',
             f'{len(methods)} settings: ' + '; '.join(
                 f"{n} ∈ {{{', '.join(f'{x:g}' for x in axes[n])}}}" for n in TRUST_AXES)
             + ' (trust_b = trust_a). Criteria, per view: **keeps SP**: SP with the expert '
             f'(τ = {EXPERT_TAU:g}) at most {EXPERT_SP_TOL:g} points below no assessment; '
             f'**trusts the expert**: distrusts it in at most {EXPERT_DISTRUST:g} % of the '
             f'sessions; **rejects as fast as Ω = 1**: distrusts the random advisor (τ = '
             f'{RANDOM_TAU:g}) in at least {RANDOM_REJECTED:g} % of the sessions, with a median '
             f"first distrusted episode at most {RANDOM_EPISODES:g} after Ω = 1's. Seen as a "
             'detector of poor advice, distrusting the expert is a false alarm and distrusting '
             'the random advisor a detection; the first table per view is the trade-off curve '
             '(the Pareto front of fewer sessions distrusting the expert against more '
             'distrusting the random advisor; of equal points the one with the best expert SP, '
             'then the earliest distrust), the second the best settings that meet the '
             'criteria.', '']
    for view in views:
        verdicts = {k: meets(cells, refs, view) for k, cells in rows.items()}
        count = {c: sum(v[c] for v in verdicts.values())
                 for c in ('keeps_sp', 'trusts_expert', 'rejects_fast')}
        sp_fast = [k for k, v in verdicts.items() if v['keeps_sp'] and v['rejects_fast']]
        strict = [k for k in sp_fast if verdicts[k]['trusts_expert']]
        best: dict[tuple[float, float], str] = {}
        for k in sorted(rows, key=lambda k: _grid_order(rows[k], view)):
            point = (-rows[k][(view, EXPERT_TAU)]['rejected'],
                     rows[k][(view, RANDOM_TAU)]['rejected'])
            best.setdefault(point, k)
        front = pareto({k: p for p, k in best.items()})
        front.sort(key=lambda k: (rows[k][(view, RANDOM_TAU)]['rejected'],
                                  -rows[k][(view, EXPERT_TAU)]['rejected']))
        refs_rows = {'count Ω=1 (reference)': refs['count Ω=1'],
                     'no assessment (reference)': refs['no assessment']}
        lines += [f'#### {view.capitalize()} view', '',
                  f"Of {len(rows)} settings: keeps SP {count['keeps_sp']}, trusts the expert "
                  f"{count['trusts_expert']}, rejects as fast as Ω = 1 "
                  f"{count['rejects_fast']}; keeps SP and rejects as fast: {len(sp_fast)}; "
                  f'all three: {len(strict)}.', '',
                  'Trade-off curve (✓: keeps SP and rejects as fast; ✓✓: all three):', '']
        mark = {k: ' ✓✓' if k in strict else ' ✓' if k in sp_fast else '' for k in rows}
        fill(front, view)
        lines += _trust_table({**refs_rows, **{k + mark[k]: rows[k] for k in front}}, view,
                              taus)
        top = sorted(strict or sp_fast, key=lambda k: _grid_order(rows[k], view))[:GRID_TOP]
        fill(top, view)
        if top:
            lines += [f'Best settings that keep SP and reject as fast ({len(strict or sp_fast)}'
                      + (', all of which also trust the expert' if strict else
                         ', none of which also trusts the expert')
                      + f'; the first {len(top)}, best expert SP first):', '']
            lines += _trust_table({**refs_rows, **{k + mark[k]: rows[k] for k in top}}, view,
                                  taus)
        else:
            lines += ['No setting keeps SP and rejects as fast.', '']
    return lines + _both_views(rows, refs, views, taus, fill)


def _both_views(rows: Mapping[str, Cells], refs: Mapping[str, Cells], views: Sequence[str],
                taus: Sequence[float], fill: Callable[[Sequence[str], str], None]
                ) -> list[str]:
    """The settings that keep SP and reject as fast as Ω = 1 in every view, fewest sessions
    distrusting the expert (in the worst view) first."""
    if len(views) < 2:
        return []
    ok = [k for k, cells in rows.items()
          if all(meets(cells, refs, v)['keeps_sp'] and meets(cells, refs, v)['rejects_fast']
                 for v in views)]

    def order(k: str) -> tuple:
        worst = max(rows[k][(v, EXPERT_TAU)]['rejected'] for v in views)
        return (worst,) + tuple(x for v in views for x in _grid_order(rows[k], v))
    top = sorted(ok, key=order)[:GRID_TOP]
    lines = ['#### Both views', '',
             f'Settings that keep SP and reject as fast as Ω = 1 in both views: {len(ok)} of '
             f'{len(rows)}' + (f'; the first {len(top)}, fewest sessions distrusting the expert '
                               '(worst view) first:' if top else '.'), '']
    if not top:
        return lines
    lines += ['| setting | view | ' + ' | '.join(f'τ = {t:g}' for t in taus) + ' |',
              '|---|---|' + '---|' * len(taus)]
    labelled = [(f'{name} (reference)', refs[name]) for name in TRUST_REFS]
    for view in views:
        fill(top, view)
    for label, cells in labelled + [(k, rows[k]) for k in top]:
        for view in views:
            lines.append(f'| {label} | {view} | '
                         + ' | '.join(_cell(cells[(view, t)]) for t in taus) + ' |')
    return lines + ['']


# --- baseline importance thresholds ----------------------------------------------------------

def importance_lines(importance: Results) -> list[str]:
    """The 'Baseline importance thresholds' section: SP / HS per view and τ."""
    views, taus = _view_list(importance), _tau_list(importance)
    d = MethodConfig()
    labels = {v['label'] + _default_mark(v): v['label'] for v in importance.variants}
    q_star = _q_star()
    width = q_star.max(axis=1) - q_star.min(axis=1)
    shares = ', '.join(f'{100.0 * float(np.mean(width > v)):.0f} % above {v:g}'
                       for v in (0.1, 0.25, 0.5, 1.0))
    lines = ['## Baseline importance thresholds', '',
             'The teacher-importance threshold (max Q* - min Q*) of importance advising and '
             "mistake correcting, and the student-importance threshold (the learner's own Q "
             f'range) of ask important; budget {d.budget}, {importance.sessions} sessions per '
             f"cell on the same seeds. World I's states have a Q* range {shares}. Cells: SP % "
             '/ HS.', '']
    for view in views:
        rows = {shown: {t: measure(importance.cell(label, view, t)) for t in taus}
                for shown, label in labels.items()}
        lines += [f'### {view.capitalize()} view', '',
                  '| method | ' + ' | '.join(f'τ = {t:g}' for t in taus) + ' |',
                  '|---|' + '---|' * len(taus)]
        for label, cells in rows.items():
            lines.append(f'| {label} | ' + ' | '.join(
                f"{cells[t]['sp']:.1f} / {cells[t]['hs']:.0f}" for t in taus) + ' |')
        lines.append('')
    lines += [f'(importance thresholds: sweep {importance.seconds:.0f} s)', '']
    return lines


# --- baseline budget -------------------------------------------------------------------------

BUDGET_REFS = ('CCRL, no assessment', 'CCRL, count Ω=1')
"""The CCRL references of beyond_budget.yaml (no budget)."""
BUDGET_SUFFIX = ', budget {budget}'
"""The end of the label templates of the budgeted families ('Early advising, budget
{budget}'); the method's name in the tables is what comes before it."""
LATE_SHARE = 0.8
"""Budget cells are marked when advice stopped after this share of the episodes."""


def budget_mark(r: dict[str, float], episodes: int) -> str:
    """'†': the last episode was advised in at least half of the sessions (the budget lasted;
    SP, the last episode's path, then judges mostly the advisor's moves); '‡': otherwise,
    advice stopped after LATE_SHARE of the episodes (median), so the learner had few episodes
    of its own before SP is taken; '' else."""
    if r['last_advised'] >= 50.0:
        return '†'
    if not math.isnan(r['stopped_at']) and r['stopped_at'] > LATE_SHARE * episodes:
        return '‡'
    return ''


def budget_families(budget: Results) -> dict[str, list[dict[str, Any]]]:
    """method name -> its variants (one per budget), in file order."""
    out: dict[str, list[dict[str, Any]]] = {}
    for v in budget.variants:
        if v['family'].endswith(BUDGET_SUFFIX):
            out.setdefault(v['family'][:-len(BUDGET_SUFFIX)], []).append(v)
    return out


def budget_rows(budget: Results
                ) -> dict[tuple[str, float], dict[tuple[str, int | None], dict[str, float]]]:
    """(view, tau) -> (label, budget) -> measures with 'score' (eq. 8 normalised over the
    block); the CCRL references have budget None. Raises RuntimeError if a session's HS
    exceeds its budget."""
    families = budget_families(budget)
    out: dict[tuple[str, float], dict[tuple[str, int | None], dict[str, float]]] = {}
    for view in _view_list(budget):
        for tau in _tau_list(budget):
            block: dict[tuple[str, int | None], dict[str, float]] = {}
            for ref in BUDGET_REFS:
                block[(ref, None)] = budget_measure(budget.cell(ref, view, tau),
                                                    budget.episodes)
            for label, family in families.items():
                for v in family:
                    b = int(v['method']['budget'])
                    r = budget_measure(budget.cell(v['label'], view, tau), budget.episodes)
                    if r['hs_max'] > b:
                        raise RuntimeError(f'budget_rows: {label}, budget {b}, {view} view, '
                                           f'tau {tau:g}: a session has HS {r["hs_max"]:.0f}')
                    block[(label, b)] = r
            scores(block)
            out[(view, tau)] = block
    return out


def first_reaching(block: Mapping[tuple[str, int | None], dict[str, float]], label: str,
                   budgets: Sequence[int], ref: str = BUDGET_REFS[0]) -> int | None:
    """The smallest budget at which ``label``'s SP is at least ``ref``'s (None: none)."""
    target = round(block[(ref, None)]['sp'], 6)
    for b in budgets:
        if round(block[(label, b)]['sp'], 6) >= target:
            return b
    return None


def budget_lines(budget: Results, alone: str) -> list[str]:
    """The 'Baseline budget' section: SP / HS / Score per budget, one table per view and tau."""
    views, taus = _view_list(budget), _tau_list(budget)
    families = budget_families(budget)
    budgets = [int(v['method']['budget']) for v in next(iter(families.values()))]
    episodes = budget.episodes
    rows = budget_rows(budget)
    auto = {view: measure(budget.cell('Autonomous', view))['sp'] for view in views}
    negative = 100.0 * float(np.mean(_q_star().max(axis=1) < 0))
    lines = ['## Baseline budget', '',
             'The five budgeted baselines with budgets of '
             + ', '.join(str(b) for b in budgets) + ' advised steps per session (every other '
             f'table: {MethodConfig().budget}), {budget.sessions} sessions per cell on the same '
             'seeds as every row above. Thresholds: the values "Baseline importance thresholds" '
             'found best with the expert, not the 0.5 defaults: teacher importance 0.25 for '
             'importance advising and mistake correcting (the largest value with 100 % SP at '
             'τ = 0.01 in both views; 0 would be early advising), student importance 0.05 for '
             'ask important (likewise), Ψ = 1 for ask uncertain. Budget 0 is the autonomous '
             'learner (SP ' + ' / '.join(f'{auto[v]:.1f} %' for v in views) + ' in the '
             + ' / '.join(views) + ' view). Cells: SP % / HS / Score (eq. 8, W1 = W2 = 0.5, '
             'normalised over every cell of the table, CCRL included). CCRL has no budget; its '
             'rows are the reference. "≥ CCRL from": the smallest budget listed at which the '
             "baseline's SP is at least that of CCRL without assessment (Ω = ∞). No session "
             'of any cell spent more than its budget (checked). A mean HS below the budget: '
             'in some sessions the budget was not spent (the method stopped asking, or the '
             "session ended). SP is the last episode's path, so two marks: **†** the last "
             'episode was advised in at least half of the sessions (the budget lasted to the '
             "end: SP judges mostly the advisor's own moves); **‡** otherwise, advice stopped "
             f'after episode {LATE_SHARE * episodes:g} (median over the sessions), leaving the '
             'learner few episodes of its own before SP is taken (a learner that has mostly '
             'followed advice has not tried the other moves, whose Q is still the initial 0, '
             'above what it learned for the advised ones wherever Q* < 0: even the best '
             f"move's Q* is below 0 in {negative:.0f} % of world I's states; so its first own "
             'episodes explore).', '']
    head = ('| method | no budget | ' + ' | '.join(str(b) for b in budgets)
            + ' | ≥ CCRL from |')
    rule = '|---|---|' + '---|' * len(budgets) + '---|'

    def cell(r: dict[str, float]) -> str:
        return f"{r['sp']:.1f} / {r['hs']:.0f} / {r['score']:.2f}{budget_mark(r, episodes)}"
    for view in views:
        for tau in taus:
            block = rows[(view, tau)]
            lines += [f'### {view.capitalize()} view, τ = {tau:g}', '', head, rule]
            for ref in BUDGET_REFS:
                label = ref.replace('no assessment', 'no assessment (Ω=∞)')
                lines.append(f'| {label} | {cell(block[(ref, None)])} | '
                             + ' | '.join('' for _ in budgets) + ' | |')
            for label in families:
                first = first_reaching(block, label, budgets)
                lines.append(f'| {label} | | '
                             + ' | '.join(cell(block[(label, b)]) for b in budgets)
                             + f" | {'–' if first is None else first} |")
            lines.append('')
    lines += [f'(baseline budget: sweep {budget.seconds:.0f} s; alone: `{alone}`)', '']
    return lines


# --- the doc ---------------------------------------------------------------------------------

GENERATED_MARK = 'Generated by `python -m ccrl_ros.cli.beyond'
"""The first line of the generated part; what comes before it in the doc is written by hand."""
BOTTOM_MARK = '(all tables generated in'
"""The last line of a full build: its time and command line."""


def _sections(lines: list[str]) -> list[tuple[str, list[str]]]:
    """Split lines at the '## ' headings: (heading, its lines), the first heading '' for the
    lines before any heading."""
    out: list[tuple[str, list[str]]] = [('', [])]
    for line in lines:
        if line.startswith('## '):
            out.append((line, []))
        out[-1][1].append(line)
    return out


def splice(old: str, new: str) -> str:
    """The doc ``old`` updated with the generated ``new``.

    A full build (``new`` holds GENERATED_MARK) replaces everything from the mark on and keeps
    the hand-written text before it (the generated title is dropped when there is one). A
    partial build (only '## ' sections) replaces those sections in place, or inserts them
    before the bottom line when ``old`` lacks them."""
    if not old.strip():
        return new
    old_lines = old.split('\n')
    new_lines = new.split('\n')
    marks = [i for i, line in enumerate(new_lines) if line.startswith(GENERATED_MARK)]
    if marks:
        head = [i for i, line in enumerate(old_lines) if line.startswith(GENERATED_MARK)]
        if not head:
            return new
        return '\n'.join(old_lines[:head[0]] + new_lines[marks[0]:])
    bottom = [line for line in old_lines if line.startswith(BOTTOM_MARK)]
    body = [line for line in old_lines if not line.startswith(BOTTOM_MARK)]
    sections = _sections(body)
    for heading, part in _sections(new_lines)[1:]:
        for k, (h, _) in enumerate(sections):
            if h == heading:
                sections[k] = (heading, part)
                break
        else:
            last = sections[-1][1]
            while len(last) > 1 and last[-1] == '' and last[-2] == '':
                last.pop()
            if last and last[-1] != '':
                last.append('')
            sections.append((heading, part))
    lines = [line for _, part in sections for line in part]
    if bottom:
        while lines and lines[-1] == '':
            lines.pop()
        lines += [''] + bottom + ['']
    return '\n'.join(lines)


__all__ = ['Results', 'measure', 'trust_measure', 'budget_measure', 'team_measure', 'scores',
           'header_lines', 'variant_lines', 'model_lines', 'team_lines', 'trust_lines',
           'grid_lines', 'trust_rows', 'trust_label', 'meets', 'pareto', 'importance_lines',
           'budget_rows', 'budget_lines', 'budget_mark', 'first_reaching', 'splice',
           'GENERATED_MARK', 'BOTTOM_MARK', 'SWEEPS']
