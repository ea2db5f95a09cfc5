"""The node system, as real processes started by ``ccrl launch``, is a faithful execution of
the algorithm: for the same world, method, parameters and seed it gives exactly the reference
session's (and the numba engine's) per-episode steps, modes, helped steps and rejection point.
With the recorder present, the bag holds one reset and one move per step of every episode, an
observation for each, and every advice request and reply.
"""
from __future__ import annotations

import importlib.util
import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
from typing import Any
import yaml

from conftest import PYTHON, REPO, processes_with_token, session_dir, wait_for_episodes

pytest.importorskip('rclpy')

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.selftests import MODE_REJECTED
from ccrl_ros.core.session import run_session

pytestmark = pytest.mark.ros  # every test here starts ROS processes

HAVE_RECORDER = importlib.util.find_spec('ccrl_ros.nodes.recorder') is not None

# name -> (session without seed, what the session must exercise). The seed is the first one
# for which the reference session does exercise it, so the cases keep their point when a
# world file is recalibrated.
CASES = {
    # CCRL with a random advisor (tau 1): guided episodes mislead, advice refused mid-session.
    'ccrl_full_rejects': ({'world': 'I', 'episodes': 30,
                           'advisor': {'tau': 1.0, 'view': 'full'},
                           'method': {'method': 'ccrl', 'k': 3}},
                          lambda r: 5 <= r.rejected_at <= 27),
    # CCRL, limited view: requests outside the view go unanswered; advice refused.
    'ccrl_limited': ({'world': 'I', 'episodes': 30, 'advisor': {'tau': 0.3, 'view': 'limited'},
                      'method': {'method': 'ccrl', 'k': 3}},
                     lambda r: 0 < r.rejected_at <= 27
                     and sum(e.unavailable for e in r.episodes) > 0 and r.hs > 0),
    # IA with an expert: asks on every step where its Q row is still flat.
    'ia_full': ({'world': 'I', 'episodes': 20, 'advisor': {'tau': 0.01},
                 'method': {'method': 'ia'}}, lambda r: r.hs > 0),
}


def pick_seed(session: dict, wanted) -> dict:
    for seed in range(200):
        cfg = SessionConfig.from_mapping(dict(session, seed=seed, learner={'beta': 1.3}))
        if wanted(run_session(cfg)):
            return dict(session, seed=seed)
    raise AssertionError(f'no seed below 200 exercises {session}')


def launch(tmp: Path, env: dict[str, str], session: dict, record: bool, timeout: float = 120,
           extra: list[str] | None = None) -> tuple[subprocess.CompletedProcess, Path]:
    system = {'session': session, 'out_dir': str(tmp / 'runs'), 'record': record,
              'ready_timeout': 60.0}
    path = tmp / 'system.yaml'
    path.write_text(yaml.safe_dump(system))
    cmd = [PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(path),
           '--domain-id', env['ROS_DOMAIN_ID']] + (extra or [])
    proc = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)
    dirs = sorted((tmp / 'runs').glob('*')) if (tmp / 'runs').exists() else []
    return proc, (dirs[-1] if dirs else tmp / 'runs')


def bag_counts(bag: Path) -> dict:
    """Per topic the decoded messages we check, read with rosbags only (no rclpy needed)."""
    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            topic = conn.topic
            if topic in ('/ccrl/action', '/ccrl/observation'):
                array: Any = reader.deserialize(raw, conn.msgtype)
                out.setdefault(topic, []).append(list(array.data))
            elif topic == '/ccrl/request_advice/_service_event':
                msg: Any = reader.deserialize(raw, conn.msgtype)
                out.setdefault(topic, []).append(int(msg.info.event_type))
            else:
                out.setdefault(topic, []).append(None)
    return out


