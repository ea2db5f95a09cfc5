"""What suits a recorded advisor (ccrl_ros.studies.advisor_match) and ``ccrl analyze`` showing
it: the search's numbers are the engine's, the picks are the best of them, and the layers
stay apart."""
from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from advisor_bags import write_advisor_bag
from ccrl_ros import cli
from ccrl_ros.analysis.sweeps import measures as paper_measures
from ccrl_ros.analysis.runs.advisor_session import advisor_section
from ccrl_ros.analysis.runs.bag_episodes import load_run
from ccrl_ros.config import AdvisorConfig
from ccrl_ros.core import rng
from ccrl_ros.engine.batch import run_batch
from ccrl_ros.engine.sweep import batch_measures
from ccrl_ros.errors import ConfigError
from ccrl_ros.studies.advisor_match import (Combo, MatchOptions, grid_combos, match_section,
                                            skill_points)
from test_analysis_bags import session, write_session_bag

ROOT = Path(__file__).resolve().parents[1] / 'ccrl_ros'


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_layers_the_engine_and_the_analysis_never_import_the_studies():
    for layer in ('core', 'engine', 'analysis', 'nodes', 'bag'):
        for path in (ROOT / layer).rglob('*.py'):
            bad = [m for m in _imports(path) if m.startswith('ccrl_ros.studies')]
            assert not bad, (path, bad)
    # The advisor's analysis reads bags and fits; it runs no engine.
    for name in ('advisor/advisor_fit', 'runs/advisor_session', 'runs/advisor_plots',
                 'runs/advisor_html'):
        mods = _imports(ROOT / 'analysis' / f'{name}.py')
        assert not [m for m in mods if m.startswith('ccrl_ros.engine')], (name, mods)


