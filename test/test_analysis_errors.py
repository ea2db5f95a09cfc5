"""ccrl analyze and ccrl audit on bad input: one line saying what is wrong, exit status 2;
a truncated bag is analysed up to its last complete episode with a warning; and neither
command needs rclpy."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ccrl_ros import cli
from ccrl_ros.analysis.runs.bag_report import read_episodes_csv
from ccrl_ros.bag.writer import BagWriter
from test_analysis_bags import CASES, T0, assert_equals_engine, store, write_session_bag

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('good') / 'run'
    write_session_bag(CASES['ccrl_limited'], path)
    return path


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert 'Traceback' not in err
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize('command', ['analyze', 'audit'])
def test_a_folder_that_is_not_a_bag(command, tmp_path, capsys):
    (tmp_path / 'notes.txt').write_text('hello')
    argv = [command, str(tmp_path)] + (['--out', str(tmp_path / 'out')]
                                       if command == 'analyze' else [])
    code, _out, err = run(argv, capsys)
    assert_one_line_error(code, err, 'not a rosbag2 folder')
    code, _out, err = run([command, str(tmp_path / 'nowhere')] + argv[2:], capsys)
    assert_one_line_error(code, err, 'no such bag folder')


def _string_bag(path: Path, topics: dict[str, str]) -> None:
    s = store()
    w = BagWriter(path, flush_period=None).open()
    for topic, ty in topics.items():
        conn = w.add_connection(topic, ty)
        if ty == 'std_msgs/msg/String':
            w.write(conn, T0, bytes(s.serialize_cdr(s.types[ty](data='x'), ty)))
    w.close()


def test_a_bag_with_the_wrong_topics(tmp_path, capsys):
    _string_bag(tmp_path / 'b', {'/chatter': 'std_msgs/msg/String'})
    code, _out, err = run(['analyze', str(tmp_path / 'b'), '--out', str(tmp_path / 'o')],
                          capsys)
    assert_one_line_error(code, err, 'not a ccrl_ros run', 'missing topic(s)', 'action',
                          '/chatter')


def test_a_bag_with_a_topic_of_the_wrong_type(good_bag, tmp_path, capsys):
    from test_analysis_bags import TOPICS
    topics = {f'/ccrl/{t}': ty for t, ty in TOPICS.items()}
    topics['/ccrl/action'] = 'std_msgs/msg/String'
    _string_bag(tmp_path / 'b', topics)
    code, _out, err = run(['audit', str(tmp_path / 'b')], capsys)
    assert_one_line_error(code, err, '/ccrl/action', 'std_msgs/msg/String',
                          'expected std_msgs/msg/Int32MultiArray')


def test_a_bag_from_a_newer_rosbag2(good_bag, tmp_path, capsys):
    bag = tmp_path / 'newer'
    shutil.copytree(good_bag, bag)
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('version: 9', 'version: 42', 1))
    code, _out, err = run(['analyze', str(bag), '--out', str(tmp_path / 'o')], capsys)
    assert_one_line_error(code, err, 'newer rosbag2', 'version 42')


def test_a_bag_without_a_complete_episode(good_bag, tmp_path, capsys):
    bag = tmp_path / 'cut'
    bag.mkdir()
    mcap = next(good_bag.glob('*.mcap'))
    (bag / mcap.name).write_bytes(mcap.read_bytes()[:300])      # the header and little else
    code, _out, err = run(['analyze', str(bag), '--out', str(tmp_path / 'o')], capsys)
    assert_one_line_error(code, err, str(bag))


def test_a_truncated_bag_is_analysed_up_to_its_last_complete_episode(
        good_bag, tmp_path, capsys):
    cfg = CASES['ccrl_limited']
    bag = tmp_path / 'killed'
    bag.mkdir()
    mcap = next(good_bag.glob('*.mcap'))
    data = mcap.read_bytes()
    (bag / mcap.name).write_bytes(data[:int(len(data) * 0.6)])   # no footer, no metadata
    code, out, err = run(['analyze', str(bag), '--out', str(tmp_path / 'o'),
                          '--match-sessions', '0'], capsys)   # not about the advisor match
    assert code == 0, err
    warnings = [ln for ln in err.splitlines() if 'warning' in ln]
    assert any('salvaged' in w or 'damaged' in w or 'not closed' in w for w in warnings), err
    missing = [w for w in warnings if 'analysed episodes 1-' in w]
    assert len(missing) == 1, err
    df = read_episodes_csv(tmp_path / 'o' / 'episodes.csv')
    k = len(df)
    assert 0 < k < cfg.episodes
    assert f'analysed episodes 1-{k} of {cfg.episodes}' in missing[0]
    # Either the bag ends inside episode k+1 or exactly after episode k.
    assert (f'episode {k + 1} is incomplete' in missing[0]
            and f'; {cfg.episodes - k - 1} more episodes not in the bag' in missing[0]) or \
        missing[0].endswith(f'; {cfg.episodes - k} more episodes not in the bag')
    measures = json.loads((tmp_path / 'o' / 'measures.json').read_text())['measures']
    assert measures['episodes'] == k and not measures['complete']
    assert_equals_engine(tmp_path / 'o' / 'episodes.csv', measures, cfg, upto=k)
    assert (tmp_path / 'o' / 'report.html').read_text().count('Warning:') >= 2
    # The audit checks the complete episodes and says the rest is missing: exit status 3,
    # "conforms where checkable".
    code, out, err = run(['audit', str(bag)], capsys)
    assert code == 3, out + err
    assert f'{bag}: conforms on episodes 1-{k}; episode' in out.splitlines()[0], out
    assert f'analysed episodes 1-{k} of {cfg.episodes}' in err


def test_audit_exit_status_and_output(good_bag, capsys):
    code, out, _err = run(['audit', str(good_bag)], capsys)
    assert code == 0
    assert out.splitlines()[0].endswith('conforms to the algorithm (25 episodes checked)')
    assert 'supervisor decisions' in out and 'simulator transitions' in out


def test_analyze_and_audit_never_import_rclpy(good_bag, tmp_path):
    code = (
        'import sys\n'
        'sys.modules["rclpy"] = None   # any "import rclpy" now raises ImportError\n'
        'from ccrl_ros import cli\n'
        # the advisor match runs too, at its smallest: it is part of what analyze imports
        f'a = cli.main(["analyze", {str(good_bag)!r}, "--out", {str(tmp_path / "o")!r}, '
        '"--match-sessions", "1", "--match-confirm", "1", "--match-finalists", "1"])\n'
        f'b = cli.main(["audit", {str(good_bag)!r}])\n'
        'assert sys.modules["rclpy"] is None\n'
        'bad = sorted(m for m in sys.modules if m.startswith(("rclpy.", "rosidl", "rcl_")))\n'
        'assert not bad, bad\n'
        'sys.exit(10 * a + b)\n')
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND='Agg')
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (tmp_path / 'o' / 'episodes.csv').is_file()
    assert (tmp_path / 'o' / 'report.html').is_file()
    assert 'conforms' in proc.stdout


def test_several_bags_get_a_comparison_with_the_score(good_bag, tmp_path, capsys):
    other = tmp_path / 'ia'
    write_session_bag(CASES['ia_expert'], other)
    code, out, err = run(['analyze', str(good_bag), str(other), '--out', str(tmp_path / 'o'),
                          '--match-sessions', '0'], capsys)   # not about the advisor match
    assert code == 0, err
    import pandas as pd
    comp = pd.read_csv(tmp_path / 'o' / 'comparison.csv')
    assert sorted(comp['method']) == ['ccrl', 'ia']
    assert comp['score'].between(0, 1).all() and np.isclose(comp['score'].max(), 1.0) or \
        comp['score'].nunique() == 1
    runs = pd.read_csv(tmp_path / 'o' / 'runs.csv')
    assert list(runs['label']) == ['run', 'ia']
    for label in ('run', 'ia'):
        assert (tmp_path / 'o' / label / 'episodes.csv').is_file()
        assert (tmp_path / 'o' / label / 'learning_curve.png').is_file()
    assert 'Score' in out and 'comparison' in (tmp_path / 'o' / 'report.html').read_text()


def test_comparison_score_groups():
    import pandas as pd

    from ccrl_ros.analysis.runs.bag_report import comparison_table
    nan = float('nan')
    base = {'world': 'I', 'view': 'full', 'omega': 1.0, 'psi': nan, 'beta': 1.3,
            'method': 'ccrl', 'lam': 0.05}
    runs = pd.DataFrame([
        dict(base, label='a', tau=0.01, sp=True, hs=100, ar=5),
        dict(base, label='b', tau=0.01, sp=False, hs=300, ar=9),     # same combo as a
        dict(base, label='c', tau=0.01, lam=0.3, sp=True, hs=50, ar=3),
        dict(base, label='d', tau=1.0, sp=False, hs=400, ar=12),
        dict(base, label='e', tau=nan, view='', method='autonomous', lam=nan, omega=nan,
             sp=True, hs=0, ar=0),
    ])
    every = comparison_table(runs, 0.5, 'all').set_index('runs')
    assert every.loc['a, b', 'sp'] == 50.0 and every.loc['a, b', 'hs'] == 200.0
    assert every.loc['a, b', 'sessions'] == 2
    # Over all collaborative combos: SP in [0, 100], HS in [50, 400].
    assert np.isclose(every.loc['c', 'score'], 1.0)
    assert np.isclose(every.loc['d', 'score'], 0.0)
    assert np.isclose(every.loc['a, b', 'score'], 0.5 * 0.5 + 0.5 * (400 - 200) / 350)
    assert np.isnan(every.loc['e', 'score'])
    paper = comparison_table(runs, 0.5, 'paper').set_index('runs')
    assert np.isclose(paper.loc['d', 'score'], 1.0)      # alone at tau 1
    assert np.isclose(paper.loc['c', 'score'], 1.0)
    assert np.isclose(paper.loc['a, b', 'score'], 0.0)


@pytest.mark.parametrize('value', ['0', '-3', 'many'])
def test_audit_max_is_checked_on_the_command_line(value, good_bag):
    # argparse exits 2 with its usage and the one error line naming the option and its range.
    proc = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'audit', '--all', '--max',
                           value, str(good_bag)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f"argument --max: got '{value}', allowed an integer >= 1" in proc.stderr
    assert 'Traceback' not in proc.stderr
