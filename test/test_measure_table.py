"""The measure table (core/measures.py): a measure added from this one file reaches a sweep's
sessions files, its tables and combinations, and a bag's measures, runs and report; the
results of before it was added stay readable."""
from __future__ import annotations

import csv
import json
import os

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from ccrl_ros.analysis.runs.bag_report import analyze, read_episodes_csv
from ccrl_ros.analysis.runs.report_html import render
from ccrl_ros.analysis.sweeps import measures as sweep_measures
from ccrl_ros.analysis.sweeps import tables
from ccrl_ros.core import measures as core_measures
from ccrl_ros.core.session import run_session
from ccrl_ros.engine import sweep
from ccrl_ros.errors import ConfigError
from ccrl_ros.resources import config_path
from test_analysis_bags import CASES, write_session_bag

SLOW = core_measures.Measure(
    'slow_episodes', 'int32', 'SE', 'SE: episodes longer than the optimal path', 'episodes',
    lambda a: (a.steps > a.optimal_length[..., None]).sum(axis=-1),
    caption='mean episodes longer than the optimum', in_tables=True)
"""The dummy measure: episodes that took more steps than the world's shortest path."""


@pytest.fixture
def slow(monkeypatch) -> core_measures.Measure:
    """The table with SLOW added, for this test only."""
    monkeypatch.setattr(core_measures, 'MEASURES', core_measures.MEASURES + (SLOW,))
    return SLOW


def small_plan() -> sweep.SweepPlan:
    """Every method of the tiny sweep, a few short sessions (reference engine: seconds)."""
    with open(config_path('sweeps', 'tiny.yaml'), encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    data.update(replications=2, sessions=2, episodes=12, views='full', tau=[0.01, 1],
                omega=[1, 'inf'])
    return sweep.parse_sweep(data)


def run(plan: sweep.SweepPlan, out: str, **kwargs) -> None:
    sweep.run_sweep(plan, out, engine='reference', progress=False, **kwargs)


def test_a_new_measure_is_in_the_sweeps_files_and_tables(slow, tmp_path) -> None:
    plan = small_plan()
    out = str(tmp_path / 's')
    run(plan, out)
    tables.write_report(out, plots=False)
    table = pq.read_table(os.path.join(out, 'sessions.parquet'))
    assert table.schema.field('slow_episodes').type == pa.int32()
    assert tuple(table.column_names) == sweep.session_columns()
    assert sweep.session_columns().index('slow_episodes') == sweep.session_columns().index(
        'last_helped') + 1                                  # after the table's other measures
    df = table.to_pandas()
    assert df['slow_episodes'].between(0, plan.episodes).all()
    assert df['slow_episodes'].nunique() > 2
    # Each session's value is the reference session's, measured by the same record.
    for i in (0, 7, len(df) - 1):
        combo, r, s = list(plan.tasks())[i]
        cfg = plan.combinations[combo].session_config(plan.base, int(plan.seeds()[r, s]))
        res = run_session(cfg)
        want = sum(e.steps > res.optimal_length for e in res.episodes)
        assert df['slow_episodes'].iloc[i] == res.measures()['slow_episodes'] == want
    with open(os.path.join(out, 'sessions.csv'), newline='', encoding='utf-8') as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r['slow_episodes']) for r in rows] == df['slow_episodes'].tolist()
    # Summarised per combination (the mean over replications of the sessions' mean) ...
    combos = pd.read_csv(os.path.join(out, 'combinations.csv'))
    ccrl = df[df['method'] == 'ccrl']
    ccrl = ccrl[(ccrl['tau'] == 0.01) & (ccrl['omega'] == 1.0)]
    want_mean = ccrl.groupby('replication')['slow_episodes'].mean().mean()
    got = combos[(combos['method'] == 'ccrl') & (combos['tau'] == 0.01)
                 & (combos['omega'] == 1.0)]['slow_episodes']
    assert got.tolist() == pytest.approx([want_mean])
    # ... and a column of the tables, with its legend.
    with open(os.path.join(out, 'tables.md'), encoding='utf-8') as fh:
        text = fh.read()
    assert '| Advisor (τ) | Method | Parameters | SP | HS | AR | SE | Score | p |' in text
    assert 'SE = mean episodes longer than the optimum.' in text
    analysis = sweep_measures.analyse(sweep_measures.load_sessions(out))
    best = tables.build_tables(analysis)[0].blocks[0].rows[0]
    cell = f'{best.values["slow_episodes"]:.1f}'
    assert f'| {best.params} | {best.sp:.1f}% | {best.hs:.1f} | {best.ar:.1f} | {cell} |' in \
        text.replace('**', '')


