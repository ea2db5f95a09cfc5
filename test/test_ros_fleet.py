"""A fleet: N = 3 robots (/robot_1 .. /robot_3, each its simulator, learner and supervisor)
sharing one advisor through a remapped ``request_advice``, a recorder each and one for the
shared topics. Every request is answered, every robot's session is its own reference session
(seed + i - 1), and the bags hold every message of every robot. benchmarks/fleet.py measures N = 8.
"""
from __future__ import annotations

import json

import pytest

pytest.importorskip('rclpy')

from conftest import processes_with_token, session_dir, start_launch, wait_for_episodes

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.session import run_session

pytestmark = pytest.mark.ros  # every test here starts ROS processes

N = 3


def test_fleet_shares_one_advisor_and_loses_nothing(tmp_path, ros_env):
    from ccrl_ros.bag.reader import open_bag
    system = {'session': {'world': 'I', 'episodes': 10, 'seed': 7, 'advisor': {'tau': 0.3},
                          'method': {'method': 'ccrl', 'k': 2}},
              'robots': N, 'ready_timeout': 120.0}
    out = start_launch(tmp_path, ros_env, system)
    text = out.finish(timeout=180)
    assert out.proc.returncode == 0, text
    assert processes_with_token(ros_env['CCRL_TEST_TOKEN']) == []
    run = session_dir(tmp_path)
    assert run.name.startswith(f'fleet{N}_I_ccrl_seed7_')
    requests = 0
    counts: dict[str, int] = {}
    for i in range(1, N + 1):  # a bag per robot, with its namespace's topics only
        with open_bag(run / f'robot_{i}' / 'bag') as bag:
            assert not bag.warnings
            assert all(t.startswith(f'/robot_{i}/') for t in bag.counts), bag.counts
            counts.update(bag.counts)
    with open_bag(run / 'bag') as bag:  # and the shared topics
        assert not bag.warnings
        assert '/diagnostics' in bag.counts
        requesters = set()
        events: dict[int, int] = {}
        for _t, _s, msg in bag.messages(['/fleet/request_advice/_service_event']):
            events[int(msg.info.event_type)] = events.get(int(msg.info.event_type), 0) + 1
            for req in msg.request:
                requesters |= {p.value.string_value for p in req.parameters
                               if p.name == 'requester'}
    for i in range(1, N + 1):
        res = json.loads((run / f'robot_{i}' / 'results.json').read_text())
        cfg = SessionConfig.from_mapping(res['config'])
        assert cfg.seed == 7 + i - 1
        ref = run_session(cfg)
        assert res['steps'] == ref.steps, i
        assert res['modes'] == [e.mode for e in ref.episodes], i
        assert res['helped'] == [e.helped for e in ref.episodes], i
        rows = res['episodes']
        # Every request answered or reported unavailable; here (full view) all answered.
        assert all(r['requests'] == r['helped'] + r['unavailable'] for r in rows)
        assert sum(r['unavailable'] for r in rows) == 0 and res['advice_faults'] == {
            'advice_timeouts': 0, 'advice_bad_replies': 0, 'advice_no_service': 0}
        requests += sum(r['requests'] for r in rows)
        ns = f'/robot_{i}'
        assert counts[f'{ns}/action'] == cfg.episodes + sum(ref.steps), i
        assert counts[f'{ns}/observation'] == counts[f'{ns}/action'], i
        assert counts[f'{ns}/episode_summary'] == cfg.episodes
        assert counts[f'{ns}/mode'] == cfg.episodes
        for latched in ('session_config', 'world', 'world_markers'):
            assert counts[f'{ns}/{latched}'] == 1
    assert requests > 0
    assert requesters == {f'/robot_{i}/learner' for i in range(1, N + 1)}
    # One advisor for all: every call seen four times (client sent/received, server both).
    assert events == {0: requests, 1: requests, 2: requests, 3: requests}


def test_ctrl_c_stops_a_fleet_in_order_within_seconds(tmp_path, ros_env):
    import signal
    import time

    from test_ros_system import stop_times
    system = {'session': {'world': 'I', 'episodes': 100000, 'seed': 1,
                          'method': {'method': 'autonomous'}},
              'robots': 2, 'ready_timeout': 120.0}
    out = start_launch(tmp_path, ros_env, system)
    out.wait_for('session running', timeout=120)
    for robot in (1, 2):  # both robots are stepping
        wait_for_episodes(session_dir(tmp_path) / f'robot_{robot}' / 'checkpoint.bin', 1)
    t0 = time.monotonic()
    out.proc.send_signal(signal.SIGINT)
    text = out.finish(timeout=60)
    assert out.proc.returncode == 130, text
    assert time.monotonic() - t0 < 15
    assert processes_with_token(ros_env['CCRL_TEST_TOKEN']) == []
    run = session_dir(tmp_path)
    times = stop_times(run)
    learners = [t for name, t in times.items() if name.endswith('learner')]
    others = [t for name, t in times.items() if not name.endswith('learner')]
    assert len(learners) == 2 and max(learners) <= min(others), times
    for bag in (run / 'bag', run / 'robot_1' / 'bag', run / 'robot_2' / 'bag'):
        assert (bag / 'metadata.yaml').exists(), bag
    for log in (run / 'logs').glob('*.log'):
        assert 'Traceback' not in log.read_text(), log
