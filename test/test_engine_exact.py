"""The numba engine gives exactly the reference's sessions (ccrl_ros.core.session.run_session).

For every method, both views and a range of rule and parameter settings, each session run by
the kernels must match the reference for the same seed: every episode's steps, result, mode,
helped steps, requests, unavailable answers and ML, the rejection and convergence episodes, the
greedy path and the final Q table bit for bit. The reference runs ~200k steps/s, so sessions are
short (60-80 episodes) and few seeds are used; the settings are chosen so that the interesting
branches (rejection, convergence, unanswered requests, terminating collisions) actually occur,
which ``test_branches_are_exercised`` checks.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ccrl_ros.config import (ADVISING_METHODS, AdvisorConfig, EnvConfig, LearnerConfig,
                             METHODS, MethodConfig, SessionConfig, VIEWS)
from ccrl_ros.core.session import SessionResult, run_session
from ccrl_ros.engine.batch import BatchResult, WorldCache, run_batch

CACHE = WorldCache()
SEEDS = (3, 11, 2024)

# name -> (episodes, SessionConfig overrides); each entry is run for every method and view.
SETTINGS: dict[str, tuple[int, dict[str, Any]]] = {
    'default': (60, {}),
    'omega_inf': (60, {'method': {'omega': math.inf}}),
    'warmup_guided': (60, {'method': {'warmup': 'guided'}}),
    'convergence_literal': (60, {'method': {'convergence': 'literal', 'k': 3}}),
    'convergence_off': (60, {'method': {'convergence': 'off'}}),
    'not_sticky': (80, {'learner': {'beta': 0.7},
                        'method': {'convergence_sticky': False, 'k': 2, 'lam': 0.2}}),
    'collision_terminate': (60, {'env': {'collision': 'terminate'}}),
    'wall_collide': (60, {'env': {'wall': 'collide'}}),
    'failed_cost_steps': (60, {'env': {'collision': 'terminate', 'max_steps': 120},
                               'method': {'failed_cost': 'steps'}}),
    'mislead_any_guided': (60, {'method': {'mislead_needs_help': False, 'psi': 0.3}}),
    'bad_advisor': (60, {'advisor': {'tau': 1.0}, 'method': {'omega': 0.0, 'lam': 0.3}}),
    'world_II': (60, {'world': 'II', 'learner': {'beta': 0.7}, 'advisor': {'tau': 0.1}}),
    'learner_params': (60, {'learner': {'alpha': 0.5, 'gamma': 0.95, 'beta': 1.0},
                            'advisor': {'tau': 0.3, 'gamma': 0.95},
                            'method': {'k': 3, 'lam': 0.2, 'psi': 0.5, 'omega': 2.0}}),
    # Advisor models beyond the paper (ccrl_ros.core.advisor).
    'advisor_reliable': (60, {'advisor': {'model': 'reliable', 'rho': 0.6},
                              'method': {'psi': 0.5}}),
    'advisor_degrading': (60, {'advisor': {'model': 'degrading', 'tau_end': 1.0},
                               'method': {'omega': math.inf}}),
    'advisor_adversarial': (60, {'advisor': {'model': 'adversarial', 'rho': 0.3, 'tau': 0.05},
                                 'method': {'omega': 3.0, 'psi': 0.5}}),
    # The trust assessment (Supervisor's docstring): an expert, and a poor advisor that is
    # distrusted, probed and (with a high forgetting rate) sometimes re-accepted.
    'trust': (60, {'method': {'assessment': 'trust'}}),
    'trust_bad_advisor': (80, {'advisor': {'tau': 1.0},
                               'method': {'assessment': 'trust', 'lam': 0.3, 'trust_probe': 4,
                                          'trust_forget': 0.6, 'trust_threshold': 0.4}}),
}

# The rule space of issue 14 (docs/choices.md, "The rules the fit searched"): every option
# that is not a default, alone or with the options it interacts with.
RULE_SETTINGS: dict[str, tuple[int, dict[str, Any]]] = {
    'collision_update_terminal': (60, {'env': {'collision_update': 'terminal'}}),
    'collision_update_terminal_wall': (60, {'env': {'collision_update': 'terminal',
                                                    'wall': 'collide'},
                                            'advisor': {'gamma': 0.95}}),
    'fov_small': (60, {'env': {'fov_scale': 0.5}}),
    'fov_large': (60, {'env': {'fov_scale': 2.0}, 'method': {'lam': 0.3}}),
    'sarsa': (60, {'learner': {'update': 'sarsa'}}),
    'sarsa_terminate': (60, {'learner': {'update': 'sarsa', 'gamma': 0.95},
                             'env': {'collision': 'terminate', 'max_steps': 80}}),
    'sarsa_advised_q': (60, {'learner': {'update': 'sarsa', 'advised_update': 'q_learning'},
                             'advisor': {'tau': 0.3}, 'method': {'lam': 0.3}}),
    'advised_none': (60, {'learner': {'advised_update': 'none'}, 'method': {'lam': 0.3}}),
    'advised_sarsa': (60, {'learner': {'advised_update': 'sarsa'},
                           'advisor': {'tau': 0.3}, 'method': {'psi': 0.5}}),
    'q_init_optimistic': (60, {'learner': {'q_init': 'optimistic', 'q_init_scale': 0.5}}),
    'q_init_pessimistic': (60, {'learner': {'q_init': 'pessimistic', 'q_init_scale': 0.3}}),
    'q_init_noise': (60, {'learner': {'q_init': 'noise', 'q_init_scale': 0.01}}),
    'ia_width_tried': (60, {'method': {'ia_width': 'tried', 'psi': 0.5}}),
    'ia_width_tried_sarsa': (60, {'method': {'ia_width': 'tried'},
                                  'learner': {'update': 'sarsa', 'advised_update': 'none',
                                              'q_init': 'noise', 'q_init_scale': 0.05}}),
    'mislead_before_run': (80, {'method': {'mislead_reference': 'before_run', 'lam': 0.3},
                                'advisor': {'tau': 0.3}}),
    'mislead_not_better': (60, {'method': {'mislead_compare': 'not_better', 'omega': 3.0,
                                           'lam': 0.9}}),
    'mislead_run_trust': (80, {'method': {'mislead_reference': 'before_run',
                                          'mislead_compare': 'not_better', 'lam': 0.3,
                                          'assessment': 'trust', 'trust_probe': 4},
                               'advisor': {'tau': 1.0}}),
    'temperature_performed': (60, {'learner': {'temperature_episode': 'performed'}}),
}
SETTINGS.update(RULE_SETTINGS)

# The budgeted action-advising baselines: name -> (episodes, overrides), run for every
# baseline and view (test_baselines_match_reference).
BASELINE_SETTINGS: dict[str, tuple[int, dict[str, Any]]] = {
    'default': (40, {}),
    'small_budget': (40, {'method': {'budget': 25, 'importance': 0.2, 'psi': 0.5,
                                     'student_importance': 0.1}}),
    'noisy_teacher': (40, {'advisor': {'tau': 0.3},
                           'method': {'budget': 2000, 'importance': 0.1}}),
    'adversarial_teacher': (40, {'advisor': {'model': 'adversarial', 'rho': 0.5},
                                 'learner': {'beta': 0.7}}),
    'rules_sarsa_tried': (40, {'learner': {'update': 'sarsa', 'advised_update': 'none'},
                               'method': {'ia_width': 'tried', 'budget': 200, 'psi': 0.5,
                                          'student_importance': 0.2}}),
    'rules_advised_sarsa': (40, {'learner': {'advised_update': 'sarsa', 'q_init': 'noise',
                                             'q_init_scale': 0.1},
                                 'env': {'collision_update': 'terminal'}}),
}


def make_config(episodes: int, overrides: dict[str, Any], method: str, view: str,
                seed: int) -> SessionConfig:
    """A SessionConfig from nested overrides plus the method, view and seed."""
    parts = {key: dict(value) for key, value in overrides.items() if isinstance(value, dict)}
    top = {key: value for key, value in overrides.items() if not isinstance(value, dict)}
    parts.setdefault('method', {})['method'] = method
    parts.setdefault('advisor', {})['view'] = view
    return SessionConfig(
        episodes=episodes, seed=seed, env=EnvConfig(**parts.get('env', {})),
        learner=LearnerConfig(**parts.get('learner', {})),
        advisor=AdvisorConfig(**parts['advisor']), method=MethodConfig(**parts['method']),
        **top)


def reference(cfg: SessionConfig) -> SessionResult:
    return run_session(cfg, CACHE.world(cfg.world), CACHE.transitions(cfg), CACHE.q_star(cfg))


def assert_same_session(batch: BatchResult, i: int, ref: SessionResult) -> None:
    """Row ``i`` of the batch equals the reference session, field by field, Q bit for bit."""
    cfg = ref.config
    tag = f'{cfg.method.method}/{cfg.advisor.view}/seed {cfg.seed}'
    for name in ('steps', 'reached', 'mode', 'helped', 'requests', 'unavailable', 'ml'):
        want = np.array([getattr(e, name) for e in ref.episodes])
        got = getattr(batch, name)[i]
        if not np.array_equal(got, want):
            first = int(np.flatnonzero(got != want)[0])
            raise AssertionError(f'{tag}: {name} differs first at episode {first + 1}: '
                                 f'engine {got[first]}, reference {want[first]}')
    assert batch.rejected_at[i] == ref.rejected_at, tag
    assert batch.converged_at[i] == ref.converged_at, tag
    assert batch.greedy_length[i] == ref.greedy_length, tag
    assert batch.optimal_length[i] == ref.optimal_length, tag
    assert batch.q is not None
    # Compare the bits, so -0.0 against 0.0 (or a NaN) would count as a difference.
    assert np.array_equal(batch.q[i].view(np.uint64), ref.q.view(np.uint64)), f'{tag}: Q'


_SEEN: dict[str, int] = {'rejected': 0, 'converged': 0, 'unavailable': 0, 'collision_end': 0,
                         'unconverged_after': 0}


@pytest.mark.parametrize('setting', sorted(SETTINGS))
def test_engine_matches_reference(setting: str) -> None:
    episodes, overrides = SETTINGS[setting]
    configs = [make_config(episodes, overrides, method, view, seed)
               for method in METHODS for view in VIEWS for seed in SEEDS]
    batch = run_batch(configs, engine='numba', keep_q=True, cache=CACHE)
    for i, cfg in enumerate(configs):
        ref = reference(cfg)
        assert_same_session(batch, i, ref)
        _SEEN['rejected'] += ref.rejected_at > 0
        _SEEN['converged'] += ref.converged_at > 0
        _SEEN['unavailable'] += sum(e.unavailable for e in ref.episodes) > 0
        _SEEN['collision_end'] += any(not e.reached and e.steps < cfg.env.max_steps
                                      for e in ref.episodes)
        modes = [e.mode for e in ref.episodes]
        if ref.converged_at and not cfg.method.convergence_sticky:
            _SEEN['unconverged_after'] += any(m != 3 for m in modes[ref.converged_at:])


_SEEN_BASELINES: dict[str, int] = {'budget_spent': 0, 'uncorrected': 0, 'unavailable': 0}


@pytest.mark.parametrize('setting', sorted(BASELINE_SETTINGS))
def test_baselines_match_reference(setting: str) -> None:
    episodes, overrides = BASELINE_SETTINGS[setting]
    configs = [make_config(episodes, overrides, method, view, seed)
               for method in ADVISING_METHODS for view in VIEWS for seed in SEEDS[:2]]
    batch = run_batch(configs, engine='numba', keep_q=True, cache=CACHE)
    for i, cfg in enumerate(configs):
        ref = reference(cfg)
        assert_same_session(batch, i, ref)
        _SEEN_BASELINES['budget_spent'] += ref.hs == cfg.method.budget
        _SEEN_BASELINES['unavailable'] += sum(e.unavailable for e in ref.episodes) > 0
        if cfg.method.method == 'mistake':
            _SEEN_BASELINES['uncorrected'] += ref.requests - sum(
                e.unavailable for e in ref.episodes) > ref.hs
    if setting == sorted(BASELINE_SETTINGS)[-1] and len(_SEEN_BASELINES) == 3:
        for name, count in _SEEN_BASELINES.items():
            assert count > 0, f'no baseline session showed {name}'


@pytest.mark.parametrize('setting', sorted(RULE_SETTINGS))
def test_every_rule_option_changes_sessions(setting: str) -> None:
    """Each option of the rule space is wired: against the same sessions under the default
    rules (the setting's other overrides kept), some session differs in the engine. With the
    reference-equality test above this shows each option is live in both engines."""
    episodes, overrides = RULE_SETTINGS[setting]
    new_rules = {'env': ('collision_update', 'fov_scale'),
                 'learner': ('update', 'advised_update', 'q_init', 'q_init_scale',
                             'temperature_episode'),
                 'method': ('ia_width', 'mislead_reference', 'mislead_compare')}
    plain = {part: {k: v for k, v in values.items() if k not in new_rules.get(part, ())}
             for part, values in overrides.items()}
    configs = [make_config(episodes, o, method, view, seed)
               for o in (overrides, plain) for method in METHODS for view in VIEWS
               for seed in SEEDS]
    res = run_batch(configs, engine='numba', keep_q=True, cache=CACHE)
    half = len(configs) // 2
    assert res.q is not None
    differs = [not np.array_equal(res.q[i], res.q[i + half])
               or not np.array_equal(res.steps[i], res.steps[i + half]) for i in range(half)]
    assert any(differs), f'{setting}: no session differs from the default rules'


def test_trust_is_exercised() -> None:
    """The trust settings reach distrust, probes and re-acceptance (guided after rejected)."""
    episodes, overrides = SETTINGS['trust_bad_advisor']
    seen = {'distrusted': 0, 'probed': 0}
    for seed in SEEDS:
        ref = reference(make_config(episodes, overrides, 'ccrl', 'full', seed))
        modes = [e.mode for e in ref.episodes]
        if ref.rejected_at:
            seen['distrusted'] += 1
            seen['probed'] += 1 in modes[ref.rejected_at:]
    assert all(seen.values()), seen


def test_branches_are_exercised() -> None:
    """The settings above really reach rejection, convergence, the limited view and so on."""
    if not all(_SEEN.values()):  # run alone or in part: replay the sessions that show them
        for setting in ('bad_advisor', 'not_sticky', 'collision_terminate', 'default'):
            test_engine_matches_reference(setting)
    for name, count in _SEEN.items():
        assert count > 0, f'no session showed {name}'


def test_mixed_batch_groups_and_orders() -> None:
    """One batch mixing worlds, rules, taus and betas: every row is its own session."""
    rng = np.random.default_rng(7)
    configs = []
    for j in range(24):
        method = METHODS[j % 4]
        configs.append(SessionConfig(
            world=('I', 'II')[int(rng.integers(2))], episodes=40, seed=int(rng.integers(1000)),
            env=EnvConfig(collision=('restart', 'terminate')[int(rng.integers(2))]),
            learner=LearnerConfig(beta=float(rng.choice([0.7, 1.3]))),
            advisor=AdvisorConfig(tau=float(rng.choice([0.01, 0.3])),
                                  view=VIEWS[int(rng.integers(2))]),
            method=MethodConfig(method=method, lam=float(rng.choice([0.05, 0.2])))))
    batch = run_batch(configs, engine='numba', keep_q=True, cache=CACHE)
    for i, cfg in enumerate(configs):
        assert_same_session(batch, i, reference(cfg))


def test_mixed_rules_batch() -> None:
    """One batch mixing every rule of the space at random (several in one session): each row
    is its own session, so per-session rule parameters never leak between lanes."""
    gen = np.random.default_rng(14)

    def pick(values: tuple) -> Any:
        return values[int(gen.integers(len(values)))]
    configs = []
    for j in range(32):
        configs.append(SessionConfig(
            episodes=40, seed=int(gen.integers(10 ** 6)),
            env=EnvConfig(collision_update=pick(('bootstrap', 'terminal')),
                          fov_scale=pick((1.0, 0.5, 1.5))),
            learner=LearnerConfig(update=pick(('q_learning', 'sarsa')),
                                  advised_update=pick(('same', 'q_learning', 'sarsa', 'none')),
                                  q_init=pick(('zero', 'optimistic', 'pessimistic', 'noise')),
                                  q_init_scale=pick((0.0, 0.05, 1.0)),
                                  temperature_episode=pick(('current', 'performed')),
                                  beta=pick((0.7, 1.3))),
            advisor=AdvisorConfig(tau=pick((0.01, 0.3, 1.0)), view=pick(VIEWS)),
            method=MethodConfig(method=METHODS[j % 4], lam=pick((0.05, 0.3)),
                                ia_width=pick(('all', 'tried')),
                                mislead_reference=pick(('recent', 'before_run')),
                                mislead_compare=pick(('worse', 'not_better')))))
    batch = run_batch(configs, engine='numba', keep_q=True, cache=CACHE)
    for i, cfg in enumerate(configs):
        assert_same_session(batch, i, reference(cfg))


def _arrays(res: BatchResult) -> dict[str, np.ndarray]:
    names = ('steps', 'reached', 'mode', 'helped', 'requests', 'unavailable', 'ml',
             'rejected_at', 'converged_at', 'greedy_length', 'optimal_length', 'q')
    return {name: getattr(res, name) for name in names}


def test_batch_is_deterministic_and_paths_agree() -> None:
    """Same seeds twice give identical arrays; run_batch's two engines agree array for array."""
    configs = [SessionConfig(episodes=50, seed=seed, method=MethodConfig(method=method),
                             advisor=AdvisorConfig(view=view))
               for method in METHODS for view in VIEWS for seed in (1, 2)]
    first = _arrays(run_batch(configs, engine='numba', keep_q=True, cache=CACHE))
    second = _arrays(run_batch(configs, engine='numba', keep_q=True, cache=CACHE))
    ref = _arrays(run_batch(configs, engine='reference', keep_q=True, cache=CACHE))
    for name, value in first.items():
        assert value.dtype == ref[name].dtype, name
        assert value.shape == ref[name].shape, name
        assert np.array_equal(value, second[name]), name
        assert np.array_equal(value, ref[name]), name
    assert np.array_equal(first['q'].view(np.uint64), ref['q'].view(np.uint64))
    without_q = run_batch(configs, engine='numba', cache=CACHE)
    assert without_q.q is None
    assert np.array_equal(without_q.steps, first['steps'])
    assert np.array_equal(without_q.greedy_length, first['greedy_length'])


def test_exp_underflow_shortcut_is_exact() -> None:
    """The kernels skip exp where it is exactly 0.0 and 1.0; this platform's libm agrees."""
    from ccrl_ros.engine.kernels import EXP_UNDERFLOW
    for x in (EXP_UNDERFLOW, EXP_UNDERFLOW - 1e-9, -746.0, -800.0, -1e4, -1e300, -math.inf):
        assert math.exp(x) == 0.0, x
    assert math.exp(0.0) == 1.0 and math.exp(-0.0) == 1.0


@pytest.mark.parametrize('lanes, threads', [(1, 1), (3, 2), (8, 1)])
def test_lanes_and_threads_change_nothing(lanes: int, threads: int) -> None:
    """Interleaving sessions on a thread, and the split over threads, are invisible."""
    from ccrl_ros.engine.batch import empty_result
    from ccrl_ros.engine.packing import run_into
    configs = [SessionConfig(episodes=40, seed=seed, method=MethodConfig(method=method),
                             advisor=AdvisorConfig(view=VIEWS[seed % 2]))
               for method in METHODS for seed in range(5)]
    want = _arrays(run_batch(configs, engine='numba', keep_q=True, cache=CACHE))
    out = empty_result(configs, 40, want['q'].shape[1], keep_q=True)
    run_into(out, CACHE, lanes=lanes, threads=threads)
    for name, value in _arrays(out).items():
        assert np.array_equal(value, want[name]), name


def test_kernel_softmax_and_draws_match_reference_ops() -> None:
    """The kernel's softmax (including its rarely taken fallback), advisor tables and random
    draws against learner.softmax_choice and rng.uniform, on rows built to hit every branch:
    ties, zero rows, weights that underflow, draws of 0 and of 1 - 2**-53."""
    from ccrl_ros.core import rng as core_rng
    from ccrl_ros.core.learner import softmax_choice
    from ccrl_ros.engine.kernels import _softmax, _uniform, advisor_tables
    gen = np.random.default_rng(5)
    xs, w, idx = np.zeros(16), np.zeros(16), np.zeros(16, dtype=np.int64)
    edge_u = (0.0, 2.0 ** -53, 0.5, 1.0 - 2.0 ** -53)
    rows = []
    for _ in range(3000):
        kind = gen.integers(4)
        if kind == 0:
            row = np.round(gen.normal(0, 0.3, 6), 1)      # many ties, like a learning table
        elif kind == 1:
            row = np.zeros(6)
        elif kind == 2:
            row = gen.normal(0, 1, 6) * 10.0 ** gen.integers(-3, 3)
        else:
            row = np.where(gen.random(6) < 0.5, -1.0, 0.0) + gen.normal(0, 1e-9, 6)
        rows.append(row)
    # NaN entries and an infinite 1/T cannot arise from a valid config; they are the only way
    # into the reference's fallback (u * total never rounds up to total for u < 1).
    for _ in range(200):
        row = np.round(gen.normal(0, 0.3, 6), 1)
        row[gen.integers(6)] = math.nan
        rows.append(row)
    with np.errstate(invalid='ignore'):  # 0 * inf in the reference's numpy arithmetic
        for row in rows:
            for inv_temp in (1.0, 5.3, 981.0, 1e5, 1e9, math.inf):
                for u in edge_u + (float(gen.random()),):
                    # an ndarray row, as the engine passes it (annotated Sequence[float])
                    want = softmax_choice(row, inv_temp, u)  # type: ignore[arg-type]
                    got = _softmax(row, 0, inv_temp, u, xs, w, idx, 8)
                    assert got == want, (row, inv_temp, u)
    q_star = np.array(rows[:200])
    cum, last = advisor_tables(q_star, 1.0 / 0.01)
    for s in range(q_star.shape[0]):
        for u in edge_u:
            x = u * cum[s, 5]
            got = next((a for a in range(6) if x < cum[s, a]), last[s])
            assert got == softmax_choice(q_star[s], 1.0 / 0.01, u)
    for _ in range(200):
        key = int(gen.integers(0, 2 ** 63)) * 2 + int(gen.integers(2))
        episode, step = int(gen.integers(1, 10 ** 6)), int(gen.integers(0, 10 ** 5))
        assert _uniform(np.uint64(key), episode, step) == core_rng.uniform(key, episode, step)


# Several advisors (SessionConfig.advisors): an expert in the field of view and a novice
# (full or limited view), counted and trusted; name -> (episodes, advisors, method overrides).
MULTI_SETTINGS: dict[str, tuple[int, tuple[dict[str, Any], ...], dict[str, Any]]] = {
    'expert_view_novice': (60, ({'tau': 0.01, 'view': 'limited'}, {'tau': 1.0}),
                           {'omega': 1.0, 'lam': 0.3}),
    'trust_three': (60, ({'tau': 0.01, 'view': 'limited'}, {'tau': 1.0},
                         {'model': 'adversarial', 'rho': 0.5}),
                    {'assessment': 'trust', 'lam': 0.3, 'trust_probe': 4,
                     'trust_threshold': 0.4}),
    'models_any_guided': (60, ({'model': 'reliable', 'rho': 0.6, 'view': 'limited'},
                               {'model': 'degrading', 'tau': 0.05}),
                          {'omega': 3.0, 'mislead_needs_help': False, 'psi': 0.5}),
}


@pytest.mark.parametrize('setting', sorted(MULTI_SETTINGS))
def test_multi_advisor_matches_reference(setting: str) -> None:
    """ccrl and combined (and ia) with several advisors, the second advisor's view full or
    limited, 2 seeds: identical sessions, per-advisor helped steps and ML_i included."""
    episodes, advisors, method = MULTI_SETTINGS[setting]
    configs = []
    for name in ('ccrl', 'combined', 'ia'):
        for view in VIEWS:
            for seed in SEEDS[:2]:
                advs = tuple(AdvisorConfig(**{**a, 'view': a.get('view', view)})
                             for a in advisors)
                configs.append(SessionConfig(episodes=episodes, seed=seed, advisors=advs,
                                             method=MethodConfig(method=name, **method)))
    batch = run_batch(configs, engine='numba', keep_q=True, cache=CACHE)
    used_second = 0
    for i, cfg in enumerate(configs):
        ref = reference(cfg)
        assert_same_session(batch, i, ref)
        want = np.array([e.helped_by for e in ref.episodes])
        assert batch.helped_by is not None and batch.advisor_ml is not None
        assert np.array_equal(batch.helped_by[i, :, :want.shape[1]], want), cfg.seed
        assert tuple(batch.advisor_ml[i, :len(ref.advisor_ml)]) == ref.advisor_ml
        used_second += ref.advisor_hs[1] > 0
    assert used_second > 0


def test_single_advisor_arrays() -> None:
    """One advisor: helped_by is helped, advisor_ml the final ML (both engines)."""
    configs = [SessionConfig(episodes=30, seed=s, advisor=AdvisorConfig(view='limited'))
               for s in (1, 2)]
    for engine in ('numba', 'reference'):
        res = run_batch(configs, engine=engine, cache=CACHE)
        assert res.helped_by is not None and res.advisor_ml is not None
        assert res.helped_by.shape == res.helped.shape + (1,)
        assert np.array_equal(res.helped_by[:, :, 0], res.helped)
        assert np.array_equal(res.advisor_ml[:, 0], res.ml[:, -1])
