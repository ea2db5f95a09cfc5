"""The ``ccrl`` command line: one entry point, one verb per file (as rosbag2's ``ros2bag/verb/``).

Each verb is a module of this package, ``cli/<verb>.py``, with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run_cli(args) -> int``: the verb's options and its call into the
library, whose modules take no argparse. VERBS imports them all, normally (test_layering sees
every arrow); they import the library only inside their functions, so ``ccrl --help`` costs no
numpy and ``ccrl sweep`` no rclpy; ``ccrl launch`` is the only one that starts ROS.
"""
from __future__ import annotations

import argparse
import os
import sys
from types import ModuleType

from ccrl_ros.cli import (analyze, audit, bag_repair, demo, fit, launch, reproduction, run,
                          study, sweep, tables)
from ccrl_ros.errors import CcrlError

VERBS: tuple[ModuleType, ...] = (run, demo, sweep, tables, reproduction, fit, launch, study,
                                 analyze, audit, bag_repair)
"""Every verb of ``ccrl``, in the order ``ccrl --help`` lists them."""
COMMANDS = tuple((verb.NAME, verb, verb.HELP) for verb in VERBS)
"""(name, module, help) of every verb."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Every verb; with ``only``, just that one's options are added (the others are listed,
    with no options: ``ccrl run`` then costs no scipy, ``ccrl --help`` no numba)."""
    parser = argparse.ArgumentParser(
        prog='ccrl', description='Cognitive Collaborative Reinforcement Learning (CCRL).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for verb in VERBS:
        p = sub.add_parser(verb.NAME, help=verb.HELP, description=verb.HELP)
        if only is None or verb.NAME == only:
            verb.add_arguments(p)
            p.set_defaults(_run=verb.run_cli)
    return parser


def chosen_command(argv: list[str]) -> str:
    """The sub-command ``argv`` names ('' if none: then no sub-command module is imported)."""
    names = {verb.NAME for verb in VERBS}
    first = next((a for a in argv if not a.startswith('-')), '')
    return first if first in names else ''


EXIT_BROKEN_PIPE = 128 + 13
"""The exit status when the reader of the output went away (``ccrl audit BAG | head -2``): a
shell's for a process ended by SIGPIPE."""


def _output_closed() -> int:
    """Stop quietly after a BrokenPipeError: the rest of the output goes nowhere (also what
    the interpreter flushes at exit, which would print its own traceback otherwise)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):   # no real stdout (a test's capture): nothing to silence
        pass
    return EXIT_BROKEN_PIPE


def main(argv: list[str] | None = None) -> int:
    """Run the sub-command ``argv`` names; its exit status (2 for a ``CcrlError``)."""
    try:
        try:
            return _main(argv)
        finally:   # a closed pipe shows here, inside the guard (also after --help's exit)
            sys.stdout.flush()
    except BrokenPipeError:
        if not _stdout_broken():
            raise    # another pipe (a child's, a socket): a real error, not our reader gone
        return _output_closed()


def _stdout_broken() -> bool:
    """Whether stdout is a pipe whose reader is gone (POLLERR on its write end); True where
    stdout has no descriptor to ask (a test's capture)."""
    import select
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
    except (OSError, ValueError, AttributeError):
        return True
    return any(ev & (select.POLLERR | select.POLLHUP) for _fd, ev in poller.poll(0))


def _main(argv: list[str] | None) -> int:
    parser = build_parser(only=chosen_command(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    if not getattr(args, '_run', None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except CcrlError as err:
        print(f'ccrl {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'ccrl {args.command}: interrupted', file=sys.stderr)
        return 130
