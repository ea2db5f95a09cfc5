"""The beyond-the-paper methods run on the ROS node system exactly as in the reference loop
and the numba engine: several advisors (one ``request_advice`` server per advisor, asked in
the supervisor's ranking, each episode charged to its main advisor), the budgeted
action-advising baselines (the teacher's importance carried by the advisor's reply) and the
other advisor models. Each bag is then audited and analysed from the recording alone.
"""
from __future__ import annotations

import json

import pytest

pytest.importorskip('rclpy')

from test_ros_system import launch, pick_seed

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.session import run_session

pytestmark = pytest.mark.ros  # every test here starts ROS processes

EXPERT_IN_VIEW = {'tau': 0.01, 'view': 'limited'}
NOVICE = {'tau': 1.0, 'view': 'full'}

# name -> (session without seed, what the reference session must exercise)
CASES = {
    # An expert in the field of view and a novice everywhere, count assessment: both advise,
    # and one of them is refused (the ranking then leaves it out).
    'two_advisors_count': (
        {'world': 'I', 'episodes': 30, 'advisors': [EXPERT_IN_VIEW, NOVICE],
         'method': {'method': 'ccrl', 'k': 3, 'omega': 1.0}},
        lambda r: min(r.advisor_hs) > 0 and any(r.advisor_refused)),
    # The same pair under the trust assessment with a demanding threshold.
    'two_advisors_trust': (
        {'world': 'I', 'episodes': 30, 'advisors': [NOVICE, EXPERT_IN_VIEW],
         'method': {'method': 'ccrl', 'k': 3, 'assessment': 'trust',
                    'trust_threshold': 0.5}},
        lambda r: min(r.advisor_hs) > 0 and r.advisor_trust[0] != r.advisor_trust[1]),
    # Teacher-initiated importance advising in a limited view: the teacher watches every
    # step; requests outside the view go unanswered.
    'importance_limited': (
        {'world': 'I', 'episodes': 15, 'advisor': EXPERT_IN_VIEW,
         'method': {'method': 'importance', 'budget': 60, 'importance': 0.3}},
        lambda r: r.hs > 0 and sum(e.unavailable for e in r.episodes) > 0),
    # Mistake correcting: some requests find the learner already right (not helped).
    'mistake_full': (
        {'world': 'I', 'episodes': 15, 'advisor': {'tau': 0.3},
         'method': {'method': 'mistake', 'budget': 40, 'importance': 0.3}},
        lambda r: r.hs > 0 and r.requests > r.hs),
    # Early advising spends its whole budget, then the learner is on its own.
    'early_full': (
        {'world': 'I', 'episodes': 15, 'advisor': {'tau': 0.01},
         'method': {'method': 'early', 'budget': 50}},
        lambda r: r.hs == 50),
    # Ask-important (student-initiated, budgeted) with a reliable advisor (second stream).
    'ask_important_reliable': (
        {'world': 'I', 'episodes': 15, 'advisor': {'model': 'reliable', 'rho': 0.5},
         'method': {'method': 'ask_important', 'budget': 80, 'student_importance': 0.1}},
        lambda r: r.hs > 0),
    # CCRL with an advisor that degrades over the session.
    'degrading_ccrl': (
        {'world': 'I', 'episodes': 30, 'advisor': {'model': 'degrading', 'tau': 0.01,
                                                   'tau_end': 1.0},
         'method': {'method': 'ccrl', 'k': 3}},
        lambda r: r.hs > 0),
}


@pytest.fixture(scope='module')
def two_advisors_run(module_ros_env, tmp_path_factory):
    """(session, launch, session folder) of the recorded two_advisors_count session, launched
    once for the two tests about it (the exact run and the tampered copies)."""
    from conftest import kill_token
    session = pick_seed(*CASES['two_advisors_count'])
    proc, run_dir = launch(tmp_path_factory.mktemp('two_advisors'), module_ros_env, session,
                           record=True, timeout=180)
    kill_token(module_ros_env['CCRL_TEST_TOKEN'])  # the launch has ended: nothing may stay
    return session, proc, run_dir


