"""Sweep files with named method variants and advisor settings (``variants``, ``advisors``):
validation, expansion and the columns the store adds (docs/sweeps.md)."""
from __future__ import annotations

import math
import os
from typing import Any

import pyarrow.parquet as pq
import pytest

from ccrl_ros.config import AdvisorConfig, MethodConfig
from ccrl_ros.engine import sweep
from ccrl_ros.errors import ConfigError

BASE: dict[str, Any] = {'worlds': ['I'], 'views': ['full', 'limited'], 'replications': 1,
                        'sessions': 2, 'episodes': 12, 'seed': 3}
VARIANTS = [{'label': 'Autonomous', 'method': {'method': 'autonomous'}},
            {'label': 'count', 'method': {'method': 'ccrl', 'omega': 1}},
            {'label': 'trust {trust_threshold:g}', 'method': {
                'method': 'ccrl', 'omega': 'inf', 'assessment': 'trust'},
             'grid': {'trust_threshold': [0.25, 0.5]}}]
ADVISORS = [{'label': 'expert', 'tau': 0.01},
            {'label': 'bad', 'model': 'adversarial', 'rho': 0.5},
            {'label': 'pair', 'team': [{'tau': 0.01, 'view': 'limited'}, {'tau': 1}]}]


def plan(**changes: Any) -> sweep.SweepPlan:
    data = {**BASE, 'variants': VARIANTS, 'advisors': ADVISORS}
    data.update(changes)
    return sweep.parse_sweep({k: v for k, v in data.items() if v is not None}, source='v.yaml')


def test_expansion_and_session_configs() -> None:
    p = plan()
    # autonomous once; each other variant: 2 single advisors x 2 views + the team once
    assert len(p.combinations) == 1 + 3 * (2 * 2 + 1)
    by = {(c.variant, c.view, c.advisor): c for c in p.combinations}
    auto = by[('Autonomous', None, None)]
    assert (auto.method, auto.tau, auto.omega) == ('autonomous', None, None)
    c = by[('trust 0.5', 'limited', 'bad')]
    cfg = c.session_config(p.base, 11)
    assert cfg.seed == 11 and cfg.advisor == AdvisorConfig(view='limited', model='adversarial',
                                                           rho=0.5)
    assert cfg.method == MethodConfig(method='ccrl', omega=math.inf, assessment='trust',
                                      trust_threshold=0.5)
    assert (c.tau, c.lam, c.omega, c.psi) == (AdvisorConfig().tau, MethodConfig().lam,
                                              math.inf, None)
    team = by[('count', None, 'pair')].session_config(p.base, 0)
    assert team.advisors == (AdvisorConfig(tau=0.01, view='limited'), AdvisorConfig(tau=1.0))
    assert team.method.omega == 1.0 and by[('count', None, 'pair')].tau is None
    assert [v['label'] for v in p.mapping['variants']] == ['Autonomous', 'count', 'trust 0.25',
                                                           'trust 0.5']
    assert p.mapping['variants'][2]['family'] == 'trust {trust_threshold:g}'


def test_variants_without_advisors_take_the_tau_grid() -> None:
    p = plan(advisors=None, tau=[0.01, 1])
    taus = {(c.variant, c.view, c.tau) for c in p.combinations if c.variant == 'count'}
    assert taus == {('count', v, t) for v in ('full', 'limited') for t in (0.01, 1.0)}
    assert all(c.advisor is None for c in p.combinations)


