"""Sweep files: validation, grid expansion, result files, determinism and the report."""
from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

import ccrl_ros
from ccrl_ros.cli import sweep as sweep_verb
from ccrl_ros.cli import tables as tables_verb
from ccrl_ros.config import SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.core.session import run_session
from ccrl_ros.engine import sweep
from ccrl_ros.studies import sweep as sweep_cli
from ccrl_ros.errors import ConfigError
from ccrl_ros.resources import config_path

TINY = config_path('sweeps', 'tiny.yaml')
HAVE_KERNELS = importlib.util.find_spec('ccrl_ros.engine.kernels') is not None


def tiny_mapping(**changes) -> dict:
    with open(TINY, encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    data.update(changes)
    return data


def small_plan(**changes) -> sweep.SweepPlan:
    """A few short sessions of every method (reference engine: well under a second)."""
    base = dict(replications=1, sessions=2, episodes=12, views='full', tau=[0.01, 1],
                omega=[1, 'inf'])
    base.update(changes)
    return sweep.parse_sweep(tiny_mapping(**base))


@pytest.fixture(scope='module')
def tiny_run(tmp_path_factory) -> str:
    """The packaged tiny sweep, run once with the reference engine and the full report."""
    out = str(tmp_path_factory.mktemp('tiny'))
    sweep_cli.run_sweep(sweep.load_sweep(TINY), out, engine='reference', progress=False)
    return out


# --- validation ------------------------------------------------------------------------------

@pytest.mark.parametrize('key, value, pattern', [
    ('lam', 0, r'lam: got 0, allowed a number in \(0, 1\]'),
    ('lam', [0.05, 1.5], r'lam\[1\]: got 1.5, allowed a number in \(0, 1\]'),
    ('omega', -1, r'omega: got -1, allowed a number in \[0, inf\) or inf'),
    ('tau', [0.0], r'tau\[0\]: got 0.0, allowed a number in \[1e-06, 1000\]'),
    ('psi', -0.5, r'psi: got -0.5, allowed a number in \[0, inf\)'),
    ('beta', 0, r'beta: got 0, allowed a number in \(0, 10\]'),
    ('beta', {'I': -1}, r'beta.I: got -1, allowed a number in \(0, 10\]'),
    ('beta', 'best', r'beta: got .best., allowed paper, a number'),
    ('beta', {'II': 0.7}, r'beta.II: is not one of the sweep.s worlds'),
    ('methods', ['ccrl', 'sarsa'], r'methods\[1\]: got .sarsa., allowed one of autonomous, '
                                   r'ccrl, ia, combined'),
    ('views', 'partial', r'views: got .partial., allowed one of full, limited'),
    ('worlds', ['III'], r'worlds\[0\]: unknown world .III.'),
    ('replications', 0, r'replications: got 0, allowed an integer in \[1, 100000\]'),
    ('sessions', 2.5, r'sessions: got 2.5, allowed an integer'),
    ('episodes', 0, r'episodes: got 0, allowed an integer in \[1, 1000000\]'),
    ('seed', -1, r'seed: got -1, allowed an integer in \[0, '),
    ('omega', [1, 1.0], r'omega\[1\]: duplicate value'),
    ('lam', [], r'lam: empty list, give at least one value: a number in \(0, 1\]'),
    ('env', {'colision': 'restart'}, r'env.colision: unknown key, allowed: '),
    ('env', {'max_steps': 0}, r'env.max_steps: got 0, allowed an integer in \[1, 100000\]'),
    ('method', {'lam': 0.1}, r'method.lam: is swept: set it with the top-level lam key'),
    ('learner', {'beta': 1.0}, r'learner.beta: is swept'),
    ('advisor', 'expert', r'advisor: expected a mapping'),
])
def test_bad_values_name_key_and_range(key, value, pattern) -> None:
    with pytest.raises(ConfigError, match=pattern) as info:
        sweep.parse_sweep(tiny_mapping(**{key: value}), source='s.yaml')
    assert '\n' not in str(info.value)
    assert str(info.value).startswith('s.yaml: ')


def test_unknown_and_missing_keys() -> None:
    with pytest.raises(ConfigError, match=r'lamda: unknown key, allowed: methods, worlds'):
        sweep.parse_sweep(tiny_mapping(lamda=0.1))
    data = tiny_mapping()
    del data['methods']
    with pytest.raises(ConfigError, match=r'methods: missing'):
        sweep.parse_sweep(data)


def test_malformed_yaml_is_one_line(tmp_path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('methods: [ccrl, ia\nlam: 0.05\n')
    with pytest.raises(ConfigError, match=r'bad.yaml: sweep: malformed YAML at line \d+') as e:
        sweep.load_sweep(str(bad))
    assert '\n' not in str(e.value)
    dup = tmp_path / 'dup.yaml'
    dup.write_text('methods: [ccrl]\nlam: 0.05\nlam: 0.3\n')
    with pytest.raises(ConfigError, match=r'lam: duplicate key at line 3'):
        sweep.load_sweep(str(dup))
    listy = tmp_path / 'list.yaml'
    listy.write_text('- ccrl\n')
    with pytest.raises(ConfigError, match=r'sweep: expected a mapping'):
        sweep.load_sweep(str(listy))
    with pytest.raises(ConfigError, match=r'no sweep file'):
        sweep.load_sweep(str(tmp_path / 'missing.yaml'))


def test_cli_prints_one_line_and_returns_2(tmp_path, capsys) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('methods: [ccrl]\nomega: -2\n')
    assert sweep_verb.main([str(bad), '--out', str(tmp_path / 'o'), '--engine', 'reference']) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'omega: got -2' in err
    assert not (tmp_path / 'o').exists()


def test_numba_engine_missing_is_refused_before_work(tmp_path, monkeypatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, 'find_spec', lambda name, *a: None
                        if name == 'ccrl_ros.engine.kernels' else real(name, *a))
    with pytest.raises(ConfigError, match=r'engine: the numba engine .* --engine reference'):
        sweep_cli.run_sweep(small_plan(), str(tmp_path / 'o'), engine='numba')
    assert not (tmp_path / 'o').exists()


# --- grid expansion --------------------------------------------------------------------------

def test_grid_expands_only_the_parameters_each_method_uses() -> None:
    plan = sweep.parse_sweep({
        'methods': ['autonomous', 'ccrl', 'ia', 'combined'], 'worlds': ['I', 'II'],
        'views': ['full', 'limited'], 'tau': [0.01, 0.3, 1], 'lam': [0.05, 0.3],
        'omega': [1, 'inf'], 'psi': [0.3, 0.7, 1.0], 'replications': 2, 'sessions': 3})
    by = {m: [c for c in plan.combinations if c.method == m] for m in sweep.METHODS}
    assert len(by['autonomous']) == 2                       # one per world, no view
    assert len(by['ccrl']) == 2 * 2 * 3 * 2 * 2             # worlds views tau lam omega
    assert len(by['ia']) == 2 * 2 * 3 * 3                   # worlds views tau psi
    assert len(by['combined']) == 2 * 2 * 3 * 2 * 2 * 3     # ... and psi
    assert plan.n_sessions == len(plan.combinations) * 6
    assert all(c.view is None and c.tau is None and c.lam is None for c in by['autonomous'])
    assert all(c.psi is None and c.tau is not None for c in by['ccrl'])
    assert all(c.lam is None and c.omega is None and c.psi is not None for c in by['ia'])
    assert {c.omega for c in by['ccrl']} == {1.0, math.inf}
    # beta: paper = 1.3 for world I, 0.7 for world II, for every method.
    assert {(c.world, c.beta) for c in plan.combinations} == {('I', 1.3), ('II', 0.7)}
    assert len(set(plan.combinations)) == len(plan.combinations)


def test_beta_forms_and_session_configs() -> None:
    plan = sweep.parse_sweep({'methods': 'autonomous', 'worlds': ['I', 'II'],
                              'beta': {'I': [1.0, 1.3], 'II': 'paper'}})
    assert [(c.world, c.beta) for c in plan.combinations] == [('I', 1.0), ('I', 1.3),
                                                              ('II', 0.7)]
    plan = sweep.parse_sweep({'methods': ['combined'], 'tau': 0.3, 'lam': 0.2, 'omega': 'inf',
                              'psi': 0.7, 'beta': 0.9, 'episodes': 50,
                              'env': {'collision': 'terminate'}, 'method': {'k': 4},
                              'sp_definition': 'greedy'})
    (combo,) = plan.combinations
    cfg = combo.session_config(plan.base, 123)
    assert isinstance(cfg, SessionConfig)
    assert (cfg.seed, cfg.episodes, cfg.sp_definition) == (123, 50, 'greedy')
    assert (cfg.advisor.tau, cfg.advisor.view, cfg.learner.beta) == (0.3, 'full', 0.9)
    assert (cfg.method.method, cfg.method.lam, cfg.method.psi, cfg.method.k) == (
        'combined', 0.2, 0.7, 4)
    assert math.isinf(cfg.method.omega) and cfg.env.collision == 'terminate'


def test_seeds_are_common_random_numbers() -> None:
    plan = small_plan(seed=11, replications=2, sessions=3)
    seeds = plan.seeds()
    assert seeds[1, 2] == rng.session_seed(11, 1, 2)
    assert len(set(seeds.ravel().tolist())) == 6


@pytest.mark.parametrize('name', ['tiny', 'quick', 'paper'])
def test_packaged_sweeps_are_valid(name) -> None:
    plan = sweep.load_sweep(config_path('sweeps', f'{name}.yaml'))
    methods = {c.method for c in plan.combinations}
    assert methods == set(sweep.METHODS)
    ccrl = [c for c in plan.combinations if c.method == 'ccrl' and c.world == 'I'
            and c.view == 'full']
    assert {0.01, 1.0} <= {c.tau for c in ccrl}
    assert {1.0, math.inf} <= {c.omega for c in ccrl}
    if name == 'paper':
        assert (plan.replications, plan.sessions, plan.episodes) == (5, 100, 200)
        assert {c.tau for c in ccrl} == {0.01, 0.1, 0.3, 0.9, 1.0}
        assert {c.world for c in plan.combinations} == {'I', 'II'}
        assert {c.omega for c in ccrl} == {1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, math.inf}


# --- result files ----------------------------------------------------------------------------

def test_csv_and_parquet_columns_and_rows(tiny_run) -> None:
    plan = sweep.load_sweep(TINY)
    table = pq.read_table(os.path.join(tiny_run, 'sessions.parquet'))
    assert tuple(table.column_names) == sweep.session_columns()
    assert table.num_rows == plan.n_sessions == 84
    with open(os.path.join(tiny_run, 'sessions.csv'), newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == sweep.session_columns() and len(rows) == 84
    auto = [r for r in rows if r['method'] == 'autonomous']
    assert len(auto) == 4 and all(r['view'] == r['tau'] == r['lam'] == r['omega'] == r['psi']
                                  == '' for r in auto)
    ccrl = [r for r in rows if r['method'] == 'ccrl']
    assert {r['omega'] for r in ccrl} == {'1', 'inf'} and all(r['psi'] == '' for r in ccrl)
    ia = [r for r in rows if r['method'] == 'ia']
    assert all(r['lam'] == r['omega'] == '' and r['psi'] == '0.3' for r in ia)
    # The CSV and the Parquet file hold the same rows.
    df = table.to_pandas()
    assert [str(s) for s in df['seed']] == [r['seed'] for r in rows]
    assert [str(h) for h in df['hs']] == [r['hs'] for r in rows]
    curves = np.load(os.path.join(tiny_run, 'curves.npz'))
    assert curves['steps_mean'].shape == (len(plan.combinations), plan.episodes)
    assert (curves['sessions'] == 4).all()


def test_rows_match_the_reference_session(tiny_run) -> None:
    plan = sweep.load_sweep(TINY)
    df = pq.read_table(os.path.join(tiny_run, 'sessions.parquet')).to_pandas()
    for i in (0, 5, 30, 50, 83):
        combo_index, r, s = list(plan.tasks())[i]
        cfg = plan.combinations[combo_index].session_config(plan.base, int(plan.seeds()[r, s]))
        res = run_session(cfg)
        row = df.iloc[i]
        assert (row['replication'], row['session'], row['seed']) == (r, s, cfg.seed)
        assert row['sp'] == res.success and row['sp_final'] == res.sp_final
        assert row['sp_greedy'] == res.sp_greedy
        assert (row['hs'], row['ar'], row['requests']) == (res.hs, res.ar, res.requests)
        assert (row['final_steps'], row['greedy_length']) == (res.final_steps,
                                                              res.greedy_length)
        assert (row['rejected_at'], row['converged_at']) == (res.rejected_at,
                                                             res.converged_at)


def test_deterministic_and_independent_of_chunking(tmp_path) -> None:
    plan = small_plan()
    a, b = str(tmp_path / 'a'), str(tmp_path / 'b')
    sweep_cli.run_sweep(plan, a, engine='reference', chunk=3, progress=False, report=False)
    sweep_cli.run_sweep(small_plan(), b, engine='reference', chunk=50, progress=False,
                        report=False)
    ta = pq.read_table(os.path.join(a, 'sessions.parquet'))
    tb = pq.read_table(os.path.join(b, 'sessions.parquet'))
    assert ta.equals(tb)
    with open(os.path.join(a, 'sessions.csv'), 'rb') as fa, \
            open(os.path.join(b, 'sessions.csv'), 'rb') as fb:
        assert fa.read() == fb.read()
    ca, cb = np.load(os.path.join(a, 'curves.npz')), np.load(os.path.join(b, 'curves.npz'))
    assert np.array_equal(ca['steps_mean'], cb['steps_mean'])
    # An existing result is kept unless forced.
    with pytest.raises(ConfigError, match=r'out: .* already holds sessions.parquet'):
        sweep_cli.run_sweep(plan, a, engine='reference', progress=False, report=False)


@pytest.mark.skipif(not HAVE_KERNELS, reason='ccrl_ros.engine.kernels (numba) not available')
def test_numba_engine_gives_the_same_rows(tmp_path) -> None:
    plan = small_plan()
    sweep_cli.run_sweep(plan, str(tmp_path / 'r'), engine='reference', progress=False,
                        report=False)
    sweep_cli.run_sweep(plan, str(tmp_path / 'n'), engine='numba', progress=False, report=False)
    assert pq.read_table(str(tmp_path / 'r' / 'sessions.parquet')).equals(
        pq.read_table(str(tmp_path / 'n' / 'sessions.parquet')))


# --- report ----------------------------------------------------------------------------------

def test_tables_and_plots_produced(tiny_run) -> None:
    with open(os.path.join(tiny_run, 'tables.md'), encoding='utf-8') as fh:
        text = fh.read()
    for heading in ('## World I, full view', '## World I, limited view'):
        assert heading in text
    assert 'Expert (0.01)' in text and 'Random (1)' in text and 'All levels' in text
    assert 'Autonomous baseline' in text
    for method in ('CCRL', 'IA', 'Combined'):
        # Two tables x (two tau levels + all levels), bold or not.
        assert len(re.findall(rf'\| (\*\*)?{method}(\*\*)? \|', text)) == 6
    for png in ('fig1_advisor_skill_I.png', 'fig3_ccrl_no_assessment_I_limited.png',
                'fig4_ccrl_assessment_I_limited.png', 'curves_I_full_tau0.01.png'):
        assert os.path.getsize(os.path.join(tiny_run, png)) > 1000
    assert os.path.exists(os.path.join(tiny_run, 'combinations.csv'))
    assert os.path.exists(os.path.join(tiny_run, 'run.json'))


def test_advisor_skill_fast_path_matches_the_advisor() -> None:
    from ccrl_ros.config import AdvisorConfig, EnvConfig
    from ccrl_ros.core.advisor import SimulatedAdvisor
    from ccrl_ros.core.world import load_world, optimal_q
    from ccrl_ros.engine.advisor_skill import advisor_episode, advisor_episodes, advisor_skill
    world = load_world('I')
    for env in (EnvConfig(), EnvConfig(collision='terminate')):
        trans = world.compile(env)
        q_star = optimal_q(trans, 0.9)
        for tau in (0.01, 0.3, 1.0):
            adv = SimulatedAdvisor.build(trans, AdvisorConfig(tau=tau), 5, q_star=q_star)
            steps, reached = advisor_episodes(adv, trans, 40)
            one_by_one = [advisor_episode(adv, trans, n) for n in range(1, 41)]
            assert list(zip(steps.tolist(), reached.tolist())) == one_by_one
    expert, novice = advisor_skill('I', taus=(0.01, 1.0), episodes=100)
    assert expert.pct_optimal > 90 and expert.mean_steps < 14
    assert novice.pct_optimal == 0 and novice.mean_steps > 100


def test_tables_cli_runs_separately(tiny_run, capsys) -> None:
    os.remove(os.path.join(tiny_run, 'tables.md'))
    parser = argparse.ArgumentParser()
    tables_verb.add_arguments(parser)
    assert tables_verb.run_cli(parser.parse_args([tiny_run, '--w1', '0.7', '--no-plots'])) == 0
    assert capsys.readouterr().out.strip().endswith('tables.md')
    with open(os.path.join(tiny_run, 'tables.md'), encoding='utf-8') as fh:
        assert 'W1 = 0.7 (SP), W2 = 0.3 (HS)' in fh.read()
    assert tables_verb.run_cli(parser.parse_args([tiny_run, '--w1', '2', '--no-plots'])) == 2
    assert 'w1: got 2' in capsys.readouterr().err
    assert tables_verb.run_cli(parser.parse_args([os.path.dirname(tiny_run) + '/none'])) == 2


# --- chunks, parts and --resume --------------------------------------------------------------

ENGINE = 'numba' if HAVE_KERNELS else 'reference'


class Stop(Exception):
    """Stands for a crash or Ctrl-C in the middle of a sweep."""


def stop_after(monkeypatch, k: int, exc: type[BaseException] = Stop) -> list[int]:
    """Make the sweep fail when it is about to store its (k+1)-th chunk; the chunks stored."""
    original = sweep._Parts.write
    stored: list[int] = []

    def write(self, index, table, res) -> None:
        if len(stored) >= k:
            raise exc('stopped')
        original(self, index, table, res)
        stored.append(index)

    monkeypatch.setattr(sweep._Parts, 'write', write)
    return stored


def count_computed(monkeypatch) -> list[int]:
    """Record the start of every chunk computed in this process."""
    original = sweep.compute_chunk
    starts: list[int] = []

    def compute(plan, start, stop, *args, **kwargs):
        starts.append(start)
        return original(plan, start, stop, *args, **kwargs)

    monkeypatch.setattr(sweep.run, 'compute_chunk', compute)
    return starts


def assert_same_results(a: str, b: str) -> None:
    """Two sweep directories hold the same rows (Parquet and CSV bytes) and curves."""
    ta = pq.read_table(os.path.join(a, 'sessions.parquet'))
    tb = pq.read_table(os.path.join(b, 'sessions.parquet'))
    assert ta.schema == tb.schema and ta.num_rows == tb.num_rows
    assert ta.equals(tb)
    with open(os.path.join(a, 'sessions.csv'), 'rb') as fa, \
            open(os.path.join(b, 'sessions.csv'), 'rb') as fb:
        assert fa.read() == fb.read()
    ca, cb = np.load(os.path.join(a, 'curves.npz')), np.load(os.path.join(b, 'curves.npz'))
    assert ca.files == cb.files
    for name in ca.files:
        assert np.array_equal(ca[name], cb[name], equal_nan=ca[name].dtype.kind == 'f'), name


def two_world_plan() -> sweep.SweepPlan:
    return small_plan(worlds=['I', 'II'], replications=2, sessions=3, episodes=8)


def test_chunks_cover_the_tasks_in_order_and_never_mix_worlds() -> None:
    plan = two_world_plan()
    tasks = list(plan.tasks())
    for size in (1, 4, 7, 10 ** 6):
        bounds = sweep.plan_chunks(plan, size)
        assert bounds[0][0] == 0 and bounds[-1][1] == plan.n_sessions
        assert all(b0[1] == b1[0] for b0, b1 in zip(bounds, bounds[1:]))
        got = []
        for a, b in bounds:
            assert 0 < b - a <= size
            combo, rep, sess = sweep.chunk_tasks(plan, a, b)
            assert len({plan.combinations[c].world for c in combo.tolist()}) == 1
            got += list(zip(combo.tolist(), rep.tolist(), sess.tolist()))
        assert got == tasks
    # Cut at world changes only when the world changes, not per combination.
    assert len(sweep.plan_chunks(plan, 10 ** 6)) == len(
        [m for m in sweep.METHODS]) * 2


def test_compute_chunk_is_a_pure_function_of_plan_and_range(tmp_path) -> None:
    plan = two_world_plan()
    a, b = sweep.plan_chunks(plan, 5)[3]
    one = sweep.compute_chunk(plan, a, b, ENGINE)
    two = sweep.compute_chunk(two_world_plan(), a, b, ENGINE)
    for name in ('combo', 'replication', 'session', 'seed', 'counts', 'steps', 'helped',
                 'reached'):
        assert np.array_equal(getattr(one, name), getattr(two, name))
    assert all(np.array_equal(one.measures[k], two.measures[k]) for k in one.measures)
    assert one.seed.tolist() == [int(plan.seeds()[r, s]) for r, s in
                                 zip(one.replication.tolist(), one.session.tolist())]
    # The same rows as in a whole run.
    out = str(tmp_path / 'o')
    sweep_cli.run_sweep(plan, out, engine=ENGINE, chunk=5, progress=False, report=False)
    rows = pq.read_table(os.path.join(out, 'sessions.parquet')).slice(a, b - a).to_pandas()
    assert rows['seed'].tolist() == one.seed.tolist()
    assert rows['hs'].tolist() == one.measures['hs'].tolist()
    assert not os.path.exists(os.path.join(out, 'parts'))
    # A worker refuses a world whose content differs from the client's.
    with pytest.raises(ConfigError, match=r'worlds: world .I. on this worker differs'):
        sweep.compute_chunk(plan, 0, 2, ENGINE, {'I': '0' * 64, 'II': '0' * 64})


def test_interrupted_sweep_resumes_without_redoing_finished_chunks(tmp_path,
                                                                   monkeypatch) -> None:
    plan = two_world_plan()
    whole, cut = str(tmp_path / 'whole'), str(tmp_path / 'cut')
    sweep_cli.run_sweep(plan, whole, engine=ENGINE, chunk=4, progress=False, report=False)
    n_chunks = len(sweep.plan_chunks(plan, 4))
    assert n_chunks > 6
    with monkeypatch.context() as m:
        stored = stop_after(m, 5)
        with pytest.raises(Stop):
            sweep_cli.run_sweep(plan, cut, engine=ENGINE, chunk=4, progress=False, report=False)
    assert stored == [0, 1, 2, 3, 4]
    assert not os.path.exists(os.path.join(cut, 'sessions.parquet'))
    assert not [n for n in os.listdir(cut) if n.endswith('.partial')]
    parts = os.path.join(cut, 'parts')
    assert sorted(os.listdir(parts)) == sorted(
        ['_manifest.json', '_curves'] + [f'chunk-{i:06d}.parquet' for i in range(5)])
    assert sorted(os.listdir(os.path.join(parts, '_curves'))) == [
        f'chunk-{i:06d}.npz' for i in range(5)]
    # The parts directory is a Parquet dataset of the rows so far.
    peek = pq.read_table(os.path.join(cut, 'parts'))
    assert peek.num_rows == sum(b - a for a, b in sweep.plan_chunks(plan, 4)[:5])
    # A repeated command does not silently start over.
    with pytest.raises(ConfigError, match=r'out: .* holds an interrupted sweep \(5 of '
                       rf'{n_chunks} chunks finished\); use --resume'):
        sweep_cli.run_sweep(plan, cut, engine=ENGINE, chunk=4, progress=False, report=False)
    computed = count_computed(monkeypatch)
    summary = sweep_cli.run_sweep(plan, cut, engine=ENGINE, progress=False, report=False,
                                  resume=True)
    assert computed == [a for a, _ in sweep.plan_chunks(plan, 4)[5:]]
    assert (summary.chunks, summary.chunk_size, summary.chunks_resumed) == (n_chunks, 4, 5)
    assert_same_results(whole, cut)
    assert not os.path.exists(os.path.join(cut, 'parts'))
    with open(os.path.join(cut, 'run.json'), encoding='utf-8') as fh:
        info = json.load(fh)
    with open(os.path.join(whole, 'run.json'), encoding='utf-8') as fh:
        assert info['agent_steps'] == json.load(fh)['agent_steps']
    assert (info['chunks'], info['chunks_resumed'], info['scheduler']) == (n_chunks, 5, '')


def test_resume_redoes_lost_or_damaged_parts(tmp_path, monkeypatch) -> None:
    plan = two_world_plan()
    whole, cut = str(tmp_path / 'whole'), str(tmp_path / 'cut')
    sweep_cli.run_sweep(plan, whole, engine=ENGINE, chunk=4, progress=False, report=False)
    with monkeypatch.context() as m:
        stop_after(m, 6)
        with pytest.raises(Stop):
            sweep_cli.run_sweep(plan, cut, engine=ENGINE, chunk=4, progress=False, report=False)
    parts = os.path.join(cut, 'parts')
    os.remove(os.path.join(parts, '_curves', 'chunk-000001.npz'))     # lost
    with open(os.path.join(parts, 'chunk-000003.parquet'), 'r+b') as fh:  # torn
        fh.truncate(40)
    computed = count_computed(monkeypatch)
    summary = sweep_cli.run_sweep(plan, cut, engine=ENGINE, progress=False, report=False,
                                  resume=True)
    bounds = sweep.plan_chunks(plan, 4)
    assert computed == [bounds[i][0] for i in [1, 3] + list(range(6, len(bounds)))]
    assert summary.chunks_resumed == 4
    assert_same_results(whole, cut)


def test_resume_refuses_a_different_sweep(tmp_path, monkeypatch) -> None:
    plan = two_world_plan()
    out = str(tmp_path / 'o')
    with monkeypatch.context() as m:
        stop_after(m, 2)
        with pytest.raises(Stop):
            sweep_cli.run_sweep(plan, out, engine=ENGINE, chunk=4, progress=False, report=False)
    other = small_plan(worlds=['I', 'II'], replications=2, sessions=3, episodes=8, seed=99)
    with pytest.raises(ConfigError, match=r'resume: the sweep differs from the interrupted'):
        sweep_cli.run_sweep(other, out, engine=ENGINE, progress=False, report=False, resume=True)
    with pytest.raises(ConfigError, match=r'resume: the chunk size \(5\) differs from the '
                       r'interrupted run.s \(4\)'):
        sweep_cli.run_sweep(plan, out, engine=ENGINE, chunk=5, progress=False, report=False,
                            resume=True)
    with pytest.raises(ConfigError, match=r'resume: --resume continues .* give one of them'):
        sweep_cli.run_sweep(plan, out, engine=ENGINE, progress=False, report=False, resume=True,
                            force=True)
    # A changed description is no reason to refuse.
    relabelled = small_plan(worlds=['I', 'II'], replications=2, sessions=3, episodes=8,
                            description='same sessions, other words')
    assert sweep.plan_fingerprint(relabelled) == sweep.plan_fingerprint(plan)
    # --force starts over; --resume on a finished sweep has nothing to do.
    computed = count_computed(monkeypatch)
    sweep_cli.run_sweep(other, out, engine=ENGINE, chunk=4, progress=False, report=False,
                        force=True)
    assert len(computed) == len(sweep.plan_chunks(other, 4))
    with pytest.raises(ConfigError, match=r'resume: .* already holds a finished sweep'):
        sweep_cli.run_sweep(other, out, engine=ENGINE, progress=False, report=False, resume=True)
    # --resume without an interrupted sweep is refused: it would silently start one.
    fresh = str(tmp_path / 'fresh')
    with pytest.raises(ConfigError, match=r'resume: .*fresh does not exist: no sweep to resume'):
        sweep_cli.run_sweep(plan, fresh, engine=ENGINE, chunk=4, progress=False, report=False,
                            resume=True)
    assert not os.path.exists(fresh)
    assert sweep_cli.run_sweep(plan, fresh, engine=ENGINE, chunk=4, progress=False,
                               report=False).chunks_resumed == 0
    # An interrupted --force leaves no stale result next to its parts: it can be resumed.
    with monkeypatch.context() as m:
        stop_after(m, 1)
        with pytest.raises(Stop):
            sweep_cli.run_sweep(plan, fresh, engine=ENGINE, chunk=4, progress=False,
                                report=False, force=True)
    assert not os.path.exists(os.path.join(fresh, 'sessions.parquet'))
    assert sweep_cli.run_sweep(plan, fresh, engine=ENGINE, progress=False, report=False,
                               resume=True).chunks_resumed == 1


def test_cli_ctrl_c_keeps_the_chunks_for_resume(tmp_path, monkeypatch, capsys) -> None:
    out = str(tmp_path / 'o')
    config = tmp_path / 's.yaml'
    config.write_text(yaml.safe_dump(tiny_mapping(replications=1, sessions=2, episodes=8)))
    args = [str(config), '--out', out, '--engine', ENGINE, '--chunk', '5', '--quiet',
            '--no-report']
    with monkeypatch.context() as m:
        stop_after(m, 2, KeyboardInterrupt)
        assert sweep_verb.main(args) == 130
    assert 'interrupted; the finished chunks are kept in' in capsys.readouterr().err
    assert sweep_verb.main(args) == 2
    assert 'use --resume to continue it' in capsys.readouterr().err
    assert sweep_verb.main(args + ['--resume']) == 0
    assert '2 of 9 chunks resumed' in capsys.readouterr().out
    assert pq.read_table(os.path.join(out, 'sessions.parquet')).num_rows == 42


def test_local_path_does_not_import_dask(tmp_path) -> None:
    code = ('import sys\n'
            'from ccrl_ros.engine import sweep\n'
            'plan = sweep.parse_sweep({"methods": ["ccrl"], "replications": 1, "sessions": 2,'
            ' "episodes": 5})\n'
            f'sweep.run_sweep(plan, {str(tmp_path / "o")!r}, engine="reference", '
            'progress=False)\n'
            'assert not {"dask", "distributed"} & set(sys.modules), "dask imported"\n')
    repo = os.path.dirname(os.path.dirname(os.path.abspath(ccrl_ros.__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (repo, os.environ.get('PYTHONPATH')) if p))
    subprocess.run([sys.executable, '-c', code], check=True, env=env, timeout=120)
