"""Beyond the paper: advisor models, the trust assessment and the action-advising baselines.

The kernels' exactness for every new option is in test/test_engine_exact.py; these tests
check the reference's rules themselves on small cases.
"""
from __future__ import annotations

import math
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


# --- the beyond sweeps (config/sweeps/beyond_*.yaml) and their analysis ----------------------

TINY: dict[str, Any] = {'sessions': 4, 'episodes': 40, 'seed': 7}
TRUST = {'method': 'ccrl', 'omega': 'inf', 'assessment': 'trust'}
REFS = [{'label': 'count Ω=1', 'method': {'method': 'ccrl', 'omega': 1}},
        {'label': 'no assessment', 'method': {'method': 'ccrl', 'omega': 'inf'}}]
SKILLS = [{'label': '0.01', 'tau': 0.01}, {'label': '1', 'tau': 1},
          {'label': 'improving', 'model': 'degrading', 'tau': 1, 'tau_end': 0.01}]


def results(tmp_path, name: str, **sweep: Any):
    """A small sweep (a mapping in the schema of the beyond files) run with the numba engine,
    read back as :class:`ccrl_ros.analysis.sweeps.beyond.Results`."""
    from ccrl_ros.analysis.sweeps.beyond import Results
    from ccrl_ros.engine.sweep import parse_sweep, run_sweep
    data = {'worlds': ['I'], 'views': ['full'], 'replications': 1, **TINY, **sweep}
    out = str(tmp_path / name)
    run_sweep(parse_sweep(data, source=name), out, progress=False)
    return Results(out)


def test_trust_sweep_threshold_extremes(tmp_path) -> None:
    """Threshold 0 never distrusts (identical to no assessment); threshold 1 without probes
    distrusts in every session, from its first guided episode on, and never takes advice
    again."""
    from ccrl_ros.analysis.sweeps import beyond
    variants: list[dict[str, Any]] = [
        {'label': 'none', 'method': {'method': 'ccrl', 'omega': 'inf'}},
        {'label': 'thr 0', 'method': {**TRUST, 'trust_threshold': 0.0}},
        {'label': 'thr 1', 'method': {**TRUST, 'trust_threshold': 1.0, 'trust_probe': 0}},
        {'label': 'default', 'method': TRUST}]
    res = results(tmp_path, 'extremes', variants=variants, advisors=SKILLS,
                  views=['full', 'limited'])
    rows = beyond.trust_rows(res, [v['label'] for v in variants], ('full', 'limited'),
                             (0.01, 1.0), improving=True)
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


def test_trust_label_and_the_symmetric_prior() -> None:
    """A variant's ``same: {trust_b: trust_a}`` gives trust_b trust_a's value."""
    from ccrl_ros.analysis.sweeps import beyond
    from ccrl_ros.engine.sweep import parse_sweep
    plan = parse_sweep({'variants': [{'label': 'a={trust_a:g}', 'method': {
        **TRUST, 'trust_forget': 0.5}, 'grid': {'trust_a': [2.0, 4.0]},
        'same': {'trust_b': 'trust_a'}}], 'tau': 1, **TINY})
    cfgs = [c.session_config(plan.base, 0).method for c in plan.combinations]
    assert [(m.assessment, m.trust_a, m.trust_b, m.trust_forget) for m in cfgs] == [
        ('trust', 2, 2, 0.5), ('trust', 4, 4, 0.5)]
    assert [c.variant for c in plan.combinations] == ['a=2', 'a=4']
    assert beyond.trust_label({**TRUST, 'trust_a': 2.0, 'trust_b': 2.0,
                               'trust_forget': 0.5}) == 'thr 0.25, a=b 2, λ 0.5, probe 10'


def test_meets_and_pareto() -> None:
    from ccrl_ros.analysis.sweeps import beyond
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


GRID_LABEL = 'thr {trust_threshold:g}, a=b {trust_a:g}, λ {trust_forget:g}, probe {trust_probe}'


