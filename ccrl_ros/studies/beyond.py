"""docs/beyond.md from real runs: trust, advisor models, baselines and several advisors.

    python -m ccrl_ros.studies.beyond --out docs/beyond.md [--sessions 200] [--episodes 200]
        [--teams-only | --trust-only | --importance-only | --budget-only]

Every variant runs on the same session seeds (common random numbers) in world I at the paper's
beta, both views, with the numba engine. Score is eq. (8) with W1 = W2 = 0.5, normalised over
the variants of one table row block (one view and tau), as ccrl_ros.analysis.measures does.

The trust-parameter section sweeps the trust fields one at a time and over a grid, judging each
setting on the expert (tau 0.01) and the random advisor (tau 1) against Omega = 1 and no
assessment (:func:`meets`, :func:`pareto`); the importance section sweeps the baselines'
thresholds, the budget section their advice budget (:func:`budget_rows`). ``--out`` keeps the
hand-written text above the generated part, and a ``--*-only`` build replaces just its own
section in place (:func:`splice`).
"""
from __future__ import annotations

import argparse
import math
import time
from typing import Any, Mapping

import numpy as np

from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_REJECTED, Supervisor
from ccrl_ros.engine.batch import WorldCache, run_batch
from ccrl_ros.engine.sweep import session_measures

TAUS = (0.01, 0.1, 0.3, 1.0)
VIEWS = ('full', 'limited')

VARIANTS: dict[str, dict[str, Any]] = {
    'CCRL, count Ω=1': {'method': 'ccrl', 'omega': 1.0},
    'CCRL, no assessment': {'method': 'ccrl', 'omega': math.inf},
    'CCRL, trust': {'method': 'ccrl', 'omega': math.inf, 'assessment': 'trust'},
    'CCRL, trust, no probes': {'method': 'ccrl', 'omega': math.inf, 'assessment': 'trust',
                               'trust_probe': 0},
    'Combined, count Ω=1': {'method': 'combined', 'omega': 1.0, 'psi': 1.0},
    'Combined, trust': {'method': 'combined', 'omega': math.inf, 'psi': 1.0,
                        'assessment': 'trust'},
    'IA (Ψ=1)': {'method': 'ia', 'psi': 1.0},
    'Early advising': {'method': 'early'},
    'Importance advising': {'method': 'importance'},
    'Mistake correcting': {'method': 'mistake'},
    'Ask uncertain (Ψ=1)': {'method': 'ask_uncertain', 'psi': 1.0},
    'Ask important': {'method': 'ask_important'},
}
"""Label -> MethodConfig fields (budget 300 for the baselines, the MethodConfig default)."""

MODELS: dict[str, dict[str, Any]] = {
    'softmax τ=0.01 (paper expert)': {'model': 'softmax', 'tau': 0.01},
    'reliable ρ=0.8': {'model': 'reliable', 'rho': 0.8},
    'reliable ρ=0.5': {'model': 'reliable', 'rho': 0.5},
    'degrading τ 0.01→1': {'model': 'degrading', 'tau': 0.01, 'tau_end': 1.0},
    'adversarial ρ=0.5': {'model': 'adversarial', 'rho': 0.5, 'tau': 0.01},
}
MODEL_VARIANTS = ('CCRL, count Ω=1', 'CCRL, no assessment', 'CCRL, trust', 'Mistake correcting')

EXPERT_IN_VIEW = {'tau': 0.01, 'view': 'limited'}
NOVICE = {'tau': 1.0, 'view': 'full'}
TEAMS: dict[str, tuple[dict[str, Any], ...]] = {
    'expert (in view) + novice (everywhere)': (EXPERT_IN_VIEW, NOVICE),
    'expert (in view) alone': (EXPERT_IN_VIEW,),
    'novice (everywhere) alone': (NOVICE,),
}
"""Several advisors (SessionConfig.advisors): label -> advisors, in index order."""
TEAM_VARIANTS = ('CCRL, count Ω=1', 'CCRL, no assessment', 'CCRL, trust', 'Combined, count Ω=1')
TEAM_OMEGA5 = {'method': 'ccrl', 'omega': 5.0}
TEAM_TUNED_TRUST = {'trust_threshold': 0.45, 'trust_forget': 0.8, 'trust_probe': 10}
"""The trust setting of the trust-parameter section that keeps the expert and rejects the
random advisor about as fast as Omega = 1 (one advisor); the prior stays a = b = 1."""
TEAM_TUNED_LABEL = 'CCRL, trust thr 0.45, λ 0.8, probe 10'


