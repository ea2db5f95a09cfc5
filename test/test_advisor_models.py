"""The advisor-model records (ccrl_ros.records.advisor_models) are the one list every layer reads:
the config, the reference advisor, the kernels' packing, the skill fit and the collaboration
search. A dummy model written into the record file alone is accepted, answers, is fitted and
simulated; the compiled kernels refuse it until it has their branch."""
from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import textwrap

import pytest

from ccrl_ros import config
from ccrl_ros.analysis.advisor import advisor_fit
from ccrl_ros.config import AdvisorConfig
from ccrl_ros.core import advisor
from ccrl_ros.records import advisor_models
from ccrl_ros.engine import kernels, packing
from ccrl_ros.studies import advisor_match


def test_config_the_fit_and_the_kernels_list_every_record_and_nothing_else() -> None:
    names = advisor_models.NAMES
    assert [m.code for m in advisor_models.ALL] == list(range(len(names)))
    assert config.ADVISOR_MODELS == names == advisor_fit.MODELS == tuple(advisor_fit.PARAMS)
    assert AdvisorConfig.field_meta('model')['choices'] == names
    assert advisor.MODEL_CODES == {m.name: m.code for m in advisor_models.ALL}
    assert sorted(kernels.ADVISOR_MODEL_CODES) == list(range(len(names)))
    assert [packing.model_code(n) for n in names] == list(range(len(names)))
    fields = {f.name for f in dataclasses.fields(AdvisorConfig)}
    for m in advisor_models.ALL:
        assert set(m.uses) <= set(advisor_models.FIELDS) <= fields, m.name
        assert advisor_fit.PARAMS[m.name] == tuple(p.name for p in m.fit)
        assert {p.field for p in m.fit} <= set(m.uses), m.name
        assert m.spans is None or m.spans in advisor_fit.PARAMS[m.name], m.name
        assert f'{m.name} = {m.describe}' in AdvisorConfig.field_meta('model')['doc']
        # The phrase of a simulated advisor gives the value of every parameter it reads.
        point = advisor_match.SkillPoint('x', AdvisorConfig(model=m.name))
        assert len(re.findall(r'\d+(?:\.\d+)?', point.text)) == len(m.uses), point.text
        # match.json's point holds every parameter the model reads (it once listed them by
        # hand: a new model's own parameter would have been left out).
        written = point.as_dict()
        assert {'model', 'view', *m.uses} <= set(written), (m.name, written)
        assert all(written[k] == getattr(point.advisor, k) for k in m.uses), m.name
    for name, spec in advisor_models.FIELDS.items():
        assert dict(AdvisorConfig.field_meta(name)) == dict(spec)


# A model the house does not have, written as a developer would add it to the record file:
# the best move by Q* with probability rho, else the worst. Its code is the next index, so the
# test still holds once a real model has been added after adversarial.
DUMMY_RECORD = """
    AdvisorModel(
        'lazy', 'Lazy', NEXT_CODE, 'the best move by Q* with probability rho, else the worst move',
        ('rho',), answer=lambda a, row, u, episode, step: (a.best(row) if u < a.config.rho
                                                           else a.worst(row)),
        fit=(_RHO,), loglik=lambda d, p: d.floored_loglik(
            p['rho'] * d.best_share + (1.0 - p['rho']) * d.worst_share),
        probs=lambda d, p: (p['rho'] * d.optimal / d.optimal.sum(axis=1, keepdims=True)
                            + (1.0 - p['rho']) * d.worst / d.worst.sum(axis=1, keepdims=True)),
        text='lazy ρ = {rho:.3g}', spans='rho'),
"""

