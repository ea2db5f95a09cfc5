"""``ccrl bag-repair BAG...``: the verb; the repair is bag/salvage.py's ``repair_bag``."""
from __future__ import annotations

import argparse
from pathlib import Path

NAME = 'bag-repair'
HELP = ('repair a bag whose recorder was killed, or that is damaged or whose index disagrees '
        'with its data')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bags', nargs='+', type=Path, help='bag folders to repair')
    parser.add_argument('--discard-damaged', action='store_true',
                        help='delete the damaged .mcap instead of keeping NAME.mcap.damaged')


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.bag.salvage import repair_bag
    for bag in args.bags:
        report = repair_bag(bag, keep_damaged=not args.discard_damaged)
        if report.complete:
            print(f'{bag}: complete, nothing to repair ({report.messages} messages)')
        else:
            print(f'{bag}: repaired: {report.summary()}')
    return 0
