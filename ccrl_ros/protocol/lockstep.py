"""``action`` and ``observation`` (msg_docs/action.md, observation.md): their layouts."""
from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

from ccrl_ros.core.world import EVENT_COLLISION, EVENT_GOAL, EVENT_STEP


# --- action and observation (msg_docs/action.md, observation.md) --------------------------

RESET = -1
"""The move of an ``action`` that resets the world for a new episode."""
ACTION_FIELDS = ('episode', 'step', 'move')
OBSERVATION_FIELDS = ('episode', 'step', 'x', 'y', 'z', 'reward', 'event', 'terminal', 'done')
EVENTS = (EVENT_STEP, EVENT_GOAL, EVENT_COLLISION)


class Action(NamedTuple):
    """One ``action``: move ``move`` as step ``step`` of ``episode`` (RESET: the reset)."""

    episode: int
    step: int
    move: int

    @classmethod
    def of(cls, data: Sequence[Any]) -> Action:
        """The action of an array's three values (an Action is returned as it is)."""
        return data if isinstance(data, Action) else cls(*(int(v) for v in data))

    @property
    def is_reset(self) -> bool:
        return self.move == RESET


def action_data(episode: int, step: int, move: int) -> list[int]:
    """The ``data`` of an action message."""
    return [episode, step, move]


def decode_action(data: Sequence[Any]) -> Action | None:
    """The action of an array (None if it does not hold the three values)."""
    return Action.of(data) if len(data) == len(ACTION_FIELDS) else None


class Observation(NamedTuple):
    """One ``observation``: the values as sent (floats); equal to the plain tuple of them."""

    episode: float
    step: float
    x: float
    y: float
    z: float
    reward: float
    event: float
    terminal: float
    done: float

    @classmethod
    def of(cls, data: Sequence[Any]) -> Observation:
        """The observation of an array's nine values (an Observation is returned as it is)."""
        return data if isinstance(data, Observation) else cls(*(float(v) for v in data))

    @property
    def cell(self) -> tuple[int, int, int]:
        return (int(self.x), int(self.y), int(self.z))

    @property
    def ended(self) -> bool:
        """Whether the move this answers ended the episode (``done``)."""
        return self.done != 0.0

    @property
    def is_terminal(self) -> bool:
        return self.terminal != 0.0

    def describe(self) -> str:
        return (f'cell [{self.x:g}, {self.y:g}, {self.z:g}], step {self.step:g}, reward '
                f'{self.reward!r}, event {self.event:g}, terminal {self.terminal:g}, done '
                f'{self.done:g}')


def observation(episode: int, step: int, cell: Sequence[int], reward: float = 0.0,
                event: int = EVENT_STEP, terminal: bool = False, done: bool = False
                ) -> Observation:
    """The observation of ``cell`` at ``step`` (defaults: the reset's, the start cell)."""
    return Observation(float(episode), float(step), float(cell[0]), float(cell[1]),
                       float(cell[2]), float(reward), float(event), float(terminal),
                       float(done))


def write_observation(data: Any, episode: int, step: int, cell: Sequence[int],
                      reward: float = 0.0, event: int = EVENT_STEP, terminal: bool = False,
                      done: bool = False) -> None:
    """Write an observation into a message's ``data`` of nine values in place (the simulator
    reuses one message: no allocation per step)."""
    data[0], data[1] = float(episode), float(step)
    data[2], data[3], data[4] = float(cell[0]), float(cell[1]), float(cell[2])
    data[5], data[6], data[7], data[8] = (float(reward), float(event), float(terminal),
                                          float(done))


def decode_observation(data: Sequence[Any]) -> Observation | None:
    """The observation of an array (None if it does not hold the nine values)."""
    return Observation.of(data) if len(data) == len(OBSERVATION_FIELDS) else None


def observation_problem(data: Sequence[Any], size: int) -> str:
    """Why an observation array is malformed for a grid of ``size`` ('' if it is not)."""
    if len(data) != len(OBSERVATION_FIELDS):
        return f'expected {len(OBSERVATION_FIELDS)} values, got {len(data)}'
    values = [float(v) for v in data]
    for name, v in zip(OBSERVATION_FIELDS, values):
        if not math.isfinite(v):
            return f'{name} is {v!r}'
        if name != 'reward' and v != int(v):
            return f'{name} is {v!r}, expected an integer'
    obs = Observation(*values)
    if obs.episode < 1 or obs.step < 0:
        return f'episode {obs.episode:g}, step {obs.step:g}'
    if not all(0 <= c < size for c in (obs.x, obs.y, obs.z)):
        return f'cell [{obs.x:g}, {obs.y:g}, {obs.z:g}] outside the grid [0, {size - 1}]^3'
    if obs.event not in EVENTS:
        return f'unknown event {obs.event:g}'
    if obs.terminal not in (0.0, 1.0) or obs.done not in (0.0, 1.0):
        return 'terminal and done must be 0 or 1'
    return ''


__all__ = ['RESET', 'ACTION_FIELDS', 'OBSERVATION_FIELDS', 'EVENTS', 'Action', 'action_data',
           'decode_action', 'Observation', 'observation', 'write_observation',
           'decode_observation', 'observation_problem']
