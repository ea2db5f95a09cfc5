"""The beyond sweep files (config/sweeps/beyond_*.yaml) run the sessions the old study ran.

Before issue 13, ``ccrl_ros/studies/beyond.py`` built its SessionConfig lists itself; its
definitions are copied here (``OLD_*``, from main at 6063ca1) with its ``_configs`` and
``_team_configs``. Every session the old study ran must be a session of the sweep files,
config for config and seed by seed (the same seeds: common random numbers), so the tables
read from the sweeps are the old tables. Comparing configs runs no session: fast.
"""
from __future__ import annotations

import math
from typing import Any

import pytest

from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.studies import beyond

SIZES = {'sessions': 3, 'episodes': 60, 'seed': 2012}
TAUS = (0.01, 0.1, 0.3, 1.0)
VIEWS = ('full', 'limited')

OLD_VARIANTS: dict[str, dict[str, Any]] = {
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
OLD_MODELS: dict[str, dict[str, Any]] = {
    'softmax τ=0.01 (paper expert)': {'model': 'softmax', 'tau': 0.01},
    'reliable ρ=0.8': {'model': 'reliable', 'rho': 0.8},
    'reliable ρ=0.5': {'model': 'reliable', 'rho': 0.5},
    'degrading τ 0.01→1': {'model': 'degrading', 'tau': 0.01, 'tau_end': 1.0},
    'adversarial ρ=0.5': {'model': 'adversarial', 'rho': 0.5, 'tau': 0.01},
}
OLD_MODEL_VARIANTS = ('CCRL, count Ω=1', 'CCRL, no assessment', 'CCRL, trust',
                      'Mistake correcting')
EXPERT_IN_VIEW = {'tau': 0.01, 'view': 'limited'}
NOVICE = {'tau': 1.0, 'view': 'full'}
OLD_TEAMS = {
    'expert (in view) + novice (everywhere)': (EXPERT_IN_VIEW, NOVICE),
    'expert (in view) alone': (EXPERT_IN_VIEW,),
    'novice (everywhere) alone': (NOVICE,),
}
OLD_TEAM_VARIANTS = ('CCRL, count Ω=1', 'CCRL, no assessment', 'CCRL, trust',
                     'Combined, count Ω=1')
OLD_TEAM_EXTRA = {
    'CCRL, count Ω=5': {'method': 'ccrl', 'omega': 5.0},
    'CCRL, trust thr 0.45, λ 0.8, probe 10': {**OLD_VARIANTS['CCRL, trust'],
                                              'trust_threshold': 0.45, 'trust_forget': 0.8,
                                              'trust_probe': 10},
}
OLD_TRUST_AXES = {
    'trust_threshold': (0.0, 0.1, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.75, 1.0),
    'trust_a': (0.1, 0.25, 0.5, 1.0, 2.0, 4.0),
    'trust_forget': (0.5, 0.7, 0.8, 0.9, 0.95, 1.0),
    'trust_probe': (0, 3, 5, 10, 20, 50),
}
OLD_TRUST_GRID = {
    'trust_threshold': (0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6),
    'trust_a': (0.25, 0.5, 1.0, 2.0, 4.0),
    'trust_forget': (0.5, 0.7, 0.8, 0.9, 0.95, 1.0),
    'trust_probe': (0, 10),
}
OLD_IMPROVING = {'model': 'degrading', 'tau': 1.0, 'tau_end': 0.01}
OLD_IMPORTANCE = {
    'Importance advising': ('importance', 'importance', (0.0, 0.1, 0.15, 0.25, 0.5, 1.0)),
    'Mistake correcting': ('mistake', 'importance', (0.0, 0.1, 0.15, 0.25, 0.5, 1.0)),
    'Ask important': ('ask_important', 'student_importance', (0.0, 0.05, 0.1, 0.25, 0.5, 1.0)),
}
OLD_IMPORTANCE_REFS = ('CCRL, no assessment', 'Early advising', 'Ask uncertain (Ψ=1)')
OLD_BUDGETS = (50, 100, 200, 300, 600, 1000, 2000, 5000, 10000)
OLD_BUDGET_METHODS: dict[str, dict[str, Any]] = {
    'Early advising': {'method': 'early'},
    'Importance advising (importance 0.25)': {'method': 'importance', 'importance': 0.25},
    'Mistake correcting (importance 0.25)': {'method': 'mistake', 'importance': 0.25},
    'Ask uncertain (Ψ=1)': {'method': 'ask_uncertain', 'psi': 1.0},
    'Ask important (student_importance 0.05)': {'method': 'ask_important',
                                                'student_importance': 0.05},
}
OLD_BUDGET_REFS = ('CCRL, no assessment', 'CCRL, count Ω=1')


def old_configs(method: dict[str, Any], advisor: dict[str, Any], view: str
                ) -> list[SessionConfig]:
    """The old ``_configs``."""
    m = MethodConfig(**method)
    a = AdvisorConfig(view=view, **advisor)
    return [SessionConfig(world='I', episodes=SIZES['episodes'], method=m, advisor=a,
                          seed=rng.session_seed(SIZES['seed'], 0, i))
            for i in range(SIZES['sessions'])]


def old_team_configs(method: dict[str, Any], team: tuple[dict[str, Any], ...]
                     ) -> list[SessionConfig]:
    """The old ``_team_configs``."""
    m = MethodConfig(**method)
    advisors = tuple(AdvisorConfig(**a) for a in team)
    return [SessionConfig(world='I', episodes=SIZES['episodes'], method=m, advisors=advisors,
                          seed=rng.session_seed(SIZES['seed'], 0, i))
            for i in range(SIZES['sessions'])]


def old_trust_method(**fields: float) -> dict[str, Any]:
    method: dict[str, Any] = dict(OLD_VARIANTS['CCRL, trust'])
    method.update(fields)
    if 'trust_a' in fields:
        method['trust_b'] = fields['trust_a']
    return method


def new_sessions(name: str) -> dict[tuple[str, str, str], list[SessionConfig]]:
    """(variant, view, advisor label or tau) -> the sweep file's sessions, in seed order."""
    plan = beyond.plan_of(name, SIZES)
    seeds = plan.seeds()
    out: dict[tuple[str, str, str], list[SessionConfig]] = {}
    for c in plan.combinations:
        assert c.variant is not None
        adv = c.advisor if c.advisor is not None else ('' if c.tau is None else f'{c.tau:g}')
        out[(c.variant, c.view or '', adv)] = [
            c.session_config(plan.base, int(seeds[r, s]))
            for r in range(plan.replications) for s in range(plan.sessions)]
    return out


def assert_same(old: list[SessionConfig], new: list[SessionConfig], what: Any) -> None:
    assert len(old) == len(new) == SIZES['sessions'], what
    for a, b in zip(old, new):
        if a.method.method == 'autonomous':
            # Its advisor is never consulted: the sweep keeps one config for both views.
            a, b = a.replace(advisor=AdvisorConfig()), b.replace(advisor=AdvisorConfig())
        assert a == b, what


def check(name: str, expected: dict[tuple[str, str, str], list[SessionConfig]]) -> None:
    new = new_sessions(name)
    for key, configs in expected.items():
        lookup = key if key in new else (key[0], '', '')      # autonomous: one cell
        assert lookup in new, (name, key)
        assert_same(configs, new[lookup], (name, key))
    # Nothing else is run but the grid's other skills (the old study ran those rows lazily).
    extra = set(new) - set(expected) - {(k[0], '', '') for k in expected}
    if name == 'trust_grid':
        extra = {k for k in extra if k[2] not in ('0.1', '0.3')}
    assert not extra, (name, sorted(extra)[:5])


def test_variants_and_models() -> None:
    expected = {('Autonomous', 'full', ''): old_configs({'method': 'autonomous'}, {}, 'full')}
    for view in VIEWS:
        for tau in TAUS:
            for label, v in OLD_VARIANTS.items():
                expected[(label, view, f'{tau:g}')] = old_configs(v, {'tau': tau}, view)
    check('variants', expected)
    check('models', {(v, 'full', m): old_configs(OLD_VARIANTS[v], adv, 'full')
                     for m, adv in OLD_MODELS.items() for v in OLD_MODEL_VARIANTS})


def test_teams() -> None:
    methods = {v: OLD_VARIANTS[v] for v in OLD_TEAM_VARIANTS} | OLD_TEAM_EXTRA
    check('teams', {(v, '', t): old_team_configs(m, team) for t, team in OLD_TEAMS.items()
                    for v, m in methods.items()})


def test_trust_axes_and_grid() -> None:
    refs = {'count Ω=1': OLD_VARIANTS['CCRL, count Ω=1'],
            'no assessment': OLD_VARIANTS['CCRL, no assessment']}
    methods = dict(refs)
    for name, values in OLD_TRUST_AXES.items():
        for v in values:
            methods[f'{name} = {v:g}'] = old_trust_method(**{name: v})
    advisors: dict[str, dict[str, Any]] = {f'{t:g}': {'tau': t} for t in TAUS}
    advisors['improving'] = OLD_IMPROVING
    check('trust', {(label, view, a): old_configs(m, adv, view) for label, m in methods.items()
                    for view in VIEWS for a, adv in advisors.items()})
    names = list(OLD_TRUST_GRID)
    combos: list[dict[str, Any]] = [{}]
    for n in names:
        combos = [{**c, n: v} for c in combos for v in OLD_TRUST_GRID[n]]
    grid = {}
    for c in combos:
        m = MethodConfig(**old_trust_method(**c))
        label = (f'thr {m.trust_threshold:g}, a=b {m.trust_a:g}, λ {m.trust_forget:g}, '
                 f'probe {m.trust_probe}')
        for view in VIEWS:
            for tau in TAUS:
                grid[(label, view, f'{tau:g}')] = old_configs(old_trust_method(**c),
                                                              {'tau': tau}, view)
    assert len(grid) == 480 * 2 * 4
    check('trust_grid', grid)


def test_importance_and_budget() -> None:
    methods = {f'{r} (reference)': OLD_VARIANTS[r] for r in OLD_IMPORTANCE_REFS}
    for label, (method, name, values) in OLD_IMPORTANCE.items():
        for v in values:
            methods[f'{label}, {name} = {v:g}'] = {'method': method, name: v}
    check('importance', {(label, view, f'{t:g}'): old_configs(m, {'tau': t}, view)
                         for label, m in methods.items() for view in VIEWS for t in TAUS})
    budget = {('Autonomous', view, ''): old_configs({'method': 'autonomous'}, {}, view)
              for view in VIEWS}
    for view in VIEWS:
        for t in TAUS:
            for ref in OLD_BUDGET_REFS:
                budget[(ref, view, f'{t:g}')] = old_configs(OLD_VARIANTS[ref], {'tau': t}, view)
            for label, m in OLD_BUDGET_METHODS.items():
                for b in OLD_BUDGETS:
                    budget[(f'{label}, budget {b}', view, f'{t:g}')] = old_configs(
                        {**m, 'budget': b}, {'tau': t}, view)
    check('budget', budget)


@pytest.mark.parametrize('name', ['variants', 'models', 'teams', 'trust', 'trust_grid',
                                  'importance', 'budget'])
def test_files_keep_the_documented_size(name) -> None:
    """docs/beyond.md's numbers are 300 sessions of 200 episodes from seed 2012."""
    plan = beyond.plan_of(name, {})
    assert (plan.replications, plan.sessions, plan.episodes, plan.seed) == (1, 300, 200, 2012)
