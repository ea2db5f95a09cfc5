"""The ``ccrl`` command line: one entry point, one sub-command per job.

Each sub-command lives in its own module exposing ``add_arguments(parser)`` and
``run_cli(args) -> int``; they are imported only when used, so ``ccrl sweep`` never imports
rclpy and ``ccrl launch`` is the only one that starts ROS.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys

from ccrl_ros.errors import CcrlError

COMMANDS = (
    ('run', 'ccrl_ros.engine.single', 'run one learning session and print its measures'),
    ('demo', 'ccrl_ros.demo', 'the embedded default: a short end-to-end run with results'),
    ('sweep', 'ccrl_ros.studies.sweep', 'run a parameter sweep from a YAML file'),
    ('tables', 'ccrl_ros.analysis.sweeps.tables', 'tables and plots from a sweep directory'),
    ('reproduction', 'ccrl_ros.studies.reproduction',
     'docs/reproduction.md from a sweep of config/sweeps/reproduction.yaml'),
    ('fit', 'ccrl_ros.fit.cli', 'fit the rules the paper leaves open to its published numbers'),
    ('launch', 'ccrl_ros.launcher.cli', 'start the ROS 2 node system as separate processes'),
    ('study', 'ccrl_ros.studies.study', 'run a study: participants x conditions from one '
     'protocol, session after session (--resume continues one)'),
    ('analyze', 'ccrl_ros.studies.analyze', 'measures, plots and a report from bags'),
    ('audit', 'ccrl_ros.analysis.runs.audit', 'check a recorded run against the algorithm'),
    ('bag-repair', 'ccrl_ros.bag.salvage', 'repair a bag whose recorder was killed, or that is '
     'damaged or whose index disagrees with its data'),
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Every sub-command; with ``only``, just that one's module is imported (the others are
    listed, with no options: ``ccrl run`` then costs no scipy, ``ccrl --help`` no numba)."""
    parser = argparse.ArgumentParser(
        prog='ccrl', description='Cognitive Collaborative Reinforcement Learning (CCRL).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, module_name, help_text in COMMANDS:
        module = None
        if only is None or name == only:
            try:
                module = importlib.import_module(module_name)
            except ModuleNotFoundError as err:
                if err.name and err.name.startswith('ccrl_ros'):
                    continue  # a sub-command whose module is not part of this build
                raise
        elif importlib.util.find_spec(module_name) is None:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        if module is not None:
            module.add_arguments(p)
            p.set_defaults(_run=module.run_cli)
    return parser


def chosen_command(argv: list[str]) -> str:
    """The sub-command ``argv`` names ('' if none: then no sub-command module is imported)."""
    names = {name for name, _module, _help in COMMANDS}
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


if __name__ == '__main__':
    sys.exit(main())
