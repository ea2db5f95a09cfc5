"""The pure core: every equation on hand-worked sequences, the world, the advisor, determinism."""
import math
import os
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from ccrl_ros.config import (AdvisorConfig, EnvConfig, LearnerConfig, MethodConfig,
                             SessionConfig)
from ccrl_ros.core import rng
from ccrl_ros.core.learner import q_update, row_width, softmax_choice
from ccrl_ros.core.selftests import (MODE_AUTONOMOUS, MODE_CONVERGED, MODE_GUIDED,
                                     MODE_REJECTED, MODE_WARMUP, Supervisor,
                                     improvement_rate, recent_mean)
from ccrl_ros.core.session import run_session
from ccrl_ros.core.world import (EVENT_COLLISION, EVENT_GOAL, EVENT_STEP, GridWorld,
                                 load_world, optimal_q)
from ccrl_ros.errors import ConfigError, WorldError


def tiny_world(**over):
    data = {'name': 'tiny', 'size': 3, 'start': [0, 0, 0], 'goal': [2, 0, 0],
            'obstacles': [[1, 0, 0]], 'optimal_length': 4,
            'field_of_view': {'min': [1, 0, 0], 'max': [2, 2, 2]}}
    data.update(over)
    return GridWorld.from_mapping(data, source='tiny.yaml')


# --- equation (1): improvement rate ---------------------------------------------------------

def test_improvement_rate_hand_worked():
    costs = [200.0] * 5 + [100.0, 100.0, 100.0, 50.0, 150.0]
    ir, t_c, t_p = improvement_rate(costs, 5)
    assert (t_p, t_c) == (200.0, 100.0)
    assert ir == pytest.approx(0.5)
    # Only the last 2K episodes count.
    ir2, _, _ = improvement_rate([13.0] + costs, 5)
    assert ir2 == ir


def test_improvement_rate_undefined_before_2k():
    ir, t_c, t_p = improvement_rate([200.0] * 9, 5)
    assert math.isnan(ir) and math.isnan(t_c) and math.isnan(t_p)


def test_improvement_rate_negative_when_worse():
    ir, _, _ = improvement_rate([20.0, 20.0, 40.0, 40.0], 2)
    assert ir == pytest.approx(-1.0)


# --- equations (2)-(4): the supervisor --------------------------------------------------------

def feed(sup, results):
    """Run decide/record over (steps, reached, helped) triples; return the modes."""
    modes = []
    for steps, reached, helped in results:
        d = sup.decide()
        modes.append(d.mode)
        sup.record(steps, reached, helped if d.guided else 0)
    return modes


def test_request_test_warmup_then_ir_below_lambda():
    sup = Supervisor(MethodConfig(method='ccrl', lam=0.2, k=2), max_steps=200)
    # Episodes 1-4 warm-up (IR undefined); episode 5: T_p=200, T_c=200 -> IR 0 < 0.2 -> ask.
    modes = feed(sup, [(200, False, 0)] * 4 + [(50, True, 50)])
    assert modes == [MODE_WARMUP] * 4 + [MODE_GUIDED]
    # Episode 6: T_p = mean(200, 200) = 200, T_c = mean(200, 50) = 125 -> IR 0.375 >= 0.2.
    d = sup.decide()
    assert d.mode == MODE_AUTONOMOUS and d.ir == pytest.approx(0.375)
    assert (d.t_c, d.t_p) == (125.0, 200.0)


def test_warmup_guided_option():
    sup = Supervisor(MethodConfig(method='ccrl', k=2, warmup='guided'), max_steps=200)
    assert sup.decide().mode == MODE_GUIDED


