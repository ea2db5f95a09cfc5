"""Every value a numeric field allows computes (issue 16): at each end of each field's range
(``config.py`` field metadata, the one place ranges live), and with the ends combined, a
session runs in the reference core and in the numba engine, the two agree bit for bit, and the
Q table stays finite. Pure: no ROS.

An open end is probed with the nearest float inside it (``(0, 1]``: 5e-324), an unbounded end
with the largest float. Sessions are short (6 episodes of at most 60 steps), except where the
field is the step limit itself.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any

import numpy as np
import pytest

from ccrl_ros.config import (TAU_MIN, AdvisorConfig, EnvConfig, LearnerConfig, MethodConfig,
                             SessionConfig)
from ccrl_ros.core.advisor import SimulatedAdvisor, degrading_inv_tau
from ccrl_ros.core.learner import greedy_action, inverse_temperature
from ccrl_ros.core.world import load_world, optimal_q
from ccrl_ros.engine.batch import WorldCache, run_batch
from ccrl_ros.engine.kernels import advisor_tables
from ccrl_ros.errors import ConfigError

SECTIONS = {'env': EnvConfig, 'learner': LearnerConfig, 'advisor': AdvisorConfig,
            'method': MethodConfig}
# What else a field needs set for its value to be used in the session.
CONTEXT: dict[str, dict[str, Any]] = {
    'advisor.rho': {'advisor': {'model': 'reliable'}},
    'advisor.tau_end': {'advisor': {'model': 'degrading'}},
    'method.psi': {'method': {'method': 'combined'}},
    'method.budget': {'method': {'method': 'importance'}},
    'method.importance': {'method': {'method': 'mistake'}},
    'method.student_importance': {'method': {'method': 'ask_important'}},
    'method.trust_a': {'method': {'assessment': 'trust'}},
    'method.trust_b': {'method': {'assessment': 'trust'}},
    'method.trust_forget': {'method': {'assessment': 'trust'}},
    'method.trust_threshold': {'method': {'assessment': 'trust'}},
    'method.trust_probe': {'method': {'assessment': 'trust', 'trust_threshold': 0.9}},
}
EPISODES = 6
MAX_STEPS = 60


def ends(meta: dict[str, Any]) -> list[float]:
    """The extreme allowed values of a numeric field."""
    out = []
    for bound, is_open, toward in ((meta['lo'], meta['lo_open'], math.inf),
                                   (meta['hi'], meta['hi_open'], -math.inf)):
        if bound is None:
            value = sys.float_info.max if toward == -math.inf else -sys.float_info.max
        else:
            value = math.nextafter(bound, toward) if is_open else bound
        if meta['kind'] == 'int':
            value = int(bound if not is_open else bound + (1 if toward > 0 else -1))
        out.append(value)
    if meta.get('inf_ok'):
        out.append(math.inf)
    return out


def extreme_cases() -> list[tuple[str, Any]]:
    cases: list[tuple[str, Any]] = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if f.metadata.get('kind') in ('int', 'float'):
                cases.extend((f'{section}.{f.name}', v) for v in ends(dict(f.metadata)))
    for f in dataclasses.fields(SessionConfig):
        if f.name == 'seed':
            cases.extend(('seed', v) for v in ends(dict(f.metadata)))
    return cases


def session(name: str, value: Any, **extra: Any) -> SessionConfig:
    data: dict[str, Any] = {'episodes': EPISODES, 'seed': 5, 'env': {'max_steps': MAX_STEPS}}
    for section, fields in CONTEXT.get(name, {}).items():
        data.setdefault(section, {}).update(fields)
    for section, fields in extra.items():
        data.setdefault(section, {}).update(fields)
    section, _, field = name.rpartition('.')
    (data.setdefault(section, {}) if section else data)[field] = value
    return SessionConfig.from_mapping(data)


COMBINED: dict[str, dict[str, Any]] = {
    # Every magnitude at its largest at once: Q* and Q at their largest, the softmax sharpest.
    'largest rewards': dict(env={'reward_goal': 1e6, 'reward_collision': 1e6,
                                 'reward_step': 1e6, 'max_steps': MAX_STEPS},
                            learner={'gamma': 1.0, 'alpha': 1.0, 'beta': 10.0},
                            advisor={'gamma': 1.0, 'tau': TAU_MIN}),
    'smallest rewards': dict(env={'reward_goal': -1e6, 'reward_collision': -1e6,
                                  'reward_step': -1e6, 'max_steps': MAX_STEPS},
                             learner={'gamma': 1.0, 'beta': 10.0},
                             advisor={'gamma': 1.0, 'tau': TAU_MIN},
                             method={'method': 'combined', 'psi': sys.float_info.max}),
    'tiny everything': dict(learner={'alpha': 5e-324, 'beta': 5e-324, 'gamma': 0.0},
                            advisor={'tau': 1000.0, 'gamma': 0.0},
                            method={'lam': 5e-324, 'assessment': 'trust', 'trust_a': 5e-324,
                                    'trust_b': 5e-324, 'trust_forget': 5e-324}),
}


def configs() -> tuple[list[str], list[SessionConfig]]:
    names, cfgs = [], []
    for name, value in extreme_cases():
        if name == 'env.max_steps' and value > MAX_STEPS:
            names.append(f'{name}={value}')
            cfgs.append(session(name, value, method={'method': 'autonomous'}))
            continue
        names.append(f'{name}={value!r}')
        cfgs.append(session(name, value))
    for label, extra in COMBINED.items():
        names.append(label)
        cfgs.append(session('seed', 5, **extra))
    return names, cfgs


def test_every_end_of_every_range_computes_in_both_engines() -> None:
    names, cfgs = configs()
    assert len(cfgs) > 50
    cache = WorldCache()
    ref = run_batch(cfgs, engine='reference', keep_q=True, cache=cache)
    fast = run_batch(cfgs, engine='numba', keep_q=True, cache=cache)
    assert ref.q is not None and fast.q is not None
    for i, name in enumerate(names):
        assert np.isfinite(ref.q[i]).all(), name
        for array in ('steps', 'reached', 'mode', 'helped', 'requests', 'unavailable', 'ml',
                      'rejected_at', 'converged_at', 'greedy_length', 'q'):
            a, b = getattr(ref, array)[i], getattr(fast, array)[i]
            assert np.array_equal(a, b), (name, array)
        assert (ref.steps[i] >= 1).all(), name
    for key in {(c.world, c.env, c.advisor.gamma) for c in cfgs}:
        assert np.isfinite(cache._qstar[key]).all(), key
    # The advisor's softmax weights, as both engines compute them (advisor_tables is the
    # kernels' precomputation of softmax_choice): finite, the best action's weight 1.
    for cfg in cfgs:
        q_star = cache.q_star(cfg)
        for tau in {cfg.advisor.tau, cfg.advisor.tau_end}:
            cum, _last = advisor_tables(q_star, 1.0 / tau)
            assert np.isfinite(cum).all() and (cum[:, -1] >= 1.0).all(), (cfg, tau)


def test_the_temperatures_stay_finite_at_the_ends() -> None:
    """1/T = n^beta at the longest session and the largest beta; the degrading advisor's
    1/tau_n between the ends of tau."""
    episodes = SessionConfig.field_meta('episodes')['hi']
    beta = LearnerConfig.field_meta('beta')['hi']
    assert math.isfinite(inverse_temperature(episodes, beta))
    for tau, tau_end in ((TAU_MIN, 1000.0), (1000.0, TAU_MIN), (TAU_MIN, TAU_MIN)):
        for n in (1, episodes // 2, episodes):
            assert math.isfinite(degrading_inv_tau(tau, tau_end, n, episodes))


@pytest.mark.parametrize('world', ['I', 'II'])
def test_the_lowest_tau_is_the_greedy_advisor(world: str) -> None:
    """At TAU_MIN the softmax gives every action but the best weight 0: the advisor is
    exactly greedy in both paper worlds, so no lower tau is needed."""
    trans = load_world(world).compile(EnvConfig())
    q_star = optimal_q(trans, 0.9)
    advisor = SimulatedAdvisor.build(trans, AdvisorConfig(tau=TAU_MIN), seed=1, q_star=q_star)
    for s in range(q_star.shape[0]):
        row = q_star[s]
        if np.count_nonzero(row == row.max()) > 1:
            continue  # ties share the probability
        assert all(advisor.advise(s, e, 0) == greedy_action(row) for e in range(1, 20))


@pytest.mark.parametrize('section,field,value', [
    ('advisor', 'tau', 5e-324), ('advisor', 'tau', 9.9e-7), ('advisor', 'tau_end', 1e-300),
    ('env', 'reward_goal', 1e308), ('env', 'reward_step', -1.5e6),
    ('learner', 'alpha', 0.0), ('learner', 'beta', 10.5), ('method', 'k', 0),
    ('learner', 'gamma', 10 ** 400),
])
def test_values_outside_a_range_are_refused(section: str, field: str, value: Any) -> None:
    with pytest.raises(ConfigError, match=rf'^{section}\.{field}: got .*, allowed '):
        SessionConfig.from_mapping({section: {field: value}})