def _configs(method: dict[str, Any], advisor: dict[str, Any], view: str, sessions: int,
             episodes: int, seed: int) -> list[SessionConfig]:
    m = MethodConfig(**method)
    a = AdvisorConfig(view=view, **advisor)
    return [SessionConfig(world='I', episodes=episodes, method=m, advisor=a,
                          seed=rng.session_seed(seed, 0, i)) for i in range(sessions)]


def _team_configs(method: dict[str, Any], team: tuple[dict[str, Any], ...], sessions: int,
                  episodes: int, seed: int) -> list[SessionConfig]:
    m = MethodConfig(**method)
    advisors = tuple(AdvisorConfig(**a) for a in team)
    return [SessionConfig(world='I', episodes=episodes, method=m, advisors=advisors,
                          seed=rng.session_seed(seed, 0, i)) for i in range(sessions)]


def trust_replay(res: Any, cache: WorldCache) -> tuple[np.ndarray, np.ndarray]:
    """Per session and advisor under the trust assessment: the first episode before which its
    posterior mean was below trust_threshold (int [B, A], 0: never), and whether it is below it
    after the last episode (bool [B, A]).

    The batch keeps no per-advisor posteriors, so each session's Supervisor is run again on
    its recorded episodes (steps, reached, helped_by): its rules are deterministic given them.
    The replayed modes are checked against the recorded ones."""
    assert res.helped_by is not None
    b, n_ep = res.steps.shape
    width = res.helped_by.shape[2]
    first = np.zeros((b, width), dtype=np.int32)
    end = np.zeros((b, width), dtype=bool)
    for i, cfg in enumerate(res.configs):
        n_adv = len(cfg.advisor_list)
        sup = Supervisor(cfg.method, cache.transitions(cfg).max_steps, n_advisors=n_adv)
        for j in range(n_ep):
            for k in range(n_adv):
                if not first[i, k] and sup.refused(k):
                    first[i, k] = j + 1
            decision = sup.decide()
            if decision.mode != res.mode[i, j]:
                raise RuntimeError(f'trust_replay: session {i} episode {j + 1}: mode '
                                   f'{decision.mode}, recorded {res.mode[i, j]}')
            sup.record(int(res.steps[i, j]), bool(res.reached[i, j]), int(res.helped[i, j]),
                       [int(x) for x in res.helped_by[i, j, :n_adv]])
        for k in range(n_adv):
            end[i, k] = sup.refused(k)
    return first, end


def _team_measure(configs: list[SessionConfig], cache: WorldCache) -> dict[str, Any]:
    res = run_batch(configs, engine='numba', cache=cache)
    m = session_measures(res)
    assert res.helped_by is not None and res.advisor_ml is not None
    omega = configs[0].method.omega
    hs_by = res.helped_by.sum(axis=1).mean(axis=0)
    refused = 100.0 * (res.advisor_ml > omega).mean(axis=0)
    out = {'sp': 100.0 * float(np.mean(m['sp'])), 'hs': float(np.mean(m['hs'])),
           'hs_by': [float(x) for x in hs_by], 'refused_by': [float(x) for x in refused],
           'rejected': 100.0 * float(np.mean(res.rejected_at > 0))}
    if configs[0].method.assessment == 'trust':
        first, end = trust_replay(res, cache)
        out['distrusted_by'] = [100.0 * float(x) for x in (first > 0).mean(axis=0)]
        out['distrusted_at_by'] = [float(np.median(f[f > 0])) if np.any(f > 0) else math.nan
                                   for f in first.T]
        out['distrusted_end_by'] = [100.0 * float(x) for x in end.mean(axis=0)]
    return out


def _distrust_cell(share: float, at: float, end: float) -> str:
    """'98 % (ep. 31; end 98 %)': sessions distrusted, median first episode, still at the end."""
    if share == 0:
        return '0 %'
    return f'{share:.0f} % (ep. {at:.0f}; end {end:.0f} %)'