def test_mislead_count_and_rejection():
    # K = 2, Omega = 1: the second guided episode worse than the recent mean rejects advice.
    sup = Supervisor(MethodConfig(method='ccrl', lam=0.9, omega=1, k=2), max_steps=200)
    feed(sup, [(100, True, 0), (110, True, 0)] * 2)   # warm-up
    modes = feed(sup, [(150, True, 150)])              # guided, 150 > mean(100, 110) -> ML 1
    assert modes == [MODE_GUIDED] and sup.ml == 1 and not sup.rejected_at
    modes = feed(sup, [(90, True, 90)])                # 90 < mean(110, 150): no mislead
    assert modes == [MODE_GUIDED] and sup.ml == 1
    modes = feed(sup, [(200, False, 200)])             # 200 > mean(150, 90) -> ML 2 > 1
    assert sup.ml == 2 and sup.rejected_at == 8
    assert sup.decide().mode == MODE_REJECTED


def test_omega_infinite_never_rejects():
    sup = Supervisor(MethodConfig(method='ccrl', lam=0.9, omega=math.inf, k=2), max_steps=200)
    # Each guided episode is worse than the mean of the two before it.
    feed(sup, [(100, True, 0), (110, True, 0)] * 2 + [(120 + 5 * i, True, 1) for i in range(30)])
    assert sup.ml == 30 and sup.rejected_at == 0


def test_mislead_needs_help():
    cfg = MethodConfig(method='ccrl', lam=0.9, omega=0, k=2)
    sup = Supervisor(cfg, max_steps=200)
    feed(sup, [(100, True, 0), (110, True, 0)] * 2)
    feed(sup, [(200, False, 0)])       # guided but the advisor never answered: not judged
    assert sup.ml == 0
    sup2 = Supervisor(cfg.__class__(**{**cfg.to_mapping(), 'mislead_needs_help': False}), 200)
    feed(sup2, [(100, True, 0), (110, True, 0)] * 2)
    d = sup2.decide()
    sup2.record(200, False, 0)
    assert d.guided and sup2.ml == 1 and sup2.rejected_at == 6


def test_convergence_goal_rule_needs_goal():
    sup = Supervisor(MethodConfig(method='ccrl', lam=0.9, k=2), max_steps=200)
    modes = feed(sup, [(200, False, 0)] * 4 + [(200, False, 200)] * 3)
    assert MODE_CONVERGED not in modes            # identical time-outs are not an optimum
    modes = feed(sup, [(13, True, 13)] * 4)
    assert sup.decide().mode == MODE_CONVERGED and sup.converged_at == 12
    # Sticky by default: a later change of result does not bring asking back.
    sup.record(40, True, 0)
    assert sup.decide().mode == MODE_CONVERGED


def test_convergence_literal_fires_on_timeouts():
    sup = Supervisor(MethodConfig(method='ccrl', lam=0.9, k=2, convergence='literal'), 200)
    modes = feed(sup, [(200, False, 0)] * 4)
    assert sup.decide().mode == MODE_CONVERGED and sup.converged_at == 5
    assert modes == [MODE_WARMUP] * 4


def test_convergence_not_sticky_can_ask_again():
    cfg = MethodConfig(method='ccrl', lam=0.9, k=2, convergence_sticky=False)
    sup = Supervisor(cfg, 200)
    feed(sup, [(13, True, 0)] * 4)
    assert sup.decide().mode == MODE_CONVERGED
    sup.record(40, True, 0)
    assert sup.decide().mode == MODE_GUIDED


def test_failed_cost_choices():
    assert Supervisor(MethodConfig(), 200).cost(7, False) == 200.0
    assert Supervisor(MethodConfig(failed_cost='steps'), 200).cost(7, False) == 7.0
    assert Supervisor(MethodConfig(), 200).cost(13, True) == 13.0


def test_autonomous_and_ia_never_guided_by_supervisor():
    for method in ('autonomous', 'ia'):
        sup = Supervisor(MethodConfig(method=method, lam=1.0, k=1), 200)
        assert feed(sup, [(200, False, 0)] * 5) == [MODE_AUTONOMOUS] * 5


def test_recent_mean():
    assert recent_mean([1.0, 2.0, 3.0, 5.0], 2) == 4.0
    assert math.isnan(recent_mean([1.0], 2))


