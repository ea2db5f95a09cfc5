"""Calibrate the generated world layouts against the paper's autonomous baseline.

The paper publishes neither layout, only their obstacle counts (60, 100), shortest paths (13,
16) and the autonomous learner's success at its best beta (SP 63 % at beta = 1.3 in world I,
37 % at beta = 0.7 in world II). For generator seeds 0, 1, 2, ... we generate a layout
(:func:`ccrl_ros.core.worldgen.generate_layout`), run ``sessions`` autonomous sessions at the
paper's beta, and keep the first layout whose SP lies within ``tolerance`` points of the
paper's. ``sessions`` defaults to 2000 rather than the paper's 500: SP differs a lot between
layouts, and picking the first of many candidates that happens to land near the target on 500
sessions (standard error about 2 points) would favour lucky estimates. The world file records
the seed, the candidates tried and the measured SP.

    python -m ccrl_ros.cli.calibrate I --out config/worlds/world_I.yaml
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from ccrl_ros.config import LearnerConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.core.world import GridWorld
from ccrl_ros.core.worldgen import generate_layout
from ccrl_ros.engine.batch import WorldCache, run_batch
from ccrl_ros.paper import WORLDS

PAPER: dict[str, dict[str, Any]] = {name: asdict(w) for name, w in WORLDS.items()}


class _FixedWorldCache(WorldCache):
    """A cache that serves one in-memory world under its name."""

    def __init__(self, world: GridWorld) -> None:
        super().__init__()
        self._worlds[world.name] = world


def autonomous_sp(world: GridWorld, beta: float, sessions: int, seed: int = 0,
                  engine: str = 'numba') -> float:
    """SP (%) of the autonomous learner over ``sessions`` sessions in ``world``."""
    base = SessionConfig(world=world.name, learner=LearnerConfig(beta=beta),
                         method=MethodConfig(method='autonomous'))
    cfgs = [base.replace(seed=rng.session_seed(seed, 0, i)) for i in range(sessions)]
    res = run_batch(cfgs, engine=engine, cache=_FixedWorldCache(world))
    last = res.steps[:, -1]
    return 100.0 * float(np.mean(res.reached[:, -1] & (last == res.optimal_length)))


def calibrate(name: str, sessions: int = 4000, tolerance: float = 2.0, max_seeds: int = 60,
              engine: str = 'numba', log=print) -> tuple[GridWorld, dict[str, Any]]:
    spec = PAPER[name]
    tried = []
    for seed in range(max_seeds):
        world = generate_layout(seed, spec['obstacles'], spec['path_length'], name=name)
        sp = autonomous_sp(world, spec['beta'], sessions, engine=engine)
        tried.append({'seed': seed, 'sp': round(sp, 2)})
        log(f'world {name} generator seed {seed}: autonomous SP {sp:.1f} % '
            f'(paper {spec["sp"]:.0f} %)')
        if abs(sp - spec['sp']) <= tolerance:
            calib = {'target_sp': spec['sp'], 'measured_sp': round(sp, 2),
                     'beta': spec['beta'], 'sessions': sessions, 'tolerance': tolerance,
                     'session_seeds': 'ccrl_ros.core.rng.session_seed(0, 0, i)',
                     'candidates': tried,
                     'rules': 'EnvConfig and LearnerConfig defaults (collision restart, '
                              'wall stay, alpha 1, gamma 0.9)'}
            return world, calib
    raise RuntimeError(f'no layout of world {name} within {tolerance} points in '
                       f'{max_seeds} seeds')


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.engine.calibrate is now '
                     'python -m ccrl_ros.cli.calibrate')
