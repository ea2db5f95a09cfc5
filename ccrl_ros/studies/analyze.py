"""``ccrl analyze``: :mod:`ccrl_ros.analysis.bag_report`, plus what suits each advisor.

The bag analysis (measures, plots, audit, the advisors' skill and human side) is
``analysis.bag_report``; this command adds, per advisor with answers to fit, the search of
:mod:`ccrl_ros.studies.advisor_match` (the engine), into ``measures.json`` and the report.
``--match-sessions 0`` skips it; the defaults take 15-40 s per advisor on two loaded cores.
"""
from __future__ import annotations

import argparse
import functools

from ccrl_ros.analysis import bag_report
from ccrl_ros.engine.batch import ENGINES
from ccrl_ros.studies.advisor_match import MODELS, MatchOptions, match_section


def add_arguments(p: argparse.ArgumentParser) -> None:
    bag_report.add_arguments(p)
    d = MatchOptions()
    g = p.add_argument_group('what suits each advisor (the engine, ccrl_ros.studies)')
    g.add_argument('--match-sessions', type=int, default=d.sessions, metavar='N',
                   help='sessions per combination of the grid and skill point in the first '
                   f'stage (default {d.sessions}; 0 = no search)')
    g.add_argument('--match-confirm', type=int, default=d.confirm, metavar='N',
                   help='sessions per finalist and skill point in the second stage (default '
                   f'{d.confirm})')
    g.add_argument('--match-finalists', type=int, default=d.finalists, metavar='N',
                   help=f'finalists by Score (default {d.finalists})')
    g.add_argument('--match-seed', type=int, default=d.seed, metavar='S',
                   help=f'base seed of the engine sessions (default {d.seed})')
    g.add_argument('--match-model', choices=MODELS, default=d.model,
                   help='simulate the advisor as softmax at the estimated tau (default) or '
                   'as its best-fitting model')
    g.add_argument('--match-grid', default=d.grid, metavar='SWEEP.yaml',
                   help='a sweep file whose lam, omega, psi lists make the grid (default: '
                   'config/sweeps/paper.yaml)')
    g.add_argument('--match-engine', choices=ENGINES, default=d.engine,
                   help=f'the engine of the search (default {d.engine}; fast: '
                   'docs/performance.md)')


def options(args: argparse.Namespace) -> MatchOptions:
    return MatchOptions(sessions=args.match_sessions, confirm=args.match_confirm,
                        finalists=args.match_finalists, seed=args.match_seed, w1=args.w1,
                        model=args.match_model, grid=args.match_grid,
                        engine=args.match_engine)


def run_cli(args: argparse.Namespace) -> int:
    opts = options(args)
    hook = functools.partial(match_section, options=opts) if opts.sessions else None
    return bag_report.run_cli(args, match=hook)