# --- equation (5): IA width, softmax and Q-learning -----------------------------------------

def test_row_width():
    assert row_width([0.0] * 6) == 0.0
    assert row_width([0.5, -1.0, 0.0, 0.2, 0.1, 0.0]) == 1.5


def test_softmax_choice_probabilities():
    q = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    draws = np.linspace(0.0, 1.0, 20001)[:-1]
    picks = np.array([softmax_choice(q, 1.0, u) for u in draws])
    p0 = math.e / (math.e + 5)
    assert np.mean(picks == 0) == pytest.approx(p0, abs=1e-3)
    # Very cold: always the greedy action; exp underflow gives exact zeros, never a NaN.
    assert {softmax_choice(q, 1e6, u) for u in draws[::100]} == {0}


def test_q_update_terminal_and_bootstrap():
    q = np.zeros((2, 6))
    q[1] = [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]
    q_update(q, 0, 2, -0.1, 1, False, 1.0, 0.9)
    assert q[0, 2] == pytest.approx(-0.1 + 0.9 * 0.5)
    q_update(q, 0, 3, 1.5, 1, True, 0.5, 0.9)
    assert q[0, 3] == pytest.approx(0.75)


# --- random streams -------------------------------------------------------------------------

def test_rng_is_a_pure_function_and_uniform():
    key = rng.stream_key(42, rng.STREAM_LEARNER)
    a = [rng.uniform(key, e, s) for e in range(1, 50) for s in range(40)]
    b = [rng.uniform(key, e, s) for e in range(1, 50) for s in range(40)]
    assert a == b
    assert 0.0 <= min(a) and max(a) < 1.0
    assert np.mean(a) == pytest.approx(0.5, abs=0.02)
    assert rng.stream_key(42, rng.STREAM_LEARNER) != rng.stream_key(42, rng.STREAM_ADVISOR)
    assert rng.session_seed(0, 0, 1) != rng.session_seed(0, 1, 0)


# --- the world ------------------------------------------------------------------------------

def test_transitions_restart_and_stay():
    w = tiny_world()
    t = w.compile(EnvConfig())
    s0 = w.index((0, 0, 0))
    assert t.event[s0, 0] == EVENT_COLLISION and t.next_state[s0, 0] == s0 == t.start
    assert t.reward[s0, 0] == -1.0 and not t.terminal[s0, 0]
    assert t.event[s0, 1] == EVENT_STEP and t.next_state[s0, 1] == s0   # wall: stay
    s = w.index((2, 1, 0))
    assert t.event[s, 3] == EVENT_GOAL and t.reward[s, 3] == 1.5 and t.terminal[s, 3]
    t2 = w.compile(EnvConfig(collision='terminate', wall='collide'))
    assert t2.terminal[s0, 0] and t2.event[s0, 1] == EVENT_COLLISION
    assert t.in_view[w.index((2, 2, 2))] and not t.in_view[s0]


@pytest.mark.parametrize('over,field', [
    ({'size': 1}, 'size'),
    ({'start': [0, 0, 3]}, 'start'),
    ({'goal': [0, 0]}, 'goal'),
    ({'goal': [0, 0, 0]}, 'goal'),
    ({'obstacles': [[1, 0, 0], [1, 0, 0]]}, 'obstacles[1]'),
    ({'obstacles': [[0, 0, 0]]}, 'obstacles[0]'),
    ({'optimal_length': 3}, 'optimal_length'),
    ({'field_of_view': {'min': [2, 0, 0], 'max': [1, 2, 2]}}, 'field_of_view'),
    ({'colour': 'red'}, 'colour'),
])
def test_world_validation_names_field(over, field):
    with pytest.raises(WorldError) as err:
        tiny_world(**over)
    assert str(err.value).startswith(f'tiny.yaml: {field}:')
    assert '\n' not in str(err.value)