@pytest.mark.parametrize('changes, pattern', [
    ({'methods': ['ccrl']}, r'^v.yaml: methods: give methods or variants, not both'),
    ({'omega': 1}, r'omega: give omega or variants, not both'),
    ({'tau': [0.1]}, r'tau: give tau or advisors, not both'),
    ({'variants': None}, r'advisors: needs variants'),
    ({'variants': []}, r'variants: expected a non-empty list'),
    ({'variants': [{'label': 'x'}]}, r'variants\[0\].method: expected a mapping of '
                                     r'MethodConfig fields with at least method'),
    ({'variants': [{'method': {'method': 'ccrl'}}]}, r'variants\[0\].label: got None, allowed '
                                                     'a non-empty text'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl'}, 'grids': {}}]},
     r'variants\[0\].grids: unknown key, allowed: label, method, grid, same'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl', 'lamda': 1}}]},
     r'variants\[0\].method.lamda: unknown key'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl', 'omega': -1}}]},
     r'variants\[0\].method.omega: got -1, allowed a number in \[0, inf\) or inf'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl'},
                    'grid': {'trust_forget': [0.5, 0]}}]},
     r'variants\[0\].grid.trust_forget\[1\]: got 0, allowed a number in \(0, 1\]'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl', 'lam': 0.1},
                    'grid': {'lam': [0.2]}}]}, r'variants\[0\].grid.lam: is also given in method'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl'}, 'grid': {'lam': [0.1, 0.2]}}]},
     r"variants\[0\].label: 'x' names two variants"),
    ({'variants': [{'label': 'x {lam}', 'method': {'method': 'ccrl'}}]},
     r"variants\[0\].label: cannot fill 'x \{lam\}'"),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl'}, 'same': {'trust_b': 'trust_a'}}]},
     r'variants\[0\].same.trust_b: takes trust_a, which neither method nor grid gives'),
    ({'variants': [{'label': 'x', 'method': {'method': 'ccrl'}, 'same': {'trust_c': 'lam'}}]},
     r"variants\[0\].same.trust_c: 'trust_c' is not a MethodConfig field"),
    ({'advisors': [{'label': 'a', 'view': 'limited'}]}, r'advisors\[0\].view: is swept'),
    ({'advisors': [{'label': 'a', 'rho': 2}]}, r'advisors\[0\].rho: got 2, allowed'),
    ({'advisors': [{'label': 'a'}, {'label': 'a'}]}, r"advisors\[1\].label: 'a' names two"),
    ({'advisors': [{'label': 'a', 'team': [{}] * 5}]},
     r'advisors\[0\].team: expected a list of 1 to 4 mappings'),
    ({'advisors': [{'label': 'a', 'team': [{'tua': 1}]}]},
     r'advisors\[0\].team\[0\].tua: unknown key'),
    ({'advisors': [{'label': 'a', 'tau': 1, 'team': [{}]}]},
     r'advisors\[0\].tau: a team gives its fields per member'),
    ({'variants': [{'label': 'e', 'method': {'method': 'early'}}]},
     r"variants\[0\] with advisors 'pair': .*method early takes one advisor"),
    ({'method': {'omega': 1}}, r'method.omega: is swept: set it with the top-level variants'),
])
def test_bad_variants_and_advisors_name_the_field(changes, pattern) -> None:
    with pytest.raises(ConfigError, match=pattern) as err:
        plan(**changes)
    assert '\n' not in str(err.value)


def test_store_adds_the_detail_and_team_columns(tmp_path) -> None:
    """guided_after / refused_after / last_helped for every session; the per-advisor columns
    only for the sessions with several advisors (empty in the others)."""
    p = plan(episodes=40, variants=VARIANTS[1:2] + [
        {'label': 'trust', 'method': {'method': 'ccrl', 'omega': 'inf', 'assessment': 'trust',
                                      'trust_threshold': 0.6}}])
    out = str(tmp_path / 'run')
    sweep.run_sweep(p, out, progress=False)
    df = pq.read_table(os.path.join(out, 'sessions.parquet')).to_pandas()
    assert tuple(df.columns) == sweep.session_columns()
    team = df['advisor'] == 'pair'
    assert df.loc[~team, 'hs_a0'].isna().all() and df.loc[team, 'hs_a0'].notna().all()
    assert df.loc[team, 'hs_a2'].isna().all()
    assert (df.loc[team, 'hs_a0'] + df.loc[team, 'hs_a1'] == df.loc[team, 'hs']).all()
    count = team & (df['variant'] == 'count')
    assert df.loc[count, 'distrusted_at_a0'].isna().all()
    trust = team & (df['variant'] == 'trust')
    assert (df.loc[trust, 'distrusted_at_a0'] >= 0).all()
    assert (df['last_helped'] <= 40).all() and ((df['hs'] > 0) == (df['last_helped'] > 0)).all()
    rejected = df['rejected_at'] > 0
    assert (df.loc[~rejected, ['guided_after', 'refused_after']] == 0).all().all()
    assert (df['guided_after'] + df['refused_after'] <= 40 - df['rejected_at']).all()
    with open(os.path.join(out, 'sessions.csv'), encoding='utf-8') as fh:
        assert fh.readline().strip().split(',') == list(sweep.session_columns())
