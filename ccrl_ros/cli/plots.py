"""``python -m ccrl_ros.cli.plots DIR``: the figures alone (``ccrl tables`` writes them too);
the work is analysis/sweeps/plots.py's."""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ccrl_ros.errors import CcrlError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``ccrl plots``."""
    parser.add_argument('dir', metavar='DIR', help='a sweep output directory')
    parser.add_argument('--w1', type=float, default=0.5,
                        help='weight of SP in the Score that picks the best combinations')
    parser.add_argument('--advisor-episodes', type=int, default=500, metavar='N',
                        help='advisor-alone episodes per τ for Fig. 1 (default 500)')
    parser.add_argument('--no-fig1', action='store_true', help='skip Fig. 1')


def run_cli(args: argparse.Namespace) -> int:
    """Run ``ccrl plots``; an error prints one line and returns 2."""
    from ccrl_ros.analysis.sweeps.plots import check_advisor_episodes, write_plots
    try:
        check_advisor_episodes(args.advisor_episodes)
        paths = write_plots(args.dir, args.w1, args.advisor_episodes, not args.no_fig1)
    except CcrlError as err:
        print(f'ccrl plots: error: {err}', file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``ccrl plots`` from ``argv``, on its own."""
    from ccrl_ros.analysis.sweeps import plots
    doc = plots.__doc__ or ''
    parser = argparse.ArgumentParser(prog='ccrl plots', description=doc.split('\n')[0])
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