def test_unreachable_goal_refused():
    walls = [[1, y, z] for y in range(3) for z in range(3)]
    with pytest.raises(WorldError, match='goal: is not reachable'):
        tiny_world(obstacles=walls)


def test_packaged_worlds_match_the_paper():
    for name, n_obs, length in (('I', 60, 13), ('II', 100, 16)):
        w = load_world(name)
        assert len(w.obstacles) == n_obs and w.optimal_length == length
        assert w.shortest_path_length() == length


def test_unknown_world_and_malformed_yaml(tmp_path):
    with pytest.raises(WorldError, match='unknown world'):
        load_world('III')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('size: [1, 2\n')
    with pytest.raises(WorldError, match='malformed YAML at line'):
        load_world(str(bad))


def test_optimal_q_greedy_walks_shortest_path():
    w = load_world('I')
    t = w.compile(EnvConfig())
    q = optimal_q(t, 0.9)
    s, steps = t.start, 0
    while True:
        a = int(np.argmax(q[s]))
        steps += 1
        if t.event[s, a] == EVENT_GOAL:
            break
        s = int(t.next_state[s, a])
        assert steps < 100
    assert steps == w.optimal_length


# --- config validation ----------------------------------------------------------------------

@pytest.mark.parametrize('section,key,value,needle', [
    ('method', 'lam', 0.0, 'method.lam: got 0.0, allowed a number in (0, 1]'),
    ('method', 'omega', -1, 'method.omega: got -1, allowed a number in [0, inf) or inf'),
    ('method', 'psi', -0.1, 'method.psi'),
    ('advisor', 'tau', 0, 'advisor.tau'),
    ('learner', 'beta', 0, 'learner.beta'),
    ('learner', 'beta', 11, 'learner.beta: got 11, allowed a number in (0, 10]'),
    ('method', 'method', 'random', 'one of autonomous, ccrl, ia, combined'),
    ('method', 'lam', float('nan'), 'method.lam'),
])
def test_config_out_of_range(section, key, value, needle):
    with pytest.raises(ConfigError) as err:
        SessionConfig.from_mapping({section: {key: value}}, source='x.yaml')
    assert needle in str(err.value) and str(err.value).startswith('x.yaml: ')


def test_config_unknown_key_and_inf():
    with pytest.raises(ConfigError, match='method.lamda: unknown key'):
        SessionConfig.from_mapping({'method': {'lamda': 0.1}})
    cfg = SessionConfig.from_mapping({'method': {'omega': 'inf'}})
    assert math.isinf(cfg.method.omega)


# --- sessions -------------------------------------------------------------------------------

def short(method='ccrl', **kw):
    m = {'method': method, **{k: v for k, v in kw.items() if k in ('lam', 'omega', 'psi')}}
    a = {k: v for k, v in kw.items() if k in ('tau', 'view')}
    return SessionConfig(episodes=kw.get('episodes', 60), seed=kw.get('seed', 3),
                         method=MethodConfig(**m), advisor=AdvisorConfig(**a),
                         learner=LearnerConfig(beta=1.3))


def test_same_seed_same_session_and_different_seed_differs():
    a, b = run_session(short()), run_session(short())
    assert a.steps == b.steps and np.array_equal(a.q, b.q)
    assert [e.mode for e in a.episodes] == [e.mode for e in b.episodes]
    c = run_session(short(seed=4))
    assert c.steps != a.steps


def test_guided_episode_is_fully_helped_in_full_view():
    r = run_session(short(tau=0.01, lam=0.9))
    guided = [e for e in r.episodes if e.mode == MODE_GUIDED]
    assert guided, 'with lambda 0.9 the learner must ask'
    assert all(e.helped == e.steps == e.requests for e in guided)
    # An expert walks the shortest path.
    assert all(e.steps == 13 for e in guided)


def test_limited_view_answers_only_inside():
    r = run_session(short(tau=0.01, lam=0.9, view='limited'))
    guided = [e for e in r.episodes if e.mode == MODE_GUIDED]
    assert guided and all(e.unavailable > 0 for e in guided)
    assert all(e.helped + e.unavailable == e.requests for e in r.episodes)


