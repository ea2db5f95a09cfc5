"""``ccrl run``: one learning session (or a few seeds of it); the work is engine/single.py's."""
from __future__ import annotations

import argparse

NAME = 'run'
HELP = 'run one learning session and print its measures'


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ccrl_ros.engine.batch import ENGINES
    from ccrl_ros.engine.single import FLAGS
    p.add_argument('--config', help='YAML file of SessionConfig fields')
    for flag, _section, _name in FLAGS:
        kind = {'episodes': int, 'seed': int, 'k': int, 'lam': float, 'psi': float,
                'tau': float, 'alpha': float, 'gamma': float, 'beta': float}.get(flag, str)
        p.add_argument('--' + flag, type=kind, default=None)
    p.add_argument('--seeds', type=int, default=1,
                   help='run this many sessions, seeds seed .. seed+N-1 (1 to 10^7, run and '
                   'printed in batches)')
    p.add_argument('--engine', choices=ENGINES, default='numba')


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.engine.single import FLAGS, config_from_flags, run_sessions
    cfg = config_from_flags(args.config, {flag: getattr(args, flag) for flag, _s, _n in FLAGS})
    return run_sessions(cfg, args.seeds, args.engine)
