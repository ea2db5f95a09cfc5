"""The 3-D grid world of the paper (III.D), loaded from a world file and compiled once.

A world is a ``size`` x ``size`` x ``size`` grid (10 in the paper) with obstacle cells, a start
cell and a goal cell. The robot occupies one free cell; the state is its cell. Six moves:

    0 +x (forward)   1 -x (backward)   2 +y (left)   3 -y (right)   4 +z (up)   5 -z (down)

A move into a free cell is a plain step (reward ``reward_step``, -0.1). A move into the goal
ends the episode (``reward_goal``, +1.5). A move into an obstacle is a collision
(``reward_collision``, -1.0): with ``collision: restart`` (default) the robot is put back on
the start cell and the episode goes on; with ``terminate`` the episode ends. A move off the
grid leaves the robot where it is (``wall: stay``, a plain step) or counts as a collision
(``wall: collide``). An episode also ends after ``max_steps`` steps.

States are numbered ``(x * size + y) * size + z``. ``compile`` turns a world and its rules into
transition arrays ``next_state[s, a]``, ``reward[s, a]`` and ``event[s, a]`` (see ``EVENT_*``),
which the reference loop, the numba kernels and the simulator node all use, so the dynamics
exist in exactly one place.

World file (YAML) keys: ``name``, ``size``, ``start``, ``goal``, ``obstacles`` (list of
``[x, y, z]``), ``optimal_length`` (BFS shortest path, checked on load), ``field_of_view``
(``{min: [x, y, z], max: [x, y, z]}``, an inclusive axis-aligned box where a remote advisor
can see the robot), ``generator`` (how the layout was made) and ``calibration`` (free-form
mappings). Each is a declared field (:func:`world_fields`, its range following ``size``),
read by :mod:`ccrl_ros.fields`; :meth:`GridWorld.from_mapping` adds the rules between them
(start and goal differ and are free, each obstacle once, min <= max, the goal reachable).
"""
from __future__ import annotations

import dataclasses
import math
import os
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from ccrl_ros.config import EnvConfig, paper_beta
from ccrl_ros.errors import WorldError, short_repr
from ccrl_ros.fields import (Field, check_fields, check_keys, check_value, count, int_list,
                             items, mapping, text)
from ccrl_ros.resources import config_path
from ccrl_ros.yaml_input import read_yaml

N_ACTIONS = 6
MOVES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                 dtype=np.int64)
ACTION_NAMES = ('forward', 'backward', 'left', 'right', 'up', 'down')

EVENT_STEP = 0
"""A plain step into a free cell (or staying put at a wall)."""
EVENT_GOAL = 1
"""The move reached the goal: the episode ends."""
EVENT_COLLISION = 2
"""The move hit an obstacle (or a wall with ``wall: collide``)."""


@dataclass(frozen=True)
class Transitions:
    """A world compiled under a set of rules: arrays indexed [state, action]."""

    next_state: np.ndarray
    """int64 [S, 6]: the state after the move (the start after a restart collision)."""
    reward: np.ndarray
    """float64 [S, 6]: the reward of the move."""
    event: np.ndarray
    """int64 [S, 6]: EVENT_STEP, EVENT_GOAL or EVENT_COLLISION."""
    terminal: np.ndarray
    """bool [S, 6]: the move ends the episode (goal, or collision with terminate)."""
    no_bootstrap: np.ndarray
    """bool [S, 6]: the backup of the move is its reward alone: the terminal moves, and the
    collisions with ``collision_update: terminal``."""
    in_view: np.ndarray
    """bool [S]: the cell lies inside the field of view."""
    start: int
    """Start state index."""
    goal: int
    """Goal state index."""
    max_steps: int
    """Step limit per episode."""


MAX_SIZE = 64
"""Most cells along an axis (64^3 = 262,144 states; the paper's worlds have 10)."""
WORLD_KEYS = ('name', 'size', 'start', 'goal', 'obstacles', 'optimal_length', 'field_of_view',
              'generator', 'calibration')
