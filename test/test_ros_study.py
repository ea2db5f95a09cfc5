"""``ccrl study`` over the real node system: four simulated participants of known skill are
ordered by it with intervals that hold the truth; ``kill -9`` of the study in the middle of a
session and ``--resume`` give the very study.json of an uninterrupted run; a person (the
scripted person of test_ros_scripted_person.py at the teleop advisor) after a pause ended
by the experimenter's ``go`` file. Every bag carries its place in the study."""
from __future__ import annotations

import glob
import json
import os
import signal
import subprocess

import pytest
import yaml

pytest.importorskip('rclpy')

from conftest import PYTHON, REPO, Output, start, wait_for_exit, wait_until

pytestmark = pytest.mark.ros  # every test here starts ROS processes

RHOS = (0.95, 0.8, 0.6, 0.4)
CONDITIONS = [
    {'method': 'ccrl', 'lam': 1.0, 'omega': float('inf'), 'k': 2, 'warmup': 'guided',
     'convergence': 'off'},
    {'method': 'ia', 'psi': 2.0},
    {'method': 'combined', 'lam': 1.0, 'omega': float('inf'), 'k': 2, 'psi': 2.0,
     'warmup': 'guided', 'convergence': 'off'},
]
"""Every step advised (guided from the start, never refused; IA unsure everywhere at the
start): a few hundred answers per short session."""
SIMULATED = {
    'study': {'name': 'known-skill', 'seed': 7},
    'session': {'world': 'I', 'episodes': 8, 'env': {'max_steps': 60}},
    'conditions': CONDITIONS, 'order': 'latin',
    'participants': [{'id': f'sim-{int(r * 100)}', 'simulated': {'model': 'reliable', 'rho': r}}
                     for r in RHOS],
}


def run_study(env: dict[str, str], *args: str, deaf: bool = False) -> Output:
    """``ccrl study`` with ``args``; ``deaf``: exec'd from a parent that ignores and blocks
    SIGINT (test_node_signals.DEAF), as a script's background job starts it."""
    from test_node_signals import DEAF
    wrapper = ['-c', DEAF] if deaf else []
    return Output(subprocess.Popen([PYTHON, *wrapper, '-m', 'ccrl_ros.cli', 'study', *args,
                                    '--domain-id', env['ROS_DOMAIN_ID']], env=env, cwd=REPO,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True))


def analyse(env: dict[str, str], folder) -> dict:
    done = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'analyze', str(folder), '--no-audit'],
                          env=env, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads((folder / 'analysis' / 'study.json').read_text())


def state(folder) -> dict:
    return json.loads((folder / 'study_state.json').read_text())


@pytest.fixture(scope='module')
def reference(tmp_path_factory, module_ros_env):
    """The simulated study run once without interruption, and its analysis."""
    tmp = tmp_path_factory.mktemp('study')
    path = tmp / 'protocol.yaml'
    path.write_text(yaml.safe_dump(SIMULATED))
    folder = tmp / 'uninterrupted'
    out = run_study(module_ros_env, str(path), '--out', str(folder))
    text = out.finish(timeout=900)
    assert out.proc.returncode == 0, text
    assert 'pause' not in text           # simulated participants run without pauses
    return path, folder, analyse(module_ros_env, folder)


def test_simulated_participants_are_ordered_by_skill_with_intervals_that_hold_it(reference):
    _path, folder, doc = reference
    people = doc['participants']
    assert [p['id'] for p in people] == [f'sim-{int(r * 100)}' for r in RHOS]
    taus = [p['tau']['value'] for p in people]
    assert taus == sorted(taus), taus                  # more reliable, lower tau^
    for p, rho in zip(people, RHOS):
        assert p['tau']['low'] <= p['tau']['value'] <= p['tau']['high']
        est = p['models']['reliable']['params']['rho']
        assert est['low'] <= rho <= est['high'], (p['id'], est)
        assert p['best_model'] == 'reliable', (p['id'], p['best_model'])
        assert len(p['sessions']) == 3
        assert sorted(s['condition'] for s in p['sessions']) == [1, 2, 3]
    # The intervals of neighbours in skill do not overlap: the order is the data's.
    for a, b in zip(people, people[1:]):
        assert a['tau']['high'] < b['tau']['low'], (a['tau'], b['tau'])
    assert [c['method'] for c in doc['conditions']] == ['ccrl', 'ia', 'combined']
    for c in doc['conditions']:
        assert {'method', 'params', 'sp', 'hs', 'ar', 'score'} <= set(c)
        assert len(c['cells']) == 4
    kinds = {(t['test'], t['measure']) for t in doc['tests']}
    assert {('friedman', 'hs'), ('mixed_model', 'hs')} <= kinds
    html = (folder / 'analysis' / 'report.html').read_text()
    assert 'study_tau.png' in html and 'study_learning.png' in html
    assert (folder / 'analysis' / 'study_tau.png').stat().st_size > 1000