def test_ia_asks_only_when_unsure():
    r = run_session(short('ia', tau=0.01, psi=0.5))
    assert r.episodes[0].requests == r.episodes[0].steps      # all Q rows are 0 at first
    assert r.requests < sum(r.steps)


def test_core_imports_without_rclpy():
    code = ('import sys; sys.modules["rclpy"] = None\n'
            'import ccrl_ros.core.session, ccrl_ros.core.worldgen, ccrl_ros.engine.batch\n'
            'import ccrl_ros.config, ccrl_ros.cli\n'
            'assert not any(m.startswith("rclpy") and sys.modules[m] is not None '
            'for m in sys.modules)\n')
    env = dict(os.environ)
    subprocess.run([sys.executable, '-c', code], check=True, env=env)


def test_session_config_round_trips_through_a_mapping():
    for cfg in (SessionConfig(seed=5, method=MethodConfig(omega=math.inf)),
                SessionConfig(advisors=(AdvisorConfig(tau=0.01, view='limited'),
                                        AdvisorConfig(tau=1.0)))):
        assert SessionConfig.from_mapping(cfg.to_mapping()) == cfg


def test_non_utf8_files_are_one_line_errors(tmp_path):
    bad = tmp_path / 'w.yaml'
    bad.write_bytes(b'size: \xff\xfe 10\n')
    with pytest.raises(WorldError, match='not UTF-8 text'):
        load_world(str(bad))


# --- the rule space of issue 14 (docs/choices.md, "The rules the fit searched") --------------

def test_tried_width_over_updated_actions_only():
    from ccrl_ros.core.learner import tried_width
    row = [0.5, -1.0, 0.2, 0.0, 3.0, -2.0]
    assert tried_width(row, 0) == 0.0                      # nothing tried: maximally unsure
    assert tried_width(row, 0b000001) == 0.0               # one action: no range yet
    assert tried_width(row, 0b000101) == pytest.approx(0.3)
    assert tried_width(row, 0b111111) == row_width(row) == 5.0


def test_initial_q_kinds_are_seeded():
    from ccrl_ros.core.learner import initial_q
    key = rng.stream_key(7, rng.STREAM_Q_INIT)
    assert not initial_q('zero', 1.0, 4, key).any()
    assert (initial_q('optimistic', 0.5, 4, key) == 0.5).all()
    assert (initial_q('pessimistic', 0.5, 4, key) == -0.5).all()
    noise = initial_q('noise', 0.01, 50, key)
    assert np.array_equal(noise, initial_q('noise', 0.01, 50, key))      # same seed, same Q
    assert not np.array_equal(noise, initial_q('noise', 0.01, 50, key + 1))
    assert noise.min() >= -0.01 and noise.max() < 0.01 and len(np.unique(noise)) == noise.size
    assert noise[3, 2] == 0.01 * (2.0 * rng.uniform(key, 3, 2) - 1.0)
    cfg = SessionConfig(seed=7, learner=LearnerConfig(q_init='noise', q_init_scale=0.01))
    from ccrl_ros.core.agent import Learner
    assert np.array_equal(Learner(cfg, 50).q, noise)


def _learner_on_tiny(**learner):
    from ccrl_ros.core.agent import GridSimulator, Learner
    w = tiny_world()
    trans = w.compile(EnvConfig())
    cfg = SessionConfig(learner=LearnerConfig(**learner), method=MethodConfig(method='ccrl'))
    return w, GridSimulator(trans), Learner(cfg, w.n_states)