def _team_lines(sessions: int, episodes: int, seed: int, cache: WorldCache) -> list[str]:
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
    variants = [(v, VARIANTS[v]) for v in TEAM_VARIANTS] + [
        ('CCRL, count Ω=5', TEAM_OMEGA5), (TEAM_TUNED_LABEL, trust_method(**TEAM_TUNED_TRUST))]
    for tlabel, team in TEAMS.items():
        for vlabel, method in variants:
            r = _team_measure(_team_configs(method, team, sessions, episodes, seed), cache)
            names = [('expert' if a is EXPERT_IN_VIEW else 'novice') for a in team]
            hs = {n: v for n, v in zip(names, r['hs_by'])}
            ref = {n: v for n, v in zip(names, r['refused_by'])}
            counted = method.get('assessment', 'count') == 'count' and \
                not math.isinf(method.get('omega', 1.0))

            def cell(d: dict[str, Any], fmt: str) -> str:
                return ' / '.join(fmt.format(*d[n]) if n in d else '–'
                                  for n in ('expert', 'novice'))
            if 'distrusted_by' in r:
                refusal = cell({n: (_distrust_cell(e, at, f),) for n, e, at, f in zip(
                    names, r['distrusted_by'], r['distrusted_at_by'],
                    r['distrusted_end_by'])}, '{}')
            elif counted:
                refusal = cell({n: (v,) for n, v in ref.items()}, '{:.0f} %')
            else:
                refusal = '–'
            lines.append(f"| {tlabel} | {vlabel} | {r['sp']:.1f} % | {r['hs']:.0f} "
                         f"| {cell({n: (v,) for n, v in hs.items()}, '{:.0f}')} "
                         f"| {refusal} | {r['rejected']:.0f} % |")
    return lines + ['']


def _measure(configs: list[SessionConfig], cache: WorldCache) -> dict[str, float]:
    res = run_batch(configs, engine='numba', cache=cache)
    m = session_measures(res)
    rej = res.rejected_at
    return {'sp': 100.0 * float(np.mean(m['sp'])), 'hs': float(np.mean(m['hs'])),
            'ar': float(np.mean(m['ar'])), 'rejected': 100.0 * float(np.mean(rej > 0)),
            'rejected_at': float(np.median(rej[rej > 0])) if np.any(rej > 0) else math.nan}


def _scores(rows: dict[Any, dict[str, float]]) -> None:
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


# --- trust parameters ------------------------------------------------------------------------

TRUST_TAUS = (0.01, 0.1, 0.3, 1.0)
"""Advisor skills of the trust-parameter tables (0.01: the paper's expert; 1: random)."""
TRUST_FIELDS = ('trust_threshold', 'trust_a', 'trust_forget', 'trust_probe')
"""The trust parameters swept (the prior is symmetric: trust_b = trust_a)."""
TRUST_AXES: dict[str, tuple[float, ...]] = {
    'trust_threshold': (0.0, 0.1, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.75, 1.0),
    'trust_a': (0.1, 0.25, 0.5, 1.0, 2.0, 4.0),
    'trust_forget': (0.5, 0.7, 0.8, 0.9, 0.95, 1.0),
    'trust_probe': (0, 3, 5, 10, 20, 50),
}
"""One parameter at a time, the others at the MethodConfig defaults."""
TRUST_GRID: dict[str, tuple[float, ...]] = {
    'trust_threshold': (0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6),
    'trust_a': (0.25, 0.5, 1.0, 2.0, 4.0),
    'trust_forget': (0.5, 0.7, 0.8, 0.9, 0.95, 1.0),
    'trust_probe': (0, 10),
}
"""The full grid searched for a setting that keeps the expert and rejects the random advisor."""
TRUST_REFS: dict[str, dict[str, Any]] = {
    'count Ω=1': VARIANTS['CCRL, count Ω=1'],
    'no assessment': VARIANTS['CCRL, no assessment'],
}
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
IMPROVING = {'model': 'degrading', 'tau': 1.0, 'tau_end': 0.01}
"""An advisor that improves (the degrading model run backwards: τ 1 → 0.01 over the session),
for the re-acceptance column."""