def test_every_bag_carries_its_place_in_the_study(reference):
    from ccrl_ros import protocol
    from ccrl_ros.bag.reader import iter_messages
    _path, folder, _doc = reference
    for entry in state(folder)['sessions']:
        (bag,) = glob.glob(str(folder / entry['dir'] / '*' / 'bag'))
        (text,) = [m.data for _t, _s, m in iter_messages(bag, ['/ccrl/session_config'])]
        assert protocol.session_config_study(text) == {
            'name': 'known-skill', 'participant': entry['participant'],
            'condition': entry['condition'], 'method': entry['method'],
            'position': entry['position'], 'of': 3}
        assert protocol.decode_session_config(text).seed == entry['seed']


def test_kill_9_in_a_session_then_resume_gives_the_uninterrupted_study_json(
        reference, module_ros_env, tmp_path):
    path, _ref_folder, ref_doc = reference
    folder = tmp_path / 'killed'
    out = run_study(module_ros_env, str(path), '--out', str(folder))
    # In the middle of the fifth session: four done, the fifth recording.

    def fifth_recording() -> tuple[str, int] | None:
        if not (folder / 'study_state.json').exists():
            return None
        st = state(folder)
        running = [e for e in st['sessions'] if e['status'] == 'running']
        done = sum(e['status'] == 'done' for e in st['sessions'])
        if done >= 4 and running and glob.glob(str(folder / running[0]['dir'] / '*' /
                                                   'checkpoint.bin')):
            return running[0]['dir'], st['sessions'].index(running[0])
        return None

    victim, index = wait_until(fifth_recording, 600, 'the fifth session recording',
                               seen=lambda: out.text, give_up=lambda: out.proc.poll() is not None)
    os.kill(out.proc.pid, signal.SIGKILL)
    out.proc.wait(timeout=10)
    # The launch of the killed study stops its nodes by itself (PR_SET_PDEATHSIG).
    assert wait_for_exit(module_ros_env['CCRL_TEST_TOKEN'], timeout=60) == []
    assert state(folder)['sessions'][index]['status'] == 'running'

    resumed = run_study(module_ros_env, '--resume', str(folder))
    text = resumed.finish(timeout=900)
    assert resumed.proc.returncode == 0, text
    assert f'{victim} was cut short' in text and f'continuing with {victim}' in text
    entries = state(folder)['sessions']
    assert all(e['status'] == 'done' for e in entries)
    assert entries[index]['cut'] == [f'{victim}.cut-1']
    assert (folder / f'{victim}.cut-1').is_dir()                 # kept
    # Never repeated: the four sessions done before the kill kept their folders.
    assert [len(glob.glob(str(folder / e['dir'] / '*' / 'results.json'))) for e in entries
            ] == [1] * 12
    assert analyse(module_ros_env, folder) == ref_doc
    extra = json.loads((folder / 'analysis' / 'study_extra.json').read_text())
    assert extra['cut_sessions'] == [f'{victim}.cut-1']