"""The keys of a world file, in the order it is written."""
REQUIRED_KEYS = ('size', 'start', 'goal', 'obstacles', 'optimal_length', 'field_of_view')
FOV_KEYS = ('min', 'max')
SIZE = count('Cells along each axis of the cubic grid (the paper: 10).', 2, MAX_SIZE)


def world_fields(size: int) -> dict[str, Field]:
    """The fields of a world file whose grid has ``size`` cells along each axis (a cell's
    coordinates lie in [0, size - 1]): the one declaration :meth:`GridWorld.from_mapping`
    checks a world file with (:mod:`ccrl_ros.fields`)."""
    cell = int_list('A cell [x, y, z] of the grid.', 3, 0, size - 1)
    return {
        'name': text("The world's name (default: the file's name without .yaml)."),
        'size': SIZE,
        'start': dataclasses.replace(cell, doc="The robot's start cell [x, y, z]."),
        'goal': dataclasses.replace(cell, doc='The goal cell [x, y, z] (not the start).'),
        'obstacles': items('The obstacle cells, each [x, y, z], each once (not the start or '
                           'the goal).', cell),
        'optimal_length': count('The moves of a shortest path from start to goal (checked '
                                'by BFS on load).', 1, size ** 3),
        'field_of_view': mapping('The box {min: [x, y, z], max: [x, y, z]} (inclusive) in which '
                                 'a remote advisor sees the robot (the limited view).'),
        'generator': mapping('How the layout was made (free-form; core/worldgen.py).'),
        'calibration': mapping('How the world was calibrated against the paper '
                               '(free-form; engine/calibrate.py).'),
    }


def fov_fields(spec: Mapping[str, Field]) -> dict[str, Field]:
    """The fields of ``field_of_view``: its lowest and highest corner cells."""
    return {'min': dataclasses.replace(spec['start'], doc="The box's lowest corner cell."),
            'max': dataclasses.replace(spec['start'], doc="The box's highest corner cell.")}


def _obstacles(cells: list[list[int]], start: tuple[int, ...], goal: tuple[int, ...],
               source: str) -> set[tuple[int, int, int]]:
    """The obstacle set: each cell once, neither the start nor the goal."""
    out: set[tuple[int, int, int]] = set()
    for i, value in enumerate(cells):
        c = (value[0], value[1], value[2])
        if c in out:
            raise WorldError(f'obstacles[{i}]', f'cell {list(c)} is listed twice', source)
        if c == start:
            raise WorldError(f'obstacles[{i}]', 'the start cell must be free', source)
        if c == goal:
            raise WorldError(f'obstacles[{i}]', 'the goal cell must be free', source)
        out.add(c)
    return out