def test_trust_lines_tiny(tmp_path) -> None:
    from ccrl_ros.analysis.sweeps import beyond
    trust = results(tmp_path, 'trust', advisors=SKILLS, variants=REFS + [
        {'label': 'trust_probe = {trust_probe:g}', 'method': TRUST,
         'grid': {'trust_probe': [0, 10]}}])
    grid = results(tmp_path, 'grid', tau=[0.01, 1], variants=[
        {'label': GRID_LABEL, 'method': TRUST, 'same': {'trust_b': 'trust_a'},
         'grid': {'trust_threshold': [0.0, 1.0], 'trust_a': [1.0], 'trust_forget': [0.9],
                  'trust_probe': [0]}}])
    lines = beyond.trust_lines(trust, grid, 'the command')
    text = '\n'.join(lines)
    assert lines[0] == '## Trust parameters'
    assert '| trust_probe = 10 (default) |' in text and '| trust_probe = 0 |' in text
    assert 'Of 2 settings:' in text and '#### Full view' in text
    # threshold 0 never distrusts the expert, threshold 1 always: both are on the curve
    assert '| thr 0, a=b 1, λ 0.9, probe 0' in text and '| thr 1, a=b 1, λ 0.9, probe 0' in text
    assert all(line.count('|') == 4 for line in lines if line.startswith('| thr '))
    assert not any(line.startswith(('### Limited', '#### Both')) for line in lines)
    assert 'alone: `the command`' in lines[-2]


def test_trust_lines_both_views_show_the_other_taus(tmp_path) -> None:
    """The criteria judge the expert and random advisors; the rows shown get every τ."""
    from ccrl_ros.analysis.sweeps import beyond
    skills = [SKILLS[0], {'label': '0.3', 'tau': 0.3}] + SKILLS[1:]
    views = ['full', 'limited']
    trust = results(tmp_path, 'trust', advisors=skills, views=views, variants=REFS + [
        {'label': 'trust_threshold = {trust_threshold:g}', 'method': TRUST,
         'grid': {'trust_threshold': [0.0]}}])
    grid = results(tmp_path, 'grid', tau=[0.01, 0.3, 1], views=views, variants=[
        {'label': GRID_LABEL, 'method': TRUST, 'same': {'trust_b': 'trust_a'},
         'grid': {'trust_threshold': [0.0, 0.5], 'trust_a': [1.0], 'trust_forget': [0.5],
                  'trust_probe': [10]}}])
    lines = beyond.trust_lines(trust, grid, 'the command')
    assert '#### Both views' in lines and '#### Limited view' in lines
    rows = [line for line in lines if line.startswith('| thr ') or ' (reference) |' in line]
    assert rows and all(line.count(' / ') >= 3 * 2 for line in rows)   # three τ cells each
    both = lines.index('#### Both views')
    assert any(line.startswith('Settings that keep SP') for line in lines[both:])


def test_importance_thresholds_span_early_advising_to_autonomous(tmp_path) -> None:
    """Threshold 0: every state is important, as early advising; a threshold above every Q
    range: never advised, the autonomous learner."""
    from ccrl_ros.analysis.sweeps import beyond
    res = results(tmp_path, 'importance', views=['limited'], tau=[0.3], variants=[
        {'label': 'Autonomous', 'method': {'method': 'autonomous'}},
        {'label': 'Early advising (reference)', 'method': {'method': 'early'}},
        {'label': 'Importance advising, importance = {importance:g}',
         'method': {'method': 'importance'}, 'grid': {'importance': [0.0, 100.0]}},
        {'label': 'Mistake correcting, importance = {importance:g}',
         'method': {'method': 'mistake'}, 'grid': {'importance': [100.0]}},
        {'label': 'Ask important, student_importance = {student_importance:g}',
         'method': {'method': 'ask_important'}, 'grid': {'student_importance': [100.0]}}])
    lines = beyond.importance_lines(res)
    rows = {line.split(' | ')[0][2:]: line.split(' | ')[1].rstrip(' |')
            for line in lines if line.startswith('| ') and ' / ' in line}
    sp = {k: v.split(' / ') for k, v in rows.items()}
    assert sp['Importance advising, importance = 0'] == sp['Early advising (reference)']
    auto = beyond.measure(res.cell('Autonomous', 'limited', 0.3))
    for k in ('Importance advising, importance = 100', 'Mistake correcting, importance = 100',
              'Ask important, student_importance = 100'):
        assert sp[k] == [f"{auto['sp']:.1f}", '0'], k