def test_sarsa_backs_up_the_next_move_taken():
    w, sim, lrn = _learner_on_tiny(update='sarsa', gamma=0.5)
    lrn.q[:] = 0.0
    s0 = sim.reset(1)
    lrn.begin_episode(1, guided=False)
    a = lrn.act(s0, 0, False, None)
    out = sim.step(a)
    lrn.learn(s0, a, out)
    assert lrn.pending is not None and not lrn.q.any()     # waits for the next move
    lrn.q[out.state, 4] = 2.0                               # make the next move's Q known
    a2 = lrn.act(out.state, 1, True, 4)                      # an advised move (same rule)
    assert a2 == 4 and lrn.pending is None
    assert lrn.q[s0, a] == pytest.approx(out.reward + 0.5 * 2.0)


def test_advised_update_none_and_q_learning_learner():
    w, sim, lrn = _learner_on_tiny(advised_update='none')
    s0 = sim.reset(1)
    lrn.begin_episode(1, guided=True)
    out = sim.step(lrn.act(s0, 0, True, 2))                  # advised: teaches nothing
    lrn.learn(s0, 2, out)
    assert not lrn.q.any()
    a = lrn.act(out.state, 1, False, None)                   # its own move: Q-learning
    out2 = sim.step(a)
    lrn.learn(out.state, a, out2)
    assert lrn.q[out.state, a] == pytest.approx(out2.reward)   # Q(s') is still all zero


def test_collision_update_terminal_transitions_and_q_star():
    w = tiny_world()
    s0 = w.index((0, 0, 0))
    boot = w.compile(EnvConfig())
    cut = w.compile(EnvConfig(collision_update='terminal'))
    assert not boot.no_bootstrap[s0, 0] and cut.no_bootstrap[s0, 0]
    assert not cut.terminal[s0, 0]                          # the episode still goes on
    assert np.array_equal(boot.no_bootstrap, boot.terminal)
    q_boot, q_cut = optimal_q(boot, 0.9), optimal_q(cut, 0.9)
    assert q_cut[s0, 0] == -1.0
    assert q_boot[s0, 0] == pytest.approx(-1.0 + 0.9 * q_boot[s0].max())
    from ccrl_ros.core.agent import StepOutcome
    w2, sim, lrn = _learner_on_tiny()
    lrn.cut_collisions = True
    lrn.q[s0] = 5.0
    lrn.learn(s0, 0, StepOutcome(state=s0, reward=-1.0, event=EVENT_COLLISION,
                                 terminal=False, step=1, done=False))
    assert lrn.q[s0, 0] == -1.0


def test_fov_scale_scales_the_box_about_the_goal():
    w = load_world('I')
    assert w.view_box(1.0) == (w.fov_min, w.fov_max)
    lo, hi = w.view_box(0.0)
    assert lo == hi == tuple(w.goal)
    big_lo, big_hi = w.view_box(10.0)
    assert all(b <= a for a, b in zip(w.fov_min, big_lo))
    assert all(b >= a for a, b in zip(w.fov_max, big_hi))
    small = w.compile(EnvConfig(fov_scale=0.5)).in_view.sum()
    assert 1 <= small < w.compile(EnvConfig()).in_view.sum()


def test_mislead_reference_before_run():
    # K = 2, Lambda 0.9: episodes 5 and 6 are one run of guided episodes.
    cfg = MethodConfig(method='ccrl', lam=0.9, omega=5, k=2, mislead_reference='before_run')
    sup = Supervisor(cfg, max_steps=200)
    feed(sup, [(100, True, 0), (110, True, 0)] * 2)   # T_3, T_4 = 100, 110: run's reference 105
    feed(sup, [(60, True, 60)])                        # 60 < 105
    assert sup.run_start == 5 and sup.ml == 0
    feed(sup, [(100, True, 100)])                      # recent mean (110+60)/2 = 85 < 100,
    assert sup.run_start == 5 and sup.ml == 0          # but the run's reference is 105
    recent = Supervisor(MethodConfig(method='ccrl', lam=0.9, omega=5, k=2), max_steps=200)
    feed(recent, [(100, True, 0), (110, True, 0)] * 2 + [(60, True, 60), (100, True, 100)])
    assert recent.ml == 1