@dataclass(frozen=True)
class GridWorld:
    """A validated world layout. Build with :func:`load_world` or :meth:`from_mapping`."""

    name: str
    size: int
    start: tuple[int, int, int]
    goal: tuple[int, int, int]
    obstacles: frozenset
    optimal_length: int
    fov_min: tuple[int, int, int]
    fov_max: tuple[int, int, int]
    generator: Mapping[str, Any] = field(default_factory=dict)
    source: str = ''

    @property
    def n_states(self) -> int:
        return self.size ** 3

    def index(self, cell: Iterable[int]) -> int:
        x, y, z = (int(c) for c in cell)
        return (x * self.size + y) * self.size + z

    def cell(self, state: int) -> tuple[int, int, int]:
        z = state % self.size
        y = (state // self.size) % self.size
        x = state // (self.size * self.size)
        return (x, y, z)

    def inside(self, cell: Iterable[int]) -> bool:
        return all(0 <= int(c) < self.size for c in cell)

    def in_view(self, cell: Iterable[int], scale: float = 1.0) -> bool:
        lo_box, hi_box = self.view_box(scale)
        return all(lo <= int(c) <= hi for c, lo, hi in zip(cell, lo_box, hi_box))

    def view_box(self, scale: float = 1.0) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The field-of-view box at ``EnvConfig.fov_scale``: each face's distance from the goal
        cell times ``scale``, rounded half away from zero, clipped to the grid."""
        if scale == 1.0:
            return self.fov_min, self.fov_max

        def moved(face: int, goal: int) -> int:
            d = (face - goal) * scale
            step = int(math.floor(abs(d) + 0.5))
            return min(self.size - 1, max(0, goal + (step if d >= 0 else -step)))
        return (tuple(moved(f, g) for f, g in zip(self.fov_min, self.goal)),
                tuple(moved(f, g) for f, g in zip(self.fov_max, self.goal)))

    @classmethod
    def from_mapping(cls, data: Any, source: str = '', check_optimal: bool = True
                     ) -> 'GridWorld':
        """Validate a world mapping (its fields: :func:`world_fields`); raise WorldError
        naming the first bad field and its allowed range, or the rule a layout breaks."""
        given = check_keys(data, WORLD_KEYS, 'world', source, error=WorldError)
        for key in REQUIRED_KEYS:
            if key not in given:
                raise WorldError(key, 'missing: a world file gives ' + ', '.join(REQUIRED_KEYS),
                                 source)
        if given.get('generator') is None:
            given['generator'] = {}  # written empty
        size = check_value('size', given['size'], SIZE, source, WorldError)
        spec = world_fields(size)
        v = check_fields(given, spec, 'world', source, error=WorldError)
        view = check_fields(v['field_of_view'], fov_fields(spec), 'field_of_view', source,
                            'field_of_view.', tuple(FOV_KEYS), WorldError)
        start, goal = tuple(v['start']), tuple(v['goal'])
        fov_min, fov_max = tuple(view['min']), tuple(view['max'])
        if start == goal:
            raise WorldError('goal', 'must differ from start', source)
        obstacles = _obstacles(v['obstacles'], start, goal, source)
        if any(lo > hi for lo, hi in zip(fov_min, fov_max)):
            raise WorldError('field_of_view', f'min {list(fov_min)} exceeds max {list(fov_max)}'
                             ' on some axis', source)
        name = v.get('name', os.path.splitext(os.path.basename(source))[0] or 'world')
        world = cls(name=name, size=size, start=start, goal=goal,
                    obstacles=frozenset(obstacles), optimal_length=v['optimal_length'],
                    fov_min=fov_min, fov_max=fov_max,
                    generator=dict(v['generator']), source=source)
        dist = world.shortest_path_length()
        if dist is None:
            raise WorldError('goal', 'is not reachable from the start', source)
        if check_optimal and dist != world.optimal_length:
            raise WorldError('optimal_length', f'is {world.optimal_length} but the shortest '
                             f'path (BFS) is {dist}', source)
        return world

    def to_mapping(self) -> dict[str, Any]:
        return {
            'name': self.name, 'size': self.size, 'start': list(self.start),
            'goal': list(self.goal), 'optimal_length': self.optimal_length,
            'field_of_view': {'min': list(self.fov_min), 'max': list(self.fov_max)},
            'obstacles': [list(c) for c in sorted(self.obstacles)],
            'generator': dict(self.generator),
        }

    def distances_to_goal(self) -> np.ndarray:
        """BFS distance (in moves) from every free cell to the goal; -1 where unreachable."""
        dist = np.full(self.n_states, -1, dtype=np.int64)
        dist[self.index(self.goal)] = 0
        queue = deque([self.goal])
        while queue:
            c = queue.popleft()
            d = dist[self.index(c)]
            for m in MOVES:
                n = (c[0] + int(m[0]), c[1] + int(m[1]), c[2] + int(m[2]))
                if self.inside(n) and n not in self.obstacles and dist[self.index(n)] < 0:
                    dist[self.index(n)] = d + 1
                    queue.append(n)
        return dist

    def shortest_path_length(self) -> int | None:
        d = int(self.distances_to_goal()[self.index(self.start)])
        return None if d < 0 else d

    def compile(self, env: EnvConfig) -> Transitions:
        """Transition arrays for these rules (see the module docstring)."""
        n = self.n_states
        next_state = np.zeros((n, N_ACTIONS), dtype=np.int64)
        reward = np.zeros((n, N_ACTIONS), dtype=np.float64)
        event = np.zeros((n, N_ACTIONS), dtype=np.int64)
        in_view = np.zeros(n, dtype=bool)
        start = self.index(self.start)
        goal = self.index(self.goal)
        box_lo, box_hi = self.view_box(env.fov_scale)
        for s in range(n):
            c = self.cell(s)
            in_view[s] = all(lo <= v <= hi for v, lo, hi in zip(c, box_lo, box_hi))
            for a in range(N_ACTIONS):
                t = (c[0] + int(MOVES[a, 0]), c[1] + int(MOVES[a, 1]), c[2] + int(MOVES[a, 2]))
                collides = t in self.obstacles or (not self.inside(t) and env.wall == 'collide')
                if collides:
                    event[s, a] = EVENT_COLLISION
                    reward[s, a] = env.reward_collision
                    next_state[s, a] = start if env.collision == 'restart' else s
                elif not self.inside(t):
                    reward[s, a] = env.reward_step
                    next_state[s, a] = s
                elif t == self.goal:
                    event[s, a] = EVENT_GOAL
                    reward[s, a] = env.reward_goal
                    next_state[s, a] = goal
                else:
                    reward[s, a] = env.reward_step
                    next_state[s, a] = self.index(t)
        terminal = (event == EVENT_GOAL) | ((event == EVENT_COLLISION)
                                            & (env.collision == 'terminate'))
        no_bootstrap = terminal | ((event == EVENT_COLLISION)
                                   & (env.collision_update == 'terminal'))
        return Transitions(next_state=next_state, reward=reward, event=event,
                           terminal=terminal, no_bootstrap=no_bootstrap, in_view=in_view,
                           start=start, goal=goal, max_steps=env.max_steps)


def optimal_q(trans: Transitions, gamma: float, tol: float = 1e-12,
              max_iter: int = 100000) -> np.ndarray:
    """Q* by value iteration on the compiled world (the simulated advisor's knowledge).

    Q*(s, a) = r(s, a) + gamma * max_b Q*(s', b), with no bootstrap on terminal moves (and on
    collisions with ``collision_update: terminal``: ``Transitions.no_bootstrap``). The step
    limit is ignored (an infinite-horizon model of the task).
    """
    q = np.zeros(trans.reward.shape, dtype=np.float64)
    cont = (~trans.no_bootstrap).astype(np.float64)
    for _ in range(max_iter):
        v = q.max(axis=1)
        new = trans.reward + gamma * cont * v[trans.next_state]
        if np.max(np.abs(new - q)) <= tol:
            return new
        q = new
    return q


def load_world(name_or_path: str, check_optimal: bool = True) -> GridWorld:
    """Load a world by name (``I``, ``II``: the packaged files) or by file path, through the
    one YAML reader (:mod:`ccrl_ros.yaml_input`: at most 2 MiB, checked before parsing)."""
    path = name_or_path
    if os.path.sep not in name_or_path and not name_or_path.endswith(('.yaml', '.yml')):
        worlds_dir = config_path('worlds')
        path = os.path.join(worlds_dir, f'world_{name_or_path}.yaml')
        if not os.path.exists(path):
            known = sorted(f[6:-5] for f in os.listdir(worlds_dir)
                           if f.startswith('world_') and f.endswith('.yaml'))
            raise WorldError('world', f'unknown world {short_repr(name_or_path)}, allowed: '
                             + ', '.join(known) + ' or a path to a world file')
    data = read_yaml(path, 'world', error=WorldError)
    return GridWorld.from_mapping(data, source=path, check_optimal=check_optimal)


def world_beta(world: str, field: str = 'learner.beta', source: str = '') -> float:
    """The learner's beta when a session gives none: the paper's best for world I or II
    (``paper.WORLDS``; docs/choices.md). The world is loaded first, so one that cannot be read
    is named as such before its beta; a readable world of one's own has no paper beta (a
    ConfigError naming ``field``). ``ccrl run``, ``ccrl launch``, a study and the nodes use it."""
    load_world(world)
    return paper_beta(world, field, source)
