"""Advisor faults with real processes: the learner acts alone on every step whose advice is
unavailable, counts it, and goes on; a restarted advisor is used again; the bag shows it.

* hung (SIGSTOP) then killed (SIGKILL) then restarted by ``ccrl launch``;
* an advisor answering garbage or too slowly: this file is also that advisor, run as
  ``python test/test_faults_advisor.py SERVICE`` (``advisor: external``): by request id it
  answers well, with a move outside the six, a NaN, another request's id, no result, two
  results, or too late, so the learner's counts can be checked exactly.
"""
from __future__ import annotations

import json
import os
import signal
import sys
import time

import pytest

pytest.importorskip('rclpy')

from conftest import PYTHON, REPO, node_pids, session_dir, start, start_launch, \
    wait_for_episodes

pytestmark = pytest.mark.ros  # every test here starts ROS processes

# Every episode guided (warm-up guided, IR < Lambda always, advice never refused): the learner
# asks on every step, so the advisor is in use all the time.
ALWAYS_ASK = {'method': 'ccrl', 'k': 2, 'lam': 1.0, 'omega': float('inf'),
              'warmup': 'guided', 'convergence': 'off'}
SLOW_S = 0.6
ADVICE_TIMEOUT = 0.4


def garbage_kind(rid: int) -> str:
    """What the faulty advisor does with request ``rid`` (1, 2, ...)."""
    if rid % 40 == 20:
        return 'slow'
    return ('good', 'move7', 'nan', 'other_id', 'empty', 'two', 'good')[rid % 7]


def bag_statuses(bag, topic: str) -> list[dict]:
    """(name, message, level, values) of the DiagnosticStatus messages on ``topic``."""
    from ccrl_ros.bag.reader import open_bag
    out = []
    with open_bag(bag) as b:
        for _t, _s, msg in b.messages([topic]):
            statuses = msg.status if hasattr(msg, 'status') else [msg]
            for st in statuses:
                out.append({'name': st.name, 'message': st.message, 'level': int(st.level),
                            'values': {kv.key: kv.value for kv in st.values}})
    return out


def event_counts(bag, topic: str) -> dict[int, int]:
    from ccrl_ros.bag.reader import open_bag
    counts: dict[int, int] = {}
    with open_bag(bag) as b:
        for _t, _s, msg in b.messages([topic]):
            kind = int(msg.info.event_type)
            counts[kind] = counts.get(kind, 0) + 1
    return counts


def test_advisor_hung_then_killed_then_restarted(tmp_path, ros_env):
    system = {'session': {'world': 'I', 'episodes': 150, 'seed': 2, 'advisor': {'tau': 0.01},
                          'method': ALWAYS_ASK},
              'nodes': {'learner': {'advice_timeout': 0.25}}}
    out = start_launch(tmp_path, ros_env, system)
    out.wait_for('session running')
    token = ros_env['CCRL_TEST_TOKEN']
    wait_for_episodes(session_dir(tmp_path) / 'checkpoint.bin', 1)  # the advisor answers
    (advisor,) = node_pids(token, 'advisor')
    # The sleeps are the faults under test (how long the advisor is hung, then answering),
    # not waits: each is several times the 0.25 s advice timeout.
    os.kill(advisor, signal.SIGSTOP)          # hung: requests time out
    time.sleep(1.5)
    os.kill(advisor, signal.SIGCONT)          # answers again
    time.sleep(0.7)
    os.kill(advisor, signal.SIGKILL)          # dead: the launcher restarts it
    out.wait_for('advisor exited with code -9; restarting it', timeout=20)
    text = out.finish(timeout=120)
    assert out.proc.returncode == 0, text
    run = session_dir(tmp_path)
    res = json.loads((run / 'results.json').read_text())
    rows = res['episodes']
    timeouts = [r['advice_timeouts'] + r['advice_no_service'] for r in rows]
    assert sum(r['advice_timeouts'] for r in rows) >= 3, timeouts  # the hang and the kill
    assert all(r['unavailable'] == r['requests'] - r['helped'] for r in rows)
    assert all(r['requests'] == r['steps'] for r in rows)  # every step asked, none skipped
    last_fault = max(i for i, t in enumerate(timeouts) if t)
    after = rows[last_fault + 1:]
    assert after and all(r['helped'] == r['requests'] > 0 for r in after), (
        'the restarted advisor answers every request', after[:3])
    # The bag: the summaries carry the counts, /diagnostics the learner's warnings, and the
    # introspection events show requests that never got a reply.
    summaries = [s for s in bag_statuses(run / 'bag', '/ccrl/episode_summary')
                 if 'replay' not in s['values']]
    assert [int(s['values']['advice_timeouts']) + int(s['values']['advice_no_service'])
            for s in summaries] == timeouts
    warnings = [s for s in bag_statuses(run / 'bag', '/diagnostics')
                if s['name'] == 'ccrl learner: advice']
    assert warnings and all(s['level'] == 1 for s in warnings)
    events = event_counts(run / 'bag', '/ccrl/request_advice/_service_event')
    no_service = sum(r['advice_no_service'] for r in rows)
    assert events[0] == sum(r['requests'] for r in rows) - no_service  # requests sent
    assert sum(r['helped'] for r in rows) <= events[3] < events[0]     # some never answered


