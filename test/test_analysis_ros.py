"""ccrl analyze and ccrl audit on bags of the real node system (ccrl launch, separate
processes, the recorder writing MCAP).

One module-scoped fixture runs two short sessions at once, each its own launcher on a ROS
domain of its own (loopback only): CCRL with a random advisor (advice refused mid-session)
and the combined method in the limited view (advice unavailable outside the field of view).
The analysis must give the live run's numbers (the learner's results.json) and, for the same
seed, the numba engine's; the audit must find both runs conforming, and name the place of a
change made to a copy.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import time
import uuid
import warnings
from pathlib import Path

import pytest
import yaml

from conftest import PYTHON, REPO, _claim_domain, kill_token

pytest.importorskip('rclpy')

from ccrl_ros.analysis.runs.audit import audit
from ccrl_ros.analysis.runs.bag_report import analyze, read_episodes_csv
from ccrl_ros.config import SessionConfig
from ccrl_ros.core.selftests import MODE_GUIDED
from ccrl_ros.core.session import run_session
from test_analysis_bags import _set, _values, assert_equals_engine, copy_bag

pytestmark = pytest.mark.ros  # every test here starts ROS processes

SESSIONS = {
    'ccrl_rejects': ({'world': 'I', 'episodes': 30, 'advisor': {'tau': 1.0, 'view': 'full'},
                      'method': {'method': 'ccrl', 'k': 3}},
                     lambda r: 5 <= r.rejected_at <= 27),
    'combined_limited': ({'world': 'I', 'episodes': 20,
                          'advisor': {'tau': 0.01, 'view': 'limited'},
                          'method': {'method': 'combined', 'k': 3}},
                         lambda r: r.hs > 0 and sum(e.unavailable for e in r.episodes) > 0),
}


def pick_seed(session: dict, wanted) -> dict:
    for seed in range(200):
        cfg = SessionConfig.from_mapping(dict(session, seed=seed, learner={'beta': 1.3}))
        if wanted(run_session(cfg)):
            return dict(session, seed=seed, learner={'beta': 1.3})
    raise AssertionError(f'no seed below 200 exercises {session}')


@pytest.fixture(scope='module')
def ros_runs(tmp_path_factory) -> dict[str, Path]:
    """{name: session folder (bag/, results.json)} of the two sessions, run in parallel."""
    root = tmp_path_factory.mktemp('ros_runs')
    token = uuid.uuid4().hex
    claims, procs = [], {}
    try:
        for name, (session, wanted) in SESSIONS.items():
            domain, fd = _claim_domain()
            claims.append(fd)
            system = {'session': pick_seed(session, wanted), 'out_dir': str(root / name),
                      'record': True, 'ready_timeout': 60.0}
            (root / f'{name}.yaml').write_text(yaml.safe_dump(system))
            env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                       ROS_DOMAIN_ID=str(domain), CCRL_TEST_TOKEN=token,
                       PYTHONUNBUFFERED='1',
                       PYTHONPATH=os.pathsep.join([REPO] + [p for p in os.environ.get(
                           'PYTHONPATH', '').split(os.pathsep) if p]))
            procs[name] = subprocess.Popen(
                [PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(root / f'{name}.yaml'),
                 '--domain-id', str(domain), '--quiet'], env=env, cwd=REPO,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 150
        out = {}
        for name, proc in procs.items():
            text, _ = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
            assert proc.returncode == 0, f'{name}: {text}'
            folders = sorted((root / name).glob('*'))
            assert len(folders) == 1, folders
            out[name] = folders[0]
        return out
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
        kill_token(token)
        for fd in claims:
            os.close(fd)


@pytest.fixture(scope='module')
def analysed(ros_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp('analysis')
    bags = [str(ros_runs[name] / 'bag') for name in SESSIONS]
    analyses, comparison = analyze(bags, str(out))
    return out, dict(zip(SESSIONS, analyses)), comparison


@pytest.mark.parametrize('name', sorted(SESSIONS))
def test_analysis_equals_the_live_run_and_the_engine(name, ros_runs, analysed):
    out, analyses, _ = analysed
    a = analyses[name]
    live = json.loads((ros_runs[name] / 'results.json').read_text())
    cfg = SessionConfig.from_mapping(live['config'])
    assert a.run.config == cfg
    k = len(a.rows)
    if not a.run.complete:
        # The analysis stops at the last complete episode and says so; a bag that misses
        # messages is the recorder's fault (test_ros_system checks completeness).
        assert len(a.run.warnings) == 1 and f'analysed episodes 1-{k} of' in a.run.warnings[0]
        warnings.warn(f'the recorder lost messages: {a.run.warnings[0]}')
    else:
        assert a.run.warnings == []
    csv = out / a.run.label / 'episodes.csv'
    df = read_episodes_csv(csv)
    rows = live['episodes'][:k]
    assert df['steps'].tolist() == live['steps'][:k]
    assert df['mode'].tolist() == live['modes'][:k]
    assert df['helped'].tolist() == live['helped'][:k]
    assert df['requests'].tolist() == [r['requests'] for r in rows]
    assert df['advice_unavailable'].tolist() == [r['unavailable'] for r in rows]
    assert df['reached'].tolist() == [r['reached'] for r in rows]
    assert df['ml'].tolist() == [r['ml_before'] for r in rows]
    for got, want in zip(df['ir'].tolist(), [float(r['ir']) for r in rows]):
        assert got == want or (math.isnan(got) and math.isnan(want))
    if a.run.complete:
        assert a.measures['rejected_at'] == live['rejected_at']
    # Every advice reply recorded was executed (no timeouts in a simulated run).
    assert df['advice_answered'].tolist() == live['helped'][:k]
    assert_equals_engine(csv, a.measures, cfg,      # incl. the replayed greedy path length
                         upto=None if a.run.complete else k)


@pytest.mark.parametrize('name', sorted(SESSIONS))
def test_recorded_runs_conform(name, ros_runs, analysed):
    result = analysed[1][name].audit
    assert result is not None and result.conforms, result.report()
    assert result.counts['transitions'] == analysed[1][name].measures['total_steps']
    assert any('those of the simulated advisor' in n for n in result.notes), result.notes
    proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'audit', '--quiet',
                           str(ros_runs[name] / 'bag')], cwd=REPO, capture_output=True,
                          text=True, timeout=120, env=dict(os.environ, PYTHONPATH=REPO))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'conforms to the algorithm' in proc.stdout


def test_the_comparison_scores_both_runs(analysed):
    out, analyses, comparison = analysed
    assert comparison is not None and len(comparison) == 2
    assert comparison['score'].notna().all()
    assert (out / 'comparison.csv').is_file() and (out / 'report.html').is_file()


def test_audit_names_the_changed_place_of_a_real_bag(ros_runs, analysed, tmp_path):
    bag = ros_runs['ccrl_rejects'] / 'bag'
    a = analysed[1]['ccrl_rejects']
    guided = next(r.episode for r in a.rows if r.mode == MODE_GUIDED)

    def change_mode(topic, _i, msg):
        if topic == '/ccrl/mode' and _values(msg).get('episode') == str(guided):
            return _set(msg, 'mode', '0')
        return None

    copy_bag(bag, tmp_path / 'mode', change_mode)
    first = audit(tmp_path / 'mode').departures[0]
    assert (first.check, first.episode) == ('supervisor decision', guided)

    n = next(r.episode for r in a.rows if r.steps > 10)

    def change_cell(topic, _i, msg):
        if topic != '/ccrl/observation':
            return None
        d = msg.data.copy()
        if int(d[0]) == n and int(d[1]) == 7:
            d[4] = 9.0 - d[4]
            msg.data = d
            return msg
        return None

    copy_bag(bag, tmp_path / 'cell', change_cell)
    proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'audit', str(tmp_path / 'cell')],
                          cwd=REPO, capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=REPO))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f'departs from the algorithm at episode {n}, step 6 (simulator transition)' \
        in proc.stdout.splitlines()[0]


def test_foxglove_doc_matches_the_bag(ros_runs):
    from ccrl_ros.bag.reader import open_bag
    doc = (Path(REPO) / 'docs' / 'foxglove.md').read_text()
    with open_bag(ros_runs['ccrl_rejects'] / 'bag') as bag:
        topics = bag.topics
        named = set(re.findall(r'`(/ccrl/[a-z_/]+|/diagnostics)', doc))
        assert {'/ccrl/world_markers', '/ccrl/robot_marker'} <= named
        for topic in named:
            assert topic in topics, topic
        assert topics['/ccrl/world_markers'] == 'visualization_msgs/msg/MarkerArray'
        frames = set()
        namespaces = set()
        for _t, _s, msg in bag.messages(['/ccrl/world_markers', '/ccrl/robot_marker']):
            markers = msg.markers if hasattr(msg, 'markers') else [msg]
            frames |= {m.header.frame_id for m in markers}
            namespaces |= {m.ns for m in markers}
        assert bag.counts['/ccrl/robot_marker'] > 0
    assert frames == {'grid'} and '**Display frame**' in doc and '**`grid`**' in doc
    for ns in namespaces:
        assert f'`{ns}`' in doc, ns
