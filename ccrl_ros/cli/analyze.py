"""``ccrl analyze``: the verb; the bag analysis plus what suits each advisor (studies).

The bag analysis (measures, plots, audit, the advisors' skill and human side) is
``analysis.runs.bag_report``; this command adds, per advisor with answers to fit, the search of
:mod:`ccrl_ros.studies.advisor_match` (the engine), into ``measures.json`` and the report.
``--match-sessions 0`` skips it; the defaults take 15-40 s per advisor on two loaded cores.
One study folder (``ccrl study``) instead: :mod:`ccrl_ros.analysis.study.study_report`.
"""
from __future__ import annotations

import argparse
import functools
import os
import sys
from typing import TYPE_CHECKING

from ccrl_ros.errors import ConfigError

if TYPE_CHECKING:
    from ccrl_ros.analysis.runs.advisor_session import MatchHook
    from ccrl_ros.studies.advisor_match import MatchOptions

NAME = 'analyze'
HELP = 'measures, plots and a report from bags'


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ccrl_ros.engine.batch import ENGINES
    from ccrl_ros.studies.advisor_match import MODELS, MatchOptions
    add_bag_arguments(p)
    for action in p._actions:   # a study folder (ccrl study) has a default: DIR/analysis
        if action.dest == 'out':
            action.required = False
            action.help = 'output folder (created); for a study folder DIR: DIR/analysis'
        elif action.dest == 'bags':
            action.help = ('rosbag2 folders (or their .mcap files) recorded by ccrl launch, '
                           'or one study folder of ccrl study')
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
    g.add_argument('--match-engine', choices=ENGINES, default='fast',
                   help='the engine of the search (default fast; numba is the exact one: '
                   'docs/performance.md)')


def options(args: argparse.Namespace) -> MatchOptions:
    from ccrl_ros.studies.advisor_match import MatchOptions
    return MatchOptions(sessions=args.match_sessions, confirm=args.match_confirm,
                        finalists=args.match_finalists, seed=args.match_seed, w1=args.w1,
                        model=args.match_model, grid=args.match_grid,
                        engine=args.match_engine)


def _study_folder(args: argparse.Namespace) -> str:
    """The study folder ``ccrl analyze DIR`` names ('' for bags)."""
    from ccrl_ros.analysis.study.study_data import is_study_folder
    bags = getattr(args, 'bags', None) or []
    return bags[0] if len(bags) == 1 and is_study_folder(bags[0]) else ''


def run_study_cli(args: argparse.Namespace, folder: str) -> int:
    """``ccrl analyze DIR`` of a study folder (docs/study.md): study.json and report.html."""
    from ccrl_ros.analysis.study.study_report import analyze_study
    result = analyze_study(folder, args.out, w1=args.w1, audit=not args.no_audit)
    out = args.out or f'{folder.rstrip("/")}/analysis'
    for w in result.warnings:
        print(f'ccrl analyze: warning: {w}', file=sys.stderr)
    for p in result.doc['participants']:
        tau = p['tau']
        where = (f'tau {tau["value"]:.3g} [{tau["low"]:.3g}, {tau["high"]:.3g}]' if tau
                 else 'no answers to fit')
        print(f'{p["id"]}: {where}, best model {p["best_model"] or "-"}, '
              f'{len(p["sessions"])} sessions')
    for c in result.doc['conditions']:
        score = '-' if c['score'] != c['score'] else f'{c["score"]:.3f}'
        print(f'condition {c["number"]} {c["method"]}: SP {c["sp"]:.0f} %, HS {c["hs"]:.1f}, '
              f'AR {c["ar"]:.1f}, Score {score}')
    for t in result.doc['tests']:
        p = '-' if t['p'] is None else f'{t["p"]:.3g}'
        print(f'{t["test"]} on {t["measure"]}: p {p}' + (f' ({t["note"]})' if t['note']
                                                          else ''))
    print(f'report: {os.path.join(out, "report.html")}; study.json: '
          f'{os.path.join(out, "study.json")}')
    return 0


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.studies.advisor_match import match_section
    folder = _study_folder(args)
    if folder:
        return run_study_cli(args, folder)
    if not args.out:
        raise ConfigError('out', 'required for bags (--out DIR); only a study folder has a '
                          'default (DIR/analysis)')
    opts = options(args)
    hook = functools.partial(match_section, options=opts) if opts.sessions else None
    return run_bags(args, match=hook)


def add_bag_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the bag analysis (analysis/runs/bag_report.py's ``analyze``)."""
    from ccrl_ros.analysis.runs.bag_report import GROUPS
    p.add_argument('bags', nargs='+', metavar='BAG',
                   help='rosbag2 folders (or their .mcap files) recorded by ccrl launch')
    p.add_argument('--out', required=True, help='output folder (created)')
    p.add_argument('--namespace', help='the run to read in bags of several (e.g. /robot_1)')
    p.add_argument('--w1', type=float, default=0.5,
                   help='weight of SP in the Score of eq. 8 (W2 = 1 - W1; default 0.5)')
    p.add_argument('--group', choices=GROUPS, default='all',
                   help='Score normalisation: over all runs given (default), or per world, '
                   "view and tau as in the paper's tables")
    p.add_argument('--no-audit', action='store_true', help='skip the audit of each run')


def run_bags(args: argparse.Namespace, match: MatchHook | None = None) -> int:
    """``ccrl analyze BAG...``: analyse the bags, print each run's measures and the report."""
    import math
    import warnings as _warnings

    from ccrl_ros.analysis.runs.advisor_session import advisor_lines
    from ccrl_ros.analysis.runs.bag_report import analyze, distinct_bags
    for note in distinct_bags(args.bags)[1]:
        print(f'ccrl analyze: warning: {note}', file=sys.stderr)
    with _warnings.catch_warnings():
        _warnings.simplefilter('ignore')   # bag warnings are printed below, once
        analyses, comparison = analyze(args.bags, args.out, namespace=args.namespace,
                                       w1=args.w1, group=args.group,
                                       audit=not args.no_audit, match=match)
    for a in analyses:
        for w in a.run.warnings:
            print(f'ccrl analyze: warning: {w}', file=sys.stderr)
        m = a.measures
        gl = m['greedy_length']
        print(f'{a.run.label}: {m["episodes"]} episodes, AR {m["ar"]}, HS {m["hs"]}, SP '
              f'{"yes" if m["sp"] else "no"} ({m["sp_definition"]}), final greedy path '
              f'{gl if gl > 0 else "does not reach the goal"} (optimal {m["optimal_length"]})'
              + (f' (by advisor: {"/".join(str(h) for h in m["hs_by_advisor"])})'
                 if len(m['hs_by_advisor']) > 1 else '')
              + (f', audit: {m["audit"]}' if 'audit' in m else '') + f' -> {a.out_dir}')
        for line in advisor_lines(a.advisors):
            print(f'  {line}')
    if comparison is not None:
        for _, r in comparison.iterrows():
            score = '—' if math.isnan(r['score']) else f'{r["score"]:.3f}'
            print(f'  {r["method"]} {r["parameters"]}: {int(r["sessions"])} session(s), '
                  f'SP {r["sp"]:.0f} %, HS {r["hs"]:.1f}, Score {score}')
    print(f'report: {os.path.join(args.out, "report.html")}')
    return 0
