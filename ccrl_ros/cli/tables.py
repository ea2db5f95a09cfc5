"""``ccrl tables DIR``: the verb; the tables and plots are analysis/sweeps/tables.py's."""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ccrl_ros.errors import CcrlError

NAME = 'tables'
HELP = 'tables and plots from a sweep directory'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``ccrl tables`` (tables.md, combinations.csv and the plots)."""
    from ccrl_ros.analysis.sweeps.stats import ALPHA
    parser.add_argument('dir', metavar='DIR', help='a sweep output directory')
    parser.add_argument('--w1', type=float, default=0.5,
                        help='weight of SP in the Score (eq. 8); W2 = 1 - W1 (default 0.5)')
    parser.add_argument('--alpha', type=float, default=ALPHA,
                        help='significance level of ANOVA and Tukey HSD (default 0.05)')
    parser.add_argument('--no-plots', action='store_true',
                        help='write tables.md and combinations.csv only')
    parser.add_argument('--advisor-episodes', type=int, default=500, metavar='N',
                        help='advisor-alone episodes per τ for Fig. 1 (default 500)')


def run_cli(args: argparse.Namespace) -> int:
    """Run ``ccrl tables``; an error prints one line and returns 2."""
    from ccrl_ros.analysis.sweeps.tables import write_report
    try:
        paths = write_report(args.dir, args.w1, args.alpha, not args.no_plots,
                             args.advisor_episodes)
    except CcrlError as err:
        print(f'ccrl tables: error: {err}', file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``ccrl tables`` from ``argv``, on its own."""
    from ccrl_ros.analysis.sweeps import tables
    doc = tables.__doc__ or ''
    parser = argparse.ArgumentParser(prog='ccrl tables', description=doc.split('\n')[0])
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))