def test_a_new_measure_is_in_a_bags_measures_runs_and_report(slow, tmp_path) -> None:
    bags = []
    for name in ('ccrl_limited', 'ia_expert'):
        write_session_bag(CASES[name], tmp_path / name)
        bags.append(str(tmp_path / name))
    # The plots (20 s) are left out: the page is the one analyze writes, without figures.
    analyses, comparison = analyze(bags, str(tmp_path / 'out'), plots=False, html=False,
                                   audit=False)
    assert comparison is not None
    for a, name in zip(analyses, ('ccrl_limited', 'ia_expert')):
        out = tmp_path / 'out' / a.run.label
        steps = read_episodes_csv(out / 'episodes.csv')['steps']
        want = int((steps > a.measures['optimal_length']).sum())
        assert want > 0
        doc = json.loads((out / 'measures.json').read_text())
        assert doc['measures']['slow_episodes'] == want == a.measures['slow_episodes']
    runs = pd.read_csv(tmp_path / 'out' / 'runs.csv')
    assert runs['slow_episodes'].tolist() == [a.measures['slow_episodes'] for a in analyses]
    assert 'slow_episodes' in comparison.columns
    html = render(analyses, comparison, runs)
    for a in analyses:          # the run's measures table: the record's text, then the value
        assert ('<td>SE: episodes longer than the optimal path</td><td class="num">'
                f'{a.measures["slow_episodes"]}</td>') in html
    assert '<th>SE</th><th>Score</th>' in html                     # the comparison
    assert '<th>AR</th><th>SE</th><th>greedy path length</th>' in html     # the runs


def test_results_of_before_a_measure_was_added_stay_readable(monkeypatch, tmp_path) -> None:
    out = str(tmp_path / 'old')
    run(small_plan(), out)                                 # the table without the measure
    old_columns = pq.read_schema(os.path.join(out, 'sessions.parquet')).names
    monkeypatch.setattr(core_measures, 'MEASURES', core_measures.MEASURES + (SLOW,))
    assert 'slow_episodes' not in old_columns
    frame = sweep_measures.load_sessions(out)
    assert frame['slow_episodes'].isna().all() and frame['hs'].notna().all()
    tables.write_report(out, plots=False)
    with open(os.path.join(out, 'tables.md'), encoding='utf-8') as fh:
        text = fh.read()
    assert '| SE |' in text and ' | — | ' in text and '| nan' not in text
    combos = pd.read_csv(os.path.join(out, 'combinations.csv'))
    assert combos['slow_episodes'].isna().all() and combos['hs'].notna().all()
    # A column that is neither a measure nor the file's is refused in one line.
    with pytest.raises(ConfigError, match=r"results: .* has no column 'nope': not the "
                       'sessions file of a ccrl sweep'):
        sweep_measures.load_sessions(out, ('method', 'nope'))


def test_a_resume_under_another_measure_table_is_refused(monkeypatch, tmp_path) -> None:
    out = str(tmp_path / 'r')
    stored: list[int] = []
    original = sweep._Parts.write

    def write(self, index, table, res) -> None:
        if stored:
            raise KeyboardInterrupt('stopped')
        original(self, index, table, res)
        stored.append(index)

    monkeypatch.setattr(sweep._Parts, 'write', write)
    with pytest.raises(KeyboardInterrupt):
        run(small_plan(), out, chunk=10)
    assert stored == [0]
    monkeypatch.setattr(core_measures, 'MEASURES', core_measures.MEASURES + (SLOW,))
    monkeypatch.setattr(sweep._Parts, 'write', original)
    with pytest.raises(ConfigError, match=r"resume: the sessions files' columns \(the "
                       r'measure table\) differs'):
        run(small_plan(), out, chunk=10, resume=True)
    # The table it was started with resumes it.
    monkeypatch.setattr(core_measures, 'MEASURES', core_measures.MEASURES[:-1])
    run(small_plan(), out, chunk=10, resume=True)
    table = pq.read_table(os.path.join(out, 'sessions.parquet'))
    assert table.num_rows == small_plan().n_sessions and 'slow_episodes' not in table.schema.names


FILES_OF_BEFORE_THE_TABLE = (
    'method', 'world', 'view', 'tau', 'lam', 'omega', 'psi', 'beta', 'variant', 'advisor',
    'replication', 'session', 'seed', 'sp', 'sp_final', 'sp_greedy', 'hs', 'ar', 'requests',
    'final_steps', 'greedy_length', 'rejected_at', 'converged_at', 'guided_after',
    'refused_after', 'last_helped')
"""The sessions files' columns before the measure table (then a literal in plan.py): the
table's must begin with them, in this order, for existing results to read the same."""


def test_the_table_writes_the_sessions_files_of_before_it() -> None:
    from ccrl_ros.engine.sweep.store import _schema
    schema = _schema()
    names = schema.names
    assert tuple(names[:len(FILES_OF_BEFORE_THE_TABLE)]) == FILES_OF_BEFORE_THE_TABLE
    assert tuple(names[len(FILES_OF_BEFORE_THE_TABLE):]) == sweep.ADVISOR_COLUMNS
    bools = {'sp', 'sp_final', 'sp_greedy'} | {f'refused_a{k}' for k in range(4)}
    for field in schema:
        if field.name in core_measures.names() or field.name in sweep.ADVISOR_COLUMNS:
            assert field.type == (pa.bool_() if field.name in bools else pa.int32()), field
    # The per-combination columns of before: combinations.csv keeps its columns.
    assert sweep_measures.read_columns()[-5:] == ('sp', 'hs', 'ar', 'requests', 'final_steps')
    assert [m.name for m in core_measures.in_tables()] == ['sp', 'hs', 'ar']
