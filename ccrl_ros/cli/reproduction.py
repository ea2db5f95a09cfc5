"""``ccrl reproduction DIR``: the verb; the report is studies/reproduction.py's."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from ccrl_ros.errors import CcrlError, ConfigError

NAME = 'reproduction'
HELP = 'docs/reproduction.md from a sweep of config/sweeps/reproduction.yaml'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the reproduction report."""
    from ccrl_ros.analysis.sweeps.stats import ALPHA
    parser.add_argument('dir', metavar='DIR', help='the output directory of `ccrl sweep '
                        'config/sweeps/reproduction.yaml`')
    parser.add_argument('--out', metavar='FILE', default=None,
                        help='the report (default DIR/reproduction.md)')
    parser.add_argument('--figures', metavar='DIR', default=None,
                        help='where the PNGs go (default: figures/ beside --out)')
    parser.add_argument('--run-extras', action='store_true',
                        help='run the missing extra sweeps into DIR/extras first')
    parser.add_argument('--force-extras', action='store_true',
                        help='with --run-extras: run every extra sweep again')
    parser.add_argument('--engine', default=None, help='engine of the extra sweeps (default: '
                        "the main sweep's)")
    parser.add_argument('--w1', type=float, default=0.5, help='weight of SP in the Score')
    parser.add_argument('--alpha', type=float, default=ALPHA, help='significance level')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')


def _command(args: argparse.Namespace) -> str:
    from ccrl_ros.analysis.sweeps.stats import ALPHA
    parts = ['ccrl reproduction', args.dir]
    if args.run_extras:
        parts.append('--run-extras')
    if args.force_extras:
        parts.append('--force-extras')
    if args.engine:
        parts += ['--engine', args.engine]
    if args.out:
        parts += ['--out', args.out]
    if args.figures:
        parts += ['--figures', args.figures]
    if args.w1 != 0.5:
        parts += ['--w1', f'{args.w1:g}']
    if args.alpha != ALPHA:
        parts += ['--alpha', f'{args.alpha:g}']
    return ' '.join(parts)


def run_cli(args: argparse.Namespace) -> int:
    """Write the report; an error prints one line and returns 2."""
    from ccrl_ros.analysis.sweeps import measures
    from ccrl_ros.analysis.sweeps.reproduction import build_report
    from ccrl_ros.studies.reproduction import run_extras
    out = args.out or os.path.join(args.dir, 'reproduction.md')
    figures = args.figures or os.path.join(os.path.dirname(os.path.abspath(out)), 'figures')
    try:
        if not 0.0 < args.alpha < 1.0:
            raise ConfigError('alpha', f'got {args.alpha!r}, allowed a number in (0, 1)')
        measures.check_weight(args.w1)
        if args.run_extras:
            run_extras(args.dir, args.engine, args.force_extras, progress=not args.quiet)
        path = build_report(args.dir, out, figures, args.w1, args.alpha, _command(args))
    except CcrlError as err:
        print(f'reproduction: error: {err}', file=sys.stderr)
        return 2
    print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``ccrl reproduction`` from ``argv``, on its own."""
    parser = argparse.ArgumentParser(prog='ccrl reproduction', description=HELP)
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))
