"""``ccrl demo``: the embedded default, a small real end-to-end run that prints results.

Part 1 (the engine): world I, full view, 100 sessions of each method with an expert
(τ = 0.01) and a random (τ = 1) advisor, the paper's β = 1.3: SP, HS, AR and when advice was
refused. Part 2 (the ROS system, when rclpy is installed and ``--no-ros`` is not given): the
node system of ``config/system.yaml`` runs one CCRL session with an expert advisor as separate
processes, records everything to an MCAP bag, and the session's measures are computed back
from the bag alone.
"""
from __future__ import annotations

import argparse
import importlib.util
import time

import numpy as np

from ccrl_ros.config import AdvisorConfig, LearnerConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.engine.batch import run_batch

CASES = (
    ('autonomous', 'autonomous', {}, 0.01),
    ('CCRL expert', 'ccrl', {'lam': 0.05, 'omega': 1.0}, 0.01),
    ('CCRL random, no assessment', 'ccrl', {'lam': 0.05, 'omega': float('inf')}, 1.0),
    ('CCRL random, Omega 1', 'ccrl', {'lam': 0.05, 'omega': 1.0}, 1.0),
    ('IA expert', 'ia', {'psi': 0.7}, 0.01),
    ('combined expert', 'combined', {'lam': 0.3, 'omega': 1.0, 'psi': 1.0}, 0.01),
)


def engine_part(sessions: int, seed: int) -> None:
    print(f'== Engine: world I, full view, beta 1.3, {sessions} sessions per row, seed {seed}')
    print(f'{"case":<28} {"SP %":>6} {"HS":>8} {"AR":>6} {"refused":>8} {"steps/s":>10}')
    for label, method, params, tau in CASES:
        base = SessionConfig(world='I', learner=LearnerConfig(beta=1.3),
                             advisor=AdvisorConfig(tau=tau),
                             method=MethodConfig(method=method, **params))
        cfgs = [base.replace(seed=rng.session_seed(seed, 0, i)) for i in range(sessions)]
        t0 = time.perf_counter()
        res = run_batch(cfgs)
        dt = time.perf_counter() - t0
        ok = res.reached[:, -1] & (res.steps[:, -1] == res.optimal_length)
        ar = (res.mode == 1).sum(axis=1)
        refused = int(np.sum(res.rejected_at > 0))
        print(f'{label:<28} {100 * ok.mean():6.1f} {res.helped.sum(axis=1).mean():8.1f} '
              f'{ar.mean():6.1f} {refused:>8} {res.steps.sum() / dt:10.3g}')


def ros_part(args: argparse.Namespace) -> int:
    from ccrl_ros import launcher
    ns = argparse.Namespace(**{**vars(launcher.default_args()), 'out': args.out})
    print('\n== ROS 2 system: separate node processes, recorded to MCAP')
    return int(launcher.run_cli(ns) or 0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--sessions', type=int, default=100)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--no-ros', action='store_true', help='skip the ROS 2 part')
    p.add_argument('--out', default='out/demo', help='where the ROS part leaves its bag')


def run_cli(args: argparse.Namespace) -> int:
    engine_part(args.sessions, args.seed)
    if args.no_ros:
        return 0
    if importlib.util.find_spec('rclpy') is None:
        print('\n(rclpy is not installed: the ROS 2 part is skipped)')
        return 0
    try:
        import ccrl_ros.launcher  # noqa: F401
    except ModuleNotFoundError:
        print('\n(this build has no ROS 2 launcher yet: the ROS 2 part is skipped)')
        return 0
    return ros_part(args)