def test_a_person_at_the_teleop_advisor_after_the_experimenters_pause(tmp_path, ros_env):
    from ccrl_ros import protocol
    from ccrl_ros.bag.reader import iter_messages
    p = 0.8
    script = os.path.join(REPO, 'test', 'test_ros_scripted_person.py')
    person = start([PYTHON, script, '--p', str(p), '--delay', '0.02', '0.06', '--seed', '5',
                    '--log', str(tmp_path / 'person.jsonl'), '--ros-args', '-r',
                    '__ns:=/ccrl'], ros_env, str(tmp_path / 'person.out'))
    proto = {'study': {'name': 'person', 'seed': 3, 'person': 'teleop'},
             'session': {'world': 'I', 'episodes': 5, 'env': {'max_steps': 60}},
             'system': {'nodes': {'teleop_advisor': {'timeout': 5.0}}},
             'conditions': [CONDITIONS[0]], 'participants': ['p01']}
    path = tmp_path / 'protocol.yaml'
    path.write_text(yaml.safe_dump(proto))
    folder = tmp_path / 'study'
    out = run_study(ros_env, str(path), '--out', str(folder))
    out.wait_for('pause: next p01, session 1 of 1', timeout=120)
    status = json.loads((folder / 'status.json').read_text())
    assert status['state'] == 'paused' and status['session']['participant'] == 'p01'
    assert status['go'] == str(folder / 'go')
    assert not glob.glob(str(folder / 'sessions' / 'p01' / '*' / '*'))   # nothing started
    (folder / 'go').write_text('')                       # the experimenter's page
    text = out.finish(timeout=400)
    person.send_signal(signal.SIGINT)
    person.wait(timeout=10)
    assert out.proc.returncode == 0, text + (tmp_path / 'person.out').read_text()
    (bag,) = glob.glob(str(folder / 'sessions' / 'p01' / '1-ccrl' / '*' / 'bag'))
    (config,) = [m.data for _t, _s, m in iter_messages(bag, ['/ccrl/session_config'])]
    assert protocol.session_config_study(config)['participant'] == 'p01'
    doc = analyse(ros_env, folder)
    (who,) = doc['participants']
    assert who['kind'] == 'person' and who['answers'] > 50
    rho = who['models']['reliable']['params']['rho']
    assert rho['low'] <= p <= rho['high'], rho
    extra = json.loads((folder / 'analysis' / 'study_extra.json').read_text())
    assert extra['participants'][0]['response']['response_s']['median'] < 0.6


def test_ctrl_c_cuts_the_session_short_keeps_it_and_resume_runs_it_again(tmp_path, ros_env):
    proto = {'study': {'name': 'ctrl-c', 'seed': 1},
             # Long enough that the Ctrl-C after episode 1 always lands in the session (40
             # episodes ended first once, at 328 steps/s).
             'session': {'world': 'I', 'episodes': 200, 'env': {'max_steps': 60}},
             'conditions': [CONDITIONS[1]],
             'participants': [{'id': 'sim', 'simulated': {'model': 'reliable', 'rho': 0.9}}]}
    path = tmp_path / 'protocol.yaml'
    path.write_text(yaml.safe_dump(proto))
    folder = tmp_path / 'study'
    # Started deaf to SIGINT (ignored and blocked, as a script's `ccrl study &`): the study
    # takes Ctrl-C all the same.
    out = run_study(ros_env, str(path), '--out', str(folder), deaf=True)
    wait_until(lambda: glob.glob(str(folder / 'sessions' / 'sim' / '1-ia' / '*' /
                                     'checkpoint.bin')), 120, "the session's first checkpoint",
               seen=lambda: out.text, give_up=lambda: out.proc.poll() is not None)
    out.proc.send_signal(signal.SIGINT)
    text = out.finish(timeout=60)
    assert out.proc.returncode == 130, text
    assert 'sessions/sim/1-ia was cut short (interrupted): kept as sessions/sim/1-ia.cut-1' \
        in text
    (entry,) = state(folder)['sessions']
    assert entry['status'] == 'pending' and entry['cut'] == ['sessions/sim/1-ia.cut-1']
    assert glob.glob(str(folder / 'sessions' / 'sim' / '1-ia.cut-1' / '*' / 'bag'))
    assert json.loads((folder / 'status.json').read_text())['state'] == 'stopped'
    resumed = run_study(ros_env, '--resume', str(folder))
    text = resumed.finish(timeout=300)
    assert resumed.proc.returncode == 0, text
    (entry,) = state(folder)['sessions']
    assert entry['status'] == 'done' and entry['cut'] == ['sessions/sim/1-ia.cut-1']


def test_the_learner_refuses_a_malformed_study_in_one_line(ros_env):
    bad = '{name: a, participant: ../x, condition: 1, method: ccrl, position: 1, of: 1}'
    done = subprocess.run([PYTHON, '-m', 'ccrl_ros.nodes.learner', '--ros-args', '-p',
                           f'study:="{bad}"'], env=ros_env, cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith('learner: error: study.participant: got') and 'safe file' in line