def test_splice_keeps_hand_written_text_and_replaces_sections() -> None:
    from ccrl_ros.analysis.sweeps import beyond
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


@pytest.fixture(scope='module')
def beyond_results(tmp_path_factory) -> str:
    """Every beyond sweep file at a tiny size, run by the study's runner."""
    from ccrl_ros.studies import beyond
    out = str(tmp_path_factory.mktemp('beyond'))
    names = [n for n in beyond.analysis.SWEEPS if n != 'trust_grid']
    beyond.run_sweeps(out, names, {'sessions': 3, 'episodes': 30, 'seed': 7}, progress=False)
    return out


def test_team_lines_tuned_trust_rows(beyond_results) -> None:
    """The several-advisors table has a row per team and method, the tuned trust setting
    included, with per-advisor distrust for the trust rows."""
    import os

    from ccrl_ros.analysis.sweeps import beyond
    res = beyond.Results(os.path.join(beyond_results, 'teams'))
    lines = beyond.team_lines(res)
    rows = [line for line in lines if line.startswith('| ') and ' % |' in line]
    assert len(rows) == 3 * 6 == len(res.teams) * len(res.variants)
    assert all(line.count(' | ') == 6 for line in rows)
    tuned = 'CCRL, trust thr 0.45, λ 0.8, probe 10'
    assert [line.split(' | ')[0][2:] for line in rows if f'| {tuned} |' in line] == list(
        res.teams)
    for line in rows:
        refusal = line.split(' | ')[5]
        assert (refusal == '–') == ('no assessment' in line), line


def test_runner_reads_finished_sweeps_and_refuses_other_sizes(beyond_results) -> None:
    """A second --run with the same sizes runs nothing; other sizes are refused (one line)."""
    import os

    from ccrl_ros.errors import ConfigError
    from ccrl_ros.studies import beyond
    stamp = os.path.getmtime(os.path.join(beyond_results, 'teams', 'sessions.parquet'))
    beyond.run_sweeps(beyond_results, ['teams'], {'sessions': 3, 'episodes': 30, 'seed': 7},
                      progress=False)
    assert os.path.getmtime(os.path.join(beyond_results, 'teams', 'sessions.parquet')) == stamp
    with pytest.raises(ConfigError, match=r'holds another sweep') as err:
        beyond.run_sweeps(beyond_results, ['teams'], {'sessions': 4}, progress=False)
    assert '\n' not in str(err.value)
    from ccrl_ros.cli import beyond as beyond_cli
    assert beyond_cli.main(['--results', beyond_results, '--sessions', '4', '--quiet']) == 2


def test_budget_only_build_splices_one_section(beyond_results, tmp_path) -> None:
    """--budget-only rebuilds just its section of an existing doc from the results."""
    from ccrl_ros.cli import beyond
    doc = tmp_path / 'beyond.md'
    doc.write_text('# Hand\n\ntext\n\n## Baseline budget\n\nOLD TABLE\n\n## Other\n\nkept\n',
                   encoding='utf-8')
    assert beyond.main(['--results', beyond_results, '--budget-only', '--out', str(doc),
                        '--quiet']) == 0
    text = doc.read_text(encoding='utf-8')
    assert 'OLD TABLE' not in text and '## Other\n\nkept' in text and '# Hand\n\ntext' in text
    assert '### Limited view, τ = 1' in text and '--budget-only --out docs/beyond.md' in text


def test_trust_replay_matches_the_recorded_distrust() -> None:
    """With one advisor the replayed posterior is below the threshold no later than the first
    distrusted episode the engine recorded (the replay itself checks every mode)."""
    from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
    from ccrl_ros.core import rng
    from ccrl_ros.engine.batch import WorldCache, run_batch
    from ccrl_ros.engine.sweep.run import trust_replay
    cache = WorldCache()
    method = MethodConfig(method='ccrl', omega=math.inf, assessment='trust',
                          trust_threshold=0.45, trust_forget=0.8, trust_probe=10)
    expert, novice = AdvisorConfig(tau=0.01, view='limited'), AdvisorConfig(tau=1.0)

    def configs(team: tuple[AdvisorConfig, ...], n: int, episodes: int) -> list[SessionConfig]:
        return [SessionConfig(world='I', episodes=episodes, method=method, advisors=team,
                              seed=rng.session_seed(TINY['seed'], 0, i)) for i in range(n)]
    res = run_batch(configs((novice,), 6, 80), engine='numba', cache=cache)
    first, end = trust_replay(res, cache)
    assert first.shape == end.shape == (6, 1)
    assert res.rejected_at.any()
    for i, rejected in enumerate(res.rejected_at):
        if rejected:
            assert 0 < first[i, 0] <= rejected
    team = run_batch(configs((expert, novice), 4, 60), engine='numba', cache=cache)
    first2, end2 = trust_replay(team, cache)
    assert first2.shape == (4, 2) and not (end2 & (first2 == 0)).any()