def test_advisor_answering_garbage_or_late(tmp_path, ros_env):
    service = '/fake/request_advice'
    fake = start([PYTHON, os.path.join(REPO, 'test', 'test_faults_advisor.py'), service], ros_env,
                 str(tmp_path / 'fake.log'))
    system = {'session': {'world': 'I', 'episodes': 5, 'seed': 4, 'env': {'max_steps': 60},
                          'method': ALWAYS_ASK},
              'advisor': 'external', 'advisor_service': service,
              'nodes': {'learner': {'advice_timeout': ADVICE_TIMEOUT}}}
    out = start_launch(tmp_path, ros_env, system)
    text = out.finish(timeout=120)
    fake.send_signal(signal.SIGINT)
    fake.wait(timeout=10)
    assert out.proc.returncode == 0, text + (tmp_path / 'fake.log').read_text()
    run = session_dir(tmp_path)
    res = json.loads((run / 'results.json').read_text())
    rows = res['episodes']
    asked = sum(r['requests'] for r in rows)
    kinds = [garbage_kind(rid) for rid in range(1, asked + 1)]
    assert 'slow' in kinds
    assert sum(r['helped'] for r in rows) == kinds.count('good')
    assert res['advice_faults'] == {
        'advice_timeouts': kinds.count('slow'),
        'advice_bad_replies': sum(kinds.count(k) for k in ('move7', 'nan', 'other_id',
                                                           'empty', 'two')),
        'advice_no_service': 0}
    log = (run / 'logs' / 'learner.log').read_text()
    for needle in ('outside 0..5', 'malformed move', 'another request id', 'holds 0 results',
                   'holds 2 results', 'no reply to advice request'):
        assert needle in log, needle
    assert 'Traceback' not in log
    # The bag has the garbage as it was sent (server side) and the learner's counts.
    events = event_counts(run / 'bag', service + '/_service_event')
    assert events[0] == asked and events[2] == asked, (events, asked)
    summaries = bag_statuses(run / 'bag', '/ccrl/episode_summary')
    assert sum(int(s['values']['advice_bad_replies']) for s in summaries) == \
        res['advice_faults']['advice_bad_replies']


# --- the faulty advisor (run as a script) ---------------------------------------------------

def serve(service: str) -> None:
    import rclpy
    from rcl_interfaces.msg import SetParametersResult
    from rcl_interfaces.srv import SetParameters
    from rclpy.service_introspection import ServiceIntrospectionState

    from ccrl_ros.config import SessionConfig
    from ccrl_ros.core.advisor import SimulatedAdvisor
    from ccrl_ros.core.world import load_world
    from ccrl_ros import protocol
    from ccrl_ros.nodes import common
    from ccrl_ros.nodes.advisor import parse_request

    rclpy.init()
    node = rclpy.create_node('fake_advisor')
    world = load_world('I')
    cfg = SessionConfig()
    advisor = SimulatedAdvisor.build(world.compile(cfg.env), cfg.advisor, 0)

    def on_request(request, response):
        f = parse_request(request, world)
        rid = f['request_id']
        kind = garbage_kind(rid)
        move = advisor.advise(f['state'], f['episode'], f['step'])
        ok = SetParametersResult(successful=True, reason=protocol.advice_reason(
            rid, f'action={move}'))
        if kind == 'slow':
            time.sleep(SLOW_S)  # the late answer under test, not a wait
            response.results = [ok]
        elif kind == 'good':
            response.results = [ok]
        elif kind == 'move7':
            response.results = [SetParametersResult(successful=True, reason=protocol.advice_reason(
                rid, 'action=7'))]
        elif kind == 'nan':
            response.results = [SetParametersResult(successful=True, reason=protocol.advice_reason(
                rid, 'action=nan'))]
        elif kind == 'other_id':
            response.results = [SetParametersResult(successful=True, reason=protocol.advice_reason(
                rid + 1000, f'action={move}'))]
        elif kind == 'empty':
            response.results = []
        else:
            response.results = [ok, ok]
        return response

    srv = node.create_service(SetParameters, service, on_request)
    srv.configure_introspection(node.get_clock(), common.INTROSPECTION,
                                ServiceIntrospectionState.CONTENTS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - SIGINT ends the fake
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    serve(sys.argv[1])