@pytest.mark.parametrize('case', sorted(CASES))
def test_system_reproduces_the_reference_session(case, tmp_path, ros_env):
    session = pick_seed(*CASES[case])
    proc, run_dir = launch(tmp_path, ros_env, session, record=HAVE_RECORDER)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    got = json.loads((run_dir / 'results.json').read_text())

    cfg = SessionConfig.from_mapping(got['config'])
    assert cfg == SessionConfig.from_mapping(dict(session, learner={'beta': 1.3}))
    ref = run_session(cfg)
    assert got['steps'] == ref.steps
    assert got['modes'] == [e.mode for e in ref.episodes]
    assert got['helped'] == [e.helped for e in ref.episodes]
    assert [r['requests'] for r in got['episodes']] == [e.requests for e in ref.episodes]
    assert [r['unavailable'] for r in got['episodes']] == [e.unavailable for e in ref.episodes]
    assert [r['reached'] for r in got['episodes']] == [e.reached for e in ref.episodes]
    assert got['rejected_at'] == ref.rejected_at
    # ML as the supervisor reported it before each episode = ML after the previous one.
    assert [r['ml_before'] for r in got['episodes'][1:]] == [e.ml for e in ref.episodes[:-1]]

    from ccrl_ros.engine.batch import run_batch
    batch = run_batch([cfg], engine='numba')
    assert got['steps'] == batch.steps[0].tolist()
    assert got['modes'] == batch.mode[0].tolist()
    assert got['helped'] == batch.helped[0].tolist()
    assert got['rejected_at'] == int(batch.rejected_at[0])

    assert CASES[case][1](ref)
    if ref.rejected_at:
        assert got['modes'][ref.rejected_at - 1] == MODE_REJECTED
    if not HAVE_RECORDER:
        return
    counts = bag_counts(run_dir / 'bag')
    actions = counts['/ccrl/action']
    observations = counts['/ccrl/observation']
    # One reset per episode plus one move per step, each answered by one observation.
    assert len(actions) == cfg.episodes + sum(ref.steps)
    assert len(observations) == len(actions)
    assert [a for a in actions if a[2] == -1] == [[n, 0, -1] for n in
                                                  range(1, cfg.episodes + 1)]
    assert sorted(o[0] for o in observations if o[8] == 1.0) == list(range(1, cfg.episodes
                                                                           + 1))
    events = counts.get('/ccrl/request_advice/_service_event', [])
    requests = sum(e.requests for e in ref.episodes)
    # Introspection on both sides: request sent, received, response sent, received.
    for kind in range(4):
        assert events.count(kind) == requests, (kind, events.count(kind), requests)
    assert len(counts['/ccrl/episode_summary']) == cfg.episodes
    assert len(counts['/ccrl/mode']) == cfg.episodes
    for latched in ('/ccrl/session_config', '/ccrl/world', '/ccrl/world_markers'):
        assert len(counts[latched]) == 1


def stop_times(run_dir: Path) -> dict[str, float]:
    """node -> the ROS log time of its 'stopping on signal' line."""
    out = {}
    for log in (run_dir / 'logs').glob('*.log'):
        for line in log.read_text().splitlines():
            if 'stopping on signal' in line:
                out[log.stem] = float(line.split('[')[2].split(']')[0])
    return out


def test_ctrl_c_stops_everything_and_leaves_the_bag(tmp_path, ros_env):
    session = {'world': 'I', 'episodes': 100000, 'seed': 1,
               'method': {'method': 'autonomous'}}
    system = {'session': session, 'out_dir': str(tmp_path / 'runs'), 'record': HAVE_RECORDER}
    path = tmp_path / 'system.yaml'
    path.write_text(yaml.safe_dump(system))
    proc = subprocess.Popen([PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(path), '--domain-id',
                             ros_env['ROS_DOMAIN_ID']], env=ros_env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        lines = []
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if 'session running' in line or not line:
                break
        assert 'session running' in lines[-1], ''.join(lines)
        wait_for_episodes(session_dir(tmp_path) / 'checkpoint.bin', 1)  # mid-session
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        stopped_in = time.monotonic() - t0
        assert proc.returncode == 130, out
        assert stopped_in < 15, stopped_in
        assert processes_with_token(ros_env['CCRL_TEST_TOKEN']) == []
        run_dir = sorted((tmp_path / 'runs').glob('*'))[-1]
        for log in (run_dir / 'logs').glob('*.log'):
            assert 'Traceback' not in log.read_text(), log
        # In order: the learner stops first (no new step), the recorder last (it drains).
        assert stop_times(run_dir)['learner'] <= min(
            t for name, t in stop_times(run_dir).items() if name != 'learner')
        assert 'recorder]: closed' in (run_dir / 'logs' / 'recorder.log').read_text()
        if HAVE_RECORDER:
            assert (run_dir / 'bag' / 'metadata.yaml').exists()
            counts = bag_counts(run_dir / 'bag')
            assert len(counts['/ccrl/action']) > 100
    finally:
        if proc.poll() is None:
            proc.kill()


def test_bad_system_file_is_refused_in_one_line(tmp_path, ros_env):
    path = tmp_path / 'system.yaml'
    path.write_text('session: {episodes: 0}\n')
    proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(path)], env=ros_env,
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0, proc.stderr
    assert 'session.episodes' in proc.stderr and 'Traceback' not in proc.stderr
    path.write_text('advisor: human\n')
    proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(path)], env=ros_env,
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'advisor' in proc.stderr, proc.stderr


def test_a_node_refusing_its_parameters_fails_the_launch(tmp_path, ros_env):
    proc, _ = launch(tmp_path, ros_env, {'episodes': 5}, record=False,
                     extra=['--world', 'no_such_world'])
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'no_such_world' in proc.stderr
    assert processes_with_token(ros_env['CCRL_TEST_TOKEN']) == []
