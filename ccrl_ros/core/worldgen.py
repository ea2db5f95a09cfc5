"""Seeded generation of grid-world layouts with a given obstacle count and shortest path.

The paper does not publish its layouts (only Fig. 2, a picture of world I). We generate them:
from a generator seed, draw a start and a goal whose Manhattan distance has the parity of the
wanted path length and is at most that length, then scatter the obstacles uniformly over the
other cells; keep the layout if the BFS shortest path has exactly the wanted length.

The field of view is an axis-aligned box around the goal that covers the goal end of the
optimal path and leaves the start end outside it, like a camera watching the goal area: as in
the paper's limited-view case, advice is available for only part of the way.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ccrl_ros.core.world import GridWorld


def _fov_box(start: tuple[int, int, int], goal: tuple[int, int, int], size: int,
             fraction: float) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """A box containing the goal and reaching ``fraction`` of the way back towards the start
    on every axis (at least one cell beyond the goal where the grid allows)."""
    lo: list[int] = []
    hi: list[int] = []
    for s, g in zip(start, goal):
        reach = int(round(abs(s - g) * fraction))
        if s >= g:
            lo.append(max(0, g - 1))
            hi.append(min(size - 1, g + max(reach, 1)))
        else:
            lo.append(max(0, g - max(reach, 1)))
            hi.append(min(size - 1, g + 1))
    return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])


def generate_layout(seed: int, n_obstacles: int, path_length: int, size: int = 10,
                    name: str = 'world', fov_fraction: float = 0.5,
                    max_tries: int = 100000) -> GridWorld:
    """The first layout from ``seed`` with ``n_obstacles`` and BFS shortest path
    ``path_length`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    cells = [(x, y, z) for x in range(size) for y in range(size) for z in range(size)]
    for attempt in range(max_tries):
        start = cells[int(rng.integers(len(cells)))]
        goal = cells[int(rng.integers(len(cells)))]
        manhattan = sum(abs(a - b) for a, b in zip(start, goal))
        if manhattan > path_length or manhattan < path_length - 4 \
                or (path_length - manhattan) % 2:
            continue
        free = [c for c in cells if c != start and c != goal]
        pick = rng.choice(len(free), size=n_obstacles, replace=False)
        obstacles = frozenset(free[int(i)] for i in pick)
        fov_min, fov_max = _fov_box(start, goal, size, fov_fraction)
        generator: dict[str, Any] = {'seed': int(seed), 'attempt': attempt,
                                     'n_obstacles': n_obstacles, 'path_length': path_length,
                                     'fov_fraction': fov_fraction,
                                     'method': 'ccrl_ros.core.worldgen.generate_layout'}
        world = GridWorld(name=name, size=size, start=start, goal=goal, obstacles=obstacles,
                          optimal_length=path_length, fov_min=fov_min, fov_max=fov_max,
                          generator=generator)
        if world.shortest_path_length() == path_length:
            return world
    raise RuntimeError(f'no layout with path {path_length} after {max_tries} tries')