def test_mislead_compare_not_better():
    sup = Supervisor(MethodConfig(method='ccrl', lam=0.9, omega=5, k=2,
                                  mislead_compare='not_better'), max_steps=200)
    feed(sup, [(100, True, 0), (110, True, 0)] * 2 + [(105, True, 105)])  # = the mean 105
    assert sup.ml == 1
    sup2 = Supervisor(MethodConfig(method='ccrl', lam=0.9, omega=5, k=2), max_steps=200)
    feed(sup2, [(100, True, 0), (110, True, 0)] * 2 + [(105, True, 105)])
    assert sup2.ml == 0


def test_temperature_episode_performed_starts_uniform():
    from ccrl_ros.core.learner import inverse_temperature
    w, sim, lrn = _learner_on_tiny(temperature_episode='performed', beta=1.3)
    lrn.begin_episode(1, guided=False)
    assert lrn.inv_temp == 0.0
    lrn.begin_episode(3, guided=False)
    assert lrn.inv_temp == inverse_temperature(2, 1.3)
    assert softmax_choice([5.0, 0, 0, 0, 0, 0], 0.0, 0.5) == 3   # uniform: u * 6 = 3


def test_new_rule_fields_refuse_bad_values():
    for section, key, value in (('learner', 'update', 'td'), ('learner', 'q_init', 'random'),
                                ('learner', 'q_init_scale', -1.0),
                                ('env', 'fov_scale', 11.0),
                                ('env', 'collision_update', 'absorb'),
                                ('method', 'ia_width', 'some'),
                                ('method', 'mislead_reference', 'all')):
        with pytest.raises(ConfigError) as err:
            SessionConfig.from_mapping({section: {key: value}})
        assert f'{section}.{key}' in str(err.value)


# --- the method records (ccrl_ros.records.methods) and the measures (ccrl_ros.core.measures) ---

def test_method_records_are_the_one_list_every_layer_reads() -> None:
    from ccrl_ros import config
    from ccrl_ros.analysis.sweeps import measures as paper_measures
    from ccrl_ros.analysis.sweeps.tables import METHOD_LABELS
    from ccrl_ros.records import methods
    from ccrl_ros.core.agent import TEACHER_INITIATED
    from ccrl_ros.core.session import STEP_METHODS
    from ccrl_ros.engine import kernels, packing, sweep
    assert [m.code for m in methods.ALL] == list(range(len(methods.ALL)))
    assert config.ALL_METHODS == methods.NAMES == tuple(kernels.METHOD_CODES)
    assert MethodConfig.field_meta('method')['choices'] == methods.NAMES
    assert set(config.METHODS) | set(config.ADVISING_METHODS) == set(methods.NAMES)
    assert sweep.USES == {m.name: m.uses for m in methods.ALL}
    assert all(set(m.uses) <= set(methods.PARAMS) for m in methods.ALL)
    assert paper_measures.COLLABORATIVE == tuple(n for n in methods.NAMES if n != 'autonomous')
    assert METHOD_LABELS['ccrl'] == 'CCRL' and set(METHOD_LABELS) == set(methods.NAMES)
    assert STEP_METHODS == ('ia',) + config.ADVISING_METHODS
    assert TEACHER_INITIATED == ('early', 'importance', 'mistake')
    # Every method maps to one kernel request kind; only ccrl and combined run the tests.
    kinds = {m.name: packing.ask_kind(m) for m in methods.ALL}
    assert len(set(kinds.values())) == len(kinds) - 1  # ia and combined share ASK_UNSURE
    assert [m.name for m in methods.ALL if m.episode_tests] == ['ccrl', 'combined']