@pytest.fixture(scope='module')
def small_grid(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp('grid') / 'grid.yaml'
    path.write_text(yaml.safe_dump({'lam': [0.05, 0.9], 'omega': [1, 'inf'],
                                    'psi': [0.3, 1.0]}))
    return str(path)


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('bag') / 'b'
    cfg = session(seed=3, episodes=30, advisor={'tau': 0.3},
                  method={'method': 'ccrl', 'lam': 0.2, 'omega': 2, 'k': 3})
    write_advisor_bag(cfg, path)
    return path


def test_the_grid_is_the_papers():
    combos = grid_combos()
    assert len(combos) == 7 * 8 + 7 + 7 * 8 * 7
    assert Combo('combined', 0.05, 1.0, 1.0) in combos and Combo('ia', psi=1.3) in combos
    assert Combo('ccrl', 0.3, float('inf')) in combos


def test_the_match_is_the_engines_best(bag, small_grid):
    run = load_run(bag)
    section = advisor_section(run)
    (report,) = section.advisors
    opts = MatchOptions(sessions=4, confirm=12, finalists=3, seed=5, grid=small_grid)
    measures = {'sp': True, 'hs': 77, 'hs_by_advisor': [77]}
    match_section(run, section, measures, opts)
    m = report.match
    assert m is not None
    points = skill_points(report.estimate, 'full', 0.9)
    tau = report.estimate.tau
    assert [p['tau'] for p in m['points']] == [p.advisor.tau for p in points]
    assert m['points'][0]['tau'] == tau.value and len(points) == 3
    # The session's own combination, as recorded.
    s = m['session']
    assert (s['method'], s['lam'], s['omega'], s['psi']) == ('ccrl', 0.2, 2.0, None)
    assert s['recorded'] == {'sp': True, 'hs': 77, 'hs_this_advisor': 77,
                             'greedy_length': None, 'optimal_length': None}
    # The best is the best of the stage-two entries, by Score at tau^.
    entries = m['by_method']
    assert m['best']['score'] == max(e['score'] for e in entries)
    assert m['best_sp']['sp'] >= max(e['sp'] for e in entries)
    assert {e['method'] for e in entries} == {'ccrl', 'ia', 'combined'}
    # Its SP and HS are those of confirm engine sessions of the second replication.
    b = m['best']
    base = run.config.replace(env=run.env)
    combo = Combo(b['method'], b['lam'], b['omega'], b['psi'])
    cfgs = [base.replace(advisor=AdvisorConfig(tau=tau.value), advisors=(),
                         method=combo.method_config(base.method),
                         seed=rng.session_seed(5, 1, i)) for i in range(12)]
    res = batch_measures(run_batch(cfgs))
    assert b['sp'] == pytest.approx(100 * np.mean(res['sp']))
    assert b['hs'] == pytest.approx(np.mean(res['hs']))
    assert 0 <= m['autonomous_sp'] <= 100
    size = m['size']
    assert size['grid_combinations'] == 2 * 2 + 2 + 2 * 2 * 2
    assert size['engine_sessions'] == (14 * 4 + (size['finalists'] + 1) * 12) * 3
    assert size['agent_steps'] > 0 and size['seconds'] > 0
    assert 'this advisor behaves like τ ≈' in m['text']
    assert f'{b["text"]} reaches SP {b["sp"]:.0f} %' in m['text']
    assert 'this session used CCRL with Λ=0.2, Ω=2 and reached SP yes with HS 77' in m['text']
    # The Score is eq. 8 with stage one's bounds over the grid at that skill point.
    for j, (per, nb) in enumerate(zip(b['per_point'], m['normalisation'])):
        want = paper_measures.score(np.array([per['sp']]), np.array([per['hs']]),
                                    nb['sp_min'], nb['sp_max'], nb['hs_min'], nb['hs_max'])
        assert per['score'] == pytest.approx(float(want[0]))
        assert nb['sp_min'] <= nb['sp_max'] and nb['hs_min'] <= nb['hs_max']
    # Same seed, same answer.
    section2 = advisor_section(run)
    match_section(run, section2, measures, opts)
    again = section2.advisors[0].match
    assert again['best']['text'] == b['text'] and again['best']['sp'] == b['sp']


def test_match_options_are_checked():
    with pytest.raises(ConfigError, match='match_sessions: got -1'):
        MatchOptions(sessions=-1)
    with pytest.raises(ConfigError, match='match_model'):
        MatchOptions(model='gaussian')
    with pytest.raises(ConfigError, match='w1'):
        MatchOptions(w1=2.0)


def test_ccrl_analyze_shows_the_advisor_in_json_html_and_terminal(bag, small_grid, tmp_path,
                                                                  capsys):
    out = tmp_path / 'o'
    code = cli.main(['analyze', str(bag), '--out', str(out), '--match-sessions', '2',
                     '--match-confirm', '6', '--match-finalists', '2', '--match-grid',
                     small_grid])
    text, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads((out / 'measures.json').read_text())['advisor_skill']
    assert doc['status'] == 'estimated'
    (adv,) = doc['advisors']
    tau = adv['skill']['tau']
    assert tau['low'] <= tau['value'] <= tau['high']
    assert adv['skill']['counts']['fitted'] > 0 and adv['human']['requests'] > 0
    assert set(adv['skill']['models']) == {'softmax', 'reliable', 'adversarial', 'degrading'}
    assert adv['match']['text'].startswith('this advisor behaves like')
    html = (out / 'report.html').read_text()
    assert 'data-skill="1"' in html and 'data-match="1"' in html
    assert 'advisor_skill.png' in html and 'advisor_response.png' in html
    assert (out / 'advisor_skill.png').is_file() and (out / 'advisor_response.png').is_file()
    assert 'advisor 0 (simulated advisor): behaves like tau' in text
    assert 'this advisor behaves like' in text
    # Without the search: the skill, no match.
    code = cli.main(['analyze', str(bag), '--out', str(tmp_path / 'p'), '--match-sessions',
                     '0'])
    capsys.readouterr()
    assert code == 0
    doc = json.loads((tmp_path / 'p' / 'measures.json').read_text())['advisor_skill']
    assert 'match' not in doc['advisors'][0] and doc['advisors'][0]['skill']['tau']


def test_ccrl_analyze_without_advice_says_so(tmp_path, capsys):
    cfg = session(seed=4, episodes=12, advisor={'tau': 0.1}, method={'method': 'ccrl'})
    write_session_bag(cfg, tmp_path / 'b', events=False)
    code = cli.main(['analyze', str(tmp_path / 'b'), '--out', str(tmp_path / 'o')])
    text, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads((tmp_path / 'o' / 'measures.json').read_text())['advisor_skill']
    assert doc['status'] == 'no advice recorded' and doc['advisors'] == []
    assert 'no advice recorded' in text
    html = (tmp_path / 'o' / 'report.html').read_text()
    assert 'data-no-advice="1"' in html and 'no advice recorded' in html
    assert 'data-skill' not in html and not (tmp_path / 'o' / 'advisor_skill.png').exists()


def test_bad_match_options_are_one_line(bag, tmp_path, capsys):
    code = cli.main(['analyze', str(bag), '--out', str(tmp_path / 'o'), '--match-sessions',
                     '-3'])
    _out, err = capsys.readouterr()
    assert code == 2 and err.strip().count('\n') == 0 and 'match_sessions: got -3' in err