SCRIPT = textwrap.dedent('''
    import importlib.util, json, sys
    import ccrl_ros.core
    spec = importlib.util.find_spec('ccrl_ros.records.advisor_models')
    src = open(spec.origin, encoding='utf-8').read()
    marker = ')\\n"""Every model, in kernel-code order'
    assert src.count(marker) == 1
    src = src.replace(marker, sys.argv[1] + marker)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    exec(compile(src, spec.origin, 'exec'), module.__dict__)
    ccrl_ros.records.advisor_models = module

    from ccrl_ros.analysis.advisor.advisor_fit import MODELS, Answer, estimate_skill
    from ccrl_ros.config import ADVISOR_MODELS, AdvisorConfig, SessionConfig
    from ccrl_ros.core.advisor import SimulatedAdvisor
    from ccrl_ros.core.learner import greedy_action
    from ccrl_ros.core.advisor import worst_action
    from ccrl_ros.core.world import load_world, optimal_q
    from ccrl_ros.engine.batch import run_batch
    from ccrl_ros.errors import ConfigError
    from ccrl_ros.studies.advisor_match import skill_points

    cfg = SessionConfig.from_mapping({'advisor': {'model': 'lazy', 'rho': 0.7},
                                      'method': {'method': 'ccrl'}, 'episodes': 30, 'seed': 3})
    trans = load_world('I').compile(cfg.env)
    q = optimal_q(trans, cfg.advisor.gamma)
    adv = SimulatedAdvisor.build(trans, cfg.advisor, 11, q_star=q, episodes=cfg.episodes)
    states = [s for s in range(q.shape[0]) if q[s].max() > q[s].min() and s != trans.goal]
    answers, best, worst = [], 0, 0
    for i in range(3000):
        s = states[i % len(states)]
        move = adv.advise(s, 1 + i // 100, i % 100)
        best += move == greedy_action(q[s])
        worst += move == worst_action(q[s])
        answers.append(Answer(state=s, move=move, episode=1 + i // 100))
    est = estimate_skill(trans, cfg.advisor.gamma, answers, n_episodes=30, q_star=q)
    rho = est.fits['lazy'].params['rho']
    points = skill_points(est, 'full', cfg.advisor.gamma, model='best')
    reference = run_batch([cfg], engine='reference')
    try:
        run_batch([cfg], engine='numba')
        refused = ''
    except ConfigError as e:
        refused = str(e)
    print(json.dumps({
        'config': list(ADVISOR_MODELS), 'fit': list(MODELS),
        'doc': AdvisorConfig.field_meta('model')['doc'],
        'best': int(best), 'worst': int(worst), 'n': len(answers),
        'best_model': est.best, 'rho': [rho.low, rho.value, rho.high],
        'points': [[p.label, p.advisor.model, p.advisor.rho, p.text] for p in points],
        'helped': int(reference.helped.sum()), 'refused': refused}))
''')


def test_a_dummy_model_from_its_record_alone_is_accepted_answers_and_is_fitted() -> None:
    record = DUMMY_RECORD.replace('NEXT_CODE', str(len(advisor_models.ALL)))
    out = subprocess.run([sys.executable, '-c', SCRIPT, record], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got['config'] == got['fit'] == list(advisor_models.NAMES) + ['lazy']
    assert 'lazy = the best move by Q* with probability rho, else the worst move' in got['doc']
    # Every answer is the best or the worst move, the best about 70 % of them.
    assert got['best'] + got['worst'] == got['n']
    assert 0.65 < got['best'] / got['n'] < 0.75
    low, value, high = got['rho']
    assert got['best_model'] == 'lazy' and low <= 0.7 <= high and abs(value - 0.7) < 0.05
    # The collaboration search simulates the estimate and its interval's ends, as lazy.
    assert [p[0] for p in got['points']] == ['estimate', 'interval low', 'interval high']
    assert {p[1] for p in got['points']} == {'lazy'}
    assert [p[2] for p in got['points']] == [value, low, high]
    assert got['points'][0][3] == f'lazy ρ = {value:.3g}'
    # The reference session runs with it; the compiled kernels, without its branch, refuse it.
    assert got['helped'] > 0
    compiled = [m.name for m in advisor_models.ALL if m.code in kernels.ADVISOR_MODEL_CODES]
    assert got['refused'].startswith("advisor.model: got 'lazy': the compiled kernels answer "
                                     'only as ' + ', '.join(compiled)), got['refused']


def test_a_record_numbered_like_another_or_named_twice_is_refused() -> None:
    from ccrl_ros.records import check_codes, methods
    check_codes(advisor_models.ALL, 'AdvisorModel')
    check_codes(methods.ALL, 'Method')
    n = len(advisor_models.ALL)
    # A new model given the last one's code would run as that one in the compiled kernels.
    copy = dataclasses.replace(advisor_models.ALL[-1], name='lazy', code=n - 1)
    with pytest.raises(ValueError) as err:
        check_codes(advisor_models.ALL + (copy,), 'AdvisorModel')
    assert str(err.value) == (f"AdvisorModel.code of 'lazy': got {n - 1}, expected {n} "
                              '(its index in ALL)')
    twice = dataclasses.replace(methods.ALL[0], code=len(methods.ALL))
    with pytest.raises(ValueError, match=r"^Method.name: 'autonomous' twice in ALL$"):
        check_codes(methods.ALL + (twice,), 'Method')
