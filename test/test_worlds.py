"""The packaged worlds: regenerated from their generator seed, calibrated as they claim."""
import numpy as np
import pytest

from ccrl_ros.core.world import load_world
from ccrl_ros.core.worldgen import generate_layout
from ccrl_ros.engine.calibrate import PAPER, autonomous_sp


@pytest.mark.parametrize('name', ['I', 'II'])
def test_world_regenerates_from_its_seed(name):
    world = load_world(name)
    spec = PAPER[name]
    again = generate_layout(world.generator['seed'], spec['obstacles'], spec['path_length'],
                            name=name)
    assert again.obstacles == world.obstacles
    assert (again.start, again.goal) == (world.start, world.goal)
    assert (again.fov_min, again.fov_max) == (world.fov_min, world.fov_max)


@pytest.mark.parametrize('name', ['I', 'II'])
def test_world_calibration_holds(name):
    """The autonomous baseline at the paper's beta lands within 5 points of the paper's SP,
    and the figure recorded in the world file is what a fresh run measures."""
    world = load_world(name)
    import yaml
    with open(world.source) as fh:
        calib = yaml.safe_load(fh)['calibration']
    sp = autonomous_sp(world, PAPER[name]['beta'], calib['sessions'])
    assert round(sp, 2) == calib['measured_sp']
    assert abs(sp - PAPER[name]['sp']) <= calib['tolerance']
    # The paper's 500 sessions land within 5 points (sampling noise alone is about 2 points).
    assert abs(autonomous_sp(world, PAPER[name]['beta'], 500) - PAPER[name]['sp']) <= 5.0


def test_field_of_view_covers_only_part_of_the_path():
    """As in the paper's limited view, the advisor sees the goal end of the optimal path but
    not the start."""
    from ccrl_ros.config import EnvConfig
    from ccrl_ros.core.world import optimal_q, EVENT_GOAL
    for name in ('I', 'II'):
        world = load_world(name)
        t = world.compile(EnvConfig())
        q = optimal_q(t, 0.9)
        s, seen = t.start, []
        while True:
            seen.append(bool(t.in_view[s]))
            a = int(np.argmax(q[s]))
            if t.event[s, a] == EVENT_GOAL:
                break
            s = int(t.next_state[s, a])
        assert not seen[0] and any(seen) and not all(seen)


def test_the_paper_world_numbers_have_one_home():
    """paper.WORLDS is the one home: the calibration, the claims and paper_beta are views."""
    from ccrl_ros import paper
    from ccrl_ros.config import paper_beta
    for name, world in paper.WORLDS.items():
        assert PAPER[name] == {'obstacles': world.obstacles, 'path_length': world.path_length,
                               'beta': world.beta, 'sp': world.sp}
        assert paper_beta(name) == world.beta == paper.PAPER_CLAIMS[f'beta_{name}'].value
        assert paper.PAPER_CLAIMS[f'auto_{name}'].value == world.sp
        assert paper.PAPER_CLAIMS[f'optimal_{name}'].value == world.path_length
    assert (paper_beta('I'), paper_beta('II')) == (1.3, 0.7)


def test_a_world_of_ones_own_without_beta_is_a_one_line_error():
    from ccrl_ros.config import paper_beta
    from ccrl_ros.errors import ConfigError
    with pytest.raises(ConfigError) as err:
        paper_beta('worlds/mine.yaml', source='run.yaml')
    assert err.value.field == 'learner.beta'
    assert '\n' not in str(err.value)
    assert str(err.value).startswith("run.yaml: learner.beta: missing, and world "
                                     "'worlds/mine.yaml' is not one of the paper's worlds")
    with pytest.raises(ConfigError, match='^beta: '):
        paper_beta('III', field='beta')