def trust_method(**fields: float) -> dict[str, Any]:
    """MethodConfig fields of CCRL with the trust assessment; ``trust_a`` also sets trust_b."""
    unknown = set(fields) - set(TRUST_FIELDS)
    if unknown:
        raise ValueError(f'trust_method: unknown fields {sorted(unknown)}, allowed '
                         + ', '.join(TRUST_FIELDS))
    method: dict[str, Any] = dict(VARIANTS['CCRL, trust'])
    method.update(fields)
    if 'trust_a' in fields:
        method['trust_b'] = fields['trust_a']
    return method


def trust_label(method: dict[str, Any]) -> str:
    """'thr 0.25, a=b 1, λ 0.9, probe 10' with the MethodConfig defaults filled in."""
    m = MethodConfig(**method)
    return (f'thr {m.trust_threshold:g}, a=b {m.trust_a:g}, λ {m.trust_forget:g}, '
            f'probe {m.trust_probe}')


def _trust_measure(configs: list[SessionConfig], cache: WorldCache) -> dict[str, float]:
    """_measure plus 'taken': of the episodes after the first distrust in which the tests
    asked for advice, the % that ran guided (probes and re-accepted advice)."""
    res = run_batch(configs, engine='numba', cache=cache)
    m = session_measures(res)
    rej = res.rejected_at
    n_ep = res.mode.shape[1]
    after = np.arange(1, n_ep + 1)[None, :] > rej[:, None]
    after &= (rej > 0)[:, None]
    guided = ((res.mode == MODE_GUIDED) & after).sum()
    refused = ((res.mode == MODE_REJECTED) & after).sum()
    return {'sp': 100.0 * float(np.mean(m['sp'])), 'hs': float(np.mean(m['hs'])),
            'rejected': 100.0 * float(np.mean(rej > 0)),
            'rejected_at': float(np.median(rej[rej > 0])) if np.any(rej > 0) else math.nan,
            'taken': 100.0 * float(guided / (guided + refused)) if guided + refused else math.nan}


def trust_rows(methods: dict[str, dict[str, Any]], views: tuple[str, ...],
               taus: tuple[float, ...], sessions: int, episodes: int, seed: int,
               cache: WorldCache, improving: bool = False
               ) -> dict[str, dict[tuple[str, Any], dict[str, float]]]:
    """label -> (view, tau) -> measures, every cell on the same session seeds; with
    ``improving`` also (view, 'improving') for the IMPROVING advisor."""
    advisors: list[tuple[Any, dict[str, Any]]] = [(t, {'tau': t}) for t in taus]
    if improving:
        advisors.append(('improving', IMPROVING))
    return {label: {(view, key): _trust_measure(
        _configs(method, adv, view, sessions, episodes, seed), cache)
        for view in views for key, adv in advisors} for label, method in methods.items()}


def meets(cells: dict[tuple[str, Any], dict[str, float]],
          refs: dict[str, dict[tuple[str, Any], dict[str, float]]], view: str) -> dict[str, bool]:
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


def _grid_order(cells: dict[tuple[str, Any], dict[str, float]], view: str) -> tuple:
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


def _trust_table(rows: dict[str, dict[tuple[str, Any], dict[str, float]]], view: str,
                 taus: tuple[float, ...], improving: bool = False) -> list[str]:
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


