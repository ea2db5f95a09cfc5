"""Beyond the paper: advisor models, the trust assessment and the action-advising baselines.

The kernels' exactness for every new option is in test/test_engine_exact.py; these tests
check the reference's rules themselves on small cases.
"""
from __future__ import annotations

import pytest

from ccrl_ros.config import AdvisorConfig, SessionConfig
from ccrl_ros.core.advisor import SimulatedAdvisor, degrading_inv_tau, worst_action
from ccrl_ros.core.learner import greedy_action
from ccrl_ros.core.session import prepare
from ccrl_ros.errors import ConfigError


def _advisor(**kwargs: object) -> tuple[SimulatedAdvisor, object]:
    cfg = SessionConfig(advisor=AdvisorConfig(**kwargs))
    _, trans, q_star = prepare(cfg)
    return SimulatedAdvisor.build(trans, cfg.advisor, 5, q_star=q_star, episodes=50), q_star


def test_reliable_and_adversarial_extremes() -> None:
    rel, q_star = _advisor(model='reliable', rho=1.0)
    adv, _ = _advisor(model='adversarial', rho=1.0)
    rnd, _ = _advisor(model='reliable', rho=0.0)
    seen = set()
    for s in range(0, q_star.shape[0], 7):
        assert rel.advise(s, 3, s % 11) == greedy_action(q_star[s])
        assert adv.advise(s, 3, s % 11) == worst_action(q_star[s])
        seen.update(rnd.advise(s, n, 0) for n in range(1, 30))
    assert seen == set(range(6))


def test_reliable_hit_rate_is_rho() -> None:
    rel, q_star = _advisor(model='reliable', rho=0.7)
    s = 0
    best = greedy_action(q_star[s])
    hits = sum(rel.advise(s, n, 0) == best for n in range(1, 4001))
    # rho + (1 - rho) / 6 = 0.75 when the best move is unique
    assert abs(hits / 4000 - 0.75) < 0.03


def test_degrading_temperature_runs_from_tau_to_tau_end() -> None:
    assert degrading_inv_tau(0.01, 1.0, 1, 50) == 1.0 / 0.01
    assert degrading_inv_tau(0.01, 1.0, 50, 50) == 1.0
    assert degrading_inv_tau(0.2, 1.0, 1, 1) == 1.0 / 0.2


def test_limited_view_applies_to_every_model() -> None:
    for model in ('reliable', 'degrading', 'adversarial'):
        adv, q_star = _advisor(model=model, view='limited')
        outside = [s for s in range(q_star.shape[0]) if not adv.in_view[s]]
        assert adv.advise(outside[0], 1, 0) is None


@pytest.mark.parametrize('kwargs', [{'model': 'bogus'}, {'rho': 1.5}, {'tau_end': 0.0}])
def test_advisor_config_errors(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        AdvisorConfig(**kwargs)


@pytest.mark.parametrize('kwargs', [{'assessment': 'bayes'}, {'trust_forget': 0.0},
                                    {'trust_threshold': 1.5}, {'trust_probe': -1},
                                    {'budget': -1}, {'method': 'teacher'}])
def test_method_config_errors(kwargs: dict) -> None:
    from ccrl_ros.config import MethodConfig
    with pytest.raises(ConfigError) as err:
        MethodConfig(**kwargs)
    assert '\n' not in str(err.value)


def test_trust_rule_distrusts_after_two_misleads_and_probes() -> None:
    """The Supervisor docstring's numbers: two misleads in a row -> 0.23 < 0.25: distrust;
    the next guided episode is a probe trust_probe episodes after the last guided one."""
    from ccrl_ros.config import MethodConfig
    from ccrl_ros.core.selftests import MODE_GUIDED, MODE_REJECTED, Supervisor
    sup = Supervisor(MethodConfig(assessment='trust', lam=0.9, k=2, trust_probe=3,
                                  convergence='off'), 200)
    for cost in (100, 100, 100, 100):      # warm-up (2K = 4 episodes), IR = 0 -> guided
        sup.decide()
        sup.record(cost, True, 0)
    for _ in range(2):                     # two guided episodes worse than the recent mean
        assert sup.decide().mode == MODE_GUIDED
        sup.record(150, True, 10)
    assert abs(sup.trust - 0.81 / 3.52) < 1e-12
    modes = []
    for _ in range(3):
        modes.append(sup.decide().mode)
        sup.record(150, True, 0)
    assert modes == [MODE_REJECTED, MODE_REJECTED, MODE_GUIDED]
    assert sup.rejected_at == 7
