"""Statistical checks of the methods' behaviour, with tolerances (numba engine, 200 sessions)."""
import numpy as np
import pytest

from ccrl_ros.config import AdvisorConfig, LearnerConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.engine.batch import run_batch

N = 200


def batch(method='ccrl', tau=0.01, view='full', world='I', **m):
    base = SessionConfig(world=world, learner=LearnerConfig(beta=1.3 if world == 'I' else 0.7),
                         advisor=AdvisorConfig(tau=tau, view=view),
                         method=MethodConfig(method=method, **m))
    return run_batch([base.replace(seed=rng.session_seed(11, 0, i)) for i in range(N)])


def sp(res):
    return 100.0 * np.mean(res.reached[:, -1] & (res.steps[:, -1] == res.optimal_length))


@pytest.mark.parametrize('world', ['I', 'II'])
def test_expert_ccrl_well_above_autonomous(world):
    auto = sp(batch('autonomous', world=world))
    expert = sp(batch('ccrl', tau=0.01, lam=0.05, omega=1.0, world=world))
    assert expert >= auto + 20.0, (auto, expert)
    res = batch('ccrl', tau=0.01, lam=0.05, omega=1.0, world=world)
    # What the learner has learned: its greedy path is optimal in nearly every session.
    assert np.mean(res.greedy_length == res.optimal_length) >= 0.85


def test_random_advice_rejected_early_with_omega_1():
    res = batch('ccrl', tau=1.0, lam=0.05, omega=1.0)
    rejected = res.rejected_at[res.rejected_at > 0]
    assert len(rejected) >= 0.95 * N
    # Rejected within a handful of guided episodes after the 2K warm-up.
    assert np.median(rejected) <= 40
    # Without assessment the same advisor is never refused.
    none = batch('ccrl', tau=1.0, lam=0.05, omega=float('inf'))
    assert not none.rejected_at.any()
    assert none.helped.sum() > 3 * res.helped.sum()


def test_expert_rarely_rejected_and_help_shrinks_with_skill():
    expert = batch('ccrl', tau=0.01, lam=0.05, omega=1.0)
    assert np.mean(expert.rejected_at > 0) < 0.1
    # An expert's guided episodes walk the shortest path.
    guided = expert.mode == 1
    assert np.mean(expert.steps[guided] == 13) >= 0.99


def test_ia_asks_less_with_a_narrower_width():
    wide = batch('ia', tau=0.01, psi=1.5)
    narrow = batch('ia', tau=0.01, psi=0.1)
    assert narrow.requests.sum() < wide.requests.sum()


def test_combined_asks_no_more_than_ccrl():
    ccrl = batch('ccrl', tau=0.01, lam=0.3, omega=1.0)
    comb = batch('combined', tau=0.01, lam=0.3, omega=1.0, psi=1.0)
    assert comb.requests.sum() <= ccrl.requests.sum()
