"""docs/beyond.md from real runs: trust, advisor models, baselines and several advisors.

    python -m ccrl_ros.analysis.beyond --out docs/beyond.md [--sessions 200] [--episodes 200]

Every variant runs on the same session seeds (common random numbers) in world I at the paper's
beta, both views, with the numba engine. Score is eq. (8) with W1 = W2 = 0.5, normalised over
the variants of one table row block (one view and tau), as ccrl_ros.analysis.measures does.
"""
from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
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


def _team_measure(configs: list[SessionConfig], cache: WorldCache) -> dict[str, Any]:
    res = run_batch(configs, engine='numba', cache=cache)
    m = session_measures(res)
    assert res.helped_by is not None and res.advisor_ml is not None
    omega = configs[0].method.omega
    hs_by = res.helped_by.sum(axis=1).mean(axis=0)
    refused = 100.0 * (res.advisor_ml > omega).mean(axis=0)
    return {'sp': 100.0 * float(np.mean(m['sp'])), 'hs': float(np.mean(m['hs'])),
            'hs_by': [float(x) for x in hs_by], 'refused_by': [float(x) for x in refused],
            'rejected': 100.0 * float(np.mean(res.rejected_at > 0))}


def _team_lines(sessions: int, episodes: int, seed: int, cache: WorldCache) -> list[str]:
    lines = ['## Several advisors (world I, limited view for the expert)', '',
             'An expert (τ = 0.01) that sees the robot only inside the field of view, and a '
             'novice (τ = 1) that sees it everywhere, as `SessionConfig.advisors`; each alone '
             'for comparison. Per-advisor columns: helped steps, and (count) the sessions in '
             'which that advisor ended refused (ML_i > Ω); "all refused": sessions in which '
             'every advisor was refused (count) or distrusted at least once (trust).', '',
             '| advisors | method | SP | HS | HS expert / novice | refused expert / novice '
             '| all refused |', '|---|---|---|---|---|---|---|']
    variants = [(v, VARIANTS[v]) for v in TEAM_VARIANTS] + [('CCRL, count Ω=5', TEAM_OMEGA5)]
    for tlabel, team in TEAMS.items():
        for vlabel, method in variants:
            r = _team_measure(_team_configs(method, team, sessions, episodes, seed), cache)
            names = [('expert' if a is EXPERT_IN_VIEW else 'novice') for a in team]
            hs = {n: v for n, v in zip(names, r['hs_by'])}
            ref = {n: v for n, v in zip(names, r['refused_by'])}
            counted = method.get('assessment', 'count') == 'count' and \
                not math.isinf(method.get('omega', 1.0))

            def cell(d: dict[str, float], fmt: str) -> str:
                return ' / '.join(fmt.format(d[n]) if n in d else '–'
                                  for n in ('expert', 'novice'))
            lines.append(f"| {tlabel} | {vlabel} | {r['sp']:.1f} % | {r['hs']:.0f} "
                         f"| {cell(hs, '{:.0f}')} "
                         f"| {cell(ref, '{:.0f} %') if counted else '–'} "
                         f"| {r['rejected']:.0f} % |")
    return lines + ['']


def _measure(configs: list[SessionConfig], cache: WorldCache) -> dict[str, float]:
    res = run_batch(configs, engine='numba', cache=cache)
    m = session_measures(res)
    rej = res.rejected_at
    return {'sp': 100.0 * float(np.mean(m['sp'])), 'hs': float(np.mean(m['hs'])),
            'ar': float(np.mean(m['ar'])), 'rejected': 100.0 * float(np.mean(rej > 0)),
            'rejected_at': float(np.median(rej[rej > 0])) if np.any(rej > 0) else math.nan}


def _scores(rows: dict[str, dict[str, float]]) -> None:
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


def build(sessions: int, episodes: int, seed: int, teams_only: bool = False) -> str:
    cache = WorldCache()
    if teams_only:
        return '\n'.join(_team_lines(sessions, episodes, seed, cache))
    t0 = time.time()
    auto = _measure(_configs({'method': 'autonomous'}, {}, 'full', sessions, episodes, seed),
                    cache)
    lines = ['# Beyond the paper: trust, advisor models and action-advising baselines', '',
             'Generated by `python -m ccrl_ros.analysis.beyond --out docs/beyond.md '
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
    lines += [f'(generated in {time.time() - t0:.0f} s)', '']
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='')
    parser.add_argument('--sessions', type=int, default=200)
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=2012)
    parser.add_argument('--teams-only', action='store_true',
                        help='only the several-advisors table')
    args = parser.parse_args(argv)
    text = build(args.sessions, args.episodes, args.seed, args.teams_only)
    if args.out:
        with open(args.out, 'w', encoding='utf-8') as fh:
            fh.write(text)
    print(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())


__all__ = ['build', 'main', 'VARIANTS', 'MODELS', 'TEAMS']
