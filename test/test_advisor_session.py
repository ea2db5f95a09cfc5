"""The advisor of a recorded session (ccrl_ros.analysis.runs.advisor_session) from synthetic
bags: one estimate per advisor, answers counted by kind, the human side and its trends."""
from __future__ import annotations

import math

import numpy as np
import pytest

from advisor_bags import simulated, write_advisor_bag
from ccrl_ros.analysis.runs.advisor_plots import write_plots
from ccrl_ros.analysis.runs.advisor_session import NO_ADVICE, advisor_section, categorise
from ccrl_ros.analysis.runs.bag_episodes import AdviceCall, load_run
from ccrl_ros.config import SessionConfig
from ccrl_ros.core.world import load_world, optimal_q
from test_analysis_bags import session, write_session_bag

WORLD = load_world('I')
Q = optimal_q(WORLD.compile(SessionConfig().env), 0.9)


def _with_plots(run, out):
    """The section with its plots drawn, as ``ccrl analyze`` draws them."""
    sec = advisor_section(run)
    sec.plots = write_plots(sec, str(out))
    return sec


def test_one_advisor_tau_and_counts(tmp_path):
    cfg = session(seed=3, episodes=40, advisor={'tau': 0.1},
                  method={'method': 'ccrl', 'k': 3, 'omega': 'inf'})
    write_advisor_bag(cfg, tmp_path / 'b')
    run = load_run(tmp_path / 'b')
    sec = _with_plots(run, tmp_path)
    assert sec.status == 'estimated'
    (a,) = sec.advisors
    assert a.kind == 'simulated advisor'   # its replies carry the importance
    est = a.estimate
    calls = [c for ep in run.episodes for cs in ep.calls.values() for c in cs]
    assert est.counts['requests'] == len(calls) == est.n
    assert est.tau is not None and est.tau.contains(0.1)
    # The share of optimal answers, recomputed from the recorded calls and Q*.
    opt = sum(1 for c in calls if Q[WORLD.index(c.cell)][c.move] >= Q[WORLD.index(
        c.cell)].max() - 1e-9)
    assert est.n_optimal == opt
    assert 'moderately expert' in est.scale
    assert sorted(p.rsplit('/', 1)[-1] for p in sec.plots) == ['advisor_response.png',
                                                               'advisor_skill.png']
    assert a.human.median == pytest.approx(0.0005, rel=0.01)
    doc = sec.as_dict()
    assert doc['advisors'][0]['skill']['tau']['low'] <= 0.1 <= doc['advisors'][0]['skill'][
        'tau']['high']


def test_limited_view_outside_answers_are_counted_not_fitted(tmp_path):
    cfg = session(seed=2, episodes=30, advisor={'tau': 0.3, 'view': 'limited'},
                  method={'method': 'ccrl', 'k': 3, 'omega': 'inf'})
    sim = simulated(cfg)
    rng = np.random.default_rng(0)

    def blind_person(i, state, episode, step, rid):
        # A person advising through a camera: in view, the simulated answer; outside it a
        # guess (the best move half the time), which must not count as skill.
        move, text, dt = sim(i, state, episode, step, rid)
        if move is None:
            move = int(np.argmax(Q[state])) if rng.random() < 0.5 else int(rng.integers(6))
        return move, f'action={move}', 1.0
    write_advisor_bag(cfg, tmp_path / 'b', blind_person)
    run = load_run(tmp_path / 'b')
    (a,) = advisor_section(run).advisors
    outside = sum(1 for c in a.calls if not c.in_view)
    assert outside > 0 and a.estimate.counts['outside_view'] == outside
    assert a.estimate.n == len(a.calls) - outside
    assert a.kind == 'a person (teleop) or an external advisor'
    assert a.estimate.tau.contains(0.3)


def test_two_advisors_one_estimate_each(tmp_path):
    cfg = SessionConfig.from_mapping({
        'world': 'I', 'episodes': 30, 'seed': 1, 'learner': {'beta': 1.3},
        'advisors': [{'tau': 0.01, 'view': 'limited'}, {'tau': 1.0, 'view': 'full'}],
        'method': {'method': 'ccrl', 'k': 3, 'omega': 'inf'}})
    write_advisor_bag(cfg, tmp_path / 'b')
    run = load_run(tmp_path / 'b')
    sec = _with_plots(run, tmp_path)
    expert, novice = sec.advisors
    assert (expert.index, novice.index) == (0, 1)
    assert expert.estimate.n > 0 and novice.estimate.n > 0
    # The expert answers in its view only; outside it the learner asks the novice.
    assert expert.human.by_why.get('outside the view', 0) > 0
    assert expert.estimate.tau.high < 0.1 and expert.estimate.tau.contains(0.01)
    # (Coverage is test_advisor_fit's; here: two clearly different estimates, each near its
    # advisor's tau.)
    assert 0.5 < novice.estimate.tau.value < 2.0 and novice.estimate.tau.low > 0.3
    assert expert.estimate.tau.high < novice.estimate.tau.low
    assert 'advisor 0' in sec.message and 'advisor 1' in sec.message