def test_budget_section_spends_at_most_the_budget(tmp_path) -> None:
    """Budget 0 is the autonomous learner; no session's HS exceeds its budget; early advising
    in the full view spends exactly its (small) budget in every session; every row is there."""
    from ccrl_ros.analysis.sweeps import beyond
    methods = {'Early advising': {'method': 'early'},
               'Ask uncertain (Ψ=1)': {'method': 'ask_uncertain', 'psi': 1}}

    def sweep(name: str, budgets: list[int], views: list[str], taus: list[float]):
        return results(tmp_path, name, views=views, tau=taus, variants=[
            {'label': 'Autonomous', 'method': {'method': 'autonomous'}},
            {'label': 'CCRL, no assessment', 'method': {'method': 'ccrl', 'omega': 'inf'}},
            {'label': 'CCRL, count Ω=1', 'method': {'method': 'ccrl', 'omega': 1}}] + [
            {'label': label + beyond.BUDGET_SUFFIX, 'method': m, 'grid': {'budget': budgets}}
            for label, m in methods.items()])
    budgets = (0, 3, 40)
    res = sweep('budget', list(budgets), ['full', 'limited'], [0.01, 1.0])
    rows = beyond.budget_rows(res)
    keys = {(ref, None) for ref in beyond.BUDGET_REFS} | {
        (label, b) for label in methods for b in budgets}
    for (view, tau), block in rows.items():
        assert set(block) == keys, (view, tau)
        auto = beyond.measure(res.cell('Autonomous', view, tau))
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
    assert rows[('full', 0.01)][('Early advising', 40)]['last_advised'] == 0.0
    lines = beyond.budget_lines(sweep('budget2', [0, 3, 10000], ['full'], [0.01]), 'cmd')
    assert lines[0] == '## Baseline budget' and '### Full view, τ = 0.01' in lines
    table = [line for line in lines if line.startswith('| ') and not line.startswith('| method')]
    assert len(table) == len(beyond.BUDGET_REFS) + len(methods)
    assert all(line.count('|') == 3 + 4 for line in table)
    early_row = next(line for line in table if line.startswith('| Early advising |'))
    cells = [c.strip() for c in early_row.split('|')[1:-1]]
    assert cells[1] == ''                                            # no 'no budget' cell
    assert [c.split(' / ')[1] for c in cells[2:4]] == ['0', '3']     # HS at budgets 0 and 3
    # 10000 steps outlast 40 episodes: every last episode is advised (the mark); budget 0 and
    # 3 leave the learner alone from the start
    assert cells[4].endswith('†') and not cells[2].endswith(('†', '‡'))
    assert not cells[3].endswith(('†', '‡'))


def test_the_analysis_only_reads() -> None:
    """analysis/sweeps/beyond.py runs no session: it imports neither the batch engine nor the sweep
    runner, only the store's reader (the runner is studies/beyond.py)."""
    import ast

    from ccrl_ros.analysis.sweeps import beyond
    with open(beyond.__file__, encoding='utf-8') as fh:
        tree = ast.parse(fh.read())
    names = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    names |= {a.name for node in ast.walk(tree) if isinstance(node, ast.Import)
              for a in node.names}
    assert 'ccrl_ros.engine.sweep.store' in names
    assert not {n for n in names if n and (n.startswith('ccrl_ros.engine.batch')
                                           or n in ('ccrl_ros.engine.sweep',
                                                    'ccrl_ros.engine.sweep.run'))}
    assert not [node for node in ast.walk(tree)
                if isinstance(node, ast.Name) and node.id in ('run_batch', 'run_sweep')]
