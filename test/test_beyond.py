"""Beyond the paper: advisor models, the trust assessment and the action-advising baselines.

The kernels' exactness for every new option is in test/test_engine_exact.py; these tests
check the reference's rules themselves on small cases.
"""
from __future__ import annotations

from typing import Any

import pytest

from ccrl_ros.config import AdvisorConfig, SessionConfig
from ccrl_ros.core.advisor import SimulatedAdvisor, degrading_inv_tau, worst_action
from ccrl_ros.core.learner import greedy_action
from ccrl_ros.core.session import prepare
from ccrl_ros.errors import ConfigError


def _advisor(**kwargs: Any) -> tuple[SimulatedAdvisor, Any]:
    cfg = SessionConfig(advisor=AdvisorConfig(**kwargs))
    _, trans, q_star = prepare(cfg)
    return SimulatedAdvisor.build(trans, cfg.advisor, 5, q_star=q_star, episodes=50), q_star


def test_reliable_and_adversarial_extremes() -> None:
    rel, q_star = _advisor(model='reliable', rho=1.0)
    adv, _ = _advisor(model='adversarial', rho=1.0)
    rnd, _ = _advisor(model='reliable', rho=0.0)
    seen: set[Any] = set()
    for s in range(0, q_star.shape[0], 7):
        assert rel.advise(s, 3, s % 11) == greedy_action(q_star[s])
        assert adv.advise(s, 3, s % 11) == worst_action(q_star[s])
        seen.update(rnd.advise(s, n, 0) for n in range(1, 30))
    assert seen == set(range(6))


def test_reliable_hit_rate_is_rho() -> None:
    rel, q_star = _advisor(model='reliable', rho=0.7)
    s = 0
    best = greedy_action(q_star[s])
    hits = sum(rel.advise(s, n, 0) == best for n in range(1, 4001))
    # rho + (1 - rho) / 6 = 0.75 when the best move is unique
    assert abs(hits / 4000 - 0.75) < 0.03


def test_degrading_temperature_runs_from_tau_to_tau_end() -> None:
    assert degrading_inv_tau(0.01, 1.0, 1, 50) == 1.0 / 0.01
    assert degrading_inv_tau(0.01, 1.0, 50, 50) == 1.0
    assert degrading_inv_tau(0.2, 1.0, 1, 1) == 1.0 / 0.2


def test_limited_view_applies_to_every_model() -> None:
    for model in ('reliable', 'degrading', 'adversarial'):
        adv, q_star = _advisor(model=model, view='limited')
        outside = [s for s in range(q_star.shape[0]) if not adv.in_view[s]]
        assert adv.advise(outside[0], 1, 0) is None