def trust_lines(sessions: int, episodes: int, seed: int, cache: WorldCache,
                views: tuple[str, ...] = VIEWS, taus: tuple[float, ...] = TRUST_TAUS,
                axes: dict[str, tuple[float, ...]] | None = None,
                grid: dict[str, tuple[float, ...]] | None = None) -> list[str]:
    """The 'Trust parameters' section: one parameter at a time, then the full grid's
    trade-off between keeping the expert and rejecting the random advisor."""
    axes = TRUST_AXES if axes is None else axes
    grid = TRUST_GRID if grid is None else grid
    t0 = time.time()
    d = MethodConfig()
    refs = trust_rows(TRUST_REFS, views, taus, sessions, episodes, seed, cache, improving=True)
    lines = ['## Trust parameters', '',
             f'CCRL with the trust assessment, world I, {sessions} sessions per cell on the '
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
        for name, values in axes.items():
            rows = {'count Ω=1 (reference)': refs['count Ω=1'],
                    'no assessment (reference)': refs['no assessment']}
            methods = {f'{name} = {v:g}' + (' (default)' if v == getattr(d, name) else ''):
                       trust_method(**{name: v}) for v in values}
            rows.update(trust_rows(methods, (view,), taus, sessions, episodes, seed, cache,
                                   improving=True))
            lines += _trust_table(rows, view, taus, improving=True)
    names = list(grid)
    combos = [dict(zip(names, vals)) for vals in _product([grid[n] for n in names])]
    methods = {trust_label(trust_method(**c)): trust_method(**c) for c in combos}
    judged = tuple(t for t in taus if t in (EXPERT_TAU, RANDOM_TAU))
    rows = trust_rows(methods, views, judged, sessions, episodes, seed, cache)
    rest = tuple(t for t in taus if t not in judged)

    def fill(labels: list[str], view: str) -> None:
        """The other τ of the rows shown (the criteria need only the expert and random)."""
        for k in labels:
            for t in rest:
                if (view, t) not in rows[k]:
                    rows[k].update(trust_rows({k: methods[k]}, (view,), (t,), sessions,
                                              episodes, seed, cache)[k])
    lines += ['### The grid: keeping the expert against rejecting the random advisor', '',
              f'{len(methods)} settings: ' + '; '.join(
                  f"{n} ∈ {{{', '.join(f'{v:g}' for v in grid[n])}}}" for n in names)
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
    lines += _both_views(rows, refs, views, taus, fill)
    lines += [f'(trust parameters generated in {time.time() - t0:.0f} s; alone: `python -m '
              f'ccrl_ros.studies.beyond --trust-only --out docs/beyond.md --sessions {sessions} '
              f'--episodes {episodes} --seed {seed}`)', '']
    return lines


def _both_views(rows: dict[str, dict[tuple[str, Any], dict[str, float]]],
                refs: dict[str, dict[tuple[str, Any], dict[str, float]]],
                views: tuple[str, ...], taus: tuple[float, ...], fill: Any) -> list[str]:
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


def _product(axes: list[tuple[float, ...]]) -> list[tuple[float, ...]]:
    out: list[tuple[float, ...]] = [()]
    for values in axes:
        out = [p + (v,) for p in out for v in values]
    return out


# --- baseline importance thresholds ----------------------------------------------------------

IMPORTANCE_SWEEP: dict[str, tuple[str, str, tuple[float, ...]]] = {
    'Importance advising': ('importance', 'importance', (0.0, 0.1, 0.15, 0.25, 0.5, 1.0)),
    'Mistake correcting': ('mistake', 'importance', (0.0, 0.1, 0.15, 0.25, 0.5, 1.0)),
    'Ask important': ('ask_important', 'student_importance',
                      (0.0, 0.05, 0.1, 0.25, 0.5, 1.0)),
}
"""label -> (method, threshold field, values); budget 300, the rest at the defaults."""
IMPORTANCE_REFS = ('CCRL, no assessment', 'Early advising', 'Ask uncertain (Ψ=1)')


def importance_lines(sessions: int, episodes: int, seed: int, cache: WorldCache,
                     views: tuple[str, ...] = VIEWS, taus: tuple[float, ...] = TAUS,
                     sweep: dict[str, tuple[str, str, tuple[float, ...]]] | None = None
                     ) -> list[str]:
    """The 'Baseline importance thresholds' section: SP / HS per view and τ."""
    sweep = IMPORTANCE_SWEEP if sweep is None else sweep
    t0 = time.time()
    d = MethodConfig()
    methods: dict[str, dict[str, Any]] = {f'{r} (reference)': VARIANTS[r]
                                          for r in IMPORTANCE_REFS}
    for label, (method, name, values) in sweep.items():
        for v in values:
            methods[f'{label}, {name} = {v:g}'
                    + (' (default)' if v == getattr(d, name) else '')] = \
                {'method': method, name: v}
    q_star = cache.q_star(SessionConfig(world='I'))
    width = q_star.max(axis=1) - q_star.min(axis=1)
    shares = ', '.join(f'{100.0 * float(np.mean(width > v)):.0f} % above {v:g}'
                       for v in (0.1, 0.25, 0.5, 1.0))
    lines = ['## Baseline importance thresholds', '',
             'The teacher-importance threshold (max Q* - min Q*) of importance advising and '
             "mistake correcting, and the student-importance threshold (the learner's own Q "
             f'range) of ask important; budget {d.budget}, {sessions} sessions per cell on the '
             f"same seeds. World I's states have a Q* range {shares}. Cells: SP % / HS.", '']
    for view in views:
        rows = {label: {t: _measure(_configs(m, {'tau': t}, view, sessions, episodes, seed),
                                    cache) for t in taus} for label, m in methods.items()}
        lines += [f'### {view.capitalize()} view', '',
                  '| method | ' + ' | '.join(f'τ = {t:g}' for t in taus) + ' |',
                  '|---|' + '---|' * len(taus)]
        for label, cells in rows.items():
            lines.append(f'| {label} | ' + ' | '.join(
                f"{cells[t]['sp']:.1f} / {cells[t]['hs']:.0f}" for t in taus) + ' |')
        lines.append('')
    lines += [f'(importance thresholds generated in {time.time() - t0:.0f} s)', '']
    return lines


# --- baseline budget -------------------------------------------------------------------------

BUDGETS = (50, 100, 200, 300, 600, 1000, 2000, 5000, 10000)
"""Advice budgets of the budget section (300: MethodConfig's default, every other table's)."""
BUDGET_METHODS: dict[str, dict[str, Any]] = {
    'Early advising': {'method': 'early'},
    'Importance advising (importance 0.25)': {'method': 'importance', 'importance': 0.25},
    'Mistake correcting (importance 0.25)': {'method': 'mistake', 'importance': 0.25},
    'Ask uncertain (Ψ=1)': {'method': 'ask_uncertain', 'psi': 1.0},
    'Ask important (student_importance 0.05)': {'method': 'ask_important',
                                                'student_importance': 0.05},
}
"""The five budgeted baselines at the thresholds the importance section found best with the
expert (the largest teacher threshold, 0.25, and student threshold, 0.05, giving 100 % SP at
tau 0.01 in both views; threshold 0 would be early advising), not the 0.5 defaults."""
BUDGET_REFS = ('CCRL, no assessment', 'CCRL, count Ω=1')


LATE_SHARE = 0.8
"""Budget cells are marked when advice stopped after this share of the episodes."""


def _budget_measure(configs: list[SessionConfig], cache: WorldCache) -> dict[str, float]:
    """SP and HS, 'hs_max' / 'hs_min' (the largest / smallest HS of one session),
    'last_advised' (% of sessions with a helped step in the last episode) and 'stopped_at'
    (the median over sessions with advice of the last episode with a helped step; nan: no
    session had advice)."""
    res = run_batch(configs, engine='numba', cache=cache)
    m = session_measures(res)
    helped = res.helped > 0
    any_help = helped.any(axis=1)
    last = helped.shape[1] - np.argmax(helped[:, ::-1], axis=1)
    return {'sp': 100.0 * float(np.mean(m['sp'])), 'hs': float(np.mean(m['hs'])),
            'hs_max': float(np.max(m['hs'])), 'hs_min': float(np.min(m['hs'])),
            'last_advised': 100.0 * float(np.mean(helped[:, -1])),
            'stopped_at': float(np.median(last[any_help])) if any_help.any() else math.nan}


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


def budget_rows(sessions: int, episodes: int, seed: int, cache: WorldCache,
                views: tuple[str, ...] = VIEWS, taus: tuple[float, ...] = TAUS,
                budgets: tuple[int, ...] = BUDGETS,
                methods: dict[str, dict[str, Any]] | None = None
                ) -> dict[tuple[str, float], dict[tuple[str, int | None], dict[str, float]]]:
    """(view, tau) -> (label, budget) -> measures with 'score' (eq. 8 normalised over the
    block); the CCRL references have budget None. Every cell on the same session seeds.
    Raises RuntimeError if a session's HS exceeds its budget."""
    methods = BUDGET_METHODS if methods is None else methods
    out: dict[tuple[str, float], dict[tuple[str, int | None], dict[str, float]]] = {}
    for view in views:
        for tau in taus:
            block: dict[tuple[str, int | None], dict[str, float]] = {}
            for ref in BUDGET_REFS:
                block[(ref, None)] = _budget_measure(
                    _configs(VARIANTS[ref], {'tau': tau}, view, sessions, episodes, seed), cache)
            for label, method in methods.items():
                for b in budgets:
                    r = _budget_measure(_configs({**method, 'budget': b}, {'tau': tau}, view,
                                                 sessions, episodes, seed), cache)
                    if r['hs_max'] > b:
                        raise RuntimeError(f'budget_rows: {label}, budget {b}, {view} view, '
                                           f'tau {tau:g}: a session has HS {r["hs_max"]:.0f}')
                    block[(label, b)] = r
            _scores(block)
            out[(view, tau)] = block
    return out


def first_reaching(block: dict[tuple[str, int | None], dict[str, float]], label: str,
                   budgets: tuple[int, ...], ref: str = BUDGET_REFS[0]) -> int | None:
    """The smallest budget at which ``label``'s SP is at least ``ref``'s (None: none)."""
    target = round(block[(ref, None)]['sp'], 6)
    for b in budgets:
        if round(block[(label, b)]['sp'], 6) >= target:
            return b
    return None


def budget_lines(sessions: int, episodes: int, seed: int, cache: WorldCache,
                 views: tuple[str, ...] = VIEWS, taus: tuple[float, ...] = TAUS,
                 budgets: tuple[int, ...] = BUDGETS,
                 methods: dict[str, dict[str, Any]] | None = None) -> list[str]:
    """The 'Baseline budget' section: SP / HS / Score per budget, one table per view and tau."""
    methods = BUDGET_METHODS if methods is None else methods
    t0 = time.time()
    rows = budget_rows(sessions, episodes, seed, cache, views, taus, budgets, methods)
    auto = {view: _measure(_configs({'method': 'autonomous'}, {}, view, sessions, episodes,
                                    seed), cache)['sp'] for view in views}
    q_star = cache.q_star(SessionConfig(world='I'))
    negative = 100.0 * float(np.mean(q_star.max(axis=1) < 0))
    lines = ['## Baseline budget', '',
             'The five budgeted baselines with budgets of '
             + ', '.join(str(b) for b in budgets) + ' advised steps per session (every other '
             f'table: {MethodConfig().budget}), {sessions} sessions per cell on the same seeds '
             'as every row above. Thresholds: the values "Baseline importance thresholds" found '
             'best with the expert, not the 0.5 defaults: teacher importance 0.25 for '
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
            for label in methods:
                first = first_reaching(block, label, budgets)
                lines.append(f'| {label} | | '
                             + ' | '.join(cell(block[(label, b)]) for b in budgets)
                             + f" | {'–' if first is None else first} |")
            lines.append('')
    lines += [f'(baseline budget generated in {time.time() - t0:.0f} s; alone: `nice -n 19 '
              f'python -m ccrl_ros.studies.beyond --budget-only --out docs/beyond.md '
              f'--sessions {sessions} --episodes {episodes} --seed {seed}`)', '']
    return lines


GENERATED_MARK = 'Generated by `python -m ccrl_ros.studies.beyond'
"""The first line of the generated part; what comes before it in the doc is written by hand."""
BOTTOM_MARK = '(all tables generated in'
"""The last line of a full build: its time and command line."""


def _command(sessions: int, episodes: int, seed: int) -> str:
    return ('nice -n 19 python -m ccrl_ros.studies.beyond --out docs/beyond.md '
            f'--sessions {sessions} --episodes {episodes} --seed {seed}')


def build(sessions: int, episodes: int, seed: int, teams_only: bool = False,
          trust_only: bool = False, importance_only: bool = False,
          budget_only: bool = False) -> str:
    """The whole generated doc, or (``*_only``) just those sections, for :func:`splice`."""
    cache = WorldCache()
    if teams_only or trust_only or importance_only or budget_only:
        lines: list[str] = []
        if teams_only:
            lines += _team_lines(sessions, episodes, seed, cache)
        if trust_only:
            lines += trust_lines(sessions, episodes, seed, cache)
        if importance_only:
            lines += importance_lines(sessions, episodes, seed, cache)
        if budget_only:
            lines += budget_lines(sessions, episodes, seed, cache)
        return '\n'.join(lines)
    t0 = time.time()
    auto = _measure(_configs({'method': 'autonomous'}, {}, 'full', sessions, episodes, seed),
                    cache)
    lines = ['# Beyond the paper: trust, advisor models and action-advising baselines', '',
             'Generated by `python -m ccrl_ros.studies.beyond --out docs/beyond.md '
             f'--sessions {sessions} --episodes {episodes} --seed {seed}` (numba engine, '
             'world I, β = 1.3, K = 5, Λ = 0.05, baselines with a budget of 300 advised steps, '
             f'importance thresholds 0.5). {sessions} sessions per row, the same seeds in every '
             'row (common random numbers). Score: eq. 8 with W1 = W2 = 0.5, normalised within '
             'each block (one view and τ). "Refused": sessions in which advice was refused '
             '(count: for good; trust: distrusted at least once), and the median first '
             'episode of that.', '',
             f"Autonomous learner: SP {auto['sp']:.1f} %.", '']
    for view in VIEWS:
        lines += [f'## {view.capitalize()} view', '']
        for tau in TAUS:
            rows = {label: _measure(_configs(v, {'tau': tau}, view, sessions, episodes, seed),
                                    cache) for label, v in VARIANTS.items()}
            _scores(rows)
            lines += [f'### τ = {tau:g}', '',
                      '| method | SP | HS | AR | refused | Score |', '|---|---|---|---|---|---|']
            for label, r in rows.items():
                lines.append(f"| {label} | {r['sp']:.1f} % | {r['hs']:.0f} | {r['ar']:.1f} "
                             f"| {_fmt_rej(r)} | {r['score']:.2f} |")
            lines.append('')
    lines += ['## Advisor models (full view)', '',
              '| advisor | method | SP | HS | refused |', '|---|---|---|---|---|']
    for mlabel, adv in MODELS.items():
        for vlabel in MODEL_VARIANTS:
            r = _measure(_configs(VARIANTS[vlabel], adv, 'full', sessions, episodes, seed),
                         cache)
            lines.append(f"| {mlabel} | {vlabel} | {r['sp']:.1f} % | {r['hs']:.0f} "
                         f"| {_fmt_rej(r)} |")
    lines += [''] + _team_lines(sessions, episodes, seed, cache)
    lines += trust_lines(sessions, episodes, seed, cache)
    lines += importance_lines(sessions, episodes, seed, cache)
    lines += budget_lines(sessions, episodes, seed, cache)
    lines += [f'{BOTTOM_MARK} {time.time() - t0:.0f} s by `{_command(sessions, episodes, seed)}`'
              '; `--teams-only`, `--trust-only`, `--importance-only` or `--budget-only` '
              'regenerate just that section in place)', '']
    return '\n'.join(lines)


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='',
                        help='the doc to update (hand-written text before the generated part '
                        'is kept; with --*-only only those sections are replaced)')
    parser.add_argument('--sessions', type=int, default=200)
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=2012)
    parser.add_argument('--teams-only', action='store_true',
                        help='only the several-advisors table')
    parser.add_argument('--trust-only', action='store_true',
                        help='only the trust-parameter sweep')
    parser.add_argument('--importance-only', action='store_true',
                        help="only the baselines' importance-threshold sweep")
    parser.add_argument('--budget-only', action='store_true',
                        help="only the baselines' budget sweep")
    args = parser.parse_args(argv)
    text = build(args.sessions, args.episodes, args.seed, args.teams_only, args.trust_only,
                 args.importance_only, args.budget_only)
    if args.out:
        try:
            with open(args.out, encoding='utf-8') as fh:
                old = fh.read()
        except FileNotFoundError:
            old = ''
        with open(args.out, 'w', encoding='utf-8') as fh:
            fh.write(splice(old, text))
    print(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())


__all__ = ['build', 'main', 'splice', 'trust_lines', 'trust_rows', 'trust_method', 'meets',
           'trust_replay', 'pareto', 'importance_lines', 'budget_lines', 'budget_rows',
           'first_reaching', 'budget_mark', 'VARIANTS', 'MODELS', 'TEAMS', 'TRUST_AXES',
           'TRUST_GRID', 'IMPORTANCE_SWEEP', 'BUDGETS', 'BUDGET_METHODS']