@pytest.mark.parametrize('case', sorted(CASES))
def test_node_system_runs_the_beyond_methods_exactly(case, tmp_path, request):
    if case == 'two_advisors_count':
        session, proc, run_dir = request.getfixturevalue('two_advisors_run')
    else:
        session = pick_seed(*CASES[case])
        proc, run_dir = launch(tmp_path, request.getfixturevalue('ros_env'), session,
                               record=True, timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    got = json.loads((run_dir / 'results.json').read_text())
    cfg = SessionConfig.from_mapping(got['config'])
    assert cfg.advisor_list == SessionConfig.from_mapping(
        dict(session, learner={'beta': 1.3})).advisor_list
    ref = run_session(cfg)
    rows = got['episodes']
    assert got['steps'] == ref.steps
    assert got['modes'] == [e.mode for e in ref.episodes]
    assert got['helped'] == [e.helped for e in ref.episodes]
    assert [tuple(h) for h in got['helped_by']] == [e.helped_by for e in ref.episodes]
    assert [r['requests'] for r in rows] == [e.requests for e in ref.episodes]
    assert [r['unavailable'] for r in rows] == [e.unavailable for e in ref.episodes]
    assert got['rejected_at'] == ref.rejected_at
    assert not any(got['advice_faults'].values()), got['advice_faults']

    from ccrl_ros.engine.batch import run_batch
    batch = run_batch([cfg], engine='numba')
    assert got['steps'] == batch.steps[0].tolist()
    assert got['helped'] == batch.helped[0].tolist()

    # From the bag alone: the audit re-executes ranking, requests and moves, and the
    # episode table carries the helped steps per advisor.
    from ccrl_ros.analysis.runs.audit import audit
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    result = audit(run_dir / 'bag')
    assert result.conforms, result.report()
    run = load_run(run_dir / 'bag')
    assert run.has_advice_events
    assert run.helped_by() == [e.helped_by for e in ref.episodes]
    # Without the advice events (a fleet robot's bag) the steps that may have been advised
    # are left unchecked, never reported as departures.
    from test_analysis_bags import copy_bag
    copy_bag(run_dir / 'bag', tmp_path / 'no_events', lambda _t, _i, _m: None,
             drop=lambda topic: topic.endswith('/_service_event'))
    blind = audit(tmp_path / 'no_events')
    assert blind.conforms, blind.report()
    assert any('not checked' in note for note in blind.notes), blind.notes
    if len(cfg.advisor_list) > 1:
        # Each advisor has its own server and events topic, and answered some requests.
        called = {c.advisor for ep in run.episodes for cs in ep.calls.values() for c in cs}
        assert called == set(range(len(cfg.advisor_list)))
        assert (run_dir / 'logs' / 'advisor_1.log').exists()


def _same_as_reference(res: dict) -> None:
    from ccrl_ros.config import SessionConfig as Cfg
    ref = run_session(Cfg.from_mapping(res['config']))
    assert res['steps'] == ref.steps
    assert res['modes'] == [e.mode for e in ref.episodes]
    assert [tuple(h) for h in res['helped_by']] == [e.helped_by for e in ref.episodes]
    assert [r['requests'] for r in res['episodes']] == [e.requests for e in ref.episodes]
    assert res['rejected_at'] == ref.rejected_at


def test_learner_killed_resumes_with_its_advice_budget(tmp_path, ros_env):
    """The budget left is part of the checkpoint: a resumed mistake-correcting learner spends
    exactly what the uninterrupted one does."""
    from conftest import kill_learner_after_checkpoint, session_dir, start_launch
    session = {'world': 'I', 'episodes': 40, 'seed': 2, 'learner': {'beta': 1.3},
               'advisor': {'tau': 0.1},
               'method': {'method': 'mistake', 'budget': 400, 'importance': 0.2}}
    ref = run_session(SessionConfig.from_mapping(session))
    spent = [sum(e.helped for e in ref.episodes[:n]) for n in range(41)]
    assert 0 < spent[5] and spent[-1] <= 400
    out = start_launch(tmp_path, ros_env, {'session': session})
    out.wait_for('session running')
    kill_learner_after_checkpoint(ros_env['CCRL_TEST_TOKEN'],
                                  session_dir(tmp_path) / 'checkpoint.bin')
    text = out.finish(timeout=180)
    assert out.proc.returncode == 0, text
    res = json.loads((session_dir(tmp_path) / 'results.json').read_text())
    assert 0 < res['resumed_from'] < 40, res['resumed_from']
    # Advice was still being spent after the resume, from the checkpointed budget.
    assert spent[res['resumed_from']] < spent[-1], (res['resumed_from'], spent)
    _same_as_reference(res)
    assert res['budget_left'] == 400 - spent[-1]


def test_supervisor_restarted_rebuilds_every_advisors_assessment(tmp_path, ros_env):
    """Killed and restarted within the learner's supervisor_timeout, the supervisor of two
    advisors rebuilds ML_i of each from the republished summaries (their helped_by)."""
    from conftest import session_dir, start_launch
    from test_faults_nodes import kill_when_running
    session = pick_seed(*CASES['two_advisors_count'])
    # Longer than the case (its first 30 episodes are the same): the kill after episode 10
    # comes well before the end, with episodes of both advisors to rebuild.
    session = dict(session, learner={'beta': 1.3}, episodes=90)
    system = {'session': session, 'nodes': {'learner': {'supervisor_timeout': 30.0}}}
    out = start_launch(tmp_path, ros_env, system)
    kill_when_running(out, tmp_path, ros_env['CCRL_TEST_TOKEN'], 'supervisor', 10)
    text = out.finish(timeout=180)
    assert out.proc.returncode == 0, text
    assert 'supervisor exited with code -9; restarting it' in text
    res = json.loads((session_dir(tmp_path) / 'results.json').read_text())
    assert res['fallback_episodes'] == 0
    _same_as_reference(res)
    # The new supervisor was rebuilt from replayed summaries that carry helped_by.
    from test_faults_nodes import statuses
    replays = [s['values'] for s in statuses(session_dir(tmp_path) / 'bag',
                                             '/ccrl/episode_summary')
               if s['values'].get('replay') == 'true']
    assert replays and all(',' in v['helped_by'] for v in replays)


def test_audit_of_two_advisors_names_a_wrong_ranking_and_a_wrong_charge(tmp_path,
                                                                       two_advisors_run):
    """Tampered copies of a real two-advisor bag: a decision whose ranking is not what the
    advisors' assessments give, and a summary whose helped_by charges the other advisor."""
    from test_analysis_bags import _set, _values, copy_bag

    from ccrl_ros.analysis.runs.audit import audit
    session, proc, run_dir = two_advisors_run
    assert proc.returncode == 0, proc.stdout + proc.stderr
    bag = run_dir / 'bag'
    assert audit(bag).conforms
    ref = run_session(SessionConfig.from_mapping(dict(session, learner={'beta': 1.3})))
    # The first guided episode with both advisors ranked, and the first helped by both.
    decisions = {}
    from ccrl_ros.bag.reader import open_bag
    with open_bag(bag) as b:
        for _t, _s, msg in b.messages(['/ccrl/mode']):
            v = _values(msg)
            decisions[int(v['episode'])] = v['order']

    def first_departure(name: str, topic: str, episode: int, key: str, value: str):
        """The audit's first departure in a copy of the bag with one value changed."""
        def edit(t, _i, msg):
            if t.endswith(topic) and _values(msg).get('episode') == str(episode):
                return _set(msg, key, value)
            return None

        copy_bag(bag, tmp_path / name, edit)
        result = audit(tmp_path / name)
        assert not result.conforms
        return result.departures[0]

    n = next(e for e, order in sorted(decisions.items()) if order == '0,1')
    first = first_departure('bad_order', '/mode', n, 'order', '1,0')
    assert (first.check, first.episode) == ('supervisor decision', n), first.text()
    assert 'recorded ranking [1, 0]' in first.message

    m = next(e.episode for e in ref.episodes if e.helped_by[0] != e.helped_by[1])
    h = ref.episodes[m - 1].helped_by
    first = first_departure('bad_charge', '/episode_summary', m, 'helped_by', f'{h[1]},{h[0]}')
    assert (first.check, first.episode) == ('episode summary', m), first.text()
    assert 'helped_by' in first.message
