"""``ccrl audit BAG``: the verb; the audit is analysis/runs/audit.py's."""
from __future__ import annotations

import argparse
import sys

NAME = 'audit'
HELP = 'check a recorded run against the algorithm'


def _at_least_one(text: str) -> int:
    """``--max``: a whole number of departures, at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'got {text!r}, allowed an integer >= 1')
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ccrl_ros.analysis.runs.audit_result import EXIT_CODES
    p.epilog = EXIT_CODES
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument('bag', help='rosbag2 folder (or its .mcap) recorded by ccrl launch')
    p.add_argument('--world', help='check the transitions against this world (name or file) '
                   'instead of the world recorded in the bag')
    p.add_argument('--namespace', help='the run to audit in a bag of several (e.g. /robot_1)')
    p.add_argument('--all', action='store_true', help='list every departure, not the first')
    p.add_argument('--max', type=_at_least_one, default=20, metavar='N',
                   help='with --all: at most this many (default 20)')
    p.add_argument('--quiet', action='store_true', help='print only the verdict line')


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.analysis.runs.audit import audit
    result = audit(args.bag, world=args.world, namespace=args.namespace,
                   limit=args.max if args.all else 1)
    for w in result.warnings:
        print(f'ccrl audit: warning: {w}', file=sys.stderr)
    text = result.summary() if args.quiet else result.report()
    if args.quiet:
        print(text)
    else:
        lines = text.split('\n')
        print('\n'.join(ln for ln in lines if not ln.startswith('  warning: ')))
    return result.exit_code