def test_no_advice_recorded(tmp_path):
    cfg = session(seed=4, episodes=12, method={'method': 'autonomous'})
    write_session_bag(cfg, tmp_path / 'events')          # the events topic, but no call
    sec = advisor_section(load_run(tmp_path / 'events'))
    assert sec.status == NO_ADVICE and sec.advisors == []
    assert sec.message.startswith('no advice recorded: 0 requests')
    cfg = session(seed=4, episodes=12, advisor={'tau': 0.1}, method={'method': 'ccrl'})
    write_session_bag(cfg, tmp_path / 'none', events=False)
    sec = advisor_section(load_run(tmp_path / 'none'))
    assert sec.status == NO_ADVICE and 'no request_advice service events' in sec.message
    assert sec.as_dict() == {'status': NO_ADVICE, 'message': sec.message, 'advisors': []}


def test_categories_of_the_documented_replies():
    def call(replied, ok, reason, move=None):
        return AdviceCall(request_id=1, episode=1, step=0, cell=(0, 0, 0), replied=replied,
                          successful=ok, reason=reason, move=move)
    assert categorise(call(True, True, 'request_id=1 action=2', 2)) == 'advice'
    assert categorise(call(False, False, '')) == 'no reply'
    assert categorise(call(True, False, 'request_id=1 no advice: the operator sent a zero '
                                        'command')) == 'declined'
    assert categorise(call(True, False, 'request_id=1 no advice: no command within 30 s')) \
        == 'timed out'
    assert categorise(call(True, False, 'request_id=1 no advice: superseded by request 9')) \
        == 'superseded'
    assert categorise(call(True, False, 'request_id=1 no advice: the robot is outside the '
                                        'field of view importance=0.5')) == 'outside the view'
    assert categorise(call(True, False, 'request_id=1 bad request: x: missing')) == 'bad reply'
    assert categorise(call(True, True, 'request_id=1 action=9')) == 'bad reply'


def test_human_side_a_tiring_person(tmp_path):
    """A person who gets slower, declines and times out more, and errs more as the session
    goes on: every trend is found, significant, with the right sign."""
    cfg = session(seed=6, episodes=60, advisor={'tau': 0.1},
                  method={'method': 'ia', 'psi': 1.0})
    rng = np.random.default_rng(1)

    def tiring(i, state, episode, step, rid):
        f = episode / cfg.episodes                    # 0 .. 1 over the session
        u = rng.random()
        if u < 0.25 * f:
            return None, 'no advice: no command within 30 s', 30.0
        if u < 0.4 * f:
            return None, 'no advice: the operator sent a zero command', 0.5
        row = Q[state]
        best = [a for a in range(6) if row[a] >= row.max() - 1e-9]
        move = int(rng.choice(best)) if rng.random() > 0.6 * f else int(rng.integers(6))
        return move, f'action={move}', float(rng.lognormal(math.log(1.0 + 3 * f), 0.3))
    write_advisor_bag(cfg, tmp_path / 'b', tiring)
    run = load_run(tmp_path / 'b')
    sec = _with_plots(run, tmp_path)
    (a,) = sec.advisors
    h = a.human
    assert h.by_why['timed out'] == a.estimate.counts['timeout'] > 0
    assert h.by_why['declined'] == a.estimate.counts['no_advice'] > 0
    speed, unanswered, skill = h.trends
    assert speed.significant and speed.statistic > 0 and speed.slope > 0
    assert speed.last > speed.first
    assert unanswered.significant and unanswered.statistic > 0 and unanswered.last > \
        unanswered.first
    assert skill.significant and skill.last < skill.first
    assert a.estimate.drift_p < 0.05
    fits = a.estimate.fits['degrading'].params
    assert fits['tau_end'].value > fits['tau_start'].value
    d = h.as_dict()
    assert d['response_s']['median'] == pytest.approx(float(np.median(h.times)))
    assert d['timeouts'] == h.by_why['timed out']
    assert 'significant at 5 %' in speed.text()


def test_human_side_a_steady_person(tmp_path):
    cfg = session(seed=7, episodes=40, advisor={'tau': 0.1},
                  method={'method': 'ia', 'psi': 1.0})
    rng = np.random.default_rng(2)

    def steady(i, state, episode, step, rid):
        row = Q[state]
        move = int(np.argmax(row)) if rng.random() < 0.8 else int(rng.integers(6))
        return move, f'action={move}', float(rng.lognormal(0.0, 0.3))
    write_advisor_bag(cfg, tmp_path / 'b', steady)
    (a,) = advisor_section(load_run(tmp_path / 'b')).advisors
    speed, unanswered, skill = a.human.trends
    assert not speed.significant
    assert unanswered.note.startswith('0 of')
    assert not skill.significant
    assert a.estimate.best == 'reliable'
    rho = a.estimate.fits['reliable'].params['rho']
    assert rho.contains(0.8)


@pytest.mark.filterwarnings('ignore')
def test_a_person_who_lets_nearly_every_request_time_out_gets_no_trend_not_a_crash():
    # Quasi-separation: the logistic fit runs off to a slope whose odds overflowed a float
    # (OverflowError in ccrl analyze of a study whose person answered 0 of 504).
    from ccrl_ros.analysis.runs.advisor_session import unanswered_trend
    unanswered = np.ones(504, bool)
    unanswered[:2] = False
    tr = unanswered_trend(np.arange(1, 505), unanswered)
    assert 'did not converge' in tr.note and math.isnan(tr.p) and math.isnan(tr.slope)
    assert tr.first < tr.last == 1.0   # the halves are still reported
