"""The advisor's skill from its answers (ccrl_ros.analysis.advisor.advisor_fit), against the core's
simulated advisors: the fitted models are the simulated ones, and the 95 % intervals hold the
true parameter in at least 90 % of simulated sessions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ccrl_ros.analysis.advisor.advisor_fit import (ONE_SIDED_DROP, TAU_RANGE, Answer, AnswerData,
                                                   estimate_skill, fit_model, nearest_level,
                                                   probabilities, scale_text)
from ccrl_ros.config import AdvisorConfig, EnvConfig
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.world import load_world, optimal_q
from ccrl_ros.errors import ConfigError

WORLD = load_world('I')
TRANS = WORLD.compile(EnvConfig())
Q = optimal_q(TRANS, 0.9)


def guided_session(cfg: AdvisorConfig, seed: int, episodes: int) -> list[Answer]:
    """The answers of a session whose every episode the advisor drives from the start (a
    CCRL guided episode in the full view: the learner executes each advised move)."""
    adv = SimulatedAdvisor.build(TRANS, cfg, seed, q_star=Q, episodes=episodes)
    out = []
    for n in range(1, episodes + 1):
        s = TRANS.start
        for t in range(TRANS.max_steps):
            a = adv.advise(s, n, t)
            out.append(Answer(state=s, move=a, episode=n))
            if TRANS.terminal[s, a]:
                break
            s = int(TRANS.next_state[s, a])
    return out


def data_of(answers: list[Answer], episodes: int) -> AnswerData:
    moves = [a.move for a in answers if a.move is not None]
    assert len(moves) == len(answers)  # a full-view simulated advisor always answers a move
    return AnswerData.build(Q, [a.state for a in answers], moves,
                            [a.episode for a in answers], episodes)


def _untied_states(k: int) -> list[int]:
    """States with one best and one worst move (no ties), so a simulated advisor's tie rule
    does not matter."""
    out = []
    for s in range(Q.shape[0]):
        row = Q[s]
        if (np.sum(row >= row.max() - 1e-9) == 1 and np.sum(row <= row.min() + 1e-9) == 1
                and s != TRANS.goal):
            out.append(s)
    rng = np.random.default_rng(0)
    return sorted(rng.choice(out, size=k, replace=False).tolist())


@pytest.mark.parametrize('cfg, params', [
    (AdvisorConfig(tau=0.1), {'tau': 0.1}),
    (AdvisorConfig(tau=1.0), {'tau': 1.0}),
    (AdvisorConfig(model='reliable', rho=0.7), {'rho': 0.7}),
    (AdvisorConfig(model='adversarial', rho=0.4, tau=0.3), {'rho': 0.4, 'tau': 0.3}),
])
def test_the_fitted_probabilities_are_the_simulated_advisors(cfg, params):
    """Each model's P(a | s) equals the frequencies of the core advisor's answers."""
    model = cfg.model
    adv = SimulatedAdvisor.build(TRANS, cfg, 7, q_star=Q)
    draws = 20000
    for s in _untied_states(4):
        counts = np.bincount([adv.advise(s, 1 + i // 100, i % 100) for i in range(draws)],
                             minlength=6)
        data = AnswerData.build(Q, [s], [0])
        p = probabilities(data, model, params)[0]
        # Binomial standard errors: 5 of them is far beyond chance, far below a wrong model.
        se = np.sqrt(p * (1 - p) / draws)
        assert np.all(np.abs(counts / draws - p) <= 5 * se + 1e-4), (s, counts / draws, p)


def test_degrading_probabilities_follow_the_episode():
    cfg = AdvisorConfig(model='degrading', tau=0.05, tau_end=2.0)
    episodes = 50
    adv = SimulatedAdvisor.build(TRANS, cfg, 3, q_star=Q, episodes=episodes)
    s = _untied_states(1)[0]
    for n in (1, 25, 50):
        counts = np.bincount([adv.advise(s, n, t) for t in range(20000)], minlength=6)
        data = AnswerData.build(Q, [s], [0], [n], episodes)
        p = probabilities(data, 'degrading', {'tau_start': 0.05, 'tau_end': 2.0})[0]
        se = np.sqrt(p * (1 - p) / 20000)
        assert np.all(np.abs(counts / 20000 - p) <= 5 * se + 1e-4), (n, counts, p)


def test_softmax_interval_holds_the_true_tau_in_90_percent_of_sessions():
    """200 simulated sessions (5 advisor-driven episodes each) per tau; the 95 % interval
    must hold the truth in >= 90 % of them, and be informative: at 0.1 and 0.3 it excludes
    the neighbouring levels (a factor 3 away) in most sessions."""
    sessions = 200
    for tau in (0.01, 0.1, 0.3, 1.0):
        hits = informative = boundary = 0
        values = []
        for seed in range(sessions):
            answers = guided_session(AdvisorConfig(tau=tau), seed, 5)
            fit = fit_model(data_of(answers, 5), 'softmax')
            est = fit.params['tau']
            hits += est.contains(tau)
            informative += not est.contains(tau * 3) and not est.contains(tau / 3)
            boundary += est.at_bound == 'low'
            values.append(est.value)
        assert hits >= 0.9 * sessions, (tau, hits)
        if tau == 0.01:
            # An expert's answers are nearly all optimal: most MLEs sit at the range's end,
            # with a one-sided interval.
            assert boundary >= 0.5 * sessions
        else:
            assert boundary == 0
            assert abs(math.log(np.median(values) / tau)) < math.log(1.15), (tau, values)
        if tau in (0.1, 0.3):
            assert informative >= 0.8 * sessions, (tau, informative)


def test_reliable_rho_interval_holds_the_truth():
    """300 sessions of 6 advisor-driven episodes (85-280 answers) per rho."""
    sessions = 300
    for rho in (0.5, 0.8, 0.95):
        hits = 0
        for seed in range(sessions):
            cfg = AdvisorConfig(model='reliable', rho=rho)
            answers = guided_session(cfg, 100 + seed, 6)
            est = fit_model(data_of(answers, 6), 'reliable').params['rho']
            hits += est.contains(rho)
        assert hits >= 0.9 * sessions, (rho, hits)


def test_all_optimal_answers_give_a_one_sided_exact_bound():
    """Only optimal answers: the MLE is the lowest tau allowed and the upper bound is the tau
    at which a sample this good has probability 5 % (exact, not asymptotic)."""
    states = [TRANS.start] * 10 + list(range(200, 260))
    states = [s for s in states if s != TRANS.goal and Q[s].max() != Q[s].min()]
    moves = [int(np.argmax(Q[s])) for s in states]
    est = estimate_skill(TRANS, 0.9, [Answer(s, a) for s, a in zip(states, moves)],
                         models=('softmax', 'reliable'), q_star=Q)
    tau = est.tau
    assert tau is not None and tau.at_bound == 'low' and tau.value == TAU_RANGE[0]
    assert tau.low == TAU_RANGE[0] and tau.high > TAU_RANGE[0]
    data = AnswerData.build(Q, states, moves)
    p_opt = (probabilities(data, 'softmax', {'tau': tau.high}) * data.optimal).sum(axis=1)
    assert math.isclose(float(data.count @ np.log(p_opt)), -ONE_SIDED_DROP, rel_tol=1e-3)
    rho = est.fits['reliable'].params['rho']
    assert rho.at_bound == 'high' and rho.value == 1.0 and rho.high == 1.0 and rho.low < 1
    assert est.share_optimal == 1.0 and est.n_optimal == len(states)
    assert 'one-sided' in tau.text() and 'expert' in est.scale


def test_the_model_comparison_names_the_model_that_answered():
    cases = [(AdvisorConfig(model='reliable', rho=0.6), 'reliable'),
             (AdvisorConfig(model='adversarial', rho=0.3, tau=0.1), 'adversarial'),
             (AdvisorConfig(model='degrading', tau=0.01, tau_end=1.0), 'degrading'),
             (AdvisorConfig(tau=0.3), 'softmax')]
    for cfg, want in cases:
        right = 0
        for seed in range(4):
            answers = guided_session(cfg, seed, 12)
            est = estimate_skill(TRANS, 0.9, answers, n_episodes=12, q_star=Q)
            right += est.best == want
            fit = est.fits[want]
            assert all(0 <= f.weight <= 1 for f in est.fits.values())
            assert math.isclose(sum(f.weight for f in est.fits.values()), 1.0)
            assert fit.aic == 2 * fit.k - 2 * fit.loglik
        assert right >= 3, (want, right)
    # The drift test: a degrading advisor's skill changes, a softmax advisor's does not.
    answers = guided_session(AdvisorConfig(model='degrading', tau=0.01, tau_end=1.0), 1, 20)
    assert estimate_skill(TRANS, 0.9, answers, n_episodes=20, q_star=Q).drift_p < 0.001


def test_answers_outside_the_view_no_advice_and_timeouts_are_counted_not_fitted():
    answers = guided_session(AdvisorConfig(tau=0.1), 4, 5)
    extra = [Answer(TRANS.start, 1, in_view=False), Answer(TRANS.start, 3, in_view=False),
             Answer(TRANS.start, None, outcome='no_advice'),
             Answer(TRANS.start, None, outcome='timeout'),
             Answer(TRANS.start, None, outcome='failed')]
    est = estimate_skill(TRANS, 0.9, answers + extra, n_episodes=5, models=('softmax',),
                         q_star=Q)
    alone = estimate_skill(TRANS, 0.9, answers, n_episodes=5, models=('softmax',), q_star=Q)
    assert est.counts == {'requests': len(answers) + 5, 'fitted': len(answers),
                          'outside_view': 2, 'no_advice': 1, 'timeout': 1, 'failed': 1}
    assert est.tau == alone.tau
    empty = estimate_skill(TRANS, 0.9, extra, q_star=Q)
    assert empty.n == 0 and empty.fits == {} and empty.tau is None
    assert empty.summary() == 'no answers to fit'


def test_the_paper_scale():
    from ccrl_ros.analysis.advisor.advisor_fit import Estimate
    assert nearest_level(0.12) == (0.1, 'moderately expert')
    assert nearest_level(0.2) == (0.3, 'limited skills')
    assert nearest_level(0.02)[1] == 'expert'
    est = Estimate('tau', 0.12, 0.09, 0.16, TAU_RANGE)
    assert scale_text(est).startswith('moderately expert') and 'holds moderately' in \
        scale_text(est)
    assert scale_text(Estimate('tau', 30.0, 10.0, 1000.0, TAU_RANGE, 'high')).startswith(
        'random (above')
    assert est.text() == '0.12 [0.09, 0.16]'


def test_bad_input_is_one_line_naming_the_field():
    with pytest.raises(ConfigError, match='move: got 6'):
        AnswerData.build(Q, [0], [6])
    with pytest.raises(ConfigError, match='state: got 1000'):
        AnswerData.build(Q, [1000], [0])
    with pytest.raises(ConfigError, match='tau_range'):
        estimate_skill(TRANS, 0.9, [], tau_range=(0.0, 1.0), q_star=Q)
    with pytest.raises(ConfigError, match='models'):
        estimate_skill(TRANS, 0.9, [], models=('gaussian',), q_star=Q)