def test_core_measures_on_hand_worked_episodes() -> None:
    from ccrl_ros.core.measures import SessionArrays, compute_measures
    steps = [[20, 13, 13], [20, 13, 14]]
    reached = [[True, True, True], [False, True, True]]
    mode = [[MODE_GUIDED, MODE_AUTONOMOUS, MODE_GUIDED], [MODE_WARMUP, MODE_REJECTED,
                                                        MODE_GUIDED]]
    helped = [[3, 0, 2], [1, 1, 0]]
    requests = [[3, 0, 2], [2, 1, 0]]
    unavailable = [[0, 0, 0], [1, 0, 0]]
    m = compute_measures(SessionArrays(
        steps, reached, mode, helped, requests, unavailable, per_step=[False, True],
        optimal_length=13, greedy_length=[13, 15], greedy_sp=[False, True],
        rejected_at=[0, 2], converged_at=[3, 0]))
    assert m['hs'].tolist() == [5, 2] and m['requests'].tolist() == [5, 3]
    assert m['ar'].tolist() == [2, 2]   # guided episodes; episodes with a request
    assert m['sp_final'].tolist() == [True, False] and m['sp_greedy'].tolist() == [True, False]
    assert m['sp'].tolist() == [True, False] and m['final_steps'].tolist() == [13, 14]
    assert m['total_steps'].tolist() == [46, 47] and m['unavailable'].tolist() == [0, 1]
    assert m['rejected_at'].tolist() == [0, 2] and m['converged_at'].tolist() == [3, 0]
    # After the refusal at episode 2 of session 1: episode 3 ran guided (a probe).
    assert m['guided_after'].tolist() == [0, 1] and m['refused_after'].tolist() == [0, 0]
    assert m['last_helped'].tolist() == [3, 2]
    assert m['sp'].dtype == np.bool_ and m['hs'].dtype == np.int32
    one = compute_measures(SessionArrays(
        steps[0], reached[0], mode[0], helped[0], requests[0], unavailable[0], per_step=True,
        optimal_length=13, greedy_length=-1, greedy_sp=True, rejected_at=0, converged_at=0))
    assert int(one['ar']) == 2 and not bool(one['sp']) and bool(one['sp_final'])
    # A recording that lacks episode 2: the last helped episode is named by its number.
    gap = compute_measures(SessionArrays(
        [20, 13], [True, True], [MODE_GUIDED] * 2, [0, 4], [1, 4], [0, 0], per_step=False,
        optimal_length=13, greedy_length=13, greedy_sp=False, rejected_at=1, converged_at=0,
        episode=[1, 3]))
    assert int(gap['last_helped']) == 3 and int(gap['guided_after']) == 1


def test_the_measure_table_refuses_a_malformed_record() -> None:
    from ccrl_ros.core.measures import Measure, measure, names

    def compute(_arrays):
        return 0
    for changes, pattern in (({'name': 'Two Words'}, 'name'), ({'dtype': 'float'}, 'dtype'),
                             ({'summary': 'median'}, 'summary'),
                             ({'summary': 'percent'}, 'percent needs dtype bool'),
                             ({'in_tables': True}, 'needs a summary and a caption')):
        fields: dict[str, Any] = dict(name='x', dtype='int32', label='X', text='x', unit='',
                                      compute=compute)
        fields.update(changes)
        with pytest.raises(ValueError, match=pattern):
            Measure(**fields)
    assert names()[:3] == ('sp', 'sp_final', 'sp_greedy') and measure('hs').label == 'HS'
    with pytest.raises(KeyError, match="'nope': not a measure"):
        measure('nope')


@pytest.mark.parametrize('method', ['ccrl', 'ia', 'mistake'])
def test_session_result_measures_are_the_core_measures(method) -> None:
    cfg = SessionConfig(episodes=30, seed=3, method=MethodConfig(method=method, budget=40))
    res = run_session(cfg)
    e = res.episodes
    per_step = method != 'ccrl'
    want_ar = sum(1 for r in e if (r.requests > 0 if per_step else r.mode == MODE_GUIDED))
    assert res.ar == want_ar and res.hs == sum(r.helped for r in e)
    assert res.requests == sum(r.requests for r in e)
    assert res.sp_final == (e[-1].reached and e[-1].steps == res.optimal_length)