@pytest.mark.parametrize('kwargs', [{'model': 'bogus'}, {'rho': 1.5}, {'tau_end': 0.0}])
def test_advisor_config_errors(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        AdvisorConfig(**kwargs)


@pytest.mark.parametrize('kwargs', [{'assessment': 'bayes'}, {'trust_forget': 0.0},
                                    {'trust_threshold': 1.5}, {'trust_probe': -1},
                                    {'budget': -1}, {'method': 'teacher'}])
def test_method_config_errors(kwargs: dict) -> None:
    from ccrl_ros.config import MethodConfig
    with pytest.raises(ConfigError) as err:
        MethodConfig(**kwargs)
    assert '\n' not in str(err.value)


def test_trust_rule_distrusts_after_two_misleads_and_probes() -> None:
    """The Supervisor docstring's numbers: two misleads in a row -> 0.23 < 0.25: distrust;
    the next guided episode is a probe trust_probe episodes after the last guided one."""
    from ccrl_ros.config import MethodConfig
    from ccrl_ros.core.selftests import MODE_GUIDED, MODE_REJECTED, Supervisor
    sup = Supervisor(MethodConfig(assessment='trust', lam=0.9, k=2, trust_probe=3,
                                  convergence='off'), 200)
    for cost in (100, 100, 100, 100):      # warm-up (2K = 4 episodes), IR = 0 -> guided
        sup.decide()
        sup.record(cost, True, 0)
    for _ in range(2):                     # two guided episodes worse than the recent mean
        assert sup.decide().mode == MODE_GUIDED
        sup.record(150, True, 10)
    assert abs(sup.trust - 0.81 / 3.52) < 1e-12
    modes = []
    for _ in range(3):
        modes.append(sup.decide().mode)
        sup.record(150, True, 0)
    assert modes == [MODE_REJECTED, MODE_REJECTED, MODE_GUIDED]
    assert sup.rejected_at == 7


# --- the trust-parameter and importance-threshold sweeps of ccrl_ros.studies.beyond ----------

TINY: dict[str, Any] = {'sessions': 4, 'episodes': 40, 'seed': 7}


@pytest.fixture(scope='module')
def cache():
    from ccrl_ros.engine.batch import WorldCache
    return WorldCache()


def test_trust_sweep_threshold_extremes(cache) -> None:
    """Threshold 0 never distrusts (identical to no assessment); threshold 1 without probes
    distrusts in every session, from its first guided episode on, and never takes advice
    again."""
    import math

    from ccrl_ros.studies import beyond
    methods = {'none': beyond.VARIANTS['CCRL, no assessment'],
               'thr 0': beyond.trust_method(trust_threshold=0.0),
               'thr 1': beyond.trust_method(trust_threshold=1.0, trust_probe=0),
               'default': beyond.trust_method()}
    rows = beyond.trust_rows(methods, ('full', 'limited'), (0.01, 1.0), cache=cache,
                             improving=True, **TINY)
    keys = {(v, t) for v in ('full', 'limited') for t in (0.01, 1.0, 'improving')}
    for label, cells in rows.items():
        assert set(cells) == keys, label
        for r in cells.values():
            assert set(r) == {'sp', 'hs', 'rejected', 'rejected_at', 'taken'}
            assert 0.0 <= r['sp'] <= 100.0 and r['hs'] >= 0.0
    for key in keys:
        never, always, none = rows['thr 0'][key], rows['thr 1'][key], rows['none'][key]
        assert never['rejected'] == 0.0 and math.isnan(never['rejected_at'])
        assert (never['sp'], never['hs']) == (none['sp'], none['hs'])
        assert always['rejected'] == 100.0
        assert always['rejected_at'] >= 2 * 5 + 1          # after the 2K warm-up episodes
        assert always['taken'] == 0.0                      # no probes: distrust is final
        assert always['hs'] == 0.0                         # distrusted before any advice
    assert rows['default'][('full', 0.01)]['rejected'] == 0.0


def test_trust_method_and_label() -> None:
    from ccrl_ros.studies import beyond
    from ccrl_ros.config import MethodConfig
    m = beyond.trust_method(trust_a=2.0, trust_forget=0.5)
    cfg = MethodConfig(**m)
    assert (cfg.assessment, cfg.trust_a, cfg.trust_b, cfg.trust_forget) == ('trust', 2, 2, 0.5)
    assert beyond.trust_label(m) == 'thr 0.25, a=b 2, λ 0.5, probe 10'
    with pytest.raises(ValueError):
        beyond.trust_method(omega=1.0)


def test_meets_and_pareto() -> None:
    from ccrl_ros.studies import beyond
    nan = float('nan')

    def cell(sp, rejected, at):
        return {'sp': sp, 'hs': 0.0, 'rejected': rejected, 'rejected_at': at, 'taken': nan}
    refs = {'no assessment': {('full', 0.01): cell(95.0, 0.0, nan)},
            'count Ω=1': {('full', 1.0): cell(70.0, 100.0, 25.0)}}
    good = {('full', 0.01): cell(93.5, 5.0, 40.0), ('full', 1.0): cell(80.0, 96.0, 35.0)}
    assert beyond.meets(good, refs, 'full') == {'keeps_sp': True, 'trusts_expert': True,
                                                'rejects_fast': True}
    slow = {('full', 0.01): cell(92.0, 50.0, 17.0), ('full', 1.0): cell(80.0, 100.0, 36.0)}
    assert beyond.meets(slow, refs, 'full') == {'keeps_sp': False, 'trusts_expert': False,
                                                'rejects_fast': False}
    points = {'a': (0.0, 10.0), 'b': (-5.0, 50.0), 'c': (-5.0, 40.0), 'd': (-50.0, 100.0),
              'e': (-60.0, 100.0), 'f': (0.0, 10.0)}
    assert beyond.pareto(points) == ['a', 'b', 'd', 'f']


def test_trust_lines_tiny(cache) -> None:
    from ccrl_ros.studies import beyond
    grid = {'trust_threshold': (0.0, 1.0), 'trust_a': (1.0,), 'trust_forget': (0.9,),
            'trust_probe': (0,)}
    lines = beyond.trust_lines(cache=cache, views=('full',), taus=(0.01, 1.0),
                               axes={'trust_probe': (0, 10)}, grid=grid, **TINY)
    text = '\n'.join(lines)
    assert lines[0] == '## Trust parameters'
    assert '| trust_probe = 10 (default) |' in text and '| trust_probe = 0 |' in text
    assert 'Of 2 settings:' in text and '#### Full view' in text
    # threshold 0 never distrusts the expert, threshold 1 always: both are on the curve
    assert '| thr 0, a=b 1, λ 0.9, probe 0' in text and '| thr 1, a=b 1, λ 0.9, probe 0' in text
    assert all(line.count('|') == 4 for line in lines if line.startswith('| thr '))
    assert not any(line.startswith(('### Limited', '#### Both')) for line in lines)


def test_trust_lines_both_views_fill_the_other_taus(cache) -> None:
    """The grid runs only the expert and random advisors; the rows shown get the other τ."""
    from ccrl_ros.studies import beyond
    grid = {'trust_threshold': (0.0, 0.5), 'trust_a': (1.0,), 'trust_forget': (0.5,),
            'trust_probe': (10,)}
    lines = beyond.trust_lines(cache=cache, views=('full', 'limited'), taus=(0.01, 0.3, 1.0),
                               axes={'trust_threshold': (0.0,)}, grid=grid, **TINY)
    assert '#### Both views' in lines and '#### Limited view' in lines
    rows = [line for line in lines if line.startswith('| thr ') or ' (reference) |' in line]
    assert rows and all(line.count(' / ') >= 3 * 2 for line in rows)   # three τ cells each
    both = lines.index('#### Both views')
    assert any(line.startswith('Settings that keep SP') for line in lines[both:])


def test_importance_thresholds_span_early_advising_to_autonomous(cache) -> None:
    """Threshold 0: every state is important, as early advising; a threshold above every Q
    range: never advised, the autonomous learner."""
    from ccrl_ros.studies import beyond
    sweep = {'Importance advising': ('importance', 'importance', (0.0, 100.0)),
             'Mistake correcting': ('mistake', 'importance', (100.0,)),
             'Ask important': ('ask_important', 'student_importance', (100.0,))}
    lines = beyond.importance_lines(cache=cache, views=('limited',), taus=(0.3,), sweep=sweep,
                                    **TINY)
    rows = {line.split(' | ')[0][2:]: line.split(' | ')[1].rstrip(' |')
            for line in lines if line.startswith('| ') and ' / ' in line}
    sp = {k: v.split(' / ') for k, v in rows.items()}
    assert sp['Importance advising, importance = 0'] == sp['Early advising (reference)']
    auto = beyond._measure(beyond._configs({'method': 'autonomous'}, {'tau': 0.3}, 'limited',
                                           TINY['sessions'], TINY['episodes'], TINY['seed']),
                           cache)
    for k in ('Importance advising, importance = 100', 'Mistake correcting, importance = 100',
              'Ask important, student_importance = 100'):
        assert sp[k] == [f"{auto['sp']:.1f}", '0'], k


def test_splice_keeps_hand_written_text_and_replaces_sections() -> None:
    from ccrl_ros.studies import beyond
    mark, bottom = beyond.GENERATED_MARK, beyond.BOTTOM_MARK
    old = '\n'.join(['# Hand title', 'findings', '', mark + ' x`', '', '## A', 'old a', '',
                     '## B', 'old b', '', bottom + ' 1 s)', ''])
    full = '\n'.join(['# Generated title', '', mark + ' y`', '', '## A', 'new a', '',
                      bottom + ' 2 s)', ''])
    assert beyond.splice(old, full) == '\n'.join(['# Hand title', 'findings', '', mark + ' y`',
                                                  '', '## A', 'new a', '', bottom + ' 2 s)',
                                                  ''])
    part = beyond.splice(old, '\n'.join(['## B', 'new b', '', '## C', 'new c', '']))
    assert part == '\n'.join(['# Hand title', 'findings', '', mark + ' x`', '', '## A',
                              'old a', '', '## B', 'new b', '', '## C', 'new c', '',
                              bottom + ' 1 s)', ''])
    assert beyond.splice('', full) == full


def test_team_lines_tuned_trust_rows(cache) -> None:
    """The several-advisors table has a row per team and method, the tuned trust setting
    included, with per-advisor distrust for the trust rows."""
    from ccrl_ros.studies import beyond
    lines = beyond._team_lines(cache=cache, **TINY)
    rows = [line for line in lines if line.startswith('| ') and ' % |' in line]
    assert len(rows) == len(beyond.TEAMS) * (len(beyond.TEAM_VARIANTS) + 2)
    assert all(line.count(' | ') == 6 for line in rows)
    tuned = [line for line in rows if f'| {beyond.TEAM_TUNED_LABEL} |' in line]
    assert [line.split(' | ')[0][2:] for line in tuned] == list(beyond.TEAMS)
    for line in rows:
        refusal = line.split(' | ')[5]
        assert (refusal == '–') == ('no assessment' in line), line
    assert beyond.trust_method(**beyond.TEAM_TUNED_TRUST)['trust_threshold'] == 0.45


def test_trust_replay_matches_the_recorded_distrust(cache) -> None:
    """With one advisor the replayed posterior is below the threshold no later than the first
    distrusted episode the engine recorded (the replay itself checks every mode)."""
    from ccrl_ros.studies import beyond
    from ccrl_ros.engine.batch import run_batch
    method = beyond.trust_method(**beyond.TEAM_TUNED_TRUST)
    configs = beyond._team_configs(method, (beyond.NOVICE,), 6, 80, TINY['seed'])
    res = run_batch(configs, engine='numba', cache=cache)
    first, end = beyond.trust_replay(res, cache)
    assert first.shape == end.shape == (6, 1)
    assert res.rejected_at.any()
    for i, rejected in enumerate(res.rejected_at):
        if rejected:
            assert 0 < first[i, 0] <= rejected
    team = beyond._team_configs(method, beyond.TEAMS['expert (in view) + novice (everywhere)'],
                                4, 60, TINY['seed'])
    first2, end2 = beyond.trust_replay(run_batch(team, engine='numba', cache=cache), cache)
    assert first2.shape == (4, 2) and not (end2 & (first2 == 0)).any()


def test_budget_section_spends_at_most_the_budget(cache) -> None:
    """Budget 0 is the autonomous learner; no session's HS exceeds its budget; early advising
    in the full view spends exactly its (small) budget in every session; every row is there."""
    from ccrl_ros.studies import beyond
    budgets = (0, 3, 40)
    rows = beyond.budget_rows(cache=cache, views=('full', 'limited'), taus=(0.01, 1.0),
                              budgets=budgets, **TINY)
    keys = {(ref, None) for ref in beyond.BUDGET_REFS} | {
        (label, b) for label in beyond.BUDGET_METHODS for b in budgets}
    for (view, tau), block in rows.items():
        assert set(block) == keys, (view, tau)
        auto = beyond._measure(beyond._configs({'method': 'autonomous'}, {'tau': tau}, view,
                                               TINY['sessions'], TINY['episodes'],
                                               TINY['seed']), cache)
        for (label, b), r in block.items():
            assert 0.0 <= r['score'] <= 1.0
            if b is None:
                continue
            assert r['hs_max'] <= b, (label, b, view, tau)
            if b == 0:
                assert (r['sp'], r['hs']) == (auto['sp'], 0.0), label
        if view == 'full':
            for b in (3, 40):
                early = block[('Early advising', b)]
                assert early['hs_min'] == early['hs_max'] == b
    lines = beyond.budget_lines(cache=cache, views=('full',), taus=(0.01,),
                                budgets=(0, 3, 10000), **TINY)
    assert lines[0] == '## Baseline budget' and '### Full view, τ = 0.01' in lines
    table = [line for line in lines if line.startswith('| ') and not line.startswith('| method')]
    assert len(table) == len(beyond.BUDGET_REFS) + len(beyond.BUDGET_METHODS)
    assert all(line.count('|') == 3 + 4 for line in table)
    early_row = next(line for line in table if line.startswith('| Early advising |'))
    cells = [c.strip() for c in early_row.split('|')[1:-1]]
    assert cells[1] == ''                                            # no 'no budget' cell
    assert [c.split(' / ')[1] for c in cells[2:4]] == ['0', '3']     # HS at budgets 0 and 3
    # 10000 steps outlast 40 episodes: every last episode is advised (the mark); budget 0 and
    # 3 leave the learner alone from the start
    assert cells[4].endswith('†') and not cells[2].endswith(('†', '‡'))
    assert not cells[3].endswith(('†', '‡'))
    assert rows[('full', 0.01)][('Early advising', 40)]['last_advised'] == 0.0
