"""The Gymnasium environment: passes the env checker and has the engine's dynamics."""
import pytest

gym = pytest.importorskip('gymnasium')

from gymnasium.utils.env_checker import check_env  # noqa: E402

import ccrl_ros.gym_env  # noqa: E402,F401  (registers the ids)
from ccrl_ros.config import AdvisorConfig, EnvConfig  # noqa: E402
from ccrl_ros.core.world import load_world, optimal_q  # noqa: E402


@pytest.mark.parametrize('env_id', ['ccrl_ros/GridWorld-I-v0', 'ccrl_ros/GridWorld-II-v0'])
def test_env_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)
    env.close()


def test_dynamics_match_the_compiled_world():
    env = gym.make('ccrl_ros/GridWorld-I-v0').unwrapped
    world = load_world('I')
    trans = world.compile(EnvConfig())
    obs, info = env.reset(seed=3)
    assert obs == trans.start and info['cell'] == world.start
    q = optimal_q(trans, 0.9)
    total, steps = 0.0, 0
    while True:
        a = int(q[obs].argmax())
        obs, r, terminated, truncated, info = env.step(a)
        total += r
        steps += 1
        if terminated or truncated:
            break
    assert terminated and info['goal'] and steps == world.optimal_length
    assert total == pytest.approx(1.5 - 0.1 * (world.optimal_length - 1))


def test_truncation_and_collision_rules():
    env = gym.make('ccrl_ros/GridWorld-v0', world='I', max_steps=5).unwrapped
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, _ = env.step(1)
    assert truncated and not terminated
    term = gym.make('ccrl_ros/GridWorld-v0', world='I', collision='terminate').unwrapped
    world = load_world('I')
    trans = term.trans
    # Find a colliding move somewhere reachable: walk until a collision is possible.
    obs, _ = term.reset(seed=0)
    coll = [a for a in range(6) if trans.event[obs, a] == 2]
    if coll:
        _, r, terminated, _, info = term.step(coll[0])
        assert terminated and info['collision'] and r == -1.0
    assert world.n_states == term.observation_space.n


def test_advice_in_info_is_reproducible_and_limited():
    env = gym.make('ccrl_ros/GridWorld-v0', world='I', advisor_tau=0.01,
                   advisor_view='limited').unwrapped
    _, info = env.reset(seed=5)
    assert info['in_view'] is False and info['advice'] is None
    full = gym.make('ccrl_ros/GridWorld-v0', world='I', advisor_tau=0.01).unwrapped
    _, a = full.reset(seed=5)
    _, b = full.reset(seed=5)
    assert a['advice'] == b['advice'] is not None
    trans = full.trans
    q = optimal_q(trans, AdvisorConfig().gamma)
    best = q[trans.start].max()
    assert q[trans.start, a['advice']] == best           # an expert advises a best move


def test_bad_action_refused():
    env = gym.make('ccrl_ros/GridWorld-I-v0').unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match='action: got 7'):
        env.step(7)
