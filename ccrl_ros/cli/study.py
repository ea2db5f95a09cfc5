"""``ccrl study PROTOCOL --out DIR`` or ``--resume DIR``: the verb; studies/study.py runs it."""
from __future__ import annotations

import argparse

from ccrl_ros.errors import ConfigError

NAME = 'study'
HELP = ('run a study: participants x conditions from one protocol, session after '
        'session (--resume continues one)')


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('protocol', nargs='?', default=None, help='the study protocol (YAML; '
                   'docs/study.md, config/studies/)')
    p.add_argument('--out', default=None, metavar='DIR', help='the study folder (created; '
                   'must not exist or be empty)')
    p.add_argument('--resume', default=None, metavar='DIR', help='continue the study in DIR '
                   'with its first unfinished session (a session cut short runs again)')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID of every session (default: as ccrl launch)')


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.studies.study import StudyRun, new_study, resumed_study, say_line
    if args.resume:
        if args.protocol or args.out:
            raise ConfigError('resume', 'takes no protocol or --out: the study is the one in '
                              f'{args.resume}')
        folder = args.resume
        proto = resumed_study(folder)
    else:
        if not args.protocol or not args.out:
            raise ConfigError('protocol', 'give a protocol file and --out DIR, or --resume '
                              'DIR')
        folder = args.out
        proto = new_study(args.protocol, folder, args.domain_id)
    say_line(f'{proto.info.name}: {len(proto.participants)} participants x '
             f'{len(proto.conditions)} conditions ({proto.order} order) -> {folder}')
    return StudyRun(folder, proto, args.domain_id).run()
