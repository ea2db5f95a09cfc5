"""The paper's grid world as a Gymnasium environment, so other agents can run on worlds I and II.

    import gymnasium as gym
    import ccrl_ros.gym_env  # registers the ids
    env = gym.make('ccrl_ros/GridWorld-I-v0')          # or GridWorld-II-v0, or GridWorld-v0
    obs, info = env.reset(seed=0)                     # with world='path/to/world.yaml'

Observation: ``Discrete(size**3)``, the robot's state index ``(x * size + y) * size + z``
(``info['cell']`` gives the coordinates). Action: ``Discrete(6)`` — 0 +x forward, 1 -x
backward, 2 +y left, 3 -y right, 4 +z up, 5 -z down. Reward: +1.5 at the goal, -1.0 for a
collision, -0.1 otherwise (``EnvConfig``). ``terminated`` at the goal (or at a collision with
``collision='terminate'``); ``truncated`` after ``max_steps`` steps (200). With the default
``collision='restart'`` a collision puts the robot back on the start and the episode goes on,
as in ccrl_ros's reproduction of the paper (docs/choices.md).

The dynamics are the compiled transition arrays of ``ccrl_ros.core.world`` — the very same
as the engine's and the simulator node's. ``info['in_view']`` says whether a remote advisor
could see the robot (the limited-view field of view); ``info['advice']`` is the simulated
advisor's suggestion when the environment is built with ``advisor_tau`` (None outside the view
when ``advisor_view='limited'``).
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from ccrl_ros.config import AdvisorConfig, EnvConfig
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.agent import GridSimulator
from ccrl_ros.core.world import EVENT_COLLISION, EVENT_GOAL, load_world


class CcrlGridWorldEnv(gym.Env):
    """Grid worlds I and II of Gil, Stern and Edan (paper III.D)."""

    metadata = {'render_modes': ['ansi'], 'render_fps': 4}

    def __init__(self, world: str = 'I', collision: str = 'restart', wall: str = 'stay',
                 max_steps: int = 200, advisor_tau: float | None = None,
                 advisor_view: str = 'full', render_mode: str | None = None) -> None:
        self.env_cfg = EnvConfig(collision=collision, wall=wall, max_steps=max_steps)
        self.world = load_world(world)
        self.trans = self.world.compile(self.env_cfg)
        self.sim = GridSimulator(self.trans)
        self.observation_space = spaces.Discrete(self.world.n_states)
        self.action_space = spaces.Discrete(6)
        if render_mode is not None and render_mode not in self.metadata['render_modes']:
            raise ValueError(f'render_mode: got {render_mode!r}, allowed None or ansi')
        self.render_mode = render_mode
        self.advisor_cfg = (None if advisor_tau is None
                            else AdvisorConfig(tau=advisor_tau, view=advisor_view))
        self._advisor: SimulatedAdvisor | None = None
        self._episode = 0

    def _info(self, event: int | None = None) -> dict[str, Any]:
        s = self.sim.state
        info: dict[str, Any] = {'cell': self.world.cell(s), 'in_view': bool(self.trans.in_view[s]),
                                'step': self.sim.step_count, 'episode': self._episode}
        if event is not None:
            info['goal'] = event == EVENT_GOAL
            info['collision'] = event == EVENT_COLLISION
        if self._advisor is not None:
            info['advice'] = self._advisor.advise(s, self._episode, self.sim.step_count)
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._advisor is None:
            self._episode = 0
            if self.advisor_cfg is not None:
                # The advisor's stream derives from an integer drawn from the env's generator,
                # so ``reset(seed=...)`` makes its suggestions reproducible too.
                adv_seed = int(self.np_random.integers(0, 2 ** 62))
                self._advisor = SimulatedAdvisor.build(self.trans, self.advisor_cfg, adv_seed)
        self._episode += 1
        self.sim.reset(self._episode)
        return int(self.sim.state), self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f'action: got {action!r}, allowed an integer in [0, 5]')
        outcome = self.sim.step(int(action))
        terminated = outcome.terminal
        truncated = outcome.done and not terminated
        return (int(outcome.state), outcome.reward, terminated, truncated,
                self._info(outcome.event))

    def render(self):
        if self.render_mode != 'ansi':
            return None
        x, y, z = self.world.cell(self.sim.state)
        lines = [f'episode {self._episode} step {self.sim.step_count} robot {(x, y, z)} '
                 f'goal {self.world.goal} layer z={z}']
        for yy in range(self.world.size - 1, -1, -1):
            row = []
            for xx in range(self.world.size):
                c = (xx, yy, z)
                row.append('R' if (xx, yy) == (x, y) else 'G' if c == self.world.goal else
                           'S' if c == self.world.start else
                           '#' if c in self.world.obstacles else '.')
            lines.append(''.join(row))
        return '\n'.join(lines)


def register_envs() -> None:
    """Register ``ccrl_ros/GridWorld-v0`` (world from kwargs) and the two paper worlds."""
    for env_id, kwargs in (('ccrl_ros/GridWorld-v0', {}),
                           ('ccrl_ros/GridWorld-I-v0', {'world': 'I'}),
                           ('ccrl_ros/GridWorld-II-v0', {'world': 'II'})):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point='ccrl_ros.gym_env:CcrlGridWorldEnv',
                         kwargs=kwargs)


register_envs()
__all__ = ['CcrlGridWorldEnv', 'register_envs']
